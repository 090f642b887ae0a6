"""Metamorphosis through shape parameters (docs/MATH.md 7, 7.4).

A shape is the mesh structure plus ``(eps1, eps2, phi)`` at every node: ``3 n``
numbers free of position, orientation and scale. To morph A into B, A must
have B's structure (the same rotation system; a recorded transformation
replayed on A gets it there); every node then takes B's shape as its rest
shape and shape memory carries A there. The shape fixes everything but the
size, so the volume (or the area) is held at A's along the way, or grows into
B's.

How the mesh gets there. Carried by shape memory's force from A alone (the
paper's explicit scheme), a far target is reached slowly or not at all: the
slowest modes of any local force (a limb swinging) decay over thousands of
steps, and the paper's ``(eps, phi)`` force diverges on irregular targets
(docs/MATH.md 7a). So the rest shape itself travels: at step ``k`` of
``N`` every node's star (the node and its three neighbours) is given its
shape at time ``t_k`` between A's and B's (rotation angles grow and stretches
blend, :class:`~.shape_memory.MorphPath`), and the mesh is the best fit of
all stars, solved exactly each step (one factorised sparse matrix). At
``t = 1`` the stars are B's and the mesh is B: the morph lands on the target
exactly (shape distance at round-off), the size held at every step.

:func:`morph` runs that, records the states to bake as shape keys, and picks
them densely enough that the linear blends between two keys (the frames in
between) hold the size too.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import procrustes

from .errors import InsideOutError, ParameterError, TopologyError
from .geometry import FanMeasure
from .shape_memory import MorphPath, ShapeMemory
from .solver import RestShape

__all__ = ["HOLDS", "Morph", "MorphResult", "morph", "shape_distance", "similarity_deviation"]

#: What :func:`morph` holds: A's enclosed volume, A's area, the target's size (A's size
#: growing into B's along the way), or nothing (the stars' own size).
HOLDS = ("volume", "area", "target", "none")
#: Largest relative size error of the linear blend between two recorded states (a frame
#: between two shape keys); :func:`morph` records states densely enough to stay below it.
BLEND_TOL = 5e-4
#: At most this many bytes of recorded states (a 20k-node morph of 200 steps takes 96 MB).
MAX_STATE_BYTES = 2 << 30
#: Shape-memory iterations after the path when it did not land (degenerate stars).
POLISH_ITERATIONS = 200


@dataclass(frozen=True)
class MorphResult:
    """Outcome of :func:`morph`.

    Attributes
    ----------
    states : (k, n, 3) float64
        Recorded node positions, the start first and the last step last.
    steps : int
        Steps taken.
    converged : bool
        The last state's shape distance to the target is at most ``tol``.
    distance : float
        :func:`shape_distance` of the last state to the target.
    size_error : float
        Largest relative error of the held size over every step (0 for ``hold="none"``).
    blend_error : float
        Largest relative size error of the linear blends between consecutive
        recorded states (the frames between two baked keys), checked at a
        quarter, a half and three quarters.
    recorded : (k,) int
        The step of each recorded state.
    distances : (k,) float64
        The shape distance of each recorded state.
    warnings : tuple of str
        What did not go as asked (stopped early, not landed).
    """

    states: np.ndarray
    steps: int
    converged: bool
    distance: float
    size_error: float = 0.0
    blend_error: float = 0.0
    recorded: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    distances: np.ndarray = field(default_factory=lambda: np.zeros(0))
    warnings: tuple = ()


def shape_distance(points_a, points_b) -> float:
    """How far two node sets are from being the same shape: 0 up to a similarity.

    The Procrustes disparity (scipy): the sum of squared differences after
    both are centred, scaled to unit norm and optimally rotated, so 0 for
    shapes that differ by a translation, rotation and uniform scale, and at
    most 1.
    """
    return float(procrustes(np.asarray(points_a, dtype=np.float64), np.asarray(points_b, dtype=np.float64))[2])


def similarity_deviation(points, reference) -> float:
    """Largest node distance from ``reference`` to the best similarity image of ``points``.

    ``points`` is centred, turned (no reflection) and scaled onto ``reference``
    by least squares (Umeyama). The result is in ``reference``'s units: 0 for
    a similar copy, and, unlike :func:`shape_distance`, not normalised, so it
    can be read in edge lengths.

    Parameters
    ----------
    points, reference : (n, 3) array-like of float
    """
    x = np.asarray(points, dtype=np.float64)
    y = np.asarray(reference, dtype=np.float64)
    xc, yc = x - x.mean(axis=0), y - y.mean(axis=0)
    u, s, vt = np.linalg.svd(xc.T @ yc)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    u[:, -1] *= d
    s[-1] *= d
    return float(np.abs((s.sum() / (xc * xc).sum()) * xc @ (u @ vt) - yc).max())


def _cyclic_canonical(neighbors) -> np.ndarray:
    """Each row rotated to start at its smallest node (rows equal up to a cyclic shift match)."""
    nb = np.asarray(neighbors)
    first = np.argmin(nb, axis=1)
    idx = (first[:, None] + np.arange(3)) % 3
    return np.take_along_axis(nb, idx, axis=1)


def _smoothstep(u: float) -> float:
    return u * u * (3.0 - 2.0 * u)


class _Size:
    """The size a morph holds at time ``t`` and the rescaling that gets a state there."""

    def __init__(self, mesh, hold, start, target):
        self.hold = hold
        self.kind = "area" if hold == "area" else "volume"
        self.measure = None if hold == "none" else FanMeasure(mesh, self.kind)
        self.power = 2.0 if self.kind == "area" else 3.0
        if self.measure is None:
            return
        self.a = self.measure(start)
        if not self.a > 0:
            raise ParameterError(f"the mesh's {self.kind} is {self.a:.6g}: nothing to hold")
        self.b = self.a
        if hold == "target":
            self.b = self.measure(target)
            if not self.b > 0:
                raise ParameterError(f"the target's {self.kind} is {self.b:.6g}: its size cannot be matched")

    def want(self, t: float) -> float:
        """Size at time ``t``: A's, or A's growing linearly in length into B's."""
        la, lb = self.a ** (1.0 / self.power), self.b ** (1.0 / self.power)
        return ((1.0 - t) * la + t * lb) ** self.power

    def apply(self, x: np.ndarray, t: float, step: int) -> np.ndarray:
        if self.measure is None:
            return x
        size = self.measure(x)
        if not size > 0:  # NaN too
            raise InsideOutError(
                f"the morph turned the mesh inside out at step {step} ({self.kind} {size:.6g}): "
                "the target is folded (nodes whose neighbour triangles flip); relax the target first",
                step=step,
                size=float(size),
            )
        c = x.mean(axis=0)
        return (x - c) * (self.want(t) / size) ** (1.0 / self.power) + c

    def error(self, x: np.ndarray, t: float) -> float:
        if self.measure is None:
            return 0.0
        return abs(self.measure(x) / self.want(t) - 1.0)


