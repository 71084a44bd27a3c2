r"""The upper-layer solver (paper §V-A): one interior-point method, written once per task.

Problem (eq. 10, and eq. 24 with the separable coordination term of :func:`objective`)

.. math:: \min_{0 \le w \le U} f(w) \quad \text{s.t.} \quad |E(w)| \le \varepsilon

where ``w`` holds the free attention weights (attention space, see :mod:`._kernel`): the
position weights ``q_p`` of the free steps and, for eq. (24), ``q_v[N]`` last.

Method (per task)
-----------------
* **Zero attention.** For eq. (10), ``w = 0`` is optimal when ``|z_N| <= ε``.
* **Start rule.** The feasible region "opens up to infinity" (paper §V-A): the smallest ``V``
  on a geometric grid with ``|E(V d)| < 0.9 ε`` (and ``V < U``), for two profiles ``d``
  (uniform, and halving away from the collision); the cheaper one wins. Candidates a norm
  bound proves infeasible are rejected without a linear solve. Where a profile's path is
  unusual (``E`` first moves away from the ball, or a grid step carries it across) a second
  start — the first entry into the band, or the one-step direction of eq. (20) at its
  closed form — is run too, and the cheaper certified optimum wins.
* **Phase I.** When the grid finds no start (only with a bound ``U``, or when no input
  reaches ``x_p[N]``): projected gradient descent of ``σE`` over the box from several starts;
  a point with ``σE < ε`` gives a strictly feasible start on the segment from ``0`` to it
  (bisection), otherwise the task is ``infeasible`` with the smallest ``|E|`` found.
* **Barrier.** Newton's method on
  ``f(w) - μ Σ[log w_i + log(U_i - w_i)] - μ[log(ε - E) + log(ε + E)]`` with the exact
  Hessian of ``E`` (or, with ``SolverOptions(barrier="primal-dual")``, the barrier terms'
  curvature from dual estimates of the bounds' and the margin's multipliers, IPOPT's update
  and safeguard); indefinite curvature by absolute eigenvalues of the Jacobi-scaled
  Hessian; fraction-to-the-boundary, a growth cap and Armijo backtracking (the paper's
  "adaptive step size"). ``μ`` falls by ``MU_FACTOR`` when centred, never below half the
  stage's gap target.
* **KKT-Newton.** After a coarse barrier stage, primal-dual active-set Newton on the KKT
  equations with the constraint written ``h = ε/(σE) - 1`` (either guess for its activity);
  if that does not certify, the barrier to the full tolerance and Newton again.
* **Coordination start (eq. 24).** The problem can have local minima on both sides of the
  ball: a second start from the tracking optimum (eq. 10 on the same rows), with ``q_v[N]``
  from a 1-D search, warm barrier; the cheaper certified point wins. Skipped with
  ``SolverOptions(coordination_starts=False)`` (the rally simulator's default) under the
  clamped estimate (the default reading); the other readings always run it.

Every routine is a plain Python function of arrays and scalars, compiled with numba
(``cache=True``); ``NUMBA_DISABLE_JIT=1`` runs the same source as Python, and
:func:`bimanual.attention.solver.python_twin` gives the same source as Python within one
process (used for a lone small
task while its entry point is not compiled). Work arrays are preallocated per batch chunk (no
allocation inside the iteration loops). One driver body, :func:`_solve_range`, serves single
tasks, batches and rallies; :func:`solve_serial` and :func:`solve_parallel` call it on one
thread or over chunks of tasks in parallel.

Status codes: :data:`OPTIMAL`, :data:`INFEASIBLE`, :data:`NOT_CONVERGED` (mapped to
:class:`bimanual.results.Status` in one place, :func:`bimanual.results.Status.from_code`).
"""

from __future__ import annotations

import math

import numpy as np

from .._codes import (
    COORD_SIZE,
    DENSE,
    ESTIMATE_CLAMPED,
    ESTIMATE_CONSTRAINED,
    ESTIMATE_EXACT,
    ESTIMATE_SIGNED,
    EXACT_TABLE,
    INFEASIBLE,
    INFEASIBLE_ESTIMATE,
    NOT_CONVERGED,
    OPPOSING_COLUMNS,
    OPTIMAL,
    PHASE_ONE_STARTS,
    PHASE_ONE_TRIES,
    RICCATI,
    RICCATI_THRESHOLD,
    TASK_COLUMNS,
)

try:
    _AS_PYTHON = bool(__bimanual_as_python__)  # type: ignore[name-defined]  # noqa: F821
except NameError:  # the normal import: compiled
    _AS_PYTHON = False

if _AS_PYTHON:
    def _jit(fn):
        return fn

    _jit_parallel = _jit
    prange = range
    _lq = __bimanual_lq__  # type: ignore[name-defined]  # noqa: F821
else:
    from numba import njit, prange

    from ..model import lq as _lq

    _jit = njit(cache=True, nogil=True, error_model="numpy")
    _jit_parallel = njit(cache=True, nogil=True, error_model="numpy", parallel=True)

__all__ = ["OPTIMAL", "INFEASIBLE", "NOT_CONVERGED", "solve_columns",
           "solve_attention_space", "objective_value", "TASK_COLUMNS", "OPPOSING_COLUMNS",
           "DENSE", "RICCATI", "RICCATI_THRESHOLD", "kernel_kind"]


# settings vector (see :func:`._codes.settings`)
_TOL, _COARSE, _MAXIT, _MUF, _CENT, _MU0, _MU0W, _ACT, _GAPT, _PD, _CST = range(11)



# ============================================================== dense kernel (eqs. 9, 11-16)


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
    for c in range(m - 1, -1, -1):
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
    """Solve ``a x = b`` for symmetric ``a`` into ``x`` (``low`` is scratch); False unless
    ``a`` is positive definite with every pivot above ``1e-12`` times the largest diagonal
    entry."""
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


@_jit
def _system(p, w, r, g):
    """``g = rI + P W`` (the matrix of eq. 9 in attention space)."""
    m = p.shape[0]
    for i in range(m):
        for j in range(m):
            g[i, j] = p[i, j] * w[j]
        g[i, i] += r


@_jit
def _ldl_factor(p, w, r, a):
    """``H = P + r W^{-1} = L D L^T`` into the lower triangle of ``a``. For ``w > 0`` ``H`` is
    positive definite (``P`` is a Gram matrix). Returns False (the caller then uses the
    pivoted LU of ``rI + PW``) unless every ``w_i`` is finite and above 1e-300 with ``r/w_i``
    finite, and every pivot is positive."""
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


@_jit
def _ldl_apply(a, x, k):
    """Solve ``L D L^T y = b`` in place for the first ``k`` columns of ``x``."""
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


@_jit
def _error_ldl(p, z, w, r, ie, g, x):
    """:func:`_error`, and whether ``g`` now holds the ``L D L^T`` factors of
    ``P + r W^{-1}`` (a dense task whose factorisation succeeded): then
    :func:`_error_terms_at` at the same ``w`` may skip refactoring (the same arithmetic)."""
    if _kind(p, z) == RICCATI:
        return _ric_error(p, z, w, r, ie, g), False
    for i in range(z.shape[0]):
        x[i, 0] = z[i]
    if _ldl_factor(p, w, r, g):
        _ldl_apply(g, x, 1)
        return r * x[ie, 0] / w[ie], True
    _system(p, w, r, g)
    if not _lu_inplace(g, x, 1):
        return np.nan, False
    return r * x[ie, 0], False


@_jit
def _error(p, z, w, r, ie, g, x):
    """``E(w) = r [(rI + PW)^{-1} z]_ie`` (eq. 11); NaN when the system is singular.

    For ``w > 0``, ``rI + PW = (P + r W^{-1}) W``: ``E = r y_ie / w_ie`` with
    ``(P + r W^{-1}) y = z`` (LDL^T). Otherwise the pivoted LU of ``rI + PW``. ``g`` (m, m)
    and ``x`` (m, >= 1) are scratch. A :data:`RICCATI` task: :func:`_ric_error`."""
    return _error_ldl(p, z, w, r, ie, g, x)[0]


@_jit
def _error_terms(p, z, w, r, ie, g, x, e, kmat, grad, hess):
    """``E``, ``dE/dw`` (into ``grad``), ``d2E/dw2`` (into ``hess``) and ok (see
    :mod:`._kernel`): with ``e = r (rI + PW)^{-1} z``, ``K = (rI + PW)^{-1} P`` and
    ``k = K e_N``, ``dE/dw_j = -e_j k_j`` and ``d2E/dw_i dw_j = K_ij (k_i e_j + e_i k_j)`` —
    the gradient of eq. (16) without ``Q_p^{-1}`` (reading note 8). A :data:`RICCATI`
    task: :func:`_ric_error_terms` (no ``hess``; Hessian-vector products by
    :func:`_ric_hvp`)."""
    return _error_terms_at(p, z, w, r, ie, g, x, e, kmat, grad, hess, False)


@_jit
def _error_terms_at(p, z, w, r, ie, g, x, e, kmat, grad, hess, factored):
    """:func:`_error_terms`; with ``factored`` the caller guarantees that ``g`` holds the
    ``L D L^T`` factors of ``P + r W^{-1}`` at this very ``w`` (the last
    :func:`_error_ldl` was at ``w`` and said so), and the factorisation is not repeated:
    the same operations on the same numbers, so the same result to the last bit."""
    if _kind(p, z) == RICCATI:
        return _ric_error_terms(p, z, w, r, ie, g, e, kmat, grad)
    m = z.shape[0]
    for i in range(m):
        x[i, 0] = z[i]
        for j in range(m):
            x[i, j + 1] = p[i, j]
    if factored or _ldl_factor(p, w, r, g):
        _ldl_apply(g, x, m + 1)
        ok = True
        for i in range(m):
            iw = 1.0 / w[i]
            e[i] = r * x[i, 0] * iw
            for j in range(m):
                x[i, j + 1] *= iw
    else:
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


# ============================================================== Riccati kernel (O(N))
#
# The same kernel quantities as :func:`_error` / :func:`_error_terms` from the backward
# Riccati recursion of :mod:`bimanual.model.lq` (``riccati_factor``, ``riccati_apply``): ``K y`` in
# ``O(N)``, so ``E``, ``dE/dw = -e ⊙ k`` and the Hessian-vector product
# ``(d2E/dw2) v = k ⊙ K(e ⊙ v) + e ⊙ K(k ⊙ v)`` cost ``O(N)`` each, never an ``m x m`` matrix.
#
# A task of this kind carries, in place of ``P``, the data array ``p`` (2, N+1):
# ``p[0, :5] = (a, b, N, k, velocity_row)`` with ``A = [[a, 0], [b, 1]]`` (eq. 1) and
# ``p[1, :m] = diag(P)`` (:func:`bimanual.model.lq.gram_diagonal`); the kind is read off the shape
# (:func:`_kind`: a dense ``P`` is ``m x m``, and ``N + 1 > m``). Its scratch ``g`` is
# (8, N+1): rows 0-2 the factorisation (gains ``L``, ``1/g_t``), 3 and 4 the sweep's scratch
# and inputs, 5-7 right-hand sides; ``k = K e_N`` is kept in row 0 of ``kmat`` (1, m).


@_jit
def kernel_kind(m, riccati_above):
    """The rule that picks the kernel kind of a task with ``m`` free attention weights:
    :data:`RICCATI` when ``m > riccati_above`` (normally :data:`RICCATI_THRESHOLD` = 60: the
    dense kernel costs ``O(m^3)`` per iteration, the Riccati one ``O(N)`` per product and
    ``O(N)`` memory), else :data:`DENSE`. Both kinds run the same method."""
    return RICCATI if m > riccati_above else DENSE


@_jit
def _kind(p, z):
    """:data:`DENSE` when ``p`` is the ``m x m`` Gram matrix, else :data:`RICCATI`."""
    return DENSE if p.shape[0] == z.shape[0] and p.shape[1] == z.shape[0] else RICCATI


