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

4. ``--copies A:B ...``: the plan's repair before and after, in one run, on the same copy. ``core.plan_morph``
   runs with its hook (``untangle_copy``) recording what it is handed; on the copy of the start the plan keeps,
   ``relax_copy`` (the 3-D relaxations on B alone, the repair before ``chart_untangle``) and ``untangle_copy``
   (the charts first) are timed: folded nodes, crossing pairs, the fit both ways (mean / p95, % of B's
   diagonal) and seconds. ``--save DIR`` keeps the copies handed to the hook (``A_B_k_in.npz``, the target and
   ``A_B_info.json``), ``--load DIR`` reads them back instead of planning (the plan takes minutes).

5. ``--figure PATH``: the cylinder chart's figure (docs/images/annulus_chart.png): a band of torus.off round its
   tube in the plane's annulus e^s (cos theta, sin theta), with one 6-node face of torus.off's dual spread round
   the tube (red) before and after ``chart_untangle``. ``--no-relax`` (with ``--copies``): only the fit's copy and
   ``untangle_copy``, not ``relax_copy``.

Run:  .venv/bin/python benchmarks/bench_untangle.py [--crumpled-only] [--only A:B ...]
      (--only takes the pairs of bench_metamorphosis.py, e.g. sphere20k:torus spot:bob)
      .venv/bin/python benchmarks/bench_untangle.py --starts spot:bob armadillo:torus
      .venv/bin/python benchmarks/bench_untangle.py --copies spot:bob armadillo:torus [--save DIR | --load DIR]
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


COPIES_HEADER = (
    "| pair | copy nodes | repair | folds | crossings | copy -> B mean / p95 | B -> copy mean / p95 | s |\n"
    "|---|---|---|---|---|---|---|---|"
)


def _save_mesh(path: Path, mesh: SimplexMesh) -> None:
    np.savez(
        path, points=mesh.points, neighbors=mesh.neighbors, corner_faces=mesh.corner_faces, face_is_end=mesh.face_is_end
    )


def _load_mesh(path: Path) -> SimplexMesh:
    d = np.load(path)
    return SimplexMesh(d["points"], d["neighbors"], d["corner_faces"], d["face_is_end"])


def planned_copy(a_name: str, b_name: str, nodes, save: Path | None = None, load: Path | None = None):
    """(the copy the plan's hook was handed for the start it kept, B as a MeshTarget, the plan's seconds or None)."""
    import json

    stem = f"{a_name}_{b_name}"
    if load is not None:
        info = json.loads((load / f"{stem}_info.json").read_text())
        t = np.load(load / f"{stem}_target.npz")
        return _load_mesh(load / f"{stem}_{info['kept'][-1]}_in.npz"), MeshTarget(t["vertices"], t["triangles"]), None
    va, ta = bm.SOURCES[a_name]()
    vb, tb = bm.SOURCES[b_name]()
    handed, keep = [], un.untangle_copy

    def hook(mesh, target, distances):
        out = keep(mesh, target, distances)
        handed.append((mesh, out))
        return out

    un.untangle_copy = hook
    t0 = time.perf_counter()
    try:
        plan = core.plan_morph(core.from_triangles(va, ta), vb, tb, nodes=nodes)
    finally:
        un.untangle_copy = keep
    dt = time.perf_counter() - t0
    kept = [k for k, (_, out) in enumerate(handed) if np.array_equal(out.points, plan.target_points)]
    if not kept:
        raise RuntimeError(f"{stem}: the plan's copy is none of the hook's outputs")
    if save is not None:
        import json

        save.mkdir(parents=True, exist_ok=True)
        np.savez(save / f"{stem}_target.npz", vertices=vb, triangles=tb)
        for k, (mesh, _) in enumerate(handed):
            _save_mesh(save / f"{stem}_{k}_in.npz", mesh)
        (save / f"{stem}_info.json").write_text(json.dumps(dict(kept=kept, plan_s=dt)))
    return handed[kept[-1]][0], MeshTarget(vb, tb), dt


def _png(path: Path, img: np.ndarray) -> None:
    """An (h, w, 3) uint8 image as a PNG (zlib, no imaging library)."""
    import struct
    import zlib

    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[y].tobytes() for y in range(h))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    head = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    Path(path).write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", head) + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    )


def _lines(img, a, b, colour, left, scale, size, width=1):
    """Segments a[k] -> b[k] (chart coordinates) drawn into the panel starting at column ``left``."""
    for (x0, y0), (x1, y1) in zip(a, b):
        t = np.linspace(0.0, 1.0, int(max(abs(x1 - x0), abs(y1 - y0)) * scale) + 2)
        xs = (left + size / 2 + scale * (x0 + t * (x1 - x0))).astype(int)
        ys = (size / 2 - scale * (y0 + t * (y1 - y0))).astype(int)
        for dx in range(width):
            for dy in range(width):
                ok = (xs + dx >= 0) & (xs + dx < img.shape[1]) & (ys + dy >= 0) & (ys + dy < img.shape[0])
                img[ys[ok] + dy, xs[ok] + dx] = colour


