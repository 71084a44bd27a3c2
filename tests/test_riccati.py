"""The O(N) Riccati kernel (:mod:`bimanual.attention._riccati`) and the large-horizon solver
(:mod:`bimanual.attention.large`), checked against the dense attention-space kernel and the
dense barrier method (independent implementations of the same equations)."""

from __future__ import annotations

import inspect

import numpy as np
import pytest
from helpers import assert_solved

from bimanual.attention import problems
from bimanual.attention._codes import OPTIMAL
from bimanual.attention._kernel import error_terms
from bimanual.attention._riccati import LQKernel
from bimanual.attention.large import Objective, solve_large
from bimanual.attention.problems import (
    Coordination,
    TrackingTask,
    coordination_terms,
    solve_many,
    solve_tracking,
)
from bimanual.attention.solver import solve_batch
from bimanual.results import Status


def _random_case(rng, horizon, truncated, velocity_row, zeros=True):
    k = int(rng.integers(1, horizon)) if truncated else None
    task = TrackingTask(horizon=horizon, damping=float(rng.uniform(0.0, 2.0)),
                        control_penalty=float(rng.uniform(0.2, 3.0)),
                        paddle_position=float(rng.normal(0.0, 0.5)),
                        paddle_velocity=float(rng.normal(0.0, 0.1)),
                        ball_position=float(rng.normal(0.0, 0.5)),
                        ball_velocity=float(rng.normal(0.0, 0.05)), attention_dims=k)
    coord = (Coordination(float(rng.uniform(0.2, 2.0)), 1.0, float(rng.normal(0.0, 0.3)))
             if velocity_row else None)
    terms = coordination_terms(task, coord) if coord is not None else None
    ker = problems._kernel(task, terms)
    m = ker.z.size
    w = rng.exponential(1.0, m)
    if zeros:
        w = w * (rng.random(m) > 0.3)  # exact zeros
    lq = LQKernel(task.damping, horizon, task.free_dims, velocity_row, ker.z,
                  task.control_penalty)
    return task, ker, w, lq


def _rel(a, b):
    return float(np.abs(np.asarray(a) - b).max() / max(np.abs(b).max(), 1e-300))


CASES = [(n, tr, v) for n in (5, 12, 33, 60) for tr in (False, True) for v in (False, True)]


@pytest.mark.parametrize(("horizon", "truncated", "velocity_row"), CASES)
def test_kernel_matches_dense(rng, horizon, truncated, velocity_row):
    """E, dE/dw, e, d2E v and diag(P) equal the dense attention-space kernel to 1e-10."""
    for _ in range(3):
        task, ker, w, lq = _random_case(rng, horizon, truncated, velocity_row)
        r = np.array([task.control_penalty])
        err, grad, hess, e = error_terms(ker.p[None], ker.z[None], w[None], r, ker.i_err)
        w_before = w.copy()
        err2, grad2, e2, k2 = lq.terms(w)
        assert np.array_equal(w, w_before)  # inputs are not mutated
        assert abs(err2 - err[0]) <= 1e-10 * abs(err[0])
        assert _rel(grad2, grad[0]) <= 1e-10
        assert _rel(e2, e[0]) <= 1e-10
        v = rng.normal(size=w.size)
        assert _rel(lq.hvp(v), hess[0] @ v) <= 1e-10
        assert _rel(lq.position_gram_diag(), np.diag(ker.p)) <= 1e-12
        # k = K e_N, and K y for a random y (K = P (rI + W P)^{-1})
        kmat = np.linalg.solve((r[0] * np.eye(w.size) + w[:, None] * ker.p).T, ker.p.T).T
        assert _rel(k2, kmat[:, ker.i_err]) <= 1e-10
        y = rng.normal(size=w.size)
        assert _rel(lq.apply_k(y), kmat @ y) <= 1e-10
        # eq. (9): the Riccati rollout gives the dense inputs
        u_dense = ker.rows.T @ np.linalg.solve(r[0] * np.eye(w.size) + w[:, None] * ker.p,
                                               w * ker.z)
        u, _, _ = lq.control()
        assert _rel(u, u_dense) <= 1e-10


