"""Joint from Selection's hinge chosen by measuring (core.joint_range.propose_measured_axis, issue 11).

The geometric proposal (``propose_axis_vertices``: the shift whose *estimated* fold bound covers the
limits) can fold well inside the limits; the measured proposal poses the geometric hinge and hinges
along the bend until one is measured fold-free over the limits.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import trimesh

from simplex_addon.core import from_triangles
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joint_range import propose_measured_axis
from simplex_addon.core.joints import Joint, JointRig, hinge_candidates, propose_axis_vertices

sys.path.insert(0, str(Path(__file__).parent))
from _joint_fixtures import HAND  # noqa: E402
from test_joints_bound import _tip_layout  # noqa: E402

DATA = HAND.parent


def _folds(mesh, joint, theta):
    rig = JointRig(mesh, [joint])  # a rig of its own: nothing kept from the measurement
    return joint_report(mesh, mesh.points, rig.pose([theta], clamp=False), rig.joints, rig.regions)["n_joint_folded"]


def _mesh(name):
    from simplex_addon.core.io import load_triangle_mesh

    m = trimesh.Trimesh(*load_triangle_mesh(DATA / name), process=True)
    return from_triangles(np.asarray(m.vertices), np.asarray(m.faces))


def test_bob_tip_gets_a_hinge_fold_free_to_120():
    """bob's tip 4869: the geometric hinge (estimate 140) folds from 98 degrees; the measured choice
    folds no node at 90, 105 or 120, and the proposal says both ranges."""
    mesh = _mesh("bob_tri.obj")
    moving, ref, face, limits = _tip_layout(mesh, 4869)
    geo = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    hp = propose_measured_axis(mesh, moving, ref, face, limits=limits)
    assert hp.candidates[0][1] == geo  # the geometric hinge is tried first
    m0 = hp.candidates[0][2]
    assert m0.high_fold is not None and m0.high_fold < limits[1]
    assert _folds(mesh, Joint(moving, ref, face, axis_vertices=geo, limits=limits), m0.high_fold) > 0
    assert hp.covers and hp.chosen > 0 and hp.axis != geo
    j = Joint(moving, ref, face, axis_vertices=hp.axis, limits=limits)
    assert [_folds(mesh, j, math.radians(a)) for a in (90, 105, 120)] == [0, 0, 0]
    text = hp.describe()
    assert "fold-free -10° to 120°" in text and f"to {math.degrees(m0.high):.0f}°" in text
    # bounded: it stopped at the first that covers
    assert len(hp.candidates) == hp.chosen + 1


def test_geometric_flag_and_cancel():
    """measured=False (or no limits) gives the geometric hinge with nothing posed; a progress callback
    that asks to stop ends the proposal with the best so far, marked cancelled."""
    mesh = _mesh("bob_tri.obj")
    moving, ref, face, limits = _tip_layout(mesh, 4869)
    geo = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    flat = propose_measured_axis(mesh, moving, ref, face, limits=limits, measured=False)
    assert flat.axis == geo and flat.candidates[0][2] is None
    assert propose_measured_axis(mesh, moving, ref, face).axis == propose_axis_vertices(mesh, moving, ref, face)
    calls = []
    hp = propose_measured_axis(mesh, moving, ref, face, limits=limits, progress=lambda f: calls.append(f) or True)
    assert hp.cancelled and len(calls) == 1 and len(hp.candidates) == 1 and hp.axis == geo
    # the candidates are distinct pairs, the geometric one first
    c = hinge_candidates(mesh, moving, ref, face, limits=limits, n_more=16)
    assert c[0][1] == geo and len({a for _, a in c}) == len(c) > 5
