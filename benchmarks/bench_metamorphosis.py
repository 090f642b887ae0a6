"""Metamorphosis across structures and genus (issue 12): core.plan_morph then core.morph, pair by pair.

For each pair A -> B from ../shared/data (A as the dual simplex mesh of its triangles, or an
icosphere's dual): T(A -> B) is computed by fitting A's copy onto B, with T3 handles where B
has tunnels A lacks; then A (T replayed on it) morphs into the copy's shape at constant volume.
Printed as a markdown table:

- nodes of A, triangles of B, nodes of the start (A in the copy's structure);
- genus before (A) -> after (the start, by Euler's relation) and B's genus;
- the copy's accuracy both ways, mean / p95 as % of B's bounding-box diagonal;
- the morph as `cli morph` and Morph to Target bake it (MorphPlan.morph_legs, i.e. core.morph_legs.morph_legs:
  each leg on its graded path, with the iris, the steps shared out between the legs): the end shape distance
  to the copy, and the held volume's largest relative error;
- folded nodes (core.fitting.fold_count) of the start, of the copy, and the most on any
  recorded frame of the morph;
- where the plan has two legs through the membranes (A -> the copy before the handles, then
  the copy with the handles joined there -> the copy): folds on the first, worst and last
  frame of each leg (the genus changes between the legs, at the membranes);
- self-intersections (core.intersect: crossing triangle pairs of the centroid fans): of A and B
  (the input, where they have none none may appear), of the copy, and the most on any recorded frame of
  the morph and of each leg;
- the topology changes (MorphPlan.events): ends closed, handles removed (T4) or added (T3), the
  step of T, when (frame 0, or between the legs) and where on A (centroids as fractions of A's size);
- time of the plan and of the morph.

A pair that is refused (a tunnel no membrane spans, a non-manifold target) gets the message. A target with
ends is capped, planned closed and its lids opened as ends (core.morph_ends): the events say where and how
large each lid is, on A and on the copy.

Run:  .venv/bin/python benchmarks/bench_metamorphosis.py [--only A:B ...] [--steps 60]
      (the 20,480-node pair of the issue's time target: --only sphere20k:torus)
      plan_morph alone, timed in several checkouts one after the other (an old commit: git worktree add):
      .venv/bin/python benchmarks/bench_metamorphosis.py --only spot:bob --trees /tmp/old /work/main
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
DATA = REPO.parent / "shared" / "data"

from simplex_addon import core  # noqa: E402
from simplex_addon.core.errors import SimplexError  # noqa: E402
from simplex_addon.core.fitting import fold_count  # noqa: E402
from simplex_addon.core.io import load_triangle_mesh  # noqa: E402


def _icosphere(s: int):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=s)
    return np.asarray(m.vertices), np.asarray(m.faces)


def _file(rel: str):
    return load_triangle_mesh(str(DATA / rel))


SOURCES = {
    "sphere": lambda: _icosphere(3),
    "sphere20k": lambda: _icosphere(5),
    "spot": lambda: _file("closed/spot_triangulated.obj"),
    "bob": lambda: _file("closed/bob_tri.obj"),
    "torus": lambda: _file("closed/torus.off"),
    "eight": lambda: _file("closed/eight.off"),
    "kitten": lambda: _file("closed/kitten.nf20k.off"),
    "armadillo": lambda: _file("closed/armadillo_1k.off"),
    "bunny": lambda: _file("closed/bunny.off"),
    "fertility": lambda: _file("closed/fertility.off"),
    "eight.hole": lambda: _file("open/eight.hole.off"),
    "face": lambda: _file("open/face.obj"),
    "halftunnel": lambda: _file("open/halftunnel.off"),
    "blub": lambda: _file("closed/blub_triangulated.obj"),
    "hand": lambda: _file("closed/hand_surface.off"),
    "lion": lambda: _file("open/lion.off"),
    "rabbit": lambda: _file("open/tum_rabbit.ply"),
    "bun_zipper": lambda: _file("open/bun_zipper.ply"),
}

#: (A, B, nodes of the copy or None for plan_morph's default)
PAIRS = [
    ("sphere", "torus", 2000),
    ("sphere", "eight", 2000),
    ("torus", "sphere", None),  # genus down: a T4 cut
    ("eight", "sphere", None),  # two cuts
    ("eight", "torus", None),  # one cut of two
    ("torus", "eight", None),
    ("eight.hole", "eight", 2500),  # an end closed
    ("face", "spot", None),  # an end closed
    ("halftunnel", "sphere", None),  # three ends closed
    ("armadillo", "torus", 2000),
    ("spot", "bob", None),
    ("bob", "torus", None),
    ("sphere", "kitten", 5000),
    ("bunny", "spot", None),
    ("sphere", "fertility", 5000),
    ("bob", "eight", None),  # positive genera both: A's handle cut, B's two joined
    ("kitten", "bob", None),  # the same genus: the direct path where it is clean
    ("eight", "kitten", None),
    ("torus", "fertility", None),
    ("eight", "fertility", None),
    ("sphere20k", "torus", 20480),  # the size target: only with --only sphere20k:torus (about 2 min)
    ("armadillo", "kitten", None),  # further pairs for the copy's untangling (core.untangle), on request
    ("blub", "bob", None),
    ("hand", "spot", None),
    ("sphere", "face", None),  # targets with ends (core.morph_ends): an end opened
    ("sphere", "halftunnel", None),  # three ends opened
    ("eight", "eight.hole", None),  # genus 2 with an end
    ("torus", "eight.hole", None),  # a handle added and an end opened
    ("halftunnel", "face", None),  # open -> open: three ends closed, one opened
    ("face", "lion", None),
    ("sphere", "rabbit", None),
    ("sphere", "bun_zipper", 5000),  # five small holes
    ("bunny", "torus", None),  # spherical starts laid round B (issue 12: starts partly inside B), on request
    ("blub", "eight", None),
]
#: Pairs run only when asked for by --only.
ON_REQUEST = {
    ("sphere20k", "torus"),
    ("armadillo", "kitten"),
    ("blub", "bob"),
    ("hand", "spot"),
    ("face", "lion"),
    ("sphere", "rabbit"),
    ("sphere", "bun_zipper"),
    ("bunny", "torus"),
    ("blub", "eight"),
}


def most_crossings(checks) -> str:
    """The most crossing pairs on any frame (:func:`check_frames`), as text: ``"at least N"`` where some frame's
    count stopped at its cap (``complete`` False: that frame may cross more than any count printed)."""
    most = max(int(c["intersections"]) for c in checks)
    return f"{most:,}" if all(c.get("complete", True) for c in checks) else f"at least {most:,}"


def run_pair(a_name: str, b_name: str, nodes, steps: int) -> dict:
    va, ta = SOURCES[a_name]()
    vb, tb = SOURCES[b_name]()
    a = core.from_triangles(va, ta)
    row = dict(pair=f"{a_name} -> {b_name}", a_nodes=a.n_nodes, b_tris=len(tb), g_a=a.counts.genus)
    row["g_b"] = core.from_triangles(vb, tb).counts.genus
    t0 = time.perf_counter()
    try:
        plan = core.plan_morph(a, vb, tb, nodes=nodes)
    except core.TopologyError as exc:
        row["refused"] = str(exc)
        row["plan_s"] = time.perf_counter() - t0
        return row
    except SimplexError as exc:  # the fit itself failed (a divergence): reported, not hidden
        row["refused"] = f"FAILED ({type(exc).__name__}) {exc}"
        row["plan_s"] = time.perf_counter() - t0
        return row
    row["plan_s"] = time.perf_counter() - t0
    row.update(start_nodes=plan.start.n_nodes, g_after=plan.start.counts.genus, acc=plan.accuracy)
    row["folds_start"] = fold_count(plan.start)
    row["folds_copy"] = plan.folds
    row["x"] = plan.intersections
    size = float(np.linalg.norm(np.ptp(a.points, axis=0)))
    centre = a.points.mean(axis=0)
    row["ends"] = (a.counts.n_ends, plan.start.counts.n_ends)

    def _at(c):
        return "(" + ", ".join(f"{x:+.2f}" for x in (np.asarray(c) - centre) / size) + ")"

    row["where"] = [
        f"{ev['kind']} @T[{ev['step']}] ({ev['when']}) on A "
        + " / ".join(_at(c) for c in ev["on_start"])
        + (
            f" lid {100 * ev['lid_area'][0]:.1f} % of A, {100 * ev['lid_area'][1]:.1f} % of the copy"
            if "lid_area" in ev
            else ""
        )
        for ev in plan.events
    ]
    t1 = time.perf_counter()
    try:  # the legs as cli morph and Morph to Target bake them (graded paths, the iris): MorphPlan.morph_legs
        legs = plan.morph_legs(steps=steps, record_every=max(1, steps // 12))
        row["morph_s"] = time.perf_counter() - t1
        row.update(distance=legs[-1]["result"].distance, size_error=max(leg["result"].size_error for leg in legs))
        checks = [c for leg in legs for c in leg["frames"]]
        row["folds_frames"] = max(c["folds"] for c in checks)
        row["x_frames"] = most_crossings(checks)
        if len(legs) > 1:  # per leg (the genus changes between them)
            row["legs"] = " ; ".join(
                f"{f[0]}..{max(f)}..{f[-1]} (x {most_crossings(leg['frames'])})"
                for leg in legs
                for f in [[x["folds"] for x in leg["frames"]]]
            )
    except SimplexError as exc:
        row["morph_s"] = time.perf_counter() - t1
        row["morph_error"] = str(exc).split(":")[0]
    return row


def _fmt(row: dict) -> str:
    head = f"| {row['pair']} | {row['a_nodes']:,} | {row['b_tris']:,} |"
    if "refused" in row:
        return (
            head + f" - | {row['g_a']} -> - (B {row['g_b']}) | {row['refused'][:160]}... | | | | | | | "
            f"{row['plan_s']:.1f} |"
        )
    acc = row["acc"]
    accs = (
        f"{100 * acc['mean_to_target']:.3f} / {100 * acc['p95_to_target']:.3f} ; "
        f"{100 * acc['mean_from_target']:.3f} / {100 * acc['p95_from_target']:.3f}"
    )
    if "morph_error" in row:
        end = f"failed: {row['morph_error']} | - "
        frames = "-"
    else:
        end = f"{row['distance']:.1e} | {row['size_error']:.1e} "
        frames = f"{row['folds_frames']}"
    folds = f"{row['folds_start']} / {row['folds_copy']} / {frames}"
    x = row["x"]
    xs = f"{x['mesh']} ; {x['target']} / {x['copy']} / {row.get('x_frames', '-')}"
    where = "; ".join(row["where"]) or "-"
    return (
        head + f" {row['start_nodes']:,} | {row['g_a']} -> {row['g_after']} (B {row['g_b']}) ; ends "
        f"{row['ends'][0]} -> {row['ends'][1]} | {accs} | {end}| "
        f"{folds} | {xs} | {row.get('legs', '-')} | {where} | {row['plan_s']:.1f} + {row['morph_s']:.1f} |"
    )


HEADER = (
    "| pair | A nodes | B triangles | start nodes | genus A -> start (B) ; ends | copy -> B mean / p95 ; "
    "B -> copy mean / p95 (% diag) | end shape distance | volume error | folds start / copy / worst frame | "
    "self-intersections A ; B / copy / worst frame | "
    "two legs via the membranes: folds first..worst..last (x: most self-intersections) per leg | "
    "topology changes: where in T, when, where on A (centroids / size) | "
    "time plan + morph (s) |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


#: The plan alone, run in a child process on another checkout (``--trees``): its seconds and its figures as JSON.
_PLAN_CHILD = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
from simplex_addon import core
z = np.load(sys.argv[2])
a = core.from_triangles(z["va"], z["ta"])
nodes = None if int(z["nodes"]) < 0 else int(z["nodes"])
t0 = time.perf_counter()
plan = core.plan_morph(a, z["vb"], z["tb"], nodes=nodes)
out = dict(plan_s=time.perf_counter() - t0, nodes=plan.start.n_nodes, genus=plan.genus, folds=plan.folds,
           accuracy=plan.accuracy, intersections=plan.intersections, cover=list(plan.cover or ()),
           inside=getattr(plan, "start_inside", None),
           kept=next((w.rsplit("; kept ", 1)[-1] for w in plan.warnings if w.startswith("starts tried")), None))
print("PLAN " + json.dumps(out))
"""


