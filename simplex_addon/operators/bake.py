"""Bake a sequence of node positions to shape keys with keyframed values.

State ``k`` becomes shape key ``<prefix>.<kkkk>`` (relative to the Basis), and
its value is keyed 0 -> 1 -> 0 at frames ``start + (k-1) step``,
``start + k step``, ``start + (k+1) step`` with LINEAR interpolation, so at
frame ``start + k step`` the evaluated mesh is exactly state ``k`` and between
two recorded states it blends linearly. The first state holds before the
range, the last after it.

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

__all__ = ["BAKE_PREFIX", "bake_shape_keys", "remove_baked_keys", "baked_key_names", "action_fcurves"]

BAKE_PREFIX = "simplex_bake"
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
    from bpy_extras import anim_utils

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


def remove_baked_keys(obj, prefix: str = BAKE_PREFIX) -> int:
    """Remove the shape keys and F-curves of an earlier bake with ``prefix``.

    Returns the number of keys removed. The Basis and other keys stay.
    """
    keys = obj.data.shape_keys
    if keys is None:
        return 0
    names = set(baked_key_names(obj, prefix))
    bag = _channelbag(keys, create=False)
    if bag is not None:
        for fc in list(bag.fcurves):
            if any(fc.data_path == f'key_blocks["{n}"].value' for n in names):
                bag.fcurves.remove(fc)
    for n in names:
        obj.shape_key_remove(keys.key_blocks[n])
    return len(names)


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
    if frame_step < 1:
        raise ValueError(f"frame step must be at least 1; got {frame_step}")
    if not np.isfinite(states).all():
        bad = np.flatnonzero(~np.isfinite(states).all(axis=(1, 2)))
        raise ValueError(f"states are not finite: {len(bad)} of {len(states)} (first: state {int(bad[0])})")
    remove_baked_keys(obj, prefix)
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
    bag = _channelbag(keys, create=True)
    m = len(states)
    frames = frame_start + frame_step * np.arange(m, dtype=np.float32)
    for k, name in enumerate(names):
        lo, hi = max(k - 1, 0), min(k + 1, m - 1)
        f = np.unique(frames[[lo, k, hi]])
        vals = (f == frames[k]).astype(np.float32)
        fc = bag.fcurves.new(f'key_blocks["{name}"].value')
        fc.keyframe_points.add(len(f))
        fc.keyframe_points.foreach_set("co", np.stack([f, vals], axis=1).ravel())
        for kp in fc.keyframe_points:  # at most three points per curve
            kp.interpolation = "LINEAR"
        fc.update()
    return names
