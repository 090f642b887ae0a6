"""The deforming sub-panels of the Simplex sidebar tab, one a task: Solve, Shape, Constraints, Fit, Morph,
Joints, Bake. The Joints sub-panel's body is joint_ops' ``draw_joints`` and
contour_ops' ``draw_contour_tools`` (their owners draw them).

Labels are an artist's words; each setting's tooltip keeps the paper's term
(alpha, beta, gamma, phi*, epsilon*, rigidity). Only what applies is drawn:
the sub-panels after Solve show for simplex meshes only, Smooth's settings
only with the Smooth shape target, the Angle Group's range only with an Angle
Group (or the Angle Group target), the drag settings only with a Drag Group.
"""

from __future__ import annotations

import bpy

from .. import bridge
from ..bake import OBJECT_OT_simplex_bake_apply, OBJECT_OT_simplex_bake_clear, bake_segments, morph_legs_of
from ..ops import contours as contour_ops
from ..ops import joints as joint_ops
from ..ops.convert import OBJECT_OT_simplex_refresh, looks_like_simplex
from ..ops.joints import (
    OBJECT_OT_simplex_joint_add,
    OBJECT_OT_simplex_joint_bake,
    OBJECT_OT_simplex_joint_remove,
    load_joints,
)
from ..ops.morph import OBJECT_OT_simplex_morph
from ..ops.solve import (
    OBJECT_OT_simplex_bake,
    OBJECT_OT_simplex_capture_rest,
    OBJECT_OT_simplex_fit,
    OBJECT_OT_simplex_init_sphere,
    OBJECT_OT_simplex_show_curvature,
    OBJECT_OT_simplex_solve,
)
from ..props.solver import SOLVER_ATTR, OBJECT_OT_simplex_preset
from .panel import SimplexSubPanel


def _column(layout):
    col = layout.column()
    col.use_property_split = True
    col.use_property_decorate = False
    return col


class _SimplexOnly(SimplexSubPanel):
    """A sub-panel drawn for simplex meshes only (the Solve panel says what to do with other meshes)."""

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "MESH" and bridge.is_simplex(obj)


class VIEW3D_PT_simplex_solve(SimplexSubPanel, bpy.types.Panel):
    """Run the active simplex mesh's model: presets, how long and how fast, Solve."""

    bl_label = "Solve"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        s = getattr(obj, SOLVER_ATTR)
        if not bridge.is_simplex(obj):
            if looks_like_simplex(obj):
                layout.label(text="A simplex mesh from a file? Refresh it", icon="QUESTION")
                layout.operator(OBJECT_OT_simplex_refresh.bl_idname, icon="FILE_REFRESH", text="Refresh")
            else:
                layout.label(text="Not a simplex mesh: convert it first", icon="INFO")
            return
        layout.operator_menu_enum(OBJECT_OT_simplex_preset.bl_idname, "preset", text="Presets", icon="PRESET")
        col = _column(layout)
        col.prop(s, "steps")
        col.prop(s, "steps_per_tick")
        col.prop(s, "gamma")
        col.prop(s, "max_step")
        col.prop(s, "hold_area")
        layout.operator(OBJECT_OT_simplex_solve.bl_idname, icon="PLAY", text="Solve")
        row = layout.row(align=True)
        row.operator(OBJECT_OT_simplex_show_curvature.bl_idname, text="Show Curvature").mode = "CURVATURE"
        row.operator(OBJECT_OT_simplex_show_curvature.bl_idname, text="Show Constraints").mode = "CONSTRAINT"


