"""Add / Edit Joint measure the joint's fold-free range by posing it; the warning and the panel say the figure."""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest
import trimesh
from blender_helpers import add_mesh_object

from simplex_addon.core.contours import contour_from_plane
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import JointRig
from simplex_addon.operators import bridge
from simplex_addon.operators.ops import joints as joint_ops
from simplex_addon.operators.ops.contours import save_contours
from simplex_addon.operators.ops.joints import core_joints, load_joints


@pytest.fixture
def limb():
    """A capsule of radius 0.5 with the issue's layout: the crease at z = 0, the reference contour
    0.6 radius below, so a hinge through the limb's centre bends it only to about 60 degrees
    before the rigid parts' rims meet."""
    cap = trimesh.creation.capsule(height=4.0, radius=0.5, count=[24, 24])
    v, f = trimesh.remesh.subdivide_to_size(cap.vertices, cap.faces, max_edge=0.2)
    m = trimesh.Trimesh(v, f, process=True)
    add_mesh_object("Limb", m.vertices, m.faces)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    obj = bpy.data.objects["Limb_simplex"]
    mesh = bridge.read_simplex_mesh(obj)
    spec = lambda c: {"nodes": c.nodes, "constraint": "none", "angle": 0.0, "end": False}  # noqa: E731
    crease = contour_from_plane(mesh, [0, 0, 0], [0, 0, 1])
    save_contours(obj, {"crease": spec(crease), "ref": spec(contour_from_plane(mesh, [0, 0, -0.3], [0, 0, 1]))})
    q = mesh.points[crease.nodes]
    a, b = int(crease.nodes[np.argmax(q[:, 1])]), int(crease.nodes[np.argmin(q[:, 1])])  # the hinge along y
    return obj, mesh, (a, b)


def _folds(mesh, joint, theta):
    rig = JointRig(mesh, [joint])
    return joint_report(mesh, mesh.points, rig.pose([theta], clamp=False), rig.joints, rig.regions)["n_joint_folded"]


def test_add_joint_warns_with_the_measured_figure_and_the_panel_shows_it(limb, capfd, monkeypatch):
    from test_panels import Layout

    obj, mesh, (a, b) = limb
    top = int(mesh.corner_faces[int(np.argmax(mesh.points[:, 2])), 0])
    assert bpy.ops.object.simplex_joint_add(
        name="elbow",
        moving="crease",
        reference="ref",
        face=top,
        axis_a=a,
        axis_b=b,
        limit_min=0.0,
        limit_max=math.radians(120),
    ) == {"FINISHED"}
    out = capfd.readouterr().out
    (spec,) = load_joints(obj)
    m = spec["measured"]
    fold = math.degrees(m["fold"][1])
    assert 40 < fold < 90 and m["folds"][1] > 0 and m["step"] == 5.0
    # the warning names the measured figure (not the estimate's) and keeps the estimate's advice
    assert f"folds from {fold:.0f}°" in out and "measured by posing it" in out and "narrow the limits" in out
    # the figure is honest: posing there folds, at the measured limit it does not
    (joint,) = core_joints(obj, [spec])
    assert _folds(mesh, joint, m["fold"][1]) > 0
    assert _folds(mesh, joint, m["range"][1]) == 0
    # the panel shows it from the stored range: drawing measures nothing
    monkeypatch.setattr(joint_ops, "measured_fold_range", None)
    log = []
    joint_ops.draw_joints(Layout(log), bpy.context)
    assert any(kind == "label" and f"folds from {fold:.0f}°" in t for kind, t in log)
    # Edit Joint narrowing the limits reuses the stored measurement (same mesh, same hinge)
    assert bpy.ops.object.simplex_joint_edit(name="elbow", face=top, limit_min=0.0, limit_max=math.radians(30)) == {
        "FINISHED"
    }
    (spec,) = load_joints(obj)
    assert spec["measured"] == m
    assert "folds from" not in capfd.readouterr().out.split("changed")[0]  # within its limits now: no warning
    log = []
    joint_ops.draw_joints(Layout(log), bpy.context)
    assert any(kind == "label" and f"folds from {fold:.0f}°" in t for kind, t in log)
    # a moved vertex: the stored range no longer describes the mesh, and the panel stops showing it
    v = obj.data.vertices[0]
    v.co.x += 0.01
    log = []
    joint_ops.draw_joints(Layout(log), bpy.context)
    assert not any(kind == "label" and "measured every" in t for kind, t in log)


