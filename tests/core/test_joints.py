"""Articulated joints (the paper's five items): regions, the hinge line, the bisecting crease, no folds."""

from __future__ import annotations

import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from simplex_addon.core import ContourError, ParameterError, from_triangles
from simplex_addon.core.contours import contour_from_plane
from simplex_addon.core.joint_checks import fit_rotation, joint_report, neighbour_normals, plane_normal
from simplex_addon.core.joints import (
    Joint,
    JointRegions,
    JointRig,
    articulation_angle,
    axis_vertices_along,
    fold_free_range,
    joint_bone,
    joint_regions,
    pose_joints,
    propose_axis_vertices,
)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _joint_fixtures import HAND, capsule_mesh  # noqa: E402

R = 0.5


@pytest.fixture(scope="module")
def capsule():
    """A 9,312-node capsule along z (radius 0.5); a joint at z = 0.5, its band 1.2 radii each side."""
    mesh = capsule_mesh()
    moving = contour_from_plane(mesh, [0, 0, 0.5], [0, 0, 1])
    ref = contour_from_plane(mesh, [0, 0, 0.5 - 1.2 * R], [0, 0, 1])
    face = int(mesh.corner_faces[int(np.argmax(mesh.points[:, 2])), 0])  # at the top: the moving side
    return mesh, moving, ref, face


def capsule_joint(capsule, offset=0.5, **kw):
    mesh, moving, ref, face = capsule
    axis = propose_axis_vertices(mesh, moving, ref, face, bend=[1, 0, 0], offset=offset)
    return Joint(moving, ref, face, axis_vertices=axis, **kw)


def test_regions_split_the_mesh_in_three(capsule):
    mesh, moving, ref, face = capsule
    j = capsule_joint(capsule)
    reg = joint_regions(mesh, j)
    z = mesh.points[:, 2]
    assert (z[reg.moving_side] > 0.45).all() and reg.moving_side.sum() > 0.3 * mesh.n_nodes
    assert not reg.moving_side[reg.crease].any() and reg.band[reg.crease].all()
    assert not reg.band[ref.nodes].any()
    assert (reg.weights[reg.crease] == 0.5).all()
    assert (reg.weights[~reg.moving_side & ~reg.band] == 0).all()
    assert (reg.weights[reg.moving_side & ~reg.band] == 1).all()
    w = reg.weights[reg.band]
    assert 0 < w.min() and w.max() < 1
    # the face names the side: a face at the bottom makes the bottom move ... and is refused
    bottom = int(mesh.corner_faces[int(np.argmin(z)), 0])
    with pytest.raises(ContourError, match="reference side"):
        joint_regions(mesh, Joint(moving, ref, bottom, axis_vertices=j.axis_vertices, name="low"))


def test_the_hinge_is_the_line_through_the_two_vertices(capsule):
    """The rigid part turns about the two-vertex line (here off the crease's centre by half a radius)."""
    mesh = capsule[0]
    j = capsule_joint(capsule, offset=0.5)
    reg = joint_regions(mesh, j)
    a, b = (mesh.points[i] for i in j.axis_vertices)
    centre = mesh.points[reg.crease].mean(axis=0)
    u = (b - a) / np.linalg.norm(b - a)
    off = np.linalg.norm(np.cross(centre - a, u))
    assert off > 0.2 * R  # the hinge is not through the centre: the test can tell the two apart
    theta = math.radians(70)
    p = pose_joints(mesh, [j], [theta])
    rigid = reg.moving_side & ~reg.band
    want = Rotation.from_rotvec(theta * u).apply(mesh.points[rigid] - a) + a
    np.testing.assert_allclose(p[rigid], want, atol=1e-12)
    fixed = ~reg.moving_side & ~reg.band
    np.testing.assert_array_equal(p[fixed], mesh.points[fixed])
    # the two vertices stay on the hinge line and the part turned towards the bend (+x)
    assert p[rigid, 0].mean() > mesh.points[rigid, 0].mean() + 0.5


@pytest.mark.parametrize("degrees", [30, 60, 90, 120])
def test_no_folds_and_the_crease_bisects_on_a_capsule(capsule, degrees):
    mesh = capsule[0]
    j = capsule_joint(capsule)
    rig = JointRig(mesh, [j])
    p = rig.pose([math.radians(degrees)])
    rep = joint_report(mesh, mesh.points, p, [j], rig.regions)
    assert rep["n_folded"] == 0
    assert rep["turn_deg"][0] == pytest.approx(degrees, abs=0.05)  # fitted from positions
    assert rep["bisection_deg"][0] < 0.5
    # the band stays smooth (rest: a few degrees); its joins to the rigid parts kink: the Laplacian
    # solve is continuous there, not smooth (measured 54 degrees at 90, 80 at 120)
    assert rep["roughness_deg"] < (30.0 if degrees <= 90 else 60.0)
    assert rep["join_roughness_deg"] < (60.0 if degrees <= 90 else 90.0)


