"""Joint from Selection proposes the hinge by measuring (issue 11): of the geometric hinge and hinges
moved along the bend, the first measured fold-free over the limits; the report names the ranges."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import bpy
import numpy as np
import trimesh
from blender_helpers import add_mesh_object, joint_operator_stand

from simplex_addon.core import from_triangles
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import JointRig, propose_axis_vertices
from simplex_addon.operators import bridge
from simplex_addon.operators.ops import joints as joint_ops
from simplex_addon.operators.ops.contours import save_contours
from simplex_addon.operators.ops.joints import core_joints, load_joints, measure_key, measure_state, save_joints

sys.path.insert(0, str(Path(__file__).parents[1] / "core"))
from _joint_fixtures import HAND  # noqa: E402
from test_joints_bound import _tip_layout  # noqa: E402


def _bob_tip(tip=4869):
    v, f = load_triangle_mesh(HAND.parent / "bob_tri.obj")
    m = trimesh.Trimesh(v, f, process=True)
    add_mesh_object("Bob", m.vertices, m.faces)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    obj = bpy.data.objects["Bob_simplex"]
    mesh = bridge.read_simplex_mesh(obj)
    assert np.allclose(mesh.points, from_triangles(np.asarray(m.vertices), np.asarray(m.faces)).points)
    moving, ref, face, limits = _tip_layout(mesh, tip)
    spec = lambda c: {"nodes": c.nodes, "constraint": "none", "angle": 0.0, "end": False}  # noqa: E731
    save_contours(obj, {"crease": spec(moving), "ref": spec(ref)})
    return obj, mesh, (moving, ref, face, limits)


def _folds(mesh, joint, theta):
    rig = JointRig(mesh, [joint])
    return joint_report(mesh, mesh.points, rig.pose([theta], clamp=False), rig.joints, rig.regions)["n_joint_folded"]


def _from_selection(face, limits, **kw):
    return bpy.ops.object.simplex_joint_from_selection(
        name="tip", moving="crease", reference="ref", face=face, limit_min=limits[0], limit_max=limits[1], **kw
    )


def test_joint_from_selection_measures_the_hinge_and_reports_both_ranges(capfd):
    obj, mesh, (moving, ref, face, limits) = _bob_tip()
    geo = propose_axis_vertices(mesh, moving, ref, face, offset=0.5, limits=limits)  # the operator's Hinge Shift
    assert _from_selection(face, limits) == {"FINISHED"}
    out = capfd.readouterr().out
    (spec,) = load_joints(obj)
    (joint,) = core_joints(obj, [spec])
    assert set(joint.axis_vertices) != set(geo)
    assert [_folds(mesh, joint, math.radians(a)) for a in (90, 105, 120)] == [0, 0, 0]
    # the report names the chosen hinge's range and the geometric one's (bob 4869: to 97 degrees)
    assert "hinge by measuring" in out and "fold-free -10° to 120°" in out and "the geometric hinge: fold-free" in out
    # the proposal's measurement is the joint's: stored, not measured twice, and no warning
    m = spec["measured"]
    assert m["range"][1] >= limits[1] - 1e-9 and "WARNING" not in out.split("hinge by measuring")[0][-400:]


def test_joint_from_selection_geometric_hinge_when_not_measuring(capfd):
    obj, mesh, (moving, ref, face, limits) = _bob_tip()
    geo = propose_axis_vertices(mesh, moving, ref, face, offset=0.5, limits=limits)  # the operator's Hinge Shift
    assert _from_selection(face, limits, hinge_measured=False) == {"FINISHED"}
    (spec,) = load_joints(obj)
    (joint,) = core_joints(obj, [spec])
    assert set(joint.axis_vertices) == set(geo)
    assert "hinge by measuring" not in capfd.readouterr().out


def _fertility_tip(tip=739):
    v, f = load_triangle_mesh(HAND.parent / "fertility.off")
    m = trimesh.Trimesh(v, f, process=True)
    add_mesh_object("Fertility", m.vertices, m.faces)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    obj = bpy.data.objects["Fertility_simplex"]
    mesh = bridge.read_simplex_mesh(obj)
    moving, ref, face, limits = _tip_layout(mesh, tip)
    spec = lambda c: {"nodes": c.nodes, "constraint": "none", "angle": 0.0, "end": False}  # noqa: E731
    save_contours(obj, {"crease": spec(moving), "ref": spec(ref)})
    return obj, mesh, (moving, ref, face, limits)


def test_joint_from_selection_widens_the_band_where_no_hinge_clears(capfd):
    """fertility tip 739: every hinge along the bend folds from 66-75 degrees with the paper's band;
    Joint from Selection widens the band past the reference contour (0.5 of its length), stores the
    widening with the joint (the live rig and Edit Joint read it) and its measured range, fold-free
    to 120. With Measure Hinges off, a widening typed in is stored as it is."""
    obj, mesh, (moving, ref, face, limits) = _fertility_tip()
    assert _from_selection(face, limits) == {"FINISHED"}
    out = capfd.readouterr().out
    (spec,) = load_joints(obj)
    (joint,) = core_joints(obj, [spec])
    assert spec["widen"] == 0.5 and joint.widen == 0.5
    assert [_folds(mesh, joint, math.radians(a)) for a in (90, 105, 120)] == [0, 0, 0]
    assert "widened past the reference contour by 0.5" in out and "fold-free -10° to 120°" in out
    assert spec["measured"]["range"][1] >= limits[1] - 1e-9
    assert bpy.ops.object.simplex_joint_remove(name="tip") == {"FINISHED"}
    assert _from_selection(face, limits, hinge_measured=False, band_widen=0.25) == {"FINISHED"}
    (spec,) = load_joints(obj)
    assert spec["widen"] == 0.25 and core_joints(obj, [spec])[0].widen == 0.25


# --- Joint from Selection in Blender's window: the search a pose a timer tick, Esc keeps the best so far ---


class _Event:
    def __init__(self, kind, value="PRESS"):
        self.type, self.value = kind, value


def _stand(**props):
    """Joint from Selection's methods on a plain object (tests/blender/blender_helpers.py)."""
    names = "run _prepare _apply invoke _status _end _finish modal _add _check_first read_simplex refuse".split()
    return joint_operator_stand(joint_ops.OBJECT_OT_simplex_joint_from_selection, names, **props)


