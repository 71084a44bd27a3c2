r"""Fast path of the upper-layer solver: Newton's method on the KKT conditions.

For the problem ``min f(w)  s.t.  σE(w) <= ε, 0 <= w <= U`` the constraint on ``E`` is active
whenever zero attention misses (``|z_N| > ε``), with ``σ = sign(z_N)``. It is rewritten as

.. math:: h(w) = \frac{ε}{σ E(w)} - 1 \ge 0 ,

which is *affine* in the single weight ``q_p[N]`` when the others vanish (in one dimension
``E = z_N / (1 + q_N P_{NN}/r)``, the ``E(\hat q_{pL})`` line of §IV-B), and close to affine in
general: Newton's method on the KKT equations of this form converges in a handful of steps
from the one-dimensional closed form ``q_p[N] = γ(|z_N|/ε - 1)``, ``γ = r/P_{NN}``.

The active bounds are updated every iteration in the primal-dual active-set manner
(Hintermüller, Ito & Kunisch, SIAM J. Optim. 13, 2002): an entry is held at a bound when the
bound-constrained Newton predictor ``w_i - c_i ∂L/∂w_i`` lies beyond it. Tasks that do not
converge within a few iterations, or whose iterates leave the region ``σE > 0``, are handed
to the barrier method of :mod:`.interior_point`.
"""

from __future__ import annotations

import numpy as np

from ._kernel import error_terms

__all__ = ["newton_kkt"]


