"""Operators: read Blender data into arrays (bridge), call the core, write arrays back.

Core errors (:class:`core.SimplexError`) become ``{'ERROR'}`` reports and
``{'CANCELLED'}``; everything that can fail runs before any data-block is
created, so a failed operator leaves the file as it was. Context problems (no
active object, not a mesh, edit mode) are ``poll()`` failures with a message.
"""

from __future__ import annotations

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty
from mathutils import Matrix, Vector

from ... import core
from .. import bridge
from ..base import SimplexOperator, poll_mesh_object
from ..props.settings import (
    ORIGINAL_ITEMS,
    convert_properties,
    draw_convert_options,
    draw_triangles_options,
    triangles_properties,
    with_properties,
)
from .contours import save_contours

# above this many triangles the window manager shows progress (no-op headless)
PROGRESS_THRESHOLD = 50_000


def counts_text(counts: dict) -> str:
    """``"20 nodes, 12 faces, 0 ends, genus 0"`` from :func:`bridge.mark_simplex` counts."""
    text = f"{counts['nodes']} nodes, {counts['faces']} faces, {counts['ends']} ends, genus {counts['genus']}"
    if counts.get("components", 1) > 1:
        text += f" ({counts['components']} components)"
    return text


def node_attributes(simplex: core.SimplexMesh, info: core.DualInfo | None = None, curvature: bool = True):
    """The per-node attributes the add-on stores: float and int dicts for the bridge.

    ``curvature`` adds the simplex angle and mean curvature; they take a full
    local-geometry pass (about as long as the conversion itself on a big mesh),
    so the convert operator stores them only when asked, and Refresh does.
    """
    floats = {}
    if curvature:
        geo = core.local_geometry(simplex.points, simplex.neighbors)
        floats = {bridge.ATTR_PHI: geo.phi, bridge.ATTR_MEAN_CURVATURE: geo.mean_curvature}
    ints = {bridge.ATTR_SOURCE_TRIANGLE: info.node_triangles} if info is not None else {}
    return floats, ints


def looks_like_simplex(obj) -> bool:
    """An unmarked mesh whose every vertex has three neighbours and some faces have five sides or more.

    That is a simplex mesh brought in from elsewhere (an OBJ the command line
    wrote, say: pentagons and hexagons): Refresh makes it one of the add-on's;
    converting it would make the dual of the dual. Meshes of degree-3
    vertices with only triangles or quads (a tetrahedron, a cube, a box) are
    what a user converts: they are not counted.
    Cheap enough for a panel (two ``foreach_get`` and a ``bincount``).
    """
    if obj is None or obj.type != "MESH" or bridge.is_simplex(obj):
        return False
    mesh = obj.data
    n, n_edges, n_faces = len(mesh.vertices), len(mesh.edges), len(mesh.polygons)
    if n < 4 or n_faces == 0 or 2 * n_edges != 3 * n:  # three edges a vertex: 3n/2 edges
        return False
    ev = np.empty(2 * n_edges, dtype=np.int32)
    mesh.edges.foreach_get("vertices", ev)
    if not (np.bincount(ev, minlength=n) == 3).all():
        return False
    sizes = np.empty(n_faces, dtype=np.int32)
    mesh.polygons.foreach_get("loop_total", sizes)
    return bool((sizes >= 5).any())


def place_result(context, original, new, how: str) -> str:
    """Hide the original or move the new object aside (see :data:`ORIGINAL_ITEMS`); a few words for a report."""
    if how == "HIDE":
        original.hide_set(True)
        return f"{original.name} hidden"
    if how == "OFFSET":
        corners = [original.matrix_world @ Vector(c) for c in original.bound_box]
        width = max(c.x for c in corners) - min(c.x for c in corners)
        dx = 1.25 * (width or 1.0)
        new.matrix_world = Matrix.Translation((dx, 0.0, 0.0)) @ new.matrix_world
        return f"moved {dx:.3g} along X"
    return ""


