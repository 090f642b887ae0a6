"""The solver's parameters and what a step and a run report."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ..errors import ParameterError

__all__ = ["SolverParams", "StepInfo", "RunResult", "PHI_KINDS", "EPS_KINDS", "MIN_GAMMA"]

#: ``phi*`` choices, in the order of their int8 codes.
PHI_KINDS = ("continuity", "rest", "user", "flat")
#: ``eps*`` choices, in the order of their int8 codes.
EPS_KINDS = ("even", "current", "rest")
#: How shape memory moves its nodes (:attr:`SolverParams.memory_step`).
MEMORY_STEPS = ("auto", "newton", "projective", "explicit")
#: ``memory_step="auto"`` takes Newton's step up to this many free shape-memory nodes and the
#: explicit force beyond. Its sparse factor, ordered by nested dissection (core.ordering), costs
#: about 3 s at 20,000 nodes and 17 s and 3 GB at 70,000-82,000 (about 45 KB a node).
NEWTON_LIMIT = 100_000
#: Newton's step is taken every NEWTON_EVERY steps, the explicit force in between: the explicit
#: steps damp the stiff modes, Newton's the slow ones (measured: the same 1e-9 floor within 100
#: steps on a scanned face and on Spot, at about half the cost of Newton at every step).
NEWTON_EVERY = 4
#: A Newton step moves no node more than this many mean edge lengths (scaled as a whole).
NEWTON_REACH = 0.1
#: ``memory_step="projective"`` keeps this much of a free shape-memory node's velocity (the
#: heavy ball that makes the global step reach the slow modes; the solver's own is 1 - gamma).
PROJECTIVE_MOMENTUM = 0.9

_PHI_CONT, _PHI_REST, _PHI_USER, _PHI_FLAT = range(4)
_EPS_EVEN, _EPS_CURRENT, _EPS_REST = range(3)

# |phi*| is kept below pi - PHI_MARGIN: L grows like 2 r / |sin phi*| near +-pi
# (an infinitely tall spike), so the bound keeps |L| <= ~40 r.
PHI_MARGIN = 0.05
# d* is kept below (1 - D_MARGIN) r: beyond the circumcircle the angle does not
# determine the height (docs/MATH.md 2) and L's denominator can vanish.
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


#: A value within this relative distance of a bound is the bound: Blender's FloatProperty keeps
#: numbers as float32 (the least Damping the panel offers, 0.01, arrives as 0.0099999998).
FLOAT32_SLACK = 2.0 * float(np.finfo(np.float32).eps)


def _snap(v: float, bound: float) -> float:
    """``bound`` itself where ``v`` is within float32 rounding of it, else ``v``."""
    if np.isfinite(v) and np.isfinite(bound) and abs(v - bound) <= FLOAT32_SLACK * max(abs(bound), 1e-30):
        return float(bound)
    return v


def _check_range(name, value, lo, hi, integer=False):
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ParameterError(f"{name} must be a number in [{lo}, {hi}]; got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number in [{lo}, {hi}]; got {value!r}") from None
    if not integer:
        v = _snap(_snap(v, lo), hi)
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
    memory_step : {"auto", "newton", "projective", "explicit"}
        How shape memory moves its nodes. ``"explicit"``: the force
        ``alpha (goal - P)`` of the stars (docs/MATH.md 7.3), whose slowest
        modes (bending of flat and open parts) barely move in thousands of
        steps. ``"newton"``: every :data:`NEWTON_EVERY` steps, that force
        multiplied by the inverse Hessian of the stars' energy at the rest
        shape, so every mode moves by ``alpha`` of its size in such a step
        and a perturbed rest shape comes back to round-off
        (:class:`~..shape_memory.NewtonMemory`). ``"projective"``: at every
        step the force multiplied by ``(I - A)^-1``, the as-rigid-as-possible
        global step (one sparse factor of the node graph, cheap at any size),
        with the free nodes keeping :data:`PROJECTIVE_MOMENTUM` of their
        velocity (its factor is a ninth of Newton's; only taken when asked
        for: it leaves open meshes at 2e-8 of an edge). ``"auto"``: Newton up to
        :data:`NEWTON_LIMIT` free shape-memory nodes, explicit beyond.

    Raises
    ------
    ParameterError
        A value outside its range, or an unknown target name.
    """

    # metadata: "range" is the closed range __post_init__ checks (one source: the add-on's settings read it too);
    # "least" a smaller value refused beyond it (an open end, or MIN_GAMMA); "choices" the accepted names
    alpha_tangent: float = field(default=0.3, metadata={"range": (0.0, 0.5)})
    alpha_normal: float = field(default=0.3, metadata={"range": (0.0, 0.5)})
    gamma: float = field(default=0.35, metadata={"range": (0.0, 1.0), "least": MIN_GAMMA})
    rigidity: int = field(default=1, metadata={"range": (1, 10)})
    continuity: str = field(default="curvature", metadata={"choices": ("curvature", "angle")})
    phi_target: str = field(default="continuity", metadata={"choices": PHI_KINDS})
    eps_target: str = field(default="even", metadata={"choices": EPS_KINDS})
    max_step: float | None = field(default=0.5, metadata={"range": (0.0, 1.0), "least": 0.001})
    height_limit: float = field(default=4.0, metadata={"range": (0.0, 100.0)})
    memory_step: str = field(default="auto", metadata={"choices": MEMORY_STEPS})

    @classmethod
    def bounds(cls, name: str) -> tuple:
        """``(lo, hi)``: the closed range :class:`SolverParams` checks ``name`` against (its field's metadata)."""
        return next(f for f in fields(cls) if f.name == name).metadata["range"]

    def __post_init__(self):
        object.__setattr__(
            self, "alpha_tangent", _check_range("alpha_tangent", self.alpha_tangent, *self.bounds("alpha_tangent"))
        )
        object.__setattr__(
            self, "alpha_normal", _check_range("alpha_normal", self.alpha_normal, *self.bounds("alpha_normal"))
        )
        object.__setattr__(self, "gamma", _snap(_check_range("gamma", self.gamma, *self.bounds("gamma")), MIN_GAMMA))
        if self.gamma < MIN_GAMMA:
            raise ParameterError(
                f"gamma (damping) must be at least {MIN_GAMMA} with the explicit scheme; got {self.gamma!r}: "
                "without damping it keeps its momentum and never settles"
            )
        object.__setattr__(
            self, "rigidity", _check_range("rigidity", self.rigidity, *self.bounds("rigidity"), integer=True)
        )
        if self.continuity not in next(f for f in fields(self) if f.name == "continuity").metadata["choices"]:
            raise ParameterError(f"unknown continuity {self.continuity!r}; choose curvature or angle")
        if self.phi_target not in PHI_KINDS:
            raise ParameterError(f"unknown phi_target {self.phi_target!r}; choose one of {', '.join(PHI_KINDS)}")
        if self.eps_target not in EPS_KINDS:
            raise ParameterError(f"unknown eps_target {self.eps_target!r}; choose one of {', '.join(EPS_KINDS)}")
        if self.memory_step not in MEMORY_STEPS:
            raise ParameterError(f"unknown memory_step {self.memory_step!r}; choose one of {', '.join(MEMORY_STEPS)}")
        if self.max_step is not None:
            v = _check_range("max_step", self.max_step, *self.bounds("max_step"))
            if v == 0.0:
                raise ParameterError("max_step must be in (0, 1] or None; got 0")
            object.__setattr__(self, "max_step", v)
        v = _check_range("height_limit", self.height_limit, *self.bounds("height_limit"))
        if v == 0.0:
            raise ParameterError("height_limit must be in (0, 100]; got 0")
        object.__setattr__(self, "height_limit", v)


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
