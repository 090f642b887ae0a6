"""The sidebar by task: each sub-panel draws only what applies, in an artist's words, with the paper's term in
the tooltip; presets set the solver up for common uses."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object, icosphere, simplex_ball

from simplex_addon import core
from simplex_addon.operators import bridge
from simplex_addon.operators.props.solver import PRESETS
from simplex_addon.operators.ui import solve_panel


class Layout:
    """Stand-in for a UILayout: records the properties, operators and labels drawn; accepts every other call."""

    def __init__(self, log):
        self.log = log

    def prop(self, data, name, **k):
        self.log.append(("prop", name))

    def prop_search(self, data, name, *a, **k):
        self.log.append(("prop", name))

    def operator(self, idname, **k):
        self.log.append(("op", idname))
        return type("Props", (), {})()

    def operator_menu_enum(self, idname, prop, **k):
        self.log.append(("op", idname))

    def label(self, text="", **k):
        self.log.append(("label", text))

    def __getattr__(self, name):
        return lambda *a, **k: Layout(self.log)


def drawn(panel):
    """What a sub-panel draws for the active object, or None if its poll refuses."""
    if not panel.poll(bpy.context):
        return None
    log = []
    panel.draw(type("Self", (), {"layout": Layout(log)})(), bpy.context)
    return log


def props(log):
    return {name for kind, name in log if kind == "prop"}


def simplex_object(subdivisions=2):
    return simplex_ball(subdivisions)


def test_the_sub_panels_are_split_by_task_and_only_solve_shows_for_a_plain_mesh():
    assert [p.bl_label for p in solve_panel.classes] == [
        "Solve",
        "Shape",
        "Constraints",
        "Fit",
        "Morph",
        "Joints",
        "Bake",
    ]
    add_mesh_object("Tris", *icosphere(1))
    shown = {p.bl_label: drawn(p) for p in solve_panel.classes}
    assert ("label", "Not a simplex mesh: convert it first") in shown["Solve"]
    assert shown["Fit"] is not None and ("op", "object.simplex_init_sphere") in shown["Fit"]  # data to fit to
    assert all(shown[k] is None for k in ("Shape", "Constraints", "Morph", "Joints", "Bake"))


def test_only_the_settings_that_apply_are_drawn():
    obj = simplex_object()
    s = obj.simplex_solver
    shape = props(drawn(solve_panel.VIEW3D_PT_simplex_shape))
    assert {"phi_target", "alpha_normal", "continuity", "rigidity", "eps_target", "alpha_tangent"} == shape
    s.phi_target = "flat"
    assert not {"continuity", "rigidity"} & props(drawn(solve_panel.VIEW3D_PT_simplex_shape))
    cons = props(drawn(solve_panel.VIEW3D_PT_simplex_constraints))
    assert cons == {"nail_group", "angle_group", "drag_group"}
    bridge.write_vertex_group(obj, "handle", np.ones(len(obj.data.vertices)))
    s.drag_group, s.angle_group = "handle", "handle"
    cons = props(drawn(solve_panel.VIEW3D_PT_simplex_constraints))
    assert {"drag_target", "drag_steps", "angle_min", "angle_max"} <= cons
    joints = drawn(solve_panel.VIEW3D_PT_simplex_joints)  # joint_ops and contour_ops draw its body
    assert ("op", "object.simplex_joint_add") in joints and ("op", "object.simplex_contour_add") in joints
    morph = drawn(solve_panel.VIEW3D_PT_simplex_morph)
    assert props(morph) == {"morph_target"}
    assert ("op", "object.simplex_bake_apply") not in drawn(solve_panel.VIEW3D_PT_simplex_bake)  # no bake yet
    s.drag_group = s.angle_group = ""
    bpy.ops.object.simplex_bake(steps=2, every=1)
    bake = drawn(solve_panel.VIEW3D_PT_simplex_bake)
    assert ("op", "object.simplex_bake_apply") in bake and ("op", "object.simplex_bake_clear") in bake
    assert any(kind == "label" and text.startswith("bake: frames 1-3") for kind, text in bake)


def test_every_drawn_setting_exists_and_artist_labels_keep_the_papers_term():
    obj = simplex_object()
    s = obj.simplex_solver
    s.phi_target, s.eps_target, s.angle_group, s.drag_group = "continuity", "rest", "x", "y"
    rna = bpy.types.Object.bl_rna.properties["simplex_solver"].fixed_type.properties
    drawn_names = set()
    for panel in solve_panel.classes:
        if panel is not solve_panel.VIEW3D_PT_simplex_joints:  # joint_ops draws that one, with its own settings
            drawn_names |= props(drawn(panel) or [])
    assert len(drawn_names) > 20 and drawn_names <= set(rna.keys()), drawn_names - set(rna.keys())
    for name, label, term in (
        ("alpha_tangent", "Spacing Strength", "alpha"),
        ("alpha_normal", "Shape Strength", "alpha"),
        ("beta", "Pull to Data", "beta"),
        ("gamma", "Damping", "gamma"),
        ("phi_target", "Shape Target", "phi*"),
        ("eps_target", "Spacing", "epsilon*"),
        ("rigidity", "Smoothness Reach", "rigidity"),
        ("data_range", "Reach", "range D"),
    ):
        assert rna[name].name == label and term in rna[name].description, name


def test_an_imported_simplex_mesh_gets_a_refresh_button(tmp_path):
    from simplex_addon.core import from_triangles, to_polygons

    p, off, fv, _ = to_polygons(from_triangles(*icosphere(1)))
    add_mesh_object("imported", p, (off, fv))
    log = drawn(solve_panel.VIEW3D_PT_simplex_solve)
    assert ("op", "object.simplex_refresh") in log
    from simplex_addon.operators.ui.panel import VIEW3D_PT_simplex

    log = []
    VIEW3D_PT_simplex.draw(type("Self", (), {"layout": Layout(log)})(), bpy.context)
    assert ("op", "object.simplex_refresh") in log
    from simplex_addon.operators.ui.topology_panel import VIEW3D_PT_simplex_topology

    assert ("op", "object.simplex_refresh") in drawn(VIEW3D_PT_simplex_topology)


@pytest.mark.parametrize("preset", [p[0] for p in PRESETS])
def test_every_preset_sets_what_it_names(preset):
    obj = simplex_object(1)
    assert bpy.ops.object.simplex_preset(preset=preset) == {"FINISHED"}
    values = next(p[3] for p in PRESETS if p[0] == preset)
    for name, value in values.items():
        assert getattr(obj.simplex_solver, name) == pytest.approx(value), name


def test_relax_keeps_the_size_and_inflate_blows_it_up():
    v, t = icosphere(3)
    rng = np.random.default_rng(1)
    add_mesh_object("Bumpy", v + 0.02 * rng.standard_normal(v.shape), t)
    bpy.ops.object.simplex_convert()
    obj = bpy.context.active_object
    s = bridge.read_simplex_mesh(obj)
    v0 = core.mesh_volume(s, s.points)
    bpy.ops.object.simplex_preset(preset="RELAX")
    assert bpy.ops.object.simplex_solve(steps=60) == {"FINISHED"}
    relaxed = bridge.read_simplex_mesh(obj).points
    assert core.mesh_volume(s, relaxed) == pytest.approx(v0, rel=0.03)
    bpy.ops.object.simplex_preset(preset="INFLATE")
    assert bpy.ops.object.simplex_solve(steps=30) == {"FINISHED"}
    assert core.mesh_volume(s, bridge.read_simplex_mesh(obj).points) > 1.1 * v0


def test_a_memory_preset_without_a_rest_shape_warns(capfd):
    simplex_object(1)
    assert bpy.ops.object.simplex_preset(preset="SHAPE_MEMORY") == {"FINISHED"}
    assert "Capture Rest Shape before solving" in capfd.readouterr().out
