"""The single-solve path (``solve_tracking`` / ``solve_attention`` straight to the method,
no :class:`BatchResult`)."""

import numpy as np
import pytest
from conftest import random_task

from bimanual import TaskError
from bimanual.attention import Coordination, SolverOptions, TrackingTask, solve_attention
from bimanual.attention.batch import CoordinationArrays, TaskArrays, solve_arrays
from bimanual.attention.problems import check_horizon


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
