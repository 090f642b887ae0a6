"""Contours (SIMPLEX_MATH.md 5): validation, construction, internal force, constraints."""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core.contours import (
    ContourError,
    ContourParams,
    _newell,
    contour_extra_force,
    contour_force,
    contour_from_control_points,
    contour_from_loop,
    contour_from_nodes,
    contour_from_plane,
    curvature_constraint,
    enclosed_face,
    interpolate_closed_curve,
    isoperimetric_ratio,
    mark_enclosed_end,
    relax_contour,
    rigid_motion,
    rotation_matrix,
    tangent_constraint,
    validate_contour,
    validate_contours,
)
from simplex_addon.core.errors import ParameterError
from simplex_addon.core.geometry import local_geometry
from simplex_addon.core.topology import MeshEditor
from tests.core._topo_helpers import sphere, torus


def _equator(m):
    return contour_from_plane(m, [0, 0, 0], [0, 0, 1])


# ------------------------------------------------------------------ validation
def test_validation_refuses_each_broken_case_with_its_own_message():
    m = sphere(2)
    ring = list(m.face_vertices[m.face_offsets[0] : m.face_offsets[1]])
    validate_contour(m, ring)  # a face boundary is a valid contour
    msgs = {}
    cases = {
        "too short": ring[:2],
        "repeats node": ring + [ring[1]],
        "are not neighbours": [ring[0], ring[2], ring[1]] + ring[3:],
        "not closed": ring[:-1],
    }
    for expected, nodes in cases.items():
        with pytest.raises(ContourError) as exc:
            validate_contour(m, nodes)
        assert expected in str(exc.value)
        msgs[expected] = str(exc.value)
    g = next(int(f) for f in m.corner_faces[ring[0]] if f != 0)
    other = list(m.face_vertices[m.face_offsets[g] : m.face_offsets[g + 1]])
    shared = set(ring) & set(other)
    assert shared  # faces 0 and g meet at ring[0]
    with pytest.raises(ContourError, match=r"is on two contours") as exc:
        validate_contours(m, [ring, other])
    msgs["two"] = str(exc.value)
    with pytest.raises(ContourError, match="out of range"):
        validate_contour(m, [0, 1, m.n_nodes])
    assert len(set(msgs.values())) == len(msgs)


def test_closing_pair_is_reported_as_not_closed_not_as_a_gap():
    m = sphere(2)
    ring = list(m.face_vertices[m.face_offsets[3] : m.face_offsets[4]])
    with pytest.raises(ContourError, match="not closed: its last node"):
        validate_contour(m, ring[:-2])


# ------------------------------------------------------------------ making them
def test_a_face_boundary_loop_encloses_that_face_and_makes_it_an_end():
    m = sphere(2)
    f = 11
    c = contour_from_loop(m, m.face_vertices[m.face_offsets[f] : m.face_offsets[f + 1]])
    assert enclosed_face(m, c) == f
    assert enclosed_face(m, c.reversed()) == f
    out, g = mark_enclosed_end(m, c)
    assert g == f and out.face_is_end[f] and out.counts.n_ends == 1
    assert not m.face_is_end[f]  # the input is not modified
    with pytest.raises(ContourError, match="does not enclose a face"):
        mark_enclosed_end(m, _equator(m))


def test_picked_nodes_joined_by_shortest_paths():
    m = sphere(3)
    p = m.points
    targets = np.array([[1, 0, 0.2], [0, 1, -0.2], [-1, 0, 0.2], [0, -1, -0.2]], dtype=float)
    picks = [int(np.argmin(np.linalg.norm(p - t, axis=1))) for t in targets]
    c = contour_from_nodes(m, picks)
    pos = [int(np.flatnonzero(c.nodes == x)[0]) for x in picks]
    assert pos == sorted(pos)  # picks visited in order
    e = m.edges
    h = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1).mean()
    length = np.linalg.norm(np.roll(p[c.nodes], -1, 0) - p[c.nodes], axis=1).sum()
    assert length < 1.6 * 2 * np.pi  # close to a great circle, not a detour
    assert length > 2 * np.pi * 0.8
    with pytest.raises(ContourError, match="at least 2 distinct"):
        contour_from_nodes(m, [picks[0]])
    del h


