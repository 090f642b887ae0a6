"""The deformation solver (SIMPLEX_MATH.md 3): invariants and known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from simplex_addon.core import ParameterError, local_geometry, mesh_volume
from simplex_addon.core.solver import (
    RestShape,
    Solver,
    SolverParams,
    averaging_matrix,
    capture_rest_shape,
    relax,
)
from tests.meshes import sphere


def sphere_mesh(subdivisions=3, radius=1.0):
    return sphere(subdivisions, radius=radius)


def mean_edge(m, points=None):
    p = m.points if points is None else points
    e = m.edges
    return float(np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1).mean())


def similarity_residual(p, q):
    """RMS distance between q and the best similarity image of p, over q's RMS size."""
    p0 = p - p.mean(0)
    q0 = q - q.mean(0)
    u, s, vt = np.linalg.svd(p0.T @ q0)
    dfix = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    rot = u @ dfix @ vt
    scale = (s * np.diag(dfix)).sum() / (p0 * p0).sum()
    res = scale * p0 @ rot - q0
    return float(np.sqrt((res * res).sum(1).mean()) / np.sqrt((q0 * q0).sum(1).mean()))


def noisy(points, sigma, seed=0):
    return points + np.random.default_rng(seed).normal(size=points.shape) * sigma


def random_similarity(seed=1):
    rng = np.random.default_rng(seed)
    rot = Rotation.random(random_state=rng).as_matrix()
    return rot, rng.normal(size=3) * 5.0, 3.7


def test_rest_shape_force_is_zero_and_invariant_under_similarity():
    m = sphere_mesh(3)
    m.points[:] = noisy(m.points * [1.0, 0.7, 0.5], 0.05 * mean_edge(m))
    sol = Solver(m, SolverParams(phi_target="rest", eps_target="rest"))
    edge = mean_edge(m)
    assert np.abs(sol.internal_force()).max() < 1e-13 * edge
    rot, shift, scale = random_similarity()
    moved = scale * m.points @ rot.T + shift
    sol.set_points(moved)
    assert np.abs(sol.internal_force()).max() < 1e-12 * scale * edge
    # the rest shape itself is free of position, orientation and scale
    r0 = capture_rest_shape(m)
    r1 = capture_rest_shape(moved, m.neighbors)
    np.testing.assert_allclose(r1.eps, r0.eps, atol=1e-11)
    np.testing.assert_allclose(r1.phi, r0.phi, atol=1e-11)


def test_shape_memory_returns_to_rest_up_to_similarity():
    m = sphere_mesh(3)
    rest_points = noisy(m.points * [1.0, 0.7, 0.5], 0.004)  # an irregular, non-spherical rest shape (eps > 0)
    rest = capture_rest_shape(rest_points, m.neighbors)
    start = noisy(rest_points, 0.05 * mean_edge(m, rest_points), seed=5)
    sol = Solver(
        m,
        SolverParams(alpha_tangent=0.5, alpha_normal=0.5, gamma=0.15, phi_target="rest", eps_target="rest"),
        rest=rest,
    )
    sol.set_points(start)
    before = similarity_residual(rest_points, start)
    sol.run(4000, tol=1e-12)
    after = similarity_residual(rest_points, sol.points)
    assert before > 5e-3
    assert after < 1e-3, (before, after)


def test_noisy_sphere_becomes_a_sphere_and_keeps_its_volume():
    m = sphere_mesh(3)
    v0 = mesh_volume(m)
    sol = Solver(m, SolverParams(alpha_tangent=0.5, alpha_normal=0.5, gamma=0.1))
    sol.set_points(noisy(m.points, 0.05 * mean_edge(m), seed=2))
    sol.run(3000, tol=1e-10)
    q = sol.points
    radius = np.linalg.norm(q - q.mean(0), axis=1)
    assert (radius.max() - radius.min()) / radius.mean() < 1e-3
    assert abs(mesh_volume(m, q) / v0 - 1.0) < 0.01


def bump(m, height=0.25):
    """Push node 0 and its first ring outward."""
    p = m.points.copy()
    ring = np.unique(np.r_[0, m.neighbors[0], m.neighbors[m.neighbors[0]].ravel()])
    p[ring] *= 1.0 + height * np.where(ring == 0, 1.0, 0.5)[:, None]
    return p


