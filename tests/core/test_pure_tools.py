"""The Blender half's pure tools, now in the core: loops, tangent angles, values for created nodes,
contours through an edit, curvature colours. Each test can fail: known answers, not "runs"."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import simplex_addon.core as core
from tests.meshes import sphere


# ------------------------------------------------------------------------------ order_loop
def test_order_loop_walks_a_shuffled_square_in_order():
    # the square 0-1-2-3 given in a shuffled order and orientation
    edges = np.array([[2, 3], [1, 0], [3, 0], [2, 1]])
    loop = core.order_loop(6, edges)
    assert loop.dtype == np.int64
    assert loop[0] == 0 and sorted(loop.tolist()) == [0, 1, 2, 3]
    # consecutive vertices are joined by a selected edge, the last back to the first
    pairs = {frozenset(e) for e in edges.tolist()}
    assert all(frozenset((int(a), int(b))) in pairs for a, b in zip(loop, np.roll(loop, -1)))


@pytest.mark.parametrize(
    ("edges", "words"),
    [
        ([[0, 1], [1, 2]], "at least 3"),
        ([[0, 1], [1, 2], [2, 0], [0, 3]], "not one closed loop"),
        ([[0, 1], [1, 2], [2, 0], [3, 4], [4, 5], [5, 3]], "several loops"),
    ],
)
def test_order_loop_refuses_what_is_not_one_loop(edges, words):
    with pytest.raises(core.ContourError, match=words):
        core.order_loop(6, edges)


# ------------------------------------------------------------------------------ newell_normal
def test_newell_normal_is_the_area_vector():
    square = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], dtype=float)
    np.testing.assert_allclose(core.newell_normal(square), [0, 0, 4])
    np.testing.assert_allclose(core.newell_normal(square[::-1]), [0, 0, -4])


# ------------------------------------------------------------------------------ tangent_angles
def test_tangent_angles_of_the_equator_of_a_sphere_are_small_and_follow_the_surface():
    mesh = sphere(3, radius=1.0)
    c = core.contour_from_plane(mesh, [0, 0, 0], [0, 0, 1])
    ang = core.tangent_angles(mesh, c.nodes)
    assert ang.shape == (len(c.nodes),) and np.isfinite(ang).all()
    # on the equator the surface is square to the contour's plane: small angles (the contour zigzags a little)
    assert abs(ang.mean()) < 0.2
    # widening the nodes above the equator tilts the surface one way, narrowing them the other
    up = mesh.points[:, 2] > 0.05
    wide, narrow = mesh.points.copy(), mesh.points.copy()
    wide[up, :2] *= 1.5
    narrow[up, :2] *= 0.7
    assert core.tangent_angles(mesh, c.nodes, wide).mean() < ang.mean() - 0.3
    assert core.tangent_angles(mesh, c.nodes, narrow).mean() > ang.mean() + 0.3


# ------------------------------------------------------------------------------ fill_created
def test_fill_created_takes_the_mean_of_known_neighbours_in_rounds():
    # a path 0-1-2-3 (as 3-regular rows, padded with self-loops that are known or not as the node)
    neighbors = np.array([[1, 1, 1], [0, 2, 2], [1, 3, 3], [2, 2, 2]])
    values = np.array([[1.0], [0.0], [0.0], [5.0]])
    known = np.array([True, False, False, True])
    out = core.fill_created(values, known, neighbors)
    # round 1: node 1 sees 0 (1.0) and node 2 sees 3 (5.0, twice): both known now
    np.testing.assert_allclose(out.ravel(), [1.0, 1.0, 5.0, 5.0])
    assert values[1, 0] == 0.0  # the input is not changed
    first = core.fill_created(values, known, neighbors, mean=False)
    np.testing.assert_allclose(first.ravel(), [1.0, 1.0, 5.0, 5.0])


def test_fill_created_leaves_isolated_nodes_and_stops_after_max_rounds():
    neighbors = np.array([[1, 1, 1], [0, 2, 2], [1, 3, 3], [2, 2, 2]])
    values = np.array([[7.0], [0.0], [0.0], [0.0]])
    known = np.array([True, False, False, False])
    np.testing.assert_allclose(core.fill_created(values, known, neighbors, max_rounds=1).ravel(), [7, 7, 0, 0])
    np.testing.assert_allclose(core.fill_created(values, known, neighbors).ravel(), [7, 7, 7, 7])
    nothing = np.zeros(4, dtype=bool)
    np.testing.assert_allclose(core.fill_created(values, nothing, neighbors).ravel(), values.ravel())


# ------------------------------------------------------------------------------ remap_contours
def test_remap_contours_follows_a_refinement_and_refuses_a_lost_node():
    mesh = sphere(2, radius=1.0)
    c = core.contour_from_plane(mesh, [0, 0, 0], [0, 0, 1])
    specs = {"equator": {"nodes": c.nodes, "constraint": "curvature", "angle": 0.0, "end": False, "extra": 1}}
    ed = core.MeshEditor(mesh)
    # the face highest above the equator: T5 there keeps every contour node
    tops = [
        mesh.points[mesh.face_vertices[mesh.face_offsets[f] : mesh.face_offsets[f + 1]], 2].mean()
        for f in range(mesh.n_faces)
    ]
    ed.refine_face(int(np.argmax(tops)))
    out, idm = ed.to_mesh()
    assert out.n_nodes > mesh.n_nodes
    new = core.remap_contours(specs, idm, out)
    assert new["equator"]["constraint"] == "curvature" and new["equator"]["extra"] == 1
    np.testing.assert_array_equal(out.points[new["equator"]["nodes"]], mesh.points[c.nodes])
    assert new["equator"]["end"] is False
    # an id map that deletes a contour node: refused, naming the contour
    lost = idm.node_old_to_new.copy()
    lost[c.nodes[0]] = -1
    with pytest.raises(core.TopologyError, match="equator"):
        core.remap_contours(specs, dataclasses.replace(idm, node_old_to_new=lost), out)


# ------------------------------------------------------------------------------ curvature_colors
def test_curvature_colors_are_blue_white_red_about_zero():
    v = np.array([-10.0, 0.0, 10.0, np.nan, 100.0])
    rgba = core.curvature_colors(v, percentile=50.0)
    assert rgba.shape == (5, 4) and rgba.dtype == np.float32
    np.testing.assert_allclose(rgba[:, 3], 1.0)
    white, red, blue = rgba[1, :3], rgba[2, :3], rgba[0, :3]
    assert red[0] > white[0] - 0.2 and red[2] < 0.3  # red: much more red than blue
    assert blue[2] > blue[0]  # blue: more blue than red
    np.testing.assert_allclose(rgba[3, :3], white)  # not finite: white
    np.testing.assert_allclose(rgba[4, :3], red)  # beyond the scale: saturated
    np.testing.assert_allclose(core.curvature_colors(np.zeros(3))[:, :3], np.tile(white, (3, 1)))
