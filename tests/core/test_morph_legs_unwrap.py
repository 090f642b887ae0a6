"""Issue 12 item 3: a morph whose stars turn past half a turn keeps its frames valid.

Each star's best rotation comes with an angle of at most pi. Where the field's angles pass pi (a
cut tube unrolled into a ball, a twist), neighbours on either side got vectors of opposite
direction and ``R^t`` turned them opposite ways: torus.off -> eight.off's first leg folded 129
nodes and crossed itself in 719 triangle pairs half-way. ``shape_memory.unwrap_rotations`` puts
every vector on the branch nearest its neighbours'; the path still ends on B exactly.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from simplex_addon.core import shape_memory
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.mesh import SimplexMesh
from simplex_addon.core.morph import morph
from simplex_addon.core.shape_memory import MorphPath, unwrap_rotations
from tests.meshes import sphere


def _twisted(turns: float):
    """A sphere stretched 2.5 times along z, and the same twisted about z by ``turns`` from bottom to top."""
    m = sphere(3)
    p = m.points.copy()
    p[:, 2] *= 2.5
    a = 2.0 * np.pi * turns * (p[:, 2] - p[:, 2].min()) / np.ptp(p[:, 2])
    q = p.copy()
    q[:, 0] = np.cos(a) * p[:, 0] - np.sin(a) * p[:, 1]
    q[:, 1] = np.sin(a) * p[:, 0] + np.cos(a) * p[:, 1]
    return SimplexMesh(p, m.neighbors, m.corner_faces, m.face_is_end), q


def test_unwrapped_rotations_are_the_same_rotations_and_continuous():
    a, q = _twisted(1.25)
    path = MorphPath(a.neighbors, a.points, q)
    w = path._rotvec  # unwrapped
    nb = np.asarray(a.neighbors)
    raw = Rotation.from_matrix(Rotation.from_rotvec(w).as_matrix()).as_rotvec()  # the principal branch again
    assert np.linalg.norm(raw, axis=1).max() <= np.pi + 1e-9
    np.testing.assert_allclose(Rotation.from_rotvec(w).as_matrix(), Rotation.from_rotvec(raw).as_matrix(), atol=1e-12)
    assert np.linalg.norm(w, axis=1).max() > 1.1 * np.pi  # the twist passes half a turn: some vectors were moved

    def torn(v):  # edges whose two vectors are more than pi apart
        return sum(int((np.linalg.norm(v - v[nb[:, k]], axis=1) > np.pi).sum()) for k in range(3))

    assert torn(raw) > 20 and torn(w) == 0  # opposite vectors side by side before; none after
    # a field that never passes half a turn is left as it is, to the bit
    small = raw * (0.4 * np.pi / np.linalg.norm(raw, axis=1).max())
    assert np.array_equal(unwrap_rotations(small, nb), small)


def test_a_twist_past_half_a_turn_morphs_without_folds_and_lands(monkeypatch):
    a, q = _twisted(1.25)
    assert fold_count(a, q) == 0 and mesh_self_intersections(a, q).count == 0

    def worst(res):
        return max(fold_count(a, x) for x in res.states), max(mesh_self_intersections(a, x).count for x in res.states)

    res = morph(a, q, steps=20, record_every=2)
    assert res.distance < 1e-12
    assert worst(res) == (0, 0)
    # the principal branches (the old path) tear the twist where its angle passes pi
    monkeypatch.setattr(shape_memory, "unwrap_rotations", lambda w, nb: np.array(w))
    monkeypatch.setattr(shape_memory, "UNWRAP_TREE", False)  # (nor along the tree)
    old = morph(a, q, steps=20, record_every=2)
    f, x = worst(old)
    assert f > 50 and x > 500


def test_the_cut_torus_unrolls_into_its_ball_with_few_folds(monkeypatch):
    """torus.off cut along its shortest non-separating cycle (T4) morphed into its evened spherical
    embedding: the first half of the first leg through genus 0 (docs/MATH.md 7.4a), where it folded."""
    from simplex_addon.core import from_triangles
    from simplex_addon.core.io import load_triangle_mesh
    from simplex_addon.core.metamorphosis import _cut_handles, _even_on_sphere, _spherical_embedding
    from simplex_addon.core.topology.editor import MeshEditor
    from tests.conftest import shared_file

    a = from_triangles(*load_triangle_mesh(shared_file("closed/torus.off")))
    ed = MeshEditor(a)
    _cut_handles(ed, a, 1)
    cut = ed.to_mesh()[0]
    assert cut.counts.genus == 0
    ball = _even_on_sphere(cut, _spherical_embedding(cut)) * 0.5 * float(np.ptp(a.points, axis=0).max())
    assert fold_count(cut, ball) == 0

    def worst(res):
        return max(fold_count(cut, x) for x in res.states), max(
            mesh_self_intersections(cut, x).count for x in res.states
        )

    res = morph(cut, ball, steps=16, record_every=2)
    assert res.distance < 1e-12
    f, x = worst(res)
    assert f <= 30 and x <= 40  # measured 12 and 6 at 20 steps (83 and 550 with the principal branches)
    monkeypatch.setattr(shape_memory, "unwrap_rotations", lambda w, nb: np.array(w))
    monkeypatch.setattr(shape_memory, "UNWRAP_TREE", False)  # (nor along the tree)
    f0, x0 = worst(morph(cut, ball, steps=16, record_every=2))
    assert f0 > 2 * f and x0 > 200
