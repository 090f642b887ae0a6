"""The open copy repaired on B (issue 12: every frame valid; the copy clean whatever the rounding).

``tests/data/face_opened_copy.npz`` is sphere -> face's copy with its lid opened as an end (1,874 nodes, one end
of 206 nodes), as :func:`~simplex_addon.core.morph_ends.plan_open_target` hands it to the open fit (captured from
``plan_morph`` at 172f949). The open fit with the end's ring nailed on face.obj's loop folds next to the ring, and
how much depends on roundings: 12 folded nodes as saved, 14 folded / 31 crossing pairs with the input moved by
1e-12 relative (seed 4), 22 / 73 in the plan's own run. Before ``_open_copy`` the plan kept that copy as the
morph's last frame (``_unfold_locally`` alone: 3 / 0 and 14 / 31 here, 22 / 73 in the plan).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from simplex_addon.core import metamorphosis as mm
from simplex_addon.core import morph_ends as me
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.mesh import SimplexMesh

DATA = Path(__file__).resolve().parents[1] / "data"


def _opened(eps: float = 0.0, seed: int = 0) -> SimplexMesh:
    d = np.load(DATA / "face_opened_copy.npz")
    p = d["points"].copy()
    if eps:
        p *= 1.0 + eps * np.random.default_rng(seed).standard_normal(p.shape)
    return SimplexMesh(p, d["neighbors"], d["corner_faces"], d["face_is_end"])


def test_open_copy_clean_whatever_the_rounding(shared, eps=1e-12, seed=4):
    vb, tb = load_triangle_mesh(str(shared("open/face.obj")))
    mesh = _opened(eps, seed)
    off, fv = np.asarray(mesh.face_offsets), np.asarray(mesh.face_vertices)
    ends = np.flatnonzero(mesh.face_is_end)
    assert len(ends) == 1
    ring = fv[off[ends[0]] : off[ends[0] + 1]]
    loops = me.boundary_loops(np.asarray(tb))
    assert len(loops) == 1
    out = me._open_copy(mesh, vb, tb, [ring], loops, parts=mm._ends_parts())
    assert np.array_equal(out.neighbors, mesh.neighbors)  # positions only: T is unchanged
    assert fold_count(out) == 0
    assert mesh_self_intersections(out).count == 0
    acc = mm.surface_distances(*me.to_triangles(out), vb, tb)
    assert acc["mean_to_target"] < 0.005 and acc["mean_from_target"] < 0.005
    assert acc["p95_to_target"] < 0.02 and acc["p95_from_target"] < 0.02
