"""Fitting: closest points, data force, loaders, initial shapes, coarse-to-fine."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from simplex_addon.core import MeshInputError, ParameterError
from simplex_addon.core.fitting import (
    DataForce,
    FitStage,
    MeshTarget,
    PointCloudTarget,
    closest_points_on_triangles,
    data_range_function,
    fit,
    initial_mesh,
    load_points,
    load_range_scans,
    load_target_mesh,
    transfer_to_finer,
)
from simplex_addon.core.solver import Solver, SolverParams

AXES = np.array([1.0, 0.6, 0.4])


def ellipsoid_surface(subdivisions=6):
    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    return ico.vertices * AXES, ico.faces


def test_closest_point_on_triangles_matches_brute_force():
    rng = np.random.default_rng(0)
    k = 1000
    a, b, c = rng.normal(size=(3, k, 3))
    p = rng.normal(size=(k, 3)) * 2
    q, bary, d2 = closest_points_on_triangles(p, a, b, c)
    # brute force: a dense barycentric grid on each triangle
    s = np.linspace(0, 1, 81)
    u, v = np.meshgrid(s, s)
    keep = u + v <= 1
    u, v = u[keep], v[keep]
    grid = a[:, None] + u[None, :, None] * (b - a)[:, None] + v[None, :, None] * (c - a)[:, None]
    brute = np.min(np.linalg.norm(grid - p[:, None], axis=2), axis=1)
    assert (np.sqrt(d2) <= brute + 1e-12).all()
    # and never farther than the grid's resolution from the grid's best
    edge = np.maximum(np.linalg.norm(b - a, axis=1), np.linalg.norm(c - a, axis=1))
    assert (brute - np.sqrt(d2) <= edge / 80).all()
    np.testing.assert_allclose(np.linalg.norm(p - q, axis=1) ** 2, d2, atol=1e-12)
    np.testing.assert_allclose(bary.sum(1), 1.0)
    assert (bary >= -1e-12).all()
    np.testing.assert_allclose(np.einsum("ij,ijk->ik", bary, np.stack([a, b, c], 1)), q, atol=1e-12)


def test_mesh_target_finds_the_surface_not_only_vertices():
    v, f = ellipsoid_surface(3)
    tgt = MeshTarget(v, f)
    rng = np.random.default_rng(1)
    q = rng.normal(size=(2000, 3)) * 0.8
    cp, d = tgt.closest(q)
    # brute force over every triangle (trimesh.proximity would need rtree, not installed)
    rows = np.repeat(np.arange(len(q)), len(f))
    tri = np.tile(np.arange(len(f)), len(q))
    _, _, d2 = closest_points_on_triangles(q[rows], v[f[tri, 0]], v[f[tri, 1]], v[f[tri, 2]])
    dref = np.sqrt(d2.reshape(len(q), len(f)).min(axis=1))
    np.testing.assert_allclose(d, dref, atol=1e-12)
    # a point just above a face centre is closer to the face than to any vertex
    tri = v[f[10]]
    above = tri.mean(0) * 1.001
    assert tgt.closest(above[None])[1][0] < np.linalg.norm(v - above, axis=1).min() / 5


def test_range_function_is_bounded():
    x = np.array([0.0, 0.5, 1.0, 1.25, 1.5, 2.0, 100.0])
    g = data_range_function(x)
    np.testing.assert_allclose(g, [1, 1, 1, 0.25, 0, 0, 0])


def test_data_force_is_normal_and_ignores_far_data():
    m = initial_mesh(center=[0, 0, 0], radius=1.0, shape="sphere", subdivisions=3)
    data = np.concatenate([m.points * 1.05, [[50.0, 0, 0]]])  # a shell 5% out, one outlier
    sol = Solver(m, SolverParams(alpha_tangent=0, alpha_normal=0, gamma=1))
    force = DataForce(PointCloudTarget(data), beta=0.5, range_edges=3.0).attach(sol)
    nrm = sol.normals()
    f = force(m.points, m.points, nrm)
    # ((Q - P).n) n: along the normals, outward, about beta * 0.05
    cross = np.linalg.norm(np.cross(f, nrm), axis=1)
    assert cross.max() < 1e-12
    assert (np.einsum("ij,ij->i", f, nrm) > 0).all()
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 0.5 * 0.05, rtol=0.05)
    # far data does not pull: a sphere 10 D away feels nothing
    far = DataForce(PointCloudTarget(m.points * 3.0), beta=0.5, range_edges=3.0).attach(sol)
    assert np.abs(far(m.points, m.points, nrm)).max() == 0.0


def test_fit_ellipsoid_points_from_a_sphere_within_one_percent():
    rng = np.random.default_rng(0)
    u = rng.normal(size=(20000, 3))
    pts = u / np.linalg.norm(u, axis=1)[:, None] * AXES
    stage = FitStage(3, steps=300, beta=0.5, range_edges=10.0, attraction=0.0)
    calls = []
    res = fit(pts, [stage], initial="sphere", scale=1.2, callback=lambda *a: calls.append(a[1]))
    d = MeshTarget(*ellipsoid_surface(6)).closest(res.mesh.points)[1]
    assert d.max() < 0.01 * AXES.max(), d.max()
    assert calls[-1] == 300 and len(calls) == 30
    assert res.stages[0]["nodes"] == 1280


def test_fit_to_a_target_mesh_surface():
    v, f = ellipsoid_surface(2)  # coarse target: nodes must land on faces, not vertices
    tgt = MeshTarget(v, f)
    res = fit(tgt, [FitStage(3, steps=300, beta=0.5, range_edges=10.0)], initial="sphere", scale=1.2)
    d = tgt.closest(res.mesh.points)[1]
    assert d.max() < 0.01 * AXES.max(), d.max()


def test_coarse_to_fine_transfer_keeps_the_shape():
    v, f = ellipsoid_surface(5)
    coarse = initial_mesh(center=[0, 0, 0], radius=1.0, shape="sphere", subdivisions=2)
    coarse.points[:] = coarse.points * AXES  # a "fit": the sphere squashed onto the ellipsoid
    fine = transfer_to_finer(coarse, 2, 4)
    assert fine.n_nodes == 20 * 4**4
    d = MeshTarget(v, f).closest(fine.points)[1]
    assert d.max() < 0.03  # the coarse polyhedron's chord error, not a fold
    fine.validate()
    with pytest.raises(ParameterError, match="must exceed"):
        transfer_to_finer(coarse, 2, 2)
    with pytest.raises(ParameterError, match="nodes"):
        transfer_to_finer(coarse, 3, 4)


def test_initial_shapes_enclose_the_data():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(3000, 3)) * [3.0, 1.0, 0.3] + [1, 2, 3]
    for shape in ("pca", "box", "sphere"):
        m = initial_mesh(pts, subdivisions=3, shape=shape, scale=1.05)
        m.validate()
        # every data point inside the (convex) initial surface
        eq = ConvexHull(m.points).equations
        inside = (pts @ eq[:, :3].T + eq[:, 3] <= 0).all(axis=1)
        assert inside.mean() > 0.999, (shape, inside.mean())
    with pytest.raises(ParameterError, match="shape"):
        initial_mesh(pts, shape="cube")
    with pytest.raises(ParameterError, match="subdivisions"):
        initial_mesh(pts, subdivisions=12)


def test_bad_inputs_raise():
    with pytest.raises(MeshInputError, match="0 points"):
        PointCloudTarget(np.zeros((0, 3)))
    with pytest.raises(MeshInputError, match="not finite"):
        PointCloudTarget([[0, 0, np.nan]])
    with pytest.raises(MeshInputError, match="out of range"):
        MeshTarget(np.zeros((3, 3)), [[0, 1, 5]])
    with pytest.raises(ParameterError, match="beta"):
        DataForce(PointCloudTarget(np.zeros((1, 3))), beta=2.0)
    with pytest.raises(ParameterError, match="increase"):
        fit(np.random.default_rng(0).normal(size=(100, 3)), [FitStage(3), FitStage(3)])
    with pytest.raises(MeshInputError, match="not found: /nonexistent/file.ply"):
        load_points("/nonexistent/file.ply")


def test_range_scans_load_and_align(shared):
    conf = shared("range_scans/stanford_bunny/bun.conf")
    pts, parts = load_range_scans(conf, names=["bun000.ply", "bun045.ply"], return_parts=True)
    assert [len(p) for p in parts] == [40256, 40097]
    # the documented alignment: most of bun045 lies within 1 mm of bun000
    d = PointCloudTarget(parts[0]).closest(parts[1])[1]
    assert (d < 1e-3).mean() > 0.85


def test_load_target_mesh(shared):
    v, t = load_target_mesh(shared("closed/bunny.off"))
    assert v.shape == (3485, 3) and t.shape == (6966, 3)
    with pytest.raises(MeshInputError, match="no triangles"):
        load_target_mesh(shared("range_scans/stanford_bunny/bun000.ply"))


def test_mesh_target_pruned_search_gives_the_unpruned_answer():
    # candidates are skipped by a bound (|Q - centroid| - radius > distance to the nearest
    # vertex) and repeated ring entries dropped: the answer must be bit for bit the one of
    # testing every candidate, also with a stray vertex (no triangle: no upper bound) and a sliver
    v, f = ellipsoid_surface(2)
    rng = np.random.default_rng(4)
    v = np.concatenate([v, [[0.0, 0.0, 0.0], [0.3, 0.2, 0.1]]])  # two vertices used by no triangle
    f = np.concatenate([f, [[0, 1, len(v) - 1]]])  # a long thin triangle into the inside
    q = np.concatenate([rng.normal(size=(1500, 3)) * 0.7, v[::7] + rng.normal(size=(len(v[::7]), 3)) * 0.01])
    for candidates in (1, 4, 8):
        tgt = MeshTarget(v, f, candidates=candidates)
        pruned = tgt.closest(q, return_triangles=True)
        tgt._prune = False
        full = tgt.closest(q, return_triangles=True)
        for a, b in zip(pruned, full):
            np.testing.assert_array_equal(a, b)
    # without the sliver the search is exact (brute force over every triangle)
    v, f = ellipsoid_surface(2)
    v = np.concatenate([v, [[0.0, 0.0, 0.0]]])
    d = MeshTarget(v, f).closest(q)[1]
    rows = np.repeat(np.arange(len(q)), len(f))
    t = np.tile(np.arange(len(f)), len(q))
    _, _, d2 = closest_points_on_triangles(q[rows], v[f[t, 0]], v[f[t, 1]], v[f[t, 2]])
    np.testing.assert_allclose(d, np.sqrt(d2.reshape(len(q), len(f)).min(axis=1)), atol=1e-12)


def test_mesh_target_blocks_and_ring_table_change_no_bit(shared, monkeypatch):
    # closest() works in blocks of queries (_CLOSEST_BLOCK) and takes the rings of the nearest vertices
    # from a padded table built once (or from the compressed rows when a vertex has a huge fan): blocks
    # of 7 queries, or one block, with or without the table, give the same bits, triangles and bary too
    from simplex_addon.core import fitting

    v, f = load_target_mesh(shared("closed/kitten.nf20k.off"))
    rng = np.random.default_rng(8)
    diag = float(np.linalg.norm(np.ptp(v, axis=0)))
    tri = rng.integers(0, len(f), 1200)
    q = np.einsum("ni,nij->nj", rng.dirichlet([1.0, 1.0, 1.0], len(tri)), v[f[tri]])
    q = np.concatenate([q, q[:600] + rng.normal(size=(600, 3)) * 0.01 * diag, rng.normal(size=(200, 3)) * diag])
    tgt = MeshTarget(v, f)
    assert tgt._ring_table is not None
    monkeypatch.setattr(fitting, "_CLOSEST_BLOCK", 10**9)
    one = tgt.closest(q, return_triangles=True)
    monkeypatch.setattr(fitting, "_CLOSEST_BLOCK", 7)
    blocks = tgt.closest(q, return_triangles=True)
    tgt._ring_table = None
    rows = tgt.closest(q, return_triangles=True)
    for a, b, c in zip(one, blocks, rows):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    _, _, d2 = closest_points_on_triangles(q, v[f[one[2], 0]], v[f[one[2], 1]], v[f[one[2], 2]])
    np.testing.assert_array_equal(np.sqrt(d2), one[1])


def reference_data_force(force, target, points_seq, normals):
    """The data force with every due lookup done (the rule before out-of-range lookups were skipped)."""
    q = qp = None
    out = []
    for p in points_seq:
        edge = force.mean_edge(p)
        D = force.range_edges * edge
        if q is None:
            qp, (q, _) = p.copy(), target.closest(p)
        else:
            moved = np.einsum("ij,ij->i", p - qp, p - qp) > (force.requery * edge) ** 2
            idx = np.flatnonzero(moved)
            if len(idx):
                q[idx] = target.closest(p[idx])[0]
                qp[idx] = p[idx]
        diff = q - p
        g = data_range_function(np.sqrt(np.einsum("ij,ij->i", diff, diff)) / D, force.tail)
        out.append(normals * (np.einsum("ij,ij->i", diff, normals) * (force.beta * g))[:, None])
    return out


def test_data_force_skips_lookups_only_where_the_force_is_zero():
    # a sphere shrinking onto a smaller ellipsoid: nodes come into range one by one
    m = initial_mesh(center=[0, 0, 0], radius=1.0, shape="sphere", subdivisions=3)
    v, f = ellipsoid_surface(3)
    tgt = MeshTarget(v * 0.9, f)
    sol = Solver(m, SolverParams(alpha_tangent=0, alpha_normal=0, gamma=1))
    force = DataForce(tgt, beta=0.5, range_edges=2.0).attach(sol)
    nrm = sol.normals()
    rng = np.random.default_rng(2)
    seq = [m.points * (1.0 - 0.012 * k) + rng.normal(size=m.points.shape) * 0.002 for k in range(50)]
    ref = reference_data_force(force, tgt, seq, nrm)
    got = [force(p, p, nrm) for p in seq]
    for a, b in zip(got, ref):
        np.testing.assert_array_equal(a, b)
    zero = [int((np.abs(a).max(axis=1) == 0).sum()) for a in got]
    assert zero[0] > 0.5 * len(m.points) and zero[-1] < zero[0]  # most out of range, then coming in
    every_due = (
        len(seq[0])
        + sum(  # lookups the old rule made
            int((np.einsum("ij,ij->i", s - t, s - t) > 0).sum()) for s, t in zip(seq[1:], seq[:-1])
        )
    )
    assert force.n_queries < every_due
