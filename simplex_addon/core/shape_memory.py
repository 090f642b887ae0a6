"""Shape memory that holds any shape: rotation-fitted node stars (docs/MATH.md 7.3).

The paper remembers a shape as ``(eps1, eps2, phi)`` per node and pulls every
node to ``P* = sum eps*_j P_j + L(r, d*, phi*) n``. That target is exact only
where the node's foot lies inside its neighbour triangle's circumcircle; real
meshes and every fit of real data have nodes outside it (an ``eps`` below 0,
``d > r``), and there the explicit scheme does not hold the rest shape
(docs/MATH.md 7a): ``phi`` is two-to-one in the height, and the height
offset along the current neighbour-triangle normal amplifies tilts.

This module remembers the shape by its **stars** instead: the star of node
``i`` is the node and its three neighbours, ``(P_i, P_N1, P_N2, P_N3)``, the
very tetrahedron the paper's parameters describe (the foot's barycentric
``eps`` and the height over the neighbour triangle, plus the triangle
itself). Each star's rest offsets from its centroid, ``y_cj``, are matched to
the current ones, ``x_cj``, by the best rotation ``R_c`` (the polar factor of
``M_c = sum_j x_cj y_cj^T``) and one global scale ``s``; every node's goal is
the mean over the four stars it belongs to (its own and its three
neighbours') of ``xbar_c + s R_c y_ci``:

    goal_i = 1/4 sum_{c ∋ i} (xbar_c + s R_c y_ci)

- **Exact.** A similar copy of the rest shape has every ``R_c`` equal to its
  rotation and ``s`` to its scale, so every goal is the node itself: the
  rest shape is a fixed point, whatever its nodes look like (``eps < 0``,
  ``d > r``, saddles, nodes on the ring of an end).
- **Stable.** For fixed rotations, ``goal(x) = A x + b(R)`` with ``A`` a
  symmetric averaging operator (``I - A`` is positive semi-definite, its
  null space the translations): ``x + alpha (goal - x)`` contracts every
  non-rigid mode for ``0 < alpha <= 1``. The rotations are a projection
  (the local step of as-rigid-as-possible deformation), which cannot add
  energy.
- **Free of position, orientation and scale**, like the paper's parameters:
  ``s = sqrt(sum |x_c|^2 / sum |y_c|^2)`` (the stars' RMS spread) follows the
  current size, so shape memory does not shrink or grow a mesh; a morph
  holds the size it wants on top.
- **Fast where it can be.** The rotations come from a vectorised iteration on
  coordinate rows (Müller et al. 2016, "A robust method to extract the
  rotational part of deformations"), warm-started from the last step's and
  run on blocks of stars: one to three iterations a step in a settling
  solve. Stars still turning after :data:`MAX_ITERATIONS` (far turns, flat
  stars) and a cold start get the exact polar factor by batched SVD.

Three ways to move towards the goals share the stars:

- :meth:`ShapeMemory.goals`, explicit: the solver's internal force at shape
  memory nodes becomes ``alpha (goal - P)``. Local, stable, cheap, but slow
  to undo large deformations (information spreads a ring a step).
- :class:`NewtonMemory`, Newton's step: the residual multiplied by ``4 H^-1``,
  ``H`` the stars' Hessian at the rest shape (:func:`star_hessian`). Every mode
  comes back at one rate, so a perturbed rest shape returns to round-off where
  the explicit force leaves its bends (docs/MATH.md 7.3). The solver takes it
  every few steps below ``NEWTON_LIMIT`` nodes.
- :meth:`ShapeMemory.implicit_step`, the same force taken implicitly in its
  linear part (projective dynamics): ``(I + alpha (I - A)) x' = rhs +
  alpha b(R)``, with the sparse matrix factorised once per ``alpha``. With a
  large ``alpha`` it is the as-rigid-as-possible local/global iteration (a
  morph polishes with it where its path misses the target).

:class:`MorphPath` moves the rest shape itself from one shape to another,
star by star (see :mod:`.morph`).

The paper's parameters stay what a shape is described by
(:class:`~.solver.RestShape` keeps ``eps``, ``phi`` and ``h / r`` beside the
points); the stars are the form of that shape the force works with, taken
from any similar copy of it.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from scipy.spatial.transform import Rotation

from .errors import ParameterError
from .mesh import back_slots
from .ordering import ND_MIN_NODES, dof_order, nested_dissection, node_graph

__all__ = [
    "MorphPath",
    "NewtonMemory",
    "ShapeMemory",
    "fit_rotations",
    "star_hessian",
    "star_offsets",
    "unwrap_along_tree",
    "unwrap_branches",
    "unwrap_rotations",
    "UNWRAP_TREE",
]

#: Stars per block in :meth:`ShapeMemory.fit` (a block's temporaries stay in cache).
BLOCK = 8192
#: At most this many iterations of the rotation fit per call; warm-started from the last
#: call's rotations, one to three are the rule. Stars still turning after them get the exact
#: polar factor by SVD (the iteration converges slowly for far turns of stretched stars).
MAX_ITERATIONS = 8
# The iteration stops once every rotation's update angle is below ROTATION_TOL (radians);
# stars whose last update is still above SVD_TOL then get the SVD.
ROTATION_TOL = 1e-12
SVD_TOL = 1e-6
#: Chebyshev-Lobatto node counts :class:`MorphPath` tries, in turn, until its interpolant of the
#: path agrees with the exact solve to PATH_TOL of the shape's size.
PATH_NODES = (15, 25)
PATH_TOL = 1e-10


class _OrderedFactor:
    """A factor of ``m[o][:, o]``, solving ``m x = b`` (the order ``o`` undone)."""

    __slots__ = ("lu", "order")

    def __init__(self, lu, order):
        self.lu, self.order = lu, order

    def solve(self, b: np.ndarray) -> np.ndarray:
        o = self.order
        x = np.empty_like(b, dtype=np.float64)
        x[o] = self.lu.solve(np.ascontiguousarray(b[o]))
        return x


def _factorise(m, points=None):
    """LU of a symmetric positive (semi-)definite sparse matrix over the nodes at ``points``.

    ``m`` is ``n x n`` or ``3n x 3n`` (node-major) over the ``n`` nodes at ``points``. With
    ``points``, the nodes are ordered by nested dissection (:mod:`.ordering`) and SuperLU keeps
    that order: 17 s for the stars' Hessian of the dual of an 81,920-face icosphere and of the
    69,674-node open bunny, where its own minimum degree took 73 s on the bunny and 150 s for
    the icosphere's far smaller ``I - A``. Diagonal pivots in symmetric mode: the default
    threshold pivoting took 15 s and a 260 ms solve at 20,000 nodes, against 0.4 s and 19 ms.
    Without ``points`` (or below ``ND_MIN_NODES`` nodes, where it fills less), SuperLU's
    minimum degree on ``A^T + A``.
    """
    m = sp.csc_matrix(m)
    opts = dict(diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    if points is None or len(points) < ND_MIN_NODES:
        return splu(m, permc_spec="MMD_AT_PLUS_A", **opts)
    n = len(points)
    order = dof_order(nested_dissection(points, node_graph(m, n)), m.shape[0], n)
    return _OrderedFactor(splu(sp.csc_matrix(m[order][:, order]), permc_spec="NATURAL", **opts), order)


def star_offsets(points_t: np.ndarray, stars: np.ndarray):
    """Star centroids and the offsets of each star's four nodes from them.

    Parameters
    ----------
    points_t : (3, n) float64
        Coordinates as rows.
    stars : (4, n) intp
        Star ``c``'s nodes ``stars[:, c]`` (the node first, then its neighbours).

    Returns
    -------
    centroids : (3, n) float64
    offsets : (4, 3, n) float64
        ``offsets[j, :, c]`` = node ``stars[j, c]`` minus star ``c``'s centroid.
    """
    g = np.empty((4, 3, stars.shape[1]))
    for j in range(4):  # 1-D takes row by row: faster than take(axis=1)
        for a in range(3):
            np.take(points_t[a], stars[j], out=g[j, a])
    cen = g.sum(axis=0)
    cen *= 0.25
    g -= cen
    return cen, g


def _covariances(x_off: np.ndarray, y_off: np.ndarray) -> np.ndarray:
    """(3, 3, n): ``M_c = sum_j x_cj y_cj^T`` for every star (row products: 3x faster than einsum)."""
    m = np.empty((3, 3, x_off.shape[2]))
    t = np.empty(x_off.shape[2])
    for a in range(3):
        for b in range(3):
            out = m[a, b]
            np.multiply(x_off[0, a], y_off[0, b], out=out)
            for j in range(1, 4):
                np.multiply(x_off[j, a], y_off[j, b], out=t)
                out += t
    return m


def _rotate_rows(r: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
    """``out += R v`` for (3, 3, n) rotations and (3, n) vectors, row by row."""
    t = np.empty(v.shape[1])
    for a in range(3):
        for b in range(3):
            np.multiply(r[a, b], v[b], out=t)
            out[a] += t


def fit_rotations(m: np.ndarray, r: np.ndarray | None = None, iterations: int = MAX_ITERATIONS) -> np.ndarray:
    """Best rotations ``R_c`` maximising ``tr(R_c^T M_c)``, for many 3x3 matrices at once.

    The rotational part of the polar decomposition of each ``M_c``, by the
    iteration of Müller, Bender, Chentanez and Macklin (2016): with ``r_k``
    the columns of ``R`` and ``m_k`` those of ``M``, turn ``R`` by the
    rotation vector ``omega = sum_k r_k x m_k / (|sum_k r_k . m_k| + tiny)``.
    Every step is vectorised over the matrices (coordinate rows, no batched
    LAPACK), and the result is always a proper rotation. Matrices whose
    rotation still changes after ``iterations`` get the exact polar factor
    by SVD, so the result is the best rotation to round-off either way.

    Parameters
    ----------
    m : (3, 3, n) float64
    r : (3, 3, n) float64, optional
        Starting rotations (warm start; default: identities). Not modified.
    iterations : int
        At most this many iterations (stops earlier once converged).

    Returns
    -------
    (3, 3, n) float64
        Rotations, ``R[:, k, c]`` the k-th column of star c's.
    """
    n = m.shape[2]
    if r is None:
        r = np.zeros((3, 3, n))
        r[0, 0] = r[1, 1] = r[2, 2] = 1.0
    else:
        r = r.copy()
    scale = np.sqrt(np.einsum("abn,abn->n", m, m)) + 1e-300
    tiny = 1e-9 * scale
    for _ in range(iterations):
        # omega = sum_k r_k x m_k, denominator |sum_k r_k . m_k|
        om = np.zeros((3, n))
        den = np.zeros(n)
        for k in range(3):
            rk, mk = r[:, k], m[:, k]
            om[0] += rk[1] * mk[2] - rk[2] * mk[1]
            om[1] += rk[2] * mk[0] - rk[0] * mk[2]
            om[2] += rk[0] * mk[1] - rk[1] * mk[0]
            den += rk[0] * mk[0] + rk[1] * mk[1] + rk[2] * mk[2]
        _newton_polish(om, den, m, r, tiny)
        ang = np.sqrt(om[0] ** 2 + om[1] ** 2 + om[2] ** 2)
        big = ang > ROTATION_TOL
        if not big.any():
            break
        # Rodrigues: Q = I + sin(a) K + (1 - cos(a)) K^2, K the cross matrix of the unit axis
        with np.errstate(invalid="ignore", divide="ignore"):
            ax = np.where(big, om / np.where(big, ang, 1.0), 0.0)
        sa, ca = np.sin(ang), 1.0 - np.cos(ang)
        x, y, z = ax
        q = np.empty((3, 3, n))
        q[0, 0] = 1.0 - ca * (y * y + z * z)
        q[1, 1] = 1.0 - ca * (x * x + z * z)
        q[2, 2] = 1.0 - ca * (x * x + y * y)
        q[0, 1] = ca * x * y - sa * z
        q[1, 0] = ca * x * y + sa * z
        q[0, 2] = ca * x * z + sa * y
        q[2, 0] = ca * x * z - sa * y
        q[1, 2] = ca * y * z - sa * x
        q[2, 1] = ca * y * z + sa * x
        r = np.einsum("abn,bcn->acn", q, r, optimize=False)
    else:
        # not converged within the iterations (a far turn, or a strongly stretched star, where
        # the iteration is slow): those stars get the exact polar factor by SVD
        left = np.flatnonzero(ang > SVD_TOL)
        if len(left):
            r[:, :, left] = _polar_svd(m[:, :, left])
    return r


def _newton_polish(om: np.ndarray, den: np.ndarray, m: np.ndarray, r: np.ndarray, tiny: np.ndarray) -> None:
    """Turn the numerators ``om = sum_k r_k x m_k`` into rotation updates, in place.

    The update that maximises ``tr((Q R)^T M)`` to second order in ``Q = exp([w]x)`` is
    ``w = (tr(T) I - sym(T))^-1 om`` with ``T = M R^T``: Newton's step, quadratic where it
    converges. Müller et al.'s iteration replaces the matrix by its trace, ``|tr T|`` (robust
    for far turns, but linear, and slow for flat or stretched stars, whose ``T`` is far from a
    multiple of the identity: there the update angle stops far above the error left). Newton's
    step is taken where it is small (below 0.5 rad) and its matrix well conditioned, so an
    iteration that stops at ``ROTATION_TOL`` leaves an error of its square, and shape memory's
    goals are exact to round-off (the Newton-preconditioned memory step needs that: it
    multiplies an error in the slow modes by the inverse of their stiffness).
    """
    # T = M R^T, symmetric part: t_ab = sum_k m[a, k] r[b, k]
    t = np.empty((3, 3, m.shape[2]))
    for a in range(3):
        for b in range(a, 3):
            v = m[a, 0] * r[b, 0] + m[a, 1] * r[b, 1] + m[a, 2] * r[b, 2]
            if a != b:
                v += m[b, 0] * r[a, 0] + m[b, 1] * r[a, 1] + m[b, 2] * r[a, 2]
                v *= 0.5
            t[a, b] = v
    tr = t[0, 0] + t[1, 1] + t[2, 2]
    # D = tr(T) I - sym(T); its adjugate solves D w = om
    d00, d11, d22 = tr - t[0, 0], tr - t[1, 1], tr - t[2, 2]
    d01, d02, d12 = -t[0, 1], -t[0, 2], -t[1, 2]
    c00 = d11 * d22 - d12 * d12
    c01 = d02 * d12 - d01 * d22
    c02 = d01 * d12 - d02 * d11
    c11 = d00 * d22 - d02 * d02
    c12 = d01 * d02 - d00 * d12
    c22 = d00 * d11 - d01 * d01
    det = d00 * c00 + d01 * c01 + d02 * c02
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        inv = 1.0 / det
        w0 = (c00 * om[0] + c01 * om[1] + c02 * om[2]) * inv
        w1 = (c01 * om[0] + c11 * om[1] + c12 * om[2]) * inv
        w2 = (c02 * om[0] + c12 * om[1] + c22 * om[2]) * inv
        ok = (det > 1e-6 * np.abs(tr) ** 3) & (tr > 0) & (w0 * w0 + w1 * w1 + w2 * w2 < 0.25)
    om /= np.abs(den) + tiny
    if ok.any():
        om[0] = np.where(ok, w0, om[0])
        om[1] = np.where(ok, w1, om[1])
        om[2] = np.where(ok, w2, om[2])


def _polar_svd(m: np.ndarray) -> np.ndarray:
    """(3, 3, k): the rotation factor of each ``M_c`` by SVD (``U diag(1, 1, det) V^T``)."""
    u, _, vt = np.linalg.svd(np.moveaxis(m, -1, 0))
    d = np.sign(np.linalg.det(u @ vt))
    d[d == 0] = 1.0
    u[:, :, -1] *= d[:, None]
    return np.moveaxis(u @ vt, 0, -1)


class ShapeMemory:
    """The shape memory of one structure: rest stars, rotations, goals and implicit steps.

    Parameters
    ----------
    neighbors : (n, 3) array-like of int
        The rotation system (each node's three neighbours).
    rest_points : (n, 3) array-like of float
        Any similar copy of the shape to remember.

    Raises
    ------
    ParameterError
        Shapes that disagree, non-finite rest points, or a rest shape of zero size.
    """

    def __init__(self, neighbors, rest_points):
        nb = np.asarray(neighbors).reshape(-1, 3)
        y = np.asarray(rest_points, dtype=np.float64)
        n = len(nb)
        if y.shape != (n, 3):
            raise ParameterError(f"rest points have shape {y.shape}; the mesh has {n} nodes")
        if not np.isfinite(y).all():
            bad = np.flatnonzero(~np.isfinite(y).all(axis=1))
            raise ParameterError(f"rest points must be finite: {len(bad)} are not (first: node {int(bad[0])})")
        self.n = n
        self.neighbors = nb.astype(np.intp)
        self.stars = np.ascontiguousarray(np.vstack([np.arange(n, dtype=np.intp), self.neighbors.T]))  # (4, n)
        # node i sits in its own star (slot 0) and in star N_k(i) at slot 1 + back[i, k]
        back = back_slots(self.neighbors.astype(np.int32)).astype(np.intp)
        self._slot = np.vstack([np.zeros((1, n), dtype=np.intp), 1 + back.T])  # (4, n)
        self._star_of = self.stars  # star c_k(i): i itself (k = 0), then N_k(i)
        # flat index of node i's offset in star c_k(i), coordinate a, into a (4, 3, n) array
        self._gather = [(self._slot * 3 + a) * n + self._star_of for a in range(3)]
        self.set_rest(y)
        self._r = None  # (3, 3, n) rotations, warm start
        self._lu = {}
        self._lap_lu = None  # (free-set key, free indices, factor) of laplacian_direction
        self._P = None

    # ---------------------------------------------------------------- rest
    def set_rest(self, rest_points) -> None:
        """Remember another shape of the same structure (rotations reset)."""
        self._order_points = np.asarray(rest_points, dtype=np.float64)  # for the factors' ordering only
        y = np.ascontiguousarray(self._order_points.T)
        _, self._y_off = star_offsets(y, self.stars)
        self._y2 = float(np.einsum("jan,jan->", self._y_off, self._y_off))
        if not self._y2 > 0:
            raise ParameterError("the rest shape has zero size: every node is at one point")
        self._r = None

    @property
    def rest_spread(self) -> float:
        """RMS distance of the rest stars' nodes from their centroids."""
        return float(np.sqrt(self._y2 / (4 * self.n)))

    # ---------------------------------------------------------------- local step
    def fit(self, points_t: np.ndarray, iterations: int | None = None):
        """Fit every star's rotation and the global scale to the current positions.

        Parameters
        ----------
        points_t : (3, n) float64
            Current positions, coordinates as rows.
        iterations : int, optional
            At most this many rotation iterations (default :data:`MAX_ITERATIONS`;
            the fit stops once converged).

        Returns
        -------
        centroids : (3, n) float64
        scale : float
        """
        if iterations is None:
            iterations = MAX_ITERATIONS
        n = self.n
        cen = np.empty((3, n))
        cold = self._r is None
        if cold:
            self._r = np.empty((3, 3, n))
        self._rot = rot = np.empty((4, 3, n))
        x2 = 0.0
        # blocks of stars: the offsets, covariances and rotation iterations of a block stay in
        # cache, and each block's iteration stops as soon as its own stars have converged
        for lo in range(0, n, BLOCK):
            hi = min(lo + BLOCK, n)
            c, x_off = star_offsets(points_t, self.stars[:, lo:hi])
            cen[:, lo:hi] = c
            y_off = self._y_off[:, :, lo:hi]
            m = _covariances(x_off, y_off)
            if cold:
                r = _polar_svd(m)  # cold start: exact
            else:
                r = fit_rotations(m, self._r[:, :, lo:hi], iterations)
            self._r[:, :, lo:hi] = r
            for j in range(4):
                rot[j, :, lo:hi] = 0.0
                _rotate_rows(r, y_off[j], rot[j, :, lo:hi])
            x2 += float(np.einsum("jan,jan->", x_off, x_off))
        return cen, float(np.sqrt(x2 / self._y2))

    def reset(self) -> None:
        """Forget the warm start (after a jump of the positions): the next fit starts with an SVD."""
        self._r = None

    def _rotated_sum(self, scale: float) -> np.ndarray:
        """(3, n): ``s sum_{c ∋ i} R_c y_ci`` for every node (the right-hand side ``b``)."""
        n = self.n
        # every star's four rotated rest offsets R_c y_cj (made by fit), then each node gathers its
        # own from its four stars (three coordinates a star, where gathering R would take nine)
        flat = self._rot.reshape(-1)
        out = np.empty((3, n))
        for a in range(3):
            idx = self._gather[a]
            np.take(flat, idx[0], out=out[a])
            for k in range(1, 4):
                out[a] += flat.take(idx[k])
        out *= scale
        return out

    def goals(self, points_t: np.ndarray, iterations: int | None = None) -> np.ndarray:
        """(3, n) float64: every node's goal, ``1/4 sum_{c ∋ i} (xbar_c + s R_c y_ci)``."""
        cen, s = self.fit(points_t, iterations)
        g = self._rotated_sum(s)
        g += cen
        for k in range(1, 4):
            idx = self._star_of[k]
            for a in range(3):
                g[a] += cen[a].take(idx)
        g *= 0.25
        return g

    def laplacian_direction(self, residual_t: np.ndarray, free_nodes: np.ndarray | None = None) -> np.ndarray:
        """(3, n): ``(I - A)^-1 residual`` over the free nodes (0 at the others): projective dynamics' step.

        ``x + (I - A)^-1 (goal - x)`` is the as-rigid-as-possible global step with the
        rotations of ``goal`` (``4 (I - A)`` is its matrix): the stars' energy for fixed
        rotations, minimised at once. The same matrix for the three coordinates and any
        orientation; factorised once per set of free nodes (the others held).
        """
        n = self.n
        full = free_nodes is None or bool(np.all(free_nodes))
        key = "full" if full else np.asarray(free_nodes, dtype=bool).tobytes()
        cache = self._lap_lu
        if cache is None or cache[0] != key:
            lap = sp.identity(n, format="csc") - self.averaging_operator().tocsc()
            idx = None if full else np.flatnonzero(free_nodes)
            if idx is not None:
                lap = lap[idx][:, idx]
            # the translations are the null space of the full matrix: a ridge far below its
            # smallest other eigenvalue pins them (the residual has no translation part)
            pts = self._order_points if idx is None else self._order_points[idx]
            lu = _factorise(lap + 1e-9 * sp.identity(lap.shape[0], format="csc"), pts) if lap.shape[0] else None
            self._lap_lu = cache = (key, idx, lu)
        _, idx, lu = cache
        out = np.zeros((3, n))
        if lu is None:
            return out
        if idx is None:
            out[:] = lu.solve(np.ascontiguousarray(residual_t.T)).T
        else:
            out[:, idx] = lu.solve(np.ascontiguousarray(residual_t[:, idx].T)).T
        return out

    # ---------------------------------------------------------------- global step
    def _incidence(self):
        if self._P is None:
            n = self.n
            rows = np.repeat(np.arange(n), 4)
            self._P = sp.csr_matrix((np.ones(4 * n), (rows, self.stars.T.ravel())), shape=(n, n))
        return self._P

    def averaging_operator(self) -> sp.csr_matrix:
        """(n, n) ``A`` with ``goal(x) = A x + b(R) / 4`` (symmetric; rows sum to 1)."""
        p = self._incidence()
        return (p.T @ p).tocsr() / 16.0

    def _factor(self, alpha: float):
        key = float(alpha)
        if key not in self._lu:
            a = self.averaging_operator()
            m = (1.0 + alpha) * sp.identity(self.n, format="csc") - alpha * a.tocsc()
            self._lu[key] = _factorise(m, self._order_points)
        return self._lu[key]

    def implicit_step(
        self,
        points_t: np.ndarray,
        rhs_t: np.ndarray,
        alpha: float,
        scale: float | None = None,
        iterations: int | None = None,
    ) -> np.ndarray:
        """Solve ``x' + alpha (x' - goal(x')) = rhs`` with the rotations fitted at ``points_t``.

        ``goal(x') = A x' + s b(R) / 4``: linear in ``x'`` once the rotations
        are fixed, so ``(I + alpha (I - A)) x' = rhs + alpha s b(R) / 4`` with
        the matrix factorised once per ``alpha``.

        Parameters
        ----------
        points_t : (3, n) float64
            Positions the rotations are fitted to.
        rhs_t : (3, n) float64
            The explicit part (e.g. ``P + (1 - gamma) v + F_ext``).
        alpha : float > 0
        scale : float, optional
            Global scale ``s``; default: fitted (the stars' RMS spread).
        iterations : int, optional

        Returns
        -------
        (3, n) float64
        """
        if not alpha > 0:
            raise ParameterError(f"alpha must be positive; got {alpha!r}")
        _, s = self.fit(points_t, iterations)
        if scale is not None:
            s = float(scale)
        b = self._rotated_sum(s)
        b *= 0.25 * alpha
        b += rhs_t
        lu = self._factor(alpha)
        return np.ascontiguousarray(lu.solve(np.ascontiguousarray(b.T)).T)


def _cross_matrices(v: np.ndarray) -> np.ndarray:
    """(..., 3, 3): ``[v]x`` for (..., 3) vectors (``[v]x u = v x u``)."""
    z = np.zeros(v.shape[:-1] + (3, 3))
    z[..., 0, 1], z[..., 0, 2] = -v[..., 2], v[..., 1]
    z[..., 1, 0], z[..., 1, 2] = v[..., 2], -v[..., 0]
    z[..., 2, 0], z[..., 2, 1] = -v[..., 1], v[..., 0]
    return z


def star_hessian(neighbors, rest_points) -> sp.csc_matrix:
    """(3n, 3n): the Hessian of the stars' energy at the rest shape, over 2 (docs/MATH.md 7.3).

    ``E(x) = sum_c min_R |x_c - xbar_c - R y_c|^2``. At the rest shape each star's best
    rotation is the identity, and to second order ``E = sum_c |C d_c - Pi_c d_c|^2``: ``C``
    centres the star's four displacements, ``Pi_c`` projects them on the star's infinitesimal
    rotations ``w x y_cj``. So ``H = sum_c C - Pi_c`` (a sum of orthogonal projections:
    symmetric, positive semi-definite, null on the rigid motions). Node-major coordinates:
    row ``3 i + a`` is node ``i``'s coordinate ``a``. Vectorised over the stars.
    """
    nb = np.asarray(neighbors, dtype=np.intp).reshape(-1, 3)
    y = np.asarray(rest_points, dtype=np.float64)
    n = len(nb)
    stars = np.vstack([np.arange(n, dtype=np.intp), nb.T])  # (4, n)
    off = y[stars]
    off -= off.mean(axis=0)
    b = -_cross_matrices(np.swapaxes(off, 0, 1)).reshape(n, 12, 3)  # d = b w: the star turned by w
    g = np.einsum("nki,nkj->nij", b, b)
    gi = np.linalg.pinv(g, hermitian=True)  # a star on one line turns freely about it
    hc = np.kron(np.eye(4) - 0.25, np.eye(3))[None] - np.einsum("nai,nij,nbj->nab", b, gi, b)
    dof = (3 * stars.T[:, :, None] + np.arange(3)).reshape(n, 12)
    rows = np.repeat(dof, 12, axis=1).ravel()
    cols = np.tile(dof, (1, 12)).ravel()
    return sp.csc_matrix((hc.ravel(), (rows, cols)), shape=(3 * n, 3 * n))


class NewtonMemory:
    """Newton's step for shape memory: ``dx = 4 H^-1 (goal - x)``, with ``H`` at the rest shape.

    Near the rest shape the goals' residual is ``goal - x = -H d / 4`` for a displacement
    ``d`` (``H`` of :func:`star_hessian`; the stars' global scale follows the size, which adds
    the rank-one term that makes uniform scaling free too). The explicit force
    ``alpha (goal - x)`` therefore moves each mode by ``alpha lambda / 4`` of its size a step,
    and the slowest modes (bending of flat or open parts, ``lambda`` down to 1e-6 of the
    largest on a scanned face) take millions of steps. Multiplied by ``4 H^-1``, every mode
    moves by ``alpha`` of its size: the perturbation of a rest shape decays at the rate of the
    stiffest mode, on any mesh.

    ``H`` is the Hessian in the rest shape's frame; the residual is turned into it by the best
    rotation of the current shape onto the rest, and the step turned back (``R H R^T`` is the
    Hessian of the turned shape). ``H`` is factorised once per set of free nodes (the others,
    nailed, dragged or without shape memory, are held where they are). With every node free,
    the rigid motions are its null space, and the size is free too (the stars' scale follows
    it): the seven are projected out of the residual and the step, so Newton's step neither
    moves, turns nor resizes the mesh (a noisy copy comes back at its own size, not at the
    size its noise spread it to); the centroid and spin are the solver's to keep.
    """

    def __init__(self, neighbors, rest_points):
        self.rest = np.asarray(rest_points, dtype=np.float64)
        self.n = len(self.rest)
        self._rest_c = self.rest - self.rest.mean(axis=0)
        self._h = star_hessian(neighbors, self.rest)
        self._lu = {}
        yc = self._rest_c
        basis = [np.tile(np.eye(3)[a], (self.n, 1)).ravel() for a in range(3)]
        basis += [np.cross(np.eye(3)[a], yc).ravel() for a in range(3)]
        basis.append(yc.ravel())  # the size: the stars' scale follows it, so it is free as well
        self._rigid, _ = np.linalg.qr(np.stack(basis, axis=1))

    def _factor(self, free: np.ndarray | None):
        key = None if free is None else free.tobytes()
        if key not in self._lu:
            h = self._h if free is None else self._h[free][:, free]
            ridge = 1e-10 * float(h.diagonal().mean()) if h.shape[0] else 0.0
            self._lu = {k: v for k, v in self._lu.items() if k is None}  # one mask kept beside the full set
            pts = self.rest if free is None else self.rest[free[0::3] // 3]
            self._lu[key] = _factorise(h + ridge * sp.identity(h.shape[0], format="csc"), pts)
        return self._lu[key]

    def prepare(self, free_nodes: np.ndarray | None = None) -> None:
        """Factorise now the system :meth:`direction` solves for these free nodes."""
        if free_nodes is None or bool(np.all(free_nodes)):
            self._factor(None)
        else:
            self._factor(np.flatnonzero(np.repeat(np.asarray(free_nodes, dtype=bool), 3)))

    def rotation(self, points_t: np.ndarray) -> np.ndarray:
        """(3, 3): the best rotation of the rest shape onto ``points_t`` (Kabsch, no reflection)."""
        m = (points_t - points_t.mean(axis=1, keepdims=True)) @ self._rest_c
        u, _, vt = np.linalg.svd(m)
        if np.linalg.det(u @ vt) < 0:
            u[:, -1] *= -1.0
        return u @ vt

    def direction(self, residual_t: np.ndarray, points_t: np.ndarray, free_nodes: np.ndarray | None = None):
        """(3, n): ``4 R H^-1 R^T residual`` over the free nodes (0 at the others).

        Parameters
        ----------
        residual_t : (3, n) float64
            ``goal - x``, coordinates as rows.
        points_t : (3, n) float64
            Current positions (for the frame).
        free_nodes : (n,) bool, optional
            The nodes that move; default: all.
        """
        r = self.rotation(points_t)
        rr = (r.T @ residual_t).T.ravel() * 4.0  # node-major, in the rest frame
        full = free_nodes is None or bool(np.all(free_nodes))
        out = np.zeros(3 * self.n)
        if full:
            q = self._rigid
            rr -= q @ (q.T @ rr)
            d = self._factor(None).solve(rr)
            d -= q @ (q.T @ d)
            out[:] = d
        else:
            dof = np.flatnonzero(np.repeat(np.asarray(free_nodes, dtype=bool), 3))
            if len(dof):
                out[dof] = self._factor(dof).solve(rr[dof])
        return r @ out.reshape(self.n, 3).T


def _similarity_onto(fixed: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """``moving`` turned and shifted onto ``fixed`` (best rotation, no scale, no reflection)."""
    a = fixed - fixed.mean(axis=0)
    b = moving - moving.mean(axis=0)
    u, _, vt = np.linalg.svd(b.T @ a)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    u[:, -1] *= d
    return b @ (u @ vt) + fixed.mean(axis=0)


def unwrap_rotations(rotvec, neighbors) -> np.ndarray:
    """Rotation vectors of one rotation field, each on the branch nearest its neighbours'.

    A star's best rotation comes as a rotation vector of angle at most pi; the same rotation is
    ``w + 2 pi k w / |w|`` for every whole ``k``. Where a field's angles pass pi (a tube unrolled
    into a ball, a region turned half over), neighbours on either side of that level get vectors
    of opposite direction, and ``R^t`` turns them opposite ways: the stars stand on edge against
    each other half-way. Here the branches are chosen breadth first from each component's least
    turned star: a node takes, of ``k`` in -1, 0, 1, the vector nearest the mean of its
    neighbours one BFS level nearer the seed. The rotations themselves (``t = 1``) are unchanged.

    Parameters
    ----------
    rotvec : (n, 3) float
    neighbors : (n, 3) int

    Returns
    -------
    (n, 3) float64
    """
    from scipy.sparse.csgraph import connected_components, dijkstra

    w = np.array(rotvec, dtype=np.float64)
    nb = np.asarray(neighbors, dtype=np.int64)
    n = len(w)
    if n < 2:
        return w
    ang = np.linalg.norm(w, axis=1)
    if not (ang > 0.5 * np.pi).any():  # no angle near pi: every branch but the first is farther
        return w
    axis = w / np.maximum(ang, 1e-300)[:, None]
    g = sp.csr_matrix((np.ones(3 * n), (np.repeat(np.arange(n), 3), nb.ravel())), shape=(n, n))
    n_comp, comp = connected_components(g, directed=False)
    seeds = [int(np.flatnonzero(comp == c)[np.argmin(ang[comp == c])]) for c in range(n_comp)]
    level = dijkstra(g, directed=False, indices=seeds, unweighted=True, min_only=True).astype(np.int64)
    order = np.argsort(level, kind="stable")
    bounds = np.searchsorted(level[order], np.arange(int(level.max()) + 2))
    ks = 2.0 * np.pi * np.array([-1.0, 0.0, 1.0])
    for lv in range(1, int(level.max()) + 1):
        ids = order[bounds[lv] : bounds[lv + 1]]
        nbi = nb[ids]
        near = level[nbi] < lv  # at least the BFS parent
        ref = (w[nbi] * near[:, :, None]).sum(axis=1) / near.sum(axis=1)[:, None]
        cand = w[ids][:, None, :] + ks[None, :, None] * axis[ids][:, None, :]  # (m, 3 branches, 3)
        best = np.argmin(np.linalg.norm(cand - ref[:, None, :], axis=2), axis=1)
        w[ids] = cand[np.arange(len(ids)), best]
    return w


#: :class:`MorphPath` puts its stars' rotation vectors on their branches along the tree of their most alike
#: neighbours (:func:`unwrap_along_tree`) where :func:`unwrap_rotations`' breadth-first branches leave seams and
#: the tree fewer (:func:`unwrap_branches`): the direct morph (``core.morph``) as the legs
#: (:data:`.morph_legs.UNWRAP_TREE`). spot -> torus.off's first leg by ``core.morph``, 60 steps: worst frame
#: 99 folded nodes / 648 crossing pairs -> 43 / 275. Off: the breadth-first branches, as before.
UNWRAP_TREE = True


def _seams(w: np.ndarray, neighbors: np.ndarray) -> int:
    """Neighbour pairs whose rotation vectors are more than pi apart (each pair once)."""
    return int((np.linalg.norm(w[neighbors] - w[:, None, :], axis=2) > np.pi).sum()) // 2


def unwrap_along_tree(rotvec, neighbors) -> np.ndarray:
    """Rotation vectors of one rotation field, each on the branch nearest its parent's along the minimum spanning
    tree of the neighbour graph weighted by how far apart neighbouring rotations are (their geodesic distance),
    from each component's least turned star (quality-guided unwrapping, as in phase unwrapping).

    :func:`unwrap_rotations` goes breadth first: where the angles pass pi on a band that ends
    (a field that reaches a half turn on one side of a region only), its fronts meet round the band's end on
    branches a whole turn apart, and that seam falls wherever the fronts happen to meet, as long as it comes.
    Along the tree, branches are carried first between the most alike neighbours, so what seam the field forces
    is left only between neighbours whose rotations differ most, and it is as short as the tree makes it
    (spot -> torus.off's first leg: 70 seam pairs -> 34). Each star takes, of ``k`` in -1, 0, 1, the vector
    ``w + 2 pi k w / |w|`` nearest its parent's. The rotations themselves are unchanged. A field below 90 degrees
    is returned as it is.
    """
    from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree

    w0 = np.array(rotvec, dtype=np.float64)
    nb = np.asarray(neighbors, dtype=np.int64)
    n = len(w0)
    ang = np.linalg.norm(w0, axis=1)
    if n < 2 or not (ang > 0.5 * np.pi).any():
        return w0
    axis = w0 / np.maximum(ang, 1e-300)[:, None]
    i, j = np.repeat(np.arange(n), 3), nb.ravel()
    one = i < j
    i, j = i[one], j[one]
    rot = Rotation.from_rotvec(w0)
    apart = (rot[i].inv() * rot[j]).magnitude() + 1e-12  # (a zero weight would drop the edge)
    tree = minimum_spanning_tree(sp.csr_matrix((apart, (i, j)), shape=(n, n)))
    tree = (tree + tree.T).tocsr()
    w = w0.copy()
    ks = 2.0 * np.pi * np.array([-1.0, 0.0, 1.0])
    n_comp, comp = connected_components(tree, directed=False)
    for c in range(n_comp):
        members = np.flatnonzero(comp == c)
        seed = int(members[np.argmin(ang[members])])
        order, pred = breadth_first_order(tree, seed, directed=False, return_predecessors=True)
        # each member's depth in the tree, by pointer jumping (d: the steps from a node to its ancestor up)
        up = pred[order].astype(np.int64)
        up[0] = seed
        where = np.full(n, -1, dtype=np.int64)
        where[order] = np.arange(len(order))
        up = where[up]  # positions in order
        d = (np.arange(len(order)) != 0).astype(np.int64)
        while (up != 0).any():
            d, up = d + d[up], up[up]
        rank = np.argsort(d, kind="stable")
        bounds = np.searchsorted(d[rank], np.arange(int(d.max()) + 2))
        for lv in range(1, int(d.max()) + 1):
            ids = order[rank[bounds[lv] : bounds[lv + 1]]]
            cand = w0[ids][:, None, :] + ks[None, :, None] * axis[ids][:, None, :]  # (m, 3 branches, 3)
            best = np.argmin(np.linalg.norm(cand - w[pred[ids]][:, None, :], axis=2), axis=1)
            w[ids] = cand[np.arange(len(ids)), best]
    return w


def unwrap_branches(rotvec, neighbors, tree: bool = True) -> np.ndarray:
    """The branches :class:`MorphPath` turns its stars by: :func:`unwrap_rotations`' (breadth first), or, with
    ``tree``, :func:`unwrap_along_tree`'s where the breadth-first ones leave seams (neighbours whose vectors are
    more than pi apart) and the tree's leave fewer. A field without a seam keeps the breadth-first branches, to
    the bit (the tree is not even built).
    """
    w = unwrap_rotations(rotvec, neighbors)
    if not tree:
        return w
    nb = np.asarray(neighbors, dtype=np.int64)
    seams = _seams(w, nb)
    if seams:
        along = unwrap_along_tree(rotvec, nb)
        if _seams(along, nb) < seams:
            return along
    return w


class MorphPath:
    """Shapes between A and B of one structure, star by star (as-rigid-as-possible interpolation).

    B is first turned onto A (the best rotation of the whole), so the path
    neither spins nor drifts. Every star's best rotation from A to B,
    ``R_c`` (the polar factor of ``Y_B Y_A^T``), turns B's star back into A's
    frame, ``q_c = R_c^T y_B,c``. At time ``t`` the star's rest offsets are
    ``R_c^t ((1 - t) y_A,c + t q_c)``: rotation angles grow linearly, the
    rest of the change blends linearly (as-rigid-as-possible interpolation,
    Alexa, Cohen-Or and Levin 2000; blending the turned-back stars rather
    than a linear map keeps it exact where a star of A is flat and B's is
    not). The shape at ``t`` is the least-squares fit of all stars,
    the global step of :class:`ShapeMemory` (the same matrix ``K = 4 (I - A)``,
    factorised once). At ``t = 0`` it is A, at ``t = 1`` B itself: the path
    ends on the target exactly, not near it. The rotation vectors are first put on the
    branches nearest their neighbours' (:func:`unwrap_rotations`): where the angles pass pi,
    neighbours are then turned the same way, not opposite ways. Where those breadth-first
    branches still leave neighbours a whole turn apart (a seam), the branches are carried
    along the tree of the most alike neighbours instead if that leaves fewer
    (:func:`unwrap_branches`, :data:`UNWRAP_TREE`).

    Parameters
    ----------
    neighbors : (n, 3) array-like of int
    start, target : (n, 3) array-like of float
        A and B (B anywhere, turned and scaled).

    Raises
    ------
    ParameterError
        Shapes that disagree, non-finite points, or A or B of zero size.
    """

    def __init__(self, neighbors, start, target):
        a = np.asarray(start, dtype=np.float64)
        b = np.asarray(target, dtype=np.float64)
        self.memory = ShapeMemory(neighbors, a)
        if b.shape != a.shape or not np.isfinite(b).all():
            raise ParameterError(f"target points must be finite with shape {a.shape}; got {b.shape}")
        if not np.ptp(b, axis=0).max() > 0:
            raise ParameterError("the target has zero size: every node is at one point")

        n = len(a)
        self.n = n
        self.center = a.mean(axis=0)
        stars = self.memory.stars
        self._ya = self.memory._y_off  # (4, 3, n)
        _, yb = star_offsets(np.ascontiguousarray(_similarity_onto(a, b).T), stars)
        # each star's best rotation from A to B (the polar factor of M_c = Y_B Y_A^T), and B's star
        # turned back by it: q_c = R_c^T y_B,c
        m = np.einsum("jan,jbn->nab", yb, self._ya)
        u, _, vt = np.linalg.svd(m)
        d = np.sign(np.linalg.det(u @ vt))
        u[:, :, -1] *= d[:, None]
        rot = u @ vt  # (n, 3, 3)
        self._rotvec = self._unwrap(Rotation.from_matrix(rot).as_rotvec(), neighbors)
        self._q = np.einsum("nba,jbn->jan", rot, yb, optimize=False)  # R^T y_B, (4, 3, n)
        self._Rotation = Rotation
        p = self.memory._incidence()
        k = (4.0 * sp.identity(n) - (p.T @ p) / 4.0).tocsc()
        # K's null space is the translations: a tiny ridge pins the centroid (set exactly after)
        self._reg = 1e-13 * 4.0
        self._lu = _factorise(k + self._reg * sp.identity(n, format="csc"), a)
        self._a = a
        self._b0 = self._rhs(0.0)
        self._x = None
        self._interpolate()

    def _unwrap(self, rotvec, neighbors) -> np.ndarray:
        """The stars' rotation vectors on their branches (:func:`unwrap_branches`, the tree where :data:`UNWRAP_TREE`
        says; a subclass may choose otherwise)."""
        return unwrap_branches(rotvec, neighbors, tree=UNWRAP_TREE)

    def _rhs(self, t: float) -> np.ndarray:
        r = self._Rotation.from_rotvec(t * self._rotvec).as_matrix()  # (n, 3, 3)
        blend = (1.0 - t) * self._ya + t * self._q
        off = np.einsum("nab,jbn->jan", r, blend, optimize=False)  # (4, 3, n)
        idx = self.memory.stars.ravel()
        return np.stack([np.bincount(idx, weights=off[:, a, :].ravel(), minlength=self.n) for a in range(3)], axis=1)

    def exact(self, t: float) -> np.ndarray:
        """(n, 3) float64: the shape at ``t`` by its own solve (what :meth:`shape` interpolates)."""
        t = float(min(max(t, 0.0), 1.0))
        # A fits its own stars exactly (K A = b(0)), so x = A + K^-1 (b(t) - b(0)): A itself at t = 0
        x = self._lu.solve(self._rhs(t) - self._b0)
        x += self._a
        x += self.center - x.mean(axis=0)
        return x

    def _interpolate(self) -> None:
        """Solve the path at Chebyshev-Lobatto times once; check the interpolant between them."""
        n = self.n
        size = float(np.ptp(self._a, axis=0).max()) + float(np.ptp(self._q, axis=(0, 2)).max())
        for m in PATH_NODES:
            j = np.arange(m)
            nodes = 0.5 - 0.5 * np.cos(np.pi * j / (m - 1))
            nodes[0], nodes[-1] = 0.0, 1.0
            w = np.where(j % 2 == 0, 1.0, -1.0)
            w[0] *= 0.5
            w[-1] *= 0.5
            x = np.empty((m, n * 3))
            x[0] = 0.0  # K^-1 (b(0) - b(0)) = 0: A itself, exactly
            for k in range(1, m):
                x[k] = self._lu.solve(self._rhs(nodes[k]) - self._b0).reshape(-1)
            self._nodes, self._w, self._x = nodes, w, x
            # the interpolant is worst between the first nodes (the widest Lebesgue gap); check
            # there and in the middle against the path's own solve
            err = max(
                float(np.abs(self._combine(t) - (self.exact(t) - self._a)).max())
                for t in (0.5 * (nodes[0] + nodes[1]), 0.5 * (nodes[m // 2 - 1] + nodes[m // 2]))
            )
            # exact() re-centres; compare shapes modulo that translation
            if err <= PATH_TOL * size:
                return
        self._x = None  # never seen: the rotations are smooth in t; solve every step instead

    def _combine(self, t: float) -> np.ndarray:
        """(n, 3): ``x(t) - A`` from the solved nodes (barycentric Lagrange formula), centred as A."""
        hit = np.flatnonzero(self._nodes == t)
        if len(hit):
            d = self._x[hit[0]].reshape(-1, 3).copy()
        else:
            c = self._w / (t - self._nodes)
            c /= c.sum()
            d = (c @ self._x).reshape(-1, 3)
        d += self.center - self._a.mean(axis=0) - d.mean(axis=0)
        return d

    def shape(self, t: float) -> np.ndarray:
        """(n, 3) float64: the shape at time ``t`` in [0, 1], centred on A's centroid.

        Its size is the stars' own (A's at 0, B's at 1, between them on the
        way): a morph holds the size it wants by scaling the result.

        The path is solved exactly at :data:`PATH_NODES` Chebyshev-Lobatto
        times (0 and 1 among them), once; in between it is their polynomial
        interpolant, checked against the exact solve to :data:`PATH_TOL` of
        the size when it is built. The rotations ``R_c^t`` are entire
        functions of ``t``, so 15 nodes reach round-off; a step then costs a
        weighted sum of 15 arrays instead of a sparse solve.
        """
        t = float(min(max(t, 0.0), 1.0))
        if self._x is None:
            return self.exact(t)
        x = self._combine(t)
        x += self._a
        return x
