"""Topology operators in Blender (T3..T6, adaptive refinement) with a transformation log.

Every operator reads the mesh through :mod:`.bridge`, edits it with a
:class:`core.MeshEditor`, and rewrites the same Mesh data-block in place
(:func:`bridge.rewrite_simplex_mesh`): the object, its transform and
materials stay; point and face attributes (the rest shape included) and the
vertex groups are carried through the edit's :class:`core.IdMap` (created
nodes get the mean of their neighbours' values, or the first neighbour's for
integers and flags; created faces get 0); contours are remapped
(:meth:`core.Contour.remap`) and their nodes are locked against T1/T2 while
the edit runs. Edge- and corner-domain attributes (UV maps, face-corner
colours) cannot follow a topology change and are dropped, with a warning.

The log (kept in the .blend)
----------------------------
- ``mesh["simplex_log"]``: a JSON string ``{"format": "simplex-log",
  "groups": [{"label", "transformation", "contours"}], "n_node_ids",
  "n_face_ids", "end_faces", "signature", "start"}``. A group is one operator
  run; ``transformation`` is :meth:`core.Transformation.to_json`'s document
  (editor ids); ``contours`` the contours before it (undo puts them back).
- INT attributes ``simplex_node_id`` (POINT) and ``simplex_face_id`` (FACE):
  the editor id of every vertex and polygon, so the recorded ids still name
  the right elements after compaction; ``end_faces`` gives the ids of the
  ends (they have no polygon), keyed by their smallest vertex and its
  successor.
- ``signature`` is :func:`bridge.mesh_signature` after the last logged edit:
  a mesh edited by other means has a stale log. A new edit then starts a new
  log (with a warning); undo and replay refuse.

``object.simplex_log_undo`` applies the inverse of the last group and drops
it; ``object.simplex_log_replay`` applies the active object's whole log to
the other selected objects (recorded there as one group).
"""

from __future__ import annotations

import json

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from .. import core
from . import bridge
from .contour_ops import (
    GROUP_PREFIX,
    contours_to_json,
    load_contours,
    object_mode,
    poll_simplex_object,
    save_contours,
    validate_stored,
)

__all__ = [
    "PROP_LOG",
    "ATTR_NODE_ID",
    "ATTR_FACE_ID",
    "LogError",
    "load_log",
    "log_groups",
    "fill_created",
    "classes",
]

PROP_LOG = "simplex_log"  # string custom property on the Mesh (JSON)
ATTR_NODE_ID = "simplex_node_id"  # INT, POINT: editor id of every node
ATTR_FACE_ID = "simplex_face_id"  # INT, FACE: editor id of every polygon
_FORMAT = "simplex-log"
_VERSION = 1


class LogError(core.SimplexError):
    """The transformation log cannot be used on this mesh (missing, stale, damaged)."""