@_jit
def _pdiag(p, z, i):
    """``P_ii`` for either kind."""
    return p[i, i] if _kind(p, z) == DENSE else p[1, i]


@_jit
def _ric_factor(p, r, w, g):
    _lq.riccati_factor(p[0, 0], p[0, 1], r, int(p[0, 2]), int(p[0, 3]), p[0, 4] > 0.0, w,
                       g[0], g[1], g[2])


@_jit
def _ric_apply(p, g, y, out):
    """``out = K y`` at the last :func:`_ric_factor` (``out`` may be ``y``)."""
    _lq.riccati_apply(p[0, 0], p[0, 1], int(p[0, 2]), int(p[0, 3]), p[0, 4] > 0.0, g[0],
                      g[1], g[2], y, g[3], g[4], out)


@_jit
def _ric_apply2(p, g, y, x):
    """``y <- K y`` and ``x <- K x`` in one pass (:func:`bimanual.model.lq.riccati_apply2`)."""
    _lq.riccati_apply2(p[0, 0], p[0, 1], int(p[0, 2]), int(p[0, 3]), p[0, 4] > 0.0, g[0],
                       g[1], g[2], y, x, g[3], g[4])


@_jit
def _ric_error(p, z, w, r, ie, g):
    """``E(w)`` by the Riccati kernel: ``e = z - K (w ⊙ z)``."""
    y = g[5]
    _ric_factor(p, r, w, g)
    for i in range(z.shape[0]):
        y[i] = w[i] * z[i]
    _ric_apply(p, g, y, y)
    return z[ie] - y[ie]


@_jit
def _ric_error_terms(p, z, w, r, ie, g, e, kmat, grad):
    """``E``, ``e``, ``k = K e_N`` (into ``kmat[0]``) and ``dE/dw = -e ⊙ k`` by the Riccati
    kernel; ok when all are finite. The factorisation stays in ``g`` for
    :func:`_ric_hvp`."""
    m = z.shape[0]
    y = g[5]
    kv = kmat[0]
    _ric_factor(p, r, w, g)
    for i in range(m):
        y[i] = w[i] * z[i]
        kv[i] = 0.0
    kv[ie] = 1.0
    _ric_apply2(p, g, y, kv)
    for i in range(m):
        e[i] = z[i] - y[i]
    ok = True
    for i in range(m):
        grad[i] = -e[i] * kv[i]
        if not np.isfinite(grad[i]):
            ok = False
    return e[ie], ok


@_jit
def _ric_hvp(p, z, g, e, kmat, v, out):
    """``out = (d2E/dw2) v = k ⊙ K(e ⊙ v) + e ⊙ K(k ⊙ v)`` at the last
    :func:`_ric_error_terms` point."""
    m = z.shape[0]
    t1, t2 = g[6], g[7]
    kv = kmat[0]
    for i in range(m):
        t1[i] = e[i] * v[i]
        t2[i] = kv[i] * v[i]
    _ric_apply2(p, g, t1, t2)
    for i in range(m):
        out[i] = kv[i] * t1[i] + e[i] * t2[i]


@_jit
def _hess_vec(p, z, g, e, kmat, d, c1, c2, ge, v, out):
    """``out = diag(d) v + c1 (d2E/dw2) v + c2 ∇E (∇E^T v)`` (Riccati kernel): the barrier
    Hessian of :func:`_barrier` and the free block of :func:`_newton`'s KKT matrix."""
    m = z.shape[0]
    _ric_hvp(p, z, g, e, kmat, v, out)
    s = 0.0
    for i in range(m):
        s += ge[i] * v[i]
    for i in range(m):
        out[i] = d[i] * v[i] + c1 * out[i] + c2 * ge[i] * s


@_jit
def _sm_prec(pre, dg, sm, x, out, m):
    """``out = (D + c_2 ∇E ∇E^T)^{-1} x`` by Sherman-Morrison (``dg = ∇E / D``,
    ``sm = c_2 / (1 + c_2 ∇E^T D^{-1} ∇E)``)."""
    s = 0.0
    for i in range(m):
        s += dg[i] * x[i]
    for i in range(m):
        out[i] = x[i] / pre[i] - dg[i] * (sm * s)


@_jit
def _pcg(p, z, g, e, kmat, d, c1, c2, ge, pre, dg, sm, grad, x, kv, maxit, rtol):
    """Preconditioned CG for the barrier Newton step ``H x = -grad`` (``H`` of
    :func:`_hess_vec`, preconditioner diagonal + the rank-one barrier term by
    Sherman-Morrison: the rank-one term grows like ``1/μ`` near the constraint and defeats a
    Jacobi-only CG). On a direction of non-positive curvature the step along it uses
    ``|p^T H p|`` and CG continues (the absolute-value modification of the dense method on
    the Krylov directions); a direction of zero curvature stops it (the preconditioned
    steepest-descent direction if it is the first). Returns the CG iterations."""
    m = z.shape[0]
    res, zr, pv, hp = kv[3], kv[4], kv[5], kv[6]
    r0 = 0.0
    for i in range(m):
        x[i] = 0.0
        res[i] = -grad[i]
        r0 += res[i] * res[i]
    r0 = math.sqrt(r0)
    if r0 == 0.0:
        return 0
    _sm_prec(pre, dg, sm, res, zr, m)
    rz = 0.0
    for i in range(m):
        pv[i] = zr[i]
        rz += res[i] * zr[i]
    for it in range(maxit):
        _hess_vec(p, z, g, e, kmat, d, c1, c2, ge, pv, hp)
        curv = 0.0
        scale = 0.0
        for i in range(m):
            curv += pv[i] * hp[i]
            scale += abs(pv[i] * hp[i])
        sgn = 1.0
        if not curv > 0.0:
            if not abs(curv) > 1e-14 * scale:
                if it == 0:
                    for i in range(m):
                        x[i] = zr[i]
                return it + 1
            curv = -curv
            sgn = -1.0
        alpha = rz / curv
        rn = 0.0
        for i in range(m):
            x[i] += alpha * pv[i]
            res[i] -= sgn * alpha * hp[i]
            rn += res[i] * res[i]
        if math.sqrt(rn) <= rtol * r0:
            return it + 1
        _sm_prec(pre, dg, sm, res, zr, m)
        rz_new = 0.0
        for i in range(m):
            rz_new += res[i] * zr[i]
        beta = rz_new / rz
        for i in range(m):
            pv[i] = zr[i] + beta * pv[i]
        rz = rz_new
    return maxit


@_jit
def _kkt_apply(p, z, g, e, kmat, hf, c1, c2, ge, gh, free, active, x, out, t):
    """The reduced KKT matrix of :func:`_newton` times ``x`` (m+1,) (Riccati kernel):
    identity rows for the held entries, ``[[H_ff, -∇h_f], [-∇h_f^T, 0]]`` on the free ones
    and the multiplier (identity for the multiplier when the constraint is inactive)."""
    m = z.shape[0]
    for i in range(m):
        t[i] = x[i] if free[i] else 0.0
    _hess_vec(p, z, g, e, kmat, hf, c1, c2, ge, t, out)
    s = 0.0
    for i in range(m):
        if free[i]:
            if active:
                out[i] -= gh[i] * x[m]
                s -= gh[i] * x[i]
        else:
            out[i] = x[i]
    out[m] = s if active else x[m]


@_jit
def _minres(p, z, g, e, kmat, hf, c1, c2, ge, gh, free, active, b, pre, x, kv, maxit,
            rtol):
    """Preconditioned MINRES (Paige & Saunders 1975, the recurrences of SciPy's ``minres``)
    for the symmetric indefinite system :func:`_kkt_apply` ``x = b`` (m+1,), diagonal
    preconditioner ``pre`` (> 0); stops at ``‖r‖_{M^{-1}} <= rtol ‖b‖_{M^{-1}}``. Returns
    False if not finite."""
    n1 = z.shape[0] + 1
    r1, r2, y, v, w, w1, w2, av, t = kv[0], kv[1], kv[2], kv[3], kv[4], kv[5], kv[6], \
        kv[7], kv[9]
    beta1 = 0.0
    for i in range(n1):
        x[i] = 0.0
        r1[i] = b[i]
        r2[i] = b[i]
        y[i] = b[i] / pre[i]
        beta1 += b[i] * y[i]
        w[i] = 0.0
        w2[i] = 0.0
    if not beta1 > 0.0:
        return np.isfinite(beta1)
    beta1 = math.sqrt(beta1)
    oldb, beta, dbar, epsln, phibar = 0.0, beta1, 0.0, 0.0, beta1
    cs, sn = -1.0, 0.0
    for itn in range(maxit):
        s = 1.0 / beta
        for i in range(n1):
            v[i] = s * y[i]
        _kkt_apply(p, z, g, e, kmat, hf, c1, c2, ge, gh, free, active, v, av, t)
        if itn >= 1:
            f = beta / oldb
            for i in range(n1):
                av[i] -= f * r1[i]
        alfa = 0.0
        for i in range(n1):
            alfa += v[i] * av[i]
        f = alfa / beta
        bb = 0.0
        for i in range(n1):
            av[i] -= f * r2[i]
            r1[i] = r2[i]
            r2[i] = av[i]
            y[i] = av[i] / pre[i]
            bb += r2[i] * y[i]
        oldb = beta
        if not bb >= 0.0:
            return False
        beta = math.sqrt(bb)
        oldeps = epsln
        delta = cs * dbar + sn * alfa
        gbar = sn * dbar - cs * alfa
        epsln = sn * beta
        dbar = -cs * beta
        gamma = max(math.sqrt(gbar * gbar + beta * beta), 2.2e-16)
        cs = gbar / gamma
        sn = beta / gamma
        phi = cs * phibar
        phibar = sn * phibar
        inv = 1.0 / gamma
        for i in range(n1):
            w1[i] = w2[i]
            w2[i] = w[i]
            w[i] = (v[i] - oldeps * w1[i] - delta * w2[i]) * inv
            x[i] += phi * w[i]
        if not np.isfinite(phibar):
            return False
        if phibar <= rtol * beta1 or beta == 0.0:
            break
    return True


# ============================================================== objective (eqs. 10, 19-24)


@_jit
def _estimate(qv, coord):
    r"""``\hat q_{pL}`` of eq. (20) and its first two derivatives in ``q_v = q_vR[N]``.

    .. math:: μ = \frac{q_v}{γ_R + q_v},\quad z_{pL} = α + βμ,\quad
              \hat q_{pL} = γ_L(|z_{pL}|/ε_c - 1)

    clamped at 0 (reading note 3) unless ``coord[5]`` is :data:`ESTIMATE_SIGNED`. The
    constrained reading (:data:`ESTIMATE_CONSTRAINED`) evaluates it clamped: on its feasible
    set (:func:`_solve_constrained`) the raw value is ``>= 0``, so clamped = raw there."""
    gl, gr, al, be, mc = coord[0], coord[1], coord[2], coord[3], coord[4]
    mu = qv / (gr + qv)  # eq. (19)
    dmu = gr / (gr + qv) ** 2
    d2mu = -2.0 * gr / (gr + qv) ** 3
    zl = al + be * mu
    raw = gl * (abs(zl) / mc - 1.0)  # eq. (20)
    if raw > 0 or coord[5] == ESTIMATE_SIGNED:
        sg = 1.0 if zl > 0 else (-1.0 if zl < 0 else 0.0)
        dq = gl * sg * be / mc
        return raw, dq * dmu, dq * d2mu
    return 0.0, 0.0, 0.0


