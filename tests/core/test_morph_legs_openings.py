"""Issue 12 item 3: the openings' notes, their Tutte chart, and a leg's counts found once.

``morph_legs`` said an opening showed at once only where no opening at all opened from a small hole
(sphere -> eight.hole: its end opened so, its two tunnels at once, and no note said so): now each one
not opened gradually has its note (``opening_notes``). ``opening_start`` charted a membrane only in polar
coordinates about its rim's centroid; each (hole, rings) is now also tried in Tutte's layout of the disc
(``charts``). And ``_clean`` / ``_worse`` counted the same leg's folds and crossings again at every
comparison; a ``_Counts`` keeps them for one ``morph_legs`` run, with the same answers.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from simplex_addon.core import intersect, morph_legs, plan_morph
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from tests.conftest import shared_file
from tests.meshes import sphere


def test_each_opening_not_opened_from_a_small_hole_has_its_note():
    events = [
        {"kind": "handle removed", "step": 2, "when": "frame 0"},
        {"kind": "handle added", "step": 18, "when": "between the legs"},
        {"kind": "handle added", "step": 37, "when": "between the legs"},
        {"kind": "end opened", "step": 131, "when": "between the legs"},
    ]
    plan = SimpleNamespace(events=events, legs=[None, None])
    notes = morph_legs.opening_notes(plan, [dict(event=3, leg=1), dict(event=0, leg=0)])
    # before: no note at all (one was given only where no opening opened from a hole)
    assert len(notes) == 2 and "tunnel (T step 18)" in notes[0] and "tunnel (T step 37)" in notes[1]
    assert all("opens at once" in n for n in notes)
    assert morph_legs.opening_notes(plan, [dict(event=e, leg=1) for e in (1, 2, 3)]) == []
    assert (
        len(morph_legs.opening_notes(plan, [])) == 3 and "new end (T step 131)" in morph_legs.opening_notes(plan, [])[2]
    )


def test_a_legs_counts_are_found_once_and_compare_as_counted_afresh(monkeypatch):
    m = sphere(3)
    rng = np.random.default_rng(2)
    size = float(np.ptp(m.points))
    legs = [
        np.stack([m.points + rng.normal(scale=s * size, size=m.points.shape) for _ in range(6)])
        for s in (0, 0.004, 0.02)
    ]
    legs[0] = np.stack([m.points] * 6)
    calls = [0]
    real = intersect.mesh_self_intersections

    def counted(*a, **k):
        calls[0] += 1
        return real(*a, **k)

    monkeypatch.setattr(intersect, "mesh_self_intersections", counted)

    def run(counts):  # the comparisons morph_legs makes of one leg: clean?, then against two others, twice each
        res, even, other = legs[2], legs[1], legs[0]
        return [
            morph_legs._clean(m, res, counts),
            morph_legs._worse(m, res, even, counts),
            morph_legs._worse(m, even, res, counts),
            morph_legs._worse(m, other, res, counts),
            morph_legs._worse(m, res, other, counts),
            morph_legs._worse(m, res, res, counts),
            morph_legs._clean(m, other, counts),
        ]

    afresh = run(None)
    n_afresh, calls[0] = calls[0], 0
    once = run(morph_legs._Counts())  # before: no _Counts
    assert once == afresh and afresh[3] is False and afresh[4] is True and afresh[6] is True
    assert calls[0] < n_afresh / 2  # each leg's first-state cap and crossings counted once, not at every comparison


@pytest.fixture(scope="module")
def sphere_to_torus():
    v, f = load_triangle_mesh(shared_file("closed/torus.off"))
    return plan_morph(sphere(3), v, f, nodes=2000)


def test_an_opening_charted_by_tuttes_layout_opens_from_a_hole_without_folding(sphere_to_torus):
    plan = sphere_to_torus
    second = plan.legs[1][0]
    got = morph_legs.opening_start(plan, charts=("tutte",))  # before: no charts (polar coordinates only)
    assert got is not None
    small, rims = got
    assert len(rims) == 2
    assert fold_count(second, small) <= fold_count(second, second.points)
    assert mesh_self_intersections(second, small).count <= mesh_self_intersections(second, second.points).count
    for _, rim, hole in rims:  # each rim a small ring on its membrane
        c = small[rim].mean(axis=0)
        r0 = second.points[rim] - second.points[rim].mean(axis=0)
        assert np.linalg.norm(small[rim] - c, axis=1).mean() < 0.6 * np.linalg.norm(r0, axis=1).mean()
        assert hole in [morph_legs.IRIS_HOLE] + [h for h, _ in morph_legs.IRIS_OPENINGS]
    # the default tries polar coordinates first: where they open the tunnel, it is as before
    polar = morph_legs.opening_start(plan, charts=("polar",))
    default = morph_legs.opening_start(plan)
    assert polar is not None and np.array_equal(polar[0], default[0])


def test_a_tunnels_two_rims_are_drawn_in_together_as_one_ring(sphere_to_torus):
    # eight -> torus.off, bunny -> torus.off and sphere -> eight(.hole)'s new tunnels opened at once: shrinking each of
    # a T3's rims in its own chart sheared the ring of faces zigzagging between them. Now they can be drawn in
    # together, as one ring (one centroid, one plane), the tunnel showing as a waist the second leg widens.
    plan = sphere_to_torus
    second = plan.legs[1][0]
    p1 = np.asarray(second.points, dtype=np.float64)
    got = morph_legs.opening_start(plan, charts=("waist",))  # before: "waist" charted as "polar"
    assert got is not None
    small, rims = got
    assert len(rims) == 2 and all(len(d) == 4 and d[3] == "waist" for d in rims)
    ratio = rims[0][2]
    assert ratio == rims[1][2] and ratio in [r for r, _ in morph_legs.OPENING_WAISTS]
    both = np.concatenate([d[1] for d in rims])
    c = p1[both].mean(axis=0)
    normal = np.linalg.svd(p1[both] - c, full_matrices=False)[2][2]
    before, after = p1[both] - c, small[both] - c
    # every rim node drawn in towards the one centroid in the one plane, its offset across the ring kept
    np.testing.assert_allclose(after @ normal, before @ normal, atol=1e-9)
    flat = lambda q: q - np.outer(q @ normal, normal)  # noqa: E731
    np.testing.assert_allclose(flat(after), ratio * flat(before), atol=1e-9)
    assert fold_count(second, small) <= fold_count(second, p1)
    assert mesh_self_intersections(second, small).count <= mesh_self_intersections(second, p1).count
    moved = np.linalg.norm(small - p1, axis=1) > 1e-12
    assert 0 < moved.sum() < second.n_nodes // 2  # the surface round the ring follows, the rest stays


def test_a_tunnel_opened_as_a_waist_is_baked_and_reported_so(sphere_to_torus, monkeypatch):
    plan = sphere_to_torus
    monkeypatch.setattr(morph_legs, "OPENING_CHARTS", ("waist",))
    res = morph_legs.morph_legs(plan, steps=8, every=2, hold="volume")
    opened = [d for d in res.iris if d["leg"] == 1]
    assert len(opened) == 2 and all(d.get("how") == "waist" for d in opened)  # before: no "how"
    assert not res.notes
    check = morph_legs.check_bake([(m, r.states) for m, r in res.legs])
    assert check["folds_max"] == 0 and check["intersections_max"] == 0
    (ev,) = [e for e in morph_legs.morph_events(plan, 0, res.switches, legs=res) if "opened_over" in e]
    assert ev["opened_as"] == "waist"
    assert "opened as a waist" in morph_legs.event_text(ev) and "membrane's centre" not in morph_legs.event_text(ev)