# =============================================================================== log state
def load_log(obj_or_mesh):
    """The stored log as a dict, or None. Raises LogError if it is not a log document."""
    mesh = getattr(obj_or_mesh, "data", obj_or_mesh)
    text = mesh.get(PROP_LOG)
    if text is None:
        return None
    try:
        doc = json.loads(text)
    except (TypeError, json.JSONDecodeError) as exc:
        raise LogError(f"{mesh.name!r}: the transformation log is not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
        raise LogError(f"{mesh.name!r}: {PROP_LOG!r} is not a transformation log")
    return doc


def log_groups(obj_or_mesh) -> list:
    """Labels of the logged operator runs, oldest first ([] without a log)."""
    try:
        doc = load_log(obj_or_mesh)
    except LogError:
        return []
    return [g["label"] for g in doc["groups"]] if doc else []


def _end_keys(mesh: core.SimplexMesh):
    """(smallest node, its successor) of every end face, and the end faces (a few: Python is fine)."""
    ends = np.flatnonzero(mesh.face_is_end)
    off, fv = mesh.face_offsets, mesh.face_vertices
    keys = []
    for f in ends:
        ring = fv[off[f]:off[f + 1]]
        k = int(np.argmin(ring))
        keys.append((int(ring[k]), int(ring[(k + 1) % len(ring)])))
    return keys, ends


def check_log_fresh(obj) -> dict:
    """The object's log, checked against the mesh's signature (before the mesh is even read).

    Raises
    ------
    LogError
        No log, or the mesh was edited by other means since its last logged step.
    """
    doc = load_log(obj)
    if not doc or not doc["groups"]:
        raise LogError(f"{obj.name!r} has no logged topology steps")
    sig = tuple(int(x) for x in doc.get("signature", ()))
    now = bridge.mesh_signature(obj.data)
    if sig != now:
        raise LogError(
            f"{obj.name!r} was edited since its last logged operation (the log expects {sig[0] if sig else '?'} "
            f"vertices and {sig[2] if sig else '?'} faces, the mesh has {now[0]} and {now[2]}): its log of "
            f"{len(doc['groups'])} steps no longer applies"
        )
    return doc


class EditorState:
    """Editor ids of a Blender simplex mesh: from its log, or fresh (its own indices)."""

    def __init__(self, simplex, node_ids, face_ids, n_node_ids, n_face_ids, doc, reset_reason=""):
        self.simplex = simplex
        self.node_ids = node_ids
        self.face_ids = face_ids
        self.n_node_ids = n_node_ids
        self.n_face_ids = n_face_ids
        self.doc = doc
        self.reset_reason = reset_reason

    def editor(self) -> core.MeshEditor:
        ed = core.MeshEditor(self.simplex, node_ids=self.node_ids, face_ids=self.face_ids)
        ed._reserve(self.n_node_ids, self.n_face_ids)  # dead ids the log may resurrect stay reserved
        return ed


def _fresh_doc(simplex):
    return {"format": _FORMAT, "version": _VERSION, "groups": [], "n_node_ids": 0, "n_face_ids": 0,
            "end_faces": [], "signature": [], "start": {"nodes": simplex.n_nodes, "faces": simplex.n_faces}}


def editor_state(obj, simplex, strict: bool) -> EditorState:
    """The editor ids of the object's mesh.

    Parameters
    ----------
    strict : bool
        Raise LogError when the log is stale (undo, replay); otherwise start
        a new log and say why in ``reset_reason`` (new edits).
    """
    mesh = obj.data
    n, nf = simplex.n_nodes, simplex.n_faces
    fresh = EditorState(simplex, np.arange(n, dtype=np.int32), np.arange(nf, dtype=np.int32), n, nf,
                        _fresh_doc(simplex))
    try:
        doc = load_log(mesh)
        if doc is None or not doc["groups"]:
            return fresh
        check_log_fresh(obj)
        node_ids = bridge.read_point_attribute(mesh, ATTR_NODE_ID)
        poly_ids = bridge.read_face_ints(mesh, ATTR_FACE_ID)
        if node_ids is None or poly_ids is None:
            raise LogError(f"{obj.name!r}: the log's id attributes {ATTR_NODE_ID!r}/{ATTR_FACE_ID!r} are missing")
        keys, ends = _end_keys(simplex)
        stored = {(int(a), int(b)): int(f) for a, b, f in doc["end_faces"]}
        missing = [k for k in keys if k not in stored]
        if missing or len(stored) != len(keys):
            raise LogError(f"{obj.name!r}: the log knows {len(stored)} ends, the mesh has {len(keys)}")
        face_ids = np.empty(nf, dtype=np.int32)
        face_ids[: len(poly_ids)] = poly_ids
        face_ids[ends] = [stored[k] for k in keys]
        if len(np.unique(node_ids)) != n or len(np.unique(face_ids)) != nf:
            raise LogError(f"{obj.name!r}: the log's node or face ids repeat (the mesh was edited)")
        return EditorState(simplex, node_ids.astype(np.int32), face_ids, int(doc["n_node_ids"]),
                           int(doc["n_face_ids"]), doc)
    except LogError as exc:
        if strict:
            raise
        fresh.reset_reason = str(exc)
        return fresh


# =============================================================================== carrying data
def fill_created(values, known, neighbors, mean: bool = True, max_rounds: int = 16):
    """Give created nodes values from their neighbours (vectorised rounds, no loop over nodes).

    Each round, every unknown node with known neighbours takes their mean
    (``mean``) or the first known neighbour's value; nodes with no known
    neighbour wait for the next round. Values left after ``max_rounds`` stay.

    Parameters
    ----------
    values : (n, w) array
    known : (n,) bool
    neighbors : (n, 3) int
    """
    v = np.array(values, copy=True)
    known = np.array(known, dtype=bool, copy=True)
    nb = np.asarray(neighbors, dtype=np.int64)
    for _ in range(max_rounds):
        todo = np.flatnonzero(~known)
        if not len(todo):
            break
        kn = known[nb[todo]]  # (t, 3)
        ok = kn.any(axis=1)
        if not ok.any():
            break
        rows, cnt = todo[ok], kn[ok]
        vals = v[nb[rows]]  # (r, 3, w)
        if mean:
            w = cnt[..., None].astype(np.float64)
            v[rows] = ((vals * w).sum(axis=1) / w.sum(axis=1)).astype(v.dtype)
        else:
            v[rows] = vals[np.arange(len(rows)), np.argmax(cnt, axis=1)]
        known[rows] = True
    return v


def _carry_points(values, idm, neighbors, dtype_is_float):
    v = values.reshape(len(values), -1)
    out = idm.carry(v, fill=0)
    return fill_created(out, idm.node_new_to_old >= 0, neighbors, mean=dtype_is_float)


def write_state(obj, old: core.SimplexMesh, out: core.SimplexMesh, idm: core.IdMap, contours: dict, doc: dict) -> list:
    """Rewrite the object's mesh as ``out``: geometry, carried data, contours, ids and log.

    Returns
    -------
    list of str
        Names of attributes that could not be carried (edge/corner domain).
    """
    mesh = obj.data
    points, _ = bridge.read_attributes(mesh, "POINT", skip=(ATTR_NODE_ID,))
    faces, _ = bridge.read_attributes(mesh, "FACE", skip=(ATTR_FACE_ID,))
    dropped = bridge.user_attribute_names(mesh)
    names, weights = bridge.read_vertex_groups(obj)
    had_rest = mesh.get(bridge.PROP_REST) is not None
    n_poly_old = len(mesh.polygons)
    # carry, before the geometry is cleared
    nb = out.neighbors
    new_points = [(a, _carry_points(a.values, idm, nb, a.data_type.startswith("FLOAT"))) for a in points]
    new_weights = _carry_points(weights, idm, nb, True) if names else weights
    face_ids_of_polys = None
    new_faces = []
    for a in faces:
        # old simplex faces: polygons first, then ends (bridge.read_simplex_mesh)
        old_vals = np.zeros((old.n_faces,) + a.values.shape[1:], dtype=a.values.dtype)
        old_vals[:n_poly_old] = a.values
        f_out = np.zeros((out.n_faces,) + a.values.shape[1:], dtype=a.values.dtype)
        keep = idm.face_new_to_old >= 0
        f_out[keep] = old_vals[idm.face_new_to_old[keep]]
        new_faces.append((a, f_out))
    # ---- write
    face_ids_of_polys = bridge.rewrite_simplex_mesh(obj, out)
    for a, vals in new_points:
        bridge.write_attribute(mesh, a.name, "POINT", a.data_type, vals)
    for a, vals in new_faces:
        bridge.write_attribute(mesh, a.name, "FACE", a.data_type, vals[face_ids_of_polys])
    keep_groups = [k for k, nm in enumerate(names) if not nm.startswith(GROUP_PREFIX)]
    bridge.write_vertex_groups(obj, [names[k] for k in keep_groups], new_weights[:, keep_groups])
    save_contours(obj, contours)
    if had_rest:
        mesh[bridge.PROP_REST] = {"signature": list(bridge.mesh_signature(mesh))}
    if mesh.attributes.get(bridge.ATTR_PHI) is not None:
        geo = core.local_geometry(out.points, out.neighbors)
        bridge.write_point_attributes(mesh, {bridge.ATTR_PHI: geo.phi, bridge.ATTR_MEAN_CURVATURE: geo.mean_curvature})
    if doc["groups"]:
        bridge.write_point_attributes(mesh, int_attrs={ATTR_NODE_ID: idm.node_ids})
        bridge.write_attribute(mesh, ATTR_FACE_ID, "FACE", "INT", idm.face_ids[face_ids_of_polys])
        keys, ends = _end_keys(out)
        doc["end_faces"] = [[a, b, int(idm.face_ids[f])] for (a, b), f in zip(keys, ends)]
        doc["n_node_ids"] = int(idm.n_node_ids)
        doc["n_face_ids"] = int(idm.n_face_ids)
        doc["signature"] = list(bridge.mesh_signature(mesh))
        mesh[PROP_LOG] = json.dumps(doc)
    else:
        # nothing recorded refers to ids any more: the mesh's own indices are the ids again
        for nm in (ATTR_NODE_ID, ATTR_FACE_ID):
            attr = mesh.attributes.get(nm)
            if attr is not None:
                mesh.attributes.remove(attr)
        if PROP_LOG in mesh:
            del mesh[PROP_LOG]
    bridge.mark_simplex(mesh, out)
    return dropped


def remap_contours(contours: dict, idm: core.IdMap, out: core.SimplexMesh) -> dict:
    """Contours after an edit (node indices through the id map), validated on the new mesh.

    Raises
    ------
    core.TopologyError
        A contour lost a node or is no longer a closed path (naming it).
    """
    new = {}
    for name, spec in contours.items():
        d = dict(spec)
        try:
            d["nodes"] = core.Contour(spec["nodes"]).remap(idm).nodes
        except core.TopologyError as exc:
            raise core.TopologyError(f"the edit would delete nodes of contour {name!r}: {exc}") from None
        d["end"] = _encloses_end(out, d["nodes"])
        new[name] = d
    try:
        validate_stored(out, new)
    except core.ContourError as exc:
        raise core.TopologyError(f"the edit would break a contour: {exc}") from None
    return new


def _encloses_end(mesh, nodes):
    f = core.enclosed_face(mesh, nodes)
    return bool(f >= 0 and mesh.face_is_end[f])


def selected_face_ids(obj, state: EditorState, expect=None) -> np.ndarray:
    """Editor ids of the selected polygons.

    Raises
    ------
    core.ParameterError
        No face selected (or not ``expect`` of them).
    """
    sel = np.flatnonzero(bridge.read_selection(obj, "FACE"))
    if expect is not None and len(sel) != expect:
        raise core.ParameterError(
            f"select exactly {expect} face{'s' if expect > 1 else ''} of {obj.name!r} (Edit Mode, face select); "
            f"{len(sel)} selected"
        )
    if not len(sel):
        raise core.ParameterError(f"no face of {obj.name!r} is selected: select faces in Edit Mode first")
    return state.face_ids[sel]


# =============================================================================== operators
class _TopologyOperator:
    """Shared run: read, edit (``edit()``), check, rewrite, log; errors leave the mesh as it was."""

    bl_options = {"REGISTER", "UNDO"}
    verb = "edit"

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context)

    def execute(self, context):
        obj = context.active_object
        if obj.data.shape_keys is not None:
            self.report({"ERROR"}, f"Cannot {self.verb} {obj.name!r}: it has shape keys (e.g. a bake), which a "
                        "topology edit cannot carry; remove them first")
            return {"CANCELLED"}
        with object_mode(context, obj):
            try:
                simplex = bridge.read_simplex_mesh(obj)
                state = editor_state(obj, simplex, strict=False)
                contours = load_contours(obj)
                ed = state.editor()
                locked = [state.node_ids[spec["nodes"]] for spec in contours.values()]
                if locked:
                    ed.lock(np.concatenate(locked))
                label = self.edit(context, obj, state, ed)
                if not ed.log:
                    raise core.TopologyError(f"{self.verb}: nothing was changed")
                out, idm = ed.to_mesh()
                out.validate()
                new_contours = self.contours_after(remap_contours, contours, idm, out, ed)
            except core.SimplexError as exc:
                self.report({"ERROR"}, f"Cannot {self.verb} {obj.name!r}: {exc}")
                return {"CANCELLED"}
            if state.reset_reason:
                self.report({"WARNING"}, f"a new transformation log was started: {state.reset_reason}")
            doc = state.doc
            doc["groups"].append({"label": label, "transformation": json.loads(ed.transformation().to_json()),
                                  "contours": contours_to_json(contours)})
            dropped = write_state(obj, simplex, out, idm, new_contours, doc)
        if dropped:
            self.report({"WARNING"}, f"attributes that cannot follow a topology edit were dropped: {', '.join(dropped)}")
        c = out.counts
        self.report({"INFO"}, f"{obj.name}: {label}: {c.n_nodes} nodes, {c.n_faces - c.n_ends} faces, "
                    f"{c.n_ends} ends, genus {c.genus}")
        return {"FINISHED"}

    def contours_after(self, remap, contours, idm, out, ed):
        return remap(contours, idm, out)

    def edit(self, context, obj, state, ed) -> str:
        raise NotImplementedError


