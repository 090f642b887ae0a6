"""Simplex meshes for Blender (Delingette, Watanabe, Suenaga 1993).

This file must not import bpy at module level: ``simplex_addon.core`` is
importable without Blender, and importing it runs this file first.
"""

__version__ = "0.1.0"


def register():
    from . import operators

    operators.register()


def unregister():
    from . import operators

    operators.unregister()
