"""Everything the add-on keeps in the .blend, declared once: the names and the stored documents.

Names of custom properties, attributes, vertex groups, shape keys and the
RNA properties the add-on adds to Blender's types; the readers and writers of
the JSON-like documents on the Mesh (contours, joints, the transformation log,
whose transformations are :meth:`core.Transformation.to_json` documents).
Changing a name breaks files saved by earlier versions: add a new name instead
and read both. Imports only the core (no bpy types are needed here), so every
module of the Blender half can import it.
"""

from __future__ import annotations

import json

import numpy as np

from .. import core
from ..core.contours import CONSTRAINTS
from ..core.joints import DEFAULT_LIMITS

# =============================================================================== mesh data (bridge)
PROP_MARK = "simplex_mesh"  # int custom property on the Mesh: layout version, 1
PROP_COUNTS = "simplex_counts"  # group custom property on the Mesh: cached counts
ATTR_PHI = "simplex_phi"  # FLOAT, POINT: simplex angle (radians)
ATTR_MEAN_CURVATURE = "simplex_mean_curvature"  # FLOAT, POINT: sin(phi) / r
ATTR_SOURCE_TRIANGLE = "simplex_source_triangle"  # INT, POINT: source triangle, -1 on boundary nodes
# rest shape (shape memory), written by object.simplex_capture_rest; eps3 = 1 - eps1 - eps2
ATTR_REST_EPS1 = "simplex_rest_eps1"  # FLOAT, POINT
ATTR_REST_EPS2 = "simplex_rest_eps2"  # FLOAT, POINT
ATTR_REST_PHI = "simplex_rest_phi"  # FLOAT, POINT: radians
ATTR_REST_POSITION = "simplex_rest_position"  # FLOAT_VECTOR, POINT: the captured shape (shape memory's stars)
PROP_REST = "simplex_rest"  # group custom property on the Mesh: mesh_signature at capture
ATTR_CURVATURE_COLOR = "simplex_curvature_color"  # FLOAT_COLOR, POINT
LAYOUT_VERSION = 1

# =============================================================================== RNA properties
SETTINGS_ATTR = "simplex_settings"  # bpy.types.Scene.<this>: the convert settings
SOLVER_ATTR = "simplex_solver"  # bpy.types.Object.<this>: the solver settings
LIVE_ATTR = "simplex_joints_live"  # bpy.types.Object.<this>: BoolProperty, live joints
ANGLES_ATTR = "simplex_joint_angles"  # bpy.types.Object.<this>: the joints' keyable angles, by joint name

# =============================================================================== shape keys (bakes)
BAKE_PREFIX = "simplex_bake"  # the solve's and the fit's baked shape keys
MORPH_PREFIX = "simplex_morph"  # the morph's baked shape keys
JOINT_PREFIX = "simplex_joint"  # the joint bake's shape keys
#: the prefixes the add-on's bakes use (solve/fit, morph, joints)
BAKE_PREFIXES = (BAKE_PREFIX, MORPH_PREFIX, JOINT_PREFIX)
#: ID property of the Key data-block: {prefix: [first frame, frame step, states, order]}
SEGMENTS_PROP = "simplex_bake_segments"
#: JSON on the object a morph across structures ends in: its legs' objects, switch frames, frames, events
MORPH_LEGS_PROP = "simplex_morph_legs"
#: on a leg's object before the last: the name of the object the morph ends in (its parent)
MORPH_LEG_OF_PROP = "simplex_morph_leg_of"
LIVE_KEY = "simplex_joint_live"  # the shape key the live joints write

# =============================================================================== the look (renders)
FACE_COLOR_ATTRIBUTE = "simplex_face_color"  # FLOAT_COLOR, CORNER: a soft random colour a face
CLAY_ATTRIBUTE = "simplex_clay_color"  # the plain colour as a point colour attribute (what Workbench shows)
LOOK_PREFIX = "simplex_look_"  # the look's lights, world and materials
WORLD_NAME = "simplex_world"  # the World a render sets up
TURNTABLE_CAMERA = "simplex_turntable_camera"  # the turntable's camera (object and camera data)
TURNTABLE_PIVOT = "simplex_turntable_pivot"  # the empty the camera turns with
PROP_TURNTABLE_FRAMES = "simplex_frames"  # on the pivot: [first, last] frame of the turntable
CONTACT_SHEET_IMAGE = "simplex_contact_sheet"  # the Image a contact sheet is composed in

# =============================================================================== contours
PROP_CONTOURS = "simplex_contours"  # IDProperty group on the Mesh
GROUP_PREFIX = "contour."  # vertex group of each contour: contour.<name>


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
        return core.ContourError(
            f"{mesh.name!r}: the stored contours ({PROP_CONTOURS!r}) are damaged: {what}; "
            "remove the property or the contour"
        )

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


