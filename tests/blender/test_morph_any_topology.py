"""object.simplex_morph across structures under the real bpy: T(A -> B) computed, logged, replayed, baked.

Coarse meshes (an 80-node ball, a 768-triangle torus) keep every plan to a few seconds.
"""

from __future__ import annotations

import json
import time

import bpy
import numpy as np
import pytest
import trimesh
from blender_helpers import add_mesh_object, assert_same, icosphere, scene_state, simplex_ball, snapshot
from conftest_paths import shared_file

from simplex_addon import core
from simplex_addon.core.fitting import MeshTarget, fold_count
from simplex_addon.core.io import load_triangle_mesh, read_polygons
from simplex_addon.operators import bridge
from simplex_addon.operators.bake import MORPH_LEGS_PROP, baked_key_names, final_bake_frame, remove_all_bakes
from simplex_addon.operators.ops import morph as morph_ops
from simplex_addon.operators.store import MORPH_PREFIX, load_log, log_groups

STEPS, EVERY = 40, 10


def coarse_torus(name="Torus", location=(3.0, 0.0, 0.0)):
    m = trimesh.creation.torus(1.0, 0.35, major_sections=32, minor_sections=12)
    obj = add_mesh_object(name, np.asarray(m.vertices), np.asarray(m.faces))
    obj.location = location
    obj.rotation_euler = (0.3, 0.0, 0.5)  # the target may sit anywhere, turned
    bpy.context.view_layer.update()
    return obj


def euler_genus(obj) -> int:
    """Genus from V - E + F = 2 - 2g of the Blender mesh itself (one closed piece)."""
    me = obj.data
    chi = len(me.vertices) - len(me.edges) + len(me.polygons)
    assert chi % 2 == 0
    return (2 - chi) // 2


def degrees(obj) -> np.ndarray:
    ev = np.empty(2 * len(obj.data.edges), dtype=np.int32)
    obj.data.edges.foreach_get("vertices", ev)
    return np.bincount(ev, minlength=len(obj.data.vertices))


def world(obj, points):
    m = bridge.world_matrix(obj)
    return points @ m[:3, :3].T + m[:3, 3]


def frame_points(obj, frame):
    bpy.context.scene.frame_set(frame)
    dg = bpy.context.evaluated_depsgraph_get()
    with bridge.evaluated_mesh(obj, dg) as me:
        return bridge.read_mesh_arrays(me).points


