"""object.simplex_morph under the real bpy: a sphere takes on another object's shape, baked to shape keys."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object, assert_same, icosphere, scene_state, snapshot

from simplex_addon import core
from simplex_addon.operators import bridge
from simplex_addon.operators.bake import BAKE_PREFIX, bake_shape_keys, baked_key_names
from simplex_addon.operators.ops import morph as morph_ops
from simplex_addon.operators.ops.morph import MORPH_PREFIX


def evaluated_points(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    with bridge.evaluated_mesh(obj, dg) as me:
        return bridge.read_mesh_arrays(me).points


def simplex_object(name, v, t):
    add_mesh_object(name, v, t)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    return bpy.data.objects[name + "_simplex"]


def world_points(obj):
    m = bridge.world_matrix(obj)
    p = bridge.read_mesh_arrays(obj).points
    return p @ m[:3, :3].T + m[:3, 3]


@pytest.fixture
def sphere_and_egg():
    v, t = icosphere(3)
    a = simplex_object("Ball", v, t)
    u = v / np.linalg.norm(v, axis=1)[:, None]
    egg = v * (1.0 + 0.3 * u[:, 2:3]) * [1.0, 0.8, 1.2]  # same triangles, another shape
    b = simplex_object("Egg", egg, t)
    b.rotation_euler = (0.4, 0.0, 1.1)  # the target may sit anywhere, turned and scaled
    b.scale = (2.0, 2.0, 2.0)
    b.location = (5.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    bpy.context.view_layer.objects.active = a
    return a, b


def test_sphere_takes_on_the_targets_shape_at_its_own_volume(sphere_and_egg, capfd):
    a, b = sphere_and_egg
    s = a.simplex_solver
    s.morph_target = b
    s.morph_steps, s.morph_every = 200, 20
    a_mesh = bridge.read_simplex_mesh(a)
    v0 = core.mesh_volume(a_mesh)
    assert bpy.ops.object.simplex_morph(frame_start=1, frame_step=2) == {"FINISHED"}
    names = baked_key_names(a, MORPH_PREFIX)
    assert len(names) >= 3 and a.data.shape_keys.key_blocks[0].name == "Basis"
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, 250)  # the shot's range is left alone
    last_frame = 1 + 2 * (len(names) - 1)
    # at the last frame the mesh is the target's shape (world space: its turn and scale do not matter)
    scene.frame_set(last_frame)
    last = evaluated_points(a)
    assert core.shape_distance(last, world_points(b)) < 1e-6
    assert core.mesh_volume(a_mesh, last) == pytest.approx(v0, rel=1e-5)  # float32 shape keys
    scene.frame_set(1)
    np.testing.assert_allclose(evaluated_points(a), a_mesh.points, atol=1e-6)
    assert "morphed into Egg_simplex's shape" in capfd.readouterr().out
    # every frame, those between two keys included, holds the volume within 0.1 %
    for f in range(1, last_frame + 1):
        scene.frame_set(f)
        assert core.mesh_volume(a_mesh, evaluated_points(a)) == pytest.approx(v0, rel=1e-3), f


def test_a_captured_rest_shape_keeps_its_points_and_holds_in_a_solve():
    v, t = icosphere(3)
    u = v / np.linalg.norm(v, axis=1)[:, None]
    a = simplex_object("Lump", v * (1.0 + 0.4 * u[:, 0:1] * u[:, 1:2]) * [1.0, 0.6, 1.3], t)
    assert bpy.ops.object.simplex_capture_rest() == {"FINISHED"}
    rest = bridge.read_rest_shape(a)
    np.testing.assert_array_equal(rest.points, bridge.read_mesh_arrays(a).points)
    mesh = bridge.read_simplex_mesh(a)
    sol = core.Solver(mesh, core.SolverParams(phi_target="rest", eps_target="rest"), rest=rest)
    assert np.abs(sol.internal_force()).max() < 1e-9  # float32 positions: at rest to round-off


def test_morph_keeps_other_shape_keys_and_rebakes_its_own(sphere_and_egg):
    a, b = sphere_and_egg
    a.simplex_solver.morph_target = b
    a.simplex_solver.morph_steps, a.simplex_solver.morph_every = 200, 50
    p = bridge.read_mesh_arrays(a).points
    solve_keys = bake_shape_keys(a, np.stack([p, p * 1.1]))  # a solve bake already there
    a.shape_key_add(name="mine", from_mix=False)
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}
    first = baked_key_names(a, MORPH_PREFIX)
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}  # again: replaces its own keys only
    assert baked_key_names(a, MORPH_PREFIX) == first
    assert baked_key_names(a, BAKE_PREFIX) == solve_keys
    assert "mine" in a.data.shape_keys.key_blocks


def test_refusals_leave_the_object_untouched(sphere_and_egg):
    a, _ = sphere_and_egg
    before, state = snapshot(a), scene_state()
    with pytest.raises(RuntimeError, match="Cannot morph 'Ball_simplex': choose a Morph Target"):
        bpy.ops.object.simplex_morph()
    # another structure goes through T(A -> B) now (test_morph_any_topology.py); a target without faces is refused
    cloud = bpy.data.meshes.new("Cloud")
    cloud.vertices.add(3)
    other = bpy.data.objects.new("Cloud", cloud)
    bpy.context.scene.collection.objects.link(other)
    bpy.context.view_layer.objects.active = a
    a.simplex_solver.morph_target = other
    state = scene_state()
    with pytest.raises(RuntimeError, match="the target 'Cloud' has no faces \\(3 vertices\\)"):
        bpy.ops.object.simplex_morph()
    assert a.data.shape_keys is None and scene_state() == state
    assert_same(before, snapshot(a))


def test_sphere_into_torus_replay_the_handle_then_morph():
    """The whole workflow across topologies: T3 on a copy, replay its log on the sphere, morph."""
    import sys

    from conftest_paths import REPO

    sys.path.insert(0, str(REPO / "examples"))
    import sphere_to_torus as st

    v, t = icosphere(2)
    ball = simplex_object("Ball", v, t)
    torus = simplex_object("Torus", v, t)
    mesh = st.press_poles(bridge.read_simplex_mesh(torus))
    bridge.write_positions(torus, mesh.points)
    f1, f2 = st.opposite_faces(mesh)
    sel = np.zeros(len(torus.data.polygons), dtype=bool)
    sel[[f1, f2]] = True
    torus.data.polygons.foreach_set("select", sel)
    view_layer = bpy.context.view_layer
    view_layer.objects.active = torus
    assert bpy.ops.object.simplex_connect() == {"FINISHED"}  # T3: a handle, logged
    torus.simplex_solver.steps = 600
    assert bpy.ops.object.simplex_solve() == {"FINISHED"}
    for o in view_layer.objects:
        o.select_set(o in (ball, torus))
    view_layer.objects.active = torus
    assert bpy.ops.object.simplex_log_replay() == {"FINISHED"}  # the ball gets the same handle
    assert bridge.read_simplex_mesh(ball).counts.genus == 1
    view_layer.objects.active = ball
    ball.simplex_solver.morph_target = torus
    ball.simplex_solver.morph_steps, ball.simplex_solver.morph_every = 200, 20
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}
    scene = bpy.context.scene
    scene.frame_set(scene.frame_end)
    assert core.shape_distance(evaluated_points(ball), world_points(torus)) < 1e-5


class Event:
    """Stand-in for bpy.types.Event: only what modal() reads."""

    def __init__(self, type, value="NOTHING"):
        self.type, self.value = type, value


class DrivenMorph(morph_ops._MorphOperator):
    """The morph operator's own invoke/modal code on a plain object (reports collected)."""

    def __init__(self, steps=0, hold="OBJECT"):
        self.steps, self.hold, self.frame_start, self.frame_step, self.every = steps, hold, 1, 1, 0
        self.reports = []

    def report(self, kind, text):
        self.reports.append((set(kind), text))


