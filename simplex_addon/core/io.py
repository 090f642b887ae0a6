"""Reading triangle meshes and writing polygon meshes (OBJ, PLY).

Reading goes through trimesh with ``process=False`` so indices stay as stored
(trimesh merges vertices by default, which would hide the input's real
topology). trimesh writes triangles only, so the n-gon writers are here; they
are vectorised (no Python loop over faces).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import MeshInputError

__all__ = ["load_triangle_mesh", "write_polygons", "read_polygons", "POLYGON_FORMATS"]

POLYGON_FORMATS = (".obj", ".ply")


def load_triangle_mesh(path):
    """Load any triangle mesh trimesh reads, indices as stored.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    vertices : (m, 3) float64
    triangles : (t, 3) int64
        Polygons in the file are triangulated by trimesh.

    Raises
    ------
    MeshInputError
        The file is missing, unreadable, holds no faces (a point cloud), or
        holds several meshes that cannot be concatenated.
    """
    import trimesh

    p = Path(path)
    if not p.exists():
        raise MeshInputError(f"mesh file not found: {p}")
    if p.suffix.lower() == ".obj":
        # trimesh splits OBJ vertices along UV and normal seams; read position indices as stored
        from .convert import triangulate_polygons

        pts, off, fv = _read_obj(p)
        if len(off) < 2:
            raise MeshInputError(f"{p} holds no faces (0 triangles): it is a point cloud or empty, not a mesh")
        tris, _ = triangulate_polygons(off, fv)
        return pts, tris
    try:
        loaded = trimesh.load(str(p), process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types; say which file failed
        raise MeshInputError(f"cannot read {p}: {exc}") from exc
    faces = getattr(loaded, "faces", None)
    if faces is None or len(faces) == 0:
        raise MeshInputError(f"{p} holds no faces (0 triangles): it is a point cloud or empty, not a mesh")
    return np.asarray(loaded.vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)


def _read_obj(p: Path):
    """Positions and polygons of an OBJ file, position indices as stored (1-based, negatives relative)."""
    text = p.read_text(encoding="utf-8", errors="replace")
    vlines, flines = [], []
    for line in text.splitlines():  # one pass of str methods over the lines; parsing is vectorised
        if line.startswith("v "):
            vlines.append(line[2:])
        elif line.startswith("f "):
            flines.append(line[2:].split())
    try:
        pts = np.array(" ".join(vlines).split(), dtype=np.float64)
    except ValueError as exc:
        raise MeshInputError(f"cannot read {p}: bad vertex line ({exc})") from exc
    n_cols = 3 if len(vlines) == 0 else len(pts) // len(vlines)
    if n_cols * len(vlines) != len(pts) or n_cols < 3:
        raise MeshInputError(f"cannot read {p}: vertex lines have different numbers of values")
    pts = pts.reshape(len(vlines), n_cols)[:, :3]
    sizes = np.fromiter((len(f) for f in flines), dtype=np.int64, count=len(flines))
    off = np.zeros(len(flines) + 1, dtype=np.int64)
    np.cumsum(sizes, out=off[1:])
    tokens = [tok.split("/", 1)[0] for f in flines for tok in f]
    fv = np.array(tokens, dtype=np.int64) if tokens else np.zeros(0, dtype=np.int64)
    fv = np.where(fv < 0, len(pts) + fv, fv - 1)
    return pts, off.astype(np.int32), fv


def _obj_face_lines(face_offsets, face_vertices) -> str:
    fv = np.asarray(face_vertices, dtype=np.int64) + 1
    off = np.asarray(face_offsets, dtype=np.int64)
    tokens = np.char.mod("%d", fv).astype(object)
    sep = np.full(len(fv), " ", dtype=object)
    sep[off[1:] - 1] = "\n"
    head = np.full(len(off) - 1, "f ", dtype=object)
    # interleave: "f " before each face's first index, a separator after every index
    out = np.empty(len(fv) * 2 + len(head), dtype=object)
    starts = off[:-1] * 2 + np.arange(len(head))
    mask = np.ones(len(out), dtype=bool)
    mask[starts] = False
    out[starts] = head
    body = np.empty(len(fv) * 2, dtype=object)
    body[0::2] = tokens
    body[1::2] = sep
    out[mask] = body
    return "".join(out.tolist())


def write_polygons(path, points, face_offsets, face_vertices) -> Path:
    """Write a polygon mesh (n-gon faces) as ``.obj`` or binary ``.ply``.

    Parameters
    ----------
    path : str or Path
        The suffix picks the format.
    points : (n, 3) array-like of float
    face_offsets : (f + 1,) array-like of int
    face_vertices : (k,) array-like of int

    Returns
    -------
    Path

    Raises
    ------
    MeshInputError
        Unknown suffix, or a face larger than PLY's 255-vertex list limit.
    """
    p = Path(path)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    off = np.asarray(face_offsets, dtype=np.int64)
    fv = np.asarray(face_vertices, dtype=np.int64)
    suffix = p.suffix.lower()
    if suffix not in POLYGON_FORMATS:
        raise MeshInputError(f"cannot write {p.name}: use one of {', '.join(POLYGON_FORMATS)}")
    p.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".obj":
        with open(p, "w", encoding="ascii") as fh:
            fh.write(f"# simplex mesh: {len(pts)} nodes, {len(off) - 1} faces\n")
            np.savetxt(fh, pts, fmt="v %.9g %.9g %.9g")
            fh.write(_obj_face_lines(off, fv))
        return p
    sizes = np.diff(off)
    if len(sizes) and sizes.max() > 255:
        raise MeshInputError(
            f"cannot write {p.name}: {int((sizes > 255).sum())} faces have more than 255 vertices "
            f"(largest: {int(sizes.max())}); PLY face lists are limited to 255 here, use .obj"
        )
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment simplex mesh\n"
        f"element vertex {len(pts)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(sizes)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    # each face: one count byte, then its indices as int32; build one byte buffer
    nbytes = 1 + 4 * sizes
    fstart = np.zeros(len(sizes) + 1, dtype=np.int64)
    np.cumsum(nbytes, out=fstart[1:])
    buf = np.zeros(int(fstart[-1]), dtype=np.uint8)
    buf[fstart[:-1]] = sizes.astype(np.uint8)
    face_id = np.repeat(np.arange(len(sizes)), sizes)
    pos = np.arange(len(fv)) - off[:-1][face_id]
    byte0 = fstart[:-1][face_id] + 1 + 4 * pos
    idx_bytes = fv.astype("<i4").view(np.uint8).reshape(-1, 4)
    for b in range(4):
        buf[byte0 + b] = idx_bytes[:, b]
    with open(p, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(pts.astype("<f4").tobytes())
        fh.write(buf.tobytes())
    return p


def read_polygons(path):
    """Read a polygon mesh written by :func:`write_polygons` (faces kept as n-gons).

    OBJ: ``v`` and ``f`` lines (``f a/b/c`` forms accepted). PLY: read through
    trimesh is triangulating, so only this module's binary layout is parsed.

    Returns
    -------
    points : (n, 3) float64
    face_offsets : (f + 1,) int32
    face_vertices : (k,) int32
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".obj":
        pts, off, fv = _read_obj(p)
        return pts, off, fv.astype(np.int32)
    if suffix == ".ply":
        data = p.read_bytes()
        end = data.index(b"end_header\n") + len(b"end_header\n")
        header = data[:end].decode("ascii").splitlines()
        n_v = int(next(h for h in header if h.startswith("element vertex")).split()[-1])
        n_f = int(next(h for h in header if h.startswith("element face")).split()[-1])
        pts = np.frombuffer(data, dtype="<f4", count=3 * n_v, offset=end).reshape(-1, 3).astype(np.float64)
        raw = np.frombuffer(data, dtype=np.uint8, offset=end + 12 * n_v)
        sizes = np.zeros(n_f, dtype=np.int64)
        starts = np.zeros(n_f, dtype=np.int64)
        pos = 0
        for j in range(n_f):  # byte layout is sequential; sizes must be read in order
            starts[j] = pos
            sizes[j] = raw[pos]
            pos += 1 + 4 * int(raw[pos])
        off = np.zeros(n_f + 1, dtype=np.int32)
        np.cumsum(sizes, out=off[1:])
        face_id = np.repeat(np.arange(n_f), sizes)
        k = np.arange(int(sizes.sum())) - off[:-1][face_id]
        b0 = starts[face_id] + 1 + 4 * k
        idx = raw[b0[:, None] + np.arange(4)].copy().view("<i4").ravel()
        return pts, off, idx.astype(np.int32)
    raise MeshInputError(f"cannot read {p.name}: use one of {', '.join(POLYGON_FORMATS)}")