def test_plane_section_gives_a_valid_contour_near_the_plane():
    m = sphere(3)
    c = _equator(m)
    p = m.points
    e = m.edges
    h = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1).mean()
    # positive-side arcs of the crossed faces: within a face of the plane
    assert np.abs(p[c.nodes, 2]).max() < 2.5 * h and np.abs(p[c.nodes, 2]).mean() < 1.5 * h
    ang = np.sort(np.arctan2(p[c.nodes, 1], p[c.nodes, 0]))
    assert np.diff(np.r_[ang, ang[0] + 2 * np.pi]).max() < 4 * h  # goes all the way round


def test_plane_section_of_a_torus_picks_the_loop_near_a_point():
    m = torus()
    c1 = contour_from_plane(m, [0, 0, 0], [0, 1, 0], near=[1, 0, 0])
    c2 = contour_from_plane(m, [0, 0, 0], [0, 1, 0], near=[-1, 0, 0])
    p = m.points
    assert (p[c1.nodes, 0] > 0).all() and (p[c2.nodes, 0] < 0).all()
    validate_contours(m, [c1, c2])
    with pytest.raises(ContourError, match="does not cut the mesh"):
        contour_from_plane(m, [0, 0, 5], [0, 0, 1])


def test_interpolated_curve_through_four_non_coplanar_points():
    q = np.array([[1, 0, 0.3], [0, 1, -0.3], [-1, 0, 0.3], [0, -1, -0.3]], dtype=float)
    q /= np.linalg.norm(q, axis=1)[:, None]
    curve = interpolate_closed_curve(q, 400)
    d = np.linalg.norm(curve[:, None] - q[None], axis=2).min(axis=0)
    assert d.max() < 1e-9 + 0.02  # passes (within sampling) through every control point
    m = sphere(3)
    c, curve = contour_from_control_points(m, q)
    validate_contour(m, c)
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(curve).query(m.points[c.nodes])
    e = m.edges
    h = np.linalg.norm(m.points[e[:, 0]] - m.points[e[:, 1]], axis=1).mean()
    assert dist.max() < 2.0 * h
    with pytest.raises(ParameterError, match="at least 3 control points"):
        interpolate_closed_curve(q[:2])


# ------------------------------------------------------------------ the force
def test_regular_polygons_of_any_size_are_at_rest_in_any_orientation():
    R = rotation_matrix([1, 2, 3], 0.7)
    for l, radius in ((8, 0.1), (37, 1.0), (200, 50.0)):
        th = np.linspace(0, 2 * np.pi, l, endpoint=False)
        P = radius * np.stack([np.cos(th), np.sin(th), np.zeros(l)], 1) @ R.T + [3, -1, 2]
        F = contour_force(P, np.arange(l))
        assert np.abs(F).max() < 1e-10 * radius
        F = contour_force(P[::-1], np.arange(l))  # either direction
        assert np.abs(F).max() < 1e-10 * radius


def _noisy_loop(l=80, noise=0.03, seed=1):
    rng = np.random.default_rng(seed)
    th = np.linspace(0, 2 * np.pi, l, endpoint=False)
    base = np.stack([1.15 * np.cos(th), np.sin(th), 0.1 * np.sin(2 * th)], 1)  # ellipse on a saddle
    P = base + noise * rng.standard_normal((l, 3))
    return base, P


def _length(P):
    return float(np.linalg.norm(np.roll(P, -1, 0) - P, axis=1).sum())


