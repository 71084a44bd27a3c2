"""The paper's readings as scenario options (docs/reading-notes.md, notes 3 and 6), each
against an independent evaluation: the constrained and signed estimates of eq. (24) against
IPOPT with the reading written out as constraints (``bench.reference.ipopt_reading_solve``)
and a direct evaluation of the objective; the idle paddle (coast / hold) against
hand-computed paddle states; the workspace limit against the unlimited rally's trajectory;
the scenario keys (one-line errors, exit 2) and the sweep keys."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from helpers import hand_chosen

from bimanual.attention import (
    Coordination,
    SolverOptions,
    TrackingTask,
    coordination_terms,
    solve_attention,
)
from bimanual.rally.scenarios import ScenarioError, load_scenario, parse_scenario
from bimanual.rally.simulator import simulate_rallies, simulate_rally


def _raw(task: TrackingTask, coord: Coordination, qv: float) -> float:
    """The raw estimate of eq. (20) at ``q_vR[N] = qv``, written out from the scalars."""
    t = coordination_terms(task, coord)
    mu = qv / (t.gamma_right + qv)
    return t.gamma_left * (abs(t.alpha + t.beta * mu) / t.margin - 1.0)


def _random_pair(rng: np.random.Generator, **task_changes) -> tuple[TrackingTask, Coordination]:
    task = TrackingTask(horizon=10, damping=float(rng.uniform(0.5, 2.5)), margin=0.03,
                        paddle_position=float(rng.uniform(-0.5, 0.5)),
                        paddle_velocity=float(rng.uniform(-0.05, 0.05)),
                        ball_position=float(rng.uniform(-0.5, 0.5)),
                        ball_velocity=float(rng.uniform(-0.08, 0.08)), attention_dims=4,
                        **task_changes)
    coord = Coordination(damping=float(rng.uniform(0.5, 2.5)), control_penalty=1.0,
                         position=float(rng.choice([-1, 1]) * rng.uniform(0.3, 1.0)),
                         margin=float(rng.choice([0.01, 0.03, 0.1])),
                         centering=float(rng.choice([0.73, 0.55, 0.3])))
    return task, coord


# ---------------------------------------------------------------- the estimate (eq. 24)


@pytest.mark.parametrize("estimate", ["constrained", "signed"])
def test_estimate_readings_match_ipopt(estimate):
    """Random tasks with centering (so that the constrained reading's upper branch
    ``q_v >= q2`` exists for some): the method's optimum equals IPOPT's with the reading
    written out (both sides of z_pL, ``raw >= 0`` as a constraint for "constrained")."""
    pytest.importorskip("casadi")
    from bimanual.bench.reference import ipopt_reading_solve

    rng = np.random.default_rng(11)
    upper = 0
    # the last pair: the ball would pass 5 mm from the opposing paddle without coordination
    # (|alpha| < eps_c), so only the upper piece q_v >= q2 (crossing to the other side) is left
    close = (TrackingTask(horizon=10, damping=1.5, margin=0.03, paddle_position=0.6,
                          ball_position=0.805, ball_velocity=0.0, attention_dims=4),
             Coordination(damping=1.5, control_penalty=1.0, position=0.8, margin=0.03,
                          centering=0.3))
    for i in range(7):
        task, c = _random_pair(rng) if i < 6 else close
        c = replace(c, estimate=estimate)
        res = solve_attention(task, c)
        ref = ipopt_reading_solve(task, c, estimate, n_random=3)
        assert ref["status"] == res.status.label == "optimal", (task, c, res.message)
        assert res.objective == pytest.approx(ref["objective"], rel=1e-6, abs=1e-9)
        assert abs(res.error) <= task.margin * (1 + 1e-7)
        raw = _raw(task, c, res.velocity_attention)
        # the objective evaluated directly: q_p^T q_p + q_v^2 + q_hat^2
        direct = res.cost + res.velocity_attention**2 + (
            raw if estimate == "signed" else max(raw, 0.0))**2
        assert res.objective == pytest.approx(direct, rel=1e-10, abs=1e-12)
        if estimate == "constrained":
            assert raw >= -1e-9 * max(1.0, abs(raw))  # the constraint of eq. (24)
            assert res.estimated_next_attention == pytest.approx(max(raw, 0.0), abs=1e-9)
            t = coordination_terms(task, c)
            mu = res.velocity_attention / (t.gamma_right + res.velocity_attention)
            # the upper piece: z_pL has changed sign on the way from mu = 0
            upper += (t.alpha + t.beta * mu) * t.alpha < 0
        else:
            assert res.estimated_next_attention == pytest.approx(raw, rel=1e-9, abs=1e-12)
    if estimate == "constrained":
        assert upper >= 1  # the reparametrised branch q_v = q2 + s was exercised


def test_constrained_without_admissible_qv_is_infeasible_with_reason():
    """With c = 1 the predicted miss is z_pL = (1 - mu) alpha: when |alpha| < eps_c no q_v
    gives q_hat >= 0, so the constrained reading has no feasible plan (reading note 3),
    while the clamped one plans at zero estimate."""
    pytest.importorskip("casadi")
    from bimanual.bench.reference import ipopt_reading_solve

    task = TrackingTask(horizon=10, damping=1.5, margin=0.03, paddle_position=0.1,
                        ball_position=0.0, ball_velocity=0.02, attention_dims=4)
    c = Coordination(damping=1.5, control_penalty=1.0, position=0.35, margin=0.05)
    t = coordination_terms(task, c)
    assert abs(t.alpha) < t.margin
    res = solve_attention(task, replace(c, estimate="constrained"))
    assert res.status.label == "infeasible"
    assert "constrained reading" in res.message and "eps_c" in res.message
    assert ipopt_reading_solve(task, c, "constrained")["status"] == "infeasible"
    clamped = solve_attention(task, c)
    assert clamped.status.label == "optimal" and clamped.estimated_next_attention == 0.0


def test_clamped_is_the_default_and_unchanged():
    rng = np.random.default_rng(3)
    task, c = _random_pair(rng)
    assert c.estimate == "clamped"
    one_path = SolverOptions(backend="compiled")  # bit for bit: not Python, then compiled
    a = solve_attention(task, c, one_path)
    b = solve_attention(task, replace(c, estimate="clamped"), one_path)
    assert a.objective == b.objective and np.array_equal(a.attention, b.attention)
    with pytest.raises(ValueError, match="coordination.estimate"):
        Coordination(1.0, 1.0, 0.0, estimate="literal")


# ---------------------------------------------------------------- the idle paddle


def _base(**changes):
    cfg = load_scenario("strong-coordination")
    return replace(cfg, collisions=4, **changes)


@pytest.mark.parametrize("idle", ["coast", "hold"])
def test_idle_paddle_states_by_hand(idle):
    """The idle paddle during each flight: coast = x_v(t) = e^{-δt} v, x_p(t) = p +
    (1 - e^{-δt})/δ v from its state after its own hit; hold = at rest where it hit."""
    cfg = _base(idle_paddle=idle, left=replace(load_scenario("strong-coordination").left,
                                               position=0.05, velocity=0.02))
    res = simulate_rally(cfg)
    assert res.ended == "completed"
    n = cfg.horizon
    traj = res.trajectory
    for i, rec in enumerate(res.collisions):
        idle_side = "left" if rec.side == "right" else "right"
        xs = traj[idle_side][i * n:(i + 1) * n]  # t = 1..N of flight i
        if i == 0:  # the configured initial state of the left paddle
            p0, v0 = 0.05, 0.02
        else:  # the idle paddle hit the ball at the end of flight i - 1
            prev = res.collisions[i - 1]
            p0 = traj[idle_side][i * n - 1]  # its x_p[N] at that hit
            v0 = prev.paddle_velocity
        d = cfg.paddle(idle_side).damping
        t = np.arange(n) + (0 if i == 0 else 1)  # steps since the state (p0, v0)
        if idle == "coast":
            want = p0 + (1 - np.exp(-d * t)) / d * v0
        else:
            want = np.full(n, p0)
        np.testing.assert_allclose(xs, want, rtol=1e-12, atol=1e-13)


def test_hold_and_coast_differ():
    a = simulate_rally(_base(idle_paddle="coast"))
    b = simulate_rally(_base(idle_paddle="hold"))
    assert a.series("attention_cost")[1:].tolist() != b.series("attention_cost")[1:].tolist()


# ---------------------------------------------------------------- the workspace limit


def test_workspace_limit_ends_the_rally_at_the_right_collision():
    # the hand-chosen weak rally: its reach grows from collision 7 to 8 (built around it)
    free = simulate_rally(replace(hand_chosen("weak-coordination"), collisions=20))
    n = free.config.horizon
    t = free.trajectory
    # per flight: both paddles over t = 1..N, and the idle one at t = N + 1 too (its state
    # at t = 1 of the next flight, which the coasting covers)
    reach = []
    for i, rec in enumerate(free.collisions[:-1]):
        idle = "left" if rec.side == "right" else "right"
        reach.append(max(np.abs(t["left"][i * n:(i + 1) * n]).max(),
                         np.abs(t["right"][i * n:(i + 1) * n]).max(),
                         abs(t[idle][(i + 1) * n])))
    limit = 0.5 * (reach[6] + reach[7]) if reach[7] > reach[6] else None
    assert limit is not None  # weak coordination drifts: the reach grows
    first = next(i for i, r in enumerate(reach) if r > limit)
    res = simulate_rally(replace(free.config, workspace_limit=limit))
    assert res.ended == "out_of_workspace"
    assert len(res.collisions) == first + 1
    assert res.collisions[-1].status == "out_of_workspace"
    assert "outside the workspace" in res.message and f"collision {first + 1}" in res.message
    for a, b in zip(res.collisions[:first], free.collisions, strict=False):
        assert a.attention_cost == b.attention_cost and a.error == b.error
    assert res.survived == first
    # the idle paddle counts too: a limit below its starting position ends collision 1
    far = replace(free.config, left=replace(free.config.left, position=0.3),
                  ball_position=0.0, ball_velocity=0.0, workspace_limit=0.25)
    r1 = simulate_rally(far)
    assert r1.ended == "out_of_workspace" and len(r1.collisions) == 1
    assert "left (idle) paddle" in r1.message


def test_readings_in_one_lockstep_batch_equal_single_runs():
    cfgs = [_base(estimate=e, idle_paddle=h, workspace_limit=w, name=f"{e}-{h}-{w}")
            for e in ("clamped", "signed", "constrained") for h in ("coast", "hold")
            for w in (None, 0.7)]
    batch = simulate_rallies(cfgs)
    for cfg, r in zip(cfgs, batch, strict=True):
        one = simulate_rally(cfg)
        assert one.ended == r.ended
        assert one.series("attention_cost").tolist() == r.series("attention_cost").tolist()


# ---------------------------------------------------------------- scenario keys and sweeps


GOOD = """
name = "mine"
collisions = 3
[coordination]
margin = 0.03
[reading]
estimate = "signed"
idle_paddle = "hold"
[workspace]
limit = 1.5
"""


def test_reading_keys_parse():
    import tomllib

    cfg = parse_scenario(tomllib.loads(GOOD))
    assert (cfg.estimate, cfg.idle_paddle, cfg.workspace_limit) == ("signed", "hold", 1.5)
    default = parse_scenario({"name": "x"})
    assert (default.estimate, default.idle_paddle, default.workspace_limit) == (
        "clamped", "coast", None)


@pytest.mark.parametrize("edit, key", [
    (('estimate = "signed"', 'estimate = "literal"'), "reading.estimate"),
    (('idle_paddle = "hold"', 'idle_paddle = 3'), "reading.idle_paddle"),
    (("limit = 1.5", "limit = -1.0"), "workspace.limit"),
    (("limit = 1.5", "limit = inf"), "workspace.limit"),
    (('idle_paddle = "hold"', 'idle_paddle = "hold"\nflight = 3'), "reading.flight"),
])
def test_bad_reading_is_named_exit_2(tmp_path, edit, key):
    p = tmp_path / "bad.toml"
    p.write_text(GOOD.replace(*edit))
    with pytest.raises(ScenarioError, match=f"'{key}'"):
        load_scenario(str(p))
    run = subprocess.run([sys.executable, "-m", "bimanual.cli", "rally", str(p)],
                         capture_output=True, text=True)
    assert run.returncode == 2, run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and key in run.stderr
    assert "Traceback" not in run.stderr


def test_readings_are_sweep_keys():
    from bimanual.sweeps import parse_sweep

    spec = parse_sweep({"base": "strong-coordination", "collisions": 2,
                        "grid": {"reading.estimate": ["clamped", "constrained", "signed"],
                                 "reading.idle_paddle": ["coast", "hold"],
                                 "workspace.limit": [0.5, 2.0]}}, "s.toml")
    cfgs = spec.configs()
    assert len(cfgs) == 12
    assert {(c.estimate, c.idle_paddle, c.workspace_limit) for c in cfgs} == {
        (e, h, w) for e in ("clamped", "constrained", "signed") for h in ("coast", "hold")
        for w in (0.5, 2.0)}
    from bimanual.sweeps import SweepError

    with pytest.raises(SweepError, match="reading.estimate"):
        parse_sweep({"base": "strong-coordination",
                     "grid": {"reading.estimate": ["clamped", "both"]}}, "s.toml").validated()
    assert math.isfinite(cfgs[0].workspace_limit)
