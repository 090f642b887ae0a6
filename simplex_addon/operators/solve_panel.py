"""The "Deform" sub-panel of the Simplex sidebar tab: solver, constraints, fit, bake."""

from __future__ import annotations

import bpy

from . import bridge
from .panel import SimplexSubPanel
from .solve_ops import (
    OBJECT_OT_simplex_bake,
    OBJECT_OT_simplex_capture_rest,
    OBJECT_OT_simplex_fit,
    OBJECT_OT_simplex_init_sphere,
    OBJECT_OT_simplex_show_curvature,
    OBJECT_OT_simplex_solve,
)
from .joint_ops import (
    OBJECT_OT_simplex_joint_add,
    OBJECT_OT_simplex_joint_bake,
    OBJECT_OT_simplex_joint_remove,
    load_joints,
)
from .morph_ops import OBJECT_OT_simplex_morph
from .solve_settings import SOLVER_ATTR


def _settings_box(layout, title, icon, settings, names):
    """A titled box with the settings ``names`` in split layout; returns the box for its buttons."""
    box = layout.box()
    box.label(text=title, icon=icon)
    col = box.column()
    col.use_property_split = True
    col.use_property_decorate = False
    for name in names:
        col.prop(settings, name)
    return box


class VIEW3D_PT_simplex_solve(SimplexSubPanel, bpy.types.Panel):
    """Deform the active simplex mesh: solver parameters, constraints, fitting, baking."""

    bl_label = "Deform"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        s = getattr(obj, SOLVER_ATTR)
        if not bridge.is_simplex(obj):
            layout.label(text="Not a simplex mesh: convert it first", icon="INFO")
        col = layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        col.prop(s, "alpha_tangent")
        col.prop(s, "alpha_normal")
        col.prop(s, "gamma")
        col.prop(s, "max_step")
        col.prop(s, "phi_target")
        sub = col.column()
        sub.enabled = s.phi_target == "continuity"
        sub.prop(s, "continuity")
        sub.prop(s, "rigidity")
        col.prop(s, "eps_target")
        col.prop(s, "steps")
        col.prop(s, "steps_per_tick")

        box = layout.box()
        box.label(text="Constraints", icon="CON_PIVOT")
        col = box.column()
        col.use_property_split = True
        col.use_property_decorate = False
        col.prop_search(s, "nail_group", obj, "vertex_groups")
        col.prop_search(s, "angle_group", obj, "vertex_groups")
        sub = col.column(align=True)
        sub.prop(s, "angle_min")
        sub.prop(s, "angle_max")
        col.prop_search(s, "drag_group", obj, "vertex_groups")
        col.prop(s, "drag_target")
        col.prop(s, "drag_steps")
        row = box.row(align=True)
        row.operator(OBJECT_OT_simplex_capture_rest.bl_idname, icon="PINNED")
        has_rest = obj.data.attributes.get(bridge.ATTR_REST_PHI) is not None
        row.label(text="stored" if has_rest else "none", icon="CHECKMARK" if has_rest else "BLANK1")

        layout.operator(OBJECT_OT_simplex_solve.bl_idname, icon="PLAY", text="Solve")

        box = _settings_box(layout, "Fit", "SNAP_FACE", s, ("fit_target", "beta", "data_range", "attraction"))
        row = box.row(align=True)
        row.operator(OBJECT_OT_simplex_init_sphere.bl_idname, icon="MESH_UVSPHERE", text="Sphere Around")
        row.operator(OBJECT_OT_simplex_fit.bl_idname, icon="PLAY", text="Fit")

        box = _settings_box(layout, "Morph", "MOD_SIMPLEDEFORM", s,
                            ("morph_target", "morph_hold", "morph_steps", "morph_every"))
        box.operator(OBJECT_OT_simplex_morph.bl_idname, icon="SHAPEKEY_DATA")

        box = layout.box()
        box.label(text="Joints", icon="BONE_DATA")
        for j in load_joints(obj):
            row = box.row(align=True)
            row.label(text=f"{j['name']}: {j['moving']} / {j['reference']}", icon="CON_KINEMATIC")
            row.operator(OBJECT_OT_simplex_joint_remove.bl_idname, text="", icon="X").name = j["name"]
        row = box.row(align=True)
        row.operator_context = "INVOKE_DEFAULT"
        row.operator(OBJECT_OT_simplex_joint_add.bl_idname, icon="ADD")
        row.operator(OBJECT_OT_simplex_joint_bake.bl_idname, icon="SHAPEKEY_DATA")

        box = _settings_box(layout, "Bake and Show", "SHAPEKEY_DATA", s, ("bake_every",))
        row = box.row(align=True)
        row.operator(OBJECT_OT_simplex_bake.bl_idname, text="Bake Solve").use_fit = False
        row.operator(OBJECT_OT_simplex_bake.bl_idname, text="Bake Fit").use_fit = True
        row = box.row(align=True)
        row.operator(OBJECT_OT_simplex_show_curvature.bl_idname, text="Curvature").mode = "CURVATURE"
        row.operator(OBJECT_OT_simplex_show_curvature.bl_idname, text="Constraints").mode = "CONSTRAINT"
