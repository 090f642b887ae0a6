"""A band left turned against whose crease is far from planar is posed again with that crease flattened
towards its plane as its joint turns (issue 11: a joint "must bend to finger-like angles without folding";
``core.joints.CREASE_FLAT``, ``JointRig._smooth_inplace``).

Kitten tip 12512 (bench_joints table 9) sits on the kitten's tail, a handle: the level contour of the
geodesic distance that is its crease wraps the tail and strays 0.88 of its radius off its plane (no plane
section across the tail bounds the tip: planes square to its Newell normal, up to 0.6 radii either side
of its centre, meet the reference contour or cut a 19-node cap). Held at the half turn, that stretch
swung about a limb radius past a side that barely moves and the flank beside it tucked sideways: the
proposal's joint (hinge 16339-13717, band widened by 1.5) folded 3 nodes at 115 degrees and 4 at 120
whatever the repair did. Posed again with the crease's offsets past half its radius taken back towards
its plane by sin^2(theta / 2), it folds none, and that pose is kept.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from simplex_addon.core import joints as joints_mod
from simplex_addon.core.contours import contour_from_plane
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import Joint, JointRig

sys.path.insert(0, str(Path(__file__).parent))
from _joint_fixtures import capsule_mesh  # noqa: E402
from test_joints_crease_retry import _kitten_joint  # noqa: E402


def _offsets(points, nodes):
    """The crease's offsets from its Newell plane, over its mean radius."""
    q = points[nodes]
    c = q.mean(axis=0)
    n = np.cross(q - c, np.roll(q, -1, axis=0) - c).sum(axis=0)
    n /= np.linalg.norm(n)
    return (q - c) @ n / np.linalg.norm(q - c, axis=1).mean()


@pytest.fixture(scope="module")
def kitten_rig():
    mesh, joint = _kitten_joint()  # the joint table 9 proposes for tip 12512 (widen 1.5)
    return mesh, JointRig(mesh, [joint])


@pytest.mark.parametrize("degrees", [115, 120])
def test_kitten_12512_proposed_joint_folds_none(kitten_rig, degrees):
    """Posed as bench_joints table 9 counts (n_joint_folded): 3 / 4 folded nodes before, none now; the
    crease still bisects (within 2.5 degrees)."""
    mesh, rig = kitten_rig
    q = rig.pose([math.radians(degrees)], clamp=False)
    rep = joint_report(mesh, mesh.points, q, rig.joints, rig.regions)
    assert rep["n_joint_folded"] == 0, rep["n_joint_folded"]
    assert rep["bisection_deg"][0] < 2.5, rep["bisection_deg"]


def test_kitten_12512_without_the_flattening_still_folds(monkeypatch):
    """The same joint with CREASE_FLAT None (the posing before): 4 folded nodes at 120 degrees, and its
    crease as far from its plane posed as at rest (0.90 / 0.88 of its radius); with it, nearer. At 90
    degrees, which the repair clears without it, the pose is the same to the bit."""
    mesh, joint = _kitten_joint()
    crease, default = None, joints_mod.CREASE_FLAT
    offsets, at90 = {}, []
    for flat in (default, None):
        monkeypatch.setattr(joints_mod, "CREASE_FLAT", flat)
        rig = JointRig(mesh, [joint])
        at90.append(rig.pose([math.radians(90)], clamp=False))
        crease = np.asarray(rig.regions[0].crease)
        q = rig.pose([math.radians(120)], clamp=False)
        offsets[flat] = np.abs(_offsets(q, crease)).max()
        folds = joint_report(mesh, mesh.points, q, rig.joints, rig.regions)["n_joint_folded"]
        assert (folds == 0) if flat is not None else (folds >= 3), (flat, folds)
    rest = np.abs(_offsets(mesh.points, crease)).max()
    assert rest > 0.8 and offsets[None] > rest - 0.02, (rest, offsets)
    assert offsets[default] < offsets[None] - 0.05, offsets
    assert np.array_equal(at90[0], at90[1])


def test_kitten_12512_flattening_starts_smoothly(kitten_rig):
    """At rest nothing moves; at 2 degrees the crease has moved by a few hundredths of its radius, as
    without the flattening (sin^2(1 degree) of a 0.4-radius excess is 1e-4 radii)."""
    mesh, rig = kitten_rig
    crease = np.asarray(rig.regions[0].crease)
    assert np.array_equal(rig.pose([0.0]), mesh.points)
    q = rig.pose([math.radians(2)], clamp=False)
    c = mesh.points[crease]
    radius = np.linalg.norm(c - c.mean(axis=0), axis=1).mean()
    assert np.linalg.norm(q[crease] - c, axis=1).max() < 0.05 * radius


def test_a_planar_crease_is_posed_as_without_the_flattening(monkeypatch):
    """The capsule's plane contours have nothing past the bound: the same positions to the bit."""
    mesh = capsule_mesh()  # bench_joints table 1's: radius 0.5, the band 0.6 radius each side
    face = int(mesh.corner_faces[int(np.argmax(mesh.points[:, 2])), 0])
    moving = contour_from_plane(mesh, [0, 0, 0.5], [0, 0, 1])
    ref = contour_from_plane(mesh, [0, 0, 0.5 - 0.6 * 0.5], [0, 0, 1])
    axis = joints_mod.propose_axis_vertices(mesh, moving, ref, face, bend=[1, 0, 0], offset=0.5)
    joint = Joint(moving, ref, face, axis_vertices=axis)
    posed = [JointRig(mesh, [joint]).pose([math.radians(a)], clamp=False) for a in (45, 90)]
    monkeypatch.setattr(joints_mod, "CREASE_FLAT", None)
    for a, q in zip((45, 90), posed):
        assert np.array_equal(JointRig(mesh, [joint]).pose([math.radians(a)], clamp=False), q)
