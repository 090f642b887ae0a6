"""The solver's hot path as it was before the performance work of issue 3 (commit fca554e).

Kept verbatim (``_geometry``, ``_advance`` and the first half of ``_one_step``)
as the reference of ``test_solver_equivalence.py``: the optimised step must
agree with it to round-off. Only the step is replaced; set-up, targets, nails,
drags and the buffer roll are the current :class:`Solver`'s.
"""

from __future__ import annotations

import numpy as np

from simplex_addon.core.errors import ParameterError
from simplex_addon.core.solver import D_MARGIN, DEGENERATE, PHI_MARGIN, Solver, StepInfo


class ReferenceSolver(Solver):
    """:class:`Solver` with the pre-optimisation step (slow; tests only)."""

    def _alloc(self):
        super()._alloc()
        n, c = self.n, max(1, min(self.n, self.chunk))
        e = np.empty
        self._wG = e((3, 3 * c))
        self._wv = {k: e((3, c)) for k in ("a", "b", "q", "w", "t")}
        self._ws = {k: e(c) for k in "aa bb ab ww qa qb qw e2 e3 c2 c3 u2 u3 d2 y x s1 s2 s3 s4".split()}
        self._r, self._hlim = e(n), e(n)
        self._threaded = False  # one workspace: never on two threads

    # _phi_means is the current Solver's: constrained nodes stay out of the continuity means
    # (issue 8), a change of the targets, not of the step this reference holds

    def _geometry(self, ci: int, wi: int = 0):
        """Pass 1 on chunk ``ci``: inline local geometry, tangential force, curvature.

        Fills ``_Ft`` (alpha_t-weighted tangential force), ``_N`` (unit
        normals), ``_h``, ``_r``, ``_r2``, ``_ds2`` (d*^2, clamped),
        ``_hlim``, ``_l2`` and ``_H`` (mean curvature
        or angle, for the continuity means) for the chunk's nodes.
        Returns the number of degenerate nodes.
        """
        lo, hi = self._chunks[ci]
        c = hi - lo
        p = self.params
        X = self._X
        mul, add, sub, ein = np.multiply, np.add, np.subtract, np.einsum
        v, s = self._wv, self._ws
        G = self._wG[:, : 3 * c]
        a, b, q, w, t = (v[k][:, :c] for k in ("a", "b", "q", "w", "t"))
        aa, bb, ab, ww, qa, qb, qw = (s[k][:c] for k in ("aa", "bb", "ab", "ww", "qa", "qb", "qw"))
        e2, e3, c2, c3, u2, u3, d2 = (s[k][:c] for k in ("e2", "e3", "c2", "c3", "u2", "u3", "d2"))
        y, x, s1, s2, s3, s4 = (s[k][:c] for k in ("y", "x", "s1", "s2", "s3", "s4"))
        np.take(X, self._chunk_gather[ci], axis=1, out=G)  # the three neighbours of every node
        P1, P2, P3 = G[:, :c], G[:, c : 2 * c], G[:, 2 * c :]
        sub(P2, P1, out=a)
        sub(P3, P1, out=b)
        sub(X[:, lo:hi], P1, out=q)
        # w = a x b (unnormalised normal, SIMPLEX_MATH.md 2)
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
        deg = np.flatnonzero(np.less_equal(ww, s2))
        if len(deg):
            ww[deg] = 1.0  # finite placeholder; these nodes are overwritten below
        inv_ww = np.divide(1.0, ww, out=s4)
        l2 = self._l2[lo:hi]
        # local edge length^2: mean of |a|^2, |b|^2, |a - b|^2
        add(aa, bb, out=s2)
        sub(s2, ab, out=l2)
        mul(l2, 2.0 / 3.0, out=l2)
        # circumradius^2 = |a|^2 |b|^2 |a - b|^2 / (4 |w|^2)
        r2 = self._r2[lo:hi]
        sub(s2, ab, out=s2)
        sub(s2, ab, out=s2)  # |a - b|^2
        mul(s1, s2, out=r2)
        mul(r2, inv_ww, out=r2)
        mul(r2, 0.25, out=r2)
        # barycentric coordinates of the foot (e2, e3) and of the circumcentre (c2, c3)
        mul(bb, qa, out=e2)
        mul(ab, qb, out=s2)
        sub(e2, s2, out=e2)
        mul(e2, inv_ww, out=e2)
        mul(aa, qb, out=e3)
        mul(ab, qa, out=s2)
        sub(e3, s2, out=e3)
        mul(e3, inv_ww, out=e3)
        sub(aa, ab, out=c2)
        mul(c2, bb, out=c2)
        mul(c2, inv_ww, out=c2)
        mul(c2, 0.5, out=c2)
        sub(bb, ab, out=c3)
        mul(c3, aa, out=c3)
        mul(c3, inv_ww, out=c3)
        mul(c3, 0.5, out=c3)
        inv_wn = np.sqrt(inv_ww, out=s3)
        h = mul(qw, inv_wn, out=self._h[lo:hi])  # signed height (P - P1).n
        r = np.sqrt(r2, out=self._r[lo:hi])
        mul(w, inv_wn, out=self._N[:, lo:hi])

        def dist2(u2, u3, out):
            # |u2 a + u3 b|^2 from the Gram products
            mul(u2, u2, out=out)
            mul(out, aa, out=out)
            mul(u3, u3, out=s1)
            mul(s1, bb, out=s1)
            add(out, s1, out=out)
            mul(u2, u3, out=s1)
            mul(s1, ab, out=s1)
            add(out, s1, out=out)
            add(out, s1, out=out)
            return out

        if self._has_cont:
            sub(e2, c2, out=u2)
            sub(e3, c3, out=u3)
            dist2(u2, u3, d2)
            # phi = atan2(2 r h, r^2 - d^2 - h^2) (SIMPLEX_MATH.md 2)
            mul(h, h, out=s1)
            sub(r2, d2, out=x)
            sub(x, s1, out=x)
            mul(r, h, out=y)
            mul(y, 2.0, out=y)
            Hc = self._H[lo:hi]
            if p.continuity == "curvature":
                # H = sin(phi) / r = 2 h / sqrt((2 r h)^2 + (r^2 - d^2 - h^2)^2)
                mul(y, y, out=s1)
                mul(x, x, out=s2)
                add(s1, s2, out=s1)
                np.sqrt(s1, out=s1)
                np.divide(h, s1, out=Hc)
                mul(Hc, 2.0, out=Hc)
            else:
                np.arctan2(y, x, out=Hc)
            if len(deg):
                Hc[deg] = 0.0  # keep the neighbours' means clean
        # target foot: eps* -> d* = |sum eps*_j P_j - C|
        sub(self._e2_static[lo:hi], c2, out=u2)
        sub(self._e3_static[lo:hi], c3, out=u3)
        cl = self._cl_cur[ci]
        if len(cl):
            u2[cl] = e2[cl] - c2[cl]
            u3[cl] = e3[cl] - c3[cl]
        ds2 = dist2(u2, u3, self._ds2[lo:hi])
        # d* < r (1 - D_MARGIN): L is single-valued only inside the circumcircle
        mul(r2, (1.0 - D_MARGIN) ** 2, out=s1)
        np.minimum(ds2, s1, out=ds2)
        # F_t = alpha_t ((e2* - e2) a + (e3* - e3) b) = alpha_t (T* - F)
        at = p.alpha_tangent if self._at is None else self._at[lo:hi]
        sub(u2, e2, out=u2)
        add(u2, c2, out=u2)
        mul(u2, at, out=u2)
        sub(u3, e3, out=u3)
        add(u3, c3, out=u3)
        mul(u3, at, out=u3)
        Ft = self._Ft[:, lo:hi]
        mul(a, u2, out=Ft)
        mul(b, u3, out=t)
        add(Ft, t, out=Ft)
        # |L| <= height_limit * local edge length (near-collinear neighbours: r -> inf)
        hl = np.sqrt(l2, out=self._hlim[lo:hi])
        mul(hl, p.height_limit, out=hl)
        if len(deg):
            # no normal, no circumcircle: plain Laplacian pull to the neighbours' centroid
            gi = deg + lo
            cen = (P1[:, deg] + P2[:, deg] + P3[:, deg]) / 3.0
            self._Ft[:, gi] = p.alpha_tangent * (cen - X[:, gi])
            self._N[:, gi] = 0.0
            self._h[gi] = 0.0
            self._r[gi] = 1.0
            self._r2[gi] = 1.0
            self._ds2[gi] = 0.0
            self._hlim[gi] = 0.0
        return len(deg)

    def _advance(self, ci: int, hs, out_force=None, wi: int = 0):
        """Pass 2 on chunk ``ci``: normal force, then the explicit update into ``_Xp``.

        Returns (sum |F_int|^2, sum |dP|^2, max |dP|^2, clamped count).
        """
        lo, hi = self._chunks[ci]
        c = hi - lo
        p = self.params
        mul, add, sub = np.multiply, np.add, np.subtract
        s, v = self._ws, self._wv
        sn, cs, den, L, m2 = (s[k][:c] for k in ("e2", "e3", "c2", "c3", "u2"))
        F, D = v["a"][:, :c], v["b"][:, :c]
        r, r2, ds2, h = self._r[lo:hi], self._r2[lo:hi], self._ds2[lo:hi], self._h[lo:hi]
        # phi* as (sin phi*, cos phi*)
        if self._has_cont:
            if p.continuity == "curvature":
                # sin(phi*) = r H*, cos(phi*) >= 0: the smooth surface through the
                # neighbours. (Keeping the sign of the current cos(phi) lets a folded node,
                # past its local sphere's equator, keep demanding a spike: measured, it
                # inflated a noisy mesh without bound.)
                mul(hs[lo:hi], r, out=sn)
                np.clip(sn, -1.0, 1.0, out=sn)
                mul(sn, sn, out=cs)
                sub(1.0, cs, out=cs)
                np.sqrt(cs, out=cs)
            else:
                lim = np.pi - PHI_MARGIN
                np.clip(hs[lo:hi], -lim, lim, out=den)
                np.sin(den, out=sn)
                np.cos(den, out=cs)
            sl = self._cl_static[ci]
            if len(sl):
                sn[sl] = self._sin_static[lo:hi][sl]
                cs[sl] = self._cos_static[lo:hi][sl]
        else:
            np.copyto(sn, self._sin_static[lo:hi])
            np.copyto(cs, self._cos_static[lo:hi])
        # L(r, d*, phi*) = (r^2 - d*^2) sin / (r cos + sqrt(r^2 - d*^2 sin^2))
        mul(cs, r, out=cs)
        mul(sn, sn, out=den)
        mul(den, ds2, out=den)
        sub(r2, den, out=den)
        np.maximum(den, 0.0, out=den)
        np.sqrt(den, out=den)
        add(den, cs, out=den)
        sub(r2, ds2, out=L)
        mul(L, sn, out=L)
        np.divide(L, den, out=L)
        hl = self._hlim[lo:hi]
        np.minimum(L, hl, out=L)
        np.negative(hl, out=cs)
        np.maximum(L, cs, out=L)
        # F_int = F_t + alpha_n (L - h) n
        sub(L, h, out=L)
        mul(L, p.alpha_normal, out=L)
        mul(self._N[:, lo:hi], L, out=F)
        add(F, self._Ft[:, lo:hi], out=F)
        if self._eo_idx is not None:
            eo = self._eo_local[ci]
            if len(eo):
                F[:, eo] = 0.0
        if not np.isfinite(F).all():
            # last-resort guard: a node whose geometry under- or overflowed (e.g. a mesh
            # collapsed to a point at float resolution) gets no internal force this step
            F[~np.isfinite(F)] = 0.0
        if out_force is not None:
            out_force[:, lo:hi] = F
            return 0.0, 0.0, 0.0, 0
        e_sum = float(np.einsum("ij,ij->", F, F))
        X, Xp = self._X[:, lo:hi], self._Xp[:, lo:hi]
        # P(t+1) - P(t) = (1 - gamma)(P(t) - P(t-1)) + F_int + F_ext (SIMPLEX_MATH.md 3)
        sub(X, Xp, out=D)
        mul(D, 1.0 - p.gamma, out=D)
        add(D, F, out=D)
        if self._E is not None:
            add(D, self._E[:, lo:hi], out=D)
        np.einsum("ij,ij->j", D, D, out=m2)
        n_clamped = 0
        if p.max_step is not None:
            # at most max_step local edge lengths per step, and never more than
            # max_step * REF_FACTOR reference edges: an unstable mode can then grow at most
            # linearly, never exponentially to overflow
            lim2 = np.minimum(self._l2[lo:hi], self._ref_l2, out=den)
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

    def _one_step(self) -> StepInfo:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            n_deg, hs = self._forces_setup()
            X, Xp = self._X, self._Xp
            self._E = None
            if self.extra_forces:
                # read-only (n, 3) views of the (3, n) buffers
                nrm, pv, ppv = self._N.T, X.T, Xp.T
                for arr in (nrm, pv, ppv):
                    arr.flags.writeable = False
                E = np.zeros((3, self.n))
                for f in self.extra_forces:
                    ext = np.asarray(f(pv, ppv, nrm), dtype=np.float64)
                    if ext.shape != (self.n, 3):
                        raise ParameterError(
                            f"extra force {getattr(f, '__name__', f)!r} returned shape {ext.shape}; "
                            f"expected ({self.n}, 3)"
                        )
                    E += ext.T
                self._E = E
            e_sum = m_sum = m_max = 0.0
            n_clamped = 0
            for ci in range(len(self._chunks)):
                es, ms, mm, nc = self._advance(ci, hs)
                e_sum += es
                m_sum += ms
                m_max = max(m_max, mm)
                n_clamped += nc
        return self._finish_step(X, Xp, n_deg, e_sum, m_sum, m_max, n_clamped)
