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
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .errors import ParameterError
from .fitting import FoldTest, MeshTarget
from .geometry import node_areas
from .mesh import SimplexMesh

__all__ = ["UntangleResult", "bad_nodes", "even_crowd", "fit_of", "target_cover", "untangle", "untangle_copy"]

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
    """Each face's centroid and vector area (the sum of its centroid fan's normals), by bincounts."""

    def __init__(self, mesh: SimplexMesh):
        off = np.asarray(mesh.face_offsets, dtype=np.int64)
        self.fv = np.asarray(mesh.face_vertices, dtype=np.int64)
        self.sizes = np.diff(off)
        self.nf = len(self.sizes)
        self.fo = np.repeat(np.arange(self.nf), self.sizes)
        nxt = np.arange(1, len(self.fv) + 1)
        nxt[off[1:] - 1] = off[:-1]
        self.nxt = self.fv[nxt]
        self.keep = ~np.asarray(mesh.face_is_end, dtype=bool)

    def __call__(self, p):
        cen = np.stack([np.bincount(self.fo, p[self.fv, j], self.nf) for j in range(3)], axis=1)
        cen /= np.maximum(self.sizes, 1)[:, None]
        tri = np.cross(p[self.fv] - cen[self.fo], p[self.nxt] - cen[self.fo])
        area = np.stack([np.bincount(self.fo, tri[:, j], self.nf) for j in range(3)], axis=1)
        return cen, area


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
        v, t = target.vertices, target.triangles
        n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
        self.area = float(np.linalg.norm(n, axis=1).sum() / 2.0)
        self.normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    def inverted(self, p) -> np.ndarray:
        """(faces,) bool: the non-end faces facing against B."""
        cen, area = self.faces(p)
        _, _, tri, _ = self.target.closest(cen, return_triangles=True)
        return (np.einsum("ij,ij->i", area, self.normals[tri]) < 0) & self.faces.keep

    def cover(self, p) -> tuple:
        """(signed, unsigned) area of the faces along B's normal, over B's area (1, 1 covering B once)."""
        cen, area = self.faces(p)
        _, _, tri, _ = self.target.closest(cen, return_triangles=True)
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


def untangle_copy(mesh: SimplexMesh, target, distances) -> SimplexMesh:
    """The hook in :func:`~.metamorphosis.plan_morph` (the copy as finished).

    :func:`untangle`, then :func:`even_crowd` and, if the evening was kept, :func:`untangle` again (spot -> bob's copy:
    166 folds / 6,660 crossings -> 97 / 376 evened -> 78 / 292 relaxed again, the fit unchanged).
    """
    if not isinstance(target, MeshTarget):
        target = MeshTarget(*target)
    mesh = untangle(mesh, target, distances=distances).mesh
    even = even_crowd(mesh, target, distances=distances)
    if not even.taken:
        return mesh
    return untangle(even.mesh, target, distances=distances).mesh  # the crowd opened, the umbrella clears more
