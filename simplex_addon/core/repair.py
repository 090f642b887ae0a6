"""Repair of triangle meshes before conversion: weld, remove degenerates, fix winding.

Each step is vectorised (no loop over vertices or faces): welding is a
connected-components pass over the pairs a cKDTree finds within the weld
distance; consistent winding is a two-colouring of the face adjacency graph,
solved as connected components of a doubled graph; the outward orientation of
every closed body comes from :func:`trimesh.repair.fix_inversion`.

``trimesh.repair.fix_winding`` would do the winding step too, but it walks the
face graph breadth-first in Python (4.6 s for 81,920 triangles on the target
machine, about 20 s at 327,680); the doubled-graph form below gives the same
answer in milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .convert import _check_vertices
from .errors import MeshInputError, ParameterError
from .tolerances import ZERO_AREA

__all__ = ["RepairReport", "repair_triangles"]


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_triangles` changed, with counts.

    Attributes
    ----------
    n_welded : int
        Vertices merged into another vertex (the vertex count dropped by this).
    n_collapsed : int
        Triangles removed because welding made two of their corners one vertex.
    n_degenerate : int
        Zero-area triangles removed (repeated vertex or no area).
    n_duplicates : int
        Triangles removed because another triangle has the same three vertices.
    n_flipped : int
        Triangles whose winding was reversed (consistency and outward normals).
    n_inverted_bodies : int
        Closed bodies turned inside out so their normals point outward.
    """

    n_welded: int = 0
    n_collapsed: int = 0
    n_degenerate: int = 0
    n_duplicates: int = 0
    n_flipped: int = 0
    n_inverted_bodies: int = 0

    @property
    def changed(self) -> bool:
        """True if any step changed the mesh."""
        return any(
            (self.n_welded, self.n_collapsed, self.n_degenerate, self.n_duplicates, self.n_flipped)
        )

    def summary(self) -> str:
        """One line for a user, e.g. ``"repair: welded 12 vertices, flipped 1 triangle"``."""

        def part(n, one, many):
            return f"{n} {one if n == 1 else many}"

        parts = []
        if self.n_welded:
            parts.append("welded " + part(self.n_welded, "vertex", "vertices"))
        if self.n_collapsed:
            parts.append("removed " + part(self.n_collapsed, "collapsed triangle", "collapsed triangles"))
        if self.n_degenerate:
            parts.append("removed " + part(self.n_degenerate, "zero-area triangle", "zero-area triangles"))
        if self.n_duplicates:
            parts.append("removed " + part(self.n_duplicates, "duplicate triangle", "duplicate triangles"))
        if self.n_flipped:
            s = "flipped " + part(self.n_flipped, "triangle", "triangles")
            if self.n_inverted_bodies:
                s += f" ({part(self.n_inverted_bodies, 'body', 'bodies')} turned outward)"
            parts.append(s)
        return "repair: " + (", ".join(parts) if parts else "nothing to repair")


def repair_triangles(vertices, triangles, weld_distance=None, fix_winding=True, remove_degenerate=True):
    """Make a triangle mesh convertible: weld, drop degenerate triangles, orient.

    Parameters
    ----------
    vertices : (m, 3) array-like of float
    triangles : (t, 3) array-like of int
    weld_distance : float, optional
        Merge vertices closer than this (transitively: chains of close
        vertices become one). Each group keeps the position of its
        lowest-index vertex. ``None`` or ``0`` skips welding.
    fix_winding : bool
        Make the winding consistent across every shared edge, then turn every
        closed body's normals outward.
    remove_degenerate : bool
        Remove triangles that repeat a vertex or have no area (relative
        tolerance ``1e-12`` of the bounding box, the same the conversion
        refuses: :data:`.tolerances.ZERO_AREA`), and duplicates of another triangle.

    Returns
    -------
    vertices : (m', 3) float64
        The input vertices, minus the welded ones (order kept).
    triangles : (t', 3) int64
        Indices into the returned vertices.
    report : RepairReport

    Raises
    ------
    ParameterError
        Negative weld distance.
    MeshInputError
        Non-finite coordinates, bad index arrays, or a non-orientable surface
        (a Moebius-like band: no winding makes every edge consistent).

    Notes
    -----
    Non-manifold edges (shared by three or more triangles) are left alone:
    no automatic choice is right for them, and the conversion reports them.
    """
    v = _check_vertices(vertices)  # the conversion's own check: repair cannot guess coordinates
    t = np.asarray(triangles)
    if t.size == 0:
        return v.copy(), np.zeros((0, 3), dtype=np.int64), RepairReport()
    if t.ndim != 2 or t.shape[1] != 3 or not np.issubdtype(t.dtype, np.integer):
        raise MeshInputError(f"triangles must be an (t, 3) integer array; got {t.shape} {t.dtype}")
    t = t.astype(np.int64)
    if t.min() < 0 or t.max() >= len(v):
        raise MeshInputError(f"triangle vertex index out of range [0, {len(v)})")
    if weld_distance is not None and weld_distance < 0:
        raise ParameterError(f"weld distance must be >= 0; got {weld_distance}")

    n_welded = n_collapsed = n_degenerate = n_duplicates = n_flipped = n_inverted = 0

    if weld_distance:
        v, t, n_welded = _weld(v, t, float(weld_distance))
        rep = _repeats_vertex(t)
        n_collapsed = int(rep.sum())
        t = t[~rep]
    else:
        v = v.copy()

    if remove_degenerate and len(t):
        rep = _repeats_vertex(t)
        used = np.unique(t)
        extent = np.ptp(v[used], axis=0).max() if len(used) else 0.0
        a2 = np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1)
        tiny = rep | (a2 <= ZERO_AREA * extent * extent if extent > 0 else True)
        n_degenerate = int(tiny.sum())
        t = t[~tiny]
        if len(t):
            _, first = np.unique(np.sort(t, axis=1), axis=0, return_index=True)
            n_duplicates = len(t) - len(first)
            if n_duplicates:
                t = t[np.sort(first)]

    if fix_winding and len(t):
        flip = _consistent_flips(t)
        if flip.any():
            t[flip] = t[flip][:, ::-1]
        flip_out, n_inverted = _outward_flips(v, t)
        if flip_out.any():
            t[flip_out] = t[flip_out][:, ::-1]
        n_flipped = int((flip ^ flip_out).sum())

    report = RepairReport(n_welded, n_collapsed, n_degenerate, n_duplicates, n_flipped, n_inverted)
    return v, t, report


