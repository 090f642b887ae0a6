"""A band still turned against at the crease is repaired once more with its crease movable (issue 11:
"no node's neighbour triangle flips against its region's rigid motion").

The smooth relaxation's repair flattens what turns against round a crease held where it bisects. Where
the inner side of the bend is compressed right at the crease, the crease nodes and the fixed-side rows
beside them (weights 0.4-0.5) turn over and no membrane patch round a crease that cannot give way
flattens them: kitten tip 12512 with a 0.8-radius band widened by 1.5 (bench_joints table 9's
proposal) folded 9 nodes at 115 degrees and 19 at 120, all at the crease.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import Joint, JointRig

sys.path.insert(0, str(Path(__file__).parent))
from test_joint_band import _mesh  # noqa: E402

KITTEN_AXIS = (16339, 13717)  # the hinge propose_measured_joint chooses for tip 12512 (table 9)


def _kitten_joint():
    """Tip 12512 as bench_joints table 9 builds it: the crease a level of the geodesic distance from
    the tip at 0.3 of its distance from the body, the reference 0.8 crease radii further."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    from simplex_addon.core.contours import contour_from_level

    mesh = _mesh("kitten.nf20k.off")
    p, e = mesh.points, mesh.edges
    w = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    graph = csr_matrix((w, (e[:, 0], e[:, 1])), shape=(mesh.n_nodes,) * 2)
    tip = 12512
    body = int(np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1)))
    g = dijkstra(graph, directed=False, indices=[tip], min_only=True)
    s = 0.3 * dijkstra(graph, directed=False, indices=[body], min_only=True)[tip]

    def loop(at):
        return contour_from_level(mesh, g - at, near=p[np.abs(g - at) < 2 * w.mean()].mean(axis=0))

    moving = loop(s)
    q = p[moving.nodes]
    ref = loop(s + 0.8 * float(np.linalg.norm(q - q.mean(axis=0), axis=1).mean()))
    limits = (-math.radians(10), math.radians(120))
    face = int(mesh.corner_faces[tip, 0])
    return mesh, Joint(moving, ref, face, axis_vertices=KITTEN_AXIS, limits=limits, widen=1.5)


@pytest.fixture(scope="module")
def kitten_rig():
    mesh, joint = _kitten_joint()
    return mesh, JointRig(mesh, [joint])


def test_kitten_crease_compression_mostly_cleared_at_120(kitten_rig):
    """At 120 degrees: 19 folded nodes before, 4 now; the crease still bisects within 2.5 degrees."""
    mesh, rig = kitten_rig
    q = rig.pose([math.radians(120)])
    rep = joint_report(mesh, mesh.points, q, rig.joints, rig.regions)
    assert rep["n_joint_folded"] <= 6, rep["n_joint_folded"]
    assert rep["bisection_deg"][0] < 2.5, rep["bisection_deg"]
