"""T5 and T6: a face duplicated or removed, each by one T1 or T2 (docs/MATH.md 6).

Functions of a :class:`~.editor.MeshEditor` ``ed``, bound to it as its methods.
"""

from __future__ import annotations

import numpy as np

from ..errors import TopologyError
from .records import Operation

__all__ = ["refine_face", "refine_faces", "coarsen_face"]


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


def refine_faces(ed, faces) -> list:
    """T5 on many faces at once: :meth:`refine_face` on each, vectorised, in rounds.

    Each round refines, of the faces still to do, those that come first
    among every listed face they share a node with, in a fixed
    pseudo-random order of the face ids (so no two faces of a round share a
    node and no node's row is written twice; and the rounds are few, about
    ``log`` of the count, where the order of ``faces`` would chain
    neighbours of similar priority), all at once with array operations; the
    others wait for a later round, on the mesh as refined so far. Every
    listed face is refined (the order of ``faces`` is not the order applied). Each face is split as
    :meth:`refine_face` splits it, across the pair of roughly opposite edges
    whose neighbouring faces are smallest (their sizes as the round starts),
    new nodes at the midpoints; each split is recorded as its own T2 (group
    ``"T5"``), so the log replays one by one. A face that cannot be split
    that way (it lies on both sides of one of the edges, or an edge joins
    two locked nodes) is left to :meth:`refine_face`, which tries the other
    pairs, and skipped if it refuses too.

    Parameters
    ----------
    faces : sequence of int
        Distinct live faces, in priority order.

    Returns
    -------
    list of Operation
        The T2 records, in the order applied.

    Raises
    ------
    TopologyError
        A face listed twice or missing.
    """
    todo = np.asarray(faces, dtype=np.int64).ravel()
    if len(np.unique(todo)) != len(todo):
        raise TopologyError("T5 refused: a face is listed twice")
    missing = todo[~((todo >= 0) & (todo < ed._nf))]
    if not len(missing):
        missing = todo[~ed._falive[todo]]
    if len(missing):
        ed._need_face(int(missing[0]), "T5")
    start = len(ed.log)
    out = []
    prev = ed._group
    ed._group = "T5"
    try:
        while len(todo):
            todo = _refine_round(ed, todo, out)
    finally:
        ed._group = prev
    if not ed.record:
        return out
    return list(ed.log[start:])


def _slots(nb, i, j):
    """Slot of j in each i's row (vectorised :meth:`_slot`; -1 where absent)."""
    row = nb.reshape(-1, 3)[i]
    hit = row == j[:, None]
    return np.where(hit.any(axis=1), hit.argmax(axis=1), -1)


