"""armadillo -> torus.off's first leg's target: the two membranes across the new tunnel (issue 12).

Both membranes' rims lie round the hole's lower wall at nearly one height (centroids 0.023 apart along
the axis, rims of radius 0.83 and 0.14 apart at the median), so the flat harmonic discs across them span
nearly the same disc and cross each other
(``plan.intersections["membrane_points"]``: 32 pairs, all between the two discs). Bowed outward, away
from the gap they enclose (``_membrane_domes``), they do not. Saved (numpy 1.26 plan at 7f248c3,
``tests/data/armadillo_torus_membranes.npz``): the membrane state's structure (1,724 nodes), the copy's
positions for the nodes it keeps and ``membrane``, the 68 nodes T's T1s merge away; no plan runs here.
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import SimplexMesh
from simplex_addon.core.fitting import MeshTarget, fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.metamorphosis import _harmonic_fill, _membrane_domes, _unfold_locally
from tests.conftest import shared_file
from tests.meshes import saved_arrays


@pytest.fixture(scope="module")
def case():
    points, nb, cf, ends, membrane = saved_arrays(
        "armadillo_torus_membranes", "points", "neighbors", "corner_faces", "face_is_end", "membrane"
    )
    mesh = SimplexMesh(points.astype(np.float64), nb, cf, ends)
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    flat = _unfold_locally(
        SimplexMesh(_harmonic_fill(mesh.points, nb, membrane), nb, cf, ends)
    )  # as _legs_on_copy spanned them before
    domed = _unfold_locally(_membrane_domes(mesh, mesh.points, membrane))
    return dict(mesh=mesh, membrane=membrane, flat=flat, domed=domed, target=MeshTarget(vb, tb), vb=vb)


def test_flat_discs_cross_each_other(case):
    """The premise: the flat discs cross, and only each other (every crossing pair has a membrane node)."""
    flat = case["flat"]
    res = mesh_self_intersections(flat)
    assert res.count >= 30
    on_disc = np.zeros(flat.n_faces, dtype=bool)
    on_disc[np.unique(np.asarray(flat.corner_faces)[case["membrane"]])] = True
    assert on_disc[res.faces].all()


def test_domed_discs_do_not_cross(case):
    domed = case["domed"]
    assert np.array_equal(domed.neighbors, case["mesh"].neighbors)
    assert mesh_self_intersections(domed).count == 0
    assert fold_count(domed) == 0


def test_domed_state_stays_on_b(case):
    """> 90 % of the nodes within 0.5 % of B's diagonal (the flat discs' state: 88.5 %; what the fold relaxation
    next to the rims moves off B), the copy's own nodes no fewer than there; the discs span the hole."""
    diag = float(np.linalg.norm(np.ptp(case["vb"], axis=0)))
    d = case["target"].closest(case["domed"].points)[1]
    flat = case["target"].closest(case["flat"].points)[1]
    on_b, kept = d < 0.005 * diag, ~case["membrane"]
    assert on_b.mean() > 0.9
    assert on_b[kept].mean() >= (flat < 0.005 * diag)[kept].mean()
    assert d[case["membrane"]].max() > 0.05 * diag


def test_no_dome_is_the_flat_disc(case):
    """``dome=0`` is the harmonic disc itself: the bump is what parts them."""
    mesh, membrane = case["mesh"], case["membrane"]
    flat = _membrane_domes(mesh, mesh.points, membrane, dome=0.0)
    assert np.allclose(flat.points, _harmonic_fill(mesh.points, mesh.neighbors, membrane))
    assert mesh_self_intersections(_unfold_locally(flat)).count >= 30
