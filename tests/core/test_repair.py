"""repair_triangles: each repair does what it says, reports it, and makes the mesh convertible."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from simplex_addon.core import MeshInputError, ParameterError, from_triangles, repair_triangles
from simplex_addon.core.io import load_triangle_mesh
from tests.conftest import shared_file


def ico(sub=1):
    m = trimesh.creation.icosphere(subdivisions=sub)
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_clean_mesh_is_left_as_it_is():
    v, t = ico()
    v2, t2, rep = repair_triangles(v, t)
    assert not rep.changed and rep.summary() == "repair: nothing to repair"
    assert np.array_equal(v2, v) and np.array_equal(t2, t)


def test_flipped_triangles_are_flipped_back():
    v, t = ico()
    bad = t.copy()
    bad[[3, 17]] = bad[[3, 17], ::-1]
    with pytest.raises(MeshInputError, match="inconsistent winding"):
        from_triangles(v, bad)
    v2, t2, rep = repair_triangles(v, bad)
    assert rep.n_flipped == 2 and "flipped 2 triangles" in rep.summary()
    assert from_triangles(v2, t2).validate().counts.genus == 0


def test_inside_out_body_is_turned_outward():
    v, t = ico()
    v2, t2, rep = repair_triangles(v, t[:, ::-1])
    assert rep.n_inverted_bodies == 1 and rep.n_flipped == len(t)
    from_triangles(v2, t2).validate()


def test_weld_closes_a_cut_mesh():
    # the genus-2 eight, cut open along its seams: welding by position closes it again
    v, t = load_triangle_mesh(shared_file("open/eight.open.off"))
    v2, t2, rep = repair_triangles(v, t, weld_distance=1e-6 * np.ptp(v))
    assert rep.n_welded > 0 and f"welded {rep.n_welded} vertices" in rep.summary()
    mesh = from_triangles(v2, t2)
    c = mesh.validate().counts
    assert (c.genus, c.n_ends) == (2, 0)


def test_zero_area_and_duplicate_triangles_are_removed():
    v, t = ico()
    v = np.vstack([v, 0.5 * (v[t[0, 0]] + v[t[0, 1]])])  # a point on an edge
    sliver = np.array([[t[0, 0], t[0, 1], len(v) - 1]])
    t2 = np.vstack([t, t[5:6], sliver])
    _, t3, rep = repair_triangles(v, t2)
    assert rep.n_duplicates == 1 and rep.n_degenerate == 1
    assert len(t3) == len(t)


def test_moebius_band_is_refused():
    # a strip of 10 triangles closed with a half twist: no consistent winding exists
    k = 5
    top = np.arange(k)
    bot = np.arange(k, 2 * k)
    tris = []
    for i in range(k - 1):
        tris += [[top[i], bot[i], top[i + 1]], [bot[i], bot[i + 1], top[i + 1]]]
    tris += [[top[-1], bot[-1], bot[0]], [bot[-1], top[0], bot[0]]]  # glue with the twist
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    v = np.concatenate([np.stack([np.cos(ang), np.sin(ang), np.full(k, 0.2)], 1),
                        np.stack([np.cos(ang), np.sin(ang), np.full(k, -0.2)], 1)])
    with pytest.raises(MeshInputError, match="(?i)moebius|orientable"):
        repair_triangles(v, np.array(tris))


def test_bad_arguments():
    v, t = ico()
    with pytest.raises(ParameterError, match="weld distance must be >= 0"):
        repair_triangles(v, t, weld_distance=-1)
    bad = v.copy()
    bad[2] = np.nan
    with pytest.raises(MeshInputError, match="finite"):
        repair_triangles(bad, t)


def test_teapot_repair_then_conversion_says_what_is_left():
    v, t = load_triangle_mesh(shared_file("open/teapot.obj"))
    v2, t2, rep = repair_triangles(v, t, weld_distance=1e-6 * np.ptp(v))
    assert rep.changed
    # what the repair cannot fix (non-manifold vertices of the unwelded patches) still gets a clear error
    try:
        from_triangles(v2, t2)
    except MeshInputError as exc:
        assert "first:" in str(exc)