class OBJECT_OT_simplex_refine(_TopologyOperator, bpy.types.Operator):
    """Raise the resolution: split every selected face in two (T5)"""

    bl_idname = "object.simplex_refine"
    bl_label = "Refine Faces (T5)"
    verb = "refine"

    def edit(self, context, obj, state, ed):
        faces = selected_face_ids(obj, state)
        refused = []
        for f in faces.tolist():  # one T5 per selected face: a local edit each
            try:
                ed.refine_face(f)
            except core.TopologyError as exc:
                refused.append(str(exc))
        if len(refused) == len(faces):
            raise core.TopologyError(f"T5 refused all {len(faces)} selected faces (first: {refused[0]})")
        if refused:
            self.report({"WARNING"}, f"{len(refused)} of {len(faces)} faces not refined (first: {refused[0]})")
        return f"T5 refine {len(faces) - len(refused)} faces"


class OBJECT_OT_simplex_coarsen(_TopologyOperator, bpy.types.Operator):
    """Lower the resolution: remove every selected face, merged into a neighbour (T6)"""

    bl_idname = "object.simplex_coarsen"
    bl_label = "Coarsen Faces (T6)"
    verb = "coarsen"

    def edit(self, context, obj, state, ed):
        faces = selected_face_ids(obj, state)
        refused = []
        done = 0
        for f in faces.tolist():
            if not ed.is_face(f):  # merged away by an earlier T6 of this run
                continue
            try:
                ed.coarsen_face(f)
                done += 1
            except core.TopologyError as exc:
                refused.append(str(exc))
        if not done:
            raise core.TopologyError(f"T6 refused all {len(faces)} selected faces (first: {refused[0]})")
        if refused:
            self.report({"WARNING"}, f"{len(refused)} of {len(faces)} faces not removed (first: {refused[0]})")
        return f"T6 coarsen {done} faces"


