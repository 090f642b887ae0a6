"""The copy's untangling (core.untangle, issue 12 item 3): folds and crossings before and after, fit both ways.

Two tables:

1. Crumpled fits of real meshes on themselves (the simplex dual of a mesh of ../shared/data,
   whose nodes lie on its triangles): a disc of nodes round node 0 mirrored across a line of the
   tangent plane (a sheet turned over, folded at its rim) or shoved sideways by its radius (piled
   onto its neighbours), then put back onto the mesh by closest points.
2. Metamorphosis copies: ``core.plan_morph`` for pairs of ``bench_metamorphosis.py`` with the
   hook that untangles the copy switched off, then ``untangle`` on that copy.

Columns: nodes; the copy's cover of B (signed / unsigned, ``target_cover``: 1 covering B once);
folded nodes, faces turned against B, crossing triangle pairs, before -> after; the fit both ways
(mean / p95, % of B's diagonal) before -> after; nodes moved; whether the repair was kept (or why
not); seconds of the repair (one run on a shared machine: compare within a run only).

3. ``--starts A:B ...``: which start covers B once. The copy of ``_plan_morph`` from A's relaxed
   blob alone with no cover check on its last T5s (the plan before the evened sphere start and the
   cover in ``_badness``), against ``core.plan_morph`` (every start it tries, the copy kept): nodes of
   A and of the copy, the fit both ways, the cover (signed / unsigned), folded nodes, crossing pairs
   and seconds, and the starts tried.

Run:  .venv/bin/python benchmarks/bench_untangle.py [--crumpled-only] [--only A:B ...]
      (--only takes the pairs of bench_metamorphosis.py, e.g. sphere20k:torus spot:bob)
      .venv/bin/python benchmarks/bench_untangle.py --starts spot:bob armadillo:torus
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

import bench_metamorphosis as bm  # noqa: E402

from simplex_addon import core  # noqa: E402
from simplex_addon.core import untangle as un  # noqa: E402
from simplex_addon.core.fitting import MeshTarget  # noqa: E402
from simplex_addon.core.mesh import SimplexMesh  # noqa: E402
from simplex_addon.core.metamorphosis import surface_distances  # noqa: E402

CRUMPLED = [
    ("closed/torus.off", "mirror", 4),
    ("closed/torus.off", "mirror", 8),
    ("closed/torus.off", "shove", 8),
    ("closed/spot_triangulated.obj", "mirror", 6),
    ("closed/armadillo_1k.off", "mirror", 5),
    ("closed/armadillo_1k.off", "shove", 5),
]

HEADER = (
    "| case | nodes | cover | folds | turned faces | crossings | copy -> B mean / p95 | B -> copy mean / p95 "
    "| moved | kept | repair (s) |\n|---|---|---|---|---|---|---|---|---|---|---|"
)


def crumpled(rel: str, how: str, rings: int):
    vb, tb = bm.load_triangle_mesh(str(bm.DATA / rel))
    mesh, target = core.from_triangles(vb, tb), MeshTarget(vb, tb)
    nb = np.asarray(mesh.neighbors, dtype=np.int64)
    seed = np.zeros(mesh.n_nodes, dtype=bool)
    seed[0] = True
    disc = un._grow(seed, nb, rings)
    c = mesh.points[0]
    _, _, tri, _ = target.closest(c[None], return_triangles=True)
    v, t = vb, tb[tri[0]]
    a = np.cross(np.cross(v[t[1]] - v[t[0]], v[t[2]] - v[t[0]]), [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    p = mesh.points.copy()
    d = p[disc] - c
    if how == "mirror":
        p[disc] = c + d - 2.0 * np.outer(d @ a, a)
    else:
        r = np.linalg.norm(d, axis=1)
        p[disc] += 0.8 * r.max() * (1.0 - r / r.max())[:, None] * a
    p[disc] = target.closest(p[disc])[0]
    return SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end), target


def copy_of(a_name: str, b_name: str, nodes):
    va, ta = bm.SOURCES[a_name]()
    vb, tb = bm.SOURCES[b_name]()
    keep = un.untangle_copy
    un.untangle_copy = lambda mesh, target, distances: mesh  # the plan's hook off: the copy as the fit left it
    try:
        plan = core.plan_morph(core.from_triangles(va, ta), vb, tb, nodes=nodes)
    finally:
        un.untangle_copy = keep
    s = plan.start
    return SimplexMesh(plan.target_points, s.neighbors, s.corner_faces, s.face_is_end), (vb, tb)


def row(name: str, mesh: SimplexMesh, target) -> str:
    t0 = time.perf_counter()
    res = un.untangle(mesh, target, distances=surface_distances)
    dt = time.perf_counter() - t0
    if res.accuracy[0]:
        before, after = res.accuracy
    else:
        t = target if isinstance(target, MeshTarget) else MeshTarget(*target)
        before = after = un.fit_of(mesh, t, surface_distances)

    def fit(way):
        b = f"{100 * before['mean_' + way]:.3f} / {100 * before['p95_' + way]:.3f}"
        a = f"{100 * after['mean_' + way]:.3f} / {100 * after['p95_' + way]:.3f}"
        return b if res.mesh is mesh else f"{b} -> {a}"

    cover = f"{res.cover[0]:.2f} / {res.cover[1]:.2f}" if res.cover else "-"
    cross = " -> ".join(f"{x:,}" for x in res.crossings) if res.crossings else "not counted"
    kept = "yes" if res.taken else f"no: {res.note}" if res.note else "nothing to repair"
    return (
        f"| {name} | {mesh.n_nodes:,} | {cover} | {res.folds[0]} -> {res.folds[1]} | {res.inverted[0]} -> "
        f"{res.inverted[1]} | {cross} | {fit('to_target')} | {fit('from_target')} | {res.moved} | {kept} | {dt:.1f} |"
    )


STARTS_HEADER = (
    "| pair | plan | A nodes | copy nodes | copy -> B mean / p95 | B -> copy mean / p95 | cover | folds | crossings "
    "| s |\n|---|---|---|---|---|---|---|---|---|---|"
)


def starts_row(a_name: str, b_name: str, nodes, before: bool) -> str:
    """One plan of table 3: the blob alone, no cover check (``before``), or ``plan_morph`` as it is."""
    from simplex_addon.core import metamorphosis as mm

    va, ta = bm.SOURCES[a_name]()
    vb, tb = bm.SOURCES[b_name]()
    a = core.from_triangles(va, ta)
    t0 = time.perf_counter()
    if before:
        keep = mm._covers_more
        mm._covers_more = lambda *args: False
        try:
            plan = mm._plan_morph(a, vb, tb, nodes=nodes, start="blob")
        finally:
            mm._covers_more = keep
    else:
        plan = core.plan_morph(a, vb, tb, nodes=nodes)
    dt = time.perf_counter() - t0
    s = plan.start
    copy = SimplexMesh(plan.target_points, s.neighbors, s.corner_faces, s.face_is_end)
    acc = plan.accuracy
    cover = un.target_cover(copy, MeshTarget(vb, tb))
    tried = [w for w in plan.warnings if w.startswith("starts tried")]
    return (
        f"| {a_name} -> {b_name} | {'blob alone' if before else 'plan_morph'} | {a.n_nodes:,} | {copy.n_nodes:,} | "
        f"{100 * acc['mean_to_target']:.3f} / {100 * acc['p95_to_target']:.3f} | "
        f"{100 * acc['mean_from_target']:.3f} / {100 * acc['p95_from_target']:.3f} | {cover[0]:.2f} / {cover[1]:.2f} | "
        f"{plan.folds} | {plan.intersections.get('copy', 0):,} | {dt:.0f} |" + (f"\n\n{tried[0]}\n" if tried else "")
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=[], help="metamorphosis pairs as A:B (from bench_metamorphosis.py)")
    ap.add_argument("--crumpled-only", action="store_true", help="only the crumpled fits")
    ap.add_argument("--starts", nargs="*", default=[], help="table 3 only: the blob alone against plan_morph, A:B")
    args = ap.parse_args(argv)
    if args.starts:
        nodes_of = {(a, b): n for a, b, n in bm.PAIRS}
        print(STARTS_HEADER, flush=True)
        for pair in args.starts:
            a_name, b_name = pair.split(":")
            for before in (True, False):
                print(starts_row(a_name, b_name, nodes_of.get((a_name, b_name)), before), flush=True)
        return 0
    print(HEADER, flush=True)
    for rel, how, rings in CRUMPLED:
        mesh, target = crumpled(rel, how, rings)
        done = {"mirror": "mirrored", "shove": "shoved"}[how]
        print(row(f"{Path(rel).name}, a disc of {rings} rings {done}", mesh, target), flush=True)
    if args.crumpled_only:
        return 0
    want = {tuple(s.split(":")) for s in args.only}
    for a_name, b_name, nodes in bm.PAIRS:
        if (a_name, b_name) in want:
            mesh, target = copy_of(a_name, b_name, nodes)
            print(row(f"{a_name} -> {b_name} (the copy)", mesh, target), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
