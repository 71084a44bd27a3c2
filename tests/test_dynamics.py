"""Tests of bimanual.model.dynamics (paper §II, eqs. 1–8) against independent computations.

References: ``scipy.linalg.expm`` for ``A`` (eq. 1 with ``A = e^{A'}``, paper §V), a hand
computation at ``delta = 1``, and step-by-step rollouts of eq. (1) for the lifted form
(eqs. 2–4).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import bimanual
from bimanual import (
    DimensionError,
    PaddleModel,
    ball_positions,
    collide,
    lifted_matrices,
    paddle_matrices,
)
from bimanual.model.dynamics import flight_transition


def _continuous(delta: float) -> np.ndarray:
    return np.array([[-delta, 0.0], [1.0, 0.0]])


# ------------------------------------------------------------------ paddle_matrices (eq. 1)


@pytest.mark.parametrize("delta", [0.0, 1e-12, 1e-8, 1e-4, 0.2, 1.0, 2.5, 4.0, 10.0])
def test_a_matches_scipy_expm(delta):
    # scipy's Pade expm is itself only accurate to ~1e-12 relative here (at delta = 4 its
    # (0, 0) entry is off from exp(-4) by 5e-13 relative), hence rtol = 1e-11.
    a, b = paddle_matrices(delta)
    np.testing.assert_allclose(a, scipy.linalg.expm(_continuous(delta)), rtol=1e-11, atol=1e-15)
    assert a[0, 0] == pytest.approx(np.exp(-delta), rel=1e-15)
    np.testing.assert_array_equal(b, [1.0, 0.0])


def test_a_hand_computed_delta_one():
    # expm([[-1, 0], [1, 0]]) = [[e^-1, 0], [(1 - e^-1)/1, 1]]
    a, _ = paddle_matrices(1.0)
    e1 = np.exp(-1.0)
    np.testing.assert_allclose(a, [[e1, 0.0], [1.0 - e1, 1.0]], rtol=1e-15, atol=1e-16)


def test_a_zero_damping_is_double_integrator():
    a, _ = paddle_matrices(0.0)
    np.testing.assert_array_equal(a, [[1.0, 0.0], [1.0, 1.0]])


def test_a_tiny_damping_continuous():
    # (1 - e^{-d})/d = 1 - d/2 + O(d^2): no cancellation error at d = 1e-12
    a, _ = paddle_matrices(1e-12)
    assert abs(a[1, 0] - (1.0 - 0.5e-12)) < 1e-16
    assert abs(a[0, 0] - (1.0 - 1e-12)) < 1e-16


@pytest.mark.parametrize("bad", [-1e-9, -1.0, np.nan, np.inf])
def test_paddle_matrices_rejects_bad_damping(bad):
    with pytest.raises(ValueError, match="damping"):
        paddle_matrices(bad)


# ------------------------------------------------------------------ lifted form (eqs. 2-4)


@pytest.mark.parametrize("horizon", [2, 3, 5, 10, 30])
def test_lifted_equals_step_by_step_simulation(rng, horizon):
    for _ in range(5):
        delta = rng.uniform(0.0, 4.0)
        model = PaddleModel(delta, horizon)
        a_bar, b_bar = model.lifted()
        assert a_bar.shape == (2 * (horizon - 1), 2)
        assert b_bar.shape == (2 * (horizon - 1), horizon - 1)
        x1 = rng.normal(size=2)
        u = rng.normal(size=horizon - 1)
        xs = model.simulate(x1, u)
        np.testing.assert_array_equal(xs[0], x1)
        # independent rollout with the scipy matrix
        a = scipy.linalg.expm(_continuous(delta))
        x = x1.copy()
        ref = [x]
        for t in range(horizon - 1):
            x = a @ x + np.array([1.0, 0.0]) * u[t]
            ref.append(x)
        np.testing.assert_allclose(xs, np.array(ref), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a_bar @ x1 + b_bar @ u, xs[1:].reshape(-1),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(model.free_response(x1), (a_bar @ x1).reshape(-1, 2))


@pytest.mark.parametrize("horizon", [2, 3, 6, 12])
def test_last_input_cannot_move_terminal_position(rng, horizon):
    a, b = paddle_matrices(rng.uniform(0.0, 4.0))
    assert b[1] == 0.0  # e_p^T B = 0
    model = PaddleModel(float(rng.uniform(0.0, 4.0)), horizon)
    x1 = rng.normal(size=2)
    u = rng.normal(size=horizon - 1)
    u2 = u.copy()
    u2[-1] += 123.0
    x_a, x_b = model.simulate(x1, u), model.simulate(x1, u2)
    assert x_a[-1, 1] == x_b[-1, 1]  # x_p[N] unchanged, exactly
    assert x_a[-1, 0] != x_b[-1, 0]  # but x_v[N] moves
    bp = model.position_rows()
    assert np.all(bp[:, -1] == 0.0)
    assert np.all(bp[0] == 0.0)


@pytest.mark.parametrize("horizon", [2, 4, 9])
def test_b_bar_block_toeplitz(horizon):
    delta = 0.7
    a, b = paddle_matrices(delta)
    _, b_bar = lifted_matrices(a, b, horizon)
    n = horizon - 1
    blocks = b_bar.reshape(n, 2, n)  # block (row t, column s)
    for i in range(n):
        for j in range(n):
            blk = blocks[i, :, j]
            if j > i:
                np.testing.assert_array_equal(blk, 0.0)
            else:
                np.testing.assert_allclose(blk, np.linalg.matrix_power(a, i - j) @ b,
                                           rtol=1e-14, atol=1e-15)
                # Toeplitz: depends only on i - j
                np.testing.assert_array_equal(blk, blocks[i - j, :, 0])
    # terminal velocity row: entry s-1 is e^{-delta (N-1-s)}
    model = PaddleModel(delta, horizon)
    s = np.arange(1, horizon)
    np.testing.assert_allclose(model.terminal_velocity_row(), np.exp(-delta * (horizon - 1 - s)),
                               rtol=1e-14)


def test_lifted_a_bar_powers():
    a, b = paddle_matrices(1.3)
    a_bar, _ = lifted_matrices(a, b, 5)
    for k in range(4):
        np.testing.assert_allclose(a_bar[2 * k : 2 * k + 2], np.linalg.matrix_power(a, k + 1),
                                   rtol=1e-14)


# ------------------------------------------------------------------ ball (eqs. 5-8)


def test_ball_positions_hand_case():
    np.testing.assert_allclose(ball_positions(0.5, -0.1, 4), [0.5, 0.4, 0.3, 0.2], rtol=1e-15)
    np.testing.assert_array_equal(ball_positions(1.0, 0.0, 2), [1.0, 1.0])


def test_collide_hand_case():
    # ball [v_vert, v_horiz, p_vert, p_horiz] = [0.1, 0.13, 0.4, 1.3], paddle velocity -0.05
    out = collide(np.array([0.1, 0.13, 0.4, 1.3]), -0.05)
    # eq. (7): vertical gains paddle velocity, horizontal flips
    # eq. (8): position advances by the *new* velocity
    np.testing.assert_allclose(out, [0.05, -0.13, 0.45, 1.17], rtol=1e-14, atol=1e-15)


def test_collide_matches_paper_matrix_form(rng):
    # eq. (6): xi[N+1] = M xi[N] + [1, 0, 1, 0]^T x_v[N]
    m = np.array([[1, 0, 0, 0], [0, -1, 0, 0], [1, 0, 1, 0], [0, -1, 0, 1]], dtype=float)
    for _ in range(10):
        ball, v = rng.normal(size=4), float(rng.normal())
        np.testing.assert_allclose(collide(ball, v), m @ ball + np.array([1, 0, 1, 0]) * v,
                                   rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("horizon", [2, 3, 10])
def test_collisions_exactly_n_steps_apart(horizon):
    # horizontal speed 1 per step, paddles at p_horiz = 0 and p_horiz = N: after a hit at
    # p_horiz = 0 (t = 0) the ball must reach p_horiz = N at exactly t = N.
    vh = 1.0
    ball = np.array([0.02, -vh, 0.3, 0.0])  # at a collision with the paddle at x = 0
    after = collide(ball, 0.01)  # t = 1
    assert after[1] == vh and after[3] == vh
    at_next = flight_transition(horizon) @ after  # t = N
    assert at_next[3] == pytest.approx(horizon * vh, abs=1e-14)
    # vertical: y1 + (N-1) vy, the last entry of ball_positions
    assert at_next[2] == pytest.approx(ball_positions(after[2], after[0], horizon)[-1])
    # stepping one step at a time gives the same
    x = after.copy()
    for _ in range(horizon - 1):
        x = np.concatenate([x[:2], x[2:] + x[:2]])
    np.testing.assert_allclose(x, at_next, rtol=1e-14, atol=1e-14)
    # bounce back: the next collision is again N steps later
    back = flight_transition(horizon) @ collide(at_next, 0.0)
    assert back[3] == pytest.approx(0.0, abs=1e-13)


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize("horizon", [0, 1, -3])
def test_horizon_below_two_raises(horizon):
    a, b = paddle_matrices(1.0)
    with pytest.raises(ValueError, match="horizon"):
        lifted_matrices(a, b, horizon)
    with pytest.raises(ValueError, match="horizon"):
        PaddleModel(1.0, horizon)
    with pytest.raises(ValueError, match="horizon"):
        ball_positions(0.0, 0.0, horizon)
    with pytest.raises(ValueError, match="horizon"):
        flight_transition(horizon)


@pytest.mark.parametrize("horizon", [2.0, "10", True])
def test_non_integer_horizon_raises(horizon):
    with pytest.raises(TypeError, match="horizon"):
        PaddleModel(1.0, horizon)


def test_negative_damping_raises():
    with pytest.raises(ValueError, match="damping"):
        PaddleModel(-0.1, 10)


def test_wrong_shapes_raise():
    a, b = paddle_matrices(1.0)
    with pytest.raises(DimensionError, match="a must have shape"):
        lifted_matrices(np.eye(3), b, 4)
    with pytest.raises(DimensionError, match="b must have shape"):
        lifted_matrices(a, np.ones(3), 4)
    model = PaddleModel(1.0, 5)
    with pytest.raises(DimensionError, match="u must have shape"):
        model.simulate(np.zeros(2), np.zeros(5))
    with pytest.raises(DimensionError, match="x1 must have shape"):
        model.free_response(np.zeros(3))
    with pytest.raises(DimensionError, match="ball must have shape"):
        collide(np.zeros(3), 0.0)
    assert issubclass(DimensionError, ValueError)
    assert issubclass(DimensionError, bimanual.BimanualError)


def test_inputs_not_mutated(rng):
    a, b = paddle_matrices(0.9)
    a0, b0 = a.copy(), b.copy()
    lifted_matrices(a, b, 6)
    np.testing.assert_array_equal(a, a0)
    np.testing.assert_array_equal(b, b0)
    model = PaddleModel(0.9, 6)
    x1, u = rng.normal(size=2), rng.normal(size=5)
    x10, u0 = x1.copy(), u.copy()
    model.simulate(x1, u)
    model.free_response(x1)
    model.coast(x1, 3)
    np.testing.assert_array_equal(x1, x10)
    np.testing.assert_array_equal(u, u0)
    ball = rng.normal(size=4)
    ball0 = ball.copy()
    collide(ball, 0.3)
    np.testing.assert_array_equal(ball, ball0)


def test_coast_is_zero_input_simulation(rng):
    model = PaddleModel(1.7, 8)
    x1 = rng.normal(size=2)
    np.testing.assert_allclose(model.coast(x1, 7), model.simulate(x1, np.zeros(7))[-1],
                               rtol=1e-14, atol=1e-15)
