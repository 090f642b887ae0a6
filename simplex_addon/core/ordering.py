"""Fill-reducing orderings for the sparse factorisations of shape memory (docs/MATH.md 7.3).

Shape memory factorises matrices whose graph is the mesh's two-ring: the stars' Hessian
(``3n x 3n``, 3 x 3 blocks) for Newton's step, ``I - A`` for the projective step and the
morph path's ``4 (I - A)``. SuperLU's minimum degree ordering keeps their fill small on some
meshes and not on others: on the dual of an 81,920-face icosphere it took 150 s for
``I - A`` alone, against 1.3 s for the 69,674-node open bunny. Nested dissection by the
nodes' positions is predictable instead: a simplex mesh is a surface, so a plane through its
middle cuts it along a curve of about ``sqrt(n)`` nodes, and ordering the two halves first
(each in turn by the same rule) and the cut last bounds the fill at ``O(n log n)`` and the
work at ``O(n^1.5)`` (George 1973; Lipton, Rose and Tarjan 1979).

:func:`nested_dissection` orders the nodes, cutting each part with :func:`bisect`;
:func:`node_graph` is the pattern it cuts.
Pure numpy/scipy.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

#: Parts of at most this many nodes are not cut further (ordered as they come).
LEAF = 64
#: Below this many nodes SuperLU's own minimum degree fills less (measured on real meshes:
#: 132 against 284 entries a row on the 1,724-node armadillo's Hessian) and is fast anyway.
ND_MIN_NODES = 4096


def node_graph(matrix: sp.spmatrix, n: int) -> sp.csr_matrix:
    """(n, n) boolean pattern of ``matrix`` over nodes (``matrix`` is ``n x n`` or ``3n x 3n`` node-major)."""
    m = sp.csr_matrix(matrix)
    if m.shape[0] == 3 * n and n != 0:
        m = m[0::3][:, 0::3]  # a node's three coordinates couple to the same nodes
    elif m.shape[0] != n:
        raise ValueError(f"a {m.shape[0]} x {m.shape[1]} matrix is not over {n} nodes")
    g = (abs(m) + abs(m.T)).tocsr()
    g.data[:] = 1.0
    return g


def bisect(points, graph: sp.spmatrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Three boolean masks ``(a, b, cut)`` partitioning the nodes, with no edge from ``a`` to ``b``.

    The nodes are split into exact halves at the median of their widest coordinate; the cut
    is the nodes of one half that touch the other, whichever half has fewer of them.
    """
    q = np.asarray(points, dtype=np.float64)
    g = sp.csr_matrix(graph)
    n = len(q)
    half = n // 2
    left = np.zeros(n, dtype=bool)
    if n:
        axis = int(np.argmax(np.ptp(q, axis=0)))
        left[np.argpartition(q[:, axis], half)[:half]] = True  # an exact half, ties or not
    sep_l = left & (g @ (~left).astype(np.float64) > 0)
    sep_r = ~left & (g @ left.astype(np.float64) > 0)
    if sep_l.sum() <= sep_r.sum():
        return left & ~sep_l, ~left, sep_l
    return left, ~left & ~sep_r, sep_r


def nested_dissection(points, graph: sp.spmatrix, leaf: int = LEAF) -> np.ndarray:
    """(n,) an elimination order of the nodes (a permutation): halves first, each cut last.

    Each part is cut by :func:`bisect`; both halves are ordered (by the same rule) before the
    cut, so eliminating a half never fills across it. Parts of ``leaf`` nodes or fewer keep
    their order. ``graph`` is symmetric (``n x n``); ``points`` is ``(n, 3)``.
    """
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    g = sp.csr_matrix(graph)
    if g.shape != (n, n):
        raise ValueError(f"graph of shape {g.shape} for {n} points")
    out: list[np.ndarray] = []

    def cut(idx: np.ndarray) -> None:
        if len(idx) <= leaf:
            out.append(idx)
            return
        a, b, s = bisect(p[idx], g[idx][:, idx])
        cut(idx[a])
        cut(idx[b])
        out.append(idx[s])

    cut(np.arange(n))
    order = np.concatenate(out) if out else np.zeros(0, dtype=np.intp)
    return order.astype(np.intp, copy=False)


def dof_order(order: np.ndarray, size: int, n: int) -> np.ndarray:
    """The node order ``order`` over a ``size``-row matrix (``n`` rows, or ``3n`` node-major)."""
    if size == n:
        return order
    return (3 * order[:, None] + np.arange(3)).ravel()
