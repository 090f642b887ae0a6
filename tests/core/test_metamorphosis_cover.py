"""The metamorphosis copy covers B once (issue 12): the start of a genus-0 copy, and which copy the plan keeps.

A's relaxed blob keeps A's limbs (spot's fills 0.63 of its convex hull), and the probe (the first fit
stage, no attraction) drags them over the nearest part of B: spot -> bob's probe covered bob 1.24 times
and the plan's copy 2.42 times (``core.untangle.target_cover``), a multiple cover no repair of positions
undoes. A genus-0 copy started from A's evened spherical embedding (``_sphere_start``) lies round B once,
and the plan ranks a copy that wraps B below any copy that covers it once (``_badness``).
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from simplex_addon.core.fitting import MeshTarget, fit, fold_count
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.mesh import SimplexMesh
from simplex_addon.core.metamorphosis import (
    PROBE_STEPS,
    TURNED_COVER,
    WRAP_COVER,
    _badness,
    _better,
    _covers_more,
    _enclosing_blob,
    _face_fans,
    _sphere_start,
    _stages,
    _variants_for,
)
from simplex_addon.core.untangle import target_cover
from tests.conftest import shared_file
from tests.meshes import converted


def _probe(mesh: SimplexMesh, points: np.ndarray, target: MeshTarget) -> SimplexMesh:
    """The plan's probe from ``points``: the first fit stage, no attraction, PROBE_STEPS steps."""
    copy = SimplexMesh(points, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    stage = replace(_stages(mesh.n_nodes, mesh.n_nodes)[0], steps=PROBE_STEPS, attraction=0.0)
    return fit(target, [stage], mesh=copy).mesh


def test_spot_from_its_evened_sphere_covers_bob_once_where_its_blob_wraps_it():
    a = converted("closed/spot_triangulated.obj")
    vb, tb = load_triangle_mesh(shared_file("closed/bob_tri.obj"))
    target = MeshTarget(vb, tb)
    blob = target_cover(_probe(a, _enclosing_blob(a, vb), target), target)
    sphere = target_cover(_probe(a, _sphere_start(a, vb), target), target)
    assert blob[0] > 1.15  # the blob's limbs piled over bob (1.24 measured)
    assert sphere[0] == pytest.approx(1.0, abs=0.05) and sphere[1] < 1.1  # one sheet round bob (0.99 / 1.03)


def test_the_evened_sphere_start_is_one_sheet_round_its_centre():
    """No face of spot's sphere start faces its centre: every ray from it meets the start once."""
    a = converted("closed/spot_triangulated.obj")
    vb, _ = load_triangle_mesh(shared_file("closed/bob_tri.obj"))
    x = _sphere_start(a, vb)
    assert fold_count(a, x) == 0
    cen, vec, *_ = _face_fans(a, x)
    assert (np.einsum("ij,ij->i", cen - x.mean(axis=0), vec) > 0).all()
    # and it is even: the limbs' nodes are not crowded as on the harmonic embedding (5th percentile 8e-5)
    share = np.linalg.norm(vec, axis=1)
    assert np.percentile(share / share.mean(), 5) > 0.05


def _plan(cover, crossings, folds=0, mean=0.001):
    acc = dict(mean_to_target=mean, mean_from_target=mean, p95_to_target=3 * mean, p95_from_target=3 * mean)
    return SimpleNamespace(
        accuracy=acc,
        intersections={"copy": crossings, "target": 0},
        folds=folds,
        start=SimpleNamespace(n_nodes=5000),
        cover=(cover, cover),
    )


def test_a_copy_wrapping_the_target_ranks_below_one_covering_it_once():
    wrapped = _plan(2.42, 16220, folds=65)  # spot -> bob's blob copy, within the accuracy
    once = _plan(0.99, 6660, folds=166)  # the same pair from the evened sphere
    assert _badness(wrapped)[0] == 1 and _badness(once)[0] == 0
    assert _better(once, wrapped) and not _better(wrapped, once)
    assert _badness(_plan(WRAP_COVER - 0.01, 0))[:4] == (0, 0, 0, 0)  # clean: no other start is tried
    unmeasured = _plan(1.0, 0)
    unmeasured.cover = ()  # no cover measured: not taken for a wrap
    assert _badness(unmeasured)[0] == 0


def test_a_copy_turned_over_on_the_target_counts_as_wrapping_it():
    turned = _plan(0.21, 30499, folds=379)
    turned.cover = (0.21, 1.12)  # blub -> bob's copy: half of it facing against bob's normal
    assert _badness(turned)[0] == 1
    once = _plan(0.99, 2272, folds=130)
    assert _better(once, turned) and not _better(turned, once)
    sheet = _plan(0.81, 2478, folds=219)
    sheet.cover = (0.81, 0.97)  # torus.off -> fertility's copy: a few turned sheets, not turned over
    assert _badness(sheet)[0] == 0 and TURNED_COVER * 0.97 < 0.81


def test_the_evened_sphere_is_tried_where_the_copy_is_of_genus_0():
    names = lambda g_a, g_b: [v["start"] for v in _variants_for(g_a, g_b)]  # noqa: E731
    assert names(0, 1) == ["blob", "sphere"] and names(0, 0) == ["blob", "sphere"]
    assert names(2, 0) == ["blob", "sphere"]  # all of A's handles cut: genus 0 before the fit
    assert "sphere" not in names(1, 1) and "sphere" not in names(1, 2)  # the cut start is evened already


def test_a_refit_that_piles_the_copy_over_the_target_counts_as_covering_more():
    """torus.off's dual laid twice round its axis covers it 2 times: more than the dual itself (0.96)."""
    mesh = converted("closed/torus.off")
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    target = MeshTarget(vb, tb)
    x, y, z = mesh.points.T
    theta, rho = np.arctan2(y, x), np.hypot(x, y) - 1.0
    p = np.stack([(1.0 + rho) * np.cos(2 * theta), (1.0 + rho) * np.sin(2 * theta), z], axis=1)
    wrapped = SimplexMesh(target.closest(p)[0], mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    assert _covers_more(wrapped, mesh, target) and not _covers_more(mesh, wrapped, target)
    assert not _covers_more(mesh, mesh, target)
