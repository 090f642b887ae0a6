"""T1 (edge removal) and T2 (face splitting), each the other's inverse (docs/MATH.md 6).

Functions of a :class:`~.editor.MeshEditor` ``ed``, bound to it as its methods
:meth:`~.editor.MeshEditor.remove_edge` and :meth:`~.editor.MeshEditor.split_face`.
"""

from __future__ import annotations

import numpy as np

from ..errors import TopologyError
from .records import Operation

__all__ = ["remove_edge", "split_face"]


def remove_edge(ed, a, b, *, end=None) -> Operation:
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
    a = ed._need_node(a, op)
    b = ed._need_node(b, op)
    s = ed._slot(a, b)
    if s < 0:
        raise TopologyError(f"T1 refused: nodes {a} and {b} are not neighbours")
    if ed._locked[a] or ed._locked[b]:
        raise TopologyError(f"T1 refused: node {a if ed._locked[a] else b} is locked (on a contour)")
    t = ed._slot(b, a)
    nb, cf = ed._nbf, ed._cff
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
    size = ed._fsize
    merged = int(size[X] + size[Y] - 4)
    if merged < 3:
        raise TopologyError(
            f"T1 refused: faces {X} and {Y} along edge {a}-{b} would merge into a face of {merged} nodes"
        )
    for z, node in ((ZA, a), (ZB, b)):
        left = int(size[z]) - (2 if ZA == ZB else 1)
        if left < 3:
            kind = "end" if ed._fend[z] else "face"
            raise TopologyError(
                f"T1 refused: {kind} {z} at the far side of node {node} would drop to {left} nodes "
                f"(it has {int(size[z])}; at least 3 must remain)"
            )
    rows: dict = {}
    for node, old, new in ((x1, a, y1), (y1, a, x1), (x2, b, y2), (y2, b, x2)):
        row = rows.get(node)
        if row is None:
            row = [int(v) for v in ed._nb[node]]
            rows[node] = row
        row[row.index(old)] = new
    ed._check_rows(rows, (a, b), op)
    # corners of X that survive (not at A or B) are relabelled Y
    relabel = [c for c in ed._walk(3 * a + s) if c // 3 not in (a, b)]
    # the merged face must stay a simple cycle: X and Y share only A and B
    x_nodes = {c // 3 for c in relabel}
    y_nodes = {c // 3 for c in ed._walk(3 * a + (s + 2) % 3)}
    common = (x_nodes & y_nodes) - {a, b}
    if common:
        raise TopologyError(
            f"T1 refused: faces {X} and {Y} along edge {a}-{b} also share node {min(common)}; "
            "the merged face would pass through it twice"
        )
    eX, eY = bool(ed._fend[X]), bool(ed._fend[Y])
    new_end = (eX or eY) if end is None else bool(end)
    undo = {
        "face": Y,
        "edge1": [x1, y1],
        "edge2": [x2, y2],
        "new_nodes": [a, b],
        "new_face": X,
        "rolls": [(1 - s) % 3, (1 - t) % 3],
        "positions": [ed._pts[a].tolist(), ed._pts[b].tolist()],
        "ends": [eY, eX],
    }
    # ---- commit (no refusal below this line)
    sx1 = ed._slot(x1, a)
    sx2 = ed._slot(x2, b)
    for node, row in rows.items():
        ed._nb[node] = row
    for c in relabel:
        cf[c] = Y
    size[Y] = merged
    size[ZA] -= 1
    size[ZB] -= 1
    # x1's slot that held A now holds y1: that corner is in the merged face,
    # the one before it in A's far face (see the module docstring)
    ed._fcorner[Y] = 3 * x1 + sx1
    ed._fcorner[ZA] = 3 * x1 + (sx1 + 2) % 3
    ed._fcorner[ZB] = 3 * x2 + (sx2 + 2) % 3
    ed._fend[Y] = new_end
    ed._falive[X] = False
    ed._fsize[X] = 0
    ed._nf_alive -= 1
    ed._alive[a] = False
    ed._alive[b] = False
    ed._n_alive -= 2
    rec = Operation(1, {"edge": [a, b], "end": new_end}, undo, ed._group)
    ed._push(rec)
    return rec


# ------------------------------------------------------------------ T2
def split_face(
    ed,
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
    M = ed._need_face(face, op)
    x1, y1 = (int(edge1[0]), int(edge1[1]))
    x2, y2 = (int(edge2[0]), int(edge2[1]))
    for x in (x1, y1, x2, y2):
        ed._need_node(x, op)
    if (x1, y1) == (x2, y2):
        raise TopologyError(f"T2 refused: the two edges of face {M} are the same edge {x1}-{y1}")
    cf = ed._cff
    k1 = ed._slot(x1, y1)
    k2 = ed._slot(x2, y2)
    for x, y, k in ((x1, y1, k1), (x2, y2, k2)):
        if k < 0:
            raise TopologyError(f"T2 refused: nodes {x} and {y} are not neighbours")
        if cf[3 * x + k] != M:
            raise TopologyError(f"T2 refused: {x}->{y} is not an edge of face {M} in its counter-clockwise order")
        if ed._locked[x] and ed._locked[y]:
            raise TopologyError(f"T2 refused: edge {x}-{y} joins two locked (contour) nodes")
    sy1 = ed._slot(y1, x1)
    sy2 = ed._slot(y2, x2)
    N1 = int(cf[3 * y1 + sy1])
    N2 = int(cf[3 * y2 + sy2])
    if N1 == M or N2 == M:
        raise TopologyError(
            f"T2 refused: face {M} lies on both sides of edge {x1 if N1 == M else x2}-{y1 if N1 == M else y2}"
        )
    # corners of the second piece: y2 .. x1 along M
    c_start = 3 * y2 + (sy2 + 2) % 3
    c_stop = 3 * x1 + k1
    piece2 = []
    c = c_start
    size_m = int(ed._fsize[M])
    while True:
        piece2.append(c)
        if c == c_stop:
            break
        if len(piece2) > size_m:
            raise TopologyError(f"T2 refused: face {M} does not close between its edges")
        i = c // 3
        j = int(ed._nbf[c])
        c = 3 * j + (ed._slot(j, i) + 2) % 3
    ru, rv = int(rolls[0]) % 3, int(rolls[1]) % 3
    if positions is not None:
        pos = np.asarray(positions, dtype=np.float64).reshape(2, 3)
        place = {"positions": pos.tolist()}
    else:
        t1, t2 = float(at[0]), float(at[1])
        p = ed._pts
        pos = np.stack([p[x1] + t1 * (p[y1] - p[x1]), p[x2] + t2 * (p[y2] - p[x2])])
        place = {"at": [t1, t2]}
    if not np.isfinite(pos).all():
        bad = "u" if not np.isfinite(pos[0]).all() else "v"
        raise TopologyError(
            f"T2 refused: the position of new node {bad} is not finite "
            f"({pos[0 if bad == 'u' else 1].tolist()}, from {place})"
        )
    eM = bool(ed._fend[M])
    e1, e2 = (eM, eM) if ends is None else (bool(ends[0]), bool(ends[1]))
    # allocation may grow arrays; it is the last step that can refuse
    if new_face is not None:
        new_face = int(new_face)
        if new_face < 0 or (new_face < ed._nf and ed._falive[new_face]):
            raise TopologyError(f"T2 refused: new face id {new_face} is negative or in use by a live face")
    u, v = ed._alloc_nodes(new_nodes)
    F = ed._alloc_face(new_face)
    nb, cf = ed._nbf, ed._cff  # may have been reallocated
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
    ed._nb[u] = [row_u[q] for q in ru_idx]
    ed._cf[u] = [cf_u[q] for q in ru_idx]
    ed._nb[v] = [row_v[q] for q in rv_idx]
    ed._cf[v] = [cf_v[q] for q in rv_idx]
    for c in piece2:
        cf[c] = F
    ed._pts[u] = pos[0]
    ed._pts[v] = pos[1]
    ed._alive[u] = True
    ed._alive[v] = True
    ed._locked[u] = False
    ed._locked[v] = False
    ed._n_alive += 2
    n2 = len(piece2) + 2
    ed._fsize[M] = size_m - len(piece2) + 2
    ed._fsize[F] = n2
    ed._fsize[N1] += 1
    ed._fsize[N2] += 1
    ed._fcorner[M] = 3 * u + (-ru) % 3
    ed._fcorner[F] = 3 * v + (-rv) % 3
    ed._falive[F] = True
    ed._fend[M] = e1
    ed._fend[F] = e2
    ed._nf_alive += 1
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
    rec = Operation(2, args, {"edge": [u, v], "end": eM}, ed._group)
    ed._push(rec)
    return rec


# ------------------------------------------------------------------ T3
