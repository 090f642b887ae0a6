"""Bake Fit with and without Relax Folds, in the same process: time ratio, folded nodes per key, distance.

    BLENDER_USER_RESOURCES=$(mktemp -d) .venv/bin/python benchmarks/bench_fit_bake_relax.py \
        [--subdivisions 3 4] [--steps 200] [--every 10] [--repeat 3] [--target spot|scan] [--data-range R]

Sphere Around (``object.simplex_init_sphere``, PCA ellipsoid) on spot (``closed/spot_triangulated.obj``)
or on the points of one Stanford bunny range scan (``bun000.ply`` as a mesh without faces: a point cloud),
then ``object.simplex_bake(use_fit=True)`` with the object's default fit settings, ``relax_folds`` off
and on by turns (round after round, so a slow stretch of the shared machine hits both); the least wall
and CPU time of ``--repeat`` rounds after one warm-up each. Rows per size: the two times and their
ratio, the folded nodes (``fitting.FoldTest`` on the keys as stored, float32) summed over the keys and
the keys with any, and the last key's mean distance to the data, both ways.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="simplex-bench-"))
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import simplex_addon  # noqa: E402
from simplex_addon.core import fitting  # noqa: E402
from simplex_addon.core.io import load_triangle_mesh, read_polygons  # noqa: E402
from simplex_addon.operators import bridge  # noqa: E402
from simplex_addon.operators.bake import baked_key_names  # noqa: E402

DATA = ROOT.parent / "shared" / "data"


def add_target(kind):
    """The data as a Blender object (active, selected) and as a core target."""
    if kind == "spot":
        v, t = load_triangle_mesh(DATA / "closed" / "spot_triangulated.obj")
        mesh = bridge.write_triangles("Spot", v, t)
        target = fitting.MeshTarget(v, t)
    else:
        v = read_polygons(DATA / "range_scans" / "stanford_bunny" / "bun000.ply")[0]
        mesh = bpy.data.meshes.new("Scan")
        mesh.vertices.add(len(v))
        mesh.attributes["position"].data.foreach_set("vector", v.astype(np.float32).ravel())
        target = fitting.PointCloudTarget(v)
    obj = bpy.data.objects.new(mesh.name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    return obj, target


def keys_of(obj):
    kbs = obj.data.shape_keys.key_blocks
    n = len(obj.data.vertices)
    out = []
    for name in baked_key_names(obj):
        co = np.empty(3 * n, dtype=np.float32)
        kbs[name].data.foreach_get("co", co)
        out.append(co.reshape(n, 3))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subdivisions", type=int, nargs="+", default=[3, 4])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--target", choices=["spot", "scan"], default="spot")
    ap.add_argument("--data-range", type=float, default=None, help="the fit's Data Range (default: the object's)")
    args = ap.parse_args(argv)
    simplex_addon.register()
    print(
        f"target {args.target}, {args.steps} steps, a key every {args.every}, data range "
        f"{args.data_range or 'default'}, least of {args.repeat} rounds"
    )
    print(
        f"{'nodes':>7} {'off s':>7} {'on s':>7} {'ratio':>6} {'cpu ratio':>9} "
        f"{'folds off (keys)':>17} {'folds on (keys)':>16} {'dist off':>9} {'dist on':>9}"
    )
    for sub in args.subdivisions:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        data_obj, target = add_target(args.target)
        assert bpy.ops.object.simplex_init_sphere(subdivisions=sub) == {"FINISHED"}
        obj = bpy.context.active_object
        s = obj.simplex_solver
        s.steps, s.bake_every = args.steps, args.every
        if args.data_range is not None:
            s.data_range = args.data_range
        test = fitting.FoldTest(bridge.read_simplex_mesh(obj))
        wall = {False: [], True: []}
        cpu = {False: [], True: []}
        result = {}
        for rnd in range(args.repeat + 1):
            for relax in (False, True):
                t, c = time.perf_counter(), time.process_time()
                assert bpy.ops.object.simplex_bake(use_fit=True, relax_folds=relax) == {"FINISHED"}
                dt, dc = time.perf_counter() - t, time.process_time() - c
                if rnd:
                    wall[relax].append(dt)
                    cpu[relax].append(dc)
                if relax not in result:
                    keys = keys_of(obj)
                    folds = [int(test(k).sum()) for k in keys]
                    result[relax] = (sum(folds), sum(f > 0 for f in folds), len(keys), target.closest(keys[-1])[1])
        off, on = min(wall[False]), min(wall[True])
        (fo, ko, m, do), (fn, kn, _, dn) = result[False], result[True]
        print(
            f"{len(obj.data.vertices):>7,} {off:>7.2f} {on:>7.2f} {on / off:>6.2f} "
            f"{min(cpu[True]) / min(cpu[False]):>9.2f} {f'{fo:,} ({ko}/{m})':>17} {f'{fn:,} ({kn}/{m})':>16} "
            f"{do.mean():>9.4g} {dn.mean():>9.4g}"
        )
        del data_obj


if __name__ == "__main__":
    main()
