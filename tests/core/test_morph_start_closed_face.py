"""sphere -> face.obj's first leg's start (core.morph_start, issue 12): T's new nodes laid out on A with no fold left.

tests/data/sphere_face_closed_start.npz is the closed plan's start as ``place_new_nodes`` received it (A, the
icosphere of subdivision 3's dual, with the closed T(A -> capped face) replayed on it: 5,126 nodes, 3,846 of them
T's; planned at 346e052 with numpy 1.26 by benchmarks/bench_metamorphosis.py --only sphere:face). The relaxation
alone left 46 folded nodes there (46 of the 48 bad nodes it left were good on the replay), which the first leg's
frames carried (46..47..0 folds over the leg).
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import SimplexMesh, to_triangles
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.metamorphosis import surface_distances
from simplex_addon.core.morph_start import place_new_nodes
from tests.meshes import saved_arrays, sphere


@pytest.fixture(scope="module")
def placed():
    keys = ("points", "neighbors", "corner_faces", "face_is_end", "new")
    p, nb, cf, fe, new = saved_arrays("sphere_face_closed_start", *keys)
    start = SimplexMesh(p, nb, cf, fe)
    a = sphere(3)
    out, report = place_new_nodes(a, start, new)
    return a, start, new, out, report


def test_the_replay_is_the_one_saved(placed):
    _, start, _, _, report = placed
    assert report["before"] == (224, 16, 66)  # folded nodes, faces turned against A, crossing pairs
    assert fold_count(start) == 224


def test_the_first_legs_start_has_no_fold_and_no_crossing_even_as_baked(placed):
    _, _, _, out, report = placed
    assert report["taken"] and report["after"] == (0, 0, 0)
    assert fold_count(out) == 0 and mesh_self_intersections(out).count == 0
    baked = out.points.astype(np.float32).astype(np.float64)  # as Blender keeps the frame
    assert fold_count(out, baked) == 0 and mesh_self_intersections(out, baked).count == 0


def test_a_s_own_nodes_stay_and_the_new_ones_lie_on_a(placed):
    a, start, new, out, _ = placed
    np.testing.assert_array_equal(out.points[~new], start.points[~new])
    v, t = to_triangles(out)
    va, ta = to_triangles(a)
    assert surface_distances(v, t, va, ta)["mean_to_target"] < 0.001