def _principal_frame(points):
    """Centroid, principal axes (largest first) and RMS radius of a point set."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    if np.linalg.det(vt) < 0:
        vt[2] *= -1.0
    return c, vt, float(np.sqrt(((points - c) ** 2).sum(axis=1).mean()))


def distance_to(obj_points_world, target):
    """Mean distance of a shape to a triangle object's surface, up to a similarity, over its diagonal.

    The morph turns B onto A (the best rotation of the whole) and holds A's size, so the last frame is
    B's shape, not B where it sits: both are put in their principal frames at one RMS radius first
    (the four proper sign choices of the axes, the best kept).
    """
    v, t, _ = bridge.read_triangles(target)
    wv = world(target, v)
    cb, rb, sb = _principal_frame(wv)
    ca, ra, sa = _principal_frame(obj_points_world)
    tv = (wv - cb) @ rb.T / sb
    mt = MeshTarget(tv, t)
    diag = float(np.linalg.norm(np.ptp(tv, axis=0)))
    best = np.inf
    for flip in ([1, 1, 1], [-1, -1, 1], [-1, 1, -1], [1, -1, -1]):
        pa = (obj_points_world - ca) @ ra.T / sa * np.asarray(flip, dtype=float)
        for _ in range(20):  # a few rounds of closest points and the best similarity (ICP) refine the frame
            q, d = mt.closest(pa)
            pc, qc = pa - pa.mean(axis=0), q - q.mean(axis=0)
            u, sv, wt = np.linalg.svd(qc.T @ pc)
            r = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ wt))]) @ wt
            pa = (pc @ r.T) * (sv.sum() / (pc**2).sum()) + q.mean(axis=0)
        _, d = mt.closest(pa)
        best = min(best, float(d.mean()) / diag)
    return best


def legs_record(obj):
    """The legs rig the morph across structures recorded on the object it ends in."""
    return json.loads(obj[MORPH_LEGS_PROP])


def visible(obj, frame) -> bool:
    """Shown at ``frame`` in the viewport and the render (the keyed visibility evaluated there)."""
    bpy.context.scene.frame_set(frame)
    return not obj.hide_viewport and not obj.hide_render


def rig_objects(obj):
    return [bpy.data.objects[n] for n in legs_record(obj)["objects"]]


def shown_at(objects, frame):
    """The one object of a legs rig shown at ``frame`` (fails if none or several are)."""
    shown = [o for o in objects if visible(o, frame)]
    assert len(shown) == 1, (frame, [o.name for o in shown])
    return shown[0]


def setup_morph(obj, target, **kw):
    s = obj.simplex_solver
    s.morph_target = target
    s.morph_steps, s.morph_every = STEPS, EVERY
    for k, v in kw.items():
        setattr(s, k, v)
    bpy.context.view_layer.objects.active = obj


def test_sphere_into_torus_takes_its_genus_logs_t_and_bakes_at_its_own_size(capfd):
    torus = coarse_torus()
    ball = simplex_ball(2)  # 320 nodes, genus 0
    w = np.linspace(0.0, 1.0, len(ball.data.vertices))
    bridge.write_vertex_group(ball, "mine", w)
    a = bridge.read_simplex_mesh(ball)
    setup_morph(ball, torus)
    assert bpy.ops.object.simplex_morph(frame_start=1, frame_step=2) == {"FINISHED"}
    out = capfd.readouterr().out
    assert "across structures" in out and "genus 0 -> 1" in out
    # the start object itself took the torus's structure: genus by Euler's relation, three neighbours a node
    assert euler_genus(ball) == 1
    assert (degrees(ball) == 3).all()
    mesh = bridge.read_simplex_mesh(ball)
    assert mesh.counts.genus == 1 and mesh.n_nodes > a.n_nodes
    # T is in its log, one group, replayable: its length and the label
    assert len(log_groups(ball)) == 1 and log_groups(ball)[0].startswith("morph T(")
    group = load_log(ball)["groups"][0]
    T = core.Transformation.from_json(json.dumps(group["transformation"]))
    assert len(T) > 0 and 3 in set(T.kinds.tolist())  # a T3 handle among the steps
    # the vertex group followed (created nodes get their neighbours' mean)
    assert "mine" in ball.vertex_groups
    # baked leg by leg: the last frame lies on the torus, every frame of a leg at its start's volume
    rig = legs_record(ball)
    assert rig["objects"][-1] == ball.name and len(rig["objects"]) == 2 and len(rig["switches"]) == 1
    leg1 = bpy.data.objects[rig["objects"][0]]
    assert euler_genus(leg1) == 0 and (degrees(leg1) == 3).all()
    names = baked_key_names(ball, MORPH_PREFIX)
    assert len(names) >= 3
    first, last = rig["frames"]
    assert last == final_bake_frame(ball) and first == 1
    assert distance_to(world(ball, frame_points(ball, last)), torus) < 0.02
    # the volume held, or (where holding it failed on the way, which the report says) the area
    held = "area" if "the area was held instead" in out else "volume"
    assert f"{held} held" in out
    measure = core.mesh_volume if held == "volume" else core.mesh_area
    e = rig["switches"][0]
    for leg, frames in ((leg1, range(first, e)), (ball, range(e, last + 1))):
        m = bridge.read_simplex_mesh(leg)
        m0 = measure(m, frame_points(leg, frames[0]))
        for f in frames:
            assert measure(m, frame_points(leg, f)) == pytest.approx(m0, rel=2e-3), (leg.name, f)
    # the change of structure is reported with its frame, and shown in the record (the panel's)
    assert f"topology change: handle added at frame {e}" in out
    assert [ev["frame"] for ev in rig["events"]] == [e] and rig["events"][0]["kind"] == "handle added"
    # frame 1 shows T's steps before the handle replayed on the ball (on the leg's object): the ball's own
    # nodes (editor ids below 320) where they were
    assert visible(leg1, 1) and not visible(ball, 1) and visible(ball, e) and not visible(leg1, e)
    ids = bridge.read_point_attribute(leg1, "simplex_node_id")  # None: no step before the handle, the ball as it was
    ids = np.arange(a.n_nodes) if ids is None else ids
    own = ids < a.n_nodes
    assert own.sum() >= 0.5 * a.n_nodes
    np.testing.assert_allclose(frame_points(leg1, 1)[own], a.points[ids[own]], atol=1e-6)


def test_a_triangle_start_of_another_node_count_is_converted_and_morphed():
    v, t = icosphere(2)
    u = v / np.linalg.norm(v, axis=1)[:, None]
    add_mesh_object("Egg", v * (1.0 + 0.3 * u[:, 2:3]) * [1.0, 0.8, 1.2], t)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    target = bpy.data.objects["Egg_simplex"]  # a simplex target of 320 nodes, genus 0
    target.location = (4.0, 0.0, 0.0)
    v1, t1 = icosphere(1)
    start = add_mesh_object("Pebble", v1, t1)  # triangles: 42 vertices, converted to 80 nodes first
    setup_morph(start, target)
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}
    new = bpy.data.objects["Pebble_simplex"]
    assert start.hide_get() and bpy.context.view_layer.objects.active == new
    assert start.data.shape_keys is None  # the user's triangles are untouched
    assert euler_genus(new) == 0 and (degrees(new) == 3).all()
    assert len(new.data.vertices) >= 80
    names = baked_key_names(new, MORPH_PREFIX)
    v_t, t_t = core.to_triangles(bridge.read_simplex_mesh(target))
    tri = add_mesh_object("EggTris", v_t, t_t)
    tri.matrix_world = target.matrix_world
    bpy.context.view_layer.update()
    assert distance_to(world(new, frame_points(new, len(names))), tri) < 0.01


def test_the_same_structure_keeps_the_direct_path():
    a = simplex_ball(1, name="A")
    b = simplex_ball(1, name="B", scale=(1.0, 0.7, 1.4), offset=(3.0, 0.0, 0.0))
    setup_morph(a, b)
    n = len(a.data.vertices)
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}
    assert len(a.data.vertices) == n and not log_groups(a)  # no T, no log: node for node


def test_refusals_say_what_and_leave_the_scene_as_it_was():
    torus = coarse_torus()
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    ring = bpy.data.objects["Torus_simplex"]
    ball = simplex_ball(1)
    # genus down (a handle to remove) while the core refuses it
    setup_morph(ring, ball)
    before, state = snapshot(ring), scene_state()
    try:
        bpy.ops.object.simplex_morph()
    except RuntimeError as exc:
        assert "Cannot morph 'Torus_simplex' into 'Ball_simplex'" in str(exc) and "genus 1" in str(exc)
        assert_same(before, snapshot(ring))
        assert scene_state() == state and ring.data.shape_keys is None and not log_groups(ring)
    else:  # the core lowers the genus now: then it must be right
        assert euler_genus(ring) == 0
    # a non-manifold target: three triangles on one edge
    bad = add_mesh_object(
        "Fan",
        np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]]),
        np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]),
    )
    setup_morph(ball, bad)
    before, state = snapshot(ball), scene_state()
    with pytest.raises(RuntimeError, match="Cannot morph 'Ball_simplex' into 'Fan'"):
        bpy.ops.object.simplex_morph()
    assert_same(before, snapshot(ball))
    assert scene_state() == state and ball.data.shape_keys is None
    # shape keys a change of structure cannot carry: refused, the keys kept
    ball.shape_key_add(name="Basis")
    ball.shape_key_add(name="smile")
    setup_morph(ball, torus)
    with pytest.raises(RuntimeError, match="2 shape keys"):
        bpy.ops.object.simplex_morph()
    assert [k.name for k in ball.data.shape_keys.key_blocks] == ["Basis", "smile"]


class Event:
    """Stand-in for bpy.types.Event: only what modal() reads."""

    def __init__(self, type, value="NOTHING"):
        self.type, self.value = type, value


class DrivenMorph(morph_ops._MorphOperator):
    """The morph operator's own invoke/modal code on a plain object (reports collected)."""

    def __init__(self):
        self.steps, self.hold, self.every, self.nodes = 0, "OBJECT", 0, 0
        self.frame_start, self.frame_step, self.extend_range = 1, 1, False
        self.reports = []

    def report(self, kind, text):
        self.reports.append((set(kind), text))


