"""The legs bake's progress (``morph_legs(on_step=)``, what Morph to Target's bar and ``cli morph`` print).

Each leg may be morphed more than once (the even fit, the iris, the smoothed turns, the area held after
the volume failed); the progress was the steps done over the planned legs' steps, clamped to 1, so it
read 100 % while those tries still ran (and ``cli morph`` then said nothing more). Now it never goes
back, stays below 1 until the bake returns and is 1 once, at the end.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from simplex_addon.core import from_triangles, morph_legs, plan_morph
from simplex_addon.core.io import load_triangle_mesh
from tests.conftest import shared_file


@pytest.fixture(scope="module")
def torus_to_sphere():
    va, ta = load_triangle_mesh(shared_file("closed/torus.off"))
    ball = trimesh.creation.icosphere(subdivisions=3)
    return plan_morph(from_triangles(va, ta), ball.vertices, ball.faces)


def _told(plan, **kw):
    got = []
    res = morph_legs.morph_legs(plan, on_step=got.append, **kw)
    return res, np.asarray(got)


def test_the_progress_never_goes_back_and_is_whole_only_at_the_end(torus_to_sphere, monkeypatch):
    # every leg tried again: no leg counts as clean, none as unbeatable or out of the smoothing's reach
    monkeypatch.setattr(morph_legs, "_clean", lambda *a, **k: False)
    monkeypatch.setattr(morph_legs, "_unbeatable", lambda *a, **k: False)
    monkeypatch.setattr(morph_legs, "_out_of_reach", lambda *a, **k: False)
    res, told = _told(torus_to_sphere, steps=12, every=4, hold="volume")
    assert len(res.legs) == len(torus_to_sphere.legs)
    assert len(told) > 10
    assert np.all(np.diff(told) > 0)  # told only when it moves on
    assert told[-1] == 1.0 and np.all(told[:-1] < 1.0)  # before: 1.0 from the first leg's second try on
    assert told[-2] > 0.5  # the tries widen the total, they do not hold it near the start


def test_a_plain_bake_tells_its_progress_the_same_way(torus_to_sphere):
    res, told = _told(torus_to_sphere, steps=12, every=4, hold="volume")
    assert np.all(np.diff(told) > 0) and told[-1] == 1.0 and np.all(told[:-1] < 1.0)
