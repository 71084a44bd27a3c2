r"""The upper-layer solver (paper §IV–V-A): Newton's method on the margin, derived from the
problem's structure.

Problem (eq. 10; eq. 24 with the separable coordination charge of :func:`.objective.charge`)

.. math:: \min_{l \le w \le u} f(w) = \sum_i w_i^2 + c(w_v) \quad \text{s.t.}\quad |E(w)| \le ε

in attention space (:mod:`.assembly`): ``w`` the free position weights ``q_p[t]`` and, for
eq. (24), ``w_v = q_v[N]`` last; ``E`` and its derivatives from :mod:`.kernel`.

Structure used (each rule and constant with its reason: docs/paper-mapping.md, "Solver")
--------------
* **The margin is one weight away.** ``E`` as a function of any single weight ``w_j`` is
  ``e_N - δ e_j K_{Nj}/(1 + δ K_{jj})`` (:mod:`.kernel`), monotone. Since ``f`` grows with
  every position weight, the best ``w_j`` given all the others is the smallest one in its box
  with ``|E| <= ε``, in closed form. The method eliminates one position weight this way, the
  *pivot* (``q_p[N]``, or the steepest free one under threshold pivoting,
  :data:`PIVOT_THRESHOLD`), so every iterate is feasible and ``f`` is the merit function: no
  barrier, penalty or centring. With all weights but ``q_p[N]`` at zero the elimination *is*
  the one-dimensional closed form ``γ(|z_N|/ε - 1)`` (the line before eq. 17, with the
  tracking margin).
* **Newton on the reduced function**: gradient ``∇f + λσ∇E`` with ``λ`` read off the pivot,
  Hessian ``∇²f + λσ∇²E`` on the tangent space (null-space form); bounds by Bertsekas'
  projected Newton with a projected Armijo search; the reduced Hessian shifted to positive
  definite (the problem is not convex). Dense data: the reduced Hessian formed and factored
  (``O(m^3)``); Riccati data: conjugate gradients on Hessian-vector products (``O(N)`` each).
* **Starts** (every one is run; the cheapest certified point is kept). The problem has local
  minima at large ``|z|``: a window of early attention plus ``q_p[N]``, one per window
  position (the paddle must start early to travel far). Starts: the closed form, window
  starts (an early weight of :data:`WINDOW_WEIGHT` times the closed form's ``q_p[N]`` at the
  places :data:`WINDOWS`), and, where a window start finds a minimum other than the closed
  form's, a descent over the window's position; for eq. (24) the coordination term's local
  minima beyond a local maximum (:func:`.objective.basins`).
* **Reach** (reading note 11). With a bound ``u``, when no pivot can bring ``|E|`` to the
  margin, coordinate descent of ``σE`` over the box's vertices
  (:func:`.restoration._phase_one`) either reaches the margin, from where the method
  starts, or ends the start ``infeasible``.
* **Certificate.** ``optimal`` when the relative KKT residual is at most
  :data:`CERTIFIED_KKT` and ``|E| <= ε`` within :func:`bimanual._codes.margin_tolerance`
  (the rally's hit rule); otherwise ``not_converged``.

Readings of eq. (24) (``coord[5]``): the charge of :func:`.objective.charge`; ``constrained``
solves each piece of the admitted ``q_v[N]`` set (:func:`.objective.constrained_set`) as a
bound on ``w_v``. Every routine is a plain function of arrays and scalars compiled with numba
(``cache=True``); :func:`bimanual.attention.solver.python_twin` runs the same source as
Python. Status codes: those of :mod:`bimanual._codes`.
"""

from __future__ import annotations

import math

import numpy as np

from .._codes import (
    COORD_SIZE,
    DENSE,
    ESTIMATE_CONSTRAINED,
    EXACT_TABLE,
    INFEASIBLE,
    INFEASIBLE_ESTIMATE,
    NOT_CONVERGED,
    OPPOSING_COLUMNS,
    OPTIMAL,
    RICCATI_THRESHOLD,
    margin_tolerance,
)
from .._jit import jit as _jit
from .._jit import jit_parallel as _jit_parallel
from .._jit import prange
from ..model import lq as _lq
from .assembly import assemble
from .kernel import (
    cholesky,
    cholesky_solve,
    factor,
    hess_apply,
    hess_entry,
    kind,
)
from .margins import expand, reduce, worst
from .margins import kkt as margin_kkt
from .margins import objective as margin_objective
from .objective import basins as objective_basins
from .objective import (
    charge,
    constrained_set,
    fvalue_plan,
    hess_extra,
    objective,
    objective_plan,
    reported,
)
from .restoration import _phase_one, _restore, _restore_any, restore

__all__ = ["solve_columns", "execute", "RESULT_FIELDS"]

