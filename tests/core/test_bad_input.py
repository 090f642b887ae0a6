"""Bad input: each problem gets its own error naming what, how many and where; inputs untouched."""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import MeshInputError, SimplexError, from_triangles
from simplex_addon.core.io import load_triangle_mesh
from tests.conftest import shared_file
from tests.meshes import ico_triangles


def sphere():
    return ico_triangles(1)


def test_empty_mesh():
    with pytest.raises(MeshInputError, match="mesh is empty: 0 triangles"):
        from_triangles(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_coordinates(value):
    v, t = sphere()
    v[5, 2] = value
    v[9, 0] = value
    before = v.copy()
    with pytest.raises(MeshInputError, match=r"not finite: 2 vertices .*first: vertex 5"):
        from_triangles(v, t)
    assert np.array_equal(v, before, equal_nan=True)  # input untouched


def test_index_out_of_range_and_repeated_vertex():
    v, t = sphere()
    t2 = t.copy()
    t2[3, 1] = len(v) + 4
    with pytest.raises(MeshInputError, match=r"out of range: 1 triangles .*first: triangle 3"):
        from_triangles(v, t2)
    t3 = t.copy()
    t3[7, 2] = t3[7, 0]
    with pytest.raises(MeshInputError, match=r"degenerate triangles: 1 triangles repeat a vertex \(first: triangle 7"):
        from_triangles(v, t3)


def test_zero_area_triangle():
    v, t = sphere()
    # move a vertex onto the line of two others of one triangle: that triangle loses its area
    a, b, c = t[0]
    v[c] = 0.5 * (v[a] + v[b])
    with pytest.raises(MeshInputError, match=r"zero-area triangles: \d+ triangles .*first: triangle 0"):
        from_triangles(v, t)


def test_non_manifold_edge():
    v, t = sphere()
    extra = np.array([[t[0, 0], t[0, 1], len(v)]])
    v2 = np.vstack([v, [[3.0, 3.0, 3.0]]])
    with pytest.raises(
        MeshInputError, match=r"not manifold: 1 edges shared by more than two triangles \(first: vertices"
    ):
        from_triangles(v2, np.vstack([t, extra]))


def test_inconsistent_winding():
    v, t = sphere()
    t[4] = t[4, ::-1]
    with pytest.raises(
        MeshInputError, match=r"inconsistent winding: 3 edges .*triangles 4 and|inconsistent winding: 3 edges"
    ):
        from_triangles(v, t)


def test_inward_normals():
    v, t = sphere()
    with pytest.raises(MeshInputError, match="normals point inward: 1 closed components"):
        from_triangles(v, t[:, ::-1])


def test_bowtie_vertex():
    # two triangles that touch at one vertex only: two boundary loops meet there
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=float)
    t = np.array([[0, 1, 2], [0, 3, 4]])
    with pytest.raises(
        MeshInputError, match=r"not manifold: 1 vertices where several boundary loops touch \(first: vertex 0"
    ):
        from_triangles(v, t)


def test_two_closed_fans_sharing_a_vertex():
    # two tetrahedra glued at one vertex: manifold edges, non-manifold vertex
    a = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    ta = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    b = -a[1:]
    v = np.vstack([a, b])
    tb = np.array([[0, 5, 6], [0, 4, 5], [0, 6, 4], [4, 6, 5]])
    # make tb's winding outward for the mirrored tetrahedron
    tb = tb[:, [0, 2, 1]]
    with pytest.raises(
        MeshInputError, match=r"not manifold: 1 vertices where separate fans of triangles meet \(first: vertex 0"
    ):
        from_triangles(v, np.vstack([ta, tb]))


def test_unwelded_duplicates():
    v, t = sphere()
    # split vertex 0: give the triangles of its fan on one side a copy of it
    fan = np.flatnonzero((t == 0).any(axis=1))[:2]
    v2 = np.vstack([v, v[0]])
    t2 = t.copy()
    t2[fan] = np.where(t2[fan] == 0, len(v), t2[fan])
    with pytest.raises(MeshInputError, match=r"unwelded duplicate vertices: 2 boundary vertices .*vertices 0 and 42"):
        from_triangles(v2, t2)


def test_unknown_placement():
    v, t = sphere()
    with pytest.raises(MeshInputError, match="unknown node placement 'middle'"):
        from_triangles(v, t, placement="middle")


def test_errors_are_simplex_errors_with_plain_text():
    try:
        from_triangles(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))
    except SimplexError as exc:
        assert str(exc) == "mesh is empty: 0 triangles"  # no quotes around the message


def test_teapot_is_refused_with_a_clear_message():
    v, t = load_triangle_mesh(shared_file("open/teapot.obj"))
    with pytest.raises(MeshInputError) as err:
        from_triangles(v, t)
    msg = str(err.value)
    assert "first:" in msg and any(w in msg for w in ("manifold", "winding", "zero-area", "duplicate"))


def test_non_manifold_decimation_is_refused():
    v, t = load_triangle_mesh(shared_file("open/bun_zipper_res4.ply"))
    with pytest.raises(MeshInputError, match="not manifold"):
        from_triangles(v, t)


def test_point_cloud_file_is_not_a_mesh(tmp_path):
    with pytest.raises(MeshInputError, match="holds no faces"):
        load_triangle_mesh(shared_file("point_clouds/pcl/bunny.ply"))
    with pytest.raises(MeshInputError, match="not found"):
        load_triangle_mesh(tmp_path / "missing.off")
