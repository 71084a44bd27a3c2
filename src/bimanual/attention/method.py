r"""The upper-layer solver (paper §IV–V-A): Newton's method on the margin, derived from the
problem's structure.

Problem (eq. 10; eq. 24 with the separable coordination charge of :func:`.objective.charge`)

.. math:: \min_{l \le w \le u} f(w) = \sum_i w_i^2 + c(w_v) \quad \text{s.t.}\quad |E(w)| \le ε

in attention space (:mod:`.assembly`): ``w`` the free position weights ``q_p[t]`` and, for
eq. (24), ``w_v = q_v[N]`` last; ``E`` and its derivatives from :mod:`.kernel`.

Structure used
--------------
* **The margin is one weight away.** ``E`` as a function of any single weight ``w_j`` is
  ``e_N - δ e_j K_{Nj}/(1 + δ K_{jj})`` (:mod:`.kernel`), monotone. Since ``f`` grows with
  every position weight, the best ``w_j`` given all the others is the smallest one in its box
  with ``|E| <= ε`` — in closed form. The method eliminates one position weight this way, the
  *pivot* (``q_p[N]``, the most direct lever on ``E``; another free one with the steepest
  ``-σ ∂E/∂w_j`` while ``q_p[N]`` sits at a bound), and works on the reduced function of the
  others. Every iterate is feasible, ``f`` is the merit function, and no barrier, penalty or
  phase of centring is needed. With all weights but ``q_p[N]`` at zero the elimination *is*
  the one-dimensional closed form ``γ(|z_N|/ε - 1)`` of eq. (20).
* **Newton on the reduced function.** Its gradient is the bound-projected stationarity of
  the Lagrangian, ``∇f + λσ∇E`` with ``λ = -(∂f/∂w_p)/(σ ∂E/∂w_p)`` read off the pivot, and
  its Hessian is the Lagrangian's, ``∇²f + λσ∇²E``, on the tangent space ``σ∇E^T d = 0``
  (null-space form with the pivot eliminated). Bounds: Bertsekas' projected Newton (an
  ``ε``-active set of bounds whose reduced gradient points outward, a diagonally scaled
  gradient step on them, and a projected Armijo search), so many bounds can change in one
  step. The reduced Hessian is made positive definite by the smallest multiple of the identity
  that lets its Cholesky factorisation succeed (the problem is not convex). Dense data: the
  reduced Hessian is formed and factored (``O(m^3)``); Riccati data: conjugate gradients on
  Hessian-vector products (``O(N)`` each), stopped at negative curvature.
* **Starts** (every one is run; the cheapest certified point is kept): the closed form above
  (attention at ``t = N`` only), and three *window starts*: the same plus a small weight
  (three tenths of the closed form's ``q_p[N]``) at the earliest free step whose input reaches
  ``x_p[N]``, a third and two thirds of the way from there to the step before ``N``
  (duplicates dropped: two window starts for the paper's four free steps). The problem has
  local minima at large ``|z|``: a window of early attention plus ``q_p[N]``, at different
  times (the paddle must start early to travel far); the closed form grows the late window,
  the window starts seed the earlier ones. Eq. (24) starts from ``q_v[N] = 0``: Newton raises
  it where the charge rewards it.
* **Reach** (reading note 11). With a bound ``u``, when no pivot can bring ``|E|`` to the
  margin, the task is feasible iff ``min σE <= ε`` over the box (``σ`` the side of the
  start; by continuity the path to that minimum crosses the margin), and since ``E`` is
  monotone in each weight that minimum lies at a vertex. Coordinate descent over the vertices
  (each step one weight to the end that lowers ``σE``, or exactly onto the margin when it is
  within that weight's reach; a rank-one update each) either reaches the margin, from where
  the method starts, or ends the task ``infeasible`` with the smallest ``|E|`` it found.
  ``N = 2`` (no input reaches ``x_p[N]``) ends there at once.
* **Certificate.** A point is ``optimal`` when the relative KKT residual (least-squares
  multiplier over the weights off their bounds) is at most 1e-6 and ``|E| <= ε (1 + 1e-9)``
  plus the rounding of ``E`` (64 ulp of ``max |z|``: ``e = z - Cu`` cancels the zero-input
  errors);
  otherwise ``not_converged``. Newton stops when the residual is below ``tolerance`` or,
  after the Newton decrement has reached the rounding of ``f`` (1e-14 f), once the full steps
  stop improving ``w`` (the error of ``w`` is about the square root of the decrement, so the
  last steps are taken without a line search).

Readings of eq. (24) (``coord[5]``): ``clamped`` (the default) and ``signed`` charge
``\hat q^2`` of :func:`.objective.estimate`; ``exact`` the tabulated ``J*_L`` of :func:`.objective.curve`;
``constrained`` solves each piece of the admitted ``q_v[N]`` set (:func:`.objective.constrained_set`)
as a bound on ``w_v`` and keeps the cheaper.

Every routine is a plain function of arrays and scalars compiled with numba (``cache=True``);
``NUMBA_DISABLE_JIT=1`` runs the same source as Python, and
:func:`bimanual.attention.solver.python_twin` does so within one process. Status codes:
:data:`._codes.OPTIMAL`, :data:`._codes.INFEASIBLE`, :data:`._codes.NOT_CONVERGED`
(:data:`._codes.INFEASIBLE_ESTIMATE` for a constrained task with no admitted ``q_v[N]``).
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
)

try:
    _TWINS = __bimanual_twins__  # type: ignore[name-defined]  # noqa: F821
except NameError:  # the normal import: compiled
    _TWINS = None

if _TWINS is not None:
    def _jit(fn):
        return fn

    _jit_parallel = _jit
    prange = range
    _lq, _asm, _ker = _TWINS["lq"], _TWINS["assembly"], _TWINS["kernel"]
    _obj = _TWINS["objective"]
else:
    from numba import njit, prange

    import bimanual.attention.assembly as _asm
    import bimanual.attention.kernel as _ker
    import bimanual.attention.objective as _obj

    from ..model import lq as _lq

    _jit = njit(cache=True, nogil=True, error_model="numpy")
    _jit_parallel = njit(cache=True, nogil=True, error_model="numpy", parallel=True)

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
CERTIFIED_KKT, MARGIN_SLACK = 1e-6, 1e-9


# ============================================================== workspace


@_jit
def _workspace(m, n, dense):
    """Work arrays of one chunk of tasks: kernel scratch ``g``/``x``, residuals ``e``,
    ``kv = k``, ``kmat = K`` (dense), their trial copies ``et``, ``kt``, ``kmt``, the reduced
    Hessian ``rmat`` and its factor ``low`` (dense), vectors ``vec`` and index arrays."""
    mm = m if dense else 1
    g = np.empty((m, m)) if dense else np.empty((8, n + 1))
    return (g, np.empty((mm, mm + 1)), np.empty(m), np.empty(m), np.empty((mm, mm)),
            np.empty(m), np.empty(m), np.empty((mm, mm)), np.empty((mm, mm)),
            np.empty((mm, mm)), np.empty((13, m)), np.empty(m, dtype=np.int64),
            np.empty(m, dtype=np.bool_))


# ============================================================== restoration


@_jit
def _restore(p, z, w, lo, hi, r, ie, eps, g, x, e, kv, K, col, j):
    """Bring ``|E|`` onto the margin by the closed-form elimination of the weight ``j``
    (module docstring): the smallest ``w_j`` in its box with ``|E| <= ε`` given the others
    (a slack margin lowers it towards its lower bound); ``e``, ``k`` (and ``K``) are updated
    in place. Returns True when ``|E| <= ε``."""
    E = e[ie]
    s = 1.0 if E >= 0 else -1.0
    _ker.column(p, g, kv, K, ie, j, col)
    num = E - s * eps  # E(δ) = e_N - δ e_j K_Nj / (1 + δ K_jj) = s ε
    den = e[j] * col[ie] - num * col[j]
    delta = num / den if den != 0.0 else np.nan
    if not (np.isfinite(delta) and 1.0 + delta * col[j] > 0.0):
        # the margin is beyond this weight's reach: go to the bound in the useful direction
        delta = hi[j] - w[j] if s * e[j] * col[ie] > 0.0 else lo[j] - w[j]
    delta = min(max(delta, lo[j] - w[j]), hi[j] - w[j])
    if delta != 0.0 and np.isfinite(delta):
        _ker.update(e, kv, K, _ker.kind(p, e.shape[0]) == DENSE, ie, j, delta, col)
        w[j] += delta
    return abs(e[ie]) <= eps * (1.0 + 1e-12)


@_jit
def _restore_any(p, z, w, lo, hi, r, ie, eps, g, x, e, kv, K, col, j, nv):
    """:func:`_restore` by ``j`` and, while the margin stays out of reach, by further weights:
    beyond the margin the one that moves ``σE`` towards it fastest; inside it (slack) a
    position weight (``i < nv``) that raises ``σE`` when lowered, since at a slack point a
    lower position weight is cheaper and still feasible (the optimum of eq. 10 lies on the
    margin). A new factorisation between two Riccati pivots. Returns True when feasible."""
    m = e.shape[0]
    for _pass in range(m + 1):
        _restore(p, z, w, lo, hi, r, ie, eps, g, x, e, kv, K, col, j)
        beyond = abs(e[ie]) > eps * (1.0 + 1e-12)
        if not beyond and abs(e[ie]) >= eps * (1.0 - 1e-12):
            return True
        if _ker.kind(p, m) != DENSE:
            _ker.factor(p, z, w, r, ie, g, x, e, kv, K)
        s = 1.0 if e[ie] >= 0 else -1.0
        best = 0.0
        j = -1
        for i in range(m if beyond else nv):  # the charge of q_v[N] is not monotone
            a = s * e[i] * kv[i]  # -s dE/dw_i: raising w_i lowers s E when positive
            if beyond and ((a > best and w[i] < hi[i]) or (-a > best and w[i] > lo[i])):
                best = abs(a)
                j = i
            elif not beyond and a > best and w[i] > lo[i]:
                best = a
                j = i
        if j < 0:
            return not beyond
    return abs(e[ie]) <= eps * (1.0 + 1e-12)


@_jit
def _phase_one(p, z, w, lo, hi, r, ie, eps, ws, has):
    """Coordinate descent of ``σE`` over the box from ``w`` (``σ`` the side ``E`` starts on;
    module docstring): ``E`` is monotone in each weight, so each step moves one weight to the
    end of its interval that lowers ``σE`` — or, when the margin lies within that weight's
    reach, exactly onto it (closed form, a rank-one update each). Returns True (``w`` on the
    margin) when it reaches ``|E| <= ε``."""
    g, x, e, kv, kmat, et, kt, kmt, _rmat, _low, vec, _idx, _free = ws
    m = z.shape[0]
    dense = _ker.kind(p, m) == DENSE
    col = vec[4]
    if not _ker.factor(p, z, w, r, ie, g, x, e, kv, kmat):
        return False
    s = 1.0 if e[ie] >= 0 else -1.0
    for _sweep in range(8):
        changed = False
        for j in range(m):
            if s * e[ie] <= eps:
                break
            _ker.column(p, g, kv, kmat, ie, j, col)
            c = e[j] * col[ie]  # E(δ) = e_N - δ c / (1 + δ K_jj)
            target = hi[j] if s * c > 0.0 else lo[j]  # the end that lowers σE
            delta = target - w[j]
            q = 1.0 + delta * col[j]
            if not (np.isfinite(delta) and q > 0.0 and delta != 0.0):
                continue
            if s * (e[ie] - delta * c / q) <= eps:  # the margin is within reach: stop on it
                num = e[ie] - s * eps
                delta = num / (c - num * col[j])
            _ker.update(e, kv, kmat, dense, ie, j, delta, col)
            w[j] += delta
            changed = True
            if not dense:  # the next column needs the factorisation at this point
                _ker.factor(p, z, w, r, ie, g, x, e, kv, kmat)
        if not changed or s * e[ie] <= eps:
            break
    if abs(e[ie]) > eps * (1.0 + 1e-12):
        return False
    return _restore_any(p, z, w, lo, hi, r, ie, eps, g, x, e, kv, kmat, col, ie,
                        m - 1 if has else m)


# ============================================================== certificate


@_jit
def _kkt(w, grad, e, kv, lo, hi, ie, eps, e_ulp):
    """(relative KKT residual, multiplier): bound-projected stationarity of
    ``∇f + λσ∇E`` with the least-squares ``λ >= 0`` over the weights off their bounds,
    relative to the largest term, and the relative margin violation. The part of the residual
    that the rounding of E (``e_ulp``) accounts for is not counted: the smallest change of the
    free weights that moves E by ``e_ulp`` is ``e_ulp/|σ∇E|``, and it moves ``∇f = 2w`` by
    twice that."""
    m = w.shape[0]
    s = 1.0 if e[ie] >= 0 else -1.0
    active = abs(e[ie]) >= eps * (1.0 - 1e-9)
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
def _cholesky(a, n, low):
    """Cholesky of ``a[:n, :n] + τI`` into ``low`` with the smallest ``τ`` of ``0, 1e-8 d,
    4e-8 d, ...`` (``d`` the largest diagonal entry) that succeeds; returns ``τ`` (-1 on
    failure)."""
    d = 1e-300
    for i in range(n):
        d = max(d, abs(a[i, i]))
    tau = 0.0
    for _attempt in range(40):
        ok = True
        for j in range(n):
            s = a[j, j] + tau
            for c in range(j):
                s -= low[j, c] * low[j, c]
            if not s > 1e-14 * d:
                ok = False
                break
            ljj = math.sqrt(s)
            low[j, j] = ljj
            for i in range(j + 1, n):
                t = a[i, j]
                for c in range(j):
                    t -= low[i, c] * low[j, c]
                low[i, j] = t / ljj
        if ok:
            return tau
        tau = 1e-8 * d if tau == 0.0 else 4.0 * tau
    return -1.0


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
    _ker.hess_apply(p, g, e, kv, kmat, t1, t2)
    for i in range(m):
        t2[i] = hf[i] * t1[i] + lam * s * t2[i]
    for c in range(nf):
        i = idx[c]
        out[c] = t2[i] - (a[i] / a[piv] * t2[piv] if active else 0.0)


@_jit
def _direction(p, g, e, kv, kmat, hf, lam, s, piv, active, idx, nf, a, rg, d, vec, rmat,
               low):
    """The reduced Newton step ``d`` on the free set (``-R^{-1} rg``): dense data by the
    Cholesky of the formed ``R = Z^T H Z`` (made positive definite, :func:`_cholesky`);
    Riccati data by conjugate gradients on :func:`_hess_reduced`, stopped at negative
    curvature. Returns False on failure."""
    m = e.shape[0]
    if _ker.kind(p, m) == DENSE:
        hpp = hf[piv] + 2.0 * lam * s * kmat[piv, piv] * kv[piv] * e[piv]
        for c1 in range(nf):
            i = idx[c1]
            hip = lam * s * kmat[i, piv] * (kv[i] * e[piv] + e[i] * kv[piv])
            for c2 in range(c1 + 1):
                j = idx[c2]
                hij = lam * s * kmat[i, j] * (kv[i] * e[j] + e[i] * kv[j])
                if i == j:
                    hij += hf[i]
                if active:  # null-space form: the pivot follows the tangent a^T d = 0
                    hjp = lam * s * kmat[j, piv] * (kv[j] * e[piv] + e[j] * kv[piv])
                    ap = a[piv]
                    hij += (-hip * a[j] - a[i] * hjp) / ap + hpp * a[i] * a[j] / (ap * ap)
                rmat[c1, c2] = hij
                rmat[c2, c1] = hij
        if _cholesky(rmat, nf, low) < 0.0:
            return False
        for c in range(nf):
            d[c] = -rg[idx[c]]
        for i in range(nf):  # forward and back substitution
            t = d[i]
            for c in range(i):
                t -= low[i, c] * d[c]
            d[i] = t / low[i, i]
        for i in range(nf - 1, -1, -1):
            t = d[i]
            for c in range(i + 1, nf):
                t -= low[c, i] * d[c]
            d[i] = t / low[i, i]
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
    for c in range(nf):  # Jacobi preconditioner from the objective's curvature
        pre[c] = hf[idx[c]]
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
def _newton(p, z, w, lo, hi, r, ie, eps, coord, has, ws, maxit, tol, counts):
    """Newton's method on the margin (module docstring) from a restored point ``w`` (``e``,
    ``kv``, ``kmat`` of the workspace current at ``w``) to a local minimum. Returns
    ``(certified, λ, f, kkt)``; ``counts`` receives iterations and factorisations."""
    g, x, e, kv, kmat, et, kt, kmt, rmat, low, vec, idx, free = ws
    m = z.shape[0]
    grad, hf, a, rg, wt, d = vec[0], vec[1], vec[2], vec[3], vec[5], vec[6]
    nv = m - 1 if has else m  # position weights (possible pivots)
    if _ker.kind(p, m) != DENSE:  # a restoration leaves the Riccati factorisation behind
        counts[1] += 1
        _ker.factor(p, z, w, r, ie, g, x, e, kv, kmat)
    # the rounding of E: e = z - C u cancels the zero-input errors (the Riccati kind forms it
    # so), so |E| on the margin is known to about 64 ulp of max |z| (and 1e-10 of ε)
    zmax = 0.0
    for i in range(m):
        zmax = max(zmax, abs(z[i]))
    e_ulp = 64.0 * 2.220446049250313e-16 * zmax
    e_round = max(1e-10 * eps, e_ulp)
    f = _obj.objective(w, coord, has, grad, hf)
    kkt, lam_ls = _kkt(w, grad, e, kv, lo, hi, ie, eps, e_ulp)
    piv = ie
    small_steps = 0
    bound = 0.0
    for _it in range(maxit):
        counts[0] += 1
        s = 1.0 if e[ie] >= 0 else -1.0
        for i in range(m):
            a[i] = -s * e[i] * kv[i]  # s ∂E/∂w_i
        blocked = -1
        for _pass in range(2):
            # the pivot: a weight inside its box whose stationarity gives the margin a
            # multiplier of the right sign, λ = -(∂f/∂w)/(s ∂E/∂w) >= 0 (a position weight
            # that lowers s E when raised; q_v[N], whose charge can fall as it rises, either
            # way). Kept from step to step (one reduced problem) while its |s ∂E/∂w| stays
            # within a factor PIVOT_THRESHOLD of the steepest candidate's (threshold
            # pivoting: the null-space basis stays well conditioned); else the steepest
            best = 0.0
            arg = -1
            for i in range(nv):
                if i != blocked and lo[i] < w[i] < hi[i] and a[i] < best:
                    best = a[i]
                    arg = i
            if arg < 0 and has and lo[nv] < w[nv] < hi[nv] and grad[nv] * a[nv] < 0.0:
                best = a[nv]  # no position weight qualifies: q_v[N] (last resort)
                arg = nv
            keep = piv != blocked and (
                (lo[piv] < w[piv] < hi[piv] and abs(a[piv]) >= PIVOT_THRESHOLD * abs(best)
                 and (a[piv] < 0.0 if piv < nv else (arg == nv and grad[piv] * a[piv] < 0.0)))
                or (piv == ie and w[ie] <= lo[ie] and a[ie] < 0.0 and arg < 0))
            if not keep and arg >= 0:
                piv = arg
            active = (abs(e[ie]) >= eps - e_round and piv != blocked
                      and (a[piv] < 0.0 if piv < nv else grad[piv] * a[piv] < 0.0)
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
                free[i] = i != blocked and not ((w[i] <= lo[i] + eps_a and rg[i] > 0.0)
                                                or (w[i] >= hi[i] - eps_a and rg[i] < 0.0))
                if free[i] and not (active and i == piv):
                    idx[nf] = i
                    nf += 1
            if kkt <= tol:
                return True, lam_ls, f, kkt
            if not _direction(p, g, e, kv, kmat, hf, lam, s, piv, active, idx, nf, a, rg, wt,
                              vec, rmat, low):
                return kkt <= CERTIFIED_KKT and abs(e[ie]) <= eps * (1.0 + MARGIN_SLACK) + \
                    e_round, lam_ls, f, kkt
            for i in range(m):
                d[i] = 0.0 if free[i] else (-rg[i] / hf[i] if hf[i] > 0 else 0.0)
            dec = 0.0
            dp = 0.0
            if blocked >= 0:  # the former pivot moves onto the bound it was heading for
                d[blocked] = bound - w[blocked]
                dp -= a[blocked] * d[blocked]
            for c in range(nf):
                i = idx[c]
                d[i] = wt[c]
                dec += rg[i] * wt[c]
                dp -= a[i] * wt[c]
            if active:
                d[piv] = dp / a[piv]
            # the tangent step carries the pivot out of its box: hold it at that bound and
            # eliminate another weight (the ratio test of the elimination variable)
            if not (active and blocked < 0 and arg >= 0 and arg != piv):
                break
            if w[piv] + d[piv] > hi[piv]:
                bound = hi[piv]
            elif w[piv] + d[piv] < lo[piv]:
                bound = lo[piv]
            else:
                break
            blocked = piv
            piv = arg
        # a decrement at the rounding of f: the full step is the last correction of w (its
        # error is about the square root of the decrement), taken unless it raises f beyond
        # rounding; two such steps in a row end the run. On the margin f is known to its own
        # rounding plus λ times that of E (the restoration solves E = ±ε, and df/dε = -λ)
        f_round = 1e-14 * abs(f) + (abs(lam) * e_ulp if active else 0.0)
        tiny = -dec <= max(f_round, 1e-300)
        small_steps = small_steps + 1 if tiny else 0
        if small_steps > 2:
            break
        t = 1.0
        accepted = False
        for _ls in range(1 if tiny else 30):  # projected Armijo search, each trial restored
            for i in range(m):
                wt[i] = min(max(w[i] + t * d[i], lo[i]), hi[i])
            counts[1] += 1
            # (restored by a position weight first: their cost is monotone, the charge's not)
            if _ker.factor(p, z, wt, r, ie, g, x, et, kt, kmt) and _restore_any(
                    p, z, wt, lo, hi, r, ie, eps, g, x, et, kt, kmt, vec[4],
                    piv if piv < nv else ie, nv):
                ft = _obj.fvalue(wt, coord, has)
                if ft <= f + (f_round if tiny else 1e-4 * t * dec):
                    accepted = True
                    break
            t *= 0.5
        if not accepted:
            break
        for i in range(m):
            w[i] = wt[i]
            e[i] = et[i]
            kv[i] = kt[i]
        if _ker.kind(p, m) == DENSE:
            for i in range(m):
                for j in range(m):
                    kmat[i, j] = kmt[i, j]
        else:  # the rank-one restoration does not refresh the Riccati factorisation
            counts[1] += 1
            _ker.factor(p, z, w, r, ie, g, x, e, kv, kmat)
        f = _obj.objective(w, coord, has, grad, hf)
        kkt, lam_ls = _kkt(w, grad, e, kv, lo, hi, ie, eps, e_ulp)
    return (kkt <= CERTIFIED_KKT and abs(e[ie]) <= eps * (1.0 + MARGIN_SLACK) + e_round,
            lam_ls, f, kkt)


# ============================================================== one task


@_jit
def _starts(p, z, w0, lo, hi, r, ie, eps, coord, has, ws, maxit, tol, counts, wout, best):
    """Run the method from every start (module docstring) with bounds ``lo``/``hi``; the
    cheapest certified point goes into ``wout`` when cheaper than ``best[0]`` (then
    ``best = (f, λ, E, kkt, status)``). ``w0`` is scratch."""
    g, x, e, kv, kmat, et, kt, kmt, rmat, low, vec, idx, free = ws
    m = z.shape[0]
    zero = True  # q = 0 (every bound at 0) inside the margin costs nothing: optimal
    for i in range(m):
        zero = zero and lo[i] == 0.0
    if zero and abs(z[ie]) <= eps and (not has or _obj.charge(0.0, coord)[0] == 0.0):
        for i in range(m):
            wout[i] = 0.0
        best[0], best[1], best[2], best[3], best[4] = 0.0, 0.0, z[ie], 0.0, OPTIMAL
        return
    first = 0  # the earliest free step whose input reaches x_p[N] (P_jj > 0)
    while first < ie and not _pdiag(p, m, first) > 0.0:
        first += 1
    q1 = 0.0
    last = -1
    # the coordination term's own basins (eq. 24): local minima of q_v^2 + c(q_v) beyond a
    # local maximum from q_v = 0 (the signed reading's two sides of the kink at z_pL = 0, an
    # exact table's wiggles); Newton from q_v = 0 reaches the first basin by itself
    basins = np.empty(2)
    extra = _obj.basins(coord, lo[m - 1], hi[m - 1], basins) if has else 0
    for start in range(1 + len(WINDOWS) + extra):
        for i in range(m):
            w0[i] = min(max(0.0, lo[i]), hi[i])
        if start > len(WINDOWS):
            w0[m - 1] = basins[start - 1 - len(WINDOWS)]
        elif start > 0:  # a window start at a fraction of the way from `first` to N - 1
            jw = first + int(round(WINDOWS[start - 1] * (ie - 1 - first)))
            if not (q1 > 0.0) or jw >= ie or jw == last:
                continue
            last = jw
            w0[jw] = min(max(WINDOW_WEIGHT * q1, lo[jw]), hi[jw])
        counts[1] += 1
        ok = _ker.factor(p, z, w0, r, ie, g, x, e, kv, kmat)
        if ok:
            ok = _restore(p, z, w0, lo, hi, r, ie, eps, g, x, e, kv, kmat, vec[4], ie)
        if start == 0:
            q1 = w0[ie]  # the closed form's q_p[N] (eq. 20 with the tracking margin)
        if not ok:
            counts[1] += 1
            if not _phase_one(p, z, w0, lo, hi, r, ie, eps, ws, has):
                if best[4] == INFEASIBLE and abs(e[ie]) < abs(best[2]):
                    for i in range(m):
                        wout[i] = w0[i] if _pdiag(p, m, i) > 0.0 else 0.0
                    best[0], best[1], best[2], best[3], best[4] = (
                        _obj.fvalue(wout, coord, has), 0.0, e[ie], 0.0, INFEASIBLE)
                continue
        cert, lam, f, kkt = _newton(p, z, w0, lo, hi, r, ie, eps, coord, has, ws, maxit, tol,
                                    counts)
        status = OPTIMAL if cert else NOT_CONVERGED
        better = (status == OPTIMAL and (best[4] != OPTIMAL or f < best[0])) or (
            status == NOT_CONVERGED and best[4] != OPTIMAL
            and (best[4] != NOT_CONVERGED or f < best[0]))
        if better:
            for i in range(m):
                wout[i] = w0[i]
            best[0], best[1], best[2], best[3], best[4] = f, lam, e[ie], kkt, status


@_jit
def _pdiag(p, m, i):
    """``P_ii`` for either kind of data."""
    return p[i, i] if _ker.kind(p, m) == DENSE else p[1, i]


@_jit
def _solve_task(p, z, lo, hi, r, eps, ie, coord, has, ws, maxit, tol, counts, wout, w0):
    """The whole method for one task; the point goes into ``wout``. Returns
    ``(status, λ, f, E, kkt)``."""
    m = z.shape[0]
    best = np.array([np.inf, 0.0, np.inf, np.inf, float(INFEASIBLE)])
    for i in range(m):
        wout[i] = 0.0
    if has and coord[5] == ESTIMATE_CONSTRAINED:
        has_low, q1, has_high, q2 = _obj.constrained_set(coord, hi[m - 1])
        if not (has_low or has_high):
            return INFEASIBLE_ESTIMATE, 0.0, _obj.fvalue(wout, coord, has), z[ie], 0.0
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
def _execute(n, k, has, tc, p, z, rows, w, ws, u, xv, xp):
    """The executed plan of the lower layer for the weights ``w``: the residuals of eq. (9)
    (:func:`.kernel.factor`), the inputs ``u = C^T (w ⊙ e) / r``
    (:func:`bimanual.model.lq.attention_plan`; for Riccati data the backward-forward sweep)
    and the states of eq. (2) (:func:`bimanual.model.lq.rollout`): ``u`` (N-1,), ``xv``,
    ``xp`` (N-1,). The one execution of every plan: solves, rallies and the environment."""
    g, x, e, kv, kmat = ws[0], ws[1], ws[2], ws[3], ws[4]
    m = k + (1 if has else 0)
    _ker.factor(p, z, w, tc[1], k - 1, g, x, e, kv, kmat)
    if _ker.kind(p, m) == DENSE:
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
    rows = np.empty((m, n - 1)) if dense else np.empty((1, 1))
    p = np.empty((m, m)) if dense else np.empty((2, n + 1))
    z, lo, hi, wo, w0 = np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    coord = np.zeros(max(COORD_SIZE, EXACT_TABLE + opposing.shape[1] - COORD_SIZE))
    counts = np.zeros(2, dtype=np.int64)
    for i in range(lo_t, hi_t):
        tc = tasks[i]
        _asm.assemble(n, k, has, tc, opposing[i], rows, p, z, lo, hi, coord)
        counts[0] = 0
        counts[1] = 0
        st, lam, f, err, kkt = _solve_task(p, z, lo, hi, tc[1], tc[2], k - 1, coord, has, ws,
                                           maxit, tol, counts, wo, w0)
        _execute(n, k, has, tc, p, z, rows, wo, ws, out_u[i], out_v[i], out_x[i])
        for a in range(m):
            out_w[i, a] = wo[a]
        out_i[i, 0], out_i[i, 1], out_i[i, 2] = st, counts[0], counts[1]
        out_f[i, 0], out_f[i, 1], out_f[i, 2], out_f[i, 3] = lam, f, err, kkt
        out_f[i, 4] = _obj.reported(wo[m - 1], coord) if has else 0.0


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
    rows = np.empty((m, n - 1)) if dense else np.empty((1, 1))
    p = np.empty((m, m)) if dense else np.empty((2, n + 1))
    z, lo, hi = np.empty(m), np.empty(m), np.empty(m)
    coord = np.zeros(max(COORD_SIZE, EXACT_TABLE + oc.shape[0] - COORD_SIZE))
    _asm.assemble(n, k, has, tc, oc, rows, p, z, lo, hi, coord)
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