def test_the_live_morph_updates_the_mesh_escape_restores_and_enter_bakes(sphere_and_egg):
    a, b = sphere_and_egg
    a.simplex_solver.morph_target = b
    original = bridge.read_positions32(a).copy()
    op = DrivenMorph(steps=20, hold="area")
    assert op.prepare_modal(bpy.context)
    assert op.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    assert op._morph.k == morph_ops.STEPS_PER_TICK
    live = bridge.read_positions32(a)
    assert np.abs(live - original).max() > 1e-4  # the viewport shows the shape on its way
    assert op.modal(bpy.context, Event("MOUSEMOVE")) == {"PASS_THROUGH"}
    assert op.modal(bpy.context, Event("ESC", "PRESS")) == {"CANCELLED"}
    np.testing.assert_array_equal(bridge.read_positions32(a), original)  # nothing changed
    assert not baked_key_names(a, MORPH_PREFIX)
    # Enter part of the way: the Basis is the start again and the states so far are baked
    op = DrivenMorph(steps=20)
    op.prepare_modal(bpy.context)
    for _ in range(3):
        op.modal(bpy.context, Event("TIMER"))
    assert op.modal(bpy.context, Event("RET", "PRESS")) == {"FINISHED"}
    np.testing.assert_array_equal(bridge.read_positions32(a), original)
    assert len(baked_key_names(a, MORPH_PREFIX)) >= 2
    assert any("stopped at step 6 of 20" in text for kinds, text in op.reports if "WARNING" in kinds)
    # to the end by itself: it lands
    op = DrivenMorph(steps=6)
    op.prepare_modal(bpy.context)
    results = [op.modal(bpy.context, Event("TIMER")) for _ in range(3)]
    assert results == [{"RUNNING_MODAL"}, {"RUNNING_MODAL"}, {"FINISHED"}]
    assert any("landed" in text and "not landed" not in text for _, text in op.reports)
