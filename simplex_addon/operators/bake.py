"""Bake a sequence of node positions to shape keys with keyframed values.

State ``k`` becomes shape key ``<prefix>.<kkkk>`` (relative to the Basis), and
its value is keyed 0 -> 1 -> 0 at frames ``start + (k-1) step``,
``start + k step``, ``start + (k+1) step`` with LINEAR interpolation, so at
frame ``start + k step`` the evaluated mesh is exactly state ``k`` and between
two recorded states it blends linearly.

Bakes compose. Every bake is a *segment* of the timeline (its prefix, first
frame, frame step and number of states are stored on the Key data-block), and
at any frame exactly one segment weighs in: the latest one that has started.
A segment's last state holds until the next segment starts (then its keys are
0), the first segment's first state holds before it, and a later segment's
keys are 0 before its start. So a solve baked after a morph shows the morph
up to the solve's first frame, and only the solve from there on; a bake in the
middle of another cuts the earlier one at its start. The F-curves of every
segment are rewritten by :func:`compose_bakes` whenever a bake is added or
removed.

A re-bake with the same prefix removes that prefix's keys and F-curves first
and leaves every other shape key (the user's) and its animation alone.

Blender 4.4+ stores F-curves in channel bags of slotted actions
(``Action.fcurves`` is gone in 5.0); 4.2-4.3 use ``Action.fcurves``. 5.0 has
helpers for the channel bag in ``bpy_extras.anim_utils``; 4.4 and 4.5 lack
``action_ensure_channelbag_for_slot``, so there the bag is reached through the
action's first layer and keyframe strip, as that helper does.
"""

from __future__ import annotations

import bpy
import numpy as np
from bpy_extras import anim_utils

from . import bridge
from .base import poll_mesh_object
from .store import BAKE_PREFIX, BAKE_PREFIXES, MORPH_LEG_OF_PROP, MORPH_LEGS_PROP, SEGMENTS_PROP

__all__ = [
    "BAKE_PREFIX",
    "BAKE_PREFIXES",
    "bake_shape_keys",
    "remove_baked_keys",
    "remove_all_bakes",
    "baked_key_names",
    "action_fcurves",
    "bake_segments",
    "compose_bakes",
    "shape_at_frame",
    "bake_start_frame",
    "finish_bake_range",
    "final_bake_frame",
    "key_leg_visibility",
    "morph_legs_of",
    "remove_morph_legs",
]

SLOTTED = bpy.app.version >= (4, 4, 0)


def _key_name(prefix: str, k: int) -> str:
    return f"{prefix}.{k:04d}"


def baked_key_names(obj, prefix: str = BAKE_PREFIX) -> list[str]:
    """Names of the shape keys a bake with ``prefix`` made, in order."""
    keys = obj.data.shape_keys
    if keys is None:
        return []
    return sorted(kb.name for kb in keys.key_blocks if kb.name.startswith(prefix + "."))


def _channelbag(key, create: bool):
    """The F-curve container for a Key data-block's animation (None if absent and not created)."""
    ad = key.animation_data
    if ad is None:
        if not create:
            return None
        ad = key.animation_data_create()
    action = ad.action
    if action is None:
        if not create:
            return None
        action = bpy.data.actions.new(f"{key.user.name}_simplex_bake")
        ad.action = action
    if not SLOTTED:
        return action  # has .fcurves
    slot = ad.action_slot
    if slot is None:
        if not create:
            return None
        slot = action.slots.new(id_type="KEY", name=key.name)
        ad.action_slot = slot
    if hasattr(anim_utils, "action_ensure_channelbag_for_slot"):  # 5.0+
        if create:
            return anim_utils.action_ensure_channelbag_for_slot(action, slot)
        return anim_utils.action_get_channelbag_for_slot(action, slot)
    return _channelbag_44(action, slot, create)


