"""Rally simulator (paper §V-C): invariants of the timeline, eqs. (7)-(8) at each hit."""

import numpy as np
import pytest
from helpers import idle_exit_config

from bimanual.rally.scenarios import load_scenario
from bimanual.rally.simulator import PaddleConfig, RallyConfig, simulate_rallies, simulate_rally


@pytest.fixture(scope="module")
def strong():
    return simulate_rally(load_scenario("strong-coordination"), collisions=12)


def test_sides_alternate_and_start_toward(strong):
    sides = [c.side for c in strong.collisions]
    assert sides[0] == "right"
    assert all(a != b for a, b in zip(sides, sides[1:], strict=False))


def test_hit_adds_paddle_velocity_and_flight_is_n_steps(strong):
    n = strong.config.horizon
    for c, nxt in zip(strong.collisions, strong.collisions[1:], strict=False):
        # eq. (7): vertical velocity gains the paddle velocity
        assert c.ball_velocity_out == pytest.approx(c.ball_velocity_in + c.paddle_velocity)
        assert nxt.ball_velocity_in == pytest.approx(c.ball_velocity_out)
        # eq. (8) then N-1 flight steps: next collision is N steps of the new velocity away
        assert nxt.ball_position == pytest.approx(c.ball_position + n * c.ball_velocity_out)


def test_errors_within_margin_and_movement_definition(strong):
    traj = strong.trajectory
    n = strong.config.horizon
    for c in strong.collisions:
        assert abs(c.error) <= strong.config.margin * (1 + 1e-9)
        seg = slice((c.index - 1) * n, c.index * n)
        pos = traj[c.side][seg]
        # Δx_p[i] = x_p[N_i] - x_p[N_{i-1}+1] (Fig. 6 caption)
        assert c.paddle_movement == pytest.approx(pos[-1] - pos[0])
        # the paddle meets the ball at the collision step
        assert traj["ball_y"][seg][-1] - pos[-1] == pytest.approx(c.error)


def test_idle_paddle_coasts(strong):
    # the non-receiving paddle has no input: its velocity decays geometrically
    n = strong.config.horizon
    cfg = strong.config
    c = strong.collisions[3]
    other = "left" if c.side == "right" else "right"
    pos = strong.trajectory[other][(c.index - 1) * n: c.index * n]
    d = cfg.paddle(other).damping
    v = np.diff(pos)
    drift = -np.expm1(-d) / d if d > 0 else 1.0
    vel = v / drift
    assert np.allclose(vel[1:], vel[:-1] * np.exp(-d), atol=1e-12)


def test_lockstep_batch_equals_single_runs():
    cfgs = [load_scenario(n) for n in ("weak-coordination", "high-asymmetry")]
    batch = simulate_rallies(cfgs, collisions=6)
    for cfg, b in zip(cfgs, batch, strict=True):
        s = simulate_rally(cfg, collisions=6)
        assert np.allclose(s.series("attention_cost"), b.series("attention_cost"), rtol=1e-7,
                           atol=1e-9)


def test_out_of_reach_ends_infeasible_with_reason():
    cfg = RallyConfig(name="tiny-bound", collisions=5, max_attention=1e-3, coordination=False,
                      ball_position=0.5, ball_velocity=0.05, left=PaddleConfig(),
                      right=PaddleConfig())
    res = simulate_rally(cfg)
    assert res.ended == "infeasible"
    assert "out of reach" in res.message
    assert len(res.collisions) == 1


def test_a_collision_answers_for_its_flight_steps_only():
    """The end rule (simulator.outside_workspace): the idle paddle's state at N + 1 is step 1
    of the next flight, so the first collision is made and the second, whose plan starts
    there, ends the rally."""
    cfg = idle_exit_config()
    res = simulate_rally(cfg)
    n, lim = cfg.horizon, cfg.workspace_limit
    assert [c.status for c in res.collisions] == ["optimal", "out_of_workspace"]
    assert res.ended == "out_of_workspace" and res.survived == 1
    assert "collision 2 (left)" in res.message
    traj = res.trajectory  # the first flight's block: both paddles inside at t = 1..N
    assert traj["left"].size == n and np.abs(traj["left"]).max() <= lim
    assert np.abs(traj["right"]).max() <= lim


def test_ball_toward_left_mirrors():
    cfg = load_scenario("strong-coordination")
    from dataclasses import replace

    # the paddles swapped too (equal hands): the left one receives from where the right did
    res = simulate_rally(replace(cfg, toward="left", left=cfg.right, right=cfg.left),
                         collisions=4)
    assert [c.side for c in res.collisions] == ["left", "right", "left", "right"]
    assert res.ended == "completed"


def test_bad_config_raises():
    with pytest.raises(ValueError, match="collisions"):
        RallyConfig(collisions=0)
    with pytest.raises(ValueError, match="toward"):
        RallyConfig(toward="up")