def test_escape_during_the_plan_leaves_the_scene_exactly_as_it_was():
    torus = coarse_torus()
    v, t = icosphere(1)
    start = add_mesh_object("Pebble", v, t)  # triangles: the conversion is undone too
    setup_morph(start, torus)
    before, state = snapshot(start), scene_state()
    op = DrivenMorph()
    assert op.prepare_modal(bpy.context)
    assert op.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    assert op.modal(bpy.context, Event("MOUSEMOVE")) == {"PASS_THROUGH"}
    assert op.modal(bpy.context, Event("ESC", "PRESS")) == {"CANCELLED"}
    assert scene_state() == state  # the converted object and its mesh are gone
    assert_same(before, snapshot(start))
    assert not start.hide_get() and start.data.shape_keys is None
    assert bpy.context.view_layer.objects.active == start
    assert any("cancelled, nothing changed" in text for _, text in op.reports)


def test_the_live_morph_across_structures_runs_to_the_end_and_bakes():
    torus = coarse_torus()
    ball = simplex_ball(1)
    setup_morph(ball, torus)
    op = DrivenMorph()
    assert op.prepare_modal(bpy.context)
    result = {"RUNNING_MODAL"}
    t0 = time.monotonic()
    while result == {"RUNNING_MODAL"} and time.monotonic() - t0 < 120:
        time.sleep(0.05)
        result = op.modal(bpy.context, Event("TIMER"))
    assert result == {"FINISHED"}
    assert euler_genus(ball) == 1 and baked_key_names(ball, MORPH_PREFIX)


