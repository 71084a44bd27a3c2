r"""Compiled fast path of the upper-layer solver (optional: needs ``numba``).

The same two-stage algorithm as :func:`bimanual.attention.interior_point._two_stage` —
barrier to a coarse gap along the central path, then active-set Newton on the KKT equations
(either guess for the constraint), then, if needed, the central path to the full tolerance
and Newton again — written per task as scalar loops and compiled with numba; a batch runs in
parallel over tasks (``prange``). Tasks it cannot certify are returned with ``ok = False`` and
solved again by the NumPy implementation (which adds the polish step and phase I).

The NumPy implementation stays the reference: ``tests/test_compiled.py`` checks that both give
the same optima. Install with ``pip install bimanual[fast]``.
"""

from __future__ import annotations

import math

import numpy as np

try:  # optional dependency
    from numba import get_num_threads, njit, prange

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised when numba is absent
    HAVE_NUMBA = False

__all__ = ["HAVE_NUMBA", "warm_up", "solve_compiled", "initial_points_compiled",
           "coordination_grid_compiled", "solve_full_compiled", "solve_tracking_compiled",
           "solve_single_compiled"]

#: a reduction of the barrier parameter never goes below this fraction of the stage's gap
#: target (see :func:`.interior_point.next_mu`)
GAP_TARGET = 0.5

#: batches smaller than this run on one thread (a parallel launch costs ~ms under load)
PARALLEL_MIN_BATCH = 64

