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

__all__ = [
    "FRAME_CAP",
    "SelfIntersections",
    "frame_crossings",
    "frames_cap",
    "mesh_self_intersections",
    "triangle_self_intersections",
]

#: Candidate pairs listed and tested at once (bounds the memory: about 1 kB per pair, whatever the total).
CHUNK = 200_000
#: Pairs within the first class listed at once by ``query_pairs`` (about 150 B each) when known to be no more.
PAIRS_AT_ONCE = 2_000_000
#: A per-frame check (a morph's frames, a bake) counts crossing pairs up to at least this many, then stops
#: with a lower bound (a crumpled 20k-node frame has about 1.9 billion candidate pairs: an hour in full).
FRAME_CAP = 1000
#: ... or up to this many times the count of the frames' start, where that is more.
FRAME_CAP_FACTOR = 10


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
    complete : bool
        Every pair was tested (False: the search stopped past a ``limit``, and ``count`` is a
        lower bound).
    """

    pairs: np.ndarray
    faces: np.ndarray
    points: np.ndarray
    candidates: int
    complete: bool = True

    @property
    def count(self) -> int:
        return int(len(self.pairs))


def _blocks(counts: np.ndarray, budget: int):
    """Consecutive slices of queries whose result counts sum to at most ``budget`` (one query at least)."""
    total = np.cumsum(counts)
    s = 0
    while s < len(counts):
        base = total[s - 1] if s else 0
        e = int(np.searchsorted(total, base + budget, side="right"))
        e = max(e, s + 1)
        yield slice(s, e)
        s = e


def _candidate_chunks(centre: np.ndarray, radius: np.ndarray, budget: int = CHUNK, lazy: bool = False):
    """Pairs i < j whose bounding spheres meet (a superset of the crossing pairs), in chunks of about ``budget``.

    The triangles are put in classes of radius doubling from the 90th percentile's; each
    class is queried against every class up to its own with its own radius plus that class's
    largest (``query_pairs`` within the first class): a few large triangles never widen the
    search of the many small ones. The pairs are counted first (``return_length``,
    ``count_neighbors``) and listed a block of queries at a time, so memory stays bounded by
    ``budget`` pairs however many there are (a crumpled copy whose large faces span the whole
    surface has hundreds of millions).

    ``lazy``: the same pairs, counted a growing slice of queries at a time (256, doubling) and never all
    at once (``query_pairs`` only where a sample says they are few), so a caller that stops early (a
    limit) does not first count them all (a crumpled 20k frame: 1.8 billion, about 20 s); the chunks
    come in another order and size.
    """
    from itertools import chain

    from scipy.spatial import cKDTree

    n = len(centre)
    if n < 2:
        return
    typical = max(float(np.percentile(radius, 90)), 1e-300)
    level = np.maximum(0, np.ceil(np.log2(np.maximum(radius / typical, 1e-300)))).astype(np.int64)
    members = [np.flatnonzero(level == k) for k in range(int(level.max()) + 1)]
    trees = [cKDTree(centre[m]) if len(m) else None for m in members]

    def meet(a, b):
        p = np.sort(np.stack([a, b], axis=1), axis=1)
        d = np.linalg.norm(centre[p[:, 0]] - centre[p[:, 1]], axis=1)
        return p[d <= radius[p[:, 0]] + radius[p[:, 1]]]

    for j, mj in enumerate(members):  # a class against itself and every smaller one: a few dozen queries
        if not len(mj):
            continue
        r_j = float(radius[mj].max())
        for i in range(j + 1):
            mi = members[i]
            if not len(mi):
                continue
            if i == j == 0:
                # query_pairs lists them all at once: only where they are known to be few enough (a sample's
                # count first, then the exact one; ordered pairs, each point with itself too; lazy: the
                # sample's alone, with a margin, never counting them all)
                sample = trees[0].data[:: max(1, len(mj) // 2048)]
                few = cKDTree(sample).count_neighbors(trees[0], 2.0 * r_j) * len(mj) / len(sample) / 2
                if few > PAIRS_AT_ONCE / 4 and not lazy:
                    few = (int(trees[0].count_neighbors(trees[0], 2.0 * r_j)) - len(mj)) // 2
                if few <= PAIRS_AT_ONCE / (4 if lazy else 1):
                    p = trees[0].query_pairs(2.0 * r_j, output_type="ndarray")
                    if len(p):
                        yield meet(mj[p[:, 0]], mj[p[:, 1]])
                    continue
            reach_all = radius[mj] + float(radius[mi].max())
            s, step = 0, (256 if lazy else len(mj))
            while s < len(mj):
                q, reach = mj[s : s + step], reach_all[s : s + step]
                s, step = s + step, 2 * step
                counts = np.asarray(trees[i].query_ball_point(centre[q], reach, return_length=True), dtype=np.int64)
                if not counts.sum():
                    continue
                for blk in _blocks(counts, budget):
                    lists = trees[i].query_ball_point(centre[q[blk]], reach[blk])
                    k = int(counts[blk].sum())
                    if not k:
                        continue
                    a = np.repeat(q[blk], counts[blk])
                    b = mi[np.fromiter(chain.from_iterable(lists), dtype=np.int64, count=k)]
                    keep = a != b if i < j else a < b  # a pair within one class once
                    if keep.any():
                        yield meet(a[keep], b[keep])


def _candidate_pairs(centre: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """(k, 2) pairs i < j whose bounding spheres meet, all at once (:func:`_candidate_chunks`)."""
    out = list(_candidate_chunks(centre, radius))
    if not out:
        return np.zeros((0, 2), dtype=np.int64)
    return np.concatenate(out)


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


def triangle_self_intersections(vertices, triangles, limit: int | None = None, lazy: bool = False) -> SelfIntersections:
    """The pairs of triangles of one surface that cross each other (sharing no vertex).

    Parameters
    ----------
    vertices : (n, 3) array-like of float
    triangles : (t, 3) array-like of int
    limit : int, optional
        Stop once more than this many crossing pairs are found (a caller that only needs to
        know whether a count exceeds a bound): the result then has ``complete`` False and
        ``count`` is a lower bound, above ``limit``.
    lazy : bool
        List the candidate pairs a small slice at a time, never counting them all first (the same
        pairs when complete; with ``limit``, a crumpled surface stops in seconds, not after counting
        its billions of candidates; which pairs a stopped search found differs).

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
    lo, hi = corner.min(axis=1), corner.max(axis=1)
    found, where = [], []
    n_cand = n_found = 0
    complete = True
    for chunk in _candidate_chunks(centre, radius, lazy=lazy):
        for s in range(0, len(chunk), CHUNK):
            p = chunk[s : s + CHUNK]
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
            n_found += int(hit.sum())
            if limit is not None and n_found > limit:
                complete = False
                break
        if not complete:
            break
    if not n_found:
        return SelfIntersections(empty.pairs, empty.faces, empty.points, n_cand, complete)
    pairs = np.concatenate(found)
    return SelfIntersections(pairs, np.unique(pairs), np.concatenate(where), n_cand, complete)


