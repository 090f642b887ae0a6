"""object.simplex_convert under the real bpy: counts, attributes, options, the original untouched."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from blender_helpers import add_mesh_object, assert_same, icosphere, scene_state, snapshot

from simplex_addon import core
from simplex_addon.operators import bridge


def degrees(obj):
    a = bridge.read_mesh_arrays(obj)
    return np.bincount(a.edges.ravel(), minlength=len(a.points))


def test_icosahedron_becomes_dodecahedron(ico):
    src = add_mesh_object("Ico", *ico)
    assert bpy.ops.object.simplex_convert(store_curvature=True) == {"FINISHED"}
    obj = bpy.data.objects["Ico_simplex"]
    mesh = obj.data
    assert bpy.context.active_object == obj and obj.select_get() and not src.select_get()
    assert (len(mesh.vertices), len(mesh.edges), len(mesh.polygons)) == (20, 30, 12)
    assert (np.diff(bridge.read_mesh_arrays(obj).face_offsets) == 5).all()  # 12 pentagons
    assert (degrees(obj) == 3).all()
    assert not mesh.validate(verbose=False)  # validate() returns True when it had to fix something
    counts, fresh = bridge.cached_counts(obj)
    assert fresh and {k: counts[k] for k in ("nodes", "faces", "ends", "genus")} == {
        "nodes": 20,
        "faces": 12,
        "ends": 0,
        "genus": 0,
    }
    assert bridge.is_simplex(obj) and not bridge.is_simplex(src)
    # node i sits at the centroid of triangle i (centroid placement, the default)
    v, t = ico
    np.testing.assert_allclose(bridge.read_mesh_arrays(obj).points, v[t].mean(axis=1), atol=1e-6)
    np.testing.assert_array_equal(bridge.read_point_attribute(obj, bridge.ATTR_SOURCE_TRIANGLE), np.arange(20))
    phi = bridge.read_point_attribute(obj, bridge.ATTR_PHI)
    h = bridge.read_point_attribute(obj, bridge.ATTR_MEAN_CURVATURE)
    assert phi.shape == h.shape == (20,)
    # convex and regular: every simplex angle equal and positive, H = 1/R of the node sphere
    assert (phi > 0).all() and np.ptp(phi) < 1e-5
    r_nodes = np.linalg.norm(v[t].mean(axis=1), axis=1)
    np.testing.assert_allclose(h, 1.0 / r_nodes, rtol=1e-4)


def test_report_names_counts(ico, capfd):
    add_mesh_object("Ico", *ico)
    bpy.ops.object.simplex_convert()
    out = capfd.readouterr().out
    assert "Ico_simplex: 20 nodes, 12 faces, 0 ends, genus 0" in out


def test_original_untouched_and_transform_and_collections(ico):
    coll = bpy.data.collections.new("Stuff")
    bpy.context.scene.collection.children.link(coll)
    src = add_mesh_object("Ico", *ico, collection=coll)
    bpy.context.scene.collection.objects.link(src)  # in two collections
    src.location = (1.0, 2.0, 3.0)
    src.rotation_euler = (0.1, 0.2, 0.3)
    src.scale = (2.0, 2.0, 0.5)
    bpy.context.view_layer.update()
    before = snapshot(src)
    bpy.ops.object.simplex_convert()
    assert_same(before, snapshot(src))
    new = bpy.data.objects["Ico_simplex"]
    bpy.context.view_layer.update()
    np.testing.assert_allclose(np.array(new.matrix_world), np.array(src.matrix_world), atol=1e-6)
    assert {c.name for c in new.users_collection} == {c.name for c in src.users_collection}


def test_quads_are_triangulated_by_blender():
    bpy.ops.mesh.primitive_cube_add()  # 8 vertices, 6 quads -> 12 loop triangles
    bpy.ops.object.simplex_convert()
    obj = bpy.data.objects["Cube_simplex"]
    assert len(obj.data.vertices) == 12
    assert len(obj.data.polygons) == 8  # one face per cube vertex
    assert (degrees(obj) == 3).all()
    assert bridge.read_simplex_mesh(obj).genus == 0


def test_apply_modifiers_uses_the_evaluated_mesh(ico):
    src = add_mesh_object("Ico", *ico)
    mod = src.modifiers.new("Subdiv", "SUBSURF")
    mod.levels = 1  # 20 triangles -> 60 quads -> 120 triangles
    bpy.ops.object.simplex_convert(apply_modifiers=True)
    assert len(bpy.data.objects["Ico_simplex"].data.vertices) == 120
    bpy.context.view_layer.objects.active = src
    bpy.ops.object.simplex_convert(apply_modifiers=False)
    assert len(bpy.data.objects["Ico_simplex.001"].data.vertices) == 20
    assert len(src.modifiers) == 1 and len(src.data.vertices) == 12


@pytest.mark.parametrize("placement", core.PLACEMENTS)
def test_placements(placement):
    v, t = icosphere(1)
    v = v * np.array([1.0, 0.6, 0.3])  # irregular triangles: the placements differ
    add_mesh_object("Ell", v, t)
    bpy.ops.object.simplex_convert(placement=placement)
    got = bridge.read_mesh_arrays(bpy.data.objects["Ell_simplex"]).points
    want = core.from_triangles(v, t, placement=placement).points
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_open_mesh_ends_are_holes(ico):
    v, t = ico
    add_mesh_object("Open", v, t[1:])  # one triangle removed: one boundary loop of 3 edges
    bpy.ops.object.simplex_convert()
    obj = bpy.data.objects["Open_simplex"]
    counts, _ = bridge.cached_counts(obj)
    assert counts["ends"] == 1 and counts["nodes"] == 19 + 3
    assert len(obj.data.polygons) == 12  # the end is not a polygon
    assert (degrees(obj) == 3).all()
    s = bridge.read_simplex_mesh(obj)
    assert s.n_ends == 1 and s.n_faces == 13
    src_tri = bridge.read_point_attribute(obj, bridge.ATTR_SOURCE_TRIANGLE)
    np.testing.assert_array_equal(src_tri, np.r_[np.arange(19), [-1, -1, -1]])


@pytest.mark.parametrize(
    "rel, genus, ends",
    [
        ("closed/torus.off", 1, 0),
        ("closed/eight.off", 2, 0),
        ("closed/bunny.off", 0, 0),
        ("open/lion.off", 0, 1),
        ("open/halftunnel.off", 0, 3),
    ],
)
def test_shared_data(rel, genus, ends):
    import trimesh
    from conftest_paths import shared_file

    m = trimesh.load(shared_file(rel), process=False)
    add_mesh_object("Data", m.vertices, m.faces)
    bpy.ops.object.simplex_convert()
    obj = bpy.data.objects["Data_simplex"]
    counts, fresh = bridge.cached_counts(obj)
    assert fresh and counts["genus"] == genus and counts["ends"] == ends
    assert (degrees(obj) == 3).all()
    # the edges (numbered like the source's, boundary loops after) are a valid Blender mesh
    assert not obj.data.validate(verbose=False)
    s = bridge.read_simplex_mesh(obj)
    assert (s.genus, s.n_ends, s.n_nodes) == (genus, ends, counts["nodes"])


# ------------------------------------------------------------------------- bad input


def _non_manifold():
    v, t = icosphere(0)
    # a fin: a third triangle on edge t[0][0]-t[0][1]
    v = np.r_[v, [[2.0, 2.0, 2.0]]]
    return v, np.r_[t, [[t[0][1], t[0][0], len(v) - 1]]], "mesh is not manifold"


def _flipped():
    v, t = icosphere(0)
    t = t.copy()
    t[3] = t[3][::-1]
    return v, t, "inconsistent winding"


def _nan():
    v, t = icosphere(0)
    return v, t, "not finite"


def _inward():
    v, t = icosphere(0)
    return v, t[:, ::-1].copy(), "normals point inward"


@pytest.mark.parametrize("case", [_non_manifold, _flipped, _nan, _inward], ids=lambda f: f.__name__[1:])
def test_bad_input_reports_error_and_leaves_scene(case):
    v, t, message = case()
    src = add_mesh_object("Bad", v, t)
    if case is _nan:  # Blender stores what it is given: write the NaN through foreach_set
        pos = np.empty(3 * len(v), dtype=np.float32)
        src.data.attributes["position"].data.foreach_get("vector", pos)
        pos[3 * 5 + 1] = np.nan
        src.data.attributes["position"].data.foreach_set("vector", pos)
    before, state = snapshot(src), scene_state()
    with pytest.raises(RuntimeError, match=r"Error: Cannot convert 'Bad': .*" + message):
        bpy.ops.object.simplex_convert()
    assert scene_state() == state
    after = snapshot(src)
    if case is _nan:  # NaN != NaN: compare the pattern
        np.testing.assert_array_equal(np.isnan(after.pop("points")), np.isnan(before.pop("points")))
    assert_same(before, after)


def test_nan_message_names_the_vertex():
    v, t = icosphere(0)
    src = add_mesh_object("Bad", v, t)
    pos = np.empty(3 * len(v), dtype=np.float32)
    src.data.attributes["position"].data.foreach_get("vector", pos)
    pos[3 * 7] = np.nan
    src.data.attributes["position"].data.foreach_set("vector", pos)
    with pytest.raises(RuntimeError, match=r"1 vertices .*first: vertex 7"):
        bpy.ops.object.simplex_convert()


def test_empty_mesh_reports_error():
    mesh = bpy.data.meshes.new("Empty")
    obj = bpy.data.objects.new("Empty", mesh)
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    state = scene_state()
    with pytest.raises(RuntimeError, match=r"Error: .*mesh is empty"):
        bpy.ops.object.simplex_convert()
    assert scene_state() == state


def test_poll_fails_without_a_mesh_object(ico):
    with pytest.raises(RuntimeError, match="poll"):
        bpy.ops.object.simplex_convert()  # nothing active
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    bpy.context.scene.collection.objects.link(cam)
    bpy.context.view_layer.objects.active = cam
    assert not bpy.ops.object.simplex_convert.poll()
    with pytest.raises(RuntimeError, match="poll"):
        bpy.ops.object.simplex_convert()
    with pytest.raises(RuntimeError, match="poll"):
        bpy.ops.object.simplex_to_triangles()


def test_poll_fails_in_edit_mode(ico):
    add_mesh_object("Ico", *ico)
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        assert not bpy.ops.object.simplex_convert.poll()
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    assert bpy.ops.object.simplex_convert.poll()


# ---------------------------------------------------------------------------- repair


def test_repair_fixes_flipped_winding_and_reports_it(capfd):
    v, t, _ = _flipped()
    src = add_mesh_object("Flip", v, t)
    before = snapshot(src)
    with pytest.raises(RuntimeError, match="inconsistent winding"):
        bpy.ops.object.simplex_convert(repair=False)
    capfd.readouterr()
    assert bpy.ops.object.simplex_convert(repair=True) == {"FINISHED"}
    out = capfd.readouterr().out
    assert "repair: flipped 1 triangle" in out
    obj = bpy.data.objects["Flip_simplex"]
    assert bridge.read_simplex_mesh(obj).validate().counts.n_faces == 12
    assert_same(before, snapshot(src))  # the repair works on a copy


def test_repair_welds_a_seam(capfd):
    v, t = icosphere(1)
    # unweld vertex 0: the triangles of one half of its fan use a copy of it
    fan = np.flatnonzero((t == 0).any(axis=1))
    v2 = np.r_[v, v[:1]]
    t2 = t.copy()
    half = fan[: len(fan) // 2]
    t2[half] = np.where(t2[half] == 0, len(v), t2[half])
    add_mesh_object("Seam", v2, t2)
    with pytest.raises(RuntimeError, match="Error: Cannot convert 'Seam'"):
        bpy.ops.object.simplex_convert()
    capfd.readouterr()
    bpy.ops.object.simplex_convert(repair=True, weld=True, weld_distance=1e-5)
    assert "welded 1 vertex" in capfd.readouterr().out
    counts, _ = bridge.cached_counts(bpy.data.objects["Seam_simplex"])
    assert (counts["nodes"], counts["faces"], counts["ends"]) == (80, 42, 0)


def test_repair_removes_zero_area_triangles(ico, capfd):
    v, t = ico
    v2 = np.r_[v, [(v[t[0, 0]] + v[t[0, 1]]) / 2]]  # a sliver: the midpoint of an edge
    t2 = np.r_[t, [[t[0, 0], t[0, 1], len(v)]]]
    add_mesh_object("Sliver", v2, t2)
    with pytest.raises(RuntimeError, match="zero-area|not manifold|winding"):
        bpy.ops.object.simplex_convert()
    capfd.readouterr()
    bpy.ops.object.simplex_convert(repair=True)
    assert "removed 1 zero-area triangle" in capfd.readouterr().out
    assert len(bpy.data.objects["Sliver_simplex"].data.vertices) == 20


def test_repair_cuts_a_moebius_band_open(capfd):
    n = 12
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    top = np.c_[np.cos(a) * (1 + 0.3 * np.cos(a / 2)), np.sin(a) * (1 + 0.3 * np.cos(a / 2)), 0.3 * np.sin(a / 2)]
    bot = np.c_[np.cos(a) * (1 - 0.3 * np.cos(a / 2)), np.sin(a) * (1 - 0.3 * np.cos(a / 2)), -0.3 * np.sin(a / 2)]
    v = np.r_[top, bot]
    i = np.arange(n - 1)
    t = np.r_[np.c_[i, i + 1, n + i], np.c_[i + 1, n + i + 1, n + i]]
    # the half twist: the last quad joins top n-1 to bottom 0 and bottom n-1 to top 0
    t = np.r_[t, [[n - 1, n, 2 * n - 1], [n, 0, 2 * n - 1]]]
    add_mesh_object("Moebius", v, t)
    with pytest.raises(RuntimeError, match=r"Error: Cannot convert 'Moebius': inconsistent winding"):
        bpy.ops.object.simplex_convert(repair=False)
    capfd.readouterr()
    assert bpy.ops.object.simplex_convert(repair=True) == {"FINISHED"}
    assert "cut 1 edge open to orient a one-sided band" in capfd.readouterr().out
    c = bridge.read_simplex_mesh(bpy.data.objects["Moebius_simplex"]).validate().counts
    assert (c.n_components, c.n_ends) == (1, 1)


def test_default_convert_writes_its_own_edges_and_no_curvature(ico):
    add_mesh_object("Ico", *ico)
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    obj = bpy.data.objects["Ico_simplex"]
    assert not obj.data.validate(verbose=False)
    names = {a.name for a in obj.data.attributes}
    assert bridge.ATTR_SOURCE_TRIANGLE in names and bridge.ATTR_PHI not in names
    # the edges we hand to Blender are the ones it would have computed itself
    a = bridge.read_mesh_arrays(obj)
    ref = bridge.write_polygons("ref", a.points, a.face_offsets, a.face_vertices)
    b = bridge.read_mesh_arrays(ref)
    assert {tuple(sorted(e)) for e in a.edges.tolist()} == {tuple(sorted(e)) for e in b.edges.tolist()}
    # each corner's edge joins it to the next corner of its polygon
    fid = np.repeat(np.arange(len(a.face_offsets) - 1), np.diff(a.face_offsets))
    nxt = (
        a.face_offsets[:-1][fid]
        + (np.arange(len(a.face_vertices)) - a.face_offsets[:-1][fid] + 1) % np.diff(a.face_offsets)[fid]
    )
    pairs = np.sort(np.stack([a.face_vertices, a.face_vertices[nxt]], 1), axis=1)
    np.testing.assert_array_equal(np.sort(a.edges[a.corner_edges], axis=1), pairs)


def test_triangle_mesh_offsets_are_read_without_loop_start(ico):
    """All-triangle meshes skip the per-face loop_start read: the offsets must be Blender's."""
    tri = add_mesh_object("Ico", *ico)
    quad = bpy.data.meshes.new("Mixed")
    quad.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0)], [], [(0, 1, 2, 3), (1, 4, 2)])
    for mesh in (tri.data, quad):
        starts = np.empty(len(mesh.polygons), dtype=np.int32)
        mesh.polygons.foreach_get("loop_start", starts)
        off = bridge.read_mesh_arrays(mesh).face_offsets
        np.testing.assert_array_equal(off[:-1], starts)
        assert off[-1] == len(mesh.loops)