def test_a_noisy_free_3d_contour_becomes_a_planar_circle_without_shrinking():
    base, P = _noisy_loop()
    assert isoperimetric_ratio(P) < 0.8
    Q = relax_contour(P, np.arange(len(P)), ContourParams(rigidity=10, twist_rigidity=10), steps=2500)
    assert isoperimetric_ratio(Q) >= 0.999
    # planar: thickness along the best-fit normal
    _, _, vt = np.linalg.svd(Q - Q.mean(0))
    assert np.ptp((Q - Q.mean(0)) @ vt[-1]) < 0.02 * _length(Q)
    # no shrinkage: the enclosed (vector) area and the length of the underlying
    # noise-free loop are kept within 5 %; the noisy length itself must drop
    # (the noise is a zig-zag), so it is not the reference
    assert abs(_loop_area(Q) / _loop_area(P) - 1) < 0.05
    assert abs(_length(Q) / _length(base) - 1) < 0.05


def _loop_area(x):
    return np.linalg.norm(_newell(x))


def test_laplacian_smoothing_shrinks_where_the_contour_force_does_not():
    _, P = _noisy_loop()
    Q = P.copy()
    for _ in range(2500):  # the baseline the spec compares against
        Q = Q + 0.3 * (0.5 * (np.roll(Q, 1, 0) + np.roll(Q, -1, 0)) - Q)
    assert _loop_area(Q) < 0.5 * _loop_area(P)


def test_contour_force_parameter_errors():
    with pytest.raises(ParameterError, match="alpha_normal"):
        ContourParams(alpha_normal=0.7)
    with pytest.raises(ParameterError, match="at least 3 nodes"):
        contour_force(np.zeros((2, 3)), [0, 1])
    with pytest.raises(ParameterError, match="phi_target has 2 values"):
        contour_force(np.eye(3), [0, 1, 2], phi_target=[0, 0])


# ------------------------------------------------------------------ constraints
def test_curvature_constraint_returns_the_surface_ring_and_its_angles():
    m = sphere(3)
    c = _equator(m)
    nodes, phi = curvature_constraint(m, c)
    on = np.zeros(m.n_nodes, bool)
    on[c.nodes] = True
    assert not on[nodes].any()
    # exactly the off-contour neighbours of contour nodes
    expect = np.unique(m.neighbors[c.nodes].ravel())
    expect = expect[~on[expect]]
    assert np.array_equal(np.sort(nodes), expect)
    assert np.allclose(phi, local_geometry(m.points, m.neighbors).phi[nodes])
    n2, phi0 = curvature_constraint(m, c, phi=0.0, rings=2)
    assert len(n2) > len(nodes) and (phi0 == 0).all()


def test_tangent_constraint_on_a_sphere_equator():
    m = sphere(3)
    c = _equator(m)
    geo = local_geometry(m.points, m.neighbors)
    tc = tangent_constraint(m, c, 0.0)
    # the sphere already leaves its equator along the equator's normal: targets near
    # the current neighbours and phi* near the current angles
    d = np.linalg.norm(tc.targets - m.points[tc.surface_nodes], axis=1)
    r = np.linalg.norm(m.points[tc.surface_nodes] - m.points[tc.nodes], axis=1)
    assert np.median(d / r) < 0.35
    assert np.median(np.abs(tc.phi - geo.phi[c.nodes])) < 0.1
    flat = tangent_constraint(m, c, np.pi / 2)
    # pi/2: the surface continues in the contour's plane: targets at the contour's height
    assert (
        np.abs(flat.targets[:, 2] - m.points[c.nodes, 2]).max()
        < 0.05 * r.max() + 0.2 * np.abs(m.points[c.nodes, 2]).max() + 1e-9
    )
    with pytest.raises(ParameterError, match="tangent angle"):
        tangent_constraint(m, c, 2.0)


def test_rigid_motion_moves_a_contour_as_a_whole():
    m = sphere(2)
    c = _equator(m)
    R = rotation_matrix([0, 1, 0], 0.3)
    D = rigid_motion(m.points, c, R, translation=[0, 0, 1])
    P = m.points[c.nodes]
    Q = P + D
    dP = np.linalg.norm(P[:, None] - P[None], axis=2)
    dQ = np.linalg.norm(Q[:, None] - Q[None], axis=2)
    assert np.allclose(dP, dQ)
    assert np.allclose(Q.mean(0), P.mean(0) + [0, 0, 1])
    with pytest.raises(ParameterError, match="rotation matrix"):
        rigid_motion(m.points, c, np.diag([1.0, 1.0, -1.0]))