if HAVE_NUMBA:
    _jit = njit(cache=True, nogil=True, error_model="numpy")
    # the small routines called inside the iteration loops are inlined into their callers
    # (numba IR inlining). Scratch arrays are passed to them directly, taken out of the
    # workspace tuple once per call of the enclosing routine: each tuple item read is an
    # atomic reference-count increment and decrement, which inside the candidate and
    # line-search loops had taken a fifth of a solve
    _jit_inline = njit(cache=True, nogil=True, error_model="numpy", inline="always")

    # Every per-task routine below works in a preallocated workspace (:func:`_workspace`):
    # no array is allocated inside the iteration loops. Small heap allocations dominated the
    # cost of an iteration (m ~ 10) and serialised the threads of a parallel batch on the
    # allocator; the arithmetic is unchanged.

    # workspace slots
    _G, _XK, _X1, _E, _KM, _GE, _HE, _GF, _HF, _GR, _HS0, _DSC, _HS, _GS, _LOW, _Y, _ST, \
        _WN, _G2, _H2, _JAC, _RHS, _LG, _GH, _HH, _WFIX, _MOVE, _WA, _WNT, _FREE, _BF = \
        range(31)

    @_jit
    def _workspace(m):
        n1 = m + 1
        return (np.empty((m, m)), np.empty((m, m + 1)), np.empty((m, 1)), np.empty(m),
                np.empty((m, m)), np.empty(m), np.empty((m, m)), np.empty(m), np.empty(m),
                np.empty(m), np.empty((m, m)), np.empty(m), np.empty((m, m)), np.empty(m),
                np.empty((m, m)), np.empty(m), np.empty(m), np.empty(m), np.empty(m),
                np.empty(m), np.empty((n1, n1)), np.empty((n1, 1)), np.empty(m), np.empty(m),
                np.empty((m, m)), np.empty(m), np.empty(m), np.empty(m), np.empty(m),
                np.empty(m, dtype=np.bool_), np.empty(1))

    @_jit
    def _lu_inplace(a, x, k):
        """Solve ``a x = b`` in place by Gaussian elimination with partial pivoting: ``a``
        (m, m) is overwritten, the first ``k`` columns of ``x`` hold ``b`` and receive the
        solution. Returns ok."""
        m = a.shape[0]
        for c in range(m):
            piv = c
            best = abs(a[c, c])
            for i in range(c + 1, m):
                v = abs(a[i, c])
                if v > best:
                    best = v
                    piv = i
            if best == 0.0 or not np.isfinite(best):
                return False
            if piv != c:
                for j in range(m):
                    t = a[c, j]
                    a[c, j] = a[piv, j]
                    a[piv, j] = t
                for j in range(k):
                    t = x[c, j]
                    x[c, j] = x[piv, j]
                    x[piv, j] = t
            inv = 1.0 / a[c, c]
            for i in range(c + 1, m):
                f = a[i, c] * inv
                if f != 0.0:
                    for j in range(c + 1, m):
                        a[i, j] -= f * a[c, j]
                    for j in range(k):
                        x[i, j] -= f * x[c, j]
        for c in range(m - 1, -1, -1):  # row-wise back substitution (contiguous in x)
            for i in range(c + 1, m):
                aci = a[c, i]
                if aci != 0.0:
                    for j in range(k):
                        x[c, j] -= aci * x[i, j]
            d = a[c, c]
            for j in range(k):
                x[c, j] /= d
        return True

    @_jit
    def _cholesky_solve(a, b, low, x):
        """Solve ``a x = b`` for symmetric ``a`` into ``x`` (``low`` is scratch); False
        unless ``a`` is positive definite with every pivot above ``1e-12`` times the largest
        diagonal entry."""
        m = a.shape[0]
        dmax = 0.0
        for i in range(m):
            dmax = max(dmax, a[i, i])
            x[i] = b[i]
        for j in range(m):
            s = a[j, j]
            for k in range(j):
                s -= low[j, k] * low[j, k]
            if not (s > 1e-12 * dmax):
                return False
            ljj = math.sqrt(s)
            low[j, j] = ljj
            for i in range(j + 1, m):
                t = a[i, j]
                for k in range(j):
                    t -= low[i, k] * low[j, k]
                low[i, j] = t / ljj
        for i in range(m):
            t = x[i]
            for k in range(i):
                t -= low[i, k] * x[k]
            x[i] = t / low[i, i]
        for i in range(m - 1, -1, -1):
            t = x[i]
            for k in range(i + 1, m):
                t -= low[k, i] * x[k]
            x[i] = t / low[i, i]
        return True

    @_jit_inline
    def _system(p, w, r, g):
        """``g = rI + P W`` (the matrix of eq. 9 in attention space)."""
        m = p.shape[0]
        for i in range(m):
            for j in range(m):
                g[i, j] = p[i, j] * w[j]
            g[i, i] += r

    @_jit_inline
    def _ldl_factor(p, w, r, a):
        """``H = P + r W^{-1} = L D L^T`` into the lower triangle of ``a`` (unit ``L`` below
        the diagonal, ``D`` on it). For ``w > 0`` ``H`` is positive definite (``P`` is a
        Gram matrix), so no pivoting is needed. Returns False (the caller then uses the
        pivoted LU of ``rI + PW``) unless every ``w_i`` is finite and above 1e-300 with
        ``r / w_i`` finite, and every pivot is positive."""
        m = w.shape[0]
        for i in range(m):
            d = r / w[i] if w[i] > 1e-300 else np.inf
            if not (w[i] < np.inf and d < np.inf):
                return False
            for j in range(i):
                a[i, j] = p[i, j]
            a[i, i] = p[i, i] + d
        for j in range(m):
            dj = a[j, j]
            for k in range(j):
                dj -= a[j, k] * a[j, k] * a[k, k]
            if not dj > 0.0:
                return False
            a[j, j] = dj
            inv = 1.0 / dj
            for i in range(j + 1, m):
                t = a[i, j]
                for k in range(j):
                    t -= a[i, k] * a[j, k] * a[k, k]
                a[i, j] = t * inv
        return True

    @_jit_inline
    def _ldl_apply(a, x, k):
        """Solve ``L D L^T y = b`` in place for the first ``k`` columns of ``x`` (``a`` from
        :func:`_ldl_factor`)."""
        m = a.shape[0]
        for i in range(m):
            for c in range(i):
                lic = a[i, c]
                for j in range(k):
                    x[i, j] -= lic * x[c, j]
        for i in range(m):
            inv = 1.0 / a[i, i]
            for j in range(k):
                x[i, j] *= inv
        for i in range(m - 1, -1, -1):
            for c in range(i + 1, m):
                lci = a[c, i]
                for j in range(k):
                    x[i, j] -= lci * x[c, j]

    @_jit_inline
    def _error(p, z, w, r, ie, g, x):
        """``E(w) = r [(rI + PW)^{-1} z]_ie`` (eq. 11); NaN when the system is singular.

        For ``w > 0``, ``rI + PW = (P + r W^{-1}) W`` with ``P + r W^{-1}`` symmetric positive
        definite: ``E = r y_ie / w_ie`` with ``(P + r W^{-1}) y = z`` (LDL^T, half the work
        of the pivoted LU). Otherwise (a bound ``w_i = 0``, or ``w`` not finite or below
        1e-300) the LU of ``rI + PW``. ``g`` (m, m) and ``x`` (m, 1) are scratch; a refused
        factorisation leaves ``x`` untouched."""
        for i in range(z.shape[0]):
            x[i, 0] = z[i]
        if _ldl_factor(p, w, r, g):
            _ldl_apply(g, x, 1)
            return r * x[ie, 0] / w[ie]
        _system(p, w, r, g)
        if not _lu_inplace(g, x, 1):
            return np.nan
        return r * x[ie, 0]

    @_jit
    def _error_terms(p, z, w, r, ie, g, x, e, kmat, grad, hess):
        """E, dE/dw (into ``grad``), d2E/dw2 (into ``hess``), ok (see :mod:`._kernel`).

        ``(rI + PW)^{-1} [z, P]`` by LDL^T of ``P + r W^{-1}`` as :func:`_error` (LU at a
        bound); ``g`` (m, m), ``x`` (m, m+1), ``e`` (m,) and ``kmat`` (m, m) are scratch."""
        m = z.shape[0]
        for i in range(m):
            x[i, 0] = z[i]
            for j in range(m):
                x[i, j + 1] = p[i, j]
        if _ldl_factor(p, w, r, g):
            _ldl_apply(g, x, m + 1)
            ok = True
            for i in range(m):
                iw = 1.0 / w[i]
                e[i] = r * x[i, 0] * iw
                for j in range(m):
                    x[i, j + 1] *= iw
        else:  # x still holds [z, P]
            _system(p, w, r, g)
            ok = _lu_inplace(g, x, m + 1)
            for i in range(m):
                e[i] = r * x[i, 0]
        for i in range(m):
            for j in range(m):
                kmat[i, j] = 0.5 * (x[i, j + 1] + x[j, i + 1])
        for i in range(m):
            grad[i] = -e[i] * kmat[i, ie]
        for i in range(m):
            for j in range(m):
                hess[i, j] = kmat[i, j] * (kmat[i, ie] * e[j] + e[i] * kmat[j, ie])
        return e[ie], ok

    @_jit_inline
    def _objective(w, coord, has, g, h):
        """f of :class:`.interior_point.Objective` for one task; ∇f into ``g`` and
        diag ∇²f into ``h``. ``coord = [gamma_left, gamma_right, alpha, beta, margin]``."""
        m = w.shape[0]
        f = 0.0
        for i in range(m):
            f += w[i] * w[i]
            g[i] = 2.0 * w[i]
            h[i] = 2.0
        if has:
            gl, gr, al, be, mc = coord[0], coord[1], coord[2], coord[3], coord[4]
            qv = w[m - 1]
            mu = qv / (gr + qv)
            dmu = gr / (gr + qv) ** 2
            d2mu = -2.0 * gr / (gr + qv) ** 3
            zl = al + be * mu
            raw = gl * (abs(zl) / mc - 1.0)
            if raw > 0:
                sg = 1.0 if zl > 0 else (-1.0 if zl < 0 else 0.0)
                dq = gl * sg * be / mc
                qhat = raw
            else:
                dq = 0.0
                qhat = 0.0
            d1 = dq * dmu
            d2 = dq * d2mu
            f += qhat * qhat
            g[m - 1] += 2.0 * qhat * d1
            h[m - 1] += 2.0 * d1 * d1 + 2.0 * qhat * d2
        return f

    @_jit_inline
    def _f(w, coord, has, g, h):
        """The objective value only (``g``, ``h`` scratch)."""
        return _objective(w, coord, has, g, h)

    @_jit
    def _log_terms(w, u, err, eps):
        """``Σ log w_i + Σ log(u_i - w_i) + log(ε - E) + log(ε + E)``, NaN outside the
        interior. Factors are multiplied and one log taken per ~1e100 of range (a log per
        term cost more than the rest of the line search)."""
        s = 0.0
        prod = 1.0
        for i in range(w.shape[0] + 1):
            if i < w.shape[0]:
                a = w[i]
                b = u[i] - w[i] if np.isfinite(u[i]) else 1.0
            else:
                a = eps - err
                b = eps + err
            if not (a > 0.0 and b > 0.0):
                return np.nan
            for v in (a, b):
                if 1e-100 < v < 1e100:
                    prod *= v
                    if not 1e-100 < prod < 1e100:
                        s += math.log(prod)
                        prod = 1.0
                else:
                    s += math.log(v)
        return s + math.log(prod)

    @_jit
    def _barrier_value(f, logs, mu):
        v = f - mu * logs
        return v if np.isfinite(v) else np.inf

    @_jit
    def _barrier(p, z, r, eps, u, ie, coord, has, w, mu, tol, max_iter, mu_factor,
                 centred_factor, ws):
        """One task along the central path, ``w`` updated in place; returns (mu, iterations)."""
        m = w.shape[0]
        nb = m + 2
        for i in range(m):
            if np.isfinite(u[i]):
                nb += 1
        gf, hf, ge, he = ws[_GF], ws[_HF], ws[_GE], ws[_HE]
        grad, hess, dsc, hs, gs = ws[_GR], ws[_HS0], ws[_DSC], ws[_HS], ws[_GS]
        y, step, wn = ws[_Y], ws[_ST], ws[_WN]
        g0, xk, e0, km, g2, h2, x1, low = (ws[_G], ws[_XK], ws[_E], ws[_KM], ws[_G2], ws[_H2],
                                           ws[_X1], ws[_LOW])
        stalls = 0
        it = 0
        have_logs = False
        logs = 0.0
        logs_n = 0.0
        for _ in range(max_iter):
            f = _objective(w, coord, has, gf, hf)
            err, ok = _error_terms(p, z, w, r, ie, g0, xk, e0, km, ge, he)
            if not ok or not np.isfinite(err):
                break
            dlo = eps - err
            dhi = eps + err
            c1 = mu * (1.0 / dlo - 1.0 / dhi)
            c2 = mu * (1.0 / dlo**2 + 1.0 / dhi**2)
            for i in range(m):
                gap = u[i] - w[i] if np.isfinite(u[i]) else np.inf
                grad[i] = gf[i] - mu * (1.0 / w[i] - 1.0 / gap) + mu * ge[i] * (
                    1.0 / dlo - 1.0 / dhi)
                for j in range(m):
                    hess[i, j] = c1 * he[i, j] + c2 * ge[i] * ge[j]
                hess[i, i] += hf[i] + mu * (1.0 / w[i] ** 2 + 1.0 / gap**2)
            sick = False
            for i in range(m):
                dsc[i] = 1.0 / math.sqrt(max(abs(hess[i, i]), 1e-300))
                if not np.isfinite(grad[i]):
                    sick = True
            for i in range(m):
                for j in range(m):
                    hs[i, j] = hess[i, j] * dsc[i] * dsc[j]
                    if not np.isfinite(hs[i, j]):
                        sick = True
            if sick:
                break
            for i in range(m):
                gs[i] = grad[i] * dsc[i]
            pd = _cholesky_solve(hs, gs, low, y)
            if pd:  # positive definite: the plain Newton step
                for i in range(m):
                    step[i] = -y[i] * dsc[i]
            else:  # indefinite: absolute eigenvalues (as the NumPy implementation)
                lam_e, vec = np.linalg.eigh(hs)
                lmax = 0.0
                for i in range(m):
                    lmax = max(lmax, abs(lam_e[i]))
                proj = vec.T @ gs
                for i in range(m):
                    proj[i] /= max(abs(lam_e[i]), 1e-12 * lmax)
                sv = vec @ proj
                for i in range(m):
                    step[i] = -sv[i] * dsc[i]
            dec = 0.0
            for i in range(m):
                dec -= grad[i] * step[i]
            it += 1
            centred = dec <= centred_factor * mu
            if centred and nb * mu <= tol * max(f, 1e-300):
                break
            if stalls >= 3:
                break
            mu_ls = mu
            if centred:  # as interior_point.next_mu
                mu = max(mu * mu_factor, GAP_TARGET * tol * max(f, 1e-300) / nb)
            tmax = 1.0
            wmean = 0.0
            for i in range(m):
                wmean += w[i]
            wmean /= m
            for i in range(m):
                if step[i] < 0:
                    tmax = min(tmax, 0.995 * (-w[i] / step[i]))
                elif step[i] > 0:
                    if np.isfinite(u[i]):
                        tmax = min(tmax, 0.995 * ((u[i] - w[i]) / step[i]))
                    tmax = min(tmax, 1e3 * max(w[i], wmean) / step[i])
            if not have_logs:
                logs = _log_terms(w, u, err, eps)
            phi0 = _barrier_value(f, logs, mu_ls)
            t = tmax
            accepted = False
            for _ls in range(60):
                pos = True
                for i in range(m):
                    wn[i] = w[i] + t * step[i]
                    if wn[i] <= 0.0:
                        pos = False
                if pos:
                    fn = _f(wn, coord, has, g2, h2)
                    en = _error(p, z, wn, r, ie, g0, x1)
                    if abs(en) < eps:
                        logs_n = _log_terms(wn, u, en, eps)
                        phin = _barrier_value(fn, logs_n, mu_ls)
                        if phin <= phi0 - 1e-4 * t * dec:
                            accepted = True
                            break
                t *= 0.5
            if accepted:
                for i in range(m):
                    w[i] = wn[i]
                logs = logs_n  # the log terms of the new point (no recomputation)
                have_logs = True
                stalls = 0
            else:
                stalls += 1
                mu *= 0.1
        return mu, it

    @_jit
    def _newton(p, z, r, eps, u, ie, coord, has, w0, active, sigma, max_iter, tol, ws):
        """Active-set Newton on the KKT equations (see :mod:`._newton`) from ``w0``; the
        iterate is ``ws[_WNT]``. Returns (lam, converged, iterations)."""
        m = w0.shape[0]
        w = ws[_WNT]
        gf, hf, ge, he = ws[_GF], ws[_HF], ws[_GE], ws[_HE]
        gh, hh, lg, wfix, move, free = ws[_GH], ws[_HH], ws[_LG], ws[_WFIX], ws[_MOVE], ws[_FREE]
        jac, rhs = ws[_JAC], ws[_RHS]
        g0, xk, e0, km = ws[_G], ws[_XK], ws[_E], ws[_KM]
        for i in range(m):
            w[i] = min(max(w0[i], 0.0), u[i])
        nu = 0.0
        first = True
        its = 0
        for _ in range(max_iter):
            _objective(w, coord, has, gf, hf)
            err, ok = _error_terms(p, z, w, r, ie, g0, xk, e0, km, ge, he)
            if not ok:
                return 0.0, False, its
            se = sigma * err
            if active and se <= 0:
                return 0.0, False, its
            se_s = se if active else 1.0
            on = 1.0 if active else 0.0
            h = eps / se_s - 1.0 if active else 0.0
            a1 = eps / se_s**2 * sigma * on
            a2 = 2.0 * eps / se_s**3 * on
            for i in range(m):
                gh[i] = -a1 * ge[i]
                for j in range(m):
                    hh[i, j] = -a1 * he[i, j] + a2 * ge[i] * ge[j]
            if first:
                if active and abs(gh[ie]) > 0:
                    nu = max(gf[ie] / gh[ie], 0.0)
                else:
                    nu = 0.0
                first = False
            for i in range(m):
                lg[i] = gf[i] - nu * gh[i]
            for i in range(m):
                curv = hf[i] - nu * hh[i, i]
                if not curv > 1e-12 * hf[i]:  # non-positive curvature: use f's
                    curv = hf[i]
                pred = w[i] - lg[i] / curv
                if pred <= 0.0:
                    free[i] = False
                    wfix[i] = 0.0
                elif np.isfinite(u[i]) and pred >= u[i]:
                    free[i] = False
                    wfix[i] = u[i]
                else:
                    free[i] = True
                    wfix[i] = w[i]
            # convergence test at the current point
            scale = 1e-300
            for i in range(m):
                scale = max(scale, abs(gf[i]), 2.0 * abs(w[i]))
            res = abs(h)
            allpos = True
            for i in range(m):
                if w[i] <= 0:
                    s = max(-lg[i], 0.0)
                elif np.isfinite(u[i]) and w[i] >= u[i]:
                    s = max(lg[i], 0.0)
                else:
                    s = abs(lg[i])
                res = max(res, s / scale)
                if w[i] < 0:
                    allpos = False
            if res <= tol and nu >= 0 and allpos and (active or abs(err) <= eps):
                lam = nu * eps / se_s**2 if active else 0.0
                return lam, True, its
            # Newton system
            for i in range(m + 1):
                rhs[i, 0] = 0.0
                for j in range(m + 1):
                    jac[i, j] = 0.0
            for i in range(m):
                move[i] = 0.0 if free[i] else wfix[i] - w[i]
            for i in range(m):
                if free[i]:
                    hm = 0.0
                    for j in range(m):
                        hij = -nu * hh[i, j] + (hf[i] if i == j else 0.0)
                        if free[j]:
                            jac[i, j] = hij
                        hm += hij * move[j]
                    if active:
                        jac[i, m] = -gh[i]
                    rhs[i, 0] = -lg[i] - hm
                else:
                    jac[i, i] = 1.0
                    rhs[i, 0] = move[i]
            if active:
                c = h
                for j in range(m):
                    c += gh[j] * move[j]
                    if free[j]:
                        jac[m, j] = -gh[j]
                rhs[m, 0] = c
            else:
                jac[m, m] = 1.0
                rhs[m, 0] = 0.0
            ok2 = _lu_inplace(jac, rhs, 1)
            its += 1
            if not ok2:
                return 0.0, False, its
            for i in range(m):
                v = w[i] + rhs[i, 0]
                if not np.isfinite(v):
                    return 0.0, False, its
                w[i] = min(max(v, 0.0), u[i])
            nu = nu + rhs[m, 0] if active else 0.0
        return 0.0, False, its

    @_jit
    def _kkt_one(p, z, r, eps, u, ie, coord, has, w, lam, ws):
        """(f, E, relative KKT residual) as :func:`.interior_point._kkt_residual`."""
        m = w.shape[0]
        gf, ge = ws[_GF], ws[_GE]
        f = _objective(w, coord, has, gf, ws[_HF])
        err, _ok = _error_terms(p, z, w, r, ie, ws[_G], ws[_XK], ws[_E], ws[_KM], ge,
                                ws[_HE])
        sigma = 1.0 if err >= 0 else -1.0
        scale = 1e-12
        wmax = 1e-300
        gemax = 0.0
        for i in range(m):
            scale = max(scale, abs(gf[i]), abs(lam * ge[i]), 2.0 * abs(w[i]))
            wmax = max(wmax, w[i])
            gemax = max(gemax, abs(ge[i]))
        stat = 0.0
        for i in range(m):
            lg = gf[i] + lam * sigma * ge[i]
            if w[i] <= 1e-9 * wmax:
                s = max(-lg, 0.0)
            elif np.isfinite(u[i]) and w[i] >= u[i] * (1 - 1e-9):
                s = max(lg, 0.0)
            else:
                s = abs(lg)
            stat = max(stat, s)
        res = stat / scale
        res = max(res, max(abs(err) - eps, 0.0) / eps)
        res = max(res, lam * max(eps - abs(err), 0.0) * gemax / scale)
        res = max(res, max(-lam, 0.0))
        return f, err, res

    @_jit
    def _newton_either(p, z, r, eps, u, ie, coord, has, w, active_fraction, ws):
        """Newton from ``w`` with the active-side guess, then the other; the iterate is
        ``ws[_WNT]``. Returns (lam, converged, iterations)."""
        err = _error(p, z, w, r, ie, ws[_G], ws[_X1])
        sigma = 1.0 if err >= 0 else -1.0
        active = (eps - abs(err)) <= active_fraction * eps
        lam, conv, it = _newton(p, z, r, eps, u, ie, coord, has, w, active, sigma, 30,
                                1e-12, ws)
        if conv:
            return lam, True, it
        lam2, conv2, it2 = _newton(p, z, r, eps, u, ie, coord, has, w, not active, sigma,
                                   30, 1e-12, ws)
        return lam2, conv2, it + it2

    @_jit
    def _two_stage(p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter, mu_factor,
                   centred_factor, mu0_factor, active_fraction, ws):
        """The two-stage method for one task; returns (w, lam, ok, iterations) with ``w``
        one of the workspace vectors."""
        m = w0.shape[0]
        nb = m + 2
        for i in range(m):
            if np.isfinite(u[i]):
                nb += 1
        f0 = _f(w0, coord, has, ws[_G2], ws[_H2])
        mu = mu0_factor * max(f0, 1e-12) / nb
        wa = ws[_WA]
        for i in range(m):
            wa[i] = w0[i]
        mu1, it1 = _barrier(p, z, r, eps, u, ie, coord, has, wa, mu, coarse, max_iter,
                            mu_factor, centred_factor, ws)
        lam, conv, itn = _newton_either(p, z, r, eps, u, ie, coord, has, wa,
                                        active_fraction, ws)
        if conv:
            return ws[_WNT], lam, True, it1 + itn
        _mu2, it2 = _barrier(p, z, r, eps, u, ie, coord, has, wa, mu1, tol, max_iter,
                             mu_factor, centred_factor, ws)
        lam3, conv3, it3 = _newton_either(p, z, r, eps, u, ie, coord, has, wa,
                                          active_fraction, ws)
        f2 = _f(wa, coord, has, ws[_G2], ws[_H2])
        f3 = _f(ws[_WNT], coord, has, ws[_G2], ws[_H2])
        if conv3 and f3 <= f2 * (1 + 1e-9) + 1e-300:
            return ws[_WNT], lam3, True, it1 + itn + it2 + it3
        return wa, 0.0, False, it1 + itn + it2 + it3

    @_jit
    def _coord_grid_one(p, z, r, eps, u, ie, coord, w, best, ws):
        """Same search as the loop in :func:`.interior_point._coordination_start`; the
        cheapest strictly feasible candidate goes into ``best`` (NaN if none)."""
        m = z.shape[0]
        for i in range(m):
            best[i] = np.nan
        best_f = np.inf
        gr = coord[1]
        cand, g2, h2, g0, x1 = ws[_WN], ws[_G2], ws[_H2], ws[_G], ws[_X1]
        grows = (1.05, 1.5, 4.0)
        for gi in range(3):
            for k in range(25):
                g = 10.0 ** (-3.0 + 6.0 * k / 24.0)
                for i in range(m):
                    cand[i] = min(w[i] * grows[gi], 0.9 * u[i])
                cand[m - 1] = min(g * gr, 0.9 * u[m - 1])
                f = _f(cand, coord, True, g2, h2)
                if not f < best_f:
                    continue  # cannot win: skip the linear solve of E
                err = _error(p, z, cand, r, ie, g0, x1)
                if abs(err) < 0.9 * eps:
                    best_f = f
                    for i in range(m):
                        best[i] = cand[i]

    @_jit_inline
    def _try_start(p, z, r, eps, ie, k, v, best, best_f, w, g, x, v_min):
        """Candidate ``v * profile_k``: True when strictly feasible (``|E| < 0.9 ε``); kept in
        ``best`` when it is also cheaper than ``best_f[0]``. Below ``v_min`` the candidate
        is known to be infeasible without solving for ``E`` (see
        :func:`_initial_points_one`). ``w``, ``g``, ``x``: scratch."""
        if v < v_min:
            return False
        m = z.shape[0]
        f = 0.0
        for i in range(m):
            prof = 1.0 if k == 0 else 0.5 ** abs(i - ie)
            w[i] = v * prof
            f += w[i] * w[i]
        if abs(_error(p, z, w, r, ie, g, x)) < 0.9 * eps:
            if f < best_f[0]:
                best_f[0] = f
                for i in range(m):
                    best[i] = w[i]
            return True
        return False

    @_jit
    def _initial_points_one(p, z, r, eps, u, ie, best, ws):
        """Same grid and choice as :func:`.interior_point._initial_point`, one task, into
        ``best``."""
        m = z.shape[0]
        for i in range(m):
            best[i] = np.nan
        pnn = max(p[ie, ie], 1e-12 * r)
        scale = r / pnn
        umin = np.inf
        for i in range(m):
            umin = min(umin, u[i])
        best_f = ws[_BF]
        best_f[0] = np.inf
        wn, g0, x1 = ws[_WN], ws[_G], ws[_X1]
        # |E(w) - z_ie| = |[P W (rI + P W)^{-1} z]_ie| <= ||P|| max(w) ||z|| / r for w >= 0
        # (write (rI + PW)^{-1} = W^{-1/2} (rI + W^{1/2} P W^{1/2})^{-1} W^{1/2}), and both
        # profiles peak at 1: a candidate v * profile with v below
        # (|z_ie| - 0.9 ε) r / (||P||_F ||z||), halved against rounding, cannot be strictly
        # feasible. Those candidates are rejected without a linear solve -- the same answers
        # as testing them.
        pf = 0.0
        zn = 0.0
        for i in range(m):
            zn += z[i] * z[i]
            for j in range(m):
                pf += p[i, j] * p[i, j]
        need = abs(z[ie]) - 0.9 * eps
        v_min = 0.5 * need * r / (math.sqrt(pf) * math.sqrt(zn)) if need > 0.0 else 0.0
        for k in range(2):
            found = False
            for x in range(-8, 14):
                if _try_start(p, z, r, eps, ie, k, min(scale * 10.0**x, 0.9 * umin), best,
                              best_f, wn, g0, x1, v_min):
                    found = True
                    break
            if not found and np.isfinite(umin):
                for frac in (0.99, 0.999):
                    if _try_start(p, z, r, eps, ie, k, frac * umin, best, best_f, wn, g0, x1,
                                  v_min):
                        break

    # task buffers: one task's rows copied out of the batch arrays (views would share the
    # batch's reference count between threads) and the points of the full solve
    _TP, _TZ, _TU, _TC, _TW0, _TWA, _TWT, _TW0B, _TWB, _TWO = range(10)

    @_jit
    def _task_buffers(m):
        return (np.empty((m, m)), np.empty(m), np.empty(m), np.empty(5), np.empty(m),
                np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m))

    @_jit
    def _load(i, p, z, u, coord, tb):
        pt, zt, ut, ct = tb[_TP], tb[_TZ], tb[_TU], tb[_TC]
        m = z.shape[1]
        for a in range(m):
            zt[a] = z[i, a]
            ut[a] = u[i, a]
            for c in range(m):
                pt[a, c] = p[i, a, c]
        for a in range(5):
            ct[a] = coord[i, a]

    @_jit
    def _chunks(b, threads):
        """Task ranges for a parallel loop: a few per thread, so that each chunk allocates
        its buffers once."""
        n = max(min(b, 4 * threads), 1)
        edges = np.empty(n + 1, dtype=np.int64)
        for c in range(n + 1):
            edges[c] = (c * b) // n
        return edges

    @_jit
    def _certified(ok, kkt, err, eps):
        """The acceptance test of the batch solver: converged, KKT residual <= 1e-6, |E| <= ε."""
        return ok and kkt <= 1e-6 and abs(err) <= eps * (1 + 1e-9)

    @_jit
    def _solve_one(p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter, mu_factor,
                   centred_factor, mu0_factor, active_fraction, ws, wout):
        """:func:`_two_stage` and :func:`_kkt_one` for one task; the point goes into ``wout``.
        Returns (lam, ok, iterations, f, E, kkt)."""
        wi, li, oi, ii = _two_stage(p, z, r, eps, u, ie, coord, has, w0, tol, coarse,
                                    max_iter, mu_factor, centred_factor, mu0_factor,
                                    active_fraction, ws)
        for j in range(w0.shape[0]):
            wout[j] = wi[j]
        f, err, kkt = _kkt_one(p, z, r, eps, u, ie, coord, has, wout, li, ws)
        return li, oi, ii, f, err, kkt

    @_jit
    def _store(i, out, wsrc, lam, ok, its, f, err, kkt):
        w = out[0]
        for j in range(wsrc.shape[0]):
            w[i, j] = wsrc[j]
        out[1][i], out[2][i], out[3][i], out[4][i], out[5][i], out[6][i] = \
            lam, ok, its, f, err, kkt

    @_jit
    def _solve_into(i, p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter,
                    mu_factor, centred_factor, mu0_factor, active_fraction, out, ws, tb):
        """Solve task ``i`` from ``w0[i]`` and write its results into ``out``."""
        _load(i, p, z, u, coord, tb)
        w0t, wo = tb[_TW0], tb[_TWO]
        for j in range(z.shape[1]):
            w0t[j] = w0[i, j]
        li, oi, ii, fi, ei, ki = _solve_one(
            tb[_TP], tb[_TZ], r[i], eps[i], tb[_TU], ie, tb[_TC], has, w0t, tol, coarse,
            max_iter, mu_factor, centred_factor, mu0_factor, active_fraction, ws, wo)
        _store(i, out, wo, li, oi, ii, fi, ei, ki)

    @_jit
    def _full_into(i, p, z, r, eps, u, ie, coord, tol, coarse, max_iter, mu_factor,
                   centred_factor, mu0_factor, mu0_warm, active_fraction, out, ws, tb):
        """The whole full-problem (24) solve of task ``i``, as
        :func:`.interior_point.solve_batch` runs it: start 1 is the start rule's point with
        the full objective; start 2 is the tracking optimum (eq. 10 on the same rows, from
        the same start-rule point) moved by the 1-D ``q_v[N]`` search, with a warm barrier;
        the cheaper certified answer wins. ``done[i]`` is False when anything on the way is
        not certified (the caller then runs the general path for this task)."""
        _load(i, p, z, u, coord, tb)
        pt, zt, ut, ct = tb[_TP], tb[_TZ], tb[_TU], tb[_TC]
        w0, wa, wt, w0b, wb = tb[_TW0], tb[_TWA], tb[_TWT], tb[_TW0B], tb[_TWB]
        m = z.shape[1]
        ri, ei = r[i], eps[i]
        out[2][i] = False
        _initial_points_one(pt, zt, ri, ei, ut, ie, w0, ws)
        if np.isnan(w0[0]):
            return  # phase I: general path
        la, oka, ia, fa, ea, ka = _solve_one(pt, zt, ri, ei, ut, ie, ct, True, w0, tol,
                                             coarse, max_iter, mu_factor, centred_factor,
                                             mu0_factor, active_fraction, ws, wa)
        oka = _certified(oka, ka, ea, ei)
        for j in range(m):
            wt[j] = 0.0
        if abs(zt[ie]) > ei:  # else q = 0 is the tracking optimum
            _lt, okt, _it, _ft, et, kt = _solve_one(pt, zt, ri, ei, ut, ie, ct, False, w0,
                                                    tol, coarse, max_iter, mu_factor,
                                                    centred_factor, mu0_factor,
                                                    active_fraction, ws, wt)
            if not _certified(okt, kt, et, ei):
                return  # the tracking start needs the general path
        tiny = 1e-6 * ri / max(pt[ie, ie], 1e-12 * ri)
        for j in range(m):
            wt[j] = max(wt[j], tiny)
        _coord_grid_one(pt, zt, ri, ei, ut, ie, ct, wt, w0b, ws)
        if not np.isnan(w0b[0]):
            lb, okb, ib, fb, eb, kb = _solve_one(pt, zt, ri, ei, ut, ie, ct, True, w0b, tol,
                                                 coarse, max_iter, mu_factor,
                                                 centred_factor, mu0_warm, active_fraction,
                                                 ws, wb)
            if _certified(okb, kb, eb, ei) and (not oka or fb < fa):
                _store(i, out, wb, lb, True, ib, fb, eb, kb)
                return
        if oka:
            _store(i, out, wa, la, True, ia, fa, ea, ka)

    @_jit
    def _tracking_into(i, p, z, r, eps, u, ie, coord, tol, coarse, max_iter, mu_factor,
                       centred_factor, mu0_factor, active_fraction, out, ws, tb):
        """Start rule and tracking solve (eq. 10) of task ``i``; ``done[i]`` False when the
        task needs the general path (no strictly feasible start, or not certified)."""
        _load(i, p, z, u, coord, tb)
        w0, wo = tb[_TW0], tb[_TWO]
        ri, ei = r[i], eps[i]
        out[2][i] = False
        _initial_points_one(tb[_TP], tb[_TZ], ri, ei, tb[_TU], ie, w0, ws)
        if np.isnan(w0[0]):
            return
        li, oi, ii, fi, ei2, ki = _solve_one(tb[_TP], tb[_TZ], ri, ei, tb[_TU], ie, tb[_TC],
                                             False, w0, tol, coarse, max_iter, mu_factor,
                                             centred_factor, mu0_factor, active_fraction,
                                             ws, wo)
        if _certified(oi, ki, ei2, ei):
            _store(i, out, wo, li, True, ii, fi, ei2, ki)

    @_jit
    def _outputs(b, m):
        return (np.zeros((b, m)), np.zeros(b), np.zeros(b, dtype=np.bool_),
                np.zeros(b, dtype=np.int64), np.zeros(b), np.zeros(b), np.zeros(b))

    # Parallel (prange over chunks of tasks) and serial drivers. Launching a parallel region
    # costs far more than one small solve, so small batches run serially; the serial
    # drivers are distinct functions because numba's on-disk cache does not tell a parallel
    # and a serial build of one function apart. One driver per kind of task, on purpose:
    # a single driver switching on the kind compiled 1.5x slower on a fresh machine (each
    # entry point re-optimises everything it inlines).

    @njit(cache=True, parallel=True)
    def _batch(p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter, mu_factor,
               centred_factor, mu0_factor, active_fraction, threads):
        b, m = z.shape
        out = _outputs(b, m)
        edges = _chunks(b, threads)
        for c in prange(edges.size - 1):
            ws, tb = _workspace(m), _task_buffers(m)
            for i in range(edges[c], edges[c + 1]):
                _solve_into(i, p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter,
                            mu_factor, centred_factor, mu0_factor, active_fraction, out, ws,
                            tb)
        return out

    @njit(cache=True)
    def _batch_serial(p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter, mu_factor,
                      centred_factor, mu0_factor, active_fraction):
        b, m = z.shape
        out = _outputs(b, m)
        ws, tb = _workspace(m), _task_buffers(m)
        for i in range(b):
            _solve_into(i, p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter,
                        mu_factor, centred_factor, mu0_factor, active_fraction, out, ws, tb)
        return out

    @njit(cache=True, parallel=True)
    def _full(p, z, r, eps, u, ie, coord, tol, coarse, max_iter, mu_factor, centred_factor,
              mu0_factor, mu0_warm, active_fraction, threads):
        b, m = z.shape
        out = _outputs(b, m)
        edges = _chunks(b, threads)
        for c in prange(edges.size - 1):
            ws, tb = _workspace(m), _task_buffers(m)
            for i in range(edges[c], edges[c + 1]):
                _full_into(i, p, z, r, eps, u, ie, coord, tol, coarse, max_iter, mu_factor,
                           centred_factor, mu0_factor, mu0_warm, active_fraction, out, ws,
                           tb)
        return out

    @njit(cache=True)
    def _full_serial(p, z, r, eps, u, ie, coord, tol, coarse, max_iter, mu_factor,
                     centred_factor, mu0_factor, mu0_warm, active_fraction):
        b, m = z.shape
        out = _outputs(b, m)
        ws, tb = _workspace(m), _task_buffers(m)
        for i in range(b):
            _full_into(i, p, z, r, eps, u, ie, coord, tol, coarse, max_iter, mu_factor,
                       centred_factor, mu0_factor, mu0_warm, active_fraction, out, ws, tb)
        return out

    @njit(cache=True, parallel=True)
    def _tracking(p, z, r, eps, u, ie, coord, tol, coarse, max_iter, mu_factor,
                  centred_factor, mu0_factor, active_fraction, threads):
        b, m = z.shape
        out = _outputs(b, m)
        edges = _chunks(b, threads)
        for c in prange(edges.size - 1):
            ws, tb = _workspace(m), _task_buffers(m)
            for i in range(edges[c], edges[c + 1]):
                _tracking_into(i, p, z, r, eps, u, ie, coord, tol, coarse, max_iter,
                               mu_factor, centred_factor, mu0_factor, active_fraction, out,
                               ws, tb)
        return out

    @njit(cache=True)
    def _tracking_serial(p, z, r, eps, u, ie, coord, tol, coarse, max_iter, mu_factor,
                         centred_factor, mu0_factor, active_fraction):
        b, m = z.shape
        out = _outputs(b, m)
        ws, tb = _workspace(m), _task_buffers(m)
        for i in range(b):
            _tracking_into(i, p, z, r, eps, u, ie, coord, tol, coarse, max_iter, mu_factor,
                           centred_factor, mu0_factor, active_fraction, out, ws, tb)
        return out

    @njit(cache=True, parallel=True)
    def _initial_points(p, z, r, eps, u, ie, threads):
        b, m = z.shape
        out = np.empty((b, m))
        coord = np.zeros((b, 5))
        edges = _chunks(b, threads)
        for c in prange(edges.size - 1):
            ws, tb = _workspace(m), _task_buffers(m)
            for i in range(edges[c], edges[c + 1]):
                _load(i, p, z, u, coord, tb)
                _initial_points_one(tb[_TP], tb[_TZ], r[i], eps[i], tb[_TU], ie, out[i], ws)
        return out

    @njit(cache=True)
    def _initial_points_serial(p, z, r, eps, u, ie):
        b, m = z.shape
        out = np.empty((b, m))
        ws = _workspace(m)
        for i in range(b):
            _initial_points_one(p[i], z[i], r[i], eps[i], u[i], ie, out[i], ws)
        return out

    @njit(cache=True, parallel=True)
    def _coord_grid(p, z, r, eps, u, ie, coord, w, threads):
        b, m = z.shape
        out = np.full((b, m), np.nan)
        edges = _chunks(b, threads)
        for c in prange(edges.size - 1):
            ws, tb = _workspace(m), _task_buffers(m)
            wt = tb[_TWT]
            for i in range(edges[c], edges[c + 1]):
                if not np.isnan(w[i, 0]):
                    _load(i, p, z, u, coord, tb)
                    for j in range(m):
                        wt[j] = w[i, j]
                    _coord_grid_one(tb[_TP], tb[_TZ], r[i], eps[i], tb[_TU], ie, tb[_TC],
                                    wt, out[i], ws)
        return out

    @njit(cache=True)
    def _coord_grid_serial(p, z, r, eps, u, ie, coord, w):
        b, m = z.shape
        out = np.full((b, m), np.nan)
        ws = _workspace(m)
        for i in range(b):
            if not np.isnan(w[i, 0]):
                _coord_grid_one(p[i], z[i], r[i], eps[i], u[i], ie, coord[i], w[i], out[i],
                                ws)
        return out

    # ------------------------------------------------------------ one task, end to end
    # The single-task entry of solve_tracking / solve_attention: the attention-space data
    # from the closed forms of :mod:`.batch` (A^j x and A^j B, no matrix powers), the
    # coordination terms of eqs. (17)-(20), the same per-task solve as the batch drivers,
    # and the executed plan of eqs. (9) and (2) -- one compiled call.

    @_jit
    def _decay_drift(d, j):
        """``e^{-jδ}`` and ``g_j = (1 - e^{-jδ})/δ`` (``j`` at ``δ = 0``), as
        :func:`.batch.decay_and_drift`."""
        dj = d * j
        return math.exp(-dj), (-math.expm1(-dj) / d if d > 0 else float(j))

    @njit(cache=True, error_model="numpy")
    def _single(n, k, coordinated, damping, r, eps, umax, v1, p1, y1, vy, cd, cr, cx, cm,
                cc, tol, coarse, max_iter, mu_factor, centred_factor, mu0_factor, mu0_warm,
                active_fraction):
        """One task: returns ``(w, lam, done, its, f, E, kkt, u, x_v, x_p, q_hat)``.

        ``cd, cr, cx, cm, cc``: the opposing paddle's damping, control penalty, position
        ``x_pL[N]``, margin ``ε_c`` and centering (ignored unless ``coordinated``)."""
        m = k + (1 if coordinated else 0)
        nm1 = n - 1
        rows = np.zeros((m, nm1))
        z = np.empty(m)
        for a in range(k):  # position rows of the free steps t = N-k+1..N
            t = n - k + 1 + a
            for c in range(t - 1):
                rows[a, c] = _decay_drift(damping, t - 2 - c)[1]
            dec, dr = _decay_drift(damping, t - 1)
            z[a] = y1 + (t - 1) * vy - (p1 + dr * v1)
        coord = np.zeros((1, 5))
        y_n = y1 + nm1 * vy
        if coordinated:
            for c in range(nm1):  # terminal velocity row b_v[N]^T
                rows[k, c] = _decay_drift(damping, n - 2 - c)[0]
            dec_n, _ = _decay_drift(damping, nm1)
            v_o = dec_n * v1  # eq. (19)
            v_d = (cc * cx - y_n) / n - vy  # eq. (18) with centering
            z[k] = v_d - v_o
            k_pl = 0.0
            k_vr = 0.0
            for j in range(nm1):
                k_pl += _decay_drift(cd, j)[1] ** 2
                k_vr += _decay_drift(damping, j)[0] ** 2
            kappa1 = y_n - cx  # eq. (20)
            kappa2 = vy + v_o
            coord[0, 0] = cr / k_pl
            coord[0, 1] = r / k_vr
            coord[0, 2] = kappa1 + n * kappa2
            coord[0, 3] = cc * cx - y_n - n * vy - n * v_o
            coord[0, 4] = cm
        p = np.empty((1, m, m))
        for a in range(m):
            for c in range(m):
                s = 0.0
                for j in range(nm1):
                    s += rows[a, j] * rows[c, j]
                p[0, a, c] = s
        zz = z.reshape(1, m)
        rr = np.full(1, r)
        ee = np.full(1, eps)
        uu = np.full((1, m), umax)
        out = _outputs(1, m)  # done = False unless a solve below certifies
        ws, tb = _workspace(m), _task_buffers(m)
        ie = k - 1
        if not coordinated and abs(z[ie]) <= eps:
            pass  # q = 0 is optimal: the general path reports it (as solve_batch does)
        elif coordinated:
            _full_into(0, p, zz, rr, ee, uu, ie, coord, tol, coarse, max_iter, mu_factor,
                       centred_factor, mu0_factor, mu0_warm, active_fraction, out, ws, tb)
        else:
            _tracking_into(0, p, zz, rr, ee, uu, ie, coord, tol, coarse, max_iter, mu_factor,
                           centred_factor, mu0_factor, active_fraction, out, ws, tb)
        w = out[0][0]
        # executed plan: u = C^T (rI + W P)^{-1} (w z) (eq. 9 in attention space), x by eq. 2
        g = ws[_G]
        x1 = ws[_X1]
        for a in range(m):
            for c in range(m):
                g[a, c] = w[a] * p[0, a, c]
            g[a, a] += r
            x1[a, 0] = w[a] * z[a]
        _lu_inplace(g, x1, 1)
        u = np.zeros(nm1)
        for j in range(nm1):
            s = 0.0
            for a in range(m):
                s += rows[a, j] * x1[a, 0]
            u[j] = s
        xv = np.empty(nm1)
        xp = np.empty(nm1)
        for t in range(2, n + 1):
            dec, dr = _decay_drift(damping, t - 1)
            sv = dec * v1
            sp = p1 + dr * v1
            for c in range(t - 1):
                dec_c, dr_c = _decay_drift(damping, t - 2 - c)
                sv += dec_c * u[c]
                sp += dr_c * u[c]
            xv[t - 2] = sv
            xp[t - 2] = sp
        qhat = 0.0
        if coordinated:
            qv = w[m - 1]
            mu = qv / (coord[0, 1] + qv)
            qhat = max(0.0, coord[0, 0] * (abs(coord[0, 2] + coord[0, 3] * mu) / cm - 1.0))
        return (w, out[1][0], out[2][0], out[3][0], out[4][0], out[5][0], out[6][0], u, xv,
                xp, qhat)


