"""``from_triangles`` after issue 15's speed work: the same dual, whichever core does what.

Past ``convert._THREAD_MIN`` triangles the conversion runs the geometry pass, the
pairing checks and the face walk on a second core while the caller labels the
components and numbers the dual's edges; a closed mesh's corner successors come
straight from the pairing. These tests hold that to the plain path: the same
arrays and caches with everything on one thread, the caches equal to what a
fresh :class:`SimplexMesh` computes from the bare arrays, and errors found while
the walk runs reported as before.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from simplex_addon.core import MeshInputError, SimplexMesh, convert, from_triangles
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.mesh import back_slots, next_corners, trace_faces
from tests.conftest import shared_file
from tests.meshes import ico_triangles


def edge_ids_of(t):
    """Undirected edge id per half-edge, as Blender's ``.corner_edge`` gives them."""
    t = np.asarray(t, dtype=np.int64)
    src = t.ravel()
    dst = np.roll(t, -1, axis=1).ravel()
    lo = np.minimum(src, dst)
    _, inv = np.unique(lo * (t.max() + 1) + (src + dst - lo), return_inverse=True)
    return inv.ravel()


def _two_spheres():
    v, t = ico_triangles(4)
    return np.vstack([v, v + [3.0, 0.0, 0.0]]), np.vstack([t, t + len(v)])


def _inputs():
    v, t = ico_triangles(6)  # 81,920 triangles: past _THREAD_MIN
    yield "icosphere", v, t
    yield "open icosphere", v, t[1:]
    yield "two spheres", *_two_spheres()
    yield "armadillo", *load_triangle_mesh(shared_file("closed/armadillo_1k.off"))
    yield "open bunny", *load_triangle_mesh(shared_file("open/bun_zipper.ply"))


def _same(a, b, what):
    assert type(a) is type(b), what
    if isinstance(a, tuple):
        assert len(a) == len(b), what
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{what}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b), what
    else:
        assert a == b, what


@pytest.mark.parametrize("with_ids", [False, True])
@pytest.mark.parametrize("name", ["icosphere", "open icosphere", "two spheres", "armadillo", "open bunny"])
def test_threaded_and_serial_conversions_agree_to_the_bit(name, with_ids, monkeypatch):
    v, t = next((v, t) for n, v, t in _inputs() if n == name)
    eids = edge_ids_of(t) if with_ids else None
    runs = []
    for threshold in (0, 10**12):  # everything past the threshold on two threads / all on one
        monkeypatch.setattr(convert, "_THREAD_MIN", threshold)
        runs.append(from_triangles(v, t, edge_ids=eids, return_info=True))
    (a, ia), (b, ib) = runs
    for k in ("points", "neighbors", "corner_faces", "face_is_end"):
        _same(getattr(a, k), getattr(b, k), k)
    assert set(a._cache) == set(b._cache)
    for k in a._cache:
        _same(a._cache[k], b._cache[k], f"cache {k}")
    for f in dataclasses.fields(ia):
        _same(getattr(ia, f.name), getattr(ib, f.name), f"info {f.name}")