def _channelbag_44(action, slot, create: bool):
    """Blender 4.4/4.5: the slot's channel bag, found in any strip or made in the first one."""
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot)
            if bag is not None:
                return bag
    if not create:
        return None
    layer = action.layers[0] if len(action.layers) else action.layers.new("Layer")
    strip = layer.strips[0] if len(layer.strips) else layer.strips.new(type="KEYFRAME")
    return strip.channelbag(slot, ensure=True)


def action_fcurves(key) -> list:
    """The F-curves animating a Key data-block (both action layouts)."""
    bag = _channelbag(key, create=False)
    return [] if bag is None else list(bag.fcurves)


# ------------------------------------------------------------------ segments
def bake_segments(key) -> dict:
    """``{prefix: (first_frame, frame_step, n_states, order)}`` of the bakes stored on a Key data-block.

    ``order`` counts bakes: of two segments starting at the same frame, the
    later bake wins. Entries whose keys are gone (removed by hand) are left out.
    """
    if key is None:
        return {}
    raw = key.get(SEGMENTS_PROP)
    if raw is None:
        return {}
    out = {}
    names = {kb.name for kb in key.key_blocks}
    for prefix in raw.keys():
        try:
            start, step, m, order = (int(x) for x in raw[prefix])
        except (TypeError, ValueError):  # damaged by hand: that bake is left as it is
            continue
        if m >= 1 and step >= 1 and _key_name(prefix, 0) in names:
            out[prefix] = (start, step, m, order)
    return out


def _store_segments(key, segments: dict) -> None:
    if segments:
        key[SEGMENTS_PROP] = {p: list(v) for p, v in segments.items()}
    elif SEGMENTS_PROP in key:
        del key[SEGMENTS_PROP]


def _curve_points(frames: np.ndarray, k: int, cut, has_before: bool):
    """``(frame, value, interpolation)`` keyframes of state ``k``'s key within its segment.

    ``frames`` are the segment's frames, ``cut`` the first frame of the next
    segment (None: none follows), ``has_before``: a segment starts earlier.
    """
    m = len(frames)
    f = float(frames[k])
    if cut is not None and f >= cut:
        return [(f, 0.0, "CONSTANT")]  # cut off by a later segment: never shown
    last = k == m - 1 or (cut is not None and frames[k + 1] >= cut)
    pts = []
    if k == 0:
        if has_before:
            pts.append((f - 1.0, 0.0, "CONSTANT"))  # 0 up to the segment's first frame
    else:
        pts.append((float(frames[k - 1]), 0.0, "LINEAR"))
    if last:
        pts.append((f, 1.0, "CONSTANT"))  # holds until the next segment starts
        if cut is not None:
            pts.append((float(cut), 0.0, "CONSTANT"))
    else:
        pts.append((f, 1.0, "LINEAR"))
        pts.append((float(frames[k + 1]), 0.0, "LINEAR"))
    return pts


def compose_bakes(obj) -> None:
    """Rewrite the F-curves of every stored bake so that only the active segment weighs in.

    See the module docstring for the rule. Keys that are not the add-on's,
    and their animation, are left alone.
    """
    keys = obj.data.shape_keys
    segments = bake_segments(keys)
    if not segments:
        return
    bag = _channelbag(keys, create=True)
    curves = {fc.data_path: fc for fc in bag.fcurves}
    order = sorted(segments, key=lambda p: (segments[p][0], segments[p][3]))
    for i, prefix in enumerate(order):
        start, step, m, _ = segments[prefix]
        later = [segments[q][0] for q in order[i + 1 :]]
        cut = later[0] if later else None
        has_before = any(segments[q][0] < start for q in order[:i])
        frames = start + step * np.arange(m)
        for k in range(m):  # one curve per recorded state (dozens), at most three points each
            name = _key_name(prefix, k)
            if name not in keys.key_blocks:
                continue
            path = f'key_blocks["{name}"].value'
            fc = curves.get(path)
            if fc is None:
                fc = bag.fcurves.new(path)
            pts = _curve_points(frames, k, cut, has_before)
            kps = fc.keyframe_points
            while len(kps) > len(pts):
                kps.remove(kps[len(kps) - 1], fast=True)
            if len(kps) < len(pts):
                kps.add(len(pts) - len(kps))
            kps.foreach_set("co", np.array([(p[0], p[1]) for p in pts], dtype=np.float32).ravel())
            for kp, p in zip(kps, pts):
                kp.interpolation = p[2]
                kp.handle_left_type = kp.handle_right_type = "VECTOR"
            fc.extrapolation = "CONSTANT"
            fc.update()


