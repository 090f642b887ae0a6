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