def test_edit_joint_measures_again_when_the_hinge_changes_and_step_0_does_not_measure(limb, capfd):
    obj, mesh, (a, b) = limb
    assert bpy.ops.object.simplex_joint_add(
        name="elbow",
        moving="crease",
        reference="ref",
        axis_a=a,
        axis_b=b,
        limit_min=0.0,
        limit_max=1.0,
        measure_step=0.0,
    ) == {"FINISHED"}
    (spec,) = load_joints(obj)
    assert "measured" not in spec and "not measured" in capfd.readouterr().out
    # a hinge proposed for the limits moves towards the bend: measured anew, it bends further
    assert bpy.ops.object.simplex_joint_edit(name="elbow", axis_a=-2, limit_min=0.0, limit_max=1.0) == {"FINISHED"}
    (spec,) = load_joints(obj)
    m = spec["measured"]
    assert m["reached"][1] == 1.0 and m["range"][1] == pytest.approx(1.0)  # fold-free to its limit
    assert "no fold from 0° to 57°" in capfd.readouterr().out


def test_a_damaged_stored_range_is_dropped_not_trusted(limb):
    from test_panels import Layout

    obj, mesh, (a, b) = limb
    assert bpy.ops.object.simplex_joint_add(
        name="elbow", moving="crease", reference="ref", axis_a=a, axis_b=b, limit_min=0.0, limit_max=0.5
    ) == {"FINISHED"}
    assert "measured" in load_joints(obj)[0]
    obj.data["simplex_joints"][0]["measured"] = {"key": 3, "range": "wide"}
    (spec,) = load_joints(obj, strict=True)  # the joint itself still loads
    assert "measured" not in spec
    log = []
    joint_ops.draw_joints(Layout(log), bpy.context)
    assert not any(kind == "label" and "measured every" in t for kind, t in log)
    assert bpy.ops.object.simplex_joint_edit(name="elbow", limit_min=0.0, limit_max=0.5) == {"FINISHED"}
    assert load_joints(obj)[0]["measured"]["range"][1] == pytest.approx(0.5)  # measured again


def test_the_panel_says_a_stale_range_and_measure_measures_it_again(limb):
    """A range made stale by an edit is said to be stale, with a Measure button (per joint, and for
    all stale ones); Measure (here synchronously: the background has no events) stores it anew."""
    from test_panels import Layout

    obj, mesh, (a, b) = limb
    assert bpy.ops.object.simplex_joint_add(
        name="elbow", moving="crease", reference="ref", axis_a=a, axis_b=b, limit_min=0.0, limit_max=0.5
    ) == {"FINISHED"}
    first = load_joints(obj)[0]["measured"]

    def panel():
        log = []
        joint_ops.draw_joints(Layout(log), bpy.context)
        return log

    assert not any(kind == "op" and t == "object.simplex_joint_measure" for kind, t in panel())
    obj.data.vertices[0].co.x += 0.01  # the mesh moved: the stored range no longer describes it
    log = panel()
    assert any(kind == "label" and "fold-free range of 'elbow' stale: the mesh" in t for kind, t in log)
    assert ("op", "object.simplex_joint_measure") in log
    assert bpy.ops.object.simplex_joint_measure(name="elbow") == {"FINISHED"}
    (spec,) = load_joints(obj)
    assert joint_ops.measure_state(obj, spec)[0] == "measured" and spec["measured"]["key"] != first["key"]
    assert any(kind == "label" and "measured every 5°" in t for kind, t in panel())
    # limits widened past what was measured (not through Edit Joint): stale too, and measured to them
    joints = load_joints(obj)
    joints[0]["limits"] = [0.0, 1.0]
    joint_ops.save_joints(obj, joints)
    assert any(kind == "label" and "its limits now reach past" in t for kind, t in panel())
    assert bpy.ops.object.simplex_joint_measure() == {"FINISHED"}  # no name: every stale joint
    m = load_joints(obj)[0]["measured"]
    assert m["extent"][1] == pytest.approx(1.0) and not any(kind == "op" and "measure" in t for kind, t in panel())
    with pytest.raises(RuntimeError, match="no joint 'knee'"):
        bpy.ops.object.simplex_joint_measure(name="knee")


