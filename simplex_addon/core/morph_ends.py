"""Metamorphosis onto a target with ends: B's holes capped for the fit, then opened as ends (docs/MATH.md 7.4a).

A target B with ends (an open triangle surface: a disc, a tube, a scan with holes) is planned
in three steps, on top of the closed planner (:func:`~.metamorphosis.plan_morph`):

1. **B capped.** Every boundary loop of B (:func:`boundary_loops`) is closed by a cap
   (:func:`cap_loops`): rings of the loop drawn in towards its centroid, a flat cone made of
   triangles about B's boundary edge in size. The capped B is closed, of B's genus (ends are
   counted as faces there). The closed planner computes T(A -> capped B): A's ends closed,
   handles cut or joined, the fit's T5s.
2. **The ends opened.** On the fitted copy, the faces whose centroid lies closer to cap ``k``
   than to B's own surface are the lid over B's hole ``k``: the largest connected patch of them,
   with the patch's own holes filled (a disc). They are merged into one face by recorded T1s,
   each flagging the merged face an end (:func:`open_lids`). Each T1's inverse is a T2, so T's
   inverse closes the end again with the lid's nodes put back (a harmonic disc where the
   points are not A's: :meth:`~.metamorphosis.MorphPlan.undo`).
3. **The open copy fitted to B.** The copy with its ends is fitted to B's own triangles (the
   refits of the closed planner, which keep the structure): the end's ring is pulled onto B's
   boundary loop, the rest onto B.

The plan's legs: the ends open where their lids are smaller. With a handle joined between two
legs, the ends open there too (on the second leg's start). Otherwise at frame 0 on A (T's last
steps on A: the lid is A's surface over B's hole, one leg), or, where the lids take less of the
copy than of A (sphere -> face.obj: 47 % against 53 %), once the closed morph has carried A onto
the capped B: leg 1 is the closed morph, leg 2 the open copy's own fit from there.
:attr:`~.metamorphosis.MorphPlan.events` records each as ``"end opened"``: its step in T, the
ring, the lid's centroid on A and on the copy, the ring's length, the lid's area on A and on the
copy (``lid_area``, fractions of each surface), its faces and T1s, and ``when``.

Measured (benchmarks/bench_metamorphosis.py): sphere -> face.obj 0.03 / 0.12 % and 0.04 / 0.14 %
(mean / p95 of B's diagonal, copy to B and B to copy), sphere -> halftunnel.off (3 ends) 0.04 /
0.13 % and 0.04 / 0.15 %, eight -> eight.hole.off (genus 2, 1 end) 0.06 / 0.17 % and 0.06 / 0.18 %,
each with no folded node and no crossing on the copy.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .convert import to_triangles
from .errors import MeshInputError, TopologyError
from .fitting import MeshTarget, fold_count
from .mesh import SimplexMesh
from .topology import MeshEditor, Transformation

__all__ = ["boundary_loops", "cap_loops", "open_lids", "plan_open_target"]


def boundary_loops(triangles) -> list:
    """B's boundary loops: ``[(m,) int64 vertex indices, ...]``, each in the order of B's boundary edges.

    A boundary edge is a directed edge ``a -> b`` of one triangle whose reverse is in none;
    following them from vertex to vertex walks each loop once (B's orientation kept, so a cap
    triangle ``(b, a, c)`` is oriented as B is).

    Raises
    ------
    MeshInputError
        A boundary vertex where two loops touch (a pinch): what and where.
    """
    t = np.asarray(triangles, dtype=np.int64)
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    n = int(t.max()) + 1 if len(t) else 0
    key = e[:, 0] * n + e[:, 1]
    rev = e[:, 1] * n + e[:, 0]
    b = e[~np.isin(key, rev)]
    if not len(b):
        return []
    starts, counts = np.unique(b[:, 0], return_counts=True)
    if (counts > 1).any():
        bad = starts[counts > 1]
        raise MeshInputError(
            f"the target's boundary passes {len(bad)} vertex(es) twice (two ends touching; first: vertex "
            f"{int(bad[0])}): its ends cannot be capped"
        )
    nxt = dict(zip(b[:, 0].tolist(), b[:, 1].tolist()))
    loops = []
    while nxt:  # one walk per boundary vertex (a few hundred)
        a0, a = next(iter(nxt.items()))
        loop = [a0]
        del nxt[a0]
        while a != a0:
            loop.append(a)
            a = nxt.pop(a)
        loops.append(np.asarray(loop, dtype=np.int64))
    return loops


#: A cap's height over its loop's plane, as a fraction of the loop's radius (a paraboloid away from B).
CAP_DOME = 0.3


def cap_loops(vertices, triangles, loops=None, max_rings: int = 12, dome: float = CAP_DOME):
    """B with every boundary loop closed by a cap: ``(vertices, triangles, cap_of_triangle)``.

    Each cap is rings of the loop drawn in towards its centroid ``c`` (``c + f (loop - c)``, ``f = 1 - r/R``,
    ``R`` rings about one boundary edge apart, at most ``max_rings``) lifted off the loop's plane by
    ``dome * radius * (1 - f^2)`` on the side away from B's triangles next to the loop, and the apex:
    triangles about B's boundary edge in size, oriented as B. Nested loops in one plane (the half tunnel's
    mouth) get nested domes, not two flat caps through each other. ``cap_of_triangle`` is -1 on B's own triangles
    and ``k`` on cap ``k``'s.
    """
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    loops = boundary_loops(t) if loops is None else loops
    verts, tris, caps = [v], [t], [np.full(len(t), -1, dtype=np.int64)]
    nv = len(v)
    for k, loop in enumerate(loops):
        p = v[loop]
        m = len(loop)
        c = p.mean(axis=0)
        edge = float(np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1).mean())
        radius = float(np.linalg.norm(p - c, axis=1).mean())
        rings = int(np.clip(round(radius / max(edge, 1e-300)), 1, max_rings))
        # ring 0 is the loop itself (B's vertices); rings 1 .. rings-1 new; then the centre
        # a dome away from B's surface next to the loop (nested loops in one plane, the half tunnel's, get
        # nested domes, not two flat caps through each other): height dome * radius * (1 - f^2) at fraction f
        _, _, vt = np.linalg.svd(p - c, full_matrices=False)
        normal = vt[2]
        near = np.isin(t, loop).any(axis=1)
        side = float(((v[t[near]].reshape(-1, 3) - c) @ normal).mean()) if near.any() else 0.0
        up = -np.sign(side) * normal if side else normal
        ids = [loop]
        new = []
        for r in range(1, rings):
            f = 1.0 - r / rings
            new.append(c + f * (p - c) + (dome * radius * (1.0 - f * f)) * up)
            ids.append(nv + np.arange(m) + (r - 1) * m)
        centre = nv + (rings - 1) * m
        new.append((c + dome * radius * up)[None, :])
        j = np.arange(m)
        jn = (j + 1) % m
        tk = []
        for r in range(rings - 1):  # quads between ring r and r+1, split: B's edge a -> b gives (b, a, ...)
            a, b = ids[r][j], ids[r][jn]
            a2, b2 = ids[r + 1][j], ids[r + 1][jn]
            tk += [np.stack([b, a, a2], axis=1), np.stack([b, a2, b2], axis=1)]
        last = ids[-1]
        tk.append(np.stack([last[jn], last[j], np.full(m, centre)], axis=1))
        tk = np.concatenate(tk)
        verts += new
        tris.append(tk)
        caps.append(np.full(len(tk), k, dtype=np.int64))
        nv = centre + 1
    return np.vstack(verts), np.concatenate(tris), np.concatenate(caps)


def _face_graph(mesh: SimplexMesh):
    """Face adjacency (faces sharing an edge: the consecutive corner faces at every node), as a sparse matrix."""
    cf = np.asarray(mesh.corner_faces, dtype=np.int64)
    a = cf.ravel()
    b = np.roll(cf, -1, axis=1).ravel()
    nf = int(mesh.n_faces)
    return coo_matrix((np.ones(len(a)), (a, b)), shape=(nf, nf)).tocsr()


def _disc_patch(graph, members: np.ndarray, seed: int) -> np.ndarray:
    """The connected patch of ``members`` (bool per face) holding ``seed``, with its holes filled (its complement's
    components other than the largest added): a disc of faces where the surface round it is one piece."""
    idx = np.flatnonzero(members)
    sub = graph[idx][:, idx]
    _, lab = connected_components(sub, directed=False)
    where = np.flatnonzero(idx == seed)
    keep = lab == (lab[where[0]] if len(where) else np.bincount(lab).argmax())
    patch = np.zeros(len(members), dtype=bool)
    patch[idx[keep]] = True
    rest = np.flatnonzero(~patch)
    if len(rest):
        _, lab = connected_components(graph[rest][:, rest], directed=False)
        big = np.bincount(lab).argmax()
        patch[rest[lab != big]] = True
    return patch


def _merge_as_end(ed: MeshEditor, faces, seed: int) -> tuple:
    """A patch of faces merged into one end by recorded T1s; ``(records, the end's face id, faces left)``.

    The seed face grows over the patch: at every step the smallest patch face along its ring is
    absorbed by a T1 across an edge they share (:meth:`~.topology.MeshEditor.merge_faces` takes them
    in ring order instead; a face that every absorption around it has already taken nodes from drops to
    a triangle, which no T1 may shrink further, and stays: 66 of 1,568 faces of the face scan's lid
    so). A disc of ``F`` faces takes ``F - 1`` T1s and ``2 (F - 1)`` nodes, more than lie inside it:
    the rest come from the rim, each taking a node from a face outside. The merges are found on a
    scratch editor first, then done on ``ed`` with the last one flagging the merged face an end (its
    inverse T2 closes the end again, the pieces not ends).
    """
    import heapq

    scratch = MeshEditor.from_id_map(*ed.to_mesh(), record=True)
    big = int(seed)
    todo = {int(f) for f in faces if scratch.is_face(int(f)) and not scratch._fend[int(f)]} - {big}
    cf = scratch._cff
    order = []
    while todo:  # one T1 per patch face (up to a few thousand), the smallest along the ring first
        ring = scratch.face_nodes(big)
        m = len(ring)
        cand = []
        for i in range(m):
            x, y = ring[i], ring[(i + 1) % m]
            across = int(cf[3 * y + scratch._slot(y, x)])
            if across in todo:
                cand.append((int(scratch._fsize[across]), i, y, x, across))
        if not cand:
            break
        heapq.heapify(cand)
        done = False
        while cand and not done:
            _, _, y, x, across = heapq.heappop(cand)
            try:
                scratch.remove_edge(y, x)
            except TopologyError:
                continue
            todo.discard(across)
            order.append((y, x))
            done = True
        if not done:
            break
    out = []
    prev = ed._group
    ed._group = "end"
    try:
        for i, (x, y) in enumerate(order):
            out.append(ed.remove_edge(x, y, end=(i == len(order) - 1)))
    finally:
        ed._group = prev
    return out, big, len(todo)


def _fan_area(mesh: SimplexMesh, points, faces) -> float:
    """Area of the given faces' centroid fans at ``points``."""
    p = np.asarray(points, dtype=np.float64)
    off = np.asarray(mesh.face_offsets, dtype=np.int64)
    fv = np.asarray(mesh.face_vertices, dtype=np.int64)
    total = 0.0
    for f in np.asarray(faces, dtype=np.int64):  # the lid's faces (a few hundred)
        q = p[fv[off[f] : off[f + 1]]]
        c = q.mean(axis=0)
        total += 0.5 * float(np.linalg.norm(np.cross(q - c, np.roll(q, -1, axis=0) - c), axis=1).sum())
    return total


def _surface_area(mesh: SimplexMesh, points) -> float:
    v, t = to_triangles(SimplexMesh(np.asarray(points), mesh.neighbors, mesh.corner_faces, mesh.face_is_end))
    return float(0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum())


#: A lid of fewer faces (a hole of B smaller than the copy's faces) takes the ring of faces round its seed too.
MIN_LID_FACES = 4


def open_lids(copy: SimplexMesh, id_map, vertices, triangles, capped_v, capped_t, cap_of, *, parts):
    """The faces of ``copy`` over each cap of B merged into one end (:func:`_merge_as_end`), in T's editor ids.

    Returns
    -------
    (opened mesh, its id map, Transformation of the T1s, list of dict per loop)
        Each dict: ``loop`` (k), ``faces`` (the lid's faces in T's editor ids), ``face`` (the end's id),
        ``ring`` (the end's nodes in T's editor ids), ``step`` (the first T1's index in the returned
        transformation), ``t1`` (how many), ``left`` (lid faces the T1s refused: they stay surface).

    Raises
    ------
    TopologyError
        No face of the copy lies over a cap (the copy does not span B's hole).
    """
    cen, _, _ = parts.face_geometry(copy)
    _, d_open = MeshTarget(vertices, triangles).closest(cen)
    _, _, tri, _ = MeshTarget(capped_v, capped_t).closest(cen, return_triangles=True)
    over = cap_of[tri]
    ends = np.asarray(copy.face_is_end, dtype=bool)
    graph = _face_graph(copy)
    ed = MeshEditor.from_id_map(copy, id_map) if id_map is not None else MeshEditor(copy)
    face_ids = np.arange(copy.n_faces) if id_map is None else np.asarray(id_map.face_ids)
    info = []
    n_loops = int(cap_of.max()) + 1 if len(cap_of) else 0
    for k in range(n_loops):
        # over cap k: the closest point of the capped B is on cap k and B's own surface is farther
        _, d_cap = MeshTarget(capped_v, capped_t[cap_of == k]).closest(cen)
        members = (over == k) & (d_cap < d_open) & ~ends
        c_k = capped_v[capped_t[cap_of == k]].reshape(-1, 3).mean(axis=0)
        cand = np.flatnonzero(members) if members.any() else np.flatnonzero(~ends)
        seed = int(cand[np.argmin(np.linalg.norm(cen[cand] - c_k, axis=1))])
        members[seed] = True
        patch = _disc_patch(graph, members, seed) & ~ends
        if patch.sum() < MIN_LID_FACES:  # a hole smaller than the copy's faces: the seed and its ring of faces
            patch[graph[seed].indices] = True
            patch &= ~ends
        mark = len(ed.log)
        ops, face, left = _merge_as_end(ed, face_ids[np.flatnonzero(patch)], face_ids[seed])
        if not ops:
            raise TopologyError(f"the lid over the target's end {k} ({int(patch.sum())} faces) could not be merged")
        info.append(
            dict(
                loop=k,
                faces=[int(f) for f in face_ids[np.flatnonzero(patch)]],
                face=face,
                ring=[int(x) for x in ed.face_nodes(face)],
                step=mark,
                t1=len(ops),
                left=left,
            )
        )
    t = Transformation(list(ed.log))
    out, out_map = ed.to_mesh()
    return out, out_map, t, info


def _arc(p: np.ndarray, closed: bool = True) -> np.ndarray:
    """Cumulative arc length of a closed polyline at its points (0 at the first), and the total as the last entry."""
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _on_loop(loop_points: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Points of a closed polyline at arc-length fractions ``t`` (mod 1)."""
    s = _arc(loop_points)
    q = np.mod(t, 1.0) * s[-1]
    closed = np.vstack([loop_points, loop_points[:1]])
    return np.stack([np.interp(q, s, closed[:, k]) for k in range(3)], axis=1)


#: Offsets tried when an end's ring is laid along B's boundary loop (both ways round).
RING_OFFSETS = 96


def ring_on_loop(ring_points: np.ndarray, loop_points: np.ndarray) -> np.ndarray:
    """An end's ring laid along B's boundary loop: the ring's own arc-length spacing, turned and oriented
    (both ways round, :data:`RING_OFFSETS` offsets) for the least squared distance from where it is."""
    s = _arc(ring_points)
    t = s[:-1] / max(s[-1], 1e-300)
    best, out = np.inf, None
    for sign in (1.0, -1.0):
        for off in np.arange(RING_OFFSETS) / RING_OFFSETS:
            q = _on_loop(loop_points, sign * t + off)
            cost = float(((q - ring_points) ** 2).sum())
            if cost < best:
                best, out = cost, q
    return out


def _open_fit(mesh: SimplexMesh, vertices, triangles, rings, loops, callback=None, *, parts) -> SimplexMesh:
    """The opened copy fitted to B's own triangles, the ends' rings laid along B's loops and nailed there.

    ``rings[k]`` (node rows of ``mesh``) goes onto ``loops[k]`` (B's vertex indices) by
    :func:`ring_on_loop`; the nodes next to the rings move with them by a harmonic fill of two rings of
    nodes; then the closed planner's refits (:func:`~.metamorphosis._refit_stages`: a firm data force,
    the structure kept) with the rings nailed.
    """
    from .fitting import DataForce
    from .solver import Solver

    v = np.asarray(vertices, dtype=np.float64)
    p = mesh.points.copy()
    nailed = np.zeros(mesh.n_nodes, dtype=bool)
    for ring, loop in zip(rings, loops):
        p[ring] = ring_on_loop(p[ring], v[loop])
        nailed[ring] = True
    # two rings of nodes round the ends follow them (a harmonic fill between the rings and the rest)
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    band = nailed.copy()
    for _ in range(3):
        band[nb[band].ravel()] = True
    p = parts.harmonic_fill(p, nb, band & ~nailed)
    cur = SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    target = MeshTarget(v, triangles)
    for st in parts.refit_stages():
        solver = Solver(cur, st.params)
        DataForce(target, beta=st.beta, range_edges=st.range_edges, attraction=st.attraction).attach(solver)
        solver.nail(np.flatnonzero(nailed))
        for k in range(0, st.steps, 10):
            solver.step(min(10, st.steps - k))
            if callback is not None and callback(0, k + 10, st.steps, None):
                break
        cur = SimplexMesh(solver.points, cur.neighbors, cur.corner_faces, cur.face_is_end)
    return cur


def _open_copy(mesh: SimplexMesh, vertices, triangles, rings, loops, callback=None, *, parts) -> SimplexMesh:
    """The open copy as the plan keeps it: :func:`_open_fit`, its folded nodes moved onto harmonic patches put back
    onto B, then repaired on B as the closed copy is (:func:`~.untangle.untangle_copy`: charts of B, the ends'
    rings held on B's loops).

    The open fit with its rings nailed folds next to them where a copy face straddles a bend of B's loop, and how
    many is rounding's luck: sphere -> face's opened copy folds 0 to 14 nodes (crossing up to 31 pairs) for inputs
    1e-12 apart, and the plan's own run 22 / 73, which :func:`_unfold_locally` kept. This copy is the morph's last
    frame, so it is repaired like the closed one (all of those: 0 / 0, within the targets both ways; the plan's own
    copy 0.033 / 0.120 -> 0.033 / 0.122 % to B, 0.039 / 0.137 -> 0.041 / 0.139 % from B).
    """
    fitted = _open_fit(mesh, vertices, triangles, rings, loops, callback, parts=parts)
    target = MeshTarget(np.asarray(vertices, dtype=np.float64), np.asarray(triangles, dtype=np.int64))
    fitted = parts.unfold_locally(fitted, target=target)
    from . import untangle

    return untangle.untangle_copy(fitted, target, parts.surface_distances)


def plan_open_target(mesh: SimplexMesh, vertices, triangles, plan_closed, *, parts, callback=None, where=None):
    """T(A -> B) for a target B with ends: B capped, the closed plan, the lids opened as ends, the open fit.

    Parameters
    ----------
    mesh : SimplexMesh
        A (closed or open, one piece, any genus).
    vertices, triangles : array-like
        B's triangles (with boundary loops).
    plan_closed : callable
        ``plan_closed(vertices, triangles) -> MorphPlan``: the closed planner on the capped B
        (:func:`~.metamorphosis._plan_morph` with the caller's start).
    callback : callable, optional
        :func:`~.fitting.fit`'s.
    parts : namespace
        The planner's own pieces this module uses, passed in by :mod:`.metamorphosis` (which
        imports this module, so this one cannot import it): ``face_geometry``,
        ``harmonic_fill``, ``refit_stages``, ``replay``, ``replayed_on``, ``unfold_locally``,
        ``surface_distances`` and ``accuracy_notes`` (:func:`~.metamorphosis._ends_parts`).
    where : dict, optional
        The planner's ``step`` for its errors.

    Returns
    -------
    MorphPlan
        Its ``accuracy`` is measured against B's own triangles (not the caps), both ways; its ``ends``
        and ``genus`` are B's; the events end with one ``"end opened"`` per loop of B.
    """
    from .intersect import mesh_self_intersections, triangle_self_intersections

    _replay, _replayed_on, _unfold_locally = parts.replay, parts.replayed_on, parts.unfold_locally
    surface_distances = parts.surface_distances

    where = {} if where is None else where
    vb = np.asarray(vertices, dtype=np.float64)
    tb = np.asarray(triangles, dtype=np.int64)
    loops = boundary_loops(tb)
    where["step"] = f"capping the target's {len(loops)} end(s)"
    vc, tc, cap_of = cap_loops(vb, tb, loops)
    pair = where.get("pair")
    closed = plan_closed(vc, tc)
    if pair is not None:
        where["pair"] = pair  # the closed plan named the capped target
    where["step"] = f"opening the copy's lids over the target's {len(loops)} end(s) (T1)"
    copy = SimplexMesh(
        closed.target_points, closed.start.neighbors, closed.start.corner_faces, closed.start.face_is_end
    )
    opened, open_map, t_open, info = open_lids(copy, closed.start_id_map, vb, tb, vc, tc, cap_of, parts=parts)
    where["step"] = "fitting the open copy to the target"
    row = np.full(int(open_map.n_node_ids), -1)
    row[np.asarray(open_map.node_ids)] = np.arange(opened.n_nodes)
    rings = [row[np.asarray(d["ring"], dtype=np.int64)] for d in info]
    fitted = _open_copy(opened, vb, tb, rings, [loops[d["loop"]] for d in info], callback, parts=parts)
    base = len(closed.transformation)
    transformation = _replayed_on(mesh, closed.transformation + t_open)
    start, start_map = _replay(mesh, transformation, place=True)  # T's new nodes laid out on A without folds
    if not np.array_equal(start.neighbors, fitted.neighbors):
        raise TopologyError("the transformation with its opened ends did not give the open copy's structure")
    start.validate()
    # the lids' areas on A (the closed start) and on the copy, as fractions of each surface
    cs = closed.start
    face_row = np.full(int(closed.start_id_map.n_face_ids), -1)
    face_row[np.asarray(closed.start_id_map.face_ids)] = np.arange(cs.n_faces)
    node_row = np.full(int(start_map.n_node_ids), -1)
    node_row[np.asarray(start_map.node_ids)] = np.arange(start.n_nodes)
    area_a = _surface_area(cs, cs.points)
    area_b = _surface_area(cs, closed.target_points)
    lids = []
    for d in info:
        rows = face_row[np.asarray(d["faces"], dtype=np.int64)]
        rows = rows[rows >= 0]
        lids.append(
            (
                _fan_area(cs, cs.points, rows) / max(area_a, 1e-300),
                _fan_area(cs, closed.target_points, rows) / max(area_b, 1e-300),
            )
        )
    # legs: the ends open where their lids are smaller. With the handles' two legs, between them (on the
    # second leg's start). Else at frame 0 (T on A: one leg), or, where the lids are smaller on the copy
    # than on A, once the closed morph has carried A onto the capped B (two legs: the closed morph, then
    # the open copy's own fit from there)
    membrane = {}
    when = "frame 0"
    change_step = closed.change_step
    if closed.membrane_joined is not None:
        joined, _ = t_open.apply(closed.membrane_joined, closed.start_id_map)
        if np.array_equal(joined.neighbors, start.neighbors):
            membrane = dict(
                membrane_start=closed.membrane_start,
                membrane_points=closed.membrane_points,
                membrane_joined=_unfold_locally(joined),
            )
            when = "between the legs"
    elif sum(b for _, b in lids) < sum(a for a, _ in lids) and np.array_equal(opened.neighbors, start.neighbors):
        membrane = dict(membrane_start=cs, membrane_points=closed.target_points.copy(), membrane_joined=opened)
        when = "between the legs"
        change_step = base
    events = list(closed.events)
    for d, lid in zip(info, lids):
        ring = node_row[np.asarray(d["ring"], dtype=np.int64)]
        ring = ring[ring >= 0]
        p_a, p_b = start.points[ring], fitted.points[ring]
        events.append(
            dict(
                kind="end opened",
                step=base + d["step"],
                sides=[d["ring"]],
                on_start=[p_a.mean(axis=0).tolist()],
                on_target=[p_b.mean(axis=0).tolist()],
                size=float(np.linalg.norm(p_b - np.roll(p_b, -1, axis=0), axis=1).sum()),
                lid_area=lid,
                lid_faces=len(d["faces"]),
                t1=d["t1"],
                left=d["left"],
                when=when,
            )
        )
    va, ta = to_triangles(fitted)
    accuracy = surface_distances(va, ta, vb, tb)
    folds = int(fold_count(fitted))
    # the closed copy's own figures (accuracy, folds, crossings on the capped B) are replaced by the open copy's
    notes = [w for w in closed.warnings if "of the target's diagonal" not in w and not w.startswith("the fitted copy")]
    notes += parts.accuracy_notes(accuracy, "the open copy")
    left = sum(d["left"] for d in info)
    if left:
        notes.append(f"{left} face(s) of the lids over the target's ends could not be merged into them")
    if folds:
        notes.append(f"the open copy has {folds} folded nodes of {fitted.n_nodes}")
    crossings = dict(closed.intersections)
    crossings.update(
        target=triangle_self_intersections(vb, tb).count,
        start=mesh_self_intersections(start).count,
        copy=mesh_self_intersections(start, fitted.points).count,
    )
    if membrane:
        crossings["membrane_joined"] = mesh_self_intersections(membrane["membrane_joined"]).count
    if crossings["copy"] and not crossings["target"]:
        notes.append(f"the open copy crosses itself ({crossings['copy']} triangle pairs) where the target does not")
    return replace(
        closed,
        start=start,
        target_points=fitted.points.copy(),
        transformation=transformation,
        accuracy=accuracy,
        genus=int(fitted.counts.genus),
        ends=int(fitted.counts.n_ends),
        folds=folds,
        warnings=tuple(notes),
        events=tuple(events),
        change_step=change_step,
        start_id_map=start_map,
        intersections=crossings,
        **(membrane or dict(membrane_start=None, membrane_points=None, membrane_joined=None)),
    )
