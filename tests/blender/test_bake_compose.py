"""Bakes that fit into a shot: they leave the frame range alone, start at the current frame, and compose."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object, icosphere, simplex_ball

from simplex_addon.operators import bake, bridge
from simplex_addon.operators.bake import bake_segments, bake_shape_keys, baked_key_names, shape_at_frame
from simplex_addon.operators.ops.morph import MORPH_PREFIX


def evaluated_points(obj):
    dg = bpy.context.evaluated_depsgraph_get()
    with bridge.evaluated_mesh(obj, dg) as me:
        return bridge.read_mesh_arrays(me).points


def simplex_object(name="Ball", subdivisions=2, noise=0.0):
    return simplex_ball(subdivisions, name, vertex_noise=noise)


def shot(start=1, end=120, current=1):
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = start, end
    scene.frame_set(current)
    return scene


# ------------------------------------------------------------------ the frame range
def test_a_bake_starts_at_the_current_frame_and_leaves_the_shots_range():
    obj = simplex_object(noise=0.02)
    scene = shot(1, 120, current=30)
    assert bpy.ops.object.simplex_bake(steps=10, every=5) == {"FINISHED"}
    assert (scene.frame_start, scene.frame_end) == (1, 120)
    assert bake_segments(obj.data.shape_keys)[bake.BAKE_PREFIX][:3] == (30, 1, 3)
    scene.frame_set(30)
    np.testing.assert_allclose(evaluated_points(obj), bridge.read_positions32(obj), atol=1e-6)
    scene.frame_set(32)
    assert np.abs(evaluated_points(obj) - bridge.read_positions32(obj)).max() > 1e-4  # the solve moved it


def test_a_frame_start_given_is_used_and_the_range_is_extended_only_on_request():
    simplex_object()
    scene = shot(1, 120, current=7)
    assert bpy.ops.object.simplex_bake(steps=20, every=5, frame_start=110, frame_step=5) == {"FINISHED"}
    assert (scene.frame_start, scene.frame_end) == (1, 120)  # the bake runs to 130, the range stays
    assert bpy.ops.object.simplex_bake(steps=20, every=5, frame_start=110, frame_step=5, extend_range=True) == {
        "FINISHED"
    }
    assert (scene.frame_start, scene.frame_end) == (1, 130)  # widened, never shrunk
    assert bpy.ops.object.simplex_bake(steps=10, every=5, frame_start=3, extend_range=True) == {"FINISHED"}
    assert (scene.frame_start, scene.frame_end) == (1, 130)
    assert scene.frame_current == 7


def test_the_morph_bakes_from_the_current_frame_and_leaves_the_range():
    a = simplex_object("Ball")
    b = simplex_object("Egg")
    eb = bridge.read_positions32(b) * np.array([1.0, 0.8, 1.3], dtype=np.float32)
    bridge.write_positions(b, eb)
    bpy.context.view_layer.objects.active = a
    a.simplex_solver.morph_target = b
    a.simplex_solver.morph_steps, a.simplex_solver.morph_every = 20, 5
    scene = shot(1, 120, current=40)
    assert bpy.ops.object.simplex_morph() == {"FINISHED"}
    assert (scene.frame_start, scene.frame_end) == (1, 120)
    start, step, m, _ = bake_segments(a.data.shape_keys)[MORPH_PREFIX]
    assert (start, step) == (40, 1) and m == len(baked_key_names(a, MORPH_PREFIX))
    # the redo panel's steps and every override the object's
    assert bpy.ops.object.simplex_morph(steps=30, every=15, frame_start=40) == {"FINISHED"}
    sparse = len(baked_key_names(a, MORPH_PREFIX))
    assert bpy.ops.object.simplex_morph(steps=30, every=3, frame_start=40) == {"FINISHED"}
    assert len(baked_key_names(a, MORPH_PREFIX)) > sparse >= 3


# ------------------------------------------------------------------ composition
def test_a_solve_bake_after_a_morph_cuts_it_and_only_one_weighs_in():
    v, t = icosphere(1)
    obj = add_mesh_object("ball", v, t)
    morph_states = np.stack([v * (1 + 0.05 * k) for k in range(5)])  # frames 1..9, step 2
    bake_shape_keys(obj, morph_states, frame_start=1, frame_step=2, prefix=MORPH_PREFIX)
    final = morph_states[-1]
    solve_states = np.stack([final + 0.01 * k for k in range(4)])  # frames 15..18
    bake_shape_keys(obj, solve_states, frame_start=15, frame_step=1)
    scene = bpy.context.scene
    for f, want in (
        (1, morph_states[0]),
        (5, morph_states[2]),
        (9, final),
        (12, final),
        (14, final),
        (15, solve_states[0]),
        (17, solve_states[2]),
        (40, solve_states[-1]),
    ):
        scene.frame_set(f)
        np.testing.assert_allclose(evaluated_points(obj), want, atol=1e-5, err_msg=f"frame {f}")
        np.testing.assert_allclose(shape_at_frame(obj, f), want, atol=1e-5, err_msg=f"frame {f}")
    # the keys' values sum to one at every frame: exactly one segment weighs in
    keys = obj.data.shape_keys
    for f in range(1, 25):
        scene.frame_set(f)
        total = sum(kb.value for kb in keys.key_blocks[1:])
        assert total == pytest.approx(1.0, abs=1e-6), f
    # a bake in the middle of the morph cuts it there; removing it brings the morph's end back
    bake_shape_keys(obj, np.stack([v * 2.0, v * 2.1]), frame_start=5, frame_step=1, prefix="simplex_joint")
    scene.frame_set(3)
    np.testing.assert_allclose(evaluated_points(obj), morph_states[1], atol=1e-5)
    scene.frame_set(8)
    np.testing.assert_allclose(evaluated_points(obj), v * 2.1, atol=1e-5)
    assert bake.remove_baked_keys(obj, "simplex_joint") == 2
    scene.frame_set(12)
    np.testing.assert_allclose(evaluated_points(obj), final, atol=1e-5)


def test_the_solve_bake_goes_on_from_the_shape_shown_at_its_first_frame():
    obj = simplex_object(noise=0.02)
    base = bridge.read_positions32(obj).copy()
    grown = base * 1.3
    bake_shape_keys(obj, np.stack([base, grown]), frame_start=1, frame_step=10, prefix=MORPH_PREFIX)
    shot(1, 120, current=20)
    assert bpy.ops.object.simplex_bake(steps=4, every=2) == {"FINISHED"}
    scene = bpy.context.scene
    scene.frame_set(20)
    np.testing.assert_allclose(evaluated_points(obj), grown, atol=1e-5)  # no jump back to the Basis
    # a clean re-bake removes the morph and starts from the Basis
    assert bpy.ops.object.simplex_bake(steps=4, every=2, clean=True) == {"FINISHED"}
    assert not baked_key_names(obj, MORPH_PREFIX)
    scene.frame_set(20)
    np.testing.assert_allclose(evaluated_points(obj), base, atol=1e-6)


def test_apply_final_shape_writes_it_to_the_mesh_and_removes_the_bakes():
    obj = simplex_object(noise=0.02)
    user = obj.shape_key_add(name="Basis", from_mix=False) and obj.shape_key_add(name="smile", from_mix=False)
    base = bridge.read_positions32(obj).copy()
    offset = np.zeros_like(base)
    offset[:, 2] = 0.1
    user.data.foreach_set("co", (base + offset).ravel())
    user.value = 0.0
    shot(1, 120, current=1)
    assert bpy.ops.object.simplex_bake(steps=10, every=5) == {"FINISHED"}
    final = shape_at_frame(obj, bake.final_bake_frame(obj))
    assert bpy.ops.object.simplex_bake_apply(frame="FINAL") == {"FINISHED"}
    assert not baked_key_names(obj)
    np.testing.assert_allclose(bridge.read_positions32(obj), final, atol=1e-6)
    names = [kb.name for kb in obj.data.shape_keys.key_blocks]
    assert names == ["Basis", "smile"]
    co = np.empty(base.size, dtype=np.float32)
    obj.data.shape_keys.key_blocks["smile"].data.foreach_get("co", co)
    np.testing.assert_allclose(co.reshape(-1, 3) - final, offset, atol=1e-6)  # the user's key keeps its offset
    with pytest.raises(RuntimeError, match="no simplex bake"):
        bpy.ops.object.simplex_bake_apply(frame="FINAL")


def test_clear_bakes_removes_every_kind_and_reports_it():
    obj = simplex_object()
    p = bridge.read_positions32(obj)
    bake_shape_keys(obj, np.stack([p, p * 1.1]), prefix=MORPH_PREFIX)
    bake_shape_keys(obj, np.stack([p, p * 1.2, p * 1.3]), frame_start=10)
    assert bpy.ops.object.simplex_bake_clear() == {"FINISHED"}
    assert [kb.name for kb in obj.data.shape_keys.key_blocks] == ["Basis"]
    assert not bake_segments(obj.data.shape_keys)


# ------------------------------------------------------------------ progress and Esc
class Event:
    def __init__(self, type, value="NOTHING"):
        self.type, self.value = type, value


def test_the_interactive_bake_steps_on_timers_and_escape_leaves_the_scene_as_it_was():
    obj = simplex_object(noise=0.02)
    before = bridge.read_positions32(obj).copy()

    op = _driven_bake(steps=9, every=3)
    assert op.prepare_modal(bpy.context)
    assert op.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    assert op._k == 1 and "state 1/3" in op._status()
    assert op.modal(bpy.context, Event("ESC", "PRESS")) == {"CANCELLED"}
    assert obj.data.shape_keys is None
    np.testing.assert_array_equal(bridge.read_positions32(obj), before)
    op = _driven_bake(steps=9, every=3)
    op.prepare_modal(bpy.context)
    assert [op.modal(bpy.context, Event("TIMER")) for _ in range(3)] == [{"RUNNING_MODAL"}] * 2 + [{"FINISHED"}]
    assert len(baked_key_names(obj)) == 4


def _driven_bake(**props):
    from simplex_addon.operators.base import SimplexOperator
    from simplex_addon.operators.ops.solve import OBJECT_OT_simplex_bake

    class DrivenBake(SimplexOperator):
        """The bake operator's own methods on a plain object (reports collected; the mixin's report path)."""

    for name in ("_prepare", "_record", "_finish", "prepare_modal", "_status", "_tick", "_end"):
        setattr(DrivenBake, name, getattr(OBJECT_OT_simplex_bake, name))
    from simplex_addon.operators.ops.solve import TimerModal

    DrivenBake.modal = TimerModal.modal
    DrivenBake._stop_timer = TimerModal._stop_timer
    op = DrivenBake()
    op.steps, op.every, op.frame_start, op.frame_step = props.get("steps", 0), props.get("every", 0), 1, 1
    op.extend_range, op.use_fit, op.clean = False, False, False
    op.reports = []
    op.report = lambda kind, text: op.reports.append((set(kind), text))
    return op


def test_a_users_shape_key_stays_on_top_of_a_bake_and_is_not_counted_twice():
    obj = simplex_object(noise=0.02)
    base = bridge.read_positions32(obj).copy()
    obj.shape_key_add(name="Basis", from_mix=False)
    smile = obj.shape_key_add(name="smile", from_mix=False)
    offset = np.zeros_like(base)
    offset[:, 2] = 0.1
    smile.data.foreach_set("co", (base + offset).ravel())
    smile.value = 0.5
    shot(1, 120, current=1)
    assert bpy.ops.object.simplex_bake(steps=4, every=2) == {"FINISHED"}
    bpy.context.scene.frame_set(1)
    np.testing.assert_allclose(evaluated_points(obj), base + 0.5 * offset, atol=1e-6)