def _run(parallel, serial, b, *args):
    """The parallel driver (with the thread count) for large batches, else the serial one."""
    if b >= PARALLEL_MIN_BATCH:
        return parallel(*args, get_num_threads())
    return serial(*args)


def _settings(tolerance, coarse, max_iter, mu_factor, centred_factor, active_fraction):
    return (float(tolerance), float(coarse), int(max_iter), float(mu_factor),
            float(centred_factor), float(active_fraction))


def _floats(*arrays):
    return [np.ascontiguousarray(a, dtype=float) for a in arrays]


def solve_compiled(p, z, r, eps, upper, i_err, coord, w0, *, tolerance, coarse, max_iter,
                   mu_factor, centred_factor, mu0_factor, active_fraction):
    """Run the compiled two-stage method on a batch from the starts ``w0`` (see module
    docstring).

    ``coord`` is ``None`` or a (b, 5) array ``[gamma_left, gamma_right, alpha, beta,
    margin]``. Returns ``(w, lam, ok, iterations, objective, error, kkt_residual)``.
    """
    if not HAVE_NUMBA:  # pragma: no cover
        raise RuntimeError("the compiled solver needs numba: pip install bimanual[fast]")
    b = z.shape[0]
    has = coord is not None
    c = np.zeros((b, 5)) if coord is None else np.ascontiguousarray(coord, dtype=float)
    p, z, r, eps, upper, w0 = _floats(p, z, r, eps, upper, w0)
    tol, co, it, muf, cf, af = _settings(tolerance, coarse, max_iter, mu_factor,
                                         centred_factor, active_fraction)
    return _run(_batch, _batch_serial, b, p, z, r, eps, upper, int(i_err), c, has, w0, tol,
                co, it, muf, cf, float(mu0_factor), af)