class OBJECT_OT_simplex_cut(_TopologyOperator, bpy.types.Operator):
    """Cut the mesh along a zig-zag contour (T4): removes a handle or separates the mesh in two"""

    bl_idname = "object.simplex_cut"
    bl_label = "Cut Along Contour (T4)"
    verb = "cut"

    contour: StringProperty(name="Contour", default="", description="Name of the contour to cut along")
    open_ends: BoolProperty(name="Open", default=False, description="Make the two new faces ends (holes)")

    def edit(self, context, obj, state, ed):
        contours = load_contours(obj)
        if self.contour not in contours:
            have = ", ".join(repr(k) for k in contours) or "none"
            raise core.ContourError(f"no contour named {self.contour!r} (contours: {have})")
        nodes = state.node_ids[contours[self.contour]["nodes"]]
        self._rec = ed.cut_contour(nodes.tolist(), ends=(self.open_ends, self.open_ends))
        return f"T4 cut along {self.contour!r}"

    def contours_after(self, remap, contours, idm, out, ed):
        # the cut contour is consumed; its two rims become contours <name>.a / <name>.b
        rest = {k: v for k, v in contours.items() if k != self.contour}
        new = remap(rest, idm, out)
        spec = contours[self.contour]
        c = self._rec.args["contour"]
        old_of_id = {int(i): k for k, i in enumerate(idm.node_ids)}
        for suffix, ring in (("a", c[0::2]), ("b", c[1::2])):
            nodes = np.asarray([old_of_id[int(i)] for i in ring], dtype=np.int32)
            new[f"{self.contour}.{suffix}"] = {"nodes": nodes, "constraint": "none", "angle": 0.0,
                                               "end": _encloses_end(out, nodes)}
        try:
            validate_stored(out, new)
        except core.ContourError as exc:
            raise core.TopologyError(f"the cut would break a contour: {exc}") from None
        del spec
        return new