def test_gradient_and_hvp_finite_differences(rng):
    """dE/dw against central differences of E; d2E v against differences of dE/dw."""
    for horizon, velocity_row in ((8, False), (25, True), (40, False)):
        _, _, w, lq = _random_case(rng, horizon, False, velocity_row, zeros=False)
        _, grad, _, _ = lq.terms(w)
        h = 1e-6
        fd = np.array([(lq.error(w + h * d) - lq.error(w - h * d)) / (2 * h)
                       for d in np.eye(w.size)])
        assert np.allclose(grad, fd, rtol=1e-5, atol=1e-7 * np.abs(grad).max())  # FD noise
        v = rng.normal(size=w.size)
        hv = lq.hvp(v)
        gp = lq.terms(w + h * v)[1]
        gm = lq.terms(w - h * v)[1]
        assert np.allclose(hv, (gp - gm) / (2 * h), rtol=1e-5, atol=1e-7 * np.abs(hv).max())


def test_kernel_argument_errors():
    with pytest.raises(ValueError, match="z must have shape"):
        LQKernel(1.0, 10, 9, False, np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="free_dims"):
        LQKernel(1.0, 10, 10, False, np.zeros(10), 1.0)
    lq = LQKernel(1.0, 10, 9, False, np.zeros(9), 1.0)
    with pytest.raises(RuntimeError, match="factor"):
        lq.apply_k(np.zeros(9))
    with pytest.raises(ValueError, match="w must have shape"):
        lq.factor(np.zeros(4))


def _dense_and_large(task, coord):
    terms = coordination_terms(task, coord) if coord is not None else None
    ker = problems._kernel(task, terms)
    r = float(task.control_penalty)
    upper = np.inf if task.max_attention is None else float(task.max_attention)
    obj = Objective(None if terms is None else
                    {key: np.array([v]) for key, v in terms.as_arrays().items()})
    cm = None if terms is None else np.array([[terms.gamma_left, terms.gamma_right,
                                                terms.alpha, terms.beta, terms.margin, 0.0]])
    dense = solve_batch(ker.p[None], ker.z[None], np.array([r]), np.array([task.margin]),
                        np.full((1, ker.z.size), upper), ker.i_err, cm)
    lq = LQKernel(task.damping, task.horizon, task.free_dims, terms is not None, ker.z, r)
    large = solve_large(lq, task.margin, upper, obj)
    return dense, large


def test_large_solver_matches_dense(rng):
    """The matrix-free path reaches the dense optimum (objective within 1e-6 relative)."""
    for trial in range(8):
        horizon = int(rng.integers(20, 81))
        task = TrackingTask(
            horizon=horizon, damping=float(rng.uniform(0.05, 2.0)),
            control_penalty=float(rng.uniform(0.3, 3.0)), margin=0.03,
            paddle_position=float(rng.normal(0.0, 0.5)),
            paddle_velocity=float(rng.normal(0.0, 0.05)),
            ball_position=float(rng.normal(0.0, 0.5)),
            ball_velocity=float(rng.normal(0.0, 0.02)),
            attention_dims=None if trial % 2 == 0 else int(rng.integers(1, horizon)),
            max_attention=50.0 if trial % 4 == 3 else None)
        coord = Coordination(1.0, 1.0, float(rng.normal(0.0, 0.3))) if trial % 3 == 0 else None
        dense, large = _dense_and_large(task, coord)
        info = f"trial {trial}: dense status {dense.status[0]}, large {large}"
        assert dense.status[0] == OPTIMAL and large.status == OPTIMAL, info
        assert large.kkt <= 1e-6, info
        fd, fl = float(dense.objective[0]), large.objective
        assert abs(fl - fd) <= 1e-6 * max(abs(fd), 1e-300), info


@pytest.mark.skipif("large_threshold" not in inspect.signature(solve_many).parameters,
                    reason="solve_many has no large-horizon routing")
