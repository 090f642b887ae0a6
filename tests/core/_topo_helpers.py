"""Shared helpers of the topology / transform / contour tests (not a test module)."""

from __future__ import annotations

import numpy as np
import trimesh

from simplex_addon.core import from_triangles
from simplex_addon.core.errors import TopologyError
from simplex_addon.core.mesh import SimplexMesh
from tests.meshes import open_sphere  # noqa: F401  (re-exported to the topology tests)
from tests.meshes import sphere as _sphere


def sphere(subdivisions: int = 2) -> SimplexMesh:
    return _sphere(subdivisions)


def torus() -> SimplexMesh:
    t = trimesh.creation.torus(major_radius=1.0, minor_radius=0.4, major_sections=24, minor_sections=12)
    return from_triangles(t.vertices, t.faces)


def annulus() -> SimplexMesh:
    a = trimesh.creation.annulus(r_min=0.5, r_max=1.0, height=0.3, sections=24)
    return from_triangles(a.vertices, a.faces)


def union(a: SimplexMesh, b: SimplexMesh) -> SimplexMesh:
    """Two meshes side by side as one SimplexMesh (two components)."""
    return SimplexMesh(
        np.r_[a.points, b.points],
        np.r_[a.neighbors, b.neighbors + a.n_nodes],
        np.r_[a.corner_faces, b.corner_faces + a.n_faces],
        np.r_[a.face_is_end, b.face_is_end],
    )


def snapshot(ed):
    """Copies of everything an editor exposes, to prove a refusal changed nothing."""
    return (
        ed.points.copy(),
        ed.neighbors.copy(),
        ed.corner_faces.copy(),
        ed.face_is_end.copy(),
        ed.alive_nodes().copy(),
        ed.alive_faces().copy(),
        ed.face_sizes().copy(),
        ed.n_node_ids,
        ed.n_face_ids,
        len(ed.log),
    )


def same_snapshot(s1, s2) -> bool:
    return all((np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y) for x, y in zip(s1, s2))


def random_ops(ed, n_ops: int, rng, kinds=(1, 2, 5, 6)) -> dict:
    """Apply n_ops random successful operators of the given kinds; return counts per kind."""
    done = {k: 0 for k in kinds}
    refused = 0
    while sum(done.values()) < n_ops:
        kind = kinds[int(rng.integers(len(kinds)))]
        try:
            if kind in (2, 5):
                f = int(rng.integers(ed.n_face_ids))
                if not ed.is_face(f):
                    continue
                if kind == 5:
                    ed.refine_face(f)
                else:
                    ring = ed.face_nodes(f)
                    p = len(ring)
                    i, j = rng.choice(p, 2, replace=False)
                    ed.split_face(f, (ring[i], ring[(i + 1) % p]), (ring[j], ring[(j + 1) % p]))
            elif kind == 1:
                a = int(rng.integers(ed.n_node_ids))
                if not ed.is_node(a):
                    continue
                ed.remove_edge(a, ed.neighbors_of(a)[int(rng.integers(3))])
            else:
                f = int(rng.integers(ed.n_face_ids))
                if not ed.is_face(f):
                    continue
                ed.coarsen_face(f)
        except TopologyError:
            refused += 1
            continue
        done[kind] += 1
    done["refused"] = refused
    return done
