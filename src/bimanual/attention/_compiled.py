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
    from numba import njit, prange

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised when numba is absent
    HAVE_NUMBA = False

__all__ = ["HAVE_NUMBA", "solve_compiled", "initial_points_compiled",
           "coordination_grid_compiled"]

#: batches smaller than this run on one thread (a parallel launch costs ~ms under load)
PARALLEL_MIN_BATCH = 64

if HAVE_NUMBA:
    _jit = njit(cache=True, nogil=True, error_model="numpy")

    @_jit
    def _lu_solve(a, b):
        """Solve ``a x = b`` (``b`` is (m, k)) by Gaussian elimination with partial
        pivoting; returns (x, ok)."""
        m = a.shape[0]
        k = b.shape[1]
        a = a.copy()
        x = b.copy()
        for c in range(m):
            piv = c
            best = abs(a[c, c])
            for i in range(c + 1, m):
                v = abs(a[i, c])
                if v > best:
                    best = v
                    piv = i
            if best == 0.0 or not np.isfinite(best):
                return x, False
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
        for c in range(m - 1, -1, -1):
            for j in range(k):
                s = x[c, j]
                for i in range(c + 1, m):
                    s -= a[c, i] * x[i, j]
                x[c, j] = s / a[c, c]
        return x, True

    @_jit
    def _cholesky_solve(a, b):
        """Solve ``a x = b`` for symmetric ``a``; ``ok`` is False unless ``a`` is positive
        definite with every pivot above ``1e-12`` times the largest diagonal entry."""
        m = a.shape[0]
        low = np.zeros((m, m))
        dmax = 0.0
        for i in range(m):
            dmax = max(dmax, a[i, i])
        x = b.copy()
        for j in range(m):
            s = a[j, j]
            for k in range(j):
                s -= low[j, k] * low[j, k]
            if not (s > 1e-12 * dmax):
                return x, False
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
        return x, True

    @_jit
    def _system(p, w, r):
        m = p.shape[0]
        g = np.empty((m, m))
        for i in range(m):
            for j in range(m):
                g[i, j] = p[i, j] * w[j]
            g[i, i] += r
        return g

    @_jit
    def _error(p, z, w, r, ie):
        m = z.shape[0]
        rhs = np.empty((m, 1))
        for i in range(m):
            rhs[i, 0] = z[i]
        x, ok = _lu_solve(_system(p, w, r), rhs)
        if not ok:
            return np.nan
        return r * x[ie, 0]

    @_jit
    def _error_terms(p, z, w, r, ie):
        """E, dE/dw, d2E/dw2 (see :mod:`._kernel`)."""
        m = z.shape[0]
        rhs = np.empty((m, m + 1))
        for i in range(m):
            rhs[i, 0] = z[i]
            for j in range(m):
                rhs[i, j + 1] = p[i, j]
        x, ok = _lu_solve(_system(p, w, r), rhs)
        e = np.empty(m)
        kmat = np.empty((m, m))
        for i in range(m):
            e[i] = r * x[i, 0]
        for i in range(m):
            for j in range(m):
                kmat[i, j] = 0.5 * (x[i, j + 1] + x[j, i + 1])
        grad = np.empty(m)
        hess = np.empty((m, m))
        for i in range(m):
            grad[i] = -e[i] * kmat[i, ie]
        for i in range(m):
            for j in range(m):
                hess[i, j] = kmat[i, j] * (kmat[i, ie] * e[j] + e[i] * kmat[j, ie])
        return e[ie], grad, hess, ok

    @_jit
    def _objective(w, coord, has):
        """f, ∇f, diag ∇²f of :class:`.interior_point.Objective` for one task.

        ``coord = [gamma_left, gamma_right, alpha, beta, margin]``."""
        m = w.shape[0]
        f = 0.0
        g = np.empty(m)
        h = np.empty(m)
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
        return f, g, h

    @_jit
    def _barrier_value(f, w, u, err, eps, mu):
        s = 0.0
        for i in range(w.shape[0]):
            if w[i] <= 0.0:
                return np.inf
            s += math.log(w[i])
            if np.isfinite(u[i]):
                if u[i] - w[i] <= 0.0:
                    return np.inf
                s += math.log(u[i] - w[i])
        if eps - err <= 0.0 or eps + err <= 0.0:
            return np.inf
        s += math.log(eps - err) + math.log(eps + err)
        v = f - mu * s
        return v if np.isfinite(v) else np.inf

    @_jit
    def _barrier(p, z, r, eps, u, ie, coord, has, w, mu, tol, max_iter, mu_factor,
                 centred_factor):
        """One task along the central path; returns (w, mu, iterations)."""
        m = w.shape[0]
        nb = m + 2
        for i in range(m):
            if np.isfinite(u[i]):
                nb += 1
        stalls = 0
        it = 0
        for _ in range(max_iter):
            f, gf, hf = _objective(w, coord, has)
            err, ge, he, ok = _error_terms(p, z, w, r, ie)
            if not ok or not np.isfinite(err):
                break
            dlo = eps - err
            dhi = eps + err
            c1 = mu * (1.0 / dlo - 1.0 / dhi)
            c2 = mu * (1.0 / dlo**2 + 1.0 / dhi**2)
            grad = np.empty(m)
            hess = np.empty((m, m))
            for i in range(m):
                gap = u[i] - w[i] if np.isfinite(u[i]) else np.inf
                grad[i] = gf[i] - mu * (1.0 / w[i] - 1.0 / gap) + mu * ge[i] * (
                    1.0 / dlo - 1.0 / dhi)
                for j in range(m):
                    hess[i, j] = c1 * he[i, j] + c2 * ge[i] * ge[j]
                hess[i, i] += hf[i] + mu * (1.0 / w[i] ** 2 + 1.0 / gap**2)
            dsc = np.empty(m)
            sick = False
            for i in range(m):
                dsc[i] = 1.0 / math.sqrt(max(abs(hess[i, i]), 1e-300))
                if not np.isfinite(grad[i]):
                    sick = True
            hs = np.empty((m, m))
            for i in range(m):
                for j in range(m):
                    hs[i, j] = hess[i, j] * dsc[i] * dsc[j]
                    if not np.isfinite(hs[i, j]):
                        sick = True
            if sick:
                break
            gs = grad * dsc
            y, pd = _cholesky_solve(hs, gs)
            if pd:  # positive definite: the plain Newton step
                step = -y * dsc
            else:  # indefinite: absolute eigenvalues (as the NumPy implementation)
                lam_e, vec = np.linalg.eigh(hs)
                lmax = 0.0
                for i in range(m):
                    lmax = max(lmax, abs(lam_e[i]))
                proj = vec.T @ gs
                for i in range(m):
                    proj[i] /= max(abs(lam_e[i]), 1e-12 * lmax)
                step = -(vec @ proj) * dsc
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
            if centred:
                mu *= mu_factor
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
            phi0 = _barrier_value(f, w, u, err, eps, mu_ls)
            t = tmax
            accepted = False
            wn = np.empty(m)
            for _ls in range(60):
                pos = True
                for i in range(m):
                    wn[i] = w[i] + t * step[i]
                    if wn[i] <= 0.0:
                        pos = False
                if pos:
                    fn, _g, _h = _objective(wn, coord, has)
                    en = _error(p, z, wn, r, ie)
                    if abs(en) < eps:
                        phin = _barrier_value(fn, wn, u, en, eps, mu_ls)
                        if phin <= phi0 - 1e-4 * t * dec:
                            accepted = True
                            break
                t *= 0.5
            if accepted:
                for i in range(m):
                    w[i] = wn[i]
                stalls = 0
            else:
                stalls += 1
                mu *= 0.1
        return w, mu, it

    @_jit
    def _newton(p, z, r, eps, u, ie, coord, has, w0, active, sigma, max_iter, tol):
        """Active-set Newton on the KKT equations (see :mod:`._newton`); returns
        (w, lam, converged, iterations)."""
        m = w0.shape[0]
        w = w0.copy()
        for i in range(m):
            w[i] = min(max(w[i], 0.0), u[i])
        nu = 0.0
        first = True
        its = 0
        for _ in range(max_iter):
            f, gf, hf = _objective(w, coord, has)
            err, ge, he, ok = _error_terms(p, z, w, r, ie)
            if not ok:
                return w, 0.0, False, its
            se = sigma * err
            if active and se <= 0:
                return w, 0.0, False, its
            se_s = se if active else 1.0
            on = 1.0 if active else 0.0
            h = eps / se_s - 1.0 if active else 0.0
            gh = np.empty(m)
            hh = np.empty((m, m))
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
            lg = gf - nu * gh
            free = np.empty(m, dtype=np.bool_)
            wfix = np.empty(m)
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
                return w, lam, True, its
            # Newton system
            n1 = m + 1
            jac = np.zeros((n1, n1))
            rhs = np.zeros((n1, 1))
            move = np.empty(m)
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
            step, ok2 = _lu_solve(jac, rhs)
            its += 1
            if not ok2:
                return w, 0.0, False, its
            for i in range(m):
                v = w[i] + step[i, 0]
                if not np.isfinite(v):
                    return w, 0.0, False, its
                w[i] = min(max(v, 0.0), u[i])
            nu = nu + step[m, 0] if active else 0.0
        return w, 0.0, False, its

    @_jit
    def _kkt_one(p, z, r, eps, u, ie, coord, has, w, lam):
        """(f, E, relative KKT residual) as :func:`.interior_point._kkt_residual`."""
        m = w.shape[0]
        f, gf, _h = _objective(w, coord, has)
        err, ge, _he, _ok = _error_terms(p, z, w, r, ie)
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
    def _newton_either(p, z, r, eps, u, ie, coord, has, w, active_fraction):
        err = _error(p, z, w, r, ie)
        sigma = 1.0 if err >= 0 else -1.0
        active = (eps - abs(err)) <= active_fraction * eps
        w1, lam, conv, it = _newton(p, z, r, eps, u, ie, coord, has, w, active, sigma, 30,
                                    1e-12)
        if conv:
            return w1, lam, True, it
        w2, lam2, conv2, it2 = _newton(p, z, r, eps, u, ie, coord, has, w, not active,
                                       sigma, 30, 1e-12)
        return w2, lam2, conv2, it + it2

    @_jit
    def _two_stage(p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter, mu_factor,
                   centred_factor, mu0_factor, active_fraction):
        m = w0.shape[0]
        nb = m + 2
        for i in range(m):
            if np.isfinite(u[i]):
                nb += 1
        f0, _g, _h = _objective(w0, coord, has)
        mu = mu0_factor * max(f0, 1e-12) / nb
        w1, mu1, it1 = _barrier(p, z, r, eps, u, ie, coord, has, w0.copy(), mu, coarse,
                                max_iter, mu_factor, centred_factor)
        wn, lam, conv, itn = _newton_either(p, z, r, eps, u, ie, coord, has, w1,
                                            active_fraction)
        if conv:
            return wn, lam, True, it1 + itn
        w2, mu2, it2 = _barrier(p, z, r, eps, u, ie, coord, has, w1.copy(), mu1, tol,
                                max_iter, mu_factor, centred_factor)
        w3, lam3, conv3, it3 = _newton_either(p, z, r, eps, u, ie, coord, has, w2,
                                              active_fraction)
        f2, _g2, _h2 = _objective(w2, coord, has)
        f3, _g3, _h3 = _objective(w3, coord, has)
        if conv3 and f3 <= f2 * (1 + 1e-9) + 1e-300:
            return w3, lam3, True, it1 + itn + it2 + it3
        return w2, 0.0, False, it1 + itn + it2 + it3

    @_jit
    def _coord_grid_one(p, z, r, eps, u, ie, coord, w):
        """Same search as the loop in :func:`.interior_point._coordination_start`."""
        m = z.shape[0]
        best = np.full(m, np.nan)
        best_f = np.inf
        gr = coord[1]
        cand = np.empty(m)
        grows = (1.05, 1.5, 4.0)
        for gi in range(3):
            for k in range(25):
                g = 10.0 ** (-3.0 + 6.0 * k / 24.0)
                for i in range(m):
                    cand[i] = min(w[i] * grows[gi], 0.9 * u[i])
                cand[m - 1] = min(g * gr, 0.9 * u[m - 1])
                err = _error(p, z, cand, r, ie)
                f, _g, _h = _objective(cand, coord, True)
                if abs(err) < 0.9 * eps and f < best_f:
                    best_f = f
                    for i in range(m):
                        best[i] = cand[i]
        return best

    @njit(cache=True)
    def _coord_grid(p, z, r, eps, u, ie, coord, w):
        out = np.full(z.shape, np.nan)
        for t in range(z.shape[0]):
            if not np.isnan(w[t, 0]):
                out[t] = _coord_grid_one(p[t], z[t], r[t], eps[t], u[t], ie, coord[t], w[t])
        return out

    @_jit
    def _try_start(p, z, r, eps, ie, k, v, w, best, best_f):
        """Candidate ``v * profile_k``: True when strictly feasible (``|E| < 0.9 ε``); kept in
        ``best`` when it is also cheaper than ``best_f[0]``."""
        m = z.shape[0]
        f = 0.0
        for i in range(m):
            prof = 1.0 if k == 0 else 0.5 ** abs(i - ie)
            w[i] = v * prof
            f += w[i] * w[i]
        if abs(_error(p, z, w, r, ie)) < 0.9 * eps:
            if f < best_f[0]:
                best_f[0] = f
                for i in range(m):
                    best[i] = w[i]
            return True
        return False

    @_jit
    def _initial_points_one(p, z, r, eps, u, ie):
        """Same grid and choice as :func:`.interior_point._initial_point`, one task."""
        m = z.shape[0]
        best = np.full(m, np.nan)
        pnn = max(p[ie, ie], 1e-12 * r)
        scale = r / pnn
        umin = np.inf
        for i in range(m):
            umin = min(umin, u[i])
        best_f = np.array([np.inf])
        w = np.empty(m)
        for k in range(2):
            found = False
            for x in range(-8, 14):
                if _try_start(p, z, r, eps, ie, k, min(scale * 10.0**x, 0.9 * umin), w, best,
                              best_f):
                    found = True
                    break
            if not found and np.isfinite(umin):
                for frac in (0.99, 0.999):
                    if _try_start(p, z, r, eps, ie, k, frac * umin, w, best, best_f):
                        break
        return best

    def _initial_points_impl(p, z, r, eps, u, ie):
        out = np.empty(z.shape)
        for t in prange(z.shape[0]):
            out[t] = _initial_points_one(p[t], z[t], r[t], eps[t], u[t], ie)
        return out

    @_jit
    def _solve_into(i, p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter,
                    mu_factor, centred_factor, mu0_factor, active_fraction, out):
        """Solve task ``i`` and write its results into the output arrays ``out``."""
        w, lam, ok, its, fs, errs, kkts = out
        wi, li, oi, ii = _two_stage(p[i], z[i], r[i], eps[i], u[i], ie, coord[i], has, w0[i],
                                    tol, coarse, max_iter, mu_factor, centred_factor,
                                    mu0_factor, active_fraction)
        w[i] = wi
        lam[i] = li
        ok[i] = oi
        its[i] = ii
        fs[i], errs[i], kkts[i] = _kkt_one(p[i], z[i], r[i], eps[i], u[i], ie, coord[i], has,
                                           wi, li)

    @_jit
    def _outputs(b, m):
        return (np.empty((b, m)), np.empty(b), np.empty(b, dtype=np.bool_),
                np.empty(b, dtype=np.int64), np.empty(b), np.empty(b), np.empty(b))

    def _batch_impl(p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter, mu_factor,
                    centred_factor, mu0_factor, active_fraction):
        out = _outputs(z.shape[0], z.shape[1])
        for i in prange(z.shape[0]):
            _solve_into(i, p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter,
                        mu_factor, centred_factor, mu0_factor, active_fraction, out)
        return out

    # parallel (prange over tasks) and serial builds of the same loops: launching a parallel
    # region costs far more than one small solve, so small batches run serially
    _initial_points = njit(cache=True, parallel=True)(_initial_points_impl)
    _batch = njit(cache=True, parallel=True)(_batch_impl)

    @njit(cache=True)
    def _initial_points_serial(p, z, r, eps, u, ie):
        out = np.empty(z.shape)
        for t in range(z.shape[0]):
            out[t] = _initial_points_one(p[t], z[t], r[t], eps[t], u[t], ie)
        return out

    @njit(cache=True)
    def _batch_serial(p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter, mu_factor,
                      centred_factor, mu0_factor, active_fraction):
        out = _outputs(z.shape[0], z.shape[1])
        for i in range(z.shape[0]):
            _solve_into(i, p, z, r, eps, u, ie, coord, has, w0, tol, coarse, max_iter,
                        mu_factor, centred_factor, mu0_factor, active_fraction, out)
        return out


