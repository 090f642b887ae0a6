"""Deformation of simplex meshes: the explicit Newtonian scheme (SIMPLEX_MATH.md section 3).

Every node P with neighbours P1, P2, P3 moves by

    P(t+1) = P(t) + (1 - gamma) (P(t) - P(t-1)) + F_int + F_ext

with ``F_int = alpha_t (T* - F) + alpha_n (L(r, d*, phi*) - h) n``: the
internal force ``alpha (P* - P)`` of the paper split into its tangential part
(the foot ``F`` pulled to the target foot ``T* = sum eps*_j P_j``) and its
normal part (the height ``h`` pulled to the height ``L`` that gives the target
simplex angle ``phi*``), each with its own weight. ``P* = T* + L n``.

Targets are chosen per node (vectorised through int8 kind arrays):

- ``phi*``: ``"continuity"`` (mean of ``phi`` over the rigidity-``s``
  neighbourhood, a sparse averaging matrix built once), ``"rest"`` (shape
  memory), ``"user"`` (a value per node: sharp edges, conic points),
  ``"flat"`` (0);
- ``eps*``: ``"even"`` (1/3 each), ``"current"`` (no tangential motion),
  ``"rest"`` (shape memory).

Nodes can be nailed (never move) or dragged (prescribed positions, reached
over a number of steps); the rest of the surface follows. External forces are
plugged in through :attr:`Solver.extra_forces` (the data force of
:mod:`.fitting`, the contour forces of another module).

The hot path works on structure-of-arrays ``(3, n)`` buffers allocated once,
computes the local geometry inline from scalar Gram products (no general
:class:`~.geometry.LocalGeometry`, no circumcentre), and never loops over
nodes in Python. Without continuity nodes and extra forces both passes run on
each block in turn. ``tests/core/test_solver_equivalence.py`` holds the step
to the pre-optimisation one (``tests/core/solver_reference.py``) at round-off.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
import scipy.sparse as sp

from . import parallel
from .errors import DivergenceError, ParameterError

__all__ = [
    "SolverParams",
    "RestShape",
    "StepInfo",
    "RunResult",
    "Solver",
    "relax",
    "capture_rest_shape",
    "averaging_matrix",
    "PHI_KINDS",
    "EPS_KINDS",
]

#: ``phi*`` choices, in the order of their int8 codes.
PHI_KINDS = ("continuity", "rest", "user", "flat")
#: ``eps*`` choices, in the order of their int8 codes.
EPS_KINDS = ("even", "current", "rest")

_PHI_CONT, _PHI_REST, _PHI_USER, _PHI_FLAT = range(4)
_EPS_EVEN, _EPS_CURRENT, _EPS_REST = range(3)

# |phi*| is kept below pi - PHI_MARGIN: L grows like 2 r / |sin phi*| near +-pi
# (an infinitely tall spike), so the bound keeps |L| <= ~40 r.
PHI_MARGIN = 0.05
# d* is kept below (1 - D_MARGIN) r: beyond the circumcircle the angle does not
# determine the height (SIMPLEX_MATH.md 2) and L's denominator can vanish.
D_MARGIN = 1e-3
# Neighbour triangles with |a x b|^2 <= DEGENERATE |a|^2 |b|^2 (angle below
# ~1e-4 rad, or coincident neighbours, r ~ 0) have no usable normal or
# circumcircle; their nodes get the plain Laplacian pull instead.
DEGENERATE = 1e-8
# The per-step clamp never exceeds max_step * REF_FACTOR mean edge lengths of the
# state given to the solver (construction or set_points), whatever the local edges.
REF_FACTOR = 4.0
#: Least damping the explicit scheme accepts (SolverParams.gamma).
MIN_GAMMA = 0.01
#: A solve stops with a DivergenceError once the mesh's bounding box grows past this many times
#: its size at the start (or at the last set_points / scale), checked every HEALTH_EVERY steps.
GROWTH_LIMIT = 2.0
HEALTH_EVERY = 16
_NO_NODES = np.zeros(0, dtype=np.intp)


def _check_range(name, value, lo, hi, integer=False):
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ParameterError(f"{name} must be a number in [{lo}, {hi}]; got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number in [{lo}, {hi}]; got {value!r}") from None
    if not np.isfinite(v) or v < lo or v > hi:
        raise ParameterError(f"{name} must be in [{lo}, {hi}]; got {value!r}")
    if integer and v != int(v):
        raise ParameterError(f"{name} must be an integer in [{lo}, {hi}]; got {value!r}")
    return int(v) if integer else v


@dataclass(frozen=True)
class SolverParams:
    """Parameters of the explicit scheme; validated on construction.

    Attributes
    ----------
    alpha_tangent : float in [0, 0.5]
        Weight of the tangential (``eps*``) part of the internal force.
    alpha_normal : float in [0, 0.5]
        Weight of the normal (``phi*``) part of the internal force.
    gamma : float in [MIN_GAMMA, 1]
        Damping: ``1 - gamma`` of the last step's velocity is kept.
        Below :data:`MIN_GAMMA` the explicit scheme keeps nearly all its
        momentum and never settles (measured: damping 0 grew a mesh 19x in
        3,000 steps), so such values are refused.
    rigidity : int in [1, 10]
        Neighbourhood size ``s`` of the curvature-continuity mean: 1 is the
        three neighbours, each increment adds a ring.
    continuity : {"curvature", "angle"}
        What the continuity constraint averages. ``"angle"`` is the paper's
        literal rule, ``phi* = mean(phi_j)``; a sphere is then at rest only if
        every circumradius ``r`` is the same (an icosphere dual, whose ``r``
        varies by 13%, settles with a 1.2% radius spread). ``"curvature"``
        averages the mean curvature ``H = sin(phi) / r`` and sets
        ``sin(phi*) = r H*`` (``cos phi*`` keeps the sign of ``cos phi``):
        the same constraint where ``r`` is uniform, and any sphere is at rest.
    phi_target : {"continuity", "rest", "user", "flat"}
        Default ``phi*`` of every node (per-node overrides: :meth:`Solver.set_phi_target`).
    eps_target : {"even", "current", "rest"}
        Default ``eps*`` of every node.
    max_step : float in (0, 1], optional
        A node moves at most ``max_step`` times its local edge length per step.
        The explicit scheme is only conditionally stable under the strongly
        non-linear normal force (and under large external forces); the clamp
        keeps triangles from inverting in a single step. The clamp length is
        also capped at ``REF_FACTOR = 4`` mean edge lengths of the state the
        solver was given, so even an unstable configuration (e.g. a remembered
        folded shape) grows at most linearly, never to overflow. ``None``
        disables both.
    height_limit : float in (0, 100]
        ``|L|`` is clamped to ``height_limit`` local edge lengths: near-collinear
        neighbours have a huge circumradius, and with it a huge ``L``.

    Raises
    ------
    ParameterError
        A value outside its range, or an unknown target name.
    """

    alpha_tangent: float = 0.3
    alpha_normal: float = 0.3
    gamma: float = 0.35
    rigidity: int = 1
    continuity: str = "curvature"
    phi_target: str = "continuity"
    eps_target: str = "even"
    max_step: float | None = 0.5
    height_limit: float = 4.0

    def __post_init__(self):
        object.__setattr__(self, "alpha_tangent", _check_range("alpha_tangent", self.alpha_tangent, 0.0, 0.5))
        object.__setattr__(self, "alpha_normal", _check_range("alpha_normal", self.alpha_normal, 0.0, 0.5))
        object.__setattr__(self, "gamma", _check_range("gamma", self.gamma, 0.0, 1.0))
        if self.gamma < MIN_GAMMA:
            raise ParameterError(
                f"gamma (damping) must be at least {MIN_GAMMA} with the explicit scheme; got {self.gamma!r}: "
                "without damping it keeps its momentum and never settles"
            )
        object.__setattr__(self, "rigidity", _check_range("rigidity", self.rigidity, 1, 10, integer=True))
        if self.continuity not in ("curvature", "angle"):
            raise ParameterError(f"unknown continuity {self.continuity!r}; choose curvature or angle")
        if self.phi_target not in PHI_KINDS:
            raise ParameterError(f"unknown phi_target {self.phi_target!r}; choose one of {', '.join(PHI_KINDS)}")
        if self.eps_target not in EPS_KINDS:
            raise ParameterError(f"unknown eps_target {self.eps_target!r}; choose one of {', '.join(EPS_KINDS)}")
        if self.max_step is not None:
            v = _check_range("max_step", self.max_step, 0.0, 1.0)
            if v == 0.0:
                raise ParameterError("max_step must be in (0, 1] or None; got 0")
            object.__setattr__(self, "max_step", v)
        v = _check_range("height_limit", self.height_limit, 0.0, 100.0)
        if v == 0.0:
            raise ParameterError("height_limit must be in (0, 100]; got 0")
        object.__setattr__(self, "height_limit", v)


@dataclass(frozen=True)
class RestShape:
    """A shape free of position, orientation and scale (SIMPLEX_MATH.md 7).

    Attributes
    ----------
    eps : (n, 3) float64
        Metric parameters of every node (rows sum to 1).
    phi : (n,) float64
        Simplex angles.
    points : (n, 3) float64, optional
        A copy of the shape the parameters were read from (any similar copy
        gives the same rest shape). With it, shape memory pulls every node
        to the goal of its rotation-fitted stars (:mod:`.shape_memory`),
        which holds any shape exactly and stably; without it (a rest shape
        given by parameters only) the paper's ``(eps*, phi*)`` targets are
        used, exact only where every foot lies inside its circumcircle.
    ratio : (n,) float64, optional
        Signed height ratio ``h / r``: free of position, orientation and
        scale like ``phi`` and, unlike ``phi``, one-to-one in the height
        even where ``d > r`` (SIMPLEX_MATH.md 7a). Recorded with the points.
    """

    eps: np.ndarray
    phi: np.ndarray
    points: np.ndarray | None = None
    ratio: np.ndarray | None = None

    def __post_init__(self):
        if self.points is not None:
            object.__setattr__(self, "points", np.array(self.points, dtype=np.float64).reshape(-1, 3))


@dataclass(frozen=True)
class StepInfo:
    """Figures of one step, all relative to the mean local edge length ``l``.

    Attributes
    ----------
    step : int
        Steps done so far.
    residual : float
        RMS node displacement of this step / ``l``.
    max_move : float
        Largest node displacement of this step / ``l``.
    energy : float
        Mean squared internal force / ``l^2`` (0 at equilibrium of the
        internal force alone).
    n_clamped : int
        Nodes whose displacement hit ``max_step``.
    n_degenerate : int
        Nodes with degenerate neighbour triangles this step.
    """

    step: int
    residual: float
    max_move: float
    energy: float
    n_clamped: int
    n_degenerate: int


@dataclass(frozen=True)
class RunResult:
    """Outcome of :meth:`Solver.run`.

    Attributes
    ----------
    steps : int
        Steps done by this call.
    converged : bool
        The residual fell below the tolerance.
    last : StepInfo
    residuals : (steps,) float64
    """

    steps: int
    converged: bool
    last: StepInfo
    residuals: np.ndarray


def _ring_neighbourhood(neighbors: np.ndarray, s: int) -> sp.csr_matrix:
    n = len(neighbors)
    rows = np.repeat(np.arange(n), 3)
    adj = sp.csr_matrix((np.ones(3 * n, dtype=np.float64), (rows, neighbors.ravel())), shape=(n, n))
    reach = adj.copy()
    for _ in range(s - 1):
        reach = reach + reach @ adj
        reach.data[:] = 1.0
    reach = reach.tocsr()
    reach.setdiag(0.0)
    reach.eliminate_zeros()
    reach.data[:] = 1.0
    return reach


def averaging_matrix(neighbors, rigidity: int = 1) -> sp.csr_matrix:
    """Row-stochastic matrix averaging over each node's ``s``-neighbourhood.

    Parameters
    ----------
    neighbors : (n, 3) array-like of int
    rigidity : int in [1, 10]
        ``s``: nodes at graph distance ``1 .. s`` (the node itself excluded).

    Returns
    -------
    scipy.sparse.csr_matrix, (n, n) float64
        ``(A @ phi)[i]`` is the mean of ``phi`` over node ``i``'s neighbourhood.

    Raises
    ------
    ParameterError
        ``rigidity`` outside [1, 10].
    """
    s = _check_range("rigidity", rigidity, 1, 10, integer=True)
    nb = np.asarray(neighbors, dtype=np.int64).reshape(-1, 3)
    m = _ring_neighbourhood(nb, s)
    counts = np.diff(m.indptr)
    m.data = (1.0 / np.repeat(counts, counts)).astype(np.float64)
    return m


def _node_geometry(points, neighbors):
    from .geometry import local_geometry

    return local_geometry(points, neighbors)


def capture_rest_shape(mesh_or_points, neighbors=None) -> RestShape:
    """Record the current shape's ``(eps, phi)`` as a rest shape.

    Parameters
    ----------
    mesh_or_points : SimplexMesh or (n, 3) array-like of float
    neighbors : (n, 3) array-like of int, optional
        Needed when points are given.

    Returns
    -------
    RestShape
        Its parameters (``eps``, ``phi``, ``h / r``) are invariant under
        rotation, translation and uniform scaling of the input; the points
        are kept as the copy shape memory matches its stars to.

    Raises
    ------
    ParameterError
        Points given without neighbours, or shapes that disagree, or nodes
        whose neighbour triangle is degenerate (no angle can be recorded).
    """
    if neighbors is None:
        if not hasattr(mesh_or_points, "neighbors"):
            raise ParameterError("capture_rest_shape needs neighbors when given bare points")
        points, neighbors = mesh_or_points.points, mesh_or_points.neighbors
    else:
        points = mesh_or_points
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    nb = np.asarray(neighbors).reshape(-1, 3)
    if len(p) != len(nb):
        raise ParameterError(f"points and neighbors disagree: {len(p)} points, {len(nb)} neighbour rows")
    with np.errstate(all="ignore"):
        g = _node_geometry(p, nb)
    bad = ~(np.isfinite(g.phi) & np.isfinite(g.eps).all(axis=1))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ParameterError(
            f"cannot record a rest shape: {int(bad.sum())} nodes have degenerate neighbour "
            f"triangles (first: node {i}, neighbours {nb[i].tolist()})"
        )
    return RestShape(eps=g.eps.copy(), phi=g.phi.copy(), points=p.copy(), ratio=g.heights / g.radii)


ExtraForce = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


#: Meshes with at least this many nodes step their chunks on two threads.
THREAD_MIN_NODES = 50_000
#: Nodes per chunk on one thread, and on two (see :class:`Solver`'s ``chunk``).
SERIAL_CHUNK = 8192
THREAD_CHUNK = 32768


class _Workspace:
    """Scratch arrays for one chunk of ``c`` nodes (one per thread working on chunks)."""

    def __init__(self, c: int):
        self.G = np.empty((3, 3 * c))
        self.b = np.empty(c, dtype=bool)
        self.v = {k: np.empty((3, c)) for k in ("w", "t")}
        self.s = {k: np.empty(c) for k in "aa bb ab ww qa qb qw e2 e3 x s1 s2 s3".split()}


class Solver:
    """Explicit simplex-mesh deformation (SIMPLEX_MATH.md 3) with per-node constraints.

    Parameters
    ----------
    mesh : SimplexMesh
        Structure and initial positions (copied; the mesh is never modified).
    params : SolverParams, optional
    rest : RestShape, optional
        Shape memory; defaults to the initial shape (:func:`capture_rest_shape`),
        captured lazily the first time a ``"rest"`` target is used.
    chunk : int, optional
        Nodes processed per block in the hot path. The ~130 vectorised passes
        of a step run on block-sized buffers (~28 doubles per node, 1.8 MiB
        at 8192) that stay in the CPU cache; only the gather, ten per-node
        results and the update touch whole arrays. On the 2 MiB-L2-per-core
        machine of the benchmarks 8192-10240 measured best at 330k nodes on
        one thread (16384: +3%, 32768: +10%; 4096: +15%, the per-call
        overhead of ~100 ufunc calls per block). Meshes of
        :data:`THREAD_MIN_NODES` nodes or more step their blocks on two
        threads (numpy releases the GIL in its loops); there larger blocks,
        32768, measured best (fewer hand-overs of the GIL): 1.5 times the
        one-thread step at 330k nodes. Default: 8192, or 32768 on two threads.
    threads : {None, 1, 2}, optional
        Threads stepping the chunks; None: two from :data:`THREAD_MIN_NODES`
        nodes up where there is a second core, else one. Either way the
        results are the same to the bit.

    Attributes
    ----------
    params : SolverParams
    extra_forces : list of callables ``f(points, prev_points, normals) -> (n, 3)``
        External displacements added to every step (``F_ext``). ``points`` and
        ``prev_points`` are ``P(t)`` and ``P(t-1)``, ``normals`` the unit
        normals at ``t``; all ``(n, 3)`` float64 read-only views (copy them
        before keeping them). The result may be any ``(n, 3)`` array-like.
    external_only : (n,) bool
        Nodes whose internal surface force is replaced by the external term
        (e.g. contour nodes driven by their contour's own force).
    step_count : int

    Notes
    -----
    Nailed nodes keep their position. Dragged nodes move linearly to their
    target over the given number of steps and stay there (they act as nails
    afterwards until released). Both have their velocity reset.
    """

    def __init__(
        self,
        mesh,
        params: SolverParams | None = None,
        rest: RestShape | None = None,
        chunk: int | None = None,
        threads: int | None = None,
    ):
        self._chunk_arg = chunk
        if threads not in (None, 1, 2):
            raise ParameterError(f"threads must be 1, 2 or None (automatic); got {threads!r}")
        self._threads_arg = threads
        self.params = params if params is not None else SolverParams()
        if not isinstance(self.params, SolverParams):
            raise ParameterError(f"params must be a SolverParams; got {type(self.params).__name__}")
        nb = np.asarray(mesh.neighbors)
        n = len(nb)
        self.n = n
        self.neighbors = np.array(nb, dtype=np.int32)
        # gather index, slot-major: node i's k-th neighbour at k * n + i
        self._nbflat = np.ascontiguousarray(nb.T.astype(np.intp)).ravel()
        pts = np.asarray(mesh.points, dtype=np.float64)
        self._X = np.ascontiguousarray(pts.T)  # (3, n) P(t)
        self._Xp = self._X.copy()  # (3, n) P(t-1)
        self._rest = rest
        if rest is not None:
            self._check_rest(rest)
        self.extra_forces: list[ExtraForce] = []
        self.external_only = np.zeros(n, dtype=bool)
        self.step_count = 0
        self.last_info: StepInfo | None = None
        self._phi_kind = np.full(n, PHI_KINDS.index(self.params.phi_target), dtype=np.int8)
        self._phi_user = np.zeros(n, dtype=np.float64)
        self._H_target = np.full(n, np.nan)  # per-node mean-curvature targets (set_curvature_target)
        self._eps_kind = np.full(n, EPS_KINDS.index(self.params.eps_target), dtype=np.int8)
        self._nailed = np.zeros(n, dtype=bool)
        self._drag_idx = np.zeros(0, dtype=np.intp)
        self._drag_target = np.zeros((3, 0))
        self._drag_left = np.zeros(0, dtype=np.int64)
        self._A = None
        self._A_rigidity = None
        self._sm = self._sm_rest = None
        self._star_mask = None
        #: Stop with a DivergenceError when the state blows up (see GROWTH_LIMIT); False disables.
        self.check_health = True
        #: With no nails, drags or outside forces, keep the centroid's momentum (see _finish_step).
        self.hold_centroid = True
        self._volume = None  # a bare structure without faces gets the size checks only
        if hasattr(mesh, "face_offsets") and hasattr(mesh, "face_is_end") and n:
            from .geometry import FanMeasure

            self._volume = FanMeasure(mesh, "volume")
        self._dirty = True
        self._alloc()
        self._set_reference_length()
        self._prev_centroid = self._X.mean(axis=1)

    # ---------------------------------------------------------------- set-up
    def _alloc(self):
        n = self.n
        # chunks go to two threads on big meshes (disjoint slices, results in chunk order)
        if self._threads_arg is None:
            self._threaded = n >= THREAD_MIN_NODES and parallel.available()
        else:
            self._threaded = self._threads_arg == 2 and parallel.available()
        if self._chunk_arg is not None:
            self.chunk = int(self._chunk_arg)
        else:
            self.chunk = THREAD_CHUNK if self._threaded else SERIAL_CHUNK
        c = max(1, min(n, self.chunk))
        self._chunks = [(lo, min(lo + c, n)) for lo in range(0, n, c)]
        nbT = self.neighbors.T.astype(np.intp)
        # gather index of each chunk, slot-major: chunk node j's k-th neighbour at k * c + j
        self._chunk_gather = [np.ascontiguousarray(nbT[:, lo:hi]).ravel() for lo, hi in self._chunks]
        e = np.empty
        # chunk workspaces, one per thread: small enough to stay in cache between the
        # ~150 passes over a chunk
        self._work = [_Workspace(c) for _ in range(2 if self._threaded else 1)]
        # per-node values carried from the geometry pass to the update pass (as few as
        # possible: they are the step's main-memory traffic; r and the height limit are
        # recomputed from r^2 and l^2 in pass 2)
        self._Ft, self._N = e((3, n)), e((3, n))
        self._h, self._r2, self._ds2 = e(n), e(n), e(n)
        self._l2, self._H = e(n), e(n)
        self._E = None

    def _check_rest(self, rest: RestShape):
        if rest.eps.shape != (self.n, 3) or rest.phi.shape != (self.n,):
            raise ParameterError(
                f"rest shape has {len(rest.phi)} nodes (eps {rest.eps.shape}); the mesh has {self.n}"
            )
        if rest.points is not None and rest.points.shape != (self.n, 3):
            raise ParameterError(f"rest shape points have shape {rest.points.shape}; the mesh has {self.n} nodes")

    @property
    def rest(self) -> RestShape:
        """The shape memory (captured from the initial positions if never set)."""
        if self._rest is None:
            self._rest = capture_rest_shape(self._X.T, self.neighbors)
        return self._rest

    def set_rest_shape(self, rest: RestShape | None = None, points=None) -> RestShape:
        """Set the shape memory from a :class:`RestShape`, from points, or from the current state.

        Parameters
        ----------
        rest : RestShape, optional
        points : (n, 3) array-like, optional
            Positions to capture from (any similar copy gives the same rest).

        Returns
        -------
        RestShape

        Raises
        ------
        ParameterError
            Wrong number of nodes, or degenerate nodes in the captured state.
        """
        if rest is None:
            src = self._X.T if points is None else points
            rest = capture_rest_shape(src, self.neighbors)
        self._check_rest(rest)
        self._rest = rest
        self._dirty = True
        return rest

    def _nodes(self, nodes):
        if nodes is None:
            return np.arange(self.n)
        idx = np.asarray(nodes)
        if idx.dtype == bool:
            if idx.shape != (self.n,):
                raise ParameterError(f"node mask has shape {idx.shape}; expected ({self.n},)")
            return np.flatnonzero(idx)
        idx = idx.astype(np.int64).ravel()
        bad = (idx < 0) | (idx >= self.n)
        if bad.any():
            raise ParameterError(
                f"node index out of range: {int(bad.sum())} indices outside [0, {self.n}) "
                f"(first: {int(idx[bad][0])})"
            )
        return idx

    def set_phi_target(self, kind: str, nodes=None, values=None) -> None:
        """Choose ``phi*`` for some nodes.

        Parameters
        ----------
        kind : {"continuity", "rest", "user", "flat"}
        nodes : (k,) int or (n,) bool, optional
            Default: every node.
        values : float or (k,) float, optional
            Required for ``"user"``: angles in radians, ``|value| < pi``.

        Raises
        ------
        ParameterError
        """
        if kind not in PHI_KINDS:
            raise ParameterError(f"unknown phi target {kind!r}; choose one of {', '.join(PHI_KINDS)}")
        idx = self._nodes(nodes)
        if kind == "user":
            if values is None:
                raise ParameterError("phi target 'user' needs values (one angle per node, radians)")
            v = np.broadcast_to(np.asarray(values, dtype=np.float64), idx.shape)
            bad = ~np.isfinite(v) | (np.abs(v) >= np.pi)
            if bad.any():
                raise ParameterError(
                    f"user angles must be finite with |phi| < pi: {int(bad.sum())} values outside "
                    f"(first: {float(v[bad][0])!r} at node {int(idx[bad][0])})"
                )
            self._phi_user[idx] = v
        self._phi_kind[idx] = PHI_KINDS.index(kind)
        self._H_target[idx] = np.nan  # the last call decides a node's target
        self._dirty = True

    def set_curvature_target(self, nodes, values) -> None:
        """Hold a mean curvature ``H*`` at some nodes (a curvature constraint).

        ``phi*`` follows from ``sin(phi*) = r H*`` with the current circumradius
        ``r`` every step (``cos(phi*) >= 0``, as for curvature continuity), so
        the mean curvature is held while the neighbours move; a fixed ``phi*``
        would let it drift with ``r``. The nodes count as ``"user"`` nodes
        (:attr:`phi_kind`); a later :meth:`set_phi_target` on them replaces this.

        Parameters
        ----------
        nodes : (k,) int or (n,) bool
        values : float or (k,) float
            Mean curvatures (1 / length, positive where convex).

        Raises
        ------
        ParameterError
            Non-finite values or bad nodes.
        """
        idx = self._nodes(nodes)
        v = np.broadcast_to(np.asarray(values, dtype=np.float64), idx.shape)
        bad = ~np.isfinite(v)
        if bad.any():
            raise ParameterError(
                f"mean curvature targets must be finite: {int(bad.sum())} values are not "
                f"(first at node {int(idx[bad][0])})"
            )
        self._phi_kind[idx] = _PHI_USER
        self._phi_user[idx] = 0.0  # placeholder: replaced every step from r H*
        self._H_target[idx] = v
        self._dirty = True

    def set_eps_target(self, kind: str, nodes=None) -> None:
        """Choose ``eps*`` (``"even"``, ``"current"`` or ``"rest"``) for some nodes.

        Raises
        ------
        ParameterError
        """
        if kind not in EPS_KINDS:
            raise ParameterError(f"unknown eps target {kind!r}; choose one of {', '.join(EPS_KINDS)}")
        self._eps_kind[self._nodes(nodes)] = EPS_KINDS.index(kind)
        self._dirty = True

    def use_rest_shape(self, nodes=None) -> None:
        """Shape memory at some nodes: ``phi*`` and ``eps*`` from the rest shape."""
        self.set_phi_target("rest", nodes)
        self.set_eps_target("rest", nodes)

    @property
    def phi_kind(self) -> np.ndarray:
        """(n,) int8 codes into :data:`PHI_KINDS` (a copy; change with :meth:`set_phi_target`)."""
        return self._phi_kind.copy()

    @property
    def eps_kind(self) -> np.ndarray:
        """(n,) int8 codes into :data:`EPS_KINDS` (a copy)."""
        return self._eps_kind.copy()

    def nail(self, nodes, nailed: bool = True) -> None:
        """Nail (or, with ``nailed=False``, release) nodes: they do not move."""
        self._nailed[self._nodes(nodes)] = nailed
        self._dirty = True

    @property
    def nailed(self) -> np.ndarray:
        """(n,) bool: nailed nodes (a copy)."""
        return self._nailed.copy()

    def drag(self, nodes, targets, steps: int = 1) -> None:
        """Move nodes to prescribed positions, linearly over ``steps`` steps.

        Parameters
        ----------
        nodes : (k,) int
        targets : (k, 3) array-like of float
        steps : int >= 1

        Raises
        ------
        ParameterError
        """
        idx = self._nodes(nodes)
        t = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
        if len(t) != len(idx):
            raise ParameterError(f"drag got {len(idx)} nodes but {len(t)} targets")
        if not np.isfinite(t).all():
            raise ParameterError("drag targets must be finite")
        steps = _check_range("steps", steps, 1, 10**9, integer=True)
        keep = ~np.isin(self._drag_idx, idx)
        self._drag_idx = np.concatenate([self._drag_idx[keep], idx]).astype(np.intp)
        self._drag_target = np.concatenate([self._drag_target[:, keep], t.T], axis=1)
        self._drag_left = np.concatenate([self._drag_left[keep], np.full(len(idx), steps)])

    def release(self, nodes=None) -> None:
        """Stop dragging nodes (all by default)."""
        if nodes is None:
            keep = np.zeros(len(self._drag_idx), dtype=bool)
        else:
            keep = ~np.isin(self._drag_idx, self._nodes(nodes))
        self._drag_idx = self._drag_idx[keep]
        self._drag_target = self._drag_target[:, keep]
        self._drag_left = self._drag_left[keep]

    # ---------------------------------------------------------------- state
    @property
    def points(self) -> np.ndarray:
        """(n, 3) float64: current positions (a new array)."""
        return np.ascontiguousarray(self._X.T)

    def copy_points_to(self, out: np.ndarray) -> np.ndarray:
        """Write the current positions into a caller's buffer (no new array).

        Parameters
        ----------
        out : (n, 3) ndarray of float32 or float64
            E.g. Blender's own float32 position buffer: the cast happens in the
            same pass as the transposition of the solver's ``(3, n)`` state.

        Returns
        -------
        out

        Raises
        ------
        ParameterError
            ``out`` is not an ``(n, 3)`` float32 or float64 array.
        """
        if not isinstance(out, np.ndarray) or out.shape != (self.n, 3) or out.dtype not in (np.float32, np.float64):
            got = f"{out.shape} {out.dtype}" if isinstance(out, np.ndarray) else type(out).__name__
            raise ParameterError(f"copy_points_to needs an ({self.n}, 3) float32 or float64 array; got {got}")
        for k in range(3):  # one strided column per coordinate row: 3x faster than copyto(out, X.T)
            np.copyto(out[:, k], self._X[k], casting="same_kind")
        return out

    @property
    def prev_points(self) -> np.ndarray:
        """(n, 3) float64: positions one step ago (a new array)."""
        return np.ascontiguousarray(self._Xp.T)

    def set_points(self, points, keep_velocity: bool = False) -> None:
        """Replace the positions (velocity reset unless ``keep_velocity``).

        Raises
        ------
        ParameterError
            Wrong shape or non-finite values.
        """
        p = np.asarray(points, dtype=np.float64)
        if p.shape != (self.n, 3):
            raise ParameterError(f"points have shape {p.shape}; expected ({self.n}, 3)")
        if not np.isfinite(p).all():
            raise ParameterError("points must be finite")
        v = self._X - self._Xp
        self._X[...] = p.T
        self._Xp[...] = self._X - v if keep_velocity else self._X
        self._set_reference_length()
        self._prev_centroid = self._Xp.mean(axis=1)
        if self._sm is not None:
            self._sm.reset()  # the stars' rotations start afresh from the new positions

    def scale(self, factor: float, center=None) -> None:
        """Scale the mesh about ``center`` (default: the node centroid), velocity included.

        ``P(t)`` and ``P(t-1)`` scale alike, so the motion carries on at the new
        size (used to hold a volume or area while the shape changes).

        Raises
        ------
        ParameterError
            A factor that is not positive and finite.
        """
        if not (np.isfinite(factor) and factor > 0):
            raise ParameterError(f"scale factor must be positive and finite; got {factor!r}")
        c = self._X.mean(axis=1, keepdims=True) if center is None else np.asarray(center, dtype=np.float64).reshape(3, 1)
        for X in (self._X, self._Xp):
            X -= c
            X *= factor
            X += c
        self._prev_centroid = (self._prev_centroid - c.ravel()) * factor + c.ravel()
        self._set_reference_length()

    def _set_reference_length(self):
        self._ref_diag = float(np.sqrt((np.ptp(self._X, axis=1) ** 2).sum())) if self.n else 0.0
        self._ref_volume = None
        e = self.neighbors
        d = self._X[:, e[:, 0]] - self._X
        mean_edge = float(np.sqrt(np.einsum("ij,ij->j", d, d)).mean()) if self.n else 0.0
        self._ref_l2 = (REF_FACTOR * mean_edge) ** 2

    def set_params(self, **changes) -> None:
        """Change parameters (validated); per-node kind overrides are kept."""
        self.params = replace(self.params, **changes)
        self._dirty = True

    # ---------------------------------------------------------------- groups
    def _prepare(self):
        if not self._dirty:
            return
        p = self.params
        pk, ek = self._phi_kind, self._eps_kind
        n = self.n
        need_rest = (pk == _PHI_REST).any() or (ek == _EPS_REST).any()
        rest = self.rest if need_rest else None
        # shape memory by stars wherever the rest shape comes with its points (any node, any
        # shape); the paper's (eps*, phi*) targets only for rest shapes given by parameters
        self._star_mask = None
        if rest is not None and rest.points is not None and (pk == _PHI_REST).any():
            from .shape_memory import ShapeMemory

            if self._sm is None or self._sm_rest is not rest:
                self._sm = ShapeMemory(self.neighbors, rest.points)
                self._sm_rest = rest
            self._star_mask = pk == _PHI_REST
        # static parts of the targets; dynamic nodes are filled each step
        phs = np.zeros(n)
        if rest is not None:
            m = pk == _PHI_REST
            phs[m] = rest.phi[m]
        m = pk == _PHI_USER
        phs[m] = self._phi_user[m]
        lim = np.pi - PHI_MARGIN
        phs = np.clip(phs, -lim, lim)
        self._sin_static = np.sin(phs)
        self._cos_static = np.cos(phs)
        cont = pk == _PHI_CONT
        self._has_cont = bool(cont.any())
        self._cont_all = bool(cont.all())
        if self._has_cont and (self._A is None or self._A_rigidity != p.rigidity):
            self._A = averaging_matrix(self.neighbors, p.rigidity)
            self._A_rigidity = p.rigidity
        e2 = np.full(n, 1.0 / 3.0)
        e3 = np.full(n, 1.0 / 3.0)
        if rest is not None:
            m = ek == _EPS_REST
            e2[m] = rest.eps[m, 1]
            e3[m] = rest.eps[m, 2]
        self._e2_static, self._e3_static = e2, e3
        # d*^2 = r^2 + ka |a|^2 + kb |b|^2 + kab a.b (see _geometry); even eps*: r^2 - l^2 / 3
        self._eps_uniform_even = not (ek == _EPS_REST).any()
        self._dk = None if self._eps_uniform_even else (e2 * (e2 - 1.0), e3 * (e3 - 1.0), 2.0 * e2 * e3)
        # Remembered eps* may be negative (a foot outside its triangle). The tangential
        # operator then has row sums kappa = sum |eps*_j| > 1 and the explicit scheme can
        # diverge (Gershgorin: |lambda| <= 1 + kappa). Dividing alpha_t by kappa keeps
        # every row inside the stable disk; the equilibria are unchanged.
        kappa = np.abs(e2) + np.abs(e3) + np.abs(1.0 - e2 - e3)
        self._at = None
        if (kappa > 1.0 + 1e-12).any():
            self._at = p.alpha_tangent / np.maximum(kappa, 1.0)
        cur = ek == _EPS_CURRENT
        # chunk-local index lists (empty for the common uniform cases)
        self._cl_cur, self._cl_static, self._cl_cont = [], [], []
        for lo, hi in self._chunks:
            self._cl_cur.append(np.flatnonzero(cur[lo:hi]))
            self._cl_static.append(np.flatnonzero(~cont[lo:hi]) if self._has_cont else None)
            self._cl_cont.append(np.flatnonzero(cont[lo:hi]))
        # phi* means over the continuity nodes' rows only (rest and user nodes need none)
        self._A_rows = self._cont_idx = None
        if self._has_cont and not self._cont_all:
            self._cont_idx = np.flatnonzero(cont)
            # Constrained nodes (rest, user angles, flat, held curvature) stay out of the means:
            # their curvature would keep feeding their neighbours' targets, so a conic point or a
            # ridge never settles (measured: a conic point's volume grew 1.2x -> 6.3x between 2k
            # and 18k steps). Each row is renormalised over its continuity neighbours; a node whose
            # neighbourhood holds none keeps the plain mean.
            rows = self._A[self._cont_idx].tocsc()
            kept = rows[:, self._cont_idx]
            sums = np.asarray(kept.sum(axis=1)).ravel()
            lone = sums <= 0
            kept = sp.diags(1.0 / np.where(lone, 1.0, sums)) @ kept
            self._A_rows = kept.tocsr()
            self._A_lone = None
            if lone.any():
                self._A_lone = (np.flatnonzero(lone), rows[np.flatnonzero(lone)].tocsr())
        curv = np.isfinite(self._H_target) & (pk == _PHI_USER)
        self._has_curv = bool(curv.any())
        self._cl_curv = [np.flatnonzero(curv[lo:hi]) for lo, hi in self._chunks] if self._has_curv else None
        self._nail_idx = np.flatnonzero(self._nailed)
        self._dirty = False

    # ---------------------------------------------------------------- step
    def _geometry(self, ci: int, wi: int = 0):
        """Pass 1 on chunk ``ci``: inline local geometry, tangential force, curvature.

        Fills ``_Ft`` (alpha_t-weighted tangential force), ``_N`` (unit
        normals), ``_h``, ``_r2``, ``_ds2`` (d*^2, clamped), ``_l2`` and
        ``_H`` (mean curvature or angle, for the continuity means) for the
        chunk's nodes. Returns the number of degenerate nodes.

        Every quantity comes from the Gram products of ``a = P2 - P1``,
        ``b = P3 - P1``, ``q = P - P1`` and ``w = a x b``. The circumcentre
        ``C`` is never formed: it projects onto the midpoints of the chords,
        ``(C - P1).a = |a|^2 / 2`` and ``(C - P1).b = |b|^2 / 2``, so every
        product with ``C - P1`` of a vector ``u a + v b`` of the plane is
        ``(u |a|^2 + v |b|^2) / 2``. That gives ``r^2 - d^2 - h^2 =
        r^2 - |P - C|^2`` (Pythagoras) and ``d*^2`` as a quadratic form in
        the Gram products.
        """
        lo, hi = self._chunks[ci]
        c = hi - lo
        p = self.params
        X = self._X
        mul, add, sub, ein = np.multiply, np.add, np.subtract, np.einsum
        work = self._work[wi]
        v, s = work.v, work.s
        G = work.G[:3, : 3 * c]
        w, t = v["w"][:, :c], v["t"][:, :c]
        aa, bb, ab, ww, qa, qb, qw = (s[k][:c] for k in ("aa", "bb", "ab", "ww", "qa", "qb", "qw"))
        e2, e3, x, s1, s2, s3 = (s[k][:c] for k in ("e2", "e3", "x", "s1", "s2", "s3"))
        g = self._chunk_gather[ci]
        for k in range(3):  # the three neighbours of every node (1-D takes: faster than axis=1)
            np.take(X[k], g, out=G[k])
        P1, P2, P3 = G[:, :c], G[:, c : 2 * c], G[:, 2 * c :]
        # a, b, q overwrite P2, P3, P1 (a small workspace stays in cache)
        a, b, q = P2, P3, P1
        sub(P2, P1, out=a)
        sub(P3, P1, out=b)
        sub(X[:, lo:hi], P1, out=q)
        # w = a x b (unnormalised normal, SIMPLEX_MATH.md 2)
        mul(a[1], b[2], out=w[0]); mul(a[2], b[1], out=t[0]); sub(w[0], t[0], out=w[0])
        mul(a[2], b[0], out=w[1]); mul(a[0], b[2], out=t[1]); sub(w[1], t[1], out=w[1])
        mul(a[0], b[1], out=w[2]); mul(a[1], b[0], out=t[2]); sub(w[2], t[2], out=w[2])
        ein("ij,ij->j", a, a, out=aa)
        ein("ij,ij->j", b, b, out=bb)
        ein("ij,ij->j", a, b, out=ab)
        ein("ij,ij->j", w, w, out=ww)
        ein("ij,ij->j", q, a, out=qa)
        ein("ij,ij->j", q, b, out=qb)
        ein("ij,ij->j", q, w, out=qw)
        # degenerate neighbour triangles: collinear or coincident neighbours
        mul(aa, bb, out=s1)
        mul(s1, DEGENERATE, out=s2)
        bw = np.less_equal(ww, s2, out=work.b[:c])
        deg = np.flatnonzero(bw) if bw.any() else _NO_NODES
        if len(deg):
            ww[deg] = 1.0  # finite placeholder; these nodes are overwritten below
        inv_ww = np.divide(1.0, ww, out=s3)
        l2 = self._l2[lo:hi]
        # local edge length^2: mean of |a|^2, |b|^2, |a - b|^2
        add(aa, bb, out=s2); sub(s2, ab, out=l2); mul(l2, 2.0 / 3.0, out=l2)
        # circumradius^2 = |a|^2 |b|^2 |a - b|^2 / (4 |w|^2)
        r2 = self._r2[lo:hi]
        sub(s2, ab, out=s2); sub(s2, ab, out=s2)  # |a - b|^2
        mul(s1, s2, out=r2); mul(r2, inv_ww, out=r2); mul(r2, 0.25, out=r2)
        inv_wn = np.sqrt(inv_ww, out=s2)
        h = mul(qw, inv_wn, out=self._h[lo:hi])  # signed height (P - P1).n
        mul(w, inv_wn, out=self._N[:, lo:hi])
        cl = self._cl_cur[ci]
        if self._has_cont or len(cl):
            # x = (r^2 - d^2 - h^2) / 2 = (r^2 - |P - C|^2) / 2 = (P - P1).(C - P1) - |P - P1|^2 / 2,
            # with (P - P1).(C - P1) = (F - P1).(C - P1) = (e2 |a|^2 + e3 |b|^2) / 2 and the foot's
            # barycentric e2 = (|b|^2 q.a - a.b q.b) / |w|^2, e3 = (|a|^2 q.b - a.b q.a) / |w|^2:
            # 2 x = (|a|^2 |b|^2 (q.a + q.b) - a.b (|a|^2 q.b + |b|^2 q.a)) / |w|^2 - |q|^2
            add(qa, qb, out=x); mul(x, s1, out=x)
            mul(aa, qb, out=s1); mul(bb, qa, out=e2); add(s1, e2, out=s1); mul(s1, ab, out=s1)
            sub(x, s1, out=x); mul(x, inv_ww, out=x)
            ein("ij,ij->j", q, q, out=s1)
            sub(x, s1, out=x); mul(x, 0.5, out=x)
        if self._has_cont:
            Hc = self._H[lo:hi]
            if p.continuity == "curvature":
                # H = sin(phi) / r = 2 h / sqrt((2 r h)^2 + (2 x)^2) = h / sqrt(r^2 h^2 + x^2)
                mul(h, h, out=s1); mul(s1, r2, out=s1); mul(x, x, out=e2); add(s1, e2, out=s1)
                np.sqrt(s1, out=s1)
                np.divide(h, s1, out=Hc)
            else:
                # phi = atan2(2 r h, r^2 - d^2 - h^2) (SIMPLEX_MATH.md 2), both halved
                np.sqrt(r2, out=s1); mul(s1, h, out=s1)
                np.arctan2(s1, x, out=Hc)
            if len(deg):
                Hc[deg] = 0.0  # keep the neighbours' means clean
        # target foot T* = P1 + e2* a + e3* b: d*^2 = |T* - C|^2
        #   = r^2 + (e2*^2 - e2*) |a|^2 + (e3*^2 - e3*) |b|^2 + 2 e2* e3* a.b
        # (even eps*: d*^2 = r^2 - l^2 / 3)
        ds2 = self._ds2[lo:hi]
        if self._eps_uniform_even:
            mul(l2, 1.0 / 3.0, out=s1); sub(r2, s1, out=ds2)
        else:
            ka, kb, kab = self._dk[0][lo:hi], self._dk[1][lo:hi], self._dk[2][lo:hi]
            mul(ka, aa, out=ds2); add(ds2, r2, out=ds2)
            mul(kb, bb, out=s1); add(ds2, s1, out=ds2)
            mul(kab, ab, out=s1); add(ds2, s1, out=ds2)
        if len(cl):
            # eps* = eps ("current"): d* = d = |F - C|, d^2 = r^2 - h^2 - 2 x
            ds2[cl] = r2[cl] - h[cl] * h[cl] - 2.0 * x[cl]
        # d* < r (1 - D_MARGIN): L is single-valued only inside the circumcircle
        mul(r2, (1.0 - D_MARGIN) ** 2, out=s1)
        np.minimum(ds2, s1, out=ds2)
        # _Ft = alpha_t (T* - P). The tangential force alpha_t (T* - F) = _Ft + alpha_t h n
        # (F = P - h n) is completed in pass 2, where it joins the normal term.
        Ft = self._Ft[:, lo:hi]
        if self._eps_uniform_even:
            at = p.alpha_tangent  # (per-node weights only come with remembered eps*)
            add(a, b, out=t); mul(t, at / 3.0, out=t)  # T* - P1 = (a + b) / 3
            mul(q, at, out=Ft); sub(t, Ft, out=Ft)
        else:
            at = p.alpha_tangent if self._at is None else self._at[lo:hi]
            mul(a, self._e2_static[lo:hi], out=t); mul(b, self._e3_static[lo:hi], out=Ft)
            add(Ft, t, out=Ft); sub(Ft, q, out=Ft); mul(Ft, at, out=Ft)
        if len(cl):
            # no tangential motion: T* = F, alpha_t (T* - P) = -alpha_t h n
            atc = at if np.ndim(at) == 0 else at[cl]
            Ft[:, cl] = -(atc * h[cl]) * self._N[:, lo:hi][:, cl]
        if len(deg):
            # no normal, no circumcircle: plain Laplacian pull to the neighbours' centroid
            # (N = 0 makes the normal and the h n terms vanish in pass 2)
            gi = deg + lo
            nbd = self.neighbors[gi]  # (P1, P2, P3 were overwritten by a, b, q)
            cen = (X[:, nbd[:, 0]] + X[:, nbd[:, 1]] + X[:, nbd[:, 2]]) / 3.0
            self._Ft[:, gi] = p.alpha_tangent * (cen - X[:, gi])
            self._N[:, gi] = 0.0
            self._h[gi] = 0.0
            self._r2[gi] = 1.0
            self._ds2[gi] = 0.0
        return len(deg)

    def _advance(self, ci: int, hs, out_force=None, wi: int = 0):
        """Pass 2 on chunk ``ci``: normal force, then the explicit update into ``_Xp``.

        Returns (sum |F_int|^2, sum |dP|^2, max |dP|^2, clamped count).
        """
        lo, hi = self._chunks[ci]
        c = hi - lo
        p = self.params
        mul, add, sub = np.multiply, np.add, np.subtract
        work = self._work[wi]
        s = work.s
        sn, cs, den, L, m2, r = (s[k][:c] for k in ("e2", "e3", "x", "s1", "s2", "s3"))
        F, D = work.G[:3, :c], work.G[:3, c : 2 * c]
        r2, ds2, h = self._r2[lo:hi], self._ds2[lo:hi], self._h[lo:hi]
        np.sqrt(r2, out=r)
        # phi* as (sin phi*, cos phi*)
        if self._has_cont:
            hsc = hs[lo:hi]
            if p.continuity == "curvature":
                # sin(phi*) = r H*, cos(phi*) >= 0: the smooth surface through the
                # neighbours. (Keeping the sign of the current cos(phi) lets a folded node,
                # past its local sphere's equator, keep demanding a spike: measured, it
                # inflated a noisy mesh without bound.)
                mul(hsc, r, out=sn)
                np.minimum(sn, 1.0, out=sn); np.maximum(sn, -1.0, out=sn)  # (np.clip: 4x slower)
                mul(sn, sn, out=cs); sub(1.0, cs, out=cs); np.sqrt(cs, out=cs)
            else:
                lim = np.pi - PHI_MARGIN
                np.minimum(hsc, lim, out=den); np.maximum(den, -lim, out=den)
                # sin and cos from t = tan(phi*/2): numpy's tan is vectorised, its sin and cos
                # are ~8x slower; 2t / (1 + t^2) and (1 - t^2) / (1 + t^2) are within 3e-16
                mul(den, 0.5, out=den); np.tan(den, out=den)
                mul(den, den, out=L); add(L, 1.0, out=m2); np.divide(1.0, m2, out=m2)
                mul(den, m2, out=sn); mul(sn, 2.0, out=sn)
                sub(1.0, L, out=cs); mul(cs, m2, out=cs)
            sl = self._cl_static[ci]
            if len(sl):
                sn[sl] = self._sin_static[lo:hi][sl]
                cs[sl] = self._cos_static[lo:hi][sl]
        elif self._has_curv:
            np.copyto(sn, self._sin_static[lo:hi])
            np.copyto(cs, self._cos_static[lo:hi])
        else:
            sn = self._sin_static[lo:hi]  # read only
        if self._has_curv:
            cc = self._cl_curv[ci]
            if len(cc):
                # held mean curvature: sin(phi*) = r H*, cos(phi*) >= 0 (set_curvature_target)
                sv = np.minimum(np.maximum(r[cc] * self._H_target[lo:hi][cc], -1.0), 1.0)
                sn[cc] = sv
                cs[cc] = np.sqrt(1.0 - sv * sv)
        if self._has_cont or self._has_curv:
            mul(cs, r, out=cs)
        else:
            mul(self._cos_static[lo:hi], r, out=cs)
        # L(r, d*, phi*) = (r^2 - d*^2) sin / (r cos + sqrt(r^2 - d*^2 sin^2)); cs = r cos here.
        # The root's argument is >= r^2 - d*^2 > 0 (d* clamped below r, |sin| <= 1): no clamp.
        mul(sn, sn, out=den); mul(den, ds2, out=den); sub(r2, den, out=den)
        np.sqrt(den, out=den); add(den, cs, out=den)
        sub(r2, ds2, out=L); mul(L, sn, out=L)
        np.divide(L, den, out=L)
        # |L| <= height_limit * local edge length (near-collinear neighbours: r -> inf);
        # few nodes exceed it, so the test is on squares and the root taken for those only
        l2c = self._l2[lo:hi]
        mul(L, L, out=cs); mul(l2c, p.height_limit**2, out=r)
        high = np.flatnonzero(np.greater(cs, r, out=work.b[:c]))
        if len(high):
            L[high] = np.copysign(np.sqrt(l2c[high]) * p.height_limit, L[high])
        # F_int = alpha_t (T* - F) + alpha_n (L - h) n = _Ft + (alpha_t h + alpha_n (L - h)) n
        if self._at is None:
            mul(L, p.alpha_normal, out=L)  # alpha_n L + (alpha_t - alpha_n) h
            mul(h, p.alpha_tangent - p.alpha_normal, out=den)
        else:
            sub(L, h, out=L); mul(L, p.alpha_normal, out=L)
            mul(h, self._at[lo:hi], out=den)
        add(L, den, out=L)
        mul(self._N[:, lo:hi], L, out=F)
        add(F, self._Ft[:, lo:hi], out=F)
        if self._eo_idx is not None:
            eo = self._eo_local[ci]
            if len(eo):
                F[:, eo] = 0.0
        e_sum = float(np.einsum("ij,ij->", F, F))
        if not np.isfinite(e_sum):
            # last-resort guard: a node whose geometry under- or overflowed (e.g. a mesh
            # collapsed to a point at float resolution) gets no internal force this step
            F[~np.isfinite(F)] = 0.0
            e_sum = float(np.einsum("ij,ij->", F, F))
        if out_force is not None:
            out_force[:, lo:hi] = F
            return 0.0, 0.0, 0.0, 0
        X, Xp = self._X[:, lo:hi], self._Xp[:, lo:hi]
        # P(t+1) - P(t) = (1 - gamma)(P(t) - P(t-1)) + F_int + F_ext (SIMPLEX_MATH.md 3)
        sub(X, Xp, out=D)
        mul(D, 1.0 - p.gamma, out=D)
        add(D, F, out=D)
        if self._E is not None:
            add(D, self._E[:, lo:hi], out=D)
        np.einsum("ij,ij->j", D, D, out=m2)
        n_clamped = 0
        if p.max_step is not None:
            # at most max_step local edge lengths per step, and never more than
            # max_step * REF_FACTOR reference edges: an unstable mode can then grow at most
            # linearly, never exponentially to overflow
            lim2 = np.minimum(self._l2[lo:hi], self._ref_l2, out=den)
            mul(lim2, p.max_step**2, out=lim2)
            over = np.flatnonzero(~(m2 <= lim2))  # NaN counts as over
            n_clamped = len(over)
            if n_clamped:
                with np.errstate(divide="ignore", invalid="ignore"):
                    fac = np.sqrt(lim2[over] / m2[over])
                fac[~np.isfinite(fac)] = 0.0
                D[:, over] *= fac
                m2[over] *= fac * fac
        add(X, D, out=Xp)  # P(t+1) overwrites P(t-1)
        return e_sum, float(m2.sum()), float(m2.max()), n_clamped

    def _forces_setup(self, geometry: bool = True):
        self._prepare()
        eo = self.external_only
        if self._star_mask is not None:
            # shape-memory nodes take their internal force from the stars (_star_force)
            eo = eo | self._star_mask
        if eo.any():
            self._eo_idx = np.flatnonzero(eo)
            self._eo_local = [np.flatnonzero(eo[lo:hi]) for lo, hi in self._chunks]
        else:
            self._eo_idx = None
        if not geometry:
            return 0, None
        n_deg = sum(parallel.split(self._in_errstate(self._geometry), range(len(self._chunks)), big=self._threaded))
        return n_deg, self._phi_means()

    def _phi_means(self):
        """(n,) means of ``_H`` for the continuity nodes (0 elsewhere), or None."""
        if not self._has_cont:
            return None
        if self._A_rows is None:
            return self._A @ self._H
        hs = np.zeros(self.n)
        hs[self._cont_idx] = self._A_rows @ self._H[self._cont_idx]
        if self._A_lone is not None:
            li, rows = self._A_lone
            hs[self._cont_idx[li]] = rows @ self._H
        return hs

    def _one_step(self) -> StepInfo:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            X, Xp = self._X, self._Xp
            self._E = None
            self._prepare()
            if not self._has_cont and not self.extra_forces and self._star_mask is None:
                # nothing couples the chunks between the passes: run both on each chunk
                # while its intermediates are in cache (P(t+1) goes to _Xp, P(t) is intact)
                self._forces_setup(geometry=False)

                def both(ci, wi):
                    return self._geometry(ci, wi), self._advance(ci, None, wi=wi)

                done = parallel.split(self._in_errstate(both), range(len(self._chunks)), big=self._threaded)
                n_deg = sum(d for d, _ in done)
                return self._finish_step(X, Xp, n_deg, *self._totals([r for _, r in done]))
            n_deg, hs = self._forces_setup()
            if self.extra_forces:
                # read-only (n, 3) views of the (3, n) buffers
                nrm, pv, ppv = self._N.T, X.T, Xp.T
                for arr in (nrm, pv, ppv):
                    arr.flags.writeable = False
                E = np.zeros((3, self.n))
                for f in self.extra_forces:
                    ext = np.asarray(f(pv, ppv, nrm), dtype=np.float64)
                    if ext.shape != (self.n, 3):
                        raise ParameterError(
                            f"extra force {getattr(f, '__name__', f)!r} returned shape {ext.shape}; "
                            f"expected ({self.n}, 3)"
                        )
                    E += ext.T
                self._E = E
            if self._star_mask is not None:
                sf = self._star_force()
                self._E = sf if self._E is None else self._E + sf
            done = parallel.split(
                self._in_errstate(lambda ci, wi: self._advance(ci, hs, wi=wi)), range(len(self._chunks)),
                big=self._threaded,
            )
        return self._finish_step(X, Xp, n_deg, *self._totals(done))

    @staticmethod
    def _totals(per_chunk):
        """Sum the chunks' (energy, squared moves, max squared move, clamped) in chunk order."""
        e_sum = m_sum = m_max = 0.0
        n_clamped = 0
        for es, ms, mm, nc in per_chunk:
            e_sum += es
            m_sum += ms
            m_max = max(m_max, mm)
            n_clamped += nc
        return e_sum, m_sum, m_max, n_clamped

    @staticmethod
    def _in_errstate(fn):
        """``fn`` under the step's floating-point error state (numpy keeps it per thread)."""

        def run(*args, **kwargs):
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                return fn(*args, **kwargs)

        return run

    def _finish_step(self, X, Xp, n_deg, e_sum, m_sum, m_max, n_clamped) -> StepInfo:
        # roll the buffers: the new positions were written over P(t-1)
        self._X, self._Xp = Xp, X
        new, old = self._X, self._Xp
        if len(self._nail_idx):
            new[:, self._nail_idx] = old[:, self._nail_idx]
        if len(self._drag_idx):
            di, left = self._drag_idx, self._drag_left
            new[:, di] = old[:, di] + (self._drag_target - old[:, di]) / left
            arrived = left <= 1
            # targets reached are set exactly (no round-off drift)
            new[:, di[arrived]] = self._drag_target[:, arrived]
            self._drag_left = np.maximum(left - 1, 1)
        if len(self._nail_idx):
            old[:, self._nail_idx] = new[:, self._nail_idx]  # no velocity
        elif self.hold_centroid and not len(self._drag_idx) and not self.extra_forces and not self.external_only.any():
            # Nothing outside the mesh acts on it, but the paper's internal force need not sum to
            # zero (a one-sided constraint, a conic point, pushes the whole mesh along): measured,
            # a conic point's sphere swam at 4.6e-7 edges a step for ever. The centroid moves on
            # with its own velocity only (momentum is conserved), the shape is untouched.
            c_old, c_new = old.mean(axis=1), new.mean(axis=1)
            shift = (c_old - self._prev_centroid) * (1.0 - self.params.gamma) + c_old - c_new
            new += shift[:, None]
            # the step's figures after the shift: sum |D + s|^2 = sum |D|^2 + 2 s . n (c_new - c_old) + n |s|^2
            m_sum = max(0.0, m_sum + self.n * (2.0 * float(shift @ (c_new - c_old)) + float(shift @ shift)))
        self._prev_centroid = old.mean(axis=1)
        self.step_count += 1
        if self.check_health and (self.step_count % HEALTH_EVERY == 0 or not np.isfinite(m_sum)):
            self._check_health()
        mean_l2 = float(self._l2.mean())
        info = StepInfo(
            step=self.step_count,
            residual=float(np.sqrt(m_sum / self.n / mean_l2)),
            max_move=float(np.sqrt(m_max / mean_l2)),
            energy=e_sum / self.n / mean_l2,
            n_clamped=n_clamped,
            n_degenerate=n_deg,
        )
        self.last_info = info
        return info

    def _check_health(self):
        """Raise :class:`DivergenceError` when the state blew up (see :data:`GROWTH_LIMIT`)."""
        X = self._X
        p = self.params
        hint = (f"raise the damping (gamma {p.gamma:g}) or lower the weights (alpha {p.alpha_tangent:g} / "
                f"{p.alpha_normal:g})")
        if not np.isfinite(X).all():
            bad = np.flatnonzero(~np.isfinite(X).all(axis=0))
            raise DivergenceError(
                f"the solve diverged at step {self.step_count}: {len(bad)} node positions are not finite "
                f"(first: node {int(bad[0])}); {hint}"
            )
        lo, hi = X.min(axis=1), X.max(axis=1)
        if len(self._drag_idx):  # where nodes are dragged to counts as part of the size
            lo = np.minimum(lo, self._drag_target.min(axis=1))
            hi = np.maximum(hi, self._drag_target.max(axis=1))
        diag = float(np.sqrt(((hi - lo) ** 2).sum()))
        if self._ref_diag > 0 and diag > GROWTH_LIMIT * self._ref_diag:
            raise DivergenceError(
                f"the solve diverged at step {self.step_count}: the mesh grew to {diag / self._ref_diag:.2f} "
                f"times its size; {hint}"
            )
        if self._volume is not None and not self.extra_forces:
            # (only for the internal force alone: a fit's data may crumple the mesh on the way)
            v = self._volume(X.T)
            if self._ref_volume is None:
                self._ref_volume = v
            elif self._ref_volume > 0 and not v > 0:
                raise DivergenceError(
                    f"the solve turned the mesh inside out at step {self.step_count} (volume {v:.3g}, was "
                    f"{self._ref_volume:.3g}); {hint}"
                )

    def step(self, k: int = 1) -> StepInfo:
        """Advance ``k`` steps.

        Returns
        -------
        StepInfo
            Figures of the last step.

        Raises
        ------
        ParameterError
            ``k < 1``, or an extra force returned a wrong shape.
        """
        k = _check_range("k", k, 1, 10**12, integer=True)
        info = None
        for _ in range(k):
            info = self._one_step()
        return info

    def run(self, max_steps: int = 1000, tol: float = 1e-6, callback=None, check_every: int = 1) -> RunResult:
        """Step until the residual (RMS displacement / mean edge) is below ``tol``.

        Parameters
        ----------
        max_steps : int >= 1
        tol : float >= 0
        callback : callable ``f(info: StepInfo) -> bool | None``, optional
            Called after every step; returning True stops the run.
        check_every : int >= 1
            (Kept for callers that want fewer callback calls.)

        Returns
        -------
        RunResult

        Raises
        ------
        ParameterError
        """
        max_steps = _check_range("max_steps", max_steps, 1, 10**12, integer=True)
        tol = _check_range("tol", tol, 0.0, np.inf)
        res = np.empty(max_steps)
        info = None
        converged = False
        i = 0
        for i in range(max_steps):
            info = self._one_step()
            res[i] = info.residual
            if callback is not None and i % check_every == 0 and callback(info):
                break
            if info.residual <= tol:
                converged = True
                break
        return RunResult(steps=i + 1, converged=converged, last=info, residuals=res[: i + 1].copy())

    # ---------------------------------------------------------------- diagnostics
    def internal_force(self) -> np.ndarray:
        """(n, 3) float64: ``F_int`` at the current positions (no step taken)."""
        out = np.empty((3, self.n))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            _, hs = self._forces_setup()
            for ci in range(len(self._chunks)):
                self._advance(ci, hs, out_force=out)
            if self._star_mask is not None:
                out += self._star_force()
        return np.ascontiguousarray(out.T)

    def _star_force(self) -> np.ndarray:
        """(3, n): shape memory's force at its nodes, 0 elsewhere (needs this step's normals).

        ``alpha_t (g - P)_tangent + alpha_n (g - P)_normal`` with ``g`` the
        goal of the node's rotation-fitted stars (:meth:`.ShapeMemory.goals`):
        the paper's two weights, split along the neighbour-plane normal.
        """
        p = self.params
        d = self._sm.goals(self._X)
        d -= self._X
        nrm = self._N
        dn = np.einsum("ij,ij->j", d, nrm)
        d *= p.alpha_tangent
        d += (p.alpha_normal - p.alpha_tangent) * dn * nrm
        d[:, ~self._star_mask] = 0.0
        return d

    def normals(self) -> np.ndarray:
        """(n, 3) float64: unit normals at the current positions (0 at degenerate nodes)."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            self._forces_setup()
        return np.ascontiguousarray(self._N.T)


def relax(mesh, params: SolverParams | None = None, steps: int = 100, rest: RestShape | None = None) -> np.ndarray:
    """Run the explicit scheme for ``steps`` steps; one-shot form of :class:`Solver`.

    Parameters
    ----------
    mesh : SimplexMesh
        Not modified.
    params : SolverParams, optional
    steps : int >= 1
    rest : RestShape, optional
        Shape memory (default: the mesh's own shape).

    Returns
    -------
    (n, 3) float64
        The relaxed positions.

    Raises
    ------
    ParameterError
    """
    s = Solver(mesh, params, rest)
    s.step(steps)
    return s.points
