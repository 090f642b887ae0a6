"""Issue 12 item 3: the direct morph (``core.morph`` on ``MorphPath``) carries its stars' rotation vectors along
the tree where the breadth-first branches leave seams, as the legs do (``GradedPath``, 2141765).

``tests/data/spot_torus_leg.npz`` is spot -> torus.off's first leg (5,856 nodes, A and its target; see
``test_morph_legs_unwrap_tree.py``). On the plain path ``unwrap_rotations``' breadth-first fronts meet a whole turn
apart on 70 neighbour pairs whose rotations are alike, and ``core.morph`` of the leg folds 99 nodes (648 crossing
pairs) at its worst frame (60 steps, a key every 5, float32 as baked); with the branches along the minimum spanning
tree of the neighbours' rotation distances (34 seams) 43 / 275. At the test's 20 steps (a key every 2): 95 -> 38
folded nodes at the worst state.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from simplex_addon.core import morph, shape_memory
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.shape_memory import _seams
from tests.meshes import spot_torus_leg


@pytest.fixture(scope="module")
def leg():
    return spot_torus_leg()


def test_the_direct_path_takes_the_tree_where_it_leaves_fewer_seams(leg):
    mesh, goal = leg
    nb = np.asarray(mesh.neighbors)
    w = shape_memory.MorphPath(mesh.neighbors, mesh.points, goal)._rotvec
    breadth_first = shape_memory.unwrap_rotations(Rotation.from_rotvec(w).as_rotvec(), nb)
    assert _seams(breadth_first, nb) >= 60  # (70)
    assert _seams(w, nb) <= 40  # (34)
    # the same rotations: only the branches differ
    assert (Rotation.from_rotvec(w).inv() * Rotation.from_rotvec(breadth_first)).magnitude().max() < 1e-9


def test_the_direct_morph_of_a_leg_with_seams_folds_less(leg):
    mesh, goal = leg
    res = morph(mesh, goal, steps=20, record_every=2)
    assert res.distance < 1e-12
    folds = max(fold_count(mesh, np.asarray(x, dtype=np.float32).astype(np.float64)) for x in res.states)
    assert folds <= 60  # 38 (95 with the breadth-first branches)
