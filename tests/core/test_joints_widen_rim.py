"""The widened band's rim (Joint.widen > 0) meets the body without a dent (issue 11: "the band stays smooth").

A harmonic weight meets the fixed side at a slope: each rim node turns by ``w theta`` about the hinge
beside still neighbours. The paper's band ends near the hinge, but a widened one ends on the body,
far from it (1.3 limb radii on bunny's ear), where that step in slope was a one-ring dent the fold
check does not count (bunny 308, widen 0.5, 120 deg: 3 rim nodes turned 66-114 deg). The widened
band's weights now fall to 0 with zero slope at the rim.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import Joint, JointRig, joint_regions, rim_dent

sys.path.insert(0, str(Path(__file__).parent))
from test_joint_band import _mesh  # noqa: E402
from test_joints_bound import _tip_layout  # noqa: E402

BUNNY_AXIS = (3445, 6470)  # the hinge propose_measured_joint chooses for bunny's ear (bench_joints table 9)


@pytest.fixture(scope="module")
def bunny_ear():
    mesh = _mesh("bunny.off")
    moving, ref, face, limits = _tip_layout(mesh, 308)
    return mesh, moving, ref, face, limits


def _rim(mesh, reg):
    nb = np.asarray(mesh.neighbors)
    still = ~reg.band & ~reg.moving_side
    return reg.band & ~reg.moving_side & still[nb].any(axis=1)


def test_widened_weights_fall_to_zero_flat_at_the_rim(bunny_ear):
    """The band's nodes beside the still body carry little turn (harmonic: median 0.011 / 0.010, up to
    0.046 / 0.051 at widen 0.5 / 1; reshaped 0.002 / 0.001, up to 0.031 / 0.023); the paper's band
    (widen 0) keeps its harmonic weights."""
    mesh, moving, ref, face, limits = bunny_ear
    for widen in (0.5, 1.0):
        reg = joint_regions(mesh, Joint(moving, ref, face, axis_vertices=BUNNY_AXIS, limits=limits, widen=widen))
        w = reg.weights[_rim(mesh, reg)]
        assert np.median(w) < 0.005 and w.max() < 0.04, (widen, np.median(w), w.max())
        fixed = reg.band & ~reg.moving_side & ~reg.held
        assert (reg.weights[fixed] >= 0).all() and (reg.weights[fixed] <= 0.5).all()
    plain = joint_regions(mesh, Joint(moving, ref, face, axis_vertices=BUNNY_AXIS, limits=limits))
    w = plain.weights[_rim(mesh, plain)]
    assert np.median(w) > 0.02  # the paper's band: the harmonic weights, unchanged


def test_bunny_ear_widened_rim_has_no_dent_at_120(bunny_ear):
    """bunny 308, widen 0.5, 120 deg: no fold, and no rim node bends more than 60 deg further from
    its neighbours' mean normal than at rest (the harmonic weights: 73 deg; reshaped: 50)."""
    mesh, moving, ref, face, limits = bunny_ear
    joint = Joint(moving, ref, face, axis_vertices=BUNNY_AXIS, limits=limits, widen=0.5)
    rig = JointRig(mesh, [joint])
    posed = rig.pose([math.radians(120)])
    assert joint_report(mesh, mesh.points, posed, [joint], rig.regions)["n_joint_folded"] == 0
    dent = rim_dent(mesh, posed, rig.regions)[0]
    assert dent["n_rim"] > 100
    assert dent["dent_deg"] < 60, dent


def test_rim_dent_is_zero_at_rest_and_sees_a_pushed_node(bunny_ear):
    """The measure: 0 at rest; a rim node pushed along its normal by an edge length is a dent (27 deg)."""
    mesh, moving, ref, face, limits = bunny_ear
    joint = Joint(moving, ref, face, axis_vertices=BUNNY_AXIS, limits=limits, widen=0.5)
    reg = joint_regions(mesh, joint)
    assert rim_dent(mesh, mesh.points, [reg])[0]["dent_deg"] == 0.0
    node = int(np.flatnonzero(_rim(mesh, reg))[0])
    nb = np.asarray(mesh.neighbors)
    p = mesh.points.copy()
    q = p[nb[node]]
    n = np.cross(q[1] - q[0], q[2] - q[0])
    p[node] += n / np.linalg.norm(n) * np.linalg.norm(q - p[node], axis=1).mean()
    d = rim_dent(mesh, p, [reg])[0]
    assert d["dent_deg"] > 20, d  # 27 deg
