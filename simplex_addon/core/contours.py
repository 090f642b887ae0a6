"""Contours on simplex meshes (SIMPLEX_MATH.md 5).

A contour is a closed path of mesh nodes ``L(0 .. l-1)``: consecutive nodes
(and the last and the first) are neighbours, no node repeats, a node is on at
most one contour. This module makes contours (from an edge loop, from picked
nodes joined by shortest paths, from a plane section, from a few control
points), checks them, and computes what a surface solver needs:

- :func:`contour_force`: the contour's own internal force, the 2D simplex
  relation in each node's local plane with ``phi*`` the mean turning angle
  over a neighbourhood and the local plane's twist smoothed along the
  contour (a free contour becomes a planar circle; regular polygons are at
  rest, so it smooths without shrinking);
- :func:`curvature_constraint`: ``(nodes, phi*)`` fixing the simplex angles
  of the surface nodes around a contour (C0 across it);
- :func:`tangent_constraint`: ``phi*`` at the contour nodes that set the angle
  between the surface's tangent plane and the contour's normal (C1);
- :func:`rigid_motion`: displacements moving a contour as a whole;
- :func:`enclosed_face` / :func:`mark_enclosed_end`: a contour that encloses a
  face makes that face an end;
- :func:`contour_extra_force`: an ``extra_forces`` hook for
  :class:`~simplex_addon.core.solver.Solver` (with ``external_only`` set on
  the contour nodes so they follow the contour's force, not the surface's).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from .errors import ParameterError, TopologyError
from .geometry import height_from_angle, local_geometry

__all__ = [
    "Contour",
    "ContourError",
    "ContourParams",
    "TangentConstraint",
    "path_problem",
    "validate_contour",
    "validate_contours",
    "contour_from_loop",
    "contour_from_nodes",
    "contour_from_plane",
    "contour_from_level",
    "face_band_boundaries",
    "limb_direction",
    "contour_from_control_points",
    "interpolate_closed_curve",
    "contour_geometry",
    "contour_force",
    "relax_contour",
    "isoperimetric_ratio",
    "curvature_constraint",
    "tangent_constraint",
    "rigid_motion",
    "rotation_matrix",
    "enclosed_face",
    "mark_enclosed_end",
    "contour_extra_force",
]


class ContourError(TopologyError):
    """A node list is not a valid contour (the message says which rule and where)."""


@dataclass(frozen=True)
class Contour:
    """A closed path of mesh nodes.

    Attributes
    ----------
    nodes : (l,) int32
        Node ids in order; the last is a neighbour of the first.
    """

    nodes: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "nodes", np.array(self.nodes, dtype=np.int32).ravel())

    def __len__(self) -> int:
        return len(self.nodes)

    @property
    def edges(self) -> np.ndarray:
        """(l, 2) int32: consecutive node pairs, the closing one last."""
        return np.stack([self.nodes, np.roll(self.nodes, -1)], axis=1)

    def remap(self, id_map) -> Contour:
        """The same contour after a topology edit (``IdMap.node_old_to_new``).

        Raises
        ------
        TopologyError
            A contour node was deleted by the edit.
        """
        return Contour(id_map.map_nodes(self.nodes))

    def reversed(self) -> Contour:
        return Contour(self.nodes[::-1])


def path_problem(nodes, are_neighbors, min_length: int = 3):
    """What is wrong with a node list as a closed path, or None.

    Parameters
    ----------
    nodes : sequence of int
    are_neighbors : callable ``(i, j) -> bool``
    min_length : int
        Fewest nodes allowed (3: the shortest cycle of a simple graph).

    Returns
    -------
    str or None
        One message per broken rule, checked in this order: too short,
        repeated node, consecutive nodes not neighbours, not closed.
    """
    c = [int(x) for x in nodes]
    L = len(c)
    if L < min_length:
        return f"contour is too short: {L} nodes, at least {min_length} needed"
    seen: dict = {}
    for pos, x in enumerate(c):
        if x in seen:
            return f"contour repeats node {x} (at positions {seen[x]} and {pos})"
        seen[x] = pos
    for pos in range(L - 1):
        if not are_neighbors(c[pos], c[pos + 1]):
            return (
                f"consecutive contour nodes {c[pos]} and {c[pos + 1]} (positions {pos}, {pos + 1}) are not neighbours"
            )
    if not are_neighbors(c[-1], c[0]):
        return f"contour is not closed: its last node {c[-1]} is not a neighbour of its first node {c[0]}"
    return None


def validate_contour(mesh, nodes, others=()) -> Contour:
    """Check a node list as a contour of ``mesh``.

    Parameters
    ----------
    mesh : SimplexMesh
    nodes : (l,) array-like of int, or Contour
    others : iterable of Contour or node lists
        Contours already on the mesh: a node may be on only one.

    Returns
    -------
    Contour

    Raises
    ------
    ContourError
        Node out of range; too short; repeated node; consecutive nodes not
        neighbours; not closed; node on two contours. Each has its own message.
    """
    c = np.asarray(nodes.nodes if isinstance(nodes, Contour) else nodes, dtype=np.int64).ravel()
    n = mesh.n_nodes
    bad = (c < 0) | (c >= n)
    if bad.any():
        raise ContourError(
            f"contour node out of range: {int(bad.sum())} ids outside [0, {n}) (first: {int(c[bad][0])})"
        )
    nb = mesh.neighbors
    msg = path_problem(c, lambda i, j: bool((nb[i] == j).any()))
    if msg:
        raise ContourError(msg)
    for k, other in enumerate(others):
        o = np.asarray(other.nodes if isinstance(other, Contour) else other)
        both = np.intersect1d(c, o)
        if len(both):
            raise ContourError(
                f"node {int(both[0])} is on two contours (this one and contour {k}; {len(both)} shared nodes)"
            )
    return Contour(c)


def validate_contours(mesh, contours) -> list:
    """Validate several contours, each alone and against the ones before it.

    Returns
    -------
    list of Contour

    Raises
    ------
    ContourError
    """
    out = []
    for c in contours:
        out.append(validate_contour(mesh, c, out))
    return out


def contour_from_loop(mesh, nodes) -> Contour:
    """A contour from a closed edge loop given as node ids (validated).

    Raises
    ------
    ContourError
    """
    return validate_contour(mesh, nodes)


def _edge_graph(mesh, weights=None):

    e = mesh.edges
    p = mesh.points
    w = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1) if weights is None else weights
    return e, w


def _shortest_cycle_through(mesh, picks, edge_weights=None) -> np.ndarray:
    """Join picked nodes cyclically by shortest paths that avoid each other."""

    picks = [int(x) for x in picks]
    # drop consecutive duplicates (cyclically)
    picks = [x for k, x in enumerate(picks) if x != picks[k - 1]] if len(picks) > 1 else picks
    if len(set(picks)) < 2:
        raise ContourError(f"need at least 2 distinct picked nodes to make a contour; got {len(set(picks))}")
    if len(set(picks)) != len(picks):
        raise ContourError("picked nodes repeat a node; the contour would pass through it twice")
    n = mesh.n_nodes
    e, w = _edge_graph(mesh, edge_weights)
    # strictly positive weights: csgraph drops explicit zeros
    w = np.maximum(np.asarray(w, dtype=np.float64), 1e-300)
    used = np.zeros(n, dtype=bool)
    used[picks] = True
    path: list = []
    m = len(picks)
    for k in range(m):
        src, dst = picks[k], picks[(k + 1) % m]
        # nodes already on the path (and the other picks) are closed to this segment
        blocked = used.copy()
        blocked[[src, dst]] = False
        keep = ~(blocked[e[:, 0]] | blocked[e[:, 1]])
        ee, ww = e[keep], w[keep]
        g = csr_matrix((np.r_[ww, ww], (np.r_[ee[:, 0], ee[:, 1]], np.r_[ee[:, 1], ee[:, 0]])), shape=(n, n))
        dist, pred = dijkstra(g, indices=src, return_predecessors=True)
        if not np.isfinite(dist[dst]):
            raise ContourError(
                f"no path from node {src} to node {dst} that avoids the rest of the contour; "
                "pick the nodes in order around the loop"
            )
        seg = [dst]
        while seg[-1] != src:
            seg.append(int(pred[seg[-1]]))
        seg = seg[::-1]
        used[seg] = True
        path.extend(seg[:-1])  # dst is the next segment's src
    return np.asarray(path, dtype=np.int32)


def contour_from_nodes(mesh, picks) -> Contour:
    """A contour through picked nodes, joined in order by shortest mesh paths.

    Uses ``scipy.sparse.csgraph.dijkstra`` on the node graph weighted by edge
    lengths; each segment avoids the nodes of the previous ones so the result
    never repeats a node.

    Parameters
    ----------
    mesh : SimplexMesh
    picks : (k,) array-like of int, k >= 2
        Nodes in order around the loop.

    Returns
    -------
    Contour

    Raises
    ------
    ContourError
        Fewer than two distinct picks, repeated picks, or a segment that
        cannot avoid the earlier ones.
    """
    return validate_contour(mesh, _shortest_cycle_through(mesh, picks))


def _plane_weights(mesh, dist, scale):
    """Edge lengths inflated away from a curve or plane: paths hug it."""
    e = mesh.edges
    p = mesh.points
    length = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    return length * (1.0 + 4.0 * (dist[e[:, 0]] + dist[e[:, 1]]) / scale) ** 2


def contour_from_plane(mesh, origin, normal, near=None) -> Contour:
    """A contour following the section of the mesh by a plane.

    The plane crosses a cyclic chain of faces. In each crossed face the
    nodes on the positive side (``(P - origin) . normal > 0``) form arcs of
    consecutive neighbours; the arcs of the chain, joined where consecutive
    faces share a crossing edge, make a closed walk on the positive side
    that hugs the section. Repeated nodes are shortcut (a repeated node is
    adjacent to the node after its second visit), which leaves a valid
    closed path. A plane can cut a mesh in several loops (a torus through
    its axis): the loop nearest ``near`` is returned, by default the longest.

    Parameters
    ----------
    mesh : SimplexMesh
    origin, normal : (3,) array-like of float
    near : (3,) array-like of float, optional

    Returns
    -------
    Contour

    Raises
    ------
    ParameterError
        Zero normal.
    ContourError
        The plane misses the mesh, or the loop is shorter than 3 nodes
        after shortcutting.
    """
    o = np.asarray(origin, dtype=np.float64)
    nrm = np.asarray(normal, dtype=np.float64)
    nl = np.linalg.norm(nrm)
    if not nl > 0:
        raise ParameterError("plane normal must be a non-zero vector")
    nrm = nrm / nl
    return contour_from_level(mesh, (mesh.points - o) @ nrm, near=near)


def contour_from_level(mesh, values, near=None) -> Contour:
    """A contour following the level set ``values = 0`` of a function on the nodes.

    The section by a plane (:func:`contour_from_plane`) is the level set of
    the signed distance to it; a geodesic distance from a node gives the
    loops around a limb, the nearest of ``near``. The walk follows the
    nodes on the positive side (``values > 0``), as :func:`contour_from_plane`
    describes.

    Parameters
    ----------
    mesh : SimplexMesh
    values : (n,) array-like of float
    near : (3,) array-like of float, optional

    Returns
    -------
    Contour

    Raises
    ------
    ParameterError
        ``values`` of the wrong length or not finite.
    ContourError
        The level set misses the mesh, or every loop is shorter than 3 nodes.
    """
    values = np.asarray(values, dtype=np.float64).ravel()
    if values.shape != (mesh.n_nodes,) or not np.isfinite(values).all():
        raise ParameterError(
            f"level values must be {mesh.n_nodes} finite numbers (one per node); got "
            f"{values.size}{'' if np.isfinite(values).all() else ', not all finite'}"
        )
    p = mesh.points
    pos = values > 0
    off = mesh.face_offsets
    fv = mesh.face_vertices
    sizes = np.diff(off)
    fid = np.repeat(np.arange(len(sizes)), sizes)
    nxt = fv[off[:-1][fid] + (np.arange(len(fv)) - off[:-1][fid] + 1) % sizes[fid]]
    cross_corner = pos[fv] != pos[nxt]
    if not cross_corner.any():
        raise ContourError("the plane (or level set) does not cut the mesh: all nodes lie on one side")
    # positive arcs of every crossed face, keyed by the crossing edges they start / end at
    starts: dict = {}
    arcs = []
    for f in np.unique(fid[cross_corner]):
        ring = fv[off[f] : off[f + 1]].tolist()
        m = len(ring)
        flags = pos[ring]
        for k in range(m):
            if flags[k] and not flags[k - 1]:  # an arc starts at ring[k], entered from ring[k-1]
                arc = [ring[k]]
                j = k
                while flags[(j + 1) % m]:
                    j += 1
                    arc.append(ring[j % m])
                end_key = (ring[j % m], ring[(j + 1) % m])  # leaves over this crossing edge
                starts[(ring[k - 1], ring[k])] = len(arcs)
                arcs.append((arc, end_key))
    # follow arcs across shared crossing edges (traversed the other way in the next face)
    seen = np.zeros(len(arcs), dtype=bool)
    loops = []
    for a0 in range(len(arcs)):
        if seen[a0]:
            continue
        walk = []
        a = a0
        while not seen[a]:
            seen[a] = True
            arc, (x, y) = arcs[a]
            walk.extend(arc if not walk or walk[-1] != arc[0] else arc[1:])
            a = starts.get((y, x), a0)
        if len(walk) > 1 and walk[-1] == walk[0]:
            walk.pop()
        loops.append(_shortcut(walk))
    loops = [lp for lp in loops if len(lp) >= 3]
    if not loops:
        raise ContourError("the section is too small to make a contour (fewer than 3 nodes on every loop)")
    if near is None:
        best = max(loops, key=len)
    else:
        q = np.asarray(near, dtype=np.float64)
        best = min(loops, key=lambda lp: float(np.linalg.norm(p[lp] - q, axis=1).min()))
    return validate_contour(mesh, best)


def _shortcut(walk):
    """Split a closed walk at repeated nodes and keep the longest simple cycle.

    At a node visited at positions ``i < j`` the closed walk is two closed
    walks, ``walk[i:j]`` and ``walk[j:] + walk[:i]``; the shorter one is an
    excursion (a node touching several crossed faces) and is dropped.
    """
    w = list(walk)
    while True:
        where: dict = {}
        rep = None
        for k, x in enumerate(w):
            if x in where:
                rep = (where[x], k)
                break
            where[x] = k
        if rep is None:
            return w
        i, j = rep
        inner = w[i:j]
        outer = w[j:] + w[:i]
        w = inner if len(inner) > len(outer) else outer


def interpolate_closed_curve(control_points, n_samples: int = 200) -> np.ndarray:
    """A smooth closed curve through a few control points (periodic cubic spline).

    Parametrised by chord length, so unevenly spaced points interpolate
    well; four non-coplanar points give a closed space curve (the paper's
    vase).

    Parameters
    ----------
    control_points : (k, 3) array-like of float, k >= 3
    n_samples : int

    Returns
    -------
    (n_samples, 3) float64

    Raises
    ------
    ParameterError
        Fewer than 3 points, or two consecutive points coincide.
    """

    q = np.asarray(control_points, dtype=np.float64).reshape(-1, 3)
    if len(q) < 3:
        raise ParameterError(f"a closed curve needs at least 3 control points; got {len(q)}")
    closed = np.vstack([q, q[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    if (seg <= 0).any():
        raise ParameterError("consecutive control points coincide")
    t = np.r_[0.0, np.cumsum(seg)]
    spline = CubicSpline(t, closed, bc_type="periodic", axis=0)
    ts = np.linspace(0.0, t[-1], n_samples, endpoint=False)
    return spline(ts)


def contour_from_control_points(mesh, control_points, n_picks: int = 16, n_samples: int = 400):
    """A contour along the closed curve interpolating a few control points.

    The curve (:func:`interpolate_closed_curve`) is sampled; ``n_picks``
    samples evenly spaced along it are snapped to their nearest nodes, which
    are joined by shortest paths whose edge weights grow with the distance
    from the curve.

    Returns
    -------
    contour : Contour
    curve : (n_samples, 3) float64
        The interpolated curve (targets for the contour nodes, see
        :func:`curve_targets`).

    Raises
    ------
    ContourError, ParameterError
    """

    curve = interpolate_closed_curve(control_points, n_samples)
    p = mesh.points
    tree = cKDTree(p)
    sel = np.linspace(0, n_samples, n_picks, endpoint=False).astype(int)
    _, snapped = tree.query(curve[sel])
    order = []
    for x in snapped.tolist():
        if x not in order:
            order.append(x)
    dist, _ = cKDTree(curve).query(p)
    e = mesh.edges
    h = float(np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1).mean())
    w = _plane_weights(mesh, dist, h)
    return validate_contour(mesh, _shortest_cycle_through(mesh, order, w)), curve


def curve_targets(points, contour, curve) -> np.ndarray:
    """(l, 3) float64: closest curve sample to every contour node (pull targets)."""

    c = _nodes_of(contour)
    _, k = cKDTree(np.asarray(curve, dtype=np.float64)).query(np.asarray(points)[c])
    return np.asarray(curve)[k]


__all__.append("curve_targets")


# ---------------------------------------------------------------------------- forces
@dataclass(frozen=True)
class ContourParams:
    """Parameters of the contour's internal force.

    Attributes
    ----------
    alpha_tangent : float in [0, 0.5]
        Weight of the tangential part (``eps* = 1/2``: even spacing).
    alpha_normal : float in [0, 0.5]
        Weight of the in-plane normal part (towards ``L(r, 0, phi*)``) and of
        the out-of-plane part (towards the smoothed local plane).
    rigidity : int >= 1
        ``phi*`` is the mean of ``phi`` over the ``2 rigidity + 1`` nodes
        centred on each node.
    twist_rigidity : int >= 0
        The local plane normal is averaged over ``2 twist_rigidity + 1`` nodes.
    """

    alpha_tangent: float = 0.3
    alpha_normal: float = 0.3
    rigidity: int = 3
    twist_rigidity: int = 3

    def __post_init__(self):
        for name in ("alpha_tangent", "alpha_normal"):
            v = getattr(self, name)
            if not (0.0 <= v <= 0.5):
                raise ParameterError(f"{name} must be in [0, 0.5]; got {v}")
        if int(self.rigidity) < 1 or int(self.twist_rigidity) < 0:
            raise ParameterError(
                f"rigidity must be >= 1 and twist_rigidity >= 0; got {self.rigidity}, {self.twist_rigidity}"
            )


def _nodes_of(contour) -> np.ndarray:
    return np.asarray(contour.nodes if isinstance(contour, Contour) else contour, dtype=np.int64).ravel()


def _window_mean(x, s: int):
    """Circular moving mean over ``2 s + 1`` entries along axis 0 (cumulative sums, O(l))."""
    L = len(x)
    if s <= 0:
        return x.copy()
    s = min(s, (L - 1) // 2)
    idx = np.arange(-s, L + s) % L
    ext = x[idx]
    cs = np.cumsum(ext, axis=0)
    cs = np.concatenate([np.zeros((1,) + x.shape[1:]), cs], axis=0)
    return (cs[2 * s + 1 :] - cs[:L]) / (2 * s + 1)


def _newell(P):
    return 0.5 * np.cross(P, np.roll(P, -1, axis=0)).sum(axis=0)


@dataclass(frozen=True)
class _ContourFrame:
    tangent: np.ndarray  # (l, 3) chord direction
    binormal: np.ndarray  # (l, 3) smoothed local plane normal
    normal: np.ndarray  # (l, 3) in-plane normal of the chord, outward
    midpoint: np.ndarray
    r: np.ndarray
    e: np.ndarray  # tangential offset of P from the chord midpoint
    h: np.ndarray  # in-plane height
    w: np.ndarray  # out-of-plane offset
    phi: np.ndarray
    axis: np.ndarray  # (3,) global contour normal (Newell)


def contour_geometry(points, contour, twist_rigidity: int = 3) -> _ContourFrame:
    """Per-node 2D simplex geometry of a contour in its local planes.

    At node ``P`` with contour neighbours ``P-``, ``P+``: chord midpoint
    ``M``, ``r = |P+ - P-| / 2``, unit chord ``t``; the local plane normal
    ``b`` is the normal of the plane ``(P(i-k), P, P(i+k))`` oriented along the
    contour's Newell normal and averaged over ``2 twist_rigidity + 1`` nodes
    (the twist smoothing); ``n = t x b`` is the in-plane chord normal
    (outward for a counter-clockwise contour). ``P - M = e t + h n + w b``;
    the 2D simplex angle is ``phi = atan2(2 r h, r^2 - e^2 - h^2)``
    (SIMPLEX_MATH.md 2 with ``d = |e|``).

    Returns
    -------
    frame with (l, 3) ``tangent``, ``binormal``, ``normal``, ``midpoint`` and
    (l,) ``r``, ``e``, ``h``, ``w``, ``phi``, and the (3,) ``axis``.

    Notes
    -----
    The plane normal before averaging is that of ``(P(i-k), P(i), P(i+k))``
    with ``k = ceil(twist_rigidity / 2)`` (at least 1).
    """
    c = _nodes_of(contour)
    P = np.asarray(points, dtype=np.float64)[c]
    Pm = np.roll(P, 1, axis=0)
    Pp = np.roll(P, -1, axis=0)
    chord = Pp - Pm
    cl = np.linalg.norm(chord, axis=1)
    r = 0.5 * cl
    t = chord / np.where(cl > 0, cl, 1.0)[:, None]
    M = 0.5 * (Pp + Pm)
    q = P - M
    axis = _newell(P)
    al = np.linalg.norm(axis)
    if al <= 1e-12 * max(float(np.abs(P).max()), 1.0) ** 2:
        # no enclosed vector area (a figure of eight, a straight line): use the
        # smallest principal direction instead
        _, _, vt = np.linalg.svd(P - P.mean(axis=0))
        axis = vt[-1]
    else:
        axis = axis / al
    # the local plane through P(i-k), P(i), P(i+k): a stencil wider than one node so
    # that a zig-zag (a contour on a dual mesh) does not tilt it on its side
    k = min(max(1, (int(twist_rigidity) + 1) // 2), max(1, (len(P) - 1) // 2))
    b_raw = np.cross(P - np.roll(P, k, axis=0), np.roll(P, -k, axis=0) - P)
    bl = np.linalg.norm(b_raw, axis=1)
    sign = np.where(b_raw @ axis < 0, -1.0, 1.0)
    # straight nodes have no plane of their own: they take the contour's axis
    tiny = bl <= 1e-9 * np.maximum(r, 1e-300)
    b = np.where(tiny[:, None], axis[None, :], sign[:, None] * b_raw / np.where(tiny, 1.0, bl)[:, None])
    b = _window_mean(b, int(twist_rigidity))
    b = b - np.einsum("ij,ij->i", b, t)[:, None] * t
    b /= np.maximum(np.linalg.norm(b, axis=1), 1e-300)[:, None]
    n = np.cross(t, b)
    e = np.einsum("ij,ij->i", q, t)
    h = np.einsum("ij,ij->i", q, n)
    w = np.einsum("ij,ij->i", q, b)
    phi = np.arctan2(2.0 * r * h, r * r - e * e - h * h)
    return _ContourFrame(t, b, n, M, r, e, h, w, phi, axis)


def contour_force(points, contour, params: ContourParams | None = None, phi_target=None) -> np.ndarray:
    """The contour's internal force: ``(l, 3)`` displacements of its nodes.

    ``P* = M + L(r, 0, phi*) n`` (``eps* = (1/2, 1/2)``, SIMPLEX_MATH.md 5)
    with ``phi*`` the mean turning angle over ``2 rigidity + 1`` nodes, in the
    twist-smoothed local plane. The force is
    ``alpha_tangent (-e) t + alpha_normal ((L* - h) n - w b)``.

    Parameters
    ----------
    points : (n, 3) array-like of float
        Positions of all nodes (or of the contour alone with
        ``contour = arange(l)``).
    contour : Contour or (l,) array-like of int
    params : ContourParams, optional
    phi_target : (l,) array-like of float, optional
        Fixed ``phi*`` per contour node instead of the neighbourhood mean
        (e.g. a remembered shape).

    Returns
    -------
    (l, 3) float64

    Raises
    ------
    ParameterError
        A contour of fewer than 3 nodes, or a ``phi_target`` of the wrong length.
    """
    prm = params if params is not None else ContourParams()
    c = _nodes_of(contour)
    if len(c) < 3:
        raise ParameterError(f"a contour force needs at least 3 nodes; got {len(c)}")
    g = contour_geometry(points, c, prm.twist_rigidity)
    if phi_target is None:
        phi_s = _window_mean(g.phi, int(prm.rigidity))
    else:
        phi_s = np.asarray(phi_target, dtype=np.float64).ravel()
        if len(phi_s) != len(c):
            raise ParameterError(f"phi_target has {len(phi_s)} values for {len(c)} contour nodes")
    L = height_from_angle(g.r, 0.0, phi_s)
    L = np.where(np.isfinite(L), L, g.h)
    F = prm.alpha_tangent * (-g.e)[:, None] * g.tangent + prm.alpha_normal * (
        (L - g.h)[:, None] * g.normal - g.w[:, None] * g.binormal
    )
    return F


def relax_contour(points, contour, params: ContourParams | None = None, steps: int = 1000, gamma: float = 0.35):
    """Move a free contour under its own force alone (SIMPLEX_MATH.md 3 scheme).

    ``P(t+1) = P(t) + (1 - gamma)(P(t) - P(t-1)) + F(P(t))``.

    Returns
    -------
    (l, 3) float64
        The contour nodes' final positions.
    """
    c = _nodes_of(contour)
    P = np.asarray(points, dtype=np.float64)[c].copy()
    prev = P.copy()
    idx = np.arange(len(c))
    for _ in range(int(steps)):
        F = contour_force(P, idx, params)
        nxt = P + (1.0 - gamma) * (P - prev) + F
        prev, P = P, nxt
    return P


def isoperimetric_ratio(P) -> float:
    """``4 pi A / L^2`` of a closed polygon, ``A`` the norm of its vector area.

    1 exactly for a planar circle; less for any other shape, planar or not.
    """
    P = np.asarray(P, dtype=np.float64)
    A = np.linalg.norm(_newell(P))
    L = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1).sum()
    return float(4.0 * np.pi * A / (L * L))


# ---------------------------------------------------------------------- constraints
def _rings_around(neighbors, seeds, rings: int):
    nb = np.asarray(neighbors)
    mark = np.zeros(len(nb), dtype=bool)
    mark[seeds] = True
    front = np.asarray(seeds)
    for _ in range(int(rings)):
        nxt = np.unique(nb[front].ravel())
        nxt = nxt[~mark[nxt]]
        mark[nxt] = True
        front = nxt
    return mark


def curvature_constraint(mesh, contour, phi=None, rings: int = 1, points=None):
    """Curvature constraint: the surface nodes around a contour and their ``phi*``.

    Fixing ``phi*`` at these nodes keeps the surface C0 across the contour
    with a prescribed curvature: feed the result to the surface solver, e.g.
    ``solver.set_phi_target("user", nodes, phi)``.

    Parameters
    ----------
    mesh : SimplexMesh
    contour : Contour or (l,) int
    phi : None, float or (k,) array-like
        None: the nodes' current simplex angles (hold the curvature as it
        is); a number: that angle at every node (0 flattens).
    rings : int >= 1
        How many rings of surface nodes around the contour.
    points : (n, 3) array-like, optional
        Positions to measure the current angles on (default ``mesh.points``).

    Returns
    -------
    nodes : (k,) int32
        Surface nodes within ``rings`` of the contour, contour nodes excluded.
    phi : (k,) float64

    Raises
    ------
    ParameterError
        ``rings < 1`` or a phi array of the wrong length.
    """
    if int(rings) < 1:
        raise ParameterError(f"rings must be at least 1; got {rings}")
    c = _nodes_of(contour)
    mark = _rings_around(mesh.neighbors, c, rings)
    mark[c] = False
    nodes = np.flatnonzero(mark).astype(np.int32)
    if phi is None:
        p = mesh.points if points is None else points
        vals = local_geometry(p, mesh.neighbors).phi[nodes]
    else:
        vals = np.broadcast_to(np.asarray(phi, dtype=np.float64), nodes.shape).copy()
    return nodes, vals


def ring_curvature_target(mesh, contour, H=None, rings: int = 1, points=None):
    """Curvature constraint held as a mean curvature: the ring nodes and their ``H*``.

    The paper's curvature constraint fixes the simplex angle of the surface
    nodes around a contour. A fixed angle holds the mean curvature only while
    the circumradii stay as they were (``H = sin(phi) / r``); as the surface
    relaxes they change, and the ring's curvature drifts with them (5-7 % on
    the vase's rings). Holding ``H*`` instead, with ``sin(phi*) = r H*``
    recomputed every step (:meth:`.solver.Solver.set_curvature_target`), keeps
    the ring's mean curvature where it was set.

    Parameters
    ----------
    mesh : SimplexMesh
    contour : Contour or (l,) int
    H : None or float
        None: the ring's current mean curvature (its mean over the ring nodes),
        the same for every ring node; a number: that mean curvature (1/length).
    rings : int >= 1
    points : (n, 3) array-like, optional

    Returns
    -------
    nodes : (k,) int32
    H : (k,) float64

    Raises
    ------
    ParameterError
        ``rings < 1`` or a non-finite ``H``.
    """
    nodes, _ = curvature_constraint(mesh, contour, phi=0.0, rings=rings)
    if H is None:
        p = mesh.points if points is None else points
        h = local_geometry(p, mesh.neighbors).mean_curvature[nodes]
        value = float(np.nanmean(h))
    else:
        value = float(H)
    if not np.isfinite(value):
        raise ParameterError(f"mean curvature target must be finite; got {value!r}")
    return nodes, np.full(len(nodes), value)


@dataclass(frozen=True)
class TangentConstraint:
    """Tangent constraint at a contour (C1 across it).

    Attributes
    ----------
    nodes : (l,) int32
        The contour nodes.
    phi : (l,) float64
        Simplex angle ``phi*`` each contour node has when its off-contour
        neighbour is at its target: set it as the contour nodes' surface
        ``phi*`` (``solver.set_phi_target("user", nodes, phi)``).
    surface_nodes : (l,) int32
        The off-contour neighbour of every contour node.
    targets : (l, 3) float64
        Where those neighbours go for the requested angle: their offset along
        the contour is kept, the rest is turned about the contour direction
        into the wanted tangent plane (same length).
    """

    nodes: np.ndarray
    phi: np.ndarray
    surface_nodes: np.ndarray
    targets: np.ndarray


def tangent_constraint(
    mesh, contour, angle: float, points=None, local: bool = False, twist_rigidity: int = 3, signed: bool = False
) -> TangentConstraint:
    """Set the angle between the surface's tangent plane and the contour's normal.

    At contour node ``P`` with off-contour neighbour ``Q``, the wanted
    tangent plane contains the contour direction ``t`` and
    ``u = cos(angle) b' + sin(angle) n'``, where ``b`` is the contour's
    (smoothed) plane normal and ``n`` its in-plane normal, each signed
    towards the side ``Q`` is on now (``b'``, ``n'``). ``angle = 0``: the
    surface leaves the contour along its normal (a cylinder on a circle);
    ``pi/2``: it continues in the contour's plane.

    With ``signed=True`` the angle is in ``[-pi/2, pi/2]`` and says which
    way the surface opens: ``u = s (cos(angle) b + sin(angle) n)`` with
    ``n`` the outward in-plane normal (away from the contour's centre) and
    ``s = +-1`` the side ``Q`` is on along ``b`` (``b`` by the right-hand
    rule on the node order). Positive: going along ``+b`` the surface
    widens (a cone opening towards ``+b``), and it narrows on the ``-b``
    side, so one smooth surface crosses the contour with that slope (C1
    across it). Reversing the node order flips ``b`` and so the meaning of
    the sign.

    Parameters
    ----------
    mesh : SimplexMesh
    contour : Contour or (l,) int
    angle : float
        Radians, in ``[0, pi/2]`` (``[-pi/2, pi/2]`` when ``signed``).
    points : (n, 3) array-like, optional
    local : bool
        The contour's normal ``b``: False (default) its Newell normal, one
        plane for the whole contour (right for planar contours, and robust on
        the zig-zag contours of a dual mesh, whose 3-node planes are tilted
        on their side); True the twist-smoothed local plane normals of
        :func:`contour_geometry` (strongly non-planar contours, smooth ones).
    twist_rigidity : int
        Smoothing window of the local normals (``local=True``).
    signed : bool
        Signed angle, one smooth surface across the contour (see above).

    Returns
    -------
    TangentConstraint

    Raises
    ------
    ParameterError
        Angle outside ``[0, pi/2]`` (``[-pi/2, pi/2]`` when ``signed``).
    ContourError
        A contour node whose three neighbours are all on the contour.
    """
    lo = -np.pi / 2 if signed else 0.0
    if not (lo <= angle <= np.pi / 2):
        span = "[-pi/2, pi/2]" if signed else "[0, pi/2]"
        raise ParameterError(f"tangent angle must be in {span} radians; got {angle}")
    p = np.asarray(mesh.points if points is None else points, dtype=np.float64)
    c = _nodes_of(contour)
    nb = mesh.neighbors[c]  # (l, 3)
    prev = np.roll(c, 1)
    nxt = np.roll(c, -1)
    off = (nb != prev[:, None]) & (nb != nxt[:, None])
    if (off.sum(axis=1) != 1).any():
        i = int(c[np.flatnonzero(off.sum(axis=1) != 1)[0]])
        raise ContourError(f"contour node {i} does not have exactly one neighbour off the contour")
    slot = np.argmax(off, axis=1)
    q = nb[np.arange(len(c)), slot]
    g = contour_geometry(p, c, twist_rigidity)
    if local:
        t, b, nc = g.tangent, g.binormal, g.normal
    else:
        b = np.broadcast_to(g.axis, g.tangent.shape)
        t = g.tangent - np.einsum("ij,j->i", g.tangent, g.axis)[:, None] * g.axis
        t = t / np.maximum(np.linalg.norm(t, axis=1), 1e-300)[:, None]
        nc = np.cross(t, b)
    d = p[q] - p[c]
    # keep Q's offset along the contour; turn the rest of it about the contour
    # direction into the wanted tangent plane
    along = np.einsum("ij,ij->i", d, t)
    d_perp = d - along[:, None] * t
    dist = np.linalg.norm(d_perp, axis=1)
    sb = np.where(np.einsum("ij,ij->i", d, b) < 0, -1.0, 1.0)
    if signed:
        # one surface through the contour: the in-plane part flips with the side along b
        sn = sb
    else:
        sn = np.where(np.einsum("ij,ij->i", d, nc) < 0, -1.0, 1.0)
    u = np.cos(angle) * sb[:, None] * b + np.sin(angle) * sn[:, None] * nc
    targets = p[c] + along[:, None] * t + dist[:, None] * u
    # simplex angle of each contour node with its neighbour Q moved to its target
    L = len(c)
    loc = np.empty((4 * L, 3))
    loc[:L] = p[c]
    rows = np.empty((L, 3), dtype=np.int64)
    for k in range(3):
        pk = p[nb[:, k]].copy()
        here = slot == k
        pk[here] = targets[here]
        loc[L * (k + 1) : L * (k + 2)] = pk
        rows[:, k] = L * (k + 1) + np.arange(L)
    nb_loc = np.zeros((4 * L, 3), dtype=np.int64)
    nb_loc[:L] = rows
    nb_loc[L:] = rows[np.arange(3 * L) % L]  # filler rows, never read
    phi = local_geometry(loc, nb_loc).phi[:L]
    return TangentConstraint(c.astype(np.int32), phi, q.astype(np.int32), targets)


def rotation_matrix(axis, angle: float) -> np.ndarray:
    """(3, 3) float64: rotation by ``angle`` radians about ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * (K @ K)


def rigid_motion(points, contour, rotation=None, translation=None, center=None) -> np.ndarray:
    """Displacements that move a contour as a whole: ``R (P - c) + c + T - P``.

    Parameters
    ----------
    points : (n, 3) array-like
    contour : Contour or (l,) int
    rotation : (3, 3) array-like, optional
        Identity by default (see :func:`rotation_matrix`).
    translation : (3,) array-like, optional
    center : (3,) array-like, optional
        Centre of rotation; default the contour's centroid.

    Returns
    -------
    (l, 3) float64

    Raises
    ------
    ParameterError
        A rotation that is not orthonormal with determinant 1.
    """
    c = _nodes_of(contour)
    P = np.asarray(points, dtype=np.float64)[c]
    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise ParameterError("rotation must be a 3x3 rotation matrix (orthonormal, determinant +1)")
    T = np.zeros(3) if translation is None else np.asarray(translation, dtype=np.float64)
    o = P.mean(axis=0) if center is None else np.asarray(center, dtype=np.float64)
    return (P - o) @ R.T + o + T - P


def enclosed_face(mesh, contour) -> int:
    """The face whose boundary is exactly the contour, or -1.

    A contour that encloses a face (its node cycle is the face's, in either
    direction) makes that face an end (:func:`mark_enclosed_end`).
    """
    c = _nodes_of(contour)
    cf = mesh.corner_faces
    cand = set(cf[c[0]].tolist())
    for i in c[1:]:
        cand &= set(cf[i].tolist())
        if not cand:
            return -1
    sizes = mesh.face_sizes
    for f in sorted(cand):
        if sizes[f] == len(c):
            return int(f)
    return -1


def mark_enclosed_end(mesh, contour):
    """Make the face enclosed by a contour an end (a hole).

    Returns
    -------
    mesh : SimplexMesh
        A copy with ``face_is_end[face] = True``.
    face : int

    Raises
    ------
    ContourError
        The contour does not enclose a face.
    """
    f = enclosed_face(mesh, contour)
    if f < 0:
        raise ContourError(
            f"the contour of {len(_nodes_of(contour))} nodes does not enclose a face "
            "(its nodes are not one face's boundary)"
        )
    out = mesh.copy()
    out.face_is_end[f] = True
    return out, f


def contour_extra_force(contour, n_nodes: int, params: ContourParams | None = None, targets=None, beta: float = 0.0):
    """An ``extra_forces`` callable for the surface solver that drives a contour.

    Returns ``f(points, prev_points, normals) -> (n, 3)``: the contour's
    internal force at its nodes (plus ``beta (target - P)`` if ``targets``
    are given, e.g. :func:`curve_targets`), zero elsewhere. Set
    ``solver.external_only[contour.nodes] = True`` so the surface force does
    not also act on them.

    Parameters
    ----------
    contour : Contour or (l,) int
    n_nodes : int
    params : ContourParams, optional
    targets : (l, 3) array-like, optional
    beta : float in [0, 1]
    """
    c = _nodes_of(contour)
    tg = None if targets is None else np.asarray(targets, dtype=np.float64)

    def force(points, prev_points, normals):
        out = np.zeros((n_nodes, 3))
        F = contour_force(points, c, params)
        if tg is not None and beta:
            F = F + beta * (tg - np.asarray(points)[c])
        out[c] = F
        return out

    # the contour's own force is the mesh's (the solver may still hold an open mesh's area); a
    # pull towards a control curve fixes the size from outside
    force.internal = tg is None or not beta
    return force


# =============================================================================== stored contours
#: What a stored contour may impose on the surface around it (see :func:`install_contours`).
CONSTRAINTS = ("none", "curvature", "tangent")
#: Weight of the pull of a tangent constraint's surface nodes towards their targets.
TANGENT_BETA = 0.5
#: Weight of the pull of a contour towards its control curve (contours made from control points).
CURVE_BETA = 0.3
#: Name of the contour of end ``k`` (the vertex group ``contour.end.<k>`` in Blender).
END_PREFIX = "end."


def validate_specs(mesh, specs: dict) -> None:
    """Check every contour spec (``name -> {"nodes", "constraint", ...}``) against the mesh and the ones before it.

    Raises
    ------
    ContourError
        Naming the contour.
    """
    seen = []
    for name, spec in specs.items():
        try:
            seen.append(validate_contour(mesh, spec["nodes"], seen))
        except ContourError as exc:
            raise ContourError(f"contour {name!r}: {exc}") from None
        if spec.get("constraint", "none") not in CONSTRAINTS:
            raise ContourError(
                f"contour {name!r}: unknown constraint {spec['constraint']!r}; expected one of {', '.join(CONSTRAINTS)}"
            )


def end_contour_specs(mesh, points=None) -> dict:
    """The contours that drive an open mesh's ends, as stored specs.

    Every end face's ring of nodes (in the face's order) becomes the contour
    ``end.<k>`` with a curvature constraint at the ring's current mean
    curvature (:func:`ring_curvature_target`). Without them a solve under
    curvature continuity has nothing holding the rim, and an open mesh
    collapses (measured: a converted hemisphere kept 0.1 % of its area after
    1,000 steps; the face scan of ../shared/data 33 %).

    Parameters
    ----------
    mesh : SimplexMesh
    points : (n, 3) array-like, optional

    Returns
    -------
    dict
        ``"end.<k>" -> {"nodes": (l,) int32, "constraint": "curvature", "angle": 0.0,
        "curvature": H, "end": True}``, in the order of the end faces (empty for a closed mesh).
    """
    off = np.asarray(mesh.face_offsets)
    fv = np.asarray(mesh.face_vertices)
    out = {}
    for k, f in enumerate(np.flatnonzero(mesh.face_is_end)):
        nodes = fv[off[f] : off[f + 1]].astype(np.int32)
        _, hs = ring_curvature_target(mesh, nodes, points=points)
        out[f"{END_PREFIX}{k}"] = {
            "nodes": nodes,
            "constraint": "curvature",
            "angle": 0.0,
            "curvature": float(hs[0]) if len(hs) else 0.0,
            "end": True,
        }
    return out


def install_contours(mesh, solver, specs: dict, params: ContourParams | None = None) -> list:
    """Make a solver honour stored contours.

    Every contour's nodes follow the contour's own force
    (:func:`contour_extra_force`, ``solver.external_only``), pulled towards
    their control curve if they have one (``spec["curve"]``).
    ``curvature``: the surface nodes next to the contour hold the stored mean
    curvature (``Solver.set_curvature_target``: ``sin phi* = r H*`` every
    step). ``tangent``: the off-contour neighbour of every contour node is
    driven to its :func:`tangent_constraint` target (signed angle),
    recomputed from the current positions at every step; those neighbours
    follow that pull only (``external_only``), so the angle is what the
    constraint asks.

    Parameters
    ----------
    mesh : SimplexMesh
    solver : Solver
    specs : dict
        ``name -> {"nodes", "constraint", "angle", ["curvature"], ["curve"]}``
        (the layout Blender stores, :func:`end_contour_specs`).
    params : ContourParams, optional

    Returns
    -------
    list of str
        The names of the contours installed.

    Raises
    ------
    ContourError, ParameterError
        A contour that is not valid on the mesh, a bad angle.
    """
    validate_specs(mesh, specs)
    n = mesh.n_nodes
    prm = params if params is not None else ContourParams()
    names = []
    for name, spec in specs.items():
        c = Contour(spec["nodes"])
        targets = None
        if spec.get("curve") is not None and len(spec["curve"]):
            curve = np.asarray(spec["curve"], dtype=np.float64).reshape(-1, 3)
            targets = curve_targets(solver.points, c, curve)
        solver.external_only[c.nodes] = True
        solver.extra_forces.append(
            contour_extra_force(c, n, prm, targets=targets, beta=CURVE_BETA if targets is not None else 0.0)
        )
        kind, angle = spec.get("constraint", "none"), float(spec.get("angle", 0.0))
        if kind == "curvature" and "curvature" in spec:
            nodes, hs = ring_curvature_target(mesh, c, H=float(spec["curvature"]))
            solver.set_curvature_target(nodes, hs)
        elif kind == "curvature":  # stored by an earlier version: a fixed simplex angle
            nodes, phi = curvature_constraint(mesh, c, phi=angle)
            solver.set_phi_target("user", nodes, phi)
        elif kind == "tangent":
            tc = tangent_constraint(mesh, c, angle, points=solver.points, signed=True)  # checks the angle
            solver.external_only[tc.surface_nodes] = True
            solver.extra_forces.append(_tangent_force(mesh, c, angle, n))
        names.append(name)
    return names


def _tangent_force(mesh, contour, angle, n):
    def force(points, prev_points, normals):
        tc = tangent_constraint(mesh, contour, angle, points=points, signed=True)
        out = np.zeros((n, 3))
        out[tc.surface_nodes] = TANGENT_BETA * (tc.targets - points[tc.surface_nodes])
        return out

    force.internal = True  # the mesh's own constraint: the solver may still hold an open mesh's area
    return force


__all__ += ["CONSTRAINTS", "END_PREFIX", "validate_specs", "end_contour_specs", "install_contours"]
__all__ += ["newell_normal", "order_loop", "tangent_angles", "remap_contours"]


def face_band_boundaries(mesh, faces) -> list:
    """The boundary loops of a set of faces (a band of faces has two), as contours.

    On a simplex mesh every node lies on three faces, so a node on the
    boundary of a face set has exactly two boundary edges: the boundary is a
    set of disjoint simple loops (the edge-loop reading of a band's selected
    edges has more than one loop, which is what this answers).

    Parameters
    ----------
    mesh : SimplexMesh
    faces : (k,) array-like of int or (f,) bool

    Returns
    -------
    list of Contour
        Longest first.

    Raises
    ------
    ContourError
        No face given, every face given, or a loop shorter than 3 nodes.
    ParameterError
        A face index out of range.
    """
    n_faces = len(mesh.face_offsets) - 1
    f = np.asarray(faces)
    if f.dtype == bool:
        if f.shape != (n_faces,):
            raise ParameterError(f"a face mask must have {n_faces} entries; got {f.size}")
        sel = f.copy()
    else:
        f = f.astype(np.int64).ravel()
        bad = f[(f < 0) | (f >= n_faces)]
        if len(bad):
            raise ParameterError(f"{len(bad)} face indices out of range [0, {n_faces}) (first: {int(bad[0])})")
        sel = np.zeros(n_faces, dtype=bool)
        sel[f] = True
    if not sel.any() or sel.all():
        raise ContourError(f"select some faces but not all: {int(sel.sum())} of {n_faces} selected")
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    cf = np.asarray(mesh.corner_faces, dtype=np.int64)
    n = len(nb)
    i = np.repeat(np.arange(n), 3)
    j = nb.ravel()
    fi, fj = cf[i], cf[j]  # (3n, 3): the faces of each edge's two ends
    common = (fi[:, :, None] == fj[:, None, :]).any(axis=2)  # two of each end's faces hold the edge
    s = np.where(common, sel[fi], False).sum(axis=1)
    edge = (s == 1) & (i < j)  # one of the edge's two faces selected
    a, b = i[edge], j[edge]

    g = csr_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    g = g + g.T
    _, lab = connected_components(g, directed=False)
    on = np.zeros(n, dtype=bool)
    on[a] = on[b] = True
    adj = {}
    for x, y in zip(a.tolist(), b.tolist()):  # boundary edges only (a band's two rims)
        adj.setdefault(x, []).append(y)
        adj.setdefault(y, []).append(x)
    loops = []
    for comp in np.unique(lab[on]):
        start = int(np.flatnonzero(on & (lab == comp))[0])
        walk, prev, cur = [start], -1, start
        while True:
            step = [y for y in adj[cur] if y != prev]
            if not step or step[0] == start:
                break
            prev, cur = cur, step[0]
            walk.append(cur)
        loops.append(walk)
    loops.sort(key=len, reverse=True)
    return [validate_contour(mesh, lp) for lp in loops]


def limb_direction(mesh, node: int, radius: float) -> np.ndarray:
    """The direction a limb runs at ``node``: the principal axis of the nodes within ``radius`` of it.

    Returns
    -------
    (3,) float64, unit

    Raises
    ------
    ParameterError
        A node out of range, a radius that is not positive, or fewer than 3 nodes within it.
    """
    p = np.asarray(mesh.points, dtype=np.float64)
    if not 0 <= int(node) < len(p):
        raise ParameterError(f"node {node} is not a node of the mesh (it has {len(p)})")
    if not radius > 0:
        raise ParameterError(f"the limb radius must be positive; got {radius}")
    near = p[np.linalg.norm(p - p[int(node)], axis=1) < radius]
    if len(near) < 3:
        raise ParameterError(f"only {len(near)} nodes within {radius:g} of node {node}: raise the radius")
    _, _, vt = np.linalg.svd(near - near.mean(axis=0), full_matrices=False)
    return vt[0]


# ------------------------------------------------- loops and measures (the Blender half's tools, pure)
def newell_normal(points) -> np.ndarray:
    """The area vector of a closed polygon (Newell's formula): its unit is the loop's normal, its length the area.

    Parameters
    ----------
    points : (l, 3) float
        The polygon's corners, in order.

    Returns
    -------
    (3,) float64
        Right-handed about the loop's order.
    """
    return _newell(np.asarray(points, dtype=np.float64))


def order_loop(n_vertices: int, edges: np.ndarray) -> np.ndarray:
    """The vertices of selected edges that form one closed loop, in loop order.

    Parameters
    ----------
    n_vertices : int
        The mesh's vertex count (the edges index its vertices).
    edges : (e, 2) int
        The selected edges.

    Returns
    -------
    (l,) int64
        The loop's vertices, starting at the smallest selected vertex.

    Raises
    ------
    ContourError
        Fewer than 3 edges, a vertex with other than two selected edges, or several loops.
    """
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if len(e) < 3:
        raise ContourError(f"select a closed edge loop: {len(e)} edges selected, at least 3 needed")
    deg = np.bincount(e.ravel(), minlength=n_vertices)
    bad = np.flatnonzero((deg != 0) & (deg != 2))
    if len(bad):
        raise ContourError(
            f"the selected edges are not one closed loop: {len(bad)} vertices have {int(deg[bad[0]])} selected "
            f"edges instead of 2 (first: vertex {int(bad[0])})"
        )
    # each loop vertex has two partners: walk them (a loop of l vertices, l steps)
    half = np.concatenate([e, e[:, ::-1]])
    half = half[np.argsort(half[:, 0], kind="stable")]
    verts = half[0::2, 0]
    partners = half[:, 1].reshape(-1, 2)
    slot = np.full(n_vertices, -1, dtype=np.int64)
    slot[verts] = np.arange(len(verts))
    loop = [int(verts[0])]
    prev, cur = -1, int(verts[0])
    for _ in range(len(verts)):
        a, b = partners[slot[cur]]
        nxt = int(b if a == prev else a)
        if nxt == loop[0]:
            break
        loop.append(nxt)
        prev, cur = cur, nxt
    if len(loop) != len(verts):
        raise ContourError(
            f"the selected edges form several loops: one has {len(loop)} of the {len(verts)} selected vertices"
        )
    return np.asarray(loop, dtype=np.int64)


def tangent_angles(mesh, nodes, points=None) -> np.ndarray:
    """Measured signed tangent angle (radians) at every contour node, the quantity the tangent constraint sets.

    Parameters
    ----------
    mesh : SimplexMesh
    nodes : (l,) int
        The contour's nodes, in order.
    points : (n, 3) float, optional
        Positions to measure (default ``mesh.points``).

    Returns
    -------
    (l,) float64
        Radians, signed as :func:`tangent_constraint` with ``signed=True``.
    """
    p = np.asarray(mesh.points if points is None else points, dtype=np.float64)
    c = np.asarray(nodes, dtype=np.int64)
    tc = tangent_constraint(mesh, c, 0.0, points=p, signed=True)
    g = contour_geometry(p, c)
    b = g.axis
    t = g.tangent - np.outer(g.tangent @ b, b)
    t /= np.linalg.norm(t, axis=1)[:, None]
    nc = np.cross(t, b)
    d = p[tc.surface_nodes] - p[c]
    d = d - np.einsum("ij,ij->i", d, t)[:, None] * t
    sb = np.where(d @ b < 0, -1.0, 1.0)
    return np.arctan2(sb * np.einsum("ij,ij->i", d, nc), np.abs(d @ b))


def remap_contours(contours: dict, idm, out) -> dict:
    """Contours after an edit (node indices through the id map), validated on the new mesh.

    Parameters
    ----------
    contours : dict
        ``name -> spec`` with ``spec["nodes"]`` the contour's nodes before the edit (other keys kept).
    idm : IdMap
        The edit's id map (:class:`simplex_addon.core.IdMap`).
    out : SimplexMesh
        The mesh after the edit.

    Returns
    -------
    dict
        New specs: ``nodes`` (int32) renumbered, ``end`` whether the contour encloses an end face.

    Raises
    ------
    TopologyError
        A contour lost a node or is no longer a closed path (naming it).
    """
    new = {}
    for name, spec in contours.items():
        d = dict(spec)
        try:
            d["nodes"] = Contour(spec["nodes"]).remap(idm).nodes
        except TopologyError as exc:
            raise TopologyError(f"the edit would delete nodes of contour {name!r}: {exc}") from None
        d["end"] = _encloses_end(out, d["nodes"])
        new[name] = d
    try:
        validate_specs(out, new)
    except ContourError as exc:
        raise TopologyError(f"the edit would break a contour: {exc}") from None
    return new


def _encloses_end(mesh, nodes):
    f = enclosed_face(mesh, nodes)
    return bool(f >= 0 and mesh.face_is_end[f])
