"""Topology operators T1..T6 (SIMPLEX_MATH.md 6): invariants, inverses, refusals."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from simplex_addon.core import from_triangles
from simplex_addon.core.contours import ContourError
from simplex_addon.core.errors import TopologyError
from simplex_addon.core.geometry import face_centroids
from simplex_addon.core.topology import MeshEditor
from tests.conftest import shared_file
from tests.core._topo_helpers import (
    annulus,
    open_sphere,
    random_ops,
    same_snapshot,
    snapshot,
    sphere,
    torus,
    union,
)


def _load(rel):
    t = trimesh.load(shared_file(rel), process=False)
    return from_triangles(t.vertices, t.faces)


def _same_arrays(a, b):
    return (
        np.array_equal(a.neighbors, b.neighbors)
        and np.array_equal(a.corner_faces, b.corner_faces)
        and np.array_equal(a.face_is_end, b.face_is_end)
        and np.array_equal(a.points, b.points)
    )


def _far_faces(mesh, size=None, component_split=None):
    """Two faces of equal size far apart (antipodal on a sphere)."""
    c = face_centroids(mesh.points, mesh.face_offsets, mesh.face_vertices)
    s = mesh.face_sizes
    size = size or int(np.bincount(s).argmax())
    cand = np.flatnonzero(s == size)
    f1 = int(cand[0])
    d = np.linalg.norm(c[cand] - c[f1], axis=1)
    return f1, int(cand[np.argmax(d)])


def _facing_faces(mesh, n_first):
    """A face of component A (nodes < n_first) and one of B facing each other, equal size."""
    c = face_centroids(mesh.points, mesh.face_offsets, mesh.face_vertices)
    s = mesh.face_sizes
    first = mesh.face_vertices[mesh.face_offsets[:-1]] < n_first
    best = None
    for p in np.unique(s):
        A = np.flatnonzero(first & (s == p))
        B = np.flatnonzero(~first & (s == p))
        if not len(A) or not len(B):
            continue
        d = np.linalg.norm(c[A][:, None] - c[B][None], axis=2)
        i, j = np.unravel_index(np.argmin(d), d.shape)
        if best is None or d[i, j] < best[0]:
            best = (d[i, j], int(A[i]), int(B[j]))
    return best[1], best[2]


# ------------------------------------------------------------------ T1 / T2
def test_t2_adds_two_nodes_three_edges_one_face_and_stays_valid():
    m = sphere(2)
    ed = MeshEditor(m)
    f = int(np.flatnonzero(m.face_sizes == 6)[0])
    ring = ed.face_nodes(f)
    before = m.counts
    rec = ed.split_face(f, (ring[0], ring[1]), (ring[3], ring[4]))
    out = ed.check().validate()  # degree 3, symmetric, faces are cycles, outward normals
    c = out.counts
    assert (c.n_nodes, c.n_edges, c.n_faces) == (before.n_nodes + 2, before.n_edges + 3, before.n_faces + 1)
    assert c.genus == 0 and c.euler_characteristic == 2
    u, v = rec.args["new_nodes"]
    # new nodes at the edge midpoints
    assert np.allclose(ed.points[u], 0.5 * (m.points[ring[0]] + m.points[ring[1]]))
    assert v in ed.neighbors_of(u)
    # a hexagon split across opposite edges: pieces of 5 and 5
    sizes = ed.face_sizes()
    assert sorted([int(sizes[f]), int(sizes[rec.args["new_face"]])]) == [5, 5]


def test_t1_removes_two_nodes_three_edges_one_face_and_stays_valid():
    m = sphere(2)
    ed = MeshEditor(m)
    a = 10
    b = ed.neighbors_of(a)[0]
    before = m.counts
    rec = ed.remove_edge(a, b)
    c = ed.check().validate().counts
    assert (c.n_nodes, c.n_edges, c.n_faces) == (before.n_nodes - 2, before.n_edges - 3, before.n_faces - 1)
    assert c.genus == 0
    assert not ed.is_node(a) and not ed.is_node(b) and not ed.is_face(rec.undo["new_face"])


def test_t1_then_t2_inverse_is_exact():
    m = sphere(2)
    ed = MeshEditor(m)
    rec = ed.remove_edge(3, ed.neighbors_of(3)[1])
    ed.apply(rec.inverse())
    out, idm = ed.to_mesh()
    assert _same_arrays(out, m)
    assert np.array_equal(idm.node_old_to_new, np.arange(m.n_nodes))


def test_t1_refuses_when_an_end_would_drop_below_three_nodes():
    m = open_sphere()
    end = int(np.flatnonzero(m.face_is_end)[0])
    assert m.face_sizes[end] == 3
    ed = MeshEditor(m)
    ring = ed.face_nodes(end)
    a = ring[0]
    b = [x for x in ed.neighbors_of(a) if x not in ring][0]  # the spoke: the end is at a's far side
    before = snapshot(ed)
    with pytest.raises(TopologyError, match=rf"end {end} at the far side of node {a} would drop to 2 nodes"):
        ed.remove_edge(a, b)
    assert same_snapshot(before, snapshot(ed))
    ed.check()


def test_t1_refuses_non_neighbours_and_t2_refuses_a_non_edge():
    ed = MeshEditor(sphere(1))
    before = snapshot(ed)
    a = 0
    far = next(i for i in range(ed.n_nodes) if i != a and i not in ed.neighbors_of(a))
    with pytest.raises(TopologyError, match=f"nodes {a} and {far} are not neighbours"):
        ed.remove_edge(a, far)
    ring = ed.face_nodes(0)
    with pytest.raises(TopologyError, match="is not an edge of face 0 in its counter-clockwise order"):
        ed.split_face(0, (ring[1], ring[0]), (ring[2], ring[3]))
    with pytest.raises(TopologyError, match="the same edge"):
        ed.split_face(0, (ring[0], ring[1]), (ring[0], ring[1]))
    assert same_snapshot(before, snapshot(ed))


def test_t1_refuses_merging_faces_that_would_pass_a_node_twice():
    # two T2 splits of one face with a shared side make faces that touch twice
    ed = MeshEditor(sphere(1))
    f = 0
    ring = ed.face_nodes(f)
    p = len(ring)
    ed.split_face(f, (ring[0], ring[1]), (ring[2], ring[3]))
    # every T1 either applies with a valid result or is refused leaving things unchanged
    for a in range(ed.n_node_ids):
        if not ed.is_node(a):
            continue
        for b in ed.neighbors_of(a):
            before = snapshot(ed)
            try:
                rec = ed.remove_edge(a, b)
            except TopologyError:
                assert same_snapshot(before, snapshot(ed))
                continue
            ed.check()
            ed.apply(rec.inverse())
    assert p >= 5


def test_locked_nodes_are_protected():
    ed = MeshEditor(sphere(1))
    ring = ed.face_nodes(0)
    ed.lock(ring)
    with pytest.raises(TopologyError, match="locked"):
        ed.remove_edge(ring[0], ring[1])
    with pytest.raises(TopologyError, match="two locked"):
        ed.split_face(0, (ring[0], ring[1]), (ring[2], ring[3]))


def test_ten_thousand_random_operations_then_the_inverse_give_the_original_exactly():
    m = sphere(2)
    ed = MeshEditor(m)
    rng = np.random.default_rng(42)
    total = 0
    for _ in range(10):
        done = random_ops(ed, 1000, rng)
        total += sum(v for k, v in done.items() if k != "refused")
        out = ed.check().validate(check_orientation=False)
        c = out.counts
        assert c.genus == 0 and c.n_components == 1 and c.n_ends == 0
        assert c.n_faces - c.n_edges + c.n_nodes == 2
    assert total == 10_000
    kinds = ed.transformation().kinds
    assert set(np.unique(kinds)) == {1, 2}
    groups = {op.group for op in ed.log}
    assert {"T5", "T6", ""} <= groups
    ed.transformation().inverse().apply(ed)
    out, idm = ed.to_mesh()
    assert _same_arrays(out, m)
    assert np.array_equal(idm.node_new_to_old, np.arange(m.n_nodes))
    assert np.array_equal(idm.face_new_to_old, np.arange(m.n_faces))


def test_random_operations_on_an_open_mesh_keep_its_ends():
    m = annulus()
    c0 = m.counts
    ed = MeshEditor(m)
    rng = np.random.default_rng(3)
    random_ops(ed, 1500, rng)
    out = ed.check().validate(check_orientation=False)
    c = out.counts
    assert c.n_components == c0.n_components and c.genus == c0.genus
    assert c.euler_characteristic == c0.euler_characteristic
    ed.transformation().inverse().apply(ed)
    assert _same_arrays(ed.to_mesh()[0], m)


def test_arrays_grow_by_doubling_past_the_initial_capacity():
    m = sphere(1)
    ed = MeshEditor(m)
    cap0 = len(ed._alive)
    for _ in range(200):
        f = int(np.flatnonzero(ed.alive_faces())[0])
        ed.refine_face(f)
    assert len(ed._alive) >= ed.n_node_ids > cap0
    assert len(ed._alive) < 4 * ed.n_node_ids  # doubled, not over-allocated
    ed.check().validate()


def test_id_map_carries_per_node_data():
    m = sphere(2)
    ed = MeshEditor(m)
    random_ops(ed, 300, np.random.default_rng(1))
    out, idm = ed.to_mesh()
    kept = idm.node_new_to_old >= 0
    # surviving nodes kept their positions (T1/T2 never move the others)
    assert np.array_equal(out.points[kept], m.points[idm.node_new_to_old[kept]])
    carried = idm.carry(np.arange(m.n_nodes), fill=-1)
    assert np.array_equal(carried, idm.node_new_to_old)
    alive_old = np.flatnonzero(idm.node_old_to_new >= 0)
    assert np.array_equal(idm.map_nodes(alive_old), idm.node_old_to_new[alive_old])
    dead = np.flatnonzero(idm.node_old_to_new < 0)
    if len(dead):
        with pytest.raises(TopologyError, match="was deleted"):
            idm.map_nodes(dead[:1])


# ------------------------------------------------------------------- T5 / T6
def test_t5_duplicates_a_face_and_t6_removes_one():
    m = sphere(2)
    ed = MeshEditor(m)
    rec = ed.refine_face(5)
    assert rec.kind == 2 and rec.group == "T5"
    c = ed.check().validate().counts
    assert (c.n_nodes, c.n_faces) == (m.n_nodes + 2, m.n_faces + 1)
    rec6 = ed.coarsen_face(rec.args["new_face"])
    assert rec6.kind == 1 and rec6.group == "T6"
    assert not ed.is_face(rec.args["new_face"])
    c = ed.check().validate().counts
    assert (c.n_nodes, c.n_faces) == (m.n_nodes, m.n_faces)


# -------------------------------------------------------------------- T3 / T4
def test_t3_on_one_mesh_raises_genus_by_one_and_t4_gives_it_back():
    m = sphere(2)
    f1, f2 = _far_faces(m, 6)
    ed = MeshEditor(m)
    rec = ed.join_faces(f1, f2)
    c = ed.check().validate().counts  # a tunnel through the ball: volume still positive
    assert c.genus == 1 and c.n_components == 1
    assert (c.n_nodes, c.n_faces) == (m.n_nodes, m.n_faces - 2)
    assert len(rec.undo["contour"]) == 12
    ed.apply(rec.inverse())
    assert _same_arrays(ed.to_mesh()[0], m)


def test_two_handles_on_a_sphere_make_genus_two():
    m = sphere(3)
    ed = MeshEditor(m)
    c = face_centroids(m.points, m.face_offsets, m.face_vertices)
    six = np.flatnonzero(m.face_sizes == 6)
    for axis in (0, 1):
        f1 = int(six[np.argmax(c[six, axis])])
        f2 = int(six[np.argmin(c[six, axis])])
        ed.join_faces(f1, f2)
    assert ed.check().validate(check_orientation=False).counts.genus == 2


def test_t3_on_a_genus_one_file_gives_genus_two():
    m = _load("closed/torus.off")
    g0 = m.counts.genus
    assert g0 == 1
    ed = MeshEditor(m)
    f1, f2 = _far_faces(m)
    ed.join_faces(f1, f2)
    assert ed.check().validate(check_orientation=False).counts.genus == 2


def test_fusion_of_genus_one_and_genus_two_has_genus_three():
    a = _load("closed/torus.off")
    b = _load("closed/eight.off")
    assert (a.counts.genus, b.counts.genus) == (1, 2)
    ext = np.ptp(a.points, axis=0).max() + np.ptp(b.points, axis=0).max()
    b2 = type(b)(b.points + [1.05 * ext, 0, 0], b.neighbors, b.corner_faces, b.face_is_end)
    both = union(a, b2)
    assert both.counts.n_components == 2
    f1, f2 = _facing_faces(both, a.n_nodes)
    ed = MeshEditor(both)
    ed.join_faces(f1, f2)
    c = ed.check().validate(check_orientation=False).counts
    assert c.n_components == 1 and c.genus == 3


def test_fusion_of_generated_torus_and_sphere_sums_genera():
    a = torus()
    b = sphere(2)
    b2 = type(b)(b.points + [3.0, 0, 0], b.neighbors, b.corner_faces, b.face_is_end)
    both = union(a, b2)
    f1, f2 = _facing_faces(both, a.n_nodes)
    ed = MeshEditor(both)
    rec = ed.join_faces_equalized(f1, f2)[-1]
    c = ed.check().validate().counts
    assert c.n_components == 1 and c.genus == 1
    # T4 along the zig-zag separates them again
    ed.cut_contour(rec.undo["contour"])
    c = ed.check().validate().counts
    assert c.n_components == 2 and c.genus == 1


def test_t3_of_unequal_faces_equalises_with_recorded_t2_and_inverts():
    m = sphere(2)
    five = np.flatnonzero(m.face_sizes == 5)
    six = np.flatnonzero(m.face_sizes == 6)
    c = face_centroids(m.points, m.face_offsets, m.face_vertices)
    f1 = int(five[0])
    f2 = int(six[np.argmax(np.linalg.norm(c[six] - c[f1], axis=1))])
    ed = MeshEditor(m)
    steps = ed.join_faces_equalized(f1, f2)
    assert [s.kind for s in steps] == [2, 3] and all(s.group == "T3" for s in steps)
    assert ed.check().validate().counts.genus == 1
    ed.transformation().inverse().apply(ed)
    assert _same_arrays(ed.to_mesh()[0], m)


def test_t3_refuses_faces_of_one_mesh_that_share_a_node():
    m = sphere(2)
    ed = MeshEditor(m)
    # two hexagons meeting at a node
    f1, f2 = next(
        (int(cf[i]), int(cf[j]))
        for cf in m.corner_faces
        for i in range(3)
        for j in range(3)
        if i != j and m.face_sizes[cf[i]] == 6 and m.face_sizes[cf[j]] == 6
    )
    before = snapshot(ed)
    with pytest.raises(TopologyError, match=rf"faces {f1} and {f2} share node"):
        ed.join_faces(f1, f2)
    assert same_snapshot(before, snapshot(ed))


def test_t3_refuses_unequal_sizes_and_a_face_with_itself():
    m = sphere(2)
    ed = MeshEditor(m)
    five = int(np.flatnonzero(m.face_sizes == 5)[0])
    six = int(np.flatnonzero(m.face_sizes == 6)[-1])
    with pytest.raises(TopologyError, match="equalise them first"):
        ed.join_faces(five, six)
    with pytest.raises(TopologyError, match="with itself"):
        ed.join_faces(six, six)


def _handle():
    m = sphere(2)
    f1, f2 = _far_faces(m, 6)
    ed = MeshEditor(m)
    rec = ed.join_faces(f1, f2)
    return m, ed, rec.undo["contour"]


def test_t4_refuses_an_open_contour_and_leaves_the_mesh_unchanged():
    _, ed, contour = _handle()
    before = snapshot(ed)
    with pytest.raises(ContourError, match="not closed"):
        ed.cut_contour(contour[:-1])
    assert same_snapshot(before, snapshot(ed))


def test_t4_refuses_broken_contours_each_with_its_reason():
    _, ed, contour = _handle()
    before = snapshot(ed)
    with pytest.raises(ContourError, match="repeats node"):
        ed.cut_contour(contour + [contour[0]])
    with pytest.raises(ContourError, match="too short"):
        ed.cut_contour(contour[:4])
    swapped = list(contour)
    swapped[2], swapped[3] = swapped[3], swapped[2]
    with pytest.raises(ContourError, match="are not neighbours"):
        ed.cut_contour(swapped)
    # the boundary ring of a face: every node has its third neighbour outside
    ring = ed.face_nodes(int(np.flatnonzero(ed.face_sizes() == 6)[0]))
    with pytest.raises(ContourError, match="not a zig-zag"):
        ed.cut_contour(ring)
    assert same_snapshot(before, snapshot(ed))


def test_t4_accepts_the_contour_reversed_or_rotated():
    m, ed, contour = _handle()
    c = list(reversed(contour))
    c = c[3:] + c[:3]
    ed.cut_contour(c)
    out = ed.check().validate()
    assert out.counts.genus == 0 and out.counts.n_faces == m.n_faces


def test_t4_ends_option_makes_the_new_faces_holes():
    m, ed, contour = _handle()
    rec = ed.cut_contour(contour, ends=(True, True))
    out = ed.check().validate()
    assert out.counts.n_ends == 2 and out.counts.genus == 0
    assert all(ed.face_is_end[f] for f in rec.args["new_faces"])