def _remove_prefix(obj, prefix: str) -> int:
    keys = obj.data.shape_keys
    if keys is None:
        return 0
    names = set(baked_key_names(obj, prefix))
    bag = _channelbag(keys, create=False)
    if bag is not None:
        paths = {f'key_blocks["{n}"].value' for n in names}
        for fc in list(bag.fcurves):
            if fc.data_path in paths:
                bag.fcurves.remove(fc)
    for n in names:
        obj.shape_key_remove(keys.key_blocks[n])
    segments = bake_segments(keys)
    raw = keys.get(SEGMENTS_PROP)
    if raw is not None and prefix in raw.keys():
        segments.pop(prefix, None)
        _store_segments(keys, segments)
    return len(names)


def remove_baked_keys(obj, prefix: str = BAKE_PREFIX) -> int:
    """Remove the shape keys and F-curves of an earlier bake with ``prefix``.

    Returns the number of keys removed. The Basis and other keys stay; the
    other bakes are composed anew (the removed segment no longer cuts them).
    """
    n = _remove_prefix(obj, prefix)
    if n:
        compose_bakes(obj)
    return n


def remove_all_bakes(obj) -> int:
    """Remove every bake of the add-on (solve/fit, morph, joints, and any stored segment); the number of keys."""
    keys = obj.data.shape_keys
    prefixes = set(BAKE_PREFIXES) | set(bake_segments(keys))
    return sum(_remove_prefix(obj, p) for p in sorted(prefixes))


def final_bake_frame(obj):
    """The frame of the last state of the segment that ends last (None without a stored bake)."""
    segments = bake_segments(obj.data.shape_keys) if obj.type == "MESH" else {}
    if not segments:
        return None
    return max(start + step * (m - 1) for start, step, m, _ in segments.values())


def shape_at_frame(obj, frame: float, exclude_prefix: str | None = None, only_bakes: bool = False) -> np.ndarray:
    """The shape-key mix of a mesh object at ``frame``: ``(n, 3) float32``, object space.

    The Basis plus every unmuted key's value (its F-curve evaluated at
    ``frame``, else its value) times its offset from its relative key, as
    Blender mixes relative keys (vertex groups and modifiers are not applied).
    Keys of ``exclude_prefix`` are left out; with ``only_bakes`` every key
    that is not a stored bake's is too.
    """
    mesh = obj.data
    n = len(mesh.vertices)
    keys = mesh.shape_keys
    base = np.empty(3 * n, dtype=np.float32)
    if keys is None or keys.reference_key is None:
        mesh.attributes["position"].data.foreach_get("vector", base)
        return base.reshape(n, 3)
    ref = keys.reference_key
    ref.data.foreach_get("co", base)
    bakes = set(bake_segments(keys))
    curves = {fc.data_path: fc for fc in action_fcurves(keys)} if keys.use_relative else {}
    out = base.astype(np.float64)
    co = np.empty(3 * n, dtype=np.float32)
    rel = np.empty(3 * n, dtype=np.float32)
    for kb in keys.key_blocks:  # one pass per key (dozens), arrays in bulk
        if kb == ref or kb.mute or (exclude_prefix and kb.name.startswith(exclude_prefix + ".")):
            continue
        if only_bakes and kb.name.rpartition(".")[0] not in bakes:
            continue
        fc = curves.get(f'key_blocks["{kb.name}"].value')
        value = fc.evaluate(frame) if fc is not None and not fc.mute else kb.value
        if value == 0.0:
            continue
        kb.data.foreach_get("co", co)
        kb.relative_key.data.foreach_get("co", rel)
        out += value * (co.astype(np.float64) - rel)
    return out.astype(np.float32).reshape(n, 3)


