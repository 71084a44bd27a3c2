"""Plans of several balls (:mod:`bimanual.attention.juggling`, :mod:`.plans`, :mod:`.margins`;
docs/juggling.md) against independent references: multi-start IPOPT with every margin and
capacity written out, the multi-target LQ as a QP over states and inputs (cvxpy), the plan
built from :class:`bimanual.PaddleModel`'s lifted matrices
(:mod:`bimanual.bench.plans_reference`), and the one-ball plan against the paper's solve."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_task

from bimanual import Coordination, Status, TrackingTask
from bimanual.attention import SolverOptions, solve_attention
from bimanual.attention.juggling import solve_plan
from bimanual.bench.plans_reference import PlanReference, ipopt_plan_solve, qp_plan_input

PY = SolverOptions(backend="python")


def random_plan(rng, balls, horizon=10, coordinated=False):
    """A receiving paddle with ``balls`` hits at distinct steps ``3..N`` (the last at ``N``),
    balls and opposing paddle at random positions inside the workspace."""
    task = TrackingTask(horizon=horizon, damping=float(rng.uniform(0.6, 1.0)),
                        control_penalty=float(rng.uniform(0.5, 2.0)), margin=0.03,
                        paddle_position=float(rng.uniform(-0.3, 0.3)),
                        paddle_velocity=float(rng.uniform(-0.02, 0.02)), attention_dims=3)
    hits = np.sort(rng.choice(np.arange(3, horizon), balls - 1, replace=False))
    hits = np.append(hits, horizon)
    rows = np.column_stack([hits, rng.uniform(-0.3, 0.3, balls), rng.uniform(-0.06, 0.06, balls),
                            rng.uniform(-0.3, 0.3, balls)])
    coord = Coordination(damping=0.8, control_penalty=1.0, position=0.0) if coordinated else None
    return task, rows, coord


def weights(ref, sol):
    """The solution's weights in the reference's order (ball after ball, step by step)."""
    w = np.empty(ref.m)
    pos = 0
    for j, (hit, *_rest) in enumerate(ref.balls):
        kj = 0 if hit <= 2 else min(ref.k, int(hit) - 1)
        for a in range(kj):
            w[pos + a] = sol.attention[j, int(ref.steps[pos + a]) - 2]
        pos += kj
        if ref.coordinated:
            w[pos] = sol.velocity_attention[j]
            pos += 1
    return w


@pytest.mark.parametrize(("balls", "coordinated"), [(2, False), (3, False), (2, True),
                                                    (3, True)])
def test_plans_reach_the_ipopt_optimum(rng, balls, coordinated):
    """Random K = 2 and K = 3 plans: certified optimal, feasible in the reference's own
    variables, and no more costly than the best multi-start IPOPT run (whose status agrees)."""
    for _ in range(3):
        task, rows, coord = random_plan(rng, balls, coordinated=coordinated)
        sol = solve_plan(task, rows, coord, options=PY)
        ref = PlanReference(task, rows, coord)
        best = ipopt_plan_solve(ref, n_random=4)
        assert best["status"] == "optimal"
        assert sol.status == Status.OPTIMAL, (sol.status, sol.kkt)
        w = weights(ref, sol)
        assert ref.violation(w) <= 1e-7
        assert ref.objective(w) == pytest.approx(sol.objective, rel=1e-9)
        assert sol.objective <= best["objective"] * (1 + 1e-6) + 1e-9
        np.testing.assert_allclose(sol.error, ref.errors_at(w), atol=1e-12)


def test_capacity_plans_against_ipopt(rng):
    """With a per-step capacity: a certified plan meets every margin and capacity and is no
    more costly than IPOPT's best; where IPOPT finds no feasible point, neither does the
    method (docs/juggling.md states the converse is not guaranteed: phase one is local)."""
    seen = 0
    for _ in range(6):
        task, rows, coord = random_plan(rng, 3)
        ref = PlanReference(task, rows, None, capacity=20.0)
        sol = solve_plan(task, rows, None, capacity=20.0, options=PY)
        best = ipopt_plan_solve(ref, n_random=4)
        if sol.status == Status.OPTIMAL:
            seen += 1
            w = weights(ref, sol)
            assert ref.feasible(w)
            for idx in ref.groups().values():
                assert w[idx].sum() <= 20.0 * (1 + 1e-12)
            if best["status"] == "optimal":
                assert sol.objective <= best["objective"] * (1 + 1e-6) + 1e-9
        if best["status"] == "infeasible":
            assert sol.status == Status.INFEASIBLE
    assert seen >= 2


def test_multi_target_lq_matches_the_qp(rng):
    """The executed plan ``u`` of eq. (9) with one target per ball is the QP over states and
    inputs with every ball's error weighted by its own attention."""
    pytest.importorskip("cvxpy")
    for coordinated in (False, True):
        task, rows, coord = random_plan(rng, 3, coordinated=coordinated)
        sol = solve_plan(task, rows, coord, options=PY)
        ref = PlanReference(task, rows, coord)
        w = weights(ref, sol)
        u_qp = qp_plan_input(ref, w)
        scale = max(1.0, np.abs(u_qp).max())
        np.testing.assert_allclose(sol.control, u_qp, atol=1e-6 * scale)
        np.testing.assert_allclose(sol.control, ref.input(w), atol=1e-10 * scale)


def test_one_ball_plan_is_the_paper_solve(rng):
    """One ball hit at ``N`` and no capacity: the paper's task, by the same computation."""
    for coordinated in (False, True):
        task = random_task(rng, horizon=10, attention_dims=4)
        coord = Coordination(1.5, 1.0, 0.2) if coordinated else None
        ball = [[task.horizon, task.ball_position, task.ball_velocity,
                 coord.position if coordinated else 0.0]]
        sol = solve_plan(task, ball, coord, options=PY)
        res = solve_attention(task, coord, options=PY)
        assert sol.status == res.status
        assert sol.objective == pytest.approx(res.objective, rel=1e-12, abs=1e-14)
        np.testing.assert_allclose(sol.attention[0], res.attention, rtol=1e-12, atol=1e-14)
        assert sol.velocity_attention[0] == pytest.approx(res.velocity_attention, rel=1e-12,
                                                          abs=1e-14)
        np.testing.assert_allclose(sol.control, res.control, rtol=1e-12, atol=1e-14)


def test_compiled_equals_python_twin(rng):
    task, rows, coord = random_plan(rng, 3, coordinated=True)
    a = solve_plan(task, rows, coord, capacity=40.0, options=PY)
    b = solve_plan(task, rows, coord, capacity=40.0, options=SolverOptions(backend="compiled"))
    assert a.status == b.status
    assert b.objective == pytest.approx(a.objective, rel=1e-9)
    np.testing.assert_allclose(b.attention, a.attention, rtol=1e-7, atol=1e-9)


def test_bad_balls_name_the_field():
    task = TrackingTask()
    for bad in ([[11, 0, 0, 0]], [[5, 0, 0, 0], [5, 0, 0, 0]], [[1, 0, 0, 0]], [[3, 0, 0]],
                [[4, np.nan, 0, 0]], [[t, 0, 0, 0] for t in range(3, 9)]):
        with pytest.raises(ValueError, match="^balls: "):
            solve_plan(task, bad)
    with pytest.raises(ValueError, match="^capacity: "):
        solve_plan(task, [[10, 0, 0, 0]], capacity=0.0)
