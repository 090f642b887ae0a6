"""Issue 12 item 3: a leg whose stars shrink 20-250 times while turning about half a turn keeps its frames valid.

Between A and B the stars disagree (each turns by its own ``R_c^t``), and the path is their least-squares
compromise. With every star weighted alike the compromise is in absolute lengths, so a crowd of stars far
smaller than their neighbours (a cut handle's ends on the copy) takes the neighbours' disagreement and folds:
eight -> torus.off's first leg, 18 folded nodes and 58 crossing pairs on GradedPath. ``GradedPath`` now weights
each star's misfit by ``size^-RELATIVE`` (2: relative to its own size); ``morph_legs`` keeps the even fit
where that one is cleaner; and ``_worse`` compares two legs' crossings counted to one cap.
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import from_triangles, morph_legs, plan_morph
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from tests.conftest import shared_file
from tests.meshes import sphere


def _worst(mesh, states):
    out = [0, 0]
    for x in np.asarray(states, dtype=np.float32).astype(np.float64):  # as baked
        out = [max(out[0], fold_count(mesh, x)), max(out[1], mesh_self_intersections(mesh, x).count)]
    return tuple(out)


@pytest.fixture(scope="module")
def eight_to_torus():
    va, ta = load_triangle_mesh(shared_file("closed/eight.off"))
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    return plan_morph(from_triangles(va, ta), vb, tb)


def _leg(mesh, goal, relative):
    m = morph_legs._leg_morph(mesh, goal, relative=relative, steps=40, record_every=2, hold="volume")
    assert isinstance(m._path, morph_legs.GradedPath) and m._path.relative == relative
    while not m.done:
        m.step(2)
    return m.result()


def test_the_crowd_of_a_cut_keeps_its_shape_when_stars_count_by_their_size(eight_to_torus):
    mesh, goal = eight_to_torus.legs[0]  # genus 2 cut to genus 1, onto the copy: the cut's ends crowded
    a, b = morph_legs.GradedPath(mesh.neighbors, mesh.points, goal)._star_sizes()
    assert np.quantile(b / a, 0.01) < 0.05  # stars shrinking more than 20 times
    even, relative = _leg(mesh, goal, 0.0), _leg(mesh, goal, 2.0)
    assert relative.distance < 1e-12 and even.distance < 1e-12  # both land on the target
    e, r = _worst(mesh, even.states), _worst(mesh, relative.states)
    # measured 17 / 52 -> 5 / 21 on 23cd62c's plan (3 / 1 -> 0 / 0 on a later start): fewer folds, no more crossings
    assert r[0] < e[0] and r[1] <= e[1]
    assert r[0] <= 7 and r[1] <= 25


def test_relative_weights_keep_both_ends_to_the_bit_and_a_scaling_alike():
    m = sphere(3)
    a = m.points - m.points.mean(axis=0)
    rng = np.random.default_rng(3)
    b = a * rng.uniform(0.05, 1.0, size=(len(a), 1))  # sizes far apart: weights up to 400 times each other
    even = morph_legs.GradedPath(m.neighbors, a, b, relative=0.0)
    rel = morph_legs.GradedPath(m.neighbors, a, b, relative=2.0)
    for t in (0.0, 1.0):
        assert np.array_equal(rel.exact(t), even.exact(t))
        assert np.array_equal(rel.shape(t), even.shape(t))
    assert np.abs(rel.exact(0.5) - even.exact(0.5)).max() > 1e-3 * np.ptp(a)  # the weights matter between
    assert rel._x is not None  # interpolated (the ridge scaled to the lightest star: no drift to the origin)
    np.testing.assert_allclose(rel.shape(0.37), rel.exact(0.37), rtol=0, atol=1e-9 * np.ptp(a))
    # a uniform scaling: every weight alike, the same path
    c = 5.0 * a
    np.testing.assert_allclose(
        morph_legs.GradedPath(m.neighbors, a, c, relative=2.0).exact(0.5),
        morph_legs.GradedPath(m.neighbors, a, c, relative=0.0).exact(0.5),
        rtol=0,
        atol=1e-9,
    )


def test_a_leg_is_never_worse_than_itself_when_its_crossings_pass_the_cap():
    m = sphere(3)
    rng = np.random.default_rng(1)
    crumpled = m.points + rng.normal(scale=0.3 * np.ptp(m.points), size=m.points.shape)
    states = np.stack([m.points, crumpled])  # the cap (1000, from the clean first state) passed many times over
    assert mesh_self_intersections(m, crumpled, limit=5000, lazy=True).count > 5000
    assert not morph_legs._worse(m, states, states)  # before: True (two lower bounds, counted to different caps)
    assert morph_legs._worst_states(m, states, cap=1000) == (morph_legs._worst_states(m, states, cap=1000)[0], 1001)
    assert morph_legs._worse(m, states, np.stack([m.points, m.points]))


def test_eight_to_torus_and_to_a_sphere_bake_cleaner_frames(eight_to_torus):
    res = morph_legs.morph_legs(eight_to_torus, steps=60, every=5, hold="volume")
    worst = [_worst(m, r.states) for m, r in res.legs]
    assert max(w[0] for w in worst) <= 6 and max(w[1] for w in worst) <= 10  # measured 4 / 3 (before: 15 / 28)
    assert res.distance < 1e-12
