"""Metamorphosis (SIMPLEX_MATH.md section 7): the active simplex mesh takes on another's shape.

The core (:func:`core.morph`) gives every node the target's shape parameters as
its rest shape and lets shape memory carry the mesh there, holding its volume
or area; this operator bakes the evolution as shape keys ``simplex_morph.*``
(the solver's own bakes and the user's keys are left alone).
"""

from __future__ import annotations

import bpy
import numpy as np

from .. import core
from . import bridge
from .bake import bake_shape_keys
from .mesh_ops import poll_mesh_object
from .solve_settings import SOLVER_ATTR

MORPH_PREFIX = "simplex_morph"


def target_points_in(obj, target, target_mesh) -> np.ndarray:
    """The target's node positions in ``obj``'s object space (world through both transforms)."""
    to_local = np.linalg.inv(bridge.world_matrix(obj)) @ bridge.world_matrix(target)
    p = target_mesh.points
    return p @ to_local[:3, :3].T + to_local[:3, 3]


class OBJECT_OT_simplex_morph(bpy.types.Operator):
    """Morph the active simplex mesh into the Morph Target's shape and bake it as shape keys"""

    bl_idname = "object.simplex_morph"
    bl_label = "Morph to Target"
    bl_options = {"REGISTER", "UNDO"}

    frame_start: bpy.props.IntProperty(name="Frame Start", default=1, description="Frame of the start shape")
    frame_step: bpy.props.IntProperty(name="Frame Step", default=1, min=1, description="Frames between states")

    @classmethod
    def poll(cls, context):
        return poll_mesh_object(cls, context)

    def execute(self, context):
        obj = context.active_object
        s = getattr(obj, SOLVER_ATTR)
        target = s.morph_target
        if target is None:
            self.report({"ERROR"}, f"Cannot morph {obj.name!r}: choose a Morph Target in the Deform panel")
            return {"CANCELLED"}
        wm = context.window_manager
        n_rec = -(-s.morph_steps // s.morph_every)
        wm.progress_begin(0, n_rec)
        try:
            mesh = bridge.read_simplex_mesh(obj)
            goal = bridge.read_simplex_mesh(target)
            # the target's shape seen from this object's space (the core checks the structures)
            goal = core.SimplexMesh(target_points_in(obj, target, goal), goal.neighbors,
                                    goal.corner_faces, goal.face_is_end)
            res = core.morph(
                mesh, goal, steps=s.morph_steps, record_every=s.morph_every, hold=s.morph_hold,
                callback=lambda k, state: wm.progress_update(k // s.morph_every) and False,
            )
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot morph {obj.name!r} into {target.name!r}: {exc}")
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        names = bake_shape_keys(obj, res.states, frame_start=self.frame_start, frame_step=self.frame_step,
                                prefix=MORPH_PREFIX)
        scene = context.scene
        scene.frame_start = self.frame_start
        scene.frame_end = self.frame_start + self.frame_step * (len(names) - 1)
        held = {"volume": "volume held", "area": "area held", "target": "grown to the target's size",
                "none": "size free"}[s.morph_hold]
        state = "landed" if res.converged else "not landed"
        msg = (f"{obj.name}: morphed into {target.name}'s shape in {res.steps} steps ({state}, shape distance "
               f"{res.distance:.2e}, {held}, size error {res.size_error:.1e}); {len(names)} states baked to frames "
               f"{scene.frame_start}-{scene.frame_end}")
        if res.warnings:
            self.report({"WARNING"}, msg + "; " + "; ".join(res.warnings))
        else:
            self.report({"INFO"}, msg)
        return {"FINISHED"}


classes = (OBJECT_OT_simplex_morph,)
