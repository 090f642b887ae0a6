"""Known answers and invariants of the dual conversion."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from simplex_addon.core import (
    SimplexMesh,
    TopologyError,
    from_polygons,
    from_triangles,
    mesh_volume,
    to_polygons,
    to_triangulation,
)
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.mesh import back_slots
from tests.conftest import shared_file


def assert_simplex_invariants(mesh: SimplexMesh, genus: int, ends: int, components: int = 1):
    """Degree 3, symmetry, face cycles, Euler's relation, orientation."""
    mesh.validate()  # raises on any broken invariant
    nb = mesh.neighbors
    n = mesh.n_nodes
    # degree three: three distinct neighbours, no self loop
    assert nb.shape == (n, 3)
    assert (np.sort(nb, axis=1)[:, 1:] != np.sort(nb, axis=1)[:, :-1]).all()
    # symmetric: j in N(i) <=> i in N(j), once
    back = back_slots(nb)
    assert (back >= 0).all()
    assert (nb[nb, back] == np.arange(n)[:, None]).all()
    # every corner visited once by the face cycles
    assert np.array_equal(np.sort(mesh.face_vertices), np.repeat(np.arange(n), 3))
    c = mesh.counts
    assert c.n_edges * 2 == 3 * n
    assert c.n_components == components
    assert c.n_ends == ends
    # Euler: F - n/2 = 2 (c - g), ends counted as faces
    assert c.n_faces - n // 2 == 2 * (components - genus)
    assert c.genus == genus


def test_icosahedron_dual_is_dodecahedron():
    ico = trimesh.creation.icosahedron()
    mesh = from_triangles(ico.vertices, ico.faces)
    assert_simplex_invariants(mesh, genus=0, ends=0)
    assert (mesh.n_nodes, mesh.n_edges, mesh.n_faces) == (20, 30, 12)
    assert (mesh.face_sizes == 5).all()
    # a regular dodecahedron: all edges equal, all nodes equidistant from the centre
    e = mesh.edges
    lengths = np.linalg.norm(mesh.points[e[:, 0]] - mesh.points[e[:, 1]], axis=1)
    assert np.ptp(lengths) < 1e-12 * lengths.mean()
    radii = np.linalg.norm(mesh.points, axis=1)
    assert np.ptp(radii) < 1e-12


def test_tetrahedron_dual_is_tetrahedron():
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=float)
    t = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    mesh = from_triangles(v, t)
    assert_simplex_invariants(mesh, genus=0, ends=0)
    assert (mesh.n_nodes, mesh.n_faces) == (4, 4)
    assert (mesh.face_sizes == 3).all()
    # the dual tetrahedron points the other way: nodes are the negated, scaled vertices
    assert np.allclose(np.sort(mesh.points, axis=0), np.sort(-v / 3, axis=0))


def test_neighbour_order_gives_outward_normals():
    ico = trimesh.creation.icosphere(subdivisions=2)
    mesh = from_triangles(ico.vertices, ico.faces)
    p, nb = mesh.points, mesh.neighbors
    n = np.cross(p[nb[:, 1]] - p[nb[:, 0]], p[nb[:, 2]] - p[nb[:, 0]])
    assert (np.einsum("ij,ij->i", n, p) > 0).all()
    assert mesh_volume(mesh) > 0


def test_faces_are_counter_clockwise_from_outside():
    ico = trimesh.creation.icosphere(subdivisions=1)
    mesh = from_triangles(ico.vertices, ico.faces)
    off, fv, p = mesh.face_offsets, mesh.face_vertices, mesh.points
    for j in range(mesh.n_faces):
        ring = p[fv[off[j] : off[j + 1]]]
        c = ring.mean(axis=0)
        newell = np.cross(ring - c, np.roll(ring, -1, axis=0) - c).sum(axis=0)
        assert newell @ c > 0