class VIEW3D_PT_simplex_shape(_SimplexOnly, bpy.types.Panel):
    """The surface's own forces: the shape it is pulled toward, and the spacing of its nodes."""

    bl_label = "Shape"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        s = getattr(obj, SOLVER_ATTR)
        col = _column(layout)
        col.prop(s, "phi_target")
        col.prop(s, "alpha_normal")
        if s.phi_target == "continuity":
            col.prop(s, "continuity")
            col.prop(s, "rigidity")
        col.separator()
        col.prop(s, "eps_target")
        col.prop(s, "alpha_tangent")
        if "rest" in (s.phi_target, s.eps_target):
            col.prop(s, "memory_step")
            row = layout.row(align=True)
            row.operator(OBJECT_OT_simplex_capture_rest.bl_idname, icon="PINNED")
            has_rest = obj.data.attributes.get(bridge.ATTR_REST_PHI) is not None
            row.label(text="stored" if has_rest else "none yet", icon="CHECKMARK" if has_rest else "ERROR")


class VIEW3D_PT_simplex_constraints(_SimplexOnly, bpy.types.Panel):
    """Nodes that are pinned, given an angle, or dragged by another object."""

    bl_label = "Constraints"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        s = getattr(obj, SOLVER_ATTR)
        col = _column(layout)
        col.prop_search(s, "nail_group", obj, "vertex_groups")
        col.prop_search(s, "angle_group", obj, "vertex_groups")
        if s.angle_group or s.phi_target == "user":
            sub = col.column(align=True)
            sub.prop(s, "angle_min")
            sub.prop(s, "angle_max")
        col.prop_search(s, "drag_group", obj, "vertex_groups")
        if s.drag_group:
            col.prop(s, "drag_target")
            col.prop(s, "drag_steps")


class VIEW3D_PT_simplex_fit(SimplexSubPanel, bpy.types.Panel):
    """Fit a simplex mesh to a mesh or a point cloud (a sphere around it to start from)."""

    bl_label = "Fit"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        if not bridge.is_simplex(obj):  # any mesh can be the data: start a sphere around it
            layout.label(text="Fit a new sphere to this mesh:")
            layout.operator(OBJECT_OT_simplex_init_sphere.bl_idname, icon="MESH_UVSPHERE", text="Sphere Around")
            return
        s = getattr(obj, SOLVER_ATTR)
        col = _column(layout)
        col.prop(s, "fit_target")
        col.prop(s, "beta")
        col.prop(s, "data_range")
        col.prop(s, "attraction")
        row = layout.row(align=True)
        row.enabled = s.fit_target is not None
        row.operator(OBJECT_OT_simplex_fit.bl_idname, icon="PLAY", text="Fit")
        row.operator(OBJECT_OT_simplex_bake.bl_idname, icon="SHAPEKEY_DATA", text="Bake Fit").use_fit = True


def _morph_across(obj, target) -> bool:
    """Whether the morph goes across structures (cheap: the cached counts, no walk of the mesh)."""
    if not bridge.is_simplex(target):
        return True
    mine, _ = bridge.cached_counts(obj)
    theirs, _ = bridge.cached_counts(target)
    return mine is None or theirs is None or mine["nodes"] != theirs["nodes"]


class VIEW3D_PT_simplex_morph(_SimplexOnly, bpy.types.Panel):
    """Take on the shape of another mesh: of the same structure directly, of any other through T(A -> B)."""

    bl_label = "Morph"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        s = getattr(obj, SOLVER_ATTR)
        col = _column(layout)
        col.prop(s, "morph_target")
        if s.morph_target is not None:
            col.prop(s, "morph_hold")
            col.prop(s, "morph_steps")
            col.prop(s, "morph_every")
            if _morph_across(obj, s.morph_target):
                col.prop(s, "morph_nodes")
                layout.label(text="Another structure: T(A -> B) by a fit, logged", icon="INFO")
        row = layout.row()
        row.enabled = s.morph_target is not None
        row.operator(OBJECT_OT_simplex_morph.bl_idname, icon="SHAPEKEY_DATA")
        _draw_morph_legs(layout, obj)