def initial_points_compiled(p, z, r, eps, upper, i_err):
    """Compiled :func:`.interior_point._initial_point` (same grid, same choice)."""
    return _run(_initial_points, _initial_points_serial, z.shape[0],
                *_floats(p, z, r, eps, upper), int(i_err))


def coordination_grid_compiled(p, z, r, eps, upper, i_err, coord, w):
    """Compiled 1-D ``q_v[N]`` search of :func:`.interior_point._coordination_start`."""
    return _run(_coord_grid, _coord_grid_serial, z.shape[0], *_floats(p, z, r, eps, upper),
                int(i_err), *_floats(coord, w))


def solve_full_compiled(p, z, r, eps, upper, i_err, coord, *, tolerance, coarse, max_iter,
                        mu_factor, centred_factor, mu0_factor, mu0_warm, active_fraction):
    """The whole compiled solve of the full problem (24), start rule and both starts
    included, per task in one call (see ``_full_into``).

    Returns ``(w, lam, done, iterations, objective, error, kkt_residual)``; tasks with
    ``done = False`` need the general path of :func:`.interior_point.solve_batch`.
    """
    tol, co, it, muf, cf, af = _settings(tolerance, coarse, max_iter, mu_factor,
                                         centred_factor, active_fraction)
    return _run(_full, _full_serial, z.shape[0], *_floats(p, z, r, eps, upper), int(i_err),
                *_floats(coord), tol, co, it, muf, cf, float(mu0_factor), float(mu0_warm), af)


