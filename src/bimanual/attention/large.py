r"""Large-horizon path of the upper-layer solver: the barrier method matrix-free (paper §V-A).

:func:`~bimanual.attention.interior_point.solve_batch` works with dense ``m x m`` algebra in
attention space, ``O(N^3)`` per iteration for a full horizon. Here the same problem

.. math:: \min_{0 \le w \le U} f(w) \quad \text{s.t.} \quad |E(w)| \le \varepsilon

(eq. 10, or eq. 24 with the coordination term of
:class:`~bimanual.attention.interior_point.Objective`) is solved with ``E``, ``∇E`` and
Hessian-vector products from the Riccati recursion of :mod:`._riccati`, ``O(N)`` each.

Method (the dense method's central path, matrix-free)
-----------------------------------------------------
* **Start, barrier, μ schedule, steps.** As :func:`interior_point._barrier`: the start rule of
  ``_initial_point`` (phase I by L-BFGS-B on ``E^2`` when it finds none), the barrier
  ``f - μ Σ[log w + log(U - w)] - μ[log(ε - E) + log(ε + E)]``, ``μ_0 = f(w_0)/n``, the
  constants ``MU_FACTOR``, ``CENTRED_FACTOR``, ``COARSE_TOLERANCE``, the fraction-to-the-
  boundary rule (0.995), the 1e3 growth cap, Armijo backtracking (1e-4, halving) and the
  stall rule.
* **Newton systems.** The barrier Hessian

  .. math:: H = \mathrm{diag}(f'' + μ/w^2 + μ/(U-w)^2) + c_1 \nabla^2 E
                + c_2 \nabla E \nabla E^\top,\quad
            c_1 = μ\Bigl(\frac1{ε-E} - \frac1{ε+E}\Bigr),\quad
            c_2 = μ\Bigl(\frac1{(ε-E)^2} + \frac1{(ε+E)^2}\Bigr)

  is applied, never formed, inside preconditioned conjugate gradients (relative residual
  ``CG_TOLERANCE``). The preconditioner is diagonal plus the rank-one term, inverted by
  Sherman–Morrison: ``c_2`` grows like ``1/μ`` near the constraint and a Jacobi-only CG
  often hit its cap of ``2m`` iterations per step (measured for the full-horizon ``N = 1000``
  task: 23 000 Hessian-vector products per solve with Jacobi alone, about 2 400 with the
  rank-one term). In the diagonal ``K_ii`` (not
  available in ``O(N)``) is replaced by its bound ``min(P_ii / r, 1 / w_i)``.
* **Indefinite H.** Where ``H`` is positive definite the step is the dense method's Newton
  step (to the CG tolerance). On a CG direction ``p`` with ``p^T H p <= 0`` the step length
  along ``p`` uses ``|p^T H p|`` and CG continues (the absolute-value modification applied to
  the Krylov directions); if the result is not a descent direction the preconditioned
  steepest-descent direction is used. This differs from the dense method's
  absolute-eigenvalue modification of the Jacobi-scaled Hessian only where ``H`` is
  indefinite. (Steihaug's rule — stop at the first direction of negative curvature — was
  tried first: with the rank-one preconditioner the full-horizon ``N = 1000`` task meets an
  indefinite ``H`` (one eigenvalue ``-0.024`` of the Jacobi-scaled matrix) on the way to the
  constraint, and the truncated steps stalled there: 694 iterations, not converged.)
* **KKT stage.** After the coarse barrier, entries near a bound are fixed (the thresholds of
  ``interior_point._polish``) and Newton's method is applied to the remaining KKT equations
  with ``|E| = ε`` active (or inactive), each symmetric indefinite Newton system solved by
  MINRES with the same Hessian-vector products, starting from the least-squares multiplier.
  Between Newton solves the active set is corrected (entries that cross a bound are fixed,
  fixed entries with a wrong-signed bound multiplier are released). The point is accepted
  when it satisfies the KKT conditions including the signs of the bound multipliers;
  otherwise the central path is followed to the full tolerance and all guesses are tried.
* **Full problem (24).** As the dense solver, a second start from the tracking optimum on the
  same rows (``q_v[N]`` from a 1-D search, warm barrier ``MU0_FACTOR_WARM``); the better
  certified point is kept.

Everything is ``O(N)`` per Hessian-vector product, so a full-horizon solve costs
``O(N × CG iterations × Newton iterations)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize
from scipy.sparse.linalg import LinearOperator, minres

from ._codes import INFEASIBLE, NOT_CONVERGED, OPTIMAL
from ._riccati import LQKernel
from .solver import SolverOptions

MU_FACTOR = 0.02  # barrier parameter reduction per centring step
MU0_FACTOR = 1.0  # initial barrier parameter: f(w0) / (number of barrier terms)
CENTRED_FACTOR = 1.0  # centred when the Newton decrement^2 <= this * mu
COARSE_TOLERANCE = 1e-2  # barrier gap at which the Newton-KKT stage takes over
MU0_FACTOR_WARM = 1e-2  # initial barrier parameter for a start that is already near-optimal

if TYPE_CHECKING:  # .batch is imported where it is used (it imports the dense solver)
    from .batch import BatchResult, CoordinationArrays, TaskArrays

__all__ = ["LargeSolution", "solve_large", "solve_arrays_large", "CG_TOLERANCE"]

class Objective:
    r"""Separable attention objective ``f(w) = Σ w_i^2 + φ(w_v)``, batched.

    ``φ`` is the coordination term of eq. (24): ``φ = \hat q_{pL}(q_{vR}[N])^2`` with
    (eqs. 19–20, PAPER_NOTES items 3–5)

    .. math:: μ = \frac{q_v}{γ_R + q_v},\quad z_{pL} = α + β μ,\quad
              \hat q_{pL} = γ_L\,\max(0, |z_{pL}|/ε_c - 1).

    Without coordination (``coordination=None``) ``f = w^T w`` (eq. 10). With coordination
    the last column of ``w`` is ``q_v[N]``.
    """

    def __init__(self, coordination: dict[str, np.ndarray] | None = None) -> None:
        self.coordination = coordination

    def estimate(self, qv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``q_hat`` and its first two derivatives with respect to ``q_v`` (eq. 20)."""
        c = self.coordination
        assert c is not None
        gr, gl = c["gamma_right"], c["gamma_left"]
        mu = qv / (gr + qv)  # Eq. (19)
        dmu = gr / (gr + qv) ** 2
        d2mu = -2.0 * gr / (gr + qv) ** 3
        zl = c["alpha"] + c["beta"] * mu  # predicted miss of the opposing paddle
        raw = gl * (np.abs(zl) / c["margin"] - 1.0)  # Eq. (20)
        on = raw > 0
        qhat = np.where(on, raw, 0.0)  # PAPER_NOTES item 3: q_hat = max(0, ...)
        dq_dmu = np.where(on, gl * np.sign(zl) * c["beta"] / c["margin"], 0.0)
        return qhat, dq_dmu * dmu, dq_dmu * d2mu

    def __call__(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f = np.einsum("bi,bi->b", w, w)
        g = 2.0 * w
        h = np.full_like(w, 2.0)
        if self.coordination is not None:
            qhat, d1, d2 = self.estimate(w[:, -1])
            f = f + qhat**2
            g[:, -1] += 2.0 * qhat * d1
            h[:, -1] += 2.0 * d1**2 + 2.0 * qhat * d2
        return f, g, h

    def take(self, index: np.ndarray) -> Objective:
        if self.coordination is None:
            return self
        return Objective({k: v[index] for k, v in self.coordination.items()})

    def coordination_matrix(self) -> np.ndarray:
        """(b, 5) ``[gamma_left, gamma_right, alpha, beta, margin]``, the layout of the
        compiled solver."""
        c = self.coordination
        assert c is not None
        return np.stack([np.broadcast_to(np.asarray(c[k], dtype=float), np.shape(c["alpha"]))
                         for k in ("gamma_left", "gamma_right", "alpha", "beta", "margin")],
                        axis=1)


def _grad_scale(w, gf, lam, ge):
    """Scale of the Lagrangian gradient: the largest of ``|∇f|``, ``|λ ∇E|`` and ``2|w|``
    (the gradient of ``w^T w``), so that a stationary point with tiny gradients is still
    measured relative to the size of the attention."""
    scale = np.maximum(np.abs(gf).max(-1), np.abs(lam[:, None] * ge).max(-1))
    return np.maximum(np.maximum(scale, 2.0 * np.abs(w).max(-1)), 1e-12)


def _kkt_residual(w, upper, gf, ge, err, eps, lam):
    """Relative KKT residual of ``min f  s.t. |E| <= ε, 0 <= w <= U``.

    ``lam`` is the multiplier of ``σE - ε <= 0`` with ``σ = sign(E)``.
    """
    sigma = np.where(err >= 0, 1.0, -1.0)
    lg = gf + (lam * sigma)[:, None] * ge  # gradient of the Lagrangian without bound terms
    scale = _grad_scale(w, gf, lam, ge)
    wmax = np.maximum(w.max(-1, initial=0.0), 1e-300)
    at_lo = w <= 1e-9 * wmax[:, None]
    at_hi = np.isfinite(upper) & (w >= upper * (1 - 1e-9))
    stat = np.where(at_lo, np.maximum(-lg, 0), np.where(at_hi, np.maximum(lg, 0), np.abs(lg)))
    stat = stat.max(-1) / scale
    feas = np.maximum(np.abs(err) - eps, 0.0) / eps
    comp = lam * np.maximum(eps - np.abs(err), 0.0) * np.abs(ge).max(-1) / scale
    return np.maximum.reduce([stat, feas, comp, np.maximum(-lam, 0.0)])


def phase_one_search(fun, upper, i_err, scale, e0, eps):
    """Multi-start L-BFGS-B on ``E^2`` over the box ``[0, upper]`` (``fun`` returns the value
    and gradient of ``E^2``); ``scale`` is the 1-D attention scale ``r / P_NN`` and ``e0`` the
    zero-attention ``|E|``. Returns ``(w, smallest |E|)``; shared by the dense and the O(N)
    paths."""
    m = upper.shape[0]
    bounds = [(0.0, float(u)) if np.isfinite(u) else (0.0, None) for u in upper]
    finite_u = np.where(np.isfinite(upper), upper, 1e12 * scale)
    # E^2 is not convex over the box: several starts (corners, faces, seeded interior points)
    rng = np.random.default_rng(0)
    prof = 0.5 ** np.abs(np.arange(m) - i_err)
    starts = [finite_u, 0.5 * finite_u, np.eye(m)[i_err] * finite_u, prof * finite_u]
    starts += [rng.uniform(0.0, 1.0, m) * finite_u for _ in range(6)]
    best_w, best_e = np.zeros(m), e0
    for w0 in starts:
        res = minimize(fun, w0, jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"ftol": 1e-30, "gtol": 1e-30, "maxiter": 200})
        e = float(np.sqrt(max(res.fun, 0.0)))
        if e < best_e:
            best_w, best_e = np.asarray(res.x, dtype=float), e
        if best_e < 0.5 * eps:
            break
    return best_w, best_e


