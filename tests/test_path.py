"""bimanual.attention.path: the iterates of Fig. 4 are the method's own, ending at its answer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import bimanual
from bimanual.attention.path import solver_path


def _tasks(count, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        t = bimanual.TrackingTask(
            damping=float(rng.uniform(0.2, 4.0)), paddle_position=float(rng.normal(0, 1)),
            paddle_velocity=float(rng.normal(0, 0.2)), ball_position=float(rng.uniform(-3, 3)),
            ball_velocity=float(rng.normal(0, 0.1)), attention_dims=2,
            max_attention=float(rng.uniform(1.0, 50.0)))
        out.append(t)
    return out


@pytest.mark.parametrize("task", _tasks(40, 11))
def test_the_path_ends_where_solve_tracking_does(task):
    # bounded two-weight tasks, many of them needing phase one: the path is the method's run
    path = solver_path(task)
    res = bimanual.solve_tracking(task)
    assert path.status == res.status.code
    np.testing.assert_allclose(path.optimum, res.attention[-2:], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(path.iterates[-1], path.optimum)
    top = task.max_attention
    assert np.all(path.iterates >= 0) and np.all(path.iterates <= top)
    if res.status == bimanual.Status.OPTIMAL:
        # every recorded iterate lies on the feasible side of the margin
        for w in path.iterates:
            q = np.r_[np.zeros(task.horizon - 3), w]
            err = bimanual.collision_error(dataclasses.replace(task, attention_dims=None), q)
            assert abs(err) <= task.margin * (1 + 1e-8)
