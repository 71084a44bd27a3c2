"""The single-solve path (``solve_tracking`` / ``solve_attention`` straight to the method,
no :class:`BatchResult`) and phase I's stagnation rule."""

import numpy as np
import pytest
from conftest import random_task

from bimanual import TaskError
from bimanual.attention import Coordination, SolverOptions, TrackingTask, solve_attention
from bimanual.attention.batch import CoordinationArrays, TaskArrays, solve_arrays
from bimanual.attention.problems import check_horizon
from bimanual.attention.solver import python_twin


def _mixed(rng):
    """Tasks of every outcome: needs attention, q = 0 optimal, bounded and out of reach."""
    tasks = [random_task(rng, attention_dims=4) for _ in range(6)]
    tasks.append(TrackingTask(horizon=10, ball_position=0.0, ball_velocity=0.0))  # q = 0
    tasks.append(TrackingTask(horizon=10, ball_position=30.0, ball_velocity=0.0,
                              attention_dims=4, max_attention=1.0))  # out of reach
    tasks.append(TrackingTask(horizon=10, ball_position=0.5, ball_velocity=0.01,
                              attention_dims=4, max_attention=50.0))
    return tasks


@pytest.mark.parametrize("coordinated", [False, True])
@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_single_path_equals_batch_result(rng, coordinated, backend):
    # every field of the result, bit for bit, as BatchResult.result(i) of a batch of one
    opts = SolverOptions(backend=backend)
    for t in _mixed(rng):
        c = (Coordination(damping=1.0, control_penalty=1.0, position=0.1, margin=0.03)
             if coordinated else None)
        one = solve_attention(t, c, opts)
        ta = TaskArrays.from_tasks([t])
        ca = CoordinationArrays.from_coordinations([c]) if coordinated else None
        ref = solve_arrays(ta, ca, opts).result(0)
        assert one.to_dict() == ref.to_dict()
        assert one.multiplier == ref.multiplier
        for name in ("attention", "control", "paddle_position", "paddle_velocity"):
            assert np.array_equal(getattr(one, name), getattr(ref, name))


def test_single_path_rejects_what_solve_many_rejects():
    from bimanual.attention import solve_tracking

    with pytest.raises(TypeError, match="TrackingTask"):
        solve_tracking({"horizon": 10})


def test_one_horizon_rule():
    assert check_horizon(10) == 10
    for bad, shown in ((1, "got 1"), (5001, "got 5001"), (True, "got True"), (2.0, "got 2.0"),
                       (np.int64(9000), "got 9000")):
        with pytest.raises(TaskError, match=f"horizon.*must be an integer in 2..5000, {shown}"):
            check_horizon(bad)


def _twin_phase_one(task_row, k, stall_values):
    """``solve_columns`` of the Python twin once per value of ``PHASE_ONE_STALL``, with the
    number of evaluations of ``E``."""
    twin = python_twin()
    cfg = SolverOptions().settings()
    calls = [0]
    orig, stall = twin._error, twin.PHASE_ONE_STALL

    def counting(*a):
        calls[0] += 1
        return orig(*a)

    out = []
    try:
        twin._error = counting
        for value in stall_values:
            twin.PHASE_ONE_STALL = stall if value is None else value
            calls[0] = 0
            with np.errstate(all="ignore"):
                res = twin.solve_columns(10, k, np.array([task_row]), None, cfg, 1)
            out.append((res, calls[0]))
    finally:
        twin._error = orig
        twin.PHASE_ONE_STALL = stall
    return out


def test_phase_one_keeps_looking_for_starts_once_one_is_found():
    # a bounded task (compare_commits' hard-bound set) whose cheapest optimum comes from a
    # later phase-I start: stopping on stagnation after the first start had ended 8 % worse
    row = [1.2238027295847977, 1.0, 0.03, 9.032860486221422, -0.00967496985004351,
           0.39084403567949194, 0.8647013210224467, 0.1821191766262586]
    (fixed, _), (rule, _) = _twin_phase_one(row, 9, (10**9, None))
    assert fixed["status"][0] == rule["status"][0] == 0
    assert rule["objective"][0] == fixed["objective"][0]


def test_phase_one_stops_when_the_descents_stagnate():
    # an unreachable ball (bounded attention): every phase-I descent ends at the same |E|;
    # with the stagnation rule phase I stops early and reports the same result
    row = [1.5, 1.0, 0.03, 1.0, 0.0, 0.0, 3.0, 0.0]  # TASK_COLUMNS order
    out = dict(zip(("fixed", "rule"), _twin_phase_one(row, 4, (10**9, None)), strict=True))
    (fixed, n_fixed), (rule, n_rule) = out["fixed"], out["rule"]
    assert fixed["status"][0] == rule["status"][0] == 1  # infeasible
    assert rule["error"][0] == pytest.approx(fixed["error"][0], rel=1e-9)
    assert n_rule < 0.6 * n_fixed
