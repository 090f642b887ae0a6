"""Metamorphosis through shape parameters (SIMPLEX_MATH.md section 7).

A shape is the mesh structure plus ``(eps1, eps2, phi)`` at every node: ``3 n``
numbers free of position, orientation and scale. To morph A into B, A must
have B's structure (the same rotation system; a recorded transformation
replayed on A gets it there); every node then gets B's parameters as its rest
shape, and the shape-memory force carries A to B. The parameters fix the shape
but not its size, so the volume (or the area) can be held at A's along the way.

:func:`morph` runs that and records states to bake as shape keys.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import procrustes

from .errors import ParameterError, TopologyError
from .geometry import FanMeasure
from .solver import RestShape, Solver, SolverParams, capture_rest_shape

__all__ = ["HOLDS", "MorphResult", "morph", "shape_distance"]

#: What :func:`morph` keeps constant: A's enclosed volume, its area, or nothing.
HOLDS = ("volume", "area", "none")
#: Steps between restorations of the held size (and at every recorded state).
HOLD_EVERY = 10
#: Default damping of a morph: a long glide wants less than a live solve (0.35). Measured on
#: the Spot example, 3,000 steps: 0.35 leaves a shape distance of 1.8e-3, 0.1 of 3.9e-4,
#: 0.05 of 8.9e-5; 0.02 diverges there.
MORPH_GAMMA = 0.1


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
        The step's residual fell below the tolerance.
    distance : float
        :func:`shape_distance` of the last state to the target (NaN when
        the target was given as a bare :class:`RestShape`).
    """

    states: np.ndarray
    steps: int
    converged: bool
    distance: float


def shape_distance(points_a, points_b) -> float:
    """How far two node sets are from being the same shape: 0 up to a similarity.

    The Procrustes disparity (scipy): the sum of squared differences after
    both are centred, scaled to unit norm and optimally rotated, so 0 for
    shapes that differ by a translation, rotation and uniform scale, and at
    most 1.
    """
    return float(procrustes(np.asarray(points_a, dtype=np.float64), np.asarray(points_b, dtype=np.float64))[2])


def _cyclic_canonical(neighbors) -> np.ndarray:
    """Each row rotated to start at its smallest node (rows equal up to a cyclic shift match)."""
    nb = np.asarray(neighbors)
    first = np.argmin(nb, axis=1)
    idx = (first[:, None] + np.arange(3)) % 3
    return np.take_along_axis(nb, idx, axis=1)


def morph(
    mesh,
    target,
    *,
    steps: int = 2000,
    record_every: int = 50,
    hold: str = "volume",
    tol: float = 1e-6,
    params: SolverParams | None = None,
    callback=None,
) -> MorphResult:
    """Carry a simplex mesh into the shape of another with the same structure.

    Parameters
    ----------
    mesh : SimplexMesh
        A, starting from ``mesh.points`` (not modified).
    target : SimplexMesh, (n, 3) array-like, or RestShape
        B: a mesh with A's rotation system, its node positions, or its shape
        parameters.
    steps : int
        At most this many steps.
    record_every : int
        Record a state every this many steps (the last step is always recorded).
    hold : {"volume", "area", "none"}
        Rescale about the centroid (every :data:`HOLD_EVERY` steps and at
        every recorded state) so A's enclosed volume (ends capped) or area
        stays what it was; "none" lets the size drift.
    tol : float
        Stop once the step's residual (RMS displacement / mean edge) is below.
    params : SolverParams, optional
        Weights and damping; the targets are always B's shape (``rest``).
        Default: the solver's weights with damping :data:`MORPH_GAMMA`.
    callback : callable, optional
        ``callback(step, state)`` after each recorded state; return True to stop.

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
        wrong shape, or one whose shape cannot be recorded (degenerate nodes),
        or a start of zero size.
    """
    if hold not in HOLDS:
        raise ParameterError(f"hold must be one of {', '.join(HOLDS)}; got {hold!r}")
    if int(steps) < 1 or int(record_every) < 1:
        raise ParameterError(f"steps and record_every must be at least 1; got {steps} and {record_every}")
    if not tol > 0:
        raise ParameterError(f"tol must be positive; got {tol!r}")
    n = mesh.n_nodes
    target_points = None
    if isinstance(target, RestShape):
        rest = target
        if rest.phi.shape != (n,):
            raise ParameterError(f"the target shape has {len(rest.phi)} nodes; the mesh has {n}")
    else:
        if hasattr(target, "neighbors"):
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
        rest = capture_rest_shape(target_points, mesh.neighbors)
    prm = replace(params or SolverParams(gamma=MORPH_GAMMA), phi_target="rest", eps_target="rest")
    solver = Solver(mesh, prm, rest=rest)
    start = np.asarray(mesh.points, dtype=np.float64)
    solver.set_points(start)
    measure = FanMeasure(mesh, hold) if hold != "none" else None
    size0 = measure(start) if measure is not None else None
    if size0 is not None and not size0 > 0:
        raise ParameterError(f"the mesh's {hold} is {size0:.6g}: nothing to hold")
    states = [start.copy()]
    converged = False
    k = 0
    for k in range(1, int(steps) + 1):
        info = solver.step()
        converged = info.residual < tol
        record = converged or k % int(record_every) == 0 or k == int(steps)
        # the parameters leave the size free but it drifts slowly: measured and restored
        # every HOLD_EVERY steps and exactly at every recorded state
        if size0 is not None and (record or k % HOLD_EVERY == 0):
            size = measure(solver.points)
            if not size > 0:  # NaN too
                raise ParameterError(
                    f"the morph turned the mesh inside out at step {k} ({hold} {size:.6g}): the target's "
                    "shape parameters are too far from this start (folded or very irregular nodes); "
                    "relax the target first, or use smaller weights"
                )
            solver.scale((size0 / size) ** (1.0 / 3.0 if hold == "volume" else 0.5))
        if record:
            states.append(solver.points.copy())
            if callback is not None and callback(k, states[-1]):
                break
        if converged:
            break
    distance = shape_distance(states[-1], target_points) if target_points is not None else float("nan")
    return MorphResult(np.stack(states), k, bool(converged), distance)
