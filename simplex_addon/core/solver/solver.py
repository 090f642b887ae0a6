"""The :class:`Solver`: per-node targets and constraints, steps, runs and health checks.

The hot path of a step is in :mod:`.kernel`; the parameters in :mod:`.params`;
rest shapes in :mod:`.rest`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
import scipy.sparse as sp
from scipy.linalg.blas import daxpy as _axpy

from .. import parallel
from ..errors import DivergenceError, InsideOutError, ParameterError
from ..geometry import FanMeasure
from ..shape_memory import NewtonMemory, ShapeMemory
from . import kernel as _kernel
from .kernel import MEANS_BY_CHUNK, SERIAL_CHUNK, THREAD_CHUNK, THREAD_MIN_NODES
from .kernel import Workspace as _Workspace
from .params import (
    _EPS_CURRENT,
    _EPS_REST,
    _PHI_CONT,
    _PHI_FLAT,
    _PHI_REST,
    _PHI_USER,
    EPS_KINDS,
    GROWTH_LIMIT,
    HEALTH_EVERY,
    NEWTON_EVERY,
    NEWTON_LIMIT,
    NEWTON_REACH,
    PHI_KINDS,
    PHI_MARGIN,
    PROJECTIVE_MOMENTUM,
    REF_FACTOR,
    RunResult,
    SolverParams,
    StepInfo,
    _check_range,
)
from .rest import RestShape, averaging_matrix, capture_rest_shape

__all__ = ["Solver", "relax", "ExtraForce"]

ExtraForce = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


class Solver:
    """Explicit simplex-mesh deformation (docs/MATH.md 3) with per-node constraints.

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
        self._initial = None if rest is not None else pts.copy()  # the default rest shape's points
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
        self._A_chunks = self._A_chunks_of = None  # A's rows chunk by chunk (_phi_means)
        self._A_rigidity = None
        self._sm = self._sm_rest = None
        self._star_mask = None
        self._newton = None  # NewtonMemory of _sm_rest, built on the first Newton step
        #: Stop with a DivergenceError when the state blows up (see GROWTH_LIMIT); False disables.
        self.check_health = True
        #: With no nails, drags or outside forces, keep the centroid's momentum (see _finish_step).
        self.hold_centroid = True
        self._volume = None  # a bare structure without faces gets the size checks only
        #: Hold an open mesh's area (see _hold_area_applies); False lets it change.
        self.hold_area = True
        self._area = None
        self._ref_area = None
        if hasattr(mesh, "face_offsets") and hasattr(mesh, "face_is_end") and n:
            self._volume = FanMeasure(mesh, "volume")
            if np.asarray(mesh.face_is_end).any():
                self._area = FanMeasure(mesh, "area")
        self._dirty = True
        self._alloc()
        self._set_reference_length()
        self._ones = np.ones(self.n)
        self._prev_centroid = self._X.mean(axis=1)
        self._omega = np.zeros(3)  # the angular velocity kept by _hold_spin
        self._sigma = 0.0  # the rate of growth kept by _hold_size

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
        # per chunk: the sums of P(t)'s rows and of the move's (pass 2 fills them, if it does)
        self._row_sums = np.zeros((len(self._chunks), 2, 3))

    def _check_rest(self, rest: RestShape):
        if rest.eps.shape != (self.n, 3) or rest.phi.shape != (self.n,):
            raise ParameterError(f"rest shape has {len(rest.phi)} nodes (eps {rest.eps.shape}); the mesh has {self.n}")
        if rest.points is not None and rest.points.shape != (self.n, 3):
            raise ParameterError(f"rest shape points have shape {rest.points.shape}; the mesh has {self.n} nodes")

    @property
    def rest(self) -> RestShape:
        """The shape memory (captured from the initial positions if never set)."""
        if self._rest is None:
            # the initial positions, not the current ones: a state set or stepped since is
            # what shape memory is to undo
            self._rest = capture_rest_shape(self._initial, self.neighbors)
            self._initial = None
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
        self._initial = None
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
                f"node index out of range: {int(bad.sum())} indices outside [0, {self.n}) (first: {int(idx[bad][0])})"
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
        self._omega = np.zeros(3)
        self._sigma = 0.0
        if not keep_velocity:
            self._ref_area = None  # a new state: its area is the one held
        if keep_velocity:
            mom, inertia, _ = self._spin_moments(self._Xp, self._X)
            try:
                self._omega = np.linalg.solve(inertia, mom)
            except np.linalg.LinAlgError:
                pass
            self._sigma = self._size_moments(self._Xp, self._X)[0]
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
        c = (
            self._X.mean(axis=1, keepdims=True)
            if center is None
            else np.asarray(center, dtype=np.float64).reshape(3, 1)
        )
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
            if self._sm is None or self._sm_rest is not rest:
                self._sm = ShapeMemory(self.neighbors, rest.points)
                self._sm_rest = rest
                self._newton = None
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
        # one-sided constraints (a user angle or curvature, flattening) can exert a net torque
        self._one_sided = bool(((pk == _PHI_USER) | (pk == _PHI_FLAT)).any())
        self._dirty = False

    # ---------------------------------------------------------------- step
    # ---------------------------------------------------------------- the kernel (kernel.py)
    _geometry = _kernel.block_geometry
    _advance = _kernel.block_advance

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
        """(n,) means of ``_H`` for the continuity nodes (0 elsewhere), or None.

        With continuity at every node and a kernel that can (``block_advance.means_by_chunk``),
        :data:`~.kernel.MEANS_BY_CHUNK` instead: pass 2 forms each chunk's means itself.
        """
        if not self._has_cont:
            return None
        if self._A_rows is None:
            if getattr(type(self)._advance, "means_by_chunk", False):
                # pass 2 forms each chunk's means by the chunk's rows of A, on its thread
                if self._A_chunks_of is not self._A:
                    self._A_chunks = [self._A[lo:hi] for lo, hi in self._chunks]
                    self._A_chunks_of = self._A
                return MEANS_BY_CHUNK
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
                self._in_errstate(lambda ci, wi: self._advance(ci, hs, wi=wi)),
                range(len(self._chunks)),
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
        # P(t)'s centroid and the mean move from pass 2's per-chunk sums (summed in chunk order:
        # the same on one thread or two), else from the rows
        if getattr(type(self)._advance, "sums_rows", False):
            sums = self._row_sums.sum(axis=0) / self.n
            c_old, mean_move = sums[0], sums[1]
        else:
            c_old = self._centroid(old)
            mean_move = None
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
            if mean_move is None:  # the whole arrays, in the arithmetic of before (the same bits)
                c_new = self._centroid(new)
                shift = (c_old - self._prev_centroid) * (1.0 - self.params.gamma) + c_old - c_new
                mean_move = c_new - c_old
            else:
                shift = (c_old - self._prev_centroid) * (1.0 - self.params.gamma) - mean_move
            new += shift[:, None]
            # the step's figures after the shift: sum |D + s|^2 = sum |D|^2 + 2 s . n (c_new - c_old) + n |s|^2
            m_sum = max(0.0, m_sum + self.n * (2.0 * float(shift @ mean_move) + float(shift @ shift)))
            if self._one_sided:
                m_sum = self._hold_spin(old, new, m_sum)
                if self._has_cont and not self._has_curv:
                    m_sum = self._hold_size(old, new, m_sum)
            self._prev_centroid = c_old
        else:
            self._prev_centroid = c_old
        if self._hold_area_applies():
            m_sum = self._hold_the_area(new, m_sum)
        self.step_count += 1
        if self.check_health and (self.step_count % HEALTH_EVERY == 0 or not np.isfinite(m_sum)):
            self._check_health()
        mean_l2 = float(self._l2 @ self._ones) / self.n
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

    def _hold_area_applies(self) -> bool:
        """An open mesh that nothing outside holds keeps its area (``hold_area``).

        Curvature continuity smooths detail away, and an open mesh has no volume to hold: a
        scanned face lost 4.4 % of its area in 1,000 default steps with its rim driven by its
        contour, and as much with the rim nailed. So, as a morph holds its size, the state is
        scaled about its centroid after every step to the area it started the solve with. Not
        with nails, drags or outside forces (they fix the size). Only with the ends driven by
        their contours (:func:`~..contours.install_contours`; their forces and tangent
        constraints are the mesh's own, marked ``internal``): an end nothing drives collapses,
        and scaling would only hide it.
        """
        if not self.hold_area or self._area is None or len(self._nail_idx) or len(self._drag_idx):
            return False
        return bool(self.extra_forces) and all(getattr(f, "internal", False) for f in self.extra_forces)

    def _hold_the_area(self, new, m_sum):
        a = float(self._area(new.T))
        if self._ref_area is None:
            self._ref_area = float(self._area(self._Xp.T))  # the state this solve started from
        if not (a > 0 and self._ref_area > 0):
            return m_sum
        f = np.sqrt(self._ref_area / a)
        c = self._centroid(new)
        new -= c[:, None]
        new *= f
        new += c[:, None]
        return m_sum

    def _centroid(self, rows) -> np.ndarray:
        """(3,) mean of (3, n) coordinate rows: one BLAS matrix-vector product (a third of ``mean``'s time)."""
        return (rows @ self._ones) / self.n

    def _spin_moments(self, old, new):
        """Angular momentum ``sum q x (new - old)`` and inertia about the centroid, from row dot products."""
        n = self.n
        c = self._centroid(old)
        cn = self._centroid(new)
        d = lambda a, b: float(np.dot(a, b))  # noqa: E731
        ox, oy, oz = old
        nx, ny, nz = new
        # sum (old - c) x new = sum old x new - n c x c_new (and sum (old - c) x old = 0)
        mom = np.array([d(oy, nz) - d(oz, ny), d(oz, nx) - d(ox, nz), d(ox, ny) - d(oy, nx)]) - n * np.cross(c, cn)
        g = np.array([[d(ox, ox), d(ox, oy), d(ox, oz)], [0.0, d(oy, oy), d(oy, oz)], [0.0, 0.0, d(oz, oz)]])
        g = np.triu(g) + np.triu(g, 1).T - n * np.outer(c, c)  # sum q q^T
        inertia = np.trace(g) * np.eye(3) - g
        return mom, inertia, c

    def _hold_spin(self, old, new, m_sum):
        """Let the mesh turn on with its own damped angular velocity only (no torque from inside).

        The paper's internal force is invariant under rotations, yet its discrete form need
        not exert zero torque where a constraint is one-sided: a conic point's sphere spun at
        3.9e-7 rad a step for ever, so it never came to rest. Like the centroid's momentum,
        the angular velocity is kept as it was, damped; the shape is untouched. Run only with
        one-sided constraints (user angles or curvatures, flattening), where it costs about
        twelve dot products and six axpys of the node rows a step.
        """
        mom, inertia, c = self._spin_moments(old, new)
        try:
            omega = np.linalg.solve(inertia, mom)
        except np.linalg.LinAlgError:
            return m_sum  # every node on one line: no rotation to speak of
        keep = self._omega * (1.0 - self.params.gamma)
        dw = keep - omega
        if not np.isfinite(dw).all():
            return m_sum
        # new += dw x (old - c): per row, two in-place multiply-adds and a constant
        wx, wy, wz = (float(v) for v in dw)
        ox, oy, oz = old
        blas = new.flags.c_contiguous and new.dtype == np.float64  # axpy writes in place only then
        for row, (a, u), (b, v) in ((0, (wy, oz), (-wz, oy)), (1, (wz, ox), (-wx, oz)), (2, (wx, oy), (-wy, ox))):
            if blas:
                _axpy(u, new[row], a=a)
                _axpy(v, new[row], a=b)
            else:
                new[row] += a * u + b * v
        new -= np.cross(dw, c)[:, None]
        self._omega = keep
        # |D + dw x q|^2 summed: |D|^2 + 2 dw . (q x D) + dw^T I dw, with sum q x D = mom
        return max(0.0, m_sum + 2.0 * float(dw @ mom) + float(dw @ inertia @ dw))

    def _size_moments(self, old, new):
        """``(sigma, sum q . D, sum |q|^2)``: the step's uniform growth rate about the centroid.

        ``q = old - c``, ``D = new - old``; ``sigma`` is the least-squares ``s`` of ``D = s q``.
        From row dot products: ``sum q . D = sum old . new - n c . c_new - sum |q|^2``.
        """
        n = self.n
        c, cn = self._centroid(old), self._centroid(new)
        qq = float(np.einsum("ij,ij->", old, old)) - n * float(c @ c)
        qd = float(np.einsum("ij,ij->", old, new)) - n * float(c @ cn) - qq
        if not qq > 0:
            return 0.0, qd, qq
        return qd / qq, qd, qq

    def _hold_size(self, old, new, m_sum):
        """Let the mesh grow or shrink with its own damped rate only (no growth from inside).

        The internal force is invariant under scaling (its targets, ``eps*`` and ``phi*``, are
        ratios and angles), so the size is as free as the position and the orientation: a
        shape with no exact equilibrium leaks its residual into it. Measured: a conic point's
        sphere (1,280 nodes) grew 1.4e-8 of its volume a step, faster and faster (1.0035 after
        160k steps), while its residual fell. As with the centroid and the spin, the growth
        rate is kept as it was, damped; the shape is untouched. Run with the spin's hold
        (one-sided constraints on a mesh nothing outside acts on), and only where the
        constraints are local features among curvature-continuity nodes: a user curvature
        sets a size (it is a length), and angle targets on every node (the Inflate preset)
        blow the mesh up through exactly this freedom, as they are meant to.
        """
        sigma, qd, qq = self._size_moments(old, new)
        keep = self._sigma * (1.0 - self.params.gamma)
        ds = keep - sigma
        if not (qq > 0 and np.isfinite(ds)):
            return m_sum
        c = self._centroid(old)
        new += ds * (old - c[:, None])
        self._sigma = keep
        # |D + ds q|^2 summed: |D|^2 + 2 ds sum q . D + ds^2 sum |q|^2
        return max(0.0, m_sum + 2.0 * ds * qd + ds * ds * qq)

    def _check_health(self):
        """Raise :class:`DivergenceError` when the state blew up (see :data:`GROWTH_LIMIT`)."""
        X = self._X
        p = self.params
        hint = (
            f"raise the damping (gamma {p.gamma:g}) or lower the weights (alpha {p.alpha_tangent:g} / "
            f"{p.alpha_normal:g})"
        )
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
        if self._volume is not None and self._area is None and not self.extra_forces:
            # (only for the internal force alone: a fit's data may crumple the mesh on the way;
            # and only for a closed mesh: an open surface's fan "volume" is measured from the
            # origin, and a hemisphere whose rim nothing holds passes through 0 as it flattens)
            v = self._volume(X.T)
            if self._ref_volume is None:
                self._ref_volume = v
            elif self._ref_volume > 0 and not v > 0:
                raise InsideOutError(
                    f"the solve turned the mesh inside out at step {self.step_count} (volume {v:.3g}, was "
                    f"{self._ref_volume:.3g}); {hint}",
                    step=self.step_count,
                    size=float(v),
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
                out += self._star_force(newton=False)
        return np.ascontiguousarray(out.T)

    def _star_force(self, newton: bool = True) -> np.ndarray:
        """(3, n): shape memory's force at its nodes, 0 elsewhere (needs this step's normals).

        ``alpha_t (g - P)_tangent + alpha_n (g - P)_normal`` with ``g`` the
        goal of the node's rotation-fitted stars (:meth:`.ShapeMemory.goals`):
        the paper's two weights, split along the neighbour-plane normal. With
        ``newton`` (the step's; :meth:`internal_force` reports the force itself)
        and ``memory_step`` allowing it, ``goal - P`` is first multiplied by
        Newton's ``4 H^-1`` (:class:`~..shape_memory.NewtonMemory`).
        """
        p = self.params
        d = self._sm.goals(self._X)
        d -= self._X
        kind, free = self._memory_step() if newton else ("explicit", None)
        if free is not None:
            d[:, ~free] = 0.0
            if kind == "newton":
                if self._newton is None:
                    self._newton = NewtonMemory(self.neighbors, self._sm_rest.points)
                d = self._newton.direction(d, self._X, free)
            else:
                d = self._sm.laplacian_direction(d, free)
            # Newton's step is exact near the rest shape, where the slow modes are what is left to
            # undo. Far from it (a drag of several edges) the rest shape's Hessian is not the
            # state's, and its full step overshoots: the step is scaled as a whole (its direction
            # kept) so that no node moves more than NEWTON_REACH mean edges.
            reach = NEWTON_REACH * np.sqrt(float(self._l2 @ self._ones) / self.n)
            big = float(np.sqrt(np.einsum("ij,ij->j", d, d).max())) * max(p.alpha_tangent, p.alpha_normal)
            if big > reach:
                d *= reach / big
        nrm = self._N
        dn = np.einsum("ij,ij->j", d, nrm)
        d *= p.alpha_tangent
        d += (p.alpha_normal - p.alpha_tangent) * dn * nrm
        if kind == "projective" and free is not None:
            extra = PROJECTIVE_MOMENTUM - (1.0 - p.gamma)  # the heavy ball on top of the scheme's own
            if extra > 0:
                d[:, free] += extra * (self._X[:, free] - self._Xp[:, free])
        d[:, ~self._star_mask] = 0.0
        return d

    def prepare_memory(self) -> str | None:
        """Build shape memory's global factor now (Newton's or the projective step's), if a step would.

        The first step of a shape-memory solve factorises the stars' stiffness (about 2 s at
        6,000 nodes, 6 s at 20,000 for Newton's); an interactive caller can say so and do it
        here first. Returns what was built (``"newton"``, ``"projective"``) or None.
        """
        self._prepare()
        if self._star_mask is None:
            return None
        kind, free = self._memory_step(every=False)
        if free is None:
            return None
        if kind == "newton":
            if self._newton is None:
                self._newton = NewtonMemory(self.neighbors, self._sm_rest.points)
            self._newton.prepare(free)
        else:
            self._sm.laplacian_direction(np.zeros((3, self.n)), free)
        return kind

    def _memory_step(self, every: bool = True):
        """``(kind, free)``: this step's way to move the shape-memory nodes, and which move.

        ``kind`` is ``"newton"``, ``"projective"`` or ``"explicit"`` (``free`` None). Nailed,
        dragged and outside-force-only nodes are held in the global systems (their positions
        are given); nodes without shape memory follow their own forces.
        """
        kind = self.params.memory_step
        if kind == "explicit" or self._sm_rest is None or self._sm_rest.points is None:
            return "explicit", None
        free = self._star_mask & ~self._nailed & ~self.external_only
        if len(self._drag_idx):
            free[self._drag_idx] = False
        k = int(free.sum())
        if k == 0:
            return "explicit", None
        if kind == "auto":
            kind = "newton" if k <= NEWTON_LIMIT else "explicit"
        if kind == "newton" and every and self.step_count % NEWTON_EVERY:
            return "explicit", None  # the explicit force between Newton's steps
        return kind, free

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
