"""A fit baked in the viewport has no folded node in any shape key (Relax Folds), under the real bpy.

A sphere made by Sphere Around (``object.simplex_init_sphere``) on spot is fitted with the default
settings and baked (``object.simplex_bake(use_fit=True)``): without the relaxation its keys fold (checked,
so the test can fail), with it (the default) every key has 0 folded nodes (``fitting.FoldTest`` on the
keys as Blender stores them, float32), the mesh and the fit's last state stay close to the unrelaxed
ones, and the interactive bake relaxes the same way tick by tick.
"""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object
from conftest_paths import shared_file

from simplex_addon.core import fitting
from simplex_addon.core.io import load_triangle_mesh, read_polygons
from simplex_addon.operators import bridge
from simplex_addon.operators.bake import baked_key_names

STEPS, EVERY = 120, 10


class Event:
    def __init__(self, type, value="NOTHING"):
        self.type, self.value = type, value


def spot_fit_sphere(subdivisions=3):
    """Spot (a real scan-like mesh) and a sphere around it (Sphere Around), set up to be fitted to it."""
    path = shared_file("closed/spot_triangulated.obj")
    v, t = load_triangle_mesh(path)
    add_mesh_object("Spot", v, t)
    assert bpy.ops.object.simplex_init_sphere(subdivisions=subdivisions) == {"FINISHED"}
    obj = bpy.context.active_object
    s = obj.simplex_solver
    s.steps, s.bake_every = STEPS, EVERY
    return obj


def key_states(obj):
    """Every baked key's positions as Blender stores them, (k, n, 3) float32."""
    kbs = obj.data.shape_keys.key_blocks
    n = len(obj.data.vertices)
    out = []
    for name in baked_key_names(obj):
        co = np.empty(3 * n, dtype=np.float32)
        kbs[name].data.foreach_get("co", co)
        out.append(co.reshape(n, 3))
    return np.array(out)


def folds_per_key(obj):
    test = fitting.FoldTest(bridge.read_simplex_mesh(obj))
    return [int(test(state).sum()) for state in key_states(obj)]


def test_fit_bake_keys_fold_without_relaxation_and_none_with_it():
    obj = spot_fit_sphere()
    mesh_before = bridge.read_positions32(obj).copy()
    assert bpy.ops.object.simplex_bake(use_fit=True, relax_folds=False) == {"FINISHED"}
    raw_folds = folds_per_key(obj)
    raw = key_states(obj)
    assert len(raw_folds) == STEPS // EVERY + 1
    # the failure this guards against: the plain fit's states fold (most of them)
    assert sum(f > 0 for f in raw_folds) >= len(raw_folds) // 2 and max(raw_folds) >= 10, raw_folds

    assert obj.simplex_solver.bake_relax_folds  # on by default
    assert bpy.ops.object.simplex_bake(use_fit=True) == {"FINISHED"}  # unset: the object's setting
    assert folds_per_key(obj) == [0] * len(raw_folds)
    relaxed = key_states(obj)
    np.testing.assert_array_equal(bridge.read_positions32(obj), mesh_before)  # the mesh is left as it is
    # the same fit, only the folds' neighbourhoods moved: an unfolded key is the state itself, and the
    # folded ones move a fraction of the shape's size, most nodes not at all
    size = np.linalg.norm(np.ptp(raw[-1], axis=0))
    for k, f in enumerate(raw_folds):
        moved = np.abs(relaxed[k] - raw[k]).max(axis=1) > 0
        if f == 0:
            assert not moved.any(), k
        else:
            assert moved.mean() < 0.5, (k, moved.mean())
            assert np.abs(relaxed[k] - raw[k]).max() < 0.05 * size, k
    # the fit's end stays about as close to spot (the faces round a fold are made regular, off the data a
    # little: mean distance 0.0188 -> 0.0203 here, +8 %)
    data = fitting.MeshTarget(*load_triangle_mesh(shared_file("closed/spot_triangulated.obj")))
    d_raw, d_relaxed = data.closest(raw[-1])[1].mean(), data.closest(relaxed[-1])[1].mean()
    assert d_relaxed < 1.15 * d_raw, (d_raw, d_relaxed)


def test_relax_folds_follows_the_object_setting_and_a_solve_bake_is_not_relaxed():
    obj = spot_fit_sphere()
    obj.simplex_solver.bake_relax_folds = False
    assert bpy.ops.object.simplex_bake(use_fit=True) == {"FINISHED"}
    assert max(folds_per_key(obj)) > 0
    # a solve bake keys the solver's states as they are, Relax Folds or not
    obj.simplex_solver.bake_relax_folds = True
    obj.simplex_solver.fit_target = None
    assert bpy.ops.object.simplex_bake(steps=20, every=10, relax_folds=True) == {"FINISHED"}
    from simplex_addon import core
    from simplex_addon.operators.ops import solve as solve_ops

    solver = core.Solver(bridge.read_simplex_mesh(obj), solve_ops.solver_params(obj.simplex_solver))
    solver.step(20)
    np.testing.assert_array_equal(key_states(obj)[-1], solver.points.astype(np.float32))


