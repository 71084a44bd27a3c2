"""Train a small reinforcement-learning baseline on bimanual/Pong-v0 and compare it with the
paper's two-layer controller (not run in CI; needs the ``examples`` extra:
``pip install 'bimanual[examples]'`` -- gymnasium, stable-baselines3 and a CPU torch).

The agent is stable-baselines3's PPO with its default MLP policy. By default it acts in the
``attention`` mode (one step per flight: it chooses the receiving paddle's attention
``q_p[2..N], q_v[N]``, and the lower layer of eq. (9) turns that into inputs), where a
random policy already hits some balls; ``--mode control`` trains on the raw inputs (one step
per time step), which is much harder for a few minutes of training.

PPO's Gaussian actions live in ``[-1, 1]``: the wrapper below maps them linearly onto
``[0, --attention-scale]`` per attention entry (or ``[-max_input, max_input]`` per input).

Reward per step (see docs/environment.md): ``+1`` per hit minus ``attention_weight`` times
the attention cost ``q_p^T q_p`` minus ``control_weight`` times the control cost ``r u^T u``;
the episode ends at a miss or after ``--collisions`` hits.

Usage::

    python examples/train_baseline.py --timesteps 30000          # about 3 min on one core
    python examples/train_baseline.py --mode control --timesteps 100000
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import bimanual.envs
from bimanual.envs import TwoLayerPolicy


class UnitBoxActions(gym.ActionWrapper):
    """Actions in ``[-1, 1]^n`` mapped linearly onto ``[low, high]`` per entry."""

    def __init__(self, env: gym.Env, low: np.ndarray, high: np.ndarray) -> None:
        super().__init__(env)
        self.low, self.high = np.asarray(low, float), np.asarray(high, float)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=self.low.shape, dtype=np.float32)

    def action(self, action: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return self.low + (a + 1.0) * 0.5 * (self.high - self.low)


def make_env(args: argparse.Namespace, noise: float) -> gym.Env:
    env = gym.make(bimanual.envs.ENV_ID, scenario=args.scenario, action_mode=args.mode,
                   collisions=args.collisions, attention_weight=args.attention_weight,
                   control_weight=args.control_weight, max_input=args.max_input,
                   initial_noise=noise)
    return env


def wrap(env: gym.Env, args: argparse.Namespace) -> gym.Env:
    n = env.action_space.shape[0]
    if args.mode == "attention":
        return UnitBoxActions(env, np.zeros(n), np.full(n, args.attention_scale))
    return UnitBoxActions(env, np.full(n, -args.max_input), np.full(n, args.max_input))


def evaluate(env: gym.Env, act, episodes: int, seed: int, on_reset=None) -> dict[str, float]:
    """Mean hits, attention and control cost per episode of ``act(obs, info)``."""
    hits, att, ctl, rew = [], [], [], []
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k)
        if on_reset is not None:
            on_reset()
        h = a = c = r = 0.0
        while True:
            obs, reward, term, trunc, info = env.step(act(obs, info))
            h += info["event"] == "hit"
            a += info["attention_cost"]
            c += info["control_cost"]
            r += reward
            if term or trunc:
                break
        hits.append(h)
        att.append(a)
        ctl.append(c)
        rew.append(r)
    return {"hits": float(np.mean(hits)), "attention": float(np.mean(att)),
            "control": float(np.mean(ctl)), "return": float(np.mean(rew))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="strong-coordination")
    p.add_argument("--mode", choices=("attention", "control"), default="attention")
    p.add_argument("--timesteps", type=int, default=30_000)
    p.add_argument("--collisions", type=int, default=40)
    p.add_argument("--attention-scale", type=float, default=10.0,
                   help="upper end of each attention entry the agent can choose")
    p.add_argument("--max-input", type=float, default=0.3, help="input bound (m/step^2)")
    p.add_argument("--attention-weight", type=float, default=1e-3)
    p.add_argument("--control-weight", type=float, default=1.0)
    p.add_argument("--train-noise", type=float, default=0.02,
                   help="std of the initial ball position/velocity noise while training")
    p.add_argument("--episodes", type=int, default=5, help="evaluation episodes")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    train_env = wrap(make_env(args, args.train_noise), args)
    model = PPO("MlpPolicy", train_env, seed=args.seed, verbose=0,
                n_steps=512 if args.mode == "attention" else 2048, batch_size=64)
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    train_s = time.perf_counter() - t0

    # evaluation on the scenario itself (no initial noise), deterministic actions
    agent_env = wrap(make_env(args, 0.0), args)
    agent = evaluate(agent_env, lambda o, i: model.predict(o, deterministic=True)[0],
                     args.episodes, args.seed)
    ref_env = make_env(args, 0.0)
    policy = TwoLayerPolicy(ref_env)
    ref = evaluate(ref_env, policy, 1, args.seed, policy.reset)  # deterministic: one episode
    if args.mode == "control":  # the env allocates no attention: the plans hold it
        ref["attention"] = float(sum(pl.cost for pl in policy.plans))

    budget = args.collisions
    print(f"scenario {args.scenario}, {args.mode} mode, PPO {args.timesteps} steps in "
          f"{train_s:.0f} s (evaluation: {args.episodes} episodes, budget {budget} hits)")
    print(f"{'controller':<20} {'hit rate':>9} {'hits':>6} {'attention':>12} {'control':>10} "
          f"{'return':>9}")
    for name, r in (("PPO baseline", agent), ("two-layer (paper)", ref)):
        print(f"{name:<20} {r['hits'] / budget:>9.2%} {r['hits']:>6.1f} {r['attention']:>12.4g} "
              f"{r['control']:>10.4g} {r['return']:>9.3f}")
    print("attention = sum of q_p^T q_p over the episode, control = sum of r u^T u")


if __name__ == "__main__":
    main()
