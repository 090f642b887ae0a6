"""Issue 12: every frame of a metamorphosis checked (folds, self-intersections), and its typed errors."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from simplex_addon.core import from_triangles, plan_morph
from simplex_addon.core.errors import DivergenceError, InsideOutError, ParameterError, PlanError, TopologyError
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections, triangle_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.metamorphosis import check_frames
from simplex_addon.core.morph import _Size
from tests.conftest import shared_file
from tests.meshes import sphere


def test_two_crossing_spheres_meet_on_their_circle_and_one_sphere_does_not_cross_itself():
    s = trimesh.creation.icosphere(subdivisions=3)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    assert triangle_self_intersections(v, f).count == 0
    two_v = np.vstack([v, v + [1.0, 0.0, 0.0]])
    two_f = np.vstack([f, f + len(v)])
    res = triangle_self_intersections(two_v, two_f)
    assert res.count > 50
    # unit spheres 1 apart meet on the circle x = 1/2, radius sqrt(3)/2 (up to the facets' chords)
    np.testing.assert_allclose(res.points[:, 0], 0.5, atol=0.02)
    r = np.hypot(res.points[:, 1], res.points[:, 2])
    assert r.max() <= np.sqrt(0.75) + 1e-9 and r.min() > 0.85
    # every pair is one triangle of each sphere
    assert ((res.pairs[:, 0] < len(f)) & (res.pairs[:, 1] >= len(f))).all()
    # apart, they do not cross
    assert triangle_self_intersections(np.vstack([v, v + [2.5, 0.0, 0.0]]), two_f).count == 0


def test_a_cap_pushed_through_the_simplex_sphere_crosses_it_and_neighbours_never_count():
    m = sphere(3)
    assert mesh_self_intersections(m).count == 0
    p = m.points.copy()
    r = np.linalg.norm(p, axis=1).max()
    top = p[:, 2] > 0.5 * r
    p[top, 2] -= 1.2 * r  # the cap goes down through the bottom of the sphere
    res = mesh_self_intersections(m, p)
    assert res.count > 0 and len(res.faces) > 0
    assert res.faces.max() < m.n_faces
    # the crossings are where the moved cap's rim passes through the lower half
    assert (res.points[:, 2] < 0).all()
    with pytest.raises(ParameterError, match="shape"):
        mesh_self_intersections(m, p[:-1])
    with pytest.raises(ParameterError, match="outside"):
        triangle_self_intersections(np.zeros((3, 3)), [[0, 1, 3]])


def test_the_data_targets_do_not_cross_themselves():
    for rel in ("closed/torus.off", "closed/eight.off", "open/eight.hole.off"):
        v, f = load_triangle_mesh(shared_file(rel))
        assert triangle_self_intersections(v, f).count == 0, rel


@pytest.fixture(scope="module")
def torus_off_plan():
    v, f = load_triangle_mesh(shared_file("closed/torus.off"))
    return plan_morph(sphere(3), v, f, nodes=2000)


def test_both_legs_to_torus_off_are_fold_free_and_never_cross_themselves(torus_off_plan):
    plan = torus_off_plan
    # neither A nor B crosses itself, so no frame may
    assert plan.intersections["mesh"] == 0 == plan.intersections["target"]
    assert plan.intersections["copy"] == 0
    assert plan.intersections["membrane_points"] == 0 == plan.intersections["membrane_joined"]
    legs = plan.morph_legs(steps=30, record_every=3)
    assert len(legs) == 2
    for leg in legs:
        assert leg["result"].converged and leg["result"].size_error < 1e-9
        assert len(leg["frames"]) == len(leg["result"].states) > 5
        assert max(c["folds"] for c in leg["frames"]) == 0
        assert max(c["intersections"] for c in leg["frames"]) == 0
    # check_frames is fold_count and the crossing count, frame by frame
    s0, s1 = plan.legs[1]
    (c,) = check_frames(s0, [s1])
    x = mesh_self_intersections(s0, s1)
    assert c == dict(folds=fold_count(s0, s1), intersections=x.count, complete=True) and x.complete


def test_the_first_leg_ends_on_the_copy_with_membranes_across_the_tunnel(torus_off_plan):
    plan = torus_off_plan
    v, f = load_triangle_mesh(shared_file("closed/torus.off"))
    diag = np.linalg.norm(np.ptp(v, axis=0))
    # the nodes the copy keeps are where the copy has them: on B, the membranes' own nodes span the hole
    from simplex_addon.core.fitting import MeshTarget

    _, d = MeshTarget(v, f).closest(plan.membrane_points)
    on_b = d < 0.005 * diag
    assert on_b.mean() > 0.9
    far = plan.membrane_points[~on_b]
    assert np.hypot(far[:, 0], far[:, 1]).max() < 0.9  # inside the hole (torus.off: tube from 0.75 to 1.25)
    # the second leg starts where the first ended: the genus changes, the surface stays
    assert fold_count(plan.membrane_joined) == 0 == fold_count(plan.membrane_start, plan.membrane_points)


def test_a_morph_turned_inside_out_raises_a_typed_error_both_old_handlers_catch():
    m = sphere(2)
    size = _Size(m, "volume", m.points, m.points)
    with pytest.raises(InsideOutError, match="inside out at step 7") as info:
        size.apply(m.points * [1.0, 1.0, -1.0], 0.5, 7)
    assert info.value.step == 7 and info.value.size < 0
    assert isinstance(info.value, ParameterError) and isinstance(info.value, DivergenceError)


def test_a_plan_that_finds_no_t_names_the_pair_and_the_step():
    # a torus whose hole is a slit far thinner than the copy's edges: no membrane spans it
    t = trimesh.creation.torus(major_radius=1.0, minor_radius=0.97, major_sections=48, minor_sections=24)
    with pytest.raises(PlanError) as info:
        plan_morph(sphere(2), t.vertices, t.faces, nodes=320)
    err = info.value
    assert isinstance(err, TopologyError)
    assert "genus 0, 0 ends" in err.pair and "genus 1, 0 ends" in err.pair and "320 nodes" in err.pair
    assert "tunnel" in err.step
    assert str(err).startswith("no T(A -> B) for the mesh (320 nodes") and "spans only 0 of its tunnels" in str(err)
    assert isinstance(err.__cause__, TopologyError) and not isinstance(err.__cause__, PlanError)


def test_an_eight_with_a_hole_is_fitted_from_its_own_shape_not_wrapped_twice_round_the_eight():
    # the relaxed blob of a genus-2 mesh loses where its handles are: its copy wrapped the eight 2.6 times over
    # (13,510 crossing triangle pairs, 93 folded nodes, p95 1.5 %); A's own shape on B's frame lands once
    a = from_triangles(*load_triangle_mesh(shared_file("open/eight.hole.off")))
    vb, tb = load_triangle_mesh(shared_file("closed/eight.off"))
    plan = plan_morph(a, vb, tb, nodes=2500)
    assert plan.genus == 2 == plan.start.counts.genus and plan.ends == 0
    assert plan.intersections["copy"] == 0 == plan.intersections["target"]
    assert plan.folds == 0
    from simplex_addon.core import SimplexMesh, to_triangles

    v, t = to_triangles(SimplexMesh(plan.target_points, plan.start.neighbors, plan.start.corner_faces))

    def area(v, t):
        return 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum()

    assert abs(area(v, t) / area(vb, tb) - 1.0) < 0.05
    acc = plan.accuracy
    assert max(acc["mean_to_target"], acc["mean_from_target"]) < 0.005, acc
    assert max(acc["p95_to_target"], acc["p95_from_target"]) < 0.02, acc
