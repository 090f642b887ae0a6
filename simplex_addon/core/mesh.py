"""The simplex mesh data structure.

A simplex mesh is stored as a *rotation system*: every node ``i`` has exactly
three neighbours ``neighbors[i] = (N1, N2, N3)``, ordered counter-clockwise
seen from outside, so that ``normalize((P_N2 - P_N1) x (P_N3 - P_N1))`` points
out (docs/MATH.md 1).

The faces follow from that order alone. Node ``i`` has three *corners*;
corner ``k`` lies between neighbour slots ``k`` and ``(k + 1) % 3``. Walking a
face counter-clockwise from corner ``(i, k)`` leads to node
``j = neighbors[i, k]`` at its corner ``(s + 2) % 3``, where ``s`` is the slot
of ``i`` among ``j``'s neighbours. ``corner_faces[i, k]`` names the face each
corner belongs to, which gives faces stable ids that local edits can keep
(a face split relabels the corners of one face; nothing else changes).

The compressed-row view of the faces (``face_offsets``, ``face_vertices``,
the layout of Blender's ``loop_start`` and ``.corner_vert``) is derived from
the corners on demand, in O(n) vectorised work, and cached until the next edit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

try:
    # scipy's labelling of an undirected graph given its rows and its transpose's: the neighbour
    # rows are symmetric, so they are both, and the public call's transpose (or its strong
    # components' bookkeeping) is not needed. Private: fall back on the public call without it.
    from scipy.sparse.csgraph._traversal import _connected_components_undirected as _components_undirected
except ImportError:  # pragma: no cover - every scipy since 0.11 has it
    _components_undirected = None

from .errors import TopologyError
from .geometry import component_volumes

__all__ = ["SimplexMesh", "next_corners", "back_slots", "face_starts", "trace_faces", "MeshCounts"]


def back_slots(neighbors: np.ndarray) -> np.ndarray:
    """Slot of each node in each of its neighbours' rows.

    Parameters
    ----------
    neighbors : (n, 3) int32

    Returns
    -------
    (n, 3) int32
        ``s = back[i, k]`` satisfies ``neighbors[neighbors[i, k], s] == i``.
        Where the relation is not symmetric the value is ``-1``.
    """
    n = len(neighbors)
    nb = neighbors.ravel()
    me = np.repeat(np.arange(n, dtype=neighbors.dtype), 3)
    # column s of the neighbours' rows, one column at a time (take: no (n, 3, 3) temporary)
    at0, at1, at2 = (neighbors[:, s].take(nb) == me for s in range(3))
    back = np.where(at0, 0, np.where(at1, 1, np.where(at2, 2, -1))).astype(np.int32)
    return back.reshape(n, 3)


def next_corners(neighbors: np.ndarray, back: np.ndarray | None = None) -> np.ndarray:
    """The counter-clockwise successor of every corner, as flat corner ids.

    Corner ``(i, k)`` has flat id ``3 i + k``. Its successor along its face is
    ``(neighbors[i, k], (back[i, k] + 2) % 3)``.

    Returns
    -------
    (3 n,) int32 (int64 above 715 million nodes)
    """
    if back is None:
        back = back_slots(neighbors)
    dtype = np.int32 if 3 * len(neighbors) < 2**31 else np.int64
    out = neighbors.astype(dtype).ravel()
    out *= 3
    out += _PREV_SLOT.astype(dtype).take(back.ravel())  # (s + 2) % 3 by table: no modulo
    return out


_PREV_SLOT = np.array([2, 0, 1], dtype=np.int32)


def face_walk(mesh) -> tuple:
    """The faces' corners in one flat walk: ``(offsets, nodes, sizes, face, next)``, all int64.

    ``nodes[offsets[f]:offsets[f + 1]]`` is face ``f``'s ring (``mesh.face_vertices``), ``face[c]``
    the face of corner ``c`` and ``next[c]`` the corner after ``c`` round its face (the last back to
    the first), so ``p[nodes], p[nodes[next]]`` are every face's edges in order.
    """
    off = np.asarray(mesh.face_offsets, dtype=np.int64)
    fv = np.asarray(mesh.face_vertices, dtype=np.int64)
    sizes = np.diff(off)
    fo = np.repeat(np.arange(len(sizes)), sizes)
    nxt = np.arange(1, len(fv) + 1)
    nxt[off[1:] - 1] = off[:-1]
    return off, fv, sizes, fo, nxt


def face_starts(labels: np.ndarray, n_faces: int, dtype) -> np.ndarray:
    """Where :func:`trace_faces` starts each face: the last corner with its label.

    Returns
    -------
    (n_faces,) ``dtype``
        ``first[labels] = arange(len(labels))``.
    """
    first = np.empty(n_faces, dtype=dtype)
    # intp indices: numpy's own cast of int32 ones takes longer
    first[labels.astype(np.intp, copy=False)] = np.arange(len(labels), dtype=dtype)
    return first


def trace_faces(
    next_corner: np.ndarray,
    labels: np.ndarray,
    n_faces: int,
    trust_labels: bool = False,
    sizes: np.ndarray | None = None,
    first: np.ndarray | None = None,
):
    """Order the corners of every face into compressed rows.

    Parameters
    ----------
    next_corner : (3 n,) int
        Successor of each corner (see :func:`next_corners`).
    labels : (3 n,) int32
        Face id of each corner, in ``[0, n_faces)``.
    n_faces : int
    trust_labels : bool
        The caller guarantees that a corner and its successor always have the
        same label (true of a dual built from consistently paired triangles);
        only the one-cycle-per-face condition is checked then.
    sizes : (n_faces,) int, optional
        ``np.bincount(labels, minlength=n_faces)`` if the caller has it.
    first : (n_faces,) int, the dtype of ``next_corner``, optional
        Each face's starting corner if the caller has it: the last corner with the face's label,
        ``first[labels] = arange(len(labels))`` (read, not modified).

    Returns
    -------
    face_offsets : (n_faces + 1,) int32
    face_corners : (3 n,) int, the dtype of ``next_corner``
        Flat corner ids, face after face, each face in counter-clockwise
        order starting from an arbitrary corner.
    consistent : bool
        False if a walk left its face or did not visit all the face's corners
        exactly once before closing (the labels are not the faces' cycles).
    """
    if sizes is None:
        sizes = np.bincount(labels, minlength=n_faces)
    dtype = next_corner.dtype
    offsets = np.zeros(n_faces + 1, dtype=np.int64)
    np.cumsum(sizes, out=offsets[1:])
    face_corners = np.empty(len(labels), dtype=dtype)
    if n_faces == 0:
        return offsets.astype(np.int32), face_corners, True
    if first is None:
        first = face_starts(labels, n_faces, dtype)
    consistent = True
    # Walk all faces a step at a time. While every face is still walking, the
    # write positions are the face starts plus the step (in order: cache
    # friendly); past the smallest face, only the faces still open walk.
    faces = None  # None: all faces
    cur = first.copy()
    pos = offsets[:-1].copy()
    head = first
    min_size, max_size = int(sizes.min()), int(sizes.max())
    # every successor a corner: the takes need no bounds test ("wrap" skips it, and the
    # conversion of the int32 indices it makes on every call); else numpy's checks as ever
    h = len(next_corner)
    in_range = h == len(labels) and 0 <= int(next_corner.min()) and int(next_corner.max()) < h
    mode = "wrap" if in_range else "raise"
    for step in range(max_size):
        if step >= min_size:
            keep = sizes[faces] > step if faces is not None else sizes > step
            if not keep.all():
                done = ~keep
                if consistent and not np.array_equal(cur[done], head[done]):
                    consistent = False  # a finished walk is not back where it began
                faces = np.flatnonzero(keep) if faces is None else faces[keep]
                cur, pos, head = cur[keep], pos[keep], head[keep]
        if step and consistent and (cur == head).any():
            consistent = False  # a walk closed before it met all its face's corners
        face_corners[pos] = cur
        pos += 1
        cur = next_corner.take(cur, mode=mode)
    # every walk still open must be back where it began
    if not np.array_equal(cur, head):
        consistent = False
    if (
        consistent
        and not trust_labels
        and not np.array_equal(labels[face_corners], np.repeat(np.arange(n_faces), sizes))
    ):
        consistent = False
    return offsets.astype(np.int32), face_corners, consistent


def _label_components_public(neighbors: np.ndarray) -> tuple[int, np.ndarray]:
    """:func:`_label_components` through scipy's public ``connected_components``."""
    n = len(neighbors)
    # the neighbour rows are already a symmetric adjacency list: CSR as is
    g = csr_matrix(
        # float64 data: scipy's csgraph converts anything else first (a copy)
        (np.ones(3 * n), neighbors.ravel(), np.arange(0, 3 * n + 1, 3, dtype=neighbors.dtype)),
        shape=(n, n),
    )
    # the graph is symmetric: strong components are the components, and
    # directed=True spares scipy a transpose
    k, lab = connected_components(g, directed=True, connection="strong")
    return int(k), lab.astype(np.int32)


def _label_components(neighbors: np.ndarray) -> tuple[int, np.ndarray]:
    """``(k, labels)``: the components of the node graph of (n >= 1, 3) int32 neighbour rows.

    Labels are numbered in order of each component's first node, as scipy's public call
    numbers them (``test_convert_equivalence`` holds the two to the same labels). The rows
    are symmetric, so they serve as the graph as they are. A mesh is mostly one piece: one
    breadth-first sweep from node 0 (public) says so when it reaches every node (0.8 of the
    undirected labelling's time at 327,680 nodes). Otherwise scipy's undirected labelling, run
    with the rows as the graph and as its transpose (private, 0.4 of the strong-components
    call's time), or that public call.
    """
    nb = neighbors.ravel()
    n = len(neighbors)
    if (
        nb.dtype != np.int32
        or not nb.flags.c_contiguous
        # scipy's traversals read whatever index they are given: rows out of range go the old way
        or int(nb.min()) < 0
        or int(nb.max()) >= n
    ):
        return _label_components_public(neighbors)
    indptr = np.arange(0, len(nb) + 1, 3, dtype=np.int32)
    # float64 data (scipy's csgraph converts anything else first, a copy), which the sweep does not
    # read: one value seen through a zero stride, not 3 n ones written out
    g = csr_matrix((np.broadcast_to(np.float64(1.0), nb.shape), nb, indptr), shape=(n, n))
    if len(breadth_first_order(g, 0, directed=True, return_predecessors=False)) == n:
        return 1, np.zeros(n, dtype=np.int32)
    if _components_undirected is None:  # pragma: no cover - every scipy since 0.11 has it
        return _label_components_public(neighbors)
    labels = np.empty(n, dtype=np.int32)
    try:
        k = _components_undirected(nb, indptr, nb, indptr, labels)
    except (TypeError, ValueError):  # pragma: no cover - a scipy whose private signature changed
        return _label_components_public(neighbors)
    return int(k), labels


@dataclass(frozen=True)
class MeshCounts:
    """Counts of a simplex mesh (all faces, ends included)."""

    n_nodes: int
    n_edges: int
    n_faces: int
    n_ends: int
    n_components: int
    euler_characteristic: int
    genus: int


class SimplexMesh:
    """A simplex mesh: 3-connected nodes, faces of any size, some faces ends.

    Parameters
    ----------
    points : (n, 3) array-like of float
        Node positions.
    neighbors : (n, 3) array-like of int
        Three distinct neighbours per node, counter-clockwise seen from
        outside.
    corner_faces : (n, 3) array-like of int, optional
        Face id of each corner (corner ``k`` of node ``i`` lies between
        neighbour slots ``k`` and ``k + 1``). Derived from the rotation if
        omitted (faces then numbered in order of their first corner).
    face_is_end : (f,) array-like of bool, optional
        Which faces are ends (holes). None by default.

    Notes
    -----
    The arrays are owned by the mesh (copied on construction). Positions may be
    changed in place through :attr:`points`; topology edits must go through
    methods that call :meth:`_topology_changed` so cached views are dropped.
    """

    def __init__(self, points, neighbors, corner_faces=None, face_is_end=None):
        self.points = np.array(points, dtype=np.float64, order="C", copy=True).reshape(-1, 3)
        self.neighbors = np.array(neighbors, dtype=np.int32, order="C", copy=True).reshape(-1, 3)
        if len(self.points) != len(self.neighbors):
            raise TopologyError(
                f"points and neighbors disagree: {len(self.points)} points, {len(self.neighbors)} neighbour rows"
            )
        self._cache: dict = {}
        if corner_faces is None:
            self._check_neighbors()
            corner_faces = _label_cycles(next_corners(self.neighbors)).reshape(-1, 3)
        self.corner_faces = np.array(corner_faces, dtype=np.int32, order="C", copy=True).reshape(-1, 3)
        n_faces = int(self.corner_faces.max()) + 1 if self.corner_faces.size else 0
        if face_is_end is None:
            face_is_end = np.zeros(n_faces, dtype=bool)
        self.face_is_end = np.array(face_is_end, dtype=bool, copy=True).ravel()

    # ------------------------------------------------------------------ counts
    @property
    def n_nodes(self) -> int:
        return len(self.points)

    @property
    def n_edges(self) -> int:
        return 3 * len(self.points) // 2

    @property
    def n_faces(self) -> int:
        return len(self.face_is_end)

    @property
    def n_ends(self) -> int:
        return int(self.face_is_end.sum())

    def _topology_changed(self) -> None:
        """Drop cached views after an edit of neighbors / corner_faces."""
        self._cache.clear()

    # ------------------------------------------------------------ derived views
    @property
    def back(self) -> np.ndarray:
        """(n, 3) int32: slot of node i in the row of ``neighbors[i, k]``."""
        if "back" not in self._cache:
            self._cache["back"] = back_slots(self.neighbors)
        return self._cache["back"]

    def _faces(self):
        if "faces" not in self._cache:
            nxt = next_corners(self.neighbors, self.back)
            offsets, corners, ok = trace_faces(nxt, self.corner_faces.ravel(), self.n_faces)
            self._cache["faces"] = (offsets, corners, ok)
        return self._cache["faces"]

    @property
    def face_offsets(self) -> np.ndarray:
        """(f + 1,) int32: start of each face in :attr:`face_vertices`."""
        return self._faces()[0]

    @property
    def face_vertices(self) -> np.ndarray:
        """(k,) int32: nodes of every face, counter-clockwise from outside."""
        if "face_vertices" not in self._cache:
            self._cache["face_vertices"] = (self._faces()[1] // 3).astype(np.int32, copy=False)
        return self._cache["face_vertices"]

    @property
    def face_sizes(self) -> np.ndarray:
        """(f,) int32: number of nodes of each face."""
        return np.diff(self.face_offsets)

    @property
    def edges(self) -> np.ndarray:
        """(3 n / 2, 2) int32: every edge once, smaller node first."""
        if "edges" not in self._cache:
            i = np.repeat(np.arange(self.n_nodes, dtype=np.int32), 3)
            j = self.neighbors.ravel()
            keep = i < j
            edges = np.empty((int(np.count_nonzero(keep)), 2), dtype=np.int32)
            np.compress(keep, i, out=edges[:, 0])
            np.compress(keep, j, out=edges[:, 1])
            self._cache["edges"] = edges
        return self._cache["edges"]

    def components(self) -> tuple[int, np.ndarray]:
        """Connected components of the node graph.

        Returns
        -------
        n_components : int
        labels : (n,) int32
        """
        if "components" not in self._cache:
            n = self.n_nodes
            if n == 0:
                self._cache["components"] = (0, np.zeros(0, dtype=np.int32))
            else:
                self._cache["components"] = _label_components(self.neighbors)
        return self._cache["components"]

    def genus_per_component(self) -> np.ndarray:
        """(c,) int64: genus of each connected component, ends counted as faces.

        Euler's relation for a closed simplex mesh: ``F - n/2 = 2 (1 - g)``.
        """
        k, lab = self.components()
        nodes = np.bincount(lab, minlength=k)
        first_node = self.face_vertices[self.face_offsets[:-1]]
        faces = np.bincount(lab[first_node], minlength=k)
        chi = faces - nodes // 2
        return (2 - chi) // 2

    @property
    def counts(self) -> MeshCounts:
        k, _ = self.components()
        chi = self.n_faces - self.n_edges + self.n_nodes
        return MeshCounts(
            n_nodes=self.n_nodes,
            n_edges=self.n_edges,
            n_faces=self.n_faces,
            n_ends=self.n_ends,
            n_components=k,
            euler_characteristic=int(chi),
            # each component is a closed orientable surface (ends count as faces), so the
            # genera sum to k - chi / 2: no per-component pass needed
            genus=int(k - chi // 2) if k else 0,
        )

    @property
    def genus(self) -> int:
        return self.counts.genus

    def copy(self) -> SimplexMesh:
        return SimplexMesh(self.points, self.neighbors, self.corner_faces, self.face_is_end)

    def __repr__(self) -> str:
        c = self.counts
        return (
            f"SimplexMesh({c.n_nodes} nodes, {c.n_faces} faces, {c.n_ends} ends, "
            f"{c.n_components} components, genus {c.genus})"
        )

    # -------------------------------------------------------------- validation
    def _check_neighbors(self) -> None:
        nb = self.neighbors
        n = len(nb)
        if n == 0:
            raise TopologyError("simplex mesh is empty: 0 nodes")
        bad = (nb < 0) | (nb >= n)
        if bad.any():
            i = int(np.flatnonzero(bad.any(axis=1))[0])
            raise TopologyError(
                f"neighbour index out of range: {int(bad.sum())} entries outside [0, {n}) "
                f"(first: node {i} has neighbours {nb[i].tolist()})"
            )
        selfloop = nb == np.arange(n)[:, None]
        if selfloop.any():
            i = int(np.flatnonzero(selfloop.any(axis=1))[0])
            raise TopologyError(f"node is its own neighbour: {int(selfloop.any(axis=1).sum())} nodes (first: node {i})")
        rep = (nb[:, 0] == nb[:, 1]) | (nb[:, 1] == nb[:, 2]) | (nb[:, 0] == nb[:, 2])
        if rep.any():
            i = int(np.flatnonzero(rep)[0])
            raise TopologyError(
                f"node has a repeated neighbour (degree below 3): {int(rep.sum())} nodes "
                f"(first: node {i} with neighbours {nb[i].tolist()})"
            )
        back = back_slots(nb)
        asym = back < 0
        if asym.any():
            i, k = np.argwhere(asym)[0]
            raise TopologyError(
                f"neighbour relation is not symmetric: {int(asym.sum())} one-way links "
                f"(first: node {int(nb[i, k])} is a neighbour of node {int(i)}, not the reverse)"
            )
        if n % 2:
            raise TopologyError(f"a 3-regular graph has an even number of nodes; this one has {n}")

    def validate(self, check_orientation: bool = True) -> SimplexMesh:
        """Check every invariant; raise :class:`TopologyError` on the first broken one.

        Checks: finite positions; three distinct, in-range neighbours per node;
        a symmetric neighbour relation; every face id's corners forming exactly
        one cycle of the rotation with at least three nodes; ``face_is_end``
        sized to the faces; and (``check_orientation``) outward normals, i.e.
        a positive enclosed volume for every component, ends closed by fans.

        Returns
        -------
        SimplexMesh
            ``self``, so ``mesh.validate().counts`` reads well.

        Raises
        ------
        TopologyError
        """
        if not np.isfinite(self.points).all():
            bad = ~np.isfinite(self.points).all(axis=1)
            raise TopologyError(
                f"node positions are not finite: {int(bad.sum())} nodes (first: node {int(np.flatnonzero(bad)[0])})"
            )
        self._check_neighbors()
        cf = self.corner_faces
        if cf.shape != self.neighbors.shape:
            raise TopologyError(f"corner_faces has shape {cf.shape}, expected {self.neighbors.shape}")
        f = self.n_faces
        if cf.min() < 0 or cf.max() >= f:
            raise TopologyError(
                f"corner face ids outside [0, {f}): {int(((cf < 0) | (cf >= f)).sum())} corners "
                f"(face_is_end has {f} entries)"
            )
        sizes = np.bincount(cf.ravel(), minlength=f)
        if (sizes == 0).any():
            j = int(np.flatnonzero(sizes == 0)[0])
            raise TopologyError(f"face ids with no corner: {int((sizes == 0).sum())} faces (first: face {j})")
        nxt = next_corners(self.neighbors, self.back)
        flat = cf.ravel()
        leave = flat[nxt] != flat
        if leave.any():
            c = int(np.flatnonzero(leave)[0])
            raise TopologyError(
                f"face labels do not follow the rotation: {int(leave.sum())} corners whose successor "
                f"has another face id (first: node {c // 3} corner {c % 3}, face {int(flat[c])} -> "
                f"{int(flat[nxt[c]])})"
            )
        _, _, ok = self._faces()
        if not ok:
            n_cycles = int(_label_cycles(nxt).max()) + 1
            raise TopologyError(f"a face id covers several corner cycles: {n_cycles} cycles for {f} face ids")
        small = sizes < 3
        if small.any():
            j = int(np.flatnonzero(small)[0])
            raise TopologyError(
                f"faces with fewer than 3 nodes: {int(small.sum())} (first: face {j} with {int(sizes[j])})"
            )
        if check_orientation:
            vols = component_volumes(self)
            # an open component's capped volume can be ~0 (a flat disk): only closed
            # components (no end face) have an orientation the volume can judge
            k, lab = self.components()
            has_end = np.zeros(k, dtype=bool)
            end_nodes = self.face_vertices[np.repeat(self.face_is_end, self.face_sizes)]
            has_end[lab[end_nodes]] = True
            neg = (vols <= 0) & ~has_end
            if neg.any():
                c = int(np.flatnonzero(neg)[0])
                _, lab = self.components()
                node = int(np.flatnonzero(lab == c)[0])
                raise TopologyError(
                    f"normals point inward: {int(neg.sum())} of {len(vols)} components have "
                    f"non-positive volume (first: component {c} containing node {node}, "
                    f"volume {vols[c]:.6g})"
                )
        return self


def _label_cycles(next_corner: np.ndarray) -> np.ndarray:
    """Label the cycles of a permutation of corners, numbered by first corner.

    Returns
    -------
    (len(next_corner),) int32
    """
    m = len(next_corner)
    g = coo_matrix((np.ones(m, dtype=np.int8), (np.arange(m), next_corner)), shape=(m, m))
    _, lab = connected_components(g, directed=True, connection="weak")
    # renumber in order of first appearance so the labelling is deterministic
    _, first = np.unique(lab, return_index=True)
    rank = np.empty(len(first), dtype=np.int32)
    rank[np.argsort(first)] = np.arange(len(first), dtype=np.int32)
    return rank[lab]
