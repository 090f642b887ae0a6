"""Repair of triangle meshes before conversion: weld, remove degenerates, split non-manifold parts, fix winding.

Non-manifold edges (three or more triangles) are cut apart and every fan of
triangles around a vertex gets its own vertex copy (corners joined across
the remaining two-triangle edges, connected components of the corners), so
any triangle soup becomes a manifold whose cut borders are ends; nothing
but zero-area and duplicate triangles is deleted.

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
from scipy.sparse.csgraph import breadth_first_order, connected_components
from scipy.spatial import cKDTree

from .convert import _check_vertices
from .errors import MeshInputError, ParameterError
from .tolerances import ZERO_AREA

__all__ = ["RepairReport", "repair_triangles"]


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_triangles` changed, with counts and the first place of each change.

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
    n_split_edges : int
        Non-manifold edges (three or more triangles) cut apart: each triangle's
        sheet gets its own copy of the edge, whose border becomes an end.
    n_cut_edges : int
        Edges cut open so that a one-sided (Moebius-like) band can be wound
        consistently.
    n_split_vertices : int
        Vertex copies added where separate fans of triangles met at one vertex
        (including the ends of split edges and vertices where boundary loops touched).
    weld_distance : float
        The distance welding used (relative to the mesh's size unless given).
    places : tuple of str
        The first place of each kind of change, e.g. ``"non-manifold edge 11-63 (3 triangles)"``.
    """

    n_welded: int = 0
    n_collapsed: int = 0
    n_degenerate: int = 0
    n_duplicates: int = 0
    n_flipped: int = 0
    n_inverted_bodies: int = 0
    n_split_edges: int = 0
    n_cut_edges: int = 0
    n_split_vertices: int = 0
    weld_distance: float = 0.0
    places: tuple = ()

    @property
    def changed(self) -> bool:
        """True if any step changed the mesh."""
        return any(
            (
                self.n_welded,
                self.n_collapsed,
                self.n_degenerate,
                self.n_duplicates,
                self.n_flipped,
                self.n_split_edges,
                self.n_cut_edges,
                self.n_split_vertices,
            )
        )

    @property
    def split(self) -> bool:
        """True if vertices were split: the result has coincident boundary vertices on purpose."""
        return self.n_split_vertices > 0

    def summary(self) -> str:
        """One line for a user, e.g. ``"repair: welded 12 vertices, flipped 1 triangle"``."""

        def part(n, one, many):
            return f"{n} {one if n == 1 else many}"

        parts = []
        if self.n_welded:
            parts.append("welded " + part(self.n_welded, "vertex", "vertices") + f" (within {self.weld_distance:.3g})")
        if self.n_collapsed:
            parts.append("removed " + part(self.n_collapsed, "collapsed triangle", "collapsed triangles"))
        if self.n_degenerate:
            parts.append("removed " + part(self.n_degenerate, "zero-area triangle", "zero-area triangles"))
        if self.n_duplicates:
            parts.append("removed " + part(self.n_duplicates, "duplicate triangle", "duplicate triangles"))
        if self.n_split_edges:
            parts.append("split " + part(self.n_split_edges, "non-manifold edge", "non-manifold edges"))
        if self.n_cut_edges:
            parts.append("cut " + part(self.n_cut_edges, "edge", "edges") + " open to orient a one-sided band")
        if self.n_split_vertices:
            parts.append(
                "split vertices into separate sheets (" + part(self.n_split_vertices, "copy", "copies") + " added)"
            )
        if self.n_flipped:
            s = "flipped " + part(self.n_flipped, "triangle", "triangles")
            if self.n_inverted_bodies:
                s += f" ({part(self.n_inverted_bodies, 'body', 'bodies')} turned outward)"
            parts.append(s)
        text = "repair: " + (", ".join(parts) if parts else "nothing to repair")
        if self.places:
            text += " (first: " + "; ".join(self.places) + ")"
        return text

    def __str__(self) -> str:
        return self.summary()


#: default weld distance, relative to the bounding-box diagonal of the used vertices
WELD_RELATIVE = 1e-7


