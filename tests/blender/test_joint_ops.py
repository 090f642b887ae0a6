"""Joints under the real bpy: contours become a hinge and a bone; the bone's keyframes bake to shape keys."""

from __future__ import annotations

import itertools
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
from simplex_addon.operators.ops.contours import PROP_CONTOURS, save_contours
from simplex_addon.operators.ops.joints import JOINT_PREFIX, PROP_ARMATURE, core_joints, load_joints
from simplex_addon.operators.store import ANGLES_ATTR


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
    save_contours(
        obj,
        {
            "knuckle": spec(contour_from_plane(mesh, [0, 0, 0], [0, 0, 1])),
            "palm": spec(contour_from_plane(mesh, [0, 0, -0.8], [0, 0, 1])),
            "middle": spec(contour_from_plane(mesh, [0, 0, 1.2], [0, 0, 1])),
            "below_middle": spec(contour_from_plane(mesh, [0, 0, 0.6], [0, 0, 1])),
        },
    )
    return obj, mesh


def test_joint_makes_a_bone_on_the_hinge_and_its_keyframes_bake(finger, capfd):
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(
        measure_step=0.0, name="knuckle", moving="contour.knuckle", reference="palm"
    ) == {"FINISHED"}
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
        bpy.ops.object.simplex_joint_add(measure_step=0.0, name="j", moving="nail", reference="palm")
    with pytest.raises(RuntimeError, match="no joints"):
        bpy.ops.object.simplex_joint_bake()
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="j", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
    with pytest.raises(RuntimeError, match="a joint named 'j' exists"):
        bpy.ops.object.simplex_joint_add(measure_step=0.0, name="j", moving="knuckle", reference="palm")
    with pytest.raises(RuntimeError, match="share nodes"):
        bpy.ops.object.simplex_joint_add(measure_step=0.0, name="k", moving="knuckle", reference="knuckle")
    assert [j["name"] for j in load_joints(obj)] == ["j"] and obj.data.shape_keys is None
    assert bpy.ops.object.simplex_joint_remove(name="j") == {"FINISHED"}
    assert load_joints(obj) == [] and len(obj[PROP_ARMATURE].data.bones) == 0


def test_joints_follow_a_topology_edit(finger):
    """A refinement elsewhere renumbers nodes: the joint, kept by contour names, still bakes."""
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="knuckle", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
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
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="knuckle", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
    assert bpy.ops.object.simplex_joint_add(
        measure_step=0.0, name="middle", moving="middle", reference="below_middle"
    ) == {"FINISHED"}
    bones = obj[PROP_ARMATURE].data.bones
    assert bones["middle"].parent == bones["knuckle"] and bones["knuckle"].parent is None


# ------------------------------------------------------------------ the paper's joint, live, bake, edit
from mathutils import Vector  # noqa: E402

from simplex_addon.operators.ops import joints as joint_ops  # noqa: E402
from simplex_addon.operators.ops.joints import LIVE_ATTR, LIVE_KEY, save_joints  # noqa: E402


def _rig(obj):
    arm = obj[PROP_ARMATURE]
    return joint_ops._rig_for(obj, arm)


def test_live_posing_follows_the_bone_and_playback_without_a_bake(finger):
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="knuckle", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
    arm = obj[PROP_ARMATURE]
    setattr(obj, LIVE_ATTR, True)
    assert LIVE_KEY in obj.data.shape_keys.key_blocks
    np.testing.assert_allclose(evaluated_points(obj), mesh.points, atol=1e-6)  # straight: the bind pose
    pb = arm.pose.bones["knuckle"]
    for frame, angle in ((1, 0.0), (11, math.radians(80))):
        pb.rotation_euler = (angle, 0.0, 0.0)
        pb.keyframe_insert("rotation_euler", frame=frame)
    scene = bpy.context.scene
    scene.frame_set(11)  # the frame-change handler poses the mesh: no bake
    rig, _ = _rig(obj)
    want = rig.pose([math.radians(80)])
    np.testing.assert_allclose(evaluated_points(obj), want, atol=1e-5)
    scene.frame_set(6)
    got = joint_ops.bone_angle(pb)
    np.testing.assert_allclose(evaluated_points(obj), rig.pose([got]), atol=1e-5)
    assert 0.1 < got < math.radians(80)
    # posing by hand (no keyframe change): the depsgraph handler writes the new pose
    pb.rotation_euler = (math.radians(30), 0.0, 0.0)
    bpy.context.view_layer.update()
    np.testing.assert_allclose(evaluated_points(obj), rig.pose([math.radians(30)]), atol=1e-5)
    np.testing.assert_array_equal(bridge.read_mesh_arrays(obj).points, mesh.points.astype(np.float32))  # bind kept
    setattr(obj, LIVE_ATTR, False)  # off: the live key goes, the bind pose shows
    assert obj.data.shape_keys is None or LIVE_KEY not in obj.data.shape_keys.key_blocks
    np.testing.assert_allclose(evaluated_points(obj), mesh.points, atol=1e-6)


