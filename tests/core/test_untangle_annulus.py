"""core.untangle: bands of the target round a tube charted on a cylinder, and copy faces wrapped round it unwound.

Where a tube of B is thin against the copy's faces, the patch of B under a bad patch of the copy is
an annulus, not a disc (armadillo -> torus.off's copy: every patch round its last 2 folds / 30
crossings had Euler characteristic 0), and single faces of the copy wind once round the tube (their
boundary's angle round the tube sums to a whole turn), which no disc chart can lay out. The fits are
torus.off's simplex dual on torus.off itself, twisted: the tube turned a whole turn round its axis
across a band about one face wide (psi in [0, 0.15]), and held turned beyond it.
"""

from __future__ import annotations

import numpy as np

from simplex_addon.core.fitting import MeshTarget, fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.mesh import SimplexMesh
from simplex_addon.core.metamorphosis import surface_distances
from simplex_addon.core.untangle import MEAN_TOL, P95_TOL, _TargetCharts, chart_untangle, fit_of
from tests.conftest import shared_file
from tests.meshes import converted


def _twisted(width: float = 0.15):
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    mesh, target = converted("closed/torus.off"), MeshTarget(vb, tb)
    p = mesh.points
    rho = np.hypot(p[:, 0], p[:, 1])
    psi, phi = np.arctan2(p[:, 1], p[:, 0]), np.arctan2(p[:, 2], rho - 1.0)
    r = np.hypot(p[:, 2], rho - 1.0)
    phi = phi + 2.0 * np.pi * np.clip(psi / width, 0.0, 1.0) * ((psi >= 0) & (psi < 1.0))
    q = np.column_stack([(1 + r * np.cos(phi)) * np.cos(psi), (1 + r * np.cos(phi)) * np.sin(psi), r * np.sin(phi)])
    return SimplexMesh(target.closest(q)[0], mesh.neighbors, mesh.corner_faces, mesh.face_is_end), target


def test_a_band_round_the_tube_lies_one_to_one_on_a_cylinder():
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    target = MeshTarget(vb, tb)
    charts = _TargetCharts(target)
    c = vb[tb].mean(axis=1)
    psi = np.arctan2(c[:, 1], c[:, 0])
    band = np.abs(psi) < 0.4  # every triangle within 0.4 rad of the plane y = 0, on the outer side: an annulus
    band &= c[:, 0] > 0
    assert charts.flatten(band) is None  # no disc
    row, uv, corners = charts.flatten_annulus(band)
    cs = corners[band]
    e1, e2 = cs[:, 1] - cs[:, 0], cs[:, 2] - cs[:, 0]
    signed = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    assert (signed >= 0).all() or (signed <= 0).all()
    assert (np.abs(signed) > 0).mean() > 0.9
    spread = cs[..., 1].max() - cs[..., 1].min()
    assert 2.0 * np.pi - 1e-9 <= spread < 2.0 * np.pi + 1.0  # once round, and no more than a triangle over
    # a point of the cylinder's annulus in the plane lifts onto B, in the band
    s_mid = float(np.median(cs[..., 0]))
    at = np.exp(s_mid) * np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 7)])
    pts, found = charts.lift(band, row, uv, at)
    assert found.all() and target.closest(pts)[1].max() < 1e-9
    ring = np.arctan2(pts[:, 2], np.hypot(pts[:, 0], pts[:, 1]) - 1.0)
    assert len(np.unique(np.round(ring[:-1], 3))) == 6  # six different places round the tube
    # a disc of B and a whole torus are no annulus
    assert charts.flatten_annulus(charts.rings(np.array([0]), 3) >= 0) is None
    assert charts.flatten_annulus(np.ones(len(tb), dtype=bool)) is None


