"""The fold bound where the reach argument does not apply (issue 11)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from simplex_addon.core import from_triangles
from simplex_addon.core.joint_checks import joint_report
from simplex_addon.core.joints import (
    Joint,
    JointRig,
    fold_bound_unknown,
    fold_free_range,
    joint_regions,
    propose_axis_vertices,
)

sys.path.insert(0, str(Path(__file__).parent))
from _joint_fixtures import HAND  # noqa: E402

SPOT = HAND.parent / "spot_triangulated.obj"


def _tip_layout(mesh, tip):
    """A joint at ``tip`` as ``bench_joints.py --only limbs`` builds it: the moving contour a level of
    the geodesic distance from the tip at 0.3 of the tip's distance from the body, the reference
    contour a level 1.2 limb radii further, the face at the tip, limits -10 / 120 degrees.
    Returns (moving, reference, face, limits)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    from simplex_addon.core.contours import contour_from_level

    p, e = mesh.points, mesh.edges
    w = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    graph = csr_matrix((w, (e[:, 0], e[:, 1])), shape=(mesh.n_nodes,) * 2)

    def geodesic(source):
        return dijkstra(graph, directed=False, indices=[int(source)], min_only=True)

    body = int(np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1)))
    g, s = geodesic(tip), 0.3 * geodesic(body)[tip]

    def loop(at):
        return contour_from_level(mesh, g - at, near=p[np.abs(g - at) < 2 * w.mean()].mean(axis=0))

    moving = loop(s)
    q = p[moving.nodes]
    ref = loop(s + 1.2 * float(np.linalg.norm(q - q.mean(axis=0), axis=1).mean()))
    return moving, ref, int(mesh.corner_faces[tip, 0]), (-math.radians(10), math.radians(120))


def test_a_reference_contour_ahead_of_the_crease_has_no_reach_bound_of_zero():
    """spot's head, as ``bench_joints.py --only limbs`` builds it (the crease at 0.3 of the tip's
    geodesic distance from the body, the reference contour a level of that distance 1.2 radii
    further): that level loops round the neck so that its centre lies ahead of the crease along
    the limb, and the reach ``L1 + L2`` was negative, a bound of 0 degrees (Add Joint would say
    the joint cannot bend at all). The reach says nothing there; the chords bound it, and the
    head turns fold-free within that bound."""
    if not SPOT.exists():
        pytest.skip(f"{SPOT} is missing")
    from simplex_addon.core.io import load_triangle_mesh

    v, f = load_triangle_mesh(SPOT)
    m = trimesh.Trimesh(v, f, process=True)
    mesh = from_triangles(*trimesh.remesh.subdivide(np.asarray(m.vertices), np.asarray(m.faces)))
    p = mesh.points
    # the head: a farthest node from the body within 8 rings
    moving, ref, face, limits = _tip_layout(mesh, 22752)
    # the hinge the old bound proposed (and for which the bound said 0)
    old = Joint(moving, ref, face, axis_vertices=(8679, 20401), limits=limits, name="head")
    reg = joint_regions(mesh, old)
    (lo, hi), (c_lo, c_hi) = fold_free_range(mesh, old, reg, parts=True)
    assert (lo, hi) == (-math.pi, math.pi)
    assert math.radians(60) < c_hi < math.radians(120)
    # the warning says the range is not known (the chords alone are no fold-free range: here the
    # head folds 74 nodes at 90 degrees, past the chords' 82; with the proposed hinge, 0 to 120)
    assert fold_bound_unknown(mesh, old, reg).startswith("joint 'head': its reference contour's centre")
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    rig = JointRig(mesh, [Joint(moving, ref, face, axis_vertices=axis, limits=limits, name="head")])
    assert any("is not known" in w for w in rig.warnings)
    hi = rig.fold_free[0][1]
    assert hi > math.radians(90)
    for a in (math.radians(60), min(hi, math.radians(120)) - math.radians(1)):
        assert joint_report(mesh, p, rig.pose([a]), rig.joints, rig.regions)["n_joint_folded"] == 0


def test_a_limb_joint_has_a_known_range():
    """The issue's capsule: its reference contour lies behind the crease, the reach bound holds."""
    from _joint_fixtures import capsule_mesh

    from simplex_addon.core.contours import contour_from_plane

    mesh = capsule_mesh()
    face = int(mesh.corner_faces[int(np.argmax(mesh.points[:, 2])), 0])
    j = Joint(
        contour_from_plane(mesh, [0, 0, 0.3], [0, 0, 1]),
        contour_from_plane(mesh, [0, 0, 0.0], [0, 0, 1]),
        face,
        axis_vertices=propose_axis_vertices(
            mesh,
            contour_from_plane(mesh, [0, 0, 0.3], [0, 0, 1]),
            contour_from_plane(mesh, [0, 0, 0.0], [0, 0, 1]),
            face,
            bend=[1, 0, 0],
        ),
    )
    reg = joint_regions(mesh, j)
    assert fold_bound_unknown(mesh, j, reg) == ""
    (lo, hi), _ = fold_free_range(mesh, j, reg, parts=True)
    assert math.radians(30) < hi < math.radians(120) and -math.radians(120) < lo < -math.radians(30)


