"""Topology operators in Blender (T3..T6, adaptive refinement) with a transformation log.

Every operator reads the mesh through :mod:`.bridge`, edits it with a
:class:`core.MeshEditor`, and rewrites the same Mesh data-block in place
(:func:`bridge.rewrite_simplex_mesh`): the object, its transform and
materials stay; point and face attributes (the rest shape included) and the
vertex groups are carried through the edit's :class:`core.IdMap` (created
nodes get the mean of their neighbours' values, or the first neighbour's for
integers and flags; created faces get 0); contours are remapped
(:meth:`core.Contour.remap`) and their nodes are locked against T1/T2 while
the edit runs. Corner attributes (UV maps, face-corner colours) keep their
value on every (face, node) corner that survives; a new corner takes the mean
of its polygon's surviving corners (or else of its node's). Edge attributes
(creases, seams) stay on edges whose two nodes survive as an edge; new edges
get 0. Only string attributes cannot follow (dropped, with a warning).

A fuse (``object.simplex_connect`` on two objects) gives the fused object a
new mesh; the object it swallowed and the active object's mesh as they were
are kept out of the scene, held by ID pointers in ``mesh["simplex_fuse_sources"]``,
and ``simplex_log_undo`` of the fuse gives both back exactly.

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
from dataclasses import dataclass, field

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from ... import core
from ...core.contours import _encloses_end, remap_contours
from ...core.topology.records import fill_created
from .. import bridge
from ..base import SimplexOperator
from ..store import (
    ATTR_FACE_ID,
    ATTR_NODE_ID,
    PROP_FUSE,
    PROP_LOG,
    LogError,
    fresh_log,
    load_joints,
    load_log,
    log_groups,
    log_problem,
)
from .contours import (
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
    "log_problem",
    "fill_created",
    "classes",
]


def _end_keys(mesh: core.SimplexMesh):
    """(smallest node, its successor) of every end face, and the end faces (a few: Python is fine)."""
    ends = np.flatnonzero(mesh.face_is_end)
    off, fv = mesh.face_offsets, mesh.face_vertices
    keys = []
    for f in ends:
        ring = fv[off[f] : off[f + 1]]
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
    return fresh_log(simplex)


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
    fresh = EditorState(
        simplex, np.arange(n, dtype=np.int32), np.arange(nf, dtype=np.int32), n, nf, _fresh_doc(simplex)
    )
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
        return EditorState(
            simplex, node_ids.astype(np.int32), face_ids, int(doc["n_node_ids"]), int(doc["n_face_ids"]), doc
        )
    except LogError as exc:
        if strict:
            raise
        fresh.reset_reason = str(exc)
        return fresh


# =============================================================================== carrying data
def _carry_points(values, idm, neighbors, dtype_is_float):
    v = values.reshape(len(values), -1)
    out = idm.carry(v, fill=0)
    return fill_created(out, idm.node_new_to_old >= 0, neighbors, mean=dtype_is_float)


@dataclass
class Carried:
    """Everything per element a topology edit carries, read from the mesh before the edit.

    Rows are in the old simplex mesh's order: nodes; faces (polygons first,
    then the ends, as :func:`bridge.read_simplex_mesh` numbers them); corners
    and edges as Blender stores them, with the old face and node of every
    corner and the old nodes of every edge (their keys through the id map).
    """

    points: list
    faces: list
    corners: list
    corner_faces: np.ndarray
    corner_nodes: np.ndarray
    edges: list
    edge_nodes: np.ndarray
    group_names: list
    weights: np.ndarray
    had_rest: bool
    not_carried: list
    active: dict = field(default_factory=dict)


def _pad_faces(a, n_faces):
    vals = np.zeros((n_faces,) + a.values.shape[1:], dtype=a.values.dtype)
    vals[: len(a.values)] = a.values
    return bridge.AttributeData(a.name, a.domain, a.data_type, vals)


def read_carried(obj, old: core.SimplexMesh) -> Carried:
    """Read every attribute, vertex group and UV map of ``obj`` (whose mesh is ``old``)."""
    mesh = obj.data
    points, o1 = bridge.read_attributes(mesh, "POINT", skip=(ATTR_NODE_ID,))
    faces, o2 = bridge.read_attributes(mesh, "FACE", skip=(ATTR_FACE_ID,))
    corners, o3 = bridge.read_attributes(mesh, "CORNER")
    edges, o4 = bridge.read_attributes(mesh, "EDGE")
    arrays = bridge.read_mesh_arrays(mesh)
    sizes = np.diff(arrays.face_offsets)
    names, weights = bridge.read_vertex_groups(obj)
    active = {
        "uv": mesh.uv_layers.active.name if mesh.uv_layers.active else None,
        "uv_render": next((u.name for u in mesh.uv_layers if u.active_render), None),
        "color": mesh.color_attributes.active_color_name or None,
        "color_render": (
            mesh.color_attributes[mesh.color_attributes.render_color_index].name
            if 0 <= mesh.color_attributes.render_color_index < len(mesh.color_attributes)
            else None
        ),
    }
    return Carried(
        points=points,
        faces=[_pad_faces(a, old.n_faces) for a in faces],
        corners=corners,
        corner_faces=np.repeat(np.arange(len(sizes), dtype=np.int64), sizes),
        corner_nodes=arrays.face_vertices.astype(np.int64),
        edges=edges,
        edge_nodes=arrays.edges.astype(np.int64),
        group_names=names,
        weights=weights,
        had_rest=mesh.get(bridge.PROP_REST) is not None,
        not_carried=o1 + o2 + o3 + o4,
        active=active,
    )


def _lookup(old_keys, new_keys, valid):
    """Row of ``old_keys`` equal to each of ``new_keys`` (``-1`` where none or not ``valid``)."""
    order = np.argsort(old_keys, kind="stable")
    sk = old_keys[order]
    pos = np.searchsorted(sk, new_keys)
    pos_c = np.minimum(pos, max(len(sk) - 1, 0))
    hit = valid & (pos < len(sk))
    if len(sk):
        hit &= sk[pos_c] == new_keys
    return np.where(hit, order[pos_c] if len(sk) else -1, -1)


def _carry_corners(carried, idm, n_old, face_ids_of_polys, new_off, new_fv):
    """Corner values (UV maps, corner colours) after an edit: kept where a (face, node) corner survives.

    A new corner takes the mean of the surviving corners of its polygon, or
    else of the surviving corners at its node; integers and flags take 0.
    """
    sizes = np.diff(new_off).astype(np.int64)
    poly = np.repeat(np.arange(len(sizes), dtype=np.int64), sizes)
    of = idm.face_new_to_old[face_ids_of_polys[poly]].astype(np.int64)
    on = idm.node_new_to_old[new_fv].astype(np.int64)
    old_keys = carried.corner_faces * n_old + carried.corner_nodes
    src = _lookup(old_keys, of * n_old + on, (of >= 0) & (on >= 0))
    hit0 = src >= 0
    lost = np.ones(len(old_keys), dtype=bool)
    lost[src[hit0]] = False
    out = []
    for a in carried.corners:
        vals = np.zeros((len(new_fv),) + a.values.shape[1:], dtype=a.values.dtype)
        vals[hit0] = a.values[src[hit0]]
        hit = hit0.copy()
        if not hit.all():
            # a node's corner that moved to a new face (a split face's part) keeps its value: the
            # old corners lost at the same node first, then the polygon's kept corners, then the node's
            n_new = len(idm.node_new_to_old)
            on_safe = np.where(on >= 0, on, 0)
            passes = [(carried.corner_nodes[lost], a.values[lost], on_safe, on >= 0, n_old)]
            if a.values.dtype.kind == "f":
                passes += [
                    (poly, None, poly, None, len(sizes)),
                    (new_fv.astype(np.int64), None, new_fv.astype(np.int64), None, n_new),
                ]
            for keys_src, vals_src, keys_dst, ok, size in passes:
                if vals_src is None:
                    keys_src, vals_src = keys_dst[hit], vals[hit]
                if not len(keys_src):
                    continue
                cnt = np.bincount(keys_src, minlength=size).astype(np.float64)
                sums = np.zeros((size, vals.shape[1]))
                np.add.at(sums, keys_src, vals_src.astype(np.float64))
                fill = ~hit & (cnt[keys_dst] > 0)
                if ok is not None:
                    fill &= ok
                if vals.dtype.kind == "f":
                    vals[fill] = (sums[keys_dst[fill]] / cnt[keys_dst[fill], None]).astype(vals.dtype)
                else:  # integers and flags: any one of them (the last written), not a mean
                    pick = np.zeros(size, dtype=np.int64)
                    pick[keys_src] = np.arange(len(keys_src))
                    vals[fill] = vals_src[pick[keys_dst[fill]]]
                hit |= fill
        out.append((a, vals))
    return out, src


def _carry_edges(carried, idm, n_old, new_edges):
    """Edge values (creases, seams, sharp flags) after an edit: kept on edges whose two old nodes survive as an edge."""
    e_old = np.sort(carried.edge_nodes, axis=1)
    ends = idm.node_new_to_old[np.asarray(new_edges, dtype=np.int64)].astype(np.int64)
    ends.sort(axis=1)
    src = _lookup(e_old[:, 0] * n_old + e_old[:, 1], ends[:, 0] * n_old + ends[:, 1], (ends >= 0).all(axis=1))
    hit = src >= 0
    out = []
    for a in carried.edges:
        vals = np.zeros((len(ends),) + a.values.shape[1:], dtype=a.values.dtype)
        vals[hit] = a.values[src[hit]]
        out.append((a, vals))
    return out, src


def _lost_record(carried, idm, old_ids, corner_src, edge_src) -> dict:
    """What an edit deletes (values by editor id), so that its undo puts them back exactly."""
    node_ids, face_ids = old_ids
    gone_n = np.flatnonzero(idm.node_old_to_new < 0)
    gone_f = np.flatnonzero(idm.face_old_to_new < 0)
    gone_c = np.ones(len(carried.corner_nodes), dtype=bool)
    gone_c[corner_src[corner_src >= 0]] = False
    gone_c = np.flatnonzero(gone_c)
    gone_e = np.ones(len(carried.edge_nodes), dtype=bool)
    gone_e[edge_src[edge_src >= 0]] = False
    gone_e = np.flatnonzero(gone_e)

    def values(attrs, rows):
        return {
            a.name: a.values[rows].astype(np.float64 if a.values.dtype.kind == "f" else np.int64).tolist()
            for a in attrs
        }

    return {
        "points": {
            "ids": node_ids[gone_n].tolist(),
            "attrs": values(carried.points, gone_n),
            "groups": {g: carried.weights[gone_n, k].tolist() for k, g in enumerate(carried.group_names)},
        },
        "faces": {"ids": face_ids[gone_f].tolist(), "attrs": values(carried.faces, gone_f)},
        "corners": {
            "keys": np.stack(
                [face_ids[carried.corner_faces[gone_c]], node_ids[carried.corner_nodes[gone_c]]], axis=1
            ).tolist(),
            "attrs": values(carried.corners, gone_c),
        },
        "edges": {
            "keys": np.sort(node_ids[carried.edge_nodes[gone_e]], axis=1).tolist(),
            "attrs": values(carried.edges, gone_e),
        },
    }


def _restore_lost(vals_by_name, lost_part, new_keys, keys_of_lost):
    """Put the recorded values back on the elements whose ids (or id pairs) match."""
    if not lost_part or not len(keys_of_lost):
        return
    src = _lookup(keys_of_lost, new_keys, np.ones(len(new_keys), dtype=bool))
    hit = src >= 0
    if not hit.any():
        return
    for name, rows in lost_part.get("attrs", {}).items():
        target = vals_by_name.get(name)
        if target is None:
            continue
        stored = np.asarray(rows, dtype=np.float64).reshape(len(keys_of_lost), -1)
        if stored.shape[1] != target.reshape(len(target), -1).shape[1]:
            continue
        target.reshape(len(target), -1)[hit] = stored[src[hit]].astype(target.dtype)


def _pair_keys(pairs, base):
    p = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    return p[:, 0] * base + p[:, 1]


def write_state(
    obj,
    old: core.SimplexMesh,
    out: core.SimplexMesh,
    idm: core.IdMap,
    contours: dict,
    doc: dict,
    carried: Carried = None,
    old_ids=None,
    restore: dict = None,
) -> list:
    """Rewrite the object's mesh as ``out``: geometry, carried data, contours, ids and log.

    Parameters
    ----------
    carried : Carried, optional
        What the mesh held before the edit (read from ``obj`` if not given; the
        fuse gives the union of both objects').
    old_ids : (node_ids, face_ids), optional
        Editor ids of the old mesh's nodes and faces (default: their indices).
        With a new log group (``doc["groups"][-1]`` without ``"lost"``), the
        values of every element the edit deletes are recorded there by id.
    restore : dict, optional
        The ``"lost"`` record of an undone group: those values go back on the
        elements the undo recreated, so undo restores every attribute exactly.

    Returns
    -------
    list of str
        Names of attributes that could not be carried (string attributes).
    """
    mesh = obj.data
    if carried is None:
        carried = read_carried(obj, old)
    if old_ids is None:
        old_ids = (np.arange(old.n_nodes, dtype=np.int64), np.arange(old.n_faces, dtype=np.int64))
    old_ids = (np.asarray(old_ids[0], dtype=np.int64), np.asarray(old_ids[1], dtype=np.int64))
    names, weights = carried.group_names, carried.weights
    # carry, before the geometry is cleared
    nb = out.neighbors
    new_points = [(a, _carry_points(a.values, idm, nb, a.data_type.startswith("FLOAT"))) for a in carried.points]
    new_weights = _carry_points(weights, idm, nb, True) if names else weights
    new_faces = []
    keep = idm.face_new_to_old >= 0
    for a in carried.faces:
        f_out = np.zeros((out.n_faces,) + a.values.shape[1:], dtype=a.values.dtype)
        f_out[keep] = a.values[idm.face_new_to_old[keep]]
        new_faces.append((a, f_out))
    # ---- write
    face_ids_of_polys = bridge.rewrite_simplex_mesh(obj, out)
    arrays = bridge.read_mesh_arrays(mesh)
    new_corners, corner_src = _carry_corners(
        carried, idm, old.n_nodes, face_ids_of_polys, arrays.face_offsets, arrays.face_vertices
    )
    new_edges, edge_src = _carry_edges(carried, idm, old.n_nodes, arrays.edges)
    if doc["groups"] and "lost" not in doc["groups"][-1] and "fuse" not in doc["groups"][-1]:
        doc["groups"][-1]["lost"] = _lost_record(carried, idm, old_ids, corner_src, edge_src)
    if restore:
        nid = idm.node_ids.astype(np.int64)
        fid = idm.face_ids.astype(np.int64)
        base = int(max(idm.n_node_ids, idm.n_face_ids, nid.max(initial=0) + 1, fid.max(initial=0) + 1)) + 1
        pts = restore.get("points", {})
        _restore_lost({a.name: v for a, v in new_points}, pts, nid, np.asarray(pts.get("ids", []), dtype=np.int64))
        if names and pts.get("groups"):
            _restore_lost(
                {"w": new_weights},
                {
                    "attrs": {
                        "w": np.array([pts["groups"].get(g, [0.0] * len(pts.get("ids", []))) for g in names]).T.tolist()
                    }
                },
                nid,
                np.asarray(pts.get("ids", []), dtype=np.int64),
            )
        fc = restore.get("faces", {})
        _restore_lost({a.name: v for a, v in new_faces}, fc, fid, np.asarray(fc.get("ids", []), dtype=np.int64))
        sizes = np.diff(arrays.face_offsets)
        poly = np.repeat(np.arange(len(sizes)), sizes)
        cn = restore.get("corners", {})
        ckeys = fid[face_ids_of_polys[poly]] * base + nid[arrays.face_vertices]
        _restore_lost({a.name: v for a, v in new_corners}, cn, ckeys, _pair_keys(cn.get("keys", []), base))
        ed_ = restore.get("edges", {})
        ekeys = np.sort(nid[np.asarray(arrays.edges, dtype=np.int64)], axis=1)
        _restore_lost(
            {a.name: v for a, v in new_edges},
            ed_,
            ekeys[:, 0] * base + ekeys[:, 1],
            _pair_keys(ed_.get("keys", []), base),
        )
    for a, vals in new_points:
        bridge.write_attribute(mesh, a.name, "POINT", a.data_type, vals)
    for a, vals in new_faces:
        bridge.write_attribute(mesh, a.name, "FACE", a.data_type, vals[face_ids_of_polys])
    for a, vals in new_corners:
        bridge.write_attribute(mesh, a.name, "CORNER", a.data_type, vals)
    for a, vals in new_edges:
        bridge.write_attribute(mesh, a.name, "EDGE", a.data_type, vals)
    _restore_active(mesh, carried.active)
    keep_groups = [k for k, nm in enumerate(names) if not nm.startswith(GROUP_PREFIX)]
    bridge.write_vertex_groups(obj, [names[k] for k in keep_groups], new_weights[:, keep_groups])
    save_contours(obj, contours)
    if carried.had_rest:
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
    _prune_fuse_sources(mesh, doc)
    bridge.mark_simplex(mesh, out)
    return list(carried.not_carried)


def _restore_active(mesh, active: dict) -> None:
    """The active and rendered UV map and colour attribute, as they were (names; recreated layers lose the flags)."""
    uv = mesh.uv_layers
    if active.get("uv") and uv.get(active["uv"]) is not None:
        uv.active = uv[active["uv"]]
    if active.get("uv_render") and uv.get(active["uv_render"]) is not None:
        uv[active["uv_render"]].active_render = True
    ca = mesh.color_attributes
    if active.get("color") and ca.get(active["color"]) is not None:
        ca.active_color_name = active["color"]
    if active.get("color_render") and ca.get(active["color_render"]) is not None:
        ca.render_color_index = ca.find(active["color_render"])


def merge_carried(ca: Carried, cb: Carried, a: core.SimplexMesh, b: core.SimplexMesh) -> tuple:
    """The data of two objects for their union (``a``'s nodes and faces first, then ``b``'s).

    An attribute only one of them has gets zeros on the other, except the rest
    shape: the one without gets its current shape as rest (what the solver
    would remember if it had captured one). An attribute both have with
    different types takes the active one's type.

    Returns
    -------
    (Carried, list of str)
        The union's data and notes on what was filled or converted.
    """
    notes = []
    rest_names = (bridge.ATTR_REST_EPS1, bridge.ATTR_REST_EPS2, bridge.ATTR_REST_PHI)

    def rest_rows(mesh, name):
        r = core.capture_rest_shape(mesh)
        col = {bridge.ATTR_REST_EPS1: r.eps[:, 0], bridge.ATTR_REST_EPS2: r.eps[:, 1], bridge.ATTR_REST_PHI: r.phi}
        return col[name].astype(np.float32)[:, None]

    def merge(la, lb, na, nb, domain, mesh_a=None, mesh_b=None):
        da, db = {x.name: x for x in la}, {x.name: x for x in lb}
        merged = []
        for name in list(da) + [n for n in db if n not in da]:
            xa, xb = da.get(name), db.get(name)
            ref = xa or xb
            dtype, width = ref.values.dtype, ref.values.shape[1]

            def side(x, n, mesh, which, name=name, ref=ref, dtype=dtype, width=width):  # called at once
                if x is not None and x.values.shape[1] == width:
                    if x.data_type != ref.data_type:
                        notes.append(f"{name!r} of {which} converted to {ref.data_type}")
                    return x.values.astype(dtype)
                if name in rest_names and mesh is not None:
                    notes.append(f"{which} had no rest shape: its current shape is its rest")
                    return rest_rows(mesh, name)
                if x is not None:
                    notes.append(f"{name!r} of {which} has another width; set to 0")
                else:
                    notes.append(f"{name!r} set to 0 on {which}'s {domain.lower()}s")
                return np.zeros((n, width), dtype=dtype)

            vals = np.concatenate([side(xa, na, mesh_a, "the active object"), side(xb, nb, mesh_b, "the other")])
            merged.append(bridge.AttributeData(name, domain, ref.data_type, vals))
        return merged

    groups = ca.group_names + [g for g in cb.group_names if g not in ca.group_names]
    w = np.zeros((a.n_nodes + b.n_nodes, len(groups)))
    for k, g in enumerate(groups):
        if g in ca.group_names:
            w[: a.n_nodes, k] = ca.weights[:, ca.group_names.index(g)]
        if g in cb.group_names:
            w[a.n_nodes :, k] = cb.weights[:, cb.group_names.index(g)]
    union = Carried(
        points=merge(ca.points, cb.points, a.n_nodes, b.n_nodes, "POINT", a, b),
        faces=merge(ca.faces, cb.faces, a.n_faces, b.n_faces, "FACE"),
        corners=merge(ca.corners, cb.corners, len(ca.corner_nodes), len(cb.corner_nodes), "CORNER"),
        corner_faces=np.r_[ca.corner_faces, cb.corner_faces + a.n_faces],
        corner_nodes=np.r_[ca.corner_nodes, cb.corner_nodes + a.n_nodes],
        edges=merge(ca.edges, cb.edges, len(ca.edge_nodes), len(cb.edge_nodes), "EDGE"),
        edge_nodes=np.r_[ca.edge_nodes, cb.edge_nodes + a.n_nodes].reshape(-1, 2),
        group_names=groups,
        weights=w,
        had_rest=ca.had_rest or cb.had_rest,
        not_carried=ca.not_carried + [n for n in cb.not_carried if n not in ca.not_carried],
        active=ca.active,
    )
    return union, list(dict.fromkeys(notes))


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
class _TopologyOperator(SimplexOperator):
    """Shared run: read, edit (``edit()``), check, rewrite, log; errors leave the mesh as it was."""

    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot {op.verb} {obj.name!r}"  # the error report's start (SimplexOperator)
    verb = "edit"

    @classmethod
    def poll(cls, context):
        return poll_simplex_object(cls, context)

    def run(self, context):
        obj = context.active_object
        if obj.data.shape_keys is not None:
            self.report(
                {"ERROR"},
                f"Cannot {self.verb} {obj.name!r}: it has shape keys (e.g. a bake), which a "
                "topology edit cannot carry; remove them first",
            )
            return {"CANCELLED"}
        with object_mode(context, obj):
            simplex = self.read_simplex(obj)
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
            if state.reset_reason:
                self.report({"WARNING"}, f"a new transformation log was started: {state.reset_reason}")
            doc = state.doc
            doc["groups"].append(
                {
                    "label": label,
                    "transformation": json.loads(ed.transformation().to_json()),
                    "contours": contours_to_json(contours),
                }
            )
            dropped = write_state(obj, simplex, out, idm, new_contours, doc, old_ids=(state.node_ids, state.face_ids))
        if dropped:
            self.report(
                {"WARNING"}, f"attributes that cannot follow a topology edit were dropped: {', '.join(dropped)}"
            )
        c = out.counts
        self.report(
            {"INFO"},
            f"{obj.name}: {label}: {c.n_nodes} nodes, {c.n_faces - c.n_ends} faces, {c.n_ends} ends, genus {c.genus}",
        )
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

    def invoke(self, context, event):  # a cut acts at once otherwise: confirm it, with its options
        return context.window_manager.invoke_props_dialog(self)

    def edit(self, context, obj, state, ed):
        contours = load_contours(obj)
        if self.contour not in contours:
            have = ", ".join(repr(k) for k in contours) or "none"
            raise core.ContourError(f"no contour named {self.contour!r} (contours: {have})")

        users = [j["name"] for j in load_joints(obj) if self.contour in (j["moving"], j["reference"])]
        if users:
            raise core.TopologyError(
                f"the cut would consume contour {self.contour!r}, which joint "
                f"{users[0]!r} uses{f' (and {len(users) - 1} more)' if len(users) > 1 else ''}; "
                "remove or edit the joint first"
            )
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
            new[f"{self.contour}.{suffix}"] = {
                "nodes": nodes,
                "constraint": "none",
                "angle": 0.0,
                "end": _encloses_end(out, nodes),
            }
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
        name="Refine Above",
        default=0.15,
        min=0.0,
        soft_max=1.0,
        precision=3,
        description="Refine faces with a node whose |H| x edge length (about the angle turned per edge) is above this",
    )
    coarsen_below: FloatProperty(
        name="Coarsen Below",
        default=0.0,
        min=0.0,
        soft_max=1.0,
        precision=3,
        description="Coarsen faces whose nodes are all below this (0: no coarsening)",
    )
    passes: IntProperty(
        name="Passes", default=1, min=1, max=10, description="Refine/coarsen rounds, each on the mesh the last one left"
    )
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


class OBJECT_OT_simplex_connect(SimplexOperator, bpy.types.Operator):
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
            a = self.read_simplex(obj)
            b = self.read_simplex(other)
            fa = _one_selected(obj)
            fb = _one_selected(other)
            # the other object's nodes in the active object's space
            m = np.linalg.inv(bridge.world_matrix(obj)) @ bridge.world_matrix(other)
            pb = b.points @ m[:3, :3].T + m[:3, 3]
            union = core.SimplexMesh(
                np.r_[a.points, pb],
                np.r_[a.neighbors, b.neighbors + a.n_nodes],
                np.r_[a.corner_faces, b.corner_faces + a.n_faces],
                np.r_[a.face_is_end, b.face_is_end],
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
            carried, notes = merge_carried(read_carried(obj, a), read_carried(other, b), a, b)
        except core.SimplexError as exc:
            return self.refuse(exc, f"Cannot fuse {obj.name!r} and {other.name!r}")
        # the union is the log's new start; the two objects as they were are kept (out of the
        # scene, held by an ID property of the fused mesh) so that undo gives them back exactly
        before = obj.data
        fused = before.copy()
        mesh_name = before.name
        before.name = mesh_name + ".before_fuse"
        fused.name = mesh_name
        collections = [c.name for c in other.users_collection]
        obj.data = fused
        for coll in list(other.users_collection):
            coll.objects.unlink(other)
        doc = _fresh_doc(union)
        doc["groups"].append(
            {
                "label": f"T3 fuse with {other.name!r}",
                "transformation": json.loads(ed.transformation().to_json()),
                "contours": contours_to_json(contours),
                "fuse": {"object": other.name, "mesh": mesh_name},
            }
        )
        if PROP_FUSE in fused:
            del fused[PROP_FUSE]  # the copy's own history belongs to `before`
        dropped = write_state(obj, union, out, idm, new_contours, doc, carried=carried)
        fused[PROP_FUSE] = {"0": {"object": other, "mesh": before, "mesh_name": mesh_name, "collections": collections}}
        if dropped:
            self.report(
                {"WARNING"}, f"attributes that cannot follow a topology edit were dropped: {', '.join(dropped)}"
            )
        if notes:
            self.report({"WARNING"}, "; ".join(notes))
        c = out.counts
        self.report(
            {"INFO"},
            f"{obj.name}: fused with {other.name}: {c.n_nodes} nodes, genus {c.genus}, "
            f"{c.n_components} component{'s' if c.n_components > 1 else ''}",
        )
        return {"FINISHED"}


def _prune_fuse_sources(mesh, doc) -> None:
    """Drop the held pre-fuse objects whose fuse is no longer in the log (a new log, a clear)."""
    held = mesh.get(PROP_FUSE)
    if held is None:
        return
    groups = doc["groups"]
    stale = [k for k in held.keys() if not (k.isdigit() and int(k) < len(groups) and "fuse" in groups[int(k)])]
    for k in stale:
        del held[k]
    if not len(held.keys()):
        del mesh[PROP_FUSE]


def undo_fuse(context, obj, doc) -> str:
    """Give back the two objects a fuse (the log's last group) was made from.

    Returns
    -------
    str
        The other object's name.

    Raises
    ------
    LogError
        The objects as they were before the fuse are no longer stored.
    """
    fused = obj.data
    k = str(len(doc["groups"]) - 1)
    store = fused.get(PROP_FUSE)
    held = store.get(k) if hasattr(store, "get") else None
    before = held.get("mesh") if held is not None else None
    other = held.get("object") if held is not None else None
    if not isinstance(before, bpy.types.Mesh) or not isinstance(other, bpy.types.Object):
        raise LogError(
            f"{obj.name!r}: the two objects as they were before the fuse are no longer stored "
            f"(key {PROP_FUSE!r} of the mesh); undo cannot give them back"
        )
    mesh_name = str(held.get("mesh_name", before.name))
    names = list(held.get("collections", []))
    fused.name = mesh_name + ".fused"
    obj.data = before
    before.name = mesh_name
    linked = 0
    for name in names:
        coll = bpy.data.collections.get(name)
        if coll is None:
            coll = next((s.collection for s in bpy.data.scenes if s.collection.name == name), None)
        if coll is not None and other.name not in coll.objects:
            coll.objects.link(other)
            linked += 1
    if not linked:
        context.scene.collection.objects.link(other)
    if fused.users == 0:
        bpy.data.meshes.remove(fused)
    return other.name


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


class OBJECT_OT_simplex_log_undo(SimplexOperator, bpy.types.Operator):
    """Undo the last logged topology operation (apply its inverse) and drop it from the log"""

    bl_idname = "object.simplex_log_undo"
    bl_label = "Undo Last Topology Step"
    bl_options = {"REGISTER", "UNDO"}
    failure = "Cannot undo on {obj.name!r}"  # the error report's start (SimplexOperator)

    @classmethod
    def poll(cls, context):
        if not poll_simplex_object(cls, context, edit_ok=False):
            return False
        problem = log_problem(context.active_object)
        if problem:
            cls.poll_message_set(problem)
            return False
        if not log_groups(context.active_object):
            cls.poll_message_set("The transformation log is empty")
            return False
        return True

    def run(self, context):
        obj = context.active_object
        check_log_fresh(obj)
        simplex = self.read_simplex(obj)
        state = editor_state(obj, simplex, strict=True)
        doc = state.doc
        group = doc["groups"][-1]
        if "fuse" in group:
            other = undo_fuse(context, obj, doc)
            self.report({"INFO"}, f"{obj.name}: undid {group['label']}: {other} is back")
            return {"FINISHED"}
        T = core.Transformation.from_json(json.dumps(group["transformation"]))
        ed = state.editor()
        ed.record = False
        T.inverse().apply(ed)
        out, idm = ed.to_mesh()
        out.validate()
        contours = {k: dict(v, nodes=np.asarray(v["nodes"], dtype=np.int32)) for k, v in group["contours"].items()}
        validate_stored(out, contours)
        doc["groups"].pop()
        write_state(
            obj, simplex, out, idm, contours, doc, old_ids=(state.node_ids, state.face_ids), restore=group.get("lost")
        )
        self.report({"INFO"}, f"{obj.name}: undid {group['label']}; {len(doc['groups'])} logged steps left")
        return {"FINISHED"}


class OBJECT_OT_simplex_log_replay(SimplexOperator, bpy.types.Operator):
    """Apply the active object's transformation log to the other selected objects (same structure)"""

    bl_idname = "object.simplex_log_replay"
    bl_label = "Replay Topology Log"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if not poll_simplex_object(cls, context, edit_ok=False):
            return False
        problem = log_problem(context.active_object)
        if problem:
            cls.poll_message_set(problem)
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
                simplex = self.read_simplex(tgt)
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
            return self.refuse(exc, f"Cannot replay the log of {src.name!r}")
        for tgt, simplex, state, ed, out, idm, contours, new_contours in plans:
            tdoc = state.doc
            tdoc["groups"].append(
                {
                    "label": f"replay of {len(doc['groups'])} steps of {src.name!r}",
                    "transformation": json.loads(ed.transformation().to_json()),
                    "contours": contours_to_json(contours),
                }
            )
            write_state(tgt, simplex, out, idm, new_contours, tdoc, old_ids=(state.node_ids, state.face_ids))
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

    def invoke(self, context, event):
        return context.window_manager.invoke_confirm(self, event)

    def execute(self, context):
        obj = context.active_object
        mesh = obj.data
        n_steps = None if log_problem(obj) else len(log_groups(obj))  # a damaged log is cleared all the same
        had = [nm for nm in (ATTR_NODE_ID, ATTR_FACE_ID) if mesh.attributes.get(nm) is not None]
        had += [p for p in (PROP_LOG, PROP_FUSE) if p in mesh]
        if not had:
            self.report({"INFO"}, f"{obj.name}: no topology log to clear")
            return {"CANCELLED"}
        for nm in (ATTR_NODE_ID, ATTR_FACE_ID):
            attr = mesh.attributes.get(nm)
            if attr is not None:
                mesh.attributes.remove(attr)
        for prop in (PROP_LOG, PROP_FUSE):  # the objects held for undoing a fuse are let go too
            if prop in mesh:
                del mesh[prop]
        steps = "a damaged log" if n_steps is None else f"{n_steps} step{'s' if n_steps != 1 else ''}"
        self.report(
            {"INFO"}, f"{obj.name}: topology log cleared ({steps}; node and face ids removed, the mesh is unchanged)"
        )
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