def _modal_start(stand, obj):
    stand._search = stand._prepare(bpy.context)
    stand._obj, stand._digest = obj, joint_ops.positions_digest(obj)
    assert stand._search is not None


def test_joint_from_selection_in_the_window_searches_a_pose_a_tick_as_the_script_does(capfd):
    """bob tip 4869: the modal search (a slice of poses a timer event, other events passed through)
    run to the end adds the joint the synchronous operator adds: the same hinge, widening and
    measured range, the range not measured twice."""
    obj, mesh, (moving, ref, face, limits) = _bob_tip()
    kw = dict(name="tip", moving="crease", reference="ref", face=face, limit_min=limits[0], limit_max=limits[1])
    stand = _stand(**kw)
    _modal_start(stand, obj)
    ticks = 0
    while True:
        out = stand.modal(bpy.context, _Event("TIMER"))
        ticks += 1
        if out != {"RUNNING_MODAL"}:
            break
        if ticks == 2:
            assert stand.modal(bpy.context, _Event("MOUSEMOVE")) == {"PASS_THROUGH"}  # the UI goes on
    assert out == {"FINISHED"} and ticks > 10
    assert not any(kind == {"ERROR"} for kind, _ in stand.reports)
    (modal_spec,) = load_joints(obj)
    assert bpy.ops.object.simplex_joint_remove(name="tip") == {"FINISHED"}
    assert _from_selection(face, limits) == {"FINISHED"}
    (spec,) = load_joints(obj)
    for key in ("axis", "axis_nodes", "widen", "face", "limits"):
        assert modal_spec.get(key) == spec.get(key), key
    m0, m1 = modal_spec["measured"], spec["measured"]
    assert m0["range"] == m1["range"] and m0["fold"] == m1["fold"] and m0["key"] == m1["key"]
    assert any("hinge by measuring" in msg and "fold-free -10° to 120°" in msg for _, msg in stand.reports)