class OBJECT_OT_simplex_adapt(_TopologyOperator, bpy.types.Operator):
    """Adaptive resolution: refine (T5) where the surface turns much over one edge, coarsen (T6) where little"""

    bl_idname = "object.simplex_adapt"
    bl_label = "Adapt Resolution"
    verb = "adapt"

    threshold: FloatProperty(
        name="Refine Above", default=0.15, min=0.0, soft_max=1.0, precision=3,
        description="Refine faces with a node whose |H| x edge length (about the angle turned per edge) is above this",
    )
    coarsen_below: FloatProperty(
        name="Coarsen Below", default=0.0, min=0.0, soft_max=1.0, precision=3,
        description="Coarsen faces whose nodes are all below this (0: no coarsening)",
    )
    passes: IntProperty(name="Passes", default=1, min=1, max=10)
    max_operations: IntProperty(name="Max Operations", default=0, min=0, description="0: no limit")

    def edit(self, context, obj, state, ed):
        coarse = self.coarsen_below if self.coarsen_below > 0 else None
        budget = self.max_operations or None
        total = 0
        for _ in range(self.passes):
            left = None if budget is None else budget - total
            if left is not None and left <= 0:
                break
            step = core.adapt_resolution(ed, self.threshold, coarse, max_operations=left)
            total += len(step)
            if not len(step):
                break
        if not total:
            raise core.TopologyError(
                f"adaptive refinement found nothing to do: no face has a node above {self.threshold:g}"
                + (f" or all nodes below {coarse:g}" if coarse else "")
            )
        k = ed.transformation().kinds
        return f"adapt: {int((k == 2).sum())} T5, {int((k == 1).sum())} T6"