def solve_single_compiled(horizon, free_dims, coordinated, damping, control_penalty, margin,
                          max_attention, paddle_velocity, paddle_position, ball_position,
                          ball_velocity, opposing, *, tolerance, coarse, max_iter, mu_factor,
                          centred_factor, mu0_factor, mu0_warm, active_fraction):
    """One task end to end (assembly, solve, executed plan) in one compiled call.

    ``opposing`` is ``(damping, control_penalty, position, margin, centering)`` of the
    opposing paddle (used when ``coordinated``). Returns ``(w, lam, done, iterations, f, E,
    kkt, u, x_v, x_p, q_hat)``; ``done = False`` means the general path is needed.
    """
    tol, co, it, muf, cf, af = _settings(tolerance, coarse, max_iter, mu_factor,
                                         centred_factor, active_fraction)
    cd, cr, cx, cm, cc = (float(v) for v in opposing)
    return _single(int(horizon), int(free_dims), bool(coordinated), float(damping),
                   float(control_penalty), float(margin), float(max_attention),
                   float(paddle_velocity), float(paddle_position), float(ball_position),
                   float(ball_velocity), cd, cr, cx, cm, cc, tol, co, it, muf, cf,
                   float(mu0_factor), float(mu0_warm), af)


def solve_tracking_compiled(p, z, r, eps, upper, i_err, *, tolerance, coarse, max_iter,
                            mu_factor, centred_factor, mu0_factor, active_fraction):
    """Start rule and compiled solve of the tracking problem (10) per task in one call.

    Returns ``(w, lam, done, iterations, objective, error, kkt_residual)``; tasks with
    ``done = False`` need the general path.
    """
    b = z.shape[0]
    tol, co, it, muf, cf, af = _settings(tolerance, coarse, max_iter, mu_factor,
                                         centred_factor, active_fraction)
    return _run(_tracking, _tracking_serial, b, *_floats(p, z, r, eps, upper), int(i_err),
                np.zeros((b, 5)), tol, co, it, muf, cf, float(mu0_factor), af)


