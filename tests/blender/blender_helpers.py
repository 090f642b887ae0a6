"""Helpers for tests/blender (imported by the tests and conftest; needs bpy)."""

from __future__ import annotations

import bpy
import numpy as np

from simplex_addon.operators import bridge


def add_mesh_object(name, vertices, faces, collection=None):
    """Link a new mesh object built with the bridge; make it the active, selected object.

    ``faces`` is an (t, 3) array of triangles or a pair (face_offsets, face_vertices).
    """
    if isinstance(faces, tuple):
        mesh = bridge.write_polygons(name, vertices, *faces)
    else:
        mesh = bridge.write_triangles(name, vertices, faces)
    obj = bpy.data.objects.new(name, mesh)
    (collection or bpy.context.scene.collection).objects.link(obj)
    for other in bpy.context.selected_objects:
        other.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    return obj


def icosphere(subdivisions=0):
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def simplex_ball(
    subdivisions=2, name="Ball", offset=(0.0, 0.0, 0.0), scale=(1.0, 1.0, 1.0), vertex_noise=0.0, node_noise=0.0, seed=0
):
    """An icosphere ``name`` (scaled, then offset; ``vertex_noise``: its vertices jittered) converted with
    ``object.simplex_convert``; ``node_noise`` jitters the simplex mesh's nodes after. Returns the converted
    object ``<name>_simplex``, the active one."""
    v, t = icosphere(subdivisions)
    v = v * np.asarray(scale) + np.asarray(offset)
    if vertex_noise:
        v = v + vertex_noise * np.random.default_rng(seed).standard_normal(v.shape)
    add_mesh_object(name, v, t)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    obj = bpy.data.objects[name + "_simplex"]
    bpy.context.view_layer.objects.active = obj
    if node_noise:
        p = bridge.read_mesh_arrays(obj).points
        bridge.write_positions(obj, p + node_noise * np.random.default_rng(seed).standard_normal(p.shape))
    return obj


def snapshot(obj):
    """Everything a conversion must not change about an object, as plain arrays."""
    a = bridge.read_mesh_arrays(obj)
    return {
        "name": obj.name,
        "points": a.points.copy(),
        "face_offsets": a.face_offsets.copy(),
        "face_vertices": a.face_vertices.copy(),
        "edges": a.edges.copy(),
        "matrix": np.array(obj.matrix_world),
        "attributes": sorted(x.name for x in obj.data.attributes),
        "props": sorted(obj.data.keys()),
    }


def assert_same(before, after):
    for key, value in before.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(after[key], value, err_msg=key)
        else:
            assert after[key] == value, key


def scene_state():
    """Names of every object and mesh in the file (a failed operator must leave them as they were)."""
    return (sorted(o.name for o in bpy.data.objects), sorted(m.name for m in bpy.data.meshes))