def test_the_fold_check_sees_folds(capsule):
    """The same joint with a short band and the hinge through the centre folds at 120 degrees."""
    mesh, moving, _, face = capsule
    short = contour_from_plane(mesh, [0, 0, 0.5 - 0.6 * R], [0, 0, 1])
    axis = propose_axis_vertices(mesh, moving, short, face, bend=[1, 0, 0], offset=0.0)
    j = Joint(moving, short, face, axis_vertices=axis)
    rig = JointRig(mesh, [j], relax="none")
    rep = joint_report(mesh, mesh.points, rig.pose([math.radians(120)]), [j], rig.regions)
    assert rep["n_folded"] > 50
    # two neighbours of a node swapped: its neighbour triangle turns over, one fold far from the joint
    p = mesh.points.copy()
    k = int(np.argmin(np.abs(mesh.points[:, 2] + 1.5)))
    n1, n2 = mesh.neighbors[k, :2]
    p[[n1, n2]] = p[[n2, n1]]
    rep = joint_report(mesh, mesh.points, p, [j], rig.regions)
    assert rep["folded"][k] and 1 <= rep["n_folded"] <= 10


def test_bisection_error_is_measured_not_assumed(capsule):
    """Turn the crease by a third instead of a half: the check reports the difference."""
    mesh = capsule[0]
    j = capsule_joint(capsule)
    rig = JointRig(mesh, [j], relax="none")
    theta = math.radians(60)
    p = rig.pose([theta])
    reg = rig.regions[0]
    a = p[j.axis_vertices[0]]
    u = p[j.axis_vertices[1]] - a
    u /= np.linalg.norm(u)
    q = p.copy()
    q[reg.crease] = Rotation.from_rotvec(-theta / 6 * u).apply(p[reg.crease] - a) + a
    rep = joint_report(mesh, mesh.points, q, [j], rig.regions)
    assert rep["bisection_deg"][0] == pytest.approx(10.0, abs=0.5)


def test_articulation_angle_as_the_paper_measures_it(capsule):
    mesh = capsule[0]
    j = capsule_joint(capsule, offset=0.0)
    rest = articulation_angle(mesh, j)
    assert math.degrees(rest) == pytest.approx(180.0, abs=3.0)  # a straight limb (the face a hair off the axis)
    p = pose_joints(mesh, [j], [math.radians(60)], relax="none")
    # the face turned by 60 degrees about a hinge through (nearly) the crease's centre (the blend
    # keeps the crease's centre on the hinge; the Laplacian solve lets it slide into the bend)
    assert math.degrees(articulation_angle(mesh, j, p)) == pytest.approx(120.0, abs=3.0)


def test_limits_clamp_and_relax_kinds(capsule):
    mesh = capsule[0]
    j = capsule_joint(capsule, limits=(-0.2, 0.5))
    rig = JointRig(mesh, [j], relax="none")
    np.testing.assert_array_equal(rig.pose([2.0]), rig.pose([0.5]))
    assert not np.array_equal(rig.pose([2.0], clamp=False), rig.pose([0.5]))
    with pytest.raises(ParameterError, match="limits"):
        capsule_joint(capsule, limits=(1.0, -1.0))
    with pytest.raises(ParameterError, match="relax must be one of"):
        JointRig(mesh, [j], relax="springs")
    # the paper's kernel relaxes the band (nodes move off the blend) and leaves the rest alone
    reg = rig.regions[0]
    blend = rig.pose([0.5])
    paper = JointRig(mesh, [j], relax="paper", relax_steps=20).pose([0.5])
    assert np.abs(paper[reg.band] - blend[reg.band]).max() > 1e-6
    np.testing.assert_array_equal(paper[~reg.band], blend[~reg.band])


def test_bilaplacian_holds_the_crease_where_it_bisects(capsule):
    mesh = capsule[0]
    j = capsule_joint(capsule)
    rig = JointRig(mesh, [j], relax="bilaplacian")
    theta = math.radians(90)
    p = rig.pose([theta])
    reg = rig.regions[0]
    a = mesh.points[j.axis_vertices[0]]
    u = mesh.points[j.axis_vertices[1]] - a
    u /= np.linalg.norm(u)
    want = Rotation.from_rotvec(0.5 * theta * u).apply(mesh.points[reg.crease] - a) + a
    np.testing.assert_allclose(p[reg.crease], want, atol=1e-12)
    rep = joint_report(mesh, mesh.points, p, [j], rig.regions)
    assert rep["n_folded"] == 0 and rep["bisection_deg"][0] < 1e-5
    blend = JointRig(mesh, [j], relax="none").pose([theta])
    assert np.abs(p[reg.band] - blend[reg.band]).max() > 1e-3  # the band was solved for


def test_tangent_condition_holds_the_rings_by_the_crease(capsule):
    mesh = capsule[0]
    j = capsule_joint(capsule, tangent=True)
    rig = JointRig(mesh, [j])
    reg = rig.regions[0]
    assert reg.held.sum() > len(reg.crease)
    theta = math.radians(60)
    p = rig.pose([theta])
    a = mesh.points[j.axis_vertices[0]]
    u = mesh.points[j.axis_vertices[1]] - a
    u /= np.linalg.norm(u)
    want = Rotation.from_rotvec(0.5 * theta * u).apply(mesh.points[reg.held] - a) + a
    np.testing.assert_allclose(p[reg.held], want, atol=1e-12)  # the rings turn with the crease, rigidly
    free = JointRig(mesh, [capsule_joint(capsule)]).pose([theta])
    assert np.abs(free[reg.held] - p[reg.held]).max() > 1e-4