class OBJECT_OT_simplex_connect(bpy.types.Operator):
    """Join two selected faces (T3): of one object a handle; of two objects (one face each) one fused mesh"""

    bl_idname = "object.simplex_connect"
    bl_label = "Connect Faces (T3)"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context)

    def execute(self, context):
        obj = context.active_object
        others = [o for o in context.selected_objects if o != obj and o.type == "MESH"]
        if len(others) > 1:
            self.report({"ERROR"}, f"Cannot connect: select one or two simplex objects; {len(others) + 1} are selected")
            return {"CANCELLED"}
        if not others:
            return _HandleRun(self).execute(context)
        return self._fuse(context, obj, others[0])

    def _fuse(self, context, obj, other):
        for o in (obj, other):
            if o.mode != "OBJECT":
                self.report({"ERROR"}, f"Cannot connect: {o.name!r} is in {o.mode.title()} Mode; fuse in Object Mode")
                return {"CANCELLED"}
            if o.data.shape_keys is not None:
                self.report({"ERROR"}, f"Cannot connect: {o.name!r} has shape keys, remove them first")
                return {"CANCELLED"}
        try:
            a = bridge.read_simplex_mesh(obj)
            b = bridge.read_simplex_mesh(other)
            fa = _one_selected(obj)
            fb = _one_selected(other)
            # the other object's nodes in the active object's space
            m = np.linalg.inv(bridge.world_matrix(obj)) @ bridge.world_matrix(other)
            pb = b.points @ m[:3, :3].T + m[:3, 3]
            union = core.SimplexMesh(
                np.r_[a.points, pb], np.r_[a.neighbors, b.neighbors + a.n_nodes],
                np.r_[a.corner_faces, b.corner_faces + a.n_faces], np.r_[a.face_is_end, b.face_is_end],
            )
            ca, cb = load_contours(obj), load_contours(other)
            contours = dict(ca)
            for name, spec in cb.items():
                d = dict(spec)
                d["nodes"] = np.asarray(spec["nodes"]) + a.n_nodes
                contours[name if name not in contours else f"{other.name}.{name}"] = d
            ed = core.MeshEditor(union)
            locked = [spec["nodes"] for spec in contours.values()]
            if locked:
                ed.lock(np.concatenate(locked))
            ed.join_faces_equalized(fa, a.n_faces + fb)
            out, idm = ed.to_mesh()
            out.validate()
            new_contours = remap_contours(contours, idm, out)
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot fuse {obj.name!r} and {other.name!r}: {exc}")
            return {"CANCELLED"}
        # the union is the log's new start: the active object's mesh becomes it first
        names_a, w_a = bridge.read_vertex_groups(obj)
        names_b, w_b = bridge.read_vertex_groups(other)
        names = names_a + [n for n in names_b if n not in names_a and not n.startswith(GROUP_PREFIX)]
        w = np.zeros((union.n_nodes, len(names)))
        for k, nm in enumerate(names):
            if nm in names_a:
                w[: a.n_nodes, k] = w_a[:, names_a.index(nm)]
            if nm in names_b:
                w[a.n_nodes:, k] = w_b[:, names_b.index(nm)]
        bridge.rewrite_simplex_mesh(obj, union)
        bridge.write_vertex_groups(obj, names, w)
        doc = _fresh_doc(union)
        doc["groups"].append({"label": f"T3 fuse with {other.name!r}",
                              "transformation": json.loads(ed.transformation().to_json()),
                              "contours": contours_to_json(contours)})
        other_name = other.name
        bpy.data.objects.remove(other)
        dropped = write_state(obj, union, out, idm, new_contours, doc)
        if dropped:
            self.report({"WARNING"}, f"attributes dropped: {', '.join(dropped)}")
        c = out.counts
        self.report({"INFO"}, f"{obj.name}: fused with {other_name}: {c.n_nodes} nodes, genus {c.genus}, "
                    f"{c.n_components} component{'s' if c.n_components > 1 else ''}")
        return {"FINISHED"}