def test_a_tube_twisted_a_whole_turn_across_a_face_comes_out_clean():
    """Before the cylinder charts: 107 folds / 2,265 crossings left as they were (every patch no disc)."""
    bad, target = _twisted()
    folds0, cross0 = fold_count(bad), mesh_self_intersections(bad).count
    assert folds0 > 50 and cross0 > 1000  # the twist is a real tangle
    res = chart_untangle(bad, target, distances=surface_distances)
    assert res.taken and res.folds[1] == 0 and res.crossings[1] == 0
    assert fold_count(res.mesh) == 0 and mesh_self_intersections(res.mesh).count == 0
    assert np.array_equal(res.mesh.neighbors, bad.neighbors)
    acc = fit_of(res.mesh, target, surface_distances)
    for way in ("to_target", "from_target"):
        assert acc[f"mean_{way}"] < MEAN_TOL and acc[f"p95_{way}"] < P95_TOL


def test_a_copy_face_wound_once_round_the_tube_is_unwound():
    """One 6-node face of torus.off's dual spread round the tube (its boundary's angle sums to a turn), as two of
    armadillo -> torus.off's copy faces were. Before: 9 folds / 46 crossings left (no disc chart, and on a cylinder
    the face still winds unless its winding is cancelled against its neighbours')."""
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    mesh, target = converted("closed/torus.off"), MeshTarget(vb, tb)
    p = mesh.points.copy()
    off, fv = np.asarray(mesh.face_offsets), np.asarray(mesh.face_vertices)
    cen = np.array([p[fv[off[f] : off[f + 1]]].mean(axis=0) for f in range(len(off) - 1)])
    f = int(np.argmax(cen[:, 0]))  # on the outer equator
    n = fv[off[f] : off[f + 1]]
    rho = np.hypot(p[n, 0], p[n, 1])
    psi, r = np.arctan2(p[n, 1], p[n, 0]), np.hypot(p[n, 2], rho - 1.0)
    phi = np.arctan2(p[n, 2], rho - 1.0).mean() + 2.0 * np.pi * np.arange(len(n)) / len(n)
    p[n] = np.column_stack([(1 + r * np.cos(phi)) * np.cos(psi), (1 + r * np.cos(phi)) * np.sin(psi), r * np.sin(phi)])
    bad = SimplexMesh(target.closest(p)[0], mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    assert fold_count(bad) > 0 and mesh_self_intersections(bad).count > 20
    res = chart_untangle(bad, target, distances=surface_distances)
    assert res.taken and fold_count(res.mesh) == 0 and mesh_self_intersections(res.mesh).count == 0
    acc = fit_of(res.mesh, target, surface_distances)
    assert acc["p95_to_target"] < P95_TOL and acc["p95_from_target"] < P95_TOL


def test_own_weights_keep_a_valid_layout_and_move_only_the_bad_node():
    """Tutte with each good node's own barycentric weights (the last stage of chart_untangle) reproduces a valid
    layout where it is (the uniform layout moves every node) and puts a bad node inside its neighbours' triangle."""
    from simplex_addon.core.untangle import _grow, _tutte

    mesh = converted("closed/torus.off")
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    seed = np.zeros(mesh.n_nodes, dtype=bool)
    seed[0] = True
    region = _grow(seed, nb, 4)
    on = _grow(region, nb, 1)
    c = mesh.points[0]
    e1 = np.cross(c, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(c / np.linalg.norm(c), e1)
    xy = np.zeros((mesh.n_nodes, 2))
    xy[on] = np.column_stack([(mesh.points[on] - c) @ e1, (mesh.points[on] - c) @ e2])  # a valid chart near node 0
    uniform = _tutte(nb, region, xy)
    assert np.abs(uniform[region] - xy[region]).max() > 1e-3
    kept = _tutte(nb, region, xy, own=np.ones(mesh.n_nodes, dtype=bool))
    assert np.abs(kept[region] - xy[region]).max() < 1e-9
    moved = xy.copy()
    moved[0] = xy[nb[0, 0]] + 3.0 * (xy[nb[0, 0]] - xy[0])  # node 0 thrown outside its neighbours' triangle
    bad = np.ones(mesh.n_nodes, dtype=bool)
    bad[0] = False
    fixed = _tutte(nb, region, moved, own=bad)
    a, b, d = fixed[nb[0]]
    lam = np.linalg.solve(np.array([[b[0] - a[0], d[0] - a[0]], [b[1] - a[1], d[1] - a[1]]]), fixed[0] - a)
    assert (lam > 0).all() and lam.sum() < 1  # inside its neighbours' triangle again
