"""Issue 12 item 3: the iris draws each ring in as far as it goes cleanly, and opens each rim from the hole that fits.

A ring closed at frame 0 was drawn in to IRIS_RING (0.2) of its size or not at all: halftunnel -> sphere's widest
open end (83 nodes on a bent sheet) folds the surface round it at 0.2, so every ring of that leg showed at once.
``iris_ratios`` now gives each ring the first of IRIS_RATIOS that draws it in with no more folds or crossings
than the start, and leaves out only the rings none does. An opening between the legs started only from a hole
IRIS_HOLE (0.1) with IRIS_RINGS (4) rings of faces laid over its membrane: torus -> eight.hole's end folded
that way and opened at once. ``opening_start`` now tries IRIS_OPENINGS in turn.
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import from_triangles, morph_legs, plan_morph
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from tests.conftest import shared_file
from tests.meshes import saved_arrays, saved_leg


def _plan(a, b):
    va, ta = load_triangle_mesh(shared_file(a))
    vb, tb = load_triangle_mesh(shared_file(b))
    return plan_morph(from_triangles(va, ta), vb, tb)


@pytest.fixture(scope="module")
def halftunnel_to_sphere():
    import trimesh

    va, ta = load_triangle_mesh(shared_file("open/halftunnel.off"))
    ball = trimesh.creation.icosphere(subdivisions=3)  # benchmarks/bench_metamorphosis.py's "sphere"
    return plan_morph(from_triangles(va, ta), ball.vertices, ball.faces)


def test_each_closed_ring_is_drawn_in_as_far_as_it_goes_cleanly(halftunnel_to_sphere):
    plan = halftunnel_to_sphere
    rings = morph_legs.closing_rings(plan)
    assert [plan.events[i]["kind"] for i, _ in rings] == ["end closed"] * 3
    mesh = plan.legs[0][0]
    ratios = morph_legs.iris_ratios(mesh, [n for _, n in rings])
    base = fold_count(mesh, mesh.points), mesh_self_intersections(mesh, mesh.points).count

    def state(nodes, ratio):
        q = morph_legs.pinched(mesh, mesh.points, [nodes], ratio=ratio)
        return fold_count(mesh, q), mesh_self_intersections(mesh, q).count

    for (_, nodes), ratio in zip(rings, ratios):
        tried = (
            morph_legs.IRIS_RATIOS if ratio is None else morph_legs.IRIS_RATIOS[: morph_legs.IRIS_RATIOS.index(ratio)]
        )
        for r in tried:  # every ratio passed over folds or crosses more than the start
            f, x = state(nodes, r)
            assert f > base[0] or x > base[1]
        if ratio is not None:
            f, x = state(nodes, ratio)
            assert f <= base[0] and x <= base[1]
    # measured [None, 0.5, 0.2]: the widest end (83 nodes) folds 2 even at 0.5, the 46-node one 20 at 0.2
    assert ratios[0] is None and ratios[1] is not None and ratios[1] > morph_legs.IRIS_RING
    assert morph_legs.IRIS_RING in ratios


def test_an_end_opened_between_the_legs_opens_from_the_hole_that_fits():
    plan = _plan("closed/torus.off", "open/eight.hole.off")
    kinds = [ev["kind"] for ev in plan.events]
    assert kinds.count("end opened") == 1
    end = kinds.index("end opened")
    small, rims = morph_legs.opening_start(plan)
    second = plan.legs[1][0]
    assert fold_count(second, small) <= fold_count(second, second.points)
    assert mesh_self_intersections(second, small).count <= mesh_self_intersections(second, second.points).count
    opened = {e: h for e, _, h in rims}
    assert end in opened  # before: the end not opened from a hole (it folded at IRIS_HOLE with IRIS_RINGS rings)
    assert opened[end] in [h for h, _ in morph_legs.IRIS_OPENINGS] + [morph_legs.IRIS_HOLE]
    assert all(opened[e] == morph_legs.IRIS_HOLE for e in opened if e != end)  # the tunnels open as before


def test_a_ring_is_drawn_in_as_far_as_the_leg_itself_allows():
    # halftunnel -> sphere's first leg as planned at c466269 with numpy 1.26 (saved: under numpy 2.5 the plan differs,
    # see the next test) folds 8 nodes and crosses 94 pairs without the iris (the start none / 94): its widest end
    # (83 nodes), drawn in alone to 0.5, folds 2, so against the start it was refused; the other two drawn in left
    # the leg folding more than without, and all three ends showed at frame 0. Each ring is now also chosen
    # against the leg's worst state.
    mesh, goal = saved_leg("halftunnel_sphere_leg")
    nodes = [np.asarray(n) for n in saved_arrays("halftunnel_sphere_leg", "ring0", "ring1", "ring2")]
    assert [len(n) for n in nodes] == [83, 46, 22]
    assert morph_legs.iris_ratios(mesh, nodes)[0] is None
    plain = morph_legs._leg_morph(mesh, goal, steps=20, record_every=2, hold="volume")
    while not plain.done:
        plain.step(2)
    worst = morph_legs._worst_states(mesh, plain.result().states)
    assert worst[0] >= fold_count(mesh, mesh.points) + 2  # the leg itself folds more than the start
    wider = morph_legs.iris_ratios(mesh, nodes, bound=worst)
    assert wider[0] is not None and all(r is not None for r in wider)
    assert all(r in morph_legs.IRIS_RATIOS for r in wider)


def test_the_rings_drawn_in_are_drawn_over_several_states_and_the_others_said(halftunnel_to_sphere):
    # the plan's own leg, whatever the plan (it differs between numpy 1.26 and 2.5: B is a sphere, its principal
    # axes LAPACK's arbitrary choice): each ring drawn in goes in over several states at one of IRIS_RATIOS, a
    # ring left out is said so in a note, and the texts say which (measured: all three drawn in with numpy 1.26)
    plan = halftunnel_to_sphere
    rings = morph_legs.closing_rings(plan)
    legs = morph_legs.morph_legs(plan, steps=20, every=2, hold="volume")
    drawn = {d["event"]: d for d in legs.iris if d["leg"] == 0}
    assert set(drawn) <= {i for i, _ in rings}
    assert (len(drawn) < len(rings)) == any("not drawn in" in n for n in legs.notes)
    assert all(d["states"][1] > d["states"][0] for d in drawn.values())  # over several states, not at once
    assert all(d["ratio"] in morph_legs.IRIS_RATIOS for d in drawn.values())
    texts = [morph_legs.event_text(ev) for ev in morph_legs.morph_events(plan, 0, legs.switches, legs=legs)]
    assert len(texts) == len(rings) and all(t.startswith("end closed at frame 0") for t in texts)
    # an end's lid spans A's open end from frame 0: the text says so (not "showing from there", a cut's lids)
    assert sum("its ring drawn in" in t and "spanning it from frame 0" in t for t in texts) == len(drawn)
