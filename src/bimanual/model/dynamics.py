r"""Pong model (paper §II): paddle and ball dynamics, and the lifted (stacked) prediction.

State ordering (defined once, here)
-----------------------------------
* Paddle state ``x = [x_v, x_p]``: velocity first, then position (paper Table I).
* Ball state ``xi = [xi_v; xi_p]`` with ``xi_v = [vertical, horizontal]`` and
  ``xi_p = [vertical, horizontal]`` (paper §II-B, component 1 vertical, 2 horizontal).

Time unit
---------
One step of the discrete dynamics is one unit of time: ``A = expm(A')`` integrates the
continuous damped point mass over a unit interval (reading note 9, docs/reading-notes.md).
With the paper's numbers (1.3 m/s horizontal speed, 1.3 m between paddles, ``N = 10``) one step corresponds
to 0.1 s physically, but damping ``delta`` is given *per step* and velocities are in metres
per step throughout this library.

Indexing
--------
A flight (segment) runs over steps ``t = 1..N``: ``t = 1`` is the step right after the last
collision and the collision with the receiving paddle happens at ``t = N``. Inputs
``u[1..N-1]`` drive ``x[1] -> x[N]``. Python arrays are zero-based: ``u[s-1]`` is the paper's
``u[s]`` and row ``t-2`` of a lifted quantity is the paper's step ``t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._errors import DimensionError

__all__ = [
    "paddle_matrices",
    "lifted_matrices",
    "PaddleModel",
    "ball_positions",
    "flight_transition",
    "collide",
    "coast",
    "decay_and_drift",
]

VELOCITY = 0  # index of the velocity component in a paddle state
POSITION = 1  # index of the position component in a paddle state


def _check_horizon(horizon: int) -> int:
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)):
        raise TypeError(f"horizon must be an integer >= 2, got {horizon!r}")
    if horizon < 2:
        raise ValueError(f"horizon must be >= 2, got {horizon}")
    return int(horizon)


def paddle_matrices(damping: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Discrete paddle dynamics of eq. (1) (paper §V: ``A = e^{A'}``).

    .. math:: A = \exp\begin{bmatrix}-\delta & 0\\ 1 & 0\end{bmatrix}
              = \begin{bmatrix}e^{-\delta} & 0\\ (1-e^{-\delta})/\delta & 1\end{bmatrix},
              \qquad B = \begin{bmatrix}1\\0\end{bmatrix}

    Parameters
    ----------
    damping : float
        ``delta >= 0``, per unit step (1/step).

    Returns
    -------
    A : (2, 2) ndarray
    B : (2,) ndarray
    """
    delta = float(damping)
    if not np.isfinite(delta) or delta < 0:
        raise ValueError(f"damping must be a finite number >= 0, got {damping!r}")
    decay = np.exp(-delta)
    # (1 - e^{-delta}) / delta, continuous at delta = 0 (expm1 keeps precision for small delta)
    drift = 1.0 if delta == 0.0 else -np.expm1(-delta) / delta
    a = np.array([[decay, 0.0], [drift, 1.0]])
    b = np.array([1.0, 0.0])
    return a, b


def lifted_matrices(a: np.ndarray, b: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    r"""Stacked prediction ``x = A_bar x[1] + B_bar u`` of eqs. (2)–(4).

    Parameters
    ----------
    a : (2, 2) ndarray
    b : (2,) ndarray
    horizon : int
        ``N >= 2``; the stacked state omits ``x[1]``.

    Returns
    -------
    a_bar : (2(N-1), 2) ndarray
        Rows ``2(t-2), 2(t-2)+1`` hold ``A^{t-1}`` for ``t = 2..N`` (eq. 3).
    b_bar : (2(N-1), N-1) ndarray
        Block ``(t, s)`` is ``A^{t-1-s} B`` for ``s < t`` and zero otherwise (eq. 4).
    """
    n = _check_horizon(horizon)
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float).reshape(-1)
    if a.shape != (2, 2):
        raise DimensionError(f"a must have shape (2, 2), got {a.shape}")
    if b.shape != (2,):
        raise DimensionError(f"b must have shape (2,), got {b.shape}")
    powers = [np.eye(2)]
    for _ in range(n - 1):
        powers.append(a @ powers[-1])
    a_bar = np.vstack(powers[1:n])  # Eq. (3): A, A^2, ..., A^{N-1}
    b_bar = np.zeros((2 * (n - 1), n - 1))
    for t in range(2, n + 1):  # Eq. (4): block lower-triangular Toeplitz
        for s in range(1, t):
            b_bar[2 * (t - 2) : 2 * (t - 2) + 2, s - 1] = powers[t - 1 - s] @ b
    return a_bar, b_bar