CG_TOLERANCE = 1e-10  # relative residual of the CG solve of each barrier Newton system
START_PROFILE_STEPS = 60  # floor of the geometric start profile: 0.5**60 (as m = 60 dense)
KKT_TOLERANCE = 1e-6  # relative KKT residual required for status optimal (as solve_batch)


@dataclass
class LargeSolution:
    """Output of :func:`solve_large` for one task (attention space); the fields of
    :class:`~bimanual.attention.interior_point.BatchSolution` for a single task."""

    w: np.ndarray  # (m,)
    status: int  # 0 optimal, 1 infeasible, 2 not converged
    error: float  # E at w
    multiplier: float  # of σE - ε <= 0
    iterations: int  # barrier + Newton-KKT iterations
    kkt: float  # relative KKT residual
    objective: float
    cg_iterations: int = 0  # Hessian-vector products spent in CG / MINRES


class _Problem:
    """One task: evaluator, margin, bounds and objective (batched Objective on one row)."""

    def __init__(self, ev: LQKernel, eps: float, upper: np.ndarray, objective: Objective):
        self.ev, self.eps, self.upper, self.objective = ev, float(eps), upper, objective
        self.m = ev.m
        self.finite = np.isfinite(upper)
        self.hvps = 0

    def fgh(self, w):
        f, g, h = self.objective(w[None])
        return float(f[0]), g[0], h[0]

    def f(self, w):
        return float(self.objective(w[None])[0][0])


