"""Shape memory that holds any shape (issue 8): fixed points, stability, conic points, divergence.

The meshes are real ones from ../shared/data, and fits of them: their nodes have feet
outside the neighbour triangle (eps < 0) and outside the circumcircle (d > r), where the
paper's (eps, phi) shape memory does not hold the rest shape.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from simplex_addon.core import (
    ParameterError,
    Solver,
    SolverParams,
    capture_rest_shape,
    from_triangles,
    local_geometry,
    mesh_volume,
    similarity_deviation,
)
from simplex_addon.core.errors import DivergenceError
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.mesh import SimplexMesh
from simplex_addon.core.shape_memory import MorphPath, NewtonMemory, ShapeMemory, fit_rotations, star_hessian
from tests.conftest import shared_file
from tests.meshes import saved_arrays

MEMORY = SolverParams(phi_target="rest", eps_target="rest")


def converted(rel):
    v, f = load_triangle_mesh(shared_file(rel))
    return from_triangles(v, f)


def mean_edge(m, p=None):
    p = m.points if p is None else p
    return float(np.linalg.norm(p[m.neighbors[:, 0]] - p, axis=1).mean())


@pytest.fixture(scope="module")
def fitted_sphere():
    """A 1,280-node sphere fitted to Spot: many nodes with eps < 0 and d > r.

    Saved (tests/data/spot_fitted_sphere.npz) from ``fit(MeshTarget(spot), [FitStage(2, steps=300,
    attraction=0.5, range_edges=30.0), FitStage(3, steps=300, attraction=0.3, range_edges=6.0)])`` with
    numpy 1.26.4: a fit is chaotic in its start, and the PCA start's last bits differ under numpy 2.5's
    LAPACK (1e-15, grown to 0.92 of the mesh by the fit), so fitted here the tests would hold a different
    shape on each build (on 2.5's, the drag below lands near a second equilibrium of shape memory, two
    nodes folded, where Newton's step lingers some 450 steps before it comes back).
    """
    points, neighbors, corner_faces, face_is_end = saved_arrays(
        "spot_fitted_sphere", "points", "neighbors", "corner_faces", "face_is_end"
    )
    return SimplexMesh(points, neighbors, corner_faces, face_is_end)


def test_rotation_fit_recovers_rotations_from_any_start():
    rng = np.random.default_rng(3)
    true = Rotation.random(500, random_state=rng).as_matrix()  # (k, 3, 3)
    stretch = np.eye(3) + 0.2 * rng.normal(size=(500, 3, 3))
    stretch = stretch @ stretch.transpose(0, 2, 1)  # symmetric positive: polar factor is `true`
    m = np.moveaxis(true @ stretch, 0, -1)
    r = fit_rotations(m, iterations=6)  # the iteration, then SVD where it has not converged
    np.testing.assert_allclose(np.moveaxis(r, -1, 0), true, atol=1e-9)


@pytest.mark.parametrize(
    "rel",
    [
        "closed/spot_triangulated.obj",
        "closed/armadillo_1k.off",
        "closed/bob_tri.obj",
        "closed/fertility.off",
        "closed/hand_surface.off",
        "open/face.obj",
        "open/halftunnel.off",
    ],
)
def test_a_captured_shape_is_at_rest_and_comes_back_from_a_perturbation(rel):
    """The issue's target: a 1e-6-edge perturbation is gone (below 1e-8 edges) within 1,000 steps.

    Newton's step (the default below NEWTON_LIMIT nodes) gets there within 500 on every mesh
    (within 300 on most: the face scan was at 1.1e-8 edges after 300 steps and 2.0e-9 after 500
    on an AMD EPYC, whose roundings differ); the explicit force alone leaves 1-5e-7 edges after
    1,000 (the slow bending modes).
    """
    m = converted(rel)
    edge = mean_edge(m)
    sol = Solver(m, MEMORY)
    assert np.abs(sol.internal_force()).max() < 1e-12 * edge  # a fixed point, every node
    rng = np.random.default_rng(0)
    start = m.points + 1e-6 * edge * rng.uniform(-1.0, 1.0, m.points.shape)
    sol.set_points(start)
    before = similarity_deviation(sol.points, m.points)
    sol.step(500)
    after = similarity_deviation(sol.points, m.points)
    assert np.isfinite(sol.points).all()
    assert after < 1e-8 * edge, (before / edge, after / edge)
    # the paper's explicit scheme on the same stars decays too, but slowly: it never drifts
    slow = Solver(m, replace(MEMORY, memory_step="explicit"), rest=capture_rest_shape(m))
    slow.set_points(start)
    slow.step(300)
    assert 1e-8 * edge < similarity_deviation(slow.points, m.points) < before


def test_projective_memory_holds_a_closed_mesh_and_auto_goes_explicit_past_the_newton_limit(monkeypatch):
    """The projective step (asked for) reaches the 1e-8 target on closed meshes.

    Measured 1.5e-9 edges after 1,000 steps on the armadillo; on open sheets it stalls near the
    explicit force's figures. Beyond NEWTON_LIMIT free nodes "auto" takes the explicit force.
    """
    from simplex_addon.core.solver import solver as solver_module

    m = converted("closed/armadillo_1k.off")
    edge = mean_edge(m)
    start = m.points + 1e-6 * edge * np.random.default_rng(0).uniform(-1, 1, m.points.shape)
    sol = Solver(m, replace(MEMORY, memory_step="projective"))
    sol.set_points(start)
    sol.step(1)
    assert sol._memory_step()[0] == "projective"
    assert sol._newton is None  # nothing factorised for Newton
    sol.step(799)
    assert similarity_deviation(sol.points, m.points) < 1e-8 * edge
    nails = [0, 500, 1000]
    sol.nail(nails)
    sol.set_points(start)
    sol.step(200)
    np.testing.assert_array_equal(sol.points[nails], start[nails])
    assert np.isfinite(sol.points).all()
    monkeypatch.setattr(solver_module, "NEWTON_LIMIT", 100)
    auto = Solver(m, MEMORY)
    auto.step(1)
    assert auto._memory_step()[0] == "explicit" and auto._newton is None


def test_the_default_rest_shape_is_the_initial_one_even_after_set_points():
    """A solver given no rest shape remembers the positions it was made with, not later ones."""
    m = converted("closed/armadillo_1k.off")
    edge = mean_edge(m)
    sol = Solver(m, MEMORY)
    sol.set_points(m.points + 0.05 * edge * np.random.default_rng(5).uniform(-1, 1, m.points.shape))
    sol.step(200)
    assert similarity_deviation(sol.points, m.points) < 1e-8 * edge


def test_newton_step_is_the_inverse_hessian_of_the_stars_on_a_real_mesh():
    """H of star_hessian is the Jacobian of the goals' residual, up to the scale's rank-one term."""
    m = converted("open/face.obj")
    y = m.points
    n = len(y)
    h = star_hessian(m.neighbors, y)
    assert abs(h - h.T).max() < 1e-12
    rigid = np.cross([0.3, -0.2, 0.5], y - y.mean(0)) + [1.0, 2.0, 3.0]
    assert np.abs(h @ rigid.ravel()).max() < 1e-10 * np.abs(rigid).max()
    memory = ShapeMemory(m.neighbors, y)
    delta = 1e-7 * mean_edge(m) * np.random.default_rng(2).standard_normal((n, 3))
    x = np.ascontiguousarray((y + delta).T)
    resid = memory.goals(x) - x
    pred = -(h @ delta.ravel()).reshape(n, 3).T / 4.0
    assert np.abs(resid - pred).max() < 0.01 * np.abs(resid).max()
    # Newton's steps undo the displacement, up to a similarity (the rigid motions and the size are
    # free), to the round-off floor of the face's softest bending (1e-6 of the stiffest mode)
    newton = NewtonMemory(m.neighbors, y)
    x = np.ascontiguousarray((y + 10.0 * delta).T)  # 1e-6 edges
    before = similarity_deviation(x.T, y)
    for _ in range(2):
        x = x + newton.direction(memory.goals(x) - x, x)
    assert similarity_deviation(x.T, y) < 1e-8 * mean_edge(m) < 0.01 * before


def test_newton_holds_nails_and_a_partly_remembered_mesh():
    m = converted("closed/bunny.off")
    edge = mean_edge(m)
    sol = Solver(m, MEMORY)
    start = m.points + 0.02 * edge * np.random.default_rng(4).uniform(-1, 1, m.points.shape)
    sol.set_points(start)
    nails = np.arange(0, m.n_nodes, 97)
    sol.nail(nails)
    sol.step(300)
    np.testing.assert_array_equal(sol.points[nails], start[nails])
    # the nailed nodes are off the rest shape, so the rest cannot be reached exactly; the others
    # settle: Newton's system holds the nails where they are
    info = sol.step(1)
    assert info.residual < 1e-9
    assert similarity_deviation(sol.points, m.points) < 0.05 * edge


def test_a_fit_of_real_data_holds_its_own_shape(fitted_sphere):
    m = fitted_sphere
    g = local_geometry(m.points, m.neighbors)
    assert (g.eps.min(axis=1) < 0).sum() > 20 and (g.d > g.radii).sum() > 0  # the nodes the paper cannot hold
    edge = mean_edge(m)
    sol = Solver(m, MEMORY)
    assert np.abs(sol.internal_force()).max() < 1e-12 * edge
    sol.set_points(m.points + 1e-6 * edge * np.random.default_rng(1).uniform(-1, 1, m.points.shape))
    before = similarity_deviation(sol.points, m.points)
    sol.step(500)
    # the paper's force drifted hundreds of edges; Newton's step brings it back to round-off
    assert similarity_deviation(sol.points, m.points) < 1e-8 * edge < 0.01 * before


def test_shape_memory_brings_a_dragged_fit_back_and_is_free_of_similarity(fitted_sphere):
    m = fitted_sphere
    rot = Rotation.from_rotvec([0.4, -1.2, 2.0]).as_matrix()
    moved = 2.5 * m.points @ rot.T + [3.0, -1.0, 7.0]
    sol = Solver(m, MEMORY, rest=capture_rest_shape(m))
    sol.set_points(moved)
    assert np.abs(sol.internal_force()).max() < 1e-11 * mean_edge(m, moved)  # any similar copy is at rest
    pulled = moved.copy()
    pulled[:40] += 2.0 * mean_edge(m, moved) * np.array([0.3, 0.5, 0.8])  # a patch dragged off
    sol.set_points(pulled)
    d0 = similarity_deviation(pulled, m.points)
    sol.step(500)
    d1 = similarity_deviation(sol.points, m.points)
    sol.step(1000)
    d2 = similarity_deviation(sol.points, m.points)
    # Newton's step undoes a large drag in a few hundred steps: measured 0.154 -> 1.7e-11 in 500
    # (the explicit force alone: 0.025 after 1,500, its slowest modes swing whole parts)
    assert d1 < 1e-8 * np.ptp(moved) and d2 < 1e-8 * np.ptp(moved)
    slow = Solver(m, replace(MEMORY, memory_step="explicit"), rest=capture_rest_shape(m))
    slow.set_points(pulled)
    slow.step(500)
    assert 1e-3 * d0 < similarity_deviation(slow.points, m.points) < 0.5 * d0


def test_a_conic_point_and_a_ridge_settle():
    """User angles stay out of the continuity means, and the size does not leak: the volume stays
    bounded and stops changing.

    Before, the constrained nodes fed their neighbours' means: a conic point's volume grew
    1.2x -> 6.3x between 2k and 18k steps, a phi* = 0.6 ridge's radius 4.6 -> 90 in 2k steps.
    """
    ico = trimesh.creation.icosphere(subdivisions=3)
    m = from_triangles(ico.vertices, ico.faces)
    m.points[:] /= np.linalg.norm(m.points, axis=1)[:, None]
    g0 = local_geometry(m.points, m.neighbors)
    v0 = mesh_volume(m)
    ridge = np.flatnonzero(np.abs(m.points[:, 2]) < 0.08)
    for nodes, values, settles in (([0], g0.phi[[0]] + 0.6, False), (ridge, 0.6, True)):
        sol = Solver(m, SolverParams(alpha_tangent=0.3, alpha_normal=0.5, gamma=0.2))
        sol.set_phi_target("user", nodes, values=values)
        res = sol.run(30000 if settles else 18000, tol=1e-6)
        v1 = mesh_volume(m, sol.points)
        # bounded: the size is held (Solver._hold_size), the ridge's lens is 0.86 of the sphere
        assert 0.5 * v0 < v1 < 2.0 * v0
        if settles:
            assert res.converged, res.last.residual  # an equilibrium, not a transient
        sol.step(2000)
        # and it stays there (a residual of 1e-6 edges a step moves the volume by ~2e-4 in 2,000)
        assert mesh_volume(m, sol.points) == pytest.approx(v1, rel=1e-3)
        g = local_geometry(sol.points, m.neighbors)
        assert np.abs(g.phi[nodes] - values).max() < 0.05


def test_unstable_settings_are_refused_or_stopped():
    ico = trimesh.creation.icosphere(subdivisions=2)
    m = from_triangles(ico.vertices, ico.faces)
    with pytest.raises(ParameterError, match="gamma \\(damping\\) must be at least"):
        SolverParams(gamma=0.0)
    with pytest.raises(ParameterError, match="must be a number"):
        SolverParams(alpha_normal=True)
    with pytest.raises(ParameterError, match="must be a number"):
        SolverParams(rigidity="2")
    # a remembered shape that is folded (nodes pushed through their neighbours) with no step clamp
    rest = m.points * np.where(np.arange(m.n_nodes) % 3 == 0, -0.5, 1.0)[:, None]
    sol = Solver(
        m,
        SolverParams(
            phi_target="rest", eps_target="even", gamma=0.01, max_step=None, alpha_normal=0.5, alpha_tangent=0.5
        ),
        rest=capture_rest_shape(rest, m.neighbors),
    )
    sol.external_only[:] = False
    sol.extra_forces.append(lambda p, pp, n: 0.05 * (p - p.mean(0)))  # a force that blows it up
    with pytest.raises(DivergenceError, match="raise the damping"):
        sol.step(3000)


def test_the_morph_path_starts_and_ends_exactly():
    m = converted("closed/armadillo_1k.off")
    sphere = m.points - m.points.mean(0)
    sphere /= np.linalg.norm(sphere, axis=1)[:, None]
    target = 3.0 * m.points @ Rotation.from_rotvec([0.5, 0.2, -1.0]).as_matrix().T + 10.0
    path = MorphPath(m.neighbors, sphere, target)
    np.testing.assert_allclose(path.shape(0.0), sphere, atol=1e-12)
    assert similarity_deviation(path.shape(1.0), m.points) < 1e-9 * np.ptp(m.points)
    memory = ShapeMemory(m.neighbors, m.points)
    pt = np.ascontiguousarray(path.shape(1.0).T)
    np.testing.assert_allclose(memory.goals(pt), pt, atol=1e-10)


def test_the_morph_path_between_its_solved_times_is_the_exact_path():
    # the path is solved at a few Chebyshev-Lobatto times and interpolated in between: at any
    # time it must be the path's own solve, to round-off, on a real mesh and a far target
    m = converted("closed/spot_triangulated.obj")
    c = m.points.mean(0)
    cast = (
        c
        + (m.points - c)
        * (0.2 + 0.8 * np.linalg.norm(m.points - c, axis=1).max() / np.linalg.norm(m.points - c, axis=1))[:, None]
    )
    target = cast @ Rotation.from_rotvec([2.0, -1.0, 0.5]).as_matrix().T * 0.3
    path = MorphPath(m.neighbors, m.points, target)
    assert path._x is not None, "the interpolant was refused"
    size = np.ptp(m.points, axis=0).max()
    for t in (1e-4, 0.013, 0.25, 0.5, 0.731, 0.9999):
        np.testing.assert_allclose(path.shape(t), path.exact(t), atol=1e-10 * size, rtol=0)
    np.testing.assert_allclose(path.shape(0.0), m.points, atol=1e-14 * size, rtol=0)  # A itself


def hemisphere():
    ico = trimesh.creation.icosphere(subdivisions=3)
    keep = ico.vertices[ico.faces].mean(axis=1)[:, 2] > 0.0
    sub = trimesh.Trimesh(ico.vertices, ico.faces[keep], process=False)
    sub.remove_unreferenced_vertices()
    return from_triangles(sub.vertices, sub.faces)


def solve_open(m, with_ends: bool, steps=1000, hold=True, points=False):
    from simplex_addon.core import end_contour_specs, install_contours, mesh_area

    sol = Solver(m, SolverParams())
    sol.hold_area = hold
    if with_ends:
        specs = end_contour_specs(m)
        assert list(specs) == [f"end.{k}" for k in range(m.n_ends)]
        assert install_contours(m, sol, specs) == list(specs)
    sol.step(steps)
    ratio = mesh_area(m, sol.points) / mesh_area(m)
    return (ratio, sol.points) if points else ratio


def test_ends_driven_by_their_contours_keep_an_open_mesh():
    m = hemisphere()
    assert m.n_ends == 1
    assert solve_open(m, False) < 0.5  # nothing holds the rim: it collapses
    assert solve_open(m, True) == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("rel", ["open/halftunnel.off", "open/face.obj"])
def test_real_open_meshes_keep_their_area_and_their_shape(rel):
    """A default solve of a converted scan keeps its area within 1 % (the issue's target).

    Curvature continuity smooths detail away: unheld, the face and the rabbit lose about 4.5 %
    of their area in 1,000 steps with their rims driven, as much as with the rims nailed (and
    without the contours 67 % and 16 %). The solver scales an open mesh whose ends are driven
    by their contours back to its area after every step; that scaling changes the size only,
    not the shape the smoothing gives.
    """
    from simplex_addon.core import shape_distance

    m = converted(rel)
    assert m.n_ends >= 1
    kept, held = solve_open(m, True, points=True)
    assert abs(kept - 1.0) < 0.01
    loose, unheld = solve_open(m, True, hold=False, points=True)
    assert shape_distance(held, unheld) < 1e-4  # the same shape, another size
    assert solve_open(m, False, steps=300) < min(kept, loose)  # the rims were what held them
    # nothing hides a collapse: an end nothing drives is not held
    sol = Solver(m, SolverParams())
    sol.step(1)
    assert not sol._hold_area_applies()