def test_contours_follow_topology_edits_through_the_id_map():
    m = sphere(3)
    c = _equator(m)
    ed = MeshEditor(m)
    ed.lock(c.nodes)
    # refine faces far from the equator
    far = [f for f in range(m.n_faces) if abs(m.points[m.face_vertices[m.face_offsets[f]], 2]) > 0.7]
    for f in far[:20]:
        ed.refine_face(f)
    out, idm = ed.to_mesh()
    c2 = c.remap(idm)
    validate_contour(out, c2)
    assert np.allclose(out.points[c2.nodes], m.points[c.nodes])


def test_solver_hook_keeps_a_contour_on_its_own_force():
    from simplex_addon.core import solver as solver_mod  # the project's own module: an import error must fail

    m = sphere(3)
    c = _equator(m)
    rng = np.random.default_rng(0)
    p = m.points.copy()
    p[c.nodes] += 0.02 * rng.standard_normal((len(c), 3))
    noisy = type(m)(p, m.neighbors, m.corner_faces, m.face_is_end)
    s = solver_mod.Solver(noisy)
    s.external_only[c.nodes] = True
    s.extra_forces.append(contour_extra_force(c, m.n_nodes, ContourParams(rigidity=6, twist_rigidity=6)))
    nodes, phi = curvature_constraint(m, c)  # hold the surface's curvature next to it
    s.set_phi_target("user", nodes, phi)
    before = isoperimetric_ratio(p[c.nodes])
    s.step(600)
    after = isoperimetric_ratio(np.asarray(s.points)[c.nodes])
    assert after > before and after > 0.995
    assert np.isfinite(np.asarray(s.points)).all()


def test_the_issue_claim_literally_at_moderate_noise():
    # noise of 10% of the node spacing on an ellipse lying on a saddle: the noisy contour
    # itself is the reference for the length, as the issue words it
    base, P = _noisy_loop(noise=0.008, seed=4)
    assert isoperimetric_ratio(P) < 0.99
    Q = relax_contour(P, np.arange(len(P)), ContourParams(rigidity=10, twist_rigidity=10), steps=2500)
    assert isoperimetric_ratio(Q) >= 0.999
    assert abs(_length(Q) / _length(P) - 1) < 0.05


def test_face_band_boundaries_and_level_sets_on_a_capsule():
    """A band of faces has two rims; a plane is a level set; the limb's direction from one node."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _joint_fixtures import capsule_mesh

    from simplex_addon.core.contours import contour_from_level, face_band_boundaries, limb_direction

    mesh = capsule_mesh()
    off, fv = mesh.face_offsets, mesh.face_vertices
    centres = np.add.reduceat(mesh.points[fv], off[:-1]) / np.diff(off)[:, None]
    band = np.abs(centres[:, 2] - 0.3) < 0.2
    rims = face_band_boundaries(mesh, np.flatnonzero(band))
    assert len(rims) == 2
    z = sorted(float(mesh.points[r.nodes, 2].mean()) for r in rims)
    assert z[0] == pytest.approx(0.1, abs=0.06) and z[1] == pytest.approx(0.5, abs=0.06)
    for r in rims:  # each rim node lies on a selected and an unselected face
        faces = mesh.corner_faces[r.nodes]
        assert (band[faces].any(axis=1) & ~band[faces].all(axis=1)).all()
    with pytest.raises(ContourError, match="some faces but not all"):
        face_band_boundaries(mesh, np.zeros(len(off) - 1, dtype=bool))
    plane = contour_from_plane(mesh, [0, 0, 0.7], [0, 0, 1])
    level = contour_from_level(mesh, mesh.points[:, 2] - 0.7)
    np.testing.assert_array_equal(plane.nodes, level.nodes)
    d = limb_direction(mesh, int(np.argmin(np.abs(mesh.points[:, 2]))), 0.8)
    assert abs(d[2]) > 0.95
