"""Issue 15, item 3: every baked state of a fit without folded nodes (FoldRelaxer, FitStage.relax_folds,
lift_fit_states(relax_on=...)), and the Gaussian-weighted data centroid (data_weighting)."""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import ParameterError
from simplex_addon.core.fit_evolution import lift_fit_states
from simplex_addon.core.fitting import (
    DataForce,
    FitStage,
    FoldRelaxer,
    PointCloudTarget,
    fit,
    fold_count,
    folded_nodes,
    initial_mesh,
    relax_folds,
)
from simplex_addon.core.solver import SolverParams
from tests.meshes import converted

PARAMS = SolverParams(alpha_tangent=0.3, alpha_normal=0.2, gamma=0.3)


def _crumple(mesh, scale, seed=0, where=None):
    rng = np.random.default_rng(seed)
    p = mesh.points.copy()
    idx = np.arange(mesh.n_nodes) if where is None else where
    edge = np.linalg.norm(p[mesh.neighbors[:, 0]] - p, axis=1).mean()
    p[idx] += rng.normal(scale=scale * edge, size=(len(idx), 3))
    return p


def test_fold_relaxer_unfolds_a_crumpled_patch_of_a_real_mesh_and_leaves_the_rest():
    m = converted("closed/armadillo_1k.off")  # its dual has 2 folded nodes of its own
    # a patch of a few rings round one node, crumpled: folds there only
    patch = np.zeros(m.n_nodes, dtype=bool)
    patch[0] = True
    for _ in range(3):
        patch |= patch[m.neighbors].any(axis=1)
    p = _crumple(m, 0.6, where=np.flatnonzero(patch))
    before = folded_nodes(m, p)
    assert before.sum() > 10
    x, left = FoldRelaxer(m)(p)
    assert left == 0 and fold_count(m, x) == 0
    moved = np.linalg.norm(x - p, axis=1) > 0
    # only nodes near the folds move (the region: the flipped faces grown by at most 16 rings)
    near = before.copy()
    for _ in range(20):
        near |= near[m.neighbors].any(axis=1)
    assert not (moved & ~near).any()
    assert moved.sum() < m.n_nodes
    # nothing folded: the input itself comes back
    same, zero = relax_folds(m, x)
    assert zero == 0 and same is x


def test_fold_relaxer_straightens_swapped_neighbours_on_a_sphere():
    sphere = initial_mesh(None, 4, "sphere", center=(0, 0, 0), radius=1.0)
    p = sphere.points.copy()
    for i in (7, 900, 3000):  # two neighbours swapped: the fans on their edge flip
        j = int(sphere.neighbors[i, 0])
        p[[i, j]] = p[[j, i]]
    assert fold_count(sphere, p) > 0
    x, left = relax_folds(sphere, p)
    assert left == 0 and fold_count(sphere, x) == 0
    # still the sphere: the relaxed nodes stay near it
    assert np.abs(np.linalg.norm(x, axis=1) - 1.0).max() < 0.05


def ellipsoid_points(n=6000, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * [2.0, 1.0, 0.7]


def test_relax_folds_stage_ends_without_folds_and_records_the_relaxed_end():
    pts = ellipsoid_points()
    # a strong, uncapped pull at a fine resolution from a far start: the fit folds on its way
    stages = [
        FitStage(2, steps=30, beta=0.4, range_edges=10.0, params=PARAMS),
        FitStage(4, steps=20, beta=1.0, range_edges=6.0, attraction=0.6, params=PARAMS, relax_folds=True),
    ]
    raw = fit(pts, [stages[0], FitStage(**{**stages[1].__dict__, "relax_folds": False})], record_every=5)
    res = fit(pts, stages, record_every=5)
    assert res.stages[-1]["folds_left"] == 0 and fold_count(res.mesh) == 0
    assert res.stages[0]["folds_left"] is None
    assert fold_count(raw.mesh) > 0, "the test needs a fit that folds without the relaxation"
    assert np.array_equal(res.states[-1][2], res.mesh.points)  # the last recorded state is the relaxed end
    # the relaxation keeps the fit: the nodes stay about as close to the data
    d_raw = PointCloudTarget(pts).closest(raw.mesh.points)[1].mean()
    d = PointCloudTarget(pts).closest(res.mesh.points)[1].mean()
    assert d < 1.5 * d_raw + 1e-3
    # every baked state without folds, on the final structure
    subs = [st.subdivisions for st in stages]
    lifted = lift_fit_states(res.states, subs, res.adapt_maps, [st.transfer for st in stages])
    baked = lift_fit_states(res.states, subs, res.adapt_maps, [st.transfer for st in stages], relax_on=res.mesh)
    assert max(fold_count(res.mesh, p) for p in lifted) > 0
    assert max(fold_count(res.mesh, p) for p in baked) == 0
    with pytest.raises(ParameterError, match="relax_on has"):
        lift_fit_states(res.states, subs, relax_on=initial_mesh(None, 2, "sphere", center=(0, 0, 0), radius=1.0))


def test_gauss_weighted_centroid_matches_brute_force_and_is_checked():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1, 1, size=(3000, 3)) * [1, 1, 0.05]
    tgt = PointCloudTarget(pts)
    q = rng.uniform(-0.5, 0.5, size=(40, 3))
    closest, dist, mean = tgt.closest_and_mean(q, 12, weighting="gauss")
    d_all = np.linalg.norm(pts[None] - q[:, None], axis=2)
    order = np.argsort(d_all, axis=1)[:, :12]
    dk = np.take_along_axis(d_all, order, axis=1)
    w = np.exp(-((dk / dk[:, 6:7]) ** 2))
    want = (pts[order] * w[..., None]).sum(axis=1) / w.sum(axis=1)[:, None]
    assert np.allclose(mean, want) and np.allclose(closest, pts[order[:, 0]]) and np.allclose(dist, dk[:, 0])
    # the nearest points count most: the weighted centroid is nearer the closest point than the plain one
    plain = tgt.closest_and_mean(q, 12)[2]
    assert (np.linalg.norm(mean - closest, axis=1) < np.linalg.norm(plain - closest, axis=1)).mean() > 0.8
    with pytest.raises(ParameterError, match="data_weighting"):
        DataForce(tgt, data_k=8, data_weighting="median")
