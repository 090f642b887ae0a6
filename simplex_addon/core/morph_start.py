"""The metamorphosis's start without folds: T's new nodes laid out on A (issue 12, item 3).

T(A -> B) (:func:`~.metamorphosis.plan_morph`) refines A's copy where B asks (the fit's T5s),
and the start is A with T replayed on it. Replayed, a T5 puts its two new nodes on the chords
of the edges it splits, at the fractions recorded on the copy, so where the copy refined a
detail of B many times over, A's patch gets chains of chords inside chords: faces along one old
edge with all their nodes on it (no area), faces not star-shaped from their centroid (folded
nodes) and faces turned against A's surface (sphere -> face.obj: 234 folded nodes, 17 faces
turned over, 85 crossing pairs on the first leg's start).

:func:`place_new_nodes` moves the new nodes only (A's own nodes stay where they are, so T's
inverse gives A back to the bit) by shape matching of the faces round the bad nodes, as
:class:`~.fitting.FoldRelaxer` does, but each face is matched to a regular polygon in the plane
of **A's** normal at the face's centroid, its corners turning about that normal: a face turned
over is turned back (the relaxer on its own makes it regular, still turned over), and a
pleat of faces spreads out along A. The nodes stay near A: each is pulled towards its faces'
planes through their centroids, which lie near A. A face round a held node that is bad is
shifted so that its held corners sit on their nodes (the free ones come round it). Each
connected region of moved nodes is kept only where it has fewer bad nodes and no more nodes on
crossing faces than the replay (:func:`_by_region`), and the whole only if it is better.

The relaxation folds faces the replay had right on its way (a face's polygon is sized by its own
mean edge: a sliver along one old chord is blown up over the small faces next to it), and a
relaxation is kept where it lowers the bad count overall: sphere -> face.obj's first leg's start
(the capped face's closed start, 5,126 nodes) came out with 46 folded nodes, 46 of its 48 bad nodes
good on the replay. What is still bad is then untangled (:meth:`StartPlacement.untangle`): the
free nodes within 2, 4, then 8 rings of the bad ones are moved by one L-BFGS minimisation so that
every fan triangle's signed area about the face's reference normal reaches :data:`MARGIN` of the
region's median, the move off A (along A's normal) costing its square; kept only where it lowers
the bad count and crosses no more. That start: 224 / 66 (the replay) -> 46 / 0 (relaxed) -> 0 / 0,
in float32 too; the morph's worst baked frame 47 / 29 -> 0 / 0 (60 steps, both legs 0..0..0).
halftunnel -> face.obj's worst frame 22 / 12 -> 8 / 3 (its first leg starting with 20 -> 3 folded
nodes; the open start's 30, on its closed ends' lids off A, unchanged).

Measured (folded nodes / crossing pairs, the replay -> placed; benchmarks/bench_metamorphosis.py
pairs): sphere -> face.obj start 87 / 19 -> 0 / 0 and the first leg's start 234 / 85 -> 2 / 0;
sphere(2) -> face.obj 64 / 18 -> 0 / 0 and 117 / 50 -> 10 / 14; halftunnel -> face.obj 145 / 51 ->
35 / 45. Left: faces off A (closed ends' lids, a handle joined through A's inside on the direct
start: sphere -> kitten.off 301 / 193 -> 179 / 127, sphere -> torus.off's 47 folds unchanged) take
their own smoothed orientation and are mostly left as the replay put them.
"""

from __future__ import annotations

import numpy as np

from .fitting import FoldTest, MeshTarget
from .mesh import SimplexMesh

__all__ = ["StartPlacement", "place_new_nodes"]

#: Rings the bad nodes are grown by (a round each), sweeps per round, part of the way moved per sweep.
RINGS = (1, 2, 4, 8, 16)
SWEEPS = 60
STEP = 0.8
#: A face is on A where its centroid is within this many of A's mean (rendered) edge lengths of A's surface.
NEAR = 0.1
#: Face -> node -> face passes smoothing the reference normal of a face off A.
SMOOTH = 3
#: Rounds over :data:`RINGS` at most (while one lowers the bad count).
ROUNDS = 4
#: Rings round the nodes still bad after the relaxation that :meth:`StartPlacement.untangle` frees, tried in turn.
UNTANGLE_RINGS = (2, 4, 8)
#: The fan triangles' signed area :meth:`StartPlacement.untangle` asks for, as a fraction of the region's median.
MARGIN = 0.05
#: L-BFGS iterations of one :meth:`StartPlacement.untangle` at most.
UNTANGLE_ITERATIONS = 3000


