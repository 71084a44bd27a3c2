r"""The upper-layer solver: a batched primal barrier (interior-point) method (paper §V-A).

Problem (eq. 10, and eq. 24 with a separable objective term for ``q_v[N]``)

.. math:: \min_{0 \le w \le U} f(w) \quad \text{s.t.} \quad |E(w)| \le \varepsilon

where ``w`` holds the free attention weights (attention space, see :mod:`._kernel`).

Method
------
* **Start.** The feasible region "opens up to infinity" (paper §V-A): the smallest ``V`` on a
  geometric grid with ``|E(V 1)| < 0.9 ε`` (and ``V < U``) is a strictly feasible start. When
  none exists (only with a bound ``U``, or when no input reaches ``x_p[N]``), a phase-I
  bound-constrained minimisation of ``E^2`` decides feasibility; a ball that stays out of
  reach is reported ``infeasible`` with the smallest reachable ``|E|``.
* **Barrier.** Newton's method on
  ``f(w) - μ Σ[log w_i + log(U_i - w_i)] - μ[log(ε - E) + log(ε + E)]`` with the exact
  Hessian of ``E``; indefinite curvature is handled by taking absolute eigenvalues of the
  Jacobi-scaled Hessian, and steps are damped by a fraction-to-the-boundary rule and an
  Armijo backtracking line search that keeps every iterate strictly feasible (the paper's
  "adaptive step size"). ``μ`` falls by 10x whenever the Newton decrement is below ``μ``.
* **Polish.** Once ``μ`` is below the tolerance, entries at a bound are fixed and Newton's
  method is applied to the remaining KKT equations with ``|E| = ε`` active. The polished point
  is kept only if it satisfies the KKT conditions, including the signs of the bound
  multipliers; then entries that are zero in the solution are exactly zero.

All tasks of a batch are advanced together with array operations; tasks that have finished
are frozen by masks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from ._compiled import (
    GAP_TARGET,
    HAVE_NUMBA,
    coordination_grid_compiled,
    initial_points_compiled,
    solve_compiled,
    solve_full_compiled,
    solve_tracking_compiled,
)
from ._kernel import error_only, error_terms
from ._newton import _solve_each, newton_kkt

__all__ = ["SolverOptions", "Objective", "solve_batch", "BatchSolution"]

# status codes of the batch solver
OPTIMAL, INFEASIBLE, NOT_CONVERGED = 0, 1, 2
MU_FACTOR = 0.02  # barrier parameter reduction per centring step
MU0_FACTOR = 1.0  # initial barrier parameter: f(w0) / (number of barrier terms)
CENTRED_FACTOR = 1.0  # centred when the Newton decrement^2 <= this * mu
COARSE_TOLERANCE = 1e-2  # barrier gap at which the Newton-KKT stage takes over
ACTIVE_FRACTION = 1e-2  # |E| within this fraction of ε counts as the active side
MU0_FACTOR_WARM = 1e-2  # initial barrier parameter for a start that is already near-optimal


def next_mu(mu, f, n_barrier, tol):
    """The barrier parameter after a centred step: ``mu * MU_FACTOR``, but not below
    ``GAP_TARGET * tol * f / n_barrier`` — the last reduction of a stage lands just inside
    its gap target (``n mu <= tol f``) instead of overshooting it, which would only add
    centring steps. Works on scalars and arrays."""
    return np.maximum(mu * MU_FACTOR, GAP_TARGET * tol * np.maximum(f, 1e-300) / n_barrier)


@dataclass(frozen=True)
class SolverOptions:
    """Options of the interior-point method.

    Attributes
    ----------
    tolerance : float
        Relative tolerance on the barrier duality gap ``n μ / f`` and on the KKT residual.
    max_iterations : int
        Newton iterations of the barrier phase.
    polish : bool
        Finish with an active-set Newton step on the KKT equations.
    backend : {"auto", "compiled", "numpy"}
        ``"compiled"`` runs the numba-compiled fast path (:mod:`._compiled`, needs the
        ``fast`` extra) and hands the tasks it cannot certify to the NumPy implementation;
        ``"numpy"`` uses only the NumPy implementation; ``"auto"`` picks ``"compiled"`` when
        numba is installed.
    """

    tolerance: float = 1e-9
    max_iterations: int = 300
    polish: bool = True
    backend: str = "auto"

    def __post_init__(self) -> None:
        if not (0 < self.tolerance < 1):
            raise ValueError(f"SolverOptions.tolerance must be in (0, 1), got {self.tolerance}")
        if int(self.max_iterations) < 1:
            raise ValueError(
                f"SolverOptions.max_iterations must be >= 1, got {self.max_iterations}"
            )
        if self.backend not in ("auto", "compiled", "numpy"):
            raise ValueError("SolverOptions.backend must be 'auto', 'compiled' or 'numpy', "
                             f"got {self.backend!r}")
        if self.backend == "compiled" and not HAVE_NUMBA:
            raise ValueError("SolverOptions.backend='compiled' needs numba: "
                             "pip install bimanual[fast]")


def compiled_settings(options: SolverOptions) -> dict:
    """The keyword arguments of the compiled drivers (:mod:`._compiled`) for ``options``."""
    return dict(tolerance=max(options.tolerance, 1e-12),
                coarse=max(options.tolerance, COARSE_TOLERANCE),
                max_iter=options.max_iterations, mu_factor=MU_FACTOR,
                centred_factor=CENTRED_FACTOR, mu0_factor=MU0_FACTOR,
                active_fraction=ACTIVE_FRACTION)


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


@dataclass
class BatchSolution:
    """Raw output of :func:`solve_batch` (attention space)."""

    w: np.ndarray  # (b, m)
    status: np.ndarray  # (b,) int
    error: np.ndarray  # (b,)
    multiplier: np.ndarray  # (b,)
    iterations: np.ndarray  # (b,) int
    kkt: np.ndarray  # (b,)
    objective: np.ndarray  # (b,)


def _barrier_value(f, w, upper, err, eps, mu):
    finite = np.isfinite(upper)
    ub = np.where(finite, upper - w, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = np.log(w).sum(-1) + np.where(finite, np.log(ub), 0.0).sum(-1)
        logs = logs + np.log(eps - err) + np.log(eps + err)
    val = f - mu * logs
    return np.where(np.isfinite(val), val, np.inf)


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


def _initial_point(p, z, r, eps, upper, i_err):
    """A strictly feasible start ``V d`` (``|E| < 0.9 ε``, ``V d < U``) for a grid of ``V``;
    NaN rows where none exists."""
    b, m = z.shape
    pnn = np.maximum(p[:, i_err, i_err], 1e-12 * r)
    scale = r / pnn  # the 1-D attention scale gamma of eq. (20)
    exps = np.arange(-8.0, 14.0)
    near_bound = (0.99, 0.999)  # fractions of the bound tried after the grid (bounded tasks)
    # two profiles: uniform, and geometric towards the collision (attention concentrates at
    # the end of the flight); the cheaper strictly feasible candidate wins
    profiles = [np.ones(m), 0.5 ** np.abs(np.arange(m) - i_err)]
    best = np.full((b, m), np.nan)
    best_f = np.full(b, np.inf)
    umin = np.min(upper, axis=-1)
    def consider(idx, w):  # keep strictly feasible candidates that are cheaper
        err = error_only(p[idx], z[idx], w, r[idx], i_err)
        good = np.abs(err) < 0.9 * eps[idx]
        f = np.einsum("bi,bi->b", w, w)
        better = good & (f < best_f[idx])
        best[idx[better]] = w[better]
        best_f[idx[better]] = f[better]
        return good

    for prof in profiles:
        found = np.zeros(b, dtype=bool)
        for x in exps:
            idx = np.nonzero(~found)[0]
            if idx.size == 0:
                break
            v = np.minimum(scale[idx] * 10.0**x, 0.9 * umin[idx])
            found[idx[consider(idx, v[:, None] * prof)]] = True
        for frac in near_bound:
            idx = np.nonzero(~found & np.isfinite(umin))[0]
            if idx.size == 0:
                break
            found[idx[consider(idx, (frac * umin[idx])[:, None] * prof)]] = True
    return best


def _coordination_start(p, z, r, eps, upper, i_err, objective):
    """Second start for the full problem (24): the tracking optimum (eq. 10, no coordination
    term) on the same rows, moved strictly inside the feasible region.

    The full problem can have local minima on both sides of the ball (``E = +ε`` and
    ``E = -ε``): the central path from the uniform start may end on the far side, while the
    tracking optimum approaches the ball from the near side (for eq. 10 the optimum always has
    ``sign E = sign z_N``). NaN rows where no strictly feasible point is found."""
    b, m = z.shape
    track = solve_batch(p, z, r, eps, upper, i_err, Objective(),
                        SolverOptions(polish=False))
    w = np.where(track.status[:, None] == OPTIMAL, track.w, np.nan)
    tiny = 1e-6 * r / np.maximum(p[:, i_err, i_err], 1e-12 * r)
    w = np.maximum(w, tiny[:, None])
    c = objective.coordination
    if HAVE_NUMBA:
        return coordination_grid_compiled(p, z, r, eps, upper, i_err,
                                          objective.coordination_matrix(), w)
    out = np.full((b, m), np.nan)
    best_f = np.full(b, np.inf)
    gr = c["gamma_right"]
    for grow in (1.05, 1.5, 4.0):
        for g in np.geomspace(1e-3, 1e3, 25):  # q_v[N] by a 1-D search of the objective
            cand = np.minimum(w * grow, 0.9 * upper)
            cand[:, -1] = np.minimum(g * gr, 0.9 * upper[:, -1])
            err = error_only(p, z, np.nan_to_num(cand), r, i_err)
            f = objective(np.nan_to_num(cand))[0]
            ok = ~np.isnan(cand[:, 0]) & (np.abs(err) < 0.9 * eps) & (f < best_f)
            out[ok], best_f[ok] = cand[ok], f[ok]
    return out


def _phase_one(p, z, r, eps, upper, i_err):
    """Minimise ``E^2`` over the box for one task. Returns ``(w, |E|)``."""

    def fun(w):
        err, ge, _, _ = error_terms(p[None], z[None], w[None], r[None], i_err, hessian=False)
        return float(err[0] ** 2), 2.0 * err[0] * ge[0]

    return phase_one_search(fun, upper, i_err, r / max(p[i_err, i_err], 1e-300),
                            abs(float(z[i_err])), eps)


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


def _polish(p, z, r, eps, upper, i_err, objective, w, lam, mu):
    """Active-set Newton on the KKT equations; returns polished ``(w, lam, ok)``.

    The active bounds are guessed from the barrier point with several thresholds (an
    entry the solution leaves at zero sits near ``sqrt(μ)`` in the barrier solution); the
    first guess whose Newton solution satisfies the KKT conditions is kept.
    """
    b, m = w.shape
    ok_any = np.zeros(b, dtype=bool)
    w_out, lam_out = w.copy(), lam.copy()
    wmax = w.max(-1)
    for thr in (10.0 * np.sqrt(mu), 1e-6 * wmax, 1e-4 * wmax, 1e-2 * wmax):
        todo = np.nonzero(~ok_any)[0]
        if todo.size == 0:
            break
        wp, lp, ok = _polish_once(p[todo], z[todo], r[todo], eps[todo], upper[todo], i_err,
                                  objective.take(todo), w[todo], lam[todo], thr[todo])
        sel = todo[ok]
        w_out[sel], lam_out[sel] = wp[ok], lp[ok]
        ok_any[sel] = True
    return w_out, lam_out, ok_any


def _polish_once(p, z, r, eps, upper, i_err, objective, w, lam, threshold, n_steps=12):
    b, m = w.shape
    fixed_lo = w <= threshold[:, None]
    fixed_hi = np.isfinite(upper) & (upper - w <= threshold[:, None]) & ~fixed_lo
    free = ~(fixed_lo | fixed_hi)
    wp = np.where(fixed_lo, 0.0, np.where(fixed_hi, upper, w))
    err0 = error_only(p, z, wp, r, i_err)
    sigma = np.where(err0 >= 0, 1.0, -1.0)
    active = (lam > 0) & (eps - np.abs(err0) <= 1e-4 * eps)
    lp = np.where(active, lam, 0.0)
    eye = np.eye(m + 1)
    broken = np.zeros(b, dtype=bool)
    for _ in range(n_steps):
        f, gf, hf = objective(wp)
        err, ge, he, _ = error_terms(p, z, wp, r, i_err)
        res_w = np.where(free, gf + (lp * sigma)[:, None] * ge, 0.0)
        res_c = np.where(active, sigma * err - eps, 0.0)
        jac = np.zeros((b, m + 1, m + 1))
        jac[:, :m, :m] = (lp * sigma)[:, None, None] * he
        jac[:, np.arange(m), np.arange(m)] += hf
        jac[:, :m, m] = sigma[:, None] * ge
        jac[:, m, :m] = sigma[:, None] * ge
        # rows/cols of fixed variables and of an inactive constraint become identity
        keep = np.concatenate([free, active[:, None]], axis=1)
        km = keep[:, :, None] & keep[:, None, :]
        jac = np.where(km, jac, eye)
        rhs = -np.concatenate([res_w, res_c[:, None]], axis=1)
        step, singular = _solve_each(jac, rhs)
        broken |= singular
        step = np.where(keep, step, 0.0)
        wp = wp + step[:, :m]
        lp = lp + step[:, m]
        if not np.all(np.isfinite(wp)):
            break
        if np.abs(step).max() <= 1e-15 * max(np.abs(wp).max(), 1.0):
            break
    f, gf, hf = objective(wp)
    err, ge, _, _ = error_terms(p, z, wp, r, i_err, hessian=False)
    lg = gf + (lp * sigma)[:, None] * ge
    gscale = _grad_scale(wp, gf, lp, ge)
    ok = np.all(np.isfinite(wp), axis=-1) & np.isfinite(lp) & ~broken
    ok &= np.all(np.where(free, wp > 0, True), axis=-1)
    ok &= np.all(np.where(free, wp < upper, True), axis=-1)
    ok &= np.abs(err) <= eps * (1 + 1e-9)
    ok &= ~active | (lp >= 0)
    ok &= np.all(np.where(fixed_lo, lg >= -1e-7 * gscale[:, None], True), axis=-1)
    ok &= np.all(np.where(fixed_hi, lg <= 1e-7 * gscale[:, None], True), axis=-1)
    ok &= np.all(np.where(free, np.abs(lg) <= 1e-7 * gscale[:, None], True), axis=-1)
    return np.where(ok[:, None], wp, w), np.where(ok, lp, lam), ok


def solve_batch(
    p: np.ndarray,
    z: np.ndarray,
    r: np.ndarray,
    eps: np.ndarray,
    upper: np.ndarray,
    i_err: int,
    objective: Objective,
    options: SolverOptions | None = None,
    history: list[np.ndarray] | None = None,
) -> BatchSolution:
    """Solve a batch of attention problems in attention space.

    Parameters
    ----------
    p : (b, m, m)
        ``P = C C^T`` for the weighted rows ``C``.
    z : (b, m)
        Zero-input tracking errors of those rows (m).
    r : (b,)
        Control penalties ``r > 0``.
    eps : (b,)
        Margins ``ε > 0`` (m).
    upper : (b, m)
        Upper bounds on each weight (``inf`` for none).
    i_err : int
        Row of ``x_p[N]`` (the collision error ``E``).
    objective : Objective
    options : SolverOptions, optional
    history : list, optional
        If given, the iterates ``w`` (``(b_run, m)`` arrays) are appended to it: the
        solver's path, e.g. for the paper's Fig. 4.
    """
    # non-finite intermediate values are detected and handled explicitly (masks)
    with np.errstate(all="ignore"):
        return _solve_batch(p, z, r, eps, upper, i_err, objective, options, history)


def _solve_batch(p, z, r, eps, upper, i_err, objective, options, history):
    opts = options or SolverOptions()
    p, z = np.asarray(p, float), np.asarray(z, float)
    r, eps, upper = np.asarray(r, float), np.asarray(eps, float), np.asarray(upper, float)
    b, m = z.shape
    out_w = np.zeros((b, m))
    status = np.full(b, NOT_CONVERGED)
    iters = np.zeros(b, dtype=int)
    lam_out = np.zeros(b)
    err_out = z[:, i_err].copy()
    f_known = np.full(b, np.nan)  # filled by the compiled path
    kkt_known = np.full(b, np.nan)

    # q = 0 already feasible for the pure tracking objective: zero attention is optimal
    if objective.coordination is None:
        trivial = np.abs(z[:, i_err]) <= eps
        status[trivial] = OPTIMAL
    else:
        trivial = np.zeros(b, dtype=bool)

    todo = np.nonzero(~trivial)[0]
    use_compiled = (opts.backend == "compiled" or (opts.backend == "auto" and HAVE_NUMBA))
    if use_compiled and history is None and todo.size:
        # the whole compiled method per task in one call (start rule and, for eq. 24, both
        # starts); what it cannot certify continues below on the general path
        kw = compiled_settings(opts)
        args = (p[todo], z[todo], r[todo], eps[todo], upper[todo], i_err)
        if objective.coordination is None:
            wc, lc, dc, itc, fc, ec, kc = solve_tracking_compiled(*args, **kw)
        else:
            wc, lc, dc, itc, fc, ec, kc = solve_full_compiled(
                *args, objective.take(todo).coordination_matrix(), mu0_warm=MU0_FACTOR_WARM,
                **kw)
        t = todo[dc]
        out_w[t], lam_out[t], iters[t] = wc[dc], lc[dc], itc[dc]
        err_out[t], f_known[t], kkt_known[t] = ec[dc], fc[dc], kc[dc]
        status[t] = OPTIMAL
        todo = todo[~dc]
    start = initial_points_compiled if use_compiled and history is None else _initial_point
    w0 = start(p[todo], z[todo], r[todo], eps[todo], upper[todo], i_err)
    for j in np.nonzero(np.isnan(w0[:, 0]))[0]:  # phase I: rare, one task at a time
        t = todo[j]
        if p[t, i_err, i_err] <= 0.0:  # no input reaches x_p[N] (N = 2): E is constant
            wt, et = np.zeros(m), abs(float(z[t, i_err]))
        else:
            wt, et = _phase_one(p[t], z[t], r[t], eps[t], upper[t], i_err)
        if et < eps[t] * (1 - 1e-9):
            lo = 1e-9 * max(wt.max(), 1e-300)
            w0[j] = np.clip(wt, lo, np.where(np.isfinite(upper[t]), upper[t] * (1 - 1e-9), np.inf))
            w0[j] = np.maximum(w0[j], lo)
            if abs(error_only(p[t][None], z[t][None], w0[j][None], r[t:t + 1], i_err)[0]) >= eps[t]:
                w0[j] = np.nan
        else:
            w0[j] = np.nan
            out_w[t] = np.where(np.diagonal(p[t]) > 0, wt, 0.0)  # entries with no effect: 0
            err_out[t] = error_only(p[t][None], z[t][None], wt[None], r[t:t + 1], i_err)[0]
            status[t] = INFEASIBLE
    run = todo[~np.isnan(w0[:, 0])]
    w0 = w0[~np.isnan(w0[:, 0])]
    starts = [w0]
    if objective.coordination is not None and run.size and history is None:
        starts.append(_coordination_start(p[run], z[run], r[run], eps[run], upper[run], i_err,
                                          objective.take(run)))
    if run.size and use_compiled and history is None:
        sub = objective.take(run)
        coord = None if sub.coordination is None else sub.coordination_matrix()
        certified = np.zeros(run.size, dtype=bool)
        for k_start, ws in enumerate(starts):
            ok_start = ~np.isnan(ws[:, 0])
            sel = np.nonzero(ok_start)[0]
            if sel.size == 0:
                continue
            wc, lc, okc, itc, fc, ec, kc = solve_compiled(
                p[run[sel]], z[run[sel]], r[run[sel]], eps[run[sel]], upper[run[sel]], i_err,
                None if coord is None else coord[sel], ws[sel],
                tolerance=max(opts.tolerance, 1e-12),
                coarse=max(opts.tolerance, COARSE_TOLERANCE), max_iter=opts.max_iterations,
                mu_factor=MU_FACTOR, centred_factor=CENTRED_FACTOR,
                mu0_factor=MU0_FACTOR if k_start == 0 else MU0_FACTOR_WARM,
                active_fraction=ACTIVE_FRACTION)
            okc = okc & (kc <= 1e-6) & (np.abs(ec) <= eps[run[sel]] * (1 + 1e-9))
            # keep the best certified point over the starts
            better = okc & ~(f_known[run[sel]] <= fc)
            t = run[sel[better]]
            out_w[t], lam_out[t], iters[t] = wc[better], lc[better], itc[better]
            err_out[t], f_known[t], kkt_known[t] = ec[better], fc[better], kc[better]
            status[t] = OPTIMAL
            certified[sel[okc]] = True
        run = run[~certified]
        starts = [ws[~certified] for ws in starts]
    if run.size:
        f_prev = np.full(run.size, np.inf)
        for k, ws in enumerate(starts):
            ok_start = ~np.isnan(ws[:, 0])
            sel = np.nonzero(ok_start)[0]
            if sel.size == 0:
                continue
            idx = run[sel]
            sol = _two_stage(p[idx], z[idx], r[idx], eps[idx], upper[idx], i_err,
                             objective.take(idx), ws[sel], opts, history if k == 0 else None,
                             mu0_factor=MU0_FACTOR if k == 0 else MU0_FACTOR_WARM)
            f_new = objective.take(idx)(sol["w"])[0]
            first = k == 0
            take = np.ones(sel.size, dtype=bool) if first else (
                (sol["status"] == OPTIMAL) & ((status[idx] != OPTIMAL) | (f_new < f_prev[sel])))
            t = idx[take]
            out_w[t], status[t], iters[t] = sol["w"][take], sol["status"][take], \
                sol["iterations"][take]
            lam_out[t], err_out[t] = sol["lam"][take], sol["err"][take]
            f_prev[sel[take]] = f_new[take]
    f, err, kkt = f_known, err_out, kkt_known
    rest = np.nonzero(np.isnan(kkt_known))[0]  # everything not finished by the compiled path
    if rest.size:
        fr, gf, _ = objective.take(rest)(out_w[rest])
        er, ge, _, _ = error_terms(p[rest], z[rest], out_w[rest], r[rest], i_err,
                                   hessian=False)
        f[rest], err[rest] = fr, er
        kkt[rest] = _kkt_residual(out_w[rest], upper[rest], gf, ge, er, eps[rest],
                                  lam_out[rest])
    kkt = np.where(trivial, 0.0, kkt)
    kkt = np.where(status == INFEASIBLE, np.nan, kkt)
    conv = (status != INFEASIBLE) & (kkt <= 1e-6) & (np.abs(err) <= eps * (1 + 1e-9))
    status = np.where(status == INFEASIBLE, INFEASIBLE, np.where(conv, OPTIMAL, NOT_CONVERGED))
    return BatchSolution(out_w, status, err, lam_out, iters, np.nan_to_num(kkt, nan=0.0), f)


def _newton_either(p, z, r, eps, upper, i_err, objective, w, err):
    """Newton-KKT from ``w`` with the constraint guessed active when ``|E|`` is within
    ``ACTIVE_FRACTION`` of ``ε``; tasks that fail are retried with the other guess."""
    sigma = np.where(err >= 0, 1.0, -1.0)
    active = (eps - np.abs(err)) <= ACTIVE_FRACTION * eps
    wn, lam, conv, nit = newton_kkt(p, z, r, eps, upper, i_err, objective, w0=w,
                                    active=active, sigma=sigma)
    again = np.nonzero(~conv)[0]
    if again.size:
        w2, lam2, conv2, nit2 = newton_kkt(p[again], z[again], r[again], eps[again],
                                           upper[again], i_err, objective.take(again),
                                           w0=w[again], active=~active[again],
                                           sigma=sigma[again])
        sel = again[conv2]
        wn[sel], lam[sel], conv[sel] = w2[conv2], lam2[conv2], True
        nit[again] += nit2
    return wn, lam, conv, nit


def _two_stage(p, z, r, eps, upper, i_err, objective, w0, opts, history=None,
               mu0_factor=None):
    """Barrier to a coarse gap (the central path picks the basin of the optimum), then
    active-set Newton on the KKT equations; tasks the Newton stage does not certify continue
    on the central path to the full tolerance and are polished."""
    coarse = max(opts.tolerance, COARSE_TOLERANCE)
    mu0 = None
    if mu0_factor is not None:
        n_barrier = w0.shape[1] + np.isfinite(upper).sum(-1) + 2
        mu0 = mu0_factor * np.maximum(objective(w0)[0], 1e-12) / n_barrier
    st1 = _barrier(p, z, r, eps, upper, i_err, objective, w0, opts, history,
                   tolerance=coarse, polish=False, mu0=mu0)
    wn, lam, conv, nit = _newton_either(p, z, r, eps, upper, i_err, objective, st1["w"],
                                        st1["err"])
    out = {"w": wn, "status": np.where(conv, OPTIMAL, NOT_CONVERGED),
           "iterations": st1["iterations"] + nit, "lam": lam,
           "err": error_only(p, z, wn, r, i_err)}
    rest = np.nonzero(~conv)[0]
    if rest.size:
        st2 = _barrier(p[rest], z[rest], r[rest], eps[rest], upper[rest], i_err,
                       objective.take(rest), st1["w"][rest], opts, None,
                       mu0=st1["mu"][rest])
        for key in ("w", "status", "lam", "err"):
            out[key][rest] = st2[key]
        out["iterations"][rest] += st2["iterations"]
        # a last Newton attempt from the end of the central path
        w3, lam3, conv3, nit3 = _newton_either(p[rest], z[rest], r[rest], eps[rest],
                                               upper[rest], i_err, objective.take(rest),
                                               st2["w"], st2["err"])
        f2 = objective.take(rest)(st2["w"])[0]
        f3 = objective.take(rest)(w3)[0]
        take = conv3 & (f3 <= f2 * (1 + 1e-9) + 1e-300)
        sel = rest[take]
        out["w"][sel], out["lam"][sel] = w3[take], lam3[take]
        out["err"][sel] = error_only(p[sel], z[sel], w3[take], r[sel], i_err)
        out["status"][sel] = OPTIMAL
        out["iterations"][rest] += nit3
    if history is not None:
        history.append(out["w"].copy())
    return out


def _barrier(p, z, r, eps, upper, i_err, objective, w, opts, history=None, tolerance=None,
             mu0=None, polish=None):
    b, m = w.shape
    w = w.copy()
    tol = opts.tolerance if tolerance is None else tolerance
    polish = opts.polish if polish is None else polish
    if history is not None:
        history.append(w.copy())
    finite = np.isfinite(upper)
    n_barrier = m + finite.sum(-1) + 2
    f0, _, _ = objective(w)
    mu = MU0_FACTOR * np.maximum(f0, 1e-12) / n_barrier if mu0 is None else mu0.copy()
    done = np.zeros(b, dtype=bool)
    iters = np.zeros(b, dtype=int)
    stalls = np.zeros(b, dtype=int)
    ub = np.where(finite, upper, np.inf)
    for _ in range(opts.max_iterations):
        act = np.nonzero(~done)[0]
        if act.size == 0:
            break
        wa, mua, ea = w[act], mu[act], eps[act]
        uba = ub[act]
        obj = objective.take(act)
        f, gf, hf = obj(wa)
        err, ge, he, _ = error_terms(p[act], z[act], wa, r[act], i_err)
        dlo, dhi = ea - err, ea + err  # distances to the two sides of |E| <= eps
        gap_u = np.where(np.isfinite(uba), uba - wa, np.inf)
        grad = gf - mua[:, None] * (1.0 / wa - 1.0 / gap_u)
        grad = grad + mua[:, None] * ge * (1.0 / dlo - 1.0 / dhi)[:, None]
        hess = mua[:, None, None] * ((1.0 / dlo - 1.0 / dhi)[:, None, None] * he)
        hess = hess + (mua * (1.0 / dlo**2 + 1.0 / dhi**2))[:, None, None] * (
            ge[:, :, None] * ge[:, None, :]
        )
        diag = hf + mua[:, None] * (1.0 / wa**2 + 1.0 / gap_u**2)
        hess[:, np.arange(m), np.arange(m)] += diag
        # Jacobi scaling, then |eigenvalues| (modified Newton for indefinite curvature)
        dsc = 1.0 / np.sqrt(np.maximum(np.abs(hess[:, np.arange(m), np.arange(m)]), 1e-300))
        hs = hess * dsc[:, :, None] * dsc[:, None, :]
        sick = ~np.all(np.isfinite(hs), axis=(-1, -2)) | ~np.all(np.isfinite(grad), axis=-1)
        hs = np.where(sick[:, None, None], np.eye(m), hs)
        grad = np.where(sick[:, None], 0.0, grad)
        lam_e, vec = np.linalg.eigh(hs)
        lam_e = np.maximum(np.abs(lam_e), 1e-12 * np.abs(lam_e).max(-1, keepdims=True))
        gs = grad * dsc
        step = -np.einsum("bij,bj->bi", vec, np.einsum("bji,bj->bi", vec, gs) / lam_e) * dsc
        dec = -np.einsum("bi,bi->b", grad, step)  # Newton decrement squared
        centred = dec <= CENTRED_FACTOR * mua
        iters[act] += 1
        # finished when the barrier gap n*mu is tiny relative to the objective
        gap_ok = centred & (n_barrier[act] * mua <= tol * np.maximum(f, 1e-300))
        stuck = stalls[act] >= 3
        finish = gap_ok | stuck
        done[act[finish]] = True
        red = centred & ~finish
        mu[act[red]] = next_mu(mua[red], f[red], n_barrier[act[red]], tol)
        # fraction-to-the-boundary
        with np.errstate(divide="ignore", invalid="ignore"):
            tlo = np.where(step < 0, -wa / step, np.inf)
            thi = np.where(step > 0, gap_u / step, np.inf)
        tmax = np.minimum(1.0, 0.995 * np.minimum(tlo.min(-1), thi.min(-1)))
        # trust cap: no entry may grow by more than 1e3 times the current weight scale
        wscale = np.maximum(wa, wa.mean(-1, keepdims=True))
        with np.errstate(divide="ignore", invalid="ignore"):
            tgrow = np.where(step > 0, 1e3 * wscale / step, np.inf).min(-1)
        tmax = np.minimum(tmax, tgrow)
        phi0 = _barrier_value(f, wa, uba, err, ea, mua)
        t = tmax.copy()
        accepted = np.zeros(act.size, dtype=bool)
        live = ~finish
        for _ls in range(60):
            cand = np.nonzero(live & ~accepted)[0]
            if cand.size == 0:
                break
            wn = wa[cand] + t[cand, None] * step[cand]
            fn, _, _ = objective.take(act[cand])(wn)
            en = error_only(p[act[cand]], z[act[cand]], wn, r[act[cand]], i_err)
            phin = _barrier_value(fn, wn, uba[cand], en, ea[cand], mua[cand])
            ok = (np.abs(en) < ea[cand]) & (phin <= phi0[cand] - 1e-4 * t[cand] * dec[cand])
            ok &= np.all(wn > 0, axis=-1)
            accepted[cand[ok]] = True
            t[cand[~ok]] *= 0.5
        moved = accepted & live
        w[act[moved]] = wa[moved] + t[moved, None] * step[moved]
        failed = live & ~accepted
        stalls[act[failed]] += 1
        mu[act[failed]] *= 0.1  # no progress at this mu: move on along the central path
        stalls[act[moved]] = 0
        if history is not None:
            history.append(w.copy())
    status = np.where(done, OPTIMAL, NOT_CONVERGED)
    f, gf, hf = objective(w)
    err = error_only(p, z, w, r, i_err)
    lam = mu * (1.0 / (eps - np.abs(err)))  # multiplier of the near side
    if polish:
        w, lam, _ok = _polish(p, z, r, eps, upper, i_err, objective, w, lam, mu)
        err = error_only(p, z, w, r, i_err)
        if history is not None:
            history.append(w.copy())
    return {"w": w, "status": status, "iterations": iters, "lam": lam, "err": err, "mu": mu}