def _driven_bake(steps, every, use_fit=True, relax_folds=True):
    from simplex_addon.operators.base import SimplexOperator
    from simplex_addon.operators.ops.solve import OBJECT_OT_simplex_bake, TimerModal

    class DrivenBake(SimplexOperator):
        """The bake operator's own methods on a plain object (reports collected)."""

    for name in ("_prepare", "_record", "_finish", "prepare_modal", "_status", "_tick", "_end"):
        setattr(DrivenBake, name, getattr(OBJECT_OT_simplex_bake, name))
    DrivenBake.modal = TimerModal.modal
    DrivenBake._stop_timer = TimerModal._stop_timer
    op = DrivenBake()
    op.steps, op.every, op.frame_start, op.frame_step = steps, every, 1, 1
    op.extend_range, op.use_fit, op.clean, op.relax_folds = False, use_fit, False, relax_folds
    op.reports = []
    op.report = lambda kind, text: op.reports.append((set(kind), text))
    return op


def test_interactive_fit_bake_relaxes_every_tick_reports_it_and_escape_bakes_nothing():
    obj = spot_fit_sphere()
    op = _driven_bake(STEPS, EVERY)
    assert op.prepare_modal(bpy.context)
    n_rec = STEPS // EVERY
    for _ in range(3):
        assert op.modal(bpy.context, Event("TIMER")) == {"RUNNING_MODAL"}
    assert "state 3/12" in op._status() and "folded nodes in" in op._status()
    assert op.modal(bpy.context, Event("ESC", "PRESS")) == {"CANCELLED"}
    assert obj.data.shape_keys is None  # nothing baked

    op = _driven_bake(STEPS, EVERY)
    op.prepare_modal(bpy.context)
    results = [op.modal(bpy.context, Event("TIMER")) for _ in range(n_rec)]
    assert results[-1] == {"FINISHED"}
    assert folds_per_key(obj) == [0] * (n_rec + 1)
    text = op.reports[-1][1]
    relaxer = op._relaxer
    assert relaxer.keys == n_rec + 1 and relaxer.folded_keys > 0 and relaxer.left_nodes == 0
    assert f"relaxed {relaxer.folded_nodes:,} folded nodes in {relaxer.folded_keys} of {n_rec + 1} keys" in text


@pytest.mark.parametrize("every", [20])
def test_fit_bake_to_a_range_scan_point_cloud_has_no_folded_key(every):
    """A sphere fitted to one Stanford bunny range scan's points (a mesh without faces: a point cloud)."""
    path = shared_file("range_scans/stanford_bunny/bun000.ply")
    cloud = read_polygons(path)[0]  # its points only
    me = bpy.data.meshes.new("Scan")
    me.vertices.add(len(cloud))
    me.attributes["position"].data.foreach_set("vector", cloud.astype(np.float32).ravel())
    scan = bpy.data.objects.new("Scan", me)
    bpy.context.scene.collection.objects.link(scan)
    bpy.context.view_layer.objects.active = scan
    assert bpy.ops.object.simplex_init_sphere(subdivisions=3) == {"FINISHED"}
    obj = bpy.context.active_object
    s = obj.simplex_solver
    s.steps, s.bake_every = 100, every
    assert bpy.ops.object.simplex_bake(use_fit=True, relax_folds=False) == {"FINISHED"}
    raw = folds_per_key(obj)
    assert max(raw) > 0, raw
    assert bpy.ops.object.simplex_bake(use_fit=True) == {"FINISHED"}
    assert folds_per_key(obj) == [0] * len(raw)


def test_nailed_nodes_stay_nailed_in_the_relaxed_keys():
    obj = spot_fit_sphere()
    n = len(obj.data.vertices)
    weights = np.zeros(n)
    weights[::5] = 1.0  # a fifth of the nodes nailed where Sphere Around put them
    bridge.write_vertex_group(obj, "pins", weights)
    obj.simplex_solver.nail_group = "pins"
    start = bridge.read_positions32(obj).copy()
    nailed = weights > 0
    assert bpy.ops.object.simplex_bake(use_fit=True, relax_folds=False) == {"FINISHED"}
    raw = key_states(obj)
    mesh = bridge.read_simplex_mesh(obj)
    # the plain relaxer would move nailed nodes (so the check below can fail)
    assert any((fitting.FoldRelaxer(mesh)(k)[0][nailed] != k[nailed]).any() for k in raw if fitting.fold_count(mesh, k))
    assert bpy.ops.object.simplex_bake(use_fit=True) == {"FINISHED"}
    relaxed = key_states(obj)
    for k in relaxed:
        np.testing.assert_array_equal(k[nailed], start[nailed])
    # a fifth of the nodes held makes a crumpled fit (about 500 folded nodes a key): the free ones unfold it
    assert min(fitting.fold_count(mesh, k) for k in raw[1:]) > 100
    assert folds_per_key(obj) == [0] * len(raw)