def test_face_j_is_vertex_j_and_node_i_is_triangle_i():
    ico = trimesh.creation.icosphere(subdivisions=2)
    mesh, info = from_triangles(ico.vertices, ico.faces, return_info=True)
    assert np.array_equal(info.node_triangles, np.arange(len(ico.faces)))
    assert np.array_equal(info.face_vertices_source, np.arange(len(ico.vertices)))
    assert np.allclose(mesh.points, ico.vertices[ico.faces].mean(axis=1))
    # face j's nodes are exactly the triangles around vertex j
    off, fv = mesh.face_offsets, mesh.face_vertices
    for j in (0, 7, 41):
        ring = set(fv[off[j] : off[j + 1]].tolist())
        assert ring == set(np.flatnonzero((ico.faces == j).any(axis=1)).tolist())


def test_several_components_and_unreferenced_vertices():
    a = trimesh.creation.icosphere(subdivisions=1)
    b = trimesh.creation.torus(major_radius=2, minor_radius=0.5)
    b.apply_translation([5, 0, 0])
    v = np.concatenate([a.vertices, [[9.0, 9.0, 9.0]], b.vertices])
    t = np.concatenate([a.faces, b.faces + len(a.vertices) + 1])
    mesh, info = from_triangles(v, t, return_info=True)
    assert_simplex_invariants(mesh, genus=1, ends=0, components=2)
    assert info.n_unreferenced == 1
    assert list(np.sort(mesh.genus_per_component())) == [0, 1]


def test_open_disk_gets_one_end_bounded_by_edge_nodes():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=float)
    t = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])
    mesh, info = from_triangles(v, t, return_info=True)
    assert_simplex_invariants(mesh, genus=0, ends=1)
    assert mesh.n_nodes == 4 + 4  # 4 triangles + 4 boundary edges
    end = np.flatnonzero(mesh.face_is_end)[0]
    ring = mesh.face_vertices[mesh.face_offsets[end] : mesh.face_offsets[end + 1]]
    assert set(ring.tolist()) == set(range(4, 8))
    # boundary nodes sit at the edge midpoints
    assert np.allclose(mesh.points[4:], v[info.boundary_edges].mean(axis=1))
    # the end's nodes each have a triangle and two end neighbours
    assert (mesh.neighbors[4:, 1:] >= 4).all()
    # normals of the triangle nodes point up (+z), as the triangles do. (A boundary
    # node's three neighbours are nearly collinear, so its local normal is not a
    # surface normal; such nodes are contour nodes and follow the contour's force.)
    p, nb = mesh.points, mesh.neighbors
    n = np.cross(p[nb[:, 1]] - p[nb[:, 0]], p[nb[:, 2]] - p[nb[:, 0]])
    assert (n[:4, 2] > 0).all()


