"""Issue 12: metamorphosis between two positive genera (core.plan_morph through genus 0: A's handles cut, B's joined).

The two pair tests plan one real pair of ../shared/data each (torus.off: 2,400 nodes, eight.off: 1,536): about a
minute each on an idle core, as the first start (every handle of A cut) is clean and plan_morph tries no other.
"""

from __future__ import annotations

import numpy as np

from simplex_addon.core import from_triangles, morph, plan_morph
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.metamorphosis import (
    EVEN_ENOUGH,
    _even_on_sphere,
    _node_areas,
    _spherical_embedding,
    _variants_for,
)
from simplex_addon.core.topology import MeshEditor
from tests.conftest import shared_file


def _euler_genus(mesh) -> int:
    """The genus by Euler's relation, V - E + F = 2 - 2g, counted from the structure itself."""
    n = mesh.n_nodes  # every node has three neighbours: E = 3 V / 2
    chi = n - 3 * n // 2 + mesh.n_faces
    return (2 - chi) // 2


def _assert_within_tolerance(plan):
    acc = plan.accuracy
    assert max(acc["mean_to_target"], acc["mean_from_target"]) < 0.005, acc
    assert max(acc["p95_to_target"], acc["p95_from_target"]) < 0.02, acc


def test_every_handle_is_cut_first_between_two_positive_genera():
    assert _variants_for(2, 1)[0]["cut_all"] and _variants_for(1, 2)[0]["cut_all"]
    assert _variants_for(1, 4)[0]["cut_all"] and _variants_for(2, 4)[0]["cut_all"]
    # the direct path first where the genus is the same (bob -> torus.off: 0.012 %), or one of them is 0
    assert not _variants_for(1, 1)[0]["cut_all"] and not _variants_for(0, 2)[0]["cut_all"]
    assert not _variants_for(2, 0)[0]["cut_all"]
    assert [v["cut_all"] for v in _variants_for(1, 1)] == [False, False, True]


def test_a_cut_handle_is_spread_evenly_on_the_sphere():
    # the harmonic embedding of the cut torus crowds the cut's ends (a conformal map of a tube): the median node
    # had 1 % of the mean area, the 5th percentile 1.5e-5; evened, the 5th percentile is a tenth of the mean
    from simplex_addon.core.fitting import fold_count
    from simplex_addon.core.metamorphosis import _cut_handles

    a = from_triangles(*load_triangle_mesh(shared_file("closed/torus.off")))
    ed = MeshEditor(a)
    _cut_handles(ed, a, 1)
    cut, _ = ed.to_mesh()
    assert _euler_genus(cut) == 0
    x0 = _spherical_embedding(cut)
    q0 = _node_areas(cut, x0)
    x = _even_on_sphere(cut, x0)
    q = _node_areas(cut, x)
    assert np.percentile(q0 / q0.mean(), 5) < 0.01
    assert np.percentile(q / q.mean(), 5) >= EVEN_ENOUGH
    assert fold_count(cut, x) == 0
    np.testing.assert_allclose(np.linalg.norm(x, axis=1), 1.0)


def test_a_torus_becomes_an_eight_through_genus_0():
    a = from_triangles(*load_triangle_mesh(shared_file("closed/torus.off")))
    vb, tb = load_triangle_mesh(shared_file("closed/eight.off"))
    plan = plan_morph(a, vb, tb)
    # B's genus by Euler's relation; every node keeps three neighbours
    assert _euler_genus(a) == 1
    assert _euler_genus(plan.start) == 2 == plan.genus == plan.start.counts.genus
    plan.start.validate()
    # through genus 0: the torus's handle cut (T4), both of the eight's joined (T3)
    kinds = plan.transformation.kinds
    assert (kinds == 4).sum() == 1 and (kinds == 3).sum() == 2
    # the copy renders the eight both ways within the tolerance and never crosses itself
    _assert_within_tolerance(plan)
    assert plan.intersections["copy"] == 0 == plan.intersections["target"]
    assert plan.folds == 0  # measured 0.05 / 0.16 %, 0.06 / 0.18 %


def test_an_eight_becomes_a_torus():
    a = from_triangles(*load_triangle_mesh(shared_file("closed/eight.off")))
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    plan = plan_morph(a, vb, tb)
    assert _euler_genus(a) == 2
    assert _euler_genus(plan.start) == 1 == plan.genus == plan.start.counts.genus
    plan.start.validate()
    # through genus 0: both of the eight's handles cut (T4), the torus's joined (T3); measured 0.06 / 0.16 %,
    # 0.07 / 0.17 %, no folded node, no crossing
    kinds = plan.transformation.kinds
    assert (kinds == 4).sum() == 2 and (kinds == 3).sum() == 1
    _assert_within_tolerance(plan)
    assert plan.intersections["copy"] == 0 == plan.intersections["target"]
    assert plan.folds == 0
    # the legs (the genus changes between them) morph without turning inside out, and B -> A is T's inverse
    for s0, s1 in plan.legs:
        res = morph(s0, s1, steps=20, record_every=10)
        assert res.converged
    back = plan.reverse()
    assert back.genus == 2 and back.start.n_nodes == a.n_nodes
