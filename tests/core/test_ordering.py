"""Nested dissection for shape memory's factors (core.ordering): a permutation, cuts that
separate, far less fill than no ordering, and factors that solve what they factorised."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from simplex_addon.core.ordering import ND_MIN_NODES, bisect, dof_order, nested_dissection, node_graph
from simplex_addon.core.shape_memory import ShapeMemory, _factorise, _OrderedFactor, star_hessian
from tests.meshes import converted, sphere


def _symmetric_lu(a):
    return splu(sp.csc_matrix(a), permc_spec="NATURAL", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))


@pytest.fixture(scope="module")
def face():
    return converted("open/face.obj")


def test_the_order_is_a_permutation_of_the_nodes(face):
    m = face
    g = node_graph(star_hessian(m.neighbors, m.points), len(m.points))
    order = nested_dissection(m.points, g)
    assert np.array_equal(np.sort(order), np.arange(len(m.points)))


@pytest.mark.parametrize("rel", ["open/face.obj", "closed/armadillo_1k.off"])
def test_a_cut_separates_two_balanced_halves(rel):
    """No edge of the (two-ring) graph joins the halves, so eliminating one never fills the
    other; the cut is a thin curve across the surface, not a slab."""
    m = converted(rel)
    n = len(m.points)
    g = node_graph(ShapeMemory(m.neighbors, m.points).averaging_operator(), n)
    a, b, cut = bisect(m.points, g)
    assert np.array_equal(a.astype(int) + b.astype(int) + cut.astype(int), np.ones(n, dtype=int))
    assert g[a][:, b].nnz == 0
    assert min(a.sum(), b.sum()) > 0.35 * n
    assert cut.sum() < 6 * np.sqrt(n), (int(cut.sum()), n)


@pytest.mark.parametrize("rel", ["closed/armadillo_1k.off", "open/face.obj"])
def test_nested_dissection_fills_far_less_than_no_ordering(rel):
    m = converted(rel)
    n = len(m.points)
    h = star_hessian(m.neighbors, m.points) + 1e-8 * sp.identity(3 * n)
    natural = _symmetric_lu(h)
    o = dof_order(nested_dissection(m.points, node_graph(h, n)), 3 * n, n)
    nd = _symmetric_lu(sp.csc_matrix(h)[o][:, o])
    fill_nd = nd.L.nnz + nd.U.nnz
    fill_natural = natural.L.nnz + natural.U.nnz
    assert fill_nd < 0.3 * fill_natural, (fill_nd, fill_natural)


@pytest.mark.parametrize("kind", ["hessian", "laplacian"])
def test_an_ordered_factor_solves_its_system(kind):
    m = sphere(4)  # 5,120 nodes: past ND_MIN_NODES, so the nested dissection path
    n = len(m.points)
    assert n >= ND_MIN_NODES
    rng = np.random.default_rng(3)
    p = m.points * (1.0 + 0.05 * rng.standard_normal((n, 1)))  # irregular, not a round sphere
    if kind == "hessian":
        a = star_hessian(m.neighbors, p) + 1e-6 * sp.identity(3 * n)
    else:
        a = sp.identity(n) * (1.0 + 1e-6) - ShapeMemory(m.neighbors, p).averaging_operator()
    f = _factorise(a, p)
    assert isinstance(f, _OrderedFactor)
    b = rng.standard_normal((a.shape[0], 3))
    x = f.solve(b)
    assert np.linalg.norm(a @ x - b) < 1e-8 * np.linalg.norm(b)
    x1 = f.solve(b[:, 0])
    # one right-hand side or three: the same solve up to roundings of the solution's size (SuperLU takes
    # another BLAS path for several; on an AMD EPYC the two differ by 2e-15 of max |x|)
    assert np.allclose(x1, x[:, 0], rtol=0, atol=1e-12 * np.abs(x).max())
    ref = _factorise(a)  # SuperLU's own ordering: the same solution
    assert np.allclose(ref.solve(b), x, rtol=1e-7, atol=1e-9 * np.abs(x).max())
