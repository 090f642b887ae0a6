#!/usr/bin/env bash
# Build and validate the Blender extension zips with Blender's own builder, one zip a platform.
#
#   ./scripts/build_extension.sh                 -> dist/simplex_mesh-<version>-<platform>.zip
#                                                   for every platform in blender_manifest.toml
#   ./scripts/build_extension.sh linux-x64 ...   -> only those platforms (CI: linux-x64)
#
# Options (environment): OUT_DIR (default: dist; it is emptied of earlier zips), PYTHON (the
# interpreter that has bpy; default: the repo's .venv).
#
# Blender ships numpy; what it lacks ships as wheels: scipy (compiled: one wheel for each
# platform and each Python Blender embeds, 3.11 in 4.2-5.0 and 3.13 in 5.1+) and trimesh (pure
# Python). networkx is not shipped: the add-on never imports it, and trimesh imports it lazily
# only for graph functions the add-on does not call (its connected components use scipy).
# The wheels are downloaded once into ./wheels (gitignored) and reused; blender_manifest.toml's
# `wheels` must name exactly the files downloaded here (checked below). The builder
# (--split-platforms) puts into each zip only the wheels whose platform tag fits its platform.
# Prints the path of every zip built on stdout, one a line.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
py="${PYTHON:-$here/.venv/bin/python}"
out_dir="${OUT_DIR:-$here/dist}"
bpy_dir="$("$py" -c 'import importlib.util, os; print(os.path.dirname(importlib.util.find_spec("bpy").origin))')"
ver="$(ls -d "$bpy_dir"/[0-9]*.[0-9]* | head -n 1)"
ext="$ver/scripts/addons_core/bl_pkg/cli/blender_ext.py"
tags="$ver/scripts/modules/_bpy_internal/extensions/tags.py"

# Pinned; the compiled ones per Python. The cp311 wheel must carry the higher version: Blender
# 4.2.0 (up to some 4.2 patch release before 4.2.13) does not filter wheels by Python version,
# it installs one wheel per distribution, the highest version (on a tie, the greatest file name,
# which is cp313's). With scipy 1.17.1 for cp311 and 1.17.0 for cp313, 4.2.0 installs the cp311
# wheel it can load; Blender 4.2.13+ picks the wheel of its own Python (test_extension.py
# checks both choices with Blender's own functions).
compiled="3.11:scipy==1.17.1 3.13:scipy==1.17.0"
pure="trimesh==5.2.4"
# pip's platform tags for each Blender platform: the oldest system each wheel may need
# (Blender 4.2+ needs glibc 2.28 and macOS 11.2; scipy's oldest arm64 wheel is for macOS 12)
pip_platforms() {
  case "$1" in
    linux-x64) echo "--platform manylinux_2_17_x86_64 --platform manylinux_2_28_x86_64" ;;
    windows-x64) echo "--platform win_amd64" ;;
    macos-arm64) echo "--platform macosx_12_0_arm64" ;;
    macos-x64) echo "--platform macosx_11_0_x86_64" ;;
    *) echo "unknown platform: $1" >&2; return 1 ;;
  esac
}

all_platforms="$("$py" -c 'import tomllib; print(" ".join(tomllib.load(open("blender_manifest.toml", "rb"))["platforms"]))')"
platforms="${*:-$all_platforms}"
for p in $platforms; do
  case " $all_platforms " in *" $p "*) ;; *) echo "$p is not in blender_manifest.toml's platforms ($all_platforms)" >&2; exit 2 ;; esac
done

# the manifest's wheels for the chosen platforms, by Blender's own platform filter
wanted() {
  "$py" - "$ext" $platforms <<'PY'
import importlib.util, sys, tomllib
spec = importlib.util.spec_from_file_location("blender_ext", sys.argv[1])
be = importlib.util.module_from_spec(spec); spec.loader.exec_module(be)
wheels = tomllib.load(open("blender_manifest.toml", "rb"))["wheels"]
print("\n".join(w for w in wheels if any(be.blender_platform_compatible_with_wheel_platform_from_filepath(p, w) for p in sys.argv[2:])))
PY
}

mkdir -p wheels
missing="$(wanted | while read -r w; do [ -f "$w" ] || echo "$w"; done)"
if [ -n "$missing" ]; then
  # download into a fresh folder, so that what pip picks is checked against the manifest
  fetch="$(mktemp -d)"
  trap 'rm -rf "$fetch"' EXIT
  for p in $platforms; do
    for pin in $compiled; do
      # shellcheck disable=SC2046
      "$py" -m pip download --quiet --only-binary=:all: --no-deps --python-version "${pin%%:*}" \
        $(pip_platforms "$p") --dest "$fetch" "${pin#*:}" >&2
    done
  done
  "$py" -m pip download --quiet --only-binary=:all: --no-deps --dest "$fetch" "$pure" >&2
  got="$(cd "$fetch" && ls ./*.whl | sed 's|^\./|./wheels/|' | sort)"
  if [ "$got" != "$(wanted | sort)" ]; then
    echo "the wheels downloaded for $platforms are not blender_manifest.toml's:" >&2
    diff <(wanted | sort) <(echo "$got") >&2 || true
    exit 1
  fi
  mv "$fetch"/*.whl wheels/
fi

# Blender's builder reads the manifest from the source folder. For a subset of the platforms,
# build from a copy of the sources whose manifest lists only those (and their wheels).
src="$here"
if [ "$platforms" != "$all_platforms" ]; then
  stage="$(mktemp -d)"
  trap 'rm -rf "$stage" "${fetch:-}"' EXIT
  cp -r __init__.py simplex_addon "$stage/"
  find "$stage" -name __pycache__ -prune -exec rm -rf {} +
  mkdir "$stage/wheels"
  wanted | while read -r w; do cp "$w" "$stage/wheels/"; done
  "$py" - "$stage" $platforms <<'PY'
import re, sys, pathlib
text = pathlib.Path("blender_manifest.toml").read_text()
stage, platforms = sys.argv[1], sys.argv[2:]
wheels = sorted(p.name for p in pathlib.Path(stage, "wheels").iterdir())
text = re.sub(r"(?ms)^platforms = \[.*?\]", "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]", text, count=1)
text = re.sub(r"(?ms)^wheels = \[.*?\]", "wheels = [\n" + "".join(f'  "./wheels/{w}",\n' for w in wheels) + "]", text, count=1)
pathlib.Path(stage, "blender_manifest.toml").write_text(text)
PY
  src="$stage"
fi

mkdir -p "$out_dir"
rm -f "$out_dir"/*.zip
"$py" "$ext" build --source-dir "$src" --output-dir "$out_dir" --split-platforms --valid-tags "$tags" >&2
for p in $platforms; do
  zip="$out_dir/$("$py" -c 'import tomllib; m = tomllib.load(open("blender_manifest.toml", "rb")); print(m["id"] + "-" + m["version"])')-${p//-/_}.zip"
  "$py" "$ext" validate --valid-tags "$tags" "$zip" >&2
  echo "$zip"
done