@pytest.mark.parametrize("continuity", ["curvature", "angle"])
def test_bump_flattens_back_under_curvature_continuity(continuity):
    m = sphere_mesh(3)
    p = bump(m)
    params = SolverParams(alpha_tangent=0.5, alpha_normal=0.5, gamma=0.1, rigidity=2, continuity=continuity)
    sol = Solver(m, params)
    sol.set_points(p)
    h0 = np.linalg.norm(p[0]) - 1.0
    sol.step(800)
    q = sol.points
    c = q.mean(0)
    h1 = np.linalg.norm(q[0] - c) - np.median(np.linalg.norm(q - c, axis=1))
    assert abs(h1) < 0.05 * h0, (h0, h1)


def test_bump_stays_without_the_normal_term():
    # the ITK bug (L evaluated with phi instead of phi*) makes the normal force zero:
    # with alpha_normal = 0 the bump must stay, so the test above proves the normal term acts
    m = sphere_mesh(3)
    p = bump(m)
    sol = Solver(m, SolverParams(alpha_tangent=0.5, alpha_normal=0.0, gamma=0.1, rigidity=2))
    # Without the normal term nothing restores the surface: measured, the mesh's box grows 10x
    # in 800 steps, which a solve now stops as divergence (DivergenceError). Over the first 100
    # steps, while it is still whole, the bump stays where the normal term flattens it.
    sol.set_points(p)
    sol.step(100)
    q = sol.points
    c = q.mean(0)
    h1 = np.linalg.norm(q[0] - c) - np.median(np.linalg.norm(q - c, axis=1))
    assert h1 > 0.5 * (np.linalg.norm(p[0]) - 1.0)


def run_noisy(params, steps=10000, seed=0):
    m = sphere_mesh(2)
    sol = Solver(m, params)
    # rough start: 30% of an edge of noise, and two nodes with user angles
    sol.set_points(noisy(m.points, 0.3 * mean_edge(m), seed=seed))
    sol.set_phi_target("user", [3, 7], values=[0.8, -0.5])
    size0 = np.ptp(sol.points, axis=0).max()
    energies = [sol.step(100).energy for _ in range(steps // 100)]
    q = sol.points
    assert np.isfinite(q).all()
    assert np.isfinite(energies).all() and max(energies) < 10.0, (params, max(energies))
    return np.ptp(q, axis=0).max() / size0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_parameters_stay_finite_and_bounded_for_10000_steps(seed):
    rng = np.random.default_rng(seed)
    params = SolverParams(
        alpha_tangent=rng.uniform(0.05, 0.5),
        alpha_normal=rng.uniform(0.05, 0.5),
        gamma=rng.uniform(0.05, 1),
        rigidity=int(rng.integers(1, 4)),
        continuity=("curvature", "angle")[seed % 2],
    )
    # two user-angle nodes on a sphere: a noisy start settles at about its own size
    assert 0.7 < run_noisy(params, seed=seed) < 1.5, params


@pytest.mark.parametrize(
    "corner",
    [
        dict(alpha_tangent=0.5, alpha_normal=0.5, gamma=0.01),
        dict(alpha_tangent=0.0, alpha_normal=0.5, gamma=0.01),
        dict(alpha_tangent=0.5, alpha_normal=0.0, gamma=0.01),
    ],
)
def test_extreme_parameters_never_produce_nan(corner):
    # Barely damped, or without one of the two restoring forces, a noisy mesh need not settle
    # (it may drift or collapse; see SolverParams); it must stay finite, or stop with a
    # DivergenceError that names the damping, never blow up silently.
    from simplex_addon.core.errors import DivergenceError

    try:
        ratio = run_noisy(SolverParams(rigidity=3, **corner), steps=5000)
    except DivergenceError as exc:
        assert "damping" in str(exc)
    else:
        assert 0.05 < ratio < 2.0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"alpha_tangent": -0.1},
        {"alpha_tangent": 0.51},
        {"alpha_normal": 0.6},
        {"alpha_normal": float("nan")},
        {"gamma": 1.5},
        {"gamma": -0.01},
        {"rigidity": 0},
        {"rigidity": 1.5},
        {"rigidity": 11},
        {"max_step": 0.0},
        {"max_step": 2.0},
        {"height_limit": 0.0},
        {"phi_target": "sharp"},
        {"eps_target": "odd"},
        {"continuity": "mean"},
        {"alpha_normal": "a lot"},
    ],
)
def test_out_of_range_parameters_raise(kwargs):
    with pytest.raises(ParameterError) as exc:
        SolverParams(**kwargs)
    assert list(kwargs)[0] in str(exc.value)


