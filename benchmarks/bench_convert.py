"""Core conversion speed: triangle mesh -> simplex mesh, on icospheres of 20k to 1.3M triangles.

    .venv/bin/python benchmarks/bench_convert.py [--repeat 3] [--max-subdivisions 8]

Prints, per size: the core conversion (from_triangles plus the face rows, i.e.
everything a caller needs), with Blender-style edge ids (the operator's fast
path) and without, the time per triangle, and the growth against n log n from
the smallest size. Baseline measured in the same run: one numpy argsort of the
3t half-edge keys, the cheapest sort-based pairing could be.

From 50,000 triangles the conversion puts the geometry pass, the pairing checks
and the face walk on a second core; the "caller CPU" column is the CPU time of
the calling thread alone (``time.thread_time``) on the edge-ids path, which a
busy machine disturbs less than the wall time. The comparison with Geometry
Nodes' Dual Mesh, through the whole operator, is ``bench_operator.py``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simplex_addon.core import from_triangles  # noqa: E402


def best_of(fn, repeat, clock=time.perf_counter):
    best = float("inf")
    for _ in range(repeat):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def edge_ids_of(t):
    """Undirected edge id per half-edge, as Blender's .corner_edge provides (not timed)."""
    src = t.ravel()
    dst = np.roll(t, -1, axis=1).ravel()
    lo = np.minimum(src, dst)
    _, inv = np.unique(lo * (t.max() + 1) + (src + dst - lo), return_inverse=True)
    return inv.ravel()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--max-subdivisions", type=int, default=8)
    args = ap.parse_args()
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    rows = []
    for sub in range(5, args.max_subdivisions + 1):
        ico = trimesh.creation.icosphere(subdivisions=sub)
        v, t = np.asarray(ico.vertices), np.asarray(ico.faces, dtype=np.int64)
        eids = edge_ids_of(t)

        def full(v=v, t=t):
            m = from_triangles(v, t)
            return m.face_offsets, m.face_vertices

        def fast(v=v, t=t, eids=eids):
            m = from_triangles(v, t, edge_ids=eids)
            return m.face_offsets, m.face_vertices

        keys = t.ravel() * len(v) + np.roll(t, -1, axis=1).ravel()
        base = best_of(lambda keys=keys: np.argsort(keys), args.repeat)
        rows.append(
            (
                len(t),
                best_of(full, args.repeat),
                best_of(fast, args.repeat),
                best_of(fast, args.repeat, time.thread_time),
                base,
            )
        )
    n0, t0 = rows[0][0], rows[0][1]
    print(
        "| triangles | core convert (s) | with edge ids (s) | with edge ids, caller CPU (s) | us / triangle "
        "| growth vs n log n | argsort baseline (s) | convert / argsort |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n, tf, te, tc, tb in rows:
        nlogn = (n * np.log(n)) / (n0 * np.log(n0))
        print(
            f"| {n:,} | {tf:.3f} | {te:.3f} | {tc:.3f} | {1e6 * tf / n:.2f} | {tf / t0 / nlogn:.2f} | {tb:.3f} "
            f"| {tf / tb:.1f} |"
        )
    print("\ntarget: core conversion of 1.3M triangles under 2 s; growth vs n log n should stay near 1")
    print(f"load average (1, 5, 15 min): {load} before, {' '.join(f'{x:.2f}' for x in os.getloadavg())} after")


if __name__ == "__main__":
    main()
