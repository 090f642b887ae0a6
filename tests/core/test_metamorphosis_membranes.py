"""The first leg's target across a new tunnel: spot -> torus.off's copy with its membranes (issue 12).

The plan's copy was untangled on B, which wound the handle's rims across the tunnel's wall (round the
tube's cross-section, through the outer equator); discs spanning those rims crossed the wall and each
other (``plan.intersections["membrane_points"]``: 161 pairs on a copy with none). The membranes now span
the rims of A's copy without its membranes, untangled on its own (``_spanned_untangled``), which stay at
the tunnel's waist. Saved (numpy 1.26 plan): the old target (``tests/data/spot_torus_leg.npz``) and A's copy
without its membranes as untangled (``tests/data/spot_torus_opened.npz``: 5,754 nodes, its two rims ends;
``at``, each of A's nodes' row in it or -1 for a membrane's), so no plan runs here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simplex_addon.core import SimplexMesh
from simplex_addon.core.fitting import MeshTarget, fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.metamorphosis import _spanned_untangled, _unfold_locally
from tests.conftest import shared_file
from tests.meshes import spot_torus_leg


@pytest.fixture(scope="module")
def case():
    start, old_target = spot_torus_leg()
    d = np.load(Path(__file__).resolve().parents[1] / "data" / "spot_torus_opened.npz")
    loose = SimplexMesh(d["points"].astype(np.float64), d["neighbors"], d["corner_faces"], d["face_is_end"])
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    diag = float(np.linalg.norm(np.ptp(vb, axis=0)))
    state = _unfold_locally(_spanned_untangled(start, loose, d["at"], MeshTarget(vb, tb)))
    return dict(start=start, old=old_target, at=d["at"], target=MeshTarget(vb, tb), diag=diag, state=state)


def test_old_target_crossed_itself(case):
    """The premise: the discs across the untangled copy's rims crossed the wall and each other."""
    assert mesh_self_intersections(case["start"], case["old"]).count > 100


def test_membranes_across_the_waist_do_not_cross(case):
    state = case["state"]
    assert np.array_equal(state.neighbors, case["start"].neighbors)
    assert mesh_self_intersections(state).count == 0
    assert fold_count(state) == 0


def test_membrane_state_stays_on_b(case):
    """Off B only the membranes: > 90 % of the nodes within 0.5 % of B's diagonal, the discs across the tunnel."""
    d = case["target"].closest(case["state"].points)[1]
    on_b = d < 0.005 * case["diag"]
    assert on_b.mean() > 0.9
    assert on_b[case["at"] >= 0].mean() > 0.97
    assert d[case["at"] < 0].max() > 0.05 * case["diag"]  # a disc spans the hole, not the wall