#: the float outputs per task of :func:`solve_columns`, in order
RESULT_FIELDS = ("multiplier", "objective", "error", "kkt", "estimate")
#: the window starts' early weight, as a fraction of the closed form's ``q_p[N]``, and where
#: they sit: fractions of the way from the earliest effective free step to the step before N
WINDOW_WEIGHT, WINDOWS = 0.3, (0.0, 1.0 / 3.0, 2.0 / 3.0)
#: a pivot whose ``-s ∂E/∂w`` falls below this fraction of the steepest free weight's is
#: replaced by that one (threshold pivoting, as in sparse LU: 0.1)
PIVOT_THRESHOLD = 0.1
#: relative KKT residual and margin slack of an ``optimal`` certificate
CERTIFIED_KKT = 1e-6
_margin_tolerance = _jit(margin_tolerance)


@_jit
def _workspace(m, n, dense):
    """Work arrays of one chunk: kernel scratch ``g``/``x``, ``e``, ``kv = k``, ``kmat = K``,
    their trial copies, the reduced Hessian and its factor (dense), vectors (rows 13, 14: the
    plan-dependent charge's Hessian terms, :func:`.objective.objective_plan`), index arrays."""
    mm = m if dense else 1
    g = np.empty((m, m)) if dense else np.empty((8, n + 1))
    return (g, np.empty((mm, mm + 1)), np.empty(m), np.empty(m), np.empty((mm, mm)),
            np.empty(m), np.empty(m), np.empty((mm, mm)), np.empty((mm, mm)),
            np.empty((mm, mm)), np.empty((15, m)), np.empty(m, dtype=np.int64),
            np.empty(m, dtype=np.bool_))


# ============================================================== certificate


@_jit
def _tolerances(z, eps):
    """``(etol, e_ulp)``: how far ``|E|`` may lie from the margin and still be on it
    (:func:`bimanual._codes.margin_tolerance` of ``max |z|``), and the rounding of ``E``."""
    zmax = 0.0
    for i in range(z.shape[0]):
        zmax = max(zmax, abs(z[i]))
    return _margin_tolerance(eps, zmax), _margin_tolerance(0.0, zmax)


@_jit
def _kkt(w, grad, e, kv, lo, hi, ie, eps, etol, e_ulp):
    """(relative KKT residual, multiplier): bound-projected stationarity of ``∇f + λσ∇E``
    (least-squares ``λ >= 0`` over the free weights) relative to its largest term, and the
    relative margin violation; less ``2 e_ulp/|σ∇E|``, the change of ``∇f = 2w`` that moving
    ``E`` by its rounding ``e_ulp`` takes."""
    m = w.shape[0]
    s = 1.0 if e[ie] >= 0 else -1.0
    active = abs(e[ie]) >= eps - etol
    num = 0.0
    den = 0.0
    for i in range(m):
        if lo[i] < w[i] < hi[i]:
            a = -s * e[i] * kv[i]
            num += grad[i] * a
            den += a * a
    lam = max(-num / den, 0.0) if (active and den > 0.0) else 0.0
    stat = 0.0
    scale = 1e-300
    for i in range(m):
        a = lam * (-s * e[i] * kv[i])
        gi = grad[i] + a
        scale = max(scale, abs(grad[i]), abs(a), 2.0 * abs(w[i]), abs(grad[i] - 2.0 * w[i]))
        if w[i] <= lo[i]:
            stat = max(stat, -gi)
        elif w[i] >= hi[i]:
            stat = max(stat, gi)
        else:
            stat = max(stat, abs(gi))
    if lam > 0.0:
        stat = max(stat - 2.0 * e_ulp / math.sqrt(den), 0.0)
    return max(stat / scale, max(abs(e[ie]) - eps, 0.0) / eps), lam


# ============================================================== Newton on the margin


@_jit
def _hess_reduced(p, g, e, kv, kmat, hf, lam, s, piv, active, idx, nf, a, v, out, t1, t2):
    """``out = Z^T H Z v`` for ``v`` on the free set ``idx[:nf]`` (Riccati data): ``H =
    diag(hf) + λ s ∇²E``, ``Z`` the tangent map with the pivot eliminated (``a = s ∇E``)."""
    m = e.shape[0]
    for i in range(m):
        t1[i] = 0.0
    dp = 0.0
    for c in range(nf):
        t1[idx[c]] = v[c]
        dp -= a[idx[c]] * v[c]
    if active:
        t1[piv] = dp / a[piv]
    hess_apply(p, g, e, kv, kmat, t1, t2)
    for i in range(m):
        t2[i] = hf[i] * t1[i] + lam * s * t2[i]
    for c in range(nf):
        i = idx[c]
        out[c] = t2[i] - (a[i] / a[piv] * t2[piv] if active else 0.0)


