"""Random operator sequences on a scene full of add-on data: every invariant after every step, nothing lost.

Object A carries contours, a joint (with its armature and bone), a transformation log, a rest shape,
user attributes of every domain (a point float, a face int, a UV map, an edge crease) and a vertex
group; object B carries a shape-key bake and attributes of its own. Random refines, coarsens,
handles, contour adds and log undos run on A. After each step: the mesh is a valid simplex mesh,
the log applies to it, the rest shape, contours and joint read back, every attribute and group is
still there, the values of every node that existed at the start are the values it had (by its log
id), a refused step changed nothing, and B is untouched. Undoing every step gives A back bit for bit;
after save and reopen everything is still there.
"""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from test_topology_ops import _snapshot, ball, far_faces, make_active, select_faces

from simplex_addon.core.contours import contour_from_plane
from simplex_addon.operators import bridge
from simplex_addon.operators.ops import topology as topology_ops
from simplex_addon.operators.ops.contours import load_contours, save_contours, validate_stored
from simplex_addon.operators.ops.joints import PROP_ARMATURE, core_joints, load_joints


def _same(a, b):
    assert set(a) == set(b), set(a) ^ set(b)
    for key in a:
        if key == "state":
            for x, y in zip(a[key], b[key]):
                np.testing.assert_array_equal(x, y)
        elif key == "groups":
            assert a[key][0] == b[key][0]
            np.testing.assert_array_equal(a[key][1], b[key][1])
        else:
            np.testing.assert_array_equal(a[key], b[key], err_msg=str(key))


def _scene():
    a = ball(3, "A")
    m = bridge.read_simplex_mesh(a)
    spec = lambda c: {"nodes": c.nodes, "constraint": "none", "angle": 0.0, "end": False}  # noqa: E731
    save_contours(
        a,
        {
            "crease": spec(contour_from_plane(m, [0, 0, 0.35], [0, 0, 1])),
            "hold": spec(contour_from_plane(m, [0, 0, -0.35], [0, 0, 1])),
        },
    )
    make_active(a)
    assert bpy.ops.object.simplex_joint_add(  # measure_step 0: the estimate (measuring is not what is fuzzed)
        name="hinge", moving="crease", reference="hold", measure_step=0.0
    ) == {"FINISHED"}
    make_active(a)
    assert bpy.ops.object.simplex_capture_rest() == {"FINISHED"}
    n, nf, k = len(a.data.vertices), len(a.data.polygons), len(a.data.loops)
    rng = np.random.default_rng(0)
    bridge.write_point_attributes(a.data, {"my_weight": rng.random(n)}, {"my_label": np.arange(n)})
    bridge.write_attribute(a.data, "my_face", "FACE", "INT", np.arange(nf) * 7)
    a.data.uv_layers.new(name="UVMap").data.foreach_set("uv", rng.random(2 * k).astype(np.float32))
    bridge.write_attribute(a.data, "crease_edge", "EDGE", "FLOAT", rng.random(len(a.data.edges)))
    bridge.write_vertex_group(a, "grp", rng.random(n).round(3))
    # B: a bake (shape keys) and its own attribute; nothing done to A may touch it
    b = ball(2, "B", offset=(4.0, 0.0, 0.0))
    bridge.write_point_attributes(b.data, {"b_weight": np.linspace(0, 1, len(b.data.vertices))})
    p = bridge.read_mesh_arrays(b).points
    from simplex_addon.operators.bake import bake_shape_keys

    bake_shape_keys(b, np.stack([p, p * 1.1, p * 1.2]), frame_start=1, frame_step=2)
    make_active(a)
    return a, b


def _b_state(b):
    keys = b.data.shape_keys.key_blocks
    out = [bridge.read_positions32(b), bridge.read_point_attribute(b, "b_weight")]
    for kb in keys:
        co = np.empty(3 * len(kb.data), dtype=np.float32)
        kb.data.foreach_get("co", co)
        out.append(co)
    return [kb.name for kb in keys], out