@dataclass(frozen=True)
class PaddleModel:
    r"""One paddle's dynamics over a flight of ``horizon`` steps (eqs. 1–4).

    Attributes
    ----------
    damping : float
        ``delta`` (1/step).
    horizon : int
        ``N``, steps per flight; the collision happens at ``t = N``.
    """

    damping: float
    horizon: int

    def __post_init__(self) -> None:
        _check_horizon(self.horizon)
        paddle_matrices(self.damping)  # validates damping

    @property
    def a(self) -> np.ndarray:
        return paddle_matrices(self.damping)[0]

    @property
    def b(self) -> np.ndarray:
        return paddle_matrices(self.damping)[1]

    def lifted(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A_bar, B_bar)`` of eqs. (3)–(4)."""
        return lifted_matrices(self.a, self.b, self.horizon)

    def position_rows(self) -> np.ndarray:
        r"""``B_p`` (``(N-1, N-1)``): the position rows of ``B_bar``; row ``t-2`` is
        ``b_p[t]^T``. Its first row and last column are zero (``e_p^T B = 0``)."""
        return self.lifted()[1][POSITION::2]

    def terminal_velocity_row(self) -> np.ndarray:
        r"""``b_v[N]^T`` (``(N-1,)``): how each input moves ``x_v[N]``; entry ``s-1`` is
        ``e^{-delta (N-1-s)}``."""
        row: np.ndarray = self.lifted()[1][2 * (self.horizon - 2) + VELOCITY]
        return row

    def free_response(self, x1: np.ndarray) -> np.ndarray:
        r"""``A_bar x[1]`` reshaped to ``(N-1, 2)``: the zero-input states at ``t = 2..N``."""
        x1 = np.asarray(x1, dtype=float)
        if x1.shape != (2,):
            raise DimensionError(f"x1 must have shape (2,) = [velocity, position], got {x1.shape}")
        free: np.ndarray = (self.lifted()[0] @ x1).reshape(self.horizon - 1, 2)
        return free

    def coast(self, x: np.ndarray, steps: int) -> np.ndarray:
        """State after ``steps`` steps with zero input.

        The idle paddle coasts (reading note 6, docs/reading-notes.md).
        """
        state: np.ndarray = np.linalg.matrix_power(self.a, int(steps)) @ np.asarray(x, float)
        return state

    def simulate(self, x1: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Roll eq. (1) forward: states ``x[1..N]`` as an ``(N, 2)`` array for inputs
        ``u[1..N-1]``."""
        u = np.asarray(u, dtype=float)
        if u.shape != (self.horizon - 1,):
            raise DimensionError(f"u must have shape ({self.horizon - 1},), got {u.shape}")
        a, b = self.a, self.b
        xs = np.empty((self.horizon, 2))
        xs[0] = x1
        for t in range(self.horizon - 1):
            xs[t + 1] = a @ xs[t] + b * u[t]
        return xs


def ball_positions(position: float, velocity: float, horizon: int) -> np.ndarray:
    r"""Vertical ball position over a flight, ``t = 1..N`` (docs/reading-notes.md, notation).

    .. math:: e_1^\top \xi_p[t] = y_1 + (t-1)\, v_y

    This is eq. (5) read with ``N - 1`` flight steps from ``t = 1`` to the collision at
    ``t = N`` (see ``docs/paper-mapping.md``).
    """
    n = _check_horizon(horizon)
    return float(position) + np.arange(n) * float(velocity)


def flight_transition(horizon: int) -> np.ndarray:
    r"""Ball transition from ``t = 1`` (after a hit) to the next collision ``t = N`` (eq. 5).

    .. math:: \xi[N] = \begin{bmatrix} I & 0\\ (N-1) I & I\end{bmatrix} \xi[1]

    The paper prints ``N I``; with the collision step (eq. 8) that would put ``N + 1`` steps
    between collisions, while eqs. (17)–(19) use ``N``. We use ``N - 1`` here so that
    collisions are exactly ``N`` steps apart (docs/reading-notes.md, notation).
    """
    n = _check_horizon(horizon)
    eye = np.eye(2)
    return np.block([[eye, np.zeros((2, 2))], [(n - 1) * eye, eye]])


def decay_and_drift(damping: ArrayLike, steps: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    r"""``e^{-jδ}`` and ``g_j = (1 - e^{-jδ})/δ`` (``g_j = j`` at ``δ = 0``), broadcast.

    With ``A = e^{A'}`` of eq. (1), ``A^j x = [e^{-jδ} x_v,\; x_p + g_j x_v]`` and
    ``A^j B = [e^{-jδ}, g_j]``: these are the entries of every matrix power the model needs.
    """
    d = np.asarray(damping, dtype=float)
    j = np.asarray(steps, dtype=float)
    dj = d * j
    decay = np.exp(-dj)
    with np.errstate(divide="ignore", invalid="ignore"):
        drift = np.where(d > 0, -np.expm1(-dj) / np.where(d > 0, d, 1.0), j)
    return decay, drift


def coast(damping: ArrayLike, velocity: ArrayLike, position: ArrayLike, steps: ArrayLike
          ) -> tuple[np.ndarray, np.ndarray]:
    r"""The paddle state ``A^{steps} x`` with zero input (the idle paddle, reading note 6),
    broadcast over arrays: ``(velocity (m/step), position (m))``.

    .. math:: A^j x = \begin{bmatrix} e^{-jδ} x_v \\ x_p + g_j x_v \end{bmatrix}
    """
    decay, drift = decay_and_drift(damping, steps)
    v = np.asarray(velocity, dtype=float)
    return decay * v, np.asarray(position, dtype=float) + drift * v


def collide(ball: ArrayLike, paddle_velocity: ArrayLike) -> np.ndarray:
    r"""Ball state one step after a collision, eqs. (6)–(8).

    .. math:: \xi_v[N_i+1] = \mathrm{diag}(1, -1)\,\xi_v[N_i] + [x_v[N_i], 0]^\top,\qquad
              \xi_p[N_i+1] = \xi_p[N_i] + \xi_v[N_i+1]

    Parameters
    ----------
    ball : (..., 4) ndarray
        ``[v_vert, v_horiz, p_vert, p_horiz]`` at the collision step (one ball, or a stack).
    paddle_velocity : float or (...) ndarray
        ``x_v[N_i]`` of the hitting paddle (m/step).
    """
    ball = np.asarray(ball, dtype=float)
    if ball.shape[-1:] != (4,):
        raise DimensionError(f"ball must have shape (4,) or (..., 4), got {ball.shape}")
    v = np.stack([ball[..., 0] + paddle_velocity, -ball[..., 1]], axis=-1)  # Eq. (7)
    p = ball[..., 2:] + v  # Eq. (8)
    return np.concatenate([v, p], axis=-1)
