"""Fitting simplex meshes to data (SIMPLEX_MATH.md section 4).

- Targets answer closest-point queries: :class:`PointCloudTarget` (a cKDTree
  over the points) and :class:`MeshTarget` (the closest point on the surface
  of a triangle mesh: candidate triangles from a cKDTree over triangle
  centroids, then a vectorised point-to-triangle projection).
- :class:`DataForce` is the external force
  ``F_ext = beta G(|Q - P| / D) ((Q - P).n) n`` (G = 1 on [0, 1], a short
  quadratic tail to 0 at ``1 + tail``, 0 beyond), plugged into
  :attr:`Solver.extra_forces`; optionally each data point also pulls its
  closest node (``attraction``), which is what draws a shrinking surface into
  thin protrusions.
- Loaders for point clouds, target meshes and the Stanford range scans
  aligned by their ``.conf`` file; initial shapes (sphere, box or PCA
  ellipsoid, as the dual of an icosphere); coarse-to-fine transfer;
  :func:`fit`, the one-shot driver.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from time import perf_counter as _perf

import numpy as np
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from .convert import from_triangles, to_triangulation
from .errors import MeshInputError, ParameterError, TopologyError
from .geometry import fan_triangles, local_geometry
from .io import load_triangle_mesh
from .limits import check_allocation
from .solver import Solver, SolverParams, _check_range
from .topology import MeshEditor, Transformation
from .transform import refinement_criterion

__all__ = [
    "PointCloudTarget",
    "MeshTarget",
    "DataForce",
    "FitStage",
    "FitResult",
    "closest_points_on_triangles",
    "subsample_points",
    "fold_count",
    "load_points",
    "load_range_scans",
    "load_target_mesh",
    "initial_mesh",
    "transfer_to_finer",
    "fit",
    "adaptive_stages",
    "data_node_budget",
    "adaptation_criterion",
    "data_range_function",
    "mean_edge_length",
]


# ----------------------------------------------------------------------------- geometry
def closest_points_on_triangles(points, a, b, c):
    """Closest point of each triangle to each point (row by row).

    Parameters
    ----------
    points, a, b, c : (k, 3) array-like of float64
        Query points and the corners of one triangle per query.

    Returns
    -------
    closest : (k, 3) float64
    bary : (k, 3) float64
        Barycentric coordinates of ``closest`` in ``(a, b, c)``.
    dist2 : (k,) float64
        Squared distances.

    Notes
    -----
    Ericson's region classification (Real-Time Collision Detection, 5.1.5),
    vectorised: vertex regions, edge regions, then the face. Degenerate
    triangles fall into an edge or vertex region and stay finite.
    """
    p = np.asarray(points, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)
    q, v, w, d2 = _closest_on_triangles(p, a, b, c)
    return q, np.stack([1.0 - v - w, v, w], axis=1), d2


def _closest_on_triangles(p, a, b, c):
    """:func:`closest_points_on_triangles` without the barycentric stack: ``(closest, v, w, dist2)``."""
    ab, ac, ap = b - a, c - a, p - a
    dot = lambda u, v: np.einsum("ij,ij->i", u, v)  # noqa: E731
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = p - b
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = p - c
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    k = len(p)
    v = np.zeros(k)
    w = np.zeros(k)
    done = np.zeros(k, dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        # vertex a
        m = (d1 <= 0) & (d2 <= 0)
        done |= m
        # vertex b
        m = ~done & (d3 >= 0) & (d4 <= d3)
        v[m] = 1.0
        done |= m
        # edge ab
        m = ~done & (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        v[m] = d1[m] / (d1[m] - d3[m])
        done |= m
        # vertex c
        m = ~done & (d6 >= 0) & (d5 <= d6)
        w[m] = 1.0
        done |= m
        # edge ac
        m = ~done & (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        w[m] = d2[m] / (d2[m] - d6[m])
        done |= m
        # edge bc
        m = ~done & (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
        t = (d4[m] - d3[m]) / ((d4[m] - d3[m]) + (d5[m] - d6[m]))
        v[m] = 1.0 - t
        w[m] = t
        done |= m
        # face
        m = ~done
        den = va[m] + vb[m] + vc[m]
        v[m] = vb[m] / den
        w[m] = vc[m] / den
    bad = ~(np.isfinite(v) & np.isfinite(w))
    v[bad] = 0.0
    w[bad] = 0.0
    q = a + v[:, None] * ab + w[:, None] * ac
    diff = p - q
    return q, v, w, dot(diff, diff)


class PointCloudTarget:
    """Closest data points from a cKDTree.

    Parameters
    ----------
    points : (m, 3) array-like of float
        Finite data points (at least one).

    Raises
    ------
    MeshInputError
        Empty, wrongly shaped or non-finite data.
    """

    def __init__(self, points):
        self.points = _check_points(points, "data points")
        self.tree = cKDTree(self.points, **_FAR_QUERY_TREE)

    def subsampled(self, n_max: int) -> PointCloudTarget:
        """This cloud thinned to at most about ``n_max`` voxel means (cached per size).

        The tree of every size is built once and kept, so the stages of a fit
        that ask for the same size share it. ``n_max >= len(points)``: self.
        """
        n_max = int(n_max)
        if n_max >= len(self.points):
            return self
        cache = self.__dict__.setdefault("_subsamples", {})
        if n_max not in cache:
            pts, counts = subsample_points(self.points, n_max)
            sub = PointCloudTarget(pts)
            sub.weights = counts
            cache[n_max] = sub
        return cache[n_max]

    def closest(self, queries, workers: int = 0):
        """Closest data point of each query (``workers=0``: threads only for large queries).

        Parameters
        ----------
        queries : (k, 3) array-like of float64

        Returns
        -------
        closest : (k, 3) float64
        dist : (k,) float64
        """
        q = np.asarray(queries, dtype=np.float64)
        d, i = self.tree.query(q, workers=workers or _workers(len(q)))
        return self.points[i], d

    def closest_and_mean(self, queries, k: int, workers: int = 0, weighting: str = "mean"):
        """Closest data point of each query and the centroid of its ``k`` nearest.

        Parameters
        ----------
        queries : (m, 3) array-like of float64
        k : int >= 1
        weighting : {"mean", "gauss"}
            ``"mean"``: the plain centroid. ``"gauss"``: each of the ``k`` points
            weighted by ``exp(-(d_j / s)^2)``, ``d_j`` its distance from the query
            and ``s`` the distance of the ``k // 2``-th nearest (the kernel's width
            follows the local density; the closest points count most).

        Returns
        -------
        closest : (m, 3) float64
        dist : (m,) float64
            Distance to ``closest``.
        mean : (m, 3) float64
            Centroid of the ``k`` nearest data points (``closest`` when ``k == 1``
            or the cloud has one point).
        """
        q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
        k = int(min(max(1, k), len(self.points)))
        d, i = self.tree.query(q, k=k, workers=workers or _workers(len(q)))
        if k == 1:
            return self.points[i], d, self.points[i]
        i = np.asarray(i).reshape(len(q), k)
        d = np.asarray(d).reshape(len(q), k)
        X = self.points.T
        if weighting == "gauss":
            s = np.maximum(d[:, k // 2 : k // 2 + 1], 1e-300)
            w = np.exp(-np.square(d / s))
            w /= w.sum(axis=1, keepdims=True)
            mean = np.stack([np.einsum("mk,mk->m", np.take(X[j], i), w) for j in range(3)], axis=1)
        else:
            mean = np.stack([np.take(X[j], i).mean(axis=1) for j in range(3)], axis=1)
        return self.points[i[:, 0]], d[:, 0], mean

    def closest_and_plane(self, queries, k: int, workers: int = 0):
        """Closest data point, its distance, and the plane of the ``k`` nearest (centroid, unit normal).

        The normal is the direction of least spread of the ``k`` points (the
        eigenvector of their covariance with the smallest eigenvalue, one
        batched ``eigh`` of 3x3 matrices); its sign is arbitrary.

        Returns
        -------
        closest : (m, 3) float64
        dist : (m,) float64
        mean : (m, 3) float64
        normal : (m, 3) float64
        """
        q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
        k = int(min(max(3, k), len(self.points)))
        d, i = self.tree.query(q, k=k, workers=workers or _workers(len(q)))
        i = np.asarray(i).reshape(len(q), k)
        nbrs = self.points[i]  # (m, k, 3)
        mean = nbrs.mean(axis=1)
        off = nbrs - mean[:, None, :]
        cov = np.einsum("mki,mkj->mij", off, off)
        normal = np.linalg.eigh(cov)[1][:, :, 0]
        return nbrs[:, 0], np.asarray(d).reshape(len(q), k)[:, 0], mean, normal


class MeshTarget:
    """Closest points on the surface of a triangle mesh (not only its vertices).

    Parameters
    ----------
    vertices : (v, 3) array-like of float
    triangles : (t, 3) array-like of int
    candidates : int
        Triangles tried per query: the ``candidates`` with the nearest
        centroids, plus every triangle around the nearest vertex. Exact unless
        a far-centred large triangle is closer than all of them (long slivers
        next to small triangles); raise it for such meshes.

    Raises
    ------
    MeshInputError
        Empty or invalid arrays.
    """

    def __init__(self, vertices, triangles, candidates: int = 8):
        self.vertices = _check_points(vertices, "mesh vertices")
        t = np.asarray(triangles)
        if t.ndim != 2 or t.shape[1] != 3 or len(t) == 0 or not np.issubdtype(t.dtype, np.integer):
            raise MeshInputError(f"triangles must be a non-empty (t, 3) integer array; got {t.shape} {t.dtype}")
        if t.min() < 0 or t.max() >= len(self.vertices):
            bad = int(((t < 0) | (t >= len(self.vertices))).any(axis=1).sum())
            raise MeshInputError(
                f"triangle indices out of range: {bad} triangles use indices outside [0, {len(self.vertices)})"
            )
        self.triangles = t.astype(np.int64)
        self.candidates = int(min(max(1, candidates), len(t)))
        v = self.vertices
        self._a, self._b, self._c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
        centroids = (self._a + self._b + self._c) / 3.0
        self._abc = np.ascontiguousarray(np.hstack([self._a, self._b, self._c]))
        self.tree = cKDTree(centroids)
        # radius of each triangle's ball around its centroid: |Q - centroid| - radius is a
        # lower bound of the distance to the triangle (used to skip hopeless candidates)
        self._radius = np.sqrt(
            np.max([np.einsum("ij,ij->i", x - centroids, x - centroids) for x in (self._a, self._b, self._c)], axis=0)
        )
        self.vertex_tree = cKDTree(v)
        self._prune = True
        # triangles around every vertex, compressed rows
        flat = self.triangles.ravel()
        order = np.argsort(flat, kind="stable")
        self._vt = order // 3
        self._vt_off = np.zeros(len(v) + 1, dtype=np.int64)
        np.cumsum(np.bincount(flat, minlength=len(v)), out=self._vt_off[1:])
        self._deg = np.diff(self._vt_off)
        # the same rows padded with -1 to the largest degree, built once (closest() takes its rows by
        # fancy indexing): only while the padding stays small (a fan of a thousand triangles around one
        # vertex would make every row that long; closest() then assembles its rows from the compressed ones)
        width = int(self._deg.max())
        self._ring_table = None
        if width * len(v) <= 4 * len(flat) + 1024:
            self._ring_table = np.full((len(v), width), -1, dtype=np.int64)
            self._ring_table[np.arange(width)[None, :] < self._deg[:, None]] = self._vt  # row-major: the CSR order

    def _ring(self, vi, width):
        """(k, width) triangles around vertices ``vi`` (increasing indices), padded with -1."""
        if self._ring_table is not None:
            return self._ring_table[vi, :width]
        deg = self._deg[vi]
        ring = np.full((len(vi), width), -1, dtype=np.int64)
        take = np.arange(width)[None, :] < deg[:, None]
        ring[take] = self._vt[
            np.repeat(self._vt_off[vi], deg) + (np.arange(int(deg.sum())) - np.repeat(np.cumsum(deg) - deg, deg))
        ]
        return ring

    def closest(self, queries, workers: int = 0, return_triangles: bool = False):
        """Closest surface point of each query.

        Parameters
        ----------
        queries : (k, 3) array-like of float64
        return_triangles : bool
            Also return the triangle index and barycentric coordinates.

        Returns
        -------
        closest : (k, 3) float64
        dist : (k,) float64
        triangle : (k,) int64, only with ``return_triangles``
        bary : (k, 3) float64, only with ``return_triangles``
        """
        q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
        k = len(q)
        workers = workers or _workers(k)
        if k == 0:
            out, dist = np.zeros((0, 3)), np.zeros(0)
            return (out, dist, np.zeros(0, dtype=np.int64), np.zeros((0, 3))) if return_triangles else (out, dist)
        dc, cand = self.tree.query(q, k=self.candidates, workers=workers)
        cand = np.asarray(cand).reshape(k, -1)
        dc = np.asarray(dc).reshape(k, -1)
        # the ring of the nearest vertex: catches large triangles whose centroid is far
        dv, vi = self.vertex_tree.query(q, workers=workers)
        width = int(self._deg[vi].max())
        # in blocks of queries: the pairs' temporaries (some forty arrays) stay in the cache; a call of 20,000
        # queries spent 3 to 4 times longer per pair in the triangle tests than one of 500
        parts = [
            self._closest_block(q[s:e], dc[s:e], cand[s:e], dv[s:e], vi[s:e], width)
            for s, e in zip(range(0, k, _CLOSEST_BLOCK), [*range(_CLOSEST_BLOCK, k, _CLOSEST_BLOCK), k])
        ]
        out, dist, tri, v, w = (np.concatenate(x) for x in zip(*parts)) if len(parts) > 1 else parts[0]
        if return_triangles:
            return out, dist, tri, np.stack([1.0 - v - w, v, w], axis=1)
        return out, dist

    def _closest_block(self, q, dc, cand, dv, vi, width):
        """:meth:`closest` of queries ``q`` given their candidates and nearest vertices: (closest, dist, tri, v, w)."""
        k = len(q)
        deg = self._deg[vi]
        ring = self._ring(vi, width)
        ring = np.where(ring >= 0, ring, cand[:, :1])
        # Pairs actually tested (the answer is the same as testing all of [cand, ring] and
        # taking the first minimum): ring entries that repeat a candidate (or pad the ring)
        # are dropped, and candidates whose lower bound |Q - centroid| - radius exceeds the
        # distance to the nearest vertex (a surface point when it has triangles, so an upper
        # bound) cannot be the closest, unless they are in the ring.
        same = ring[:, :, None] == cand[:, None, :]  # (k, width, candidates)
        keep_ring = ~same.any(axis=2)
        ub = np.where(deg > 0, dv, np.inf)
        lb = dc - self._radius[cand]
        keep_cand = (lb <= ub[:, None] + 1e-9 * (dc + ub[:, None])) | same.any(axis=1)
        keep = np.concatenate([keep_cand, keep_ring], axis=1)
        if not self._prune:  # every pair (tests compare the two)
            keep[:] = True
        rows, cols = np.nonzero(keep)  # row-major: each row's pairs in [cand, ring] order
        tri = np.concatenate([cand, ring], axis=1)[rows, cols]
        abc = np.take(self._abc, tri, axis=0)  # one gather of the three corners (faster than three of (t, 3))
        cp, v, w, d2 = _closest_on_triangles(np.take(q, rows, axis=0), abc[:, 0:3], abc[:, 3:6], abc[:, 6:9])
        # the first minimum of each row: argmin of the row's distances, inf where a pair is not tested
        full = np.full(keep.shape, np.inf)
        full[rows, cols] = d2
        pos = np.zeros(keep.shape, dtype=np.int64)
        pos[rows, cols] = np.arange(len(rows))
        sel = pos[np.arange(k), np.argmin(full, axis=1)]
        return cp[sel], np.sqrt(d2[sel]), tri[sel], v[sel], w[sel]


#: Queries per block of :meth:`MeshTarget.closest` (about 4,000 triangle tests: their arrays fit in the cache).
_CLOSEST_BLOCK = 512


def subsample_points(points, n_max: int):
    """Voxel means of a point cloud: at most about ``n_max`` points, evenly spread.

    The cube size is chosen (a few passes of ``np.unique`` over integer cell
    coordinates) so that about ``n_max`` cells are occupied; each occupied
    cell gives the mean of its points. Means average the scanner's noise
    where the points are dense, and move a surface by at most the cell size
    squared over the radius of curvature.

    Parameters
    ----------
    points : (m, 3) array-like of float64
    n_max : int >= 1

    Returns
    -------
    means : (k, 3) float64, ``k <= max(n_max, ...)`` (within a few percent of n_max)
    counts : (k,) int64
        Points in each cell.

    Raises
    ------
    ParameterError
        ``n_max < 1``.
    MeshInputError
        Bad points.
    """
    p = _check_points(points, "points to subsample")
    n_max = _check_range("n_max", n_max, 1, 10**12, integer=True)
    if n_max >= len(p):
        return p.copy(), np.ones(len(p), dtype=np.int64)
    lo = p.min(axis=0)
    ext = float(np.ptp(p, axis=0).max()) or 1.0

    def cell_keys(h):
        cells = np.floor((p - lo) / h).astype(np.int64)
        return (cells[:, 0] * 2097152 + cells[:, 1]) * 2097152 + cells[:, 2]

    def n_occupied(h):
        # a plain sort (no inverse, no counts) in the bisection: 3x cheaper than the full unique
        key = np.sort(cell_keys(h))
        return int(np.count_nonzero(key[1:] != key[:-1])) + 1

    # bisection on the cube size (log scale) between one that gives too many cells and one that gives few enough
    small, big = ext * 1e-6, ext * 2.0
    h = ext * np.sqrt(6.0 / n_max)  # a surface sampled by n_max cells: about sqrt(area / n_max)
    best = big
    for _ in range(12):
        k = n_occupied(h)
        if k > n_max:
            small = h
        else:
            big, best = h, h
            if k >= 0.95 * n_max:
                break
        h = np.sqrt(small * big)
    uniq, inv, counts = np.unique(cell_keys(best), return_inverse=True, return_counts=True)
    means = np.stack([np.bincount(inv, weights=p[:, j], minlength=len(uniq)) for j in range(3)], axis=1)
    means /= counts[:, None]
    return means, counts.astype(np.int64)


# cKDTree build options for trees queried from afar (nodes of a coarse mesh far from a
# dense scan; dense data against a coarse mesh): without node compaction and median
# splits, 1280 far queries into the 218k bunny scan points ran 2.5x faster (23 -> 9 ms),
# near queries the same, answers identical. (Neutral for MeshTarget's trees: not used.)
_FAR_QUERY_TREE = dict(balanced_tree=False, compact_nodes=False)


def _workers(k: int) -> int:
    # cKDTree's thread pool costs ~1 ms a call: worth it only for large batches
    return -1 if k > 20000 else 1


def _check_points(points, what: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise MeshInputError(f"{what} must have shape (m, 3); got {p.shape}")
    if len(p) == 0:
        raise MeshInputError(f"{what}: none given (0 points)")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        raise MeshInputError(
            f"{what} are not finite: {int(bad.sum())} points with NaN or infinite coordinates "
            f"(first: point {int(np.flatnonzero(bad)[0])})"
        )
    return np.ascontiguousarray(p)


def check_fit_points(points, what: str = "the data") -> np.ndarray:
    """Data a closed surface can be fitted to: at least 4 points, not all in one plane.

    Returns
    -------
    (m, 3) float64

    Raises
    ------
    MeshInputError
        Too few points, all coincident, on one line or in one plane (a fit to
        them would collapse to a point, a needle or a flat sheet).
    """
    p = _check_points(points, what)
    if len(p) < 4:
        raise MeshInputError(
            f"{what}: {len(p)} point{'s' if len(p) != 1 else ''}; a fit needs at least 4, not all in one plane"
        )
    centred = p - p.mean(axis=0)
    sv = np.linalg.svd(centred[:: max(1, len(p) // 100000)], compute_uv=False)
    scale = float(np.abs(p).max()) * np.sqrt(len(p))  # round-off of the mean is relative to the coordinates
    if sv[0] <= 1e-12 * scale:
        raise MeshInputError(f"{what}: all {len(p)} points coincide (at {p[0].tolist()}): nothing to fit a surface to")
    shape = ["one line", "one plane"]
    for k, name in ((1, shape[0]), (2, shape[1])):
        if sv[k] <= 1e-9 * sv[0]:
            raise MeshInputError(
                f"{what}: all {len(p)} points lie in {name}; a closed surface fitted to them would be flat"
            )
    return p


def fold_count(mesh, points=None) -> int:
    """Folded nodes of a simplex mesh: where its rendered surface turns back on itself.

    Every non-end face is rendered as a fan of triangles from its centroid
    (:func:`~.convert.to_triangles` with centroid centres). A fan triangle
    is *flipped* when its normal points against its face's vector area (the
    sum of the fan's normals), or when its face has no area; a node is
    folded when it is a corner of a flipped triangle. A smooth surface has
    none: its faces are nearly planar and star-shaped from their centroids.
    A crumpled patch, a face folded over itself or a face turned inside out
    has some.

    Parameters
    ----------
    mesh : SimplexMesh
        The structure (and the positions, unless ``points`` is given).
    points : (n, 3) array-like of float64, optional
        Positions to test on ``mesh``'s structure (e.g. a recorded fit state).

    Returns
    -------
    int

    Raises
    ------
    ParameterError
        ``points`` of the wrong shape.
    """
    return int(folded_nodes(mesh, points).sum())


def folded_nodes(mesh, points=None) -> np.ndarray:
    """(n,) bool: the nodes :func:`fold_count` counts (same parameters and errors)."""

    p = np.asarray(mesh.points if points is None else points, dtype=np.float64)
    if p.shape != (mesh.n_nodes, 3):
        raise ParameterError(f"fold_count: points must have shape ({mesh.n_nodes}, 3); got {p.shape}")
    return FoldTest(mesh)(p)


class FoldTest:
    """:func:`folded_nodes` for many positions on one structure (the fans and sums built once).

    ``FoldTest(mesh)(points)`` is ``folded_nodes(mesh, points)``, with the
    fan triangles, the corner-to-face map and the face sizes precomputed and
    every sum a ``bincount``: cheap enough to test every solver step.
    """

    def __init__(self, mesh):
        self.n = int(mesh.n_nodes)
        keep = ~np.asarray(mesh.face_is_end, dtype=bool)
        self.corners, self.fid = fan_triangles(mesh.face_offsets, mesh.face_vertices, keep)
        off = np.asarray(mesh.face_offsets, dtype=np.int64)
        self.sizes = np.diff(off)
        self.fv = np.asarray(mesh.face_vertices, dtype=np.intp)
        self.face_of_corner = np.repeat(np.arange(len(self.sizes)), self.sizes)
        self.c0 = np.ascontiguousarray(self.corners[:, 0], dtype=np.intp)
        self.c1 = np.ascontiguousarray(self.corners[:, 1], dtype=np.intp)

    def __call__(self, points) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        if p.shape != (self.n, 3):
            raise ParameterError(f"fold_count: points must have shape ({self.n}, 3); got {p.shape}")
        folded = np.zeros(self.n, dtype=bool)
        if len(self.fid) == 0:
            return folded
        nf = len(self.sizes)
        cen = np.empty((nf, 3))
        for j in range(3):
            cen[:, j] = np.bincount(self.face_of_corner, weights=p[self.fv, j], minlength=nf)
        cen /= np.maximum(self.sizes, 1)[:, None]
        c = cen[self.fid]
        tri_n = np.cross(p[self.c0] - c, p[self.c1] - c)
        area = np.empty((nf, 3))
        for j in range(3):
            area[:, j] = np.bincount(self.fid, weights=tri_n[:, j], minlength=nf)
        a = area[self.fid]
        flat = np.einsum("ij,ij->i", a, a) <= 1e-24 * np.einsum("ij,ij->i", tri_n, tri_n).max()
        flipped = (np.einsum("ij,ij->i", tri_n, a) < 0) | flat
        folded[self.c0[flipped]] = True
        folded[self.c1[flipped]] = True
        return folded


def _cross3(a, b):
    """``np.cross`` over the last axis of two broadcastable (..., 3) arrays, without its axis shuffles."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


