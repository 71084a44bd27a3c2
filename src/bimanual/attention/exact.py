r"""Exact coordination: the opposing paddle's optimal attention in place of eq. (20).

Under ``estimate = "exact"`` the plan of eq. (24) is charged, instead of ``\hat q_{pL}^2``,

.. math:: J^*_L(v) = \min_{\mathbf q_{pL}} \mathbf q_{pL}^\top \mathbf q_{pL}
          \quad\text{s.t.}\quad |E_L(\mathbf q_{pL}; v)| \le ε_c

the optimum of the tracking problem (eq. 10) of the flight the hit starts, with the same
truncation ``k`` and bound ``U`` as the plan, as a function of the hitting paddle's collision
velocity ``v = x_{vR}[N]``. Everything else the estimate (20) assumes is kept, so that the
comparison ``exact`` against ``clamped`` measures the one-dimensional compression of §IV-B
("``\mathbf q_{pL}^\top\mathbf q_{pL} \approx q_{pL}[2N]^2``") and nothing else:

* the velocity map of eq. (19), ``v = μ v_d + (1-μ) v_o`` with ``μ = q_v/(γ_R + q_v)``, so the
  charge is a function of ``q_v = q_{vR}[N]`` alone (the separable form the method needs);
* the opposing paddle at rest at ``x_{pL}[N]`` over the next flight (the paper: "the left
  paddle does not move between the collision points"), with its damping and control penalty;
* the ball after the hit by eqs. (7)-(8): ``ξ_v = e_1^\top ξ_v[N] + v``, one step later
  (``t = 1`` of the next flight) at ``e_1^\top ξ_p[N] + ξ_v``, then ``N - 1`` more steps to
  the collision at ``t = N`` (eq. 17), the horizon of the plan;
* the coordination margin ``ε_c`` as the next hit's margin (it is what sets the strength of
  coordination in §V-C; with ``ε_c = ε`` the charge has the next hit's own margin, the
  other premises above still apply).

The bilevel problem is in one scalar, so ``J^*_L`` is tabulated per task on
:data:`~bimanual._codes.EXACT_KNOTS` knots in ``μ ∈ [0, μ(U)]`` by one batched solve of the tracking
problems, with the two ends of the next flight's dead band ``|z_N| <= ε_c`` among the knots
(there ``J^*_L`` leaves 0 with zero slope), and its slopes from the envelope theorem:

.. math:: \frac{dJ^*_L}{dv} = λ\,σ\,\frac{\partial E_L}{\partial v}\Big|_{\mathbf q},\qquad
          \frac{\partial E_L}{\partial v} = \big[r (rI + P W)^{-1} τ\big]_N

(``λ`` the multiplier of ``σE - ε_c <= 0``, ``σ = \mathrm{sign}\,E``, ``W = \mathrm{diag}\,
\mathbf q``, ``P = CC^\top`` of the free steps, eq. 11, and ``τ_t = t`` the derivative of the
next flight's zero-input errors ``z_t`` in ``v``). The method evaluates the C¹ cubic Hermite
curve through values and slopes, limited to keep it monotone between knots
(:func:`monotone_slopes`) (:func:`bimanual.attention.objective.curve`). A next flight that
no bounded plan can reach (status infeasible) is charged ``k U^2``, the whole attention budget
of the opposing paddle, with slope 0.

The functions here are pure array code; :func:`bimanual.attention.batch.exact_opposing` runs
the solves. Units: positions m, velocities m/step, attention dimensionless.
"""

from __future__ import annotations

import numpy as np

from .._codes import COORD_SIZE, EXACT_KNOTS
from .assembly import coordination_scalars

__all__ = ["flight_terms", "dead_band", "knots", "next_flight_columns", "envelope_slope", "table_rows",
           "monotone_slopes"]


