"""Command line for headless use; works without Blender for the pure commands.

    python -m simplex_addon.cli convert IN OUT [--placement centroid] [--repair]
    python -m simplex_addon.cli triangulate IN OUT [--method dual|fan] [--centers ...]
    python -m simplex_addon.cli info IN
    python -m simplex_addon.cli fit OUT --scans CONF|--points F..|--target MESH [--resolution 5] [--blend B]
    python -m simplex_addon.cli morph START TARGET OUT [--steps 200] [--hold volume|area|target|none] [--blend B]
    python -m simplex_addon.cli turntable IN OUT_DIR [--frames 36] [--mp4] [--contact-sheet PNG]

``convert`` reads any triangle mesh trimesh reads and writes its simplex dual
as n-gons (``.obj`` or ``.ply``; ends are left out as holes). ``triangulate``
reads such a polygon file back (holes become ends) and writes triangles.
Errors print one clear line and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import sys
import tempfile
import time
import traceback
from dataclasses import replace
from pathlib import Path

import numpy as np

from .core import (
    CENTER_METHODS,
    PLACEMENTS,
    MeshInputError,
    ParameterError,
    SimplexError,
    TopologyError,
    from_polygons,
    from_triangles,
    morph,
    plan_morph,
    to_polygon_edges,
    to_polygons,
    to_triangles,
    to_triangulation,
)
from .core import SimplexError as _E
from .core.fit_evolution import lift_fit_states
from .core.fitting import (
    FoldRelaxer,
    MeshTarget,
    PointCloudTarget,
    adaptive_stages,
    check_fit_points,
    default_stages,
    fit,
    load_points,
    load_range_scans,
    load_target_mesh,
    smooth_stages,
)
from .core.io import atomic_path, load_triangle_mesh, read_polygons, up_axis, write_polygons
from .core.morph_legs import (  # the legs' morph, shared with Morph to Target
    check_bake,
    check_text,
    event_text,
    morph_events,
    morph_legs,
)
from .core.repair import repair_triangles

__all__ = ["main", "build_parser"]


def _log(args, msg: str) -> None:
    if not getattr(args, "quiet", False):
        for staged, final in getattr(args, "staged_names", {}).items():  # the user's names, not the staging
            msg = msg.replace(staged, final)
        print(msg, file=sys.stderr, flush=True)


def cmd_convert(args) -> dict:

    t0 = time.perf_counter()
    vertices, triangles = load_triangle_mesh(args.input)
    _log(args, f"read {args.input}: {len(vertices)} vertices, {len(triangles)} triangles")
    repair_report = None
    if args.repair or args.weld_distance is not None:
        vertices, triangles, repair_report = repair_triangles(
            vertices, triangles, weld_distance=args.weld_distance, fix_winding=True, remove_degenerate=True
        )
        _log(args, repair_report.summary())
    # a repair that split vertices leaves coincident boundary vertices on purpose (separate sheets)
    seams = repair_report is not None and repair_report.split
    mesh, info = from_triangles(vertices, triangles, placement=args.placement, return_info=True, allow_seams=seams)
    if info.n_unreferenced:
        loose = np.setdiff1d(np.arange(len(vertices)), np.asarray(triangles).ravel())
        _log(
            args,
            f"warning: {info.n_unreferenced} vertices are used by no face and were left out "
            f"(first: vertex {int(loose[0]) if len(loose) else '?'}; loose points or edges)",
        )
    points, off, fv, _ = to_polygons(mesh)
    write_polygons(args.output, points, off, fv)
    c = mesh.counts
    result = {
        "input": str(args.input),
        "output": str(args.output),
        "nodes": c.n_nodes,
        "faces": c.n_faces,
        "ends": c.n_ends,
        "components": c.n_components,
        "genus": c.genus,
        "unreferenced_vertices": info.n_unreferenced,
        "seconds": round(time.perf_counter() - t0, 3),
    }
    if repair_report is not None:
        result["repair"] = str(repair_report)
    _log(
        args,
        f"wrote {args.output}: {c.n_nodes} nodes, {c.n_faces} faces ({c.n_ends} ends), "
        f"{c.n_components} component(s), genus {c.genus}",
    )
    return result


TRIANGLE_FORMATS = (".obj", ".ply", ".off", ".stl", ".glb", ".gltf", ".3mf", ".dae")


def cmd_triangulate(args) -> dict:

    points, off, fv = read_polygons(args.input)
    mesh = from_polygons(points, off, fv)
    if args.method == "dual":
        verts, tris = to_triangulation(mesh, centers=args.centers or "inverse")
    else:
        verts, tris = to_triangles(mesh, centers=args.centers or "sphere")
    suffix = args.output.suffix.lower()
    if suffix in (".obj", ".ply"):  # float64 positions: the round trip is exact
        write_polygons(args.output, verts, np.arange(0, 3 * len(tris) + 1, 3), np.asarray(tris).ravel())
    else:
        _export_trimesh(args.output, verts, tris)
    _log(args, f"wrote {args.output}: {len(verts)} vertices, {len(tris)} triangles")
    return {"input": str(args.input), "output": str(args.output), "vertices": len(verts), "triangles": len(tris)}


def _export_trimesh(path, verts, tris) -> None:
    """Other formats through trimesh, refused where its float32 storage cannot hold the positions."""
    import trimesh

    suffix = path.suffix.lower()
    if suffix in (".stl", ".glb", ".gltf", ".3mf"):
        big = np.abs(verts).max(initial=0.0)
        if not big < np.finfo(np.float32).max:
            raise MeshInputError(
                f"cannot write {path.name}: {suffix} stores float32 positions and the largest "
                f"coordinate is {big:.3g}; use .ply or .obj (float64)"
            )
    with atomic_path(path) as tmp:
        trimesh.Trimesh(verts, tris, process=False).export(str(tmp), file_type=suffix[1:])


def cmd_info(args) -> dict:

    kind = "simplex"
    mesh = None
    if args.input.suffix.lower() in (".obj", ".ply"):
        pts, off, fv = read_polygons(args.input)  # malformed files are refused here, with the place
        try:
            mesh = from_polygons(pts, off, fv)
        except SimplexError:
            mesh = None
    if mesh is None:
        v, t = load_triangle_mesh(args.input)
        mesh = from_triangles(v, t)
        kind = "triangles (dual shown)"
    c = mesh.counts
    out = {"input": str(args.input), "kind": kind, **c.__dict__}
    if not args.json:
        print(
            f"{args.input}: {kind}: {c.n_nodes} nodes, {c.n_faces} faces ({c.n_ends} ends), "
            f"{c.n_components} component(s), genus {c.genus}"
        )
    return out


def cmd_turntable(args) -> dict:
    """Render a turntable of a .blend or a mesh file (needs the bpy module)."""

    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="simplex-blender-"))
    try:
        import bpy  # noqa: F401
    except ImportError as exc:
        raise _E(f"turntable needs Blender's Python module (pip install bpy==5.0.1): {exc}") from exc
    from .operators import render

    w, h = _resolution(args.resolution)
    res = render.turntable_job(
        args.input,
        args.output,
        n_frames=args.frames,
        resolution=(w, h),
        engine=args.engine,
        samples=args.samples,
        png=not args.no_png,
        mp4=args.mp4,
        sheet=args.contact_sheet,
        object_names=args.object,
        elevation=args.elevation,
        up=args.up,
        color=args.color,
        frame=args.frame,
        progress=(None if args.quiet else lambda i, n: _log(args, f"frame {i}/{n}")),
    )
    _log(
        args,
        f"rendered {len(res['frames'])} frames to {args.output}" + (f", video {res['video']}" if res["video"] else ""),
    )
    return {
        k: ([str(x) for x in v] if isinstance(v, list) else str(v) if isinstance(v, Path) else v)
        for k, v in res.items()
    }


def _fit_stages(resolution: int, steps=None, schedule: str = "smooth"):
    """The bunny stages (``accurate``, ``smooth`` or ``adaptive``), cut or extended to end at ``resolution``.

    The last stage ends with its folded nodes relaxed out (``FitStage.relax_folds``).
    """

    if not 1 <= resolution <= 7:
        raise ParameterError(f"resolution must be an icosphere subdivision in 1..7; got {resolution}")
    base = {"accurate": default_stages, "adaptive": adaptive_stages}.get(schedule, smooth_stages)()
    if schedule == "adaptive" and resolution != 5:  # the refinement starts from 20,480 nodes; elsewhere uniform
        base = [st for st in base if st.adapt_nodes == 0]
    stages = [st for st in base if st.subdivisions <= resolution]
    if not stages:
        stages = [replace(base[0], subdivisions=resolution)]
    while stages[-1].subdivisions < resolution:  # finer than the defaults: shorter range, less pull
        last = stages[-1]
        stages.append(
            replace(
                last,
                subdivisions=last.subdivisions + 1,
                steps=max(last.steps // 2, 50),
                range_edges=max(last.range_edges * 0.75, 2.0),
                attraction=last.attraction * 0.5,
            )
        )
    if steps is not None:
        if steps < 1:
            raise ParameterError(f"steps must be at least 1; got {steps}")
        stages = [replace(st, steps=int(steps)) for st in stages]
    # the fit ends without folded nodes, whatever the schedule (FitStage.relax_folds)
    stages[-1] = replace(stages[-1], relax_folds=True)
    return stages


def cmd_fit(args) -> dict:
    """Fit a sphere (or a given mesh) to range scans, point clouds or a target mesh."""

    sources = [x for x in (args.scans, args.points, args.target) if x]
    if len(sources) != 1:
        raise SimplexError("give exactly one data source: --scans CONF, --points FILE [FILE ...] or --target MESH")
    if args.names and not args.scans:
        raise SimplexError("--names picks scans of a --scans .conf file; no --scans given")
    if args.scans:
        missing = []
        pts = load_range_scans(args.scans, names=args.names, missing=missing)
        if missing:
            _log(
                args,
                f"warning: {len(missing)} scans listed in {args.scans.name} are not there and were left out: "
                f"{', '.join(missing)}",
            )
        data = PointCloudTarget(check_fit_points(pts, f"the scans of {args.scans.name}"))
        what = f"{len(pts)} scan points from {args.scans}" + (
            f" ({len(missing)} listed scans missing)" if missing else ""
        )
    elif args.points:
        pts = np.concatenate([load_points(p) for p in args.points])
        data = PointCloudTarget(check_fit_points(pts, f"--points ({', '.join(p.name for p in args.points)})"))
        what = f"{len(pts)} points from {len(args.points)} file(s)"
    else:
        tv, tt = load_target_mesh(args.target)
        check_fit_points(tv[np.unique(tt)], f"--target {args.target.name}")
        data = MeshTarget(tv, tt)
        what = f"the surface of {args.target} ({len(tt)} triangles)"
    _log(args, f"fit to {what}")
    start = None
    if args.init_mesh:
        start = _read_simplex_or_dual(args.init_mesh)
        stages = _fit_stages(args.resolution, args.steps, args.schedule)[-1:]  # a given mesh keeps its resolution
    else:
        stages = _fit_stages(args.resolution, args.steps, args.schedule)
    # the refinement's node budget from the data (FitStage.adapt_points_per_node)
    if getattr(args, "points_per_node", 0):
        if args.points_per_node < 0:
            raise ParameterError(f"--points-per-node must be >= 0; got {args.points_per_node:g}")
        stages = [replace(st, adapt_points_per_node=args.points_per_node) if st.adapt_nodes else st for st in stages]

    def progress(stage, step, n_steps, info):
        if step % 50 == 0 or step == n_steps:
            _log(args, f"stage {stage + 1}/{len(stages)}: step {step}/{n_steps}, residual {info.residual:.3g}")

    record = args.bake_every if args.blend else 0
    res = fit(data, stages, initial=args.initial, callback=progress, mesh=start, record_every=record)
    mesh = res.mesh
    capped = [s for s in res.stages if s["node_budget"] < s["nodes_asked"]]
    if capped:  # FitStage.adapt_points_per_node: a small cloud is not refined past what it supports
        _log(
            args,
            f"warning: the data ({len(data.points):,} points) support about {capped[-1]['node_budget']:,} nodes; "
            f"the refinement stopped at {mesh.n_nodes:,} nodes, not the schedule's {capped[-1]['nodes_asked']:,}",
        )
    points, off, fv, _ = to_polygons(mesh)
    write_polygons(args.output, points, off, fv)
    out = {"output": str(args.output), "nodes": mesh.n_nodes, "seconds": round(res.seconds, 2), "stages": res.stages}
    if args.scans:
        out["missing_scans"] = missing
    _log(
        args,
        f"wrote {args.output}: {mesh.n_nodes} nodes, fit in {res.seconds:.1f} s, "
        f"mean node-to-data distance {res.stages[-1]['mean_distance']:.4g}",
    )
    if args.blend:
        out["blend"] = str(_bake_fit_blend(args, res, stages, start is not None))
    return out


def _read_simplex_or_dual(path):
    """A simplex mesh file (n-gons, holes as ends), or else the dual of a triangle mesh file."""

    try:
        p, off, fv = read_polygons(path)
        return from_polygons(p, off, fv)
    except (SimplexError, ValueError, KeyError, StopIteration):
        v, t = load_triangle_mesh(path)
        return from_triangles(v, t)


def _ends_where(mesh, limit: int = 4) -> str:
    """Where a simplex mesh's ends are: how many, each one's nodes and centre (the file's coordinates)."""
    ends = np.flatnonzero(np.asarray(mesh.face_is_end, dtype=bool))
    if not len(ends):
        return ""
    off = np.asarray(mesh.face_offsets, dtype=np.int64)
    fv = np.asarray(mesh.face_vertices, dtype=np.int64)
    parts = []
    for f in ends[:limit]:
        ring = fv[off[f] : off[f + 1]]
        c = mesh.points[ring].mean(axis=0)
        parts.append(f"{len(ring)} nodes around ({c[0]:.3g}, {c[1]:.3g}, {c[2]:.3g})")
    more = f" and {len(ends) - limit} more" if len(ends) > limit else ""
    return f"the target has {len(ends)} end(s): {'; '.join(parts)}{more}"


def cmd_morph(args) -> dict:
    """Morph a simplex mesh into the shape of another: the same structure directly, any other by T(A -> B)
    and the plan's legs (one structure each; the genus changes between them)."""
    start = _read_simplex_or_dual(args.start)
    target = _read_simplex_or_dual(args.target)
    _log(args, f"morph {args.start} ({start.n_nodes} nodes) into the shape of {args.target}")
    plan = None
    t0 = time.perf_counter()

    def progress(step, state):
        if step % max(1, args.steps // 10) == 0:
            _log(args, f"step {step}/{args.steps}")

    if start.n_nodes != target.n_nodes or not np.array_equal(start.neighbors, target.neighbors):
        # another structure: T(start -> target) by fitting the start's copy onto the target (core.plan_morph)
        _log(args, f"the target has another structure ({target.n_nodes} nodes): fitting a copy of the start onto it")

        def fit_progress(stage, step, n_steps, info):
            if step == n_steps:
                _log(args, f"fit stage {stage + 1}: {n_steps} steps")

        tv, tt = to_triangles(target)
        try:
            plan = plan_morph(start, tv, tt, nodes=args.nodes, callback=fit_progress)
        except SimplexError as exc:
            where = _ends_where(target)
            if not where or "ends" not in str(exc):
                raise
            try:
                raise type(exc)(f"{exc}; {where}") from exc
            except TypeError:  # an error type that takes more than a message
                raise TopologyError(f"{exc}; {where}") from exc
        acc = plan.accuracy
        _log(
            args,
            f"T(start -> target): {len(plan.transformation)} operations, {plan.start.n_nodes} nodes; the copy "
            f"lies {100 * acc['mean_to_target']:.3f} % (p95 {100 * acc['p95_to_target']:.3f} %) from the "
            f"target and the target {100 * acc['mean_from_target']:.3f} % (p95 "
            f"{100 * acc['p95_from_target']:.3f} %) from it, of its diagonal ({plan.seconds:.1f} s)",
        )
        for w in plan.warnings:
            _log(args, f"warning: {w}")
        if args.transformation:
            with atomic_path(args.transformation) as tmp:
                Path(tmp).write_text(plan.transformation.to_json(indent=1))
        last_said = [-1]

        def leg_progress(frac):
            if int(10 * frac) > last_said[0]:
                last_said[0] = int(10 * frac)
                _log(args, f"morph {100 * frac:.0f} % ({len(plan.legs)} leg(s))")

        res = morph_legs(plan, steps=args.steps, every=args.every, hold=args.hold, on_step=leg_progress)
        for note in res.notes:
            _log(args, f"warning: {note}")
        legs = [(mesh, r.states) for mesh, r in res.legs]
    else:
        res = morph(start, target, steps=args.steps, record_every=args.every, hold=args.hold, callback=progress)
        legs = [(start, res.states)]
    for w in res.warnings:
        _log(args, f"warning: {w}")
    seconds = time.perf_counter() - t0
    mesh = legs[-1][0].copy()
    mesh.points[:] = legs[-1][1][-1]
    points, off, fv, _ = to_polygons(mesh)
    write_polygons(args.output, points, off, fv)
    _log(
        args,
        f"wrote {args.output}: {res.steps} steps in {seconds:.1f} s, shape distance {res.distance:.3g}"
        f"{'' if res.converged else ' (not landed)'}, size error {res.size_error:.1e}",
    )
    out = {
        "output": str(args.output),
        "nodes": mesh.n_nodes,
        "steps": res.steps,
        "converged": res.converged,
        "shape_distance": res.distance,
        "size_error": res.size_error,
        "states": sum(len(s) for _, s in legs),
        "seconds": round(seconds, 2),
        "warnings": list(res.warnings),
    }
    if plan is None:
        out["blend_error"] = res.blend_error
    # the frames of the .blend: state i at 1 + i * frame_step, leg after leg
    counts = [len(s) for _, s in legs]
    starts = [1 + args.frame_step * int(c) for c in np.concatenate([[0], np.cumsum(counts)[:-1]])]
    if plan is not None:
        out["held"] = res.hold
        out["blend_error"] = max(r.blend_error for _, r in res.legs)
        out["legs"] = [
            {
                "nodes": int(m.n_nodes),
                "genus": int(m.counts.genus),
                "states": len(s),
                "frames": [f, f + args.frame_step * (len(s) - 1)],
            }
            for (m, s), f in zip(legs, starts)
        ]
        out["events"] = morph_events(plan, 1, starts[1:], legs=res, frame_step=args.frame_step)
        out["frames_check"] = check_bake(legs)
        _log(args, check_text(out["frames_check"]))
        for ev in out["events"]:
            _log(args, f"topology change: {event_text(ev)}")
        out["across_structures"] = {
            "operations": len(plan.transformation),
            "genus": plan.genus,
            "handles": len(plan.handles),
            "warnings": list(plan.warnings) + list(res.notes),
            "fit_seconds": round(plan.seconds, 2),
            **plan.accuracy,
        }
        if args.transformation:
            out["transformation"] = str(args.transformation)
    if args.blend:
        events = out.get("events", [])
        out["blend"] = str(_write_legs_blend(args, legs, "the morph", events=events))
    return out


def _bake_fit_blend(args, res, stages, from_given_mesh: bool):
    """Write a .blend whose shape keys replay the fit (needs bpy)."""
    # every baked state without folded nodes (FoldRelaxer on the final structure; docs/MATH.md 4.4)
    if from_given_mesh:
        relax = FoldRelaxer(res.mesh)
        states = np.stack([relax(s[2])[0] for s in res.states])
    else:
        states = lift_fit_states(
            res.states,
            [st.subdivisions for st in stages],
            res.adapt_maps,
            [st.transfer for st in stages],
            relax_on=res.mesh,
        )
    return _write_bake_blend(args, res.mesh, states, "the fit")


def _write_bake_blend(args, simplex, states, what: str):
    """Write ``args.blend``: one object with ``simplex``'s structure whose shape keys play ``states``."""
    return _write_legs_blend(args, [(simplex, states)], what)


def _write_legs_blend(args, legs, what: str, events=()):
    """Write ``args.blend``: one object a leg ``(simplex, states)``, whose shape keys play its states.

    Legs follow each other on the timeline (state ``i`` of all in turn at frame ``1 + i *
    frame_step``); with several, the objects take turns by keyed visibility (viewport and render),
    the earlier ones parented to the last, as ``Morph to Target`` leaves them.
    """

    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="simplex-blender-"))
    try:
        import bpy
    except ImportError as exc:
        raise _E(f"--blend needs Blender's Python module (pip install bpy==5.0.1): {exc}") from exc
    from .operators import bridge, render
    from .operators.bake import MORPH_LEG_OF_PROP, MORPH_LEGS_PROP, bake_shape_keys, key_leg_visibility

    legs = [(simplex, np.asarray(states)) for simplex, states in legs]
    big = max(float(np.abs(states).max(initial=0.0)) for _, states in legs)
    if not big < np.finfo(np.float32).max:  # Blender stores float32: such positions would become inf
        raise SimplexError(
            f"--blend: the states reach {big:.3g}, beyond Blender's float32 positions; "
            "scale the data down or leave --blend out"
        )
    n_states = sum(len(s) for _, s in legs)
    _log(args, f"baking {n_states} states to shape keys" + (f" ({len(legs)} legs)" if len(legs) > 1 else ""))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    objects, frame = [], 1
    starts = []
    for i, (simplex, states) in enumerate(legs):
        name = args.output.stem if i == len(legs) - 1 else f"{args.output.stem}.leg{i + 1}"
        mesh = simplex.copy()
        mesh.points[:] = states[0]
        pts, off, fv, _ = to_polygons(mesh)
        edges, corner_edges = to_polygon_edges(mesh)
        me = bridge.write_polygons(name, pts, off, fv, edges, corner_edges)
        bridge.mark_simplex(me, mesh)
        render.ensure_face_colors(me)
        ob = bpy.data.objects.new(name, me)
        scene.collection.objects.link(ob)
        bake_shape_keys(ob, states, frame_start=frame, frame_step=args.frame_step)
        objects.append(ob)
        starts.append(frame)
        frame += args.frame_step * len(states)
    main = objects[-1]
    if _data_up(args) == "Y":  # the data's up axis is Y (scans, OBJ): stand the object up in Blender's Z-up world
        main.rotation_euler = (math.pi / 2, 0.0, 0.0)
    last = 1 + args.frame_step * (n_states - 1)
    if len(objects) > 1:
        for ob in objects[:-1]:
            ob.parent = main
            ob[MORPH_LEG_OF_PROP] = main.name
        key_leg_visibility(objects, starts[1:])
        main[MORPH_LEGS_PROP] = json.dumps(
            {"objects": [o.name for o in objects], "switches": starts[1:], "frames": [1, last], "events": list(events)}
        )
    scene.frame_start = 1
    scene.frame_end = last
    scene.frame_set(scene.frame_end)
    path = args.blend.resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    bpy.context.preferences.filepaths.save_version = 0  # no .blend1 backup beside the output
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    _log(args, f"wrote {path}: frames 1-{scene.frame_end} play {what}")
    return path