def _barrier_value(f, w, upper, finite, err, eps, mu):
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = np.log(w).sum() + np.where(finite, np.log(np.where(finite, upper - w, 1.0)),
                                          0.0).sum()
        logs = logs + math.log(eps - err) + math.log(eps + err) if abs(err) < eps else -np.inf
    val = f - mu * logs
    return val if np.isfinite(val) else np.inf


def _pcg(hv, rhs, prec, rtol, maxiter):
    """Preconditioned CG for ``H x = rhs`` (``prec(x)`` applies the inverse preconditioner).

    On a direction ``p`` of non-positive curvature the step along ``p`` uses ``|p^T H p|``
    (the absolute-value modification of the dense method, restricted to the Krylov
    directions) and CG continues; a direction of (numerically) zero curvature stops it.
    Returns ``(x, iterations, negative_curvature)``.
    """
    x = np.zeros_like(rhs)
    res = rhs.copy()
    zr = prec(res)
    p = zr.copy()
    rz = float(res @ zr)
    r0 = float(np.linalg.norm(rhs))
    negative = False
    if r0 == 0.0:
        return x, 0, False
    for it in range(maxiter):
        hp = hv(p)
        curv = float(p @ hp)
        if not curv > 0.0:
            negative = True
            scale = float(p @ (np.abs(hp)))
            if not abs(curv) > 1e-14 * scale:  # zero curvature: stop (steepest descent)
                return (x if it else zr), it + 1, True
            curv = -curv
            hp = -hp  # keeps the recurrence consistent with the flipped curvature
        alpha = rz / curv
        x += alpha * p
        res -= alpha * hp
        if np.linalg.norm(res) <= rtol * r0:
            return x, it + 1, negative
        zr = prec(res)
        rz_new = float(res @ zr)
        p = zr + (rz_new / rz) * p
        rz = rz_new
    return x, maxiter, negative


