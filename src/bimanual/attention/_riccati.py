r"""``E(w)``, ``dE/dw`` and Hessian-vector products in ``O(N)`` via the LQ structure (§III–IV-A).

:mod:`._kernel` evaluates the collision error with dense ``m x m`` algebra in attention space.
The same quantities follow from the lower controller's LQ problem (eq. 9) written in state
space, where a backward Riccati recursion with ``2 x 2`` matrices factors it in ``O(N)``.

State-space form
----------------
With the deviation ``d_t = x_t - A^{t-1} x[1]`` from the zero-input response,
``d_{t+1} = A d_t + B u_t``, ``d_1 = 0`` (state ``[velocity, position]``, eq. 1), the rows
``C`` of :mod:`._kernel` read ``(C u)_j = e_p^\top d_t`` for a free position step ``t`` and
``e_v^\top d_N`` for the terminal velocity row. Every kernel quantity is ``C`` applied to the
minimiser of

.. math:: \tfrac12 \mathbf u^\top M \mathbf u - \mathbf y^\top C \mathbf u
          = \sum_t \tfrac12 d_t^\top Q_t d_t - l_t^\top d_t + \tfrac r2 \sum_t u_t^2,
          \qquad M = rI + C^\top W C,

i.e. ``K y = C M^{-1} C^T y`` with ``Q_t = diag(q_v, q_p)[t]`` (the weights ``w`` placed at
their rows) and ``l_t`` the entries of ``y`` placed likewise:

* ``y = w ⊙ z`` gives ``C u`` of eq. (9), hence ``e = z - C u`` and ``E = e_N`` (eq. 11);
* ``y = e_{i_err}`` gives ``k = K e_N``, hence ``dE/dw = -e ⊙ k`` (PAPER_NOTES item 8);
* ``y = e ⊙ v`` and ``y = k ⊙ v`` give the Hessian-vector product
  ``H v = k ⊙ K(e ⊙ v) + e ⊙ K(k ⊙ v)`` of ``d2E = K ⊙ (k e^T + e k^T)``.

Recursions (value function ``V_t(d) = ½ d^T S_t d - s_t^T d``)
----------------------------------------------------------------
.. math:: g_t = r + B^\top S_{t+1} B,\quad L_t = B^\top S_{t+1} A / g_t,\quad
          S_t = Q_t + A^\top S_{t+1} A - g_t L_t^\top L_t,\quad S_N = Q_N

(the factorisation: depends on ``w`` only) and, per right-hand side,

.. math:: s_N = l_N,\quad s_t = l_t + (A - B L_t)^\top s_{t+1},\qquad
          u_t = B^\top s_{t+1} / g_t - L_t d_t .

All loops are scalar and compiled with numba when it is installed (the ``fast`` extra);
without numba the same code runs as plain Python (correct, but 150-200x slower: at
``N = 1000`` one ``E`` + gradient costs 5.4 ms instead of 32 µs, one Hessian-vector product
4 ms instead of 22 µs). With numba every call is ``O(N)``: 8 µs (call overhead) at ``N = 10``,
32 µs at ``N = 1000``, 250 µs at ``N = 10000``.
"""

from __future__ import annotations

import numpy as np

try:  # optional dependency
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised when numba is absent
    HAVE_NUMBA = False

from ..dynamics import paddle_matrices

__all__ = ["HAVE_NUMBA", "LQKernel"]


def _jit(fn):
    return njit(cache=True, nogil=True, error_model="numpy")(fn) if HAVE_NUMBA else fn


@_jit
def _factor(a, b, r, qp, qv):
    """Backward Riccati recursion. ``qp`` (N,): position weights at ``t = 1..N``; ``qv``:
    terminal velocity weight. Returns gains ``L`` (N-1, 2) and ``g`` (N-1,) for the
    transitions ``t -> t+1``."""
    n = qp.shape[0]
    gain = np.zeros((n - 1, 2))
    g = np.zeros(n - 1)
    s00, s01, s11 = qv, 0.0, qp[n - 1]  # S_N = Q_N = diag(q_v, q_p)[N]
    for i in range(n - 2, -1, -1):
        h0 = s00 * a + s01 * b  # B^T S A (B = e_v, A = [[a, 0], [b, 1]])
        h1 = s01
        gi = r + s00
        g[i] = gi
        gain[i, 0] = h0 / gi
        gain[i, 1] = h1 / gi
        # S_t = Q_t + A^T S A - h h^T / g
        n00 = a * h0 + b * (s01 * a + s11 * b) - h0 * h0 / gi
        n01 = a * s01 + b * s11 - h0 * h1 / gi
        n11 = s11 - h1 * h1 / gi + qp[i]
        s00, s01, s11 = n00, n01, n11
    return gain, g


