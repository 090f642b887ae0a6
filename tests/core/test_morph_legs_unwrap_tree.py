"""Issue 12 item 3: a leg's stars are not turned opposite ways where their rotations are alike (a seam).

``tests/data/spot_torus_leg.npz`` is spot -> torus.off's first leg as ``plan_morph`` hands it to ``morph_legs``
(5,856 nodes: A, and its target, the genus-0 copy of torus.off; points saved as float32). Every star's rotation
from A to B comes as a vector of angle at most pi, and ``shape_memory.unwrap_rotations`` puts each on the branch
``w + 2 pi k w / |w|`` nearest its neighbours', breadth first from the least turned star. On this leg the fronts
meet on branches a whole turn apart: 70 neighbour pairs whose rotations are within 1 rad of each other (138 of
their 140 ends) have vectors more than pi apart (2 pi, e.g. 4.3 rad one way against 1.95 rad the other), so
half-way they are turned half a turn against each other, and the leg folds there (61 folded nodes at t 0.52,
48 steps; every one of them on such a pair or next to one). ``GradedPath`` now carries the branches along the
minimum spanning tree of the neighbours weighted by how far apart their rotations are
(``morph_legs.unwrap_along_tree``) where that leaves fewer seams: 34 here.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from simplex_addon.core import morph_legs
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.shape_memory import _seams, unwrap_rotations
from tests.meshes import spot_torus_leg


@pytest.fixture(scope="module")
def leg():
    return spot_torus_leg()


@pytest.fixture(scope="module")
def path(leg):
    mesh, goal = leg
    return morph_legs.GradedPath(mesh.neighbors, mesh.points, goal)


def test_the_tree_leaves_fewer_seams_and_the_same_rotations(leg, path):
    mesh, _ = leg
    nb = np.asarray(mesh.neighbors)
    w = path._rotvec
    principal = Rotation.from_rotvec(w).as_rotvec()
    breadth_first = unwrap_rotations(principal, nb)
    assert _seams(breadth_first, nb) >= 60  # the fronts met a whole turn apart (70 pairs)
    assert _seams(w, nb) <= 40  # (34)
    # the same rotations: only the branches differ
    assert (Rotation.from_rotvec(w).inv() * Rotation.from_rotvec(breadth_first)).magnitude().max() < 1e-9
    assert np.allclose(morph_legs.unwrap_along_tree(principal, nb), w, rtol=0, atol=1e-9)


def test_no_seam_no_change():
    """A field the breadth-first branches leave without a seam keeps them, to the bit."""
    from tests.meshes import sphere

    m = sphere(3)
    p = m.points.copy()
    p[:, 2] *= 2.5
    a = 2.5 * np.pi * (p[:, 2] - p[:, 2].min()) / np.ptp(p[:, 2])  # past a half turn about z, bottom to top
    q = p.copy()
    q[:, 0] = np.cos(a) * p[:, 0] - np.sin(a) * p[:, 1]
    q[:, 1] = np.sin(a) * p[:, 0] + np.cos(a) * p[:, 1]
    graded = morph_legs.GradedPath(m.neighbors, p, q)
    nb = np.asarray(m.neighbors)
    assert np.linalg.norm(graded._rotvec, axis=1).max() > np.pi  # unwrapped past pi
    assert _seams(graded._rotvec, nb) == 0
    from simplex_addon.core.shape_memory import MorphPath

    assert np.array_equal(graded._rotvec, MorphPath(m.neighbors, p, q)._rotvec)


def test_the_leg_folds_less(leg, path):
    """The leg on its own (no smoothed turns), 10 times over t 0.3-0.75: at most 58 folded nodes with the
    breadth-first branches, 28 along the tree."""
    mesh, goal = leg
    worst = max(
        fold_count(mesh, np.asarray(path.shape(t), dtype=np.float32).astype(np.float64))
        for t in np.linspace(0.3, 0.75, 10)
    )
    assert worst <= 40, worst


def _folded_at(mesh, node):
    """A's points with ``node`` moved past one of its neighbours (twice its edge on), folding the faces there."""
    from simplex_addon.core.fitting import folded_nodes

    p = np.array(mesh.points, dtype=np.float64)
    j = int(np.asarray(mesh.neighbors)[node, 0])
    p[node] += 2.0 * (p[j] - p[node])
    assert folded_nodes(mesh, p).any()
    return p


def test_smoothing_out_of_reach(leg, path):
    """A leg whose only faults are folds far from every unevenly turning star is not morphed again with smoothed
    turns (bunny -> torus.off's second leg: 2 folded nodes 11-12 rings away); one folded next to one is."""
    mesh, goal = leg
    nb = np.asarray(mesh.neighbors)
    rough = np.flatnonzero(path.rough())
    assert len(rough)
    reach = morph_legs.SMOOTH_TURNS_RINGS + morph_legs.SMOOTH_TURNS_REACH
    rings = morph_legs._ring_distance(nb, rough, mesh.n_nodes, 30)
    far, near = int(np.argmax(rings)), int(rough[0])
    assert rings[far] > reach + 2
    for node, out in ((far, True), (near, False)):
        states = np.stack([mesh.points, _folded_at(mesh, node), goal])
        assert morph_legs._out_of_reach(mesh, states, path) is out