class StartPlacement:
    """Shape matching of faces to regular polygons about a surface's normals, moving some nodes only.

    Parameters
    ----------
    mesh : SimplexMesh
        The structure.
    surface : MeshTarget
        The surface whose normals orient the faces (A's, :func:`~.convert.to_triangles`).
    free : (n,) bool
        The nodes that may move.
    """

    def __init__(self, mesh: SimplexMesh, surface: MeshTarget, free):
        off = np.asarray(mesh.face_offsets, dtype=np.int64)
        self.fv = np.asarray(mesh.face_vertices, dtype=np.intp)
        self.sizes = np.diff(off)
        self.nf = len(self.sizes)
        self.fo = np.repeat(np.arange(self.nf), self.sizes)
        nxt = np.arange(1, len(self.fv) + 1)
        nxt[off[1:] - 1] = off[:-1]
        self.nxt = self.fv[nxt]
        self.keep = ~np.asarray(mesh.face_is_end, dtype=bool)
        self.n = int(mesh.n_nodes)
        self.nb = np.asarray(mesh.neighbors, dtype=np.intp)
        self.cf = np.asarray(mesh.corner_faces, dtype=np.intp)
        self.free = np.asarray(free, dtype=bool)
        self.fold = FoldTest(mesh)
        self.surface = surface
        v, t = surface.vertices, surface.triangles
        nrm = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
        self.tri_normals = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
        self.own = self._smoothed_own(np.asarray(mesh.points, dtype=np.float64))
        edges = np.linalg.norm(v[t[:, 1]] - v[t[:, 0]], axis=1)
        self.near = NEAR * float(edges.mean()) if len(edges) else 0.0
        self.groups = {}
        for k in np.unique(self.sizes[self.keep]):
            f = np.flatnonzero((self.sizes == k) & self.keep)
            ring = self.fv[off[f][:, None] + np.arange(k)[None, :]]
            self.groups[int(k)] = (f, ring)
        self.row = np.zeros(self.nf, dtype=np.intp)
        for f, _ in self.groups.values():
            self.row[f] = np.arange(len(f))

    def _centroids_areas(self, p):
        cen = np.stack([np.bincount(self.fo, p[self.fv, j], self.nf) for j in range(3)], axis=1)
        cen /= np.maximum(self.sizes, 1)[:, None]
        tri = np.cross(p[self.fv] - cen[self.fo], p[self.nxt] - cen[self.fo])
        area = np.stack([np.bincount(self.fo, tri[:, j], self.nf) for j in range(3)], axis=1)
        return cen, area

    def face_normals(self, p) -> np.ndarray:
        """(faces, 3) each face's reference normal: A's at the closest point of its centroid where that is on A.

        A face whose centroid is farther from A than :data:`NEAR` of A's mean edge (a closed end's lid, a
        handle's tube through A's inside) takes its own vector area at the positions the placement started
        from, smoothed over :data:`SMOOTH` passes of face -> node -> face sums (a few turned faces among
        many are outvoted). Kept for a relaxation's sweeps: the faces move little.
        """
        cen = self._centroids_areas(p)[0]
        _, dist, tri, _ = self.surface.closest(cen, return_triangles=True)
        on = (np.asarray(dist) < self.near)[:, None]
        return np.where(on, self.tri_normals[tri], self.own)

    def _smoothed_own(self, p) -> np.ndarray:
        a = self._centroids_areas(p)[1]
        a[~self.keep] = 0.0
        for _ in range(SMOOTH):
            node = np.stack([np.bincount(self.fv, a[self.fo, j], self.n) for j in range(3)], axis=1)
            a = np.stack([np.bincount(self.fo, node[self.fv, j], self.nf) for j in range(3)], axis=1)
        return a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-300)

    def bad(self, p, normals=None) -> tuple:
        """(bad nodes, folded nodes, turned faces): folded, or on a face whose vector area points against A."""
        bad = self.fold(p)
        folds = int(bad.sum())
        cen, area = self._centroids_areas(p)
        nrm = self.face_normals(p) if normals is None else normals
        turned = (np.einsum("ij,ij->i", area, nrm) < 0) & self.keep
        if turned.any():
            bad = bad.copy()
            for f, ring in self.groups.values():
                bad[ring[turned[f]].ravel()] = True
        return bad, folds, int(turned.sum())

    def _targets(self, p, faces, normals, anchor=None):
        """Per node, the sum of its faces' regular-polygon corners (about A's normal) and their count."""
        acc = np.zeros((self.n, 3))
        cnt = np.zeros(self.n)
        g_sizes = self.sizes[faces]
        for k, (_, ring_all) in self.groups.items():
            sel = faces[g_sizes == k]
            if not len(sel):
                continue
            ring = ring_all[self.row[sel]]
            q = p[ring]
            c = q.mean(axis=1)
            a = normals[sel]
            z = q - c[:, None, :]
            u = z[:, 0] - np.einsum("fj,fj->f", z[:, 0], a)[:, None] * a
            un = np.linalg.norm(u, axis=1)
            flat = ~(un > 1e-300)
            if flat.any():
                u[flat] = np.cross(a[flat], np.array([1.0, 1e-3, 0.0]))
                un[flat] = np.linalg.norm(u[flat], axis=1)
            u /= np.maximum(un, 1e-300)[:, None]
            w = np.cross(a, u)
            corners = np.exp(2j * np.pi * np.arange(k) / k)
            zc = np.einsum("fkj,fj->fk", z, u) + 1j * np.einsum("fkj,fj->fk", z, w)
            turn = zc @ np.conj(corners)
            at = np.abs(turn)
            turn = np.where(at > 1e-300, turn / np.maximum(at, 1e-300), 1.0)
            e = z - z[:, np.r_[1:k, 0], :]
            edge = np.linalg.norm(e, axis=2).mean(axis=1)
            t = (0.5 / np.sin(np.pi / k) * edge * turn)[:, None] * corners[None, :]
            x = c[:, None, :] + t.real[..., None] * u[:, None, :] + t.imag[..., None] * w[:, None, :]
            if anchor is not None:
                # a face round a held bad node: its polygon shifted so that the held corners are where their
                # nodes are (the free nodes come round a held node they left outside, which cannot move)
                held = anchor[ring]
                nh = held.sum(axis=1)
                some = nh > 0
                if some.any():
                    shift = ((q - x) * held[..., None]).sum(axis=1) / np.maximum(nh, 1)[:, None]
                    x[some] += shift[some][:, None, :]
            r = ring.ravel()
            x = x.reshape(-1, 3)
            for j in range(3):
                acc[:, j] += np.bincount(r, weights=x[:, j], minlength=self.n)
            cnt += np.bincount(r, minlength=self.n)
        return acc, cnt

    def score(self, p) -> int:
        """Folded nodes plus faces turned against the surface."""
        _, f, t = self.bad(p)
        return f + t

    def untangle(self, points, rings: int, margin: float = MARGIN, iterations: int = UNTANGLE_ITERATIONS):
        """The free nodes within ``rings`` rings of the bad ones moved so that every fan triangle is turned A's way.

        The relaxation (:meth:`__call__`) is kept where it lowers the bad count overall, and on the way it folds
        faces that the replay had right (sphere -> face.obj's closed start: 46 of the 48 bad nodes it leaves were
        good on the replay): a face's regular polygon is sized by its own mean edge, so a sliver of nodes along one
        old chord next to small faces is blown up over them. Here the fans' signed areas about each face's
        reference normal (:meth:`face_normals`) are pushed up to ``margin`` of the region's median fan area, each
        short of it costing its squared shortfall, each node's move along A's normal at its closest point costing
        its square (scaled by the same area) so that the nodes stay on A: one L-BFGS minimisation
        (scipy.optimize), with the analytic gradient. Returns the positions (the input where nothing is bad).
        """
        from scipy.optimize import minimize

        x = np.asarray(points, dtype=np.float64).copy()
        nrm = self.face_normals(x)
        bad = self.bad(x, nrm)[0]
        region = bad.copy()
        for _ in range(int(rings)):
            region = region | region[self.nb[:, 0]] | region[self.nb[:, 1]] | region[self.nb[:, 2]]
        free = np.flatnonzero(region & self.free)
        if not bad.any() or not len(free):
            return x
        faces = np.unique(self.cf[free])
        faces = faces[self.keep[faces]]
        corner = np.isin(self.fo, faces)
        cfo, ci, cj = self.fo[corner], self.fv[corner], self.nxt[corner]
        n_c = nrm[cfo]
        inv = 1.0 / np.maximum(self.sizes, 1)

        def fans(p):
            cen = np.stack([np.bincount(cfo, p[ci, j], self.nf) for j in range(3)], axis=1) * inv[:, None]
            u, v = p[ci] - cen[cfo], p[cj] - cen[cfo]
            return np.einsum("ij,ij->i", n_c, np.cross(u, v)), u, v

        scale = float(np.median(np.abs(fans(x)[0])))
        if not scale > 0.0:
            return x
        delta = margin * scale
        _, _, tri, _ = self.surface.closest(x[free], return_triangles=True)
        up = self.tri_normals[tri]
        x_free = x[free].copy()

        def energy(z):
            p = x.copy()
            p[free] = z.reshape(-1, 3)
            a, u, v = fans(p)
            short = np.maximum(delta - a, 0.0)
            g_a = -2.0 * short / scale**2
            gi, gj = np.cross(v, n_c) * g_a[:, None], np.cross(n_c, u) * g_a[:, None]
            gc = -(gi + gj)  # through the face's centroid, shared out over its corners
            g_face = np.stack([np.bincount(cfo, gc[:, j], self.nf) for j in range(3)], axis=1) * inv[:, None]
            g = np.stack(
                [
                    np.bincount(ci, gi[:, j], self.n)
                    + np.bincount(cj, gj[:, j], self.n)
                    + np.bincount(ci, g_face[cfo, j], self.n)
                    for j in range(3)
                ],
                axis=1,
            )
            off = np.einsum("ij,ij->i", p[free] - x_free, up)
            e = float((short**2).sum()) / scale**2 + float((off**2).sum()) / scale
            return e, (g[free] + (2.0 * off / scale)[:, None] * up).ravel()

        res = minimize(energy, x_free.ravel(), jac=True, method="L-BFGS-B", options=dict(maxiter=int(iterations)))
        x[free] = res.x.reshape(-1, 3)
        return x

    def relax(self, points, rings: int, sweeps: int = SWEEPS, step: float = STEP) -> np.ndarray:
        """``sweeps`` sweeps over the free nodes within ``rings`` rings of the bad ones (stops when none is bad)."""
        x = np.asarray(points, dtype=np.float64).copy()
        nrm = self.face_normals(x)
        bad = self.bad(x, nrm)[0]
        for _ in range(int(sweeps)):
            if not bad.any():
                break
            region = bad.copy()
            for _ in range(int(rings)):
                region = region | region[self.nb[:, 0]] | region[self.nb[:, 1]] | region[self.nb[:, 2]]
            idx = np.flatnonzero(region & self.free)
            if not len(idx):
                break
            faces = np.unique(self.cf[idx])
            faces = faces[self.keep[faces]]
            acc, cnt = self._targets(x, faces, nrm, bad & ~self.free)
            move = idx[cnt[idx] > 0]
            x[move] += step * (acc[move] / cnt[move, None] - x[move])
            bad = self.bad(x, nrm)[0]
        return x

    def __call__(self, points, rings=RINGS, sweeps: int = SWEEPS, step: float = STEP, rounds: int = ROUNDS):
        """Relaxed positions: rounds of :meth:`relax` with each of ``rings``, a ring's result kept where it is better.

        Large regions can undo what small ones did (faces of very different sizes side by side pull
        against each other: sphere -> face.obj's start, 23 bad nodes after 2 rings, 254 after 16), so
        each relaxation is kept only if it lowers :meth:`score`; rounds go on while one does (the
        crossings are judged per region afterwards, :func:`_by_region`).
        """
        x = np.asarray(points, dtype=np.float64).copy()
        best = self.score(x)
        for _ in range(int(rounds)):
            gained = False
            for r in rings:
                if not best:
                    return x
                y = self.relax(x, r, sweeps, step)
                s = self.score(y)
                if s < best:
                    x, best, gained = y, s, True
            if not gained:
                break
        return x