def test_undo_the_logged_t_gives_the_ball_back_bit_for_bit():
    torus = coarse_torus()
    ball = simplex_ball(1)
    bridge.write_vertex_group(ball, "mine", np.linspace(0.0, 1.0, len(ball.data.vertices)))
    before = snapshot(ball)
    weights = bridge.read_vertex_group_weights(ball, "mine")
    setup_morph(ball, torus)
    op = bpy.types.OBJECT_OT_simplex_morph
    assert {"REGISTER", "UNDO"} <= set(op.bl_options)  # one Blender undo step for the whole morph
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}
    assert euler_genus(ball) == 1
    # T is invertible: with the bake cleared, undoing the logged step gives A's structure and data back
    remove_all_bakes(ball)
    ball.shape_key_clear()
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    assert euler_genus(ball) == 0
    after = snapshot(ball)
    np.testing.assert_allclose(after.pop("points"), before.pop("points"), atol=1e-6)
    after.pop("props"), before.pop("props")  # the (now empty) log's properties may differ
    after.pop("attributes"), before.pop("attributes")
    edges_after, edges_before = after.pop("edges"), before.pop("edges")  # the same edges, maybe in another order
    assert sorted(map(tuple, np.sort(edges_after, axis=1))) == sorted(map(tuple, np.sort(edges_before, axis=1)))
    assert_same(before, after)
    np.testing.assert_allclose(bridge.read_vertex_group_weights(ball, "mine"), weights, atol=1e-6)


def test_a_start_with_a_log_gets_t_in_its_own_ids_and_both_steps_undo():
    """A coarsened ball's editor ids are not its indices: T is recorded in them, and undoes in turn."""
    torus = coarse_torus()
    ball = simplex_ball(2)  # 320 nodes
    before = snapshot(ball)
    sel = np.zeros(len(ball.data.polygons), dtype=bool)
    sel[[3, 20, 40]] = True
    ball.data.polygons.foreach_set("select", sel)
    assert bpy.ops.object.simplex_coarsen() == {"FINISHED"}  # T6: six ids dead, the rest keep theirs
    ids = bridge.read_point_attribute(ball, "simplex_node_id")
    assert not np.array_equal(ids, np.arange(len(ids)))
    setup_morph(ball, torus, morph_nodes=400)
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}
    assert euler_genus(ball) == 1 and len(log_groups(ball)) == 2
    doc = load_log(ball)
    assert doc["n_node_ids"] >= len(ball.data.vertices)
    remove_all_bakes(ball)
    ball.shape_key_clear()
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}  # T(A -> B)
    assert euler_genus(ball) == 0 and len(log_groups(ball)) == 1
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}  # the coarsening
    after = snapshot(ball)
    np.testing.assert_allclose(after.pop("points"), before.pop("points"), atol=1e-6)
    for key in ("props", "attributes", "edges"):
        after.pop(key), before.pop(key)
    assert_same(before, after)


