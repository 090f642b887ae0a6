"""Contours in Blender: stored on the mesh, edited by operators, honoured by the solver.

Storage (kept in the .blend, follows topology edits through the id maps):

- the mesh custom property ``simplex_contours``, an IDProperty group
  ``name -> {"nodes": [ordered vertex indices], "constraint": "none" |
  "curvature" | "tangent", "angle": radians, "end": bool}``; the order of the
  nodes is the contour's, the order of the names is the order they were added;
- a vertex group ``contour.<name>`` per contour (weight 1 on its nodes), kept
  in sync with ``nodes`` by :func:`save_contours`: it shows the contour in
  Blender and lets the user select it, but the property is the truth (a
  vertex group has no order).

``angle`` means: for ``curvature`` the simplex angle ``phi*`` imposed on the
surface nodes next to the contour (C0 with that curvature); for ``tangent``
the signed angle between the surface's tangent plane and the contour's
normal (C1; :func:`core.tangent_constraint` with ``signed=True``). ``end`` is
True when the contour is the boundary of an end face (a hole).

:func:`contour_solver_hooks` is the one call ``object.simplex_solve`` makes
to honour them (see :func:`install_contour_constraints`).
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, FloatVectorProperty, IntProperty, StringProperty
from mathutils import Vector

from ... import core
from ...core import contours as core_contours
from ...core.contours import order_loop, tangent_angles
from .. import bridge
from ..base import SimplexOperator, poll_simplex_object
from ..props.solver import SOLVER_ATTR, solver_params
from ..store import GROUP_PREFIX, PROP_CONTOURS, contours_to_json, load_contours, load_joints

__all__ = [
    "order_loop",
    "tangent_angles",
    "PROP_CONTOURS",
    "GROUP_PREFIX",
    "CONSTRAINTS",
    "load_contours",
    "save_contours",
    "contour_solver_hooks",
    "install_contour_constraints",
    "object_mode",
    "classes",
]

CONSTRAINTS = core_contours.CONSTRAINTS
CONSTRAINT_ITEMS = [
    ("none", "None", "The contour follows its own force only"),
    ("curvature", "Curvature", "Fix the simplex angle of the surface nodes next to the contour (C0)"),
    ("tangent", "Tangent", "Fix the angle between the surface's tangent plane and the contour's normal (C1)"),
]
TANGENT_BETA = core_contours.TANGENT_BETA
CURVE_BETA = core_contours.CURVE_BETA


# =============================================================================== storage
def save_contours(obj, contours: dict) -> None:
    """Store the contours on the mesh and rewrite their ``contour.<name>`` vertex groups.

    Groups of contours no longer present are removed; other vertex groups are left alone.
    """
    mesh = obj.data
    mesh[PROP_CONTOURS] = contours_to_json(contours)
    n = len(mesh.vertices)
    for vg in list(obj.vertex_groups):
        if vg.name.startswith(GROUP_PREFIX) and vg.name[len(GROUP_PREFIX) :] not in contours:
            obj.vertex_groups.remove(vg)
    for name, spec in contours.items():
        w = np.zeros(n)
        w[np.asarray(spec["nodes"], dtype=np.int64)] = 1.0
        bridge.write_vertex_group(obj, GROUP_PREFIX + name, w)


def contour_list(contours: dict) -> list:
    """The contours as :class:`core.Contour` objects, in order."""
    return [core.Contour(spec["nodes"]) for spec in contours.values()]


# the stored contours' checks and their solver hooks are pure: they live in the core
validate_stored = core_contours.validate_specs


def _is_end(mesh: core.SimplexMesh, nodes) -> bool:
    f = core.enclosed_face(mesh, nodes)
    return bool(f >= 0 and mesh.face_is_end[f])


# =============================================================================== solver
install_contour_constraints = core_contours.install_contours


def contour_solver_hooks(obj, mesh: core.SimplexMesh, solver: core.Solver) -> list:
    """The hook ``object.simplex_solve`` calls: install the object's stored contours (see above)."""
    contours = load_contours(obj)
    if not contours:
        return []
    return install_contour_constraints(mesh, solver, contours)


