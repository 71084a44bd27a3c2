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

from ._errors import DimensionError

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
    hessian = r * np.eye(n) + b_bar.T @ (q[:, None] * b_bar)  # rI + B^T Q B
    return np.linalg.solve(hessian, b_bar.T @ (q * z))  # Eq. (9)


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

try:
    _AS_PYTHON = bool(__bimanual_as_python__)  # type: ignore[name-defined]  # noqa: F821
except NameError:
    _AS_PYTHON = False

if _AS_PYTHON:
    def _jit(fn):
        return fn
else:
    from numba import njit as _njit

    _jit = _njit(cache=True, nogil=True, error_model="numpy")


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
    for a in range(rows.shape[0]):
        for c in range(n - 1):
            rows[a, c] = 0.0
    for a in range(k):
        t = n - k + 1 + a
        for c in range(t - 1):
            rows[a, c] = decay_drift(damping, t - 2 - c)[1]
    if velocity_row:
        for c in range(n - 1):
            rows[k, c] = decay_drift(damping, n - 2 - c)[0]


@_jit
def free_response(damping, velocity, position, steps):
    """``A^{steps} x`` for ``x = [velocity, position]`` (eq. 3): ``(velocity, position)``."""
    dec, dr = decay_drift(damping, steps)
    return dec * velocity, position + dr * velocity


@_jit
def attention_plan(rows, p, z, w, r, g, x, u):
    r"""Eq. (9) in attention space: ``u = C^T (rI + W P)^{-1} (w ⊙ z)`` into ``u`` (N-1,).

    By the push-through identity this equals ``(rI + C^T W C)^{-1} C^T W z`` of eq. (9) with
    ``Q`` non-zero only at the rows ``C``. ``g`` (m, m) and ``x`` (m, >= 1) are scratch.
    Returns False when ``rI + WP`` is singular (``u`` is then zero)."""
    m = z.shape[0]
    for a in range(m):
        for c in range(m):
            g[a, c] = w[a] * p[a, c]
        g[a, a] += r
        x[a, 0] = w[a] * z[a]
    ok = _gauss(g, x)
    for j in range(u.shape[0]):
        s = 0.0
        if ok:
            for a in range(m):
                s += rows[a, j] * x[a, 0]
        u[j] = s
    return ok


@_jit
def _gauss(a, x):
    """Solve ``a y = x[:, 0]`` in place (partial pivoting); False if singular."""
    m = a.shape[0]
    for c in range(m):
        piv = c
        best = abs(a[c, c])
        for i in range(c + 1, m):
            if abs(a[i, c]) > best:
                best = abs(a[i, c])
                piv = i
        if best == 0.0 or not best < math.inf:
            return False
        if piv != c:
            for j in range(m):
                a[c, j], a[piv, j] = a[piv, j], a[c, j]
            x[c, 0], x[piv, 0] = x[piv, 0], x[c, 0]
        for i in range(c + 1, m):
            f = a[i, c] / a[c, c]
            if f != 0.0:
                for j in range(c + 1, m):
                    a[i, j] -= f * a[c, j]
                x[i, 0] -= f * x[c, 0]
    for c in range(m - 1, -1, -1):
        s = x[c, 0]
        for j in range(c + 1, m):
            s -= a[c, j] * x[j, 0]
        x[c, 0] = s / a[c, c]
    return True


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
