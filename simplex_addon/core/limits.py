"""Sizes checked before allocating: refuse with the figure instead of running out of memory.

A bad parameter (a bake of a million recorded steps) or a damaged record (a replayed
operation naming node id 1e9) must give one clear error, not a ``MemoryError`` half way
or a machine swapping for minutes.
"""

from __future__ import annotations

import os

from .errors import ParameterError

__all__ = ["available_bytes", "check_allocation", "format_bytes"]

#: never more than this fraction of the memory the machine has
FRACTION = 0.5


def available_bytes() -> int:
    """Memory an allocation may take: half the physical memory (8 GiB when it cannot be read)."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = 16 << 30
    return int(total * FRACTION)


def format_bytes(n: float) -> str:
    for unit, size in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{int(n)} bytes"


def check_allocation(n_bytes: float, what: str, hint: str = "") -> None:
    """Refuse an allocation larger than :func:`available_bytes`.

    Parameters
    ----------
    n_bytes : float
        The size the allocation would take.
    what : str
        What would be allocated, e.g. ``"1,000,001 states of 642 nodes"``.
    hint : str
        What to change.

    Raises
    ------
    ParameterError
        ``n_bytes`` is more than the machine can spare, e.g. "the bake would need 14.3 GiB for
        1,000,001 states of 642 nodes; this machine can spare 3.9 GiB: record fewer states".
    """
    limit = available_bytes()
    if n_bytes > limit:
        raise ParameterError(
            f"{what} would need {format_bytes(n_bytes)}; this machine can spare {format_bytes(limit)}"
            + (f": {hint}" if hint else "")
        )
