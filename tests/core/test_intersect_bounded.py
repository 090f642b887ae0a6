"""Issue 12: the self-intersection search stays within its memory on a crumpled copy, and can stop early.

A crumpled copy (bob -> eight.off's refined fit) handed the broad phase 198 million candidate pairs at
once: 2.95 GiB for the pair array alone, and the process grew to 19.5 GB before the kernel killed it.
The candidates now come in chunks of at most ``CHUNK``, and a caller that only compares counts can stop
past a limit.
"""

from __future__ import annotations

import numpy as np

from simplex_addon.core import intersect
from simplex_addon.core.convert import to_triangles
from simplex_addon.core.intersect import mesh_self_intersections, triangle_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from tests.conftest import shared_file
from tests.meshes import sphere


def _brute_pairs(centre, radius):
    i, j = np.triu_indices(len(centre), 1)
    d = np.linalg.norm(centre[i] - centre[j], axis=1)
    keep = d <= radius[i] + radius[j]
    return {(int(a), int(b)) for a, b in zip(i[keep], j[keep])}


def _crumpled(m, seed=0):
    """The mesh's nodes squeezed into a small ball and shaken: every face's fans span most of it."""
    rng = np.random.default_rng(seed)
    return 0.05 * m.points + rng.normal(scale=0.3 * np.ptp(m.points) * 0.05, size=m.points.shape)


def test_candidate_chunks_are_bounded_and_give_every_pair_once(monkeypatch):
    m = sphere(2)  # 320 nodes, 960 fan triangles
    v, t = to_triangles(type(m)(_crumpled(m), m.neighbors, m.corner_faces, m.face_is_end), "centroid")
    c = v[t]
    centre = c.mean(axis=1)
    radius = np.linalg.norm(c - centre[:, None, :], axis=2).max(axis=1)
    want = _brute_pairs(centre, radius)
    assert len(want) > 100_000  # most of the 460k pairs: a crumpled surface
    budget = 5_000
    monkeypatch.setattr(intersect, "PAIRS_AT_ONCE", budget)  # the first class in blocks too
    chunks = list(intersect._candidate_chunks(centre, radius, budget=budget))
    # the first class's pairs are listed by query_pairs only when known to be few (PAIRS_AT_ONCE); the rest
    # a block of queries at a time, each block at most the budget (or one query's own list)
    per_query = int(np.bincount(np.concatenate([x.ravel() for x in chunks])).max())
    assert max(len(x) for x in chunks) <= max(budget, per_query)
    got = np.concatenate(chunks)
    assert (got[:, 0] < got[:, 1]).all()
    assert len(got) == len(want)  # no pair twice
    assert {(int(a), int(b)) for a, b in got} == want


def test_the_first_class_is_listed_in_blocks_past_pairs_at_once(monkeypatch):
    m = sphere(2)
    v, t = to_triangles(type(m)(_crumpled(m, 1), m.neighbors, m.corner_faces, m.face_is_end), "centroid")
    whole = triangle_self_intersections(v, t)
    monkeypatch.setattr(intersect, "PAIRS_AT_ONCE", 1_000)
    monkeypatch.setattr(intersect, "CHUNK", 2_000)
    blocked = triangle_self_intersections(v, t)
    assert whole.count > 1_000 and blocked.complete and whole.complete
    assert blocked.count == whole.count and blocked.candidates == whole.candidates
    assert {tuple(p) for p in blocked.pairs.tolist()} == {tuple(p) for p in whole.pairs.tolist()}


def test_a_limit_stops_the_search_past_it_and_says_so():
    m = sphere(2)
    p = _crumpled(m, 2)
    full = mesh_self_intersections(m, p)
    assert full.complete and full.count > 5_000
    part = mesh_self_intersections(m, p, limit=100)
    assert not part.complete
    assert 100 < part.count < full.count
    assert part.candidates < full.candidates  # it stopped: fewer pairs were tested
    # a limit above the count changes nothing
    same = mesh_self_intersections(m, p, limit=full.count)
    assert same.complete and same.count == full.count


def test_a_real_target_still_has_no_crossing_and_a_pushed_cap_the_same_pairs():
    v, f = load_triangle_mesh(shared_file("closed/kitten.nf20k.off"))
    res = triangle_self_intersections(v, f)
    assert res.count == 0 and res.complete
    m = sphere(3)
    q = m.points.copy()
    r = np.linalg.norm(q, axis=1).max()
    q[q[:, 2] > 0.5 * r, 2] -= 1.2 * r
    a = mesh_self_intersections(m, q)
    b = mesh_self_intersections(m, q, limit=10 * a.count)
    assert a.count > 0 and a.count == b.count and np.array_equal(a.faces, b.faces)
