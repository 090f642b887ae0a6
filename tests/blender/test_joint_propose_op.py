"""Joint from Selection proposes the hinge by measuring (issue 11): of the geometric hinge and hinges
moved along the bend, the first measured fold-free over the limits; the report names the ranges."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import bpy
import numpy as np
import trimesh
from blender_helpers import add_mesh_object

from simplex_addon.core import from_triangles
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import JointRig, propose_axis_vertices
from simplex_addon.operators import bridge
from simplex_addon.operators.ops.contours import save_contours
from simplex_addon.operators.ops.joints import core_joints, load_joints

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