def repair_triangles(
    vertices, triangles, weld_distance=None, fix_winding=True, remove_degenerate=True, split_nonmanifold=True
):
    """Make a triangle mesh convertible: weld, drop degenerate triangles, split non-manifold parts, orient.

    Parameters
    ----------
    vertices : (m, 3) array-like of float
    triangles : (t, 3) array-like of int
    weld_distance : float, optional
        Merge vertices closer than this (transitively: chains of close
        vertices become one); each group keeps the position of its
        lowest-index vertex. ``None``: :data:`WELD_RELATIVE` times the
        bounding-box diagonal; a distance smaller than that is raised to it;
        ``0`` skips welding.
    fix_winding : bool
        Make the winding consistent across every shared edge (cutting a
        one-sided band open where it must), then turn every closed body's
        normals outward.
    remove_degenerate : bool
        Remove triangles that repeat a vertex or have no area (relative
        tolerance ``1e-12`` of the bounding box, the same the conversion
        refuses: :data:`.tolerances.ZERO_AREA`), and duplicates of another triangle.
    split_nonmanifold : bool
        Cut every edge of three or more triangles apart (each sheet keeps its
        own copy, a border that becomes an end), and give every fan of
        triangles around a vertex its own copy of the vertex (separate fans
        meeting at a vertex, boundary loops touching at one). The result is a
        manifold: every edge has one or two triangles, every vertex one fan.

    Returns
    -------
    vertices : (m', 3) float64
        The input vertices, minus the welded ones (order kept), then the copies
        made by splitting.
    triangles : (t', 3) int64
        Indices into the returned vertices.
    report : RepairReport

    Raises
    ------
    ParameterError
        Negative weld distance.
    MeshInputError
        Non-finite coordinates or bad index arrays (nothing can be guessed there).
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
    if weld_distance is not None and not weld_distance >= 0:
        raise ParameterError(f"weld distance must be >= 0; got {weld_distance}")

    n_welded = n_collapsed = n_degenerate = n_duplicates = n_flipped = n_inverted = 0
    n_split_edges = n_cut = n_split_vertices = 0
    places = []
    used = np.unique(t)
    diag = float(np.linalg.norm(np.ptp(v[used], axis=0))) if len(used) else 0.0
    dist = 0.0
    if weld_distance is None or weld_distance > 0:
        dist = max(float(weld_distance or 0.0), WELD_RELATIVE * diag)
    if dist > 0:
        v, t, n_welded, first = _weld(v, t, dist)
        if n_welded:
            places.append(f"vertex {first[1]} welded to {first[0]}")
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
        if n_degenerate:
            places.append(f"zero-area triangle {int(np.flatnonzero(tiny)[0])}")
        t = t[~tiny]
        if len(t):
            _, first = np.unique(np.sort(t, axis=1), axis=0, return_index=True)
            n_duplicates = len(t) - len(first)
            if n_duplicates:
                dup = np.setdiff1d(np.arange(len(t)), first)
                places.append(f"duplicate triangle {int(dup[0])} = {t[dup[0]].tolist()}")
                t = t[np.sort(first)]

    if len(t) and (split_nonmanifold or fix_winding):
        links, n_split_edges, where = _manifold_links(t, split_nonmanifold)
        if n_split_edges:
            places.append(where)
        flip = np.zeros(len(t), dtype=bool)
        if fix_winding:
            flip, keep, n_cut, where = _orient(t, links)
            links = tuple(x[keep] for x in links)
            if n_cut:
                places.append(where)
        if split_nonmanifold:
            v, t, n_split_vertices, where = _split_fans(v, t, links)
            if n_split_vertices:
                places.append(where)
        elif not fix_winding:
            pass
        if flip.any():
            t[flip] = t[flip][:, ::-1]
        flip_out = np.zeros(len(t), dtype=bool)
        if fix_winding:
            flip_out, n_inverted = _outward_flips(v, t)
            if flip_out.any():
                t[flip_out] = t[flip_out][:, ::-1]
        n_flipped = int((flip ^ flip_out).sum())
        if n_flipped:
            places.append(f"flipped triangle {int(np.flatnonzero(flip ^ flip_out)[0])}")

    report = RepairReport(
        n_welded,
        n_collapsed,
        n_degenerate,
        n_duplicates,
        n_flipped,
        n_inverted,
        n_split_edges,
        n_cut,
        n_split_vertices,
        dist,
        tuple(places),
    )
    return v, t, report


def _half_edges(t):
    """Every half-edge's undirected edge id and the count of half-edges per edge (vectorised)."""
    src = t.ravel()
    dst = np.roll(t, -1, axis=1).ravel()
    base = int(t.max()) + 1
    key = np.minimum(src, dst) * base + np.maximum(src, dst)
    _, edge, counts = np.unique(key, return_inverse=True, return_counts=True)
    return src, dst, edge.ravel(), counts


