"""The backward chords count only where the skin at both ends runs in the bending plane (issue 11: the
panel and the operators' warning quote a joint's fold-free estimate, ``core.joints.fold_free_range``).

``_chord_range`` pairs each crease node with its nearest node on the reference contour and takes a
chord turned against its halfway motion as a fold. That step needs the skin from one end to the other
to run along the chord in the bending plane, as ``_half_range`` asks of its sections' tops. Kitten
tip 12512 sits on the kitten's tail, a handle. There the nearest partner of a crease node on the
tail's flank (rest normal 0.8-0.97 along the hinge) lies across or round the tube: the skin between
them is 1.9-2.4 times the chord. With every pair counted, the proposal's joint (bench_joints table 9:
hinge 16339-13717, widen 1.5) was estimated at 34 degrees, and it poses fold-free to 123.8.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from simplex_addon.core import joints as joints_mod
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import Joint, JointRig, fold_free_range, joint_regions, propose_axis_vertices

sys.path.insert(0, str(Path(__file__).parent))
from test_joint_band import _mesh  # noqa: E402
from test_joints_bound import _tip_layout  # noqa: E402
from test_joints_crease_retry import _kitten_joint  # noqa: E402


@pytest.fixture(scope="module")
def kitten():
    mesh, joint = _kitten_joint()
    return mesh, joint, joint_regions(mesh, joint)


def _estimates(mesh, joint, reg, monkeypatch):
    """fold_free_range's (reach and halves, chords) with the in-plane pairs only, then with every pair."""
    out = []
    for flag in (True, False):
        monkeypatch.setattr(joints_mod, "CHORD_IN_PLANE", flag, raising=False)
        out.append(fold_free_range(mesh, joint, reg, parts=True))
    return out


def test_kitten_12512_estimate_is_not_far_below_its_fold_free_range(kitten, monkeypatch):
    """34 degrees before (every backward pair counted), 101 now; posed at the estimate it folds no
    node (it is measured fold-free to 123.8 either way: the estimate stays below where it folds)."""
    mesh, joint, reg = kitten
    (halves, chords), (_, every) = _estimates(mesh, joint, reg, monkeypatch)
    monkeypatch.setattr(joints_mod, "CHORD_IN_PLANE", True, raising=False)
    rig = JointRig(mesh, [joint], regions=[reg])
    lo, hi = rig.fold_free[0]
    assert math.degrees(every[1]) < 40, math.degrees(every[1])  # the bound quoted before
    assert hi > math.radians(90) and hi == min(halves[1], chords[1]), math.degrees(hi)
    # the operators' warning quotes the estimate (its limit, 120, is still past it)
    assert len(rig.warnings) == 1 and f"/ {math.degrees(hi):.0f} deg" in rig.warnings[0], rig.warnings
    q = rig.pose([hi], clamp=False)
    assert joint_report(mesh, mesh.points, q, rig.joints, rig.regions)["n_joint_folded"] == 0


def test_kitten_12512_binding_pairs_do_not_run_along_their_chord(kitten, monkeypatch):
    """The reading, node by node: every pair that turned against below 90 degrees with every pair
    counted has its crease end on the tail's flank (rest normal nearer the hinge than the bending
    plane) and a skin between its ends 1.6-2.4 times its chord, so the chord says nothing there."""
    mesh, joint, reg = kitten
    p, nb = mesh.points, np.asarray(mesh.neighbors)
    u, e = joints_mod._limb_frame(p, joint, reg)
    h = p[joint.axis_vertices[0]]
    crease, ref = np.asarray(reg.crease), joints_mod._nodes(joint.reference)
    from scipy.spatial import cKDTree

    _, k = cKDTree(p[ref]).query(p[crease])
    c, a = crease, ref[k]
    back = ((p[c] - p[a]) @ e) < 0
    c, a = c[back], a[back]
    d0 = p[c] - p[a]
    x = math.radians(45)  # a turn of 90 degrees: the reference end turns by -45 in the crease's frame
    r = p[a] - h
    turned = r * math.cos(-x) + np.cross(u, r) * math.sin(-x) + np.outer(r @ u, u) * (1 - math.cos(-x))
    bad = np.einsum("ij,ij->i", p[c] - h - turned, d0) < 0
    assert bad.sum() >= 5, bad.sum()
    assert not (joints_mod._in_plane(p, nb, c[bad], u) & joints_mod._in_plane(p, nb, a[bad], u)).any()
    w = np.linalg.norm(p[mesh.edges[:, 0]] - p[mesh.edges[:, 1]], axis=1)
    graph = csr_matrix((w, (mesh.edges[:, 0], mesh.edges[:, 1])), shape=(mesh.n_nodes,) * 2)
    geo = dijkstra(graph, directed=False, indices=c[bad])[np.arange(bad.sum()), a[bad]]
    ratio = geo / np.linalg.norm(d0[bad], axis=1)
    assert ratio.min() > 1.5, ratio


def test_in_plane_chords_still_bind_where_they_hold(monkeypatch):
    """bob's tip 4869 (bench_joints table 7, the geometric hinge): its backward chords run between
    skin in the bending plane (rest normals 0.02-0.13 along the hinge) and bound it at 140.5 degrees,
    below its halves' 151; the same with every pair counted. (It folds from 97.5: the estimate is too
    high there, and counting fewer pairs must not raise it.) Only the chords' low side, which the
    halves' -28.7 bounds anyway, loses a pair on the flank (-140 -> -166)."""
    mesh = _mesh("bob_tri.obj")
    moving, ref, face, limits = _tip_layout(mesh, 4869)
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    joint = Joint(moving, ref, face, axis_vertices=axis, limits=limits)
    reg = joint_regions(mesh, joint)
    (halves, chords), (halves0, every) = _estimates(mesh, joint, reg, monkeypatch)
    assert halves == halves0
    assert chords[1] == every[1] and chords[1] < halves[1] - math.radians(5), (chords, halves)
    both = [(max(lo, c_lo), min(hi, c_hi)) for (lo, hi), (c_lo, c_hi) in ((halves, chords), (halves0, every))]
    assert both[0] == both[1], both