@_jit
def _direction(p, g, e, kv, kmat, hf, lam, s, piv, active, idx, nf, a, rg, d, vec, rmat,
               low, extra=False):
    """The reduced Newton step ``d`` on the free set (``-R^{-1} rg``): dense data by the
    Cholesky of the formed ``R = Z^T H Z`` (made positive definite, :func:`.kernel.cholesky`);
    Riccati data by conjugate gradients on :func:`_hess_reduced`, stopped at negative
    curvature; ``extra``: plus :func:`.objective.hess_extra` (dense). False on failure."""
    m = e.shape[0]
    if kind(p, m) == DENSE:
        hx, rk = vec[13], vec[14]
        hpp = hf[piv] + lam * s * hess_entry(kmat, e, kv, piv, piv)
        if extra:
            hpp += hess_extra(kmat, e, hx, rk, piv, piv)
        for c1 in range(nf):
            i = idx[c1]
            hip = lam * s * hess_entry(kmat, e, kv, i, piv)
            if extra:
                hip += hess_extra(kmat, e, hx, rk, i, piv)
            for c2 in range(c1 + 1):
                j = idx[c2]
                hij = lam * s * hess_entry(kmat, e, kv, i, j)
                if i == j:
                    hij += hf[i]
                if extra:
                    hij += hess_extra(kmat, e, hx, rk, i, j)
                if active:  # null-space form: the pivot follows the tangent a^T d = 0
                    hjp = lam * s * hess_entry(kmat, e, kv, j, piv)
                    if extra:
                        hjp += hess_extra(kmat, e, hx, rk, j, piv)
                    ap = a[piv]
                    hij += (-hip * a[j] - a[i] * hjp) / ap + hpp * a[i] * a[j] / (ap * ap)
                rmat[c1, c2] = hij
                rmat[c2, c1] = hij
        if cholesky(rmat, nf, low) < 0.0:
            return False
        for c in range(nf):
            d[c] = -rg[idx[c]]
        cholesky_solve(low, nf, d)
        return True
    res, pv, hp, pre, t1, t2 = vec[7], vec[8], vec[9], vec[10], vec[11], vec[12]
    r0 = 0.0
    for c in range(nf):
        d[c] = 0.0
        res[c] = -rg[idx[c]]
        r0 += res[c] * res[c]
    r0 = math.sqrt(r0)
    if r0 == 0.0:
        return True
    for c in range(nf):  # Jacobi preconditioner: the objective's curvature, at least that of
        pre[c] = max(hf[idx[c]], 2.0)  # its attention cost (the charge's may be negative)
    rz = 0.0
    for c in range(nf):
        pv[c] = res[c] / pre[c]
        rz += res[c] * pv[c]
    for it in range(max(nf, 10)):
        _hess_reduced(p, g, e, kv, kmat, hf, lam, s, piv, active, idx, nf, a, pv, hp, t1, t2)
        curv = 0.0
        for c in range(nf):
            curv += pv[c] * hp[c]
        if not curv > 0.0:  # negative curvature: the step so far (or the scaled gradient)
            if it == 0:
                for c in range(nf):
                    d[c] = -rg[idx[c]] / pre[c]
            return True
        alpha = rz / curv
        rn = 0.0
        for c in range(nf):
            d[c] += alpha * pv[c]
            res[c] -= alpha * hp[c]
            rn += res[c] * res[c]
        if math.sqrt(rn) <= min(0.5, math.sqrt(r0)) * r0 * 1e-3 + 1e-14 * r0:
            return True
        rz_new = 0.0
        for c in range(nf):
            rz_new += res[c] * res[c] / pre[c]
        beta = rz_new / rz
        for c in range(nf):
            pv[c] = res[c] / pre[c] + beta * pv[c]
        rz = rz_new
    return True


@_jit
def _trial(w, d, lo, hi, rg, free, t, dec, wt):
    """The projected trial point ``wt = Π(w + t d)`` of the line search and its Armijo
    decrement (Bertsekas 1982, the projected Armijo rule; ``rg`` the reduced gradient): ``t``
    times the free weights' Newton part ``dec = Σ_free rg_i d_i``, plus ``rg_i (wt_i - w_i)``
    of each bound-fixed weight (``free[i]`` False) at this trial point: its projected step is
    not linear in ``t``."""
    out = t * dec
    for i in range(w.shape[0]):
        wt[i] = min(max(w[i] + t * d[i], lo[i]), hi[i])
        if not free[i]:
            out += rg[i] * (wt[i] - w[i])
    return out


