r"""Tests of the attention-space kernel (:mod:`bimanual.attention.kernel`, eqs. 11–16) and of
``collision_error`` / ``collision_error_gradient``.

Independent references:

* ``E`` directly from the closed-form LQ (eq. 9, :func:`bimanual.lq_tracking`): ball position
  at ``t = N`` minus ``x_p[N]`` with the attention placed in the full ``q``;
* complex-step derivatives of eq. (9) written out here in the *lifted* form
  ``u = (rI + B^T Q B)^{-1} B^T Q z`` with complex ``q`` (no push-through identity), and of
  the attention-space formula ``e = r (rI + P W)^{-1} z`` with complex ``w``;
* central finite differences of ``E`` and of the gradient;
* the paper's Woodbury-form gradient (eq. 16), where every ``q_p > 0``.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_task

from bimanual import collision_error, collision_error_gradient, lq_tracking, tracking_weights
from bimanual.attention import kernel
from bimanual.model.dynamics import PaddleModel


def error_terms(p, z, w, r, i_err, hessian=True):
    """:func:`bimanual.attention.kernel.error_terms` over a batch of tasks (stacked)."""
    out = [kernel.error_terms(p[i], z[i], w[i], r[i], i_err, hessian) for i in range(len(r))]
    return (np.array([o[0] for o in out]), np.array([o[1] for o in out]),
            np.array([o[2] for o in out]) if hessian else None, np.array([o[3] for o in out]))


def error_only(p, z, w, r, i_err):
    """:func:`bimanual.attention.kernel.error_only` over a batch of tasks."""
    m = z.shape[1]
    return np.array([kernel.error_only(np.ascontiguousarray(p[i]), np.ascontiguousarray(z[i]),
                                       np.ascontiguousarray(w[i], dtype=float), float(r[i]),
                                       i_err, np.empty((m, m)), np.empty((m, m + 1)))
                     for i in range(len(r))])

N_TASKS = 60
CS_STEP = 1e-30


def _space(task, velocity_target=None):
    """Attention space of ``task``, built from the lifted matrices: rows ``C``, ``P``, ``z``,
    the index of ``E`` and the paper steps of the free position rows."""
    n, k = task.horizon, task.free_dims
    a_bar, b_bar = PaddleModel(task.damping, n).lifted()
    free = a_bar @ task.paddle_state
    steps = np.arange(n - k + 1, n + 1)
    ball = task.ball_position + np.arange(n) * task.ball_velocity  # t = 1..N
    rows = b_bar[1::2][steps - 2]
    z = ball[steps - 1] - free[1::2][steps - 2]
    if velocity_target is not None:
        rows = np.vstack([rows, b_bar[-2]])
        z = np.append(z, velocity_target - free[-2])
    return rows, rows @ rows.T, z, k - 1, steps


def _full_problem(task, w, velocity_target=None):
    """``(a_bar, b_bar, x1, x_d, q)`` of eq. (9) for attention ``w`` in attention space."""
    n, k = task.horizon, task.free_dims
    a_bar, b_bar = PaddleModel(task.damping, n).lifted()
    w = np.asarray(w)
    qp = np.zeros(n - 1, dtype=w.dtype)
    qp[n - 1 - k :] = w[:k]
    q = np.zeros(2 * (n - 1), dtype=w.dtype)
    q[1::2] = qp
    xd = np.zeros(2 * (n - 1))
    xd[1::2] = task.ball_position + np.arange(1, n) * task.ball_velocity  # t = 2..N
    if velocity_target is not None:
        q[-2] = w[-1]
        xd[-2] = velocity_target
    return a_bar, b_bar, task.paddle_state, xd, q


def _error_lifted(task, w, velocity_target=None):
    """``E`` from eq. (9) in lifted form; works for complex ``w`` (complex step)."""
    a_bar, b_bar, x1, xd, q = _full_problem(task, w, velocity_target)
    r = task.control_penalty
    z = xd - a_bar @ x1
    h = r * np.eye(b_bar.shape[1]) + b_bar.T @ (q[:, None] * b_bar)
    u = np.linalg.solve(h, b_bar.T @ (q * z))
    return z[-1] - b_bar[-1] @ u  # e_1^T xi_p[N] - x_p[N]


def _error_attention(p, z, w, r, i_err):
    """``E = [r (rI + P diag(w))^{-1} z]_{i_err}``; works for complex ``w``."""
    return (r * np.linalg.solve(r * np.eye(len(z)) + p * w[None, :], z))[i_err]


def _grad_attention(p, z, w, r, i_err):
    """``dE/dw = -e ⊙ k`` written out with NumPy's (complex-capable) solves, ``e = r (rI +
    PW)^{-1} z`` and ``k = [(rI + PW)^{-1} P]_{:, N}``: the reference of the Hessian's
    complex-step check (the compiled kernel is real)."""
    mat = r * np.eye(len(z)) + p * w[None, :]
    e = r * np.linalg.solve(mat, z)
    k = np.linalg.solve(mat, p[:, i_err])
    return -e * k


def _random_w(rng, m):
    w = 10.0 ** rng.uniform(-2, 3, size=m)
    w[rng.random(m) < 0.3] = 0.0
    return w


def _cases(seed, count=N_TASKS):
    """Seeded random tasks: full horizon and truncated rows, with/without the velocity row."""
    rng = np.random.default_rng(seed)
    for i in range(count):
        n = int(rng.integers(3, 16))
        k = None if i % 2 == 0 else int(rng.integers(1, n))
        task = random_task(rng, horizon=n, attention_dims=k)
        vt = float(rng.normal(0.0, 0.1)) if i % 4 >= 2 else None
        rows, p, z, i_err, _ = _space(task, vt)
        yield task, vt, p, z, i_err, _random_w(rng, len(z))


def _batch(p, z, w, r):
    return p[None], z[None], np.asarray(w)[None], np.array([float(r)])


def test_error_only_matches_lq_tracking():
    for task, vt, p, z, i_err, w in _cases(1):
        e_kernel = error_only(*_batch(p, z, w, task.control_penalty), i_err)[0]
        a_bar, b_bar, x1, xd, q = _full_problem(task, w, vt)
        _, x = lq_tracking(a_bar, b_bar, x1, xd, q, task.control_penalty)
        e_direct = task.ball_at_collision - x[-1]
        assert e_kernel == pytest.approx(e_direct, rel=1e-9, abs=1e-11)
        # and the residual vector: e = z - C u at the weighted rows
        _, _, _, e = error_terms(*_batch(p, z, w, task.control_penalty), i_err, hessian=False)
        assert e[0, i_err] == pytest.approx(e_kernel, rel=1e-12, abs=1e-14)


def test_batched_equals_one_at_a_time():
    rng = np.random.default_rng(3)
    task = random_task(rng, horizon=8)
    _, p, z, i_err, _ = _space(task)
    ws = np.stack([_random_w(rng, len(z)) for _ in range(6)])
    r = np.full(6, task.control_penalty)
    pb, zb = np.repeat(p[None], 6, 0), np.repeat(z[None], 6, 0)
    e_all, g_all, h_all, _ = error_terms(pb, zb, ws, r, i_err)
    for j in range(6):
        e1, g1, h1, _ = error_terms(*_batch(p, z, ws[j], task.control_penalty), i_err)
        np.testing.assert_allclose(e_all[j], e1[0], rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(g_all[j], g1[0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(h_all[j], h1[0], rtol=1e-12, atol=1e-15)


def test_gradient_matches_complex_step():
    worst = 0.0
    for task, vt, p, z, i_err, w in _cases(4):
        r = task.control_penalty
        _, g, _, _ = error_terms(*_batch(p, z, w, r), i_err, hessian=False)
        g = g[0]
        cs_lifted = np.empty_like(w)
        cs_att = np.empty_like(w)
        for j in range(len(w)):
            wc = w.astype(complex)
            wc[j] += 1j * CS_STEP
            cs_lifted[j] = _error_lifted(task, wc, vt).imag / CS_STEP
            cs_att[j] = _error_attention(p, z, wc, r, i_err).imag / CS_STEP
        scale = max(np.abs(cs_lifted).max(), 1e-300)
        worst = max(worst, np.abs(g - cs_lifted).max() / scale)
        np.testing.assert_allclose(g, cs_lifted, rtol=0, atol=1e-9 * scale + 1e-300)
        np.testing.assert_allclose(g, cs_att, rtol=0, atol=1e-10 * scale + 1e-300)
    assert worst < 1e-9


def test_gradient_matches_central_differences():
    for task, _vt, p, z, i_err, w in _cases(5):
        r = task.control_penalty
        _, g, _, _ = error_terms(*_batch(p, z, w, r), i_err, hessian=False)
        g = g[0]
        fd = np.empty_like(w)
        for j in range(len(w)):
            h = 1e-6 * (1.0 + w[j])
            wp, wm = w.copy(), w.copy()
            wp[j] += h
            wm[j] -= h
            ep = error_only(*_batch(p, z, wp, r), i_err)[0]
            em = error_only(*_batch(p, z, wm, r), i_err)[0]
            fd[j] = (ep - em) / (2 * h)
        scale = np.abs(g).max()
        np.testing.assert_allclose(g, fd, rtol=0, atol=1e-6 * scale + 1e-11)


def test_hessian_matches_differences_of_gradient():
    for task, _vt, p, z, i_err, w in _cases(6, 50):
        r = task.control_penalty
        _, _, hess, _ = error_terms(*_batch(p, z, w, r), i_err)
        hess = hess[0]
        np.testing.assert_allclose(hess, hess.T, rtol=0, atol=1e-14 * np.abs(hess).max())
        fd = np.empty_like(hess)
        cs = np.empty_like(hess)
        for j in range(len(w)):
            h = 1e-6 * (1.0 + w[j])
            wp, wm = w.copy(), w.copy()
            wp[j] += h
            wm[j] -= h
            gp = error_terms(*_batch(p, z, wp, r), i_err, hessian=False)[1][0]
            gm = error_terms(*_batch(p, z, wm, r), i_err, hessian=False)[1][0]
            fd[:, j] = (gp - gm) / (2 * h)
            wc = w.astype(complex)
            wc[j] += 1j * CS_STEP
            cs[:, j] = _grad_attention(p, z, wc, r, i_err).imag / CS_STEP
        scale = np.abs(hess).max()
        np.testing.assert_allclose(hess, fd, rtol=0, atol=1e-4 * scale + 1e-10)  # FD: ~1e-5
        np.testing.assert_allclose(hess, cs, rtol=0, atol=1e-9 * scale + 1e-300)


@pytest.mark.parametrize("pattern", ["all", "some", "last"])
def test_gradient_finite_at_exact_zeros(rng, pattern):
    """Where ``Q_p`` is singular (the paper's Woodbury form would divide by ``q_p = 0``)."""
    for _ in range(10):
        task = random_task(rng, horizon=int(rng.integers(3, 12)))
        _, p, z, i_err, _ = _space(task)
        w = 10.0 ** rng.uniform(-1, 2, size=len(z))
        if pattern == "all":
            w[:] = 0.0
        elif pattern == "some":
            w[rng.random(len(w)) < 0.5] = 0.0
        else:
            w[-1] = 0.0
        r = task.control_penalty
        e, g, hess, _ = error_terms(*_batch(p, z, w, r), i_err)
        assert np.all(np.isfinite(g)) and np.all(np.isfinite(hess)) and np.isfinite(e[0])
        cs = np.empty_like(w)
        for j in range(len(w)):
            wc = w.astype(complex)
            wc[j] += 1j * CS_STEP
            cs[j] = _error_lifted(task, wc).imag / CS_STEP
        np.testing.assert_allclose(g[0], cs, rtol=0, atol=1e-9 * np.abs(cs).max() + 1e-300)
        # one-sided difference into the feasible orthant agrees too
        for j in np.flatnonzero(w == 0.0):
            h = 1e-7
            wp = w.copy()
            wp[j] = h
            fd = (error_only(*_batch(p, z, wp, r), i_err)[0] - e[0]) / h
            assert fd == pytest.approx(g[0, j], rel=1e-4, abs=1e-6 * np.abs(g).max() + 1e-12)
    if pattern == "all":
        # at w = 0: E = z_N and dE/dw_j = -z_j (P_j,N / r)
        assert e[0] == pytest.approx(z[i_err])
        np.testing.assert_allclose(g[0], -z * p[:, i_err] / r, rtol=1e-12, atol=1e-15)


def _woodbury_gradient(p, z, q, r):
    """The paper's eq. (16) (full horizon, tracking rows only, every q_p > 0)."""
    k0 = p[:, -1]  # B_p b_p[N]
    k1 = z * q  # Z_p q_p
    c = np.diag(1.0 / q) + p / r  # C = Q_p^{-1} + r^{-1} P
    cinv_k0 = np.linalg.solve(c, k0)
    kmat_t_k0 = p @ cinv_k0  # K^T k0 = P C^{-1} k0
    return (-z * k0 / r + z * kmat_t_k0 / r**2
            + q**-2.0 * np.linalg.solve(c, p @ k1) * cinv_k0 / r**2)


def test_gradient_matches_paper_woodbury_form(rng):
    for _ in range(20):
        task = random_task(rng, horizon=int(rng.integers(3, 12)))
        _, p, z, i_err, _ = _space(task)
        q = 10.0 ** rng.uniform(-1, 2, size=len(z))
        _, g, _, _ = error_terms(*_batch(p, z, q, task.control_penalty), i_err, hessian=False)
        ref = _woodbury_gradient(p, z, q, task.control_penalty)
        np.testing.assert_allclose(g[0], ref, rtol=0, atol=1e-8 * np.abs(ref).max())


def test_collision_error_and_gradient(rng):
    for i in range(20):
        n = int(rng.integers(3, 14))
        # truncation must not matter: these take a full-length q_p
        task = random_task(rng, horizon=n, attention_dims=None if i % 2 else 1)
        q = _random_w(rng, n - 1)
        e = collision_error(task, q)
        a_bar, b_bar = PaddleModel(task.damping, n).lifted()
        xd = np.zeros(2 * (n - 1))
        xd[1::2] = task.ball_position + np.arange(1, n) * task.ball_velocity
        _, x = lq_tracking(a_bar, b_bar, task.paddle_state, xd, tracking_weights(n, q),
                           task.control_penalty)
        assert e == pytest.approx(task.ball_at_collision - x[-1], rel=1e-9, abs=1e-12)
        g = collision_error_gradient(task, q)
        assert g.shape == (n - 1,)
        fd = np.empty(n - 1)
        for j in range(n - 1):
            h = 1e-6 * (1.0 + q[j])
            qp, qm = q.copy(), q.copy()
            qp[j] += h
            qm[j] -= h
            fd[j] = (collision_error(task, qp) - collision_error(task, qm)) / (2 * h)
        np.testing.assert_allclose(g, fd, rtol=0, atol=1e-6 * np.abs(g).max() + 1e-11)
        # e_p^T B = 0: the position row of t = 2 in B_bar is zero, so q_p[2] cannot act
        assert g[0] == 0.0


def test_kernel_inputs_not_mutated(rng):
    task = random_task(rng, horizon=7)
    _, p, z, i_err, _ = _space(task, 0.05)
    w = _random_w(rng, len(z))
    args = _batch(p, z, w, task.control_penalty)
    copies = [a.copy() for a in args]
    error_terms(*args, i_err)
    error_only(*args, i_err)
    for a, c in zip(args, copies, strict=True):
        np.testing.assert_array_equal(a, c)
    q = _random_w(rng, 6)
    q0 = q.copy()
    collision_error(task, q)
    collision_error_gradient(task, q)
    np.testing.assert_array_equal(q, q0)


@pytest.mark.parametrize("shift", [0.0, 3.0])
def test_shifted_cholesky_solves_the_shifted_system(rng, shift):
    """:func:`kernel.cholesky` of a symmetric matrix with smallest eigenvalue ``-shift``: the
    factor is NumPy's Cholesky of ``A + τI`` with the ``τ`` it returns (0 for a positive
    definite ``A``, the first grid value above ``shift`` otherwise), and
    :func:`kernel.cholesky_solve` solves ``(A + τI) x = b`` (NumPy's solve)."""
    n = 7
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    eig = np.concatenate([[-shift if shift else 0.5], rng.uniform(0.5, 4.0, n - 1)])
    a = (q * eig) @ q.T
    a = 0.5 * (a + a.T)
    low = np.zeros((n, n))
    tau = kernel.cholesky(a, n, low)
    d = np.abs(np.diag(a)).max()
    if shift == 0.0:
        assert tau == 0.0
    else:  # the first value of the grid 1e-8 d · 4^k above the shift
        assert tau > shift and (tau / 4.0 <= shift or tau == 1e-8 * d)
    lower = np.tril(low)
    np.testing.assert_allclose(lower, np.linalg.cholesky(a + tau * np.eye(n)), rtol=1e-10,
                               atol=1e-12 * d)
    b = rng.normal(size=n)
    x = b.copy()
    kernel.cholesky_solve(low, n, x)
    np.testing.assert_allclose(x, np.linalg.solve(a + tau * np.eye(n), b), rtol=1e-9,
                               atol=1e-12)
