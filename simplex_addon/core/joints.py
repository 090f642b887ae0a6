"""Articulated joints as the paper defines them (SIMPLEX_MATH.md section 7).

A joint is two contours, one face and two vertices:

- the *moving* contour, where the surface bends (the crease);
- the *reference* contour, on the part that holds still;
- a *face* on the moving side, which says which side moves;
- two *axis vertices*: the hinge is the line through them.

The articulation angle (:func:`articulation_angle`) is the angle at the
moving contour's centre between the segments to the face's centre and to the
reference contour's centre (about 180 degrees on a straight limb). Turning
the joint by ``dtheta`` turns every node of the moving side by ``dtheta``
about the hinge line, and the moving contour by ``dtheta / 2``, so it bisects
the angle. The contour's half turn is taken about the hinge line too (its
orientation is the paper's "about its centre"; about the hinge its centre
follows the bend, which keeps the band continuous where the hinge is off the
contour's centre).

The band (the nodes between the two contours, and beyond the moving contour
as far along the surface as the reference contour lies from it) blends
between the two: each band node turns by ``w dtheta`` with ``w`` harmonic on
the band's node graph (0 at the reference contour, 1/2 at the crease, 1 where
the moving side turns rigidly). The band then keeps its shape, by one of
(``relax``):

- ``"smooth"`` (default): the ``"plane"`` solve, then made tangent to the rigid
  parts where the band meets them (:meth:`JointRig._smooth_inplace`: a
  least-squares, bi-Laplacian step that keeps the plane solution's Laplacian
  coordinates over the band and asks the ring of rigid nodes round it for
  their own, so both rings either side of each junction agree; the crease
  stays in its bisecting plane). Each band then takes the first of these that
  turns no node's normal against the motion it should follow: the smooth
  surface, the plane solve, each a fifth, two fifths... of the way to the
  blend, the blend. What still turns against is flattened locally
  (:meth:`JointRig._repair_inplace`), and what that leaves is untangled
  (:meth:`JointRig._untangle_rows`: a barrier on the nearby normals, the creases
  sliding only within their planes, so they keep bisecting; where that leaves
  a crumple, a node whose normal points against its neighbours', it is tried
  once more without adding one, kept per band past its fold bound). The repair
  keeps its best positions; within its fold bound a band still turned against
  is untangled again round what is left and from its next candidates, the best
  kept per band (:meth:`JointRig._other_starts`); a rigid part the band nearly
  covers keeps its ring still (``RIGID_KEEP``). Last, a widened band's rim rings
  are refitted tangent to the still body where that turns no more rows against
  (:meth:`JointRig._rim_inplace`, the rim pass). A band all this leaves turned
  against whose crease is far from planar (offsets from its plane past
  ``CREASE_FLAT`` of its radius: a level contour wrapping a limb, kitten tip
  12512's on the kitten's tail) is posed once more from its crease flattened
  towards that bound by ``sin^2(theta / 2)`` of its excess, and kept where it
  turns fewer rows against. Measured in
  ``benchmarks/bench_joints.py``: on a capsule the junction's kink drops from 67
  to 9 degrees at 90 degrees (core.joint_checks' ``kink_deg``), and the hand's
  folded nodes from 30 to 0 with its twelve finger flexion joints at 120 degrees;
- ``"plane"``: the Laplacian solve below with each crease held in
  the plane that bisects the angle, free to slide and shrink within it (the
  inner side of a bend must shorten, through the crease too). The crease
  bisects (measured within 1.5 degrees on the hand's fingers to 60 degrees,
  where the free solve is 5-10 degrees off) and folds no more than the free
  solve;
- ``"laplacian"``: the rest shape's Laplacian coordinates (each
  node's offset from its neighbours' mean: the discrete mean-curvature
  vector), turned with their nodes, are solved for in one sparse solve of
  the band's nodes, crease included, factorised once per rig. The crease
  comes out in the bisecting plane (measured, not imposed) but its centre
  slides into the bend (about half a radius at 60 degrees on a capsule
  whose hinge runs through the centre); holding it kinks the band. This is
  the relaxation that holds without folds where the others fold:
  ``benchmarks/bench_joints.py`` measures them side by side;
- ``"bilaplacian"``: the same coordinates fitted in least squares over the
  band and one ring around it, the crease held at its bisecting pose (exact
  bisection, a smooth join to the rigid parts; more folds than the Laplacian
  solve on the hand, see the benchmark);
- ``"none"``: the blend alone;
- ``"paper"``: the paper's kernel, ``relax_steps`` explicit steps of
  :class:`~.solver.Solver` under the rest ``(eps, phi)`` targets, everything
  but the band nailed;
- ``"star"``: the same steps under the star shape memory
  (:mod:`.shape_memory`, the rest shape with its points).

**Folds are geometry first.** :func:`fold_free_range` gives the turns past
which no relaxation can keep a band unfolded: the skin between the band's two
rigid ends must shorten, and past ``tan(theta / 2) = (L1 + L2) / (2 rho)`` (the
band's reach either side of the hinge over twice the skin's offset beyond it)
it would have to run backwards. For a band as long either side of the crease
on a round limb, that turn is also where the moving part's rim meets the
reference part's: past it the rigid parts themselves overlap.
:class:`JointRig` lists the joints whose limits go past it in ``warnings``.

``Joint.tangent`` is the paper's tangent end condition at the moving contour:
the ring of nodes either side of the crease turns with it (by exactly half the
angle) and holds, so the surface leaves the crease square to the contour's
plane and creases sharply (wrinkles), where the default leaves it free.

:class:`JointRig` precomputes regions, weights and the factorisation for a set
of joints (the live viewport update and the bake pose with it);
:func:`pose_joints` is the one-shot function.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.sparse import csr_matrix, diags
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.sparse.linalg import splu

from .contours import Contour, ContourError
from .errors import ParameterError
from .solver import RestShape, Solver, SolverParams, capture_rest_shape

__all__ = [
    "Joint",
    "JointRegions",
    "JointRig",
    "RELAX_KINDS",
    "DEFAULT_LIMITS",
    "articulation_angle",
    "axis_vertices_along",
    "fold_bound_remedy",
    "fold_bound_unknown",
    "fold_free_range",
    "joint_bone",
    "joint_regions",
    "pose_joints",
    "propose_axis_vertices",
    "hinge_candidates",
    "rim_dent",
]

RELAX_KINDS = ("smooth", "plane", "laplacian", "bilaplacian", "none", "paper", "star")
DEFAULT_LIMITS = (-2.0 * math.pi / 3.0, 2.0 * math.pi / 3.0)  # radians: the turns checked fold-free
UNTANGLE_COS = 0.5  # a node whose normal turned past 60 degrees from its neighbours' mean is a crumple
UNTANGLE_STEPS = 20
RIM_BULGE = 1.0  # a widened band's weight profile at its rim (_rim_profile)
MIX_STEPS = (0.2, 0.4, 0.6, 0.8)  # relax="smooth": the candidates between a band's solve and its blend
REPAIR_PASSES = 6  # relax="smooth": passes of the local repair of what still turns against
REPAIR_RINGS = 2  # rings round the repaired nodes' neighbours in its first pass
CREASE_PASSES = 6  # relax="smooth": passes of the crease polygon's smoothing within its plane
UNTANGLE_ROW_STEPS = 400  # relax="smooth": the most descent steps of the untangling of what the repair leaves
UNTANGLE_ROW_STALL = 60  # ... which stops when the fewest rows turned against has not fallen for this many steps
UNTANGLE_ROW_SETTLE = 20  # ... and this many steps after none is (the barrier's margin grows)
UNTANGLE_ROW_RINGS = 2  # rings round the untangled rows' neighbours that may move
UNTANGLE_ROW_MARGIN = 0.15  # the barrier weighs rows whose normal is within asin(0.15) ~ 9 deg of turning against
UNTANGLE_ROW_STEP = 0.1  # the largest move a step, in the moving node's shortest edges
UNTANGLE_RESTARTS = 2  # relax="smooth": the untangling started again round what it left, while it clears more
CANDIDATE_STARTS = 3  # relax="smooth": the further candidates a band still turned against is repaired from
CREASE_RETRY = True  # relax="smooth": a band still turned against is repaired once more, its crease movable
CREASE_TILT = 1.0  # degrees: ... and kept only where its crease's plane turns no further than this (it bisects)
RIGID_KEEP = 4  # relax="smooth": a rigid part this big with fewer nodes off the band's ring keeps its ring still
RIM_RINGS = (2, 4, 8)  # relax="smooth": the widths (rings of a widened band's fixed half) the rim pass tries
RIM_RESET = True  # relax="smooth": the rim pass also tries the still ring where the repair left it
RIM_PASS = True  # relax="smooth": a widened band's rim made tangent to the still body (JointRig._rim_inplace)
CREASE_FLAT = 0.5  # relax="smooth": a band left turned against whose crease strays from its plane past this many
# of its radii is posed again with the excess flattened by sin^2(theta / 2) (JointRig._smooth_inplace); None: never


def _candidates(smooth, plane, blend) -> list:
    """A band's candidate surfaces in the order tried, as ``(x0, x1, t)`` (``x0`` moved ``t`` of the way to
    ``x1``): the smooth surface, the plane solve, then towards the blend from either a fifth of the way at a
    time, and the blend (None: no blend, the first two only)."""
    cands = [(smooth, None, 0.0), (plane, None, 0.0)]
    if blend is not None:
        for t in MIX_STEPS:
            cands += [(smooth, blend, t), (plane, blend, t)]
        cands.append((blend, None, 0.0))
    return cands


def _nodes(c) -> np.ndarray:
    return np.asarray(c.nodes if isinstance(c, Contour) else c, dtype=np.int64)


@dataclass(frozen=True)
class Joint:
    """A hinge between two parts of a simplex mesh (the paper's five items).

    Attributes
    ----------
    moving : Contour
        The crease: turns by half the joint's angle.
    reference : Contour
        On the part that holds still; bounds the band on that side.
    face : int or None
        A face of the moving side (it says which side moves). ``None``: the
        side beyond the moving contour, away from the reference one.
    axis_vertices : (int, int)
        The hinge is the line through these two nodes (current positions, so
        a joint further along a chain has its hinge carried by the ones before).
    limits : (float, float)
        Lowest and highest turn (radians); poses are clamped to them.
    name : str
    tangent : bool
        Tangent end condition at the moving contour (a sharp crease).
    widen : float
        How far the band reaches past the reference contour into the fixed side, as a fraction of
        the band's length between the two contours (0, the default: the paper's band, bounded by
        the reference contour). A wider band lets the limb's root take part of the bend where the
        band alone folds (:func:`~.joint_range.propose_measured_axis` tries it when no hinge
        clears the limits); the reference contour's nodes then move too. On a widened band the
        weights of its fixed half fall to 0 with zero slope at the rim (:func:`_rim_profile`), so
        it meets the body without a dent (:func:`rim_dent`); widen 0 keeps the harmonic weights.

    Notes
    -----
    The former signature ``Joint(moving, reference, axis_nodes, name)`` still
    works (with a :class:`DeprecationWarning`): a pair in third place is read
    as the axis vertices.
    """

    moving: Contour
    reference: Contour
    face: int | None = None
    axis_vertices: tuple | None = None
    limits: tuple = DEFAULT_LIMITS
    name: str = "joint"
    tangent: bool = False
    widen: float = 0.0

    def __post_init__(self):
        face, axis = self.face, self.axis_vertices
        if face is not None and not isinstance(face, (int, np.integer)) and np.size(face) == 2:
            warnings.warn(
                "Joint(moving, reference, axis_nodes, name) is deprecated: use "
                "Joint(moving, reference, face, axis_vertices=(a, b), name=...)",
                DeprecationWarning,
                stacklevel=3,
            )
            if isinstance(axis, str):
                object.__setattr__(self, "name", axis)
            axis, face = face, None
        if axis is None or np.size(axis) != 2:
            raise ParameterError(f"joint {self.name!r}: axis_vertices must be two node indices; got {axis!r}")
        object.__setattr__(self, "axis_vertices", (int(axis[0]), int(axis[1])))
        object.__setattr__(self, "face", None if face is None else int(face))
        lo, hi = (float(x) for x in self.limits)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
            raise ParameterError(f"joint {self.name!r}: limits must be finite with low <= high; got {lo}, {hi}")
        object.__setattr__(self, "limits", (lo, hi))
        widen = float(self.widen)
        if not (np.isfinite(widen) and widen >= 0):
            raise ParameterError(f"joint {self.name!r}: widen must be a number >= 0; got {self.widen!r}")
        object.__setattr__(self, "widen", widen)
        for key in ("moving", "reference"):
            c = getattr(self, key)
            if not isinstance(c, Contour):
                object.__setattr__(self, key, Contour(np.asarray(c)))

    @property
    def axis_nodes(self) -> tuple:
        """Deprecated name of :attr:`axis_vertices`."""
        return self.axis_vertices


@dataclass(frozen=True)
class JointRegions:
    """Which nodes a joint turns and relaxes.

    Attributes
    ----------
    moving_side : (n,) bool
        The moving side (the moving contour excluded).
    crease : (l,) int
        The moving contour's nodes (turned by half the angle).
    band : (n,) bool
        Blended and relaxed: between the two contours, the moving contour,
        and as many rings beyond it.
    weights : (n,) float64
        Fraction of the turn each node takes: 0 on the fixed side, harmonic in
        the band, 1/2 on the crease, 1 on the moving side beyond the band.
    held : (n,) bool
        Band nodes held at their blended pose (the crease; with the tangent
        condition the rings either side too).
    """

    moving_side: np.ndarray
    crease: np.ndarray
    band: np.ndarray
    weights: np.ndarray = field(default=None)
    held: np.ndarray = field(default=None)


def _graph(nb: np.ndarray, keep: np.ndarray | None = None) -> csr_matrix:
    n = len(nb)
    i = np.repeat(np.arange(n), 3)
    j = nb.ravel()
    if keep is not None:
        ok = keep[i] & keep[j]
        i, j = i[ok], j[ok]
    return csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))


def _face_nodes(mesh, f: int) -> np.ndarray:
    off = mesh.face_offsets
    return np.asarray(mesh.face_vertices[off[f] : off[f + 1]], dtype=np.int64)


def _cross(a, b) -> np.ndarray:
    """``np.cross`` over the last axis (length 3), without its axis juggling (a tenth of the time
    on the few-node arrays a pose makes by the hundred)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _spd_lu(m):
    """``splu`` of a symmetric positive definite matrix: a symmetric ordering (minimum degree on
    ``M + M^T``) and diagonal pivots, fewer fill-ins than the default column ordering (the smooth
    relaxation's factor at 80k nodes: 1.74M -> 1.29M entries, its back substitution faster by as much)."""
    return splu(m.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})


