"""The step kernel after issue 15's speed work gives the positions of the kernel before it.

The reference (``kernel_reference.KernelReferenceSolver``) is ``kernel.py`` as it
was at d405b39, bound to the current :class:`Solver` (which then forms the continuity
means and the centroids on the whole arrays, as it did: the reference's pass 2 does
neither). The new kernel gathers with
``take(mode="wrap")`` after one range check, forms the Gram products in three
``einsum`` calls, the tangential force as one weighted sum, and ``x``, ``l^2`` and
``r^2`` from ``|a|^2 - a.b`` and ``|b|^2 - a.b``: the same formulas rearranged, so
the positions may differ by round-off only. They must agree to 1e-12 of the
mesh's size after every one of many steps, on real meshes from ../shared/data.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

from simplex_addon.core import ParameterError
from simplex_addon.core.solver import RestShape, Solver, SolverParams, capture_rest_shape
from tests.core.kernel_reference import KernelReferenceSolver
from tests.core.test_solver_equivalence import mean_edge, mixed_kinds
from tests.meshes import converted, sphere

REL = 1e-12  # of the bounding-box diagonal


def diag(p):
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))


CASES = {
    "curvature": dict(),
    "angle": dict(continuity="angle"),
    "rigidity 3, alpha_t != alpha_n": dict(rigidity=3, alpha_tangent=0.45, alpha_normal=0.2),
    "paper's shape memory": dict(phi_target="rest", eps_target="rest"),
    "flat, current eps": dict(phi_target="flat", eps_target="current"),
    "no clamp": dict(max_step=None, alpha_normal=0.5),
}


def _pair(m, kw, rest=None, chunk=None, threads=1, extra=None, edge=1.0):
    out = []
    for cls in (KernelReferenceSolver, Solver):
        s = cls(m, SolverParams(**kw), rest=rest, chunk=chunk, threads=threads)
        if extra == "mixed":
            mixed_kinds(s, m.n_nodes)
        if extra == "force":
            s.extra_forces.append(lambda p, pp, n: 0.01 * edge * n + 0.001 * (pp - p))
        out.append(s)
    return out


def _noisy(m, scale, seed=0):
    rng = np.random.default_rng(seed)
    return m.points + rng.normal(size=m.points.shape) * scale * mean_edge(m, m.points)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("case", list(CASES))
def test_armadillo_takes_the_reference_kernels_steps(case, threads):
    m = converted("closed/armadillo_1k.off")
    kw = CASES[case]
    rest = None
    if kw.get("phi_target") == "rest":
        r = capture_rest_shape(_noisy(m, 0.05, seed=2) * [1.0, 0.8, 0.6], m.neighbors)
        rest = RestShape(eps=r.eps, phi=r.phi)  # by its parameters: the paper's (eps*, phi*) kernel
    ref, new = _pair(m, kw, rest=rest, chunk=97, threads=threads)  # 18 chunks, the last one short
    start = _noisy(m, 0.2)
    for s in (ref, new):
        s.set_points(start)
    tol = REL * diag(start)
    np.testing.assert_allclose(new.internal_force(), ref.internal_force(), rtol=0, atol=tol)
    np.testing.assert_allclose(new.normals(), ref.normals(), rtol=0, atol=1e-12)
    for k in range(40):
        a, b = ref.step(), new.step()
        np.testing.assert_allclose(new.points, ref.points, rtol=0, atol=tol, err_msg=f"step {k + 1}")
        assert (a.n_clamped, a.n_degenerate) == (b.n_clamped, b.n_degenerate)
        np.testing.assert_allclose([b.residual, b.max_move, b.energy], [a.residual, a.max_move, a.energy], rtol=1e-9)
    assert not np.array_equal(start, new.points)  # the steps did move it


@pytest.mark.parametrize("extra", ["mixed", "force"])
def test_mixed_targets_and_outside_forces_take_the_reference_steps(extra):
    m = converted("closed/armadillo_1k.off")
    rest = capture_rest_shape(_noisy(m, 0.05, seed=3) * [1.0, 0.8, 0.6], m.neighbors)
    rest = RestShape(eps=rest.eps, phi=rest.phi) if extra == "mixed" else None
    ref, new = _pair(m, dict(rigidity=2), rest=rest, chunk=97, extra=extra, edge=mean_edge(m, m.points))
    start = _noisy(m, 0.2, seed=4)
    for s in (ref, new):
        s.set_points(start)
    tol = REL * diag(start)
    for k in range(25):
        ref.step()
        new.step()
        np.testing.assert_allclose(new.points, ref.points, rtol=0, atol=tol, err_msg=f"step {k + 1}")


def test_degenerate_nodes_take_the_reference_steps():
    m = converted("closed/armadillo_1k.off")
    start = _noisy(m, 0.1, seed=5)
    nb = m.neighbors
    start[nb[0]] = start[nb[0, 0]]  # coincident neighbours
    start[nb[5, 1]] = 0.5 * (start[nb[5, 0]] + start[nb[5, 2]])  # collinear
    ref, new = _pair(m, dict(), chunk=97)
    for s in (ref, new):
        s.set_points(start)
    tol = REL * diag(start)
    first = None
    for _ in range(10):
        a, b = ref.step(), new.step()
        first = a if first is None else first
        np.testing.assert_allclose(new.points, ref.points, rtol=0, atol=tol)
        assert a.n_degenerate == b.n_degenerate
    assert first.n_degenerate > 0  # the case does exercise degenerate nodes


def test_kitten_in_default_chunks_takes_the_reference_steps():
    # 20,000 nodes: default 8192-node chunks, the last one short
    m = converted("closed/kitten.nf20k.off")
    ref, new = _pair(m, dict(), threads=1)
    assert len(new._chunks) > 1 and new._chunks[-1][1] - new._chunks[-1][0] < new.chunk
    start = _noisy(m, 0.1, seed=6)
    for s in (ref, new):
        s.set_points(start)
    tol = REL * diag(start)
    for k in range(20):
        ref.step()
        new.step()
        np.testing.assert_allclose(new.points, ref.points, rtol=0, atol=tol, err_msg=f"step {k + 1}")


def test_neighbour_index_out_of_range_is_refused_before_the_gather():
    m = sphere(1)
    nb = m.neighbors.copy()
    nb[3, 1] = len(nb)  # one past the last node: the wrapping gather would read node 0
    bare = types.SimpleNamespace(points=m.points, neighbors=nb)  # no SimplexMesh validation
    s = Solver(bare, SolverParams(phi_target="flat"))
    with pytest.raises(ParameterError, match=r"neighbour index out of range: 1 entries outside \[0, 80\).*node 3"):
        s.step()


@pytest.mark.parametrize("threads", [1, 2])
def test_means_by_chunk_and_row_sums_match_the_serial_passes(threads, monkeypatch):
    # pass 2 forms the continuity means from each chunk's rows of A (the same sums, in the same
    # order, as the whole product between the passes) and sums P(t) and the move for the
    # centroid hold: switched off, the Solver does both the old way, on the whole arrays
    from simplex_addon.core.solver import kernel

    m = converted("closed/armadillo_1k.off")
    start = _noisy(m, 0.2, seed=8)
    runs = []
    for fused in (True, False):
        monkeypatch.setattr(kernel.block_advance, "means_by_chunk", fused)
        monkeypatch.setattr(kernel.block_advance, "sums_rows", fused)
        s = Solver(m, SolverParams(rigidity=2), chunk=97, threads=threads)
        s.set_points(start)
        force = s.internal_force()
        assert (s._phi_means() is kernel.MEANS_BY_CHUNK) == fused
        pts = []
        for _ in range(30):
            s.step()
            pts.append(s.points)
        runs.append((force, pts))
    (f1, p1), (f2, p2) = runs
    np.testing.assert_array_equal(f1, f2)  # the means: the same bits
    tol = REL * diag(start)
    for k, (a, b) in enumerate(zip(p1, p2)):  # the centroids: summed in another order
        np.testing.assert_allclose(a, b, rtol=0, atol=tol, err_msg=f"step {k + 1}")
