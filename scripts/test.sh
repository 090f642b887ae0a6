#!/usr/bin/env bash
# Run the whole test suite in the pinned environment (creates it on first use).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="$("$here/scripts/bootstrap.sh" | tail -n 1)"
"$here/scripts/system_deps.sh"  # software EGL for the render tests
cd "$here"
# Blender's user folders go somewhere disposable
export BLENDER_USER_RESOURCES="$(mktemp -d)"
trap 'rm -rf "$BLENDER_USER_RESOURCES"' EXIT
# two workers (the machine's two cores), each test file on one worker (its module fixtures built once);
# SIMPLEX_TEST_WORKERS=0 (or -n 0 after the other arguments) runs in this process
exec "$py" -m pytest -n "${SIMPLEX_TEST_WORKERS:-2}" --dist loadfile "$@"