ARMADILLO = HAND.parent / "armadillo_1k.off"


def test_a_limb_that_widens_beyond_the_crease_is_bounded_by_its_ends_heights():
    """The armadillo subdivided twice (27.6k nodes), tip 6969 as ``bench_joints.py --only limbs``
    builds it: the band's moving rim stands 2.3 times as far beyond the hinge as the crease does
    (the limb widens past the crease). With the crease's height at both ends the bound was 129
    degrees and the tip folded 2 / 11 / 22 nodes at 110 / 115 / 120; with the two ends' own
    heights (``rho_1 + rho_2``) it is 110 for that hinge, and the hinge proposed for it turns to
    115 degrees without a fold."""
    if not ARMADILLO.exists():
        pytest.skip(f"{ARMADILLO} is missing")
    m = trimesh.load(ARMADILLO, process=True, force="mesh")
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    for _ in range(2):
        v, f = trimesh.remesh.subdivide(v, f)
    mesh = from_triangles(v, f)
    p = mesh.points
    moving, ref, face, limits = _tip_layout(mesh, 6969)
    old = Joint(moving, ref, face, axis_vertices=(4616, 10793), limits=limits, name="tip")
    (lo, hi), _ = fold_free_range(mesh, old, parts=True)
    assert math.radians(100) < hi < math.radians(115)
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    rig = JointRig(mesh, [Joint(moving, ref, face, axis_vertices=axis, limits=limits, name="tip")])
    assert rig.fold_free[0][1] > math.radians(120)
    assert joint_report(mesh, p, rig.pose([math.radians(115)]), rig.joints, rig.regions)["n_joint_folded"] == 0


BLUB = HAND.parent / "blub_triangulated.obj"


def test_each_half_of_a_band_bends_by_itself():
    """blub (14.2k nodes), tip 7181 as ``bench_joints.py --only limbs`` builds it. Its reference
    half is short under a high inner skin and its moving half long: the whole band's reach said
    129 degrees, but the crease is held at half the turn, so the halves cannot share it, and with
    that hinge it folded 61 nodes at 110. Section by section, the reference half's skin (its rest
    chord turned against the halfway motion) bounds it at 105.5; it folds none at the bound; the
    hinge proposed for that bound turns to 120 without a fold."""
    if not BLUB.exists():
        pytest.skip(f"{BLUB} is missing")
    from simplex_addon.core.io import load_triangle_mesh

    v, f = load_triangle_mesh(BLUB)
    m = trimesh.Trimesh(v, f, process=True)
    mesh = from_triangles(np.asarray(m.vertices), np.asarray(m.faces))
    p = mesh.points
    moving, ref, face, limits = _tip_layout(mesh, 7181)
    old = JointRig(mesh, [Joint(moving, ref, face, axis_vertices=(13403, 13193), limits=limits, name="tip")])
    hi = old.fold_free[0][1]
    assert math.radians(100) < hi < math.radians(110)
    assert any("too short for its hinge" in x for x in old.warnings)
    assert joint_report(mesh, p, old.pose([hi]), old.joints, old.regions)["n_joint_folded"] == 0
    axis = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
    rig = JointRig(mesh, [Joint(moving, ref, face, axis_vertices=axis, limits=limits, name="tip")])
    assert rig.fold_free[0][1] > math.radians(120) and rig.warnings == []
    assert joint_report(mesh, p, rig.pose([math.radians(120)]), rig.joints, rig.regions)["n_joint_folded"] == 0


def test_a_reference_contour_ahead_of_the_crease_is_bounded_by_its_halves():
    """fertility's tip 739, as ``bench_joints.py --only limbs`` would build it: its reference
    level loops round the body ahead of the crease (the reach says nothing), but section by
    section the reference contour's top lies behind the crease's, and the halves bound the turn.
    The range was "not known" (the chords gave 136 degrees) and the joint folded 23 nodes at 75;
    the halves give 55, and it folds none there."""
    path = HAND.parent / "fertility.off"
    if not path.exists():
        pytest.skip(f"{path} is missing")
    m = trimesh.load(path, process=True, force="mesh")
    mesh = from_triangles(np.asarray(m.vertices), np.asarray(m.faces))
    p = mesh.points
    moving, ref, face, limits = _tip_layout(mesh, 739)
    # the hinge proposed before the halves bounded it
    j = Joint(moving, ref, face, axis_vertices=(3666, 6036), limits=limits, name="tip 739")
    reg = joint_regions(mesh, j)
    assert fold_bound_unknown(mesh, j, reg) == ""
    (lo, hi), (c_lo, c_hi) = fold_free_range(mesh, j, reg, parts=True)
    assert c_hi > math.radians(120)  # the chords alone would allow it
    assert math.radians(45) < hi < math.radians(70)
    rig = JointRig(mesh, [j])
    assert rig.fold_free[0][1] == hi
    assert joint_report(mesh, p, rig.pose([hi]), [j], rig.regions)["n_joint_folded"] == 0
    assert joint_report(mesh, p, rig.pose([math.radians(90)]), [j], rig.regions)["n_joint_folded"] > 0
