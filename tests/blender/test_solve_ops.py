"""Solve, fit, bake, rest shape and curvature colours under the real bpy (no mocks).

modal() is driven with a stand-in event (``.type``, ``.value``) on a plain
subclass of the operators' shared mixin, prepared by the same
``prepare_modal`` that ``invoke`` uses (in the background ``invoke`` runs
``execute`` and timers never fire: BLENDER_NOTES.md).
"""

from __future__ import annotations

import bmesh
import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object, icosphere, simplex_ball

import simplex_addon
from simplex_addon import core
from simplex_addon.core import fitting
from simplex_addon.operators import bridge
from simplex_addon.operators.ops import solve as solve_ops


# ------------------------------------------------------------------ helpers
def simplex_object(subdivisions=2, scale=(1.0, 1.0, 1.0), noise=0.0, name="Ball", seed=0):
    return simplex_ball(subdivisions, name, scale=scale, node_noise=noise, seed=seed)


def positions(obj):
    return bridge.read_positions32(obj)


def core_run(obj, steps, setup=None):
    """The core solver run directly on the object's current mesh, with the object's settings."""
    solver = core.Solver(bridge.read_simplex_mesh(obj), solve_ops.solver_params(obj.simplex_solver))
    if setup is not None:
        setup(solver)
    solver.step(steps)
    return solver.points.astype(np.float32)


class Event:
    """Stand-in for bpy.types.Event: only what modal() reads."""

    def __init__(self, type, value="NOTHING"):
        self.type = type
        self.value = value


class DrivenSolve(solve_ops._SolverOperator):
    """The solve operator's own invoke/modal code on a plain object (reports collected)."""

    def __init__(self, fit=False, steps=0):
        self.use_fit = fit
        self.verb = "fit" if fit else "solve"
        self.steps = steps
        self.reports = []

    def report(self, kind, text):
        self.reports.append((set(kind), text))


def evaluated_points(obj):
    with bridge.evaluated_mesh(obj, bpy.context.evaluated_depsgraph_get()) as me:
        return bridge.read_mesh_arrays(me).points


# ------------------------------------------------------------------ execute
def test_execute_runs_the_core_solver_exactly():
    obj = simplex_object(noise=0.02)
    s = obj.simplex_solver
    s.steps, s.alpha_normal, s.gamma, s.rigidity = 25, 0.2, 0.4, 2
    before = positions(obj)
    expect = core_run(obj, 25)
    assert bpy.ops.object.simplex_solve() == {"FINISHED"}
    after = positions(obj)
    np.testing.assert_array_equal(after, expect)  # same arrays in, same arithmetic: float32-identical
    assert np.abs(after - before).max() > 1e-3  # and it did move
    # the operator's own Steps overrides the setting
    expect = core_run(obj, 3)
    bpy.ops.object.simplex_solve(steps=3)
    np.testing.assert_array_equal(positions(obj), expect)


def test_solve_keeps_everything_of_the_user():
    obj = simplex_object(noise=0.01)
    bpy.ops.object.simplex_capture_rest()
    bridge.write_vertex_group(obj, "mine", np.linspace(0, 1, len(obj.data.vertices)))
    bridge.write_point_attributes(obj.data, {"my_float": np.arange(len(obj.data.vertices), dtype=float)})
    attrs = sorted(a.name for a in obj.data.attributes)
    rest = bridge.read_rest_shape(obj)
    obj.simplex_solver.steps = 10
    bpy.ops.object.simplex_solve()
    assert sorted(a.name for a in obj.data.attributes) == attrs
    assert [g.name for g in obj.vertex_groups] == ["mine"]
    np.testing.assert_allclose(
        bridge.read_vertex_group_weights(obj, "mine"), np.linspace(0, 1, len(obj.data.vertices)), atol=1e-6
    )
    again = bridge.read_rest_shape(obj)
    np.testing.assert_array_equal(again.phi, rest.phi)
    np.testing.assert_array_equal(bridge.read_point_attribute(obj, "my_float"), np.arange(len(obj.data.vertices)))
    assert bridge.is_simplex(obj)