@_jit
def _newton(p, z, w, lo, hi, r, ie, eps, coord, has, ws, maxit, tol, counts, pl=None):
    """Newton's method on the margin (module docstring) from a restored point ``w`` (``e``,
    ``kv``, ``kmat`` of the workspace current at ``w``) to a local minimum. Returns
    ``(certified, λ, f, kkt)``; ``counts`` receives iterations and factorisations. With ``pl``
    (a plan of several balls, :mod:`.margins`) one pivot per active constraint; without it
    (every one-flight task) those branches are pruned at compile time."""
    g, x, e, kv, kmat, et, kt, kmt, rmat, low, vec, idx, free = ws
    m = z.shape[0]
    grad, hf, a, rg, wt, d = vec[0], vec[1], vec[2], vec[3], vec[5], vec[6]
    nv = m - 1 if has else m  # position weights (possible pivots)
    extra = has and coord[COORD_SIZE] != 0.0  # a charge that depends on the whole plan
    if kind(p, m) != DENSE:  # a restoration leaves the Riccati factorisation behind
        counts[1] += 1
        factor(p, z, w, r, ie, g, x, e, kv, kmat)
    etol, e_ulp = _tolerances(z, eps)
    f = (objective_plan(w, coord, has, e, kmat, grad, hf, vec[13], vec[14]) if pl is None
         else margin_objective(w, coord, pl[0], has, grad, hf))
    kkt, lam_ls = (_kkt(w, grad, e, kv, lo, hi, ie, eps, etol, e_ulp) if pl is None
                   else margin_kkt(w, grad, e, kmat, lo, hi, eps, etol, e_ulp, pl))
    piv = ie
    small_steps = 0
    for _it in range(maxit):
        counts[0] += 1
        s = 1.0 if e[ie] >= 0 else -1.0
        for i in range(m):
            a[i] = -s * e[i] * kv[i]  # s ∂E/∂w_i
        if pl is not None:  # several margins: the step below with one pivot per constraint
            if kkt <= tol:
                return True, lam_ls, f, kkt
            for _pass in range(m + 1):  # (again after a pivot or a bound was held)
                nf, lam = reduce(e, kmat, w, grad, hf, lo, hi, eps, etol, _pass == 0,
                                 pl, rg, rmat, wt)
                if nf > 0 and cholesky(rmat, nf, low) < 0.0:
                    return (kkt <= CERTIFIED_KKT and worst(e, pl[0]) <= eps + etol,
                            lam_ls, f, kkt)
                dec, again = expand(low, nf, w, rg, hf, lo, hi, pl, wt, d)
                if not again:
                    break
            for i in range(m):  # (the free part alone: every weight counted as free)
                free[i] = True
            active = True
        blocked = -1
        for _pass in range(2 if pl is None else 0):
            # the pivot: a weight inside its box with a multiplier λ = -(∂f/∂w)/(s ∂E/∂w)
            # >= 0, kept while |s ∂E/∂w| is within PIVOT_THRESHOLD of the steepest
            # candidate's (threshold pivoting), else the steepest; q_v[N] as a last resort
            # (``extra``: any weight with -(∂f/∂w) s ∂E/∂w > 0 qualifies, as q_v[N] does)
            best = 0.0
            arg = -1
            for i in range(nv):
                if i != blocked and lo[i] < w[i] < hi[i] and (
                        (grad[i] * a[i] < 0.0 and abs(a[i]) > abs(best)) if extra
                        else a[i] < best):
                    best = a[i]
                    arg = i
            if arg < 0 and has and lo[nv] < w[nv] < hi[nv] and grad[nv] * a[nv] < 0.0:
                best = a[nv]  # no position weight qualifies: q_v[N] (last resort)
                arg = nv
            keep = ((lo[piv] < w[piv] < hi[piv] and abs(a[piv]) >= PIVOT_THRESHOLD * abs(best)
                     and ((grad[piv] * a[piv] < 0.0 if extra else a[piv] < 0.0) if piv < nv
                          else (arg == nv and grad[piv] * a[piv] < 0.0)))
                    or (piv == ie and w[ie] <= lo[ie] and a[ie] < 0.0 and arg < 0))
            if not keep and arg >= 0:
                piv = arg
            active = (abs(e[ie]) >= eps - etol
                      and ((grad[piv] * a[piv] < 0.0 if extra else a[piv] < 0.0) if piv < nv
                           else grad[piv] * a[piv] < 0.0)
                      and (w[piv] > lo[piv] or a[piv] < 0.0))
            lam = -grad[piv] / a[piv] if active else 0.0
            eps_a = 0.0
            wmax = 0.0
            for i in range(m):
                rg[i] = grad[i] + (lam * a[i] if active else 0.0)
                wmax = max(wmax, abs(w[i]))
                if not (active and i == piv):
                    step = min(max(w[i] - rg[i] / hf[i], lo[i]), hi[i]) if hf[i] > 0 else w[i]
                    eps_a += (w[i] - step) ** 2
            eps_a = min(math.sqrt(eps_a), 1e-3 * wmax)
            nf = 0
            for i in range(m):
                free[i] = not ((w[i] <= lo[i] + eps_a and rg[i] > 0.0)
                                                or (w[i] >= hi[i] - eps_a and rg[i] < 0.0))
                if free[i] and not (active and i == piv):
                    idx[nf] = i
                    nf += 1
            if kkt <= tol or not _direction(p, g, e, kv, kmat, hf, lam, s, piv, active, idx,
                                            nf, a, rg, wt, vec, rmat, low, extra):
                return kkt <= CERTIFIED_KKT and abs(e[ie]) <= eps + etol, lam_ls, f, kkt
            for i in range(m):
                d[i] = 0.0 if free[i] else (-rg[i] / hf[i] if hf[i] > 0 else 0.0)
            dec = 0.0  # the free weights' Newton part of the decrement (Bertsekas' rule)
            dp = 0.0
            for c in range(nf):
                i = idx[c]
                d[i] = wt[c]
                dec += rg[i] * wt[c]
                dp -= a[i] * wt[c]
            if active:
                d[piv] = dp / a[piv]
            # the tangent step carries the pivot out of its box: eliminate another weight and
            # take the step again with the former pivot free, its bound held by the projection
            # (a basis change of the reduced-gradient method)
            if not (active and blocked < 0 and arg >= 0 and arg != piv):
                break
            if lo[piv] <= w[piv] + d[piv] <= hi[piv]:
                break
            blocked = piv
            piv = arg
        # a decrement at the rounding of f (on the margin plus λ times that of E: df/dε =
        # -λ): the full step is the last correction of w, taken unless it raises f beyond
        # rounding; two such steps in a row end the run
        f_round = 1e-14 * abs(f) + (abs(lam) * e_ulp if active else 0.0)
        tiny = -_trial(w, d, lo, hi, rg, free, 1.0, dec, wt) <= max(f_round, 1e-300)
        small_steps = small_steps + 1 if tiny else 0
        if small_steps > 2:
            break
        t = 1.0
        accepted = False
        for _ls in range(1 if tiny else 30):  # projected Armijo search, each trial restored
            dec_t = _trial(w, d, lo, hi, rg, free, t, dec, wt)
            counts[1] += 1
            # (restored by a position weight first: their cost is monotone, the charge's not)
            if factor(p, z, wt, r, ie, g, x, et, kt, kmt) and (_restore_any(
                    p, z, wt, lo, hi, r, ie, eps, etol, g, x, et, kt, kmt, vec[4],
                    piv if piv < nv else ie, nv, extra and not active) if pl is None else
                    restore(p, z, wt, lo, hi, r, eps, g, x, et, kt, kmt, pl)):
                ft = (fvalue_plan(wt, coord, has, et, vec[7], vec[8]) if pl is None
                      else margin_objective(wt, coord, pl[0], has, vec[7], vec[8]))
                if ft <= f + (f_round if tiny else 1e-4 * dec_t):
                    accepted = True
                    break
            t *= 0.5
        if not accepted:
            break
        for i in range(m):
            w[i] = wt[i]
            e[i] = et[i]
            kv[i] = kt[i]
        if kind(p, m) == DENSE:
            for i in range(m):
                for j in range(m):
                    kmat[i, j] = kmt[i, j]
        else:  # the rank-one restoration does not refresh the Riccati factorisation
            counts[1] += 1
            factor(p, z, w, r, ie, g, x, e, kv, kmat)
        f = (objective_plan(w, coord, has, e, kmat, grad, hf, vec[13], vec[14])
             if pl is None else margin_objective(w, coord, pl[0], has, grad, hf))
        kkt, lam_ls = (_kkt(w, grad, e, kv, lo, hi, ie, eps, etol, e_ulp) if pl is None
                       else margin_kkt(w, grad, e, kmat, lo, hi, eps, etol, e_ulp, pl))
    err = abs(e[ie]) if pl is None else worst(e, pl[0])
    return kkt <= CERTIFIED_KKT and err <= eps + etol, lam_ls, f, kkt