@_jit
def _sweep(a, b, gain, g, lp, lv, cu, vel, pos):
    """For each right-hand side ``j`` (rows of ``lp`` (nrhs, N) and ``lv`` (nrhs,)): the
    affine backward pass and the forward rollout from ``d_1 = 0``. Writes inputs ``cu``
    (nrhs, N-1) and deviations ``vel``, ``pos`` (nrhs, N) at ``t = 1..N``."""
    nrhs, n = lp.shape
    ff = np.zeros(n - 1)
    for j in range(nrhs):
        s0, s1 = lv[j], lp[j, n - 1]  # s_N = l_N
        for i in range(n - 2, -1, -1):
            ff[i] = s0 / g[i]  # B^T s_{t+1} / g_t
            ns0 = (a - gain[i, 0]) * s0 + b * s1  # s_t = l_t + (A - B L_t)^T s_{t+1}
            ns1 = lp[j, i] - gain[i, 1] * s0 + s1
            s0, s1 = ns0, ns1
        d0, d1 = 0.0, 0.0
        vel[j, 0] = 0.0
        pos[j, 0] = 0.0
        for i in range(n - 1):
            u = ff[i] - gain[i, 0] * d0 - gain[i, 1] * d1
            cu[j, i] = u
            d0, d1 = a * d0 + u, b * d0 + d1
            vel[j, i + 1] = d0
            pos[j, i + 1] = d1


