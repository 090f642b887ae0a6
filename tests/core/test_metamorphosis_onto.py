"""A spherical start lies round B, measured (issue 12: copies turned over on B).

``_onto_ellipsoid`` evens a blob's axes by their RMS and puts its farthest node on B's enclosing
ellipsoid. For a sphere sampled unevenly (a cut handle's crowded ends) that squashes it and leaves
many nodes inside B: the cut kitten's sphere on bob had 57 % of its nodes inside bob, the cut
torus.off's on a sphere 67 %, and the fit pulled such sheets onto B from both sides (kitten -> bob's
copy turned over, signed / unsigned cover -0.09 / 2.71). Each spherical start is now tried first laid
radially on the ellipsoid (every node round B) where the evened one leaves more than INSIDE_OK of its
nodes inside B (``inside_share``), the evened one next while the copy is not clean.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from simplex_addon.core import metamorphosis
from simplex_addon.core.fitting import MeshTarget
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.metamorphosis import (
    MorphPlan,
    _cut_handles,
    _even_on_sphere,
    _onto_ellipsoid,
    _spherical_embedding,
    _tried_starts,
    _variants_for,
    inside_share,
)
from simplex_addon.core.topology import MeshEditor
from tests.conftest import shared_file
from tests.meshes import converted


def _winding(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Generalised winding number of a closed triangle surface at each point (Van Oosterom and Strackee)."""
    out = []
    for q in np.array_split(points, max(1, len(points) // 64)):
        a, b, c = (tri[None, :, k] - q[:, None] for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        det = np.einsum("pti,pti->pt", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("pti,pti->pt", a, b) * lc
            + np.einsum("pti,pti->pt", b, c) * la
            + np.einsum("pti,pti->pt", c, a) * lb
        )
        out.append(np.arctan2(det, den).sum(axis=1) / (2 * np.pi))
    return np.concatenate(out)


def test_inside_share_reads_the_side_as_the_winding_number_does():
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    vb, tb = np.asarray(vb, dtype=np.float64), np.asarray(tb, dtype=np.int64)
    target = MeshTarget(vb, tb)
    rng = np.random.default_rng(3)
    q = rng.uniform(vb.min(axis=0), vb.max(axis=0), size=(300, 3))
    # points on B's vertices and edges pushed a little off, where a face normal alone gives the wrong side
    e = 1e-4 * np.linalg.norm(np.ptp(vb, axis=0))
    idx = np.linspace(0, len(vb) - 1, 60).astype(np.int64)
    nv = trimesh.Trimesh(vb, tb, process=False).vertex_normals[idx]
    q = np.vstack([q, vb[idx] + e * nv, vb[idx] - e * nv])
    inside = _winding(q, vb[tb]) > 0.5
    each = np.array([inside_share(p[None], target) for p in q]) > 0.5
    assert np.array_equal(each, inside)
    assert abs(inside_share(q, target) - inside.mean()) < 1e-12
    assert 0.1 < inside[:300].mean() < 0.9 and inside[360:].all() and not inside[300:360].any()


def test_the_radial_placement_of_a_cut_sphere_lies_round_the_target_the_evened_one_through_it():
    a = converted("closed/torus.off")
    ed = MeshEditor(a)
    _cut_handles(ed, a, 1)
    cut, _ = ed.to_mesh()
    assert cut.counts.genus == 0
    vb, tb = load_triangle_mesh(shared_file("closed/kitten.nf20k.off"))
    vb, tb = np.asarray(vb, dtype=np.float64), np.asarray(tb, dtype=np.int64)
    target = MeshTarget(vb, tb)
    sphere = _even_on_sphere(cut, _spherical_embedding(cut))  # the plan's cut start
    assert inside_share(_onto_ellipsoid(sphere, vb), target) > 0.1  # squashed through the kitten (0.19)
    x = _onto_ellipsoid(sphere, vb, radial=True)
    assert inside_share(x, target) == 0.0
    # every node on the one ellipsoid round B (the enclosing one on B's principal axes)
    cb = vb.mean(axis=0)
    _, _, vbt = np.linalg.svd(vb - cb, full_matrices=False)
    local, y = (vb - cb) @ vbt.T, (x - cb) @ vbt.T
    mid, half = 0.5 * (local.max(axis=0) + local.min(axis=0)), 0.5 * np.ptp(local, axis=0)
    r = np.linalg.norm((y - mid) / half, axis=1)
    assert np.ptp(r) < 1e-9 * r.max()
    assert trimesh.Trimesh(*_tri(cut, x), process=False).volume > 0  # not mirrored (inside out)


def _tri(mesh, points):
    from simplex_addon.core.convert import to_triangles

    m = mesh.copy()
    m.points[:] = points
    return to_triangles(m)


def test_every_start_that_may_be_a_sphere_is_followed_by_its_twin_laid_round_the_target():
    for g_a, g_b in [(0, 1), (1, 0), (1, 1), (1, 4), (2, 1), (0, 0)]:
        plain, tried = _variants_for(g_a, g_b), _tried_starts(g_a, g_b)
        assert [v for v in tried if not v.get("radial")] == plain
        for k, v in enumerate(tried):
            if v.get("radial"):
                assert tried[k - 1] == {x: y for x, y in v.items() if x != "radial"}
        assert not any(v.get("radial") and v["start"] == "own" for v in tried)


def _fake_plan(cover, crossings, folds, inside):
    acc = dict(mean_to_target=1e-4, mean_from_target=1e-4, p95_to_target=4e-4, p95_from_target=6e-4)
    return MorphPlan(
        start=SimpleNamespace(n_nodes=20000),
        target_points=np.zeros((1, 3)),
        transformation=None,
        accuracy=acc,
        genus=1,
        ends=0,
        seconds=0.0,
        folds=folds,
        intersections={"copy": crossings, "target": 0},
        cover=cover,
        start_inside=inside,
    )


@pytest.mark.parametrize("evened", ["turned", "clean", "once"])
def test_the_plan_tries_the_start_laid_round_the_target_after_a_turned_copy(monkeypatch, evened):
    """kitten -> bob's starts: blob, A's own shape and the evened cut sphere all turned over on bob."""
    calls = []

    def fake(mesh, vb, tb, *, nodes, callback, where, start, cut_all, radial=False):
        calls.append((start, cut_all, radial))
        if radial and not cut_all:
            raise metamorphosis._SameStart("no spherical start here")
        if radial:
            return _fake_plan((0.993, 0.993), 0, 0, 0.0)  # laid round bob: clean
        if cut_all:
            return dict(
                turned=_fake_plan((-0.09, 2.71), 38344, 329, 0.57),
                clean=_fake_plan((0.99, 0.99), 0, 0, 0.57),
                once=_fake_plan((0.81, 0.97), 2478, 219, 0.23),  # torus.off -> fertility's: tangled, not turned
            )[evened]
        return _fake_plan((0.58, 2.33), 20000, 300, 0.36)

    monkeypatch.setattr(metamorphosis, "_plan_morph", fake)
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    plan = metamorphosis.plan_morph(converted("closed/torus.off"), vb, tb)
    if evened == "clean":  # a clean copy from the evened start: the twin is not tried, the plan is as before
        assert ("blob", True, True) not in calls and plan.start_inside == 0.57
    elif evened == "once":  # a copy covering B once, tangled: the twin is not tried (no wrap to undo)
        assert ("blob", True, True) not in calls and plan.start_inside == 0.23
    else:
        assert calls[-2:] == [("blob", True, False), ("blob", True, True)]
        assert plan.start_inside == 0.0 and plan.folds == 0 and plan.cover[0] > 0.9
        assert "kept blob, all of A's handles cut, laid round B" in plan.warnings[-1]
        assert "57 % of its start inside it" in plan.warnings[-1]


def test_the_cut_torus_laid_round_a_sphere_gives_a_clean_copy():
    """torus.off -> a sphere with the cut torus laid round it (the evened start had 67 % inside, also clean)."""
    a = converted("closed/torus.off")
    ico = trimesh.creation.icosphere(subdivisions=3)
    vb, tb = np.asarray(ico.vertices), np.asarray(ico.faces)
    plan = metamorphosis._plan_morph(a, vb, tb, start="blob", cut_all=False, radial=True)
    assert plan.genus == 0 and plan.start_inside == 0.0
    assert plan.folds == 0 and plan.intersections["copy"] == 0
    acc = plan.accuracy
    assert max(acc["mean_to_target"], acc["mean_from_target"]) < 0.005
    assert max(acc["p95_to_target"], acc["p95_from_target"]) < 0.02
    # where the start is no sphere (A of genus 0 and closed: its blob), the twin is not planned
    with pytest.raises(metamorphosis._SameStart):
        metamorphosis._plan_morph(converted("closed/spot_triangulated.obj"), vb, tb, start="blob", radial=True)
