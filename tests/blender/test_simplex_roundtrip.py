"""Simplex meshes after conversion: to triangles, save/reopen, edit, refresh, register cycles."""

from __future__ import annotations

import bmesh
import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object, icosphere

import simplex_addon
from simplex_addon import core, operators
from simplex_addon.operators import bridge
from simplex_addon.operators.ui import panel


def converted(v, t, name="Src", **kw):
    add_mesh_object(name, v, t)
    assert bpy.ops.object.simplex_convert(**kw) == {"FINISHED"}
    return bpy.data.objects[name + "_simplex"]


def canonical(tris):
    """Triangles rotated so the smallest index comes first (same cycle, same orientation)."""
    t = np.asarray(tris)
    k = np.argmin(t, axis=1)
    idx = (k[:, None] + np.arange(3)) % 3
    return np.take_along_axis(t, idx, axis=1)


def test_dual_inverse_gives_back_the_triangles():
    v, t = icosphere(2)
    obj = converted(v, t)
    assert bpy.ops.object.simplex_to_triangles(method="DUAL", dual_centers="inverse") == {"FINISHED"}
    tri = bpy.data.objects["Src_simplex_tris"]
    a = bridge.read_mesh_arrays(tri)
    assert not tri.data.validate(verbose=False)
    np.testing.assert_allclose(a.points, v, atol=1e-5)  # float32 storage
    np.testing.assert_array_equal(canonical(a.face_vertices.reshape(-1, 3)), canonical(t))
    assert obj.name in bpy.data.objects


@pytest.mark.parametrize("centers", core.CENTER_METHODS)
def test_fan_triangles(ico, centers):
    converted(*ico)
    bpy.ops.object.simplex_to_triangles(method="FAN", fan_centers=centers)
    tri = bpy.data.objects["Src_simplex_tris"]
    assert (len(tri.data.vertices), len(tri.data.polygons)) == (20 + 12, 60)
    assert not tri.data.validate(verbose=False)
    m = core.from_triangles(
        bridge.read_mesh_arrays(tri).points, bridge.read_mesh_arrays(tri).face_vertices.reshape(-1, 3)
    )
    assert m.genus == 0  # a closed, outward, consistently wound surface


def test_to_triangles_refuses_a_non_simplex_mesh(ico):
    add_mesh_object("Ico", *ico)  # degree 5 everywhere
    with pytest.raises(RuntimeError, match=r"Error: Cannot triangulate 'Ico': not a simplex mesh: 12 vertices"):
        bpy.ops.object.simplex_to_triangles()
    with pytest.raises(core.MeshInputError, match="not a simplex mesh"):
        bridge.read_simplex_mesh(bpy.data.objects["Ico"])


