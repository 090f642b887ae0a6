"""The optimised solver step agrees with the pre-optimisation step to round-off.

The reference (``solver_reference.ReferenceSolver``) is the hot path as it was
before issue 3's performance work. The new step rewrites the geometry (no
circumcentre, Pythagoras for ``r^2 - d^2 - h^2``, ``d*^2`` from the Gram
products, the tangential force completed in pass 2), so results may differ
at round-off level only: every step taken from the same state must agree to
1e-12 mean edge lengths (1e-12 circumradii at nodes whose neighbours are
nearly collinear), and so must the internal force and the normals.
"""

from __future__ import annotations

import numpy as np
import pytest

from simplex_addon.core import local_geometry
from simplex_addon.core.solver import RestShape, Solver, SolverParams, capture_rest_shape
from tests.core.solver_reference import ReferenceSolver
from tests.meshes import sphere

TOL = 1e-12  # in mean edge lengths


def sphere_mesh(subdivisions=3):
    return sphere(subdivisions)


def mean_edge(m, p):
    return float(np.linalg.norm(p[m.neighbors[:, 0]] - p, axis=1).mean())


def mixed_kinds(s, n):
    s.set_phi_target("rest", np.arange(0, n, 5))
    s.set_phi_target("user", np.arange(2, n, 9), values=0.3)
    s.set_phi_target("flat", np.arange(4, n, 13))
    s.set_eps_target("current", np.arange(1, n, 7))
    s.set_eps_target("rest", np.arange(3, n, 11))
    s.nail([3, 50])
    s.external_only[[11, 12]] = True
    s.drag([20], [[0.0, 0.0, 2.0]], steps=10)


CASES = {
    "curvature": (dict(), None),
    "angle": (dict(continuity="angle"), None),
    "rigidity 3": (dict(rigidity=3), None),
    "shape memory": (dict(phi_target="rest", eps_target="rest"), None),
    "current eps, flat": (dict(phi_target="flat", eps_target="current"), None),
    "mixed kinds, small chunks": (dict(rigidity=2), "mixed"),
    "mixed kinds, angle": (dict(continuity="angle", alpha_tangent=0.5, gamma=0.1), "mixed"),
    "extra force": (dict(), "extra"),
    "degenerate nodes": (dict(), "degenerate"),
    "no clamp": (dict(max_step=None, alpha_normal=0.5), None),
}


@pytest.mark.parametrize("case", list(CASES))
def test_step_matches_the_reference_step(case):
    kw, extra = CASES[case]
    m = sphere_mesh(3)
    rng = np.random.default_rng(0)
    start = m.points * [1.0, 0.8, 0.6] + rng.normal(size=m.points.shape) * 0.2 * mean_edge(m, m.points)
    if extra == "degenerate":
        nb = m.neighbors
        start[nb[0]] = start[nb[0, 0]]  # coincident neighbours
        start[nb[5, 1]] = 0.5 * (start[nb[5, 0]] + start[nb[5, 2]])  # collinear
    # a folded remembered shape: eps* outside the triangle (kappa > 1, per-node alpha_t)
    rest = capture_rest_shape(
        m.points * [1, 0.7, 0.5] + rng.normal(size=m.points.shape) * 0.3 * mean_edge(m, m.points), m.neighbors
    )
    # given by its parameters only: the paper's (eps*, phi*) kernel, which the reference holds
    # (a rest shape with its points takes shape memory's star force: tests/core/test_shape_memory.py)
    rest = RestShape(eps=rest.eps, phi=rest.phi)
    chunk = 97 if extra == "mixed" else 16384
    solvers = [cls(m, SolverParams(**kw), rest=rest, chunk=chunk) for cls in (ReferenceSolver, Solver)]
    for s in solvers:
        s.set_points(start)
        if extra == "mixed":
            mixed_kinds(s, m.n_nodes)
        if extra == "extra":
            s.extra_forces.append(lambda p, pp, n: 0.01 * n + 0.001 * (pp - p))
    ref, new = solvers
    edge = mean_edge(m, start)
    for k in range(12):
        # the same state in both (private buffers: there is no public way to set a velocity)
        new._X[...] = ref._X
        new._Xp[...] = ref._Xp
        tol = node_tolerance(m, ref.points, edge)
        if kw.get("continuity") == "angle":
            # the angle means go through tan(phi*/2), which amplifies round-off by up to
            # 1 / cos^2(phi*/2) ~ 1600 near the clamp pi - PHI_MARGIN; seen: 2.4x the plain tolerance
            tol = tol * 10.0
        if k % 4 == 0:
            assert_close(new.internal_force(), ref.internal_force(), tol)
            np.testing.assert_allclose(new.normals(), ref.normals(), rtol=0, atol=1e-12)
        a, b = ref.step(), new.step()
        if extra == "degenerate" and k == 0:
            assert a.n_degenerate > 0  # the case does exercise degenerate nodes
        assert_close(new.points, ref.points, tol)
        assert (a.n_clamped, a.n_degenerate) == (b.n_clamped, b.n_degenerate)
        np.testing.assert_allclose([b.residual, b.max_move, b.energy], [a.residual, a.max_move, a.energy], rtol=1e-9)


