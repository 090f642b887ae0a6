"""numpy 1 and 2 both: Blender 4.2-5.0 ship numpy 1.26, Blender 5.1 and later numpy 2.

One pipeline (convert with repair, shape parameters, a solve, a morph, back to triangles)
runs with deprecation and future warnings turned into errors. Its figures are compared
(to 1e-9) with those of a run under the other numpy major version on the same core sources,
when one has been made: each run leaves its figures in out/numpy_figures/ under a hash of
simplex_addon/core, so scripts/test_blender_version.sh 5.2.3 (numpy 2) after a run under
5.0.1 (numpy 1) compares the two. The geometry of the conversion is also compared with
figures recorded under numpy 1.26.4.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import trimesh

from simplex_addon.core import from_triangles, local_geometry, mesh_volume, repair_triangles, to_triangles
from simplex_addon.core.morph import morph
from simplex_addon.core.solver import SolverParams, relax

# recorded under numpy 1.26.4, scipy 1.17.1 (Python 3.11): the conversion's geometry only,
# which the solver's development leaves alone
RECORDED = {
    "volume_start": 4.299616621335656,
    "mean_phi": 0.08458330436136265,
    "mean_eps": 0.33320233384930936,
}
REPO = Path(__file__).resolve().parents[2]
FIGURES = REPO / "out" / "numpy_figures"


def core_hash() -> str:
    h = hashlib.sha256()
    for f in sorted((REPO / "simplex_addon" / "core").rglob("*.py")) + [Path(__file__)]:
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def close(a, b) -> bool:
    return a == b if isinstance(a, int) else abs(a - b) <= 1e-9 * max(1.0, abs(b))


def pipeline():
    ico = trimesh.creation.icosphere(subdivisions=3)
    v = np.asarray(ico.vertices, dtype=np.float64)
    # a deterministic bumpy ellipsoid (no random numbers: their streams may change between versions)
    v = v * [1.0, 0.8, 1.3] * (1.0 + 0.1 * np.sin(3.0 * v[:, :1]) * np.cos(2.0 * v[:, 1:2]))
    v, t, _ = repair_triangles(v, np.asarray(ico.faces, dtype=np.int64), weld_distance=1e-9)
    m = from_triangles(v, t)
    g = local_geometry(m.points, m.neighbors)
    out = {"volume_start": mesh_volume(m), "mean_phi": float(np.mean(g.phi)), "mean_eps": float(np.mean(g.eps[:, 0]))}
    relaxed = relax(m, SolverParams(), steps=100)
    out["volume_relaxed"] = mesh_volume(m, relaxed)
    out["relaxed_sum"] = float(np.abs(relaxed).sum())
    target = m.copy()
    target.points[:] = m.points * [1.2, 1.0, 0.9]
    start = m.copy()
    start.points[:] = relaxed
    r = morph(start, target, steps=300, record_every=100)
    out["morph_steps"] = r.steps
    out["morph_distance"] = r.distance
    tv, tt = to_triangles(start)[:2]
    out["tri_volume"] = float(trimesh.Trimesh(tv, tt, process=False).volume)
    return out


def test_no_deprecated_numpy_or_scipy_calls_and_the_same_results():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        warnings.simplefilter("error", PendingDeprecationWarning)
        warnings.simplefilter("error", FutureWarning)
        got = pipeline()
    for k, want in RECORDED.items():
        assert close(got[k], want), (k, got[k], want)
    major = int(np.__version__.split(".")[0])
    FIGURES.mkdir(parents=True, exist_ok=True)
    mine = FIGURES / f"{core_hash()}-numpy{major}.json"
    mine.write_text(json.dumps({"numpy": np.__version__, **got}, indent=1))
    other = FIGURES / f"{core_hash()}-numpy{3 - major}.json"
    if other.is_file():  # a run under the other numpy, on these same sources
        theirs = json.loads(other.read_text())
        for k, v in got.items():
            assert close(v, theirs[k]), (k, v, f"numpy {theirs['numpy']}: {theirs[k]}")