def test_a_chain_adds_its_angles_in_any_order(capsule):
    mesh, moving, ref, face = capsule
    j = capsule_joint(capsule, offset=0.0)
    m2 = contour_from_plane(mesh, [0, 0, 1.6], [0, 0, 1])
    r2 = contour_from_plane(mesh, [0, 0, 1.25], [0, 0, 1])
    k = Joint(m2, r2, face, axis_vertices=propose_axis_vertices(mesh, m2, r2, face, bend=[1, 0, 0]), name="k")
    tip = int(np.argmax(mesh.points[:, 2]))
    both = pose_joints(mesh, [k, j], [0.5, 0.4], relax="none")  # listed distal first: ordered by the rig
    before = mesh.points[tip] - mesh.points[m2.nodes].mean(axis=0)
    after = both[tip] - both[m2.nodes].mean(axis=0)
    turned = np.arccos(before @ after / np.linalg.norm(before) / np.linalg.norm(after))
    assert turned == pytest.approx(0.9, abs=5e-3)  # the two hinges are a hair off parallel (polygon vertices)
    rig = JointRig(mesh, [k, j])
    assert rig.order == [1, 0]


def test_old_joints_still_load_with_a_warning(capsule):
    mesh, moving, ref, _ = capsule
    pm = mesh.points[moving.nodes]
    axis = (int(moving.nodes[np.argmin(pm[:, 1])]), int(moving.nodes[np.argmax(pm[:, 1])]))
    with pytest.warns(DeprecationWarning, match="deprecated"):
        old = Joint(moving, ref, axis, "knuckle")
    assert old.axis_vertices == axis and old.axis_nodes == axis and old.name == "knuckle" and old.face is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = Joint(moving, ref, None, axis_vertices=axis, name="knuckle")
    np.testing.assert_array_equal(pose_joints(mesh, [old], [0.7]), pose_joints(mesh, [new], [0.7]))
    np.testing.assert_array_equal(pose_joints(mesh, [old], [0.0]), mesh.points)


def test_refusals(capsule):
    mesh, moving, ref, face = capsule
    j = capsule_joint(capsule)
    with pytest.raises(ParameterError, match="2 joints but 1 angles"):
        pose_joints(mesh, [j, j], [0.1, 0.2][:1])
    with pytest.raises(ParameterError, match="finite"):
        pose_joints(mesh, [j], [np.nan])
    with pytest.raises(ParameterError, match="two different nodes"):
        joint_regions(mesh, Joint(moving, ref, face, axis_vertices=(3, 3), name="bad"))
    with pytest.raises(ParameterError, match="two node indices"):
        Joint(moving, ref, face, axis_vertices=(3,), name="bad")
    with pytest.raises(ParameterError, match="not a face of the mesh"):
        joint_regions(mesh, Joint(moving, ref, 10**6, axis_vertices=j.axis_vertices))
    with pytest.raises(ContourError, match="share nodes"):
        joint_regions(mesh, Joint(moving, moving, face, axis_vertices=j.axis_vertices, name="same"))
    a = trimesh.creation.icosphere(subdivisions=2)
    two = from_triangles(
        np.vstack([a.vertices, a.vertices + [3, 0, 0]]), np.vstack([a.faces, a.faces + len(a.vertices)])
    )
    m0 = contour_from_plane(two, [0, 0, 0], [0, 0, 1], near=[0, 0, 0])
    m1 = contour_from_plane(two, [3, 0, 0], [0, 0, 1], near=[3, 0, 0])
    with pytest.raises(ContourError, match="three parts"):
        joint_regions(two, Joint(m0, m1, None, axis_vertices=(int(m0.nodes[0]), int(m0.nodes[5])), name="apart"))
    with pytest.raises(ParameterError, match="normal"):
        axis_vertices_along(mesh.points, moving, [0, 0, 1])


def test_axis_from_a_direction_follows_it(capsule):
    """A bone's roll turns the hinge: the two vertices picked along any direction across the contour."""
    mesh, moving, _, _ = capsule
    for deg in (0, 30, 90, 135):
        d = np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg)), 0.0])
        a, b = axis_vertices_along(mesh.points, moving, d)
        u = mesh.points[b] - mesh.points[a]
        assert u @ d / np.linalg.norm(u) > math.cos(math.radians(6))


def test_bone_sits_on_the_crease_along_the_moving_part(capsule):
    mesh = capsule[0]
    j = capsule_joint(capsule, offset=0.0)
    head, tail, x_axis = joint_bone(mesh, j)
    np.testing.assert_allclose(head, mesh.points[j.moving.nodes].mean(axis=0))
    bone = (tail - head) / np.linalg.norm(tail - head)
    assert bone[2] > 0.99 and abs(bone @ x_axis) < 1e-12 and abs(np.linalg.norm(x_axis) - 1) < 1e-12
    assert abs(x_axis[1]) > 0.99


def test_fit_rotation_and_plane_normal_known_answers():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(30, 3))
    rot = Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix()
    np.testing.assert_allclose(fit_rotation(pts, pts @ rot.T + 5.0), rot, atol=1e-12)
    t = np.linspace(0, 2 * np.pi, 13)[:-1]
    ring = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=1)
    np.testing.assert_allclose(plane_normal(ring, np.arange(12)), [0, 0, 1], atol=1e-12)


