"""Issue 12: metamorphosis between two positive genera (core.plan_morph through genus 0: A's handles cut, B's joined).

The two pair tests plan one real pair of ../shared/data each (torus.off: 2,400 nodes, eight.off: 1,536) with
plan_morph's first start only: about a minute each on an idle core (plan_morph itself tries two more starts while
the copy is not clean). Both are strict xfails: they say what is not reached, and XPASS once it is.
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import from_triangles
from simplex_addon.core.io import load_triangle_mesh
from simplex_addon.core.metamorphosis import (
    _even_on_sphere,
    _node_areas,
    _plan_morph,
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
    # had 1 % of the mean area; the evened one gives every node at least a good share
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
    assert np.percentile(q / q.mean(), 5) > 0.5
    assert fold_count(cut, x) == 0
    np.testing.assert_allclose(np.linalg.norm(x, axis=1), 1.0)


@pytest.mark.xfail(
    strict=True,
    reason="torus.off -> eight through genus 0 reaches 0.37 / 1.43 % and 0.49 / 2.00 % (p95 at the bound) but its "
    "copy keeps 52 crossing triangle pairs and 31 folded nodes (measured 00:08, 24 Dec)",
)
def test_a_torus_becomes_an_eight_through_genus_0():
    a = from_triangles(*load_triangle_mesh(shared_file("closed/torus.off")))
    vb, tb = load_triangle_mesh(shared_file("closed/eight.off"))
    # plan_morph's first start for these genera (test_every_handle_is_cut_first_between_two_positive_genera);
    # planned alone, as plan_morph would try the other two starts too while the copy is not clean (minutes)
    plan = _plan_morph(a, vb, tb, **_variants_for(1, 2)[0])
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


@pytest.mark.xfail(
    strict=True,
    reason="eight.off -> torus.off: the twice-cut eight's probe never leaves its folds (about 300 folded nodes "
    "at 200-800 steps) and its membranes are found off the torus's hole; no start gives a clean copy yet",
)
def test_an_eight_becomes_a_torus():
    a = from_triangles(*load_triangle_mesh(shared_file("closed/eight.off")))
    vb, tb = load_triangle_mesh(shared_file("closed/torus.off"))
    plan = _plan_morph(a, vb, tb, **_variants_for(2, 1)[0])
    assert _euler_genus(a) == 2
    assert _euler_genus(plan.start) == 1 == plan.genus
    plan.start.validate()
    _assert_within_tolerance(plan)
    assert plan.intersections["copy"] == 0