def _manifold_links(t, split: bool):
    """Pairs of half-edges that stay joined: every edge of exactly two triangles.

    Edges of three or more triangles join none of them when ``split`` (each
    sheet keeps its own border); else they are left out of the links too, and
    the conversion refuses them as before.

    Returns
    -------
    (ha, hb, same) : the joined half-edges and whether they run the same way
    n_split : int
    where : str
    """
    src, dst, edge, counts = _half_edges(t)
    order = np.argsort(edge, kind="stable")
    es = edge[order]
    starts = np.flatnonzero(np.r_[True, es[1:] != es[:-1]])
    cnt = np.diff(np.r_[starts, len(es)])
    two = starts[cnt == 2]
    ha, hb = order[two], order[two + 1]
    many = starts[cnt > 2]
    where = ""
    if len(many):
        h = order[many[0]]
        where = f"non-manifold edge {int(src[h])}-{int(dst[h])} ({int(cnt[cnt > 2][0])} triangles)"
    return (ha, hb, src[ha] == src[hb]), (int(len(many)) if split else 0), where


def _orient(t, links):
    """Flips that make every joined edge consistent; edges cut open where a band is one-sided.

    Orientable bodies: the doubled graph (see :func:`_consistent_flips`).
    A one-sided body is oriented along a breadth-first spanning tree
    (parities by pointer doubling, no loop over triangles); the joined edges
    that disagree with it are cut.

    Returns
    -------
    flip : (t,) bool
    keep : (l,) bool
        Which links stay joined.
    n_cut : int
    where : str
    """

    n = len(t)
    ha, hb, same = links
    fa, fb = ha // 3, hb // 3
    keep = np.ones(len(ha), dtype=bool)
    if not len(ha):
        return np.zeros(n, dtype=bool), keep, 0, ""
    s = same.astype(np.int64)
    g = coo_matrix(
        (np.ones(2 * len(fa), dtype=np.int8), (np.r_[fa, fa + n], np.r_[fb + n * s, fb + n * (1 - s)])),
        shape=(2 * n, 2 * n),
    )
    _, lab = connected_components(g, directed=False)
    gb = coo_matrix((np.ones(len(fa), dtype=np.int8), (fa, fb)), shape=(n, n)).tocsr()
    _, body = connected_components(gb, directed=False)
    root = np.full(body.max() + 1, n, dtype=np.int64)
    np.minimum.at(root, body, np.arange(n))
    flip = lab[:n] != lab[:n][root[body]]
    bad_bodies = np.unique(body[lab[:n] == lab[n:]])
    sym = (gb + gb.T).tocsr()
    # the "same" flag of each link as a sparse lookup (1: opposite directions, consistent;
    # 2: the same direction, one of the two must flip)
    samem = coo_matrix((np.r_[s, s] + 1, (np.r_[fa, fb], np.r_[fb, fa])), shape=(n, n)).tocsr()
    for b in bad_bodies.tolist():  # one-sided bodies are rare: a loop over them, not over triangles
        r = int(root[b])
        order, pred = breadth_first_order(sym, r, directed=False, return_predecessors=True)
        members = order
        par = np.zeros(n, dtype=bool)
        anc = np.arange(n)
        anc[members] = np.where(pred[members] >= 0, pred[members], members)
        anc[r] = r
        par[members] = (np.asarray(samem[members, anc[members]]).ravel() == 2) & (members != r)
        while (anc[members] != r).any():  # parity to the root by pointer doubling
            par[members] ^= par[anc[members]]
            anc[members] = anc[anc[members]]
        flip[members] = par[members]
    bad = (same ^ flip[fa] ^ flip[fb]).astype(bool)  # still inconsistent: cut these edges open
    keep &= ~bad
    where = ""
    if bad.any():
        h = int(ha[np.flatnonzero(bad)[0]])
        where = f"edge {int(t.ravel()[h])}-{int(np.roll(t, -1, axis=1).ravel()[h])} cut on a one-sided band"
    return flip, keep, int(bad.sum()), where