def _resolution(text: str):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise ParameterError(f"resolution must look like 640x480; got {text!r}") from None
    if w < 16 or h < 16 or w > 8192 or h > 8192:
        raise ParameterError(f"resolution {w}x{h} is outside 16..8192 pixels")
    return w, h


COMMANDS = {
    "fit": cmd_fit,
    "morph": cmd_morph,
    "turntable": cmd_turntable,
    "convert": cmd_convert,
    "triangulate": cmd_triangulate,
    "info": cmd_info,
}


UP_HELP = (
    "the data's up axis in the .blend or render (auto: Z for STL, 3MF and .blend, Y for every other file: "
    "OBJ, glTF, PLY, OFF, scans; a Y-up object is stood up by +90 degrees about X)"
)


def _shape_frame(text: str):
    """``--frame``: an int, ``final`` or ``play``."""
    if text in ("final", "play"):
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a frame number, final or play; got {text!r}") from None


def _data_up(args) -> str:
    """The up axis of a command's data (:func:`core.io.up_axis` of its first input)."""

    source = next(
        (
            x
            for x in (
                getattr(args, "start", None),
                args.__dict__.get("scans"),
                args.__dict__.get("target"),
                (args.__dict__.get("points") or [None])[0],
                args.__dict__.get("init_mesh"),
            )
            if x is not None
        ),
        None,
    )
    return up_axis(source if source is not None else "data.ply", args.up)


