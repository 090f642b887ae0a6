"""The Blender half of the add-on (imports bpy): each job in its own place.

- ``ops/``: the operators by task; ``ui/``: panels and the menu; ``props/``: the property groups;
- ``store.py``: everything kept in the .blend; ``bridge.py``: bpy <-> numpy; ``bake.py``: shape-key baking;
- ``base.py``: what every operator shares (polls, the one error report);
- ``render/``: headless rendering and the shared look (the CLI and the examples use it too).

Each module lists its Blender classes in ``classes``; :func:`register` registers them module by module in
the order below (a sub-panel after its parent panel).
"""

from __future__ import annotations

import bpy

from . import bake, bridge
from .ops import contours, convert, joints, morph, solve, topology
from .props import settings, solver
from .ui import menu, panel, solve_panel, topology_panel

#: the modules whose ``classes`` are registered, in order
modules = (
    settings,
    convert,
    menu,
    panel,
    solver,
    solve,
    bake,
    morph,
    joints,
    solve_panel,  # after their parent VIEW3D_PT_simplex
    contours,
    topology,
    topology_panel,  # after its parent VIEW3D_PT_simplex
)
classes = tuple(cls for module in modules for cls in module.classes)

__all__ = ["bridge", "classes", "modules", "register", "unregister"]


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    settings.register_settings()
    solver.register_settings()
    joints.register_live()
    bpy.types.VIEW3D_MT_object.append(menu.menu_func)


def unregister():
    """Remove everything :func:`register` added, in reverse order."""
    bpy.types.VIEW3D_MT_object.remove(menu.menu_func)
    joints.unregister_live()
    solver.unregister_settings()
    settings.unregister_settings()
    for cls in reversed(classes):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