def test_the_live_rig_is_rebuilt_when_the_bind_pose_moves(finger):
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="knuckle", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
    setattr(obj, LIVE_ATTR, True)
    arm = obj[PROP_ARMATURE]
    arm.pose.bones["knuckle"].rotation_euler = (0.3, 0.0, 0.0)
    bpy.context.view_layer.update()
    first, _ = _rig(obj)
    low = int(np.argmin(mesh.points[:, 2]))  # the fixed end: moved in edit, by hand
    moved = bridge.read_positions32(obj)
    moved[low, 2] -= 0.2
    obj.data.attributes["position"].data.foreach_set("vector", moved.ravel())
    obj.data.update()
    arm.pose.bones["knuckle"].rotation_euler = (0.4, 0.0, 0.0)
    bpy.context.view_layer.update()
    second, _ = _rig(obj)
    assert second is not first and second.bind[low, 2] == pytest.approx(mesh.points[low, 2] - 0.2, abs=1e-6)
    np.testing.assert_allclose(evaluated_points(obj)[low], second.bind[low], atol=1e-6)


def test_the_live_rig_is_rebuilt_when_a_contour_is_redefined_under_its_name(finger):
    """The cache key held the stored contours' group by its repr (its address): a reference contour
    redefined in place under the same name kept the old rig and its band."""
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="knuckle", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
    setattr(obj, LIVE_ATTR, True)
    arm = obj[PROP_ARMATURE]
    arm.pose.bones["knuckle"].rotation_euler = (0.3, 0.0, 0.0)
    bpy.context.view_layer.update()
    first, _ = _rig(obj)
    assert _rig(obj)[0] is first  # nothing changed: the cached rig
    lower = contour_from_plane(mesh, [0, 0, -1.4], [0, 0, 1])
    obj.data[PROP_CONTOURS]["palm"]["nodes"] = lower.nodes.tolist()  # in place: the same group
    second, _ = _rig(obj)
    assert second is not first
    assert second.regions[0].band.sum() > first.regions[0].band.sum()  # the band reaches the new contour
    np.testing.assert_array_equal(np.sort(second.joints[0].reference.nodes), np.sort(lower.nodes))


def test_limits_clamp_the_live_pose_and_edit_changes_a_joint_in_place(finger):
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(
        measure_step=0.0, name="knuckle", moving="knuckle", reference="palm", limit_min=-0.2, limit_max=0.6
    ) == {"FINISHED"}
    arm = obj[PROP_ARMATURE]
    setattr(obj, LIVE_ATTR, True)
    arm.pose.bones["knuckle"].rotation_euler = (1.5, 0.0, 0.0)
    bpy.context.view_layer.update()
    rig, _ = _rig(obj)
    np.testing.assert_allclose(evaluated_points(obj), rig.pose([0.6], clamp=False), atol=1e-5)
    bone_before = np.array(arm.data.bones["knuckle"].head_local)
    assert bpy.ops.object.simplex_joint_edit(
        measure_step=0.0,
        name="knuckle",
        moving="middle",
        reference="below_middle",
        limit_min=-1.0,
        limit_max=1.0,
        tangent=True,
    ) == {"FINISHED"}
    (spec,) = load_joints(obj)
    assert spec["moving"] == "middle" and spec["limits"] == [-1.0, 1.0] and spec["tangent"] == 1
    assert (
        spec["bone"] == "knuckle" and np.linalg.norm(np.array(arm.data.bones["knuckle"].head_local) - bone_before) > 0.5
    )  # the bone moved to the new crease
    with pytest.raises(RuntimeError, match="no joint 'nope'"):
        bpy.ops.object.simplex_joint_edit(measure_step=0.0, name="nope")
    with pytest.raises(RuntimeError, match="not a vertex of the mesh"):
        bpy.ops.object.simplex_joint_edit(measure_step=0.0, name="knuckle", axis_a=0, axis_b=10**7)
    assert load_joints(obj) == [spec]  # a refused edit changes nothing


