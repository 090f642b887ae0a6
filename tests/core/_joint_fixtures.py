"""Meshes the joint tests and ``benchmarks/bench_joints.py`` share: a well-shaped capsule, the hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np

HAND = Path(__file__).resolve().parents[3] / "shared" / "data" / "closed" / "hand_surface.off"


def capsule_triangles(radius=0.5, height=4.0, sections=48):
    """A capsule along z (the cylinder from -height/2 to height/2) of near-equilateral triangles.

    The profile (the two hemispheres and the side) is sampled evenly by arc
    length at the ring spacing ``sqrt(3)/2`` of the circumferential one, and
    every other ring is turned by half a step, so the side is tiled by
    near-equilateral triangles (``trimesh.remesh.subdivide_to_size`` of a
    capsule leaves slivers whose neighbour triangles are degenerate).
    """
    ds = 2 * np.pi * radius / sections
    arc = np.pi * radius / 2
    total = 2 * arc + height
    n_rings = int(round(total / (ds * np.sqrt(3) / 2)))
    s = np.linspace(0.0, total, n_rings + 1)[1:-1]  # without the two poles
    z = np.where(
        s < arc,
        -height / 2 - radius * np.cos(s / radius),
        np.where(s > arc + height, height / 2 + radius * np.sin((s - arc - height) / radius), -height / 2 + s - arc),
    )
    rho = np.where(
        s < arc,
        radius * np.sin(s / radius),
        np.where(s > arc + height, radius * np.cos((s - arc - height) / radius), radius),
    )
    k = np.arange(sections)
    verts = [[0.0, 0.0, -height / 2 - radius]]
    for r_i, (zz, rr) in enumerate(zip(z, rho)):
        t = 2 * np.pi * (k + 0.5 * (r_i % 2)) / sections
        verts.extend(np.stack([rr * np.cos(t), rr * np.sin(t), np.full(sections, zz)], axis=1).tolist())
    verts.append([0.0, 0.0, height / 2 + radius])
    v = np.asarray(verts)
    faces = []
    ring = lambda r: 1 + r * sections + (k % sections)  # noqa: E731
    faces += [[0, ring(0)[(i + 1) % sections], ring(0)[i]] for i in range(sections)]
    for r_i in range(len(z) - 1):
        a, b = ring(r_i), ring(r_i + 1)
        for i in range(sections):
            i1 = (i + 1) % sections
            if r_i % 2 == 0:  # ring r+1 is turned half a step forward
                faces.append([a[i], a[i1], b[i]])
                faces.append([a[i1], b[i1], b[i]])
            else:
                faces.append([a[i], b[i1], b[i]])
                faces.append([a[i], a[i1], b[i1]])
    top = len(v) - 1
    last = ring(len(z) - 1)
    faces += [[top, last[i], last[(i + 1) % sections]] for i in range(sections)]
    return v, np.asarray(faces)


def capsule_mesh(**kw):
    from simplex_addon import core

    v, f = capsule_triangles(**kw)
    return core.from_triangles(v, f)


def hand_triangles():
    import trimesh

    m = trimesh.load(HAND, process=False)
    return np.asarray(m.vertices), np.asarray(m.faces)
