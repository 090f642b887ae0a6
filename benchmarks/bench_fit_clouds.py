"""The fit on data it was not tuned on: folds per baked state and accuracy (issue 15, the general case).

Each case is fitted in this process with the CLI's stages (``cli._fit_stages``, default
``--schedule smooth``), recording a state every 25 steps as ``fit --blend`` does; the states are
lifted to the final structure with and without the fold relaxation the bake applies
(``lift_fit_states(..., relax_on=mesh)``), and the folded nodes of every state are counted
(:func:`fold_count`). Accuracy both ways, as fractions of the data's bounding-box diagonal: data
-> fit (each point's distance to the fitted surface, the fans from sphere-lifted centres) and
fit -> data (each node's distance to its closest point; large where the mesh spans data it has
not got, e.g. the unseen side of a partial view).

    .venv/bin/python benchmarks/bench_fit_clouds.py [--cases milk,bunny3,rabbit] [--schedule smooth]
        [--sampled blub,spot] [--sampled-points N] [--sampled-noise PCT] [--points-per-node P]

Cases (``../shared/data``): ``milk`` (point_clouds/pcl/milk.ply, a partial view), ``bunny3``
(three of the bunny's range scans through bun.conf), ``rabbit`` (open/tum_rabbit.ply's vertices
as a cloud).

``--sampled`` adds clouds with a known surface: a closed mesh of ``closed/`` sampled uniformly
(200,000 points, Gaussian noise of 0.02 % of the diagonal, a fixed seed), fitted with the schedule
and measured against the mesh itself (30,000 other points of its surface to the fit: mean / p95 %
of the diagonal). Screened Poisson (Open3D, depth 7, with the mesh's true normals; skipped without
Open3D) runs on the same points in the same process: the fit's accuracy and time against it where
the data are complete and agree with the reference, unlike the bunny's six of ten scans.
``--sampled-points`` / ``--sampled-noise`` set their size and noise.

``--points-per-node P`` caps the adaptive refinement at (data points / P) nodes
(``FitStage.adapt_points_per_node``, as ``fit --points-per-node``); the nodes column says when it
binds. The schedule has no cap: with 12,000 sampled points on spot and blub, a cap of 4 (20,480
nodes, no refinement) fits their surface 2-9 % less closely than 49,800 nodes, in about half the time.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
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
CASES = {
    "milk": ("point_clouds/pcl/milk.ply, a partial view", lambda: load_points(DATA / "point_clouds/pcl/milk.ply")),
    "bunny3": (
        "the bunny's bun000, bun045 and bun090 through bun.conf",
        lambda: load_range_scans(
            DATA / "range_scans/stanford_bunny/bun.conf", names=["bun000.ply", "bun045.ply", "bun090.ply"]
        ),
    ),
    "rabbit": ("open/tum_rabbit.ply's vertices as a cloud", lambda: load_points(DATA / "open/tum_rabbit.ply")),
}


def stages_for(schedule: str, points_per_node):
    """The CLI's stages, with the adaptive stages' data budget moved (``None``: the schedule's own)."""
    stages = _fit_stages(5, None, schedule)
    if points_per_node is not None:
        stages = [replace(st, adapt_points_per_node=points_per_node) if st.adapt_nodes else st for st in stages]
    return stages


def nodes_cell(res) -> str:
    """The node count, and the data budget where it capped the refinement (as the CLI warns)."""
    capped = [s for s in res.stages if s["node_budget"] < s["nodes_asked"]]
    if not capped:
        return f"{res.mesh.n_nodes:,}"
    last = capped[-1]
    return f"{res.mesh.n_nodes:,} (capped by the data: budget {last['node_budget']:,} of {last['nodes_asked']:,})"


def run(name: str, schedule: str, points_per_node=None) -> None:
    what, load = CASES[name]
    pts = check_fit_points(load(), name)
    stages = stages_for(schedule, points_per_node)
    t0 = time.perf_counter()
    res = fit(PointCloudTarget(pts), stages, record_every=25)
    t_fit = time.perf_counter() - t0
    diag = float(np.linalg.norm(np.ptp(pts, axis=0)))
    v, tri = to_triangles(res.mesh, centers="sphere")
    to_fit = MeshTarget(v, tri).closest(pts)[1]
    to_data = PointCloudTarget(pts).closest(res.mesh.points)[1]
    args = (res.states, [s.subdivisions for s in stages], res.adapt_maps, [s.transfer for s in stages])
    test = FoldTest(res.mesh)
    raw = [int(test(p).sum()) for p in lift_fit_states(*args)]
    t1 = time.perf_counter()
    baked = [int(test(p).sum()) for p in lift_fit_states(*args, relax_on=res.mesh)]
    t_bake = time.perf_counter() - t1

    def pc(d):
        return f"{100 * d.mean() / diag:.3f} % / {100 * np.percentile(d, 95) / diag:.3f} %"

    print(
        f"| {name}: {what} | {len(pts):,} | `--schedule {schedule}` | {nodes_cell(res)} | {t_fit:.1f} s | "
        f"{pc(to_fit)} | {pc(to_data)} | {max(raw):,} -> {max(baked)} ({len(baked)} states, {t_bake:.1f} s) "
        f"| {fold_count(res.mesh)} |",
        flush=True,
    )


SAMPLED = {"blub": "closed/blub_triangulated.obj", "spot": "closed/spot_triangulated.obj", "bunny": "closed/bunny.off"}


def run_sampled(name: str, schedule: str, n_points: int = 200_000, noise: float = 0.02, points_per_node=None) -> None:
    import trimesh

    from simplex_addon.core.io import load_triangle_mesh

    v0, f0 = load_triangle_mesh(DATA / SAMPLED[name])[:2]
    surface = trimesh.Trimesh(np.asarray(v0, dtype=np.float64), np.asarray(f0), process=False)
    diag = float(np.linalg.norm(np.ptp(surface.vertices, axis=0)))
    pts, face = trimesh.sample.sample_surface(surface, n_points, seed=1)
    pts = pts + np.random.default_rng(1).normal(scale=noise / 100 * diag, size=pts.shape)
    ref = trimesh.sample.sample_surface(surface, 30_000, seed=2)[0]

    def pc(v, t):
        d = MeshTarget(v, t).closest(ref)[1]
        return f"{100 * d.mean() / diag:.4f} % / {100 * np.percentile(d, 95) / diag:.4f} %"

    poisson, t_p = "-", None
    try:
        import open3d as o3d

        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        cloud.normals = o3d.utility.Vector3dVector(surface.face_normals[face])
        t0 = time.perf_counter()
        m, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(cloud, depth=7)
        t_p = time.perf_counter() - t0
        poisson = f"{pc(np.asarray(m.vertices), np.asarray(m.triangles))} ({len(m.vertices):,} vertices, {t_p:.1f} s)"
    except ImportError as exc:
        poisson = f"skipped ({exc})"
    stages = stages_for(schedule, points_per_node)
    t0 = time.perf_counter()
    res = fit(PointCloudTarget(check_fit_points(pts, name)), stages)
    t_fit = time.perf_counter() - t0
    v, tri = to_triangles(res.mesh, centers="sphere")
    ratio = f" ({t_fit / t_p:.1f}x Poisson)" if t_p else ""
    print(
        f"| {name}: {SAMPLED[name]} sampled, {n_points:,} points, noise {noise} % | `--schedule {schedule}` "
        f"| {nodes_cell(res)} | {pc(v, tri)} | {t_fit:.1f} s{ratio} | {poisson} | {fold_count(res.mesh)} |",
        flush=True,
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated: " + ", ".join(CASES))
    ap.add_argument("--schedule", default="smooth", choices=("smooth", "accurate", "adaptive"))
    ap.add_argument(
        "--sampled",
        default="",
        help="also fit clouds sampled from these closed meshes, against the mesh and Poisson d7: " + ", ".join(SAMPLED),
    )
    ap.add_argument("--sampled-points", type=int, default=200_000, help="points sampled from each --sampled mesh")
    ap.add_argument("--sampled-noise", type=float, default=0.02, help="their Gaussian noise, %% of the diagonal")
    ap.add_argument(
        "--points-per-node",
        type=float,
        default=None,
        help="the adaptive stages' data budget (FitStage.adapt_points_per_node; default the schedule's, 0: no cap)",
    )
    args = ap.parse_args()
    print(
        "| data | points | schedule | nodes | fit time | data -> fit mean / p95 | fit nodes -> data mean / p95 "
        "| most folded nodes in a baked state, before -> after relaxing (relax time) | final mesh folded |"
    )
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for name in filter(None, args.cases.split(",")):
        run(name, args.schedule, args.points_per_node)
    if args.sampled:
        print(
            "\n| data (a known surface) | schedule | nodes | surface -> fit mean / p95 | fit time "
            "| Poisson d7 (true normals): surface -> it mean / p95 | final mesh folded |"
        )
        print("|---|---|---:|---:|---:|---:|---:|")
        for name in args.sampled.split(","):
            run_sampled(
                name, args.schedule, args.sampled_points, args.sampled_noise, points_per_node=args.points_per_node
            )


if __name__ == "__main__":
    main()