@_jit
def _curve(mu, coord):
    r"""The exact reading's ``J*_L(μ)`` and its first two derivatives in ``μ``: the C¹ cubic
    Hermite curve through the table of ``coord`` (:data:`EXACT_TABLE`: knots ``μ_j``, values
    ``J_j`` and slopes ``J'_j``, the slopes from the envelope theorem,
    :func:`bimanual.attention.exact.table_rows`). Beyond the last knot the last piece is
    extended; the value is floored at 0 (``J*_L >= 0``; the dead band's edges are knots, so
    no piece next to a zero stretch overshoots it by more than the interpolation error)."""
    t0 = EXACT_TABLE
    kn = int(coord[t0])
    if kn < 2:
        return 0.0, 0.0, 0.0
    j = 0
    while j < kn - 2 and mu > coord[t0 + 2 + j]:
        j += 1
    m0, m1 = coord[t0 + 1 + j], coord[t0 + 2 + j]
    hh = m1 - m0
    c0, c1 = coord[t0 + 1 + kn + j], coord[t0 + 2 + kn + j]
    s0, s1 = hh * coord[t0 + 1 + 2 * kn + j], hh * coord[t0 + 2 + 2 * kn + j]
    t = (mu - m0) / hh
    t2 = t * t
    t3 = t2 * t
    val = (2 * t3 - 3 * t2 + 1) * c0 + (t3 - 2 * t2 + t) * s0 + (3 * t2 - 2 * t3) * c1 \
        + (t3 - t2) * s1
    if val <= 0.0:
        return 0.0, 0.0, 0.0
    d1 = ((6 * t2 - 6 * t) * (c0 - c1) + (3 * t2 - 4 * t + 1) * s0 + (3 * t2 - 2 * t) * s1) / hh
    d2 = ((12 * t - 6) * (c0 - c1) + (6 * t - 4) * s0 + (6 * t - 2) * s1) / (hh * hh)
    return val, d1, d2


@_jit
def _charge(qv, coord):
    r"""The coordination term of eq. (24) in ``q_v = q_vR[N]`` and its first two derivatives:
    ``\hat q_{pL}^2`` of :func:`_estimate` under the paper's readings, ``J*_L(μ(q_v))`` of
    :func:`_curve` under the exact one (:data:`ESTIMATE_EXACT`, ``μ`` of eq. 19)."""
    if coord[5] == ESTIMATE_EXACT:
        gr = coord[1]
        mu = qv / (gr + qv)  # eq. (19)
        dmu = gr / (gr + qv) ** 2
        d2mu = -2.0 * gr / (gr + qv) ** 3
        c, d1, d2 = _curve(mu, coord)
        return c, d1 * dmu, d2 * dmu * dmu + d1 * d2mu
    qhat, d1, d2 = _estimate(qv, coord)
    return qhat * qhat, 2.0 * qhat * d1, 2.0 * d1 * d1 + 2.0 * qhat * d2


@_jit
def _reported(qv, coord):
    """The ``estimate`` output at ``q_v``: ``\\hat q`` of eq. (20), or under the exact reading
    ``sqrt(J*_L)`` (so that its square is the charge, as for the other readings)."""
    if coord[5] == ESTIMATE_EXACT:
        return math.sqrt(_charge(qv, coord)[0])
    return _estimate(qv, coord)[0]


@_jit
def _objective(w, coord, has, g, h):
    """``f(w) = Σ w_i^2 (+ \\hat q_{pL}(w_v)^2)``; ``∇f`` into ``g``, ``diag ∇²f`` into ``h``.

    With coordination the last weight is ``q_v[N] - q_0`` where ``q_0`` is the offset of
    :func:`_offset` (0 except in the upper branch of the constrained reading)."""
    m = w.shape[0]
    f = 0.0
    for i in range(m):
        f += w[i] * w[i]
        g[i] = 2.0 * w[i]
        h[i] = 2.0
    if has:
        off = _offset(coord)
        qv = w[m - 1] + off
        if off != 0.0:
            f += off * (qv + w[m - 1])  # (w + q_0)^2 - w^2
            g[m - 1] = 2.0 * qv
        c, d1, d2 = _charge(qv, coord)
        f += c
        g[m - 1] += d1
        h[m - 1] += d2
    return f


@_jit
def _offset(coord):
    """``q_0``: the offset of ``q_v[N]`` in ``coord[COORD_SIZE]`` when the vector has that
    entry (the upper branch of the constrained reading, :func:`_solve_constrained`), else 0."""
    return coord[COORD_SIZE] if coord.shape[0] > COORD_SIZE else 0.0


@_jit
def objective_value(w, coord, has):
    """``f(w)`` alone (allocates its scratch; not for inner loops)."""
    m = w.shape[0]
    return _objective(w, coord, has, np.empty(m), np.empty(m))


# ============================================================== workspace


# per-chunk work arrays (allocated once per chunk of tasks, reused by every task)
_G, _XK, _X1, _E, _KM, _GE, _HE, _GF, _HF, _GR, _HS0, _DSC, _HS, _GS, _LOW, _Y, _ST, \
    _WN, _G2, _H2, _JAC, _RHS, _LG, _GH, _HH, _WFIX, _MOVE, _WA, _WNT, _FREE, _BF, \
    _TP, _TZ, _TU, _TC, _TW0, _TWA, _TWT, _TW0B, _TWB, _TWO, _PW, _KV, _PH, _WA2, _ZL, _ZU, \
    _YD = range(48)


@_jit
def _workspace(m, n, kind):
    """Work arrays for tasks of ``m`` weights and horizon ``n`` of the given kernel kind: a
    :data:`RICCATI` workspace has no ``m x m`` array (``O(N)`` memory)."""
    n1 = m + 1
    dense = kind == DENSE
    mm = m if dense else 1
    gr = m if dense else 8
    gc = m if dense else n + 1
    km = m if dense else 1
    tp = m if dense else 2
    return (np.empty((gr, gc)), np.empty((mm, mm + 1)), np.empty((m, 1)), np.empty(m),
            np.empty((km, m)), np.empty(m), np.empty((mm, mm)), np.empty(m), np.empty(m),
            np.empty(m), np.empty((mm, mm)), np.empty(m), np.empty((mm, mm)), np.empty(m),
            np.empty((mm, mm)), np.empty(m), np.empty(m), np.empty(m), np.empty(m),
            np.empty(m), np.empty((mm + 1, mm + 1)), np.empty((n1, 1)), np.empty(m),
            np.empty(m), np.empty((mm, mm)), np.empty(m), np.empty(m), np.empty(m),
            np.empty(m), np.empty(m, dtype=np.bool_), np.empty(2),
            np.empty((tp, gc)), np.empty(m), np.empty(m),
            np.empty(COORD_SIZE), np.empty(m), np.empty(m), np.empty(m), np.empty(m),
            np.empty(m), np.empty(m), np.empty(m), np.empty((14, n1)),
            np.empty((PHASE_ONE_STARTS, m)), np.empty(m), np.empty(m), np.empty(m),
            np.empty(2))


# ============================================================== barrier


@_jit
def _log_terms(w, u, err, eps):
    """``Σ log w_i + Σ log(u_i - w_i) + log(ε - E) + log(ε + E)``, NaN outside the interior;
    one log per ~1e100 of range."""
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
def _n_barrier(u):
    nb = u.shape[0] + 2
    for i in range(u.shape[0]):
        if np.isfinite(u[i]):
            nb += 1
    return nb


@_jit
def _e_rounding(z):
    """``E``'s rounding level, ``64 ulp(max |z|)``: ``E = z_N - (C u)_N`` cannot be
    computed more exactly (reached only at extreme scales, e.g. a paddle at 1e5 m/step)."""
    zmax = 0.0
    for i in range(z.shape[0]):
        zmax = max(zmax, abs(z[i]))
    return 64.0 * 2.2e-16 * zmax


@_jit
def _ric_newton_step(p, z, r, u, w, mu, dlo, dhi, c1, c2, gf, hf, ge, g, e, kmat, grad,
                     step, kv, pd, zl, zu):
    """The barrier gradient (into ``grad``) and Newton step (into ``step``) of
    :func:`_barrier` for a :data:`RICCATI` task: the barrier Hessian
    ``diag(f'' + μ/w^2 + μ/(U-w)^2) + c_1 ∇²E + c_2 ∇E ∇E^T`` (with ``pd``, primal-dual:
    ``z_L/w + z_U/(U-w)`` in place of the ``μ/s²`` terms) is applied, never formed, in
    :func:`_pcg` (relative residual 1e-10, at most ``max(2m, 50)`` iterations); the diagonal
    of the preconditioner replaces ``K_ii`` (not available in ``O(N)``) by its bound
    ``min(P_ii / r, 1 / w_i)``. If the result is not a descent direction, the
    preconditioned steepest-descent direction. False when the data are not finite."""
    m = z.shape[0]
    d, pre, dg = kv[0], kv[1], kv[2]
    kvec = kmat[0]
    sdg = 0.0
    for i in range(m):
        gap = u[i] - w[i] if np.isfinite(u[i]) else np.inf
        grad[i] = gf[i] - mu * (1.0 / w[i] - 1.0 / gap) + mu * ge[i] * (1.0 / dlo - 1.0 / dhi)
        if pd:
            d[i] = hf[i] + zl[i] / w[i] + zu[i] / gap
        else:
            d[i] = hf[i] + mu * (1.0 / w[i] ** 2 + 1.0 / gap**2)
        kii = min(_pdiag(p, z, i) / r, 1.0 / max(w[i], 1e-300))
        pre[i] = max(abs(d[i]) + abs(2.0 * c1 * kvec[i] * e[i]) * kii, 1e-300)
        dg[i] = ge[i] / pre[i]
        sdg += ge[i] * dg[i]
        if not (np.isfinite(grad[i]) and np.isfinite(pre[i])):
            return False
    sm = c2 / (1.0 + c2 * sdg)
    if not np.isfinite(sm):
        return False
    _pcg(p, z, g, e, kmat, d, c1, c2, ge, pre, dg, sm, grad, step, kv, max(2 * m, 50), 1e-10)
    slope = 0.0
    for i in range(m):
        slope += grad[i] * step[i]
    if not slope < 0.0:  # not a descent direction: preconditioned steepest descent
        _sm_prec(pre, dg, sm, grad, step, m)
        for i in range(m):
            step[i] = -step[i]
    return True


#: barrier steps without the Newton decrement halving after which the coarse barrier stage
#: of the :data:`RICCATI` kernel hands a decrement below :data:`BARRIER_STALL` ``· f`` to
#: KKT-Newton (see :func:`_barrier`)
BARRIER_FLAT = 6

#: the largest Newton decrement, relative to the objective ``f``, of a stalled coarse stage
#: that :func:`_barrier` hands to KKT-Newton (with :data:`BARRIER_FLAT`). The stall seen on
#: long horizons: at a fixed μ the decrement stays near ``3μ``, each full Newton step moves
#: the weights by under 1 % along the same direction as the step before (cosine 1.0000), and
#: the stage crawls into the iteration cap (the bench's ``wrong-way`` flight at N = 200-500:
#: 306 iterations, ``f`` about 5x the decrement). A threshold of ``1e-3`` lets that stall run
#: on; 0.5 with ``BARRIER_FLAT`` 6 keeps every optimum and status of the long-horizon task
#: sets (``benchmarks/random_long_horizons.py``, ``bimanual.bench.suite.horizon_families``)
#: and takes a third fewer iterations on most of them; lower thresholds or fewer flat steps
#: made a large-``|z|`` task worse (``benchmarks/README.md``)
BARRIER_STALL = 0.5


#: the primal-dual barrier (``SolverOptions(barrier="primal-dual")``) keeps each dual
#: estimate at most KAPPA times its central value ``μ/s`` (``s`` its slack; IPOPT's
#: ``κ_Σ``, Wächter & Biegler, Math. Program. 106, 2006, eq. 16) and at least ``1/KAPPA`` of
#: it, or the central value itself for the :data:`RICCATI` kernel: with IPOPT's floor there
#: the inexact CG steps of a long horizon at a tiny optimum ran against the margin
#: (``benchmarks/large_horizons.py``, ``refined`` at N = 300: 239 iterations for 57 with the
#: primal barrier)
KAPPA = 1e10