def test_the_fit_operator_relaxes_its_result_only_when_asked():
    obj = spot_fit_sphere()
    start = bridge.read_positions32(obj).copy()
    mesh = bridge.read_simplex_mesh(obj)
    assert bpy.ops.object.simplex_fit(steps=60) == {"FINISHED"}  # off by default: the fit's own positions
    plain = bridge.read_positions32(obj).copy()
    assert fitting.fold_count(mesh, plain) > 0
    bridge.write_positions(obj, start)
    assert bpy.ops.object.simplex_fit(steps=60, relax_folds=True) == {"FINISHED"}
    relaxed = bridge.read_positions32(obj)
    assert fitting.fold_count(mesh, relaxed) == 0
    assert (np.abs(relaxed - plain).max(axis=1) > 0).mean() < 0.5  # the same fit, only round its folds


def test_the_interactive_fit_relaxes_the_shape_it_keeps_and_escape_restores_it():
    from simplex_addon.operators.ops import solve as solve_ops

    class DrivenFit(solve_ops._SolverOperator):
        use_fit, verb, steps, relax_folds = True, "fit", 60, True

        def __init__(self):
            self.reports = []

        def report(self, kind, text):
            self.reports.append((set(kind), text))

    obj = spot_fit_sphere()
    obj.simplex_solver.steps_per_tick = 20
    start = bridge.read_positions32(obj).copy()
    mesh = bridge.read_simplex_mesh(obj)
    op = DrivenFit()
    assert op.prepare_modal(bpy.context)
    op.modal(bpy.context, Event("TIMER"))
    assert op.modal(bpy.context, Event("ESC", "PRESS")) == {"CANCELLED"}
    np.testing.assert_array_equal(bridge.read_positions32(obj), start)  # nothing relaxed, nothing kept
    op = DrivenFit()
    op.prepare_modal(bpy.context)
    assert [op.modal(bpy.context, Event("TIMER")) for _ in range(3)][-1] == {"FINISHED"}
    assert fitting.fold_count(mesh, op._session.solver.points) > 0  # the fit's own positions fold
    assert fitting.fold_count(mesh, bridge.read_positions32(obj)) == 0  # the kept shape does not
    assert "folded nodes relaxed" in op.reports[-1][1]


def test_a_fine_fit_whose_keys_fold_by_thousands_is_baked_without_a_fold():
    """20,480 nodes pulled from far (Data Range 10): ~4,700-9,400 folded nodes a key, more than one
    FoldRelaxer pass clears in the worst keys; the bake's further passes clear them."""
    obj = spot_fit_sphere(subdivisions=5)
    s = obj.simplex_solver
    s.steps, s.bake_every, s.data_range = 30, 10, 10.0
    assert bpy.ops.object.simplex_bake(use_fit=True, relax_folds=False) == {"FINISHED"}
    mesh = bridge.read_simplex_mesh(obj)
    raw = key_states(obj)
    relaxer = fitting.FoldRelaxer(mesh)
    assert min(fitting.fold_count(mesh, k) for k in raw[1:]) > 1000
    assert max(relaxer(k)[1] for k in raw[2:]) > 0  # one pass leaves some (so the check below can fail)
    assert bpy.ops.object.simplex_bake(use_fit=True) == {"FINISHED"}
    assert folds_per_key(obj) == [0] * len(raw)


def test_a_stored_contours_nodes_are_left_to_their_curve_in_the_relaxed_keys():
    from simplex_addon import core

    obj = spot_fit_sphere()
    mesh = bridge.read_simplex_mesh(obj)
    ring = core.contour_from_plane(mesh, mesh.points.mean(axis=0), [0, 0, 1]).nodes
    assert bpy.ops.object.simplex_contour_add(name="belt", nodes=",".join(map(str, ring))) == {"FINISHED"}
    assert bpy.ops.object.simplex_bake(use_fit=True, relax_folds=False) == {"FINISHED"}
    raw = key_states(obj)
    relaxer = fitting.FoldRelaxer(mesh)
    assert any((relaxer(k)[0][ring] != k[ring]).any() for k in raw)  # the plain relaxer moves them
    assert bpy.ops.object.simplex_bake(use_fit=True) == {"FINISHED"}
    relaxed = key_states(obj)
    np.testing.assert_array_equal(relaxed[:, ring], raw[:, ring])
    # held, the contour keeps the folds that sit on it (18 of 1,010 here, in 4 keys; the report says so)
    before = sum(fitting.fold_count(mesh, k) for k in raw)
    assert sum(folds_per_key(obj)) < 0.05 * before, (folds_per_key(obj), before)