def test_a_hinge_is_proposed_on_a_round_limb_without_a_bend(capsule):
    """A circular crease has no thinner way: any direction across it will do, never along the limb."""
    mesh, moving, ref, face = capsule
    a, b = propose_axis_vertices(mesh, moving, ref, face)
    u = mesh.points[b] - mesh.points[a]
    assert a != b and abs(u[2]) < 0.2 * np.linalg.norm(u) and np.linalg.norm(u) > 0.8  # across the 0.5 radius


def _dihedral_bisection_deg(p0, p, crease, reference, far_ring):
    """How much more the crease's plane turned from one side's ring than from the other's (degrees).

    From the three rings' planes alone (Newell normals of the positions): the change of the angle
    between the crease and the reference contour minus that between the crease and the band's far
    ring; 0 when the crease bisects.
    """

    def angles(q):
        c, r, f = (plane_normal(q, x) for x in (crease, reference, far_ring))
        return [math.degrees(math.acos(np.clip(abs(c @ y), -1.0, 1.0))) for y in (r, f)]

    (r0, f0), (r1, f1) = angles(p0), angles(p)
    return abs((r1 - r0) - (f1 - f0))


def _far_ring(mesh, reg):
    """The second ring past the band on the moving side (rigid: the first may be smoothed where the
    band's edge crumples), ordered round the limb."""
    nb = np.asarray(mesh.neighbors)
    first = ~reg.band & reg.moving_side & reg.band[nb].any(axis=1)
    ring = np.flatnonzero(~reg.band & ~first & reg.moving_side & first[nb].any(axis=1))
    c = mesh.points[ring].mean(axis=0)
    n = plane_normal(mesh.points, reg.crease)
    x = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    y = np.cross(n, x)
    q = mesh.points[ring] - c
    return ring[np.argsort(np.arctan2(q @ y, q @ x))]


@pytest.mark.parametrize("degrees", [30, 60, 90, 120])
def test_the_crease_bisects_measured_from_the_rings(capsule, degrees):
    """The crease's plane makes equal angles with the reference contour's and the band's far ring's
    (their planes fitted from positions, not the rotation the rig applied), and nothing folds."""
    mesh = capsule[0]
    j = capsule_joint(capsule)
    rig = JointRig(mesh, [j])
    reg = rig.regions[0]
    far = _far_ring(mesh, reg)
    p = rig.pose([math.radians(degrees)])
    assert _dihedral_bisection_deg(mesh.points, p, reg.crease, j.reference.nodes, far) < 0.5
    rep = joint_report(mesh, mesh.points, p, [j], rig.regions)
    assert rep["n_folded"] == 0 and rep["bisection_deg"][0] < 0.5


def test_the_fold_bound_of_the_issues_capsule(capsule):
    """Band 0.6 radius each side, hinge through the centre: the skin's line from the still end to the
    turned one runs backwards past 2 atan(0.6) = 62 degrees, so no relaxation can avoid folds there;
    the rig says so, and below the bound it does not fold."""
    mesh, moving, _, face = capsule
    short = contour_from_plane(mesh, [0, 0, 0.5 - 0.6 * R], [0, 0, 1])
    axis = propose_axis_vertices(mesh, moving, short, face, bend=[1, 0, 0], offset=0.0)
    j = Joint(moving, short, face, axis_vertices=axis, name="short")
    lo, hi = fold_free_range(mesh, j)
    assert 50 < math.degrees(hi) < 62 and 50 < -math.degrees(lo) < 62  # symmetric: the hinge at the centre
    rig = JointRig(mesh, [j])
    assert len(rig.warnings) == 1 and "'short' folds past" in rig.warnings[0]
    for kind in ("plane", "laplacian", "none"):
        rig = JointRig(mesh, [j], relax=kind)
        below = joint_report(mesh, mesh.points, rig.pose([0.75 * hi]), [j], rig.regions)
        above = joint_report(mesh, mesh.points, rig.pose([math.radians(90)]), [j], rig.regions)
        assert below["n_folded"] == 0 and above["n_folded"] > 50, kind
    # the hinge half a radius towards the bend, band 1.2 radii: the bound is past 120 degrees
    # (bending the other way its skin is 1.5 radii past the hinge: the bound is 79 degrees there)
    lo, hi = (math.degrees(x) for x in fold_free_range(mesh, capsule_joint(capsule)))
    assert hi > 125 and -85 < lo < -70
    assert JointRig(mesh, [capsule_joint(capsule, limits=(-1.0, math.radians(120)))]).warnings == []
    # -79 by the limb's reach, -78 by its chords (the crease is not halfway along this band)
    said = JointRig(mesh, [capsule_joint(capsule)]).warnings[0]
    assert any(f"past -{d} / " in said for d in (78, 79)) and "its limits are -120 / 120 deg" in said


@pytest.fixture(scope="module")
def hand_rig():
    if not HAND.exists():
        pytest.skip(f"{HAND} is missing")
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
    import hand

    mesh = hand.hand_mesh()
    joints, _ = hand.hand_joints(mesh)
    flex = np.array([j.name.split(".")[1] != "abduct" and not j.name.startswith("thumb") for j in joints])
    return mesh, joints, flex, JointRig(mesh, joints)


