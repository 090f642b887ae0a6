"""The bake of a morph across structures (issue 12's 5 minutes at 20k nodes) under several checkouts, in turns.

Each pair's plan is pickled once (``--cache``, as ``bench_morph_legs.py`` pickles it), then baked as
``bench_metamorphosis.py`` bakes it (``MorphPlan.morph_legs(steps, record_every=steps // 12)``: the legs, then
every frame checked) by each checkout in ``--trees`` in turn, each in its own process, ``--rounds`` times. Printed:
the wall and CPU seconds of each bake, their ratio to the first tree's, the worst frame (folded nodes / crossing
pairs), and whether every leg's baked states are bit-identical to the first tree's.

Run:  .venv/bin/python benchmarks/bench_bake_trees.py --cache DIR --only sphere20k:torus kitten:bob
      --trees /tmp/wt_old . [--rounds 2] [--steps 60]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

#: One bake in a child process: argv = tree, pickle, steps, out.npz; prints BAKE {json}.
_CHILD = """
import json, pickle, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
with open(sys.argv[2], "rb") as fh:
    plan = pickle.load(fh)
steps = int(sys.argv[3])
t0, c0 = time.perf_counter(), time.process_time()
legs = plan.morph_legs(steps=steps, record_every=max(1, steps // 12))
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
frames = [c for leg in legs for c in leg["frames"]]
np.savez(sys.argv[4], **{f"leg{i}": np.asarray(leg["result"].states) for i, leg in enumerate(legs)})
print("BAKE " + json.dumps(dict(wall=wall, cpu=cpu, folds=max(c["folds"] for c in frames),
      crossings=max(int(c["intersections"]) for c in frames), complete=all(c["complete"] for c in frames))))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cache", required=True, help="directory of pickled plans (made here where missing)")
    ap.add_argument("--only", nargs="+", required=True, help="pairs as A:B (names as in bench_metamorphosis.py)")
    ap.add_argument("--trees", nargs="+", required=True, help="checkouts, the first the baseline")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--steps", type=int, default=60)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(REPO))
    sys.path.insert(0, str(REPO / "benchmarks"))
    from bench_morph_legs import plan_of

    cache = Path(args.cache)
    with tempfile.TemporaryDirectory() as tmp:
        for pair in args.only:
            a, b = pair.split(":")
            plan_of(a, b, cache)  # pickled once
            pickle_path = cache / f"{a}__{b}.pickle"
            runs = {t: [] for t in args.trees}
            for r in range(args.rounds):
                for k, tree in enumerate(args.trees):
                    out = Path(tmp) / f"{k}_{r}.npz"
                    cmd = [sys.executable, "-c", _CHILD, str(Path(tree).resolve()), str(pickle_path), str(args.steps)]
                    res = subprocess.run([*cmd, str(out)], capture_output=True, text=True)
                    line = next((x for x in res.stdout.splitlines() if x.startswith("BAKE ")), None)
                    if line is None:
                        print(f"{pair} {tree}: failed\n{res.stderr[-2000:]}")
                        return 1
                    row = json.loads(line[5:])
                    first, now = np.load(Path(tmp) / f"0_{r}.npz"), np.load(out)
                    row["same"] = first.files == now.files and all(np.array_equal(first[f], now[f]) for f in now.files)
                    runs[tree].append(row)
                    print(
                        f"{pair} round {r + 1} {tree}: wall {row['wall']:.1f} s, CPU {row['cpu']:.1f} s, worst frame "
                        f"{row['folds']} / {row['crossings']}{'' if row['complete'] else ' (a lower bound)'}, "
                        f"states {'bit-identical to the first tree' if row['same'] else 'DIFFER'}",
                        flush=True,
                    )
            base = runs[args.trees[0]]
            for tree in args.trees[1:]:
                wall = sum(x["wall"] for x in runs[tree]) / sum(x["wall"] for x in base)
                cpu = sum(x["cpu"] for x in runs[tree]) / sum(x["cpu"] for x in base)
                print(f"{pair} {tree} / {args.trees[0]}: wall {wall:.2f}x, CPU {cpu:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
