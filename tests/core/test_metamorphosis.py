"""Metamorphosis across structures: T(A -> B) computed by fitting A's copy onto B (core.plan_morph)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from simplex_addon import cli
from simplex_addon.core import (
    MeshInputError,
    TopologyError,
    Transformation,
    from_triangles,
    morph,
    plan_morph,
)
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.topology import MeshEditor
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
    from simplex_addon.core.topology import MeshEditor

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
    # within the accuracy, so the only warning may be the copy's folds (not fold-free yet), counted
    assert all(f"{plan.folds} folded nodes" in w for w in plan.warnings) and len(plan.warnings) == (plan.folds > 0)
    # one replayable, invertible T: its inverse brings the start back to A exactly
    ed = MeshEditor(a)
    plan.transformation.apply(ed)
    back, _ = plan.transformation.inverse().apply(plan.start, ed.to_mesh()[1])
    np.testing.assert_array_equal(back.neighbors, a.neighbors)
    np.testing.assert_allclose(back.points, a.points, atol=1e-12)
    # and the morph lands on the torus at constant volume
    res = morph(plan.start, plan.target_points, steps=40, record_every=10)
    assert res.converged and res.size_error < 1e-9


def test_the_genus_may_change_at_the_membranes_between_two_legs(torus_plan):
    plan, a = torus_plan, sphere(3)
    k = plan.change_step
    assert 0 < k < len(plan.transformation)
    assert set(plan.transformation.kinds[:k]) <= {1, 2} and 3 in set(plan.transformation.kinds[k:])
    # leg 1 keeps A's genus: A (with the fit's T5) into the copy with membranes across the hole
    head, _ = Transformation(plan.transformation.operations[:k]).apply(a)
    np.testing.assert_array_equal(head.neighbors, plan.membrane_start.neighbors)
    assert plan.membrane_start.counts.genus == 0 and fold_count(plan.membrane_start) == 0
    assert plan.membrane_points.shape == (plan.membrane_start.n_nodes, 3)
    # leg 2 starts from the membranes joined where they face each other: the start's structure, genus 1
    np.testing.assert_array_equal(plan.membrane_joined.neighbors, plan.start.neighbors)
    assert plan.membrane_joined.counts.genus == 1
    gap = plan.handles[0]["gap"]
    size = np.linalg.norm(np.ptp(plan.target_points, axis=0))
    assert gap < 0.25 * size  # a short handle there, where on A it would cross the sphere
    for s0, s1 in ((plan.membrane_start, plan.membrane_points), (plan.membrane_joined, plan.target_points)):
        assert morph(s0, s1, steps=30, record_every=10).converged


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
    # the copy renders the eight within the tolerance both ways (measured 0.29 % / 1.5 %, 0.10 % / 0.44 %)
    acc = plan.accuracy
    assert acc["mean_to_target"] < 0.005 and acc["mean_from_target"] < 0.005, acc
    assert acc["p95_to_target"] < 0.02 and acc["p95_from_target"] < 0.02, acc


def test_a_target_of_a_lower_genus_is_refused_with_both_counts():
    with pytest.raises(TopologyError, match="genus 1 and 0 ends, the target genus 0 and 0 ends: removing handles"):
        plan_morph(from_triangles(*_torus()), *ico_triangles(3))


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


def test_open_meshes_are_refused():
    v, f = ico_triangles(2)
    with pytest.raises(TopologyError, match="ends"):
        plan_morph(from_triangles(v, f[1:]), v, f)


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
    # and the refusal of a genus lowered (no T4 yet) comes out as one clear line
    torus = shared_file("closed/torus.off")
    code = cli.main(["morph", str(torus), str(start), str(tmp_path / "x.obj")])
    err = capfd.readouterr().err
    assert code == 2 and "genus 1" in err and "genus 0" in err and not (tmp_path / "x.obj").exists()
