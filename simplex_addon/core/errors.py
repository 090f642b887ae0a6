"""Exceptions raised by the core.

Every message says what is wrong, how many times and where (the first
offending element), e.g. ``"mesh is not manifold: 3 edges shared by more than
two triangles (first: vertices 12-40)"``. Operators turn these into
``self.report({'ERROR'}, str(exc))``.
"""

from __future__ import annotations

import numpy as np


class SimplexError(Exception):
    """Base class of every error the core raises on purpose."""

    def __str__(self) -> str:  # plain text, never repr() (users see it)
        return " ".join(str(a) for a in self.args) if self.args else ""


class MeshInputError(SimplexError, ValueError):
    """The input geometry cannot be converted as it is."""


class TopologyError(SimplexError):
    """A simplex mesh breaks an invariant, or an edit would break one."""


class ParameterError(SimplexError, ValueError):
    """A parameter is outside its documented range."""


class DivergenceError(SimplexError):
    """A solve, fit or morph blew up: grew past twice its size, turned inside out, or went non-finite.

    The message names the step, what was seen and the setting to change.
    """


def first_where(mask, limit: int = 1):
    """Indices of the first ``limit`` True entries of a boolean mask."""
    idx = np.flatnonzero(mask)
    return idx[:limit]


class InsideOutError(DivergenceError, ParameterError):
    """A morph or solve turned the mesh inside out: its held volume (or area) went through zero.

    A :class:`DivergenceError` and, as :func:`~.morph.morph` raised before it had a type of its
    own, a :class:`ParameterError`: handlers of either still catch it. ``step`` is the step it
    happened at, ``size`` the volume or area seen there (None where unknown).
    """

    def __init__(self, message: str, *, step: int | None = None, size: float | None = None):
        super().__init__(message)
        self.step = step
        self.size = size


class PlanError(TopologyError):
    """:func:`~.metamorphosis.plan_morph` found no T(A -> B) at one of its steps.

    The message names the pair (A's and B's node or triangle counts, genus and ends) and the
    step (``"closing the mesh's ends"``, ``"cutting the mesh's handles"``, ``"fitting the copy
    and joining the target's tunnels"`` ...), then the cause. ``pair`` and ``step`` hold them;
    the error it wraps is ``__cause__``.
    """

    def __init__(self, message: str, *, pair: str = "", step: str = ""):
        super().__init__(message)
        self.pair = pair
        self.step = step
