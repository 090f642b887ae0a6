"""A sphere turned into a torus with T3, then relaxed.

    .venv/bin/python examples/sphere_to_torus.py --out docs/images/sphere_to_torus.png

The dual of an icosphere is a simplex sphere, pressed in at both poles (a
direct displacement, like a blood cell) so that the two polar faces face each
other across a thin wall: joined straight through a round ball, the handle's
edges would cross the whole interior and the relaxed tunnel stays hidden
inside (measured: a hole radius of 0.54 against 1.22 outside, pinched shut at
the surface). The two polar hexagons are
selected and joined with ``object.simplex_connect`` (T3: their ring edges are
deleted and the two rings linked in a zig-zag, a handle through the ball),
recorded in the object's transformation log; ``object.simplex_solve`` then
relaxes the surface under curvature continuity. The relaxed tunnel is
narrow (hole radius about a quarter of the outer radius): the still shows
its opening as a slit; the topology, not the look, is what is checked. Left: the sphere with the
two faces; right: the torus. The claim checked: genus 1, one component,
every node with three neighbours (``validate``).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402
import numpy as np  # noqa: E402


def opposite_faces(mesh, size=6):
    """The faces of ``size`` nodes nearest the z axis on the top and on the bottom."""
    from simplex_addon.core.geometry import face_centroids

    c = face_centroids(mesh.points, mesh.face_offsets, mesh.face_vertices)
    cand = np.flatnonzero(mesh.face_sizes == size)
    r = np.linalg.norm(c[cand, :2], axis=1)
    top = cand[c[cand, 2] > 0]
    bottom = cand[c[cand, 2] < 0]
    return int(top[np.argmin(r[c[cand, 2] > 0])]), int(bottom[np.argmin(r[c[cand, 2] < 0])])


def press_poles(mesh, depth=0.8, width=0.45):
    """The mesh with both poles pushed towards the centre (z scaled down near the axis)."""
    from simplex_addon import core

    p = mesh.points.copy()
    p[:, 2] *= 1.0 - depth * np.exp(-(p[:, 0] ** 2 + p[:, 1] ** 2) / width**2)
    return core.SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)


def main(out=None, width=960, height=480, steps=1000, subdivisions=2, render=True):
    import bpy
    import trimesh

    import simplex_addon
    from simplex_addon import core
    from simplex_addon.operators import bridge
    from simplex_addon.operators import render as rnd
    from simplex_addon.operators.ops import topology as topology_ops

    if not hasattr(bpy.types, "OBJECT_OT_simplex_solve"):
        simplex_addon.register()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    sphere = press_poles(core.from_triangles(ico.vertices, ico.faces))
    before = _common.add_simplex_object("sphere", sphere, location=(-1.4, 0, 0))
    obj = _common.add_simplex_object("torus", sphere, location=(1.4, 0, 0))
    f1, f2 = opposite_faces(sphere)
    for o in (before, obj):  # show the two faces on the sphere: dark
        _mark_faces(o.data, [f1, f2])
    sel = np.zeros(len(obj.data.polygons), dtype=bool)
    sel[[f1, f2]] = True
    obj.data.polygons.foreach_set("select", sel)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.simplex_connect()
    obj.simplex_solver.steps = int(steps)
    bpy.ops.object.simplex_solve()
    torus = bridge.read_simplex_mesh(obj).validate()
    c = torus.counts
    result = {
        "genus": int(c.genus),
        "components": int(c.n_components),
        "nodes": int(c.n_nodes),
        "log": topology_ops.log_groups(obj),
    }
    print(result)
    if render:
        rnd.ensure_face_colors(obj.data)
        for o in (before, obj):
            o.rotation_euler = (math.radians(62), 0.0, 0.0)  # look down the hole
        result["image"] = _common.render_objects([before, obj], out, width, height, elevation=30, lens=60)
    return result


def _mark_faces(mesh, faces):
    """Darken the corner colours of some polygons (after ensure_face_colors)."""
    from simplex_addon.operators import render as rnd

    attr = mesh.color_attributes[rnd.FACE_COLOR_ATTRIBUTE]
    rgba = np.empty(4 * len(mesh.loops), dtype=np.float32)
    attr.data.foreach_get("color", rgba)
    rgba = rgba.reshape(-1, 4)
    starts = np.empty(len(mesh.polygons), dtype=np.int32)
    sizes = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", starts)
    mesh.polygons.foreach_get("loop_total", sizes)
    for f in faces:
        rgba[starts[f] : starts[f] + sizes[f], :3] = 0.12
    attr.data.foreach_set("color", rgba.ravel())


if __name__ == "__main__":
    a = _common.parse_args("sphere_to_torus.png")
    main(a.out, a.width, a.height)
