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


def test_the_path_is_unchanged_by_python_solves_in_other_threads():
    """Recording the iterates changes nothing that other solves share: Python-twin solves
    running in other threads during :func:`solver_path` neither lose nor add its iterates, and
    their own answers are those of the same solves made alone (one computation against
    itself: bit for bit)."""
    import sys
    import threading

    task = bimanual.TrackingTask(damping=1.3, paddle_position=0.4, ball_position=-1.2,
                                 ball_velocity=0.08, attention_dims=2, max_attention=20.0)
    others = _tasks(4, 5)
    python = bimanual.SolverOptions(backend="python")
    alone = solver_path(task)
    assert alone.iterates.shape[0] > 2  # a path worth disturbing
    expected = [bimanual.solve_tracking(t, python).attention for t in others]
    stop, failures = threading.Event(), []
    running = threading.Barrier(3)

    def solve_others() -> None:
        first = True
        while not stop.is_set():
            for t, want in zip(others, expected, strict=True):
                got = bimanual.solve_tracking(t, python).attention
                if not np.array_equal(got, want):
                    failures.append((t, got, want))
            if first:
                running.wait(timeout=60)
                first = False

    threads = [threading.Thread(target=solve_others) for _ in range(2)]
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)  # the threads interleave within every Newton run
    for th in threads:
        th.start()
    try:
        running.wait(timeout=60)  # both threads solving
        paths = [solver_path(task) for _ in range(40)]
    finally:
        stop.set()
        for th in threads:
            th.join()
        sys.setswitchinterval(interval)
    assert not failures
    for path in paths:
        np.testing.assert_array_equal(path.iterates, alone.iterates)
        np.testing.assert_array_equal(path.optimum, alone.optimum)