def test_single_triangle():
    mesh = from_triangles([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    assert_simplex_invariants(mesh, genus=0, ends=1)
    assert mesh.n_nodes == 4 and mesh.n_faces == 4


CLOSED = [
    ("bunny.off", 0),
    ("spot_triangulated.obj", 0),
    ("blub_triangulated.obj", 0),
    ("armadillo_1k.off", 0),
    ("hand_surface.off", 0),
    ("bob_tri.obj", 1),
    ("kitten.nf20k.off", 1),
    ("torus.off", 1),
    ("eight.off", 2),
    ("fertility.off", 4),
]
OPEN = [
    ("bun_zipper.ply", 0, 5),
    ("tum_rabbit.ply", 0, 1),
    ("face.obj", 0, 1),
    ("lion.off", 0, 1),
    ("halftunnel.off", 0, 3),
    ("eight.hole.off", 2, 1),
]


@pytest.mark.parametrize("name,genus", CLOSED)
def test_closed_data_converts(name, genus):
    v, t = load_triangle_mesh(shared_file(f"closed/{name}"))
    mesh = from_triangles(v, t)
    assert_simplex_invariants(mesh, genus=genus, ends=0)
    assert mesh.n_nodes == len(t)
    assert mesh_volume(mesh) > 0


@pytest.mark.parametrize("name,genus,loops", OPEN)
def test_open_data_converts(name, genus, loops):
    v, t = load_triangle_mesh(shared_file(f"open/{name}"))
    mesh, info = from_triangles(v, t, return_info=True)
    assert_simplex_invariants(mesh, genus=genus, ends=loops)
    assert info.n_boundary_loops == loops
    assert mesh.n_nodes == len(t) + len(info.boundary_edges)


def test_validate_reports_each_broken_invariant():
    ico = trimesh.creation.icosahedron()
    good = from_triangles(ico.vertices, ico.faces)

    def broken(**change):
        m = good.copy()
        for k, val in change.items():
            getattr(m, k)[...] = val
        m._topology_changed()
        return m

    nb = good.neighbors.copy()
    nb[0, 0] = 25
    with pytest.raises(TopologyError, match=r"out of range: 1 entries .*first: node 0"):
        broken(neighbors=nb).validate()
    nb = good.neighbors.copy()
    nb[3, 1] = 3
    with pytest.raises(TopologyError, match="own neighbour: 1 nodes"):
        broken(neighbors=nb).validate()
    nb = good.neighbors.copy()
    nb[5, 2] = nb[5, 0]
    with pytest.raises(TopologyError, match="repeated neighbour"):
        broken(neighbors=nb).validate()
    nb = good.neighbors.copy()
    k = int(np.flatnonzero(~np.isin(np.arange(20), np.r_[nb[0], 0]))[0])
    nb[0, 0] = k
    with pytest.raises(TopologyError, match="not symmetric"):
        broken(neighbors=nb).validate()
    cf = good.corner_faces.copy()
    cf[0, 0] = cf[0, 1]
    with pytest.raises(TopologyError, match="do not follow the rotation"):
        broken(corner_faces=cf).validate()
    pts = good.points.copy()
    pts[4, 1] = np.nan
    with pytest.raises(TopologyError, match="not finite: 1 nodes .*first: node 4"):
        broken(points=pts).validate()
    # mirrored geometry: normals point inward
    mirrored = good.copy()
    mirrored.points[:, 0] *= -1  # a mirror image turns every normal inward
    with pytest.raises(TopologyError, match="normals point inward: 1 of 1 components"):
        mirrored.validate()


def test_polygons_round_trip_keeps_structure():
    v, t = trimesh.creation.icosphere(subdivisions=2).vertices, trimesh.creation.icosphere(subdivisions=2).faces
    mesh = from_triangles(v, t)
    pts, off, fv, ids = to_polygons(mesh)
    back = from_polygons(pts, off, fv)
    assert_simplex_invariants(back, genus=0, ends=0)
    # same rotation up to cyclic shift of each row
    a, b = mesh.neighbors, back.neighbors
    same = (b == a) | (b == np.roll(a, 1, axis=1)) | (b == np.roll(a, 2, axis=1))
    assert np.array_equal(np.sort(a, 1), np.sort(b, 1))
    assert ((b == a).all(1) | (b == np.roll(a, 1, 1)).all(1) | (b == np.roll(a, 2, 1)).all(1)).all(), same


def test_polygons_with_holes_read_back_as_ends():
    ico = trimesh.creation.icosphere(subdivisions=2)
    mesh = from_triangles(ico.vertices, ico.faces)
    pts, off, fv, _ = to_polygons(mesh)
    # delete two faces that share no node: they become ends
    drop = [0, 30]
    keep = np.setdiff1d(np.arange(len(off) - 1), drop)
    sizes = np.diff(off)[keep]
    new_off = np.r_[0, np.cumsum(sizes)].astype(np.int32)
    new_fv = np.concatenate([fv[off[j] : off[j + 1]] for j in keep])
    edges = mesh.edges
    back = from_polygons(pts, new_off, new_fv, edges=edges)
    assert_simplex_invariants(back, genus=0, ends=2)
    ends = np.flatnonzero(back.face_is_end)
    got = {frozenset(back.face_vertices[back.face_offsets[e] : back.face_offsets[e + 1]].tolist()) for e in ends}
    want = {frozenset(fv[off[j] : off[j + 1]].tolist()) for j in drop}
    assert got == want


def test_from_polygons_refuses_non_simplex_meshes():
    from simplex_addon.core import MeshInputError

    box = trimesh.creation.box()  # triangles: vertices of degree 4 to 6
    off = np.arange(0, 3 * len(box.faces) + 1, 3)
    with pytest.raises(MeshInputError, match=r"do not have exactly 3 neighbours \(first: vertex \d+ has"):
        from_polygons(box.vertices, off, box.faces.ravel())
    ico = trimesh.creation.icosahedron()
    mesh = from_triangles(ico.vertices, ico.faces)
    pts, off, fv, _ = to_polygons(mesh)
    fv = fv.copy()
    fv[off[0] : off[1]] = fv[off[0] : off[1]][::-1]  # one face wound backwards
    with pytest.raises(MeshInputError, match="disagree on orientation"):
        from_polygons(pts, off, fv)


def test_dual_round_trip_is_exact():
    for tm in (trimesh.creation.icosphere(subdivisions=3), trimesh.creation.torus(2, 0.6)):
        mesh = from_triangles(tm.vertices, tm.faces)
        v2, t2 = to_triangulation(mesh, centers="inverse")
        assert np.array_equal(t2, tm.faces)
        assert np.abs(v2 - tm.vertices).max() < 1e-6 * np.ptp(tm.vertices)


def test_open_dual_round_trip_is_exact():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [1, 1, 0.3]], dtype=float)
    t = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1], [1, 5, 2]])
    mesh = from_triangles(v, t)
    v2, t2 = to_triangulation(mesh, centers="inverse")
    assert np.array_equal(t2, t)
    assert np.abs(v2 - v).max() < 1e-6


