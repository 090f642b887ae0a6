"""Articulated joints in Blender: contours as hinges, exposed as armature bones, baked to shape keys.

Storage (kept in the .blend): the mesh custom property ``simplex_joints``, a
list of ``{"name", "moving", "reference", "bone"}`` (contour names as in
``simplex_contours``) with, since the paper's joint, ``"axis"`` (the two axis
vertices as positions along the moving contour, so they follow the contour
through topology edits), ``"face"`` (a polygon of the moving side, -1: the
side away from the reference contour), ``"limits"`` (radians) and
``"tangent"``. A hinge through two vertices off the moving contour (the
paper allows any two) is stored as ``"axis_nodes"`` (their indices) and
``"axis_points"`` (where they were), and found again by position after a
topology edit. ``"measured"``: the fold-free range Add / Edit Joint measured by posing the joint
(:func:`core.joint_range.measured_fold_range`: ``"range"``, ``"fold"``, ``"folds"``, ``"reached"``,
``"extent"`` per side, ``"step"``, ``"seconds"``) with the ``"key"`` of what it was measured on
(:func:`measure_key`: the bind positions, the contours' nodes, the hinge, face and tangent ends); the
panel shows it while the key holds and says it is stale after (:func:`measure_state`), with a Measure
button (:class:`OBJECT_OT_simplex_joint_measure`, modal in the UI: Esc stops it).
Older entries have ``"axis_offset"`` instead of ``"axis"``
(the hinge from that node to the one halfway round): they still load, and
Edit Joint rewrites them. Each joint's keyable angle is
``Object.simplex_joint_angles[<joint name>].angle``: the joint turns by its
bone's turn plus that angle, clamped to its limits. The object property
``simplex_joint_armature`` pointing at the armature object
``<object>_joints`` whose bone per joint sits at the crease's centre, pointing
at the moving side, its local X axis along the hinge. Turning a bone about
its X axis (pose mode, keyframes as usual) turns the joint; `Bake Joints`
samples the bones' angles frame by frame, poses the mesh with
:class:`core.joints.JointRig` and bakes one shape key ``simplex_joint.*`` per
distinct pose, keyed on the frames where the pose changes (the user's keys
and the other bakes are left alone).

Live: with the object's ``simplex_joints_live`` on, a frame-change and a
depsgraph handler pose the mesh whenever a joint bone's angle changes (posing
in pose mode, keyframes, playback) into the shape key ``simplex_joint_live``;
the mesh's own positions stay the bind pose. Rolling a bone in edit mode turns
its joint's hinge: the axis vertices are picked again along the bone's X axis.
"""

from __future__ import annotations

import hashlib
import math
import time
from contextlib import contextmanager
from dataclasses import replace

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from mathutils import Vector

from ... import core
from ...core.joint_band import WIDEN_STEPS, BandSearch
from ...core.joint_range import MEASURE_STEP, FoldRangeMeasurement, measured_fold_range
from ...core.joints import (
    DEFAULT_LIMITS,
    JointRig,
    axis_vertices_along,
    fold_bound_remedy,
    fold_bound_unknown,
    fold_free_range,
    propose_axis_vertices,
)
from ...core.limits import check_allocation
from .. import bridge
from ..bake import _channelbag, remove_baked_keys
from ..base import SimplexOperator
from ..props.solver import SOLVER_ATTR, solver_params
from ..store import (
    ANGLES_ATTR,
    JOINT_PREFIX,
    LIVE_ATTR,
    LIVE_KEY,
    PROP_ARMATURE,
    joint_problem,
    load_joints,
    save_joints,
)
from .contours import GROUP_PREFIX, PROP_CONTOURS, load_contours, poll_simplex_object