@pytest.mark.parametrize("degrees", [30, 60, 90, "fist"])
def test_the_hands_creases_bisect_without_folds(hand_rig, degrees):
    """hand_surface.off, the twelve finger flexion joints at once (or the example's fist, 85/100/70
    degrees): no fold, and each crease within 1.5 degrees of bisecting (the free Laplacian solve was
    5-14 degrees off here, and folded 6 nodes at 90 degrees and 5 in the fist)."""
    mesh, joints, flex, rig = hand_rig
    if degrees == "fist":
        import hand

        angles = hand.pose_angles(joints, "fist")
    else:
        angles = np.where(flex, math.radians(degrees), 0.0)
    p = rig.pose(angles)
    rep = joint_report(mesh, mesh.points, p, joints, rig.regions)
    assert rep["n_folded"] == 0
    assert max(b for b, f in zip(rep["bisection_deg"], flex) if f) < 1.5
    free = JointRig(mesh, joints, relax="laplacian", regions=rig.regions)
    loose = joint_report(mesh, mesh.points, free.pose(angles), joints, rig.regions)
    assert max(loose["bisection_deg"]) > 3.0  # the measure can tell the two apart


def test_the_hands_fold_bounds_name_the_short_bands(hand_rig):
    """With the hinges 0.9 radius towards the palm, some end joints' bands must fold before their limits
    (their bound is below 100 degrees); proposed for the limits, the hinge moves towards the palm until
    the bound covers them, and the rig has no warning."""
    import hand

    mesh, joints, flex, rig = hand_rig
    assert rig.warnings == [] and all(
        lo < j.limits[0] and j.limits[1] < hi for j, (lo, hi) in zip(joints, rig.fold_free)
    )
    short = []
    for j in joints:
        if j.name.startswith("thumb") or not j.name.endswith(("middle", "end")):
            continue
        plain = propose_axis_vertices(mesh, j.moving, j.reference, j.face, bend=hand.PALM, offset=hand.HINGE_SHIFT)
        k = Joint(j.moving, j.reference, j.face, axis_vertices=plain, limits=j.limits, name=j.name)
        if fold_free_range(mesh, k)[1] < j.limits[1]:
            short.append(j.name)
            assert JointRig(mesh, [k]).warnings and f"{j.name!r} folds past" in JointRig(mesh, [k]).warnings[0]
    assert short  # ring.end, little.middle and little.end when measured


def test_axis_vertices_anywhere_on_the_mesh(capsule):
    """The paper's two vertices need not lie on the crease: the rigid part turns about their line."""
    mesh, moving, ref, face = capsule
    p0 = mesh.points
    a = int(np.argmin(np.linalg.norm(p0 - [0.3, 0.4, 0.2], axis=1)))  # in the band, off both contours
    b = int(np.argmin(np.linalg.norm(p0 - [0.3, -0.4, 0.3], axis=1)))
    assert a not in moving.nodes and b not in moving.nodes
    j = Joint(moving, ref, face, axis_vertices=(a, b))
    reg = joint_regions(mesh, j)
    theta = math.radians(50)
    p = pose_joints(mesh, [j], [theta])
    u = (p0[b] - p0[a]) / np.linalg.norm(p0[b] - p0[a])
    rigid = reg.moving_side & ~reg.band
    rigid &= ~reg.band[mesh.neighbors].any(axis=1)  # (the ring next to the band may be untangled)
    want = Rotation.from_rotvec(theta * u).apply(p0[rigid] - p0[a]) + p0[a]
    np.testing.assert_allclose(p[rigid], want, atol=1e-12)
    rep = joint_report(mesh, p0, p, [j], [reg])
    assert rep["n_folded"] == 0 and rep["bisection_deg"][0] < 0.5


def test_a_hinge_another_joint_would_bend_is_refused(capsule):
    mesh, moving, ref, face = capsule
    j = capsule_joint(capsule, offset=0.0)
    m2 = contour_from_plane(mesh, [0, 0, 1.6], [0, 0, 1])
    r2 = contour_from_plane(mesh, [0, 0, 1.25], [0, 0, 1])
    p0 = mesh.points
    up = int(np.argmin(np.linalg.norm(p0 - [0.0, 0.5, 1.4], axis=1)))  # turned rigidly by j
    low = int(np.argmin(np.linalg.norm(p0 - [0.0, -0.5, -0.5], axis=1)))  # below j: holds still
    k = Joint(m2, r2, face, axis_vertices=(up, low), name="k")
    with pytest.raises(ParameterError, match="'k'.*moved apart by joint 'joint'.*one rigid part"):
        JointRig(mesh, [j, k])
    JointRig(mesh, [k])  # alone, any two vertices will do


def test_the_kink_is_measured_from_the_rigid_parts(capsule):
    """0 at rest and under a rigid motion of everything; the blend meets its rigid parts at a kink."""
    mesh = capsule[0]
    j = capsule_joint(capsule)
    reg = joint_regions(mesh, j)
    assert joint_report(mesh, mesh.points, mesh.points, [j], [reg])["kink_deg"][0] < 1e-5
    turned = Rotation.from_rotvec([0.3, -0.2, 0.5]).apply(mesh.points) + [1.0, 2.0, 3.0]
    assert joint_report(mesh, mesh.points, turned, [j], [reg])["kink_deg"][0] < 1e-5
    blend = JointRig(mesh, [j], relax="none", regions=[reg]).pose([math.radians(90)])
    assert joint_report(mesh, mesh.points, blend, [j], [reg])["kink_deg"][0] > 30.0


