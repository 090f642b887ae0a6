"""core.untangle: a fitted copy's folds and crossings relaxed out on its target (issue 12, item 3).

The fits are real meshes of ../shared/data on themselves (their simplex duals, whose nodes lie
on the triangles), crumpled where a fit crumples: a disc of nodes turned over on the surface
(mirrored across a line of the tangent plane, a sheet facing against B with folds at its rim)
or shoved sideways by its radius (piled onto its neighbours). The repair must remove the folds
and crossings, keep the fit within the issue's targets, keep the structure, and leave a clean
mesh, and a copy wrapping B twice, as they are.
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core.errors import ParameterError
from simplex_addon.core.fitting import MeshTarget, fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.mesh import SimplexMesh
from simplex_addon.core.metamorphosis import surface_distances
from simplex_addon.core.untangle import (
    EVEN_RINGS,
    MEAN_TOL,
    P95_TOL,
    _grow,
    bad_nodes,
    even_crowd,
    untangle,
    untangle_copy,
)
from tests.conftest import shared_file
from tests.meshes import converted


def _fit_on_itself(rel: str):
    vb, tb = load_triangle_mesh(shared_file(rel))
    return converted(rel), MeshTarget(vb, tb)


def _crumpled(mesh: SimplexMesh, target: MeshTarget, how: str, rings: int, node: int = 0):
    """``mesh`` with the disc of ``rings`` rings round ``node`` crumpled on the target (see the module)."""
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    seed = np.zeros(mesh.n_nodes, dtype=bool)
    seed[node] = True
    disc = _grow(seed, nb, rings)
    c = mesh.points[node]
    _, _, tri, _ = target.closest(c[None], return_triangles=True)
    v, t = target.vertices, target.triangles[tri[0]]
    n = np.cross(v[t[1]] - v[t[0]], v[t[2]] - v[t[0]])
    a = np.cross(n, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    p = mesh.points.copy()
    d = p[disc] - c
    if how == "mirror":
        p[disc] = c + d - 2.0 * np.outer(d @ a, a)
    else:  # shove
        r = np.linalg.norm(d, axis=1)
        p[disc] += 0.8 * r.max() * (1.0 - r / r.max())[:, None] * a
    p[disc] = target.closest(p[disc])[0]
    return SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end), disc


@pytest.mark.parametrize(
    "rel, how, rings",
    [
        ("closed/torus.off", "mirror", 4),
        ("closed/torus.off", "shove", 8),
        ("closed/spot_triangulated.obj", "mirror", 6),
    ],
)
def test_a_crumpled_fit_of_a_real_mesh_is_relaxed_out_on_its_target(rel, how, rings):
    mesh, target = _fit_on_itself(rel)
    bad, disc = _crumpled(mesh, target, how, rings)
    folds0, cross0 = fold_count(bad), mesh_self_intersections(bad).count
    assert folds0 > 5 and cross0 > 20  # the crumple is a real one
    res = untangle(bad, target, distances=surface_distances)
    out = res.mesh
    assert res.taken and res.folds == (folds0, 0) and res.crossings == (cross0, 0)
    assert fold_count(out) == 0 and mesh_self_intersections(out).count == 0
    # positions only: the structure is the input's, every node keeps its three neighbours
    assert np.array_equal(out.neighbors, bad.neighbors) and np.array_equal(out.face_is_end, bad.face_is_end)
    before, after = res.accuracy
    for way in ("to_target", "from_target"):
        assert after[f"mean_{way}"] < MEAN_TOL and after[f"p95_{way}"] < P95_TOL
        assert after[f"p95_{way}"] <= 1.05 * before[f"p95_{way}"]  # not worse than the crumpled fit
    # the repair is local: nothing moved further than 16 rings beyond the crumple (the widest region)
    far = ~_grow(disc, np.asarray(mesh.neighbors), 18)
    assert np.array_equal(out.points[far], bad.points[far])
    assert 0 < res.moved < mesh.n_nodes // 2


def test_a_clean_fit_comes_back_unchanged():
    mesh, target = _fit_on_itself("closed/torus.off")
    assert fold_count(mesh) == 0 and mesh_self_intersections(mesh).count == 0
    res = untangle(mesh, target, distances=surface_distances)
    assert res.mesh is mesh and not res.taken and res.moved == 0
    assert res.folds == (0, 0) and res.crossings == (0, 0)


def test_a_copy_wrapping_the_target_twice_is_left_as_it_is():
    """A torus laid twice round torus.off's axis (a double cover): no local repair unwinds it."""
    mesh, target = _fit_on_itself("closed/torus.off")
    x, y, z = mesh.points.T
    theta, rho = np.arctan2(y, x), np.hypot(x, y) - 1.0  # torus.off: R = 1, r = 0.25 round z
    p = np.stack([(1.0 + rho) * np.cos(2 * theta), (1.0 + rho) * np.sin(2 * theta), z], axis=1)
    wrapped = SimplexMesh(target.closest(p)[0], mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    res = untangle(wrapped, target, distances=surface_distances)
    assert res.cover[0] == pytest.approx(2.0, abs=0.1)
    assert res.mesh is wrapped and not res.taken and "wraps it more than once" in res.note


def test_bad_positions_and_target_are_refused():
    mesh, target = _fit_on_itself("closed/torus.off")
    p = mesh.points.copy()
    p[[3, 7]] = np.nan
    with pytest.raises(ParameterError, match="2 node positions are not finite.*node 3"):
        bad = SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
        untangle(bad, target, distances=surface_distances)
    with pytest.raises(ParameterError, match="MeshTarget or"):
        untangle(mesh, 5, distances=surface_distances)
    with pytest.raises(ParameterError, match="distances=core.metamorphosis.surface_distances"):
        untangle(mesh, target)


def test_a_crowd_is_evened_on_the_target_around_its_bad_nodes():
    """even_crowd: the areas evened within EVEN_RINGS rings of the bad nodes lower the folds and crossings."""
    mesh, target = _fit_on_itself("closed/torus.off")
    bad, _ = _crumpled(mesh, target, "shove", 8)
    folds0, cross0 = fold_count(bad), mesh_self_intersections(bad).count
    res = even_crowd(bad, target, distances=surface_distances)
    out = res.mesh
    assert res.taken and res.folds[0] == folds0 and res.crossings[0] == cross0
    assert fold_count(out) == res.folds[1] <= folds0 and mesh_self_intersections(out).count == res.crossings[1]
    assert res.crossings[1] <= cross0
    assert res.folds[1] + res.crossings[1] < 0.5 * (folds0 + cross0)
    assert np.array_equal(out.neighbors, bad.neighbors)
    for way in ("to_target", "from_target"):
        assert res.accuracy[1][f"mean_{way}"] < MEAN_TOL and res.accuracy[1][f"p95_{way}"] < P95_TOL
    # only the region moved: the bad nodes grown by EVEN_RINGS rings
    was_bad = bad_nodes(bad)[0]
    far = ~_grow(was_bad, np.asarray(mesh.neighbors), EVEN_RINGS)
    assert np.array_equal(out.points[far], bad.points[far]) and res.moved > 0


def test_untangle_copy_leaves_a_clean_fit_as_it_is():
    mesh, target = _fit_on_itself("closed/torus.off")
    assert untangle_copy(mesh, target, surface_distances) is mesh
    res = even_crowd(mesh, target, distances=surface_distances)
    assert res.mesh is mesh and not res.taken and res.note == "nothing to even"
