"""Local geometry of a simplex mesh (docs/MATH.md 2).

At node P with neighbours P1, P2, P3 (counter-clockwise from outside):

- ``a = P2 - P1``, ``b = P3 - P1``, ``w = a x b``, normal ``n = w / |w|``;
- circumcentre ``C = P1 + ((|a|^2 b - |b|^2 a) x w) / (2 |w|^2)``, radius ``r``;
- signed height ``h = (P - P1) . n``, foot ``F = P - h n``, ``d = |F - C|``;
- metric parameters ``eps``: barycentric coordinates of ``F`` (they sum to 1);
- simplex angle ``phi = atan2(2 r h, r^2 - d^2 - h^2)`` (no division, no branch);
- mean curvature ``H = sin(phi) / r``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = [
    "LocalGeometry",
    "local_geometry",
    "height_from_angle",
    "fan_triangles",
    "face_centroids",
    "mesh_area",
    "mesh_volume",
    "component_volumes",
    "FanMeasure",
    "curvature_colors",
    "face_fans",
    "harmonic_fill",
    "node_areas",
]


@dataclass(frozen=True)
class LocalGeometry:
    """Per-node local geometry; every array has one row per node.

    Attributes
    ----------
    normals : (n, 3) float64
        Unit normals of the neighbour planes (outward).
    centers : (n, 3) float64
        Circumcentres of the neighbour triangles.
    radii : (n,) float64
        Circumradii ``r``.
    heights : (n,) float64
        Signed heights ``h`` of the node above its neighbours' plane.
    d : (n,) float64
        Distance from the foot ``F`` to the circumcentre.
    eps : (n, 3) float64
        Metric parameters (barycentric coordinates of the foot).
    phi : (n,) float64
        Simplex angles in ``(-pi, pi]``.
    mean_curvature : (n,) float64
        ``sin(phi) / r``; ``1/R`` on a sphere of radius R, positive where convex.
    """

    normals: np.ndarray
    centers: np.ndarray
    radii: np.ndarray
    heights: np.ndarray
    d: np.ndarray
    eps: np.ndarray
    phi: np.ndarray
    mean_curvature: np.ndarray

    @property
    def circumsphere_radii(self) -> np.ndarray:
        """(n,) float64: radius R of the sphere through P, P1, P2, P3 (``r / |sin phi|``)."""
        with np.errstate(divide="ignore"):
            return self.radii / np.abs(np.sin(self.phi))


#: Nodes per block in :func:`local_geometry` (the block's temporaries stay in cache).
_BLOCK = 8192


def local_geometry(points, neighbors) -> LocalGeometry:
    """Compute normals, circumcircles, heights, metric parameters and simplex angles.

    Parameters
    ----------
    points : (n, 3) array-like of float64
    neighbors : (n, 3) array-like of int

    Returns
    -------
    LocalGeometry

    Notes
    -----
    Degenerate neighbour triangles (collinear neighbours, ``|w| = 0``) give
    non-finite values for that node only; callers that must stay finite
    (the solver) guard against them.

    The work runs in blocks of nodes, coordinates as rows (``x``, ``y``,
    ``z`` of the block's nodes and of their three neighbours), so the
    temporaries stay in cache: about three times faster than whole-array
    numpy on a big mesh.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    nb = np.asarray(neighbors).reshape(-1, 3)
    n = len(p)
    pt = np.ascontiguousarray(p.T)  # (3, n)
    nbt = np.ascontiguousarray(nb.T)  # (3, n)
    normals = np.empty((n, 3))
    centers = np.empty((n, 3))
    eps = np.empty((n, 3))
    radii = np.empty(n)
    heights = np.empty(n)
    d = np.empty(n)
    phi = np.empty(n)
    mean_curvature = np.empty(n)
    with np.errstate(divide="ignore", invalid="ignore"):
        for s in range(0, n, _BLOCK):
            sl = slice(s, min(s + _BLOCK, n))
            idx = nbt[:, sl]
            # g[k][j]: coordinate k of neighbour j of each node, (3, 3, b)
            g = np.stack([pt[0].take(idx), pt[1].take(idx), pt[2].take(idx)])
            p1 = g[:, 0]
            a = g[:, 1] - p1
            b = g[:, 2] - p1
            q = pt[:, sl] - p1
            w = cross_rows(a, b)
            ww = _dot(w, w)
            aa = _dot(a, a)
            bb = _dot(b, b)
            ab = _dot(a, b)
            nrm = w / np.sqrt(ww)  # (divisions, not reciprocals: the same rounding as the whole-array form)
            u = aa * b - bb * a  # circumcentre C - P1 = (u x w) / (2 |w|^2)
            rel_c = cross_rows(u, w)
            rel_c /= 2.0 * ww
            r = np.sqrt(_dot(rel_c, rel_c))
            h = _dot(q, nrm)
            f = q - h * nrm  # foot, relative to P1
            # barycentric coordinates of the foot: f = e2 a + e3 b (Gram system, det |w|^2)
            fa = _dot(f, a)
            fb = _dot(f, b)
            e2 = (bb * fa - ab * fb) / ww
            e3 = (aa * fb - ab * fa) / ww
            f -= rel_c
            dd = np.sqrt(_dot(f, f))
            y = 2.0 * r * h
            x = r * r - dd * dd - h * h
            ph = np.arctan2(y, x)
            normals[sl] = nrm.T
            centers[sl] = (p1 + rel_c).T
            eps[sl, 0] = 1.0 - e2 - e3
            eps[sl, 1] = e2
            eps[sl, 2] = e3
            radii[sl] = r
            heights[sl] = h
            d[sl] = dd
            phi[sl] = ph
            # H = sin(phi) / r with sin(atan2(y, x)) = y / hypot(x, y) (numpy's sin is slow)
            hyp = np.hypot(x, y)
            hyp[hyp == 0.0] = np.inf  # phi = atan2(0, 0) = 0: H = 0
            y /= hyp
            np.divide(y, r, out=mean_curvature[sl])
    return LocalGeometry(normals, centers, radii, heights, d, eps, phi, mean_curvature)


def cross_rows(u, v):
    """Cross products of vectors stored as coordinate rows: ``(3, b) x (3, b) -> (3, b)``."""
    out = np.empty(np.broadcast_shapes(u.shape, v.shape))
    np.multiply(u[1], v[2], out=out[0])
    out[0] -= u[2] * v[1]
    np.multiply(u[2], v[0], out=out[1])
    out[1] -= u[0] * v[2]
    np.multiply(u[0], v[1], out=out[2])
    out[2] -= u[1] * v[0]
    return out


def _dot(u, v):
    """Row-wise dot of two (3, b) coordinate-row arrays."""
    out = u[0] * v[0]
    out += u[1] * v[1]
    out += u[2] * v[2]
    return out


def height_from_angle(r, d, phi):
    """Height of a node above its neighbours' plane given its simplex angle.

    ``L(r, d, phi) = (r^2 - d^2) sin(phi) / (r cos(phi) + sqrt(r^2 - d^2 sin^2(phi)))``
    (the paper's eq. 8 without its ``tan`` and sign branch; docs/MATH.md 2).

    Parameters
    ----------
    r, d, phi : array-like of float64, broadcastable
        Circumradius, distance of the foot from the circumcentre, simplex angle.

    Returns
    -------
    ndarray of float64
        The signed height. Meaningful for ``d < r`` (foot inside the
        circumcircle); for ``d > r`` the angle does not determine the height.
    """
    r = np.asarray(r, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    phi = np.asarray(phi, dtype=np.float64)
    s = np.sin(phi)
    disc = np.maximum(r * r - d * d * s * s, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (r * r - d * d) * s / (r * np.cos(phi) + np.sqrt(disc))


def face_centroids(points, face_offsets, face_vertices) -> np.ndarray:
    """(f, 3) float64: mean of each face's nodes (compressed-row faces)."""
    p = np.asarray(points, dtype=np.float64)
    off = np.asarray(face_offsets)
    fv = np.asarray(face_vertices)
    sizes = np.diff(off)
    if not len(fv):
        return np.zeros((0, 3))
    # coordinates as rows: the gather and the per-face sums run along contiguous memory
    sums = np.add.reduceat(np.ascontiguousarray(p.T).take(fv, axis=1), off[:-1], axis=1)
    return np.ascontiguousarray((sums / sizes).T)


def fan_triangles(face_offsets, face_vertices, face_mask=None):
    """Triangle fans of polygon faces around an extra centre vertex per face.

    Parameters
    ----------
    face_offsets : (f + 1,) int
    face_vertices : (k,) int
    face_mask : (f,) bool, optional
        Faces to keep (default: all).

    Returns
    -------
    corners : (t, 2) int64
        For fan triangle ``(centre, v_i, v_i+1)``: the node ids ``v_i``, ``v_i+1``.
    face_of_triangle : (t,) int64
        The face each triangle belongs to (index into the input faces).
    """
    off = np.asarray(face_offsets, dtype=np.int64)
    fv = np.asarray(face_vertices, dtype=np.int64)
    sizes = np.diff(off)
    face_id = np.repeat(np.arange(len(sizes)), sizes)
    nxt = np.arange(1, len(fv) + 1)  # each corner's successor in its face ...
    nxt[off[1:][sizes > 0] - 1] = off[:-1][sizes > 0]  # ... the last wrapping to the first
    corners = np.stack([fv, fv.take(nxt)], axis=1)
    if face_mask is not None:
        keep = np.asarray(face_mask, dtype=bool)[face_id]
        return corners[keep], face_id[keep]
    return corners, face_id


def _fan_volume_terms(points, mesh, face_mask=None):
    p = np.asarray(points, dtype=np.float64)
    centroids = face_centroids(p, mesh.face_offsets, mesh.face_vertices)
    corners, fid = fan_triangles(mesh.face_offsets, mesh.face_vertices, face_mask)
    c = centroids[fid]
    a = p[corners[:, 0]]
    b = p[corners[:, 1]]
    return c, a, b, fid


class FanMeasure:
    """Area or enclosed volume of one structure at many positions, fan indices worked out once.

    Faces are fanned from their centroids. ``kind="volume"``: the signed volume
    by the divergence theorem, end faces included (holes capped); ``"area"``:
    the surface area, end faces left out unless ``include_ends``.
    """

    def __init__(self, mesh, kind: str, include_ends: bool = False):
        self.kind = kind
        mask = None if kind == "volume" or include_ends else ~mesh.face_is_end
        self.off = np.asarray(mesh.face_offsets)
        self.fv = np.asarray(mesh.face_vertices)
        self.sizes = np.diff(self.off)
        if kind == "volume":
            self._volume_edges(mesh)
            return
        corners, fid = fan_triangles(self.off, self.fv, mask)
        self.a, self.b, self.fid = corners[:, 0], corners[:, 1], fid

    def _volume_edges(self, mesh) -> None:
        """Every edge ``i -> j`` once (``i < j``), with the face ``f`` that runs along it that
        way and the face ``g`` that runs back: the fan volume is then a sum over edges."""
        nb = np.asarray(mesh.neighbors, dtype=np.int64)
        cf = np.asarray(mesh.corner_faces, dtype=np.int64)
        n = len(nb)
        i = np.repeat(np.arange(n), 3)
        j = nb.ravel()
        once = i < j
        i, j, f = i[once], j[once], cf.ravel()[once]
        # g: the face at j's corner whose edge runs j -> i (the slot of i in j's row)
        slot = np.argmax(nb[j] == i[:, None], axis=1)
        g = cf[j, slot]
        self.ei, self.ej, self.ef, self.eg = i, j, f, g
        n_faces = len(self.sizes)
        rows = np.repeat(np.arange(n_faces), self.sizes)
        self._face_mean = sp.csr_matrix((1.0 / np.repeat(self.sizes, self.sizes), (rows, self.fv)), shape=(n_faces, n))

    def __call__(self, points) -> float:
        pt = np.ascontiguousarray(np.asarray(points, dtype=np.float64).T)  # (3, n) coordinate rows
        if self.kind == "volume":
            # The fan of face f from its centroid c_f adds c_f . sum_i (v_i x v_i+1) / 6 (origin
            # anywhere: the fans close the surface). Each edge i -> j runs along one face f and
            # back along one face g, so the volume is sum over edges (c_f - c_g) . (v_i x v_j) / 6:
            # half the terms of the fans, and no per-fan gathers.
            o = pt.mean(axis=1, keepdims=True)  # a near origin keeps the sum well conditioned
            q = pt - o
            cen = (self._face_mean @ q.T).T
            dc = cen.take(self.ef, axis=1)
            dc -= cen.take(self.eg, axis=1)
            a = q.take(self.ei, axis=1)
            b = q.take(self.ej, axis=1)
            return float(_dot(dc, cross_rows(a, b)).sum() / 6.0)
        cen = np.add.reduceat(pt.take(self.fv, axis=1), self.off[:-1], axis=1) / self.sizes
        c = cen.take(self.fid, axis=1)
        a = pt.take(self.a, axis=1)
        b = pt.take(self.b, axis=1)
        w = cross_rows(a - c, b - c)
        return float(0.5 * np.sqrt(_dot(w, w)).sum())


def mesh_area(mesh, points=None, include_ends: bool = False) -> float:
    """Surface area of a simplex mesh, faces fanned from their centroids.

    Parameters
    ----------
    mesh : SimplexMesh
    points : (n, 3) array-like, optional
        Positions to use instead of ``mesh.points``.
    include_ends : bool
        Count the end faces (holes) too.
    """
    return FanMeasure(mesh, "area", include_ends)(mesh.points if points is None else points)


def component_volumes(mesh, points=None) -> np.ndarray:
    """(c,) float64: signed volume enclosed by each component (ends closed by fans).

    Positive when normals point outward. Uses the divergence theorem on the
    centroid fans of every face, end faces included, so open meshes are
    measured as if their holes were capped.
    """
    p = mesh.points if points is None else points
    c, a, b, fid = _fan_volume_terms(p, mesh)
    # origin at the mesh centroid keeps the sum well conditioned far from 0
    o = np.asarray(p).mean(axis=0)
    six_v = np.einsum("ij,ij->i", c - o, np.cross(a - o, b - o))
    k, lab = mesh.components()
    comp = lab[np.asarray(mesh.face_vertices)[np.asarray(mesh.face_offsets)[:-1]]][fid]
    return np.bincount(comp, weights=six_v, minlength=k) / 6.0


def mesh_volume(mesh, points=None) -> float:
    """Signed volume enclosed by the mesh (sum over components, ends capped)."""
    return FanMeasure(mesh, "volume")(mesh.points if points is None else points)


# ------------------------------------------------- colours for display
_BLUE = np.array([0.23, 0.30, 0.75])
_WHITE = np.array([0.87, 0.87, 0.87])
_RED = np.array([0.71, 0.02, 0.15])


def curvature_colors(values, percentile: float = 98.0) -> np.ndarray:
    """A diverging colormap (blue - white - red) centred at 0, ``(n, 4) float32`` RGBA.

    The scale is the ``percentile`` of ``|values|`` (robust: a few spikes do
    not wash out the rest); values beyond it saturate. Non-finite values are white.

    Parameters
    ----------
    values : (n,) float
        E.g. the mean curvature of every node.
    percentile : float
        Of ``|values|``: the value shown fully red (positive) or blue (negative).

    Returns
    -------
    (n, 4) float32
        RGBA, alpha 1.
    """
    v = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(v)
    scale = float(np.percentile(np.abs(v[finite]), percentile)) if finite.any() else 0.0
    t = np.zeros_like(v)
    if scale > 0:
        t[finite] = np.clip(v[finite] / scale, -1.0, 1.0)
    pos = np.maximum(t, 0.0)[:, None]
    neg = np.maximum(-t, 0.0)[:, None]
    rgb = _WHITE + pos * (_RED - _WHITE) + neg * (_BLUE - _WHITE)
    out = np.ones((len(v), 4), dtype=np.float32)
    out[:, :3] = rgb
    return out


def face_fans(mesh, p: np.ndarray):
    """Every face's centroid and vector area (the sum of its centroid fan's cross products) at ``p``.

    Returns ``(centroids, vector areas, sizes, face_vertices, face of each corner)``.
    """
    off = np.asarray(mesh.face_offsets, dtype=np.int64)
    fv = np.asarray(mesh.face_vertices, dtype=np.int64)
    sizes = np.diff(off)
    fo = np.repeat(np.arange(len(sizes)), sizes)
    cen = np.stack([np.bincount(fo, weights=p[fv, k], minlength=len(sizes)) for k in range(3)], axis=1)
    cen /= sizes[:, None]
    nxt = np.arange(1, len(fv) + 1)
    nxt[off[1:] - 1] = off[:-1]
    cr = np.cross(p[fv] - cen[fo], p[fv[nxt]] - cen[fo])
    vec = np.stack([np.bincount(fo, weights=cr[:, k], minlength=len(sizes)) for k in range(3)], axis=1)
    return cen, vec, sizes, fv, fo


def node_areas(mesh, x: np.ndarray) -> np.ndarray:
    """(n,) each node's share of the surface at ``x``: every face's fan area split evenly among its nodes."""
    _, vec, sizes, fv, fo = face_fans(mesh, x)
    share = 0.5 * np.linalg.norm(vec, axis=1) / sizes
    return np.bincount(fv, weights=share[fo], minlength=len(x))


def unknown_walk(neighbors, unknown: np.ndarray) -> tuple:
    """The ``unknown`` nodes' uniform neighbour weights: ``(idx, rows, cols, free, adj)``.

    ``idx`` the unknown nodes; ``rows`` / ``cols`` each unknown node's three neighbour slots (local row,
    node), ``free`` where that neighbour is unknown too; ``adj`` (coo) the weights 1/3 among the unknown
    nodes, so ``I - adj`` is the Laplacian the harmonic fill and the Poisson bump solve with.
    """
    nb = np.asarray(neighbors, dtype=np.int64)
    idx = np.flatnonzero(unknown)
    loc = np.full(len(nb), -1)
    loc[idx] = np.arange(len(idx))
    rows = np.repeat(np.arange(len(idx)), 3)
    cols = nb[idx].ravel()
    free = loc[cols] >= 0
    adj = sp.coo_matrix((np.full(int(free.sum()), 1.0 / 3.0), (rows[free], loc[cols[free]])), shape=(len(idx),) * 2)
    return idx, rows, cols, free, adj


def harmonic_fill(values: np.ndarray, neighbors, unknown: np.ndarray) -> np.ndarray:
    """``values`` (one row a node, any number of columns) with the ``unknown`` rows at the mean of their
    neighbours' (one sparse solve, the other rows held)."""
    from scipy.sparse.linalg import spsolve

    idx, rows, cols, free, a = unknown_walk(neighbors, unknown)
    if not len(idx):
        return values
    rhs = np.zeros((len(idx), values.shape[1]))
    np.add.at(rhs, rows[~free], values[cols[~free]] / 3.0)
    out = values.copy()
    out[idx] = np.asarray(spsolve((sp.identity(len(idx)) - a).tocsc(), rhs)).reshape(len(idx), -1)
    return out


def harmonic_bump(adj) -> np.ndarray:
    """The discrete Poisson bump ``(I - adj) h = 1`` over the unknown nodes of :func:`unknown_walk` (0 beyond)."""
    from scipy.sparse.linalg import spsolve

    n = adj.shape[0]
    return np.asarray(spsolve((sp.identity(n) - adj).tocsc(), np.ones(n))).ravel()
