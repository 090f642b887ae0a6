"""Fit the six Stanford bunny range scans and measure against Stanford's own reconstruction.

For every vertex of ``open/bun_zipper.ply`` that has scan data within 1 mm, its
distance to the fitted surface (the simplex mesh rendered as triangle fans
from sphere-lifted face centres, :func:`to_triangles`). Prints mean and 95th
percentile as fractions of the bunny's bounding-box diagonal, and the time.

    .venv/bin/python benchmarks/bench_fit_bunny.py [--stages 3,4,5]

Targets (issue 3): mean < 0.3% of the diagonal, p95 < 1%, total < 2 min.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from simplex_addon.core import to_triangles  # noqa: E402
from simplex_addon.core.fitting import (  # noqa: E402
    FitStage,
    MeshTarget,
    PointCloudTarget,
    default_stages,
    fit,
    load_points,
    load_range_scans,
)

DATA = REPO.parent / "shared" / "data"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--extra-stage", type=int, default=0, help="append a stage at this subdivision (e.g. 6)")
    args = ap.parse_args()
    data = Path(args.data)
    t0 = time.perf_counter()
    scans = load_range_scans(data / "range_scans" / "stanford_bunny" / "bun.conf")
    t_load = time.perf_counter() - t0
    stages = default_stages()
    if args.extra_stage:
        last = stages[-1]
        stages.append(FitStage(args.extra_stage, steps=100, beta=0.5, range_edges=3.0, attraction=0.0, params=last.params))

    def progress(si, step, n, info):
        if step == n:
            print(f"  stage {si}: {n} steps, residual {info.residual:.2e}, clamped {info.n_clamped}", flush=True)

    t1 = time.perf_counter()
    res = fit(scans, stages, initial="pca", scale=1.1, callback=progress)
    t_fit = time.perf_counter() - t1

    zip_v = load_points(data / "open" / "bun_zipper.ply")
    import trimesh

    z = trimesh.load(str(data / "open" / "bun_zipper.ply"), process=False)
    used = np.unique(np.asarray(z.faces).ravel())
    zip_v = zip_v[used]
    diag = float(np.linalg.norm(np.ptp(zip_v, axis=0)))
    near = PointCloudTarget(scans).closest(zip_v)[1] <= 1e-3
    verts, tris = to_triangles(res.mesh, centers="sphere")
    t2 = time.perf_counter()
    d = MeshTarget(verts, tris).closest(zip_v[near])[1]
    t_eval = time.perf_counter() - t2
    total = time.perf_counter() - t0

    print(f"scan points: {len(scans)}   bun_zipper vertices used: {int(near.sum())} of {len(zip_v)}   diagonal {diag * 1000:.1f} mm")
    print()
    print("| stage | subdiv | nodes | steps | time s | mean node-data mm | max node-data mm |")
    print("|---|---|---|---|---|---|---|")
    for i, s in enumerate(res.stages):
        print(f"| {i} | {s['subdivisions']} | {s['nodes']} | {s['steps']} | {s['seconds']:.1f} | "
              f"{s['mean_distance'] * 1000:.3f} | {s['max_distance'] * 1000:.2f} |")
    print()
    print("| measure | value | fraction of diagonal | target |")
    print("|---|---|---|---|")
    print(f"| mean distance | {d.mean() * 1000:.3f} mm | {d.mean() / diag * 100:.3f}% | < 0.3% |")
    print(f"| 95th percentile | {np.percentile(d, 95) * 1000:.3f} mm | {np.percentile(d, 95) / diag * 100:.3f}% | < 1% |")
    print(f"| max | {d.max() * 1000:.2f} mm | {d.max() / diag * 100:.2f}% | - |")
    print(f"| time: load {t_load:.1f} s, fit {t_fit:.1f} s, evaluate {t_eval:.1f} s, total | {total:.1f} s | | < 120 s |")


if __name__ == "__main__":
    main()
