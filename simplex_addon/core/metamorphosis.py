"""Metamorphosis across structures: T(A -> B) computed by fitting A's copy onto B (docs/MATH.md 6, 7.4).

The paper morphs A into an object B of another structure in three steps: apply a
transformation T(A -> B) so that A has B's structure, give every node B's shape,
and let the internal force carry A there. It finds T by fitting A onto B and
editing by hand. :func:`plan_morph` computes it:

0. **A's structure first, where B has less.** A's ends are closed where B has none
   (a T2 across each end with both pieces no ends, then T5s: its inverse T1 opens the
   end again). A's handles that B lacks are cut (T4) along the shortest non-separating
   cycle of A's edges (:func:`~.topology.shortest_nonseparating_cycle`, a Z2 cohomology
   basis by tree-cotree): the loop round the handle's thinnest part, where the cut is
   least visible. :meth:`~.topology.MeshEditor.cut_cycle` makes it a zig-zag by T2s, the
   T4's two new faces close the cut and T5s split them. A cut torus is a bent tube, no
   blob: its copy starts from a spherical embedding (Tutte in a disk, onto the sphere).
   Between two different positive genera *every* handle of A is cut first (the copy goes
   through genus 0, and B's tunnels are all joined as from a sphere: :func:`_variants_for`);
   that copy's embedding is evened (:func:`_even_on_sphere`: the harmonic one crowds a cut
   tube's ends), its probe goes on while folded, and a fit stage that crosses it over is
   undone.
1. **A copy of A is fitted onto B's surface.** The copy is first relaxed into a
   blob under curvature continuity (A's own structure, none of its detail) and
   stretched onto the ellipsoid of B's principal axes that encloses B, like a fit's
   starting ellipsoid; then three stages pull it onto B (closest points on B's
   triangles, a wide range and strong attraction first, short range last).
2. **Resolution where B asks.** Adaptive stages apply T5 where the surface turns
   or the copy is far from B, in the editor ids of step 0, so that T is one
   :class:`~.topology.Transformation` of A.
3. **The start, in B's structure.** T replayed on A itself gives A's shape with the
   copy's structure; the copy's positions are B's shape in that structure. The
   ordinary morph (:func:`~.morph.morph`) then carries one into the other.

4. **Handles where B has tunnels A lacks (T3, computed), early.** A probe fits the blob
   for :data:`PROBE_STEPS` steps without attraction: the copy then spans each tunnel of B
   as two facing *membranes* (patches of faces far from B, normals opposite) and has not
   folded yet. :func:`find_tunnel_faces` finds them; a pair counts only where the curve
   through its gap links a cycle of B's homology basis (:func:`linking_number`,
   :func:`~.topology.homology_basis`): a groove or the gap between two limbs links none.
   Both membranes are merged into one face each by T1s (their surface removed), the two
   rims joined (T2s, T3), and the fit goes on with the handle. Joined after the fit, the
   membranes had been squeezed onto the tunnel's wall into a pleat of faces turned against
   B's normal (sphere -> torus.off: 149 folded nodes; none so). Tunnels no probe finds are
   joined after the fit (:func:`_add_handles`, the old way).
5. **Two legs, and back.** :attr:`MorphPlan.legs`: A into the probe's copy (A's genus),
   then the copy with the handles joined at the membranes into B's shape; the genus changes
   between them. :meth:`MorphPlan.reverse` is B -> A by T's inverse (B's shape in A's
   structure morphed into A); :attr:`MorphPlan.events` says where and when each change of
   topology happens. The legs' middle states are put on the fitted copy
   (:func:`_legs_on_copy`): the nodes the copy keeps at its positions, the membranes a
   harmonic disc across each tunnel; the probe's own state had strips rolled over B's thin
   parts, turned inside out, that the morph turned over and back (sphere20k -> torus.off: 143
   and 80 folded nodes half-way, none so). Folded nodes left on the copy and on the legs'
   middle states are moved onto harmonic patches (:func:`_unfold_locally`), on the copy put
   back onto B. Frames are checked for folds and self-intersections (:func:`check_frames`,
   :mod:`.intersect`; :meth:`MorphPlan.morph_legs` morphs and checks both legs).
6. **Errors.** A TopologyError inside any step comes out as a :class:`~.errors.PlanError`
   naming the pair and the step.

A target with ends is capped, planned closed, and the copy's lids over the caps are opened
as ends by recorded T1s (:mod:`.morph_ends`).

Measured (benchmarks/bench_metamorphosis.py, the README's table): sphere -> torus.off,
sphere -> eight.off, sphere -> kitten and sphere -> fertility reach the genus and the
issue's accuracy (0.03-0.24 % mean both ways), the first two with no folded node on the
copy or on any frame of either leg. Not reached: the direct morph ``start ->
target_points`` links A's faces through A's inside (its first frames fold: morph the legs);
spot -> bob is above the p95 target; copies are fold-free only where the harmonic patches
stay on B. Between two positive genera through genus 0: torus.off -> eight and eight ->
torus.off within 0.05-0.07 % mean and 0.16-0.18 % p95 both ways, no fold, no crossing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .convert import from_triangles, to_triangles
from .errors import DivergenceError, ParameterError, PlanError, TopologyError
from .fitting import FitStage, MeshTarget, adaptation_criterion, fit, fold_count, mean_edge_length
from .geometry import face_fans as _face_fans
from .geometry import harmonic_fill as _harmonic_fill
from .geometry import node_areas as _node_areas
from .mesh import SimplexMesh, face_walk
from .solver import Solver, SolverParams
from .topology import (
    IdMap,
    MeshEditor,
    Transformation,
    homology_basis,
    shortest_nonseparating_cycle,
)
from .transform import adapt_resolution

__all__ = ["MorphPlan", "check_frames", "find_tunnel_faces", "plan_morph", "surface_distances"]


def check_frames(mesh: SimplexMesh, states, cap: int | None = None) -> list:
    """Folded nodes and self-intersections of each state on ``mesh``'s structure (a morph's frames).

    Parameters
    ----------
    mesh : SimplexMesh
        The structure (its own positions: the frames' start, for the cap).
    states : (k, n, 3) array-like
        Positions, one state per row (:attr:`~.morph.MorphResult.states`).
    cap : int, optional
        Count each frame's crossings up to past this many, then stop (default
        :func:`~.intersect.frames_cap`: ``max(1000, 10 x`` the start's count``)``): a crumpled frame
        costs seconds, not the hour of its billions of candidate pairs.

    Returns
    -------
    list of dict
        ``{"folds": fold_count, "intersections": crossing triangle pairs, "complete": bool}`` per state
        (:func:`~.fitting.fold_count`, :func:`~.intersect.mesh_self_intersections`); ``complete`` False:
        ``intersections`` is a lower bound (at least that many pairs cross).
    """
    from .intersect import frame_crossings, frames_cap

    states = np.asarray(states, dtype=np.float64)
    if cap is None:
        cap = frames_cap(mesh)
    out = []
    for x in states:
        c, complete = frame_crossings(mesh, x, cap)
        out.append(dict(folds=int(fold_count(mesh, x)), intersections=c, complete=complete))
    return out


#: Steps of curvature continuity that turn A's copy into a blob before it is stretched onto B.
BLOB_STEPS = 300
#: Accuracy the copy must reach, as fractions of B's bounding-box diagonal (issue 12).
MEAN_TOL = 0.005
P95_TOL = 0.02


@dataclass(frozen=True)
class MorphPlan:
    """A's start and B's shape in one structure, and the transformation that made it.

    Attributes
    ----------
    start : SimplexMesh
        A in the copy's structure (T applied to A): the morph's start.
    target_points : (n, 3) float64
        B's shape in the same structure (the fitted copy).
    transformation : Transformation
        T(A -> B) in A's editor ids: ``transformation.apply(A)`` gives ``start``'s structure.
    accuracy : dict
        ``mean_to_target``, ``p95_to_target`` (from the copy's surface to B's),
        ``mean_from_target``, ``p95_from_target`` (B's to the copy's): fractions of B's
        bounding-box diagonal.
    genus : int
        B's genus, which the start has too (A's, raised by the handles).
    ends : int
    seconds : float
    stages : list of dict
        The fit's per-stage report (the refits after the handles included).
    handles : list of dict
        One per T3 handle added: ``faces`` (the two faces joined, in T's editor ids),
        ``on_target`` (their two centroids on the copy where they were joined, across B's
        tunnel), ``on_start`` (the same faces' centroids on A), ``depth`` (how far the
        first face was from B), ``gap`` (the two faces' distance across the tunnel),
        ``operations`` (T1 + T2 + T3 steps), ``step`` (the T3's index in T) and, for a
        handle joined at the probe, ``membrane_faces`` (the faces of each membrane merged
        away; (0, 0) where the merge was refused and the faces were joined as they were).
    folds : int
        Folded nodes of the copy (:func:`~.fitting.fold_count` of ``target_points``).
    change_step : int
        Where the genus rises in T: ``transformation[:change_step]`` comes before the
        handles (ends closed, cuts; the fit's T5 too where the handles were joined after
        the fit), the rest after (-1: no handle added).
    membrane_start, membrane_points, membrane_joined
        With handles, the morph passes through the copy spanning B's tunnels as membranes,
        where the handles' rims face each other a short gap apart, instead of linking
        far-apart faces of A through its inside: ``membrane_start`` is A in the structure
        before the handles (``transformation[:change_step]`` applied to A),
        ``membrane_points`` the copy then (the probe's state: membranes across B's
        tunnels, no fold), and ``membrane_joined`` the copy then with the rest of T applied
        (membranes merged away, the rims joined, the fit's new nodes on its edges, folded
        nodes moved onto harmonic patches): the structure of ``start``. :attr:`legs` gives
        the two legs, ``membrane_start -> membrane_points`` then ``membrane_joined ->
        target_points``; the genus changes between them. None without handles.
    warnings : tuple of str
        What did not reach the issue's figures: the copy farther from B than
        :data:`MEAN_TOL` / :data:`P95_TOL` either way (a handle misplaced shows so), or a
        folded copy (the morph's last frames fold there too).
    events : tuple of dict
        Where and when the topology changes, one per change, in T's order: ``kind``
        (``"end closed"``, ``"handle removed"``, ``"handle added"``), ``step`` (the index in
        ``transformation`` of its T2 / T4 / T3), ``sides`` (the nodes in T's editor ids: the
        end's ring; the cut's two sides, the rings of its two closing faces; empty for a handle
        added), ``on_start`` (where on A: a list of points, the centroid of each side, or of
        each of the two joined faces), ``on_target`` (the same on the copy, B's shape),
        ``size`` (the end's ring's length, the cycle's length or the handle's gap), and
        ``when``: ``"frame 0"`` (T applied to A before the morph: the lid of a closed end
        appears there; a cut's two closing faces lie on each other there, unseen) or
        ``"between the legs"`` (a handle, joined where the copy's membranes face each other:
        ``membrane_points -> membrane_joined``; with the direct morph, frame 0).
    start_id_map : IdMap or None
        The ids ``start``'s nodes and faces have in T's editor (for ``transformation.inverse()``
        on the start's structure, :meth:`reverse`).
    removed : list of dict
        One per handle of A removed by a T4: ``cycle`` (its nodes, A's indices: the shortest
        non-separating cycle, where the handle is thinnest), ``length``, ``operations``.
    intersections : dict
        Crossing triangle pairs (:func:`~.intersect.mesh_self_intersections`, the centroid fans
        :func:`~.fitting.fold_count` checks): ``"mesh"`` (A as given), ``"target"`` (B's
        triangles), ``"start"``, ``"copy"`` (``target_points`` on the start's structure) and,
        with legs, ``"membrane_points"`` and ``"membrane_joined"``. The frames between are
        counted by :meth:`morph_legs` (:func:`check_frames`).
    cover : tuple
        (signed, unsigned) cover of B by the copy (:func:`~.untangle.target_cover`): 1 where it covers B
        once, above where it wraps B more than once (no valid surface, whatever its accuracy).
    start_inside : float or None
        Share of the copy's starting nodes inside B (:func:`inside_share`; 0 for a start round B).
    """

    start: SimplexMesh
    target_points: np.ndarray
    transformation: Transformation
    accuracy: dict
    genus: int
    ends: int
    seconds: float
    stages: list = field(default_factory=list)
    handles: list = field(default_factory=list)
    folds: int = 0
    change_step: int = -1
    membrane_start: SimplexMesh | None = None
    membrane_points: np.ndarray | None = None
    membrane_joined: SimplexMesh | None = None
    warnings: tuple = ()
    events: tuple = ()
    start_id_map: IdMap | None = None
    removed: list = field(default_factory=list)
    intersections: dict = field(default_factory=dict)
    cover: tuple = ()
    start_inside: float | None = None

    def morph_legs(
        self, steps: int = 60, record_every: int = 5, hold: str = "volume", check: bool = True, callback=None
    ) -> list:
        """Each of :attr:`legs` morphed as ``cli morph`` and Morph to Target bake them; every recorded frame checked.

        The morph is :func:`.morph_legs.morph_legs`'s (each leg on its graded path, the closing and opening iris, the
        steps shared out between the legs, each leg starting where the last ended, the area held where the volume
        fails), not a plain :func:`~.morph.morph` per leg.

        Parameters
        ----------
        steps : int
            Steps in all (shared out between the legs, :func:`.morph_legs.leg_steps`).
        record_every, hold
            Keys every ``record_every`` steps; what is held (``"volume"``, ``"area"`` or ``"target"``).
        check : bool
            Count folded nodes and self-intersections on every recorded state as baked (float32, as
            :func:`.morph_legs.check_bake` counts them; :func:`check_frames`).
        callback : callable, optional
            ``callback(fraction)`` with the progress; True stops (:class:`.morph_legs.Stopped` is raised).

        Returns
        -------
        list of dict
            One per leg: ``mesh`` (its structure, at the positions it was morphed from), ``result`` (the
            :class:`~.morph.MorphResult`), ``frames`` (:func:`check_frames` of ``result.states``; empty without
            ``check``), ``hold`` (what was held), ``notes`` (:attr:`.morph_legs.LegsMorph.notes`).
        """
        from .intersect import frames_cap
        from .morph_legs import morph_legs

        stop = [False]

        def on_step(fraction):
            if callback is not None and callback(fraction):
                stop[0] = True

        res = morph_legs(self, steps=steps, every=record_every, hold=hold, should_stop=lambda: stop[0], on_step=on_step)

        def frames(m, states):
            # as baked (float32, as check_bake counts them): the states morph_legs counted are not counted again
            baked = np.asarray(states, dtype=np.float32).astype(np.float64)
            return check_frames(m, baked, cap=frames_cap(m, baked[0])) if check and len(baked) else []

        return [dict(mesh=m, result=r, frames=frames(m, r.states), hold=res.hold, notes=res.notes) for m, r in res.legs]

    @property
    def legs(self) -> list:
        """The morph as legs of one structure each: ``[(mesh, target_points), ...]``, to morph in turn.

        With handles added: A (with T's steps before the handles) into the copy spanning B's
        tunnels as membranes (``membrane_start -> membrane_points``, A's genus), then the copy
        with the handles joined at the membranes into B's shape (``membrane_joined ->
        target_points``, B's genus): the genus changes between the legs, where the membranes
        face each other. Otherwise one leg, ``start -> target_points``.
        """
        if self.membrane_start is not None and self.membrane_joined is not None:
            return [(self.membrane_start, self.membrane_points), (self.membrane_joined, self.target_points)]
        return [(self.start, self.target_points)]

    def undo(self, points, refill: bool | None = None) -> SimplexMesh:
        """``transformation.inverse()`` applied to the start's structure at ``points``: A's structure.

        Parameters
        ----------
        points : (n, 3) array-like
            Positions in the start's structure (the copy, a morph's state).
        refill : bool, optional
            Nodes of A that T deleted (a membrane merged away before a handle's join) come back
            at their positions on A (False), or at the mean of their neighbours (True: a harmonic
            patch, where ``points`` are not A's shape). Default: False for the start's own
            points (then the result is A to the bit), True otherwise.

        Returns
        -------
        SimplexMesh
            A's structure (A's node count, genus and ends); the nodes A has keep their positions
            in ``points``, T's nodes are removed, its cuts joined back, its closed ends opened.

        Raises
        ------
        ParameterError
            ``points`` of the wrong shape.
        """
        p = np.asarray(points, dtype=np.float64)
        if p.shape != (self.start.n_nodes, 3):
            raise ParameterError(f"points must have shape ({self.start.n_nodes}, 3); got {p.shape}")
        at = SimplexMesh(p, self.start.neighbors, self.start.corner_faces, self.start.face_is_end)
        if not len(self.transformation):
            return at
        out, back_map = self.transformation.inverse().apply(at, self.start_id_map)
        if refill is None:
            refill = not np.array_equal(p, self.start.points)
        if refill:
            known = np.isin(np.asarray(back_map.node_ids), np.asarray(self.start_id_map.node_ids))
            out = SimplexMesh(
                _harmonic_fill(out.points, out.neighbors, ~known), out.neighbors, out.corner_faces, out.face_is_end
            )
        return out

    def reverse(self) -> MorphPlan:
        """The plan of the morph back, B -> A, by T's inverse (the paper's Inv(1)=2, Inv(3)=4).

        Its start is B's shape (the copy) with ``transformation.inverse()`` applied: A's
        structure, B's shape (handles T3 added cut again by T4 where they were joined, cuts joined
        back by T3, closed ends open again, T5 nodes removed). Its ``target_points`` are A's
        points. The morph of one into the other is a same-structure morph (:func:`~.morph.morph`).
        Its ``transformation`` is the inverse, recorded in T's editor ids (it applies to the
        forward plan's start with ``start_id_map``).
        """
        inv = self.transformation.inverse()
        back_b = self.undo(self.target_points)
        back_a = self.undo(self.start.points)
        events = tuple(
            dict(ev, kind=_REVERSE_KIND[ev["kind"]], step=len(self.transformation) - 1 - ev["step"])
            for ev in reversed(self.events)
        )
        return MorphPlan(
            start=back_b,
            target_points=back_a.points.copy(),
            transformation=inv,
            accuracy=dict(self.accuracy),
            genus=int(back_a.counts.genus),
            ends=int(back_a.counts.n_ends),
            seconds=0.0,
            handles=[],
            folds=int(fold_count(back_b)),
            events=events,
        )


_REVERSE_KIND = {
    "end closed": "end opened",
    "end opened": "end closed",
    "handle removed": "handle added",
    "handle added": "handle removed",
}


def _sample_surface(vertices, triangles, n: int, seed: int = 0) -> np.ndarray:
    """About ``n`` points on a triangle surface, by area (trimesh's sampler), plus every vertex."""
    import trimesh  # lazily: 0.45 s to import, like the rest of core

    v = np.asarray(vertices, dtype=np.float64)
    surface = trimesh.Trimesh(v, np.asarray(triangles, dtype=np.int64), process=False)
    pts, _ = trimesh.sample.sample_surface(surface, int(n), seed=seed)
    return np.vstack([v, pts])


def _closest(target: MeshTarget, points: np.ndarray) -> np.ndarray:
    out = target.closest(points)
    return out[0] if isinstance(out, tuple) else out


def surface_distances(vertices_a, triangles_a, vertices_b, triangles_b, samples: int = 20000) -> dict:
    """Distances between two triangle surfaces both ways, as fractions of B's bounding-box diagonal.

    Returns
    -------
    dict
        ``mean_to_target`` / ``p95_to_target``: from points on A (its vertices and ``samples``
        points by area) to B's surface; ``mean_from_target`` / ``p95_from_target``: the other way.
    """
    vb = np.asarray(vertices_b, dtype=np.float64)
    diag = float(np.linalg.norm(np.ptp(vb, axis=0)))
    if not diag > 0:
        raise ParameterError("the target has zero size")
    ta = MeshTarget(vertices_a, triangles_a)
    tb = MeshTarget(vertices_b, triangles_b)
    pa = _sample_surface(vertices_a, triangles_a, samples)
    pb = _sample_surface(vertices_b, triangles_b, samples, seed=1)
    d_ab = np.linalg.norm(_closest(tb, pa) - pa, axis=1) / diag
    d_ba = np.linalg.norm(_closest(ta, pb) - pb, axis=1) / diag
    return {
        "mean_to_target": float(d_ab.mean()),
        "p95_to_target": float(np.percentile(d_ab, 95)),
        "mean_from_target": float(d_ba.mean()),
        "p95_from_target": float(np.percentile(d_ba, 95)),
    }


def _enclosing_blob(mesh: SimplexMesh, target_vertices: np.ndarray, scale: float = 1.1) -> np.ndarray:
    """A's copy relaxed into a blob and stretched onto the ellipsoid enclosing B on B's principal axes."""
    s = Solver(mesh, SolverParams(alpha_tangent=0.3, alpha_normal=0.3, gamma=0.3, rigidity=3))
    s.step(BLOB_STEPS)
    return _onto_ellipsoid(s.points, target_vertices, scale)


#: Rounds of the spherical relaxation (Laplacian, recentred, back onto the sphere) after the Tutte start.
SPHERE_ROUNDS = 300


def _spherical_embedding(mesh: SimplexMesh) -> np.ndarray:
    """A genus-0 mesh laid on the unit sphere without folds: Tutte in a disk, then onto the sphere, then relaxed.

    The largest face's ring is put on a circle and every other node at the mean of its
    neighbours (Tutte's embedding: convex faces for a 3-connected planar graph, one sparse
    solve); the inverse stereographic projection of the disk scaled by 4 puts the ring near
    the south pole, and :data:`SPHERE_ROUNDS` rounds of "neighbour mean, recentred, normalised"
    even out the spacing. Used where A's own shape is no blob (a torus cut open is a bent tube:
    curvature continuity straightens it far too slowly).
    """
    from scipy.sparse import identity
    from scipy.sparse.linalg import splu

    n = mesh.n_nodes
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    off = np.asarray(mesh.face_offsets, dtype=np.int64)
    fv = np.asarray(mesh.face_vertices, dtype=np.int64)
    f0 = int(np.argmax(np.diff(off)))
    ring = fv[off[f0] : off[f0 + 1]]
    ang = 2.0 * np.pi * np.arange(len(ring)) / len(ring)
    fixed = np.zeros(n, dtype=bool)
    fixed[ring] = True
    uv = np.zeros((n, 2))
    uv[ring, 0], uv[ring, 1] = np.cos(ang), np.sin(ang)
    free = np.flatnonzero(~fixed)
    loc = np.full(n, -1)
    loc[free] = np.arange(len(free))
    rows = np.repeat(np.arange(len(free)), 3)
    cols = nb[free].ravel()
    inner = loc[cols] >= 0
    a = coo_matrix(
        (np.full(int(inner.sum()), 1.0 / 3.0), (rows[inner], loc[cols[inner]])), shape=(len(free), len(free))
    )
    rhs = np.zeros((len(free), 2))
    np.add.at(rhs, rows[~inner], uv[cols[~inner]] / 3.0)
    lu = splu((identity(len(free)) - a).tocsc())
    uv[free] = lu.solve(rhs)
    w = 4.0 * uv
    r2 = (w**2).sum(axis=1)
    x = np.column_stack([2 * w[:, 0], 2 * w[:, 1], r2 - 1.0]) / (1.0 + r2)[:, None]
    for _ in range(SPHERE_ROUNDS):  # vectorised over the nodes
        x = x[nb].mean(axis=1)
        x -= x.mean(axis=0)
        x /= np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-300)
    return x


#: With every handle of A cut (the start through genus 0), the copy starts from the evened spherical embedding
#: (:func:`_even_on_sphere`); a copy with only A's extra handles cut keeps the harmonic one.
EVEN_CUT_START = True
#: With every handle of A cut, a fit stage that more than doubles the copy's crossing triangle pairs (and adds more
#: than this many) is undone, and the fit goes on from its start (:func:`_fit_stages`).
UNCROSSED_SLACK = 50
#: Rounds of :func:`_even_on_sphere` at most, its weights' exponent per round, its relaxation sweeps per round,
#: and how many rounds in a row may lose ground before it stops (the feedback overshoots past its best state).
EVEN_ROUNDS = 40
EVEN_GAMMA = 0.2
EVEN_SWEEPS = 30
EVEN_PATIENCE = 3
#: :func:`_even_on_sphere` stops at the first fold-free state whose 5th percentile of node areas is this share of
#: the mean. Even areas cost isotropy (a tube's rings keep their node counts on the sphere): evened to 0.72, the
#: twice-cut eight.off's probe on torus.off kept about 300 folded nodes to 800 steps; to 0.12, none at 400 (median
#: longest / shortest edge 2.05 against 3.55); the cut torus.off's on the eight none at 200 (0.14; 484 at 0.81).
EVEN_ENOUGH = 0.1


def _even_on_sphere(mesh: SimplexMesh, x: np.ndarray, patience: int = EVEN_PATIENCE) -> np.ndarray:
    """A spherical embedding with the nodes' areas evened out: weighted neighbour means, the weights fed back.

    The harmonic embedding of :func:`_spherical_embedding` is nearly conformal, and a conformal
    map of a handle cut open (a tube of length L round a circumference C) crowds its ends by
    about exp(2 pi L / C): the cut torus.off's median node had 1 % of the mean area, its
    smallest 2e-6, and the fit could not spread the crowd before the probe (one of the eight's
    tunnels missed). Here every node goes to the mean of its neighbours weighted by a per-node
    weight (a convex combination, as in Floater's embedding, so no face turns over while the
    weights are positive), recentred and back onto the sphere; after each round of
    :data:`EVEN_SWEEPS` sweeps every weight is multiplied by (its node's area / the mean) **
    :data:`EVEN_GAMMA`: the neighbours of a crowded node pull it less, so crowded regions open.
    It stops at the first fold-free state whose 5th percentile of the areas reaches
    :data:`EVEN_ENOUGH` of the mean (the cut torus.off: 1.5e-5 -> 0.14, in 1 s); should the
    feedback overshoot first, the fold-free state with the largest 5th percentile is kept.
    ``patience`` rounds in a row without a better fold-free state stop it: the evening of a genus-0 A with
    limbs passes through folded rounds before it is even (spot: folded at rounds 4-13, fold-free with the 5th
    percentile 0.28 at round 14; :data:`SPHERE_PATIENCE`).
    """
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    w = np.ones(len(x))
    best, worse = None, 0
    for _round in range(EVEN_ROUNDS):
        q = _node_areas(mesh, x)
        q /= q.mean()
        score = float(np.percentile(q, 5))
        unfolded = fold_count(mesh, x) == 0
        if unfolded and score >= EVEN_ENOUGH:
            return x  # even enough: further evening stretches the faces (see EVEN_ENOUGH)
        if unfolded and (best is None or score > best[0]):
            best, worse = (score, x.copy()), 0
        else:
            worse += 1
            if worse >= patience:
                break
        w = np.clip(w * np.maximum(q, 1e-12) ** EVEN_GAMMA, 1e-8, 1e8)
        w /= np.exp(np.log(w).mean())
        wn = w[nb]
        wn /= wn.sum(axis=1, keepdims=True)
        for _ in range(EVEN_SWEEPS):  # vectorised over the nodes
            x = np.einsum("ijk,ij->ik", x[nb], wn)
            x -= x.mean(axis=0)
            x /= np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-300)
    return x if best is None else best[1]


#: Rounds without gain :func:`_even_on_sphere` waits for on the ``"sphere"`` start (a genus-0 copy on its evened
#: spherical embedding): spot's evening folds at rounds 4-13 and is fold-free and even (0.28) at 14.
SPHERE_PATIENCE = 15
#: Signed cover (:func:`~.untangle.target_cover`) above which a copy wraps B more than once (B's own simplex dual
#: reads 0.96-0.97; the wrapped copies of spot -> bob and armadillo -> torus.off 1.9-3.5).
WRAP_COVER = 1.1
#: A copy whose signed cover of B is below this share of its unsigned cover is turned over on B (its area facing
#: against B's normal above a third of that facing along it, about a quarter of the whole): blub -> bob's copy read
#: 0.21 / 1.12, a single cover 0.99 / 0.99. It counts
#: as wrapping B in :func:`_badness`, so A's evened sphere is tried.
TURNED_COVER = 0.5
#: The copy's last T5s on faces off B (:func:`_refine_far_faces`) are dropped where their refit raises its signed
#: cover more than this above the larger of its cover before and 1 (:func:`_covers_more`; a rise towards 1 is no
#: pile): each round's refit spreads a pile further (spot -> bob's copy 1.83 -> 2.04 -> 2.36 ->
#: 2.42 in its three rounds, its accuracy within the targets).
COVER_SLACK = 0.05


def _sphere_start(mesh: SimplexMesh, target_vertices: np.ndarray, radial: bool = False) -> np.ndarray:
    """A genus-0 copy's start on B's enclosing ellipsoid from its evened spherical embedding (one sheet round B).

    A's relaxed blob (:func:`_enclosing_blob`) keeps A's limbs (spot's blob fills 0.63 of its convex hull, the
    armadillo's 0.40), and the probe drags them onto whatever part of B is nearest: spot -> bob's probe
    covered B 1.24 times (a fifth of B bare, a twentieth under more than 3.5 sheets) and its fit 2.42 times.
    On the sphere every ray from the centre meets the copy once, as from an icosphere (sphere -> bob: 0.99).
    The harmonic embedding crowds A's limbs (spot's 5th percentile of node areas 8e-5 of the mean), so it
    is evened first (:func:`_even_on_sphere`, :data:`SPHERE_PATIENCE`). ``radial``: see :func:`_onto_ellipsoid`.
    """
    x = _even_on_sphere(mesh, _spherical_embedding(mesh), patience=SPHERE_PATIENCE)
    return _onto_ellipsoid(x, target_vertices, radial=radial)


#: Share of a start's nodes inside B (:func:`inside_share`) at most which it counts as enclosing B: a spherical start
#: evened by its axes' RMS (:func:`_onto_ellipsoid`) that leaves more inside is also tried laid radially on the
#: ellipsoid, where its copy is not clean (:func:`_tried_starts`).
INSIDE_OK = 0.01


def inside_share(points, target: MeshTarget) -> float:
    """Share of ``points`` inside the closed triangle surface ``target``, by the side of their closest point.

    The side is read against the angle-weighted pseudo-normal of the closest point's feature (the
    triangle's normal inside it, the sum of the two triangles' normals on an edge, the angle-weighted
    normal at a vertex), which gives the right sign for any point (Baerentzen and Aanaes 2005).
    """
    p = np.asarray(points, dtype=np.float64)
    v, t = target.vertices, target.triangles
    c, _, tri, bary = target.closest(p, return_triangles=True)
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    # angle-weighted vertex normals
    vn = np.zeros_like(v)
    for k in range(3):
        e1 = v[t[:, (k + 1) % 3]] - v[t[:, k]]
        e2 = v[t[:, (k + 2) % 3]] - v[t[:, k]]
        cos = np.einsum("ij,ij->i", e1, e2) / np.maximum(
            np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1), 1e-300
        )
        np.add.at(vn, t[:, k], np.arccos(np.clip(cos, -1.0, 1.0))[:, None] * fn)
    # edge normals: the two triangles' normals summed, per undirected edge
    ea = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    eb = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
    key = np.minimum(ea, eb) * len(v) + np.maximum(ea, eb)
    keys, inv = np.unique(key, return_inverse=True)
    en = np.zeros((len(keys), 3))
    np.add.at(en, inv, np.tile(fn, (3, 1)))
    tol = 1e-9
    n = fn[tri].copy()
    on = bary > tol  # the corners the closest point is not opposite to (3: inside the triangle)
    cnt = on.sum(axis=1)
    at_v = cnt == 1
    if at_v.any():
        corner = t[tri[at_v], np.argmax(on[at_v], axis=1)]
        n[at_v] = vn[corner]
    at_e = cnt == 2
    if at_e.any():
        off = np.argmin(on[at_e], axis=1)  # the corner opposite the edge
        tt = t[tri[at_e]]
        i0 = tt[np.arange(len(tt)), (off + 1) % 3]
        i1 = tt[np.arange(len(tt)), (off + 2) % 3]
        n[at_e] = en[np.searchsorted(keys, np.minimum(i0, i1) * len(v) + np.maximum(i0, i1))]
    return float((np.einsum("ij,ij->i", p - c, n) < 0).mean()) if len(p) else 0.0


def _onto_ellipsoid(x: np.ndarray, target_vertices: np.ndarray, scale: float = 1.1, radial: bool = False) -> np.ndarray:
    """A blob (points round their centroid) stretched onto the ellipsoid enclosing B on B's principal axes.

    ``radial``: ``x`` is a spherical embedding, and every node goes onto the ellipsoid along its direction from
    the centre, so every node lies round B. Otherwise the blob's axes are evened by their RMS and its farthest
    node put on the ellipsoid, which for a sphere sampled unevenly (a cut handle's crowded ends) squashes it and
    leaves many nodes inside it, and so inside B (:func:`inside_share`: the cut kitten's sphere on bob 57 %).
    """
    cx = x.mean(axis=0)
    _, sx, vxt = np.linalg.svd(x - cx, full_matrices=False)
    y = (x - cx) @ vxt.T
    if radial:
        y /= np.maximum(np.linalg.norm(y, axis=1, keepdims=True), 1e-300)
    else:
        y /= np.sqrt((y**2).mean(axis=0))
        y /= np.linalg.norm(y, axis=1).max()
    vb = np.asarray(target_vertices, dtype=np.float64)
    cb = vb.mean(axis=0)
    _, _, vbt = np.linalg.svd(vb - cb, full_matrices=False)
    local = (vb - cb) @ vbt.T
    mid = 0.5 * (local.max(axis=0) + local.min(axis=0))
    half = 0.5 * np.ptp(local, axis=0)
    half = np.maximum(half, 1e-3 * half.max())
    k = max(1.0, float(np.sqrt((((local - mid) / half) ** 2).sum(axis=1)).max()))
    if np.linalg.det(vxt) * np.linalg.det(vbt) < 0:
        y[:, 2] *= -1.0  # principal axes come with either handedness: never mirror the copy (inside out)
    return cb + ((y * half * k * scale) + mid) @ vbt


def _stages(n_nodes: int, adapt_to: int) -> list:
    """The fit of A's copy: gentle attraction with a firm normal term, so every state stays unfolded.

    A's structure has no coarser version to start from (a fit from an icosphere starts at 1,280
    nodes), so the first stage works at full resolution: with the attraction of
    :func:`~.fitting.default_stages` (0.5) it folded 2,000 of 5,120 nodes on Spot's legs.
    The stages after the first are "adaptive" ones (they keep the structure) so that the
    resolution may grow by T5 where B asks.
    """
    firm = SolverParams(alpha_tangent=0.3, alpha_normal=0.4, gamma=0.3, rigidity=3)
    mid = SolverParams(alpha_tangent=0.3, alpha_normal=0.3, gamma=0.3, rigidity=2)
    soft = SolverParams(alpha_tangent=0.3, alpha_normal=0.2, gamma=0.3, rigidity=1)
    stages = [
        FitStage(0, steps=400, beta=0.3, range_edges=30.0, attraction=0.25, params=firm),
        FitStage(0, steps=200, beta=0.4, range_edges=6.0, attraction=0.15, params=mid, adapt_nodes=n_nodes),
        FitStage(0, steps=150, beta=0.5, range_edges=3.0, attraction=0.05, params=soft, adapt_nodes=n_nodes),
    ]
    budget = n_nodes
    while budget < adapt_to:
        budget = min(adapt_to, int(budget * 1.35) + 2)
        stages.append(
            FitStage(0, steps=80, beta=0.6, range_edges=3.0, attraction=0.05, params=soft, adapt_nodes=budget)
        )
    # last, no attraction and the strongest even spacing: the tangential force unfolds the fans the
    # attraction creased, while the data force holds the surface on B
    spread = SolverParams(alpha_tangent=0.5, alpha_normal=0.2, gamma=0.3, rigidity=1)
    stages.append(FitStage(0, steps=300, beta=0.5, range_edges=3.0, attraction=0.0, params=spread, adapt_nodes=budget))
    return stages


def _face_geometry(mesh: SimplexMesh, points=None):
    """Centroid, unit normal (from the fan's vector area) and size of every face."""
    p = np.asarray(mesh.points if points is None else points, dtype=np.float64)
    cen, area, sizes, _, _ = _face_fans(mesh, p)
    norm = np.linalg.norm(area, axis=1, keepdims=True)
    return cen, area / np.maximum(norm, 1e-300), sizes


#: Rays round the gap between two membranes, and how many must meet B for it to be a tunnel.
RAYS = 12
RAYS_HIT = 11


def _encircled(target: MeshTarget, centre, axis, diag: float, samples: int = 96) -> bool:
    """Whether B goes round ``centre`` across ``axis``: RAYS rays perpendicular to it, marched to B's size.

    A ray meets B when one of its sample points comes within half a sample spacing of B's
    surface. In a tunnel every ray meets the tunnel's wall; across a groove or between two
    limbs some escape.
    """
    u = np.asarray(axis, dtype=np.float64)
    u = u / max(np.linalg.norm(u), 1e-300)
    e = np.eye(3)[int(np.argmin(np.abs(u)))]
    v = np.cross(u, e)
    v /= np.linalg.norm(v)
    w = np.cross(u, v)
    ang = 2.0 * np.pi * np.arange(RAYS) / RAYS
    dirs = np.cos(ang)[:, None] * v + np.sin(ang)[:, None] * w
    step = diag / samples
    t = step * np.arange(1, samples + 1)
    pts = np.asarray(centre, dtype=np.float64) + (dirs[:, None, :] * t[None, :, None]).reshape(-1, 3)
    _, d = target.closest(pts)
    hit = (d.reshape(RAYS, samples) < 0.5 * step).any(axis=1)
    return int(hit.sum()) >= RAYS_HIT


def linking_number(curve_a, curve_b) -> float:
    """Gauss linking number of two closed polygons (exact for polygons: Klenin and Langowski 2000).

    For every pair of segments ``p1 -> p2`` of A and ``p3 -> p4`` of B, the solid angle
    ``Omega`` swept (the sum of four arcsines of the normals of the quadrilateral
    ``p1 p3 p2 p4``'s faces) signed by ``((p4 - p3) x (p2 - p1)) . (p3 - p1)``; the sum over
    all pairs divided by ``4 pi`` is the linking number, an integer up to round-off where the
    two polygons do not meet. Vectorised over the pairs.

    Parameters
    ----------
    curve_a, curve_b : (m, 3), (k, 3) array-like
        The polygons' vertices in order (each closes back to its first vertex).

    Returns
    -------
    float
    """
    a = np.asarray(curve_a, dtype=np.float64)
    b = np.asarray(curve_b, dtype=np.float64)
    p1, p2 = a[:, None, :], np.roll(a, -1, axis=0)[:, None, :]
    p3, p4 = b[None, :, :], np.roll(b, -1, axis=0)[None, :, :]
    r13, r14, r23, r24 = p3 - p1, p4 - p1, p3 - p2, p4 - p2

    def unit(v):
        return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)

    n1, n2 = unit(np.cross(r13, r14)), unit(np.cross(r14, r24))
    n3, n4 = unit(np.cross(r24, r23)), unit(np.cross(r23, r13))

    def asin_dot(x, y):
        return np.arcsin(np.clip((x * y).sum(axis=-1), -1.0, 1.0))

    omega = asin_dot(n1, n2) + asin_dot(n2, n3) + asin_dot(n3, n4) + asin_dot(n4, n1)
    sign = np.sign((np.cross(p4 - p3, p2 - p1) * r13).sum(axis=-1))
    return float((omega * sign).sum() / (4.0 * np.pi))


def _tunnel_curve(c0, n0, c1, n1, diag: float) -> np.ndarray:
    """The closed polygon through a pair's gap: out along one face's normal, across the gap, out along the other's.

    From ``c0`` far out along ``n0`` (the membrane's outward normal, away from the gap) and
    from ``c1`` along ``n1``, then round far away: outside a ball of ``10 diag`` round B,
    where the closure cannot change a linking number with curves on B.
    """
    far = 10.0 * diag
    c0, c1 = np.asarray(c0, dtype=np.float64), np.asarray(c1, dtype=np.float64)
    p0, p1 = c0 + far * np.asarray(n0), c1 + far * np.asarray(n1)
    u = p1 - p0
    w = np.cross(u, np.eye(3)[int(np.argmin(np.abs(u)))])
    w *= 3.0 * far / max(np.linalg.norm(w), 1e-300)
    return np.array([c0, c1, p1, p1 + w, p0 + w, p0])


def find_tunnel_faces(
    mesh: SimplexMesh, target: MeshTarget, max_pairs: int = 1, far: float | None = None, loops=None
) -> list:
    """Pairs of faces of a fitted copy that span one of B's tunnels as two facing membranes.

    A face is *far* when its centroid lies farther from B than ``far`` (default: the
    larger of the mean edge length and ten times the 75th percentile of the nodes'
    distances to B, the fit's own residual). The far faces form patches (faces sharing
    an edge); a tunnel of B shows as two patches with opposite mean normals, one on
    each side of the hole. For every pair of patches with opposite normals the first
    face is the deepest of one patch (farthest from B), the second the face of the
    other patch nearest to it with a normal against the first's; pairs are taken
    by their gap less both faces' depths (central and close first), each patch once.
    A pair counts only where B goes round the gap between its faces (rays perpendicular
    to the pair's axis (its normals' difference) from the gap's middle meet B, :data:`RAYS_HIT` of :data:`RAYS`):
    membranes on both sides of a groove, or between two limbs, are not a tunnel.

    Parameters
    ----------
    mesh : SimplexMesh
        The fitted copy.
    target : MeshTarget
        B.
    max_pairs : int
        At most this many pairs.
    far : float, optional
        The distance from B above which a face is part of a membrane.
    loops : list of (L, 3) arrays, optional
        A basis of B's cycles (:func:`~.topology.homology_basis` on B's dual mesh, as points).
        Given, a pair counts only where the curve through its gap (out along one face's
        normal, across, out along the other's, closed far away) links one of them
        (:func:`linking_number`): it passes through a tunnel of B, which a groove or the gap
        between two limbs never does. Without, the rays' test (:data:`RAYS_HIT`).

    Returns
    -------
    list of dict
        ``faces`` (two face indices of ``mesh``), ``depth`` (the first face's distance
        to B), ``gap`` (the two centroids' distance), ``centroids`` ((2, 3)), ``patches``
        (the two patches' face counts); nearest pair first.
    """
    p = mesh.points
    _, d_node = target.closest(p)
    edge = mean_edge_length(p, mesh.neighbors)
    if far is None:
        far = max(edge, 10.0 * float(np.percentile(d_node, 75)))
    cen, nrm, _ = _face_geometry(mesh)
    _, d_face = target.closest(cen)
    diag = float(np.linalg.norm(np.ptp(target.vertices, axis=0)))
    is_far = d_face > far
    nf = len(cen)
    if not is_far.any():
        return []

    cf = np.asarray(mesh.corner_faces, dtype=np.int64)
    fa = cf.ravel()
    fb = np.roll(cf, -1, axis=1).ravel()  # the faces on either side of one edge at a node
    keep = is_far[fa] & is_far[fb]
    graph = coo_matrix((np.ones(int(keep.sum())), (fa[keep], fb[keep])), shape=(nf, nf))
    _, label = connected_components(graph, directed=False)
    label[~is_far] = -1
    patches = [np.flatnonzero(label == c) for c in np.unique(label[is_far])]
    mean_n = [nrm[f].sum(axis=0) for f in patches]
    mean_n = [v / max(np.linalg.norm(v), 1e-300) for v in mean_n]
    candidates = []
    for i in range(len(patches)):  # a handful of patches: a loop over pairs is cheap
        for j in range(len(patches)):
            if i == j or float(mean_n[i] @ mean_n[j]) > -0.3:
                continue
            f0 = int(patches[i][np.argmax(d_face[patches[i]])])
            other = patches[j][nrm[patches[j]] @ nrm[f0] < 0.0]
            if len(other) == 0:
                continue
            gaps = np.linalg.norm(cen[other] - cen[f0], axis=1)
            f1 = int(other[np.argmin(gaps)])
            gap = float(gaps.min())
            # the tunnel's axis from the two faces' normals (collapsed membranes may lie side by side)
            if loops is not None:
                curve = _tunnel_curve(cen[f0], nrm[f0], cen[f1], nrm[f1], diag)
                if max(abs(linking_number(curve, loop)) for loop in loops) < 0.5:
                    continue  # the gap's curve links no cycle of B: a groove or a dent, not a tunnel
            elif not _encircled(target, 0.5 * (cen[f0] + cen[f1]), nrm[f0] - nrm[f1], diag):
                continue  # a groove or a dent spanned on both sides, not a tunnel: B does not go round the gap
            # central and close: the membranes' middles, facing each other across the tunnel
            candidates.append((gap - float(d_face[f0] + d_face[f1]), gap, i, j, f0, f1))
    candidates.sort()
    used: set = set()
    out = []
    for _score, gap, i, j, f0, f1 in candidates:
        if i in used or j in used or len(out) >= max_pairs:
            continue
        used.update((i, j))
        out.append(
            dict(
                faces=(f0, f1),
                depth=float(d_face[f0]),
                gap=gap,
                centroids=cen[[f0, f1]].copy(),
                patches=(len(patches[i]), len(patches[j])),
                patch_faces=(patches[i].copy(), patches[j].copy()),
            )
        )
    return out


#: T5 rounds per handle joined, each of this fraction of the copy's nodes (as T5s): sphere -> eight
#: reached 0.45 % / 0.68 % mean with none, 0.29 % / 0.10 % with 8 (measured, bench_metamorphosis).
REFIT_ROUNDS = 4
REFIT_FRACTION = 0.04


def _open_stage() -> FitStage:
    """One fit after a T5 round of the handles' refit: a firm surface, a wide range, some attraction."""
    firm = SolverParams(alpha_tangent=0.3, alpha_normal=0.4, gamma=0.3, rigidity=3)
    return FitStage(0, steps=120, beta=0.4, range_edges=10.0, attraction=0.15, params=firm)


def _refit_stages() -> list:
    """The last refits, which keep the structure (one stage per :func:`~.fitting.fit` call)."""
    soft = SolverParams(alpha_tangent=0.3, alpha_normal=0.2, gamma=0.3, rigidity=1)
    spread = SolverParams(alpha_tangent=0.5, alpha_normal=0.2, gamma=0.3, rigidity=1)
    return [
        FitStage(0, steps=150, beta=0.5, range_edges=3.0, attraction=0.05, params=soft),
        FitStage(0, steps=300, beta=0.5, range_edges=3.0, attraction=0.0, params=spread),
    ]


#: Where the genus changes and A's is above 0, cut all of A's handles and join all of B's (else only the
#: difference). Off: measured, eight -> torus.off went from 2.8 % / 13 % (copy to B, mean / p95) and 5.6 % / 13 %
#: (B to copy) to 0.42 % / 2.0 % and 0.57 % / 3.5 %, but torus.off -> eight from 0.15 % / 0.39 % to 7.3 % / 22 % B to
#: copy (the cut torus's spherical start is crowded at the cut's faces, and the probe misses a tunnel). The default
#: of :func:`_plan_morph` only: :func:`plan_morph` tries the cut-all start first between two different positive
#: genera (:func:`_variants_for`), whose start is now evened (:func:`_even_on_sphere`).
CUT_ALL = False
#: Faces made by a cut or a closed end are split (T5) until none has more nodes than this.
MAX_NEW_FACE = 8


def _refine_faces(ed: MeshEditor, faces, max_size: int = MAX_NEW_FACE) -> int:
    """T5 on the given faces and on their pieces until none has more than ``max_size`` nodes; the count."""
    todo = [int(f) for f in faces]
    done = 0
    while todo:  # each T5 halves a face: about 2 p / max_size splits for a face of p nodes
        f = todo.pop()
        if not ed.is_face(f) or int(ed._fsize[f]) <= max_size:
            continue
        try:
            op = ed.refine_face(f)
        except TopologyError:
            continue
        done += 1
        todo += [f, int(op.args["new_face"])]
    return done


def _close_ends(ed: MeshEditor, mesh: SimplexMesh) -> list:
    """Close every end of ``mesh`` (editor ids = its indices): T2s across it, the pieces no ends (a lid).

    The lid's cuts and layout are :func:`~.morph_lids.close_end`'s: shortest balanced cuts in the
    ring's plane down to faces of A's size, laid as a harmonic dome bulging away from A. The first
    T2's inverse (a T1) merges the pieces back into an end, so the closing is recorded and undone
    like any step of T.
    """
    from .morph_lids import close_end

    events = []
    ends = np.flatnonzero(mesh.face_is_end)
    off = np.asarray(mesh.face_offsets, dtype=np.int64)
    fv = np.asarray(mesh.face_vertices, dtype=np.int64)
    for f in ends:  # one T2 per end (a handful)
        ring = ed.face_nodes(int(f))
        m = len(ring)
        try:  # the lid cut into faces of A's size by T2s, laid as a dome away from A (core.morph_lids)
            step = close_end(ed, mesh, int(f), MAX_NEW_FACE)
        except TopologyError as exc:
            raise TopologyError(f"end {int(f)} ({m} nodes) could not be closed: {exc}") from None
        p = mesh.points[fv[off[f] : off[f + 1]]]
        events.append(
            dict(
                kind="end closed",
                step=step,
                sides=[[int(x) for x in ring]],
                on_start=[p.mean(axis=0).tolist()],
                size=float(np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1).sum()),
                when="frame 0",
            )
        )
    return events


def _cut_handles(ed: MeshEditor, mesh: SimplexMesh, n_cuts: int) -> tuple:
    """Remove ``n_cuts`` handles of A by T4 cuts along its shortest non-separating cycles, the cuts closed.

    Each cut is the shortest cycle of edges (on A's positions) that does not separate the
    surface (:func:`~.topology.shortest_nonseparating_cycle`): the loop round the thinnest
    part of a handle, where the cut is least visible. :meth:`~.topology.MeshEditor.cut_cycle`
    makes it a zig-zag (T2s) and cuts it (T4); the two new faces close the cut (no ends), and
    T5s split them to the size of their neighbours.
    """
    events, removed = [], []
    for _k in range(n_cuts):
        cur, id_map = ed.to_mesh()
        ids = np.asarray(id_map.node_ids)
        cycle = shortest_nonseparating_cycle(cur)
        p = cur.points[cycle]
        length = float(np.linalg.norm(p - np.roll(p, -1, axis=0), axis=1).sum())
        mark = len(ed.log)
        ops = ed.cut_cycle(ids[cycle])
        t4 = ops[-1]
        _refine_faces(ed, t4.args["new_faces"])
        contour = [int(x) for x in t4.args["contour"]]
        pts = ed.points
        events.append(
            dict(
                kind="handle removed",
                step=mark + len(ops) - 1,
                sides=[contour[0::2], contour[1::2]],
                on_start=[pts[contour[0::2]].mean(axis=0).tolist(), pts[contour[1::2]].mean(axis=0).tolist()],
                size=length,
                when="frame 0",
            )
        )
        removed.append(dict(cycle=[int(x) for x in ids[cycle]], length=length, operations=len(ed.log) - mark))
    return events, removed


def _fit_stages(copy: SimplexMesh, id_map, target, stages, callback, uncrossed: bool = False):
    """:func:`~.fitting.fit` stage by stage, the adaptive stages' T5 done here in T's editor ids.

    The same refinement as the fit's own adaptive stages (T5 on the faces of the highest
    :func:`~.fitting.adaptation_criterion` above its 25th percentile, up to the stage's node
    budget), but in an editor that keeps the ids T has given so far
    (:meth:`~.topology.MeshEditor.from_id_map`): T stays one transformation of A whatever was
    done to A before the fit (ends closed, handles cut).
    """
    cur = copy
    ops = Transformation()
    report = []
    for st in stages:
        if st.adapt_nodes > cur.n_nodes + 1:
            ed = MeshEditor(cur) if id_map is None else MeshEditor.from_id_map(cur, id_map)
            ids = np.arange(cur.n_nodes) if id_map is None else np.asarray(id_map.node_ids)
            crit = adaptation_criterion(cur.points, cur.neighbors, target)
            by_id = np.zeros(ed.n_node_ids)
            by_id[ids] = crit
            ops = ops + adapt_resolution(
                ed,
                refine_above=float(np.percentile(crit, 25)),
                residual=by_id,
                max_operations=(int(st.adapt_nodes) - cur.n_nodes) // 2,
            )
            cur, id_map = ed.to_mesh()
        before = cur
        res = fit(target, [replace(st, adapt_nodes=0)], mesh=cur, callback=callback)
        cur = res.mesh
        report += res.stages
        if uncrossed:
            from .intersect import mesh_self_intersections

            was = mesh_self_intersections(before).count
            bound = max(2 * was, was + UNCROSSED_SLACK)
            # stops past the bound, listing its candidates lazily (a crumpled stage has millions: none counted first)
            crossed = mesh_self_intersections(cur, limit=bound, lazy=True)
            now = f"{crossed.count}" if crossed.complete else f"more than {bound}"
            if crossed.count > bound:
                # a stage that crossed the copy over is undone (its T5s kept) and the fit goes on from its start
                # (with A's handles all cut, torus.off -> eight: 52 crossing pairs after the second stage, 1,123
                # after the third); stopping there instead left eight -> kitten at 1,560 of 6,144 nodes
                report[-1] = dict(report[-1], undone=f"crossings {was} -> {now}")
                cur = before
    return cur, id_map, ops, report


def _replay(mesh: SimplexMesh, transformation: Transformation, place: bool = False):
    """T applied to A: the structure and the id map of the result.

    With ``place``, T's new nodes (the fit's T5s replayed on A's chords) are moved off the folds
    and turned faces they make there, along A's surface, A's own nodes kept (:func:`_placed`).
    """
    ed = MeshEditor(mesh)
    transformation.apply(ed)
    out, id_map = ed.to_mesh()
    return (_placed(mesh, out, id_map), id_map) if place else (out, id_map)


def _placed(mesh: SimplexMesh, start: SimplexMesh, id_map) -> SimplexMesh:
    """The start (T replayed on A) with T's new nodes laid out on A without folds (:mod:`.morph_start`).

    A's nodes (editor ids below A's node count) stay where they are, so T's inverse gives A
    back to the bit. sphere -> face.obj's capped start: 234 folded nodes, 17 faces turned
    against A, 85 crossing pairs -> 2, 0, 0.
    """
    from .morph_start import place_new_nodes

    if id_map is None:
        return start
    new = np.asarray(id_map.node_ids) >= mesh.n_nodes
    return place_new_nodes(mesh, start, new)[0]


def _replayed_on(mesh: SimplexMesh, transformation: Transformation) -> Transformation:
    """T as recorded by its replay on A: the same steps, their undo records taken on A's positions.

    A T1 recorded on the copy (a membrane merged away) keeps the copy's positions of the
    nodes it deletes, for its inverse T2 to put them back; replayed on A it keeps A's, so
    that T's inverse brings the start back to A exactly.
    """
    ed = MeshEditor(mesh)
    transformation.apply(ed)
    return Transformation(list(ed.log))


def _fit_with_handles(
    mesh, pre, copy, id_map, target, missing, plan_stages, callback, loops, probe=True, until_unfolded=False
) -> dict:
    """The fit of the copy and the handles B's tunnels ask for: joined at the probe (``probe``), else after the fit."""
    handles = []
    membrane = {}
    change_step = -1
    early = None
    if missing and probe:
        early = _early_handles(
            mesh, pre, copy, id_map, target, missing, plan_stages[0], callback, loops, until_unfolded=until_unfolded
        )
    if early is not None:
        # the handles joined at the probe (membranes removed, rims joined), then the rest of the fit
        joined, j_map, t3, handles, probe_points, stages, probe_steps = early
        joined_base = _replay(mesh, pre, place=True)[0]  # the probe's structure: A with T's steps before the handles
        change_step = len(pre)
        for h in handles:
            h["step"] = change_step + h.pop("t3_index")
        rest = [replace(plan_stages[0], steps=max(1, plan_stages[0].steps - probe_steps), attraction=0.0)]
        fitted, id_map, t_fit, more = _fit_stages(
            joined, j_map, target, rest + plan_stages[1:], callback, uncrossed=until_unfolded
        )
        stages += more
        transformation = pre + t3 + t_fit
        start, start_map = _replay(mesh, transformation)
        if not np.array_equal(start.neighbors, fitted.neighbors):
            raise TopologyError("the transformation with its handles did not give the fitted copy's structure")
        membrane = dict(
            membrane_start=joined_base,
            membrane_points=_unfold_locally(
                SimplexMesh(probe_points, joined_base.neighbors, joined_base.corner_faces, joined_base.face_is_end)
            ).points,
            membrane_joined=_unfold_locally(t_fit.apply(joined, j_map)[0] if len(t_fit) else joined),
        )
        if len(handles) < missing:  # the tunnels no probe found: joined after the fit
            base = len(transformation)
            fitted, id_map, t3b, late, refit_report = _add_handles(
                mesh, transformation, start, fitted, start_map, target, missing - len(handles), callback, loops
            )
            for h in late:
                h["step"] = base + h.pop("t3_index")
            stages += refit_report
            handles += late
            transformation = transformation + t3b
            start, start_map = _replay(mesh, transformation)
            if not np.array_equal(start.neighbors, fitted.neighbors):
                raise TopologyError("the transformation with its handles did not give the fitted copy's structure")
            joined_all = membrane["membrane_joined"]
            membrane["membrane_joined"] = t3b.apply(joined_all, _replay(mesh, pre + t3 + t_fit)[1])[0]
    else:
        fitted, id_map, t_fit, stages = _fit_stages(copy, id_map, target, plan_stages, callback)
        transformation = pre + t_fit
        start, start_map = _replay(mesh, transformation)
        if start.n_nodes != fitted.n_nodes or not np.array_equal(start.neighbors, fitted.neighbors):
            raise TopologyError(
                "the recorded transformation did not give the fitted copy's structure "
                f"({start.n_nodes} nodes against {fitted.n_nodes})"
            )
        if missing:
            change_step = len(transformation)
            membrane = dict(membrane_start=_placed(mesh, start, start_map), membrane_points=fitted.points.copy())
            fit_map = start_map
            membrane_mesh = fitted
            fitted, id_map, t3, handles, refit_report = _add_handles(
                mesh, transformation, start, fitted, start_map, target, missing, callback, loops
            )
            for h in handles:
                h["step"] = change_step + h.pop("t3_index")
            stages += refit_report
            transformation = transformation + t3
            start, start_map = _replay(mesh, transformation)
            if not np.array_equal(start.neighbors, fitted.neighbors):
                raise TopologyError("the transformation with its handles did not give the fitted copy's structure")
            membrane["membrane_joined"], _ = t3.apply(membrane_mesh, fit_map)
    return dict(
        fitted=fitted,
        id_map=id_map,
        transformation=transformation,
        start=start,
        start_map=start_map,
        handles=handles,
        membrane=membrane,
        change_step=change_step,
        stages=stages,
        probed=early is not None,
    )


def _legs_on_copy(
    mesh, transformation, change_step, membrane, start, start_map, copy_points, handles=(), tangled=None, target=None
) -> tuple:
    """The two legs' middle states moved onto the fitted copy: B's surface with membranes across its tunnels.

    The probe's copy (the first leg's end before) spans B's tunnels, but where B is thin its
    surface has not reached B yet: round a flat target the enclosing ellipsoid's rim is rolled
    over B's outer equator, a strip turned inside out (sphere20k -> torus.off: 4,026 nodes
    facing against B's normals, which :func:`~.fitting.fold_count` does not see: each face is
    whole). A morph into it must turn that strip over and the next one back: its stars rotate
    by about 180 degrees, and the as-rigid-as-possible path stands them on edge half-way
    (143 and 80 folded nodes at t = 0.5, the same with the path solved exactly at every step).

    Here every node of the membranes' structure that the copy keeps takes its place on the
    copy, the membranes' own nodes (merged away by T's T1s) a harmonic disc spanning their rim
    (one sparse solve), and the rest of T (from ``change_step``: the membranes merged, the rims
    joined by T3, the fit's T5s) is replayed on that state for the second leg's start. Folded
    nodes left on either (a disc's rim meets the wall at a crease) are moved onto harmonic
    patches (:func:`_unfold_locally`). The first leg then carries A onto B's surface with
    membranes, the genus changes there, and the second leg only opens the handle. Where the
    replay does not give the start's structure, the legs are left as they were.

    The copy as finished was untangled on B (:func:`~.untangle.untangle_copy`), which spread
    the handle's tube, piled at the tunnel's waist, over B as it could: its rims, the
    membranes' rims, came out wound across the tunnel's wall (spot -> torus.off: both round
    the tube's cross-section from 24 to 347 degrees, through the outer equator), and the discs
    spanning them crossed the wall and each other (161 crossing pairs on a copy with none).
    Where the discs cross so, given the copy ``tangled`` as fitted (before the untangling,
    the rims still at the waist) and ``target``, A's copy without its membranes (T up to the
    handles without the T3s: an open surface whose ends are the rims, :func:`_opened`) is
    untangled on its own from there, and the discs span its rims
    (:func:`_untangled_without_handles`); that state is taken where it crosses itself less
    and folds no more (spot -> torus.off: 161 -> 0 crossing pairs, no fold). Before that, where
    the discs cross, each is bowed outward into a dome (:func:`_membrane_domes`): two rims close
    together on B's wall span nearly the same flat disc (armadillo -> torus.off: 32 -> 0 pairs);
    the rebuilt state is still preferred where it crosses and folds no more than the domes.

    Returns
    -------
    (membrane, rebuilt)
        The legs' states, and whether they were made so from the copy without its membranes
        (:func:`_plan_morph` then refits the copy from the second leg's start, :data:`REJOIN_STEPS`).
    """
    m_start = membrane["membrane_start"]
    t_pre = Transformation(list(transformation.operations[:change_step]))
    t_rest = Transformation(list(transformation.operations[change_step:]))
    pre_map = _replay(mesh, t_pre)[1] if len(t_pre) else None
    pre_ids = np.arange(m_start.n_nodes) if pre_map is None else np.asarray(pre_map.node_ids)
    fin_ids = np.asarray(start_map.node_ids)
    row_of = np.full(int(max(fin_ids.max(), pre_ids.max())) + 1, -1)
    row_of[fin_ids] = np.arange(len(fin_ids))
    rows = row_of[pre_ids]
    known = rows >= 0
    p = m_start.points.copy()
    p[known] = copy_points[rows[known]]
    harmonic = _harmonic_fill(p, m_start.neighbors, ~known)
    spanned = _unfold_locally(SimplexMesh(harmonic, m_start.neighbors, m_start.corner_faces, m_start.face_is_end))
    rebuilt = False
    if handles and (~known).any():
        from .intersect import mesh_self_intersections

        crossed = mesh_self_intersections(spanned).count
        if crossed > mesh_self_intersections(start, copy_points).count:
            # the discs bowed outward, away from the gap between them (armadillo -> torus.off: both rims round the
            # hole's lower wall at one height, the flat discs crossing each other, 32 pairs)
            best = spanned
            domed = _unfold_locally(_membrane_domes(m_start, p, ~known))
            if mesh_self_intersections(domed).count < crossed and fold_count(domed) <= fold_count(spanned):
                best = domed
            if tangled is not None and target is not None:
                other = _untangled_without_handles(
                    m_start, pre_map, pre_ids, t_rest, change_step, handles, start_map, tangled, target
                )
                if other is not None:
                    other = _unfold_locally(other)
                    if (
                        mesh_self_intersections(other).count < crossed
                        and fold_count(other) <= fold_count(spanned)
                        and mesh_self_intersections(other).count <= mesh_self_intersections(best).count
                        and fold_count(other) <= fold_count(best)
                    ):
                        best, rebuilt = other, True
            spanned = best
    try:
        joined, _ = t_rest.apply(spanned, pre_map)
    except TopologyError:
        return membrane, False
    if not np.array_equal(joined.neighbors, start.neighbors):
        return membrane, False
    return dict(membrane, membrane_points=spanned.points.copy(), membrane_joined=_unfold_locally(joined)), rebuilt


#: Height of each membrane's dome over its harmonic disc where flat discs cross (:func:`_membrane_domes`), as a
#: fraction of its rim's mean radius (as a closed end's lid, :data:`~.morph_lids.DOME`). armadillo -> torus.off:
#: 0.05 to 0.5 all part the discs (32 -> 0 crossing pairs, no fold); at 0.5 the fold relaxation after moves the
#: fewest of the copy's nodes off B (89, the flat discs 167), and the plain MorphPath's first leg folds least.
MEMBRANE_DOME = 0.5


def _membrane_domes(mesh: SimplexMesh, points: np.ndarray, unknown: np.ndarray, dome: float = MEMBRANE_DOME):
    """``mesh`` at ``points`` with the ``unknown`` nodes (the membranes') on harmonic discs bowed outward.

    Each connected piece of unknown nodes is a harmonic disc across its rim (one sparse solve) lifted by a
    bump (the discrete Poisson solution, zero on the rim, 1 at its top) of ``dome`` times its rim's mean
    radius along the piece's outward vector area (its faces' vector areas summed, signed by the mesh's
    orientation: outward is away from the gap the two membranes of a tunnel enclose). Two membranes across
    one tunnel whose rims lie close on B's wall span nearly the same flat disc, and the discs' faces cross
    (armadillo -> torus.off: both rims, of radius 0.83 and 0.08 rms off their planes, round the hole's
    lower wall, their centroids 0.023 apart along the axis and 0.26 apart in all, the rims 0.14 apart at
    the median; the membrane facing up the lower): bowed apart, each along its own outward side, they do not.
    """
    from .geometry import harmonic_bump, unknown_walk

    q = _harmonic_fill(np.asarray(points, dtype=np.float64), mesh.neighbors, unknown)
    idx, rows, cols, free, adj = unknown_walk(mesh.neighbors, unknown)
    if not len(idx) or dome <= 0:
        return SimplexMesh(q, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    bump = harmonic_bump(adj)
    n_pieces, piece = connected_components(adj, directed=False)
    off, fv, sizes, face_of, nxt = face_walk(mesh)
    cr = 0.5 * np.cross(q[fv], q[fv[nxt]])
    area = np.stack([np.bincount(face_of, cr[:, j], len(sizes)) for j in range(3)], axis=1)
    centre = np.stack([np.bincount(face_of, q[fv, j], len(sizes)) for j in range(3)], axis=1) / sizes[:, None]
    keep = ~np.asarray(mesh.face_is_end, dtype=bool)
    outward = 1.0 if float(np.einsum("ij,ij->", centre[keep], area[keep])) >= 0 else -1.0
    rim_piece, rim_node = piece[rows[~free]], cols[~free]
    for k in range(n_pieces):  # one loop step a membrane piece (two a tunnel), not a node
        mine = piece == k
        faces = np.unique(np.asarray(mesh.corner_faces, dtype=np.int64)[idx[mine]])
        up = outward * area[faces[keep[faces]]].sum(axis=0)
        rim = q[np.unique(rim_node[rim_piece == k])]
        if not len(rim) or not np.linalg.norm(up) > 0:
            continue
        radius = float(np.linalg.norm(rim - rim.mean(axis=0), axis=1).mean())
        h = bump[mine] / max(float(bump[mine].max()), 1e-300)
        q[idx[mine]] += (dome * radius * h)[:, None] * (up / np.linalg.norm(up))
    return SimplexMesh(q, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)


#: Steps of the copy's refit from the second leg's start where the legs' states were made from the copy without
#: its membranes (:func:`_legs_on_copy`): the fit's last stage's settings (spot -> torus.off: 0 folds, 0 crossings,
#: closer to B than the untangled copy both ways).
REJOIN_STEPS = 100


def _opened(m_start: SimplexMesh, pre_map, t_rest: Transformation, change_step: int, handles):
    """A's copy without its membranes: T from ``change_step`` up to the last handle's T3, the T3s left out.

    The membranes merged into one face each (T1s) and the rims equalised (T2s), every rim's face
    then an end. Returns (open mesh, its node ids) or None where the steps do not replay so.
    """
    steps = sorted(int(h["step"]) - change_step for h in handles)
    if not steps or steps[0] < 0 or steps[-1] >= len(t_rest):
        return None
    joins = set(steps)
    ops = [op for k, op in enumerate(t_rest.operations[: steps[-1] + 1]) if k not in joins]
    try:
        opened, o_map = Transformation(ops).apply(m_start, pre_map)
    except TopologyError:
        return None
    row = np.full(int(o_map.n_face_ids), -1)
    row[np.asarray(o_map.face_ids)] = np.arange(opened.n_faces)
    rims = row[np.asarray([f for h in handles for f in h["faces"]], dtype=np.int64)]
    if (rims < 0).any():
        return None
    ends = np.asarray(opened.face_is_end).copy()
    ends[rims] = True
    return SimplexMesh(opened.points, opened.neighbors, opened.corner_faces, ends), np.asarray(o_map.node_ids)


def _untangled_without_handles(m_start, pre_map, pre_ids, t_rest, change_step, handles, start_map, tangled, target):
    """The membranes' state from A's copy without them (:func:`_opened`) untangled on B from ``tangled``.

    Its nodes at the fitted copy's positions before the copy's untangling (those the copy lacks, a
    harmonic fill), untangled on B (:func:`~.untangle.untangle_copy`) with the rims free; the
    membranes' nodes then a harmonic disc across each rim (:func:`_spanned_untangled`). None where it does
    not replay.
    """
    got = _opened(m_start, pre_map, t_rest, change_step, handles)
    if got is None:
        return None
    opened, o_ids = got
    fin_ids = np.asarray(start_map.node_ids)
    top = int(max(fin_ids.max(), o_ids.max(), pre_ids.max())) + 1
    row_of = np.full(top, -1)
    row_of[fin_ids] = np.arange(len(fin_ids))
    rows = row_of[o_ids]
    p = np.asarray(opened.points, dtype=np.float64).copy()
    p[rows >= 0] = np.asarray(tangled, dtype=np.float64)[rows[rows >= 0]]
    if (rows < 0).any():
        p = _harmonic_fill(p, opened.neighbors, rows < 0)
    loose = SimplexMesh(p, opened.neighbors, opened.corner_faces, opened.face_is_end)
    open_row = np.full(top, -1)
    open_row[o_ids] = np.arange(len(o_ids))
    return _spanned_untangled(m_start, loose, open_row[pre_ids], target)


def _spanned_untangled(m_start: SimplexMesh, loose: SimplexMesh, at: np.ndarray, target) -> SimplexMesh:
    """``m_start``'s structure with the nodes of ``loose`` (row ``at``, -1: a membrane's) untangled on B, discs between.

    ``loose`` is A's copy without its membranes (:func:`_opened`) at the fit's positions; it is untangled on B
    (:func:`~.untangle.untangle_copy`) with its rims free, and each membrane is a harmonic disc across its rim.
    """
    from .untangle import untangle_copy

    free = untangle_copy(loose, target, surface_distances).points
    at = np.asarray(at, dtype=np.int64)
    q = np.asarray(m_start.points, dtype=np.float64).copy()
    q[at >= 0] = free[at[at >= 0]]
    q = _harmonic_fill(q, m_start.neighbors, at < 0)
    return SimplexMesh(q, m_start.neighbors, m_start.corner_faces, m_start.face_is_end)


#: A face of the copy is too large for B where its centroid lies farther than this from B (a fraction of B's
#: diagonal) while its nodes are on B; FACE_ROUNDS rounds of T5 on such faces, each of at most FACE_FRACTION of
#: the nodes and followed by a short refit (eight.hole -> eight.off: p95 from the copy to B 2.8 % -> 0.5 %).
FACE_TOL = 0.005
FACE_ROUNDS = 3
FACE_FRACTION = 0.05


def _refine_far_faces(fitted: SimplexMesh, id_map, target, callback):
    """T5 on the copy's faces whose centroid is off B, the farthest first, then a refit; in T's editor ids.

    Returns
    -------
    (fitted, transformation, stages)
    """
    diag = float(np.linalg.norm(np.ptp(target.vertices, axis=0)))
    ops = Transformation()
    report = []
    cur = fitted
    for _round in range(FACE_ROUNDS):
        cen, _, _ = _face_geometry(cur)
        _, d = target.closest(cen)
        far = np.flatnonzero((d > FACE_TOL * diag) & ~np.asarray(cur.face_is_end))
        if not len(far):
            break
        far = far[np.argsort(-d[far])][: max(1, int(FACE_FRACTION * cur.n_nodes))]
        ed = MeshEditor.from_id_map(cur, id_map)
        face_ids = np.asarray(id_map.face_ids)
        mark = len(ed.log)
        for f in face_ids[far]:  # a few dozen faces
            if ed.is_face(int(f)):
                try:
                    ed.refine_face(int(f))
                except TopologyError:
                    continue
        if len(ed.log) == mark:
            break
        ops = ops + ed.transformation()
        cur, id_map = ed.to_mesh()
        res = fit(target, [replace(_refit_stages()[-1], steps=100)], mesh=cur, callback=callback)
        cur = res.mesh
        report += res.stages
    return cur, ops, report


def _covers_more(mesh: SimplexMesh, than: SimplexMesh, target) -> bool:
    """Whether ``mesh`` piles more over B than ``than``: its signed cover (:func:`~.untangle.target_cover`) above both
    ``than``'s and 1 by :data:`COVER_SLACK` (a rise towards 1, of a copy that misses part of B, is no pile)."""
    from .untangle import target_cover

    return target_cover(mesh, target)[0] > max(target_cover(than, target)[0], 1.0) + COVER_SLACK


def _crosses_more(mesh: SimplexMesh, than: SimplexMesh) -> bool:
    """Whether ``mesh`` has more crossing triangle pairs than ``than`` (:func:`~.intersect.mesh_self_intersections`)."""
    from .intersect import mesh_self_intersections

    bound = mesh_self_intersections(than).count
    # stops past it, its candidates listed lazily (a crumpled copy has millions: kitten -> bob's refit, 85 s eager)
    return mesh_self_intersections(mesh, limit=bound, lazy=True).count > bound


def _shortfall(fitted: SimplexMesh, vb, tb) -> float:
    """How far the copy is from the issue's accuracy: the largest of mean / MEAN_TOL and p95 / P95_TOL, both ways."""
    va, ta = to_triangles(fitted)
    acc = surface_distances(va, ta, vb, tb, samples=5000)
    return max(
        acc["mean_to_target"] / MEAN_TOL,
        acc["mean_from_target"] / MEAN_TOL,
        acc["p95_to_target"] / P95_TOL,
        acc["p95_from_target"] / P95_TOL,
    )


def plan_morph(
    mesh: SimplexMesh, target_vertices, target_triangles, *, nodes: int | None = None, callback=None
) -> MorphPlan:
    """Compute T(A -> B) for a morph of ``mesh`` (A) into a triangle surface B of another structure.

    See :func:`_plan_morph` for the steps. A :class:`~.errors.TopologyError` raised inside one
    of them (a T1-T4 refused deep in the editor, a tunnel not found) comes out as a
    :class:`~.errors.PlanError` (a TopologyError too) whose message names the pair (both
    node or triangle counts, genus and ends) and the step, then the cause.

    Raises
    ------
    PlanError
        No T found (several components, a tunnel of B no membrane spans, a handle
        of A that cannot be cut, a T3 refused ...): ``pair`` and ``step`` say where.
    MeshInputError
        B is not a valid closed triangle mesh (non-manifold, degenerate ...).
    """
    t0 = time.perf_counter()
    where = {"step": "reading the target", "pair": f"the mesh ({mesh.n_nodes:,} nodes) -> the target"}
    g_a = mesh.counts.genus
    g_b = from_triangles(target_vertices, target_triangles).counts.genus  # bad targets are refused here
    variants = _tried_starts(g_a, g_b)
    best, tried, first_error = None, [], None
    for variant in variants:
        if (variant["start"] == "sphere" or variant.get("radial")) and best is not None and not _wants_round(best):
            continue  # A's evened sphere, or a start laid round B, only where the copy wraps, turns over or misses B
        try:
            plan = _plan_morph(
                mesh, target_vertices, target_triangles, nodes=nodes, callback=callback, where=where, **variant
            )
        except _SameStart:
            continue  # a radial twin where the start is no sphere, or its evened placement already encloses B
        except (TopologyError, DivergenceError) as exc:  # another start may still find a T
            if first_error is None:
                first_error = (exc, dict(where))
            continue
        tried.append((variant, plan))
        if best is None or _better(plan, best):
            best = plan
        if _badness(best)[:4] == (0, 0, 0, 0):
            break  # within the accuracy, no fold, no self-intersection: no other start is tried
    if best is None:
        exc, at = first_error
        if not isinstance(exc, TopologyError) or isinstance(exc, PlanError):
            raise exc
        raise PlanError(
            f"no T(A -> B) for {at['pair']}, at {at['step']}: {exc}", pair=at["pair"], step=at["step"]
        ) from exc
    notes = list(best.warnings)
    if len(tried) > 1 or first_error is not None:
        kept = next(v for v, p in tried if p is best)
        notes.append(
            "starts tried: "
            + "; ".join(f"{_variant_name(v)} {_badness_text(p)}" for v, p in tried)
            + (f"; one failed: {first_error[0]}" if first_error is not None else "")
            + f"; kept {_variant_name(kept)}"
        )
    return replace(best, seconds=time.perf_counter() - t0, warnings=tuple(notes))


#: The starts :func:`plan_morph` tries in turn, while the copy is not clean (:func:`_badness`): the relaxed
#: blob (A's structure, none of its detail), A's own shape on B's principal frame (where A keeps a handle: its
#: handles then start where A has them, which a blob of a positive genus loses: eight.hole -> eight's blob copy
#: wrapped the eight 2.6 times over), every handle of A cut first (through genus 0, B's tunnels joined by T3), and
#: a genus-0 copy started from its evened spherical embedding (:func:`_sphere_start`: A's limbs, which the blob
#: keeps and the probe drags onto the nearest part of B, laid out round B once).
_VARIANTS = (
    dict(start="blob", cut_all=False),
    dict(start="own", cut_all=False),
    dict(start="blob", cut_all=True),
    dict(start="sphere", cut_all=False),
)


class _SameStart(Exception):
    """A radial twin of a start (:func:`_variants_for`) that would repeat it: no sphere, or one already round B."""


def _variant_name(v) -> str:
    name = {"blob": "blob", "own": "A's own shape", "sphere": "A's evened sphere"}[v["start"]]
    return name + (", all of A's handles cut" if v["cut_all"] else "") + (", laid round B" if v.get("radial") else "")


def _variants_for(g_a: int, g_b: int) -> list:
    """The starts :func:`plan_morph` tries for genera ``g_a -> g_b``, in order.

    Between two different positive genera every handle of A cut comes first (the copy goes through genus 0,
    B's tunnels joined as from a sphere): a blob or A's own shape keeping some of A's handles wrapped B more
    than once from every start (eight -> torus.off 8,160 crossing pairs, torus.off -> eight 7,340).
    """
    variants = [v for v in _VARIANTS if _variant_applies(v, g_a, g_b)]
    if 0 < g_a != g_b > 0:
        variants.sort(key=lambda v: not v["cut_all"])
    return variants


def _tried_starts(g_a: int, g_b: int) -> list:
    """:func:`_variants_for`'s starts, each that may be a sphere followed by its twin laid round B (``radial``).

    A start that is a sphere (A cut to genus 0, or A's evened sphere) whose RMS-evened placement leaves more than
    :data:`INSIDE_OK` of its nodes inside B (measured in :func:`_plan_morph`; else the twin is skipped) is tried
    again, where the copy kept so far wraps B or is turned over on it (:func:`_badness`'s first term, as for A's
    evened sphere), with every node laid round B (radially on the enclosing ellipsoid, :func:`_onto_ellipsoid`),
    and :func:`_better` keeps the cleaner copy. A start through B is pulled onto it from
    both sides and may turn over (kitten -> bob's cut sphere: 57 % of its nodes inside bob, the copy's cover
    -0.09 / 2.71; laid round bob 0.99, clean), but not always (torus.off -> fertility's radial copy was the worse,
    and its evened copy, 219 folded nodes and 2,478 crossing pairs but covering B once, 0.81 / 0.97, is no wrap,
    and torus.off -> eight's evened cut start, 51 % inside, gives a clean copy whose legs open as an iris; from the
    radial one the opening was refused). The twin comes after its start, so a pair whose copy is clean is unchanged.
    """
    variants = _variants_for(g_a, g_b)
    return [w for v in variants for w in (v, dict(v, radial=True)) if v["start"] != "own" or w is v]


def _variant_applies(variant, g_a: int, g_b: int) -> bool:
    """Whether a start differs from the first one for genera ``g_a -> g_b``.

    A's own shape only where A keeps a handle uncut (``0 < g_a <= g_b``: a blob of a positive genus loses
    where its handles are; a cut A starts from a sphere either way); all of A's handles cut only where
    both genera are positive (else the first start cuts as many); A's evened sphere where the copy is of
    genus 0 before B's tunnels are joined (A of genus 0, or all its handles cut for a genus-0 B).
    """
    if variant["cut_all"]:
        return g_a > 0 and g_b > 0
    if variant["start"] == "own":
        return 0 < g_a <= g_b
    if variant["start"] == "sphere":
        return g_a == 0 or g_b == 0  # the copy is of genus 0 before B's tunnels are joined
    return True


def _badness(plan) -> tuple:
    """How far a plan's copy is from clean, to compare starts: wrapping B, crossings B lacks, the accuracy, folds.

    ``(wraps, crosses, above the accuracy, folded, shortfall)``: the first four 0 or 1, the shortfall the largest
    of mean / :data:`MEAN_TOL` and p95 / :data:`P95_TOL` both ways. Tuples compare in that order. ``wraps``: the
    copy's signed cover of B (:attr:`MorphPlan.cover`) above :data:`WRAP_COVER`, or below :data:`TURNED_COVER` of its
    unsigned cover (turned over on B). Such a copy lies on B within the
    accuracy (spot -> bob's blob copy: 0.25 / 1.1 % and 0.03 / 0.08 %) but covers it 2.4 times, its sheets
    crossing (16,220 pairs), which no repair of positions undoes; a copy covering B once that crosses itself
    (the same pair from A's evened sphere: 6,660 pairs) is the better start.
    """
    acc = plan.accuracy
    short = max(
        acc["mean_to_target"] / MEAN_TOL,
        acc["mean_from_target"] / MEAN_TOL,
        acc["p95_to_target"] / P95_TOL,
        acc["p95_from_target"] / P95_TOL,
    )
    x = plan.intersections
    crosses = int(x.get("copy", 0) > x.get("target", 0))
    wraps = int(bool(plan.cover) and (plan.cover[0] > WRAP_COVER or plan.cover[0] < TURNED_COVER * plan.cover[1]))
    return (
        wraps,
        crosses,
        int(short > 1.0),
        int(plan.folds > 0),
        float(short) + plan.folds / max(1, plan.start.n_nodes),
    )


def _wants_round(plan) -> bool:
    """Whether A's evened sphere or a start laid round B (the radial twin) is tried after the copy kept so far.

    Where that copy wraps B or is turned over on it (:func:`_badness`'s first term), or leaves part of B bare: B's
    distance to the copy past :data:`MEAN_TOL` / :data:`P95_TOL`. A start partly inside B is pulled onto B from
    both sides: parts of the copy turn over, or parts of B are left bare. eight -> kitten's cut start (A's two
    handles cut, the sphere evened by its axes' RMS) left 23 % of kitten's vertices more than 2 % of the diagonal
    from the copy (cover 0.72, 0.92 / 5.81 % from B, 402 folded nodes): no wrap, so its twin laid round kitten was
    never tried, and that twin gives a clean copy (cover 0.99, 0 folds, 0 crossings, 0.021 / 0.075 % and 0.036 /
    0.104 %). A copy that only lies off B (the copy's distance to B past the targets, B itself covered:
    sphere -> fertility's tangled blob copy, 2.95 % p95 to B, 0.28 % from B; face -> lion's lids) is no start's
    fault: A's evened sphere tried there gave no better copy for a whole plan more (2,567 s against 755 s).
    """
    acc = plan.accuracy
    bare = acc["mean_from_target"] > MEAN_TOL or acc["p95_from_target"] > P95_TOL
    return bool(_badness(plan)[0] or bare)


def _better(plan, than) -> bool:
    """Whether ``plan``'s copy replaces ``than``'s: cleaner by :func:`_badness`, and crossing itself no more often.

    A copy that crosses itself is no valid surface whatever its accuracy: between two such copies the first
    start's is kept (torus.off -> eight: A's own shape reached the accuracy but wrapped the eight twice, 12,942
    crossing pairs against the blob's 7,967, and its morph turned inside out).
    """
    a, b = _badness(plan), _badness(than)
    if a[:4] == b[:4]:
        return a[4] < b[4] and not a[1]
    if a[0] < b[0]:
        return True  # a single cover replaces a copy wrapping B, however much each crosses itself
    return a[:4] < b[:4] and plan.intersections.get("copy", 0) <= than.intersections.get("copy", 0)


def _badness_text(plan) -> str:
    a = plan.accuracy
    return (
        f"({100 * a['mean_to_target']:.2f} / {100 * a['p95_to_target']:.2f} %, {100 * a['mean_from_target']:.2f} / "
        f"{100 * a['p95_from_target']:.2f} %, {plan.folds} folded nodes, {plan.intersections.get('copy', 0)} crossings"
        + (f", covers the target {plan.cover[0]:.2f} times" if plan.cover else "")
        + (f", {100 * plan.start_inside:.0f} % of its start inside it)" if plan.start_inside is not None else ")")
    )


def _accuracy_notes(accuracy: dict, copy: str, extra: str = "") -> list:
    """The warnings for a copy whose :func:`surface_distances` are above :data:`MEAN_TOL` / :data:`P95_TOL`."""
    notes = []
    for way in ("to_target", "from_target"):
        mean, p95 = accuracy[f"mean_{way}"], accuracy[f"p95_{way}"]
        if mean > MEAN_TOL or p95 > P95_TOL:
            notes.append(
                f"{copy} {'lies' if way == 'to_target' else 'misses the target'} {100 * mean:.2f} % "
                f"(p95 {100 * p95:.2f} %) of the target's diagonal {way.replace('_', ' ')}: above "
                f"{100 * MEAN_TOL:.1f} % / {100 * P95_TOL:.0f} %" + extra
            )
    return notes


def _ends_parts():
    """The planner's pieces :func:`.morph_ends.plan_open_target` uses, passed in (it cannot import this module)."""
    from types import SimpleNamespace

    return SimpleNamespace(
        face_geometry=_face_geometry,
        harmonic_fill=_harmonic_fill,
        refit_stages=_refit_stages,
        replay=_replay,
        replayed_on=_replayed_on,
        unfold_locally=_unfold_locally,
        surface_distances=surface_distances,
        accuracy_notes=_accuracy_notes,
    )


def _plan_morph(
    mesh: SimplexMesh,
    target_vertices,
    target_triangles,
    *,
    nodes: int | None = None,
    callback=None,
    where=None,
    start: str = "blob",
    cut_all: bool = CUT_ALL,
    radial: bool = False,
) -> MorphPlan:
    """Compute T(A -> B) for a morph of ``mesh`` (A) into a triangle surface B of another structure.

    T is, in order: A's ends closed (where B has none), A's extra handles cut (T4 along the
    shortest non-separating cycles), the fit's T5s, and B's extra tunnels joined (T3).

    Parameters
    ----------
    mesh : SimplexMesh
        A: one component, any genus, with or without ends (closed where B has none).
    target_vertices, target_triangles : array-like
        B's triangles (closed and manifold).
    nodes : int, optional
        Nodes of the fitted copy (T5 adds them where B's shape asks). Default: A's node
        count, raised towards B's triangle count (at most 4 times A's).
    callback : callable, optional
        Passed to :func:`~.fitting.fit` (progress; True stops).

    Returns
    -------
    MorphPlan

    Raises
    ------
    TopologyError
        Several components, B with tunnels the fitted
        copy does not span as facing membranes (no T3 found), or a handle of A that cannot be
        cut.
    MeshInputError
        B is not a valid closed triangle mesh (non-manifold, degenerate ...).
    """
    t0 = time.perf_counter()
    where = {} if where is None else where
    vb = np.asarray(target_vertices, dtype=np.float64)
    tb = np.asarray(target_triangles, dtype=np.int64)
    b_mesh = from_triangles(vb, tb)  # validates B: non-manifold, degenerate and bad indices are refused here
    ca, cb = mesh.counts, b_mesh.counts
    where["pair"] = (
        f"the mesh ({mesh.n_nodes:,} nodes, genus {ca.genus}, {ca.n_ends} ends) -> the target "
        f"({len(tb):,} triangles, genus {cb.genus}, {cb.n_ends} ends)"
    )
    where["step"] = "checking the pair"
    where["b_genus"] = cb.genus
    if ca.n_components != 1 or cb.n_components != 1:
        raise TopologyError(
            f"a morph across structures takes one piece each: the mesh has {ca.n_components} "
            f"components, the target {cb.n_components}"
        )
    if cb.n_ends:  # B's holes capped, the closed plan, the lids opened as ends (core.morph_ends)
        from .morph_ends import plan_open_target

        def closed(v, t):
            return _plan_morph(
                mesh, v, t, nodes=nodes, callback=callback, where=where, start=start, cut_all=cut_all, radial=radial
            )

        return plan_open_target(mesh, vb, tb, closed, parts=_ends_parts(), callback=callback, where=where)
    # ---- T before the fit, on A itself: ends closed, extra handles cut (both seen at frame 0)
    ed = MeshEditor(mesh)
    where["step"] = f"closing the mesh's {ca.n_ends} end(s) (T2)"
    events = _close_ends(ed, mesh) if ca.n_ends else []
    removed = []
    # with CUT_ALL, a genus changed from a genus above 0 goes through 0: every handle of A cut, B's joined
    n_cuts = ca.genus if (ca.genus and cb.genus and cut_all) else max(0, ca.genus - cb.genus)
    if n_cuts:
        where["step"] = f"cutting {n_cuts} of the mesh's handles (T4 along the shortest non-separating cycles)"
        cut_events, removed = _cut_handles(ed, mesh, n_cuts)
        events += cut_events
    pre = ed.transformation()
    cur, id_map = ed.to_mesh() if len(pre) else (mesh.copy(), None)
    n = int(nodes) if nodes is not None else int(min(4 * mesh.n_nodes, max(mesh.n_nodes, 2 * len(tb) // 3)))
    if n < mesh.n_nodes:
        raise ParameterError(f"nodes must be at least the mesh's {mesh.n_nodes}; got {n}")
    n = max(n, cur.n_nodes)
    target = MeshTarget(vb, tb)
    where["step"] = "the copy's starting blob"
    blob, sphere_points = None, None
    if start == "sphere" and cur.counts.genus == 0:
        # one sheet round B, A's limbs laid out on the sphere (_sphere_start)
        sphere_points = _even_on_sphere(cur, _spherical_embedding(cur), patience=SPHERE_PATIENCE)
    elif start == "own" and not n_cuts:
        blob = _onto_ellipsoid(cur.points, vb)  # A's own shape (its handles where A has them) on B's frame
    elif len(pre) and cur.counts.genus == 0:
        # A cut open or closed: a bent tube or a lidded shell, no blob; the copy starts from a sphere
        sphere_points = _spherical_embedding(cur)
        if n_cuts and cut_all and EVEN_CUT_START:
            sphere_points = _even_on_sphere(cur, sphere_points)  # a cut handle's tube crowds its ends conformally
        if fold_count(cur, sphere_points) != 0:
            sphere_points = None
    start_inside = None
    if sphere_points is not None:
        blob = _onto_ellipsoid(sphere_points, vb)
        start_inside = inside_share(blob, target)
        if radial:
            if start_inside <= INSIDE_OK:
                raise _SameStart("the evened spherical start already encloses the target")
            blob = _onto_ellipsoid(sphere_points, vb, radial=True)  # every node round B (kitten -> bob: 57 % -> 0)
            start_inside = inside_share(blob, target)
    elif radial:
        raise _SameStart("no spherical start here")
    if blob is None:
        try:
            blob = _enclosing_blob(cur, vb)
        except DivergenceError:
            if cur.counts.genus:
                raise
            blob = _onto_ellipsoid(_spherical_embedding(cur), vb)
    if start_inside is None:
        start_inside = inside_share(blob, target)
    copy = SimplexMesh(blob, cur.neighbors, cur.corner_faces, cur.face_is_end)
    plan_stages = _stages(cur.n_nodes, n)
    missing = int(cb.genus - cur.counts.genus)
    # B's cycles (a homology basis on its dual mesh): a membrane pair is a tunnel where its gap's curve links one
    loops = [b_mesh.points[c] for c in homology_basis(b_mesh)] if missing else None
    args = (mesh, pre, copy, id_map, target, missing, plan_stages, callback, loops)
    where["step"] = "fitting the copy (T5)" + (
        f" and joining {missing} tunnel(s) of the target (T1, T2, T3)" * bool(missing)
    )
    res = _fit_with_handles(*args, until_unfolded=bool(n_cuts and cut_all))
    tried = ""
    if res["probed"]:
        # where the copy misses B with the handles joined at the probe, the old way (after the fit) is tried too
        # and the better copy kept (armadillo -> torus.off: 2.0 % / p95 11 % at the probe, 0.32 % / 1.4 % after)
        first = _shortfall(res["fitted"], vb, tb)
        if first > 1.0:
            try:
                alt = _fit_with_handles(*args, probe=False)
            except (TopologyError, DivergenceError):  # no tunnel found that way, or its fit diverged (spot -> bob)
                alt = None
            if alt is not None and _shortfall(alt["fitted"], vb, tb) < first:
                res = alt
                tried = "the handles joined at the probe gave a worse copy; they were joined after the fit"
    fitted, id_map, transformation = res["fitted"], res["id_map"], res["transformation"]
    start, start_map, handles = res["start"], res["start_map"], res["handles"]
    membrane, change_step, stages = res["membrane"], res["change_step"], res["stages"]
    # faces whose centroid is off B though their nodes are on it (too large for B's curvature): T5 and a refit
    where["step"] = "refining the copy's faces off the target (T5)"
    refined, t_faces, more = _refine_far_faces(fitted, start_map, target, callback)
    if len(t_faces) and _shortfall(refined, vb, tb) > _shortfall(fitted, vb, tb):
        t_faces = Transformation()  # the refit lost more than the T5s gained (torus.off -> eight: B to copy p95 5 %)
    if len(t_faces) and n_cuts and cut_all and _crosses_more(refined, fitted):
        t_faces = Transformation()  # the refit crossed the copy (A's handles all cut: torus.off -> eight)
    if len(t_faces) and _covers_more(refined, fitted, target):
        t_faces = Transformation()  # the refit spread a pile over B (spot -> bob's blob copy: cover 1.83 -> 2.42)
    if len(t_faces):
        fitted = refined
        stages += more
        if membrane.get("membrane_joined") is not None:
            membrane["membrane_joined"] = _unfold_locally(t_faces.apply(membrane["membrane_joined"], start_map)[0])
        transformation = transformation + t_faces
        start, start_map = _replay(mesh, transformation)
        if not np.array_equal(start.neighbors, fitted.neighbors):
            raise TopologyError("the transformation with its last T5s did not give the fitted copy's structure")
    where["step"] = "replaying T on the mesh"
    transformation = _replayed_on(mesh, transformation)
    start = _placed(mesh, start, start_map)  # T's new nodes laid out on A without folds
    for h in handles:
        events.append(
            dict(
                kind="handle added",
                step=h["step"],
                sides=[],
                on_start=[list(c) for c in h["on_start"]],
                on_target=[list(c) for c in h["on_target"]],
                size=h["gap"],
                when="between the legs",
            )
        )
    start.validate()
    # folded nodes of the copy moved onto harmonic patches put back onto B (torus.off -> a sphere's 85 folded
    # nodes, crowded where the cut's faces were, and the kitten's 6 go with no accuracy lost)
    fitted = _unfold_locally(fitted, target=target)
    from .untangle import target_cover, untangle_copy

    tangled = fitted.points
    fitted = untangle_copy(fitted, target, surface_distances)  # folds and crossings relaxed out on B (issue 12)
    cover = target_cover(fitted, target)
    genus = int(fitted.counts.genus)
    if genus != cb.genus:
        raise TopologyError(f"the copy came out with genus {genus}, the target has {cb.genus}")
    if membrane.get("membrane_start") is not None and change_step >= 0:
        where["step"] = "the legs' states on the fitted copy"
        membrane, rebuilt = _legs_on_copy(
            mesh, transformation, change_step, membrane, start, start_map, fitted.points, handles, tangled, target
        )
        if rebuilt:
            # the copy refitted from the second leg's new start (the handles' rims where the membranes' are), so
            # that leg opens the tube where it is instead of swinging it round to the untangled copy's wound rims
            # (spot -> torus.off: 8 folded nodes / 84 crossing pairs on that leg so), kept where no worse
            where["step"] = "refitting the copy from the legs' states"
            res = fit(
                target,
                [replace(_refit_stages()[-1], steps=REJOIN_STEPS)],
                mesh=membrane["membrane_joined"],
                callback=callback,
            )
            cand = res.mesh
            if (
                fold_count(cand) <= fold_count(fitted)
                and not _crosses_more(cand, fitted)
                and _shortfall(cand, vb, tb) <= _shortfall(fitted, vb, tb)
            ):
                fitted = cand
                stages += res.stages
                cover = target_cover(fitted, target)
    # where each change is on the copy (B's shape): the centroid of its nodes that survive in the start
    node_row = np.full(int(start_map.n_node_ids), -1)
    node_row[np.asarray(start_map.node_ids)] = np.arange(start.n_nodes)
    for ev in events:
        if "on_target" not in ev:
            rows = [node_row[np.asarray(side, dtype=np.int64)] for side in ev["sides"]]
            ev["on_target"] = [fitted.points[r[r >= 0]].mean(axis=0).tolist() for r in rows]
    va, ta = to_triangles(fitted)
    accuracy = surface_distances(va, ta, vb, tb)
    folds = int(fold_count(fitted))
    notes = _accuracy_notes(
        accuracy, "the copy", f" (with {len(handles)} handle(s): one may be misplaced)" if handles else ""
    )
    if tried:
        notes.append(tried)
    if folds:
        notes.append(
            f"the fitted copy has {folds} folded nodes of {fitted.n_nodes}: the morph's last frames fold there"
        )
    from .intersect import mesh_self_intersections, triangle_self_intersections

    crossings = {
        "mesh": mesh_self_intersections(mesh).count,
        "target": triangle_self_intersections(vb, tb).count,
        "start": mesh_self_intersections(start).count,
        "copy": mesh_self_intersections(start, fitted.points).count,
    }
    if membrane.get("membrane_start") is not None:
        crossings["membrane_points"] = mesh_self_intersections(
            membrane["membrane_start"], membrane["membrane_points"]
        ).count
        crossings["membrane_joined"] = mesh_self_intersections(membrane["membrane_joined"]).count
    if crossings["copy"] and not crossings["target"]:
        notes.append(f"the fitted copy crosses itself ({crossings['copy']} triangle pairs) where the target does not")
    if cover[0] > WRAP_COVER:
        notes.append(
            f"the fitted copy covers the target {cover[0]:.2f} times (its faces' area along the target's normal over "
            "the target's area): it wraps the target more than once, so the morph's last frames fold and cross"
        )
    return MorphPlan(
        start=start,
        target_points=fitted.points.copy(),
        transformation=transformation,
        accuracy=accuracy,
        genus=genus,
        ends=int(fitted.counts.n_ends),
        seconds=time.perf_counter() - t0,
        stages=stages,
        handles=handles,
        folds=folds,
        change_step=change_step,
        warnings=tuple(notes),
        events=tuple(events),
        start_id_map=start_map,
        removed=removed,
        intersections=crossings,
        cover=cover,
        start_inside=float(start_inside),
        **membrane,
    )


#: Farthest a harmonic patch over the copy's folded nodes may move a node, in mean edge lengths.
UNFOLD_MOVE = 4.0
#: Steps of the probe: the first fit stage without attraction, from the blob, to where the copy spans B's
#: tunnels as membranes and is still fold-free (torus.off, eight.off: 0 folded nodes at 200 steps);
#: where it finds fewer tunnels than missing, further probes every PROBE_MORE steps to the stage's end.
PROBE_STEPS = 200
PROBE_MORE = 100
#: A copy with every handle of A cut probes up to PROBE_PATIENCE times the first stage's steps while its state has
#: more than PROBE_FOLDS_OK of its nodes folded (:func:`_early_handles`).
PROBE_PATIENCE = 3
PROBE_FOLDS_OK = 0.005


def _unfold_locally(mesh: SimplexMesh, rings=(1, 2, 4, 8, 12), rounds: int = 4, target=None) -> SimplexMesh:
    """The folded nodes and rings round them moved to the mean of their neighbours, in a few rounds.

    Each round is one sparse solve per neighbourhood tried (a harmonic patch spanning the
    unfolded nodes around it, Tutte's embedding where the patch is a disk): the smallest of
    ``rings`` that leaves no folded node, or the one with the fewest. Rounds go on while the
    count falls. For the first frame of the second leg (the handles just joined between the
    rims, whose tubes' faces are stretched across the gap). Measured on sphere -> kitten's
    (5,000 nodes): 130 folded nodes with 3 rings in one round, 33 so. With a ``target`` (the
    copy), the patch is put back onto B by closest points before its folds are counted, so
    the copy keeps its accuracy (left off B, the patches over spot -> bob's 153 folded nodes
    took the copy to 6 % p95). Where B is convex that projection spreads the patch and
    unfolds it (sphere20k -> torus.off's outer equator: 340 folded nodes, crumpled as the
    flat enclosing ellipsoid's rim shrank onto it); where B is concave it may fold it again.
    A patch that moves a node more than :data:`UNFOLD_MOVE` mean edges is not taken: over a
    badly fitted copy (eight -> torus.off) the patches grow over most of it, and their closest
    points on B would collapse it (40 % of the diagonal from B to the copy).
    """

    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    p0 = np.asarray(mesh.points, dtype=np.float64)
    edge = mean_edge_length(p0, nb)
    count = int(fold_count(mesh, p0))
    for _round in range(rounds):
        if count == 0:
            break
        folded = _folded_nodes(mesh, p0)
        best = (count, p0)
        region = folded.copy()
        grown = 0
        for r in rings:
            for _ in range(r - grown):
                region = region | region[nb].any(axis=1)
            grown = r
            idx = np.flatnonzero(region)
            if not len(idx):
                break  # folds only fold_count sees (a face of no area): no folded corner to grow a patch from
            p = _harmonic_fill(p0, nb, region)
            if target is not None:
                p[idx] = target.closest(p[idx])[0]  # the patch back onto B, by closest points
                if float(np.linalg.norm(p[idx] - p0[idx], axis=1).max()) > UNFOLD_MOVE * edge:
                    break  # a patch that far from the copy redraws it (and larger ones further still)
            k = int(fold_count(mesh, p))
            if k < best[0]:
                best = (k, p)
            if k == 0:
                break
        if best[0] >= count:
            break
        count, p0 = best
    return SimplexMesh(p0, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)


def _folded_nodes(mesh: SimplexMesh, p: np.ndarray) -> np.ndarray:
    """(n,) bool: the nodes :func:`~.fitting.fold_count` counts (corners of fan triangles against their face)."""
    off, fv, sizes, fo, nxt = face_walk(mesh)
    cen, nrm, _ = _face_geometry(mesh, p)
    tri = np.cross(p[fv] - cen[fo], p[fv[nxt]] - cen[fo])
    bad = (np.einsum("ij,ij->i", tri, nrm[fo]) < 0) & ~np.asarray(mesh.face_is_end)[fo]
    out = np.zeros(len(p), dtype=bool)
    out[fv[bad]] = True
    out[fv[nxt][bad]] = True
    return out


def _early_handles(
    mesh, pre, copy, id_map, target, missing: int, stage0: FitStage, callback, loops=None, until_unfolded=False
):
    """T3 handles placed early, at the probe, where the membranes span B's tunnels and nothing has folded yet.

    The probe fits the blob for :data:`PROBE_STEPS` steps without attraction. Each pair of
    facing membranes (:func:`find_tunnel_faces`) is first merged into one face per side by
    T1s (:meth:`~.topology.MeshEditor.merge_faces`: the membrane's nodes are removed, the
    face's ring is the membrane's rim, near the tunnel's wall), then the two rims are joined
    (T2s to equal sizes, then T3). Later in the fit the membranes would be pulled onto the
    tunnel's wall, and their surface, with nowhere to go, would fold there: a pleat of faces
    turned against B's normal along the tunnel's inner equator (sphere -> torus.off: 149
    folded nodes with the handle joined after the fit; none so). Where a merge or a join is
    refused the pair is joined without the merge; where the probe finds fewer pairs than
    missing handles, None (the handles are then joined after the fit).

    Returns
    -------
    (joined, id_map, transformation, handles, probe_points, stages, probe_steps) or None
        Fewer handles than missing where no probe found them all (the rest are joined after
        the fit); None where no probe found any.

    With ``until_unfolded`` (a copy of A with every handle cut, from :func:`_even_on_sphere`), the
    probe goes on past the stage's steps, up to :data:`PROBE_PATIENCE` times them, while its state
    has folded nodes, and the state with every tunnel and the fewest folded nodes is taken: the
    cut torus.off's copy on the eight had 484 folded nodes and 11,299 crossing triangle pairs at
    200 steps (both tunnels found), 19 and none at 800. Handles joined on a crossed probe kept
    its crossings to the end of the fit (12,606 crossing pairs on the copy).
    """
    state, best, probe_stages, done = copy, None, [], 0
    limit = stage0.steps * (PROBE_PATIENCE if until_unfolded else 1)
    while done < limit:  # probes at 200, 300, 400 steps: the first that finds every tunnel, or the most found
        steps = PROBE_STEPS if done == 0 else min(PROBE_MORE, limit - done)
        probe = fit(target, [replace(stage0, steps=steps, attraction=0.0)], mesh=state, callback=callback)
        state, done = probe.mesh, done + steps
        probe_stages += probe.stages
        pairs = find_tunnel_faces(state, target, max_pairs=missing, loops=loops)
        folds = int(fold_count(state)) if until_unfolded else 0
        key = (len(pairs), -folds)
        if pairs and (best is None or key > best[3]):
            best = (state, pairs, done, key)
        if len(pairs) >= missing and (not until_unfolded or folds <= PROBE_FOLDS_OK * state.n_nodes):
            break
    if best is None:
        return None
    state, pairs, done, _key = best
    ed = MeshEditor(state) if id_map is None else MeshEditor.from_id_map(state, id_map)
    face_ids = np.arange(state.n_faces) if id_map is None else np.asarray(id_map.face_ids)
    cen_a, _, _ = _face_geometry(_replay(mesh, pre)[0])
    handles = []
    for pair in pairs:  # one per missing handle
        f0, f1 = (int(face_ids[f]) for f in pair["faces"])
        p0, p1 = (face_ids[np.asarray(f)] for f in pair["patch_faces"])
        mark = (ed._n, ed._nf, len(ed.log))
        try:
            ed.merge_faces(p0, seed=f0)
            ed.merge_faces(p1, seed=f1)
            ed.join_faces_equalized(f0, f1)
            merged = True
        except TopologyError:
            ed._roll_back(ed.log[mark[2] :], mark)
            try:
                ed.join_faces_equalized(f0, f1)
            except TopologyError:
                ed._roll_back(ed.log[mark[2] :], mark)
                return None
            merged = False
        handles.append(
            dict(
                t3_index=len(ed.log) - 1,
                faces=(f0, f1),
                on_target=pair["centroids"].tolist(),
                on_start=cen_a[list(pair["faces"])].tolist(),
                depth=pair["depth"],
                gap=pair["gap"],
                operations=len(ed.log) - mark[2],
                membrane_faces=(len(p0), len(p1)) if merged else (0, 0),
            )
        )
    joined, j_map = ed.to_mesh()
    return joined, j_map, ed.transformation(), handles, state.points.copy(), probe_stages, done


def _add_handles(mesh, t_fit, start, fitted, id_map, target, missing: int, callback, loops=None):
    """T3 handles across B's tunnels on the fitted copy, in T's editor ids, and the refits that open them.

    One round per missing handle at most: find the membrane pairs, join as many as are
    missing (each pair spans another tunnel), refit keeping the structure, count again.
    """
    ops = Transformation()
    handles = []
    report = []
    found_last = 0
    for _round in range(missing):
        pairs = find_tunnel_faces(fitted, target, max_pairs=missing - len(handles), loops=loops)
        found_last = len(pairs)
        if not pairs:
            break
        ed = MeshEditor(fitted) if id_map is None else MeshEditor.from_id_map(fitted, id_map)
        face_ids = np.arange(fitted.n_faces) if id_map is None else np.asarray(id_map.face_ids)
        # the faces' centroids on A itself (T replayed on A has the copy's structure): where the handle is on A
        cen_a, _, _ = _face_geometry(start)
        for pair in pairs:
            f0, f1 = (int(face_ids[f]) for f in pair["faces"])
            mark = len(ed.log)
            ed.join_faces_equalized(f0, f1)
            handles.append(
                dict(
                    t3_index=len(ops) + len(ed.log) - 1,
                    faces=(f0, f1),
                    on_target=pair["centroids"].tolist(),
                    on_start=cen_a[list(pair["faces"])].tolist(),
                    depth=pair["depth"],
                    gap=pair["gap"],
                    operations=len(ed.log) - mark,
                )
            )
        ops = ops + ed.transformation()
        joined, id_map = ed.to_mesh()
        # the handle's ring has only a face's few nodes, B's tunnel asks for many more around it:
        # T5 rounds where the criterion is highest (in the same editor ids, so T stays one), each
        # followed by a fit that pulls the handle open
        cur = joined
        n0 = cur.n_nodes
        for _k in range(REFIT_ROUNDS * len(pairs)):
            ed = MeshEditor.from_id_map(cur, id_map)
            crit = adaptation_criterion(cur.points, cur.neighbors, target)
            by_id = np.zeros(ed.n_node_ids)
            by_id[np.asarray(id_map.node_ids)] = crit
            adapt_resolution(
                ed,
                refine_above=float(np.percentile(crit, 90)),
                residual=by_id,
                max_operations=max(1, int(REFIT_FRACTION * n0)),
            )
            ops = ops + ed.transformation()
            cur, id_map = ed.to_mesh()
            res = fit(target, [_open_stage()], mesh=cur, callback=callback)
            cur = res.mesh
            report += res.stages
        for st in _refit_stages():
            res = fit(target, [st], mesh=cur, callback=callback)
            cur = res.mesh
            report += res.stages
        fitted = cur
        if len(handles) >= missing:
            break
        start, _ = (t_fit + ops).apply(mesh)
    if len(handles) < missing:
        raise TopologyError(
            f"the target has {missing} more handle(s) than the mesh, but the fitted copy spans only "
            f"{len(handles)} of its tunnels as facing membranes (found {found_last} pair(s) in the last round); "
            "no T3 could be placed for the rest: give more nodes, or a mesh of the target's genus"
        )
    return fitted, id_map, ops, handles, report
