r"""The collision error ``E(w)`` and its derivatives (eqs. 11–16), in attention space.

With the weighted rows ``C`` of :mod:`.assembly`, ``P = C C^T``, ``W = diag(w)`` and the
zero-input errors ``z``, the lower layer's residuals (eq. 9, push-through identity) are

.. math:: \mathbf e = \mathbf z - C\mathbf u = r\,(rI + P W)^{-1}\mathbf z ,\qquad E = e_N .

Implicit differentiation of the normal equations ``(rI + C^T W C)\mathbf u = C^T W \mathbf z``
gives, with ``K = C (rI + C^T W C)^{-1} C^T = (rI + PW)^{-1} P`` (symmetric) and
``\mathbf k = K e_N``,

.. math:: \frac{\partial E}{\partial w_j} = -e_j k_j ,\qquad
          \frac{\partial^2 E}{\partial w_i \partial w_j} = K_{ij}(k_i e_j + e_i k_j),

the gradient of eq. (16) without ``Q_p^{-1}`` (reading note 8, docs/reading-notes.md):
``rI + PW`` is invertible for every ``w >= 0``, zeros included. Changing one weight ``w_j``
by ``δ`` is a rank-one update (Sherman–Morrison):

.. math:: \mathbf e' = \mathbf e - \frac{δ\,e_j}{1 + δ K_{jj}} K_{:j},\qquad
          K' = K - \frac{δ}{1 + δ K_{jj}} K_{:j} K_{j:},

so ``E`` as a function of one weight is ``e_N - δ e_j K_{Nj} / (1 + δ K_{jj})``, monotone
in ``δ``: with ``j = N``, ``E' = e_N / (1 + δ K_{NN})``, the one-dimensional closed form of
eq. (20) with the tracking margin.

Two kinds of data (:func:`kind`): :data:`._codes.DENSE` (``P`` is ``m x m``; one
factorisation of :func:`bimanual.model.lq.lq_solve` gives ``e`` and all of ``K``) and
:data:`._codes.RICCATI` (``p`` is the ``(2, N+1)`` data of :mod:`.assembly`; the backward
Riccati recursion of :mod:`bimanual.model.lq` gives products with ``K`` in ``O(N)``; the
factorisation stays in rows 0–2 of the scratch ``g`` (8, N+1)). In both, ``kv`` holds ``k``.

The Newton steps on these derivatives factor a reduced Hessian formed from them (dense data):
:func:`cholesky` shifts it to positive definite, :func:`cholesky_solve` solves with the factor.
"""

from __future__ import annotations

import math

import numpy as np

from .._codes import DENSE, RICCATI
from .._jit import jit as _jit
from ..model import lq as _lq

__all__ = ["kind", "factor", "error_only", "hess_entry", "hessian", "hess_apply", "column",
           "error_after", "step_to", "update", "error_terms", "cholesky", "cholesky_solve"]


@_jit
def kind(p, m):
    """:data:`DENSE` when ``p`` is the ``m x m`` Gram matrix, else :data:`RICCATI`."""
    return DENSE if p.shape[0] == m and p.shape[1] == m else RICCATI


@_jit
def _ric_factor(p, r, w, g):
    _lq.riccati_factor(p[0, 0], p[0, 1], r, int(p[0, 2]), int(p[0, 3]), p[0, 4] > 0.0, w,
                       g[0], g[1], g[2])


@_jit
def _ric_apply2(p, g, y, x):
    """``y <- K y`` and ``x <- K x`` at the last factorisation."""
    _lq.riccati_apply2(p[0, 0], p[0, 1], int(p[0, 2]), int(p[0, 3]), p[0, 4] > 0.0, g[0],
                       g[1], g[2], y, x, g[3], g[4])


