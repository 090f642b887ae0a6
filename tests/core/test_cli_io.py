"""The command line and the n-gon writers, run for real in subprocesses and in-process."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from simplex_addon.core import from_polygons, from_triangles, to_polygons
from simplex_addon.core.io import load_triangle_mesh, read_polygons, write_polygons
from tests.conftest import REPO

SPOT = REPO / "examples" / "data" / "spot_triangulated.obj"


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "simplex_addon.cli", *map(str, args)], cwd=REPO, capture_output=True, text=True
    )


def canonical(tris):
    """Rotate every triangle so its smallest index comes first (keeps orientation)."""
    k = np.argmin(tris, axis=1)
    idx = (k[:, None] + np.arange(3)) % 3
    return np.take_along_axis(tris, idx, axis=1)


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_polygon_files_round_trip(tmp_path, suffix):
    ico = trimesh.creation.icosphere(subdivisions=2)
    mesh = from_triangles(ico.vertices, ico.faces)
    p, off, fv, _ = to_polygons(mesh)
    path = write_polygons(tmp_path / f"m{suffix}", p, off, fv)
    p2, off2, fv2 = read_polygons(path)
    assert np.array_equal(off2, off) and np.array_equal(fv2, fv)
    assert np.abs(p2 - p).max() < 1e-6  # float32 in PLY, 9 digits in OBJ


def test_bundled_model_is_the_documented_one():
    v, t = load_triangle_mesh(SPOT)
    assert (len(v), len(t)) == (2930, 5856)  # as the data README says, position indices as stored
    assert (REPO / "examples" / "data" / "spot_README.txt").exists()


def test_cli_convert_then_triangulate_gives_the_input_back(tmp_path):
    out = tmp_path / "spot_simplex.obj"
    r = run_cli("--json", "convert", SPOT, out)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert (info["nodes"], info["faces"], info["ends"], info["genus"]) == (5856, 2930, 0, 0)
    p, off, fv = read_polygons(out)
    mesh = from_polygons(p, off, fv)
    assert mesh.validate().counts.genus == 0
    back = tmp_path / "back.ply"
    r = run_cli("triangulate", out, back, "--method", "dual")
    assert r.returncode == 0, r.stderr
    tm = trimesh.load(back, process=False)
    v, t = load_triangle_mesh(SPOT)
    # the same triangles in the same order and orientation (each up to a cyclic shift:
    # a polygon file does not say which neighbour comes first)
    assert np.array_equal(canonical(np.asarray(tm.faces)), canonical(t))
    assert np.abs(np.asarray(tm.vertices) - v).max() < 1e-5 * np.ptp(v)


def test_cli_reports_bad_input_and_writes_nothing(tmp_path):
    bad = tmp_path / "flipped.off"
    ico = trimesh.creation.icosphere(subdivisions=1)
    faces = ico.faces.copy()
    faces[3] = faces[3, ::-1]
    trimesh.Trimesh(ico.vertices, faces, process=False).export(bad)
    out = tmp_path / "never.obj"
    r = run_cli("convert", bad, out)
    assert r.returncode == 2
    assert r.stderr.splitlines()[-1].startswith("error: inconsistent winding: 3 edges")
    assert not out.exists()


def test_cli_repair_fixes_winding(tmp_path):
    bad = tmp_path / "flipped.off"
    ico = trimesh.creation.icosphere(subdivisions=1)
    faces = ico.faces.copy()
    faces[3] = faces[3, ::-1]
    trimesh.Trimesh(ico.vertices, faces, process=False).export(bad)
    r = run_cli("--json", "convert", bad, tmp_path / "fixed.ply", "--repair")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["nodes"] == 80 and info["genus"] == 0
    assert "repair" in info


def test_writer_refuses_unknown_format(tmp_path):
    from simplex_addon.core import MeshInputError

    with pytest.raises(MeshInputError, match="use one of .obj, .ply"):
        write_polygons(tmp_path / "x.stl", np.zeros((3, 3)), [0, 3], [0, 1, 2])


def test_cli_morph_gives_the_target_shape_or_one_clear_error(tmp_path):
    m = trimesh.creation.icosphere(subdivisions=2)
    ball, egg, small = tmp_path / "ball.ply", tmp_path / "egg.ply", tmp_path / "small.ply"
    trimesh.Trimesh(m.vertices, m.faces, process=False).export(ball)
    trimesh.Trimesh(m.vertices * [1.0, 0.7, 0.5], m.faces, process=False).export(egg)
    out = tmp_path / "morphed.obj"
    r = run_cli("--json", "morph", ball, egg, out, "--steps", "3000")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["converged"] and info["shape_distance"] < 1e-8 and info["nodes"] == 320
    p, off, fv = read_polygons(out)
    from simplex_addon.core import shape_distance

    assert shape_distance(p, from_triangles(m.vertices * [1.0, 0.7, 0.5], m.faces).points) < 1e-8
    # another structure of the same genus: a copy of the start is fitted onto it (core.plan_morph)
    s = trimesh.creation.icosphere(subdivisions=1)
    trimesh.Trimesh(s.vertices * [1.0, 0.8, 0.6], s.faces, process=False).export(small)
    r = run_cli("--json", "morph", ball, small, tmp_path / "across.obj", "--steps", "50")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["converged"] and info["across_structures"]["mean_from_target"] < 0.005
    # the same genus: one leg, no change of structure on the way
    assert len(info["legs"]) == 1 and info["events"] == [] and info["legs"][0]["frames"][0] == 1
    # a target with ends (core.morph_ends): the end opened, written as a hole, and reported with its frame
    cap = tmp_path / "cap.ply"
    keep = m.vertices[m.faces].mean(axis=1)[:, 2] < 0.6
    trimesh.Trimesh(m.vertices, m.faces[keep], process=False).export(cap)
    out = tmp_path / "open.obj"
    r = run_cli("--json", "morph", ball, cap, out, "--steps", "40")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert [ev["kind"] for ev in info["events"]] == ["end opened"]
    written = from_polygons(*read_polygons(out))
    assert written.counts.n_ends == 1 and written.counts.genus == 0
    # a non-manifold target (a fin on an edge): one clear error saying what, how many and where; nothing written
    fin = tmp_path / "fin.ply"
    v2 = np.vstack([m.vertices, [[2.0, 0.0, 0.0]]])
    f2 = np.vstack([m.faces, [[m.faces[0][0], m.faces[0][1], len(m.vertices)]]])
    trimesh.Trimesh(v2, f2, process=False).export(fin)
    r = run_cli("morph", ball, fin, tmp_path / "no.obj")
    last = r.stderr.strip().splitlines()[-1]
    assert r.returncode == 2 and last.startswith("error: ") and "not manifold: 1 edges" in last
    assert "(first: vertices" in last and not (tmp_path / "no.obj").exists()


def test_cli_morph_across_genus_bakes_the_plans_legs_and_says_where_the_structure_changes(tmp_path):
    """Sphere -> torus: leg 1 on the sphere's structure (genus 0), leg 2 on the torus's (genus 1), the change
    reported with its frame; the written end shape fold-free (every baked frame: tests/blender, --blend)."""
    from simplex_addon.core.fitting import fold_count

    m = trimesh.creation.icosphere(subdivisions=2)
    t = trimesh.creation.torus(1.0, 0.35, major_sections=32, minor_sections=12)
    ball, ring = tmp_path / "ball.ply", tmp_path / "ring.ply"
    trimesh.Trimesh(m.vertices, m.faces, process=False).export(ball)
    trimesh.Trimesh(t.vertices, t.faces, process=False).export(ring)
    out = tmp_path / "ring_morph.obj"
    r = run_cli("--json", "morph", ball, ring, out, "--steps", "40", "--frame-step", "3")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    legs = info["legs"]
    assert [leg["genus"] for leg in legs] == [0, 1] and legs[0]["nodes"] == 320
    assert legs[0]["frames"][0] == 1 and legs[1]["frames"][0] == legs[0]["frames"][1] + 3
    assert info["states"] == sum(leg["states"] for leg in legs)
    (ev,) = info["events"]
    assert ev["kind"] == "handle added" and ev["frame"] == legs[1]["frames"][0] and ev["when"] == "between the legs"
    assert f"topology change: handle added at frame {ev['frame']}" in r.stderr
    p, off, fv = read_polygons(out)
    end = from_polygons(p, off, fv)
    assert end.counts.genus == 1 and end.n_nodes == legs[1]["nodes"] and fold_count(end) == 0