# =============================================================================== joints
PROP_JOINTS = "simplex_joints"  # on the Mesh
PROP_ARMATURE = "simplex_joint_armature"  # on the Object: the armature object


_JOINT_KEYS = {"name": str, "moving": str, "reference": str, "bone": str}
_OPTIONAL_KEYS = {"axis_offset": int, "face": int, "tangent": int}  # bools are stored as ints
_OPTIONAL_NUMBERS = ("widen",)  # floats (an int is a float here): the band past the reference contour


def _entry_problem(j) -> str:
    for key, kind in _JOINT_KEYS.items():
        if not isinstance(j.get(key), kind) or isinstance(j.get(key), bool):
            return f"{key!r} is {'missing' if key not in j else repr(j[key])}"
    for key, kind in _OPTIONAL_KEYS.items():
        if key in j and not isinstance(j[key], (kind, bool)):
            return f"{key!r} is {j[key]!r}"
    for key in _OPTIONAL_NUMBERS:
        if key in j and (isinstance(j[key], bool) or not isinstance(j[key], (int, float)) or not j[key] >= 0):
            return f"{key!r} is {j[key]!r}, not a number >= 0"
    for key in ("axis", "limits"):
        if key in j:
            v = j[key]
            v = v.to_list() if hasattr(v, "to_list") else v
            if not isinstance(v, (list, tuple)) or len(v) != 2 or not all(isinstance(x, (int, float)) for x in v):
                return f"{key!r} is {v!r}, not two numbers"
    if "axis_nodes" in j:  # two vertices anywhere on the mesh, with the points they were at
        v = j["axis_nodes"]
        v = v.to_list() if hasattr(v, "to_list") else v
        if not isinstance(v, (list, tuple)) or len(v) != 2 or not all(isinstance(x, int) for x in v):
            return f"'axis_nodes' is {v!r}, not two vertex indices"
    if "axis" not in j and "axis_offset" not in j and "axis_nodes" not in j:
        return "neither 'axis', 'axis_nodes' nor 'axis_offset' is stored"
    return ""


def joint_problem(obj) -> str:
    """What is wrong with the stored joints ("" if they validate)."""
    raw = obj.data.get(PROP_JOINTS)
    if raw is None:
        return ""
    try:
        items = raw.to_list() if hasattr(raw, "to_list") else list(raw)
    except TypeError:
        return f"{obj.name!r}: {PROP_JOINTS!r} is a {type(raw).__name__}, not a list of joints"
    for k, j in enumerate(items):
        if not hasattr(j, "keys"):
            return f"{obj.name!r}: joint {k} is a {type(j).__name__}, not a joint"
        problem = _entry_problem(j)
        if problem:
            return f"{obj.name!r}: joint {k}: {problem}"
    return ""


def load_joints(obj, strict: bool = False) -> list:
    """The stored joints; damaged entries are left out (``strict``: a damaged store raises).

    Raises
    ------
    core.ParameterError
        With ``strict``, stored joints that do not validate (see :func:`joint_problem`).
    """
    problem = joint_problem(obj)
    if problem:
        if strict:
            raise core.ParameterError(f"the stored joints are damaged: {problem}; remove the {PROP_JOINTS!r} property")
        raw = obj.data.get(PROP_JOINTS)
        try:
            items = raw.to_list() if hasattr(raw, "to_list") else list(raw)
        except TypeError:
            return []
        return [_plain(j) for j in items if hasattr(j, "keys") and not _entry_problem(j)]
    raw = obj.data.get(PROP_JOINTS)
    return [_plain(j) for j in (raw.to_list() if hasattr(raw, "to_list") else raw or [])]


def _plain(j) -> dict:
    d = dict(j)
    for key in ("axis", "limits", "axis_nodes", "axis_points"):
        if key in d and hasattr(d[key], "to_list"):
            d[key] = d[key].to_list()
    if "measured" in d:  # the measured fold-free range (ops/joints.py); a damaged one is dropped, not trusted
        m = d["measured"].to_dict() if hasattr(d["measured"], "to_dict") else d["measured"]
        d["measured"] = m if _measured_ok(m) else None
        if d["measured"] is None:
            del d["measured"]
    return d


_MEASURED_PAIRS = ("range", "reached", "fold", "folds", "extent")


def _measured_ok(m) -> bool:
    """A stored measured range as ops/joints.py writes it: ``key`` (str), ``seconds``, ``step`` and pairs of numbers."""
    if not isinstance(m, dict) or not isinstance(m.get("key"), str):
        return False
    for key in _MEASURED_PAIRS:
        v = m.get(key)
        v = v.to_list() if hasattr(v, "to_list") else v
        if not isinstance(v, (list, tuple)) or len(v) != 2 or not all(isinstance(x, (int, float)) for x in v):
            return False
    return all(isinstance(m.get(k, 0.0), (int, float)) for k in ("seconds", "step"))