class FoldRelaxer:
    """Takes the folds out of positions on one structure by shape matching its faces to regular polygons.

    Each sweep, every face touching the region (the folded nodes of :class:`FoldTest`, grown by
    ``rings``) is matched to a regular polygon of its own size: the polygon's centre is the
    face's centroid, its plane the face's vector area, its edge the face's mean edge, and its
    turn the best one about that centre (the 2-D Procrustes rotation, one complex sum); its
    corners go in the face's order. Each node of the region moves ``step`` of the way to the
    mean of its three faces' corners, in 3-D, so pinched faces open up in their plane and
    pleats straighten out of it. The nodes outside the region stay. A regular face is
    star-shaped from its centroid, so a face whose nodes reach its polygon has no flipped fan
    triangle (docs/MATH.md 4.4). The region is taken again each sweep, so it follows the folds
    and shrinks as they go. Nodes marked ``fixed`` ((n,) bool, e.g. a solve's nailed nodes) never
    move; the region's other nodes relax round them.
    """

    def __init__(self, mesh, fixed=None):
        self.fixed = None
        if fixed is not None:
            self.fixed = np.asarray(fixed, dtype=bool)
            if self.fixed.shape != (int(mesh.n_nodes),):
                raise ParameterError(f"FoldRelaxer: fixed must have shape ({mesh.n_nodes},); got {self.fixed.shape}")
        off = np.asarray(mesh.face_offsets, dtype=np.int64)
        fv = np.asarray(mesh.face_vertices, dtype=np.intp)
        sizes = np.diff(off)
        keep = ~np.asarray(mesh.face_is_end, dtype=bool)
        self.n = int(mesh.n_nodes)
        self.nb = np.asarray(mesh.neighbors, dtype=np.intp)
        self.corner_faces = np.asarray(mesh.corner_faces, dtype=np.intp)
        self.fold = FoldTest(mesh)
        nf = len(sizes)
        self.group_of = np.full(nf, -1, dtype=np.intp)
        self.row_of = np.zeros(nf, dtype=np.intp)
        self.groups = []
        for g, k in enumerate(np.unique(sizes[keep])):
            f = np.flatnonzero((sizes == k) & keep)
            self.group_of[f] = g
            self.row_of[f] = np.arange(len(f))
            ring = fv[off[f][:, None] + np.arange(k)[None, :]]
            corners = np.exp(2j * np.pi * np.arange(k) / k)
            self.groups.append((ring, corners, 0.5 / np.sin(np.pi / k)))

    def _faces(self, p, faces, targets: bool = True):
        """For ``faces``: which are flipped (a fan triangle against the face's vector area, or no
        area), and the sum of their regular-polygon corners per node with the counts."""
        flipped = np.zeros(len(faces), dtype=bool)
        rows, xs = [], []
        g_of = self.group_of[faces]
        for g, (ring_all, corners, radius) in enumerate(self.groups):
            sel = np.flatnonzero(g_of == g)
            if not len(sel):
                continue
            ring = ring_all[self.row_of[faces[sel]]]
            q = p[ring]  # (f, k, 3)
            c = q.mean(axis=1)
            z = q - c[:, None, :]
            zn = z[:, np.r_[1 : z.shape[1], 0], :]
            tri = _cross3(z, zn)  # the fan's normals from the centroid
            a = tri.sum(axis=1)
            aa = np.einsum("fj,fj->f", a, a)
            flat = aa <= 1e-24 * np.einsum("fkj,fkj->fk", tri, tri).max(initial=0.0)
            flipped[sel] = (np.einsum("fkj,fj->fk", tri, a) < 0).sum(axis=1, dtype=np.intp) > 0
            flipped[sel] |= flat
            if not targets:
                continue
            a /= np.sqrt(np.maximum(aa, 1e-300))[:, None]
            u = z[:, 0] - np.einsum("fj,fj->f", z[:, 0], a)[:, None] * a
            un = np.sqrt(np.einsum("fj,fj->f", u, u))
            flat_u = ~(un > 1e-300)  # first corner on the normal line: any direction in the plane
            if flat_u.any():
                u[flat_u] = _cross3(a[flat_u], np.array([1.0, 1e-3, 0.0]))
                un[flat_u] = np.sqrt(np.einsum("fj,fj->f", u[flat_u], u[flat_u]))
            u /= np.maximum(un, 1e-300)[:, None]
            w = _cross3(a, u)
            zc = np.einsum("fkj,fj->fk", z, u) + 1j * np.einsum("fkj,fj->fk", z, w)
            turn = zc @ np.conj(corners)
            at = np.abs(turn)
            turn = np.where(at > 1e-300, turn / np.maximum(at, 1e-300), 1.0)
            e = z - zn
            edge = np.sqrt(np.einsum("fkj,fkj->fk", e, e)).mean(axis=1)
            t = (radius * edge * turn)[:, None] * corners[None, :]
            x = c[:, None, :] + t.real[..., None] * u[:, None, :] + t.imag[..., None] * w[:, None, :]
            rows.append(ring.ravel())
            xs.append(x.reshape(-1, 3))
        acc = np.zeros((self.n, 3))
        cnt = np.zeros(self.n)
        if rows:
            r, x = np.concatenate(rows), np.concatenate(xs)
            for j in range(3):
                acc[:, j] = np.bincount(r, weights=x[:, j], minlength=self.n)
            cnt = np.bincount(r, minlength=self.n).astype(np.float64)
        return flipped, acc, cnt

    def __call__(self, points, rings=(2, 4, 8, 16), sweeps: int = 60, step: float = 0.8, umbrella: float = 0.5):
        """``(points, folded nodes left)``: a relaxed copy of ``points`` (the input if nothing is folded).

        Rounds of at most ``sweeps`` sweeps, one per entry of ``rings`` (the region: the nodes of
        the flipped faces grown by that many rings), while folds are left. In the second half of
        every round after the first, each node's target is blended with its neighbours' mean
        (weight ``umbrella``): a face twisted across a thin part (an ear's rim) has no good plane
        of its own, and the umbrella step flattens it with its neighbourhood. Only the faces round
        the region are tested again after a sweep (the others did not move).
        """
        p0 = np.asarray(points, dtype=np.float64)
        folded = self.fold(p0)
        if not folded.any():
            return p0, 0
        x = p0.copy()
        nb = self.nb
        nb0, nb1, nb2 = (np.ascontiguousarray(nb[:, j]) for j in range(3))
        flipped = np.zeros(len(self.group_of), dtype=bool)
        bad = np.unique(self.corner_faces[folded])
        flipped[bad] = self._faces(x, bad, targets=False)[0]
        for round_, r in enumerate((rings,) if np.isscalar(rings) else rings):
            for k in range(int(sweeps)):
                # the region follows the folds (taken again every sweep)
                region = np.zeros(self.n, dtype=bool)
                region[self._face_nodes(np.flatnonzero(flipped))] = True
                for _ in range(int(r)):  # one ring: a node or one of its three neighbours (no axis reduce)
                    region = region | region[nb0] | region[nb1] | region[nb2]
                idx = np.flatnonzero(region)
                faces = np.unique(self.corner_faces[idx])
                _, acc, cnt = self._faces(x, faces)
                move = idx[cnt[idx] > 0] if self.fixed is None else idx[(cnt[idx] > 0) & ~self.fixed[idx]]
                target = acc[move] / cnt[move, None]
                if umbrella > 0 and round_ > 0 and 2 * k >= int(sweeps):
                    target = (1.0 - umbrella) * target + umbrella * x[nb[move]].mean(axis=1)
                x[move] += step * (target - x[move])
                # every face that moved is tested again (one may flip at the region's rim)
                flipped[faces] = self._faces(x, faces, targets=False)[0]
                if not flipped.any():
                    return x, 0
        return x, int(self.fold(x).sum())

    def _face_nodes(self, faces):
        g_of = self.group_of[faces]
        return np.concatenate(
            [ring_all[self.row_of[faces[g_of == g]]].ravel() for g, (ring_all, _, _) in enumerate(self.groups)]
        )