def _harmonic(nb: np.ndarray, free: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` with its ``free`` entries replaced by the graph-harmonic interpolation of the rest."""
    out = values.astype(np.float64).copy()
    idx = np.flatnonzero(free)
    if not len(idx):
        return out
    n = len(nb)
    col = np.full(n, -1, dtype=np.int64)
    col[idx] = np.arange(len(idx))
    rows = np.repeat(np.arange(len(idx)), 3)
    nbr = nb[idx].ravel()
    inside = col[nbr] >= 0
    a = csr_matrix((np.full(int(inside.sum()), -1.0), (rows[inside], col[nbr[inside]])), shape=(len(idx),) * 2)
    a = a + diags(np.full(len(idx), 3.0))
    rhs = np.bincount(rows[~inside], weights=out[nbr[~inside]], minlength=len(idx))
    out[idx] = splu(a.tocsc()).solve(rhs)
    return out


def joint_regions(mesh, joint: Joint) -> JointRegions:
    """Split the mesh by the joint's two contours; the band's blend weights.

    Raises
    ------
    ContourError
        The contours share nodes, do not cut the mesh into a moving side, a
        band between them and a fixed side, or the face is not on the moving side.
    ParameterError
        Axis vertices that are not two different nodes of the mesh, or a face
        that is not a face of the mesh.
    """
    n = mesh.n_nodes
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    m, r = _nodes(joint.moving), _nodes(joint.reference)
    a, b = joint.axis_vertices
    if a == b or not (0 <= a < n and 0 <= b < n):
        raise ParameterError(
            f"joint {joint.name!r}: axis vertices must be two different nodes of [0, {n}); got {a}, {b}"
        )
    if np.intersect1d(m, r).size:
        raise ContourError(f"joint {joint.name!r}: its moving and reference contours share nodes")
    barrier = np.zeros(n, dtype=bool)
    barrier[m] = barrier[r] = True
    _, lab = connected_components(_graph(nb, ~barrier), directed=False)
    lab = np.where(barrier, -1, lab)

    def touching(nodes):
        near = nb[nodes].ravel()
        return set(np.unique(lab[near[~barrier[near]]]).tolist())

    at_m, at_r = touching(m), touching(r)
    between = at_m & at_r
    beyond_m = at_m - at_r
    if joint.face is not None:
        n_faces = len(mesh.face_offsets) - 1
        if not 0 <= joint.face < n_faces:
            raise ParameterError(
                f"joint {joint.name!r}: face {joint.face} is not a face of the mesh (it has {n_faces})"
            )
        fl = set(np.unique(lab[_face_nodes(mesh, joint.face)]).tolist()) - {-1}
        side_labels = fl & beyond_m
        if not side_labels:
            where = "between the contours" if fl & between else "on the reference side"
            raise ContourError(
                f"joint {joint.name!r}: face {joint.face} lies {where}, not on the moving side "
                "(beyond the moving contour, away from the reference one)"
            )
        chosen = side_labels
    else:
        chosen = beyond_m
    inside = np.isin(lab, list(between))
    # a moving contour that zigzags can touch itself and enclose a pocket of a node or two that
    # only it bounds: a part beyond it that is not the moving side. Held at rest while the crease
    # round it turns by half the angle, the pocket would be a dent a third of an edge deep (the
    # 40k hand's ring.end at 35 degrees). The moving side is the face's part (without a face, the
    # largest); smaller parts beyond the crease alone, together fewer nodes than the band between
    # the contours, are pockets: they join the moving side, so the band takes them in below.
    sizes = {s: int(np.count_nonzero(lab == s)) for s in beyond_m}
    main = max(chosen, key=sizes.get) if chosen else None
    pockets = beyond_m - {main}
    if sum(sizes[s] for s in pockets) >= np.count_nonzero(inside):
        pockets = set()  # not pockets: a face keeps its part, without one this is ambiguous
    if main is None or not between or not (chosen - {main}) <= pockets:
        raise ContourError(
            f"joint {joint.name!r}: the contours must cut the mesh into three parts (beyond the moving "
            f"contour, between the two, beyond the reference one); found {len(chosen)} part(s) beyond "
            f"the moving contour and {len(between)} between"
        )
    side = np.isin(lab, [main, *pockets])
    band = inside | barrier
    band[r] = False
    # beyond the crease the band reaches as far (along the surface) as the reference contour lies
    # from it, so the crease sits halfway along the band and a free band bends evenly either side
    # (a crease off the band's middle tilts towards the shorter half and stops bisecting); at least
    # one ring
    e = np.asarray(mesh.edges, dtype=np.int64)
    lengths = np.linalg.norm(mesh.points[e[:, 0]] - mesh.points[e[:, 1]], axis=1)
    graph = csr_matrix((lengths, (e[:, 0], e[:, 1])), shape=(n, n))
    reach = dijkstra(graph, directed=False, indices=m, min_only=True)
    length = float(np.mean(reach[r]))  # the band's length between the contours
    band |= side & (reach < length)
    if joint.widen > 0:
        # the band widened past the reference contour into the fixed side, by ``widen`` of its length
        # (along the fixed side's surface): the deformation takes more of the limb's root, where the
        # band between the contours cannot absorb the angle (bench_joints table 9). The crease keeps
        # its reach on the moving side: widening that side too folds sooner (bunny tip 308 at
        # widen 0.5 both ways folds from 75 deg, the reference side alone none to 120).
        # the fixed side within the joint's own piece of the mesh: another piece (a teapot's lid, a
        # scan's fragments) holds still whatever the band does, and a piece the band took in would
        # have no rim to blend from (bun_zipper_res4: the harmonic weights' factor was singular)
        _, whole = connected_components(_graph(nb), directed=False)
        fixed = ~side & ~inside & ~barrier & (whole == whole[m[0]])
        keep = fixed.copy()
        keep[r] = True
        ee = e[keep[e[:, 0]] & keep[e[:, 1]]]
        w_e = np.linalg.norm(mesh.points[ee[:, 0]] - mesh.points[ee[:, 1]], axis=1)
        rr = dijkstra(csr_matrix((w_e, (ee[:, 0], ee[:, 1])), shape=(n, n)), directed=False, indices=r, min_only=True)
        wide = fixed & (rr < joint.widen * length)
        if not (fixed & ~wide).any():
            raise ContourError(
                f"joint {joint.name!r}: widened by {joint.widen:g} of its band's length, the band would take "
                f"the whole fixed side ({int(fixed.sum())} nodes): nothing would hold still"
            )
        band |= wide
        band[r] = True
        # fixed nodes the widened band encloses (a wiggly reference contour's bays) join it: held
        # at rest in the middle of the blend they would be dents
        still = fixed & ~band
        _, piece = connected_components(_graph(nb, still), directed=False)
        band |= still & (piece != int(np.bincount(piece[still]).argmax()))
    band[np.unique(nb[m].ravel())[side[np.unique(nb[m].ravel())]]] = True
    # on an irregular mesh the reach test can leave islands of a node or two beyond the crease
    # that the band encloses: they would turn with the whole moving part in the middle of the
    # blend (a spike). The moving part is the largest piece left; the islands join the band.
    rigid = side & ~band
    if rigid.any():
        _, piece = connected_components(_graph(nb, rigid), directed=False)
        main = int(np.bincount(piece[rigid]).argmax())
        band |= rigid & (piece != main)
    held = np.zeros(n, dtype=bool)
    held[m] = True
    if joint.tangent:
        ring = np.unique(nb[m].ravel())
        held[ring[band[ring]]] = True
    values = np.where(side & ~band, 1.0, 0.0)
    values[held] = 0.5
    weights = _harmonic(nb, band & ~held, values)
    if joint.widen > 0:
        weights = _rim_profile(weights, band & ~side & ~held, float(np.mean(weights[r])))
    return JointRegions(side, m, band, weights, held)


def _rim_profile(weights, fixed_half, level: float) -> np.ndarray:
    """A widened band's weights reshaped below ``level`` to fall to 0 with zero slope at the rim.

    ``fixed_half``: the band's nodes on the fixed side (weights in [0, 1/2]); ``level``: the
    reference contour's mean weight, so the part reshaped is the widened one (with the end of the
    band between the contours where the contour's weights dip below it). There
    ``w' = level g(w / level)``, ``g(s) = 2 s^2 - s^3 + b s^2 (1 - s)^2`` with ``b = RIM_BULGE``:
    ``g(0) = g'(0) = 0`` (the rim), ``g(1) = g'(1) = 1`` (continuous in value and slope at
    ``level``; above it the harmonic weights are kept), and ``b`` lifts the middle back towards
    the harmonic share (its mean over ``s`` is ``5/12 + b/30``).

    A harmonic weight meets the fixed side at a slope, so each rim node turns by ``w theta`` about
    the hinge while its still neighbour does not: a kink of ``theta |grad w| rho`` at a lever arm
    ``rho``. The paper's band ends near the hinge; a widened one ends on the body (1.3 limb radii
    out on bunny's ear, where that kink was a one-ring dent: 3 rim nodes turned 66-114 deg at 120).
    """
    out = weights.copy()
    if not level > 0:
        return out
    sel = fixed_half & (out < level)
    t = np.clip(out[sel] / level, 0.0, 1.0)
    out[sel] = level * (t * t * (2.0 - t) + RIM_BULGE * t * t * (1.0 - t) ** 2)
    return out


def _bend_at(p, nb, idx) -> np.ndarray:
    """Degrees between each of ``idx``'s normal (its neighbour triangle's) and its neighbours' mean normal."""
    n = _normals_at(p, nb, np.concatenate([idx[:, None], nb[idx]], axis=1))  # (k, 4, 3)
    mean = n[:, 1:].sum(axis=1)
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n[:, 0], mean), -1.0, 1.0)))


def _rest_variation(p0, nb, idx, bend) -> np.ndarray:
    """The surface's own variation round each of ``idx`` at rest: the largest bend (:func:`_bend_at`;
    ``bend``, idx's own) of the node and the nodes within two rings of it."""
    if not len(idx):
        return np.zeros(0)
    at = np.zeros(len(nb))
    near = np.unique(nb[nb[idx]].ravel())
    at[near] = _bend_at(p0, nb, near)
    two = nb[nb[idx]].reshape(len(idx), -1)
    return np.maximum(bend, np.maximum(at[nb[idx]].max(axis=1), at[two].max(axis=1)))


def rim_dent(mesh, posed_points, regions, rest_points=None, over: float = 30.0) -> list:
    """How sharply each band's fixed rim bends, posed against rest: a dent the fold checks miss.

    The rim is the band's nodes on the fixed side next to a still node (neither band nor moving
    side), with those still nodes. A node's bend is the angle between its normal (its neighbour
    triangle's) and its neighbours' mean normal; its dent, the bend posed less the bend at rest
    (a turn relative to its neighbours, independent of where the part moved). A fold check that
    compares a node with its region's motion does not see a rim node turned 114 deg beside still
    neighbours, as long as its turn stays within 90 deg of the halfway motion it is held to.

    Returns
    -------
    list of dict, one per region: ``dent_deg`` the largest dent over the rim, ``n_dented`` the rim
    nodes dented more than ``over`` degrees, ``n_rim`` the rim's nodes; ``n_rough`` the rim nodes
    dented more than the surface's own variation there (the largest rest bend within two rings of
    the node: a dent no larger than that is as smooth as the unposed surface), ``rest_deg`` the
    largest rest bend over the rim.
    """
    nb = np.asarray(mesh.neighbors)
    p1 = np.asarray(posed_points, dtype=np.float64)
    p0 = mesh.points if rest_points is None else np.asarray(rest_points, dtype=np.float64)

    out = []
    for reg in regions:
        still = ~reg.band & ~reg.moving_side
        rim = (reg.band & ~reg.moving_side & still[nb].any(axis=1)) | (still & reg.band[nb].any(axis=1))
        idx = np.flatnonzero(rim)
        b0 = _bend_at(p0, nb, idx) if len(idx) else np.zeros(0)
        d = _bend_at(p1, nb, idx) - b0 if len(idx) else np.zeros(0)
        local = _rest_variation(p0, nb, idx, b0)
        out.append(
            {
                "dent_deg": float(d.max(initial=0.0)),
                "n_dented": int((d > over).sum()),
                "n_rim": len(idx),
                "n_rough": int((d > local).sum()),
                "rest_deg": float(b0.max(initial=0.0)),
            }
        )
    return out


def _rotate(points, origin, u, angles):
    """Rodrigues: ``points`` turned about the line ``origin + t u`` by per-point ``angles``."""
    v = points - origin
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    return origin + v * c + _cross(u, v) * s + np.outer(v @ u, u) * (1.0 - c)


def _rotate_vectors(v, u, angles):
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    return v * c + _cross(u, v) * s + np.outer(v @ u, u) * (1.0 - c)


def _class_rotations(shares, angles, axes) -> np.ndarray:
    """(c, 3, 3): for each row of ``shares`` (its share of each joint's turn), the joints' turns
    by those shares about their hinge directions, composed in the order of ``axes`` ((joint, u)
    pairs, the order :meth:`JointRig.pose` turns them)."""
    m = np.broadcast_to(np.eye(3), (len(shares), 3, 3)).copy()
    for k, u in axes:
        t = angles[k] * shares[:, k]
        if not np.any(t):
            continue
        c, s = np.cos(t)[:, None, None], np.sin(t)[:, None, None]
        ux = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
        r = c * np.eye(3) + s * ux + (1.0 - c) * np.outer(u, u)
        m = r @ m
    return m


def _sharpness_at(p, nb, nodes) -> np.ndarray:
    """Cosine between each of ``nodes``' normal and its neighbours' mean normal (neighbour triangles)."""
    ring = np.concatenate([nodes[:, None], nb[nodes]], axis=1)  # (k, 4): the node, then its neighbours
    q = nb[ring]  # (k, 4, 3): their neighbour triangles
    p0 = p[q[:, :, 0]]
    x = _cross(p[q[:, :, 1]] - p0, p[q[:, :, 2]] - p0)
    x /= np.maximum(np.linalg.norm(x, axis=2, keepdims=True), 1e-300)
    return np.einsum("ij,ij->i", x[:, 0], x[:, 1:].sum(axis=1)) / 3.0


def _normals_at(p, nb, nodes) -> np.ndarray:
    """Unit normals of the neighbour triangles of ``nodes`` (any shape) at positions ``p``."""
    q = nb[nodes]
    x = _cross(p[q[..., 1]] - p[q[..., 0]], p[q[..., 2]] - p[q[..., 0]])
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)


def _newell(points, nodes) -> np.ndarray:
    q = points[nodes]
    c = q.mean(axis=0)
    nrm = _cross(q - c, np.roll(q, -1, axis=0) - c).sum(axis=0)
    return nrm / np.linalg.norm(nrm)


def _crease_frames(p, creases, cache) -> np.ndarray:
    """(k, 3, 3): :func:`_frame` of each crease's :func:`_newell` normal (the identity where a
    crease is None), all at once; ``cache`` keeps the index arrays between poses."""
    if "nodes" not in cache:
        some = [np.asarray(cr, dtype=np.int64) for cr in creases if cr is not None]
        cache["which"] = np.array([k for k, cr in enumerate(creases) if cr is not None], dtype=np.int64)
        cache["nodes"] = np.concatenate(some) if some else np.zeros(0, dtype=np.int64)
        cache["next"] = np.concatenate([np.roll(cr, -1) for cr in some]) if some else cache["nodes"]
        cache["seg"] = np.repeat(np.arange(len(some)), [len(cr) for cr in some]).astype(np.int64)
        cache["count"] = np.array([len(cr) for cr in some], dtype=np.float64)
    q = np.broadcast_to(np.eye(3), (len(creases), 3, 3)).copy()
    which = cache["which"]
    if not len(which):
        return q
    seg, k = cache["seg"], len(which)
    pts, nxt = p[cache["nodes"]], p[cache["next"]]
    c = np.stack([np.bincount(seg, weights=pts[:, i], minlength=k) for i in range(3)], axis=1) / cache["count"][:, None]
    x = _cross(pts - c[seg], nxt - c[seg])
    nrm = np.stack([np.bincount(seg, weights=x[:, i], minlength=k) for i in range(3)], axis=1)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    a = np.where(np.abs(nrm[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    ex = _cross(a, nrm)
    ex /= np.linalg.norm(ex, axis=1, keepdims=True)
    q[which] = np.stack([ex, _cross(nrm, ex), nrm], axis=1)
    return q


def _frame(normal) -> np.ndarray:
    """(3, 3) rows: an orthonormal frame whose third row is ``normal`` (a unit vector)."""
    a = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = _cross(a, normal)
    x /= np.linalg.norm(x)
    return np.stack([x, _cross(normal, x), normal])


def articulation_angle(mesh, joint: Joint, points=None, regions: JointRegions | None = None) -> float:
    """The paper's articulation angle (radians, in [0, pi]).

    The angle at the moving contour's centre between the segments to the
    face's centre and to the reference contour's centre. A joint without a
    face uses the centroid of its moving side instead.
    """
    p = np.asarray(mesh.points if points is None else points, dtype=np.float64)
    cm = p[_nodes(joint.moving)].mean(axis=0)
    cr = p[_nodes(joint.reference)].mean(axis=0)
    if joint.face is not None:
        cf = p[_face_nodes(mesh, joint.face)].mean(axis=0)
    else:
        reg = joint_regions(mesh, joint) if regions is None else regions
        cf = p[reg.moving_side].mean(axis=0)
    x, y = cf - cm, cr - cm
    return float(math.atan2(np.linalg.norm(_cross(x, y)), float(x @ y)))


def fold_free_range(
    mesh, joint: Joint, regions: JointRegions | None = None, points=None, parts: bool = False, every_chord: bool = False
) -> tuple:
    """The turns (radians, low < 0 < high) beyond which no band can bend without folding.

    In the bending plane (square to the hinge ``u``, through the hinge point ``H``), with ``e``
    the limb's direction (the crease's normal made square to ``u``) and ``b = u x e`` the way a
    positive turn bends it, let the band reach ``L1`` from the hinge towards the reference
    contour and ``L2`` towards the moving side (along ``e``), and let the skin lie up to ``rho``
    beyond the hinge towards ``b``. The band's ends are rigid: ``A = H - L1 e + rho b`` holds
    still and ``B = H + R(theta) (L2 e + rho b)`` turns with the moving side. A band node is
    folded when its normal turns against the halfway motion ``R(theta / 2)``, that is when the
    tangent of the skin's line from ``A`` to ``B`` turns against ``h = R(theta / 2) e``. Along a
    fold-free line every tangent has ``t . h >= 0``, so ``(B - A) . h >= 0``:

        ``(B - A) . h = (L1 + L2) cos(theta / 2) - 2 rho sin(theta / 2)``,

    which is negative for ``tan(theta / 2) > (L1 + L2) / (2 rho)``, whatever relaxes the band (and
    the same with the other side's ``rho`` for negative turns). The inner side of a bend must
    shorten from ``L1 + L2`` to ``|B - A|``; past that bound it would have to turn back. A hinge at
    the skin (``rho <= 0``) has no bound.

    This is proved for a round, straight limb (rest normals along ``b`` on the inner skin, the
    same section at both ends) whose sections keep their normals on their outer side (a skin
    that tucks sideways is not covered), and for a continuous surface. On the issue's capsule
    the round-limb value ``2 atan(0.6) = 62`` degrees holds (no fold at 60, 31 nodes at 64); the
    discrete reach gives 58 here (56 with the halves below). On a tapered limb it is an estimate: every joint of
    ``examples/hand.py`` turns 5 degrees past its bound towards the palm without a fold. Near
    the bound a discrete band has slivers (``benchmarks/bench_joints.py`` measures how close
    each relaxation gets).

    The crease is held at half the turn, so each half of the band must bend by itself: the
    same argument, section by section along the hinge, on the skin from the reference contour
    to the crease, along its own rest chord (:func:`_half_range`). It binds where that half is
    short under a high skin: blub's tip 7181 has 129 degrees from the whole band's reach, 105.5
    from its reference half, and folds 0 nodes at 105 and 62 at 110 with that hinge.

    A band whose rim lies past the crease along the limb (a level contour across a short,
    conical leg that reaches round its side beyond the crease's plane) is bounded further by
    its backward chords (:func:`_chord_range`): on spot's hind legs the reach gives 127 and 129
    degrees, the chords 72 (with the hinge proposed for them), and they fold 1 and 3 nodes at 90
    (5 and 6 before the repair kept its best positions; ``bench_joints.py --quick --only limbs``).

    Returns
    -------
    (float, float)
        ``(-2 atan((L1 + L2) / (2 rho_-)), 2 atan((L1 + L2) / (2 rho_+)))`` (``rho_1 + rho_2``, the
        reference contour's and the moving rim's heights, for ``2 rho`` where larger), each ``pi`` in size
        where the skin does not reach beyond the hinge or where the reference contour's centre
        does not lie behind the crease's along the limb (no straight limb: the chords alone
        bound it), the halves' range (:func:`_half_range`) where narrower, or the chords' range
        where narrower;
        with ``parts``, the two ranges ``((lo, hi), (chord_lo, chord_hi))``. With ``every_chord``
        the chords count every backward pair, not only those whose ends' skin runs in the bending
        plane (:func:`_chord_range`): the stricter ranking :func:`propose_axis_vertices` uses.
    """
    p = np.asarray(mesh.points if points is None else points, dtype=np.float64)
    reg = joint_regions(mesh, joint) if regions is None else regions
    a, b = joint.axis_vertices
    u, e = _limb_frame(p, joint, reg)
    crease = np.asarray(reg.crease, dtype=np.int64)
    bend = _cross(u, e)
    h = p[a]
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    outer = reg.band & reg.moving_side & (~reg.band[nb]).any(axis=1)
    l1 = float(np.mean((h - p[_nodes(joint.reference)]) @ e))
    l2 = float(np.mean((p[outer] - h) @ e)) if outer.any() else float(np.max((p[reg.band] - h) @ e))
    y = (p[crease] - h) @ bend
    reach = max(l1 + l2, 0.0)
    # the band's two rigid ends at their own heights (rho_1 + rho_2, the reference contour's and
    # the moving rim's) where they stand higher than the crease's 2 rho: a limb that widens away
    # from the crease (the armadillo's tip 6969 at 27.6k with its old hinge 4616-10793: 2 rho gave
    # 129 degrees, the ends 110; its bound is now 105.5 (the halves), and it folds 2 / 11 / 21
    # nodes at 110 / 115 / 120, re-measured at the repair's best-kept positions)
    yr = (p[_nodes(joint.reference)] - h) @ bend
    yo = (p[outer] - h) @ bend if outer.any() else y
    top = max(2.0 * float(y.max()), float(yr.max() + yo.max()))
    bottom = max(-2.0 * float(y.min()), -float(yr.min() + yo.min()))
    hi = 2.0 * math.atan2(reach, top) if y.max() > 0 else math.pi
    lo = -2.0 * math.atan2(reach, bottom) if y.min() < 0 else -math.pi
    # the crease is held at half the turn, so each half of the band must bend by itself: section
    # by section along the hinge, the skin from the reference contour to the crease, and from
    # the crease to the moving rim (blub's tip 7181 with its old hinge 13403-13193: the reach gives
    # 129 degrees, its reference half 105.5 where its inner skin stands high over a short half, and
    # it folds 0 nodes at 105 and 62 at 110, re-measured)
    s_lo, s_hi = _half_range(p, h, u, e, crease, _nodes(joint.reference), np.flatnonzero(outer), nb)
    lo, hi = max(lo, s_lo), min(hi, s_hi)
    if _reference_ahead(p, joint, reg, e):
        # the reference contour does not lie behind the crease along the limb (it loops round
        # another part beside or ahead of it): there is no straight limb from A to the crease, the
        # reach argument says nothing (its L1 + L2 <= 0 gave a bound of 0 degrees on joints that
        # fold 0 at 30-120). The halves still bound it where, section by section, the reference
        # contour's top lies behind the crease's (they use forward chords only): fertility's tip
        # 739, 55 degrees with its old hinge, folds 0 at 65 and 23 at 75. Elsewhere only the chords
        lo, hi = s_lo, s_hi
    c_lo, c_hi = _chord_range(
        p, h, u, e, crease, _nodes(joint.reference), np.flatnonzero(outer), None if every_chord else nb
    )
    if parts:
        return (lo, hi), (c_lo, c_hi)
    return max(lo, c_lo), min(hi, c_hi)


MOVING_HALF = False  # _half_range tests the crease-to-rim half too


def _half_range(p, h, u, e, crease, fixed, moved, nb) -> tuple:
    """The turns (radians) within which each half of the band can bend by itself, section by section.

    The crease is held at half the turn, so the two halves of the band cannot share the turn as
    :func:`fold_free_range`'s reach lets them: the skin from the reference contour (still) to
    the crease (turned by ``x = theta / 2``), and from the crease to the moving rim (turned by
    ``2 x``), must each bend without turning against the halfway motion ``R(x)``. Cut the band
    by slabs square to the hinge ``u`` (a crease edge wide); in each take the skin's top (the
    greatest height along ``b = u x e``, the inner side of a positive turn) on the reference
    contour ``A``, on the crease ``C`` and on the moving rim ``B``; the bottoms for negative
    turns. A half from ``P`` (turned by ``k0 x``) to ``Q`` (by ``k1 x``) whose skin runs along
    its rest chord ``d0 = Q - P`` (its rest tangents along ``d0``, its rest normals square to it)
    has a tangent turned against ``R(x) d0``, so a node folded against the halfway motion, once

        ``(R(k1 x) Q - R(k0 x) P) . R(x) d0 = Q . R((1 - k1) x) d0 - P . R((1 - k0) x) d0 < 0``,

    whatever relaxes it (the skin's tangents average to its chord). With ``d0`` along ``e`` the
    two halves add up to the reach's ``(L1 + L2) cos x - (rho_1 + rho_2) sin x``. It is the
    chords' test of :func:`_chord_range` on the forward chords, each end paired with the other's
    top in its section, not with its nearest node (which bounds the hand's little.end at 81
    degrees, fold-free to 100). The chord is taken in 3D: its part along the hinge, which no
    turn moves, adds ``|d0 . u|^2``. Only the sections whose tops lie where the skin runs in
    the section's plane (their rest normal nearer to that plane than to ``u``) and does not
    face away from the bend (``n . b > -|n . e|``, so a wall of the reference contour facing
    back along the limb counts, as on fertility's tip 739) are used: elsewhere a section's top
    is the limb's side, and the skin need not run in the section's plane; chords that run
    backwards at rest are :func:`_chord_range`'s.

    Only the reference half is used (``MOVING_HALF`` False): the moving half's test, as valid,
    keeps the hand's 20 bounds above their limits too, but moves six of its proposed hinges, one
    of which (middle.middle, by one node) bisects the fist's crease 1.76 degrees off (the tests
    ask 1.5); it is left for when the hinge proposal is less sensitive.

    Returns
    -------
    (float, float)
        ``-pi`` and ``pi`` where no section binds; by steps of ``CHORD_STEP``.
    """
    ends3 = [np.asarray(x, dtype=np.int64) for x in (fixed, crease, moved)]
    if any(len(x) == 0 for x in ends3):
        return -math.pi, math.pi
    crease = ends3[1]
    width = float(np.linalg.norm(p[nb[crease, 0]] - p[crease], axis=1).mean())
    bend = _cross(u, e)
    nrm = []
    for x in ends3:
        w = _cross(p[nb[x, 1]] - p[nb[x, 0]], p[nb[x, 2]] - p[nb[x, 0]])
        nrm.append(w / np.maximum(np.linalg.norm(w, axis=1, keepdims=True), 1e-300))
    c = p[crease]
    if np.einsum("ij,ij->", nrm[1], c - c.mean(axis=0)) < 0:  # the crease loops round the limb: outwards
        nrm = [-w for w in nrm]
    q3 = [p[x] - h for x in ends3]
    t0 = min(float((q @ u).min()) for q in q3)
    n_bins = int(math.ceil((max(float((q @ u).max()) for q in q3) - t0) / max(width, 1e-300))) + 1
    x = np.arange(1, int(math.pi / CHORD_STEP) + 1) * (0.5 * CHORD_STEP)  # half turns, up to pi / 2

    def halves(tops):  # (still end, turned end), their turns in x: the reference half only (see above)
        return [((tops[0], tops[1]), 0.0, 1.0)] + ([((tops[1], tops[2]), 1.0, 2.0)] if MOVING_HALF else [])

    out = []
    for sign in (1.0, -1.0):
        tops = []  # per slab: (e, b, u) of the part's top, nan where none or where it does not face the bend
        for q, w in zip(q3, nrm):
            k = np.minimum(((q @ u - t0) / width).astype(np.int64), n_bins - 1)
            y = sign * (q @ bend)
            top = np.full(n_bins, -np.inf)
            np.maximum.at(top, k, y)
            pick = np.full(n_bins, -1)
            hit = y >= top[k]
            pick[k[hit]] = np.flatnonzero(hit)
            # the skin runs in the section's plane (the normal nearer to it than to the hinge), on
            # the bend's side or along the limb (a wall of the reference contour that faces back:
            # fertility's tip 739)
            faces = (np.abs(w @ u) < np.hypot(w @ e, w @ bend)) & (sign * (w @ bend) > -np.abs(w @ e))
            ok = pick >= 0
            ok[ok] = faces[pick[ok]]
            tops.append(np.where(ok[:, None], np.c_[q @ e, y, q @ u][np.maximum(pick, 0)], np.nan))
        half = np.inf
        for (pp, qq), k0, k1 in halves(tops):
            d0 = qq - pp
            use = np.isfinite(d0).all(axis=1) & (d0[:, 0] > 0)  # both tops face the bend, run forward
            if not use.any():
                continue
            (pe, pb, _), (qe, qb, _), (de, db, du) = (z[use].T[:, None, :] for z in (pp, qq, d0))
            c1, s1 = np.cos((1 - k1) * x)[:, None], np.sin((1 - k1) * x)[:, None]
            c0, s0 = np.cos((1 - k0) * x)[:, None], np.sin((1 - k0) * x)[:, None]
            f = (
                qe * (de * c1 - db * s1)
                + qb * (de * s1 + db * c1)
                - pe * (de * c0 - db * s0)
                - pb * (de * s0 + db * c0)
                + du * du  # the chord's part along the hinge, which no turn moves
            )
            bad = (f < 0).any(axis=1)
            if bad.any():
                half = min(half, float(x[int(np.argmax(bad))]) - 0.5 * CHORD_STEP)
        out.append(2.0 * half if math.isfinite(half) else math.pi)
    return -out[1], out[0]


def _limb_frame(p, joint: Joint, reg: JointRegions) -> tuple:
    """The hinge's direction ``u`` and the limb's ``e`` (the crease's normal towards the moving
    side, made square to ``u``)."""
    a, b = joint.axis_vertices
    u = p[b] - p[a]
    u /= np.linalg.norm(u)
    crease = np.asarray(reg.crease, dtype=np.int64)
    n = _newell(p, crease)
    side = p[reg.moving_side].mean(axis=0) - p[crease].mean(axis=0)
    e = n if n @ side > 0 else -n
    e = e - (e @ u) * u
    return u, e / np.linalg.norm(e)


def _reference_ahead(p, joint: Joint, reg: JointRegions, e) -> bool:
    """Does the reference contour's centre not lie behind the crease's along the limb ``e``?"""
    return float((p[reg.crease].mean(axis=0) - p[_nodes(joint.reference)].mean(axis=0)) @ e) <= 0.0


def fold_bound_unknown(mesh, joint: Joint, regions: JointRegions | None = None) -> str:
    """Why :func:`fold_free_range` cannot estimate ``joint``'s range ("" when it can).

    The reach argument needs a limb from the reference contour to the crease: the reference
    contour's centre behind the crease's along the limb (the crease's normal towards the moving
    side). Where it lies beside or ahead (a level contour that loops round the neck or another
    part), the reach says nothing. Where no section of the band has the reference contour's top
    behind the crease's either (:func:`_half_range` binds nowhere), only the chords bound the
    turn, and they are not a fold-free range: on spot's head the chords gave 82 degrees and the
    head folded 74 nodes at 90, with another hinge 133 and 0 folded at 120. (Fertility's tip 739,
    whose chords give 136 and which folds 23 nodes at 75, is bounded by its halves: 55.)
    """
    p = np.asarray(mesh.points, dtype=np.float64)
    reg = joint_regions(mesh, joint) if regions is None else regions
    _, e = _limb_frame(p, joint, reg)
    if not _reference_ahead(p, joint, reg, e):
        return ""
    (lo, hi), _ = fold_free_range(mesh, joint, reg, parts=True)
    if (lo, hi) != (-math.pi, math.pi):  # the halves bound it, where the reference lies behind the crease
        return ""
    return (
        f"joint {joint.name!r}: its reference contour's centre does not lie behind its crease's along the "
        "limb (the crease's normal), so its fold-free range is not known; check its poses for folds, or "
        "take a reference contour across the limb behind the crease"
    )


def fold_bound_remedy(mesh, joint: Joint, regions: JointRegions | None = None) -> str:
    """What to change when ``joint``'s limits go past :func:`fold_free_range` ("" when they do not).

    Past the limb's reach bound the band is too short for its hinge; past the
    bound of its backward chords a rim of the band lies beyond the crease along
    the limb (the crease sits where the limb meets a part that hangs past it,
    as a cow's hind leg meets its udder), and neither a longer band nor another
    hinge helps much: the crease must move further along the limb. Both are
    named when both bind (a hinge proposed to balance them, as on spot's hind legs).
    """
    (lo, hi), (c_lo, c_hi) = fold_free_range(mesh, joint, regions, parts=True)
    low, high = joint.limits
    said = []
    if low < c_lo - 1e-9 or high > c_hi + 1e-9:
        said.append(
            "its reference side reaches past the crease along the limb; move the moving contour (the crease) "
            "further along the limb"
        )
    if low < lo - 1e-9 or high > hi + 1e-9:
        said.append(
            "its band is too short for its hinge; move the reference contour further from the crease, "
            "or the hinge towards the bend"
        )
    return "; ".join(said)


CHORD_STEP = math.radians(0.5)  # the turns _chord_range tries
CHORD_IN_PLANE = True  # _chord_range counts only pairs whose ends' skin runs in the bending plane


def _chord_range(p, h, u, e, crease, fixed, moved, nb=None) -> tuple:
    """The turns (radians) within which no band rim that lies past the crease is swept over by it.

    The crease turns by half the joint's turn (about the hinge through ``h``
    along ``u``; ``e`` is the limb's way), the reference contour ``fixed``
    holds still and the band's rim on the moving side, ``moved``, turns with
    the moving side. Each crease node ``C`` is paired with its nearest rim
    node ``A`` on each side, and each rim node with its nearest crease node.
    A pair whose rim node lies past the crease along the limb (``(C - A) . e
    < 0`` on the reference side, ``> 0`` on the moving side: a level contour
    tilted across a short, conical leg reaches round its side beyond the
    crease's plane) has its chord ``d0 = C - A`` turned against its halfway
    motion when ``(C' - A') . R(theta / 2) d0 < 0``; then some tangent of any
    skin from ``A`` to ``C`` is too (the skin's tangents average to the
    chord), whatever relaxes the band with the crease in its plane. Chords
    that run forward, as on a round limb, are left to the reach bound of
    :func:`fold_free_range`, which lets the two halves of a band share the
    turn (a half chord test would bound the hand's thumb.middle at 118 and
    little.end at 81 degrees, which turn fold-free to 120 and 100).

    A tangent turned against is a fold only where the skin runs in the
    bending plane: a normal along the hinge ``u`` stays where it is as the
    band turns about ``u``, so that skin (a limb's flank) can bend within
    its own plane, or tuck sideways, with no node turned against. With
    ``nb`` (the mesh's neighbours) and ``CHORD_IN_PLANE``, a pair counts
    only where both its nodes' rest normals (their first neighbour
    triangle's) lie nearer the bending plane than ``u``, the condition
    :func:`_half_range` puts on its sections' tops. On kitten tip 12512's
    tail (a handle, both contours wrapping the tube) the pairs that turned
    against from 34 degrees have their crease node on the flank (normal
    0.8-0.97 along ``u``) and a skin 1.6-2.4 times their chord between
    them (their partner lies across or round the tail): table 9's joint
    there (hinge 16339-13717, widen 1.5) was estimated at 34 degrees and
    measures fold-free to 123.8; counting the in-plane pairs only, 101.

    Returns
    -------
    (float, float)
        The turns, by steps of ``CHORD_STEP``, ``-pi`` and ``pi`` where no pair runs backwards.
    """
    from scipy.spatial import cKDTree

    c0 = p[crease] - h
    pairs = []  # (crease node, rim node, the rim's share of the turn less the crease's)
    for rim, share in ((fixed, -0.5), (moved, 0.5)):
        if len(rim):
            r0 = p[rim] - h
            _, k = cKDTree(r0).query(c0)
            _, kc = cKDTree(c0).query(r0)
            cc = np.concatenate([c0, c0[kc]])
            rr = np.concatenate([r0[k], r0])
            back = share * ((cc - rr) @ e) > 0  # the rim node lies past the crease, along the limb
            if back.any() and CHORD_IN_PLANE and nb is not None:
                # both ends on skin that runs in the bending plane (the rest normal nearer to that plane
                # than to the hinge, as _half_range asks of its tops)
                ends = (np.r_[crease, crease[kc]][back], np.r_[rim[k], rim][back])
                back[back] = _in_plane(p, nb, ends[0], u) & _in_plane(p, nb, ends[1], u)
            if back.any():
                pairs.append((cc[back], rr[back], (cc - rr)[back], share))

    def against(t) -> bool:  # some chord turned against its halfway motion at the turns t (m,)?
        for cc, rr, d0, share in pairs:
            a = (share * t)[:, None, None]
            along = (rr @ u)[None, :, None] * u
            turned = rr * np.cos(a) + _cross(u, rr) * np.sin(a) + along * (1.0 - np.cos(a))
            if ((np.einsum("mij,ij->mi", cc - turned, d0) < 0) & (np.einsum("ij,ij->i", d0, d0) > 0)).any(axis=1).any():
                return True
        return False

    def first_against(sign) -> float:  # the last turn (by CHORD_STEP) before a chord turns against
        coarse = np.arange(1, 37) * (math.pi / 36)
        lo = 0.0
        for t in coarse:
            if against(np.array([sign * t])):
                fine = lo + np.arange(1, int(round((t - lo) / CHORD_STEP)) + 1) * CHORD_STEP
                for f in fine:
                    if against(np.array([sign * f])):
                        return f - CHORD_STEP
                return t - CHORD_STEP
            lo = t
        return math.pi

    return -first_against(-1.0), first_against(1.0)


def _in_plane(p, nb, x, u) -> np.ndarray:
    """(m,) bool: is node ``x``'s rest normal (its first neighbour triangle's) nearer to the plane
    square to ``u`` than to ``u``?"""
    w = _cross(p[nb[x, 1]] - p[nb[x, 0]], p[nb[x, 2]] - p[nb[x, 0]])
    along = w @ u
    return np.abs(along) < np.linalg.norm(w - along[:, None] * u, axis=1)


def _check_hinges(joints, regions) -> None:
    """Refuse hinges that another joint would bend: both axis vertices must ride one rigid part.

    The paper's two vertices may be any nodes of the mesh (on the crease, beside it, on the
    moving or the fixed side): the hinge is the line through their current positions, taken
    after the joints before it turned them (their blends: each node turns about that joint's
    hinge by its share of the angle). What breaks it is another joint turning the two by
    different shares (one on its moving side and the other not, or in its band at different
    weights): the line would then change length and direction with that joint.

    Raises
    ------
    ParameterError
        Naming both joints and the vertex.
    """
    for jt in joints:
        a, b = jt.axis_vertices
        for other, reg in zip(joints, regions):
            if other is jt:
                continue
            wa, wb = float(reg.weights[a]), float(reg.weights[b])
            if abs(wa - wb) > 1e-9:
                raise ParameterError(
                    f"joint {jt.name!r}: its axis vertices {a} and {b} would be moved apart by joint "
                    f"{other.name!r}, which turns them by {wa:.2f} and {wb:.2f} of its angle: a hinge must "
                    "ride one rigid part; pick two vertices on the same side of every other joint, outside "
                    "the other joints' bands"
                )


def _order(joints, regions):
    """Indices of the joints, those nearer the body first (a joint whose crease another turns comes after it)."""
    k = len(joints)
    after = [[j for j in range(k) if j != i and regions[j].moving_side[regions[i].crease].any()] for i in range(k)]
    done, order = set(), []
    while len(order) < k:
        ready = [i for i in range(k) if i not in done and all(j in done for j in after[i])]
        if not ready:  # a cycle (contours nested both ways): keep the given order for the rest
            ready = [i for i in range(k) if i not in done]
        for i in ready[:1]:
            done.add(i)
            order.append(i)
    return order


def _tied_system(a, n_rows: int, tied_cols: np.ndarray, tie_comp: np.ndarray, n_comp: int):
    """``(E, E^T A E + pins, untied columns)``: unknowns for the untied nodes and one shift a component.

    A tied node's unknown is its component's shift (it sits at its target plus that shift):
    ``x = E z`` with ``z`` the untied nodes' values followed by one shift per component. A
    component without a tie gets a shift column of zeros, pinned by a unit diagonal.
    """
    untied = np.ones(n_rows, dtype=bool)
    untied[tied_cols] = False
    u_cols = np.flatnonzero(untied)
    e = csr_matrix(
        (
            np.ones(len(u_cols) + len(tied_cols)),
            (
                np.concatenate([u_cols, tied_cols]),
                np.concatenate([np.arange(len(u_cols)), len(u_cols) + tie_comp]),
            ),
        ),
        shape=(n_rows, len(u_cols) + n_comp),
    ).tocsc()
    pin = np.ones(n_comp)
    pin[np.unique(tie_comp).astype(np.int64)] = 0.0
    m = (e.T @ a @ e).tocsc() + diags(np.concatenate([np.zeros(len(u_cols)), pin])).tocsc()
    return e, m, u_cols


class JointRig:
    """Joints of one mesh, precomputed for fast posing (the live update, the bake).

    Parameters
    ----------
    mesh : SimplexMesh
        At its bind pose.
    joints : sequence of Joint
    relax : str
        One of :data:`RELAX_KINDS` (see the module's docstring).
    relax_steps : int
        Steps of the ``"paper"`` and ``"star"`` relaxations.
    params : SolverParams, optional
        Their weights and damping.
    rest : RestShape, optional
        Their rest shape (default: the bind pose's).
    regions : sequence of JointRegions, optional
        Precomputed :func:`joint_regions`.
    untangle : bool
        After the relaxation, smooth the one- or two-node crumples a hard-compressed band
        leaves (:meth:`_untangle_inplace`; with ``relax="smooth"``, :meth:`_untangle_rows`,
        which may slide the creases within their planes).

    Raises
    ------
    ParameterError
        An unknown ``relax``; see also :func:`joint_regions`.
    ContourError
        See :func:`joint_regions`.
    """

    def __init__(
        self,
        mesh,
        joints,
        relax: str = "smooth",
        relax_steps: int = 200,
        params: SolverParams | None = None,
        rest: RestShape | None = None,
        regions=None,
        untangle: bool = True,
    ):
        if relax not in RELAX_KINDS:
            raise ParameterError(f"relax must be one of {', '.join(RELAX_KINDS)}; got {relax!r}")
        self.mesh = mesh
        self.joints = list(joints)
        self.relax, self.relax_steps, self.params, self.rest = relax, int(relax_steps), params, rest
        self.regions = list(regions) if regions is not None else [joint_regions(mesh, j) for j in self.joints]
        self.order = _order(self.joints, self.regions)
        _check_hinges(self.joints, self.regions)
        # the turns past which no relaxation can keep a band unfolded, and the joints whose
        # limits go past them (the operators report these)
        bounds = [fold_free_range(mesh, j, r, parts=True) for j, r in zip(self.joints, self.regions)]
        self.fold_free = [(max(lo, c_lo), min(hi, c_hi)) for (lo, hi), (c_lo, c_hi) in bounds]
        # the reach's and the halves' part alone (no relaxation bends a band past it unfolded)
        self.reach_bound = [b[0] for b in bounds]
        self.warnings = [
            f"joint {j.name!r} folds past {math.degrees(lo):.0f} / {math.degrees(hi):.0f} deg "
            f"(its limits are {math.degrees(j.limits[0]):.0f} / {math.degrees(j.limits[1]):.0f} deg): "
            + fold_bound_remedy(mesh, j, r)
            for j, r, (lo, hi) in zip(self.joints, self.regions, self.fold_free)
            if j.limits[0] < lo - 1e-9 or j.limits[1] > hi + 1e-9
        ]
        self.warnings += [w for w in (fold_bound_unknown(mesh, j, r) for j, r in zip(self.joints, self.regions)) if w]
        self.bind = np.array(mesh.points, dtype=np.float64)
        n = mesh.n_nodes
        band = np.zeros(n, dtype=bool)
        held = np.zeros(n, dtype=bool)
        for reg in self.regions:
            band |= reg.band
            held |= reg.held
        self.band, self.held = band, held
        # the nodes each joint turns: those of the bands one by one (each by its own share), the
        # rigid ones (shares 0 or 1 of every joint) by part: the parts' rigid motions are composed
        # joint after joint and applied once at the end
        weights = np.stack([reg.weights for reg in self.regions], axis=1) if self.regions else np.zeros((n, 0))
        moved = (weights > 0).any(axis=1)
        self.affected = [np.flatnonzero((reg.weights > 0) & band) for reg in self.regions]
        self.turns = [reg.weights[idx] for reg, idx in zip(self.regions, self.affected)]
        self._rigid_nodes = np.flatnonzero(moved & ~band)
        parts, self._rigid_part = np.unique(weights[self._rigid_nodes] > 0, axis=0, return_inverse=True)
        self._rigid_part = self._rigid_part.ravel()
        self._part_turns = [np.flatnonzero(parts[:, k]) for k in range(len(self.regions))]
        self._n_parts = len(parts)
        self._node_part = np.full(n, -1, dtype=np.int64)
        self._node_part[self._rigid_nodes] = self._rigid_part
        self.untangle = bool(untangle)
        self._prepare_untangle()
        self._lu = None
        self._plane = None
        self._smooth = None
        if relax in ("plane", "smooth") and len(self.joints):
            self._factorise_plane()
            if relax == "smooth":
                self._factorise_smooth()
        elif relax == "laplacian" and len(self.joints):
            self._factorise()
        elif relax == "bilaplacian" and len(self.joints):
            self._factorise_bi()

    def _factorise(self):
        nb = np.asarray(self.mesh.neighbors, dtype=np.int64)
        n = len(nb)
        # the crease is solved for too: its turned Laplacian coordinates lay it in the bisecting
        # plane (measured in bench_joints.py) and a held crease kinks the band; the tangent
        # condition holds it and the rings either side
        held = np.zeros(n, dtype=bool)
        for jt, reg in zip(self.joints, self.regions):
            if jt.tangent:
                held |= reg.held
        free = self.band & ~held
        idx = np.flatnonzero(free)
        self.free = idx
        col = np.full(n, -1, dtype=np.int64)
        col[idx] = np.arange(len(idx))
        rows = np.repeat(np.arange(len(idx)), 3)
        nbr = nb[idx].ravel()
        inside = col[nbr] >= 0
        # (I - A/3) restricted to the free nodes, the known neighbours moved to the right side
        a = csr_matrix(
            (np.full(int(inside.sum()), -1.0 / 3.0), (rows[inside], col[nbr[inside]])), shape=(len(idx),) * 2
        ) + diags(np.ones(len(idx)))
        self._lu = splu(a.tocsc()) if len(idx) else None
        self._known_rows, self._known_cols = rows[~inside], nbr[~inside]
        # the rest shape's Laplacian coordinates of the free nodes (each node's offset from its
        # neighbours' mean), turned with their nodes by the blend
        self.delta = self.bind[idx] - self.bind[nb[idx]].mean(axis=1)
        self.node_turns = []
        for reg in self.regions:
            w = reg.weights[idx]
            e = np.flatnonzero(w > 0)
            self.node_turns.append((e, w[e]))

    def _prepare_untangle(self):
        nb = np.asarray(self.mesh.neighbors, dtype=np.int64)
        n = len(nb)
        crease = np.zeros(n, dtype=bool)
        for reg in self.regions:
            crease[reg.crease] = True
        # the band and the ring round it move (a crumple at the band's edge involves the rigid
        # node next to it; measured on the hand, fixing it from the band alone leaves it), the
        # creases in their bisecting planes and the held rings excepted
        movable = self.band.copy()
        movable[nb[self.band].ravel()] = True
        movable &= ~self.held & ~crease
        check = movable.copy()
        check[nb[movable].ravel()] = True
        watch = check.copy()
        watch[nb[check].ravel()] = True
        self._u_nb = nb
        self._u_movable = movable
        self._u_check = np.flatnonzero(check)
        w = np.flatnonzero(watch)
        self._u_watch = w
        at = np.full(n, -1, dtype=np.int64)
        at[w] = np.arange(len(w))
        self._u_at_check = at[self._u_check]  # the checked nodes and their neighbours among the watched
        self._u_at_nb = at[nb[self._u_check]]
        self._u_wnb = nb[w]
        self._u_rest = self._sharpness(self.bind)
        self._u_checked = check
        self._u_rest_all = np.zeros(n)
        self._u_rest_all[self._u_check] = self._u_rest

    def _sharpness(self, p) -> np.ndarray:
        """Cosine between each checked node's normal and its neighbours' mean normal."""
        q = self._u_wnb
        p0 = p[q[:, 0]]
        x = _cross(p[q[:, 1]] - p0, p[q[:, 2]] - p0)
        x /= np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-300)
        m = x[self._u_at_nb].sum(axis=1)
        return np.einsum("ij,ij->i", x[self._u_at_check], m) / 3.0

    def _untangle_inplace(self, p, iterations: int = UNTANGLE_STEPS) -> int:
        """Smooth where the posed band crumples; the number of passes taken.

        A node whose normal has turned more than 60 degrees from its neighbours' mean normal (and
        further than at rest) is a crumple of one or two nodes, a sliver the linear solve leaves
        where a band compresses hard. It and its neighbours in the band or the ring round it (the
        creases and held nodes excepted) move to their neighbours' mean, the umbrella step that
        flattens a crumple, until none is left (at most ``iterations`` passes, and three passes
        after their count last fell).
        """
        nb = self._u_nb
        fewest, stalled = None, 0
        check, rest = self._u_check, self._u_rest
        c = self._sharpness(p)
        for k in range(iterations):
            bad = check[(c < UNTANGLE_COS) & (c < rest)]
            if not len(bad):
                return k
            if fewest is not None and len(bad) >= fewest:
                stalled += 1
                if stalled >= 3:  # past a band's fold bound crumples stay: stop smoothing
                    return k
            else:
                fewest, stalled = len(bad), 0
            sel = np.zeros(len(nb), dtype=bool)
            sel[bad] = True
            sel[nb[bad].ravel()] = True
            sel &= self._u_movable
            idx = np.flatnonzero(sel)
            p[idx] = p[nb[idx]].mean(axis=1)
            # only nodes near the ones moved can change: check those again (two rings, as a node's
            # sharpness reads its neighbours' neighbour triangles)
            near = sel.copy()
            near[nb[sel].ravel()] = True
            near[nb[near].ravel()] = True
            near[bad] = True  # a crumple nothing could move stays counted (the stall test below)
            near &= self._u_checked
            check = np.flatnonzero(near)
            rest = self._u_rest_all[check]
            c = _sharpness_at(p, nb, check)
        return iterations

    def _factorise_plane(self):
        """The Laplacian solve of :meth:`_factorise`, each crease held in its bisecting plane.

        Every node of the band is an unknown, the crease's too, but each crease's offsets along
        its plane's normal are those of the half turn, up to one common shift: the crease's plane
        is the bisecting one, and within that plane the crease is free to slide and shrink (the
        inner side of a bend has to shorten through the crease; a crease held whole kinks and folds
        the band, see ``benchmarks/bench_joints.py``). The bands of different joints are apart
        (connected components of the band); in the frame of its crease's plane (z along the
        normal) each component's x and y rows are the plain Laplacian system and its z rows the
        same system with the crease tied, so both matrices are factorised once, whatever the pose.
        A component holding no crease, or two, or a crease held by the tangent condition, gets
        no tie.
        """
        nb = np.asarray(self.mesh.neighbors, dtype=np.int64)
        n = len(nb)
        held = np.zeros(n, dtype=bool)
        for jt, reg in zip(self.joints, self.regions):
            if jt.tangent:
                held |= reg.held
        free = self.band & ~held
        idx = np.flatnonzero(free)
        self.free = idx
        i = np.repeat(np.arange(n), 3)
        j = nb.ravel()
        ok = free[i] & free[j]
        _, comp = connected_components(
            csr_matrix((np.ones(int(ok.sum())), (i[ok], j[ok])), shape=(n, n)), directed=False
        )
        col = np.full(n, -1, dtype=np.int64)
        col[idx] = np.arange(len(idx))
        # which crease ties each component: exactly one distinct free crease inside it
        creases = {}
        owner = {}  # a tied crease's joint (its first, for a crease two joints share)
        for k, reg in enumerate(self.regions):
            cr = np.asarray(reg.crease, dtype=np.int64)
            if not free[cr].all():
                continue
            c = int(comp[cr[0]])
            if not (comp[cr] == c).all():
                continue
            key = tuple(sorted(cr.tolist()))
            creases.setdefault(c, {})[key] = cr
            owner.setdefault(key, k)
        tied = {c: next(iter(d.values())) for c, d in creases.items() if len(d) == 1}
        comps = sorted(set(comp[idx].tolist()))
        where = {c: k for k, c in enumerate(comps)}
        self._node_comp = np.array([where[c] for c in comp[idx]], dtype=np.int64)
        self._comp_crease = [tied.get(c) for c in comps]
        tie_nodes = np.concatenate([cr for cr in tied.values()]) if tied else np.zeros(0, dtype=np.int64)
        tie_comp = np.concatenate([np.full(len(cr), where[c]) for c, cr in tied.items()]) if tied else tie_nodes
        rows = np.repeat(np.arange(len(idx)), 3)
        nbr = nb[idx].ravel()
        inside = col[nbr] >= 0
        a = (
            csr_matrix(
                (np.full(int(inside.sum()), -1.0 / 3.0), (rows[inside], col[nbr[inside]])), shape=(len(idx),) * 2
            )
            + diags(np.ones(len(idx)))
        ).tocsc()
        self._plane_a = a
        self._lu = _spd_lu(a)
        self._known_rows, self._known_cols = rows[~inside], nbr[~inside]
        # z unknowns: the untied nodes, then one shift per component (tied nodes: target + shift)
        e, m, u_cols = _tied_system(a, len(idx), col[tie_nodes], tie_comp, len(comps))
        self._plane_e = e
        self._plane_lu = _spd_lu(m)
        self._tie_cols = col[tie_nodes]
        self._tie_nodes = tie_nodes
        self._tie_comp = tie_comp.astype(np.int64)
        # a crease far from planar (a level contour wrapping a limb: kitten tip 12512's strays 0.88 of its
        # radius off its plane) can be flattened towards its plane as its joint turns (_solve_plane given
        # the angles; _smooth_inplace asks for it where a band is left turned against): each tied node's
        # offset along the plane's normal past CREASE_FLAT radii is taken back to that bound by
        # sin^2(theta / 2) of it (0 at rest, a smooth start; the whole excess at 180 degrees). The blend
        # turns a crease rigidly, so the excess is the rest one, in the posed crease's frame
        flat = np.zeros(len(tie_nodes))
        joint_of = np.zeros(len(tie_nodes), dtype=np.int64)
        at = 0
        for cr in tied.values():
            sl = slice(at, at + len(cr))
            at += len(cr)
            joint_of[sl] = owner[tuple(sorted(cr.tolist()))]
            if CREASE_FLAT is None:
                continue
            q = self.bind[cr]
            c0 = q.mean(axis=0)
            z = (q - c0) @ _newell(self.bind, cr)
            bound = float(CREASE_FLAT) * float(np.linalg.norm(q - c0, axis=1).mean())
            flat[sl] = np.clip(z, -bound, bound) - z
        self._tie_flat = flat if np.any(flat != 0.0) else None
        self._tie_joint = joint_of
        self._plane = True
        self.delta = self.bind[idx] - self.bind[nb[idx]].mean(axis=1)
        self.node_turns = []
        for reg in self.regions:
            w = reg.weights[idx]
            ee = np.flatnonzero(w > 0)
            self.node_turns.append((ee, w[ee]))

    def _solve_plane(self, p, d, angles=None):
        """The plane-tied solve (see :meth:`_factorise_plane`) at the blended positions ``p``, the joints
        turned by ``angles`` (their creases flattened as far as that turn says; None: not at all)."""
        rhs = d.copy()
        np.add.at(rhs, self._known_rows, p[self._known_cols] / 3.0)
        q = _crease_frames(p, self._comp_crease, self.__dict__.setdefault("_plane_frames", {}))
        qn = q[self._node_comp]
        loc = np.einsum("nij,nj->ni", qn, rhs)
        xy = self._lu.solve(np.ascontiguousarray(loc[:, :2]))
        zc = np.zeros(len(self.free))
        zc[self._tie_cols] = np.einsum("nj,nj->n", q[self._tie_comp, 2], p[self._tie_nodes])
        if self._tie_flat is not None and angles is not None:
            turn = np.asarray(angles, dtype=np.float64)[self._tie_joint]
            zc[self._tie_cols] += np.sin(0.5 * turn) ** 2 * self._tie_flat
        z = self._plane_e @ self._plane_lu.solve(self._plane_e.T @ (loc[:, 2] - self._plane_a @ zc)) + zc
        return np.einsum("nji,nj->ni", qn, np.column_stack([xy, z]))

    def _factorise_smooth(self):
        """The smooth joins' correction (``relax="smooth"``), factorised once; see :meth:`_smooth_inplace`.

        Rows: the band's nodes and the ring of rigid nodes round it; unknowns: the band's free
        nodes (those of the plane solve). The normal equations ``L_u^T L_u`` are split by their
        connected components (one per band), each solved in its crease's frame with the crease
        tied to its bisecting plane up to one shift, as in :meth:`_factorise_plane`.
        """
        nb = np.asarray(self.mesh.neighbors, dtype=np.int64)
        n = len(nb)
        idx = self.free
        free = np.zeros(n, dtype=bool)
        free[idx] = True
        rows_mask = self.band.copy()
        rows_mask[nb[self.band].ravel()] = True
        r_idx = np.flatnonzero(rows_mask)
        ri = np.repeat(np.arange(len(r_idx)), 4)
        ci = np.concatenate([r_idx[:, None], nb[r_idx]], axis=1).ravel()
        vals = np.tile([1.0, -1.0 / 3.0, -1.0 / 3.0, -1.0 / 3.0], len(r_idx))
        lap = csr_matrix((vals, (ri, ci)), shape=(len(r_idx), n)).tocsc()
        known = np.flatnonzero(~free)
        l_u = lap[:, idx].tocsr()
        m = (l_u.T @ l_u).tocsc()
        _, comp = connected_components(m, directed=False)
        col = np.full(n, -1, dtype=np.int64)
        col[idx] = np.arange(len(idx))
        creases = {}
        for reg in self.regions:
            cr = np.asarray(reg.crease, dtype=np.int64)
            if not free[cr].all() or not (comp[col[cr]] == comp[col[cr[0]]]).all():
                continue
            creases.setdefault(int(comp[col[cr[0]]]), {})[tuple(sorted(cr.tolist()))] = cr
        tied = {c: next(iter(d.values())) for c, d in creases.items() if len(d) == 1}
        n_comp = int(comp.max()) + 1 if len(comp) else 0
        tie_nodes = np.concatenate(list(tied.values())) if tied else np.zeros(0, dtype=np.int64)
        tie_comp = (
            np.concatenate([np.full(len(cr), c) for c, cr in tied.items()]).astype(np.int64) if tied else tie_nodes
        )
        e, mz, u_cols = _tied_system(m, len(idx), col[tie_nodes], tie_comp, n_comp)
        # each row (a band node or a rigid one beside it) belongs to the component of an unknown it touches
        touch = l_u.tocoo()
        row_comp = np.full(len(r_idx), -1, dtype=np.int64)
        row_comp[touch.row] = comp[touch.col]
        ring = ~self.band[r_idx]
        need = np.unique(np.concatenate([r_idx, nb[r_idx].ravel()]))
        at_need = np.full(n, -1, dtype=np.int64)
        at_need[need] = np.arange(len(need))
        movable = rows_mask.copy()
        for jt, reg in zip(self.joints, self.regions):
            movable[reg.crease] = False
            if jt.tangent:
                movable[reg.held] = False
        # a rigid part of RIGID_KEEP nodes or more but fewer than that off the ring round the band
        # (the tip of a short limb the band nearly covers) keeps its ring where it is: the repair
        # and the untangling moving its few nodes left nothing that turns rigidly (bunny's ear, tip
        # 308, at 85 degrees: its 5 rigid nodes, all on the ring, fitted a turn of 121). A smaller
        # part (a node or two at the band's tip: bob's tip 4869) has no motion of its own to keep
        # and moves with the band
        rigid = ~self.band
        _, part = connected_components(_graph(nb, rigid), directed=False)
        size = np.bincount(part[rigid], minlength=int(part.max()) + 1)
        off_ring = np.bincount(part[rigid & ~rows_mask], minlength=len(size))
        small = (off_ring < RIGID_KEEP) & (size >= RIGID_KEEP)
        movable &= ~(rows_mask & rigid & small[part])
        repair_movable = movable
        # the last try (:meth:`_crease_retry`): the same with the free creases movable too
        crease_movable = movable.copy()
        for jt, reg in zip(self.joints, self.regions):
            if not jt.tangent:
                crease_movable[reg.crease] = True
        crease_movable &= rows_mask
        self._smooth = {
            "movable": repair_movable,
            "crease_movable": crease_movable,
            "tri": nb[need],
            "need": need,  # the rows and their neighbours: the normals the fold test reads
            "row_at": at_need[r_idx],
            "nbr_at": at_need[nb[r_idx]],
            "lap": lap.tocsr(),
            "lt": l_u.T.tocsr(),
            "known": lap[:, known].tocsr(),
            "known_idx": known,
            "m": m,
            "lu": _spd_lu(m),
            "e": e,
            "elu": _spd_lu(mz),
            "comp": comp.astype(np.int64),
            "n_comp": n_comp,
            "crease": [tied.get(c) for c in range(n_comp)],
            "tie_cols": col[tie_nodes],
            "tie_nodes": tie_nodes,
            "tie_comp": tie_comp,
            "rows": r_idx,
            "ring": ring,
            "row_comp": row_comp,
            # the rigid ring's rest Laplacian coordinates, turned with their parts at each pose
            "delta": self.bind[r_idx[ring]] - self.bind[nb[r_idx[ring]]].mean(axis=1),
            # each row's rest normal and the share of each joint's turn it should follow: a band's
            # half, a rigid part's whole (what core.joint_checks measures against)
            "normals": _normals_at(self.bind, nb, r_idx),
        }
        # the rows' shares of each joint's turn come in few distinct combinations (a band's half,
        # each rigid part's whole): one rotation per combination (class) at each pose, composed
        # joint after joint as pose() turns them, then one product per row
        half = np.stack([np.where(reg.band[r_idx], 0.5, reg.weights[r_idx]) for reg in self.regions], axis=1)
        whole = np.stack([reg.weights[r_idx[ring]] for reg in self.regions], axis=1)
        shares, cls = np.unique(np.concatenate([half, whole]), axis=0, return_inverse=True)
        cls = cls.ravel()
        self._smooth.update(shares=shares, half_cls=cls[: len(r_idx)], turn_cls=cls[len(r_idx) :])
        # which joints each band's candidates depend on: those turning any node within two rings
        # of its rows (the rows' triangles and their neighbours'), its hinge's and the chain's
        reads = np.zeros((n_comp, n), dtype=bool)
        hit = row_comp >= 0
        reads[row_comp[hit], r_idx[hit]] = True
        for _ in range(2):
            cc, nn = np.nonzero(reads)
            reads[np.repeat(cc, 3), nb[nn].ravel()] = True
        relevant = np.zeros((n_comp, len(self.regions)), dtype=bool)
        for k, (jt, reg) in enumerate(zip(self.joints, self.regions)):
            relevant[:, k] = (reads & (reg.weights > 0)[None, :]).any(axis=1)
            relevant[:, k] |= reads[:, list(jt.axis_vertices)].any(axis=1)
        self._smooth["relevant"] = relevant
        self._smooth["rest_bad"] = self._rows_against(self.bind, self._smooth["normals"])
        # the untangling (:meth:`_untangle_rows`): which crease each node lies on (its joint's
        # index; -1 off the creases and on creases the tangent condition holds), each row's index
        # by node, and the nodes it may move (the band and its ring whose own neighbours are all
        # rows, so that every normal a move changes is tested; the free creases in their planes)
        crease_of = np.full(n, -1, dtype=np.int64)
        for k, (jt, reg) in enumerate(zip(self.joints, self.regions)):
            if not jt.tangent:
                crease_of[reg.crease] = k
        row_of = np.full(n, -1, dtype=np.int64)
        row_of[r_idx] = np.arange(len(r_idx))
        slide = movable | (crease_of >= 0)
        # the rigid nodes just beyond the rows: the repair moves the ring, which turns their normals
        # too (their triangles hold ring nodes); tested against their parts' turns after it
        beyond = np.zeros(n, dtype=bool)
        beyond[nb[r_idx[ring]].ravel()] = True
        beyond &= ~rows_mask
        outer = np.flatnonzero(beyond)
        outer = outer[_sharpness_at(self.bind, nb, outer) >= 0.0]  # folded at rest: not the joints' doing
        o_shares, o_cls = np.unique(
            np.stack([reg.weights[outer] for reg in self.regions], axis=1), axis=0, return_inverse=True
        )
        self._smooth.update(
            crease_of=crease_of,
            row_of=row_of,
            slide=slide,
            outer=outer,
            outer_shares=o_shares,
            outer_cls=o_cls.ravel(),
            outer_normals=_normals_at(self.bind, nb, outer),
        )
        self._factorise_rim(nb, rows_mask, r_idx, row_of, row_comp, movable)

    def _factorise_rim(self, nb, rows_mask, r_idx, row_of, row_comp, movable):
        """The rim pass's systems (:meth:`_rim_inplace`), factorised once, one per width of
        ``RIM_RINGS``.

        Unknowns: a widened band's fixed-half nodes within that many rings of the still body (the
        rigid nodes on its joint's fixed side), those the repair may move (no crease, no ring the
        tangent condition holds); rows: every row (band node or rigid ring node) whose Laplacian
        touches one. The paper's band (``widen = 0``) is left as it was.
        """
        n = len(nb)
        free = np.zeros(n, dtype=bool)
        free[self.free] = True
        lap = self._smooth["lap"]
        self._rim = []
        rim_nodes, ring_nodes = [], []
        ring = np.full(n, np.inf)
        for jt, reg in zip(self.joints, self.regions):
            if not jt.widen > 0:
                continue
            still = ~self.band & ~reg.moving_side
            half = reg.band & ~reg.moving_side & free & movable
            cur = still.copy()
            for k in range(1, max(RIM_RINGS) + 1):
                nxt = half & ~cur & cur[nb].any(axis=1)
                ring[nxt] = np.minimum(ring[nxt], k)
                cur |= nxt
            ring_nodes.append(np.flatnonzero(still & reg.band[nb].any(axis=1)))
            rim_nodes.append(
                np.flatnonzero(
                    (reg.band & ~reg.moving_side & still[nb].any(axis=1)) | (still & reg.band[nb].any(axis=1))
                )
            )
        if not rim_nodes:
            return
        for width in RIM_RINGS:
            zi = np.flatnonzero(ring <= width)
            if not len(zi):
                continue
            touch = np.flatnonzero(np.asarray(abs(lap[:, zi]).sum(axis=1)).ravel() > 0)  # rows (into r_idx)
            lz = lap[touch][:, zi].tocsc()
            self._rim.append(
                {
                    "zone": zi,
                    "rows": touch,
                    "lap": lap[touch].tocsr(),
                    "lz": lz,
                    "lzt": lz.T.tocsr(),
                    "lu": _spd_lu((lz.T @ lz).tocsc()),
                    "comp": row_comp[row_of[zi]],
                }
            )
        # the rim the pass is judged on (core.joints.rim_dent's): its nodes' bends at rest, by band
        idx = np.unique(np.concatenate(rim_nodes))
        idx = idx[row_of[idx] >= 0]
        at = row_comp[row_of[idx]]
        idx, at = idx[at >= 0], at[at >= 0]
        bend = _bend_at(self.bind, nb, idx)
        self._rim_bend = (idx, at, bend, _rest_variation(self.bind, nb, idx, bend))
        self._rim_ring = np.unique(np.concatenate(ring_nodes))

    def _solve_smooth(self, p, dr):
        """The smooth joins' solve from the plane solution ``p``, the rigid ring's targets ``dr``: the
        rows' targets ``d`` and the band's free nodes' positions (see :meth:`_smooth_inplace`)."""
        sm = self._smooth
        d = np.asarray(sm["lap"] @ p)
        d[sm["ring"]] = dr
        rhs = sm["lt"] @ (d - sm["known"] @ p[sm["known_idx"]])
        q = _crease_frames(p, sm["crease"], sm.setdefault("frames", {}))
        qn = q[sm["comp"]]
        loc = np.einsum("nij,nj->ni", qn, rhs)
        xy = sm["lu"].solve(np.ascontiguousarray(loc[:, :2]))
        zc = np.zeros(len(self.free))
        zc[sm["tie_cols"]] = np.einsum("nj,nj->n", q[sm["tie_comp"], 2], p[sm["tie_nodes"]])
        z = sm["e"] @ sm["elu"].solve(sm["e"].T @ (loc[:, 2] - sm["m"] @ zc)) + zc
        return d, np.einsum("nji,nj->ni", qn, np.column_stack([xy, z]))

    def _smooth_inplace(self, p, angles, axes, blend=None, d_plane=None):
        """Smooth joins: the band made tangent to the rigid parts where it meets them (``relax="smooth"``).

        The plane solve matches positions at the band's two ends, not tangents: its surface meets
        the rigid parts at a kink. This least-squares step keeps the plane solution's Laplacian
        coordinates over the band (its shape, the inner side's shortening included) and asks the
        ring of rigid nodes round the band for their own rest ones turned with their part (the
        rigid surface continued into the band: the same tangents either side), the crease held in
        its bisecting plane up to a shift: a discrete bi-Laplacian (fourth-order) problem with
        two rings of boundary values, so the band joins its rigid parts with continuous tangents.
        A band where the corrected surface turns any normal against the motion it should follow
        (a node of the band against the joint's half turn, of the ring against its part's turn,
        or against its neighbours' normals: a band bent near its fold bound, where a surface with
        both ends' tangents would have to buckle) keeps the plane solution.

        A band no candidate clears and all the rest (:meth:`_finish_smooth`) leaves turned against,
        whose crease strays from its plane past ``CREASE_FLAT`` of its radius, is posed again the same
        way from the plane solve with that crease's excess flattened by ``sin^2(theta / 2)``
        (:meth:`_solve_plane` given the angles), and the one that turns fewer rows against (then
        fewer crumples, :meth:`_band_score`) is kept: kitten tip 12512's crease, a level contour
        wrapping the kitten's tail 0.88 of its radius off its plane, widened by 1.5, folded 3 / 4
        nodes at 115 / 120 degrees, 0 so. Every other band is posed as before, to the bit.
        """
        sm = self._smooth
        # the ring's targets: its rest coordinates turned as its nodes were (the blend leaves rigid
        # nodes rigid), joint after joint as pose() turned them
        turn = _class_rotations(sm["shares"], angles, axes)
        dr = np.einsum("nij,nj->ni", turn[sm["turn_cls"]], sm["delta"])
        expected = np.einsum("nij,nj->ni", turn[sm["half_cls"]], sm["normals"])
        self.last_expected = expected  # each row's normal as it should turn (what the untangling tests)
        d, smooth = self._solve_smooth(p, dr)
        # per band, the first candidate that turns no normal against the motion the band should
        # follow (its half turn; the rigid ring's own turn) nor against its neighbours' normals:
        # the smooth surface, the plane solve, halfway to the blend, the blend; if none is clear,
        # the one that turns the fewest
        row_comp = sm["row_comp"]
        ok = row_comp >= 0

        def against(points, remaining):
            """Per component, how many of its rows turn against (only ``remaining`` components counted)."""
            if remaining.sum() * 2 > sm["n_comp"]:
                sel = np.flatnonzero(ok & remaining[np.maximum(row_comp, 0)])
                bad = self._rows_against(points, expected, sel)
                return np.bincount(row_comp[sel], weights=bad, minlength=sm["n_comp"])
            count = np.zeros(sm["n_comp"])
            for c in np.flatnonzero(remaining):  # a few bands left: each from its own precomputed rows
                count[c] = self._comp_against(points, expected, int(c)).sum()
            return count

        plane = p[self.free]
        bl = None if blend is None else blend[self.free]
        cands = _candidates(smooth, plane, bl)
        trial = p.copy()
        n_comp = sm["n_comp"]
        pick = np.full(n_comp, -1, dtype=np.int64)
        # a band every input of which is as at a pose already posed (the angles of every joint that
        # turns a node its rows read) has the same candidates to the bit: the one that cleared
        # then clears now, and is not tested again (live posing of one bone tests its bands only)
        keys = [np.asarray(angles)[sm["relevant"][c]].tobytes() for c in range(n_comp)]
        cache = sm.setdefault("picks", {})
        for c in range(n_comp):
            hit = cache.get(c)
            if hit is not None and hit[0] == keys[c]:
                pick[c] = hit[1]
        counts = self._try_candidates(cands, trial, pick, against)
        unclear = pick < 0  # the bands no candidate cleared: only their rows can still turn against
        for c in range(n_comp):
            if unclear[c]:
                cache.pop(c, None)
            else:
                cache[c] = (keys[c], int(pick[c]))
        pick = np.where(unclear, np.argmin(counts, axis=0), pick)  # else the first that turns the fewest
        self.last_choice = pick
        base = p.copy()  # the plane solution, before any band takes a candidate
        self._finish_smooth(p, pick, unclear, cands, counts, d, expected, angles, axes)
        if not (unclear.any() and self.untangle and self._tie_flat is not None and d_plane is not None):
            return
        # a band none cleared whose crease is far from planar (CREASE_FLAT) and which still turns rows
        # against: everything again from its crease flattened towards its plane as it turns (the same
        # candidates from the flattened plane solve), and per band the one that turns fewer against kept
        rows = np.flatnonzero(row_comp >= 0)
        flat_comp = np.zeros(n_comp, dtype=bool)
        flat_comp[np.unique(sm["comp"][np.isin(self.free, self._tie_nodes[self._tie_flat != 0.0])])] = True
        scores = {}
        for c in np.flatnonzero(unclear & flat_comp):
            sel = rows[row_comp[rows] == c]
            near = self._outer_near(sm["rows"][sel])
            score = self._band_score(p, expected, angles, axes, sel, near)
            if score[0]:
                scores[int(c)] = (sel, near, score)
        if not scores or bl is None:
            return
        again = np.zeros(n_comp, dtype=bool)
        again[list(scores)] = True
        flat_at = base.copy()
        flat_at[self.free] = self._solve_plane(blend, d_plane, angles)
        d_f, smooth_f = self._solve_smooth(flat_at, dr)
        plane_f = flat_at[self.free]
        cands_f = _candidates(smooth_f, plane_f, bl)
        pick_f = np.where(again, -1, 0)  # (the other bands are not set again, nor copied back)
        counts_f = self._try_candidates(cands_f, trial, pick_f, against)
        unclear_f = pick_f < 0
        pick_f = np.where(unclear_f, np.argmin(counts_f, axis=0), pick_f)
        rows_f = again[np.maximum(row_comp, 0)] & (row_comp >= 0)
        d2 = d.copy()
        d2[rows_f] = d_f[rows_f]
        q = base
        self._finish_smooth(q, pick_f, unclear_f, cands_f, counts_f, d2, expected, angles, axes, again)
        for sel, near, score in scores.values():
            if self._band_score(q, expected, angles, axes, sel, near) < score:
                nodes = sm["rows"][sel]
                p[nodes] = q[nodes]
        self.last_untangled = int(self._rows_against(p, expected, rows).sum()) + int(
            self._outer_over(p, angles, axes).sum()
        )

    def _try_candidates(self, cands, trial, pick, against) -> np.ndarray:
        """Each band still undecided (``pick`` < 0) tries the candidates in turn, set into ``trial``, and takes
        (in ``pick``) the first that turns none of its rows against (``against``); returns every candidate's
        count per band tried (inf where not tried)."""
        sm = self._smooth
        counts = np.full((len(cands), sm["n_comp"]), np.inf)
        for k, (x0, x1, t) in enumerate(cands):
            remaining = pick < 0
            if not remaining.any():
                break
            f = np.flatnonzero(remaining[sm["comp"]])  # only the undecided bands' nodes change
            trial[self.free[f]] = x0[f] if x1 is None else (1.0 - t) * x0[f] + t * x1[f]
            count = against(trial, remaining)
            counts[k, remaining] = count[remaining]
            pick[remaining & (count == 0)] = k
        return counts

    def _finish_smooth(self, p, pick, unclear, cands, counts, d, expected, angles, axes, only=None):
        """:meth:`_smooth_inplace` from the candidates picked on: each band's candidate ``cands[pick]`` set
        into ``p``, then the repair, untangling, other starts and crease retry of the bands ``unclear``
        (none cleared), and the rim pass (``only``: the bands set and rim-passed, None: all)."""
        sm = self._smooth
        row_comp = sm["row_comp"]
        at = pick[sm["comp"]]
        for k in np.unique(pick):
            x0, x1, t = cands[k]
            sel = at == k
            if only is not None:
                sel &= only[sm["comp"]]
            p[self.free[sel]] = x0[sel] if x1 is None else (1.0 - t) * x0[sel] + t * x1[sel]
        self.last_untangled = 0
        rim = pick != 0 if only is None else only & (pick != 0)
        if not unclear.any():
            self._rim_inplace(p, d, expected, angles, axes, rim)
            return
        last = p.copy()
        start = p.copy()  # the candidates taken, before the repair
        left = self._repair_inplace(p, expected, unclear, last=last)
        if not self.untangle:
            return
        rows = np.flatnonzero(row_comp >= 0)
        moved = sm["rows"][rows]
        same = np.array_equal(last[moved], p[moved])  # the repair's last pass was its best
        self.last_untangled = self._untangle_all(p, expected, angles, axes, left)
        if self.last_untangled and not same:
            # the untangling is a descent: from the repair's last pass (which may turn more rows
            # against than its best) it can end with fewer. Both are tried, and per band the one
            # with fewer rows turned against kept, then fewer crumples (kitten tip 12584 at 120
            # degrees: 1 from the last pass, 3 from the best)
            self._untangle_all(last, expected, angles, axes, None)
            for c in np.flatnonzero(unclear):
                sel = rows[row_comp[rows] == c]
                nodes = sm["rows"][sel]
                near = self._outer_near(nodes)
                mine, theirs = (self._band_score(x, expected, angles, axes, sel, near) for x in (p, last))
                if theirs < mine:
                    p[nodes] = last[nodes]
        # the rows turned against, and the rigid nodes beyond their ring turned over (the kept
        # last pass can move the ring far)
        self.last_untangled = int(self._rows_against(p, expected, rows).sum()) + int(
            self._outer_over(p, angles, axes).sum()
        )
        if self.last_untangled:
            self._other_starts(p, start, expected, angles, axes, cands, counts, unclear & (counts < np.inf).all(axis=0))
            self.last_untangled = int(self._rows_against(p, expected, rows).sum()) + int(
                self._outer_over(p, angles, axes).sum()
            )
        if self.last_untangled and CREASE_RETRY:
            self._crease_retry(p, start, expected, angles, axes, unclear)
            self.last_untangled = int(self._rows_against(p, expected, rows).sum()) + int(
                self._outer_over(p, angles, axes).sum()
            )
        if self._rim_inplace(p, d, expected, angles, axes, unclear | rim, start):
            self.last_untangled = int(self._rows_against(p, expected, rows).sum()) + int(
                self._outer_over(p, angles, axes).sum()
            )

    def _rim_inplace(self, p, targets, expected, angles, axes, bands, still=None) -> bool:
        """The rim pass: per widened band of ``bands`` (a mask), its fixed half's rim rings made
        tangent to the still body; whether any band changed.

        The candidates other than the smooth one (the plane solve, the blends towards the blend)
        and the repair's membrane patches match the still body in position only. Where a widened
        band meets it the surface kinks: a one-ring dent (bunny 308 widened 0.5, at 120 degrees:
        50 degrees, where the smooth candidate's rim dents 3; that candidate is refused there for
        rows it turns against near the crease). For each width of ``RIM_RINGS``, the rings of the
        band's fixed half next to the still body (:meth:`_factorise_rim`) move to the least-squares
        fit of the smooth solve's Laplacian targets (``targets``: the band's turned rest
        coordinates, the still ring's own rest ones), everything else held: a local bi-Laplacian
        patch, so the band leaves the still body with its tangents and joins the rest of the band
        with the positions and tangents the candidates and the repair gave. Per band, of the widths
        that turn no more rows against (nor more crumples: :meth:`_band_score`), so that no fold is
        traded for it, the one whose rim dents least (:func:`rim_dent`'s measure) is kept, and only
        if it dents less than before.
        """
        if not RIM_PASS or not self._rim:
            return False
        sm = self._smooth
        row_comp = sm["row_comp"]
        rows = np.flatnonzero(row_comp >= 0)
        ridx, rat, rbend, rsmooth = self._rim_bend
        nb = self._u_nb
        todo = [c for c in np.unique(rat) if bands[c]]
        if not todo:
            return False
        starts = [p]
        if RIM_RESET and still is not None and not np.array_equal(p[self._rim_ring], still[self._rim_ring]):
            r0 = p.copy()
            r0[self._rim_ring] = still[self._rim_ring]
            starts.append(r0)
        sols = []
        for x0 in starts:
            for rim in self._rim:
                zi = rim["zone"]
                res = targets[rim["rows"]] - rim["lap"] @ x0 + rim["lz"] @ x0[zi]
                sols.append((x0, rim, rim["lu"].solve(np.ascontiguousarray(rim["lzt"] @ res))))
        changed = False
        for c in todo:
            sel = rows[row_comp[rows] == c]
            near = self._outer_near(sm["rows"][sel])
            on_rim = rat == c
            dents = _bend_at(p, nb, ridx[on_rim]) - rbend[on_rim]
            if (dents <= rsmooth[on_rim]).all():  # as smooth as the surface round each rim node at rest
                continue
            best = float(dents.max(initial=0.0))
            ring = self._rim_ring[row_comp[sm["row_of"][self._rim_ring]] == c]
            tries = []
            for x0, rim, x in sols:
                mz = rim["comp"] == c
                if not mz.any():
                    continue
                q = p.copy()
                q[ring] = x0[ring]
                q[rim["zone"][mz]] = x[mz]
                dent = float((_bend_at(q, nb, ridx[on_rim]) - rbend[on_rim]).max(initial=0.0))
                if dent < best:
                    tries.append((dent, len(tries), q))
            if not tries:
                continue
            mine = self._band_score(p, expected, angles, axes, sel, near)
            for _, _, q in sorted(tries, key=lambda t: t[:2]):  # the least dented first that turns no more against
                if self._band_score(q, expected, angles, axes, sel, near) <= mine:
                    p[sm["rows"][sel]] = q[sm["rows"][sel]]
                    changed = True
                    break
        return changed

    def _crease_retry(self, p, start, expected, angles, axes, bands) -> None:
        """Per band of ``bands`` (a mask) still turned against after everything else, the repair
        and the untangling once more from its candidate (``start``) with its crease movable in the
        repair's membrane solves; kept only where the band then scores better (:meth:`_band_score`).

        The repair holds the crease (it bisects), so where the inner side of a bend is compressed
        right at the crease (the crease nodes and the fixed-side rows beside them, weights
        0.4-0.5, turned against), it has to flatten the band round a crease that cannot give way:
        kitten tip 12512 with a 0.8-radius band widened by 1.5, at 120 degrees, 19 nodes folded,
        all at the crease. Letting the crease nodes take part in the membrane patch clears most
        of them (19 -> 4). Tried last, and kept only where it turns fewer rows against and no
        crease's plane turns by more than ``CREASE_TILT`` (the crease still bisects: that kitten
        joint at 120 degrees 1.6 -> 1.9 degrees; on the paper's bands of bunny 308, spot 7619 /
        1770, kitten 12512, blub 9514 and lion 8794 the retry cleared folds only by tilting the
        crease 7-19 degrees off the bisector, and is not kept there). Only bands whose joints are
        within the reach's and the halves' bound (:func:`fold_free_range`'s first part): past it
        no surface bends unfolded, and a retry that clears the count there hides the fold (the
        issue's capsule measured fold-free to 64.4 degrees, past its round-limb bound of 62).
        """
        sm = self._smooth
        row_comp = sm["row_comp"]
        rows = np.flatnonzero(row_comp >= 0)
        held = sm["movable"]
        within = np.ones(sm["n_comp"], dtype=bool)
        for reg, (lo, hi), a in zip(self.regions, self.reach_bound, angles):
            if not lo <= a <= hi:
                within[np.unique(row_comp[reg.band[sm["rows"]] & (row_comp >= 0)])] = False
        for c in np.flatnonzero(bands & within):
            sel = rows[row_comp[rows] == c]
            nodes = sm["rows"][sel]
            near = self._outer_near(nodes)
            mine = self._band_score(p, expected, angles, axes, sel, near)
            if not mine[0]:
                continue
            mask = np.zeros(sm["n_comp"], dtype=bool)
            mask[c] = True
            q = p.copy()
            q[nodes] = start[nodes]
            sm["movable"] = sm["crease_movable"]
            try:
                left = self._repair_inplace(q, expected, mask)
            finally:
                sm["movable"] = held
            self._untangle_all(q, expected, angles, axes, left)
            theirs = self._band_score(q, expected, angles, axes, sel, near)
            if theirs < mine and self._crease_tilt(p, q, nodes) <= CREASE_TILT:
                p[nodes] = q[nodes]

    def _crease_tilt(self, p, q, nodes) -> float:
        """The largest turn (degrees) between a crease's plane at ``p`` and at ``q``, over the free
        creases among ``nodes`` (0 if none)."""
        tilt = 0.0
        crease_of = self._smooth["crease_of"]
        on = np.isin(np.arange(len(p)), nodes)
        for k in np.unique(crease_of[nodes]):
            if k < 0:
                continue
            cr = np.asarray(self.regions[k].crease, dtype=np.int64)
            if not on[cr].all():
                continue
            c = float(np.clip(_newell(p, cr) @ _newell(q, cr), -1.0, 1.0))
            tilt = max(tilt, math.degrees(math.acos(c)))
        return tilt

    def _other_starts(self, p, start, expected, angles, axes, cands, counts, bands) -> None:
        """Per band of ``bands`` (a mask) still turned against and within its joints' fold bounds, the
        repair and the untangling again from the next ``CANDIDATE_STARTS`` candidates by their count
        (``counts``: rows turned against, candidates x bands); per band the positions with the
        fewest rows turned against kept, then the fewest crumples.

        Which candidate the descent starts from decides where it ends: kitten tip 14 at 120 degrees
        folds 2 nodes from the fewest candidate's start and 0 from others, tip 15666 1 and 0.
        """
        sm = self._smooth
        row_comp, comp = sm["row_comp"], sm["comp"]
        rows = np.flatnonzero(row_comp >= 0)
        within = self._within_bounds(angles)
        for c in np.flatnonzero(bands & within):
            sel = rows[row_comp[rows] == c]
            nodes = sm["rows"][sel]
            near = self._outer_near(nodes)

            def score(x, sel=sel, near=near):
                return self._band_score(x, expected, angles, axes, sel, near)

            mine = score(p)
            if not mine[0]:
                continue
            f = np.flatnonzero(comp == c)
            mask = np.zeros(sm["n_comp"], dtype=bool)
            mask[c] = True
            order = np.argsort(counts[:, c], kind="stable")[1 : 1 + CANDIDATE_STARTS]
            for k in order:
                q = p.copy()
                q[nodes] = start[nodes]
                x0, x1, t = cands[k]
                q[self.free[f]] = x0[f] if x1 is None else (1.0 - t) * x0[f] + t * x1[f]
                left = self._repair_inplace(q, expected, mask)
                self._untangle_all(q, expected, angles, axes, left)
                theirs = score(q)
                if theirs < mine:
                    p[nodes], mine = q[nodes], theirs
                    if not mine[0]:
                        break

    def _untangle_all(self, p, expected, angles, axes, left) -> int:
        """The untangling of what the repair left (``left``: its rows still turned against, None: not
        known), the crumples tried again and the creases smoothed; the rows still turned against."""
        row_comp = self._smooth["row_comp"]
        start = p.copy()
        count = self._untangle_tries(p, expected, angles, axes, left)
        rows = np.flatnonzero(row_comp >= 0)
        crumpled = self._rows_against(p, expected, rows, local_only=True)
        if crumpled.any():
            # the descent can trade rows turned against the half turn for crumples (a band past
            # its fold bound, the issue's capsule at 90 degrees: 223 rows and no crumple ->
            # 212 and 6); once more from the repair, never adding a crumple, and per band the
            # one with fewer crumples kept where its joint is past its fold bound (its band
            # must turn against there) or it turns no more rows against
            other = start
            self._untangle_tries(other, expected, angles, axes, None, keep_crumples=True)
            self._pick_fewer_crumples(p, other, expected, angles, rows[crumpled])
            count = int(self._rows_against(p, expected, rows).sum())
        if self._smooth_creases_inplace(p, expected, angles):
            count = int(self._rows_against(p, expected, rows).sum())
        # the descent stops when its count stalls; started again round what it left (a patch of
        # fresh rings, a fresh step), it can clear more (kitten tip 12584 at 120 degrees: 1 -> 0).
        # Only bands within their joints' fold bounds (past it a band must turn against), while
        # the count falls, at most UNTANGLE_RESTARTS times
        for _ in range(UNTANGLE_RESTARTS):
            if not count:
                break
            sel = rows[self._rows_against(p, expected, rows)]
            sel = sel[self._within_bounds(angles)[row_comp[sel]]]
            if not len(sel):
                break
            keep = p.copy()
            self._untangle_rows(p, expected, angles, axes, sel)
            now = int(self._rows_against(p, expected, rows).sum())
            if now >= count:
                p[:] = keep
                break
            count = now
        return count

    def _within_bounds(self, angles) -> np.ndarray:
        """(n_comp,) bool: the bands whose every joint is turned within its fold bound."""
        sm = self._smooth
        row_comp, rows = sm["row_comp"], sm["rows"]
        ok = np.ones(sm["n_comp"], dtype=bool)
        for reg, (lo, hi), a in zip(self.regions, self.fold_free, angles):
            if lo <= a <= hi:
                continue
            hit = row_comp[reg.band[rows] & (row_comp >= 0)]
            ok[np.unique(hit)] = False
        return ok

    def _smooth_creases_inplace(self, p, expected, angles) -> bool:
        """Smooth a crease polygon within its plane where its nodes still turn against.

        A crease node's normal is the triangle of its two crease neighbours and one node off the
        crease. Where the contour zigzags within its plane (an edge loop of a fine mesh: the 80k
        hand's little.end), the node off the crease lies almost on the line of the other two, and
        a small slide of the band turns that triangle over (2 crease nodes at 120 degrees, inside
        a bound of 133, whatever the untangling did). Each crease node turned against or beside a
        node turned against, and its two polygon neighbours, moves towards the midpoint of its
        polygon neighbours (both in the bisecting plane; only its part within the plane: the
        crease's offsets along the plane's normal, which the solve holds, are kept, and so is its
        bisection), up to ``CREASE_PASSES``
        times; per band, the positions with the fewest rows turned against are kept (never more
        than before, nor more crumples). A joint past its fold bound is left alone (its band must
        turn against there), and the passes stop after three that do not improve.
        """
        sm = self._smooth
        rows, row_comp, crease_of = sm["rows"], sm["row_comp"], sm["crease_of"]
        sel = np.flatnonzero(row_comp >= 0)
        bad = rows[sel[self._rows_against(p, expected, sel)]]
        bad = np.concatenate([bad, self._u_nb[bad].ravel()])  # a crease node's move turns its neighbours
        bad = bad[crease_of[bad] >= 0]
        if not len(bad):
            return False
        changed = False
        for k in np.unique(crease_of[bad]):
            lo, hi = self.fold_free[k]
            if not lo <= angles[k] <= hi:
                continue
            cr = np.asarray(self.regions[k].crease, dtype=np.int64)
            m = len(cr)
            prv, nxt = np.roll(cr, 1), np.roll(cr, -1)
            if m < 4 or not (self._u_nb[cr] == nxt[:, None]).any(axis=1).all():
                continue  # not a loop of neighbours in order
            pos = np.full(len(p), -1, dtype=np.int64)
            pos[cr] = np.arange(m)
            comp = np.unique(row_comp[np.isin(rows, cr) & (row_comp >= 0)])
            csel = sel[np.isin(row_comp[sel], comp)]

            def score(x, csel=csel):
                return int(self._rows_against(x, expected, csel).sum()), int(
                    self._rows_against(x, expected, csel, True).sum()
                )

            n = _newell(p, cr)
            best, best_score, stalled = None, score(p), 0
            q = p.copy()
            for _ in range(CREASE_PASSES):
                if stalled >= 3:
                    break
                hit = rows[csel[self._rows_against(q, expected, csel)]]
                hit = np.concatenate([hit, self._u_nb[hit].ravel()])
                at = pos[hit[pos[hit] >= 0]]
                if not len(at):
                    break
                at = np.unique(np.concatenate([at, (at - 1) % m, (at + 1) % m]))
                shift = 0.5 * (q[prv[at]] + q[nxt[at]]) - q[cr[at]]
                q[cr[at]] += shift - np.outer(shift @ n, n)  # within the plane: offsets along n kept
                now = score(q)
                if now[0] < best_score[0] and now[1] <= best_score[1]:
                    best, best_score, stalled = q.copy(), now, 0
                    if now[0] == 0:
                        break
                else:
                    stalled += 1
            if best is not None:
                nodes = np.unique(np.concatenate([cr, rows[csel]]))
                p[nodes] = best[nodes]
                changed = True
        return changed

    def _untangle_tries(self, p, expected, angles, axes, left, keep_crumples: bool = False) -> int:
        """The untangling, then (rows still turned against) the crumples untangled against their
        neighbours' normals alone, kept if no more rows turn against either way (the issue's
        capsule at 120 degrees: 30 crumples -> 0, the same 189 nodes against the half turn)."""
        count = self._untangle_rows(p, expected, angles, axes, left, keep_crumples=keep_crumples)
        if count:
            keep = p.copy()
            self._untangle_rows(p, expected, angles, axes, local_only=True)
            rows = np.flatnonzero(self._smooth["row_comp"] >= 0)
            after = int(self._rows_against(p, expected, rows).sum())
            if after > count:
                p[:] = keep
            else:
                count = after
        return count

    def _pick_fewer_crumples(self, p, other, expected, angles, crumpled_rows) -> None:
        """Per band with a crumple in ``p``, ``other``'s positions where they have fewer crumples and
        its joint is past its fold bound or they turn no more rows against."""
        sm = self._smooth
        rows, row_comp = sm["rows"], sm["row_comp"]
        for c in np.unique(row_comp[crumpled_rows]):
            sel = np.flatnonzero(row_comp == c)
            mine, theirs = (
                (int(self._rows_against(x, expected, sel, True).sum()), int(self._rows_against(x, expected, sel).sum()))
                for x in (p, other)
            )
            if theirs[0] >= mine[0]:
                continue
            nodes = rows[sel]
            past = any(
                reg.band[nodes].any() and not (lo <= a <= hi)
                for reg, (lo, hi), a in zip(self.regions, self.fold_free, angles)
            )
            if past or theirs[1] <= mine[1]:
                p[nodes] = other[nodes]

    def _comp_against(self, points, expected, c: int) -> np.ndarray:
        """:meth:`_rows_against` for the rows of one component (band) ``c``, from index arrays made
        once per band (the candidates' loop tests the bands still undecided one by one)."""
        sm = self._smooth
        cache = sm.setdefault("comp_rows", {})
        hit = cache.get(c)
        if hit is None:
            sel = np.flatnonzero(sm["row_comp"] == c)
            row_at, nbr_at = sm["row_at"][sel], sm["nbr_at"][sel]
            at, inv = np.unique(np.concatenate([row_at, nbr_at.ravel()]), return_inverse=True)
            inv = inv.ravel()
            hit = (sel, sm["tri"][at], inv[: len(sel)], inv[len(sel) :].reshape(-1, 3), sm["rest_bad"][sel])
            cache[c] = hit
        sel, tri, row_at, nbr_at, rest = hit
        q0 = points[tri[:, 0]]
        x = _cross(points[tri[:, 1]] - q0, points[tri[:, 2]] - q0)
        x /= np.maximum(np.sqrt(np.einsum("ij,ij->i", x, x)), 1e-300)[:, None]
        nrm = x[row_at]
        bad = (np.einsum("ij,ij->i", nrm, expected[sel]) < 0.0) | (
            np.einsum("ij,ij->i", nrm, x[nbr_at].sum(axis=1)) < 0.0
        )
        return bad & ~rest

    def _rows_against(self, points, expected, sel=None, local_only: bool = False) -> np.ndarray:
        """Which rows (band nodes and the ring round them; ``sel``: those of them, indices into
        the rows) turn against: their normal against ``expected`` (the motion they should
        follow) or against their neighbours' normals (``local_only``: the latter alone)."""
        sm = self._smooth
        row_at, nbr_at = sm["row_at"], sm["nbr_at"]
        if sel is not None and len(sel) < len(row_at):
            row_at, nbr_at, expected = row_at[sel], nbr_at[sel], expected[sel]
            mask = np.zeros(len(sm["need"]), dtype=bool)
            mask[row_at] = True
            mask[nbr_at.ravel()] = True
            at = np.flatnonzero(mask)
            where = np.zeros(len(sm["need"]), dtype=np.int64)
            where[at] = np.arange(len(at))
            row_at, nbr_at = where[row_at], where[nbr_at]
            tri = sm["tri"][at]
        else:
            if sel is not None:
                expected = expected[sel]
            tri = sm["tri"]
        q0 = points[tri[:, 0]]
        a, b = points[tri[:, 1]] - q0, points[tri[:, 2]] - q0
        x = np.column_stack(
            [
                a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
                a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
            ]
        )
        x /= np.maximum(np.sqrt(np.einsum("ij,ij->i", x, x)), 1e-300)[:, None]
        nrm = x[row_at]
        bad = np.einsum("ij,ij->i", nrm, x[nbr_at].sum(axis=1)) < 0.0
        if not local_only:
            bad |= np.einsum("ij,ij->i", nrm, expected) < 0.0
        rest = sm.get("rest_bad")  # rows already turned against at rest are not the joints' doing
        if rest is not None:
            bad &= ~(rest if sel is None else rest[sel])
        return bad

    def _repair_inplace(self, p, expected, comps=None, passes: int = REPAIR_PASSES, last=None):
        """Flatten what still turns against (in the bands ``comps``, a mask over the components;
        default all): the rows (indices into them) still turned against.

        A node whose normal turns against the motion it should follow is a bump the solve left
        (a band's inner side, compressed, bulging near its ends). Its neighbours (its normal is
        their triangle's), and ``REPAIR_RINGS`` rings more (one more each pass), move to the
        membrane through the patch's boundary: each node the mean of its neighbours, one sparse
        solve of the patch. The creases (they bisect) and the rings the tangent condition holds
        stay where they are, and so does everything outside the band and the ring round it.

        Per band, the positions with the fewest rows turned against over the passes are kept,
        the candidate's own included: a membrane patch can turn more over than it flattens (a
        kitten tip at 105 degrees, 3 rows -> 8, which the untangling then left at 5). ``last``, if
        given, receives the last pass's positions (of the rows of ``comps``).
        """
        sm = self._smooth
        nb = self._u_nb
        rows, movable, row_comp = sm["rows"], sm["movable"], sm["row_comp"]
        sel = np.flatnonzero(row_comp >= 0)  # rows no free node touches cannot change
        if comps is not None:
            sel = sel[comps[row_comp[sel]]]
        n_comp = sm["n_comp"]
        best = p.copy()
        best_count = np.full(n_comp, np.inf)
        first = sel

        def keep_best(flag):
            """Per band among ``sel``, this pass's positions where fewer rows turn against."""
            hit = row_comp[sel]
            count = np.bincount(hit[flag], minlength=n_comp).astype(float)
            live = np.zeros(n_comp, dtype=bool)
            live[hit] = True
            better = live & (count < best_count)
            if better.any():
                nodes = rows[first[better[row_comp[first]]]]
                best[nodes] = p[nodes]
                best_count[better] = count[better]

        fewest, stalled = np.inf, 0
        for k in range(passes + 1):
            flag = self._rows_against(p, expected, sel)
            keep_best(flag)
            bad = rows[sel[flag]]
            if not len(bad) or k == passes:
                break
            if len(bad) >= fewest:
                stalled += 1
                if stalled >= 2:  # what is left does not flatten: stop
                    break
            else:
                fewest, stalled = len(bad), 0
            # from now on only the bands that still turn against
            sel = sel[np.isin(row_comp[sel], np.unique(row_comp[sel[flag]]))]
            patch = np.zeros(len(nb), dtype=bool)
            patch[bad] = True
            patch[nb[bad].ravel()] = True
            for _ in range(REPAIR_RINGS + k):
                patch[nb[patch].ravel()] = True
            patch &= movable
            idx = np.flatnonzero(patch)
            if not len(idx):
                break
            col = np.full(len(nb), -1, dtype=np.int64)
            col[idx] = np.arange(len(idx))
            r = np.repeat(np.arange(len(idx)), 3)
            c = nb[idx].ravel()
            inside = col[c] >= 0
            a = csr_matrix(
                (np.full(int(inside.sum()), -1.0 / 3.0), (r[inside], col[c[inside]])), shape=(len(idx),) * 2
            ) + diags(np.ones(len(idx)))
            rhs = np.zeros((len(idx), 3))
            np.add.at(rhs, r[~inside], p[c[~inside]] / 3.0)
            p[idx] = splu(a.tocsc()).solve(rhs)
        nodes = rows[first]
        if last is not None:  # the last pass's positions too
            last[nodes] = p[nodes]
        p[nodes] = best[nodes]
        return first[self._rows_against(p, expected, first)]

    def _untangle_rows(
        self,
        p,
        expected,
        angles,
        axes,
        left=None,
        iterations: int = UNTANGLE_ROW_STEPS,
        local_only: bool = False,
        keep_crumples: bool = False,
    ) -> int:
        """Untangle what the repair left turned against; the number of rows still turned against.

        The membrane repair cannot move the creases, and a band three or four rings wide has
        little else to move: a node next to a crease keeps a neighbour triangle turned over.
        Here every row still turned against, with ``UNTANGLE_ROW_RINGS`` rings round its
        neighbours, is moved down the gradient of a barrier on the rows nearby,

            ``E = sum_r max(0, tau - n_r . e_r)^2 + max(0, tau - n_r . m_r)^2``,

        ``n_r`` a row's normal (its neighbour triangle's), ``e_r`` the motion it should follow
        and ``m_r`` its neighbours' mean normal (held per step), ``tau = UNTANGLE_ROW_MARGIN``:
        only the rows near turning against weigh, so the rest of the band keeps its shape. A
        crease node moves only within its crease's plane (its offset along the plane's normal
        is kept), so the crease keeps bisecting; the tangent condition's rings and everything
        outside the band and its ring stay. Each step moves the fastest node by at most a
        tenth of its shortest edge, halved when the barrier grows. The descent runs until the
        barrier is 0, ``UNTANGLE_ROW_SETTLE`` steps after no row is turned against, or
        ``UNTANGLE_ROW_STALL`` steps after the fewest turned against last fell (at most
        ``iterations``): a fixed count of 60 steps stopped the 80k-node hand's index.middle at
        its limit one row short (it clears at step 79; the count a band needs grows with its
        rings). The positions with the fewest rows turned against are kept (never more than
        before). With ``keep_crumples``, only positions with no more rows against their
        neighbours' normals than at the start are kept (the descent can trade rows turned
        against the half turn for crumples: the issue's capsule at 90 degrees, 223 rows and no
        crumple -> 212 and 6; :meth:`_smooth_inplace` tries it that way too where a crumple is
        left, and keeps it per band past its fold bound).
        """
        sm = self._smooth
        rows, slide = sm["rows"], sm["slide"]
        nb = self._u_nb
        sel = np.flatnonzero(sm["row_comp"] >= 0)
        if left is None:  # not known: test
            left = sel[self._rows_against(p, expected, sel, local_only)]
        bad = rows[left]
        outer = sm["outer"]
        if len(outer):  # the rigid nodes beyond the ring the repair may have turned over
            bad = np.concatenate([bad, outer[self._outer_over(p, angles, axes, None, local_only)]])
        if not len(bad):
            return 0
        patch = np.zeros(len(nb), dtype=bool)
        patch[nb[bad].ravel()] = True
        for _ in range(UNTANGLE_ROW_RINGS):
            patch[nb[patch].ravel()] = True
        patch &= slide
        if not patch.any():
            return len(bad)
        # each connected piece of the patch descends by itself: one global step, limited by the
        # stiffest node anywhere, slowed every band by the worst one (the 80k hand's index.middle
        # stayed folded with the other fingers' bands past their limits)
        _, piece = connected_components(_graph(nb, patch), directed=False)
        idx_all = np.flatnonzero(patch)
        for k in np.unique(piece[idx_all]):
            self._untangle_piece(
                p, expected, angles, axes, idx_all[piece[idx_all] == k], iterations, local_only, keep_crumples
            )
        return int(self._rows_against(p, expected, sel, local_only).sum())

    def _outer_near(self, nodes) -> np.ndarray:
        """Indices into ``outer`` (the rigid nodes beyond the bands' ring) of those whose triangle
        has a corner among ``nodes`` (a band's rows)."""
        outer = self._smooth["outer"]
        if not len(outer):
            return np.zeros(0, dtype=np.int64)
        return np.flatnonzero(np.isin(self._u_nb[outer], nodes).any(axis=1))

    def _band_score(self, x, expected, angles, axes, sel, near) -> tuple:
        """A band's rows ``sel`` at positions ``x``: (turned against, crumples), the first with the
        rigid nodes ``near`` beyond its ring that are turned over. Where the repair's last pass or
        another start moves the ring far, it can turn a node beyond it over, which the rows alone
        do not show (the 20k hand's thumb.middle at 115 degrees: a ring node moved by two edges
        and its neighbour beyond turned over, from the kept last pass)."""
        return (
            int(self._rows_against(x, expected, sel).sum()) + int(self._outer_over(x, angles, axes, near).sum()),
            int(self._rows_against(x, expected, sel, True).sum()),
        )

    def _outer_over(self, p, angles, axes, which=None, local_only: bool = False) -> np.ndarray:
        """Which of the rigid nodes beyond the band's ring (``which``: indices into them, None: all)
        are turned over: against their neighbours' normals or (unless ``local_only``) against their
        part's turn."""
        sm = self._smooth
        nb = self._u_nb
        sel = slice(None) if which is None else which
        outer = sm["outer"][sel]
        turn = _class_rotations(sm["outer_shares"], angles, axes)
        e_out = np.einsum("nij,nj->ni", turn[sm["outer_cls"][sel]], sm["outer_normals"][sel])
        over = _sharpness_at(p, nb, outer) < 0.0
        if not local_only:
            over |= np.einsum("ij,ij->i", _normals_at(p, nb, outer), e_out) < 0.0
        return over

    def _untangle_piece(
        self, p, expected, angles, axes, idx, iterations: int, local_only: bool = False, keep_crumples: bool = False
    ) -> None:
        """The descent of :meth:`_untangle_rows` over one connected piece ``idx`` of its patch (``p``
        changed in place, only if fewer rows nearby are turned against)."""
        sm = self._smooth
        row_of, crease_of = sm["row_of"], sm["crease_of"]
        nb = self._u_nb
        # the rows whose normal a move of the patch changes: those with a patch node in their triangle
        watch = np.zeros(len(nb), dtype=bool)
        watch[nb[idx].ravel()] = True  # a node's triangle holds its neighbours: the patch's neighbours
        w = np.flatnonzero(watch)
        wr = row_of[w]
        keep = wr < 0
        keep[~keep] = ~sm["rest_bad"][wr[~keep]]
        w, wr = w[keep], wr[keep]
        e = np.empty((len(w), 3))
        e[wr >= 0] = expected[wr[wr >= 0]]
        out = np.flatnonzero(wr < 0)  # rigid nodes beyond the ring (a patch at the band's edge): their part's turn
        if len(out):
            nodes = w[out]
            e[out] = _normals_at(self.bind, nb, nodes)
            for k, u in axes:
                turn = self.regions[k].weights[nodes]
                e[out] = _rotate_vectors(e[out], u, angles[k] * turn)
            rest_ok = _sharpness_at(self.bind, nb, nodes) >= 0.0  # folded at rest: not the joints' doing
            w, e = (
                w[np.concatenate([np.flatnonzero(wr >= 0), out[rest_ok]])],
                np.concatenate([e[wr >= 0], e[out[rest_ok]]]),
            )
        tri = nb[w]
        at = np.full(len(nb), -1, dtype=np.int64)
        at[idx] = np.arange(len(idx))
        tri_at = at[tri]  # (k, 3) patch index of each triangle corner, -1 where it is held
        # each crease node's plane normal (the crease's Newell normal, kept along the steps)
        ck = crease_of[idx]
        plane_n = np.zeros((len(idx), 3))
        for k in np.unique(ck[ck >= 0]):
            plane_n[ck == k] = _newell(p, self.regions[int(k)].crease)
        near = nb[idx]
        h = np.linalg.norm(p[near] - p[idx][:, None], axis=2).min(axis=1)
        tau = UNTANGLE_ROW_MARGIN
        wnb = nb[w]

        def state(x):
            q0 = x[tri[:, 0]]
            a, b = x[tri[:, 1]] - q0, x[tri[:, 2]] - q0
            big = _cross(a, b)
            size = np.maximum(np.linalg.norm(big, axis=1), 1e-300)
            nrm = big / size[:, None]
            allx = _normals_at(x, nb, wnb)  # (k, 3, 3): the rows' neighbours' normals
            m = allx.sum(axis=1)
            m /= np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-300)
            g1 = np.einsum("ij,ij->i", nrm, e) if not local_only else np.full(len(nrm), 2.0)  # no weight
            g2 = np.einsum("ij,ij->i", nrm, m)
            energy = float((np.maximum(0.0, tau - g1) ** 2).sum() + (np.maximum(0.0, tau - g2) ** 2).sum())
            against = g2 < 0.0
            count = (int((against | (g1 < 0.0)).sum()), int(against.sum()))  # turned against, crumples
            return energy, count, nrm, size, g1, g2, m

        x = p.copy()
        energy, count, nrm, size, g1, g2, m = state(x)
        best, best_count = x[idx].copy(), count[0]
        crumples = count[1]  # rows against their neighbours' normals (keep_crumples: no more than these)
        step = UNTANGLE_ROW_STEP
        since = 0  # steps since the fewest rows turned against last fell (or since it reached 0)
        for _ in range(iterations):
            if energy == 0.0:
                break
            since += 1
            if since > (UNTANGLE_ROW_SETTLE if best_count == 0 else UNTANGLE_ROW_STALL):
                break
            # dE/dN for each row's unnormalised normal N = (b - a) x (c - a)
            v = -2.0 * np.maximum(0.0, tau - g1)[:, None] * (e - g1[:, None] * nrm)
            v += -2.0 * np.maximum(0.0, tau - g2)[:, None] * (m - g2[:, None] * nrm)
            v /= size[:, None]
            q = x[tri]
            grads = (
                _cross(q[:, 1] - q[:, 2], v),  # dE/da = (b - c) x v
                _cross(q[:, 2] - q[:, 0], v),  # dE/db = (c - a) x v
                _cross(q[:, 0] - q[:, 1], v),  # dE/dc = (a - b) x v
            )
            grad = np.zeros((len(idx), 3))
            for corner, gc in enumerate(grads):
                ok = tri_at[:, corner] >= 0
                np.add.at(grad, tri_at[ok, corner], gc[ok])
            grad -= np.einsum("ij,ij->i", grad, plane_n)[:, None] * plane_n  # creases slide in their planes
            gmax = np.linalg.norm(grad, axis=1)
            scale = np.max(gmax / np.maximum(h, 1e-300))
            if not scale > 0:
                break
            trial = x.copy()
            trial[idx] = x[idx] - (step / scale) * grad
            t_energy, t_count, *rest = state(trial)
            if t_energy >= energy:
                step *= 0.5
                if step < 1e-4:
                    break
                continue
            x = trial
            energy, count = t_energy, t_count
            nrm, size, g1, g2, m = rest
            step = min(step * 1.5, UNTANGLE_ROW_STEP)
            if keep_crumples and count[1] > crumples:
                continue
            if count[0] < best_count:
                best, best_count, since = x[idx].copy(), count[0], 0
            elif count[0] == best_count == 0:
                best = x[idx].copy()
        if best_count < state(p)[1][0]:  # else no better: keep the repair's positions
            p[idx] = best

    def _factorise_bi(self):
        """Least squares of the turned Laplacian coordinates over the band and one ring around it,
        the crease (and the tangent rings) held: the normal equations, factorised once."""
        nb = np.asarray(self.mesh.neighbors, dtype=np.int64)
        n = len(nb)
        free = self.band & ~self.held
        rows_mask = self.band.copy()
        rows_mask[nb[self.band].ravel()] = True  # the ring just outside joins the rigid parts smoothly
        r_idx = np.flatnonzero(rows_mask)
        ri = np.repeat(np.arange(len(r_idx)), 4)
        ci = np.concatenate([r_idx[:, None], nb[r_idx]], axis=1).ravel()
        vals = np.tile([1.0, -1.0 / 3.0, -1.0 / 3.0, -1.0 / 3.0], len(r_idx))
        lap = csr_matrix((vals, (ri, ci)), shape=(len(r_idx), n)).tocsc()
        u_idx = np.flatnonzero(free)
        known = np.ones(n, dtype=bool)
        known[u_idx] = False
        self.free = u_idx
        self._bi_lu_cols = lap[:, u_idx].tocsr()
        self._bi_known = lap[:, np.flatnonzero(known)].tocsr()
        self._bi_known_idx = np.flatnonzero(known)
        m = (self._bi_lu_cols.T @ self._bi_lu_cols).tocsc()
        self._bi_lu = splu(m) if len(u_idx) else None
        self._bi_rows = r_idx
        self.delta = self.bind[r_idx] - self.bind[nb[r_idx]].mean(axis=1)
        self.node_turns = []
        for reg in self.regions:
            w = reg.weights[r_idx]
            e = np.flatnonzero(w > 0)
            self.node_turns.append((e, w[e]))

    def clamp(self, angles) -> np.ndarray:
        """The angles clamped to each joint's limits."""
        a = np.asarray(angles, dtype=np.float64).ravel()
        lo = np.array([j.limits[0] for j in self.joints])
        hi = np.array([j.limits[1] for j in self.joints])
        return np.clip(a, lo, hi)

    def pose(self, angles, clamp: bool = True) -> np.ndarray:
        """Node positions at the joint turns ``angles`` (radians, one per joint, in the rig's joint order).

        Returns
        -------
        (n, 3) float64

        Raises
        ------
        ParameterError
            Angles of the wrong count or not finite; a hinge whose two vertices coincide.
        """
        angles = np.asarray(angles, dtype=np.float64).ravel()
        if len(angles) != len(self.joints):
            raise ParameterError(f"{len(self.joints)} joints but {len(angles)} angles")
        if not np.isfinite(angles).all():
            bad = np.flatnonzero(~np.isfinite(angles))
            raise ParameterError(
                f"joint angles must be finite: {len(bad)} are not (first: joint {self.joints[int(bad[0])].name!r})"
            )
        if clamp:
            angles = self.clamp(angles)
        p = self.bind.copy()
        if not np.any(angles != 0):
            return p  # a straight rig moves nothing (exactly)
        bi = getattr(self, "_bi_lu", None) is not None
        plane = self._plane is not None
        lap = self._lu is not None or bi
        d = self.delta.copy() if lap else None
        axes = []  # (joint, hinge direction) in the order turned
        pm = np.broadcast_to(np.eye(3), (self._n_parts, 3, 3)).copy()  # each rigid part's motion x -> pm x + pt
        pt = np.zeros((self._n_parts, 3))
        node_part = self._node_part

        def at(i):  # a node's position now (a rigid one through its part's motion so far)
            c = node_part[i]
            return p[i] if c < 0 else pm[c] @ self.bind[i] + pt[c]

        for k in self.order:
            theta = angles[k]
            if theta == 0.0:
                continue
            jt = self.joints[k]
            a, b = jt.axis_vertices
            p[a], p[b] = at(a), at(b)
            u = p[b] - p[a]
            length = np.linalg.norm(u)
            if not length > 0:
                raise ParameterError(f"joint {jt.name!r}: its axis vertices {a} and {b} coincide")
            u = u / length
            axes.append((k, u))
            idx, w = self.affected[k], self.turns[k]
            ang = theta * w
            origin = p[a].copy()
            p[idx] = _rotate(p[idx], origin, u, ang)
            sel = self._part_turns[k]
            if len(sel):  # the rigid parts beyond: their motion composed with this turn
                r = _rotate_vectors(np.eye(3), u, np.full(3, theta)).T  # columns: the turned axes
                pm[sel] = r @ pm[sel]
                pt[sel] = (pt[sel] - origin) @ r.T + origin
            if lap:
                e, we = self.node_turns[k]
                d[e] = _rotate_vectors(d[e], u, theta * we)
        self.last_axes = axes
        if len(self._rigid_nodes):
            q = self.bind[self._rigid_nodes]
            c = self._rigid_part
            p[self._rigid_nodes] = np.einsum("nij,nj->ni", pm[c], q) + pt[c]
        if plane:
            blend = p.copy() if self._smooth is not None else None
            p[self.free] = self._solve_plane(p, d)
            if self._smooth is not None:
                self._smooth_inplace(p, angles, axes, blend, d)
        elif bi:
            rhs = self._bi_lu_cols.T @ (d - self._bi_known @ p[self._bi_known_idx])
            p[self.free] = self._bi_lu.solve(rhs)
        elif lap:
            rhs = d.copy()
            np.add.at(rhs, self._known_rows, p[self._known_cols] / 3.0)
            p[self.free] = self._lu.solve(rhs)
        elif self.relax in ("paper", "star") and self.relax_steps > 0:
            p = self._relax_explicit(p)
        if self.untangle and self._smooth is None:  # relax="smooth" repairs folds its own way
            self._untangle_inplace(p)
        return p

    def _relax_explicit(self, p):
        prm = replace(self.params or SolverParams(), phi_target="rest", eps_target="rest")
        full = self.rest if self.rest is not None else capture_rest_shape(self.mesh)
        rest = full if self.relax == "star" else RestShape(eps=full.eps, phi=full.phi)
        solver = Solver(self.mesh, prm, rest=rest)
        solver.set_points(p)
        solver.nail(np.flatnonzero(~self.band | self.held))
        solver.step(self.relax_steps)
        return solver.points.copy()

    def articulation_angles(self, points=None) -> np.ndarray:
        """The paper's articulation angle of every joint (radians) at ``points`` (default: the bind pose)."""
        p = self.bind if points is None else points
        return np.array([articulation_angle(self.mesh, j, p, r) for j, r in zip(self.joints, self.regions)])


def pose_joints(
    mesh,
    joints,
    angles,
    *,
    rest: RestShape | None = None,
    relax_steps: int = 200,
    params: SolverParams | None = None,
    regions=None,
    relax: str = "smooth",
    clamp: bool = True,
) -> np.ndarray:
    """The mesh with its joints turned by ``angles`` (radians), the bands keeping their shape.

    Parameters
    ----------
    mesh : SimplexMesh
        At its bind pose (``mesh.points`` is not modified).
    joints : sequence of Joint
        Any order: a joint whose crease another joint's moving side holds is
        turned after that one (a chain from the body out).
    angles : sequence of float
        One turn per joint, clamped to its limits unless ``clamp`` is False.
    rest : RestShape, optional
        The shape the ``"paper"`` and ``"star"`` relaxations keep (default: the bind pose's).
    relax_steps : int
        Steps of those relaxations (0: the blend alone).
    params : SolverParams, optional
        Their weights and damping.
    regions : sequence of JointRegions, optional
        :func:`joint_regions` of each joint, if already computed.
    relax : str
        One of :data:`RELAX_KINDS`.

    Returns
    -------
    (n, 3) float64

    Raises
    ------
    ParameterError
        Joints and angles of different lengths, angles that are not finite, a
        degenerate axis, an unknown ``relax``.
    ContourError
        See :func:`joint_regions`.
    """
    joints = list(joints)
    angles = np.asarray(angles, dtype=np.float64).ravel()
    if len(angles) != len(joints):
        raise ParameterError(f"{len(joints)} joints but {len(angles)} angles")
    if not np.isfinite(angles).all():
        raise ParameterError("joint angles must be finite")
    if not np.any(angles != 0):
        return np.array(mesh.points, dtype=np.float64)
    rig = JointRig(mesh, joints, relax=relax, relax_steps=relax_steps, params=params, rest=rest, regions=regions)
    return rig.pose(angles, clamp=clamp)


def joint_bone(mesh, joint: Joint, regions: JointRegions | None = None):
    """Where a joint's bone goes: from the crease's centre along the moving part, X on the hinge.

    Returns
    -------
    head, tail : (3,) float64
        The bone runs from the crease's centroid towards the moving part's
        centroid, half as long as the moving part reaches.
    x_axis : (3,) float64
        The hinge direction made square to the bone (a unit vector): turning
        the bone about its X axis by ``theta`` is turning the joint by ``theta``.

    Raises
    ------
    ParameterError
        A degenerate hinge (axis vertices coincide, or the hinge runs along the bone).
    """
    reg = joint_regions(mesh, joint) if regions is None else regions
    p = np.asarray(mesh.points, dtype=np.float64)
    head = p[reg.crease].mean(axis=0)
    far = p[reg.moving_side]
    direction = far.mean(axis=0) - head
    direction /= np.linalg.norm(direction)
    length = 0.5 * float(np.linalg.norm(far - head, axis=1).max())
    a, b = joint.axis_vertices
    u = p[b] - p[a]
    u -= (u @ direction) * direction
    if not np.linalg.norm(u) > 1e-12 * length:
        raise ParameterError(f"joint {joint.name!r}: its hinge runs along the bone; pick other axis vertices")
    return head, head + length * direction, u / np.linalg.norm(u)


def axis_vertices_along(points, contour, direction, offset=None) -> tuple:
    """Two nodes of ``contour`` whose line runs closest to ``direction`` (a hinge from a bone's roll).

    The chord is taken across the contour's plane, through the point
    ``centre + offset`` (default: the centre): of all pairs of contour nodes,
    the pair on the contour's two sides along ``direction`` projected into
    its plane, nearest the line through that point.

    Returns
    -------
    (int, int)
        Ordered so that ``P[b] - P[a]`` points along ``direction``.

    Raises
    ------
    ParameterError
        A direction along the contour's normal (no hinge across it).
    """
    p = np.asarray(points, dtype=np.float64)
    nodes = _nodes(contour)
    q = p[nodes]
    c = q.mean(axis=0)
    nrm = _cross(q - c, np.roll(q, -1, axis=0) - c).sum(axis=0)
    nrm /= np.linalg.norm(nrm)
    d = np.asarray(direction, dtype=np.float64)
    d = d - (d @ nrm) * nrm
    if not np.linalg.norm(d) > 1e-9 * max(np.linalg.norm(direction), 1e-300):
        raise ParameterError("the hinge direction runs along the contour's normal: no hinge across the contour")
    d /= np.linalg.norm(d)
    o = c if offset is None else c + np.asarray(offset, dtype=np.float64)
    side = _cross(nrm, d)  # in the plane, square to the hinge
    x = (q - o) @ d
    y = (q - o) @ side
    # nearest the line on either end (small |y| relative to the contour's size), far along it
    size = np.ptp(x) + 1e-300
    score_a = np.abs(y) / size - 0.05 * (-x) / size
    score_b = np.abs(y) / size - 0.05 * x / size
    ia = int(np.argmin(np.where(x < 0, score_a, np.inf)))
    ib = int(np.argmin(np.where(x > 0, score_b, np.inf)))
    return int(nodes[ia]), int(nodes[ib])


def propose_axis_vertices(
    mesh, moving, reference, face=None, bend=None, offset: float = 0.0, limits=None, regions=None
) -> tuple:
    """The axis vertices a "joint from selection" proposes: across the limb, square to its bending plane.

    The limb runs from the reference contour's centre to the moving one's
    (and on to the face). The bending plane contains the limb and ``bend``,
    the direction the limb bends towards (default: the one of least spread
    of the moving contour, its thinner way, as a finger bends towards its palm).
    The hinge is square to that plane, on the moving contour, moved by
    ``offset`` (a fraction of the contour's radius) towards the bend.

    With ``limits`` (radians, low and high), the hinge moves further towards
    the bend, by steps of 0.05 of the radius up to 1.5, until the band's fold
    bound (:func:`fold_free_range`) covers the limits with 5 % to spare: the
    nearer the hinge lies to the skin on the bend's side, the less that skin
    must shorten. If no shift covers them, the one with the widest bound on
    the limits' worse side is returned. ``regions``: the joint's
    :func:`joint_regions` if known (they do not depend on the hinge).

    Returns
    -------
    (int, int)

    Raises
    ------
    ContourError
        The two contours share nodes.
    ParameterError
        No limb to go across (the contours' centres and the face's coincide).
    """
    return hinge_candidates(mesh, moving, reference, face, bend, offset, limits, regions, n_more=0)[0][1]


HINGE_STEP = 0.1  # of the contour's radius: between the candidate hinges hinge_candidates offers past the first
HINGE_MAX_SHIFT = 1.5  # of the radius: the furthest a hinge moves towards the bend


def hinge_candidates(
    mesh, moving, reference, face=None, bend=None, offset: float = 0.0, limits=None, regions=None, n_more: int = 4
) -> list:
    """The hinge :func:`propose_axis_vertices` proposes, then up to ``n_more`` others along the bend.

    The first is the geometric proposal (for ``limits``: the first shift whose estimated fold
    bound covers them, see :func:`propose_axis_vertices`). The others are the hinges at shifts
    ``offset, offset + HINGE_STEP, ...`` up to :data:`HINGE_MAX_SHIFT` of the contour's radius
    towards the bend, then ``offset - HINGE_STEP, ...`` down to the limb's centre (last: ``offset``
    is the shift asked for at least), each a pair of nodes not offered before.
    The estimate is no guide among them (measured on bob's tip 4869, the hinges at 0.1-0.2 of the
    radius pose fold-free to 120 degrees, the one at 0.3 folds at 81, the estimate's 0.75 at 97),
    so a caller measuring each (:func:`~.joint_range.propose_measured_axis`) picks one.

    Returns
    -------
    list of (float, (int, int))
        The shift (a fraction of the radius towards the bend) and the axis vertices.
    """
    p = np.asarray(mesh.points, dtype=np.float64)
    m = _nodes(moving)
    if np.intersect1d(m, _nodes(reference)).size:
        raise ContourError("the moving and reference contours share nodes")
    q = p[m]
    c = q.mean(axis=0)
    limb = c - p[_nodes(reference)].mean(axis=0)
    if face is not None:
        limb = limb + (p[_face_nodes(mesh, int(face))].mean(axis=0) - c)
    size = np.linalg.norm(limb)
    if not size > 1e-12 * (np.ptp(q, axis=0).max() + 1e-300):
        raise ParameterError("no limb to propose a hinge across: the contours' centres coincide")
    limb /= size
    flat = (q - c) - np.outer((q - c) @ limb, limb)
    if bend is None:
        _, _, vt = np.linalg.svd(flat, full_matrices=False)
        across = [v for v in vt if abs(v @ limb) < 0.5]  # the flattened contour has no spread along the limb
        bend = across[-1] if across else vt[0]
    bend = np.asarray(bend, dtype=np.float64)
    bend = bend - (bend @ limb) * limb
    bend /= np.linalg.norm(bend)
    hinge = _cross(limb, bend)
    radius = float(np.linalg.norm(flat, axis=1).mean())

    def at(shift):
        return axis_vertices_along(p, m, hinge, offset=shift * radius * bend)

    first_shift, first = float(offset), at(offset)
    if limits is not None:
        lo, hi = (float(x) for x in limits)
        if regions is None:
            regions = joint_regions(
                mesh, Joint(moving, reference, face, axis_vertices=(int(m[0]), int(m[len(m) // 2])))
            )
        best, best_margin = None, -np.inf
        for shift in np.arange(offset, max(offset, HINGE_MAX_SHIFT) + 1e-9, 0.05):
            axis = at(shift)
            if axis[0] == axis[1]:
                continue
            # every backward chord counts here (every_chord): the in-plane pairs alone move 4 of
            # bench_joints table 7's 44 geometric hinges, and fertility tip 8227's then folds from
            # 101.9 degrees (112.5 fold-free before) under an estimate of 102.5
            b_lo, b_hi = fold_free_range(
                mesh, Joint(moving, reference, face, axis_vertices=axis), regions, every_chord=True
            )
            margin = min(b_hi / 1.05 - hi, lo - b_lo / 1.05)
            if margin >= 0:
                best, best_margin = (float(shift), axis), margin
                break
            if margin > best_margin:
                best, best_margin = (float(shift), axis), margin
        if best is not None:
            first_shift, first = best
    out, seen = [(first_shift, first)], {first}
    if n_more > 0:
        grid = np.arange(offset, max(offset, HINGE_MAX_SHIFT) + 1e-9, HINGE_STEP)
        below = np.arange(offset - HINGE_STEP, -1e-9, -HINGE_STEP) if offset > 0 else np.zeros(0)
        for shift in list(grid) + list(below):
            axis = at(shift)
            if axis[0] != axis[1] and axis not in seen:
                out.append((float(shift), axis))
                seen.add(axis)
            if len(out) > n_more:
                break
    return out
