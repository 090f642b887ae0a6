#!/usr/bin/env bash
# The main job: convert the bundled model to its simplex dual and back, writing results to out/.
# Creates the pinned environment on first use; nothing needs installing by hand.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="$("$here/scripts/bootstrap.sh" | tail -n 1)"
out="${1:-$here/out}"
mkdir -p "$out"
cd "$here"
"$py" -m simplex_addon.cli convert examples/data/spot_triangulated.obj "$out/spot_simplex.obj"
"$py" -m simplex_addon.cli triangulate "$out/spot_simplex.obj" "$out/spot_back.ply" --method dual
"$py" -m simplex_addon.cli --json info "$out/spot_simplex.obj" > "$out/spot_simplex.json"
echo "results in $out: spot_simplex.obj (n-gons), spot_back.ply (triangles again), spot_simplex.json (counts)"
