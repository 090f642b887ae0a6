"""The vase of Delingette's figure 9: a tube shaped by five contours, relaxed to rest.

    .venv/bin/python examples/vase.py --out docs/images/vase.png

An open tube (two ends) is converted to a simplex mesh. Five contours are put
on it: two wavy ones, each interpolating four non-coplanar points
(``core.contour_from_control_points``), with tangent constraints of +45 and
-45 degrees (the body opens going up from the lower one and closes going up
to the upper one), and three circles (plane sections) with curvature
constraints holding the curvature the surface has there. The two end rings
are contours too (free ones: a tube's border nodes have no surface normal of
their own). Everything is stored on the Blender object through the add-on's
contour operators and relaxed with ``object.simplex_solve``, which installs
the contour forces and constraints through its contour hook.

Measured at rest (printed, returned by :func:`main`): the tangent angle at
the two wavy contours, and the simplex angle of the surface ring around
every circle against its target (and the spread of its mean curvature).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402  (sets sys.path and the Blender user folder)
import numpy as np  # noqa: E402

WAVE = 0.12  # height of the wavy contours' saddle
HEIGHT = 2.0


def profile(z):
    """Radius of the starting tube at height z: a belly low, narrower high."""
    return 0.45 + 0.25 * np.sin(np.pi * np.clip(z, 0.0, HEIGHT) / 2.4)


def tube_triangles(sections=48, rings=40):
    """An open tube along z, rims waving with the contours (staggered rows: near-equilateral triangles)."""
    th = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    rows = []
    for j in range(rings + 1):
        s = j / rings
        zb, zt = WAVE * np.cos(2 * th), HEIGHT - WAVE * np.cos(2 * th)
        z = zb + s * (zt - zb)
        a = th + (j % 2) * np.pi / sections
        rows.append(np.stack([np.cos(a), np.sin(a), z], 1))
    v = np.concatenate(rows)
    v[:, :2] *= profile(v[:, 2])[:, None]
    tris = []
    m = sections
    for j in range(rings):
        for i in range(m):
            a, b, c, d = j * m + i, j * m + (i + 1) % m, (j + 1) * m + i, (j + 1) * m + (i + 1) % m
            tris += [[a, b, c], [b, d, c]] if j % 2 == 0 else [[a, b, d], [a, d, c]]
    return v, np.asarray(tris)


def wavy_points(z0, amp):
    """Four non-coplanar points on the tube at height z0 +- amp (a saddle)."""
    th = np.arange(4) * np.pi / 2
    r = profile(z0)
    return np.stack([r * np.cos(th), r * np.sin(th), z0 + amp * np.cos(2 * th)], 1)


def build(sections=48, rings=40):
    """The tube's simplex mesh and the contours as the add-on stores them (name -> spec)."""
    from simplex_addon import core

    v, t = tube_triangles(sections, rings)
    mesh = core.from_triangles(v, t)

    def up(c):  # the tangent sign is relative to the contour's normal: orient them all along +z
        return c.nodes if core.newell_normal(mesh.points[c.nodes])[2] > 0 else c.nodes[::-1].copy()

    specs = {}
    for name, z0, amp, angle in (("lower", 0.35, WAVE, math.pi / 4), ("upper", 1.65, -WAVE, -math.pi / 4)):
        c, curve = core.contour_from_control_points(mesh, wavy_points(z0, amp), n_picks=24)
        specs[name] = {"nodes": up(c), "constraint": "tangent", "angle": angle, "end": False, "curve": curve.ravel()}
    for k, z in enumerate((0.6, 1.0, 1.4)):
        c = core.contour_from_plane(mesh, [0, 0, z], [0, 0, 1])
        specs[f"circle{k + 1}"] = {"nodes": up(c), "constraint": "curvature", "angle": 0.0, "end": False}
    for k, f in enumerate(np.flatnonzero(mesh.face_is_end)):
        ring = mesh.face_vertices[mesh.face_offsets[f] : mesh.face_offsets[f + 1]]
        specs[f"rim{k + 1}"] = {"nodes": np.asarray(ring), "constraint": "none", "angle": 0.0, "end": True}
    return mesh, specs


