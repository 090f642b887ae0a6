"""One tick of the interactive solve (object.simplex_solve's modal TIMER), split into its parts.

    .venv/bin/python benchmarks/bench_modal.py [--ticks 30] [--repeat 3]

A tick is :func:`solve_ops.advance` with one solver step: the drag check, one
``Solver.step``, ``Solver.copy_points_to`` into the session's float32 buffer,
one ``foreach_set`` on the ``position`` attribute, then ``mesh.update()``. Meshes (simplex meshes made by
``object.simplex_convert`` in this process):

- the dual of ``trimesh.creation.icosphere(subdivisions=6)``: 81,920 nodes;
- the dual of ``trimesh.creation.uv_sphere(count=[224, 112])``: 99,456 nodes
  (long thin triangles near the poles, 224-sided faces at the poles);
- the dual of ``icosphere(subdivisions=5)`` (20,480 nodes) for scale.

Columns: the median over ``--ticks`` ticks of each part (the step, the float32
copy + foreach_set, mesh.update) timed separately in the same ticks, the whole
tick timed around ``advance``, and ticks per second = 1 / tick; then the
depsgraph evaluation that follows in the UI (``view_layer.update()``: the
evaluated mesh, normals) and ticks per second including it. The target
(issue 3) is 30 ticks/s at ~100k nodes. The viewport redraw after the update
(GPU upload) cannot be measured headless and is not included.

The last rows are fit ticks (``object.simplex_fit``): the step includes the
data force (closest points on a target mesh, re-queried for nodes that moved),
once with the target beyond every node's data range (the force is 0; lookups
are skipped) and once with every node in range.

A second table times the one-off costs at operator start: building the
session (read, SolverParams, Solver) and reading a vertex group through
``vertex.groups`` (the only Python path to weights, see
``bridge.read_vertex_group_weights``).
"""

from __future__ import annotations

import argparse
import os
import statistics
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
from simplex_addon.operators import bridge  # noqa: E402
from simplex_addon.operators.ops import solve as solve_ops  # noqa: E402


def simplex_object(name, vertices, faces):
    mesh = bridge.write_triangles(name, vertices, faces)
    src = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(src)
    bpy.context.view_layer.objects.active = src
    src.select_set(True)
    bpy.ops.object.simplex_convert()
    obj = bpy.context.active_object
    rng = np.random.default_rng(0)
    p = bridge.read_mesh_arrays(obj).points
    edge = np.linalg.norm(p[bridge.read_simplex_mesh(obj).neighbors[:, 0]] - p, axis=1).mean()
    bridge.write_positions(obj, p + 0.2 * edge * rng.standard_normal(p.shape))  # something to solve
    return obj


def med_ms(xs):
    return 1e3 * statistics.median(xs)


def time_ticks(obj, ticks, fit=False):
    session = solve_ops.build_session(bpy.context, obj, fit=fit)
    mesh = obj.data
    step, write, update, dg, whole = [], [], [], [], []
    for _ in range(ticks):
        # the parts, one after the other (the same work as advance(session, 1))
        t0 = time.perf_counter()
        session.solver.step(1)
        t1 = time.perf_counter()
        bridge.write_positions(obj, session.solver.copy_points_to(session.positions32), update=False)
        t2 = time.perf_counter()
        mesh.update()
        t3 = time.perf_counter()
        bpy.context.view_layer.update()  # what the UI does next: evaluate the object
        t4 = time.perf_counter()
        step.append(t1 - t0)
        write.append(t2 - t1)
        update.append(t3 - t2)
        dg.append(t4 - t3)
    for _ in range(ticks):
        t0 = time.perf_counter()
        solve_ops.advance(session, 1)
        whole.append(time.perf_counter() - t0)
        bpy.context.view_layer.update()
    return med_ms(step), med_ms(write), med_ms(update), med_ms(dg), med_ms(whole)


def time_start(obj, repeat):
    n = len(obj.data.vertices)
    bridge.write_vertex_group(obj, "bench", (np.arange(n) % 4 == 0).astype(float))
    ts, tg = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        solve_ops.build_session(bpy.context, obj)
        ts.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        bridge.read_vertex_group_weights(obj, "bench")
        tg.append(time.perf_counter() - t0)
    return 1e3 * min(ts), 1e3 * min(tg)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    simplex_addon.register()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    inputs = []
    ico5 = trimesh.creation.icosphere(subdivisions=5)
    inputs.append(("icosphere(5) dual", "ico5", ico5.vertices, ico5.faces))
    ico6 = trimesh.creation.icosphere(subdivisions=6)
    inputs.append(("icosphere(6) dual", "ico6", ico6.vertices, ico6.faces))
    uv = trimesh.creation.uv_sphere(count=[224, 112])
    inputs.append(("uv_sphere(224, 112) dual", "uv", uv.vertices, uv.faces))
    rows, starts = [], []
    for label, name, v, f in inputs:
        obj = simplex_object(name, np.asarray(v), np.asarray(f))
        n = len(obj.data.vertices)
        step, write, update, dg, whole = time_ticks(obj, args.ticks)
        rows.append((label, n, step, write, update, whole, 1e3 / whole, dg, 1e3 / (whole + dg)))
        if name == "uv":
            # the same tick with the data force of a fit (closest points on a 5,120-triangle sphere):
            # radius 0.8, 20% inside the mesh, beyond the data range (3 edges) of every node, so
            # lookups are skipped (DataForce.requery); radius 0.99, every node in range
            t = trimesh.creation.icosphere(subdivisions=4)
            for scale, what in ((0.8, "fit, data out of range"), (0.99, "fit, data in range")):
                tname = f"target{scale}"
                target = bpy.data.objects.new(tname, bridge.write_triangles(tname, t.vertices * scale, t.faces))
                bpy.context.scene.collection.objects.link(target)
                obj.simplex_solver.fit_target = target
                step, write, update, dg, whole = time_ticks(obj, args.ticks, fit=True)
                rows.append((f"{label}, {what}", n, step, write, update, whole, 1e3 / whole, dg, 1e3 / (whole + dg)))
        starts.append((label, n, *time_start(obj, args.repeat)))
    print(
        f"bpy {bpy.app.version_string}, numpy {np.__version__}; median of {args.ticks} ticks, one solver step per tick"
    )
    print()
    print(
        "| mesh | nodes | step ms | float32 + foreach_set ms | mesh.update ms | tick ms | ticks/s "
        "| + depsgraph eval ms | ticks/s with eval |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for label, n, step, write, update, whole, tps, dg, tps_dg in rows:
        print(
            f"| {label} | {n:,} | {step:.2f} | {write:.2f} | {update:.2f} | {whole:.2f} | {tps:.1f} "
            f"| {dg:.2f} | {tps_dg:.1f} |"
        )
    print()
    print("| mesh | nodes | session start ms (read + Solver) | read one vertex group ms (v.groups) |")
    print("|---|---|---|---|")
    for label, n, ts, tg in starts:
        print(f"| {label} | {n:,} | {ts:.1f} | {tg:.1f} |")


if __name__ == "__main__":
    main()