def _initial_point(pb: _Problem) -> np.ndarray | None:
    """The start rule of ``interior_point._initial_point`` for one task."""
    ev, m, eps = pb.ev, pb.m, pb.eps
    pnn = max(pb.pdiag[ev.i_err], 1e-12 * ev.r)
    scale = ev.r / pnn
    umin = float(np.min(pb.upper))
    # the geometric profile is floored at its value START_PROFILE_STEPS steps from the
    # collision: unfloored, 0.5^|i - i_err| underflows towards 1e-300 for N ~ 1000, where
    # mu / w^2 overflows (no Newton step at all: the barrier "converged" at the start) or
    # the barrier needs one doubling per halving to lift the entries (hundreds of steps)
    prof = np.maximum(0.5 ** np.abs(np.arange(m) - ev.i_err), 0.5**START_PROFILE_STEPS)
    profiles = [np.ones(m), prof]
    best, best_f = None, np.inf
    for prof in profiles:
        for x in np.arange(-8.0, 14.0):
            v = min(scale * 10.0**x, 0.9 * umin)
            w = v * prof
            if abs(ev.error(w)) < 0.9 * eps:
                f = float(w @ w)
                if f < best_f:
                    best, best_f = w, f
                break
    return best


def _phase_one(pb: _Problem) -> tuple[np.ndarray, float]:
    """``interior_point._phase_one`` with the O(N) evaluator: minimise ``E^2`` over the box."""
    ev, upper = pb.ev, pb.upper

    def fun(w):
        err, ge, _, _ = ev.terms(w)
        return err**2, 2.0 * err * ge

    return phase_one_search(fun, upper, ev.i_err, ev.r / max(pb.pdiag[ev.i_err], 1e-300),
                            abs(float(ev.z[ev.i_err])), pb.eps)


