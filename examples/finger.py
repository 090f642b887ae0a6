"""Articulated joints defined by contours: a finger bends at two knuckles.

    .venv/bin/python examples/finger.py --out docs/images/finger.png

A capsule (the finger) is converted to a simplex mesh. Two joints are made of
plane-section contours (``core.contour_from_plane``): each has a moving
contour (the crease), a reference contour below it and a hinge axis through
two opposite nodes of the crease. ``core.pose_joints`` turns the part beyond
each crease, lays the crease in the bisecting plane and relaxes the band
around it under shape memory. Three poses are rendered side by side:
straight, the lower joint at 50 degrees, and both at 50 degrees.

Measured (printed, returned by :func:`main`): the turn of the crease planes
(half the joint angle each) and the volume of each pose against the
straight finger's.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common  # noqa: E402  (sets sys.path and the Blender user folder)
import numpy as np  # noqa: E402


def finger_mesh(max_edge=0.1):
    import trimesh

    from simplex_addon import core

    cap = trimesh.creation.capsule(height=4.0, radius=0.5, count=[32, 32])
    v, f = trimesh.remesh.subdivide_to_size(cap.vertices, cap.faces, max_edge=max_edge)
    m = trimesh.Trimesh(v, f, process=True)
    return core.from_triangles(m.vertices, m.faces)


def finger_joints(mesh):
    from simplex_addon import core
    from simplex_addon.core.contours import contour_from_plane

    joints = []
    for name, z, z_ref in (("lower", -0.4, -1.0), ("upper", 0.9, 0.3)):
        crease = contour_from_plane(mesh, [0, 0, z], [0, 0, 1])
        ref = contour_from_plane(mesh, [0, 0, z_ref], [0, 0, 1])
        y = mesh.points[crease.nodes, 1]
        axis = (int(crease.nodes[np.argmin(y)]), int(crease.nodes[np.argmax(y)]))
        joints.append(core.Joint(crease, ref, None, axis_vertices=axis, name=name))
    return joints


def crease_turn(mesh, points, contour) -> float:
    """Degrees between the crease's plane normal at rest and in ``points``."""

    def normal(p):
        q = p[contour.nodes]
        c = q.mean(axis=0)
        n = np.cross(q - c, np.roll(q, -1, axis=0) - c).sum(axis=0)
        return n / np.linalg.norm(n)

    return float(np.degrees(np.arccos(np.clip(normal(mesh.points) @ normal(points), -1.0, 1.0))))


def main(argv=None, max_edge=0.1, relax_steps=300):
    args = _common.parse_args("finger.png", argv)
    from simplex_addon import core

    mesh = finger_mesh(max_edge)
    joints = finger_joints(mesh)
    rest = core.capture_rest_shape(mesh)
    regions = [core.joint_regions(mesh, j) for j in joints]
    angle = np.radians(50.0)
    poses = [(0.0, 0.0), (angle, 0.0), (angle, angle)]
    # the paper's kernel with the creases held where they bisect (examples/hand.py uses the default
    # Laplacian solve, which lets a crease slide into the bend)
    states = [
        core.pose_joints(mesh, joints, a, rest=rest, relax_steps=relax_steps, regions=regions, relax="paper")
        for a in poses
    ]
    v0 = core.mesh_volume(mesh)
    volumes = [core.mesh_volume(mesh, p) / v0 for p in states]
    turns = [[crease_turn(mesh, p, j.moving) for j in joints] for p in states]
    print(f"finger: {mesh.n_nodes} nodes, {len(joints)} joints")
    for a, t, vol in zip(poses, turns, volumes):
        print(
            f"angles {np.degrees(a[0]):.0f}, {np.degrees(a[1]):.0f} deg: crease turns "
            f"{t[0]:.2f}, {t[1]:.2f} deg; volume {vol:.4f} of the straight finger's"
        )

    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    objects = []
    for k, p in enumerate(states):
        pose = core.SimplexMesh(p, mesh.neighbors, mesh.corner_faces, mesh.face_is_end)
        objects.append(_common.add_simplex_object(f"pose_{k}", pose, location=(3.2 * k, 0.0, 0.0)))
    _common.render_objects(objects, args.out, args.width, args.height, elevation=5.0, lens=60.0, margin=0.95)
    print(f"wrote {args.out}")
    return {"turns": turns, "volumes": volumes, "image": args.out}


if __name__ == "__main__":
    main()