def _one_selected(obj) -> int:
    sel = np.flatnonzero(bridge.read_selection(obj, "FACE"))
    if len(sel) != 1:
        raise core.ParameterError(f"select exactly one face of {obj.name!r} to fuse; {len(sel)} selected")
    return int(sel[0])


class _HandleRun(_TopologyOperator):
    """The one-object case of connect: T3 between two faces (equalised first)."""

    verb = "connect"

    def __init__(self, op):
        self.op = op

    def report(self, kind, text):
        self.op.report(kind, text)

    def edit(self, context, obj, state, ed):
        f1, f2 = selected_face_ids(obj, state, expect=2).tolist()
        steps = ed.join_faces_equalized(f1, f2)
        return f"T3 handle ({len(steps) - 1} equalising T2)"


class OBJECT_OT_simplex_log_undo(bpy.types.Operator):
    """Undo the last logged topology operation (apply its inverse) and drop it from the log"""

    bl_idname = "object.simplex_log_undo"
    bl_label = "Undo Last Topology Step"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not poll_simplex_object(cls, context, edit_ok=False):
            return False
        if not log_groups(context.active_object):
            cls.poll_message_set("The transformation log is empty")
            return False
        return True

    def execute(self, context):
        obj = context.active_object
        try:
            check_log_fresh(obj)
            simplex = bridge.read_simplex_mesh(obj)
            state = editor_state(obj, simplex, strict=True)
            doc = state.doc
            group = doc["groups"][-1]
            T = core.Transformation.from_json(json.dumps(group["transformation"]))
            ed = state.editor()
            ed.record = False
            T.inverse().apply(ed)
            out, idm = ed.to_mesh()
            out.validate()
            contours = {k: dict(v, nodes=np.asarray(v["nodes"], dtype=np.int32)) for k, v in group["contours"].items()}
            validate_stored(out, contours)
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot undo on {obj.name!r}: {exc}")
            return {"CANCELLED"}
        doc["groups"].pop()
        write_state(obj, simplex, out, idm, contours, doc)
        self.report({"INFO"}, f"{obj.name}: undid {group['label']}; {len(doc['groups'])} logged steps left")
        return {"FINISHED"}


