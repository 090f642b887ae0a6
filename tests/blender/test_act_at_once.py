"""Buttons that would act at once with defaults ask first; a zero move says nothing moved; Clear Log says what
it cleared."""

from __future__ import annotations

import bpy
import numpy as np
from blender_helpers import simplex_ball

from simplex_addon import core
from simplex_addon.operators import bridge
from simplex_addon.operators.bake import OBJECT_OT_simplex_bake_clear
from simplex_addon.operators.ops.contours import (
    OBJECT_OT_simplex_contour_move,
    OBJECT_OT_simplex_contour_set_constraint,
)
from simplex_addon.operators.ops.topology import OBJECT_OT_simplex_cut, OBJECT_OT_simplex_log_clear


def ball():
    return simplex_ball(2)


class WindowManager:
    """Records which dialog an operator's invoke asks for."""

    def __init__(self):
        self.asked = []

    def invoke_props_dialog(self, op, **k):
        self.asked.append("dialog")
        return {"RUNNING_MODAL"}

    def invoke_confirm(self, op, event, **k):
        self.asked.append("confirm")
        return {"RUNNING_MODAL"}


def test_cut_set_constraint_move_clear_log_and_clear_bakes_ask_first():
    # headless, invoke runs execute; a window's invoke is the class's own: call it with a stand-in window manager
    for cls, kind in (
        (OBJECT_OT_simplex_cut, "dialog"),
        (OBJECT_OT_simplex_contour_set_constraint, "dialog"),
        (OBJECT_OT_simplex_contour_move, "dialog"),
        (OBJECT_OT_simplex_log_clear, "confirm"),
        (OBJECT_OT_simplex_bake_clear, "confirm"),
    ):
        wm = WindowManager()
        context = type("C", (), {"window_manager": wm})()
        assert cls.invoke(object(), context, None) == {"RUNNING_MODAL"}, cls.bl_idname
        assert wm.asked == [kind], cls.bl_idname


def test_a_zero_move_reports_that_nothing_moved(capfd):
    obj = ball()
    ring = core.contour_from_plane(bridge.read_simplex_mesh(obj), [0, 0, 0], [0, 0, 1]).nodes
    bpy.ops.object.simplex_contour_add(name="eq", nodes=",".join(map(str, ring)))
    before = bridge.read_positions32(obj).copy()
    capfd.readouterr()
    assert bpy.ops.object.simplex_contour_move(name="eq") == {"CANCELLED"}
    assert "contour 'eq' not moved (Translate and Angle are zero)" in capfd.readouterr().out
    np.testing.assert_array_equal(bridge.read_positions32(obj), before)


def test_clear_log_reports_what_it_cleared(capfd):
    obj = ball()
    capfd.readouterr()
    assert bpy.ops.object.simplex_log_clear() == {"CANCELLED"}
    assert "no topology log to clear" in capfd.readouterr().out
    obj.data.polygons.foreach_set("select", np.eye(1, len(obj.data.polygons), 0, dtype=bool).ravel())
    assert bpy.ops.object.simplex_refine() == {"FINISHED"}
    capfd.readouterr()
    assert bpy.ops.object.simplex_log_clear() == {"FINISHED"}
    out = capfd.readouterr().out
    assert "topology log cleared (1 step; node and face ids removed, the mesh is unchanged)" in out
