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
from .joint_checks import FoldCheck
from .joints import Joint, JointRig, hinge_candidates, joint_regions

__all__ = [
    "MeasuredRange",
    "measured_fold_range",
    "HingeProposal",
    "propose_measured_axis",
    "MEASURE_STEP",
    "MEASURE_TOLERANCE",
    "MEASURE_MAX",
    "PROPOSE_CANDIDATES",
]

MEASURE_STEP = 5.0  # degrees between the coarse samples
MEASURE_TOLERANCE = 1.0  # degrees: the bisection stops when the last clean and first folded turns are this close
MEASURE_MAX = 120.0  # degrees each way, by default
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
    t0 = time.perf_counter()
    if not (np.isfinite(step_degrees) and step_degrees > 0):
        raise ParameterError(f"step_degrees must be a positive number; got {step_degrees!r}")
    if not (np.isfinite(tolerance_degrees) and tolerance_degrees > 0):
        raise ParameterError(f"tolerance_degrees must be a positive number; got {tolerance_degrees!r}")
    ext = _extent(max_degrees)
    reg = regions if regions is not None else joint_regions(mesh, joint)
    rig = JointRig(mesh, [joint], relax=relax, regions=[reg])  # built once: every pose reuses it
    check = FoldCheck(mesh, rig.bind, rig.joints, rig.regions)  # joint_report's test, its rest side once
    samples: dict = {}
    # the most poses: every coarse sample each way, and the bisections
    n_bisect = max(0, math.ceil(math.log2(max(step_degrees / tolerance_degrees, 1.0))))
    budget = sum(math.ceil(e / step_degrees) + (n_bisect if e > 0 else 0) for e in ext) or 1
    stop = [False]

    def folds(theta: float) -> int:
        if theta in samples:
            return samples[theta]
        p = rig.pose([theta], clamp=False)
        bad = ~np.isfinite(p).all(axis=1)
        if bad.any():  # a pose that blew up counts as folded there
            n = int(bad.sum())
        else:
            n = int(check.joint_folded(p).sum())
        samples[theta] = n
        if progress is not None and progress(min(1.0, len(samples) / budget)):
            stop[0] = True
        return n

    sides = []
    for sign, extent in ((-1.0, ext[0]), (1.0, ext[1])):
        ok, bad, n_bad = 0.0, None, 0
        if extent > 0 and not stop[0]:
            k_max = math.ceil(extent / step_degrees - 1e-9)
            for k in range(1, k_max + 1):
                a = min(k * step_degrees, extent)
                n = folds(sign * math.radians(a))
                if n and bad is None:
                    bad, n_bad = a, n
                elif bad is None:
                    ok = a
                if stop[0] or (bad is not None and not scan_all):
                    break
            while bad is not None and bad - ok > tolerance_degrees + 1e-9 and not stop[0]:
                mid = 0.5 * (ok + bad)
                n = folds(sign * math.radians(mid))
                if n:
                    bad, n_bad = mid, n
                else:
                    ok = mid
        reached = bad is None and (extent == 0 or ok >= extent - 1e-9)
        sides.append((sign * math.radians(ok) + 0.0, reached, None if bad is None else sign * math.radians(bad), n_bad))
    (lo, lo_r, lo_f, lo_n), (hi, hi_r, hi_f, hi_n) = sides
    return MeasuredRange(
        low=lo,
        high=hi,
        low_reached=lo_r,
        high_reached=hi_r,
        low_fold=lo_f,
        high_fold=hi_f,
        low_folds=lo_n,
        high_folds=hi_n,
        extent=(math.radians(ext[0]), math.radians(ext[1])),
        samples=tuple(sorted(samples.items())),
        seconds=time.perf_counter() - t0,
        cancelled=stop[0],
    )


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
    one rig and up to ``limits / step + 3`` poses a side.

    ``measured`` False (the default without ``limits``): the geometric hinge, nothing posed.
    ``progress(fraction)``: as :func:`measured_fold_range` (a true return stops: the best so far).

    Returns
    -------
    HingeProposal
    """
    t0 = time.perf_counter()
    if measured is None:
        measured = limits is not None
    if measured and limits is None:
        raise ParameterError("a measured hinge proposal needs the joint's limits (low, high) in radians")
    n = max(1, int(n_candidates)) if measured else 1
    cands = hinge_candidates(mesh, moving, reference, face, bend, offset, limits, regions, n_more=n - 1)
    if not measured:
        return HingeProposal(cands[0][1], 0, ((cands[0][0], cands[0][1], None),), False, time.perf_counter() - t0)
    lo, hi = (float(x) for x in limits)
    ext = (min(180.0, max(0.0, -math.degrees(lo))), min(180.0, max(0.0, math.degrees(hi))))
    if regions is None:
        regions = joint_regions(mesh, Joint(moving, reference, face, axis_vertices=cands[0][1]))
    done, stop = [], [False]
    for k, (shift, axis) in enumerate(cands):

        def step(f, k=k):
            if progress is not None and progress(min(1.0, (k + f) / len(cands))):
                stop[0] = True
                return True
            return False

        j = Joint(moving, reference, face, axis_vertices=axis, limits=(lo, hi), tangent=tangent)
        m = measured_fold_range(
            mesh, j, regions, relax=relax, step_degrees=step_degrees, max_degrees=ext, progress=step
        )
        done.append((shift, axis, m))
        if (m.covers((lo, hi)) and not m.cancelled) or stop[0]:
            break

    def reach(m):  # the fraction of its limit each side is fold-free to, the worse side first
        f = [m.low / lo if lo < 0 else 1.0, m.high / hi if hi > 0 else 1.0]
        return (min(f), max(f))

    k = max(range(len(done)), key=lambda i: (done[i][2].covers((lo, hi)), reach(done[i][2]), -i))
    return HingeProposal(
        axis=done[k][1],
        chosen=k,
        candidates=tuple(done),
        covers=bool(done[k][2].covers((lo, hi))),
        seconds=time.perf_counter() - t0,
        cancelled=stop[0],
    )
