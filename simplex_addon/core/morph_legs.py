"""A morph across structures baked leg by leg (core.MorphPlan.legs): one structure a leg.

The legs of a plan are morphed in turn, leg ``i + 1`` starting where leg ``i`` ended in pose
and size; the changes of structure are given the frames they show at; and every baked state
is checked for folded nodes and crossing triangles, as Blender keeps it (float32). Used by the
command line's ``morph`` and by ``Morph to Target`` alike. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .errors import InsideOutError, ParameterError, TopologyError
from .geometry import harmonic_fill
from .mesh import SimplexMesh
from .morph import Morph, MorphResult, shape_distance
from .shape_memory import PATH_NODES, PATH_TOL, MorphPath, unwrap_along_tree, unwrap_branches

__all__ = [
    "CHECK_BUDGET",
    "GRADED",
    "GradedPath",
    "IRIS_CHECKS",
    "IRIS_CLOSING",
    "IRIS_HOLE",
    "IRIS_OPENINGS",
    "IRIS_OPENING",
    "IRIS_RINGS",
    "IRIS_REACH",
    "IRIS_RING",
    "IRIS_RATIOS",
    "IRIS_SHARE",
    "OPENING_CHARTS",
    "OPENING_WAISTS",
    "LegsMorph",
    "MIN_LEG_KEYS",
    "MIN_LEG_SHARE",
    "RELATIVE",
    "SMOOTH_TURNS",
    "SMOOTH_TURNS_GAP",
    "SMOOTH_TURNS_RINGS",
    "SMOOTH_TURNS_REACH",
    "UNWRAP_TREE",
    "Stopped",
    "check_bake",
    "check_text",
    "closing_rings",
    "iris_ratios",
    "event_text",
    "leg_steps",
    "morph_events",
    "morph_legs",
    "opening_notes",
    "opening_start",
    "pinched",
    "unwrap_along_tree",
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
    iris : list of dict
        One per ring drawn in before its lids show (:data:`IRIS_CLOSING`): ``event`` (its index in the
        plan's events), ``nodes`` (the lids' node rows in the first leg's structure), ``states`` (the
        first leg's states ``[0, k]`` over which it is drawn in), ``ratio`` (:data:`IRIS_RING` or one of
        :data:`IRIS_RATIOS`), ``leg`` (0); and one per rim opened from a small hole (:data:`IRIS_OPENING`):
        ``nodes`` (the rim's rows in the last leg's structure), ``states`` (that leg's, over which the hole
        widens), ``ratio`` (the hole: :data:`IRIS_HOLE` or one of :data:`IRIS_OPENINGS`), ``leg``.
    smoothed : list of int
        The legs whose stars turn by smoothed rotations (:data:`SMOOTH_TURNS`: kept where cleaner).
    """

    legs: list
    hold: str
    notes: list = field(default_factory=list)
    iris: list = field(default_factory=list)
    smoothed: list = field(default_factory=list)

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
#: On :class:`GradedPath`, star ``c``'s misfit is weighted by ``size_c(t)^-RELATIVE`` in the fit of all stars
#: (2: every star's misfit counts relative to its own size). 0: every star counts alike (MorphPath's fit).
RELATIVE = 2.0
#: The weighted path's interpolation times (Chebyshev-Lobatto; the first's among the second's, solved once).
RELATIVE_NODES = (17, 33)
#: A leg that is not clean (its weights and iris chosen) is morphed again on :class:`GradedPath` with this many
#: rounds of smoothed turns (neighbour means of the stars' rotation vectors where neighbours turn by rotations
#: more than SMOOTH_TURNS_GAP apart, each star's B offsets turned back by its smoothed rotation) and the cleaner
#: kept (:func:`morph_legs`; eight -> torus.off's baked legs: 4 folded nodes / 3 crossing pairs -> 0 / 0).
#: 0: never, every star turns by its own ``R_c^t``.
SMOOTH_TURNS = 10
#: ... the gap (radians, between a star's rotation vector and a neighbour's) that marks it as turning unevenly.
SMOOTH_TURNS_GAP = 1.0
#: ... and the rings of stars round those that are smoothed with them.
SMOOTH_TURNS_RINGS = 2
#: ... A leg is not morphed again so where its only faults are folded nodes more than this many rings beyond the
#: stars smoothed (every folded node of every state; its crossings no more than its ends'): bunny -> torus.off's
#: second leg folds 2 nodes 11-12 rings from its nearest uneven star, eight -> torus.off's and halftunnel ->
#: sphere's first legs, which the smoothing cleans, fold 0-2 rings from one (:func:`_out_of_reach`).
SMOOTH_TURNS_REACH = 4


#: A leg's stars' rotation vectors are put on their branches along the tree of their most alike neighbours
#: (:func:`~.shape_memory.unwrap_along_tree`) where :func:`~.shape_memory.unwrap_rotations`' breadth-first branches
#: leave neighbours on branches a whole turn apart (a seam: spot -> torus.off's first leg, 70 neighbour pairs whose
#: rotations are within 1 rad of each other but whose vectors are 2 pi apart, turned opposite ways half-way).
#: Off: the breadth-first branches everywhere on the legs, as before (the direct morph's
#: :class:`~.shape_memory.MorphPath` follows :data:`.shape_memory.UNWRAP_TREE`).
UNWRAP_TREE = True


