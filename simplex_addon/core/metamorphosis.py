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

T is made of T5 (and T6) steps only, so it keeps A's genus and ends: a pair whose
genus or number of ends differ is refused with both counts (changing the genus
by T3/T4 is not done here).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .convert import from_triangles, to_triangles
from .errors import ParameterError, TopologyError
from .fitting import FitStage, MeshTarget, fit
from .mesh import SimplexMesh
from .solver import Solver, SolverParams
from .topology import Transformation

__all__ = ["MorphPlan", "plan_morph", "surface_distances"]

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
    ends : int
    seconds : float
    stages : list of dict
        The fit's per-stage report.
    """

    start: SimplexMesh
    target_points: np.ndarray
    transformation: Transformation
    accuracy: dict
    genus: int
    ends: int
    seconds: float
    stages: list = field(default_factory=list)


def _sample_surface(vertices, triangles, n: int, seed: int = 0) -> np.ndarray:
    """About ``n`` points on a triangle surface, by area, plus every vertex."""
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(t), size=int(n), p=area / area.sum())
    u, w = rng.random(len(pick)), rng.random(len(pick))
    flip = u + w > 1.0
    u[flip], w[flip] = 1.0 - u[flip], 1.0 - w[flip]
    pts = a[pick] + u[:, None] * (b[pick] - a[pick]) + w[:, None] * (c[pick] - a[pick])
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
        A and B of different genus or with ends (a genus change needs T3/T4, not done here),
        or several components.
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
    if ca.genus != cb.genus or ca.n_ends != cb.n_ends:
        raise TopologyError(
            f"the mesh has genus {ca.genus} and {ca.n_ends} ends, the target genus {cb.genus} and "
            f"{cb.n_ends} ends: changing the genus or the ends (T3/T4) is not done yet; give a target of "
            "the same topology, or a mesh with the target's structure"
        )
    if ca.n_ends:
        raise TopologyError(f"the mesh has {ca.n_ends} ends: a morph across structures needs closed meshes")
    n = int(nodes) if nodes is not None else int(min(4 * mesh.n_nodes, max(mesh.n_nodes, 2 * len(tb) // 3)))
    if n < mesh.n_nodes:
        raise ParameterError(f"nodes must be at least the mesh's {mesh.n_nodes}; got {n}")
    copy = SimplexMesh(_enclosing_blob(mesh, vb), mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    result = fit(MeshTarget(vb, tb), _stages(mesh.n_nodes, n), mesh=copy, callback=callback)
    fitted = result.mesh
    transformation = result.transformation or Transformation()
    start, _ = transformation.apply(mesh) if len(transformation) else (mesh.copy(), None)
    if start.n_nodes != fitted.n_nodes or not np.array_equal(start.neighbors, fitted.neighbors):
        raise TopologyError(
            "the recorded transformation did not give the fitted copy's structure "
            f"({start.n_nodes} nodes against {fitted.n_nodes})"
        )
    va, ta = to_triangles(fitted)
    accuracy = surface_distances(va, ta, vb, tb)
    return MorphPlan(
        start=start,
        target_points=fitted.points.copy(),
        transformation=transformation,
        accuracy=accuracy,
        genus=int(ca.genus),
        ends=int(ca.n_ends),
        seconds=time.perf_counter() - t0,
        stages=result.stages,
    )