# ------------------------------------------------------------------ modal
def test_modal_timer_advances_and_escape_restores_exactly():
    obj = simplex_object(noise=0.02)
    obj.simplex_solver.steps_per_tick = 2
    original = positions(obj)
    expect2, expect4 = core_run(obj, 2), core_run(obj, 4)
    op = DrivenSolve(steps=50)
    assert op.prepare_modal(bpy.context)
    assert op.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    assert op._session.solver.step_count == 2
    np.testing.assert_array_equal(positions(obj), expect2)  # written back on the tick
    assert op.modal(bpy.context, Event("MOUSEMOVE")) == {"PASS_THROUGH"}
    assert op.modal(bpy.context, Event("ESC", "RELEASE")) == {"PASS_THROUGH"}  # only a press cancels
    op.modal(bpy.context, Event("TIMER"))
    np.testing.assert_array_equal(positions(obj), expect4)
    assert op.modal(bpy.context, Event("ESC", "PRESS")) == {"CANCELLED"}
    np.testing.assert_array_equal(positions(obj), original)  # bit for bit
    # right-click cancels too
    op = DrivenSolve(steps=50)
    op.prepare_modal(bpy.context)
    op.modal(bpy.context, Event("TIMER"))
    assert op.modal(bpy.context, Event("RIGHTMOUSE", "PRESS")) == {"CANCELLED"}
    np.testing.assert_array_equal(positions(obj), original)


def test_modal_enter_keeps_and_it_ends_after_steps():
    obj = simplex_object(noise=0.02)
    expect = core_run(obj, 3)
    op = DrivenSolve(steps=50)
    op.prepare_modal(bpy.context)
    for _ in range(3):
        op.modal(bpy.context, Event("TIMER"))
    assert op.modal(bpy.context, Event("RET", "PRESS")) == {"FINISHED"}
    np.testing.assert_array_equal(positions(obj), expect)
    assert any("3 steps, residual" in text for _, text in op.reports)
    # left-click keeps as well; a solve of 4 steps at 3 per tick ends by itself after 4
    obj.simplex_solver.steps_per_tick = 3
    expect = core_run(obj, 4)
    op = DrivenSolve(steps=4)
    op.prepare_modal(bpy.context)
    assert op.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    assert op.modal(bpy.context, Event("TIMER")) == {"FINISHED"}
    assert op._session.solver.step_count == 4
    np.testing.assert_array_equal(positions(obj), expect)
    op = DrivenSolve(steps=10)
    op.prepare_modal(bpy.context)
    op.modal(bpy.context, Event("TIMER"))
    assert op.modal(bpy.context, Event("LEFTMOUSE", "PRESS")) == {"FINISHED"}


def test_modal_stops_cleanly_when_the_object_leaves_object_mode():
    obj = simplex_object(noise=0.02)
    op = DrivenSolve(steps=50)
    op.prepare_modal(bpy.context)
    op.modal(bpy.context, Event("TIMER"))
    kept = positions(obj)
    bpy.ops.object.mode_set(mode="EDIT")  # the modal passes Tab through
    assert op.modal(bpy.context, Event("TIMER")) == {"FINISHED"}
    assert any(k == {"WARNING"} and "stopped at step 1" in t and "left Object Mode" in t for k, t in op.reports)
    bpy.ops.object.mode_set(mode="OBJECT")
    np.testing.assert_array_equal(positions(obj), kept)


def test_invoke_in_background_runs_execute():
    obj = simplex_object(noise=0.02)
    obj.simplex_solver.steps = 7
    expect = core_run(obj, 7)
    assert bpy.ops.object.simplex_solve("INVOKE_DEFAULT") == {"FINISHED"}
    np.testing.assert_array_equal(positions(obj), expect)


# ------------------------------------------------------------------ constraints
def test_nailed_group_nodes_do_not_move():
    obj = simplex_object(noise=0.03)
    n = len(obj.data.vertices)
    w = np.zeros(n)
    w[::7] = 1.0
    w[3] = 0.25  # any weight > 0 nails
    bridge.write_vertex_group(obj, "pins", w)
    s = obj.simplex_solver
    s.nail_group, s.steps = "pins", 30
    before = positions(obj)
    bpy.ops.object.simplex_solve()
    after = positions(obj)
    pinned = w > 0
    np.testing.assert_array_equal(after[pinned], before[pinned])
    assert np.linalg.norm(after[~pinned] - before[~pinned], axis=1).min() > 0


