"""core.untangle.chart_untangle: a copy's bad patches laid out again in flattened charts of its target (issue 12).

The 3-D relaxations on B (``relax_copy``: umbrella steps and closest points) keep the order of
sheets piled on a curved part of B: on armadillo_1k's simplex dual crumpled on itself (a disc of
5 rings mirrored across the tangent plane) they leave 9 folded nodes and 46 crossing pairs. The
charts (B's patch flattened one-to-one, Tutte's layout in it, lifted back onto B) must leave none,
within the fit's targets, positions only.
"""

from __future__ import annotations

import numpy as np

from simplex_addon.core.fitting import MeshTarget, fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.metamorphosis import surface_distances
from simplex_addon.core.untangle import (
    MEAN_TOL,
    P95_TOL,
    _TargetCharts,
    chart_untangle,
    fit_of,
    untangle_copy,
)
from tests.conftest import shared_file
from tests.core.test_untangle import _crumpled, _fit_on_itself


def test_a_crumpled_fit_on_a_curved_coarse_mesh_comes_out_clean():
    """armadillo_1k mirrored 5 rings round node 0: relax_copy left 9 folds / 46 crossings; the charts leave none."""
    mesh, target = _fit_on_itself("closed/armadillo_1k.off")
    bad, _ = _crumpled(mesh, target, "mirror", 5)
    folds0, cross0 = fold_count(bad), mesh_self_intersections(bad).count
    assert folds0 > 20 and cross0 > 40  # the crumple is a real one
    out = untangle_copy(bad, target, surface_distances)
    assert fold_count(out) == 0 and mesh_self_intersections(out).count == 0
    assert np.array_equal(out.neighbors, bad.neighbors) and np.array_equal(out.face_is_end, bad.face_is_end)
    acc = fit_of(out, target, surface_distances)
    for way in ("to_target", "from_target"):
        assert acc[f"mean_{way}"] < MEAN_TOL and acc[f"p95_{way}"] < P95_TOL


def test_chart_untangle_reports_what_it_did_and_keeps_a_clean_fit():
    mesh, target = _fit_on_itself("closed/spot_triangulated.obj")
    bad, disc = _crumpled(mesh, target, "mirror", 6)
    res = chart_untangle(bad, target, distances=surface_distances)
    assert res.taken and res.folds[0] > 0 and res.crossings[0] > 0 and res.folds[1] == res.crossings[1] == 0
    assert fold_count(res.mesh) == 0 and 0 < res.moved < mesh.n_nodes // 4
    before, after = res.accuracy
    assert after["p95_from_target"] < P95_TOL and after["p95_to_target"] < P95_TOL
    clean = chart_untangle(mesh, target, distances=surface_distances)
    assert clean.mesh is mesh and not clean.taken and clean.note == "nothing to chart"


def test_a_disc_of_the_target_flattens_one_to_one_and_a_tube_is_refused():
    vb, tb = load_triangle_mesh(shared_file("closed/bob_tri.obj"))
    charts = _TargetCharts(MeshTarget(vb, tb))
    depth = charts.rings(np.array([0]), 12)
    patch = depth >= 0
    row, uv = charts.flatten(patch)
    c = uv[row[tb[patch]]]
    e1, e2 = c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]
    signed = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    assert (signed > 0).all() or (signed < 0).all()  # every triangle turns one way: no fold in the chart
    assert np.abs(np.hypot(*uv[row[np.unique(tb[patch])]].T)).max() <= 1.0 + 1e-9
    # lifting a chart point lands on B, in the patch
    pts, found = charts.lift(patch, row, uv, np.array([[0.1, -0.2], [0.0, 0.0]]))
    assert found.all() and MeshTarget(vb, tb).closest(pts)[1].max() < 1e-9
    # the whole torus is no disc (Euler characteristic 0): refused
    vt, tt = load_triangle_mesh(shared_file("closed/torus.off"))
    tor = _TargetCharts(MeshTarget(vt, tt))
    assert tor.flatten(np.ones(len(tt), dtype=bool)) is None


def test_a_copy_turned_over_on_its_target_is_not_charted():
    """torus.off's dual mirrored through z = 0 (torus.off's plane of symmetry): on B, every face facing against it."""
    mesh, target = _fit_on_itself("closed/torus.off")
    p = mesh.points * np.array([1.0, 1.0, -1.0])
    turned = type(mesh)(target.closest(p)[0], mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    res = chart_untangle(turned, target, distances=surface_distances)
    assert res.cover[0] < -0.9 and res.cover[1] > 0.9
    assert res.mesh is turned and not res.taken and "turned over on the target" in res.note
