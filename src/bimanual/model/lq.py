r"""Lower controller (paper §III): closed-form LQ tracking of the ball, one per hand.

The finite-horizon tracking problem (eqs. 8–9 of the paper, ``J_P``)

.. math:: \min_{\mathbf u}\; (\mathbf x - \mathbf x_d)^\top \mathbf Q (\mathbf x - \mathbf x_d)
          + r\,\mathbf u^\top \mathbf u,\qquad \mathbf x = \bar A x[1] + \bar B \mathbf u

has the explicit minimiser of eq. (9)

.. math:: \mathbf u = (rI + \bar B^\top \mathbf Q \bar B)^{-1} \bar B^\top \mathbf Q \mathbf z,
          \qquad \mathbf z = \mathbf x_d - \bar A x[1].

``Q = diag(q)`` with ``q = [q_v[2], q_p[2], ..., q_v[N], q_p[N]]`` (any non-negative entries)
and ``r > 0``. The ``t = 1`` term of ``J_P`` is constant (``x[1]`` is given) and dropped.
"""

from __future__ import annotations

import math

import numpy as np

from .._errors import DimensionError
from .._jit import jit as _jit

__all__ = ["lq_tracking_input", "lq_tracking", "tracking_weights"]


def _vector(name: str, value: np.ndarray, size: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,):
        raise DimensionError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def lq_tracking_input(
    a_bar: np.ndarray,
    b_bar: np.ndarray,
    x1: np.ndarray,
    x_desired: np.ndarray,
    q: np.ndarray,
    control_penalty: float,
) -> np.ndarray:
    r"""Closed-form tracking input of eq. (9).

    Parameters
    ----------
    a_bar : (2(N-1), 2) ndarray
        Zero-input response, eq. (3).
    b_bar : (2(N-1), N-1) ndarray
        Input response, eq. (4).
    x1 : (2,) ndarray
        Initial paddle state ``[velocity, position]``.
    x_desired : (2(N-1),) ndarray
        ``x_d``, stacked ``[v_d[2], p_d[2], ..., v_d[N], p_d[N]]``.
    q : (2(N-1),) ndarray
        Diagonal of ``Q`` (same ordering), all ``>= 0``.
    control_penalty : float
        ``r > 0``.

    Returns
    -------
    u : (N-1,) ndarray
        ``u[1..N-1]``.
    """
    a_bar = np.asarray(a_bar, dtype=float)
    b_bar = np.asarray(b_bar, dtype=float)
    m, n = b_bar.shape
    if a_bar.shape != (m, 2):
        raise DimensionError(f"a_bar must have shape ({m}, 2), got {a_bar.shape}")
    x1 = _vector("x1", x1, 2)
    xd = _vector("x_desired", x_desired, m)
    q = _vector("q", q, m)
    if np.any(q < 0):
        raise ValueError("q must be >= 0 (Q is positive semidefinite diagonal)")
    r = float(control_penalty)
    if not (np.isfinite(r) and r > 0):
        raise ValueError(f"control_penalty must be > 0, got {control_penalty!r}")
    z = xd - a_bar @ x1  # Eq. (9): z = x_d - A_bar x[1]
    sel = np.flatnonzero(q > 0)  # rows with Q_ii = 0 do not enter eq. (9)
    u = np.zeros(n)
    if not sel.size:
        return u
    rows = np.ascontiguousarray(b_bar[sel])
    w = np.ascontiguousarray(q[sel])
    p = rows @ rows.T
    g = np.empty((sel.size, sel.size))

    def solve(b: np.ndarray) -> np.ndarray:  # (rI + PW)^{-1} b, the one factorisation
        x = np.ascontiguousarray(b[:, None], dtype=float)
        if not lq_solve(p, w, r, g, x, 1):
            raise ValueError("the LQ system of eq. (9) is singular (q too large for float64)")
        return x[:, 0]

    # the attention-space form of eq. (9): e = r (rI + PW)^{-1} z, u = C^T (w e) / r
    attention_plan(rows, w, solve(r * z[sel]), r, u)
    # with more weighted rows than inputs P is singular and rI + PW ill-conditioned: one step
    # of iterative refinement on the normal equations, with (rI + C^T W C)^{-1} v =
    # (v - C^T W (rI + PW)^{-1} C v) / r (push-through)
    res = rows.T @ (w * (z[sel] - rows @ u)) - r * u
    refined: np.ndarray = u + (res - rows.T @ (w * solve(rows @ res))) / r
    return refined