def test_angle_group_gives_user_angles_as_the_core_does():
    obj = simplex_object(subdivisions=2)
    n = len(obj.data.vertices)
    w = np.zeros(n)
    w[:40] = np.linspace(0.2, 1.0, 40)
    bridge.write_vertex_group(obj, "crease", w)
    s = obj.simplex_solver
    s.angle_group, s.angle_min, s.angle_max, s.steps = "crease", 0.1, 0.9, 20
    lo, hi = s.angle_min, s.angle_max  # float32 round trip of the properties
    idx = np.flatnonzero(w > 0)
    vals = lo + bridge.read_vertex_group_weights(obj, "crease")[idx] * (hi - lo)
    expect = core_run(obj, 20, lambda sv: sv.set_phi_target("user", idx, vals))
    bpy.ops.object.simplex_solve()
    np.testing.assert_array_equal(positions(obj), expect)
    # the nodes of a sharper target angle stick out: the user angle acts
    plain = simplex_object(subdivisions=2, name="Plain")
    plain.simplex_solver.steps = 20
    bpy.ops.object.simplex_solve()
    r_user = np.linalg.norm(positions(obj)[idx], axis=1).mean()
    r_plain = np.linalg.norm(positions(plain)[idx], axis=1).mean()
    assert r_user > r_plain + 0.01


def test_drag_group_follows_the_drag_target():
    obj = simplex_object(subdivisions=2)
    pts = bridge.read_mesh_arrays(obj).points
    n = len(pts)
    top = pts[:, 2] > 0.8  # a cap
    w = np.where(top, 1.0, 0.0)
    bridge.write_vertex_group(obj, "handle", w)
    obj.location = (1.0, 0.0, 0.0)
    bpy.ops.object.empty_add(location=(0, 0, 0))
    empty = bpy.context.active_object
    centroid_world = pts[top].mean(axis=0) + np.array([1.0, 0.0, 0.0])
    empty.location = tuple(centroid_world + np.array([0.0, 0.0, 0.5]))
    bpy.context.view_layer.objects.active = obj
    bpy.context.view_layer.update()
    s = obj.simplex_solver
    s.drag_group, s.drag_target, s.drag_steps, s.steps = "handle", empty, 5, 12
    before = positions(obj)
    bpy.ops.object.simplex_solve()
    after = positions(obj)
    # the cap arrived: its original positions lifted by 0.5, every node (weight 1)
    np.testing.assert_allclose(after[top], before[top] + np.float32([0, 0, 0.5]), atol=1e-6)
    # and the rest of the surface followed upward
    assert (after[~top, 2] - before[~top, 2]).mean() > 0.01
    assert n == len(after)


# ------------------------------------------------------------------ rest shape
def test_rest_shape_survives_save_reopen_and_shape_memory_brings_it_back(tmp_path):
    obj = simplex_object(subdivisions=2, scale=(1.4, 1.0, 0.7), name="Egg")
    shape = positions(obj).astype(np.float64)
    assert bpy.ops.object.simplex_capture_rest() == {"FINISHED"}
    rest = core.capture_rest_shape(bridge.read_simplex_mesh(obj))
    path = str(tmp_path / "rest.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Egg_simplex"]
    stored = bridge.read_rest_shape(obj)
    np.testing.assert_allclose(stored.eps, rest.eps, atol=1e-6)  # float32 attributes
    np.testing.assert_allclose(stored.phi, rest.phi, atol=1e-6)
    # perturb, then shape memory (phi* and eps* from the stored rest) pulls it back
    rng = np.random.default_rng(3)
    bridge.write_positions(obj, shape + 0.03 * rng.standard_normal(shape.shape))
    err_before = np.linalg.norm(positions(obj) - shape, axis=1).mean()
    s = obj.simplex_solver
    s.phi_target, s.eps_target, s.steps = "rest", "rest", 300
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.simplex_solve() == {"FINISHED"}
    err_after = np.linalg.norm(positions(obj) - shape, axis=1).mean()
    assert err_after < 0.3 * err_before, (err_before, err_after)


def test_rest_target_without_capture_or_after_an_edit_is_an_error():
    obj = simplex_object(subdivisions=1)
    obj.simplex_solver.phi_target = "rest"
    before = positions(obj)
    with pytest.raises(RuntimeError, match="Cannot solve 'Ball_simplex': 'Ball_simplex' has no rest shape"):
        bpy.ops.object.simplex_solve()
    np.testing.assert_array_equal(positions(obj), before)
    bpy.ops.object.simplex_capture_rest()
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    bm.faces.ensure_lookup_table()
    bmesh.ops.delete(bm, geom=[bm.faces[0]], context="FACES_ONLY")  # a hole: one face fewer
    bmesh.update_edit_mesh(obj.data)
    bpy.ops.object.mode_set(mode="OBJECT")
    with pytest.raises(
        RuntimeError,
        match=r"captured on 80 vertices, 120 edges, 42 faces; the mesh now has "
        r"80 vertices, 120 edges, 41 faces: capture it again",
    ):
        bpy.ops.object.simplex_solve()


