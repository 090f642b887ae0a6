"""A joint's band widened past its reference contour (Joint.widen) and proposed by posing (core.joint_band, issue 11).

On limbs where no hinge along the bend clears -10 / 120 degrees (bunny's ear, spot's hind legs, the
fertility tip 739, the lion's tip 8794) the folds lie in the band's reference half: the band between
the contours cannot take the angle where the limb meets its body. Widening the band past the
reference contour lets the root take part of the bend.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from simplex_addon.core import ContourError, ParameterError, from_triangles
from simplex_addon.core.joint_band import propose_measured_joint
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import Joint, JointRig, joint_regions, propose_axis_vertices

sys.path.insert(0, str(Path(__file__).parent))
from _joint_fixtures import HAND  # noqa: E402
from test_joints_bound import _tip_layout  # noqa: E402

DATA = HAND.parent


def _mesh(name):
    from simplex_addon.core.io import load_triangle_mesh

    m = trimesh.Trimesh(*load_triangle_mesh(DATA / name), process=True)
    return from_triangles(np.asarray(m.vertices), np.asarray(m.faces))


def _folds(mesh, joint, degrees):
    rig = JointRig(mesh, [joint])
    return [
        joint_report(mesh, mesh.points, rig.pose([math.radians(a)], clamp=False), rig.joints, rig.regions)[
            "n_joint_folded"
        ]
        for a in degrees
    ]


@pytest.fixture(scope="module")
def bunny_ear():
    mesh = _mesh("bunny.off")
    moving, ref, face, limits = _tip_layout(mesh, 308)
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    return mesh, moving, ref, face, limits, axis


def test_widened_band_reaches_past_the_reference_contour_only(bunny_ear):
    """widen 0 is the paper's band; widen 0.5 adds the fixed side's nodes within half the band's length
    of the reference contour (and the contour), the moving side and its reach unchanged, weight 0
    beyond; bad widenings are refused."""
    mesh, moving, ref, face, limits, axis = bunny_ear
    plain = joint_regions(mesh, Joint(moving, ref, face, axis_vertices=axis))
    same = joint_regions(mesh, Joint(moving, ref, face, axis_vertices=axis, widen=0.0))
    assert np.array_equal(plain.band, same.band) and np.array_equal(plain.weights, same.weights)
    wide = joint_regions(mesh, Joint(moving, ref, face, axis_vertices=axis, widen=0.5))
    r = np.asarray(ref.nodes)
    assert not plain.band[r].any() and wide.band[r].all()
    assert np.array_equal(wide.moving_side, plain.moving_side)
    assert np.array_equal(wide.band & plain.moving_side, plain.band & plain.moving_side)
    assert (wide.band >= plain.band).all()
    extra = wide.band & ~plain.band
    assert extra.sum() > 0.3 * plain.band.sum() and not (extra & plain.moving_side).any()
    p, e = mesh.points, mesh.edges
    w = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    g = csr_matrix((w, (e[:, 0], e[:, 1])), shape=(mesh.n_nodes,) * 2)
    reach = dijkstra(g, directed=False, indices=np.asarray(moving.nodes), min_only=True)
    from_ref = dijkstra(g, directed=False, indices=r, min_only=True)
    length = float(reach[r].mean())
    assert from_ref[extra].max() < 0.5 * length * 1.5  # a few enclosed bays at most beyond the half length
    assert (wide.weights[~wide.band & ~wide.moving_side] == 0).all()
    assert 0 < wide.weights[r].min() and wide.weights[r].max() < 0.5
    with pytest.raises(ParameterError, match="widen"):
        Joint(moving, ref, face, axis_vertices=axis, widen=-0.1)
    with pytest.raises(ContourError, match="whole fixed side"):
        joint_regions(mesh, Joint(moving, ref, face, axis_vertices=axis, widen=1e3))


def test_bunny_ear_widened_is_fold_free_to_120(bunny_ear):
    """bunny tip 308, the geometric hinge: the paper's band folds at 120 degrees (15 nodes), the band
    widened by half its length past the reference contour folds none at 90 / 105 / 120."""
    mesh, moving, ref, face, limits, axis = bunny_ear
    assert _folds(mesh, Joint(moving, ref, face, axis_vertices=axis, limits=limits), [120])[0] > 0
    wide = Joint(moving, ref, face, axis_vertices=axis, limits=limits, widen=0.5)
    assert _folds(mesh, wide, [90, 105, 120]) == [0, 0, 0]


def test_propose_measured_joint_widens_only_where_no_hinge_clears(bunny_ear):
    """With the hinge search cut to the geometric hinge (n_candidates=1), which folds from 113 degrees,
    the proposal widens the band (0.5) and measures it fold-free over -10 / 120; progress covers both
    halves and the words say the widening."""
    mesh, moving, ref, face, limits, axis = bunny_ear
    seen = []
    bp = propose_measured_joint(
        mesh, moving, ref, face, limits=limits, n_candidates=1, progress=lambda f: seen.append(f) and False
    )
    assert bp.hinge.axis == axis and not bp.hinge.covers
    assert bp.covers and bp.widen == 0.5 and bp.axis == axis and len(bp.widened) == 1
    assert bp.measured.covers(limits)
    assert max(seen) > 0.5 and min(seen) < 0.5
    assert "widened past the reference contour by 0.5" in bp.describe()
    with pytest.raises(ParameterError, match="limits"):
        propose_measured_joint(mesh, moving, ref, face)