@pytest.mark.parametrize("degrees", [30, 60, 90, 120])
def test_smooth_joins_on_a_capsule(capsule, degrees):
    """The default relaxation meets the rigid parts with continuous tangents: the kink at the band's
    junctions stays within about a seventh of the turn (measured 2.0 / 5.4 / 9.2 / 13.0 degrees at
    30 / 60 / 90 / 120), where the bisecting-plane solve alone kinks by 17 / 37 / 67 / 124; no fold,
    and the crease still bisects."""
    mesh = capsule[0]
    j = capsule_joint(capsule)
    rig = JointRig(mesh, [j])
    assert rig.relax == "smooth"
    rep = joint_report(mesh, mesh.points, rig.pose([math.radians(degrees)]), [j], rig.regions)
    assert rep["n_folded"] == 0 and rep["bisection_deg"][0] < 0.5
    assert rep["kink_deg"][0] < 0.15 * degrees + 1.0
    plane = JointRig(mesh, [j], relax="plane", regions=rig.regions)
    kinked = joint_report(mesh, mesh.points, plane.pose([math.radians(degrees)]), [j], rig.regions)
    assert kinked["kink_deg"][0] > 0.4 * degrees


@pytest.mark.parametrize("pose", [120, "limits"])
def test_the_hand_past_ninety_degrees(hand_rig, pose):
    """The twelve finger flexion joints at 120 degrees at once, or each at its upper limit (100 / 120 /
    100): no folded node, the creases within 2 degrees of bisecting. Without the untangling of what
    the repair leaves (crease nodes and their neighbours on bands three rings wide) 3 and 2 nodes
    stayed folded, and the bisecting-plane solve folded 30 and 10. The untangling slides creases only
    within their planes: the bisection does not change."""
    mesh, joints, flex, rig = hand_rig
    angles = np.where(flex, math.radians(120), 0.0) if pose == 120 else np.where(flex, 10.0, 0.0)
    rep = joint_report(mesh, mesh.points, rig.pose(angles, clamp=pose != 120), joints, rig.regions)
    assert rep["n_joint_folded"] == 0
    assert max(b for b, f in zip(rep["bisection_deg"], flex) if f) < 2.0
    tangled = JointRig(mesh, joints, regions=rig.regions, untangle=False)
    before = joint_report(mesh, mesh.points, tangled.pose(angles, clamp=pose != 120), joints, rig.regions)
    # the untangling is what clears them (2 at the limits before middle.middle's hinge moved by a
    # node, when the reference half got its own bound: 1 now)
    assert before["n_joint_folded"] >= 1
    assert np.allclose(before["bisection_deg"], rep["bisection_deg"], atol=0.1)
    plane = JointRig(mesh, joints, relax="plane", regions=rig.regions)
    old = joint_report(mesh, mesh.points, plane.pose(angles, clamp=pose != 120), joints, rig.regions)
    assert old["n_joint_folded"] >= 5  # 9 at the limits (10 before middle.middle's hinge moved a node)


def test_folds_at_rest_are_not_the_joints(capsule):
    """A mesh folded at rest (a node pushed through the surface turns its neighbours' triangles
    over): those nodes are reported as folded at rest and not counted against the joint."""
    mesh = capsule[0]
    j = capsule_joint(capsule)
    reg = joint_regions(mesh, j)
    rest = mesh.points.copy()
    k = int(np.argmin(np.abs(rest[:, 2] + 1.5) + np.abs(rest[:, 0] - R)))
    rest[k] -= 1.5 * R * np.array([1.0, 0.0, 0.0])  # through the axis and out the other side's skin
    rep = joint_report(mesh, rest, rest, [j], [reg])
    assert rep["n_rest_folded"] >= 1 and rep["n_folded"] == rep["n_rest_folded"]
    assert rep["n_joint_folded"] == 0
    turned = Rotation.from_rotvec([0.0, 0.4, 0.0]).apply(rest)
    rep = joint_report(mesh, rest, turned, [j], [reg])
    assert rep["n_joint_folded"] == 0 and rep["n_rest_folded"] >= 1


def test_an_island_between_bands_moves_with_its_surroundings(capsule):
    """A rigid part of one node (a band enclosing it, as decimated meshes leave between two bands)
    cannot fix a rotation alone: it is fitted with the ring round it, so a rigid turn of the whole
    mesh folds nothing (fitted alone it kept the rest orientation and came out folded)."""
    mesh = capsule[0]
    j = capsule_joint(capsule)
    reg = joint_regions(mesh, j)
    nb = np.asarray(mesh.neighbors)
    k = int(np.argmin(np.abs(mesh.points[:, 2] + 1.5)))
    ring = np.zeros(mesh.n_nodes, dtype=bool)
    ring[nb[k]] = True
    ring[nb[nb[k]].ravel()] = True
    ring[k] = False
    island = JointRegions(reg.moving_side, reg.crease, reg.band | ring, reg.weights, reg.held)
    turned = Rotation.from_rotvec([0.0, 2.0, 0.0]).apply(mesh.points)  # 115 degrees
    rep = joint_report(mesh, mesh.points, turned, [j], [island])
    assert not rep["folded"][k] and rep["n_folded"] == 0


