"""Issue 12 item 3: a leg whose target crowds stars (a cut handle's ends) keeps its frames valid.

``MorphPath`` blends each star's offsets linearly, so a star shrinking by ``s`` has size ``1 - t (1 - s)``:
where B crowds the stars round a cut (torus.off -> eight's copy: its rims 20-70 times smaller than on A)
they all keep about their size until late, then shrink at once by different factors side by side, and
the rings round the cut fold (torus.off -> eight's first leg: 33 folded nodes, 57 crossing pairs).
``morph_legs.GradedPath`` blends each star's size geometrically (``s^t``), its shape and rotation as before.
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import from_triangles, morph_legs
from simplex_addon.core.fitting import fold_count
from simplex_addon.core.intersect import mesh_self_intersections
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.mesh import SimplexMesh
from simplex_addon.core.shape_memory import MorphPath
from tests.conftest import shared_file
from tests.meshes import sphere


def test_a_uniformly_scaled_target_is_reached_through_geometric_sizes():
    m = sphere(3)
    a = m.points - m.points.mean(axis=0)
    b = 8.0 * a
    plain, graded = MorphPath(m.neighbors, a, b), morph_legs.GradedPath(m.neighbors, a, b)
    # both ends are MorphPath's, to the bit
    for t in (0.0, 1.0):
        assert np.array_equal(graded.exact(t), plain.exact(t))
    # half-way every star is sqrt(8) times A's (the linear blend: 4.5 times)
    np.testing.assert_allclose(graded.exact(0.5), np.sqrt(8.0) * a, rtol=0, atol=1e-9)
    np.testing.assert_allclose(plain.exact(0.5), 4.5 * a, rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def cut_torus():
    from simplex_addon.core.metamorphosis import _cut_handles, _even_on_sphere, _spherical_embedding
    from simplex_addon.core.topology.editor import MeshEditor

    a = from_triangles(*load_triangle_mesh(shared_file("closed/torus.off")))
    ed = MeshEditor(a)
    _cut_handles(ed, a, 1)
    cut = ed.to_mesh()[0]
    # the cut torus's evened spherical embedding: the cut's ends crowded into small caps (the plan's start)
    ball = _even_on_sphere(cut, _spherical_embedding(cut)) * 0.5 * float(np.ptp(a.points, axis=0).max())
    assert cut.counts.genus == 0 and fold_count(cut, ball) == 0
    return cut, ball


def _worst(mesh: SimplexMesh, goal, monkeypatch, graded: bool):
    monkeypatch.setattr(morph_legs, "GRADED", graded)
    m = morph_legs._leg_morph(mesh, goal, steps=16, record_every=2)
    assert isinstance(m._path, morph_legs.GradedPath) == graded
    while not m.done:
        m.step(2)
    res = m.result()
    assert res.distance < 1e-12  # lands on the target either way
    states = [np.asarray(x, dtype=np.float32).astype(np.float64) for x in res.states]  # as baked
    return max(fold_count(mesh, x) for x in states), max(mesh_self_intersections(mesh, x).count for x in states)


def test_the_cut_torus_unrolls_into_its_crowded_ball_without_crossing_itself(cut_torus, monkeypatch):
    cut, ball = cut_torus
    folds, crossings = _worst(cut, ball, monkeypatch, graded=True)
    assert folds <= 4 and crossings == 0  # measured 2 and 0
    f0, x0 = _worst(cut, ball, monkeypatch, graded=False)
    assert f0 >= 3 * max(folds, 1) and x0 > 0  # measured 12 and 9 with the linear blend
