"""Render the README's pictures in the add-on's shared look (run with the venv's python; needs bpy).

    .venv/bin/python scripts/make_pictures.py [--out docs/images] [--engine CYCLES|WORKBENCH] [--samples 32]
        [--only convert,genus,fit]

``fit`` is the adaptive fit's evolution (``bunny_fit_evolution.png``, Workbench like ``run.sh``'s strip).

Cycles (on the CPU) by default: the look's lights and the ground's soft shadow are Cycles'
(Workbench, much faster, has the studio light only).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import bpy  # noqa: E402

from simplex_addon.core import from_triangles, to_polygons, to_triangulation  # noqa: E402
from simplex_addon.core.io import load_triangle_mesh, up_axis  # noqa: E402
from simplex_addon.operators import bridge, render  # noqa: E402


def add_object(name, mesh, location=(0, 0, 0), source="data.obj"):
    ob = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(ob)
    ob.location = location
    if up_axis(source) == "Y":  # the add-on's one rule: Y-up files are stood up in Blender's Z-up world
        ob.rotation_euler = (math.pi / 2, 0, 0)
    bpy.context.view_layer.update()
    return ob


ENGINE = {"engine": "CYCLES", "samples": 32}


def picture_convert(out: Path, width=1200, height=440):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    v, t = load_triangle_mesh(REPO / "examples/data/spot_triangulated.obj")
    tri_mesh = bridge.write_triangles("spot", v, t)
    m = from_triangles(v, t)
    p, off, fv, _ = to_polygons(m)
    simplex_mesh = bridge.write_polygons("spot_simplex", p, off, fv)
    back_v, back_t = to_triangulation(m, centers="inverse")
    back_mesh = bridge.write_triangles("spot_back", back_v, back_t)
    for me in (tri_mesh, simplex_mesh, back_mesh):
        render.ensure_face_colors(me)
    objs = [
        add_object("spot", tri_mesh, (-1.25, 0, 0)),
        add_object("spot_simplex", simplex_mesh, (0, 0, 0)),
        add_object("spot_back", back_mesh, (1.25, 0, 0)),
    ]
    for ob in objs:
        ob.rotation_euler = (math.pi / 2, 0, math.radians(-35))
    sc = bpy.context.scene
    render.setup_render(sc, ENGINE["engine"], (width, height), ENGINE["samples"], color="FACES", objects=objs)
    cam, pivot = render.setup_turntable(sc, objs, n_frames=1, elevation_deg=12, lens=60, margin=0.92)
    sc.frame_set(1)
    render.render_still(sc, out / "spot_convert.png")


def picture_genus(out: Path, width=1200, height=400):
    shared = REPO.parent / "shared" / "data" / "closed"
    bpy.ops.wm.read_factory_settings(use_empty=True)
    objs = []
    x = 0.0
    for name in ("torus.off", "eight.off", "fertility.off"):
        path = shared / name
        if not path.exists():
            print(f"skip {name}: ../shared/data not here")
            continue
        v, t = load_triangle_mesh(path)
        v = (v - v.mean(axis=0)) / (v.max(axis=0) - v.min(axis=0)).max()
        m = from_triangles(v, t)
        p, off, fv, _ = to_polygons(m)
        me = bridge.write_polygons(name.split(".")[0] + "_simplex", p, off, fv)
        render.ensure_face_colors(me)
        objs.append(add_object(me.name, me, (x, 0, 0), source=name))
        x += 1.2
    if not objs:
        return
    objs[0].rotation_euler = (math.radians(60), 0, 0)
    sc = bpy.context.scene
    # dense meshes: the look's plain clay (face colours would read as camouflage)
    render.setup_render(sc, ENGINE["engine"], (width, height), ENGINE["samples"], color="auto", objects=objs)
    render.setup_turntable(sc, objs, n_frames=1, elevation_deg=35, lens=60)
    sc.frame_set(1)
    render.render_still(sc, out / "genus_duals.png")


def picture_fit_evolution(out: Path, n_tiles=6, tile=(240, 240)):
    """The adaptive fit of the bundled bunny scans, baked like the CLI's ``fit --blend``, six states in a row.

    Every baked state is counted for folded nodes (:func:`core.fitting.fold_count` on the final structure,
    where the bake plays them) and the counts are printed, so the caption can say what the strip shows.
    """
    import tempfile

    import numpy as np

    from simplex_addon import cli
    from simplex_addon.core.fit_evolution import lift_fit_states
    from simplex_addon.core.fitting import adaptive_stages, fit, fold_count, load_range_scans

    tmp = Path(tempfile.mkdtemp(prefix="simplex-fit-picture-"))
    conf = REPO / "examples" / "data" / "bunny_scans" / "bun.conf"
    blend = tmp / "bunny_fit.blend"
    argv = ["fit", str(tmp / "bunny_fit.obj"), "--scans", str(conf), "--schedule", "adaptive", "--blend", str(blend)]
    if cli.main(argv + ["--up", "Y"]) != 0:
        raise SystemExit("the fit for the evolution picture failed")
    render.evolution_sheet(blend, out / "bunny_fit_evolution.png", n_tiles=n_tiles, resolution=tile)
    # the same fit in this process, for the fold counts of what was baked
    stages = adaptive_stages()
    res = fit(load_range_scans(conf, missing=[]), stages, record_every=25)
    lifted = lift_fit_states(
        res.states, [s.subdivisions for s in stages], res.adapt_maps, [s.transfer for s in stages], relax_on=res.mesh
    )  # as fit --blend bakes them: each state's folds relaxed out on the final structure
    folds = [fold_count(res.mesh, s) for s in lifted]
    print(f"evolution: {len(lifted)} baked states, folded nodes per state {folds}")
    print(f"evolution: at most {max(folds)} folded nodes in a baked state, {folds[-1]} in the last")
    return np.asarray(folds)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "images")
    ap.add_argument("--engine", choices=("CYCLES", "WORKBENCH"), default="CYCLES")
    ap.add_argument("--samples", type=int, default=32, help="Cycles samples")
    ap.add_argument("--only", default="", help="comma-separated pictures to make: convert, genus, fit (default: all)")
    args = ap.parse_args()
    ENGINE.update(engine=args.engine, samples=args.samples)
    args.out.mkdir(parents=True, exist_ok=True)
    ap_only = [a for a in args.only.split(",") if a] if args.only else None
    for name, fn in (("convert", picture_convert), ("genus", picture_genus), ("fit", picture_fit_evolution)):
        if ap_only is None or name in ap_only:
            fn(args.out)
    print(f"pictures in {args.out}")


if __name__ == "__main__":
    main()