# ------------------------------------------------------------------ fit
def test_init_sphere_and_fit_pull_a_sphere_onto_an_ellipsoid():
    v, t = icosphere(3)
    target = add_mesh_object("Egg", v * np.array([1.6, 1.0, 0.6]), t)
    target.location = (2.0, -1.0, 0.5)
    bpy.context.view_layer.update()
    assert bpy.ops.object.simplex_init_sphere(subdivisions=2, shape="sphere", scale=1.2) == {"FINISHED"}
    obj = bpy.context.active_object
    assert obj.name == "Egg_fit" and bridge.is_simplex(obj) and len(obj.data.vertices) == 320
    assert obj.simplex_solver.fit_target == target
    world = v * np.array([1.6, 1.0, 0.6]) + np.array([2.0, -1.0, 0.5])
    data = fitting.MeshTarget(world, t)
    d_before = data.closest(positions(obj))[1].mean()
    s = obj.simplex_solver
    s.steps, s.beta, s.data_range, s.alpha_normal = 150, 0.5, 20.0, 0.15
    assert bpy.ops.object.simplex_fit() == {"FINISHED"}
    d_after = data.closest(positions(obj))[1].mean()
    assert d_after < 0.25 * d_before, (d_before, d_after)


def test_fit_to_a_point_cloud_in_another_frame():
    # a mesh without faces is a point cloud; the objects' matrices are applied
    v, _ = icosphere(3)
    cloud_mesh = bpy.data.meshes.new("Cloud")
    cloud_mesh.from_pydata((v * np.array([1.3, 1.0, 0.8])).tolist(), [], [])
    cloud = bpy.data.objects.new("Cloud", cloud_mesh)
    bpy.context.scene.collection.objects.link(cloud)
    cloud.location = (0.0, 0.0, 1.0)
    obj = simplex_object(subdivisions=2, scale=(1.2, 1.2, 1.2))
    obj.location = (0.0, 0.0, 1.0)
    obj.scale = (0.5, 0.5, 0.5)  # object space is twice the world's size
    bpy.context.view_layer.update()
    s = obj.simplex_solver
    s.fit_target, s.steps, s.beta, s.data_range = cloud, 120, 0.5, 20.0
    local = v * np.array([1.3, 1.0, 0.8]) * 2.0  # the cloud in the simplex object's space
    data = fitting.PointCloudTarget(local)
    d_before = data.closest(positions(obj))[1].mean()
    assert bpy.ops.object.simplex_fit() == {"FINISHED"}
    d_after = data.closest(positions(obj))[1].mean()
    assert d_after < 0.5 * d_before, (d_before, d_after)


# ------------------------------------------------------------------ bake
def test_bake_frames_show_the_solver_states():
    obj = simplex_object(noise=0.02)
    before = positions(obj)
    states = [before]
    solver = core.Solver(bridge.read_simplex_mesh(obj), solve_ops.solver_params(obj.simplex_solver))
    for _ in range(3):
        solver.step(4)
        states.append(solver.points.astype(np.float32))
    assert bpy.ops.object.simplex_bake(steps=12, every=4, frame_start=5, frame_step=2) == {"FINISHED"}
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, 250)  # the shot's range is left alone
    for k, state in enumerate(states):
        scene.frame_set(5 + 2 * k)
        np.testing.assert_allclose(evaluated_points(obj), state, atol=1e-6)
    np.testing.assert_array_equal(positions(obj), before)  # the mesh itself is the start
    # a fit bakes the same way, from the settings' steps and every
    target = add_mesh_object("T", *icosphere(2))
    bpy.context.view_layer.objects.active = obj
    s = obj.simplex_solver
    s.fit_target, s.steps, s.bake_every = target, 6, 3
    assert bpy.ops.object.simplex_bake(use_fit=True) == {"FINISHED"}
    assert len(obj.data.shape_keys.key_blocks) == 1 + 3  # Basis and the re-bake's keys only
    assert (scene.frame_start, scene.frame_end) == (1, 250)


