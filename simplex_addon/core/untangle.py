"""Untangling a fitted simplex mesh on its target: no folded node, no self-intersection (issue 12, item 3).

A metamorphosis's copy (A's mesh fitted onto B, :func:`~.metamorphosis.plan_morph`) can lie on
B and still be no valid surface: folded nodes (:func:`~.fitting.fold_count`), sheets turned
over on B (faces whose vector area points against B's normal: the middle sheet of an S-fold,
which the fold test does not see), and sheets crossing each other (:mod:`~.intersect`). The
morph's last frames are the copy, so they fold and cross there too.

:func:`untangle` moves positions only (every node keeps its three neighbours). The bad nodes
(folded, on a face turned against B, or on a face whose fan crosses another face's) are grown
by 2, 4, 8 or 16 rings into regions; inside each region, with the rim held, the nodes are
relaxed *on B*: each sweep moves every node of the region part of the way to the mean of its
three neighbours (the umbrella step), then back onto B by closest points. With the rim held
this tends to a discrete harmonic map of the region onto B (Tutte's embedding in a chart of B,
where the region is a disc with a convex rim), which spreads a sheet piled onto its neighbours
and turns a mirrored one back. A region's new positions are kept where it has fewer bad nodes;
rounds go on while some region is kept. The repair as a whole is kept only if neither the
folded nodes nor the crossing pairs rose and one fell, and if the fit both ways
(:func:`~.metamorphosis.surface_distances`) stays within the issue's targets (mean 0.5 %, p95
2 % of B's diagonal), or, for a copy already past them, is no worse.

Not repaired (the input comes back, with a note): a copy that covers B more than once
(:func:`target_cover`: its faces' vector areas along B's normal over B's area; the copies of
spot -> bob and armadillo -> torus.off read 2.4, wrapping B with their sheets facing the same
way), which no move of nodes within regions unwinds, and a copy with most of its nodes bad. A
copy with nothing bad comes back as the same object. (:func:`~.metamorphosis.plan_morph` now plans
a genus-0 copy that wraps B again from A's evened spherical embedding, ``_sphere_start``, and keeps
the copy covering B once: spot -> bob 0.99.)

The 3-D relaxations keep the order of sheets that the fit piled on a curved part of B (a limb of A
crowded there): closest points are no chart, so the piled sheets fold again. :func:`chart_untangle`,
which the plan's hook :func:`untangle_copy` runs first, lays each bad patch out in a real chart of B:
B's triangles within some rings of the patch's closest triangles, if they form a disc, are flattened
one-to-one (the rim on a circle, Floater's mean-value weights inside), the copy's nodes on them are
put at their neighbours' mean there (Tutte's layout, the rim held) and lifted back onto B through
the chart. Measured on the plan's copies (benchmarks/bench_untangle.py --copies, one run): spot ->
bob 166 folds / 6,660 crossings -> 0 / 0 in 20 s (the relaxations alone: 78 / 292 in 237 s);
armadillo -> torus.off 255 / 2,458 -> 2 / 30 in 72 s (the relaxations alone: unchanged, 144 s). Where
B's patch is a band round a tube (no disc), it is laid on a flat cylinder instead, and copy faces wound
round the tube are unwound: armadillo -> torus.off 2 / 30 -> 0 / 0.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .errors import ParameterError
from .fitting import FoldTest, MeshTarget
from .geometry import face_fans, node_areas
from .mesh import SimplexMesh, face_walk

__all__ = [
    "UntangleResult",
    "bad_nodes",
    "chart_untangle",
    "even_crowd",
    "fit_of",
    "relax_copy",
    "target_cover",
    "untangle",
    "untangle_copy",
]

#: Rings the bad nodes are grown by, tried in turn in each round (the first that clears them is kept).
RINGS = (2, 4, 8, 16)
#: Rounds of (bad nodes, regions, relaxation) while the count falls.
ROUNDS = 6
#: Umbrella sweeps on B per relaxation (about the square of the region's width in rings).
SWEEPS = 60
#: The copy's signed cover of B above which it is not repaired: it wraps B more than once (a
#: positions-only repair within regions cannot unwind that; armadillo -> torus.off's copy: 2.38).
MAX_COVER = 1.25
#: Share of the nodes bad (folded, turned against B or on crossing faces) above which the copy is not repaired:
#: the regions would be the whole copy. Two runs' sphere -> fertility.off copies: at 57 %, 112 s of relaxation
#: that traded folds for crossings (613 -> 650, 16,657 -> 13,480: not kept); at 42 %, 89 s for 376 -> 346
#: folded nodes and 10,993 -> 8,523 crossings (kept, within the fit's targets).
MAX_BAD = 0.5
#: Part of the way to the neighbours' mean each sweep moves a node.
STEP = 0.6
#: :func:`even_crowd`: rings around the bad nodes evened, rounds, sweeps a round, the weights' feedback exponent, and
#: rounds between counts of the folds and crossings (spot -> bob's copy: 166 folds / 6,660 crossings).
EVEN_RINGS = 4
EVEN_ROUNDS = 30
EVEN_SWEEPS = 40
EVEN_GAMMA = 0.5
EVEN_CHECK = 3
#: The fit's targets (issue 12): mean and 95th percentile, both ways, as fractions of B's diagonal.
MEAN_TOL = 0.005
P95_TOL = 0.02


@dataclass
class UntangleResult:
    """What :func:`untangle` did.

    Attributes
    ----------
    mesh : SimplexMesh
        The repaired mesh (the input itself when nothing was repaired or the repair was not taken).
    folds, crossings, inverted : tuple of int
        Folded nodes, crossing triangle pairs and faces facing against B, before and after
        (``crossings`` empty when not counted: a copy wrapping B more than once).
    cover : tuple of float
        (signed, unsigned) cover of B by the input (:func:`target_cover`).
    accuracy : tuple of dict
        :func:`~.metamorphosis.surface_distances` before and after (empty when not measured).
    moved : int
        Nodes whose position changed.
    taken : bool
        Whether the repair was kept (False: nothing to do, or it would have worsened the fit).
    note : str
        Why it was not taken, or empty.
    seconds : float
    """

    mesh: SimplexMesh
    folds: tuple = (0, 0)
    crossings: tuple = (0, 0)
    inverted: tuple = (0, 0)
    cover: tuple = ()
    accuracy: tuple = field(default_factory=lambda: ({}, {}))
    moved: int = 0
    taken: bool = False
    note: str = ""
    seconds: float = 0.0


def _face_nodes(mesh: SimplexMesh, faces: np.ndarray) -> np.ndarray:
    """Node indices of the given faces (concatenated)."""
    off = np.asarray(mesh.face_offsets, dtype=np.int64)
    fv = np.asarray(mesh.face_vertices, dtype=np.int64)
    faces = np.asarray(faces, dtype=np.int64)
    if not len(faces):
        return np.zeros(0, dtype=np.int64)
    sizes = off[faces + 1] - off[faces]
    start = np.repeat(off[faces], sizes)
    k = np.arange(int(sizes.sum())) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    return fv[start + k]


class _Faces:
    """Each face's centroid and vector area (the sum of its centroid fan's normals): :func:`~.geometry.face_fans`,
    with the mask of the faces that are not ends."""

    def __init__(self, mesh: SimplexMesh):
        self.mesh = mesh
        self.keep = ~np.asarray(mesh.face_is_end, dtype=bool)

    def __call__(self, p):
        return face_fans(self.mesh, p)[:2]


class _Near:
    """``target.closest(x, return_triangles=True)`` of positions that change in a few rows at a time.

    The rows equal to the last call's are not asked again (a query's answer does not depend on the
    others asked with it, so the answers are the same bits): the charts and the faces' checks move a
    few regions of the copy between calls.
    """

    def __init__(self, target: MeshTarget):
        self.target = target
        self.x = None

    def __call__(self, x: np.ndarray) -> tuple:
        """(triangle, barycentric coordinates) of each row's closest point on B."""
        if self.x is None or self.x.shape != x.shape:
            tri, bary = self.target.closest(x, return_triangles=True)[2:]
        else:
            tri, bary = self.tri.copy(), self.bary.copy()
            ch = np.flatnonzero((x != self.x).any(axis=1))
            if len(ch):
                tri[ch], bary[ch] = self.target.closest(x[ch], return_triangles=True)[2:]
        self.x, self.tri, self.bary = x.copy(), tri, bary
        return tri, bary


