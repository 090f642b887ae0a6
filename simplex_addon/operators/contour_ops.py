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

from .. import core
from ..core import contours as core_contours
from . import bridge

__all__ = [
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

PROP_CONTOURS = "simplex_contours"  # IDProperty group on the Mesh
GROUP_PREFIX = "contour."  # vertex group of each contour: contour.<name>
CONSTRAINTS = core_contours.CONSTRAINTS
CONSTRAINT_ITEMS = [
    ("none", "None", "The contour follows its own force only"),
    ("curvature", "Curvature", "Fix the simplex angle of the surface nodes next to the contour (C0)"),
    ("tangent", "Tangent", "Fix the angle between the surface's tangent plane and the contour's normal (C1)"),
]
TANGENT_BETA = core_contours.TANGENT_BETA
CURVE_BETA = core_contours.CURVE_BETA


# =============================================================================== storage
def load_contours(obj_or_mesh) -> dict:
    """The stored contours: ``name -> {"nodes": (l,) int32, "constraint", "angle", "end", ...}`` in order.

    Extra keys (e.g. ``"curve"``, a control curve as a flat float list) are kept.

    Raises
    ------
    core.ContourError
        Stored data that does not validate (a wrong type, a node out of range), naming the contour.
    """
    mesh = getattr(obj_or_mesh, "data", obj_or_mesh)
    group = mesh.get(PROP_CONTOURS)
    if group is None:
        return {}
    def damaged(what):
        return core.ContourError(f"{mesh.name!r}: the stored contours ({PROP_CONTOURS!r}) are damaged: {what}; "
                                 "remove the property or the contour")

    try:
        raw = group.to_dict() if hasattr(group, "to_dict") else dict(group)
    except (TypeError, ValueError):
        raise damaged(f"a {type(group).__name__}, not a group of contours") from None
    out = {}
    n = len(mesh.vertices)
    for name, spec in raw.items():
        if not hasattr(spec, "keys"):
            raise damaged(f"contour {name!r} is a {type(spec).__name__}")
        d = dict(spec)
        try:
            nodes = np.asarray(d.get("nodes", []))
            if nodes.ndim != 1 or (nodes.size and nodes.dtype.kind not in "iu"):
                raise ValueError
            d["nodes"] = nodes.astype(np.int32)
            d["angle"] = float(d.get("angle", 0.0))
        except (TypeError, ValueError):
            raise damaged(f"contour {name!r} has nodes or an angle that are not numbers") from None
        if len(d["nodes"]) and (d["nodes"].min() < 0 or d["nodes"].max() >= n):
            raise damaged(f"contour {name!r} names node {int(d['nodes'].max())} of {n}")
        d.setdefault("constraint", "none")
        if d["constraint"] not in CONSTRAINTS:
            raise damaged(f"contour {name!r} has an unknown constraint {d['constraint']!r}")
        d["end"] = bool(d.get("end", False))
        out[name] = d
    return out


def contours_to_json(contours: dict) -> dict:
    """Plain-JSON copy of a contour dict (for the transformation log's snapshots)."""
    out = {}
    for name, spec in contours.items():
        d = {k: v for k, v in spec.items() if k != "nodes"}
        d["nodes"] = [int(x) for x in np.asarray(spec["nodes"]).tolist()]
        if "curve" in d:
            d["curve"] = [float(x) for x in np.asarray(d["curve"]).ravel().tolist()]
        out[name] = d
    return out


def save_contours(obj, contours: dict) -> None:
    """Store the contours on the mesh and rewrite their ``contour.<name>`` vertex groups.

    Groups of contours no longer present are removed; other vertex groups are left alone.
    """
    mesh = obj.data
    mesh[PROP_CONTOURS] = contours_to_json(contours)
    n = len(mesh.vertices)
    for vg in list(obj.vertex_groups):
        if vg.name.startswith(GROUP_PREFIX) and vg.name[len(GROUP_PREFIX):] not in contours:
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


def tangent_angles(mesh: core.SimplexMesh, nodes, points=None) -> np.ndarray:
    """Measured signed tangent angle (radians) at every contour node, the quantity the tangent constraint sets."""
    p = np.asarray(mesh.points if points is None else points, dtype=np.float64)
    c = np.asarray(nodes, dtype=np.int64)
    tc = core.tangent_constraint(mesh, c, 0.0, points=p, signed=True)
    g = core_contours.contour_geometry(p, c)
    b = g.axis
    t = g.tangent - np.outer(g.tangent @ b, b)
    t /= np.linalg.norm(t, axis=1)[:, None]
    nc = np.cross(t, b)
    d = p[tc.surface_nodes] - p[c]
    d = d - np.einsum("ij,ij->i", d, t)[:, None] * t
    sb = np.where(d @ b < 0, -1.0, 1.0)
    return np.arctan2(sb * np.einsum("ij,ij->i", d, nc), np.abs(d @ b))


# =============================================================================== operators
def poll_simplex_object(cls, context, edit_ok: bool = True) -> bool:
    """An active simplex-mesh object in Object Mode (or Edit Mode when ``edit_ok``)."""
    obj = context.active_object
    if obj is None:
        cls.poll_message_set("No active object: select a simplex mesh")
        return False
    if obj.type != "MESH":
        cls.poll_message_set(f"Active object {obj.name!r} is a {obj.type.lower()}, not a mesh")
        return False
    modes = ("OBJECT", "EDIT_MESH") if edit_ok else ("OBJECT",)
    if context.mode not in modes:
        cls.poll_message_set("Switch to Object Mode" + (" or Edit Mode" if edit_ok else "") + " first")
        return False
    if not bridge.is_simplex(obj):
        cls.poll_message_set(f"{obj.name!r} is not a simplex mesh: convert it first")
        return False
    return True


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


def order_loop(n_vertices: int, edges: np.ndarray) -> np.ndarray:
    """The vertices of selected edges that form one closed loop, in loop order.

    Parameters
    ----------
    edges : (e, 2) int
        The selected edges.

    Raises
    ------
    core.ContourError
        Fewer than 3 edges, a vertex with other than two selected edges, or several loops.
    """
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if len(e) < 3:
        raise core.ContourError(f"select a closed edge loop: {len(e)} edges selected, at least 3 needed")
    deg = np.bincount(e.ravel(), minlength=n_vertices)
    bad = np.flatnonzero((deg != 0) & (deg != 2))
    if len(bad):
        raise core.ContourError(
            f"the selected edges are not one closed loop: {len(bad)} vertices have {int(deg[bad[0]])} selected "
            f"edges instead of 2 (first: vertex {int(bad[0])})"
        )
    # each loop vertex has two partners: walk them (a loop of l vertices, l steps)
    half = np.concatenate([e, e[:, ::-1]])
    half = half[np.argsort(half[:, 0], kind="stable")]
    verts = half[0::2, 0]
    partners = half[:, 1].reshape(-1, 2)
    slot = np.full(n_vertices, -1, dtype=np.int64)
    slot[verts] = np.arange(len(verts))
    loop = [int(verts[0])]
    prev, cur = -1, int(verts[0])
    for _ in range(len(verts)):
        a, b = partners[slot[cur]]
        nxt = int(b if a == prev else a)
        if nxt == loop[0]:
            break
        loop.append(nxt)
        prev, cur = cur, nxt
    if len(loop) != len(verts):
        raise core.ContourError(
            f"the selected edges form several loops: one has {len(loop)} of the {len(verts)} selected vertices"
        )
    return np.asarray(loop, dtype=np.int64)


def order_by_angle(points: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Picked nodes ordered by angle about their centroid, in their best-fit plane."""
    q = points[nodes] - points[nodes].mean(axis=0)
    _, _, vt = np.linalg.svd(q, full_matrices=False)
    ang = np.arctan2(q @ vt[1], q @ vt[0])
    return nodes[np.argsort(ang, kind="stable")]


SOURCE_ITEMS = [
    ("LOOP", "Edge Loop", "The selected edges, one closed loop, in loop order"),
    ("NODES", "Picked Nodes", "The selected vertices joined by shortest mesh paths (ordered by angle about their centre)"),
    ("FACE", "Face Boundary", "The boundary of the one selected face"),
]


class OBJECT_OT_simplex_contour_add(bpy.types.Operator):
    """Add a contour from the selected edge loop, picked nodes or face (validated)"""

    bl_idname = "object.simplex_contour_add"
    bl_label = "Add Contour"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Name", default="contour", description="Name of the contour (made unique)")
    source: EnumProperty(name="From", items=SOURCE_ITEMS, default="LOOP",
                         description="What the contour is made from: a selected edge loop, nodes or a face")
    nodes: StringProperty(
        name="Nodes", default="",
        description="Node ids instead of the selection, e.g. '3, 17, 40' (the loop in order, or the picks in order)",
    )

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context)

    def execute(self, context):
        obj = context.active_object
        with object_mode(context, obj):
            try:
                simplex = bridge.read_simplex_mesh(obj)
                contours = load_contours(obj)
                nodes = self._nodes(obj, simplex)
                c = core.validate_contour(simplex, nodes, contour_list(contours))
            except core.SimplexError as exc:
                self.report({"ERROR"}, f"Cannot add a contour to {obj.name!r}: {exc}")
                return {"CANCELLED"}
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
            return simplex.face_vertices[simplex.face_offsets[f]:simplex.face_offsets[f + 1]]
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


class OBJECT_OT_simplex_contour_remove(bpy.types.Operator):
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
            self.report({"ERROR"}, f"Cannot remove: {exc}")
            return {"CANCELLED"}
        try:
            _need_contour(contours, self.name)
            from .joint_ops import load_joints  # (joint_ops imports this module)

            users = [j["name"] for j in load_joints(obj) if self.name in (j["moving"], j["reference"])]
            if users:
                raise core.ContourError(f"joint {users[0]!r} uses contour {self.name!r}"
                                        f"{f' (and {len(users) - 1} more joints)' if len(users) > 1 else ''}: "
                                        "remove the joint or edit it onto another contour first")
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot remove: {exc}")
            return {"CANCELLED"}
        del contours[self.name]
        save_contours(obj, contours)
        self.report({"INFO"}, f"{obj.name}: contour {self.name!r} removed")
        return {"FINISHED"}


class OBJECT_OT_simplex_contour_set_constraint(bpy.types.Operator):
    """Set a contour's boundary condition for the solver: none, curvature (C0) or tangent (C1)"""

    bl_idname = "object.simplex_contour_set_constraint"
    bl_label = "Set Contour Constraint"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Contour", default="", description="Name of the stored contour")
    constraint: EnumProperty(name="Constraint", items=CONSTRAINT_ITEMS, default="curvature",
                             description="What the surface holds along the contour in a solve")
    angle: FloatProperty(
        name="Angle", default=0.0, min=-math.pi / 2, max=math.pi / 2, subtype="ANGLE",
        description="Curvature: the simplex angle of the surface next to the contour; tangent: the signed "
        "angle of the surface's tangent plane from the contour's normal (positive: opens along the normal)",
    )
    use_current: BoolProperty(
        name="Use Current", default=False,
        description="Curvature: hold the mean curvature the surface next to the contour has now",
    )
    curvature: FloatProperty(
        name="Mean Curvature", default=0.0, soft_min=-100.0, soft_max=100.0,
        description="Curvature: the mean curvature (1 / length, positive where convex) the surface next to "
        "the contour holds; 0 makes it flat there",
    )

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def invoke(self, context, event):  # acts at once otherwise: choose the constraint first
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        obj = context.active_object
        try:
            contours = load_contours(obj)
            spec = _need_contour(contours, self.name)
            angle = float(self.angle)
            simplex = bridge.read_simplex_mesh(obj)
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
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot constrain contour {self.name!r}: {exc}")
            return {"CANCELLED"}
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


class OBJECT_OT_simplex_contour_move(bpy.types.Operator):
    """Move a contour as a whole (translate, rotate about its centre); the surface follows in a later solve"""

    bl_idname = "object.simplex_contour_move"
    bl_label = "Move Contour"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Contour", default="", description="Name of the stored contour")
    translation: FloatVectorProperty(name="Translate", size=3, default=(0.0, 0.0, 0.0), subtype="TRANSLATION",
                                     description="How far the contour moves (object space)")
    axis: FloatVectorProperty(name="Axis", size=3, default=(0.0, 0.0, 1.0), subtype="DIRECTION",
                              description="The axis the contour turns about, through its centre")
    angle: FloatProperty(name="Angle", default=0.0, subtype="ANGLE", description="How far the contour turns")
    follow_steps: IntProperty(
        name="Follow Steps", default=0, min=0, soft_max=2000,
        description="Then solve this many steps with the moved contour held (0: leave it to a later Solve)",
    )

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def invoke(self, context, event):  # acts at once otherwise: ask for the move first
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        obj = context.active_object
        if not any(self.translation) and not self.angle and not self.follow_steps:
            self.report({"INFO"}, f"{obj.name}: contour {self.name!r} not moved (Translate and Angle are zero)")
            return {"CANCELLED"}
        try:
            contours = load_contours(obj)
            spec = _need_contour(contours, self.name)
            simplex = bridge.read_simplex_mesh(obj)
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
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot move contour {self.name!r}: {exc}")
            return {"CANCELLED"}
        bridge.write_positions(obj, points)
        self.report({"INFO"}, f"{obj.name}: contour {self.name!r} moved")
        return {"FINISHED"}

    def _follow(self, obj, simplex, points, c, contours):
        """A solve from the moved state with the object's settings; the moved contour is nailed."""
        from .solve_ops import solver_params
        from .solve_settings import SOLVER_ATTR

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


class OBJECT_OT_simplex_contour_from_plane(bpy.types.Operator):
    """Add a contour following a plane section: through the 3D cursor or a picked node, along an axis, the view or across the limb"""

    bl_idname = "object.simplex_contour_from_plane"
    bl_label = "Contour from Plane"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Name", default="contour", description="Name of the contour (made unique)")
    origin: EnumProperty(name="Through", items=PLANE_ORIGINS, default="CURSOR",
                         description="The point the plane goes through (the loop nearest it is taken)")
    axis: EnumProperty(name="Normal", items=PLANE_AXES, default="LIMB",
                       description="The plane's normal: an axis, the view, across the limb, or a direction given")
    direction: FloatVectorProperty(name="Direction", default=(0.0, 0.0, 1.0), size=3,
                                   description="The plane's normal when Normal is Custom (object space)")
    limb_radius: FloatProperty(name="Limb Radius", default=0.0, min=0.0,
                               description="Across the Limb: the nodes within this distance of the origin give "
                                           "the limb's direction (0: ten mean edge lengths)")

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context)

    def execute(self, context):
        obj = context.active_object
        with object_mode(context, obj):
            try:
                simplex = bridge.read_simplex_mesh(obj)
                contours = load_contours(obj)
                origin, node = self._origin(context, obj, simplex)
                normal = self._normal(context, obj, simplex, origin, node)
                c = core.contour_from_plane(simplex, origin, normal, near=origin)
                c = core.validate_contour(simplex, c.nodes, contour_list(contours))
            except core.SimplexError as exc:
                self.report({"ERROR"}, f"Cannot add a contour to {obj.name!r}: {exc}")
                return {"CANCELLED"}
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
            from mathutils import Vector

            d = rv3d.view_rotation @ Vector((0.0, 0.0, -1.0))
            return np.asarray(obj.matrix_world.to_3x3().inverted() @ d, dtype=np.float64)
        if node is None:
            node = int(np.argmin(np.linalg.norm(simplex.points - origin, axis=1)))
        radius = self.limb_radius
        if radius <= 0:
            e = simplex.edges
            radius = 10.0 * float(np.linalg.norm(simplex.points[e[:, 0]] - simplex.points[e[:, 1]], axis=1).mean())
        return core_contours.limb_direction(simplex, node, radius)


class OBJECT_OT_simplex_contour_from_band(bpy.types.Operator):
    """Add the boundary loops of the selected faces as contours (a band of faces gives two: <name>.a and <name>.b)"""

    bl_idname = "object.simplex_contour_from_band"
    bl_label = "Contours from Face Band"
    bl_options = {"REGISTER", "UNDO"}

    name: StringProperty(name="Name", default="band", description="Base name of the contours (made unique)")

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context)

    def execute(self, context):
        obj = context.active_object
        with object_mode(context, obj):
            try:
                simplex = bridge.read_simplex_mesh(obj)
                contours = load_contours(obj)
                rims = core_contours.face_band_boundaries(simplex, bridge.read_selection(obj, "FACE"))
                rims = core.validate_contours(simplex, contour_list(contours) + [r.nodes for r in rims])[len(contours):]
            except core.SimplexError as exc:
                self.report({"ERROR"}, f"Cannot add contours to {obj.name!r}: {exc}")
                return {"CANCELLED"}
            names = []
            for k, c in enumerate(rims):
                name = _unique(f"{self.name.strip() or 'band'}.{'abcdefghijklmnopqrstuvwxyz'[k % 26]}", contours)
                contours[name] = {"nodes": c.nodes, "constraint": "none", "angle": 0.0,
                                  "end": _is_end(simplex, c.nodes)}
                names.append(name)
            save_contours(obj, contours)
        self.report({"INFO"}, f"{obj.name}: {len(names)} contour(s) {', '.join(repr(n) for n in names)} "
                              f"({', '.join(str(len(c)) for c in rims)} nodes)")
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
