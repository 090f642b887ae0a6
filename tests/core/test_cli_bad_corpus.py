"""Bad input through every command: exit 2, one ``error:`` line, no traceback, no output left behind.

The corpus is ``tests/data/bad`` (its README says what is wrong with each file). Most runs are
in-process (``cli.main``, output captured at the file-descriptor level); a few run as real
subprocesses to show what a user sees.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from simplex_addon import cli
from simplex_addon.core import from_triangles, to_polygons
from simplex_addon.core.io import load_triangle_mesh, read_polygons, write_polygons
from tests.conftest import REPO, shared_file

BAD = REPO / "tests" / "data" / "bad"
MESHES = sorted(p for p in BAD.iterdir() if p.suffix in (".obj", ".ply"))
CONFS = sorted(BAD.glob("*.conf"))


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A good simplex mesh file and a good point cloud, for the other argument of a command."""
    d = tmp_path_factory.mktemp("good")
    ico = trimesh.creation.icosphere(subdivisions=1)
    p, off, fv, _ = to_polygons(from_triangles(ico.vertices, ico.faces))
    write_polygons(d / "ball.obj", p, off, fv)
    np.savetxt(d / "cloud.xyz", ico.vertices * 1.3)
    return d


def commands(bad: Path, good: Path, out: Path):
    """Every command that reads ``bad``, writing under ``out``."""
    quick = ["--steps", "1", "--resolution", "1"]
    return {
        "convert": ["convert", bad, out / "o.obj"],
        "convert --repair": ["convert", bad, out / "o.ply", "--repair"],
        "triangulate": ["triangulate", bad, out / "o.obj"],
        "info": ["info", bad],
        "fit --target": ["fit", out / "o.obj", "--target", bad, *quick],
        "fit --points": ["fit", out / "o.obj", "--points", bad, *quick],
        "fit --init-mesh": ["fit", out / "o.obj", "--points", good / "cloud.xyz", "--init-mesh", bad, *quick],
        "morph START": ["morph", bad, good / "ball.obj", out / "o.obj", "--steps", "5"],
        "morph TARGET": ["morph", good / "ball.obj", bad, out / "o.obj", "--steps", "5"],
    }


def run_main(capfd, argv):
    code = cli.main([str(a) for a in argv])
    captured = capfd.readouterr()
    return code, captured.out, captured.err


def assert_one_error_line(code, err, name):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, (name, code, err)
    assert len(lines) == 1 and lines[0].startswith("error: "), (name, err)
    assert "Traceback" not in err


@pytest.mark.parametrize("bad", MESHES, ids=[p.name for p in MESHES])
def test_every_bad_mesh_through_every_command(bad, good, tmp_path, capfd):
    for name, argv in commands(bad, good, tmp_path).items():
        code, out, err = run_main(capfd, ["-q", *argv])
        assert_one_error_line(code, err, name)
        assert list(tmp_path.iterdir()) == [], (name, list(tmp_path.iterdir()))  # no output, no temporary left
        # with --json the error is a JSON object on stdout
        code, out, err = run_main(capfd, ["--json", "-q", *argv])
        assert code == 2 and "error" in json.loads(out), (name, out)
        assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("conf", CONFS, ids=[p.name for p in CONFS])
def test_every_bad_conf(conf, tmp_path, capfd):
    code, out, err = run_main(
        capfd, ["-q", "fit", tmp_path / "o.obj", "--scans", conf, "--steps", "1", "--resolution", "1"]
    )
    assert_one_error_line(code, err, conf.name)
    assert conf.name in err or "scans" in err
    assert list(tmp_path.iterdir()) == []


def test_conf_errors_name_the_line_and_the_problem(tmp_path, capfd):
    expect = {
        "short_line.conf": "line 1: expected 'bmesh file",
        "zero_quaternion.conf": "quaternion (0 0 0 0) is zero",
        "binary.conf": "binary file",
        "missing_scans.conf": "2 of the 2 scans in missing_scans.conf are missing",
    }
    for name, text in expect.items():
        code, _, err = run_main(capfd, ["fit", tmp_path / "o.obj", "--scans", BAD / name])
        assert code == 2 and text in err, (name, err)