class _Check:
    """Cheap badness of positions on one structure over B: folded nodes and faces facing against B.

    A face *faces against B* when its vector area points against B's normal at the closest point
    of its centroid: a sheet of the copy turned over on B (a fold's middle sheet), which
    :func:`~.fitting.fold_count` does not see (its fans agree with their own face).
    """

    def __init__(self, mesh: SimplexMesh, target: MeshTarget):
        self.mesh = mesh
        self.fold = FoldTest(mesh)
        self.faces = _Faces(mesh)
        self.target = target
        self.near = _Near(target)
        v, t = target.vertices, target.triangles
        n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
        self.area = float(np.linalg.norm(n, axis=1).sum() / 2.0)
        self.normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    def inverted(self, p) -> np.ndarray:
        """(faces,) bool: the non-end faces facing against B."""
        cen, area = self.faces(p)
        tri = self.near(cen)[0]
        return (np.einsum("ij,ij->i", area, self.normals[tri]) < 0) & self.faces.keep

    def cover(self, p) -> tuple:
        """(signed, unsigned) area of the faces along B's normal, over B's area (1, 1 covering B once)."""
        cen, area = self.faces(p)
        tri = self.near(cen)[0]
        s = np.einsum("ij,ij->i", area, self.normals[tri])[self.faces.keep] / 2.0
        return float(s.sum() / self.area), float(np.abs(s).sum() / self.area)

    def __call__(self, p) -> tuple:
        """(bad nodes mask, folded nodes, inverted faces)."""
        bad = self.fold(p)
        folds = int(bad.sum())
        inv = np.flatnonzero(self.inverted(p))
        if len(inv):
            bad = bad.copy()
            bad[_face_nodes(self.mesh, inv)] = True
        return bad, folds, len(inv)


def target_cover(mesh: SimplexMesh, target, points=None) -> tuple:
    """(signed, unsigned) cover of B by a mesh lying on it: its faces' vector areas along B's normal, over B's area.

    1 for a surface covering B once (a fitted copy; the simplex dual of B itself reads a little
    below 1, its faces cut B's corners). Above 1: the mesh wraps B more than once (sheets piled
    on sheets facing the same way, which no fold test sees); the unsigned figure above the
    signed one: sheets turned against B.
    """
    if not isinstance(target, MeshTarget):
        target = MeshTarget(*target)
    p = np.asarray(mesh.points if points is None else points, dtype=np.float64)
    return _Check(mesh, target).cover(p)


def bad_nodes(mesh: SimplexMesh, points=None, fold_test: FoldTest | None = None) -> tuple:
    """(bad, folds, crossings): the folded nodes and the nodes of faces that cross another face.

    ``bad`` is an (n,) bool mask; ``folds`` is :func:`~.fitting.fold_count`'s figure and
    ``crossings`` :func:`~.intersect.mesh_self_intersections`'s pair count.
    """
    from .intersect import mesh_self_intersections

    p = np.asarray(mesh.points if points is None else points, dtype=np.float64)
    ft = FoldTest(mesh) if fold_test is None else fold_test
    bad = ft(p)
    folds = int(bad.sum())
    x = mesh_self_intersections(mesh, p)
    if x.count:
        bad = bad.copy()
        bad[_face_nodes(mesh, x.faces)] = True
    return bad, folds, int(x.count)


class _Components:
    """Connected components of a node mask on the structure (labels, -1 off the mask)."""

    def __init__(self, nb: np.ndarray):
        self.nb = nb
        self.i = np.repeat(np.arange(len(nb)), 3)
        self.j = nb.ravel()

    def __call__(self, mask: np.ndarray) -> np.ndarray:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        n = len(mask)
        ok = mask[self.i] & mask[self.j]
        g = coo_matrix((np.ones(int(ok.sum())), (self.i[ok], self.j[ok])), shape=(n, n))
        _, lab = connected_components(g, directed=False)
        out = np.full(n, -1, dtype=np.int64)
        _, out[mask] = np.unique(lab[mask], return_inverse=True)
        return out


def _nearest_region(region: np.ndarray, watch: np.ndarray, nb: np.ndarray) -> np.ndarray:
    """(n,) index of a node of ``region`` each watched node is attached to (by growing the labels ring by ring)."""
    owner = np.where(region, np.arange(len(region)), -1)
    for _ in range(4):
        miss = np.flatnonzero(watch & (owner < 0))
        if not len(miss):
            break
        cand = owner[nb[miss]]
        owner[miss] = cand.max(axis=1)
    return np.where(owner >= 0, owner, 0)


def _grow(region: np.ndarray, nb: np.ndarray, rings: int) -> np.ndarray:
    region = region.copy()
    for _ in range(rings):
        region[nb[region].ravel()] = True
    return region


def _relax_on_target(p: np.ndarray, nb: np.ndarray, region: np.ndarray, target: MeshTarget, sweeps: int) -> np.ndarray:
    """The ``region``'s nodes relaxed on B: umbrella steps, each followed by closest points on B (rim held)."""
    idx = np.flatnonzero(region)
    q = p.copy()
    if not len(idx):
        return q
    nbi = nb[idx]
    for _ in range(sweeps):
        m = q[nbi].mean(axis=1)
        q[idx] = target.closest(q[idx] + STEP * (m - q[idx]))[0]
    return q


def untangle(
    mesh: SimplexMesh,
    target,
    *,
    rings=RINGS,
    rounds: int = ROUNDS,
    sweeps: int = SWEEPS,
    max_cover: float = MAX_COVER,
    max_bad: float = MAX_BAD,
    distances=None,
    check_fit: bool = True,
) -> UntangleResult:
    """Remove the folded nodes and self-intersections of a mesh fitted onto ``target``, staying on it.

    Parameters
    ----------
    mesh : SimplexMesh
        The fitted copy (any genus, closed or with ends; the ends' nodes move like the others).
    target : MeshTarget or (vertices, triangles)
        B's surface.
    rings : sequence of int
        Growths of the bad nodes into regions, tried in turn each round.
    rounds : int
        Rounds at most (each finds the bad nodes again).
    sweeps : int
        Umbrella sweeps on B per local relaxation.
    max_cover : float
        Signed cover (:meth:`_Check.cover`) above which nothing is tried.
    max_bad : float
        Share of bad nodes above which nothing is tried.
    distances : callable
        The fit's measure, :func:`~.metamorphosis.surface_distances` (passed in, as
        :mod:`~.metamorphosis` imports this module); needed with ``check_fit``.
    check_fit : bool
        Measure the fit both ways before and after, and refuse a repair that worsens it past the
        targets (:data:`MEAN_TOL`, :data:`P95_TOL`).

    Returns
    -------
    UntangleResult

    Raises
    ------
    ParameterError
        Non-finite positions, a target that is not a triangle surface, or ``check_fit`` with no
        ``distances``.
    """
    from .intersect import mesh_self_intersections

    t0 = time.perf_counter()
    if check_fit and distances is None:
        raise ParameterError(
            "untangle checks the fit with distances=core.metamorphosis.surface_distances (or give check_fit=False)"
        )
    if not isinstance(target, MeshTarget):
        try:
            vb, tb = target
        except (TypeError, ValueError) as exc:
            raise ParameterError("target must be a MeshTarget or (vertices, triangles)") from exc
        target = MeshTarget(vb, tb)
    p0 = np.asarray(mesh.points, dtype=np.float64)
    if not np.isfinite(p0).all():
        bad = np.flatnonzero(~np.isfinite(p0).all(axis=1))
        raise ParameterError(f"untangle: {len(bad)} node positions are not finite (first: node {int(bad[0])})")
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    check = _Check(mesh, target)
    bad, folds0, inv0 = check(p0)
    res = UntangleResult(mesh, (folds0, folds0), (), inverted=(inv0, inv0), cover=check.cover(p0))
    if res.cover[0] > max_cover:  # before the crossings are counted: a multiple cover has a great many
        res.note = (
            f"the copy covers the target {res.cover[0]:.2f} times (signed area over the target's): it wraps it "
            "more than once, which moving nodes within regions cannot unwind; left as it is"
        )
        res.seconds = time.perf_counter() - t0
        return res
    x0 = mesh_self_intersections(mesh, p0)
    cross0 = int(x0.count)
    res.crossings = (cross0, cross0)
    if x0.count:
        bad[_face_nodes(mesh, x0.faces)] = True
    if not bad.any():
        res.seconds = time.perf_counter() - t0
        return res
    if bad.mean() > max_bad:
        res.note = (
            f"{int(bad.sum())} of the copy's {len(bad)} nodes are folded, turned against the target or on crossing "
            f"faces (above {100 * max_bad:.0f} %): the tangle is the copy's, not a region's; left as it is"
        )
        res.seconds = time.perf_counter() - t0
        return res
    p = p0.copy()
    score = folds0 + inv0
    labels = _Components(nb)
    for _round in range(rounds):
        if not bad.any():
            break
        taken = False
        for r in rings:
            region = _grow(bad, nb, r)
            q = _relax_on_target(p, nb, region, target, sweeps)
            b, f, i = check(q)
            # each region (a connected component) kept where it has fewer bad nodes than before
            lab = labels(region)
            watch = _grow(region, nb, 2)
            wlab = lab[_nearest_region(region, watch, nb)]
            k = int(lab.max()) + 1
            before = np.bincount(wlab[watch & bad], minlength=k)
            after = np.bincount(wlab[watch & b], minlength=k)
            better = np.flatnonzero(after < before)
            if len(better):
                keep = region & np.isin(lab, better)
                p = np.where(keep[:, None], q, p)
                taken = True
                bad, f, i = check(p)
                score = f + i
                if not bad.any():
                    break
        if not taken or not score:
            break
    folds, inv = check(p)[1:]
    cross = int(mesh_self_intersections(mesh, p).count) if (p != p0).any() else cross0
    if folds > folds0 or cross > cross0 or (folds, cross) == (folds0, cross0):
        res.note = (
            "no relaxation on the target lowered the folded nodes or the crossings without raising the other "
            f"(it gave {folds} folds, {inv} turned faces, {cross} crossings)"
        )
        res.seconds = time.perf_counter() - t0
        return res
    out = SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    trial = UntangleResult(out, (folds0, folds), (cross0, cross), inverted=(inv0, inv), taken=True)
    trial.moved = int((p != p0).any(axis=1).sum())
    trial.cover = res.cover
    if check_fit:
        before, after = fit_of(mesh, target, distances), fit_of(out, target, distances)
        trial.accuracy = res.accuracy = (before, after)
        worse = [k for k in after if after[k] > _limit(k, before[k])]
        if worse:
            res.note = (
                "the repair would worsen the fit ("
                + ", ".join(f"{k} {100 * before[k]:.3f} -> {100 * after[k]:.3f} %" for k in worse)
                + f"; it gave {folds} folds, {inv} turned faces, {cross} crossings)"
            )
            res.seconds = time.perf_counter() - t0
            return res
    trial.seconds = time.perf_counter() - t0
    return trial