def _check_invariants(a, start, n0, arm):
    simplex = bridge.read_simplex_mesh(a).validate()  # three neighbours each, faces closed
    if topology_ops.log_groups(a):
        topology_ops.check_log_fresh(a)
    assert topology_ops.log_problem(a) == ""
    rest = bridge.read_rest_shape(a)
    assert len(rest.phi) == simplex.n_nodes and np.isfinite(rest.phi).all()
    contours = load_contours(a)
    assert set(contours) >= {"crease", "hold"}
    validate_stored(simplex, contours)
    core_joints(a, load_joints(a))
    assert a[PROP_ARMATURE] == arm and "hinge" in arm.data.bones
    now = _snapshot(a)
    lost = {k for k in start if k not in ("state", "groups")} - set(now)
    assert not lost, lost
    assert set(start["groups"][0]) <= set(now["groups"][0])
    assert a.data.uv_layers.active is not None and a.data.uv_layers.active.name == "UVMap"
    # every node that existed at the start keeps its values (found by its log id)
    ids = bridge.read_point_attribute(a, topology_ops.ATTR_NODE_ID)
    if ids is None:
        ids = np.arange(simplex.n_nodes)
    old = ids < n0
    for name in ("my_weight", "my_label"):
        np.testing.assert_array_equal(now[("POINT", name)][old], start[("POINT", name)][ids[old]], err_msg=name)
    g = now["groups"][0].index("grp")
    np.testing.assert_array_equal(
        now["groups"][1][old, g], start["groups"][1][ids[old], start["groups"][0].index("grp")]
    )
    assert np.isfinite(now[("POINT", "my_weight")]).all() and np.isfinite(now[("CORNER", "UVMap")]).all()


def _random_step(a, rng, steps_done):
    m = bridge.read_simplex_mesh(a)
    kind = rng.choice(["refine", "coarsen", "handle", "undo", "contour"], p=[0.3, 0.25, 0.1, 0.25, 0.1])
    make_active(a)
    if kind == "undo":
        return kind, bpy.ops.object.simplex_log_undo
    if kind == "handle":
        select_faces(a, far_faces(a, size=int(np.bincount(m.face_sizes).argmax())))
        return kind, bpy.ops.object.simplex_connect
    if kind == "contour":
        f = int(rng.integers(m.n_faces - m.counts.n_ends))
        ring = m.face_vertices[m.face_offsets[f] : m.face_offsets[f + 1]]
        name = f"ring{steps_done}"
        return kind, lambda: bpy.ops.object.simplex_contour_add(name=name, nodes=",".join(map(str, ring)))
    faces = rng.choice(len(a.data.polygons), size=int(rng.integers(1, 4)), replace=False)
    select_faces(a, faces)
    return kind, (bpy.ops.object.simplex_refine if kind == "refine" else bpy.ops.object.simplex_coarsen)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_operator_sequences_keep_everything(seed, tmp_path):
    a, b = _scene()
    arm = a[PROP_ARMATURE]
    start = _snapshot(a)
    start_edges = np.sort(bridge.read_mesh_arrays(a).edges, axis=1)
    n0 = len(a.data.vertices)
    b0 = _b_state(b)
    rng = np.random.default_rng(seed)
    done, refused = [], 0
    for step in range(14):
        kind, op = _random_step(a, rng, step)
        before = _snapshot(a)
        try:
            result = op()
        except RuntimeError:
            result = {"CANCELLED"}
        if result != {"FINISHED"}:
            refused += 1
            _same(_snapshot(a), before)  # a refused step changed nothing
        else:
            done.append(kind)
        _check_invariants(a, start, n0, arm)
        names, arrays = _b_state(b)
        assert names == b0[0]
        for x, y in zip(arrays, b0[1]):
            np.testing.assert_array_equal(x, y)
    assert len(done) >= 5, (done, refused)
    # save, reopen: everything is still there, and undo goes on working
    before_save = _snapshot(a)
    log_before = topology_ops.log_groups(a)
    path = tmp_path / "fuzz.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    a, b = bpy.data.objects["A_simplex"], bpy.data.objects["B_simplex"]
    arm = a[PROP_ARMATURE]
    _same(_snapshot(a), before_save)
    assert topology_ops.log_groups(a) == log_before
    _check_invariants(a, start, n0, arm)
    names, arrays = _b_state(b)
    assert names == b0[0]
    for x, y in zip(arrays, b0[1]):
        np.testing.assert_array_equal(x, y)
    # undo every logged step: A is as it was at the start, bit for bit (contours added since stay)
    make_active(a)
    while topology_ops.log_groups(a):
        assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    end = _snapshot(a)
    end_edges = np.sort(bridge.read_mesh_arrays(a).edges, axis=1)
    for key in start:
        if key[0] == "POINT" and isinstance(key, tuple) and key[1].startswith("contour."):
            continue
        if key == "groups":
            names0, w0 = start["groups"]
            names1, w1 = end["groups"]
            for k, nm in enumerate(names0):
                np.testing.assert_array_equal(w1[:, names1.index(nm)], w0[:, k], err_msg=nm)
            continue
        if key == "state":
            for x, y in zip(end[key], start[key]):
                np.testing.assert_array_equal(x, y)
            continue
        if key[0] == "EDGE":  # the converter and the rewrite number edges differently: compare by edge
            np.testing.assert_array_equal(
                _by_edge(end[key], end_edges), _by_edge(start[key], start_edges), err_msg=str(key)
            )
            continue
        np.testing.assert_array_equal(end[key], start[key], err_msg=str(key))


def _by_edge(values, edges):
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    return values[order]