# =============================================================================== operators
@contextmanager
def object_mode(context, obj):
    """Run a block in Object Mode (edit-mode changes and selection flushed), back to Edit Mode after."""
    was_edit = obj.mode == "EDIT"
    if was_edit:
        with context.temp_override(active_object=obj, object=obj):
            bpy.ops.object.mode_set(mode="OBJECT")
    try:
        yield
    finally:
        if was_edit:
            with context.temp_override(active_object=obj, object=obj):
                bpy.ops.object.mode_set(mode="EDIT")


def parse_nodes(text: str) -> np.ndarray:
    """Node ids from ``"3, 17, 40"`` (the operators' ``nodes`` property, for scripts).

    Raises
    ------
    core.ParameterError
    """
    parts = [p for p in text.replace(",", " ").split() if p]
    try:
        return np.asarray([int(p) for p in parts], dtype=np.int64)
    except ValueError:
        raise core.ParameterError(f"nodes must be integers separated by commas or spaces; got {text!r}") from None


def order_by_angle(points: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Picked nodes ordered by angle about their centroid, in their best-fit plane."""
    q = points[nodes] - points[nodes].mean(axis=0)
    _, _, vt = np.linalg.svd(q, full_matrices=False)
    ang = np.arctan2(q @ vt[1], q @ vt[0])
    return nodes[np.argsort(ang, kind="stable")]


SOURCE_ITEMS = [
    ("LOOP", "Edge Loop", "The selected edges, one closed loop, in loop order"),
    (
        "NODES",
        "Picked Nodes",
        "The selected vertices joined by shortest mesh paths (ordered by angle about their centre)",
    ),
    ("FACE", "Face Boundary", "The boundary of the one selected face"),
]


class OBJECT_OT_simplex_contour_add(SimplexOperator, bpy.types.Operator):
    """Add a contour from the selected edge loop, picked nodes or face (validated)"""

    bl_idname = "object.simplex_contour_add"
    bl_label = "Add Contour"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot add a contour to {obj.name!r}"  # the error report's start (SimplexOperator)

    name: StringProperty(name="Name", default="contour", description="Name of the contour (made unique)")
    source: EnumProperty(
        name="From",
        items=SOURCE_ITEMS,
        default="LOOP",
        description="What the contour is made from: a selected edge loop, nodes or a face",
    )
    nodes: StringProperty(
        name="Nodes",
        default="",
        description="Node ids instead of the selection, e.g. '3, 17, 40' (the loop in order, or the picks in order)",
    )

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context)

    def run(self, context):
        obj = context.active_object
        with object_mode(context, obj):
            simplex = self.read_simplex(obj)
            contours = load_contours(obj)
            nodes = self._nodes(obj, simplex)
            c = core.validate_contour(simplex, nodes, contour_list(contours))
            name = _unique(self.name.strip() or "contour", contours)
            contours[name] = {"nodes": c.nodes, "constraint": "none", "angle": 0.0, "end": _is_end(simplex, c.nodes)}
            save_contours(obj, contours)
        self.report({"INFO"}, f"{obj.name}: contour {name!r} of {len(c)} nodes")
        return {"FINISHED"}

    def _nodes(self, obj, simplex):
        given = parse_nodes(self.nodes) if self.nodes.strip() else None
        if self.source == "NODES":
            picks = given
            if picks is None:
                picks = np.flatnonzero(bridge.read_selection(obj, "VERT"))
                if len(picks) < 2:
                    raise core.ContourError(f"select at least 2 nodes to join; {len(picks)} selected")
                picks = order_by_angle(simplex.points, picks)
            return core.contour_from_nodes(simplex, picks).nodes
        if self.source == "FACE":
            sel = np.flatnonzero(bridge.read_selection(obj, "FACE"))
            if len(sel) != 1:
                raise core.ContourError(f"select exactly one face; {len(sel)} selected")
            f = int(sel[0])
            return simplex.face_vertices[simplex.face_offsets[f] : simplex.face_offsets[f + 1]]
        if given is not None:
            return core.contour_from_loop(simplex, given).nodes
        edges = bridge.read_mesh_arrays(obj).edges[bridge.read_selection(obj, "EDGE")]
        return order_loop(simplex.n_nodes, edges)


def _unique(name, contours):
    if name not in contours:
        return name
    k = 1
    while f"{name}.{k:03d}" in contours:
        k += 1
    return f"{name}.{k:03d}"


def _need_contour(contours, name):
    if name not in contours:
        have = ", ".join(repr(k) for k in contours) or "none"
        raise core.ContourError(f"no contour named {name!r} (contours: {have})")
    return contours[name]


class OBJECT_OT_simplex_contour_remove(SimplexOperator, bpy.types.Operator):
    """Remove a contour (and its vertex group)"""

    bl_idname = "object.simplex_contour_remove"
    bl_label = "Remove Contour"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Contour", default="", description="Name of the stored contour")

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def execute(self, context):
        obj = context.active_object
        try:
            contours = load_contours(obj)
        except core.ContourError as exc:
            # a damaged store: the named entry can still go (that is how the user repairs it)
            group = obj.data.get(PROP_CONTOURS)
            if hasattr(group, "keys") and self.name in group.keys():
                del group[self.name]
                vg = obj.vertex_groups.get(GROUP_PREFIX + self.name)
                if vg is not None:
                    obj.vertex_groups.remove(vg)
                self.report({"INFO"}, f"{obj.name}: damaged contour {self.name!r} removed")
                return {"FINISHED"}
            return self.refuse(exc, "Cannot remove")
        try:
            _need_contour(contours, self.name)
            users = [j["name"] for j in load_joints(obj) if self.name in (j["moving"], j["reference"])]
            if users:
                raise core.ContourError(
                    f"joint {users[0]!r} uses contour {self.name!r}"
                    f"{f' (and {len(users) - 1} more joints)' if len(users) > 1 else ''}: "
                    "remove the joint or edit it onto another contour first"
                )
        except core.SimplexError as exc:
            return self.refuse(exc, "Cannot remove")
        del contours[self.name]
        save_contours(obj, contours)
        self.report({"INFO"}, f"{obj.name}: contour {self.name!r} removed")
        return {"FINISHED"}


class OBJECT_OT_simplex_contour_set_constraint(SimplexOperator, bpy.types.Operator):
    """Set a contour's boundary condition for the solver: none, curvature (C0) or tangent (C1)"""

    bl_idname = "object.simplex_contour_set_constraint"
    bl_label = "Set Contour Constraint"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot constrain contour {op.name!r}"  # the error report's start (SimplexOperator)

    name: StringProperty(name="Contour", default="", description="Name of the stored contour")
    constraint: EnumProperty(
        name="Constraint",
        items=CONSTRAINT_ITEMS,
        default="curvature",
        description="What the surface holds along the contour in a solve",
    )
    angle: FloatProperty(
        name="Angle",
        default=0.0,
        min=-math.pi / 2,
        max=math.pi / 2,
        subtype="ANGLE",
        description="Curvature: the simplex angle of the surface next to the contour; tangent: the signed "
        "angle of the surface's tangent plane from the contour's normal (positive: opens along the normal)",
    )
    use_current: BoolProperty(
        name="Use Current",
        default=False,
        description="Curvature: hold the mean curvature the surface next to the contour has now",
    )
    curvature: FloatProperty(
        name="Mean Curvature",
        default=0.0,
        soft_min=-100.0,
        soft_max=100.0,
        description="Curvature: the mean curvature (1 / length, positive where convex) the surface next to "
        "the contour holds; 0 makes it flat there",
    )

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def invoke(self, context, event):  # acts at once otherwise: choose the constraint first
        return context.window_manager.invoke_props_dialog(self)

    def run(self, context):
        obj = context.active_object
        contours = load_contours(obj)
        spec = _need_contour(contours, self.name)
        angle = float(self.angle)
        simplex = self.read_simplex(obj)
        c = core.validate_contour(simplex, spec["nodes"])
        curvature = None
        if self.constraint == "curvature":
            # held as a mean curvature (sin phi* = r H*, every step): a fixed angle
            # lets the ring's curvature drift as the circumradii change
            _, hs = core.ring_curvature_target(simplex, c, H=None if self.use_current else self.curvature)
            curvature = float(hs[0]) if len(hs) else 0.0
            _, phi = core.curvature_constraint(simplex, c)
            angle = float(phi.mean())  # shown for information
        if self.constraint == "tangent":
            core.tangent_constraint(simplex, c, angle, signed=True)  # the core checks node and angle
        spec["constraint"] = self.constraint
        spec["angle"] = angle
        if curvature is not None:
            spec["curvature"] = curvature
            what = f"mean curvature {curvature:.4g}"
        else:
            spec.pop("curvature", None)
            what = f"{math.degrees(angle):.2f} deg"
        save_contours(obj, contours)
        self.report({"INFO"}, f"{obj.name}: contour {self.name!r} {self.constraint} {what}")
        return {"FINISHED"}


class OBJECT_OT_simplex_contour_move(SimplexOperator, bpy.types.Operator):
    """Move a contour as a whole (translate, rotate about its centre); the surface follows in a later solve"""

    bl_idname = "object.simplex_contour_move"
    bl_label = "Move Contour"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot move contour {op.name!r}"  # the error report's start (SimplexOperator)

    name: StringProperty(name="Contour", default="", description="Name of the stored contour")
    translation: FloatVectorProperty(
        name="Translate",
        size=3,
        default=(0.0, 0.0, 0.0),
        subtype="TRANSLATION",
        description="How far the contour moves (object space)",
    )
    axis: FloatVectorProperty(
        name="Axis",
        size=3,
        default=(0.0, 0.0, 1.0),
        subtype="DIRECTION",
        description="The axis the contour turns about, through its centre",
    )
    angle: FloatProperty(name="Angle", default=0.0, subtype="ANGLE", description="How far the contour turns")
    follow_steps: IntProperty(
        name="Follow Steps",
        default=0,
        min=0,
        soft_max=2000,
        description="Then solve this many steps with the moved contour held (0: leave it to a later Solve)",
    )

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def invoke(self, context, event):  # acts at once otherwise: ask for the move first
        return context.window_manager.invoke_props_dialog(self)

    def run(self, context):
        obj = context.active_object
        if not any(self.translation) and not self.angle and not self.follow_steps:
            self.report({"INFO"}, f"{obj.name}: contour {self.name!r} not moved (Translate and Angle are zero)")
            return {"CANCELLED"}
        contours = load_contours(obj)
        spec = _need_contour(contours, self.name)
        simplex = self.read_simplex(obj)
        c = core.validate_contour(simplex, spec["nodes"])
        R = None
        if self.angle:
            if np.linalg.norm(self.axis) == 0:
                raise core.ParameterError("the rotation axis is the zero vector")
            R = core.rotation_matrix(np.asarray(self.axis), float(self.angle))
        disp = core.rigid_motion(simplex.points, c, rotation=R, translation=np.asarray(self.translation))
        points = simplex.points.copy()
        points[c.nodes] += disp
        if self.follow_steps:
            points = self._follow(obj, simplex, points, c, contours)
        bridge.write_positions(obj, points)
        self.report({"INFO"}, f"{obj.name}: contour {self.name!r} moved")
        return {"FINISHED"}

    def _follow(self, obj, simplex, points, c, contours):
        """A solve from the moved state with the object's settings; the moved contour is nailed."""
        moved = core.SimplexMesh(points, simplex.neighbors, simplex.corner_faces, simplex.face_is_end)
        solver = core.Solver(moved, solver_params(getattr(obj, SOLVER_ATTR)))
        install_contour_constraints(moved, solver, contours)
        solver.nail(c.nodes)
        solver.step(int(self.follow_steps))
        return solver.points


PLANE_AXES = [
    ("X", "X", "Square to the object's X axis"),
    ("Y", "Y", "Square to the object's Y axis"),
    ("Z", "Z", "Square to the object's Z axis"),
    ("VIEW", "View", "Square to the 3D view's direction (needs a 3D viewport)"),
    ("LIMB", "Across the Limb", "Square to the limb at the origin: the principal axis of the nodes within Limb Radius"),
    ("CUSTOM", "Custom", "Square to the Direction below"),
]
PLANE_ORIGINS = [
    ("CURSOR", "3D Cursor", "Through the 3D cursor"),
    ("NODE", "Picked Node", "Through the selected node (exactly one), around the limb it is on"),
    ("SELECTION", "Selection Centre", "Through the centre of the selected nodes"),
]


class OBJECT_OT_simplex_contour_from_plane(SimplexOperator, bpy.types.Operator):
    """Add a contour following a plane section: through the 3D cursor or a picked node, along an axis, the view or across the limb"""  # noqa: E501  (the tooltip: one line)

    bl_idname = "object.simplex_contour_from_plane"
    bl_label = "Contour from Plane"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot add a contour to {obj.name!r}"  # the error report's start (SimplexOperator)

    name: StringProperty(name="Name", default="contour", description="Name of the contour (made unique)")
    origin: EnumProperty(
        name="Through",
        items=PLANE_ORIGINS,
        default="CURSOR",
        description="The point the plane goes through (the loop nearest it is taken)",
    )
    axis: EnumProperty(
        name="Normal",
        items=PLANE_AXES,
        default="LIMB",
        description="The plane's normal: an axis, the view, across the limb, or a direction given",
    )
    direction: FloatVectorProperty(
        name="Direction",
        default=(0.0, 0.0, 1.0),
        size=3,
        description="The plane's normal when Normal is Custom (object space)",
    )
    limb_radius: FloatProperty(
        name="Limb Radius",
        default=0.0,
        min=0.0,
        description="Across the Limb: the nodes within this distance of the origin give "
        "the limb's direction (0: ten mean edge lengths)",
    )

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context)

    def run(self, context):
        obj = context.active_object
        with object_mode(context, obj):
            simplex = self.read_simplex(obj)
            contours = load_contours(obj)
            origin, node = self._origin(context, obj, simplex)
            normal = self._normal(context, obj, simplex, origin, node)
            c = core.contour_from_plane(simplex, origin, normal, near=origin)
            c = core.validate_contour(simplex, c.nodes, contour_list(contours))
            name = _unique(self.name.strip() or "contour", contours)
            contours[name] = {"nodes": c.nodes, "constraint": "none", "angle": 0.0, "end": _is_end(simplex, c.nodes)}
            save_contours(obj, contours)
        self.report({"INFO"}, f"{obj.name}: contour {name!r} of {len(c)} nodes")
        return {"FINISHED"}

    def _origin(self, context, obj, simplex):
        if self.origin == "CURSOR":
            inv = np.asarray(obj.matrix_world.inverted(), dtype=np.float64)
            c = np.asarray(context.scene.cursor.location, dtype=np.float64)
            return inv[:3, :3] @ c + inv[:3, 3], None
        sel = np.flatnonzero(bridge.read_selection(obj, "VERT"))
        if self.origin == "NODE":
            if len(sel) != 1:
                raise core.ContourError(f"select exactly one node to go through; {len(sel)} selected")
            return simplex.points[sel[0]], int(sel[0])
        if not len(sel):
            raise core.ContourError("select the nodes whose centre the plane goes through; none selected")
        centre = simplex.points[sel].mean(axis=0)
        return centre, int(sel[np.argmin(np.linalg.norm(simplex.points[sel] - centre, axis=1))])

    def _normal(self, context, obj, simplex, origin, node):
        if self.axis in ("X", "Y", "Z"):
            return np.eye(3)["XYZ".index(self.axis)]
        if self.axis == "CUSTOM":
            return np.asarray(self.direction, dtype=np.float64)
        if self.axis == "VIEW":
            rv3d = getattr(context, "region_data", None)
            if rv3d is None or not hasattr(rv3d, "view_rotation"):
                raise core.ParameterError("no 3D view to take the direction from: pick an axis or Custom")

            d = rv3d.view_rotation @ Vector((0.0, 0.0, -1.0))
            return np.asarray(obj.matrix_world.to_3x3().inverted() @ d, dtype=np.float64)
        if node is None:
            node = int(np.argmin(np.linalg.norm(simplex.points - origin, axis=1)))
        radius = self.limb_radius
        if radius <= 0:
            e = simplex.edges
            radius = 10.0 * float(np.linalg.norm(simplex.points[e[:, 0]] - simplex.points[e[:, 1]], axis=1).mean())
        return core_contours.limb_direction(simplex, node, radius)