def test_bake_with_fewer_steps_than_every_is_an_error():
    obj = simplex_object(subdivisions=1)
    with pytest.raises(RuntimeError, match=r"steps \(3\) is less than bake every \(5\)"):
        bpy.ops.object.simplex_bake(steps=3, every=5)
    assert obj.data.shape_keys is None


# ------------------------------------------------------------------ colours
def test_curvature_colors_follow_the_mean_curvature():
    obj = simplex_object(subdivisions=2, noise=0.03)
    assert bpy.ops.object.simplex_show_curvature(mode="CURVATURE") == {"FINISHED"}
    mesh = obj.data
    attr = mesh.attributes[bridge.ATTR_CURVATURE_COLOR]
    assert (attr.domain, attr.data_type) == ("POINT", "FLOAT_COLOR")
    assert mesh.color_attributes.active_color_name == bridge.ATTR_CURVATURE_COLOR
    col = np.empty(4 * len(mesh.vertices), dtype=np.float32)
    attr.data.foreach_get("color", col)
    col = col.reshape(-1, 4)
    s = bridge.read_simplex_mesh(obj)
    h = core.local_geometry(s.points, s.neighbors).mean_curvature
    # convex nodes redder than blue, concave ones bluer than red
    assert ((col[:, 0] > col[:, 2]) == (h > 0))[np.abs(h) > 1e-3 * np.abs(h).max()].all()
    np.testing.assert_allclose(col, solve_ops.curvature_colors(h), atol=1e-6)


def test_constraint_colors_mark_nailed_nodes():
    obj = simplex_object(subdivisions=1)
    w = np.zeros(len(obj.data.vertices))
    w[:5] = 1.0
    bridge.write_vertex_group(obj, "pins", w)
    obj.simplex_solver.nail_group = "pins"
    bpy.ops.object.simplex_show_curvature(mode="CONSTRAINT")
    col = np.empty(4 * len(obj.data.vertices), dtype=np.float32)
    obj.data.attributes[bridge.ATTR_CURVATURE_COLOR].data.foreach_get("color", col)
    col = col.reshape(-1, 4)
    np.testing.assert_allclose(col[:5], [solve_ops.KIND_COLORS["nailed"]] * 5)
    np.testing.assert_allclose(col[5:], [solve_ops.KIND_COLORS["continuity"]] * (len(w) - 5))


# ------------------------------------------------------------------ bad input
def test_non_simplex_mesh_is_refused_and_left_alone(ico):
    obj = add_mesh_object("Ico", *ico)
    before = positions(obj)
    for op in (
        bpy.ops.object.simplex_solve,
        bpy.ops.object.simplex_capture_rest,
        bpy.ops.object.simplex_bake,
        bpy.ops.object.simplex_show_curvature,
    ):
        with pytest.raises(RuntimeError, match=r"Error: Cannot .*'Ico'.*not a simplex mesh: 12 vertices"):
            op()
    np.testing.assert_array_equal(positions(obj), before)
    assert obj.data.shape_keys is None and bridge.ATTR_REST_PHI not in obj.data.attributes


def test_fit_target_missing_or_not_a_mesh():
    obj = simplex_object(subdivisions=1)
    with pytest.raises(RuntimeError, match="Error: Cannot fit 'Ball_simplex': no Fit Target"):
        bpy.ops.object.simplex_fit()
    bpy.ops.object.empty_add()
    empty = bpy.context.active_object
    bpy.context.view_layer.objects.active = obj
    obj.simplex_solver.fit_target = empty  # Python assignment skips the pointer's poll
    with pytest.raises(RuntimeError, match="Fit Target 'Empty' is a empty, not a mesh"):
        bpy.ops.object.simplex_fit()
    obj.simplex_solver.fit_target = obj
    with pytest.raises(RuntimeError, match="Fit Target 'Ball_simplex' is the object being fitted"):
        bpy.ops.object.simplex_fit()


