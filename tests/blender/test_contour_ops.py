"""Contours under the real bpy: adding, validation messages, constraints, moves, the solve hook, the vase."""

from __future__ import annotations

import math
import sys

import bpy
import numpy as np
import pytest
from blender_helpers import simplex_ball
from conftest_paths import REPO

from simplex_addon import core
from simplex_addon.operators import bridge, render
from simplex_addon.operators.ops import contours as contour_ops
from simplex_addon.operators.ops import solve as solve_ops


def ball(subdivisions=2, name="Ball"):
    return simplex_ball(subdivisions, name)


def hexagon(mesh, k=0):
    f = int(np.flatnonzero(mesh.face_sizes == 6)[k])
    return f, mesh.face_vertices[mesh.face_offsets[f] : mesh.face_offsets[f + 1]]


def select_edges_of_loop(obj, loop):
    a = bridge.read_mesh_arrays(obj)
    want = {tuple(sorted((int(loop[i]), int(loop[(i + 1) % len(loop)])))) for i in range(len(loop))}
    sel = np.array([tuple(sorted(e)) in want for e in a.edges.tolist()])
    obj.data.edges.foreach_set("select", sel)


def equator(mesh):
    return core.contour_from_plane(mesh, [0, 0, 0], [0, 0, 1]).nodes


# ------------------------------------------------------------------ adding
def test_add_from_the_selected_edge_loop_keeps_order_and_group():
    obj = ball()
    m = bridge.read_simplex_mesh(obj)
    f, ring = hexagon(m)
    select_edges_of_loop(obj, ring)
    assert bpy.ops.object.simplex_contour_add(name="hex", source="LOOP") == {"FINISHED"}
    spec = contour_ops.load_contours(obj)["hex"]
    core.validate_contour(m, spec["nodes"])  # an ordered closed path
    assert set(spec["nodes"].tolist()) == set(ring.tolist())
    assert spec["constraint"] == "none" and spec["end"] is False
    w = bridge.read_vertex_group_weights(obj, "contour.hex")
    assert set(np.flatnonzero(w == 1.0).tolist()) == set(ring.tolist())
    # the same name again gets a suffix; a face boundary from the face selection
    sel = np.zeros(len(obj.data.polygons), dtype=bool)
    _, ring2 = hexagon(m, 5)
    f2 = hexagon(m, 5)[0]
    sel[f2] = True
    obj.data.polygons.foreach_set("select", sel)
    assert bpy.ops.object.simplex_contour_add(name="hex", source="FACE") == {"FINISHED"}
    assert list(contour_ops.load_contours(obj)) == ["hex", "hex.001"]


def test_add_from_picked_nodes_joins_them_by_shortest_paths():
    obj = ball(3)
    m = bridge.read_simplex_mesh(obj)
    p = m.points
    picks = [int(np.argmin(np.linalg.norm(p - t, axis=1))) for t in ([1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0])]
    sel = np.zeros(m.n_nodes, dtype=bool)
    sel[picks] = True
    obj.data.vertices.foreach_set("select", sel)
    assert bpy.ops.object.simplex_contour_add(name="eq", source="NODES") == {"FINISHED"}
    nodes = contour_ops.load_contours(obj)["eq"]["nodes"]
    core.validate_contour(m, nodes)
    assert set(picks) <= set(nodes.tolist())


def test_validation_errors_carry_the_core_message_and_change_nothing():
    obj = ball()
    m = bridge.read_simplex_mesh(obj)
    _, ring = hexagon(m)
    bad = [ring[0], ring[2], ring[1]] + list(ring[3:])
    with pytest.raises(RuntimeError, match=r"consecutive contour nodes \d+ and \d+ .* are not neighbours"):
        bpy.ops.object.simplex_contour_add(name="x", nodes=",".join(map(str, bad)))
    bpy.ops.object.simplex_contour_add(name="a", nodes=",".join(map(str, ring)))
    with pytest.raises(RuntimeError, match=r"is on two contours"):
        bpy.ops.object.simplex_contour_add(name="b", nodes=",".join(map(str, ring)))
    select_edges_of_loop(obj, ring[:4])  # an open chain of 3 edges
    with pytest.raises(RuntimeError, match="not one closed loop"):
        bpy.ops.object.simplex_contour_add(name="c", source="LOOP")
    with pytest.raises(RuntimeError, match="must be integers"):
        bpy.ops.object.simplex_contour_add(name="d", nodes="1, two")
    assert list(contour_ops.load_contours(obj)) == ["a"]
    assert [g.name for g in obj.vertex_groups] == ["contour.a"]


