"""core.fitting.MeshTarget.closest against the implementation before it was sped up (issue 12: the plan's time).

``closest`` answers every closest-surface-point query of the fit, of the copy's untangling and of the
plan's measures (about 3,000 calls and 2.7 million queries in a spot -> bob plan). This bench times the
current ``MeshTarget.closest`` and :func:`reference_closest` (the code before: the ring of the nearest vertex
assembled from the compressed rows on every call, each of Ericson's regions a boolean gather) alternately in
one run, on the same target and queries, and checks that every output is bit-identical (``np.array_equal``
on the points, the distances, the triangles and the barycentric coordinates).

Query sets:

- ``surface``: for each closed mesh of ../shared/data, points on random triangles moved off the surface
  by normal noise of 0, 0.1 %, 1 % and 10 % of the bounding-box diagonal, in batches of 200, 2,000 and
  20,000 (the plan's calls are mostly 100 to 1,000 queries);
- ``fan``: a cone whose apex has 3,000 triangles (the padded ring table is not built: the rows are
  assembled per call);
- ``--capture A:B``: the calls of ``core.plan_morph(A, B)`` itself (every call's target and queries,
  recorded by wrapping ``closest``; one plan, about a minute), replayed; ``--save FILE`` / ``--load FILE``
  keep them.

Printed: a markdown table, per set, of calls, queries, seconds of the reference and of the current code, the
ratio, and whether every output was identical.

Run:  .venv/bin/python benchmarks/bench_closest.py [--quick] [--capture spot:bob] [--save F.pkl | --load F.pkl]
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))
DATA = REPO.parent / "shared" / "data"

from simplex_addon.core import fitting  # noqa: E402
from simplex_addon.core.fitting import MeshTarget, _workers  # noqa: E402
from simplex_addon.core.io import load_triangle_mesh  # noqa: E402


def reference_triangles(points, a, b, c):
    """``closest_points_on_triangles`` before: a boolean gather per region (for the comparison)."""
    p, a, b, c = (np.asarray(x, dtype=np.float64) for x in (points, a, b, c))
    ab, ac, ap = b - a, c - a, p - a
    dot = lambda u, v: np.einsum("ij,ij->i", u, v)  # noqa: E731
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = p - b
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = p - c
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    k = len(p)
    v = np.zeros(k)
    w = np.zeros(k)
    done = np.zeros(k, dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        m = (d1 <= 0) & (d2 <= 0)
        done |= m
        m = ~done & (d3 >= 0) & (d4 <= d3)
        v[m] = 1.0
        done |= m
        m = ~done & (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        v[m] = d1[m] / (d1[m] - d3[m])
        done |= m
        m = ~done & (d6 >= 0) & (d5 <= d6)
        w[m] = 1.0
        done |= m
        m = ~done & (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        w[m] = d2[m] / (d2[m] - d6[m])
        done |= m
        m = ~done & (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
        t = (d4[m] - d3[m]) / ((d4[m] - d3[m]) + (d5[m] - d6[m]))
        v[m] = 1.0 - t
        w[m] = t
        done |= m
        m = ~done
        den = va[m] + vb[m] + vc[m]
        v[m] = vb[m] / den
        w[m] = vc[m] / den
    bad = ~(np.isfinite(v) & np.isfinite(w))
    v[bad] = 0.0
    w[bad] = 0.0
    q = a + v[:, None] * ab + w[:, None] * ac
    diff = p - q
    return q, np.stack([1.0 - v - w, v, w], axis=1), dot(diff, diff)


def reference_closest(self, queries, workers: int = 0, return_triangles: bool = False):
    """``MeshTarget.closest`` before (for the comparison): the ring rebuilt from the compressed rows per call."""
    q = np.asarray(queries, dtype=np.float64).reshape(-1, 3)
    k = len(q)
    workers = workers or _workers(k)
    if k == 0:
        out, dist = np.zeros((0, 3)), np.zeros(0)
        return (out, dist, np.zeros(0, dtype=np.int64), np.zeros((0, 3))) if return_triangles else (out, dist)
    dc, cand = self.tree.query(q, k=self.candidates, workers=workers)
    cand = np.asarray(cand).reshape(k, -1)
    dc = np.asarray(dc).reshape(k, -1)
    dv, vi = self.vertex_tree.query(q, workers=workers)
    deg = self._vt_off[vi + 1] - self._vt_off[vi]
    width = int(deg.max())
    ring = np.full((k, width), -1, dtype=np.int64)
    col = np.arange(width)
    take = col[None, :] < deg[:, None]
    ring[take] = self._vt[
        np.repeat(self._vt_off[vi], deg) + (np.arange(int(deg.sum())) - np.repeat(np.cumsum(deg) - deg, deg))
    ]
    ring = np.where(take, ring, cand[:, :1])
    same = ring[:, :, None] == cand[:, None, :]
    keep_ring = ~same.any(axis=2)
    ub = np.where(deg > 0, dv, np.inf)
    lb = dc - self._radius[cand]
    keep_cand = (lb <= ub[:, None] + 1e-9 * (dc + ub[:, None])) | same.any(axis=1)
    keep = np.concatenate([keep_cand, keep_ring], axis=1)
    if not self._prune:
        keep[:] = True
    rows, cols = np.nonzero(keep)
    tri = np.concatenate([cand, ring], axis=1)[rows, cols]
    cp, bary, d2 = reference_triangles(q[rows], self._a[tri], self._b[tri], self._c[tri])
    starts = np.zeros(k, dtype=np.int64)
    np.cumsum(keep.sum(axis=1)[:-1], out=starts[1:])
    rowmin = np.minimum.reduceat(d2, starts)
    hit = np.flatnonzero(d2 == rowmin[rows])
    first = np.ones(len(hit), dtype=bool)
    first[1:] = rows[hit[1:]] != rows[hit[:-1]]
    sel = hit[first]
    out = cp[sel]
    dist = np.sqrt(d2[sel])
    if return_triangles:
        return out, dist, tri[sel], bary[sel]
    return out, dist


def capture(pair: str) -> dict:
    """Every ``closest`` call of ``core.plan_morph`` for ``pair`` ("A:B" of bench_metamorphosis): targets, queries."""
    import bench_metamorphosis as bm

    from simplex_addon import core

    a_name, b_name = pair.split(":")
    va, ta = bm.SOURCES[a_name]()
    vb, tb = bm.SOURCES[b_name]()
    plain = MeshTarget.closest
    targets, calls, alive = [], [], {}

    def recorded(self, queries, workers=0, return_triangles=False):
        if id(self) not in alive or alive[id(self)][0] is not self:  # ids are reused once a target is freed
            alive[id(self)] = (self, len(targets))
            targets.append((np.array(self.vertices), np.array(self.triangles), self.candidates))
        calls.append((alive[id(self)][1], np.array(queries, dtype=np.float64).reshape(-1, 3), return_triangles))
        return plain(self, queries, workers, return_triangles)

    MeshTarget.closest = recorded
    try:
        t0 = time.perf_counter()
        core.plan_morph(core.from_triangles(va, ta), vb, tb)
        print(f"captured {pair}: {len(calls)} calls on {len(targets)} targets, plan {time.perf_counter() - t0:.1f} s")
    finally:
        MeshTarget.closest = plain
    return dict(pair=pair, targets=targets, calls=calls)


def surface_sets(quick: bool):
    rng = np.random.default_rng(12)
    names = ["bob_tri.obj", "kitten.nf20k.off"] if quick else sorted(p.name for p in (DATA / "closed").glob("*.o*"))
    for name in names:
        v, t = load_triangle_mesh(str(DATA / "closed" / name))
        target = MeshTarget(v, t)
        diag = float(np.linalg.norm(np.ptp(v, axis=0)))
        calls = []
        for n, reps in ((200, 10), (2000, 3), (20000, 1)):
            for noise in (0.0, 1e-3, 1e-2, 1e-1):
                for _ in range(reps):
                    tri = rng.integers(0, len(t), n)
                    bary = rng.dirichlet([1.0, 1.0, 1.0], n)
                    p = np.einsum("ni,nij->nj", bary, v[t[tri]]) + rng.normal(scale=noise * diag, size=(n, 3))
                    calls.append((target, p, bool(rng.integers(2))))
        yield f"surface {name}", calls


def fan_set():
    n = 3000
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rim = np.stack([np.cos(ang), np.sin(ang), np.zeros(n)], axis=1)
    v = np.vstack([rim, [[0, 0, 1.0]], [[0, 0, -0.2]]])
    i = np.arange(n)
    t = np.vstack([np.stack([i, (i + 1) % n, np.full(n, n)], 1), np.stack([(i + 1) % n, i, np.full(n, n + 1)], 1)])
    target = MeshTarget(v, t)
    assert target._ring_table is None
    rng = np.random.default_rng(3)
    return "fan (apex of 3,000 triangles)", [(target, rng.normal(scale=0.7, size=(1000, 3)), True) for _ in range(5)]


def run(name, calls) -> str:
    t_ref = t_new = 0.0
    same = True
    for j, (target, q, tri) in enumerate(calls):
        first = (reference_closest, MeshTarget.closest)[j % 2]  # alternately first
        for f in (first, (MeshTarget.closest if first is reference_closest else reference_closest)):
            t0 = time.perf_counter()
            out = f(target, q, return_triangles=tri)
            dt = time.perf_counter() - t0
            if f is reference_closest:
                t_ref, ref = t_ref + dt, out
            else:
                t_new, new = t_new + dt, out
        same &= all(np.array_equal(x, y) and x.dtype == y.dtype for x, y in zip(ref, new))
    n_q = sum(len(q) for _, q, _ in calls)
    return f"| {name} | {len(calls)} | {n_q:,} | {t_ref:.2f} | {t_new:.2f} | {t_ref / t_new:.2f} | {same} |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="bob and kitten only for the surface sets")
    ap.add_argument("--capture", action="append", default=[], help="A:B of bench_metamorphosis (plan_morph's calls)")
    ap.add_argument("--save", help="pickle the captured calls here")
    ap.add_argument("--load", action="append", default=[], help="captured calls pickled by --save")
    args = ap.parse_args()
    captured = [capture(p) for p in args.capture]
    if args.save and captured:
        with open(args.save, "wb") as f:
            pickle.dump(captured, f, protocol=4)
    for path in args.load:
        with open(path, "rb") as f:
            captured += pickle.load(f)
    print("| queries | calls | queries | reference s | current s | ratio | identical |")
    print("|---|---|---|---|---|---|---|")
    for cap in captured:
        targets = [MeshTarget(v, t, candidates=c) for v, t, c in cap["targets"]]
        print(run(f"plan_morph {cap['pair']}", [(targets[i], q, tri) for i, q, tri in cap["calls"]]), flush=True)
    for name, calls in surface_sets(args.quick):
        print(run(name, calls), flush=True)
    print(run(*fan_set()), flush=True)
    tgt = MeshTarget(*load_triangle_mesh(str(DATA / "closed" / "bob_tri.obj")))
    tgt._prune = False
    q = np.random.default_rng(5).normal(scale=0.5, size=(3000, 3))
    print(run("bob, every pair (_prune False)", [(tgt, q, True)]), flush=True)


if __name__ == "__main__":
    assert fitting.MeshTarget.closest is not reference_closest
    main()
