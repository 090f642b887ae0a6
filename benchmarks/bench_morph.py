"""Shape memory and metamorphosis on real meshes (issue 8): morph pairs, stability, constraints, open meshes.

    .venv/bin/python benchmarks/bench_morph.py [--quick]

Tables:

1. Morph pairs from ../shared/data, three kinds: a blob -> the shape (the shape smoothed
   under curvature continuity), the shape -> a cast blob (nodes pushed 80 % of the way onto
   their bounding sphere), a sphere -> a fit of the shape (same structure). Shape distance at
   the start and the end, steps, seconds, the cost of a step against a solver step measured in
   the same run, and the largest volume error over every step and over every frame between
   two baked keys.
2. Stability: the largest drift (after the best similarity, in mean edges) after 1,000 steps
   of shape memory from a 1e-6-edge perturbation of each converted mesh's own shape.
3. A conic point and a ridge under curvature continuity: residual and volume.
4. Open meshes: area after 1,000 default steps, with the ends driven by their contours and
   without.
5. Shape memory's sparse factors: SuperLU's minimum degree ordering against nested
   dissection (core.ordering), seconds and fill.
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
from simplex_addon.core.io import load_triangle_mesh  # noqa: E402


def converted(rel):
    v, f = load_triangle_mesh(DATA / rel)
    return core.from_triangles(v, f)


def mean_edge(m, p=None):
    p = m.points if p is None else p
    return float(np.linalg.norm(p[m.neighbors[:, 0]] - p, axis=1).mean())


def blob_of(m, steps=300):
    s = core.Solver(m, core.SolverParams())
    s.step(steps)
    return core.SimplexMesh(s.points, m.neighbors, m.corner_faces, m.face_is_end)


def cast_of(m, factor=0.8):
    p = m.points
    c = p.mean(0)
    d = p - c
    r = np.linalg.norm(d, axis=1)
    radius = r.max()
    q = c + d * ((1.0 - factor) + factor * radius / r)[:, None]
    return core.SimplexMesh(q, m.neighbors, m.corner_faces, m.face_is_end)


def sphere_and_fit(rel):
    v, f = load_triangle_mesh(DATA / rel)
    stages = [
        core.FitStage(2, steps=300, attraction=0.5, range_edges=30.0),
        core.FitStage(3, steps=300, attraction=0.3, range_edges=6.0),
        core.FitStage(4, steps=300, attraction=0.2, range_edges=3.0),
    ]
    res = core.fit(core.MeshTarget(v, f), stages)
    sphere = core.initial_mesh(res.mesh.points, 4, "sphere")
    return sphere, res.mesh


def scans_fit(rel):
    from simplex_addon.cli import _fit_stages
    from simplex_addon.core.fitting import PointCloudTarget, check_fit_points, load_range_scans

    scans = load_range_scans(DATA / rel, missing=[])
    target = PointCloudTarget(check_fit_points(scans, "the scans"))
    return core.fit(target, _fit_stages(5, None, "adaptive"), initial="pca", scale=1.1).mesh


def solver_step_seconds(m, repeat=50):
    s = core.Solver(m, core.SolverParams())
    s.step(3)
    t0 = time.perf_counter()
    s.step(repeat)
    return (time.perf_counter() - t0) / repeat


def morph_row(kind, name, a, b, steps):
    v0 = core.mesh_volume(a)
    t0 = time.perf_counter()
    res = core.morph(a, b, steps=steps, record_every=10)
    sec = time.perf_counter() - t0
    # the held volume, measured independently at every recorded state and at every blended frame
    vols = [abs(core.mesh_volume(a, s) / v0 - 1.0) for s in res.states]
    d0 = res.distances[0]
    per_step = sec / max(res.steps, 1)
    return dict(
        kind=kind,
        name=name,
        nodes=a.n_nodes,
        d0=d0,
        d1=res.distance,
        steps=res.steps,
        sec=sec,
        ratio=per_step / solver_step_seconds(a),
        step_err=res.size_error,
        frame_err=res.blend_error,
        rec_err=max(vols),
        keys=len(res.states),
    )


def table_morphs(quick: bool):
    rows = []
    steps = 200
    shapes = [
        "closed/spot_triangulated.obj",
        "closed/armadillo_1k.off",
        "closed/bob_tri.obj",
        "closed/kitten.nf20k.off",
        "closed/fertility.off",
        "closed/hand_surface.off",
    ]
    if quick:
        shapes = shapes[:2]
    for rel in shapes:
        m = converted(rel)
        name = Path(rel).stem
        rows.append(morph_row("blob -> shape", name, blob_of(m), m, steps))
        rows.append(morph_row("shape -> cast", name, m, cast_of(m), steps))
    for rel in ["closed/spot_triangulated.obj", "closed/armadillo_1k.off", "closed/hand_surface.off"][
        : 1 if quick else 3
    ]:
        sphere, fitted = sphere_and_fit(rel)
        rows.append(morph_row("sphere -> fit", Path(rel).stem, sphere, fitted, steps))
    print("\n## Morph pairs (core.morph, hold volume, 200 steps)\n")
    print(
        "| kind | mesh | nodes | distance start | distance end | steps | seconds | step / solver step "
        "| volume error, every step | every key | every frame between keys | keys |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['kind']} | {r['name']} | {r['nodes']:,} | {r['d0']:.2e} | {r['d1']:.1e} | {r['steps']} | "
            f"{r['sec']:.2f} | {r['ratio']:.1f} | {r['step_err']:.1e} | {r['rec_err']:.1e} | {r['frame_err']:.1e} | "
            f"{r['keys']} |"
        )
    return rows


def table_stability(quick: bool):
    rels = [
        "closed/spot_triangulated.obj",
        "closed/armadillo_1k.off",
        "closed/bob_tri.obj",
        "closed/kitten.nf20k.off",
        "closed/fertility.off",
        "closed/hand_surface.off",
        "closed/torus.off",
        "closed/eight.off",
        "closed/bunny.off",
        "closed/blub_triangulated.obj",
        "open/face.obj",
        "open/halftunnel.off",
        "open/lion.off",
        "open/tum_rabbit.ply",
        "open/bun_zipper.ply",
        "fit:closed/spot_triangulated.obj",
        "scans:range_scans/stanford_bunny/bun.conf",
    ]
    if quick:
        rels = rels[:2]
    print("\n## Stability of shape memory (1e-6-edge perturbation, 1,000 steps, default weights)\n")
    print(
        "Drift: the largest node distance from the rest shape after the best similarity, in mean edges. "
        "Newton: `memory_step='auto'` (the default; Newton's step every 4 steps up to 100,000 nodes); "
        "explicit: `memory_step='explicit'` (the stars' force alone). "
        "ms / step includes the factorisation, spread over the 1,000 steps.\n"
    )
    print(
        "| mesh | nodes | nodes eps < 0 | nodes d > r | force at rest / edge | drift at start | "
        "after 1,000: Newton | explicit | ms / step: Newton | explicit |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for rel in rels:
        if rel.startswith("fit:"):  # a sphere fitted to the mesh: a third of its nodes have an eps < 0
            m = sphere_and_fit(rel[4:])[1]
            rel = f"fit of {Path(rel).stem} (5,120-node sphere)"
        elif rel.startswith("scans:"):  # the range scans fitted as `fit --scans --schedule adaptive` does
            m = scans_fit(rel[6:])
            rel = "fit of the bunny scans (adaptive)"
        else:
            m = converted(rel)
        g = core.local_geometry(m.points, m.neighbors)
        e = mean_edge(m)
        start = m.points + 1e-6 * e * np.random.default_rng(0).uniform(-1, 1, m.points.shape)
        cells = []
        for mode in ("auto", "explicit"):
            s = core.Solver(m, core.SolverParams(phi_target="rest", eps_target="rest", memory_step=mode))
            f = np.abs(s.internal_force()).max() / e
            s.set_points(start)
            d0 = core.similarity_deviation(s.points, m.points) / e
            t0 = time.perf_counter()
            s.step(1000)
            ms = time.perf_counter() - t0
            cells.append((core.similarity_deviation(s.points, m.points) / e, ms))
        (dn, msn), (de, mse) = cells
        print(
            f"| {Path(rel).stem} | {m.n_nodes:,} | {int((g.eps.min(1) < 0).sum())} | {int((g.d > g.radii).sum())} "
            f"| {f:.1e} | {d0:.1e} | {dn:.1e} | {de:.1e} | {msn:.2f} | {mse:.2f} |",
            flush=True,
        )


def table_constraints(long: bool = False):
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=3)
    m = core.from_triangles(ico.vertices, ico.faces)
    m.points[:] /= np.linalg.norm(m.points, axis=1)[:, None]
    g0 = core.local_geometry(m.points, m.neighbors)
    v0 = core.mesh_volume(m)
    ridge = np.flatnonzero(np.abs(m.points[:, 2]) < 0.08)
    marks = (5000, 10000, 20000, 40000, 80000, 160000) + ((400000, 800000) if long else ())
    print("\n## A conic point and a ridge (curvature continuity, alpha 0.3 / 0.5, damping 0.2)\n")
    print(
        "residual (RMS step / edge) and volume / start after " + ", ".join(f"{k:,}" for k in marks) + " steps; "
        "spin: the mesh's angular velocity at the end (rad a step); growth: the volume's change a step "
        "over the last 10,000\n"
    )
    print("| constraint | " + " | ".join(f"{k // 1000}k" for k in marks) + " | spin | growth |")
    print("|---|" + "---:|" * (len(marks) + 2))
    for name, nodes, values in (
        ("conic point (phi* + 0.6)", [0], g0.phi[[0]] + 0.6),
        ("equatorial ridge (phi* = 0.6)", ridge, 0.6),
    ):
        s = core.Solver(m, core.SolverParams(alpha_tangent=0.3, alpha_normal=0.5, gamma=0.2))
        s.set_phi_target("user", nodes, values=values)
        cells, done = [], 0
        for k in marks:
            if k == marks[-1]:
                s.step(k - 10000 - done)
                done = k - 10000
                v_before = core.mesh_volume(m, s.points) / v0
            info = s.step(k - done)
            done = k
            cells.append(f"{info.residual:.1e} / {core.mesh_volume(m, s.points) / v0:.4f}")
        growth = (core.mesh_volume(m, s.points) / v0 - v_before) / 10000
        x0 = s.points
        s.step(1)
        q = x0 - x0.mean(0)
        basis = np.stack([np.cross(e, q).ravel() for e in np.eye(3)], axis=1)
        w = np.linalg.lstsq(basis, (s.points - x0).ravel(), rcond=None)[0]
        print(f"| {name} | " + " | ".join(cells) + f" | {np.linalg.norm(w):.0e} | {growth:.1e} |", flush=True)


def table_open():
    print("\n## Open meshes: area after 1,000 default steps\n")
    print(
        "With the ends as contours (convert's default) the solver holds the area (scaled about the "
        "centroid after every step); shape: the Procrustes distance of that result to the start "
        "(what the smoothing changed); unheld: the area with `Solver.hold_area = False`.\n"
    )
    print("| mesh | nodes | ends | no contours | ends as contours | shape | unheld | rims nailed |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=3)
    keep = ico.vertices[ico.faces].mean(axis=1)[:, 2] > 0.0
    cap = trimesh.Trimesh(ico.vertices, ico.faces[keep], process=False)
    cap.remove_unreferenced_vertices()
    meshes = [("hemisphere (icosphere 3)", core.from_triangles(cap.vertices, cap.faces))]
    for rel in [
        "open/face.obj",
        "open/halftunnel.off",
        "open/lion.off",
        "open/tum_rabbit.ply",
        "open/eight.hole.off",
        "open/bun_zipper.ply",
    ]:
        try:
            meshes.append((Path(rel).stem, converted(rel)))
        except core.SimplexError as exc:
            print(f"| {Path(rel).stem} | refused: {exc} | | | | |")
    for name, m in meshes:
        a0 = core.mesh_area(m)
        out = []
        held = m.points
        for mode in ("none", "contours", "shape", "unheld", "nailed"):
            s = core.Solver(m, core.SolverParams())
            if mode in ("contours", "unheld"):
                core.install_contours(m, s, core.end_contour_specs(m))
                s.hold_area = mode == "contours"
            elif mode == "nailed":
                for spec in core.end_contour_specs(m).values():
                    s.nail(spec["nodes"])
            if mode == "shape":
                out.append(f"{core.shape_distance(held, m.points):.1e}")
                continue
            s.step(1000)
            if mode == "contours":
                held = s.points
            out.append(f"{core.mesh_area(m, s.points) / a0 - 1.0:+.2%}")
        print(f"| {name} | {m.n_nodes:,} | {m.n_ends} | " + " | ".join(out) + " |")


def table_factor(quick: bool):
    """Shape memory's factors: SuperLU's minimum degree against nested dissection (core.ordering)."""
    import resource

    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    from simplex_addon.core.ordering import dof_order, nested_dissection, node_graph
    from simplex_addon.core.shape_memory import ShapeMemory, star_hessian

    cases = [("closed/kitten.nf20k.off", None), ("ico 5", 5), ("open/bun_zipper.ply", None), ("ico 6", 6)]
    if quick:
        cases = cases[:2]
    print("\n## Shape memory's sparse factors: minimum degree (SuperLU) against nested dissection\n")
    print(
        "Newton's matrix is the stars' Hessian (3n x 3n), the projective step's and the morph path's "
        "`I - A` (n x n). Seconds to order and factorise, and the factor's entries a row (L + U). "
        "ico k: the dual of a k-times subdivided icosphere (the structure of every fit). Minimum degree "
        "on the Hessian of ico 6 is not run (over 10 minutes expected from the Laplacian's).\n"
    )
    print("| mesh | nodes | matrix | min. degree s | entries / row | nested dissection s | entries / row | ratio |")
    print("|---|---:|---|---:|---:|---:|---:|---:|")
    opts = dict(diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    for rel, sub in cases:
        if sub is None:
            m = converted(rel)
            name = Path(rel).stem
        else:
            m = core.initial_mesh(np.random.default_rng(0).normal(size=(100, 3)), sub, "sphere")
            name = rel
        n = m.n_nodes
        h = star_hessian(m.neighbors, m.points)
        h = (h + 1e-10 * h.diagonal().mean() * sp.identity(3 * n)).tocsc()
        lap = (sp.identity(n) * (1.0 + 1e-9) - ShapeMemory(m.neighbors, m.points).averaging_operator()).tocsc()
        for label, a in (("Hessian", h), ("I - A", lap)):
            row = []
            for kind in ("mmd", "nd"):
                if kind == "mmd" and label == "Hessian" and sub == 6:
                    row.append(None)
                    continue
                t0 = time.perf_counter()
                if kind == "mmd":
                    lu = splu(a, permc_spec="MMD_AT_PLUS_A", **opts)
                else:
                    o = dof_order(nested_dissection(m.points, node_graph(a, n)), a.shape[0], n)
                    lu = splu(sp.csc_matrix(a[o][:, o]), permc_spec="NATURAL", **opts)
                row.append((time.perf_counter() - t0, (lu.L.nnz + lu.U.nnz) / a.shape[0]))
                del lu
            mmd, nd = row
            left = "not run | -" if mmd is None else f"{mmd[0]:.2f} | {mmd[1]:.0f}"
            ratio = "-" if mmd is None else f"{mmd[0] / nd[0]:.1f}x"
            print(f"| {name} | {n:,} | {label} | {left} | {nd[0]:.2f} | {nd[1]:.0f} | {ratio} |", flush=True)
    print(f"\npeak memory of this process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6:.1f} GB")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two meshes per table")
    ap.add_argument("--long", action="store_true", help="constraints: run on to 800,000 steps (about 15 minutes)")
    ap.add_argument("--only", choices=("morph", "stability", "constraints", "open", "factor"), default=None)
    args = ap.parse_args()
    if not DATA.is_dir():
        sys.exit(f"needs ../shared/data beside the repository ({DATA} is missing)")
    if args.only in (None, "morph"):
        table_morphs(args.quick)
    if args.only in (None, "stability"):
        table_stability(args.quick)
    if args.only in (None, "constraints"):
        table_constraints(args.long)
    if args.only in (None, "open"):
        table_open()
    if args.only in (None, "factor"):
        table_factor(args.quick)


if __name__ == "__main__":
    main()