def test_names_with_a_typo_and_missing_scans_are_reported(tmp_path, capfd):
    conf = shared_file("range_scans/stanford_bunny/bun.conf")
    code, _, err = run_main(capfd, ["fit", tmp_path / "o.obj", "--scans", conf, "--names", "bun000.ply", "bun0045.ply"])
    assert code == 2 and "--names: 1 name not in bun.conf: bun0045.ply" in err
    # the published bun.conf lists ten scans, six are distributed: the fit runs, and says so
    code, out, err = run_main(
        capfd, ["--json", "fit", tmp_path / "o.obj", "--scans", conf, "--steps", "2", "--resolution", "1"]
    )
    assert code == 0, err
    assert sorted(json.loads(out)["missing_scans"]) == ["chin.ply", "ear_back.ply", "top2.ply", "top3.ply"]
    assert "warning: 4 scans listed in bun.conf are not there" in err


@pytest.mark.parametrize("n", [1, 2, 3, 100])
def test_fit_refuses_too_few_or_coincident_points(tmp_path, capfd, n):
    pts = np.tile([[0.5, 0.2, 0.1]], (n, 1)) if n == 100 else np.eye(3)[:n]
    np.savetxt(tmp_path / "p.xyz", pts)
    code, _, err = run_main(capfd, ["fit", tmp_path / "o.obj", "--points", tmp_path / "p.xyz"])
    assert code == 2
    assert ("coincide" in err) if n == 100 else (f"{n} point" in err and "at least 4" in err), err
    assert not (tmp_path / "o.obj").exists()


