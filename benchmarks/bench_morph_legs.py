"""The baked legs of a morph across structures (issue 12 item 3): worst-frame folds and crossings, and the iris.

For each pair A -> B (names as in bench_metamorphosis.py), the plan is computed once (and kept in a pickle
under --cache, so that the legs can be morphed again without planning), then the legs are morphed as
``cli morph`` bakes them (core.morph_legs.morph_legs) and every baked state is checked (folded nodes,
crossing triangle pairs counted in full: no cap, float32 as Blender keeps them).
Printed per pair, in the same run: on the plain MorphPath, on GradedPath with every star weighted alike
(core.morph_legs.RELATIVE 0), on that with the iris (core.morph_legs.IRIS_CLOSING and IRIS_OPENING), and on
GradedPath with the stars weighted by their sizes (RELATIVE, the default) and the iris, on that with no leg morphed
again with its stars' turns smoothed (``no-smooth-turns``: core.morph_legs.SMOOTH_TURNS 0), on that with the rotation
vectors' branches chosen breadth first everywhere (``no-unwrap-tree``: core.morph_legs.UNWRAP_TREE off)
(``--variants`` picks some; ``polar`` / ``polar+recount``: the openings charted in polar coordinates only,
core.morph_legs.OPENING_CHARTS, and with each leg's counts found afresh, COUNT_ONCE off, as at 3297dfe):
the worst frame of each leg (folded nodes / crossing pairs), the end distance, the morph's time (wall and CPU seconds);
then the topology changes with the frame they show at (core.morph_legs.morph_events).

Run:  .venv/bin/python benchmarks/bench_morph_legs.py --only torus:eight eight:torus [--steps 60] [--cache DIR]
      [--variants plain even even+iris relative+iris polar polar+recount no-waist no-leg-bound no-smooth-turns
       no-unwrap-tree]
      [--cost]
"""

from __future__ import annotations

import argparse
import importlib
import pickle
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_metamorphosis import PAIRS, SOURCES  # noqa: E402

from simplex_addon import core  # noqa: E402
from simplex_addon.core.fitting import fold_count  # noqa: E402
from simplex_addon.core.intersect import mesh_self_intersections  # noqa: E402
from simplex_addon.core.morph_legs import event_text, morph_events, morph_legs  # noqa: E402

morph_legs_module = importlib.import_module("simplex_addon.core.morph_legs")


def plan_of(a_name: str, b_name: str, cache: Path | None):
    nodes = dict(((a, b), n) for a, b, n in PAIRS).get((a_name, b_name))
    path = None if cache is None else cache / f"{a_name}__{b_name}.pickle"
    if path is not None and path.exists():
        with open(path, "rb") as fh:
            return pickle.load(fh), 0.0
    va, ta = SOURCES[a_name]()
    vb, tb = SOURCES[b_name]()
    a = core.from_triangles(va, ta)
    t0 = time.perf_counter()
    plan = core.plan_morph(a, vb, tb, nodes=nodes)
    sec = time.perf_counter() - t0
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as fh:
            pickle.dump(plan, fh)
    return plan, sec


def worst(mesh, states):
    """(most folded nodes, most crossing pairs, the state with the most folds) over the states as baked (float32)."""
    baked = [np.asarray(x, dtype=np.float32).astype(np.float64) for x in states]
    f = [int(fold_count(mesh, x)) for x in baked]
    x = [mesh_self_intersections(mesh, s).count for s in baked]
    return max(f), max(x), int(np.argmax(f))


