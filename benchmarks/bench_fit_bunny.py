"""Fit the Stanford bunny range scans and measure against Stanford's reconstruction and screened Poisson.

The scans are read through the original ``bun.conf`` exactly as
``cli fit --scans`` reads them (the scans it lists that are not distributed
are left out, as the CLI does with a warning; the benchmark prints how many of
the conf's scans it found and read, and names the missing ones: six of ten
are distributed, ``top2``, ``top3``, ``chin`` and ``ear_back`` are not), the stages are the CLI's
(``cli._fit_stages(resolution, None, schedule)``), and the fit is
:func:`simplex_addon.core.fitting.fit`, all in this process.

Metric (issues 3 and 15): for every vertex of ``open/bun_zipper.ply`` that
has scan data within 1 mm, its distance to the fitted surface (the simplex
mesh rendered as triangle fans from sphere-lifted face centres,
:func:`to_triangles`; Poisson's triangles as they are). Mean and 95th
percentile as fractions of the bunny's bounding-box diagonal. Every row also gives the p95 over
the reference vertices where our scans agree with the reference (within 0.04 % of the diagonal
of the plane of their 16 nearest scan points, about 88 % of them): the reference is zippered from
all ten scans, and where it and our six disagree the distance measures the data, not the fit.

Screened Poisson (Open3D, a benchmark-only dependency: ``.venv/bin/pip install
open3d-cpu``; never imported by the add-on or the tests) runs on the same
points in the same process, at depths 7 and 8. Normals from the scans: each
scan's normals by Open3D's default estimate (30 nearest neighbours), turned
toward that scan's viewing direction (the scanner's +z axis in the world
frame, ``R(q)^T e_z``). Without Open3D the Poisson rows are skipped with a
message.

Per fit stage it prints the time by part: the move to the stage's resolution
(transfer, or T5/T6 refinement), closest-point lookups, the data-to-node
attraction, and the solver steps without the data force. With ``--folds`` the
fit records a state every 25 steps (what a bake records) and counts folded
nodes (:func:`fold_count`) in every one, on its stage's own structure and as
baked (lifted to the final structure, :func:`lift_fit_states`). A second
table splits the distances by the height of the reference vertex: the base
(lowest 10 %), the body, the ears (top 30 %).

    .venv/bin/python benchmarks/bench_fit_bunny.py [--schedules adaptive,accurate] [--resolution 5]
        [--depths 7,8] [--folds] [--no-poisson] [--ablation adaptive] [--spread=-300,-200,-100,0,100,200] [--floor]

With ``--spread`` the adaptive stages are rerun from the icosphere stages' fit with the last
refinement's node budget moved by each offset (at most 50,000 nodes): the p95's spread over
nearby budgets, which says whether a target is met with a margin or at one lucky budget. With
``--floor`` it also measures the scans' own local surfaces (a least-squares plane and quadric of
each reference vertex's nearest scan points) at the reference vertices: what a surface that
follows these scans can reach.

Targets (issue 15, never asserted in tests): at most 50,000 nodes, mean <=
0.032 % and p95 <= 0.074 % of the diagonal, time <= 5x Poisson depth 7's in
the same run; every baked state free of folds.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from simplex_addon.cli import _fit_stages  # noqa: E402
from simplex_addon.core import to_triangles  # noqa: E402
from simplex_addon.core.fit_evolution import lift_fit_states  # noqa: E402
from simplex_addon.core.fitting import (  # noqa: E402
    FoldTest,
    MeshTarget,
    PointCloudTarget,
    check_fit_points,
    fit,
    fold_count,
    load_points,
    load_range_scans,
)

DATA = REPO.parent / "shared" / "data"
TARGET_MEAN, TARGET_P95, TARGET_NODES, TARGET_TIME_RATIO = 0.032, 0.074, 50_000, 5.0


class Metric:
    """Distances from Stanford's reconstruction (vertices with scan data within 1 mm) to a surface."""

    def __init__(self, data: Path, scans: np.ndarray):
        import trimesh

        z = trimesh.load(str(data / "open" / "bun_zipper.ply"), process=False)
        zv = load_points(data / "open" / "bun_zipper.ply")[np.unique(np.asarray(z.faces).ravel())]
        self.diag = float(np.linalg.norm(np.ptp(zv, axis=0)))
        self.n_all = len(zv)
        self.vertices = zv[PointCloudTarget(scans).closest(zv)[1] <= 1e-3]
        self.agree = _scans_agree(self.vertices, scans, AGREE * self.diag)

    def __call__(self, vertices, triangles):
        d = MeshTarget(vertices, triangles).closest(self.vertices)[1]
        self.last = d
        return 100 * d.mean() / self.diag, 100 * np.percentile(d, 95) / self.diag

    def p95_agree(self, d=None):
        """The p95 (% of the diagonal) of the last distances, over the vertices where the scans agree."""
        d = self.last if d is None else d
        return 100 * np.percentile(d[self.agree], 95) / self.diag

    def regions(self, d=None):
        """Mean and p95 (% of the diagonal) of the last distances by height: base, body, ears."""
        d = self.last if d is None else d
        y = self.vertices[:, 1]  # the bunny's up axis
        h = (y - y.min()) / np.ptp(y)
        parts = {"base (lowest 10 %)": h < 0.1, "body": (h >= 0.1) & (h <= 0.7), "ears (top 30 %)": h > 0.7}
        return {k: (100 * d[m].mean() / self.diag, 100 * np.percentile(d[m], 95) / self.diag) for k, m in parts.items()}


