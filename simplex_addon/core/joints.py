"""Articulated joints defined by contours (SIMPLEX_MATH.md section 7).

A joint is a *moving* contour (the crease), a *reference* contour on the fixed
side, and two nodes giving the hinge axis. Turning the joint by ``theta``
rotates every node on the moving side (beyond the moving contour, away from
the reference one) by ``theta`` about the axis, and the moving contour by
``theta / 2`` about the same axis through its own centre, so it bisects the
angle like the crease of a bent finger. The surface between the reference
contour and the moving one, and as many rings beyond the moving contour, then
relaxes under shape memory (it keeps the curvature it had); everything else
holds still.

The axis runs along ``P[axis_nodes[1]] - P[axis_nodes[0]]`` through the moving
contour's centroid, both taken from the current positions, so joints applied in
order along a chain (a finger's three joints) carry each other's axes along.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.transform import Rotation

from .contours import Contour, ContourError
from .errors import ParameterError
from .solver import RestShape, Solver, SolverParams, capture_rest_shape

__all__ = ["Joint", "JointRegions", "joint_bone", "joint_regions", "pose_joints"]


@dataclass(frozen=True)
class Joint:
    """A hinge between two parts of a simplex mesh.

    Attributes
    ----------
    moving : Contour
        The crease: turns by half the joint's angle.
    reference : Contour
        Bounds the relaxed band on the fixed side; it and what lies beyond hold still.
    axis_nodes : (int, int)
        The hinge runs along ``P[b] - P[a]`` (through the moving contour's centroid).
    name : str
    """

    moving: Contour
    reference: Contour
    axis_nodes: tuple
    name: str = "joint"


@dataclass(frozen=True)
class JointRegions:
    """Which nodes a joint turns and relaxes.

    Attributes
    ----------
    moving_side : (n,) bool
        Turned by the full angle (the moving contour excluded).
    crease : (l,) int
        The moving contour's nodes (turned by half the angle).
    band : (n,) bool
        Relaxed after turning: between the two contours, the moving contour,
        and as many rings beyond it.
    """

    moving_side: np.ndarray
    crease: np.ndarray
    band: np.ndarray


def _nodes(c) -> np.ndarray:
    return np.asarray(c.nodes if isinstance(c, Contour) else c, dtype=np.int64)


def joint_regions(mesh, joint: Joint) -> JointRegions:
    """Split the mesh by the joint's two contours.

    Raises
    ------
    ContourError
        The contours share nodes, or do not cut the mesh into a moving side
        (touching the moving contour only), a band between them and a fixed side.
    ParameterError
        Axis nodes that are not two different nodes of the mesh.
    """
    n = mesh.n_nodes
    nb = np.asarray(mesh.neighbors)
    m, r = _nodes(joint.moving), _nodes(joint.reference)
    a, b = (int(x) for x in joint.axis_nodes)
    if a == b or not (0 <= a < n and 0 <= b < n):
        raise ParameterError(f"joint {joint.name!r}: axis nodes must be two different nodes of [0, {n}); got {a}, {b}")
    if np.intersect1d(m, r).size:
        raise ContourError(f"joint {joint.name!r}: its moving and reference contours share nodes")
    barrier = np.zeros(n, dtype=bool)
    barrier[m] = barrier[r] = True
    # components of the node graph with both contours taken out
    i = np.repeat(np.arange(n), 3)
    j = nb.ravel()
    keep = ~barrier[i] & ~barrier[j]
    g = csr_matrix((np.ones(int(keep.sum())), (i[keep], j[keep])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    lab = np.where(barrier, -1, lab)

    def touching(nodes):
        near = nb[nodes].ravel()
        return set(np.unique(lab[near[~barrier[near]]]).tolist())

    at_m, at_r = touching(m), touching(r)
    between = at_m & at_r
    beyond_m = at_m - at_r
    if len(beyond_m) != 1 or not between:
        raise ContourError(
            f"joint {joint.name!r}: the contours must cut the mesh into three parts (beyond the moving "
            f"contour, between the two, beyond the reference one); found {len(beyond_m)} part(s) beyond "
            f"the moving contour and {len(between)} between"
        )
    side = lab == beyond_m.pop()
    band = np.isin(lab, list(between)) | barrier
    band[r] = False
    # as many rings beyond the crease as the band has between the contours
    depth, front, seen = 0, m, np.zeros(n, dtype=bool)
    seen[m] = True
    inside = np.isin(lab, list(between))
    while True:
        nxt = np.unique(nb[front].ravel())
        nxt = nxt[inside[nxt] & ~seen[nxt]]
        if not len(nxt):
            break
        seen[nxt] = True
        front, depth = nxt, depth + 1
    front = m
    for _ in range(max(depth, 1)):
        nxt = np.unique(nb[front].ravel())
        nxt = nxt[side[nxt] & ~band[nxt]]
        band[nxt] = True
        front = nxt
    return JointRegions(side, m, band)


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
        A degenerate hinge (axis nodes coincide, or the hinge runs along the bone).
    """
    reg = joint_regions(mesh, joint) if regions is None else regions
    p = np.asarray(mesh.points, dtype=np.float64)
    head = p[reg.crease].mean(axis=0)
    far = p[reg.moving_side]
    direction = far.mean(axis=0) - head
    direction /= np.linalg.norm(direction)
    length = 0.5 * float(np.linalg.norm(far - head, axis=1).max())
    a, b = joint.axis_nodes
    u = p[b] - p[a]
    u -= (u @ direction) * direction
    if not np.linalg.norm(u) > 1e-12 * length:
        raise ParameterError(f"joint {joint.name!r}: its hinge runs along the bone; pick other axis nodes")
    return head, head + length * direction, u / np.linalg.norm(u)


def pose_joints(
    mesh,
    joints,
    angles,
    *,
    rest: RestShape | None = None,
    relax_steps: int = 200,
    params: SolverParams | None = None,
    regions=None,
) -> np.ndarray:
    """The mesh with its joints turned by ``angles`` (radians), relaxed around the creases.

    Parameters
    ----------
    mesh : SimplexMesh
        At its bind pose (``mesh.points`` is not modified).
    joints : sequence of Joint
        Applied in this order (a chain: the joint nearest the body first).
    angles : sequence of float
    rest : RestShape, optional
        The shape the bands keep (default: the bind pose's).
    relax_steps : int
        Shape-memory steps of the bands (0: no relaxation).
    params : SolverParams, optional
        Weights and damping; the targets are always the rest shape.
    regions : sequence of JointRegions, optional
        :func:`joint_regions` of each joint, if already computed (a bake reuses them).

    Returns
    -------
    (n, 3) float64

    Raises
    ------
    ParameterError
        Joints and angles of different lengths, angles that are not finite, or
        a degenerate axis.
    ContourError
        See :func:`joint_regions`.
    """
    joints = list(joints)
    angles = np.asarray(angles, dtype=np.float64).ravel()
    if len(angles) != len(joints):
        raise ParameterError(f"{len(joints)} joints but {len(angles)} angles")
    if not np.isfinite(angles).all():
        raise ParameterError("joint angles must be finite")
    if regions is None:
        regions = [joint_regions(mesh, jt) for jt in joints]
    p = np.array(mesh.points, dtype=np.float64)
    band = np.zeros(mesh.n_nodes, dtype=bool)
    for jt, reg, theta in zip(joints, regions, angles):
        if theta == 0.0:
            continue  # a straight joint moves nothing (exactly)
        a, b = (int(x) for x in jt.axis_nodes)
        u = p[b] - p[a]
        length = np.linalg.norm(u)
        if not length > 0:
            raise ParameterError(f"joint {jt.name!r}: its axis nodes {a} and {b} coincide")
        u /= length
        c = p[reg.crease].mean(axis=0)
        p[reg.moving_side] = Rotation.from_rotvec(theta * u).apply(p[reg.moving_side] - c) + c
        p[reg.crease] = Rotation.from_rotvec(0.5 * theta * u).apply(p[reg.crease] - c) + c
        band |= reg.band
    if relax_steps and band.any() and np.any(angles != 0):
        prm = replace(params or SolverParams(), phi_target="rest", eps_target="rest")
        # The band relaxes under the paper's (eps, phi) targets (the rest shape's parameters
        # only): the star shape memory holds any shape, but on the finger's flat stars its
        # rotation fits need an SVD every step (30 s a pose at 49k nodes, against 1.1 s). Which
        # holds the band best at finger-like angles is for the joints' own work.
        full = rest if rest is not None else capture_rest_shape(mesh)
        solver = Solver(mesh, prm, rest=RestShape(eps=full.eps, phi=full.phi))
        solver.set_points(p)
        solver.nail(np.flatnonzero(~band))
        for jt, reg in zip(joints, regions):
            solver.nail(reg.crease)  # the creases hold their bisecting pose
        solver.step(int(relax_steps))
        p = solver.points.copy()
    return p
