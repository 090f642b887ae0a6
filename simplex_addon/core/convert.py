"""Conversion between triangle meshes and simplex meshes (docs/MATH.md 1).

- :func:`from_triangles`: the dual of a triangulation. One node per triangle,
  neighbours across edges ``(v0 v1), (v1 v2), (v2 v0)`` in that order, one face
  per vertex. Every boundary edge of an open mesh gets a node of its own at its
  midpoint; those nodes are linked around their loop, and each loop is an
  *end* (an empty face) so every node keeps three neighbours.
- :func:`from_polygons`: read a polygon mesh whose vertices all have degree 3
  (a simplex mesh edited in Blender) back, its holes becoming ends.
- :func:`to_polygons`, :func:`to_triangles`, :func:`to_triangulation`: back to
  renderable geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix, diags, identity
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import cg
from scipy.spatial import cKDTree

from . import parallel
from .errors import MeshInputError
from .geometry import _dot, cross_rows, face_centroids, fan_triangles, local_geometry
from .mesh import SimplexMesh, _label_cycles, back_slots, next_corners, trace_faces
from .tolerances import COINCIDENT, ZERO_AREA

__all__ = [
    "DualInfo",
    "from_triangles",
    "from_polygons",
    "triangulate_polygons",
    "to_polygons",
    "to_polygon_edges",
    "to_triangles",
    "to_triangulation",
    "face_centers",
    "PLACEMENTS",
    "CENTER_METHODS",
]

PLACEMENTS = ("centroid", "incenter", "circumcenter")
CENTER_METHODS = ("centroid", "sphere", "inverse")


@dataclass(frozen=True)
class DualInfo:
    """Where the parts of a dual came from.

    Attributes
    ----------
    node_triangles : (n,) int32
        Source triangle of each node; ``-1`` for the nodes made on boundary edges.
    boundary_edges : (b, 2) int32
        For node ``n_triangles + i``: the boundary edge (vertex pair, in the
        triangles' direction) it sits on.
    face_vertices_source : (f,) int32
        Source vertex of each face; ``-1`` for ends.
    n_unreferenced : int
        Vertices no triangle uses (they have no face and are left out).
    n_boundary_loops : int
    """

    node_triangles: np.ndarray
    boundary_edges: np.ndarray
    face_vertices_source: np.ndarray
    n_unreferenced: int
    n_boundary_loops: int


def _fmt(p) -> str:
    return "(" + ", ".join(f"{float(x):.6g}" for x in p) + ")"


def _check_vertices(vertices) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshInputError(f"vertices must have shape (m, 3); got {v.shape}")
    if np.isfinite(v.sum()):  # one pass, no temporary; NaN and inf propagate (or overflow)
        return np.ascontiguousarray(v)
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise MeshInputError(
            f"vertex coordinates are not finite: {int(bad.sum())} vertices with NaN or "
            f"infinite coordinates (first: vertex {i} at {_fmt(v[i])})"
        )
    return np.ascontiguousarray(v)


def _check_triangles(triangles, n_vertices: int) -> np.ndarray:
    t = np.asarray(triangles)
    if t.size == 0:
        raise MeshInputError("mesh is empty: 0 triangles")
    if t.ndim != 2 or t.shape[1] != 3:
        raise MeshInputError(f"triangles must have shape (t, 3); got {t.shape}")
    if not np.issubdtype(t.dtype, np.integer):
        raise MeshInputError(f"triangle indices must be integers; got {t.dtype}")
    if t.min() < 0 or t.max() >= n_vertices:
        bad = (t < 0) | (t >= n_vertices)
        i = int(np.flatnonzero(bad.any(axis=1))[0])
        raise MeshInputError(
            f"triangle vertex index out of range: {int(bad.any(axis=1).sum())} triangles use "
            f"indices outside [0, {n_vertices}) (first: triangle {i} = {t[i].tolist()})"
        )
    # 32-bit indices where they fit: half the memory traffic of everything downstream
    t = np.ascontiguousarray(t, dtype=np.int32 if max(n_vertices, 3 * len(t)) < 2**31 else np.int64)
    rep = t[:, 0] == t[:, 1]
    rep |= t[:, 1] == t[:, 2]
    rep |= t[:, 2] == t[:, 0]
    if rep.any():
        i = int(np.flatnonzero(rep)[0])
        raise MeshInputError(
            f"degenerate triangles: {int(rep.sum())} triangles repeat a vertex (first: triangle {i} = {t[i].tolist()})"
        )
    return t


def _diagnose_edges(t: np.ndarray) -> None:
    """Slow path: say exactly what is wrong with the edges. Always raises."""
    he = np.stack([t, np.roll(t, -1, axis=1)], axis=2).reshape(-1, 2)
    und = np.sort(he, axis=1)
    uniq, inv, cnt = np.unique(und, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    over = cnt > 2
    if over.any():
        e = int(np.flatnonzero(over)[0])
        raise MeshInputError(
            f"mesh is not manifold: {int(over.sum())} edges shared by more than two triangles "
            f"(first: vertices {uniq[e, 0]}-{uniq[e, 1]}, in {int(cnt[e])} triangles); "
            "use the repair option (splits non-manifold edges into separate sheets)"
        )
    # every edge now has one or two half-edges; two in the same direction is a winding flip
    order = np.argsort(inv, kind="stable")
    grp = inv[order]
    first = order[np.r_[True, grp[1:] != grp[:-1]]]
    pairs = cnt == 2
    starts = np.flatnonzero(np.r_[True, grp[1:] != grp[:-1]])
    two = starts[pairs[grp[starts]]]
    a, b = order[two], order[two + 1]
    same = he[a, 0] == he[b, 0]
    if same.any():
        k = int(np.flatnonzero(same)[0])
        u, w = he[a[k]]
        raise MeshInputError(
            f"inconsistent winding: {int(same.sum())} edges are used twice in the same direction "
            f"(first: vertices {u}-{w}, triangles {a[k] // 3} and {b[k] // 3}); "
            "use the repair option (make winding consistent)"
        )
    del first
    # duplicate identical half-edge without an over-shared edge cannot happen; be explicit anyway
    raise MeshInputError("mesh edges are inconsistent (duplicate half-edges)")


def _next_in_triangle(t: np.ndarray) -> np.ndarray:
    """``t`` rolled by one corner: ``out[i, k] = t[i, (k + 1) % 3]``.

    Flat, every entry is the next one of ``t`` but every third, which is the triangle's first:
    one contiguous copy and one strided copy of a third (ten times faster than column copies).
    """
    t = np.ascontiguousarray(t)
    out = np.empty_like(t)
    flat, src = out.reshape(-1), t.reshape(-1)
    flat[:-1] = src[1:]
    flat[2::3] = src[0::3]
    return out


def _edge_slots(e: np.ndarray, src: np.ndarray, dst: np.ndarray, n_e: int) -> np.ndarray:
    """``2 e + (src > dst)`` as intp (the scatter and the take it indexes convert any other type, every call).

    In 32-bit arithmetic where it fits: ``(dst - src) >> 31`` is -1 exactly where ``src > dst``
    (both in ``[0, 2**31)``), which spares the bool-to-integer conversion of the comparison.
    """
    if src.dtype == np.int32 and dst.dtype == np.int32:
        slot = np.left_shift(e, 1, dtype=np.intp, casting="unsafe")
        d = np.subtract(dst, src)
        d >>= 31
        np.subtract(slot, d, out=slot)  # (d's cast to intp is buffered: no whole-array copy)
        return slot
    slot = np.left_shift(e, 1, dtype=np.intp, casting="unsafe")
    slot += src > dst
    return slot


def _pair_half_edges(t: np.ndarray, n_vertices: int, edge_ids=None, dst=None, ids=None):
    """Opposite half-edge of every half-edge, or -1 on the boundary.

    Half-edge ``3 i + k`` of triangle ``i`` runs from ``t[i, k]`` to ``t[i, k+1]``.

    Parameters
    ----------
    t : (t, 3) int32 or int64
    edge_ids : (3 t,) int, optional
        Id of the undirected edge of each half-edge (Blender's ``.corner_edge``
        for an all-triangle mesh). Pairs then come from an O(n) scatter
        instead of a sort.
    dst : (3 t,) int, optional
        ``_next_in_triangle(t).ravel()`` if the caller has it (not modified, and
        read by ``verify`` until it has run).
    ids : (3 t,) int, optional
        ``arange(3 t)`` if the caller has it (read only).

    Returns
    -------
    opp : (3 t,) array of t's dtype
    table : (2 e,) array of t's dtype, or None without edge ids
        ``table[2 j + d]``: the half-edge along edge ``j`` whose start vertex is
        the larger (``d = 1``) or smaller (``d = 0``) of the two, or -1.
    verify : callable or None
        With edge ids, the consistency checks are left to the caller (to run
        beside other work): ``verify()`` raises :class:`MeshInputError` if the
        pairing is wrong, in which case ``opp`` is meaningless (but in range).
        Without edge ids they ran already.
    """
    src = t.ravel()
    if dst is None:
        dst = _next_in_triangle(t).ravel()
    h = len(src)
    if edge_ids is not None:
        e = np.asarray(edge_ids).ravel()
        if e.shape != (h,) or not np.issubdtype(e.dtype, np.integer):
            raise MeshInputError(f"edge ids must be {h} integers, one per half-edge; got {e.dtype} {e.shape}")
        if e.min() < 0:
            raise MeshInputError(f"edge ids must not be negative (first: half-edge {int(np.argmin(e))})")
        n_e = int(e.max()) + 1
        # Each edge has two slots, one per direction (from its smaller vertex or not).
        # On a manifold, consistently wound mesh every slot holds one half-edge at
        # most; the other slot of an edge holds the opposite half-edge (or -1).
        slot = _edge_slots(e, src, dst, n_e)
        table = np.full(2 * n_e, -1, dtype=t.dtype)
        table[slot] = ids if ids is not None and ids.dtype == t.dtype else np.arange(h, dtype=t.dtype)
        # every slot is in [0, 2 n_e): the take needs no bounds test ("wrap": twice as fast)
        np.bitwise_xor(slot, 1, out=slot)  # the other slot of each half-edge's edge
        opp = table.take(slot, mode="wrap")  # right or wrong: verify() says which
        del slot

        def verify():
            # h half-edges fill h slots unless two went one way along an edge (a winding flip,
            # or > 2 sides): a count, where reading every half-edge's slot back was a gather
            if np.count_nonzero(table >= 0) != h:
                _diagnose_edges(t)
            ok = src.take(opp, mode="wrap") == dst  # boundary entries (-1) read the last vertex: excused below
            ok |= opp < 0
            if not ok.all():
                _diagnose_edges(t)  # ids that do not match the vertices

        return opp, table, verify
    # undirected keys: the two half-edges of an edge sort next to each other
    lo = np.minimum(src, dst).astype(np.int64)
    key = lo * n_vertices
    key += np.maximum(src, dst)
    order = np.argsort(key)
    ks = key[order]
    same = ks[1:] == ks[:-1]
    if (same[1:] & same[:-1]).any():  # three half-edges on one edge
        _diagnose_edges(t)
    a = order[:-1][same]
    b = order[1:][same]
    if (src[a] != dst[b]).any():  # the two sides run the same way
        _diagnose_edges(t)
    opp = np.full(h, -1, dtype=t.dtype)
    opp[a] = b
    opp[b] = a
    return opp, None, None


def from_triangles(
    vertices,
    triangles,
    *,
    placement: str = "centroid",
    edge_ids=None,
    return_info: bool = False,
    check_orientation: bool = True,
    allow_seams: bool = False,
):
    """The simplex mesh dual to a triangle mesh.

    Parameters
    ----------
    vertices : (m, 3) array-like of float
    triangles : (t, 3) array-like of int
        Counter-clockwise seen from outside (consistent winding).
    placement : {"centroid", "incenter", "circumcenter"}
        Where each triangle's node goes. Boundary-edge nodes sit at the edge
        midpoint whatever the choice.
    edge_ids : (3 t,) array-like of int, optional
        Undirected edge id of half-edge ``(t[i, k], t[i, k+1])`` at ``3 i + k``
        (Blender's ``.corner_edge``); skips the sort that pairs half-edges.
    return_info : bool
        Also return a :class:`DualInfo`.
    check_orientation : bool
        Refuse closed components whose normals point inward.
    allow_seams : bool
        Accept boundary vertices that coincide with other boundary vertices
        (a mesh cut along seams on purpose). By default they are refused as
        unwelded duplicates.

    Returns
    -------
    SimplexMesh, or (SimplexMesh, DualInfo)
        Nodes ``0 .. t-1`` are the triangles in order; nodes ``t ..`` sit on the
        boundary edges (their neighbours: their triangle, the previous and the
        next boundary node; the three are nearly collinear along a smooth
        border, so a boundary node's local normal is not a surface normal:
        these nodes form the end's contour and follow the contour's force).
        Faces ``0 .. u-1`` are the referenced vertices in increasing order,
        then one end per boundary loop.

    Raises
    ------
    MeshInputError
        Empty mesh, non-finite coordinates, indices out of range, degenerate or
        zero-area triangles, non-manifold edges or vertices, inconsistent
        winding, unwelded duplicate vertices along a boundary, inward normals,
        vertices with fewer than three triangles in a closed fan.
    """
    if placement not in PLACEMENTS:
        raise MeshInputError(f"unknown node placement {placement!r}; choose one of {', '.join(PLACEMENTS)}")
    v = _check_vertices(vertices)
    t = _check_triangles(triangles, len(v))
    n_tri = len(t)
    m = len(v)

    # Two threads past _THREAD_MIN triangles (numpy lets go of the GIL in its passes). The
    # second core counts the vertices' valences and scatters the face starts, makes the blocked
    # geometry pass (area check, volume check, placement), then checks the pairing. This one
    # pairs the edges, walks the faces and labels the components last: scipy's traversal holds
    # the GIL, so the other thread waits while it runs, and by then it has little left to do.
    big = n_tri >= _THREAD_MIN
    # corner ids: the pairing scatters them, and so do the face starts (the walk's dtype)
    ids = np.arange(3 * n_tri, dtype=np.int32 if 3 * n_tri < 2**31 else np.int64)
    prep = parallel.submit(_vertex_use, v, t, ids, big=big)
    geometry = parallel.submit(_geometry_after, prep, t, placement, big=big)
    checked = None  # the pairing check (with edge ids): errors are reported as a serial run's
    extent = None
    try:
        # corner k of triangle i lies at vertex t[i, k+1], where its half-edge ends
        t_next = _next_in_triangle(t)
        dst = t_next.ravel()
        opp, edge_table, verify = _pair_half_edges(t, m, edge_ids, dst=dst, ids=ids)
        if verify is not None:
            # nothing below trusts the pairing before this says it is right: a wrong one can make
            # the walk fail (reported as this check's error) and the labelling checks its range
            checked = parallel.submit(verify, big=big)
            verify = None
        boundary = np.flatnonzero(opp < 0)
        n_b = len(boundary)
        n = n_tri + n_b
        if n % 2:
            raise MeshInputError(f"the dual would have an odd number of nodes ({n}); the mesh is not a surface")

        neighbors = np.empty((n, 3), dtype=np.int32)
        nb_flat = neighbors[:n_tri].reshape(-1)
        # back slots come free from the pairing: half-edge 3 j + s is slot s of node j
        back = np.empty((n, 3), dtype=np.int32)
        back_flat = back[:n_tri].reshape(-1)
        np.floor_divide(opp, 3, out=nb_flat)  # (divmod's integer loop: 5x the time of these three)
        np.multiply(nb_flat, 3, out=back_flat)
        np.subtract(opp, back_flat, out=back_flat)
        if n_b:
            back_flat[opp < 0] = 0  # a boundary node holds its triangle in slot 0 (nb_flat is set below)
        # valence of every vertex: which are used, and the size of their dual faces
        valence, used, all_used, _, lo, hi, first, _ = prep.result()
        # Temporaries go as soon as they are read: freed blocks are reused by the next arrays, so
        # the heap grows less, and glibc gives back what it grew by after every call (a page fault
        # per 4 KiB the next call touches: some 20 ms of kernel time at 327,680 triangles).
        del ids
        # corner k of triangle node i lies between slots k and k+1, at vertex t[i, k+1]
        if n_b == 0 and all_used and t_next.dtype == np.int32:
            corner_faces = t_next  # nothing below writes it (verify() reads it as dst)
        else:
            corner_faces = np.empty((n, 3), dtype=np.int32)
            corner_faces[:n_tri] = t_next  # (a copy: verify() may still be reading dst)
        extent = float((hi - lo).max())
        n_loops, end_labels, bedges, loops = 0, None, np.zeros((0, 2), dtype=np.int32), None
        if n_b:
            n_loops, end_labels, bedges, loops = _link_boundary_nodes(
                t, boundary, v, neighbors, back, corner_faces, extent, allow_seams, dst=dst
            )

        # faces: referenced vertices (compacted, in order), then one end per loop
        n_vfaces = m if all_used else int(used.sum())
        if n_vfaces < m:  # unreferenced vertices get no face: renumber the others densely
            vertex_face = (np.cumsum(used) - 1).astype(np.int32)
            corner_faces[:n_tri] = vertex_face[corner_faces[:n_tri]]
            if n_b:
                corner_faces[n_tri:, 0] = vertex_face[corner_faces[n_tri:, 0]]
                corner_faces[n_tri:, 2] = vertex_face[corner_faces[n_tri:, 2]]
        if n_b:
            corner_faces[n_tri:, 1] = n_vfaces + end_labels
        n_faces = n_vfaces + n_loops
        face_is_end = np.zeros(n_faces, dtype=bool)
        face_is_end[n_vfaces:] = True

        # each vertex's corners must form one fan: otherwise the vertex is non-manifold
        if n_b:
            nxt_c = next_corners(neighbors, back)
        else:
            # closed: every node is a triangle and 3 neighbors + back is the pairing itself, so
            # next_corners' 3 neighbors + (back + 2) % 3 is opp - 1, plus 3 where back is 0
            nxt_c = np.subtract(opp, 1, dtype=np.int32 if 3 * n < 2**31 else np.int64)
            at0 = np.equal(back_flat, 0).view(np.int8)  # 0 or 1 (a masked add is 6x slower)
            at0 *= 3
            nxt_c += at0
            del at0
        del opp
        labels = corner_faces.ravel()
        # labels are vertex ids carried across consistently paired edges: only cycles need checking
        if n_b:  # boundary vertices also hold a corner of each of their two boundary nodes
            fsize = np.bincount(labels, minlength=n_faces)
        else:  # one corner per triangle at the vertex
            fsize = valence if all_used else valence[used]
        # closed: each face starts where the second core's scatter of the corners' vertices says
        start = None if n_b else (first if all_used else first[used])
        faces = trace_faces(nxt_c, labels, n_faces, True, fsize, start)
        del first, start
        _check_fans(faces[2], nxt_c, labels, fsize, used, n_vfaces, v)
        del nxt_c
        cache = {"back": back, "faces": faces}
        if edge_table is not None and len(edge_table) == 3 * n_tri + n_b:
            # every source edge is an edge of a triangle: dual edge j crosses source edge j
            cache["dart_edges"] = _dual_edges_from_source(edge_table, edge_ids, n_tri, boundary, loops)
            edge_table = None
            # what Blender is handed next (to_polygons, to_polygon_edges), made while the second
            # core may still be busy: the labelling below holds the GIL
            corners = faces[1] if not n_loops else faces[1][np.repeat(~face_is_end, np.diff(faces[0]))]
            cache["face_vertices"] = (faces[1] // 3).astype(np.int32, copy=False)
            cache["polygon_corner_edges"] = cache["dart_edges"][1].take(corners)
        if check_orientation:
            SimplexMesh.components(_Bare(neighbors, cache))  # fills cache["components"]
    except (MeshInputError, IndexError, ValueError):
        # report in the order of a serial run: zero-area triangles, then the pairing
        if extent is None:
            _, _, _, _, lo, hi, _, _ = prep.result()
            extent = float((hi - lo).max())
        _check_areas(geometry.result()[0], extent, t, v)
        if checked is not None:
            checked.result()
        raise
    area2, six_volumes, tri_points = geometry.result()
    _check_areas(area2, extent, t, v)
    if checked is not None:
        checked.result()

    # node positions
    points = tri_points
    if n_b:
        points = np.concatenate([tri_points, 0.5 * (v[bedges[:, 0]] + v[bedges[:, 1]])])

    mesh = SimplexMesh.__new__(SimplexMesh)
    mesh.points = points
    mesh.neighbors = neighbors
    mesh.corner_faces = labels.reshape(n, 3)
    mesh.face_is_end = face_is_end
    mesh._cache = cache
    if check_orientation:
        _check_outward(mesh, six_volumes, n_tri)
    if not return_info:
        return mesh
    node_tri = np.full(n, -1, dtype=np.int32)
    node_tri[:n_tri] = np.arange(n_tri, dtype=np.int32)
    fsrc = np.full(n_faces, -1, dtype=np.int32)
    fsrc[:n_vfaces] = np.flatnonzero(used).astype(np.int32)
    info = DualInfo(node_tri, bedges, fsrc, int(m - n_vfaces), int(n_loops))
    return mesh, info


def _vertex_use(v: np.ndarray, t: np.ndarray, ids: np.ndarray):
    """``(valence, used, all_used, vt, lo, hi, first, rolled)`` of the source vertices.

    Each vertex's triangle count, which are used, the coordinates as rows (``v.T``,
    C-contiguous: fast gathers), the used vertices' box, where the face walk of a closed mesh
    starts each vertex's face (:func:`mesh.face_starts` of the triangle corners' vertices,
    unused vertices included: the walk takes the used ones), and those corners' vertices
    (``_next_in_triangle(t).ravel()``) as intp, which the geometry pass gathers by.

    ``ids`` is ``arange(3 len(t))`` in the walk's corner dtype (shared with the pairing).
    """
    # corner c = 3 i + k lies at vertex t[i, k + 1]: the rolled triangles, made intp once (the
    # count, the scatter and the gathers would each convert int32 indices)
    flat = t.reshape(-1)
    rolled = np.empty(len(flat), dtype=np.intp)
    rolled[:-1] = flat[1:]
    rolled[2::3] = flat[0::3]
    valence = np.bincount(rolled, minlength=len(v))  # each triangle's vertices, rolled: the same counts
    used = valence > 0
    all_used = bool(used.all())
    vt = np.ascontiguousarray(v.T)
    box = vt if all_used else vt[:, used]
    first = np.empty(len(v), dtype=ids.dtype)
    first[rolled] = ids  # mesh.face_starts of the corners' vertices (the same scatter)
    # a list: the geometry pass drops vt and rolled from it once it has gathered by them
    return [valence, used, all_used, vt, box.min(axis=1), box.max(axis=1), first, rolled]


def _geometry_after(prep, t: np.ndarray, placement: str):
    """:func:`_triangle_geometry` about the middle of the used vertices' box, once ``prep``
    (:func:`_vertex_use`, submitted before it to the same worker) has given it."""
    use = prep.result()
    _, _, _, vt, lo, hi, _, rolled = use
    out = _triangle_geometry(vt, t, placement, 0.5 * (lo + hi), rolled)
    use[3] = use[7] = None  # 8 MB each at 327,680 triangles, read by nothing else
    return out


class _Bare:
    """The two fields :meth:`SimplexMesh.components` reads, before the mesh has its points."""

    def __init__(self, neighbors, cache):
        self.neighbors = neighbors
        self.n_nodes = len(neighbors)
        self._cache = cache


def _link_boundary_nodes(t, boundary, v, neighbors, back, corner_faces, extent, allow_seams, dst=None):
    """Fill in the nodes on the boundary edges (rows ``n_tri ..``) and find their loops.

    Node ``n_tri + b`` sits on boundary half-edge ``boundary[b]``; its neighbours
    are its triangle, then the previous and the next boundary node
    (counter-clockwise from outside, docs/MATH.md 1). Writes the
    boundary rows of ``neighbors``, ``back`` and ``corner_faces`` (corner 1, the
    end, is left to the caller) and the triangles' slots that face the boundary.

    Returns
    -------
    n_loops : int
    end_labels : (b,) int32
        Loop of each boundary node.
    bedges : (b, 2) int32
        Source vertices (start, end) of each node's boundary edge.
    loops : ((b,) int, (b,) int)
        Previous and next boundary node of each, as indices into ``boundary``.

    Raises
    ------
    MeshInputError
        Boundary loops touching at a vertex; unwelded duplicate boundary
        vertices (unless ``allow_seams``).
    """
    n_tri = len(t)
    m = len(v)
    n_b = len(boundary)
    nb_flat = neighbors[:n_tri].reshape(-1)
    src = t.ravel()[boundary]
    dst = (_next_in_triangle(t).ravel() if dst is None else dst)[boundary]
    bnode = n_tri + np.arange(n_b)
    nb_flat[boundary] = bnode
    # each boundary vertex must start exactly one boundary half-edge and end one
    starts = np.bincount(src, minlength=m)
    if starts.max() > 1:
        vtx = int(np.flatnonzero(starts > 1)[0])
        raise MeshInputError(
            f"mesh is not manifold: {int((starts > 1).sum())} vertices where several boundary "
            f"loops touch (first: vertex {vtx} at {_fmt(v[vtx])}); use the repair option (splits such vertices)"
        )
    by_start = np.full(m, -1, dtype=np.int64)
    by_start[src] = np.arange(n_b)
    nxt = by_start[dst]
    by_end = np.full(m, -1, dtype=np.int64)
    by_end[dst] = np.arange(n_b)
    prv = by_end[src]
    if (nxt < 0).any() or (prv < 0).any():  # cannot happen for a consistent winding
        raise MeshInputError("boundary loops are broken: a boundary edge has no successor")
    # counter-clockwise from outside around a boundary node: its triangle, then the
    # previous boundary node, then the next (docs/MATH.md 1)
    neighbors[n_tri:, 0] = boundary // 3
    neighbors[n_tri:, 1] = bnode[prv]
    neighbors[n_tri:, 2] = bnode[nxt]
    back[n_tri:, 0] = boundary % 3
    back[n_tri:, 1] = 2  # I am my predecessor's successor (its slot 2) ...
    back[n_tri:, 2] = 1  # ... and my successor's predecessor (its slot 1)
    # loops: cycles of the successor map
    g = coo_matrix((np.ones(n_b, dtype=np.int8), (np.arange(n_b), nxt)), shape=(n_b, n_b))
    n_loops, end_labels = connected_components(g, directed=True, connection="weak")
    corner_faces[n_tri:, 0] = src
    corner_faces[n_tri:, 2] = dst
    bedges = np.stack([src, dst], axis=1).astype(np.int32)

    # duplicate vertices along the boundary are unwelded seams: refuse them
    if not allow_seams:
        _check_boundary_duplicates(v, np.unique(np.r_[src, dst]), extent)
    return n_loops, end_labels, bedges, (prv, nxt)


def _check_fans(walks_ok, next_corner, labels, sizes, used, n_vfaces, v) -> None:
    """Each used vertex's corners must form one fan of three triangles or more.

    Raises
    ------
    MeshInputError
        A vertex where separate fans of triangles meet (its corners form
        several cycles: ``walks_ok`` is False), or a vertex in fewer than three
        triangles of a closed fan.
    """
    if not walks_ok:
        cyc = _label_cycles(next_corner)
        n_cyc = np.bincount(np.unique(np.stack([labels, cyc], 1), axis=0)[:, 0], minlength=len(sizes))
        bad = np.flatnonzero(n_cyc > 1)
        src_vertex = np.flatnonzero(used)
        vtx = int(src_vertex[bad[0]]) if len(bad) and bad[0] < n_vfaces else -1
        raise MeshInputError(
            f"mesh is not manifold: {len(bad)} vertices where separate fans of triangles meet "
            f"(first: vertex {vtx} at {_fmt(v[vtx]) if vtx >= 0 else '?'}); "
            "use the repair option (splits such vertices)"
        )
    small = sizes[:n_vfaces] < 3
    if small.any():
        j = int(np.flatnonzero(small)[0])
        vtx = int(np.flatnonzero(used)[j])
        raise MeshInputError(
            f"vertices in fewer than three triangles of a closed fan: {int(small.sum())} "
            f"(first: vertex {vtx} at {_fmt(v[vtx])}, in {int(sizes[j])} triangles); "
            "their dual face would have fewer than three nodes"
        )


#: Below this many triangles the geometry pass stays on the calling thread.
_THREAD_MIN = 50_000


def _check_areas(area2, extent, t, v) -> None:
    """Refuse zero-area triangles (doubled area at most ``ZERO_AREA * extent**2``)."""
    tiny = area2 <= ZERO_AREA * extent * extent if extent > 0 else np.ones(len(t), dtype=bool)
    if tiny.any():
        i = int(np.flatnonzero(tiny)[0])
        raise MeshInputError(
            f"zero-area triangles: {int(tiny.sum())} triangles have no area "
            f"(first: triangle {i} = {t[i].tolist()} at {_fmt(v[t[i]].mean(axis=0))}); "
            "use the repair option (remove degenerate triangles)"
        )


def _dual_edges_from_source(table, edge_ids, n_tri, boundary, loops):
    """The dual's edges numbered like the source's (Blender's ``.corner_edge``).

    Dual edge ``j < e`` crosses source edge ``j``; edge ``e + b`` joins boundary
    node ``b`` to the next node of its loop.

    Parameters
    ----------
    table : (2 e,) int
        From :func:`_pair_half_edges`; every source edge used by a triangle.
    edge_ids : (3 t,) int
    boundary : (b,) int
        The boundary half-edges (node ``t + b`` sits on ``boundary[b]``).
    loops : ((b,) int, (b,) int) or None
        Previous and next boundary node of each boundary node, as indices into
        ``boundary``; None without a boundary.

    Returns
    -------
    edges : (e + b, 2) int32
    dart_edge : (3 n,) int32
        Edge of dart ``(i, k)`` (from node ``i`` to ``neighbors[i, k]``) at ``3 i + k``.
    """
    n_e = len(table) // 2
    n_b = len(boundary)
    e = np.asarray(edge_ids).ravel().astype(np.int32, copy=False)
    edges = np.empty((n_e + n_b, 2), dtype=np.int32)
    np.floor_divide(table.reshape(n_e, 2), 3, out=edges[:n_e])  # half-edge -> its triangle's node
    dart_edge = np.empty(3 * (n_tri + n_b), dtype=np.int32)
    dart_edge[: 3 * n_tri] = e
    if n_b:
        j = np.arange(n_b, dtype=np.int32)
        bnode = n_tri + j
        eb = e[boundary]
        # the empty side of a boundary edge (-1 // 3 == -1) is the boundary node on it
        flat = edges[:n_e].reshape(-1)
        side = 2 * eb.astype(np.int64)
        side += flat[2 * eb] >= 0
        flat[side] = bnode
        edges[n_e:, 0] = bnode
        prv, nxt = loops
        edges[n_e:, 1] = bnode[nxt]
        darts = dart_edge[3 * n_tri :].reshape(n_b, 3)
        darts[:, 0] = eb
        darts[:, 1] = n_e + prv
        darts[:, 2] = n_e + j
    return edges, dart_edge


#: Triangles per block in :func:`_triangle_geometry`: the block's temporaries stay
#: in cache, which on a memory-bound machine is worth 3x over whole-array numpy.
_BLOCK = 8192


def _triangle_geometry(vt: np.ndarray, t: np.ndarray, placement: str, origin: np.ndarray, rolled=None):
    """Doubled areas, six signed volumes and node positions of all triangles, blockwise.

    Parameters
    ----------
    vt : (3, m) float64, C-contiguous
        The vertex coordinates as rows (``v.T``): each gather is one contiguous take.
    t : (n, 3) int
    placement : one of PLACEMENTS
    origin : (3,) float64
        Apex of the volume tetrahedra (near the mesh keeps the sum well conditioned).
    rolled : (3 n,) intp, optional
        ``_next_in_triangle(t).ravel()`` as intp if the caller has it: the gathers' indices come
        from it block by block (no intp copy of the whole of ``t``).

    Returns
    -------
    area2 : (n,) float64
        ``|(b - a) x (c - a)|``.
    six_volumes : (n,) float64
        ``(a - origin) . ((b - a) x (c - a))``.
    points : (n, 3) float64
        Node positions (:func:`_place_nodes`).
    """
    n = len(t)
    # intp indices (a take converts any other index type first, every call) and "wrap" takes:
    # the indices were checked, so the takes need no bounds test
    if rolled is None:
        tt = np.ascontiguousarray(t.T, dtype=np.intp)
    else:
        rolled = rolled.reshape(n, 3)  # rolled[:, k] is t[:, k + 1]
        IDX = np.empty((3, min(n, _BLOCK)), dtype=np.intp)
    area2 = np.empty(n)
    six = np.empty(n)
    points = np.empty((n, 3))
    b0 = min(n, _BLOCK)
    # per-block scratch, allocated once (fresh arrays this size are mapped and faulted in anew)
    G = np.empty((3, 3, b0))  # G[coordinate, corner, triangle]
    # the edge vectors' rows run x y z x y: the cross product's rotated rows are views, so it
    # takes three whole-block passes where it took nine row passes
    U, V = np.empty((5, b0)), np.empty((5, b0))
    C, S = np.empty((3, b0)), np.empty((3, b0))
    mul, sub, add = np.multiply, np.subtract, np.add
    for s in range(0, n, _BLOCK):
        sl = slice(s, s + _BLOCK)
        b = min(n, s + _BLOCK) - s
        g = G[:, :, :b]
        if rolled is None:
            idx = tt[:, sl]
        else:
            idx = IDX[:, :b]
            for k in range(3):
                idx[k] = rolled[sl, k - 1]  # corner k of t is rolled corner k - 1
        for k in range(3):
            np.take(vt[k], idx, out=g[k], mode="wrap")
        c0 = g[:, 0]
        u, v, cr, sq = U[:, :b], V[:, :b], C[:, :b], S[:, :b]
        sub(g[:, 1], c0, out=u[:3])
        u[3:] = u[:2]
        sub(g[:, 2], c0, out=v[:3])
        v[3:] = v[:2]
        # cr = u x v, as cross_rows forms it (row i: u[i+1] v[i+2] - u[i+2] v[i+1], the same roundings)
        mul(u[1:4], v[2:5], out=cr)
        mul(u[2:5], v[1:4], out=sq)
        sub(cr, sq, out=cr)
        # |cr| and (c0 - origin) . cr, summed as _dot does (rows in order: x + y, then + z)
        a = area2[sl]
        mul(cr, cr, out=sq)
        add.reduce(sq, axis=0, out=a)
        np.sqrt(a, out=a)
        sub(c0, origin[:, None], out=sq)
        mul(sq, cr, out=sq)
        add.reduce(sq, axis=0, out=six[sl])
        p = points[sl]
        if placement == "centroid":
            add.reduce(g, axis=1, out=p.T)  # corners summed in order, as a + b + c
        else:
            corners = np.stack([g[0], g[1], g[2]], axis=2)  # (3, b, 3)
            p[:] = _place_nodes(corners[0], corners[1], corners[2], placement)
    if placement == "centroid":
        points /= 3.0
    return area2, six, points


def _place_nodes(a, b, c, placement):
    """Node positions from the triangles' corner positions a, b, c (each (t, 3))."""
    if placement == "centroid":
        out = a + b
        out += c
        out /= 3.0
        return out
    if placement == "incenter":
        la = np.linalg.norm(b - c, axis=1)[:, None]
        lb = np.linalg.norm(c - a, axis=1)[:, None]
        lc = np.linalg.norm(a - b, axis=1)[:, None]
        return (la * a + lb * b + lc * c) / (la + lb + lc)
    # circumcenter (docs/MATH.md 2), falling back to the centroid on obtuse-degenerate cases
    e1, e2 = b - a, c - a
    w = np.cross(e1, e2)
    ww = np.einsum("ij,ij->i", w, w)[:, None]
    cc = a + np.cross(np.einsum("ij,ij->i", e1, e1)[:, None] * e2 - np.einsum("ij,ij->i", e2, e2)[:, None] * e1, w) / (
        2 * ww
    )
    return cc


def _check_boundary_duplicates(v, bverts, extent):
    """Refuse boundary vertices that coincide with another boundary vertex (unwelded seams)."""
    if len(bverts) < 2:
        return

    tol = max(COINCIDENT * extent, 1e-300)
    pairs = cKDTree(v[bverts]).query_pairs(tol, output_type="ndarray")
    if len(pairs):
        i, j = bverts[pairs[0, 0]], bverts[pairs[0, 1]]
        n_dup = len(np.unique(pairs.ravel()))
        raise MeshInputError(
            f"unwelded duplicate vertices: {n_dup} boundary vertices coincide with another "
            f"(first: vertices {min(i, j)} and {max(i, j)} at {_fmt(v[i])}); "
            "use the repair option (weld by distance)"
        )


def _check_outward(mesh: SimplexMesh, six_volumes, n_tri):
    """Closed components must enclose positive volume (outward normals).

    ``six_volumes[i]`` is six times the signed volume of the tetrahedron from
    a common origin to source triangle ``i`` (node ``i``).
    """
    k, lab = mesh.components()
    # closed components: no boundary node in them
    has_end = np.zeros(k, dtype=bool)
    if mesh.n_nodes > n_tri:
        has_end[lab[n_tri:]] = True
    if has_end.all():
        return
    vol = np.bincount(lab[:n_tri], weights=six_volumes, minlength=k) / 6.0
    neg = (vol <= 0) & ~has_end
    if neg.any():
        ci = int(np.flatnonzero(neg)[0])
        tri = int(np.flatnonzero(lab[:n_tri] == ci)[0])
        raise MeshInputError(
            f"normals point inward: {int(neg.sum())} closed components enclose negative volume "
            f"(first: the component of triangle {tri}, volume {vol[ci]:.6g}); "
            "use the repair option (make winding consistent) to flip them"
        )


def triangulate_polygons(face_offsets, face_vertices):
    """Fan-triangulate polygons given in compressed rows.

    Parameters
    ----------
    face_offsets : (f + 1,) int
    face_vertices : (k,) int

    Returns
    -------
    triangles : (k - 2 f, 3) int64
    polygon_of_triangle : (k - 2 f,) int64

    Raises
    ------
    MeshInputError
        A polygon with fewer than three vertices.
    """
    off = np.asarray(face_offsets, dtype=np.int64)
    fv = np.asarray(face_vertices, dtype=np.int64)
    sizes = np.diff(off)
    if (sizes < 3).any():
        j = int(np.flatnonzero(sizes < 3)[0])
        raise MeshInputError(f"polygons with fewer than three vertices: {int((sizes < 3).sum())} (first: polygon {j})")
    n_t = sizes - 2
    poly = np.repeat(np.arange(len(sizes)), n_t)
    k = np.arange(n_t.sum()) - np.repeat(np.cumsum(n_t) - n_t, n_t)
    base = off[:-1][poly]
    tris = np.stack([fv[base], fv[base + k + 1], fv[base + k + 2]], axis=1)
    return tris, poly


def from_polygons(points, face_offsets, face_vertices, edges=None) -> SimplexMesh:
    """Read a polygon mesh whose vertices all have degree 3 as a simplex mesh.

    Polygons are the faces; every cycle of the rotation that no polygon covers
    (a hole) becomes an end.

    Parameters
    ----------
    points : (n, 3) array-like of float
    face_offsets : (f + 1,) array-like of int
    face_vertices : (k,) array-like of int
        Polygons counter-clockwise from outside.
    edges : (3 n / 2, 2) array-like of int, optional
        All edges, each once (Blender's edge list). Needed when an edge lies
        between two holes; derived from the polygons otherwise.

    Returns
    -------
    SimplexMesh
        Node ``i`` is vertex ``i``; face ``j < f`` is polygon ``j``; ends follow.

    Raises
    ------
    MeshInputError
        A vertex whose degree is not 3, a vertex in no polygon, a repeated
        edge, polygons whose orientations disagree, a polygon that is not a
        cycle of the rotation.

    Notes
    -----
    Linear time, no sort with Blender's edges: each vertex's third neighbour
    is the sum of its neighbours less the two its first polygon corner names,
    and the polygons are checked against the rotation corner by corner.
    """
    p = _check_vertices(points)
    n = len(p)
    off = np.asarray(face_offsets, dtype=np.int64)
    fv = np.asarray(face_vertices, dtype=np.int64)
    if n == 0 or len(off) < 2:
        raise MeshInputError(f"mesh is empty: {n} vertices, {max(len(off) - 1, 0)} polygons")
    sizes = np.diff(off)
    if (sizes < 3).any():
        j = int(np.flatnonzero(sizes < 3)[0])
        raise MeshInputError(f"polygons with fewer than three vertices: {int((sizes < 3).sum())} (first: polygon {j})")
    if fv.min() < 0 or fv.max() >= n:
        raise MeshInputError(f"polygon vertex index out of range [0, {n})")
    n_poly = len(sizes)
    k = len(fv)
    poly = np.repeat(np.arange(n_poly), sizes)
    # position of each corner's successor and predecessor in its polygon (wrapping around)
    nxt_pos = np.arange(1, k + 1)
    nxt_pos[off[1:] - 1] = off[:-1]
    prv_pos = np.arange(-1, k - 1)
    prv_pos[off[:-1]] = off[1:] - 1
    nxt = fv.take(nxt_pos)
    prv = fv.take(prv_pos)
    if edges is None:
        # every edge of a polygon, each once (an edge between two polygons appears twice)
        lo = np.minimum(fv, nxt)
        key = np.unique(lo * n + (fv + nxt - lo))  # 1-D keys: far cheaper than np.unique(axis=0)
        e = np.stack([key // n, key % n], axis=1)
    else:
        e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if len(e) and (e.min() < 0 or e.max() >= n):
        raise MeshInputError(f"edge vertex index out of range [0, {n})")
    deg = np.bincount(e.ravel(), minlength=n)
    if (deg != 3).any():
        bad = np.flatnonzero(deg != 3)
        i = int(bad[0])
        raise MeshInputError(
            f"not a simplex mesh: {len(bad)} vertices do not have exactly 3 neighbours "
            f"(first: vertex {i} has {int(deg[i])} at {_fmt(p[i])})"
        )
    # the sum of each vertex's three neighbours (exact in float64 below 2**53)
    nbsum = np.bincount(e[:, 0], weights=e[:, 1], minlength=n)
    nbsum += np.bincount(e[:, 1], weights=e[:, 0], minlength=n)
    # rotation: at the corner of vertex v in a polygon, v's successor comes right before
    # its predecessor counter-clockwise (mesh.py: corner k lies between slots k and k+1)
    first_corner = np.full(n, -1, dtype=np.int64)
    first_corner[fv[::-1]] = np.arange(k)[::-1]
    none = first_corner < 0
    if none.any():
        i = int(np.flatnonzero(none)[0])
        raise MeshInputError(f"vertices in no polygon: {int(none.sum())} (first: vertex {i}); delete loose edges")
    a = nxt.take(first_corner)
    b = prv.take(first_corner)
    c = nbsum.astype(np.int64) - a - b
    bad = (a == b) | (c == a) | (c == b) | (c < 0) | (c >= n)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise MeshInputError(
            f"not a simplex mesh: {int(bad.sum())} vertices whose edges repeat or miss a polygon's side "
            f"(first: vertex {i} at {_fmt(p[i])}); merge repeated edges first"
        )
    neighbors = np.stack([a, b, c], axis=1).astype(np.int32)
    # every corner of every polygon must agree with that rotation: its successor in slot s,
    # its predecessor in slot s + 1
    r0, r1, r2 = (neighbors[:, s].take(fv) for s in range(3))
    in0, in1 = r0 == nxt, r1 == nxt
    slot = np.where(in0, 0, np.where(in1, 1, 2))
    want_prv = np.where(in0, r1, np.where(in1, r2, r0))
    ok = (in0 | in1 | (r2 == nxt)) & (want_prv == prv)
    if not ok.all():
        j = int(np.flatnonzero(~ok)[0])
        raise MeshInputError(
            f"polygons disagree on orientation: {int((~ok).sum())} polygon corners "
            f"(first: vertex {int(fv[j])} in polygon {int(poly[j])}); recalculate normals first"
        )
    flat_corner = 3 * fv + slot
    labels = np.full(3 * n, -1, dtype=np.int64)
    labels[flat_corner] = poly
    back = back_slots(neighbors)
    nxt_c = next_corners(neighbors, back)
    # each polygon must be exactly one cycle of the rotation: each corner's successor is
    # the corner of the polygon's next vertex, and no two polygons claim one corner
    if not ((nxt_c.take(flat_corner) == flat_corner.take(nxt_pos)).all() and (labels.take(flat_corner) == poly).all()):
        raise MeshInputError("polygons are not faces of the rotation: a polygon does not close up around its vertices")
    free = np.flatnonzero(labels < 0)
    n_ends = 0
    if len(free):
        # the corners no polygon covers are closed under the rotation: their cycles are the ends
        where = np.full(3 * n, -1, dtype=np.int64)
        where[free] = np.arange(len(free))
        ends = _label_cycles(where.take(nxt_c.take(free)))  # numbered by first corner
        labels[free] = n_poly + ends
        n_ends = int(ends.max()) + 1
    face_is_end = np.zeros(n_poly + n_ends, dtype=bool)
    face_is_end[n_poly:] = True
    mesh = SimplexMesh(p, neighbors, labels.reshape(n, 3), face_is_end)
    mesh._cache["back"] = back
    return mesh


def to_polygons(mesh: SimplexMesh, copy: bool = True):
    """The non-end faces as polygons (what Blender shows; ends are holes).

    ``copy=False`` may return the mesh's own arrays (for a caller that only
    reads them, such as a write to Blender).

    Returns
    -------
    points : (n, 3) float64
    face_offsets : (g + 1,) int32
    face_vertices : (k,) int32
    face_ids : (g,) int32
        The simplex face each polygon is.
    """
    off = mesh.face_offsets
    fv = mesh.face_vertices
    keep = ~mesh.face_is_end
    if keep.all():
        if not copy:
            return mesh.points, off, fv, np.arange(mesh.n_faces, dtype=np.int32)
        return mesh.points.copy(), off.copy(), fv.copy(), np.arange(mesh.n_faces, dtype=np.int32)
    sizes = np.diff(off)
    keep_corner = np.repeat(keep, sizes)
    new_off = np.zeros(int(keep.sum()) + 1, dtype=np.int32)
    np.cumsum(sizes[keep], out=new_off[1:])
    points = mesh.points.copy() if copy else mesh.points
    return points, new_off, fv[keep_corner], np.flatnonzero(keep).astype(np.int32)


def to_polygon_edges(mesh: SimplexMesh):
    """Every edge once, and the edge of every polygon corner of :func:`to_polygons`.

    Handing these to Blender (``.edge_verts``, ``.corner_edge``) spares it the
    edge hashing of ``mesh.update(calc_edges=True)``.

    Returns
    -------
    edges : (3 n / 2, 2) int32
        Every edge once. For a mesh fresh from :func:`from_triangles` with
        ``edge_ids`` (and no loose source edges), dual edge ``j`` crosses source
        edge ``j`` and the boundary loops' edges follow; otherwise the order of
        :attr:`SimplexMesh.edges` (smaller node first).
    corner_edges : (k,) int32
        For corner ``c`` of the polygons (``to_polygons``' ``face_vertices``
        order), the edge from its node to the next node of its polygon.
    """
    cached = mesh._cache.get("dart_edges")
    if cached is not None and "polygon_corner_edges" in mesh._cache:  # made by from_triangles
        return cached[0], mesh._cache["polygon_corner_edges"]
    if cached is not None:
        edges, dart_edge = cached
    else:
        edges, dart_edge = mesh.edges, _dart_edges(mesh)
    corners = mesh._faces()[1]  # flat corner ids 3 i + k, face after face
    keep = ~mesh.face_is_end
    if not keep.all():
        corners = corners[np.repeat(keep, mesh.face_sizes)]
    # walking a face from corner (i, k) goes to neighbors[i, k]: the corner's edge is dart (i, k)
    return edges, dart_edge.take(corners)


def _dart_edges(mesh: SimplexMesh) -> np.ndarray:
    """(3 n,) int32: the :attr:`SimplexMesh.edges` row of every dart ``3 i + k``."""
    n = mesh.n_nodes
    j = mesh.neighbors.ravel()
    # dart (i, k) runs from i to j = neighbors[i, k]; it is the edge's first dart when i < j
    fwd = np.repeat(np.arange(n, dtype=np.int32), 3) < j
    dart_edge = np.cumsum(fwd, dtype=np.int32)
    dart_edge -= 1  # a forward dart's edge number (edges numbered in dart order)
    # the reverse dart (i, k) takes the number of its partner (j, back[i, k])
    partner = j * 3  # int32: 3 n < 2**31 for any mesh Blender holds
    partner += mesh.back.ravel()
    np.copyto(dart_edge, dart_edge.take(partner), where=~fwd)
    return dart_edge


def face_centers(mesh: SimplexMesh, method: str = "sphere", points=None) -> np.ndarray:
    """A centre point for every face.

    Parameters
    ----------
    method : {"centroid", "sphere", "inverse"}
        ``centroid``: mean of the face's nodes (the paper; lies below a curved
        surface, so fans and duals made from it shrink).
        ``sphere``: the centroid lifted along the face normal by the sagitta of
        the sphere of the face nodes' mean curvature (local, no shrinkage on a
        sphere).
        ``inverse``: the least-squares inverse of the dual: positions whose
        triangle centroids (edge midpoints for boundary nodes) are the nodes.
        Exact for a dual made with centroid placement.

    Returns
    -------
    (f, 3) float64
        Centres of every face, ends included (for ``inverse`` the ends get
        their centroid).
    """
    p = mesh.points if points is None else np.asarray(points, dtype=np.float64)
    cen = face_centroids(p, mesh.face_offsets, mesh.face_vertices)
    if method == "centroid":
        return cen
    if method == "sphere":
        off, fv = mesh.face_offsets, mesh.face_vertices
        sizes = np.diff(off)
        # each corner's next corner in its face (the last wraps to the first)
        nxt = np.arange(1, len(fv) + 1)
        nxt[off[1:] - 1] = off[:-1]
        # corners relative to their face's centroid, coordinates as rows (take, not fancy indexing)
        rel = np.ascontiguousarray(p.T).take(fv, axis=1)
        rel -= np.repeat(np.ascontiguousarray(cen.T), sizes, axis=1)
        # Newell normal of each face
        nrm = np.add.reduceat(cross_rows(rel, rel.take(nxt, axis=1)), off[:-1], axis=1).T
        nlen = np.linalg.norm(nrm, axis=1)
        nrm = nrm / np.where(nlen > 0, nlen, 1.0)[:, None]
        rho2 = np.add.reduceat(_dot(rel, rel), off[:-1]) / sizes
        hcurv = local_geometry(p, mesh.neighbors).mean_curvature
        hf = np.add.reduceat(np.nan_to_num(hcurv.take(fv)), off[:-1]) / sizes
        with np.errstate(divide="ignore", invalid="ignore"):
            R = 1.0 / np.abs(hf)
            sag = np.where(np.abs(hf) > 0, R - np.sqrt(np.maximum(R * R - rho2, 0.0)), 0.0)
        sag = np.nan_to_num(sag) * np.sign(hf)
        return cen + sag[:, None] * nrm
    if method == "inverse":
        return _inverse_centers(mesh, p, cen)
    raise MeshInputError(f"unknown face centre method {method!r}; choose one of {', '.join(CENTER_METHODS)}")


class _Settled(Exception):
    """Raised from a CG callback to stop once the least-squares fit has settled."""


def _inverse_centers(
    mesh,
    p,
    cen,
    reg: float = 1e-9,
    rtol: float = 1e-10,
    maxiter: int = 5000,
    check_every: int = 20,
    settle: float = 1e-4,
):
    """Least-squares face positions whose node averages reproduce the nodes.

    Solves ``min |A c - P|^2 + reg |c - c0|^2`` where row i of A averages the
    non-end faces at node i's corners and ``c0`` are the face centroids. The
    small Tikhonov term picks the centroid-nearest solution where A is rank
    deficient (3-colourable triangulations) and keeps the system positive
    definite. The normal equations are solved by scipy's Jacobi-preconditioned
    conjugate gradients started from the centroids, one coordinate at a time:
    a direct factorisation fills in badly on these matrices (minutes and
    gigabytes at 160k faces); CG takes a few hundred sparse products.

    CG stops at ``rtol`` (an exact dual: the source comes back to 1e-7), or
    once the fit itself has settled: ``|A c - P|^2`` fell by less than
    ``settle`` of itself over the last ``check_every`` iterations. Noisy or
    deformed nodes have no exact inverse; the iterations after that only
    resolve near-null modes (the alternating patterns that average to zero
    around every node), which amplify the noise and cost thousands of
    iterations. Stopping there is the usual CG regularisation: a smoother
    result within 0.02 % of the optimal fit, 10 times sooner at 327k nodes.
    """

    # solve about the mesh's middle: CG's tolerances are relative to the right-hand side, which
    # a mesh far from the origin would fill with its offset (a sphere at 4e6 came back 5e-3 off)
    origin = 0.5 * (p.min(axis=0) + p.max(axis=0)) if len(p) else np.zeros(3)
    p = p - origin
    cen = cen - origin
    cf = mesh.corner_faces
    f = mesh.n_faces
    real = ~mesh.face_is_end[cf]  # (n, 3)
    cnt = real.sum(axis=1)
    rows_ok = cnt > 0
    w = np.where(real, 1.0 / np.maximum(cnt, 1)[:, None], 0.0)
    r = np.repeat(np.arange(mesh.n_nodes), 3)
    A = csr_matrix((w.ravel(), (r, cf.ravel())), shape=(mesh.n_nodes, f))
    A = A[rows_ok]
    AtA = (A.T @ A).tocsr()
    scale = AtA.diagonal().mean()
    M = (AtA + reg * scale * identity(f, format="csr")).tocsr()
    target = p[rows_ok]
    rhs = A.T @ target + reg * scale * cen
    jacobi = diags(1.0 / M.diagonal())
    out = np.empty_like(cen)
    for k in range(3):
        state = {"it": 0, "fit": None, "x": None}

        def watch(xk, k=k, state=state):
            state["it"] += 1
            if state["it"] % check_every:
                return
            res = A @ xk - target[:, k]
            fit = float(res @ res)
            if state["fit"] is not None and state["fit"] - fit <= settle * state["fit"]:
                state["x"] = xk.copy()
                raise _Settled
            state["fit"] = fit

        try:
            out[:, k], _ = cg(M, rhs[:, k], x0=cen[:, k], rtol=rtol, maxiter=maxiter, M=jacobi, callback=watch)
        except _Settled:
            out[:, k] = state["x"]
    out[mesh.face_is_end] = cen[mesh.face_is_end]
    return out + origin


def to_triangles(mesh: SimplexMesh, centers: str = "sphere"):
    """Render a simplex mesh as triangles: a fan from each face's centre.

    Parameters
    ----------
    centers : {"centroid", "sphere", "inverse"}
        See :func:`face_centers`. ``centroid`` is the paper's method; it
        flattens the shape slightly.

    Returns
    -------
    vertices : (n + g, 3) float64
        The nodes, then one centre per non-end face.
    triangles : (k, 3) int64
        ``(centre, v_i, v_i+1)`` for every non-end face, counter-clockwise.
    """
    c = face_centers(mesh, centers)
    keep = ~mesh.face_is_end
    corners, fid = fan_triangles(mesh.face_offsets, mesh.face_vertices, keep)
    center_index = np.cumsum(keep) - 1 + mesh.n_nodes
    tris = np.stack([center_index[fid], corners[:, 0], corners[:, 1]], axis=1)
    verts = np.concatenate([mesh.points, c[keep]])
    return verts, tris


def to_triangulation(mesh: SimplexMesh, centers: str = "inverse"):
    """The dual of a simplex mesh: a triangle per node, a vertex per non-end face.

    Nodes that touch an end (the boundary-edge nodes of an open mesh) make no
    triangle. With ``centers="inverse"`` this undoes :func:`from_triangles`
    exactly (centroid placement): same triangles, same positions to round-off.

    Returns
    -------
    vertices : (g, 3) float64
    triangles : (t, 3) int64
        Vertex ``j`` is the ``j``-th non-end face.
    """
    c = face_centers(mesh, centers)
    keep = ~mesh.face_is_end
    remap = np.cumsum(keep) - 1
    cf = mesh.corner_faces
    whole = keep[cf].all(axis=1)
    # corner k sits at triangle vertex k+1 (from_triangles), so vertex order is corners 2, 0, 1
    tris = remap[cf[whole][:, [2, 0, 1]]]
    return c[keep], tris.astype(np.int64)