def _barrier(pb: _Problem, w, opts: SolverOptions, tol: float, mu0: float | None = None):
    """``interior_point._barrier`` for one task with matrix-free Newton steps."""
    ev, eps, m = pb.ev, pb.eps, pb.m
    w = w.copy()
    finite, upper = pb.finite, pb.upper
    n_barrier = m + int(finite.sum()) + 2
    f0 = pb.f(w)
    mu = MU0_FACTOR * max(f0, 1e-12) / n_barrier if mu0 is None else float(mu0)
    iters = stalls = 0
    done = False
    kbound = pb.pdiag / ev.r
    for _ in range(opts.max_iterations):
        f, gf, hf = pb.fgh(w)
        err, ge, e, k = ev.terms(w)
        dlo, dhi = eps - err, eps + err
        gap_u = np.where(finite, upper - w, np.inf)
        grad = gf - mu * (1.0 / w - 1.0 / gap_u) + mu * ge * (1.0 / dlo - 1.0 / dhi)
        c1 = mu * (1.0 / dlo - 1.0 / dhi)
        c2 = mu * (1.0 / dlo**2 + 1.0 / dhi**2)
        diag = hf + mu * (1.0 / w**2 + 1.0 / gap_u**2)

        def hv(v, diag=diag, c1=c1, c2=c2, ge=ge):
            pb.hvps += 1
            return diag * v + c1 * ev.hvp(v) + c2 * ge * float(ge @ v)

        # preconditioner: diagonal + the rank-one barrier term (Sherman-Morrison); the
        # rank-one term grows like 1/μ near the constraint and defeats a Jacobi-only CG
        kii = np.minimum(kbound, 1.0 / np.maximum(w, 1e-300))
        pdiag = np.maximum(np.abs(diag) + np.abs(2.0 * c1 * k * e) * kii, 1e-300)
        dg = ge / pdiag
        sm = c2 / (1.0 + c2 * float(ge @ dg))

        def prec(x, pdiag=pdiag, dg=dg, sm=sm):
            return x / pdiag - dg * (sm * float(dg @ x))

        if not (np.all(np.isfinite(grad)) and np.all(np.isfinite(pdiag)) and np.isfinite(sm)):
            step = np.zeros(m)
        else:
            step, _, _ = _pcg(hv, -grad, prec, CG_TOLERANCE, max(2 * m, 50))
            if not float(grad @ step) < 0.0:  # not a descent direction: steepest descent
                step = -prec(grad)
        dec = -float(grad @ step)  # Newton decrement squared
        centred = dec <= CENTRED_FACTOR * mu
        iters += 1
        gap_ok = centred and n_barrier * mu <= tol * max(f, 1e-300)
        if gap_ok or stalls >= 3:
            done = True
            break
        mu_step = mu
        if centred:  # the plain reduction (interior_point.next_mu's floor made the
            mu *= MU_FACTOR  # inexact CG steps of extreme N = 1000 tasks stall)
        # fraction-to-the-boundary and the growth cap of the dense method
        with np.errstate(divide="ignore", invalid="ignore"):
            tlo = np.where(step < 0, -w / step, np.inf)
            thi = np.where(step > 0, gap_u / step, np.inf)
            tmax = min(1.0, 0.995 * min(tlo.min(), thi.min()))
            wscale = np.maximum(w, w.mean())
            tgrow = np.where(step > 0, 1e3 * wscale / step, np.inf).min()
        t = min(tmax, tgrow)
        phi0 = _barrier_value(f, w, upper, finite, err, eps, mu_step)
        accepted = False
        for _ls in range(60):
            wn = w + t * step
            if np.all(wn > 0):
                en = ev.error(wn)
                phin = _barrier_value(pb.f(wn), wn, upper, finite, en, eps, mu_step)
                if abs(en) < eps and phin <= phi0 - 1e-4 * t * dec:
                    accepted = True
                    break
            t *= 0.5
        if accepted:
            w = wn
            stalls = 0
        else:
            stalls += 1
            mu *= 0.1  # no progress at this mu: move on along the central path
    err = ev.error(w)
    lam = mu / (eps - abs(err))  # multiplier of the near side
    return {"w": w, "done": done, "iterations": iters, "lam": lam, "err": err, "mu": mu}


def _kkt_newton(pb: _Problem, wp, lp, free, active, sigma, n_steps):
    """Newton's method on ``∇f + λσ∇E = 0`` (free rows) and ``σE = ε`` (if ``active``),
    fixed entries held; MINRES on each symmetric indefinite system. Returns
    ``(w, λ, iterations, finite)``."""
    ev, eps, m = pb.ev, pb.eps, pb.m
    fi = np.nonzero(free)[0]
    nf = fi.size
    size = nf + int(active)
    kbound = pb.pdiag / ev.r
    nit = 0
    for _ in range(n_steps):
        nit += 1
        _, gf, hf = pb.fgh(wp)
        err, ge, e, k = ev.terms(wp)
        rhs = -(gf + lp * sigma * ge)[fi]
        if active:
            rhs = np.append(rhs, -(sigma * err - eps))

        def mv(x, hf=hf, ge=ge, lp=lp):
            pb.hvps += 1
            v = np.zeros(m)
            v[fi] = x[:nf]
            out = (hf * v + lp * sigma * ev.hvp(v))[fi]
            if active:
                out = out + sigma * ge[fi] * x[nf]
                out = np.append(out, sigma * float(ge[fi] @ x[:nf]))
            return out

        kii = np.minimum(kbound, 1.0 / np.maximum(wp, 1e-300))
        dtop = np.maximum(np.abs(hf + 2.0 * lp * sigma * k * e * kii)[fi], 1e-300)
        pre = dtop
        if active:
            pre = np.append(dtop, max(float(np.sum(ge[fi] ** 2 / dtop)), 1e-300))
        op = LinearOperator((size, size), matvec=mv, dtype=float)
        prec = LinearOperator((size, size), matvec=lambda x, pre=pre: x / pre, dtype=float)
        step, _info = minres(op, rhs, rtol=1e-13, maxiter=max(4 * size, 100), M=prec)
        if not np.all(np.isfinite(step)):
            return wp, lp, nit, False
        wp = wp.copy()
        wp[fi] += step[:nf]
        if active:
            lp = lp + step[nf]
        if np.abs(step[:nf]).max() <= 1e-15 * max(np.abs(wp).max(), 1.0):
            break
    return wp, lp, nit, True