def test_bad_per_node_settings_raise():
    m = sphere_mesh(1)
    sol = Solver(m)
    with pytest.raises(ParameterError, match="outside"):
        sol.nail([0, m.n_nodes])
    with pytest.raises(ParameterError, match="needs values"):
        sol.set_phi_target("user", [1])
    with pytest.raises(ParameterError, match="pi"):
        sol.set_phi_target("user", [1], values=[4.0])
    with pytest.raises(ParameterError, match="targets"):
        sol.drag([1, 2], [[0, 0, 0]])
    with pytest.raises(ParameterError, match="nodes"):
        Solver(m, rest=RestShape(np.zeros((3, 3)), np.zeros(3)))
    sol.extra_forces.append(lambda p, pp, n: np.zeros((3, 3)))
    with pytest.raises(ParameterError, match="shape"):
        sol.step()
    with pytest.raises(ParameterError, match="k"):
        sol.step(0)


def test_nailed_nodes_do_not_move():
    m = sphere_mesh(2)
    start = noisy(m.points, 0.2 * mean_edge(m), seed=3)
    sol = Solver(m, SolverParams(gamma=0.1))
    sol.set_points(start)
    nails = np.arange(0, m.n_nodes, 7)
    sol.nail(nails)
    sol.step(300)
    q = sol.points
    np.testing.assert_array_equal(q[nails], start[nails])
    free = np.setdiff1d(np.arange(m.n_nodes), nails)
    assert np.linalg.norm(q[free] - start[free], axis=1).max() > 0.05 * mean_edge(m)


def test_dragged_nodes_reach_their_target_and_neighbours_follow():
    m = sphere_mesh(3)
    sol = Solver(m, SolverParams(alpha_tangent=0.3, alpha_normal=0.3, gamma=0.2))
    far = int(np.argmin(m.points[:, 2]))
    sol.nail([far])
    node = int(np.argmax(m.points[:, 2]))
    target = m.points[node] + [0.0, 0.0, 0.5]
    sol.drag([node], [target], steps=50)
    sol.step(400)
    q = sol.points
    np.testing.assert_array_equal(q[node], target)
    lift = q[m.neighbors[node], 2] - m.points[m.neighbors[node], 2]
    assert (lift > 0.25).all(), lift  # the neighbours came along, most of the way
    np.testing.assert_array_equal(q[far], m.points[far])


def test_extra_force_hook_and_external_only_mask():
    m = sphere_mesh(2)
    sol = Solver(m, SolverParams(gamma=1.0))
    seen = {}

    def push(points, prev, normals):
        seen["shapes"] = (points.shape, prev.shape, normals.shape)
        seen["unit"] = np.linalg.norm(normals, axis=1)
        return 0.01 * normals

    sol.extra_forces.append(push)
    info = sol.step()
    assert seen["shapes"] == ((m.n_nodes, 3),) * 3
    np.testing.assert_allclose(seen["unit"], 1.0)
    assert info.residual > 0
    # a sphere inflates under a uniform normal push: every node moved out by 0.01
    np.testing.assert_allclose(np.linalg.norm(sol.points, axis=1), 1.01, atol=2e-3)
    sol.extra_forces.clear()
    sol.set_points(noisy(m.points, 0.1 * mean_edge(m)))
    sol.external_only[:10] = True
    f = sol.internal_force()
    assert np.all(f[:10] == 0) and np.abs(f[10:]).max() > 0


def test_user_angle_makes_a_conic_point():
    m = sphere_mesh(3)
    g0 = local_geometry(m.points, m.neighbors)
    node = 0
    target = g0.phi[node] + 0.6
    sol = Solver(m, SolverParams(alpha_tangent=0.3, alpha_normal=0.5, gamma=0.2))
    sol.set_phi_target("user", [node], values=[target])
    sol.step(2000)
    g = local_geometry(sol.points, m.neighbors)
    assert abs(g.phi[node] - target) < 0.02, (g.phi[node], target)
    assert np.linalg.norm(sol.points[node] - sol.points.mean(0)) > 1.05


def test_a_bound_given_through_float32_is_the_bound():
    # Blender's FloatProperty keeps 0.01 as the float32 0.0099999998: the least damping the panel
    # offers must be accepted, as the bound itself, while a value really below it is still refused
    least = float(np.float32(0.01))
    assert least < 0.01
    assert SolverParams(gamma=least).gamma == 0.01
    assert SolverParams(alpha_normal=float(np.float32(0.5))).alpha_normal == 0.5
    with pytest.raises(ParameterError, match="gamma"):
        SolverParams(gamma=0.0099)
    # an open end stays open: a finite value under an infinite bound is itself
    from simplex_addon.core.solver.params import _check_range

    assert _check_range("tol", 1e-10, 0.0, np.inf) == 1e-10


def _angular_velocity(x0, x1):
    """The rigid rotation (rad a step) that best explains the step x0 -> x1."""
    q = x0 - x0.mean(0)
    basis = np.stack([np.cross(e, q).ravel() for e in np.eye(3)], axis=1)
    return np.linalg.lstsq(basis, (x1 - x0).ravel(), rcond=None)[0]


