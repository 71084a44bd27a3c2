"""Property tests: the attention solvers never crash and always return a valid verdict.

Over arbitrary valid tasks (horizon 2..15, damping 0..5, r in [0.01, 100], margin in
[1e-3, 1], states in [-5, 5], any truncation, optional max_attention in [1e-2, 1e6]):
``solve_tracking`` (eq. 10) and ``solve_attention`` (eq. 24, random Coordination) return
either ``optimal`` with ``|E| <= margin (1 + 1e-9)``, ``0 <= q <= bound`` and everything
finite, or ``infeasible`` with a message. Never NaN, never an exception.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import strategies as st

from bimanual import TaskError
from bimanual.attention.problems import (
    Coordination,
    TrackingTask,
    solve_attention,
    solve_tracking,
)

_state = st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False)


@st.composite
def tasks(draw, min_horizon: int = 2) -> TrackingTask:
    n = draw(st.integers(min_horizon, 15))
    dims = draw(st.one_of(st.none(), st.integers(1, n - 1)))
    bound = draw(st.one_of(st.none(), st.floats(1e-2, 1e6)))
    return TrackingTask(
        horizon=n,
        damping=draw(st.floats(0.0, 5.0)),
        control_penalty=draw(st.floats(0.01, 100.0)),
        margin=draw(st.floats(1e-3, 1.0)),
        paddle_position=draw(_state),
        paddle_velocity=draw(_state),
        ball_position=draw(_state),
        ball_velocity=draw(_state),
        attention_dims=dims,
        max_attention=bound,
    )


coordinations = st.builds(
    Coordination,
    damping=st.floats(0.0, 5.0),
    control_penalty=st.floats(0.01, 100.0),
    position=_state,
    margin=st.floats(1e-3, 1.0),
    centering=st.floats(0.0, 1.0),
)


def _check(task: TrackingTask, res, coordinated: bool) -> None:
    label = res.status.label
    assert label in ("optimal", "infeasible"), f"{label}: {res.message} for {task!r}"
    assert isinstance(res.message, str) and res.message
    q = np.append(res.attention, res.velocity_attention)
    assert q.shape == (task.horizon,)
    free = task.horizon - 1 if task.attention_dims is None else task.attention_dims
    assert np.all(res.attention[: task.horizon - 1 - free] == 0)
    if not coordinated:
        assert res.velocity_attention == 0
    for name in ("cost", "objective", "error", "control_cost", "estimated_next_attention"):
        assert math.isfinite(getattr(res, name)), f"{name} not finite for {task!r}"
    for arr in (q, res.control, res.paddle_position, res.paddle_velocity):
        assert np.all(np.isfinite(arr)), f"non-finite array for {task!r}"
    assert np.all(q >= 0), f"negative attention for {task!r}: {q}"
    if task.max_attention is not None:
        assert np.all(q <= task.max_attention), f"attention above the bound for {task!r}"
    if label == "optimal":
        assert abs(res.error) <= task.margin * (1 + 1e-9), f"|E| > margin for {task!r}"
        assert res.cost >= 0 and res.objective >= res.cost - 1e-12 * max(1.0, res.cost)
    else:
        assert "nfeasible" in res.message


def _settings(max_examples: int):
    """Deterministic, database-free Hypothesis runs with a generous deadline."""
    return settings(max_examples=max_examples, deadline=20000, derandomize=True,
                    database=None, suppress_health_check=[HealthCheck.too_slow],
                    phases=[Phase.explicit, Phase.reuse, Phase.generate])


@_settings(150)
@given(tasks())
def test_solve_tracking_always_valid(task):
    _check(task, solve_tracking(task), coordinated=False)


# Found by this property (Hypothesis): bimanual reports not_converged (relative KKT
# residual 1.0, 300 iterations, objective 4.19249e12) where IPOPT finds 4.18916e12.
NOT_CONVERGED_TASK = TrackingTask(horizon=7, damping=4.0, control_penalty=63.570487162304254,
                                  margin=0.001, paddle_position=-2.00001,
                                  paddle_velocity=3.0878649386170304e-266,
                                  ball_position=-3.179784373937033, ball_velocity=-2.00001)
NOT_CONVERGED_COORD = Coordination(damping=1.046497703367131, control_penalty=92.9928439353127,
                                   position=4.0, margin=0.001, centering=0.0)


@_settings(60)
@example(NOT_CONVERGED_TASK, NOT_CONVERGED_COORD)
@given(tasks(min_horizon=3), coordinations)
def test_solve_attention_always_valid(task, coordination):
    _check(task, solve_attention(task, coordination), coordinated=True)


@_settings(60)
@example(NOT_CONVERGED_TASK, NOT_CONVERGED_COORD)
@given(tasks(min_horizon=3), coordinations)
def test_solve_attention_never_crashes(task, coordination):
    """Everything of the property above except the not_converged verdict, which the xfail
    test documents: no exception, no NaN, bounds and |E| <= margin whenever optimal."""
    res = solve_attention(task, coordination)
    if res.status.label != "not_converged":
        _check(task, res, coordinated=True)
        return
    q = np.append(res.attention, res.velocity_attention)
    assert np.all(np.isfinite(q)) and np.all(q >= 0)
    assert math.isfinite(res.objective) and math.isfinite(res.error)
    if task.max_attention is not None:
        assert np.all(q <= task.max_attention)


def test_solve_attention_horizon_two_is_rejected():
    # with horizon 2 no input reaches the opposing paddle's x_p[N] (k_pL = 0): eq. (20) is
    # undefined, so coordination asks for horizon >= 3 and says so
    task = TrackingTask(horizon=2, damping=0.0, control_penalty=1.0, margin=1.0,
                        ball_velocity=1.0)
    coordination = Coordination(damping=0.0, control_penalty=1.0, position=0.0, margin=1.0,
                                centering=0.0)
    with pytest.raises(TaskError, match="horizon.*>= 3 with coordination"):
        solve_attention(task, coordination)


def test_solve_attention_not_converged_instance():
    # found by the property below: the active constraint |E| = margin was once missed
    task = TrackingTask(horizon=9, damping=0.0, control_penalty=0.03, margin=0.9,
                        paddle_position=0.0, paddle_velocity=-1.44, ball_position=0.0,
                        ball_velocity=0.03, attention_dims=1)
    coordination = Coordination(damping=2.45, control_penalty=90.66, position=2.96,
                                margin=0.55, centering=0.46)
    # IPOPT (bimanual.bench.reference): optimal, objective 23472.12109371448, E = 0.9 (active),
    # q_p[N] = 0.004354, q_v[N] = 10.4706
    _check(task, solve_attention(task, coordination), coordinated=True)