def lq_tracking(
    a_bar: np.ndarray,
    b_bar: np.ndarray,
    x1: np.ndarray,
    x_desired: np.ndarray,
    q: np.ndarray,
    control_penalty: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (9) and its state trajectory: ``(u, x)`` with ``x = A_bar x1 + B_bar u`` (eq. 2)."""
    u = lq_tracking_input(a_bar, b_bar, x1, x_desired, q, control_penalty)
    return u, np.asarray(a_bar) @ np.asarray(x1, dtype=float) + np.asarray(b_bar) @ u


def tracking_weights(
    horizon: int,
    position_weights: np.ndarray,
    terminal_velocity_weight: float = 0.0,
) -> np.ndarray:
    """Assemble ``q = diag(Q)`` from position weights ``q_p[2..N]`` and ``q_v[N]``.

    All other velocity weights are zero, as in the paper's attention problems (§IV).
    """
    qp = _vector("position_weights", position_weights, horizon - 1)
    q = np.zeros(2 * (horizon - 1))
    q[1::2] = qp
    q[-2] = float(terminal_velocity_weight)
    return q


# ---------------------------------------------------------------- compiled closed forms
# The lower layer as the solver runs it, task by task (compiled with numba by the solver;
# plain Python in :func:`bimanual.attention.solver.python_twin`). With ``A = e^{A'}`` of
# eq. (1) and ``B = [1, 0]^T``:
#
#     A^j x = [e^{-jδ} x_v, x_p + g_j x_v],   A^j B = [e^{-jδ}, g_j],
#     g_j = (1 - e^{-jδ}) / δ  (-> j as δ -> 0),
#
# so the position row of step t of B_bar (eq. 4) has g_{t-1-s} in column s < t and the
# velocity row e^{-δ(t-1-s)}; the free response of eq. (3) is A^{t-1} x[1].



@_jit
def decay_drift(damping, j):
    """``(e^{-jδ}, g_j)``: velocity and position entries of ``A^j B`` (eq. 1)."""
    dj = damping * j
    return math.exp(-dj), (-math.expm1(-dj) / damping if damping > 0 else float(j))


@_jit
def attention_rows(n, k, damping, velocity_row, rows):
    """The rows ``C`` of the lifted input response (eq. 4) that carry a free attention
    weight, into ``rows`` (m, N-1): the position rows ``b_p[t]^T`` of the free steps
    ``t = N-k+1..N`` and, if ``velocity_row``, the terminal velocity row ``b_v[N]^T``."""
    target_rows(n, n, k, damping, velocity_row, rows, 0)


@_jit
def target_rows(n, hit, k, damping, velocity_row, rows, first):
    """The rows of one target of a plan over ``N-1`` inputs (eq. 4), into ``rows[first:]``:
    the position rows ``b_p[t]^T`` of the ``k`` steps ``t = hit-k+1..hit`` before the target's
    collision at plan step ``hit`` and, if ``velocity_row``, its velocity row
    ``b_v[hit]^T`` (:func:`attention_rows` is the plan's one target at ``hit = N``)."""
    for a in range(k + (1 if velocity_row else 0)):
        for c in range(n - 1):
            rows[first + a, c] = 0.0
    for a in range(k):
        t = hit - k + 1 + a
        for c in range(t - 1):
            rows[first + a, c] = decay_drift(damping, t - 2 - c)[1]
    if velocity_row:
        for c in range(hit - 1):
            rows[first + k, c] = decay_drift(damping, hit - 2 - c)[0]


@_jit
def free_response(damping, velocity, position, steps):
    """``A^{steps} x`` for ``x = [velocity, position]`` (eq. 3): ``(velocity, position)``."""
    dec, dr = decay_drift(damping, steps)
    return dec * velocity, position + dr * velocity


@_jit
def ldl_factor(p, w, r, a):
    """``H = P + r W^{-1} = L D L^T`` into the lower triangle of ``a`` (``P`` a Gram matrix,
    so ``H`` is positive definite for ``w > 0``). False (the caller then uses :func:`lu_solve`
    on ``rI + PW``) unless every ``w_i`` is finite and above 1e-300 with ``r/w_i`` finite,
    and every pivot is positive."""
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
def ldl_apply(a, x, k):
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
def lu_solve(a, x, k):
    """Solve ``a y = b`` in place by Gaussian elimination with partial pivoting: ``a`` is
    overwritten, the first ``k`` columns of ``x`` hold ``b`` and receive ``y``. Returns ok."""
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
def lq_solve(p, w, r, g, x, k):
    r"""Eq. (9) in attention space: solve ``(rI + P W) y = b`` for the first ``k`` columns of
    ``x`` in place (``g`` (m, m) is scratch). For ``w > 0``, ``rI + PW = (P + rW^{-1}) W``:
    the ``L D L^T`` factors of ``P + rW^{-1}`` (positive definite), then ``y = W^{-1}``
    times their solution; otherwise the pivoted LU of ``rI + PW`` (a weight 0). This is the
    one factorisation of the lower layer; :mod:`bimanual.attention.kernel` reads ``E`` and its
    derivatives from it. Returns ok."""
    m = p.shape[0]
    if ldl_factor(p, w, r, g):
        ldl_apply(g, x, k)
        for i in range(m):
            iw = 1.0 / w[i]
            for j in range(k):
                x[i, j] *= iw
        return True
    for i in range(m):
        for j in range(m):
            g[i, j] = p[i, j] * w[j]
        g[i, i] += r
    return lu_solve(g, x, k)


@_jit
def attention_plan(rows, w, e, r, u):
    r"""Eq. (9) from the residuals: ``u = C^T (w ⊙ e) / r`` into ``u`` (N-1,).

    The normal equations ``(rI + C^T W C) u = C^T W z`` give ``r u = C^T W (z - C u) =
    C^T W e`` with ``e = r (rI + PW)^{-1} z`` the residuals of the weighted rows, so the
    input needs no second solve."""
    for j in range(u.shape[0]):
        s = 0.0
        for a in range(w.shape[0]):
            s += rows[a, j] * w[a] * e[a]
        u[j] = s / r


@_jit
def rollout(damping, velocity, position, u, xv, xp):
    """Eq. (2) with the closed forms: the states ``x_v[2..N]``, ``x_p[2..N]`` reached from
    ``x[1] = [velocity, position]`` under inputs ``u[1..N-1]`` (into ``xv``, ``xp``)."""
    n1 = u.shape[0]
    for t in range(2, n1 + 2):
        sv, sp = free_response(damping, velocity, position, t - 1)
        for c in range(t - 1):
            dec_c, dr_c = decay_drift(damping, t - 2 - c)
            sv += dec_c * u[c]
            sp += dr_c * u[c]
        xv[t - 2] = sv
        xp[t - 2] = sp


# ---------------------------------------------------------------- Riccati recursion (O(N))
# The same eq. (9) in state space, for the large-horizon kernel of the solver. With the
# deviation d_t = x_t - A^{t-1} x[1] from the zero-input response, d_{t+1} = A d_t + B u_t,
# d_1 = 0, and Q_t = diag(q_v, q_p)[t] holding the attention weights ``w`` at their rows
# (the position rows of the free steps t = N-k+1..N, and q_v[N] if ``velocity_row``), the
# minimiser of  ½ u^T (rI + C^T W C) u - y^T C u  is found by the backward Riccati recursion
#
#     g_t = r + B^T S_{t+1} B,  L_t = B^T S_{t+1} A / g_t,
#     S_t = Q_t + A^T S_{t+1} A - g_t L_t^T L_t,  S_N = Q_N,
#
# (depends on w only: :func:`riccati_factor`) and, per right-hand side y (entries placed as
# l_t at the same rows), s_N = l_N, s_t = l_t + (A - B L_t)^T s_{t+1},
# u_t = B^T s_{t+1} / g_t - L_t d_t (:func:`riccati_apply`). ``C u`` is then
# ``K y = C (rI + C^T W C)^{-1} C^T y``: with y = w ⊙ z it is C u of eq. (9) (e = z - C u),
# with y = e_N it is k = K e_N of the error gradient. 2 x 2 algebra, O(N) per call.
# ``A = [[a, 0], [b, 1]]`` with ``(a, b) = decay_drift(δ, 1)`` and ``B = [1, 0]^T``.


@_jit
def riccati_factor(a, b, r, n, k, velocity_row, w, gain0, gain1, gs):
    """Backward Riccati recursion for the weights ``w`` (m,) (``w >= 0``): the gains
    ``L_t = (gain0, gain1)[t]`` and ``1 / g_t`` (into ``gs``) of the transitions
    ``t -> t+1``, index ``t - 1`` (N-1 entries each)."""
    first = n - k  # 0-based step index of the first free step t = N-k+1
    s00 = w[k] if velocity_row else 0.0  # S_N = Q_N = diag(q_v, q_p)[N]
    s01 = 0.0
    s11 = w[k - 1]
    for i in range(n - 2, -1, -1):
        h0 = s00 * a + s01 * b  # B^T S A
        h1 = s01
        inv = 1.0 / (r + s00)  # 1 / g_t
        gs[i] = inv
        l0 = h0 * inv
        l1 = h1 * inv
        gain0[i] = l0
        gain1[i] = l1
        n00 = a * h0 + b * (s01 * a + s11 * b) - h0 * l0
        n01 = a * s01 + b * s11 - h0 * l1
        n11 = s11 - h1 * l1 + (w[i - first] if i >= first else 0.0)
        s00, s01, s11 = n00, n01, n11


@_jit
def riccati_apply(a, b, n, k, velocity_row, gain0, gain1, gs, y, ff, u, out):
    """``out = K y`` (m,) for the last :func:`riccati_factor`: the affine backward pass for
    ``y`` (attention space, m,) and the forward rollout from ``d_1 = 0``; the inputs
    ``u[1..N-1]`` go into ``u`` (N-1,), ``ff`` (N-1,) is scratch."""
    first = n - k
    s0 = y[k] if velocity_row else 0.0  # s_N = l_N
    s1 = y[k - 1]
    for i in range(n - 2, -1, -1):
        ff[i] = s0 * gs[i]  # B^T s_{t+1} / g_t
        ns0 = (a - gain0[i]) * s0 + b * s1
        ns1 = (y[i - first] if i >= first else 0.0) - gain1[i] * s0 + s1
        s0, s1 = ns0, ns1
    d0, d1 = 0.0, 0.0
    for i in range(n - 1):
        ui = ff[i] - gain0[i] * d0 - gain1[i] * d1
        u[i] = ui
        d0, d1 = a * d0 + ui, b * d0 + d1  # d at step index i + 1
        j = i + 1 - first
        if j >= 0:
            out[j] = d1
    if velocity_row:
        out[k] = d0


@_jit
def riccati_apply2(a, b, n, k, velocity_row, gain0, gain1, gs, y, z, ff, fz):
    """:func:`riccati_apply` for two right-hand sides in one pass, in place:
    ``y <- K y``, ``z <- K z`` (``ff``, ``fz`` (N-1,) are scratch; no inputs returned)."""
    first = n - k
    s0 = y[k] if velocity_row else 0.0
    s1 = y[k - 1]
    q0 = z[k] if velocity_row else 0.0
    q1 = z[k - 1]
    for i in range(n - 2, -1, -1):
        gi, l0, l1 = gs[i], gain0[i], gain1[i]
        ff[i] = s0 * gi
        fz[i] = q0 * gi
        ly = y[i - first] if i >= first else 0.0
        lz = z[i - first] if i >= first else 0.0
        s0, s1 = (a - l0) * s0 + b * s1, ly - l1 * s0 + s1
        q0, q1 = (a - l0) * q0 + b * q1, lz - l1 * q0 + q1
    d0, d1, e0, e1 = 0.0, 0.0, 0.0, 0.0
    for i in range(n - 1):
        l0, l1 = gain0[i], gain1[i]
        uy = ff[i] - l0 * d0 - l1 * d1
        uz = fz[i] - l0 * e0 - l1 * e1
        d0, d1 = a * d0 + uy, b * d0 + d1
        e0, e1 = a * e0 + uz, b * e0 + e1
        j = i + 1 - first
        if j >= 0:
            y[j] = d1
            z[j] = e1
    if velocity_row:
        y[k] = d0
        z[k] = e0


@_jit
def row_norms(damping, n):
    """``(b_p[N]^T b_p[N], b_v[N]^T b_v[N])`` of eq. (4): ``Σ_{j < N-1} g_j^2`` and
    ``Σ_{j < N-1} e^{-2jδ}`` (:func:`decay_drift`), the scales of the one-dimensional closed
    forms (``γ = r / b^T b``)."""
    sp = 0.0
    sv = 0.0
    for j in range(n - 1):
        dv, dp = decay_drift(damping, j)
        sp += dp * dp
        sv += dv * dv
    return sp, sv


@_jit
def gram_diagonal(damping, n, k, velocity_row, out):
    """``diag(P) = diag(C C^T)`` (m,) in O(N) (into ``out``): ``Σ_{j < t-1} g_j^2`` for the
    position row of step ``t`` and ``Σ_{j < N-1} e^{-2jδ}`` for the velocity row."""
    first = n - k
    cum = 0.0
    for t in range(2, n + 1):
        cum += decay_drift(damping, t - 2)[1] ** 2
        j = t - 1 - first
        if j >= 0:
            out[j] = cum
    if velocity_row:
        out[k] = row_norms(damping, n)[1]


@_jit
def rollout_recursive(damping, velocity, position, u, xv, xp):
    """Eq. (2) by the recursion ``x[t+1] = A x[t] + B u[t]`` (O(N), for large horizons):
    the states ``x_v[2..N]``, ``x_p[2..N]`` from ``x[1] = [velocity, position]``."""
    a, b = decay_drift(damping, 1)
    v, p = velocity, position
    for i in range(u.shape[0]):
        v, p = a * v + u[i], b * v + p
        xv[i] = v
        xp[i] = p


# ---------------------------------------------------------------- coupled actuators
# Two paddles whose inputs drag each other (docs/coupling.md): the receiving paddle R is
# driven by u_R + κ u_L, the idle paddle L by u_L + κ u_R. The plan of a flight is the LQ
# of eq. (9) over the joint input U = (u_R, u_L) (2(N-1),): a row c^T of R's lifted input
# response (eq. 4) becomes the joint row [c^T, κ c^T], a row h^T of L's becomes
# [κ h^T, h^T]. With the penalties r_R, r_L and, for idle = "active", the idle paddle held
# at its coasting position at t = N (the constraint g^T U = 0, g = [κ b_pL[N]; b_pL[N]]):
#
#     U = M C^T W e / r_R,   e = r_R (r_R I + P W)^{-1} z,   P = C M C^T,
#     M = D - (D g)(D g)^T / (g^T D g),   D = diag(I, (r_R / r_L) I)      (active),
#     M = diag(I, 0)                                                      (passive: u_L = 0),
#
# M the joint inverse penalty normalised by r_R, so that P, z and the kernel of
# bimanual.attention.kernel are those of eq. (9) with r = r_R (at κ = 0, P = C C^T).


@_jit
def idle_row(n, idle_damping, kappa, g):
    """``g`` (2(N-1),): the idle paddle's position at ``t = N`` as a joint row,
    ``[κ b_pL[N]^T, b_pL[N]^T]`` (``b_pL[N]`` of eq. 4 with the idle paddle's damping)."""
    n1 = n - 1
    for c in range(n1):
        gp = decay_drift(idle_damping, n - 2 - c)[1]
        g[c] = kappa * gp
        g[n1 + c] = gp


@_jit
def joint_rows(n, k, kappa, centering, idle_damping, velocity_row, rows, joint):
    """The attended rows as rows of the joint lifted response, into ``joint`` (m, 2(N-1)):
    ``[c^T, κ c^T]`` for each row ``c^T`` of ``rows`` (:func:`attention_rows`) and, for the
    velocity row, minus ``c/N`` times the idle paddle's position row at ``t = N``: the target
    ``v_d`` of eq. (18) aims at the opposing paddle where the joint plan puts it, so the
    tracked quantity is ``x_vR[N] - (c/N) x_pL[N]`` (docs/coupling.md)."""
    m = rows.shape[0]
    n1 = n - 1
    for a in range(m):
        for c in range(n1):
            joint[a, c] = rows[a, c]
            joint[a, n1 + c] = kappa * rows[a, c]
    if velocity_row:
        s = centering / n
        for c in range(n1):
            gp = decay_drift(idle_damping, n - 2 - c)[1]
            joint[k, c] -= s * kappa * gp
            joint[k, n1 + c] -= s * gp


@_jit
def joint_metric(x, active, ratio, g, out):
    """``out = M x`` for a joint vector ``x`` (2(N-1),): ``M`` of the module's coupled
    section, ``ratio = r_R / r_L``."""
    n1 = x.shape[0] // 2
    if not active:
        for c in range(n1):
            out[c] = x[c]
            out[n1 + c] = 0.0
        return
    gdg = 0.0
    gdx = 0.0
    for c in range(2 * n1):
        dc = 1.0 if c < n1 else ratio
        gdg += g[c] * dc * g[c]
        gdx += g[c] * dc * x[c]
    f = gdx / gdg if gdg > 0.0 else 0.0  # g = 0 (N = 2): nothing to hold
    for c in range(2 * n1):
        dc = 1.0 if c < n1 else ratio
        out[c] = dc * (x[c] - g[c] * f)


@_jit
def joint_gram(joint, active, ratio, g, mj, p):
    """``P = C M C^T`` (m, m) into ``p`` for the joint rows ``C``; ``mj`` (m, 2(N-1))
    receives ``M c_a`` for each row."""
    m = joint.shape[0]
    w2 = joint.shape[1]
    for a in range(m):
        joint_metric(joint[a], active, ratio, g, mj[a])
    for a in range(m):
        for b in range(a + 1):
            s = 0.0
            for c in range(w2):
                s += joint[a, c] * mj[b, c]
            p[a, b] = s
            p[b, a] = s


@_jit
def joint_plan(joint, w, e, r, active, ratio, g, y, u):
    r"""Eq. (9) of the joint plan from the residuals: ``U = M C^T (w ⊙ e) / r`` into ``u``
    (2(N-1),) (``u_R`` then ``u_L``; ``y`` (2(N-1),) is scratch), as
    :func:`attention_plan` for one paddle."""
    for j in range(joint.shape[1]):
        s = 0.0
        for a in range(w.shape[0]):
            s += joint[a, j] * w[a] * e[a]
        y[j] = s / r
    joint_metric(y, active, ratio, g, u)