@pytest.mark.parametrize("kind", ["conic point", "flattened cap"])
def test_one_sided_constraints_do_not_spin_a_free_mesh(kind):
    # a conic point's internal forces exert a net torque in the discrete scheme: the sphere
    # used to spin at 8e-7 rad a step for ever and never came to rest
    m = sphere_mesh(2)
    sol = Solver(m, SolverParams(alpha_tangent=0.3, alpha_normal=0.5, gamma=0.2))
    if kind == "conic point":
        sol.set_phi_target("user", [0], values=local_geometry(m.points, m.neighbors).phi[[0]] + 0.6)
    else:
        sol.set_phi_target("flat", np.flatnonzero(m.points @ [0.3, 0.5, 1.0] > 0.6))  # off every symmetry axis
    sol.step(3000)
    x0 = sol.points
    sol.step(1)
    w = _angular_velocity(x0, sol.points)
    assert np.linalg.norm(w) < 1e-12, w
    # the shape is untouched by the hold: the constraint still holds
    if kind == "conic point":
        g = local_geometry(sol.points, m.neighbors)
        assert g.phi[0] == pytest.approx(local_geometry(m.points, m.neighbors).phi[0] + 0.6, abs=0.02)


def test_a_free_mesh_keeps_the_spin_it_was_given():
    # the hold keeps the angular velocity as it was, damped; it does not stop a turning mesh dead
    m = sphere_mesh(2, radius=1.0)
    sol = Solver(m, SolverParams(gamma=0.2))
    sol.set_phi_target("user", [0], values=local_geometry(m.points, m.neighbors).phi[[0]])
    turn = Rotation.from_rotvec([0.0, 0.0, 1e-3]).as_matrix()
    sol.set_points(m.points @ turn.T, keep_velocity=False)
    sol.set_points(m.points @ turn.T @ turn.T, keep_velocity=False)
    p0 = sol.points
    sol._Xp[...] = (m.points @ turn.T).T  # one step ago: turned by 1e-3 rad less
    sol._omega = np.array([0.0, 0.0, 1e-3])
    sol.step(1)
    w = _angular_velocity(p0, sol.points)
    assert w[2] == pytest.approx(1e-3 * 0.8, rel=1e-3)


def _growth_rate(x0, x1):
    """The uniform growth about the centroid (a fraction a step) that best explains x0 -> x1."""
    q = x0 - x0.mean(0)
    return float(np.sum(q * ((x1 - x1.mean(0)) - q)) / np.sum(q * q))


@pytest.mark.parametrize("kind", ["conic point", "flattened cap"])
def test_one_sided_constraints_do_not_grow_a_free_mesh(kind):
    # the internal force is scale-invariant, so the size is free like the position and the
    # orientation: a conic point's sphere grew 1.4e-8 of its volume a step, faster and faster
    m = sphere_mesh(2)
    sol = Solver(m, SolverParams(alpha_tangent=0.3, alpha_normal=0.5, gamma=0.2))
    if kind == "conic point":
        sol.set_phi_target("user", [0], values=local_geometry(m.points, m.neighbors).phi[[0]] + 0.6)
    else:
        sol.set_phi_target("flat", np.flatnonzero(m.points @ [0.3, 0.5, 1.0] > 0.6))
    sol.step(3000)
    x0 = sol.points
    sol.step(1)
    assert abs(_growth_rate(x0, sol.points)) < 1e-12
    if kind == "conic point":  # the shape is the constraint's: the hold only takes out the growth
        g = local_geometry(sol.points, m.neighbors)
        assert g.phi[0] == pytest.approx(local_geometry(m.points, m.neighbors).phi[0] + 0.6, abs=0.02)


def test_a_free_mesh_keeps_the_growth_it_was_given():
    # as with the spin: the rate it had is kept, damped, not stopped dead
    m = sphere_mesh(2, radius=1.0)
    sol = Solver(m, SolverParams(gamma=0.2))
    sol.set_phi_target("user", [0], values=local_geometry(m.points, m.neighbors).phi[[0]])
    sol.set_points(m.points * 1.001, keep_velocity=False)
    sol._Xp[...] = m.points.T  # one step ago: 0.1 % smaller
    sol._sigma = 1e-3
    p0 = sol.points
    sol.step(1)
    assert _growth_rate(p0, sol.points) == pytest.approx(1e-3 * 0.8, rel=1e-3)