def _limit(key: str, before: float) -> float:
    """The most ``key`` may read after the repair: the target, or what it read before if already past it."""
    tol = P95_TOL if key.startswith("p95") else MEAN_TOL
    return max(tol, before)


def fit_of(mesh: SimplexMesh, target: MeshTarget, distances) -> dict:
    """``distances`` (:func:`~.metamorphosis.surface_distances`) between the mesh as rendered and B."""
    from .convert import to_triangles

    va, ta = to_triangles(mesh)
    return distances(va, ta, target.vertices, target.triangles)


def _even_region(p: np.ndarray, mesh: SimplexMesh, nb: np.ndarray, region: np.ndarray, target: MeshTarget, w):
    """One round of :func:`even_crowd`: the weights fed back by the nodes' areas, then weighted sweeps on B."""
    q = node_areas(mesh, p)
    q /= np.median(q)
    w = np.clip(w * np.maximum(q, 1e-12) ** EVEN_GAMMA, 1e-8, 1e8)
    w /= np.exp(np.log(w).mean())
    idx = np.flatnonzero(region)
    wn = w[nb[idx]]
    wn /= wn.sum(axis=1, keepdims=True)
    p = p.copy()
    for _ in range(EVEN_SWEEPS):
        m = np.einsum("ijk,ij->ik", p[nb[idx]], wn)
        p[idx] = target.closest(p[idx] + STEP * (m - p[idx]))[0]
    return p, w


def even_crowd(mesh: SimplexMesh, target, *, distances=None, rounds: int = EVEN_ROUNDS) -> UntangleResult:
    """Even out the nodes' areas on B around the bad nodes (a crowded copy's folds and crossings).

    Where the fit crowds A's limbs onto a small part of B (spot -> bob: 29 % of the nodes on 0.6 % of the
    copy's area), the umbrella relaxation of :func:`untangle` keeps the crowd: its rest is the
    unweighted mean. Here, within :data:`EVEN_RINGS` rings of the bad nodes (the rim held), every node
    goes part of the way to its neighbours' mean weighted by a per-node weight, then back onto B; after
    each round every weight is multiplied by (its node's area / the median) ** :data:`EVEN_GAMMA`, so
    the neighbours of a crowded node pull it less and the crowd opens (as
    :func:`~.metamorphosis._even_on_sphere` does on the sphere). Every :data:`EVEN_CHECK` rounds the
    folded nodes and crossing pairs are counted; the best state is kept if neither count rose and one
    fell, and (with ``distances``) if the fit both ways stays within the targets (or no worse).
    Otherwise the input comes back (``taken`` False, with a note).
    """
    from .intersect import mesh_self_intersections

    t0 = time.perf_counter()
    if not isinstance(target, MeshTarget):
        target = MeshTarget(*target)
    p0 = np.asarray(mesh.points, dtype=np.float64)
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    check = _Check(mesh, target)
    res = UntangleResult(mesh, cover=check.cover(p0))
    if res.cover[0] > MAX_COVER:
        res.note = f"the copy covers the target {res.cover[0]:.2f} times: not evened"
        return res
    bad, folds0, cross0 = bad_nodes(mesh, p0, fold_test=check.fold)
    res.folds, res.crossings = (folds0, folds0), (cross0, cross0)
    if not bad.any() or bad.mean() > MAX_BAD:
        res.note = "nothing to even" if not bad.any() else "most of the copy is bad: not evened"
        res.seconds = time.perf_counter() - t0
        return res
    region = _grow(bad, nb, EVEN_RINGS)
    p, w = p0, np.ones(len(p0))
    best = None
    for r in range(rounds):
        p, w = _even_region(p, mesh, nb, region, target, w)
        if r % EVEN_CHECK == EVEN_CHECK - 1 or r == rounds - 1:
            f = int(check.fold(p).sum())
            c = int(mesh_self_intersections(mesh, p).count)
            if f <= folds0 and c <= cross0 and (f, c) != (folds0, cross0) and (best is None or f + c < best[0]):
                best = (f + c, f, c, p)
    res.seconds = time.perf_counter() - t0
    if best is None:
        res.note = "no round of evening lowered the folded nodes or the crossings without raising the other"
        return res
    _, f, c, p = best
    out = SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    if distances is not None:
        before, after = fit_of(mesh, target, distances), fit_of(out, target, distances)
        res.accuracy = (before, after)
        worse = [k for k in after if after[k] > _limit(k, before[k])]
        if worse:
            res.note = "the evening would worsen the fit (" + ", ".join(worse) + ")"
            res.seconds = time.perf_counter() - t0
            return res
    res.mesh, res.folds, res.crossings, res.taken = out, (folds0, f), (cross0, c), True
    res.moved = int((p != p0).any(axis=1).sum())
    res.seconds = time.perf_counter() - t0
    return res


def relax_copy(mesh: SimplexMesh, target, distances) -> SimplexMesh:
    """The 3-D relaxations on B: :func:`untangle`, :func:`even_crowd` and, if kept, :func:`untangle` again.

    (The plan's repair before :func:`chart_untangle`: spot -> bob's copy 166 folds / 6,660 crossings -> 97 / 376
    evened -> 78 / 292 relaxed again, the fit unchanged.)
    """
    if not isinstance(target, MeshTarget):
        target = MeshTarget(*target)
    mesh = untangle(mesh, target, distances=distances).mesh
    even = even_crowd(mesh, target, distances=distances)
    if not even.taken:
        return mesh
    return untangle(even.mesh, target, distances=distances).mesh  # the crowd opened, the umbrella clears more