def warm_up() -> None:
    """Compile (or load from numba's on-disk cache) every entry point of this module, the
    serial and the parallel build of each, on a small synthetic problem.

    The first use of a compiled path otherwise pays its compilation (tens of seconds on a
    fresh machine) inside whatever it is timing; :func:`bimanual.bench.bench_rallies` calls
    this before it times anything."""
    if not HAVE_NUMBA:  # pragma: no cover
        return
    m = 3
    rows = np.tril(np.ones((m, m)))
    p1 = rows @ rows.T
    z1 = np.array([0.2, 0.5, 1.0])
    c1 = np.array([0.5, 0.5, 1.0, -1.0, 0.03])
    kw = dict(tolerance=1e-10, coarse=1e-2, max_iter=200, mu_factor=0.02, centred_factor=1.0,
              active_fraction=0.1)
    for b in (1, PARALLEL_MIN_BATCH):
        p, z = np.repeat(p1[None], b, axis=0), np.repeat(z1[None], b, axis=0)
        r, eps, u = np.ones(b), np.full(b, 0.03), np.full((b, m), np.inf)
        coord = np.repeat(c1[None], b, axis=0)
        w0 = initial_points_compiled(p, z, r, eps, u, m - 1)
        coordination_grid_compiled(p, z, r, eps, u, m - 1, coord, np.ones((b, m)))
        solve_compiled(p, z, r, eps, u, m - 1, coord, w0, mu0_factor=1.0, **kw)
        solve_tracking_compiled(p, z, r, eps, u, m - 1, mu0_factor=1.0, **kw)
        solve_full_compiled(p, z, r, eps, u, m - 1, coord, mu0_factor=1.0, mu0_warm=1e-2, **kw)
    solve_single_compiled(5, 3, True, 1.0, 1.0, 0.03, math.inf, 0.0, 0.0, 1.0, 0.0,
                          (1.0, 1.0, 0.0, 0.03, 1.0), mu0_factor=1.0, mu0_warm=1e-2, **kw)
