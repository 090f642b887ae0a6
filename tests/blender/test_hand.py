"""The paper's figure 12 through the operators: the twenty-joint hand, three poses baked, folds counted."""

from __future__ import annotations

import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
hand = pytest.importorskip("hand")

from simplex_addon import core  # noqa: E402
from simplex_addon.core.joint_checks import joint_report  # noqa: E402
from simplex_addon.operators.bake import baked_key_names  # noqa: E402
from simplex_addon.operators.ops import joints as joint_ops  # noqa: E402

if not hand.HAND.exists():  # the shared data set sits beside the repository
    pytest.skip(f"{hand.HAND} is missing", allow_module_level=True)


def test_twenty_joint_hand_fold_free_in_every_pose():
    obj, mesh, joints = hand.build_in_blender()
    assert len(joints) == 20 and len(joint_ops.load_joints(obj)) == 20
    # the bones' keys interpolate, so every one of the 40 frames is a pose of its own (a held pose
    # would share one key: tests/blender/test_joint_ops.py)
    assert len(baked_key_names(obj, joint_ops.JOINT_PREFIX)) == max(hand.POSE_FRAMES.values())
    regions = [core.joint_regions(mesh, j) for j in joints]
    scene = bpy.context.scene
    folds = {}
    for pose, frame in hand.POSE_FRAMES.items():
        scene.frame_set(frame)
        p = hand.evaluated_points(obj)
        r = joint_report(mesh, mesh.points, p, joints, regions)
        folds[pose] = r["n_folded"]
        moved = np.linalg.norm(p - mesh.points, axis=1).max()
        assert (moved > 0.1) == (pose != "open")
    # the fist: 85/100/70 degrees at the fingers' three flexion joints (5 folded nodes before the
    # bisecting-plane solve and the untangling of crumples)
    assert folds == {"open": 0, "grasp": 0, "fist": 0}
    # live posing gives what the bake gives
    setattr(obj, joint_ops.LIVE_ATTR, True)
    keys = obj.data.shape_keys.key_blocks
    for name in baked_key_names(obj, joint_ops.JOINT_PREFIX):
        keys[name].mute = True
    scene.frame_set(hand.POSE_FRAMES["grasp"] + 1)
    scene.frame_set(hand.POSE_FRAMES["grasp"])
    rig, _ = joint_ops._rig_for(obj, obj[joint_ops.PROP_ARMATURE])
    np.testing.assert_allclose(hand.evaluated_points(obj), rig.pose(hand.pose_angles(joints, "grasp")), atol=1e-5)