def test_out_of_range_parameters_are_reported_by_name():
    obj = simplex_object(subdivisions=1)
    s = obj.simplex_solver
    s.alpha_tangent = 0.9  # the property clamps
    assert s.alpha_tangent == 0.5
    before = positions(obj)
    s["alpha_tangent"] = 0.9  # an ID property does not (scripts, other files)
    with pytest.raises(
        RuntimeError, match=r"Error: Cannot solve 'Ball_simplex': alpha_tangent must be in \[0.0, 0.5\]"
    ):
        bpy.ops.object.simplex_solve()
    s.alpha_tangent = 0.3
    s["gamma"] = -1.0
    with pytest.raises(RuntimeError, match=r"gamma must be in \[0.0, 1.0\]"):
        bpy.ops.object.simplex_fit()
    s.gamma = 0.3
    s["rigidity"] = 50
    with pytest.raises(RuntimeError, match=r"rigidity must be in \[1, 10\]; got 50"):
        bpy.ops.object.simplex_bake(steps=5, every=1)
    s.rigidity = 1
    s["angle_max"] = 4.0
    s.angle_group = ""
    s.phi_target = "user"
    with pytest.raises(RuntimeError, match=r"angle_max must be in \(-180, 180\) degrees"):
        bpy.ops.object.simplex_solve()
    np.testing.assert_array_equal(positions(obj), before)


def test_missing_vertex_groups_and_drag_without_target():
    obj = simplex_object(subdivisions=1)
    s = obj.simplex_solver
    s.nail_group = "nope"
    with pytest.raises(RuntimeError, match=r"'Ball_simplex' has no vertex group 'nope' \(groups: none\)"):
        bpy.ops.object.simplex_solve()
    s.nail_group = ""
    bridge.write_vertex_group(obj, "handle", np.r_[np.ones(4), np.zeros(76)])
    s.drag_group = "handle"
    with pytest.raises(RuntimeError, match="Drag Group 'handle' has 4 nodes but no Drag Target is set"):
        bpy.ops.object.simplex_solve()


def test_poll_without_an_active_mesh():
    with pytest.raises(RuntimeError, match="poll"):
        bpy.ops.object.simplex_solve()
    bpy.ops.object.empty_add()
    with pytest.raises(RuntimeError, match="poll"):
        bpy.ops.object.simplex_fit()


# ------------------------------------------------------------------ registration
def test_unregister_removes_the_settings_and_register_restores_them():
    obj = simplex_object(subdivisions=1)
    obj.simplex_solver.steps = 5
    simplex_addon.unregister()
    try:
        assert not hasattr(bpy.types.Object, "simplex_solver")
        for name in (
            "OBJECT_OT_simplex_solve",
            "OBJECT_OT_simplex_fit",
            "OBJECT_OT_simplex_bake",
            "VIEW3D_PT_simplex_solve",
            "SIMPLEX_PG_solver",
        ):
            assert not hasattr(bpy.types, name), name
    finally:
        simplex_addon.register()
    assert bpy.ops.object.simplex_solve() == {"FINISHED"}
    assert obj.simplex_solver.steps == 5  # the stored values come back with the property
    assert bpy.types.VIEW3D_PT_simplex_solve.bl_parent_id == "VIEW3D_PT_simplex"
    for op in (bpy.types.OBJECT_OT_simplex_solve, bpy.types.OBJECT_OT_simplex_fit, bpy.types.OBJECT_OT_simplex_bake):
        assert {"REGISTER", "UNDO"} <= set(op.bl_options)  # one solve, one undo step


def test_panel_draws_only_settings_that_exist():
    # the panel cannot be drawn headless (no region); check every name it draws instead
    import inspect
    import re

    from simplex_addon.operators.ui import solve_panel

    src = inspect.getsource(solve_panel)  # every sub-panel of the deforming tasks
    names = set(re.findall(r'prop(?:_search)?\(s, "(\w+)"', src))
    assert len(names) > 15
    props = bpy.types.Object.bl_rna.properties["simplex_solver"].fixed_type.properties
    assert names <= set(props.keys()), names - set(props.keys())


def test_fit_target_poll_offers_meshes_but_not_the_object_itself():
    obj = simplex_object(subdivisions=1)
    other = add_mesh_object("Other", *icosphere(0))
    bpy.ops.object.empty_add()
    from simplex_addon.operators.props.solver import _poll_fit_target

    s = obj.simplex_solver
    assert _poll_fit_target(s, other) and not _poll_fit_target(s, obj)
    assert not _poll_fit_target(s, bpy.context.active_object)


def test_solve_after_a_bake_warns_that_shape_keys_show(capfd):
    obj = simplex_object(noise=0.02)
    bpy.ops.object.simplex_bake(steps=4, every=2)
    bpy.ops.object.simplex_solve(steps=2)
    out = capfd.readouterr().out
    assert "has 3 shape keys besides the Basis" in out
    # the Basis got the solved positions, like the mesh
    co = np.empty(3 * len(obj.data.vertices), dtype=np.float32)
    obj.data.shape_keys.reference_key.data.foreach_get("co", co)
    np.testing.assert_array_equal(co.reshape(-1, 3), positions(obj))


