#!/usr/bin/env bash
# The main job, results in out/ (or the folder given):
#  1. convert the bundled Spot model to its simplex dual and back (exact round trip);
#  2. fit a sphere to the six bundled Stanford bunny range scans, coarse to fine, with the
#     adaptive schedule (the one docs/images/bunny_fit_evolution.png shows: 1,280 -> 20,480 nodes
#     on icospheres, then T5 to 49,800), bake the fit's evolution to shape keys in a .blend, write
#     the fitted mesh;
#  3. render a turntable video of the fit and a contact sheet, and a strip of the evolution.
# Creates the pinned environment on first use; nothing needs installing by hand.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="$("$here/scripts/bootstrap.sh" | tail -n 1)"
"$here/scripts/system_deps.sh"
out="$(mkdir -p "${1:-$here/out}" && cd "${1:-$here/out}" && pwd)"
cd "$here"
export BLENDER_USER_RESOURCES="$(mktemp -d)"
trap 'rm -rf "$BLENDER_USER_RESOURCES"' EXIT
cli() { "$py" -m simplex_addon.cli "$@"; }
quiet_blender() { grep -v -e 'EGL' -e '| Saved' -e '| Time' -e 'Append frame' -e 'append frame' -e '| Read blend' || true; }

echo "== 1/3 convert: examples/data/spot_triangulated.obj"
cli convert examples/data/spot_triangulated.obj "$out/spot_simplex.obj"
cli triangulate "$out/spot_simplex.obj" "$out/spot_back.ply" --method dual
cli --json info "$out/spot_simplex.obj" > "$out/spot_simplex.json"

echo "== 2/3 fit: a sphere to the Stanford bunny range scans"
cli --json fit "$out/bunny_fit.obj" --scans examples/data/bunny_scans/bun.conf --schedule adaptive \
    --blend "$out/bunny_fit.blend" --up Y 2> >(quiet_blender >&2) > "$out/bunny_fit.json"

echo "== 3/3 render: turntable video, contact sheet, evolution strip"
cli turntable "$out/bunny_fit.obj" "$out/turntable" --frames 36 --resolution 480x360 --mp4 \
    --contact-sheet "$out/bunny_fit_contact_sheet.png" 2>&1 | quiet_blender | grep -v "^frame " || true
"$py" - "$out" <<'PY' 2>&1 | quiet_blender
import sys
from pathlib import Path
from simplex_addon.operators import render
out = Path(sys.argv[1])
render.evolution_sheet(out / "bunny_fit.blend", out / "bunny_fit_evolution.png", n_tiles=6, resolution=(240, 240))
PY
echo "results in $out:"
ls -1 "$out" | sed 's/^/  /'