def relax_folds(mesh, points=None, **options):
    """:class:`FoldRelaxer` once: ``(points, folded nodes left)`` for ``points`` (default ``mesh.points``).

    ``options``: those of :meth:`FoldRelaxer.__call__` (``rings``, ``sweeps``, ``step``, ``umbrella``).
    """
    p = mesh.points if points is None else points
    return FoldRelaxer(mesh)(p, **options)


def mean_edge_length(points, neighbors) -> float:
    """Mean length of the simplex mesh's edges (each counted twice, which is harmless)."""
    p = np.asarray(points, dtype=np.float64)
    nb = np.asarray(neighbors)
    return float(np.linalg.norm(p[nb] - p[:, None, :], axis=2).mean())


def data_range_function(x, tail: float = 0.5):
    """The range function G of the data force.

    ``G = 1`` on ``[0, 1]``, ``(1 - (x - 1) / tail)^2`` on ``[1, 1 + tail]``,
    0 beyond: bounded range (outliers and far data do not pull) and C1 at the
    cut-off. (n,) float64 in, (n,) float64 out.
    """
    x = np.asarray(x, dtype=np.float64)
    t = np.clip((x - 1.0) / tail, 0.0, 1.0)
    return (1.0 - t) ** 2


# ----------------------------------------------------------------------------- force
#: The data force's weights as :class:`DataForce` takes them: ``name -> (default, least, most)``, the
#: closed range it checks (one source: the add-on's fit settings read their defaults and ranges here).
DATA_FORCE_PARAMS = {
    "beta": (0.3, 0.0, 1.0),
    "range_edges": (3.0, 1e-9, 1e9),
    "attraction": (0.0, 0.0, 1.0),
}