def test_the_untangling_clears_a_short_band_and_keeps_the_crease(capsule):
    """The issue's capsule layout (band 0.6 radius each side, hinge through the centre) at 60 degrees,
    just past its fold bound (58): the relaxation and the membrane repair leave 12 nodes folded; the
    untangling (a barrier on the nearby normals, creases sliding only within their planes) clears
    them, and the crease bisects as before. Where nothing is left to clear (the long band), it
    changes nothing."""
    mesh, moving, _, face = capsule
    ref = contour_from_plane(mesh, [0, 0, 0.5 - 0.6 * R], [0, 0, 1])
    j = Joint(moving, ref, face, axis_vertices=propose_axis_vertices(mesh, moving, ref, face, bend=[1, 0, 0]))
    rig = JointRig(mesh, [j])
    tangled = JointRig(mesh, [j], regions=rig.regions, untangle=False)
    a = [math.radians(60)]
    rep = joint_report(mesh, mesh.points, rig.pose(a), [j], rig.regions)
    before = joint_report(mesh, mesh.points, tangled.pose(a), [j], rig.regions)
    assert before["n_joint_folded"] >= 5 and rep["n_joint_folded"] == 0
    assert rep["bisection_deg"][0] < 0.05 and abs(rep["bisection_deg"][0] - before["bisection_deg"][0]) < 0.05
    long = capsule_joint(capsule)
    a, b = JointRig(mesh, [long]), JointRig(mesh, [long], untangle=False)
    assert np.array_equal(a.pose([math.radians(90)]), b.pose([math.radians(90)]))


def test_bands_whose_inputs_hold_are_not_tested_again(hand_rig):
    """Live posing of one bone: the bands no turned joint reaches keep the surface they cleared at
    the previous pose without being tested again, and the result is the same to the bit as a fresh
    rig's (the candidates of a band whose inputs hold are the same)."""
    mesh, joints, flex, rig = hand_rig
    import hand

    base = hand.pose_angles(joints, "grasp")
    k = [j.name for j in joints].index("index.middle")
    cached = JointRig(mesh, joints, regions=rig.regions)
    tested = []
    real = cached._rows_against

    def counting(points, expected, sel=None):
        tested.append(len(cached._smooth["rows"]) if sel is None else len(sel))
        return real(points, expected, sel)

    cached._rows_against = counting
    cached.pose(base)
    first = sum(tested)
    for step in (0.1, 0.2, 0.3):
        angles = base.copy()
        angles[k] += step
        tested.clear()
        fresh = JointRig(mesh, joints, regions=rig.regions)
        assert np.array_equal(cached.pose(angles), fresh.pose(angles))
        assert sum(tested) < 0.5 * first  # the other fingers' bands are not tested again


def test_the_untangling_runs_until_the_crumple_clears(hand_rig, monkeypatch):
    """hand_surface.off at its limits, a node beside index.middle's crease pushed in by twice its
    edges (two rows turned against), the descent's steps ten times shorter than the default (as a
    band of many more rings needs: the 80k-node hand's index.middle cleared at step 79): the
    untangling runs until no row is turned against. A fixed count of 60 steps left one (and the
    80k hand folded one node at its limits)."""
    from simplex_addon.core import joints as joints_module

    mesh, joints, flex, rig = hand_rig
    angles = rig.clamp(np.where(flex, 10.0, 0.0))
    p = rig.pose(angles)
    expected, axes = rig.last_expected, rig.last_axes
    sm, nb = rig._smooth, np.asarray(mesh.neighbors)
    reg = rig.regions[[j.name for j in joints].index("index.middle")]
    beside = np.setdiff1d(np.unique(nb[reg.crease].ravel()), reg.crease)
    beside = beside[reg.band[beside] & sm["slide"][beside]]
    x = int(beside[np.argmax(p[beside] @ (-expected[sm["row_of"][beside]]).sum(axis=0))])
    q = p.copy()
    q[x] -= 2.0 * np.linalg.norm(q[nb[x]] - q[x], axis=1).mean() * expected[sm["row_of"][x]]
    rows = np.flatnonzero(sm["row_comp"] >= 0)
    assert rig._rows_against(q, expected, rows).sum() == 2
    monkeypatch.setattr(joints_module, "UNTANGLE_ROW_STEP", 0.01)
    assert rig._untangle_rows(q, expected, angles, axes) == 0
    assert joint_report(mesh, mesh.points, q, joints, rig.regions)["n_joint_folded"] == 0


