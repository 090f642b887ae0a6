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

import threading
from collections import OrderedDict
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
#: Searches remembered (by a digest of their input, :func:`triangle_self_intersections`): a plan counts the same
#: surface's crossings more than once (spot -> bob: 5 of 29 searches repeated one before), and a bake's check
#: (:func:`~.morph_legs.check_bake`) counts again the states :func:`~.morph_legs.morph_legs` counted choosing its
#: legs (up to 13 a leg, and legs morphed in between): 64, each a few kB where the surface is clean.
CACHED = 64
_RESULTS: OrderedDict = OrderedDict()
_LOCK = threading.Lock()
#: The broad phase's classes of triangles double in radius from this percentile's (:func:`_candidate_chunks`).
BASE_PERCENTILE = 10
#: Pairs within a class listed at once by ``query_pairs`` (16 B each, twice while listed) when a sample says
#: they are no more; past it, blocks of queries (``sparse_distance_matrix``, about ``CHUNK`` pairs each).
PAIRS_AT_ONCE = 4_000_000
#: ... divided by this where the candidates are listed lazily (a caller that may stop early): 1, the same bound (a
#: class within it is listed in about a second; a crumpled frame's class, far past it, still a block at a time). At
#: 4, a 20k-node frame's 55k-triangle class (1.4 million pairs) was queried in blocks, each pair found from both
#: sides: 1.27x the time of one listing (three morph frames of sphere20k -> torus, alternated, one run).
LAZY_MARGIN = 1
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


