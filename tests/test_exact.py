"""Exact coordination (``reading.estimate = "exact"``, issue 13): the plan of eq. (24) charged
the opposing paddle's optimal tracking attention ``J*_L`` instead of ``q_hat^2``.

Independent checks: the whole solve against a brute-force nested solve (outer 1-D search
over ``q_vR[N]``, inner SLSQP, ``J*_L`` by SLSQP on the next flight written from the task
fields, ``bench.reference``); with one free step the exact charge against the paper's closed
form (20), which it must then equal; ``J*_L`` at every knot against that closed form, an
upper bound (the one-step plan is feasible for the k-step problem). Against the library's own
tracking solver (verified against IPOPT elsewhere): the envelope slopes against central
differences, the tabulated curve between its knots. Batches, mixed readings, rallies and the
scenario key against the single path."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import run_main

from bimanual._codes import COORD_SIZE, EXACT_KNOTS, TASK_COLUMNS
from bimanual.attention import Coordination, TrackingTask, solve_attention, solve_tracking
from bimanual.attention import exact as ex
from bimanual.attention.batch import (
    CoordinationArrays,
    TaskArrays,
    exact_opposing,
    solve_arrays,
)
from bimanual.bench.reference import nested_exact_solve, next_flight_task
from bimanual.bench.reference import random_coordinated_pair as _pair
from bimanual.rally.scenarios import load_scenario, parse_scenario, scenario_text
from bimanual.rally.simulator import simulate_rally
from bimanual.results import Status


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
        curve = twin.twins["objective"].charge(qv, coord_vec)[0]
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
    from bimanual.sweeps import parse_sweep
    from bimanual.sweeps.runner import _run_chunk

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


def test_one_free_step_gives_the_papers_closed_form():
    """With ``attention_dims = 1`` the next flight's optimum is the one-step closed form, so
    the exact reading must reproduce the clamped one (eq. 20): the cubic Hermite curve is
    exact on the piecewise quadratic ``q_hat^2`` because the dead-band edges are knots.
    Random tasks, also with no attention bound and zero damping."""
    rng = np.random.default_rng(17)
    for i in range(8):
        task, coord = _pair(rng)
        task = replace(task, attention_dims=1, max_attention=None if i % 2 else 1e4,
                       damping=0.0 if i % 4 == 1 else task.damping)
        if i % 4 == 3:
            coord = replace(coord, damping=0.0)
        a = solve_attention(task, coord)
        b = solve_attention(task, replace(coord, estimate="clamped"))
        assert a.status is Status.OPTIMAL and b.status is Status.OPTIMAL
        assert a.objective == pytest.approx(b.objective, rel=1e-7, abs=1e-12)
        assert a.estimated_next_attention == pytest.approx(b.estimated_next_attention,
                                                           rel=1e-5, abs=1e-7)


def _one_step_bound(n: int, cols: np.ndarray, opp: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """``q_hat^2`` (clamped, eq. 20) at the knots ``mu``, written out from the task columns:
    the one-step plan of the next flight, an upper bound of ``J*_L``."""
    y_n = cols[:, 6] + (n - 1) * cols[:, 7]
    v_o = np.exp(-cols[:, 0] * (n - 1)) * cols[:, 4]
    v_d = (opp[:, 4] * opp[:, 2] - y_n) / n - cols[:, 7]
    j = np.arange(n - 1)
    d = opp[:, 0][:, None]
    drift = np.where(d > 0, -np.expm1(-d * j) / np.where(d > 0, d, 1.0), j)
    gamma_l = opp[:, 1] / np.einsum("bj,bj->b", drift, drift)
    v = v_o[:, None] + mu * (v_d - v_o)[:, None]
    z = y_n[:, None] + n * (cols[:, 7][:, None] + v) - opp[:, 2][:, None]
    return np.maximum(0.0, gamma_l[:, None] * (np.abs(z) / opp[:, 3][:, None] - 1.0)) ** 2


@pytest.mark.parametrize("k", [9, 4])
def test_table_never_exceeds_the_one_step_plan_at_low_damping(k):
    """``J*_L <= q_hat^2`` at every knot: the one-step plan is feasible for the k-step
    problem. Low opposing damping, where a paddle that overshoots the ball splits the next
    flight's feasible set into two components along a ray (the start rule must enter the
    first one; before that fix about 9 % of these tasks broke the bound, by up to 1e4x)."""
    rng = np.random.default_rng(6)
    b, n = 300, 10
    cols = np.column_stack([rng.uniform(0.8, 2.5, b), np.ones(b), np.full(b, 0.03),
                            np.full(b, 1e4), rng.uniform(-0.03, 0.03, b),
                            rng.uniform(-0.3, 0.3, b), rng.uniform(-0.4, 0.4, b),
                            rng.uniform(-0.06, 0.06, b)])
    opp = np.column_stack([rng.uniform(0.0, 0.8, b), np.ones(b), rng.uniform(-0.5, 0.5, b),
                           rng.choice([0.01, 0.03, 0.1], b), rng.choice([1.0, 0.73], b),
                           np.full(b, 3.0)])
    tab = exact_opposing(n, k, cols, opp)[:, COORD_SIZE:]
    kn = int(tab[0, 0])
    mu, value = tab[:, 1:1 + kn], tab[:, 1 + kn:1 + 2 * kn]
    bound = _one_step_bound(n, cols, opp, mu)
    excess = value - bound * (1 + 1e-6) - 1e-10
    assert (excess <= 0).all(), f"{int((excess > 0).any(axis=1).sum())} tasks above the bound"
    assert (value < bound * (1 - 1e-3)).any()  # k > 1 steps do beat the one-step plan


def test_overshooting_paddle_tracking_optimum_is_global():
    """A tracking task (found by the cold review) where a paddle with little damping
    overshoots the ball along the start rule's grid: the optimum is on the near side
    (``E = -ε``) at a cost of 5.0e-8 (SLSQP and IPOPT), not the far side's 0.082."""
    from bimanual.bench.reference import slsqp_solve

    t = TrackingTask(horizon=12, damping=0.088847, control_penalty=0.433367, margin=0.01,
                     paddle_position=-0.23129, paddle_velocity=0.0, ball_position=-0.836741,
                     ball_velocity=0.052061, attention_dims=6)
    ours = solve_tracking(t)
    ref = slsqp_solve(t)
    assert ours.status is Status.OPTIMAL and ref["status"] == "optimal"
    assert ours.error == pytest.approx(-0.01, rel=1e-6)
    assert ours.cost == pytest.approx(ref["cost"], rel=1e-3)


