"""The fold check on a chain whose outer joint has a widened band (core.joint_checks, issue 11).

A widened band (``Joint.widen``) takes in its reference contour's nodes, so the reference part can no
longer be found from them: it was taken as still. Right for a joint posed alone (how a range is
measured), wrong further along a chain, where the joint further in moves that part: on the hand's
index finger with its middle joint widened by 0.25, the middle joint at rest read a turn of 90
degrees and a crease 46 degrees off bisecting when the base joint turned 90, and the check counted
about a hundred folded nodes at 100 / 100 degrees where none folds.
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from simplex_addon.core.joint_checks import FoldCheck, joint_report
from simplex_addon.core.joints import JointRig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _joint_fixtures import HAND  # noqa: E402


@pytest.fixture(scope="module")
def finger():
    """hand_surface.off's index finger: its base joint and its middle joint widened by 0.25."""
    if not HAND.exists():
        pytest.skip(f"{HAND} is missing")
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
    import hand

    mesh = hand.hand_mesh()
    joints, _ = hand.hand_joints(mesh)
    by = {j.name: j for j in joints}
    inner, outer = by["index.base"], replace(by["index.middle"], widen=0.25)
    rig = JointRig(mesh, [inner, outer])
    return mesh, rig


def test_the_widened_joints_fixed_part_is_the_one_the_joint_further_in_moves(finger):
    mesh, rig = finger
    assert rig.order == [0, 1]  # the base joint first: the middle one sits beyond it
    check = FoldCheck(mesh, rig.bind, rig.joints, rig.regions)
    (ref0, mov0), (ref1, mov1) = check.pairs
    assert rig.regions[1].band[np.asarray(rig.joints[1].reference.nodes)].all()  # the band took its contour in
    assert ref1 is not None and ref1 == mov0 != ref0  # the part between the joints, not "still"


@pytest.mark.parametrize("angles", [(90, 0), (100, 100), (120, 90)])
def test_a_widened_joint_down_a_chain_reads_its_own_turn_and_no_false_folds(finger, angles):
    """The base joint turns the part the middle one sits on: the middle joint's turn is measured against
    that part (0 at rest, not the base's 90), its crease bisects within 12 degrees (was 46-122 off) and
    no node is counted folded (was 100-104 at 100/100 and 120/90)."""
    mesh, rig = finger
    p = rig.pose([math.radians(a) for a in angles], clamp=False)
    rep = joint_report(mesh, rig.bind, p, rig.joints, rig.regions)
    assert rep["turn_deg"][1] == pytest.approx(angles[1], abs=3.0)
    assert rep["turn_deg"][0] == pytest.approx(angles[0], abs=3.0)
    assert rep["bisection_deg"][1] < 12.0
    assert rep["n_joint_folded"] == 0
