"""Articulated joints: regions cut by contours, the turn, the bisecting crease, the relaxed band."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from simplex_addon.core import ContourError, Joint, ParameterError, from_triangles, joint_regions, pose_joints
from simplex_addon.core.contours import contour_from_plane


@pytest.fixture(scope="module")
def finger():
    """A capsule along z (radius 0.5, 5 long) with two joints: z = 0 (reference z = -0.6) and z = 1.2."""
    cap = trimesh.creation.capsule(height=4.0, radius=0.5, count=[24, 24])
    v, f = trimesh.remesh.subdivide_to_size(cap.vertices, cap.faces, max_edge=0.2)
    m = trimesh.Trimesh(v, f, process=True)
    mesh = from_triangles(m.vertices, m.faces)

    def joint(z_moving, z_reference, name):
        moving = contour_from_plane(mesh, [0, 0, z_moving], [0, 0, 1])
        ref = contour_from_plane(mesh, [0, 0, z_reference], [0, 0, 1])
        pm = mesh.points[moving.nodes]
        axis = (int(moving.nodes[np.argmin(pm[:, 1])]), int(moving.nodes[np.argmax(pm[:, 1])]))  # along +y
        return Joint(moving, ref, axis, name)

    return mesh, joint(0.0, -0.6, "knuckle"), joint(1.2, 0.7, "middle")


def crease_normal(p, nodes):
    c = p[nodes].mean(axis=0)
    n = np.cross(p[nodes] - c, np.roll(p[nodes], -1, axis=0) - c).sum(axis=0)
    return n / np.linalg.norm(n)


def test_regions_split_the_mesh_in_three(finger):
    mesh, j, _ = finger
    reg = joint_regions(mesh, j)
    z = mesh.points[:, 2]
    assert (z[reg.moving_side] > -0.05).all() and reg.moving_side.sum() > 0.3 * mesh.n_nodes
    assert not reg.moving_side[reg.crease].any() and reg.band[reg.crease].all()
    assert not reg.band[j.reference.nodes].any()
    fixed = ~reg.moving_side & ~reg.band
    assert (z[fixed] < -0.45).all()  # the reference contour (just above its plane) and beyond
    assert (reg.band & reg.moving_side).any()  # rings beyond the crease relax too


def test_a_straight_joint_moves_nothing(finger):
    mesh, j, k = finger
    np.testing.assert_array_equal(pose_joints(mesh, [j, k], [0.0, 0.0]), mesh.points)


def test_turn_rotates_the_moving_side_and_the_crease_bisects(finger):
    mesh, j, _ = finger
    reg = joint_regions(mesh, j)
    theta = np.pi / 2
    p = pose_joints(mesh, [j], [theta], relax_steps=100)
    fixed = ~reg.moving_side & ~reg.band
    np.testing.assert_array_equal(p[fixed], mesh.points[fixed])
    # beyond the band the moving side turned rigidly: every node 90 degrees about +y through the crease
    rigid = reg.moving_side & ~reg.band
    c = mesh.points[reg.crease].mean(axis=0)
    u = mesh.points[j.axis_nodes[1]] - mesh.points[j.axis_nodes[0]]
    want = Rotation.from_rotvec(theta * u / np.linalg.norm(u)).apply(mesh.points[rigid] - c) + c
    np.testing.assert_allclose(p[rigid], want, atol=1e-12)
    # the crease lies in the bisecting plane: its normal turned by 45 degrees
    n0, n1 = crease_normal(mesh.points, j.moving.nodes), crease_normal(p, j.moving.nodes)
    assert np.degrees(np.arccos(np.clip(n0 @ n1, -1, 1))) == pytest.approx(45.0, abs=1e-6)
    # the band relaxed smoothly: no node left behind, no fold (every node still has a neighbour nearby)
    e = np.linalg.norm(p[mesh.neighbors] - p[:, None], axis=2)
    e0 = np.linalg.norm(mesh.points[mesh.neighbors] - mesh.points[:, None], axis=2)
    assert e.max() < 3 * e0.max() and e.min() > 0.2 * e0.min()


def test_a_chain_adds_its_angles(finger):
    mesh, j, k = finger
    tip = int(np.argmax(mesh.points[:, 2]))
    both = pose_joints(mesh, [j, k], [0.4, 0.5], relax_steps=0)
    # the distal segment (beyond both joints) turned by 0.4 + 0.5 about the two (parallel) axes,
    # the second axis carried along by the first turn
    before = mesh.points[tip] - mesh.points[k.moving.nodes].mean(axis=0)
    after = both[tip] - both[k.moving.nodes].mean(axis=0)
    turned = np.arccos(before @ after / np.linalg.norm(before) / np.linalg.norm(after))
    assert turned == pytest.approx(0.9, abs=1e-4)  # (the axis nodes are a hair off the y axis)
    assert np.linalg.norm(after) == pytest.approx(np.linalg.norm(before), rel=1e-12)  # rigid beyond the crease


def test_refusals(finger):
    mesh, j, k = finger
    with pytest.raises(ParameterError, match="2 joints but 1 angles"):
        pose_joints(mesh, [j, k], [0.1])
    with pytest.raises(ParameterError, match="finite"):
        pose_joints(mesh, [j], [np.nan])
    with pytest.raises(ParameterError, match="two different nodes"):
        joint_regions(mesh, Joint(j.moving, j.reference, (3, 3), "bad"))
    with pytest.raises(ContourError, match="share nodes"):
        joint_regions(mesh, Joint(j.moving, j.moving, j.axis_nodes, "same"))
    # contours on two separate spheres: nothing lies between them
    a = trimesh.creation.icosphere(subdivisions=2)
    two = from_triangles(np.vstack([a.vertices, a.vertices + [3, 0, 0]]), np.vstack([a.faces, a.faces + len(a.vertices)]))
    m0 = contour_from_plane(two, [0, 0, 0], [0, 0, 1], near=[0, 0, 0])
    m1 = contour_from_plane(two, [3, 0, 0], [0, 0, 1], near=[3, 0, 0])
    with pytest.raises(ContourError, match="three parts"):
        joint_regions(two, Joint(m0, m1, (int(m0.nodes[0]), int(m0.nodes[5])), "apart"))


def test_bone_sits_on_the_crease_along_the_moving_part(finger):
    from simplex_addon.core import joint_bone

    mesh, j, _ = finger
    head, tail, x_axis = joint_bone(mesh, j)
    np.testing.assert_allclose(head, mesh.points[j.moving.nodes].mean(axis=0))
    bone = (tail - head) / np.linalg.norm(tail - head)
    assert bone[2] > 0.99 and abs(bone @ x_axis) < 1e-12 and abs(np.linalg.norm(x_axis) - 1) < 1e-12
    assert abs(x_axis[1]) > 0.99  # the hinge: along y, as its axis nodes
