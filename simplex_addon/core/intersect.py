"""Self-intersection of a surface: pairs of triangles that cross each other (issue 12, item 3).

A simplex mesh is tested as it is rendered (:func:`~.convert.to_triangles`: a fan from each
face's centroid, the triangles :func:`~.fitting.fold_count` checks too). Two triangles
*cross* when an edge of one passes through the other: for two triangles that are not
coplanar, the segment where they meet ends on edges of theirs, so one of the six
segment-triangle tests finds it. Triangles sharing a node are not tested (a fold between
neighbours is :func:`~.fitting.fold_count`'s); coplanar contact, of measure zero on a
deformed surface, is not counted.

Broad phase: every triangle's bounding sphere (centre at its centroid, radius to its
farthest corner); :class:`scipy.spatial.cKDTree` on the centres, one per class of radius
(doubling), gives the pairs whose spheres may meet, then their axis-aligned boxes are compared.
Narrow phase: the segment-triangle tests (Moller-Trumbore), vectorised over the pairs in
chunks. No Python loop over triangles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError

__all__ = ["SelfIntersections", "mesh_self_intersections", "triangle_self_intersections"]

#: Candidate pairs tested at once (bounds the narrow phase's memory: about 1 kB per pair).
CHUNK = 200_000


@dataclass(frozen=True)
class SelfIntersections:
    """Crossing triangle pairs of a surface.

    Attributes
    ----------
    pairs : (k, 2) int64
        Indices of the triangles that cross (into the triangles tested), first < second.
    count : int
        ``len(pairs)``.
    faces : (m,) int64
        For a simplex mesh: the faces whose fans cross another's (sorted, unique); for
        triangles, the triangles in some pair.
    points : (k, 3) float64
        One point on each crossing (where the first crossing edge meets the other triangle).
    candidates : int
        Pairs the broad phase handed to the exact test.
    """

    pairs: np.ndarray
    faces: np.ndarray
    points: np.ndarray
    candidates: int

    @property
    def count(self) -> int:
        return int(len(self.pairs))


def _candidate_pairs(centre: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """(k, 2) pairs i < j whose bounding spheres meet (a superset of the crossing pairs).

    The triangles are put in classes of radius doubling from the 90th percentile's; each
    class is queried against every class up to its own with its own radius plus that class's
    largest (``query_pairs`` within the first class): a few large triangles never widen the
    search of the many small ones.
    """
    from scipy.spatial import cKDTree

    n = len(centre)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    typical = max(float(np.percentile(radius, 90)), 1e-300)
    level = np.maximum(0, np.ceil(np.log2(np.maximum(radius / typical, 1e-300)))).astype(np.int64)
    members = [np.flatnonzero(level == k) for k in range(int(level.max()) + 1)]
    trees = [cKDTree(centre[m]) if len(m) else None for m in members]
    out = []
    for j, mj in enumerate(members):  # a class against itself and every smaller one: a few dozen queries
        if not len(mj):
            continue
        r_j = float(radius[mj].max())
        if j == 0:
            p = trees[0].query_pairs(2.0 * r_j, output_type="ndarray")
            if len(p):
                out.append(mj[p])
            continue
        for i in range(j + 1):
            mi = members[i]
            if not len(mi):
                continue
            lists = trees[i].query_ball_point(centre[mj], radius[mj] + float(radius[mi].max()))
            sizes = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(mj))
            if not sizes.sum():
                continue
            a = np.repeat(mj, sizes)
            b = mi[np.concatenate([np.asarray(x, dtype=np.int64) for x in lists if len(x)])]
            keep = a != b if i < j else a < b  # a pair within one class once
            out.append(np.stack([a[keep], b[keep]], axis=1))
    if not out:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.sort(np.concatenate(out), axis=1)
    d = np.linalg.norm(centre[pairs[:, 0]] - centre[pairs[:, 1]], axis=1)
    return pairs[d <= radius[pairs[:, 0]] + radius[pairs[:, 1]]]


def _segments_hit(o, e, v0, v1, v2):
    """Whether segments ``o -> o + e`` cross triangles ``(v0, v1, v2)`` (all (k, 3)); (hit, point)."""
    e1, e2 = v1 - v0, v2 - v0
    pv = np.cross(e, e2)
    det = np.einsum("ij,ij->i", e1, pv)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) * np.linalg.norm(e, axis=1)
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)  # not parallel (coplanar contact is not counted)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tv = o - v0
    u = np.einsum("ij,ij->i", tv, pv) * inv
    qv = np.cross(tv, e1)
    v = np.einsum("ij,ij->i", e, qv) * inv
    t = np.einsum("ij,ij->i", e2, qv) * inv
    hit = ok & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (t >= 0.0) & (t <= 1.0)
    return hit, o + t[:, None] * e


def triangle_self_intersections(vertices, triangles) -> SelfIntersections:
    """The pairs of triangles of one surface that cross each other (sharing no vertex).

    Parameters
    ----------
    vertices : (n, 3) array-like of float
    triangles : (t, 3) array-like of int

    Returns
    -------
    SelfIntersections
        ``faces`` are the triangles that cross another.

    Raises
    ------
    ParameterError
        Non-finite vertices, or triangle indices out of range.
    """
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ParameterError(f"vertices must have shape (n, 3); got {v.shape}")
    if len(t) and (t.min() < 0 or t.max() >= len(v)):
        bad = int(np.flatnonzero((t < 0).any(axis=1) | (t >= len(v)).any(axis=1))[0])
        raise ParameterError(f"triangle {bad} has a vertex index outside 0..{len(v) - 1}: {t[bad].tolist()}")
    if not np.isfinite(v).all():
        bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
        raise ParameterError(f"{len(bad)} vertices are not finite (first: {int(bad[0])})")
    empty = SelfIntersections(np.zeros((0, 2), np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), 0)
    if len(t) < 2:
        return empty
    corner = v[t]  # (t, 3, 3)
    centre = corner.mean(axis=1)
    radius = np.linalg.norm(corner - centre[:, None, :], axis=2).max(axis=1)
    pairs = _candidate_pairs(centre, radius)
    lo, hi = corner.min(axis=1), corner.max(axis=1)
    found, where = [], []
    n_cand = 0
    for s in range(0, len(pairs), CHUNK):
        p = pairs[s : s + CHUNK]
        a, b = p[:, 0], p[:, 1]
        box = ((lo[a] <= hi[b]) & (lo[b] <= hi[a])).all(axis=1)
        shared = (t[a][:, :, None] == t[b][:, None, :]).any(axis=(1, 2))
        p = p[box & ~shared]
        n_cand += len(p)
        if not len(p):
            continue
        a, b = p[:, 0], p[:, 1]
        hit = np.zeros(len(p), dtype=bool)
        point = np.zeros((len(p), 3))
        for x, y in ((a, b), (b, a)):  # the edges of one against the other triangle, both ways
            for k in range(3):
                o = corner[x, k]
                h, q = _segments_hit(o, corner[x, (k + 1) % 3] - o, corner[y, 0], corner[y, 1], corner[y, 2])
                new = h & ~hit
                point[new] = q[new]
                hit |= h
        found.append(p[hit])
        where.append(point[hit])
    if not found:
        return SelfIntersections(empty.pairs, empty.faces, empty.points, n_cand)
    pairs = np.concatenate(found)
    return SelfIntersections(pairs, np.unique(pairs), np.concatenate(where), n_cand)


def mesh_self_intersections(mesh, points=None) -> SelfIntersections:
    """Crossing face pairs of a simplex mesh as rendered (centroid fans, ends left open).

    Parameters
    ----------
    mesh : SimplexMesh
        The structure (and the positions, unless ``points`` is given).
    points : (n, 3) array-like, optional
        Positions to test on ``mesh``'s structure (a morph's frame).

    Returns
    -------
    SelfIntersections
        ``pairs`` index the fan triangles; ``faces`` are the mesh's faces whose fans cross
        another face's (two fans of one face never count: they share its centre).

    Raises
    ------
    ParameterError
        ``points`` of the wrong shape or not finite.
    """
    from .convert import to_triangles
    from .mesh import SimplexMesh

    if points is not None:
        p = np.asarray(points, dtype=np.float64)
        if p.shape != (mesh.n_nodes, 3):
            raise ParameterError(f"points must have shape ({mesh.n_nodes}, 3); got {p.shape}")
        mesh = SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    verts, tris = to_triangles(mesh, "centroid")
    res = triangle_self_intersections(verts, tris)
    face_of = np.flatnonzero(~np.asarray(mesh.face_is_end))[tris[:, 0] - mesh.n_nodes]
    faces = np.unique(face_of[res.pairs]) if res.count else np.zeros(0, np.int64)
    return SelfIntersections(res.pairs, faces, res.points, res.candidates)