@_jit
def _dual_safeguard(w, u, dlo, dhi, mu, lo, zl, zu, y):
    """Clip the duals of :func:`_barrier` (``zl``, ``zu`` of ``w >= 0`` and ``w <= U``; ``y``
    of ``ε - E >= 0`` and ``ε + E >= 0``) into ``[lo μ/s, κ μ/s]`` (:data:`KAPPA`), ``s``
    each one's slack at the present point."""
    for i in range(w.shape[0]):
        zl[i] = min(max(zl[i], lo * mu / w[i]), KAPPA * mu / w[i])
        if np.isfinite(u[i]):
            s = u[i] - w[i]
            zu[i] = min(max(zu[i], lo * mu / s), KAPPA * mu / s)
    y[0] = min(max(y[0], lo * mu / dlo), KAPPA * mu / dlo)
    y[1] = min(max(y[1], lo * mu / dhi), KAPPA * mu / dhi)


@_jit
def _comp_step(z, s, ds, mu):
    """Newton step of a dual ``z`` for the linearised complementarity ``z s = μ`` of its
    slack ``s`` moving by ``ds``: ``μ/s - z - (z/s) ds``."""
    return mu / s - z - z / s * ds


@_jit
def _ftb(t, z, dz):
    """``t`` cut so that ``z + t dz`` keeps 0.5 % of ``z`` (fraction to the boundary)."""
    return min(t, -0.995 * z / dz) if dz < 0.0 else t


@_jit
def _dual_step(w, u, step, dlo, dhi, ge, mu, zl, zu, y):
    """The duals' Newton step for the primal direction ``step`` (:func:`_comp_step` of each
    slack: ``Δs`` = ``step`` for ``w``, ``-step`` for ``U - w``, ``∓∇E·step`` for ``ε ∓ E``),
    taken with its own fraction to the boundary (0.995), as IPOPT's dual step (Wächter &
    Biegler 2006, eq. 15)."""
    m = w.shape[0]
    sge = 0.0
    for i in range(m):
        sge += ge[i] * step[i]
    dyl = _comp_step(y[0], dlo, -sge, mu)
    dyh = _comp_step(y[1], dhi, sge, mu)
    td = _ftb(_ftb(1.0, y[0], dyl), y[1], dyh)
    for i in range(m):
        td = _ftb(td, zl[i], _comp_step(zl[i], w[i], step[i], mu))
        if np.isfinite(u[i]):
            td = _ftb(td, zu[i], _comp_step(zu[i], u[i] - w[i], -step[i], mu))
    for i in range(m):
        zl[i] += td * _comp_step(zl[i], w[i], step[i], mu)
        if np.isfinite(u[i]):
            zu[i] += td * _comp_step(zu[i], u[i] - w[i], -step[i], mu)
    y[0] += td * dyl
    y[1] += td * dyh


@_jit
def _barrier(p, z, r, eps, u, ie, coord, has, w, mu, tol, cfg, ws, hist, hcount):
    """One task along the central path, ``w`` updated in place; returns (mu, iterations).
    With ``hist.shape[0] > 0`` every iterate is appended to ``hist`` (``hcount[0]`` rows)."""
    m = w.shape[0]
    kind = _kind(p, z)
    nb = _n_barrier(u)
    max_iter = int(cfg[_MAXIT])
    gf, hf, ge, he = ws[_GF], ws[_HF], ws[_GE], ws[_HE]
    grad, hess, dsc, hs, gs = ws[_GR], ws[_HS0], ws[_DSC], ws[_HS], ws[_GS]
    y, step, wn = ws[_Y], ws[_ST], ws[_WN]
    g0, xk, e0, km, g2, h2, x1, low = (ws[_G], ws[_XK], ws[_E], ws[_KM], ws[_G2], ws[_H2],
                                       ws[_X1], ws[_LOW])
    stalls = 0
    it = 0
    dec_best = np.inf  # smallest Newton decrement of the present μ (halving resets ``flat``)
    flat = 0
    # the stall exit below hands the point to KKT-Newton, whose E is only as exact as its
    # rounding (~64 ulp(max|z|), see :func:`_newton`): only where that is below 1e-12 ε (at
    # extreme scales, e.g. a paddle at 1e5 m/step, the barrier's interior point keeps the
    # margin with room to spare, and Newton's boundary point overshot it by 7e-9)
    may_exit = kind == RICCATI and tol > cfg[_TOL] and _e_rounding(z) <= 1e-12 * eps
    have_logs = False
    logs = 0.0
    logs_n = 0.0
    # ``g0`` holds the factors at ``w`` (the accepted trial point's, see the line search)
    factored = False
    fac_n = False
    # primal-dual steps (``SolverOptions.barrier``; see the Newton step below); the duals
    # start at their central values μ/s, so the first step is the primal barrier's
    pd = cfg[_PD] > 0.0
    dual_floor = 1.0 if kind == RICCATI else 1.0 / KAPPA  # see KAPPA
    zl, zu, yd = ws[_ZL], ws[_ZU], ws[_YD]
    if pd:
        for i in range(m):
            zl[i] = mu / w[i]
            zu[i] = mu / (u[i] - w[i]) if np.isfinite(u[i]) else 0.0
        yd[0] = -1.0  # set from the first E below
    for _ in range(max_iter):
        if hist.shape[0] > 0 and hcount[0] < hist.shape[0]:
            for i in range(m):
                hist[hcount[0], i] = w[i]
            hcount[0] += 1
        f = _objective(w, coord, has, gf, hf)
        err, ok = _error_terms_at(p, z, w, r, ie, g0, xk, e0, km, ge, he, factored)
        factored = False
        if not ok or not np.isfinite(err):
            break
        dlo = eps - err
        dhi = eps + err
        if pd:
            # the curvature of the barrier terms from the duals: ``z/s`` in place of the
            # primal barrier's ``μ/s²``, the margin's multiplier ``y_lo - y_hi`` on ∇²E.
            # After a reduction of μ the duals still carry the old μ, so the steps do not
            # overshoot to the new central path and crawl back along the margin (a third
            # fewer barrier iterations; but on non-convex tasks the path can reach another
            # local optimum than the primal barrier's: ``benchmarks/README.md``)
            if yd[0] < 0.0:
                yd[0] = mu / dlo
                yd[1] = mu / dhi
            _dual_safeguard(w, u, dlo, dhi, mu, dual_floor, zl, zu, yd)
            c1 = yd[0] - yd[1]
            c2 = yd[0] / dlo + yd[1] / dhi
        else:
            c1 = mu * (1.0 / dlo - 1.0 / dhi)
            c2 = mu * (1.0 / dlo**2 + 1.0 / dhi**2)
        if kind == RICCATI:  # the Newton step by PCG with O(N) Hessian-vector products
            if not _ric_newton_step(p, z, r, u, w, mu, dlo, dhi, c1, c2, gf, hf, ge, g0, e0,
                                    km, grad, step, ws[_KV], pd, zl, zu):
                break
        else:
            for i in range(m):
                gap = u[i] - w[i] if np.isfinite(u[i]) else np.inf
                grad[i] = gf[i] - mu * (1.0 / w[i] - 1.0 / gap) + mu * ge[i] * (
                    1.0 / dlo - 1.0 / dhi)
                for j in range(m):
                    hess[i, j] = c1 * he[i, j] + c2 * ge[i] * ge[j]
                if pd:
                    hess[i, i] += hf[i] + zl[i] / w[i] + zu[i] / gap
                else:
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
            if _cholesky_solve(hs, gs, low, y):  # positive definite: the plain Newton step
                for i in range(m):
                    step[i] = -y[i] * dsc[i]
            else:  # indefinite: absolute eigenvalues of the scaled Hessian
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
        if dec < 0.5 * dec_best:
            dec_best = dec
            flat = 0
        else:
            flat += 1
        centred = dec <= cfg[_CENT] * mu
        if centred and nb * mu <= tol * max(f, 1e-300):
            break
        if may_exit and flat >= BARRIER_FLAT and dec <= BARRIER_STALL * abs(f):
            # the coarse stage of the O(N) kernel, stalled: the decrement has not halved for
            # BARRIER_FLAT steps (inexact CG steps; a long horizon at a tiny optimum stalled
            # at ~10x μ, or full steps crawling at ~3μ, see BARRIER_STALL, and ran to the
            # iteration cap). Hand the point to KKT-Newton now; if
            # that does not certify, the full-tolerance stage (no such exit) goes on from
            # here as before. (Counting the stall as centred instead lost the certificate
            # on 4 of 150 random large-|z| tasks. The dense kernel has no such exit, so its
            # N <= 60 optima stay bit for bit; it can crawl the same way at N = 300.)
            break
        if stalls >= 3:
            break
        mu_ls = mu
        if centred:  # never below half the stage's gap target
            mu = max(mu * cfg[_MUF], cfg[_GAPT] * tol * max(f, 1e-300) / nb)
            dec_best = np.inf
            flat = 0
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
                fn = _objective(wn, coord, has, g2, h2)
                en, fac_n = _error_ldl(p, z, wn, r, ie, g0, x1)
                if abs(en) < eps:
                    logs_n = _log_terms(wn, u, en, eps)
                    phin = _barrier_value(fn, logs_n, mu_ls)
                    if phin <= phi0 - 1e-4 * t * dec:
                        accepted = True
                        break
            t *= 0.5
        if accepted:
            if pd:
                _dual_step(w, u, step, dlo, dhi, ge, mu_ls, zl, zu, yd)
            for i in range(m):
                w[i] = wn[i]
            logs = logs_n
            have_logs = True
            stalls = 0
            factored = fac_n  # the last trial factored is the accepted point
        else:
            stalls += 1
            mu *= 0.1
    return mu, it


# ============================================================== KKT-Newton


@_jit
def _ric_kkt_step(p, z, w, hf, ge, gh, lg, hdg, free, wfix, move, active, nu, a1, a2, h, g,
                  e, kmat, rhs, kv):
    """The Newton step of :func:`_newton` for a :data:`RICCATI` task (into ``rhs[:, 0]``):
    the same reduced KKT system (held entries moved to their bound, free block
    ``diag(f'') - ν ∇²h``, the constraint row if active) solved by :func:`_minres` with
    :func:`_kkt_apply` products and a diagonal preconditioner (the free block's diagonal with
    ``K_ii`` by its bound, and ``Σ ∇h_i^2 / D_i`` for the multiplier). False if not
    finite."""
    m = z.shape[0]
    pre, b, x = kv[8], kv[11], kv[12]
    c1 = nu * a1
    c2 = -nu * a2
    for i in range(m):
        move[i] = 0.0 if free[i] else wfix[i] - w[i]
    _hess_vec(p, z, g, e, kmat, hf, c1, c2, ge, move, b)  # the free rows of H move
    sg = 0.0
    c = h
    for i in range(m):
        c += gh[i] * move[i]
        if free[i]:
            b[i] = -lg[i] - b[i]
            pre[i] = max(abs(hf[i] - nu * hdg[i]), 1e-12 * hf[i], 1e-300)
            sg += gh[i] * gh[i] / pre[i]
        else:
            b[i] = move[i]
            pre[i] = 1.0
    b[m] = c if active else 0.0
    pre[m] = max(sg, 1e-300) if active else 1.0
    n1 = m + 1
    ok = _minres(p, z, g, e, kmat, hf, c1, c2, ge, gh, free, active, b, pre, x, kv,
                 max(4 * n1, 100), 1e-13)
    for i in range(m):  # the held entries exactly at their bound (identity rows)
        rhs[i, 0] = x[i] if free[i] else move[i]
    rhs[m, 0] = x[m] if active else 0.0
    return ok


#: relative KKT residual below which a KKT-Newton iteration whose residual has stopped
#: falling counts as converged (it is then rounding; the certificate asks for 1e-6)
STILL_RESIDUAL = 1e-9