def test_loose_edges_of_the_source_do_not_reach_the_dual(ico):
    """A wire edge beside the triangles: the dual's edges are still exactly its own."""
    v, t = ico
    src = add_mesh_object("Ico", v, t)
    me = src.data
    me.vertices.add(2)
    me.vertices[-2].co = (3.0, 0.0, 0.0)
    me.vertices[-1].co = (4.0, 0.0, 0.0)
    me.edges.add(1)
    me.edges[-1].vertices = (len(me.vertices) - 2, len(me.vertices) - 1)
    me.update()
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    obj = bpy.data.objects["Ico_simplex"]
    assert (len(obj.data.vertices), len(obj.data.edges), len(obj.data.polygons)) == (20, 30, 12)
    assert not obj.data.validate(verbose=False)


@pytest.mark.parametrize("rel", ["open/teapot.obj", "open/bun_zipper_res4.ply", "open/eight.open.off"])
def test_panel_repair_makes_refused_real_meshes_convertible(rel, capfd):
    from simplex_addon.core.io import load_triangle_mesh
    from tests.conftest import shared_file

    v, t = load_triangle_mesh(shared_file(rel))
    src = add_mesh_object("Real", v, t)
    before = snapshot(src)
    with pytest.raises(RuntimeError, match="not manifold|unwelded"):
        bpy.ops.object.simplex_convert(repair=False)
    capfd.readouterr()
    assert bpy.ops.object.simplex_convert(repair=True) == {"FINISHED"}
    out = capfd.readouterr().out
    assert "repair: " in out and "(first: " in out  # every change, with its first place
    m = bridge.read_simplex_mesh(bpy.data.objects["Real_simplex"]).validate()
    assert m.n_nodes >= len(t) - 50
    assert_same(before, snapshot(src))


def test_loose_vertices_and_edges_beside_faces_are_reported(ico, capfd):
    v, t = ico
    add_mesh_object("Loose", np.vstack([v, [[5.0, 5.0, 5.0], [6.0, 5.0, 5.0]]]), t)
    src = bpy.data.objects["Loose"]
    src.data.edges.add(1)
    src.data.edges[-1].vertices = (len(v), len(v) + 1)  # a loose edge between the two extra vertices
    capfd.readouterr()
    assert bpy.ops.object.simplex_convert() == {"FINISHED"}
    out = capfd.readouterr().out
    assert "2 vertices of 'Loose' are in no face (loose vertices or edges; first: vertex 12) and were left out" in out


def test_panel_weld_default_is_relative_to_the_mesh_size(capfd):
    v, t = icosphere(2)
    tiny = v * 1e-5  # a mesh a hundred thousandth of a unit across: an absolute 1e-4 weld made it a point
    add_mesh_object("Tiny", tiny, t)
    capfd.readouterr()
    assert bpy.ops.object.simplex_convert(repair=True) == {"FINISHED"}
    assert "nothing to repair" in capfd.readouterr().out
    assert len(bpy.data.objects["Tiny_simplex"].data.vertices) == len(t)