def _refine_round(ed, todo, out):
    """One round of :func:`refine_faces`: the faces first among their node-sharing listed faces. Returns the rest."""
    nb, cf = ed._nbf, ed._cff
    k = len(todo)
    # the faces' corners, counter-clockwise from any corner (a walk on all faces at once)
    c0 = ed._fcorner[todo].astype(np.int64)
    size = ed._fsize[todo].astype(np.int64)
    pmax = int(size.max())
    cs = np.full((k, pmax), -1, dtype=np.int64)
    c = c0.copy()
    for m in range(pmax):
        live = m < size
        cs[live, m] = c[live]
        i = c // 3
        j = nb[c].astype(np.int64)
        c = 3 * j + (_slots(nb, j, i) + 2) % 3
    nodes = np.where(cs >= 0, cs // 3, -1)
    # a round takes the faces that come first among the listed faces sharing a node with them, by a
    # multiplicative hash of the id (a bijection on 32-bit ids: no ties; the smallest is always taken)
    top = np.iinfo(np.int64).max
    key = (todo * 2654435761) % (1 << 32)
    rank = np.full(ed._nf, top, dtype=np.int64)
    rank[todo] = key
    node_best = np.min(rank[cf.reshape(-1, 3)[np.maximum(nodes, 0)]], axis=2)  # (k, pmax)
    node_best = np.where(nodes >= 0, node_best, top)
    take = node_best.min(axis=1) == key
    rest = todo[~take]
    sel = np.flatnonzero(take)
    if not len(sel):  # cannot happen: the face of the smallest key comes first
        raise TopologyError("T5 round selected no face")
    M, cs, nodes, p = todo[sel], cs[sel], nodes[sel], size[sel]
    r = np.arange(len(sel))
    # across[i]: the size of the face beyond edge ring[i] -> ring[i + 1]
    nxt = np.take_along_axis(nodes, (np.arange(pmax)[None, :] + 1) % p[:, None], axis=1)
    x, y = np.maximum(nodes, 0), np.maximum(nxt, 0)
    sy = _slots(nb, y.ravel(), x.ravel()).reshape(x.shape)
    beyond = cf[3 * y + np.maximum(sy, 0)].astype(np.int64)
    across = np.where(nodes >= 0, ed._fsize[beyond], 0)
    h = p // 2
    opp = (np.arange(pmax)[None, :] + h[:, None]) % p[:, None]
    score = across + np.take_along_axis(across, opp, axis=1)
    score = np.where(np.arange(pmax)[None, :] < p[:, None], score, np.iinfo(np.int64).max)
    i1 = score.argmin(axis=1)  # the first of the best pairs, as refine_face's stable sort
    i2 = (i1 + h) % p
    x1, y1, x2, y2 = nodes[r, i1], nxt[r, i1], nodes[r, i2], nxt[r, i2]
    k1, k2 = cs[r, i1] % 3, cs[r, i2] % 3
    sy1, sy2 = sy[r, i1], sy[r, i2]
    N1, N2 = beyond[r, i1], beyond[r, i2]
    bad = (N1 == M) | (N2 == M) | (ed._locked[x1] & ed._locked[y1]) | (ed._locked[x2] & ed._locked[y2])
    if bad.any():  # refine_face tries the other pairs, or refuses
        for f in M[bad].tolist():
            try:
                out.append(ed.refine_face(f))
            except TopologyError:
                pass
        keep = ~bad
        M, cs, nodes, p, i1, i2 = M[keep], cs[keep], nodes[keep], p[keep], i1[keep], i2[keep]
        x1, y1, x2, y2, k1, k2, sy1, sy2, N1, N2 = (a[keep] for a in (x1, y1, x2, y2, k1, k2, sy1, sy2, N1, N2))
    n = len(M)
    if not n:
        return rest
    # ids as refine_face would take them one after another: u, v = 2 fresh nodes, F = 1 fresh face each
    n0, f0 = ed._n, ed._nf
    ed._alloc_nodes((n0 + 2 * n - 2, n0 + 2 * n - 1))
    ed._alloc_face(f0 + n - 1)
    nb, cf = ed._nbf, ed._cff  # may have been reallocated
    u = n0 + 2 * np.arange(n)
    v = u + 1
    F = f0 + np.arange(n)
    pts = ed._pts
    pu = pts[x1] + 0.5 * (pts[y1] - pts[x1])  # split_face's arithmetic, so a replay gives the same positions
    pv = pts[x2] + 0.5 * (pts[y2] - pts[x2])
    # piece 2 (y2 .. x1 along M) goes to F: ring positions i2 + 1 .. i1, cyclically
    pos = np.arange(pmax)[None, :]
    off = (pos - (i2[:, None] + 1)) % p[:, None]
    n2 = (i1 - i2 - 1) % p + 1  # corners in piece 2
    in2 = (off < n2[:, None]) & (pos < p[:, None])
    eM = ed._fend[M].copy()
    # ---- commit (no face of this round shares a node with another: the writes do not overlap)
    nb[3 * x1 + k1] = u
    nb[3 * y1 + sy1] = u
    nb[3 * x2 + k2] = v
    nb[3 * y2 + sy2] = v
    ed._nb[u] = np.stack([y1, v, x1], axis=1)
    ed._cf[u] = np.stack([M, F, N1], axis=1)
    ed._nb[v] = np.stack([y2, u, x2], axis=1)
    ed._cf[v] = np.stack([F, M, N2], axis=1)
    cf[cs[in2]] = np.broadcast_to(F[:, None], in2.shape)[in2]
    pts[u] = pu
    pts[v] = pv
    ed._alive[u] = True
    ed._alive[v] = True
    ed._locked[u] = False
    ed._locked[v] = False
    ed._n_alive += 2 * n
    ed._fsize[M] = p - n2 + 2
    ed._fsize[F] = n2 + 2
    np.add.at(ed._fsize, N1, 1)
    np.add.at(ed._fsize, N2, 1)
    ed._fcorner[M] = 3 * u
    ed._fcorner[F] = 3 * v
    ed._falive[F] = True
    ed._fend[F] = eM
    ed._nf_alive += n
    group = ed._group
    for m_, a, b, c, d, uu, vv, ff, e in zip(  # the records, one per T2 (the log replays one by one)
        *(z.tolist() for z in (M, x1, y1, x2, y2, u, v, F, eM))
    ):
        args = {
            "face": m_,
            "edge1": [a, b],
            "edge2": [c, d],
            "new_nodes": [uu, vv],
            "new_face": ff,
            "rolls": [0, 0],
            "ends": [e, e],
            "at": [0.5, 0.5],
        }
        rec = Operation(2, args, {"edge": [uu, vv], "end": e}, group)
        ed._push(rec)
        out.append(rec)
    return rest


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