class DataForce:
    """External force pulling a simplex mesh onto data (SIMPLEX_MATH.md 4).

    ``F_ext = beta G(|Q - P| / D) ((Q - P).n) n`` at every node, ``Q`` its
    closest data point, plus optionally ``attraction`` times the mean of
    ``Q_j - P`` over the data points ``Q_j`` whose closest node ``P`` is.

    Parameters
    ----------
    target : PointCloudTarget or MeshTarget
    beta : float in [0, 1]
        Weight of the node-to-data force. Above 1 a step would overshoot.
    range_edges : float > 0
        ``D = range_edges`` times the mesh's mean edge length, re-measured at
        every closest-point update (the range follows the mesh's resolution).
        Data farther than ``1.5 D`` does not pull.
    attraction : float in [0, 1]
        Weight of the data-to-node force (0: off). Its range is ``D`` too.
    attraction_points : (m, 3) array-like, optional
        Data used for the attraction (default: the target's points; for a
        :class:`MeshTarget`, its vertices).
    requery : float
        Closest points are looked up again for the nodes that moved more than
        ``requery`` mean edge lengths since their last query (0: every step).
        A node provably out of range is not looked up until it may come in
        range: the distance is 1-Lipschitz, so ``|Q - P|`` stays above the
        last exact distance minus the distance moved since; while that bound
        exceeds ``(1 + tail) D`` the force is exactly 0 whatever ``Q`` is, and
        the lookup, when needed, is done at the position where it was due. The
        forces are the same as with every due lookup done; only
        :attr:`n_queries` is smaller.
        The attraction is refreshed every ``attraction_every`` calls.
    requery_fraction : float in [0, 1)
        Also keep a node's closest point while it has moved less than this
        fraction of its distance ``d`` to the data at its last lookup
        (0: off, the ``requery`` rule alone). Bounded error: if the node moved
        ``m <= c d`` since, its true closest distance ``d'`` is within
        ``[d - m, d + m]`` and the kept point is at most ``d + m`` away, so the
        distance used is too long by at most ``2 m <= 2c/(1 - c) d'``; the
        force's direction is the node's normal either way. Far nodes (a
        coarse stage's first steps) are then looked up every few steps
        instead of every step.
    attraction_weights : (m,) array-like of float, optional
        Weight of each attraction point (e.g. the counts of voxel means).
    attraction_cap : float >= 0
        Longest attraction displacement of a step, in mean edge lengths (0: no
        cap). The data-to-node pull is strongest at the front of a
        protrusion the mesh has not reached; uncapped it jerks those nodes
        ahead of their neighbours and folds the faces between them.
    attraction_every : int >= 1
    tail : float > 0
        Width of G's fall-off beyond 1.
    data_k : int >= 1
        Point clouds: ``Q`` in the normal term is the centroid of the node's
        ``data_k`` nearest data points (1: the closest point itself). The range
        ``G`` and the lookup bounds keep the distance to the closest point; only
        the pull along the normal, ``((Q - P).n)``, averages the ``data_k``
        points, which averages the scanner's noise where the data are denser
        than the mesh (a mean over a disc of radius ``rho`` lies ``rho^2 / 4R``
        inside a surface of radius ``R``).
    data_cap : float >= 0
        Longest step of the node-to-data term, in mean edge lengths (0: no
        cap). A mesh far from its data moves its nodes along their normals,
        which converge where the front is concave; a step much longer than
        the tangential force can even out bunches the nodes and folds faces.
    smooth_rings : int >= 0
        Smooth both terms over the mesh before they act: ``k`` passes of
        ``(x + mean of the three neighbours) / 2`` (0: off). The data pull
        differs from node to node where the closest points jump (two fronts
        meeting, thin parts, holes in the data); those differences, not the
        pull itself, fold the faces. Smoothed, the force moves neighbourhoods
        of about ``k`` rings together; the fit then resolves nothing finer
        than that, which suits the coarse stages.
    attraction_gap : float >= 0
        Only data points farther than this many mean edges from their closest
        node pull in the attraction (0: all within range). Data the mesh
        covers already needs no reverse term: the node-to-data term holds
        the mesh there, and what is left of the attraction reaches into the
        parts the mesh has not found (thin protrusions).
    lateral_edges : float >= 0
        The node-to-data term also falls off with the closest point's
        distance from the node's normal line: ``G(lateral / (lateral_edges l
        + |h|))``, ``l`` the mean edge and ``h`` the closest point's height
        along the normal (0: off): the pull keeps a cone of 45 degrees about
        the normal, widened by ``lateral_edges`` edges. On a mesh that lies on
        its data the closest point is nearly along the normal; one far to the
        side is the rim of a hole in the data seen from beyond it, and its
        pull drags the mesh up into the hole.
    normal_rings : int >= 0
        The normals the force acts along, smoothed over the mesh first
        (``normal_rings`` lazy-mean passes, renormalised; 0: each node's
        own). A node's normal comes from its three neighbours; on a refined
        or noisy mesh it tilts from node to node, and a strong pull along
        tilted normals moves nodes sideways, into one another.
    data_plane : bool
        Pull each node onto the plane of its ``data_k`` nearest data points,
        along that plane's normal (point-to-plane, as in ICP), instead of
        along the mesh normal. The data's plane is fitted to many points and
        turns slowly from node to node; the mesh normal of a refined or
        noisy mesh tilts, and a strong pull along tilted normals moves nodes
        sideways, into one another.
    attraction_rings : int >= 0, optional
        Passes of the ring smoothing for the attraction alone (default: ``smooth_rings``).
    data_weighting : {"mean", "gauss"}
        With ``data_k > 1``: the plain centroid of the ``data_k`` points, or
        their Gaussian-weighted mean (:meth:`PointCloudTarget.closest_and_mean`):
        more points average more noise, and the weights keep the far ones of
        a sparse neighbourhood from dragging the centroid off the surface.
    attraction_normal : bool
        Keep only the attraction's component along the node's normal. The
        tangential part of the data-to-node pull bunches nodes toward dense
        data and folds faces; the tangential spacing is the internal force's
        job.

    Attributes
    ----------
    n_queries : int
        Closest-point lookups made.
    seconds : dict
        Time spent, by part: ``"query"`` (closest points), ``"attraction"``
        (the data-to-node term), ``"total"`` (every call).

    Raises
    ------
    ParameterError
    """

    def __init__(
        self,
        target,
        beta: float = 0.3,
        range_edges: float = 3.0,
        attraction: float = 0.0,
        attraction_points=None,
        requery: float = 0.1,
        attraction_every: int = 5,
        tail: float = 0.5,
        requery_fraction: float = 0.0,
        attraction_weights=None,
        attraction_cap: float = 0.0,
        data_k: int = 1,
        attraction_normal: bool = False,
        data_cap: float = 0.0,
        smooth_rings: int = 0,
        attraction_gap: float = 0.0,
        lateral_edges: float = 0.0,
        normal_rings: int = 0,
        data_plane: bool = False,
        attraction_rings: int | None = None,
        data_weighting: str = "mean",
    ):
        self.target = target
        self.beta = _check_range("beta", beta, *DATA_FORCE_PARAMS["beta"][1:])
        self.range_edges = _check_range("range_edges", range_edges, *DATA_FORCE_PARAMS["range_edges"][1:])
        self.attraction = _check_range("attraction", attraction, *DATA_FORCE_PARAMS["attraction"][1:])
        self.requery = _check_range("requery", requery, 0.0, 1e9)
        self.attraction_every = _check_range("attraction_every", attraction_every, 1, 10**9, integer=True)
        self.tail = _check_range("tail", tail, 1e-9, 1e9)
        if attraction_points is None:
            attraction_points = target.points if hasattr(target, "points") else target.vertices
        self.attraction_points = _check_points(attraction_points, "attraction points")
        self.requery_fraction = _check_range("requery_fraction", requery_fraction, 0.0, 0.99)
        if attraction_weights is not None:
            w = np.asarray(attraction_weights, dtype=np.float64).ravel()
            if len(w) != len(self.attraction_points) or not (np.isfinite(w).all() and (w >= 0).all()):
                raise ParameterError(
                    f"attraction_weights must be {len(self.attraction_points)} finite values >= 0; got {len(w)}"
                )
            attraction_weights = w
        self.attraction_weights = attraction_weights
        self.attraction_cap = _check_range("attraction_cap", attraction_cap, 0.0, 1e9)
        self.data_k = _check_range("data_k", data_k, 1, 1024, integer=True)
        if self.data_k > 1 and not hasattr(target, "closest_and_mean"):
            raise ParameterError(f"data_k ({self.data_k}) averages point-cloud data; the target is a mesh surface")
        self.attraction_normal = bool(attraction_normal)
        self.data_cap = _check_range("data_cap", data_cap, 0.0, 1e9)
        self.smooth_rings = _check_range("smooth_rings", smooth_rings, 0, 1000, integer=True)
        self.attraction_gap = _check_range("attraction_gap", attraction_gap, 0.0, 1e9)
        self.lateral_edges = _check_range("lateral_edges", lateral_edges, 0.0, 1e9)
        self.normal_rings = _check_range("normal_rings", normal_rings, 0, 1000, integer=True)
        self.data_plane = bool(data_plane)
        if data_weighting not in ("mean", "gauss"):
            raise ParameterError(f"data_weighting must be 'mean' or 'gauss'; got {data_weighting!r}")
        self.data_weighting = data_weighting
        if attraction_rings is not None:
            attraction_rings = _check_range("attraction_rings", attraction_rings, 0, 1000, integer=True)
        self.attraction_rings = attraction_rings
        if self.data_plane and (self.data_k < 3 or not hasattr(target, "closest_and_plane")):
            raise ParameterError(
                f"data_plane fits a plane to the data_k nearest points of a point cloud: it needs data_k >= 3 "
                f"(got {self.data_k}) and a point-cloud target"
            )
        self._qn = None
        self._edge = 1.0
        self.seconds = {"query": 0.0, "attraction": 0.0, "total": 0.0}
        self.neighbors = None  # set by attach(); needed for the mean edge length
        self._nb0 = None
        self._nbT = None
        self._q = None
        self._at = None
        self._at_node = None
        self._calls = 0
        self.n_queries = 0
        self.n_attraction_lookups = 0

    def attach(self, solver: Solver) -> DataForce:
        """Register on a solver (appends to its ``extra_forces``) and return self."""
        self.neighbors = solver.neighbors
        self._nb0 = None
        self._nbT = None
        self._q = None
        self._at = None
        self._at_node = None
        solver.extra_forces.append(self)
        return self

    def carry_lookups(self, other, rows_other, rows_self, points) -> int:
        """Start from ``other``'s closest points for the nodes the two meshes share; the number carried.

        An adaptive stage's mesh is the previous one with T5 nodes added
        (old nodes keep their positions): with the same target and the same
        lookup (``data_k``, ``data_plane``), the old nodes' closest points,
        distances and the positions they were looked up at are ``other``'s,
        under the same re-query rules as if this force had made them; the
        nodes not carried are looked up at the first call. ``rows_other[i]``
        of ``other`` is ``rows_self[i]`` of this force; ``points`` this
        force's starting positions. Nothing is carried (0) when ``other`` has
        no lookups yet, or looks up other data or another way.
        """
        if (
            other is None
            or other._q is None
            or other.target is not self.target
            or (other.data_k, other.data_plane, other.data_weighting)
            != (self.data_k, self.data_plane, self.data_weighting)
            or self.requery <= 0
        ):
            return 0
        a = np.asarray(rows_other, dtype=np.intp)
        b = np.asarray(rows_self, dtype=np.intp)
        p = np.array(points, dtype=np.float64)
        n = len(p)
        self._qp = p
        self._q = np.zeros((n, 3))
        self._qm = np.zeros((n, 3))
        self._qd = np.full(n, -np.inf)  # a lower bound of the distance: looked up at the first call
        self._qd0 = np.zeros(n)
        self._qok = np.zeros(n, dtype=bool)
        self._qn = None if other._qn is None else np.zeros((n, 3))
        for name in ("_qp", "_q", "_qm", "_qd", "_qd0", "_qok") + (("_qn",) if self._qn is not None else ()):
            getattr(self, name)[b] = getattr(other, name)[a]
        return len(b)

    def mean_edge(self, points) -> float:
        """Mean length of the edges from every node to its first neighbour.

        Measured at every call (it sets ``D`` and the re-query distance), on
        the coordinate rows: the solver hands ``(3, n)`` buffers seen as
        ``(n, 3)``, so ``points.T`` is contiguous and three 1-D takes replace
        the row gather and ``np.linalg.norm`` (4x faster at 100k nodes).
        """
        nb0 = self._nb0
        if nb0 is None or len(nb0) != len(points):
            nb0 = self._nb0 = np.ascontiguousarray(self.neighbors[:, 0], dtype=np.intp)
        X = np.asarray(points, dtype=np.float64).T
        d = np.take(X, nb0, axis=1)
        d -= X
        return float(np.sqrt(np.einsum("ij,ij->j", d, d)).mean())

    def __call__(self, points, prev_points, normals):
        """(n, 3) float64 displacement for the current positions (see class doc)."""
        t_call = _perf()
        p = np.ascontiguousarray(points)
        n = len(p)
        edge = self.mean_edge(points) if self.neighbors is not None else 1.0
        D = self.range_edges * edge
        # closest points, refreshed where the node moved
        pending = None
        if self._q is None or len(self._q) != n or self.requery <= 0:
            t = _perf()
            self._qp = p.copy()
            self._qn = None
            self._q, self._qd, self._qm, nd = self._lookup(p)
            if nd is not None:
                self._qn[:] = nd
            self._qd0 = self._qd.copy()
            self._qok = np.ones(n, dtype=bool)
            self.n_queries += n
            self.seconds["query"] += _perf() - t
        else:
            step = p - self._qp
            m2 = np.einsum("ij,ij->i", step, step)
            allowed = self.requery * edge
            if self.requery_fraction > 0:  # bounded relative error (class doc)
                allowed = np.maximum(allowed, self.requery_fraction * self._qd0)
            moved = np.flatnonzero(m2 > allowed * allowed)
            if len(moved):
                # a lookup is due at p: postponed, with a lower bound of the distance there
                self._qd[moved] -= np.sqrt(m2[moved])
                self._qp[moved] = p[moved]
                self._qok[moved] = False
                m2[moved] = 0.0  # qp = p now
            pending = np.flatnonzero(~self._qok)
            if len(pending):
                sep = np.sqrt(m2[pending])
                low = self._qd[pending] - sep  # <= |Q - P| whatever Q the lookup gives
                reach = (1.0 + self.tail) * D
                need = low <= reach + 1e-9 * (reach + np.abs(self._qd[pending]) + sep)
                idx = pending[need]
                if len(idx):
                    t = _perf()
                    self._q[idx], self._qd[idx], self._qm[idx], nd = self._lookup(self._qp[idx])
                    if nd is not None:
                        self._qn[idx] = nd
                    self._qd0[idx] = self._qd[idx]
                    self._qok[idx] = True
                    self.n_queries += len(idx)
                    self.seconds["query"] += _perf() - t
                pending = pending[~need]
        diff = self._q - p
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        g = data_range_function(dist / D, self.tail)
        if pending is not None and len(pending):
            g[pending] = 0.0  # out of range (their Q is stale, the force is 0 either way)
        if self.data_plane:
            normals = self._qn  # onto the data's own plane, along its normal (point-to-plane)
        elif self.normal_rings:
            normals = self._smooth_normals(normals)
        # ((Q - P).n) n, weighted (SIMPLEX_MATH.md 4); Q the mean of the data_k nearest points
        along = diff if self.data_k == 1 else self._qm - p
        dn = np.einsum("ij,ij->i", along, normals)
        if self.lateral_edges > 0:
            # a closest point off to the side is the edge of the data seen from beyond it (a hole,
            # an undercut), not the surface in front of the node: it does not pull (the pairs an
            # ICP rejects at boundaries)
            hn = dn if self.data_k == 1 else np.einsum("ij,ij->i", diff, normals)
            lat = np.sqrt(np.maximum(dist * dist - hn * hn, 0.0))
            g = g * data_range_function(lat / (self.lateral_edges * edge + np.abs(hn)), self.tail)
        proj = dn * (self.beta * g)
        proj = self._smooth(proj)
        if self.data_cap > 0:
            cap = self.data_cap * edge
            np.clip(proj, -cap, cap, out=proj)
        force = normals * proj[:, None]
        if self.attraction > 0:
            if self._at is None or self._calls % self.attraction_every == 0:
                t = _perf()
                self._edge = edge
                self._at = self._attraction(p, D)
                rings = self.smooth_rings if self.attraction_rings is None else self.attraction_rings
                if self.attraction_normal:
                    self._at = normals * self._smooth(np.einsum("ij,ij->i", self._at, normals), rings)[:, None]
                elif rings:
                    self._at = np.ascontiguousarray(self._smooth(np.ascontiguousarray(self._at.T), rings).T)
                if self.attraction_cap > 0:
                    length = np.sqrt(np.einsum("ij,ij->i", self._at, self._at))
                    cap = self.attraction_cap * edge
                    over = length > cap
                    self._at[over] *= (cap / length[over])[:, None]
                self.seconds["attraction"] += _perf() - t
            force += self._at
        self._calls += 1
        self.seconds["total"] += _perf() - t_call
        return force

    def _smooth(self, values, passes=None):
        """``smooth_rings`` (or ``passes``) passes of ``(x + mean of the three neighbours) / 2``.

        ``values``: (n,) or coordinate rows (k, n); a new array of the same shape.
        """
        passes = self.smooth_rings if passes is None else passes
        if not passes or self.neighbors is None:
            return values
        n = values.shape[-1]
        if self._nbT is None or self._nbT.shape[1] != n:
            self._nbT = np.ascontiguousarray(np.asarray(self.neighbors, dtype=np.intp).T)
        a, b, c = self._nbT
        x = np.asarray(values, dtype=np.float64)
        rows = [x] if x.ndim == 1 else list(x)
        out = np.empty_like(x)
        for j, r in enumerate(rows):  # one coordinate row at a time: 1-D takes (a third faster than axis=1)
            for _ in range(passes):
                # the lazy mean (x + mean of the neighbours) / 2: eigenvalues in [0, 1]. The plain mean
                # over the node and its neighbours has -1/2 on the alternating mode of the (nearly
                # bipartite) three-regular graph, which turns the data pull around there and grows it.
                y = r.take(a)
                y += r.take(b)
                y += r.take(c)
                y += 3.0 * r
                y *= 1.0 / 6.0
                r = y
            if x.ndim == 1:
                return r
            out[j] = r
        return out

    def _smooth_normals(self, normals):
        """The normals after ``normal_rings`` lazy-mean passes, renormalised ((n, 3) -> new (n, 3))."""
        rows = self._smooth(np.ascontiguousarray(normals.T), self.normal_rings)  # (3, n): one gather a pass
        length = np.sqrt(np.einsum("ij,ij->j", rows, rows))
        bad = ~(length > 1e-12)
        length[bad] = 1.0
        rows /= length
        out = rows.T
        if bad.any():
            out[bad] = normals[bad]
        return out

    def _lookup(self, queries):
        """Closest data point, its distance, and the point the normal term pulls to (see ``data_k``)."""
        if self.data_plane:
            q, d, m, nd = self.target.closest_and_plane(queries, self.data_k)
            if self._qn is None or len(self._qn) != len(self._qp):
                self._qn = np.zeros_like(self._qp)
            return q, d, m, nd
        if self.data_k > 1:
            return (*self.target.closest_and_mean(queries, self.data_k, weighting=self.data_weighting), None)
        q, d = self.target.closest(queries)
        return q, d, q, None

    def _attraction(self, p, D):
        """Each data point pulls its closest node: mean of (Q_j - P) per node.

        With ``attraction_gap``, a point still within the gap of the node that
        was its closest at the last refresh is within the gap of the mesh
        (its closest node is at most that far), so it does not pull and is not
        looked up: only the others are. The same forces as looking every point
        up; after the mesh lands, most points are skipped.
        """
        A = self.attraction_points
        gap = self.attraction_gap * self._edge
        if self.attraction_gap > 0 and self._at_node is not None and len(self._at_node) == len(A):
            diff = A - p[self._at_node]
            look = np.flatnonzero(np.einsum("ij,ij->i", diff, diff) > gap * gap)
        else:
            look = np.arange(len(A))
            self._at_node = np.zeros(len(A), dtype=np.intp)
        d = np.zeros(len(A))  # within the gap where not looked up
        if len(look):
            d[look], self._at_node[look] = cKDTree(p, **_FAR_QUERY_TREE).query(A[look], workers=_workers(len(look)))
        self.n_attraction_lookups += len(look)
        node = self._at_node
        w = data_range_function(d / D, self.tail)
        if self.attraction_gap > 0:  # data the mesh covers already does not pull
            w[d <= gap] = 0.0
        if self.attraction_weights is not None:
            w = w * self.attraction_weights
        keep = w > 0
        node, w = node[keep], w[keep]
        diff = self.attraction_points[keep] - p[node]
        cnt = np.bincount(node, weights=w, minlength=len(p))
        out = np.zeros_like(p)
        for k in range(3):
            out[:, k] = np.bincount(node, weights=w * diff[:, k], minlength=len(p))
        with np.errstate(invalid="ignore", divide="ignore"):
            out /= np.maximum(cnt, 1e-300)[:, None]
        out[cnt == 0] = 0.0
        return self.attraction * out

    def distances(self, points) -> np.ndarray:
        """(n,) float64: distance of every node to its closest data point (fresh query)."""
        return self.target.closest(np.asarray(points, dtype=np.float64))[1]


