"""The editable simplex mesh (storage, queries, replay, compaction) and the transformations it records.

:class:`MeshEditor` holds the arrays; the operators live in :mod:`.euler`
(T1, T2), :mod:`.handles` (T3, T4) and :mod:`.resolution` (T5, T6) as
functions of the editor, bound here as its methods.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from ..errors import TopologyError
from ..limits import check_allocation, format_bytes
from ..mesh import SimplexMesh
from . import euler, handles, resolution
from .records import IdMap, Operation

__all__ = ["MeshEditor", "Transformation", "apply_transformation"]

#: fresh ids a recorded operation may skip past the editor's next free one (undone edits leave gaps)
_MAX_ID_GAP = 1_000_000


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
        if (
            len(np.unique(nid)) != n_in
            or len(np.unique(fid)) != f_in
            or (n_in and nid.min() < 0)
            or (f_in and fid.min() < 0)
        ):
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
    def from_id_map(cls, mesh: SimplexMesh, id_map: IdMap, record: bool = True) -> MeshEditor:
        """An editor on a compacted mesh that keeps the ids of the editor that made it.

        Use it to continue editing, or to apply a recorded transformation's
        inverse, on the output of :meth:`to_mesh`.
        """
        ed = cls(mesh, record=record, node_ids=id_map.node_ids, face_ids=id_map.face_ids)
        ed._reserve(int(id_map.n_node_ids), int(id_map.n_face_ids))
        return ed

    def _reserve(self, n_ids: int, nf_ids: int) -> None:
        """Mark ids below the given counts as allocated (dead unless live already)."""
        check_allocation(
            50.0 * max(n_ids - self._n, 0) + 18.0 * max(nf_ids - self._nf, 0),
            f"reserving {n_ids:,} node ids and {nf_ids:,} face ids (a stored log's counts)",
            "the record is damaged",
        )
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
                f"{format_bytes(50.0 * (max(ids) - self._n + 1))})"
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
                f"{format_bytes(18.0 * (fid - self._nf + 1))})"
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
        """The recorded operations as a :class:`Transformation`."""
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

    # ------------------------------------------------------- the operators (T1-T6)
    remove_edge = euler.remove_edge
    split_face = euler.split_face
    _ring = handles._ring
    join_faces = handles.join_faces
    join_faces_equalized = handles.join_faces_equalized
    _roll_back = handles._roll_back
    _grow_face = handles._grow_face
    cut_contour = handles.cut_contour
    merge_faces = handles.merge_faces
    cut_cycle = handles.cut_cycle
    refine_face = resolution.refine_face
    refine_faces = resolution.refine_faces
    coarsen_face = resolution.coarsen_face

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
        mesh = SimplexMesh(self._pts[ids], remap[self._nb[ids]], fremap[self._cf[ids]], self._fend[fids])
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


_FORMAT = "simplex-transformation"
_VERSION = 1


@dataclass
class Transformation:
    """An ordered list of applied topology operators.

    Parameters
    ----------
    operations : list of Operation
    """

    operations: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.operations)

    def __iter__(self):
        return iter(self.operations)

    def __getitem__(self, i):
        return self.operations[i]

    def __add__(self, other: Transformation) -> Transformation:
        return Transformation(list(self.operations) + list(other.operations))

    @property
    def kinds(self) -> np.ndarray:
        """(m,) int8: operator kind (1..4) of every step."""
        return np.array([op.kind for op in self.operations], dtype=np.int8)

    def inverse(self) -> Transformation:
        """The reversed list with every step inverted (Inv(1)=2, Inv(2)=1, Inv(3)=4, Inv(4)=3)."""
        return Transformation([op.inverse() for op in reversed(self.operations)])

    def to_json(self, indent=None) -> str:
        """Serialise (ids, edge parameters and restored positions as plain JSON)."""
        return json.dumps(
            {"format": _FORMAT, "version": _VERSION, "operations": [op.to_dict() for op in self.operations]},
            indent=indent,
        )

    @classmethod
    def from_json(cls, text: str) -> Transformation:
        """Read :meth:`to_json` output.

        Raises
        ------
        TopologyError
            Not a transformation document, or an unknown operator kind.
        """
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise TopologyError(f"transformation is not valid JSON: {exc}") from None
        if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
            raise TopologyError(f"not a transformation document (format must be {_FORMAT!r})")
        if int(doc.get("version", 0)) > _VERSION:
            raise TopologyError(f"transformation version {doc.get('version')} is newer than {_VERSION}")
        return cls([Operation.from_dict(d) for d in doc["operations"]])

    def apply(self, target, id_map: IdMap | None = None):
        """Replay on a mesh of the same structure, or on an editor in place.

        Parameters
        ----------
        target : SimplexMesh or MeshEditor
            A mesh whose node and face ids are those the transformation was
            recorded against (the editor's starting mesh; or the compacted
            output of an edit together with its ``id_map``).
        id_map : IdMap, optional
            With a SimplexMesh target: the ids its nodes and faces had in the
            recording editor (needed to apply an inverse to ``to_mesh`` output).

        Returns
        -------
        (SimplexMesh, IdMap) for a mesh target; the editor for an editor target.

        Raises
        ------
        TopologyError
            A step does not apply (the mesh has another structure); for a
            mesh target nothing is modified, for an editor target the steps
            before the failing one remain applied (the message says which).
        """
        if isinstance(target, MeshEditor):
            _replay(target, self.operations)
            return target
        if not isinstance(target, SimplexMesh):
            raise TopologyError(f"cannot apply a transformation to {type(target).__name__}")
        ed = MeshEditor(target) if id_map is None else MeshEditor.from_id_map(target, id_map)
        _replay(ed, self.operations)
        return ed.to_mesh()


def _replay(ed: MeshEditor, operations) -> None:
    for i, op in enumerate(operations):
        try:
            ed.apply(op)
        except TopologyError as exc:
            raise TopologyError(f"step {i} of {len(operations)} does not apply: {exc}") from None


def apply_transformation(mesh: SimplexMesh, transformation: Transformation, id_map: IdMap | None = None):
    """One-shot form of :meth:`Transformation.apply` on a mesh.

    Returns
    -------
    mesh : SimplexMesh
    id_map : IdMap
    """
    return transformation.apply(mesh, id_map)
