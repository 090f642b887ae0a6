"""Metamorphosis (SIMPLEX_MATH.md section 7): the active simplex mesh takes on another's shape.

The core (:func:`core.morph`) gives every node the target's shape parameters as
its rest shape and lets shape memory carry the mesh there, holding its volume
or area; this operator bakes the evolution as shape keys ``simplex_morph.*``
(the solver's own bakes and the user's keys are left alone).
"""

from __future__ import annotations

import bpy
import numpy as np

from ... import core
from .. import bridge
from ..bake import bake_frame_property, bake_shape_keys, bake_start_frame, finish_bake_range
from ..base import poll_mesh_object
from ..props.solver import SOLVER_ATTR
from ..store import MORPH_PREFIX
from .solve import TimerModal, _set_status


def target_points_in(obj, target, target_mesh) -> np.ndarray:
    """The target's node positions in ``obj``'s object space (world through both transforms)."""
    to_local = np.linalg.inv(bridge.world_matrix(obj)) @ bridge.world_matrix(target)
    p = target_mesh.points
    return p @ to_local[:3, :3].T + to_local[:3, 3]


HOLD_ITEMS = [
    ("OBJECT", "Object's Setting", "The Hold of the object's Morph settings"),
    ("volume", "Volume", "Keep this object's enclosed volume while its shape changes"),
    ("area", "Area", "Keep this object's surface area while its shape changes"),
    ("target", "Target's Size", "Grow (or shrink) from this object's volume into the target's"),
    ("none", "Nothing", "Let the size follow the shape (no correction)"),
]
#: Path steps per timer tick of the interactive morph.
STEPS_PER_TICK = 2


class _MorphOperator(TimerModal):
    """The morph operator's code: ``execute`` (synchronous), ``invoke`` and ``modal`` (live)."""

    bl_options = {"REGISTER", "UNDO"}

    steps: bpy.props.IntProperty(
        name="Steps",
        default=0,
        min=0,
        soft_max=2000,
        description="Steps from this shape to the target's (0: the object's Morph Steps)",
    )
    hold: bpy.props.EnumProperty(
        name="Hold", items=HOLD_ITEMS, default="OBJECT", description="What stays constant along the morph"
    )
    every: bpy.props.IntProperty(
        name="Every",
        default=0,
        min=0,
        soft_max=500,
        description="Record a shape key at least every k steps (0: the object's Morph Every); the path itself "
        "needs no damping or weights, so steps, hold and this are all it takes",
    )
    frame_start: bake_frame_property("frame_start")
    frame_step: bake_frame_property("frame_step")
    extend_range: bake_frame_property("extend_range")

    @classmethod
    def poll(cls, context):
        return poll_mesh_object(cls, context)

    # ------------------------------------------------------------------ shared
    def _begin(self, context):
        """The core Morph for the active object, or None (reported)."""
        obj = context.active_object
        s = getattr(obj, SOLVER_ATTR)
        target = s.morph_target
        if target is None:
            self.report({"ERROR"}, f"Cannot morph {obj.name!r}: choose a Morph Target in the Deform panel")
            return None
        try:
            mesh = self.read_simplex(obj)
            goal = self.read_simplex(target)
            # the target's shape seen from this object's space (the core checks the structures)
            goal = core.SimplexMesh(
                target_points_in(obj, target, goal), goal.neighbors, goal.corner_faces, goal.face_is_end
            )
            hold = s.morph_hold if self.hold == "OBJECT" else self.hold
            steps = self.steps if self.steps > 0 else s.morph_steps
            every = self.every if self.every > 0 else s.morph_every
            m = core.Morph(mesh, goal, steps=steps, record_every=every, hold=hold)
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot morph {obj.name!r} into {target.name!r}: {exc}")
            return None
        self._obj, self._target_name, self._hold = obj, target.name, hold
        self._start_frame = bake_start_frame(self, context.scene)
        return m

    def _bake(self, context, m):
        obj = self._obj
        res = m.result()
        first = self._start_frame
        names = bake_shape_keys(obj, res.states, frame_start=first, frame_step=self.frame_step, prefix=MORPH_PREFIX)
        frames = finish_bake_range(self, context.scene, first, first + self.frame_step * (len(names) - 1))
        held = {
            "volume": "volume held",
            "area": "area held",
            "target": "grown to the target's size",
            "none": "size free",
        }[self._hold]
        state = "landed" if res.converged else "not landed"
        msg = (
            f"{obj.name}: morphed into {self._target_name}'s shape in {res.steps} steps ({state}, shape distance "
            f"{res.distance:.2e}, {held}, size error {res.size_error:.1e}); {len(names)} states baked to "
            f"{frames}"
        )
        if res.warnings:
            self.report({"WARNING"}, msg + "; " + "; ".join(res.warnings))
        else:
            self.report({"INFO"}, msg)
        return {"FINISHED"}

    # ------------------------------------------------------------------ synchronous
    def execute(self, context):
        m = self._begin(context)
        if m is None:
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, m.steps)
        try:
            while not m.done:
                m.step()
                wm.progress_update(m.k)
        except core.SimplexError as exc:
            return self.refuse(exc, f"Cannot morph {self._obj.name!r} into {self._target_name!r}")
        finally:
            wm.progress_end()
        return self._bake(context, m)

    # ------------------------------------------------------------------ interactive (TimerModal)
    def prepare_modal(self, context) -> bool:
        """The modal state without the window manager's timer and handler (tests drive ``modal`` with it)."""
        m = self._begin(context)
        if m is None:
            return False
        self._morph = m
        self._original = bridge.read_positions32(self._obj)
        self._buffer = np.empty_like(self._original)
        self._timer = None
        _set_status(context, self._status())
        return True

    def _status(self):
        m = self._morph
        return (
            f"Simplex morph: step {m.k}/{m.steps}, shape distance {m.distance:.2e}"
            "   Enter/LMB: keep and bake   Esc/RMB: cancel"
        )

    def _tick(self, context):
        m = self._morph
        try:
            obj_mode = self._obj.mode
        except ReferenceError:
            self.report({"WARNING"}, "Simplex morph stopped: the object was deleted")
            return self._end(context, keep=False, restore=False)
        if obj_mode != "OBJECT":
            self.report({"WARNING"}, f"Simplex morph stopped: {self._obj.name!r} left Object Mode")
            return self._end(context, keep=False)
        try:
            m.step(STEPS_PER_TICK)
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot morph {self._obj.name!r}: {exc}")
            return self._end(context, keep=False)
        np.copyto(self._buffer, m.state, casting="same_kind")
        bridge.write_positions(self._obj, self._buffer)  # live: the Basis shows the shape
        _set_status(context, self._status())
        if m.done:
            return self._end(context, keep=True)
        return {"RUNNING_MODAL"}

    def _end(self, context, keep: bool, restore: bool = True):
        self._stop_timer(context)
        if not restore:
            return {"CANCELLED"}
        # the Basis goes back to the start shape either way: a kept morph lives in its shape keys
        bridge.write_positions(self._obj, self._original)
        if not keep:
            self.report({"INFO"}, f"{self._obj.name}: morph cancelled, original positions restored")
            return {"CANCELLED"}
        return self._bake(context, self._morph)


class OBJECT_OT_simplex_morph(_MorphOperator, bpy.types.Operator):
    """Morph the active simplex mesh into the Morph Target's shape and bake it as shape keys (interactive: Enter keeps and bakes, Esc cancels)"""  # noqa: E501  (the tooltip: one line)

    bl_idname = "object.simplex_morph"
    bl_label = "Morph to Target"


classes = (OBJECT_OT_simplex_morph,)