def test_mesh_cut_along_seams_converts_when_allowed():
    # eight.open.off is the genus-2 eight cut along seams: its 4 loops are coincident pairs
    v, t = load_triangle_mesh(shared_file("open/eight.open.off"))
    from simplex_addon.core import MeshInputError

    with pytest.raises(MeshInputError, match="unwelded duplicate vertices"):
        from_triangles(v, t)
    mesh = from_triangles(v, t, allow_seams=True)
    assert_simplex_invariants(mesh, genus=0, ends=4)


def test_from_polygons_refuses_bad_edge_lists():
    from simplex_addon.core import MeshInputError

    ico = trimesh.creation.icosphere(subdivisions=1)
    mesh = from_triangles(ico.vertices, ico.faces)
    pts, off, fv, _ = to_polygons(mesh)
    edges = mesh.edges.copy()
    back = from_polygons(pts, off, fv, edges=edges)  # the right list reads back
    np.testing.assert_array_equal(np.sort(back.neighbors, 1), np.sort(mesh.neighbors, 1))
    # one edge listed twice in place of another: degrees change
    dup = edges.copy()
    dup[1] = dup[0]
    with pytest.raises(MeshInputError, match="exactly 3 neighbours"):
        from_polygons(pts, off, fv, edges=dup)
    # a triangle of repeated edges keeps every degree at 3 but names a neighbour twice
    u, w = edges[0]
    rep = edges.copy()
    rep[np.flatnonzero((edges == w).any(1) & ~(edges == u).any(1))[0]] = (u, w)
    rep[np.flatnonzero((edges == u).any(1) & ~(edges == w).any(1))[0]] = (u, w)
    with pytest.raises(MeshInputError):
        from_polygons(pts, off, fv, edges=rep)
    bad = edges.copy()
    bad[0, 0] = len(pts)
    with pytest.raises(MeshInputError, match="out of range"):
        from_polygons(pts, off, fv, edges=bad)
