"""Imported simplex meshes are recognised and refreshed, Convert does not overlap, the Simplex menu has everything."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object, icosphere

import simplex_addon.operators as ops
from simplex_addon.core import from_triangles, to_polygons
from simplex_addon.core.io import write_polygons
from simplex_addon.operators import bridge
from simplex_addon.operators.ops.convert import looks_like_simplex
from simplex_addon.operators.ui.menu import VIEW3D_MT_simplex, menu_func, menu_operators


def imported_simplex(tmp_path):
    """A simplex mesh as the command line writes it, read back as a plain n-gon mesh (as an OBJ import is)."""
    v, t = icosphere(2)
    p, off, fv, _ = to_polygons(from_triangles(v, t))
    path = write_polygons(tmp_path / "ball_simplex.obj", p, off, fv)
    from simplex_addon.core.io import read_polygons

    pts, off, fv = read_polygons(path)
    return add_mesh_object("imported", pts, (off, fv))


def test_an_imported_simplex_mesh_is_recognised_refused_by_convert_and_refreshed(tmp_path):
    obj = imported_simplex(tmp_path)
    assert not bridge.is_simplex(obj) and looks_like_simplex(obj)
    n_objects = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match="is a simplex mesh already.*dual of the dual.*Refresh"):
        bpy.ops.object.simplex_convert()
    assert len(bpy.data.objects) == n_objects  # nothing made
    assert bpy.ops.object.simplex_refresh() == {"FINISHED"}
    assert bridge.is_simplex(obj) and not looks_like_simplex(obj)  # one of the add-on's now
    # asked for explicitly, the dual of the dual is made
    assert bpy.ops.object.simplex_convert(convert_simplex=True) == {"FINISHED"}


def test_triangle_meshes_and_tetrahedra_are_not_taken_for_simplex_meshes():
    obj = add_mesh_object("ball", *icosphere(1))
    assert not looks_like_simplex(obj)
    tet = add_mesh_object(
        "tet",
        np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1.0]]),
        np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]]),
    )
    assert not looks_like_simplex(tet)  # every vertex of degree 3, but triangles: convert it
    bpy.ops.mesh.primitive_cube_add()
    assert not looks_like_simplex(bpy.context.active_object)  # quads: the default cube converts
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}


def visible_overlap(a, b):
    return a.visible_get() and b.visible_get() and np.allclose(np.array(a.matrix_world), np.array(b.matrix_world))


def test_convert_hides_the_original_by_default_or_moves_the_result_aside():
    obj = add_mesh_object("ball", *icosphere(2))
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    new = bpy.data.objects["ball_simplex"]
    assert not obj.visible_get() and new.visible_get()
    np.testing.assert_allclose(np.array(new.matrix_world), np.array(obj.matrix_world))
    obj.hide_set(False)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.simplex_convert(original="OFFSET") == {"FINISHED"}
    moved = bpy.context.active_object
    assert obj.visible_get() and not visible_overlap(obj, moved)
    assert moved.matrix_world.translation.x == pytest.approx(obj.matrix_world.translation.x + 1.25 * 2.0, rel=1e-3)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.simplex_convert(original="KEEP") == {"FINISHED"}
    assert visible_overlap(obj, bpy.context.active_object)  # asked for


class Recorder:
    """Stand-in for a UILayout: records what a menu draws."""

    def __init__(self):
        self.operators, self.labels, self.operator_context = [], [], None

    def operator(self, idname, text="", **kw):
        self.operators.append(idname)

    def label(self, text="", **kw):
        self.labels.append(text)

    def separator(self):
        pass


def test_the_simplex_menu_draws_every_operator_of_the_addon():
    registered = {c.bl_idname for c in ops.classes if issubclass(c, bpy.types.Operator)}
    assert len(registered) >= 25
    menu = type("M", (), {"layout": Recorder()})()
    VIEW3D_MT_simplex.draw(menu, bpy.context)
    assert set(menu.layout.operators) == registered and len(menu.layout.operators) == len(registered)
    assert "Other" not in menu.layout.labels  # every operator has its section
    assert [row[0] for row in menu_operators()][0] == "Mesh"
    # the Object menu holds the add-on's menu
    holder = type(
        "H",
        (),
        {
            "layout": type(
                "L", (), {"menu": lambda s, name, **k: s.__dict__.setdefault("m", name), "separator": lambda s: None}
            )()
        },
    )()
    menu_func(holder, bpy.context)
    assert holder.layout.m == "VIEW3D_MT_simplex"
    assert hasattr(bpy.types, "VIEW3D_MT_simplex")
