"""Issue 12 (5 minutes at 20k nodes): the legs' checks are not counted twice, nor where they cannot change the choice.

``morph_legs`` chooses between legs by their worst baked state (``_worse``: folded nodes, then crossings of a
dozen picks). A leg that folds more is worse whatever its crossings, so those are not counted; a leg no worse than
its own two ends cannot be beaten by another between the same ends (``_unbeatable``: the even fit is not morphed);
and the picks counted while choosing are remembered for the bake's check (``check_bake``), not searched again.
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import intersect, morph_legs
from simplex_addon.core.fitting import fold_count
from tests.meshes import converted


@pytest.fixture(scope="module")
def eight():
    return converted("closed/eight.off")


def _dented(mesh, node, depth):
    """``mesh``'s points with ``node`` pushed along its inward normal by ``depth`` of the size (folds there)."""
    p = np.array(mesh.points, dtype=np.float64)
    out = p[node] - p.mean(axis=0)
    p[node] -= depth * float(np.ptp(p, axis=0).max()) * out / np.linalg.norm(out)
    return p


def _states(mesh, k, fold_at=()):
    """``k`` states of a small rigid motion of ``mesh`` (distinct positions), a deep dent at the indices ``fold_at``."""
    p = np.asarray(mesh.points, dtype=np.float64)
    out = []
    for i in range(k):
        x = p + 1e-3 * i * np.array([1.0, 0.5, 0.25])
        if i in fold_at:
            x = _dented(mesh, 0, 0.3) + 1e-3 * i * np.array([1.0, 0.5, 0.25])
        out.append(x)
    return np.stack(out)


@pytest.fixture
def searches(monkeypatch):
    """Every crossing search run (not answered from memory), counted."""
    calls = []
    real = intersect._search

    def counted(*args, **kw):
        calls.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(intersect, "_search", counted)
    intersect._RESULTS.clear()
    yield calls
    intersect._RESULTS.clear()


def test_a_leg_that_folds_more_is_worse_without_counting_crossings(eight, searches):
    folded = _states(eight, 6, fold_at=(3,))
    clean = _states(eight, 6)
    assert fold_count(eight, folded[3]) > 0 and fold_count(eight, clean[3]) == 0
    counts = morph_legs._Counts()
    assert morph_legs._worse(eight, folded, clean, counts)
    assert not searches  # decided by the folds alone (before: the cap and both legs' crossings were counted)
    assert not morph_legs._worse(eight, clean, folded, counts)  # the other way the crossings decide


def test_a_leg_no_worse_than_its_ends_cannot_be_beaten(eight):
    counts = morph_legs._Counts()
    assert morph_legs._unbeatable(eight, _states(eight, 7, fold_at=(6,)), counts)  # folds at its end only
    assert morph_legs._unbeatable(eight, _states(eight, 7), counts)
    assert not morph_legs._unbeatable(eight, _states(eight, 7, fold_at=(3,)), counts)  # folds between: maybe


def test_the_bake_check_does_not_search_again_what_choosing_the_leg_counted(eight, searches):
    states = _states(eight, 20)
    counts = morph_legs._Counts()
    assert morph_legs._clean(eight, states, counts)
    picked = len(searches)
    assert picked >= morph_legs.IRIS_CHECKS
    searches.clear()
    check = morph_legs.check_bake([(eight, states)])
    assert check["folds_max"] == 0 and check["intersections_max"] == 0 and check["checked"] == len(states)
    # only the states not picked (the start's cap too is answered from memory; before: 8 searches remembered)
    assert len(searches) == len(states) - picked
