"""Articulated joints in Blender: contours as hinges, exposed as armature bones, baked to shape keys.

Storage (kept in the .blend): the mesh custom property ``simplex_joints``, a
list of ``{"name", "moving", "reference", "axis_offset", "bone"}`` (contour
names as in ``simplex_contours``; the hinge runs from the moving contour's node
``axis_offset`` to the one halfway round, so it follows the contour through
topology edits), and the object property
``simplex_joint_armature`` pointing at the armature object
``<object>_joints`` whose bone per joint sits at the crease's centre, pointing
at the moving side, its local X axis along the hinge. Turning a bone about
its X axis (pose mode, keyframes as usual) turns the joint; `Bake Joints`
samples the bones' angles frame by frame, poses the mesh with
:func:`core.pose_joints` and bakes the result as shape keys
``simplex_joint.*`` (the user's keys and the other bakes are left alone).
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import bpy
import numpy as np
from bpy.props import IntProperty, StringProperty
from mathutils import Vector

from .. import core
from . import bridge
from .bake import bake_shape_keys
from .contour_ops import GROUP_PREFIX, load_contours, poll_simplex_object
from .solve_ops import solver_params
from .solve_settings import SOLVER_ATTR

PROP_JOINTS = "simplex_joints"  # on the Mesh
PROP_ARMATURE = "simplex_joint_armature"  # on the Object: the armature object
JOINT_PREFIX = "simplex_joint"


_JOINT_KEYS = {"name": str, "moving": str, "reference": str, "axis_offset": int, "bone": str}


def joint_problem(obj) -> str:
    """What is wrong with the stored joints ("" if they validate)."""
    raw = obj.data.get(PROP_JOINTS)
    if raw is None:
        return ""
    try:
        items = raw.to_list() if hasattr(raw, "to_list") else list(raw)
    except TypeError:
        return f"{obj.name!r}: {PROP_JOINTS!r} is a {type(raw).__name__}, not a list of joints"
    for k, j in enumerate(items):
        if not hasattr(j, "keys"):
            return f"{obj.name!r}: joint {k} is a {type(j).__name__}, not a joint"
        for key, kind in _JOINT_KEYS.items():
            if not isinstance(j.get(key), kind) or isinstance(j.get(key), bool):
                return f"{obj.name!r}: joint {k}: {key!r} is {'missing' if key not in j else repr(j[key])}"
    return ""


def load_joints(obj, strict: bool = False) -> list:
    """The stored joints; damaged entries are left out (``strict``: a damaged store raises).

    Raises
    ------
    core.ParameterError
        With ``strict``, stored joints that do not validate (see :func:`joint_problem`).
    """
    problem = joint_problem(obj)
    if problem:
        if strict:
            raise core.ParameterError(f"the stored joints are damaged: {problem}; remove the {PROP_JOINTS!r} property")
        raw = obj.data.get(PROP_JOINTS)
        try:
            items = raw.to_list() if hasattr(raw, "to_list") else list(raw)
        except TypeError:
            return []
        return [dict(j) for j in items if hasattr(j, "keys") and all(
            isinstance(j.get(k), t) and not isinstance(j.get(k), bool) for k, t in _JOINT_KEYS.items())]
    raw = obj.data.get(PROP_JOINTS)
    return [dict(j) for j in (raw.to_list() if hasattr(raw, "to_list") else raw or [])]


def save_joints(obj, joints: list) -> None:
    obj.data[PROP_JOINTS] = [
        {"name": j["name"], "moving": j["moving"], "reference": j["reference"],
         "axis_offset": int(j["axis_offset"]), "bone": j["bone"]}
        for j in joints
    ]


def axis_nodes(nodes, offset: int) -> tuple:
    """The hinge's two nodes on a contour: node ``offset`` and the one halfway round."""
    k = int(offset) % len(nodes)
    return int(nodes[k]), int(nodes[(k + len(nodes) // 2) % len(nodes)])


def core_joints(obj, joints: list) -> list:
    """The stored joints as :class:`core.Joint` (their contours read from the mesh)."""
    contours = load_contours(obj)
    out = []
    for j in joints:
        for key in ("moving", "reference"):
            if j[key] not in contours:
                raise core.ContourError(f"joint {j['name']!r}: its {key} contour {j[key]!r} is gone")
        moving = contours[j["moving"]]["nodes"]
        out.append(core.Joint(core.Contour(moving), core.Contour(contours[j["reference"]]["nodes"]),
                              axis_nodes(moving, j["axis_offset"]), j["name"]))
    return out


def _contour_name(text: str) -> str:
    return text[len(GROUP_PREFIX):] if text.startswith(GROUP_PREFIX) else text


def stored_armature(context, obj):
    """The object's joint armature as stored, checked (None if there is none).

    An armature unlinked from the scene is linked back into the object's
    collections (edit mode needs it in the view layer).

    Returns
    -------
    (bpy.types.Object or None, str)
        The armature and a note for the user ("" if nothing was done).

    Raises
    ------
    core.ParameterError
        The stored pointer names something that is not an armature.
    """
    arm = obj.get(PROP_ARMATURE)
    if arm is None:
        return None, ""
    if not isinstance(arm, bpy.types.Object):
        raise core.ParameterError(f"{obj.name!r}: its {PROP_ARMATURE!r} property is a {type(arm).__name__}, "
                                  "not an armature object; delete the property to start the joints' armature anew")
    if arm.type != "ARMATURE":
        raise core.ParameterError(f"{obj.name!r}: its joint armature {arm.name!r} is a {arm.type.lower()} object, not "
                                  f"an armature; delete the {PROP_ARMATURE!r} property or point it at the armature")
    note = ""
    if arm.name not in context.view_layer.objects:
        for coll in list(obj.users_collection) or [context.scene.collection]:
            if arm.name not in coll.objects:
                coll.objects.link(arm)
        note = f"the joint armature {arm.name!r} was not in the scene: linked it back"
    return arm, note


def joint_armature(context, obj):
    """The object's joint armature (checked, linked back if it was unlinked), made if missing.

    Returns
    -------
    (bpy.types.Object, str)
        The armature and a note for the user.
    """
    arm, note = stored_armature(context, obj)
    if arm is not None:
        return arm, note
    data = bpy.data.armatures.new(obj.name + "_joints")
    arm = bpy.data.objects.new(obj.name + "_joints", data)
    for coll in list(obj.users_collection) or [context.collection]:
        coll.objects.link(arm)
    arm.matrix_world = obj.matrix_world.copy()
    arm.show_in_front = True
    obj[PROP_ARMATURE] = arm
    return arm, ""


@contextmanager
def armature_edit(context, arm):
    """The armature's edit bones for a block; the user's active object and selection come back after."""
    view_layer = context.view_layer
    active, selected = view_layer.objects.active, list(context.selected_objects)
    view_layer.objects.active = arm
    try:
        with context.temp_override(active_object=arm, object=arm):
            bpy.ops.object.mode_set(mode="EDIT")
        try:
            yield arm.data.edit_bones
        finally:
            with context.temp_override(active_object=arm, object=arm):
                bpy.ops.object.mode_set(mode="OBJECT")
    finally:
        view_layer.objects.active = active
        for o in selected:
            o.select_set(True)


def add_bone(context, arm, name, head, tail, x_axis, parent: str = "") -> str:
    """An edit bone from ``head`` to ``tail`` whose local X axis is ``x_axis`` (armature space).

    ``parent``: the bone it follows (a joint further along a chain follows the one it sits beyond).
    """
    with armature_edit(context, arm) as bones:
        eb = bones.new(name)
        if parent:
            eb.parent = bones[parent]
        eb.head, eb.tail = Vector(head), Vector(tail)
        y = np.asarray(tail, dtype=float) - np.asarray(head, dtype=float)
        eb.align_roll(Vector(np.cross(x_axis, y)))  # Z = X x Y: the roll that puts X on the hinge
        bone = eb.name
    pb = arm.pose.bones[bone]
    pb.rotation_mode = "XYZ"  # the angle is rotation_euler.x; other axes are ignored by the bake
    return bone


def bone_angle(pose_bone) -> float:
    """The bone's turn about its own X axis (the twist part of its pose rotation)."""
    q = pose_bone.matrix_basis.to_quaternion()
    return 2.0 * math.atan2(q.x, q.w)


class OBJECT_OT_simplex_joint_add(bpy.types.Operator):
    """Make a joint from two contours: the Moving one turns by half the angle, the Reference one holds"""

    bl_idname = "object.simplex_joint_add"
    bl_label = "Add Joint"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Name", default="joint")
    moving: StringProperty(name="Moving Contour", description="The crease (a contour's name or its vertex group)")
    reference: StringProperty(name="Reference Contour", description="Holds still; bounds the relaxed band")
    axis_offset: IntProperty(
        name="Axis Node", default=0, min=0,
        description="The hinge runs from this node of the moving contour to the one halfway round",
    )

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        obj = context.active_object
        layout.prop(self, "name")
        layout.prop_search(self, "moving", obj, "vertex_groups")
        layout.prop_search(self, "reference", obj, "vertex_groups")
        layout.prop(self, "axis_offset")

    def execute(self, context):
        obj = context.active_object
        moving, reference = _contour_name(self.moving), _contour_name(self.reference)
        try:
            joints = load_joints(obj, strict=True)
            if any(j["name"] == self.name for j in joints):
                raise core.ParameterError(f"a joint named {self.name!r} exists; pick another name")
            contours = load_contours(obj)
            for key, cname in (("moving", moving), ("reference", reference)):
                if cname not in contours:
                    have = ", ".join(contours) or "none"
                    raise core.ContourError(f"no {key} contour {cname!r} (contours: {have})")
            spec = {"name": self.name, "moving": moving, "reference": reference,
                    "axis_offset": self.axis_offset, "bone": ""}
            mesh = bridge.read_simplex_mesh(obj)
            (joint,) = core_joints(obj, [spec])
            reg = core.joint_regions(mesh, joint)
            # the joint this one sits beyond (the last such): its bone carries this one's
            parent = ""
            for other, jt in zip(joints, core_joints(obj, joints)):
                if core.joint_regions(mesh, jt).moving_side[reg.crease].all():
                    parent = other["bone"]
            head, tail, x_axis = core.joint_bone(mesh, joint, reg)
            arm, note = joint_armature(context, obj)
            if parent and parent not in arm.data.bones:
                raise core.ParameterError(f"the armature {arm.name!r} lost bone {parent!r} of the joint this one "
                                          "sits beyond")
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot add joint to {obj.name!r}: {exc}")
            return {"CANCELLED"}
        if note:
            self.report({"WARNING"}, note)
        spec["bone"] = add_bone(context, arm, self.name, head, tail, x_axis, parent=parent)
        save_joints(obj, joints + [spec])
        self.report({"INFO"}, f"{obj.name}: joint {self.name!r} ({int(reg.moving_side.sum())} nodes turn, "
                              f"{int(reg.band.sum())} relax), bone {spec['bone']!r} of {arm.name}")
        return {"FINISHED"}


class OBJECT_OT_simplex_joint_remove(bpy.types.Operator):
    """Remove a joint and its bone"""

    bl_idname = "object.simplex_joint_remove"
    bl_label = "Remove Joint"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Name")

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def execute(self, context):
        obj = context.active_object
        joints = load_joints(obj)
        keep = [j for j in joints if j["name"] != self.name]
        if len(keep) == len(joints):
            self.report({"ERROR"}, f"{obj.name!r} has no joint {self.name!r}")
            return {"CANCELLED"}
        gone = next(j for j in joints if j["name"] == self.name)
        try:
            arm, note = stored_armature(context, obj)
        except core.SimplexError as exc:
            # the joint goes; the object the pointer names is not ours to edit
            arm, note = None, f"{exc}; the joint is removed, no bone was touched"
        if note:
            self.report({"WARNING"}, note)
        if arm is not None and gone["bone"] in arm.data.bones:
            with armature_edit(context, arm) as bones:
                bones.remove(bones[gone["bone"]])
        save_joints(obj, keep)
        self.report({"INFO"}, f"{obj.name}: joint {self.name!r} removed")
        return {"FINISHED"}


class OBJECT_OT_simplex_joint_bake(bpy.types.Operator):
    """Pose the mesh from its joint bones frame by frame and bake the poses as shape keys"""

    bl_idname = "object.simplex_joint_bake"
    bl_label = "Bake Joints"
    bl_options = {"REGISTER", "UNDO"}

    relax_steps: IntProperty(name="Relax Steps", default=200, min=0, soft_max=2000,
                             description="Shape-memory steps of the band around each crease, every frame")

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def execute(self, context):
        obj = context.active_object
        scene = context.scene
        try:
            specs = load_joints(obj, strict=True)
            if not specs:
                raise core.ParameterError("no joints: add one from two contours first")
            arm, note = stored_armature(context, obj)
            if arm is None:
                raise core.ParameterError("the joint armature is gone: remove the joints and add them again")
            if note:
                self.report({"WARNING"}, note)
            missing = [j["bone"] for j in specs if j["bone"] not in arm.pose.bones]
            if missing:
                raise core.ParameterError(f"the armature {arm.name!r} lost bone(s) {', '.join(missing)}")
            mesh = bridge.read_simplex_mesh(obj)
            joints = core_joints(obj, specs)
            regions = [core.joint_regions(mesh, j) for j in joints]
            rest = core.capture_rest_shape(mesh)
            params = solver_params(getattr(obj, SOLVER_ATTR))
            from ..core.limits import check_allocation

            n_frames = scene.frame_end - scene.frame_start + 1
            check_allocation(2.0 * n_frames * mesh.n_nodes * 24, f"baking {n_frames:,} frames of {mesh.n_nodes:,} nodes",
                             "shorten the scene's frame range")
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot bake the joints of {obj.name!r}: {exc}")
            return {"CANCELLED"}
        frames = list(range(scene.frame_start, scene.frame_end + 1))
        keep_frame = scene.frame_current
        states, poses = [], {}
        wm = context.window_manager
        wm.progress_begin(0, len(frames))
        try:
            for i, f in enumerate(frames):
                scene.frame_set(f)
                angles = tuple(round(bone_angle(arm.pose.bones[j["bone"]]), 12) for j in specs)
                if angles not in poses:  # held poses are computed once
                    poses[angles] = core.pose_joints(mesh, joints, angles, rest=rest, relax_steps=self.relax_steps,
                                                     params=params, regions=regions)
                states.append(poses[angles])
                wm.progress_update(i)
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot bake the joints of {obj.name!r}: {exc}")
            return {"CANCELLED"}
        finally:
            wm.progress_end()
            scene.frame_set(keep_frame)
        names = bake_shape_keys(obj, np.stack(states), frame_start=frames[0], frame_step=1, prefix=JOINT_PREFIX)
        self.report({"INFO"}, f"{obj.name}: {len(specs)} joint(s) baked to {len(names)} shape keys, "
                              f"frames {frames[0]}-{frames[-1]} ({len(poses)} distinct poses)")
        return {"FINISHED"}


classes = (OBJECT_OT_simplex_joint_add, OBJECT_OT_simplex_joint_remove, OBJECT_OT_simplex_joint_bake)
