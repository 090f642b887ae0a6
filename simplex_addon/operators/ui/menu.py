"""The Object > Simplex menu: every operator the add-on registers, by task."""

from __future__ import annotations

import bpy

#: the Simplex menu's sections: (heading, operator modules), in order
MENU_SECTIONS = (
    ("Mesh", ("convert",)),
    ("Deform", ("solver", "solve", "morph")),  # props/solver.py holds the presets
    ("Bake", ("bake",)),
    ("Contours and Joints", ("contours", "joints")),
    ("Topology", ("topology",)),
)


def menu_operators() -> list:
    """``(section, bl_idname, label)`` of every operator the add-on registers, in the menu's order."""
    from .. import classes

    ops = [c for c in classes if issubclass(c, bpy.types.Operator)]
    rows, seen = [], set()
    for heading, modules in MENU_SECTIONS:
        for cls in ops:
            if cls.__module__.rsplit(".", 1)[-1] in modules:
                rows.append((heading, cls.bl_idname, cls.bl_label))
                seen.add(cls)
    rows += [("Other", c.bl_idname, c.bl_label) for c in ops if c not in seen]  # none left out
    return rows


class VIEW3D_MT_simplex(bpy.types.Menu):
    """Every operator of the Simplex Mesh add-on (Object > Simplex)"""

    bl_idname = "VIEW3D_MT_simplex"
    bl_label = "Simplex"

    def draw(self, context):
        layout = self.layout
        layout.operator_context = "INVOKE_DEFAULT"  # operators with a dialog open it
        last = None
        for heading, idname, label in menu_operators():
            if heading != last:
                if last is not None:
                    layout.separator()
                layout.label(text=heading)
                last = heading
            layout.operator(idname, text=label)


def menu_func(self, context):
    self.layout.separator()
    self.layout.menu(VIEW3D_MT_simplex.bl_idname, icon="MESH_ICOSPHERE")


classes = (VIEW3D_MT_simplex,)