def _kkt_once(pb: _Problem, w, lam, threshold, active, n_steps=20, rounds=6):
    """Newton on the KKT equations with the entries within ``threshold`` of a bound fixed and
    the constraint ``σE = ε`` active or not. Between Newton solves the active set is
    corrected (primal-dual active-set manner): free entries that crossed a bound are fixed
    there, fixed entries whose bound multiplier has the wrong sign are released.
    Returns ``(w, lam, ok, iterations)``."""
    ev, eps, upper = pb.ev, pb.eps, pb.upper
    fixed_lo = w <= threshold
    fixed_hi = pb.finite & (upper - w <= threshold) & ~fixed_lo
    wp = np.where(fixed_lo, 0.0, np.where(fixed_hi, upper, w))
    sigma = 1.0 if ev.error(wp) >= 0 else -1.0
    lp = 0.0
    if active:  # least-squares multiplier from stationarity in the free entries: near the
        # end of the central path mu / (ε - |E|) is dominated by rounding in ε - |E|
        _, gf, _ = pb.fgh(wp)
        _, ge, _, _ = ev.terms(wp)
        fr = ~(fixed_lo | fixed_hi)
        den = float(ge[fr] @ ge[fr])
        lp = -sigma * float(ge[fr] @ gf[fr]) / den if den > 0 else lam
        lp = lp if np.isfinite(lp) and lp > 0 else lam
    nit = 0
    for _round in range(rounds):
        free = ~(fixed_lo | fixed_hi)
        if not free.any():
            return w, lam, False, nit
        wp, lp, k, finite = _kkt_newton(pb, wp, lp, free, active, sigma, n_steps)
        nit += k
        if not (finite and np.isfinite(lp)):
            return w, lam, False, nit
        _, gf, _ = pb.fgh(wp)
        err, ge, _, _ = ev.terms(wp)
        lg = gf + lp * sigma * ge
        gscale = max(np.abs(gf).max(), abs(lp) * np.abs(ge).max(), 2.0 * np.abs(wp).max(),
                     1e-12)
        new_lo = free & (wp <= 0)
        new_hi = free & pb.finite & (wp >= upper)
        release = (fixed_lo & (lg < -1e-7 * gscale)) | (fixed_hi & (lg > 1e-7 * gscale))
        if not (new_lo.any() or new_hi.any() or release.any()):
            break
        fixed_lo = (fixed_lo | new_lo) & ~release
        fixed_hi = (fixed_hi | new_hi) & ~release
        wp = np.where(fixed_lo, 0.0, np.where(fixed_hi, upper, wp))
    else:  # the active set did not settle within `rounds`
        return w, lam, False, nit
    ok = bool(np.all(wp[free] > 0)) and bool(np.all(wp[free] < upper[free]))
    ok = ok and abs(err) <= eps * (1 + 1e-9) and (not active or lp >= 0)
    ok = ok and bool(np.all(lg[fixed_lo] >= -1e-7 * gscale))
    ok = ok and bool(np.all(lg[fixed_hi] <= 1e-7 * gscale))
    ok = ok and bool(np.all(np.abs(lg[free]) <= 1e-7 * gscale))
    return (wp, lp, True, nit) if ok else (w, lam, False, nit)


def _kkt_stage(pb: _Problem, w, lam, mu, err, quick=False):
    """Active-set guesses of ``interior_point._polish`` (thresholds) times both constraint
    guesses (the likelier first, as ``_newton_either``). ``quick``: only the first guess with
    fewer steps (after the coarse barrier, where continuing on the central path is cheaper
    than many failed Newton attempts)."""
    wmax = float(w.max())
    first = (pb.eps - abs(err)) <= 1e-2 * pb.eps
    nit = 0
    thresholds = (10.0 * math.sqrt(mu), 1e-6 * wmax, 1e-4 * wmax, 1e-2 * wmax)
    guesses = [(thresholds[0], first)] if quick else [
        (thr, active) for thr in thresholds for active in (first, not first)]
    steps, rounds = (12, 3) if quick else (20, 6)
    for thr, active in guesses:
        wn, ln, ok, k = _kkt_once(pb, w, lam, thr, active, n_steps=steps, rounds=rounds)
        nit += k
        if ok:
            return wn, ln, True, nit
    return w, lam, False, nit


