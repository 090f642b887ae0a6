"""The Blender half of the add-on: operators, panel, settings (imports bpy)."""

from __future__ import annotations

import bpy

from . import (
    bake,
    bridge,
    contour_ops,
    joint_ops,
    mesh_ops,
    morph_ops,
    panel,
    settings,
    solve_ops,
    solve_panel,
    solve_settings,
    topology_ops,
    topology_panel,
)

classes = (
    settings.SIMPLEX_PG_settings,
    mesh_ops.OBJECT_OT_simplex_convert,
    mesh_ops.OBJECT_OT_simplex_to_triangles,
    mesh_ops.OBJECT_OT_simplex_refresh,
    mesh_ops.VIEW3D_MT_simplex,
    panel.VIEW3D_PT_simplex,
    solve_settings.SIMPLEX_PG_solver,
    solve_settings.OBJECT_OT_simplex_preset,
    *solve_ops.classes,
    *bake.classes,
    *morph_ops.classes,
    *joint_ops.classes,
    *solve_panel.classes,  # after their parent VIEW3D_PT_simplex
    *contour_ops.classes,
    *topology_ops.classes,
    topology_panel.VIEW3D_PT_simplex_topology,  # after its parent VIEW3D_PT_simplex
)

__all__ = ["bridge", "classes", "register", "unregister"]


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    settings.register_settings()
    solve_settings.register_settings()
    joint_ops.register_live()
    bpy.types.VIEW3D_MT_object.append(mesh_ops.menu_func)


def unregister():
    """Remove everything :func:`register` added, in reverse order."""
    bpy.types.VIEW3D_MT_object.remove(mesh_ops.menu_func)
    joint_ops.unregister_live()
    solve_settings.unregister_settings()
    settings.unregister_settings()
    for cls in reversed(classes):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
