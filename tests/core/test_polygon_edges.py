"""Polygon edges handed to Blender, and the fast path through Blender's edge ids."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from simplex_addon.core import MeshInputError, from_triangles, to_polygon_edges, to_polygons
from tests.conftest import shared_file


def _check_polygon_edges(mesh):
    """Every corner's edge joins it to the next corner of its polygon; every edge once."""

    _, off, fv, _ = to_polygons(mesh)
    edges, corner_edges = to_polygon_edges(mesh)
    assert edges.shape == (mesh.n_edges, 2) and edges.dtype == np.int32
    assert corner_edges.shape == fv.shape and corner_edges.dtype == np.int32
    sizes = np.diff(off)
    nxt = np.arange(len(fv)) + 1
    nxt[off[1:] - 1] = off[:-1]  # last corner of a polygon wraps to its first
    got = np.sort(edges[corner_edges], axis=1)
    want = np.sort(np.stack([fv, fv[nxt]], axis=1), axis=1)
    np.testing.assert_array_equal(got, want)
    assert len(np.unique(np.sort(edges, axis=1), axis=0)) == mesh.n_edges
    np.testing.assert_array_equal(np.unique(np.sort(edges, axis=1), axis=0), np.unique(mesh.edges, axis=0))
    assert sizes.sum() == len(fv)


def _source_edge_ids(t):
    """Edge ids like Blender's .corner_edge, in a shuffled order (Blender's is its own)."""
    he = np.sort(np.stack([t.ravel(), np.roll(t, -1, axis=1).ravel()], axis=1), axis=1)
    _, ids = np.unique(he, axis=0, return_inverse=True)
    ids = ids.ravel()
    perm = np.random.default_rng(0).permutation(ids.max() + 1)
    return perm[ids]


@pytest.mark.parametrize("kind", ["closed", "open"])
def test_polygon_edges_with_and_without_source_edge_ids(kind):
    m = trimesh.creation.icosphere(subdivisions=2)
    v, t = np.asarray(m.vertices), np.asarray(m.faces)
    if kind == "open":  # cut a cap off: one boundary loop
        t = t[v[t].mean(axis=1)[:, 2] < 0.6]
    ids = _source_edge_ids(t)
    plain = from_triangles(v, t)
    fast = from_triangles(v, t, edge_ids=ids)
    assert "dart_edges" in fast._cache
    _check_polygon_edges(plain)
    _check_polygon_edges(fast)
    # dual edge j crosses source edge j: its two nodes are the triangles on that edge
    edges, _ = to_polygon_edges(fast)
    n_tri = len(t)
    j = ids.reshape(-1, 3)
    for tri in (0, 5, n_tri - 1):
        for k in range(3):
            assert tri in edges[j[tri, k]]
    if kind == "open":
        assert fast.n_ends == 1 and plain.n_ends == 1


def test_source_edge_ids_that_do_not_match_the_vertices_are_refused():
    m = trimesh.creation.icosphere(subdivisions=1)
    v, t = np.asarray(m.vertices), np.asarray(m.faces)
    ids = _source_edge_ids(t)
    ids[[0, 1]] = ids[[1, 0]]  # two half-edges of one triangle swap ids
    with pytest.raises(MeshInputError):
        from_triangles(v, t, edge_ids=ids)


@pytest.mark.parametrize("name", ["closed/fertility.off", "open/bun_zipper.ply", "open/halftunnel.off"])
def test_data_with_source_edge_ids_matches_the_sorted_pairing(name):
    """Real data: the scatter pairing (edge ids) and the sort pairing give the same dual."""
    from simplex_addon.core.io import load_triangle_mesh

    v, t = load_triangle_mesh(shared_file(name))
    ids = _source_edge_ids(t)
    a = from_triangles(v, t)
    b = from_triangles(v, t, edge_ids=ids)
    np.testing.assert_array_equal(a.neighbors, b.neighbors)
    np.testing.assert_array_equal(a.corner_faces, b.corner_faces)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.face_vertices, b.face_vertices)
    _check_polygon_edges(a)
    _check_polygon_edges(b)


@pytest.mark.parametrize("with_ids", [False, True])
def test_winding_flip_and_fin_refused_on_both_pairing_paths(with_ids):
    m = trimesh.creation.icosphere(subdivisions=1)
    v, t = np.asarray(m.vertices), np.asarray(m.faces).copy()
    flipped = t.copy()
    flipped[3] = flipped[3, ::-1]
    with pytest.raises(MeshInputError, match="inconsistent winding"):
        from_triangles(v, flipped, edge_ids=_source_edge_ids(flipped) if with_ids else None)
    # a fin: a third triangle on edge (t[0, 0], t[0, 1])
    v2 = np.vstack([v, [[0.0, 0.0, 3.0]]])
    fin = np.vstack([t, [[t[0, 0], t[0, 1], len(v)]]])
    with pytest.raises(MeshInputError, match="more than two triangles"):
        from_triangles(v2, fin, edge_ids=_source_edge_ids(fin) if with_ids else None)