def solve_large(ev: LQKernel, eps: float, upper: np.ndarray | float = math.inf,
                objective: Objective | None = None,
                options: SolverOptions | None = None) -> LargeSolution:
    r"""Solve one attention problem with ``O(N)`` kernel evaluations.

    .. math:: \min_{0 \le w \le U} f(w) \quad\text{s.t.}\quad |E(w)| \le ε

    Parameters
    ----------
    ev : LQKernel
        The task's kernel (horizon, free steps, velocity row, ``z``, ``r``).
    eps : float
        Margin ``ε > 0`` (m).
    upper : float or (m,) ndarray
        Bound on each weight (``inf`` for none).
    objective : Objective, optional
        A one-task :class:`~bimanual.attention.interior_point.Objective`; default
        ``f = w^T w``. With coordination the velocity row must be present.
    options : SolverOptions, optional
        ``tolerance`` and ``max_iterations`` as for the dense method (``backend`` is ignored).

    Returns
    -------
    LargeSolution
        ``status`` 0 when the relative KKT residual is ``<= 1e-6`` and ``|E| <= ε``,
        1 infeasible (ball out of reach), 2 not converged.
    """
    opts = options or SolverOptions()
    objective = objective or Objective()
    m = ev.m
    upper = np.broadcast_to(np.asarray(upper, dtype=float), (m,)).copy()
    pb = _Problem(ev, eps, upper, objective)
    pb.pdiag = ev.position_gram_diag()
    zn = float(ev.z[ev.i_err])
    w_zero = np.zeros(m)
    with np.errstate(all="ignore"):
        if objective.coordination is None and abs(zn) <= eps:
            return LargeSolution(w_zero, OPTIMAL, zn, 0.0, 0, 0.0, 0.0)
        if pb.pdiag[ev.i_err] <= 0.0:  # N = 2: E is constant
            return LargeSolution(w_zero, INFEASIBLE, zn, 0.0, 0, 0.0, 0.0)
        w0 = _initial_point(pb)
        if w0 is None:
            wt, et = _phase_one(pb)
            if et < eps * (1 - 1e-9):
                lo = 1e-9 * max(wt.max(), 1e-300)
                w0 = np.maximum(np.clip(wt, lo, np.where(pb.finite, upper * (1 - 1e-9),
                                                         np.inf)), lo)
                if abs(ev.error(w0)) >= eps:
                    w0 = None
            if w0 is None:
                return LargeSolution(wt, INFEASIBLE, ev.error(wt), 0.0, 0, math.nan, pb.f(wt))
        sol = _two_stage(pb, w0, opts)
        if objective.coordination is not None:
            # second start (as the dense solver): the tracking optimum, warm barrier
            w1 = _coordination_start(pb, opts)
            if w1 is not None:
                n_barrier = m + int(pb.finite.sum()) + 2
                mu0 = MU0_FACTOR_WARM * max(pb.f(w1), 1e-12) / n_barrier
                sol2 = _two_stage(pb, w1, opts, mu0=mu0)
                sol2.iterations += sol.iterations
                if sol2.status == OPTIMAL and (sol.status != OPTIMAL
                                               or sol2.objective < sol.objective):
                    sol = sol2
                else:
                    sol.iterations = sol2.iterations
            sol.cg_iterations = pb.hvps
        return sol


def _coordination_start(pb: _Problem, opts) -> np.ndarray | None:
    """``interior_point._coordination_start`` for one task: the tracking optimum (``f = w^T
    w`` on the same rows) moved strictly inside, with ``q_v[N]`` from a 1-D search of the
    full objective. The full problem (24) can have local minima on both sides of the ball;
    the tracking optimum approaches it from the near side."""
    ev, eps, upper = pb.ev, pb.eps, pb.upper
    track = solve_large(ev, eps, upper, Objective(), opts)
    if track.status != OPTIMAL:
        return None
    tiny = 1e-6 * ev.r / max(pb.pdiag[ev.i_err], 1e-12 * ev.r)
    w = np.maximum(track.w, tiny)
    gr = float(pb.objective.coordination["gamma_right"][0])
    best, best_f = None, np.inf
    for grow in (1.05, 1.5, 4.0):
        for g in np.geomspace(1e-3, 1e3, 25):  # q_v[N] by a 1-D search of the objective
            cand = np.minimum(w * grow, 0.9 * upper)
            cand[-1] = min(g * gr, 0.9 * upper[-1])
            f = pb.f(cand)
            if f < best_f and abs(ev.error(cand)) < 0.9 * eps:
                best, best_f = cand, f
    return best