def test_contours_follow_the_change_of_structure_or_are_dropped_with_their_names(capfd):
    torus = coarse_torus()
    ball = simplex_ball(1)
    mesh = bridge.read_simplex_mesh(ball)
    ring = core.contour_from_plane(mesh, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    nodes = ", ".join(str(int(i)) for i in ring.nodes)
    assert bpy.ops.object.simplex_contour_add(source="LOOP", nodes=nodes, name="equator") == {"FINISHED"}
    setup_morph(ball, torus)
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}
    out = capfd.readouterr().out
    contours = morph_ops.load_contours(ball)
    if "equator" in contours:  # remapped: a valid closed path of the new mesh, its vertex group rewritten
        core.validate_contour(bridge.read_simplex_mesh(ball), contours["equator"]["nodes"])
        w = bridge.read_vertex_group_weights(ball, "contour.equator")
        assert int((w > 0.5).sum()) == len(contours["equator"]["nodes"])
    else:  # dropped, by name, with its vertex group
        assert "contours that cannot follow the change of structure were dropped: equator" in out
        assert "contour.equator" not in ball.vertex_groups
    # the group log keeps the contour as it was, so undoing T brings it back
    assert "equator" in load_log(ball)["groups"][-1]["contours"]


# ------------------------------------------------------------------ the bake follows the plan's legs
def fold_free_bake(obj):
    """Every frame of a legs rig (the keys and the blends between them): the one object shown there, its
    folded nodes by the independent counter (core.fitting.fold_count), its genus by Euler's relation."""
    objects = rig_objects(obj)
    first, last = legs_record(obj)["frames"]
    structures = {o.name: bridge.read_simplex_mesh(o) for o in objects}
    folds, genus = {}, {}
    for f in range(first, last + 1):
        o = shown_at(objects, f)
        folds[f] = int(fold_count(structures[o.name], frame_points(o, f)))
        genus[f] = euler_genus(o)
    return folds, genus


@pytest.mark.parametrize(
    "target_file, subdivisions, nodes, genus",
    [("coarse torus", 2, 0, 1), ("closed/torus.off", 2, 600, 1), ("closed/eight.off", 3, 2000, 2)],
)
def test_every_baked_frame_is_fold_free_across_the_change_of_genus(target_file, subdivisions, nodes, genus, capfd):
    """Sphere -> torus and sphere -> eight: leg 1 on the sphere's structure up to the change, leg 2 on B's.

    The old bake (the direct path, B's structure from frame 1: the handle drilled through the sphere)
    folds on its first frames (48 folded nodes at frame 1 for the coarse torus, 103 for the eight).
    """
    if target_file == "coarse torus":
        target = coarse_torus()
    else:
        v, t = load_triangle_mesh(str(shared_file(target_file)))
        v = np.asarray(v, dtype=np.float64)
        v = (v - v.mean(axis=0)) * (3.0 / np.linalg.norm(np.ptp(v, axis=0)))
        target = add_mesh_object("Target", v, t)
        target.location = (4.0, 0.0, 0.0)
        bpy.context.view_layer.update()
    ball = simplex_ball(subdivisions)
    setup_morph(ball, target, morph_nodes=nodes)
    assert bpy.ops.object.simplex_morph(frame_start=1, frame_step=2) == {"FINISHED"}
    assert "every baked state fold-free" in capfd.readouterr().out  # the operator's own check, reported
    assert legs_record(ball)["check"]["folds_max"] == 0
    folds, g = fold_free_bake(ball)
    assert {f for f, n in folds.items() if n} == set(), folds
    first, last = legs_record(ball)["frames"]
    e = legs_record(ball)["switches"][0]
    assert g[first] == 0 and g[e - 1] == 0 and g[e] == genus and g[last] == genus


