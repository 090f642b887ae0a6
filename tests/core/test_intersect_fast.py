"""Issue 12: the crossing search's faster broad phase finds the same pairs, and a repeated search is remembered.

The broad phase's classes of radius now double from the 10th percentile's (a crowded copy's tiny fans are not
searched at the larger ones' reach), every class pair is listed in C a block at a time, and the boxes are
compared before the spheres. None of that may change which pairs are found: checked against every pair tested
(no broad phase at all) on real meshes, crowded and crossed, eager, lazy and in small blocks. A plan counts the
same surface more than once: the search remembers its last results by a digest of the input.
"""

from __future__ import annotations

import functools
import importlib.util

import numpy as np
import pytest

from simplex_addon.core import intersect, metamorphosis
from simplex_addon.core.convert import to_triangles
from simplex_addon.core.intersect import mesh_self_intersections, triangle_self_intersections
from tests.conftest import REPO
from tests.meshes import converted


def _crowded(m, seed=0):
    """Half the mesh squeezed towards its middle plane and shaken: fans of many sizes, and crossings."""
    rng = np.random.default_rng(seed)
    p = m.points.copy()
    z = p[:, 2] - np.median(p[:, 2])
    half = z > 0
    p[half, 2] = np.median(m.points[:, 2]) + 0.15 * z[half]
    e = np.linalg.norm(p[m.neighbors[:, 0]] - p, axis=1).mean()
    return p + 0.4 * e * rng.standard_normal(p.shape) * half[:, None]


def _fans(m, p):
    v, t = to_triangles(type(m)(p, m.neighbors, m.corner_faces, m.face_is_end), "centroid")
    c = v[t]
    centre = c.mean(axis=1)
    return v, t, c, centre, np.linalg.norm(c - centre[:, None, :], axis=2).max(axis=1)


def _all_pairs_meeting(c, centre, radius, spheres=True):
    """Every pair i < j whose boxes (and spheres) meet, all pairs of a block of 64 rows at once (no broad phase)."""
    lo, hi = c.min(axis=1), c.max(axis=1)
    n = len(c)
    out = []
    for s in range(0, n, 64):
        i = np.arange(s, min(n, s + 64))[:, None]
        ok = ((lo[i] <= hi[None, :]) & (lo[None, :] <= hi[i])).all(axis=2) & (np.arange(n)[None, :] > i)
        if spheres:
            ok &= np.linalg.norm(centre[i] - centre[None, :], axis=2) <= radius[i] + radius[None, :]
        r, k = np.nonzero(ok)
        out.append(np.stack([i[r, 0], k], axis=1))
    return np.concatenate(out)


@functools.cache
def _reference(seed):
    """The armadillo's crowded fans and every crossing pair among them (:func:`_all_crossings`)."""
    m = converted("closed/armadillo_1k.off")
    v, t, *_ = _fans(m, _crowded(m, seed))
    return v, t, _all_crossings(v, t)


def _all_crossings(v, t):
    """Every pair of triangles whose boxes meet and that share no vertex, through the exact test (no broad phase:
    a crossing point lies in both boxes)."""
    corner = v[t]
    p = _all_pairs_meeting(corner, None, None, spheres=False)
    i, j = p[:, 0], p[:, 1]
    keep = ~(t[i][:, :, None] == t[j][:, None, :]).any(axis=(1, 2))
    i, j = i[keep], j[keep]
    hit = np.zeros(len(i), dtype=bool)
    for x, y in ((i, j), (j, i)):
        for k in range(3):
            o = corner[x, k]
            h, _ = intersect._segments_hit(o, corner[x, (k + 1) % 3] - o, corner[y, 0], corner[y, 1], corner[y, 2])
            hit |= h
    return {(int(a), int(b)) for a, b in zip(i[hit], j[hit])}


@pytest.fixture(autouse=True)
def _forget():
    intersect._RESULTS.clear()
    yield
    intersect._RESULTS.clear()


def test_the_broad_phase_gives_exactly_the_pairs_whose_spheres_and_boxes_meet(monkeypatch):
    m = converted("closed/armadillo_1k.off")  # 1,000 nodes: 3,000 fans
    v, t, c, centre, radius = _fans(m, _crowded(m))
    levels = np.ceil(np.log2(radius / np.percentile(radius, intersect.BASE_PERCENTILE))).clip(0)
    assert len(np.unique(levels)) >= 3  # fans of many sizes: several classes, queried against each other
    want = {(int(a), int(b)) for a, b in _all_pairs_meeting(c, centre, radius)}
    lo, hi = c.min(axis=1), c.max(axis=1)
    for lazy in (False, True):
        for at_once in (intersect.PAIRS_AT_ONCE, 500):  # within a class at once, and in blocks
            monkeypatch.setattr(intersect, "PAIRS_AT_ONCE", at_once)
            chunks = list(intersect._candidate_chunks(centre, radius, budget=700, lazy=lazy, boxes=(lo, hi)))
            assert max(len(x) for x in chunks) <= 700
            got = np.concatenate(chunks)
            assert (got[:, 0] < got[:, 1]).all()
            assert len(got) == len(want)  # no pair twice
            assert {(int(a), int(b)) for a, b in got} == want


