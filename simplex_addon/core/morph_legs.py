"""A morph across structures baked leg by leg (core.MorphPlan.legs): one structure a leg.

The legs of a plan are morphed in turn, leg ``i + 1`` starting where leg ``i`` ended in pose
and size; the changes of structure are given the frames they show at; and every baked state
is checked for folded nodes and crossing triangles, as Blender keeps it (float32). Used by the
command line's ``morph`` and by ``Morph to Target`` alike. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InsideOutError, ParameterError
from .mesh import SimplexMesh
from .morph import Morph, shape_distance
from .shape_memory import MorphPath

__all__ = [
    "CHECK_BUDGET",
    "GRADED",
    "GradedPath",
    "LegsMorph",
    "MIN_LEG_KEYS",
    "MIN_LEG_SHARE",
    "Stopped",
    "check_bake",
    "check_text",
    "event_text",
    "leg_steps",
    "morph_events",
    "morph_legs",
]


#: Across structures, the shortest leg of a two-leg morph gets at least this fraction of the steps.
MIN_LEG_SHARE = 0.2
#: ... and at least this many recorded intervals (a key at least every steps / MIN_LEG_KEYS steps of the leg).
MIN_LEG_KEYS = 4


@dataclass
class LegsMorph:
    """A morph across structures baked leg by leg (:attr:`MorphPlan.legs`): one structure per leg.

    Attributes
    ----------
    legs : list of (SimplexMesh, MorphResult)
        Each leg's structure (its start's positions as morphed from) and its morph; leg ``i + 1``
        starts where leg ``i`` ended, in pose and size (the plan's leg start moved by the
        similarity that carried leg ``i``'s target to its last state).
    hold : str
        What was held (``"area"`` where holding the volume failed: :attr:`notes` says so).
    notes : list of str
    """

    legs: list
    hold: str
    notes: list = field(default_factory=list)

    @property
    def n_states(self) -> int:
        return sum(len(r.states) for _, r in self.legs)

    @property
    def switches(self) -> list:
        """For every leg after the first, the index (in all the legs' states in turn) of its first state."""
        counts = np.cumsum([len(r.states) for _, r in self.legs])
        return [int(c) for c in counts[:-1]]

    @property
    def steps(self) -> int:
        return sum(r.steps for _, r in self.legs)

    @property
    def size_error(self) -> float:
        return max(r.size_error for _, r in self.legs)

    @property
    def distance(self) -> float:
        return float(self.legs[-1][1].distance)

    @property
    def converged(self) -> bool:
        return all(r.converged for _, r in self.legs)

    @property
    def warnings(self) -> tuple:
        return tuple(w for _, r in self.legs for w in r.warnings)


def _similarity(src: np.ndarray, dst: np.ndarray):
    """``(s, R, t)`` with ``s R src + t`` the least-squares fit of ``dst`` (Umeyama, no reflection)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    xs, xd = src - cs, dst - cd
    u, sv, vt = np.linalg.svd(xd.T @ xs)
    d = np.ones(3)
    d[2] = np.sign(np.linalg.det(u @ vt)) or 1.0
    r = (u * d) @ vt
    s = float((sv * d).sum() / max((xs * xs).sum(), 1e-300))
    return s, r, cd - s * cs @ r.T


def leg_steps(legs, steps: int) -> list:
    """``steps`` shared between the legs by how far each one's shape travels (each at least MIN_LEG_SHARE)."""
    if len(legs) == 1:
        return [int(steps)]

    far = np.sqrt([max(shape_distance(m.points, goal), 1e-12) for m, goal in legs])
    least = max(1, int(round(MIN_LEG_SHARE * steps)))
    share = np.maximum(least, np.round(steps * far / far.sum())).astype(int)
    share[int(np.argmax(share))] += int(steps) - int(share.sum())
    return [max(1, int(k)) for k in share]


#: A leg's stars change size geometrically (:class:`GradedPath`), not linearly. Off: the plain
#: :class:`~.shape_memory.MorphPath`, whose linear blend folds where the target crowds stars (a cut's ends).
GRADED = True


class GradedPath(MorphPath):
    """:class:`~.shape_memory.MorphPath` with every star's size blended geometrically (docs/MATH.md 7.4a).

    MorphPath blends each star's offsets linearly, ``(1 - t) y_A + t q``: a star that shrinks by a
    factor ``s`` has size ``1 - t (1 - s)``, so where B crowds stars (a cut handle's ends on the copy:
    torus.off -> eight's rims 20-70 times smaller than on A, their neighbours less) every star there
    keeps about the same size until late, and then all shrink at once, by different factors side by
    side: the fit of the stars folds the rings round the cut (33 folded nodes, 57 crossing pairs half-way).
    Here a star's offsets are ``|y_A|^(1-t) |q|^t ((1 - t) y_A / |y_A| + t q / |q|)``: its shape blends
    as before, its size (the root of the sum of its squared offsets) goes as ``s^t``, so that
    neighbouring stars shrinking by different factors keep their ratio's path smooth (the same
    fraction of their ratio at every ``t``), like a surface scaled down and not a row of
    collapsing stars. The rotations, ``t = 0`` (A, to the bit) and ``t = 1`` (B's stars, to the
    bit) are MorphPath's.
    """

    def _rhs(self, t: float) -> np.ndarray:
        if t <= 0.0 or t >= 1.0 or not hasattr(self, "_q"):
            return super()._rhs(t)
        if not hasattr(self, "_sizes"):
            self._sizes = (
                np.maximum(np.sqrt((self._ya**2).sum(axis=(0, 1))), 1e-300),
                np.maximum(np.sqrt((self._q**2).sum(axis=(0, 1))), 1e-300),
            )
        a, b = self._sizes
        r = self._Rotation.from_rotvec(t * self._rotvec).as_matrix()  # (n, 3, 3)
        blend = (a ** (1.0 - t) * b**t) * ((1.0 - t) * self._ya / a + t * self._q / b)
        off = np.einsum("nab,jbn->jan", r, blend, optimize=False)  # (4, 3, n)
        idx = self.memory.stars.ravel()
        return np.stack([np.bincount(idx, weights=off[:, k, :].ravel(), minlength=self.n) for k in range(3)], axis=1)


def _leg_morph(mesh: SimplexMesh, goal, **kw) -> Morph:
    """A :class:`~.morph.Morph` of one leg, on :class:`GradedPath` (:data:`GRADED`)."""
    m = Morph(mesh, goal, **kw)
    if GRADED and not m.done:
        m._path = GradedPath(mesh.neighbors, m.state, m.target_points)  # the path Morph makes on its first step
    return m


def morph_legs(plan, *, steps: int, every: int, hold: str, should_stop=None, on_step=None) -> LegsMorph:
    """Morph a plan's legs in turn (the genus changes between them), each leg in its own structure.

    ``hold`` is held within each leg (the volume, the area, or growing into the leg target's size);
    where holding the volume (or growing into the target's) turns a leg inside out, every leg is
    morphed again holding the area, and :attr:`LegsMorph.notes` says so. ``should_stop()`` (True:
    stop) is asked between steps; ``on_step(fraction)`` is told the progress.
    """

    def run(hold):
        legs = plan.legs
        ks = leg_steps(legs, steps)
        total, done = float(sum(ks)), 0
        out, prev = [], None
        for (mesh, goal), k in zip(legs, ks):
            if prev is not None:  # where the last leg ended: its target's pose and size carried over
                s, r, t = _similarity(np.asarray(prev[0], dtype=np.float64), prev[1])
                p = s * np.asarray(mesh.points, dtype=np.float64) @ r.T + t
                mesh = SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
            # a short leg (a tunnel opening) still gets a few keys, not a jump between two
            m = _leg_morph(mesh, goal, steps=k, record_every=min(int(every), max(1, k // MIN_LEG_KEYS)), hold=hold)
            while not m.done:
                if should_stop is not None and should_stop():
                    raise _Stopped()
                m.step(2)
                if on_step is not None:
                    on_step((done + m.k) / total)
            res = m.result()
            out.append((mesh, res))
            prev = (goal, res.states[-1])
            done += k
        return out

    try:
        return LegsMorph(run(hold), hold)
    except ParameterError as exc:
        # a leg whose path passes through zero volume (a handle's leg, a folded copy): no rescaling holds it,
        # the area stays positive
        text = str(exc)
        inside_out = isinstance(exc, InsideOutError)
        if hold not in ("volume", "target") or not (inside_out or "nothing to hold" in text):
            raise
        return LegsMorph(run("area"), "area", [f"holding the volume failed ({text}); the area was held instead"])


def morph_events(plan, first: int, switches) -> list:
    """:attr:`core.MorphPlan.events` with the frame each change shows at: ``frame 0`` changes at the
    bake's first frame, ``between the legs`` ones at the first frame of the leg after the change."""
    out = []
    for ev in plan.events:
        frame = int(switches[0]) if ev.get("when") == "between the legs" and len(switches) else int(first)
        out.append(
            {
                "kind": str(ev["kind"]),
                "frame": frame,
                "step": int(ev["step"]),
                "when": str(ev.get("when", "")),
                "on_start": [[round(float(x), 4) for x in c] for c in ev.get("on_start", [])],
                "size": float(ev.get("size", 0.0)),
            }
        )
    return out


def event_text(ev: dict) -> str:
    """One change of structure in a few words: what, at which frame, where on the start (object space)."""
    where = " and ".join("(" + ", ".join(f"{x:.2f}" for x in c) + ")" for c in ev["on_start"])
    return (
        f"{ev['kind']} at frame {ev['frame']} (T step {ev['step']}, {ev['when']})"
        + (f", on the start at {where}" if where else "")
        + (f", size {ev['size']:.3g}" if ev.get("size") else "")
    )


#: Node-states (nodes times states) checked for self-intersections at most; beyond, every k-th state is.
CHECK_BUDGET = 600_000


def check_bake(legs, budget: int = CHECK_BUDGET, should_stop=None, cap: int | None = None) -> dict:
    """Is every baked state a valid surface? Folded nodes (:func:`core.fitting.fold_count`) of every state
    of every leg ``(mesh, states)``, and crossing triangle pairs (``core.intersect``, where the core has
    it) of every state, or of every k-th one beyond ``budget`` node-states; the states as baked (float32,
    as Blender and the .blend keep them). Each state's crossings are counted up to past ``cap`` (default
    :func:`core.intersect.frames_cap` of the leg's first state: ``max(1000, 10 x`` its count``)``), then
    the count is a lower bound: a crumpled state costs seconds, not the hour of its billions of pairs.

    Returns ``{"states", "folds_max", "folded_states", "intersections_max", "intersecting_states",
    "checked", "intersections_complete"}`` (``intersections_max`` None where the core has no
    self-intersection test; ``intersections_complete`` False: some state's count, and so maybe
    ``intersections_max``, is a lower bound).
    ``should_stop()`` (True: stop, raising the same stop as :func:`morph_legs`) is asked between states.
    """
    from .fitting import fold_count

    try:
        from .intersect import frame_crossings, frames_cap
    except ImportError:
        frame_crossings = frames_cap = None
    folds, crossings, total, complete = [], [], 0, True
    work = sum(m.n_nodes * len(st) for m, st in legs)
    every = max(1, int(np.ceil(work / max(budget, 1))))
    for m, states in legs:
        # as baked: Blender keeps float32 positions (a face left flat by a join can fold or not by rounding)
        baked = np.asarray(states, dtype=np.float32).astype(np.float64)
        leg_cap = cap
        if frame_crossings is not None and leg_cap is None and len(baked):
            leg_cap = frames_cap(m, baked[0])
        for i, x in enumerate(baked):
            if should_stop is not None and should_stop():
                raise _Stopped()
            folds.append(int(fold_count(m, x)))
            last = i == len(states) - 1
            if frame_crossings is not None and (total % every == 0 or last):
                c, done = frame_crossings(m, x, leg_cap)
                crossings.append(c)
                complete &= done
            total += 1
    return {
        "states": total,
        "folds_max": max(folds, default=0),
        "folded_states": sum(1 for f in folds if f),
        "intersections_max": max(crossings, default=0) if frame_crossings is not None else None,
        "intersecting_states": sum(1 for c in crossings if c),
        "checked": len(crossings),
        "intersections_complete": complete,
    }


def check_text(check: dict) -> str:
    """:func:`check_bake` in a few words for a report (a count that is a lower bound says "at least")."""
    text = (
        f"every baked state fold-free ({check['states']} states)"
        if not check["folds_max"]
        else f"{check['folded_states']} of {check['states']} baked states fold (at most {check['folds_max']} "
        "folded nodes)"
    )
    if check["intersections_max"] is None:
        return text
    if not check["intersections_max"]:
        return text + f", none crossing itself ({check['checked']} checked)"
    most = (
        f"at most {check['intersections_max']} triangle pairs"
        if check.get("intersections_complete", True)
        else f"at least {check['intersections_max']} triangle pairs in the worst: counts stopped there"
    )
    return text + f", {check['intersecting_states']} of {check['checked']} checked cross themselves ({most})"


class Stopped(Exception):
    """``should_stop()`` said stop (:func:`morph_legs`, :func:`check_bake`)."""


_Stopped = Stopped