# ------------------------------------------------------------------ frames of an operator's bake
def bake_start_frame(op, scene) -> int:
    """The first frame of an operator's bake: its Frame Start if set, else the scene's current frame.

    The chosen frame is written back to the operator, so a redo keeps it.
    """
    props = getattr(op, "properties", None)  # None: a plain object standing in for the operator (tests)
    if props is not None and not props.is_property_set("frame_start"):
        op.frame_start = scene.frame_current
    return int(op.frame_start)


def finish_bake_range(op, scene, first: int, last: int) -> str:
    """Extend the scene's frame range to ``first..last`` if the operator asks (never shrinks it).

    Returns a few words for the operator's report.
    """
    if getattr(op, "extend_range", False):
        if first < scene.frame_start:
            scene.frame_start = first
        if last > scene.frame_end:
            scene.frame_end = last
        return f"frames {first}-{last} (scene range now {scene.frame_start}-{scene.frame_end})"
    outside = first < scene.frame_start or last > scene.frame_end
    return f"frames {first}-{last}" + (
        f" (beyond the scene's {scene.frame_start}-{scene.frame_end}: turn on Extend Range to widen it)"
        if outside
        else ""
    )


def bake_frame_property(name: str):
    """One of :func:`bake_frame_properties` (a call, not a subscript, in a class body's annotation)."""
    return bake_frame_properties()[name]


def bake_frame_properties():
    """The frame properties every bake operator shares (annotations for a class body)."""
    return {
        "frame_start": bpy.props.IntProperty(
            name="Frame Start",
            default=1,
            description="Frame of the first recorded state (unset: the current frame)",
        ),
        "frame_step": bpy.props.IntProperty(
            name="Frame Step", default=1, min=1, description="Frames between two recorded states"
        ),
        "extend_range": bpy.props.BoolProperty(
            name="Extend Range",
            default=False,
            description="Widen the scene's frame range to hold the bake (it is never shrunk; off: the "
            "shot's range is left as it is)",
        ),
    }


def bake_shape_keys(obj, states, frame_start: int = 1, frame_step: int = 1, prefix: str = BAKE_PREFIX):
    """Record states as shape keys whose keyframed values play them back.

    Parameters
    ----------
    obj : bpy.types.Object
        A mesh object; its current vertex positions become the Basis if it has
        no shape keys yet.
    states : (k, n, 3) array-like of float
        Node positions (object space) of every recorded state.
    frame_start, frame_step : int
        State ``i`` is shown at frame ``frame_start + i * frame_step``.
    prefix : str
        Name prefix of the keys; a re-bake with the same prefix replaces them.

    Returns
    -------
    list of str
        The new keys' names.

    Raises
    ------
    ValueError
        States that do not match the mesh's vertex count, or ``frame_step < 1``.
    """
    states = np.asarray(states, dtype=np.float32)
    n = len(obj.data.vertices)
    if states.ndim != 3 or states.shape[1:] != (n, 3):
        raise ValueError(f"states have shape {states.shape}; the mesh needs (k, {n}, 3)")
    if len(states) == 0:
        raise ValueError("no states to bake")
    if frame_step < 1:
        raise ValueError(f"frame step must be at least 1; got {frame_step}")
    if not np.isfinite(states).all():
        bad = np.flatnonzero(~np.isfinite(states).all(axis=(1, 2)))
        raise ValueError(f"states are not finite: {len(bad)} of {len(states)} (first: state {int(bad[0])})")
    _remove_prefix(obj, prefix)
    if obj.data.shape_keys is None:
        obj.shape_key_add(name="Basis", from_mix=False)
    keys = obj.data.shape_keys
    basis = keys.reference_key
    names = []
    for k, state in enumerate(states):  # one key per recorded state (dozens), data set in bulk
        kb = obj.shape_key_add(name=_key_name(prefix, k), from_mix=False)
        kb.relative_key = basis
        kb.data.foreach_set("co", state.ravel())
        kb.value = 0.0
        names.append(kb.name)
    segments = bake_segments(keys)
    order = 1 + max((v[3] for v in segments.values()), default=0)
    segments[prefix] = (int(frame_start), int(frame_step), len(states), order)
    _store_segments(keys, segments)
    compose_bakes(obj)
    return names


