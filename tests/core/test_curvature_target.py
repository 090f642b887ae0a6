"""Held mean curvature (Solver.set_curvature_target) and the contour curvature constraint built on it."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from simplex_addon.core import (
    Contour,
    ParameterError,
    Solver,
    SolverParams,
    contour_from_plane,
    from_triangles,
    local_geometry,
    ring_curvature_target,
)


def sphere(sub=3, radius=1.0):
    ico = trimesh.creation.icosphere(subdivisions=sub)
    m = from_triangles(ico.vertices, ico.faces)
    m.points[:] = radius * m.points / np.linalg.norm(m.points, axis=1, keepdims=True)
    return m


def test_a_sphere_held_at_its_own_curvature_is_at_rest():
    # held everywhere, H* is a fixed point (an unstable one, like a soap bubble at fixed
    # pressure: shrinking lowers r and with it phi*); held on a ring it is a constraint
    for radius in (0.5, 3.0):
        m = sphere(3, radius)
        # eps* = eps: the target foot is the current one, so only the normal term can act
        s = Solver(m, SolverParams(alpha_tangent=0.3, alpha_normal=0.3, gamma=0.3, eps_target="current"))
        s.set_curvature_target(np.arange(m.n_nodes), 1.0 / radius)
        assert (s.phi_kind == 2).all()  # they count as "user" nodes
        edge = np.linalg.norm(m.points[m.neighbors[:, 0]] - m.points, axis=1).mean()
        assert np.abs(s.internal_force()).max() < 1e-10 * edge
        # and a wrong target is not at rest: the normal force acts
        s.set_curvature_target(np.arange(m.n_nodes), 0.8 / radius)
        assert np.abs(s.internal_force()).max() > 1e-3 * edge


def test_ring_mean_curvature_is_held_while_a_fixed_angle_drifts():
    # a noisy sphere relaxing under curvature continuity, the equator ring constrained:
    # holding H* keeps the ring's mean curvature; holding phi* lets it move with r
    m = sphere(3, 1.0)
    rng = np.random.default_rng(3)
    m.points[:] *= 1 + 0.03 * rng.standard_normal((m.n_nodes, 1))
    c = contour_from_plane(m, [0, 0, 0], [0, 0, 1])
    ring, hs = ring_curvature_target(m, c, H=1.4)
    assert np.allclose(hs, 1.4) and len(ring) > 0 and not np.isin(ring, c.nodes).any()
    s = Solver(m, SolverParams())
    s.set_curvature_target(ring, hs)
    s.run(max_steps=3000, tol=1e-9)
    H = local_geometry(s.points, m.neighbors).mean_curvature[ring]
    assert abs(H.mean() / 1.4 - 1) < 0.02
    # the target at the current shape by default: the ring's current mean
    _, h_now = ring_curvature_target(m, c)
    g = local_geometry(m.points, m.neighbors)
    assert h_now[0] == pytest.approx(g.mean_curvature[ring].mean())


def test_set_phi_target_replaces_a_curvature_target_and_bad_values_are_refused():
    m = sphere(2)
    s = Solver(m)
    s.set_curvature_target([0, 1, 2], 2.0)
    s.set_phi_target("continuity", [1])
    s.step()
    assert np.isnan(s._H_target[1]) and s._H_target[0] == 2.0
    with pytest.raises(ParameterError, match="must be finite: 1 values are not \\(first at node 5\\)"):
        s.set_curvature_target([4, 5], [1.0, np.nan])
    with pytest.raises(ParameterError, match="finite"):
        ring_curvature_target(m, Contour(contour_from_plane(m, [0, 0, 0], [0, 0, 1]).nodes), H=np.inf)
