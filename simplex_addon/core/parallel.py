"""One worker thread beside the caller for the core's array passes.

numpy releases the GIL inside its loops, so two threads working on disjoint
blocks of arrays overlap on a second core. The worker only ever touches the
arrays it is handed (never bpy), and every result comes back in a fixed order,
so a threaded run gives exactly the serial run's numbers.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor, wait

__all__ = ["available", "submit", "split"]

_POOL = None


def available() -> bool:
    """True where a second core can take work."""
    return (os.cpu_count() or 1) >= 2


class _Done:
    """A finished result with the ``result()`` of a future."""

    def __init__(self, value):
        self._value = value

    def result(self):
        return self._value


def _pool():
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="simplex-core")
    return _POOL


def submit(fn, *args, big: bool = True):
    """``fn(*args)`` on the worker when ``big`` and a second core is there; else at once.

    Returns an object whose ``result()`` gives the value (or raises the error).
    """
    if not big or not available():
        return _Done(fn(*args))
    return _pool().submit(fn, *args)


def split(fn, items, big: bool = True) -> list:
    """``[fn(item, w) for item in items]``, the items shared between the caller and the worker.

    Each thread takes the next item not yet taken, so a thread the shared machine holds
    back takes fewer (a fixed half each left the other waiting for it). ``w`` says which
    thread runs the call (0: the caller, 1: the worker), so that ``fn`` can pick a scratch
    space of its own; ``fn(item, w)`` must give the same result whichever ``w`` runs it.
    Results come back in the order of ``items``.
    """
    items = list(items)
    if not big or len(items) < 2 or not available():
        return [fn(item, 0) for item in items]
    out = [None] * len(items)
    lock = threading.Lock()
    state = {"next": 0, "stop": False}

    def work(w):
        while True:
            with lock:
                i = state["next"]
                if i >= len(items) or state["stop"]:
                    return
                state["next"] = i + 1
            try:
                out[i] = fn(items[i], w)
            except BaseException:
                state["stop"] = True  # the other thread takes no new item
                raise

    theirs = _pool().submit(work, 1)
    try:
        work(0)
    except BaseException:
        wait([theirs])  # never leave the worker writing into the caller's arrays
        raise
    theirs.result()
    return out