# ------------------------------------------------------------------ a morph across structures: one object a leg
_VISIBILITY = ("hide_viewport", "hide_render")


def key_leg_visibility(objects, switches) -> None:
    """Key ``objects`` (one a leg, in order) to take turns: leg ``i`` shows from ``switches[i - 1]`` to
    ``switches[i] - 1`` (the first from the start of time, the last to its end), hidden otherwise.

    Both the viewport and the render visibility are keyed (booleans: constant between keys), so the
    swap plays back, renders headless and is saved with the file; no handler is needed.
    """
    switches = [int(f) for f in switches]
    if len(switches) != len(objects) - 1:
        raise ValueError(f"{len(objects)} legs need {len(objects) - 1} switch frames; got {len(switches)}")
    for i, ob in enumerate(objects):
        on = switches[i - 1] if i else None
        off = switches[i] if i < len(switches) else None
        keys = ([(on - 1, True), (on, False)] if on is not None else []) + (
            [(off - 1, False), (off, True)] if off is not None else []
        )
        for attr in _VISIBILITY:
            for frame, hidden in keys:
                setattr(ob, attr, hidden)
                ob.keyframe_insert(attr, frame=frame)
            setattr(ob, attr, False)  # the keys decide; the stored value is only seen without them


def _object_fcurves(ob):
    ad = ob.animation_data
    if ad is None or ad.action is None:
        return None
    action = ad.action
    if not SLOTTED:
        return action.fcurves
    slot = ad.action_slot
    if slot is None:
        return None
    if hasattr(anim_utils, "action_get_channelbag_for_slot"):
        bag = anim_utils.action_get_channelbag_for_slot(action, slot)
    else:
        bag = _channelbag_44(action, slot, create=False)
    return None if bag is None else bag.fcurves


def morph_legs_of(obj):
    """``(main, record)``: the object a morph across structures ends in and its record, from it or a leg's
    object (a leg is parented to the object it belongs to); ``(None, None)`` without a rig."""
    if obj is None:
        return None, None
    main = obj.parent if obj.get(MORPH_LEG_OF_PROP) is not None and obj.parent is not None else obj
    raw = main.get(MORPH_LEGS_PROP)
    if raw is None:
        return None, None
    import json

    try:
        return main, json.loads(raw)
    except (TypeError, ValueError):
        return None, None


def _legs_of(main) -> list:
    """The leg objects of ``main``'s rig: its children marked as legs (a duplicate of ``main`` has none)."""
    return [ob for ob in main.children if ob.get(MORPH_LEG_OF_PROP) is not None]


def remove_morph_legs(obj) -> int:
    """Undo a morph's legs rig: the legs' objects before the last removed, the last's visibility keys
    dropped (it shows on every frame again). ``obj`` is the last leg's object or another leg's.
    Returns the number of objects removed."""
    main, record = morph_legs_of(obj)
    if main is None:
        return 0
    removed = 0
    for ob in _legs_of(main):
        mesh = ob.data
        bpy.data.objects.remove(ob)
        if mesh is not None and mesh.users == 0:
            bpy.data.meshes.remove(mesh)
        removed += 1
    curves = _object_fcurves(main)
    if curves is not None:
        for fc in list(curves):
            if fc.data_path in _VISIBILITY:
                curves.remove(fc)
    for attr in _VISIBILITY:
        setattr(main, attr, False)
    del main[MORPH_LEGS_PROP]
    return removed


