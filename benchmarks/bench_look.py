"""The presentation look against the bare render setup: how bright a Cycles frame is (no timings).

    .venv/bin/python benchmarks/bench_look.py

Renders a simplex ball and the armadillo (1k triangles, ../shared/data) at 160x120, 16 Cycles
samples, once with ``render.setup_render`` alone (a world colour, no lights: what the turntable
had before the look) and once with :func:`look.apply_look`; prints the mean pixel of the frame
and of the object's pixels (those more than 0.08 from the corner's colour).
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="simplex-bench-"))

import bpy  # noqa: E402,F401
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from simplex_addon.core import from_triangles, to_polygons  # noqa: E402
from simplex_addon.core.io import load_triangle_mesh, write_polygons  # noqa: E402
from simplex_addon.operators import render  # noqa: E402
from simplex_addon.operators.render import look  # noqa: E402


def main():
    tmp = Path(tempfile.mkdtemp(prefix="simplex-look-"))
    m = trimesh.creation.icosphere(2)
    files = {"ball": (np.asarray(m.vertices), np.asarray(m.faces))}
    arm = REPO.parent / "shared" / "data" / "closed" / "armadillo_1k.off"
    if arm.exists():
        files["armadillo"] = load_triangle_mesh(arm)
    print(f"{'mesh':10s} {'setup':6s} {'mean pixel':>10s} {'object':>8s} {'object share':>12s}")
    for name, (v, t) in files.items():
        p, off, fv, _ = to_polygons(from_triangles(v, t))
        path = write_polygons(tmp / f"{name}.ply", p, off, fv)
        for mode in ("bare", "look"):
            obs = render.load_scene_objects(path)
            scene = bpy.context.scene
            render.setup_render(scene, "CYCLES", (160, 120), samples=16, color="FACES")
            if mode == "look":
                look.apply_look(scene, obs, "CYCLES", "auto")
            render.setup_turntable(scene, obs, n_frames=1)
            frame = render.render_frames(scene, tmp / f"{name}_{mode}")["frames"][0]
            px = render.read_png(frame)[..., :3]
            mask = np.abs(px - px[0, 0]).max(axis=2) > 0.08
            obj = f"{px[mask].mean():.3f}" if mask.any() else "-"
            print(f"{name:10s} {mode:6s} {px.mean():10.3f} {obj:>8s} {mask.mean():12.2f}")


if __name__ == "__main__":
    main()