def test_geometry_on_the_worker_thread_matches_the_inline_pass(monkeypatch):
    """Big meshes run the geometry pass on a worker thread: same dual, same errors."""
    from simplex_addon.core import convert

    m = trimesh.creation.icosphere(subdivisions=3)
    v, t = np.asarray(m.vertices), np.asarray(m.faces)
    ids = _source_edge_ids(t)
    inline = from_triangles(v, t, edge_ids=ids)
    monkeypatch.setattr(convert, "_THREAD_MIN", 0)
    threaded = from_triangles(v, t, edge_ids=ids)
    np.testing.assert_array_equal(inline.points, threaded.points)
    np.testing.assert_array_equal(inline.neighbors, threaded.neighbors)
    # zero-area triangles are reported first, even when the topology also fails
    bad_v = v.copy()
    bad_v[t[7, 0]] = bad_v[t[7, 1]]  # triangle 7 collapses ...
    bad_t = t.copy()
    bad_t[3] = bad_t[3, ::-1]  # ... and triangle 3 is wound the other way
    bad_ids = _source_edge_ids(bad_t)
    for ids in (None, bad_ids):  # sort pairing, and the scatter pairing checked on the worker
        with pytest.raises(MeshInputError, match="zero-area"):
            from_triangles(bad_v, bad_t, edge_ids=ids)
        with pytest.raises(MeshInputError, match="inconsistent winding"):
            from_triangles(v, bad_t, edge_ids=ids)
    wrong = _source_edge_ids(t)
    wrong[[0, 1]] = wrong[[1, 0]]
    with pytest.raises(MeshInputError):
        from_triangles(v, t, edge_ids=wrong)


def test_source_edge_ids_with_unused_ids_fall_back_to_the_dual_numbering():
    """Loose source edges (ids no triangle uses) leave gaps: the dual numbers its own edges."""
    m = trimesh.creation.icosphere(subdivisions=2)
    v, t = np.asarray(m.vertices), np.asarray(m.faces)
    mesh = from_triangles(v, t, edge_ids=2 * _source_edge_ids(t) + 1)
    assert "dart_edges" not in mesh._cache
    _check_polygon_edges(mesh)
    np.testing.assert_array_equal(mesh.neighbors, from_triangles(v, t).neighbors)


def test_pairing_paths_agree_on_cut_and_flipped_spheres(monkeypatch):
    """Sort pairing, scatter pairing, one thread or two: the same dual or the same refusal."""
    from simplex_addon.core import convert

    rng = np.random.default_rng(1)
    ico = trimesh.creation.icosphere(subdivisions=2)
    v, tris = np.asarray(ico.vertices), np.asarray(ico.faces)
    centroids = v[tris].mean(axis=1)
    outcomes = set()
    for trial in range(60):
        dirs = rng.normal(size=(rng.integers(1, 4), 3))
        dirs /= np.linalg.norm(dirs, axis=1)[:, None]
        t = tris[((centroids @ dirs.T) < rng.uniform(0.3, 0.95)).all(axis=1)].copy()  # caps cut off
        if trial % 3 == 0:
            flip = rng.random(len(t)) < 0.02
            t[flip] = t[flip][:, ::-1]
        ids = _source_edge_ids(t)
        results = []
        for threads in (False, True):
            monkeypatch.setattr(convert, "_THREAD_MIN", 0 if threads else 10**9)
            for e in (None, ids):
                try:
                    results.append(from_triangles(v, t, edge_ids=e, allow_seams=True))
                except MeshInputError as exc:
                    results.append(str(exc).split(":")[0])
        if isinstance(results[0], str):
            assert results == [results[0]] * 4, results
            outcomes.add(results[0])
            continue
        for other in results[1:]:
            np.testing.assert_array_equal(other.neighbors, results[0].neighbors)
            np.testing.assert_array_equal(other.corner_faces, results[0].corner_faces)
            np.testing.assert_array_equal(other.points, results[0].points)
        _check_polygon_edges(results[1])
        outcomes.add("ok")
    assert "ok" in outcomes and len(outcomes) > 1  # both kinds of case were met
