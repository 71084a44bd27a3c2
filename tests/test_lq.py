"""Tests of bimanual.model.lq: the closed-form LQ tracking input of eq. (9).

Independent references:

* the verbose problem of eq. (8) written with explicit state variables and dynamics
  constraints, solved as a QP by cvxpy (CLARABEL, tolerances 1e-12). A generic QP solver is
  usually trusted to ~1e-6 relative; on these small, well-scaled problems CLARABEL actually
  delivers ~1e-12 relative on ``u`` (measured: max 2e-13 over 20 random cases), so we check
  to 1e-8 relative (of ``max(1, max|u|)``).
* a backward Riccati recursion for the time-varying LQ tracking problem with affine terms,
  value function ``V_t(x) = x^T S_t x - 2 s_t^T x + const``, written here; agreement 1e-8.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from bimanual import DimensionError, PaddleModel, lq_tracking, lq_tracking_input, tracking_weights

HORIZONS = [2, 3, 5, 10, 30]


def _random_weights(rng: np.random.Generator, horizon: int) -> np.ndarray:
    """Non-negative diagonal of Q with exact zeros and a wide range of magnitudes."""
    q = 10.0 ** rng.uniform(-2, 3, size=2 * (horizon - 1))
    q[rng.random(q.size) < 0.35] = 0.0
    return q


def _random_case(rng: np.random.Generator, horizon: int):
    delta = float(rng.uniform(0.0, 4.0))
    model = PaddleModel(delta, horizon)
    a_bar, b_bar = model.lifted()
    x1 = rng.normal(0.0, 0.5, size=2)
    xd = rng.normal(0.0, 0.5, size=2 * (horizon - 1))
    q = _random_weights(rng, horizon)
    r = float(rng.uniform(0.1, 3.0))
    return model, a_bar, b_bar, x1, xd, q, r


def _cost(a_bar, b_bar, x1, xd, q, r, u):
    """J_P of eq. (8) without its constant t = 1 term."""
    err = a_bar @ x1 + b_bar @ u - xd
    return float(err @ (q * err) + r * u @ u)


def _riccati(a, b, x1, xd, q, r, horizon):
    """Backward Riccati recursion with affine terms, then a forward rollout.

    Stage cost ``(x[t]-x_d[t])^T Q[t] (x[t]-x_d[t])`` for ``t = 2..N`` and ``r u[t]^2`` for
    ``t = 1..N-1``; ``V_t(x) = x^T S_t x - 2 s_t^T x + const``.
    """
    qs = q.reshape(horizon - 1, 2)  # row t-2 is diag(Q[t])
    xds = xd.reshape(horizon - 1, 2)
    s_mat = np.diag(qs[-1])  # V_N
    s_vec = qs[-1] * xds[-1]
    gains: list[tuple[np.ndarray, float]] = [None] * (horizon - 1)  # type: ignore[list-item]
    for t in range(horizon - 1, 0, -1):  # paper step t = N-1 .. 1; u[t] drives x[t] -> x[t+1]
        den = r + b @ s_mat @ b
        k_fb = (b @ s_mat @ a) / den  # u = -k_fb x + k_ff
        k_ff = (b @ s_vec) / den
        gains[t - 1] = (k_fb, k_ff)
        sb = s_mat @ b
        new_s = a.T @ s_mat @ a - np.outer(a.T @ sb, a.T @ sb) / den
        new_v = a.T @ s_vec - (a.T @ sb) * (b @ s_vec) / den
        if t >= 2:  # stage cost of x[t]
            new_s = new_s + np.diag(qs[t - 2])
            new_v = new_v + qs[t - 2] * xds[t - 2]
        s_mat, s_vec = new_s, new_v
    x = np.array(x1, dtype=float)
    u = np.empty(horizon - 1)
    for t in range(horizon - 1):
        k_fb, k_ff = gains[t]
        u[t] = -k_fb @ x + k_ff
        x = a @ x + b * u[t]
    return u


def _qp(a, b, x1, xd, q, r, horizon):
    """The verbose eq. (8) with explicit states, solved by CLARABEL."""
    x = cp.Variable((horizon, 2))
    u = cp.Variable(horizon - 1)
    cons = [x[0] == x1]
    cons += [x[t + 1] == a @ x[t] + b * u[t] for t in range(horizon - 1)]
    qs = q.reshape(horizon - 1, 2)
    xds = xd.reshape(horizon - 1, 2)
    cost = r * cp.sum_squares(u)
    for t in range(horizon - 1):
        for c in range(2):
            if qs[t, c] > 0:
                cost = cost + qs[t, c] * cp.square(x[t + 1, c] - xds[t, c])
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12,
               max_iter=200)
    assert prob.status == cp.OPTIMAL, prob.status
    return np.asarray(u.value)


@pytest.mark.parametrize("horizon", HORIZONS)
def test_closed_form_matches_riccati(rng, horizon):
    for _ in range(8):
        model, a_bar, b_bar, x1, xd, q, r = _random_case(rng, horizon)
        u = lq_tracking_input(a_bar, b_bar, x1, xd, q, r)
        u_ref = _riccati(model.a, model.b, x1, xd, q, r, horizon)
        scale = max(1.0, np.max(np.abs(u_ref)))
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-8 * scale)


@pytest.mark.parametrize("horizon", HORIZONS)
def test_closed_form_matches_riccati_attention_pattern(rng, horizon):
    """The attention problems' pattern: position weights plus a terminal velocity weight
    with its own velocity target (all other velocity weights zero)."""
    for _ in range(5):
        model, a_bar, b_bar, x1, xd, _, r = _random_case(rng, horizon)
        qp = 10.0 ** rng.uniform(-1, 3, size=horizon - 1)
        qp[rng.random(qp.size) < 0.3] = 0.0
        q = tracking_weights(horizon, qp, float(rng.uniform(0.0, 50.0)))
        assert np.all(q[0:-2:2] == 0.0) and q[-2] >= 0
        np.testing.assert_array_equal(q[1::2], qp)
        u = lq_tracking_input(a_bar, b_bar, x1, xd, q, r)
        u_ref = _riccati(model.a, model.b, x1, xd, q, r, horizon)
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-8 * max(1.0, np.abs(u_ref).max()))


@pytest.mark.parametrize("horizon", [2, 3, 5, 10])
def test_closed_form_matches_cvxpy_qp(rng, horizon):
    for _ in range(2):
        model, a_bar, b_bar, x1, xd, q, r = _random_case(rng, horizon)
        q = np.minimum(q, 100.0)  # keep the QP well scaled for the interior-point solver
        u = lq_tracking_input(a_bar, b_bar, x1, xd, q, r)
        u_qp = _qp(model.a, model.b, x1, xd, q, r, horizon)
        scale = max(1.0, np.max(np.abs(u)))
        # CLARABEL delivers ~1e-12 here (see the module docstring); checked to 1e-8
        np.testing.assert_allclose(u, u_qp, rtol=0, atol=1e-8 * scale)
        # and the closed form is never worse than the QP's point
        j, j_qp = (_cost(a_bar, b_bar, x1, xd, q, r, v) for v in (u, u_qp))
        assert j <= j_qp + 1e-9 * max(1.0, abs(j_qp))


@pytest.mark.parametrize("horizon", HORIZONS)
def test_is_the_minimiser(rng, horizon):
    for _ in range(5):
        _, a_bar, b_bar, x1, xd, q, r = _random_case(rng, horizon)
        u, x = lq_tracking(a_bar, b_bar, x1, xd, q, r)
        np.testing.assert_allclose(x, a_bar @ x1 + b_bar @ u, rtol=1e-14, atol=1e-14)
        # gradient of J_P: 2 B^T Q (x - x_d) + 2 r u = 0
        grad = 2.0 * b_bar.T @ (q * (x - xd)) + 2.0 * r * u
        scale = 2.0 * (np.abs(b_bar.T @ (q * (x - xd))).max() + r * np.abs(u).max() + 1.0)
        assert np.abs(grad).max() <= 1e-10 * scale
        # random perturbations increase the cost by exactly d^T H d (strictly positive)
        j0 = _cost(a_bar, b_bar, x1, xd, q, r, u)
        hess = r * np.eye(horizon - 1) + b_bar.T @ (q[:, None] * b_bar)
        for _ in range(5):
            d = rng.normal(size=horizon - 1) * 1e-2
            j1 = _cost(a_bar, b_bar, x1, xd, q, r, u + d)
            assert j1 > j0
            assert j1 - j0 == pytest.approx(d @ hess @ d, rel=1e-6, abs=1e-12 * max(1, j0))


def test_zero_weights_give_zero_input(rng):
    _, a_bar, b_bar, x1, xd, _, r = _random_case(rng, 7)
    u = lq_tracking_input(a_bar, b_bar, x1, xd, np.zeros(12), r)
    np.testing.assert_array_equal(u, 0.0)


def test_horizon_two_position_weight_cannot_act(rng):
    # N = 2: only u[1], and e_p^T B = 0, so a pure position weight gives u = 0.
    model = PaddleModel(1.0, 2)
    a_bar, b_bar = model.lifted()
    u = lq_tracking_input(a_bar, b_bar, np.array([0.1, 0.2]), np.array([0.0, 5.0]),
                          np.array([0.0, 1e6]), 1.0)
    np.testing.assert_allclose(u, 0.0, atol=1e-15)


def test_bad_input_raises():
    model = PaddleModel(1.0, 4)
    a_bar, b_bar = model.lifted()
    x1, xd, q = np.zeros(2), np.zeros(6), np.ones(6)
    with pytest.raises(ValueError, match="q must be >= 0"):
        lq_tracking_input(a_bar, b_bar, x1, xd, -q, 1.0)
    for r in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="control_penalty must be > 0"):
            lq_tracking_input(a_bar, b_bar, x1, xd, q, r)
    with pytest.raises(DimensionError, match="a_bar must have shape"):
        lq_tracking_input(a_bar[:-2], b_bar, x1, xd, q, 1.0)
    with pytest.raises(DimensionError, match="x1 must have shape"):
        lq_tracking_input(a_bar, b_bar, np.zeros(3), xd, q, 1.0)
    with pytest.raises(DimensionError, match="x_desired must have shape"):
        lq_tracking_input(a_bar, b_bar, x1, np.zeros(5), q, 1.0)
    with pytest.raises(DimensionError, match="q must have shape"):
        lq_tracking_input(a_bar, b_bar, x1, xd, np.ones(7), 1.0)
    with pytest.raises(ValueError, match="q must be finite"):
        lq_tracking_input(a_bar, b_bar, x1, xd, np.full(6, np.nan), 1.0)
    with pytest.raises(DimensionError, match="position_weights must have shape"):
        tracking_weights(4, np.ones(4))


def test_inputs_not_mutated(rng):
    _, a_bar, b_bar, x1, xd, q, r = _random_case(rng, 6)
    copies = [v.copy() for v in (a_bar, b_bar, x1, xd, q)]
    lq_tracking(a_bar, b_bar, x1, xd, q, r)
    for v, c in zip((a_bar, b_bar, x1, xd, q), copies, strict=True):
        np.testing.assert_array_equal(v, c)
    qp = np.ones(5)
    tracking_weights(6, qp, 2.0)
    np.testing.assert_array_equal(qp, 1.0)