# ============================================================== one task


@_jit
def _run(p, z, w0, lo, hi, r, ie, eps, etol, coord, has, ws, maxit, tol, counts, wout, best,
         backward):
    """One start from ``w0``: restoration by ``q_p[N]``, else phase one, then Newton; the point
    replaces ``wout``/``best`` when it is the cheapest certified one so far. Returns its ``f``
    (inf: not certified) and the restored ``q_p[N]`` Newton started from."""
    g, x, e, kv, kmat, et, kt, kmt, rmat, low, vec, idx, free = ws
    m = z.shape[0]
    counts[1] += 1
    ok = factor(p, z, w0, r, ie, g, x, e, kv, kmat)
    if ok:
        ok = _restore(p, w0, lo, hi, ie, eps, etol, g, e, kv, kmat, vec[4], ie)
    if not ok:
        counts[1] += 1
        if not _phase_one(p, z, w0, lo, hi, r, ie, eps, etol, ws, has, backward):
            if best[4] == INFEASIBLE and abs(e[ie]) < abs(best[2]):
                for i in range(m):
                    wout[i] = w0[i] if _pdiag(p, m, i) > 0.0 else 0.0
                best[0], best[1], best[2], best[3], best[4] = (
                    fvalue_plan(wout, coord, has, e, vec[7], vec[8]), 0.0, e[ie], 0.0,
                    INFEASIBLE)
            return np.inf, w0[ie]
    q = w0[ie]
    cert, lam, f, kkt = _newton(p, z, w0, lo, hi, r, ie, eps, coord, has, ws, maxit, tol,
                                counts)
    keep_best(cert, f, lam, e[ie], kkt, w0, wout, best, m)
    return (f if cert else np.inf), q


