"""repair_triangles: each repair does what it says, reports it, and makes the mesh convertible."""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import MeshInputError, ParameterError, from_triangles, repair_triangles
from simplex_addon.core.io import load_triangle_mesh
from tests.conftest import shared_file
from tests.meshes import ico_triangles


def ico(sub=1):
    return ico_triangles(sub)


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


def test_moebius_band_is_cut_open_and_converts():
    # a strip of 10 triangles closed with a half twist: no consistent winding exists
    k = 5
    top = np.arange(k)
    bot = np.arange(k, 2 * k)
    tris = []
    for i in range(k - 1):
        tris += [[top[i], bot[i], top[i + 1]], [bot[i], bot[i + 1], top[i + 1]]]
    tris += [[top[-1], bot[-1], bot[0]], [bot[-1], top[0], bot[0]]]  # glue with the twist
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    v = np.concatenate(
        [
            np.stack([np.cos(ang), np.sin(ang), np.full(k, 0.2)], 1),
            np.stack([np.cos(ang), np.sin(ang), np.full(k, -0.2)], 1),
        ]
    )
    with pytest.raises(MeshInputError, match="winding"):
        from_triangles(v, np.array(tris))
    v2, t2, rep = repair_triangles(v, np.array(tris))
    assert rep.n_cut_edges == 1 and "one-sided band" in rep.summary()
    assert len(t2) == len(tris)  # nothing deleted
    c = from_triangles(v2, t2, allow_seams=rep.split).validate().counts
    assert c.n_components == 1 and c.n_ends == 1  # an open strip: one boundary loop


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
    with pytest.raises(MeshInputError, match="not manifold"):
        from_triangles(v, t)
    v2, t2, rep = repair_triangles(v, t)
    assert rep.changed and rep.n_split_vertices > 0 and "first:" in rep.summary()
    c = from_triangles(v2, t2, allow_seams=rep.split).validate().counts
    assert c.n_nodes >= len(t2)


def _assert_manifold_and_converts(v, t, rep, n_in):
    mesh = from_triangles(v, t, allow_seams=rep.split)
    mesh.validate()
    assert len(t) == n_in - rep.n_degenerate - rep.n_duplicates - rep.n_collapsed  # nothing else deleted
    return mesh.counts


def test_three_and_four_triangles_on_an_edge_become_separate_sheets():
    v, t = ico()
    for extra in (1, 2):  # a fin (3 triangles on the edge), then two fins (4)
        a, b = t[0, 0], t[0, 1]
        vv = np.vstack([v] + [[[3.0 + k, 3.0, 3.0]] for k in range(extra)])
        fins = np.array([[a, b, len(v) + k] for k in range(extra)])
        tt = np.vstack([t, fins])
        with pytest.raises(MeshInputError, match="not manifold"):
            from_triangles(vv, tt)
        v2, t2, rep = repair_triangles(vv, tt)
        assert rep.n_split_edges == 1 and f"non-manifold edge {a}-{b} ({2 + extra} triangles)" in rep.summary()
        c = _assert_manifold_and_converts(v2, t2, rep, len(tt))
        assert c.n_components == 1 + extra


def test_bowtie_and_two_tetrahedra_sharing_a_vertex_are_split():
    vb = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], dtype=float)
    tb = np.array([[0, 1, 2], [0, 3, 4]])
    v2, t2, rep = repair_triangles(vb, tb)
    assert rep.n_split_vertices == 1 and "vertex 0 split" in rep.summary()
    assert _assert_manifold_and_converts(v2, t2, rep, 2).n_components == 2
    a = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    ta = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    v = np.vstack([a, -a[1:]])
    tb = np.array([[0, 5, 6], [0, 4, 5], [0, 6, 4], [4, 6, 5]])[:, [0, 2, 1]]
    v2, t2, rep = repair_triangles(v, np.vstack([ta, tb]))
    assert rep.n_split_vertices == 1
    c = _assert_manifold_and_converts(v2, t2, rep, 8)
    assert (c.n_components, c.genus, c.n_ends) == (2, 0, 0)  # two closed tetrahedra


def test_unwelded_duplicates_are_welded_at_a_distance_relative_to_the_size():
    v, t = ico()
    for scale in (1e-3, 1.0, 1e4):
        vs = v * scale
        fan = np.flatnonzero((t == 0).any(axis=1))[:2]
        v2 = np.vstack([vs, vs[0] + 1e-9 * scale])  # a copy of vertex 0, a hair away
        t2 = t.copy()
        t2[fan] = np.where(t2[fan] == 0, len(v), t2[fan])
        v3, t3, rep = repair_triangles(v2, t2)
        assert rep.n_welded == 1 and rep.weld_distance == pytest.approx(1e-7 * np.linalg.norm(np.ptp(vs, axis=0)))
        assert from_triangles(v3, t3).validate().counts.genus == 0


REAL = [
    "closed/armadillo_1k.off",
    "closed/bunny.off",
    "closed/eight.off",
    "closed/fertility.off",
    "closed/hand_surface.off",
    "closed/kitten.nf20k.off",
    "closed/torus.off",
    "closed/blub_triangulated.obj",
    "closed/bob_tri.obj",
    "closed/spot_triangulated.obj",
    "open/eight.hole.off",
    "open/eight.open.off",
    "open/halftunnel.off",
    "open/lion.off",
    "open/face.obj",
    "open/teapot.obj",
    "open/bun_zipper.ply",
    "open/bun_zipper_res4.ply",
    "open/tum_rabbit.ply",
]


@pytest.mark.parametrize("rel", REAL)
def test_every_real_mesh_converts_after_repair(rel):
    v, t = load_triangle_mesh(shared_file(rel))
    v2, t2, rep = repair_triangles(v, t)
    _assert_manifold_and_converts(v2, t2, rep, len(t))


@pytest.mark.parametrize("rel", ["open/teapot.obj", "open/bun_zipper_res4.ply", "open/eight.open.off"])
def test_cli_repair_converts_what_it_refused_and_reports_every_change(rel, tmp_path, capfd):
    from simplex_addon import cli

    src = shared_file(rel)
    assert cli.main(["convert", str(src), str(tmp_path / "a.obj")]) == 2  # without --repair: the clear refusal
    assert "error: " in capfd.readouterr().err and not (tmp_path / "a.obj").exists()
    assert cli.main(["--json", "convert", str(src), str(tmp_path / "b.obj"), "--repair"]) == 0
    cap = capfd.readouterr()
    import json

    info = json.loads(cap.out)
    assert info["repair"].startswith("repair: ") and "(first: " in info["repair"]
    assert (tmp_path / "b.obj").exists()


def test_any_triangle_soup_converts_after_repair():
    # random soups: non-manifold edges and vertices, flips, duplicates, coincident vertices, one-sided bands
    rng = np.random.default_rng(0)
    for trial in range(100):
        m = int(rng.integers(3, 30))
        v = rng.normal(size=(m, 3))
        if trial % 3 == 0:
            v = np.round(v, 1)  # coincident and nearly coincident vertices
        t = np.array([rng.choice(m, 3, replace=False) for _ in range(int(rng.integers(1, 60)))])
        v2, t2, rep = repair_triangles(v, t)
        if len(t2):
            _assert_manifold_and_converts(v2, t2, rep, len(t))