def test_routing_keeps_the_result_contract(rng):
    """solve_many with the threshold lowered gives the dense AttentionResult."""
    tasks = [TrackingTask(horizon=40, damping=0.3, ball_position=0.3, ball_velocity=0.01,
                          paddle_velocity=0.01),
             TrackingTask(horizon=30, damping=1.0, ball_position=-0.4, ball_velocity=0.02,
                          attention_dims=12)]
    coords = [Coordination(0.5, 1.0, 0.1), None]
    dense = solve_many(tasks, coords, large_threshold=10**9)
    large = solve_many(tasks, coords, large_threshold=0)
    for d, g in zip(dense, large, strict=True):
        assert_solved(g, fun=d.objective, rtol=1e-6)
        assert g.message == d.message
        assert g.attention.shape == d.attention.shape
        assert g.attention_dims == d.attention_dims
        for field in ("control", "paddle_position", "paddle_velocity"):
            assert np.allclose(getattr(g, field), getattr(d, field), rtol=1e-6, atol=1e-9)
        assert np.isclose(g.error, d.error, atol=1e-9)
        assert np.isclose(g.velocity_attention, d.velocity_attention, rtol=1e-6, atol=1e-12)


def test_full_horizon_thousand_steps():
    """A full-horizon N = 1000 tracking task (the finer-time-step family) is solved."""
    n = 1000
    task = TrackingTask(horizon=n, damping=10.0 / n, ball_velocity=0.5 / n, ball_position=0.3,
                        margin=0.03)
    res = solve_tracking(task)
    assert_solved(res)
    assert res.kkt_residual <= 1e-6
    assert abs(res.error) <= task.margin * (1 + 1e-9)


def test_pcg_newton_step_and_indefinite_fallback(rng):
    """PCG gives the Newton step on a positive definite H; on an indefinite H the step is
    still a descent direction (curvature flipped along the Krylov directions)."""
    from bimanual.attention.large import _pcg

    m = 30
    q, _ = np.linalg.qr(rng.normal(size=(m, m)))
    g = rng.normal(size=m)
    ident = lambda x: x  # noqa: E731
    h_pd = q @ np.diag(np.geomspace(1e-2, 1e2, m)) @ q.T
    x, _, neg = _pcg(lambda v: h_pd @ v, -g, ident, 1e-12, 10 * m)
    assert not neg
    assert np.allclose(x, np.linalg.solve(h_pd, -g), rtol=1e-8, atol=1e-10)
    h_ind = q @ np.diag(np.linspace(-1.0, 5.0, m)) @ q.T
    x, _, neg = _pcg(lambda v: h_ind @ v, -g, ident, 1e-12, 10 * m)
    assert neg
    assert float(g @ x) < 0.0


# full-horizon tasks whose zero-input miss is far outside the margin (the constraint is active
# at the optimum); before the floor of the start profile (large.START_PROFILE_STEPS) the
# geometric start 0.5^|i - i_err| underflowed to ~1e-300 at N = 1000, mu / w^2 overflowed and
# the barrier never moved: not_converged, KKT residual 1.0, |E| = 0.0061 after 263 iterations
EXTREME = [
    TrackingTask(horizon=1000, damping=1.0, ball_position=0.3, ball_velocity=0.05),
    TrackingTask(horizon=1000, damping=1.0, paddle_velocity=1e5),
    TrackingTask(horizon=500, damping=1.0, ball_position=0.3, ball_velocity=0.05),
    TrackingTask(horizon=200, damping=1.0, ball_position=0.3, ball_velocity=0.05),
    TrackingTask(horizon=200, damping=1.0, paddle_velocity=1e5),
]


@pytest.mark.parametrize("task", EXTREME, ids=lambda t: f"N{t.horizon}")
def test_large_extreme_full_horizon_is_optimal(task):
    res = solve_tracking(task)
    assert res.status is Status.OPTIMAL, res
    assert res.kkt_residual <= 1e-6
    assert abs(res.error) <= task.margin * (1 + 1e-9)
    assert abs(res.error) >= task.margin * (1 - 1e-6)  # the constraint is active
