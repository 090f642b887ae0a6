"""A widened band (Joint.widen) on a mesh of several pieces (issue 11's blind tips, benchmarks/bench_joints_blind.py).

The Stanford bunny's coarsest scan (``open/bun_zipper_res4.ply``) is refused as it is (non-manifold
edges); Convert's Repair option splits it, and the converted mesh has 27 pieces: the body and
fragments. Joint from Selection widens the band past the reference contour where no hinge clears
the limits, and the bays a widened band encloses join it; the other pieces of the mesh used to count
as such bays, so the band took them in with no rim to blend from, and the harmonic weights' factor
was singular (``RuntimeError`` from the proposal, after its hinge search).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from simplex_addon.core import from_triangles, repair_triangles
from simplex_addon.core.contours import contour_from_level
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import Joint, JointRig, joint_regions, propose_axis_vertices
from tests.conftest import shared_file

LIMITS = (-math.radians(10), math.radians(120))
TIP = 604  # the ear the blind table's tip search finds (the geodesic maxima from the body)


@pytest.fixture(scope="module")
def pieces_ear():
    """The repaired res4 bunny subdivided once (4,036 nodes, 27 pieces) and its ear's joint, as the
    blind table lays it out: the crease at 0.3 of the tip's geodesic distance from the body, the
    reference contour 1.2 limb radii further, the hinge Joint from Selection's geometric one."""
    v, t = load_triangle_mesh(shared_file("open/bun_zipper_res4.ply"))
    v, t, rep = repair_triangles(v, t)
    v, t = trimesh.remesh.subdivide(v, t)
    mesh = from_triangles(v, t, allow_seams=bool(rep.split))
    p, e, nb = mesh.points, mesh.edges, np.asarray(mesh.neighbors)
    n = mesh.n_nodes
    _, whole = connected_components(csr_matrix((np.ones(3 * n), (np.repeat(np.arange(n), 3), nb.ravel())), (n, n)))
    body_piece = whole == np.bincount(whole).argmax()
    assert whole.max() > 0 and body_piece[TIP]  # several pieces; the tip on the body's
    w = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    graph = csr_matrix((w, (e[:, 0], e[:, 1])), shape=(n, n))
    c = p[body_piece].mean(axis=0)
    body = int(np.flatnonzero(body_piece)[np.argmin(np.linalg.norm(p[body_piece] - c, axis=1))])
    g = dijkstra(graph, directed=False, indices=TIP)
    s = 0.3 * dijkstra(graph, directed=False, indices=body)[TIP]
    g = np.where(np.isfinite(g), g, 10.0 * s + g[np.isfinite(g)].max())  # off the body's piece: far beyond

    def loop(at):
        return contour_from_level(mesh, g - at, near=p[np.abs(g - at) < 2 * w.mean()].mean(axis=0))

    first = loop(s)
    q = p[loop(s).nodes]
    r0 = float(np.linalg.norm(q - q.mean(axis=0), axis=1).mean())
    moving, ref = first, loop(s + 1.2 * r0)
    face = int(mesh.corner_faces[TIP, 0])
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=LIMITS)
    return mesh, body_piece, moving, ref, face, axis


@pytest.mark.parametrize("widen", [0.5, 1.5])
def test_a_widened_band_stays_on_its_own_piece_and_poses(pieces_ear, widen):
    """The widened band takes in no other piece of the mesh (its weights solve: before, the factor was
    singular), the other pieces hold still, and the ear turns to 120 degrees without a fold."""
    mesh, body_piece, moving, ref, face, axis = pieces_ear
    j = Joint(moving, ref, face, axis_vertices=axis, limits=LIMITS, widen=widen)
    plain = joint_regions(mesh, Joint(moving, ref, face, axis_vertices=axis, limits=LIMITS))
    reg = joint_regions(mesh, j)
    assert not (reg.band & ~body_piece).any()
    assert np.isfinite(reg.weights).all() and reg.weights.min() >= -1e-12 and reg.weights.max() <= 1 + 1e-12
    assert reg.band.sum() > plain.band.sum()  # it did widen
    rig = JointRig(mesh, [j], regions=[reg])
    for a in (60, 120):
        posed = rig.pose([math.radians(a)], clamp=False)
        np.testing.assert_array_equal(posed[~body_piece], mesh.points[~body_piece])
        assert joint_report(mesh, mesh.points, posed, [j], rig.regions)["n_joint_folded"] == 0
