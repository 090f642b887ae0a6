"""The step kernel as it was before issue 15's speed work (``simplex_addon/core/solver/kernel.py`` at d405b39).

Kept verbatim (``block_geometry``, ``block_advance``) as the reference of
``test_kernel_equivalence.py``: the faster kernel must give the same positions
to round-off. :class:`KernelReferenceSolver` is the current :class:`Solver`
with these two passes bound in its place.
"""

from __future__ import annotations

import numpy as np

from simplex_addon.core.solver import Solver
from simplex_addon.core.solver.params import _NO_NODES, D_MARGIN, DEGENERATE, PHI_MARGIN


class Workspace:
    """Scratch arrays for one chunk of ``c`` nodes (one per thread working on chunks)."""

    def __init__(self, c: int):
        self.G = np.empty((3, 3 * c))
        self.b = np.empty(c, dtype=bool)
        self.v = {k: np.empty((3, c)) for k in ("w", "t")}
        self.s = {k: np.empty(c) for k in "aa bb ab ww qa qb qw e2 e3 x s1 s2 s3".split()}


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
    v, s = work.v, work.s
    G = work.G[:3, : 3 * c]
    w, t = v["w"][:, :c], v["t"][:, :c]
    aa, bb, ab, ww, qa, qb, qw = (s[k][:c] for k in ("aa", "bb", "ab", "ww", "qa", "qb", "qw"))
    e2, e3, x, s1, s2, s3 = (s[k][:c] for k in ("e2", "e3", "x", "s1", "s2", "s3"))
    g = slv._chunk_gather[ci]
    for k in range(3):  # the three neighbours of every node (1-D takes: faster than axis=1)
        np.take(X[k], g, out=G[k])
    P1, P2, P3 = G[:, :c], G[:, c : 2 * c], G[:, 2 * c :]
    # a, b, q overwrite P2, P3, P1 (a small workspace stays in cache)
    a, b, q = P2, P3, P1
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
    ein("ij,ij->j", a, a, out=aa)
    ein("ij,ij->j", b, b, out=bb)
    ein("ij,ij->j", a, b, out=ab)
    ein("ij,ij->j", w, w, out=ww)
    ein("ij,ij->j", q, a, out=qa)
    ein("ij,ij->j", q, b, out=qb)
    ein("ij,ij->j", q, w, out=qw)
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
    h = mul(qw, inv_wn, out=slv._h[lo:hi])  # signed height (P - P1).n
    mul(w, inv_wn, out=slv._N[:, lo:hi])
    cl = slv._cl_cur[ci]
    if slv._has_cont or len(cl):
        # x = (r^2 - d^2 - h^2) / 2 = (r^2 - |P - C|^2) / 2 = (P - P1).(C - P1) - |P - P1|^2 / 2,
        # with (P - P1).(C - P1) = (F - P1).(C - P1) = (e2 |a|^2 + e3 |b|^2) / 2 and the foot's
        # barycentric e2 = (|b|^2 q.a - a.b q.b) / |w|^2, e3 = (|a|^2 q.b - a.b q.a) / |w|^2:
        # 2 x = (|a|^2 |b|^2 (q.a + q.b) - a.b (|a|^2 q.b + |b|^2 q.a)) / |w|^2 - |q|^2
        add(qa, qb, out=x)
        mul(x, s1, out=x)
        mul(aa, qb, out=s1)
        mul(bb, qa, out=e2)
        add(s1, e2, out=s1)
        mul(s1, ab, out=s1)
        sub(x, s1, out=x)
        mul(x, inv_ww, out=x)
        ein("ij,ij->j", q, q, out=s1)
        sub(x, s1, out=x)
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
        add(a, b, out=t)
        mul(t, at / 3.0, out=t)  # T* - P1 = (a + b) / 3
        mul(q, at, out=Ft)
        sub(t, Ft, out=Ft)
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
    high = np.flatnonzero(np.greater(cs, r, out=work.b[:c]))
    if len(high):
        L[high] = np.copysign(np.sqrt(l2c[high]) * p.height_limit, L[high])
    # F_int = alpha_t (T* - F) + alpha_n (L - h) n = _Ft + (alpha_t h + alpha_n (L - h)) n
    if slv._at is None:
        mul(L, p.alpha_normal, out=L)  # alpha_n L + (alpha_t - alpha_n) h
        mul(h, p.alpha_tangent - p.alpha_normal, out=den)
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
        over = np.flatnonzero(~(m2 <= lim2))  # NaN counts as over
        n_clamped = len(over)
        if n_clamped:
            with np.errstate(divide="ignore", invalid="ignore"):
                fac = np.sqrt(lim2[over] / m2[over])
            fac[~np.isfinite(fac)] = 0.0
            D[:, over] *= fac
            m2[over] *= fac * fac
    add(X, D, out=Xp)  # P(t+1) overwrites P(t-1)
    return e_sum, float(m2.sum()), float(m2.max()), n_clamped


class KernelReferenceSolver(Solver):
    """:class:`Solver` stepping with the kernel above (tests only)."""

    def _alloc(self):
        super()._alloc()
        c = max(1, min(self.n, self.chunk))
        self._work = [Workspace(c) for _ in range(2 if self._threaded else 1)]

    _geometry = block_geometry
    _advance = block_advance