def _hermite(mu, value, slope, x):
    """The cubic Hermite curve through ``(mu, value, slope)`` at ``x`` (NumPy, for checks)."""
    j = np.clip(np.searchsorted(mu, x, side="right") - 1, 0, mu.size - 2)
    h = mu[j + 1] - mu[j]
    t = (x - mu[j]) / h
    return ((2 * t**3 - 3 * t**2 + 1) * value[j] + (t**3 - 2 * t**2 + t) * h * slope[j]
            + (3 * t**2 - 2 * t**3) * value[j + 1] + (t**3 - t**2) * h * slope[j + 1])


def test_monotone_slopes_keep_resolved_data_and_repair_a_merged_edge():
    # resolved data of a monotone function (a dead band, then quadratic growth): unchanged
    mu = np.linspace(0.0, 1.0, 33)[None, :]
    val = np.maximum(mu - 0.25, 0.0) ** 2 * 5.0
    slope = 10.0 * np.maximum(mu - 0.25, 0.0)
    np.testing.assert_array_equal(ex.monotone_slopes(mu, val, slope), slope)
    # a miss just beyond ε_c at μ = 0 whose band edge fell within rounding of 0: the envelope
    # slope belongs to an interval far narrower than the first one; as given the curve
    # falls below 0, with the limited slopes it is monotone, >= 0 and C¹
    val = np.zeros((1, 33))
    val[0, 0] = 2.5e-28
    slope = np.zeros((1, 33))
    slope[0, 0] = -4.6e-14
    assert _hermite(mu[0], val[0], slope[0], np.array([0.005]))[0] < 0.0
    lim = ex.monotone_slopes(mu, val, slope)[0]
    x = np.linspace(0.0, 1.0, 20001)
    y = _hermite(mu[0], val[0], lim, x)
    assert (y >= 0.0).all() and (np.diff(y) <= 0.0).all()


# rally tasks of strong coordination with ε_c = ε whose miss lies just beyond the margin: the
# next flight's band edge is at μ ≈ 5e-10 (first) and within rounding of 0 (second)
_NEAR_EDGE = [
    ([3.8772094549751706, 1.0, 0.03, -0.031651824583296115, 8.93631359471337e-30,
      -0.001651824547064865, -7.926093942556154e-13, 10000.0], 0.02834817545237049),
    ([3.8772094549751706, 1.0, 0.03, 0.2554506799466292, 3.355369811554842e-34,
      0.2854506799466305, -2.6347669097948796e-17, 10000.0], 0.31545067994663034),
]


@pytest.mark.parametrize("cols, position", _NEAR_EDGE)
def test_a_band_edge_next_to_zero_is_certified(cols, position):
    d, r, eps, p1, v1, y1, vy, top = cols
    task = TrackingTask(horizon=10, attention_dims=4, damping=d, control_penalty=r,
                        margin=eps, paddle_position=p1, paddle_velocity=v1, ball_position=y1,
                        ball_velocity=vy, max_attention=top)
    coord = Coordination(damping=d, control_penalty=r, position=position, margin=eps,
                         estimate="exact")
    res = solve_attention(task, coord)
    assert res.status == Status.OPTIMAL
    assert abs(res.error) <= eps * (1 + 1e-9)
    # no dearer than a feasible point: the tracking optimum with q_v[N] = 0, charged J*_L at
    # μ = 0 (the next flight after a hit at the opposing velocity v_o, solved directly)
    bound = solve_tracking(task).cost + _true_next(task, coord, 0.0)
    assert res.objective <= bound * (1 + 1e-9) + 1e-300
