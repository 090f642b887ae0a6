"""The metamorphosis's start without folds: T's new nodes laid out on A (core.morph_start, issue 12 item 3)."""

from __future__ import annotations

import numpy as np

from simplex_addon.core import from_triangles, to_triangles
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.metamorphosis import _replay, surface_distances
from simplex_addon.core.topology import MeshEditor
from tests.conftest import shared_file
from tests.meshes import sphere_to_face_plan


def _distance_to(mesh, a) -> float:
    """Mean distance from ``mesh``'s rendered surface to A's, as a fraction of A's diagonal."""
    v, t = to_triangles(mesh)
    va, ta = to_triangles(a)
    return surface_distances(v, t, va, ta)["mean_to_target"]


def _nested_t5s(a, node: int, rounds: int, faces: int):
    """T5s on the ``faces`` faces nearest A's ``node``, ``rounds`` times over (chords of chords), recorded."""
    rng = np.random.default_rng(0)
    ed = MeshEditor(a)
    for _ in range(rounds):
        m, id_map = ed.to_mesh()
        off = np.asarray(m.face_offsets)
        fv = np.asarray(m.face_vertices)
        cen = np.array([m.points[fv[off[f] : off[f + 1]]].mean(axis=0) for f in range(m.n_faces)])
        for f in np.asarray(id_map.face_ids)[np.argsort(np.linalg.norm(cen - a.points[node], axis=1))[:faces]]:
            ring = ed.face_nodes(int(f))
            k, h = len(ring), len(ring) // 2
            ed.split_face(int(f), (ring[0], ring[1]), (ring[h], ring[(h + 1) % k]), at=tuple(rng.uniform(0.3, 0.7, 2)))
    return ed.transformation()


def test_nested_refinements_replayed_on_a_real_mesh_lie_on_it_without_folds():
    a = from_triangles(*load_triangle_mesh(shared_file("closed/torus.off")))
    t = _nested_t5s(a, node=0, rounds=4, faces=6)
    linear, _ = _replay(a, t)
    assert fold_count(linear) > 0 and mesh_self_intersections(linear).count > 0  # the chords' start (8 and 2)
    placed, id_map = _replay(a, t, place=True)
    np.testing.assert_array_equal(placed.neighbors, linear.neighbors)
    assert fold_count(placed) == 0 and mesh_self_intersections(placed).count == 0
    # A's own nodes did not move (T's inverse gives A back to the bit); the new ones lie on A
    old = np.asarray(id_map.node_ids) < a.n_nodes
    np.testing.assert_array_equal(placed.points[old], a.points[np.asarray(id_map.node_ids)[old]])
    assert _distance_to(placed, a) < 0.001
    back, _ = t.inverse().apply(placed, id_map)
    np.testing.assert_array_equal(back.points, a.points)


def test_a_start_without_anything_bad_comes_back_as_it_is():
    a = from_triangles(*load_triangle_mesh(shared_file("closed/torus.off")))
    t = _nested_t5s(a, node=10, rounds=1, faces=3)
    linear, _ = _replay(a, t)
    assert fold_count(linear) == 0
    placed, _ = _replay(a, t, place=True)
    np.testing.assert_array_equal(placed.points, linear.points)


def test_the_start_of_a_sphere_into_a_face_scan_has_no_fold_and_lies_on_the_sphere():
    a, vb, tb, plan = sphere_to_face_plan()  # planned once, shared with test_morph_ends
    # the start (T replayed on A): 64 folded nodes and 18 crossing pairs with T5s on A's chords
    assert fold_count(plan.start) == 0 and mesh_self_intersections(plan.start).count == 0
    assert _distance_to(plan.start, a) < 0.001
    back = plan.undo(plan.start.points)
    np.testing.assert_allclose(back.points, a.points, atol=1e-12)
    # the first leg's start (the capped face's closed start): 117 folded nodes, 50 crossing pairs on the chords
    m1 = plan.legs[0][0]
    if m1 is not plan.start:
        # laid out: 10 folded nodes and 14 crossing pairs under one rounding of the solver, 28 and 33
        # under another (the plan's T differs; its lid's faces are off A and are not laid out):
        # fewer than half the chords' folds and fewer crossings, not none
        assert fold_count(m1) < 117 // 2 and mesh_self_intersections(m1).count < 50
        assert _distance_to(m1, a) < 0.001