#: name -> (GRADED, RELATIVE, the iris[, OPENING_CHARTS, COUNT_ONCE]), the path variants a pair is morphed on
VARIANTS = {
    "plain": (False, 0.0, False),
    "even": (True, 0.0, False),
    "even+iris": (True, 0.0, True),
    "relative+iris": (True, morph_legs_module.RELATIVE, True),
    # the default's openings charted in polar coordinates only, each leg's counts found afresh (as at 3297dfe)
    "polar+recount": (True, morph_legs_module.RELATIVE, True, ("polar",), False),
    # ... in polar coordinates only, the counts found once
    "polar": (True, morph_legs_module.RELATIVE, True, ("polar",), True),
    # the default without a T3's rims drawn in together as one ring (OPENING_CHARTS' "waist"), as at 172f949
    "no-waist": (True, morph_legs_module.RELATIVE, True, ("polar", "tutte"), True),
    # the default with each ring closed at frame 0 drawn in only as far as its start allows (IRIS_LEG_BOUND off)
    "no-leg-bound": (True, morph_legs_module.RELATIVE, True),
    # the default with no leg morphed again with its stars' turns smoothed (SMOOTH_TURNS 0), as before
    "no-smooth-turns": (True, morph_legs_module.RELATIVE, True),
    # the default with the rotation vectors' branches chosen breadth first everywhere (UNWRAP_TREE off), as before
    "no-unwrap-tree": (True, morph_legs_module.RELATIVE, True),
}
NAMES = {
    "plain": "MorphPath",
    "even": "GradedPath, stars alike",
    "even+iris": "GradedPath, stars alike, the iris",
    "relative+iris": "GradedPath, stars by size, the iris",
    "polar+recount": "stars by size, the iris, openings charted polar only, counts found afresh",
    "polar": "stars by size, the iris, openings charted polar only",
    "no-waist": "stars by size, the iris, no T3 opened as a waist",
    "no-leg-bound": "stars by size, the iris, rings drawn in only as far as the start allows",
    "no-smooth-turns": "stars by size, the iris, every star turning by its own rotation (no smoothed turns)",
    "no-unwrap-tree": "stars by size, the iris, the rotations' branches breadth first (no unwrapping along the tree)",
}
DEFAULTS = (morph_legs_module.OPENING_CHARTS, morph_legs_module.COUNT_ONCE)
SMOOTH_TURNS = morph_legs_module.SMOOTH_TURNS