def place_new_nodes(mesh_a: SimplexMesh, start: SimplexMesh, new) -> tuple:
    """The start with its ``new`` nodes (T's, not A's) moved off its folds and turned faces, along A.

    Parameters
    ----------
    mesh_a : SimplexMesh
        A, whose rendered surface (:func:`~.convert.to_triangles`) orients the faces.
    start : SimplexMesh
        A with T replayed on it (:func:`~.metamorphosis._replay`).
    new : (n,) bool
        The start's nodes T made (the others are A's and do not move).

    Returns
    -------
    (SimplexMesh, dict)
        The start (the input itself where nothing was bad, or nothing got better) and
        ``{"before": (folds, turned, crossings), "after": (...), "taken": bool}``.
    """
    from .convert import to_triangles
    from .intersect import mesh_self_intersections

    new = np.asarray(new, dtype=bool)
    report = dict(taken=False)
    if not new.any():
        return start, report
    va, ta = to_triangles(mesh_a)
    placer = StartPlacement(start, MeshTarget(va, ta), new)
    p0 = np.asarray(start.points, dtype=np.float64)
    bad0, f0, t0 = placer.bad(p0)
    x0 = int(mesh_self_intersections(start, p0).count)
    report["before"] = report["after"] = (f0, t0, x0)
    if not bad0.any() and not x0:
        return start, report
    p = _by_region(start, placer, p0, placer(p0))
    _, f1, t1 = placer.bad(p)
    x1 = int(mesh_self_intersections(start, p).count)
    for rings in UNTANGLE_RINGS:  # what the relaxation left (or folded on the way): the fans untangled
        if not f1 + t1:
            break
        q = placer.untangle(p, rings)
        _, f2, t2 = placer.bad(q)
        x2 = int(mesh_self_intersections(start, q).count)
        if f2 + t2 < f1 + t1 and x2 <= x1:
            p, f1, t1, x1 = q, f2, t2, x2
    report["after"] = (f1, t1, x1)
    if f1 + t1 < f0 + t0 and x1 <= x0 or (f1 + t1 <= f0 + t0 and x1 < x0):
        report["taken"] = True
        return SimplexMesh(p, start.neighbors, start.corner_faces, start.face_is_end), report
    report["tried"], report["after"] = report["after"], report["before"]
    return start, report