class LQKernel:
    r"""``O(N)`` evaluator of the attention kernel of :mod:`._kernel` for one task.

    Parameters
    ----------
    damping : float
        ``δ >= 0`` (1/step).
    horizon : int
        ``N >= 2``.
    free_dims : int
        ``k``: the free position steps are the last ``k`` of ``t = 2..N``.
    velocity_row : bool
        Whether the terminal velocity row ``b_v[N]^T`` is weighted (coordination, eq. 24);
        it is the last entry of ``w``.
    z : (m,) ndarray
        Zero-input errors of the rows (``m = k`` or ``k + 1``), as :func:`._kernel`.
    r : float
        Control penalty ``r > 0``.

    Notes
    -----
    ``factor(w)`` must be called (directly or via :meth:`terms`) before :meth:`apply_k`,
    :meth:`hvp` and :meth:`control`; they reuse the last factorisation.
    """

    def __init__(self, damping: float, horizon: int, free_dims: int, velocity_row: bool,
                 z: np.ndarray, r: float) -> None:
        self.n = int(horizon)
        self.k = int(free_dims)
        self.has_v = bool(velocity_row)
        self.m = self.k + int(self.has_v)
        if not 1 <= self.k <= self.n - 1:
            raise ValueError(f"free_dims must be in 1..{self.n - 1}, got {free_dims}")
        self.z = np.asarray(z, dtype=float).copy()
        if self.z.shape != (self.m,):
            raise ValueError(f"z must have shape ({self.m},), got {self.z.shape}")
        if not r > 0:
            raise ValueError(f"r must be > 0, got {r}")
        self.r = float(r)
        amat, _ = paddle_matrices(damping)
        self.a, self.b = float(amat[0, 0]), float(amat[1, 0])
        self.i_err = self.k - 1
        self.first = self.n - self.k  # 0-based index of the first free step t = N-k+1
        self._fact = None

    # ------------------------------------------------------------ placement helpers
    def _place(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Attention-space vectors ``y`` (nrhs, m) -> per-step position and terminal
        velocity entries ``(nrhs, N)``, ``(nrhs,)``."""
        lp = np.zeros((y.shape[0], self.n))
        lp[:, self.first:] = y[:, :self.k]
        lv = y[:, self.k].copy() if self.has_v else np.zeros(y.shape[0])
        return lp, lv

    def _rows(self, vel: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """``C u``: deviations at the weighted rows, (nrhs, m)."""
        out = pos[:, self.first:]
        if self.has_v:
            out = np.concatenate([out, vel[:, -1:]], axis=1)
        return out

    def _run(self, y: np.ndarray):
        if self._fact is None:
            raise RuntimeError("LQKernel.factor(w) must be called first")
        y = np.ascontiguousarray(np.atleast_2d(y), dtype=float)
        lp, lv = self._place(y)
        nr = y.shape[0]
        cu = np.empty((nr, self.n - 1))
        vel = np.empty((nr, self.n))
        pos = np.empty((nr, self.n))
        gain, g = self._fact
        _sweep(self.a, self.b, gain, g, lp, lv, cu, vel, pos)
        return cu, vel, pos

    # ------------------------------------------------------------ public API
    def factor(self, w: np.ndarray) -> None:
        """Backward Riccati factorisation for the weights ``w`` (m,), ``w >= 0``."""
        w = np.asarray(w, dtype=float)
        if w.shape != (self.m,):
            raise ValueError(f"w must have shape ({self.m},), got {w.shape}")
        qp = np.zeros(self.n)
        qp[self.first:] = w[:self.k]
        qv = float(w[self.k]) if self.has_v else 0.0
        self._fact = _factor(self.a, self.b, self.r, qp, qv)
        self._w = w.copy()

    def apply_k(self, y: np.ndarray) -> np.ndarray:
        r"""``K y = C (rI + C^T W C)^{-1} C^T y`` for ``y`` (m,) or (nrhs, m)."""
        y = np.asarray(y, dtype=float)
        _, vel, pos = self._run(y)
        out = self._rows(vel, pos)
        return out[0] if y.ndim == 1 else out

    def terms(self, w: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        r"""Factor at ``w`` and return ``(E, dE/dw, e, k)`` (eqs. 11, 16 in the form of
        :mod:`._kernel`): ``e = z - C u``, ``k = K e_N``, ``dE/dw = -e ⊙ k``."""
        self.factor(w)
        y = np.zeros((2, self.m))
        y[0] = self._w * self.z  # C^T W z: eq. (9)
        y[1, self.i_err] = 1.0  # collision row
        ky = self.apply_k(y)
        e = self.z - ky[0]
        k = ky[1]
        self._e, self._k = e, k
        return float(e[self.i_err]), -e * k, e, k

    def error(self, w: np.ndarray) -> float:
        """``E(w)`` only (one factorisation and one sweep); the factorisation of the last
        :meth:`terms` call is kept for :meth:`hvp`."""
        saved = (self._fact, getattr(self, "_w", None))  # keep the factorisation of terms()
        self.factor(w)
        e = self.z - self.apply_k(np.asarray(w, dtype=float) * self.z)
        self._fact, self._w = saved
        return float(e[self.i_err])

    def hvp(self, v: np.ndarray) -> np.ndarray:
        r"""``(d^2E/dw^2) v = k ⊙ K(e ⊙ v) + e ⊙ K(k ⊙ v)`` at the last :meth:`terms` point."""
        e, k = self._e, self._k
        ky = self.apply_k(np.stack([e * v, k * v]))
        return k * ky[0] + e * ky[1]

    def control(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At the last factorisation: inputs ``u[1..N-1]`` of eq. (9) and the deviations
        ``(velocity, position)`` at ``t = 1..N`` they cause."""
        cu, vel, pos = self._run(self._w * self.z)
        return cu[0], vel[0], pos[0]

    def position_gram_diag(self) -> np.ndarray:
        """``diag(P) = diag(C C^T)`` (m,): ``Σ_{j<t-1} g_j^2`` for a position row of step
        ``t`` and ``Σ_j e^{-2jδ}`` for the velocity row (bounds ``K_ii <= P_ii / r``)."""
        lag = np.arange(self.n - 1)
        dec = self.a ** lag
        drift = self.b * np.concatenate([[0.0], np.cumsum(dec)[:-1]])  # g_j = b Σ_{i<j} a^i
        cum = np.concatenate([[0.0], np.cumsum(drift**2)])  # cum[t-1] = Σ_{j<t-1} g_j^2
        out = cum[self.first:self.n]
        if self.has_v:
            out = np.append(out, float(np.sum(dec**2)))
        return out