def test_missing_inputs_directories_and_bad_output_places(tmp_path, capfd, good):
    missing = tmp_path / "nope.obj"
    for argv, flag in (
        (["triangulate", missing, tmp_path / "o.obj"], "IN: file not found"),
        (["info", missing], "IN: file not found"),
        (
            ["fit", tmp_path / "o.obj", "--points", good / "cloud.xyz", "--init-mesh", missing],
            "--init-mesh: file not found",
        ),
        (["morph", missing, good / "ball.obj", tmp_path / "o.obj"], "START: file not found"),
        (["morph", good / "ball.obj", missing, tmp_path / "o.obj"], "TARGET: file not found"),
        (["info", tmp_path], "is a directory"),
        (["convert", good / "ball.obj", good / "ball.obj" / "o.obj"], "is a file, not a folder"),
        (["convert", good / "ball.obj", "/proc/o.obj"], "cannot write /proc/o.obj"),
        (["triangulate", good / "ball.obj", tmp_path / "o.xyz"], "cannot write o.xyz: use one of"),
        (["convert", good / "ball.obj", tmp_path / "o.stl"], "cannot write o.stl: use one of .obj, .ply"),
        (
            ["morph", good / "ball.obj", good / "ball.obj", tmp_path / "o.obj", "--frame-step", "0"],
            "--frame-step must be",
        ),
        (["convert", good / "ball.obj", good / "ball.obj"], "is also an input; it is not overwritten"),
        (["info"], "the following arguments are required"),
    ):
        code, out, err = run_main(capfd, argv)
        assert_one_error_line(code, err, argv[0])
        assert flag in err, (argv, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # not even an empty o.xyz


def test_overwrite_is_allowed_when_asked(tmp_path, capfd):
    ico = trimesh.creation.icosphere(subdivisions=1)
    f = tmp_path / "m.ply"
    write_polygons(f, ico.vertices, np.arange(0, 3 * len(ico.faces) + 1, 3), ico.faces.ravel())
    before = f.read_bytes()
    code, _, err = run_main(capfd, ["convert", f, f, "--overwrite"])
    assert code == 0, err
    assert f.read_bytes() != before and len(read_polygons(f)[1]) - 1 == 42  # the simplex mesh: 42 faces


def test_a_failure_after_the_first_output_leaves_no_output(tmp_path, capfd, monkeypatch, good):
    def broken(*a, **k):
        raise RuntimeError("the .blend writer broke")

    monkeypatch.setattr(cli, "_bake_fit_blend", broken)
    code, _, err = run_main(
        capfd,
        [
            "fit",
            tmp_path / "o.obj",
            "--points",
            good / "cloud.xyz",
            "--steps",
            "2",
            "--resolution",
            "1",
            "--blend",
            tmp_path / "o.blend",
        ],
    )
    assert code == 2 and "the .blend writer broke" in err and "--debug" in err
    assert list(tmp_path.iterdir()) == []  # the OBJ, written first, is not left alone
    code, _, err = run_main(
        capfd,
        [
            "--debug",
            "fit",
            tmp_path / "o.obj",
            "--points",
            good / "cloud.xyz",
            "--steps",
            "2",
            "--resolution",
            "1",
            "--blend",
            tmp_path / "o.blend",
        ],
    )
    assert code == 2 and "Traceback" in err  # the traceback is kept behind --debug


def test_a_real_process_shows_one_line(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "simplex_addon.cli", "info", str(BAD / "nonint_index.obj")],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        f"error: cannot read {BAD / 'nonint_index.obj'}: line 4: face index 'x' is not an integer"
    ]
    r = subprocess.run(
        [sys.executable, "-m", "simplex_addon.cli", "info", "--json", str(tmp_path / "x.obj")],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and json.loads(r.stdout) == {"error": f"IN: file not found: {tmp_path / 'x.obj'}"}


# ------------------------------------------------------------------ files that are fine and were refused
def _write_ply(path, v, f, fmt="ascii", vtype="float"):
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    head = (
        f"ply\nformat {fmt} 1.0\nelement vertex {len(v)}\n"
        + "".join(f"property {vtype} {c}\n" for c in "xyz")
        + f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    if order is None:
        body = "".join(f"{a!r} {b!r} {c!r}\n" for a, b, c in v.tolist()) + "".join(
            f"3 {a} {b} {c}\n" for a, b, c in f.tolist()
        )
        path.write_bytes(head + body.encode())
        return
    code = {"float": "f", "double": "d"}[vtype]
    body = b"".join(struct.pack(order + "3" + code, *row) for row in v.tolist())
    body += b"".join(struct.pack(order + "B3i", 3, *row) for row in f.tolist())
    path.write_bytes(head + body)


@pytest.mark.parametrize(
    "fmt,vtype",
    [
        ("ascii", "float"),
        ("binary_little_endian", "double"),
        ("binary_big_endian", "float"),
        ("binary_big_endian", "double"),
    ],
)
def test_info_reads_ascii_double_and_big_endian_ply(tmp_path, capfd, fmt, vtype):
    ico = trimesh.creation.icosphere(subdivisions=2)
    f = tmp_path / "m.ply"
    _write_ply(f, ico.vertices, ico.faces, fmt, vtype)
    v, t = load_triangle_mesh(f)
    assert np.array_equal(t, ico.faces)
    tol = 0 if vtype == "double" or fmt == "ascii" else 1e-7
    assert np.abs(v - ico.vertices).max() <= tol
    code, out, err = run_main(capfd, ["--json", "info", f])
    assert code == 0, err
    assert json.loads(out)["n_nodes"] == len(ico.faces)


def test_info_reads_stanfords_own_bun_zipper(capfd):
    code, out, err = run_main(capfd, ["--json", "info", shared_file("open/bun_zipper.ply")])
    assert code == 0, err
    info = json.loads(out)
    # 69,451 triangles with 5 holes in the base: a node per triangle, more on the holes' rims, 5 ends
    assert info["kind"].startswith("triangles") and info["n_ends"] == 5 and info["n_nodes"] >= 69451


def test_obj_with_tabs_indentation_and_continued_lines_is_read(tmp_path):
    ico = trimesh.creation.icosphere(subdivisions=1)
    lines = [f"\t v\t{a} {b}\t{c}" for a, b, c in ico.vertices.tolist()]
    faces = [f"  f {a + 1} {b + 1} \\\n {c + 1}" for a, b, c in ico.faces.tolist()]
    f = tmp_path / "tabs.obj"
    f.write_text("\n".join(lines + faces) + "\n")
    v, t = load_triangle_mesh(f)
    assert np.array_equal(t, ico.faces) and np.array_equal(v, ico.vertices)


# ------------------------------------------------------------------ exact positions
def test_far_away_sphere_comes_back_exactly_through_ply_and_obj(tmp_path, capfd):
    ico = trimesh.creation.icosphere(subdivisions=3)
    v = ico.vertices + [5e5, 4e6, 0.0]
    f = tmp_path / "far.ply"
    write_polygons(f, v, np.arange(0, 3 * len(ico.faces) + 1, 3), ico.faces.ravel())
    assert np.array_equal(load_triangle_mesh(f)[0], v)  # the file holds float64: bit for bit
    for ext in ("ply", "obj"):
        s, back = tmp_path / f"s.{ext}", tmp_path / f"back.{ext}"
        assert run_main(capfd, ["-q", "convert", f, s])[0] == 0
        p, _, _ = read_polygons(s)
        mesh = from_triangles(v, ico.faces)
        assert np.array_equal(p, mesh.points)  # the simplex file is exact too
        assert run_main(capfd, ["-q", "triangulate", s, back])[0] == 0
        err = np.abs(load_triangle_mesh(back)[0] - v).max()
        assert err < 1e-8, err  # was 0.61 with float32 PLY (the least-squares inverse: round-off at 4e6)


def test_coordinates_past_float32_are_kept_or_refused(tmp_path, capfd):
    ico = trimesh.creation.icosphere(subdivisions=1)
    f = tmp_path / "big.ply"
    write_polygons(f, ico.vertices * 1e39, np.arange(0, 3 * len(ico.faces) + 1, 3), ico.faces.ravel())
    assert run_main(capfd, ["-q", "convert", f, tmp_path / "s.ply"])[0] == 0
    p, _, _ = read_polygons(tmp_path / "s.ply")
    assert np.isfinite(p).all() and np.abs(p).max() > 1e38
    code, _, err = run_main(capfd, ["triangulate", tmp_path / "s.ply", tmp_path / "t.stl"])
    assert code == 2 and "stores float32 positions" in err and not (tmp_path / "t.stl").exists()
    with pytest.raises(Exception, match="not finite"):
        write_polygons(tmp_path / "x.ply", [[np.inf, 0, 0]] * 3, [0, 3], [0, 1, 2])
    assert not (tmp_path / "x.ply").exists()


def test_loose_vertices_beside_faces_are_reported(tmp_path, capfd):
    ico = trimesh.creation.icosphere(subdivisions=1)
    f = tmp_path / "loose.obj"
    body = "".join(f"v {a} {b} {c}\n" for a, b, c in ico.vertices.tolist()) + "v 9 9 9\nv 8 8 8\nl 43 44\n"
    f.write_text(body + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in ico.faces.tolist()))
    code, out, err = run_main(capfd, ["--json", "convert", f, tmp_path / "s.obj"])
    assert code == 0
    assert json.loads(out)["unreferenced_vertices"] == 2
    assert "warning: 2 vertices are used by no face and were left out (first: vertex 42" in err


def test_no_temporary_folder_is_left_beside_outputs(tmp_path, capfd, good):
    assert run_main(capfd, ["-q", "triangulate", good / "ball.obj", tmp_path / "t.stl"])[0] == 0
    assert sorted(os.listdir(tmp_path)) == ["t.stl"]


def test_mutated_files_give_a_mesh_or_a_simplex_error_never_another_exception(tmp_path):
    import random

    from simplex_addon.core import SimplexError

    ico = trimesh.creation.icosphere(subdivisions=1)
    off, fv = np.arange(0, 3 * len(ico.faces) + 1, 3), ico.faces.ravel()
    write_polygons(tmp_path / "b.ply", ico.vertices, off, fv)
    write_polygons(tmp_path / "b.obj", ico.vertices, off, fv)
    _write_ply(tmp_path / "a.ply", ico.vertices, ico.faces)
    seeds = [(p.suffix, p.read_bytes()) for p in (tmp_path / "b.ply", tmp_path / "b.obj", tmp_path / "a.ply")]
    rng = random.Random(0)
    for _trial in range(600):
        suffix, data = rng.choice(seeds)
        data = bytearray(data)
        for _ in range(rng.randint(1, 8)):  # flip, cut, insert digits and keywords, truncate
            i = rng.randrange(max(len(data), 1))
            r = rng.random()
            if r < 0.4 and data:
                data[i] = rng.randrange(256)
            elif r < 0.6:
                del data[i : i + rng.randint(1, 50)]
            elif r < 0.8:
                data[i:i] = bytes(rng.choice(b"0123456789 -.\n\tnaninfe/\\") for _ in range(rng.randint(1, 10)))
            else:
                data = data[:i]
        f = tmp_path / f"m{suffix}"
        f.write_bytes(bytes(data))
        for read in (read_polygons, load_triangle_mesh):
            try:
                read(f)
            except SimplexError:
                pass  # anything else escapes and fails the test, with the trial in the traceback


def test_progress_lines_name_the_output_given_not_the_staging(tmp_path, capfd, good):
    code, _, err = run_main(capfd, ["triangulate", good / "ball.obj", tmp_path / "t.obj"])
    assert code == 0 and f"wrote {tmp_path / 't.obj'}:" in err and ".simplex-tmp" not in err
