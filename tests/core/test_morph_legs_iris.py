"""Issue 12 item 3: a handle cut at frame 0 closes as an iris, its waist drawn in before its lids show.

The cut's two lids lie on each other inside the tube at frame 0; as the first leg unrolls the cut
tube, its two ends part and the lids showed at the tube's full width at once. ``morph_legs`` now
draws the cut's ring in first (``pinched``: to IRIS_RING of its size, in its plane, the tube
following it over IRIS_REACH radii, on straight lines), then goes on to the leg's target: the lids
show as a small ring. Kept only where no baked state folds or crosses more than without it.
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import from_triangles, morph_legs, plan_morph
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from tests.conftest import shared_file


def _radius(p):
    return float(np.linalg.norm(p - p.mean(axis=0), axis=1).mean())


def test_a_cut_torus_ring_is_drawn_in_flat_with_its_lids_and_the_tube_follows():
    from simplex_addon.core.metamorphosis import _cut_handles
    from simplex_addon.core.topology.editor import MeshEditor

    a = from_triangles(*load_triangle_mesh(shared_file("closed/torus.off")))
    ed = MeshEditor(a)
    _cut_handles(ed, a, 1)
    cut, id_map = ed.to_mesh()
    t4 = ed.log[0]
    assert t4.kind == 4
    # the lids' nodes: every node of the faces the T4 made and their T5 pieces (closing_rings' rule)
    off, fv = np.asarray(cut.face_offsets), np.asarray(cut.face_vertices)
    made = set(int(f) for f in t4.args["new_faces"])
    for op in ed.log[1:]:
        if op.kind == 2 and int(op.args["face"]) in made:
            made.add(int(op.args["new_face"]))
    row = {int(f): i for i, f in enumerate(np.asarray(id_map.face_ids))}
    lids = [row[f] for f in made]
    ring = np.unique(np.concatenate([fv[off[f] : off[f + 1]] for f in lids]))
    p = morph_legs.pinched(cut, cut.points, [ring], ratio=0.2, reach=4.0)
    off_a = cut.points[ring] - cut.points[ring].mean(axis=0)
    normal = np.linalg.svd(off_a, full_matrices=False)[2][2]
    in_plane = off_a - np.outer(off_a @ normal, normal)
    moved = p[ring] - p[ring].mean(axis=0)
    np.testing.assert_allclose(moved - np.outer(moved @ normal, normal), 0.2 * in_plane, atol=1e-9)
    np.testing.assert_allclose(moved @ normal, off_a @ normal, atol=1e-9)  # the two sides keep their offset
    assert fold_count(cut, p) == 0 and mesh_self_intersections(cut, p).count == 0
    # the tube follows within reach and not beyond
    far = np.linalg.norm(cut.points - cut.points[ring].mean(axis=0), axis=1) > 4.5 * 4.0 * _radius(cut.points[ring])
    assert np.array_equal(p[far], cut.points[far])
    # no node moves farther than the ring's farthest node (0.8 of its distance in the ring's plane)
    assert np.linalg.norm(p - cut.points, axis=1).max() <= 0.8 * np.linalg.norm(in_plane, axis=1).max() + 1e-12


@pytest.fixture(scope="module")
def torus_to_eight():
    va, ta = load_triangle_mesh(shared_file("closed/torus.off"))
    vb, tb = load_triangle_mesh(shared_file("closed/eight.off"))
    return plan_morph(from_triangles(va, ta), vb, tb)


def _worst(res):
    out = [0, 0]
    for m, r in res.legs:
        for x in np.asarray(r.states, dtype=np.float32).astype(np.float64):
            out = [max(out[0], fold_count(m, x)), max(out[1], mesh_self_intersections(m, x).count)]
    return tuple(out)


def test_torus_to_eight_closes_its_cut_as_an_iris_and_no_frame_folds(torus_to_eight, monkeypatch):
    plan = torus_to_eight
    rings = morph_legs.closing_rings(plan)
    assert [plan.events[i]["kind"] for i, _ in rings] == ["handle removed"]
    res = morph_legs.morph_legs(plan, steps=60, every=5, hold="volume")
    closing = [d for d in res.iris if d["leg"] == 0]
    assert len(closing) == 1 and not res.notes
    d = closing[0]
    m0, r0 = res.legs[0]
    k = d["states"][1]
    nodes = d["nodes"]
    # drawn in: the lids' ring a fifth of its width at state k, its nodes' offset across the cut kept
    assert _radius(r0.states[k][nodes]) < 0.35 * _radius(r0.states[0][nodes])
    assert _worst(res) == (0, 0)  # measured 0 / 0 (GradedPath alone: 2 / 0; before both: 33 / 57)
    assert res.distance < 1e-12
    # the report says where and when: the cut's event with the frames its ring is drawn in over
    ev = morph_legs.morph_events(plan, 1, res.switches, legs=res, frame_step=2)[0]
    assert ev["kind"] == "handle removed" and ev["drawn_in"] == [1, 1 + 2 * k] and ev["lid_nodes"] == len(nodes)
    assert "drawn in to 0.2 of its size over frames 1-" in morph_legs.event_text(ev)
    monkeypatch.setattr(morph_legs, "IRIS_CLOSING", False)
    plain = morph_legs.morph_legs(plan, steps=60, every=5, hold="volume")
    assert not [d for d in plain.iris if d["leg"] == 0]
    r = plain.legs[0][1]
    # without it the ring keeps most of its width over the same states
    assert _radius(r.states[k][nodes]) > 0.6 * _radius(r.states[0][nodes])


@pytest.fixture(scope="module")
def sphere_to_torus():
    from tests.meshes import sphere

    v, f = load_triangle_mesh(shared_file("closed/torus.off"))
    return plan_morph(sphere(3), v, f, nodes=2000)


def test_a_new_tunnel_opens_from_a_small_hole_in_its_membranes(sphere_to_torus, monkeypatch):
    """sphere -> torus.off: the first leg ends on the copy with two membranes across the hole (rims 0.75
    wide, 0.01 apart); the second leg started with them gone. Now it starts from the membranes with a
    hole a tenth of their rim's size at their centre, and widens it."""
    plan = sphere_to_torus
    assert [ev["kind"] for ev in plan.events] == ["handle added"]
    small, rims = morph_legs.opening_start(plan)
    second = plan.legs[1][0]
    assert len(rims) == 2  # the T3's two faces' rims, each laid over its membrane
    assert fold_count(second, small) == 0 and mesh_self_intersections(second, small).count == 0
    for _, rim, hole in rims:  # each rim a small ring at its membrane's centre
        assert hole == 0.1 and _radius(small[rim]) < 0.15 * _radius(second.points[rim])
    res = morph_legs.morph_legs(plan, steps=60, every=5, hold="volume")
    assert [d["leg"] for d in res.iris] == [1, 1] and not res.notes
    m1, r1 = res.legs[1]
    for _, rim, _ in rims:  # the leg starts with the small hole and widens it
        assert _radius(r1.states[0][rim]) < 0.15 * _radius(r1.states[-1][rim])
    assert _worst(res) == (0, 0)  # measured 0 / 0
    assert res.distance < 1e-12 and len(r1.states) > 5  # it gets its frames (5 before)
    ev = morph_legs.morph_events(plan, 1, res.switches, legs=res)[0]
    assert ev["opened_over"] == [res.switches[0], res.switches[0] + len(r1.states) - 1]
    assert "opened from a hole 0.1 of its rim's size" in morph_legs.event_text(ev)
    monkeypatch.setattr(morph_legs, "IRIS_OPENING", False)
    plain = morph_legs.morph_legs(plan, steps=60, every=5, hold="volume")
    r = plain.legs[1][1]
    assert not plain.iris and all(_radius(r.states[0][rim]) > 0.8 * _radius(r.states[-1][rim]) for _, rim, _ in rims)
