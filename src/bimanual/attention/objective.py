r"""The upper layer's objective (paper eqs. 10, 19–24), one home for every part of it.

``f(w) = Σ w_i² + c(w_v)``: the attention cost of eq. (10) over the free weights, plus, for
eq. (24), the coordination charge ``c`` of ``w_v = q_vR[N]`` (the last weight): ``\hat q_{pL}^2``
of the closed-form estimate (eqs. 19–20, :func:`estimate`) or, under the exact reading, the
tabulated next-flight cost ``J*_L(μ)`` (:func:`curve`). ``coord`` is the coordination vector
of :func:`.assembly.coordination_scalars` (``γ_L, γ_R, α, β, ε_c``, the reading code, the
exact table). Compiled with numba like the rest of the method; the Python twin executes the
same source (:func:`bimanual.attention.solver.python_twin`).
"""

from __future__ import annotations

import math

import numpy as np

from .._codes import COORD_SIZE, ESTIMATE_EXACT, ESTIMATE_SIGNED, EXACT_TABLE
from .._jit import jit as _jit

__all__ = ["velocity_map", "attention_for", "estimate", "curve", "charge", "reported",
           "objective", "constrained_set", "basins", "objective_plan", "fvalue_plan",
           "reported_plan", "hess_extra"]


@_jit
def velocity_map(qv, gr):
    """``μ = q_v/(γ_R + q_v)`` of eq. (19) (the weight of ``v_d`` in the collision velocity
    ``μ v_d + (1 - μ) v_o``) and its first two derivatives in ``q_v``."""
    return qv / (gr + qv), gr / (gr + qv) ** 2, -2.0 * gr / (gr + qv) ** 3


@_jit
def attention_for(mu, gr):
    """The ``q_v`` whose velocity map (eq. 19) is ``μ``: ``γ_R μ/(1 - μ)``."""
    return gr * mu / (1.0 - mu)


@_jit
def estimate(qv, coord):
    r"""``\hat q_{pL}`` of eq. (20) and its first two derivatives in ``q_v = q_vR[N]``.

    .. math:: μ = \frac{q_v}{γ_R + q_v},\quad z_{pL} = α + βμ,\quad
              \hat q_{pL} = γ_L(|z_{pL}|/ε_c - 1)

    clamped at 0 (reading note 3) unless ``coord[5]`` is :data:`ESTIMATE_SIGNED` (the
    constrained reading evaluates it clamped: on its admitted set the raw value is ``>= 0``)."""
    gl, gr, al, be, mc = coord[0], coord[1], coord[2], coord[3], coord[4]
    mu, dmu, d2mu = velocity_map(qv, gr)
    zl = al + be * mu
    raw = gl * (abs(zl) / mc - 1.0)  # eq. (20)
    if raw > 0 or coord[5] == ESTIMATE_SIGNED:
        sg = 1.0 if zl > 0 else (-1.0 if zl < 0 else 0.0)
        dq = gl * sg * be / mc
        return raw, dq * dmu, dq * d2mu
    return 0.0, 0.0, 0.0


@_jit
def curve(mu, coord):
    r"""The exact reading's ``J*_L(μ)`` and its first two derivatives: the C¹ cubic Hermite
    curve through the table of ``coord`` (:data:`EXACT_TABLE`: knots ``μ_j``, values and
    envelope slopes, :mod:`.exact`), extended beyond the last knot, floored at 0."""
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
def charge(qv, coord):
    r"""The coordination term of eq. (24) in ``q_v`` and its first two derivatives:
    ``\hat q^2`` of :func:`estimate`, or ``J*_L(μ(q_v))`` of :func:`curve` under the exact
    reading."""
    if coord[5] == ESTIMATE_EXACT:
        mu, dmu, d2mu = velocity_map(qv, coord[1])
        c, d1, d2 = curve(mu, coord)
        return c, d1 * dmu, d2 * dmu * dmu + d1 * d2mu
    qhat, d1, d2 = estimate(qv, coord)
    return qhat * qhat, 2.0 * qhat * d1, 2.0 * d1 * d1 + 2.0 * qhat * d2