@pytest.mark.parametrize("name", ["icosphere", "open icosphere", "two spheres", "armadillo", "open bunny"])
def test_cached_faces_and_components_are_what_the_bare_mesh_gives(name):
    v, t = next((v, t) for n, v, t in _inputs() if n == name)
    m = from_triangles(v, t, edge_ids=edge_ids_of(t))
    bare = SimplexMesh(m.points, m.neighbors, m.corner_faces, m.face_is_end)  # recomputes everything
    _same(m.components(), bare.components(), "components")
    _same(m._cache["back"], back_slots(m.neighbors), "back")
    nxt = next_corners(m.neighbors)
    fresh = trace_faces(nxt, m.corner_faces.ravel(), len(m.face_is_end), trust_labels=True)
    _same(m._cache["faces"], fresh, "faces")
    # what the write to Blender reads next, made beside the labelling: as a fresh mesh gives it
    _same(m._cache["face_vertices"], (fresh[1] // 3).astype(np.int32), "face_vertices")
    corners = fresh[1][np.repeat(~m.face_is_end, np.diff(fresh[0]))]
    _same(m._cache["polygon_corner_edges"], m._cache["dart_edges"][1].take(corners), "polygon corner edges")
    assert m.counts == bare.counts
    if name == "two spheres":
        assert m.counts.n_components == 2


def test_a_bad_fan_found_while_the_walk_runs_is_reported_and_the_worker_is_free(monkeypatch):
    monkeypatch.setattr(convert, "_THREAD_MIN", 0)
    v, t = _two_spheres()
    n1 = len(v) // 2
    # the second sphere touches the first at one vertex: two fans meet there
    v = v.copy()
    v[n1:] += v[0] - v[n1]
    t = np.where(t == n1, 0, t)
    for eids in (None, edge_ids_of(t)):
        with pytest.raises(MeshInputError, match="separate fans of triangles meet.*first: vertex 0"):
            from_triangles(v, t, edge_ids=eids)
    # the worker is idle again: the next conversion runs normally
    vv, tt = ico_triangles(3)
    assert from_triangles(vv, tt).n_nodes == len(tt)


def test_inward_normals_still_refused_with_the_components_labelled_beside_the_walk(monkeypatch):
    monkeypatch.setattr(convert, "_THREAD_MIN", 0)
    v, t = _two_spheres()
    t = t.copy()
    t[len(t) // 2 :] = t[len(t) // 2 :, ::-1]  # the second sphere wound inward
    with pytest.raises(MeshInputError, match="normals point inward: 1 closed components"):
        from_triangles(v, t, edge_ids=edge_ids_of(t))
    m = from_triangles(v, t, edge_ids=edge_ids_of(t), check_orientation=False)
    assert "components" not in m._cache  # labelled only when the orientation is checked
    assert m.counts.n_components == 2


def test_components_are_labelled_as_scipys_public_call_labels_them():
    # the labelling runs scipy's undirected traversal on the neighbour rows (they are symmetric);
    # it must give the count and the labels of the public strong-components call it replaced,
    # here on five spheres whose triangles are shuffled so that the components interleave
    from simplex_addon.core import mesh as mesh_module

    v, t = ico_triangles(3)
    vs = np.vstack([v + [3.0 * i, 0.0, 0.0] for i in range(5)])
    ts = np.vstack([t + i * len(v) for i in range(5)])
    ts = ts[np.random.default_rng(7).permutation(len(ts))]
    meshes = (
        from_triangles(vs, ts),
        from_triangles(*load_triangle_mesh(shared_file("open/bun_zipper.ply"))),
        # one piece: the breadth-first sweep from node 0 reaches every node and is the labelling
        from_triangles(*ico_triangles(5)),
        from_triangles(*load_triangle_mesh(shared_file("closed/kitten.nf20k.off"))),
    )
    for m in meshes:
        k, lab = mesh_module._label_components(m.neighbors)
        assert mesh_module._components_undirected is not None  # the fast path is the one tested
        _same((k, lab), mesh_module._label_components_public(m.neighbors), "components")
        assert (k, len(np.unique(lab))) == ((5, 5) if m.n_nodes == 5 * len(t) else (k, k))


def test_components_of_rows_out_of_range_never_reach_the_unchecked_traversal(monkeypatch):
    # scipy's private traversal reads any index it is given: rows out of range take the public
    # call, as every row did before
    from simplex_addon.core import mesh as mesh_module

    def private(*args):
        raise AssertionError("the unchecked traversal was given rows out of range")

    nb = from_triangles(*ico_triangles(2)).neighbors.copy()
    monkeypatch.setattr(mesh_module, "_components_undirected", private)
    monkeypatch.setattr(mesh_module, "_label_components_public", lambda nb: ("public", len(nb)))
    for bad in (len(nb), -1):
        nb[5, 1] = bad
        assert mesh_module._label_components(nb) == ("public", len(nb))


def test_the_face_walk_with_a_successor_out_of_range_raises_as_before():
    m = from_triangles(*ico_triangles(2))
    nxt = next_corners(m.neighbors)
    nxt[7] = len(nxt) + 3  # out of range: the walk takes with numpy's bounds test
    with pytest.raises(IndexError):
        trace_faces(nxt, m.corner_faces.ravel(), len(m.face_is_end), trust_labels=True)


# ---------------------------------------------------------------- the same bits as before
# SHA-256 (first 16 hex digits) of every array from_triangles returns, caches and its polygons
# give, per input, as the conversion gave them before issue 15's speed work of session 21 (the
# metamorphosis plans turn on roundings of 1e-12, so the dual must not change by a bit). If a
# change of the dual is meant, say so in the commit and put the new digests here.
def _digest(m, info) -> str:
    import hashlib

    from simplex_addon.core import to_polygon_edges, to_polygons

    d = hashlib.sha256()

    def feed(x):
        if isinstance(x, (tuple, list)):
            for y in x:
                feed(y)
        elif isinstance(x, np.ndarray):
            d.update(f"{x.dtype.str}{x.shape}".encode())
            d.update(np.ascontiguousarray(x).tobytes())
        else:
            d.update(repr(x).encode())

    feed([m.points, m.neighbors, m.corner_faces, m.face_is_end])
    for k in ("back", "faces", "components", "dart_edges"):
        feed([k, m._cache.get(k)])
    feed([getattr(info, f.name) for f in dataclasses.fields(info)])
    feed([to_polygons(m), to_polygon_edges(m), repr(m.counts)])
    return d.hexdigest()[:16]


def _golden_inputs():
    v, t = ico_triangles(6)
    yield "icosphere", v, t
    yield "open icosphere", v, t[1:]
    yield "two spheres", *_two_spheres()
    v3, t3 = ico_triangles(3)
    yield "loose vertex", np.vstack([v3, [[5.0, 5.0, 5.0]]]), t3.astype(np.int32)
    for name in ("closed/armadillo_1k.off", "closed/kitten.nf20k.off", "open/bun_zipper.ply", "open/face.obj"):
        yield name, *load_triangle_mesh(shared_file(name))


GOLDEN = {
    ("icosphere", False): "a2171798208ea62c",
    ("icosphere", True): "06130e40dc7b12ab",
    ("open icosphere", False): "daf60db78471c8c9",
    ("open icosphere", True): "3fe0397327a654e5",
    ("two spheres", False): "a327ac2d4e76074a",
    ("two spheres", True): "d97015e84969a3a3",
    ("loose vertex", False): "d064ff430309a883",
    ("loose vertex", True): "a224bfec8d7abb35",
    ("closed/armadillo_1k.off", False): "155cdb955f41e08b",
    ("closed/armadillo_1k.off", True): "0b234cb46b86066f",
    ("closed/kitten.nf20k.off", False): "60f67f708f2dfa39",
    ("closed/kitten.nf20k.off", True): "0104f20385a7d911",
    ("open/bun_zipper.ply", False): "ba27962e9775456f",
    ("open/bun_zipper.ply", True): "d7cfbf5a27b02c38",
    ("open/face.obj", False): "60ebe198ce17af60",
    ("open/face.obj", True): "7724f3e43f7bbb10",
}


@pytest.mark.parametrize("with_ids", [False, True])
@pytest.mark.parametrize(
    "name",
    [
        "icosphere",
        "open icosphere",
        "two spheres",
        "loose vertex",
        "closed/armadillo_1k.off",
        "closed/kitten.nf20k.off",
        "open/bun_zipper.ply",
        "open/face.obj",
    ],
)
def test_the_dual_has_the_same_bits_as_before_the_speed_work(name, with_ids):
    v, t = next((v, t) for n, v, t in _golden_inputs() if n == name)
    m, info = from_triangles(v, t, edge_ids=edge_ids_of(t) if with_ids else None, return_info=True)
    assert _digest(m, info) == GOLDEN[name, with_ids], "the dual's arrays changed"


def _bad_inputs():
    v, t = ico_triangles(4)
    flip = t.copy()
    flip[7] = flip[7, ::-1]  # one triangle wound the other way
    yield "winding", v, flip, "inconsistent winding"
    yield "third side", v, np.vstack([t, t[:1] + 0]), "edges shared by more than two triangles"
    flat = v.copy()
    a, b, c = t[3]
    flat[c] = 0.5 * (flat[a] + flat[b])  # triangle 3 has no area (and the winding is flipped too)
    yield "zero area and winding", flat, flip, "zero-area triangles"
    yield "inward", v, t[:, ::-1], "normals point inward"
    w, s = ico_triangles(3)
    yield "two open sheets touching", *_touching_sheets(w, s), "several boundary\nloops touch|boundary loops touch"


def _touching_sheets(v, t):
    # two open spheres (a triangle off each) whose holes share a vertex: boundary loops touch
    a = t[1:]
    b = t[1:] + len(v)
    vv = np.vstack([v, v + [3.0, 0.0, 0.0]])
    b = np.where(b == t[0, 0] + len(v), t[0, 0], b)
    return vv, np.vstack([a, b])


@pytest.mark.parametrize(
    "name", ["winding", "third side", "zero area and winding", "inward", "two open sheets touching"]
)
def test_bad_meshes_are_refused_with_the_same_words_on_one_thread_and_two(name, monkeypatch):
    # the pairing check runs after the face walk now: whatever fails first, the report is the one
    # a serial run gives (zero-area triangles, then the pairing, then the rest)
    v, t, words = next((v, t, w) for n, v, t, w in _bad_inputs() if n == name)
    for eids in (None, edge_ids_of(t)):
        msgs = []
        for threshold in (0, 10**12):
            monkeypatch.setattr(convert, "_THREAD_MIN", threshold)
            with pytest.raises(MeshInputError) as err:
                from_triangles(v, t, edge_ids=eids)
            msgs.append(str(err.value))
        assert msgs[0] == msgs[1]
        assert any(w in msgs[0] for w in words.split("|")), msgs[0]