class OBJECT_OT_simplex_contour_from_band(SimplexOperator, bpy.types.Operator):
    """Add the boundary loops of the selected faces as contours (a band of faces gives two: <name>.a and <name>.b)"""

    bl_idname = "object.simplex_contour_from_band"
    bl_label = "Contours from Face Band"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot add contours to {obj.name!r}"  # the error report's start (SimplexOperator)

    name: StringProperty(name="Name", default="band", description="Base name of the contours (made unique)")

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context)

    def run(self, context):
        obj = context.active_object
        with object_mode(context, obj):
            simplex = self.read_simplex(obj)
            contours = load_contours(obj)
            rims = core_contours.face_band_boundaries(simplex, bridge.read_selection(obj, "FACE"))
            rims = core.validate_contours(simplex, contour_list(contours) + [r.nodes for r in rims])[len(contours) :]
            names = []
            for k, c in enumerate(rims):
                name = _unique(f"{self.name.strip() or 'band'}.{'abcdefghijklmnopqrstuvwxyz'[k % 26]}", contours)
                contours[name] = {
                    "nodes": c.nodes,
                    "constraint": "none",
                    "angle": 0.0,
                    "end": _is_end(simplex, c.nodes),
                }
                names.append(name)
            save_contours(obj, contours)
        self.report(
            {"INFO"},
            f"{obj.name}: {len(names)} contour(s) {', '.join(repr(n) for n in names)} "
            f"({', '.join(str(len(c)) for c in rims)} nodes)",
        )
        return {"FINISHED"}


def draw_contour_tools(layout, context) -> None:
    """The contour-making buttons (for a Contours or Joints panel)."""
    col = layout.column(align=True)
    col.operator(OBJECT_OT_simplex_contour_add.bl_idname, icon="ADD")
    col.operator(OBJECT_OT_simplex_contour_from_plane.bl_idname, icon="MESH_PLANE")
    col.operator(OBJECT_OT_simplex_contour_from_band.bl_idname, icon="MOD_EDGESPLIT")


classes = (
    OBJECT_OT_simplex_contour_add,
    OBJECT_OT_simplex_contour_remove,
    OBJECT_OT_simplex_contour_set_constraint,
    OBJECT_OT_simplex_contour_move,
    OBJECT_OT_simplex_contour_from_plane,
    OBJECT_OT_simplex_contour_from_band,
)
