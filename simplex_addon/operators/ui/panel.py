"""The "Simplex" tab of the 3D viewport's sidebar."""

from __future__ import annotations

import bpy

from .. import bridge
from ..ops.convert import (
    OBJECT_OT_simplex_convert,
    OBJECT_OT_simplex_refresh,
    OBJECT_OT_simplex_to_triangles,
    counts_text,
    looks_like_simplex,
)
from ..props.settings import CONVERT_OPTIONS, SETTINGS_ATTR, draw_convert_options, draw_triangles_options


class SimplexSubPanel:
    """What the Simplex tab's sub-panels share: placement, closed by default, mesh objects only."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Simplex"
    bl_parent_id = "VIEW3D_PT_simplex"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "MESH"


class VIEW3D_PT_simplex(bpy.types.Panel):
    """Convert meshes to simplex meshes and back; show the active simplex mesh's counts."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Simplex"
    bl_label = "Simplex Mesh"

    def draw(self, context):
        layout = self.layout
        settings = getattr(context.scene, SETTINGS_ATTR)
        obj = context.active_object

        box = layout.box()
        if obj is None or obj.type != "MESH":
            box.label(text="No active mesh", icon="INFO")
        elif bridge.is_simplex(obj):
            # cached counts only: never recompute a big mesh on redraw
            counts, fresh = bridge.cached_counts(obj)
            col = box.column(align=True)
            col.label(text=obj.name, icon="MESH_ICOSPHERE")
            if counts:
                for key in ("nodes", "faces", "ends", "genus"):
                    row = col.row()
                    row.label(text=key.capitalize())
                    row.label(text=str(counts[key]))
            if not fresh or context.mode != "OBJECT":
                col.label(text="Edited since counted", icon="ERROR")
            col.operator(OBJECT_OT_simplex_refresh.bl_idname, icon="FILE_REFRESH", text="Refresh")
        elif looks_like_simplex(obj):  # brought in from a file: every vertex has three neighbours
            box.label(text=f"{obj.name}: a simplex mesh from a file?", icon="QUESTION")
            box.label(text=f"{len(obj.data.vertices)} nodes, {len(obj.data.polygons)} faces")
            box.operator(OBJECT_OT_simplex_refresh.bl_idname, icon="FILE_REFRESH", text="Refresh: Use as Simplex")
        else:
            box.label(text=f"{obj.name}: not a simplex mesh", icon="MESH_DATA")
            box.label(text=f"{len(obj.data.vertices)} vertices, {len(obj.data.polygons)} faces")

        draw_convert_options(layout, settings, "convert_original")
        op = layout.operator(OBJECT_OT_simplex_convert.bl_idname, icon="MESH_ICOSPHERE", text="Convert")
        for name in CONVERT_OPTIONS:
            setattr(op, name, getattr(settings, name))
        op.original = settings.convert_original

        layout.separator()
        draw_triangles_options(layout, settings, "triangles_method")
        op = layout.operator(OBJECT_OT_simplex_to_triangles.bl_idname, icon="MESH_DATA", text="To Triangles")
        op.method = settings.triangles_method
        op.fan_centers = settings.fan_centers
        op.dual_centers = settings.dual_centers


def counts_label(obj) -> str:
    """The panel's counts line for an object, from the cache (for tests and tooltips)."""
    counts, fresh = bridge.cached_counts(obj)
    if counts is None:
        return ""
    return counts_text(counts) + ("" if fresh else " (edited since counted)")


classes = (VIEW3D_PT_simplex,)
