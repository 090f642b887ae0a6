"""Local geometry: known answers on spheres, L(r, d, phi) against real heights, invariance."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from simplex_addon.core import (
    face_centers,
    from_triangles,
    height_from_angle,
    local_geometry,
    mesh_area,
    mesh_volume,
    to_triangles,
)
from tests.meshes import sphere


def sphere_mesh(subdivisions=3, radius=1.0):
    return sphere(subdivisions, radius=radius)  # nodes exactly on the sphere


@pytest.mark.parametrize("radius", [0.01, 1.0, 250.0])
def test_sphere_mean_curvature_is_one_over_radius(radius):
    mesh = sphere_mesh(3, radius)
    g = local_geometry(mesh.points, mesh.neighbors)
    assert np.abs(g.mean_curvature * radius - 1).max() < 1e-9
    assert np.abs(g.circumsphere_radii / radius - 1).max() < 1e-9
    assert (g.phi > 0).all()  # convex everywhere, outward normals
    # normals point away from the centre
    assert (np.einsum("ij,ij->i", g.normals, mesh.points) > 0).all()


def test_concave_node_has_negative_angle():
    mesh = sphere_mesh(2)
    g0 = local_geometry(mesh.points, mesh.neighbors)
    p = mesh.points.copy()
    p[0] *= 0.8  # push one node in: a dent
    g = local_geometry(p, mesh.neighbors)
    assert g.phi[0] < 0 < g0.phi[0]
    assert g.mean_curvature[0] < 0


def test_metric_parameters_reconstruct_the_foot():
    rng = np.random.default_rng(1)
    mesh = sphere_mesh(2)
    p = mesh.points + 0.02 * rng.standard_normal(mesh.points.shape)
    g = local_geometry(p, mesh.neighbors)
    assert np.abs(g.eps.sum(axis=1) - 1).max() < 1e-12
    nbp = p[mesh.neighbors]
    foot = np.einsum("ij,ijk->ik", g.eps, nbp)
    assert np.abs(foot + g.heights[:, None] * g.normals - p).max() < 1e-12
    # the circumcentre is equidistant from the three neighbours
    dist = np.linalg.norm(nbp - g.centers[:, None, :], axis=2)
    assert np.abs(dist - g.radii[:, None]).max() < 1e-12


def random_tetrahedra(n, rng):
    p1, p2, p3, p = (rng.standard_normal((n, 3)) for _ in range(4))
    return p, p1, p2, p3


def test_height_from_angle_returns_the_height():
    rng = np.random.default_rng(7)
    p, p1, p2, p3 = random_tetrahedra(20000, rng)
    pts = np.concatenate([p, p1, p2, p3])
    n = len(p)
    nb = np.stack([n + np.arange(n), 2 * n + np.arange(n), 3 * n + np.arange(n)], axis=1)
    g = local_geometry(pts, np.concatenate([nb, np.zeros((3 * n, 3), dtype=int) + [0, 1, 2]]))
    r, d, h, phi = g.radii[:n], g.d[:n], g.heights[:n], g.phi[:n]
    inside = d < 0.98 * r  # L is defined by the angle only where the foot is inside the circle
    assert inside.sum() > 1000
    L = height_from_angle(r[inside], d[inside], phi[inside])
    scale = np.maximum(r[inside], 1.0)
    assert np.abs(L - h[inside]).max() / scale.max() < 1e-10
    assert np.allclose(L, h[inside], rtol=0, atol=1e-10 * scale)
    # sin(phi) = (r / R) sign(h) with R the circumsphere radius
    R = g.circumsphere_radii[:n]
    assert np.allclose(np.sin(phi), r / R * np.sign(h), atol=1e-9)


def test_shape_parameters_do_not_change_under_similarity():
    rng = np.random.default_rng(3)
    mesh = sphere_mesh(2)
    p = mesh.points + 0.05 * rng.standard_normal(mesh.points.shape)
    g = local_geometry(p, mesh.neighbors)
    rot = Rotation.from_rotvec([0.3, -1.1, 0.7])
    q = 3.7 * rot.apply(p) + [10.0, -4.0, 2.0]
    g2 = local_geometry(q, mesh.neighbors)
    assert np.abs(g2.eps - g.eps).max() < 1e-9
    assert np.abs(g2.phi - g.phi).max() < 1e-9
    assert np.allclose(g2.mean_curvature * 3.7, g.mean_curvature)


def test_area_and_volume_of_a_fine_sphere():
    mesh = sphere_mesh(4, radius=2.0)
    assert mesh_volume(mesh) == pytest.approx(4 / 3 * np.pi * 8, rel=0.01)
    assert mesh_area(mesh) == pytest.approx(4 * np.pi * 4, rel=0.01)
    # scaling multiplies the volume by s^3
    assert mesh_volume(mesh, mesh.points * 2) == pytest.approx(8 * mesh_volume(mesh))


def fan_volume(verts, tris):
    return trimesh.Trimesh(verts, tris, process=False).volume


def test_fan_face_centres_and_volume_loss():
    """The paper's centroid fan shrinks a sphere; the curvature-lifted centre does not."""
    ico = trimesh.creation.icosphere(subdivisions=4)  # dual: 5120 nodes
    mesh = from_triangles(ico.vertices, ico.faces)
    mesh.points[:] /= np.linalg.norm(mesh.points, axis=1, keepdims=True)
    true_v = 4 / 3 * np.pi
    loss = {}
    for method in ("centroid", "sphere", "inverse"):
        v, t = to_triangles(mesh, centers=method)
        loss[method] = 1 - fan_volume(v, t) / true_v
    # a fan whose centres and nodes are all on the sphere loses only the chordal error
    # of its triangles; the centroid fan loses noticeably more
    assert loss["centroid"] > 1.5 * loss["sphere"]
    assert loss["sphere"] < 0.0025
    assert abs(loss["inverse"]) < 0.0025
    c = face_centers(mesh, "sphere")
    assert np.abs(np.linalg.norm(c, axis=1) - 1).max() < 1e-3