# ------------------------------------------------------------------ settings
def test_set_constraint_remove_and_unknown_names():
    obj = ball(3)
    m = bridge.read_simplex_mesh(obj)
    eq = equator(m)
    bpy.ops.object.simplex_contour_add(name="eq", nodes=",".join(map(str, eq)))
    bpy.ops.object.simplex_contour_set_constraint(name="eq", constraint="curvature", use_current=True)
    spec = contour_ops.load_contours(obj)["eq"]
    _, phi = core.curvature_constraint(m, core.Contour(eq))
    assert spec["constraint"] == "curvature" and spec["angle"] == pytest.approx(phi.mean())
    ring, h = core.ring_curvature_target(m, core.Contour(eq))
    geo = core.local_geometry(m.points, m.neighbors)
    assert spec["curvature"] == pytest.approx(geo.mean_curvature[ring].mean()) == pytest.approx(h[0])
    bpy.ops.object.simplex_contour_set_constraint(name="eq", constraint="curvature", curvature=0.25)
    assert contour_ops.load_contours(obj)["eq"]["curvature"] == pytest.approx(0.25)
    bpy.ops.object.simplex_contour_set_constraint(name="eq", constraint="tangent", angle=-0.5)
    spec = contour_ops.load_contours(obj)["eq"]
    assert spec["constraint"] == "tangent" and spec["angle"] == pytest.approx(-0.5)
    from simplex_addon.operators.ui.topology_panel import contour_rows

    assert contour_rows(obj) == [("eq", len(eq), "tangent", pytest.approx(math.degrees(-0.5)), False)]
    with pytest.raises(RuntimeError, match="no contour named 'nope' \\(contours: 'eq'\\)"):
        bpy.ops.object.simplex_contour_set_constraint(name="nope", constraint="none")
    assert bpy.ops.object.simplex_contour_remove(name="eq") == {"FINISHED"}
    assert contour_ops.load_contours(obj) == {} and "contour.eq" not in obj.vertex_groups


# ------------------------------------------------------------------ move, solve hook
def test_move_translates_a_contour_rigidly_and_the_surface_follows():
    obj = ball(3)
    m = bridge.read_simplex_mesh(obj)
    eq = equator(m)
    bpy.ops.object.simplex_contour_add(name="eq", nodes=",".join(map(str, eq)))
    before = m.points.copy()
    assert bpy.ops.object.simplex_contour_move(
        name="eq", translation=(0, 0, 0.3), axis=(1, 0, 0), angle=0.2, follow_steps=0
    ) == {"FINISHED"}
    after = bridge.read_mesh_arrays(obj).points
    d0 = np.linalg.norm(before[eq][:, None] - before[eq][None], axis=2)
    d1 = np.linalg.norm(after[eq][:, None] - after[eq][None], axis=2)
    np.testing.assert_allclose(d1, d0, atol=1e-5)  # rigid
    np.testing.assert_allclose(after[eq].mean(0), before[eq].mean(0) + [0, 0, 0.3], atol=1e-5)
    rest = np.setdiff1d(np.arange(m.n_nodes), eq)
    np.testing.assert_array_equal(after[rest], before[rest].astype(np.float32))
    # with follow steps the surface next to the contour follows it
    bpy.ops.object.simplex_contour_move(name="eq", translation=(0, 0, 0.3), follow_steps=50)
    moved = bridge.read_mesh_arrays(obj).points
    near = np.setdiff1d(np.unique(m.neighbors[eq].ravel()), eq)
    assert (moved[near, 2] - after[near, 2]).mean() > 0.05


def test_solve_installs_the_contour_hook_exactly():
    obj = ball(3)
    m = bridge.read_simplex_mesh(obj)
    rng = np.random.default_rng(0)
    p = m.points + 0.01 * rng.standard_normal(m.points.shape)
    bridge.write_positions(obj, p)
    eq = equator(m)
    bpy.ops.object.simplex_contour_add(name="eq", nodes=",".join(map(str, eq)))
    bpy.ops.object.simplex_contour_set_constraint(name="eq", constraint="curvature", angle=0.1)
    obj.simplex_solver.steps = 20
    noisy = bridge.read_simplex_mesh(obj)
    solver = core.Solver(noisy, solve_ops.solver_params(obj.simplex_solver))
    assert contour_ops.install_contour_constraints(noisy, solver, contour_ops.load_contours(obj)) == ["eq"]
    assert solver.external_only[eq].all() and solver.external_only.sum() == len(eq)
    ring, _ = core.curvature_constraint(noisy, core.Contour(eq))
    assert (solver.phi_kind[ring] == 2).all()  # "user"
    solver.step(20)
    assert bpy.ops.object.simplex_solve() == {"FINISHED"}
    np.testing.assert_array_equal(bridge.read_positions32(obj), solver.points.astype(np.float32))


def test_a_broken_stored_contour_makes_the_solve_an_error():
    obj = ball()
    m = bridge.read_simplex_mesh(obj)
    _, ring = hexagon(m)
    bpy.ops.object.simplex_contour_add(name="hex", nodes=",".join(map(str, ring)))
    specs = contour_ops.load_contours(obj)
    specs["hex"]["nodes"] = specs["hex"]["nodes"][:-1]
    obj.data[contour_ops.PROP_CONTOURS] = contour_ops.contours_to_json(specs)
    with pytest.raises(RuntimeError, match="contour 'hex': contour is not closed"):
        bpy.ops.object.simplex_solve(steps=2)


# ------------------------------------------------------------------ the vase example
def test_vase_example_claims_at_rest(tmp_path):
    sys.path.insert(0, str(REPO / "examples"))
    import vase

    r = vase.main(tmp_path / "vase.png", 64, 48)
    for name in ("lower", "upper"):
        assert abs(r[name]["mean_deg"] - r[name]["target_deg"]) < 2.0
        assert r[name]["max_error_deg"] < 2.0
    for name in ("circle1", "circle2", "circle3"):
        assert r[name]["H_mean_rel_change"] < 0.02  # the ring's mean curvature held within 2%
    img = render.read_png(r["image"])
    assert img.shape[:2] == (48, 64)
    assert np.ptp(img[..., :3]) > 0.2  # not a blank frame
    obj = bpy.data.objects[r["object"]]
    assert len(contour_ops.load_contours(obj)) == 7