def _pick_states(states, times, size: _Size, record_every: int, blend_tol: float):
    """Indices of the states to record: at most ``record_every`` apart, and closer where the
    linear blend of two neighbours (the frames between two keys) would miss the held size."""
    last = len(states) - 1
    keep = [0]
    worst = 0.0
    j = 0
    while j < last:
        k = min(j + record_every, last)
        while True:
            err = 0.0
            if size.measure is not None and k > j + 1:
                for u in (0.25, 0.5, 0.75):
                    blend = (1.0 - u) * states[j] + u * states[k]
                    err = max(err, size.error(blend, (1.0 - u) * times[j] + u * times[k]))
            if err <= blend_tol or k == j + 1:
                break
            k = j + max(1, (k - j) // 2)
        if k == j + 1 and size.measure is not None:
            for u in (0.25, 0.5, 0.75):
                blend = (1.0 - u) * states[j] + u * states[k]
                err = max(err, size.error(blend, (1.0 - u) * times[j] + u * times[k]))
        worst = max(worst, err)
        keep.append(k)
        j = k
    return np.asarray(keep, dtype=np.int64), worst


class Morph:
    """A morph of one mesh into another's shape, one step at a time (for a live viewport).

    The stateful form of :func:`morph` (which runs it to the end): build it,
    call :meth:`step` until :attr:`done`, then :meth:`result`. The parameters,
    checks and errors are :func:`morph`'s.

    Attributes
    ----------
    k : int
        Steps taken.
    steps : int
        Steps of the whole path.
    state : (n, 3) float64
        The current shape (read only).
    distance : float
        Its shape distance to the target.
    """

    def __init__(
        self,
        mesh,
        target,
        *,
        steps: int = 200,
        record_every: int = 10,
        hold: str = "volume",
        tol: float = 1e-8,
        blend_tol: float = BLEND_TOL,
    ):
        n, target_points = _check_morph(mesh, target, steps, record_every, hold, tol, blend_tol)
        self.mesh = mesh
        self.steps = int(steps)
        self.record_every = int(record_every)
        self.tol = float(tol)
        self.blend_tol = float(blend_tol)
        self.target_points = target_points
        start = np.asarray(mesh.points, dtype=np.float64)
        self._size = _Size(mesh, hold, start, target_points)
        self._states = [start.copy()]
        self._times = [0.0]
        self._dist = [shape_distance(start, target_points)]
        self._size_err = 0.0
        self._notes = []
        self.k = 0
        self._path = None
        self._finished = self._dist[0] <= tol and (hold != "target" or self._size.error(start, 1.0) <= 1e-12)

    @property
    def done(self) -> bool:
        """The path is at its end (or there was nothing to do)."""
        return self._finished

    @property
    def state(self) -> np.ndarray:
        return self._states[-1]

    @property
    def distance(self) -> float:
        return self._distance_at(len(self._states) - 1)

    def _distance_at(self, i: int) -> float:
        if self._dist[i] is None:
            self._dist[i] = shape_distance(self._states[i], self.target_points)
        return self._dist[i]

    def step(self, k: int = 1) -> np.ndarray:
        """Advance ``k`` steps (no further than the end); returns the current shape."""
        for _ in range(int(k)):
            if self._finished:
                break
            if self._path is None:
                self._path = MorphPath(self.mesh.neighbors, self._states[0], self.target_points)
            self.k += 1
            t = _smoothstep(self.k / self.steps)
            x = self._size.apply(self._path.shape(t), t, self.k)
            self._size_err = max(self._size_err, self._size.error(x, t))
            self._states.append(x)
            self._times.append(t)
            self._dist.append(None)  # measured when asked (distance, result): a third of a step's cost
            if self.k == self.steps:
                self._polish()
                self._finished = True
        return self.state

    def _polish(self):
        distance = self.distance
        if distance <= self.tol:
            return
        # degenerate stars (a collapsed neighbour triangle in A or B) make the path miss B: shape
        # memory of B from where it ended, the best state kept
        memory = ShapeMemory(self.mesh.neighbors, self.target_points)
        x = self._states[-1]
        best = (distance, x)
        for _ in range(POLISH_ITERATIONS):
            xt = np.ascontiguousarray(x.T)
            x = self._size.apply(np.ascontiguousarray(memory.implicit_step(xt, xt, 1e3).T), 1.0, self.k)
            d = shape_distance(x, self.target_points)
            if d < best[0]:
                best = (d, x)
            if d <= self.tol:
                break
        if best[0] < distance:
            self._states[-1] = best[1]
            self._dist[-1] = best[0]
            self._size_err = max(self._size_err, self._size.error(best[1], 1.0))
        if self._dist[-1] > self.tol:
            self._notes.append(
                f"did not land on the target: shape distance {self._dist[-1]:.3g} (asked "
                f"{self.tol:.3g}); the target has degenerate nodes (collinear neighbours)"
            )

    def result(self) -> MorphResult:
        """The states so far (recorded as :func:`morph` records them) and the figures."""
        notes = list(self._notes)
        if not self._finished:
            notes.insert(0, f"stopped at step {self.k} of {self.steps}: the shape is part of the way there")
        picked, blend_err = _pick_states(self._states, self._times, self._size, self.record_every, self.blend_tol)
        distance = self.distance
        return MorphResult(
            states=np.stack([self._states[i] for i in picked]),
            steps=self.k,
            converged=bool(distance <= self.tol),
            distance=float(distance),
            size_error=float(self._size_err),
            blend_error=float(blend_err),
            recorded=picked,
            distances=np.asarray([self._distance_at(int(i)) for i in picked]),
            warnings=tuple(notes),
        )


def _check_morph(mesh, target, steps, record_every, hold, tol, blend_tol):
    """Validate :func:`morph`'s arguments; returns ``(n, target_points)``."""
    if hold not in HOLDS:
        raise ParameterError(f"hold must be one of {', '.join(HOLDS)}; got {hold!r}")
    for name, v in (("steps", steps), ("record_every", record_every)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ParameterError(f"{name} must be a whole number of at least 1; got {v!r}")
    if not (isinstance(tol, (int, float)) and tol > 0) or not (blend_tol > 0):
        raise ParameterError(f"tol and blend_tol must be positive; got {tol!r} and {blend_tol!r}")
    n = mesh.n_nodes
    need = (int(steps) + 1) * n * 24
    if need > MAX_STATE_BYTES:
        raise ParameterError(
            f"{steps} steps of {n} nodes would hold {need / 2**30:.1f} GiB of states "
            f"(at most {MAX_STATE_BYTES / 2**30:.0f} GiB): use fewer steps"
        )
    if isinstance(target, RestShape):
        if target.phi.shape != (n,):
            raise ParameterError(f"the target shape has {len(target.phi)} nodes; the mesh has {n}")
        if target.points is None:
            raise ParameterError(
                "the target rest shape has no points: capture it from a shape "
                "(capture_rest_shape) so the morph can realise it"
            )
        target_points = target.points
    elif hasattr(target, "neighbors"):
        if target.n_nodes != n:
            raise TopologyError(
                f"different structures: the mesh has {n} nodes, the target {target.n_nodes}; "
                "replay the target's transformation on the mesh first"
            )
        # the same rotation system: each node's neighbours in the same cyclic order
        differ = np.flatnonzero((_cyclic_canonical(target.neighbors) != _cyclic_canonical(mesh.neighbors)).any(axis=1))
        if len(differ):
            i = int(differ[0])
            raise TopologyError(
                f"different structures: {len(differ)} nodes have other neighbours in the target "
                f"(first: node {i}, {mesh.neighbors[i].tolist()} here, "
                f"{np.asarray(target.neighbors)[i].tolist()} there); "
                "replay the target's transformation on the mesh first"
            )
        target_points = np.asarray(target.points, dtype=np.float64)
    else:
        target_points = np.asarray(target, dtype=np.float64)
        if target_points.shape != (n, 3):
            raise ParameterError(f"target points have shape {target_points.shape}; expected ({n}, 3)")
    if not np.isfinite(target_points).all():
        bad = np.flatnonzero(~np.isfinite(target_points).all(axis=1))
        raise ParameterError(f"the target has {len(bad)} non-finite node positions (first: node {int(bad[0])})")
    if not np.ptp(target_points, axis=0).max() > 0:
        raise ParameterError("the target has zero size: every node is at one point")
    return n, target_points


def morph(
    mesh,
    target,
    *,
    steps: int = 200,
    record_every: int = 10,
    hold: str = "volume",
    tol: float = 1e-8,
    params=None,
    callback=None,
    blend_tol: float = BLEND_TOL,
) -> MorphResult:
    """Carry a simplex mesh into the shape of another with the same structure.

    Parameters
    ----------
    mesh : SimplexMesh
        A, starting from ``mesh.points`` (not modified).
    target : SimplexMesh, (n, 3) array-like, or RestShape
        B: a mesh with A's rotation system, its node positions, or a rest
        shape with its points (:func:`~.solver.capture_rest_shape`). It may
        sit anywhere, turned and scaled.
    steps : int >= 1
        Steps of the path from A to B (one exact solve each); the last lands on B.
    record_every : int >= 1
        Record a state at least every this many steps (and more densely where
        the blend between two keys would miss the held size by ``blend_tol``).
    hold : {"volume", "area", "target", "none"}
        Held at every step: A's enclosed volume (ends capped), A's area, the
        target's size (A's volume growing into B's), or nothing.
    tol : float > 0
        The morph has landed (``converged``) when the last state's shape
        distance to B is at most this.
    params : ignored
        Accepted for compatibility; the path needs no weights or damping.
    callback : callable, optional
        ``callback(step, state)`` after every step; return True to stop (the
        states so far are kept, with a warning).
    blend_tol : float > 0

    Returns
    -------
    MorphResult

    Raises
    ------
    TopologyError
        ``target`` is a mesh of another structure (different node count or
        neighbours): replay the transformation that made B on A first.
    ParameterError
        Bad ``steps``, ``record_every``, ``hold`` or ``tol``, a target of the
        wrong shape, non-finite or of zero size, a rest shape without points,
        a start of zero size, or more states than memory allows.
    InsideOutError
        The morph turned the mesh inside out (its held volume or area went through zero): a
        :class:`~.errors.ParameterError` and a :class:`~.errors.DivergenceError` both, with
        ``step`` and ``size``.
    """
    if params is not None:
        warnings.warn(
            "morph(params=...) is ignored: the morph's path needs no weights or damping",
            DeprecationWarning,
            stacklevel=2,
        )
    m = Morph(mesh, target, steps=steps, record_every=record_every, hold=hold, tol=tol, blend_tol=blend_tol)
    while not m.done:
        x = m.step()
        if callback is not None and callback(m.k, x):
            break
    return m.result()