def untangle_copy(mesh: SimplexMesh, target, distances) -> SimplexMesh:
    """The hook in :func:`~.metamorphosis.plan_morph` (the copy as finished).

    :func:`chart_untangle` (each bad patch laid out again in a flattened chart of B); where folds or
    crossings are left, :func:`relax_copy`'s 3-D relaxations, and the charts again if those moved anything.
    spot -> bob's copy: 166 folds / 6,660 crossings -> 0 / 0 (the relaxations alone: 78 / 292);
    armadillo -> torus.off: 255 / 2,458 -> 2 / 30 (the relaxations: unchanged).
    """
    if not isinstance(target, MeshTarget):
        target = MeshTarget(*target)
    chart = chart_untangle(mesh, target, distances=distances)
    if chart.cover[0] > CHART_MAX_COVER:
        return mesh  # a multiple cover, which no repair unwinds (relax_copy's own limit is lower)
    if chart.note == "nothing to chart" or (chart.taken and chart.folds[1] == 0 and chart.crossings[1] == 0):
        return chart.mesh  # nothing bad left
    mesh = chart.mesh
    relaxed = relax_copy(mesh, target, distances)
    if relaxed is mesh:
        return mesh
    return chart_untangle(relaxed, target, distances=distances).mesh


#: :func:`chart_untangle`: rings of B's triangles round a bad patch's, tried in turn, and passes over them.
CHART_GROW = (4, 8, 16, 32)
CHART_PASSES = 3
#: :func:`chart_untangle`'s stages, in turn: ``"disc"`` (discs of B), ``"wide"`` (patches that are no disc: holes
#: filled, bands on cylinders), ``"own"`` (every chart again, the nodes that are not bad keeping their place).
CHART_STAGES = ("disc", "wide", "own")
#: Signed cover above which only the discs' stage runs (:data:`CHART_STAGES`): the copy wraps part of B (the plan's
#: ``_badness`` calls it wrapping above ``metamorphosis.WRAP_COVER``, 1.1), and what the discs leave is that wrap
#: (bob -> eight's kept copy, 1.27: the two later stages took 25 / 4,690 to 25 / 4,688 in 4 times the discs' time).
CHART_WIDE_MAX_COVER = 1.1
#: Signed cover above which no chart is tried. The charts judge each region on its own, so a copy that wraps part
#: of B (bob -> eight's kept copy, 1.27) still has patches they clear: 711 folds / 8,011 crossings -> 25 / 4,690.
CHART_MAX_COVER = 1.5
#: Signed cover below this share of the unsigned one: the copy is turned over on B (much of it facing against B;
#: kitten -> bob's copy -0.09 / 2.71, 110 s of charts for nothing), which no chart turns back.
CHART_TURNED = 0.5
#: Halvings of a cluster of bad nodes whose patch of B is no disc (round a tube of B's, or across a handle).
CHART_SPLITS = 4
#: The smallest barycentric coordinate a node may have among its neighbours in the chart to keep its place in the
#: last stage of :func:`chart_untangle` (:func:`_own_weights`).
CHART_OWN_MIN = 0.02
#: Candidate triangles of B tested per point when lifting a chart point back onto B.
CHART_CANDIDATES = 12
#: The longest cylinder an annulus of B is laid on (its conformal modulus, height over circumference times 2 pi):
#: the plane's annulus e^s keeps its rims within e^6 of each other.
CHART_MAX_MODULUS = 6.0


def _mean_value(x: np.ndarray, tl: np.ndarray) -> tuple:
    """Floater's mean-value weights of triangles ``tl`` at ``x``: (rows, cols, vals), corner by corner.

    Triangle (a, b, c) gives w_ab and w_ac of tan(angle at a / 2) / length; the arrays hold, for each
    corner s = 0, 1, 2 in turn, the w_ab of every triangle then its w_ac.
    """
    rows, cols, vals = [], [], []
    for s in range(3):
        a, b, c = tl[:, s], tl[:, (s + 1) % 3], tl[:, (s + 2) % 3]
        ab, ac = x[b] - x[a], x[c] - x[a]
        lb, lc = np.linalg.norm(ab, axis=1), np.linalg.norm(ac, axis=1)
        cos = np.clip(np.einsum("ij,ij->i", ab, ac) / np.maximum(lb * lc, 1e-300), -1.0, 1.0)
        th = np.tan(np.arccos(cos) / 2.0)
        rows += [a, a]
        cols += [b, c]
        vals += [th / np.maximum(lb, 1e-300), th / np.maximum(lc, 1e-300)]
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def _solve2(a, rhs: np.ndarray) -> np.ndarray:
    """``a x = rhs`` for the two columns of ``rhs``: one LU factorisation (SuperLU), both columns solved with it."""
    from scipy.sparse.linalg import splu

    try:
        lu = splu(a.tocsc())
    except RuntimeError:  # exactly singular (a piece with no rim): no positions, as spsolve's NaNs
        return np.full((a.shape[0], 2), np.nan)
    return np.column_stack([lu.solve(np.ascontiguousarray(rhs[:, k])) for k in range(2)])


def _find(lab: list, a: int) -> int:
    """Union-find's root of ``a`` (paths halved)."""
    while lab[a] != a:
        lab[a] = lab[lab[a]]
        a = lab[a]
    return a


def _rim_loops(be: np.ndarray, nv: int):
    """The rim's loops (arrays of vertices in the triangles' order) from its directed edges, or None if not loops."""
    nxt = np.full(nv, -1)
    nxt[be[:, 0]] = be[:, 1]
    left = set(int(v) for v in be[:, 0])
    loops = []
    while left:
        loop = [min(left)]
        for _ in range(len(be) + 1):
            loop.append(int(nxt[loop[-1]]))
            if loop[-1] == loop[0] or loop[-1] < 0:
                break
        if loop[-1] != loop[0]:
            return None
        loop = loop[:-1]
        if not set(loop) <= left:
            return None
        left -= set(loop)
        loops.append(np.array(loop))
    return loops


