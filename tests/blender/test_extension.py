"""The extension zips, built and validated by Blender's own tool, installed and run.

scripts/build_extension.sh downloads the wheels from PyPI once into ./wheels (gitignored;
reused afterwards). The zip for this machine (linux-x64) is always built and installed;
the other platforms' zips are built when their wheels are in ./wheels, or downloaded when
SIMPLEX_ALL_PLATFORMS=1 (the release scripts set it; CI does not, to spare ~190 MB).
Installing runs in a subprocess with its own BLENDER_USER_RESOURCES so the in-process
registration of the other tests is not disturbed.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MANIFEST = tomllib.loads((REPO / "blender_manifest.toml").read_text())
PLATFORMS = ("linux-x64", "windows-x64", "macos-arm64", "macos-x64")
# the Pythons Blender embeds: 3.11 in 4.2-5.0, 3.13 in 5.1 and later
PYTHONS = ((3, 11), (3, 13))
COMPILED = ("scipy",)  # the wheels with compiled code, one for each platform and Python


def blender_ext():
    """Blender's extension builder (the module behind `blender_ext.py build`), from the bpy in use."""
    bpy_dir = Path(importlib.util.find_spec("bpy").origin).parent
    path = next(bpy_dir.glob("[0-9]*.[0-9]*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    spec = importlib.util.spec_from_file_location("_blender_ext", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


BE = blender_ext()


def wheels_for(platform):
    return [
        w for w in MANIFEST["wheels"] if BE.blender_platform_compatible_with_wheel_platform_from_filepath(platform, w)
    ]


def python_versions(wheels):
    """The Pythons Blender admits a zip with these wheels for (4.2.0's builder knows none)."""
    if not hasattr(BE, "python_versions_from_wheels"):
        return set(PYTHONS)
    return BE.python_versions_from_wheels(wheels)


#: What pip prints when it cannot reach the index (name resolution, refused or timed-out connections).
NETWORK_ERRORS = (
    "NewConnectionError",
    "Failed to establish a new connection",
    "Temporary failure in name resolution",
    "Name or service not known",
    "ConnectTimeoutError",
    "Network is unreachable",
    "ProxyError",
)


def build(platforms, out_dir):
    had_wheels = all((REPO / w).is_file() for p in platforms for w in wheels_for(p))
    env = dict(os.environ, PYTHON=sys.executable, OUT_DIR=str(out_dir))
    proc = subprocess.run(
        [str(REPO / "scripts" / "build_extension.sh"), *platforms],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    # Skip only where PyPI could not be reached (a developer offline), never in CI, and never for
    # any other build failure that happens to mention pip.
    offline = any(s in proc.stderr for s in NETWORK_ERRORS)
    if proc.returncode and not had_wheels and offline and not os.environ.get("CI"):
        pytest.skip(f"could not reach PyPI to download the wheels:\n{proc.stderr[-2000:]}")
    assert proc.returncode == 0, proc.stderr
    zips = [Path(line) for line in proc.stdout.split()]
    stem = f"{MANIFEST['id']}-{MANIFEST['version']}"
    assert [z.name for z in zips] == [f"{stem}-{p.replace('-', '_')}.zip" for p in platforms]
    assert sorted(out_dir.iterdir()) == sorted(zips)  # one zip a platform, nothing else
    return dict(zip(platforms, zips))


@pytest.fixture(scope="module")
def linux_zip(tmp_path_factory):
    return build(["linux-x64"], tmp_path_factory.mktemp("dist"))["linux-x64"]


def zip_manifest(names, zf):
    """The manifest inside a split-platform zip, with the builder's generated section."""
    assert "blender_manifest.toml" in names
    return tomllib.loads(zf.read("blender_manifest.toml").decode())


def check_platform_zip(path, platform):
    """What an artist's Blender will see in the zip for ``platform``."""
    zf = zipfile.ZipFile(path)
    names = zf.namelist()
    m = zip_manifest(names, zf)
    generated = m["build"]["generated"]
    assert generated["platforms"] == [platform]
    carried = sorted("./" + n for n in names if n.endswith(".whl"))
    assert sorted(generated["wheels"]) == carried == sorted(wheels_for(platform))
    for w in carried:  # every wheel is for this platform (or any)
        assert BE.blender_platform_compatible_with_wheel_platform_from_filepath(platform, w), w
    # Blender installs the zip where the Python it embeds is among its wheels' versions
    assert set(PYTHONS) <= python_versions(carried)
    for dist in COMPILED:
        for py in PYTHONS:
            tag = f"cp{py[0]}{py[1]}"
            hits = [w for w in carried if Path(w).name.startswith(dist + "-") and f"-{tag}-{tag}-" in w]
            assert len(hits) == 1, (platform, dist, tag, carried)
    assert not any("networkx" in n for n in names)  # the add-on does not need it
    return names


def test_manifest_has_a_compiled_wheel_for_every_platform_and_python():
    """No download: the manifest's wheel names cover the eight platform and Python pairs."""
    assert tuple(MANIFEST["platforms"]) == PLATFORMS
    for w in MANIFEST["wheels"]:
        assert any(BE.blender_platform_compatible_with_wheel_platform_from_filepath(p, w) for p in PLATFORMS), w
    for p in PLATFORMS:
        for dist in COMPILED:
            for py in PYTHONS:
                tag = f"cp{py[0]}{py[1]}"
                hits = [w for w in wheels_for(p) if Path(w).name.startswith(dist + "-") and f"-{tag}-{tag}-" in w]
                assert len(hits) == 1, (p, dist, tag)
        assert python_versions(wheels_for(p)) >= set(PYTHONS)
    assert not BE.pkg_manifest_validate_field_wheels(MANIFEST["wheels"], True)


def test_blender_4_2_0_installs_the_cp311_scipy():
    """Blender 4.2.0 filters wheels by platform only, then keeps one wheel a distribution.

    Its choice (the highest version; on a tie the greatest file name) must be the cp311
    wheel, the Python it embeds. Later Blenders filter by Python first (checked above: one
    scipy for each Python).
    """
    wm = importlib.import_module("_bpy_internal.extensions.wheel_manager")
    for p in PLATFORMS:
        wheels = wheels_for(p)
        skip = wm.wheel_list_deduplicate_as_skip_set([("simplex_mesh", wheels)])
        kept = [Path(w).name for w in wheels if w not in skip]
        assert len(kept) == len({k.split("-")[0] for k in kept})
        for dist in COMPILED:
            (chosen,) = [k for k in kept if k.startswith(dist + "-")]
            assert "-cp311-cp311-" in chosen, (p, chosen)


def test_zip_contents(linux_zip):
    names = check_platform_zip(linux_zip, "linux-x64")
    assert "__init__.py" in names
    assert "simplex_addon/operators/bridge.py" in names and "simplex_addon/core/convert.py" in names
    for bad in ("tests/", "benchmarks/", "scripts/", "examples/", "docs/", ".venv", ".git/", "dist/", "__pycache__"):
        assert not any(bad in n for n in names), bad
    assert not any(n.endswith((".pyc", ".zip")) or n == "README.md" for n in names)
    assert len(MANIFEST["tagline"]) <= 64 and not MANIFEST["tagline"].endswith(".")


def test_every_platform_zip(tmp_path):
    """All four zips, each validated by Blender's builder (the script runs `validate`)."""
    cached = all((REPO / w).is_file() for w in MANIFEST["wheels"])
    if not cached and os.environ.get("SIMPLEX_ALL_PLATFORMS") != "1":
        pytest.skip("the other platforms' wheels are not in ./wheels; SIMPLEX_ALL_PLATFORMS=1 downloads them")
    zips = build(list(PLATFORMS), tmp_path)
    for p, path in zips.items():
        check_platform_zip(path, p)


def test_installed_extension_runs(linux_zip, tmp_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).with_name("_installed_extension_check.py")), str(linux_zip)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, proc.stdout[-3000:] + proc.stderr[-3000:]
    r = json.loads(lines[-1][len("RESULT ") :])
    assert r["python"] == list(sys.version_info[:2])
    assert r["install"] == ["FINISHED"]
    assert "bl_ext.user_default.simplex_mesh" in r["addons"]
    assert r["operator_module"].startswith("bl_ext.user_default.simplex_mesh.simplex_addon.operators")
    ext_site = str(tmp_path / "user" / "extensions" / ".local")
    assert r["scipy"].startswith(ext_site) and r["trimesh"].startswith(ext_site)  # the bundled wheels
    tag = f"cp{sys.version_info[0]}{sys.version_info[1]}"
    (wheel,) = [w for w in wheels_for("linux-x64") if Path(w).name.startswith("scipy-") and f"-{tag}-" in w]
    assert r["scipy_version"] == Path(wheel).name.split("-")[1]  # the wheel for this Python
    # convert
    assert r["convert"] == ["FINISHED"] and r["name"] == "Icosphere_simplex"
    assert {k: r["counts"][k] for k in ("nodes", "faces", "ends", "genus")} == {
        "nodes": 80,
        "faces": 42,
        "ends": 0,
        "genus": 0,
    }
    assert r["degrees"] == [3]
    # solve, bake
    assert r["solve"] == ["FINISHED"] and r["solve_moved"] > 1e-4
    assert r["bake"] == ["FINISHED"] and r["bake_keys"] == [f"simplex_bake.{k:04d}" for k in range(5)]
    assert r["bake_fcurves"] == 5
    # morph: the ball takes on the egg's proportions (x 1.0, y 0.8, z 1.4)
    assert r["morph"] == ["FINISHED"] and r["morph_keys"] >= 2
    ax, ay, az = r["morph_aspect"]
    assert ay / ax < 0.85 and az / ax > 1.3, r["morph_aspect"]
    assert r["to_triangles"] == ["FINISHED"] and r["tris"] == 320
    # a second install upgrades in place
    assert r["reinstall"] == ["FINISHED"] and r["installed_packages"] == ["simplex_mesh"]
    assert r["addons_after"].count("bl_ext.user_default.simplex_mesh") == 1
    assert r["convert_after"] == ["FINISHED"] and r["name_after"] == "Again_simplex"
