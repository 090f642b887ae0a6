"""Metamorphosis across structures: T(A -> B) computed by fitting A's copy onto B (docs/MATH.md 7.8).

The paper morphs A into an object B of another structure in three steps: apply a
transformation T(A -> B) so that A has B's structure, give every node B's shape,
and let the internal force carry A there. It finds T by fitting A onto B and
editing by hand. :func:`plan_morph` computes it:

1. **A copy of A is fitted onto B's surface.** The copy is first relaxed into a
   blob under curvature continuity (A's own structure, none of its detail) and
   stretched onto the ellipsoid of B's principal axes that encloses B, like a fit's
   starting ellipsoid; then three stages pull it onto B (closest points on B's
   triangles, a wide range and strong attraction first, short range last).
2. **Resolution where B asks.** Adaptive stages apply T5 where the surface turns
   or the copy is far from B, recorded as :class:`~.topology.Transformation` T.
3. **The start, in B's structure.** T replayed on A itself gives A's shape with the
   copy's structure; the copy's positions are B's shape in that structure. The
   ordinary morph (:func:`~.morph.morph`) then carries one into the other.

4. **Handles where B has tunnels A lacks (T3, computed).** A fitted copy of a
   genus-0 A over a torus spans B's hole with two *membranes*: patches of faces far
   from B (against the fit's own residuals and the edge length), one on each side of
   the hole, whose normals are opposite. :func:`find_tunnel_faces` finds them and
   picks one face on each, the membrane's deepest face and the face of the other
   membrane nearest to it; :meth:`~.topology.MeshEditor.join_faces_equalized` joins
   them (T2s then T3) in the id space of the fit's T, so T stays one replayable,
   invertible :class:`~.topology.Transformation`. A refit that keeps the structure
   then opens the handle into B's tunnel. One round per missing handle at most.

T keeps A's ends, and never lowers the genus: a target with fewer handles (a T4 cut
and closing is not done here), or with ends, is refused with both counts.

Measured (benchmarks/bench_metamorphosis.py): the genus and the copy's accuracy are
reached on the torus and the eight from a sphere; the copy is **not** fold-free where a
membrane was pulled onto the tunnel's wall (sphere -> torus.off: 149 folded nodes of
2,640), and the start with T replayed on A links faces across A's inside (121 folded
nodes). The two legs through the membranes start fold-free on A. Where B has many
concavities (the kitten), membranes over them can pass the tunnel test and the handle
goes to the wrong place: the accuracy then tells (``accuracy``), nothing is hidden.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .convert import from_triangles, to_triangles
from .errors import ParameterError, TopologyError
from .fitting import FitStage, MeshTarget, adaptation_criterion, fit, fold_count, mean_edge_length
from .mesh import SimplexMesh
from .solver import Solver, SolverParams
from .topology import MeshEditor, Transformation
from .transform import adapt_resolution

__all__ = ["MorphPlan", "find_tunnel_faces", "plan_morph", "surface_distances"]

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
        ``on_target`` (their two centroids on the fitted copy, across B's tunnel, before
        the join), ``on_start`` (the same faces' centroids on A), ``depth`` (how far the
        first face was from B), ``gap`` (the two faces' distance across the tunnel),
        ``operations`` (T2 + T3 steps).
    folds : int
        Folded nodes of the copy (:func:`~.fitting.fold_count` of ``target_points``).
    change_step : int
        Where the genus changes in T: ``transformation[:change_step]`` is the fit's T5/T6,
        the rest the handles' T2/T3 and the refits' T5 (-1: no handle).
    membrane_start, membrane_points, membrane_joined
        With handles, the morph may pass through the fitted copy *before* the join, where
        the handles' faces face each other across B's tunnels a short gap apart, instead of
        linking far-apart faces of A through its inside: ``membrane_start`` is A in the
        structure before the handles (``transformation[:change_step]`` applied to A),
        ``membrane_points`` the copy then (B's shape with membranes across its tunnels), and
        ``membrane_joined`` the copy then with the rest of T applied (the handles joined
        there, new nodes on its edges): the structure of ``start``. A morph in two legs,
        ``membrane_start -> membrane_points`` then ``membrane_joined -> target_points``,
        changes the genus between them, at the membranes. None without handles.
    warnings : tuple of str
        What did not reach the issue's figures: the copy farther from B than
        :data:`MEAN_TOL` / :data:`P95_TOL` either way (a handle misplaced shows so), or a
        folded copy (the morph's last frames fold there too).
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
    x = s.points
    # the blob on its own principal axes, made round (unit RMS along each), then put on B's axes
    cx = x.mean(axis=0)
    _, sx, vxt = np.linalg.svd(x - cx, full_matrices=False)
    y = (x - cx) @ vxt.T
    y /= np.sqrt((y**2).mean(axis=0))
    y /= np.linalg.norm(y, axis=1).max()
    vb = np.asarray(target_vertices, dtype=np.float64)
    cb = vb.mean(axis=0)
    _, _, vbt = np.linalg.svd(vb - cb, full_matrices=False)
    local = (vb - cb) @ vbt.T
    mid = 0.5 * (local.max(axis=0) + local.min(axis=0))
    half = 0.5 * np.ptp(local, axis=0)
    half = np.maximum(half, 1e-3 * half.max())
    # grow the ellipsoid until it holds every vertex of B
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
    off = np.asarray(mesh.face_offsets, dtype=np.int64)
    fv = np.asarray(mesh.face_vertices, dtype=np.int64)
    sizes = np.diff(off)
    fo = np.repeat(np.arange(len(sizes)), sizes)
    cen = np.stack([np.bincount(fo, weights=p[fv, k], minlength=len(sizes)) for k in range(3)], axis=1)
    cen /= sizes[:, None]
    nxt = np.arange(1, len(fv) + 1)
    nxt[off[1:] - 1] = off[:-1]
    cr = np.cross(p[fv] - cen[fo], p[fv[nxt]] - cen[fo])
    area = np.stack([np.bincount(fo, weights=cr[:, k], minlength=len(sizes)) for k in range(3)], axis=1)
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


def find_tunnel_faces(mesh: SimplexMesh, target: MeshTarget, max_pairs: int = 1, far: float | None = None) -> list:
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
            if not _encircled(target, 0.5 * (cen[f0] + cen[f1]), nrm[f0] - nrm[f1], diag):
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


def plan_morph(
    mesh: SimplexMesh, target_vertices, target_triangles, *, nodes: int | None = None, callback=None
) -> MorphPlan:
    """Compute T(A -> B) for a morph of ``mesh`` (A) into a triangle surface B of another structure.

    Parameters
    ----------
    mesh : SimplexMesh
        A: closed (no ends), one component.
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
        B of a lower genus than A (T4 not done), A or B with ends, several components, or
        B with tunnels the fitted copy does not span as facing membranes (no T3 found).
    MeshInputError
        B is not a valid closed triangle mesh (non-manifold, degenerate ...).
    """
    t0 = time.perf_counter()
    vb = np.asarray(target_vertices, dtype=np.float64)
    tb = np.asarray(target_triangles, dtype=np.int64)
    b_mesh = from_triangles(vb, tb)  # validates B: non-manifold, degenerate and bad indices are refused here
    ca, cb = mesh.counts, b_mesh.counts
    if ca.n_components != 1 or cb.n_components != 1:
        raise TopologyError(
            f"a morph across structures takes one piece each: the mesh has {ca.n_components} "
            f"components, the target {cb.n_components}"
        )
    if ca.genus > cb.genus or ca.n_ends != cb.n_ends:
        raise TopologyError(
            f"the mesh has genus {ca.genus} and {ca.n_ends} ends, the target genus {cb.genus} and "
            f"{cb.n_ends} ends: removing handles (T4 cuts and closing) and opening or closing ends are not "
            "done yet; give a target of the same or a higher genus without ends, or a mesh with the "
            "target's structure"
        )
    n = int(nodes) if nodes is not None else int(min(4 * mesh.n_nodes, max(mesh.n_nodes, 2 * len(tb) // 3)))
    if n < mesh.n_nodes:
        raise ParameterError(f"nodes must be at least the mesh's {mesh.n_nodes}; got {n}")
    target = MeshTarget(vb, tb)
    copy = SimplexMesh(_enclosing_blob(mesh, vb), mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    result = fit(target, _stages(mesh.n_nodes, n), mesh=copy, callback=callback)
    fitted = result.mesh
    stages = list(result.stages)
    transformation = result.transformation or Transformation()
    start, id_map = transformation.apply(mesh) if len(transformation) else (mesh.copy(), None)
    if start.n_nodes != fitted.n_nodes or not np.array_equal(start.neighbors, fitted.neighbors):
        raise TopologyError(
            "the recorded transformation did not give the fitted copy's structure "
            f"({start.n_nodes} nodes against {fitted.n_nodes})"
        )
    handles = []
    missing = int(cb.genus - ca.genus)
    membrane = {}
    change_step = -1
    if missing:
        change_step = len(transformation)
        membrane = dict(membrane_start=start, membrane_points=fitted.points.copy())
        fit_map = id_map
        membrane_mesh = fitted
        fitted, id_map, t3, handles, refit_report = _add_handles(
            mesh, transformation, start, fitted, id_map, target, missing, callback
        )
        stages += refit_report
        transformation = transformation + t3
        start, _ = transformation.apply(mesh)
        if not np.array_equal(start.neighbors, fitted.neighbors):
            raise TopologyError("the transformation with its handles did not give the fitted copy's structure")
        membrane["membrane_joined"], _ = t3.apply(membrane_mesh, fit_map)
    start.validate()
    genus = int(fitted.counts.genus)
    if genus != cb.genus:
        raise TopologyError(f"the copy came out with genus {genus}, the target has {cb.genus}")
    va, ta = to_triangles(fitted)
    accuracy = surface_distances(va, ta, vb, tb)
    folds = int(fold_count(fitted))
    notes = []
    for way in ("to_target", "from_target"):
        mean, p95 = accuracy[f"mean_{way}"], accuracy[f"p95_{way}"]
        if mean > MEAN_TOL or p95 > P95_TOL:
            notes.append(
                f"the copy {'lies' if way == 'to_target' else 'misses the target'} {100 * mean:.2f} % "
                f"(p95 {100 * p95:.2f} %) of the target's diagonal {way.replace('_', ' ')}: above "
                f"{100 * MEAN_TOL:.1f} % / {100 * P95_TOL:.0f} %"
                + (f" (with {len(handles)} handle(s): one may be misplaced)" if handles else "")
            )
    if folds:
        notes.append(
            f"the fitted copy has {folds} folded nodes of {fitted.n_nodes}: the morph's last frames fold there"
        )
    return MorphPlan(
        start=start,
        target_points=fitted.points.copy(),
        transformation=transformation,
        accuracy=accuracy,
        genus=genus,
        ends=int(ca.n_ends),
        seconds=time.perf_counter() - t0,
        stages=stages,
        handles=handles,
        folds=folds,
        change_step=change_step,
        warnings=tuple(notes),
        **membrane,
    )


def _add_handles(mesh, t_fit, start, fitted, id_map, target, missing: int, callback):
    """T3 handles across B's tunnels on the fitted copy, in T's editor ids, and the refits that open them.

    One round per missing handle at most: find the membrane pairs, join as many as are
    missing (each pair spans another tunnel), refit keeping the structure, count again.
    """
    ops = Transformation()
    handles = []
    report = []
    found_last = 0
    for _round in range(missing):
        pairs = find_tunnel_faces(fitted, target, max_pairs=missing - len(handles))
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
