"""Headless Workbench turntables: non-empty frames with the object in view, a video, a sheet."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from blender_helpers import icosphere

from simplex_addon.cli import main
from simplex_addon.core import ParameterError, from_triangles, to_polygons
from simplex_addon.core.io import write_polygons
from simplex_addon.operators import render


@pytest.fixture
def simplex_file(tmp_path):
    v, t = icosphere(2)
    p, off, fv, _ = to_polygons(from_triangles(v, t))
    return write_polygons(tmp_path / "ball.ply", p + [3.0, -2.0, 1.0], off, fv)  # off-centre on purpose


def test_turntable_frames_show_the_object(simplex_file, tmp_path):
    out = tmp_path / "tt"
    res = render.turntable_job(simplex_file, out, n_frames=3, resolution=(96, 72), mp4=True, sheet=tmp_path / "s.png")
    assert len(res["frames"]) == 3 and res["video"] is not None and res["video"].stat().st_size > 0
    bg = None
    for path in res["frames"]:
        px = render.read_png(path)[..., :3]
        assert px.shape == (72, 96, 3)
        if bg is None:
            bg = px[0, 0].copy()  # the corner is background
        obj = np.abs(px - bg).max(axis=2) > 0.05
        assert 0.05 < obj.mean() < 0.9  # something is there, and it is not all object
        # in view: the object touches no border of the frame
        assert not (obj[0].any() or obj[-1].any() or obj[:, 0].any() or obj[:, -1].any())
    sheet = render.read_png(tmp_path / "s.png")
    assert sheet.shape[:2] == (72 * 2, 96 * 2)  # 3 frames on a 2 x 2 grid


def test_turntable_camera_turns_once(simplex_file, tmp_path):
    render.load_scene_objects(simplex_file)
    scene = bpy.context.scene
    render.setup_turntable(scene, [o for o in scene.objects if o.type == "MESH"], n_frames=8)
    pivot = bpy.data.objects["simplex_turntable_pivot"]
    angles = []
    for f in range(1, 10):
        scene.frame_set(f)
        angles.append(pivot.rotation_euler.z)
    assert np.allclose(np.diff(angles), 2 * np.pi / 8)  # linear, a full turn over 8 frames + 1 key


def test_turntable_command_line_and_its_errors(simplex_file, tmp_path, capsys):
    assert (
        main(["-q", "turntable", str(simplex_file), str(tmp_path / "cli"), "--frames", "1", "--resolution", "64x48"])
        == 0
    )
    assert (tmp_path / "cli" / "frame_0001.png").exists()
    assert main(["-q", "turntable", str(simplex_file), str(tmp_path / "x"), "--resolution", "big"]) == 2
    assert "resolution must look like 640x480" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="at least 1 frame"):
        render.turntable_job(simplex_file, tmp_path / "y", n_frames=0)
    assert main(["-q", "turntable", str(tmp_path / "missing.blend"), str(tmp_path / "z")]) == 2