def test_measuring_in_the_ui_takes_esc_and_the_joint_keeps_the_estimate(limb, capfd):
    """The modal measurement (what Add / Edit Joint and the panel's Measure start in Blender's UI): a
    timer event does a slice of poses, Esc stops it and stores nothing; run to the end it stores what
    the synchronous one does."""
    obj, mesh, (a, b) = limb
    assert bpy.ops.object.simplex_joint_add(
        name="elbow",
        moving="crease",
        reference="ref",
        axis_a=a,
        axis_b=b,
        limit_min=0.0,
        limit_max=math.radians(70),
        measure_step=0.0,
    ) == {"FINISHED"}
    assert "measured" not in load_joints(obj)[0]

    class Event:
        def __init__(self, kind):
            self.type = kind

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
        refuse, failure, name, measure_step, _timer = op.refuse, op.failure, "", 5.0, None

        def __init__(self):
            self.reports = []

        def report(self, kind, msg):
            self.reports.append((kind, msg))

    self = Stand()
    self._setup(bpy.context)
    assert self._todo == ["elbow"]  # never measured: measured by the panel's Measure Stale
    assert self.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    assert self.modal(bpy.context, Event("MOUSEMOVE")) == {"PASS_THROUGH"}  # the UI goes on meanwhile
    assert self.modal(bpy.context, Event("ESC")) == {"CANCELLED"}
    assert "measured" not in load_joints(obj)[0]
    assert any("'elbow' keep(s) the estimate" in msg for _, msg in self.reports)
    self = Stand()
    self._setup(bpy.context)
    for _ in range(1000):
        if self.modal(bpy.context, Event("TIMER")) == {"FINISHED"}:
            break
    m = load_joints(obj)[0]["measured"]
    assert any(kind == {"WARNING"} and "folds from" in msg for kind, msg in self.reports)  # the capsule folds at ~61
    assert bpy.ops.object.simplex_joint_measure(name="elbow", measure_step=5.0) == {"FINISHED"}
    again = load_joints(obj)[0]["measured"]
    assert again["range"] == m["range"] and again["fold"] == m["fold"] and again["key"] == m["key"]


def test_add_joint_from_its_dialog_defers_measuring_to_the_modal_one(limb, monkeypatch):
    """From the dialog in Blender's UI, Add / Edit Joint report the estimate and leave the measuring
    to Measure Joint (started after the joint is stored); a range still valid is reused at once."""
    obj, mesh, (a, b) = limb
    assert bpy.ops.object.simplex_joint_add(
        name="elbow",
        moving="crease",
        reference="ref",
        axis_a=a,
        axis_b=b,
        limit_min=0.0,
        limit_max=0.5,
        measure_step=0.0,
    ) == {"FINISHED"}
    (spec,) = load_joints(obj)
    (joint,) = core_joints(obj, [spec])
    reg = joint_ops.core.joint_regions(mesh, joint)

    class Stand:
        measure_step, _interactive = 5.0, True

        def __init__(self):
            self.reports = []

        def report(self, kind, msg):
            self.reports.append(msg)

    monkeypatch.setattr(joint_ops, "_ui_running", lambda: True)
    op = Stand()
    text = joint_ops._report_fold_range(op, bpy.context, obj, mesh, joint, reg, spec)
    assert op._measure_after and "measuring it by posing" in text and "Esc stops" in text
    assert "measured" not in spec  # nothing was posed: the joint is stored with the estimate
    joint_ops._start_measuring(op, bpy.context, "elbow")  # (INVOKE_DEFAULT; in the background it runs at once)
    assert not op._measure_after and "measured" in load_joints(obj)[0]
    op._measure_after = True
    joint_ops._start_measuring(op, bpy.context, "knee")  # a refusal is a warning: the joint is stored already
    assert any("joint 'knee' not measured" in msg for msg in op.reports)
    (spec,) = load_joints(obj)
    op = Stand()
    text = joint_ops._report_fold_range(op, bpy.context, obj, mesh, joint, reg, spec)
    assert not op._measure_after and text.startswith("measured every 5°")  # still valid: reused, not deferred
