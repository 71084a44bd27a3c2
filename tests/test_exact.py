"""Exact coordination (``reading.estimate = "exact"``, issue 13): the plan of eq. (24) charged
the opposing paddle's optimal tracking attention ``J*_L`` instead of ``q_hat^2``.

Checked against methods that share nothing with the library's table code: the whole solve
against a brute-force nested solve (outer 1-D search over ``q_vR[N]``, inner SLSQP, ``J*_L``
by SLSQP on the next flight written from the task fields, ``bench.reference``); the
envelope slopes against central differences of direct tracking solves; the tabulated curve
against direct solves between its knots; batches, mixed readings, rallies and the scenario
key against the single path."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import run_main

from bimanual.attention import Coordination, TrackingTask, solve_attention, solve_tracking
from bimanual.attention import exact as ex
from bimanual.attention._codes import COORD_SIZE, EXACT_KNOTS, TASK_COLUMNS
from bimanual.attention.batch import (
    CoordinationArrays,
    TaskArrays,
    exact_opposing,
    solve_arrays,
)
from bimanual.bench.reference import nested_exact_solve, next_flight_task
from bimanual.rally.scenarios import load_scenario, parse_scenario, scenario_text
from bimanual.rally.simulator import simulate_rally
from bimanual.results import Status


def _pair(rng: np.random.Generator, estimate: str = "exact") -> tuple[TrackingTask,
                                                                      Coordination]:
    task = TrackingTask(horizon=10, damping=float(rng.uniform(0.8, 2.5)), margin=0.03,
                        paddle_position=float(rng.uniform(-0.3, 0.3)),
                        paddle_velocity=float(rng.uniform(-0.03, 0.03)),
                        ball_position=float(rng.uniform(-0.4, 0.4)),
                        ball_velocity=float(rng.uniform(-0.06, 0.06)), attention_dims=4,
                        max_attention=1e4)
    coord = Coordination(damping=float(rng.uniform(0.8, 2.5)), control_penalty=1.0,
                         position=float(rng.uniform(-0.5, 0.5)),
                         margin=float(rng.choice([0.01, 0.03, 0.1])),
                         centering=float(rng.choice([1.0, 0.73])), estimate=estimate)
    return task, coord


def _velocity(task: TrackingTask, coord: Coordination, qv: float) -> float:
    """``x_vR[N]`` of eq. (19) at ``q_vR[N] = qv``, from the task columns."""
    cols = np.array([[getattr(task, c) if c != "max_attention" else task.max_attention
                      for c in TASK_COLUMNS]], dtype=float)
    opp = np.array([[coord.damping, coord.control_penalty, coord.position, coord.margin,
                     coord.centering, 3.0]])
    ft = ex.flight_terms(task.horizon, cols, opp)
    mu = qv / (ft["gamma_right"][0] + qv)
    return float(mu * ft["v_d"][0] + (1 - mu) * ft["v_o"][0])


def _true_next(task: TrackingTask, coord: Coordination, qv: float) -> float:
    return solve_tracking(next_flight_task(task, coord, _velocity(task, coord, qv))).cost


def test_exact_matches_nested_brute_force():
    """Random coordinated tasks (and the shipped strong case's first hit): the method's
    optimum under the exact reading is within 1e-4 (relative) of the nested brute-force
    optimum, never worse by more, and its charge (the curve) equals ``J*_L`` solved directly
    at its ``q_vR[N]`` to 1e-4 of the objective."""
    rng = np.random.default_rng(5)
    pairs = [_pair(rng) for _ in range(4)]
    pairs.append((TrackingTask(horizon=10, damping=1.5, margin=0.03, ball_position=0.2,
                               ball_velocity=0.05, attention_dims=4, max_attention=1e4),
                  Coordination(damping=1.5, control_penalty=1.0, position=0.0, margin=0.01,
                               estimate="exact")))
    charged = 0
    for task, coord in pairs:
        ours = solve_attention(task, coord)
        ref = nested_exact_solve(task, coord, grid=60, inner_starts=2)
        assert ours.status is Status.OPTIMAL and ref["status"] == "optimal"
        j_true = _true_next(task, coord, ours.velocity_attention)
        true_obj = ours.cost + ours.velocity_attention ** 2 + j_true
        scale = max(ref["objective"], 1e-6)
        assert abs(ours.objective - true_obj) <= 1e-4 * scale + 1e-9
        assert true_obj <= ref["objective"] + 1e-4 * scale + 1e-9
        assert ref["objective"] <= true_obj + 1e-3 * scale + 1e-9  # the brute force is fine
        charged += j_true > 1e-6
    assert charged >= 2  # the charge is not trivially zero on these tasks


def test_envelope_slopes_match_central_differences():
    """``dJ*/dv`` from the multiplier (envelope theorem) against central differences of
    direct tracking solves at ``v ± h``, at knots where the next hit needs attention."""
    rng = np.random.default_rng(8)
    checked = 0
    for _ in range(3):
        task, coord = _pair(rng)
        cols = np.array([[getattr(task, c) for c in TASK_COLUMNS]], dtype=float)
        opp = np.array([[coord.damping, coord.control_penalty, coord.position, coord.margin,
                         coord.centering, 3.0]])
        table = exact_opposing(task.horizon, 4, cols, opp)[0, COORD_SIZE:]
        kn = int(table[0])
        mu, val, slope_mu = table[1:1 + kn], table[1 + kn:1 + 2 * kn], table[1 + 2 * kn:]
        ft = ex.flight_terms(task.horizon, cols, opp)
        dv = float(ft["v_d"][0] - ft["v_o"][0])
        for j in range(0, kn, 4):
            if val[j] < 1e-3:
                continue
            v = float(ft["v_o"][0] + mu[j] * dv)
            h = 1e-6
            hi = solve_tracking(next_flight_task(task, coord, v + h)).cost
            lo = solve_tracking(next_flight_task(task, coord, v - h)).cost
            fd = (hi - lo) / (2 * h) * dv
            assert slope_mu[j] == pytest.approx(fd, rel=2e-4, abs=1e-6 * max(val[j], 1.0))
            checked += 1
    assert checked >= 5


def test_curve_between_knots_matches_direct_solves():
    """The Hermite curve the method evaluates (through its objective) against ``J*_L``
    solved directly at points between the knots: within 1e-3 of the value (plus 1e-6)."""
    from bimanual.attention.solver import python_twin

    twin = python_twin()
    rng = np.random.default_rng(3)
    task, coord = _pair(rng)
    cols = np.array([[getattr(task, c) for c in TASK_COLUMNS]], dtype=float)
    opp = np.array([[coord.damping, coord.control_penalty, coord.position, coord.margin,
                     coord.centering, 3.0]])
    ext = exact_opposing(task.horizon, 4, cols, opp)[0]
    ft = ex.flight_terms(task.horizon, cols, opp)
    coord_vec = np.zeros(ext.size + 1)
    coord_vec[1], coord_vec[5] = ft["gamma_right"][0], 3.0
    coord_vec[COORD_SIZE + 1:] = ext[COORD_SIZE:]
    kn = int(ext[COORD_SIZE])
    assert kn == EXACT_KNOTS
    mus = ext[COORD_SIZE + 1:COORD_SIZE + 1 + kn]
    worst = 0.0
    for a, b in zip(mus[:-1:3], mus[1::3], strict=False):
        m = 0.5 * (a + b)
        gr = ft["gamma_right"][0]
        qv = gr * m / (1 - m)
        curve = twin._charge(qv, coord_vec)[0]
        direct = _true_next(task, coord, qv)
        worst = max(worst, abs(curve - direct) / (abs(direct) + 1e-3))
    assert worst <= 1e-3


def test_batch_and_mixed_readings_equal_single_solves():
    """A batch mixing exact and clamped rows gives, row by row, the single solve's result."""
    rng = np.random.default_rng(21)
    pairs = [_pair(rng, estimate=("exact" if i % 2 == 0 else "clamped")) for i in range(6)]
    tasks = TaskArrays.from_tasks([t for t, _ in pairs])
    coords = CoordinationArrays.from_coordinations([c for _, c in pairs])
    batch = solve_arrays(tasks, coords)
    for i, (t, c) in enumerate(pairs):
        one = solve_attention(t, c)
        assert batch.result(i).status == one.status
        assert batch.objective[i] == pytest.approx(one.objective, rel=1e-9, abs=1e-12)
        assert batch.velocity_attention[i] == pytest.approx(one.velocity_attention,
                                                            rel=1e-7, abs=1e-10)
    clamped = [i for i, (_, c) in enumerate(pairs) if c.estimate == "clamped"]
    plain = solve_arrays(TaskArrays.from_tasks([pairs[i][0] for i in clamped]),
                         CoordinationArrays.from_coordinations([pairs[i][1] for i in clamped]))
    np.testing.assert_array_equal(batch.objective[clamped], plain.objective)


def test_exact_charges_at_least_the_paper_estimate_is_optimal_for():
    """The exact reading's objective, evaluated on the clamped reading's plan, is never below
    the exact optimum (the exact reading optimises its own objective), on random tasks."""
    rng = np.random.default_rng(13)
    for _ in range(4):
        task, coord = _pair(rng)
        ours = solve_attention(task, coord)
        clamped = solve_attention(task, replace(coord, estimate="clamped"))
        at_clamped = clamped.cost + clamped.velocity_attention ** 2 + _true_next(
            task, coord, clamped.velocity_attention)
        assert ours.objective <= at_clamped * (1 + 1e-4) + 1e-9


def test_rally_under_the_exact_reading():
    """``[reading] estimate = "exact"`` in a scenario: the rally runs, every coordinated hit
    charges ``estimated_next_attention^2 = J*_L`` of its next flight (solved directly), and
    the key is validated like the others."""
    text = scenario_text("strong-coordination")
    import tomllib

    data = tomllib.loads(text)
    data["reading"] = {"estimate": "exact"}
    data["collisions"] = 6
    cfg = parse_scenario(data)
    assert cfg.estimate == "exact"
    rally = simulate_rally(cfg)
    assert len(rally.collisions) == 6 and rally.ended == "completed"
    first = rally.collisions[0]
    base = load_scenario("strong-coordination")
    assert base.estimate == "clamped"
    task = TrackingTask(horizon=cfg.horizon, damping=cfg.right.damping,
                        control_penalty=cfg.right.control_penalty, margin=cfg.margin,
                        paddle_position=cfg.right.position, paddle_velocity=cfg.right.velocity,
                        ball_position=cfg.ball_position, ball_velocity=cfg.ball_velocity,
                        attention_dims=cfg.attention_dims, max_attention=cfg.max_attention)
    # eq. (17): the opposing paddle's position at t = N, its zero-input coast from t = 1
    # (the calibrated left paddle moves at t = 1; the hand-chosen one was at rest)
    from bimanual.model.dynamics import coast

    _, left_at_n = coast(cfg.left.damping, cfg.left.velocity, cfg.left.position,
                         cfg.horizon - 1)
    coord = Coordination(damping=cfg.left.damping, control_penalty=cfg.left.control_penalty,
                         position=float(left_at_n), margin=cfg.coordination_margin,
                         centering=cfg.centering, estimate="exact")
    direct = _true_next(task, coord, first.velocity_attention)
    assert first.estimated_next_attention ** 2 == pytest.approx(direct, rel=1e-3, abs=1e-6)
    data["reading"] = {"estimate": "exactly"}
    from bimanual.rally.scenarios import ScenarioError

    with pytest.raises(ScenarioError, match="reading.estimate"):
        parse_scenario(data)


def test_exact_is_a_sweep_key():
    """``reading.estimate = ["clamped", "exact"]`` in a sweep grid: one chunk's rows equal the
    rallies simulated directly (the sweep's engine is the batched one)."""
    pytest.importorskip("pandas")
    from bimanual.sweeps import _run_chunk, parse_sweep

    spec = parse_sweep({"base": "strong-coordination", "collisions": 3, "chunk_size": 2,
                        "grid": {"reading.estimate": ["clamped", "exact"]}}, "s.toml")
    table = _run_chunk(spec, 0)
    assert sorted(table["reading.estimate"]) == ["clamped", "exact"]
    for _, row in table.iterrows():
        cfg = replace(load_scenario("strong-coordination"), estimate=row["reading.estimate"],
                      collisions=3)
        assert row["attention_total"] == pytest.approx(
            simulate_rally(cfg).totals()["attention"], rel=1e-9)
    a = table.set_index("reading.estimate")["attention_total"]
    assert a["exact"] != pytest.approx(a["clamped"], rel=1e-6)  # the reading matters here


def test_exact_refuses_the_riccati_kernel_with_a_named_error():
    """The table's envelope slopes use the dense ``P`` of the next flights: a task above the
    dense threshold is refused with a TaskError naming ``reading.estimate``."""
    from bimanual._errors import TaskError

    task = TrackingTask(horizon=80, damping=1.5, margin=0.03, ball_position=0.2,
                        ball_velocity=0.01)
    coord = Coordination(damping=1.5, control_penalty=1.0, position=0.0, estimate="exact")
    with pytest.raises(TaskError, match="reading.estimate"):
        solve_attention(task, coord)


@pytest.mark.parametrize("estimate", ["exact", "constrained"])
def test_dense_only_readings_are_refused_in_scenarios_with_exit_2(tmp_path, estimate):
    """A scenario whose plan is too large for the dense kernel under a dense-only reading is
    refused at parse time: one line naming ``reading.estimate``, exit 2 (not an internal
    error after the rally started)."""
    p = tmp_path / "big.toml"
    p.write_text(f'name = "big"\ncollisions = 2\nhorizon = 80\n[reading]\nestimate = '
                 f'"{estimate}"\n')
    code, out, err = run_main("rally", str(p))
    assert code == 2 and "reading.estimate" in err and len(err.strip().splitlines()) == 1
    p.write_text(p.read_text() + "[coordination]\nenabled = false\n")
    assert run_main("rally", str(p))[0] == 0  # without coordination the reading is unused
