"""The Gymnasium environment bimanual/Pong-v0 and the two-layer policy (bimanual.envs)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import hand_chosen

gym = pytest.importorskip("gymnasium")

import bimanual.envs  # noqa: E402  (registers bimanual/Pong-v0)
from bimanual.envs import OBSERVATION_NAMES, PongEnv, TwoLayerPolicy  # noqa: E402
from bimanual.model.dynamics import paddle_matrices  # noqa: E402
from bimanual.rally.scenarios import load_scenario  # noqa: E402
from bimanual.rally.simulator import simulate_rally  # noqa: E402

ID = bimanual.envs.ENV_ID


def run_episode(env, policy):
    """Roll one episode; returns summed info costs, hits, the last info and the steps."""
    obs, info = env.reset(seed=0)
    policy.reset()
    att = ctl = 0.0
    hits = steps = 0
    while True:
        obs, _r, term, trunc, info = env.step(policy(obs, info))
        steps += 1
        att += info["attention_cost"]
        ctl += info["control_cost"]
        hits += info["event"] == "hit"
        if term or trunc:
            return att, ctl, hits, info, steps, term, trunc


# check_env's advice on unbounded observations and non-normalised actions (documented choices)
@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum) value")
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
@pytest.mark.parametrize("mode", ["control", "attention"])
def test_check_env_passes(mode):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ID, scenario="strong-coordination", action_mode=mode)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == (len(OBSERVATION_NAMES),)
    assert env.action_space.shape == ((2,) if mode == "control" else (10,))


@pytest.mark.parametrize("name", ["strong-coordination", "weak-coordination", "high-asymmetry",
                                  "low-centering"])
@pytest.mark.parametrize("mode", ["attention", "control"])
def test_two_layer_policy_equals_simulate_rally(name, mode):
    cfg = load_scenario(name)
    rally = simulate_rally(cfg)
    # the calibrated first flights need inputs up to about 2.7 m/step², above the default
    # action bound 1 (docs/environment.md): a large bound, as for no-coordination below
    env = gym.make(ID, scenario=name, action_mode=mode, max_input=1e4)
    policy = TwoLayerPolicy(env)
    att, ctl, hits, info, steps, term, trunc = run_episode(env, policy)
    tot = rally.totals()
    assert rally.ended == "completed" and hits == len(rally.collisions) == cfg.collisions
    assert trunc and not term and info["event"] == "hit"
    assert steps == (cfg.collisions * cfg.horizon if mode == "control" else cfg.collisions)
    if mode == "control":  # no attention is allocated by the env; the policy's plans hold it
        assert att == 0.0
        att = sum(p.cost for p in policy.plans)
    assert att == pytest.approx(tot["attention"], rel=1e-9, abs=1e-6)
    assert ctl == pytest.approx(tot["control"], rel=1e-9, abs=1e-6)
    # per collision, too
    planned = np.array([p.cost for p in policy.plans])
    np.testing.assert_allclose(planned, rally.series("attention_cost"), rtol=1e-8, atol=1e-9)


def test_uncoordinated_rally_prefix_matches():
    """No coordination (eq. 10, q_v[N] = 0), first 8 collisions in both modes."""
    cfg = load_scenario("no-coordination")
    tot = simulate_rally(cfg, collisions=8).totals()
    for mode in ("attention", "control"):
        env = gym.make(ID, scenario=cfg, action_mode=mode, collisions=8, max_input=1e4)
        policy = TwoLayerPolicy(env)
        att, ctl, hits, *_ = run_episode(env, policy)
        att = sum(p.cost for p in policy.plans)
        assert hits == 8
        assert att == pytest.approx(tot["attention"], rel=1e-9)
        assert ctl == pytest.approx(tot["control"], rel=1e-9)


def test_control_mode_dynamics_by_hand():
    """One flight of zero inputs: eq. (1) per paddle, each from its own state, the ball's
    straight line (eq. 5), then the miss at t = N (the coasting paddles do not reach the
    ball)."""
    env = PongEnv("strong-coordination", action_mode="control")
    obs, info = env.reset()
    cfg = env.config
    assert info["t"] == 1 and info["receiving"] == "right"
    assert obs[0] == cfg.ball_position and obs[1] == cfg.ball_velocity
    a_l, _ = paddle_matrices(cfg.left.damping)
    a_r, _ = paddle_matrices(cfg.right.damping)
    x_l = np.array([cfg.left.velocity, cfg.left.position])
    x_r = np.array([cfg.right.velocity, cfg.right.position])
    u = np.array([0.02, -0.01])
    obs, r, term, trunc, info = env.step(u)
    # both paddles get their input: x[2] = A x[1] + B u (obs[4:6] left, obs[6:8] right)
    np.testing.assert_allclose(obs[4:6], a_l @ x_l + np.array([u[0], 0.0]))
    np.testing.assert_allclose(obs[6:8], a_r @ x_r + np.array([u[1], 0.0]))
    assert info["control_cost"] == pytest.approx(cfg.left.control_penalty * 4e-4
                                                 + cfg.right.control_penalty * 1e-4)
    assert r == pytest.approx(-env.control_weight * info["control_cost"])
    assert obs[0] == pytest.approx(cfg.ball_position + cfg.ball_velocity)
    assert obs[2] == pytest.approx(2 / cfg.horizon)  # ball_x = t / N towards the right
    for _ in range(cfg.horizon - 2):
        obs, r, term, trunc, info = env.step(np.zeros(2))
        assert not term
    assert info["t"] == cfg.horizon
    obs, r, term, trunc, info = env.step(np.zeros(2))
    assert term and not trunc and info["event"] == "miss"
    assert abs(info["error"]) > cfg.margin and r == 0.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


def test_attention_mode_zero_attention_misses_and_large_attention_hits():
    # q_p[N] = 50 is enough for the first hit from the hand-chosen start (ball 0.2 m, paddles
    # at rest at 0), the state this test was written for
    env = PongEnv(hand_chosen("strong-coordination"), action_mode="attention")
    env.reset()
    _, r, term, _, info = env.step(np.zeros(env.horizon))
    assert term and info["event"] == "miss" and info["attention_cost"] == 0.0
    assert info["control_cost"] == 0.0  # q = 0: no input (eq. 9)
    env.reset()
    q = np.zeros(env.horizon)
    q[-2] = 50.0  # q_p[N] only
    _, r, term, _, info = env.step(q)
    assert not term and info["event"] == "hit" and abs(info["error"]) <= env.config.margin
    assert info["attention_cost"] == 2500.0
    assert r == pytest.approx(1.0 - env.attention_weight * 2500.0
                              - env.control_weight * info["control_cost"])


def test_workspace_terminates_and_budget_truncates():
    env = PongEnv("strong-coordination", action_mode="control", workspace=0.05)
    env.reset()
    for _ in range(20):
        _, _, term, trunc, info = env.step(np.array([0.5, 0.0]))
        if term:
            break
    assert term and info["event"] == "out_of_workspace"
    env = gym.make(ID, scenario="strong-coordination", action_mode="attention", collisions=3)
    policy = TwoLayerPolicy(env)
    *_, info, steps, term, trunc = run_episode(env, policy)
    assert steps == 3 and trunc and not term


def test_bad_arguments():
    with pytest.raises(ValueError, match="action_mode"):
        PongEnv(action_mode="torque")
    with pytest.raises(ValueError, match="collisions"):
        PongEnv(collisions=0)
    with pytest.raises(ValueError, match="workspace"):
        PongEnv(workspace=-1.0)
    with pytest.raises(ValueError, match="finite"):
        env = PongEnv()
        env.reset()
        env.step(np.array([math.nan, 0.0]))
    with pytest.raises(TypeError, match="PongEnv"):
        TwoLayerPolicy(gym.make("CartPole-v1"))


def test_vector_env_matches_single_envs():
    venv = gym.make_vec(ID, num_envs=3, vectorization_mode="sync",
                        scenario="strong-coordination", action_mode="attention",
                        initial_noise=0.01)
    obs, infos = venv.reset(seed=7)
    singles = [gym.make(ID, scenario="strong-coordination", action_mode="attention",
                        initial_noise=0.01) for _ in range(3)]
    ref = [s.reset(seed=7 + i)[0] for i, s in enumerate(singles)]  # SyncVectorEnv seeds +i
    np.testing.assert_array_equal(obs, np.stack(ref))
    assert not np.allclose(obs[0], obs[1])  # the noise is per environment
    q = np.zeros((3, 10))
    q[:, -2] = 80.0
    obs2, rew, term, trunc, infos = venv.step(q)
    for i, s in enumerate(singles):
        o, r, *_ = s.step(q[i])
        np.testing.assert_allclose(obs2[i], o)
        assert rew[i] == pytest.approx(r)
    assert infos["control_cost"].shape == (3,)
    venv.close()