class _Progress:
    """wm.progress_* around a block, only for big inputs (a no-op headless anyway)."""

    def __init__(self, context, size, steps):
        self.wm = context.window_manager if size >= PROGRESS_THRESHOLD else None
        self.steps = steps

    def __enter__(self):
        if self.wm:
            self.wm.progress_begin(0, self.steps)
        return self

    def step(self, i):
        if self.wm:
            self.wm.progress_update(i)

    def __exit__(self, *exc):
        if self.wm:
            self.wm.progress_end()
        return False


@with_properties(convert_properties())
class OBJECT_OT_simplex_convert(SimplexOperator, bpy.types.Operator):
    """Make a simplex mesh (the dual of the triangles) as a new object beside the active one"""

    bl_idname = "object.simplex_convert"
    bl_label = "Convert to Simplex Mesh"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot convert {obj.name!r}"  # the error report's start (SimplexOperator)

    store_curvature: BoolProperty(
        name="Store Curvature",
        default=False,
        description="Also store each node's simplex angle and mean curvature as attributes "
        "(a second pass over the mesh; Refresh computes them later too)",
    )
    original: EnumProperty(
        name="Original",
        items=ORIGINAL_ITEMS,
        default="HIDE",
        description="What happens to the original object, which the simplex mesh would overlap",
    )
    convert_simplex: BoolProperty(
        name="Convert a Simplex Mesh",
        default=False,
        description="Convert even a mesh that is already a simplex mesh (every vertex has three neighbours): "
        "the result is the dual of the dual, a triangle-like mesh; off: such a mesh is refused (use Refresh)",
    )

    @classmethod
    def poll(cls, context):
        return poll_mesh_object(cls, context)

    def draw(self, context):
        draw_convert_options(self.layout, self, "original").prop(self, "store_curvature")

    def _read(self, context, obj):
        # the evaluated mesh is a copy: take it only when it can differ (modifiers, shape keys)
        if self.apply_modifiers and (len(obj.modifiers) or obj.data.shape_keys):
            with bridge.evaluated_mesh(obj, context.evaluated_depsgraph_get()) as mesh:
                return bridge.read_triangles(mesh)
        return bridge.read_triangles(obj)

    def run(self, context):
        obj = context.active_object
        messages = []
        if not self.convert_simplex and (bridge.is_simplex(obj) or looks_like_simplex(obj)):
            self.report(
                {"ERROR"},
                f"Cannot convert {obj.name!r}: it is a simplex mesh already (every vertex has "
                "three neighbours), and converting it would make the dual of the dual; use Refresh "
                "to work on it as a simplex mesh, or turn on Convert a Simplex Mesh",
            )
            return {"CANCELLED"}
        with _Progress(context, len(obj.data.polygons), 4) as progress:
            points, triangles, edge_ids = self._read(context, obj)
            progress.step(1)
            if self.repair:
                points, triangles, rep = core.repair_triangles(
                    points,
                    triangles,
                    # off: no weld; 0: relative to the mesh's size; else at least that
                    weld_distance=(self.weld_distance or None) if self.weld else 0.0,
                    fix_winding=self.fix_winding,
                    remove_degenerate=self.remove_degenerate,
                )
                edge_ids = None  # the triangles may have changed: pair edges by sorting
                messages.append(rep.summary())
            simplex, info = core.from_triangles(
                points,
                triangles,
                placement=self.placement,
                edge_ids=edge_ids,
                return_info=True,
                allow_seams=bool(self.repair and rep.split),  # split sheets meet at coincident vertices
            )
            progress.step(2)
            floats, ints = node_attributes(simplex, info, curvature=self.store_curvature)
            # every end is driven by its ring (contour force, curvature held): without it a solve
            # lets an open mesh collapse
            ends = core.end_contour_specs(simplex)
            pts, offsets, face_vertices, _ = core.to_polygons(simplex, copy=False)  # read-only below
            edges, corner_edges = core.to_polygon_edges(simplex)
            progress.step(3)
            # nothing above touched the file; from here on nothing is expected to fail
            mesh = bridge.write_polygons(obj.name + "_simplex", pts, offsets, face_vertices, edges, corner_edges)
            bridge.write_point_attributes(mesh, floats, ints)
            counts = bridge.mark_simplex(mesh, simplex)
            new = bridge.link_object_like(context, obj, obj.name + "_simplex", mesh)
            if ends:
                save_contours(new, ends)
                messages.append(
                    f"{len(ends)} end{'s' if len(ends) > 1 else ''} stored as contours "
                    f"({', '.join('contour.' + k for k in list(ends)[:3])}{', ...' if len(ends) > 3 else ''})"
                    " with their curvature held"
                )
            placed = place_result(context, obj, new, self.original)
            if placed:
                messages.append(placed)
            progress.step(4)
        for m in messages:
            self.report({"INFO"}, m)
        if info.n_unreferenced:  # loose vertices and edges have no triangle: say they were left out
            used = np.zeros(len(points), dtype=bool)
            used[np.asarray(triangles).ravel()] = True
            first = int(np.flatnonzero(~used)[0]) if (~used).any() else -1
            self.report(
                {"WARNING"},
                f"{info.n_unreferenced} vertices of {obj.name!r} are in no face (loose vertices "
                f"or edges; first: vertex {first}) and were left out",
            )
        self.report({"INFO"}, f"{new.name}: {counts_text(counts)}")
        return {"FINISHED"}


