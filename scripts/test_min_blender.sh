#!/usr/bin/env bash
# Run the Blender tests under the oldest Blender the manifest admits (blender_version_min,
# bpy 4.2.0 from PyPI) in its own venv, .venv-blender-4.2 (about 400 MB; built on first use).
# Not part of CI (.ci/run): it downloads a second bpy. Extra arguments go to pytest.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
min="$(sed -n 's/^blender_version_min *= *"\(.*\)"/\1/p' "$here/blender_manifest.toml")"
venv="$here/.venv-blender-$min"
py="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
# the pinned environment, with the manifest's minimum bpy in place of requirements.txt's
grep -v '^bpy==' "$here/requirements.txt" > "$venv/requirements.txt"
echo "bpy==$min" >> "$venv/requirements.txt"
"$venv/bin/python" -m pip install --quiet -r "$venv/requirements.txt"
"$here/scripts/system_deps.sh"
cd "$here"
export BLENDER_USER_RESOURCES="$(mktemp -d)"
trap 'rm -rf "$BLENDER_USER_RESOURCES"' EXIT
"$venv/bin/python" -c "import bpy; print('bpy', bpy.app.version_string)"
exec "$venv/bin/python" -m pytest tests/blender -p no:cacheprovider "$@"