def compare_trees(pairs, trees) -> None:
    """``plan_morph`` of each pair in each checkout of ``trees`` (child processes, one after the other, the order
    turned round from pair to pair), as a markdown table: seconds and the copy's figures side by side."""
    import json
    import subprocess
    import tempfile

    names = [Path(t).name for t in trees]
    print(
        "| pair | "
        + " | ".join(f"plan s ({n})" for n in names)
        + " | ratio | same figures | "
        + " ; ".join(names)
        + ": copy -> B / B -> copy mean, p95 (%), folds, crossings of the copy, cover (start inside B, start kept) |"
    )
    print("|---|" + "---|" * len(names) + "---|---|---|")
    for k, (a_name, b_name, nodes) in enumerate(pairs):
        va, ta = SOURCES[a_name]()
        vb, tb = SOURCES[b_name]()
        with tempfile.TemporaryDirectory() as tmp:
            f = Path(tmp) / "pair.npz"
            np.savez(f, va=va, ta=ta, vb=vb, tb=tb, nodes=-1 if nodes is None else nodes)
            order = list(range(len(trees)))[:: -1 if k % 2 else 1]
            got = {}
            for i in order:
                run = subprocess.run(
                    [sys.executable, "-c", _PLAN_CHILD, str(trees[i]), str(f)], capture_output=True, text=True
                )
                line = [x for x in run.stdout.splitlines() if x.startswith("PLAN ")]
                got[i] = (
                    json.loads(line[-1][5:]) if line else dict(error=(run.stderr.strip().splitlines() or ["?"])[-1])
                )

        def figures(r):
            if "error" in r:
                return r["error"][:80]
            a = r["accuracy"]
            return (
                f"{100 * a['mean_to_target']:.3f} / {100 * a['p95_to_target']:.3f} ; {100 * a['mean_from_target']:.3f}"
                f" / {100 * a['p95_from_target']:.3f}, {r['folds']}, {r['intersections'].get('copy')}, "
                + (f"{r['cover'][0]:.3f}" if r["cover"] else "-")
                + (f", start {100 * r['inside']:.0f} % inside B" if r.get("inside") is not None else "")
                + (f", kept {r['kept']}" if r.get("kept") else "")
            )

        secs = [got[i].get("plan_s") for i in range(len(trees))]
        ratio = f"{secs[-1] / secs[0]:.2f}x" if None not in secs else "-"
        keys = ("nodes", "genus", "folds", "accuracy", "intersections", "cover")
        same = all({x: got[i].get(x) for x in keys} == {x: got[0].get(x) for x in keys} for i in range(len(trees)))
        print(
            f"| {a_name} -> {b_name} | "
            + " | ".join("-" if x is None else f"{x:.1f}" for x in secs)
            + f" | {ratio} | {'yes' if same else 'NO'} | "
            + " ; ".join(figures(got[i]) for i in range(len(trees)))
            + " |",
            flush=True,
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="pairs as A:B (e.g. sphere:torus)")
    ap.add_argument("--steps", type=int, default=60, help="morph steps")
    ap.add_argument(
        "--trees",
        nargs="+",
        help="checkouts to time plan_morph in, one after the other per pair (e.g. an old commit's git worktree, "
        "then this one): seconds, their ratio (last / first) and whether the plans' figures are the same",
    )
    args = ap.parse_args(argv)
    pairs = [p for p in PAIRS if (p[0], p[1]) not in ON_REQUEST]
    if args.only:
        want = [tuple(s.split(":")) for s in args.only]
        pairs = [p for w in want for p in PAIRS if (p[0], p[1]) == w]  # in the order asked
    if args.trees:
        compare_trees(pairs, args.trees)
        return 0
    print(HEADER, flush=True)
    for a_name, b_name, nodes in pairs:
        print(_fmt(run_pair(a_name, b_name, nodes, args.steps)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
