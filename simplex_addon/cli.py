"""Command line for headless use; works without Blender for the pure commands.

    python -m simplex_addon.cli convert IN OUT [--placement centroid] [--repair]
    python -m simplex_addon.cli triangulate IN OUT [--method dual|fan] [--centers ...]
    python -m simplex_addon.cli info IN
    python -m simplex_addon.cli turntable IN OUT_DIR [--frames 36] [--mp4] [--contact-sheet PNG]

``convert`` reads any triangle mesh trimesh reads and writes its simplex dual
as n-gons (``.obj`` or ``.ply``; ends are left out as holes). ``triangulate``
reads such a polygon file back (holes become ends) and writes triangles.
Errors print one clear line and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .core import CENTER_METHODS, PLACEMENTS, SimplexError

__all__ = ["main", "build_parser"]


def _log(args, msg: str) -> None:
    if not getattr(args, "quiet", False):
        print(msg, file=sys.stderr, flush=True)


def cmd_convert(args) -> dict:
    from .core import from_triangles, to_polygons
    from .core.io import load_triangle_mesh, write_polygons

    t0 = time.perf_counter()
    vertices, triangles = load_triangle_mesh(args.input)
    _log(args, f"read {args.input}: {len(vertices)} vertices, {len(triangles)} triangles")
    repair_report = None
    if args.repair or args.weld_distance is not None:
        from .core.repair import repair_triangles

        vertices, triangles, repair_report = repair_triangles(
            vertices, triangles, weld_distance=args.weld_distance, fix_winding=True, remove_degenerate=True
        )
        _log(args, f"repair: {repair_report}")
    mesh, info = from_triangles(vertices, triangles, placement=args.placement, return_info=True)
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


def cmd_triangulate(args) -> dict:
    from .core import from_polygons, to_triangles, to_triangulation
    from .core.io import read_polygons
    import trimesh

    points, off, fv = read_polygons(args.input)
    mesh = from_polygons(points, off, fv)
    if args.method == "dual":
        verts, tris = to_triangulation(mesh, centers=args.centers or "inverse")
    else:
        verts, tris = to_triangles(mesh, centers=args.centers or "sphere")
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    trimesh.Trimesh(verts, tris, process=False).export(args.output)
    _log(args, f"wrote {args.output}: {len(verts)} vertices, {len(tris)} triangles")
    return {"input": str(args.input), "output": str(args.output), "vertices": len(verts), "triangles": len(tris)}


def cmd_info(args) -> dict:
    from .core import from_triangles
    from .core.io import load_triangle_mesh, read_polygons
    from .core import from_polygons

    try:
        pts, off, fv = read_polygons(args.input)
        mesh = from_polygons(pts, off, fv)
        kind = "simplex"
    except (SimplexError, ValueError, KeyError, StopIteration):
        v, t = load_triangle_mesh(args.input)
        mesh = from_triangles(v, t)
        kind = "triangles (dual shown)"
    c = mesh.counts
    out = {"input": str(args.input), "kind": kind, **c.__dict__}
    return out


def cmd_turntable(args) -> dict:
    """Render a turntable of a .blend or a mesh file (needs the bpy module)."""
    import os
    import tempfile

    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="simplex-blender-"))
    try:
        import bpy  # noqa: F401
    except ImportError as exc:
        from .core import SimplexError as _E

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
        progress=(None if args.quiet else lambda i, n: _log(args, f"frame {i}/{n}")),
    )
    _log(args, f"rendered {len(res['frames'])} frames to {args.output}" + (f", video {res['video']}" if res["video"] else ""))
    return {k: (str(v) if v is not None and not isinstance(v, list) else [str(x) for x in v] if isinstance(v, list) else None)
            for k, v in res.items()}


def _resolution(text: str):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        from .core import ParameterError

        raise ParameterError(f"resolution must look like 640x480; got {text!r}") from None
    if w < 16 or h < 16 or w > 8192 or h > 8192:
        from .core import ParameterError

        raise ParameterError(f"resolution {w}x{h} is outside 16..8192 pixels")
    return w, h


COMMANDS = {
    "turntable": cmd_turntable,
    "convert": cmd_convert,
    "triangulate": cmd_triangulate,
    "info": cmd_info,
}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m simplex_addon.cli", description=__doc__.split("\n\n")[0])
    ap.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")
    ap.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    sub = ap.add_subparsers(dest="command", required=True)

    c = sub.add_parser("convert", help="triangle mesh -> simplex mesh (n-gons)")
    c.add_argument("input", type=Path)
    c.add_argument("output", type=Path, help=".obj or .ply")
    c.add_argument("--placement", choices=PLACEMENTS, default="centroid", help="where each triangle's node goes")
    c.add_argument("--repair", action="store_true", help="weld duplicates, fix winding, drop zero-area triangles")
    c.add_argument("--weld-distance", type=float, default=None, help="weld vertices closer than this (implies --repair)")

    t = sub.add_parser("triangulate", help="simplex mesh (.obj/.ply n-gons) -> triangles")
    t.add_argument("input", type=Path)
    t.add_argument("output", type=Path, help="any format trimesh writes (.obj, .ply, .stl, .glb)")
    t.add_argument("--method", choices=("dual", "fan"), default="dual",
                   help="dual: a triangle per node (exact inverse of convert); fan: fan from each face centre")
    t.add_argument("--centers", choices=CENTER_METHODS, default=None)

    i = sub.add_parser("info", help="counts of a mesh file")
    i.add_argument("input", type=Path)

    r = sub.add_parser("turntable", help="render a turntable (PNG frames, MP4, contact sheet); needs bpy")
    r.add_argument("input", type=Path, help=".blend, or a mesh file (simplex .obj/.ply n-gons, or any trimesh format)")
    r.add_argument("output", type=Path, help="folder for frame_####.png and turntable_*.mp4")
    r.add_argument("--frames", type=int, default=36)
    r.add_argument("--resolution", default="640x480")
    r.add_argument("--engine", choices=("WORKBENCH", "CYCLES"), default="WORKBENCH")
    r.add_argument("--samples", type=int, default=16, help="Cycles samples")
    r.add_argument("--mp4", action="store_true", help="also write an H.264 MP4")
    r.add_argument("--no-png", action="store_true", help="no PNG frames (with --mp4)")
    r.add_argument("--contact-sheet", type=Path, default=None, help="tile the frames into this PNG")
    r.add_argument("--object", action="append", default=None, help="object(s) to frame in a .blend (default: all meshes)")
    r.add_argument("--elevation", type=float, default=20.0, help="camera elevation in degrees")
    r.add_argument("--up", choices=("auto", "Y", "Z"), default="auto", help="up axis of a mesh file (auto: Y for .obj)")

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


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        result = COMMANDS[args.command](args)
    except SimplexError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