@_jit
def _newton(p, z, r, eps, u, ie, coord, has, w0, active, sigma, max_iter, tol, ws, factored):
    """Primal-dual active-set Newton on the KKT equations of
    ``min f  s.t.  h(w) = ε/(σE) - 1 >= 0, 0 <= w <= U`` from ``w0`` (the constraint active
    or not); an entry is held at a bound when the bound-constrained Newton predictor lies
    beyond it (Hintermüller, Ito & Kunisch, SIAM J. Optim. 13, 2002). ``h`` is affine in
    ``q_p[N]`` alone in one dimension, so this converges in a few steps near the optimum.
    The iterate is ``ws[_WNT]``; ``factored``: ``ws[_G]`` holds the factors at ``w0`` (see
    :func:`_error_terms_at`). On convergence the workspace holds :func:`_error_terms` at the
    returned iterate (:func:`_kkt_residual` reads it). Returns (lam, converged,
    iterations)."""
    m = w0.shape[0]
    w = ws[_WNT]
    gf, hf, ge, he = ws[_GF], ws[_HF], ws[_GE], ws[_HE]
    gh, hh, lg, wfix, move, free = ws[_GH], ws[_HH], ws[_LG], ws[_WFIX], ws[_MOVE], ws[_FREE]
    jac, rhs = ws[_JAC], ws[_RHS]
    g0, xk, e0, km = ws[_G], ws[_XK], ws[_E], ws[_KM]
    kind = _kind(p, z)
    hdg = ws[_KV][10]
    for i in range(m):
        w[i] = min(max(w0[i], 0.0), u[i])
        if w[i] != w0[i]:
            factored = False
    # the residual cannot fall below E's rounding relative to ε
    tol = max(tol, _e_rounding(z) / eps)
    nu = 0.0
    first = True
    its = 0
    # a residual below STILL_RESIDUAL that the last step did not halve: Newton (quadratic
    # near the solution) has reached the rounding floor of f's gradient, which can lie above
    # ``tol`` (the estimate (20) is a difference of nearly equal terms when |z_pL| is close
    # to ε_c: its relative rounding is ~ulp · γ_L / \hat q)
    prev_res = np.inf
    for _ in range(max_iter):
        _objective(w, coord, has, gf, hf)
        err, ok = _error_terms_at(p, z, w, r, ie, g0, xk, e0, km, ge, he, factored)
        factored = False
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
        if kind == DENSE:
            for i in range(m):
                gh[i] = -a1 * ge[i]
                for j in range(m):
                    hh[i, j] = -a1 * he[i, j] + a2 * ge[i] * ge[j]
        else:  # diag(hh) with K_ii replaced by its bound min(P_ii / r, 1 / w_i)
            for i in range(m):
                gh[i] = -a1 * ge[i]
                kii = min(_pdiag(p, z, i) / r, 1.0 / max(w[i], 1e-300))
                hdg[i] = -a1 * 2.0 * kii * km[0, i] * e0[i] + a2 * ge[i] * ge[i]
        if first:
            if active and abs(gh[ie]) > 0:
                nu = max(gf[ie] / gh[ie], 0.0)
            else:
                nu = 0.0
            first = False
        for i in range(m):
            lg[i] = gf[i] - nu * gh[i]
        for i in range(m):
            curv = hf[i] - nu * (hh[i, i] if kind == DENSE else hdg[i])
            if not curv > 1e-12 * abs(hf[i]):
                # non-positive curvature: f's, floored at the 2 of its w^2 term (f itself is
                # concave in q_vR[N] where the estimate (20) saturates, and a negative
                # curvature would free an entry that its gradient pushes onto its bound:
                # the iteration then cycled between q_v = 0 and the concave side)
                curv = max(hf[i], 2.0)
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
        # (the margin itself, |h|, must still meet ``tol``: the rule relaxes stationarity only)
        still = res <= STILL_RESIDUAL and res >= 0.5 * prev_res and abs(h) <= tol
        prev_res = res
        if res <= tol or still:
            if nu >= 0 and allpos and (active or abs(err) <= eps):
                lam = nu * eps / se_s**2 if active else 0.0
                return lam, True, its
            # stationary under the wrong activity guess (the margin ignored but violated,
            # or a negative multiplier): further steps stay here, give up at once
            return 0.0, False, its
        if kind == RICCATI:  # the same reduced system by MINRES, O(N) per product
            ok2 = _ric_kkt_step(p, z, w, hf, ge, gh, lg, hdg, free, wfix, move, active, nu,
                                a1, a2, h, g0, e0, km, rhs, ws[_KV])
        else:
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
def _newton_either(p, z, r, eps, u, ie, coord, has, w, cfg, ws):
    """Newton from ``w`` with the likelier activity guess (``|E|`` within ``active_fraction``
    of ``ε``), then the other. Returns (lam, converged, iterations)."""
    err, factored = _error_ldl(p, z, w, r, ie, ws[_G], ws[_X1])
    sigma = 1.0 if err >= 0 else -1.0
    active = (eps - abs(err)) <= cfg[_ACT] * eps
    lam, conv, it = _newton(p, z, r, eps, u, ie, coord, has, w, active, sigma, 30, 1e-12, ws,
                            factored)
    if conv:
        return lam, True, it
    lam2, conv2, it2 = _newton(p, z, r, eps, u, ie, coord, has, w, not active, sigma, 30,
                               1e-12, ws, False)
    return lam2, conv2, it + it2


@_jit
def _kkt_residual(p, z, r, eps, u, ie, coord, has, w, lam, ws):
    """(f, E, relative KKT residual) of ``min f  s.t. |E| <= ε, 0 <= w <= U`` at ``(w, λ)``
    (``λ`` the multiplier of ``σE - ε <= 0``): the largest of the bound-projected
    stationarity relative to ``max(|∇f|, |λ∇E|, 2|w|)``, the relative infeasibility, the
    complementarity and the sign of ``λ``.

    Every caller has just evaluated :func:`_error_terms` at this ``w`` into the workspace
    (the converged :func:`_newton`'s last iterate, or :func:`_lsq_multiplier`'s point), so
    ``E = e_N`` and ``∇E`` are read from it, not recomputed."""
    m = w.shape[0]
    gf, ge = ws[_GF], ws[_GE]
    f = _objective(w, coord, has, gf, ws[_HF])
    err = ws[_E][ie]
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
def _lsq_multiplier(p, z, r, eps, ie, coord, has, w, ws):
    """The multiplier ``λ >= 0`` of ``σE <= ε`` that best satisfies stationarity
    ``∇f + λσ∇E = 0`` over the entries off their lower bound (least squares), 0 when the
    constraint is not nearly active: the multiplier of a barrier point."""
    m = w.shape[0]
    gf, ge = ws[_GF], ws[_GE]
    _objective(w, coord, has, gf, ws[_HF])
    err, _ok = _error_terms(p, z, w, r, ie, ws[_G], ws[_XK], ws[_E], ws[_KM], ge, ws[_HE])
    if eps - abs(err) > 1e-6 * eps:
        return 0.0
    sigma = 1.0 if err >= 0 else -1.0
    wmax = 1e-300
    for i in range(m):
        wmax = max(wmax, w[i])
    num = 0.0
    den = 0.0
    for i in range(m):
        if w[i] > 1e-9 * wmax:
            num += gf[i] * ge[i]
            den += ge[i] * ge[i]
    lam = -num / (sigma * den) if den > 0.0 else 0.0
    return lam if lam > 0.0 and np.isfinite(lam) else 0.0


@_jit
def _certified(ok, kkt, err, eps):
    """Accepted as optimal: converged, relative KKT residual <= 1e-6 and |E| <= ε."""
    return ok and kkt <= 1e-6 and abs(err) <= eps * (1 + 1e-9)


@_jit
def _two_stage(p, z, r, eps, u, ie, coord, has, w0, mu0_factor, cfg, ws, wout, hist, hcount):
    """Barrier to the coarse gap, KKT-Newton; if not converged the barrier to the full
    tolerance and KKT-Newton again. The point goes into ``wout``. Returns
    (lam, certified, iterations, f, E, kkt)."""
    m = w0.shape[0]
    nb = _n_barrier(u)
    f0 = _objective(w0, coord, has, ws[_G2], ws[_H2])
    mu = mu0_factor * max(f0, 1e-12) / nb
    wa = ws[_WA]
    for i in range(m):
        wa[i] = w0[i]
    mu1, it1 = _barrier(p, z, r, eps, u, ie, coord, has, wa, mu, cfg[_COARSE], cfg, ws,
                        hist, hcount)
    lam, conv, itn = _newton_either(p, z, r, eps, u, ie, coord, has, wa, cfg, ws)
    its = it1 + itn
    src = ws[_WNT]
    if not conv:
        _mu2, it2 = _barrier(p, z, r, eps, u, ie, coord, has, wa, mu1, cfg[_TOL], cfg, ws,
                             hist, hcount)
        lam, conv3, it3 = _newton_either(p, z, r, eps, u, ie, coord, has, wa, cfg, ws)
        its += it2 + it3
        f2 = _objective(wa, coord, has, ws[_G2], ws[_H2])
        f3 = _objective(ws[_WNT], coord, has, ws[_G2], ws[_H2])
        conv = conv3 and f3 <= f2 * (1 + 1e-9) + 1e-300
        if not conv:
            # entries the barrier leaves near a bound sit at ~mu / multiplier from it: snap
            # those within a threshold onto the bound and try Newton again from there
            ws_ = ws[_WA2]
            wmax = 1e-300
            for i in range(m):
                wmax = max(wmax, wa[i])
            for thr in (1e-6, 1e-4, 1e-2):
                for i in range(m):
                    v = wa[i]
                    if v <= thr * wmax:
                        v = 0.0
                    elif np.isfinite(u[i]) and u[i] - v <= thr * u[i]:
                        v = u[i]
                    ws_[i] = v
                lam, conv4, it4 = _newton_either(p, z, r, eps, u, ie, coord, has, ws_, cfg,
                                                 ws)
                its += it4
                if conv4:
                    f4 = _objective(ws[_WNT], coord, has, ws[_G2], ws[_H2])
                    if f4 <= f2 * (1 + 1e-9) + 1e-300:
                        conv = True
                        break
        if not conv:  # the barrier point, with its least-squares multiplier
            src = wa
            lam = _lsq_multiplier(p, z, r, eps, ie, coord, has, wa, ws)
            conv = True  # certified below by its KKT residual alone
    for i in range(m):
        wout[i] = src[i]
    f, err, kkt = _kkt_residual(p, z, r, eps, u, ie, coord, has, wout, lam, ws)
    return lam, _certified(conv, kkt, err, eps), its, f, err, kkt


# ============================================================== starts


#: floor of the halving start profile for the :data:`RICCATI` kernel (long horizons). A
#: barrier Newton step can at most double an entry near its bound 0 (the log term's
#: curvature ``μ/w²`` dominates there), so an entry that starts ``2^-j`` below its optimum
#: costs about ``j`` iterations: with the floor ``2^-60`` the refined flights of
#: ``benchmarks/large_horizons.py`` spent 55 of their first 60 iterations doubling the far
#: entries. Dense tasks keep ``2^-60`` (:data:`DENSE_PROFILE_FLOOR`): there the floor
#: changed which local optimum 9 of 300 random large-|z| tasks with 21-60 free steps reach
#: (4 worse, 5 better), for no gain in time
PROFILE_FLOOR = 1e-6
DENSE_PROFILE_FLOOR = 0.5**60


@_jit
def _profile_floor(p, z):
    """The halving profile's floor for the task's kernel kind (:data:`PROFILE_FLOOR`)."""
    return PROFILE_FLOOR if _kind(p, z) == RICCATI else DENSE_PROFILE_FLOOR


@_jit
def _profile(k, i, ie, floor):
    """Entry ``i`` of start profile ``k`` (peak 1 at the collision step ``ie``): 0 uniform,
    1 halving away from the collision, floored at ``floor`` (:func:`_profile_floor`), 2 the
    one-step direction of eq. (20) (``1e-3`` on the other entries, which must be
    interior)."""
    if k == 0:
        return 1.0
    if k == 1:
        return max(0.5 ** abs(i - ie), floor)
    return 1.0 if i == ie else 1e-3


