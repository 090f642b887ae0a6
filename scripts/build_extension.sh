#!/usr/bin/env bash
# Build and validate the Blender extension zip with Blender's own builder.
#
#   ./scripts/build_extension.sh            -> dist/simplex_mesh-<version>.zip
#
# Wheels for what Blender lacks (scipy, trimesh, networkx; Blender ships numpy) are
# downloaded once into ./wheels (gitignored) for the Python Blender runs (3.11) and
# Linux x86-64; their file names must match blender_manifest.toml's `wheels`.
# PYTHON overrides the interpreter (default: the repo's .venv, which has bpy).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
py="${PYTHON:-$here/.venv/bin/python}"
bpy_dir="$("$py" -c 'import importlib.util, os; print(os.path.dirname(importlib.util.find_spec("bpy").origin))')"
ver="$(ls -d "$bpy_dir"/[0-9]*.[0-9]* | head -n 1)"
ext="$ver/scripts/addons_core/bl_pkg/cli/blender_ext.py"
tags="$ver/scripts/modules/_bpy_internal/extensions/tags.py"

# pinned like requirements.txt; scipy 1.17 publishes manylinux_2_27/2_28 wheels only, so
# both platform tags are accepted (Blender 4.2+ needs glibc 2.28 anyway)
mkdir -p wheels
"$py" -m pip download --quiet --only-binary=:all: --no-deps --python-version 3.11 \
  --platform manylinux_2_17_x86_64 --platform manylinux_2_28_x86_64 \
  --dest wheels scipy==1.17.1 trimesh==5.2.4 networkx==3.4.2 >&2

# every wheel the manifest names must be there
"$py" - <<'PY'
import pathlib, sys, tomllib
m = tomllib.loads(pathlib.Path("blender_manifest.toml").read_text())
missing = [w for w in m.get("wheels", []) if not pathlib.Path(w).is_file()]
if missing:
    sys.exit("blender_manifest.toml names wheels that were not downloaded: " + ", ".join(missing))
PY

rm -rf dist && mkdir -p dist
"$py" "$ext" build --source-dir . --output-dir dist --valid-tags "$tags" >&2
zip="$(ls dist/*.zip)"
"$py" "$ext" validate --valid-tags "$tags" "$zip" >&2
echo "$zip"
