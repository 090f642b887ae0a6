"""Shared by the topology examples: a bpy session, a simplex mesh as an object, a Workbench still.

Run an example with the venv's python from the repository root, e.g.
``.venv/bin/python examples/vase.py --out docs/images/vase.png``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="simplex-example-"))


def parse_args(default_name: str, argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "images" / default_name)
    ap.add_argument("--width", type=int, default=960)
    ap.add_argument("--height", type=int, default=540)
    ap.add_argument(
        "--engine",
        choices=("WORKBENCH", "CYCLES"),
        default="WORKBENCH",
        help="Workbench (seconds) or Cycles on the CPU (the look's lights and soft ground shadow; "
        "the README's pictures)",
    )
    ap.add_argument("--samples", type=int, default=32, help="Cycles samples")
    args = ap.parse_args(argv)
    RENDER.update(engine=args.engine, samples=args.samples)
    return args


#: the engine of render_objects, set by parse_args (--engine, --samples)
RENDER = {"engine": "WORKBENCH", "samples": 32}


def add_simplex_object(name, simplex, location=(0.0, 0.0, 0.0), rotation=(0.0, 0.0, 0.0)):
    """A Blender object showing a simplex mesh (its non-end faces), face-coloured."""
    import bpy

    from simplex_addon import core
    from simplex_addon.operators import bridge, render

    pts, off, fv, _ = core.to_polygons(simplex)
    edges, corner_edges = core.to_polygon_edges(simplex)
    mesh = bridge.write_polygons(name, pts, off, fv, edges, corner_edges)
    bridge.mark_simplex(mesh, simplex)
    render.ensure_face_colors(mesh)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = location
    obj.rotation_euler = rotation
    bpy.context.view_layer.update()
    return obj


def render_objects(
    objects, out: Path, width: int, height: int, elevation=25.0, lens=55.0, margin=1.05, engine=None, color="auto"
):
    """A still of the objects in the add-on's shared look (:mod:`simplex_addon.operators.render.look`) to ``out``.

    ``engine`` None: the one ``--engine`` chose (:data:`RENDER`).
    """
    import bpy

    from simplex_addon.operators import render

    scene = bpy.context.scene
    render.setup_render(
        scene, engine or RENDER["engine"], (width, height), RENDER["samples"], color=color, objects=objects
    )
    scene.display.shading.show_backface_culling = False
    render.setup_turntable(scene, objects, n_frames=1, elevation_deg=elevation, lens=lens, margin=margin)
    scene.frame_set(1)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return render.render_still(scene, out)


def degrees(x):
    return math.degrees(float(x))