def test_save_reopen_keeps_counts_and_attributes(tmp_path):
    v, t = icosphere(1)
    obj = converted(v, t, name="Sphere", store_curvature=True)
    phi = bridge.read_point_attribute(obj, bridge.ATTR_PHI)
    h = bridge.read_point_attribute(obj, bridge.ATTR_MEAN_CURVATURE)
    src = bridge.read_point_attribute(obj, bridge.ATTR_SOURCE_TRIANGLE)
    pts = bridge.read_mesh_arrays(obj).points
    path = str(tmp_path / "simplex.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    assert "Sphere_simplex" not in bpy.data.objects
    bpy.ops.wm.open_mainfile(filepath=path)
    obj = bpy.data.objects["Sphere_simplex"]
    assert bridge.is_simplex(obj)
    counts, fresh = bridge.cached_counts(obj)
    assert fresh and (counts["nodes"], counts["faces"], counts["ends"], counts["genus"]) == (80, 42, 0, 0)
    s = bridge.read_simplex_mesh(obj)
    assert (s.n_nodes, s.n_faces, s.n_ends, s.genus) == (80, 42, 0, 0)
    s.validate()
    np.testing.assert_array_equal(bridge.read_mesh_arrays(obj).points, pts)
    np.testing.assert_array_equal(bridge.read_point_attribute(obj, bridge.ATTR_PHI), phi)
    np.testing.assert_array_equal(bridge.read_point_attribute(obj, bridge.ATTR_MEAN_CURVATURE), h)
    np.testing.assert_array_equal(bridge.read_point_attribute(obj, bridge.ATTR_SOURCE_TRIANGLE), src)
    np.testing.assert_array_equal(src, np.arange(80))
    # the geometry stored agrees with the core's on what was read back
    np.testing.assert_allclose(core.local_geometry(s.points, s.neighbors).phi, phi, atol=1e-5)


def test_deleting_a_face_in_edit_mode_makes_an_end(ico):
    obj = converted(*ico)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    bm = bmesh.from_edit_mesh(obj.data)
    bm.faces.ensure_lookup_table()
    bmesh.ops.delete(bm, geom=[bm.faces[4]], context="FACES_ONLY")
    bmesh.update_edit_mesh(obj.data)
    # read in edit mode: the bridge flushes the edit first
    s = bridge.read_simplex_mesh(obj)
    assert (s.n_nodes, s.n_faces, s.n_ends, s.genus) == (20, 12, 1, 0)
    assert int(s.face_sizes[s.face_is_end][0]) == 5
    bpy.ops.object.mode_set(mode="OBJECT")
    counts, fresh = bridge.cached_counts(obj)
    assert not fresh and counts["ends"] == 0  # the cache knows it is stale, cheaply
    assert panel.counts_label(obj).endswith("(edited since counted)")
    assert bpy.ops.object.simplex_refresh() == {"FINISHED"}
    counts, fresh = bridge.cached_counts(obj)
    assert fresh and (counts["nodes"], counts["faces"], counts["ends"]) == (20, 11, 1)
    assert panel.counts_label(obj) == "20 nodes, 11 faces, 1 ends, genus 0"
    # and it goes on: the dual drops the five nodes around the hole
    bpy.ops.object.simplex_to_triangles(method="DUAL")
    tri = bpy.data.objects[obj.name + "_tris"]
    assert (len(tri.data.vertices), len(tri.data.polygons)) == (11, 15)


def test_refresh_adopts_a_degree_three_mesh(ico):
    obj = converted(*ico, store_curvature=True)
    for key in (bridge.PROP_MARK, bridge.PROP_COUNTS):
        del obj.data[key]
    obj.data.attributes.remove(obj.data.attributes[bridge.ATTR_PHI])
    assert not bridge.is_simplex(obj)
    bpy.ops.object.simplex_refresh()
    assert bridge.is_simplex(obj)
    assert bridge.read_point_attribute(obj, bridge.ATTR_PHI).shape == (20,)


def test_refresh_reports_a_non_simplex_mesh(ico):
    add_mesh_object("Ico", *ico)
    with pytest.raises(RuntimeError, match="Error: 'Ico' is not a simplex mesh: not a simplex mesh: 12 vertices"):
        bpy.ops.object.simplex_refresh()


def test_settings_on_scene_match_core(addon):
    s = bpy.context.scene.simplex_settings
    assert s.placement == "centroid" and s.triangles_method == "DUAL"
    assert s.fan_centers == "sphere" and s.dual_centers == "inverse"
    items = {i.identifier for i in s.bl_rna.properties["placement"].enum_items}
    assert items == set(core.PLACEMENTS)


def test_unregister_removes_everything_and_register_again(ico):
    names = [
        "OBJECT_OT_simplex_convert",
        "OBJECT_OT_simplex_to_triangles",
        "OBJECT_OT_simplex_refresh",
        "VIEW3D_PT_simplex",
    ]
    menu_draw = bpy.types.VIEW3D_MT_object._dyn_ui_initialize()
    assert any(getattr(f, "__name__", "") == "menu_func" for f in menu_draw)
    simplex_addon.unregister()
    try:
        for n in names:
            assert not hasattr(bpy.types, n), n
        assert not any(cls.is_registered for cls in operators.classes)
        assert not hasattr(bpy.types.Scene, "simplex_settings")
        assert "simplex_settings" not in bpy.types.Scene.bl_rna.properties
        assert not any(
            getattr(f, "__name__", "") == "menu_func" for f in bpy.types.VIEW3D_MT_object._dyn_ui_initialize()
        )
        add_mesh_object("Ico", *ico)
        with pytest.raises(AttributeError):
            bpy.ops.object.simplex_convert()
    finally:
        simplex_addon.register()
    for n in names:
        assert hasattr(bpy.types, n), n
    assert all(cls.is_registered for cls in operators.classes)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    assert bpy.context.scene.simplex_settings.placement == "centroid"