def _solve_each(a: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched ``solve(a, rhs)``; a singular system yields a zero step and a flag, without
    spoiling the other systems of the batch."""
    try:
        x = np.linalg.solve(a, rhs[..., None])[..., 0]
        bad = ~np.all(np.isfinite(x), axis=-1)
    except np.linalg.LinAlgError:
        x = np.zeros_like(rhs)
        bad = np.zeros(rhs.shape[0], dtype=bool)
        for i in range(rhs.shape[0]):
            try:
                x[i] = np.linalg.solve(a[i], rhs[i])
            except np.linalg.LinAlgError:
                bad[i] = True
        bad |= ~np.all(np.isfinite(x), axis=-1)
    return np.where(bad[:, None], 0.0, x), bad


def newton_kkt(p, z, r, eps, upper, i_err, objective, max_iter: int = 30, tol: float = 1e-12,
               w0: np.ndarray | None = None, active: np.ndarray | None = None,
               sigma: np.ndarray | None = None):
    """Primal-dual active-set Newton on the KKT system with the constraint ``h(w) >= 0``.

    Returns ``(w, lam, converged, iterations)`` where ``lam`` is the multiplier of
    ``σE - ε <= 0`` and ``converged`` flags tasks whose KKT residual met ``tol``. With
    ``active`` False for a task the constraint is treated as inactive (``ν = 0``; only the
    bounds are active-set controlled) and ``|E| <= ε`` is checked at the end.
    """
    b, m = z.shape
    zn = z[:, i_err]
    if sigma is None:
        sigma = np.where(zn >= 0, 1.0, -1.0)
    if active is None:
        active = np.ones(b, dtype=bool)
    pnn = p[:, i_err, i_err]
    gamma = r / np.maximum(pnn, 1e-300)
    if w0 is None:
        w = np.zeros((b, m))
        w[:, i_err] = np.minimum(gamma * np.maximum(np.abs(zn) / eps - 1.0, 0.0),
                                 upper[:, i_err])
    else:
        w = np.clip(np.array(w0, dtype=float), 0.0, upper)
    nu = np.zeros(b)
    conv = np.zeros(b, dtype=bool)
    dead = pnn <= 0
    iters = np.zeros(b, dtype=int)
    finite_u = np.isfinite(upper)
    eye = np.eye(m + 1)
    lam = np.zeros(b)
    first = True
    for _ in range(max_iter):
        act = np.nonzero(~(conv | dead))[0]
        if act.size == 0:
            break
        wa, nua, sg, ea, ua = w[act], nu[act], sigma[act], eps[act], upper[act]
        on = active[act]
        obj = objective.take(act)
        f, gf, hf = obj(wa)
        err, ge, he, _ = error_terms(p[act], z[act], wa, r[act], i_err)
        se = sg * err
        bad = (se <= 0) & on  # h is only defined where the error keeps its sign
        se_safe = np.where(bad, 1.0, se)
        h = np.where(on, ea / se_safe - 1.0, 0.0)
        gh = -(ea / se_safe**2 * sg * on)[:, None] * ge  # ∇h (zero when inactive)
        hh = -(ea / se_safe**2 * sg * on)[:, None, None] * he + (
            2.0 * ea / se_safe**3 * on)[:, None, None] * (ge[:, :, None] * ge[:, None, :])
        if first:  # multiplier from stationarity in the collision entry
            with np.errstate(divide="ignore", invalid="ignore"):
                nua = np.where(np.abs(gh[:, i_err]) > 0, gf[:, i_err] / gh[:, i_err], 0.0)
            nua = np.where(on, np.maximum(nua, 0.0), 0.0)
            first = False
        lg = gf - nua[:, None] * gh  # ∇L, L = f - ν h
        # active-set prediction (c_i = 1 / curvature)
        curv = hf - nua[:, None] * np.diagonal(hh, axis1=1, axis2=2)
        curv = np.where(curv > 1e-12 * hf, curv, hf)  # non-positive curvature: use f's
        pred = wa - lg / curv
        at_lo = pred <= 0.0
        at_hi = finite_u[act] & (pred >= ua) & ~at_lo
        free = ~(at_lo | at_hi)
        wfix = np.where(at_lo, 0.0, np.where(at_hi, ua, wa))
        # Newton on [∇f - ν∇h = 0 (free rows); h = 0], fixed entries moved to their bounds
        jac = np.zeros((act.size, m + 1, m + 1))
        jac[:, :m, :m] = -nua[:, None, None] * hh
        jac[:, np.arange(m), np.arange(m)] += hf
        jac[:, :m, m] = -gh
        jac[:, m, :m] = -gh
        keep = np.concatenate([free, on[:, None]], axis=1)
        km = keep[:, :, None] & keep[:, None, :]
        move = np.where(free, 0.0, wfix - wa)  # fixed entries jump to their bounds
        hmove = np.einsum("bij,bj->bi", jac[:, :m, :m], move)
        rhs_w = np.where(free, -lg - hmove, move)
        rhs_c = h + np.einsum("bi,bi->b", gh, move)  # row: -∇h^T Δw = h (+ fixed part)
        jac = np.where(km, jac, eye)
        rhs = np.concatenate([rhs_w, rhs_c[:, None]], axis=1)
        step, sing = _solve_each(jac, rhs)
        wn = wa + step[:, :m]
        nun = nua + step[:, m]
        # KKT residual at the current point (before the step) for convergence
        lgn = lg
        stat = np.where(wa <= 0, np.maximum(-lgn, 0), np.where(finite_u[act] & (wa >= ua),
                                                            np.maximum(lgn, 0), np.abs(lgn)))
        scale = np.maximum(np.maximum(np.abs(gf).max(-1), 2.0 * np.abs(wa).max(-1)), 1e-300)
        res = np.maximum(stat.max(-1) / scale, np.abs(h))
        ok_now = ~bad & (res <= tol) & (nua >= 0) & np.all(wa >= 0, -1)
        ok_now &= on | (np.abs(err) <= ea)
        ok_now &= np.all(~finite_u[act] | (wa <= ua), axis=-1)
        conv[act[ok_now]] = True
        lam[act[ok_now]] = (nua * ea / se_safe**2)[ok_now]
        upd = ~ok_now
        iters[act[upd]] += 1
        w[act[upd]] = np.clip(wn[upd], 0.0, upper[act[upd]])
        nu[act[upd]] = np.where(on[upd], nun[upd], 0.0)
        dead[act[bad | sing | ~np.all(np.isfinite(wn), -1)]] = True
    return w, lam, conv, iters