def mesh_self_intersections(mesh, points=None, limit: int | None = None, lazy: bool = False) -> SelfIntersections:
    """Crossing face pairs of a simplex mesh as rendered (centroid fans, ends left open).

    Parameters
    ----------
    mesh : SimplexMesh
        The structure (and the positions, unless ``points`` is given).
    points : (n, 3) array-like, optional
        Positions to test on ``mesh``'s structure (a morph's frame).
    limit : int, optional
        Stop past this many crossing pairs (:func:`triangle_self_intersections`).
    lazy : bool
        The candidates a slice at a time (:func:`triangle_self_intersections`).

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
    res = triangle_self_intersections(verts, tris, limit=limit, lazy=lazy)
    face_of = np.flatnonzero(~np.asarray(mesh.face_is_end))[tris[:, 0] - mesh.n_nodes]
    faces = np.unique(face_of[res.pairs]) if res.count else np.zeros(0, np.int64)
    return SelfIntersections(res.pairs, faces, res.points, res.candidates, res.complete)


def frames_cap(mesh, start=None) -> int:
    """The count past which a per-frame check stops: ``max(FRAME_CAP, FRAME_CAP_FACTOR x`` the crossings of
    ``start`` (positions on ``mesh``'s structure; default ``mesh``'s own)``)``, the start itself counted up
    to ``FRAME_CAP_FACTOR * FRAME_CAP`` at most (a start crumpled past it gives a cap of that times ten)."""
    c = mesh_self_intersections(mesh, start, limit=FRAME_CAP_FACTOR * FRAME_CAP, lazy=True).count
    return max(FRAME_CAP, FRAME_CAP_FACTOR * int(c))


def frame_crossings(mesh, points, cap: int) -> tuple[int, bool]:
    """Crossing pairs of one frame ``points`` on ``mesh``'s structure, counted up to past ``cap``:
    ``(count, complete)``; ``complete`` False: ``count`` is a lower bound (at least that many cross)."""
    res = mesh_self_intersections(mesh, points, limit=cap, lazy=True)
    return int(res.count), bool(res.complete)