def test_a_converted_open_mesh_keeps_its_ends_as_contours_and_its_area_in_a_default_solve():
    v, t = icosphere(3)
    keep = v[t].mean(axis=1)[:, 2] > 0.0
    used = np.unique(t[keep])
    remap = np.full(len(v), -1)
    remap[used] = np.arange(len(used))
    add_mesh_object("Cap", v[used], remap[t[keep]])
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    obj = bpy.data.objects["Cap_simplex"]
    assert "contour.end.0" in obj.vertex_groups
    from simplex_addon.operators.ops.contours import load_contours

    stored = load_contours(obj)
    assert list(stored) == ["end.0"] and stored["end.0"]["end"] and stored["end.0"]["constraint"] == "curvature"
    mesh = bridge.read_simplex_mesh(obj)
    a0 = core.mesh_area(mesh)
    obj.simplex_solver.steps = 1000
    assert bpy.ops.object.simplex_solve() == {"FINISHED"}
    assert core.mesh_area(mesh, positions(obj)) == pytest.approx(a0, rel=0.01)


def test_solve_keeps_a_converted_scans_area_and_hold_area_lets_it_go():
    """A converted open scan: its ends become contours, and a default Solve keeps its area.

    Curvature continuity smooths the face's detail away (1.0 % of its area in 100 steps, 2.4 %
    in 300 with the rim driven); Hold Area scales it back after every step, and off it lets go.
    """
    from simplex_addon.core.io import load_triangle_mesh
    from tests.conftest import shared_file

    v, t = load_triangle_mesh(shared_file("open/face.obj"))
    add_mesh_object("Face", v, t)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    obj = bpy.data.objects["Face_simplex"]
    assert [g.name for g in obj.vertex_groups if g.name.startswith("contour.end.")] == ["contour.end.0"]
    mesh = bridge.read_simplex_mesh(obj)
    start = positions(obj).astype(np.float64)
    a0 = core.mesh_area(mesh, start)
    obj.simplex_solver.steps = 300
    assert bpy.ops.object.simplex_solve() == {"FINISHED"}
    held = positions(obj).astype(np.float64)
    assert core.mesh_area(mesh, held) == pytest.approx(a0, rel=1e-3)
    assert core.shape_distance(held, start) > 1e-4  # it did smooth
    bridge.write_positions(obj, start)
    obj.simplex_solver.hold_area = False
    assert bpy.ops.object.simplex_solve() == {"FINISHED"}
    assert core.mesh_area(mesh, positions(obj).astype(np.float64)) < 0.99 * a0


def _memory_op(name):
    obj = simplex_object(subdivisions=2, name=name)
    assert bpy.ops.object.simplex_capture_rest() == {"FINISHED"}
    s = obj.simplex_solver
    s.phi_target, s.eps_target, s.steps = "rest", "rest", 8
    op = DrivenSolve(fit=False, steps=8)
    assert op.prepare_modal(bpy.context)
    assert op._memory_pending
    return obj, op


def test_a_modal_shape_memory_solve_prepares_its_factor_before_any_step():
    """The stiffness is factorised in a worker thread, the status saying so, before any step."""
    obj, op = _memory_op("Memo")
    solver = op._session.solver
    assert op.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    job = op._memory_job
    assert job is not None and job["thread"].name == "simplex-shape-memory"
    job["thread"].join(60)
    assert op.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}  # collects the factor
    assert solver.step_count == 0 and solver._newton is not None and solver._newton._lu  # built, no step
    assert not op._memory_pending
    assert op.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    assert solver.step_count >= 1
    assert op.modal(bpy.context, Event("RET", "PRESS")) == {"FINISHED"}


def test_esc_while_shape_memory_is_prepared_leaves_the_mesh_as_it_was():
    obj, op = _memory_op("MemoEsc")
    before = positions(obj).copy()
    assert op.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    job = op._memory_job
    assert op.modal(bpy.context, Event("ESC", "PRESS")) == {"CANCELLED"}
    job["thread"].join(60)  # the factor is dropped with the session
    assert op._session.solver.step_count == 0
    assert np.array_equal(positions(obj), before)