@_jit
def reported(qv, coord):
    """The reported estimate at ``q_v``: ``\\hat q`` of eq. (20), or ``sqrt(J*_L)`` under the
    exact reading (its square is the charge, as for the other readings)."""
    if coord[5] == ESTIMATE_EXACT:
        return math.sqrt(charge(qv, coord)[0])
    return estimate(qv, coord)[0]


@_jit
def _squares(w, g, h):
    """``Σ w_i²`` (eq. 10's attention cost); its gradient ``2w`` into ``g``, its Hessian's
    diagonal ``2`` into ``h``."""
    f = 0.0
    for i in range(w.shape[0]):
        f += w[i] * w[i]
        g[i] = 2.0 * w[i]
        h[i] = 2.0
    return f


@_jit
def objective(w, coord, has, g, h):
    """``f(w)``; ``∇f`` into ``g`` and ``diag ∇²f`` into ``h``."""
    m = w.shape[0]
    f = _squares(w, g, h)
    if has:
        c, d1, d2 = charge(w[m - 1], coord)
        f += c
        g[m - 1] += d1
        h[m - 1] += d2
    return f


@_jit
def constrained_set(coord, umax):
    r"""The ``q_v`` in ``[0, umax]`` the constrained reading admits (eq. 24 literally:
    ``\hat q_{pL} >= 0``, i.e. ``|α + βμ| >= ε_c``, ``μ`` increasing in ``q_v``): ``[0, q1] ∪
    [q2, umax]``. Returns ``(has_low, q1, has_high, q2)``."""
    gr, al, be, mc = coord[1], coord[2], coord[3], coord[4]
    if be == 0.0 or not np.isfinite(gr):
        return abs(al) >= mc, np.inf, False, np.inf
    lo = min((mc - al) / be, (-mc - al) / be)
    hi = max((mc - al) / be, (-mc - al) / be)
    if hi <= 0.0 or lo >= 1.0:  # the excluded interval misses [0, 1)
        return True, np.inf, False, np.inf
    has_low = lo >= 0.0
    q1 = attention_for(lo, gr) if has_low else 0.0
    has_high = hi < 1.0
    q2 = attention_for(hi, gr) if has_high else np.inf
    return has_low, q1, has_high and q2 < umax, q2


@_jit
def basins(coord, lo, hi, out):
    """The local minima of ``q_v^2 + c(q_v)`` over ``[lo, hi]`` that lie beyond a local
    maximum (on 65 points uniform in ``μ`` of eq. 19, ``μ <= 1 - 1e-6`` without an upper
    bound) into ``out``; returns how many (at most 2)."""
    gr = coord[1]
    if not (gr > 0.0 and np.isfinite(gr)):
        return 0
    mu_lo = velocity_map(lo, gr)[0]
    mu_hi = velocity_map(hi, gr)[0] if np.isfinite(hi) else 1.0 - 1e-6
    count = 0
    prev2 = np.inf
    prev = np.inf
    vprev = lo
    rising = False
    for j in range(65):
        mu = mu_lo + (mu_hi - mu_lo) * j / 64.0
        v = attention_for(mu, gr)
        phi = v * v + charge(v, coord)[0]
        if j >= 2 and prev < prev2 and prev <= phi and rising and count < 2:
            out[count] = vprev  # a minimum after a rise: a basin of its own
            count += 1
        if j >= 1 and phi > prev:
            rising = True
        prev2, prev, vprev = prev, phi, v
    return count


# ---------------------------------------------------------------- the plan-dependent charge
# Coupled actuators (docs/coupling.md): with a passive idle paddle and centering c < 1 the
# opposing paddle's predicted miss of eq. (19) is z_pL = α + βμ + ℓ(w), where
# ℓ = (c - 1) g^T U(w) is (c - 1) times its drag by the plan. In attention space
# ℓ = Σ_i a_i w_i e_i (``a`` from ``coord[EXACT_TABLE]``, flagged by ``coord[COORD_SIZE]``),
# and with b = a - K (w ⊙ a) (the residual map of a, as e is of z):
#
#     ∂ℓ/∂w_j = e_j b_j,    ∂²ℓ/∂w_i∂w_j = -K_ij (e_i b_j + b_i e_j).
#
# The charge φ(t) = q̂(t)^2 of t = α + βμ(w_v) + ℓ(w) then has the Hessian
# φ'' ∇t ∇t^T + φ' (∇²ℓ + βμ'' e_v e_v^T): diagonal, K-structured and rank-one parts
# (:func:`objective_plan`); without the flag every function below is its separable twin.


