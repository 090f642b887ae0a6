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
keeps the first fold-free over the limits (else the widest, the smaller
widening on ties).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from .contours import ContourError
from .errors import ParameterError
from .joint_range import HingeProposal, MeasuredRange, measured_fold_range, propose_measured_axis
from .joints import Joint, joint_regions

__all__ = ["BandProposal", "propose_measured_joint", "WIDEN_STEPS", "WIDEN_HINGES"]

WIDEN_STEPS = (0.5, 1.0, 1.5)  # the band's widenings tried past the reference contour (fractions of its length)
WIDEN_HINGES = 3  # hinges measured with each widened band: those the plain band took furthest


def _reach(m: MeasuredRange, lo: float, hi: float) -> tuple:
    """The fraction of its limit each side is fold-free to, the worse side first (as the hinge search)."""
    f = [m.low / lo if lo < 0 else 1.0, m.high / hi if hi > 0 else 1.0]
    return (min(f), max(f))


@dataclass(frozen=True)
class BandProposal:
    """What :func:`propose_measured_joint` chose: a hinge and how far the band reaches past the reference contour.

    Attributes
    ----------
    axis : (int, int)
        The axis vertices chosen.
    widen : float
        The band's widening chosen (0: the paper's band; see :attr:`~.joints.Joint.widen`).
    measured : MeasuredRange
        The chosen joint's measured fold-free range.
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
        return text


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
    fold-free over the limits. ``progress(fraction)``: the hinge search gets the first half, the
    widenings the second; a true return stops (the best so far is chosen).

    Returns
    -------
    BandProposal

    Raises
    ------
    ParameterError
        No limits, or a negative widening; see also :func:`~.joint_range.propose_measured_axis`.
    """
    t0 = time.perf_counter()
    if limits is None:
        raise ParameterError("a measured band proposal needs the joint's limits (low, high) in radians")
    steps = [float(w) for w in widen_steps]
    if any(not (math.isfinite(w) and w > 0) for w in steps):
        raise ParameterError(f"widen_steps must be positive numbers; got {widen_steps!r}")
    lo, hi = (float(x) for x in limits)
    stop = [False]

    def part(start, size):
        def cb(f):
            if progress is not None and progress(min(1.0, start + size * f)):
                stop[0] = True
                return True
            return False

        return cb

    kw = {"relax": relax, "tangent": tangent}
    if n_candidates is not None:
        kw["n_candidates"] = n_candidates
    if step_degrees is not None:
        kw["step_degrees"] = step_degrees
    hp = propose_measured_axis(
        mesh, moving, reference, face, bend, offset, limits, regions, measured=True, progress=part(0.0, 0.5), **kw
    )
    chosen = hp.candidates[hp.chosen][2]
    if hp.covers or hp.cancelled or stop[0] or not steps or n_widen_hinges < 1:
        return BandProposal(hp.axis, 0.0, chosen, hp, (), hp.covers, time.perf_counter() - t0, hp.cancelled)
    ranked = sorted(
        range(len(hp.candidates)),
        key=lambda i: (i != hp.chosen, tuple(-x for x in _reach(hp.candidates[i][2], lo, hi))),
    )[: int(n_widen_hinges)]
    ext = (min(180.0, max(0.0, -math.degrees(lo))), min(180.0, max(0.0, math.degrees(hi))))
    total = len(steps) * len(ranked)
    done = []
    for s, widen in enumerate(steps):
        try:
            reg = joint_regions(
                mesh, Joint(moving, reference, face, axis_vertices=hp.candidates[0][1], widen=widen, tangent=tangent)
            )
        except ContourError:  # a widening that takes the whole fixed side: the larger ones would too
            break
        for r, i in enumerate(ranked):
            shift, axis, _ = hp.candidates[i]
            j = Joint(moving, reference, face, axis_vertices=axis, limits=(lo, hi), tangent=tangent, widen=widen)
            m = measured_fold_range(
                mesh,
                j,
                reg,
                relax=relax,
                max_degrees=ext,
                progress=part(0.5 + 0.5 * (s * len(ranked) + r) / total, 0.5 / total),
                **({"step_degrees": step_degrees} if step_degrees is not None else {}),
            )
            done.append((widen, shift, axis, m))
            if (m.covers((lo, hi)) and not m.cancelled) or stop[0]:
                break
        if stop[0] or (done and done[-1][3].covers((lo, hi)) and not done[-1][3].cancelled):
            break
    options = [(0.0, hp.axis, chosen)] + [(w, a, m) for w, _, a, m in done]
    k = max(
        range(len(options)),
        key=lambda i: (
            options[i][2].covers((lo, hi)) and not options[i][2].cancelled,
            _reach(options[i][2], lo, hi),
            -i,
        ),
    )
    widen, axis, m = options[k]
    return BandProposal(
        axis=axis,
        widen=widen,
        measured=m,
        hinge=hp,
        widened=tuple(done),
        covers=bool(m.covers((lo, hi))),
        seconds=time.perf_counter() - t0,
        cancelled=stop[0],
    )
