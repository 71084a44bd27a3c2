"""The one assembly of the attention-space data (:mod:`bimanual.attention.assembly`, eqs. 3–4,
9, 17–20) against the lifted matrices of :class:`bimanual.PaddleModel` (matrix exponential and
matrix powers: an independent construction) and the paper's formulas written out here."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_task

from bimanual import Coordination, PaddleModel, TrackingTask, coordination_terms
from bimanual.attention.assembly import assemble, attention_rows, attention_space
from bimanual.config import opposing_columns, task_columns

TOL = 1e-12


def lifted_space(task, coordination=None):
    """Rows ``C``, ``P``, ``z`` of ``task`` from ``PaddleModel.lifted()`` (eqs. 3, 4, 9)."""
    n, k = task.horizon, task.free_dims
    a_bar, b_bar = PaddleModel(task.damping, n).lifted()
    free = a_bar @ task.paddle_state  # A^{t-1} x[1], stacked [v, p] for t = 2..N
    steps = np.arange(n - k + 1, n + 1)
    ball = task.ball_position + np.arange(n) * task.ball_velocity  # t = 1..N
    rows = b_bar[1::2][steps - 2]
    z = ball[steps - 1] - free[1::2][steps - 2]
    if coordination is not None:
        y_n = ball[-1]
        v_d = (coordination.centering * coordination.position - y_n) / n - task.ball_velocity
        rows = np.vstack([rows, b_bar[-2]])  # b_v[N]^T
        z = np.append(z, v_d - free[-2])
    return rows, rows @ rows.T, z


@pytest.mark.parametrize("damping", [0.0, 1e-9, 0.3, 1.0, 4.0])
@pytest.mark.parametrize(("horizon", "dims", "coordinated"),
                         [(2, None, False), (3, 1, True), (10, None, False), (10, 4, True),
                          (30, None, True), (12, 3, False)])
def test_assembly_matches_the_lifted_matrices(rng, damping, horizon, dims, coordinated):
    task = random_task(rng, horizon=horizon, attention_dims=dims, damping=damping)
    coord = (Coordination(float(rng.uniform(0, 4)), 1.3, float(rng.normal(0, 0.5)), 0.05,
                          float(rng.uniform(0, 1))) if coordinated else None)
    space = attention_space(task, coord)
    rows, p, z = lifted_space(task, coord)
    scale = max(1.0, np.abs(p).max())
    np.testing.assert_allclose(space.rows, rows, rtol=TOL, atol=TOL * scale)
    np.testing.assert_allclose(space.p, p, rtol=1e-11, atol=1e-11 * scale)
    np.testing.assert_allclose(space.z, z, rtol=TOL, atol=TOL * max(1.0, np.abs(z).max()))
    assert space.i_err == task.free_dims - 1
    np.testing.assert_array_equal(space.steps, np.arange(horizon - task.free_dims + 1,
                                                         horizon + 1))
    np.testing.assert_allclose(attention_rows(horizon, task.free_dims, damping, coordinated),
                               rows, rtol=TOL, atol=TOL * scale)


def test_coordination_terms_match_the_paper(rng):
    for _ in range(20):
        task = random_task(rng, horizon=int(rng.integers(3, 15)))
        c = Coordination(float(rng.uniform(0, 4)), float(rng.uniform(0.5, 2)),
                         float(rng.normal(0, 0.5)), 0.03, float(rng.uniform(0, 1)))
        n = task.horizon
        a_r, b_r = PaddleModel(task.damping, n).lifted()
        _, b_l = PaddleModel(c.damping, n).lifted()
        y_n = task.ball_position + (n - 1) * task.ball_velocity
        v_o = (a_r @ task.paddle_state)[-2]  # eq. (19), the velocity component (note 1)
        v_d = (c.centering * c.position - y_n) / n - task.ball_velocity  # eq. (18)
        k_pl, k_vr = b_l[-1] @ b_l[-1], b_r[-2] @ b_r[-2]
        terms = coordination_terms(task, c)
        expect = {"velocity_target": v_d, "zero_input_velocity": v_o,
                  "gamma_left": c.control_penalty / k_pl,
                  "gamma_right": task.control_penalty / k_vr,
                  "kappa1": y_n - c.position, "kappa2": task.ball_velocity + v_o,
                  "alpha": y_n - c.position + n * (task.ball_velocity + v_o),
                  "beta": c.centering * c.position - y_n - n * task.ball_velocity - n * v_o,
                  "margin": c.margin}
        for name, value in expect.items():
            assert getattr(terms, name) == pytest.approx(value, rel=1e-12, abs=1e-12), name
        # with c = 1 the miss distance is (1 - μ)(κ1 + N κ2) of eq. (20)
        if c.centering == 1.0:
            assert terms.alpha + terms.beta == pytest.approx(0.0, abs=1e-12)


def test_riccati_data_carry_the_gram_diagonal(rng):
    task = random_task(rng, horizon=40)
    c = Coordination(1.5, 1.0, 0.2)
    space = attention_space(task, c)
    n, k = task.horizon, task.free_dims
    m = k + 1
    rows, p, z = np.empty((1, 1)), np.empty((2, n + 1)), np.empty(m)
    lo, hi, coord = np.empty(m), np.empty(m), np.empty(6)
    assemble(n, k, True, task_columns(task)[0], opposing_columns(c)[0], rows, p, z, lo, hi,
             coord)
    np.testing.assert_allclose(p[1, :m], np.diag(space.p), rtol=1e-12)
    np.testing.assert_allclose(z, space.z, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(coord, space.coord, rtol=1e-13)
    a = PaddleModel(task.damping, 2).a
    assert (p[0, 0], p[0, 1]) == pytest.approx((a[0, 0], a[1, 0]), rel=1e-13)
    assert (p[0, 2], p[0, 3], p[0, 4]) == (n, k, 1.0)


def test_bounds_and_inputs_unchanged():
    task = TrackingTask(max_attention=7.5, ball_position=0.2)
    tc = task_columns(task)[0]
    before = tc.copy()
    n, k = task.horizon, task.free_dims
    rows, p, z = np.empty((k, n - 1)), np.empty((k, k)), np.empty(k)
    lo, hi, coord = np.empty(k), np.empty(k), np.empty(6)
    assemble(n, k, False, tc, np.zeros(6), rows, p, z, lo, hi, coord)
    np.testing.assert_array_equal(tc, before)
    assert lo.tolist() == [0.0] * k and hi.tolist() == [7.5] * k
    assert not coord.any()


def lifted_plan(task, balls, coordination=None):
    """Rows ``C``, ``z`` and each ball's coordination scalars of a plan of several balls
    (docs/juggling.md) from ``PaddleModel.lifted()``: ball ``j`` hit at plan step ``t_j``
    on a flight from ``y1`` with velocity ``vy`` has the position rows of its last
    ``min(k, t_j - 1)`` steps and, with coordination, its velocity row ``b_v[t_j]^T``."""
    n, k = task.horizon, task.free_dims
    a_bar, b_bar = PaddleModel(task.damping, n).lifted()
    free = (a_bar @ task.paddle_state).reshape(n - 1, 2)  # [v, p] at t = 2..N
    rows, z, coords = [], [], []
    for hit, y1, vy, xpl in balls:
        t_j = int(hit)
        for t in range(t_j - min(k, t_j - 1) + 1 if t_j > 2 else t_j + 1, t_j + 1):
            rows.append(b_bar[2 * (t - 2) + 1])
            z.append(y1 + (t + n - t_j - 1) * vy - free[t - 2, 1])
        if coordination is not None:
            c = coordination
            y_n = y1 + (n - 1) * vy
            v_o = free[t_j - 2, 0]
            v_d = (c.centering * xpl - y_n) / n - vy  # eq. (18) for this ball
            rows.append(b_bar[2 * (t_j - 2)])
            z.append(v_d - v_o)
            b_l = PaddleModel(c.damping, n).lifted()[1][-1]
            coords.append([c.control_penalty / (b_l @ b_l),
                           task.control_penalty / (rows[-1] @ rows[-1]),
                           y_n - xpl + n * (vy + v_o), c.centering * xpl - y_n - n * vy - n * v_o,
                           c.margin, c.estimate_code])
    return np.array(rows).reshape(-1, n - 1), np.array(z), np.array(coords).ravel()


@pytest.mark.parametrize("coordinated", [False, True])
@pytest.mark.parametrize("horizon", [3, 10, 17])
def test_plan_assembly_matches_the_lifted_matrices(rng, coordinated, horizon):
    from bimanual.attention.assembly import plan_space

    for _ in range(5):
        task = random_task(rng, horizon=horizon, attention_dims=int(rng.integers(1, horizon)))
        nb = int(rng.integers(1, min(4, horizon - 1) + 1))
        hits = np.sort(rng.choice(np.arange(2, horizon + 1), nb, replace=False))
        balls = np.column_stack([hits, rng.normal(0, 0.5, nb), rng.normal(0, 0.1, nb),
                                 rng.normal(0, 0.5, nb)])
        coord = (Coordination(float(rng.uniform(0.2, 4)), 1.3, 0.0, 0.05,
                              float(rng.uniform(0, 1))) if coordinated else None)
        space = plan_space(task, balls, coord)
        rows, z, cvec = lifted_plan(task, balls, coord)
        scale = max(1.0, np.abs(rows).max(initial=0.0) ** 2)
        np.testing.assert_allclose(space.rows, rows, rtol=TOL, atol=TOL * scale)
        np.testing.assert_allclose(space.p, rows @ rows.T, rtol=1e-11, atol=1e-11 * scale)
        np.testing.assert_allclose(space.z, z, rtol=TOL,
                                   atol=TOL * max(1.0, np.abs(z).max(initial=0.0)))
        if coordinated:
            np.testing.assert_allclose(space.coord, cvec, rtol=1e-11, atol=1e-12)
        for j, block in enumerate(space.blocks):  # E_j is the row of the ball's hit step
            if block["k"]:
                assert block["steps"][-1] == hits[j]
                assert block["error"] == block["offset"] + block["k"] - 1
            else:
                assert hits[j] == 2 and block["error"] == -1


def test_a_one_ball_plan_is_the_flight_assembly(rng):
    """One ball hit at the plan's last step is the paper's flight: the same data (the same
    functions compute both: :func:`assemble` is the plan of one target at ``hit = N``)."""
    from bimanual.attention.assembly import plan_space

    for coordinated in (False, True):
        task = random_task(rng, horizon=12, attention_dims=4)
        coord = Coordination(1.5, 1.0, 0.2) if coordinated else None
        flight = attention_space(task, coord)
        ball = [[task.horizon, task.ball_position, task.ball_velocity,
                 coord.position if coordinated else 0.0]]
        plan = plan_space(task, ball, coord)
        np.testing.assert_allclose(plan.p, flight.p, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(plan.z, flight.z, rtol=1e-14, atol=1e-15)
        if coordinated:
            np.testing.assert_allclose(plan.coord, flight.coord[:6], rtol=1e-14)