@_jit
def keep_best(cert, f, lam, err, kkt, w, wout, best, m):
    """Keep the minimum ``w[:m]`` a start reached (objective ``f``, multiplier ``lam``, margin error
    ``err``, KKT residual ``kkt``) in ``wout``/``best`` when it is better than the one kept: a
    certified minimum beats every uncertified one and a certified one with a higher ``f``; an
    uncertified one is kept only while none is certified, the lower ``f`` first. The one rule
    for every start, of one margin (:func:`_run`) and of several (:mod:`.plans`)."""
    status = OPTIMAL if cert else NOT_CONVERGED
    better = (status == OPTIMAL and (best[4] != OPTIMAL or f < best[0])) or (
        status == NOT_CONVERGED and best[4] != OPTIMAL
        and (best[4] != NOT_CONVERGED or f < best[0]))
    if better:
        for i in range(m):
            wout[i] = w[i]
        best[0], best[1], best[2], best[3], best[4] = f, lam, err, kkt, status


@_jit
def _window(w0, lo, hi, jw, weight):
    """``w0`` of a window start: every weight at its lowest value, ``weight`` at ``jw``."""
    for i in range(w0.shape[0]):
        w0[i] = min(max(0.0, lo[i]), hi[i])
    w0[jw] = min(max(weight, lo[jw]), hi[jw])


@_jit
def _starts(p, z, w0, lo, hi, r, ie, eps, coord, has, ws, maxit, tol, counts, wout, best):
    """Run the method from every start (module docstring) with bounds ``lo``/``hi``; the
    cheapest certified point goes into ``wout`` when cheaper than ``best[0]`` (then
    ``best = (f, λ, E, kkt, status)``). ``w0`` is scratch."""
    m = z.shape[0]
    etol = _tolerances(z, eps)[0]
    zero = True  # q = 0 (every bound at 0) inside the margin costs nothing: optimal
    for i in range(m):
        zero = zero and lo[i] == 0.0
    if zero and abs(z[ie]) <= eps + etol and (not has or charge(0.0, coord)[0] == 0.0):
        for i in range(m):
            wout[i] = 0.0
        best[0], best[1], best[2], best[3], best[4] = 0.0, 0.0, z[ie], 0.0, OPTIMAL
        return
    first = 0  # the earliest free step whose input reaches x_p[N] (P_jj > 0)
    while first < ie and not _pdiag(p, m, first) > 0.0:
        first += 1
    # the closed form: attention at t = N only (backward phase one: the last approach)
    for i in range(m):
        w0[i] = min(max(0.0, lo[i]), hi[i])
    f0, q1 = _run(p, z, w0, lo, hi, r, ie, eps, etol, coord, has, ws, maxit, tol, counts,
                  wout, best, True)  # q1: its q_p[N], the 1-D closed form
    # window starts at fractions of the way from `first` to N - 1; where one ends in a
    # minimum other than the closed form's, a descent over the window's position from the
    # cheapest: its neighbours, onward while cheaper
    tried = np.zeros(m, dtype=np.bool_)
    cost = np.full(m, np.inf)
    jb = -1
    distinct = False
    if q1 > 0.0 and first < ie:
        for c in range(len(WINDOWS)):
            jw = first + int(round(WINDOWS[c] * (ie - 1 - first)))
            if jw >= ie or tried[jw]:
                continue
            tried[jw] = True
            _window(w0, lo, hi, jw, WINDOW_WEIGHT * q1)
            cost[jw] = _run(p, z, w0, lo, hi, r, ie, eps, etol, coord, has, ws, maxit, tol,
                            counts, wout, best, False)[0]
            if jb < 0 or cost[jw] < cost[jb]:
                jb = jw
            distinct = distinct or not abs(cost[jw] - f0) <= 1e-9 * abs(f0)
    if distinct and jb >= 0 and np.isfinite(cost[jb]):
        for d in (-1, 1):
            j = jb + d
            while first <= j < ie and not tried[j]:
                tried[j] = True
                _window(w0, lo, hi, j, WINDOW_WEIGHT * q1)
                cost[j] = _run(p, z, w0, lo, hi, r, ie, eps, etol, coord, has, ws, maxit, tol,
                               counts, wout, best, False)[0]
                if not cost[j] < cost[j - d]:
                    break
                j += d
    # the coordination term's own basins (eq. 24): local minima of q_v^2 + c(q_v) beyond a
    # local maximum from q_v = 0 (the signed reading's two sides of the kink at z_pL = 0, an
    # exact table's wiggles); Newton from q_v = 0 reaches the first basin by itself
    if has:
        basins = np.empty(2)
        for c in range(objective_basins(coord, lo[m - 1], hi[m - 1], basins)):
            for i in range(m):
                w0[i] = min(max(0.0, lo[i]), hi[i])
            w0[m - 1] = basins[c]
            _run(p, z, w0, lo, hi, r, ie, eps, etol, coord, has, ws, maxit, tol, counts, wout,
                 best, True)


