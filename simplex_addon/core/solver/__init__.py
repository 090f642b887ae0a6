"""Deformation of simplex meshes: the explicit Newtonian scheme (docs/MATH.md 3).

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

Layout
------
- :mod:`.params`: :class:`SolverParams`, :class:`StepInfo`, :class:`RunResult` and the constants;
- :mod:`.rest`: :class:`RestShape`, :func:`capture_rest_shape`, :func:`averaging_matrix`;
- :mod:`.kernel`: the blocked two-pass kernel of a step;
- :mod:`.solver`: :class:`Solver` and its one-shot form :func:`relax`.
"""

from __future__ import annotations

# Public names (in __all__) and, as explicit re-exports, the constants and helpers other modules
# and the tests read from ``simplex_addon.core.solver`` since it was one module.
from .kernel import SERIAL_CHUNK as SERIAL_CHUNK
from .kernel import THREAD_CHUNK as THREAD_CHUNK
from .kernel import THREAD_MIN_NODES as THREAD_MIN_NODES
from .params import D_MARGIN as D_MARGIN
from .params import DEGENERATE as DEGENERATE
from .params import EPS_KINDS, PHI_KINDS, RunResult, SolverParams, StepInfo
from .params import GROWTH_LIMIT as GROWTH_LIMIT
from .params import HEALTH_EVERY as HEALTH_EVERY
from .params import MEMORY_STEPS as MEMORY_STEPS
from .params import MIN_GAMMA as MIN_GAMMA
from .params import NEWTON_EVERY as NEWTON_EVERY
from .params import NEWTON_LIMIT as NEWTON_LIMIT
from .params import NEWTON_REACH as NEWTON_REACH
from .params import PHI_MARGIN as PHI_MARGIN
from .params import PROJECTIVE_MOMENTUM as PROJECTIVE_MOMENTUM
from .params import REF_FACTOR as REF_FACTOR
from .params import _check_range as _check_range
from .rest import RestShape, averaging_matrix, capture_rest_shape
from .solver import ExtraForce as ExtraForce
from .solver import Solver, relax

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