def test_rolling_the_bone_turns_the_hinge(finger):
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="knuckle", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
    arm = obj[PROP_ARMATURE]
    (joint,) = core_joints(obj, load_joints(obj))
    a, b = joint.axis_vertices
    before = mesh.points[b] - mesh.points[a]
    with joint_ops.armature_edit(bpy.context, arm) as bones:
        bones["knuckle"].roll += math.radians(90)
    x = joint_ops.bone_hinge(arm, obj, "knuckle")
    assert abs(x @ before) / np.linalg.norm(before) < 0.2  # the bone's X axis now runs across the old hinge
    setattr(obj, LIVE_ATTR, True)  # the live rig picks the hinge again along the rolled bone
    (joint,) = core_joints(obj, load_joints(obj))
    a, b = joint.axis_vertices
    after = mesh.points[b] - mesh.points[a]
    assert abs(after @ x) / np.linalg.norm(after) > math.cos(math.radians(10))


def test_rolling_the_bone_while_posing_live_turns_the_hinge(finger):
    """The live rig is cached: a roll in edit mode after it was built still turns the hinge (the
    cache check keys on the rest bones, so it skips the hinge sync only while they hold)."""
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="knuckle", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
    arm = obj[PROP_ARMATURE]
    setattr(obj, LIVE_ATTR, True)
    arm.pose.bones["knuckle"].rotation_euler = (0.3, 0.0, 0.0)
    bpy.context.view_layer.update()
    first, _ = _rig(obj)
    assert _rig(obj)[0] is first
    with joint_ops.armature_edit(bpy.context, arm) as bones:
        bones["knuckle"].roll += math.radians(90)
    x = joint_ops.bone_hinge(arm, obj, "knuckle")
    arm.pose.bones["knuckle"].rotation_euler = (0.4, 0.0, 0.0)
    bpy.context.view_layer.update()
    second, _ = _rig(obj)
    assert second is not first
    a, b = second.joints[0].axis_vertices
    after = mesh.points[b] - mesh.points[a]
    assert abs(after @ x) / np.linalg.norm(after) > math.cos(math.radians(10))


def test_bake_keys_one_shape_key_per_distinct_pose(finger):
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="knuckle", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
    pb = obj[PROP_ARMATURE].pose.bones["knuckle"]
    for frame, angle in ((1, 0.0), (10, 0.0), (11, 1.0), (30, 1.0)):  # held, a jump, held
        pb.rotation_euler = (angle, 0.0, 0.0)
        pb.keyframe_insert("rotation_euler", frame=frame)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 30
    assert bpy.ops.object.simplex_joint_bake() == {"FINISHED"}
    assert len(baked_key_names(obj, JOINT_PREFIX)) == 2  # two distinct poses over 30 frames
    rig, _ = _rig(obj)
    for f, angle in ((1, 0.0), (7, 0.0), (11, 1.0), (25, 1.0)):
        scene.frame_set(f)
        np.testing.assert_allclose(evaluated_points(obj), rig.pose([angle]), atol=1e-5)
    assert joint_ops.distinct_pose_keys([0, 0, 1, 1, 1, 0])[1][0].tolist() == [0, 1, 2, 4, 5]


def test_bake_modal_takes_esc_and_keeps_the_earlier_bake(finger, monkeypatch):
    obj, _ = finger
    monkeypatch.setattr(joint_ops, "_clock", itertools.count(step=1.0).__next__)  # 1 s a read: a frame a tick
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="knuckle", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 3
    assert bpy.ops.object.simplex_joint_bake() == {"FINISHED"}
    before = baked_key_names(obj, JOINT_PREFIX)

    class Event:
        def __init__(self, kind):
            self.type = kind

    op = joint_ops.OBJECT_OT_simplex_joint_bake

    class Stand:  # the operator's methods on a plain object (a bpy operator cannot be made by hand)
        _start, _tick, _finish, _stop, modal = op._start, op._tick, op._finish, op._stop, op.modal
        relax, relax_steps = "laplacian", 0

        def report(self, kind, msg):
            pass

    self = Stand()
    setattr(obj, LIVE_ATTR, True)
    self._start(bpy.context)
    assert not getattr(obj, LIVE_ATTR)  # live posing is off while the bake samples the frames
    assert self.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    assert self.modal(bpy.context, Event("ESC")) == {"CANCELLED"}
    assert baked_key_names(obj, JOINT_PREFIX) == before and scene.frame_current == 1
    assert getattr(obj, LIVE_ATTR)  # and back on after Esc