@_jit
def _try_start(p, z, r, eps, ie, k, v, best, best_f, w, g, x, v_min):
    """Candidate ``v * profile_k``: ``(True, E)`` when strictly feasible (``|E| < 0.9 ε``),
    kept in ``best`` when also cheaper than ``best_f[0]``; else ``(False, E)``. Below ``v_min``
    it is known infeasible (``E`` not computed: ``(False, z_N)``, ``E`` is within rounding of
    ``z_N`` there)."""
    if v < v_min:
        return False, z[ie]
    m = z.shape[0]
    f = 0.0
    floor = _profile_floor(p, z)
    for i in range(m):
        w[i] = v * _profile(k, i, ie, floor)
        f += w[i] * w[i]
    err = _error(p, z, w, r, ie, g, x)
    if abs(err) < 0.9 * eps:
        if f < best_f[0]:
            best_f[0] = f
            for i in range(m):
                best[i] = w[i]
        return True, err
    return False, err


@_jit
def _first_entry(p, z, r, eps, ie, k, lo, hi, sz, best, best_f, w, g, x):
    """Where the ray ``v * profile_k`` first enters ``|E| < 0.9 ε``, between grid values
    ``lo`` (``σE >= 0.9 ε``, ``σ = sign z_N``) and ``hi`` (``E`` on the far side of 0): 45
    geometric bisections of ``σE = 0.9 ε``, then :func:`_try_start` at the upper end. Along
    the ray ``E`` can cross the band and come back (a paddle with little damping overshoots
    the ball, then the attention pins it back): a start on the far side then sits in the
    second, costlier component of the feasible set. True when the point is strictly
    feasible."""
    m = z.shape[0]
    floor = _profile_floor(p, z)
    for _ in range(45):
        mid = math.sqrt(lo * hi)
        for i in range(m):
            w[i] = mid * _profile(k, i, ie, floor)
        if sz * _error(p, z, w, r, ie, g, x) >= 0.9 * eps:
            lo = mid
        else:
            hi = mid
    return _try_start(p, z, r, eps, ie, k, hi, best, best_f, w, g, x, 0.0)[0]


@_jit
def _start_rule(p, z, r, eps, u, ie, best, ws):
    """The strictly feasible start (see the module docstring) into ``best``; NaN if none.

    Where the spread profiles' path is unusual — a grid step carries ``E`` across the ball,
    or a profile first pushes ``E`` away from it (a paddle with little damping overshoots;
    the earlier ball positions lie on the other side) — the feasible set can have a second,
    costlier component along the ray, and the start above may sit in it. Then a second start
    goes into ``ws[_PH][1]``: the first entry into the band (:func:`_first_entry`) or the
    one-step direction of eq. (20) at its closed form, the cheaper; when it is cheaper than
    the profiles' start, :func:`_solve_task` runs the method from both and keeps the cheaper
    certified optimum. Returns the number of such second starts (0 or 1)."""
    m = z.shape[0]
    for i in range(m):
        best[i] = np.nan
    scale = r / max(_pdiag(p, z, ie), 1e-12 * r)  # the 1-D attention scale γ of eq. (20)
    umin = np.inf
    for i in range(m):
        umin = min(umin, u[i])
    best_f = ws[_BF]
    best_f[0] = np.inf
    wn, g0, x1 = ws[_WN], ws[_G], ws[_X1]
    # |E(w) - z_ie| <= ||P|| max(w) ||z|| / r for w >= 0, and both profiles peak at 1: a
    # candidate v * profile with v below (|z_ie| - 0.9 ε) r / (||P||_F ||z||), halved against
    # rounding, cannot be strictly feasible (rejected without a linear solve)
    pf = 0.0
    zn = 0.0
    dense = _kind(p, z) == DENSE
    for i in range(m):
        zn += z[i] * z[i]
        if dense:
            for j in range(m):
                pf += p[i, j] * p[i, j]
        else:  # ||P||_F <= trace P (P is a Gram matrix): the same bound, in O(N)
            pf += p[1, i]
    if not dense:
        pf = pf * pf
    need = abs(z[ie]) - 0.9 * eps
    den = math.sqrt(pf) * math.sqrt(zn)
    v_min = 0.5 * need * r / den if need > 0.0 and den > 0.0 else 0.0
    sz = 1.0 if z[ie] >= 0.0 else -1.0
    alt = ws[_PH][1]  # a second start, only where the spread profiles' path is unusual
    alt_f = best_f[1:2]
    alt_f[0] = np.inf
    away = False
    for k in range(2):
        found = False
        prev = 0.0  # the last grid value known to leave E on the side of z_N, beyond 0.9 ε
        for x in range(-8, 14):
            v = min(scale * 10.0**x, 0.9 * umin)
            ok, err = _try_start(p, z, r, eps, ie, k, v, best, best_f, wn, g0, x1, v_min)
            if ok:
                found = True
                if prev > 0.0 and sz * err < 0.0:  # entered the band past the ball
                    _first_entry(p, z, r, eps, ie, k, prev, v, sz, alt, alt_f, wn, g0, x1)
                break
            if sz * err > abs(z[ie]) * (1.0 + 1e-9):
                away = True  # the profile first pushes E away from the ball
            if sz * err >= 0.9 * eps:
                prev = v
            elif prev > 0.0:  # E jumped across the whole band: the grid step is too coarse
                _first_entry(p, z, r, eps, ie, k, prev, v, sz, alt, alt_f, wn, g0, x1)
                prev = 0.0
        if not found and np.isfinite(umin):
            for frac in (0.99, 0.999):
                if _try_start(p, z, r, eps, ie, k, frac * umin, best, best_f, wn, g0, x1,
                              v_min)[0]:
                    break
    if away and abs(z[ie]) > 0.9 * eps:
        # the one-step direction at its closed form ``γ(|z_N|/ε' - 1)``, ``ε' = 0.85 ε`` (and
        # a few multiples): along it ``E = z_N/(1 + q P_NN/r)`` moves straight to the ball
        q1 = scale * (abs(z[ie]) / (0.85 * eps) - 1.0)
        for fac in (1.0, 0.5, 2.0, 4.0):
            if _try_start(p, z, r, eps, ie, 2, min(fac * q1, 0.9 * umin), alt, alt_f, wn,
                          g0, x1, v_min)[0]:
                break
    # worth a second run of the method only when cheaper than the profiles' start (a start
    # in a second component of the feasible set is far costlier than the first entry)
    return 1 if alt_f[0] < best_f[0] or (alt_f[0] < np.inf and np.isnan(best[0])) else 0


@_jit
def _phase_one(p, z, r, eps, u, ie, wbest, starts, ws):
    """Phase I: projected gradient descent of ``σE`` (``σ = sign z_N``) over the box
    ``[0, U]`` from several starts (the box corner, half of it, all of ``U`` at ``t = N``,
    the geometric profile, then seeded random points: :data:`PHASE_ONE_TRIES` in all). A
    point with ``|E| < ε`` is a start; one
    with ``σE < -ε`` has a strictly feasible point on its segment to ``0`` (``E`` is
    continuous and ``E(0) = z_N``; bisection). Up to :data:`PHASE_ONE_STARTS` such points (from different descents) go
    into the rows of ``starts``. Returns (the smallest ``|E|`` found, the number of strictly
    feasible starts); the point of the smallest ``|E|`` is in ``wbest``."""
    m = z.shape[0]
    sigma = 1.0 if z[ie] >= 0 else -1.0
    scale = r / max(_pdiag(p, z, ie), 1e-300)
    ub = ws[_TWT]  # the box, kept strictly inside U (1e12 times the 1-D scale if unbounded)
    for i in range(m):
        ub[i] = u[i] * (1.0 - 1e-6) if np.isfinite(u[i]) else 1e12 * scale
    w, gh, wn = ws[_TWA], ws[_GE], ws[_WN]
    g0, xk, e0, km, he, x1, gf = ws[_G], ws[_XK], ws[_E], ws[_KM], ws[_HE], ws[_X1], ws[_GF]
    e_best = abs(z[ie])
    for i in range(m):
        wbest[i] = 0.0
    found = 0
    seed = 12345
    for start in range(PHASE_ONE_TRIES):
        if found == starts.shape[0]:
            break
        for i in range(m):
            if start == 0:
                w[i] = ub[i]
            elif start == 1:
                w[i] = 0.5 * ub[i]
            elif start == 2:
                w[i] = ub[i] if i == ie else 0.0
            elif start == 3:
                w[i] = max(0.5 ** abs(i - ie), 0.5**60) * ub[i]
            else:
                seed = (seed * 1103515245 + 12345) % 2147483648
                w[i] = (seed / 2147483648.0) * ub[i]
        err, _ok = _error_terms(p, z, w, r, ie, g0, xk, e0, km, gh, he)
        step = 1.0
        for _it in range(200):
            if not np.isfinite(err) or sigma * err < 0.5 * eps:
                break
            # projected gradient of sigma E in the box-scaled variables s = w / ub
            gnorm = 0.0
            for i in range(m):
                gf[i] = sigma * gh[i] * ub[i]
                if not ((w[i] <= 0.0 and gf[i] > 0) or (w[i] >= ub[i] and gf[i] < 0)):
                    gnorm += gf[i] * gf[i]
            if not gnorm > 0.0:
                break
            gn = math.sqrt(gnorm)
            moved = False
            for _ls in range(40):
                for i in range(m):
                    wn[i] = min(max(w[i] - step * gf[i] * ub[i] / gn, 0.0), ub[i])
                en = _error(p, z, wn, r, ie, g0, x1)
                if np.isfinite(en) and sigma * en < sigma * err - 1e-7 * step * gn:
                    moved = True
                    break
                step *= 0.5
            if not moved:
                break
            for i in range(m):
                w[i] = wn[i]
            err, _ok = _error_terms(p, z, w, r, ie, g0, xk, e0, km, gh, he)
            step = min(2.0 * step, 1.0)
        if not np.isfinite(err):
            continue
        if abs(err) < e_best:
            e_best = abs(err)
            for i in range(m):
                wbest[i] = w[i]
        if abs(err) < eps * (1.0 - 1e-9):  # strictly feasible as it is
            for i in range(m):
                starts[found, i] = max(w[i], 1e-12 * max(w[ie], 1e-300))
            found += 1
        elif sigma * err < 0.0:
            # E(0) = z_N and sigma E(w) < -eps: bisection on the segment t w for a strictly
            # feasible point |E(t w)| < 0.9 eps (it exists by continuity)
            lo, hi, mid = 0.0, 1.0, 0.5
            for _b in range(200):
                for i in range(m):
                    wn[i] = max(mid * w[i], 1e-12 * mid * max(w[ie], 1e-300))
                em = _error(p, z, wn, r, ie, g0, x1)
                if abs(em) < 0.9 * eps:
                    for i in range(m):
                        starts[found, i] = wn[i]
                    found += 1
                    if abs(em) < e_best:
                        e_best = abs(em)
                        for i in range(m):
                            wbest[i] = wn[i]
                    break
                if sigma * em > 0:
                    lo = mid
                else:
                    hi = mid
                mid = 0.5 * (lo + hi)
    return e_best, found


@_jit
def _coordination_start(p, z, r, eps, u, ie, coord, w, best, ws):
    """Second start of eq. (24): the tracking optimum ``w`` scaled by 1.05, 1.5 or 4, with
    ``q_v[N]`` from a geometric grid of 25 values around ``γ_R``; the cheapest strictly
    feasible candidate goes into ``best`` (NaN if none)."""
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
            f = _objective(cand, coord, True, g2, h2)
            if not f < best_f:
                continue  # cannot win: skip the linear solve of E
            err = _error(p, z, cand, r, ie, g0, x1)
            if abs(err) < 0.9 * eps:
                best_f = f
                for i in range(m):
                    best[i] = cand[i]


# ============================================================== one task