@_jit
def factor(p, z, w, r, ie, g, x, e, kv, K):
    """At ``w``: the residuals ``e`` (eq. 9), ``k = K e_N`` into ``kv`` and, for dense data,
    ``K`` (m, m). ``g`` and ``x`` ((m, m+1) dense, unused for Riccati) are scratch. Returns
    ok (finite, non-singular)."""
    m = z.shape[0]
    if kind(p, m) == DENSE:
        for i in range(m):
            x[i, 0] = r * z[i]
            for j in range(m):
                x[i, j + 1] = p[i, j]
        ok = _lq.lq_solve(p, w, r, g, x, m + 1)
        for i in range(m):
            e[i] = x[i, 0]
            for j in range(i + 1):
                v = 0.5 * (x[i, j + 1] + x[j, i + 1])
                K[i, j] = v
                K[j, i] = v
        for i in range(m):
            kv[i] = K[i, ie]
    else:
        _ric_factor(p, r, w, g)
        y = g[5]
        for i in range(m):
            y[i] = w[i] * z[i]
            kv[i] = 0.0
        kv[ie] = 1.0
        _ric_apply2(p, g, y, kv)  # C u = K (w z) and k = K e_N
        for i in range(m):
            e[i] = z[i] - y[i]
        ok = True
    for i in range(m):
        if not (np.isfinite(e[i]) and np.isfinite(kv[i])):
            ok = False
    return ok


@_jit
def error_only(p, z, w, r, ie, g, x):
    """``E(w)`` (eq. 11) alone; NaN when ``rI + PW`` is singular."""
    m = z.shape[0]
    if kind(p, m) == DENSE:
        for i in range(m):
            x[i, 0] = r * z[i]
        if not _lq.lq_solve(p, w, r, g, x, 1):
            return np.nan
        return x[ie, 0]
    _ric_factor(p, r, w, g)
    y, t = g[5], g[6]
    for i in range(m):
        y[i] = w[i] * z[i]
        t[i] = 0.0
    _ric_apply2(p, g, y, t)
    return z[ie] - y[ie]


@_jit
def hess_entry(K, e, kv, i, j):
    """``∂²E/∂w_i∂w_j = K_ij (k_i e_j + e_i k_j)`` (module docstring; dense data)."""
    return K[i, j] * (kv[i] * e[j] + e[i] * kv[j])


@_jit
def hessian(K, e, kv, out):
    """``out = ∂²E/∂w²`` (dense data), entry by entry from :func:`hess_entry`."""
    m = e.shape[0]
    for i in range(m):
        for j in range(m):
            out[i, j] = hess_entry(K, e, kv, i, j)


@_jit
def hess_apply(p, g, e, kv, K, v, out):
    """``out = (∂²E/∂w²) v = k ⊙ K(e ⊙ v) + e ⊙ K(k ⊙ v)`` at the last :func:`factor`
    (for Riccati data its factorisation in ``g``; rows 6, 7 are overwritten)."""
    m = e.shape[0]
    if kind(p, m) == DENSE:
        for i in range(m):
            s1 = 0.0
            s2 = 0.0
            for j in range(m):
                s1 += K[i, j] * e[j] * v[j]
                s2 += K[i, j] * kv[j] * v[j]
            out[i] = kv[i] * s1 + e[i] * s2
        return
    t1, t2 = g[6], g[7]
    for i in range(m):
        t1[i] = e[i] * v[i]
        t2[i] = kv[i] * v[i]
    _ric_apply2(p, g, t1, t2)
    for i in range(m):
        out[i] = kv[i] * t1[i] + e[i] * t2[i]


@_jit
def column(p, g, kv, K, ie, j, out):
    """``out = K_{:j}`` at the last :func:`factor` (``k`` itself for ``j = N``; one Riccati
    product otherwise; rows 6, 7 of ``g`` are overwritten)."""
    m = kv.shape[0]
    if j == ie:
        for i in range(m):
            out[i] = kv[i]
        return
    if kind(p, m) == DENSE:
        for i in range(m):
            out[i] = K[i, j]
        return
    t1, t2 = g[6], g[7]
    for i in range(m):
        t1[i] = 0.0
        t2[i] = 0.0
    t1[j] = 1.0
    _ric_apply2(p, g, t1, t2)
    for i in range(m):
        out[i] = t1[i]


@_jit
def error_after(e, col, ie, j, delta):
    """``E`` after ``w_j += δ`` (module docstring): ``e_N - δ e_j K_{Nj}/(1 + δ K_{jj})``;
    ``col`` holds ``K_{:j}``."""
    return e[ie] - delta * e[j] * col[ie] / (1.0 + delta * col[j])


