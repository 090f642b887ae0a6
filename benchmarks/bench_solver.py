"""Time one explicit solver step against the cheapest pass over the mesh.

Baseline, measured in the same run on the same arrays: ``points[neighbors]``
(gathering the three neighbour positions of every node, (n, 3, 3) float64).
Meshes: duals of trimesh icospheres, subdivisions 5..8 (20480, 81920, 327680,
1310720 nodes).

    .venv/bin/python benchmarks/bench_solver.py [--min-subdiv 5] [--max-subdiv 8] [--repeat 10] [--runs 1]

Targets at ~330k nodes: the default step (curvature continuity) within 2.0x of
the gather (issue 15; issue 3 asked for 3x), and under 0.15 us per node per
step. From 50,000 nodes the step runs its blocks on two threads (the gather is
one numpy call on one); the "one thread" row is the same step forced onto one
thread, for comparison.

``--runs N`` repeats the whole measurement N times (fresh solvers each time)
and adds the spread of each ratio over the runs: on a shared machine one run's
ratio says little. ``--previous`` adds the default step with the kernel as it
was before issue 15 (``tests/core/kernel_reference.py``), taking its turns with
the others. ``--thread-chunks 8192,32768`` adds the default step on two threads
with each block size.

``--count gather|step --calls K`` builds the mesh of ``--max-subdiv`` and makes K
gathers or default steps (one more step first, to prepare), untimed, for an
instruction count that the machine's load does not change:

    OPENBLAS_NUM_THREADS=1 valgrind --tool=callgrind --separate-threads=yes \
        .venv/bin/python benchmarks/bench_solver.py \
        --max-subdiv 7 --count step --calls 10

and the same with ``--calls 0`` and with ``--count gather``: (10 calls - 0 calls) / 10 is one
call, per thread (the ``-01`` file is the calling thread, ``-02`` the worker).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simplex_addon.core import from_triangles  # noqa: E402
from simplex_addon.core.solver import RestShape, Solver, SolverParams, capture_rest_shape  # noqa: E402

#: Issue 15's target for the default step at ~330k nodes, in gathers.
TARGET_RATIO = 2.0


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
    ap.add_argument("--runs", type=int, default=1, help="repeat the whole measurement; print the spread")
    ap.add_argument("--previous", action="store_true", help="add the default step with the kernel before issue 15")
    ap.add_argument(
        "--thread-chunks", default="", help="comma-separated block sizes: add the default step on two threads with each"
    )
    ap.add_argument("--count", choices=("gather", "step"), help="untimed calls, for callgrind (see the docstring)")
    ap.add_argument("--calls", type=int, default=10, help="with --count: how many")
    args = ap.parse_args()
    if args.count:
        ico = trimesh.creation.icosphere(subdivisions=args.max_subdiv)
        mesh = from_triangles(ico.vertices, ico.faces)
        p, nb = mesh.points, mesh.neighbors
        fn = (lambda: p[nb]) if args.count == "gather" else Solver(mesh, SolverParams()).step
        fn()  # (the first step prepares the targets and the averaging matrix)
        for _ in range(args.calls):
            fn()
        return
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
    if args.previous:
        configs.append(("continuity (curvature), kernel before issue 15", SolverParams(), "previous"))
    for c in (int(x) for x in args.thread_chunks.split(",") if x.strip()):
        configs.append((f"continuity (curvature), two threads, blocks of {c}", SolverParams(), ("chunk", c)))
    print(f"Targets at ~330k nodes: {configs[0][0]} step / gather <= {TARGET_RATIO} (issue 15), < 0.15 us per node.")
    print(f"best of {args.repeat} interleaved rounds (the gather and the configs take turns), {args.runs} run(s)")
    print()
    print("| nodes | gather ms | config | step ms | ratio to gather | us / node | targets (330k) |")
    print("|---|---|---|---|---|---|---|")
    spread = {}
    for _ in range(args.runs):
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
                elif isinstance(threads, tuple):
                    fns[name] = Solver(mesh, prm, threads=2, chunk=threads[1]).step
                elif threads == "previous":
                    from tests.core.kernel_reference import KernelReferenceSolver

                    fns[name] = KernelReferenceSolver(mesh, prm).step
                else:
                    fns[name] = Solver(mesh, prm, threads=threads).step
            best = best_of_interleaved(fns, rep)
            g = best.pop("gather")
            for name, t in best.items():
                ratio, us = t / g, t / n * 1e6
                spread.setdefault((n, name), []).append(ratio)
                verdict = "(comparison)" if name != configs[0][0] else ""
                if 300_000 <= n <= 400_000 and name == configs[0][0]:
                    met = ratio <= TARGET_RATIO
                    verdict = f"ratio {'met' if met else 'MISSED'}, us/node {'met' if us < 0.15 else 'MISSED'}"
                print(
                    f"| {n} | {g * 1e3:.2f} | {name} | {t * 1e3:.2f} | {ratio:.2f} | {us:.3f} | {verdict} |", flush=True
                )
            del fns
    if args.runs > 1:
        print()
        print(f"ratio to the gather over {args.runs} runs")
        print()
        print("| nodes | config | min | median | max |")
        print("|---|---|---|---|---|")
        for (n, name), rs in spread.items():
            print(f"| {n} | {name} | {min(rs):.2f} | {float(np.median(rs)):.2f} | {max(rs):.2f} |")


if __name__ == "__main__":
    main()