@_jit
def _pdiag(p, m, i):
    """``P_ii`` for either kind of data."""
    return p[i, i] if kind(p, m) == DENSE else p[1, i]


@_jit
def _solve_task(p, z, lo, hi, r, eps, ie, coord, has, ws, maxit, tol, counts, wout, w0):
    """The whole method for one task; the point goes into ``wout``. Returns
    ``(status, λ, f, E, kkt)``."""
    m = z.shape[0]
    best = np.array([np.inf, 0.0, np.inf, np.inf, float(INFEASIBLE)])
    for i in range(m):
        wout[i] = 0.0
    if has and coord[5] == ESTIMATE_CONSTRAINED:
        has_low, q1, has_high, q2 = constrained_set(coord, hi[m - 1])
        if not (has_low or has_high):
            vec = ws[10]
            return (INFEASIBLE_ESTIMATE, 0.0, objective(wout, coord, has, vec[7], vec[8]),
                    z[ie], 0.0)
        umax = hi[m - 1]
        if has_low:
            hi[m - 1] = min(umax, q1)
            _starts(p, z, w0, lo, hi, r, ie, eps, coord, has, ws, maxit, tol, counts, wout,
                    best)
        if has_high:
            lo[m - 1], hi[m - 1] = q2, umax
            _starts(p, z, w0, lo, hi, r, ie, eps, coord, has, ws, maxit, tol, counts, wout,
                    best)
        lo[m - 1], hi[m - 1] = 0.0, umax
    else:
        _starts(p, z, w0, lo, hi, r, ie, eps, coord, has, ws, maxit, tol, counts, wout, best)
    return int(best[4]), best[1], best[0], best[2], best[3]


# ============================================================== drivers


@_jit
def _buffers(m, n, dense, ncols):
    """The assembly's arrays for one chunk: ``C`` rows (dense), ``P``, ``z``, bounds, the
    coordination vector (``ncols`` opposing columns)."""
    rows = np.empty((m, n - 1)) if dense else np.empty((1, 1))
    p = np.empty((m, m)) if dense else np.empty((2, n + 1))
    coord = np.zeros(max(COORD_SIZE, EXACT_TABLE + ncols - COORD_SIZE))
    return rows, p, np.empty(m), np.empty(m), np.empty(m), coord


@_jit
def _execute(n, k, has, tc, p, z, rows, w, ws, u, xv, xp):
    """The executed plan for the weights ``w`` (the one execution of every plan): residuals of
    eq. (9), inputs ``u = C^T (w ⊙ e) / r`` (:func:`bimanual.model.lq.attention_plan`, or the
    Riccati sweep) and states of eq. (2) into ``u``, ``xv``, ``xp`` (each (N-1,))."""
    g, x, e, kv, kmat = ws[0], ws[1], ws[2], ws[3], ws[4]
    m = z.shape[0]  # k (+ 1): one flight; a plan's weights (juggling, dense)
    factor(p, z, w, tc[1], k - 1, g, x, e, kv, kmat)
    if kind(p, m) == DENSE:
        _lq.attention_plan(rows, w, e, tc[1], u)
        _lq.rollout(tc[0], tc[4], tc[5], u, xv, xp)
    else:
        y = g[5]
        for a in range(m):
            y[a] = w[a] * z[a]
        _lq.riccati_apply(p[0, 0], p[0, 1], n, k, has, g[0], g[1], g[2], y, g[3], u, y)
        _lq.rollout_recursive(tc[0], tc[4], tc[5], u, xv, xp)


