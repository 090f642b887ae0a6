"""Topology operators under the real bpy: T3..T6, adaptive resolution, the transformation log."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object, icosphere, simplex_ball

import simplex_addon
from simplex_addon import core
from simplex_addon.core.geometry import face_centroids
from simplex_addon.operators import bridge
from simplex_addon.operators.ops import contours as contour_ops
from simplex_addon.operators.ops import topology as topology_ops

TOPOLOGY_OPS = (
    "simplex_refine",
    "simplex_coarsen",
    "simplex_connect",
    "simplex_cut",
    "simplex_adapt",
    "simplex_log_undo",
    "simplex_log_replay",
    "simplex_log_clear",
    "simplex_contour_add",
    "simplex_contour_remove",
    "simplex_contour_set_constraint",
    "simplex_contour_move",
)


# ------------------------------------------------------------------ helpers
def ball(subdivisions=2, name="Ball", offset=(0.0, 0.0, 0.0)):
    return simplex_ball(subdivisions, name, offset=offset)


def make_active(obj, *others):
    for o in bpy.context.selected_objects:
        o.select_set(False)
    for o in others + (obj,):
        o.select_set(True)
    bpy.context.view_layer.objects.active = obj


def select_faces(obj, faces):
    sel = np.zeros(len(obj.data.polygons), dtype=bool)
    sel[np.asarray(faces, dtype=np.int64)] = True
    obj.data.polygons.foreach_set("select", sel)


def state(obj):
    """Positions and polygons exactly as Blender stores them, and the edge set."""
    a = bridge.read_mesh_arrays(obj)
    return a.points.copy(), a.face_offsets.copy(), a.face_vertices.copy(), np.unique(np.sort(a.edges, 1), axis=0)


def assert_same_state(s1, s2):
    for x, y in zip(s1, s2):
        np.testing.assert_array_equal(x, y)


def far_faces(obj, size=6):
    m = bridge.read_simplex_mesh(obj)
    c = face_centroids(m.points, m.face_offsets, m.face_vertices)
    cand = np.flatnonzero(m.face_sizes == size)
    f1 = int(cand[np.argmax(c[cand, 2])])
    return f1, int(cand[np.argmin(c[cand, 2])])


def counts(obj):
    return bridge.read_simplex_mesh(obj).validate().counts


def log_nodes_of_undo_contour(obj):
    """Vertex indices of the zig-zag contour the last T3 of the log would be undone along."""
    doc = topology_ops.load_log(obj)
    t3 = [op for op in doc["groups"][-1]["transformation"]["operations"] if op["kind"] == 3][-1]
    ids = bridge.read_point_attribute(obj, topology_ops.ATTR_NODE_ID)
    where = {int(i): k for k, i in enumerate(ids)}
    return [where[int(i)] for i in t3["undo"]["contour"]]


# ------------------------------------------------------------------ registration, flags
def test_operators_are_undoable_and_unregister_register_cleanly():
    for name in TOPOLOGY_OPS:
        cls = getattr(bpy.types, "OBJECT_OT_" + name)
        assert {"REGISTER", "UNDO"} <= set(cls.bl_options), name
    assert bpy.types.VIEW3D_PT_simplex_topology.bl_parent_id == "VIEW3D_PT_simplex"
    simplex_addon.unregister()
    try:
        for name in TOPOLOGY_OPS:
            assert not hasattr(bpy.types, "OBJECT_OT_" + name)
        assert not hasattr(bpy.types, "VIEW3D_PT_simplex_topology")
    finally:
        simplex_addon.register()
    assert hasattr(bpy.types, "OBJECT_OT_simplex_refine")


def test_poll_needs_a_simplex_mesh():
    v, t = icosphere(0)
    add_mesh_object("Plain", v, t)
    with pytest.raises(RuntimeError, match="poll"):
        bpy.ops.object.simplex_refine()
    ball(1)
    with pytest.raises(RuntimeError, match="poll"):
        bpy.ops.object.simplex_log_undo()  # nothing logged


# ------------------------------------------------------------------ refine / coarsen / undo
def test_refine_records_and_log_undo_restores_exactly():
    obj = ball(2)
    bridge.write_vertex_group(obj, "mine", np.linspace(0, 1, len(obj.data.vertices)))
    before = state(obj)
    n0 = counts(obj).n_nodes
    select_faces(obj, [0, 5, 9])
    assert bpy.ops.object.simplex_refine() == {"FINISHED"}
    c = counts(obj)
    assert (c.n_nodes, c.genus, c.n_components) == (n0 + 6, 0, 1)
    assert topology_ops.log_groups(obj) == ["T5 refine 3 faces"]
    select_faces(obj, [1, 2, 3])
    assert bpy.ops.object.simplex_refine() == {"FINISHED"}
    assert len(topology_ops.log_groups(obj)) == 2
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    assert_same_state(state(obj), before)
    assert topology_ops.log_groups(obj) == []
    assert obj.data.attributes.get(topology_ops.ATTR_NODE_ID) is None  # ids are indices again
    np.testing.assert_allclose(
        bridge.read_vertex_group_weights(obj, "mine"), np.linspace(0, 1, len(obj.data.vertices)), atol=1e-6
    )


def test_coarsen_removes_faces_and_undoes_exactly():
    obj = ball(2)
    before = state(obj)
    c0 = counts(obj)
    select_faces(obj, [3, 20, 40])
    assert bpy.ops.object.simplex_coarsen() == {"FINISHED"}
    c = counts(obj)
    assert c.n_faces == c0.n_faces - 3 and c.n_nodes == c0.n_nodes - 6 and c.genus == 0
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    assert_same_state(state(obj), before)


def test_refine_from_edit_mode_reads_the_edit_selection():
    obj = ball(1)
    n0 = len(obj.data.vertices)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_mode(type="FACE")
    bpy.ops.mesh.select_all(action="DESELECT")
    bpy.ops.object.mode_set(mode="OBJECT")
    select_faces(obj, [4])
    bpy.ops.object.mode_set(mode="EDIT")
    assert bpy.ops.object.simplex_refine() == {"FINISHED"}
    assert obj.mode == "EDIT"
    bpy.ops.object.mode_set(mode="OBJECT")
    assert len(obj.data.vertices) == n0 + 2


def test_no_selected_face_is_an_error_and_leaves_the_mesh():
    obj = ball(1)
    before = state(obj)
    select_faces(obj, [])
    with pytest.raises(RuntimeError, match="no face of 'Ball_simplex' is selected"):
        bpy.ops.object.simplex_refine()
    with pytest.raises(RuntimeError, match="select exactly 2 faces"):
        bpy.ops.object.simplex_connect()
    assert_same_state(state(obj), before)
    assert topology_ops.log_groups(obj) == []


def test_shape_keys_are_refused():
    obj = ball(1)
    obj.shape_key_add(name="Basis")
    select_faces(obj, [0])
    with pytest.raises(RuntimeError, match="shape keys"):
        bpy.ops.object.simplex_refine()


# ------------------------------------------------------------------ data follows the id maps
def test_attributes_vertex_groups_and_rest_shape_follow_a_refine():
    obj = ball(2)
    n = len(obj.data.vertices)
    p = bridge.read_mesh_arrays(obj).points
    bridge.write_point_attributes(obj.data, {"x": p[:, 0]}, {"label": np.arange(n)})
    bridge.write_vertex_group(obj, "upper", (p[:, 2] > 0).astype(float))
    bpy.ops.object.simplex_capture_rest()
    select_faces(obj, [0, 7])
    assert bpy.ops.object.simplex_refine() == {"FINISHED"}
    q = bridge.read_mesh_arrays(obj).points
    m = bridge.read_simplex_mesh(obj)
    x = bridge.read_point_attribute(obj, "x")
    label = bridge.read_point_attribute(obj, "label")
    # old nodes keep their index and value (T5 appends its nodes)
    np.testing.assert_array_equal(q[:n], p.astype(np.float32).astype(np.float64))
    np.testing.assert_allclose(x[:n], p[:, 0], atol=1e-6)
    np.testing.assert_array_equal(label[:n], np.arange(n))
    # new nodes: the mean of their old neighbours (the split edge's ends): x of the edge midpoint
    new = np.arange(n, len(q))
    assert len(new) == 4
    np.testing.assert_allclose(x[new], q[new, 0], atol=1e-6)
    w = bridge.read_vertex_group_weights(obj, "upper")
    np.testing.assert_array_equal(w[:n], (p[:, 2] > 0).astype(float))
    rest = bridge.read_rest_shape(obj)  # carried, and signed for the new mesh
    assert len(rest.phi) == len(q) and np.isfinite(rest.phi).all()
    assert m.n_nodes == len(q)


def test_uv_map_and_edge_crease_follow_a_refine_and_undo():
    obj = ball(2)
    me = obj.data
    k = len(me.loops)
    uv = me.uv_layers.new(name="UVMap")
    uvs = np.random.default_rng(1).random(2 * k).astype(np.float32)
    uv.data.foreach_set("uv", uvs)
    crease = np.random.default_rng(2).random(len(me.edges)).astype(np.float32)
    bridge.write_attribute(me, "crease_edge", "EDGE", "FLOAT", crease)
    a0 = bridge.read_mesh_arrays(obj)
    corner_key = {
        (int(f), int(v)): tuple(uvs.reshape(-1, 2)[c])
        for c, (f, v) in enumerate(
            zip(np.repeat(np.arange(len(me.polygons)), np.diff(a0.face_offsets)), a0.face_vertices)
        )
    }
    edge_key = {tuple(sorted(map(int, e))): float(w) for e, w in zip(a0.edges, crease)}
    select_faces(obj, [0, 7])
    assert bpy.ops.object.simplex_refine() == {"FINISHED"}
    a1 = bridge.read_mesh_arrays(obj)
    fid = bridge.read_face_ints(obj, topology_ops.ATTR_FACE_ID)
    uv1 = np.empty(2 * len(me.loops), dtype=np.float32)
    me.uv_layers["UVMap"].data.foreach_get("uv", uv1)
    uv1 = uv1.reshape(-1, 2)
    polys = np.repeat(np.arange(len(me.polygons)), np.diff(a1.face_offsets))
    kept = 0
    for c, (p, v) in enumerate(zip(polys, a1.face_vertices)):  # (test code: a loop is fine)
        key = (int(fid[p]), int(v))
        if key in corner_key:
            assert tuple(uv1[c]) == corner_key[key]
            kept += 1
    assert kept >= k - 20 and np.isfinite(uv1).all()
    cr = bridge.read_attributes(me, "EDGE")[0]
    cr = next(x for x in cr if x.name == "crease_edge").values[:, 0]
    same = [
        cr[j] == edge_key[tuple(sorted(map(int, e)))]
        for j, e in enumerate(a1.edges)
        if tuple(sorted(map(int, e))) in edge_key
    ]
    assert len(same) >= len(edge_key) - 10 and all(same)
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    uv2 = np.empty(2 * k, dtype=np.float32)
    me.uv_layers["UVMap"].data.foreach_get("uv", uv2)
    np.testing.assert_array_equal(uv2, uvs)  # undo: every corner of the original mesh is back with its UV


def test_coarsen_then_undo_gives_back_the_deleted_nodes_and_faces_values():
    obj = ball(2)
    me = obj.data
    rng = np.random.default_rng(5)
    n, nf = len(me.vertices), len(me.polygons)
    bridge.write_point_attributes(me, {"my_weight": rng.random(n)}, {"label": np.arange(n)})
    bridge.write_attribute(me, "my_face", "FACE", "FLOAT", rng.random(nf))
    bridge.write_vertex_group(obj, "g", rng.random(n).round(2))
    before = _snapshot(obj)
    select_faces(obj, [3, 40])
    assert bpy.ops.object.simplex_coarsen() == {"FINISHED"}
    assert len(me.vertices) < n
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    now = _snapshot(obj)
    for key in ("POINT", "my_weight"), ("POINT", "label"), ("FACE", "my_face"):
        np.testing.assert_array_equal(now[key], before[key], err_msg=str(key))
    assert now["groups"][0] == before["groups"][0]
    np.testing.assert_allclose(now["groups"][1], before["groups"][1], atol=1e-7)


def test_a_contour_survives_a_refine_and_is_locked_against_coarsening():
    obj = ball(2)
    m = bridge.read_simplex_mesh(obj)
    ring = m.face_vertices[m.face_offsets[10] : m.face_offsets[11]]
    assert bpy.ops.object.simplex_contour_add(name="ring", nodes=",".join(map(str, ring))) == {"FINISHED"}
    p0 = m.points[ring]
    # refine the contour's own face and its neighbours
    nbr = np.unique(m.corner_faces[ring].ravel())
    select_faces(obj, nbr)
    assert bpy.ops.object.simplex_refine() == {"FINISHED"}
    c = contour_ops.load_contours(obj)["ring"]
    m2 = bridge.read_simplex_mesh(obj)
    core.validate_contour(m2, c["nodes"])
    np.testing.assert_allclose(m2.points[c["nodes"]], p0, atol=1e-6)
    w = bridge.read_vertex_group_weights(obj, "contour.ring")
    assert set(np.flatnonzero(w > 0)) == set(c["nodes"].tolist())
    # the face the contour encloses cannot be coarsened (its nodes are locked)
    f = core.enclosed_face(m2, c["nodes"])
    before = state(obj)
    select_faces(obj, [f])
    with pytest.raises(RuntimeError, match="locked"):
        bpy.ops.object.simplex_coarsen()
    assert_same_state(state(obj), before)


# ------------------------------------------------------------------ connect / cut
def test_connect_two_faces_makes_a_handle_and_undo_restores():
    obj = ball(2)
    before = state(obj)
    select_faces(obj, far_faces(obj))
    assert bpy.ops.object.simplex_connect() == {"FINISHED"}
    c = counts(obj)
    assert (c.genus, c.n_components) == (1, 1)
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    assert_same_state(state(obj), before)
    assert counts(obj).genus == 0


def test_connect_refuses_faces_that_share_a_node_with_the_core_message():
    obj = ball(2)
    m = bridge.read_simplex_mesh(obj)
    f1, f2 = (int(x) for x in m.corner_faces[0][:2])  # two faces meeting at node 0
    before = state(obj)
    select_faces(obj, [f1, f2])
    with pytest.raises(RuntimeError, match=r"T3 refused: faces \d+ and \d+ share node"):
        bpy.ops.object.simplex_connect()
    assert_same_state(state(obj), before)
    assert topology_ops.log_groups(obj) == []


def test_cut_along_the_handle_contour_gives_genus_zero_and_undo_brings_the_handle_back():
    obj = ball(2)
    select_faces(obj, far_faces(obj))
    bpy.ops.object.simplex_connect()
    zig = log_nodes_of_undo_contour(obj)
    assert bpy.ops.object.simplex_contour_add(name="seam", nodes=",".join(map(str, zig))) == {"FINISHED"}
    handle = state(obj)
    assert bpy.ops.object.simplex_cut(contour="seam") == {"FINISHED"}
    c = counts(obj)
    assert (c.genus, c.n_components, c.n_ends) == (0, 1, 0)
    stored = contour_ops.load_contours(obj)
    assert set(stored) == {"seam.a", "seam.b"}  # the rims of the cut
    m = bridge.read_simplex_mesh(obj)
    for spec in stored.values():
        assert core.enclosed_face(m, spec["nodes"]) >= 0
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    assert_same_state(state(obj), handle)
    assert set(contour_ops.load_contours(obj)) == {"seam"}
    assert counts(obj).genus == 1


def test_cut_with_an_unknown_contour_or_a_non_zigzag_is_an_error():
    obj = ball(2)
    m = bridge.read_simplex_mesh(obj)
    before = state(obj)
    with pytest.raises(RuntimeError, match="no contour named 'nope'"):
        bpy.ops.object.simplex_cut(contour="nope")
    f = int(np.flatnonzero(m.face_sizes == 6)[0])
    ring = m.face_vertices[m.face_offsets[f] : m.face_offsets[f + 1]]
    bpy.ops.object.simplex_contour_add(name="ring", nodes=",".join(map(str, ring)))
    with pytest.raises(RuntimeError, match="not a zig-zag"):
        bpy.ops.object.simplex_cut(contour="ring")
    assert_same_state(state(obj), before)


def fuse_pair(decorate=None):
    """Two converted balls A (active) and B, one facing face selected on each; ``decorate(obj)`` first."""
    a = ball(2, "A")
    b = ball(2, "B", offset=(2.6, 0.0, 0.0))
    for o in (a, b):
        if decorate is not None:
            decorate(o)
    ma, mb = bridge.read_simplex_mesh(a), bridge.read_simplex_mesh(b)
    ca = face_centroids(ma.points, ma.face_offsets, ma.face_vertices)
    cb = face_centroids(mb.points, mb.face_offsets, mb.face_vertices)
    six_a = np.flatnonzero(ma.face_sizes == 6)
    six_b = np.flatnonzero(mb.face_sizes == 6)
    select_faces(a, [int(six_a[np.argmax(ca[six_a, 0])])])
    select_faces(b, [int(six_b[np.argmin(cb[six_b, 0])])])
    make_active(a, b)
    return a, b, ma, mb


def test_fuse_two_objects_into_one_and_cut_them_apart_again():
    a, b, ma, mb = fuse_pair()
    pa = bridge.read_mesh_arrays(a).points
    pb = bridge.read_mesh_arrays(b).points  # (same object transform: B's nodes are in A's space)
    assert bpy.ops.object.simplex_connect() == {"FINISHED"}
    assert "B_simplex" not in bpy.context.scene.objects
    c = counts(a)
    assert (c.n_components, c.genus, c.n_nodes) == (1, 0, ma.n_nodes + mb.n_nodes)
    # every node of both is still there, where it was: the T3 moves none, it adds the tube's nodes
    q = bridge.read_mesh_arrays(a).points
    assert len(q) == ma.n_nodes + mb.n_nodes
    ids = bridge.read_point_attribute(a, topology_ops.ATTR_NODE_ID)
    old = ids < ma.n_nodes + mb.n_nodes
    np.testing.assert_allclose(q[old], np.r_[pa, pb][ids[old]], atol=1e-5)
    zig = log_nodes_of_undo_contour(a)
    bpy.ops.object.simplex_contour_add(name="neck", nodes=",".join(map(str, zig)))
    assert bpy.ops.object.simplex_cut(contour="neck") == {"FINISHED"}
    c = counts(a)
    assert (c.n_components, c.genus) == (2, 0)


def _decorate(obj):
    """A rest shape, a user point attribute, a face attribute, a UV map and a vertex group."""
    p = bridge.read_mesh_arrays(obj).points
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.simplex_capture_rest() == {"FINISHED"}
    bridge.write_point_attributes(obj.data, {"my_weight": p[:, 2] + (10.0 if obj.name.startswith("B") else 0.0)})
    nf = len(obj.data.polygons)
    bridge.write_attribute(
        obj.data, "my_face", "FACE", "INT", np.arange(nf) + (1000 if obj.name.startswith("B") else 0)
    )
    uv = obj.data.uv_layers.new(name="UVMap")
    k = len(obj.data.loops)
    uv.data.foreach_set("uv", np.random.default_rng(len(obj.name)).random(2 * k).astype(np.float32))
    bridge.write_vertex_group(obj, "top", (p[:, 2] > 0.5).astype(float))


def _snapshot(obj):
    """Everything per element the user had: attributes of every domain, vertex groups, rest."""
    m = obj.data
    out = {"state": state(obj)}
    for dom in ("POINT", "FACE", "CORNER", "EDGE"):
        carried, _ = bridge.read_attributes(m, dom)
        for a in carried:
            out[(dom, a.name)] = a.values.copy()
    names, w = bridge.read_vertex_groups(obj)
    out["groups"] = (names, w)
    return out


def test_fuse_keeps_every_attribute_uv_and_group_and_undo_gives_both_objects_back(tmp_path):
    a, b, ma, mb = fuse_pair(_decorate)
    before_a, before_b = _snapshot(a), _snapshot(b)
    assert bpy.ops.object.simplex_connect() == {"FINISHED"}
    n = ma.n_nodes + mb.n_nodes
    names = {x.name for x in a.data.attributes}
    assert {"my_weight", "my_face", "UVMap", bridge.ATTR_REST_PHI} <= names
    ids = bridge.read_point_attribute(a, topology_ops.ATTR_NODE_ID)
    w = bridge.read_point_attribute(a, "my_weight")
    wa, wb = before_a[("POINT", "my_weight")][:, 0], before_b[("POINT", "my_weight")][:, 0]
    old = ids < n
    np.testing.assert_allclose(w[old], np.r_[wa, wb][ids[old]], atol=1e-6)  # B's values (offset 10) kept
    assert np.isfinite(w).all() and (w[~old] != 0).all()  # the tube's nodes got their neighbours' mean
    faces = bridge.read_face_ints(a, "my_face")
    assert set(before_b[("FACE", "my_face")][:, 0].tolist()) - set(faces.tolist()) <= {
        int(x) for x in before_b[("FACE", "my_face")][:, 0]
    }  # (the joined face is gone)
    assert (faces >= 1000).sum() >= mb.n_faces - 1 and (faces < 1000).sum() >= ma.n_faces - 1
    rest = bridge.read_rest_shape(a)  # carried and signed for the union: a solve with it runs
    assert len(rest.phi) == len(a.data.vertices) and np.isfinite(rest.phi).all()
    top = bridge.read_vertex_group_weights(a, "top")
    assert top[old].sum() == before_a["groups"][1].sum() + before_b["groups"][1].sum()
    q_fused = bridge.read_positions32(a)
    uv = a.data.uv_layers["UVMap"]
    assert a.data.uv_layers.active.name == "UVMap" and len(uv.data) == len(a.data.loops)
    s = a.simplex_solver  # a solve with the rest target runs on the fused mesh (it failed: no rest shape)
    s.phi_target, s.eps_target, s.steps = "rest", "rest", 5
    assert bpy.ops.object.simplex_solve() == {"FINISHED"}
    bridge.write_positions(a, q_fused)  # the solve moved nodes; put them back so the log still applies
    # undo: both objects as they were, every attribute, group and UV bit for bit
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    b2 = bpy.data.objects["B_simplex"]
    assert b2.name in bpy.context.scene.objects
    for obj, snap in ((a, before_a), (b2, before_b)):
        now = _snapshot(obj)
        assert set(now) == set(snap)
        for key in snap:
            if key == "state":
                assert_same_state(now[key], snap[key])
            elif key == "groups":
                assert now[key][0] == snap[key][0]
                np.testing.assert_array_equal(now[key][1], snap[key][1])
            else:
                np.testing.assert_array_equal(now[key], snap[key], err_msg=str(key))
        bridge.read_rest_shape(obj)
    assert topology_ops.log_groups(a) == []


def test_fuse_then_save_and_reopen_then_undo(tmp_path):
    a, b, ma, mb = fuse_pair(_decorate)
    before_b = _snapshot(b)
    assert bpy.ops.object.simplex_connect() == {"FINISHED"}
    path = tmp_path / "fused.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    a = bpy.data.objects["A_simplex"]
    make_active(a)
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    b2 = bpy.data.objects["B_simplex"]
    now = _snapshot(b2)
    np.testing.assert_array_equal(now[("POINT", "my_weight")], before_b[("POINT", "my_weight")])
    assert counts(a).n_nodes == ma.n_nodes


# ------------------------------------------------------------------ adapt
def test_adapt_refines_where_the_curvature_is_high_and_undoes():
    obj = ball(3)
    p = bridge.read_mesh_arrays(obj).points
    bump = np.exp(-((1 - p[:, 2]) / 0.05))
    bridge.write_positions(obj, p * (1 + 0.3 * bump)[:, None])
    before = state(obj)
    n0 = len(p)
    m = bridge.read_simplex_mesh(obj)
    crit = core.refinement_criterion(m.points, m.neighbors)
    assert bpy.ops.object.simplex_adapt(threshold=2.0 * float(np.median(crit))) == {"FINISHED"}
    q = bridge.read_mesh_arrays(obj).points
    assert len(q) > n0 and np.median(q[n0:, 2]) > 0.9  # new nodes on the bump
    assert counts(obj).genus == 0
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    assert_same_state(state(obj), before)
    with pytest.raises(RuntimeError, match="found nothing to do"):
        bpy.ops.object.simplex_adapt(threshold=50.0)


# ------------------------------------------------------------------ replay, save / reopen
def test_replay_on_a_second_copy_gives_the_live_structure():
    a = ball(2, "A")
    b = ball(2, "B", offset=(3.0, 0.0, 0.0))
    make_active(a)
    select_faces(a, [0, 5, 9])
    bpy.ops.object.simplex_refine()
    select_faces(a, far_faces(a))
    bpy.ops.object.simplex_connect()
    make_active(a, b)
    assert bpy.ops.object.simplex_log_replay() == {"FINISHED"}
    sa, sb = state(a), state(b)
    np.testing.assert_array_equal(sa[1], sb[1])
    np.testing.assert_array_equal(sa[2], sb[2])
    np.testing.assert_allclose(sb[0], sa[0] + [3.0, 0.0, 0.0], atol=1e-5)
    assert counts(b).genus == 1
    # and the replay is one undoable step on the copy
    make_active(b)
    assert topology_ops.log_groups(b) == ["replay of 2 steps of 'A_simplex'"]
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    assert counts(b).genus == 0 and len(b.data.vertices) == 320


def test_replay_onto_another_structure_is_refused():
    a = ball(2, "A")
    b = ball(1, "B")
    make_active(a)
    select_faces(a, [0])
    bpy.ops.object.simplex_refine()
    before = state(b)
    make_active(a, b)
    with pytest.raises(RuntimeError, match="the log of 'A_simplex' starts from 320 nodes"):
        bpy.ops.object.simplex_log_replay()
    assert_same_state(state(b), before)


def test_log_contours_and_settings_survive_save_and_reopen(tmp_path):
    obj = ball(2)
    before = state(obj)
    m = bridge.read_simplex_mesh(obj)
    ring = m.face_vertices[m.face_offsets[12] : m.face_offsets[13]]
    bpy.ops.object.simplex_contour_add(name="ring", nodes=",".join(map(str, ring)))
    bpy.ops.object.simplex_contour_set_constraint(name="ring", constraint="tangent", angle=0.3)
    select_faces(obj, far_faces(obj))
    bpy.ops.object.simplex_connect()
    live = state(obj)
    path = tmp_path / "topo.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects["Ball_simplex"]
    make_active(obj)
    assert_same_state(state(obj), live)
    spec = contour_ops.load_contours(obj)["ring"]
    assert spec["constraint"] == "tangent" and spec["angle"] == pytest.approx(0.3)
    np.testing.assert_array_equal(spec["nodes"], ring)
    assert topology_ops.log_groups(obj) == ["T3 handle (0 equalising T2)"]
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    assert_same_state(state(obj), before)


def test_a_mesh_edited_outside_the_log_refuses_undo():
    obj = ball(1)
    select_faces(obj, [0])
    bpy.ops.object.simplex_refine()
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.mesh.subdivide()
    bpy.ops.object.mode_set(mode="OBJECT")
    with pytest.raises(RuntimeError, match="was edited since its last logged operation"):
        bpy.ops.object.simplex_log_undo()


# ------------------------------------------------------------------ the examples
def _example(name):
    import importlib
    import sys

    from conftest_paths import REPO

    sys.path.insert(0, str(REPO / "examples"))
    return importlib.import_module(name)


def _non_empty(path, shape):
    from simplex_addon.operators import render

    img = render.read_png(path)
    assert img.shape[:2] == shape
    assert np.ptp(img[..., :3]) > 0.2


def test_sphere_to_torus_example_has_genus_one(tmp_path):
    r = _example("sphere_to_torus").main(tmp_path / "t.png", 64, 48, steps=200)
    assert (r["genus"], r["components"]) == (1, 1)
    assert r["log"] == ["T3 handle (0 equalising T2)"]
    _non_empty(r["image"], (48, 64))


def test_cut_in_two_example_gives_two_spheres(tmp_path):
    r = _example("cut_in_two").main(tmp_path / "c.png", 64, 48, steps=100)
    assert r["fused"] == {"components": 1, "genus": 0}
    assert r["cut"]["components"] == 2 and r["cut"]["genus_per_component"] == [0, 0]
    _non_empty(r["image"], (48, 64))


def test_morph_example_brings_the_blob_back_towards_spot_at_constant_volume(tmp_path):
    r = _example("morph").main(["--out", str(tmp_path / "m.png"), "--width", "64", "--height", "48"], steps=240)
    d = r["distances"]
    assert d[-1] < 0.5 * d[0] and (np.diff(d) < 0).all()  # closer to Spot's shape at every recorded state
    np.testing.assert_allclose(r["volumes"], 1.0, rtol=1e-9)
    _non_empty(r["image"], (48, 64))


def test_finger_example_creases_turn_by_half_their_joints(tmp_path):
    r = _example("finger").main(
        ["--out", str(tmp_path / "f.png"), "--width", "64", "--height", "48"], max_edge=0.3, relax_steps=30
    )
    (s0, s1), (b0, b1), (c0, c1) = r["turns"]
    assert (s0, s1) == (0.0, 0.0)
    assert b0 == pytest.approx(25.0, abs=1e-6) and b1 == pytest.approx(50.0, abs=1e-6)  # carried by the lower
    assert c0 == pytest.approx(25.0, abs=1e-6) and c1 == pytest.approx(75.0, abs=1e-6)
    assert 0.95 < min(r["volumes"]) <= max(r["volumes"]) <= 1.001  # bent, it keeps its volume within 5 %
    _non_empty(r["image"], (48, 64))


def test_undo_of_a_fuse_whose_kept_objects_are_gone_is_refused_clearly():
    a, b, ma, mb = fuse_pair()
    assert bpy.ops.object.simplex_connect() == {"FINISHED"}
    del a.data[topology_ops.PROP_FUSE]
    before = state(a)
    with pytest.raises(RuntimeError, match="the two objects as they were before the fuse are no longer stored"):
        bpy.ops.object.simplex_log_undo()
    assert_same_state(state(a), before)
    assert bpy.ops.object.simplex_log_clear() == {"FINISHED"}
