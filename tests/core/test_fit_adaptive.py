"""Issue 15: voxel-mean data, the bounded-error re-query, adaptive stages (T5/T6 in the log), folds, time by part,
and the data force's options for a smooth, accurate adaptive fit (data_k, data_plane, caps, ring smoothing, gaps,
lateral rejection, smoothed normals, flattening over holes)."""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import ParameterError
from simplex_addon.core.fit_evolution import lift_fit_states
from simplex_addon.core.fitting import (
    DataForce,
    FitStage,
    MeshTarget,
    PointCloudTarget,
    RefinementMap,
    adaptation_criterion,
    fit,
    fold_count,
    initial_mesh,
    load_range_scans,
    mean_edge_length,
    subsample_points,
)
from simplex_addon.core.solver import Solver, SolverParams

PARAMS = SolverParams(alpha_tangent=0.3, alpha_normal=0.2, gamma=0.3)


def ellipsoid_points(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.standard_normal((n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * [2.0, 1.0, 0.7]


def ellipsoid_distance(p):
    """Approximate distance to the ellipsoid (radial, enough to compare fits)."""
    r = np.linalg.norm(p / [2.0, 1.0, 0.7], axis=1)
    return np.abs(r - 1.0) * np.linalg.norm(p, axis=1) / np.maximum(r, 1e-12)


# ----------------------------------------------------------------------------- voxel means
def test_subsample_points_on_real_scans(shared):
    pts = load_range_scans(shared("range_scans/stanford_bunny/bun.conf"), names=["bun000.ply", "bun045.ply"])
    for n_max in (500, 5000, 20000):
        means, counts = subsample_points(pts, n_max)
        assert 0.8 * n_max <= len(means) <= n_max
        assert counts.sum() == len(pts) and (counts >= 1).all()
        # every mean is within a cell of the data: its closest scan point is near
        d = PointCloudTarget(pts).closest(means)[1]
        spacing = np.sqrt(np.ptp(pts, axis=0).prod() ** (2 / 3) / n_max)
        assert np.percentile(d, 99) < spacing
    assert len(subsample_points(pts, 10**9)[0]) == len(pts)
    tgt = PointCloudTarget(pts)
    assert tgt.subsampled(1000) is tgt.subsampled(1000)  # built once
    assert tgt.subsampled(10**9) is tgt
    assert tgt.subsampled(1000).weights.sum() == len(pts)


def test_subsample_refuses_bad_input():
    with pytest.raises(ParameterError, match="n_max"):
        subsample_points(np.zeros((5, 3)), 0)
    with pytest.raises(Exception, match="not finite"):
        subsample_points(np.array([[0.0, 0.0, np.nan]]), 1)


# ----------------------------------------------------------------------------- bounded re-query
def test_requery_fraction_error_is_bounded_and_saves_lookups():
    pts = ellipsoid_points(20000)
    tgt = PointCloudTarget(pts)
    mesh = initial_mesh(pts, 3, "sphere", scale=1.6)  # far from the data at first
    c = 0.25
    runs = {}
    for frac in (0.0, c):
        sol = Solver(mesh, PARAMS)
        force = DataForce(tgt, beta=0.3, range_edges=40.0, requery=0.1, requery_fraction=frac).attach(sol)
        for _ in range(60):
            sol.step()
            # the distance the force used, against a fresh lookup where it was used (P(t), now prev_points)
            p = sol.prev_points
            ok = force._qok
            used = np.linalg.norm(force._q - p, axis=1)[ok]
            true = tgt.closest(p)[1][ok]
            assert (used >= true - 1e-12).all()
            # moved m <= max(0.1 edge, c d0) since the lookup: too long by at most 2 m
            bound = 2 * np.maximum(0.1 * force.mean_edge(p), frac * force._qd0[ok])
            assert (used - true <= bound * (1 + 1e-9) + 1e-12).all()
        runs[frac] = (force.n_queries, sol.points.copy())
    assert runs[c][0] < 0.9 * runs[0.0][0]  # fewer lookups (16 % fewer here; 1,280 far nodes)
    # and the fits end up alike
    assert np.abs(runs[c][1] - runs[0.0][1]).max() < 0.05


# ----------------------------------------------------------------------------- folds
def test_fold_count_known_answers():
    sphere = initial_mesh(None, 4, "sphere", center=(0, 0, 0), radius=1.0)
    assert fold_count(sphere) == 0
    assert fold_count(sphere, sphere.points * [3.0, 1.0, 0.2]) == 0  # a smooth ellipsoid
    rng = np.random.default_rng(0)
    crumpled = sphere.points + rng.normal(scale=0.05, size=sphere.points.shape)
    assert fold_count(sphere, crumpled) > 100
    # two neighbours swapped: the fan triangles on their edge flip, and only around them
    p = sphere.points.copy()
    i, j = 7, int(sphere.neighbors[7, 0])
    p[[i, j]] = p[[j, i]]
    assert 2 <= fold_count(sphere, p) <= 30
    with pytest.raises(ParameterError, match="points must have shape"):
        fold_count(sphere, np.zeros((3, 3)))


# ----------------------------------------------------------------------------- adaptive stages
def adaptive_stages(n_adapt=600, coarsen=0.0):
    return [
        FitStage(2, steps=60, beta=0.4, range_edges=10.0, params=PARAMS),
        FitStage(2, steps=30, beta=0.5, range_edges=4.0, params=PARAMS, adapt_nodes=n_adapt, adapt_coarsen=coarsen),
    ]


def test_adaptive_stage_refines_where_asked_and_logs_a_replayable_transformation():
    pts = ellipsoid_points()
    res = fit(pts, adaptive_stages(), record_every=10)
    assert 560 <= res.mesh.n_nodes <= 600  # 320 + 2 per T5, up to the budget
    assert res.stages[1]["refined"] == (res.mesh.n_nodes - 320) // 2
    assert {op.group for op in res.transformation} == {"T5"}
    # the log replayed on the first stage's mesh gives the final structure
    base = res.stage_meshes[1]
    first = fit(pts, adaptive_stages()[:1])
    replayed, _ = res.transformation.apply(first.mesh)
    assert np.array_equal(replayed.neighbors, res.mesh.neighbors)
    assert np.array_equal(replayed.neighbors, base.neighbors)
    # the refinement went where the ellipsoid turns most: the ends of the long axis
    crit = adaptation_criterion(first.mesh.points, first.mesh.neighbors, PointCloudTarget(pts))
    tips = np.abs(first.mesh.points[:, 0]) > 1.5
    assert crit[tips].mean() > 2 * crit[~tips].mean()
    new = res.mesh.points[320:] if False else replayed.points[np.asarray(_.node_new_to_old) < 0]
    assert (np.abs(new[:, 0]) > 1.0).mean() > (np.abs(first.mesh.points[:, 0]) > 1.0).mean()
    # the fit is still close, at least as close as without the refinement
    assert ellipsoid_distance(res.mesh.points).mean() <= 1.05 * ellipsoid_distance(first.mesh.points).mean()
    # every state carried to the final structure; the last is the result
    lifted = lift_fit_states(res.states, [2, 2], res.adapt_maps)
    assert lifted.shape == (len(res.states), res.mesh.n_nodes, 3)
    assert np.allclose(lifted[-1], res.mesh.points)
    # stage 0's end, carried through the refinement, is where stage 1 started
    i_end0 = max(k for k, (s, _, _) in enumerate(res.states) if s == 0)
    assert np.allclose(lifted[i_end0], lifted[i_end0 + 1])
    for s in lifted:
        assert fold_count(res.mesh, s) <= 0.05 * res.mesh.n_nodes


def test_adaptive_stage_coarsens_flat_regions():
    pts = ellipsoid_points()
    res = fit(pts, adaptive_stages(n_adapt=320, coarsen=0.08))
    assert res.stages[1]["coarsened"] > 0
    assert res.mesh.n_nodes == 320 - 2 * res.stages[1]["coarsened"]
    assert {op.group for op in res.transformation} == {"T6"}


def test_adaptive_stage_errors():
    pts = ellipsoid_points(500)
    with pytest.raises(ParameterError, match="cannot be adaptive without a starting mesh"):
        fit(pts, [FitStage(2, steps=1, adapt_nodes=400)])
    with pytest.raises(ParameterError, match="its subdivisions must be the previous stage's"):
        fit(pts, [FitStage(2, steps=1), FitStage(3, steps=1, adapt_nodes=400)])
    with pytest.raises(ParameterError, match="put the adaptive stages last"):
        fit(pts, [FitStage(2, steps=1), FitStage(2, steps=1, adapt_nodes=400), FitStage(3, steps=1)])
    with pytest.raises(ParameterError, match="adaptive stage 1 step 0 has 5 nodes"):
        lift_fit_states([(1, 0, np.zeros((5, 3)))], [2, 2], {1: np.zeros((7, 3))})


def test_stages_report_time_by_part_and_voxel_data():
    pts = ellipsoid_points(20000)
    stages = [
        FitStage(2, steps=20, beta=0.4, range_edges=10.0, attraction=0.3, params=PARAMS, data_sample=8),
        FitStage(3, steps=10, beta=0.4, range_edges=4.0, params=PARAMS),
    ]
    res = fit(pts, stages)
    s0, s1 = res.stages
    assert s0["data_points"] <= 8 * 320 and s1["data_points"] == 20000
    for s in res.stages:
        parts = s["transfer_seconds"] + s["refine_seconds"] + s["force_seconds"] + s["solver_seconds"]
        assert 0 <= s["data_seconds"] + s["attraction_seconds"] <= s["force_seconds"] <= s["seconds"]
        assert parts <= s["seconds"] + 1e-6
    assert s0["attraction_seconds"] > 0 and s1["attraction_seconds"] == 0
    assert s1["transfer_seconds"] > 0


def test_attraction_cap_bounds_the_pull():
    pts = ellipsoid_points(5000)
    mesh = initial_mesh(pts, 2, "sphere", scale=1.5)
    forces = {}
    for cap in (0.0, 0.1):
        sol = Solver(mesh, PARAMS)
        f = DataForce(PointCloudTarget(pts), beta=0.0, range_edges=40.0, attraction=1.0, attraction_cap=cap).attach(sol)
        p = sol.points
        forces[cap] = np.asarray(f(p, p, sol.normals()))
        edge = f.mean_edge(p)
    full = np.linalg.norm(forces[0.0], axis=1)
    capped = np.linalg.norm(forces[0.1], axis=1)
    assert full.max() > 0.1 * edge  # the cap has work to do
    assert capped.max() <= 0.1 * edge * (1 + 1e-12)
    # same directions; unchanged where the pull was short
    short = full <= 0.1 * edge
    assert np.allclose(forces[0.1][short], forces[0.0][short])
    long_ = ~short & (full > 0)
    cos = np.einsum("ij,ij->i", forces[0.1][long_], forces[0.0][long_]) / (capped[long_] * full[long_])
    assert np.allclose(cos, 1.0)
    with pytest.raises(ParameterError, match="attraction_cap"):
        DataForce(PointCloudTarget(pts), attraction_cap=-1.0)


@pytest.mark.parametrize("centers", ["centroid", "sphere"])
def test_transfer_centers_and_the_lifter_agree(centers):
    from simplex_addon.core.fit_evolution import StateLifter
    from simplex_addon.core.fitting import transfer_to_finer

    pts = ellipsoid_points()
    coarse = initial_mesh(pts, subdivisions=2)
    coarse.points[:] += 0.01 * np.random.default_rng(1).standard_normal(coarse.points.shape)
    want = transfer_to_finer(coarse, 2, 4, centers).points
    got = StateLifter(2, 4, centers).lift(coarse.points)
    assert np.abs(got - want).max() < 1e-9 * np.ptp(want)
    inverse = transfer_to_finer(coarse, 2, 4).points
    assert np.abs(want - inverse).max() > 1e-4  # another placement indeed


def test_centroid_transfer_does_not_amplify_roughness():
    # a rough coarse fit: the exact inverse of the dual undoes the averaging and folds the finer start
    pts = ellipsoid_points()
    coarse = initial_mesh(pts, subdivisions=3)
    rng = np.random.default_rng(3)
    coarse.points[:] += 0.02 * rng.standard_normal(coarse.points.shape)
    from simplex_addon.core.fitting import transfer_to_finer

    folds = {c: fold_count(transfer_to_finer(coarse, 3, 4, c)) for c in ("inverse", "centroid")}
    assert folds["centroid"] < 0.5 * folds["inverse"]
    with pytest.raises(ParameterError, match="unknown transfer centers 'x'"):
        transfer_to_finer(coarse, 3, 4, "x")
    with pytest.raises(ParameterError, match="stage 1: unknown transfer 'x'"):
        fit(pts, [FitStage(1, steps=1), FitStage(2, steps=1, transfer="x")])


def test_states_lift_through_centroid_transfers():
    stages = [
        FitStage(1, steps=20, beta=0.3, range_edges=10.0, params=PARAMS),
        FitStage(2, steps=10, beta=0.4, range_edges=4.0, params=PARAMS, transfer="centroid"),
    ]
    res = fit(ellipsoid_points(), stages, record_every=10)
    lifted = lift_fit_states(res.states, [1, 2], None, ["inverse", "centroid"])
    i_end0 = max(k for k, (s, _, _) in enumerate(res.states) if s == 0)
    assert np.abs(lifted[i_end0] - lifted[i_end0 + 1]).max() < 1e-9  # stage 0's end is where stage 1 started
    assert np.allclose(lifted[-1], res.mesh.points)


# ----------------------------------------------------------------------------- issue 15, second round:
# the data force's options for a smooth and accurate adaptive fit
def plane_points(n=4000, noise=0.0, seed=0, half=False):
    """Points on z = 0 in [-1, 1]^2 (x <= 0 only with ``half``), with Gaussian noise along z."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-1.0, 1.0, size=(n, 2))
    if half:
        xy[:, 0] = -np.abs(xy[:, 0])
    return np.column_stack([xy, noise * rng.standard_normal(n)])


def one_node_force(force, p, normal):
    """The force on one node (a mesh of one node: no neighbours, mean edge 1)."""
    p = np.asarray(p, dtype=np.float64).reshape(1, 3)
    return np.asarray(force(p, p, np.asarray(normal, dtype=np.float64).reshape(1, 3)))[0]


def test_closest_and_mean_and_plane_match_brute_force():
    pts = plane_points(3000, noise=0.01, seed=1)
    pts[:, 2] += 0.3 * pts[:, 0]  # a tilted plane: normal along (-0.3, 0, 1)
    tgt = PointCloudTarget(pts)
    q = np.random.default_rng(2).uniform(-0.5, 0.5, size=(50, 3))
    closest, dist, mean = tgt.closest_and_mean(q, 8)
    d_all = np.linalg.norm(pts[None, :, :] - q[:, None, :], axis=2)
    order = np.argsort(d_all, axis=1)
    assert np.allclose(dist, d_all[np.arange(50), order[:, 0]])
    assert np.allclose(closest, pts[order[:, 0]])
    assert np.allclose(mean, pts[order[:, :8]].mean(axis=1))
    c2, d2, m2, normal = tgt.closest_and_plane(q, 16)
    assert np.allclose(c2, closest) and np.allclose(d2, dist)
    assert np.allclose(m2, pts[order[:, :16]].mean(axis=1))
    want = np.array([-0.3, 0.0, 1.0]) / np.linalg.norm([-0.3, 0.0, 1.0])
    assert np.allclose(np.linalg.norm(normal, axis=1), 1.0)
    assert np.abs(normal @ want).min() > 0.95  # the plane's normal, either sign
    # k = 1 is the closest point itself
    c1, d1, m1 = tgt.closest_and_mean(q, 1)
    assert np.allclose(m1, closest) and np.allclose(d1, dist)


def test_data_k_averages_the_noise_along_the_normal():
    pts = plane_points(20000, noise=0.02, seed=3)
    tgt = PointCloudTarget(pts)
    rng = np.random.default_rng(4)
    # nodes on the surface (where a fit ends): the nearest points of a node off it are biased
    # toward it, one point or sixteen
    nodes = np.column_stack([rng.uniform(-0.8, 0.8, (300, 2)), np.zeros(300)])
    errs = {}
    for k in (1, 16):
        f = DataForce(tgt, beta=1.0, range_edges=10.0, data_k=k)
        out = np.array([one_node_force(f, p, (0, 0, 1)) for p in nodes])
        assert np.allclose(out[:, :2], 0.0)  # along the normal only
        errs[k] = np.abs(out[:, 2]).mean()  # the plane is where every node is
    assert errs[16] < 0.6 * errs[1]  # measured 0.47
    with pytest.raises(ParameterError, match="data_k"):
        DataForce(MeshTarget(*trimesh_box()), data_k=4)
    with pytest.raises(ParameterError, match="data_plane"):
        DataForce(tgt, data_plane=True, data_k=2)


def trimesh_box():
    import trimesh

    box = trimesh.creation.box()
    return np.asarray(box.vertices), np.asarray(box.faces)


def test_data_plane_pulls_along_the_data_normal_not_the_mesh_normal():
    pts = plane_points(5000, seed=5)
    f = DataForce(PointCloudTarget(pts), beta=1.0, range_edges=10.0, data_k=16, data_plane=True)
    tilted = np.array([0.5, 0.0, 1.0]) / np.linalg.norm([0.5, 0.0, 1.0])
    out = one_node_force(f, (0.1, 0.2, 0.3), tilted)
    # onto the plane z = 0 along its own normal, whatever the node's normal
    assert np.allclose(out[:2], 0.0, atol=0.02) and abs(out[2] + 0.3) < 0.02


def test_data_cap_bounds_the_normal_pull():
    pts = ellipsoid_points(5000)
    mesh = initial_mesh(pts, 2, "sphere", scale=1.6)
    for cap in (0.0, 0.05):
        sol = Solver(mesh, PARAMS)
        f = DataForce(PointCloudTarget(pts), beta=1.0, range_edges=40.0, data_cap=cap).attach(sol)
        p = sol.points
        length = np.linalg.norm(f(p, p, sol.normals()), axis=1)
        edge = f.mean_edge(p)
        if cap == 0:
            assert length.max() > 0.5 * edge  # far from the data: long pulls uncapped
        else:
            assert length.max() <= cap * edge * (1 + 1e-12)
    with pytest.raises(ParameterError, match="data_cap"):
        DataForce(PointCloudTarget(pts), data_cap=-1.0)


def test_smooth_rings_is_the_lazy_mean_and_cannot_grow_a_mode():
    mesh = initial_mesh(None, 3, "sphere", center=(0, 0, 0), radius=1.0)
    sol = Solver(mesh, PARAMS)
    f = DataForce(PointCloudTarget(mesh.points), smooth_rings=3).attach(sol)
    n = mesh.n_nodes
    assert np.allclose(f._smooth(np.ones(n)), 1.0)  # a constant is kept
    impulse = np.zeros(n)
    impulse[5] = 1.0
    s = f._smooth(impulse)
    assert abs(s.sum() - 1.0) < 1e-12  # three-regular: the lazy mean keeps the total
    assert s[5] < 1.0 and (s > 0).sum() > 4  # and spreads it over rings
    one = f._smooth(impulse, passes=1)
    assert np.isclose(one[5], 0.5) and np.allclose(one[mesh.neighbors[5]], 1.0 / 6.0)
    # no mode grows, none turns around: the operator's eigenvalues lie in [0, 1]
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.standard_normal(n)
        y = f._smooth(x, passes=1)
        assert np.linalg.norm(y) <= np.linalg.norm(x) + 1e-12
        assert float(x @ y) >= -1e-12
    rows = f._smooth(np.stack([impulse, 2 * impulse]))  # coordinate rows at once
    assert np.allclose(rows[1], 2 * s)


def test_attraction_gap_leaves_covered_data_alone():
    pts = ellipsoid_points(6000)
    mesh = initial_mesh(pts, 3, "sphere", scale=1.0)
    sol = Solver(mesh, PARAMS)
    # the mesh's own nodes as data: every point is on a node, nothing is uncovered
    near = np.vstack([mesh.points, mesh.points[:1] * 1.2])  # one point a fifth of the radius outside
    f = DataForce(PointCloudTarget(near), beta=0.0, range_edges=100.0, attraction=1.0, attraction_gap=1.0).attach(sol)
    p = sol.points
    out = f(p, p, sol.normals())
    moved = np.flatnonzero(np.linalg.norm(out, axis=1) > 0)
    assert list(moved) == [int(np.argmin(np.linalg.norm(p - near[-1], axis=1)))]
    f0 = DataForce(PointCloudTarget(near + 1e-3), beta=0.0, range_edges=100.0, attraction=1.0)
    f0.attach(Solver(mesh, PARAMS))
    assert (np.linalg.norm(f0(p, p, sol.normals()), axis=1) > 0).sum() > 0.9 * mesh.n_nodes  # without the gap


def test_attraction_rings_smooth_the_attraction_alone():
    pts = ellipsoid_points(8000)
    mesh = initial_mesh(pts, 2, "sphere", scale=1.3)
    out = {}
    for rings in (None, 0, 3):
        sol = Solver(mesh, PARAMS)
        f = DataForce(PointCloudTarget(pts), beta=0.0, range_edges=40.0, attraction=1.0, attraction_rings=rings)
        f.attach(sol)
        p = sol.points
        out[rings] = np.asarray(f(p, p, sol.normals()))
        if rings == 3:
            raw = f._attraction(p, f.range_edges * f.mean_edge(p))
            assert np.allclose(out[3], f._smooth(np.ascontiguousarray(raw.T), 3).T)
    assert np.array_equal(out[None], out[0])  # default: smooth_rings, here 0
    assert not np.allclose(out[3], out[0])
    with pytest.raises(ParameterError, match="attraction_rings"):
        DataForce(PointCloudTarget(pts), attraction_rings=-1)


def test_attraction_normal_keeps_only_the_normal_part():
    pts = ellipsoid_points(8000)
    mesh = initial_mesh(pts, 2, "sphere", scale=1.3)
    sol = Solver(mesh, PARAMS)
    f = DataForce(PointCloudTarget(pts), beta=0.0, range_edges=40.0, attraction=1.0, attraction_normal=True).attach(sol)
    p, nrm = sol.points, sol.normals()
    out = f(p, p, nrm)
    assert np.abs(out).max() > 0
    tangential = out - nrm * np.einsum("ij,ij->i", out, nrm)[:, None]
    assert np.abs(tangential).max() < 1e-12


def test_lateral_edges_reject_the_rim_seen_from_beyond():
    pts = plane_points(20000, half=True, seed=6)  # data only where x <= 0
    f = DataForce(PointCloudTarget(pts), beta=1.0, range_edges=100.0, lateral_edges=0.05)
    up = (0.0, 0.0, 1.0)
    over = one_node_force(f, (-0.5, 0.0, 0.1), up)  # above the data: pulled down as before
    assert abs(over[2] + 0.1) < 1e-2
    beyond = one_node_force(f, (0.6, 0.0, 0.1), up)  # past the rim: its closest point is 0.6 to the side
    assert np.allclose(beyond, 0.0)
    plain = DataForce(PointCloudTarget(pts), beta=1.0, range_edges=100.0)
    assert one_node_force(plain, (0.6, 0.0, 0.1), up)[2] < -0.05  # the rim drags it without the test


def test_normal_rings_smooth_the_direction_of_the_pull():
    mesh = initial_mesh(None, 3, "sphere", center=(0, 0, 0), radius=1.0)
    pts = initial_mesh(None, 5, "sphere", center=(0, 0, 0), radius=0.9).points
    rng = np.random.default_rng(7)
    sol = Solver(mesh, PARAMS)
    f = DataForce(PointCloudTarget(pts), beta=1.0, range_edges=40.0, normal_rings=4).attach(sol)
    p = sol.points
    radial = p / np.linalg.norm(p, axis=1, keepdims=True)
    noisy = radial + 0.2 * rng.standard_normal(p.shape)
    noisy /= np.linalg.norm(noisy, axis=1, keepdims=True)
    out = f(p, p, noisy)
    direction = out / np.linalg.norm(out, axis=1, keepdims=True)
    # the pull follows the smoothed normals, much closer to the true (radial) ones than the noisy normals
    assert np.abs(np.einsum("ij,ij->i", direction, radial)).mean() > np.einsum("ij,ij->i", noisy, radial).mean()
    assert np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", direction, radial)), 0, 1)).max() < 0.5


def test_flat_beyond_flattens_the_nodes_over_a_hole():
    pts = ellipsoid_points(6000)
    pts = pts[pts[:, 0] < 1.2]  # a hole: one end of the long axis has no data
    stages = [
        FitStage(2, steps=60, beta=0.4, range_edges=10.0, params=PARAMS),
        FitStage(3, steps=20, beta=0.5, range_edges=2.0, params=PARAMS, flat_beyond=1.5),
    ]
    res = fit(pts, stages)
    assert res.stages[0]["flattened"] == 0
    assert res.stages[1]["flattened"] > 0
    far = PointCloudTarget(pts).closest(res.mesh.points)[1] > 0.3
    assert far.any() and (res.mesh.points[far, 0] > 1.0).all()  # the flattened side is the hole's


def test_adaptation_map_gives_the_refined_positions():
    pts = ellipsoid_points()
    res = fit(pts, adaptive_stages(n_adapt=700))
    first = fit(pts, adaptive_stages()[:1])
    m = res.adapt_maps[1]
    assert m.shape == (res.stage_meshes[1].n_nodes, first.mesh.n_nodes)
    # the stage starts from the map of the previous fit
    assert np.abs(m @ first.mesh.points - res.stage_meshes[1].points).max() < 1e-12
    # its linear part: new nodes at their edges' midpoints, chains of T5 on T5 nodes resolved to the old nodes
    lin = m.linear
    assert lin.shape == m.shape
    assert np.allclose(np.asarray(lin.sum(axis=1)).ravel(), 1.0)
    # old nodes keep their positions; new ones are off the chords by at most a quarter of the edge
    chord = lin @ first.mesh.points
    old = np.asarray((lin == 1.0).sum(axis=1)).ravel() == 1
    assert np.array_equal((m @ first.mesh.points)[old], chord[old])
    off = np.linalg.norm((m @ first.mesh.points) - chord, axis=1)
    assert off[~old].max() > 0 and off.max() < 0.25 * mean_edge_length(first.mesh.points, first.mesh.neighbors)


def test_the_adaptive_schedule_stays_within_the_node_budget_and_is_the_clis():
    from simplex_addon.cli import _fit_stages
    from simplex_addon.core.fitting import adaptive_stages as schedule

    st = schedule()
    assert [s.subdivisions for s in st] == [3, 4, 5, 5, 5]
    assert max(s.adapt_nodes for s in st) <= 50_000
    assert all(s.transfer == "centroid" for s in st[1:3])
    assert _fit_stages(5, None, "adaptive") == st


def test_refinement_map_puts_t5_nodes_on_the_sphere_and_unfolds_what_chord_midpoints_fold():
    from simplex_addon.core.topology import MeshEditor
    from simplex_addon.core.transform import adapt_resolution

    m = initial_mesh(None, 3, "sphere", center=(0, 0, 0), radius=1.0)
    m.points[:] /= np.linalg.norm(m.points, axis=1)[:, None]
    ed = MeshEditor(m)
    rng = np.random.default_rng(0)
    steps = None
    for _ in range(4):  # T5 on T5 nodes: chains of several levels
        t = adapt_resolution(ed, refine_above=0.5, residual=rng.random(ed.n_node_ids), max_operations=m.n_nodes // 3)
        steps = t if steps is None else steps + t
    out, idm = ed.to_mesh()
    rm = RefinementMap(steps, np.arange(m.n_nodes), np.asarray(idm.node_ids), m.neighbors)
    chord, curved = rm.linear @ m.points, rm @ m.points
    assert np.allclose(chord, out.points)  # the editor put them at the midpoints
    radius_error = lambda q: np.abs(np.linalg.norm(q, axis=1) - 1.0).max()  # noqa: E731
    assert radius_error(curved) < 0.1 * radius_error(chord)
    assert fold_count(out, chord) > 40  # small faces beside refined ones turn over on the chords
    assert fold_count(out, curved) == 0
    with pytest.raises(ParameterError, match="points must have shape"):
        rm @ np.zeros((3, 3))


def test_refine_faces_batches_t5_that_replay_one_by_one():
    from simplex_addon.core.errors import TopologyError
    from simplex_addon.core.topology import MeshEditor, Transformation

    m = initial_mesh(None, 3, "sphere", center=(0, 0, 0), radius=1.0)
    faces = np.random.default_rng(3).permutation(m.n_faces)[: int(0.7 * m.n_faces)]
    ed = MeshEditor(m)
    recs = ed.refine_faces(faces)
    out = ed.check()  # valid and oriented
    assert len(recs) == len(faces) and out.n_nodes == m.n_nodes + 2 * len(faces)
    assert sorted(r.args["face"] for r in recs) == sorted(faces.tolist())  # every listed face, once
    assert {(r.kind, r.group) for r in recs} == {(2, "T5")}
    # no two T5s of one round touch a node, so the records replay one by one to the same mesh
    replayed, _ = Transformation(recs).apply(m)
    assert np.array_equal(replayed.neighbors, out.neighbors)
    assert np.array_equal(replayed.points, out.points)
    back, _ = Transformation(recs).inverse().apply(out)
    assert np.array_equal(back.neighbors, m.neighbors) and np.allclose(back.points, m.points)
    # each split across a pair of opposite edges, as refine_face splits: the sizes stay balanced
    one = MeshEditor(m)
    for f in faces:
        one.refine_face(int(f))
    sizes, sizes_one = np.diff(out.face_offsets), np.diff(one.check().face_offsets)
    assert sizes.max() <= sizes_one.max() + 1 and abs(sizes.std() - sizes_one.std()) < 0.1
    with pytest.raises(TopologyError, match="listed twice"):
        MeshEditor(m).refine_faces([1, 1])
    with pytest.raises(TopologyError, match="does not exist"):
        MeshEditor(m).refine_faces([0, 10**6])


def test_adaptation_criterion_counts_the_data_the_mesh_misses():
    m = initial_mesh(None, 3, "sphere", center=(0, 0, 0), radius=1.0)
    p = m.points / np.linalg.norm(m.points, axis=1, keepdims=True)
    rng = np.random.default_rng(0)
    on = rng.standard_normal((20000, 3))
    on /= np.linalg.norm(on, axis=1, keepdims=True)
    hollow = np.array([0.8, 0.0, 0.0]) + 0.02 * rng.standard_normal((50, 3))  # under the surface, unreached
    data = np.concatenate([on, hollow])
    target = PointCloudTarget(data)
    plain = adaptation_criterion(p, m.neighbors, target)
    both = adaptation_criterion(p, m.neighbors, target, reverse_points=data)
    over = p[:, 0] > 0.95  # the nodes over the hollow
    # each node's closest data point is on the sphere: the plain residual does not see the hollow
    assert plain[over].max() < 2 * np.median(plain)
    # the hollow lies ~0.2 (several edges) under the tangent plane of its closest node, one over it
    assert over[np.argmax(both)] and both.max() > 2 * both[~over].max()
    # elsewhere the data lie on the tangent planes up to the curvature: little added
    far = p[:, 0] < 0.5
    assert np.abs(both[far] - plain[far]).max() < 0.1


def test_gap_attraction_skips_the_points_within_the_gap_and_gives_the_same_pull():
    m = initial_mesh(None, 3, "sphere", center=(0, 0, 0), radius=1.0)
    rng = np.random.default_rng(5)
    data = rng.standard_normal((8000, 3))
    data /= np.linalg.norm(data, axis=1, keepdims=True)
    data[:400] *= 1.3  # a part the mesh has not reached
    solver = Solver(m, PARAMS)
    kept = DataForce(PointCloudTarget(data), beta=0.0, attraction=0.5, attraction_gap=1.0).attach(solver)
    kept.attraction_every = 1  # refreshed every call
    p = m.points.copy()
    for _ in range(6):
        p = p + 0.01 * rng.standard_normal(p.shape)  # the mesh moves between refreshes
        n = p / np.linalg.norm(p, axis=1, keepdims=True)
        got = kept(p, p, n)
        fresh = DataForce(PointCloudTarget(data), beta=0.0, attraction=0.5, attraction_gap=1.0)
        fresh.neighbors = m.neighbors
        want = fresh(p, p, n)
        assert np.array_equal(got, want) and np.abs(got).max() > 0
    # after the first refresh only the points beyond the gap of their last node are looked up
    assert kept.n_attraction_lookups < len(data) + 5 * 0.1 * len(data)  # 8,000 + 5 x ~480


def _folded_reference(mesh, p):
    """folded_nodes written out plainly (np.add.at sums), to check FoldTest's bincounts against."""
    from simplex_addon.core.geometry import fan_triangles

    corners, fid = fan_triangles(mesh.face_offsets, mesh.face_vertices, ~np.asarray(mesh.face_is_end))
    sizes = np.diff(mesh.face_offsets)
    cen = np.zeros((len(sizes), 3))
    np.add.at(cen, np.repeat(np.arange(len(sizes)), sizes), p[mesh.face_vertices])
    cen /= sizes[:, None]
    tri = np.cross(p[corners[:, 0]] - cen[fid], p[corners[:, 1]] - cen[fid])
    area = np.zeros((len(sizes), 3))
    np.add.at(area, fid, tri)
    flipped = np.einsum("ij,ij->i", tri, area[fid]) < 0
    out = np.zeros(len(p), dtype=bool)
    out[corners[flipped].ravel()] = True
    return out


def test_fold_test_reused_on_many_states_is_folded_nodes():
    from simplex_addon.core.fitting import FoldTest, folded_nodes

    m = initial_mesh(None, 3, "sphere", center=(0, 0, 0), radius=1.0)
    test = FoldTest(m)
    rng = np.random.default_rng(1)
    for scale in (0.0, 0.03, 0.05, 0.2):
        p = m.points + rng.normal(scale=scale, size=m.points.shape)
        want = _folded_reference(m, p)
        assert np.array_equal(test(p), want) and np.array_equal(folded_nodes(m, p), want)
        assert (want.sum() == 0) == (scale == 0.0)
    with pytest.raises(ParameterError, match="points must have shape"):
        test(np.zeros((3, 3)))


def test_an_adaptive_stage_carries_the_old_nodes_closest_points():
    from simplex_addon.core.topology import MeshEditor

    m = initial_mesh(None, 3, "sphere", center=(0, 0, 0), radius=1.05)
    rng = np.random.default_rng(2)
    data = rng.standard_normal((20000, 3))
    data /= np.linalg.norm(data, axis=1, keepdims=True)
    target = PointCloudTarget(data)
    opts = dict(beta=0.5, data_k=8, requery=0.5)
    before = DataForce(target, **opts).attach(Solver(m, PARAMS))
    nrm = m.points / np.linalg.norm(m.points, axis=1, keepdims=True)
    before(m.points, m.points, nrm)
    ed = MeshEditor(m)
    ed.refine_faces(rng.permutation(m.n_faces)[:200])
    out, idm = ed.to_mesh()
    row_of = np.full(ed.n_node_ids, -1)
    row_of[np.asarray(idm.node_ids)] = np.arange(out.n_nodes)
    rows = row_of[np.arange(m.n_nodes)]
    assert (rows >= 0).all() and np.allclose(out.points[rows], m.points)  # old nodes kept, where they were
    carried = DataForce(target, **opts).attach(Solver(out, PARAMS))
    assert carried.carry_lookups(before, np.arange(m.n_nodes), rows, out.points) == m.n_nodes
    fresh = DataForce(target, **opts).attach(Solver(out, PARAMS))
    n2 = out.points / np.linalg.norm(out.points, axis=1, keepdims=True)
    got, want = carried(out.points, out.points, n2), fresh(out.points, out.points, n2)
    assert np.array_equal(got, want)  # the same closest points: the old nodes have not moved
    assert carried.n_queries == out.n_nodes - m.n_nodes and fresh.n_queries == out.n_nodes
    # other data, or another lookup: nothing carried
    assert DataForce(PointCloudTarget(data), **opts).carry_lookups(before, [0], [0], out.points) == 0
    assert DataForce(target, beta=0.5, data_k=1).carry_lookups(before, [0], [0], out.points) == 0
    # in a fit: the second adaptive stage looks up fewer nodes than it has at its first step
    pts = ellipsoid_points(20000)
    stages = adaptive_stages() + [FitStage(2, steps=1, beta=0.5, range_edges=4.0, params=PARAMS, adapt_nodes=800)]
    res = fit(pts, stages)
    assert res.stages[2]["carried_lookups"] == res.stages[1]["nodes"]
    # the new nodes, and the old ones that moved over the re-query distance in stage 1's last step
    assert res.stages[2]["nodes"] - res.stages[1]["nodes"] <= res.stages[2]["queries"] < res.stages[2]["nodes"]
    assert res.stages[1]["carried_lookups"] == res.stages[0]["nodes"]  # from the icosphere stage: the same data
    assert res.stages[0]["carried_lookups"] == 0


# ----------------------------------------------------------------------------- the data's node budget
def test_a_small_cloud_is_not_refined_past_what_its_points_support(shared):
    from dataclasses import replace

    from simplex_addon.core.fitting import adaptive_stages as schedule
    from simplex_addon.core.fitting import data_node_budget, load_points

    refine = [st for st in schedule() if st.adapt_nodes]
    assert [st.adapt_points_per_node for st in refine] == [0.0, 0.0]  # the schedule itself is not capped
    # at 4 points a node the six bunny scans (218,020 points) keep the schedule's budget: the same fit, bit for bit
    scans = PointCloudTarget(load_range_scans(shared("range_scans/stanford_bunny/bun.conf"), missing=[]))
    assert len(scans.points) == 218020
    assert [data_node_budget(scans, st.adapt_nodes, 4.0) for st in refine] == [35000, 49800]
    # a partial view of 13,704 points gets fewer nodes than points (none past the icosphere's 20,480)
    milk = PointCloudTarget(load_points(shared("point_clouds/pcl/milk.ply")))
    budgets = [data_node_budget(milk, st.adapt_nodes, 4.0) for st in refine]
    assert budgets == [3426, 3426] and budgets[0] < len(milk.points) == 13704
    # a surface has every point; no cap asked: no cap
    assert data_node_budget(MeshTarget(*trimesh_box()), 49800, 4.0) == 49800
    assert data_node_budget(milk, 49800, 0.0) == 49800

    # in the fit: 1,000 points, asked 600 nodes from 320, at most 2 points a node -> 500, reported
    pts = ellipsoid_points(1000)
    capped = fit(pts, [adaptive_stages()[0], replace(adaptive_stages()[1], adapt_points_per_node=2.0)])
    assert 480 <= capped.mesh.n_nodes <= 500
    assert (capped.stages[1]["nodes_asked"], capped.stages[1]["node_budget"]) == (600, 500)
    assert capped.stages[0]["node_budget"] == capped.stages[0]["nodes_asked"] == 0
    free = fit(pts, adaptive_stages())  # without the cap
    assert free.mesh.n_nodes > 560 and free.stages[1]["node_budget"] == 600