def figure(path: Path, size: int = 420) -> str:
    """Table 5's figure: B's band on its cylinder chart; a face wound round the tube, before and after the charts."""
    vb, tb = bm.load_triangle_mesh(str(bm.DATA / "closed/torus.off"))
    target, mesh = MeshTarget(vb, tb), core.from_triangles(vb, tb)
    p = mesh.points.copy()
    off, fv = np.asarray(mesh.face_offsets), np.asarray(mesh.face_vertices)
    cen = np.array([p[fv[off[f] : off[f + 1]]].mean(axis=0) for f in range(len(off) - 1)])
    f = int(np.argmax(cen[:, 0]))
    n = fv[off[f] : off[f + 1]]
    rho = np.hypot(p[n, 0], p[n, 1])
    psi, r = np.arctan2(p[n, 1], p[n, 0]), np.hypot(p[n, 2], rho - 1.0)
    phi = np.arctan2(p[n, 2], rho - 1.0).mean() + 2 * np.pi * np.arange(len(n)) / len(n)
    p[n] = np.column_stack([(1 + r * np.cos(phi)) * np.cos(psi), (1 + r * np.cos(phi)) * np.sin(psi), r * np.sin(phi)])
    bad = SimplexMesh(target.closest(p)[0], mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
    res = un.chart_untangle(bad, target, distances=surface_distances)
    c = vb[tb].mean(axis=1)
    band = (np.abs(np.arctan2(c[:, 1], c[:, 0])) < 0.3) & (c[:, 0] > 0)
    row, uv, _ = un._TargetCharts(target).flatten_annulus(band)
    scale = (size / 2 - 8) / (np.abs(uv).max() * 1.05)
    img = np.full((size, 3 * size, 3), 255, dtype=np.uint8)
    tt = tb[band]
    e = np.r_[tt[:, [0, 1]], tt[:, [1, 2]], tt[:, [2, 0]]]
    wound = np.zeros(mesh.n_nodes, dtype=bool)
    wound[n] = True
    for panel, m in enumerate([None, bad, res.mesh]):
        _lines(img, uv[row[e[:, 0]]], uv[row[e[:, 1]]], (200, 200, 200), panel * size, scale, size)
        if m is None:
            continue
        tri, bary = target.closest(m.points, return_triangles=True)[2:]
        xy = np.einsum("mj,mjk->mk", bary, uv[row[tb[tri]]])
        i, j = np.repeat(np.arange(m.n_nodes), 3), np.asarray(m.neighbors).ravel()
        ok = band[tri][i] & band[tri][j] & (i < j)
        red = ok & wound[i] & wound[j]
        _lines(img, xy[i[ok & ~red]], xy[j[ok & ~red]], (30, 60, 160), panel * size, scale, size)
        _lines(img, xy[i[red]], xy[j[red]], (220, 30, 30), panel * size, scale, size, 2)
    _png(path, img)
    return f"{path}: folds / crossings {res.folds[0]} / {res.crossings[0]} -> {res.folds[1]} / {res.crossings[1]}"


def copies_rows(a_name: str, b_name: str, nodes, save=None, load=None, relax=True) -> str:
    """Table 4: ``relax_copy`` (before) and ``untangle_copy`` (after) on the same copy."""
    from simplex_addon.core.fitting import fold_count
    from simplex_addon.core.intersect import mesh_self_intersections

    mesh, target, plan_s = planned_copy(a_name, b_name, nodes, save, load)
    rows = []

    def line(name, m, s):
        acc = un.fit_of(m, target, surface_distances)
        return (
            f"| {a_name} -> {b_name} | {mesh.n_nodes:,} | {name} | {fold_count(m)} | "
            f"{mesh_self_intersections(m).count:,} | {100 * acc['mean_to_target']:.3f} / "
            f"{100 * acc['p95_to_target']:.3f} | {100 * acc['mean_from_target']:.3f} / "
            f"{100 * acc['p95_from_target']:.3f} | {s} |"
        )

    rows.append(line("none (the fit's copy)", mesh, f"plan {plan_s:.0f}" if plan_s else "-"))
    runs = (("relax_copy (before)", un.relax_copy), ("untangle_copy (after)", un.untangle_copy))
    for name, fn in runs if relax else runs[1:]:
        t0 = time.perf_counter()
        out = fn(mesh, target, surface_distances)
        rows.append(line(name, out, f"{time.perf_counter() - t0:.1f}"))
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=[], help="metamorphosis pairs as A:B (from bench_metamorphosis.py)")
    ap.add_argument("--crumpled-only", action="store_true", help="only the crumpled fits")
    ap.add_argument("--starts", nargs="*", default=[], help="table 3 only: the blob alone against plan_morph, A:B")
    ap.add_argument("--copies", nargs="*", default=[], help="table 4 only: the plan's repair before and after, A:B")
    ap.add_argument("--save", type=Path, default=None, help="with --copies: keep the copies handed to the hook here")
    ap.add_argument("--load", type=Path, default=None, help="with --copies: read the copies from here (no plan)")
    ap.add_argument("--no-relax", action="store_true", help="with --copies: untangle_copy only, not relax_copy")
    ap.add_argument("--figure", type=Path, default=None, help="only the cylinder chart's figure, written here")
    args = ap.parse_args(argv)
    if args.figure is not None:
        print(figure(args.figure))
        return 0
    if args.copies:
        nodes_of = {(a, b): n for a, b, n in bm.PAIRS}
        print(COPIES_HEADER, flush=True)
        for pair in args.copies:
            a_name, b_name = pair.split(":")
            rows = copies_rows(a_name, b_name, nodes_of.get((a_name, b_name)), args.save, args.load, not args.no_relax)
            print(rows, flush=True)
        return 0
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