def build_parser() -> argparse.ArgumentParser:
    prog = "simplex" if Path(sys.argv[0]).name == "simplex" else "python -m simplex_addon.cli"
    ap = _Parser(prog=prog, description=__doc__.split("\n\n")[0], formatter_class=_HelpFormatter)
    common = argparse.ArgumentParser(add_help=False)  # also accepted after the command
    for parser, default in ((ap, False), (common, argparse.SUPPRESS)):
        parser.add_argument("-q", "--quiet", action="store_true", default=default, help="no progress lines on stderr")
        parser.add_argument(
            "--json", action="store_true", default=default, help="print the result (or the error) as JSON on stdout"
        )
        parser.add_argument("--debug", action="store_true", default=default, help="show the traceback of an error")
        parser.add_argument(
            "--overwrite", action="store_true", default=default, help="allow an output to be one of the inputs"
        )
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add = sub.add_parser
    sub.add_parser = lambda *a, **k: _add(*a, parents=[common], formatter_class=_HelpFormatter, **k)

    c = sub.add_parser("convert", help="triangle mesh -> simplex mesh (n-gons)")
    c.add_argument("input", type=Path)
    c.add_argument("output", type=Path, help=".obj or .ply")
    c.add_argument("--placement", choices=PLACEMENTS, default="centroid", help="where each triangle's node goes")
    c.add_argument(
        "--repair",
        action="store_true",
        help="weld duplicates (within 1e-7 of the size), drop zero-area and duplicate triangles, split "
        "non-manifold edges and vertices into separate sheets, fix winding; every change reported",
    )
    c.add_argument(
        "--weld-distance",
        type=float,
        default=None,
        help="weld vertices closer than this (at least 1e-7 of the size; implies --repair)",
    )

    t = sub.add_parser("triangulate", help="simplex mesh (.obj/.ply n-gons) -> triangles")
    t.add_argument("input", type=Path)
    t.add_argument("output", type=Path, help="any format trimesh writes (.obj, .ply, .stl, .glb)")
    t.add_argument(
        "--method",
        choices=("dual", "fan"),
        default="dual",
        help="dual: a triangle per node (exact inverse of convert); fan: fan from each face centre",
    )
    t.add_argument(
        "--centers",
        choices=CENTER_METHODS,
        default=None,
        help="where each face's point goes (default: inverse for dual, sphere for fan)",
    )

    i = sub.add_parser("info", help="counts of a mesh file")
    i.add_argument("input", type=Path)

    fp = sub.add_parser("fit", help="fit a sphere (or a mesh) to range scans, points or a mesh; optional .blend bake")
    fp.add_argument("output", type=Path, help="fitted simplex mesh, .obj or .ply")
    fp.add_argument("--scans", type=Path, help="a Stanford .conf alignment file; its scans are read beside it")
    fp.add_argument("--names", nargs="+", default=None, help="only these scans of the .conf")
    fp.add_argument("--points", type=Path, nargs="+", help="point clouds (.ply, .pcd, ...) in one frame")
    fp.add_argument("--target", type=Path, help="a target mesh: fit to its surface")
    fp.add_argument("--init-mesh", type=Path, default=None, help="start from this mesh (simplex or triangles)")
    fp.add_argument("--initial", choices=("pca", "box", "sphere"), default="pca", help="initial shape from the data")
    fp.add_argument("--resolution", type=int, default=5, help="final icosphere subdivision (5: 20,480 nodes)")
    fp.add_argument("--steps", type=int, default=None, help="steps per stage (default: the stage defaults)")
    fp.add_argument(
        "--schedule",
        choices=("smooth", "accurate", "adaptive"),
        default="smooth",
        help="smooth: intermediate shapes stay smooth (for a bake); accurate: the closest fit on the "
        "icosphere; adaptive: refined (T5) where the fit asks, 49,800 nodes from --resolution 5",
    )
    fp.add_argument(
        "--points-per-node",
        type=float,
        default=0.0,
        help="adaptive: refine to at most (data points / P) nodes, with a warning when that binds (faster on a "
        "small cloud, slightly less close; default 0: no cap)",
    )
    fp.add_argument("--blend", type=Path, default=None, help="also write a .blend whose shape keys replay the fit")
    fp.add_argument("--bake-every", type=int, default=25, help="record a state every k steps for the bake")
    fp.add_argument("--frame-step", type=int, default=2, help="frames between baked states")
    fp.add_argument("--up", choices=("auto", "Y", "Z"), default="auto", help=UP_HELP)

    mp = sub.add_parser(
        "morph",
        help="morph a simplex mesh into another's shape (any structure of the same genus); optional .blend bake",
    )
    mp.add_argument("start", type=Path, help="simplex mesh (.obj/.ply n-gons) or a triangle mesh (its dual)")
    mp.add_argument(
        "target",
        type=Path,
        help="the shape to take on: a mesh of the same structure, or of another "
        "structure and the same genus (a copy of the start is fitted onto it)",
    )
    mp.add_argument(
        "--nodes",
        type=int,
        default=None,
        help="across structures: nodes of the fitted copy (default: the start's, raised towards the target's detail)",
    )
    mp.add_argument(
        "--transformation",
        type=Path,
        default=None,
        help="across structures: write T(start -> target) here (JSON, replayable and invertible)",
    )
    mp.add_argument("output", type=Path, help="the final shape, .obj or .ply")
    mp.add_argument(
        "--steps", type=int, default=200, help="steps from the start's shape to the target's (the last lands on it)"
    )
    mp.add_argument(
        "--every", type=int, default=10, help="record a state at least every k steps (denser where blends need it)"
    )
    mp.add_argument(
        "--hold",
        choices=("volume", "area", "target", "none"),
        default="volume",
        help="held at every step: the start's volume or area, the target's size, or nothing",
    )
    mp.add_argument("--blend", type=Path, default=None, help="also write a .blend whose shape keys replay the morph")
    mp.add_argument("--frame-step", type=int, default=2, help="frames between baked states")
    mp.add_argument("--up", choices=("auto", "Y", "Z"), default="auto", help=UP_HELP)

    r = sub.add_parser("turntable", help="render a turntable (PNG frames, MP4, contact sheet); needs bpy")
    r.add_argument("input", type=Path, help=".blend, or a mesh file (simplex .obj/.ply n-gons, or any trimesh format)")
    r.add_argument("output", type=Path, help="folder for frame_####.png and turntable_*.mp4")
    r.add_argument("--frames", type=int, default=36, help="frames of one full turn")
    r.add_argument("--resolution", default="640x480", help="width x height in pixels")
    r.add_argument(
        "--engine",
        choices=("WORKBENCH", "CYCLES", "EEVEE"),
        default="WORKBENCH",
        help="Workbench (fast), Cycles on the CPU, or EEVEE (slow without a GPU)",
    )
    r.add_argument("--samples", type=int, default=16, help="Cycles samples")
    r.add_argument("--mp4", action="store_true", help="also write an H.264 MP4")
    r.add_argument("--no-png", action="store_true", help="no PNG frames (with --mp4)")
    r.add_argument("--contact-sheet", type=Path, default=None, help="tile the frames into this PNG")
    r.add_argument(
        "--object", action="append", default=None, help="object(s) to frame in a .blend (default: all meshes)"
    )
    r.add_argument("--elevation", type=float, default=20.0, help="camera elevation in degrees")
    r.add_argument("--up", choices=("auto", "Y", "Z"), default="auto", help=UP_HELP)
    r.add_argument(
        "--color",
        choices=("auto", "FACES", "PLAIN"),
        default="auto",
        help="random colour per face, or plain clay (auto: faces up to 6,000 faces)",
    )
    r.add_argument(
        "--frame",
        type=_shape_frame,
        default="final",
        help="the shape shown while the camera turns: a frame number, final (the end of the "
        "file's bake or shape animation) or play (the animation plays during the turn)",
    )

    _extend_parser(sub)
    return ap


