"""FoldRelaxer(mesh, fixed=...): fixed nodes (a solve's nailed ones) never move; the folds round them go."""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import ParameterError
from simplex_addon.core.fitting import FoldRelaxer, fold_count, folded_nodes
from tests.meshes import converted


def test_fixed_nodes_stay_where_they_are_and_the_patch_round_them_unfolds():
    m = converted("closed/armadillo_1k.off")
    patch = np.zeros(m.n_nodes, dtype=bool)
    patch[0] = True
    for _ in range(3):
        patch |= patch[m.neighbors].any(axis=1)
    rng = np.random.default_rng(0)
    p = m.points.copy()
    edge = np.linalg.norm(p[m.neighbors[:, 0]] - p, axis=1).mean()
    idx = np.flatnonzero(patch)
    p[idx] += rng.normal(scale=0.6 * edge, size=(len(idx), 3))
    folded = folded_nodes(m, p)
    assert folded.sum() > 10
    # a few of the folded nodes are nailed: with them fixed the relaxer must leave them exactly
    fixed = np.zeros(m.n_nodes, dtype=bool)
    fixed[np.flatnonzero(folded)[::4]] = True
    free, _ = FoldRelaxer(m)(p)
    assert (free[fixed] != p[fixed]).any()  # without the mask they move (so the check below can fail)
    x, left = FoldRelaxer(m, fixed=fixed)(p)
    np.testing.assert_array_equal(x[fixed], p[fixed])
    assert left == fold_count(m, x)
    assert left == 0  # 13 folded, 4 of them fixed: the free nodes round them take the folds out


def test_fixed_of_the_wrong_shape_is_refused():
    m = converted("closed/armadillo_1k.off")
    with pytest.raises(ParameterError, match=rf"fixed must have shape \({m.n_nodes},\); got \(3,\)"):
        FoldRelaxer(m, fixed=np.zeros(3, dtype=bool))
