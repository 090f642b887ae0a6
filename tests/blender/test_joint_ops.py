"""Joints under the real bpy: contours become a hinge and a bone; the bone's keyframes bake to shape keys."""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest
import trimesh
from blender_helpers import add_mesh_object

from simplex_addon import core
from simplex_addon.core.contours import contour_from_plane
from simplex_addon.operators import bridge
from simplex_addon.operators.bake import baked_key_names
from simplex_addon.operators.contour_ops import save_contours
from simplex_addon.operators.joint_ops import JOINT_PREFIX, PROP_ARMATURE, core_joints, load_joints


def evaluated_points(obj):
    with bridge.evaluated_mesh(obj, bpy.context.evaluated_depsgraph_get()) as me:
        return bridge.read_mesh_arrays(me).points


@pytest.fixture
def finger():
    cap = trimesh.creation.capsule(height=4.0, radius=0.5, count=[16, 16])
    v, f = trimesh.remesh.subdivide_to_size(cap.vertices, cap.faces, max_edge=0.3)
    m = trimesh.Trimesh(v, f, process=True)
    add_mesh_object("Finger", m.vertices, m.faces)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    obj = bpy.data.objects["Finger_simplex"]
    mesh = bridge.read_simplex_mesh(obj)
    spec = lambda c: {"nodes": c.nodes, "constraint": "none", "angle": 0.0, "end": False}  # noqa: E731
    save_contours(obj, {"knuckle": spec(contour_from_plane(mesh, [0, 0, 0], [0, 0, 1])),
                        "palm": spec(contour_from_plane(mesh, [0, 0, -0.8], [0, 0, 1])),
                        "middle": spec(contour_from_plane(mesh, [0, 0, 1.2], [0, 0, 1])),
                        "below_middle": spec(contour_from_plane(mesh, [0, 0, 0.6], [0, 0, 1]))})
    return obj, mesh


def test_joint_makes_a_bone_on_the_hinge_and_its_keyframes_bake(finger, capfd):
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(name="knuckle", moving="contour.knuckle", reference="palm") == {"FINISHED"}
    assert "joint 'knuckle'" in capfd.readouterr().out
    (spec,) = load_joints(obj)
    arm = obj[PROP_ARMATURE]
    assert arm.type == "ARMATURE" and bpy.context.active_object == obj
    bone = arm.data.bones[spec["bone"]]
    (joint,) = core_joints(obj, [spec])
    a, b = joint.axis_nodes
    hinge = mesh.points[b] - mesh.points[a]
    x_axis = np.array(bone.matrix_local.col[0][:3])
    along = np.array(bone.matrix_local.col[1][:3])
    assert abs(x_axis @ along) < 1e-6 and along[2] > 0.99  # the bone points up the finger
    assert abs(abs(x_axis @ hinge) / np.linalg.norm(hinge) - 1) < 0.05  # its X axis on the hinge
    # keyframe the bone: straight at frame 1, 90 degrees at frame 5
    pb = arm.pose.bones[spec["bone"]]
    for frame, angle in ((1, 0.0), (5, math.pi / 2)):
        pb.rotation_euler = (angle, 0.0, 0.0)
        pb.keyframe_insert("rotation_euler", frame=frame)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 5
    assert bpy.ops.object.simplex_joint_bake(relax_steps=50) == {"FINISHED"}
    assert len(baked_key_names(obj, JOINT_PREFIX)) == 5
    joints = core_joints(obj, load_joints(obj))
    scene.frame_set(1)
    np.testing.assert_allclose(evaluated_points(obj), mesh.points, atol=1e-6)
    scene.frame_set(5)
    want = core.pose_joints(mesh, joints, [math.pi / 2], relax_steps=50)
    np.testing.assert_allclose(evaluated_points(obj), want, atol=1e-5)
    tip = int(np.argmax(mesh.points[:, 2]))
    assert evaluated_points(obj)[tip, 2] < 0.5  # the tip swung down to about the knuckle's height


def test_joint_refusals_leave_the_object_alone(finger):
    obj, _ = finger
    with pytest.raises(RuntimeError, match="no moving contour 'nail'"):
        bpy.ops.object.simplex_joint_add(name="j", moving="nail", reference="palm")
    with pytest.raises(RuntimeError, match="no joints"):
        bpy.ops.object.simplex_joint_bake()
    assert bpy.ops.object.simplex_joint_add(name="j", moving="knuckle", reference="palm") == {"FINISHED"}
    with pytest.raises(RuntimeError, match="a joint named 'j' exists"):
        bpy.ops.object.simplex_joint_add(name="j", moving="knuckle", reference="palm")
    with pytest.raises(RuntimeError, match="share nodes"):
        bpy.ops.object.simplex_joint_add(name="k", moving="knuckle", reference="knuckle")
    assert [j["name"] for j in load_joints(obj)] == ["j"] and obj.data.shape_keys is None
    assert bpy.ops.object.simplex_joint_remove(name="j") == {"FINISHED"}
    assert load_joints(obj) == [] and len(obj[PROP_ARMATURE].data.bones) == 0


def test_joints_follow_a_topology_edit(finger):
    """A refinement elsewhere renumbers nodes: the joint, kept by contour names, still bakes."""
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(name="knuckle", moving="knuckle", reference="palm") == {"FINISHED"}
    a = bridge.read_mesh_arrays(obj)
    centres = np.add.reduceat(a.points[a.face_vertices], a.face_offsets[:-1]) / np.diff(a.face_offsets)[:, None]
    sel = np.zeros(len(a.face_offsets) - 1, dtype=bool)
    sel[np.argsort(centres[:, 2])[-3:]] = True  # three faces at the tip, far from the joint
    obj.data.polygons.foreach_set("select", sel)
    assert bpy.ops.object.simplex_refine() == {"FINISHED"}
    refined = bridge.read_simplex_mesh(obj)
    assert refined.n_nodes == mesh.n_nodes + 6
    (joint,) = core_joints(obj, load_joints(obj))
    core.joint_regions(refined, joint)  # still cuts the refined mesh in three
    pb = obj[PROP_ARMATURE].pose.bones["knuckle"]
    pb.rotation_euler = (0.5, 0.0, 0.0)
    bpy.context.scene.frame_start = bpy.context.scene.frame_end = 1
    assert bpy.ops.object.simplex_joint_bake(relax_steps=10) == {"FINISHED"}
    assert len(baked_key_names(obj, JOINT_PREFIX)) == 1


def test_a_joint_beyond_another_follows_its_bone(finger):
    obj, _ = finger
    assert bpy.ops.object.simplex_joint_add(name="knuckle", moving="knuckle", reference="palm") == {"FINISHED"}
    assert bpy.ops.object.simplex_joint_add(name="middle", moving="middle", reference="below_middle") == {"FINISHED"}
    bones = obj[PROP_ARMATURE].data.bones
    assert bones["middle"].parent == bones["knuckle"] and bones["knuckle"].parent is None