def _two_stage(pb: _Problem, w0, opts, mu0=None):
    coarse = max(opts.tolerance, COARSE_TOLERANCE)
    st = _barrier(pb, w0, opts, coarse, mu0=mu0)
    iters = st["iterations"]
    w, lam, ok, nit = _kkt_stage(pb, st["w"], st["lam"], st["mu"], st["err"], quick=True)
    iters += nit
    if not ok:  # the central path to the full tolerance, then the KKT stage again
        st = _barrier(pb, st["w"], opts, opts.tolerance, mu0=st["mu"])
        iters += st["iterations"]
        w, lam, ok, nit = _kkt_stage(pb, st["w"], st["lam"], st["mu"], st["err"])
        iters += nit
    f, gf, _ = pb.fgh(w)
    err, ge, _, _ = pb.ev.terms(w)
    kkt = float(_kkt_residual(w[None], pb.upper[None], gf[None], ge[None], np.array([err]),
                              np.array([pb.eps]), np.array([lam]))[0])
    conv = kkt <= KKT_TOLERANCE and abs(err) <= pb.eps * (1 + 1e-9)
    return LargeSolution(w, OPTIMAL if conv else NOT_CONVERGED, err, float(lam), int(iters),
                         kkt, f, pb.hvps)


def _task_kernel(tasks: TaskArrays, i: int, terms) -> tuple[LQKernel, np.ndarray, np.ndarray]:
    """Kernel of task ``i`` with the closed forms of :mod:`.batch` (no lifted matrices):
    returns ``(LQKernel, free velocities, free positions)`` (zero-input, ``t = 2..N``)."""
    from .batch import TaskArrays, _free_response

    n, k = tasks.horizon, tasks.free_dims
    sub = TaskArrays(n, *(getattr(tasks, f)[i:i + 1] for f in TaskArrays._ARRAYS[:7]),
                     attention_dims=tasks.attention_dims,
                     max_attention=tasks.max_attention[i:i + 1])
    fv, fp = _free_response(sub)
    ball = sub.ball_trajectory()[0]
    z = ball[n - k:] - fp[0, n - 1 - k:]  # z_p[t] = e_1^T ξ_p[t] - e_p^T A^{t-1} x[1]
    if terms is not None:
        z = np.append(z, terms.velocity_target[i] - fv[0, -1])
    ev = LQKernel(float(tasks.damping[i]), n, k, terms is not None, z,
                  float(tasks.control_penalty[i]))
    return ev, fv[0], fp[0]


def solve_arrays_large(tasks: TaskArrays, coords: CoordinationArrays | None = None,
                       options: SolverOptions | None = None) -> BatchResult:
    r""":func:`~bimanual.attention.batch.solve_arrays` with the ``O(N)`` path, one task at a
    time; the same :class:`~bimanual.attention.batch.BatchResult` (inputs ``u`` and states
    from the Riccati rollout instead of dense eq. 9)."""
    from .batch import BatchResult, _empty_result, coordination_arrays_terms

    terms = coordination_arrays_terms(tasks, coords) if coords is not None else None
    b, n, k = len(tasks), tasks.horizon, tasks.free_dims
    if b == 0:
        return _empty_result(tasks)
    qp = np.zeros((b, n - 1))
    qv, qhat = np.zeros(b), np.zeros(b)
    u = np.zeros((b, n - 1))
    x_p, x_v = np.zeros((b, n - 1)), np.zeros((b, n - 1))
    status, iters = np.zeros(b, dtype=int), np.zeros(b, dtype=int)
    kkt, lam = np.zeros(b), np.zeros(b)
    for i in range(b):
        ev, fv, fp = _task_kernel(tasks, i, terms)
        obj = (Objective({key: v[i:i + 1] for key, v in terms.as_arrays().items()})
               if terms is not None else Objective())
        sol = solve_large(ev, float(tasks.margin[i]), float(tasks.max_attention[i]), obj,
                          options)
        w = sol.w
        ev.factor(w)
        ui, vel, pos = ev.control()  # eq. (9) by the Riccati rollout
        u[i] = ui
        x_v[i], x_p[i] = fv + vel[1:], fp + pos[1:]  # eq. (2)
        qp[i, n - 1 - k:] = w[:k]
        if terms is not None:
            qv[i] = w[-1]
            qhat[i] = obj.estimate(w[-1:])[0][0]  # eq. (20)
        status[i], iters[i], kkt[i], lam[i] = sol.status, sol.iterations, sol.kkt, sol.multiplier
    cost = np.einsum("bi,bi->b", qp, qp)
    r = tasks.control_penalty
    return BatchResult(
        attention=qp, velocity_attention=qv, estimated_next_attention=qhat, cost=cost,
        objective=cost + qv**2 + qhat**2, error=tasks.ball_at_collision - x_p[:, -1],
        control=u, control_cost=r * np.einsum("bi,bi->b", u, u),
        paddle_position=x_p, paddle_velocity=x_v, status=status, iterations=iters,
        kkt_residual=np.nan_to_num(kkt, nan=0.0), multiplier=lam,
        horizon=n, attention_dims=k, margin=tasks.margin, max_attention=tasks.max_attention)
