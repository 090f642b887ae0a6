"""T5 and T6: a face duplicated or removed, each by one T1 or T2 (docs/MATH.md 6).

Functions of a :class:`~.editor.MeshEditor` ``ed``, bound to it as its methods.
"""

from __future__ import annotations

from ..errors import TopologyError
from .records import Operation

__all__ = ["refine_face", "coarsen_face"]


def refine_face(ed, face) -> Operation:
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
    f = ed._need_face(face, "T5")
    cs = ed._walk(int(ed._fcorner[f]))
    ring = [c // 3 for c in cs]
    p = len(ring)
    across = []
    for i in range(p):
        x, y = ring[i], ring[(i + 1) % p]
        across.append(int(ed._fsize[int(ed._cff[3 * y + ed._slot(y, x)])]))
    h = p // 2
    order = sorted(range(p), key=lambda i: across[i] + across[(i + h) % p])
    prev = ed._group
    ed._group = "T5"
    try:
        for i in order[: max(1, (p + 1) // 2)]:
            j = (i + h) % p
            try:
                return ed.split_face(f, (ring[i], ring[(i + 1) % p]), (ring[j], ring[(j + 1) % p]))
            except TopologyError:
                continue
    finally:
        ed._group = prev
    raise TopologyError(f"T5 refused: face {f} ({p} nodes) has no pair of edges that can be split")


def coarsen_face(ed, face) -> Operation:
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
    f = ed._need_face(face, "T6")
    cs = ed._walk(int(ed._fcorner[f]))
    ring = [c // 3 for c in cs]
    p = len(ring)
    score = []
    for i in range(p):
        x, y = ring[i], ring[(i + 1) % p]
        score.append(int(ed._fsize[int(ed._cff[3 * y + ed._slot(y, x)])]))
    first_err = None
    prev = ed._group
    ed._group = "T6"
    try:
        for i in sorted(range(p), key=lambda i: score[i]):
            try:
                return ed.remove_edge(ring[i], ring[(i + 1) % p])
            except TopologyError as exc:
                first_err = first_err or exc
    finally:
        ed._group = prev
    raise TopologyError(f"T6 refused: no edge of face {f} can be removed ({first_err})")
