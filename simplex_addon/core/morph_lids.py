"""A closed end's lid (issue 12): T2s that cut the end into faces of A's size, laid out as a dome off A.

Where B has no end where A has one, T closes A's end (:func:`~.metamorphosis._close_ends`): a T2
across it, then T2s on the pieces. T5 on its own (:func:`~.topology.resolution.refine_face`) splits a
face across the two opposite edges whose faces across are smallest: inside an end those are always
the ring's edges (A's faces across them, the lid's own are larger), so every new node lands on the
ring and the lid is a ladder of strips from one side of the end to the other, each face's fan a
sheet through A's inside (face.obj's end, 358 nodes: 254 new nodes, one with all three faces in the
lid; 127 folded nodes and 292 crossing pairs on A closed, before any fit).

:func:`split_lid` chooses each cut by the lid's geometry instead: in the plane of the end's ring,
the shortest cut between two edges' midpoints that leaves each piece at least :data:`BALANCE` of
the face's area, until every piece is no larger than :data:`LID_FACE` times A's mean face and has
at most ``max_size`` nodes. The cuts cross the lid's own edges, so the lid gets nodes inside it.
:func:`lay_dome` then puts the nodes inside the lid on a harmonic disc spanning the ring (one
sparse solve) lifted off it by a bump (the discrete Poisson solution, zero on the ring) of
:data:`DOME` times the ring's radius, on the side away from A's surface near the ring (as
:func:`~.morph_ends.cap_loops` caps B), and :func:`_unfold_lid` relaxes any fold left along the ring
(:class:`~.fitting.FoldRelaxer`, the lid's nodes only). A's own nodes never move: T's inverse gives A
back to the bit.

Measured on A closed (folded nodes / crossing pairs, before -> after): face.obj 127 / 292 -> 0 / 0
(2,612 -> 3,832 nodes), halftunnel.off's three ends 0 / 94 -> 0 / 0 (1,714 -> 2,234 nodes); the
starts of benchmarks/bench_metamorphosis.py's pairs in the commit that made this module.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix, identity
from scipy.sparse.linalg import spsolve

from .errors import TopologyError
from .mesh import SimplexMesh, face_walk

__all__ = ["BALANCE", "DOME", "LID_FACE", "close_end", "face_area", "lay_dome", "split_lid"]

#: Each piece of a cut keeps at least this share of the face's area (where some cut does).
BALANCE = 0.3
#: The dome's height over the ring's harmonic disc, as a fraction of the ring's mean radius.
DOME = 0.5
#: The lid's faces are cut down to this many times A's mean face area.
LID_FACE = 2.0
#: Rings of A's nodes round an end whose side of the ring's plane says where A is (the dome goes the other way).
SIDE_RINGS = 6


def face_area(mesh: SimplexMesh) -> float:
    """A's mean face area (the norm of each face's vector area; ends left out)."""
    off, fv, sizes, fo, nxt = face_walk(mesh)
    p = np.asarray(mesh.points, dtype=np.float64)
    c = np.cross(p[fv], p[fv[nxt]])
    a = np.stack([np.bincount(fo, c[:, j], len(sizes)) for j in range(3)], axis=1)
    keep = ~np.asarray(mesh.face_is_end, dtype=bool)
    norms = 0.5 * np.linalg.norm(a, axis=1)[keep]
    return float(norms.mean()) if len(norms) else 0.0


def _plane(points: np.ndarray):
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    return c, vt


def _best_cut(q: np.ndarray, min_piece: int):
    """The edges ``(i, j)`` (``i < j``) of polygon ``q`` (p, 2) cut between their midpoints, or None."""
    p = len(q)
    qn = np.roll(q, -1, axis=0)
    m = 0.5 * (q + qn)
    cr = q[:, 0] * qn[:, 1] - q[:, 1] * qn[:, 0]
    cum = np.concatenate([[0.0], np.cumsum(cr)])
    total = cum[-1]
    sign = 1.0 if total >= 0 else -1.0
    i, j = np.triu_indices(p, 1)
    n1 = j - i  # nodes q[i+1 .. j] in the first piece, plus the two new ones
    ok = (n1 + 2 >= min_piece) & (p - n1 + 2 >= min_piece)
    if not ok.any():
        return None
    i, j = i[ok], j[ok]

    def x(a, b):
        return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]

    a1 = x(m[i], q[(i + 1) % p]) + (cum[j] - cum[i + 1]) + x(q[j], m[j]) + x(m[j], m[i])
    a1 *= sign
    whole = abs(total)
    share = np.minimum(a1, whole - a1) / max(whole, 1e-300)
    length = np.linalg.norm(m[i] - m[j], axis=1)
    fair = share >= BALANCE
    if fair.any():
        k = np.flatnonzero(fair)[np.argmin(length[fair])]
    else:
        k = int(np.argmax(share))
    return int(i[k]), int(j[k])


def split_lid(ed, face: int, target_area: float, max_size: int, ends=None) -> list:
    """Cut ``face`` (an end's ring, or a lid piece) by T2s into faces of at most ``target_area`` and ``max_size``.

    Each cut is :func:`_best_cut` in the plane of the face's ring (the new nodes at the edges'
    midpoints); ``ends`` is the first T2's end flags (``(False, False)`` closes an end). The faces made, in
    order (``face`` first).
    """
    ring0 = ed.face_nodes(int(face))
    centre, vt = _plane(ed.points[ring0])
    axes = vt[:2]
    todo = [int(face)]
    made = [int(face)]
    first = True
    while todo:  # one cut per lid face made: a few hundred for a large end
        f = todo.pop()
        if not todo:  # cuts add nodes to the faces across them: any lid face grown past max_size is cut again
            todo = [g for g in made if g != f and ed.is_face(g) and int(ed._fsize[g]) > max_size]
        ring = ed.face_nodes(f)
        p = len(ring)
        q = (ed.points[ring] - centre) @ axes.T
        cr = q[:, 0] * np.roll(q[:, 1], -1) - q[:, 1] * np.roll(q[:, 0], -1)
        area = 0.5 * abs(float(cr.sum()))
        if p <= max_size and area <= target_area and not first:
            continue
        if p < 4:
            continue
        cut = _best_cut(q, 4 if p >= 6 else 3)
        if cut is None:
            continue
        i, j = cut
        try:
            op = ed.split_face(
                f,
                (ring[i], ring[(i + 1) % p]),
                (ring[j], ring[(j + 1) % p]),
                ends=ends if first else None,
            )
        except TopologyError:
            if first:
                raise
            continue
        first = False
        g = int(op.args["new_face"])
        made.append(g)
        todo += [f, g]
    return made


def lay_dome(ed, ops, side_points: np.ndarray, dome: float = DOME) -> None:
    """Nodes made by ``ops`` (the lid's T2s) with all three faces in the lid: a harmonic disc lifted into a dome.

    ``side_points`` are A's points near the ring (the dome bulges away from their side of the ring's plane).
    """
    faces = {int(ops[0].args["face"])} | {int(op.args["new_face"]) for op in ops}
    made = np.array([u for op in ops for u in op.args["new_nodes"]], dtype=np.int64)
    in_lid = np.isin(ed.corner_faces[made], list(faces)).all(axis=1)
    inner = made[in_lid]
    if not len(inner):
        return
    loc = np.full(ed.n_node_ids, -1)
    loc[inner] = np.arange(len(inner))
    nb = ed.neighbors[inner].astype(np.int64)
    rows = np.repeat(np.arange(len(inner)), 3)
    cols = nb.ravel()
    free = loc[cols] >= 0
    a = coo_matrix((np.full(int(free.sum()), 1.0 / 3.0), (rows[free], loc[cols[free]])), shape=(len(inner),) * 2)
    lap = (identity(len(inner)) - a).tocsc()
    rhs = np.zeros((len(inner), 3))
    np.add.at(rhs, rows[~free], ed.points[cols[~free]] / 3.0)
    x = np.asarray(spsolve(lap, rhs)).reshape(-1, 3)
    if dome > 0:
        rim = ed.points[np.unique(cols[~free])]
        c, vt = _plane(rim)
        normal = vt[2]
        side = float(((np.asarray(side_points) - c) @ normal).mean()) if len(side_points) else 0.0
        up = -np.sign(side) * normal if side else normal
        radius = float(np.linalg.norm(rim - c, axis=1).mean())
        h = np.asarray(spsolve(lap, np.ones(len(inner)))).ravel()
        h /= max(float(h.max()), 1e-300)
        x = x + (dome * radius * h)[:, None] * up
    ed.points[inner] = x


def _near_ring(mesh: SimplexMesh, ring, rings: int = SIDE_RINGS) -> np.ndarray:
    """A's points within ``rings`` rings of the end's ``ring`` (its nodes left out)."""
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    on = np.zeros(mesh.n_nodes, dtype=bool)
    on[np.asarray(ring, dtype=np.int64)] = True
    near = on.copy()
    for _ in range(int(rings)):
        near = near | near[nb[:, 0]] | near[nb[:, 1]] | near[nb[:, 2]]
    return np.asarray(mesh.points)[near & ~on]


def _unfold_lid(ed, ops) -> None:
    """The lid's nodes (``ops``' new nodes, on the ring's edges too) moved off folds (:class:`~.fitting.FoldRelaxer`).

    A lid face along the ring takes a run of the ring's nodes, which zig-zag off the dome (face.obj's end:
    8 folded nodes after :func:`lay_dome`, none after); every other node stays where it is. Kept only
    where it folds less and crosses no more (:func:`~.intersect.mesh_self_intersections`).
    """
    from .fitting import FoldRelaxer, fold_count
    from .intersect import mesh_self_intersections

    mesh, id_map = ed.to_mesh()
    folds = fold_count(mesh)
    if not folds:
        return
    ids = np.asarray(id_map.node_ids)
    lid = np.isin(ids, [u for op in ops for u in op.args["new_nodes"]])
    q, left = FoldRelaxer(mesh, fixed=~lid)(mesh.points)
    if left < folds and mesh_self_intersections(mesh, q).count <= mesh_self_intersections(mesh).count:
        ed.points[ids[lid]] = q[lid]


def close_end(ed, mesh: SimplexMesh, face: int, max_size: int, dome: float = DOME, scale: float = LID_FACE) -> int:
    """Close end ``face`` of ``mesh`` (editor ids = its indices): :func:`split_lid`, then :func:`lay_dome`.

    The T2 records are given the laid positions explicitly, so a replay of T on A builds the same lid.
    Returns the log index of the first T2.
    """
    from .topology.records import Operation

    ring = ed.face_nodes(int(face))
    step = len(ed.log)
    split_lid(ed, int(face), scale * face_area(mesh), max_size, ends=(False, False))
    ops = ed.log[step:]
    lay_dome(ed, ops, _near_ring(mesh, [x for x in ring if x < mesh.n_nodes]), dome)
    _unfold_lid(ed, ops)
    for k, op in enumerate(ops):
        args = {key: v for key, v in op.args.items() if key != "at"}
        args["positions"] = ed.points[list(op.args["new_nodes"])].tolist()
        ed.log[step + k] = Operation(op.kind, args, op.undo, op.group)
    return step
