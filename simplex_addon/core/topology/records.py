"""What the editor records: :class:`Operation` (one primitive T1-T4 with its arguments) and :class:`IdMap`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import TopologyError

__all__ = ["INVERSE_KIND", "OP_NAMES", "Operation", "IdMap", "fill_created"]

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

    def inverse(self) -> Operation:
        """The operation that undoes this one (kinds swapped, args swapped)."""
        return Operation(INVERSE_KIND[self.kind], self.undo, self.args, self.group)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "args": self.args, "undo": self.undo, "group": self.group}

    @classmethod
    def from_dict(cls, d: dict) -> Operation:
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


def fill_created(values, known, neighbors, mean: bool = True, max_rounds: int = 16):
    """Give created nodes values from their neighbours (vectorised rounds, no loop over nodes).

    Each round, every unknown node with known neighbours takes their mean
    (``mean``) or the first known neighbour's value; nodes with no known
    neighbour wait for the next round. Values left after ``max_rounds`` stay.

    Parameters
    ----------
    values : (n, w) array
    known : (n,) bool
    neighbors : (n, 3) int
    mean : bool
        Average the known neighbours (else take the first known one).
    max_rounds : int

    Returns
    -------
    (n, w) array
        A new array of ``values``' dtype; ``values`` is not changed.
    """
    v = np.array(values, copy=True)
    known = np.array(known, dtype=bool, copy=True)
    nb = np.asarray(neighbors, dtype=np.int64)
    for _ in range(max_rounds):
        todo = np.flatnonzero(~known)
        if not len(todo):
            break
        kn = known[nb[todo]]  # (t, 3)
        ok = kn.any(axis=1)
        if not ok.any():
            break
        rows, cnt = todo[ok], kn[ok]
        vals = v[nb[rows]]  # (r, 3, w)
        if mean:
            w = cnt[..., None].astype(np.float64)
            v[rows] = ((vals * w).sum(axis=1) / w.sum(axis=1)).astype(v.dtype)
        else:
            v[rows] = vals[np.arange(len(rows)), np.argmax(cnt, axis=1)]
        known[rows] = True
    return v
