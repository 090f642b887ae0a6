"""Measure Joint's timer ticks pose for as long as the UI took between them (MODAL_SLICE).

In a real Blender 4.3 window with software GL (scripts/check_ui_window.sh) a redraw took about a
second, and a fixed 0.05 s of posing a tick left the measurement at 5 % of the wall time.
"""

from __future__ import annotations

import math

import bpy
from test_joint_measured import limb  # noqa: F401  (the fixture)

from simplex_addon.operators.ops import joints as joint_ops
from simplex_addon.operators.ops.joints import load_joints


class Event:
    def __init__(self, kind):
        self.type = kind


class Clock:
    """A clock that moves 0.01 s each time it is read, and by ``wait`` when the UI takes time."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        self.now += 0.01
        return self.now

    def wait(self, seconds):
        self.now += seconds


def _stand():
    op = joint_ops.OBJECT_OT_simplex_joint_measure

    class Stand:  # the operator's methods on a plain object (a bpy operator cannot be made by hand)
        _targets, _setup, _begin, _store, _summary, _status, _end, modal = (
            op._targets,
            op._setup,
            op._begin,
            op._store,
            op._summary,
            op._status,
            op._end,
            op.modal,
        )
        refuse, failure, name, measure_step, _timer, _tick_end = op.refuse, op.failure, "", 1.0, None, None

        def __init__(self):
            self.reports = []

        def report(self, kind, msg):
            self.reports.append((kind, msg))

    return Stand()


def test_a_tick_poses_as_long_as_the_ui_took_within_bounds(limb, monkeypatch):  # noqa: F811
    obj, mesh, (a, b) = limb
    assert bpy.ops.object.simplex_joint_add(
        name="elbow",
        moving="crease",
        reference="ref",
        axis_a=a,
        axis_b=b,
        limit_min=0.0,
        limit_max=math.radians(120),
        measure_step=0.0,
    ) == {"FINISHED"}
    clock = Clock()
    monkeypatch.setattr(joint_ops, "_clock", clock)
    self = _stand()
    self._setup(bpy.context)

    def tick(ui_seconds):
        clock.wait(ui_seconds)
        run = self._job[2] if self._job is not None else None
        before = len(run.samples) if run is not None else 0
        assert self.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
        return len(self._job[2].samples) - (before if run is self._job[2] else 0)

    fast = tick(0.0)  # the first tick, and a UI that redraws at once: the floor, 0.05 s
    slow = tick(0.2)  # a UI that took 0.2 s (a slow redraw): as long
    capped = tick(30.0)  # however slow the UI, a tick stays within 0.25 s
    again = tick(0.001)
    lo, hi = joint_ops.MODAL_SLICE
    assert (lo, hi) == (0.05, 0.25)
    assert 3 <= fast <= 6 and 3 <= again <= 6, (fast, again)  # 0.01 s a read of the clock
    assert 17 <= slow <= 22 and 22 <= capped <= 26, (slow, capped)
    assert joint_ops.modal_slice(-1.0) == lo and joint_ops.modal_slice(math.inf) == hi
    for _ in range(1000):  # to the end: the range is stored as before
        clock.wait(0.3)
        if self.modal(bpy.context, Event("TIMER")) == {"FINISHED"}:
            break
    assert "measured" in load_joints(obj)[0]


def test_an_undo_while_measuring_stops_it_with_a_warning_not_an_error(limb):  # noqa: F811
    """An undo (or a change in the redo panel of Add Joint, which undoes first) reloads the scene
    under a running Measure Joint: it stops at the next tick and says so (in a real 4.3.2 window it
    measured to the end of the joint on the old data, then reported "Cannot measure the joints:
    StructRNA of type Object has been removed")."""
    obj, mesh, (a, b) = limb
    assert bpy.ops.object.simplex_joint_add(
        name="elbow", moving="crease", reference="ref", axis_a=a, axis_b=b, limit_max=1.0, measure_step=0.0
    ) == {"FINISHED"}
    self = _stand()
    self._setup(bpy.context)
    assert self.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    bpy.data.objects.remove(obj)  # what an undo does to the object the operator holds
    assert self.modal(bpy.context, Event("TIMER")) == {"CANCELLED"}
    ((kind, msg),) = self.reports
    assert kind == {"WARNING"} and "the scene was reloaded" in msg and "'elbow' keep(s) the estimate" in msg


def test_a_bake_tick_bakes_frames_for_as_long_as_the_ui_took(limb, monkeypatch):  # noqa: F811
    """Bake Joints' timer ticks too (it did one frame a tick: 24 frames in 24.6 s in a real 4.3.2
    window with software GL, 2.4 s with MODAL_SLICE, scripts/check_ui_window.sh)."""
    obj, mesh, (a, b) = limb
    assert bpy.ops.object.simplex_joint_add(
        name="elbow", moving="crease", reference="ref", axis_a=a, axis_b=b, limit_max=1.0, measure_step=0.0
    ) == {"FINISHED"}
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, 60
    clock = Clock()
    monkeypatch.setattr(joint_ops, "_clock", clock)
    op = joint_ops.OBJECT_OT_simplex_joint_bake

    class Stand:
        _start, _tick, _finish, _stop, modal, refuse = op._start, op._tick, op._finish, op._stop, op.modal, op.refuse
        relax, relax_steps, _timer, _tick_end = "smooth", 200, None, None

        def __init__(self):
            self.reports = []

        def report(self, kind, msg):
            self.reports.append((kind, msg))

    self = Stand()
    self._start(bpy.context)
    bpy.context.window_manager.progress_begin(0, len(self._frames))
    frames = []
    for ui in (0.0, 0.2, 30.0):
        clock.wait(ui)
        i = self._i
        assert self.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
        frames.append(self._i - i)
    assert 4 <= frames[0] <= 7 and 18 <= frames[1] <= 23 and 22 <= frames[2] <= 27, frames
    while self.modal(bpy.context, Event("TIMER")) != {"FINISHED"}:
        clock.wait(0.3)
    assert len([k for k in obj.data.shape_keys.key_blocks.keys() if k.startswith(joint_ops.JOINT_PREFIX)]) == 1


def test_an_undo_while_baking_stops_it_with_a_warning(limb, monkeypatch):  # noqa: F811
    """An undo reloads the scene under a running Bake Joints: it stops, its timer removed, and says so
    (it raised ReferenceError from its modal, which left its timer firing)."""
    obj, mesh, (a, b) = limb
    assert bpy.ops.object.simplex_joint_add(
        name="elbow", moving="crease", reference="ref", axis_a=a, axis_b=b, limit_max=1.0, measure_step=0.0
    ) == {"FINISHED"}
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, 30
    monkeypatch.setattr(joint_ops, "_clock", Clock())  # a few frames a tick
    op = joint_ops.OBJECT_OT_simplex_joint_bake
    wm = bpy.context.window_manager

    class Stand:
        _start, _tick, _finish, _stop, modal, refuse = op._start, op._tick, op._finish, op._stop, op.modal, op.refuse
        relax, relax_steps, _tick_end = "smooth", 200, None

        def __init__(self):
            self.reports = []

        def report(self, kind, msg):
            self.reports.append((kind, msg))

    self = Stand()
    self._start(bpy.context)
    wm.progress_begin(0, len(self._frames))
    self._timer = wm.event_timer_add(1.0, window=bpy.context.window)
    assert self.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    bpy.data.objects.remove(obj)  # what an undo does to the object the operator holds
    assert self.modal(bpy.context, Event("TIMER")) == {"CANCELLED"}
    assert self._timer is None
    ((kind, msg),) = self.reports
    assert kind == {"WARNING"} and "the scene was reloaded" in msg and "nothing was baked" in msg


def test_an_error_mid_joint_clears_the_status_bar(limb, monkeypatch):  # noqa: F811
    """A refusal while a joint is being measured ends the modal with the status bar cleared (it kept
    "Measuring joint ..." because the job was still set when the status was redrawn)."""
    obj, mesh, (a, b) = limb
    assert bpy.ops.object.simplex_joint_add(
        name="elbow", moving="crease", reference="ref", axis_a=a, axis_b=b, limit_max=1.0, measure_step=0.0
    ) == {"FINISHED"}
    texts = []

    class Workspace:
        def status_text_set(self, text):
            texts.append(text)

    class Ctx:  # the real window manager, a workspace that records the status bar's text
        window_manager = bpy.context.window_manager
        workspace = Workspace()

    self = _stand()
    self._setup(bpy.context)
    assert self.modal(Ctx, Event("TIMER")) == {"RUNNING_MODAL"}
    assert self._job is not None and texts and texts[-1].startswith("Measuring joint 'elbow'")

    def fail():
        raise joint_ops.core.TopologyError("the contour 'crease' lost 3 nodes")

    monkeypatch.setattr(self._job[2], "step", fail)
    assert self.modal(Ctx, Event("TIMER")) == {"CANCELLED"}
    assert texts[-1] is None, texts[-3:]
    assert any("Cannot measure the joints" in m for _, m in self.reports)
