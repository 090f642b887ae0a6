"""Per-scene settings of the Simplex panel (``scene.simplex_settings``)."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty

from ... import core
from ..store import SETTINGS_ATTR

PLACEMENT_ITEMS = [
    ("centroid", "Centroid", "Node at the triangle's centroid (exactly invertible)"),
    ("incenter", "Incenter", "Node at the centre of the triangle's inscribed circle"),
    ("circumcenter", "Circumcenter", "Node at the centre of the triangle's circumscribed circle"),
]
CENTER_ITEMS = [
    ("centroid", "Centroid", "Mean of the face's nodes (the paper's method; shrinks curved shapes)"),
    ("sphere", "Sphere", "Centroid lifted onto the sphere of the face's mean curvature"),
    ("inverse", "Inverse", "Least-squares inverse of the dual (exact for a centroid conversion)"),
]
METHOD_ITEMS = [
    ("FAN", "Fan", "A triangle fan from a centre point of every face"),
    ("DUAL", "Dual", "One triangle per node, one vertex per face: the inverse of the conversion"),
]
# the enums must stay in step with the core's accepted values
assert tuple(i[0] for i in PLACEMENT_ITEMS) == core.PLACEMENTS
assert tuple(i[0] for i in CENTER_ITEMS) == core.CENTER_METHODS


ORIGINAL_ITEMS = [
    ("HIDE", "Hide Original", "Hide the original object (it stays in the file, unchanged): the two would overlap"),
    ("OFFSET", "Move Result Aside", "Put the simplex mesh beside the original, 1.25 of its width along X"),
    ("KEEP", "Keep Both in Place", "Leave both where they are (they overlap and z-fight in the viewport)"),
]


def placement_property(**kw):
    kw.setdefault("description", "Where each triangle's node goes (the paper puts it at the centroid)")
    return EnumProperty(name="Node Placement", items=PLACEMENT_ITEMS, default="centroid", **kw)


def repair_properties():
    """The repair options shared by the settings and the convert operator."""
    return {
        "repair": BoolProperty(name="Repair", default=False, description="Repair the triangles before converting"),
        "weld": BoolProperty(name="Weld", default=True, description="Merge vertices closer than the distance"),
        "weld_distance": FloatProperty(
            name="Distance",
            default=0.0,
            min=0.0,
            soft_max=0.1,
            precision=6,
            subtype="DISTANCE",
            unit="LENGTH",
            description="Merge vertices closer than this (object space); 0: 1e-7 of the mesh's "
            "size (an absolute default would weld a small mesh into a point)",
        ),
        "fix_winding": BoolProperty(
            name="Fix Winding",
            default=True,
            description="Make the winding consistent and the normals of closed bodies point outward",
        ),
        "remove_degenerate": BoolProperty(
            name="Remove Degenerate", default=True, description="Remove zero-area and duplicate triangles"
        ),
    }


def convert_properties() -> dict:
    """The Convert options, declared once: ``name -> property`` for the scene settings and the operator alike."""
    return {
        "placement": placement_property(),
        "apply_modifiers": BoolProperty(
            name="Apply Modifiers", default=True, description="Convert the mesh as evaluated, modifiers applied"
        ),
        **repair_properties(),
    }


#: the Convert options the panel hands from the scene settings to the operator (``original`` apart: its name differs)
CONVERT_OPTIONS = tuple(convert_properties())


def triangles_properties(method: str = "method") -> dict:
    """The To Triangles options, declared once: ``method`` names the choice of method (the scene settings
    call it ``triangles_method``, beside Convert's own options)."""
    return {
        method: EnumProperty(
            name="Method", items=METHOD_ITEMS, default="DUAL", description="How To Triangles makes its triangles"
        ),
        "fan_centers": EnumProperty(
            name="Centers", items=CENTER_ITEMS, default="sphere", description="Centre of each face's triangle fan"
        ),
        "dual_centers": EnumProperty(
            name="Centers",
            items=CENTER_ITEMS,
            default="inverse",
            description="Position of the triangle vertex each face becomes",
        ),
    }


def draw_triangles_options(layout, owner, method: str = "method"):
    """Draw the To Triangles options of ``owner`` (the scene settings or the operator)."""
    col = layout.column()
    col.use_property_split = True
    col.use_property_decorate = False
    col.prop(owner, method)
    col.prop(owner, "fan_centers" if getattr(owner, method) == "FAN" else "dual_centers")
    return col


def with_properties(props: dict):
    """Class decorator: add Blender properties (``name -> property``) to a class's annotations before it is
    registered (Blender reads them from ``__annotations__``), so one declaration serves several classes."""

    def add(cls):
        cls.__annotations__ = {**props, **cls.__dict__.get("__annotations__", {})}
        return cls

    return add


def draw_convert_options(layout, owner, original: str):
    """Draw the Convert options of ``owner`` (the scene settings or the operator), ``original`` naming its
    property of what happens to the original object. Returns the column (an operator adds its own below)."""
    col = layout.column()
    col.use_property_split = True
    col.use_property_decorate = False
    col.prop(owner, "placement")
    col.prop(owner, original)
    col.prop(owner, "apply_modifiers")
    col.prop(owner, "repair")
    sub = col.column()
    sub.enabled = owner.repair
    row = sub.row(heading="Weld")
    row.prop(owner, "weld", text="")
    rs = row.row()
    rs.enabled = owner.weld
    rs.prop(owner, "weld_distance", text="")
    sub.prop(owner, "fix_winding")
    sub.prop(owner, "remove_degenerate")
    return col


@with_properties({**convert_properties(), **triangles_properties("triangles_method")})
class SIMPLEX_PG_settings(bpy.types.PropertyGroup):
    """Options the Simplex panel passes to its operators."""

    convert_original: EnumProperty(
        name="Original",
        items=ORIGINAL_ITEMS,
        default="HIDE",
        description="What Convert does with the original object, which the simplex mesh would overlap",
    )


classes = (SIMPLEX_PG_settings,)


def register_settings():
    bpy.types.Scene.simplex_settings = bpy.props.PointerProperty(
        type=SIMPLEX_PG_settings,
        name="Simplex Settings",
        description="Options the Simplex panel passes to Convert and To Triangles",
    )


def unregister_settings():
    if hasattr(bpy.types.Scene, SETTINGS_ATTR):
        delattr(bpy.types.Scene, SETTINGS_ATTR)