@_jit
def _solve_task(p, z, r, eps, u, ie, coord, has, cfg, ws, wout, hist, hcount):
    """The whole method for one task (see the module docstring); the point goes into
    ``wout``. Returns (status, lam, iterations, f, E, kkt)."""
    m = z.shape[0]
    # q = 0 is optimal when it is feasible (|z_N| <= ε) and costs nothing: always for eq. (10);
    # for eq. (24) when the opposing paddle's estimate (20) is also 0 at q_v[N] = 0 (f >= 0)
    if abs(z[ie]) <= eps and (not has or _charge(0.0, coord)[0] == 0.0):
        for i in range(m):
            wout[i] = 0.0
        return OPTIMAL, 0.0, 0, 0.0, z[ie], 0.0
    w0, ph = ws[_TW0], ws[_PH]
    nalt = _start_rule(p, z, r, eps, u, ie, w0, ws)
    nstart = 1
    if np.isnan(w0[0]) and nalt > 0:  # only the second start: it becomes the first
        for i in range(m):
            w0[i] = ph[1, i]
    elif nalt > 0:
        nstart = 2  # the second start (in ph[1]) is run by the loop below
    if np.isnan(w0[0]):
        if _pdiag(p, z, ie) > 0.0:
            _e1, nstart = _phase_one(p, z, r, eps, u, ie, w0, ph, ws)
        else:  # no input reaches x_p[N] (N = 2): E = z_N whatever the attention
            nstart = 0
            for i in range(m):
                w0[i] = 0.0
        if nstart == 0:
            for i in range(m):  # entries with no effect on E are reported as 0
                wout[i] = w0[i] if _pdiag(p, z, i) > 0.0 else 0.0
            f = _objective(wout, coord, has, ws[_G2], ws[_H2])
            return INFEASIBLE, 0.0, 0, f, _error(p, z, wout, r, ie, ws[_G], ws[_X1]), 0.0
        for i in range(m):
            w0[i] = ph[0, i]
    wa = ws[_TWA]
    la, oka, ia, fa, ea, ka = _two_stage(p, z, r, eps, u, ie, coord, has, w0, cfg[_MU0],
                                         cfg, ws, wa, hist, hcount)
    for j in range(1, nstart):  # the other starts (phase I's, the start rule's second one):
        # the cheapest certified wins
        wb = ws[_TWB]
        lj, okj, ij, fj, ej, kj = _two_stage(p, z, r, eps, u, ie, coord, has, ph[j],
                                             cfg[_MU0], cfg, ws, wb, hist[:0], hcount)
        ia += ij
        if okj and (not oka or fj < fa):
            la, oka, fa, ea, ka = lj, okj, fj, ej, kj
            for i in range(m):
                wa[i] = wb[i]
    # (SolverOptions.coordination_starts: off only for the clamped estimate, the one measured)
    if has and (cfg[_CST] > 0.0 or coord[5] != ESTIMATE_CLAMPED):
        # second start: the tracking optimum on the same rows, then the 1-D q_v[N] search
        wt = ws[_TWT]
        for j in range(m):
            wt[j] = 0.0
        track_ok = True
        if abs(z[ie]) > eps:  # else q = 0 is the tracking optimum
            _lt, okt, _it, _ft, _et, _kt = _two_stage(p, z, r, eps, u, ie, coord, False, w0,
                                                      cfg[_MU0], cfg, ws, wt, hist[:0],
                                                      hcount)
            track_ok = okt
        if track_ok:
            # a third candidate: the tracking optimum with q_v[N] = 0 (the velocity row then
            # carries no weight and E is the tracking plan's), certified on its own
            wc = ws[_WA2]
            for j in range(m):
                wc[j] = wt[j]
            wc[m - 1] = 0.0
            if abs(_error(p, z, wc, r, ie, ws[_G], ws[_X1])) <= eps * (1 + 1e-9):
                lc = _lsq_multiplier(p, z, r, eps, ie, coord, has, wc, ws)
                fc, ec, kc = _kkt_residual(p, z, r, eps, u, ie, coord, has, wc, lc, ws)
                if _certified(True, kc, ec, eps) and (not oka or fc < fa):
                    la, oka, fa, ea, ka = lc, True, fc, ec, kc
                    for j in range(m):
                        wa[j] = wc[j]
            tiny = 1e-6 * r / max(_pdiag(p, z, ie), 1e-12 * r)
            for j in range(m):
                wt[j] = max(wt[j], tiny)
            w0b, wb = ws[_TW0B], ws[_TWB]
            _coordination_start(p, z, r, eps, u, ie, coord, wt, w0b, ws)
            if not np.isnan(w0b[0]):
                lb, okb, ib, fb, eb, kb = _two_stage(p, z, r, eps, u, ie, coord, True, w0b,
                                                     cfg[_MU0W], cfg, ws, wb, hist[:0],
                                                     hcount)
                if okb and (not oka or fb < fa):
                    for j in range(m):
                        wout[j] = wb[j]
                    return OPTIMAL, lb, ib, fb, eb, kb
    for j in range(m):
        wout[j] = wa[j]
    return (OPTIMAL if oka else NOT_CONVERGED), la, ia, fa, ea, ka


# ============================================================== the readings of eq. (24)


@_jit
def _constrained_set(coord, umax):
    r"""The ``q_v = q_vR[N]`` in ``[0, umax]`` that the constrained reading admits
    (eq. 24 read literally: ``\hat q_{pL} = γ_L(|z_{pL}|/ε_c - 1) >= 0``).

    ``z_pL = α + βμ`` with ``μ = q_v/(γ_R + q_v)`` increasing from 0 to 1, so the raw
    estimate is ``>= 0`` iff ``|α + βμ| >= ε_c``: the excluded ``μ`` are the open interval
    between ``(±ε_c - α)/β``, and the admitted ``q_v`` are ``[0, q1] ∪ [q2, umax]``.
    Returns ``(has_low, q1, has_high, q2)``: which pieces are nonempty and their ends
    (``q1 = inf`` when nothing is excluded)."""
    gr, al, be, mc = coord[1], coord[2], coord[3], coord[4]
    if be == 0.0 or not np.isfinite(gr):
        return abs(al) >= mc, np.inf, False, np.inf
    m1 = (mc - al) / be
    m2 = (-mc - al) / be
    lo = min(m1, m2)
    hi = max(m1, m2)
    if hi <= 0.0 or lo >= 1.0:  # the excluded interval misses [0, 1)
        return True, np.inf, False, np.inf
    has_low = lo >= 0.0
    q1 = gr * lo / (1.0 - lo) if has_low else 0.0
    has_high = hi < 1.0
    q2 = gr * hi / (1.0 - hi) if has_high else np.inf
    if has_high and not q2 < umax:
        has_high = False
    return has_low, q1, has_high, q2


@_jit
def _upper_branch(p, z, r, q2, pt, zt):
    r"""The attention-space data of the constrained reading's upper branch
    ``q_v = q2 + s, s >= 0`` (dense kernel; the velocity weight is the last one).

    The fixed part ``q2`` of the velocity row's weight is folded into the LQ (eq. 9): with
    ``M = rI + q2 c_v c_v^T`` and ``u = u_0 + M^{-1/2} v``, ``u_0 = q2 z_v M^{-1} c_v``, the
    lower problem becomes ``min |v|^2 + Σ w̃_i (c̃_i^T v - z̃_i)^2`` with ``w̃ = (q_p, s)``,
    ``c̃ = M^{-1/2} c``, ``z̃_i = z_i - c_i^T u_0``, i.e. the same kernel with ``r = 1``,
    ``P̃ = C M^{-1} C^T`` (Sherman–Morrison: ``(P - q2 P_{:v} P_{v:}/(r + q2 P_vv))/r``) and
    ``z̃_i = z_i - q2 z_v P̃_{iv}``; ``E = z̃_N - c̃_N^T v`` is unchanged."""
    m = z.shape[0]
    v = m - 1
    d = r + q2 * p[v, v]
    for i in range(m):
        for j in range(m):
            pt[i, j] = (p[i, j] - q2 * p[i, v] * p[v, j] / d) / r
    for i in range(m):
        zt[i] = z[i] - q2 * z[v] * pt[i, v]


@_jit
def _solve_constrained(p, z, r, eps, u, ie, coord, cfg, ws, wout, hist, hcount):
    r"""Eq. (24) with ``\hat q_{pL} >= 0`` as a constraint (:data:`ESTIMATE_CONSTRAINED`).

    The constraint concerns ``q_v[N]`` alone (:func:`_constrained_set`): each nonempty piece
    of its admitted set is one solve of the method, on which the objective is the clamped one
    (the raw estimate is ``>= 0`` there). The lower piece ``[0, q1]`` tightens the box bound
    of ``q_v[N]`` (to at least ``1e-9 γ_R``: a box of width zero has no interior); the upper
    piece ``[q2, U]`` is the reparametrisation ``q_v = q2 + s`` of :func:`_upper_branch`. The
    cheaper certified branch wins. When neither piece exists the status is
    :data:`INFEASIBLE_ESTIMATE`. Returns what :func:`_solve_task` returns."""
    m = z.shape[0]
    v = m - 1
    has_low, q1, has_high, q2 = _constrained_set(coord, u[v])
    if has_high and _kind(p, z) != DENSE:  # never reached: refused by the callers
        has_high = False
    if not has_low and not has_high:
        for i in range(m):
            wout[i] = 0.0
        f = _objective(wout, coord, True, ws[_G2], ws[_H2])
        return INFEASIBLE_ESTIMATE, 0.0, 0, f, z[ie], 0.0
    st, lam, its, f, err, kkt = INFEASIBLE, 0.0, 0, np.inf, z[ie], 0.0
    for i in range(m):
        wout[i] = 0.0
    if has_low:
        ul = u.copy()
        ul[v] = min(u[v], max(q1, 1e-9 * coord[1]))
        st, lam, its, f, err, kkt = _solve_task(p, z, r, eps, ul, ie, coord, True, cfg, ws,
                                                wout, hist, hcount)
    if has_high:
        pt = np.empty((m, m))
        zt = np.empty(m)
        ut = u.copy()
        ut[v] = u[v] - q2
        ct = np.empty(COORD_SIZE + 1)
        for i in range(COORD_SIZE):
            ct[i] = coord[i]
        ct[COORD_SIZE] = q2
        _upper_branch(p, z, r, q2, pt, zt)
        w2 = np.empty(m)
        s2, l2, i2, _f2, e2, k2 = _solve_task(pt, zt, 1.0, eps, ut, ie, ct, True, cfg, ws, w2,
                                              hist[:0], hcount)
        w2[v] += q2
        f2 = _objective(w2, coord, True, ws[_G2], ws[_H2])
        its += i2
        rank = (0 if st == OPTIMAL else (1 if st == NOT_CONVERGED else 2))
        rank2 = (0 if s2 == OPTIMAL else (1 if s2 == NOT_CONVERGED else 2))
        if rank2 < rank or (rank2 == rank and rank2 < 2 and f2 < f) or (
                rank2 == rank == 2 and abs(e2) < abs(err)):
            st, lam, f, err, kkt = s2, l2, f2, e2, k2
            for i in range(m):
                wout[i] = w2[i]
    if st == OPTIMAL or st == NOT_CONVERGED:
        f = _objective(wout, coord, True, ws[_G2], ws[_H2])
    return st, lam, its, f, err, kkt


@_jit
def _solve_reading(p, z, r, eps, u, ie, coord, has, cfg, ws, wout, hist, hcount):
    """:func:`_solve_task` under the task's reading of the estimate (``coord[5]``): the
    constrained one by :func:`_solve_constrained`, clamped and signed directly."""
    if has and coord[5] == ESTIMATE_CONSTRAINED:
        return _solve_constrained(p, z, r, eps, u, ie, coord, cfg, ws, wout, hist, hcount)
    return _solve_task(p, z, r, eps, u, ie, coord, has, cfg, ws, wout, hist, hcount)


# ============================================================== drivers

_OUT_F = ("multiplier", "objective", "error", "kkt", "estimate")


