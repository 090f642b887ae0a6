"""Issue 12 item 3: half-way through a leg, neighbouring stars do not turn by wildly different rotations.

Each star of a leg turns by its own rotation ``R_c^t``; where B's neighbouring stars turn by rotations far apart
(eight -> torus.off's first leg, its rings drawn in: 203 stars with a neighbour's rotation vector more than
1 rad away, up to 2.9) the stars disagree most half-way and the fit folds there. ``GradedPath(smooth=k)`` smooths
the rotation vectors over those stars (``k`` rounds of neighbour means, the rest held), each star's B offsets
turned back by the smoothed rotation instead, so that both ends are still A and B's stars to the bit; and
``morph_legs`` morphs a leg that is not clean again so (``SMOOTH_TURNS`` rounds), keeping it where cleaner.
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import from_triangles, morph_legs, plan_morph
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.shape_memory import MorphPath
from tests.conftest import shared_file
from tests.meshes import saved_leg, sphere


@pytest.fixture(scope="module")
def eight_to_torus():
    va, ta = load_triangle_mesh(shared_file("closed/eight.off"))
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    return plan_morph(from_triangles(va, ta), vb, tb)


@pytest.fixture(scope="module")
def drawn_in_leg():
    """eight -> torus.off's first leg as morph_legs bakes it after the iris: from its start with both cut rings
    drawn in to 0.2 of their size (the lids unseen inside) to the leg's target (1,560 nodes, saved from a plan at
    7fd600c with numpy 1.26: tests/data/eight_torus_leg.npz; under numpy 2 the plan's own first leg comes out
    clean without the smoothing)."""
    return saved_leg("eight_torus_leg")


def _baked_worst(mesh, states):
    out = [0, 0]
    for x in np.asarray(states, dtype=np.float32).astype(np.float64):  # as baked
        out = [max(out[0], fold_count(mesh, x)), max(out[1], mesh_self_intersections(mesh, x).count)]
    return tuple(out)


def _worst(mesh, goal, smooth):
    m = morph_legs._leg_morph(mesh, goal, smooth=smooth, steps=30, record_every=2, hold="volume")
    assert isinstance(m._path, morph_legs.GradedPath) and m._path.smooth == smooth
    while not m.done:
        m.step(2)
    res = m.result()
    assert res.distance < 1e-12  # lands on the target either way
    return _baked_worst(mesh, res.states)


def test_stars_turning_unevenly_are_smoothed_and_the_leg_no_longer_folds(drawn_in_leg):
    mesh, goal = drawn_in_leg
    own, smoothed = _worst(mesh, goal, 0), _worst(mesh, goal, 10)
    # measured 4 / 3 (every star by its own rotation) -> 0 / 0
    assert smoothed[0] < own[0] and smoothed[1] <= own[1]
    assert smoothed == (0, 0)


def test_smoothed_turns_keep_both_ends_to_the_bit(drawn_in_leg):
    mesh, goal = drawn_in_leg
    a = np.asarray(mesh.points, dtype=np.float64)
    b = np.asarray(goal, dtype=np.float64) * float(np.ptp(a)) / float(np.ptp(goal))
    plain = MorphPath(mesh.neighbors, a, b)
    own = morph_legs.GradedPath(mesh.neighbors, a, b, smooth=0)
    smoothed = morph_legs.GradedPath(mesh.neighbors, a, b, smooth=10)
    turn, q = smoothed._turns()
    moved = np.linalg.norm(turn - smoothed._rotvec, axis=1)
    assert moved.max() > 1.0 and (moved == 0).any()  # the uneven stars turned otherwise, the rest held
    assert own._turns()[0] is own._rotvec
    for t in (0.0, 1.0):
        for path in (own, plain):
            assert np.array_equal(smoothed.exact(t), path.exact(t))
            assert np.array_equal(smoothed.shape(t), path.shape(t))
    # B's stars re-expressed in the smoothed frames: S_c^t (...) tends to y_B,c as t -> 1
    off, _ = smoothed._offsets(1.0 - 1e-12)
    y_b = np.einsum("nab,jbn->jan", smoothed._Rotation.from_rotvec(smoothed._rotvec).as_matrix(), smoothed._q)
    np.testing.assert_allclose(off, y_b, rtol=0, atol=1e-9 * np.ptp(b))
    assert np.abs(smoothed.exact(0.5) - own.exact(0.5)).max() > 1e-3 * np.ptp(a)  # the turns matter between


def test_a_leg_whose_stars_turn_alike_is_left_as_it_was():
    m = sphere(3)
    a = m.points - m.points.mean(axis=0)
    # twisted about z by up to 1.5 rad each way and stretched: every star turns, neighbours alike
    ang = 1.5 * a[:, 2] / np.abs(a[:, 2]).max()
    c, s = np.cos(ang), np.sin(ang)
    b = np.stack([c * a[:, 0] - s * a[:, 1], s * a[:, 0] + c * a[:, 1], 2.0 * a[:, 2]], axis=1)
    own = morph_legs.GradedPath(m.neighbors, a, b, smooth=0)
    smoothed = morph_legs.GradedPath(m.neighbors, a, b, smooth=10)
    assert np.linalg.norm(smoothed._rotvec, axis=1).max() > 1.0
    assert smoothed._turns()[0] is smoothed._rotvec
    assert np.array_equal(smoothed.exact(0.5), own.exact(0.5))


def test_eight_to_torus_bakes_with_its_first_legs_turns_smoothed(eight_to_torus):
    res = morph_legs.morph_legs(eight_to_torus, steps=30, every=5, hold="volume")
    # clean on both legs: with numpy 1.26 the first leg folds 4 / 3 on its stars' own turns (its rings drawn in)
    # and is morphed again smoothed (res.smoothed == [0]); under numpy 2 the plan's first leg is clean as it is
    assert [_baked_worst(m, r.states) for m, r in res.legs] == [(0, 0), (0, 0)]
    assert set(res.smoothed) <= {0}
    assert {d["event"] for d in res.iris if d["leg"] == 0} == {0, 1}  # both cut rings still drawn in
    assert res.distance < 1e-12