def node_tolerance(m, points, edge):
    """(n,) TOL mean edge lengths, or TOL circumradii where the neighbours are near collinear.

    The old and the new formulas round differently in terms of size r^2 (the
    circumradius squared), so a node whose neighbours are nearly collinear (r of
    tens of edges, e.g. under a folded remembered shape) differs by TOL * r.
    """
    with np.errstate(all="ignore"):
        r = local_geometry(points, m.neighbors).radii
    return TOL * np.maximum(edge, np.nan_to_num(r, nan=edge, posinf=edge))


def assert_close(x, y, tol):
    err = np.abs(x - y).max(axis=1)
    bad = ~(err <= tol)
    assert not bad.any(), (
        f"{int(bad.sum())} nodes differ beyond round-off; worst {float((err / tol).max()):.3g} x tolerance"
    )


@pytest.mark.parametrize("kw", [dict(), dict(continuity="angle"), dict(phi_target="rest", eps_target="rest")])
def test_well_conditioned_steps_agree_to_1e_12_edges(kw):
    # no near-collinear neighbours: a plain 1e-12 mean edge lengths, every node, 20 steps
    m = sphere_mesh(3)
    rng = np.random.default_rng(1)
    edge = mean_edge(m, m.points)
    r = capture_rest_shape(m.points * [1, 0.8, 0.6], m.neighbors)
    rest = RestShape(eps=r.eps, phi=r.phi)  # the paper's kernel (see above)
    start = m.points * [1.0, 0.7, 0.5] + rng.normal(size=m.points.shape) * 0.05 * edge
    ref, new = (cls(m, SolverParams(**kw), rest=rest) for cls in (ReferenceSolver, Solver))
    for s in (ref, new):
        s.set_points(start)
    for _ in range(20):
        ref.step()
        new.step()
        np.testing.assert_allclose(new.points, ref.points, rtol=0, atol=TOL * edge)


def test_reference_is_the_old_code():
    # guard against the reference silently using the new step
    assert ReferenceSolver._geometry is not Solver._geometry
    assert ReferenceSolver._advance is not Solver._advance
    assert ReferenceSolver._one_step is not Solver._one_step


@pytest.mark.parametrize("case", list(CASES))
def test_two_threads_give_the_one_thread_numbers_exactly(case):
    """Big meshes step their chunks on two threads: the very same bits as one thread."""
    from simplex_addon.core import parallel

    kw, extra = CASES[case]
    m = sphere_mesh(3)
    rng = np.random.default_rng(0)
    start = m.points * [1.0, 0.8, 0.6] + rng.normal(size=m.points.shape) * 0.2 * mean_edge(m, m.points)
    if extra == "degenerate":
        start[m.neighbors[0]] = start[m.neighbors[0, 0]]
    rest = capture_rest_shape(m.points * [1, 0.7, 0.5], m.neighbors)
    runs = []
    for threaded in (False, True):
        s = Solver(m, SolverParams(**kw), rest=rest, chunk=97, threads=2 if threaded else 1)  # 14 chunks
        assert s._threaded == (threaded and parallel.available())
        s.set_points(start)
        if extra == "mixed":
            mixed_kinds(s, m.n_nodes)
        if extra == "extra":
            s.extra_forces.append(lambda p, pp, n: 0.01 * n + 0.001 * (pp - p))
        infos = [s.step() for _ in range(8)]
        runs.append((s.points.copy(), infos))
    (p1, i1), (p2, i2) = runs
    np.testing.assert_array_equal(p1, p2)
    assert i1 == i2


def test_split_waits_for_the_worker_when_the_caller_fails():
    import threading
    import time

    from simplex_addon.core import parallel

    if not parallel.available():
        pytest.skip("one core: split runs everything on the caller")
    started, done = threading.Event(), threading.Event()
    taken = []

    def work(item, wi):
        taken.append(item)
        if wi == 0:
            started.wait(10.0)  # fail while the worker is inside an item
            raise RuntimeError("caller's item failed")
        started.set()
        time.sleep(0.05)
        done.set()
        return item

    with pytest.raises(RuntimeError, match="caller's item"):
        parallel.split(work, range(8))
    assert done.is_set()  # the worker's item had finished before split returned
    assert len(taken) < 8  # and it took no new item once the caller's had failed
    out = parallel.split(lambda i, w: (i, w), range(5))
    assert [i for i, _ in out] == list(range(5)) and {w for _, w in out} <= {0, 1}


def test_split_gives_a_held_back_thread_fewer_items():
    # each thread takes the next item not yet taken: while the caller is held on its first
    # item, the worker takes all the others (a fixed half each would leave them waiting)
    import threading

    from simplex_addon.core import parallel

    if not parallel.available():
        pytest.skip("one core: split runs everything on the caller")
    n = 6
    rest_done = threading.Event()

    def work(item, wi):
        if wi == 0:
            assert rest_done.wait(10.0)
        elif item == n - 1:
            rest_done.set()
        return item, wi

    out = parallel.split(work, range(n))
    assert [i for i, _ in out] == list(range(n))
    assert [w for _, w in out].count(0) == 1  # the caller's one item; the worker took the rest


def test_threads_default_by_size_and_refuse_nonsense():
    from simplex_addon.core import ParameterError, parallel, solver

    small = Solver(sphere_mesh(2))
    assert not small._threaded and small.chunk == solver.SERIAL_CHUNK
    big = Solver(sphere_mesh(6))  # 81,920 nodes
    assert big._threaded == parallel.available()
    with pytest.raises(ParameterError, match="threads must be"):
        Solver(sphere_mesh(1), threads=3)
