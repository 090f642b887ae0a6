"""Time one explicit solver step against the cheapest pass over the mesh.

Baseline, measured in the same run on the same arrays: ``points[neighbors]``
(gathering the three neighbour positions of every node, (n, 3, 3) float64).
Meshes: duals of trimesh icospheres, subdivisions 5..8 (20480, 81920, 327680,
1310720 nodes).

    .venv/bin/python benchmarks/bench_solver.py [--max-subdiv 8] [--repeat 5]

Targets (issue 3): a step within 3x of the gather at ~330k nodes, and under
0.15 us per node per step.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simplex_addon.core import from_triangles  # noqa: E402
from simplex_addon.core.solver import Solver, SolverParams  # noqa: E402


def best_of(fn, repeat):
    fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts)


def main():
    import trimesh

    ap = argparse.ArgumentParser()
    ap.add_argument("--min-subdiv", type=int, default=5)
    ap.add_argument("--max-subdiv", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    configs = [
        ("continuity (curvature), even", SolverParams()),
        ("continuity (angle), even", SolverParams(continuity="angle")),
        ("shape memory", SolverParams(phi_target="rest", eps_target="rest")),
    ]
    print("| nodes | gather ms | config | step ms | ratio to gather | us / node |")
    print("|---|---|---|---|---|---|")
    for k in range(args.min_subdiv, args.max_subdiv + 1):
        ico = trimesh.creation.icosphere(subdivisions=k)
        mesh = from_triangles(ico.vertices, ico.faces)
        p, nb = mesh.points, mesh.neighbors
        n = len(p)
        rep = args.repeat if n < 10**6 else max(2, args.repeat // 2)
        g = best_of(lambda: p[nb], rep)
        for name, prm in configs:
            sol = Solver(mesh, prm)
            t = best_of(sol.step, rep)
            print(f"| {n} | {g * 1e3:.2f} | {name} | {t * 1e3:.2f} | {t / g:.2f} | {t / n * 1e6:.3f} |", flush=True)
            del sol


if __name__ == "__main__":
    main()