def test_old_joint_entries_still_load_and_pose(finger):
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="knuckle", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
    (spec,) = load_joints(obj)
    old = {k: spec[k] for k in ("name", "moving", "reference", "bone")}
    old["axis_offset"] = 3
    obj.data["simplex_joints"] = [old]  # as an earlier version stored it, its bone on that hinge
    (joint,) = core_joints(obj, load_joints(obj))
    contour = load_contours_nodes(obj, "knuckle")
    assert joint.axis_vertices == (int(contour[3]), int(contour[(3 + len(contour) // 2) % len(contour)]))
    head, tail, x_axis = core.joint_bone(mesh, joint)
    with joint_ops.armature_edit(bpy.context, obj[PROP_ARMATURE]) as bones:
        bones["knuckle"].align_roll(Vector(np.cross(x_axis, tail - head)))
    scene = bpy.context.scene
    scene.frame_start = scene.frame_end = 1
    obj[PROP_ARMATURE].pose.bones["knuckle"].rotation_euler = (0.4, 0.0, 0.0)
    assert bpy.ops.object.simplex_joint_bake() == {"FINISHED"}
    save_joints(obj, load_joints(obj))
    assert load_joints(obj)[0]["axis_offset"] == 3  # saved back unchanged


def load_contours_nodes(obj, name):
    from simplex_addon.operators.ops.contours import load_contours

    return load_contours(obj)[name]["nodes"]


def test_a_face_renumbered_by_an_edit_falls_back_to_the_side_away_from_the_reference(finger, capfd):
    obj, mesh = finger
    low = int(mesh.corner_faces[int(np.argmin(mesh.points[:, 2])), 0])  # the fixed side's end
    top = int(mesh.corner_faces[int(np.argmax(mesh.points[:, 2])), 0])
    assert bpy.ops.object.simplex_joint_add(
        measure_step=0.0, name="knuckle", moving="knuckle", reference="palm", face=top
    ) == {"FINISHED"}
    (spec,) = load_joints(obj)
    spec["face"] = low  # as if a topology edit renumbered the faces under it
    save_joints(obj, [spec])
    with pytest.raises(RuntimeError, match="lies on the reference side"):
        bpy.ops.object.simplex_joint_edit(measure_step=0.0, name="knuckle", face=low)
    obj[PROP_ARMATURE].pose.bones["knuckle"].rotation_euler = (0.5, 0.0, 0.0)
    scene = bpy.context.scene
    scene.frame_start = scene.frame_end = 1
    assert bpy.ops.object.simplex_joint_bake() == {"FINISHED"}
    assert "no longer lies on the moving side" in capfd.readouterr().out
    assert load_joints(obj)[0]["face"] == -1
    tip = int(np.argmax(mesh.points[:, 2]))
    scene.frame_set(1)
    assert evaluated_points(obj)[tip, 0] != pytest.approx(mesh.points[tip, 0], abs=0.1)  # the top turned


def test_a_cut_that_would_consume_a_joints_contour_refuses_naming_it(finger):
    obj, _ = finger
    assert bpy.ops.object.simplex_joint_add(measure_step=0.0, name="knuckle", moving="knuckle", reference="palm") == {
        "FINISHED"
    }
    with pytest.raises(RuntimeError, match="joint 'knuckle' uses"):
        bpy.ops.object.simplex_cut(contour="palm")
    with pytest.raises(RuntimeError, match="joint 'knuckle' uses contour 'palm'"):
        bpy.ops.object.simplex_contour_remove(name="palm")
    assert [j["name"] for j in load_joints(obj)] == ["knuckle"]
    from simplex_addon.operators.ops.contours import load_contours

    assert "palm" in load_contours(obj)


def test_the_joints_panel_shows_each_joints_articulation_angle_and_limits(finger):
    from test_panels import Layout

    obj, _ = finger
    assert bpy.ops.object.simplex_joint_add(
        measure_step=0.0, name="knuckle", moving="knuckle", reference="palm", limit_min=-0.5, limit_max=1.5
    ) == {"FINISHED"}
    setattr(obj, LIVE_ATTR, True)
    obj[PROP_ARMATURE].pose.bones["knuckle"].rotation_euler = (math.radians(60), 0.0, 0.0)
    bpy.context.view_layer.update()
    log = []
    joint_ops.draw_joints(Layout(log), bpy.context)
    (label,) = [t for kind, t in log if kind == "label" and t.startswith("knuckle")]
    assert "[-29°, 86°]" in label
    shown = float(label.split("  ")[1].rstrip("°"))
    rig, _ = _rig(obj)
    want = math.degrees(rig.articulation_angles(evaluated_points(obj))[0])
    assert shown == pytest.approx(want, abs=0.6) and shown < 170  # bent: the paper's angle is below 180
    assert ("op", "object.simplex_joint_edit") in log and ("prop", LIVE_ATTR) in log


def test_the_joint_angle_is_keyable_and_poses_live_and_bakes(finger):
    """obj.simplex_joint_angles[name].angle: keyed like any property, it turns the joint (plus the bone's turn)."""
    obj, mesh = finger
    assert bpy.ops.object.simplex_joint_add(
        measure_step=0.0, name="knuckle", moving="knuckle", reference="palm", limit_min=-0.5, limit_max=1.2
    ) == {"FINISHED"}
    item = getattr(obj, ANGLES_ATTR)["knuckle"]
    assert item.angle == 0.0
    for frame, angle in ((1, 0.0), (10, 1.0), (20, 2.0)):  # 2.0 is past the limit: clamped to 1.2
        item.angle = angle
        item.keyframe_insert("angle", frame=frame)
    fc = obj.animation_data.action.fcurves if hasattr(obj.animation_data.action, "fcurves") else None
    # the F-curve's path is Blender's own for the item (by name from 4.4 on, by index in 4.2)
    assert fc is None or any(c.data_path == item.path_from_id("angle") for c in fc)
    scene = bpy.context.scene
    setattr(obj, LIVE_ATTR, True)
    joints = core_joints(obj, load_joints(obj))
    rig = core.JointRig(mesh, joints)
    for frame, want in ((10, 1.0), (20, 1.2)):
        scene.frame_set(frame)
        assert item.angle == pytest.approx(min(2.0, frame / 10.0), abs=1e-6)
        np.testing.assert_allclose(evaluated_points(obj), rig.pose([want]), atol=1e-5)
    # the bone's turn adds to it
    pb = obj[PROP_ARMATURE].pose.bones["knuckle"]
    scene.frame_set(10)
    pb.rotation_euler = (-0.3, 0.0, 0.0)
    bpy.context.view_layer.update()
    np.testing.assert_allclose(evaluated_points(obj), rig.pose([0.7]), atol=1e-5)
    pb.rotation_euler = (0.0, 0.0, 0.0)
    setattr(obj, LIVE_ATTR, False)
    scene.frame_start, scene.frame_end = 1, 20
    assert bpy.ops.object.simplex_joint_bake() == {"FINISHED"}
    scene.frame_set(15)
    np.testing.assert_allclose(evaluated_points(obj), rig.pose([1.2]), atol=1e-5)  # 1.5, clamped
    # the angles follow the joints: removing the joint drops its angle
    assert bpy.ops.object.simplex_joint_remove(name="knuckle") == {"FINISHED"}
    assert "knuckle" not in getattr(obj, ANGLES_ATTR)


def test_axis_vertices_off_the_moving_contour(finger):
    """The paper's two vertices, anywhere: stored with their points, the part turns about their line."""
    obj, mesh = finger
    contours = {
        k: v["nodes"]
        for k, v in __import__("simplex_addon.operators.store", fromlist=["load_contours"]).load_contours(obj).items()
    }
    p = mesh.points
    off = np.ones(len(p), dtype=bool)
    for nodes in contours.values():
        off[nodes] = False
    d = lambda q: np.where(off, np.linalg.norm(p - q, axis=1), np.inf)  # noqa: E731
    a, b = int(np.argmin(d([0.45, 0.2, 0.3]))), int(np.argmin(d([0.45, -0.2, 0.3])))  # beside the crease
    assert bpy.ops.object.simplex_joint_add(
        measure_step=0.0, name="knuckle", moving="knuckle", reference="palm", axis_a=a, axis_b=b
    ) == {"FINISHED"}
    (spec,) = load_joints(obj)
    assert spec["axis_nodes"] == [a, b] and "axis" not in spec
    np.testing.assert_allclose(np.reshape(spec["axis_points"], (2, 3)), p[[a, b]])
    (joint,) = core_joints(obj, [spec])
    assert joint.axis_vertices == (a, b)
    # a stored index that no longer holds its vertex (a topology edit renumbered them) is found again
    moved = dict(spec, axis_nodes=[b, a])  # the indices swapped: each stored point names the other vertex
    (found,) = core_joints(obj, [moved])
    assert found.axis_vertices == (a, b)
    getattr(obj, ANGLES_ATTR)["knuckle"].angle = 0.8
    setattr(obj, LIVE_ATTR, True)
    np.testing.assert_allclose(evaluated_points(obj), core.JointRig(mesh, [joint]).pose([0.8]), atol=1e-5)
