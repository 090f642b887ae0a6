"""Reading triangle meshes and writing polygon meshes (OBJ, PLY).

Reading goes through trimesh with ``process=False`` so indices stay as stored
(trimesh merges vertices by default, which would hide the input's real
topology). trimesh writes triangles only, so the n-gon writers are here; they
are vectorised (no Python loop over faces).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .convert import triangulate_polygons
from .errors import MeshInputError, ParameterError

__all__ = [
    "load_triangle_mesh",
    "write_polygons",
    "read_polygons",
    "atomic_path",
    "POLYGON_FORMATS",
    "up_axis",
    "Z_UP_SUFFIXES",
]

POLYGON_FORMATS = (".obj", ".ply")


def _check_input_file(p: Path) -> None:
    if not p.exists():
        raise MeshInputError(f"mesh file not found: {p}")
    if p.is_dir():
        raise MeshInputError(f"{p} is a directory, not a mesh file")


def load_triangle_mesh(path):
    """Load any triangle mesh trimesh reads, indices as stored.

    OBJ and PLY are read here (position indices as stored; PLY in ASCII,
    binary little- or big-endian, float or double); other formats through
    trimesh with ``process=False``.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    vertices : (m, 3) float64
    triangles : (t, 3) int64
        Polygons in the file are fan-triangulated.

    Raises
    ------
    MeshInputError
        The file is missing, a directory, unreadable or malformed (naming the
        line or element), holds no faces (a point cloud), or holds several
        meshes that cannot be concatenated.
    """
    import trimesh  # lazily: 0.45 s to import, and Blender registers the add-on without it

    p = Path(path)
    _check_input_file(p)
    if p.suffix.lower() in POLYGON_FORMATS:
        # trimesh splits OBJ vertices along UV and normal seams; read position indices as stored
        pts, off, fv = read_polygons(p)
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
    v = np.asarray(loaded.vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    _check_indices(p, f.ravel(), np.arange(0, f.size + 1, 3), len(v))
    return v, f


def _check_indices(p, fv, off, n_points) -> None:
    bad = (fv < 0) | (fv >= n_points)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        face = int(np.searchsorted(np.asarray(off), k, side="right") - 1)
        raise MeshInputError(
            f"cannot read {p}: {int(bad.sum())} face indices out of range 0..{n_points - 1} "
            f"(first: face {face} refers to vertex {int(fv[k])})"
        )


def _read_text(p: Path) -> str:
    data = p.read_bytes()
    if b"\0" in data[:65536]:
        raise MeshInputError(f"cannot read {p}: it is a binary file, not text")
    return data.decode("utf-8", errors="replace")


def _read_obj(p: Path):
    """Positions and polygons of an OBJ file, position indices as stored (1-based, negatives relative).

    Keywords may be indented by spaces or tabs, values separated by any
    whitespace, and a line ending in a backslash continues on the next.
    """
    _check_input_file(p)
    text = _read_text(p).replace("\\\r\n", " ").replace("\\\n", " ")
    vtok, flines, fline_no = [], [], []
    for ln, line in enumerate(text.splitlines(), 1):  # one pass of str methods; parsing is vectorised
        parts = line.split()
        if not parts:
            continue
        key = parts[0]
        if key == "v":
            if len(parts) < 4:
                raise MeshInputError(f"cannot read {p}: line {ln}: a vertex needs 3 coordinates, got {line.strip()!r}")
            vtok.extend(parts[1:4])
        elif key == "f":
            flines.append(parts[1:])
            fline_no.append(ln)
    try:
        pts = np.array(vtok, dtype=np.float64).reshape(-1, 3)
    except ValueError:
        bad = next(k for k, t in enumerate(vtok) if not _is_float(t))
        raise MeshInputError(
            f"cannot read {p}: vertex {bad // 3 + 1} has a coordinate {vtok[bad]!r} that is not a number"
        ) from None
    sizes = np.fromiter((len(f) for f in flines), dtype=np.int64, count=len(flines))
    off = np.zeros(len(flines) + 1, dtype=np.int64)
    np.cumsum(sizes, out=off[1:])
    tokens = [tok.split("/", 1)[0] for f in flines for tok in f]
    try:
        fv = np.array(tokens, dtype=np.int64) if tokens else np.zeros(0, dtype=np.int64)
    except ValueError:
        k = next(k for k, t in enumerate(tokens) if not t.lstrip("-").isdigit())
        face = int(np.searchsorted(off, k, side="right") - 1)
        raise MeshInputError(
            f"cannot read {p}: line {fline_no[face]}: face index {tokens[k]!r} is not an integer"
        ) from None
    if (fv == 0).any():
        face = int(np.searchsorted(off, int(np.flatnonzero(fv == 0)[0]), side="right") - 1)
        raise MeshInputError(f"cannot read {p}: line {fline_no[face]}: face index 0 (OBJ indices start at 1)")
    fv = np.where(fv < 0, len(pts) + fv, fv - 1)
    if len(fv):
        bad = (fv < 0) | (fv >= len(pts))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            face = int(np.searchsorted(off, k, side="right") - 1)
            raise MeshInputError(
                f"cannot read {p}: {int(bad.sum())} face indices out of range 1..{len(pts)} "
                f"(first: line {fline_no[face]}, index {tokens[k]})"
            )
    if not np.isfinite(pts).all():
        i = int(np.flatnonzero(~np.isfinite(pts).all(axis=1))[0])
        raise MeshInputError(
            f"cannot read {p}: {int((~np.isfinite(pts).all(axis=1)).sum())} vertices are not "
            f"finite (first: vertex {i + 1})"
        )
    return pts, off.astype(np.int32), fv


def _is_float(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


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


@contextmanager
def atomic_path(path):
    """A temporary path beside ``path`` (same name, in a hidden folder) renamed onto it when the block ends.

    Nothing appears at ``path`` unless the block succeeds; on an error the
    temporary file is removed. The rename is atomic (same file system).

    Raises
    ------
    MeshInputError
        The folder cannot be made or written (a file in the way, read-only).
    """
    p = Path(path)
    tmpdir = None
    try:
        _check_output_dir(p)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmpdir = Path(tempfile.mkdtemp(prefix=".simplex-tmp-", dir=p.parent))
        tmp = tmpdir / p.name
        yield tmp
        if not tmp.exists():
            raise MeshInputError(f"cannot write {p}: nothing was written")
        os.replace(tmp, p)
    except OSError as exc:
        raise MeshInputError(f"cannot write {p}: {exc.strerror or exc}") from None
    finally:
        if tmpdir is not None:
            shutil.rmtree(tmpdir, ignore_errors=True)


def _check_output_dir(p: Path) -> None:
    """Say which part of an output path is in the way before anything is written."""
    if p.is_dir():
        raise MeshInputError(f"cannot write {p}: it is a directory")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise MeshInputError(f"cannot write {p}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise MeshInputError(f"cannot write {p}: {parent} is not writable")
            return


def write_polygons(path, points, face_offsets, face_vertices) -> Path:
    """Write a polygon mesh (n-gon faces) as ``.obj`` or binary ``.ply``, exactly and atomically.

    Positions are written as float64: PLY ``double``, OBJ with 17 significant
    digits, so reading the file back gives the same bits. The file is written
    beside its place and renamed there: a failure leaves no partial file.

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
        Unknown suffix, non-finite positions, a face larger than PLY's
        255-vertex list limit, or a place that cannot be written.
    """
    p = Path(path)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    off = np.asarray(face_offsets, dtype=np.int64)
    fv = np.asarray(face_vertices, dtype=np.int64)
    suffix = p.suffix.lower()
    if suffix not in POLYGON_FORMATS:
        raise MeshInputError(f"cannot write {p.name}: use one of {', '.join(POLYGON_FORMATS)}")
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise MeshInputError(
            f"cannot write {p.name}: {int(bad.sum())} positions are not finite "
            f"(first: node {int(np.flatnonzero(bad)[0])})"
        )
    sizes = np.diff(off)
    if suffix == ".ply" and len(sizes) and sizes.max() > 255:
        raise MeshInputError(
            f"cannot write {p.name}: {int((sizes > 255).sum())} faces have more than 255 vertices "
            f"(largest: {int(sizes.max())}); PLY face lists are limited to 255 here, use .obj"
        )
    with atomic_path(p) as tmp:
        if suffix == ".obj":
            with open(tmp, "w", encoding="ascii") as fh:
                fh.write(f"# simplex mesh: {len(pts)} nodes, {len(off) - 1} faces\n")
                np.savetxt(fh, pts, fmt="v %.17g %.17g %.17g")
                fh.write(_obj_face_lines(off, fv))
        else:
            _write_ply(tmp, pts, off, fv, sizes)
    return p


def _write_ply(tmp, pts, off, fv, sizes) -> None:
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment simplex mesh\n"
        f"element vertex {len(pts)}\nproperty double x\nproperty double y\nproperty double z\n"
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
    with open(tmp, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(pts.astype("<f8").tobytes())
        fh.write(buf.tobytes())


_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


def _ply_header(p: Path, data: bytes):
    end = -1
    for marker in (b"end_header\n", b"end_header\r\n"):
        k = data.find(marker)
        if k >= 0:
            end = k + len(marker)
            break
    if not data.startswith(b"ply") or end < 0:
        raise MeshInputError(f"cannot read {p}: not a PLY file (no 'ply' ... 'end_header' header)")
    lines = data[:end].decode("ascii", errors="replace").splitlines()
    fmt, elements = None, []
    for ln, line in enumerate(lines, 1):
        f = line.split()
        if not f or f[0] in ("ply", "comment", "obj_info", "end_header"):
            continue
        try:
            if f[0] == "format":
                fmt = f[1]
            elif f[0] == "element":
                elements.append((f[1], int(f[2]), []))
            elif f[0] == "property":
                if f[1] == "list":
                    elements[-1][2].append((f[4], _PLY_TYPES[f[2]], _PLY_TYPES[f[3]]))
                else:
                    elements[-1][2].append((f[2], _PLY_TYPES[f[1]], None))
            else:
                raise MeshInputError(f"cannot read {p}: header line {ln}: unknown keyword {f[0]!r}")
        except (IndexError, ValueError, KeyError):
            raise MeshInputError(f"cannot read {p}: header line {ln} is malformed: {line!r}") from None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise MeshInputError(f"cannot read {p}: unknown PLY format {fmt!r}")
    if any(n < 0 for _, n, _ in elements):
        raise MeshInputError(f"cannot read {p}: a negative element count in the header")
    return fmt, elements, end


def _read_ply(p: Path):
    """Vertices and polygons of a PLY file (ASCII or binary, any scalar types); other elements skipped."""
    data = p.read_bytes()
    fmt, elements, end = _ply_header(p, data)
    names = [e[0] for e in elements]
    if "vertex" not in names:
        raise MeshInputError(f"cannot read {p}: no 'vertex' element")
    pts = np.zeros((0, 3))
    off = np.zeros(1, dtype=np.int64)
    fv = np.zeros(0, dtype=np.int64)
    if fmt == "ascii":
        tokens = data[end:].split()
        pos = 0
        for name, count, props in elements:
            has_list = any(t is not None for _, _, t in props)
            if not has_list:
                width = len(props)
                chunk = tokens[pos : pos + count * width]
                if len(chunk) < count * width:
                    raise MeshInputError(
                        f"cannot read {p}: the file ends inside element {name!r} "
                        f"({len(chunk) // max(width, 1)} of {count} rows)"
                    )
                try:
                    rows = np.array(chunk, dtype=np.float64).reshape(count, width)
                except ValueError:
                    raise MeshInputError(
                        f"cannot read {p}: element {name!r} holds a value that is not a number"
                    ) from None
                pos += count * width
                if name == "vertex":
                    pts = _xyz(p, rows, props)
                continue
            # rows with lists: walk them (one Python step per row, as the counts are in the data)
            sizes, idx = [], []
            try:
                for _ in range(count):
                    for pname, _ptype, itype in props:
                        if itype is None:
                            pos += 1
                            continue
                        n = int(tokens[pos])
                        items = tokens[pos + 1 : pos + 1 + n]
                        if len(items) < n:
                            raise IndexError
                        if name == "face" and pname in ("vertex_indices", "vertex_index"):
                            sizes.append(n)
                            idx.extend(items)
                        pos += 1 + n
            except (IndexError, ValueError):
                raise MeshInputError(
                    f"cannot read {p}: element {name!r} is truncated or malformed (row {len(sizes)} of {count})"
                ) from None
            if name == "face":
                off = np.zeros(len(sizes) + 1, dtype=np.int64)
                np.cumsum(sizes, out=off[1:])
                try:
                    fv = np.array(idx, dtype=np.int64)
                except ValueError:
                    raise MeshInputError(f"cannot read {p}: a face index is not an integer") from None
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        pos = end
        for name, count, props in elements:
            has_list = any(t is not None for _, _, t in props)
            if not has_list:
                dt = np.dtype([(f"{k}_{pn}", order + pt) for k, (pn, pt, _) in enumerate(props)])
                need = dt.itemsize * count
                if pos + need > len(data):
                    raise MeshInputError(
                        f"cannot read {p}: the file ends inside element {name!r} "
                        f"({(len(data) - pos) // max(dt.itemsize, 1)} of {count} rows)"
                    )
                rec = np.frombuffer(data, dtype=dt, count=count, offset=pos)
                pos += need
                if name == "vertex":
                    rows = (
                        np.stack([rec[n].astype(np.float64) for n in dt.names], axis=1)
                        if count
                        else np.zeros((0, len(props)))
                    )
                    pts = _xyz(p, rows, props)
                continue
            res = _binary_lists(p, data, pos, name, count, props, order)
            pos = res[0]
            if name == "face":
                off, fv = res[1], res[2]
    if len(off) > 1:
        _check_indices(p, fv, off, len(pts))
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise MeshInputError(
            f"cannot read {p}: {int(bad.sum())} vertices are not finite (first: vertex {int(np.flatnonzero(bad)[0])})"
        )
    return pts, off.astype(np.int32), fv


def _xyz(p, rows, props):
    names = [pn for pn, _, _ in props]
    try:
        cols = [names.index(c) for c in ("x", "y", "z")]
    except ValueError:
        raise MeshInputError(
            f"cannot read {p}: the vertex element has no x, y, z (properties: {', '.join(names)})"
        ) from None
    return np.ascontiguousarray(rows[:, cols], dtype=np.float64)


def _binary_lists(p, data, pos, name, count, props, order):
    """Rows of a binary element with list properties: (end position, face offsets, face vertices)."""
    scalar_size = {k: np.dtype(t).itemsize for k, (_, t, it) in enumerate(props) if it is None}
    lists = [(k, np.dtype(order + t), np.dtype(order + it)) for k, (_, t, it) in enumerate(props) if it is not None]
    want = next(
        (
            k
            for k, (pn, _, it) in enumerate(props)
            if it is not None and name == "face" and pn in ("vertex_indices", "vertex_index")
        ),
        None,
    )
    simple = len(props) == 1 and want == 0
    if simple and count:
        # one list per row (the usual face element): fixed-size rows are read in one go
        ct, it = lists[0][1], lists[0][2]
        if pos + ct.itemsize > len(data):
            raise MeshInputError(f"cannot read {p}: the file ends inside element {name!r} (row 0 of {count})")
        n0 = int(np.frombuffer(data, dtype=ct, count=1, offset=pos)[0])
        row = ct.itemsize + n0 * it.itemsize
        if pos + row * count <= len(data):
            block = np.frombuffer(data, dtype=np.uint8, count=row * count, offset=pos).reshape(count, row)
            counts = block[:, : ct.itemsize].copy().view(ct).ravel()
            if (counts == n0).all():
                fv = block[:, ct.itemsize :].copy().view(it).reshape(-1).astype(np.int64)
                off = np.arange(0, n0 * count + 1, n0, dtype=np.int64) if n0 else np.zeros(count + 1, dtype=np.int64)
                return pos + row * count, off, fv
    min_row = sum(scalar_size.values()) + sum(ct.itemsize for _, ct, _ in lists)
    if count * max(min_row, 1) > len(data) - pos:  # before allocating: a header can claim anything
        raise MeshInputError(
            f"cannot read {p}: the header promises {count:,} rows of element {name!r}; "
            f"the file holds at most {(len(data) - pos) // max(min_row, 1):,}"
        )
    sizes = np.zeros(count, dtype=np.int64)
    starts = np.zeros(count, dtype=np.int64)
    view = memoryview(data)
    try:
        for j in range(count):  # variable rows: the counts are in the data, read in order
            for k, (_pn, t, it) in enumerate(props):
                if it is None:
                    pos += scalar_size[k]
                    continue
                ct, itd = np.dtype(order + t), np.dtype(order + it)
                n = int(np.frombuffer(view, dtype=ct, count=1, offset=pos)[0])
                if k == want:
                    sizes[j] = n
                    starts[j] = pos + ct.itemsize
                pos += ct.itemsize + n * itd.itemsize
                if pos > len(data) or n < 0:
                    raise ValueError
    except ValueError:
        raise MeshInputError(f"cannot read {p}: the file ends inside element {name!r} (row {j} of {count})") from None
    if want is None:
        return pos, np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    itd = np.dtype(order + props[want][2])
    off = np.zeros(count + 1, dtype=np.int64)
    np.cumsum(sizes, out=off[1:])
    face_id = np.repeat(np.arange(count), sizes)
    k = np.arange(int(off[-1])) - off[:-1][face_id]
    b0 = starts[face_id] + itd.itemsize * k
    raw = np.frombuffer(data, dtype=np.uint8)
    fv = raw[b0[:, None] + np.arange(itd.itemsize)].copy().view(itd).ravel().astype(np.int64)
    return pos, off, fv


def read_polygons(path):
    """Read a polygon mesh (faces kept as n-gons) from ``.obj`` or ``.ply``.

    OBJ: ``v`` and ``f`` lines (``f a/b/c`` forms, tabs, indentation and
    continued lines accepted). PLY: ASCII, binary little- or big-endian, any
    scalar types (float, double, ...); elements other than vertex and face
    are skipped.

    Returns
    -------
    points : (n, 3) float64
    face_offsets : (f + 1,) int32
    face_vertices : (k,) int32

    Raises
    ------
    MeshInputError
        Missing file, a directory, another format, or malformed content
        (naming the line, element or index).
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in POLYGON_FORMATS:
        raise MeshInputError(f"cannot read {p.name}: use one of {', '.join(POLYGON_FORMATS)}")
    _check_input_file(p)
    try:
        if suffix == ".obj":
            pts, off, fv = _read_obj(p)
        else:
            pts, off, fv = _read_ply(p)
    except OSError as exc:
        raise MeshInputError(f"cannot read {p}: {exc.strerror or exc}") from None
    sizes = np.diff(off)
    if (sizes < 3).any():  # (Blender crashes on a polygon of two corners: refuse it here)
        j = int(np.flatnonzero(sizes < 3)[0])
        raise MeshInputError(
            f"cannot read {p}: {int((sizes < 3).sum())} faces have fewer than three vertices "
            f"(first: face {j}, {int(sizes[j])} vertices)"
        )
    return pts, off, fv.astype(np.int32)


#: file kinds whose up axis is Z (CAD formats, Blender's own); every other mesh, scan and point file is Y-up
Z_UP_SUFFIXES = (".stl", ".3mf", ".blend")


def up_axis(path, stated: str = "auto") -> str:
    """The up axis of a data file: one rule for every command (``fit``, ``morph``, ``turntable``).

    ``stated`` ``"Y"`` or ``"Z"`` is used as given. ``"auto"`` is ``"Z"`` for
    STL, 3MF and .blend files and ``"Y"`` for everything else: OBJ and glTF
    are Y-up by their specifications (Blender's importers turn them the same
    way), and the scanned and benchmark data sets (Stanford PLY and ``.conf``
    range scans, OFF meshes such as the bunny, the armadillo, the kitten) are
    Y-up by custom. A Y-up object is stood up in Blender's Z-up world by a
    +90 degree turn about X.

    Raises
    ------
    ParameterError
        ``stated`` is not ``"auto"``, ``"Y"`` or ``"Z"``.
    """
    if stated in ("Y", "Z"):
        return stated
    if stated != "auto":
        raise ParameterError(f"up axis must be auto, Y or Z; got {stated!r}")
    return "Z" if Path(path).suffix.lower() in Z_UP_SUFFIXES else "Y"