# ------------------------------------------------------------------ operators
class OBJECT_OT_simplex_bake_apply(bpy.types.Operator):
    """Make a bake's shape the mesh itself (its final state, or the current frame's) and remove the simplex bakes"""

    bl_idname = "object.simplex_bake_apply"
    bl_label = "Apply Baked Shape"
    bl_options = {"REGISTER", "UNDO"}

    frame: bpy.props.EnumProperty(
        name="Shape",
        default="FINAL",
        items=[
            ("FINAL", "Final", "The last state of the bake that ends last"),
            ("CURRENT", "Current Frame", "The bakes' shape at the current frame"),
        ],
        description="Which baked shape becomes the mesh",
    )

    @classmethod
    def poll(cls, context):

        return poll_mesh_object(cls, context)

    def execute(self, context):
        obj = context.active_object
        keys = obj.data.shape_keys
        if not bake_segments(keys):
            self.report({"ERROR"}, f"{obj.name!r} has no simplex bake: nothing to apply")
            return {"CANCELLED"}
        frame = final_bake_frame(obj) if self.frame == "FINAL" else context.scene.frame_current
        shape = shape_at_frame(obj, frame, only_bakes=True)
        ref = keys.reference_key
        old = np.empty(shape.size, dtype=np.float32)
        ref.data.foreach_get("co", old)
        delta = shape.ravel() - old
        n = remove_all_bakes(obj)
        main, _ = morph_legs_of(obj)
        if main == obj:  # the object a morph across structures ends in: its earlier legs go with the bake
            remove_morph_legs(obj)
        co = np.empty_like(old)
        kept = 0
        for kb in obj.data.shape_keys.key_blocks:  # the user's keys keep their offsets from the Basis
            if kb != ref and kb.relative_key == ref:
                kb.data.foreach_get("co", co)
                kb.data.foreach_set("co", co + delta)
                kept += 1

        bridge.write_positions(obj, shape)
        self.report(
            {"INFO"},
            f"{obj.name}: the baked shape of frame {frame} is the mesh now; {n} baked keys "
            f"removed" + (f", {kept} other shape keys moved with it" if kept else ""),
        )
        return {"FINISHED"}


class OBJECT_OT_simplex_bake_clear(bpy.types.Operator):
    """Remove every simplex bake of the active object (solve, fit, morph, joints): their shape keys and keyframes"""

    bl_idname = "object.simplex_bake_clear"
    bl_label = "Clear Bakes"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):

        return poll_mesh_object(cls, context)

    def invoke(self, context, event):
        return context.window_manager.invoke_confirm(self, event)

    def execute(self, context):
        obj = context.active_object
        main, _ = morph_legs_of(obj)
        if main is not None and main != obj:  # a leg's object of a morph across structures: the rig goes whole
            obj = main
        kinds = sorted(bake_segments(obj.data.shape_keys))
        n = remove_all_bakes(obj)
        legs = remove_morph_legs(obj) if main is not None else 0
        if not n and main is None:
            self.report({"INFO"}, f"{obj.name}: no simplex bake to clear")
            return {"CANCELLED"}
        if legs and context.view_layer.objects.active is None:
            context.view_layer.objects.active = obj
        self.report(
            {"INFO"},
            f"{obj.name}: {n} baked shape keys removed ({', '.join(kinds) or 'simplex bakes'})"
            + (f", and the morph's {legs} earlier leg object(s) with its keyed visibility" if legs else ""),
        )
        return {"FINISHED"}


classes = (OBJECT_OT_simplex_bake_apply, OBJECT_OT_simplex_bake_clear)
