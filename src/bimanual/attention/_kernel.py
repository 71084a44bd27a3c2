r"""Batched evaluation of the collision error ``E(q)`` and its derivatives (eqs. 11–16).

Everything here works in *attention space*: the rows ``C`` of the lifted input response that
carry a free attention weight (the position rows ``b_p[t]^T`` of the free steps and, for the
full problem, the terminal velocity row ``b_v[N]^T``). With ``P = C C^T``, ``W = diag(w)``
and ``z`` the zero-input tracking errors of those rows, the LQ residual of eq. (9) is

.. math:: \mathbf e = \mathbf z - C\mathbf u = r\,(rI + P W)^{-1}\mathbf z ,

obtained from eq. (9) by the push-through identity; ``E = e_N`` (eq. 11) is the entry of the
position row at ``t = N``. Implicit differentiation of the normal equations
``(rI + C^T W C)\mathbf u = C^T W \mathbf z`` gives, with ``K = C (rI + C^T W C)^{-1} C^T
= P (rI + W P)^{-1}`` and ``k = K e_N``,

.. math:: \frac{\partial E}{\partial w_j} = -e_j k_j ,\qquad
          \frac{\partial^2 E}{\partial w_i \partial w_j} = K_{ij}(k_i e_j + e_i k_j).

This is the gradient of eq. (16) rewritten so that ``Q_p^{-1}`` never appears
(reading note 8, docs/reading-notes.md): ``rI + WP`` is invertible for every ``w >= 0``, including zeros.
All arrays carry a leading batch axis ``b``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["error_terms", "error_only"]


def _system(p: np.ndarray, w: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``(rI + P W)`` for a batch: ``P`` (b, m, m), ``w`` (b, m), ``r`` (b,)."""
    m = p.shape[-1]
    return r[:, None, None] * np.eye(m) + p * w[:, None, :]


def error_only(p: np.ndarray, z: np.ndarray, w: np.ndarray, r: np.ndarray, i_err: int) -> np.ndarray:
    """``E(w)`` (eq. 11) for a batch; shape ``(b,)``."""
    e = r[:, None] * np.linalg.solve(_system(p, w, r), z[..., None])[..., 0]
    return e[:, i_err]


def error_terms(
    p: np.ndarray, z: np.ndarray, w: np.ndarray, r: np.ndarray, i_err: int, hessian: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """``E``, ``dE/dw`` and (optionally) ``d2E/dw2`` for a batch, plus the residuals ``e``.

    Returns
    -------
    E : (b,)
    grad : (b, m)
    hess : (b, m, m) or None
    e : (b, m)
        LQ residuals ``z - C u`` at the weighted rows.
    """
    b, m = z.shape
    rhs = np.concatenate([z[..., None], p], axis=-1)  # solve for e and K together
    sol = np.linalg.solve(_system(p, w, r), rhs)
    e = r[:, None] * sol[..., 0]  # e = r (rI + PW)^{-1} z
    kmat = sol[..., 1:]  # (rI + PW)^{-1} P = K (K is symmetric)
    kmat = 0.5 * (kmat + np.swapaxes(kmat, -1, -2))
    k = kmat[:, :, i_err]
    grad = -e * k  # dE/dw_j = -e_j k_j
    hess = None
    if hessian:
        outer = k[:, :, None] * e[:, None, :]
        hess = kmat * (outer + np.swapaxes(outer, -1, -2))
    return e[:, i_err], grad, hess, e
