"""object.simplex_convert versus Geometry Nodes' Dual Mesh node, in the same process.

    BLENDER_USER_RESOURCES=$(mktemp -d) .venv/bin/python benchmarks/bench_operator.py [--sizes 5 6 7 8] [--repeat 3]

The input is trimesh's icosphere (subdivisions 7 = 327,680 triangles) written
into a Blender mesh with foreach_set. Rows:

- ``simplex_convert``: the whole operator through ``bpy.ops`` (read with
  foreach_get, core dual, write a new mesh with our own edges and an object),
  with its defaults and with ``store_curvature=True`` (one more local-geometry
  pass for the curvature attributes), and its parts timed separately;
- ``GN dual (eval)``: a modifier whose node group holds ``GeometryNodeDualMesh``,
  re-evaluated through the depsgraph (the evaluated mesh is not a data-block);
- ``GN dual (eval + new mesh)``: the same plus ``bpy.data.meshes.new_from_object``
  so the result is a real mesh the user keeps, as the operator's is.

Best of ``--repeat`` runs after one warm-up (the operator's new object is
deleted, untimed, after each run); ratios against the GN evaluation of the
same mesh. The operator's default run and the GN evaluation take turns, round
after round (``--rounds``, default ``--repeat``), so a slow stretch of the
shared machine hits both. Below the table those rounds are summed up: the
minimum and the median of each side, the ratio of the minima (the table's), of
the medians, and the median of the per-round ratios (each round's operator
over the GN evaluation right after it: what the load shifts least), the same
for the CPU time (all the process's threads), and the load average before and
after. The target's measure is the wall time; on a shared machine read the
medians.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="simplex-bench-"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

import simplex_addon  # noqa: E402
from simplex_addon import core  # noqa: E402
from simplex_addon.operators import bridge  # noqa: E402
from simplex_addon.operators.ops import convert as mesh_ops  # noqa: E402


def best(fn, repeat, cleanup=None):
    """Best of ``repeat`` timed calls after one untimed warm-up; ``cleanup`` runs untimed after each."""
    times = []
    for i in range(repeat + 1):
        t = time.perf_counter()
        fn()
        if i:
            times.append(time.perf_counter() - t)
        if cleanup is not None:
            cleanup()
    return min(times)


def interleaved(fns, rounds):
    """Wall and CPU times of each ``(fn, cleanup)`` over ``rounds`` rounds, the fns taking turns.

    Taking turns keeps a slow stretch of a shared machine from landing on one
    side of a ratio only. Round 0 is a warm-up (not returned). The CPU time is
    the process's (every thread of it). Returns ``(wall, cpu)``, each a
    ``(len(fns), rounds)`` array in seconds.
    """
    wall = np.zeros((len(fns), rounds))
    cpu = np.zeros((len(fns), rounds))
    for i in range(rounds + 1):
        for k, (fn, cleanup) in enumerate(fns):
            c = time.process_time()
            t = time.perf_counter()
            fn()
            if i:
                wall[k, i - 1] = time.perf_counter() - t
                cpu[k, i - 1] = time.process_time() - c
            if cleanup is not None:
                cleanup()
    return wall, cpu


def load_average() -> str:
    """The 1, 5 and 15 minute load averages, or "?" where the system does not say."""
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def round_summary(wall, cpu, names=("operator", "GN dual (eval)")) -> list[str]:
    """Lines summing up the alternating rounds of two fns (rows of ``wall`` and ``cpu``)."""
    lines = [f"{len(wall[0])} alternating rounds, {names[0]} then {names[1]}:"]
    lines.append(f"  {'':16s} {'wall min':>9s} {'median':>9s} {'CPU min':>9s} {'median':>9s}   (ms)")
    for name, w, c in zip(names, wall, cpu):
        ms = [1e3 * x for x in (w.min(), np.median(w), c.min(), np.median(c))]
        lines.append(f"  {name:16s} " + " ".join(f"{x:9.1f}" for x in ms))
    (wa, wb), (ca, cb) = wall, cpu
    lines.append(
        f"  wall ratio: of minima {wa.min() / wb.min():.2f}, of medians {np.median(wa) / np.median(wb):.2f}, "
        f"median of per-round ratios {np.median(wa / wb):.2f} (rounds {wa.size}, per-round range "
        f"{(wa / wb).min():.2f}-{(wa / wb).max():.2f})"
    )
    lines.append(
        f"  CPU ratio:  of minima {ca.min() / cb.min():.2f}, of medians {np.median(ca) / np.median(cb):.2f}, "
        f"median of per-round ratios {np.median(ca / cb):.2f}"
    )
    return lines


def remove_results(prefix):
    """Delete the operator's new objects so every timed call sees the same file."""
    for o in [o for o in bpy.data.objects if o.name.startswith(prefix)]:
        bpy.data.meshes.remove(o.data)