def _by_region(mesh: SimplexMesh, placer: StartPlacement, p0: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``p0`` with the moved regions of ``p`` taken where they have fewer bad nodes and no more crossing faces.

    A region is a connected patch of moved nodes with two rings round it; its bad nodes are
    :meth:`StartPlacement.bad`'s, its crossings the faces of its nodes that cross another face
    (:func:`~.intersect.mesh_self_intersections`). Where a closed end's lid or a handle's tube is
    off A, relaxing its faces can cross them through A's (sphere -> kitten.off's start: 193 -> 1,632
    crossing pairs); such regions keep the replay's positions.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from .intersect import mesh_self_intersections

    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    moved = (p != p0).any(axis=1)
    if not moved.any():
        return p0
    region = moved.copy()
    for _ in range(2):
        region = region | region[nb[:, 0]] | region[nb[:, 1]] | region[nb[:, 2]]
    i = np.repeat(np.arange(len(nb)), 3)
    j = nb.ravel()
    ok = region[i] & region[j]
    g = coo_matrix((np.ones(int(ok.sum())), (i[ok], j[ok])), shape=(len(nb),) * 2)
    _, lab = connected_components(g, directed=False)
    lab = np.where(region, lab, -1)
    k = int(lab.max()) + 1

    def per_region(x):
        bad = placer.bad(x)[0]
        crossing = np.zeros(len(nb), dtype=bool)
        faces = mesh_self_intersections(mesh, x).faces
        if len(faces):
            off = np.asarray(mesh.face_offsets, dtype=np.int64)
            fv = np.asarray(mesh.face_vertices, dtype=np.int64)
            for f in np.asarray(faces, dtype=np.int64).ravel():  # a few hundred faces at most
                crossing[fv[off[f] : off[f + 1]]] = True
        inside = lab >= 0
        return (
            np.bincount(lab[inside & bad], minlength=k),
            np.bincount(lab[inside & crossing], minlength=k),
        )

    b0, c0 = per_region(p0)
    b1, c1 = per_region(p)
    keep_lab = np.flatnonzero((b1 < b0) & (c1 <= c0) | (b1 <= b0) & (c1 < c0))
    keep = np.isin(lab, keep_lab) & moved
    return np.where(keep[:, None], p, p0)
