"""The blocked kernel of one explicit step: the two passes over a block of nodes.

:func:`block_geometry` (pass 1: inline local geometry, tangential force,
curvature) and :func:`block_advance` (pass 2: normal force, constraints,
the update) work on one chunk of a :class:`~.solver.Solver` ``slv`` at a
time, in its ``(3, n)`` structure-of-arrays buffers and a per-thread
:class:`Workspace`. They are bound to the solver as ``Solver._geometry`` and
``Solver._advance``.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .params import _NO_NODES, D_MARGIN, DEGENERATE, PHI_MARGIN

__all__ = [
    "Workspace",
    "block_geometry",
    "block_advance",
    "THREAD_MIN_NODES",
    "SERIAL_CHUNK",
    "THREAD_CHUNK",
    "MEANS_BY_CHUNK",
]

#: Meshes with at least this many nodes step their chunks on two threads.
THREAD_MIN_NODES = 50_000
#: Nodes per chunk on one thread, and on two (see :class:`Solver`'s ``chunk``).
SERIAL_CHUNK = 8192
THREAD_CHUNK = 32768


class _MeansByChunk:
    """The ``hs`` pass 2 is given when it forms the continuity means itself (see :func:`block_advance`)."""

    def __repr__(self):
        return "MEANS_BY_CHUNK"


#: Passed as ``hs`` to :func:`block_advance`: continuity at every node, and each chunk forms
#: its nodes' means of ``_H`` itself, by its rows of the averaging matrix
#: (``Solver._A_chunks``), on its thread; the same sums in the same order as the whole
#: product that ran between the passes on one thread.
MEANS_BY_CHUNK = _MeansByChunk()


class Workspace:
    """Scratch arrays for one chunk of ``c`` nodes (one per thread working on chunks).

    ``G`` holds, per coordinate, four blocks of ``c``: the gathered ``P1 | P2 | P3``
    (overwritten by ``q | a | b``) and ``w``, so that one ``einsum`` over its
    ``(3, 4, c)`` view gives four Gram products at once.
    """

    def __init__(self, c: int):
        self.c = c
        self.G = np.empty((3, 4 * c))
        self.b = np.empty(c, dtype=bool)
        self.t = np.empty((3, c))
        self.U = np.empty((2, c))
        self.S = np.empty(8 * c)  # |q|^2 |a|^2 |b|^2 |w|^2 | q.a q.b q.w | a.b
        self.s = {k: np.empty(c) for k in "e2 e3 x s1 s2 s3 s4".split()}
        self._views = {}

    def views(self, c: int):
        """(G as (3, 4, c), S4 as (4, c), S3 as (3, c), a.b) for a chunk of ``c <= self.c`` nodes."""
        v = self._views.get(c)
        if v is None:
            G4 = self.G[:, : 4 * c].reshape(3, 4, c)
            S = self.S[: 8 * c]
            v = (G4, S[: 4 * c].reshape(4, c), S[4 * c : 7 * c].reshape(3, c), S[7 * c :])
            assert np.shares_memory(G4, self.G)  # a view, never a copy
            self._views[c] = v
        return v


def _check_gather(slv):
    """Once per gather index: every neighbour index is a node (the takes run with mode="wrap")."""
    g = slv._chunk_gather
    if slv.__dict__.get("_gather_checked") is not g:
        nb = slv.neighbors
        if len(nb) and (int(nb.min()) < 0 or int(nb.max()) >= slv.n):
            bad = (nb < 0) | (nb >= slv.n)
            i = int(np.flatnonzero(bad.any(axis=1))[0])
            raise ParameterError(
                f"neighbour index out of range: {int(bad.sum())} entries outside [0, {slv.n}) "
                f"(first: node {i} has neighbours {nb[i].tolist()})"
            )
        slv._gather_checked = g


def block_geometry(slv, ci: int, wi: int = 0):
    """Pass 1 on chunk ``ci``: inline local geometry, tangential force, curvature.

    Fills ``_Ft`` (alpha_t-weighted tangential force), ``_N`` (unit
    normals), ``_h``, ``_r2``, ``_ds2`` (d*^2, clamped), ``_l2`` and
    ``_H`` (mean curvature or angle, for the continuity means) for the
    chunk's nodes. Returns the number of degenerate nodes.

    Every quantity comes from the Gram products of ``a = P2 - P1``,
    ``b = P3 - P1``, ``q = P - P1`` and ``w = a x b``. The circumcentre
    ``C`` is never formed: it projects onto the midpoints of the chords,
    ``(C - P1).a = |a|^2 / 2`` and ``(C - P1).b = |b|^2 / 2``, so every
    product with ``C - P1`` of a vector ``u a + v b`` of the plane is
    ``(u |a|^2 + v |b|^2) / 2``. That gives ``r^2 - d^2 - h^2 =
    r^2 - |P - C|^2`` (Pythagoras) and ``d*^2`` as a quadratic form in
    the Gram products.
    """
    lo, hi = slv._chunks[ci]
    c = hi - lo
    p = slv.params
    X = slv._X
    mul, add, sub, ein = np.multiply, np.add, np.subtract, np.einsum
    work = slv._work[wi]
    s = work.s
    G4, S4, S3, ab = work.views(c)
    t = work.t[:, :c]
    qq, aa, bb, ww = S4
    qa, qb, qw = S3
    e2, e3, x, s1, s2, s3 = (s[k][:c] for k in ("e2", "e3", "x", "s1", "s2", "s3"))
    cl = slv._cl_cur[ci]
    _check_gather(slv)
    g = slv._chunk_gather[ci]
    G = work.G
    for k in range(3):  # the three neighbours of every node (1-D takes: faster than axis=1;
        # "wrap" skips the bounds test, _check_gather has made it: twice as fast as "raise")
        np.take(X[k], g, out=G[k, : 3 * c], mode="wrap")
    # q, a, b overwrite P1, P2, P3 (a small workspace stays in cache); w is the fourth block
    q, a, b, w = G4[:, 0], G4[:, 1], G4[:, 2], G4[:, 3]
    P1, P2, P3 = q, a, b
    sub(P2, P1, out=a)
    sub(P3, P1, out=b)
    sub(X[:, lo:hi], P1, out=q)
    # w = a x b (unnormalised normal, docs/MATH.md 2)
    mul(a[1], b[2], out=w[0])
    mul(a[2], b[1], out=t[0])
    sub(w[0], t[0], out=w[0])
    mul(a[2], b[0], out=w[1])
    mul(a[0], b[2], out=t[1])
    sub(w[1], t[1], out=w[1])
    mul(a[0], b[1], out=w[2])
    mul(a[1], b[0], out=t[2])
    sub(w[2], t[2], out=w[2])
    # the Gram products in three calls: |q|^2 (only for x below), |a|^2, |b|^2, |w|^2; q.a, q.b, q.w; a.b
    if slv._has_cont or len(cl):
        ein("ikj,ikj->kj", G4, G4, out=S4)
    else:
        ein("ikj,ikj->kj", G4[:, 1:], G4[:, 1:], out=S4[1:])
    ein("ij,ikj->kj", q, G4[:, 1:], out=S3)
    ein("ij,ij->j", a, b, out=ab)
    # degenerate neighbour triangles: collinear or coincident neighbours
    mul(aa, bb, out=s1)
    mul(s1, DEGENERATE, out=s2)
    bw = np.less_equal(ww, s2, out=work.b[:c])
    deg = np.flatnonzero(bw) if bw.any() else _NO_NODES
    if len(deg):
        ww[deg] = 1.0  # finite placeholder; these nodes are overwritten below
    inv_ww = np.divide(1.0, ww, out=s3)
    l2 = slv._l2[lo:hi]
    # local edge length^2: mean of |a|^2, |b|^2, |a - b|^2
    add(aa, bb, out=s2)
    sub(s2, ab, out=l2)
    mul(l2, 2.0 / 3.0, out=l2)
    # circumradius^2 = |a|^2 |b|^2 |a - b|^2 / (4 |w|^2)
    r2 = slv._r2[lo:hi]
    sub(s2, ab, out=s2)
    sub(s2, ab, out=s2)  # |a - b|^2
    mul(s1, s2, out=r2)
    mul(r2, inv_ww, out=r2)
    mul(r2, 0.25, out=r2)
    inv_wn = np.sqrt(inv_ww, out=s2)
    # signed height (P - P1).n; pass 2 reads it only for alpha_t != alpha_n (else it stays here)
    h_keep = slv._at is not None or p.alpha_tangent != p.alpha_normal
    h = mul(qw, inv_wn, out=slv._h[lo:hi] if h_keep else s["s4"][:c])
    mul(w, inv_wn, out=slv._N[:, lo:hi])
    if slv._has_cont or len(cl):
        # x = (r^2 - d^2 - h^2) / 2 = (r^2 - |P - C|^2) / 2 = (P - P1).(C - P1) - |P - P1|^2 / 2,
        # with (P - P1).(C - P1) = (F - P1).(C - P1) = (e2 |a|^2 + e3 |b|^2) / 2 and the foot's
        # barycentric e2 = (|b|^2 q.a - a.b q.b) / |w|^2, e3 = (|a|^2 q.b - a.b q.a) / |w|^2:
        # 2 x = (|b|^2 (|a|^2 - a.b) q.a + |a|^2 (|b|^2 - a.b) q.b) / |w|^2 - |q|^2
        U = work.U[:, :c]
        sub(S4[1:3], ab, out=U)  # |a|^2 - a.b, |b|^2 - a.b: one call on the two rows
        mul(U, S4[2:0:-1], out=U)  # times |b|^2, |a|^2
        mul(U, S3[:2], out=U)
        add(U[0], U[1], out=x)
        mul(x, inv_ww, out=x)
        sub(x, qq, out=x)
        mul(x, 0.5, out=x)
    if slv._has_cont:
        Hc = slv._H[lo:hi]
        if p.continuity == "curvature":
            # H = sin(phi) / r = 2 h / sqrt((2 r h)^2 + (2 x)^2) = h / sqrt(r^2 h^2 + x^2)
            mul(h, h, out=s1)
            mul(s1, r2, out=s1)
            mul(x, x, out=e2)
            add(s1, e2, out=s1)
            np.sqrt(s1, out=s1)
            np.divide(h, s1, out=Hc)
        else:
            # phi = atan2(2 r h, r^2 - d^2 - h^2) (docs/MATH.md 2), both halved
            np.sqrt(r2, out=s1)
            mul(s1, h, out=s1)
            np.arctan2(s1, x, out=Hc)
        if len(deg):
            Hc[deg] = 0.0  # keep the neighbours' means clean
    # target foot T* = P1 + e2* a + e3* b: d*^2 = |T* - C|^2
    #   = r^2 + (e2*^2 - e2*) |a|^2 + (e3*^2 - e3*) |b|^2 + 2 e2* e3* a.b
    # (even eps*: d*^2 = r^2 - l^2 / 3)
    ds2 = slv._ds2[lo:hi]
    if slv._eps_uniform_even:
        mul(l2, 1.0 / 3.0, out=s1)
        sub(r2, s1, out=ds2)
    else:
        ka, kb, kab = slv._dk[0][lo:hi], slv._dk[1][lo:hi], slv._dk[2][lo:hi]
        mul(ka, aa, out=ds2)
        add(ds2, r2, out=ds2)
        mul(kb, bb, out=s1)
        add(ds2, s1, out=ds2)
        mul(kab, ab, out=s1)
        add(ds2, s1, out=ds2)
    if len(cl):
        # eps* = eps ("current"): d* = d = |F - C|, d^2 = r^2 - h^2 - 2 x
        ds2[cl] = r2[cl] - h[cl] * h[cl] - 2.0 * x[cl]
    # d* < r (1 - D_MARGIN): L is single-valued only inside the circumcircle
    mul(r2, (1.0 - D_MARGIN) ** 2, out=s1)
    np.minimum(ds2, s1, out=ds2)
    # _Ft = alpha_t (T* - P). The tangential force alpha_t (T* - F) = _Ft + alpha_t h n
    # (F = P - h n) is completed in pass 2, where it joins the normal term.
    Ft = slv._Ft[:, lo:hi]
    if slv._eps_uniform_even:
        at = p.alpha_tangent  # (per-node weights only come with remembered eps*)
        # T* - P = (a + b) / 3 - q: one weighted sum over the q, a, b blocks
        ein("ikj,k->ij", G4[:, :3], np.array([-at, at / 3.0, at / 3.0]), out=Ft)
    else:
        at = p.alpha_tangent if slv._at is None else slv._at[lo:hi]
        mul(a, slv._e2_static[lo:hi], out=t)
        mul(b, slv._e3_static[lo:hi], out=Ft)
        add(Ft, t, out=Ft)
        sub(Ft, q, out=Ft)
        mul(Ft, at, out=Ft)
    if len(cl):
        # no tangential motion: T* = F, alpha_t (T* - P) = -alpha_t h n
        atc = at if np.ndim(at) == 0 else at[cl]
        Ft[:, cl] = -(atc * h[cl]) * slv._N[:, lo:hi][:, cl]
    if len(deg):
        # no normal, no circumcircle: plain Laplacian pull to the neighbours' centroid
        # (N = 0 makes the normal and the h n terms vanish in pass 2)
        gi = deg + lo
        nbd = slv.neighbors[gi]  # (P1, P2, P3 were overwritten by a, b, q)
        cen = (X[:, nbd[:, 0]] + X[:, nbd[:, 1]] + X[:, nbd[:, 2]]) / 3.0
        slv._Ft[:, gi] = p.alpha_tangent * (cen - X[:, gi])
        slv._N[:, gi] = 0.0
        slv._h[gi] = 0.0
        slv._r2[gi] = 1.0
        slv._ds2[gi] = 0.0
    return len(deg)


def block_advance(slv, ci: int, hs, out_force=None, wi: int = 0):
    """Pass 2 on chunk ``ci``: normal force, then the explicit update into ``_Xp``.

    ``hs`` holds the continuity means (``Solver._phi_means``), or is
    :data:`MEANS_BY_CHUNK` (the chunk forms its own). The update also leaves
    the chunk's sums of ``P(t)`` and of the move in ``_row_sums[ci]``.

    Returns (sum |F_int|^2, sum |dP|^2, max |dP|^2, clamped count).
    """
    lo, hi = slv._chunks[ci]
    c = hi - lo
    p = slv.params
    mul, add, sub = np.multiply, np.add, np.subtract
    work = slv._work[wi]
    s = work.s
    sn, cs, den, L, m2, r = (s[k][:c] for k in ("e2", "e3", "x", "s1", "s2", "s3"))
    F, D = work.G[:3, :c], work.G[:3, c : 2 * c]
    r2, ds2, h = slv._r2[lo:hi], slv._ds2[lo:hi], slv._h[lo:hi]
    np.sqrt(r2, out=r)
    # phi* as (sin phi*, cos phi*)
    if slv._has_cont:
        if hs is MEANS_BY_CHUNK:
            # this chunk's rows of the averaging matrix times _H (pass 1 has filled it
            # everywhere); scipy's product lets go of the GIL, so the chunks' products overlap
            hsc = slv._A_chunks[ci] @ slv._H
        else:
            hsc = hs[lo:hi]
        if p.continuity == "curvature":
            # sin(phi*) = r H*, cos(phi*) >= 0: the smooth surface through the
            # neighbours. (Keeping the sign of the current cos(phi) lets a folded node,
            # past its local sphere's equator, keep demanding a spike: measured, it
            # inflated a noisy mesh without bound.)
            mul(hsc, r, out=sn)
            np.minimum(sn, 1.0, out=sn)
            np.maximum(sn, -1.0, out=sn)  # (np.clip: 4x slower)
            mul(sn, sn, out=cs)
            sub(1.0, cs, out=cs)
            np.sqrt(cs, out=cs)
        else:
            lim = np.pi - PHI_MARGIN
            np.minimum(hsc, lim, out=den)
            np.maximum(den, -lim, out=den)
            # sin and cos from t = tan(phi*/2): numpy's tan is vectorised, its sin and cos
            # are ~8x slower; 2t / (1 + t^2) and (1 - t^2) / (1 + t^2) are within 3e-16
            mul(den, 0.5, out=den)
            np.tan(den, out=den)
            mul(den, den, out=L)
            add(L, 1.0, out=m2)
            np.divide(1.0, m2, out=m2)
            mul(den, m2, out=sn)
            mul(sn, 2.0, out=sn)
            sub(1.0, L, out=cs)
            mul(cs, m2, out=cs)
        sl = slv._cl_static[ci]
        if len(sl):
            sn[sl] = slv._sin_static[lo:hi][sl]
            cs[sl] = slv._cos_static[lo:hi][sl]
    elif slv._has_curv:
        np.copyto(sn, slv._sin_static[lo:hi])
        np.copyto(cs, slv._cos_static[lo:hi])
    else:
        sn = slv._sin_static[lo:hi]  # read only
    if slv._has_curv:
        cc = slv._cl_curv[ci]
        if len(cc):
            # held mean curvature: sin(phi*) = r H*, cos(phi*) >= 0 (set_curvature_target)
            sv = np.minimum(np.maximum(r[cc] * slv._H_target[lo:hi][cc], -1.0), 1.0)
            sn[cc] = sv
            cs[cc] = np.sqrt(1.0 - sv * sv)
    if slv._has_cont or slv._has_curv:
        mul(cs, r, out=cs)
    else:
        mul(slv._cos_static[lo:hi], r, out=cs)
    # L(r, d*, phi*) = (r^2 - d*^2) sin / (r cos + sqrt(r^2 - d*^2 sin^2)); cs = r cos here.
    # The root's argument is >= r^2 - d*^2 > 0 (d* clamped below r, |sin| <= 1): no clamp.
    mul(sn, sn, out=den)
    mul(den, ds2, out=den)
    sub(r2, den, out=den)
    np.sqrt(den, out=den)
    add(den, cs, out=den)
    sub(r2, ds2, out=L)
    mul(L, sn, out=L)
    np.divide(L, den, out=L)
    # |L| <= height_limit * local edge length (near-collinear neighbours: r -> inf);
    # few nodes exceed it, so the test is on squares and the root taken for those only
    l2c = slv._l2[lo:hi]
    mul(L, L, out=cs)
    mul(l2c, p.height_limit**2, out=r)
    high = np.greater(cs, r, out=work.b[:c])
    if high.any():
        high = np.flatnonzero(high)
        L[high] = np.copysign(np.sqrt(l2c[high]) * p.height_limit, L[high])
    # F_int = alpha_t (T* - F) + alpha_n (L - h) n = _Ft + (alpha_t h + alpha_n (L - h)) n
    if slv._at is None:
        mul(L, p.alpha_normal, out=L)  # alpha_n L + (alpha_t - alpha_n) h
        if p.alpha_tangent != p.alpha_normal:  # (equal by default: no h term)
            mul(h, p.alpha_tangent - p.alpha_normal, out=den)
            add(L, den, out=L)
    else:
        sub(L, h, out=L)
        mul(L, p.alpha_normal, out=L)
        mul(h, slv._at[lo:hi], out=den)
        add(L, den, out=L)
    mul(slv._N[:, lo:hi], L, out=F)
    add(F, slv._Ft[:, lo:hi], out=F)
    if slv._eo_idx is not None:
        eo = slv._eo_local[ci]
        if len(eo):
            F[:, eo] = 0.0
    e_sum = float(np.einsum("ij,ij->", F, F))
    if not np.isfinite(e_sum):
        # last-resort guard: a node whose geometry under- or overflowed (e.g. a mesh
        # collapsed to a point at float resolution) gets no internal force this step
        F[~np.isfinite(F)] = 0.0
        e_sum = float(np.einsum("ij,ij->", F, F))
    if out_force is not None:
        out_force[:, lo:hi] = F
        return 0.0, 0.0, 0.0, 0
    X, Xp = slv._X[:, lo:hi], slv._Xp[:, lo:hi]
    # P(t+1) - P(t) = (1 - gamma)(P(t) - P(t-1)) + F_int + F_ext (docs/MATH.md 3)
    sub(X, Xp, out=D)
    mul(D, 1.0 - p.gamma, out=D)
    add(D, F, out=D)
    if slv._E is not None:
        add(D, slv._E[:, lo:hi], out=D)
    np.einsum("ij,ij->j", D, D, out=m2)
    n_clamped = 0
    if p.max_step is not None:
        # at most max_step local edge lengths per step, and never more than
        # max_step * REF_FACTOR reference edges: an unstable mode can then grow at most
        # linearly, never exponentially to overflow
        lim2 = np.minimum(slv._l2[lo:hi], slv._ref_l2, out=den)
        mul(lim2, p.max_step**2, out=lim2)
        ok = np.less_equal(m2, lim2, out=work.b[:c])  # NaN counts as over
        if not ok.all():
            over = np.flatnonzero(~ok)
            n_clamped = len(over)
            with np.errstate(divide="ignore", invalid="ignore"):
                fac = np.sqrt(lim2[over] / m2[over])
            fac[~np.isfinite(fac)] = 0.0
            D[:, over] *= fac
            m2[over] *= fac * fac
    add(X, D, out=Xp)  # P(t+1) overwrites P(t-1)
    # the chunk's sums of P(t) and of the move, while both are in cache: the centroids of the
    # momentum hold (Solver._finish_step) without two more passes over the whole state
    if block_advance.sums_rows:
        sums = slv._row_sums[ci]
        np.add.reduce(X, axis=1, out=sums[0])
        np.add.reduce(D, axis=1, out=sums[1])
    return e_sum, float(m2.sum()), float(m2.max()), n_clamped


#: What :func:`block_advance` does beyond the bare pass (the Solver asks, so that a kernel
#: bound in its place, e.g. the tests' reference, is driven the way it was).
block_advance.means_by_chunk = True
#: Off: the centroid hold takes its centroids from the whole arrays, as before the fused sums. The
#: chunk sums add in another order (positions within 1e-12), and those roundings were enough to
#: change what core.plan_morph decides (sphere -> torus.off joined its handle at T[26], not T[28];
#: an icosphere -> trimesh torus bake folded 3 nodes): the solver's bits are kept as they were.
block_advance.sums_rows = False