def _candidate_chunks(
    centre: np.ndarray, radius: np.ndarray, budget: int = CHUNK, lazy: bool = False, boxes: tuple | None = None
):
    """Pairs i < j whose bounding spheres meet (a superset of the crossing pairs), in chunks of about ``budget``.

    The triangles are put in classes of radius doubling from the :data:`BASE_PERCENTILE` th percentile's;
    each class is queried against itself and every smaller class with the two classes' largest radii: a few
    large triangles never widen the search of the many small ones, and a crowded copy's many tiny fans (spot
    -> bob's: a median radius half the 90th percentile's) are not searched at the larger ones' reach.

    Within a class the pairs are listed at once (``query_pairs``) where a sample of its queries (or, near
    the bound, the exact count) says they are at most :data:`PAIRS_AT_ONCE`. Else, and between classes, a
    block of queries at a time in the tree's leaf order (neighbours together): each block's pairs are
    counted (``count_neighbors``), then listed in C (``sparse_distance_matrix``: no Python list per query).
    A block is sized from the last one's count (the sample's at first) to give about ``budget`` pairs, and
    one counted above twice that is made smaller before it is listed: memory stays bounded however many
    there are (a crumpled copy whose large faces span the whole surface has hundreds of millions). Every
    chunk handed on is at most ``budget`` pairs.

    ``lazy``: the same pairs, the blocks growing from 256 queries (doubling, up to that size) and the sample
    deciding (within :data:`LAZY_MARGIN`) where a class is listed at once, so a caller that stops early (a limit)
    does not first list them all (a crumpled 20k frame: 1.8 billion); the chunks come in another order and size.

    ``boxes``: ``(lo, hi)``, the triangles' axis-aligned boxes, (n, 3) each: only the pairs whose boxes meet too
    are given (the test :func:`triangle_self_intersections` makes, made here first, an axis at a time on
    1-D arrays, before the spheres' distances).
    """
    from scipy.spatial import cKDTree

    n = len(centre)
    if n < 2:
        return
    base = max(float(np.percentile(radius, BASE_PERCENTILE)), 1e-300)
    level = np.maximum(0, np.ceil(np.log2(np.maximum(radius / base, 1e-300)))).astype(np.int64)
    members = [np.flatnonzero(level == k) for k in range(int(level.max()) + 1)]
    members = [m for m in members if len(m)]
    trees = [cKDTree(centre[m]) for m in members]
    r_max = [float(radius[m].max()) for m in members]
    axes = (
        None
        if boxes is None
        else [(np.ascontiguousarray(boxes[0][:, k]), np.ascontiguousarray(boxes[1][:, k])) for k in range(3)]
    )

    def meet(a, b):
        """The pairs (a < b) whose boxes (an axis at a time) and spheres meet, as (k, 2)."""
        for lo_k, hi_k in axes or ():
            keep = (lo_k[a] <= hi_k[b]) & (lo_k[b] <= hi_k[a])
            a, b = a[keep], b[keep]
        d = np.linalg.norm(centre[a] - centre[b], axis=1)
        keep = d <= radius[a] + radius[b]
        return np.stack([a[keep], b[keep]], axis=1)

    def handed(a, b):
        """``meet`` over slices of at most ``budget`` pairs (each given as (smaller, larger) already)."""
        for e in range(0, len(a), budget):
            out = meet(a[e : e + budget], b[e : e + budget])
            if len(out):
                yield out

    for j, mj in enumerate(members):  # a class against itself and every smaller one: a few dozen queries
        for i in range(j + 1):
            mi, reach = members[i], r_max[j] + r_max[i]
            # the pairs a block of queries gives, from a sample of the class's (ordered, each with itself
            # within a class: an over-estimate)
            sample = trees[j].data[:: max(1, len(mj) // 2048)]
            per_query = cKDTree(sample).count_neighbors(trees[i], reach) / len(sample)
            few = per_query * len(mj) / 2
            if i == j and not lazy and PAIRS_AT_ONCE / 4 < few <= 4 * PAIRS_AT_ONCE:  # near the bound: counted
                few = (int(trees[j].count_neighbors(trees[j], reach)) - len(mj)) / 2
            if i == j and few <= PAIRS_AT_ONCE / (LAZY_MARGIN if lazy else 1):
                p = trees[j].query_pairs(reach, output_type="ndarray")  # i < j; mj increasing
                yield from handed(mj[p[:, 0]], mj[p[:, 1]])
                continue
            order = trees[j].indices
            step = max(1, int(budget / max(per_query, 1e-300)))
            step = min(256, step) if lazy else step
            s = 0
            while s < len(order):
                q = order[s : s + step]
                block = cKDTree(trees[j].data[q])
                c = int(block.count_neighbors(trees[i], reach))  # counted in C first: the memory stays bounded
                if c > 2 * budget and len(q) > 1:  # denser here than the sample: a smaller block
                    step = max(1, int(len(q) * budget / c))
                    continue
                s += len(q)
                fit = max(1, int(budget * len(q) / max(c, 1)))  # the block that gives about a chunk here
                step = min(2 * len(q), fit) if lazy else fit
                if not c:
                    continue
                sd = block.sparse_distance_matrix(trees[i], reach, output_type="ndarray")
                a, b = mj[q[sd["i"]]], mi[sd["j"]]
                if i == j:  # found from both sides: kept from the smaller index's
                    keep = a < b
                    a, b = a[keep], b[keep]
                else:
                    a, b = np.minimum(a, b), np.maximum(a, b)
                yield from handed(a, b)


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
    key = _cache_key(v, t, lazy)
    known = _recall(key, limit)
    if known is not None:
        return known
    res = _search(v, t, limit, lazy, empty)
    _remember(key, limit, res)
    return res


def _cache_key(v: np.ndarray, t: np.ndarray, lazy: bool) -> tuple:
    """The search's inputs as a digest (positions and triangles to the bit, the search's constants)."""
    import hashlib

    h = hashlib.blake2b(digest_size=16)
    for a in (np.ascontiguousarray(v), np.ascontiguousarray(t)):
        h.update(str(a.shape).encode())
        h.update(a.view(np.uint8).ravel())  # no copy of a contiguous array
    return (h.hexdigest(), bool(lazy), CHUNK, PAIRS_AT_ONCE, BASE_PERCENTILE, LAZY_MARGIN)


def _recall(key: tuple, limit: int | None):
    """A result the same search gave before: a complete one answers any limit it stays within (the same
    search with that limit never stops, so gives the same pairs in the same order); one stopped past a
    limit answers that limit only."""
    with _LOCK:
        for lim, res in _RESULTS.get(key, ()):
            if (res.complete and (limit is None or res.count <= limit)) or (not res.complete and lim == limit):
                _RESULTS.move_to_end(key)
                return res
    return None


def _remember(key: tuple, limit: int | None, res: SelfIntersections) -> None:
    for a in (res.pairs, res.faces, res.points):
        a.flags.writeable = False  # shared with later calls: read-only
    with _LOCK:
        _RESULTS.setdefault(key, []).append((limit, res))
        _RESULTS.move_to_end(key)
        while len(_RESULTS) > CACHED:
            _RESULTS.popitem(last=False)


def _search(v: np.ndarray, t: np.ndarray, limit: int | None, lazy: bool, empty: SelfIntersections):
    """:func:`triangle_self_intersections` on checked input, not cached."""
    corner = v[t]  # (t, 3, 3)
    centre = corner.mean(axis=1)
    radius = np.linalg.norm(corner - centre[:, None, :], axis=2).max(axis=1)
    lo, hi = corner.min(axis=1), corner.max(axis=1)
    found, where = [], []
    n_cand = n_found = 0
    complete = True
    for chunk in _candidate_chunks(centre, radius, lazy=lazy, boxes=(lo, hi)):  # the boxes meet too
        for s in range(0, len(chunk), CHUNK):
            p = chunk[s : s + CHUNK]
            ta, tb = t[p[:, 0]], t[p[:, 1]]
            shared = (ta[:, :, None] == tb[:, None, :]).any(axis=(1, 2))
            p = p[~shared]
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
