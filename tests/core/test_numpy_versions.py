"""numpy 1 and 2 both: Blender 4.2-5.0 ship numpy 1.26, Blender 5.1 and later numpy 2.

The same pipeline (convert with repair, shape parameters, a solve, a morph, back to
triangles) runs with numpy's and scipy's deprecation warnings turned into errors, and
gives the figures recorded below under numpy 1.26.4 (bpy 5.0.1's) to 1e-9. The suite
runs under numpy 2 through scripts/test_blender_version.sh 5.2.3.
"""

from __future__ import annotations

import warnings

import numpy as np
import trimesh

from simplex_addon.core import from_triangles, local_geometry, mesh_volume, repair_triangles, to_triangles
from simplex_addon.core.morph import morph
from simplex_addon.core.solver import SolverParams, relax

# recorded under numpy 1.26.4, scipy 1.17.1 (Python 3.11)
RECORDED = {
    "volume_start": 4.299616621335656,
    "mean_phi": 0.08458330436136265,
    "mean_eps": 0.33320233384930936,
    "volume_relaxed": 4.297408511738029,
    "relaxed_sum": 1946.3003157949001,
    "morph_steps": 300,
    "morph_distance": 3.9047427638173687e-08,
    "tri_volume": 4.315315064011773,
}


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


def test_no_deprecated_numpy_or_scipy_calls_and_the_recorded_results():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        warnings.simplefilter("error", PendingDeprecationWarning)
        warnings.simplefilter("error", FutureWarning)
        got = pipeline()
    for k, want in RECORDED.items():
        if isinstance(want, int):
            assert got[k] == want, k
        else:
            assert abs(got[k] - want) <= 1e-9 * max(1.0, abs(want)), (k, got[k], want)