def dual_mesh_group():
    ng = bpy.data.node_groups.new("DualMesh", "GeometryNodeTree")
    ng.interface.new_socket(name="Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket(name="Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    gin = ng.nodes.new("NodeGroupInput")
    gout = ng.nodes.new("NodeGroupOutput")
    dual = ng.nodes.new("GeometryNodeDualMesh")
    ng.links.new(gin.outputs[0], dual.inputs["Mesh"])
    ng.links.new(dual.outputs["Dual Mesh"], gout.inputs[0])
    return ng


def run(subdivisions, repeat, rounds=None):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    v, t = np.asarray(m.vertices), np.asarray(m.faces)
    scene = bpy.context.scene
    src = bpy.data.objects.new("Sphere", bridge.write_triangles("Sphere", v, t))
    scene.collection.objects.link(src)
    view_layer = bpy.context.view_layer
    rows = {}

    # Geometry Nodes' Dual Mesh on the same mesh
    gn = bpy.data.objects.new("GN", bpy.data.meshes.new_from_object(src))
    scene.collection.objects.link(gn)
    mod = gn.modifiers.new("Dual", "NODES")
    mod.node_group = dual_mesh_group()
    dg = bpy.context.evaluated_depsgraph_get()
    dg.update()

    def gn_eval():
        gn.data.update_tag()
        dg.update()
        return len(gn.evaluated_get(dg).data.vertices)

    gn_nodes = gn_eval()

    def convert():
        view_layer.objects.active = src
        bpy.ops.object.simplex_convert()

    convert()
    n_nodes = len(bpy.data.objects["Sphere_simplex"].data.vertices)
    remove_results("Sphere_simplex")
    # the headline ratio: the operator and Dual Mesh taking turns
    load_before = load_average()
    wall, cpu = interleaved([(convert, lambda: remove_results("Sphere_simplex")), (gn_eval, None)], rounds or repeat)
    op_time, gn_time = wall.min(axis=1)
    rows["simplex_convert (operator, defaults)"] = op_time

    def convert_curv():
        view_layer.objects.active = src
        bpy.ops.object.simplex_convert(store_curvature=True)

    rows["simplex_convert (store_curvature=True)"] = best(
        convert_curv, repeat, lambda: remove_results("Sphere_simplex")
    )

    # parts of the operator
    rows["  read (foreach_get)"] = best(lambda: bridge.read_triangles(src), repeat)
    pts, tris, eids = bridge.read_triangles(src)
    rows["  core.from_triangles"] = best(
        lambda: core.from_triangles(pts, tris, edge_ids=eids, return_info=True), repeat
    )
    simplex, info = core.from_triangles(pts, tris, edge_ids=eids, return_info=True)
    rows["  node attributes (local_geometry)"] = best(lambda: mesh_ops.node_attributes(simplex, info), repeat)
    out = core.to_polygons(simplex)
    rows["  polygons and edges (to_polygons, to_polygon_edges)"] = best(
        lambda: (core.to_polygons(simplex), core.to_polygon_edges(simplex)), repeat
    )
    edges = core.to_polygon_edges(simplex)

    def write():
        me = bridge.write_polygons("tmp", *out[:3], *edges)
        bpy.data.meshes.remove(me)

    def write_calc():
        me = bridge.write_polygons("tmp", *out[:3])
        bpy.data.meshes.remove(me)

    rows["  write (foreach_set, our edges)"] = best(write, repeat)
    rows["  write (foreach_set + calc_edges, for comparison)"] = best(write_calc, repeat)
    rows["  core.from_triangles, no edge ids (sort)"] = best(lambda: core.from_triangles(pts, tris), repeat)

    def gn_keep():
        gn_eval()
        me = bpy.data.meshes.new_from_object(gn.evaluated_get(dg))
        bpy.data.meshes.remove(me)

    rows["GN dual (eval)"] = gn_time
    rows["GN dual (eval + new mesh)"] = best(gn_keep, repeat)
    assert gn_nodes == n_nodes == len(t), (gn_nodes, n_nodes, len(t))
    summary = round_summary(wall, cpu)
    summary.append(f"  load average (1, 5, 15 min): {load_before} before the rounds, {load_average()} at the end")
    return len(t), rows, summary


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 6, 7, 8], help="icosphere subdivisions")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs of every row (best of them)")
    ap.add_argument(
        "--rounds",
        type=int,
        default=None,
        help="alternating rounds of the operator and Dual Mesh for the headline ratio (default: --repeat)",
    )
    args = ap.parse_args()
    simplex_addon.register()
    print(f"bpy {bpy.app.version_string}, numpy {np.__version__}, best of {args.repeat}; load average {load_average()}")
    for s in args.sizes:
        n_tri, rows, summary = run(s, args.repeat, args.rounds)
        base = rows["GN dual (eval)"]
        print(f"\nicosphere subdivisions={s}: {n_tri:,} triangles -> {n_tri:,} nodes")
        print(f"{'step':52s} {'ms':>10s} {'x GN eval':>10s}")
        for name, sec in rows.items():
            print(f"{name:52s} {1e3 * sec:10.1f} {sec / base:10.2f}")
        # the wall time is the target's measure; the medians and per-round ratios are what a
        # shared machine disturbs least, and the CPU time (all threads) is given beside them
        print("\n".join(summary))
    simplex_addon.unregister()


if __name__ == "__main__":
    main()
