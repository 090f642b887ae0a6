"""All traffic between Blender data and numpy arrays.

Every read and write goes through ``foreach_get``/``foreach_set`` on buffers
of Blender's own dtypes (float32 positions, int32 indices), converted in numpy
afterwards: a float64 or int64 buffer is hundreds of times slower
(BLENDER_NOTES.md, "Fast data paths"). Nothing here loops over vertices or
faces in Python.

The rest of the add-on never touches mesh elements: operators call these
functions and the core, and pass numpy arrays between them.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import bpy
import numpy as np

from .. import core
from .store import (
    ATTR_CURVATURE_COLOR,
    ATTR_MEAN_CURVATURE,
    ATTR_PHI,
    ATTR_REST_EPS1,
    ATTR_REST_EPS2,
    ATTR_REST_PHI,
    ATTR_REST_POSITION,
    ATTR_SOURCE_TRIANGLE,
    LAYOUT_VERSION,
    PROP_COUNTS,
    PROP_MARK,
    PROP_REST,
)

__all__ = [
    "ATTR_CURVATURE_COLOR",
    "ATTR_MEAN_CURVATURE",
    "ATTR_REST_EPS1",
    "ATTR_REST_EPS2",
    "ATTR_REST_PHI",
    "ATTR_PHI",
    "ATTR_SOURCE_TRIANGLE",
    "PROP_COUNTS",
    "PROP_MARK",
    "MeshArrays",
    "cached_counts",
    "evaluated_mesh",
    "is_simplex",
    "link_object_like",
    "mark_simplex",
    "mesh_signature",
    "read_mesh_arrays",
    "read_point_attribute",
    "read_positions32",
    "read_rest_shape",
    "read_simplex_mesh",
    "read_triangles",
    "read_vertex_group_weights",
    "write_point_attributes",
    "write_point_colors",
    "write_polygons",
    "write_positions",
    "write_rest_shape",
    "write_triangles",
    "write_vertex_group",
    "world_matrix",
]


@dataclass(frozen=True)
class MeshArrays:
    """A Blender mesh as arrays (Blender's layout, numpy dtypes of the core).

    Attributes
    ----------
    points : (n, 3) float64
    face_offsets : (f + 1,) int32
        ``loop_start`` plus the total number of corners.
    face_vertices : (k,) int32
        ``.corner_vert``.
    corner_edges : (k,) int32
        ``.corner_edge``: the edge from each corner to the next one of its face.
    edges : (e, 2) int32
        ``.edge_verts``.
    """

    points: np.ndarray
    face_offsets: np.ndarray
    face_vertices: np.ndarray
    corner_edges: np.ndarray
    edges: np.ndarray

    @property
    def face_sizes(self) -> np.ndarray:
        return np.diff(self.face_offsets)

    @property
    def all_triangles(self) -> bool:
        """True if every face has three corners (vacuously true with no faces)."""
        return len(self.face_vertices) == 3 * (len(self.face_offsets) - 1)


def _mesh_of(obj_or_mesh) -> bpy.types.Mesh:
    if isinstance(obj_or_mesh, bpy.types.Mesh):
        return obj_or_mesh
    if isinstance(obj_or_mesh, bpy.types.Object):
        if obj_or_mesh.type != "MESH":
            raise core.MeshInputError(f"object {obj_or_mesh.name!r} is a {obj_or_mesh.type.lower()}, not a mesh")
        if obj_or_mesh.mode == "EDIT":
            obj_or_mesh.update_from_editmode()  # edit-mode changes live in the BMesh until then
        return obj_or_mesh.data
    raise TypeError(f"expected a bpy Object or Mesh, got {type(obj_or_mesh).__name__}")


def _get_attr(mesh, name, dtype, width, field, size):
    """One attribute as a numpy array of ``dtype`` (empty if the attribute is absent)."""
    out = np.empty(size * width, dtype=dtype)
    if size:
        mesh.attributes[name].data.foreach_get(field, out)
    return out.reshape(-1, width) if width > 1 else out


def _get_elem(collection, dtype, width, field, size):
    out = np.empty(size * width, dtype=dtype)
    if size:
        collection.foreach_get(field, out)
    return out.reshape(-1, width) if width > 1 else out


def read_mesh_arrays(obj_or_mesh, edges: bool = True) -> MeshArrays:
    """Read positions, faces, corner edges and edges of a mesh.

    Parameters
    ----------
    obj_or_mesh : bpy.types.Object or bpy.types.Mesh
        An object must be a mesh object; in edit mode its edits are flushed first.
    edges : bool
        Also read ``.edge_verts`` (else ``edges`` is an empty ``(0, 2)`` array: a caller that
        needs only the faces spares a read, and its fresh pages, of ``2 e`` integers).

    Returns
    -------
    MeshArrays

    Raises
    ------
    MeshInputError
        The object is not a mesh.
    """
    mesh = _mesh_of(obj_or_mesh)
    n, k, f, e = len(mesh.vertices), len(mesh.loops), len(mesh.polygons), len(mesh.edges) if edges else 0
    if mesh.is_editmode:
        # in edit mode `attributes` lists the BMesh layers (no "position"); the element
        # collections hold what update_from_editmode() just wrote, same dtypes
        points = _get_elem(mesh.vertices, np.float32, 3, "co", n).astype(np.float64)
        corner_verts = _get_elem(mesh.loops, np.int32, 1, "vertex_index", k)
        corner_edges = _get_elem(mesh.loops, np.int32, 1, "edge_index", k)
        edges = _get_elem(mesh.edges, np.int32, 2, "vertices", e)
    else:
        points = _get_attr(mesh, "position", np.float32, 3, "vector", n).astype(np.float64)
        corner_verts = _get_attr(mesh, ".corner_vert", np.int32, 1, "value", k)
        corner_edges = _get_attr(mesh, ".corner_edge", np.int32, 1, "value", k)
        edges = _get_attr(mesh, ".edge_verts", np.int32, 2, "value", e)
    if k == 3 * f:
        # every face has three corners or more, so k == 3 f means all are triangles, and
        # Blender keeps faces' corners in order: the offsets are known without reading
        # loop_start (a per-face RNA read, the slowest part of reading a big mesh)
        offsets = np.arange(0, k + 1, 3, dtype=np.int32)
    else:
        offsets = np.empty(f + 1, dtype=np.int32)
        if f:
            mesh.polygons.foreach_get("loop_start", offsets[:-1])
        offsets[-1] = k
    return MeshArrays(points, offsets, corner_verts, corner_edges, edges)


def read_triangles(obj_or_mesh):
    """A mesh as triangles, with Blender's edge ids when no triangulation was needed.

    Parameters
    ----------
    obj_or_mesh : bpy.types.Object or bpy.types.Mesh

    Returns
    -------
    points : (m, 3) float64
    triangles : (t, 3) int32
        Faces with three corners as they are; larger faces split by Blender's
        own ``loop_triangles`` (which handles concave n-gons), keeping winding.
    edge_ids : (3 t,) int32 or None
        ``.corner_edge`` when the mesh is all triangles (the fast path of
        :func:`core.from_triangles`), else None.
    """
    mesh = _mesh_of(obj_or_mesh)
    arrays = read_mesh_arrays(mesh, edges=False)  # the faces and their corner edges are enough
    if arrays.all_triangles:
        return arrays.points, arrays.face_vertices.reshape(-1, 3), arrays.corner_edges
    tris = np.empty(3 * len(mesh.loop_triangles), dtype=np.int32)
    if len(tris):
        mesh.loop_triangles.foreach_get("vertices", tris)
    return arrays.points, tris.reshape(-1, 3), None


def read_point_attribute(obj_or_mesh, name):
    """A point-domain scalar attribute as float64 (FLOAT), int32 (INT, INT8) or bool, or None if absent."""
    mesh = _mesh_of(obj_or_mesh)
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != "POINT":
        return None
    dtype = {"FLOAT": np.float32, "INT": np.int32, "INT8": np.int8, "BOOLEAN": bool}.get(attr.data_type)
    if dtype is None:
        raise ValueError(f"attribute {name!r} is {attr.data_type}; expected a scalar FLOAT or INT")
    out = np.empty(len(mesh.vertices), dtype=dtype)
    if len(out):
        attr.data.foreach_get("value", out)
    if dtype is np.float32:
        return out.astype(np.float64)
    return out.astype(np.int32) if dtype is np.int8 else out


@contextmanager
def evaluated_mesh(obj, depsgraph):
    """The object's mesh after modifiers, freed when the block ends.

    Yields
    ------
    bpy.types.Mesh
        A temporary mesh owned by the evaluated object (``to_mesh``); do not
        keep references to it after the block.
    """
    obj_eval = obj.evaluated_get(depsgraph)
    mesh = obj_eval.to_mesh()
    try:
        yield mesh
    finally:
        obj_eval.to_mesh_clear()


def _new_mesh(name, points, face_offsets, face_vertices, edges=None, corner_edges=None):
    points = np.asarray(points)
    off = np.asarray(face_offsets)
    fv = np.asarray(face_vertices)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(points))
    mesh.loops.add(len(fv))
    mesh.polygons.add(len(off) - 1)
    if len(points):
        mesh.attributes["position"].data.foreach_set("vector", points.astype(np.float32, copy=False).ravel())
    if len(fv):
        mesh.attributes[".corner_vert"].data.foreach_set("value", fv.astype(np.int32, copy=False))
        mesh.polygons.foreach_set("loop_start", off[:-1].astype(np.int32, copy=False))
    if edges is not None and corner_edges is not None:
        # our own edges: three times faster than Blender hashing them (calc_edges)
        mesh.edges.add(len(edges))
        mesh.attributes[".edge_verts"].data.foreach_set("value", np.asarray(edges, dtype=np.int32).ravel())
        if ".corner_edge" not in mesh.attributes:
            mesh.attributes.new(".corner_edge", "INT", "CORNER")
        mesh.attributes[".corner_edge"].data.foreach_set("value", np.asarray(corner_edges, dtype=np.int32))
        mesh.update()
    else:
        mesh.update(calc_edges=True)
    return mesh


def write_polygons(name, points, face_offsets, face_vertices, edges=None, corner_edges=None) -> bpy.types.Mesh:
    """A new mesh data-block from polygons in compressed rows.

    Parameters
    ----------
    name : str
    points : (n, 3) array-like of float
    face_offsets : (f + 1,) array-like of int
    face_vertices : (k,) array-like of int
    edges : (e, 2) array-like of int, optional
    corner_edges : (k,) array-like of int, optional
        Every edge, and the edge of each corner (to its polygon's next corner),
        e.g. from :func:`core.to_polygon_edges`. Without them Blender computes
        the edges (``update(calc_edges=True)``).

    Returns
    -------
    bpy.types.Mesh
    """
    return _new_mesh(name, points, face_offsets, face_vertices, edges, corner_edges)


def write_triangles(name, points, triangles) -> bpy.types.Mesh:
    """A new mesh data-block from an ``(t, 3)`` triangle array."""
    t = np.asarray(triangles).reshape(-1, 3)
    off = np.arange(0, 3 * len(t) + 1, 3, dtype=np.int32)
    return _new_mesh(name, points, off, t.ravel())


def write_point_attributes(mesh, float_attrs=None, int_attrs=None) -> None:
    """Create (or overwrite) point-domain attributes.

    Parameters
    ----------
    mesh : bpy.types.Mesh
    float_attrs, int_attrs : dict of str -> (n,) array-like
        Stored as FLOAT (float32; non-finite values become 0) and INT (int32).
    """
    n = len(mesh.vertices)
    for kind, attrs in (("FLOAT", float_attrs or {}), ("INT", int_attrs or {})):
        for name, values in attrs.items():
            values = np.asarray(values)
            if values.shape != (n,):
                raise ValueError(f"attribute {name!r} has shape {values.shape}; the mesh has {n} vertices")
            old = mesh.attributes.get(name)
            if old is not None:
                mesh.attributes.remove(old)
            attr = mesh.attributes.new(name, kind, "POINT")
            if kind == "FLOAT":
                buf = np.nan_to_num(values.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
            else:
                buf = values.astype(np.int32)
            attr.data.foreach_set("value", buf)


def mesh_signature(mesh) -> tuple[int, int, int, int]:
    """(vertices, edges, faces, corners) counts: cheap, changes with any topology edit."""
    return (len(mesh.vertices), len(mesh.edges), len(mesh.polygons), len(mesh.loops))


def mark_simplex(mesh, simplex: core.SimplexMesh) -> dict:
    """Mark a mesh as a simplex mesh and cache its counts in custom properties.

    The counts go with a :func:`mesh_signature` so a later edit is detected
    without recomputing anything (the panel must not walk a 1M-node mesh on
    every redraw).

    Returns
    -------
    dict
        The cached counts (``nodes``, ``faces``, ``ends``, ``genus``,
        ``components``): ``faces`` counts the shown faces, ends excluded.
    """
    c = simplex.counts
    counts = {
        "nodes": int(c.n_nodes),
        "faces": int(c.n_faces - c.n_ends),
        "ends": int(c.n_ends),
        "genus": int(c.genus),
        "components": int(c.n_components),
        "signature": list(mesh_signature(mesh)),
    }
    mesh[PROP_MARK] = LAYOUT_VERSION
    mesh[PROP_COUNTS] = counts
    return counts


def is_simplex(obj_or_mesh) -> bool:
    """True if the mesh carries the simplex mark (set by the add-on)."""
    mesh = getattr(obj_or_mesh, "data", obj_or_mesh)
    return isinstance(mesh, bpy.types.Mesh) and mesh.get(PROP_MARK) is not None


def cached_counts(obj_or_mesh):
    """The cached counts and whether they still describe the mesh.

    Returns
    -------
    (dict, bool) or (None, False)
        The counts stored by :func:`mark_simplex`, and True if the mesh's
        signature is unchanged since.
    """
    mesh = getattr(obj_or_mesh, "data", obj_or_mesh)
    if not isinstance(mesh, bpy.types.Mesh):
        return None, False
    group = mesh.get(PROP_COUNTS)
    if group is None:
        return None, False
    try:  # stored data that does not validate counts as no cache (the panel offers Refresh)
        counts = group.to_dict() if hasattr(group, "to_dict") else dict(group)
        sig = tuple(int(x) for x in counts.get("signature", ()))
        if not all(isinstance(counts.get(k), int) for k in ("nodes", "faces", "ends", "genus", "components")):
            return None, False
    except (TypeError, ValueError):
        return None, False
    return counts, sig == mesh_signature(mesh)


def read_simplex_mesh(obj_or_mesh) -> core.SimplexMesh:
    """Read a Blender mesh whose vertices all have degree 3 as a simplex mesh.

    Polygons are faces, holes become ends, so a converted mesh can be edited
    in Blender (in edit mode too: edits are flushed first) and read again.

    Parameters
    ----------
    obj_or_mesh : bpy.types.Object or bpy.types.Mesh

    Returns
    -------
    core.SimplexMesh
        Node ``i`` is vertex ``i``; face ``j`` is polygon ``j`` for every
        polygon, then the ends.

    Raises
    ------
    core.MeshInputError
        Not a mesh, an empty mesh, a vertex whose degree is not 3, polygons
        whose orientations disagree (see :func:`core.from_polygons`).
    """
    a = read_mesh_arrays(obj_or_mesh)
    return core.from_polygons(a.points, a.face_offsets, a.face_vertices, a.edges)


def link_object_like(context, source, name, mesh) -> bpy.types.Object:
    """A new object holding ``mesh`` in the source's collections, with its transform.

    The new object gets the source's parent and local transform, is linked in
    every collection the source is in (the scene's active collection if none),
    and becomes the only selected, active object.
    """
    obj = bpy.data.objects.new(name, mesh)
    collections = list(source.users_collection) or [context.collection]
    for coll in collections:
        coll.objects.link(obj)
    obj.parent = source.parent
    obj.parent_type = source.parent_type
    if source.parent is not None and source.parent_type == "BONE":
        obj.parent_bone = source.parent_bone
    obj.matrix_parent_inverse = source.matrix_parent_inverse.copy()
    obj.rotation_mode = source.rotation_mode  # before the matrix: setting the mode converts
    obj.matrix_basis = source.matrix_basis.copy()
    view_layer = context.view_layer
    for other in context.selected_objects:
        other.select_set(False)
    if obj.name in view_layer.objects:
        obj.select_set(True)
        view_layer.objects.active = obj
    return obj


# --------------------------------------------------------------------------- solver traffic
def read_positions32(obj_or_mesh) -> np.ndarray:
    """Vertex positions exactly as Blender stores them: ``(n, 3) float32`` (a new array).

    Writing this array back with :func:`write_positions` restores the mesh bit
    for bit (the modal solver's cancel relies on it).
    """
    mesh = _mesh_of(obj_or_mesh)
    n = len(mesh.vertices)
    out = np.empty(3 * n, dtype=np.float32)
    if n:
        mesh.attributes["position"].data.foreach_get("vector", out)
    return out.reshape(n, 3)


def write_positions(obj, points, update: bool = True) -> None:
    """Set the vertex positions of a mesh object (object space), one ``foreach_set``.

    Parameters
    ----------
    obj : bpy.types.Object
        A mesh object in Object Mode.
    points : (n, 3) array-like of float
        Converted to float32 once (no copy if it already is C-contiguous float32).
    update : bool
        Call ``mesh.update()`` so the viewport and the depsgraph see the change.

    Notes
    -----
    With shape keys the evaluated mesh is the key mix, not the ``position``
    attribute, so the reference key (the Basis) gets the same positions: the
    change is visible, and keys whose values sum to one (a bake) are unaffected.
    """
    mesh = obj.data
    buf = np.ascontiguousarray(points, dtype=np.float32).reshape(-1)
    n = len(mesh.vertices)
    if len(buf) != 3 * n:
        raise ValueError(f"got {len(buf) // 3} positions; {mesh.name!r} has {n} vertices")
    if n:
        mesh.attributes["position"].data.foreach_set("vector", buf)
        keys = mesh.shape_keys
        if keys is not None and keys.reference_key is not None:
            keys.reference_key.data.foreach_set("co", buf)
    if update:
        mesh.update()


def read_vertex_group_weights(obj, name: str) -> np.ndarray:
    """Weights of one vertex group, ``(n,) float64``, 0 where a vertex is not in it.

    Raises
    ------
    core.MeshInputError
        No vertex group of that name on the object.

    Notes
    -----
    Blender 4.x/5.0 do not expose vertex-group weights as attributes to Python
    (``mesh.attributes`` does not list them, in the original or the evaluated
    mesh), and there is no ``foreach_get`` for them. The only direct path is
    ``vertex.groups``, one Python iteration per vertex: 60-80 ms per 100k
    vertices on the 2-core test machine (``benchmarks/bench_modal.py``
    measures it; BLENDER_NOTES.md's 0.2 s was a plainer loop). The solver
    operators read their groups once when they start, never per tick. (A
    Geometry Nodes "Store Named Attribute" modifier would turn the group into
    an evaluated attribute readable in bulk, at the cost of a temporary
    modifier and a depsgraph evaluation; not worth it at operator start.)
    """
    vg = obj.vertex_groups.get(name)
    if vg is None:
        have = ", ".join(repr(g.name) for g in obj.vertex_groups) or "none"
        raise core.MeshInputError(f"{obj.name!r} has no vertex group {name!r} (groups: {have})")
    gi = vg.index
    mesh = obj.data
    n = len(mesh.vertices)
    # one flat pass, no per-vertex function calls beyond the collection iteration
    pairs = [(v.index, g.weight) for v in mesh.vertices for g in v.groups if g.group == gi]
    weights = np.zeros(n, dtype=np.float64)
    if pairs:
        idx, w = zip(*pairs)
        weights[np.fromiter(idx, dtype=np.int64, count=len(idx))] = np.fromiter(w, dtype=np.float64, count=len(w))
    return weights


def write_vertex_group(obj, name: str, weights) -> bpy.types.VertexGroup:
    """Create or replace a vertex group from ``(n,)`` weights (vertices with weight 0 left out).

    One ``vg.add(indices, weight, 'REPLACE')`` per distinct weight.
    """
    w = np.asarray(weights, dtype=np.float64).ravel()
    n = len(obj.data.vertices)
    if w.shape != (n,):
        raise ValueError(f"weights have shape {w.shape}; {obj.name!r} has {n} vertices")
    vg = obj.vertex_groups.get(name)
    if vg is not None:
        obj.vertex_groups.remove(vg)
    vg = obj.vertex_groups.new(name=name)
    w32 = w.astype(np.float32)
    for value in np.unique(w32[w32 > 0]):
        vg.add(np.flatnonzero(w32 == value).tolist(), float(value), "REPLACE")
    return vg


def write_rest_shape(mesh, rest) -> None:
    """Store a :class:`core.RestShape` as three FLOAT point attributes, with the mesh signature.

    ``eps3`` is not stored: ``eps1 + eps2 + eps3 = 1``. Values are float32
    (Blender's attribute type).
    """
    write_point_attributes(
        mesh, {ATTR_REST_EPS1: rest.eps[:, 0], ATTR_REST_EPS2: rest.eps[:, 1], ATTR_REST_PHI: rest.phi}
    )
    if rest.points is not None:
        attr = mesh.attributes.get(ATTR_REST_POSITION)
        if attr is not None and (attr.data_type != "FLOAT_VECTOR" or attr.domain != "POINT"):
            mesh.attributes.remove(attr)
            attr = None
        if attr is None:
            attr = mesh.attributes.new(ATTR_REST_POSITION, "FLOAT_VECTOR", "POINT")
        attr.data.foreach_set("vector", np.ascontiguousarray(rest.points, dtype=np.float32).ravel())
    mesh[PROP_REST] = {"signature": list(mesh_signature(mesh))}


def read_rest_shape(obj_or_mesh):
    """The rest shape stored by :func:`write_rest_shape`.

    Returns
    -------
    core.RestShape

    Raises
    ------
    core.MeshInputError
        None stored, or the mesh's vertices, edges, faces or corners changed
        since it was captured.
    """
    mesh = _mesh_of(obj_or_mesh)
    names = (ATTR_REST_EPS1, ATTR_REST_EPS2, ATTR_REST_PHI)
    values = [read_point_attribute(mesh, nm) for nm in names]
    missing = [nm for nm, v in zip(names, values) if v is None]
    if missing:
        raise core.MeshInputError(
            f"{mesh.name!r} has no rest shape (missing attribute{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing)}): capture one first (Capture Rest Shape)"
        )
    stored = mesh.get(PROP_REST)
    try:
        sig = tuple(int(x) for x in stored.get("signature", ())) if stored is not None else ()
    except (AttributeError, TypeError, ValueError):  # damaged: treated as captured on an unknown mesh
        sig = ()
    now = mesh_signature(mesh)
    if sig != now:
        was = f"{sig[0]} vertices, {sig[1]} edges, {sig[2]} faces" if len(sig) == 4 else "an unknown mesh"
        raise core.MeshInputError(
            f"the rest shape of {mesh.name!r} was captured on {was}; the mesh now has {now[0]} vertices, "
            f"{now[1]} edges, {now[2]} faces: capture it again"
        )
    e1, e2, phi = values
    eps = np.stack([e1, e2, 1.0 - e1 - e2], axis=1)
    points = None
    attr = mesh.attributes.get(ATTR_REST_POSITION)
    if attr is not None and attr.data_type == "FLOAT_VECTOR" and attr.domain == "POINT":
        buf = np.empty(3 * len(mesh.vertices), dtype=np.float32)
        attr.data.foreach_get("vector", buf)
        points = buf.reshape(-1, 3).astype(np.float64)
    # without the positions (a rest shape stored before they were kept) shape memory falls
    # back to the paper's (eps, phi) targets
    return core.RestShape(eps=eps, phi=phi, points=points)


def write_point_colors(mesh, name: str, colors, make_active: bool = True) -> None:
    """Create (or overwrite) a point-domain FLOAT_COLOR attribute from ``(n, 4)`` RGBA.

    With ``make_active`` it becomes the active and the rendered colour attribute.
    """
    n = len(mesh.vertices)
    c = np.ascontiguousarray(colors, dtype=np.float32)
    if c.shape != (n, 4):
        raise ValueError(f"colors have shape {c.shape}; {mesh.name!r} needs ({n}, 4)")
    old = mesh.attributes.get(name)
    if old is not None:
        mesh.attributes.remove(old)
    attr = mesh.attributes.new(name, "FLOAT_COLOR", "POINT")
    if n:
        attr.data.foreach_set("color", c.ravel())
    if make_active:
        mesh.color_attributes.active_color_name = name
        idx = mesh.color_attributes.find(name)
        if idx >= 0:
            mesh.color_attributes.render_color_index = idx
    mesh.update()


def world_matrix(obj) -> np.ndarray:
    """``obj.matrix_world`` as a ``(4, 4) float64`` array."""
    return np.array(obj.matrix_world, dtype=np.float64)


# --------------------------------------------------------------------------- topology traffic
# (topology_ops.py, contour_ops.py: selections, every carried attribute, in-place rewrites)
_FIELD = {
    "FLOAT": "value",
    "INT": "value",
    "INT8": "value",
    "BOOLEAN": "value",
    "FLOAT_VECTOR": "vector",
    "FLOAT_COLOR": "color",
    "FLOAT2": "vector",
    "INT32_2D": "value",
    "INT16_2D": "value",
    "QUATERNION": "value",
    "FLOAT4X4": "value",
    "BYTE_COLOR": "color",
}
_DTYPE = {
    "FLOAT": (np.float32, 1),
    "INT": (np.int32, 1),
    "INT8": (np.int8, 1),
    "BOOLEAN": (bool, 1),
    "FLOAT_VECTOR": (np.float32, 3),
    "FLOAT_COLOR": (np.float32, 4),
    "FLOAT2": (np.float32, 2),
    "INT32_2D": (np.int32, 2),
    "INT16_2D": (np.int32, 2),
    "QUATERNION": (np.float32, 4),
    "FLOAT4X4": (np.float32, 16),
    "BYTE_COLOR": (np.float32, 4),
}


def domain_size(mesh, domain: str) -> int:
    """Number of elements of an attribute domain (``POINT``, ``EDGE``, ``FACE``, ``CORNER``)."""
    return {
        "POINT": len(mesh.vertices),
        "EDGE": len(mesh.edges),
        "FACE": len(mesh.polygons),
        "CORNER": len(mesh.loops),
    }[domain]


@dataclass(frozen=True)
class AttributeData:
    """One generic attribute read by :func:`read_attributes` (values in Blender's dtype, ``(size, width)``)."""

    name: str
    domain: str
    data_type: str
    values: np.ndarray


def read_selection(obj_or_mesh, domain: str) -> np.ndarray:
    """Selection flags of ``'VERT'``, ``'EDGE'`` or ``'FACE'`` elements, ``(size,) bool``.

    In edit mode the BMesh selection is flushed first (:func:`_mesh_of`).
    """
    mesh = _mesh_of(obj_or_mesh)
    coll = {"VERT": mesh.vertices, "EDGE": mesh.edges, "FACE": mesh.polygons}[domain]
    out = np.zeros(len(coll), dtype=bool)
    if len(coll):
        coll.foreach_get("select", out)
    return out


def read_attributes(mesh, domain: str, skip=()) -> tuple[list, list]:
    """Every user attribute of one domain that a topology edit can carry.

    Returns
    -------
    carried : list of AttributeData
        Scalar, vector, colour, UV (``FLOAT2``), quaternion and matrix
        attributes of the domain (``POINT``, ``EDGE``, ``FACE`` or ``CORNER``),
        internal ones (``.name``, ``position``) and ``skip`` left out.
    other : list of str
        Names of user attributes of that domain whose type cannot be carried (strings).
    """
    size = domain_size(mesh, domain)
    carried, other = [], []
    for attr in mesh.attributes:
        if attr.domain != domain or attr.name.startswith(".") or attr.name == "position" or attr.name in skip:
            continue
        spec = _DTYPE.get(attr.data_type)
        if spec is None:
            other.append(attr.name)
            continue
        dtype, width = spec
        buf = np.empty(size * width, dtype=dtype)
        if size:
            attr.data.foreach_get(_FIELD[attr.data_type], buf)
        carried.append(AttributeData(attr.name, domain, attr.data_type, buf.reshape(size, width)))
    return carried, other


def user_attribute_names(mesh, domains=("EDGE", "CORNER")) -> list:
    """Names of user (non-internal) attributes in the given domains (UV maps, face-corner colours, creases)."""
    return [a.name for a in mesh.attributes if a.domain in domains and not a.name.startswith(".")]


def write_attribute(mesh, name: str, domain: str, data_type: str, values) -> None:
    """Create (or overwrite) one attribute from ``(size,)`` or ``(size, width)`` values, in Blender's dtype."""
    dtype, width = _DTYPE[data_type]
    size = domain_size(mesh, domain)
    buf = np.ascontiguousarray(values, dtype=dtype).reshape(-1)
    if len(buf) != size * width:
        raise ValueError(f"attribute {name!r} has {len(buf) // width} values; the {domain} domain has {size}")
    old = mesh.attributes.get(name)
    if old is not None:
        mesh.attributes.remove(old)
    attr = mesh.attributes.new(name, data_type, domain)
    if size:
        attr.data.foreach_set(_FIELD[data_type], buf)


def read_face_ints(obj_or_mesh, name: str):
    """An INT face attribute as ``(f,) int32``, or None if absent."""
    mesh = _mesh_of(obj_or_mesh)
    attr = mesh.attributes.get(name)
    if attr is None or attr.domain != "FACE" or attr.data_type != "INT":
        return None
    out = np.empty(len(mesh.polygons), dtype=np.int32)
    if len(out):
        attr.data.foreach_get("value", out)
    return out


def read_vertex_groups(obj) -> tuple[list, np.ndarray]:
    """Names of all vertex groups and their weights, ``(n, g) float64`` (0 where a vertex is not in a group).

    One pass over ``vertex.groups`` (no bulk path exists: see :func:`read_vertex_group_weights`).
    """
    names = [g.name for g in obj.vertex_groups]
    mesh = obj.data
    weights = np.zeros((len(mesh.vertices), len(names)), dtype=np.float64)
    if names:
        triples = [(v.index, g.group, g.weight) for v in mesh.vertices for g in v.groups]
        if triples:
            vi, gi, w = zip(*triples)
            weights[np.asarray(vi, dtype=np.int64), np.asarray(gi, dtype=np.int64)] = np.asarray(w)
    return names, weights


def write_vertex_groups(obj, names, weights) -> None:
    """Create (or replace) vertex groups from ``(n, g)`` weights, one ``vg.add`` per distinct weight."""
    w = np.asarray(weights, dtype=np.float64).reshape(len(obj.data.vertices), len(names))
    for k, name in enumerate(names):
        write_vertex_group(obj, name, w[:, k])


def rewrite_simplex_mesh(obj, simplex: core.SimplexMesh) -> np.ndarray:
    """Replace the object's mesh geometry in place by a simplex mesh (same Mesh data-block).

    The object, its transform, its materials and the mesh's custom
    properties stay; the geometry, every attribute and the vertex groups'
    weights (and names) are cleared, so the caller writes back what it carries.
    Node ``i`` becomes vertex ``i``; the non-end faces become the polygons.

    Returns
    -------
    (g,) int32
        The simplex face of every polygon (:func:`core.to_polygons`).
    """
    mesh = obj.data
    pts, off, fv, face_ids = core.to_polygons(simplex)
    edges, corner_edges = core.to_polygon_edges(simplex)
    mesh.clear_geometry()
    mesh.vertices.add(len(pts))
    mesh.loops.add(len(fv))
    mesh.polygons.add(len(off) - 1)
    mesh.attributes["position"].data.foreach_set("vector", pts.astype(np.float32).ravel())
    mesh.attributes[".corner_vert"].data.foreach_set("value", fv.astype(np.int32))
    mesh.polygons.foreach_set("loop_start", off[:-1].astype(np.int32))
    mesh.edges.add(len(edges))
    mesh.attributes[".edge_verts"].data.foreach_set("value", np.asarray(edges, dtype=np.int32).ravel())
    if ".corner_edge" not in mesh.attributes:
        mesh.attributes.new(".corner_edge", "INT", "CORNER")
    mesh.attributes[".corner_edge"].data.foreach_set("value", np.asarray(corner_edges, dtype=np.int32))
    mesh.update()
    return face_ids
