"""Metamorphosis through shape parameters: a blob remembers it was Spot.

    .venv/bin/python examples/morph.py --out docs/images/morph.png

Spot (Keenan Crane's cow, bundled) is converted to a simplex mesh and smoothed
into a blob (300 umbrella iterations, volume restored after each). The blob has
Spot's structure, so it can be given Spot's shape parameters ``(eps1, eps2,
phi)`` at every node as its rest shape (``core.morph``): shape memory carries
it back at constant volume. Five recorded states are rendered side by side.

Measured (printed, returned by :func:`main`): the Procrustes shape distance to
Spot along the way (0 means Spot up to a similarity), and the volume of every
recorded state against the blob's.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402  (sets sys.path and the Blender user folder)
import numpy as np  # noqa: E402

SPOT = _common.REPO / "examples" / "data" / "spot_triangulated.obj"


def blob_of(mesh, iterations=300):
    """``mesh``'s nodes smoothed by umbrella steps towards their neighbours, volume kept."""
    from simplex_addon import core

    p = mesh.points.copy()
    v0 = core.mesh_volume(mesh)
    for _ in range(iterations):
        p = 0.5 * p + 0.5 * p[mesh.neighbors].mean(axis=1)
        c = p.mean(axis=0)
        p = c + (p - c) * (v0 / core.mesh_volume(mesh, p)) ** (1.0 / 3.0)
    return core.SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)


def main(argv=None, steps=200):
    args = _common.parse_args("morph.png", argv)
    from simplex_addon import core
    from simplex_addon.core.io import load_triangle_mesh

    spot = core.from_triangles(*load_triangle_mesh(SPOT))
    blob = blob_of(spot)
    res = core.morph(blob, spot, steps=steps, record_every=max(1, steps // 60), hold="volume")
    v0 = core.mesh_volume(blob)
    volumes = np.array([core.mesh_volume(blob, s) / v0 for s in res.states])
    distances = np.array([core.shape_distance(s, spot.points) for s in res.states])
    print(f"Spot: {spot.n_nodes} nodes; morph: {res.steps} steps (at rest: {res.converged})")
    print(
        f"shape distance to Spot: blob {distances[0]:.2e}, end {distances[-1]:.2e} "
        f"({distances[-1] / distances[0]:.1%} of the start)"
    )
    print(f"volume / blob volume over {len(volumes)} states: {volumes.min():.9f} .. {volumes.max():.9f}")

    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    # the recorded states nearest to five evenly spaced steps of the path
    picks = sorted({int(np.argmin(np.abs(res.recorded - k))) for k in np.linspace(0, res.steps, 5)})
    width = float(np.ptp(spot.points[:, 0]))
    objects = []
    for j, k in enumerate(picks):
        state = core.SimplexMesh(res.states[k], spot.neighbors, spot.corner_faces, spot.face_is_end)
        objects.append(
            _common.add_simplex_object(
                f"morph_{k:03d}", state, location=(1.25 * width * j, 0.0, 0.0), rotation=(np.pi / 2, 0.0, -0.5)
            )
        )
    _common.render_objects(objects, args.out, args.width, args.height, elevation=15.0, lens=95.0, margin=0.9)
    print(f"wrote {args.out}")
    return {"distances": distances, "volumes": volumes, "steps": res.steps, "picks": picks, "image": args.out}


if __name__ == "__main__":
    main()