def measure(mesh, specs, points):
    """Tangent angles (degrees) at the tangent contours; ring angles against their targets."""
    from simplex_addon import core

    out = {}
    geo = core.local_geometry(points, mesh.neighbors)
    for name, spec in specs.items():
        if spec["constraint"] == "tangent":
            ang = np.degrees(core.tangent_angles(mesh, spec["nodes"], points))
            out[name] = {
                "target_deg": math.degrees(spec["angle"]),
                "mean_deg": float(ang.mean()),
                "max_error_deg": float(np.abs(ang - math.degrees(spec["angle"])).max()),
            }
        elif spec["constraint"] == "curvature":
            nodes, _ = core.curvature_constraint(mesh, core.Contour(spec["nodes"]))
            phi, H = geo.phi[nodes], geo.mean_curvature[nodes]
            out[name] = {
                "phi_target": spec["angle"],
                "phi_max_rel_error": float(np.abs(phi - spec["angle"]).max() / abs(spec["angle"])),
                "H_spread": float((H.max() - H.min()) / abs(H.mean())),
            }
    return out


def main(out=None, width=960, height=540, steps=1500, render=True):
    """Build, constrain, solve (``object.simplex_solve``), measure, render. Returns the measurements."""
    import bpy

    import simplex_addon
    from simplex_addon import core
    from simplex_addon.operators import bridge
    from simplex_addon.operators.ops import contours as contour_ops

    if not hasattr(bpy.types, "OBJECT_OT_simplex_solve"):
        simplex_addon.register()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    mesh, specs = build()
    obj = _common.add_simplex_object("vase", mesh)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    tangent = {k: s["angle"] for k, s in specs.items() if s["constraint"] == "tangent"}
    for s in specs.values():  # stored plain, then constrained through the operators
        s["constraint"], s["angle"] = "none", 0.0
    contour_ops.save_contours(obj, specs)
    for name in specs:
        if name.startswith("circle"):
            bpy.ops.object.simplex_contour_set_constraint(name=name, constraint="curvature", use_current=True)
        elif name in tangent:
            bpy.ops.object.simplex_contour_set_constraint(name=name, constraint="tangent", angle=tangent[name])
    # the mean curvature each curvature ring has when its constraint is set (its target)
    start = bridge.read_simplex_mesh(obj)
    start_geo = core.local_geometry(start.points, start.neighbors)
    ring_H = {}
    for name, spec in contour_ops.load_contours(obj).items():
        if spec["constraint"] == "curvature":
            nodes, _ = core.curvature_constraint(start, core.Contour(spec["nodes"]))
            ring_H[name] = float(start_geo.mean_curvature[nodes].mean())
    obj.simplex_solver.steps = int(steps)
    bpy.ops.object.simplex_solve()
    solved = bridge.read_simplex_mesh(obj)
    result = measure(solved, contour_ops.load_contours(obj), solved.points)
    geo = core.local_geometry(solved.points, solved.neighbors)
    for name, h0 in ring_H.items():
        nodes, _ = core.curvature_constraint(solved, core.Contour(contour_ops.load_contours(obj)[name]["nodes"]))
        # the ring's mean curvature at rest against the one it was constrained to
        result[name]["H_mean_rel_change"] = float(abs(geo.mean_curvature[nodes].mean() - h0) / abs(h0))
    for name, r in result.items():
        print(name, {k: round(v, 5) for k, v in r.items()})
    if render:
        obj.rotation_euler = (0.0, 0.0, math.radians(20))
        result["image"] = _common.render_objects([obj], out, width, height, elevation=18, lens=60)
    result["object"] = obj.name
    return result


if __name__ == "__main__":
    a = _common.parse_args("vase.png")
    main(a.out, a.width, a.height)