def solve_compiled(p, z, r, eps, upper, i_err, coord, w0, *, tolerance, coarse, max_iter,
                   mu_factor, centred_factor, mu0_factor, active_fraction):
    """Run the compiled two-stage method on a batch (see module docstring).

    ``coord`` is ``None`` or a (b, 5) array ``[gamma_left, gamma_right, alpha, beta,
    margin]``. Returns ``(w, lam, ok, iterations, objective, error, kkt_residual)``.
    """
    if not HAVE_NUMBA:  # pragma: no cover
        raise RuntimeError("the compiled solver needs numba: pip install bimanual[fast]")
    b, m = z.shape
    has = coord is not None
    c = np.zeros((b, 5)) if coord is None else np.ascontiguousarray(coord, dtype=float)
    args = [np.ascontiguousarray(a, dtype=float) for a in (p, z, r, eps, upper, w0)]
    run = _batch if b >= PARALLEL_MIN_BATCH else _batch_serial
    return run(args[0], args[1], args[2], args[3], args[4], int(i_err), c, has, args[5],
                  float(tolerance), float(coarse), int(max_iter), float(mu_factor),
                  float(centred_factor), float(mu0_factor), float(active_fraction))


def initial_points_compiled(p, z, r, eps, upper, i_err):
    """Compiled :func:`.interior_point._initial_point` (same grid, same choice)."""
    args = [np.ascontiguousarray(a, dtype=float) for a in (p, z, r, eps, upper)]
    run = _initial_points if z.shape[0] >= PARALLEL_MIN_BATCH else _initial_points_serial
    return run(*args, int(i_err))


def coordination_grid_compiled(p, z, r, eps, upper, i_err, coord, w):
    """Compiled 1-D ``q_v[N]`` search of :func:`.interior_point._coordination_start`."""
    args = [np.ascontiguousarray(a, dtype=float) for a in (p, z, r, eps, upper)]
    return _coord_grid(*args, int(i_err), np.ascontiguousarray(coord, dtype=float),
                       np.ascontiguousarray(w, dtype=float))