def flight_terms(n: int, cols: np.ndarray, opp: np.ndarray) -> dict[str, np.ndarray]:
    r"""The scalars of eqs. (17)-(20) the table needs, per task, from the task columns
    (``cols`` (b, 8), :data:`~bimanual._codes.TASK_COLUMNS`) and the opposing columns (``opp``
    (b, ≥6)), by :func:`.assembly.coordination_scalars`.

    Returns ``y_n`` (``e_1^\top ξ_p[N]``, m), ``vy`` (m/step), ``v_o`` (eq. 19), ``v_d``
    (eq. 18 with centering), ``gamma_right`` (``γ_R``) and ``mu_max`` (``μ`` at ``q_v = U``)."""
    b = cols.shape[0]
    v_d, v_o, gamma_r = np.empty(b), np.empty(b), np.empty(b)
    for i in range(b):
        d, r, _eps, _u, v1, p1, y1, vy = cols[i]
        v_d[i], v_o[i], _gl, gamma_r[i], _k1, _k2, _a, _b = coordination_scalars(
            int(n), d, r, v1, p1, y1, vy, opp[i, 0], opp[i, 1], opp[i, 2], opp[i, 4])
    umax = cols[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        mu_max = np.where(np.isfinite(umax), umax / (gamma_r + umax), 1.0)
    mu_max = np.where(np.isfinite(gamma_r), mu_max, 0.0)
    return {"y_n": cols[:, 6] + (n - 1) * cols[:, 7], "vy": cols[:, 7], "v_o": v_o,
            "v_d": v_d, "gamma_right": gamma_r, "mu_max": mu_max}


def dead_band(n: int, opp: np.ndarray, ft: dict[str, np.ndarray]) -> np.ndarray:
    r"""``(b, 2)``: the ``μ`` where the next flight's zero-input miss
    ``z_N(v) = e_1^\top ξ_p[N] + N(e_1^\top ξ_v[N] + v) - x_{pL}[N]`` equals ``∓ε_c`` (NaN
    where ``v`` does not depend on ``μ``)."""
    x_l, eps_c = opp[:, 2], opp[:, 3]
    slope = ft["v_d"] - ft["v_o"]
    out = np.full((opp.shape[0], 2), np.nan)
    for j, s in enumerate((-1.0, 1.0)):
        v = (x_l + s * eps_c - ft["y_n"]) / n - ft["vy"]
        with np.errstate(divide="ignore", invalid="ignore"):
            out[:, j] = np.where(slope != 0.0, (v - ft["v_o"]) / slope, np.nan)
    return out


def knots(mu_max: np.ndarray, edges: np.ndarray, count: int = EXACT_KNOTS) -> np.ndarray:
    """``(b, count)`` increasing knots in ``[0, mu_max]``: ``count - 2`` uniform ones and the
    two dead-band edges where they fall strictly inside (else the midpoints of the first and
    the last interval). Rows with ``mu_max <= 0`` get a uniform grid on ``[0, 1]`` (unused:
    their table is marked empty by :func:`table_rows`)."""
    b = mu_max.shape[0]
    top = np.where(mu_max > 0.0, mu_max, 1.0)[:, None]
    u = np.linspace(0.0, 1.0, count - 2)[None, :] * top
    h = top / (count - 3)
    fallback = np.concatenate([0.5 * h, top - 0.5 * h], axis=1)
    # knots closer than a few ulp of the top are one knot (the Hermite interval between them
    # would have no width in floating point); any nearer edge is a knot of its own, however
    # close to 0 (a miss just beyond ε_c at μ = 0 leaves the band at a tiny μ, and the curve
    # between would otherwise fall below 0 and be floored there: a kink)
    apart = 64.0 * np.finfo(float).eps * top
    inside = np.isfinite(edges) & (edges > apart) & (edges < top - apart)
    extra = np.where(inside, edges, fallback)
    grid = np.sort(np.concatenate([u, extra], axis=1), axis=1)
    # an edge (almost) on a uniform knot: move the later copy to the middle of the next gap
    for i in np.flatnonzero((np.diff(grid, axis=1) <= apart).any(axis=1)).tolist():
        g = grid[i]
        for _ in range(2):
            j = int(np.argmin(np.diff(g)))
            if g[j + 1] - g[j] > apart[i, 0]:
                break
            g = np.delete(g, j + 1)
            wide = int(np.argmax(np.diff(g)))
            g = np.sort(np.append(g, 0.5 * (g[wide] + g[wide + 1])))
        grid[i] = g
    return grid.reshape(b, count)


def next_flight_columns(n: int, cols: np.ndarray, opp: np.ndarray, mu: np.ndarray,
                        ft: dict[str, np.ndarray]) -> np.ndarray:
    """The tracking tasks (eq. 10) of the next flight at every knot: ``(b * K, 8)`` columns in
    the order of :data:`~bimanual._codes.TASK_COLUMNS` (row ``i * K + j`` is task ``i`` at knot
    ``j``): the opposing paddle at rest at ``x_pL[N]``, margin ``ε_c``, bound ``U``, the ball
    one step after a hit with paddle velocity ``v(μ_j)`` (eqs. 7, 8, 19)."""
    b, kk = mu.shape
    v = ft["v_o"][:, None] + mu * (ft["v_d"] - ft["v_o"])[:, None]  # eq. (19)
    out = np.empty((b, kk, 8))
    out[:, :, 0] = opp[:, 0, None]  # damping of the opposing paddle
    out[:, :, 1] = opp[:, 1, None]  # its control penalty
    out[:, :, 2] = opp[:, 3, None]  # margin ε_c
    out[:, :, 3] = cols[:, 3, None]  # attention bound U
    out[:, :, 4] = 0.0  # at rest (the premise of eq. 20)
    out[:, :, 5] = opp[:, 2, None]  # at x_pL[N]
    vel = ft["vy"][:, None] + v  # eq. (7)
    out[:, :, 6] = ft["y_n"][:, None] + vel  # eq. (8): t = 1 of the next flight
    out[:, :, 7] = vel
    return out.reshape(b * kk, 8)


def envelope_slope(lam: float, err: float, de_dv: float) -> float:
    r"""``dJ^*/dv`` of a tracking optimum by the envelope theorem (module docstring):
    ``λ σ ∂E/∂v`` with ``σ = sign E`` and ``∂E/∂v = [r (rI + PW)^{-1} τ]_N`` (``de_dv``, the
    collision error of :func:`bimanual.attention.kernel.error_only` with ``z`` replaced by
    ``τ_t = t``); 0 when the margin is not active (``λ = 0``)."""
    return float(lam * np.sign(err) * de_dv) if lam > 0.0 else 0.0


def table_rows(mu: np.ndarray, value: np.ndarray, slope_v: np.ndarray,
               ft: dict[str, np.ndarray]) -> np.ndarray:
    """The table of :data:`~bimanual._codes.EXACT_TABLE` per task: ``(b, 1 + 3K)``, ``[K, μ_j, J_j,
    dJ/dμ_j]`` with ``dJ/dμ = dJ/dv · (v_d - v_o)`` (eq. 19); ``K = 0`` (no charge) where
    ``μ`` cannot move (``μ(U) = 0``)."""
    b, kk = mu.shape
    out = np.empty((b, 1 + 3 * kk))
    out[:, 0] = np.where(ft["mu_max"] > 0.0, kk, 0)
    out[:, 1:1 + kk] = mu
    out[:, 1 + kk:1 + 2 * kk] = value
    out[:, 1 + 2 * kk:] = monotone_slopes(mu, value,
                                          slope_v * (ft["v_d"] - ft["v_o"])[:, None])
    return out


def monotone_slopes(mu: np.ndarray, value: np.ndarray, slope: np.ndarray) -> np.ndarray:
    """The envelope slopes ``(b, K)`` limited so that the cubic Hermite curve is monotone on
    every knot interval (Fritsch and Carlson, SIAM J. Numer. Anal. 17, 1980). The curve is
    taken as monotone between consecutive knots — an assumption, not a theorem: the next
    flight's miss is affine in ``μ`` and crosses the dead band only at its edges, which are
    knots, and ``J*_L`` grows with the miss when the rest of the task is held, though the
    rest moves with ``μ`` too (the nested brute-force check of the reading measures the
    difference). So the curve stays ``>= 0`` and has no kink. Slopes consistent with a monotone
    cubic (``α² + β² <= 9`` for ``α, β`` the end slopes over the secant) are kept as computed;
    an interval too wide for its data (an edge that merged with 0) gets them scaled down, and
    a flat interval (inside the band) slopes 0."""
    out = np.array(slope, dtype=float, copy=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        secant = np.diff(value, axis=1) / np.diff(mu, axis=1)
    for j in range(mu.shape[1] - 1):
        d = secant[:, j]
        flat = ~(np.abs(d) > 0.0)
        out[flat, j] = 0.0
        out[flat, j + 1] = 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = out[:, j] / d, out[:, j + 1] / d
        out[~flat & (a < 0.0), j] = 0.0  # against the interval's direction: flat there
        out[~flat & (b < 0.0), j + 1] = 0.0
        a, b = np.maximum(a, 0.0), np.maximum(b, 0.0)
        wide = ~flat & (a * a + b * b > 9.0)
        tau = 3.0 / np.sqrt(a[wide] ** 2 + b[wide] ** 2)
        out[wide, j] = tau * a[wide] * d[wide]
        out[wide, j + 1] = tau * b[wide] * d[wide]
    return out


#: width of the opposing columns with the exact reading's table
EXACT_WIDTH = COORD_SIZE + 1 + 3 * EXACT_KNOTS
