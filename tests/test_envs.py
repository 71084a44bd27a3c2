"""The Gymnasium environment bimanual/Pong-v0 and the two-layer policy (bimanual.envs)."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from helpers import hand_chosen

gym = pytest.importorskip("gymnasium")

import bimanual.envs  # noqa: E402  (registers bimanual/Pong-v0)
from bimanual.envs import OBSERVATION_NAMES, PongEnv, TwoLayerPolicy  # noqa: E402
from bimanual.model.dynamics import paddle_matrices  # noqa: E402
from bimanual.rally.simulator import simulate_rally  # noqa: E402
from bimanual.scenarios import load_scenario, scenario_names  # noqa: E402

ID = bimanual.envs.ENV_ID
MODES = ("attention", "control")
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "train_cma.py"


def run_episode(env, act, seed=0):
    """Roll one episode of ``act(obs, info)``: per-collision attention and control (summed
    over the steps of each collision), hits, return, the last info and the step count."""
    obs, info = env.reset(seed=seed)
    att: dict[int, float] = {}
    ctl: dict[int, float] = {}
    hits = steps = 0
    ret = 0.0
    while True:
        obs, reward, term, trunc, info = env.step(act(obs, info))
        assert env.observation_space.contains(obs)
        steps += 1
        ret += reward
        k = info["collision"]
        att[k] = att.get(k, 0.0) + info["attention_cost"]
        ctl[k] = ctl.get(k, 0.0) + info["control_cost"]
        hits += info["hit"]
        if term or trunc:
            keys = sorted(att)
            return {"attention": np.array([att[k] for k in keys]),
                    "control": np.array([ctl[k] for k in keys]), "hits": hits,
                    "return": ret, "info": info, "steps": steps, "terminated": term,
                    "truncated": trunc}


def no_warnings(fn, *args, **kwargs):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn(*args, **kwargs)
    assert [str(w.message) for w in caught] == []


# ---------------------------------------------------------------- checkers


@pytest.mark.parametrize("mode", MODES)
def test_gymnasium_check_env_passes_without_warnings(mode):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ID, scenario="strong-coordination", action_mode=mode)
    no_warnings(check_env, env.unwrapped)  # also makes the env in each render mode
    assert env.observation_space.dtype == np.float32
    assert env.action_space.dtype == np.float32
    assert np.all(np.isfinite(env.observation_space.low))
    assert np.all(np.isfinite(env.observation_space.high))
    assert env.observation_space.shape == (len(OBSERVATION_NAMES),)
    assert env.action_space.shape == ((2,) if mode == "control" else (10,))


@pytest.mark.parametrize("mode", MODES)
def test_stable_baselines3_check_env_passes_without_warnings(mode):
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    for render_mode in (None, "rgb_array"):
        env = gym.make(ID, scenario="strong-coordination", action_mode=mode,
                       render_mode=render_mode)
        no_warnings(sb3.check_env, env.unwrapped, warn=True)


# ---------------------------------------------------------------- the paper's policy


_NO_COORDINATION_FAILS = ("the shipped no-coordination rally leaves the 1 m workspace at "
                          "collision 14 (the paper's failing rally); this test compares "
                          "complete rallies")


def per_collision_close(got, want):
    """rtol 1e-9 per collision; costs below 1e-12 of the rally's largest are compared
    absolutely (the rounding of states of 1e-16 m dominates their relative error)."""
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * float(np.max(want)))


#: measured on the shipped (calibrated) set
_REPRODUCE_XFAIL = {
    ("attention", "no-coordination"): _NO_COORDINATION_FAILS,
    ("control", "no-coordination"): _NO_COORDINATION_FAILS}


@pytest.mark.parametrize(("mode", "name"), [
    pytest.param(m, n, marks=pytest.mark.xfail(strict=True, reason=_REPRODUCE_XFAIL[(m, n)]))
    if (m, n) in _REPRODUCE_XFAIL else (m, n) for m in MODES for n in scenario_names()])
def test_defaults_reproduce_simulate_rally(name, mode):
    """gym.make with the scenario only: TwoLayerPolicy plays simulate_rally's rally, the same
    hits and per-collision attention and control."""
    rally = simulate_rally(load_scenario(name))
    env = gym.make(ID, scenario=name, action_mode=mode)
    policy = TwoLayerPolicy(env)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no plan beyond the actuator bound
        ep = run_episode(env, policy)
    n = len(rally.collisions)
    assert rally.ended == "completed"
    assert ep["hits"] == rally.survived == n and ep["truncated"] and not ep["terminated"]
    assert ep["steps"] == (n * env.unwrapped.horizon if mode == "control" else n)
    planned = np.array([p.cost for p in policy.plans])
    if mode == "control":  # the env allocates no attention: the policy's plans hold it
        assert not ep["attention"].any()
    else:
        # the plan's q_p through the action encoding q = H (a + 1) / 2 and back
        np.testing.assert_allclose(ep["attention"], planned, rtol=1e-12,
                                   atol=1e-12 * float(np.max(planned)))
    per_collision_close(planned, rally.series("attention_cost"))
    per_collision_close(ep["control"], rally.series("control_cost"))
    # the default reward is the negative of the paper's cost, with no penalty on a full rally
    # (in control mode the agent allocates no attention: the cost is the control cost)
    assert ep["return"] == pytest.approx(-(ep["attention"].sum() + ep["control"].sum()),
                                         rel=1e-12)


@pytest.mark.parametrize("estimate", ["clamped", "signed"])
def test_attention_mode_follows_the_readings(estimate):
    """The idle paddle held at rest (reading note 6) and the estimate reading: the policy
    plans as the rally does and the environment holds the idle paddle as the rally does."""
    cfg = dataclasses.replace(load_scenario("strong-coordination"), idle_paddle="hold",
                              estimate=estimate, collisions=12)
    rally = simulate_rally(cfg)
    env = gym.make(ID, scenario=cfg, action_mode="attention")
    policy = TwoLayerPolicy(env)
    ep = run_episode(env, policy)
    assert ep["hits"] == rally.survived == 12
    per_collision_close(np.array([p.cost for p in policy.plans]),
                        rally.series("attention_cost"))
    per_collision_close(ep["control"], rally.series("control_cost"))


@pytest.mark.parametrize("mode", MODES)
def test_actions_are_executed_in_the_precision_given(mode):
    """The policy's actions are float64 within the space's bounds, and the environment runs a
    float64 action unrounded (the paper's plans sit on the margin's edge, where rounding to
    float32 turns hits into misses; docs/environment.md)."""
    env = gym.make(ID, scenario="strong-coordination", action_mode=mode)
    policy = TwoLayerPolicy(env)
    obs, info = env.reset()
    a = policy(obs, info)
    assert a.dtype == np.float64 and np.all(np.abs(a) <= 1.0)
    assert not np.array_equal(a, a.astype(np.float32))  # not float32-representable
    _, _, _, _, info64 = env.step(a)
    env.reset()
    _, _, _, _, info32 = env.step(a.astype(np.float32))
    base = env.unwrapped
    if mode == "control":
        np.testing.assert_array_equal(info64["input"], base.max_input * a)
    else:  # the plan's own inputs (eq. 9), to rounding; the float32 action's differ more
        want = policy.plans[0].control
        err64 = np.max(np.abs(info64["input"] - want))
        err32 = np.max(np.abs(info32["input"] - want))
        assert err64 <= 1e-12 * np.max(np.abs(want)) < err32


def test_policy_warns_when_the_plan_exceeds_the_actuator_bound():
    # the shipped strong coordination's first plan asks about 0.42 m/step^2
    env = gym.make(ID, scenario="strong-coordination", action_mode="control", max_input=0.1)
    policy = TwoLayerPolicy(env)
    obs, info = env.reset()
    with pytest.warns(RuntimeWarning, match="max_input"):
        a = policy(obs, info)
    assert np.max(np.abs(a)) > 1.0  # the plan's input, encoded: beyond the space
    _, _, _, _, info = env.step(a)
    assert np.max(np.abs(info["input"])) == 0.1  # the environment limits it


# ---------------------------------------------------------------- reward


def test_reward_weights_and_penalty_options():
    env = PongEnv("strong-coordination", action_mode="attention", attention_weight=0.5,
                  control_weight=2.0, hit_reward=3.0)
    policy = TwoLayerPolicy(env)
    obs, info = env.reset()
    obs, r, *_, info = env.step(policy(obs, info))
    assert info["hit"] and info["penalty"] == 0.0
    assert r == pytest.approx(3.0 - 0.5 * info["attention_cost"] - 2.0 * info["control_cost"])
    # a miss forfeits the whole budget: penalty = miss_penalty * collisions not hit
    for penalty in (None, 0.0, 7.0):
        env = PongEnv("strong-coordination", action_mode="attention", miss_penalty=penalty)
        want = env.flight_cost_bound if penalty is None else penalty
        env.reset()
        _, r, term, _, info = env.step(-np.ones(env.horizon))  # no attention: a miss
        assert term and info["event"] == "miss" and not info["hit"]
        assert info["penalty"] == pytest.approx(want * env.collisions)
        assert r == pytest.approx(-info["penalty"])


@pytest.mark.parametrize("mode", MODES)
def test_flight_cost_bound_is_the_most_a_flight_can_cost(mode):
    """The bound is met by the saturating action (every attention entry at its bound, every
    input at the actuator bound) and not exceeded by random actions."""
    env = PongEnv(hand_chosen("strong-coordination"), action_mode=mode, miss_penalty=0.0,
                  collisions=3)
    n, bound = env.horizon, env.flight_cost_bound
    rng = np.random.default_rng(0)
    for act in (lambda: np.ones(env.action_space.shape),
                lambda: rng.uniform(-1, 1, env.action_space.shape)):
        env.reset(seed=1)
        cost = 0.0
        for _ in range(n if mode == "control" else 1):
            _, r, term, trunc, info = env.step(act())
            cost -= r
            if term or trunc:
                break
        assert 0.0 <= cost <= bound * (1 + 1e-12)
    # at the saturating action the attention part is met exactly
    if mode == "attention":
        env.reset()
        _, r, *_, info = env.step(np.ones(n))
        assert info["attention_cost"] == pytest.approx((n - 1) * env.attention_high ** 2)


@pytest.mark.parametrize("name", scenario_names())
def test_missing_is_worse_than_the_paper_on_every_shipped_scenario(name):
    """Stopping the two-layer controller's attention at collision k (a miss) returns less
    than its full rally, for every k, in attention mode: the forfeit penalty
    ``flight_cost_bound * (collisions not hit)`` exceeds what the remaining flights cost."""
    rally = simulate_rally(load_scenario(name))
    costs = rally.series("attention_cost") + rally.series("control_cost")
    env = PongEnv(name, action_mode="attention")
    assert costs.max() < env.flight_cost_bound
    full = -costs.sum()
    for k in sorted({1, 2, min(20, len(costs)), len(costs)}):  # within the rally
        policy = TwoLayerPolicy(env)

        def act(obs, info, policy=policy, k=k):
            a = policy(obs, info)
            return -np.ones_like(a) if info["hits"] + 1 >= k else a  # flight k on

        ep = run_episode(env, act)
        assert ep["terminated"] or k > 1  # the first ball (2.9 m up) needs attention
        if ep["terminated"]:  # the miss: at collision k, or later
            assert ep["hits"] >= k - 1 and ep["return"] < full
        else:  # zero attention from collision k on can still hit a settled rally
            assert ep["hits"] == len(costs)


# ---------------------------------------------------------------- spaces and dynamics


def test_observations_stay_within_the_bounds_at_the_worst_inputs():
    """Both inputs at +max_input at every step, no damping, and a margin that hits every
    ball: velocities and positions grow the fastest the dynamics allow (the bounds of
    PongEnv.observation_bounds); every observation of the episode lies in the space."""
    cfg = dataclasses.replace(load_scenario("strong-coordination"), margin=1e9,
                              collisions=5, workspace_limit=None)  # the dynamics' own bounds
    for damping in (0.0, 0.5):
        c = dataclasses.replace(cfg, left=dataclasses.replace(cfg.left, damping=damping),
                                right=dataclasses.replace(cfg.right, damping=damping))
        env = PongEnv(c, action_mode="control", initial_noise=0.3)
        ep = run_episode(env, lambda o, i: np.ones(2), seed=3)  # asserts obs in the space
        assert ep["hits"] == 5 and ep["truncated"]
        state = ep["info"]["state"]
        # the velocity bound is reached (no damping: T steps of +max_input add up)
        if damping == 0.0:
            assert state[4] == pytest.approx(c.left.velocity + 5 * c.horizon * env.max_input)


def test_control_mode_dynamics_by_hand():
    """One flight of inputs: eq. (1) per paddle from its own state, the ball's straight
    line (eq. 5), then a miss at t = N (the paddles do not reach the ball)."""
    env = PongEnv("strong-coordination", action_mode="control")
    obs, info = env.reset()
    cfg = env.config
    assert info["t"] == 1 and info["receiving"] == "right"
    s = info["state"]
    assert s[0] == cfg.ball_position and s[1] == cfg.ball_velocity
    np.testing.assert_array_equal(obs, s.astype(np.float32))
    a_l, _ = paddle_matrices(cfg.left.damping)
    a_r, _ = paddle_matrices(cfg.right.damping)
    x_l = np.array([cfg.left.velocity, cfg.left.position])
    x_r = np.array([cfg.right.velocity, cfg.right.position])
    u = np.array([0.2, 0.1])  # the right paddle starts at -0.998 m: push it inwards
    obs, r, term, trunc, info = env.step(env.control_action(u))
    s = info["state"]  # x[2] = A x[1] + B u (s[4:6] left, s[6:8] right)
    np.testing.assert_allclose(s[4:6], a_l @ x_l + np.array([u[0], 0.0]), rtol=1e-14)
    np.testing.assert_allclose(s[6:8], a_r @ x_r + np.array([u[1], 0.0]), rtol=1e-14)
    assert info["control_cost"] == pytest.approx(cfg.left.control_penalty * 0.04
                                                 + cfg.right.control_penalty * 0.01)
    assert r == pytest.approx(-info["control_cost"])
    assert s[0] == pytest.approx(cfg.ball_position + cfg.ball_velocity)
    assert s[2] == pytest.approx(2 / cfg.horizon)  # ball_x = t / N towards the right
    for _ in range(cfg.horizon - 2):
        obs, r, term, trunc, info = env.step(np.zeros(2))
        assert not term
    assert info["t"] == cfg.horizon
    obs, r, term, trunc, info = env.step(np.zeros(2))
    assert term and not trunc and info["event"] == "miss"
    assert abs(info["error"]) > cfg.margin
    assert r == pytest.approx(-env.flight_cost_bound * env.collisions)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


def test_attention_mode_zero_attention_misses_and_large_attention_hits():
    # q_p[N] = 50 is enough for the first hit from the hand-chosen start (ball 0.2 m, paddles
    # at rest at 0), the state this test was written for
    env = PongEnv(hand_chosen("strong-coordination"), action_mode="attention")
    env.reset()
    _, r, term, _, info = env.step(-np.ones(env.horizon))
    assert term and info["event"] == "miss" and info["attention_cost"] == 0.0
    assert info["control_cost"] == 0.0  # q = 0: no input (eq. 9)
    env.reset()
    q = np.zeros(env.horizon - 1)
    q[-1] = 50.0  # q_p[N] only
    _, r, term, _, info = env.step(env.attention_action(q, 0.0))
    assert not term and info["event"] == "hit" and abs(info["error"]) <= env.config.margin
    assert info["attention_cost"] == pytest.approx(2500.0, rel=1e-12)
    assert r == pytest.approx(-(info["attention_cost"] + info["control_cost"]))


def test_workspace_terminates_and_budget_truncates():
    env = PongEnv("strong-coordination", action_mode="control", workspace=1.2)
    env.reset()
    for _ in range(20):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
        if term:
            break
    assert term and info["event"] == "out_of_workspace"
    assert info["penalty"] == pytest.approx(env.flight_cost_bound * env.collisions)
    env = gym.make(ID, scenario="strong-coordination", action_mode="attention", collisions=3)
    ep = run_episode(env, TwoLayerPolicy(env))
    assert ep["steps"] == 3 and ep["truncated"] and not ep["terminated"]


def test_reset_seed_is_reproducible():
    env = PongEnv("strong-coordination", initial_noise=0.05)
    a, _ = env.reset(seed=11)
    b, _ = env.reset(seed=11)
    c, _ = env.reset(seed=12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert abs(float(a[0]) - env.config.ball_position) <= 0.05 + 1e-6  # uniform half-width


# ---------------------------------------------------------------- bad input


def test_bad_arguments_name_the_argument():
    cases = [({"action_mode": "torque"}, "action_mode"), ({"collisions": 0}, "collisions"),
             ({"collisions": 2.5}, "collisions"), ({"workspace": -1.0}, "workspace"),
             ({"max_input": 0.0}, "max_input"), ({"max_input": math.inf}, "max_input"),
             ({"max_input": 1e308}, "max_input"), ({"initial_noise": 1e308}, "initial_noise"),
             ({"initial_noise": -1.0}, "initial_noise"), ({"initial_noise": "1"},
                                                           "initial_noise"),
             ({"attention_high": 1e308, "action_mode": "attention"}, "attention_high"),
             ({"attention_weight": -1.0}, "attention_weight"),
             ({"miss_penalty": math.nan}, "miss_penalty"),
             ({"render_mode": "ansi"}, "render_mode")]
    for kwargs, name in cases:
        with pytest.raises(ValueError, match=name) as exc:
            PongEnv(**kwargs)
        assert len(str(exc.value).splitlines()) == 1
    with pytest.raises(TypeError, match="PongEnv"):
        TwoLayerPolicy(gym.make("CartPole-v1"))


@pytest.mark.parametrize("mode", MODES)
def test_large_arguments_give_finite_observations_and_sampled_actions(mode):
    env = PongEnv("strong-coordination", action_mode=mode, max_input=1e20, initial_noise=1e20)
    assert np.all(np.isfinite(env.observation_space.high))
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        assert math.isfinite(r)
        if term or trunc:
            break


def test_bad_actions_are_refused():
    env = PongEnv()
    env.reset()
    for action, match in ((np.array([math.nan, 0.0]), "finite"),
                          (np.array([0.1 + 1e-3j, 0.0]), "real"),
                          ([0.1j, 0.0], "real"), (np.zeros(3), "shape"),
                          ("up", "real array")):
        with pytest.raises(ValueError, match=match):
            env.step(action)
    # outside the space: clipped
    obs, r, *_, info = env.step(np.array([5.0, -5.0]))
    np.testing.assert_allclose(info["input"], [env.max_input, -env.max_input])


# ---------------------------------------------------------------- vectors


def test_vector_env_matches_single_envs():
    kw = {"scenario": "strong-coordination", "action_mode": "attention",
          "initial_noise": 0.01}
    venv = gym.make_vec(ID, num_envs=3, vectorization_mode="sync", **kw)
    obs, infos = venv.reset(seed=7)
    singles = [gym.make(ID, **kw) for _ in range(3)]
    ref = [s.reset(seed=7 + i)[0] for i, s in enumerate(singles)]  # SyncVectorEnv seeds +i
    np.testing.assert_array_equal(obs, np.stack(ref))
    assert not np.allclose(obs[0], obs[1])  # the noise is per environment
    q = np.zeros(9)
    q[-1] = 80.0
    a = np.tile(singles[0].unwrapped.attention_action(q), (3, 1))
    obs2, rew, term, trunc, infos = venv.step(a)
    for i, s in enumerate(singles):
        o, r, *_ = s.step(a[i])
        np.testing.assert_array_equal(obs2[i], o)
        assert rew[i] == r
    assert infos["control_cost"].shape == (3,) and infos["state"].shape == (3, 8)
    venv.close()


@pytest.mark.parametrize("mode", MODES)
def test_policy_acts_for_a_vector_in_one_batched_solve(mode, monkeypatch):
    """One solve_many call per vector step plans every environment that starts a flight;
    the actions equal the single-environment policy's."""
    import bimanual.envs.policy as policy_module

    calls = []
    real = policy_module.solve_many

    def spy(tasks, *args, **kwargs):
        calls.append(len(tasks))
        return real(tasks, *args, **kwargs)

    kw = {"scenario": "weak-coordination", "action_mode": mode, "initial_noise": 0.02}
    venv = gym.make_vec(ID, num_envs=4, vectorization_mode="sync", **kw)
    singles = [gym.make(ID, **kw) for _ in range(4)]
    vpolicy = TwoLayerPolicy(venv)
    spolicies = [TwoLayerPolicy(s) for s in singles]
    obs, infos = venv.reset(seed=3)
    sobs = [s.reset(seed=3 + i) for i, s in enumerate(singles)]
    monkeypatch.setattr(policy_module, "solve_many", spy)
    steps = 3 if mode == "attention" else 12
    for _ in range(steps):
        calls.clear()
        actions = vpolicy(obs, infos)
        assert len(calls) <= 1 and sum(calls) == (4 if mode == "attention" or
                                                  infos["t"][0] == 1 else 0)
        monkeypatch.setattr(policy_module, "solve_many", real)
        for i in range(4):
            np.testing.assert_allclose(actions[i], spolicies[i](*sobs[i]), rtol=1e-12,
                                       atol=1e-15)
        monkeypatch.setattr(policy_module, "solve_many", spy)
        obs, _, _, _, infos = venv.step(actions)
        sobs = [(o, info) for o, _, _, _, info in (s.step(actions[i])
                                                     for i, s in enumerate(singles))]
    assert len(vpolicy.plans) == 4 and all(len(p) >= 1 for p in vpolicy.plans)
    venv.close()


# ---------------------------------------------------------------- the example


def test_example_trains_a_few_hundred_steps(tmp_path, capsys):
    """Smoke run of examples/train_cma.py (the documented run is in docs/environment.md)."""
    pytest.importorskip("cma")
    spec = importlib.util.spec_from_file_location("train_cma", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    plot = tmp_path / "plot.png"
    out = mod.main(["--generations", "2", "--popsize", "4", "--train-starts", "1",
                    "--eval-starts", "1", "--random-episodes", "1", "--log-every", "1",
                    "--plot", str(plot)])
    text = capsys.readouterr().out
    assert "two-layer (paper)" in text and "learned (CMA-ES)" in text
    assert out["train"]["evaluations"] == 8 and plot.stat().st_size > 0
    paper = out["rows"]["two-layer (paper)"]
    assert paper["hit_rate"] == 1.0