def _repeats_vertex(t):
    return (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 2] == t[:, 0])


def _weld(v, t, distance):
    """Merge vertices within ``distance`` (transitively); keep lowest-index positions."""
    from scipy.spatial import cKDTree

    m = len(v)
    pairs = cKDTree(v).query_pairs(distance, output_type="ndarray")
    if not len(pairs):
        return v.copy(), t, 0
    g = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    _, lab = connected_components(g, directed=False)
    # representative = lowest index of each group; new ids in representative order
    rep = np.full(lab.max() + 1, m, dtype=np.int64)
    np.minimum.at(rep, lab, np.arange(m))
    keep = np.zeros(m, dtype=bool)
    keep[rep] = True
    new_id = np.cumsum(keep) - 1
    remap = new_id[rep[lab]]
    return v[keep].copy(), remap[t], int(m - keep.sum())


def _interior_edge_pairs(t):
    """Triangle pairs across every edge used by exactly two triangles, and whether they agree.

    Returns
    -------
    fa, fb : (e,) int64
        The two triangles of each such edge.
    same : (e,) bool
        True if both use the edge in the same direction (their windings disagree).
    """
    src = t.ravel()
    dst = np.roll(t, -1, axis=1).ravel()
    key = np.minimum(src, dst) * (int(t.max()) + 1) + np.maximum(src, dst)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    counts = np.diff(np.r_[starts, len(ks)])
    two = starts[counts == 2]
    a, b = order[two], order[two + 1]
    return a // 3, b // 3, src[a] == src[b]


def _consistent_flips(t):
    """Which triangles to reverse so every two-triangle edge is used in opposite directions.

    A doubled graph with nodes ``(f, 0)`` and ``(f, 1)`` (triangle f kept or
    reversed) links ``(f, s)-(g, s)`` across an edge where f and g agree and
    ``(f, s)-(g, 1-s)`` where they disagree. Its components are the consistent
    choices: within each body the triangles that share the component of the
    body's first triangle (kept) stay, the others flip.

    Raises
    ------
    MeshInputError
        A body whose ``(f, 0)`` and ``(f, 1)`` are connected (non-orientable).
    """
    n = len(t)
    fa, fb, same = _interior_edge_pairs(t)
    if not len(fa):
        return np.zeros(n, dtype=bool)
    s = same.astype(np.int64)
    rows = np.r_[fa, fa + n]
    cols = np.r_[fb + n * s, fb + n * (1 - s)]
    g = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(2 * n, 2 * n))
    _, lab = connected_components(g, directed=False)
    keep_lab, flip_lab = lab[:n], lab[n:]
    if (keep_lab == flip_lab).any():
        f = int(np.flatnonzero(keep_lab == flip_lab)[0])
        raise MeshInputError(
            f"surface is not orientable: {int((keep_lab == flip_lab).sum())} triangles lie on a "
            f"one-sided (Moebius-like) band (first: triangle {f} = {t[f].tolist()}); "
            "no winding can be consistent"
        )
    # bodies: components of the plain face graph; root = first triangle of each body
    gb = coo_matrix((np.ones(len(fa), dtype=np.int8), (fa, fb)), shape=(n, n))
    _, body = connected_components(gb, directed=False)
    root = np.full(body.max() + 1, n, dtype=np.int64)
    np.minimum.at(root, body, np.arange(n))
    return keep_lab != keep_lab[root[body]]


def _outward_flips(v, t):
    """Triangles to reverse so every closed, consistently wound body encloses positive volume."""
    import trimesh

    tm = trimesh.Trimesh(vertices=v, faces=t.copy(), process=False)
    before = tm.faces.view(np.ndarray).copy()
    trimesh.repair.fix_inversion(tm, multibody=True)
    flip = (tm.faces.view(np.ndarray) != before).any(axis=1)
    if not flip.any():
        return flip, 0
    fa, fb, _ = _interior_edge_pairs(t)
    gb = coo_matrix((np.ones(len(fa), dtype=np.int8), (fa, fb)), shape=(len(t), len(t)))
    _, body = connected_components(gb, directed=False)
    return flip, int(len(np.unique(body[flip])))