@pytest.mark.parametrize("base", [intersect.BASE_PERCENTILE, 90])
def test_the_crossings_are_those_of_every_pair_tested(monkeypatch, base):
    v, t, want = _reference(1)
    assert len(want) > 50  # the squeezed half crosses itself
    monkeypatch.setattr(intersect, "BASE_PERCENTILE", base)  # the classes from 90 %: the old broad phase's
    for lazy in (False, True):
        res = triangle_self_intersections(v, t, lazy=lazy)
        assert res.complete and {tuple(p) for p in res.pairs.tolist()} == want
    monkeypatch.setattr(intersect, "PAIRS_AT_ONCE", 1_000)
    monkeypatch.setattr(intersect, "CHUNK", 1_500)
    blocked = triangle_self_intersections(v, t)
    assert {tuple(p) for p in blocked.pairs.tolist()} == want


def test_a_repeated_search_is_remembered_and_a_changed_one_is_not(monkeypatch):
    m = converted("closed/armadillo_1k.off")
    p = _crowded(m, 2)
    runs = []
    search = intersect._search
    monkeypatch.setattr(intersect, "_search", lambda *a: runs.append(a[2]) or search(*a))
    first = mesh_self_intersections(m, p)
    assert first.complete and first.count > 20 and len(runs) == 1
    again = mesh_self_intersections(m, p.copy())  # the same positions, another array
    assert len(runs) == 1 and np.array_equal(again.pairs, first.pairs) and np.array_equal(again.faces, first.faces)
    assert again.candidates == first.candidates and not again.pairs.flags.writeable  # shared: read-only
    # a limit it stays within: the same (complete) result; a limit below its count: searched, and stopped
    within = mesh_self_intersections(m, p, limit=first.count)
    assert len(runs) == 1 and within.complete and np.array_equal(within.pairs, first.pairs)
    part = mesh_self_intersections(m, p, limit=first.count // 4)
    assert len(runs) == 2 and not part.complete and first.count // 4 < part.count <= first.count
    same = mesh_self_intersections(m, p, limit=first.count // 4)
    assert len(runs) == 2 and np.array_equal(same.pairs, part.pairs) and not same.complete
    # one coordinate moved by one unit in the last place: searched again
    q = p.copy()
    q[7, 1] = np.nextafter(q[7, 1], np.inf)
    mesh_self_intersections(m, q)
    assert len(runs) == 3
    # the lazy listing is another search (its pairs come in another order)
    lazy = mesh_self_intersections(m, p, lazy=True)
    assert len(runs) == 4 and lazy.count == first.count


def test_the_plans_bounded_comparison_lists_its_candidates_lazily(monkeypatch):
    m = converted("closed/armadillo_1k.off")
    crossed = type(m)(_crowded(m, 3), m.neighbors, m.corner_faces, m.face_is_end)
    calls = []
    count = intersect.mesh_self_intersections

    def spy(mesh, points=None, limit=None, lazy=False):
        calls.append((limit, lazy))
        return count(mesh, points, limit=limit, lazy=lazy)

    monkeypatch.setattr(intersect, "mesh_self_intersections", spy)
    assert metamorphosis._crosses_more(crossed, m)
    assert not metamorphosis._crosses_more(m, crossed)
    assert calls[1] == (0, True)  # the bound, the armadillo's own 0 crossings: lazily, stopped past it
    assert [lazy for limit, lazy in calls if limit is not None] == [True, True]


def test_the_bench_says_at_least_where_a_frame_stopped_at_its_cap():
    spec = importlib.util.spec_from_file_location("bench_metamorphosis", REPO / "benchmarks" / "bench_metamorphosis.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    exact = [dict(folds=0, intersections=12, complete=True), dict(folds=3, intersections=1_200, complete=True)]
    assert bench.most_crossings(exact) == "1,200"
    capped = [dict(folds=0, intersections=4_000, complete=True), dict(folds=9, intersections=1_001, complete=False)]
    assert bench.most_crossings(capped) == "at least 4,000"  # the stopped frame may cross more than 4,000


def test_each_block_listed_at_once_stays_within_twice_the_budget(monkeypatch):
    """A crumpled sphere's fans: the blocks are sized from a sample, and a block denser than it is counted and made
    smaller before its pairs are listed (no block lists more than twice the budget, lazily or not)."""
    import scipy.spatial

    from tests.meshes import sphere

    m = sphere(2)
    rng = np.random.default_rng(4)
    p = 0.05 * m.points + rng.normal(scale=0.3 * np.ptp(m.points) * 0.05, size=m.points.shape)
    p[: len(p) // 8] *= 0.2  # an eighth of the nodes far denser than the sample of the rest
    v, t, c, centre, radius = _fans(m, p)
    listed = []

    class Spy(scipy.spatial.cKDTree):
        def sparse_distance_matrix(self, other, max_distance, *args, **kwargs):
            out = super().sparse_distance_matrix(other, max_distance, *args, **kwargs)
            listed.append((self.n, len(out)))
            return out

    monkeypatch.setattr(scipy.spatial, "cKDTree", Spy)
    monkeypatch.setattr(intersect, "PAIRS_AT_ONCE", 4_000)  # every class in blocks
    budget = 3_000
    want = {(int(a), int(b)) for a, b in _all_pairs_meeting(c, centre, radius)}
    for lazy in (False, True):
        listed.clear()
        lo, hi = c.min(axis=1), c.max(axis=1)
        got = np.concatenate(
            list(intersect._candidate_chunks(centre, radius, budget=budget, lazy=lazy, boxes=(lo, hi)))
        )
        assert {(int(a), int(b)) for a, b in got} == want and len(got) == len(want)
        assert len(listed) > 10  # in blocks
        assert all(k <= 2 * budget or n == 1 for n, k in listed)