# ----------------------------------------------------------------------------- loaders
def load_points(path) -> np.ndarray:
    """Points of a point cloud or mesh file (PLY, PCD-as-PLY, OBJ, OFF, ... via trimesh).

    Returns
    -------
    (m, 3) float64

    Raises
    ------
    MeshInputError
        Unreadable file, or no points in it.
    """
    import trimesh

    if Path(path).is_dir():
        raise MeshInputError(f"{path} is a directory, not a point file")
    if not Path(path).exists():
        raise MeshInputError(f"point file not found: {path}")
    try:
        geom = trimesh.load(str(path), process=False)
    except Exception as exc:  # trimesh raises many types
        raise MeshInputError(f"cannot read {path}: {' '.join(str(exc).split()) or type(exc).__name__}") from exc
    if isinstance(geom, trimesh.Scene):
        parts = [g.vertices for g in geom.geometry.values() if hasattr(g, "vertices")]
        verts = np.concatenate(parts) if parts else np.zeros((0, 3))
    else:
        verts = getattr(geom, "vertices", np.zeros((0, 3)))
    return _check_points(verts, f"points of {Path(path).name}")


def load_target_mesh(path):
    """Vertices and triangles of a mesh file, as stored (``process=False``).

    Returns
    -------
    vertices : (v, 3) float64
    triangles : (t, 3) int64

    Raises
    ------
    MeshInputError
    """

    try:
        v, faces = load_triangle_mesh(path)
    except MeshInputError as exc:
        if "holds no faces" in str(exc):
            raise MeshInputError(f"{path} has no triangles (0 faces); load it as a point cloud instead") from None
        raise
    return _check_points(v, f"vertices of {Path(path).name}"), faces


def load_range_scans(conf_path, names=None, return_parts: bool = False, missing: list | None = None):
    """Range images listed in a Stanford ``.conf`` file, aligned to one frame.

    Each line ``bmesh <file> tx ty tz qx qy qz qw`` places its scan by
    ``p_world = R(q)^T p + t`` with ``R = Rotation.from_quat([qx, qy, qz, qw])``
    (the conjugate rotation: checked on the bunny scans, where the plain
    ``R p + t`` does not line up). A listed file that is missing is an
    error (naming it) unless ``missing`` is given (the published ``bun.conf``
    lists ten scans of which six are distributed); a name in ``names`` that
    the file does not list, or that is missing, is always an error.

    Parameters
    ----------
    conf_path : path
    names : iterable of str, optional
        Only these files (default: every listed file present).
    return_parts : bool
        Also return the list of per-scan arrays.
    missing : list, optional
        Skip listed files that are not there, appending their names here (the
        caller reports them).

    Returns
    -------
    points : (m, 3) float64
    parts : list of (m_i, 3) float64, only with ``return_parts``

    Raises
    ------
    MeshInputError
        Unreadable or binary conf, a malformed line (naming it), a zero
        quaternion, a missing scan, an unknown name, or no scan listed.
    """

    conf_path = Path(conf_path)
    if conf_path.is_dir():
        raise MeshInputError(f"{conf_path} is a directory, not a .conf file")
    try:
        data = conf_path.read_bytes()
    except OSError as exc:
        raise MeshInputError(f"cannot read {conf_path}: {exc.strerror or exc}") from None
    if b"\0" in data[:65536]:
        raise MeshInputError(f"cannot read {conf_path}: it is a binary file, not a .conf alignment file")
    try:
        lines = data.decode("utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise MeshInputError(f"cannot read {conf_path}: not text (byte {exc.start} is not UTF-8)") from None
    wanted = None if names is None else list(dict.fromkeys(names))
    entries = []
    for ln, line in enumerate(lines, 1):
        f = line.split()
        if not f or f[0] != "bmesh":
            continue
        if len(f) != 9:
            raise MeshInputError(
                f"{conf_path.name} line {ln}: expected 'bmesh file tx ty tz qx qy qz qw', got {line!r}"
            )
        try:
            t = np.array(f[2:5], dtype=np.float64)
            q = np.array(f[5:9], dtype=np.float64)
        except ValueError:
            raise MeshInputError(
                f"{conf_path.name} line {ln}: the translation and quaternion must be numbers; got {' '.join(f[2:])!r}"
            ) from None
        if not (np.isfinite(t).all() and np.isfinite(q).all()):
            raise MeshInputError(f"{conf_path.name} line {ln}: a value is not finite ({' '.join(f[2:])})")
        nq = float(np.linalg.norm(q))
        if nq < 1e-12:
            raise MeshInputError(
                f"{conf_path.name} line {ln}: the quaternion ({' '.join(f[5:9])}) is zero: it is no rotation"
            )
        entries.append((ln, f[1], t, q / nq))
    listed = [e[1] for e in entries]
    if wanted is not None:
        unknown = [n for n in wanted if n not in listed]
        if unknown:
            raise MeshInputError(
                f"--names: {len(unknown)} name{'s' if len(unknown) > 1 else ''} not in "
                f"{conf_path.name}: {', '.join(unknown)} (it lists: {', '.join(listed) or 'none'})"
            )
        entries = [e for e in entries if e[1] in wanted]
    gone = [(ln, name) for ln, name, _, _ in entries if not (conf_path.parent / name).is_file()]
    if gone and (missing is None or wanted is not None or len(gone) == len(entries)):
        missing = gone
        raise MeshInputError(
            f"{len(missing)} of the {len(entries)} scans in {conf_path.name} are missing (first: {missing[0][1]}, "
            f"line {missing[0][0]}, looked for in {conf_path.parent})"
            + ("" if wanted is not None else "; pass --names to fit the others")
        )
    if gone:
        missing.extend(name for _, name in gone)
        entries = [e for e in entries if (conf_path.parent / e[1]).is_file()]
    parts = []
    for _ln, name, t, q in entries:
        rot = Rotation.from_quat(q).as_matrix()
        p = load_points(conf_path.parent / name)
        parts.append(p @ rot + t)  # row form of R^T p + t
    if not parts:
        raise MeshInputError(f"no range scans listed in {conf_path} (no 'bmesh' lines)")
    pts = np.concatenate(parts)
    return (pts, parts) if return_parts else pts


# ----------------------------------------------------------------------------- initial shapes
def _icosphere(subdivisions):
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=int(subdivisions))
    return np.asarray(ico.vertices, dtype=np.float64), np.asarray(ico.faces, dtype=np.int64)


def initial_mesh(points=None, subdivisions: int = 3, shape: str = "pca", scale: float = 1.1, center=None, radius=None):
    """A closed sphere-like simplex mesh to start a fit from.

    The dual of ``trimesh.creation.icosphere(subdivisions)`` (``20 * 4^s``
    nodes), its vertices on the unit sphere, mapped to:

    - ``"sphere"``: centre and radius given, or the data's centroid and
      ``scale`` times its largest distance from it;
    - ``"box"``: the ellipsoid through the corners of the data's axis-aligned
      box (semi-axes: half-extents times ``sqrt(3)``), times ``scale``;
    - ``"pca"``: the ellipsoid on the data's principal axes, centred on the
      middle of the extents, semi-axes ``scale`` times the extents along each
      axis, enlarged until it contains every data point.

    Parameters
    ----------
    points : (m, 3) array-like, optional
        The data (needed unless ``shape="sphere"`` with centre and radius).
    subdivisions : int in [0, 9]
    shape : {"sphere", "box", "pca"}
    scale : float > 0
    center : (3,) array-like, optional
    radius : float, optional

    Returns
    -------
    SimplexMesh
        Nodes at the centroids of the mapped icosphere triangles.

    Raises
    ------
    ParameterError
    MeshInputError
        Data a shape cannot be put around: fewer than 4 points, coincident,
        on a line or in a plane (box, pca); coincident points (sphere).
    """

    s = _check_range("subdivisions", subdivisions, 0, 9, integer=True)
    scale = _check_range("scale", scale, 1e-9, 1e9)
    v, f = _icosphere(s)
    if shape == "sphere":
        if points is not None:
            p = _check_points(points, "data points")
            c = p.mean(axis=0) if center is None else np.asarray(center, dtype=np.float64)
            r = scale * np.linalg.norm(p - c, axis=1).max() if radius is None else float(radius)
            if not (np.isfinite(r) and r > 0):
                raise MeshInputError(
                    f"data points: a sphere around {len(p)} coincident point"
                    f"{'s' if len(p) != 1 else ''} has no size (radius {r:g})"
                )
        else:
            if center is None or radius is None:
                raise ParameterError("shape 'sphere' needs data points, or both center and radius")
            c, r = np.asarray(center, dtype=np.float64), float(radius)
        verts = c + r * v
    elif shape in ("box", "pca"):
        if points is None:
            raise ParameterError(f"shape {shape!r} needs data points")
        # an ellipsoid on one or two points, or on flat data, has no thickness (and the PCA no axes)
        p = check_fit_points(points, "data points")
        if shape == "box":
            lo, hi = p.min(axis=0), p.max(axis=0)
            c = 0.5 * (lo + hi)
            verts = c + v * (0.5 * (hi - lo) * np.sqrt(3.0) * scale)
        else:
            c = p.mean(axis=0)
            _, _, axes = np.linalg.svd(p - c, full_matrices=False)
            if np.linalg.det(axes) < 0:
                axes[2] *= -1.0  # a rotation keeps the icosphere's outward orientation
            loc = (p - c) @ axes.T
            c = c + 0.5 * (loc.max(axis=0) + loc.min(axis=0)) @ axes  # centre of the extents
            loc = (p - c) @ axes.T
            semi = np.maximum(np.abs(loc).max(axis=0), 1e-12) * scale
            # enlarge until every data point is inside (ellipsoid norm <= 1)
            worst = np.sqrt(((loc / semi) ** 2).sum(axis=1)).max()
            semi = semi * max(1.0, worst)
            verts = c + (v * semi) @ axes
    else:
        raise ParameterError(f"unknown initial shape {shape!r}; choose sphere, box or pca")
    return from_triangles(verts, f)


def transfer_to_finer(coarse_mesh, coarse_subdivisions: int, fine_subdivisions: int, centers: str = "inverse"):
    """Initialise a finer icosphere dual from a fitted coarse one.

    The fitted coarse simplex mesh is turned back into its triangle mesh
    (:func:`~.convert.to_triangulation`; with ``centers="inverse"`` the exact
    inverse of the dual, so its vertices are the coarse icosphere's). The
    exact inverse undoes the dual's averaging, so it also amplifies what is
    rough at the node scale: on the bunny's 5,120-node fit the 20,480-node
    start had 4,378 folded nodes (:func:`fold_count`) with it, 232 with
    ``"centroid"`` (each vertex at the mean of its face's nodes: smooth, a
    little inside a convex surface). Every vertex of the finer icosphere
    is located on the coarse unit icosphere by closest-point projection
    (triangle and barycentric coordinates) and mapped to the same barycentric
    point of the fitted coarse triangles; the finer dual is built on those
    vertices. The map follows the sphere's parametrisation, so it does not
    fold where the fit is not convex (ears).

    Parameters
    ----------
    coarse_mesh : SimplexMesh
        A fit started from ``initial_mesh(..., subdivisions=coarse_subdivisions)``.
    coarse_subdivisions, fine_subdivisions : int, fine > coarse
    centers : {"inverse", "centroid", "sphere"}
        The coarse triangle mesh's vertices (:func:`~.convert.face_centers`).

    Returns
    -------
    SimplexMesh

    Raises
    ------
    ParameterError
        The coarse mesh does not have ``20 * 4^coarse_subdivisions`` nodes, or
        fine <= coarse, or an unknown ``centers``.
    """

    cs = _check_range("coarse_subdivisions", coarse_subdivisions, 0, 9, integer=True)
    fs = _check_range("fine_subdivisions", fine_subdivisions, 0, 9, integer=True)
    if fs <= cs:
        raise ParameterError(f"fine_subdivisions ({fs}) must exceed coarse_subdivisions ({cs})")
    if coarse_mesh.n_nodes != 20 * 4**cs:
        raise ParameterError(
            f"coarse mesh has {coarse_mesh.n_nodes} nodes; an icosphere dual of subdivision {cs} has {20 * 4**cs}"
        )
    cv, cf = _icosphere(cs)
    if centers not in TRANSFER_CENTERS:
        raise ParameterError(f"unknown transfer centers {centers!r}; choose {', '.join(TRANSFER_CENTERS)}")
    fitted_v, fitted_t = to_triangulation(coarse_mesh, centers=centers)
    if not np.array_equal(np.asarray(fitted_t), cf):
        raise ParameterError("coarse mesh is not the dual of an icosphere (its triangulation differs)")
    fv, ff = _icosphere(fs)
    _, _, tri, bary = MeshTarget(cv, cf).closest(fv, return_triangles=True)
    corners = fitted_v[cf[tri]]  # (k, 3, 3)
    verts = np.einsum("ij,ijk->ik", bary, corners)
    return from_triangles(verts, ff, check_orientation=False)


