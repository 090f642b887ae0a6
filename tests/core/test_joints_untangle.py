"""Joints past and near their fold bound: crumples, and the check's fit of a short rigid tip (issue 11)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from simplex_addon.core import from_triangles
from simplex_addon.core.contours import contour_from_level, contour_from_plane
from simplex_addon.core.joint_checks import joint_report, neighbour_normals
from simplex_addon.core.joints import Joint, JointRig, propose_axis_vertices

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _joint_fixtures import HAND, capsule_mesh  # noqa: E402

R = 0.5
ARMADILLO = HAND.parent / "armadillo_1k.off"


def _crumples(mesh, p, rep):
    """Nodes whose normal points against their neighbours' mean (the local test, no region needed)."""
    nrm = neighbour_normals(p, mesh.neighbors)
    local = np.einsum("ij,ij->i", nrm, nrm[mesh.neighbors].mean(axis=1)) < 0
    return local & ~rep["rest_folded"]


def test_the_issues_capsule_past_its_bound_does_not_crumple():
    """The issue's capsule layout (band 0.6 radius each side, hinge through the centre; fold bound
    58 degrees) at 90 degrees: its band must turn against the half turn (a round limb cannot bend
    so far with both rigid parts kept), but the untangling traded 223 such nodes for 212 and 6
    crumples, nodes whose normal points against their neighbours'. Once more from the repair
    without adding a crumple, the band past its bound keeps the result with none."""
    mesh = capsule_mesh()
    moving = contour_from_plane(mesh, [0, 0, 0.5], [0, 0, 1])
    ref = contour_from_plane(mesh, [0, 0, 0.5 - 0.6 * R], [0, 0, 1])
    face = int(mesh.corner_faces[int(np.argmax(mesh.points[:, 2])), 0])
    axis = propose_axis_vertices(mesh, moving, ref, face, bend=[1, 0, 0], offset=0.0)
    j = Joint(moving, ref, face, axis_vertices=axis, name="issue")
    rig = JointRig(mesh, [j])
    assert math.degrees(rig.fold_free[0][1]) < 62
    for degrees, most in ((90, 230), (120, 195)):
        p = rig.pose([math.radians(degrees)])
        rep = joint_report(mesh, mesh.points, p, [j], rig.regions)
        assert 150 < rep["n_joint_folded"] <= most  # past the bound: against the half turn, as many as before
        assert not _crumples(mesh, p, rep).any()
        assert rep["bisection_deg"][0] < 0.05
    # within the bound nothing changes: 0 folds
    rep = joint_report(mesh, mesh.points, rig.pose([math.radians(55)]), [j], rig.regions)
    assert rep["n_joint_folded"] == 0


@pytest.fixture(scope="module")
def armadillo():
    if not ARMADILLO.exists():
        pytest.skip(f"{ARMADILLO} is missing")
    m = trimesh.load(ARMADILLO, process=True, force="mesh")
    mesh = from_triangles(*trimesh.remesh.subdivide(np.asarray(m.vertices), np.asarray(m.faces)))
    p, e = mesh.points, mesh.edges
    w = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    graph = csr_matrix((w, (e[:, 0], e[:, 1])), shape=(mesh.n_nodes,) * 2)
    return mesh, graph, float(w.mean())


def _limb_rig(armadillo, tip, frac=0.3, band=1.2):
    """A joint as ``bench_joints.py --only limbs`` builds it: the crease at ``frac`` of the tip's
    geodesic distance from the body, the reference contour ``band`` limb radii further, the hinge
    proposed for limits of -10 / 120 degrees."""
    mesh, graph, edge = armadillo
    p = mesh.points
    body = int(np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1)))
    g_body = dijkstra(graph, directed=False, indices=[body], min_only=True)
    g = dijkstra(graph, directed=False, indices=[tip], min_only=True)
    s = frac * g_body[tip]

    def loop(at):
        return contour_from_level(mesh, g - at, near=p[np.abs(g - at) < 2 * edge].mean(axis=0))

    face = int(mesh.corner_faces[tip, 0])
    limits = (-math.radians(10), math.radians(120))
    moving = loop(s)
    q = p[moving.nodes]
    radius = float(np.linalg.norm(q - q.mean(axis=0), axis=1).mean())
    ref = loop(s + band * radius)
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    return JointRig(mesh, [Joint(moving, ref, face, axis_vertices=axis, limits=limits, name=f"tip {tip}")])


def test_a_short_tips_motion_is_fitted_on_what_moves_rigidly(armadillo):
    """The armadillo (subdivided once, 6.9k nodes), the limb of tip 345 at 120 degrees, inside its
    fold bound (133): the rigid part beyond the band is 15 nodes, 10 of them next to the band,
    which the repair may bend (by up to an eighth of the limb's radius). Fitted on all 15 the
    tip's turn came out 135 degrees, and 3 band nodes were counted folded against a half turn
    7.5 degrees off; fitted on the 5 it moves rigidly, the turn is the joint's and nothing is
    folded (the solver's own test, on the nominal turns, found none either)."""
    mesh = armadillo[0]
    rig = _limb_rig(armadillo, 345)
    assert rig.fold_free[0][1] > math.radians(125)
    p = rig.pose([math.radians(120)])
    rep = joint_report(mesh, mesh.points, p, rig.joints, rig.regions)
    assert abs(rep["turn_deg"][0] - 120) < 0.5
    assert rep["n_joint_folded"] == 0 and not _crumples(mesh, p, rep).any()
    # the check still sees a tip bent off its joint's motion: every node beyond the band turned
    # 60 degrees more about the hinge than the band's end, and the junction is counted folded
    reg = rig.regions[0]
    a, b = rig.joints[0].axis_vertices
    u = p[b] - p[a]
    u /= np.linalg.norm(u)
    beyond = np.flatnonzero(reg.moving_side & ~reg.band)
    from scipy.spatial.transform import Rotation

    q = p.copy()
    q[beyond] = (p[beyond] - p[a]) @ Rotation.from_rotvec(math.radians(60) * u).as_matrix().T + p[a]
    assert joint_report(mesh, mesh.points, q, rig.joints, rig.regions)["n_joint_folded"] > 0
