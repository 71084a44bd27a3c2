"""The batch path (:mod:`bimanual.attention.batch`): ``solve_arrays`` against one solve per
task through the public API, the result types it builds, its validation, and the lockstep
rally simulator against a per-rally reference loop (matrix powers, one solve per flight), to
1e-9 relative.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import random_task

from bimanual import TaskError
from bimanual._errors import DimensionError
from bimanual.attention import Coordination, TrackingTask, solve_attention, solve_many
from bimanual.attention.batch import CoordinationArrays, TaskArrays, solve_arrays
from bimanual.model.dynamics import paddle_matrices
from bimanual.rally.scenarios import load_scenario, shipped_scenarios
from bimanual.rally.simulator import RallyConfig, simulate_rallies
from bimanual.results import Status

TOL = 1e-12


def reference_solve_many(tasks, coords, options=None):
    """One public single solve per task (``solve_attention``)."""
    return [solve_attention(t, c, options) for t, c in zip(tasks, coords, strict=True)]


def assert_same_result(a, b, tol=TOL):
    assert a.status is b.status, (a.message, b.message)
    assert a.message == b.message
    assert a.attention_dims == b.attention_dims
    assert a.iterations == b.iterations
    for name in ("attention", "control", "paddle_position", "paddle_velocity"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=tol, atol=tol,
                                   err_msg=name)
    for name in ("velocity_attention", "cost", "objective", "error", "control_cost",
                 "estimated_next_attention", "kkt_residual", "multiplier"):
        x, y = getattr(a, name), getattr(b, name)
        assert x == pytest.approx(y, rel=tol, abs=tol), name


def random_tasks(rng, count, horizon, attention_dims=None, coordinated=False, bounded=False):
    tasks, coords = [], []
    for i in range(count):
        tasks.append(TrackingTask(
            horizon=horizon, damping=0.0 if i == 0 else float(rng.uniform(0.2, 4)),
            control_penalty=float(rng.uniform(0.5, 2)), margin=0.03,
            paddle_position=float(rng.normal(0, 0.5)), paddle_velocity=float(rng.normal(0, 0.2)),
            ball_position=float(rng.normal(0, 0.5)), ball_velocity=float(rng.normal(0, 0.1)),
            attention_dims=attention_dims,
            max_attention=float(rng.uniform(0.5, 50)) if bounded else None))
        coords.append(Coordination(
            damping=0.0 if i == 1 else float(rng.uniform(0.2, 4)),
            control_penalty=float(rng.uniform(0.5, 2)), position=float(rng.normal(0, 0.5)),
            margin=float(rng.uniform(0.01, 0.1)), centering=float(rng.uniform(0.5, 1)))
                      if coordinated else None)
    return tasks, coords


# ---------------------------------------------------------------- solving


def test_solve_many_equals_per_task_reference(rng):
    tasks, coords = [], []
    for horizon, dims, coordinated, bounded, count in [
            (10, 4, True, False, 8), (10, None, False, False, 8), (10, None, True, False, 5),
            (2, None, False, False, 4), (6, 2, False, True, 8), (8, None, True, True, 6),
            (3, None, True, False, 4)]:
        t, c = random_tasks(rng, count, horizon, dims, coordinated, bounded)
        tasks += t
        coords += c
    order = rng.permutation(len(tasks))  # interleave the groups
    tasks = [tasks[i] for i in order]
    coords = [coords[i] for i in order]
    new = solve_many(tasks, coords)
    ref = reference_solve_many(tasks, coords)
    assert {r.status for r in ref} >= {Status.OPTIMAL, Status.INFEASIBLE}
    for a, b in zip(new, ref, strict=True):
        assert_same_result(a, b)


def test_solve_arrays_result_and_dicts(rng):
    tasks, coords = random_tasks(rng, 5, 10, 4, coordinated=True)
    ta = TaskArrays.from_tasks(tasks)
    ca = CoordinationArrays.from_coordinations(coords)
    batch = solve_arrays(ta, ca)
    assert len(batch) == 5
    assert batch.attention.shape == (5, 9) and batch.control.shape == (5, 9)
    np.testing.assert_array_equal(batch.attention[:, :5], 0.0)
    ref = reference_solve_many(tasks, coords)
    for i in range(5):
        assert_same_result(batch.result(i), ref[i])
    assert batch.to_dicts() == [batch.result(i).to_dict() for i in range(5)]


def test_infeasible_messages():
    task = TrackingTask(horizon=10, paddle_position=0.0, ball_position=30.0, ball_velocity=0.0,
                        max_attention=0.1)
    short = TrackingTask(horizon=2, paddle_position=0.0, ball_position=1.0, ball_velocity=0.0)
    new = solve_many([task, short])
    ref = reference_solve_many([task, short], [None, None])
    for a, b in zip(new, ref, strict=True):
        assert a.status is Status.INFEASIBLE
        assert_same_result(a, b)
    assert "max_attention = 0.1" in new[0].message
    assert "horizon 2" in new[1].message


def test_empty_batch_and_inputs_unchanged():
    ta = TaskArrays(horizon=5, damping=np.zeros(0), control_penalty=np.zeros(0),
                    margin=np.zeros(0), paddle_position=np.zeros(0),
                    paddle_velocity=np.zeros(0), ball_position=np.zeros(0),
                    ball_velocity=np.zeros(0))
    assert len(solve_arrays(ta)) == 0
    d = np.array([1.0, 2.0])
    ta = TaskArrays(horizon=5, damping=d, control_penalty=1.0, margin=0.03,
                    paddle_position=0.0, paddle_velocity=0.0, ball_position=[0.1, -0.2],
                    ball_velocity=0.01)
    solve_arrays(ta)
    np.testing.assert_array_equal(d, [1.0, 2.0])
    assert not ta.damping.flags.writeable
    assert ta.damping is not d


# ---------------------------------------------------------------- validation


def _arrays(**over):
    base = dict(horizon=6, damping=[1.0, 1.0, 1.0, 1.0], control_penalty=1.0, margin=0.03,
                paddle_position=0.0, paddle_velocity=0.0, ball_position=0.0,
                ball_velocity=0.01)
    return TaskArrays(**{**base, **over})


@pytest.mark.parametrize(("over", "match"), [
    ({"damping": [1.0, 0.0, 2.0, -1.0]}, r"damping\[3\]: must be >= 0"),
    ({"control_penalty": [1.0, 0.0, 1.0, 1.0]}, r"control_penalty\[1\]: must be > 0"),
    ({"margin": [0.1, 0.1, np.nan, 0.1]}, r"margin\[2\]: must be a finite number"),
    ({"ball_velocity": [0.0, np.inf, 0.0, 0.0]}, r"ball_velocity\[1\]: must be a finite"),
    ({"max_attention": [np.inf, 0.0, 1.0, 1.0]}, r"max_attention\[1\]: must be > 0"),
    ({"horizon": 1}, r"horizon: must be an integer in 2\.\.5000"),
    ({"attention_dims": 6}, r"attention_dims: must be null or an integer in 1..5"),
])
def test_task_arrays_validation(over, match):
    with pytest.raises(TaskError, match=match):
        _arrays(**over)


def test_task_arrays_shapes_and_coordination_validation():
    with pytest.raises(DimensionError, match="ball_position"):
        _arrays(ball_position=[0.0, 1.0])
    with pytest.raises(TaskError, match=r"centering\[0\]"):
        CoordinationArrays(damping=[1.0], control_penalty=[1.0], position=[0.0],
                           centering=[np.nan])
    with pytest.raises(TaskError, match=r"position\[1\]"):
        CoordinationArrays(damping=[1.0, 1.0], control_penalty=1.0, position=[0.0, np.inf])
    ca = CoordinationArrays(damping=[1.0] * 4, control_penalty=1.0, position=0.0)
    with pytest.raises(TaskError, match="horizon: must be >= 3 with coordination"):
        solve_arrays(_arrays(horizon=2), ca)
    with pytest.raises(DimensionError, match="coords must have 4"):
        solve_arrays(_arrays(), CoordinationArrays(damping=[1.0], control_penalty=1.0,
                                                   position=0.0))
    assert _arrays(max_attention=np.inf).max_attention.tolist() == [math.inf] * 4


# ---------------------------------------------------------------- rallies


def reference_rally(cfg: RallyConfig, collisions: int):
    """Per-rally loop of the simulator before the lockstep arrays (one solve per flight)."""
    n = cfg.horizon
    x = {s: np.array([cfg.paddle(s).velocity, cfg.paddle(s).position]) for s in
         ("left", "right")}
    ball_y, ball_v, side = float(cfg.ball_position), float(cfg.ball_velocity), cfg.toward
    rows, traj = [], {k: [] for k in ("t", "left", "right", "ball_y", "ball_x", "attention")}
    ended = "completed"
    for index in range(1, collisions + 1):
        other = "left" if side == "right" else "right"
        me, op = cfg.paddle(side), cfg.paddle(other)
        task = TrackingTask(horizon=n, damping=me.damping, control_penalty=me.control_penalty,
                            margin=cfg.margin, paddle_position=float(x[side][1]),
                            paddle_velocity=float(x[side][0]), ball_position=ball_y,
                            ball_velocity=ball_v, attention_dims=cfg.attention_dims,
                            max_attention=cfg.max_attention)
        a_o, _ = paddle_matrices(op.damping)
        coord = None
        if cfg.coordination:
            xn = np.linalg.matrix_power(a_o, n - 1) @ x[other]
            coord = Coordination(op.damping, op.control_penalty, float(xn[1]),
                                 cfg.coordination_margin, cfg.centering)
        res = reference_solve_many([task], [coord])[0]
        y = task.ball_trajectory()
        if res.status is Status.INFEASIBLE:
            rows.append((res.cost, res.control_cost, res.error, math.nan))
            ended = "infeasible"
            break
        xs = np.column_stack([np.r_[task.paddle_velocity, res.paddle_velocity],
                              np.r_[task.paddle_position, res.paddle_position]])
        xo = [x[other]]
        for _ in range(n - 1):
            xo.append(a_o @ xo[-1])
        for t in range(n):
            traj["t"].append((index - 1) * n + t + 1)
            traj[side].append(xs[t, 1])
            traj[other].append(xo[t][1])
            traj["ball_y"].append(y[t])
            traj["ball_x"].append((t + 1) / n if side == "right" else 1 - (t + 1) / n)
            traj["attention"].append(0.0 if t == 0 else res.attention[t - 1])
        err = y[-1] - xs[-1, 1]
        rows.append((res.cost, res.control_cost, err, xs[-1, 1] - xs[0, 1]))
        if abs(err) > cfg.margin * (1 + 1e-9):
            ended = "miss"
            break
        ball_v = ball_v + xs[-1, 0]
        ball_y = y[-1] + ball_v
        x = {side: paddle_matrices(me.damping)[0] @ xs[-1], other: a_o @ xo[-1]}
        side = other
    return ended, np.array(rows), {k: np.array(v, dtype=float) for k, v in traj.items()}


def _close(a, b, rtol=1e-9, atol=1e-12):
    np.testing.assert_allclose(a, b, rtol=rtol, atol=atol, equal_nan=True)


def test_lockstep_rallies_equal_per_rally_reference():
    # the reference loop knows no workspace: the shipped rallies run without theirs
    configs = [replace(c, workspace_limit=None) for c in shipped_scenarios()]
    configs.append(replace(load_scenario("strong-coordination"), name="bounded",
                           max_attention=3.0, ball_velocity=0.2, workspace_limit=None))
    # the full horizon at N = 7 on a rally that stays bounded (the shipped no-coordination
    # rally, already full-horizon, grows by about 1.8 per return map)
    configs.append(replace(load_scenario("strong-coordination"), name="full",
                           attention_dims=None, horizon=7, workspace_limit=None))
    collisions = 15
    results = simulate_rallies(configs, collisions=collisions)
    for cfg, res in zip(configs, results, strict=True):
        ended, rows, traj = reference_rally(cfg, collisions)
        assert res.ended == ended, cfg.name
        got = np.column_stack([res.series(k) for k in ("attention_cost", "control_cost",
                                                       "error", "paddle_movement")])
        _close(got, rows)
        for key, val in traj.items():
            _close(res.trajectory[key], val)
        for c in res.collisions:
            assert c.solution.cost == c.attention_cost
            np.testing.assert_array_equal(c.solution.attention, c.attention)


def test_results_equal_result_per_task(rng):
    # BatchResult.results() builds every AttentionResult in one pass: the same values as
    # result(i), task by task (statuses and messages included)
    from bimanual.attention.batch import TaskArrays, solve_arrays

    tasks = [random_task(rng) for _ in range(30)]
    tasks += [TrackingTask(ball_position=0.0, ball_velocity=0.0),  # q = 0 is optimal
              TrackingTask(ball_position=1e3, max_attention=1e-3)]  # out of reach
    batch = solve_arrays(TaskArrays.from_tasks(tasks))
    for i, res in enumerate(batch.results()):
        one = batch.result(i)
        assert res.to_dict() == one.to_dict()
        assert res.message == one.message
    assert {r.status.label for r in batch.results()} >= {"optimal", "infeasible"}
