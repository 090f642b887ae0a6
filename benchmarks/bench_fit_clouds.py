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
        [--sampled blub,spot]

Cases (``../shared/data``): ``milk`` (point_clouds/pcl/milk.ply, a partial view), ``bunny3``
(three of the bunny's range scans through bun.conf), ``rabbit`` (open/tum_rabbit.ply's vertices
as a cloud).

``--sampled`` adds clouds with a known surface: a closed mesh of ``closed/`` sampled uniformly
(200,000 points, Gaussian noise of 0.02 % of the diagonal, a fixed seed), fitted with the schedule
and measured against the mesh itself (30,000 other points of its surface to the fit: mean / p95 %
of the diagonal). Screened Poisson (Open3D, depth 7, with the mesh's true normals; skipped without
Open3D) runs on the same points in the same process: the fit's accuracy and time against it where
the data are complete and agree with the reference, unlike the bunny's six of ten scans.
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


def run(name: str, schedule: str) -> None:
    what, load = CASES[name]
    pts = check_fit_points(load(), name)
    stages = _fit_stages(5, None, schedule)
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
        f"| {name}: {what} | {len(pts):,} | `--schedule {schedule}` | {res.mesh.n_nodes:,} | {t_fit:.1f} s | "
        f"{pc(to_fit)} | {pc(to_data)} | {max(raw):,} -> {max(baked)} ({len(baked)} states, {t_bake:.1f} s) "
        f"| {fold_count(res.mesh)} |",
        flush=True,
    )


SAMPLED = {"blub": "closed/blub_triangulated.obj", "spot": "closed/spot_triangulated.obj", "bunny": "closed/bunny.off"}


def run_sampled(name: str, schedule: str, n_points: int = 200_000, noise: float = 0.02) -> None:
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
    stages = _fit_stages(5, None, schedule)
    t0 = time.perf_counter()
    res = fit(PointCloudTarget(check_fit_points(pts, name)), stages)
    t_fit = time.perf_counter() - t0
    v, tri = to_triangles(res.mesh, centers="sphere")
    ratio = f" ({t_fit / t_p:.1f}x Poisson)" if t_p else ""
    print(
        f"| {name}: {SAMPLED[name]} sampled, {n_points:,} points, noise {noise} % | `--schedule {schedule}` "
        f"| {res.mesh.n_nodes:,} | {pc(v, tri)} | {t_fit:.1f} s{ratio} | {poisson} | {fold_count(res.mesh)} |",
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
    args = ap.parse_args()
    print(
        "| data | points | schedule | nodes | fit time | data -> fit mean / p95 | fit nodes -> data mean / p95 "
        "| most folded nodes in a baked state, before -> after relaxing (relax time) | final mesh folded |"
    )
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for name in filter(None, args.cases.split(",")):
        run(name, args.schedule)
    if args.sampled:
        print(
            "\n| data (a known surface) | schedule | nodes | surface -> fit mean / p95 | fit time "
            "| Poisson d7 (true normals): surface -> it mean / p95 | final mesh folded |"
        )
        print("|---|---|---:|---:|---:|---:|---:|")
        for name in args.sampled.split(","):
            run_sampled(name, args.schedule)


if __name__ == "__main__":
    main()
