"""Contour tools (plane through the cursor / a node, across the limb, a face band's rims) and Joint from Selection."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "core"))
from _joint_fixtures import capsule_triangles  # noqa: E402

from simplex_addon.operators import bridge  # noqa: E402
from simplex_addon.operators.ops.contours import load_contours  # noqa: E402
from simplex_addon.operators.ops.joints import core_joints, load_joints  # noqa: E402


@pytest.fixture
def capsule():
    v, f = capsule_triangles()
    add_mesh_object("Capsule", v, f)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    obj = bpy.data.objects["Capsule_simplex"]
    return obj, bridge.read_simplex_mesh(obj)


def select_verts(obj, nodes):
    sel = np.zeros(len(obj.data.vertices), dtype=bool)
    sel[np.asarray(nodes, dtype=np.int64)] = True
    obj.data.vertices.foreach_set("select", sel)
    obj.data.polygons.foreach_set("select", np.zeros(len(obj.data.polygons), dtype=bool))


def test_contour_from_plane_through_the_cursor_and_across_the_limb(capsule):
    obj, mesh = capsule
    bpy.context.scene.cursor.location = (0.0, 0.0, 0.7)
    assert bpy.ops.object.simplex_contour_from_plane(name="z", origin="CURSOR", axis="Z") == {"FINISHED"}
    z = mesh.points[load_contours(obj)["z"]["nodes"], 2]
    assert np.all(np.abs(z - 0.7) < 0.07)
    # around the limb from one picked node: the limb's direction found from the nodes around it
    node = int(np.argmin(np.linalg.norm(mesh.points - [0.5, 0.0, -1.0], axis=1)))
    select_verts(obj, [node])
    assert bpy.ops.object.simplex_contour_from_plane(name="limb", origin="NODE", axis="LIMB") == {"FINISHED"}
    nodes = load_contours(obj)["limb"]["nodes"]
    assert node in nodes or np.min(np.linalg.norm(mesh.points[nodes] - mesh.points[node], axis=1)) < 0.1
    assert np.ptp(mesh.points[nodes, 2]) < 0.15  # a ring square to the capsule's axis
    with pytest.raises(RuntimeError, match="no 3D view"):
        bpy.ops.object.simplex_contour_from_plane(axis="VIEW")
    select_verts(obj, [])
    with pytest.raises(RuntimeError, match="select exactly one node"):
        bpy.ops.object.simplex_contour_from_plane(origin="NODE", axis="Z")
    # a plane on an existing contour: refused, nothing added
    before = dict(load_contours(obj))
    with pytest.raises(RuntimeError, match="two contours"):
        bpy.ops.object.simplex_contour_from_plane(name="again", origin="CURSOR", axis="Z")
    assert list(load_contours(obj)) == list(before)


def test_contours_from_a_face_band(capsule):
    obj, mesh = capsule
    off, fv = mesh.face_offsets, mesh.face_vertices
    centres = np.add.reduceat(mesh.points[fv], off[:-1]) / np.diff(off)[:, None]
    obj.data.polygons.foreach_set("select", np.abs(centres[:, 2] - 0.3) < 0.2)
    assert bpy.ops.object.simplex_contour_from_band(name="band") == {"FINISHED"}
    cs = load_contours(obj)
    assert set(cs) == {"band.a", "band.b"}
    obj.data.polygons.foreach_set("select", np.zeros(len(off) - 1, dtype=bool))
    with pytest.raises(RuntimeError, match="some faces but not all"):
        bpy.ops.object.simplex_contour_from_band()


def test_joint_from_selection_takes_the_five_items(capsule):
    obj, mesh = capsule
    for name, z in (("crease", 0.5), ("ref", -0.1)):
        bpy.context.scene.cursor.location = (0.0, 0.0, z)
        assert bpy.ops.object.simplex_contour_from_plane(name=name, origin="CURSOR", axis="Z") == {"FINISHED"}
    cs = load_contours(obj)
    crease, ref = cs["crease"]["nodes"], cs["ref"]["nodes"]
    tip = int(np.argmax(mesh.points[:, 2]))
    face = int(mesh.corner_faces[tip, 0])
    # two vertices on each contour; the hinge: the two on the crease
    pc = mesh.points[crease]
    a, b = int(crease[np.argmin(pc[:, 1])]), int(crease[np.argmax(pc[:, 1])])
    select_verts(obj, [a, b, int(ref[0]), int(ref[5])])
    fsel = np.zeros(len(obj.data.polygons), dtype=bool)
    fsel[face] = True
    obj.data.polygons.foreach_set("select", fsel)
    assert bpy.ops.object.simplex_joint_from_selection(measure_step=0.0) == {
        "FINISHED"
    }  # (measuring: test_joint_propose_op)
    (spec,) = load_joints(obj)
    assert spec["moving"] == "crease" and spec["reference"] == "ref" and spec["face"] == face
    (joint,) = core_joints(obj, [spec])
    assert set(joint.axis_vertices) == {a, b}
    # no vertices on the crease: a hinge proposed across the limb, square to the bend (towards +x)
    select_verts(obj, [int(crease[3]), int(ref[0])])
    assert bpy.ops.object.simplex_joint_remove(name="crease") == {"FINISHED"}
    assert bpy.ops.object.simplex_joint_from_selection(bend="X", measure_step=0.0) == {"FINISHED"}
    (joint,) = core_joints(obj, load_joints(obj))
    u = mesh.points[joint.axis_vertices[1]] - mesh.points[joint.axis_vertices[0]]
    assert abs(u[1]) / np.linalg.norm(u) > math.cos(math.radians(10))  # across the limb along y
    select_verts(obj, [])
    with pytest.raises(RuntimeError, match="select vertices on two contours"):
        bpy.ops.object.simplex_joint_from_selection(name="x")
