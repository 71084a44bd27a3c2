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