def _split_fans(v, t, links):
    """A vertex copy for every fan of triangles around a vertex beyond its first.

    Corners (triangle, vertex) are joined across every linked edge at both
    its ends; the connected components of the corners are the fans.
    """
    ha, hb, same = links
    n_c = t.size
    fv = t.ravel()
    sa, ea = ha, (ha // 3) * 3 + (ha % 3 + 1) % 3  # start and end corner of each half-edge
    sb, eb = hb, (hb // 3) * 3 + (hb % 3 + 1) % 3
    a1, b1 = sa, np.where(same, sb, eb)
    a2, b2 = ea, np.where(same, eb, sb)
    g = coo_matrix((np.ones(2 * len(ha), dtype=np.int8), (np.r_[a1, a2], np.r_[b1, b2])), shape=(n_c, n_c))
    n_lab, lab = connected_components(g, directed=False)
    vert_of = np.zeros(n_lab, dtype=np.int64)
    vert_of[lab] = fv
    first_corner = np.full(n_lab, n_c, dtype=np.int64)
    np.minimum.at(first_corner, lab, np.arange(n_c))
    # the fan holding a vertex's first corner keeps the vertex's index; the others get new ones
    primary_fc = np.full(len(v), n_c, dtype=np.int64)
    np.minimum.at(primary_fc, vert_of, first_corner)
    extra = primary_fc[vert_of] != first_corner
    new_index = np.where(extra, 0, vert_of)
    extra_labels = np.flatnonzero(extra)
    extra_labels = extra_labels[np.argsort(first_corner[extra_labels], kind="stable")]
    new_index[extra_labels] = len(v) + np.arange(len(extra_labels))
    out_v = np.vstack([v, v[vert_of[extra_labels]]]) if len(extra_labels) else v
    where = ""
    if len(extra_labels):
        where = f"vertex {int(vert_of[extra_labels[0]])} split into separate fans"
    return out_v, new_index[lab].reshape(-1, 3), int(len(extra_labels)), where


def _repeats_vertex(t):
    return (t[:, 0] == t[:, 1]) | (t[:, 1] == t[:, 2]) | (t[:, 2] == t[:, 0])


def _weld(v, t, distance):
    """Merge vertices within ``distance`` (transitively); keep lowest-index positions."""

    m = len(v)
    pairs = cKDTree(v).query_pairs(distance, output_type="ndarray")
    if not len(pairs):
        return v.copy(), t, 0, None
    g = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    _, lab = connected_components(g, directed=False)
    # representative = lowest index of each group; new ids in representative order
    rep = np.full(lab.max() + 1, m, dtype=np.int64)
    np.minimum.at(rep, lab, np.arange(m))
    keep = np.zeros(m, dtype=bool)
    keep[rep] = True
    new_id = np.cumsum(keep) - 1
    remap = new_id[rep[lab]]
    moved = np.flatnonzero(rep[lab] != np.arange(m))
    first = (int(rep[lab][moved[0]]), int(moved[0])) if len(moved) else None
    return v[keep].copy(), remap[t], int(m - keep.sum()), first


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
    import trimesh  # lazily: 0.45 s to import, needed only by a repair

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