def axis_nodes(nodes, offset: int) -> tuple:
    """The hinge's two nodes on a contour: node ``offset`` and the one halfway round."""
    k = int(offset) % len(nodes)
    return int(nodes[k]), int(nodes[(k + len(nodes) // 2) % len(nodes)])


def spec_axis(spec, moving_nodes, points=None) -> tuple:
    """A stored joint's two axis vertices (node indices).

    ``"axis"``: positions along the moving contour (they follow it through topology edits).
    ``"axis_nodes"``: any two vertices, stored with the points they were at; where a topology
    edit renumbered the vertices (the index is gone, or its vertex is elsewhere), the vertex
    nearest the stored point is taken (``points``: the mesh's bind positions).
    """
    if "axis_nodes" in spec:
        nodes = [int(x) for x in spec["axis_nodes"]]
        if points is None:
            return tuple(nodes)
        p = np.asarray(points, dtype=np.float64)
        at = np.asarray(spec.get("axis_points", []), dtype=np.float64).reshape(-1, 3)
        if len(at) != 2:
            return tuple(nodes)
        size = float(np.ptp(p, axis=0).max()) or 1.0
        for k in range(2):
            if not (0 <= nodes[k] < len(p)) or np.linalg.norm(p[nodes[k]] - at[k]) > 1e-6 * size:
                nodes[k] = int(np.argmin(np.einsum("ij,ij->i", p - at[k], p - at[k])))
        return tuple(nodes)
    if "axis" in spec:
        k = len(moving_nodes)
        return tuple(int(moving_nodes[int(x) % k]) for x in spec["axis"])
    return axis_nodes(moving_nodes, spec["axis_offset"])


def core_joints(obj, joints: list, n_faces: int | None = None, points=None) -> list:
    """The stored joints as :class:`core.Joint` (their contours read from the mesh).

    A stored face beyond ``n_faces`` (a topology edit renumbered the faces)
    falls back to the side away from the reference contour. Axis vertices off
    the moving contour are found again by their stored points (``points``: the
    bind positions; read from the mesh when not given).
    """
    contours = load_contours(obj)
    n_faces = len(obj.data.polygons) if n_faces is None else n_faces
    if points is None and any("axis_nodes" in j for j in joints):
        points = bridge.read_positions32(obj).astype(np.float64)
    out = []
    for j in joints:
        for key in ("moving", "reference"):
            if j[key] not in contours:
                raise core.ContourError(f"joint {j['name']!r}: its {key} contour {j[key]!r} is gone")
        moving = contours[j["moving"]]["nodes"]
        face = int(j.get("face", -1))
        out.append(
            core.Joint(
                core.Contour(moving),
                core.Contour(contours[j["reference"]]["nodes"]),
                face if 0 <= face < n_faces else None,
                axis_vertices=spec_axis(j, moving, points),
                limits=tuple(j.get("limits", DEFAULT_LIMITS)),
                name=j["name"],
                tangent=bool(j.get("tangent", 0)),
                widen=float(j.get("widen", 0.0)),
            )
        )
    return out


def axis_positions(moving_nodes, a: int, b: int) -> list:
    """Node indices ``a``, ``b`` as positions along the moving contour (what is stored)."""
    where = {int(n): k for k, n in enumerate(moving_nodes)}
    missing = [x for x in (a, b) if int(x) not in where]
    if missing:
        raise core.ParameterError(f"axis vertex {missing[0]} is not on the moving contour ({len(moving_nodes)} nodes)")
    return [where[int(a)], where[int(b)]]


def _contour_name(text: str) -> str:
    return text[len(GROUP_PREFIX) :] if text.startswith(GROUP_PREFIX) else text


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
        raise core.ParameterError(
            f"{obj.name!r}: its {PROP_ARMATURE!r} property is a {type(arm).__name__}, "
            "not an armature object; delete the property to start the joints' armature anew"
        )
    if arm.type != "ARMATURE":
        raise core.ParameterError(
            f"{obj.name!r}: its joint armature {arm.name!r} is a {arm.type.lower()} object, not "
            f"an armature; delete the {PROP_ARMATURE!r} property or point it at the armature"
        )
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


def bone_hinge(arm, obj, bone: str) -> np.ndarray:
    """A joint bone's rest X axis in the mesh object's space (the hinge its roll sets)."""
    x = arm.matrix_world.to_3x3() @ arm.data.bones[bone].matrix_local.to_3x3().col[0]
    return np.asarray(obj.matrix_world.to_3x3().inverted() @ x, dtype=np.float64)


def sync_axes_from_bones(obj, arm, specs: list, points, contours=None) -> list:
    """Names of the joints whose hinge was turned to follow their bone's roll (the specs are updated).

    A bone rolled in edit mode no longer has its X axis on its joint's hinge:
    the axis vertices are picked again on the moving contour along the bone's
    X axis (:func:`core.joints.axis_vertices_along`). ``contours``: the stored ones, if already loaded.
    """
    contours = load_contours(obj) if contours is None else contours
    changed = []
    for j in specs:
        if j["bone"] not in arm.data.bones or j["moving"] not in contours:
            continue
        moving = contours[j["moving"]]["nodes"]
        a, b = spec_axis(j, moving, points)
        x = bone_hinge(arm, obj, j["bone"])
        y = np.asarray(
            obj.matrix_world.to_3x3().inverted()
            @ (arm.matrix_world.to_3x3() @ arm.data.bones[j["bone"]].matrix_local.to_3x3().col[1]),
            dtype=np.float64,
        )
        y /= np.linalg.norm(y)
        u = points[b] - points[a]
        u = u - (u @ y) * y  # the bone's X axis was made from the hinge square to the bone
        n = np.linalg.norm(u) * np.linalg.norm(x)
        if n > 0 and u @ x / n > math.cos(math.radians(2)):
            continue  # not rolled
        # the new hinge keeps the old one's offset from the crease's centre (a hinge near the palm stays so)
        q = points[np.asarray(moving)]
        c = q.mean(axis=0)
        mid = 0.5 * (points[a] + points[b])
        try:
            a, b = axis_vertices_along(points, moving, x, offset=mid - c)
        except core.SimplexError:
            continue
        j["axis"] = axis_positions(moving, a, b)  # a rolled bone picks its hinge across the crease
        for key in ("axis_offset", "axis_nodes", "axis_points"):
            j.pop(key, None)
        changed.append(j["name"])
    return changed


def positions_digest(obj) -> bytes:
    """The mesh's bind positions (as Blender stores them) and its counts, hashed: what a measured
    range was measured on (one ``foreach_get`` and a hash, about a millisecond at 80k nodes)."""
    h = hashlib.blake2b(repr(bridge.mesh_signature(obj.data)).encode(), digest_size=16)
    h.update(bridge.read_positions32(obj).tobytes())
    return h.digest()


def measure_key(obj, spec, digest: bytes | None = None) -> str:
    """What a joint's measured range depends on: the bind positions, the two contours' nodes and
    the stored hinge, face and tangent ends (not the limits: the poses measured are not clamped)."""
    h = hashlib.blake2b(positions_digest(obj) if digest is None else digest, digest_size=16)
    fields = [spec.get(k) for k in ("moving", "reference", "axis", "axis_nodes", "axis_points", "axis_offset")]
    h.update(repr((fields, int(spec.get("face", -1)), int(bool(spec.get("tangent", 0))))).encode())
    if float(spec.get("widen", 0.0)) > 0:  # the band past the reference contour (Joint from Selection's)
        h.update(repr(("widen", float(spec["widen"]))).encode())
    h.update(repr(_contour_key(obj, [spec])).encode())
    return h.hexdigest()


def _measure_extent(limits) -> tuple:
    """How far each way to measure (degrees): to the limits, at most 180."""
    lo, hi = (float(x) for x in limits)
    return min(180.0, max(0.0, -math.degrees(lo))), min(180.0, max(0.0, math.degrees(hi)))


def _measure_covers(m, extent) -> bool:
    """A stored measurement answers for ``extent``: each side found its first fold or went that far."""
    return all(m["fold"][k] != 0.0 or math.degrees(m["extent"][k]) >= extent[k] - 1e-6 for k in range(2))


def _reusable(obj, spec, joint, step: float, key: str | None = None):
    """The joint's stored measured range if it answers for it as it is: measured on this mesh and
    joint, as finely as ``step``, up to its limits (else None)."""
    m = spec.get("measured")
    key = measure_key(obj, spec) if key is None else key
    if (
        isinstance(m, dict)
        and m.get("key") == key
        and m.get("step", math.inf) <= step + 1e-9
        and _measure_covers(m, _measure_extent(joint.limits))
    ):
        return m
    return None


def measure_joint(context, obj, mesh, joint, reg, spec, step: float = MEASURE_STEP):
    """The joint's fold-free range measured by posing it (core.joint_range.measured_fold_range) every
    ``step`` degrees up to its limits, stored in ``spec["measured"]``; a stored one still valid for
    this mesh and joint, measured as finely, is reused. Shows progress on the cursor (synchronous:
    scripts and background; the UI measures with :class:`OBJECT_OT_simplex_joint_measure`, which
    takes Esc). ``step`` 0: none is measured (a stored one is dropped) and None is returned."""
    if not step > 0:
        spec.pop("measured", None)
        return None
    key = measure_key(obj, spec)
    m = _reusable(obj, spec, joint, step, key)
    if m is not None:
        return m
    wm = context.window_manager
    wm.progress_begin(0, 1000)
    try:
        r = measured_fold_range(
            mesh,
            joint,
            reg,
            step_degrees=float(step),
            max_degrees=_measure_extent(joint.limits),
            progress=lambda f: wm.progress_update(int(1000 * f)),
        )
    finally:
        wm.progress_end()
    m = _measured_dict(obj, spec, r, step, key)
    spec["measured"] = m
    return m


def measure_state(obj, spec, digest: bytes | None = None) -> tuple:
    """Whether the joint's stored measured range holds for it as it is: ``("measured", m, "")``,
    ``("stale", m, why)`` (measured, then the mesh, its contours, the hinge or face changed, or the
    limits were widened past what was measured) or ``("none", None, "")`` (never measured, or Measure
    Every was 0). For the panel: hashing only, nothing is posed."""
    m = spec.get("measured")
    if not isinstance(m, dict):
        return "none", None, ""
    if m.get("key") != measure_key(obj, spec, digest):
        return "stale", m, "the mesh, its contours or the joint changed since it was measured"
    if not _measure_covers(m, _measure_extent(spec.get("limits", DEFAULT_LIMITS))):
        return "stale", m, "its limits now reach past what was measured"
    return "measured", m, ""


def _measured_dict(obj, spec, r, step: float, key: str | None = None) -> dict:
    """A MeasuredRange as :func:`measure_joint` stores it in the joint's spec."""
    return {
        "key": measure_key(obj, spec) if key is None else key,
        "range": [r.low, r.high],
        "reached": [float(r.low_reached), float(r.high_reached)],
        "fold": [r.low_fold or 0.0, r.high_fold or 0.0],  # 0: none found
        "folds": [float(r.low_folds), float(r.high_folds)],
        "extent": list(r.extent),
        "seconds": r.seconds,
        "step": float(step),
    }


def measure_covers_limits(m, limits) -> bool:
    """The stored measured range holds the limits: no fold was found between them."""
    lo, hi = (float(x) for x in limits)
    return m["range"][0] <= lo + 1e-9 and hi <= m["range"][1] + 1e-9


def measured_text(m, limits) -> str:
    """A stored measured range in words, against the limits: "folds from 112° (3 nodes)" or "no fold"."""
    lo, hi = (math.degrees(x) for x in limits)
    said = []
    for k in (1, 0):
        if m["fold"][k] != 0.0:
            n = int(m["folds"][k])
            said.append(f"folds from {math.degrees(m['fold'][k]):.0f}° ({n} node{'s' if n != 1 else ''})")
    if said:
        a, b = (math.degrees(x) for x in m["range"])
        return f"{' and '.join(said)} on this mesh, fold-free {a:.0f}° to {b:.0f}°; limits {lo:.0f}° to {hi:.0f}°"
    return f"no fold from {lo:.0f}° to {hi:.0f}° (its limits) on this mesh"


def _warn_estimate(op, mesh, joint, reg, why: str = "not measured") -> None:
    """Warn when the joint's limits pass the band's estimated fold bound (core.fold_free_range)."""
    lo, hi = fold_free_range(mesh, joint, reg)
    if joint.limits[0] < lo - 1e-9 or joint.limits[1] > hi + 1e-9:
        op.report(
            {"WARNING"},
            f"joint {joint.name!r}: its band is estimated to fold past {math.degrees(lo):.0f}° / "
            f"{math.degrees(hi):.0f}° (limits {math.degrees(joint.limits[0]):.0f}° / "
            f"{math.degrees(joint.limits[1]):.0f}°; {why}): {fold_bound_remedy(mesh, joint, reg)}, "
            "or narrow the limits",
        )
    note = fold_bound_unknown(mesh, joint, reg)  # no limb from the reference contour to the crease
    if note:
        op.report({"WARNING"}, note)


def _warn_measured(op, mesh, joint, reg, m) -> str:
    """Warn when the joint's limits pass its measured fold-free range; the range in words."""
    text = measured_text(m, joint.limits)
    if not measure_covers_limits(m, joint.limits):
        a, b = (math.degrees(x) for x in m["range"])
        advice = fold_bound_remedy(mesh, joint, reg) or (
            "move the reference contour further from the crease, or the hinge towards the bend (Hinge Shift)"
        )
        op.report(
            {"WARNING"},
            f"joint {joint.name!r}: {text} (measured by posing it every {m['step']:g}°): {advice}, or narrow "
            f"the limits to {a:.0f}° to {b:.0f}°",
        )
    return f"measured every {m['step']:g}°: {text} ({m['seconds']:.1f} s)"


def _ui_running() -> bool:
    """Blender runs with its UI (events reach a modal operator); False in the background."""
    return not bpy.app.background


def _ui_repeat(op) -> bool:
    """The operator runs again from its redo panel (Adjust Last Operation) or Repeat Last: Blender's UI
    waits for it, so it must not pose for seconds (``OperatorOptions.is_repeat`` / ``is_repeat_last``)."""
    opts = getattr(op, "options", None)
    return bool(opts is not None and (opts.is_repeat or opts.is_repeat_last)) and _ui_running()


def _group_name(obj, name: str) -> str:
    """A contour's name as its vertex group is named (``contour.<name>``) where that group exists: what
    the dialog's and the redo panel's contour fields search (a bare name showed red there)."""
    if name and name not in obj.vertex_groups and GROUP_PREFIX + name in obj.vertex_groups:
        return GROUP_PREFIX + name
    return name


def _report_fold_range(op, context, obj, mesh, joint, reg, spec) -> str:
    """Measure the joint's fold-free range (:func:`measure_joint`) and warn when its limits pass it.

    The warning says the measured figure; the analytic estimate (core.fold_free_range) is kept as
    advice only: what to change (:func:`core.joints.fold_bound_remedy`). Returns the measured
    range in words for the operator's report.

    From the dialog in Blender's UI (``op._interactive``, not in the background) or its redo panel
    (:func:`_ui_repeat`) a range that must be measured anew is not measured here: ``op._measure_after``
    is set, the estimate is reported, and the operator starts :class:`OBJECT_OT_simplex_joint_measure`
    once the joint is stored (progress in the status bar, Esc stops it; the joint keeps the estimate
    until then).
    """
    step = float(op.measure_step)
    op._measure_after = False
    if step > 0 and (getattr(op, "_interactive", False) or _ui_repeat(op)) and _ui_running():
        m = _reusable(obj, spec, joint, step)
        if m is None:
            op._measure_after = True
            _warn_estimate(op, mesh, joint, reg, "measuring it now")
            lo, hi = fold_free_range(mesh, joint, reg)
            return (
                f"fold-free range estimated {math.degrees(lo):.0f}° to {math.degrees(hi):.0f}°; measuring it by "
                "posing (progress in the status bar, Esc stops: the joint keeps the estimate)"
            )
    m = measure_joint(context, obj, mesh, joint, reg, spec, step)
    if m is None:  # not measured: the estimate from the band's shape, as before
        _warn_estimate(op, mesh, joint, reg)
        return "fold-free range not measured"
    return _warn_measured(op, mesh, joint, reg, m)


def _start_measuring(op, context, name: str) -> None:
    """After Add / Edit Joint stored the joint: measure it in the background if :func:`_report_fold_range`
    deferred it (a modal operator; Esc stops it)."""
    if getattr(op, "_measure_after", False):
        op._measure_after = False
        try:
            bpy.ops.object.simplex_joint_measure("INVOKE_DEFAULT", name=name, measure_step=float(op.measure_step))
        except RuntimeError as exc:  # the joint is stored either way: it keeps the estimate
            op.report({"WARNING"}, f"joint {name!r} not measured ({exc}); Measure in the Joints panel measures it")


def _props_to_spec(op, spec: dict, mesh, contours) -> dict:
    """The spec with the operator's face, axis, limits, tangent and band widening applied (axis -1:
    proposed; Band Widened not given: the stored widening kept)."""
    moving = contours[spec["moving"]]["nodes"]
    spec["face"] = int(op.face)
    spec["limits"] = [float(op.limit_min), float(op.limit_max)]
    spec["tangent"] = int(bool(op.tangent))
    if op.properties.is_property_set("band_widen") or "widen" not in spec:  # not given: the stored one kept
        if float(op.band_widen) > 0:
            spec["widen"] = float(op.band_widen)
        else:
            spec.pop("widen", None)
    if op.axis_a >= 0 and op.axis_b >= 0:
        n = mesh.n_nodes
        for v in (op.axis_a, op.axis_b):
            if v >= n:
                raise core.ParameterError(f"axis vertex {v} is not a vertex of the mesh (it has {n})")
        on = set(int(x) for x in moving)
        for key in ("axis", "axis_nodes", "axis_points", "axis_offset"):
            spec.pop(key, None)
        if int(op.axis_a) in on and int(op.axis_b) in on:  # on the crease: stored along it
            spec["axis"] = axis_positions(moving, op.axis_a, op.axis_b)
        else:  # the paper's two vertices, anywhere: stored with their points
            spec["axis_nodes"] = [int(op.axis_a), int(op.axis_b)]
            spec["axis_points"] = mesh.points[[op.axis_a, op.axis_b]].ravel().tolist()
    elif ("axis" not in spec and "axis_offset" not in spec and "axis_nodes" not in spec) or op.axis_a == -2:
        face = spec["face"] if 0 <= spec["face"] < len(mesh.face_offsets) - 1 else None
        a, b = propose_axis_vertices(
            mesh,
            core.Contour(moving),
            core.Contour(contours[spec["reference"]]["nodes"]),
            face,
            offset=float(op.axis_shift),
            limits=(float(op.limit_min), float(op.limit_max)),
        )
        for key in ("axis_nodes", "axis_points"):
            spec.pop(key, None)
        spec["axis"] = axis_positions(moving, a, b)
    if "axis" in spec:
        spec.pop("axis_offset", None)
    return spec


class _JointProps:
    face: IntProperty(
        name="Face",
        default=-1,
        min=-1,
        description="A face (polygon index) on the moving side: it says which side turns. -1: the side beyond "
        "the moving contour, away from the reference one",
    )
    axis_a: IntProperty(
        name="Axis Vertex A",
        default=-1,
        min=-2,
        description="First of the two vertices whose line is the hinge (any vertex: on the moving contour it "
        "follows the contour through topology edits). -1 keeps the stored axis or proposes one for a new "
        "joint; -2 proposes one again from the limb's geometry",
    )
    axis_b: IntProperty(
        name="Axis Vertex B",
        default=-1,
        min=-1,
        description="Second hinge vertex (any vertex); -1 with Axis Vertex A",
    )
    axis_shift: FloatProperty(
        name="Hinge Shift",
        default=0.5,
        soft_min=-1.0,
        soft_max=1.0,
        description="Where a proposed hinge crosses the limb, at least: 0 through its centre, 1 at its surface "
        "on the side it bends towards. It moves further that way where the limits need it, so the band "
        "can bend that far without folding (fingers hinge near the palm). Joint from Selection's measured "
        "proposal goes nearer the centre only where no hinge from here out is measured fold-free",
    )
    limit_min: FloatProperty(
        name="Min Angle",
        default=DEFAULT_LIMITS[0],
        subtype="ANGLE",
        soft_min=-math.pi,
        soft_max=math.pi,
        description="Lowest turn of the joint: poses are clamped to it",
    )
    limit_max: FloatProperty(
        name="Max Angle",
        default=DEFAULT_LIMITS[1],
        subtype="ANGLE",
        soft_min=-math.pi,
        soft_max=math.pi,
        description="Highest turn of the joint: poses are clamped to it",
    )
    measure_step: FloatProperty(
        name="Measure Every",
        default=MEASURE_STEP,
        min=0.0,
        soft_max=30.0,
        description="Measure the joint's fold-free range by posing it every this many degrees up to its limits "
        "(then bisected to 1 degree; about 0.1 s a pose at 20k nodes), and between two samples where a node comes "
        "near folding. In Blender's window it runs after the dialog, Esc stops it. 0: do not measure (the estimate)",
    )
    tangent: BoolProperty(
        name="Tangent Ends",
        default=False,
        description="Tangent end condition at the moving contour: the rings either side turn with it, "
        "a sharp crease (wrinkles) instead of a smooth bend",
    )
    band_widen: FloatProperty(
        name="Band Widened",
        default=0.0,
        min=0.0,
        soft_max=2.0,
        description="How far the band reaches past the reference contour into the fixed side, a fraction of "
        "its length between the contours (0: the paper's band, bounded by the reference contour). Joint from "
        "Selection's Widen Band sets it where no hinge measures fold-free; Edit Joint keeps the stored one "
        "unless it is changed (a change makes the measured range stale)",
    )


class _JointAdd(SimplexOperator, _JointProps):
    """What Add Joint and Joint from Selection share: their properties and the adding (a mixin: Blender
    operators cannot subclass a registered operator)."""

    name: StringProperty(name="Name", default="joint", description="The joint's name (its bone is named after it)")
    moving: StringProperty(name="Moving Contour", description="The crease (a contour's name or its vertex group)")
    reference: StringProperty(name="Reference Contour", description="Holds still; bounds the relaxed band")
    axis_offset: IntProperty(
        name="Axis Node (old)",
        default=-1,
        min=-1,
        description="Deprecated: the hinge from this node of the moving contour to the one halfway round "
        "(-1: use the axis vertices or propose them)",
    )

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def invoke(self, context, event):
        self._interactive = True  # the dialog's OK runs execute: measure in a modal operator after it
        obj = context.active_object  # a contour given by its name: shown as the vertex group the field searches
        self.moving, self.reference = _group_name(obj, self.moving), _group_name(obj, self.reference)
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        obj = context.active_object
        layout.prop(self, "name")
        layout.prop_search(self, "moving", obj, "vertex_groups")
        layout.prop_search(self, "reference", obj, "vertex_groups")
        keys = ("face", "axis_a", "axis_b", "axis_shift", "limit_min", "limit_max", "tangent", "band_widen")
        for key in keys + ("measure_step",):
            layout.prop(self, key)

    def run(self, context):  # (SimplexOperator.execute runs it)
        return self._add(context)

    def _check_first(self, context, obj, mesh, joints, contours, crease):
        """The refusals that need no posing, made before anything is measured or searched (a script's
        Add Joint measured first and then refused for a lost bone): the name, the contours, the stored
        armature and the bone of the joint this one sits beyond (``crease``: the moving contour's nodes).
        Returns (the stored armature or None, the parent bone or "")."""
        if any(j["name"] == self.name for j in joints):
            raise core.ParameterError(f"a joint named {self.name!r} exists; pick another name")
        for key in ("moving", "reference"):
            cname = _contour_name(getattr(self, key))
            if cname not in contours:
                have = ", ".join(contours) or "none"
                raise core.ContourError(f"no {key} contour {cname!r} (contours: {have})")
        arm, note = stored_armature(context, obj)
        if note:
            self.report({"WARNING"}, note)
        if crease is None:
            return arm, ""
        # the joint this one sits beyond (the last such): its bone carries this one's
        parent = ""
        for other, jt in zip(joints, core_joints(obj, joints, points=mesh.points)):
            if core.joint_regions(mesh, jt).moving_side[crease].all():
                parent = other["bone"]
        if parent and (arm is None or parent not in arm.data.bones):
            where = f"the armature {arm.name!r}" if arm is not None else f"{obj.name!r}'s joint armature (missing)"
            raise core.ParameterError(f"{where} lost bone {parent!r} of the joint this one sits beyond")
        return arm, parent

    def _add(self, context):
        obj = context.active_object
        moving, reference = _contour_name(self.moving), _contour_name(self.reference)
        try:
            joints = load_joints(obj, strict=True)
            contours = load_contours(obj)
            self._check_first(context, obj, None, joints, contours, None)  # the name and contours, first
            self.moving, self.reference = _group_name(obj, self.moving), _group_name(obj, self.reference)
            mesh = self.read_simplex(obj)
            spec = {"name": self.name, "moving": moving, "reference": reference, "bone": ""}
            if self.axis_offset >= 0:
                spec["axis_offset"] = int(self.axis_offset)
            spec = _props_to_spec(self, spec, mesh, contours)
            (joint,) = core_joints(obj, [spec], len(mesh.face_offsets) - 1, mesh.points)
            reg = core.joint_regions(mesh, joint)
            arm, parent = self._check_first(context, obj, mesh, joints, contours, reg.crease)  # before posing
            head, tail, x_axis = core.joint_bone(mesh, joint, reg)
            r = getattr(self, "_hinge_range", None)  # the proposal measured this hinge already: kept, not redone
            if r is not None and tuple(joint.axis_vertices) == tuple(self._hinge_axis):
                spec["measured"] = _measured_dict(obj, spec, r, float(self.measure_step))
            measured = _report_fold_range(self, context, obj, mesh, joint, reg, spec)  # before any armature edit
            if arm is None:
                arm, _ = joint_armature(context, obj)
        except core.SimplexError as exc:
            return self.refuse(exc, f"Cannot add joint to {obj.name!r}")
        spec["bone"] = add_bone(context, arm, self.name, head, tail, x_axis, parent=parent)
        save_joints(obj, joints + [spec])
        ensure_angle_items(obj, joints + [spec])
        _RIGS.clear()
        self.report(
            {"INFO"},
            f"{obj.name}: joint {self.name!r} ({int(reg.moving_side.sum())} nodes turn, "
            f"{int(reg.band.sum())} relax), bone {spec['bone']!r} of {arm.name}; {measured}"
            + (f"; {self._hinge_note}" if getattr(self, "_hinge_note", "") else ""),
        )
        _start_measuring(self, context, self.name)
        return {"FINISHED"}


BEND_ITEMS = [
    ("AUTO", "Thinner Way", "The limb bends its thinner way (the moving contour's least spread), as a finger"),
    ("X", "X", "Towards the object's +X"),
    ("Y", "Y", "Towards the object's +Y"),
    ("Z", "Z", "Towards the object's +Z"),
    ("NX", "-X", "Towards the object's -X"),
    ("NY", "-Y", "Towards the object's -Y"),
    ("NZ", "-Z", "Towards the object's -Z"),
]


class OBJECT_OT_simplex_joint_add(_JointAdd, bpy.types.Operator):
    """Make a joint from two contours, a face and two axis vertices: the Moving contour turns by half the angle, the Reference one holds"""  # noqa: E501  (the tooltip: one line)

    bl_idname = "object.simplex_joint_add"
    bl_label = "Add Joint"
    bl_options = {"REGISTER", "UNDO"}


class OBJECT_OT_simplex_joint_from_selection(_JointAdd, bpy.types.Operator):
    """Make a joint from the selection: the two contours with the most selected vertices (the nearer the selected face moves), the selected face, and two selected vertices on the moving contour as the hinge, or a hinge proposed across the limb, square to its bending plane"""  # noqa: E501  (the tooltip: one line)

    bl_idname = "object.simplex_joint_from_selection"
    bl_label = "Joint from Selection"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot make a joint from the selection of {obj.name!r}"  # the error report's start (SimplexOperator)

    bend: EnumProperty(
        name="Bends Towards",
        items=BEND_ITEMS,
        default="AUTO",
        description="Where a proposed hinge lets the limb bend (the hinge is square to that plane)",
    )

    hinge_measured: BoolProperty(
        name="Measure Hinges",
        default=True,
        description="Propose the hinge by posing: of the geometric hinge and hinges moved along the bend, the "
        "first measured fold-free over the limits (else the widest; the report names each one's range). "
        "Off: the geometric hinge alone, from the estimated fold bound",
    )

    band_measured: BoolProperty(
        name="Widen Band",
        default=True,
        description="Where no hinge measures fold-free over the limits, widen the band past the reference "
        "contour (by 0.5, 1 or 1.5 of its length), measured the same way, so the limb's root takes part of "
        "the bend (needs Measure Hinges)",
    )

    def draw(self, context):  # the redo panel: the shared properties, then the search's
        _JointAdd.draw(self, context)
        for key in ("bend", "hinge_measured", "band_measured"):
            self.layout.prop(self, key)

    def run(self, context):  # execute: the search at once (scripts, tests, the background, redo)
        search = self._prepare(context)
        if search is not None:
            wm = context.window_manager
            wm.progress_begin(0, 1000)
            try:
                while not search.step():
                    if search.posed:
                        wm.progress_update(int(1000 * search.fraction))
            finally:
                wm.progress_end()
            self._apply(search.result())
        return self._add(context)

    def _prepare(self, context):
        """The selection read into the operator's contours, face and hinge; the measured search still to
        run (a core.joint_band.BandSearch, nothing posed yet), or None where nothing is to be measured."""
        self._hinge_note, self._hinge_range, self._hinge_axis = "", None, None
        obj = context.active_object
        mesh = self.read_simplex(obj)
        contours = load_contours(obj)
        vsel = bridge.read_selection(obj, "VERT")
        fsel = np.flatnonzero(bridge.read_selection(obj, "FACE"))
        if len(fsel) > 1:  # a face selected in face mode also selects its neighbours' shared corners
            fsel = fsel[:1]
        counts = sorted(((int(vsel[spec["nodes"]].sum()), name) for name, spec in contours.items()), reverse=True)
        picked = [name for k, name in counts if k > 0][:2]
        if not self.moving or not self.reference:
            if len(picked) < 2:
                raise core.ContourError(
                    f"select vertices on two contours (the crease and the reference); "
                    f"{len(picked)} contour(s) have selected vertices"
                )
            a, b = picked
            if len(fsel):  # the moving contour is the one nearer the selected face
                fc = mesh.points[mesh.face_vertices[mesh.face_offsets[fsel[0]] : mesh.face_offsets[fsel[0] + 1]]]
                d = [np.linalg.norm(mesh.points[contours[x]["nodes"]].mean(axis=0) - fc.mean(axis=0)) for x in (a, b)]
                a, b = (a, b) if d[0] <= d[1] else (b, a)
            self.moving, self.reference = self.moving or a, self.reference or b
        if self.face < 0 and len(fsel):
            self.face = int(fsel[0])
        if self.name == "joint":
            self.name = f"{_contour_name(self.moving)}"
        moving = contours.get(_contour_name(self.moving))
        # the refusals that need no posing, before the search (it can take minutes); _add makes them again
        self._check_first(
            context, obj, mesh, load_joints(obj, strict=True), contours, None if moving is None else moving["nodes"]
        )
        if self.axis_a != -1:
            return None
        on = np.asarray(moving["nodes"])[vsel[moving["nodes"]]]
        if len(on) == 2:  # two picked vertices on the crease: they are the hinge
            self.axis_a, self.axis_b = int(on[0]), int(on[1])
            return None
        if not ((self.bend != "AUTO" or self.hinge_measured) and _contour_name(self.reference) in contours):
            return None
        bend = {
            "AUTO": None,
            "X": (1, 0, 0),
            "Y": (0, 1, 0),
            "Z": (0, 0, 1),
            "NX": (-1, 0, 0),
            "NY": (0, -1, 0),
            "NZ": (0, 0, -1),
        }[self.bend]
        face = self.face if self.face >= 0 else None
        args = (
            mesh,
            core.Contour(moving["nodes"]),
            core.Contour(contours[_contour_name(self.reference)]["nodes"]),
            face,
        )
        limits = (float(self.limit_min), float(self.limit_max))
        repeat = _ui_repeat(self)  # the redo panel waits for execute: no search there (it blocked Blender)
        if not (self.hinge_measured and self.measure_step > 0) or repeat:
            self.axis_a, self.axis_b = propose_axis_vertices(
                *args, bend=bend, offset=float(self.axis_shift), limits=limits
            )
            if repeat and self.hinge_measured and self.measure_step > 0:
                self.report(
                    {"WARNING"},
                    "Axis Vertex A -1 in the redo panel: the hinge proposed from the limb's geometry; it is not "
                    "searched by measuring here (the panel would hold Blender up): run Joint from Selection again "
                    "to search",
                )
            return None
        return BandSearch(
            *args,
            bend=bend,
            offset=float(self.axis_shift),
            limits=limits,
            tangent=bool(self.tangent),
            step_degrees=float(self.measure_step),
            widen_steps=WIDEN_STEPS if self.band_measured else (),
        )

    def _apply(self, bp) -> None:
        """The search's choice (a core.joint_band.BandProposal) into the operator: the hinge, the band's
        widening, the chosen joint's measured range (kept as the joint's where it is complete) and the
        report's words."""
        hp = bp.hinge
        self.axis_a, self.axis_b = (int(x) for x in bp.axis)
        self.band_widen = bp.widen
        if bp.measured is not None and not bp.measured.cancelled:
            self._hinge_range, self._hinge_axis = bp.measured, bp.axis
        n = sum(m is not None for _, _, m in hp.candidates) + len(bp.widened)
        self._hinge_note = f"hinge by measuring {n} ({bp.seconds:.1f} s): {bp.describe()}"

    # -- in Blender's window: the search a pose a timer tick (Esc stops it; the best so far is kept) --

    def invoke(self, context, event):
        if not _ui_running():  # no events: search at once
            return self.execute(context)
        obj = context.active_object
        try:
            search = self._prepare(context)
            digest = positions_digest(obj) if search is not None else None
        except core.SimplexError as exc:
            return self.refuse(exc, self.failure.format(op=self, obj=obj))
        if search is None:
            return self._add(context)
        self._search, self._obj, self._digest, self._tick_end = search, obj, digest, None
        wm = context.window_manager
        wm.progress_begin(0, 1000)
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        self._status(context)
        return {"RUNNING_MODAL"}

    def _status(self, context, text=None) -> None:
        search = getattr(self, "_search", None)
        if text is None and search is not None:
            if search.phase == "hinge":
                hs = search.hinge
                k = len(hs.done) + (hs.current is not None)
                what = f"hinge {max(k, 1)} of up to {hs.n}"
            else:
                cur = search.current
                what = f"the band widened by {cur[0]:g}" if cur is not None else "the widened band"
            text = (
                f"Joint from Selection: measuring {what} by posing it, {100 * search.fraction:.0f} % "
                "(Esc stops: the best hinge found so far is kept)"
            )
        workspace = getattr(context, "workspace", None)
        if workspace is not None:
            workspace.status_text_set(text)

    def _end(self, context) -> None:
        timer = getattr(self, "_timer", None)
        if timer is not None:
            context.window_manager.event_timer_remove(timer)
            self._timer = None
        context.window_manager.progress_end()
        self._search = None
        self._status(context, None)  # (after: with a search, None would mean "say how far it got")

    def _finish(self, context, stopped: bool):
        """The search's choice applied and the joint added (its measured range kept where complete; after
        Esc an incomplete one is not measured again here: the joint keeps the estimate)."""
        search, obj = self._search, self._obj
        bp = search.result()
        self._end(context)
        try:
            if context.active_object != obj or context.mode != "OBJECT":
                raise core.ParameterError(
                    f"the active object or mode changed while the hinge was searched ({obj.name!r} in Object "
                    "Mode is needed): nothing added, run Joint from Selection again"
                )
            if positions_digest(obj) != self._digest:
                raise core.ParameterError(
                    f"{obj.name!r} changed while the hinge was searched: nothing added, run Joint from Selection again"
                )
        except ReferenceError:
            self.report(
                {"WARNING"},
                "the scene was reloaded (undo) or the object removed while the hinge was searched: nothing added",
            )
            return {"CANCELLED"}
        except core.SimplexError as exc:
            return self.refuse(exc, self.failure.format(op=self, obj=obj))
        self._apply(bp)
        if not stopped:
            return self._add(context)
        kept = "the geometric hinge, unmeasured" if bp.measured is None else "the best hinge found so far"
        if bp.widen > 0:
            kept = f"the best joint found so far (the band widened by {bp.widen:g})"
        step = float(self.measure_step)
        if self._hinge_range is None:
            self.measure_step = 0.0  # not measured now: Esc asked to stop posing (the joint keeps the estimate)
        try:
            out = self._add(context)
        finally:
            self.measure_step = step
        if out == {"FINISHED"}:
            self.report(
                {"WARNING"},
                f"the hinge search was stopped (Esc) at {100 * search.fraction:.0f} % after {bp.seconds:.1f} s: "
                f"joint {self.name!r} has {kept}"
                + (
                    "; its fold-free range is not measured (the estimate), Measure in the Joints panel measures it"
                    if self._hinge_range is None
                    else "; its measured range is kept"
                ),
            )
        return out

    def modal(self, context, event):
        if getattr(self, "_search", None) is None:
            return {"CANCELLED"}
        if event.type == "ESC" and event.value == "PRESS":
            self._search.cancel()
            return self._finish(context, stopped=True)
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            self._obj.name  # noqa: B018  (an undo reloaded the scene: ReferenceError, below)
            t = _clock()
            end = getattr(self, "_tick_end", None)
            budget = modal_slice(t - end if end is not None else 0.0)  # as Measure Joint's ticks
            while _clock() - t < budget:  # a few poses a tick where they are fast, one where slow
                if self._search.step():
                    return self._finish(context, stopped=False)
            context.window_manager.progress_update(int(1000 * self._search.fraction))
            self._status(context)
            self._tick_end = _clock()
        except ReferenceError:  # an undo (or another operator's redo panel) reloaded the scene
            self._end(context)
            self.report(
                {"WARNING"},
                "Joint from Selection stopped: the scene was reloaded (undo) or the object removed while the hinge "
                "was searched; nothing added, run it again",
            )
            return {"CANCELLED"}
        except core.SimplexError as exc:
            self._end(context)
            return self.refuse(exc, "Cannot make a joint from the selection")
        return {"RUNNING_MODAL"}


class OBJECT_OT_simplex_joint_edit(SimplexOperator, _JointProps, bpy.types.Operator):
    """Change a joint (contours, face, hinge, limits, tangent ends, band widening) without removing it; its bone follows"""  # noqa: E501  (the tooltip: one line)

    bl_idname = "object.simplex_joint_edit"
    bl_label = "Edit Joint"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot edit joint {op.name!r} of {obj.name!r}"  # the error report's start (SimplexOperator)

    name: StringProperty(name="Joint", description="The joint to change")
    moving: StringProperty(name="Moving Contour", description="New moving contour (empty: keep)")
    reference: StringProperty(name="Reference Contour", description="New reference contour (empty: keep)")

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def invoke(self, context, event):
        spec = next((j for j in load_joints(context.active_object) if j["name"] == self.name), None)
        if spec is not None:  # the dialog starts from the joint as it is
            self.face = int(spec.get("face", -1))
            lo, hi = spec.get("limits", DEFAULT_LIMITS)
            self.limit_min, self.limit_max = lo, hi
            self.tangent = bool(spec.get("tangent", 0))
            self.band_widen = float(spec.get("widen", 0.0))
        self._interactive = True  # the dialog's OK runs execute: measure in a modal operator after it
        return context.window_manager.invoke_props_dialog(self)

    def run(self, context):
        obj = context.active_object
        joints = load_joints(obj, strict=True)
        k = next((i for i, j in enumerate(joints) if j["name"] == self.name), None)
        if k is None:
            have = ", ".join(repr(j["name"]) for j in joints) or "none"
            raise core.ParameterError(f"no joint {self.name!r} (joints: {have})")
        spec = dict(joints[k])
        contours = load_contours(obj)
        for key in ("moving", "reference"):
            new = _contour_name(getattr(self, key))
            if new:
                if new not in contours:
                    raise core.ContourError(f"no {key} contour {new!r} (contours: {', '.join(contours) or 'none'})")
                if new != spec[key] and key == "moving" and self.axis_a == -1:
                    spec.pop("axis", None)
                    spec.pop("axis_offset", None)  # a new crease: its hinge is proposed anew
                spec[key] = new
        mesh = self.read_simplex(obj)
        spec = _props_to_spec(self, spec, mesh, contours)
        (joint,) = core_joints(obj, [spec], len(mesh.face_offsets) - 1, mesh.points)
        reg = core.joint_regions(mesh, joint)
        head, tail, x_axis = core.joint_bone(mesh, joint, reg)
        arm, note = stored_armature(context, obj)
        if note:
            self.report({"WARNING"}, note)
        measured = _report_fold_range(self, context, obj, mesh, joint, reg, spec)
        if arm is not None and spec["bone"] in arm.data.bones:
            with armature_edit(context, arm) as bones:
                eb = bones[spec["bone"]]
                eb.head, eb.tail = Vector(head), Vector(tail)
                eb.align_roll(Vector(np.cross(x_axis, np.asarray(tail) - np.asarray(head))))
        joints[k] = spec
        save_joints(obj, joints)
        _RIGS.clear()
        self.report(
            {"INFO"},
            f"{obj.name}: joint {self.name!r} changed ({int(reg.moving_side.sum())} nodes turn, "
            f"{int(reg.band.sum())} relax); {measured}",
        )
        _start_measuring(self, context, self.name)
        return {"FINISHED"}


#: seconds of posing a timer tick of Measure Joint: as long as the UI took between two ticks (its redraw,
#: other handlers), within these. A fixed 0.05 s measured at 5 % of the time where a redraw takes 1 s
#: (Blender 4.3 with software GL, scripts/check_ui_window.sh); on a desktop it stays 0.05 s
MODAL_SLICE = (0.05, 0.25)


def modal_slice(ui_seconds: float) -> float:
    """The posing time of the next tick, given how long the UI took since the last one ended."""
    lo, hi = MODAL_SLICE
    return min(hi, max(lo, float(ui_seconds)))


_clock = time.perf_counter  # (a test gives a clock of its own)


class OBJECT_OT_simplex_joint_measure(SimplexOperator, bpy.types.Operator):
    """Measure a joint's fold-free range by posing it (no joint named: every joint whose measured range is stale or missing); Esc stops, the joint keeps the estimate"""  # noqa: E501  (the tooltip: one line)

    bl_idname = "object.simplex_joint_measure"
    bl_label = "Measure Joint"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot measure the joints of {obj.name!r}"  # the error report's start (SimplexOperator)

    name: StringProperty(
        name="Joint",
        description="The joint to measure (empty: every joint whose measured range is stale or missing)",
    )
    measure_step: FloatProperty(
        name="Measure Every",
        default=MEASURE_STEP,
        min=0.1,
        soft_max=30.0,
        description="Pose the joint every this many degrees up to its limits (then bisected to 1 degree, and "
        "finer where a node comes near folding between two samples)",
    )

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def _targets(self, obj) -> list:
        """The joints to measure: the one named, else those whose stored range is stale or missing."""
        specs = load_joints(obj, strict=True)
        if self.name:
            if not any(j["name"] == self.name for j in specs):
                have = ", ".join(repr(j["name"]) for j in specs) or "none"
                raise core.ParameterError(f"no joint {self.name!r} (joints: {have})")
            return [self.name]
        digest = positions_digest(obj)
        return [j["name"] for j in specs if measure_state(obj, j, digest)[0] != "measured"]

    def _setup(self, context) -> None:
        obj = context.active_object
        self._obj, self._todo = obj, self._targets(obj)
        self._n, self._job, self._done, self._mesh = len(self._todo), None, [], None

    def _begin(self) -> None:
        """The next joint's measurement (a core.joint_range.FoldRangeMeasurement, nothing posed yet)."""
        obj, name = self._obj, self._todo.pop(0)
        if self._mesh is None:
            self._mesh = bridge.read_simplex_mesh(obj)
        mesh = self._mesh
        spec = next((j for j in load_joints(obj, strict=True) if j["name"] == name), None)
        if spec is None:
            raise core.ParameterError(f"joint {name!r} was removed")
        (joint,) = core_joints(obj, [spec], len(mesh.face_offsets) - 1, mesh.points)
        reg = core.joint_regions(mesh, joint)
        step = float(self.measure_step)
        run = FoldRangeMeasurement(mesh, joint, reg, step_degrees=step, max_degrees=_measure_extent(joint.limits))
        self._job = (name, measure_key(obj, spec), run, joint, reg)

    def _store(self) -> None:
        """The finished joint's range stored on it (if the mesh and joint are still what was measured) and reported."""
        name, key, run, joint, reg = self._job
        self._job = None
        obj = self._obj
        specs = load_joints(obj, strict=True)
        spec = next((j for j in specs if j["name"] == name), None)
        if spec is None or obj.mode != "OBJECT" or measure_key(obj, spec) != key:
            self.report({"WARNING"}, f"joint {name!r} changed while it was measured: not stored, measure it again")
            return
        spec["measured"] = _measured_dict(obj, spec, run.result(), float(self.measure_step), key)
        save_joints(obj, specs)
        self._done.append(f"joint {name!r} {_warn_measured(self, self._mesh, joint, reg, spec['measured'])}")

    def _summary(self) -> str:
        return f"{self._obj.name}: " + ("; ".join(self._done) or "nothing measured")

    def run(self, context):  # execute: all at once (scripts, the background)
        self._setup(context)
        if not self._todo:
            self.report({"INFO"}, f"{self._obj.name}: every joint's measured range holds; nothing to measure")
            return {"FINISHED"}
        wm = context.window_manager
        wm.progress_begin(0, 1000)
        try:
            while self._todo:
                self._begin()
                run, k = self._job[2], self._n - len(self._todo) - 1
                while not run.step():
                    wm.progress_update(int(1000 * (k + run.fraction) / self._n))
                self._store()
        finally:
            wm.progress_end()
        self.report({"INFO"}, self._summary())
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background:  # no events: measure at once
            return self.execute(context)
        try:
            self._setup(context)
        except core.SimplexError as exc:
            return self.refuse(exc, self.failure.format(op=self, obj=context.active_object))
        if not self._todo:
            self.report({"INFO"}, f"{self._obj.name}: every joint's measured range holds; nothing to measure")
            return {"FINISHED"}
        wm = context.window_manager
        wm.progress_begin(0, 1000)
        self._timer = wm.event_timer_add(0.01, window=context.window)
        self._tick_end = None  # when the last tick's posing ended (the UI's time is from there)
        wm.modal_handler_add(self)
        self._status(context)
        return {"RUNNING_MODAL"}

    def _status(self, context, text=None) -> None:
        if text is None and self._job is not None:
            k = self._n - len(self._todo)
            text = (
                f"Measuring joint {self._job[0]!r} ({k}/{self._n}) by posing it: {100 * self._job[2].fraction:.0f} %"
                " (Esc stops; the joint keeps the estimate)"
            )
        workspace = getattr(context, "workspace", None)
        if workspace is not None:
            workspace.status_text_set(text)

    def _end(self, context) -> None:
        timer = getattr(self, "_timer", None)
        if timer is not None:
            context.window_manager.event_timer_remove(timer)
            self._timer = None
        context.window_manager.progress_end()
        workspace = getattr(context, "workspace", None)
        if workspace is not None:
            workspace.status_text_set(None)  # cleared whatever the job's state (an error mid-joint)

    def modal(self, context, event):
        if event.type == "ESC":
            left = ([self._job[0]] if self._job is not None else []) + list(self._todo)
            at = f" at {100 * self._job[2].fraction:.0f} % of {self._job[0]!r}" if self._job is not None else ""
            self._job = None
            self._end(context)
            self.report(
                {"WARNING"},
                f"measuring stopped{at} (Esc): {', '.join(repr(n) for n in left)} keep(s) the estimate; "
                "Measure in the Joints panel measures again"
                + (f"; measured: {'; '.join(self._done)}" if self._done else ""),
            )
            return {"FINISHED"} if self._done else {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            self._obj.name  # noqa: B018  (an undo reloaded the scene: ReferenceError, below)
            t = _clock()
            end = getattr(self, "_tick_end", None)
            budget = modal_slice(t - end if end is not None else 0.0)
            while _clock() - t < budget:  # a few poses a tick where they are fast, one where slow
                if self._job is None:
                    if not self._todo:
                        self._end(context)
                        self.report({"INFO"}, self._summary())
                        return {"FINISHED"}
                    self._begin()
                if self._job[2].step():
                    self._store()
            k = self._n - len(self._todo) - (self._job is not None)
            frac = (k + (self._job[2].fraction if self._job is not None else 0.0)) / self._n
            context.window_manager.progress_update(int(1000 * frac))
            self._status(context)
            self._tick_end = _clock()
        except ReferenceError:  # an undo, or a change in the redo panel (it undoes first), reloaded the scene
            left = ([self._job[0]] if self._job is not None else []) + list(self._todo)
            self._job = None
            self._end(context)
            self.report(
                {"WARNING"},
                "measuring stopped: the scene was reloaded (undo, or a change in the redo panel); "
                f"{', '.join(repr(n) for n in left) or 'the joints'} keep(s) the estimate; Measure in the Joints "
                "panel measures again",
            )
            return {"CANCELLED"}
        except core.SimplexError as exc:
            self._end(context)
            return self.refuse(exc, "Cannot measure the joints" + (f" ({'; '.join(self._done)})" if self._done else ""))
        return {"RUNNING_MODAL"}


class OBJECT_OT_simplex_joint_remove(bpy.types.Operator):
    """Remove a joint and its bone"""

    bl_idname = "object.simplex_joint_remove"
    bl_label = "Remove Joint"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Name", description="The joint to remove")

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
        ensure_angle_items(obj, keep)
        _RIGS.clear()
        self.report({"INFO"}, f"{obj.name}: joint {self.name!r} removed")
        return {"FINISHED"}


# =============================================================================== posing (live and bake)
_RIGS: dict = {}  # object name -> (key, JointRig, specs, positions, bones); rebuilt when the joints or the mesh change
_LAST: dict = {}  # object name -> the angles last written live
_BUSY = [False]


def _rig_for(obj, arm, relax: str = "smooth"):
    """The object's cached rig, its joint specs and the armature (rebuilt when anything it depends on changed).

    Raises
    ------
    core.SimplexError
        Damaged joints, a lost armature or bone, contours that do not cut the mesh.
    """
    specs = load_joints(obj, strict=True)
    if not specs:
        raise core.ParameterError("no joints: add one from two contours first")
    missing = [j["bone"] for j in specs if j["bone"] not in arm.pose.bones]
    if missing:
        raise core.ParameterError(f"the armature {arm.name!r} lost bone(s) {', '.join(missing)}")

    positions = bridge.read_positions32(obj)  # one foreach_get: a memory copy, no hash

    def key_now():
        # the joints, the nodes of the contours they use (read through the stored arrays' buffers;
        # the stored group's repr is only its address: a contour redefined in place went unseen),
        # the topology's counts
        return (bridge.mesh_signature(obj.data), repr(specs), _contour_key(obj, specs), relax)

    hit = _RIGS.get(obj.name)
    # the cheap path of every live update: the positions compared with the rig's (an edit that
    # moves vertices makes a new rig), no mesh read, no contour loaded
    if hit is not None and hit[0] == key_now() and np.array_equal(hit[3], positions):
        bones = _bones_key(obj, arm)
        if bones == hit[4]:  # no bone moved in edit mode, nor either object: no roll to follow
            return hit[1], hit[2]
        contours = load_contours(obj)
        if not sync_axes_from_bones(obj, arm, specs, hit[1].bind, contours):
            _RIGS[obj.name] = (*hit[:4], bones)
            return hit[1], hit[2]
        save_joints(obj, specs)
        mesh = hit[1].mesh
    else:
        mesh = bridge.read_simplex_mesh(obj)
        contours = load_contours(obj)
        if sync_axes_from_bones(obj, arm, specs, mesh.points, contours):
            save_joints(obj, specs)
    key = key_now()
    joints = core_joints(obj, specs, len(mesh.face_offsets) - 1, mesh.points)
    regions = []
    for k, jt in enumerate(joints):
        try:
            regions.append(core.joint_regions(mesh, jt))
        except (core.ContourError, core.ParameterError) as exc:
            if jt.face is None or "face" not in str(exc):
                raise
            # a topology edit renumbered the faces: the side the face named is the side away from
            # the reference contour (the only one a face on the moving side can name), so it is kept

            joints[k] = replace(jt, face=None)
            regions.append(core.joint_regions(mesh, joints[k]))
            specs[k]["face"] = -1
            save_joints(obj, specs)
            print(
                f"simplex joints: {obj.name!r}: joint {jt.name!r}: its face {jt.face} no longer lies on the "
                "moving side (the faces were renumbered); the side away from the reference contour is used"
            )
    rig = JointRig(mesh, joints, relax=relax, regions=regions)
    items = getattr(obj, ANGLES_ATTR, None)
    if items is not None and [i.name for i in items] != [j["name"] for j in specs]:
        ensure_angle_items(obj, specs)  # joints stored before the keyable angles get theirs
    _RIGS[obj.name] = (key, rig, specs, positions, _bones_key(obj, arm))
    return rig, specs


def _contour_key(obj, specs) -> tuple:
    """The stored nodes of the contours the joints use, as bytes (each array's buffer: no copy into
    Python lists, a microsecond a contour)."""
    group = obj.data.get(PROP_CONTOURS)
    out = []
    for name in sorted({j[k] for j in specs for k in ("moving", "reference")}):
        try:
            nodes = group[name]["nodes"]
        except (KeyError, TypeError):
            out.append((name, None))  # gone: the rebuild says so
            continue
        try:
            out.append((name, bytes(memoryview(nodes))))
        except TypeError:  # not an array (a damaged store): its values
            out.append((name, repr(list(nodes))))
    return tuple(out)


def _bones_key(obj, arm) -> bytes:
    """The armature's rest bones (their ``matrix_local``, one ``foreach_get``) and both objects'
    world matrices: what :func:`sync_axes_from_bones` reads, as bytes."""
    bones = arm.data.bones
    m = np.empty(16 * len(bones), dtype=np.float32)
    if len(bones):
        bones.foreach_get("matrix_local", m)
    worlds = [np.asarray(o.matrix_world, dtype=np.float32).ravel() for o in (obj, arm)]
    return b"".join([m.tobytes(), *(w.tobytes() for w in worlds)])


def bone_angles(arm, specs) -> np.ndarray:
    return np.array([bone_angle(arm.pose.bones[j["bone"]]) for j in specs])


def keyed_angles(obj, specs) -> np.ndarray:
    """Each joint's own keyable angle (``obj.simplex_joint_angles[name].angle``; 0 where there is none)."""
    items = getattr(obj, ANGLES_ATTR, None)
    if items is None:
        return np.zeros(len(specs))
    return np.array([items[j["name"]].angle if j["name"] in items else 0.0 for j in specs], dtype=np.float64)


def joint_angles(obj, arm, specs) -> np.ndarray:
    """The turn of every joint: its bone's turn about the bone's X axis plus its own keyed angle."""
    return bone_angles(arm, specs) + keyed_angles(obj, specs)


def ensure_angle_items(obj, specs) -> None:
    """One keyable angle per joint (added where missing, dropped where its joint is gone)."""
    items = getattr(obj, ANGLES_ATTR, None)
    if items is None:
        return
    names = [j["name"] for j in specs]
    for k in reversed(range(len(items))):
        if items[k].name not in names:
            items.remove(k)
    for name in names:
        if name not in items:
            items.add().name = name


def _angle_changed(self, context):
    obj = self.id_data
    if getattr(obj, LIVE_ATTR, False):
        try:
            live_update(obj)
        except core.SimplexError as exc:
            print(f"simplex joints: cannot pose {obj.name!r} live: {exc}")


class SIMPLEX_PG_joint_angle(bpy.types.PropertyGroup):
    """A joint's keyable angle (its ``name`` is the joint's)."""

    angle: FloatProperty(
        name="Angle",
        default=0.0,
        subtype="ANGLE",
        soft_min=-math.pi,
        soft_max=math.pi,
        update=_angle_changed,
        description="The joint's turn, keyable (hover and press I, or right-click > Insert Keyframe): added "
        "to its bone's turn and clamped to the joint's limits. Live Joints shows it in the viewport",
    )


def _live_key(obj):
    if obj.data.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
    kb = obj.data.shape_keys.key_blocks.get(LIVE_KEY)
    if kb is None:
        kb = obj.shape_key_add(name=LIVE_KEY, from_mix=False)
        kb.relative_key = obj.data.shape_keys.reference_key
    kb.value = 1.0
    return kb


def live_update(obj, force: bool = False) -> bool:
    """Pose ``obj`` from its joint bones into the live shape key; True if the mesh was written.

    Nothing is written when no bone's angle changed since the last write
    (so the depsgraph update that the write causes stops here).

    Raises
    ------
    core.SimplexError
        See :func:`_rig_for`.
    """
    arm, _ = stored_armature(bpy.context, obj)
    if arm is None:
        raise core.ParameterError("the joint armature is gone: remove the joints and add them again")
    rig, specs = _rig_for(obj, arm)
    angles = rig.clamp(joint_angles(obj, arm, specs))
    last = _LAST.get(obj.name)
    if not force and last is not None and last.shape == angles.shape and np.array_equal(last, angles):
        return False
    p = rig.pose(angles, clamp=False)
    kb = _live_key(obj)
    kb.data.foreach_set("co", p.astype(np.float32).ravel())
    obj.data.update()
    _LAST[obj.name] = angles
    return True


def _live_objects(scene):
    return [o for o in scene.objects if o.type == "MESH" and getattr(o, LIVE_ATTR, False)]


@bpy.app.handlers.persistent
def _on_change(scene, depsgraph=None):
    if _BUSY[0]:
        return
    _BUSY[0] = True
    try:
        for obj in _live_objects(scene):
            try:
                live_update(obj)
            except core.SimplexError as exc:  # a broken rig turns live off and says why, once
                setattr(obj, LIVE_ATTR, False)
                print(f"simplex joints: live posing of {obj.name!r} stopped: {exc}")
    finally:
        _BUSY[0] = False


def _live_toggled(self, context):
    _LAST.pop(self.name, None)
    if not getattr(self, LIVE_ATTR):
        keys = self.data.shape_keys
        if keys is not None and LIVE_KEY in keys.key_blocks:
            self.shape_key_remove(keys.key_blocks[LIVE_KEY])  # back to the bind pose
        return
    try:
        live_update(self, force=True)
    except core.SimplexError as exc:
        print(f"simplex joints: cannot pose {self.name!r} live: {exc}")


def register_live():
    """The Object properties (live posing, the joints' keyable angles) and the two handlers of live
    posing (called by the add-on's register)."""
    bpy.utils.register_class(SIMPLEX_PG_joint_angle)
    setattr(
        bpy.types.Object,
        ANGLES_ATTR,
        bpy.props.CollectionProperty(
            type=SIMPLEX_PG_joint_angle,
            name="Joint Angles",
            description="Each joint's keyable angle, by joint name",
        ),
    )
    setattr(
        bpy.types.Object,
        LIVE_ATTR,
        BoolProperty(
            name="Live Joints",
            default=False,
            update=_live_toggled,
            description="Pose the mesh from its joint bones as they move (pose mode, keyframes, playback), "
            "into the shape key 'simplex_joint_live'; off: back to the bind pose",
        ),
    )
    for h in (bpy.app.handlers.frame_change_post, bpy.app.handlers.depsgraph_update_post):
        if _on_change not in h:
            h.append(_on_change)


def unregister_live():
    for h in (bpy.app.handlers.frame_change_post, bpy.app.handlers.depsgraph_update_post):
        while _on_change in h:
            h.remove(_on_change)
    if hasattr(bpy.types.Object, LIVE_ATTR):
        delattr(bpy.types.Object, LIVE_ATTR)
    if hasattr(bpy.types.Object, ANGLES_ATTR):
        delattr(bpy.types.Object, ANGLES_ATTR)
    if SIMPLEX_PG_joint_angle.is_registered:
        bpy.utils.unregister_class(SIMPLEX_PG_joint_angle)
    _RIGS.clear()
    _LAST.clear()


def distinct_pose_keys(pose_ids) -> list:
    """Per distinct pose, the frame offsets and values (0/1) its key is keyed at.

    ``pose_ids[f]`` is the pose shown at frame offset ``f``; each pose's value
    is keyed at the ends of every run where it shows and where it stops
    showing, so LINEAR interpolation holds it through a run and blends
    between consecutive frames where the pose changes.
    """
    ids = np.asarray(pose_ids)
    out = []
    for k in range(int(ids.max()) + 1 if len(ids) else 0):
        v = (ids == k).astype(np.float32)
        keep = np.ones(len(v), dtype=bool)
        keep[1:-1] = (v[1:-1] != v[:-2]) | (v[1:-1] != v[2:])
        f = np.flatnonzero(keep)
        out.append((f, v[f]))
    return out


def bake_distinct_poses(obj, poses, pose_ids, frame_start: int) -> list:
    """Shape keys ``simplex_joint.kkkk``, one per distinct pose, keyed where the poses change.

    Returns the new keys' names.
    """

    remove_baked_keys(obj, JOINT_PREFIX)
    if obj.data.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
    keys = obj.data.shape_keys
    names = []
    for k, p in enumerate(poses):
        kb = obj.shape_key_add(name=f"{JOINT_PREFIX}.{k:04d}", from_mix=False)
        kb.relative_key = keys.reference_key
        kb.data.foreach_set("co", np.asarray(p, dtype=np.float32).ravel())
        kb.value = 0.0
        names.append(kb.name)
    bag = _channelbag(keys, create=True)
    for name, (f, v) in zip(names, distinct_pose_keys(pose_ids)):
        fc = bag.fcurves.new(f'key_blocks["{name}"].value')
        fc.keyframe_points.add(len(f))
        fc.keyframe_points.foreach_set("co", np.stack([f + frame_start, v], axis=1).astype(np.float32).ravel())
        for kp in fc.keyframe_points:
            kp.interpolation = "LINEAR"
        fc.update()
    return names


class OBJECT_OT_simplex_joint_bake(SimplexOperator, bpy.types.Operator):
    """Pose the mesh from its joint bones over the scene's frames and bake one shape key per distinct pose (Esc cancels)"""  # noqa: E501  (the tooltip: one line)

    bl_idname = "object.simplex_joint_bake"
    bl_label = "Bake Joints"
    bl_options = {"REGISTER", "UNDO"}

    relax_steps: IntProperty(
        name="Relax Steps",
        default=200,
        min=0,
        soft_max=2000,
        description="Steps of the Paper and Star relaxations of each band, every pose",
    )
    relax: EnumProperty(
        name="Relax",
        default="smooth",
        items=[
            (
                "smooth",
                "Smooth",
                "Bisecting, then made tangent to the rigid parts where the band meets them (a "
                "bi-Laplacian step); a band that would fold that way keeps the bisecting solve or "
                "goes towards the blend, and what still folds is flattened locally",
            ),
            (
                "plane",
                "Bisecting",
                "The band keeps its rest Laplacian coordinates, turned with it, and the crease "
                "stays in the plane that bisects the angle (free to slide and shrink in it): two "
                "prefactorised sparse solves a pose",
            ),
            (
                "laplacian",
                "Laplacian",
                "The same coordinates with the crease free: it may tilt off the bisecting plane "
                "(5-20 degrees on a hand)",
            ),
            (
                "bilaplacian",
                "Bi-Laplacian",
                "The same coordinates in least squares, the crease held where it "
                "bisects the angle (exact bisection; more folds on a hand)",
            ),
            ("none", "Blend", "The band's nodes turn by their harmonic share of the angle, nothing more"),
            ("paper", "Paper", "The paper's (eps, phi) shape memory, Relax Steps explicit steps"),
            ("star", "Star", "The star shape memory, Relax Steps explicit steps (slow)"),
        ],
        description="How the band around each crease keeps its shape",
    )

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def _start(self, context):
        obj = context.active_object
        scene = context.scene
        specs = load_joints(obj, strict=True)
        if not specs:
            raise core.ParameterError("no joints: add one from two contours first")
        arm, note = stored_armature(context, obj)
        if arm is None:
            raise core.ParameterError("the joint armature is gone: remove the joints and add them again")
        if note:
            self.report({"WARNING"}, note)
        rig, specs = _rig_for(obj, arm, self.relax)
        if self.relax in ("paper", "star"):
            rig.relax_steps = int(self.relax_steps)
            rig.params = solver_params(getattr(obj, SOLVER_ATTR))

        n_frames = scene.frame_end - scene.frame_start + 1
        check_allocation(
            2.0 * n_frames * rig.mesh.n_nodes * 24,
            f"baking {n_frames:,} frames of {rig.mesh.n_nodes:,} nodes",
            "shorten the scene's frame range",
        )
        self._was_live = bool(getattr(obj, LIVE_ATTR, False))
        if self._was_live:  # the bake plays the poses; live posing would add them twice
            setattr(obj, LIVE_ATTR, False)
            self.report({"INFO"}, f"{obj.name}: Live Joints turned off for the bake (its shape key removed)")
        self._obj, self._arm, self._rig, self._specs = obj, arm, rig, specs
        self._frames = list(range(scene.frame_start, scene.frame_end + 1))
        self._keep_frame = scene.frame_current
        self._i, self._poses, self._index, self._ids = 0, [], {}, []

    def _tick(self, context) -> bool:
        """One frame; True when all are done."""
        scene = context.scene
        f = self._frames[self._i]
        scene.frame_set(f)
        angles = tuple(np.round(self._rig.clamp(joint_angles(self._obj, self._arm, self._specs)), 12).tolist())
        if angles not in self._index:  # held poses are computed once
            self._index[angles] = len(self._poses)
            self._poses.append(self._rig.pose(angles, clamp=False))
        self._ids.append(self._index[angles])
        self._i += 1
        context.window_manager.progress_update(self._i)
        return self._i >= len(self._frames)

    def _finish(self, context):
        context.window_manager.progress_end()
        context.scene.frame_set(self._keep_frame)
        obj = self._obj
        names = bake_distinct_poses(obj, self._poses, self._ids, self._frames[0])
        self.report(
            {"INFO"},
            f"{obj.name}: {len(self._specs)} joint(s) baked to {len(names)} shape keys "
            f"(one per distinct pose), frames {self._frames[0]}-{self._frames[-1]}",
        )
        return {"FINISHED"}

    def execute(self, context):
        try:
            self._start(context)
        except core.SimplexError as exc:
            return self.refuse(exc, f"Cannot bake the joints of {context.active_object.name!r}")
        context.window_manager.progress_begin(0, len(self._frames))
        try:
            while not self._tick(context):
                pass
        except core.SimplexError as exc:
            context.window_manager.progress_end()
            context.scene.frame_set(self._keep_frame)
            return self.refuse(exc, f"Cannot bake the joints of {self._obj.name!r}")
        return self._finish(context)

    def invoke(self, context, event):
        if bpy.app.background:
            return self.execute(context)
        try:
            self._start(context)
        except core.SimplexError as exc:
            return self.refuse(exc, f"Cannot bake the joints of {context.active_object.name!r}")
        wm = context.window_manager
        wm.progress_begin(0, len(self._frames))
        self._timer = wm.event_timer_add(0.001, window=context.window)
        self._tick_end = None  # when the last tick's frames ended (the UI's time is from there)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self._stop(context)
            context.window_manager.progress_end()
            if getattr(self, "_was_live", False):
                setattr(self._obj, LIVE_ATTR, True)  # as it was
            context.scene.frame_set(self._keep_frame)
            self.report(
                {"WARNING"},
                f"joint bake cancelled at frame {self._frames[self._i - 1] if self._i else '-'}: "
                "nothing was baked, the earlier bake (if any) is kept",
            )
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            t = _clock()
            end = getattr(self, "_tick_end", None)
            budget = modal_slice(t - end if end is not None else 0.0)  # as Measure Joint: frames for that long
            done = self._tick(context)
            while not done and _clock() - t < budget:
                done = self._tick(context)
            self._tick_end = _clock()
        except ReferenceError:  # an undo reloaded the scene under it
            self._stop(context)
            context.window_manager.progress_end()
            self.report(
                {"WARNING"},
                "joint bake stopped: the scene was reloaded (undo, or a change in a redo panel); nothing was baked, "
                "the earlier bake (if any) is kept; Bake Joints bakes again",
            )
            return {"CANCELLED"}
        except core.SimplexError as exc:
            self._stop(context)
            context.window_manager.progress_end()
            context.scene.frame_set(self._keep_frame)
            return self.refuse(exc, f"Cannot bake the joints of {self._obj.name!r}")
        if done:
            self._stop(context)
            return self._finish(context)
        return {"RUNNING_MODAL"}

    def _stop(self, context):
        timer = getattr(self, "_timer", None)
        if timer is not None:
            context.window_manager.event_timer_remove(timer)
            self._timer = None


def draw_joints(layout, context) -> None:
    """The Joints panel's body: each joint with its paper articulation angle, limits, edit and remove; add, live, bake.

    For the Simplex tab's Joints sub-panel (any panel may call it).
    """
    obj = context.active_object
    if obj is None or obj.type != "MESH":
        layout.label(text="No active mesh", icon="INFO")
        return
    problem = joint_problem(obj)
    if problem:
        layout.label(text=problem, icon="ERROR")
    hit = _RIGS.get(obj.name)
    points = None
    if hit is not None and obj.data.shape_keys is not None and LIVE_KEY in obj.data.shape_keys.key_blocks:
        points = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
        obj.data.shape_keys.key_blocks[LIVE_KEY].data.foreach_get("co", points)
        points = points.reshape(-1, 3).astype(np.float64)
    specs = load_joints(obj)
    digest = positions_digest(obj) if any("measured" in j for j in specs) else None
    measured = {}  # joint name -> its stored measured range, where it is for the mesh as it is
    stale = 0  # joints whose stored range is stale or missing
    for k, j in enumerate(specs):
        row = layout.row(align=True)
        text = f"{j['name']}: {j['moving']} / {j['reference']}"
        if hit is not None and k < len(hit[1].joints):  # the cached rig: no recomputation on redraw
            angle = hit[1].articulation_angles(points)[k] if points is not None else None
            lo, hi = j.get("limits", DEFAULT_LIMITS)
            if angle is not None:
                text += f"  {math.degrees(angle):.0f}°"
            text += f"  [{math.degrees(lo):.0f}°, {math.degrees(hi):.0f}°]"
        row.label(text=text, icon="CON_KINEMATIC")
        op = row.operator(OBJECT_OT_simplex_joint_edit.bl_idname, text="", icon="GREASEPENCIL")
        op.name = j["name"]
        row.operator(OBJECT_OT_simplex_joint_remove.bl_idname, text="", icon="X").name = j["name"]
        items = getattr(obj, ANGLES_ATTR, None)
        if items is not None and j["name"] in items:  # the keyable angle, with the joint's limits
            lo, hi = j.get("limits", DEFAULT_LIMITS)
            sub = layout.row(align=True)
            sub.prop(items[j["name"]], "angle", text=f"{j['name']} angle")
            sub.label(text=f"limits {math.degrees(lo):.0f}° to {math.degrees(hi):.0f}°")
        state, m, why = measure_state(obj, j, digest)  # hashing only: drawing never measures
        sub = layout.row(align=True)
        if state == "measured":  # measured by Add / Edit Joint or Measure
            measured[j["name"]] = m
            folds = not measure_covers_limits(m, j.get("limits", DEFAULT_LIMITS))
            sub.label(
                text=f"{measured_text(m, j.get('limits', DEFAULT_LIMITS))} (measured every {m['step']:g}°)",
                icon="ERROR" if folds else "CHECKMARK",
            )
        else:
            stale += 1
            text = (
                f"fold-free range of {j['name']!r} stale: {why}"
                if state == "stale"
                else f"fold-free range of {j['name']!r} not measured (the estimate only)"
            )
            sub.label(text=text, icon="TIME")
        if state != "measured":
            op = sub.operator(OBJECT_OT_simplex_joint_measure.bl_idname, text="Measure", icon="FILE_REFRESH")
            op.name = j["name"]
    if hit is not None:
        for w in hit[1].warnings:  # limits past the estimated turn where the band must fold
            if not any(w.startswith(f"joint {name!r}") for name in measured):  # measured: that says it
                layout.label(text=w, icon="ERROR")
    if stale > 1:
        row = layout.row(align=True)
        row.operator_context = "INVOKE_DEFAULT"
        op = row.operator(OBJECT_OT_simplex_joint_measure.bl_idname, text=f"Measure {stale} Stale", icon="FILE_REFRESH")
        op.name = ""
    row = layout.row(align=True)
    row.operator_context = "INVOKE_DEFAULT"
    row.operator(OBJECT_OT_simplex_joint_add.bl_idname, icon="ADD")
    row.operator(OBJECT_OT_simplex_joint_from_selection.bl_idname, icon="RESTRICT_SELECT_OFF", text="From Selection")
    row.operator(OBJECT_OT_simplex_joint_bake.bl_idname, icon="SHAPEKEY_DATA")
    if hasattr(obj, LIVE_ATTR):
        layout.prop(obj, LIVE_ATTR, icon="PLAY")


classes = (
    OBJECT_OT_simplex_joint_add,
    OBJECT_OT_simplex_joint_from_selection,
    OBJECT_OT_simplex_joint_edit,
    OBJECT_OT_simplex_joint_remove,
    OBJECT_OT_simplex_joint_measure,
    OBJECT_OT_simplex_joint_bake,
)