@_jit
def _store(i, st, lam, its, f, err, kkt, wo, coord, has, out_w, out_i, out_f):
    """Row ``i`` of the outputs of :func:`_solve_range` and :func:`_solve_attention_space`:
    the weights ``wo``, (status, iterations) and (multiplier, objective, E, KKT residual,
    ``q_hat`` of eq. (20) at ``wo``)."""
    m = wo.shape[0]
    for a in range(m):
        out_w[i, a] = wo[a]
    out_i[i, 0] = st
    out_i[i, 1] = its
    out_f[i, 0] = lam
    out_f[i, 1] = f
    out_f[i, 2] = err
    out_f[i, 3] = kkt
    out_f[i, 4] = _reported(wo[m - 1], coord) if has else 0.0


@_jit
def _assemble(n, k, has, tc, oc, rows, p, z, u, coord):
    """Attention-space data of one task from the closed forms of :mod:`bimanual.model.lq`:
    ``rows`` ``C`` (eq. 4), ``P = C C^T``, the zero-input errors ``z`` (eqs. 3, 9), the bounds
    ``u`` and, with coordination, the scalars of eqs. (17)-(20) in ``coord``. For a
    :data:`RICCATI` task (``p`` of shape (2, N+1)) ``p`` receives the data of that kind
    (``A``, ``N``, ``k``, the velocity row and ``diag P``, see :func:`_ric_factor`) and
    ``rows`` is not used: ``O(N)`` work and memory."""
    m = z.shape[0]
    d, r, v1, p1, y1, vy = tc[0], tc[1], tc[4], tc[5], tc[6], tc[7]
    dense = _kind(p, z) == DENSE
    if dense:
        _lq.attention_rows(n, k, d, has, rows)
    for a in range(k):  # z_p[t] = e_1^T ξ_p[t] - e_p^T A^{t-1} x[1]
        t = n - k + 1 + a
        z[a] = y1 + (t - 1) * vy - _lq.free_response(d, v1, p1, t - 1)[1]
    if dense:
        for a in range(m):
            u[a] = tc[3]
            for c in range(m):
                s = 0.0
                for j in range(n - 1):
                    s += rows[a, j] * rows[c, j]
                p[a, c] = s
    else:
        ad, bd = _lq.decay_drift(d, 1)  # A = [[a, 0], [b, 1]] (eq. 1)
        p[0, 0], p[0, 1], p[0, 2], p[0, 3] = ad, bd, float(n), float(k)
        p[0, 4] = 1.0 if has else 0.0
        _lq.gram_diagonal(d, n, k, has, p[1])
        for a in range(m):
            u[a] = tc[3]
    if has:
        y_n = y1 + (n - 1) * vy
        cd, cr, cx, cm, cc = oc[0], oc[1], oc[2], oc[3], oc[4]
        v_o = _lq.free_response(d, v1, p1, n - 1)[0]  # eq. (19): e_v^T A^{N-1} x_R[1]
        v_d = (cc * cx - y_n) / n - vy  # eq. (18) with centering (reading note 4)
        z[k] = v_d - v_o
        k_pl = 0.0
        k_vr = 0.0
        for j in range(n - 1):
            k_pl += _lq.decay_drift(cd, j)[1] ** 2  # b_pL[N]^T b_pL[N]
            k_vr += _lq.decay_drift(d, j)[0] ** 2  # b_vR[N]^T b_vR[N]
        kappa1 = y_n - cx  # eq. (20)
        kappa2 = vy + v_o
        coord[0] = cr / k_pl  # γ_L
        coord[1] = r / k_vr  # γ_R
        coord[2] = kappa1 + n * kappa2  # z_pL(μ) = α + β μ
        coord[3] = cc * cx - y_n - n * vy - n * v_o
        coord[4] = cm
        coord[5] = oc[5]
        if coord.shape[0] > COORD_SIZE:  # the offset, then the exact reading's table
            coord[COORD_SIZE] = 0.0
            for a in range(oc.shape[0] - COORD_SIZE):
                coord[EXACT_TABLE + a] = oc[COORD_SIZE + a]
    else:
        for a in range(COORD_SIZE):
            coord[a] = 0.0


@_jit
def _solve_range(lo, hi, n, k, has, tasks, opposing, cfg, out_w, out_i, out_f, out_u, out_v,
                 out_x, riccati_above):
    """Tasks ``lo..hi-1``: assembly (:func:`_assemble`), the method (:func:`_solve_task`)
    and the executed plan of the lower layer (eq. 9 by :func:`bimanual.model.lq.attention_plan`,
    eq. 2 by :func:`bimanual.model.lq.rollout`). The one driver body of every solve. The kernel
    kind is :func:`kernel_kind` of the task size: for a :data:`RICCATI` task the plan is
    the Riccati rollout of eq. (9) (:func:`bimanual.model.lq.riccati_apply`) and eq. (2) by
    recursion (:func:`bimanual.model.lq.rollout_recursive`), ``O(N)``.

    Outputs per task: ``out_w`` (b, m) the weights, ``out_i`` (b, 2) (status, iterations),
    ``out_f`` (b, 5) (multiplier, objective, E, KKT residual, q_hat), ``out_u``, ``out_v``,
    ``out_x`` (b, N-1): ``u[1..N-1]``, ``x_v[2..N]``, ``x_p[2..N]``."""
    m = k + (1 if has else 0)
    kind = kernel_kind(m, riccati_above)
    ws = _workspace(m, n, kind)
    pt, zt, ut, ct, wo = ws[_TP], ws[_TZ], ws[_TU], ws[_TC], ws[_TWO]
    if opposing.shape[1] > COORD_SIZE:  # room for the offset and the exact reading's table
        ct = np.zeros(opposing.shape[1] + 1)
    rows = np.empty((m, n - 1)) if kind == DENSE else np.empty((1, 1))
    hist = np.zeros((0, m))
    hcount = np.zeros(1, dtype=np.int64)
    for i in range(lo, hi):
        tc = tasks[i]
        _assemble(n, k, has, tc, opposing[i], rows, pt, zt, ut, ct)
        st, lam, its, f, err, kkt = _solve_reading(pt, zt, tc[1], tc[2], ut, k - 1, ct, has,
                                                   cfg, ws, wo, hist, hcount)
        if kind == DENSE:
            _lq.attention_plan(rows, pt, zt, wo, tc[1], ws[_G], ws[_X1], out_u[i])
            _lq.rollout(tc[0], tc[4], tc[5], out_u[i], out_v[i], out_x[i])
        else:
            g0 = ws[_G]
            y = g0[5]
            _ric_factor(pt, tc[1], wo, g0)
            for a in range(m):
                y[a] = wo[a] * zt[a]
            _lq.riccati_apply(pt[0, 0], pt[0, 1], n, k, has, g0[0], g0[1], g0[2], y, g0[3],
                              out_u[i], y)
            _lq.rollout_recursive(tc[0], tc[4], tc[5], out_u[i], out_v[i], out_x[i])
        _store(i, st, lam, its, f, err, kkt, wo, ct, has, out_w, out_i, out_f)


@_jit
def _solve_serial(n, k, has, tasks, opposing, cfg, out_w, out_i, out_f, out_u, out_v, out_x,
                  riccati_above):
    _solve_range(0, tasks.shape[0], n, k, has, tasks, opposing, cfg, out_w, out_i, out_f,
                 out_u, out_v, out_x, riccati_above)


@_jit_parallel
def _solve_parallel(n, k, has, tasks, opposing, cfg, out_w, out_i, out_f, out_u, out_v,
                    out_x, riccati_above, chunks):
    b = tasks.shape[0]
    for c in prange(chunks):
        _solve_range((c * b) // chunks, ((c + 1) * b) // chunks, n, k, has, tasks, opposing,
                     cfg, out_w, out_i, out_f, out_u, out_v, out_x, riccati_above)


def solve_columns(n: int, k: int, tasks: np.ndarray, opposing: np.ndarray | None,
                  cfg: np.ndarray, threads: int = 1,
                  riccati_above: int = RICCATI_THRESHOLD) -> dict:
    """Solve ``b`` tasks given as columns: ``tasks`` (b, 8) in the order of
    :data:`TASK_COLUMNS`, ``opposing`` None (eq. 10) or (b, 6) in the order of
    :data:`OPPOSING_COLUMNS` (eq. 24); horizon ``n``, ``k`` free position steps. With
    ``threads > 1`` the tasks are split into chunks solved in parallel. Tasks with more
    than ``riccati_above`` weights use the :data:`RICCATI` kernel (:func:`kernel_kind`).

    Returns a dict of arrays: ``w``, ``status``, ``iterations``, ``multiplier``,
    ``objective``, ``error``, ``kkt``, ``estimate``, ``control``, ``paddle_velocity``,
    ``paddle_position``."""
    has = opposing is not None
    tasks = np.ascontiguousarray(tasks, dtype=np.float64)
    b = tasks.shape[0]
    opp = (np.ascontiguousarray(opposing, dtype=np.float64) if has
           else np.zeros((b, len(OPPOSING_COLUMNS))))
    m = k + int(has)
    out_w = np.zeros((b, m))
    out_i = np.zeros((b, 2), dtype=np.int64)
    out_f = np.zeros((b, 5))
    out_u, out_v, out_x = (np.zeros((b, n - 1)) for _ in range(3))
    args = (int(n), int(k), has, tasks, opp, cfg, out_w, out_i, out_f, out_u, out_v, out_x,
            int(riccati_above))
    if threads > 1 and b > 1:
        _solve_parallel(*args, max(min(b, 4 * threads), 1))
    else:
        _solve_serial(*args)
    out = {"w": out_w, "status": out_i[:, 0], "iterations": out_i[:, 1],
           "control": out_u, "paddle_velocity": out_v, "paddle_position": out_x}
    out.update({name: out_f[:, j] for j, name in enumerate(_OUT_F)})
    return out


@_jit
def _solve_attention_space(p, z, r, eps, u, ie, coord, has, cfg, out_w, out_i, out_f, hist,
                           hcount):
    """The method on given attention-space data (no assembly, no plan): for
    :func:`solve_attention_space`."""
    m = z.shape[1]
    ws = _workspace(m, m + 1, DENSE)
    wo = ws[_TWO]
    for i in range(z.shape[0]):
        st, lam, its, f, err, kkt = _solve_reading(p[i].copy(), z[i].copy(), r[i], eps[i],
                                                   u[i].copy(), ie, coord[i].copy(), has, cfg,
                                                   ws, wo, hist, hcount)
        _store(i, st, lam, its, f, err, kkt, wo, coord[i], has, out_w, out_i, out_f)


def solve_attention_space(p, z, r, eps, upper, i_err, coord, cfg, history=None) -> dict:
    """The method on attention-space data: ``p`` (b, m, m), ``z`` (b, m), ``r``, ``eps``
    (b,), ``upper`` (b, m), ``coord`` None or (b, 6); ``history`` an optional (H, m) array
    receiving the barrier iterates of the first start (``n_history`` rows). Returns the
    dict of :func:`solve_columns` without the plan, plus ``n_history``."""
    f64 = [np.ascontiguousarray(a, dtype=np.float64) for a in (p, z, r, eps, upper)]
    b, m = f64[1].shape
    has = coord is not None
    c = np.ascontiguousarray(coord, dtype=np.float64) if has else np.zeros((b, COORD_SIZE))
    out_w = np.zeros((b, m))
    out_i = np.zeros((b, 2), dtype=np.int64)
    out_f = np.zeros((b, 5))
    hist = np.zeros((0, m)) if history is None else history
    hcount = np.zeros(1, dtype=np.int64)
    _solve_attention_space(*f64, int(i_err), c, has, cfg, out_w, out_i, out_f, hist, hcount)
    out = {"w": out_w, "status": out_i[:, 0], "iterations": out_i[:, 1],
           "n_history": int(hcount[0])}
    out.update({name: out_f[:, j] for j, name in enumerate(_OUT_F)})
    return out
