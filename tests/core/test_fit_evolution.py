"""Recording a fit's evolution and lifting every state to the final resolution."""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import ParameterError
from simplex_addon.core.fit_evolution import StateLifter, lift_fit_states
from simplex_addon.core.fitting import FitStage, fit, initial_mesh, transfer_to_finer
from simplex_addon.core.solver import SolverParams


def ellipsoid_points(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * [2.0, 1.0, 0.7]


def test_lifter_matches_transfer_to_finer():
    pts = ellipsoid_points()
    coarse = initial_mesh(pts, subdivisions=2)
    coarse.points[:] += 0.01 * np.random.default_rng(1).standard_normal(coarse.points.shape)
    want = transfer_to_finer(coarse, 2, 4).points
    got = StateLifter(2, 4).lift(coarse.points)
    assert np.abs(got - want).max() < 1e-6 * np.ptp(want)


def test_lifter_at_the_same_resolution_is_the_identity():
    p = np.random.default_rng(2).standard_normal((320, 3))
    assert np.array_equal(StateLifter(2, 2).lift(p), p)


def test_fit_records_states_that_lift_to_one_resolution():
    params = SolverParams(alpha_tangent=0.3, alpha_normal=0.2, gamma=0.3)
    stages = [
        FitStage(1, steps=20, beta=0.3, range_edges=10.0, params=params),
        FitStage(2, steps=10, beta=0.4, range_edges=4.0, params=params),
    ]
    res = fit(ellipsoid_points(), stages, record_every=5)
    # stage starts, every 5 steps, and each stage's end
    assert [(s, k) for s, k, _ in res.states] == [(0, 0), (0, 5), (0, 10), (0, 15), (0, 20), (1, 0), (1, 5), (1, 10)]
    lifted = lift_fit_states(res.states, [1, 2])
    assert lifted.shape == (8, 320, 3)
    assert np.allclose(lifted[-1], res.mesh.points)  # the last state is the result
    # the lifted end of stage 0 is where stage 1 started (the same transfer)
    assert np.abs(lifted[4] - lifted[5]).max() < 1e-6 * np.ptp(lifted[5])


def test_bad_records():
    with pytest.raises(ParameterError, match="no recorded states"):
        lift_fit_states([], [1])
    with pytest.raises(ParameterError, match="has 7 nodes; subdivision 1 has 80"):
        lift_fit_states([(0, 0, np.zeros((7, 3)))], [1])
    with pytest.raises(ParameterError, match="record_every must be >= 0"):
        fit(ellipsoid_points(), [FitStage(1, steps=1)], record_every=-1)


def test_every_baked_state_of_a_refined_fit_is_fold_free():
    """Three T5 refinements after an icosphere stage: every state lifted to the final structure has no fold.

    Lifted with the T5 nodes at their chord midpoints (the linear part of the maps), the
    icosphere stage's states fold (small faces beside refined ones turn over inside the
    curved surface); lifted as the fit refines (:class:`~.fitting.RefinementMap`), none does.
    """
    from simplex_addon.core.fitting import fold_count

    params = SolverParams(alpha_tangent=0.3, alpha_normal=0.2, gamma=0.3)
    stages = [FitStage(2, steps=60, beta=0.4, range_edges=10.0, params=params)] + [
        FitStage(2, steps=20, beta=0.5, range_edges=4.0, params=params, adapt_nodes=n) for n in (800, 1600, 3000)
    ]
    res = fit(ellipsoid_points(6000), stages, record_every=10)
    assert res.mesh.n_nodes > 2000
    lifted = lift_fit_states(res.states, [2] * 4, res.adapt_maps)
    folds = [fold_count(res.mesh, q) for q in lifted]
    assert len(folds) == 16 and folds == [0] * 16
    # each stage's own states are fold-free too
    sphere = initial_mesh(None, 2, "sphere", center=(0, 0, 0), radius=1.0)
    assert all(fold_count(res.stage_meshes[s] if s else sphere, p) == 0 for s, _, p in res.states)

    def chords(p, s):
        for j in sorted(res.adapt_maps):
            if j > s:
                p = res.adapt_maps[j].linear @ p
        return p

    assert min(fold_count(res.mesh, chords(p, s)) for s, _, p in res.states if s == 0) > 10
