"""Two spheres fused into one mesh (T3 across two objects), then cut in two again (T4).

    .venv/bin/python examples/cut_in_two.py --out docs/images/cut_in_two.png

Two simplex spheres side by side, one facing face selected on each;
``object.simplex_connect`` joins the objects into one mesh and fuses the two
faces (a neck; sizes equalised first if they differ), ``object.simplex_solve``
relaxes the dumbbell. The zig-zag contour of the neck (the one the fusion's
T3 would be undone along) is stored as a contour, and ``object.simplex_cut``
cuts along it (T4): the mesh falls in two closed components again, which a
last solve rounds off. Left: the fused dumbbell; right: the two pieces,
pulled apart a little to show the cut. Checked: one component of genus 0
after the fusion, two components of genus 0 after the cut.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402
import numpy as np  # noqa: E402


def _facing(mesh, side):
    from simplex_addon.core.geometry import face_centroids

    c = face_centroids(mesh.points, mesh.face_offsets, mesh.face_vertices)
    six = np.flatnonzero(mesh.face_sizes == 6)
    return int(six[np.argmax(side * c[six, 0])])


def _select(obj, faces):
    sel = np.zeros(len(obj.data.polygons), dtype=bool)
    sel[faces] = True
    obj.data.polygons.foreach_set("select", sel)


def main(out=None, width=960, height=400, steps=300, render=True):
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
    ico = trimesh.creation.icosphere(subdivisions=2)
    ball = core.from_triangles(ico.vertices, ico.faces)
    a = _common.add_simplex_object("left", ball, location=(-1.15, 0, 0))
    b = _common.add_simplex_object("right", ball, location=(1.15, 0, 0))
    _select(a, [_facing(ball, +1)])
    _select(b, [_facing(ball, -1)])
    b.select_set(True)
    a.select_set(True)
    bpy.context.view_layer.objects.active = a
    bpy.ops.object.simplex_connect()
    a.simplex_solver.steps = int(steps)
    bpy.ops.object.simplex_solve()
    fused = bridge.read_simplex_mesh(a).validate().counts
    # the neck: the zig-zag the fusion's T3 made, in vertex indices
    doc = topology_ops.load_log(a)
    t3 = [op for op in doc["groups"][-1]["transformation"]["operations"] if op["kind"] == 3][-1]
    ids = bridge.read_point_attribute(a, topology_ops.ATTR_NODE_ID)
    where = {int(i): k for k, i in enumerate(ids)}
    neck = [where[int(i)] for i in t3["undo"]["contour"]]
    # a copy of the dumbbell to show beside the cut
    dumbbell = _common.add_simplex_object("fused", bridge.read_simplex_mesh(a), location=(0, 0, 1.6))
    bpy.context.view_layer.objects.active = a
    bpy.ops.object.simplex_contour_add(name="neck", nodes=",".join(map(str, neck)))
    bpy.ops.object.simplex_cut(contour="neck")
    bpy.ops.object.simplex_solve()
    cut = bridge.read_simplex_mesh(a).validate()
    parts = cut.counts
    result = {
        "fused": {"components": int(fused.n_components), "genus": int(fused.genus)},
        "cut": {
            "components": int(parts.n_components),
            "genus": int(parts.genus),
            "genus_per_component": [int(g) for g in cut.genus_per_component()],
        },
        "log": topology_ops.log_groups(a),
    }
    print(result)
    if render:
        # pull the two pieces apart along x to show the cut
        k, lab = cut.components()
        p = cut.points.copy()
        side = np.sign(np.bincount(lab, weights=p[:, 0]) / np.bincount(lab))
        p[:, 0] += 0.25 * side[lab]
        bridge.write_positions(a, p)
        rnd.ensure_face_colors(a.data)
        result["image"] = _common.render_objects([a, dumbbell], out, width, height, elevation=12, lens=60)
    return result


if __name__ == "__main__":
    args = _common.parse_args("cut_in_two.png")
    main(args.out, args.width, args.height)