def test_past_its_bound_a_band_turns_against_the_half_turn_without_crumpling(capsule):
    """The issue's capsule (band 0.6 radius each side, hinge through the centre) at 120 degrees, twice
    its fold bound: the band must turn against the half turn somewhere, but no node's normal turns
    against its neighbours' (the purely local test, which needs no region); 30 did before the
    untangling of crumples alone, with as many nodes against the half turn either way."""
    mesh, moving, _, face = capsule
    short = contour_from_plane(mesh, [0, 0, 0.5 - 0.6 * R], [0, 0, 1])
    axis = propose_axis_vertices(mesh, moving, short, face, bend=[1, 0, 0], offset=0.0)
    j = Joint(moving, short, face, axis_vertices=axis, name="short")
    rig = JointRig(mesh, [j])
    rep = joint_report(mesh, mesh.points, rig.pose([math.radians(120)]), [j], rig.regions)
    assert rep["n_joint_folded"] > 50  # past the bound
    nrm = neighbour_normals(rig.pose([math.radians(120)]), mesh.neighbors)
    local = np.einsum("ij,ij->i", nrm, nrm[mesh.neighbors].mean(axis=1)) < 0
    assert not (local & ~rep["rest_folded"]).any()
    assert rep["n_joint_folded"] <= 190


def test_past_its_bound_a_finger_joint_does_not_crumple(hand_rig):
    """hand_surface.off, little.abduct turned alone to 90 degrees (its fold bound is 50, its limit
    30): its band turns against the half turn, but no node's normal against its neighbours'
    (12 did, and 50 nodes were folded against 44, before the second untangling)."""
    mesh, joints, flex, rig = hand_rig
    k = [j.name for j in joints].index("little.abduct")
    assert math.degrees(rig.fold_free[k][1]) < 60
    angles = np.zeros(len(joints))
    angles[k] = math.radians(90)
    p = rig.pose(angles, clamp=False)
    rep = joint_report(mesh, mesh.points, p, joints, rig.regions)
    nrm = neighbour_normals(p, mesh.neighbors)
    local = (np.einsum("ij,ij->i", nrm, nrm[mesh.neighbors].mean(axis=1)) < 0) & ~rep["rest_folded"]
    assert 0 < rep["n_joint_folded"] <= 44 and not local.any()


SPOT = HAND.parent / "spot_triangulated.obj"


def test_a_reference_rim_past_the_crease_bounds_the_turn_on_spots_hind_leg():
    """spot's hind leg, as ``bench_joints.py --only limbs`` builds it: the crease at 0.3 of the hoof's
    geodesic distance from the body, the reference contour a level of that distance 1.2 leg radii
    further, which on this short, conical leg reaches round the leg's side past the crease's plane
    (up to a radius beyond it). ``fold_free_range`` said 127 degrees while the leg folded 8 nodes
    at 90 and 46 at 120: the turn is bounded by the chords from the crease to that rim, which must
    turn back past it. Every turn within the bound (the proposed hinge) is fold-free, and the crease
    moved further along the leg turns to 120 degrees without a fold."""
    if not SPOT.exists():
        pytest.skip(f"{SPOT} is missing")
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    from simplex_addon.core.contours import contour_from_level
    from simplex_addon.core.io import load_triangle_mesh

    v, f = load_triangle_mesh(SPOT)
    m = trimesh.Trimesh(v, f, process=True)
    mesh = from_triangles(*trimesh.remesh.subdivide(np.asarray(m.vertices), np.asarray(m.faces)))
    p, e = mesh.points, mesh.edges
    w = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    graph = csr_matrix((w, (e[:, 0], e[:, 1])), shape=(mesh.n_nodes,) * 2)

    def geodesic(source):
        return dijkstra(graph, directed=False, indices=[int(source)], min_only=True)

    body = int(np.argmin(np.linalg.norm(p - p.mean(axis=0), axis=1)))
    hoof = 7619  # a hind hoof: the farthest node from the body within 8 rings
    nb = np.asarray(mesh.neighbors)
    g_body = geodesic(body)
    assert g_body[hoof] >= g_body[nb[hoof]].max()
    g, s = geodesic(hoof), 0.3 * g_body[hoof]

    def loop(at):
        return contour_from_level(mesh, g - at, near=p[np.abs(g - at) < 2 * w.mean()].mean(axis=0))

    def leg_rig(at):
        moving = loop(at)
        q = p[moving.nodes]
        radius = float(np.linalg.norm(q - q.mean(axis=0), axis=1).mean())
        ref = loop(at + 1.2 * radius)
        face = int(mesh.corner_faces[hoof, 0])
        limits = (-math.radians(10), math.radians(120))
        axis = propose_axis_vertices(mesh, moving, ref, face, limits=limits)
        return JointRig(mesh, [Joint(moving, ref, face, axis_vertices=axis, limits=limits, name="hind")])

    rig = leg_rig(s)
    hi = rig.fold_free[0][1]
    assert math.radians(60) < hi < math.radians(90)
    assert "reaches past the crease" in rig.warnings[0]
    within = joint_report(mesh, p, rig.pose([hi - math.radians(1)]), rig.joints, rig.regions)
    past = joint_report(mesh, p, rig.pose([math.radians(90)]), rig.joints, rig.regions)
    assert within["n_joint_folded"] == 0 and past["n_joint_folded"] > 0
    # the remedy it names: the crease further along the leg (below the udder) turns to 120 fold-free
    rig = leg_rig(0.2 * g_body[hoof])
    assert rig.warnings == [] and rig.fold_free[0][1] > math.radians(120)
    assert joint_report(mesh, p, rig.pose([math.radians(120)]), rig.joints, rig.regions)["n_joint_folded"] == 0
