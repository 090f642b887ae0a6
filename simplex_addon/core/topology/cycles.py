"""Handles of a simplex mesh found on its node graph: a Z2 cohomology basis by tree-cotree, and the
shortest non-separating cycle (where a handle is thinnest, for a T4 cut; docs/MATH.md 6).

A closed orientable surface of genus ``g`` has ``2 g`` independent classes of cycles mod 2. A tree
``T`` of the node graph, a tree ``C`` of the dual graph (faces linked across the edges not in
``T``) and the ``2 g`` edges ``X`` left over give a basis of cocycles (Eppstein 2003): cocycle ``k``
is 1 on the ``k``-th edge of ``X``, 0 on ``T`` and on the rest of ``X``, and on ``C`` whatever
makes every face's boundary sum to 0 (peeled from the cotree's leaves). A cycle separates the
surface exactly when every cocycle sums to 0 along it: that sum, as bits, is its class.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import breadth_first_order, dijkstra

from ..errors import TopologyError
from ..mesh import SimplexMesh

__all__ = ["cycle_classes", "edge_classes", "homology_basis", "shortest_nonseparating_cycle"]


def _edge_index(mesh: SimplexMesh) -> csr_matrix:
    """Symmetric (n, n) matrix holding ``edge id + 1`` at both node pairs of every edge."""
    e = mesh.edges.astype(np.int64)
    n = mesh.n_nodes
    ids = np.arange(1, len(e) + 1, dtype=np.int64)
    return coo_matrix(
        (np.concatenate([ids, ids]), (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))),
        shape=(n, n),
    ).tocsr()


def _lookup(index: csr_matrix, u, v) -> np.ndarray:
    return np.asarray(index[np.asarray(u), np.asarray(v)]).ravel().astype(np.int64) - 1


def _path_reduce(pred: np.ndarray, values: np.ndarray, op) -> np.ndarray:
    """``op``-reduction (XOR, sum) of ``values`` along every tree path to the root, by pointer jumping.

    ``values[i]`` belongs to the edge from ``i`` to ``pred[i]``; the root is its own predecessor and
    its value must be the identity (0). Invariant: ``acc[i]`` reduces the path from ``i`` up to
    ``p[i]`` (excluded); ``log2(depth)`` rounds.
    """
    p = np.asarray(pred, dtype=np.int64).copy()
    acc = values.copy()
    while not np.array_equal(p[p], p):
        acc = op(acc, acc[p])
        p = p[p]
    return acc


def edge_classes(mesh: SimplexMesh) -> tuple[np.ndarray, np.ndarray, int]:
    """Every edge's value under a basis of ``2 g`` cocycles mod 2, packed as bits.

    Parameters
    ----------
    mesh : SimplexMesh
        Closed or with ends (an end counts as a face), one component, genus at most 32.

    Returns
    -------
    edges : (m, 2) int32
        :attr:`SimplexMesh.edges`.
    bits : (m,) uint64
        Bit ``k`` of edge ``e``: cocycle ``k`` on ``e``.
    n_classes : int
        ``2 g``.

    Raises
    ------
    TopologyError
        Several components, or a genus above 32.
    """
    n = mesh.n_nodes
    k, _ = mesh.components()
    if k != 1:
        raise TopologyError(f"edge classes need one component; the mesh has {k}")
    edges = mesh.edges
    m = len(edges)
    index = _edge_index(mesh)
    g = csr_matrix((np.ones(3 * n), mesh.neighbors.ravel(), np.arange(0, 3 * n + 1, 3)), shape=(n, n))
    _, pred = breadth_first_order(g, 0, directed=False, return_predecessors=True)
    child = np.flatnonzero(pred >= 0)
    in_tree = np.zeros(m, dtype=bool)
    in_tree[_lookup(index, pred[child], child)] = True
    # the two faces on either side of every edge: the faces of corner (i, slot of j) and (j, slot of i)
    cf = np.asarray(mesh.corner_faces, dtype=np.int64)
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    rows = np.repeat(np.arange(n), 3)
    eid = _lookup(index, rows, nb.ravel()).reshape(n, 3)
    f_left = np.full(m, -1, dtype=np.int64)
    f_right = np.full(m, -1, dtype=np.int64)
    low = rows.reshape(n, 3) < nb
    f_left[eid[low]] = cf[low]
    f_right[eid[~low]] = cf[~low]
    nf = mesh.n_faces
    dual = ~in_tree
    dg = coo_matrix(
        (np.ones(2 * int(dual.sum())), (np.r_[f_left[dual], f_right[dual]], np.r_[f_right[dual], f_left[dual]])),
        shape=(nf, nf),
    ).tocsr()
    forder, fpred = breadth_first_order(dg, 0, directed=False, return_predecessors=True)
    if len(forder) != nf:
        raise TopologyError(f"the dual graph is not connected ({len(forder)} of {nf} faces reached)")
    fchild = np.flatnonzero(fpred >= 0)
    # the cotree edge from each face to its parent: a dual edge between the two (one is enough)
    pair = np.minimum(f_left, f_right) * nf + np.maximum(f_left, f_right)
    want = np.minimum(fchild, fpred[fchild]) * nf + np.maximum(fchild, fpred[fchild])
    cand = np.flatnonzero(dual)
    order = np.argsort(pair[cand], kind="stable")
    pos = np.searchsorted(pair[cand][order], want)
    parent_edge = np.full(nf, -1, dtype=np.int64)
    parent_edge[fchild] = cand[order][pos]
    in_cotree = np.zeros(m, dtype=bool)
    in_cotree[parent_edge[fchild]] = True
    left = np.flatnonzero(~in_tree & ~in_cotree)
    n_classes = len(left)
    if n_classes > 64:
        raise TopologyError(f"genus {n_classes // 2} is above 32: the classes do not fit in 64 bits")
    bits = np.zeros(m, dtype=np.uint64)
    bits[left] = np.left_shift(np.uint64(1), np.arange(n_classes, dtype=np.uint64))
    # peel the cotree from its leaves, one depth level at a time (the deepest first)
    fp = np.where(fpred >= 0, fpred, np.arange(nf))
    depth = _path_reduce(fp, (fpred >= 0).astype(np.int64), np.add)
    fo = np.asarray(mesh.face_offsets, dtype=np.int64)
    fv = np.asarray(mesh.face_vertices, dtype=np.int64)
    sizes = np.diff(fo)
    nxt = np.arange(1, len(fv) + 1)
    nxt[fo[1:] - 1] = fo[:-1]
    corner_edge = _lookup(index, fv, fv[nxt])
    corner_face = np.repeat(np.arange(nf), sizes)
    by_level = np.argsort(depth[corner_face], kind="stable")
    lv = depth[corner_face][by_level]
    cuts = np.searchsorted(lv, np.arange(depth.max() + 2))
    for level in range(int(depth.max()), 0, -1):
        sel = by_level[cuts[level] : cuts[level + 1]]
        faces_here = corner_face[sel]
        total = np.zeros(nf, dtype=np.uint64)
        np.bitwise_xor.at(total, faces_here, bits[corner_edge[sel]])
        uf = np.unique(faces_here)
        # the parent edge is still 0 in the sum: the face's boundary sums to 0 once it takes the rest
        bits[parent_edge[uf]] = total[uf]
    return edges, bits, n_classes


def homology_basis(mesh: SimplexMesh) -> list:
    """``2 g`` cycles of edges whose classes mod 2 are independent: a basis of the mesh's first homology.

    The fundamental cycles of the tree-cotree's leftover edges ``X`` (:func:`edge_classes`):
    edge ``x_k`` closed through the BFS tree of the nodes. Cycle ``k`` has class ``1 << k``
    (cocycle ``k`` is 1 on ``x_k`` only, and 0 on the tree), so they are independent.

    Returns
    -------
    list of (L,) int64
        Each cycle's nodes in order, the last next to the first.
    """
    edges, bits, n_classes = edge_classes(mesh)
    n = mesh.n_nodes
    g = csr_matrix((np.ones(3 * n), mesh.neighbors.ravel(), np.arange(0, 3 * n + 1, 3)), shape=(n, n))
    _, pred = breadth_first_order(g, 0, directed=False, return_predecessors=True)
    pr = np.where(pred >= 0, pred, np.arange(n)).astype(np.int64)
    out = []
    for k in range(n_classes):  # 2 g cycles
        j = int(np.flatnonzero(bits == np.left_shift(np.uint64(1), np.uint64(k)))[0])
        out.append(_close(pr, int(edges[j, 0]), int(edges[j, 1])))
    return out


def _close(pred: np.ndarray, u: int, v: int) -> np.ndarray:
    """The cycle of the edge ``u-v`` through a tree (root -> u, u-v, v -> root), its shared stem removed."""
    path_u = _walk_up(pred, u)
    path_v = _walk_up(pred, v)
    k = 0
    while k < min(len(path_u), len(path_v)) and path_u[-1 - k] == path_v[-1 - k]:
        k += 1
    meet = path_u[len(path_u) - k]
    return np.r_[path_u[: len(path_u) - k], meet, path_v[: len(path_v) - k][::-1]].astype(np.int64)


def cycle_classes(mesh: SimplexMesh, cycles) -> np.ndarray:
    """Class (bits of :func:`edge_classes`) of closed node paths; 0 exactly for separating cycles."""
    _, bits, _ = edge_classes(mesh)
    index = _edge_index(mesh)
    out = []
    for c in cycles:
        c = np.asarray(c, dtype=np.int64)
        e = _lookup(index, c, np.roll(c, -1))
        if (e < 0).any():
            raise TopologyError("a cycle has consecutive nodes that are not neighbours")
        out.append(np.bitwise_xor.reduce(bits[e]))
    return np.asarray(out, dtype=np.uint64)


def shortest_nonseparating_cycle(mesh: SimplexMesh, points=None, roots: int = 24, seed: int = 0) -> np.ndarray:
    """The shortest cycle of edges (Euclidean length) that does not separate the mesh: a handle's thinnest loop.

    For every root of a sample, the shortest-path tree from it; every edge ``u-v`` off the tree
    closes a cycle (root -> u, u-v, v -> root) whose class is the XOR of the two paths' classes
    and the edge's. The shortest with a non-zero class, over the roots, is returned, its shared
    stem (root to the paths' meeting node) removed: a simple cycle.

    Parameters
    ----------
    mesh : SimplexMesh
        One component, genus at least 1.
    points : (n, 3) array-like, optional
        Positions for the lengths (default: the mesh's).
    roots : int
        Roots sampled (farthest-point sampling by graph distance).

    Returns
    -------
    (L,) int64
        The cycle's nodes in order (consecutive ones neighbours, the last next to the first).

    Raises
    ------
    TopologyError
        Genus 0 (every cycle separates), or several components.
    """
    p = np.asarray(mesh.points if points is None else points, dtype=np.float64)
    edges, bits, n_classes = edge_classes(mesh)
    if n_classes == 0:
        raise TopologyError("the mesh has genus 0: every cycle separates it, there is no handle to cut")
    n = mesh.n_nodes
    e = edges.astype(np.int64)
    length = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    w = coo_matrix((np.r_[length, length], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()
    index = _edge_index(mesh)
    # roots spread over the mesh: farthest-point sampling on the graph distances
    rng = np.random.default_rng(seed)
    chosen = [int(rng.integers(n))]
    d_min = dijkstra(w, indices=chosen[0])
    for _ in range(max(1, roots) - 1):
        chosen.append(int(np.argmax(d_min)))
        d_min = np.minimum(d_min, dijkstra(w, indices=chosen[-1]))
    dist, pred = dijkstra(w, indices=chosen, return_predecessors=True)
    best = (np.inf, None, None, None)
    idx = np.arange(n)
    for r, root in enumerate(chosen):
        pr = pred[r].astype(np.int64)
        pr[root] = root
        has = idx != root
        val = np.zeros(n, dtype=np.uint64)
        val[has] = bits[_lookup(index, pr[has], idx[has])]
        cls = _path_reduce(pr, val, np.bitwise_xor)
        tree_edge = np.zeros(len(e), dtype=bool)
        tree_edge[_lookup(index, pr[has], idx[has])] = True
        off = ~tree_edge
        c = cls[e[:, 0]] ^ cls[e[:, 1]] ^ bits
        total = dist[r][e[:, 0]] + dist[r][e[:, 1]] + length
        ok = off & (c != 0) & np.isfinite(total)
        if not ok.any():
            continue
        j = int(np.flatnonzero(ok)[np.argmin(total[ok])])
        cyc = _close(pr, int(e[j, 0]), int(e[j, 1]))  # the shared stem (both paths end at the root) dropped
        L = float(np.linalg.norm(p[cyc] - p[np.roll(cyc, -1)], axis=1).sum())
        if L < best[0]:
            best = (L, cyc, root, j)
    if best[1] is None:
        raise TopologyError("no non-separating cycle found")
    return best[1].astype(np.int64)


def _walk_up(pred: np.ndarray, u: int) -> np.ndarray:
    """Nodes from ``u`` up to the root (whose predecessor is itself), ``u`` first."""
    out = [u]
    while pred[out[-1]] != out[-1]:  # one path of a tree, at most a few hundred nodes
        out.append(int(pred[out[-1]]))
    return np.asarray(out, dtype=np.int64)