def test_flattening_and_current_eps_targets():
    m = sphere_mesh(3)
    top = np.flatnonzero(m.points[:, 2] > 0.6)
    sol = Solver(m, SolverParams(alpha_tangent=0.3, alpha_normal=0.5, gamma=0.2))
    sol.set_phi_target("flat", top)
    sol.set_eps_target("current", top)
    sol.nail(np.flatnonzero(m.points[:, 2] <= 0.6))
    sol.step(1500)
    g = local_geometry(sol.points, m.neighbors)
    inner = top[m.points[top, 2] > 0.75]
    assert np.abs(g.phi[inner]).max() < 0.02 * np.abs(local_geometry(m.points, m.neighbors).phi).max() + 1e-3


def test_degenerate_neighbour_triangles_stay_finite():
    m = sphere_mesh(2)
    p = m.points.copy()
    nb = m.neighbors[0]
    p[nb] = p[nb[0]]  # all three neighbours of node 0 at one point: r = 0, no normal
    p[m.neighbors[5, 1]] = 0.5 * (p[m.neighbors[5, 0]] + p[m.neighbors[5, 2]])  # collinear
    sol = Solver(m, SolverParams(gamma=0.3))
    sol.set_points(p)
    info = sol.step()
    assert info.n_degenerate >= 1
    sol.step(500)
    assert np.isfinite(sol.points).all()
    assert sol.last_info.n_degenerate == 0  # the Laplacian pull separated them


def test_chunked_step_equals_single_block():
    m = sphere_mesh(3)
    start = noisy(m.points, 0.1 * mean_edge(m))
    res = []
    for chunk in (10**6, 97):
        sol = Solver(m, SolverParams(rigidity=2), chunk=chunk)
        sol.set_points(start)
        sol.set_phi_target("rest", np.arange(0, m.n_nodes, 5))
        sol.set_eps_target("current", np.arange(1, m.n_nodes, 7))
        sol.nail([3])
        sol.external_only[11] = True
        sol.step(20)
        res.append(sol.points)
    np.testing.assert_allclose(res[0], res[1], rtol=0, atol=1e-14)


def test_averaging_matrix_rings():
    m = sphere_mesh(2)
    a1 = averaging_matrix(m.neighbors, 1)
    a2 = averaging_matrix(m.neighbors, 2)
    np.testing.assert_allclose(a1.sum(axis=1), 1.0)
    assert (np.diff(a1.indptr) == 3).all()
    assert (np.diff(a2.indptr) == 9).all()  # 3 neighbours + 6 second-ring nodes on a regular patch
    assert a2.diagonal().max() == 0


def test_relax_does_not_modify_the_mesh():
    m = sphere_mesh(2)
    m.points[:] = noisy(m.points, 0.1 * mean_edge(m))
    before = m.points.copy()
    out = relax(m, SolverParams(), 50)
    np.testing.assert_array_equal(m.points, before)
    assert out.shape == before.shape and not np.allclose(out, before)


def test_copy_points_to_writes_the_callers_buffer():
    m = sphere_mesh(2)
    sol = Solver(m)
    sol.set_points(noisy(m.points, 0.1 * mean_edge(m)))
    sol.step(3)
    buf32 = np.empty((m.n_nodes, 3), dtype=np.float32)
    assert sol.copy_points_to(buf32) is buf32
    np.testing.assert_array_equal(buf32, sol.points.astype(np.float32))
    buf64 = np.empty((m.n_nodes, 3))
    np.testing.assert_array_equal(sol.copy_points_to(buf64), sol.points)
    for bad in (np.empty((m.n_nodes, 3), dtype=np.int32), np.empty((m.n_nodes - 1, 3)), [[0.0, 0.0, 0.0]]):
        with pytest.raises(ParameterError, match="copy_points_to"):
            sol.copy_points_to(bad)


def test_a_solve_turned_inside_out_raises_the_typed_error():
    # A closed mesh whose enclosed volume goes through zero between two steps stops with an
    # InsideOutError (a DivergenceError) that carries the step and the volume, not only a message.
    from simplex_addon.core.errors import DivergenceError, InsideOutError
    from simplex_addon.core.solver.params import HEALTH_EVERY
    from tests.meshes import converted

    s = Solver(converted("closed/spot_triangulated.obj"))
    s.step(HEALTH_EVERY)  # the first check records the volume it must keep the sign of
    for X in (s._X, s._Xp):  # mirror the state in place: the same surface, turned inside out
        X[0] *= -1.0
    with pytest.raises(InsideOutError, match="inside out at step") as info:
        s.step(HEALTH_EVERY)
    assert isinstance(info.value, DivergenceError)
    assert info.value.step == s.step_count and info.value.size < 0