@_jit
def _solve_range(lo_t, hi_t, n, k, has, tasks, opposing, maxit, tol, riccati_above, out_w,
                 out_i, out_f, out_u, out_v, out_x):
    """Tasks ``lo_t..hi_t-1``: assembly (:func:`.assembly.assemble`), the method and the
    executed plan of the lower layer (eq. 9 from the residuals, eq. 2): the one driver body
    of every solve. Outputs per task: ``out_w`` the weights, ``out_i`` (status, iterations,
    factorisations), ``out_f`` (:data:`RESULT_FIELDS`), ``out_u``, ``out_v``, ``out_x``
    ``u[1..N-1]``, ``x_v[2..N]``, ``x_p[2..N]``."""
    m = k + (1 if has else 0)
    dense = m <= riccati_above
    ws = _workspace(m, n, dense)
    rows, p, z, lo, hi, coord = _buffers(m, n, dense, opposing.shape[1])
    wo, w0 = np.empty(m), np.empty(m)
    counts = np.zeros(2, dtype=np.int64)
    for i in range(lo_t, hi_t):
        tc = tasks[i]
        assemble(n, k, has, tc, opposing[i], rows, p, z, lo, hi, coord)
        counts[0] = 0
        counts[1] = 0
        st, lam, f, err, kkt = _solve_task(p, z, lo, hi, tc[1], tc[2], k - 1, coord, has, ws,
                                           maxit, tol, counts, wo, w0)
        _execute(n, k, has, tc, p, z, rows, wo, ws, out_u[i], out_v[i], out_x[i])
        for a in range(m):
            out_w[i, a] = wo[a]
        out_i[i, 0], out_i[i, 1], out_i[i, 2] = st, counts[0], counts[1]
        out_f[i, 0], out_f[i, 1], out_f[i, 2], out_f[i, 3] = lam, f, err, kkt
        out_f[i, 4] = reported(wo[m - 1], coord) if has else 0.0


@_jit
def _solve_serial(n, k, has, tasks, opposing, maxit, tol, riccati_above, out_w, out_i, out_f,
                  out_u, out_v, out_x):
    _solve_range(0, tasks.shape[0], n, k, has, tasks, opposing, maxit, tol, riccati_above,
                 out_w, out_i, out_f, out_u, out_v, out_x)


@_jit_parallel
def _solve_parallel(n, k, has, tasks, opposing, maxit, tol, riccati_above, out_w, out_i,
                    out_f, out_u, out_v, out_x, chunks):
    b = tasks.shape[0]
    for c in prange(chunks):
        _solve_range((c * b) // chunks, ((c + 1) * b) // chunks, n, k, has, tasks, opposing,
                     maxit, tol, riccati_above, out_w, out_i, out_f, out_u, out_v, out_x)


@_jit
def execute(n, k, has, tc, oc, w, riccati_above, u, xv, xp):
    """:func:`_execute` for one task given as columns (``tc`` (8,), ``oc`` (≥6,)) and its
    weights ``w`` (m,): the assembly, then the executed plan into ``u``, ``xv``, ``xp``."""
    m = k + (1 if has else 0)
    dense = m <= riccati_above
    ws = _workspace(m, n, dense)
    rows, p, z, lo, hi, coord = _buffers(m, n, dense, oc.shape[0])
    assemble(n, k, has, tc, oc, rows, p, z, lo, hi, coord)
    _execute(n, k, has, tc, p, z, rows, w, ws, u, xv, xp)


def solve_columns(n: int, k: int, tasks: np.ndarray, opposing: np.ndarray | None,
                  max_iterations: int, tolerance: float, threads: int = 1,
                  riccati_above: int = RICCATI_THRESHOLD) -> dict:
    """Solve ``b`` tasks given as columns (``tasks`` (b, 8) in the order of
    :data:`._codes.TASK_COLUMNS`, ``opposing`` None for eq. (10) or (b, ≥6) in the order
    of :data:`._codes.OPPOSING_COLUMNS` for eq. (24)); horizon ``n``, ``k`` free position
    steps; with ``threads > 1`` in parallel chunks. Tasks with more than ``riccati_above``
    weights use the Riccati kind of data. Returns a dict of arrays: ``w``, ``status``,
    ``iterations``, ``factorizations``, the :data:`RESULT_FIELDS`, ``control``,
    ``paddle_velocity``, ``paddle_position``."""
    has = opposing is not None
    tasks = np.ascontiguousarray(tasks, dtype=np.float64)
    b = tasks.shape[0]
    opp = (np.ascontiguousarray(opposing, dtype=np.float64) if has
           else np.zeros((b, len(OPPOSING_COLUMNS))))
    m = k + int(has)
    out_w, out_i, out_f = np.zeros((b, m)), np.zeros((b, 3), dtype=np.int64), np.zeros((b, 5))
    out_u, out_v, out_x = (np.zeros((b, n - 1)) for _ in range(3))
    args = (int(n), int(k), has, tasks, opp, int(max_iterations), float(tolerance),
            int(riccati_above), out_w, out_i, out_f, out_u, out_v, out_x)
    if threads > 1 and b > 1:
        _solve_parallel(*args, max(min(b, 4 * threads), 1))
    else:
        _solve_serial(*args)
    out = {"w": out_w, "status": out_i[:, 0], "iterations": out_i[:, 1],
           "factorizations": out_i[:, 2], "control": out_u, "paddle_velocity": out_v,
           "paddle_position": out_x}
    out.update({name: out_f[:, j] for j, name in enumerate(RESULT_FIELDS)})
    return out

