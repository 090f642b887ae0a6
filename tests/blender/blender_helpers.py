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


class RedoOptions:
    """OperatorOptions as Blender fills it for a run from the redo panel."""

    is_repeat, is_repeat_last, is_invoke = True, False, True


def joint_operator_stand(op_class, methods, *, repeat=False, **props):
    """A joint operator's ``methods`` on a plain object (a bpy operator cannot be made by hand), with its
    properties' defaults and ``props``: floats held as a FloatProperty holds them (float32),
    ``properties.is_property_set`` as Blender answers it (a property given or assigned), ``options`` as
    for a redo (``repeat``) or a script (None), and ``report`` recorded in ``reports``."""
    from simplex_addon.operators.ops import joints as joint_ops

    defaults = {
        "name": "joint",
        "moving": "",
        "reference": "",
        "axis_offset": -1,
        "face": -1,
        "axis_a": -1,
        "axis_b": -1,
        "axis_shift": 0.5,
        "limit_min": joint_ops.DEFAULT_LIMITS[0],
        "limit_max": joint_ops.DEFAULT_LIMITS[1],
        "measure_step": 5.0,
        "tangent": False,
        "band_widen": 0.0,
        "bend": "AUTO",
        "hinge_measured": True,
        "band_measured": True,
    }

    def held(key, value):
        return float(np.float32(value)) if isinstance(defaults[key], float) else value

    class Props:
        def __init__(self, stand):
            self.stand = stand

        def is_property_set(self, key):
            return key in self.stand._given

    class Stand:
        failure = getattr(op_class, "failure", "Cannot {op.name}")

        def __init__(self):
            object.__setattr__(self, "_given", set())
            self.reports, self.properties, self._timer = [], Props(self), None
            self.options = RedoOptions() if repeat else None
            for k, v in defaults.items():
                object.__setattr__(self, k, held(k, v))
            for k, v in props.items():
                setattr(self, k, v)

        def __setattr__(self, key, value):
            if key in defaults:
                self._given.add(key)
                value = held(key, value)
            object.__setattr__(self, key, value)

        def report(self, kind, msg):
            self.reports.append((set(kind), msg))

    for n in methods:
        if n != "report" and hasattr(op_class, n):
            setattr(Stand, n, getattr(op_class, n))
    return Stand()