def _draw_morph_legs(layout, obj):
    """The last morph across structures: its legs' objects and frames, where and when the structure changes."""
    main, record = morph_legs_of(obj)
    if record is None:
        return
    box = layout.box()
    objects, switches = record.get("objects", []), record.get("switches", [])
    first, last = record.get("frames", [None, None])
    bounds = [first] + list(switches) + [None]
    for i, name in enumerate(objects):
        end = (bounds[i + 1] - 1) if bounds[i + 1] is not None else last
        box.label(text=f"Leg {i + 1}: {name}, frames {bounds[i]}-{end}", icon="OBJECT_DATA")
    for ev in record.get("events", []):
        box.label(text=f"Frame {ev['frame']}: {ev['kind']} ({ev['when']})", icon="MOD_MESHDEFORM")
    check = record.get("check")
    if check:
        folds, crossings = check.get("folds_max"), check.get("intersections_max")
        ok = not folds and not crossings
        text = (
            f"Every frame valid ({check['states']} states)"
            if ok
            else f"{check['folded_states']} folded, {check['intersecting_states']} crossing of {check['states']}"
        )
        box.label(text=text, icon="CHECKMARK" if ok else "ERROR")


def draw_joints_default(layout, context):
    """The Joints sub-panel's body when joint_ops does not draw it itself."""
    obj = context.active_object
    for j in load_joints(obj):
        row = layout.row(align=True)
        row.label(text=f"{j['name']}: {j['moving']} / {j['reference']}", icon="CON_KINEMATIC")
        row.operator(OBJECT_OT_simplex_joint_remove.bl_idname, text="", icon="X").name = j["name"]
    row = layout.row(align=True)
    row.operator_context = "INVOKE_DEFAULT"
    row.operator(OBJECT_OT_simplex_joint_add.bl_idname, icon="ADD")
    row.operator(OBJECT_OT_simplex_joint_bake.bl_idname, icon="SHAPEKEY_DATA")


class VIEW3D_PT_simplex_joints(_SimplexOnly, bpy.types.Panel):
    """Hinges made of contours, posed with armature bones (drawn by joint_ops and contour_ops)."""

    bl_label = "Joints"

    def draw(self, context):
        layout = self.layout
        tools = getattr(contour_ops, "draw_contour_tools", None)
        if tools is not None:  # the contours a joint is made of
            tools(layout.box(), context)
        draw = getattr(joint_ops, "draw_joints", None) or draw_joints_default
        draw(layout, context)


class VIEW3D_PT_simplex_bake(_SimplexOnly, bpy.types.Panel):
    """Record solves and fits as shape keys from the current frame; apply or clear the bakes."""

    bl_label = "Bake"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        s = getattr(obj, SOLVER_ATTR)
        col = _column(layout)
        col.prop(s, "bake_every")
        sub = col.row()
        sub.active = s.fit_target is not None  # fit bakes only
        sub.prop(s, "bake_relax_folds")
        row = layout.row(align=True)
        row.operator(OBJECT_OT_simplex_bake.bl_idname, text="Bake Solve", icon="SHAPEKEY_DATA").use_fit = False
        sub = row.row(align=True)
        sub.enabled = s.fit_target is not None
        sub.operator(OBJECT_OT_simplex_bake.bl_idname, text="Bake Fit").use_fit = True
        segments = bake_segments(obj.data.shape_keys)
        for prefix, (start, step, m, _) in sorted(segments.items(), key=lambda kv: kv[1][0]):
            layout.label(
                text=f"{prefix.replace('simplex_', '')}: frames {start}-{start + step * (m - 1)}", icon="KEYFRAME"
            )
        if segments:
            row = layout.row(align=True)
            row.operator(OBJECT_OT_simplex_bake_apply.bl_idname, text="Apply Final Shape").frame = "FINAL"
            row.operator_context = "INVOKE_DEFAULT"  # Clear Bakes asks first
            row.operator(OBJECT_OT_simplex_bake_clear.bl_idname, text="", icon="TRASH")


#: in drawing order, after their parent VIEW3D_PT_simplex
classes = (
    VIEW3D_PT_simplex_solve,
    VIEW3D_PT_simplex_shape,
    VIEW3D_PT_simplex_constraints,
    VIEW3D_PT_simplex_fit,
    VIEW3D_PT_simplex_morph,
    VIEW3D_PT_simplex_joints,
    VIEW3D_PT_simplex_bake,
)
