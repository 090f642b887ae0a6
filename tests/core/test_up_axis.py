"""One up-axis rule for every command (core.io.up_axis)."""

from __future__ import annotations

import pytest

from simplex_addon.cli import build_parser
from simplex_addon.core import ParameterError
from simplex_addon.core.io import up_axis


@pytest.mark.parametrize("name", ["bunny.obj", "scan.PLY", "armadillo.off", "bun.conf", "cloud.pcd", "a.glb"])
def test_mesh_scan_and_point_files_are_y_up(name):
    assert up_axis(name) == "Y"


@pytest.mark.parametrize("name", ["part.stl", "part.3MF", "shot.blend"])
def test_cad_files_and_blend_files_are_z_up(name):
    assert up_axis(name) == "Z"


def test_a_stated_axis_wins_and_a_bad_one_is_refused():
    assert up_axis("bunny.obj", "Z") == "Z" and up_axis("part.stl", "Y") == "Y"
    with pytest.raises(ParameterError, match="up axis must be auto, Y or Z; got 'X'"):
        up_axis("a.obj", "X")


def test_every_command_with_an_up_flag_defaults_to_the_rule():
    ap = build_parser()
    sub = next(a for a in ap._actions if a.dest == "command")
    for name in ("fit", "morph", "turntable"):
        up = next(a for a in sub.choices[name]._actions if a.dest == "up")
        assert up.default == "auto" and up.choices == ("auto", "Y", "Z"), name