def _extend_parser(sub) -> None:
    """Hook for commands that live in other modules (fit, turntable, ...)."""
    try:
        from . import cli_extra  # noqa: F401  (optional module)
    except ImportError:
        return
    for name, (setup, run) in getattr(cli_extra, "COMMANDS", {}).items():
        setup(sub.add_parser(name, help=getattr(run, "__doc__", "") or name))
        COMMANDS[name] = run


class _StdoutToStderr:
    """Send file descriptor 1 to stderr for a while: Blender prints on the C level
    (``Info: Saved as ...``), which would corrupt ``--json`` output on stdout."""

    def __enter__(self):
        sys.stdout.flush()
        self.py_stdout, sys.stdout = sys.stdout, sys.stderr  # reports printed through Python
        try:
            self.saved = os.dup(1)
            os.dup2(2, 1)  # and printf from Blender's C code
        except OSError:  # no real descriptors (embedded use): nothing more to protect
            self.saved = None
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        sys.stdout = self.py_stdout
        if self.saved is not None:
            os.dup2(self.saved, 1)
            os.close(self.saved)
        return False


class _HelpFormatter(argparse.HelpFormatter):
    """``--help`` shows every option's default (those that have one)."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (
            action.option_strings
            and "%(default)" not in text
            and default is not None
            and default is not argparse.SUPPRESS
            and default is not False
        ):
            text += f" (default: {default})"
        return text

    def _format_action(self, action):
        if action.help is None and action.option_strings:  # give it a help line, to carry its default
            action.help = ""
        return super()._format_action(action)


#: the core's words for what the command line calls by a flag (error messages name the flag)
_FLAG_WORDS = (
    (r"(?<![-\w])record_every\b", "--every"),
    (r"\bthe repair option\b", "--repair"),
    (r"(?<![-\w])weld[ _]distance\b", "--weld-distance"),
    (r"^resolution must\b", "--resolution must"),
    (r"^steps must\b", "--steps must"),
    (r"(?<![-\w])frame[ _]step\b", "--frame-step"),
    (r"(?<![-\w])bake[ _]every\b", "--bake-every"),
)


def flag_words(message: str) -> str:
    """A core error message in the command line's words: its flags, not the code's parameter names."""

    for pattern, flag in _FLAG_WORDS:
        message = re.sub(pattern, flag, message)
    return message


class UsageError(SimplexError):
    """Bad command line (argparse's complaint, as one line)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage block: main prints it
        raise UsageError(message)


#: arguments that name files read, and files or folders written, by attribute
_INPUTS = {
    "input": "IN",
    "start": "START",
    "target": "--target",
    "scans": "--scans",
    "points": "--points",
    "init_mesh": "--init-mesh",
}
_OUTPUTS = {
    "output": "OUT",
    "blend": "--blend",
    "contact_sheet": "--contact-sheet",
    "transformation": "--transformation",
}
_SUFFIXES = {
    ("convert", "output"): (".obj", ".ply"),
    ("fit", "output"): (".obj", ".ply"),
    ("morph", "output"): (".obj", ".ply"),
    ("triangulate", "output"): None,  # filled below
    ("fit", "blend"): (".blend",),
    ("morph", "blend"): (".blend",),
    ("turntable", "contact_sheet"): (".png",),
    ("morph", "transformation"): (".json",),
}
_POSITIVE = {
    "steps": "--steps",
    "every": "--every",
    "frame_step": "--frame-step",
    "bake_every": "--bake-every",
    "frames": "--frames",
    "samples": "--samples",
    "nodes": "--nodes",
}


def _paths(value):
    if value is None:
        return []
    return list(value) if isinstance(value, (list, tuple)) else [value]


def _check_args(args) -> None:
    """Refuse bad arguments before anything is read or written, naming the flag or file."""

    for attr, flag in _POSITIVE.items():
        v = getattr(args, attr, None)
        if v is not None and v < 1:
            raise ParameterError(f"{flag} must be at least 1; got {v}")
    wd = getattr(args, "weld_distance", None)
    if wd is not None and not (np.isfinite(wd) and wd >= 0):
        raise ParameterError(f"--weld-distance must be a finite distance >= 0; got {wd}")
    inputs = []
    for attr, flag in _INPUTS.items():
        if attr == "target":
            flag = "TARGET" if args.command == "morph" else "--target"
        for path in _paths(getattr(args, attr, None)):
            if not path.exists():
                raise SimplexError(f"{flag}: file not found: {path}")
            if path.is_dir():
                raise SimplexError(f"{flag}: {path} is a directory, not a file")
            inputs.append(path.resolve())
    for attr, flag in _OUTPUTS.items():
        for path in _paths(getattr(args, attr, None)):
            allowed = _SUFFIXES.get((args.command, attr))
            if (args.command, attr) == ("triangulate", "output"):
                allowed = TRIANGLE_FORMATS
            if allowed and path.suffix.lower() not in allowed:
                raise ParameterError(f"{flag}: cannot write {path.name}: use one of {', '.join(allowed)}")
            if path.resolve() in inputs and not args.overwrite:
                raise SimplexError(f"{flag}: {path} is also an input; it is not overwritten (give --overwrite)")
            if attr == "output" and args.command == "turntable":
                if path.exists() and not path.is_dir():
                    raise SimplexError(f"{flag}: {path} is a file, not a folder")
            elif path.is_dir():
                raise SimplexError(f"{flag}: {path} is a directory")
            for parent in path.parents:
                if parent.exists():
                    if not parent.is_dir():
                        raise SimplexError(f"{flag}: cannot write {path}: {parent} is a file, not a folder")
                    if not os.access(parent, os.W_OK | os.X_OK):
                        raise SimplexError(f"{flag}: cannot write {path}: {parent} is not writable")
                    break


class _Staged:
    """Every output file of a command written in a hidden folder beside it, renamed into place at the end.

    A command that fails leaves none of its outputs (nor a half set of them:
    a turntable's frames too); the file names stay the same (a .blend's
    object is named after OUT).
    """

    def __init__(self, args):
        self.args = args
        self.moves = []

    def __enter__(self):
        for attr in _OUTPUTS:
            path = getattr(self.args, attr, None)
            if path is None:
                continue
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmpdir = Path(tempfile.mkdtemp(prefix=".simplex-tmp-", dir=path.parent))
            except OSError as exc:
                self.__exit__()
                raise SimplexError(f"{_OUTPUTS[attr]}: cannot write {path}: {exc.strerror or exc}") from None
            staged = tmpdir / path.name
            self.moves.append((staged, path, tmpdir))
            setattr(self.args, attr, staged)
            names = getattr(self.args, "staged_names", {})
            names.update({str(staged.resolve()): str(path.resolve()), str(staged): str(path)})
            self.args.staged_names = names
        return self

    def commit(self, result):
        for staged, final, _ in self.moves:
            if staged.is_dir():  # a folder of outputs (turntable frames): its files join the folder given
                final.mkdir(parents=True, exist_ok=True)
                for child in sorted(staged.iterdir()):
                    os.replace(child, final / child.name)
            elif staged.exists():
                os.replace(staged, final)
        return _replace_paths(
            result,
            {str(st): str(fi) for st, fi, _ in self.moves}
            | {str(st.resolve()): str(fi.resolve()) for st, fi, _ in self.moves},
        )

    def __exit__(self, *exc):
        for _staged, _final, tmpdir in self.moves:
            shutil.rmtree(tmpdir, ignore_errors=True)
        for attr in _OUTPUTS:  # the names the user gave, for messages
            for staged, final, _ in self.moves:
                if getattr(self.args, attr, None) == staged:
                    setattr(self.args, attr, final)
        return False


def _replace_paths(obj, mapping):
    if isinstance(obj, dict):
        return {k: _replace_paths(v, mapping) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_replace_paths(v, mapping) for v in obj]
    if isinstance(obj, str):
        for a, b in mapping.items():
            obj = obj.replace(a, b)
    return obj


def _error(message: str, as_json: bool) -> int:
    message = " ".join(str(message).split())  # one line, whatever the message held
    if as_json:
        print(json.dumps({"error": message}))
    print(f"error: {message}", file=sys.stderr)
    return 2


def _run(args):
    _check_args(args)
    with _Staged(args) as staged:
        if args.json:
            with _StdoutToStderr():
                result = COMMANDS[args.command](args)
        else:
            result = COMMANDS[args.command](args)
        return staged.commit(result)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    as_json = "--json" in argv
    debug = "--debug" in argv
    ap = build_parser()
    try:
        args = ap.parse_args(argv)
    except UsageError as exc:
        return _error(f"{exc} (see --help)", as_json)
    try:
        result = _run(args)
    except SimplexError as exc:
        if debug:
            traceback.print_exc()
        return _error(flag_words(str(exc)), as_json)
    except OSError as exc:
        if debug:
            traceback.print_exc()
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        return _error(f"{where}{exc.strerror or exc}", as_json)
    except MemoryError:
        if debug:
            traceback.print_exc()
        return _error("out of memory (the input or a size parameter is too large)", as_json)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, or a library's failure on odd input: one line, the traceback behind --debug
        if debug:
            traceback.print_exc()
        return _error(
            f"{args.command} failed: {type(exc).__name__}: {exc} (run with --debug for the traceback)", as_json
        )
    if args.json:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
