"""Every property the add-on registers has a tooltip, and so does every choice of every enum."""

from __future__ import annotations

import bpy

import simplex_addon.operators as ops


def missing_tooltips():
    missing = []
    for cls in ops.classes:
        if not issubclass(cls, (bpy.types.Operator, bpy.types.PropertyGroup)):
            continue
        if issubclass(cls, bpy.types.Operator):
            module, name = cls.bl_idname.split(".")
            props = getattr(getattr(bpy.ops, module), name).get_rna_type().properties
            builtin = {"rna_type"}
        else:
            props = cls.bl_rna.properties
            builtin = {"rna_type", "name"}  # PropertyGroup's own
        for prop in props:
            if prop.identifier in builtin:
                continue
            where = f"{getattr(cls, 'bl_idname', cls.__name__)}.{prop.identifier}"
            if not prop.description.strip():
                missing.append(where)
            if prop.type == "ENUM":
                missing += [f"{where}[{item.identifier}]" for item in prop.enum_items if not item.description.strip()]
    for owner, attr in ((bpy.types.Scene, "simplex_settings"), (bpy.types.Object, "simplex_solver")):
        if not owner.bl_rna.properties[attr].description.strip():
            missing.append(f"{owner.__name__}.{attr}")
    return missing


def test_every_property_has_a_tooltip():
    assert missing_tooltips() == []


def test_every_operator_has_a_tooltip():
    assert [
        c.bl_idname for c in ops.classes if issubclass(c, bpy.types.Operator) and not (c.__doc__ or "").strip()
    ] == []