def run(a_name, b_name, steps, cache, hold, variants=tuple(VARIANTS)):
    """The pair's legs morphed on each of ``variants`` (:data:`VARIANTS`), in one run."""
    plan, plan_s = plan_of(a_name, b_name, cache)
    print(f"## {a_name} -> {b_name} (plan {plan_s:.0f} s{', cached' if not plan_s else ''})")
    for variant in variants:
        graded, relative, iris, *rest = VARIANTS[variant]
        charts, once = rest or DEFAULTS
        morph_legs_module.GRADED, morph_legs_module.RELATIVE = graded, relative
        morph_legs_module.OPENING_CHARTS, morph_legs_module.COUNT_ONCE = charts, once
        morph_legs_module.IRIS_CLOSING = morph_legs_module.IRIS_OPENING = iris
        morph_legs_module.IRIS_LEG_BOUND = variant != "no-leg-bound"
        morph_legs_module.SMOOTH_TURNS = 0 if variant == "no-smooth-turns" else SMOOTH_TURNS
        morph_legs_module.UNWRAP_TREE = variant != "no-unwrap-tree"
        t0, c0 = time.perf_counter(), time.process_time()
        res = morph_legs(plan, steps=steps, every=max(1, steps // 12), hold=hold)
        morph_s, morph_cpu = time.perf_counter() - t0, time.process_time() - c0
        per, frame, tot = [], 0, [0, 0]
        for k, (m, r) in enumerate(res.legs):
            f, x, i = worst(m, r.states)
            per.append(f"leg {k} ({m.n_nodes} nodes, genus {m.counts.genus}, {len(r.states)} states): {f} / {x}")
            tot = [max(tot[0], f), max(tot[1], x)]
            frame += len(r.states)
        name = NAMES[variant]
        print(
            f"  {name}: worst frame {tot[0]} folded nodes / {tot[1]} crossing pairs; "
            + "; ".join(per)
            + f"; end distance {res.distance:.1e}, morph {morph_s:.1f} s (CPU {morph_cpu:.1f} s)"
        )
        for d in res.iris:
            ev = plan.events[d["event"]]
            m = res.legs[d["leg"]][0]
            c = m.points[d["nodes"]].mean(axis=0)
            what = "lid nodes" if d["leg"] == 0 else "rim nodes"
            how = "drawn in to" if d["leg"] == 0 else f"opened ({d.get('how', 'hole')}) from"
            print(
                f"    iris: {ev['kind']} (event {d['event']}, T step {ev['step']}): {len(d['nodes'])} {what} round "
                f"({c[0]:.2f}, {c[1]:.2f}, {c[2]:.2f}) {how} {d['ratio']:g} over states {d['states'][0]}.."
                f"{d['states'][1]} of leg {d['leg']}"
            )
        for note in res.notes:
            print(f"    note: {note}")
        if res.smoothed:
            print(f"    smoothed turns (core.morph_legs.SMOOTH_TURNS) kept on leg(s) {res.smoothed}")
    for ev in morph_events(plan, 0, res.switches, legs=res):
        print("  " + event_text(ev))


def cost(a_name, b_name, steps, cache, hold, repeats=2):
    """morph_legs with each leg's counts found afresh (core.morph_legs.COUNT_ONCE off, as at 3297dfe) and once,
    alternated ``repeats`` times in one run (openings charted polar only, as at 3297dfe): its time, the calls
    to and time in the crossing and fold counts, and whether both give the same states, notes and iris."""
    from simplex_addon.core import fitting, intersect

    plan, _ = plan_of(a_name, b_name, cache)
    real_x, real_f = intersect.mesh_self_intersections, fitting.fold_count
    stat = dict.fromkeys(("x", "xt", "f", "ft"), 0)

    def timed(fn, n, t):
        def call(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                stat[n] += 1
                stat[t] += time.perf_counter() - t0

        return call

    intersect.mesh_self_intersections = timed(real_x, "x", "xt")
    fitting.fold_count = timed(real_f, "f", "ft")
    morph_legs_module.OPENING_CHARTS = ("polar",)
    got = {}
    try:
        for once in (False, True) * repeats:
            morph_legs_module.COUNT_ONCE = once
            stat.update(dict.fromkeys(stat, 0))
            t0 = time.perf_counter()
            res = morph_legs(plan, steps=steps, every=max(1, steps // 12), hold=hold)
            sec = time.perf_counter() - t0
            key = [r.states.tobytes() for _, r in res.legs], res.notes, [(d["event"], d["ratio"]) for d in res.iris]
            got.setdefault(once, key)
            print(
                f"  {a_name} -> {b_name}, counts {'once' if once else 'afresh'}: morph_legs {sec:.1f} s; crossings"
                f" {stat['x']} calls, {stat['xt']:.1f} s; folds {stat['f']} calls, {stat['ft']:.1f} s",
                flush=True,
            )
    finally:
        intersect.mesh_self_intersections, fitting.fold_count = real_x, real_f
        morph_legs_module.OPENING_CHARTS, morph_legs_module.COUNT_ONCE = DEFAULTS
    print(f"  identical states, notes and iris: {got[False] == got[True]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", required=True, help="pairs as A:B (e.g. torus:eight)")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--hold", default="volume")
    ap.add_argument("--cache", default="/tmp/bench_morph_legs", help="directory of pickled plans ('' for none)")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument(
        "--cost", action="store_true", help="time morph_legs with its counts found afresh and once, alternated"
    )
    args = ap.parse_args(argv)
    cache = Path(args.cache) if args.cache else None
    for pair in args.only:
        a, b = pair.split(":")
        if args.cost:
            cost(a, b, args.steps, cache, args.hold)
        else:
            run(a, b, args.steps, cache, args.hold, args.variants)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