def save_joints(obj, joints: list) -> None:
    out = []
    for j in joints:
        d = {"name": j["name"], "moving": j["moving"], "reference": j["reference"], "bone": j["bone"]}
        if "axis_nodes" in j:  # the hinge through two vertices off the moving contour
            d["axis_nodes"] = [int(x) for x in j["axis_nodes"]]
            d["axis_points"] = [float(x) for x in np.ravel(j["axis_points"])]
        elif "axis" in j:
            d["axis"] = [int(x) for x in j["axis"]]
        else:
            d["axis_offset"] = int(j["axis_offset"])  # an old entry stays as it was
        d["face"] = int(j.get("face", -1))
        d["limits"] = [float(x) for x in j.get("limits", DEFAULT_LIMITS)]
        d["tangent"] = int(bool(j.get("tangent", 0)))
        if float(j.get("widen", 0.0)) > 0:  # stored only where the band is widened
            d["widen"] = float(j["widen"])
        m = j.get("measured")
        if _measured_ok(m):  # the measured fold-free range and what it was measured on
            d["measured"] = {k: float(m.get(k, 0.0)) for k in ("seconds", "step")}
            d["measured"]["key"] = m["key"]
            for key in _MEASURED_PAIRS:
                d["measured"][key] = [float(x) for x in (m[key].to_list() if hasattr(m[key], "to_list") else m[key])]
        out.append(d)
    obj.data[PROP_JOINTS] = out


# =============================================================================== transformation log
PROP_LOG = "simplex_log"  # string custom property on the Mesh (JSON)
PROP_FUSE = "simplex_fuse_sources"  # group on the Mesh: log group -> the objects a fuse was made of (ID pointers)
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
    problem = _log_problem(doc)
    if problem:
        raise LogError(f"{mesh.name!r}: the transformation log is damaged: {problem}; clear it (Clear Topology Log)")
    return doc


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _log_problem(doc: dict) -> str:
    """What is wrong with a log document ("" if it validates): the keys and types every reader relies on."""
    groups = doc.get("groups")
    if not isinstance(groups, list):
        return f"'groups' is {type(groups).__name__ if 'groups' in doc else 'missing'}, not a list"
    for k, g in enumerate(groups):
        if not isinstance(g, dict):
            return f"group {k} is a {type(g).__name__}, not an object"
        for key, kind in (("label", str), ("transformation", dict), ("contours", dict)):
            if not isinstance(g.get(key), kind):
                what = "missing" if key not in g else f"a {type(g[key]).__name__}"
                return f"group {k}: {key!r} is {what}, not a {kind.__name__}"
        ops = g["transformation"].get("operations")
        if not isinstance(ops, list) or not all(isinstance(op, dict) for op in ops):
            return f"group {k}: its transformation has no list of operations"
    for key in ("n_node_ids", "n_face_ids"):
        if not _is_int(doc.get(key)) or doc[key] < 0:
            return f"{key!r} is {doc.get(key)!r}, not a count"
    ends = doc.get("end_faces")
    if not isinstance(ends, list) or not all(
        isinstance(e, list) and len(e) == 3 and all(map(_is_int, e)) for e in ends
    ):
        return "'end_faces' is not a list of [node, node, face] ids"
    sig = doc.get("signature")
    if not isinstance(sig, list) or not all(map(_is_int, sig)) or len(sig) not in (0, 4):
        return "'signature' is not a list of 4 counts"
    if not isinstance(doc.get("start"), dict):
        return "'start' is missing"
    return ""


def log_problem(obj_or_mesh) -> str:
    """Why the stored log cannot be used ("" if it can, or there is none): for panels and polls."""
    try:
        load_log(obj_or_mesh)
    except LogError as exc:
        return str(exc)
    return ""


def log_groups(obj_or_mesh) -> list:
    """Labels of the logged operator runs, oldest first ([] without a log, or with a damaged one)."""
    try:
        doc = load_log(obj_or_mesh)
    except LogError:
        return []
    return [g["label"] for g in doc["groups"]] if doc else []


def fresh_log(simplex) -> dict:
    """An empty log document for ``simplex``."""
    return {
        "format": _FORMAT,
        "version": _VERSION,
        "groups": [],
        "n_node_ids": 0,
        "n_face_ids": 0,
        "end_faces": [],
        "signature": [],
        "start": {"nodes": simplex.n_nodes, "faces": simplex.n_faces},
    }