@_jit
def _qhat_at(t, coord):
    """``\\hat q`` of eq. (20) at the miss ``t`` and ``d\\hat q/dt`` (clamped unless signed)."""
    gl, mc = coord[0], coord[4]
    raw = gl * (abs(t) / mc - 1.0)
    if raw > 0 or coord[5] == ESTIMATE_SIGNED:
        sg = 1.0 if t > 0 else (-1.0 if t < 0 else 0.0)
        return raw, gl * sg / mc
    return 0.0, 0.0


@_jit
def _miss(w, coord, e):
    """``t = α + βμ + ℓ`` (the opposing paddle's predicted miss), ``μ`` and its derivatives."""
    gr, al, be = coord[1], coord[2], coord[3]
    m = w.shape[0]
    mu, dmu, d2mu = velocity_map(w[m - 1], gr)  # eq. (19)
    ell = 0.0
    for i in range(m):
        ell += coord[EXACT_TABLE + i] * w[i] * e[i]
    return al + be * mu, ell, dmu, d2mu


@_jit
def objective_plan(w, coord, has, e, kmat, g, h, hx, rk):
    """:func:`objective` for a charge that may depend on the whole plan (the section above):
    ``f(w)``, ``∇f`` into ``g``, the diagonal part of ``∇²f`` into ``h`` and, with the
    probe, ``hx`` and ``rk`` with ``∇²f = diag(h) + K ⊙ (hx e^T + e hx^T) + rk rk^T``
    (``e``, ``kmat`` the residuals and ``K`` at ``w``). Without the probe: :func:`objective`
    (``hx``, ``rk`` untouched)."""
    if not (has and coord[COORD_SIZE] != 0.0):
        return objective(w, coord, has, g, h)
    m = w.shape[0]
    f = _squares(w, g, h)
    base, ell, dmu, d2mu = _miss(w, coord, e)
    q, dq = _qhat_at(base + ell, coord)
    d1 = 2.0 * q * dq  # φ'
    sd2 = math.sqrt(2.0) * abs(dq)  # sqrt(φ'')
    be = coord[3]
    for i in range(m):  # hx first holds b = a - K (w ⊙ a)
        s = 0.0
        for j in range(m):
            s += kmat[i, j] * w[j] * coord[EXACT_TABLE + j]
        hx[i] = coord[EXACT_TABLE + i] - s
    for i in range(m):
        gt = e[i] * hx[i] + (be * dmu if i == m - 1 else 0.0)  # ∂t/∂w_i
        g[i] += d1 * gt
        rk[i] = sd2 * gt
        hx[i] = -d1 * hx[i]
    h[m - 1] += d1 * be * d2mu
    return f + q * q


@_jit
def fvalue_plan(w, coord, has, e, g, h):
    """The value of :func:`objective_plan` alone (``e`` the residuals at ``w``); without the
    probe :func:`objective` (``g``, ``h`` its scratch)."""
    if not (has and coord[COORD_SIZE] != 0.0):
        return objective(w, coord, has, g, h)
    f = 0.0
    for i in range(w.shape[0]):
        f += w[i] * w[i]
    base, ell, _d1, _d2 = _miss(w, coord, e)
    q = _qhat_at(base + ell, coord)[0]
    return f + q * q


@_jit
def reported_plan(w, coord, has, e):
    """:func:`reported` with the plan-dependent charge (0 without coordination)."""
    if not has:
        return 0.0
    if coord[COORD_SIZE] == 0.0:
        return reported(w[w.shape[0] - 1], coord)
    base, ell, _d1, _d2 = _miss(w, coord, e)
    return _qhat_at(base + ell, coord)[0]


@_jit
def hess_extra(kmat, e, hx, rk, i, j):
    """The entry ``(i, j)`` of ``K ⊙ (hx e^T + e hx^T) + rk rk^T`` (:func:`objective_plan`)."""
    return kmat[i, j] * (hx[i] * e[j] + e[i] * hx[j]) + rk[i] * rk[j]