TRANSFER_CENTERS = ("inverse", "centroid", "sphere")


# ----------------------------------------------------------------------------- driver
@dataclass(frozen=True)
class FitStage:
    """One resolution of a coarse-to-fine fit.

    Attributes
    ----------
    subdivisions : int
        Icosphere subdivision (``20 * 4^s`` nodes). An adaptive stage
        (``adapt_nodes > 0``) keeps the previous stage's subdivision (its
        mesh is the previous one, refined); only adaptive stages may follow it.
    steps : int
    beta, range_edges, attraction, requery_fraction, attraction_cap : float
        See :class:`DataForce`.
    params : SolverParams
    attraction_sample : int >= 0
        At most about this many data points per node pull in the attraction:
        every ``k``-th data point, ``k = ceil(m / (attraction_sample * nodes))``
        (0: every point). The attraction is a mean over the points closest
        to each node; where the data are much denser than the mesh (a coarse
        stage) a strided subset gives nearly the same mean at a fraction of
        the cost (one cKDTree query per data point every ``attraction_every``
        steps). Ignored where ``data_sample`` thins the data already.
    data_sample : int >= 0
        Fit this stage to the voxel means of the data, about ``data_sample``
        points per node (:meth:`PointCloudTarget.subsampled`, built once per
        size), for the closest points and the attraction (weighted by the
        points each mean stands for). 0: all the data. Point clouds only.
    adapt_nodes : int >= 0
        Before stepping, refine the previous stage's mesh by T5 (faces whose
        nodes have the highest criterion first) until it has about this many
        nodes; the criterion is the surface's turn per edge
        (:func:`~.transform.refinement_criterion`) plus the node's distance
        to the data along its normal in edge lengths. Recorded in
        :attr:`FitResult.transformation`.
    adapt_coarsen : float >= 0
        With ``adapt_nodes``: also remove (T6) faces all of whose nodes have a
        criterion below this (flat, and the data agree).
    adapt_points_per_node : float >= 0
        With ``adapt_nodes`` and a point cloud: the refinement stops at
        ``m / adapt_points_per_node`` nodes for ``m`` data points, if that is
        fewer (0: no cap): less time on a small cloud, at some accuracy
        (measured in :func:`adaptive_stages`); the stage reports the cap
        (``node_budget``, ``nodes_asked``; :func:`data_node_budget`).
    adapt_reverse : bool
        With ``adapt_nodes``: the criterion also counts the data the mesh
        misses (:func:`adaptation_criterion`'s ``reverse_points``, the stage's
        data): T5 goes where the mesh spans across a hollow it has not reached.
    transfer : {"inverse", "centroid", "sphere"}
        How this stage's start is made from the previous stage's fit
        (:func:`transfer_to_finer`'s ``centers``).
    data_k, attraction_normal, attraction_every, data_cap, smooth_rings, attraction_gap, requery, lateral_edges,
    normal_rings, data_plane, attraction_rings, data_weighting
        See :class:`DataForce`.
    flat_beyond : float >= 0
        Nodes farther than this many mean edges from the data at the stage's
        start get the flattening target ``phi* = 0`` (0: none). Where the
        data have a hole, the mesh spans it as a flat patch.
    relax_folds : bool
        At the stage's end, take the folded nodes out (:class:`FoldRelaxer`:
        the faces round them matched to regular polygons); the stage's last
        recorded state is the relaxed one.
    """

    subdivisions: int
    steps: int = 200
    beta: float = 0.3
    range_edges: float = 3.0
    attraction: float = 0.0
    params: SolverParams = field(
        default_factory=lambda: SolverParams(alpha_tangent=0.3, alpha_normal=0.2, gamma=0.3, rigidity=1)
    )
    attraction_sample: int = 0
    data_sample: int = 0
    requery_fraction: float = 0.0
    adapt_nodes: int = 0
    adapt_coarsen: float = 0.0
    attraction_cap: float = 0.0
    transfer: str = "inverse"
    data_k: int = 1
    attraction_normal: bool = False
    attraction_every: int = 5
    data_cap: float = 0.0
    smooth_rings: int = 0
    attraction_gap: float = 0.0
    requery: float = 0.1
    flat_beyond: float = 0.0
    lateral_edges: float = 0.0
    normal_rings: int = 0
    data_plane: bool = False
    attraction_rings: int | None = None
    adapt_reverse: bool = False
    data_weighting: str = "mean"
    relax_folds: bool = False
    adapt_points_per_node: float = 0.0


@dataclass
class FitResult:
    """Outcome of :func:`fit`.

    Attributes
    ----------
    mesh : SimplexMesh
        The fitted mesh (the last stage's resolution).
    stages : list of dict
        Per stage: subdivisions, nodes, steps, seconds, mean and max
        node-to-data distance, queries, and the time by part: ``transfer_seconds``
        (moving to the stage's resolution), ``refine_seconds`` (T5/T6 of an
        adaptive stage), ``data_seconds`` (closest points), ``attraction_seconds``,
        ``force_seconds`` (the whole data force), ``solver_seconds`` (the steps
        without the data force), ``refined``/``coarsened`` (T5/T6 counts), ``flattened`` (nodes given
        ``phi* = 0`` by ``FitStage.flat_beyond``), ``carried_lookups`` (an adaptive stage's old
        nodes whose closest points came from the stage before, :meth:`DataForce.carry_lookups`),
        ``relax_seconds`` and ``folds_left`` (:attr:`FitStage.relax_folds`; ``folds_left`` None when off),
        ``nodes_asked`` and ``node_budget`` (an adaptive stage's ``adapt_nodes`` and the target it
        refined to, fewer where the data cannot support more, :attr:`FitStage.adapt_points_per_node`;
        0 for an icosphere stage).
    seconds : float
    states : list of (int, int, (n_s, 3) float64)
        ``(stage_index, step, points)`` recorded with ``record_every``; the
        node count is that of the stage's resolution.
    transformation : Transformation
        The T5/T6 steps of the adaptive stages, in the ids of the editor that
        made them: replayed on the last icosphere stage's mesh
        (``Transformation.apply``) it gives the final mesh's structure.
    adapt_maps : dict of int to RefinementMap
        For each adaptive stage, the map from the previous stage's node
        positions to its own (``map @ points``: new nodes on the curved
        surface through their edges, removed nodes dropped; ``map.linear``
        the chord-midpoint matrix): how the stage's start was made from the
        previous fit, and how a recorded state is carried through the
        refinement (:func:`~.fit_evolution.lift_fit_states`).
    stage_meshes : dict of int to SimplexMesh
        Every adaptive stage's mesh as refined, before its steps (its states' structure).
    """

    mesh: object
    stages: list
    seconds: float
    states: list = field(default_factory=list)
    transformation: object = None
    adapt_maps: dict = field(default_factory=dict)
    stage_meshes: dict = field(default_factory=dict)


def default_stages():
    """Stages that fit the Stanford bunny (3 -> 5 subdivisions, ears included).

    A coarse, strongly attracted stage pulls the enclosing ellipsoid into the
    ears; finer stages with a shorter range and weaker attraction fit the detail.
    """
    rigid = SolverParams(alpha_tangent=0.3, alpha_normal=0.3, gamma=0.3, rigidity=2)
    soft = SolverParams(alpha_tangent=0.3, alpha_normal=0.15, gamma=0.3, rigidity=1)
    return [
        # ~64 attracting points per node: the bunny's 218k points are 170 per coarse node;
        # every 3rd point kept the accuracy (bench_fit_bunny) at a third of the stage's cost
        FitStage(3, steps=400, beta=0.3, range_edges=30.0, attraction=0.5, params=rigid, attraction_sample=64),
        FitStage(4, steps=200, beta=0.4, range_edges=6.0, attraction=0.3, params=soft),
        FitStage(5, steps=150, beta=0.5, range_edges=3.0, attraction=0.2, params=soft),
    ]


def smooth_stages():
    """Stages for a fit whose evolution is watched (baked to shape keys, shown live).

    The same resolutions as :func:`default_stages` with gentler attraction and
    a stiffer normal term in the coarse stages: the intermediate shapes stay
    smooth (median turn per edge 0.31 and 0.24 rad in stages 1 and 2, against
    0.55 and 0.47 with the defaults) while the fit still reaches the ears.
    Measured on the six bunny scans: mean distance to the Stanford
    reconstruction 0.194 % of the diagonal, 95th percentile 0.465 % (defaults:
    0.138 % and 0.377 %).
    """
    firm = SolverParams(alpha_tangent=0.3, alpha_normal=0.4, gamma=0.3, rigidity=3)
    mid = SolverParams(alpha_tangent=0.3, alpha_normal=0.3, gamma=0.3, rigidity=2)
    soft = SolverParams(alpha_tangent=0.3, alpha_normal=0.15, gamma=0.3, rigidity=1)
    return [
        FitStage(3, steps=400, beta=0.3, range_edges=30.0, attraction=0.25, params=firm, attraction_sample=64),
        FitStage(4, steps=200, beta=0.4, range_edges=6.0, attraction=0.2, params=mid),
        FitStage(5, steps=150, beta=0.5, range_edges=3.0, attraction=0.2, params=soft),
    ]


