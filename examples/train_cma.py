"""Learn a policy for bimanual/Pong-v0 with an evolution strategy (CMA-ES) on CPU, and compare
it with the paper's two-layer controller and with random actions.

Needs the ``examples`` extra (gymnasium and ``cma``, pure Python on NumPy; no deep-learning
framework): ``pip install 'bimanual[examples]'``. The measured run is in docs/environment.md.

The agent acts in the environment's ``attention`` mode (one step per flight: it chooses the
receiving paddle's attention ``q_p[2..N]`` and ``q_v[N]``; the lower layer of eq. (9) executes
it). Its policy is linear in the state seen from the receiving paddle, squared to give
non-negative attention::

    phi = [1, y - x_pR, v_y, x_vR, y - x_pO, x_vO]      (R receiving, O the other paddle)
    q   = (W phi)^2        (W: N x 6, clipped to the environment's attention bound)

at ``t = 1`` of each flight, from ``info["state"]``. CMA-ES (the ``cma`` package) minimises
minus the episode return of the environment's default reward, the negative of the paper's
cost (attention + control per flight) with the forfeit penalty for a miss, summed over the
scenario's own start and ``--train-starts`` starts with uniform noise of ``--noise`` on the
ball's initial position and velocity (fixed seeds, so every candidate meets the same starts).

The table compares, on the scenario's own start: the learned policy, the two-layer controller
(:class:`bimanual.envs.TwoLayerPolicy`) and uniformly random actions (mean of
``--random-episodes`` episodes), and the learned policy and the two-layer controller on
``--eval-starts`` new noisy starts. A plot of both controllers' attention and control cost per
collision over the scenario's episode is saved to ``--plot``.

Usage::

    python examples/train_cma.py                      # the documented run (docs/environment.md)
    python examples/train_cma.py --generations 2 --popsize 4 --train-starts 1   # a smoke run
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import bimanual.envs
from bimanual.envs import TwoLayerPolicy

N_FEATURES = 6


def features(state: np.ndarray, receiving: str) -> np.ndarray:
    """``phi`` of the module docstring from the float64 state ``info["state"]``."""
    y, vy = state[0], state[1]
    (vr, pr), (vo, po) = ((state[6], state[7]), (state[4], state[5])) if receiving == "right" \
        else ((state[4], state[5]), (state[6], state[7]))
    return np.array([1.0, y - pr, vy, vr, y - po, vo])


class LinearSquaredPolicy:
    """``q = (W phi)^2`` as an action of a PongEnv in attention mode."""

    def __init__(self, env: gym.Env, theta: np.ndarray) -> None:
        self.env = env.unwrapped
        self.w = np.asarray(theta, dtype=float).reshape(self.env.horizon, N_FEATURES)

    def __call__(self, obs: np.ndarray, info: dict) -> np.ndarray:
        q = (self.w @ features(info["state"], info["receiving"])) ** 2
        high = self.env.attention_high
        return self.env.attention_action(np.minimum(q[:-1], high), min(q[-1], high))


def run_episode(env: gym.Env, act, seed: int | None = None) -> dict:
    """One episode of ``act(obs, info)``: return, hits and the per-collision costs."""
    obs, info = env.reset(seed=seed)
    ret, hits = 0.0, 0
    att: dict[int, float] = {}
    ctl: dict[int, float] = {}
    while True:
        obs, reward, terminated, truncated, info = env.step(act(obs, info))
        ret += reward
        hits += bool(info["hit"])
        k = int(info["collision"])
        att[k] = att.get(k, 0.0) + info["attention_cost"]
        ctl[k] = ctl.get(k, 0.0) + info["control_cost"]
        if terminated or truncated:
            break
    keys = sorted(att)
    return {"return": ret, "hits": hits, "attention": np.array([att[k] for k in keys]),
            "control": np.array([ctl[k] for k in keys])}


def summary(episodes: list[dict], budget: int) -> dict:
    """Mean hit rate, and attention and control per attempted collision."""
    att = sum(float(e["attention"].sum()) for e in episodes)
    ctl = sum(float(e["control"].sum()) for e in episodes)
    tried = sum(len(e["attention"]) for e in episodes)
    return {"hit_rate": sum(e["hits"] for e in episodes) / (budget * len(episodes)),
            "attention": att / tried, "control": ctl / tried,
            "return": float(np.mean([e["return"] for e in episodes]))}


def train(args: argparse.Namespace, log=print) -> tuple[np.ndarray, dict]:
    import cma

    make = {"id": bimanual.envs.ENV_ID, "scenario": args.scenario, "action_mode": "attention"}
    env = gym.make(**make)
    noisy = gym.make(**make, initial_noise=args.noise)
    starts = [(env, None)] + [(noisy, 1000 + k) for k in range(args.train_starts)]

    def loss(theta: np.ndarray) -> float:
        policy = LinearSquaredPolicy(env, theta)
        return -sum(run_episode(e, policy, seed)["return"] for e, seed in starts)

    dim = env.unwrapped.horizon * N_FEATURES
    es = cma.CMAEvolutionStrategy(np.zeros(dim), args.sigma,
                                  {"popsize": args.popsize, "seed": args.seed + 1,
                                   "verbose": -9})
    t0 = time.perf_counter()
    for gen in range(1, args.generations + 1):
        xs = es.ask()
        es.tell(xs, [loss(np.asarray(x)) for x in xs])
        if gen % args.log_every == 0 or gen == args.generations:
            best = run_episode(env, LinearSquaredPolicy(env, es.result.xbest))
            log(f"generation {gen:4d}  {time.perf_counter() - t0:6.1f} s  best loss "
                f"{es.result.fbest:.6g}  on the scenario: {best['hits']} hits, return "
                f"{best['return']:.6g}")
    return np.asarray(es.result.xbest), {"seconds": time.perf_counter() - t0,
                                         "generations": args.generations,
                                         "evaluations": int(es.result.evaluations)}


def plot(path: Path, learned: dict, paper: dict, scenario: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    for ax, key, title in ((axes[0], "attention", "attention cost $q_p^T q_p$"),
                           (axes[1], "control", "control cost $r u^T u$")):
        for run, label, style in ((paper, "two-layer controller (paper)", "-o"),
                                  (learned, "learned (CMA-ES)", "-s")):
            vals = np.maximum(run[key], 1e-12)  # log axis: zero plotted at the floor
            ax.semilogy(np.arange(1, len(vals) + 1), vals, style, ms=3, label=label)
        ax.set_xlabel("collision")
        ax.set_title(f"{title}, {scenario}")
    axes[0].legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="strong-coordination")
    p.add_argument("--generations", type=int, default=250)
    p.add_argument("--popsize", type=int, default=16)
    p.add_argument("--sigma", type=float, default=0.5, help="CMA-ES initial step size")
    p.add_argument("--train-starts", type=int, default=8,
                   help="noisy starts beside the scenario's own in each evaluation")
    p.add_argument("--noise", type=float, default=0.02,
                   help="half-width of the uniform noise of the noisy starts (m, m/step)")
    p.add_argument("--eval-starts", type=int, default=20)
    p.add_argument("--random-episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log-every", type=int, default=25)
    p.add_argument("--plot", type=Path, default=Path("train_cma.png"))
    p.add_argument("--save", type=Path, default=None, help="write the learned W (.npy)")
    args = p.parse_args(argv)
    env = gym.make(bimanual.envs.ENV_ID, scenario=args.scenario, action_mode="attention")
    budget = env.unwrapped.collisions

    theta, stats = train(args)
    if args.save is not None:
        np.save(args.save, theta.reshape(env.unwrapped.horizon, N_FEATURES))
    learned_policy = LinearSquaredPolicy(env, theta)
    paper_policy = TwoLayerPolicy(env)
    learned = run_episode(env, learned_policy)
    paper = run_episode(env, paper_policy)
    paper["attention"] = np.array([pl.cost for pl in paper_policy.plans])  # = the rally's
    rng = np.random.default_rng(args.seed)
    random = [run_episode(env, lambda o, i: rng.uniform(-1.0, 1.0, env.action_space.shape))
              for _ in range(args.random_episodes)]
    noisy = gym.make(bimanual.envs.ENV_ID, scenario=args.scenario, action_mode="attention",
                     initial_noise=args.noise)
    seeds = range(5000, 5000 + args.eval_starts)
    noisy_learned = [run_episode(noisy, learned_policy, s) for s in seeds]
    noisy_paper = [run_episode(noisy, paper_policy, s) for s in seeds]

    rows = {"learned (CMA-ES)": summary([learned], budget),
            "two-layer (paper)": summary([paper], budget),
            f"random (mean of {args.random_episodes})": summary(random, budget),
            f"learned, {args.eval_starts} noisy starts": summary(noisy_learned, budget),
            f"two-layer, {args.eval_starts} noisy starts": summary(noisy_paper, budget)}
    print(f"\n{args.scenario}, attention mode: CMA-ES {stats['generations']} generations x "
          f"{args.popsize}, {stats['evaluations']} candidates on {1 + args.train_starts} "
          f"starts, {stats['seconds']:.0f} s; noisy starts: uniform noise {args.noise:g}")
    print(f"{'controller':<32} {'hits':>7} {'attention/collision':>20} "
          f"{'control/collision':>18} {'return':>12}")
    for name, r in rows.items():
        print(f"{name:<32} {r['hit_rate']:>7.1%} {r['attention']:>20.5g} "
              f"{r['control']:>18.5g} {r['return']:>12.5g}")
    plot(args.plot, learned, paper, args.scenario)
    print(f"plot: {args.plot}")
    return {"rows": rows, "train": stats, "plot": str(args.plot)}


if __name__ == "__main__":
    main()
