"""A command line that behaves like one: summaries, flags anywhere, JSON errors, defaults in --help,
flag names in errors, a readable repair report, a `simplex` console command."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import trimesh

from simplex_addon.cli import build_parser, flag_words, main

REPO = Path(__file__).resolve().parents[2]


def sphere_file(path, weld_broken=False):
    m = trimesh.creation.icosphere(1)
    v, t = np.asarray(m.vertices), np.asarray(m.faces).copy()
    if weld_broken:  # one triangle gets its own copy of a vertex: an unwelded seam
        v = np.vstack([v, v[t[0, 0]]])
        t[0, 0] = len(v) - 1
    trimesh.Trimesh(v, t, process=False).export(str(path))
    return path


def test_info_prints_a_summary_and_json_and_quiet_go_anywhere(tmp_path, capsys):
    f = sphere_file(tmp_path / "ball.obj")
    assert main(["info", str(f)]) == 0
    out = capsys.readouterr().out
    assert "80 nodes, 42 faces (0 ends), 1 component(s), genus 0" in out
    for argv in (["--json", "info", str(f)], ["info", str(f), "--json"], ["info", "--json", str(f), "-q"]):
        assert main(argv) == 0
        data = json.loads(capsys.readouterr().out)
        assert data["n_nodes"] == 80 and data["genus"] == 0, argv


def test_errors_come_out_as_json_in_json_mode(tmp_path, capsys):
    assert main(["info", str(tmp_path / "missing.obj"), "--json"]) == 2
    captured = capsys.readouterr()
    assert "file not found" in json.loads(captured.out)["error"]
    assert main(["convert", "a.obj", "b.obj", "--bogus", "--json"]) == 2
    assert json.loads(capsys.readouterr().out) == {"error": "unrecognized arguments: --bogus (see --help)"}
    assert main(["morph", "a", "b", "c.obj", "--every", "0", "--json"]) == 2
    assert json.loads(capsys.readouterr().out)["error"] == "--every must be at least 1; got 0"


def test_help_shows_every_default():
    ap = build_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    checked = 0
    for name, parser in sub.choices.items():
        text = " ".join(parser.format_help().split())
        for a in parser._actions:
            if a.option_strings and a.default not in (None, False, argparse.SUPPRESS):
                assert f"(default: {a.default})" in text, (name, a.option_strings)
                checked += 1
    assert checked >= 20  # --frames, --resolution, --steps, --every, --hold, --placement, ...
    assert "(default: 36)" in sub.choices["turntable"].format_help()


def test_core_messages_are_told_in_the_flags_words():
    assert flag_words("record_every must be >= 0; got -1") == "--every must be >= 0; got -1"
    assert flag_words("resolution must be an icosphere subdivision in 1..7; got 9").startswith("--resolution must")
    assert flag_words("unwelded duplicate vertices; use the repair option (weld by distance)").endswith(
        "use --repair (weld by distance)"
    )
    assert flag_words("--every must be at least 1") == "--every must be at least 1"  # already a flag: unchanged


def test_convert_advice_names_its_flag_and_the_repair_report_is_readable(tmp_path, capsys):
    f = sphere_file(tmp_path / "seam.obj", weld_broken=True)
    assert main(["convert", str(f), str(tmp_path / "out.obj")]) == 2
    err = capsys.readouterr().err
    assert "--repair" in err and "the repair option" not in err
    assert main(["convert", str(f), str(tmp_path / "out.obj"), "--repair", "--json"]) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert data["repair"].startswith("repair: welded 1 vertex")
    assert "RepairReport(" not in captured.out + captured.err
    assert "repair: welded 1 vertex" in captured.err  # the progress line says it too


def test_a_simplex_console_command(tmp_path):
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert project["project"]["scripts"]["simplex"] == "simplex_addon.cli:main"
    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text())
    assert project["project"]["version"] == manifest["version"]
    assert "/pyproject.toml" in manifest["build"]["paths_exclude_pattern"]  # not shipped in the extension
    f = sphere_file(tmp_path / "ball.obj")
    run = subprocess.run(
        [str(REPO / "scripts" / "simplex"), "info", str(f)],
        capture_output=True,
        text=True,
        env={"PYTHON": sys.executable, "PATH": "/usr/bin:/bin"},
    )
    assert run.returncode == 0, run.stderr
    assert "80 nodes" in run.stdout
    run = subprocess.run(
        [str(REPO / "scripts" / "simplex"), "--help"],
        capture_output=True,
        text=True,
        env={"PYTHON": sys.executable, "PATH": "/usr/bin:/bin"},
    )
    assert run.stdout.startswith("usage: simplex ")