def data_node_budget(target, asked: int, points_per_node: float) -> int:
    """The nodes an adaptive stage may refine to: ``asked``, or fewer where the data cannot support them.

    ``min(asked, floor(m / points_per_node))`` for a point cloud of ``m`` points; ``asked`` for a
    target surface (it has every point) or ``points_per_node <= 0``.
    """
    asked = int(asked)
    if points_per_node <= 0 or not isinstance(target, PointCloudTarget):
        return asked
    return min(asked, int(len(target.points) // points_per_node))


def adaptive_stages():
    """Stages for the closest fit in the fewest nodes: icosphere 3 -> 5, then T5 where the fit asks.

    Measured on the six bunny scans (``benchmarks/bench_fit_bunny.py``, the
    README's table). Three icosphere stages (1,280, 5,120, 20,480 nodes) fit
    voxel means of the data, about 4 per node, and keep every state smooth:

    - the data pull is capped at 0.1 edge a step (``data_cap``), so the
      tangential force keeps the nodes spread while the mesh lands;
    - both terms are smoothed over 8, 4 and 2 rings (``smooth_rings``): the
      closest points jump where fronts meet and at holes in the data, and
      the differences between neighbours' pulls, not the pull, fold faces;
    - the reverse (data-to-node) term comes only from data more than an edge
      from the mesh (``attraction_gap``): what reaches into the ears, with
      no tangential drag where the mesh covers the data already;
    - closest points far off a node's normal line do not pull
      (``lateral_edges``): at the rim of a hole they drag the mesh into it;
    - each stage starts from the previous one's fit through its face
      centroids (``transfer="centroid"``; the exact inverse amplifies
      node-scale roughness).

    From 20,480 nodes the mesh is refined twice, to 35,000 and 49,800 nodes
    (T5 where the surface turns, the data are far along the normal, or the
    mesh misses data, ``adapt_reverse``; the new nodes on the curved surface,
    :class:`RefinementMap`; recorded in :attr:`FitResult.transformation`),
    each followed by a short relaxation on all the data and ending with its
    folded nodes relaxed out (``relax_folds``): each node pulled to the
    Gaussian-weighted mean of its 16 nearest scan points (``data_k``,
    ``data_weighting``: the scanner's noise averaged) along its normal smoothed over 4 rings (``normal_rings``) and
    capped at 0.2 edge a step, under a weak normal smoothing (``alpha_normal``
    0.06) and a weak attraction from every k-th point (about 2 a node) more
    than an edge from the mesh (``attraction_gap``, as in the coarse stages),
    smoothed over 2 rings (``attraction_rings``).

    The refinement is not capped by the data's size (``adapt_points_per_node``
    0): on clouds sampled from a known surface (12,000 points on spot and
    blub, ``benchmarks/bench_fit_clouds.py --sampled-points``) the 49,800
    nodes fit the surface closer than 20,480 (a cap of 4 points a node),
    with 0.02 % noise (mean / p95 7-9 % / 6-8 % lower) and with 0.2 %
    (2-5 % / 2-6 % lower), in about twice the time. ``fit --points-per-node``
    trades that accuracy for the time.
    """
    rigid = SolverParams(alpha_tangent=0.3, alpha_normal=0.5, gamma=0.3, rigidity=4)
    mid = SolverParams(alpha_tangent=0.3, alpha_normal=0.3, gamma=0.3, rigidity=2)
    soft = SolverParams(alpha_tangent=0.3, alpha_normal=0.15, gamma=0.3, rigidity=1)
    close = SolverParams(alpha_tangent=0.3, alpha_normal=0.06, gamma=0.3, rigidity=1)
    smooth = dict(
        data_cap=0.1, attraction_cap=0.1, attraction_gap=1.0, requery=0.25, requery_fraction=0.25, data_sample=4
    )
    # a centroid of 8 points moves little when its node does: looked up again after half an edge
    # (0.25: twice the lookups, the same fit)
    fine = dict(
        beta=0.5,
        range_edges=3.0,
        attraction=0.1,
        attraction_sample=2,
        # the Gaussian-weighted mean of 16 points (the 8th nearest's distance the width), not the plain
        # centroid of 8: 0.0267 % / 0.0749 % (5.13 % of the vertices over 0.074 %) against 0.0268 % /
        # 0.0760 % (5.22 %) in the same run
        data_k=16,
        data_weighting="gauss",
        normal_rings=4,
        attraction_rings=2,  # the pull of a few points moves a neighbourhood (folds 960 at most, 1,214 without)
        lateral_edges=1.0,
        requery=0.5,
        requery_fraction=0.25,
        # with a 0.2-edge cap and alpha_normal 0.06 (against none and 0.03): 0.0291 % / 0.0771 % and at
        # most 766 folded nodes, where 0.0288 % / 0.0782 % and 960
        data_cap=0.2,
        params=close,
        # the reverse term from the data the mesh has not reached only, and T5 where it misses data:
        # 0.0270 % / 0.0764 % and at most 777 folded nodes per baked state, where (both off, the same run)
        # 0.0294 % / 0.0780 % and 871
        attraction_gap=1.0,
        adapt_reverse=True,
    )
    return [
        FitStage(3, steps=200, beta=0.3, range_edges=30.0, attraction=0.5, smooth_rings=8, params=rigid, **smooth),
        FitStage(
            4,
            steps=100,
            beta=0.4,
            range_edges=6.0,
            attraction=0.3,
            smooth_rings=4,
            params=mid,
            transfer="centroid",
            lateral_edges=1.0,
            attraction_every=10,
            **smooth,
        ),
        FitStage(
            5,
            steps=60,
            beta=0.5,
            range_edges=3.0,
            attraction=0.2,
            smooth_rings=2,
            params=soft,
            transfer="centroid",
            lateral_edges=1.0,
            attraction_every=10,
            **{**smooth, "data_sample": 2},
        ),
        # short relaxations: 60/30/50 steps in the last three stages fitted closer (0.0286 % / 0.0786 %)
        # than 80/40/60 (0.0306 % / 0.0807 %), in less time
        # each refinement ends with its folds relaxed out (FoldRelaxer): the second starts from a mesh
        # without them, and ends closer (with the weighted mean and 49,800 nodes: 0.0261 % / 0.0730 %,
        # 4.88 % of the vertices over 0.074 %, against 5.09 % without the first relaxation). A knife
        # edge, not a margin: 49,600 / 49,700 / 49,900 nodes gave 0.0742 / 0.0728 / 0.0743 % (p95)
        FitStage(5, steps=30, adapt_nodes=35000, relax_folds=True, **fine),
        # a stronger last attraction reaches the underside of the base (0.0306 % / 0.0807 % where 0.1 gave
        # 0.0326 % / 0.0817 %; 0.15 in both refinements folded 1,354 nodes, 0.2 folded 2,927)
        FitStage(5, steps=50, adapt_nodes=49800, attraction_every=10, relax_folds=True, **{**fine, "attraction": 0.15}),
    ]


def fit(
    data,
    stages=None,
    *,
    initial: str = "pca",
    scale: float = 1.1,
    callback: Callable | None = None,
    mesh=None,
    record_every: int = 0,
):
    """Fit a sphere-like simplex mesh to data, coarse to fine.

    Parameters
    ----------
    data : (m, 3) array-like of float, PointCloudTarget or MeshTarget
        Points (a cloud, or aligned range scans) or a target surface.
    stages : list of FitStage, optional
        Resolutions and forces, coarse first (default :func:`default_stages`).
        Subdivisions must increase, except that adaptive stages keep the one
        before them (and come last).
    initial : {"pca", "box", "sphere"}
        Initial shape (see :func:`initial_mesh`), unless ``mesh`` is given.
    scale : float
    callback : callable ``f(stage_index, step, n_steps, info) -> bool | None``, optional
        Progress, called every 10 steps and at each stage's end; True stops.
    mesh : SimplexMesh, optional
        Start from this mesh instead (then only one stage is allowed, or the
        first stage's subdivisions must match it for coarse-to-fine).
    record_every : int
        If positive, keep the node positions every ``record_every`` steps of
        every stage (and each stage's start and end) in ``FitResult.states``
        as ``(stage_index, step, points)``, e.g. to bake the fit's evolution.

    Returns
    -------
    FitResult

    Raises
    ------
    ParameterError
        Bad stages.
    MeshInputError
        Bad data.
    """

    t0 = time.perf_counter()
    if isinstance(data, (PointCloudTarget, MeshTarget)):
        target = data
        pts = target.points if isinstance(target, PointCloudTarget) else target.vertices
    else:
        target = PointCloudTarget(data)
        pts = target.points
    stages = default_stages() if stages is None else list(stages)
    if not stages:
        raise ParameterError("fit needs at least one stage")
    subs = [st.subdivisions for st in stages]
    adaptive = [st.adapt_nodes > 0 for st in stages]
    for i in range(1, len(stages)):
        if adaptive[i]:
            if subs[i] != subs[i - 1]:
                raise ParameterError(
                    f"stage {i} is adaptive (adapt_nodes {stages[i].adapt_nodes}): it refines the "
                    f"previous mesh, so its subdivisions must be the previous stage's "
                    f"({subs[i - 1]}); got {subs[i]}"
                )
        elif adaptive[i - 1]:
            raise ParameterError(
                f"stage {i} follows an adaptive stage: an adapted mesh has no finer icosphere; "
                "put the adaptive stages last"
            )
        elif subs[i] <= subs[i - 1]:
            raise ParameterError(f"stage subdivisions must increase; got {subs}")
    for i, st in enumerate(stages):
        if st.transfer not in TRANSFER_CENTERS:
            raise ParameterError(f"stage {i}: unknown transfer {st.transfer!r}; choose {', '.join(TRANSFER_CENTERS)}")
    if adaptive[0] and mesh is None:
        raise ParameterError("the first stage cannot be adaptive without a starting mesh (it refines a fit)")
    if any(st.data_sample > 0 for st in stages) and not isinstance(target, PointCloudTarget):
        raise ParameterError("data_sample thins point clouds; the target is a mesh surface")
    current = mesh if mesh is not None else initial_mesh(pts, stages[0].subdivisions, initial, scale)
    if record_every < 0:
        raise ParameterError(f"record_every must be >= 0; got {record_every}")
    if record_every > 0:  # the recorded states, and the lifted ones a bake makes of them (finest size)
        n_fine = 20 * 4 ** int(stages[-1].subdivisions) if mesh is None else current.n_nodes
        n_fine = max(n_fine, current.n_nodes, max(st.adapt_nodes for st in stages))
        n_states = sum(st.steps // record_every + 2 for st in stages)
        check_allocation(
            2.0 * n_states * 2 * n_fine * 24,
            f"recording {n_states:,} states of up to {n_fine:,} nodes",
            "record fewer states (a larger record_every / --bake-every)",
        )
    report = []
    states = []
    transformation = Transformation()
    adapt_maps = {}
    stage_meshes = {}
    id_map = None
    force = None
    carry = None  # (rows before, rows after) of the nodes an adaptive stage keeps
    stop = False
    for si, st in enumerate(stages):
        ts = time.perf_counter()
        t_transfer = t_refine = 0.0
        n_refined = n_coarsened = 0
        budget = data_node_budget(target, st.adapt_nodes, st.adapt_points_per_node) if adaptive[si] else 0
        if si > 0 and not adaptive[si]:
            current = transfer_to_finer(current, stages[si - 1].subdivisions, st.subdivisions, st.transfer)
            t_transfer = time.perf_counter() - ts
        elif adaptive[si]:
            tr = time.perf_counter()
            stage_target = target
            if st.data_sample > 0:  # the criterion's data: the stage's, at the size the budget asks
                stage_target = target.subsampled(st.data_sample * max(current.n_nodes, budget))
            ed = MeshEditor(current) if id_map is None else MeshEditor.from_id_map(current, id_map)
            ids_before = np.arange(current.n_nodes) if id_map is None else np.asarray(id_map.node_ids)
            before_points, before_neighbors = current.points.copy(), current.neighbors.copy()
            crit = adaptation_criterion(
                current.points,
                current.neighbors,
                stage_target,
                reverse_points=_strided(stage_target.points, 4 * current.n_nodes)
                if st.adapt_reverse and hasattr(stage_target, "points")
                else None,
            )
            by_id = np.zeros(ed.n_node_ids)
            by_id[ids_before] = crit
            n_t5 = max(0, (budget - current.n_nodes) // 2)

            step_tr = Transformation()
            if n_t5:
                step_tr = _refine_highest(ed, by_id, float(np.percentile(crit, 25)), n_t5)
            if st.adapt_coarsen > 0:
                by_id = np.full(ed.n_node_ids, np.inf)  # nodes made by the refinement stay
                by_id[ids_before] = crit
                step_tr = step_tr + _coarsen_flat(ed, by_id, st.adapt_coarsen)
            n_refined = int(sum(1 for op in step_tr if op.group == "T5"))
            n_coarsened = int(sum(1 for op in step_tr if op.group == "T6"))
            current, id_map = ed.to_mesh()
            row_of = np.full(ed.n_node_ids, -1, dtype=np.intp)
            row_of[np.asarray(id_map.node_ids)] = np.arange(current.n_nodes)
            kept = row_of[ids_before]
            carry = (np.flatnonzero(kept >= 0), kept[kept >= 0])
            adapt_maps[si] = RefinementMap(step_tr, ids_before, np.asarray(id_map.node_ids), before_neighbors)
            current.points[:] = adapt_maps[si] @ before_points  # the T5 nodes on the curved surface
            stage_meshes[si] = current.copy()
            transformation = transformation + step_tr
            t_refine = time.perf_counter() - tr
        stage_target = target
        if st.data_sample > 0:
            stage_target = target.subsampled(st.data_sample * current.n_nodes)
        solver = Solver(current, st.params)
        previous_force, force = force, None
        n_flat = 0
        if st.flat_beyond > 0:
            # where the data have a hole (the bunny's base, between the ears) nothing holds the
            # mesh: flatten it there (phi* = 0), a flat patch across the hole, as the scans'
            # neighbours would close it, instead of a bulge curvature continuity carries over it
            far = stage_target.closest(current.points)[1] > st.flat_beyond * mean_edge_length(
                current.points, current.neighbors
            )
            n_flat = int(far.sum())
            if n_flat:
                solver.set_phi_target("flat", np.flatnonzero(far))
        apts, aw = None, None
        if st.data_sample > 0 and stage_target is not target:
            apts, aw = stage_target.points, getattr(stage_target, "weights", None)
        elif st.attraction > 0 and st.attraction_sample > 0:
            k = int(np.ceil(len(pts) / (st.attraction_sample * current.n_nodes)))
            apts = pts[::k] if k > 1 else None
        force = DataForce(
            stage_target,
            beta=st.beta,
            range_edges=st.range_edges,
            attraction=st.attraction,
            attraction_points=apts,
            attraction_weights=aw,
            requery_fraction=st.requery_fraction,
            attraction_cap=st.attraction_cap,
            data_k=st.data_k,
            attraction_normal=st.attraction_normal,
            attraction_every=st.attraction_every,
            data_cap=st.data_cap,
            smooth_rings=st.smooth_rings,
            attraction_gap=st.attraction_gap,
            requery=st.requery,
            lateral_edges=st.lateral_edges,
            normal_rings=st.normal_rings,
            data_plane=st.data_plane,
            attraction_rings=st.attraction_rings,
            data_weighting=st.data_weighting,
        ).attach(solver)
        n_carried = 0
        if adaptive[si] and carry is not None:  # the old nodes' closest points (same positions, same data)
            n_carried = force.carry_lookups(previous_force, carry[0], carry[1], current.points)
        carry = None
        done = 0
        t_steps = 0.0
        if record_every > 0:
            states.append((si, 0, solver.points))
        for k in range(st.steps):
            tk = time.perf_counter()
            info = solver.step()
            t_steps += time.perf_counter() - tk
            done = k + 1
            if record_every > 0 and (done % record_every == 0 or done == st.steps):
                states.append((si, done, solver.points))
            if callback is not None and (done % 10 == 0 or done == st.steps):
                if callback(si, done, st.steps, info):
                    stop = True
                    break
        current = current.copy()
        current.points[:] = solver.points
        t_relax, folds_left = 0.0, None
        if st.relax_folds:  # the stage's end without folded nodes (FoldRelaxer; the fit kept)
            tr = time.perf_counter()
            relaxed, folds_left = FoldRelaxer(current)(current.points)
            current.points[:] = relaxed
            if record_every > 0 and states and states[-1][0] == si:
                states[-1] = (si, done, current.points.copy())
            t_relax = time.perf_counter() - tr
        d = force.distances(current.points)
        report.append(
            dict(
                subdivisions=st.subdivisions,
                nodes=current.n_nodes,
                steps=done,
                seconds=time.perf_counter() - ts,
                mean_distance=float(d.mean()),
                max_distance=float(d.max()),
                queries=force.n_queries,
                attraction_lookups=force.n_attraction_lookups,
                carried_lookups=n_carried,
                data_points=len(stage_target.points) if isinstance(stage_target, PointCloudTarget) else len(pts),
                transfer_seconds=t_transfer,
                refine_seconds=t_refine,
                refined=n_refined,
                coarsened=n_coarsened,
                flattened=n_flat,
                data_seconds=force.seconds["query"],
                attraction_seconds=force.seconds["attraction"],
                force_seconds=force.seconds["total"],
                solver_seconds=t_steps - force.seconds["total"],
                relax_seconds=t_relax,
                folds_left=folds_left,
                nodes_asked=int(st.adapt_nodes),
                node_budget=budget,
            )
        )
        if stop:
            break
    return FitResult(
        mesh=current,
        stages=report,
        seconds=time.perf_counter() - t0,
        states=states,
        transformation=transformation,
        adapt_maps=adapt_maps,
        stage_meshes=stage_meshes,
    )


def adaptation_criterion(points, neighbors, target, reverse_points=None) -> np.ndarray:
    """Where a fit asks for more resolution: turn per edge plus residual per edge.

    ``|H| l + |(Q - P).n| / l`` per node: the surface's turn over one edge
    (:func:`~.transform.refinement_criterion`) and the node's distance to its
    closest data point along its normal, in edge lengths ``l`` (the mean of
    its three edges). Both are free of scale; both are small where the
    surface is flat and the data agree.

    With ``reverse_points`` (data points), the residual is the larger of
    that and the data the mesh misses: each point's height over its closest
    node's tangent plane, in that node's edge lengths, the largest per node. Where the mesh
    spans across a hollow (an undercut it closed over), the nodes nearest the
    unreached data rank high; where the data have a hole no point asks.

    Parameters
    ----------
    points : (n, 3) float64
    neighbors : (n, 3) int
    target : PointCloudTarget or MeshTarget
    reverse_points : (m, 3) float64, optional

    Returns
    -------
    (n,) float64, finite (0 where the geometry is degenerate)
    """

    p = np.asarray(points, dtype=np.float64)
    nb = np.asarray(neighbors)
    curv = refinement_criterion(p, nb)
    q, _ = target.closest(p)
    with np.errstate(all="ignore"):
        n = local_geometry(p, nb).normals
        lengths = np.linalg.norm(p[nb] - p[:, None, :], axis=2).mean(axis=1)
        res = np.abs(np.einsum("ij,ij->i", q - p, n)) / lengths
    res = np.where(np.isfinite(res), res, 0.0)
    if reverse_points is not None and len(reverse_points):
        # data the mesh misses: each point's height over its closest node's tangent plane, in that
        # node's edges, the largest per node (where the mesh spans across a hollow it has not
        # reached; the points the node covers lie on its plane up to the curvature)
        rp = np.asarray(reverse_points, dtype=np.float64)
        _, node = cKDTree(p, **_FAR_QUERY_TREE).query(rp, workers=_workers(len(rp)))
        miss = np.zeros(len(p))
        with np.errstate(all="ignore"):
            h = np.abs(np.einsum("ij,ij->i", rp - p[node], n[node])) / lengths[node]
            np.maximum.at(miss, node, np.where(np.isfinite(h), h, 0.0))
        res = np.maximum(res, np.where(np.isfinite(miss), miss, 0.0))
    return curv + res


def _strided(points, n_max: int) -> np.ndarray:
    """Every k-th point, ``k = ceil(len / n_max)`` (at most about ``n_max``; all if fewer)."""
    k = int(np.ceil(len(points) / max(int(n_max), 1)))
    return points[::k] if k > 1 else points


def _refine_highest(editor, crit_by_id, above: float, n: int):
    """T5 on the ``n`` faces whose highest node criterion is highest (above ``above``), batched.

    The faces :func:`~.transform.adapt_resolution` would refine with the same
    criterion and budget (non-end faces with a node above ``above``, the
    highest first), refined by :meth:`~.topology.MeshEditor.refine_faces`.
    """

    start = len(editor.log)
    cf = editor.corner_faces
    ids = np.flatnonzero(editor.alive_nodes())
    crit = np.where(np.isfinite(crit_by_id[ids]), crit_by_id[ids], 0.0)
    fmax = np.full(editor.n_face_ids, -np.inf)
    np.maximum.at(fmax, cf[ids].ravel(), np.repeat(crit, 3))
    ok = editor.alive_faces() & ~editor.face_is_end & (fmax > above)
    faces = np.flatnonzero(ok)
    faces = faces[np.argsort(-fmax[faces], kind="stable")][: int(n)]
    editor.refine_faces(faces)
    return Transformation(list(editor.log[start:]))


def _coarsen_flat(editor, crit_by_id, below: float):
    """T6 on faces all of whose nodes are below ``below`` (lowest first), away from this pass's edits."""

    start = len(editor.log)
    cf = editor.corner_faces
    alive = editor.alive_nodes()
    ids = np.flatnonzero(alive)
    nf = editor.n_face_ids
    fmax = np.full(nf, -np.inf)
    np.maximum.at(fmax, cf[ids].ravel(), np.repeat(crit_by_id[ids], 3))
    ok = editor.alive_faces().copy() & ~editor.face_is_end & (fmax < below)
    touched = np.zeros(editor.n_node_ids, dtype=bool)
    for f in np.flatnonzero(ok)[np.argsort(fmax[ok], kind="stable")]:  # one T6 per face: editor calls
        f = int(f)
        if not editor.is_face(f):
            continue
        ring = editor.face_nodes(f)
        if touched[ring].any():
            continue
        try:
            rec = editor.coarsen_face(f)
        except TopologyError:
            continue
        touched[rec.undo["edge1"] + rec.undo["edge2"]] = True
        touched[ring] = True
    return Transformation(list(editor.log[start:]))


class RefinementMap:
    """How node positions go through one adaptive stage's T5/T6 steps: new nodes on the curved surface.

    T5 puts its new nodes at chord midpoints (T2 at fixed fractions ``t``),
    inside a curved surface: on a sphere of ``R`` by ``|d|^2 / 8R`` for a
    chord ``d``, enough to turn the fan triangles of a refined face over
    where faces are small against that sagitta. This map places every new
    node as the circle through its edge's ends with their normals does
    (docs/MATH.md, the fit's T5 placement): ``(1 - t) x + t y + t (1 - t) / 2
    ((n_y - n_x) . (y - x)) n``, ``n`` the normalised blend ``(1 - t) n_x + t
    n_y`` (also the new node's normal, for T5s on T5 nodes). On a sphere,
    with its radial normals, that is the arc's point to second order in
    ``|d| / R``; on a plane it is the chord's; it does not depend on which way
    the normals point. The normals are the simplex mesh's own (the normal of
    the plane of each node's three neighbours), smoothed over
    :data:`REFINE_NORMAL_RINGS` lazy-mean passes. T6 nodes are dropped; old
    nodes keep their positions.

    The fit starts an adaptive stage from this map of the previous fit, and
    :func:`~.fit_evolution.lift_fit_states` carries every earlier state through
    it, so a state is refined by the rule the fit used on its own result.

    Attributes
    ----------
    shape : (int, int)
        ``(n_after, n_before)``.
    linear : scipy.sparse.csr_matrix
        The chord-midpoint map (:func:`_adaptation_map`).
    """

    def __init__(self, transformation, ids_before, ids_after, neighbors_before):
        self.linear = _adaptation_map(transformation, ids_before, ids_after)
        self.shape = self.linear.shape
        ids_before = np.asarray(ids_before, dtype=np.int64)
        ids_after = np.asarray(ids_after, dtype=np.int64)
        self._nb = np.asarray(neighbors_before, dtype=np.int64)
        news, xs, ys, ts = [], [], [], []
        for op in transformation:  # one record per T5 (read by _adaptation_map already: valid)
            if op.kind != 2:
                continue
            (x1, y1), (x2, y2) = op.args["edge1"], op.args["edge2"]
            t1, t2 = op.args["at"]
            u, v = op.args["new_nodes"]
            news += [u, v]
            xs += [x1, x2]
            ys += [y1, y2]
            ts += [t1, t2]
        n_ids = int(max([ids_before.max(initial=-1), ids_after.max(initial=-1)] + news + xs + ys)) + 1
        news, xs, ys = (np.asarray(a, dtype=np.int64) for a in (news, xs, ys))
        ts = np.asarray(ts, dtype=np.float64)
        # level of a node: 0 if old, else one more than its edge's ends' (a T5 on T5 nodes waits for them)
        level = np.zeros(n_ids, dtype=np.int64)
        order = np.arange(len(news))
        lv = np.zeros(len(news), dtype=np.int64)
        for _ in range(len(news) + 1):  # each pass settles one level of new-on-new chains
            nl = np.maximum(level[xs], level[ys]) + 1
            if np.array_equal(nl, lv):
                break
            lv = nl
            level[news] = lv
        self._levels = [order[lv == k] for k in range(1, int(lv.max(initial=0)) + 1)]
        self._news, self._xs, self._ys, self._ts = news, xs, ys, ts
        self._ids_before, self._ids_after, self._n_ids = ids_before, ids_after, n_ids

    def __matmul__(self, points) -> np.ndarray:
        """(n_after, 3) float64: positions ``points`` (n_before, 3) carried through the steps."""
        p = np.asarray(points, dtype=np.float64)
        if p.shape != (self.shape[1], 3):
            raise ParameterError(f"RefinementMap: points must have shape ({self.shape[1]}, 3); got {p.shape}")
        nrm = local_geometry(p, self._nb).normals
        nb = self._nb
        for _ in range(REFINE_NORMAL_RINGS):
            nrm = (3.0 * nrm + nrm[nb[:, 0]] + nrm[nb[:, 1]] + nrm[nb[:, 2]]) / 6.0
        length = np.linalg.norm(nrm, axis=1)
        nrm = np.where((length > 1e-12)[:, None], nrm / np.maximum(length, 1e-300)[:, None], 0.0)
        P = np.zeros((self._n_ids, 3))
        N = np.zeros((self._n_ids, 3))
        P[self._ids_before] = p
        N[self._ids_before] = nrm
        for k in self._levels:  # a few levels; each is vectorised
            u, x, y, t = self._news[k], self._xs[k], self._ys[k], self._ts[k][:, None]
            d = P[y] - P[x]
            n = (1.0 - t) * N[x] + t * N[y]
            ln = np.linalg.norm(n, axis=1, keepdims=True)
            n = np.where(ln > 1e-12, n / np.maximum(ln, 1e-300), 0.0)
            bulge = 0.5 * t * (1.0 - t) * np.einsum("ij,ij->i", N[y] - N[x], d)[:, None]
            P[u] = P[x] + t * d + bulge * n
            N[u] = n
        return P[self._ids_after]


#: Lazy-mean passes smoothing the normals :class:`RefinementMap` bends its new nodes along.
REFINE_NORMAL_RINGS = 2


def _adaptation_map(transformation, ids_before, ids_after):
    """Sparse (n_after, n_before) map of node positions through T5 (T2 at fixed fractions) and T6 (T1) steps.

    Each new node is ``(1 - t) x + t y`` of two nodes that exist when it is made
    (old ones, or new ones of earlier steps). One sparse matrix ``B`` holds those
    rows (and the identity for the old nodes); ``R <- B R`` until no row refers to
    a new node resolves the chains, a few products however many steps there are.

    Raises
    ------
    ParameterError
        A step that is not a T1 or a T2 with ``at`` fractions (its positions
        would not be a linear function of the old ones).
    """

    ids_before = np.asarray(ids_before, dtype=np.int64)
    ids_after = np.asarray(ids_after, dtype=np.int64)
    news, srcs, wts = [], [], []
    for op in transformation:  # one record per T5/T6: read the arguments only
        if op.kind == 1:
            continue  # T1 deletes two nodes; the others keep their positions
        if op.kind != 2 or "at" not in op.args:
            raise ParameterError(f"cannot carry positions through a T{op.kind} step with explicit positions")
        (x1, y1), (x2, y2) = op.args["edge1"], op.args["edge2"]
        t1, t2 = op.args["at"]
        u, v = op.args["new_nodes"]
        news += [u, u, v, v]
        srcs += [x1, y1, x2, y2]
        wts += [1.0 - t1, t1, 1.0 - t2, t2]
    n_ids = int(max([ids_before.max(initial=-1), ids_after.max(initial=-1)] + news + srcs)) + 1
    is_old = np.zeros(n_ids, dtype=bool)
    is_old[ids_before] = True
    col = np.full(n_ids, -1, dtype=np.int64)
    col[ids_before] = np.arange(len(ids_before))
    news = np.asarray(news, dtype=np.int64)
    rows = np.concatenate([ids_before, news])
    cols = np.concatenate([ids_before, np.asarray(srcs, dtype=np.int64)])
    vals = np.concatenate([np.ones(len(ids_before)), np.asarray(wts, dtype=np.float64)])
    B = csr_matrix((vals, (rows, cols)), shape=(n_ids, n_ids))
    R = B
    for _ in range(len(news) + 1):  # each product resolves one level of new-on-new chains
        if not (~is_old[R.indices]).any():
            break
        R = (B @ R).tocsr()
    R = R[ids_after].tocoo()
    return csr_matrix((R.data, (R.row, col[R.col])), shape=(len(ids_after), len(ids_before)))
