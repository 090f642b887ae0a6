#!/usr/bin/env bash
# Run the whole test suite under the oldest Blender the manifest admits (blender_version_min,
# bpy 4.2.0 from PyPI) in its own venv, .venv-blender-4.2.0 (about 400 MB; built on first use).
# Not part of CI (.ci/run): it downloads a second bpy. Extra arguments go to pytest.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
min="$(sed -n 's/^blender_version_min *= *"\(.*\)"/\1/p' "$here/blender_manifest.toml")"
exec "$here/scripts/test_blender_version.sh" "$min" "$@"
