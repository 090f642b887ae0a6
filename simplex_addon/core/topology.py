"""Topology operators T1..T6 on an editable simplex mesh (SIMPLEX_MATH.md 1, 6).

:class:`MeshEditor` holds the mesh in capacity-backed arrays (doubled when
full) with tombstones for deleted nodes and faces, so every operator is a
local edit: O(size of the faces it touches), never a rebuild. Dead ids are
never handed out again by fresh allocations, which makes every id stable
under a recorded sequence; an inverse operator may *resurrect* the exact
ids its forward operator deleted, so undoing a transformation gives back
the original arrays, not just an isomorphic mesh. :meth:`MeshEditor.to_mesh`
compacts once at the end and returns a :class:`SimplexMesh` plus an
:class:`IdMap` from the ids before to the ids after.

Conventions (mesh.py): corner ``k`` of node ``i`` lies between neighbour
slots ``k`` and ``k + 1``; walking a face counter-clockwise from corner
``(i, k)`` goes to ``neighbors[i, k]``. So at the corner of ``i`` in face
``f``, slot ``k`` holds ``i``'s successor in ``f`` and slot ``k + 1`` its
predecessor.

Operators
---------
- **T1** :meth:`MeshEditor.remove_edge` ``(A, B)``: delete A and B; A's two
  other neighbours are linked together, and B's. The two faces along A-B
  merge, the faces at A's and B's far corners lose one node each. (The
  spec's wording "link a1-b1 and a2-b2" would instead merge the two far
  faces; only the a1-a2 / b1-b2 linking is the inverse of T2 and matches the
  face counts it states, so that is what is implemented.)
- **T2** :meth:`MeshEditor.split_face`: a new node on each of two edges of
  a face, linked; the face splits in two.
- **T3** :meth:`MeshEditor.join_faces`: handle creation or fusion of two
  faces of equal size (:meth:`MeshEditor.join_faces_equalized` equalises
  sizes first with recorded T2s).
- **T4** :meth:`MeshEditor.cut_contour`: cut along a zig-zag contour (the
  inverse of T3).
- **T5** :meth:`MeshEditor.refine_face`: a face is duplicated (split into
  two) by one T2 across two roughly opposite edges.
- **T6** :meth:`MeshEditor.coarsen_face`: a face is removed (merged into a
  neighbour) by one T1 on one of its edges.

Every applied operator is appended to :attr:`MeshEditor.log` as an
:class:`Operation` holding the arguments to replay it *and* to invert it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import TopologyError
from .mesh import SimplexMesh

__all__ = [
    "IdMap",
    "MeshEditor",
    "Operation",
    "INVERSE_KIND",
    "OP_NAMES",
]

#: Inverse of each primitive operator kind: Inv(1)=2, Inv(2)=1, Inv(3)=4, Inv(4)=3.
INVERSE_KIND = {1: 2, 2: 1, 3: 4, 4: 3}
OP_NAMES = {1: "T1 edge removal", 2: "T2 face split", 3: "T3 join faces", 4: "T4 cut contour"}


@dataclass(frozen=True)
class Operation:
    """One applied primitive operator, enough to replay it and to undo it.

    Attributes
    ----------
    kind : int
        1 (T1), 2 (T2), 3 (T3) or 4 (T4).
    args : dict
        JSON-serialisable keyword arguments of the operator (editor ids),
        complete: replaying with them on a mesh of the same structure
        allocates the same ids.
    undo : dict
        The arguments of the inverse operator (kind ``INVERSE_KIND[kind]``).
    group : str
        The macro operator this step belongs to (``"T5"``, ``"T6"``,
        ``"T3"`` for the equalising splits of a join), or ``""``.
    """

    kind: int
    args: dict
    undo: dict
    group: str = ""

    def inverse(self) -> "Operation":
        """The operation that undoes this one (kinds swapped, args swapped)."""
        return Operation(INVERSE_KIND[self.kind], self.undo, self.args, self.group)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "args": self.args, "undo": self.undo, "group": self.group}

    @classmethod
    def from_dict(cls, d: dict) -> "Operation":
        kind = int(d["kind"])
        if kind not in INVERSE_KIND:
            raise TopologyError(f"unknown operator kind {kind}; expected 1, 2, 3 or 4")
        return cls(kind, dict(d["args"]), dict(d["undo"]), str(d.get("group", "")))


@dataclass(frozen=True)
class IdMap:
    """Where nodes and faces went between two meshes.

    Attributes
    ----------
    node_old_to_new : (n_old,) int32
        New index of every old node, ``-1`` where it was deleted.
    node_new_to_old : (n_new,) int32
        Old index of every new node, ``-1`` where it was created.
    face_old_to_new : (f_old,) int32
    face_new_to_old : (f_new,) int32
    node_ids : (n_new,) int32
        Editor id of every new node (equal to ``node_new_to_old`` where that
        is not -1; created nodes keep the id they had in the editor, which is
        what recorded transformations and contours refer to).
    face_ids : (f_new,) int32
        Editor id of every new face.
    n_node_ids, n_face_ids : int
        How many ids the editor had allocated: a new editor made with
        :meth:`MeshEditor.from_id_map` continues fresh allocation from there.
    """

    node_old_to_new: np.ndarray
    node_new_to_old: np.ndarray
    face_old_to_new: np.ndarray
    face_new_to_old: np.ndarray
    node_ids: np.ndarray
    face_ids: np.ndarray
    n_node_ids: int = 0
    n_face_ids: int = 0

    def map_nodes(self, old_ids) -> np.ndarray:
        """New indices of old node ids, raising if one was deleted.

        Raises
        ------
        TopologyError
            Some of the nodes no longer exist.
        """
        old = np.asarray(old_ids, dtype=np.int64)
        new = self.node_old_to_new[old]
        if (new < 0).any():
            i = int(old[np.flatnonzero(new < 0)[0]])
            raise TopologyError(f"node {i} was deleted: {int((new < 0).sum())} of {len(old)} nodes have no image")
        return new.astype(np.int32)

    def carry(self, old_values, fill=0):
        """Per-node data of the old mesh carried to the new (created nodes get ``fill``).

        Parameters
        ----------
        old_values : (n_old, ...) array-like

        Returns
        -------
        (n_new, ...) ndarray
        """
        v = np.asarray(old_values)
        out = np.full((len(self.node_new_to_old),) + v.shape[1:], fill, dtype=v.dtype)
        keep = self.node_new_to_old >= 0
        out[keep] = v[self.node_new_to_old[keep]]
        return out


#: fresh ids a recorded operation may skip past the editor's next free one (undone edits leave gaps)
_MAX_ID_GAP = 1_000_000


def _format_bytes(n):
    from .limits import format_bytes

    return format_bytes(n)


def _grow(arr: np.ndarray, need: int, fill) -> np.ndarray:
    """Return ``arr`` with at least ``need`` rows, doubling (amortised O(1) per row)."""
    cap = len(arr)
    if need <= cap:
        return arr
    new_cap = max(need, 2 * cap, 16)
    out = np.empty((new_cap,) + arr.shape[1:], dtype=arr.dtype)
    out[:cap] = arr
    out[cap:] = fill
    return out


class MeshEditor:
    """An editable simplex mesh: local topology operators, recorded.

    Parameters
    ----------
    mesh : SimplexMesh
        Copied; editor ids of its nodes and faces are its indices unless
        ``node_ids`` / ``face_ids`` say otherwise.
    record : bool
        Append every applied operator to :attr:`log`.
    node_ids : (n,) array-like of int, optional
        Editor id of each node of ``mesh`` (e.g. :attr:`IdMap.node_ids` of an
        earlier edit), so recorded operations keep referring to the same
        nodes. Ids not listed are dead (may be resurrected by inverses).
    face_ids : (f,) array-like of int, optional
        Likewise for faces.

    Attributes
    ----------
    log : list of Operation
        Applied primitive operators, in order.

    Notes
    -----
    Arrays have a capacity; ``n_node_ids`` / ``n_face_ids`` ids are allocated
    (alive or dead). Dead slots keep stale content; only alive ones are read
    by the vectorised views (:meth:`alive_nodes`, :meth:`to_mesh`).
    Operators never leave a half-applied edit: every precondition is checked
    and every new neighbour row built before the first write.
    """

    def __init__(self, mesh: SimplexMesh, record: bool = True, node_ids=None, face_ids=None):
        n_in = mesh.n_nodes
        f_in = mesh.n_faces
        nid = np.arange(n_in, dtype=np.int32) if node_ids is None else np.asarray(node_ids, dtype=np.int32)
        fid = np.arange(f_in, dtype=np.int32) if face_ids is None else np.asarray(face_ids, dtype=np.int32)
        if nid.shape != (n_in,) or fid.shape != (f_in,):
            raise TopologyError(
                f"node_ids / face_ids must have one entry per node / face: got {nid.shape} for {n_in} "
                f"nodes and {fid.shape} for {f_in} faces"
            )
        if len(np.unique(nid)) != n_in or len(np.unique(fid)) != f_in or (n_in and nid.min() < 0) or (f_in and fid.min() < 0):
            raise TopologyError("node_ids / face_ids must be distinct non-negative ids")
        n = int(nid.max()) + 1 if n_in else 0
        f = int(fid.max()) + 1 if f_in else 0
        self._pts = np.zeros((n, 3), dtype=np.float64)
        self._pts[nid] = mesh.points
        self._nb = np.zeros((n, 3), dtype=np.int32)
        self._nb[nid] = nid[mesh.neighbors]
        self._cf = np.zeros((n, 3), dtype=np.int32)
        self._cf[nid] = fid[mesh.corner_faces]
        self._alive = np.zeros(n, dtype=bool)
        self._alive[nid] = True
        self._locked = np.zeros(n, dtype=bool)
        self._n = n
        self._n_alive = n_in
        self._fend = np.zeros(f, dtype=bool)
        self._fend[fid] = mesh.face_is_end
        self._falive = np.zeros(f, dtype=bool)
        self._falive[fid] = True
        self._fsize = np.bincount(self._cf[nid].ravel(), minlength=f).astype(np.int64)
        self._fcorner = np.zeros(f, dtype=np.int64)
        # any corner of each face: the last one that names it (scatter)
        flat_ids = (3 * nid.astype(np.int64)[:, None] + np.arange(3)).ravel()
        self._fcorner[self._cf[nid].ravel()] = flat_ids
        self._nf = f
        self._nf_alive = f_in
        self._input_nodes = nid
        self._input_faces = fid
        self._flat()
        self.record = record
        self.log: list[Operation] = []
        self._group = ""

    @classmethod
    def from_id_map(cls, mesh: SimplexMesh, id_map: IdMap, record: bool = True) -> "MeshEditor":
        """An editor on a compacted mesh that keeps the ids of the editor that made it.

        Use it to continue editing, or to apply a recorded transformation's
        inverse, on the output of :meth:`to_mesh`.
        """
        ed = cls(mesh, record=record, node_ids=id_map.node_ids, face_ids=id_map.face_ids)
        ed._reserve(int(id_map.n_node_ids), int(id_map.n_face_ids))
        return ed

    def _reserve(self, n_ids: int, nf_ids: int) -> None:
        """Mark ids below the given counts as allocated (dead unless live already)."""
        from .limits import check_allocation

        check_allocation(50.0 * max(n_ids - self._n, 0) + 18.0 * max(nf_ids - self._nf, 0),
                         f"reserving {n_ids:,} node ids and {nf_ids:,} face ids (a stored log's counts)",
                         "the record is damaged")
        if n_ids > self._n:
            self._pts = _grow(self._pts, n_ids, 0.0)
            self._nb = _grow(self._nb, n_ids, 0)
            self._cf = _grow(self._cf, n_ids, 0)
            self._alive = _grow(self._alive, n_ids, False)
            self._locked = _grow(self._locked, n_ids, False)
            self._flat()
            self._n = n_ids
        if nf_ids > self._nf:
            self._fend = _grow(self._fend, nf_ids, False)
            self._falive = _grow(self._falive, nf_ids, False)
            self._fsize = _grow(self._fsize, nf_ids, 0)
            self._fcorner = _grow(self._fcorner, nf_ids, 0)
            self._nf = nf_ids

    # ------------------------------------------------------------- storage
    def _flat(self):
        # flat views for scalar access (a[3 i + k] is cheaper than a[i, k])
        self._nbf = self._nb.reshape(-1)
        self._cff = self._cf.reshape(-1)

    def _alloc_nodes(self, ids):
        """Allocate two node ids (fresh, or the given dead / unallocated ones)."""
        if ids is None:
            ids = (self._n, self._n + 1)
        ids = (int(ids[0]), int(ids[1]))
        if ids[0] == ids[1]:
            raise TopologyError(f"new node ids must differ; got {ids[0]} twice")
        for i in ids:
            if i < 0:
                raise TopologyError(f"new node id {i} is negative")
            if i < self._n and self._alive[i]:
                raise TopologyError(f"new node id {i} is in use by a live node")
        need = max(ids) + 1
        if need - self._n > max(_MAX_ID_GAP, 8 * self._n):
            # an editor hands out the next fresh ids or dead ones; a recorded log skips ids only where
            # its own edits were undone, never by millions: such an id comes from a damaged record
            # (and would ask for gigabytes)
            raise TopologyError(
                f"new node ids {ids[0]}, {ids[1]} skip past the next free id {self._n}: the recorded operation "
                f"does not belong to this mesh (it would allocate {max(ids) - self._n + 1:,} nodes, "
                f"{_format_bytes(50.0 * (max(ids) - self._n + 1))})"
            )
        if need > len(self._alive):
            self._pts = _grow(self._pts, need, 0.0)
            self._nb = _grow(self._nb, need, 0)
            self._cf = _grow(self._cf, need, 0)
            self._alive = _grow(self._alive, need, False)
            self._locked = _grow(self._locked, need, False)
            self._flat()
        self._n = max(self._n, need)
        return ids

    def _alloc_face(self, fid):
        if fid is None:
            fid = self._nf
        fid = int(fid)
        if fid < 0:
            raise TopologyError(f"new face id {fid} is negative")
        if fid < self._nf and self._falive[fid]:
            raise TopologyError(f"new face id {fid} is in use by a live face")
        need = fid + 1
        if need - self._nf > max(_MAX_ID_GAP, 8 * self._nf):
            raise TopologyError(
                f"new face id {fid} skips past the next free id {self._nf}: the recorded operation does not "
                f"belong to this mesh (it would allocate {fid - self._nf + 1:,} faces, "
                f"{_format_bytes(18.0 * (fid - self._nf + 1))})"
            )
        if need > len(self._falive):
            self._fend = _grow(self._fend, need, False)
            self._falive = _grow(self._falive, need, False)
            self._fsize = _grow(self._fsize, need, 0)
            self._fcorner = _grow(self._fcorner, need, 0)
        self._nf = max(self._nf, need)
        return fid

    # ------------------------------------------------------------- queries
    @property
    def n_nodes(self) -> int:
        """Number of live nodes."""
        return self._n_alive

    @property
    def n_faces(self) -> int:
        """Number of live faces (ends included)."""
        return self._nf_alive

    @property
    def n_node_ids(self) -> int:
        """Number of node ids allocated so far (live or dead)."""
        return self._n

    @property
    def n_face_ids(self) -> int:
        return self._nf

    @property
    def points(self) -> np.ndarray:
        """(n_node_ids, 3) float64 view of the positions by editor id (dead rows stale)."""
        return self._pts[: self._n]

    @property
    def neighbors(self) -> np.ndarray:
        """(n_node_ids, 3) int32 view of the neighbour rows by editor id (dead rows stale)."""
        return self._nb[: self._n]

    @property
    def corner_faces(self) -> np.ndarray:
        return self._cf[: self._n]

    @property
    def face_is_end(self) -> np.ndarray:
        return self._fend[: self._nf]

    def alive_nodes(self) -> np.ndarray:
        """(n_node_ids,) bool: which editor node ids are live."""
        return self._alive[: self._n]

    def alive_faces(self) -> np.ndarray:
        return self._falive[: self._nf]

    def face_sizes(self) -> np.ndarray:
        """(n_face_ids,) int64: node count of every face id (0 for dead ones)."""
        return np.where(self._falive[: self._nf], self._fsize[: self._nf], 0)

    def is_node(self, i) -> bool:
        i = int(i)
        return 0 <= i < self._n and bool(self._alive[i])

    def is_face(self, f) -> bool:
        f = int(f)
        return 0 <= f < self._nf and bool(self._falive[f])

    def lock(self, nodes, locked: bool = True) -> None:
        """Protect nodes (e.g. contour nodes) from T1 deletion and T2 insertion between two of them."""
        self._locked[np.asarray(nodes, dtype=np.int64)] = locked

    def _need_node(self, i, op):
        i = int(i)
        if not (0 <= i < self._n and self._alive[i]):
            raise TopologyError(f"{op} refused: node {i} does not exist")
        return i

    def _need_face(self, f, op):
        f = int(f)
        if not (0 <= f < self._nf and self._falive[f]):
            raise TopologyError(f"{op} refused: face {f} does not exist")
        return f

    def _slot(self, i, j) -> int:
        """Slot of j in i's row, or -1."""
        nb = self._nbf
        b = 3 * i
        if nb[b] == j:
            return 0
        if nb[b + 1] == j:
            return 1
        if nb[b + 2] == j:
            return 2
        return -1

    def neighbors_of(self, i) -> list:
        """The three neighbours of node ``i``, counter-clockwise."""
        i = self._need_node(i, "query")
        return [int(x) for x in self._nb[i]]

    def _walk(self, c0) -> list:
        """Flat corner ids of the face of corner ``c0``, counter-clockwise from it."""
        nb = self._nbf
        out = [c0]
        c = c0
        limit = 3 * self._n
        while True:
            i, k = divmod(c, 3)
            j = int(nb[c])
            s = self._slot(j, i)
            c = 3 * j + (s + 2) % 3
            if c == c0:
                return out
            out.append(c)
            if len(out) > limit:  # cannot happen on a valid rotation
                raise TopologyError(f"face walk from node {c0 // 3} does not close")

    def face_nodes(self, f) -> list:
        """Nodes of face ``f``, counter-clockwise from outside."""
        f = self._need_face(f, "query")
        return [c // 3 for c in self._walk(int(self._fcorner[f]))]

    def _corner_in(self, i, f):
        """Corner of node i in face f, or -1."""
        b = 3 * i
        cf = self._cff
        for k in range(3):
            if cf[b + k] == f:
                return k
        return -1

    def transformation(self):
        """The recorded operations as a :class:`~simplex_addon.core.transform.Transformation`."""
        from .transform import Transformation

        return Transformation(list(self.log))

    def _push(self, op: Operation):
        if self.record:
            self.log.append(op)

    def _check_rows(self, rows: dict, dead: tuple, op: str):
        for node, row in rows.items():
            if row[0] == row[1] or row[1] == row[2] or row[0] == row[2]:
                raise TopologyError(
                    f"{op} refused: node {node} would get a repeated neighbour {sorted(row)} "
                    "(two of the nodes to link are already neighbours)"
                )
            if node in row:
                raise TopologyError(f"{op} refused: node {node} would become its own neighbour")
            for d in dead:
                if d in row:
                    raise TopologyError(f"{op} refused: node {node} would keep a link to deleted node {d}")

    # ------------------------------------------------------------------ T1
    def remove_edge(self, a, b, *, end=None) -> Operation:
        """T1: remove the edge A-B with both its nodes.

        A's other neighbours ``x1 = N(A, s+1)``, ``y1 = N(A, s+2)`` (``s`` the
        slot of B) are linked, and B's likewise. The face at A's corner
        before B (``Y = corner_faces[A, s+2]``) absorbs the face after it
        (``X = corner_faces[A, s]``, deleted); the faces at A's and B's far
        corners lose A and B. Nodes -2, edges -3, faces -1.

        Parameters
        ----------
        a, b : int
            Editor ids of two neighbouring nodes.
        end : bool, optional
            End flag of the merged face; default: an end if either was.

        Returns
        -------
        Operation
            The record (its ``undo`` re-creates A, B and X exactly).

        Raises
        ------
        TopologyError
            Nodes missing or not neighbours, a locked node, the same face on
            both sides of the edge, the faces around A or B not distinct,
            a far face (end or not) that would drop below 3 nodes, a merged
            face below 3 nodes, or a link that would repeat an edge.
        """
        op = "T1"
        a = self._need_node(a, op)
        b = self._need_node(b, op)
        s = self._slot(a, b)
        if s < 0:
            raise TopologyError(f"T1 refused: nodes {a} and {b} are not neighbours")
        if self._locked[a] or self._locked[b]:
            raise TopologyError(f"T1 refused: node {a if self._locked[a] else b} is locked (on a contour)")
        t = self._slot(b, a)
        nb, cf = self._nbf, self._cff
        x1, y1 = int(nb[3 * a + (s + 1) % 3]), int(nb[3 * a + (s + 2) % 3])
        x2, y2 = int(nb[3 * b + (t + 1) % 3]), int(nb[3 * b + (t + 2) % 3])
        X, Y = int(cf[3 * a + s]), int(cf[3 * a + (s + 2) % 3])
        ZA, ZB = int(cf[3 * a + (s + 1) % 3]), int(cf[3 * b + (t + 1) % 3])
        if X == Y:
            raise TopologyError(f"T1 refused: face {X} lies on both sides of edge {a}-{b}")
        if ZA in (X, Y):
            raise TopologyError(f"T1 refused: the faces around node {a} are not distinct ({X}, {Y}, {ZA})")
        if ZB in (X, Y):
            raise TopologyError(f"T1 refused: the faces around node {b} are not distinct ({X}, {Y}, {ZB})")
        size = self._fsize
        merged = int(size[X] + size[Y] - 4)
        if merged < 3:
            raise TopologyError(
                f"T1 refused: faces {X} and {Y} along edge {a}-{b} would merge into a face of {merged} nodes"
            )
        for z, node in ((ZA, a), (ZB, b)):
            left = int(size[z]) - (2 if ZA == ZB else 1)
            if left < 3:
                kind = "end" if self._fend[z] else "face"
                raise TopologyError(
                    f"T1 refused: {kind} {z} at the far side of node {node} would drop to {left} nodes "
                    f"(it has {int(size[z])}; at least 3 must remain)"
                )
        rows: dict = {}
        for node, old, new in ((x1, a, y1), (y1, a, x1), (x2, b, y2), (y2, b, x2)):
            row = rows.get(node)
            if row is None:
                row = [int(v) for v in self._nb[node]]
                rows[node] = row
            row[row.index(old)] = new
        self._check_rows(rows, (a, b), op)
        # corners of X that survive (not at A or B) are relabelled Y
        relabel = [c for c in self._walk(3 * a + s) if c // 3 not in (a, b)]
        # the merged face must stay a simple cycle: X and Y share only A and B
        x_nodes = {c // 3 for c in relabel}
        y_nodes = {c // 3 for c in self._walk(3 * a + (s + 2) % 3)}
        common = (x_nodes & y_nodes) - {a, b}
        if common:
            raise TopologyError(
                f"T1 refused: faces {X} and {Y} along edge {a}-{b} also share node {min(common)}; "
                "the merged face would pass through it twice"
            )
        eX, eY = bool(self._fend[X]), bool(self._fend[Y])
        new_end = (eX or eY) if end is None else bool(end)
        undo = {
            "face": Y,
            "edge1": [x1, y1],
            "edge2": [x2, y2],
            "new_nodes": [a, b],
            "new_face": X,
            "rolls": [(1 - s) % 3, (1 - t) % 3],
            "positions": [self._pts[a].tolist(), self._pts[b].tolist()],
            "ends": [eY, eX],
        }
        # ---- commit (no refusal below this line)
        sx1 = self._slot(x1, a)
        sx2 = self._slot(x2, b)
        for node, row in rows.items():
            self._nb[node] = row
        for c in relabel:
            cf[c] = Y
        size[Y] = merged
        size[ZA] -= 1
        size[ZB] -= 1
        # x1's slot that held A now holds y1: that corner is in the merged face,
        # the one before it in A's far face (see the module docstring)
        self._fcorner[Y] = 3 * x1 + sx1
        self._fcorner[ZA] = 3 * x1 + (sx1 + 2) % 3
        self._fcorner[ZB] = 3 * x2 + (sx2 + 2) % 3
        self._fend[Y] = new_end
        self._falive[X] = False
        self._fsize[X] = 0
        self._nf_alive -= 1
        self._alive[a] = False
        self._alive[b] = False
        self._n_alive -= 2
        rec = Operation(1, {"edge": [a, b], "end": new_end}, undo, self._group)
        self._push(rec)
        return rec

    # ------------------------------------------------------------------ T2
    def split_face(
        self,
        face,
        edge1,
        edge2,
        *,
        at=(0.5, 0.5),
        positions=None,
        new_nodes=None,
        new_face=None,
        rolls=(0, 0),
        ends=None,
    ) -> Operation:
        """T2: split a face by a new edge between new nodes on two of its edges.

        Parameters
        ----------
        face : int
            The face M to split.
        edge1, edge2 : (int, int)
            Two distinct edges of M, each given as ``(x, y)`` with ``y`` the
            successor of ``x`` counter-clockwise in M.
        at : (float, float)
            Where the new nodes go along ``x -> y`` (0.5: edge midpoints).
        positions : (2, 3) array-like, optional
            Explicit positions of the new nodes (overrides ``at``).
        new_nodes : (int, int), optional
            Ids for the new nodes u (on ``edge1``) and v (on ``edge2``): dead
            or not yet allocated ids. Default: the next two fresh ids.
        new_face : int, optional
            Id of the new face (likewise).
        rolls : (int, int)
            Rotate the new nodes' neighbour rows (used by the inverse of T1 to
            restore rows exactly; any value gives the same mesh up to slots).
        ends : (bool, bool), optional
            End flags of the two pieces (M's flag by default).

        Returns
        -------
        Operation
            Its ``args`` name the ids used. M keeps the piece
            ``u, y1 .. x2, v``; the new face is ``v, y2 .. x1, u``.

        Raises
        ------
        TopologyError
            Missing face, edges that are not edges of M in its
            counter-clockwise order or equal, an edge with M on both sides,
            an edge between two locked nodes, ids in use.
        """
        op = "T2"
        M = self._need_face(face, op)
        x1, y1 = (int(edge1[0]), int(edge1[1]))
        x2, y2 = (int(edge2[0]), int(edge2[1]))
        for x in (x1, y1, x2, y2):
            self._need_node(x, op)
        if (x1, y1) == (x2, y2):
            raise TopologyError(f"T2 refused: the two edges of face {M} are the same edge {x1}-{y1}")
        cf = self._cff
        k1 = self._slot(x1, y1)
        k2 = self._slot(x2, y2)
        for x, y, k in ((x1, y1, k1), (x2, y2, k2)):
            if k < 0:
                raise TopologyError(f"T2 refused: nodes {x} and {y} are not neighbours")
            if cf[3 * x + k] != M:
                raise TopologyError(
                    f"T2 refused: {x}->{y} is not an edge of face {M} in its counter-clockwise order"
                )
            if self._locked[x] and self._locked[y]:
                raise TopologyError(f"T2 refused: edge {x}-{y} joins two locked (contour) nodes")
        sy1 = self._slot(y1, x1)
        sy2 = self._slot(y2, x2)
        N1 = int(cf[3 * y1 + sy1])
        N2 = int(cf[3 * y2 + sy2])
        if N1 == M or N2 == M:
            raise TopologyError(f"T2 refused: face {M} lies on both sides of edge {x1 if N1 == M else x2}-{y1 if N1 == M else y2}")
        # corners of the second piece: y2 .. x1 along M
        c_start = 3 * y2 + (sy2 + 2) % 3
        c_stop = 3 * x1 + k1
        piece2 = []
        c = c_start
        size_m = int(self._fsize[M])
        while True:
            piece2.append(c)
            if c == c_stop:
                break
            if len(piece2) > size_m:
                raise TopologyError(f"T2 refused: face {M} does not close between its edges")
            i = c // 3
            j = int(self._nbf[c])
            c = 3 * j + (self._slot(j, i) + 2) % 3
        ru, rv = int(rolls[0]) % 3, int(rolls[1]) % 3
        if positions is not None:
            pos = np.asarray(positions, dtype=np.float64).reshape(2, 3)
            place = {"positions": pos.tolist()}
        else:
            t1, t2 = float(at[0]), float(at[1])
            p = self._pts
            pos = np.stack([p[x1] + t1 * (p[y1] - p[x1]), p[x2] + t2 * (p[y2] - p[x2])])
            place = {"at": [t1, t2]}
        if not np.isfinite(pos).all():
            bad = "u" if not np.isfinite(pos[0]).all() else "v"
            raise TopologyError(f"T2 refused: the position of new node {bad} is not finite "
                                f"({pos[0 if bad == 'u' else 1].tolist()}, from {place})")
        eM = bool(self._fend[M])
        e1, e2 = (eM, eM) if ends is None else (bool(ends[0]), bool(ends[1]))
        # allocation may grow arrays; it is the last step that can refuse
        if new_face is not None:
            new_face = int(new_face)
            if new_face < 0 or (new_face < self._nf and self._falive[new_face]):
                raise TopologyError(f"T2 refused: new face id {new_face} is negative or in use by a live face")
        u, v = self._alloc_nodes(new_nodes)
        F = self._alloc_face(new_face)
        nb, cf = self._nbf, self._cff  # may have been reallocated
        # ---- commit
        nb[3 * x1 + k1] = u
        nb[3 * y1 + sy1] = u
        nb[3 * x2 + k2] = v
        nb[3 * y2 + sy2] = v
        # canonical rows (module docstring): u = [y1, v, x1] with corners [M, F, N1],
        # v = [y2, u, x2] with corners [F, M, N2]
        ru_idx = [(k + ru) % 3 for k in range(3)]
        rv_idx = [(k + rv) % 3 for k in range(3)]
        row_u, cf_u = (y1, v, x1), (M, F, N1)
        row_v, cf_v = (y2, u, x2), (F, M, N2)
        self._nb[u] = [row_u[q] for q in ru_idx]
        self._cf[u] = [cf_u[q] for q in ru_idx]
        self._nb[v] = [row_v[q] for q in rv_idx]
        self._cf[v] = [cf_v[q] for q in rv_idx]
        for c in piece2:
            cf[c] = F
        self._pts[u] = pos[0]
        self._pts[v] = pos[1]
        self._alive[u] = True
        self._alive[v] = True
        self._locked[u] = False
        self._locked[v] = False
        self._n_alive += 2
        n2 = len(piece2) + 2
        self._fsize[M] = size_m - len(piece2) + 2
        self._fsize[F] = n2
        self._fsize[N1] += 1
        self._fsize[N2] += 1
        self._fcorner[M] = 3 * u + (-ru) % 3
        self._fcorner[F] = 3 * v + (-rv) % 3
        self._falive[F] = True
        self._fend[M] = e1
        self._fend[F] = e2
        self._nf_alive += 1
        args = {
            "face": M,
            "edge1": [x1, y1],
            "edge2": [x2, y2],
            "new_nodes": [u, v],
            "new_face": F,
            "rolls": [ru, rv],
            "ends": [e1, e2],
        }
        args.update(place)
        rec = Operation(2, args, {"edge": [u, v], "end": eM}, self._group)
        self._push(rec)
        return rec

    # ------------------------------------------------------------------ T3
    def _ring(self, f, start, op):
        """Nodes of face f counter-clockwise from ``start`` and their corners in f."""
        if start is None:
            c0 = int(self._fcorner[f])
        else:
            start = self._need_node(start, op)
            k = self._corner_in(start, f)
            if k < 0:
                raise TopologyError(f"{op} refused: node {start} is not on face {f}")
            c0 = 3 * start + k
        cs = self._walk(c0)
        return [c // 3 for c in cs], [c % 3 for c in cs]

    def join_faces(self, face1, face2, *, start=None) -> Operation:
        """T3: join two faces of equal size p into a tube (handle or fusion).

        With ``a_0 .. a_{p-1}`` the nodes of ``face1`` counter-clockwise and
        ``b_0 .. b_{p-1}`` those of ``face2`` *clockwise* (opposite
        orientation, as two faces facing each other), the ring edges of both
        faces are deleted and ``a_k - b_k``, ``a_k - b_{k-1}`` linked. Faces
        -2, nodes and edges unchanged; genus +1 within one component, or the
        sum of the genera when the faces are on two components.

        Parameters
        ----------
        face1, face2 : int
        start : (int, int), optional
            ``(a_0, b_0)``: which nodes are paired first. Default: the
            rotation that minimises the summed squared distances ``|a_k - b_k|^2``.

        Returns
        -------
        Operation
            Its ``undo`` is the T4 cut along the zig-zag ``a_0 b_0 a_1 b_1 ...``.

        Raises
        ------
        TopologyError
            Missing or equal faces, faces of different size, faces that
            share a node, a link that would repeat an edge, a face lying on
            both sides of a ring edge.
        """
        op = "T3"
        f1 = self._need_face(face1, op)
        f2 = self._need_face(face2, op)
        if f1 == f2:
            raise TopologyError(f"T3 refused: face {f1} cannot be joined with itself")
        p = int(self._fsize[f1])
        q = int(self._fsize[f2])
        if p != q:
            raise TopologyError(
                f"T3 refused: faces {f1} and {f2} have {p} and {q} nodes; equalise them first "
                "(join_faces_equalized does it with recorded T2 splits)"
            )
        a, ca = self._ring(f1, None if start is None else start[0], op)
        bccw, cb = self._ring(f2, None if start is None else start[1], op)
        shared = set(a) & set(bccw)
        if shared:
            raise TopologyError(
                f"T3 refused: faces {f1} and {f2} share node {min(shared)} "
                f"({len(shared)} shared nodes); the handle would pinch"
            )
        # b_k = face2 read clockwise from b_0
        b = [bccw[0]] + bccw[:0:-1]
        db = [cb[0]] + cb[:0:-1]
        if start is None:
            pa = self._pts[a]
            pb = self._pts[b]
            cost = [float(((pa - np.roll(pb, -r, axis=0)) ** 2).sum()) for r in range(p)]
            r = int(np.argmin(cost))
            b = b[r:] + b[:r]
            db = db[r:] + db[:r]
        nb, cf = self._nbf, self._cff
        rows = {}
        new_cf = {}
        for k in range(p):
            ak, ck = a[k], ca[k]
            bk, dk = b[k], db[k]
            row = [int(x) for x in self._nb[ak]]
            row[ck] = bk
            row[(ck + 1) % 3] = b[k - 1]
            rows[ak] = row
            row = [int(x) for x in self._nb[bk]]
            row[dk] = ak
            row[(dk + 1) % 3] = a[(k + 1) % p]
            rows[bk] = row
            # a_k's corner between b_k and b_{k-1} joins the face past f2's edge b_k b_{k-1};
            # b_k's corner between a_k and a_{k+1} joins the face past f1's edge a_k a_{k+1}
            h = int(cf[3 * bk + (dk + 2) % 3])
            g = int(cf[3 * ak + (ck + 2) % 3])
            if h in (f1, f2) or g in (f1, f2):
                raise TopologyError(
                    f"T3 refused: face {f1 if g == f1 else f2} lies on both sides of one of its edges"
                )
            new_cf[3 * ak + ck] = h
            new_cf[3 * bk + dk] = g
        self._check_rows(rows, (), op)
        # every face that gains a node must not contain it already (faces stay simple)
        members: dict = {}
        for c, g in new_cf.items():
            if g not in members:
                members[g] = {cc // 3 for cc in self._walk(int(self._fcorner[g]))}
            if c // 3 in members[g]:
                raise TopologyError(
                    f"T3 refused: face {g} touches both faces {f1} and {f2} at node {c // 3}; "
                    "joining would make it pass through that node twice"
                )
        contour = [x for k in range(p) for x in (a[k], b[k])]
        e1, e2 = bool(self._fend[f1]), bool(self._fend[f2])
        # ---- commit
        for node, row in rows.items():
            self._nb[node] = row
        for c, g in new_cf.items():
            cf[c] = g
            self._fsize[g] += 1
        for f in (f1, f2):
            self._falive[f] = False
            self._fsize[f] = 0
        self._nf_alive -= 2
        rec = Operation(
            3,
            {"faces": [f1, f2], "start": [a[0], b[0]]},
            {"contour": contour, "new_faces": [f1, f2], "ends": [e1, e2]},
            self._group,
        )
        self._push(rec)
        return rec

    def join_faces_equalized(self, face1, face2, *, start=None) -> list:
        """T3 preceded by the T2 splits that give both faces the same size.

        The smaller face grows by one node per T2: its longest edge is split
        together with the edge roughly opposite in the neighbouring face
        (never an edge of either target face). Every step is recorded with
        group ``"T3"``.

        Returns
        -------
        list of Operation
            The T2 steps, then the T3.

        Raises
        ------
        TopologyError
            As :meth:`join_faces`, or no neighbouring face can be split.
        """
        f1 = self._need_face(face1, "T3")
        f2 = self._need_face(face2, "T3")
        out = []
        prev = self._group
        mark = (self._n, self._nf, len(self.log))
        self._group = "T3"
        try:
            while int(self._fsize[f1]) != int(self._fsize[f2]):
                small = f1 if self._fsize[f1] < self._fsize[f2] else f2
                other = f2 if small == f1 else f1
                out.append(self._grow_face(small, other))
            out.append(self.join_faces(f1, f2, start=start))
        except TopologyError:
            self._roll_back(out, mark)  # all or nothing: the equalising T2s are taken back
            raise
        finally:
            self._group = prev
        return out

    def _roll_back(self, ops, mark) -> None:
        """Undo ``ops`` (applied last, in order) and forget them: the editor is as at ``mark``."""
        record, self.record = self.record, False
        try:
            for op in reversed(ops):
                self.apply(op.inverse())
        finally:
            self.record = record
        n, nf, n_log = mark
        del self.log[n_log:]
        self._n, self._nf = n, nf

    def _grow_face(self, f, avoid) -> Operation:
        """One T2 in a neighbour of f that inserts a node on f's longest edge."""
        ring = self.face_nodes(f)
        p = self._pts
        m = len(ring)
        lengths = [float(np.sum((p[ring[(i + 1) % m]] - p[ring[i]]) ** 2)) for i in range(m)]
        for i in np.argsort(lengths)[::-1]:
            x, y = ring[int(i)], ring[(int(i) + 1) % m]
            # in the neighbouring face g the edge runs y -> x
            sy = self._slot(y, x)
            g = int(self._cff[3 * y + sy])
            if g in (f, avoid):
                continue
            gring = self._walk(3 * y + sy)
            gn = [c // 3 for c in gring]
            q = len(gn)
            for off in sorted(range(1, q), key=lambda o: abs(o - q // 2)):
                x2, y2 = gn[off], gn[(off + 1) % q]
                if (x2, y2) == (y, x):
                    continue
                s2 = self._slot(y2, x2)
                across = int(self._cff[3 * y2 + s2])
                if across in (f, avoid, g):
                    continue
                try:
                    return self.split_face(g, (y, x), (x2, y2))
                except TopologyError:
                    continue
        raise TopologyError(f"T3 refused: face {f} cannot be grown by a T2 in any neighbouring face")

    # ------------------------------------------------------------------ T4
    def cut_contour(self, contour, *, new_faces=None, ends=(False, False)) -> Operation:
        """T4: cut the mesh along a closed zig-zag contour (the inverse of T3).

        A zig-zag contour of ``2p`` nodes alternates nodes whose third
        neighbour lies on its left and on its right. The contour edges are
        deleted; the ``a`` nodes (those of the first node's side) are linked
        into a ring, the ``b`` nodes into another; the two rings become new
        faces. Removes a handle, or separates the mesh in two.

        Parameters
        ----------
        contour : sequence of int
            Closed path (the last node is a neighbour of the first), given
            once around, in either direction.
        new_faces : (int, int), optional
            Ids of the a-ring and b-ring faces (dead or unallocated ids).
        ends : (bool, bool)
            Make the new faces ends (holes).

        Returns
        -------
        Operation
            ``args["contour"]`` is the contour rotated so it starts with an
            ``a`` node; ``undo`` is the T3 that glues the rings back.

        Raises
        ------
        TopologyError
            (:class:`~simplex_addon.core.contours.ContourError`) for a
            contour that is too short, repeats a node, has consecutive nodes
            that are not neighbours, is not closed, has an odd length or is
            not a zig-zag; TopologyError if a face crossed by the cut would
            drop below 3 nodes, or a ring link would repeat an edge.
        """
        from .contours import ContourError, path_problem

        op = "T4"
        c = [int(x) for x in contour]
        for x in c:
            self._need_node(x, op)
        msg = path_problem(c, lambda i, j: self._slot(i, j) >= 0, min_length=6)
        if msg:
            raise ContourError(f"T4 refused: {msg}")
        L = len(c)
        if L % 2:
            raise ContourError(f"T4 refused: a zig-zag contour has an even number of nodes; this one has {L}")
        # side of each node's third neighbour: 'a' if its row reads next, prev, third
        side = []
        for i in range(L):
            sp = self._slot(c[i], c[i - 1])
            sn = self._slot(c[i], c[(i + 1) % L])
            side.append((sn + 1) % 3 == sp)
        for i in range(L):
            if side[i] == side[(i + 1) % L]:
                raise ContourError(
                    f"T4 refused: contour is not a zig-zag: nodes {c[i]} and {c[(i + 1) % L]} "
                    "both have their third neighbour on the same side"
                )
        if not side[0]:
            c = c[1:] + c[:1]
        p = L // 2
        a = c[0::2]
        b = c[1::2]
        ca = [self._slot(a[k], b[k]) for k in range(p)]
        db = [self._slot(b[k], a[k]) for k in range(p)]
        rows = {}
        loss: dict = {}
        for k in range(p):
            row = [int(x) for x in self._nb[a[k]]]
            row[ca[k]] = a[(k + 1) % p]
            row[(ca[k] + 1) % 3] = a[k - 1]
            rows[a[k]] = row
            row = [int(x) for x in self._nb[b[k]]]
            row[db[k]] = b[k - 1]
            row[(db[k] + 1) % 3] = b[(k + 1) % p]
            rows[b[k]] = row
            for g in (int(self._cff[3 * a[k] + ca[k]]), int(self._cff[3 * b[k] + db[k]])):
                loss[g] = loss.get(g, 0) + 1
        for g, n_lost in loss.items():
            left = int(self._fsize[g]) - n_lost
            if left < 3:
                kind = "end" if self._fend[g] else "face"
                raise TopologyError(
                    f"T4 refused: {kind} {g} along the contour would drop to {left} nodes "
                    f"(it has {int(self._fsize[g])})"
                )
        self._check_rows(rows, (), op)
        if new_faces is not None:
            for fid in new_faces:
                fid = int(fid)
                if fid < self._nf and self._falive[fid]:
                    raise TopologyError(f"T4 refused: new face id {fid} is in use by a live face")
            if int(new_faces[0]) == int(new_faces[1]):
                raise TopologyError(f"T4 refused: the two new faces need distinct ids; got {int(new_faces[0])} twice")
        fa = self._alloc_face(None if new_faces is None else new_faces[0])
        self._falive[fa] = True  # reserve it so the second allocation differs
        fb = self._alloc_face(None if new_faces is None else new_faces[1])
        cf = self._cff
        # ---- commit
        for node, row in rows.items():
            self._nb[node] = row
        for g, n_lost in loss.items():
            self._fsize[g] -= n_lost
        for k in range(p):
            h = int(cf[3 * a[k] + ca[k]])
            g = int(cf[3 * b[k] + db[k]])
            # surviving corners of the faces that lost a node (see join_faces)
            self._fcorner[h] = 3 * b[k] + (db[k] + 2) % 3
            self._fcorner[g] = 3 * a[k] + (ca[k] + 2) % 3
        for k in range(p):
            cf[3 * a[k] + ca[k]] = fa
            cf[3 * b[k] + db[k]] = fb
        for f, first, e in ((fa, 3 * a[0] + ca[0], ends[0]), (fb, 3 * b[0] + db[0], ends[1])):
            self._falive[f] = True
            self._fsize[f] = p
            self._fcorner[f] = first
            self._fend[f] = bool(e)
        self._nf_alive += 2
        rec = Operation(
            4,
            {"contour": c, "new_faces": [fa, fb], "ends": [bool(ends[0]), bool(ends[1])]},
            {"faces": [fa, fb], "start": [a[0], b[0]]},
            self._group,
        )
        self._push(rec)
        return rec

    # ------------------------------------------------------------- T5 / T6
    def refine_face(self, face) -> Operation:
        """T5: duplicate a face (split it in two) by one T2.

        The face is split across two roughly opposite edges (offset
        ``p // 2``), choosing among the ``p`` such pairs the one whose
        neighbouring faces are smallest, so face sizes stay balanced. New
        nodes at the edge midpoints. Recorded with group ``"T5"``.

        Returns
        -------
        Operation
            The T2 record.

        Raises
        ------
        TopologyError
            Missing face, or no pair of its edges can be split.
        """
        f = self._need_face(face, "T5")
        cs = self._walk(int(self._fcorner[f]))
        ring = [c // 3 for c in cs]
        p = len(ring)
        across = []
        for i in range(p):
            x, y = ring[i], ring[(i + 1) % p]
            across.append(int(self._fsize[int(self._cff[3 * y + self._slot(y, x)])]))
        h = p // 2
        order = sorted(range(p), key=lambda i: across[i] + across[(i + h) % p])
        prev = self._group
        self._group = "T5"
        try:
            for i in order[: max(1, (p + 1) // 2)]:
                j = (i + h) % p
                try:
                    return self.split_face(f, (ring[i], ring[(i + 1) % p]), (ring[j], ring[(j + 1) % p]))
                except TopologyError:
                    continue
        finally:
            self._group = prev
        raise TopologyError(f"T5 refused: face {f} ({p} nodes) has no pair of edges that can be split")

    def coarsen_face(self, face) -> Operation:
        """T6: remove a face by one T1 on one of its edges; it merges into a neighbour.

        For an edge ``A -> B`` counter-clockwise in the face, T1 deletes the
        face after A's slot of B, i.e. this face. The edge whose neighbouring
        face is smallest (smallest merged face) is tried first; edges that
        T1 refuses are skipped. Recorded with group ``"T6"``.

        Returns
        -------
        Operation
            The T1 record.

        Raises
        ------
        TopologyError
            Missing face, or T1 refuses every edge of it (the message of the
            first refusal is included).
        """
        f = self._need_face(face, "T6")
        cs = self._walk(int(self._fcorner[f]))
        ring = [c // 3 for c in cs]
        p = len(ring)
        score = []
        for i in range(p):
            x, y = ring[i], ring[(i + 1) % p]
            score.append(int(self._fsize[int(self._cff[3 * y + self._slot(y, x)])]))
        first_err = None
        prev = self._group
        self._group = "T6"
        try:
            for i in sorted(range(p), key=lambda i: score[i]):
                try:
                    return self.remove_edge(ring[i], ring[(i + 1) % p])
                except TopologyError as exc:
                    first_err = first_err or exc
        finally:
            self._group = prev
        raise TopologyError(f"T6 refused: no edge of face {f} can be removed ({first_err})")

    # --------------------------------------------------------------- replay
    def apply(self, operation: Operation) -> Operation:
        """Replay one recorded operation with its recorded arguments.

        Raises
        ------
        TopologyError
            The operation does not apply to this mesh.
        """
        a = operation.args
        prev = self._group
        self._group = operation.group
        try:
            if operation.kind == 1:
                return self.remove_edge(a["edge"][0], a["edge"][1], end=a.get("end"))
            if operation.kind == 2:
                return self.split_face(
                    a["face"],
                    a["edge1"],
                    a["edge2"],
                    at=a.get("at", (0.5, 0.5)),
                    positions=a.get("positions"),
                    new_nodes=a.get("new_nodes"),
                    new_face=a.get("new_face"),
                    rolls=a.get("rolls", (0, 0)),
                    ends=a.get("ends"),
                )
            if operation.kind == 3:
                return self.join_faces(a["faces"][0], a["faces"][1], start=a.get("start"))
            if operation.kind == 4:
                return self.cut_contour(a["contour"], new_faces=a.get("new_faces"), ends=a.get("ends", (False, False)))
        finally:
            self._group = prev
        raise TopologyError(f"unknown operator kind {operation.kind}")

    # ------------------------------------------------------------- compaction
    def to_mesh(self):
        """Compact the live nodes and faces into a new :class:`SimplexMesh`.

        Live ids keep their relative order, so an editor that ends with the
        ids it started with reproduces the original arrays exactly.

        Returns
        -------
        mesh : SimplexMesh
        id_map : IdMap
            From the mesh the editor was made from to ``mesh``.
        """
        n, nf = self._n, self._nf
        ids = np.flatnonzero(self._alive[:n]).astype(np.int32)
        remap = np.full(n, -1, dtype=np.int32)
        remap[ids] = np.arange(len(ids), dtype=np.int32)
        fids = np.flatnonzero(self._falive[:nf]).astype(np.int32)
        fremap = np.full(nf, -1, dtype=np.int32)
        fremap[fids] = np.arange(len(fids), dtype=np.int32)
        mesh = SimplexMesh(
            self._pts[ids], remap[self._nb[ids]], fremap[self._cf[ids]], self._fend[fids]
        )
        # input index -> editor id -> output index, and back
        old_to_new = remap[self._input_nodes]
        inv = np.full(n, -1, dtype=np.int32)
        inv[self._input_nodes] = np.arange(len(self._input_nodes), dtype=np.int32)
        new_to_old = inv[ids]
        f_old_to_new = fremap[self._input_faces]
        finv = np.full(nf, -1, dtype=np.int32)
        finv[self._input_faces] = np.arange(len(self._input_faces), dtype=np.int32)
        f_new_to_old = finv[fids]
        return mesh, IdMap(old_to_new, new_to_old, f_old_to_new, f_new_to_old, ids, fids, n, nf)

    def check(self) -> SimplexMesh:
        """Compact and :meth:`SimplexMesh.validate` (orientation included); also
        check the editor's own face sizes against the compacted faces.

        Raises
        ------
        TopologyError
        """
        mesh, m = self.to_mesh()
        mesh.validate(check_orientation=False)
        sizes = np.bincount(mesh.corner_faces.ravel(), minlength=mesh.n_faces)
        mine = self._fsize[m.face_ids]
        if not np.array_equal(sizes, mine):
            j = int(np.flatnonzero(sizes != mine)[0])
            raise TopologyError(
                f"editor face sizes are stale: face {int(m.face_ids[j])} has {int(sizes[j])} corners, "
                f"editor says {int(mine[j])}"
            )
        pairs = np.unique(mesh.corner_faces.astype(np.int64) * mesh.n_nodes + np.arange(mesh.n_nodes)[:, None])
        per_face = np.bincount(pairs // mesh.n_nodes, minlength=mesh.n_faces)
        if not np.array_equal(per_face, sizes):
            j = int(np.flatnonzero(per_face != sizes)[0])
            raise TopologyError(f"face {int(m.face_ids[j])} passes through a node twice (not a simple cycle)")
        reps = self._fcorner[m.face_ids]
        rep_nodes = reps // 3
        bad = ~self._alive[rep_nodes] | (self._cf.reshape(-1)[reps] != m.face_ids)
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise TopologyError(f"editor face corner of face {int(m.face_ids[j])} is stale")
        return mesh
