"""Metamorphosis across structures: T(A -> B) computed by fitting A's copy onto B (core.plan_morph)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from simplex_addon import cli
from simplex_addon.core import (
    MeshInputError,
    SimplexMesh,
    TopologyError,
    Transformation,
    from_triangles,
    morph,
    plan_morph,
    shape_distance,
    surface_distances,
    to_triangles,
)
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.metamorphosis import linking_number
from simplex_addon.core.topology import MeshEditor, cycle_classes, homology_basis, shortest_nonseparating_cycle
from tests.conftest import shared_file
from tests.meshes import ico_triangles, sphere


@pytest.fixture(scope="module")
def spot():
    return load_triangle_mesh(shared_file("closed/spot_triangulated.obj"))


@pytest.fixture(scope="module")
def plan(spot):
    return plan_morph(sphere(3), *spot, nodes=2400)


def test_a_sphere_takes_spots_shape_through_a_computed_transformation(plan, spot):
    a = sphere(3)
    # the copy renders spot closely both ways (issue 12: mean below 0.5 %, p95 below 2 % of the diagonal)
    acc = plan.accuracy
    assert acc["mean_to_target"] < 0.005 and acc["mean_from_target"] < 0.005, acc
    assert acc["p95_to_target"] < 0.02 and acc["p95_from_target"] < 0.02, acc
    # T is T5 steps on A's structure: replayed on A it gives the start, whose structure the copy has
    assert len(plan.transformation) > 0 and set(plan.transformation.kinds) <= {1, 2}
    replayed, _ = plan.transformation.apply(a)
    np.testing.assert_array_equal(replayed.neighbors, plan.start.neighbors)
    assert plan.start.n_nodes > a.n_nodes
    plan.start.validate()
    assert plan.start.counts.genus == 0 == plan.genus
    # the start is still A's shape: the new nodes sit on A's surface (the sphere of A's nodes)
    r = np.linalg.norm(plan.start.points - a.points.mean(0), axis=1)
    r0 = np.linalg.norm(a.points - a.points.mean(0), axis=1)
    assert r.min() > 0.95 * r0.min() and r.max() < 1.001 * r0.max()
    # the copy is unfolded, so the morph has a clean target, and the morph lands on it
    assert fold_count(plan.start, plan.target_points) == 0 == plan.folds
    assert plan.warnings == ()
    res = morph(plan.start, plan.target_points, steps=60, record_every=10)
    assert res.converged and res.distance < 1e-12 and res.size_error < 1e-9


def test_the_transformation_is_invertible(plan):
    a = sphere(3)
    back, _ = plan.transformation.inverse().apply(plan.start, _id_map_of(plan))
    np.testing.assert_array_equal(back.neighbors, a.neighbors)
    np.testing.assert_allclose(back.points, a.points, atol=1e-12)


def _id_map_of(plan):
    # the start is the compacted output of T on A: its ids are those T's editor gave it
    ed = MeshEditor(sphere(3))
    plan.transformation.apply(ed)
    return ed.to_mesh()[1]


def _torus():
    t = trimesh.creation.torus(major_radius=1.0, minor_radius=0.4, major_sections=48, minor_sections=24)
    return np.asarray(t.vertices), np.asarray(t.faces)


@pytest.fixture(scope="module")
def torus_plan():
    return plan_morph(sphere(3), *_torus(), nodes=2000)


def test_a_sphere_gets_the_torus_handle_by_a_computed_t3(torus_plan):
    plan, a = torus_plan, sphere(3)
    # genus by Euler's relation on the start (T replayed on A) and on the copy's structure
    assert plan.start.counts.genus == 1 == plan.genus
    assert plan.start.counts.euler_characteristic == 0
    plan.start.validate()  # every node keeps three neighbours
    assert len(plan.handles) == 1 and plan.handles[0]["depth"] > 0
    kinds = plan.transformation.kinds
    assert (kinds == 3).sum() == 1 and set(kinds) <= {1, 2, 3}
    acc = plan.accuracy
    assert acc["mean_to_target"] < 0.005 and acc["mean_from_target"] < 0.005, acc
    assert acc["p95_to_target"] < 0.02 and acc["p95_from_target"] < 0.02, acc
    # the handle was joined at the probe, its membranes merged away: the copy is fold-free, no warning
    assert plan.folds == 0 == fold_count(plan.start, plan.target_points) and plan.warnings == ()
    assert plan.handles[0]["membrane_faces"][0] > 1 and plan.handles[0]["membrane_faces"][1] > 1
    # one replayable, invertible T: its inverse brings the start back to A exactly
    ed = MeshEditor(a)
    plan.transformation.apply(ed)
    back, _ = plan.transformation.inverse().apply(plan.start, ed.to_mesh()[1])
    np.testing.assert_array_equal(back.neighbors, a.neighbors)
    np.testing.assert_allclose(back.points, a.points, atol=1e-12)
    # and the morph lands on the torus at constant volume
    res = morph(plan.start, plan.target_points, steps=40, record_every=10)
    assert res.converged and res.size_error < 1e-9


def test_the_genus_changes_at_the_membranes_between_two_fold_free_legs(torus_plan):
    plan, a = torus_plan, sphere(3)
    k = plan.change_step
    assert 0 <= k < len(plan.transformation)
    assert set(plan.transformation.kinds[:k]) <= {1, 2} and 3 in set(plan.transformation.kinds[k:])
    # leg 1 keeps A's genus: A (with T's steps before the handles) into the probe's copy, membranes across the hole
    head, _ = Transformation(plan.transformation.operations[:k]).apply(a)
    np.testing.assert_array_equal(head.neighbors, plan.membrane_start.neighbors)
    assert plan.membrane_start.counts.genus == 0 and fold_count(plan.membrane_start) == 0
    assert plan.membrane_points.shape == (plan.membrane_start.n_nodes, 3)
    # leg 2 starts from the membranes' rims joined where they face each other: the start's structure, genus 1
    np.testing.assert_array_equal(plan.membrane_joined.neighbors, plan.start.neighbors)
    assert plan.membrane_joined.counts.genus == 1
    gap = plan.handles[0]["gap"]
    size = np.linalg.norm(np.ptp(plan.target_points, axis=0))
    assert gap < 0.25 * size  # a short handle there, where on A it would cross the sphere
    # the event says so: the T3's step, between the legs
    (ev,) = plan.events
    assert ev["kind"] == "handle added" and plan.transformation.kinds[ev["step"]] == 3
    assert ev["when"] == "between the legs" and len(ev["on_start"]) == 2
    # every recorded frame of both legs is a valid surface: no folded node
    assert [len(leg) for leg in (plan.legs[0], plan.legs[1])] == [2, 2]
    for s0, s1 in plan.legs:
        res = morph(s0, s1, steps=30, record_every=5)
        assert res.converged
        assert max(fold_count(s0, x) for x in res.states) == 0


def test_a_sphere_gets_both_handles_of_the_eight():
    v, f = load_triangle_mesh(shared_file("closed/eight.off"))
    plan = plan_morph(sphere(3), v, f, nodes=2000)
    assert plan.start.counts.genus == 2 == plan.genus
    assert plan.start.counts.euler_characteristic == -2
    plan.start.validate()
    assert len(plan.handles) == 2 and (plan.transformation.kinds == 3).sum() == 2
    # the two handles are in different tunnels (the eight's holes are about 1.4 apart)
    c = [np.mean(h["on_target"], axis=0) for h in plan.handles]
    assert np.linalg.norm(c[0] - c[1]) > 0.5
    # the copy renders the eight within the tolerance both ways (measured 0.045 % / 0.14 %, 0.05 % / 0.14 %)
    acc = plan.accuracy
    assert plan.folds == 0
    for s0, s1 in plan.legs:
        res = morph(s0, s1, steps=30, record_every=5)
        assert res.converged and max(fold_count(s0, x) for x in res.states) == 0
    assert acc["mean_to_target"] < 0.005 and acc["mean_from_target"] < 0.005, acc
    assert acc["p95_to_target"] < 0.02 and acc["p95_from_target"] < 0.02, acc


@pytest.fixture(scope="module")
def torus_to_sphere():
    a = from_triangles(*load_triangle_mesh(shared_file("closed/torus.off")))
    return a, plan_morph(a, *ico_triangles(3))


def test_a_torus_loses_its_handle_by_a_t4_cut_where_it_is_thinnest(torus_to_sphere):
    a, plan = torus_to_sphere
    # genus by Euler's relation: the torus (chi 0) has become a sphere (chi 2); every node keeps three neighbours
    assert a.counts.euler_characteristic == 0
    assert plan.start.counts.genus == 0 == plan.genus and plan.start.counts.euler_characteristic == 2
    plan.start.validate()
    kinds = plan.transformation.kinds
    assert (kinds == 4).sum() == 1 and 3 not in kinds
    # the cut is the shortest non-separating cycle: round the tube (torus.off: radius 0.25, 2 pi r = 1.57),
    # not round the hole (2 pi 0.75 at the least); its two closing faces are split to ordinary sizes
    (cut,) = plan.removed
    assert 1.5 < cut["length"] < 2.5
    ring = a.points[cut["cycle"]]
    r_axis = np.hypot(ring[:, 0], ring[:, 1])
    assert np.ptp(r_axis) > 0.4  # it goes from the inner wall to the outer one
    assert plan.start.face_sizes.max() <= 12
    # where and when: the event names the T4's step, both sides on A (one place) and on the copy
    (ev,) = plan.events
    assert ev["kind"] == "handle removed" and kinds[ev["step"]] == 4 and ev["when"] == "frame 0"
    assert np.linalg.norm(np.subtract(*ev["on_start"])) < 0.1
    assert len(ev["on_target"]) == 2
    # the copy renders the sphere within the tolerance both ways, unfolded
    assert plan.folds == 0
    acc = plan.accuracy
    assert acc["mean_to_target"] < 0.005 and acc["mean_from_target"] < 0.005, acc
    assert acc["p95_to_target"] < 0.02 and acc["p95_from_target"] < 0.02, acc
    # and the start (the cut torus, its closing faces on each other) morphs into it
    res = morph(plan.start, plan.target_points, steps=30, record_every=10)
    assert res.converged and res.size_error < 1e-9


def test_the_round_trip_comes_back_by_the_inverse_of_t(torus_to_sphere):
    a, plan = torus_to_sphere
    there = morph(plan.start, plan.target_points, steps=30, record_every=10)
    back_plan = plan.reverse()
    # B -> A by T's inverse: the sphere-shaped copy in A's structure (the cut joined again by a T3), genus 1
    assert back_plan.start.n_nodes == a.n_nodes and back_plan.start.counts.genus == 1 == back_plan.genus
    np.testing.assert_array_equal(back_plan.start.neighbors, a.neighbors)
    assert (back_plan.transformation.kinds == 3).sum() == 1
    assert back_plan.events[0]["kind"] == "handle added"
    # the morph's end state, taken back through T's inverse, is B's shape in A's structure
    at_b = plan.undo(there.states[-1])
    np.testing.assert_array_equal(at_b.neighbors, a.neighbors)
    back = morph(at_b, back_plan.target_points, steps=30, record_every=10)
    assert back.converged
    # A again, up to the similarity the morph leaves free (it holds B's volume): within the fit tolerance
    end = SimplexMesh(back.states[-1], a.neighbors, a.corner_faces, a.face_is_end)
    assert shape_distance(end.points, a.points) < 1e-12
    va, ta = to_triangles(end)
    vb, tb = to_triangles(a)
    acc = surface_distances(similarity_onto(va, vb), ta, vb, tb, samples=4000)
    assert acc["mean_to_target"] < 0.005 and acc["mean_from_target"] < 0.005, acc


def similarity_onto(points, reference):
    """``points`` moved onto ``reference`` by the best similarity (Umeyama: turn, scale, shift).

    The morph leaves the whole similarity free (B is turned onto A and holds a volume), and
    the best turn of A onto a sphere-shaped start is barely determined: the roundings of the
    solver alone turned the round trip's end by a few degrees, so it is compared turned.
    """
    x, y = np.asarray(points, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    xc, yc = x - x.mean(0), y - y.mean(0)
    u, sv, vt = np.linalg.svd(xc.T @ yc)
    d = np.sign(np.linalg.det(u @ vt))
    u[:, -1] *= d
    sv[-1] *= d
    return (sv.sum() / (xc**2).sum()) * xc @ (u @ vt) + y.mean(0)


def test_an_open_mesh_gets_its_end_closed(tmp_path):
    v, f = load_triangle_mesh(shared_file("open/eight.hole.off"))
    a = from_triangles(v, f)
    assert a.counts.n_ends == 1 and a.counts.genus == 2
    vb, tb = load_triangle_mesh(shared_file("closed/eight.off"))
    plan = plan_morph(a, vb, tb, nodes=2500)
    assert plan.start.counts.n_ends == 0 == plan.ends and plan.start.counts.genus == 2 == plan.genus
    assert plan.start.counts.euler_characteristic == -2
    plan.start.validate()
    (ev,) = plan.events
    assert ev["kind"] == "end closed" and plan.transformation.kinds[ev["step"]] == 2
    # the closing is recorded: T's inverse opens the end again, exactly A
    back = plan.undo(plan.start.points)
    assert back.counts.n_ends == 1
    np.testing.assert_array_equal(back.neighbors, a.neighbors)
    np.testing.assert_array_equal(back.face_is_end, a.face_is_end)
    np.testing.assert_allclose(back.points, a.points, atol=1e-12)
    acc = plan.accuracy
    assert acc["mean_to_target"] < 0.005 and acc["mean_from_target"] < 0.005, acc


def test_a_target_with_ends_is_planned_with_its_ends():
    # a hole of one triangle, smaller than the copy's faces: its lid is a face and its ring (core.morph_ends)
    v, f = ico_triangles(3)
    plan = plan_morph(sphere(2), v, f[1:])
    assert plan.ends == 1 == plan.start.counts.n_ends and plan.genus == 0
    assert [e["kind"] for e in plan.events] == ["end opened"]


def test_the_kittens_handle_lands_in_its_tunnel():
    # the kitten's concavities span membranes too; only the pair whose gap's curve links a cycle of the kitten
    # (its homology basis) is a tunnel: with the handle there, the copy renders the kitten both ways
    v, f = load_triangle_mesh(shared_file("closed/kitten.nf20k.off"))
    plan = plan_morph(sphere(3), v, f, nodes=2000)
    assert plan.genus == 1 == plan.start.counts.genus and len(plan.handles) == 1
    acc = plan.accuracy
    assert acc["mean_to_target"] < 0.005 and acc["mean_from_target"] < 0.005, acc
    assert acc["p95_to_target"] < 0.02 and acc["p95_from_target"] < 0.02, acc
    assert not any("misplaced" in w for w in plan.warnings)


def test_a_target_whose_tunnels_the_copy_does_not_span_is_refused():
    # a torus whose hole is a slit far thinner than the copy's edges: no membrane spans it
    t = trimesh.creation.torus(major_radius=1.0, minor_radius=0.97, major_sections=48, minor_sections=24)
    with pytest.raises(TopologyError, match="1 more handle.*spans only 0 of its tunnels"):
        plan_morph(sphere(2), t.vertices, t.faces, nodes=320)


def test_a_non_manifold_target_is_refused_before_any_fit():
    # two tetrahedra sharing one vertex: separate fans of triangles meet there
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0], [0, 0, -1]], dtype=float)
    tet = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    other = np.array([[0, 4, 5], [0, 6, 4], [0, 5, 6], [4, 6, 5]])
    with pytest.raises(MeshInputError, match="not manifold"):
        plan_morph(sphere(2), v, np.vstack([tet, other]))


def test_cycle_classes_tell_separating_cycles_from_handles():
    m = from_triangles(*load_triangle_mesh(shared_file("closed/eight.off")))
    # a face's boundary separates (class 0); the basis has 2 g independent classes; the thinnest loop does not separate
    off, fv = m.face_offsets, m.face_vertices
    faces = [fv[off[f] : off[f + 1]] for f in (0, 7, 100)]
    assert (cycle_classes(m, faces) == 0).all()
    basis = homology_basis(m)
    assert len(basis) == 4
    assert sorted(cycle_classes(m, basis).tolist()) == [1, 2, 4, 8]
    loop = shortest_nonseparating_cycle(m)
    assert cycle_classes(m, [loop])[0] != 0 and len(set(loop.tolist())) == len(loop)


def test_cut_cycle_removes_every_handle_and_its_inverse_gives_the_mesh_back():
    m = from_triangles(*load_triangle_mesh(shared_file("closed/eight.off")))
    ed = MeshEditor(m)
    for g in (2, 1):
        cur, id_map = ed.to_mesh()
        assert cur.counts.genus == g
        ops = ed.cut_cycle(np.asarray(id_map.node_ids)[shortest_nonseparating_cycle(cur)])
        assert ops[-1].kind == 4 and all(op.kind == 2 for op in ops[:-1])
    out = ed.check()
    assert out.counts.genus == 0 and out.counts.n_ends == 0
    back, _ = ed.transformation().inverse().apply(out, ed.to_mesh()[1])
    np.testing.assert_array_equal(back.neighbors, m.neighbors)
    np.testing.assert_array_equal(back.points, m.points)
    # a path that is not closed is refused, nothing recorded
    n_log = len(ed.log)
    with pytest.raises(TopologyError, match="not neighbours"):
        ed.cut_cycle([0, 1, 2])
    assert len(ed.log) == n_log


def test_linking_numbers_of_circles():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    ring = np.c_[np.cos(t), np.sin(t), 0 * t]
    through = np.c_[1 + np.cos(t), 0 * t, np.sin(t)]
    beside = np.c_[3 + np.cos(t), 0 * t, np.sin(t)]
    assert abs(abs(linking_number(ring, through)) - 1) < 1e-9
    assert linking_number(ring, through) == pytest.approx(-linking_number(ring, through[::-1]))
    assert abs(linking_number(ring, beside)) < 1e-9


def test_the_command_line_morphs_across_structures(tmp_path, spot, capfd):
    start = tmp_path / "sphere.obj"
    trimesh.Trimesh(*ico_triangles(3), process=False).export(start)
    target = shared_file("closed/spot_triangulated.obj")
    out, tj = tmp_path / "out.obj", tmp_path / "t.json"
    code = cli.main(
        [
            "--json",
            "morph",
            str(start),
            str(target),
            str(out),
            "--nodes",
            "2000",
            "--steps",
            "40",
            "--transformation",
            str(tj),
        ]
    )
    text = capfd.readouterr().out
    assert code == 0, text
    report = json.loads(text)
    assert report["converged"] and report["nodes"] >= 2000 - 2
    assert report["across_structures"]["mean_to_target"] < 0.005
    t = Transformation.from_json(tj.read_text())
    assert len(t) == report["across_structures"]["operations"] > 0
    # and the refusal of a target no T is found for (non-manifold: a fin on an edge) comes out as one clear line
    v, f = ico_triangles(3)
    fin = tmp_path / "fin.obj"
    v2 = np.vstack([v, [[2.0, 0.0, 0.0]]])
    trimesh.Trimesh(v2, np.vstack([f, [[f[0][0], f[0][1], len(v)]]]), process=False).export(fin)
    code = cli.main(["morph", str(start), str(fin), str(tmp_path / "x.obj")])
    err = capfd.readouterr().err
    assert code == 2 and "not manifold" in err and "1 edges" in err and not (tmp_path / "x.obj").exists()
