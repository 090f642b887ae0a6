"""The "Topology" sub-panel of the Simplex sidebar tab: contours, topology operators, the log."""

from __future__ import annotations

import math

import bpy

from ... import core
from .. import bridge
from ..ops.contours import (
    OBJECT_OT_simplex_contour_add,
    OBJECT_OT_simplex_contour_move,
    OBJECT_OT_simplex_contour_remove,
    OBJECT_OT_simplex_contour_set_constraint,
    load_contours,
)
from ..ops.convert import OBJECT_OT_simplex_refresh, looks_like_simplex
from ..ops.topology import (
    OBJECT_OT_simplex_adapt,
    OBJECT_OT_simplex_coarsen,
    OBJECT_OT_simplex_connect,
    OBJECT_OT_simplex_cut,
    OBJECT_OT_simplex_log_clear,
    OBJECT_OT_simplex_log_replay,
    OBJECT_OT_simplex_log_undo,
    OBJECT_OT_simplex_refine,
    log_groups,
    log_problem,
)
from .panel import SimplexSubPanel

#: at most this many log entries are listed (the newest)
LOG_LINES = 8


def contour_rows(obj) -> list:
    """``(name, nodes, constraint, angle in degrees, end)`` per stored contour: what the panel lists."""
    return [
        (name, len(spec["nodes"]), spec["constraint"], math.degrees(spec["angle"]), spec["end"])
        for name, spec in load_contours(obj).items()
    ]


class VIEW3D_PT_simplex_topology(SimplexSubPanel, bpy.types.Panel):
    """Contours, topology operators (T3-T6, adaptive resolution) and the transformation log."""

    bl_label = "Topology"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        if not bridge.is_simplex(obj):
            if looks_like_simplex(obj):  # a simplex mesh read from a file: Refresh makes it one of ours
                layout.label(text="A simplex mesh from a file? Refresh it", icon="QUESTION")
                layout.operator(OBJECT_OT_simplex_refresh.bl_idname, icon="FILE_REFRESH", text="Refresh")
            else:
                layout.label(text="Not a simplex mesh: convert it first", icon="INFO")
            return
        # contours: a plain column (a stored dict, not a collection property: no UIList)
        box = layout.box()
        box.label(text="Contours", icon="CURVE_BEZCIRCLE")
        try:
            rows = contour_rows(obj)
        except core.SimplexError as exc:
            box.label(text=str(exc), icon="ERROR")
            rows = []
        if not rows:
            box.label(text="none")
        for name, n, kind, deg, end in rows:
            row = box.row(align=True)
            row.label(text=f"{name} ({n}{', end' if end else ''})")
            row.label(text=kind if kind == "none" else f"{kind} {deg:.1f}\u00b0")
            op = row.operator(OBJECT_OT_simplex_contour_set_constraint.bl_idname, text="", icon="CON_ROTLIMIT")
            op.name = name
            op = row.operator(OBJECT_OT_simplex_cut.bl_idname, text="", icon="SCULPTMODE_HLT")
            op.contour = name
            op = row.operator(OBJECT_OT_simplex_contour_move.bl_idname, text="", icon="ORIENTATION_GLOBAL")
            op.name = name
            op = row.operator(OBJECT_OT_simplex_contour_remove.bl_idname, text="", icon="X")
            op.name = name
        row = box.row(align=True)
        row.operator(OBJECT_OT_simplex_contour_add.bl_idname, text="Loop").source = "LOOP"
        row.operator(OBJECT_OT_simplex_contour_add.bl_idname, text="Nodes").source = "NODES"
        row.operator(OBJECT_OT_simplex_contour_add.bl_idname, text="Face").source = "FACE"

        box = layout.box()
        box.label(text="Operators (selected faces)", icon="MOD_TRIANGULATE")
        row = box.row(align=True)
        row.operator(OBJECT_OT_simplex_refine.bl_idname, text="Refine")
        row.operator(OBJECT_OT_simplex_coarsen.bl_idname, text="Coarsen")
        row = box.row(align=True)
        row.operator(OBJECT_OT_simplex_connect.bl_idname, text="Connect")
        row.operator(OBJECT_OT_simplex_adapt.bl_idname, text="Adapt")

        box = layout.box()
        groups = log_groups(obj)
        problem = log_problem(obj)
        if problem:  # stored data that does not validate: say so, never break the panel
            box.label(text=problem, icon="ERROR")
        box.label(text=f"Log: {len(groups)} steps", icon="TEXT")
        for label in groups[-LOG_LINES:]:
            box.label(text=label)
        row = box.row(align=True)
        row.operator(OBJECT_OT_simplex_log_undo.bl_idname, text="Undo Step", icon="LOOP_BACK")
        row.operator(OBJECT_OT_simplex_log_replay.bl_idname, text="Replay", icon="PLAY")
        row.operator(OBJECT_OT_simplex_log_clear.bl_idname, text="", icon="TRASH")


classes = (VIEW3D_PT_simplex_topology,)
