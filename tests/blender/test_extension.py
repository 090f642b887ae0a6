"""The extension zip, built and validated by Blender's own tool, installed and run.

The build downloads the wheels from PyPI once into ./wheels (gitignored; reused
afterwards). Installing runs in a subprocess with its own BLENDER_USER_RESOURCES
so the in-process registration of the other tests is not disturbed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def built_zip():
    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text())
    had_wheels = all((REPO / w).is_file() for w in manifest["wheels"])
    env = dict(os.environ, PYTHON=sys.executable)
    proc = subprocess.run([str(REPO / "scripts" / "build_extension.sh")], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=600)
    if proc.returncode and not had_wheels and "pip" in proc.stderr.lower():
        pytest.skip(f"could not download the wheels from PyPI:\n{proc.stderr[-2000:]}")
    assert proc.returncode == 0, proc.stderr
    path = REPO / proc.stdout.strip().splitlines()[-1]
    assert path.name == f"{manifest['id']}-{manifest['version']}.zip"
    return path, manifest


def test_zip_contents(built_zip):
    path, manifest = built_zip
    names = zipfile.ZipFile(path).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names
    assert "simplex_addon/operators/bridge.py" in names and "simplex_addon/core/convert.py" in names
    for w in manifest["wheels"]:
        assert w.removeprefix("./") in names
    for bad in ("tests/", "benchmarks/", "scripts/", "examples/", "docs/", ".venv/", ".git/", "dist/", "__pycache__"):
        assert not any(bad in n for n in names), bad
    assert not any(n.endswith((".pyc", ".zip")) for n in names)
    assert len(manifest["tagline"]) <= 64 and not manifest["tagline"].endswith(".")


def test_installed_extension_runs(built_zip, tmp_path):
    path, _ = built_zip
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    proc = subprocess.run([sys.executable, str(Path(__file__).with_name("_installed_extension_check.py")), str(path)],
                          env=env, capture_output=True, text=True, timeout=300)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    r = json.loads(lines[-1][len("RESULT "):])
    assert "bl_ext.user_default.simplex_mesh" in r["addons"]
    assert r["operator_module"].startswith("bl_ext.user_default.simplex_mesh.simplex_addon.operators")
    ext_site = str(tmp_path / "user" / "extensions" / ".local")
    assert r["scipy"].startswith(ext_site) and r["trimesh"].startswith(ext_site)  # the bundled wheels
    assert r["convert"] == ["FINISHED"] and r["to_triangles"] == ["FINISHED"]
    assert r["name"] == "Icosphere_simplex"
    assert {k: r["counts"][k] for k in ("nodes", "faces", "ends", "genus")} == {
        "nodes": 80, "faces": 42, "ends": 0, "genus": 0}
    assert r["degrees"] == [3] and r["tris"] == 80
