"""Time one explicit solver step against the cheapest pass over the mesh.

Baseline, measured in the same run on the same arrays: ``points[neighbors]``
(gathering the three neighbour positions of every node, (n, 3, 3) float64).
Meshes: duals of trimesh icospheres, subdivisions 5..8 (20480, 81920, 327680,
1310720 nodes).

    .venv/bin/python benchmarks/bench_solver.py [--max-subdiv 8] [--repeat 10]

Targets (issue 3): a step within 3x of the gather at ~330k nodes, and under
0.15 us per node per step. From 50,000 nodes the step runs its blocks on two
threads (the gather is one numpy call on one); the "one thread" row is the
same step forced onto one thread, for comparison.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simplex_addon.core import from_triangles  # noqa: E402
from simplex_addon.core.solver import RestShape, Solver, SolverParams, capture_rest_shape  # noqa: E402


def best_of_interleaved(fns, repeat):
    """Best time of each function over ``repeat`` rounds, the functions taking turns in
    every round (the machine is shared: a slow spell then hits all of them, not one)."""
    for fn in fns.values():
        fn()
    best = {k: float("inf") for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():
            t = time.perf_counter()
            fn()
            best[k] = min(best[k], time.perf_counter() - t)
    return best


def main():
    import trimesh

    ap = argparse.ArgumentParser()
    ap.add_argument("--min-subdiv", type=int, default=5)
    ap.add_argument("--max-subdiv", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args()
    configs = [
        ("continuity (curvature), even", SolverParams(), None),
        ("continuity (angle), even", SolverParams(continuity="angle"), None),
        # the explicit force of the stars (the default past NEWTON_LIMIT; Newton's step below it
        # is measured in bench_morph.py's stability table)
        (
            "shape memory (stars, explicit)",
            SolverParams(phi_target="rest", eps_target="rest", memory_step="explicit"),
            None,
        ),
        ("shape memory (paper's targets)", SolverParams(phi_target="rest", eps_target="rest"), "params"),
        ("continuity (curvature), one thread", SolverParams(), 1),
    ]
    print("Targets (issue 3) at ~330k nodes: step / gather < 3, and < 0.15 us per node per step.")
    print(f"best of {args.repeat} interleaved rounds (gather and the three configs take turns)")
    print()
    print("| nodes | gather ms | config | step ms | ratio to gather | us / node | targets (330k) |")
    print("|---|---|---|---|---|---|---|")
    for k in range(args.min_subdiv, args.max_subdiv + 1):
        ico = trimesh.creation.icosphere(subdivisions=k)
        mesh = from_triangles(ico.vertices, ico.faces)
        p, nb = mesh.points, mesh.neighbors
        n = len(p)
        rep = args.repeat if n < 10**6 else max(2, args.repeat // 2)
        fns = {"gather": lambda p=p, nb=nb: p[nb]}
        for name, prm, threads in configs:
            if threads == "params":  # a rest shape given by its parameters only: the paper's kernel
                r = capture_rest_shape(mesh)
                fns[name] = Solver(mesh, prm, rest=RestShape(eps=r.eps, phi=r.phi)).step
            else:
                fns[name] = Solver(mesh, prm, threads=threads).step
        best = best_of_interleaved(fns, rep)
        g = best.pop("gather")
        for name, t in best.items():
            ratio, us = t / g, t / n * 1e6
            verdict = "(comparison)" if "one thread" in name else ""
            if 300_000 <= n <= 400_000 and "one thread" not in name:
                verdict = f"ratio {'met' if ratio < 3 else 'MISSED'}, us/node {'met' if us < 0.15 else 'MISSED'}"
            print(f"| {n} | {g * 1e3:.2f} | {name} | {t * 1e3:.2f} | {ratio:.2f} | {us:.3f} | {verdict} |", flush=True)
        del fns


if __name__ == "__main__":
    main()