@_jit
def step_to(e, col, ie, j, target):
    """The change ``δ`` of ``w_j`` that puts ``E`` at ``target`` (the inverse of
    :func:`error_after`: ``δ = (e_N - t)/(e_j K_{Nj} - (e_N - t) K_{jj})``); NaN where no
    ``δ`` with ``1 + δ K_{jj} > 0`` does."""
    num = e[ie] - target
    den = e[j] * col[ie] - num * col[j]
    delta = num / den if den != 0.0 else np.nan
    return delta if (np.isfinite(delta) and 1.0 + delta * col[j] > 0.0) else np.nan


@_jit
def update(e, kv, K, dense, ie, j, delta, col):
    """The rank-one update (module docstring) of ``e``, ``k`` and (dense) ``K`` after
    ``w_j += delta``; ``col`` holds ``K_{:j}`` before the change."""
    m = e.shape[0]
    q = 1.0 + delta * col[j]
    ej = e[j]
    kj = col[ie]  # K_{N j}
    for i in range(m):
        e[i] -= delta * ej * col[i] / q
        kv[i] -= delta * col[i] * kj / q
    if dense:
        for i in range(m):
            for c in range(m):
                K[i, c] -= delta * col[i] * col[c] / q


_hessian = hessian


@_jit
def cholesky(a, n, low):
    """Cholesky of ``a[:n, :n] + τI`` into ``low`` with the smallest ``τ`` of ``0, 1e-8 d,
    4e-8 d, ...`` (``d`` the largest diagonal entry) that succeeds; returns ``τ`` (-1 on
    failure): the reduced Hessian of one margin (:func:`.method._direction`) and of several
    (the matrix :func:`.margins.reduce` builds, factored by :func:`.method._newton`)."""
    d = 1e-300
    for i in range(n):
        d = max(d, abs(a[i, i]))
    tau = 0.0
    for _attempt in range(40):
        ok = True
        for j in range(n):
            s = a[j, j] + tau
            for c in range(j):
                s -= low[j, c] * low[j, c]
            if not s > 1e-14 * d:
                ok = False
                break
            ljj = math.sqrt(s)
            low[j, j] = ljj
            for i in range(j + 1, n):
                t = a[i, j]
                for c in range(j):
                    t -= low[i, c] * low[j, c]
                low[i, j] = t / ljj
        if ok:
            return tau
        tau = 1e-8 * d if tau == 0.0 else 4.0 * tau
    return -1.0


@_jit
def cholesky_solve(low, n, d):
    """``d <- (L L^T)^{-1} d`` for the factor ``low`` of :func:`cholesky` (forward and back
    substitution, in place)."""
    for i in range(n):
        t = d[i]
        for c in range(i):
            t -= low[i, c] * d[c]
        d[i] = t / low[i, i]
    for i in range(n - 1, -1, -1):
        t = d[i]
        for c in range(i + 1, n):
            t -= low[c, i] * d[c]
        d[i] = t / low[i, i]


def error_terms(p: np.ndarray, z: np.ndarray, w: np.ndarray, r: float, i_err: int,
                hessian: bool = True):
    r"""``E``, ``∂E/∂w``, ``∂²E/∂w²`` (or None) and the residuals ``e`` at ``w`` for dense
    attention-space data (:class:`.assembly.AttentionSpace`'s ``p``, ``z``): the compiled
    :func:`factor` called from Python."""
    m = z.shape[0]
    p = np.ascontiguousarray(p, dtype=float)
    w = np.ascontiguousarray(w, dtype=float)
    e, kv, kmat = np.empty(m), np.empty(m), np.empty((m, m))
    factor(p, np.ascontiguousarray(z, dtype=float), w, float(r), int(i_err),
           np.empty((m, m)), np.empty((m, m + 1)), e, kv, kmat)
    grad = -e * kv
    hess = None
    if hessian:
        hess = np.empty((m, m))
        _hessian(kmat, e, kv, hess)
    return float(e[i_err]), grad, hess, e
