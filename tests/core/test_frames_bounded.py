"""Issue 12: the per-frame checks (check_frames, check_bake) count a crumpled frame's crossings only up to a cap.

A collapsed frame (a 20k copy crumpled: about 1.9 billion candidate pairs) took 70 minutes to count in
full. The reporting checks now stop past ``max(FRAME_CAP, FRAME_CAP_FACTOR x`` the start's count``)`` and
say the count is a lower bound; a frame below the cap is counted exactly, as before.
"""

from __future__ import annotations

import numpy as np

from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import FRAME_CAP, FRAME_CAP_FACTOR, frames_cap, mesh_self_intersections
from simplex_addon.core.metamorphosis import check_frames
from simplex_addon.core.morph_legs import check_bake, check_text
from tests.meshes import converted, sphere


def _crumpled(m, seed=0):
    """The nodes squeezed into a small ball and shaken: every face's fans span most of it."""
    rng = np.random.default_rng(seed)
    return 0.05 * m.points + rng.normal(scale=0.3 * np.ptp(m.points) * 0.05, size=m.points.shape)


def _pushed_cap(m, depth=1.2):
    """The top of the mesh pushed down through its bottom: a few hundred crossings at most."""
    q = m.points.copy()
    z = q[:, 2] - q[:, 2].min()
    top = z > 0.75 * np.ptp(z)
    q[top, 2] -= depth * 0.5 * np.ptp(z)
    return q


def test_a_crumpled_frame_is_a_lower_bound_and_a_clean_or_pushed_one_is_exact():
    m = sphere(2)  # small enough to count the crumpled frame in full, for the comparison
    crumpled, pushed = _crumpled(m, 3), _pushed_cap(m)
    full = mesh_self_intersections(m, crumpled)
    assert full.complete and full.count > 5 * FRAME_CAP
    exact = mesh_self_intersections(m, pushed)
    assert 0 < exact.count < FRAME_CAP
    c0, c1, c2 = check_frames(m, [m.points, pushed, crumpled])
    assert c0 == dict(folds=0, intersections=0, complete=True)
    assert c1 == dict(folds=fold_count(m, pushed), intersections=exact.count, complete=True)
    # the crumpled one: stopped past the cap, and says so; the count is truthful (no more than cross)
    assert not c2["complete"] and FRAME_CAP < c2["intersections"] < full.count
    assert c2["folds"] == fold_count(m, crumpled)  # folds are counted in full (they are cheap)


def test_a_crumpled_real_frame_stops_early_and_the_bake_report_says_at_least():
    m = converted("closed/armadillo_1k.off")
    bad = _crumpled(m, 1)
    cap = frames_cap(m)
    assert cap == FRAME_CAP  # the armadillo's own dual crosses itself nowhere
    part = mesh_self_intersections(m, bad, limit=cap)
    n_fans = int(m.face_sizes[~np.asarray(m.face_is_end)].sum())  # one fan triangle per edge of a face
    # it stopped within the first chunks: a small part of the candidate pairs (all pairs, crumpled) is tested
    assert not part.complete and part.candidates < 0.05 * n_fans * (n_fans - 1) / 2
    (c,) = check_frames(m, [bad])
    assert not c["complete"] and c["intersections"] > FRAME_CAP
    # the bake's check: one leg clean -> crumpled -> clean again
    check = check_bake([(m, np.stack([m.points, bad, m.points]))])
    assert check["states"] == check["checked"] == 3 and check["intersecting_states"] == 1
    assert not check["intersections_complete"] and check["intersections_max"] > FRAME_CAP
    text = check_text(check)
    assert f"at least {check['intersections_max']} triangle pairs" in text and "at most" not in text.split("fold")[-1]
    # a clean leg is exact, and said as before
    pushed = _pushed_cap(m)
    want = mesh_self_intersections(m, pushed)
    assert want.complete and 0 < want.count < FRAME_CAP
    check = check_bake([(m, np.stack([m.points, pushed]))])
    assert check["intersections_complete"] and check["intersections_max"] == want.count
    assert f"at most {want.count} triangle pairs" in check_text(check)


def test_the_cap_follows_the_start():
    m = sphere(3)
    start = _pushed_cap(m)
    n = mesh_self_intersections(m, start).count
    assert n > 0
    assert frames_cap(m, start) == max(FRAME_CAP, FRAME_CAP_FACTOR * n)
    # a start crumpled itself: its own count is bounded too (stopped past FRAME_CAP_FACTOR x FRAME_CAP)
    crumpled = _crumpled(m, 4)
    assert not mesh_self_intersections(m, crumpled, limit=FRAME_CAP_FACTOR * FRAME_CAP).complete
    assert frames_cap(m, crumpled) > FRAME_CAP_FACTOR**2 * FRAME_CAP


def test_the_lazy_listing_finds_the_same_pairs(monkeypatch):
    from simplex_addon.core import intersect

    m = sphere(2)
    monkeypatch.setattr(intersect, "CHUNK", 2_000)  # many chunks, and slices of 256 queries then more
    for x in (_crumpled(m, 5), _pushed_cap(m)):
        eager, lazy = mesh_self_intersections(m, x), mesh_self_intersections(m, x, lazy=True)
        assert eager.complete and lazy.complete and eager.count == lazy.count > 0
        assert eager.candidates == lazy.candidates
        assert {tuple(p) for p in eager.pairs.tolist()} == {tuple(p) for p in lazy.pairs.tolist()}
    # a real mesh, the query_pairs path on both sides
    k = converted("closed/fertility.off")
    q = _pushed_cap(k, 0.6)
    eager, lazy = mesh_self_intersections(k, q), mesh_self_intersections(k, q, lazy=True)
    assert eager.count == lazy.count > 0 and np.array_equal(eager.faces, lazy.faces)