class GradedPath(MorphPath):
    """:class:`~.shape_memory.MorphPath` with every star's size blended geometrically and every star's
    misfit weighted by its size (docs/MATH.md 7.4a).

    MorphPath blends each star's offsets linearly, ``(1 - t) y_A + t q``: a star that shrinks by a
    factor ``s`` has size ``1 - t (1 - s)``, so where B crowds stars (a cut handle's ends on the copy:
    torus.off -> eight's rims 20-70 times smaller than on A, their neighbours less) every star there
    keeps about the same size until late, and then all shrink at once, by different factors side by
    side: the fit of the stars folds the rings round the cut (33 folded nodes, 57 crossing pairs half-way).
    Here a star's offsets are ``|y_A|^(1-t) |q|^t ((1 - t) y_A / |y_A| + t q / |q|)``: its shape blends
    as before, its size (the root of the sum of its squared offsets) goes as ``s^t``. Neighbours
    shrinking by different factors then shrink at a steady rate each in log scale, so the crowd
    forms from the start, like a surface being scaled down, instead of a row of stars collapsing
    late.

    Between the ends the stars disagree (each turns by its own rotation, ``R_c^t``, and B's neighbouring
    stars differ by 0.4 rad at the median on a fitted copy), and the shape is the least-squares
    compromise. With every star weighted alike, that compromise is in absolute lengths: a star 20-250
    times smaller than its neighbours (a crowd, where the stars also turn by about half a turn) has
    misfits 400-60,000 times cheaper, so its neighbours' disagreement is put on it and it folds
    (eight -> torus.off's first leg: 18 folded nodes, 58 crossing pairs). Here star ``c``'s misfit is
    weighted by ``w_c = size_c(t)^-RELATIVE`` (normalised to mean 1): with 2, each star's misfit counts
    relative to its own size, as a fold does. The fit is ``K_w x = b_w``, ``K_w = diag(P^T w) - P^T W P / 4``
    (``P`` the stars' incidence; ``w = 1``: MorphPath's ``K``), factorised at each of the path's
    interpolation times. Both ends are consistent stars (every misfit zero, whatever the weights):
    ``t = 0`` is A and ``t = 1`` B's stars, to the bit (MorphPath's solves). Measured in
    benchmarks/bench_morph_legs.py.

    Where neighbouring stars turn by rotations far apart (eight -> torus.off's first leg, its rings drawn in:
    203 stars, turning by 1-4.1 rad, with a neighbour's rotation vector more than 1 rad away, up to 2.9),
    they disagree most half-way, and the fit folds there whatever the weights (4 folded nodes, 3 crossing
    pairs). There the stars turn by smoothed rotations ``S_c`` instead (:meth:`_turns`): over every star
    whose rotation vector is more than :data:`SMOOTH_TURNS_GAP` from a neighbour's, and
    :data:`SMOOTH_TURNS_RINGS` rings round them, ``smooth`` rounds of the mean of each star's and its
    neighbours' vectors, the others held; B's star is turned back by ``S_c`` (``q_c = S_c^T y_B,c``), so
    the offsets still tend to ``y_B,c``, and the ends are MorphPath's solves as before. On that leg 491 stars are
    smoothed, the largest gap goes to 0.9 rad, and no baked state folds or crosses itself. Where no two
    neighbours are that far apart, nothing changes.

    ``relative`` is the weights' exponent (default :data:`RELATIVE`; 0: MorphPath's fit, sizes still ``s^t``);
    ``smooth`` the rounds of smoothed turns (default 0: every star by its own ``R_c^t``; :func:`morph_legs`
    tries :data:`SMOOTH_TURNS` on a leg that is not clean).
    """

    def __init__(self, neighbors, start, target, relative: float | None = None, smooth: int = 0):
        self.relative = float(RELATIVE if relative is None else relative)
        self.smooth = int(smooth)
        super().__init__(neighbors, start, target)

    def _unwrap(self, rotvec, neighbors) -> np.ndarray:
        """:func:`~.shape_memory.unwrap_branches` with the tree where :data:`UNWRAP_TREE` (this module's) says."""
        return unwrap_branches(rotvec, neighbors, tree=UNWRAP_TREE)

    def _turns(self):
        """(n, 3) rotation vectors the stars turn by between the ends, ``s_c``, and (4, 3, n) B's stars turned
        back by them, ``S_c^T y_B,c``: MorphPath's :attr:`_rotvec` and :attr:`_q` where :attr:`smooth` is 0 or
        no star's rotation vector is more than :data:`SMOOTH_TURNS_GAP` from a neighbour's; else, over those
        stars and :data:`SMOOTH_TURNS_RINGS` rings round them, :attr:`smooth` rounds (Jacobi) of the mean of
        each star's and its three neighbours' vectors, the other stars held. The vectors are averaged as they
        are (on the branches :func:`~.shape_memory.unwrap_rotations` chose): ``t s_c`` is what the path turns
        star ``c`` by at ``t``."""
        if not hasattr(self, "_smoothed"):
            w, q = self._rotvec, self._q
            self._smoothed = (w, q)
            if self.smooth > 0:
                rough = self.rough()
                if rough.any():
                    p = self.memory._incidence()  # star c's row: its node and neighbours
                    for _ in range(SMOOTH_TURNS_RINGS):
                        rough = np.asarray(p @ rough.astype(np.float64)).ravel() > 0
                    s = w.copy()
                    for _ in range(self.smooth):
                        s[rough] = (p @ s)[rough] / 4.0
                    # y_B,c = R_c q_c, so S_c^T y_B,c = (S_c^T R_c) q_c
                    d = (self._Rotation.from_rotvec(s).inv() * self._Rotation.from_rotvec(w)).as_matrix()
                    self._smoothed = (s, np.einsum("nab,jbn->jan", d, q, optimize=False))
        return self._smoothed

    def rough(self) -> np.ndarray:
        """(n,) bool: the stars whose rotation vector is more than :data:`SMOOTH_TURNS_GAP` from a neighbour's
        (none: smoothing the turns changes nothing, the path is the same to the bit)."""
        w = self._rotvec
        nb = self.memory.stars[1:]  # (3, n): each star's neighbours
        return (np.linalg.norm(w[nb] - w[None], axis=2) > SMOOTH_TURNS_GAP).any(axis=0)

    def _star_sizes(self):
        if not hasattr(self, "_sizes"):
            self._sizes = (
                np.maximum(np.sqrt((self._ya**2).sum(axis=(0, 1))), 1e-300),
                np.maximum(np.sqrt((self._q**2).sum(axis=(0, 1))), 1e-300),
            )
        return self._sizes

    def _offsets(self, t: float):
        """(4, 3, n) offsets of every star at ``t`` (turned, shape blended, size ``s^t``) and (n,) their sizes."""
        a, b = self._star_sizes()
        turn, q = self._turns()
        r = self._Rotation.from_rotvec(t * turn).as_matrix()  # (n, 3, 3)
        size = a ** (1.0 - t) * b**t
        blend = size * ((1.0 - t) * self._ya / a + t * q / b)
        return np.einsum("nab,jbn->jan", r, blend, optimize=False), size

    def _gather(self, off: np.ndarray) -> np.ndarray:
        idx = self.memory.stars.ravel()
        return np.stack([np.bincount(idx, weights=off[:, k, :].ravel(), minlength=self.n) for k in range(3)], axis=1)

    def _rhs(self, t: float) -> np.ndarray:
        if t <= 0.0 or t >= 1.0 or not hasattr(self, "_q"):
            return super()._rhs(t)
        return self._gather(self._offsets(t)[0])

    def _delta(self, t: float) -> np.ndarray:
        """(n, 3): the shape at ``t`` minus A, by its own solve (not re-centred)."""
        if t <= 0.0:
            return np.zeros(self._a.shape, order="F")  # laid out as a solve gives it: the centring sums alike
        if t >= 1.0 or not self.relative:
            return self._lu.solve(self._rhs(t) - self._b0)
        off, size = self._offsets(t)
        w = size**-self.relative
        w /= w.mean()
        p = self.memory._incidence()  # (stars, nodes)
        k = sp.diags(np.asarray(p.T @ w).ravel()) - (p.T @ sp.diags(w) @ p) / 4.0
        # K_w's null space is the translations: a ridge pins the centroid, as small against the lightest stars
        # as MorphPath's is against its (a larger one pulls the nodes of light stars towards the origin)
        lu = self._factor((k + self._reg * float(w.min()) * sp.identity(self.n)).tocsc())
        return lu.solve(self._gather(off * w)) - self._a

    def _factor(self, k):
        """LU of one ``K_w``: every ``K_w`` has ``K``'s pattern, so the nodes' order is found once (nested
        dissection, as :func:`~.shape_memory._factorise` orders them, or SuperLU's own below ND_MIN_NODES)."""
        from scipy.sparse.linalg import splu

        from .ordering import ND_MIN_NODES, dof_order, nested_dissection, node_graph
        from .shape_memory import _OrderedFactor

        opts = dict(diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
        if self.n < ND_MIN_NODES:
            return splu(k, permc_spec="MMD_AT_PLUS_A", **opts)
        if getattr(self, "_order", None) is None:
            # MorphPath's K, factorised first, was ordered from the same points and pattern: its order is this one
            known = getattr(self._lu, "order", None)
            self._order = (
                known
                if known is not None and len(known) == self.n
                else dof_order(nested_dissection(self._a, node_graph(k, self.n)), self.n, self.n)
            )
        o = self._order
        return _OrderedFactor(splu(sp.csc_matrix(k[o][:, o]), permc_spec="NATURAL", **opts), o)

    def exact(self, t: float) -> np.ndarray:
        """(n, 3) float64: the shape at ``t`` by its own solve (what :meth:`shape` interpolates)."""
        t = float(min(max(t, 0.0), 1.0))
        x = self._delta(t)
        x += self._a
        x += self.center - x.mean(axis=0)
        return x

    def _interpolate(self) -> None:
        """MorphPath's: the path solved at Chebyshev-Lobatto times, checked between them."""
        n = self.n
        size = float(np.ptp(self._a, axis=0).max()) + float(np.ptp(self._q, axis=(0, 2)).max())
        known = {}  # weighted, each solve costs a factorisation: nested node sets share theirs
        for m in PATH_NODES if not self.relative else RELATIVE_NODES:
            j = np.arange(m)
            nodes = 0.5 - 0.5 * np.cos(np.pi * j / (m - 1))
            nodes[0], nodes[-1] = 0.0, 1.0
            w = np.where(j % 2 == 0, 1.0, -1.0)
            w[0] *= 0.5
            w[-1] *= 0.5
            x = np.empty((m, n * 3))
            fine = RELATIVE_NODES[-1] - 1  # a time's key: its index among the finest set's
            every = fine // (m - 1) if fine % (m - 1) == 0 else None
            for k in range(m):
                key = None if every is None else k * every
                if key is None or key not in known:
                    x[k] = self._delta(nodes[k]).reshape(-1)
                    if key is not None:
                        known[key] = x[k]
                else:
                    x[k] = known[key]
            self._nodes, self._w, self._x = nodes, w, x
            err = max(
                float(np.abs(self._combine(t) - (self.exact(t) - self._a)).max())
                for t in (0.5 * (nodes[0] + nodes[1]), 0.5 * (nodes[m // 2 - 1] + nodes[m // 2]))
            )
            if err <= PATH_TOL * size:
                return
        self._x = None  # solve every step instead


def _leg_morph(
    mesh: SimplexMesh, goal, straight: bool = False, relative: float | None = None, smooth: int = 0, **kw
) -> Morph:
    """A :class:`~.morph.Morph` of one leg, on :class:`GradedPath` (:data:`GRADED`; its weights' exponent
    ``relative``, default :data:`RELATIVE`; its rounds of smoothed turns ``smooth``, default none), or on
    straight lines."""
    m = Morph(mesh, goal, **kw)
    if straight and not m.done:
        m._path = _Straight(m.state, m.target_points)
    elif GRADED and not m.done:
        # the path Morph makes on its first step
        m._path = GradedPath(mesh.neighbors, m.state, m.target_points, relative=relative, smooth=smooth)
    return m


#: A cut handle's waist (or an end closed at frame 0) is drawn in before its lids show (an iris, docs/MATH.md
#: 7.4a): the first leg goes A -> A with every such ring drawn in to IRIS_RING of its size (:func:`pinched`,
#: straight lines; the lids, on each other inside the waist, unseen) -> its target. Kept where no baked
#: state of it folds or crosses itself more than the leg without it (:func:`morph_legs`).
IRIS_CLOSING = True
#: ... and a handle joined (T3) or an end opened between the legs opens as one: the second leg starts from the
#: membranes with a hole IRIS_HOLE of their rim's size at their centre (:func:`opening_start`).
IRIS_OPENING = True
#: The hole an opening starts from, as a fraction of its rim's size.
IRIS_HOLE = 0.1
#: Rings of faces round an opening's rim laid over its membrane (the rest of the surface stays).
IRIS_RINGS = 4
#: ... and, where an opening's start with IRIS_HOLE and IRIS_RINGS folds or crosses more than the second leg's
#: own start, the (hole, rings) tried after it in turn, the first that does not kept (:func:`opening_start`).
IRIS_OPENINGS = ((0.1, 2), (0.3, 4), (0.3, 2), (0.5, 2))
#: The charts an opening's membrane is laid out in, each with every (hole, rings) in turn (:func:`opening_start`):
#: ``"tutte"`` (Tutte's layout of the disc, one-to-one whatever its shape) and ``"polar"`` (polar coordinates about
#: the rim's centroid in its plane: one-to-one only over a membrane that is a graph over that plane).
OPENING_CHARTS = ("polar", "tutte", "waist")
#: ... and ``"waist"``, tried last and for a T3 only: its two rims drawn in together as one ring (:func:`pinched`, one
#: centroid and plane for both, so the faces between them keep their offset across the ring), the surface round
#: them following, to ``ratio`` of the ring's size with the surface within ``reach`` ring radii following; these
#: ``(ratio, reach)`` in turn, the first no worse kept. The tunnel then shows as a waist that the second leg widens.
OPENING_WAISTS = ((0.3, 1.0), (0.3, 0.5), (0.5, 1.0), (0.5, 0.5), (0.7, 1.0), (0.7, 1.5), (0.7, 0.5))
#: The drawn-in ring's size, as a fraction of the ring's (its mean distance from its centroid, in its plane).
IRIS_RING = 0.2
#: ... or, where drawing a ring in that far folds or crosses the surface round it more than the start does (a wide
#: open end on a bent sheet: halftunnel's 83-node rim folds 95 nodes at 0.2), the first of these that does not
#: (:func:`iris_ratios`); a ring none of them draws in cleanly is not drawn in.
IRIS_RATIOS = (0.2, 0.35, 0.5)
#: ... and, where the first leg without the iris folds or crosses itself more than its start (so a ring drawn in
#: no worse than that leg's worst state cannot make the leg worse), each ring's ratio is also chosen against that
#: worst state (:func:`iris_ratios`' ``bound``), and that set of ratios tried after the start-bounded one where that
#: was refused, or kept a leg that is not clean and the new set draws more rings; the later one is kept only where no
#: state is worse than the leg kept before it. Off: against the start only (as before).
IRIS_LEG_BOUND = True
#: How far from the ring the surface follows it, along the surface, in the ring's radius.
IRIS_REACH = 4.0
#: The share of the first leg's steps spent drawing the rings in.
IRIS_SHARE = 0.3


def pinched(mesh: SimplexMesh, points, rings, ratio=None, reach: float | None = None) -> np.ndarray:
    """``points`` with every ring (node rows) drawn in towards its centroid, in its plane, to ``ratio`` of its size
    (one ratio, or one per ring).

    A ring's nodes move by ``(ratio - 1) P (p - c)`` (``c`` its centroid, ``P`` the projection onto its
    best plane: a cut's two interleaved sides keep their offset across it, so the lids on them do not
    pass through each other). The surface within ``reach`` ring radii of a ring (along its edges)
    follows by a harmonic fill of the displacement (zero beyond): a tube cut across narrows to a
    waist, its detail kept. Defaults :data:`IRIS_RING`, :data:`IRIS_REACH`.
    """
    rings = list(rings)
    ratio = IRIS_RING if ratio is None else ratio
    ratios = np.broadcast_to(np.asarray(ratio, dtype=np.float64), (len(rings),))
    reach = IRIS_REACH if reach is None else float(reach)
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    p = np.asarray(points, dtype=np.float64)
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    n = len(p)
    rows, cols = np.repeat(np.arange(n), 3), nb.ravel()
    graph = csr_matrix((np.linalg.norm(p[rows] - p[cols], axis=1) + 1e-300, (rows, cols)), shape=(n, n))
    delta = np.zeros_like(p)
    fixed = np.zeros(n, dtype=bool)
    band = np.zeros(n, dtype=bool)
    for ring, ratio in zip(rings, ratios):  # a handful of rings
        ring = np.unique(np.asarray(ring, dtype=np.int64))
        if len(ring) < 3:
            continue
        c = p[ring].mean(axis=0)
        r = float(np.linalg.norm(p[ring] - c, axis=1).mean())
        off = p[ring] - c
        normal = np.linalg.svd(off, full_matrices=False)[2][2]
        delta[ring] = (ratio - 1.0) * (off - np.outer(off @ normal, normal))
        fixed[ring] = True
        d = dijkstra(graph, directed=False, indices=ring, min_only=True, limit=reach * r)
        band |= np.isfinite(d)
    return p + harmonic_fill(delta, nb, band & ~fixed)


def iris_ratios(mesh: SimplexMesh, rings, ratios=None, bound=None) -> list:
    """For each ring (node rows), the first of ``ratios`` (default :data:`IRIS_RATIOS`) to which
    :func:`pinched` draws it in (alone, from ``mesh``'s positions) with no more folded nodes and no more
    crossing pairs than ``mesh`` has, or than ``bound`` (folded nodes, crossing pairs) where that is more (the
    worst state of the leg the rings are drawn in on: a state no worse than that cannot make the leg worse);
    None where none does."""
    from .fitting import fold_count
    from .intersect import mesh_self_intersections

    ratios = IRIS_RATIOS if ratios is None else tuple(ratios)
    p = np.asarray(mesh.points, dtype=np.float64)
    folds = int(fold_count(mesh, p))
    crossings = int(mesh_self_intersections(mesh, p, limit=10_000, lazy=True).count)
    if bound is not None:
        folds, crossings = max(folds, int(bound[0])), max(crossings, int(bound[1]))
    out = []
    for ring in rings:  # a handful of rings, a few ratios
        chosen = None
        for ratio in ratios:
            q = pinched(mesh, p, [ring], ratio=ratio)
            if fold_count(mesh, q) <= folds:
                res = mesh_self_intersections(mesh, q, limit=crossings, lazy=True)
                if res.complete and res.count <= crossings:
                    chosen = float(ratio)
                    break
        out.append(chosen)
    return out


def closing_rings(plan) -> list:
    """The rings closed at frame 0, in the first leg's structure: ``[(event index, node rows), ...]``.

    A cut handle's closing (its T4's two new faces) or an end closed (its T2's two pieces), with
    the T5 pieces they were split into: every node of those lids (their rings, on A's cut or end,
    and any inside). Found by one replay of T on A (the lids' faces followed through their T5s).
    Empty where the replay does not give the first leg's structure.

    Only what is left of a lid in the first leg counts: where an end opened in the same leg has a
    membrane (merged by its T1s) over a lid, the lid's faces there are gone. A lid wholly under it gives
    no ring (its event is closed and opened again by T: that end is part of the opening, never capped on
    any frame), one partly under it the nodes of its faces left, some on the opening's rim. halftunnel ->
    face.obj: A's 16-node end's 4 lid faces and all 16 rim nodes merged away (from T step 4389; the opening,
    31 % of A, done at 4680), so 2 rings of its 3 closed ends; its 32-node end keeps 21 of 33 lid faces
    (81 nodes, 6 on the opening's rim).
    """
    events = list(plan.events)
    closed_at = {
        int(ev["step"]): i
        for i, ev in enumerate(events)
        if ev["kind"] in ("handle removed", "end closed") and ev.get("when") == "frame 0"
    }
    if not closed_at or plan.start_id_map is None or not len(plan.transformation):
        return []
    from .topology import MeshEditor

    ops = plan.transformation.operations
    first = plan.legs[0][0]
    k0 = len(ops) if len(plan.legs) == 1 else int(plan.change_step)
    lid_of = {}  # lid face id -> the event closing it
    try:
        ed = MeshEditor(plan.undo(plan.start.points))
        for k, op in enumerate(ops[:k0]):  # the steps before the change (a few hundred)
            if k in closed_at:
                new = op.args["new_faces"] if "new_faces" in op.args else [op.args["face"], op.args["new_face"]]
                lid_of.update({int(f): closed_at[k] for f in new})
            elif op.kind == 2 and int(op.args.get("face", -1)) in lid_of:  # a lid face split (T5)
                lid_of[int(op.args["new_face"])] = lid_of[int(op.args["face"])]
            ed.apply(op)
        mesh, id_map = ed.to_mesh() if k0 < len(ops) else (plan.start, plan.start_id_map)
    except (TopologyError, ParameterError, KeyError, IndexError, ValueError):  # no iris, the morph goes on
        return []
    if not np.array_equal(mesh.neighbors, first.neighbors):
        return []
    off = np.asarray(first.face_offsets, dtype=np.int64)
    fv = np.asarray(first.face_vertices, dtype=np.int64)
    face_row = np.full(int(id_map.n_face_ids), -1)
    face_row[np.asarray(id_map.face_ids, dtype=np.int64)] = np.arange(first.n_faces)
    out = []
    for i in sorted(set(closed_at.values())):
        faces = [face_row[f] for f, j in lid_of.items() if j == i and f < len(face_row) and face_row[f] >= 0]
        if faces:
            out.append((i, np.unique(np.concatenate([fv[off[f] : off[f + 1]] for f in faces]))))
    return out


def _ring_distance(neighbors: np.ndarray, sources: np.ndarray, n: int, most: int) -> np.ndarray:
    """Rings of edges from ``sources`` to every node, up to ``most`` (beyond: a large number)."""
    d = np.full(n, 1 << 30)
    d[sources] = 0
    for j in range(1, most + 1):  # a few rings
        reached = np.zeros(n, dtype=bool)
        reached[neighbors[d == j - 1].ravel()] = True
        d[reached & (d > j)] = j
    return d


def opening_start(plan, hole: float | None = None, rings: int | None = None, charts=None):
    """The second leg's start with every opening shown as a small hole in its membrane, or None.

    An opening between the legs (a T3's two faces, an end opened) has, at the first leg's end
    (``membrane_points``), a membrane (the faces T's T1s merged away) spanning its rim; at the second
    leg's start the membrane is gone and the rim is open. Here the ``rings`` rings of faces round each
    rim (on its side, not the other rim's) are laid over the membrane and the ring of faces next to it:
    in polar coordinates about the rim's centroid, in its best plane, the first leg's end is charted with
    the membrane inside radius 1/2 and ring ``j`` of faces at ``1/2 + j / (2 (rings + 1))``, and the second
    leg's ring ``j`` is put where the chart has radius ``h + (1 - h) j / (rings + 1)``, ``h = hole / 2`` (linear
    interpolation over the chart's Delaunay triangles), its angle kept. The rim is then a ring ``hole``
    of the membrane's size at its centre and the surface shows the membrane with a small hole, which
    the second leg widens. None where T's replay does not give the legs' structures.

    That polar chart is one-to-one only where the membrane is a graph over its rim's plane. So each
    (hole, rings) is also tried in a chart that is one-to-one for any disc (``charts``, default
    :data:`OPENING_CHARTS`: every (hole, rings) in polar coordinates first, then each in ``"tutte"``):
    the membrane and the rings of faces round the rim laid out by Tutte's layout
    (:func:`~.geometry.harmonic_fill`, each node at its neighbours' mean) with their outer ring on the
    unit circle; in the second leg's structure the rim is put on a circle ``hole`` of the rim's chart
    size about its chart centroid, the outer ring where the chart has it, and the rings between by the
    same layout (an annulus); each node is lifted through the chart's triangles.

    Where no chart of its membranes opens a T3 so, its two rims are drawn in together, as one ring (``"waist"``,
    tried after every opening has been tried in the others): both rims are one ring of faces zigzagging between
    the membrane's two sheets, which shrinking each rim in its own chart shears. :func:`pinched` draws the two in
    towards their common centroid, in their common plane, so each node keeps its offset across the ring, with the
    surface within ``reach`` ring radii following; the first of :data:`OPENING_WAISTS` (the most drawn in first)
    no worse than the second leg's own start is kept. The tunnel then shows as a waist, not yet its membranes,
    and the second leg widens it.

    Returns
    -------
    (points, list of (event index, rim rows, hole) or (event index, rim rows, ratio, "waist")) or None
        ``hole`` as asked for, or the first of :data:`IRIS_OPENINGS` to give that opening a start that folds
        and crosses itself no more than the second leg's own (tried in turn where the one asked for does);
        for a T3 opened as a waist, the ratio it is drawn in to.
    """
    from scipy.interpolate import LinearNDInterpolator

    from .topology import MeshEditor

    hole = IRIS_HOLE if hole is None else float(hole)
    rings = IRIS_RINGS if rings is None else int(rings)
    legs = plan.legs
    events = list(plan.events)
    t3_at = {int(ev["step"]): i for i, ev in enumerate(events) if ev["kind"] == "handle added"}
    ends = {i for i, ev in enumerate(events) if ev["kind"] == "end opened" and ev.get("when") == "between the legs"}
    if len(legs) != 2 or plan.start_id_map is None or not (t3_at or ends):
        return None
    (first, p0), (second, _) = legs
    p0 = np.asarray(p0, dtype=np.float64)
    p1 = np.asarray(second.points, dtype=np.float64)
    sides = {i: [ev["sides"][0]] for i, ev in enumerate(events) if i in ends}
    map0 = None
    try:
        ed = MeshEditor(plan.undo(plan.start.points))
        for k, op in enumerate(plan.transformation.operations):  # one replay of T on A
            if k == plan.change_step:
                m0, map0 = ed.to_mesh()
                if not np.array_equal(m0.neighbors, first.neighbors):
                    return None
            if k in t3_at:
                sides[t3_at[k]] = [list(ed.face_nodes(int(f))) for f in op.args["faces"]]
            ed.apply(op)
    except (TopologyError, ParameterError, KeyError, IndexError, ValueError):  # no iris, the morph goes on
        return None
    if map0 is None:
        return None
    ids0 = np.asarray(map0.node_ids, dtype=np.int64)
    ids1 = np.asarray(plan.start_id_map.node_ids, dtype=np.int64)
    size = int(max(ids0.max(), ids1.max(), int(map0.n_node_ids), int(plan.start_id_map.n_node_ids))) + 1
    row0, row1 = np.full(size, -1), np.full(size, -1)
    row0[ids0], row1[ids1] = np.arange(len(ids0)), np.arange(len(ids1))
    nb0, nb1 = np.asarray(first.neighbors, dtype=np.int64), np.asarray(second.neighbors, dtype=np.int64)
    n0, n1 = len(ids0), len(ids1)
    gone = row1[ids0] < 0  # the first leg's nodes merged away (the membranes)
    from .fitting import fold_count
    from .intersect import mesh_self_intersections

    def bad(points):  # crossings past 10,000 all even (a count stopped there depends on the order it met them)
        res = mesh_self_intersections(second, points, limit=10_000, lazy=True)
        return int(fold_count(second, points)), min(int(res.count), 10_001) if res.complete else 10_001

    out, done = p1.copy(), []
    base = bad(out)

    def no_worse(points) -> bool:
        """``bad(points)`` no more than ``base`` either way, counted only as far as deciding needs (the same answer)."""
        if not COUNT_ONCE:
            now = bad(points)
            return now[0] <= base[0] and now[1] <= base[1]
        if int(fold_count(second, points)) > base[0]:
            return False
        if base[1] > 10_000:  # past 10,000 all even
            return True
        res = mesh_self_intersections(second, points, limit=base[1], lazy=True)
        return bool(res.complete) and int(res.count) <= base[1]

    def sides_of(rims, rings):
        """Per rim of an opening: its rows in the second leg and their rings of edges (the other rims' side off)."""
        rows = [row1[np.asarray(r, dtype=np.int64)] for r in rims]
        rows = [r[r >= 0] for r in rows]
        dist = [_ring_distance(nb1, r, n1, rings + 1) for r in rows]
        out = []
        for k, d in enumerate(dist):
            d = d.copy()
            for j, other in enumerate(dist):
                if j != k:
                    d[(other < d) | (other == 0)] = 1 << 30  # the other rim's side
            out.append(d)
        return rows, out

    def membrane(rim):
        """The first leg's nodes merged away reached from ``rim`` (second leg rows) through merged-away nodes."""
        rim0 = row0[ids1[rim]]
        front = np.zeros(n0, dtype=bool)
        front[nb0[rim0[rim0 >= 0]].ravel()] = True
        front &= gone
        disc = np.zeros(n0, dtype=bool)
        while front.any():  # breadth first over the membrane (a few rings)
            disc |= front
            nxt = np.zeros(n0, dtype=bool)
            nxt[nb0[front].ravel()] = True
            front = nxt & gone & ~disc
        return disc

    def attempt_tutte(out, i, rims, hole, rings):
        """As ``attempt``, in a chart of the membrane and its rings of faces by Tutte's layout."""
        from scipy.spatial import Delaunay

        trial, trial_done = out.copy(), []
        rows, dist = sides_of(rims, rings)
        kept = np.flatnonzero(~gone)
        for k, rim in enumerate(rows):
            if len(rim) < 3:
                continue
            d1 = dist[k]
            disc = membrane(rim)
            d0 = np.full(n0, 1 << 30)
            d0[kept] = d1[row1[ids0[kept]]]
            region = disc | (d0 <= rings + 1)
            if not disc.any() or region.sum() < 8:
                continue
            # the chart's rim: its nodes with a neighbour outside it, on the unit circle at their angle about the
            # rim's centroid in its best plane (the outer ring of faces, whose order that angle keeps)
            outer = region & ~region[nb0].all(axis=1)
            c = p1[rim].mean(axis=0)
            vt = np.linalg.svd(p1[rim] - c, full_matrices=False)[2]
            q = p0[outer] - c
            th = np.arctan2(q @ vt[1], q @ vt[0])
            uv0 = np.zeros((n0, 2))
            uv0[outer] = np.stack([np.cos(th), np.sin(th)], axis=1)
            uv0 = harmonic_fill(uv0, nb0, region & ~outer)
            rim0 = row0[ids1[rim]]
            if (rim0 < 0).any():
                continue
            centre = uv0[rim0].mean(axis=0)
            off = uv0[rim0] - centre
            size = float(np.linalg.norm(off, axis=1).mean())
            # the second leg's side: the rim on a circle `hole` of its chart size about its centre, the rings
            # laid between it and the outer ring (held where the chart has it) by the same layout
            band = d1 <= rings
            r0 = row0[ids1]
            has = r0 >= 0
            has[has] = region[r0[has]]
            held = band & has & (d1 > 0)  # the band's nodes on the chart's rim stay where they are
            held[held] = outer[r0[held]]
            free = band & (d1 > 0) & ~held
            uv1 = np.zeros((n1, 2))
            uv1[has] = uv0[r0[has]]
            uv1[rim] = centre + hole * size * off / np.maximum(np.linalg.norm(off, axis=1), 1e-300)[:, None]
            need = np.zeros(n1, dtype=bool)
            need[nb1[free].ravel()] = True
            need &= ~band & ~has
            if need.any():  # across the tube (its nodes new, or on the other rim's side): at the hole's nearest point
                from scipy.spatial import cKDTree

                uv1[need] = uv1[rim[cKDTree(p1[rim]).query(p1[need])[1]]]
            uv1 = harmonic_fill(uv1, nb1, free)
            inside = np.flatnonzero(region)
            lift = LinearNDInterpolator(Delaunay(uv0[inside]), p0[inside])
            at = np.flatnonzero(band)
            x = lift(uv1[at])
            ok = np.isfinite(x).all(axis=1)
            trial[at[ok]] = x[ok]
            trial_done.append((i, rim, hole))
        return trial, trial_done

    def attempt_waist(out, i, rims, ratio, reach):
        """``out`` with a T3's two rims drawn in together, as one ring, to ``ratio`` of its size (:func:`pinched`,
        the surface within ``reach`` ring radii following): the new tunnel a waist, not yet its membranes."""
        rows = [row1[np.asarray(r, dtype=np.int64)] for r in rims]
        rows = [r[r >= 0] for r in rows]
        if len(rows) != 2 or min(len(r) for r in rows) < 3:
            return out, []
        trial = pinched(second, out, [np.concatenate(rows)], ratio=ratio, reach=reach)
        return trial, [(i, rim, ratio, "waist") for rim in rows]

    def attempt(out, i, rims, hole, rings):
        """``out`` with opening ``i``'s rims laid over their membranes (a hole ``hole``, ``rings`` rings)."""
        trial, trial_done = out.copy(), []
        rows = [row1[np.asarray(r, dtype=np.int64)] for r in rims]
        rows = [r[r >= 0] for r in rows]
        dist = [_ring_distance(nb1, r, n1, rings + 1) for r in rows]
        for k, rim in enumerate(rows):
            if len(rim) < 3:
                continue
            d1 = dist[k].copy()
            for j, other in enumerate(dist):
                if j != k:
                    d1[(other < d1) | (other == 0)] = 1 << 30  # the other rim's side
            c = p1[rim].mean(axis=0)
            _, _, vt = np.linalg.svd(p1[rim] - c, full_matrices=False)
            radius = float(np.linalg.norm(p1[rim] - c, axis=1).mean())
            disc = membrane(rim)  # this rim's membrane: the nodes merged away, reached from the rim
            d0 = np.full(n0, 1 << 30)
            kept = np.flatnonzero(~gone)
            d0[kept] = d1[row1[ids0[kept]]]
            chart = np.concatenate([np.flatnonzero(d0 <= rings + 1), np.flatnonzero(disc)])
            if not disc.any() or len(chart) < 4:
                continue
            q0 = p0[chart] - c
            flat = np.linalg.norm(np.stack([q0 @ vt[0], q0 @ vt[1]], axis=1), axis=1) / max(radius, 1e-300)
            rad0 = np.where(disc[chart], 0.5 * np.clip(flat, 0.0, 0.98), 0.5 + 0.5 * d0[chart] / (rings + 1))
            th0 = np.arctan2(q0 @ vt[1], q0 @ vt[0])
            uv0 = np.vstack([np.stack([rad0 * np.cos(th0), rad0 * np.sin(th0)], axis=1), [[0.0, 0.0]]])
            chart_points = LinearNDInterpolator(uv0, np.vstack([p0[chart], [c]]))
            band = np.flatnonzero(d1 <= rings)
            q1 = p1[band] - c
            th1 = np.arctan2(q1 @ vt[1], q1 @ vt[0])
            rad1 = 0.5 * hole + (1.0 - 0.5 * hole) * d1[band] / (rings + 1)  # the rim (chart radius 1/2) at hole
            x = chart_points(np.stack([rad1 * np.cos(th1), rad1 * np.sin(th1)], axis=1))
            ok = np.isfinite(x).all(axis=1)
            trial[band[ok]] = x[ok]
            trial_done.append((i, rim, hole))
        return trial, trial_done

    charts = OPENING_CHARTS if charts is None else charts
    opened = set()
    # every opening through the membranes' charts first, then a T3 none of them opened as a waist (the waists
    # last: one drawn in before an end is charted would leave the end's chart the waist's surface to pass)
    for stage in ([c for c in charts if c != "waist"], [c for c in charts if c == "waist"]):
        for i, rims in sorted(sides.items()):  # one opening at a time, kept where the start folds and crosses no more
            if i in opened:
                continue
            # the hole and rings asked for first, then the others of IRIS_OPENINGS (a rim whose membrane is
            # charted badly with four rings of faces may open cleanly with two, or from a larger hole)
            # (every one in polar coordinates, then every one in Tutte's layout: OPENING_CHARTS; a T3's two rims
            # drawn in together as one ring, the most drawn in first: OPENING_WAISTS)
            tries = [
                (how, h, rg)
                for how in stage
                for h, rg in (OPENING_WAISTS if how == "waist" else dict.fromkeys([(hole, rings), *IRIS_OPENINGS]))
            ]
            for how, h, rg in tries:
                how = {"tutte": attempt_tutte, "waist": attempt_waist}.get(how, attempt)
                trial, trial_done = how(out, i, rims, h, rg)
                if trial_done and no_worse(trial):
                    out, done = trial, done + trial_done
                    opened.add(i)
                    break
    return (out, done) if done else None


def _joined(first: MorphResult, second: MorphResult, goal) -> MorphResult:
    """Two morphs of one leg in turn (its iris, then on to its target) as one result: states, steps, errors."""
    states = np.concatenate([first.states, second.states[1:]])
    dist = np.concatenate([[shape_distance(x, goal) for x in first.states], second.distances[1:]])
    return MorphResult(
        states=states,
        steps=first.steps + second.steps,
        converged=second.converged,
        distance=second.distance,
        size_error=max(first.size_error, second.size_error),
        blend_error=max(first.blend_error, second.blend_error),
        recorded=np.concatenate([first.recorded, second.recorded[1:] + first.steps]),
        distances=dist,
        warnings=tuple(w for w in first.warnings + second.warnings if "not landed" not in w or w in second.warnings),
    )


class _Straight:
    """A path of straight lines from each node's start to its end (:class:`~.morph.Morph` asks ``shape(t)``)."""

    def __init__(self, start, end):
        self._a = np.asarray(start, dtype=np.float64)
        self._d = np.asarray(end, dtype=np.float64) - self._a

    def shape(self, t: float) -> np.ndarray:
        return self._a + float(min(max(t, 0.0), 1.0)) * self._d


#: States of a leg (spread over it, its most folded among them) whose crossings decide whether the iris is kept.
IRIS_CHECKS = 12


#: A leg's counts (folds of every state, crossings to a cap, the cap of its first state) are found once per
#: :func:`morph_legs` run and reused by every comparison of that leg (:class:`_Counts`; the same answers).
#: Off: each comparison counts afresh (as before).
COUNT_ONCE = True


class _Counts:
    """The counts of the legs compared in one :func:`morph_legs` run, each found once per states array.

    Crossings are kept as ``(C, v)``: :func:`_worst_states`' crossings counted to the largest cap ``C`` asked so
    far. Any cap ``c <= C`` follows from it: ``v <= C`` is every pick's exact largest count, so ``v`` if ``v <= c``
    else ``c + 1``; ``v = C + 1`` means some pick has more than ``C``, so ``c + 1``."""

    def __init__(self):
        self._legs = {}

    def entry(self, states) -> dict:
        e = self._legs.get(id(states))
        if e is None or e["states"] is not states:  # (the entry holds the array: its id is not reused meanwhile)
            e = dict(states=states, baked=np.asarray(states, dtype=np.float32).astype(np.float64))
            self._legs[id(states)] = e
        return e


def _worst_states(mesh: SimplexMesh, states, cap: int | None = None, counts: _Counts | None = None) -> tuple:
    """(most folded nodes over ``states``, most crossing pairs over :data:`IRIS_CHECKS` of them), as baked
    (float32): every state's folds (cheap), the crossings of states spread over the leg and of its most folded
    one, each counted up to past ``cap`` (default :func:`~.intersect.frames_cap` of the first) and a count past
    it given as ``cap + 1``: a count that stopped there is a lower bound that depends on the order in which the
    candidates were met, so every count past the cap is taken as the same, and two legs compare alike however
    their counts stopped. ``counts`` (:class:`_Counts`): what was counted of ``states`` before, reused."""
    from .fitting import fold_count
    from .intersect import frames_cap, mesh_self_intersections

    e = (_Counts() if counts is None else counts).entry(states)
    baked = e["baked"]
    if "folds" not in e:
        e["folds"] = [int(fold_count(mesh, x)) for x in baked]
    folds = e["folds"]
    if cap is None:
        if "first_cap" not in e:
            e["first_cap"] = frames_cap(mesh, baked[0])
        cap = e["first_cap"]
    cap = int(cap)
    if "most" in e and e["most"][0] >= cap:
        c, v = e["most"]
        return max(folds), (v if v <= cap else cap + 1)
    picks = set(np.linspace(0, len(baked) - 1, min(IRIS_CHECKS, len(baked))).round().astype(int).tolist())
    picks.add(int(np.argmax(folds)))
    most = 0
    for i in sorted(picks):
        res = mesh_self_intersections(mesh, baked[i], limit=cap, lazy=True)
        most = max(most, cap + 1 if not res.complete or res.count > cap else int(res.count))
        if most > cap:
            break
    e["most"] = (cap, most)
    return max(folds), most


def _folds(mesh: SimplexMesh, states, counts: _Counts | None = None) -> list:
    """Folded nodes of every baked state (:class:`_Counts`: found once)."""
    from .fitting import fold_count

    e = (_Counts() if counts is None else counts).entry(states)
    if "folds" not in e:
        e["folds"] = [int(fold_count(mesh, x)) for x in e["baked"]]
    return e["folds"]


def _first_cap(mesh: SimplexMesh, states, counts: _Counts | None = None) -> int:
    """:func:`~.intersect.frames_cap` of the first baked state (:class:`_Counts`: found once)."""
    from .intersect import frames_cap

    e = (_Counts() if counts is None else counts).entry(states)
    if "first_cap" not in e:
        e["first_cap"] = frames_cap(mesh, e["baked"][0])
    return e["first_cap"]


def _clean(mesh: SimplexMesh, states, counts: _Counts | None = None) -> bool:
    """Whether no baked state folds and none of :func:`_worst_states`' picks crosses itself."""
    return not any(_folds(mesh, states, counts)) and _worst_states(mesh, states, cap=0, counts=counts)[1] == 0


def _unbeatable(mesh: SimplexMesh, states, counts: _Counts | None = None) -> bool:
    """Whether no other leg between the same first and last states can be found less folded or crossed by
    :func:`_worse`: this leg's worst state (:func:`_worst_states`, crossings to its first state's cap) is no worse
    than the worse of its two ends, which every such leg has among its states and its picks."""
    from .intersect import mesh_self_intersections

    folds = _folds(mesh, states, counts)
    if max(folds) > max(folds[0], folds[-1]):
        return False
    cap = _first_cap(mesh, states, counts)
    most = _worst_states(mesh, states, cap=cap, counts=counts)[1]
    if not most:
        return True
    baked = (_Counts() if counts is None else counts).entry(states)["baked"]
    ends = []
    for x in (baked[0], baked[-1]):  # counted as _worst_states counts its picks (the same search: remembered)
        res = mesh_self_intersections(mesh, x, limit=cap, lazy=True)
        ends.append(cap + 1 if not res.complete or res.count > cap else int(res.count))
    return most <= max(ends)


def _out_of_reach(mesh: SimplexMesh, states, path, counts: _Counts | None = None) -> bool:
    """Whether smoothing ``path``'s turns (:class:`GradedPath`, the leg's path) cannot reach what is wrong with the
    leg: no star is uneven (:meth:`GradedPath.rough`: the smoothed path is the same to the bit), or the leg crosses
    itself no more than its ends do (counted as :func:`_unbeatable` counts them) and every node folded in any of
    its baked states is more than SMOOTH_TURNS_RINGS + SMOOTH_TURNS_REACH rings of edges from every uneven star."""
    from .fitting import FoldTest
    from .intersect import mesh_self_intersections

    if not isinstance(path, GradedPath) or len(path._a) != mesh.n_nodes:
        return False
    rough = path.rough()
    if not rough.any():
        return True
    cap = _first_cap(mesh, states, counts)
    most = _worst_states(mesh, states, cap=cap, counts=counts)[1]
    if most:
        baked = (_Counts() if counts is None else counts).entry(states)["baked"]
        ends = []
        for x in (baked[0], baked[-1]):
            res = mesh_self_intersections(mesh, x, limit=cap, lazy=True)
            ends.append(cap + 1 if not res.complete or res.count > cap else int(res.count))
        if most > max(ends):
            return False
    folds = _folds(mesh, states, counts)
    if not any(folds):
        return True
    test = FoldTest(mesh)
    baked = (_Counts() if counts is None else counts).entry(states)["baked"]
    folded = np.zeros(mesh.n_nodes, dtype=bool)
    for x, f in zip(baked, folds):
        if f:
            folded |= test(x)
    reach = SMOOTH_TURNS_RINGS + SMOOTH_TURNS_REACH
    near = _ring_distance(np.asarray(mesh.neighbors), np.flatnonzero(rough), mesh.n_nodes, reach + 1)
    return bool((near[folded] > reach).all())


def _worse(mesh: SimplexMesh, states, than, counts: _Counts | None = None) -> bool:
    """Whether a leg's baked states fold or cross themselves more than ``than``'s (:func:`_worst_states`),
    the crossings of both counted to the same cap (:func:`~.intersect.frames_cap` of ``than``'s first state):
    past it the two are even. A leg is never worse than itself. The folds (cheap) first: a leg that folds more
    is worse whatever its crossings, which are then not counted."""
    if max(_folds(mesh, states, counts)) > max(_folds(mesh, than, counts)):
        return True
    cap = _first_cap(mesh, than, counts)
    base = _worst_states(mesh, than, cap=cap, counts=counts)
    # counted only as far as deciding needs: past the base's count (or the cap) is worse (or even)
    new = _worst_states(mesh, states, cap=min(cap, base[1]), counts=counts)
    return new[0] > base[0] or (new[1] > base[1] and base[1] <= cap)


def morph_legs(plan, *, steps: int, every: int, hold: str, should_stop=None, on_step=None) -> LegsMorph:
    """Morph a plan's legs in turn (the genus changes between them), each leg in its own structure.

    ``hold`` is held within each leg (the volume, the area, or growing into the leg target's size);
    where holding the volume (or growing into the target's) turns a leg inside out, every leg is
    morphed again holding the area, and :attr:`LegsMorph.notes` says so. ``should_stop()`` (True:
    stop) is asked between steps; ``on_step(fraction)`` is told the progress: it never goes back,
    stays below 1 while any leg is still to be morphed (the tries that are morphed again, the even fit,
    the iris, the smoothed turns, the area held after the volume failed, widen the work still to do as
    they start) and is 1 once, at the end.
    """

    rings = closing_rings(plan) if IRIS_CLOSING else []
    opening = opening_start(plan) if IRIS_OPENING else None
    iris, turned = [], []
    shown = [0.0]  # the progress told so far: it never goes back

    def tell(fraction):
        if on_step is not None and fraction > shown[0]:
            shown[0] = fraction
            on_step(fraction)

    def run(hold):
        legs = plan.legs
        ks = leg_steps(legs, steps)
        # the steps still to morph: the planned legs not yet started (a try started beyond them widens the total)
        ahead = [sum(ks) + (ks[0] if rings else 0) + (ks[-1] if opening else 0)]
        total, done = [float(ahead[0])], [0]

        def leg(mesh, goal, k, straight=False, relative=None, smooth=0):
            # a short leg (a tunnel opening) still gets a few keys, not a jump between two
            every_k = min(int(every), max(1, k // MIN_LEG_KEYS))
            m = _leg_morph(mesh, goal, straight, relative, smooth, steps=k, record_every=every_k, hold=hold)
            last[0] = m._path
            ahead[0] = max(0, ahead[0] - k)
            total[0] = max(total[0], done[0] + k + ahead[0] + 1)  # + 1: below 1 until morph_legs returns
            while not m.done:
                if should_stop is not None and should_stop():
                    raise _Stopped()
                m.step(2)
                tell((done[0] + m.k) / total[0])
            done[0] += k
            return m.result()

        out, prev, last = [], None, [None]  # last: the path of the leg last morphed
        iris.clear()
        turned.clear()
        counts = _Counts() if COUNT_ONCE else None  # each leg's counts found once, whatever compares it
        for i, ((mesh, goal), k) in enumerate(zip(legs, ks)):
            if prev is not None:  # where the last leg ended: its target's pose and size carried over
                s, r, t = _similarity(np.asarray(prev[0], dtype=np.float64), prev[1])
                p = s * np.asarray(mesh.points, dtype=np.float64) @ r.T + t
                mesh = SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
            res, rel = leg(mesh, goal, k), None
            # the kept leg's GradedPath: its start, its steps, the iris drawn before, the path itself
            kept_from = (mesh, k, None, last[0])
            if (
                GRADED
                and RELATIVE
                and not _clean(mesh, res.states, counts)
                and not _unbeatable(mesh, res.states, counts)
            ):
                # the fit weighted by the stars' sizes keeps crowds unfolded but can fold elsewhere (a large
                # flat lid shrinking fast): where its leg is not clean, the even fit is morphed too and kept
                # where the weighted one folds or crosses more (not where the leg is no worse than its own
                # ends, which the even fit's leg starts and ends on too: it cannot be found better)
                even = leg(mesh, goal, k, relative=0.0)
                if _worse(mesh, res.states, even.states, counts):
                    res, rel = even, 0.0
                    kept_from = (mesh, k, None, last[0])
            if opening is not None and i == len(legs) - 1 and i > 0:
                # the membranes with a small hole, widened by the leg; kept where no baked state is worse
                p = s * opening[0] @ r.T + t
                small = SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
                widened = leg(small, goal, k, relative=rel)
                path = last[0]
                if not _worse(mesh, widened.states, res.states, counts):
                    res, mesh = widened, small
                    kept_from = (small, k, None, path)
                    iris.extend(
                        dict(
                            event=e,
                            nodes=rim,
                            states=[0, len(widened.states) - 1],
                            ratio=h,
                            leg=i,
                            how=(how or ["hole"])[0],
                        )
                        for e, rim, h, *how in opening[1]
                    )
            if i == 0 and rings and k >= 2:
                # each ring as far in as it draws cleanly (IRIS_RATIOS), those that do not left as they are; then,
                # where that leg is refused or not clean and the leg without the iris folds or crosses more than
                # its start, as far in as it draws no worse than that leg's worst state (IRIS_LEG_BOUND): a ring
                # that folds 2 nodes alone may leave the leg folding no more than without (halftunnel -> sphere's
                # 83-node end at 0.5: the leg 4 / 94 as without; the other two alone fold it 18). Each kept where
                # no baked state is worse than the leg kept so far, so the second only ever improves on the first.
                nodes = [n for _, n in rings]
                plain, kept, chosen = res, None, None
                for ratios in (iris_ratios(mesh, nodes), None):  # the start's bound, then the leg's
                    if ratios is None:
                        if (
                            not IRIS_LEG_BOUND
                            or _clean(mesh, plain.states, counts)
                            or (kept is not None and _clean(mesh, res.states, counts))
                        ):
                            break
                        ratios = iris_ratios(mesh, nodes, bound=_worst_states(mesh, plain.states, counts=counts))
                        if ratios == chosen or (
                            kept is not None and sum(q is not None for q in ratios) <= len(kept[0])
                        ):
                            break
                    chosen = ratios
                    drawable = [(e, n, q) for (e, n), q in zip(rings, ratios) if q is not None]
                    if not drawable:
                        continue
                    # the rings closed at frame 0 drawn in first (straight lines: the lids stay flat and apart,
                    # unseen inside the waist), then on to the target
                    via = pinched(mesh, mesh.points, [n for _, n, _ in drawable], [q for *_, q in drawable])
                    k1 = min(k - 1, max(1, int(round(IRIS_SHARE * k))))
                    drawn = leg(mesh, via, k1, straight=True)
                    mid = SimplexMesh(drawn.states[-1], mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
                    with_iris = _joined(drawn, leg(mid, goal, k - k1, relative=rel), goal)
                    path = last[0]
                    if not _worse(mesh, with_iris.states, res.states, counts):
                        res, kept = with_iris, (drawable, len(drawn.states) - 1)
                        kept_from = (mid, k - k1, drawn, path)
                if kept is not None:
                    iris.extend(dict(event=e, nodes=n, states=[0, kept[1]], ratio=q, leg=0) for e, n, q in kept[0])
            if (
                GRADED
                and SMOOTH_TURNS
                and not _clean(mesh, res.states, counts)
                and not _unbeatable(mesh, res.states, counts)
                and not _out_of_reach(mesh, res.states, kept_from[3], counts)
            ):
                # neighbouring stars turning by rotations far apart disagree most half-way (a crowd turned about
                # half a turn: eight -> torus.off's first leg); the leg kept (its weights, its iris) is morphed
                # again with their turns smoothed and kept where it folds or crosses less (not always: the cut
                # torus unrolled into its ball folds 3 nodes / 3 crossing pairs so, against 2 / 0)
                # (not where the smoothing cannot reach the leg's faults, _out_of_reach: no star turns unevenly, or
                # its only faults are folds far from every uneven star; bunny -> torus.off's second leg)
                start, k2, drawn, _ = kept_from
                smoothed = leg(start, goal, k2, relative=rel, smooth=SMOOTH_TURNS)
                if drawn is not None:
                    smoothed = _joined(drawn, smoothed, goal)
                if _worse(mesh, res.states, smoothed.states, counts):
                    res = smoothed
                    turned.append(i)
            out.append((mesh, res))
            prev = (goal, res.states[-1])
        return out

    def made(legs, hold, notes=()):
        notes = list(notes)
        drawn = {d["event"] for d in iris if d["leg"] == 0}
        if rings and not drawn:
            notes.append("the cut's or end's ring was not drawn in before its lids show: that folded or crossed more")
        elif len(drawn) < len(rings):
            notes.append(
                f"{len(rings) - len(drawn)} of {len(rings)} cut or end rings were not drawn in before their lids show:"
                " that folded or crossed the surface round them more"
            )
        if IRIS_OPENING:
            notes.extend(opening_notes(plan, iris))
        return LegsMorph(legs, hold, notes, list(iris), list(turned))

    try:
        out = made(run(hold), hold)
    except ParameterError as exc:
        # a leg whose path passes through zero volume (a handle's leg, a folded copy): no rescaling holds it,
        # the area stays positive
        text = str(exc)
        inside_out = isinstance(exc, InsideOutError)
        if hold not in ("volume", "target") or not (inside_out or "nothing to hold" in text):
            raise
        out = made(run("area"), "area", [f"holding the volume failed ({text}); the area was held instead"])
    tell(1.0)
    return out


def opening_notes(plan, iris) -> list:
    """One note for each tunnel joined or end opened between a two-leg plan's legs that :func:`morph_legs` did not
    open from a small hole (none of ``iris``' entries after the first leg names its event): it shows at once."""
    if len(plan.legs) != 2:
        return []
    opened = {d["event"] for d in iris if d["leg"] > 0}
    notes = []
    for i, ev in enumerate(plan.events):
        if ev["kind"] == "handle added" or (ev["kind"] == "end opened" and ev.get("when") == "between the legs"):
            if i not in opened:
                what = "tunnel" if ev["kind"] == "handle added" else "end"
                notes.append(
                    f"the new {what} (T step {int(ev['step'])}) was not opened from a small hole"
                    + (" or as a waist" if ev["kind"] == "handle added" else "")
                    + ": that folded or crossed more, so it opens at once"
                )
    return notes


def morph_events(plan, first: int, switches, legs=None, frame_step: int = 1) -> list:
    """:attr:`core.MorphPlan.events` with the frame each change shows at: ``frame 0`` changes at the
    bake's first frame, ``between the legs`` ones at the first frame of the leg after the change.

    With ``legs`` (the :class:`LegsMorph` baked, states ``frame_step`` frames apart), a ring drawn in
    before its lids show (:attr:`LegsMorph.iris`) adds ``drawn_in`` (its first and last frame: the
    lids show from the last), ``lid_nodes`` (how many) and ``ratio``; one opened from a small hole adds
    ``opened_over`` (the frames over which the hole widens), ``rim_nodes`` and ``ratio``."""
    iris = {}
    for d in legs.iris if legs is not None else ():
        iris.setdefault(d["event"], d)
    out = []
    for i, ev in enumerate(plan.events):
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
        if i in iris:
            d = iris[i]
            a, b = d["states"]
            at = int(first) if not d.get("leg") else int(switches[d["leg"] - 1])
            frames = [at + int(frame_step) * a, at + int(frame_step) * b]
            if d.get("leg"):
                rims = [len(x["nodes"]) for x in legs.iris if x["event"] == i]
                out[-1].update(
                    opened_over=frames, rim_nodes=rims, ratio=float(d["ratio"]), opened_as=d.get("how", "hole")
                )
            else:
                out[-1].update(drawn_in=frames, lid_nodes=len(d["nodes"]), ratio=float(d["ratio"]))
    return out


def event_text(ev: dict) -> str:
    """One change of structure in a few words: what, at which frame, where on the start (object space)."""
    where = " and ".join("(" + ", ".join(f"{x:.2f}" for x in c) + ")" for c in ev["on_start"])
    return (
        f"{ev['kind']} at frame {ev['frame']} (T step {ev['step']}, {ev['when']})"
        + (f", on the start at {where}" if where else "")
        + (f", size {ev['size']:.3g}" if ev.get("size") else "")
        + (
            f"; its ring drawn in to {ev['ratio']:g} of its size over frames {ev['drawn_in'][0]}-{ev['drawn_in'][1]},"
            + (
                # an end's lid spans A's open end from the first frame (a cut's two lie on each other, unseen)
                f" its lid ({ev['lid_nodes']} nodes) spanning it from frame {ev['drawn_in'][0]}"
                if ev["kind"] == "end closed"
                else f" the lids ({ev['lid_nodes']} nodes) showing from there"
            )
            if "drawn_in" in ev
            else ""
        )
        + (
            (
                f"; opened as a waist {ev['ratio']:g} of its rims' size (the two drawn in together)"
                if ev.get("opened_as") == "waist"
                else f"; opened from a hole {ev['ratio']:g} of its rim's size at the membrane's centre"
            )
            + f", widening over frames {ev['opened_over'][0]}-{ev['opened_over'][1]} (rims of "
            f"{' and '.join(map(str, ev['rim_nodes']))} nodes)"
            if "opened_over" in ev
            else ""
        )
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
