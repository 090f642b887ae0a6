"""Metamorphosis onto a target with ends (core.morph_ends): B's loops capped, the copy's lids opened as ends."""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import from_triangles, to_triangles
from simplex_addon.core.errors import MeshInputError
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.metamorphosis import plan_morph, surface_distances
from simplex_addon.core.morph_ends import boundary_loops, cap_loops
from tests.conftest import shared_file
from tests.meshes import ico_triangles, sphere, sphere_to_face_plan


def _open(rel):
    return load_triangle_mesh(shared_file(f"open/{rel}"))


def _check_structure(plan, genus: int, ends: int):
    """B's genus and ends by Euler's relation with ends counted as faces (F - n/2 = 2 - 2g), 3 neighbours each."""
    s = plan.start
    s.validate()
    c = s.counts
    assert c.n_ends == ends == plan.ends and int(np.asarray(s.face_is_end).sum()) == ends
    assert c.n_faces - s.n_nodes / 2 == 2 * (1 - genus), (c.n_faces, s.n_nodes)
    assert plan.genus == genus == c.genus
    assert s.neighbors.shape == (s.n_nodes, 3) and (s.neighbors >= 0).all()
    assert (s.neighbors != np.arange(s.n_nodes)[:, None]).all()


def _check_fit(plan, vb, tb, mean=0.005, p95=0.02):
    """The copy renders B both ways (B's own triangles only: its holes are no surface), as the plan says."""
    from simplex_addon.core import SimplexMesh

    copy = SimplexMesh(plan.target_points, plan.start.neighbors, plan.start.corner_faces, plan.start.face_is_end)
    va, ta = to_triangles(copy)
    acc = surface_distances(va, ta, vb, tb)
    assert acc["mean_to_target"] < mean and acc["mean_from_target"] < mean, acc
    assert acc["p95_to_target"] < p95 and acc["p95_from_target"] < p95, acc
    return acc


def _check_round_trip(plan, a):
    """T's inverse on the start gives A back to the bit; on the copy, A's structure (its ends, its genus)."""
    back = plan.undo(plan.start.points)
    assert back.n_nodes == a.n_nodes
    np.testing.assert_array_equal(back.neighbors, a.neighbors)
    np.testing.assert_array_equal(back.face_is_end, a.face_is_end)
    np.testing.assert_allclose(back.points, a.points, atol=1e-12)
    rev = plan.reverse()
    assert rev.start.n_nodes == a.n_nodes and rev.ends == a.counts.n_ends and rev.genus == a.counts.genus
    np.testing.assert_array_equal(rev.start.neighbors, a.neighbors)
    opened = [e for e in plan.events if e["kind"] == "end opened"]
    closed = [e for e in rev.events if e["kind"] == "end closed"]
    assert len(closed) >= len(opened)


def _opened(plan, n):
    ev = [e for e in plan.events if e["kind"] == "end opened"]
    assert len(ev) == n
    for e in ev:
        assert 0 <= e["step"] < len(plan.transformation) and plan.transformation[e["step"]].kind == 1
        assert e["when"] in ("frame 0", "between the legs") and e["left"] == 0
        assert len(e["sides"][0]) >= 3 and e["size"] > 0
    return ev


def test_boundary_loops_and_their_caps_close_b_with_its_genus():
    v, t = _open("bun_zipper.ply")
    loops = boundary_loops(t)
    assert sorted(len(x) for x in loops) == [22, 39, 40, 42, 80]
    vc, tc, cap = cap_loops(v, t, loops)
    m = from_triangles(vc, tc)  # closed and manifold, oriented as B
    assert m.counts.n_ends == 0 and m.counts.genus == from_triangles(v, t).counts.genus == 0
    assert (cap[: len(t)] == -1).all() and set(np.unique(cap[len(t) :])) == set(range(5))
    # a pinch (two loops through one vertex) is refused, saying where
    vv, tt = ico_triangles(1)
    ring = np.flatnonzero((tt == 0).any(axis=1))
    keep = np.ones(len(tt), dtype=bool)
    keep[ring[[0, 2]]] = False  # two of the five triangles round vertex 0, not neighbours
    with pytest.raises(MeshInputError, match="vertex"):
        boundary_loops(tt[keep])


def test_a_sphere_morphs_into_a_face_scan_with_its_end():
    a, vb, tb, plan = sphere_to_face_plan()  # planned once, shared with test_morph_start
    _check_structure(plan, genus=0, ends=1)
    _check_fit(plan, vb, tb)
    (ev,) = _opened(plan, 1)
    # the lid is about half the sphere on A and less on the copy: it opens there, between two legs
    lid_a, lid_b = ev["lid_area"]
    assert 0.3 < lid_a < 0.7 and 0.3 < lid_b < 0.7
    if lid_b < lid_a:
        assert ev["when"] == "between the legs" and len(plan.legs) == 2 and plan.change_step == ev["step"]
        (m1, p1), (m2, p2) = plan.legs
        assert m1.counts.n_ends == 0 and m2.counts.n_ends == 1 and np.array_equal(m2.neighbors, plan.start.neighbors)
    else:
        assert ev["when"] == "frame 0" and len(plan.legs) == 1
    _check_round_trip(plan, a)


def test_a_sphere_morphs_into_the_half_tunnel_with_three_ends():
    a = sphere(2)
    vb, tb = _open("halftunnel.off")
    plan = plan_morph(a, vb, tb, nodes=1500)
    _check_structure(plan, genus=0, ends=3)
    _opened(plan, 3)
    _check_round_trip(plan, a)
    _check_fit(plan, vb, tb)


def test_the_eight_morphs_into_the_eight_with_a_hole_genus_two_and_one_end():
    a = from_triangles(*load_triangle_mesh(shared_file("closed/eight.off")))
    vb, tb = _open("eight.hole.off")
    plan = plan_morph(a, vb, tb)
    _check_structure(plan, genus=2, ends=1)
    _opened(plan, 1)
    _check_fit(plan, vb, tb)
    _check_round_trip(plan, a)


def test_an_open_mesh_morphs_into_another_open_mesh():
    # the half tunnel's three ends are closed at frame 0, the face's one opened
    a = from_triangles(*_open("halftunnel.off"))
    vb, tb = _open("face.obj")
    plan = plan_morph(a, vb, tb, nodes=2000)
    _check_structure(plan, genus=0, ends=1)
    kinds = [e["kind"] for e in plan.events]
    assert kinds.count("end closed") == 3 and kinds.count("end opened") == 1
    _check_fit(plan, vb, tb)
    _check_round_trip(plan, a)


def test_a_non_manifold_target_is_refused_saying_what_how_many_and_where():
    v, f = ico_triangles(2)
    v2 = np.vstack([v, [[2.0, 0.0, 0.0]]])
    f2 = np.vstack([f[1:], [[f[0][0], f[0][1], len(v)], [f[0][1], f[0][0], f[5][2]]]])  # an open target with a fin
    with pytest.raises(MeshInputError, match=r"not manifold: \d+ edges shared by more than two triangles \(first: "):
        plan_morph(sphere(2), v2, f2)