def _patch_table(t: np.ndarray, euler: int):
    """A patch of B's triangles ``t`` (global vertex ids) as ``(vid, tl, und, be)``, or None.

    ``vid`` the patch's vertices, ``tl`` its triangles on them, ``und`` each triangle's three edges sorted (local
    ids), ``be`` the directed rim edges in the triangles' order. None where an edge lies in more than two
    triangles, the Euler characteristic V - E + F is not ``euler`` (1 a disc, 0 an annulus) or a rim vertex
    starts two rim edges (the rim pinched). :meth:`_TargetCharts.flatten` and :meth:`~_TargetCharts.flatten_annulus`
    share it.
    """
    vid, tl = np.unique(t, return_inverse=True)
    tl = tl.reshape(-1, 3)
    nv = len(vid)
    e = tl[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    und = np.sort(e, axis=1)
    key = und[:, 0] * nv + und[:, 1]
    uk, cnt = np.unique(key, return_counts=True)
    if (cnt > 2).any() or nv - len(uk) + len(tl) != euler:
        return None
    be = e[np.isin(key, uk[cnt == 1])]
    if len(np.unique(be[:, 0])) != len(be):
        return None
    return vid, tl, und, be


class _TargetCharts:
    """B's triangles and their adjacency: disc patches of B flattened onto a plane, and points lifted back."""

    def __init__(self, target: MeshTarget):
        from scipy.sparse import coo_matrix

        self.target = target
        v, t = target.vertices, target.triangles
        self.v, self.t = v, t
        e = np.sort(t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        key = e[:, 0] * len(v) + e[:, 1]
        tri = np.repeat(np.arange(len(t)), 3)
        order = np.argsort(key, kind="stable")
        ks, to = key[order], tri[order]
        same = np.flatnonzero(ks[1:] == ks[:-1])
        i, j = to[same], to[same + 1]
        self.adj = coo_matrix((np.ones(2 * len(i)), (np.r_[i, j], np.r_[j, i])), shape=(len(t),) * 2).tocsr()
        # each triangle's neighbours across its edges, -1 padded (a triangle of a non-manifold edge: the first ones)
        deg = np.diff(self.adj.indptr)
        self.tri_nb = np.full((len(t), max(3, int(deg.max()) if len(deg) else 3)), -1, dtype=np.int64)
        col = np.arange(len(self.adj.indices)) - np.repeat(self.adj.indptr[:-1], deg)
        self.tri_nb[np.repeat(np.arange(len(t)), deg), col] = self.adj.indices

    def rings(self, seeds: np.ndarray, k: int) -> np.ndarray:
        """(triangles,) int: each triangle's rings from ``seeds`` (by edges), -1 past ``k``."""
        out = np.full(len(self.t), -1, dtype=np.int64)
        front = np.unique(np.asarray(seeds, dtype=np.int64))
        out[front] = 0
        for r in range(1, k + 1):
            cand = self.tri_nb[front].ravel()
            cand = cand[cand >= 0]
            front = np.unique(cand[out[cand] < 0])
            if not len(front):
                break
            out[front] = r
        return out

    def flatten(self, patch: np.ndarray):
        """(vertex -> row, (V, 2) chart) of a disc of B's triangles, rim on the unit circle, mean-value weights inside.

        Floater's mean-value weights are positive, so with the rim on a circle the chart is one-to-one
        (Tutte-Floater). None where the patch is no disc (Euler characteristic not 1, or not one rim loop).
        """
        from scipy.sparse import coo_matrix

        table = _patch_table(self.t[patch], 1)
        if table is None:
            return None
        vid, tl, _und, be = table
        nv = len(vid)
        nxt = np.full(nv, -1)
        nxt[be[:, 0]] = be[:, 1]
        loop = [int(be[0, 0])]
        for _ in range(len(be)):
            loop.append(int(nxt[loop[-1]]))
            if loop[-1] == loop[0] or loop[-1] < 0:
                break
        if loop[-1] != loop[0] or len(loop) - 1 != len(be):
            return None
        loop = np.array(loop[:-1])
        x = self.v[vid]
        seg = np.linalg.norm(x[np.roll(loop, -1)] - x[loop], axis=1)
        ang = -2.0 * np.pi * np.r_[0.0, np.cumsum(seg)[:-1]] / max(seg.sum(), 1e-300)  # clockwise: the disc's outer rim
        uv = np.zeros((nv, 2))
        uv[loop] = np.column_stack([np.cos(ang), np.sin(ang)])
        rows, cols, vals = _mean_value(x, tl)  # mean-value weights
        inner = np.ones(nv, dtype=bool)
        inner[loop] = False
        ii = np.flatnonzero(inner)
        if len(ii):
            w = coo_matrix((vals, (rows, cols)), shape=(nv, nv)).tocsr()
            d = np.asarray(w.sum(axis=1)).ravel()
            lap = (coo_matrix((d, (np.arange(nv), np.arange(nv))), shape=(nv, nv)).tocsr() - w)[ii]
            a_in = lap[:, ii].tocsc()
            rhs = -(lap[:, loop] @ uv[loop])
            uv[ii] = _solve2(a_in, rhs)
        if not np.isfinite(uv).all():
            return None  # degenerate triangles of B (a zero angle's weight): no chart
        row = np.full(len(self.v), -1)
        row[vid] = np.arange(nv)
        return row, uv

    def fill(self, patch: np.ndarray) -> np.ndarray:
        """The patch with its holes filled: every piece of B outside it but the largest, if no larger than the patch.

        A patch grown round scattered closest triangles can have holes (a Euler characteristic below 1
        where B is a disc there); a band round a sphere's waist is closed on its smaller side. What is
        left outside is the largest piece (the rest of B), so on a torus a band round the tube stays a band.
        """
        from scipy.sparse.csgraph import connected_components

        out = ~patch
        if not out.any() or not patch.any():
            return patch
        sub = self.adj[out][:, out]
        _, lab = connected_components(sub, directed=False)
        size = np.bincount(lab)
        if len(size) < 2:
            return patch
        small = (np.arange(len(size)) != np.argmax(size)) & (size <= int(patch.sum()))
        filled = patch.copy()
        filled[np.flatnonzero(out)[small[lab]]] = True
        return filled

    def flatten_annulus(self, patch: np.ndarray):
        """An annulus of B's triangles on a flat cylinder: ``(row, uv, corners)`` or None.

        ``s`` is harmonic (Floater's mean-value weights) from 0 on one rim to ``M`` on the other, ``M``
        the annulus's conformal modulus (2 pi over the Dirichlet energy of the harmonic function from 0
        to 1); ``theta`` is harmonic with the rims parametrised by arc length, once round, and a jump
        of 2 pi across a shortest path from rim to rim. ``corners`` (triangles, 3, 2) are each patch
        triangle's corners at (s, theta), the jump taken inside the triangle (so every triangle is a
        plain triangle of the cylinder's cover); ``uv`` is the plane's annulus e^s (cos theta, sin
        theta) at the vertices, where points are lifted back (:meth:`lift`). None where the patch is
        no annulus (Euler characteristic 0 and two rim loops) or a triangle turns over on the cylinder.
        """
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra
        from scipy.sparse.linalg import spsolve

        tri = np.flatnonzero(patch)
        table = _patch_table(self.t[tri], 0)
        if table is None:
            return None
        vid, tl, und, be = table
        nv = len(vid)
        loops = _rim_loops(be, nv)
        if loops is None or len(loops) != 2:
            return None
        x = self.v[vid]
        rows, cols, vals = _mean_value(x, tl)
        w = coo_matrix((vals, (rows, cols)), shape=(nv, nv)).tocsr()
        d = np.asarray(w.sum(axis=1)).ravel()
        lap = coo_matrix((d, (np.arange(nv), np.arange(nv))), shape=(nv, nv)).tocsr() - w
        rim = np.zeros(nv, dtype=bool)
        rim[np.concatenate(loops)] = True
        ii = np.flatnonzero(~rim)
        if not len(ii):
            return None
        a_in = lap[ii][:, ii].tocsc()
        u = np.zeros(nv)
        u[loops[1]] = 1.0
        u[ii] = spsolve(a_in, -(lap[ii][:, rim] @ u[rim]))
        # the cut: a shortest path of edges from the first rim to the second
        el = np.linalg.norm(x[und[:, 0]] - x[und[:, 1]], axis=1)
        g = coo_matrix((np.r_[el, el], (np.r_[und[:, 0], und[:, 1]], np.r_[und[:, 1], und[:, 0]])), (nv, nv)).tocsr()
        dist, pred, src = dijkstra(g, indices=loops[0], min_only=True, return_predecessors=True)
        end = int(loops[1][np.argmin(dist[loops[1]])])
        if not np.isfinite(dist[end]):
            return None
        path = [end]
        while path[-1] != src[end]:
            path.append(int(pred[path[-1]]))
        path = path[::-1]  # first rim -> second rim
        # each triangle round a path vertex on the path's left (its directed edge v_k -> v_k+1 there) or right
        left = np.zeros((len(tl), 3), dtype=bool)
        on_path = np.zeros(nv, dtype=bool)
        on_path[path] = True
        ti_, c_ = np.nonzero(on_path[tl])  # the corners at path vertices
        inc = {v: [] for v in path}
        for ti, c in zip(ti_.tolist(), c_.tolist()):
            inc[int(tl[ti, c])].append((ti, c))
        for k, v in enumerate(path):
            cut = {path[k - 1]} if k else set()
            if k + 1 < len(path):
                cut.add(path[k + 1])
            fan = inc[v]
            lab = list(range(len(fan)))  # union of the fan's triangles across edges (v, w), w off the path
            other = [set(int(z) for z in tl[ti] if int(z) != v) for ti, _ in fan]
            for i in range(len(fan)):
                for j in range(i + 1, len(fan)):
                    shared = other[i] & other[j]
                    if shared and not shared <= cut:
                        lab[_find(lab, i)] = _find(lab, j)
            a, b = (v, path[k + 1]) if k + 1 < len(path) else (path[k - 1], v)
            seed = None
            for i, (ti, _c) in enumerate(fan):
                tr = list(tl[ti])
                if a in tr and b in tr and tr[(tr.index(a) + 1) % 3] == b:
                    seed = _find(lab, i)
            if seed is None:
                return None
            for i, (ti, c) in enumerate(fan):
                if _find(lab, i) == seed:
                    left[ti, c] = True
        theta = np.zeros(nv)
        for lp, start in ((loops[0], path[0]), (loops[1], path[-1])):
            lp = np.roll(lp, -int(np.flatnonzero(lp == start)[0]))
            first = [ti for ti, c in inc[start] if lp[1] in tl[ti]]
            if first and left[first[0], list(tl[first[0]]).index(start)]:
                lp = np.r_[lp[:1], lp[1:][::-1]]  # walk into the right side: theta rises to 2 pi on the left
            seg = np.linalg.norm(x[np.roll(lp, -1)] - x[lp], axis=1)
            theta[lp] = 2.0 * np.pi * np.r_[0.0, np.cumsum(seg)[:-1]] / max(seg.sum(), 1e-300)
        # theta's jump: triangle (a, b, c) adds w_ab (theta_a + 2 pi l_a - theta_b - 2 pi l_b) to a's equation
        jump = np.zeros(nv)
        for s in range(3):
            a, b, c = tl[:, s], tl[:, (s + 1) % 3], tl[:, (s + 2) % 3]
            n = len(tl)
            wab, wac = vals[2 * s * n : (2 * s + 1) * n], vals[(2 * s + 1) * n : (2 * s + 2) * n]
            la, lb, lc = left[:, s], left[:, (s + 1) % 3], left[:, (s + 2) % 3]
            jump += np.bincount(a, wab * (la.astype(float) - lb) + wac * (la.astype(float) - lc), nv)
        theta[ii] = spsolve(a_in, -(lap[ii][:, rim] @ theta[rim]) - 2.0 * np.pi * jump[ii])
        ct = theta[tl] + 2.0 * np.pi * left
        # the modulus: the Dirichlet energy of u, by the triangles' gradients
        p0, p1, p2 = x[tl[:, 0]], x[tl[:, 1]], x[tl[:, 2]]
        nrm = np.cross(p1 - p0, p2 - p0)
        a2 = np.einsum("ij,ij->i", nrm, nrm)
        grad = (
            np.cross(nrm, p2 - p1) * u[tl[:, 0], None]
            + np.cross(nrm, p0 - p2) * u[tl[:, 1], None]
            + np.cross(nrm, p1 - p0) * u[tl[:, 2], None]
        ) / np.maximum(a2, 1e-300)[:, None]
        energy = float((np.einsum("ij,ij->i", grad, grad) * np.sqrt(a2) / 2.0).sum())
        mod = float(np.clip(2.0 * np.pi / max(energy, 1e-300), 1e-3, CHART_MAX_MODULUS))
        cs = np.stack([mod * u[tl], ct], axis=-1)  # (k, 3, 2)
        e1, e2 = cs[:, 1] - cs[:, 0], cs[:, 2] - cs[:, 0]
        signed = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        on_rim = np.zeros((2, nv), dtype=bool)
        on_rim[0, loops[0]], on_rim[1, loops[1]] = True, True
        ear = on_rim[0][tl].all(axis=1) | on_rim[1][tl].all(axis=1)  # flat on the cylinder's straight rim
        signed = signed[~ear]
        if not np.isfinite(cs).all() or not ((signed > 0).all() or (signed < 0).all()):
            return None
        uv = np.exp(mod * u)[:, None] * np.column_stack([np.cos(theta), np.sin(theta)])
        row = np.full(len(self.v), -1)
        row[vid] = np.arange(nv)
        corners = np.zeros((len(self.t), 3, 2))
        corners[tri] = cs
        return row, uv, corners

    def to_chart(self, row, uv, tri, bary) -> np.ndarray:
        """Chart points of points of B given as (triangle, barycentric coordinates)."""
        return np.einsum("mj,mjk->mk", bary, uv[row[self.t[tri]]])

    def lift(self, patch: np.ndarray, row, uv, xy: np.ndarray) -> tuple:
        """((m, 3) the points of B's ``patch`` at the chart points ``xy``, (m,) found)."""
        from scipy.spatial import cKDTree

        tri = np.flatnonzero(patch)
        c2 = uv[row[self.t[tri]]]  # (k, 3, 2)
        kq = int(min(CHART_CANDIDATES, len(tri)))
        _, cand = cKDTree(c2.mean(axis=1)).query(xy, kq)
        cand = cand.reshape(len(xy), kq)
        a, b, c = c2[cand, 0], c2[cand, 1], c2[cand, 2]  # (m, kq, 2)
        d = (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
        rx, ry = xy[:, None, 0] - a[..., 0], xy[:, None, 1] - a[..., 1]
        d = np.where(np.abs(d) > 1e-300, d, 1e-300)
        l1 = (rx * (c[..., 1] - a[..., 1]) - ry * (c[..., 0] - a[..., 0])) / d
        l2 = ((b[..., 0] - a[..., 0]) * ry - (b[..., 1] - a[..., 1]) * rx) / d
        lam = np.stack([1.0 - l1 - l2, l1, l2], axis=-1)  # (m, kq, 3)
        inside = (lam >= -1e-9).all(axis=-1)
        first = np.argmax(inside, axis=1)
        rows = np.arange(len(xy))
        found = inside[rows, first]
        k = tri[cand[rows, first]]
        lam = lam[rows, first]
        for m in np.flatnonzero(~found):  # a point among many small triangles: all of the patch's tested
            a, b, c = c2[:, 0], c2[:, 1], c2[:, 2]
            d = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
            d = np.where(np.abs(d) > 1e-300, d, 1e-300)
            rx, ry = xy[m, 0] - a[:, 0], xy[m, 1] - a[:, 1]
            l1 = (rx * (c[:, 1] - a[:, 1]) - ry * (c[:, 0] - a[:, 0])) / d
            l2 = ((b[:, 0] - a[:, 0]) * ry - (b[:, 1] - a[:, 1]) * rx) / d
            mu = np.stack([1.0 - l1 - l2, l1, l2], axis=-1)
            hit = np.flatnonzero((mu >= -1e-9).all(axis=1))
            if len(hit):
                k[m], lam[m], found[m] = tri[hit[0]], mu[hit[0]], True
        return np.einsum("mj,mjk->mk", lam, self.v[self.t[k]]), found


def _own_weights(x: np.ndarray, seen: np.ndarray, allow: np.ndarray) -> np.ndarray:
    """(m, 3) each node's barycentric coordinates among its three neighbours (``seen``, (m, 3, 2)) in the chart,
    where all are above :data:`CHART_OWN_MIN` and ``allow``; a third each elsewhere (a folded or crossing node,
    or one outside its neighbours' triangle)."""
    a, b, c = seen[:, 0], seen[:, 1], seen[:, 2]
    d = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    rx, ry = x[:, 0] - a[:, 0], x[:, 1] - a[:, 1]
    with np.errstate(all="ignore"):
        l1 = (rx * (c[:, 1] - a[:, 1]) - ry * (c[:, 0] - a[:, 0])) / d
        l2 = ((b[:, 0] - a[:, 0]) * ry - (b[:, 1] - a[:, 1]) * rx) / d
    lam = np.stack([1.0 - l1 - l2, l1, l2], axis=1)
    ok = allow & np.isfinite(lam).all(axis=1) & (lam > CHART_OWN_MIN).all(axis=1)
    return np.where(ok[:, None], lam, 1.0 / 3.0)


def _tutte(nb: np.ndarray, region: np.ndarray, xy: np.ndarray, own: np.ndarray | None = None) -> np.ndarray:
    """The ``region``'s chart positions solving each node = its three neighbours' mean, the others held at ``xy``.

    With ``own`` (an (n,) mask of the nodes that may keep their place), the mean is weighted by each such
    node's barycentric coordinates among its neighbours at ``xy`` (:func:`_own_weights`): Floater's
    embedding with positive weights, which leaves a node where it is when its neighbours stay.
    """
    from scipy.sparse import coo_matrix

    idx = np.flatnonzero(region)
    row = np.full(len(region), -1)
    row[idx] = np.arange(len(idx))
    nbi = nb[idx]
    inner = region[nbi]
    i = np.repeat(np.arange(len(idx)), 3)[inner.ravel()]
    j = row[nbi[inner]]
    m = len(idx)
    if own is None:
        ij = (np.r_[np.arange(m), i], np.r_[np.arange(m), j])
        a = coo_matrix((np.r_[np.full(m, 3.0), -np.ones(len(i))], ij), (m, m))
        held = np.where(inner[..., None], 0.0, xy[nbi]).sum(axis=1)
    else:
        w = _own_weights(xy[idx], xy[nbi], own[idx])
        a = coo_matrix((np.r_[np.ones(m), -w[inner]], (np.r_[np.arange(m), i], np.r_[np.arange(m), j])), (m, m))
        held = (np.where(inner[..., None], 0.0, xy[nbi]) * w[..., None]).sum(axis=1)
    out = xy.copy()
    out[idx] = _solve2(a.tocsc(), held)
    return out


def _turns(nb: np.ndarray, on: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(n, 3) int: for each edge i -> nb[i, c] among the ``on`` nodes, the whole turns K added to the neighbour's
    angle so that it lies within half a turn of node i's (0 elsewhere)."""
    k = np.zeros(nb.shape, dtype=np.int64)
    idx = np.flatnonzero(on)
    d = theta[nb[idx]] - theta[idx, None]
    k[idx] = -np.round(d / (2.0 * np.pi)).astype(np.int64)
    k[~on[nb]] = 0
    return k


def _unwind(mesh: SimplexMesh, nb: np.ndarray, region: np.ndarray, on: np.ndarray, turns: np.ndarray) -> bool:
    """Cancel the copy's faces that wind round the cylinder (a face spanning a tube of B), in place.

    A face's winding is the sum of its edges' turns (each edge's angle difference within half a turn);
    a face of the copy is a disc, so on B it must be 0. A face winding once one way is joined to the
    nearest face winding the other way by a path of faces across edges with a node in the region, and
    each edge crossed has its turns moved by one (so each face on the way keeps its winding and the two
    ends cancel): the edges then go round the tube the other way, and the layout unwraps the faces.
    False when some winding finds no partner (the region's faces do not sum to 0).
    """
    from collections import deque

    off, fv, sizes, fo, nxt = face_walk(mesh)
    a, b = fv, fv[nxt]
    full = np.bincount(fo, ~on[a], len(sizes)) == 0
    touch = np.bincount(fo, region[a], len(sizes)) > 0
    faces = full & touch
    slot = np.argmax(nb[a] == b[:, None], axis=1)  # edge a -> b is nb[a, slot]
    sel = faces[fo]
    wind = np.bincount(fo[sel], turns[a[sel], slot[sel]], len(sizes))
    bad = np.flatnonzero(faces & (wind != 0))
    if not len(bad):
        return True
    if wind[bad].sum() != 0:
        return False
    # the faces' dual graph across edges with a node in the region: edge (a, b) -> the face on its other side
    other = {}
    for corner in np.flatnonzero(sel & (region[a] | region[b])):
        other[(int(a[corner]), int(b[corner]))] = int(fo[corner])
    wind = wind.copy()
    for _ in range(int(np.abs(wind[bad]).sum())):
        pos = [int(f) for f in bad if wind[f] > 0]
        if not pos:
            break
        start = pos[0]
        prev = {start: None}
        q = deque([start])
        end = None
        while q:
            f = q.popleft()
            if wind[f] < 0:
                end = f
                break
            for corner in range(off[f], off[f + 1]):
                g = other.get((int(b[corner]), int(a[corner])))  # the face across this corner's edge
                if g is not None and g not in prev:
                    prev[g] = (f, corner)
                    q.append(g)
        if end is None:
            return False
        g = end
        while prev[g] is not None:
            f, corner = prev[g]
            i, j = int(a[corner]), int(b[corner])
            turns[i, int(slot[corner])] -= 1  # f's winding falls by one, g's (which runs j -> i) rises by one
            turns[j, int(np.flatnonzero(nb[j] == i)[0])] += 1
            g = f
        wind[start] -= 1
        wind[end] += 1
    return not (wind[bad] != 0).any()


def _tutte_periodic(nb: np.ndarray, region: np.ndarray, cyl: np.ndarray, turns: np.ndarray, own=None) -> np.ndarray:
    """:func:`_tutte` on a cylinder (s, theta): neighbour j of node i counts at theta_j + 2 pi turns[i, c]."""
    from scipy.sparse import coo_matrix

    idx = np.flatnonzero(region)
    row = np.full(len(region), -1)
    row[idx] = np.arange(len(idx))
    nbi = nb[idx]
    inner = region[nbi]
    i = np.repeat(np.arange(len(idx)), 3)[inner.ravel()]
    j = row[nbi[inner]]
    m = len(idx)
    seen = cyl[nbi].copy()
    seen[..., 1] += 2.0 * np.pi * turns[idx]
    if own is None:  # each neighbour a third (the sums times 3)
        ij = (np.r_[np.arange(m), i], np.r_[np.arange(m), j])
        a = coo_matrix((np.r_[np.full(m, 3.0), -np.ones(len(i))], ij), (m, m))
        held = np.where(inner[..., None], 0.0, seen).sum(axis=1)
        held[:, 1] += 2.0 * np.pi * np.where(inner, turns[idx], 0).sum(axis=1)
    else:
        w = _own_weights(cyl[idx], seen, own[idx])
        a = coo_matrix((np.r_[np.ones(m), -w[inner]], (np.r_[np.arange(m), i], np.r_[np.arange(m), j])), (m, m))
        held = (np.where(inner[..., None], 0.0, seen) * w[..., None]).sum(axis=1)
        held[:, 1] += 2.0 * np.pi * (np.where(inner, turns[idx], 0) * w).sum(axis=1)
    out = cyl.copy()
    out[idx] = _solve2(a.tocsc(), held)
    return out


def _chart_region(p, nb, cluster, charts: _TargetCharts, near, held, rings, labels, mesh=None, own=None, new=False):
    """One chart over a cluster of bad nodes: (region mask, the region's new positions), or None.

    B's patch is the triangles within ``rings`` rings (by edges) of the cluster's closest triangles,
    flattened (:meth:`_TargetCharts.flatten`); the region is the copy's nodes whose closest
    triangles are within ``rings - 2`` of them (joined to the cluster), and its rim is held where it is.
    With ``mesh``, a patch that is no disc has its holes filled or is laid on a cylinder; with ``new``
    as well, a patch that is a disc as it is gives False (the discs' stage has judged it: not again).
    """
    s = np.flatnonzero(cluster)
    tri, bary = near
    depth = charts.rings(np.unique(tri[s]), rings)
    patch = depth >= 0
    corners = None
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        flat = charts.flatten(patch)
        if flat is not None and new:
            return False
        if flat is None and mesh is not None:
            filled = charts.fill(patch)
            if (filled != patch).any():  # holes between scattered closest triangles: filled, inside the region's reach
                depth = np.where(filled & ~patch, 0, depth)
                patch = filled
                flat = charts.flatten(patch)
            if flat is None:
                flat = charts.flatten_annulus(patch)  # a band round a tube of B: a chart on a cylinder
                if flat is not None:
                    row, uv, corners = flat
    if flat is None:
        return None
    if corners is None:
        row, uv = flat
    on = (depth[tri] >= 0) & (depth[tri] <= rings - 1)
    inside = on & on[nb].all(axis=1) & ~held  # the rim (the region's outside neighbours) lies on the patch too
    lab = labels(inside)
    keep = np.unique(lab[s])
    region = np.isin(lab, keep[keep >= 0]) & inside
    if not region.any():
        return None
    rim = np.zeros(len(region), dtype=bool)
    rim[nb[region].ravel()] = True
    rim &= ~region
    if not rim.any():
        return None
    xy = np.zeros((len(p), 2))
    on = region | rim
    if corners is None:
        xy[on] = charts.to_chart(row, uv, tri[on], bary[on])
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # scipy's MatrixRankWarning for a singular system, caught just below
            new = _tutte(nb, region, xy, own)
        if not np.isfinite(new[region]).all():
            return None  # a piece of the region with no rim (a singular system)
        at = new[region]
    else:
        xy[on] = np.einsum("mj,mjk->mk", bary[on], corners[tri[on]])
        turns = _turns(nb, on, xy[:, 1])
        if not _unwind(mesh, nb, region, on, turns):
            return None
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            new = _tutte_periodic(nb, region, xy, turns, own)
        if not np.isfinite(new[region]).all():
            return None
        s_, th = new[region, 0], new[region, 1]
        at = np.exp(s_)[:, None] * np.column_stack([np.cos(th), np.sin(th)])
    pts, found = charts.lift(patch, row, uv, at)
    if not found.all() or not np.isfinite(pts).all():
        return None
    return region, pts


def _halves(cluster: np.ndarray, p: np.ndarray) -> tuple:
    """The cluster's nodes split in two across their principal axis (a patch of B that is no disc, cut)."""
    idx = np.flatnonzero(cluster)
    x = p[idx] - p[idx].mean(axis=0)
    axis = np.linalg.svd(x, full_matrices=False)[2][0]
    side = x @ axis < np.median(x @ axis)
    a, b = np.zeros_like(cluster), np.zeros_like(cluster)
    a[idx[side]] = True
    b[idx[~side]] = True
    return a, b


def chart_untangle(
    mesh: SimplexMesh, target, *, distances=None, grow=CHART_GROW, passes: int = CHART_PASSES, stages=CHART_STAGES
):
    """Lay each patch of bad nodes out again in a chart of B: Tutte's layout in B's flattened patch, lifted back.

    :func:`untangle` and :func:`even_crowd` relax the copy in 3-D and project back onto B by closest
    points, which is no chart: where the fit piled a limb of A's onto a small part of B, the piled
    sheets keep their order and fold. Here, for each connected patch of bad nodes (folded, on a face
    turned against B or on a crossing face, grown by one ring), B's triangles within k rings of the
    nodes' closest triangles (k from :data:`CHART_GROW`, a pass each) are flattened one-to-one when
    they form a disc (:meth:`_TargetCharts.flatten`; a patch that is no disc is halved, at most
    :data:`CHART_SPLITS` times). The copy's nodes whose closest triangles (and their neighbours') lie
    within k - 1 rings, joined to the patch, are the region; their outside neighbours, the rim, are
    held. In the chart every region node is put at its three neighbours' mean (one sparse solve:
    Tutte's barycentric embedding, which for a disc with a convex rim has every face convex, so no
    fold and no overlap), then lifted onto B through the chart. The rim's image is only nearly
    convex and a face's fan is straight in 3-D, so each region is kept only where its folded nodes
    and its nodes on crossing faces (two rings round it) both do not rise and one falls, and a pass
    only if the fit both ways stays within the targets (or no worse). The whole is kept under
    :func:`even_crowd`'s rule (neither count rises, one falls, the fit within the targets or no worse).

    What the discs leave is charted again, wider: a patch with holes (scattered closest triangles) has
    them filled (:meth:`_TargetCharts.fill`), and a patch that is a band round a tube of B (Euler
    characteristic 0, two rims) is laid on a flat cylinder (:meth:`_TargetCharts.flatten_annulus`), where
    the copy's nodes are put at their neighbours' mean with the angle taken round the cylinder
    (:func:`_tutte_periodic`); a copy face that winds round the tube is first cancelled against one
    winding the other way (:func:`_unwind`). This second stage is kept only where it leaves fewer folds
    or crossings than the discs did and neither more (armadillo -> torus.off: 2 / 30 -> 0 / 0). A third
    stage charts every patch again with the nodes that are not bad keeping their barycentric
    coordinates among their neighbours as weights (:func:`_own_weights`; positive, so still Floater's
    embedding), which does not even a fine copy out into folds at the held rim (face -> lion's patch on
    B: 2 folds -> 0, where the uniform layout gave 10), kept under the same rule. ``stages`` picks them
    (:data:`CHART_STAGES`).
    """
    from .intersect import mesh_self_intersections

    t0 = time.perf_counter()
    if not isinstance(target, MeshTarget):
        target = MeshTarget(*target)
    p0 = np.asarray(mesh.points, dtype=np.float64)
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    check = _Check(mesh, target)
    res = UntangleResult(mesh, cover=check.cover(p0))
    if res.cover[0] > CHART_MAX_COVER:
        res.note = f"the copy covers the target {res.cover[0]:.2f} times: not charted"
        return res
    if res.cover[0] < CHART_TURNED * res.cover[1]:
        res.note = (
            f"the copy is turned over on the target (signed cover {res.cover[0]:.2f}, unsigned {res.cover[1]:.2f}): "
            "no chart turns a whole sheet back; not charted"
        )
        return res
    charts = _TargetCharts(target)
    nodes_near = _Near(target)
    labels = _Components(nb)
    held = np.zeros(len(p0), dtype=bool)
    ends = np.flatnonzero(np.asarray(mesh.face_is_end, dtype=bool))
    held[_face_nodes(mesh, ends)] = True

    def state(x):
        fold = check.fold(x)
        inv = np.flatnonzero(check.inverted(x))
        if len(inv):
            fold = fold.copy()
            fold[_face_nodes(mesh, inv)] = True
        xs = mesh_self_intersections(mesh, x)
        cross = np.zeros(len(x), dtype=bool)
        if xs.count:
            cross[_face_nodes(mesh, xs.faces)] = True
        return fold, cross, int(check.fold(x).sum()), int(xs.count)

    fold, cross, folds0, cross0 = state(p0)
    f, c = folds0, cross0
    res.folds, res.crossings = (folds0, folds0), (cross0, cross0)
    if not (fold | cross).any():
        res.note = "nothing to chart"
        res.seconds = time.perf_counter() - t0
        return res
    fits = None
    if distances is not None:
        before = fit_of(mesh, target, distances)

        def fits(x):
            after = fit_of(SimplexMesh(x, mesh.neighbors, mesh.corner_faces, mesh.face_is_end), target, distances)
            fits.last = (x, after)
            return all(after[k] <= _limit(k, before[k]) for k in after)

    p = p0.copy()
    # three stages, each on what the last left, and kept only where it leaves fewer folds or crossings and neither
    # more: discs (the charts as they were); the patches that are no disc, holes filled or on cylinders; every
    # chart again with the nodes that are not bad keeping their place among their neighbours (_own_weights)
    for kind in stages:
        wide, keeps = kind != "disc", kind == "own"
        if wide:
            if not (fold | cross).any() or res.cover[0] > CHART_WIDE_MAX_COVER:
                break  # a copy wrapping B: what the discs leave is the wrap, which no chart unwinds
            stage = (p, fold, cross, f, c, getattr(fits, "last", None))
        for _ in range(passes):
            gained = False
            for factor in grow:
                bad = fold | cross
                if not bad.any():
                    break
                lab = labels(_grow(bad, nb, 1))
                near = nodes_near(p)
                q = p.copy()
                taken = np.zeros(len(p), dtype=bool)
                regions = []
                todo = [(lab == k, 0) for k in range(int(lab.max()) + 1)]
                while todo:
                    cluster, depth = todo.pop()
                    how = dict(mesh=mesh if wide else None, own=~bad if keeps else None, new=wide and not keeps)
                    got = _chart_region(p, nb, cluster, charts, near, held, factor, labels, **how)
                    if got is False:
                        continue
                    if got is None:
                        if depth < CHART_SPLITS and cluster.sum() > 1:
                            todo += [(half, depth + 1) for half in _halves(cluster, p)]
                        continue
                    if (got[0] & taken).any():
                        continue
                    region, pts = got
                    q[region] = pts
                    taken |= _grow(region, nb, 2)
                    regions.append(region)
                if not regions:
                    continue
                fq, cq, fqn, cqn = state(q)
                keep = np.zeros(len(p), dtype=bool)
                for region in regions:
                    watch = _grow(region, nb, 2)
                    bf, bc = int((fold & watch).sum()), int((cross & watch).sum())
                    af, ac = int((fq & watch).sum()), int((cq & watch).sum())
                    if af <= bf and ac <= bc and af + ac < bf + bc:
                        keep |= region
                if keep.any():
                    trial = np.where(keep[:, None], q, p)
                    if fits is not None and not fits(trial):
                        continue  # a region left part of B uncovered (a rim whose shadow is not simple): not this pass
                    if np.array_equal(trial, q):
                        p, fold, cross, f, c = trial, fq, cq, fqn, cqn  # every region kept: the trial's state
                    else:
                        p = trial
                        fold, cross, f, c = state(p)
                    gained = True
            if not gained:
                break
        if wide and (f > stage[3] or c > stage[4] or (f, c) == stage[3:5]):
            p, fold, cross, f, c = stage[:5]
            if fits is not None:
                fits.last = stage[5]
    res.seconds = time.perf_counter() - t0
    if f > folds0 or c > cross0 or (f, c) == (folds0, cross0):
        res.note = f"no chart lowered the folded nodes or the crossings without raising the other ({f}, {c})"
        return res
    out = SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    if distances is not None:
        seen = getattr(fits, "last", None)  # the last pass's trial is measured already
        after = seen[1] if seen is not None and np.array_equal(seen[0], p) else fit_of(out, target, distances)
        res.accuracy = (before, after)
        worse = [k for k in after if after[k] > _limit(k, before[k])]
        if worse:
            res.note = "the charts would worsen the fit (" + ", ".join(worse) + ")"
            res.seconds = time.perf_counter() - t0
            return res
    res.mesh, res.folds, res.crossings, res.taken = out, (folds0, f), (cross0, c), True
    res.moved = int((p != p0).any(axis=1).sum())
    res.seconds = time.perf_counter() - t0
    return res