@with_properties(triangles_properties())
class OBJECT_OT_simplex_to_triangles(SimplexOperator, bpy.types.Operator):
    """Make a triangle mesh from the active simplex mesh as a new object"""

    bl_idname = "object.simplex_to_triangles"
    bl_label = "Simplex Mesh to Triangles"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot triangulate {obj.name!r}"  # the error report's start (SimplexOperator)

    @classmethod
    def poll(cls, context):
        return poll_mesh_object(cls, context)

    def draw(self, context):
        draw_triangles_options(self.layout, self)

    def run(self, context):
        obj = context.active_object
        with _Progress(context, len(obj.data.vertices), 3) as progress:
            simplex = self.read_simplex(obj)
            progress.step(1)
            if self.method == "FAN":
                verts, tris = core.to_triangles(simplex, centers=self.fan_centers)
            else:
                verts, tris = core.to_triangulation(simplex, centers=self.dual_centers)
            progress.step(2)
            mesh = bridge.write_triangles(obj.name + "_tris", verts, tris)
            new = bridge.link_object_like(context, obj, obj.name + "_tris", mesh)
            progress.step(3)
        self.report({"INFO"}, f"{new.name}: {len(verts)} vertices, {len(tris)} triangles")
        return {"FINISHED"}


class OBJECT_OT_simplex_refresh(SimplexOperator, bpy.types.Operator):
    """Read the active mesh as a simplex mesh: check it, recount it, recompute its node attributes"""

    bl_idname = "object.simplex_refresh"
    bl_label = "Refresh Simplex Mesh"
    bl_options = {"REGISTER", "UNDO"}
    failure = "{obj.name!r} is not a simplex mesh"  # the error report's start (SimplexOperator)

    @classmethod
    def poll(cls, context):
        return poll_mesh_object(cls, context)

    def run(self, context):
        obj = context.active_object
        simplex = self.read_simplex(obj)
        floats, _ = node_attributes(simplex)
        bridge.write_point_attributes(obj.data, floats)
        counts = bridge.mark_simplex(obj.data, simplex)
        self.report({"INFO"}, f"{obj.name}: {counts_text(counts)}")
        return {"FINISHED"}


classes = (OBJECT_OT_simplex_convert, OBJECT_OT_simplex_to_triangles, OBJECT_OT_simplex_refresh)
