"""A joint's fold-free range, measured by posing it (issue 11).

:func:`~.joints.fold_free_range` *estimates* the turn past which a joint's band
must fold, from the band's geometry; on real meshes that estimate is wrong
both ways (kitten tips that fold 7-12 nodes at 120 degrees inside bounds of
129-131, fertility tips bounded at 64-73 that fold none at 120).
:func:`measured_fold_range` *measures* it instead: it poses the joint alone
with the posing code itself (:class:`~.joints.JointRig`, built once) at
increasing turns each way and counts the folded nodes with the check the tests
and ``benchmarks/bench_joints.py`` use (:func:`~.joint_checks.joint_report`'s
``n_joint_folded``, through :class:`~.joint_checks.FoldCheck`: a node folds when its
neighbour triangle turns against its region's rigid motion, nodes folded at rest left out).

Each way, the turns ``step, 2 step, ...`` up to the extent are posed until one
folds; the last clean turn and that one are then bisected to ``tolerance``.
The range reported is the largest turn each way such that every turn posed
below it folded none: where folds come and go (kitten tip 14 folds at
104-120 degrees, none at 122, again at 124), the *first* fold is what
counts. A fold that comes and goes between two coarse samples can be missed;
``step_degrees`` sets that risk against the cost (one pose and one check a
sample, about 0.1 s at 20k nodes).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError
from .joint_checks import FoldCheck, neighbour_normals
from .joints import Joint, JointRig, hinge_candidates, joint_regions

__all__ = [
    "MeasuredRange",
    "measured_fold_range",
    "FoldRangeMeasurement",
    "HingeProposal",
    "propose_measured_axis",
    "HingeSearch",
    "MEASURE_STEP",
    "MEASURE_TOLERANCE",
    "MEASURE_MAX",
    "PROPOSE_CANDIDATES",
]

MEASURE_STEP = 5.0  # degrees between the coarse samples
MEASURE_TOLERANCE = 1.0  # degrees: the bisection stops when the last clean and first folded turns are this close
MEASURE_MAX = 120.0  # degrees each way, by default
MEASURE_SAFETY = 1.0  # the check between samples: how much steeper than seen a fold value may change
PROPOSE_CANDIDATES = 17  # hinges propose_measured_axis measures at most: the geometric one and the 0-1.5 radius grid


@dataclass(frozen=True)
class MeasuredRange:
    """What :func:`measured_fold_range` found (angles in radians).

    Attributes
    ----------
    low, high : float
        The furthest turns each way (``low <= 0 <= high``) posed with no folded node, every
        turn posed between them folding none either.
    low_reached, high_reached : bool
        That side was posed up to its extent with no fold (then ``low`` / ``high`` is the extent).
    low_fold, high_fold : float or None
        The first turn found folded that way (within ``tolerance`` beyond ``low`` / ``high``).
    low_folds, high_folds : int
        Nodes folded there (0 where none was found).
    extent : (float, float)
        How far each way was measured (magnitudes).
    samples : tuple of (float, int)
        Every turn posed and its folded nodes, by turn.
    seconds : float
        Wall time of the measurement (the rig's construction included).
    cancelled : bool
        ``progress`` asked to stop: the sides not finished are not ``reached`` and their
        ``low`` / ``high`` is the furthest clean turn posed so far.
    between : int
        Poses the check between the coarse samples added (``measured_fold_range``'s ``between``).
    """

    low: float
    high: float
    low_reached: bool
    high_reached: bool
    low_fold: float | None
    high_fold: float | None
    low_folds: int
    high_folds: int
    extent: tuple
    samples: tuple
    seconds: float
    cancelled: bool = False
    between: int = 0

    @property
    def complete(self) -> bool:
        """Both sides measured: reached their extent or found their first fold."""
        return not self.cancelled

    def covers(self, limits, slack: float = 1e-9) -> bool:
        """True when the measured fold-free range holds the limits ``(low, high)`` (radians)."""
        lo, hi = (float(x) for x in limits)
        return self.low <= lo + slack and hi <= self.high + slack

    def describe(self, limits=None) -> str:
        """The range in words, e.g. ``"folds from 112° (13 nodes); fold-free -10° to 111°"``."""
        parts = []
        for fold, n in ((self.high_fold, self.high_folds), (self.low_fold, self.low_folds)):
            if fold is not None:
                parts.append(f"folds from {math.degrees(fold):.0f}° ({n} node{'s' if n != 1 else ''})")
        lo, hi = math.degrees(self.low), math.degrees(self.high)
        text = "; ".join(parts)
        if text:
            text += f"; fold-free {lo:.0f}° to {hi:.0f}°"
        else:
            text = f"no fold from {lo:.0f}° to {hi:.0f}°"
        if limits is not None:
            text += f" (limits {math.degrees(limits[0]):.0f}° to {math.degrees(limits[1]):.0f}°)"
        if self.cancelled:
            text += " (measurement stopped before the end)"
        return text


def _extent(max_degrees) -> tuple:
    m = np.atleast_1d(np.asarray(max_degrees, dtype=np.float64)).ravel()
    if m.size == 1:
        m = np.repeat(m, 2)
    if m.size != 2 or not np.isfinite(m).all() or (m < 0).any() or (m > 180).any():
        raise ParameterError(
            f"max_degrees must be one or two magnitudes from 0 to 180 (the low and high sides); got {max_degrees!r}"
        )
    return float(m[0]), float(m[1])


def _fold_values(check, p1) -> np.ndarray:
    """(n,) the smaller of :class:`~.joint_checks.FoldCheck`'s two dot products at every node: its
    neighbour triangle's normal against its region's motion of the rest normal, and against its
    neighbours' normals (``+inf`` at the nodes folded at rest). A node folds where this is negative:
    ``_fold_values(check, p) < 0`` is ``check.joint_folded(p)``; how far above 0 it is says how near
    the node is to folding."""
    p1 = np.asarray(p1, dtype=np.float64)
    nb, seg, n0 = check.nb, check.seg, check.n0
    n1 = neighbour_normals(p1, nb)
    rot, joint_motions = check.motions(p1)
    expected = np.zeros_like(n0)
    for s, r in rot.items():
        sel = seg == s
        expected[sel] = n0[sel] @ r.T
    for sel, (_, _, half) in zip(check.sels, joint_motions):
        expected[sel] = n0[sel] @ half.T
    flip = np.where(check.mask, np.einsum("ij,ij->i", n1, expected), np.inf)
    d = np.minimum(flip, np.einsum("ij,ij->i", n1, n1[nb].mean(axis=1)))
    d[check.rest_folded] = np.inf
    return d


class FoldRangeMeasurement:
    """:func:`measured_fold_range` one pose at a time, for a caller that must stay responsive (a
    modal operator measures a pose per timer event and stops on Esc).

    ``step()`` does the next piece (the rig's construction, then one pose and its check) and returns
    True when the measurement is complete; ``fraction`` is how far it got (0-1), ``posed`` whether the
    last step posed; ``cancel()`` stops it, and ``result()`` gives the :class:`MeasuredRange` so far
    (``cancelled`` when it was stopped before the end). The parameters are
    :func:`measured_fold_range`'s.
    """

    def __init__(
        self,
        mesh,
        joint,
        regions=None,
        *,
        relax: str = "smooth",
        step_degrees: float = MEASURE_STEP,
        tolerance_degrees: float = MEASURE_TOLERANCE,
        max_degrees=MEASURE_MAX,
        scan_all: bool = False,
        between: bool = True,
    ):
        if not (np.isfinite(step_degrees) and step_degrees > 0):
            raise ParameterError(f"step_degrees must be a positive number; got {step_degrees!r}")
        if not (np.isfinite(tolerance_degrees) and tolerance_degrees > 0):
            raise ParameterError(f"tolerance_degrees must be a positive number; got {tolerance_degrees!r}")
        self.ext = _extent(max_degrees)
        self.mesh, self.joint, self.regions, self.relax = mesh, joint, regions, relax
        self.step_degrees, self.tolerance = float(step_degrees), float(tolerance_degrees)
        self.scan_all, self.between = bool(scan_all), bool(between)
        self.samples: dict = {}  # turn (radians) -> folded nodes
        self.n_between = 0  # poses the check between the coarse samples added
        # per side: [ok (degrees), first fold found (degrees) or None, its folded nodes, finished]
        self._sides = [[0.0, None, 0, e == 0] for e in self.ext]
        n_bisect = max(0, math.ceil(math.log2(max(self.step_degrees / self.tolerance, 1.0))))
        self._budget = sum(math.ceil(e / self.step_degrees) + (n_bisect if e > 0 else 0) for e in self.ext) or 1
        self.done, self.cancelled, self.posed = False, False, False
        self._seconds = 0.0
        self._gen = self._run()

    @property
    def fraction(self) -> float:
        return 1.0 if self.done else min(0.99, len(self.samples) / self._budget)

    def step(self) -> bool:
        """The next piece of the measurement; True when it is complete (or was cancelled)."""
        if self.done or self.cancelled:
            return True
        t = time.perf_counter()
        n = len(self.samples)
        try:
            next(self._gen)
        except StopIteration:
            self.done = True
        self.posed = len(self.samples) > n
        self._seconds += time.perf_counter() - t
        return self.done

    def cancel(self) -> None:
        """Stop here: :meth:`result` is the range measured so far (``cancelled`` unless it was complete)."""
        if not self.done:
            self.cancelled = True

    def run(self) -> MeasuredRange:
        """Every step at once (what :func:`measured_fold_range` does without ``progress``)."""
        while not self.step():
            pass
        return self.result()

    def _pose(self, theta: float):
        """Folded nodes at ``theta`` and the watched nodes' fold values (the caller yields after it)."""
        if theta in self._values:
            return self.samples[theta], self._values[theta]
        p = self._rig.pose([theta], clamp=False)
        bad = ~np.isfinite(p).all(axis=1)
        if bad.any():  # a pose that blew up counts as folded there
            n, d = int(bad.sum()), np.full(len(self._watch), -np.inf)
        else:
            full = _fold_values(self._check, p)
            n, d = int((full < 0).sum()), full[self._watch]
        self.samples[theta] = n
        self._values[theta] = d
        return n, d

    def _window(self, sign: float, a: float, da, b: float, db, coarse: bool = True):
        """A fold between two clean turns ``a < b`` (degrees) that the samples missed, looked for where
        a node's fold value could reach 0 between them: each watched node's value is taken to change
        by at most MEASURE_SAFETY times the steepest change seen at that node so far (this interval
        included), a degree, so it cannot reach 0 in between where ``da + db > slope * (b - a)``.
        Elsewhere the midpoint is posed, and each half checked in turn, down to ``tolerance``. Returns
        (last clean turn, first folded turn, folded nodes) or None (a generator: it yields after each
        pose)."""
        h = b - a
        ok = np.isfinite(da) & np.isfinite(db)  # (+inf: folded at rest; -inf: a pose that blew up)
        if coarse:  # the slopes come from the coarse samples (a jump seen over a short interval is no slope)
            change = np.zeros_like(self._slope)
            np.subtract(db, da, out=change, where=ok)  # only where both are finite (inf - inf warned)
            np.maximum(self._slope, np.abs(change) / h, out=self._slope)
        if h <= 2.0 * self.tolerance + 1e-9 or not ok.any():
            return None
        if not ((da[ok] + db[ok]) <= MEASURE_SAFETY * self._slope[ok] * h).any():
            return None
        m = 0.5 * (a + b)
        n, dm = self._pose(sign * math.radians(m))
        self.n_between += 1
        yield
        if n:
            return a, m, n
        hit = yield from self._window(sign, a, da, m, dm, False)
        if hit is None:
            hit = yield from self._window(sign, m, dm, b, db, False)
        return hit

    def _run(self):
        mesh, joint = self.mesh, self.joint
        reg = self.regions if self.regions is not None else joint_regions(mesh, joint)
        self._rig = JointRig(mesh, [joint], relax=self.relax, regions=[reg])  # built once: every pose reuses it
        self._check = FoldCheck(mesh, self._rig.bind, self._rig.joints, self._rig.regions)
        nb = np.asarray(mesh.neighbors)
        watch = reg.band.copy()
        for _ in range(2):  # the band and two rings round it: the nodes whose fold values a pose changes
            watch[nb[watch].ravel()] = True
        self._watch = np.flatnonzero(watch)
        self._values: dict = {}
        self._slope = np.zeros(len(self._watch))  # the steepest change of each watched node's fold value seen, a degree
        rest = _fold_values(self._check, self._rig.bind)[self._watch]
        yield  # the rig built: the poses follow
        step, tol = self.step_degrees, self.tolerance
        for side, (sign, extent) in enumerate(((-1.0, self.ext[0]), (1.0, self.ext[1]))):
            st = self._sides[side]
            if extent > 0:
                prev, d_prev = 0.0, rest
                for k in range(1, math.ceil(extent / step - 1e-9) + 1):
                    a = min(k * step, extent)
                    n, d = self._pose(sign * math.radians(a))
                    window = not n and st[1] is None and self.between  # clean: was a fold stepped over?
                    if n and st[1] is None:
                        st[1], st[2] = a, n
                    elif st[1] is None and not window:
                        st[0] = a
                    yield
                    if window:  # ``a`` counts as clean once the turns before it are checked
                        hit = yield from self._window(sign, prev, d_prev, a, d)
                        if hit is not None:
                            st[0], st[1], st[2] = hit
                        else:
                            st[0] = a
                    if st[1] is not None and not self.scan_all:
                        break
                    prev, d_prev = a, d
                while st[1] is not None and st[1] - st[0] > tol + 1e-9:
                    mid = 0.5 * (st[0] + st[1])
                    n, _ = self._pose(sign * math.radians(mid))
                    if n:
                        st[1], st[2] = mid, n
                    else:
                        st[0] = mid
                    yield
            st[3] = True

    def result(self) -> MeasuredRange:
        out = []
        for (sign, extent), (ok, bad, n_bad, finished) in zip(((-1.0, self.ext[0]), (1.0, self.ext[1])), self._sides):
            reached = finished and bad is None and (extent == 0 or ok >= extent - 1e-9)
            out.append(
                (sign * math.radians(ok) + 0.0, reached, None if bad is None else sign * math.radians(bad), n_bad)
            )
        (lo, lo_r, lo_f, lo_n), (hi, hi_r, hi_f, hi_n) = out
        return MeasuredRange(
            low=lo,
            high=hi,
            low_reached=lo_r,
            high_reached=hi_r,
            low_fold=lo_f,
            high_fold=hi_f,
            low_folds=lo_n,
            high_folds=hi_n,
            extent=(math.radians(self.ext[0]), math.radians(self.ext[1])),
            samples=tuple(sorted(self.samples.items())),
            seconds=self._seconds,
            cancelled=self.cancelled,
            between=self.n_between,
        )


def measured_fold_range(
    mesh,
    joint,
    regions=None,
    *,
    relax: str = "smooth",
    step_degrees: float = MEASURE_STEP,
    tolerance_degrees: float = MEASURE_TOLERANCE,
    max_degrees=MEASURE_MAX,
    scan_all: bool = False,
    between: bool = True,
    progress=None,
) -> MeasuredRange:
    """The turns each way up to which ``joint``, posed alone, folds no node (measured).

    Parameters
    ----------
    mesh : SimplexMesh
        At its bind pose.
    joint : Joint
    regions : JointRegions, optional
        Its :func:`~.joints.joint_regions`, if already computed.
    relax : str
        The rig's band relaxation (the one the joint is posed with; default the default).
    step_degrees : float
        Between the coarse samples (> 0).
    tolerance_degrees : float
        The bisection's last step (> 0).
    max_degrees : float or (float, float)
        How far to measure: one magnitude for both ways, or (low side, high side), each 0 to
        180 (0: that side is not measured, and counts as reached).
    scan_all : bool
        Pose every coarse sample up to the extent even past the first fold (the samples then
        show whether folds come and go); the range is the same.
    between : bool
        Look for a fold between two clean coarse samples where the nodes' fold values could reach
        0 between them (see :class:`FoldRangeMeasurement`; ``MeasuredRange.between`` counts the
        poses it added). False: the coarse samples alone, which miss a fold that comes and goes
        within a step.
    progress : callable, optional
        ``progress(fraction)`` after each pose (a fraction of the most poses the measurement
        can take); a true return stops it (``cancelled``).

    Returns
    -------
    MeasuredRange

    Raises
    ------
    ParameterError
        A step, tolerance or extent out of range; see also :class:`~.joints.JointRig`.
    ContourError
        See :func:`~.joints.joint_regions`.
    """
    m = FoldRangeMeasurement(
        mesh,
        joint,
        regions,
        relax=relax,
        step_degrees=step_degrees,
        tolerance_degrees=tolerance_degrees,
        max_degrees=max_degrees,
        scan_all=scan_all,
        between=between,
    )
    while not m.step():
        if m.posed and progress is not None and progress(m.fraction):
            m.cancel()
            break
    return m.result()


@dataclass(frozen=True)
class HingeProposal:
    """What :func:`propose_measured_axis` chose, and why.

    Attributes
    ----------
    axis : (int, int)
        The axis vertices chosen.
    chosen : int
        Its index in ``candidates`` (0: the geometric hinge).
    candidates : tuple of (float, (int, int), MeasuredRange or None)
        Each hinge tried, in order: its shift towards the bend (a fraction of the moving contour's
        radius), its axis vertices, its measured range (None: not measured, ``measured=False``).
    covers : bool
        The chosen hinge's measured range holds the limits (False: none did; the widest is chosen).
    seconds : float
    cancelled : bool
        ``progress`` asked to stop; the best measured so far is chosen.
    """

    axis: tuple
    chosen: int
    candidates: tuple
    covers: bool
    seconds: float
    cancelled: bool = False

    def describe(self) -> str:
        """E.g. "hinge moved 0.2 of the radius further towards the bend: fold-free -10° to 120° (the
        geometric hinge: to 112°, 15 nodes at 117°)"."""

        def rng(m):
            if m is None:
                return "not measured"
            lo, hi = math.degrees(m.low), math.degrees(m.high)
            t = f"fold-free {lo:.0f}° to {hi:.0f}°"
            for fold, n in ((m.high_fold, m.high_folds), (m.low_fold, m.low_folds)):
                if fold is not None:
                    t += f", {n} node{'s' if n != 1 else ''} at {math.degrees(fold):.0f}°"
            return t

        s0, _, m0 = self.candidates[0]
        s, _, m = self.candidates[self.chosen]
        if self.chosen == 0:
            head = f"the geometric hinge ({s0:.2f} of the radius towards the bend): {rng(m0)}"
        else:
            head = (
                f"hinge {s:.2f} of the radius towards the bend (the geometric one {s0:.2f}): {rng(m)} "
                f"(the geometric hinge: {rng(m0)})"
            )
        others = [
            f"{sh:.2f}: to {math.degrees(mm.high):.0f}°"
            for k, (sh, _, mm) in enumerate(self.candidates)
            if k not in (0, self.chosen)
        ]
        if others:
            head += f"; {len(others)} more tried (" + ", ".join(others) + ")"
        if not self.covers and m is not None:
            head += "; no hinge tried is fold-free over the limits"
        if self.cancelled:
            head += " (stopped before the end)"
        return head


def _reach(m, lo: float, hi: float) -> tuple:
    """The fraction of its limit each side is fold-free to, the worse side first."""
    f = [m.low / lo if lo < 0 else 1.0, m.high / hi if hi > 0 else 1.0]
    return (min(f), max(f))


class _SteppedSearch:
    """A search run a piece at a time: ``self._gen`` yields after each piece (a pose, a rig, the regions)."""

    def step(self) -> bool:
        """The next piece of the search; True when it is complete (or was cancelled)."""
        if self.finished or self.cancelled:
            return True
        self.posed = False
        try:
            next(self._gen)
        except StopIteration:
            self.finished = True
            self._seconds = time.perf_counter() - self._t0
        return self.finished


class HingeSearch(_SteppedSearch):
    """:func:`propose_measured_axis` one pose at a time, for a caller that must stay responsive
    (Joint from Selection's modal operator steps it on timer events and stops on Esc).

    ``step()`` does the next piece (the candidates, then each candidate's rig and poses, a
    :class:`FoldRangeMeasurement` each) and returns True when the search is complete;
    ``fraction`` says how far it got (0-1), ``posed`` whether the last step posed; ``cancel()``
    stops it and ``result()`` gives the :class:`HingeProposal` so far: the best hinge measured,
    the measurement stopped half-way included (``cancelled``), or the geometric hinge unmeasured
    where nothing was posed yet. Stepped to the end it is :func:`propose_measured_axis`'s answer,
    to the bit (that function runs it). The parameters are :func:`propose_measured_axis`'s.
    """

    def __init__(
        self,
        mesh,
        moving,
        reference,
        face=None,
        bend=None,
        offset: float = 0.0,
        limits=None,
        regions=None,
        *,
        measured: bool | None = None,
        n_candidates: int = PROPOSE_CANDIDATES,
        relax: str = "smooth",
        step_degrees: float = MEASURE_STEP,
        tangent: bool = False,
    ):
        if measured is None:
            measured = limits is not None
        if measured and limits is None:
            raise ParameterError("a measured hinge proposal needs the joint's limits (low, high) in radians")
        if measured and not (np.isfinite(step_degrees) and step_degrees > 0):
            raise ParameterError(f"step_degrees must be a positive number; got {step_degrees!r}")
        self._args = (mesh, moving, reference, face, bend, offset, limits, regions)
        self.measured, self.relax, self.step_degrees, self.tangent = bool(measured), relax, step_degrees, tangent
        self.n = max(1, int(n_candidates)) if measured else 1
        self.limits = None if limits is None else tuple(float(x) for x in limits)
        self.candidates: list | None = None  # hinge_candidates' (shift, axis) pairs, once computed
        self.regions = regions  # the plain band's regions every candidate is measured with
        self.done: list = []  # (shift, axis, MeasuredRange) of each candidate measured
        self.current = None  # (k, shift, axis, FoldRangeMeasurement) being measured
        self.finished, self.cancelled, self.posed = False, False, False
        self._t0 = time.perf_counter()
        self._seconds = None
        self._gen = self._run()

    @property
    def fraction(self) -> float:
        if self.finished:
            return 1.0
        if not self.candidates:
            return 0.0
        k = len(self.done) + (self.current[3].fraction if self.current is not None else 0.0)
        return min(1.0, k / len(self.candidates))

    def cancel(self) -> None:
        """Stop here (the measurement under way is stopped too and counts as measured so far)."""
        if self.finished or self.cancelled:
            return
        self.cancelled = True
        if self.current is not None:
            _, shift, axis, m = self.current
            m.cancel()
            self.done.append((shift, axis, m.result()))
            self.current = None
        self._seconds = time.perf_counter() - self._t0

    def run(self) -> HingeProposal:
        """Every step at once."""
        while not self.step():
            pass
        return self.result()

    def _run(self):
        mesh, moving, reference, face, bend, offset, limits, regions = self._args
        if self.measured and self.regions is None and limits is not None:
            # the plain band's regions (they do not depend on the hinge), once: hinge_candidates'
            # estimate and every candidate's measurement use them (a step of its own)
            m = np.asarray(getattr(moving, "nodes", moving)).ravel()
            hinge = (int(m[0]), int(m[len(m) // 2]))  # any two nodes: hinge_candidates' own choice
            self.regions = joint_regions(mesh, Joint(moving, reference, face, axis_vertices=hinge))
            yield
        self.candidates = cands = hinge_candidates(
            mesh, moving, reference, face, bend, offset, limits, self.regions, n_more=self.n - 1
        )
        if not self.measured:
            return
        lo, hi = self.limits
        ext = (min(180.0, max(0.0, -math.degrees(lo))), min(180.0, max(0.0, math.degrees(hi))))
        yield
        for k, (shift, axis) in enumerate(cands):
            j = Joint(moving, reference, face, axis_vertices=axis, limits=(lo, hi), tangent=self.tangent)
            m = FoldRangeMeasurement(
                mesh, j, self.regions, relax=self.relax, step_degrees=self.step_degrees, max_degrees=ext
            )
            self.current = (k, shift, axis, m)
            while not m.step():
                self.posed = m.posed
                yield
            self.current = None
            r = m.result()
            self.done.append((shift, axis, r))
            if r.covers((lo, hi)) and not r.cancelled:
                break

    def result(self) -> HingeProposal:
        """The hinge chosen so far: the first measured fold-free over the limits, else the one fold-free
        furthest on the limits' worse side (the earlier on ties); unmeasured, the geometric hinge."""
        seconds = self._seconds if self._seconds is not None else time.perf_counter() - self._t0
        if self.candidates is None:  # stopped before the candidates were computed: the geometric one
            mesh, moving, reference, face, bend, offset, limits, regions = self._args
            self.candidates = hinge_candidates(mesh, moving, reference, face, bend, offset, limits, regions, n_more=0)
        done = self.done
        if not done:
            s0, a0 = self.candidates[0]
            return HingeProposal(a0, 0, ((s0, a0, None),), False, seconds, self.cancelled)
        lo, hi = self.limits
        k = max(range(len(done)), key=lambda i: (done[i][2].covers((lo, hi)), _reach(done[i][2], lo, hi), -i))
        return HingeProposal(
            axis=done[k][1],
            chosen=k,
            candidates=tuple(done),
            covers=bool(done[k][2].covers((lo, hi))),
            seconds=seconds,
            cancelled=self.cancelled,
        )


def propose_measured_axis(
    mesh,
    moving,
    reference,
    face=None,
    bend=None,
    offset: float = 0.0,
    limits=None,
    regions=None,
    *,
    measured: bool | None = None,
    n_candidates: int = PROPOSE_CANDIDATES,
    relax: str = "smooth",
    step_degrees: float = MEASURE_STEP,
    tangent: bool = False,
    progress=None,
) -> HingeProposal:
    """Joint from Selection's hinge: the first candidate whose *measured* fold-free range holds the limits.

    The candidates are :func:`~.joints.hinge_candidates`' (the geometric hinge
    :func:`~.joints.propose_axis_vertices` gives, then hinges moved further along the bend). Each
    is posed alone (:func:`measured_fold_range`, up to the limits only) until one is fold-free
    over ``limits``; that one is chosen, else the one fold-free furthest on the limits' worse side
    (the smaller fraction of its limit reached). At most ``n_candidates`` are measured; each costs
    one rig and up to ``limits / step + 3`` poses a side. :class:`HingeSearch` is the same search a
    pose at a time (this function runs it).

    ``measured`` False (the default without ``limits``): the geometric hinge, nothing posed.
    ``progress(fraction)``: after each pose; a true return stops the search (the best so far).

    Returns
    -------
    HingeProposal
    """
    search = HingeSearch(
        mesh,
        moving,
        reference,
        face,
        bend,
        offset,
        limits,
        regions,
        measured=measured,
        n_candidates=n_candidates,
        relax=relax,
        step_degrees=step_degrees,
        tangent=tangent,
    )
    while not search.step():
        if search.posed and progress is not None and progress(search.fraction):
            search.cancel()
            break
    return search.result()