class OBJECT_OT_simplex_log_replay(bpy.types.Operator):
    """Apply the active object's transformation log to the other selected objects (same structure)"""

    bl_idname = "object.simplex_log_replay"
    bl_label = "Replay Topology Log"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not poll_simplex_object(cls, context, edit_ok=False):
            return False
        if not log_groups(context.active_object):
            cls.poll_message_set("The active object's transformation log is empty")
            return False
        if not [o for o in context.selected_objects if o != context.active_object]:
            cls.poll_message_set("Select the objects to replay onto, and the source last (active)")
            return False
        return True

    def execute(self, context):
        src = context.active_object
        try:
            doc = check_log_fresh(src)
            ops = []
            for g in doc["groups"]:
                ops.extend(core.Transformation.from_json(json.dumps(g["transformation"])).operations)
            T = core.Transformation(ops)
            targets = [o for o in context.selected_objects if o != src]
            plans = []
            for tgt in targets:
                if tgt.type != "MESH" or not bridge.is_simplex(tgt):
                    raise core.MeshInputError(f"{tgt.name!r} is not a simplex mesh")
                if tgt.data.shape_keys is not None:
                    raise core.MeshInputError(f"{tgt.name!r} has shape keys; remove them first")
                simplex = bridge.read_simplex_mesh(tgt)
                start = doc.get("start", {})
                if simplex.n_nodes != start.get("nodes") or simplex.n_faces != start.get("faces"):
                    raise core.TopologyError(
                        f"{tgt.name!r} has {simplex.n_nodes} nodes and {simplex.n_faces} faces; the log of "
                        f"{src.name!r} starts from {start.get('nodes')} nodes and {start.get('faces')} faces"
                    )
                state = editor_state(tgt, simplex, strict=True)
                ed = state.editor()
                try:
                    T.apply(ed)
                except core.TopologyError as exc:
                    raise core.TopologyError(f"{tgt.name!r}: {exc}") from None
                out, idm = ed.to_mesh()
                out.validate()
                contours = load_contours(tgt)
                plans.append((tgt, simplex, state, ed, out, idm, contours, remap_contours(contours, idm, out)))
        except core.SimplexError as exc:
            self.report({"ERROR"}, f"Cannot replay the log of {src.name!r}: {exc}")
            return {"CANCELLED"}
        for tgt, simplex, state, ed, out, idm, contours, new_contours in plans:
            tdoc = state.doc
            tdoc["groups"].append({"label": f"replay of {len(doc['groups'])} steps of {src.name!r}",
                                   "transformation": json.loads(ed.transformation().to_json()),
                                   "contours": contours_to_json(contours)})
            write_state(tgt, simplex, out, idm, new_contours, tdoc)
        self.report({"INFO"}, f"replayed {len(T)} operations of {src.name} on {len(plans)} objects")
        return {"FINISHED"}


class OBJECT_OT_simplex_log_clear(bpy.types.Operator):
    """Forget the transformation log (the mesh stays as it is)"""

    bl_idname = "object.simplex_log_clear"
    bl_label = "Clear Topology Log"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context, edit_ok=False)

    def execute(self, context):
        mesh = context.active_object.data
        for nm in (ATTR_NODE_ID, ATTR_FACE_ID):
            attr = mesh.attributes.get(nm)
            if attr is not None:
                mesh.attributes.remove(attr)
        if PROP_LOG in mesh:
            del mesh[PROP_LOG]
        return {"FINISHED"}


classes = (
    OBJECT_OT_simplex_refine,
    OBJECT_OT_simplex_coarsen,
    OBJECT_OT_simplex_connect,
    OBJECT_OT_simplex_cut,
    OBJECT_OT_simplex_adapt,
    OBJECT_OT_simplex_log_undo,
    OBJECT_OT_simplex_log_replay,
    OBJECT_OT_simplex_log_clear,
)
