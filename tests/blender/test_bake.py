"""Baking states to shape keys: scrubbing the timeline plays back exactly what was recorded."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object, icosphere

from simplex_addon.operators import bridge
from simplex_addon.operators.bake import action_fcurves, bake_shape_keys, baked_key_names


def evaluated_points(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    with bridge.evaluated_mesh(obj, dg) as me:
        return bridge.read_mesh_arrays(me).points


def make_states(points, k, seed=0):
    rng = np.random.default_rng(seed)
    return np.stack([points * (1 + 0.1 * i) + 0.01 * rng.standard_normal(points.shape) for i in range(k)])


def test_evaluated_positions_at_each_baked_frame_equal_the_state():
    v, t = icosphere(2)
    obj = add_mesh_object("ball", v, t)
    states = make_states(v, 5)
    names = bake_shape_keys(obj, states, frame_start=10, frame_step=3)
    assert names == baked_key_names(obj) and len(names) == 5
    for k in range(5):
        bpy.context.scene.frame_set(10 + 3 * k)
        np.testing.assert_allclose(evaluated_points(obj), states[k].astype(np.float32), atol=1e-6)
    # halfway between two states the mesh is their average (linear interpolation)
    bpy.context.scene.frame_set(10 + 3 * 1)
    bpy.context.scene.frame_set(10 + 3 * 1 + 1)  # a third of the way from state 1 to 2
    expect = states[1] + (states[2] - states[1]) / 3
    np.testing.assert_allclose(evaluated_points(obj), expect, atol=1e-5)
    # before the range: the first state; after it: the last
    bpy.context.scene.frame_set(1)
    np.testing.assert_allclose(evaluated_points(obj), states[0], atol=1e-6)
    bpy.context.scene.frame_set(100)
    np.testing.assert_allclose(evaluated_points(obj), states[-1], atol=1e-6)


def test_rebake_replaces_only_its_own_keys():
    v, t = icosphere(1)
    obj = add_mesh_object("ball", v, t)
    obj.shape_key_add(name="Basis", from_mix=False)
    mine = obj.shape_key_add(name="smile", from_mix=False)
    mine.data.foreach_set("co", (v * 1.5).astype(np.float32).ravel())
    mine.value = 0.0
    mine.keyframe_insert("value", frame=1)
    bake_shape_keys(obj, make_states(v, 4))
    bake_shape_keys(obj, make_states(v, 3, seed=1))
    names = [kb.name for kb in obj.data.shape_keys.key_blocks]
    assert names[:2] == ["Basis", "smile"]
    assert baked_key_names(obj) == ["simplex_bake.0000", "simplex_bake.0001", "simplex_bake.0002"]
    paths = sorted(fc.data_path for fc in action_fcurves(obj.data.shape_keys))
    assert 'key_blocks["smile"].value' in paths  # the user's animation stays
    assert len([p for p in paths if "simplex_bake" in p]) == 3  # old curves gone, no dangling ones
    co = np.empty(3 * len(v), dtype=np.float32)
    obj.data.shape_keys.key_blocks["smile"].data.foreach_get("co", co)
    np.testing.assert_allclose(co.reshape(-1, 3), v * 1.5, rtol=1e-6)


def test_bake_survives_save_and_reopen(tmp_path):
    v, t = icosphere(1)
    obj = add_mesh_object("ball", v, t)
    states = make_states(v, 3)
    bake_shape_keys(obj, states, frame_start=1, frame_step=2)
    path = tmp_path / "bake.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    obj = bpy.data.objects["ball"]
    bpy.context.scene.frame_set(5)
    np.testing.assert_allclose(evaluated_points(obj), states[2], atol=1e-6)


def test_bad_states_are_refused_before_anything_changes():
    v, t = icosphere(1)
    obj = add_mesh_object("ball", v, t)
    with pytest.raises(ValueError, match=r"states have shape \(2, 5, 3\); the mesh needs \(k, 42, 3\)"):
        bake_shape_keys(obj, np.zeros((2, 5, 3)))
    bad = make_states(v, 3)
    bad[1, 4, 0] = np.nan
    with pytest.raises(ValueError, match=r"not finite: 1 of 3 \(first: state 1\)"):
        bake_shape_keys(obj, bad)
    assert obj.data.shape_keys is None
