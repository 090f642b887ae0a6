"""The turntable command on the bad-input corpus: one error line, exit 2, no frame rendered."""

from __future__ import annotations

import pytest

from simplex_addon import cli
from tests.conftest import REPO

BAD = REPO / "tests" / "data" / "bad"
MESHES = sorted(p for p in BAD.iterdir() if p.suffix in (".obj", ".ply"))


@pytest.mark.parametrize("bad", MESHES, ids=[p.name for p in MESHES])
def test_turntable_of_a_bad_file_is_one_error_and_no_frames(bad, tmp_path, capfd):
    out = tmp_path / "frames"
    code = cli.main(
        [
            "-q",
            "turntable",
            str(bad),
            str(out),
            "--frames",
            "2",
            "--resolution",
            "32x32",
            "--contact-sheet",
            str(tmp_path / "sheet.png"),
        ]
    )
    err = capfd.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    frames = list(out.glob("*.png")) if out.exists() else []
    assert frames == [] and not (tmp_path / "sheet.png").exists()


def _simplex_file(tmp_path):
    import trimesh

    from simplex_addon.core import from_triangles, to_polygons
    from simplex_addon.core.io import write_polygons

    ico = trimesh.creation.icosphere(subdivisions=1)
    p, off, fv, _ = to_polygons(from_triangles(ico.vertices, ico.faces))
    return write_polygons(tmp_path / "ball.obj", p, off, fv)


def test_turntable_frames_land_in_the_folder_given_only_when_all_are_rendered(tmp_path, capfd, monkeypatch):
    import json

    from simplex_addon.operators import render

    src = _simplex_file(tmp_path)
    out = tmp_path / "frames"
    code = cli.main(
        [
            "--json",
            "-q",
            "turntable",
            str(src),
            str(out),
            "--frames",
            "3",
            "--resolution",
            "32x32",
            "--contact-sheet",
            str(tmp_path / "sheet.png"),
        ]
    )
    res = json.loads(capfd.readouterr().out)
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["frame_0001.png", "frame_0002.png", "frame_0003.png"]
    assert (tmp_path / "sheet.png").exists() and all(str(out) in f for f in res["frames"])
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".simplex-tmp")]
    # a render that fails after some frames leaves none of this run's frames behind
    real = render.turntable_job

    def failing(*a, **k):
        k["n_frames"] = 2
        real(*a, **k)
        raise RuntimeError("the GPU went away")

    monkeypatch.setattr(render, "turntable_job", failing)
    out2 = tmp_path / "frames2"
    code = cli.main(["-q", "turntable", str(src), str(out2), "--frames", "3", "--resolution", "32x32"])
    assert code == 2 and "the GPU went away" in capfd.readouterr().err
    assert not out2.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".simplex-tmp")]