def test_inverse_centres_of_noisy_nodes_stop_once_the_fit_settles():
    """Noisy nodes have no exact inverse: CG stops at a fit within 0.1 % of the optimum."""
    from simplex_addon.core import convert, face_centers, from_triangles

    tm = trimesh.creation.icosphere(subdivisions=4)
    mesh = from_triangles(tm.vertices, tm.faces)
    mesh.points[:] += 1e-3 * np.random.default_rng(3).standard_normal(mesh.points.shape)

    def misfit(c):
        # every node is the mean of its three faces' positions (closed mesh: no ends)
        return float(np.linalg.norm(c[mesh.corner_faces].mean(axis=1) - mesh.points))

    settled = face_centers(mesh, "inverse")
    cen = face_centers(mesh, "centroid")
    optimum = convert._inverse_centers(mesh, mesh.points, cen, settle=0.0, rtol=1e-12)
    assert misfit(optimum) <= misfit(settled) <= 1.001 * misfit(optimum)
    assert misfit(settled) < 0.5 * misfit(cen)  # far better than the centroids it started from


@pytest.mark.parametrize("columns", [1, 3, 4])
def test_harmonic_fill_holds_known_rows_and_puts_unknown_at_their_neighbours_mean(columns):
    from simplex_addon.core.geometry import harmonic_fill

    mesh = sphere_mesh(2)
    rng = np.random.default_rng(7)
    values = rng.normal(size=(mesh.n_nodes, columns))
    unknown = rng.random(mesh.n_nodes) < 0.4
    out = harmonic_fill(values, mesh.neighbors, unknown)
    assert out.shape == values.shape
    np.testing.assert_array_equal(out[~unknown], values[~unknown])
    mean = out[np.asarray(mesh.neighbors)].mean(axis=1)
    np.testing.assert_allclose(out[unknown], mean[unknown], atol=1e-12)
    assert not np.allclose(out[unknown], values[unknown])
    assert harmonic_fill(values, mesh.neighbors, np.zeros(mesh.n_nodes, bool)) is values