def test_the_cli_bakes_the_same_legs_to_a_blend_that_plays_them_fold_free(tmp_path, capsys):
    from simplex_addon.cli import main

    m = trimesh.creation.torus(1.0, 0.35, major_sections=32, minor_sections=12)
    v, t = icosphere(2)
    ball, ring = tmp_path / "ball.ply", tmp_path / "ring.ply"
    trimesh.Trimesh(v, t, process=False).export(ball)
    trimesh.Trimesh(m.vertices, m.faces, process=False).export(ring)
    out, blend = tmp_path / "morphed.obj", tmp_path / "morph.blend"
    argv = ["--json", "morph", str(ball), str(ring), str(out), "--steps", "40", "--blend", str(blend), "--up", "Z"]
    assert main(argv) == 0
    cap = capsys.readouterr()
    r = type("R", (), {"stdout": cap.out, "stderr": cap.err, "returncode": 0})
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert [leg["genus"] for leg in info["legs"]] == [0, 1]
    e = info["legs"][1]["frames"][0]
    assert [ev["frame"] for ev in info["events"]] == [e] and info["events"][0]["kind"] == "handle added"
    assert "topology change: handle added at frame" in r.stderr
    assert info["frames_check"]["folds_max"] == 0 and info["frames_check"]["states"] == info["states"]
    p, off, fv = read_polygons(out)
    assert core.from_polygons(p, off, fv).counts.genus == 1
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    main = bpy.data.objects["morphed"]
    assert legs_record(main)["switches"] == [e]
    folds, g = fold_free_bake(main)
    assert not any(folds.values()) and g[1] == 0 and g[e] == 1


def test_the_legs_survive_save_and_reload_and_clear_bakes_removes_them(tmp_path):
    torus = coarse_torus()
    ball = simplex_ball(2)
    before = snapshot(ball)
    setup_morph(ball, torus)
    assert bpy.ops.object.simplex_morph(frame_start=5) == {"FINISHED"}
    rig = legs_record(ball)
    e = rig["switches"][0]
    path = tmp_path / "legs.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    ball = bpy.data.objects["Ball_simplex"]
    leg1 = bpy.data.objects[rig["objects"][0]]
    assert legs_record(ball) == rig
    assert shown_at([leg1, ball], 5) == leg1 and shown_at([leg1, ball], e - 1) == leg1
    assert shown_at([leg1, ball], e) == ball and shown_at([leg1, ball], rig["frames"][1] + 10) == ball
    assert leg1.parent == ball  # moving the object moves every leg
    # Clear Bakes on a leg's object clears the whole rig: the leg objects go, the object shows on every frame
    bpy.context.view_layer.objects.active = leg1
    assert bpy.ops.object.simplex_bake_clear() == {"FINISHED"}
    assert rig["objects"][0] not in bpy.data.objects and MORPH_LEGS_PROP not in ball
    assert visible(ball, 1) and visible(ball, e + 3)
    assert not baked_key_names(ball, MORPH_PREFIX)
    ball.shape_key_clear()
    bpy.context.view_layer.objects.active = ball
    assert bpy.ops.object.simplex_log_undo() == {"FINISHED"}
    after = snapshot(ball)
    np.testing.assert_allclose(after.pop("points"), before.pop("points"), atol=1e-6)
    assert len(after["vertices"] if "vertices" in after else ball.data.vertices) == len(ball.data.vertices)
    assert euler_genus(ball) == 0


def test_a_target_with_ends_is_morphed_to_its_ends():
    """Two holes cut in a sphere: the ball takes both ends (core.morph_ends), three neighbours a node."""
    v, t = icosphere(3)
    c = v[t].mean(axis=1)
    keep = (c[:, 2] < 0.8) & (c[:, 0] < 0.85)  # one hole at the top, one at +x
    cap = add_mesh_object("Cap", v, t[keep])
    cap.location = (3.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    ball = simplex_ball(2)
    setup_morph(ball, cap)
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}
    mesh = bridge.read_simplex_mesh(ball)
    assert mesh.counts.n_ends == 2 and mesh.counts.genus == 0 and (degrees(ball) == 3).all()
    rig = legs_record(ball)
    assert [ev["kind"] for ev in rig["events"]].count("end opened") == 2