AGREE = 0.04 / 100  # of the diagonal: a reference vertex this close to its scans' local plane "agrees"


def _scans_agree(vertices, scans, tol: float, k: int = 16) -> np.ndarray:
    """Reference vertices within ``tol`` of the Gaussian-weighted plane of their ``k`` nearest scan points.

    Elsewhere the reference (zippered from all of bun.conf's scans, four of which are not
    distributed) and the scans we have disagree, and a surface that follows our scans is off the
    reference whatever the method: a p95 over the agreeing vertices measures the fit, not the data.
    """
    from scipy.spatial import cKDTree

    dd, ii = cKDTree(scans).query(vertices, k=k)
    P = scans[ii]
    w = np.exp(-np.square(dd / np.maximum(dd[:, k // 2 : k // 2 + 1], 1e-300)))
    c = np.einsum("nk,nki->ni", w, P) / w.sum(axis=1)[:, None]
    X = (P - c[:, None]) * np.sqrt(w)[:, :, None]
    n = np.linalg.eigh(np.einsum("nki,nkj->nij", X, X))[1][:, :, 0]
    return np.abs(np.einsum("ij,ij->i", vertices - c, n)) <= tol


def read_conf(conf: Path):
    """(name, t, q) of the conf's scans that are present, in file order."""
    out = []
    for line in conf.read_text().splitlines():
        f = line.split()
        if f and f[0] == "bmesh" and (conf.parent / f[1]).is_file():
            out.append((f[1], np.array(f[2:5], float), np.array(f[5:9], float)))
    return out


def poisson_rows(conf: Path, parts, depths, metric):
    try:
        import open3d as o3d
    except ImportError as exc:
        print(
            f"Poisson skipped: Open3D is not installed ({exc}); `.venv/bin/pip install open3d-cpu` "
            "(a benchmark-only dependency)"
        )
        return []
    from scipy.spatial.transform import Rotation

    t0 = time.perf_counter()
    cloud = o3d.geometry.PointCloud()
    for (_, _, q), part in zip(read_conf(conf), parts):
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(part))
        pc.estimate_normals()
        # the scanner looks along its -z: normals toward its +z axis, in the world frame (row form of R^T e_z)
        pc.orient_normals_to_align_with_direction(Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()[2])
        cloud += pc
    t_normals = time.perf_counter() - t0
    rows = []
    for depth in depths:
        t1 = time.perf_counter()
        m, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(cloud, depth=depth)
        t = time.perf_counter() - t1
        v, tri = np.asarray(m.vertices), np.asarray(m.triangles)
        mean, p95 = metric(v, tri)
        regions = metric.regions()
        p95_agree = metric.p95_agree()
        rows.append(
            dict(
                regions=regions,
                name=f"screened Poisson, Open3D {o3d.__version__}, depth {depth}",
                size=len(v),
                mean=mean,
                p95=p95,
                p95_agree=p95_agree,
                seconds=t,
                normals=t_normals,
                depth=depth,
            )
        )
    return rows


def fit_row(schedule, resolution, data_target, metric, folds: bool):
    stages = _fit_stages(resolution, None, schedule)
    t0 = time.perf_counter()
    res = fit(data_target, stages, initial="pca", scale=1.1, record_every=25 if folds else 0)
    t = time.perf_counter() - t0
    v, tri = to_triangles(res.mesh, centers="sphere")
    mean, p95 = metric(v, tri)
    row = dict(
        regions=metric.regions(),
        name=f"this project, `--schedule {schedule} --resolution {resolution}`",
        size=res.mesh.n_nodes,
        mean=mean,
        p95=p95,
        p95_agree=metric.p95_agree(),
        seconds=t,
        stages=res.stages,
        final_folds=fold_count(res.mesh),
    )
    if folds:
        per_stage = {}
        for si, _, p in res.states:
            per_stage.setdefault(si, []).append(fold_count(_stage_mesh(res, stages, si), p))
        row["folds"] = per_stage
        # what a bake plays: every state lifted to the final structure (cli fit --blend)
        args = (res.states, [st.subdivisions for st in stages], res.adapt_maps, [st.transfer for st in stages])
        baked = FoldTest(res.mesh)  # the fans built once for every baked state
        row["lifted_folds"] = [int(baked(p).sum()) for p in lift_fit_states(*args)]
        t1 = time.perf_counter()
        lifted = lift_fit_states(*args, relax_on=res.mesh)  # what the CLI bakes
        row["bake_seconds"] = time.perf_counter() - t1
        row["baked_folds"] = [int(baked(p).sum()) for p in lifted]
        # how far relaxing moved each baked state (mean node move, mm): the shapes are the fit's
        raw = lift_fit_states(*args)
        row["baked_move"] = [float(np.linalg.norm(a - b, axis=1).mean()) for a, b in zip(lifted, raw)]
    return row


_MESH_CACHE = {}


def _stage_mesh(res, stages, si):
    """Stage ``si``'s structure: an icosphere dual, or the adapted mesh of an adaptive stage."""
    from simplex_addon.core.fitting import initial_mesh

    if stages[si].adapt_nodes > 0:
        return res.stage_meshes[si]
    s = stages[si].subdivisions
    if s not in _MESH_CACHE:
        _MESH_CACHE[s] = initial_mesh(None, s, "sphere", center=(0, 0, 0), radius=1.0)
    return _MESH_CACHE[s]


def data_floor(metric, scans, ks=(16, 32)):
    """What the scans themselves say at each reference vertex: the metric against the data's own local surfaces.

    For every reference vertex, the plane and the quadric height field fitted (least squares,
    Gaussian weights ``exp(-(d / s)^2)``, ``s`` the ``k // 2``-th nearest's distance) to its ``k``
    nearest scan points, and the vertex's distance to each, evaluated where the vertex is. Each
    vertex gets its own best surface, which no single mesh can match everywhere: a surface that
    follows the scans does not beat these figures by much. Where they exceed a target, the
    reference (zippered from other scans too) and the scans we have disagree.
    """
    from scipy.spatial import cKDTree

    V, diag = metric.vertices, metric.diag
    tree = cKDTree(scans)
    print("\nthe scans' own local surfaces at the reference vertices (a floor for any surface that follows the scans)")
    print("| k nearest | plane: mean / p95 | quadric: mean / p95 | the better of the two: p95 / share over target |")
    print("|---:|---:|---:|---:|")
    for k in ks:
        dd, ii = tree.query(V, k=k)
        P = scans[ii]
        w = np.exp(-np.square(dd / np.maximum(dd[:, k // 2 : k // 2 + 1], 1e-300)))
        c = np.einsum("nk,nki->ni", w, P) / w.sum(axis=1)[:, None]
        L = P - c[:, None]
        X = L * np.sqrt(w)[:, :, None]
        _, U = np.linalg.eigh(np.einsum("nki,nkj->nij", X, X))
        n, t1, t2 = U[:, :, 0], U[:, :, 2], U[:, :, 1]
        x, y, z = (np.einsum("nki,ni->nk", L, t) for t in (t1, t2, n))
        A = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1) * np.sqrt(w)[:, :, None]
        co = np.linalg.solve(
            np.einsum("nki,nkj->nij", A, A) + 1e-18 * np.eye(6), np.einsum("nki,nk->ni", A, z * np.sqrt(w))[..., None]
        )[..., 0]
        lv = V - c
        xv, yv, zv = (np.einsum("ij,ij->i", lv, t) for t in (t1, t2, n))
        plane = np.abs(zv)
        quad = np.abs(
            zv
            - (co[:, 0] + co[:, 1] * xv + co[:, 2] * yv + co[:, 3] * xv * xv + co[:, 4] * xv * yv + co[:, 5] * yv * yv)
        )
        best = np.minimum(plane, quad)

        def pc(d):
            return f"{100 * d.mean() / diag:.4f} % / {100 * np.percentile(d, 95) / diag:.4f} %"

        print(
            f"| {k} | {pc(plane)} | {pc(quad)} | {100 * np.percentile(best, 95) / diag:.4f} % / "
            f"{100 * (best > TARGET_P95 / 100 * diag).mean():.2f} % |"
        )


def budget_spread(schedule, resolution, data_target, metric, offsets):
    """The fit's accuracy as the last refinement's node budget moves a little: a margin, or luck.

    The icosphere stages are fitted once; the adaptive stages then run from that fit (the same
    arithmetic as the whole schedule, which starts them from the same mesh) with the last one's
    ``adapt_nodes`` moved by each offset (kept at or under the target's node count). A p95 that
    meets the target at one budget and not at its neighbours is on a knife edge: on other data
    the schedule lands anywhere in that spread. Returns one row per budget.
    """
    from dataclasses import replace

    stages = _fit_stages(resolution, None, schedule)
    k = next((i for i, st in enumerate(stages) if st.adapt_nodes > 0), None)
    if k is None or k == 0:
        print(f"\n--spread: `--schedule {schedule}` has no adaptive stage after an icosphere one; skipped")
        return []
    start = fit(data_target, stages[:k], initial="pca", scale=1.1).mesh
    last = stages[-1]
    rows = []
    for off in offsets:
        n = min(last.adapt_nodes + off, TARGET_NODES)
        if any(r["budget"] == n for r in rows):
            continue
        r = fit(data_target, stages[k:-1] + [replace(last, adapt_nodes=n)], mesh=start.copy())
        v, tri = to_triangles(r.mesh, centers="sphere")
        mean, p95 = metric(v, tri)
        over = 100 * float((metric.last > TARGET_P95 / 100 * metric.diag).mean())
        rows.append(
            dict(
                budget=n,
                nodes=r.mesh.n_nodes,
                mean=mean,
                p95=p95,
                over=over,
                regions=metric.regions(),
                p95_agree=metric.p95_agree(),
            )
        )
    print(f"\n`--schedule {schedule}`: the last refinement's node budget moved (the icosphere stages fitted once)")
    print(
        f"| budget | nodes | mean | p95 | vertices over {TARGET_P95} % | base p95 | body p95 | ears p95 "
        "| p95 where the scans agree |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        reg = [b for _, b in r["regions"].values()]
        print(
            f"| {r['budget']:,} | {r['nodes']:,} | {r['mean']:.4f} % | {r['p95']:.4f} % | {r['over']:.2f} % | "
            + " | ".join(f"{b:.4f} %" for b in reg)
            + f" | {r['p95_agree']:.4f} % |"
        )
    p = np.array([r["p95"] for r in rows])
    m = np.array([r["mean"] for r in rows])
    print(
        f"p95 over {len(rows)} budgets: mean {p.mean():.4f} %, min {p.min():.4f} %, max {p.max():.4f} % "
        f"(target {TARGET_P95} %: met at {int((p <= TARGET_P95).sum())} of {len(rows)}); "
        f"mean distance {m.mean():.4f} % ({m.min():.4f}-{m.max():.4f} %)"
    )
    return rows


def ablation(scans, schedule, resolution):
    """The data-force speed-ups one at a time: each icosphere stage of ``schedule`` run alone from the same start.

    Every variant starts each stage from the same mesh (the full schedule's fit of the stage before),
    so the rows differ only in the data force's options.
    """
    from dataclasses import replace

    stages = [st for st in _fit_stages(resolution, None, schedule) if st.adapt_nodes == 0]
    target = PointCloudTarget(check_fit_points(scans, "the scans"))
    from simplex_addon.core.fitting import transfer_to_finer

    starts = [None]

    for i in range(1, len(stages)):
        r = fit(target, stages[:i])
        starts.append(transfer_to_finer(r.mesh, stages[i - 1].subdivisions, stages[i].subdivisions, stages[i].transfer))
    variants = [
        ("all data, requery 0.1 edge", dict(data_sample=0, requery_fraction=0.0, attraction_sample=0)),
        ("+ requery_fraction 0.25", dict(data_sample=0, requery_fraction=0.25, attraction_sample=0)),
        ("voxel means (the stage's data_sample)", dict(requery_fraction=0.0)),
        ("voxel means + requery_fraction 0.25", dict(requery_fraction=0.25)),
    ]
    print(f"\ndata force, one option at a time (`--schedule {schedule}`'s icosphere stages, each from the same start)")
    print(
        "| stage | nodes | variant | data points | closest points s (lookups) | attraction s | force s | "
        "mean node-data mm |"
    )
    print("|---|---:|---|---:|---:|---:|---:|---:|")
    for i, st in enumerate(stages):
        for name, opts in variants:
            if "data_sample" not in opts and st.data_sample == 0:
                continue
            one = replace(st, **opts)
            r = fit(target, [one], mesh=starts[i]) if starts[i] is not None else fit(target, [one])
            s = r.stages[0]
            print(
                f"| {i} | {s['nodes']:,} | {name} | {s['data_points']:,} "
                f"| {s['data_seconds']:.2f} ({s['queries']:,}) "
                f"| {s['attraction_seconds']:.2f} | {s['force_seconds']:.2f} | {s['mean_distance'] * 1000:.3f} |"
            )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--schedules", default="adaptive,accurate", help="comma-separated CLI schedules")
    ap.add_argument("--resolution", type=int, default=5, help="the CLI's --resolution")
    ap.add_argument("--depths", default="7,8", help="Poisson octree depths")
    ap.add_argument("--no-poisson", action="store_true")
    ap.add_argument("--folds", action="store_true", help="record every 25 steps and count folded nodes per state")
    ap.add_argument(
        "--floor",
        action="store_true",
        help="also measure the scans' own local surfaces (plane, quadric) at the reference vertices",
    )
    ap.add_argument(
        "--spread",
        default=None,
        metavar="OFFSETS",
        help="also rerun the adaptive stages with the last refinement's node budget moved by these comma-separated "
        "offsets (e.g. --spread=-300,-200,-100,0,100,200; the = is needed): the p95's spread, a margin or luck",
    )
    ap.add_argument(
        "--ablation",
        default=None,
        metavar="SCHEDULE",
        help="only time the data force's options one at a time on this schedule's icosphere stages",
    )
    args = ap.parse_args()
    data = Path(args.data)
    conf = data / "range_scans" / "stanford_bunny" / "bun.conf"
    t0 = time.perf_counter()
    missing = []
    scans, parts = load_range_scans(conf, missing=missing, return_parts=True)
    t_load = time.perf_counter() - t0
    metric = Metric(data, scans)
    found = [name for name, _, _ in read_conf(conf)]
    listed = len(found) + len(missing)
    print(
        f"bun.conf lists {listed} scans; found and read {len(found)} of them ({', '.join(found)}): "
        f"{len(scans):,} points, loaded in {t_load:.1f} s"
    )
    if missing:
        print(
            f"MISSING {len(missing)} of bun.conf's {listed} scans (not in {conf.parent}): {', '.join(missing)}. "
            f"Every figure below is on {len(found)} scans, not all {listed} (issue 15 asks for all ten)."
        )
    print(
        f"metric: {len(metric.vertices):,} of {metric.n_all:,} bun_zipper vertices have scan data within 1 mm; "
        f"diagonal {metric.diag * 1000:.1f} mm"
    )
    if args.ablation:
        ablation(scans, args.ablation, args.resolution)
        return
    print()
    rows = [] if args.no_poisson else poisson_rows(conf, parts, [int(x) for x in args.depths.split(",")], metric)
    for schedule in args.schedules.split(","):
        target = PointCloudTarget(check_fit_points(scans, "the scans"))  # a fresh tree each fit, as the CLI builds
        rows.append(fit_row(schedule, args.resolution, target, metric, args.folds))
    p7 = next((r for r in rows if r.get("depth") == 7), None)

    print("| fit | nodes / vertices | mean | p95 | p95 where the scans agree | time | time / Poisson d7 |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        ratio = f"{r['seconds'] / p7['seconds']:.1f}x" if p7 else "-"
        print(
            f"| {r['name']} | {r['size']:,} | {r['mean']:.4f} % | {r['p95']:.4f} % | {r['p95_agree']:.4f} % "
            f"| {r['seconds']:.1f} s | {ratio} |"
        )
    print(
        f"(the scans agree with the reference at {100 * metric.agree.mean():.1f} % of its vertices: within "
        f"{100 * AGREE:.2f} % of the diagonal of their 16 nearest scan points' plane)"
    )
    if p7:
        print(f"\n(Poisson times are the reconstruction alone; the normals took {p7['normals']:.1f} s more.)")
    names = list(rows[0]["regions"]) if rows else []
    print("\nwhere the distances are (mean / p95 by height of the reference vertex)")
    print("| fit | " + " | ".join(names) + " |")
    print("|---|" + "---:|" * len(names))
    for r in rows:
        print(f"| {r['name']} | " + " | ".join(f"{a:.4f} % / {b:.4f} %" for a, b in r["regions"].values()) + " |")
    for r in rows:
        if "stages" not in r:
            continue
        print(f"\n{r['name']}: time by stage and part (s)")
        print(
            "| stage | subdiv | nodes | data points | steps | total | transfer / refine (T5, T6) | closest points "
            "(lookups; carried from the stage before) | attraction | solver | fold relaxation (folds left) "
            "| mean node-data mm |"
        )
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for i, s in enumerate(r["stages"]):
            move = (
                f"{s['refine_seconds']:.2f} ({s['refined']}, {s['coarsened']})"
                if s["refined"] or s["coarsened"]
                else f"{s['transfer_seconds']:.2f}"
            )
            n_carried = s.get("carried_lookups", 0)
            carried = f"; {n_carried:,} carried" if n_carried else ""
            print(
                f"| {i} | {s['subdivisions']} | {s['nodes']:,} | {s['data_points']:,} | {s['steps']} "
                f"| {s['seconds']:.2f} "
                f"| {move} | {s['data_seconds']:.2f} ({s['queries']:,}{carried}) | {s['attraction_seconds']:.2f} "
                f"| {s['solver_seconds']:.2f} "
                + (f"| {s['relax_seconds']:.2f} ({s['folds_left']}) " if s.get("folds_left") is not None else "| - ")
                + f"| {s['mean_distance'] * 1000:.3f} |"
            )
        tot = {
            k: sum(s[k] for s in r["stages"])
            for k in ("transfer_seconds", "refine_seconds", "data_seconds", "attraction_seconds", "solver_seconds")
        }
        print(
            "| all | | | | | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | |".format(
                r["seconds"],
                tot["transfer_seconds"] + tot["refine_seconds"],
                tot["data_seconds"],
                tot["attraction_seconds"],
                tot["solver_seconds"],
                sum(s.get("relax_seconds", 0.0) for s in r["stages"]),
            )
        )
        print(f"folded nodes in the final mesh: {r['final_folds']}")
        if "folds" in r:
            print(
                "folded nodes in the recorded states, per stage: "
                + "; ".join(f"stage {si}: max {max(v)} over {len(v)} states" for si, v in r["folds"].items())
            )
            b, lf = r["baked_folds"], r["lifted_folds"]
            print(
                f"folded nodes in the states lifted to the final structure, before relaxing: max {max(lf)} over "
                f"{len(lf)} states, {sum(1 for x in lf if x == 0)} with none"
            )
            print(
                f"folded nodes in the baked states (lifted and relaxed, what `fit --blend` plays): "
                f"max {max(b)} over {len(b)} states, {sum(1 for x in b if x == 0)} states with none; "
                f"relaxing moved the nodes by {1000 * max(r['baked_move']):.3f} mm at most on average per state; "
                f"lifting and relaxing took {r['bake_seconds']:.1f} s"
            )
    if args.floor:
        data_floor(metric, scans)
    if args.spread:
        offsets = [int(x) for x in args.spread.split(",")]
        for schedule in args.schedules.split(","):
            target = PointCloudTarget(check_fit_points(scans, "the scans"))
            budget_spread(schedule, args.resolution, target, metric, offsets)
    print(
        "\n| target (issue 15) | "
        + " | ".join(r["name"].split("`")[1] if "`" in r["name"] else r["name"] for r in rows if "stages" in r)
        + " |"
    )
    fits = [r for r in rows if "stages" in r]
    print("|---|" + "---|" * len(fits))

    def line(label, ok):
        print(f"| {label} | " + " | ".join("yes" if ok(r) else "no" for r in fits) + " |")

    print(f"| scans read (of bun.conf's {listed}) | " + " | ".join(str(len(found)) for _ in fits) + " |")
    line(f"nodes <= {TARGET_NODES:,}", lambda r: r["size"] <= TARGET_NODES)
    line(f"mean <= {TARGET_MEAN} %", lambda r: r["mean"] <= TARGET_MEAN)
    line(f"p95 <= {TARGET_P95} %", lambda r: r["p95"] <= TARGET_P95)
    if p7:
        print(
            f"| time <= {TARGET_TIME_RATIO:g}x Poisson d7 | "
            + " | ".join("yes" if r["seconds"] <= TARGET_TIME_RATIO * p7["seconds"] else "no" for r in fits)
            + " |"
        )
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
