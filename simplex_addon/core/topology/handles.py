"""T3 (handle creation or fusion of two faces) and T4 (cutting along a contour), inverses (docs/MATH.md 6).

Functions of a :class:`~.editor.MeshEditor` ``ed``, bound to it as its methods.
"""

from __future__ import annotations

import numpy as np

from ..contours import ContourError, path_problem
from ..errors import TopologyError
from .records import Operation

__all__ = ["join_faces", "join_faces_equalized", "cut_contour", "cut_cycle", "merge_faces"]


def _ring(ed, f, start, op):
    """Nodes of face f counter-clockwise from ``start`` and their corners in f."""
    if start is None:
        c0 = int(ed._fcorner[f])
    else:
        start = ed._need_node(start, op)
        k = ed._corner_in(start, f)
        if k < 0:
            raise TopologyError(f"{op} refused: node {start} is not on face {f}")
        c0 = 3 * start + k
    cs = ed._walk(c0)
    return [c // 3 for c in cs], [c % 3 for c in cs]


def join_faces(ed, face1, face2, *, start=None) -> Operation:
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
    f1 = ed._need_face(face1, op)
    f2 = ed._need_face(face2, op)
    if f1 == f2:
        raise TopologyError(f"T3 refused: face {f1} cannot be joined with itself")
    p = int(ed._fsize[f1])
    q = int(ed._fsize[f2])
    if p != q:
        raise TopologyError(
            f"T3 refused: faces {f1} and {f2} have {p} and {q} nodes; equalise them first "
            "(join_faces_equalized does it with recorded T2 splits)"
        )
    a, ca = ed._ring(f1, None if start is None else start[0], op)
    bccw, cb = ed._ring(f2, None if start is None else start[1], op)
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
        pa = ed._pts[a]
        pb = ed._pts[b]
        cost = [float(((pa - np.roll(pb, -r, axis=0)) ** 2).sum()) for r in range(p)]
        r = int(np.argmin(cost))
        b = b[r:] + b[:r]
        db = db[r:] + db[:r]
    cf = ed._cff
    rows = {}
    new_cf = {}
    for k in range(p):
        ak, ck = a[k], ca[k]
        bk, dk = b[k], db[k]
        row = [int(x) for x in ed._nb[ak]]
        row[ck] = bk
        row[(ck + 1) % 3] = b[k - 1]
        rows[ak] = row
        row = [int(x) for x in ed._nb[bk]]
        row[dk] = ak
        row[(dk + 1) % 3] = a[(k + 1) % p]
        rows[bk] = row
        # a_k's corner between b_k and b_{k-1} joins the face past f2's edge b_k b_{k-1};
        # b_k's corner between a_k and a_{k+1} joins the face past f1's edge a_k a_{k+1}
        h = int(cf[3 * bk + (dk + 2) % 3])
        g = int(cf[3 * ak + (ck + 2) % 3])
        if h in (f1, f2) or g in (f1, f2):
            raise TopologyError(f"T3 refused: face {f1 if g == f1 else f2} lies on both sides of one of its edges")
        new_cf[3 * ak + ck] = h
        new_cf[3 * bk + dk] = g
    ed._check_rows(rows, (), op)
    # every face that gains a node must not contain it already (faces stay simple)
    members: dict = {}
    for c, g in new_cf.items():
        if g not in members:
            members[g] = {cc // 3 for cc in ed._walk(int(ed._fcorner[g]))}
        if c // 3 in members[g]:
            raise TopologyError(
                f"T3 refused: face {g} touches both faces {f1} and {f2} at node {c // 3}; "
                "joining would make it pass through that node twice"
            )
    contour = [x for k in range(p) for x in (a[k], b[k])]
    e1, e2 = bool(ed._fend[f1]), bool(ed._fend[f2])
    # ---- commit
    for node, row in rows.items():
        ed._nb[node] = row
    for c, g in new_cf.items():
        cf[c] = g
        ed._fsize[g] += 1
    for f in (f1, f2):
        ed._falive[f] = False
        ed._fsize[f] = 0
    ed._nf_alive -= 2
    rec = Operation(
        3,
        {"faces": [f1, f2], "start": [a[0], b[0]]},
        {"contour": contour, "new_faces": [f1, f2], "ends": [e1, e2]},
        ed._group,
    )
    ed._push(rec)
    return rec


def join_faces_equalized(ed, face1, face2, *, start=None) -> list:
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
    f1 = ed._need_face(face1, "T3")
    f2 = ed._need_face(face2, "T3")
    out = []
    prev = ed._group
    mark = (ed._n, ed._nf, len(ed.log))
    ed._group = "T3"
    try:
        while int(ed._fsize[f1]) != int(ed._fsize[f2]):
            small = f1 if ed._fsize[f1] < ed._fsize[f2] else f2
            other = f2 if small == f1 else f1
            out.append(ed._grow_face(small, other))
        out.append(ed.join_faces(f1, f2, start=start))
    except TopologyError:
        ed._roll_back(out, mark)  # all or nothing: the equalising T2s are taken back
        raise
    finally:
        ed._group = prev
    return out


def _roll_back(ed, ops, mark) -> None:
    """Undo ``ops`` (applied last, in order) and forget them: the editor is as at ``mark``."""
    record, ed.record = ed.record, False
    try:
        for op in reversed(ops):
            ed.apply(op.inverse())
    finally:
        ed.record = record
    n, nf, n_log = mark
    del ed.log[n_log:]
    ed._n, ed._nf = n, nf


def _grow_face(ed, f, avoid) -> Operation:
    """One T2 in a neighbour of f that inserts a node on f's longest edge."""
    ring = ed.face_nodes(f)
    p = ed._pts
    m = len(ring)
    lengths = [float(np.sum((p[ring[(i + 1) % m]] - p[ring[i]]) ** 2)) for i in range(m)]
    for i in np.argsort(lengths)[::-1]:
        x, y = ring[int(i)], ring[(int(i) + 1) % m]
        # in the neighbouring face g the edge runs y -> x
        sy = ed._slot(y, x)
        g = int(ed._cff[3 * y + sy])
        if g in (f, avoid):
            continue
        gring = ed._walk(3 * y + sy)
        gn = [c // 3 for c in gring]
        q = len(gn)
        for off in sorted(range(1, q), key=lambda o: abs(o - q // 2)):
            x2, y2 = gn[off], gn[(off + 1) % q]
            if (x2, y2) == (y, x):
                continue
            s2 = ed._slot(y2, x2)
            across = int(ed._cff[3 * y2 + s2])
            if across in (f, avoid, g):
                continue
            try:
                return ed.split_face(g, (y, x), (x2, y2))
            except TopologyError:
                continue
    raise TopologyError(f"T3 refused: face {f} cannot be grown by a T2 in any neighbouring face")


# ------------------------------------------------------------------ T4
def cut_contour(ed, contour, *, new_faces=None, ends=(False, False)) -> Operation:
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
    op = "T4"
    c = [int(x) for x in contour]
    for x in c:
        ed._need_node(x, op)
    msg = path_problem(c, lambda i, j: ed._slot(i, j) >= 0, min_length=6)
    if msg:
        raise ContourError(f"T4 refused: {msg}")
    L = len(c)
    if L % 2:
        raise ContourError(f"T4 refused: a zig-zag contour has an even number of nodes; this one has {L}")
    # side of each node's third neighbour: 'a' if its row reads next, prev, third
    side = []
    for i in range(L):
        sp = ed._slot(c[i], c[i - 1])
        sn = ed._slot(c[i], c[(i + 1) % L])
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
    ca = [ed._slot(a[k], b[k]) for k in range(p)]
    db = [ed._slot(b[k], a[k]) for k in range(p)]
    rows = {}
    loss: dict = {}
    for k in range(p):
        row = [int(x) for x in ed._nb[a[k]]]
        row[ca[k]] = a[(k + 1) % p]
        row[(ca[k] + 1) % 3] = a[k - 1]
        rows[a[k]] = row
        row = [int(x) for x in ed._nb[b[k]]]
        row[db[k]] = b[k - 1]
        row[(db[k] + 1) % 3] = b[(k + 1) % p]
        rows[b[k]] = row
        for g in (int(ed._cff[3 * a[k] + ca[k]]), int(ed._cff[3 * b[k] + db[k]])):
            loss[g] = loss.get(g, 0) + 1
    for g, n_lost in loss.items():
        left = int(ed._fsize[g]) - n_lost
        if left < 3:
            kind = "end" if ed._fend[g] else "face"
            raise TopologyError(
                f"T4 refused: {kind} {g} along the contour would drop to {left} nodes (it has {int(ed._fsize[g])})"
            )
    ed._check_rows(rows, (), op)
    if new_faces is not None:
        for fid in new_faces:
            fid = int(fid)
            if fid < ed._nf and ed._falive[fid]:
                raise TopologyError(f"T4 refused: new face id {fid} is in use by a live face")
        if int(new_faces[0]) == int(new_faces[1]):
            raise TopologyError(f"T4 refused: the two new faces need distinct ids; got {int(new_faces[0])} twice")
    fa = ed._alloc_face(None if new_faces is None else new_faces[0])
    ed._falive[fa] = True  # reserve it so the second allocation differs
    fb = ed._alloc_face(None if new_faces is None else new_faces[1])
    cf = ed._cff
    # ---- commit
    for node, row in rows.items():
        ed._nb[node] = row
    for g, n_lost in loss.items():
        ed._fsize[g] -= n_lost
    for k in range(p):
        h = int(cf[3 * a[k] + ca[k]])
        g = int(cf[3 * b[k] + db[k]])
        # surviving corners of the faces that lost a node (see join_faces)
        ed._fcorner[h] = 3 * b[k] + (db[k] + 2) % 3
        ed._fcorner[g] = 3 * a[k] + (ca[k] + 2) % 3
    for k in range(p):
        cf[3 * a[k] + ca[k]] = fa
        cf[3 * b[k] + db[k]] = fb
    for f, first, e in ((fa, 3 * a[0] + ca[0], ends[0]), (fb, 3 * b[0] + db[0], ends[1])):
        ed._falive[f] = True
        ed._fsize[f] = p
        ed._fcorner[f] = first
        ed._fend[f] = bool(e)
    ed._nf_alive += 2
    rec = Operation(
        4,
        {"contour": c, "new_faces": [fa, fb], "ends": [bool(ends[0]), bool(ends[1])]},
        {"faces": [fa, fb], "start": [a[0], b[0]]},
        ed._group,
    )
    ed._push(rec)
    return rec


def _third_side(ed, prev, node, nxt) -> bool:
    """True when ``node``'s third neighbour (not ``prev``, not ``nxt``) lies on the contour's 'a' side (T4's test)."""
    return (ed._slot(node, nxt) + 1) % 3 == ed._slot(node, prev)


def cut_cycle(ed, cycle, *, ends=(False, False)) -> list:
    """T4 along any closed path of nodes: T2s first make it a zig-zag, then the cut (handle removal).

    A T4 cuts along a zig-zag contour, whose nodes have their third neighbour alternately on
    either side. Where two consecutive nodes of ``cycle`` have theirs on the same side, a T2
    splits the face on the other side across the edge between them and an edge of that face
    off the path: its new node on the path has its third neighbour on the other side. The
    path becomes a zig-zag (an even number of nodes, alternating) and T4 cuts along it; the
    two new faces close the cut (``ends`` False) or become ends. Every step is recorded with
    group ``"T4"``; all or nothing.

    Parameters
    ----------
    cycle : sequence of int
        Editor node ids, consecutive ones neighbours, the last next to the first, no repeat.
    ends : (bool, bool)

    Returns
    -------
    list of Operation
        The T2s, then the T4.

    Raises
    ------
    TopologyError
        A path that is not closed or repeats a node, a face along it that no T2 can split, or
        the T4's own refusals (a face along the cut that would drop below three nodes).
    """
    c = [ed._need_node(x, "T4") for x in cycle]
    if len(set(c)) != len(c) or len(c) < 3:
        raise TopologyError(f"T4 refused: the cycle of {len(c)} nodes repeats a node or is too short")
    for i in range(len(c)):
        if ed._slot(c[i], c[(i + 1) % len(c)]) < 0:
            raise TopologyError(f"T4 refused: nodes {c[i]} and {c[(i + 1) % len(c)]} of the cycle are not neighbours")
    out = []
    prev = ed._group
    mark = (ed._n, ed._nf, len(ed.log))
    ed._group = "T4"
    try:
        i = 0
        while i < len(c):  # one pass; an insertion lengthens the path behind i, never ahead
            L = len(c)
            x, y = c[i], c[(i + 1) % L]
            sx = _third_side(ed, c[i - 1], x, y)
            sy = _third_side(ed, x, y, c[(i + 2) % L])
            if sx != sy:
                i += 1
                continue
            # the face along x-y without x's third neighbour: both x's and y's path corners are in it
            tx = [v for v in ed._nb[x] if v not in (c[i - 1], y)][0]
            f_xy = int(ed._cff[3 * x + ed._slot(x, y)])  # holds x -> y counter-clockwise
            f_yx = int(ed._cff[3 * y + ed._slot(y, x)])
            face, e1 = (f_xy, (x, y)) if tx not in ed.face_nodes(f_xy) else (f_yx, (y, x))
            ring = ed.face_nodes(face)
            m = len(ring)
            k = ring.index(e1[0])
            on_path = set(c)
            split = None
            for off in sorted(range(1, m), key=lambda o: abs(o - m // 2)):
                a2, b2 = ring[(k + off) % m], ring[(k + off + 1) % m]
                if (a2, b2) == e1 or (a2 in on_path and b2 in on_path):
                    continue
                try:
                    split = ed.split_face(face, e1, (a2, b2))
                    break
                except TopologyError:
                    continue
            if split is None:
                raise TopologyError(f"T4 refused: face {face} along the cycle cannot be split to make it a zig-zag")
            out.append(split)
            c.insert(i + 1, int(split.args["new_nodes"][0]))
            i += 1
        out.append(ed.cut_contour(c, ends=ends))
    except TopologyError:
        ed._roll_back(out, mark)
        raise
    finally:
        ed._group = prev
    return out


# ------------------------------------------------------- merging a patch
def merge_faces(ed, faces, seed=None) -> list:
    """Merge a patch of faces into one face by recorded T1s (each the inverse of a T2).

    The seed face absorbs a patch face across an edge they share: ``T1(y, x)`` for an edge
    ``x -> y`` of the seed's ring (counter-clockwise), which deletes ``x`` and ``y`` and keeps
    the seed's id (docs/MATH.md 6: the two faces along the edge merge, the faces at the far
    corners lose a node each). Faces that T1 refuses (the merge would pass through a node
    twice, a far face would drop below three nodes) wait for a later round; rounds go on
    until none succeeds. The seed's ring ends up the patch's boundary, where the patch is a
    disk. Every step is recorded with group ``"T3"``: the merge is part of a handle.

    Parameters
    ----------
    faces : sequence of int
        The patch (editor face ids, no ends).
    seed : int, optional
        The face that keeps its id (default: the first of ``faces``).

    Returns
    -------
    list of Operation
        The T1 steps, in order.

    Raises
    ------
    TopologyError
        A face of the patch that does not exist or is an end.
    """
    patch = [ed._need_face(f, "merge") for f in faces]
    big = patch[0] if seed is None else ed._need_face(seed, "merge")
    for f in set(patch) | {big}:
        if ed._fend[f]:
            raise TopologyError(f"merge refused: face {f} is an end")
    todo = set(patch) - {big}
    out = []
    prev = ed._group
    ed._group = "T3"
    try:
        progress = True
        while todo and progress:
            progress = False
            ring = ed.face_nodes(big)
            m = len(ring)
            for i in range(m):
                x, y = ring[i], ring[(i + 1) % m]
                if not (ed.is_node(x) and ed.is_node(y)) or ed._slot(x, y) < 0:
                    continue  # the ring changed under an earlier merge of this round
                across = int(ed._cff[3 * y + ed._slot(y, x)])
                if across not in todo or int(ed._cff[3 * x + ed._slot(x, y)]) != big:
                    continue
                try:
                    out.append(ed.remove_edge(y, x))
                except TopologyError:
                    continue
                todo.discard(across)
                progress = True
    finally:
        ed._group = prev
    return out


# ------------------------------------------------------------- T5 / T6