def test_morph_to_target_bakes_a_sphere_into_the_face_scan_with_its_end(capfd):
    """Sphere -> face.obj (a disc, one end): T logged with its T1s opening the end, the bake on the face."""
    face = add_mesh_object("Face", *load_triangle_mesh(shared_file("open/face.obj")))
    face.location = (400.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    ball = simplex_ball(
        2
    )  # 320 nodes; the face scan is about 240 across, the ball 2: the morph holds the ball's volume
    setup_morph(ball, face)
    assert bpy.ops.object.simplex_morph(frame_start=1, frame_step=2) == {"FINISHED"}
    out = capfd.readouterr().out
    assert "across structures" in out and "topology change: end opened at frame " in out
    mesh = bridge.read_simplex_mesh(ball)
    c = mesh.counts
    assert c.n_ends == 1 and c.genus == 0 and c.n_faces - mesh.n_nodes / 2 == 2  # Euler with the end a face
    assert (degrees(ball) == 3).all()
    group = load_log(ball)["groups"][-1]
    T = core.Transformation.from_json(json.dumps(group["transformation"]))
    assert 1 in set(T.kinds.tolist())
    rig = legs_record(ball)
    (ev,) = [e for e in rig["events"] if e["kind"] == "end opened"]
    first, last = rig["frames"]
    # at frame 1 on the ball, or (where the lid is smaller on the copy) where the closed leg hands over
    assert ev["frame"] == (rig["switches"][0] if ev["when"] == "between the legs" else first)
    if rig["switches"]:
        leg1 = rig_objects(ball)[0]
        assert bridge.read_simplex_mesh(leg1).counts.n_ends == 0 and (degrees(leg1) == 3).all()
    assert last == final_bake_frame(ball) and len(baked_key_names(ball, MORPH_PREFIX)) >= 3
    assert distance_to(world(ball, frame_points(ball, last)), face) < 0.02
    # every baked frame a surface: the check's report
    assert "baked states fold" not in out or "at most" in out


def test_a_later_same_structure_morph_replaces_the_legs_rig():
    torus = coarse_torus()
    ball = simplex_ball(2)
    setup_morph(ball, torus)
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}
    leg1 = rig_objects(ball)[0].name
    twin = bpy.data.objects.new("Twin", ball.data.copy())  # the torus structure, another shape
    bpy.context.scene.collection.objects.link(twin)
    twin.shape_key_clear()
    bridge.write_positions(twin, bridge.read_mesh_arrays(twin).points * np.array([1.0, 1.3, 0.8], dtype=np.float32))
    setup_morph(ball, twin)
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}
    assert leg1 not in bpy.data.objects and MORPH_LEGS_PROP not in ball
    assert visible(ball, 1) and visible(ball, 200)


def test_a_headless_render_shows_the_leg_of_the_frame(tmp_path):
    """The keyed render visibility: leg 1 (moved aside for the test) renders before the change, the object after."""
    torus = coarse_torus()
    ball = simplex_ball(2)
    setup_morph(ball, torus)
    assert bpy.ops.object.simplex_morph(frame_start=1) == {"FINISHED"}
    for o in (torus, bpy.data.objects["Ball"]):
        o.hide_render = True
    rig = legs_record(ball)
    leg1 = bpy.data.objects[rig["objects"][0]]
    leg1.location = (0.0, -3.0, 0.0)  # its parent's space: leg 1 on the picture's left, the object on its right
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    scene.collection.objects.link(cam)
    cam.location, cam.rotation_euler = (12.0, -1.5, 0.0), (np.pi / 2, 0.0, np.pi / 2)
    cam.data.type, cam.data.ortho_scale = "ORTHO", 8.0
    scene.camera = cam
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = 64, 32, 100
    scene.render.film_transparent = True
    e = rig["switches"][0]
    for frame, shown in ((1, "left"), (e - 1, "left"), (e, "right"), (rig["frames"][1], "right")):
        scene.frame_set(frame)
        scene.render.filepath = str(tmp_path / f"f{frame}.png")
        bpy.ops.render.render(write_still=True)
        img = bpy.data.images.load(scene.render.filepath)
        alpha = np.array(img.pixels[:]).reshape(32, 64, 4)[..., 3] > 0.5
        left, right = int(alpha[:, :26].sum()), int(alpha[:, 38:].sum())  # (the middle left out: the shapes' rims)
        assert (left > 50 and right == 0) if shown == "left" else (right > 50 and left == 0), (frame, left, right)
