"""A joint's band proposed with its hinge, by posing (issue 11).

:func:`~.joint_range.propose_measured_axis` moves the hinge along the bend
until a joint poses fold-free over its limits. On some limbs no hinge does:
bunny's ear (tip 308: to 112.5 degrees), spot's hind legs (7619 / 1770: to
104 / 81), fertility tip 739 (66-75 for every hinge), lion tip 8794 (99). There
the folds lie in the band's reference half, the root of the limb, within a
third of the limb's radius of the crease (``benchmarks/bench_joints.py
--only band``): the band between the two contours, where a limb meets its body
and widens (the reference contours are twice as long as the moving ones),
cannot take the angle. Letting the band reach past the reference contour into
the body (:attr:`~.joints.Joint.widen`, a fraction of the band's length)
gives the root a share of the bend; reaching further past the crease too does
not (it folds sooner).

:func:`propose_measured_joint` runs the hinge search first (the paper's
band, ``widen`` 0: nothing changes where a hinge clears the limits) and only
where none does widens the band by :data:`WIDEN_STEPS`, measuring for each the
:data:`WIDEN_HINGES` hinges that reached furthest with the plain band, and
keeps the first fold-free over the limits whose rim is smooth there too (its
largest :func:`~.joints.rim_dent` at the limits within the rim's largest rest
bend; a fold-free joint whose rim is not sends the search to the next
widening, and of the fold-free ones the least dented is kept), else the
widest, the smaller widening on ties.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from .contours import ContourError
from .errors import ParameterError
from .joint_range import FoldRangeMeasurement, HingeProposal, HingeSearch, MeasuredRange, _reach, _SteppedSearch
from .joints import Joint, JointRig, joint_regions, rim_dent

__all__ = ["BandProposal", "BandSearch", "propose_measured_joint", "WIDEN_STEPS", "WIDEN_HINGES"]

WIDEN_STEPS = (0.5, 1.0, 1.5)  # the band's widenings tried past the reference contour (fractions of its length)
WIDEN_HINGES = 3  # hinges measured with each widened band: those the plain band took furthest


@dataclass(frozen=True)
class BandProposal:
    """What :func:`propose_measured_joint` chose: a hinge and how far the band reaches past the reference contour.

    Attributes
    ----------
    axis : (int, int)
        The axis vertices chosen.
    widen : float
        The band's widening chosen (0: the paper's band; see :attr:`~.joints.Joint.widen`).
    measured : MeasuredRange or None
        The chosen joint's measured fold-free range (``cancelled`` if it was stopped half-way; None:
        the search was stopped before anything was posed, ``axis`` is the geometric hinge).
    hinge : HingeProposal
        The hinge search with the plain band (its candidates, ranges and seconds).
    widened : tuple of (float, float, (int, int), MeasuredRange)
        Each widened joint measured, in order: widening, hinge shift, axis vertices, range.
    covers : bool
        The chosen joint's range holds the limits.
    seconds : float
    cancelled : bool
    """

    axis: tuple
    widen: float
    measured: MeasuredRange
    hinge: HingeProposal
    widened: tuple
    covers: bool
    seconds: float
    cancelled: bool = False

    def describe(self) -> str:
        """The hinge search's words, and the band's widening where one was tried."""
        text = self.hinge.describe()
        if not self.widened:
            if self.cancelled and not self.hinge.cancelled:
                text += " (stopped before the band was widened)"
            return text
        m = self.measured
        if self.widen > 0:
            text += (
                f"; the band widened past the reference contour by {self.widen:g} of its length: "
                f"fold-free {math.degrees(m.low):.0f}° to {math.degrees(m.high):.0f}°"
            )
        else:
            text += "; widening the band past the reference contour did not help"
        text += f" ({len(self.widened)} widened joint{'s' if len(self.widened) != 1 else ''} measured)"
        if self.widen > 0 and not self.covers:
            text += "; no joint tried is fold-free over the limits"
        if self.cancelled:
            text += " (stopped before the end)"
        return text


class BandSearch(_SteppedSearch):
    """:func:`propose_measured_joint` one pose at a time, for a caller that must stay responsive
    (Joint from Selection's modal operator steps it on timer events and stops on Esc).

    ``step()`` does the next piece (a step of the hinge search, :class:`~.joint_range.HingeSearch`,
    then a widened band's regions, then one pose of a widened joint) and returns True when the
    search is complete; ``fraction`` says how far it got (the hinge search the first half, the
    widenings the second, as ``progress`` in :func:`propose_measured_joint`), ``posed`` whether
    the last step posed; ``cancel()`` stops it and ``result()`` gives the :class:`BandProposal`
    so far: the best hinge or widened band measured (the measurement stopped half-way included),
    the geometric hinge unmeasured where nothing was posed yet (``measured`` None). Stepped to
    the end it is :func:`propose_measured_joint`'s answer, to the bit (that function runs it).
    The parameters are :func:`propose_measured_joint`'s.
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
        n_candidates: int | None = None,
        relax: str = "smooth",
        step_degrees: float | None = None,
        tangent: bool = False,
        widen_steps=WIDEN_STEPS,
        n_widen_hinges: int = WIDEN_HINGES,
    ):
        self._t0 = time.perf_counter()
        if limits is None:
            raise ParameterError("a measured band proposal needs the joint's limits (low, high) in radians")
        steps = [float(w) for w in widen_steps]
        if any(not (math.isfinite(w) and w > 0) for w in steps):
            raise ParameterError(f"widen_steps must be positive numbers; got {widen_steps!r}")
        self.limits = tuple(float(x) for x in limits)
        self.steps, self.n_widen_hinges = steps, int(n_widen_hinges)
        self._contours = (mesh, moving, reference, face)
        self.relax, self.step_degrees, self.tangent = relax, step_degrees, tangent
        kw = {"relax": relax, "tangent": tangent}
        if n_candidates is not None:
            kw["n_candidates"] = n_candidates
        if step_degrees is not None:
            kw["step_degrees"] = step_degrees
        self.hinge = HingeSearch(mesh, moving, reference, face, bend, offset, limits, regions, measured=True, **kw)
        self.widened: list = []  # (widen, shift, axis, MeasuredRange) of each widened joint measured
        self.rim_excess: dict = {}  # index into widened -> its rim dent past the rim's rest bend at the limits (deg)
        self.current = None  # (widen, shift, axis, FoldRangeMeasurement) being measured
        self.finished, self.cancelled, self.posed = False, False, False
        self._hp = None  # the hinge search's HingeProposal once it is complete
        self._index, self._total = 0, 1
        self._seconds = None
        self._gen = self._run()

    @property
    def fraction(self) -> float:
        if self.finished:
            return 1.0
        if self._hp is None:
            return 0.5 * self.hinge.fraction
        cur = self.current[3].fraction if self.current is not None else 0.0
        return min(1.0, 0.5 + 0.5 * (self._index + cur) / self._total)

    @property
    def phase(self) -> str:
        """``"hinge"`` (the hinge search with the paper's band) or ``"band"`` (the widened bands)."""
        return "hinge" if self._hp is None else "band"

    def cancel(self) -> None:
        """Stop here (the measurement under way is stopped too and counts as measured so far)."""
        if self.finished or self.cancelled:
            return
        self.cancelled = True
        if self._hp is None:
            self.hinge.cancel()
        elif self.current is not None:
            widen, shift, axis, m = self.current
            m.cancel()
            self.widened.append((widen, shift, axis, m.result()))
            self.current = None
        self._seconds = time.perf_counter() - self._t0

    def run(self) -> BandProposal:
        """Every step at once."""
        while not self.step():
            pass
        return self.result()

    def _run(self):
        while not self.hinge.step():
            self.posed = self.hinge.posed
            yield
        hp = self._hp = self.hinge.result()
        if hp.covers or hp.cancelled or not self.steps or self.n_widen_hinges < 1:
            return
        mesh, moving, reference, face = self._contours
        lo, hi = self.limits
        ranked = sorted(
            range(len(hp.candidates)),
            key=lambda i: (i != hp.chosen, tuple(-x for x in _reach(hp.candidates[i][2], lo, hi))),
        )[: self.n_widen_hinges]
        ext = (min(180.0, max(0.0, -math.degrees(lo))), min(180.0, max(0.0, math.degrees(hi))))
        self._total = len(self.steps) * len(ranked)
        kw = {"step_degrees": self.step_degrees} if self.step_degrees is not None else {}
        order = list(ranked)
        for s, widen in enumerate(self.steps):
            self._index = s * len(ranked)
            try:
                axis0 = hp.candidates[0][1]
                reg = joint_regions(
                    mesh, Joint(moving, reference, face, axis_vertices=axis0, widen=widen, tangent=self.tangent)
                )
            except ContourError:  # a widening that takes the whole fixed side: the larger ones would too
                return
            yield
            for r, i in enumerate(order):
                self._index = s * len(ranked) + r
                shift, axis, _ = hp.candidates[i]
                j = Joint(
                    moving, reference, face, axis_vertices=axis, limits=(lo, hi), tangent=self.tangent, widen=widen
                )
                m = FoldRangeMeasurement(mesh, j, reg, relax=self.relax, max_degrees=ext, **kw)
                self.current = (widen, shift, axis, m)
                while not m.step():
                    self.posed = m.posed
                    yield
                self.current = None
                res = m.result()
                self.widened.append((widen, shift, axis, res))
                if res.covers((lo, hi)) and not res.cancelled:
                    # fold-free over the limits: kept if its rim is smooth there too, else the next
                    # widening is tried (blub 9514 widened 0.5 dents 32 deg at 120 over a rim whose
                    # rest bends reach 13: its widened part is 4 rings deep; widened 1.5, 11)
                    self._index = s * len(ranked) + r + 1  # this joint measured: the progress goes on from it
                    rig = getattr(m, "_rig", None) or JointRig(mesh, [j], relax=self.relax, regions=[reg])
                    excess = 0.0
                    for a in (lo, hi):
                        if a == 0.0:
                            continue
                        d = rim_dent(mesh, rig.pose([a], clamp=False), rig.regions)[0]
                        excess = max(excess, d["dent_deg"] - d["rest_deg"])
                        self.posed = True
                        yield
                    self.rim_excess[len(self.widened) - 1] = excess
                    if excess <= 0.0:
                        return
                    order = [i] + [x for x in ranked if x != i]  # the next widening tries this hinge first
                    break

    def result(self) -> BandProposal:
        """The joint chosen so far: of the hinge search's choice and the widened joints measured, the first
        fold-free over the limits, else the one fold-free furthest (the smaller widening on ties)."""
        seconds = self._seconds if self._seconds is not None else time.perf_counter() - self._t0
        hp = self._hp if self._hp is not None else self.hinge.result()
        chosen = hp.candidates[hp.chosen][2]
        if not self.widened:
            return BandProposal(hp.axis, 0.0, chosen, hp, (), hp.covers, seconds, self.cancelled or hp.cancelled)
        lo, hi = self.limits
        options = [(0.0, hp.axis, chosen)] + [(w, a, m) for w, _, a, m in self.widened]
        # of those fold-free over the limits, the one whose rim dents least past its rest bends
        excess = [0.0] + [self.rim_excess.get(i, math.inf) for i in range(len(self.widened))]
        k = max(
            range(len(options)),
            key=lambda i: (
                options[i][2].covers((lo, hi)) and not options[i][2].cancelled,
                _reach(options[i][2], lo, hi),
                -max(excess[i], 0.0),
                -i,
            ),
        )
        widen, axis, m = options[k]
        return BandProposal(
            axis=axis,
            widen=widen,
            measured=m,
            hinge=hp,
            widened=tuple(self.widened),
            covers=bool(m.covers((lo, hi))),
            seconds=seconds,
            cancelled=self.cancelled,
        )


def propose_measured_joint(
    mesh,
    moving,
    reference,
    face=None,
    bend=None,
    offset: float = 0.0,
    limits=None,
    regions=None,
    *,
    n_candidates: int | None = None,
    relax: str = "smooth",
    step_degrees: float | None = None,
    tangent: bool = False,
    widen_steps=WIDEN_STEPS,
    n_widen_hinges: int = WIDEN_HINGES,
    progress=None,
) -> BandProposal:
    """Joint from Selection's hinge and band: :func:`~.joint_range.propose_measured_axis`, then wider bands.

    The hinge search runs as it does alone (the plain band, ``regions`` if given). If its choice
    is fold-free over ``limits`` (radians, required), that is the answer (``widen`` 0). Otherwise
    for each widening of ``widen_steps`` in turn the ``n_widen_hinges`` hinges the plain band took
    furthest are measured with that band (:func:`~.joint_range.measured_fold_range`) until one is
    fold-free over the limits with a smooth rim (posed at the limits, its largest
    :func:`~.joints.rim_dent` within the rim's largest rest bend); a fold-free joint whose rim is
    not sends the search to the next widening, and of the fold-free joints measured the least
    dented is kept. ``progress(fraction)`` after each pose: the hinge search gets the
    first half, the widenings the second; a true return stops (the best so far is chosen).
    :class:`BandSearch` is the same search a pose at a time (this function runs it).

    Returns
    -------
    BandProposal

    Raises
    ------
    ParameterError
        No limits, or a negative widening; see also :func:`~.joint_range.propose_measured_axis`.
    """
    search = BandSearch(
        mesh,
        moving,
        reference,
        face,
        bend,
        offset,
        limits,
        regions,
        n_candidates=n_candidates,
        relax=relax,
        step_degrees=step_degrees,
        tangent=tangent,
        widen_steps=widen_steps,
        n_widen_hinges=n_widen_hinges,
    )
    while not search.step():
        if search.posed and progress is not None and progress(search.fraction):
            search.cancel()
            break
    return search.result()
