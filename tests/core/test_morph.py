"""Metamorphosis through shape parameters: fixed points, known answers, held sizes, refusals."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from simplex_addon.core import (
    ParameterError,
    TopologyError,
    mesh_area,
    mesh_volume,
    morph,
    shape_distance,
)
from simplex_addon.core.solver import capture_rest_shape
from tests.meshes import sphere


def bumpy(points):
    u = points / np.linalg.norm(points, axis=1)[:, None]
    return points * (1.0 + 0.25 * (4.0 * u[:, 0] * u[:, 1] + u[:, 2] ** 2))[:, None]


def test_shape_distance_ignores_similarities_only():
    p = sphere(2).points * [1.0, 0.7, 0.5]
    moved = 3.0 * Rotation.from_rotvec([0.3, -1.1, 0.4]).apply(p) + [5.0, -2.0, 1.0]
    assert shape_distance(p, moved) < 1e-20
    assert shape_distance(p, p * [1.0, 1.0, 0.9]) > 1e-4


def test_a_shape_morphed_into_itself_does_not_move():
    mesh = sphere(2)
    mesh.points[:] = bumpy(mesh.points)
    res = morph(mesh, mesh.points * 2.0, steps=50, record_every=10)  # the same shape, twice as big
    assert np.abs(res.states - mesh.points).max() < 1e-12 * np.ptp(mesh.points)
    assert res.converged and res.steps == 0 and res.distance < 1e-20  # already there: no step


@pytest.mark.parametrize("hold", ["volume", "area"])
def test_sphere_becomes_the_target_shape_at_its_own_size(hold):
    a = sphere(3)
    b_points = bumpy(a.points) * [1.0, 0.8, 0.6]
    b_points = Rotation.from_rotvec([0.2, 0.5, -0.3]).apply(b_points) * 1.7 + 4.0  # anywhere, any size
    size = mesh_volume if hold == "volume" else mesh_area
    s0 = size(a)
    res = morph(a, b_points, steps=3000, record_every=100, hold=hold, tol=1e-9)
    assert res.distance < 1e-8  # B's shape up to a similarity
    for state in res.states:  # A's size held at every recorded state
        assert size(a, state) == pytest.approx(s0, rel=1e-10)
    assert np.array_equal(res.states[0], a.points)
    assert res.distance < shape_distance(a.points, b_points) * 1e-5


def test_without_a_hold_the_size_is_free_and_the_shape_still_arrives():
    a = sphere(2)
    res = morph(a, a.points * [1.0, 0.7, 0.5], steps=3000, hold="none", tol=1e-9)
    assert res.converged and res.distance < 1e-8


def test_target_as_mesh_or_rest_shape():
    a = sphere(2)
    b = sphere(2)
    b.points[:] = b.points * [1.0, 0.7, 0.5]
    via_mesh = morph(a, b, steps=200, record_every=50)
    via_rest = morph(a, capture_rest_shape(b), steps=200, record_every=50)
    np.testing.assert_array_equal(via_mesh.states, via_rest.states)
    assert via_rest.distance == via_mesh.distance < 1e-16 < shape_distance(a.points, b.points)
    # recorded at least every 50 steps, start and end included
    assert via_mesh.recorded[0] == 0 and via_mesh.recorded[-1] == 200 and np.diff(via_mesh.recorded).max() <= 50
    assert len(via_mesh.states) == len(via_mesh.recorded)


def test_callback_can_stop_the_morph():
    a = sphere(2)
    seen = []
    res = morph(
        a, a.points * [1.0, 0.7, 0.5], steps=1000, record_every=10, callback=lambda k, state: seen.append(k) or k >= 30
    )
    assert seen == list(range(1, 31)) and res.steps == 30 and res.recorded[-1] == 30
    assert not res.converged and "stopped at step 30 of 1000" in res.warnings[0]


def test_refusals():
    a = sphere(2)
    other = sphere(1)
    with pytest.raises(TopologyError, match="different structures: the mesh has 320 nodes, the target 80"):
        morph(a, other)
    swapped = sphere(2)
    swapped.neighbors[[0]] = swapped.neighbors[[0]][:, [1, 2, 0]]  # a row rotated: the same structure
    morph(swapped, a, steps=1)
    swapped.neighbors[5] = swapped.neighbors[5][::-1]  # a row reversed: another orientation
    with pytest.raises(TopologyError, match=r"different structures: 1 nodes have other neighbours .*first: node 5"):
        morph(a, swapped)
    with pytest.raises(ParameterError, match="hold must be one of"):
        morph(a, a.points, hold="mass")
    with pytest.raises(ParameterError, match="at least 1"):
        morph(a, a.points, steps=0)
    with pytest.raises(ParameterError, match="expected"):
        morph(a, a.points[:10])
    with pytest.raises(ParameterError, match="steps must be a whole number"):
        morph(a, a.points, steps=True)
    with pytest.raises(ParameterError, match="2 non-finite node positions"):
        bad = a.points * 2.0
        bad[[3, 9]] = np.nan
        morph(a, bad)
    with pytest.raises(ParameterError, match="zero size"):
        morph(a, np.zeros_like(a.points))
    with pytest.raises(ParameterError, match="GiB of states"):
        morph(a, a.points * [1.0, 0.5, 1.0], steps=10**7)


def test_a_target_with_collapsed_nodes_is_reached_or_said_not_to_be():
    a = sphere(2)
    flat = a.points * [1.0, 0.8, 0.6]
    flat[a.neighbors[0]] = flat[a.neighbors[0, 0]]  # node 0's neighbours at one point
    res = morph(a, flat, steps=50)
    assert np.isfinite(res.states).all()
    assert res.converged or ("did not land" in res.warnings[-1] and res.distance < 1e-3)


def test_a_round_sphere_becomes_a_torus_through_the_recorded_handle():
    """Different topology: replay T(A -> B) on A so it has B's structure, then morph (section 7)."""
    from simplex_addon.core.solver import Solver, SolverParams
    from simplex_addon.core.topology import MeshEditor

    ball = sphere(2)
    # B: a copy pressed at the poles, the polar faces joined by T3 (a handle), relaxed into a torus
    pressed = ball.points.copy()
    pressed[:, 2] *= 1.0 - 0.8 * np.exp(-(pressed[:, 0] ** 2 + pressed[:, 1] ** 2) / 0.45**2)
    from simplex_addon.core import SimplexMesh

    b0 = SimplexMesh(pressed, ball.neighbors, ball.corner_faces, ball.face_is_end)
    six = np.flatnonzero(b0.face_sizes == 6)
    cz = np.array([pressed[b0.face_vertices[b0.face_offsets[f] : b0.face_offsets[f + 1]]].mean(axis=0) for f in six])
    top, bottom = six[np.argmax(cz[:, 2])], six[np.argmin(cz[:, 2])]
    ed = MeshEditor(b0)
    ed.join_faces_equalized(int(top), int(bottom))
    torus, _ = ed.to_mesh()
    relaxed = Solver(torus, SolverParams())
    relaxed.step(1000)
    target = SimplexMesh(relaxed.points, torus.neighbors, torus.corner_faces, torus.face_is_end)
    assert target.counts.genus == 1
    with pytest.raises(TopologyError, match="different structures"):
        morph(ball, target)  # a sphere cannot take a torus's parameters as it is
    a, _ = ed.transformation().apply(ball)  # the round sphere gets the same handle
    assert a.counts.genus == 1
    res = morph(a, target, steps=4000, hold="volume", tol=1e-9)
    assert res.converged and res.distance < 1e-8
    assert shape_distance(a.points, target.points) > 0.05  # it started far from the torus


def test_the_stepwise_morph_is_the_one_shot_morph():
    from simplex_addon.core import Morph

    a = sphere(2)
    target = bumpy(a.points) * [1.0, 0.8, 0.6]
    whole = morph(a, target, steps=40, record_every=5)
    m = Morph(a, target, steps=40, record_every=5)
    while not m.done:
        m.step(3)  # any number of steps a tick
    assert m.k == 40 and m.distance < 1e-16
    part = m.result()
    np.testing.assert_array_equal(part.states, whole.states)
    np.testing.assert_array_equal(part.recorded, whole.recorded)
    # the held volume at every step, not only at recorded ones (nothing rescales between them)
    v0 = mesh_volume(a)
    assert whole.size_error < 1e-12
    assert max(abs(mesh_volume(a, s) / v0 - 1.0) for s in whole.states) < 1e-12
    assert whole.blend_error < 5e-4  # the frames between two keys too
