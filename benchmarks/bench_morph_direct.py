"""The direct morph of a plan (core.morph, start -> target_points in one structure, on MorphPath) with the stars'
rotation vectors on the breadth-first branches only (core.shape_memory.UNWRAP_TREE off, as before) and along the
tree where that leaves fewer seams (the default), in one run: the worst baked frame (folded nodes / crossing
pairs, float32 as Blender keeps them, crossings counted in full), the seams of each, the end distance.

Plans are bench_morph_legs.py's pickles (``--cache``, computed there when missing).

Run:  .venv/bin/python benchmarks/bench_morph_direct.py --cache /tmp/bench_morph_legs --only spot:torus [--steps 60]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_morph_legs import plan_of  # noqa: E402

from simplex_addon import core  # noqa: E402
from simplex_addon.core import shape_memory  # noqa: E402
from simplex_addon.core.fitting import fold_count  # noqa: E402
from simplex_addon.core.intersect import mesh_self_intersections  # noqa: E402


def run(a_name: str, b_name: str, steps: int, cache: Path | None) -> None:
    plan, _ = plan_of(a_name, b_name, cache)
    m, goal = plan.start, plan.target_points
    nb = np.asarray(m.neighbors)
    print(f"## {a_name} -> {b_name} (direct: {m.n_nodes} nodes, genus {m.counts.genus})")
    for tree in (False, True):
        shape_memory.UNWRAP_TREE = tree
        seams = shape_memory._seams(shape_memory.MorphPath(m.neighbors, m.points, goal)._rotvec, nb)
        res = core.morph(m, goal, steps=steps, record_every=max(1, steps // 12))
        baked = [np.asarray(x, dtype=np.float32).astype(np.float64) for x in res.states]
        folds = [int(fold_count(m, x)) for x in baked]
        crossings = max(mesh_self_intersections(m, x).count for x in baked)
        print(
            f"  {'along the tree where fewer seams' if tree else 'breadth first'}: {seams} seams; worst frame "
            f"{max(folds)} folded nodes / {crossings} crossing pairs (frame 0: {folds[0]}); "
            f"end distance {res.distance:.1e}"
        )
    shape_memory.UNWRAP_TREE = True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", required=True, help="pairs A:B (names as in bench_metamorphosis.py)")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--cache", default="/tmp/bench_morph_legs", help="directory of pickled plans ('' for none)")
    args = ap.parse_args(argv)
    cache = Path(args.cache) if args.cache else None
    for pair in args.only:
        a, b = pair.split(":")
        run(a, b, args.steps, cache)
    return 0


if __name__ == "__main__":
    sys.exit(main())