def test_joint_from_selection_stopped_by_esc_keeps_the_best_hinge_so_far(capfd):
    """Esc before anything is posed: the geometric hinge, added with the estimate (not measured: the
    user asked to stop posing), and the report says so. Esc half-way through the second hinge: the
    better of the two measured so far, its complete measurement stored as the joint's range."""
    obj, mesh, (moving, ref, face, limits) = _bob_tip()
    geo = propose_axis_vertices(mesh, moving, ref, face, offset=0.5, limits=limits)
    kw = dict(moving="crease", reference="ref", face=face, limit_min=limits[0], limit_max=limits[1])
    stand = _stand(name="first", **kw)
    _modal_start(stand, obj)
    assert stand.modal(bpy.context, _Event("ESC")) == {"FINISHED"}
    (spec,) = load_joints(obj)
    assert set(core_joints(obj, [spec])[0].axis_vertices) == set(geo) and "measured" not in spec
    assert stand.measure_step == 5.0  # the setting is kept for the next run
    said = " ".join(msg for _, msg in stand.reports)
    assert "stopped (Esc)" in said and "the geometric hinge, unmeasured" in said and "not measured" in said

    assert bpy.ops.object.simplex_joint_remove(name="first") == {"FINISHED"}
    stand = _stand(name="second", **kw)
    _modal_start(stand, obj)
    while len(stand._search.hinge.done) < 1 or stand._search.hinge.current is None:
        assert stand.modal(bpy.context, _Event("TIMER")) == {"RUNNING_MODAL"}
    first = stand._search.hinge.done[0]
    assert stand.modal(bpy.context, _Event("ESC")) == {"FINISHED"}
    (spec,) = load_joints(obj)
    (joint,) = core_joints(obj, [spec])
    assert set(joint.axis_vertices) == set(first[1])  # the geometric hinge (97 degrees) beats a half-measured one
    assert spec["measured"]["range"] == [first[2].low, first[2].high]  # kept, complete: not measured again
    said = " ".join(msg for _, msg in stand.reports)
    assert "stopped (Esc)" in said and "its measured range is kept" in said and "stopped before the end" in said


def test_edit_and_add_joint_set_the_band_widening_and_an_edit_of_it_makes_the_range_stale():
    """Band Widened in Add and Edit Joint: Add stores it; Edit keeps the stored one where it is not
    given and changes it where it is (0: the paper's band again); a joint's measured range is stale
    once its widening changes (it was measured on another band), and Edit measures it again."""
    obj, mesh, (moving, ref, face, limits) = _bob_tip()
    a, b = propose_axis_vertices(mesh, moving, ref, face, offset=0.5, limits=limits)
    kw = dict(face=face, limit_min=limits[0], limit_max=limits[1])
    assert bpy.ops.object.simplex_joint_add(
        name="tip", moving="crease", reference="ref", axis_a=a, axis_b=b, band_widen=0.25, measure_step=5.0, **kw
    ) == {"FINISHED"}
    (spec,) = load_joints(obj)
    assert spec["widen"] == 0.25 and core_joints(obj, [spec])[0].widen == 0.25
    measured = spec["measured"]
    assert measure_state(obj, spec)[0] == "measured"
    assert bpy.ops.object.simplex_joint_edit(name="tip", measure_step=0.0, **kw) == {"FINISHED"}
    (spec,) = load_joints(obj)
    assert spec["widen"] == 0.25  # not given: kept
    assert bpy.ops.object.simplex_joint_edit(name="tip", band_widen=0.5, measure_step=0.0, **kw) == {"FINISHED"}
    (spec,) = load_joints(obj)
    assert spec["widen"] == 0.5 and core_joints(obj, [spec])[0].widen == 0.5
    spec["measured"] = measured  # the range measured on the band widened by 0.25
    save_joints(obj, [spec])
    assert measure_state(obj, load_joints(obj)[0])[0] == "stale"
    assert bpy.ops.object.simplex_joint_edit(name="tip", band_widen=0.5, measure_step=5.0, **kw) == {"FINISHED"}
    (spec,) = load_joints(obj)
    assert spec["measured"]["key"] == measure_key(obj, spec) != measured["key"]
    assert measure_state(obj, spec)[0] == "measured"
    assert bpy.ops.object.simplex_joint_edit(name="tip", band_widen=0.0, measure_step=0.0, **kw) == {"FINISHED"}
    (spec,) = load_joints(obj)
    assert "widen" not in spec and core_joints(obj, [spec])[0].widen == 0.0


def test_joint_from_selection_stops_when_the_scene_is_reloaded_under_it():
    """An undo while the search runs reloads the scene (the object the search was for is gone): the
    next timer event stops it with a warning, nothing is added and nothing is left running."""
    obj, mesh, (moving, ref, face, limits) = _bob_tip()
    stand = _stand(name="tip", moving="crease", reference="ref", face=face, limit_min=limits[0], limit_max=limits[1])
    _modal_start(stand, obj)
    assert stand.modal(bpy.context, _Event("TIMER")) == {"RUNNING_MODAL"}
    bpy.data.objects.remove(obj)  # what an undo does to the Python reference
    assert stand.modal(bpy.context, _Event("TIMER")) == {"CANCELLED"}
    assert stand._search is None
    assert any(kind == {"WARNING"} and "nothing added" in msg for kind, msg in stand.reports)
