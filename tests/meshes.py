"""Meshes the tests share: icospheres (as triangles and as simplex meshes) and converted shared data.

Import them as ``from tests.meshes import sphere`` (pytest runs with the repository on the path).
"""

from __future__ import annotations

import functools

import numpy as np
import trimesh

from simplex_addon.core import SimplexMesh, from_triangles
from simplex_addon.core.io import load_triangle_mesh

from .conftest import shared_file


def ico_triangles(subdivisions: int = 1):
    """An icosphere's ``(vertices, faces)`` as fresh arrays (unit radius)."""
    ico = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.array(ico.vertices, dtype=np.float64), np.array(ico.faces, dtype=np.int64)


def sphere(subdivisions: int = 3, radius: float | None = None) -> SimplexMesh:
    """The dual of an icosphere.

    With ``radius`` every node is moved onto the sphere of that radius (by default the nodes
    stay at the triangle centroids, slightly inside the unit sphere).
    """
    m = from_triangles(*ico_triangles(subdivisions))
    if radius is not None:
        m.points[:] = radius * m.points / np.linalg.norm(m.points, axis=1, keepdims=True)
    return m


def open_sphere() -> SimplexMesh:
    """An icosphere (1 subdivision) with one triangle removed: one end of 3 nodes."""
    v, f = ico_triangles(1)
    return from_triangles(v, f[1:])


def converted(rel: str) -> SimplexMesh:
    """The simplex dual of a mesh in ../shared/data (the test is skipped without the data)."""
    return from_triangles(*load_triangle_mesh(shared_file(rel)))


@functools.cache
def sphere_to_face_plan():
    """``(a, vb, tb, plan)``: sphere(2) planned onto the face scan (open/face.obj) at 1,500 nodes.

    Planned once per test run (about 20 s) for the test files that check it from different sides
    (the start in test_morph_start, the end and its round trip in test_morph_ends); callers must not
    change what it returns.
    """
    from simplex_addon.core.metamorphosis import plan_morph

    a = sphere(2)
    vb, tb = load_triangle_mesh(shared_file("open/face.obj"))
    return a, vb, tb, plan_morph(a, vb, tb, nodes=1500)


def saved_leg(name: str):
    """``tests/data/<name>.npz``: a leg as ``plan_morph`` hands it to ``morph_legs`` (A as a SimplexMesh and its
    target's points), fresh arrays. Saved legs keep a test off the plan's roundings (a plan differs between numpy
    1 and 2 down to which leg folds)."""
    from pathlib import Path

    d = np.load(Path(__file__).resolve().parent / "data" / f"{name}.npz")
    mesh = SimplexMesh(d["points"].astype(np.float64), d["neighbors"], d["corner_faces"], d["face_is_end"])
    return mesh, d["goal"].astype(np.float64)


def saved_arrays(name: str, *keys: str) -> list:
    """Further arrays kept beside a saved leg in ``tests/data/<name>.npz`` (its rings, say), fresh copies."""
    from pathlib import Path

    d = np.load(Path(__file__).resolve().parent / "data" / f"{name}.npz")
    return [np.array(d[k]) for k in keys]


def spot_torus_leg():
    """spot -> torus.off's first leg (5,856 nodes; saved as float32)."""
    return saved_leg("spot_torus_leg")
