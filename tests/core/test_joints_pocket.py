"""A moving contour that touches itself and encloses a pocket of nodes only it bounds.

A contour of a fine or decimated mesh zigzags; where it passes a node or two on both sides they are
cut off from the moving side (the 40k-node remeshed hand: ring.end's contour enclosed a 1-node and
a 2-node pocket, thumb.middle's and thumb.end's a 1-node one). The split left such a pocket out of
the band and the moving side, so it stayed at rest while the crease round it turned by half the
angle: ring.end folded 1 node at 35-40 degrees (inside its 100 degree limit), thumb.middle 1-2
from 95 degrees (inside 120).
"""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from simplex_addon.core import contour_from_plane, from_triangles
from simplex_addon.core.contours import _shortest_cycle_through, contour_from_loop
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import Joint, JointRig, _graph, joint_regions, propose_axis_vertices

sys.path.insert(0, str(Path(__file__).parent))
from _joint_fixtures import capsule_triangles  # noqa: E402

LIMITS = (-math.radians(10), math.radians(120))


def _pocketed(mesh, contour, ref):
    """``contour`` rerouted round a moving-side node ``x`` and the contour node ``c`` next to it, so
    that the two are cut off by the contour alone; the contour and the pocket's nodes."""
    p, nb, e = mesh.points, np.asarray(mesh.neighbors), np.asarray(mesh.edges)
    m = [int(t) for t in contour.nodes]
    on_m, n_m = set(m), len(m)
    lengths = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    for i, c in enumerate(m):
        for x in (int(t) for t in nb[c]):
            if x in on_m or p[x, 2] < p[c, 2]:  # the moving side is up
                continue
            w = lengths.copy()
            w[(e == x).any(axis=1) | (e == c).any(axis=1)] = 1e6  # round them, not through
            round_them = [int(t) for t in set(nb[[x, c]].ravel()) - {x, c}]
            for order in itertools.permutations(round_them):
                ahead = [m[(i + k) % n_m] for k in (6, n_m // 3, 2 * n_m // 3)]
                picks = [m[(i - 6) % n_m], *order, *ahead]
                try:
                    path = _shortest_cycle_through(mesh, picks, w)
                except Exception:
                    continue
                if {x, c} & set(path.tolist()):
                    continue
                barrier = np.zeros(len(nb), dtype=bool)
                barrier[path] = barrier[np.asarray(ref.nodes)] = True
                _, lab = connected_components(_graph(nb, ~barrier), directed=False)
                pocket = np.flatnonzero(lab == lab[x])
                if len(pocket) <= 4:
                    return contour_from_loop(mesh, path), pocket
    raise AssertionError("no pocket found")


@pytest.fixture(scope="module")
def pocket_joint():
    mesh = from_triangles(*capsule_triangles())
    p = mesh.points
    moving = contour_from_plane(mesh, [0, 0, 0.4], [0, 0, 1], near=[0.5, 0, 0.4])
    ref = contour_from_plane(mesh, [0, 0, -0.4], [0, 0, 1], near=[0.5, 0, -0.4])
    top = int(np.argmax(p[:, 2]))
    off, fv = mesh.face_offsets, np.asarray(mesh.face_vertices)
    face = next(f for f in range(len(off) - 1) if top in fv[off[f] : off[f + 1]])
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=LIMITS)
    pm, pocket = _pocketed(mesh, moving, ref)
    return mesh, Joint(pm, ref, face, axis_vertices=axis, limits=LIMITS, name="pocket"), pocket


def test_a_pocket_the_moving_contour_encloses_turns_with_its_crease(pocket_joint):
    """The pocket joins the band (it used to be left on the fixed side, weight 0): its blend weight is
    the crease's half, and posed it keeps its edges to the crease round it (at 60 degrees they
    stretched 2.3 times: held back while its neighbours turned, a spike), with no node folded."""
    mesh, joint, pocket = pocket_joint
    assert len(pocket) == 2
    reg = joint_regions(mesh, joint)
    assert reg.band[pocket].all() and reg.moving_side[pocket].all()
    assert np.allclose(reg.weights[pocket], 0.5, atol=0.05)
    nb, p = np.asarray(mesh.neighbors), mesh.points
    rest = np.linalg.norm(p[nb[pocket]] - p[pocket][:, None], axis=2)
    rig = JointRig(mesh, [joint])
    for degrees in (30, 60, 90):
        q = rig.pose([math.radians(degrees)])
        posed = np.linalg.norm(q[nb[pocket]] - q[pocket][:, None], axis=2)
        assert np.abs(posed / rest - 1.0).max() < 0.1, degrees
        assert joint_report(mesh, p, q, rig.joints, rig.regions)["n_joint_folded"] == 0, degrees


def test_a_contour_without_a_face_still_needs_one_moving_side(pocket_joint):
    """Without a face the moving side is the largest part beyond the moving contour; the pocket is
    not mistaken for a second one (the split used to refuse: two parts beyond the moving contour)."""
    mesh, joint, pocket = pocket_joint
    reg = joint_regions(mesh, Joint(joint.moving, joint.reference, None, axis_vertices=joint.axis_vertices))
    with_face = joint_regions(mesh, joint)
    assert np.array_equal(reg.moving_side, with_face.moving_side)
    assert np.array_equal(reg.band, with_face.band)
