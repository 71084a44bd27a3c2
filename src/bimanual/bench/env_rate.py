r"""Benchmark of the Gymnasium environment ``bimanual/Pong-v0`` as a vector of copies.

:func:`bench_env_rate` builds ``gym.make_vec("bimanual/Pong-v0", num_envs=64,
vectorization_mode="sync", scenario="strong-coordination", initial_noise=0.01)`` in each action
mode and

* plays the two-layer controller (:class:`bimanual.envs.TwoLayerPolicy`, one batched
  :func:`bimanual.solve_many` per vector step for every copy that starts a flight) for a fixed
  number of vector steps, timing the policy and the environment separately;
* replays the recorded actions through a fresh vector (same seed, so the same states) and
  times the environment alone;
* in attention mode, times the batched policy against 64 single-environment policies on the
  same observations (64 solves per step), the batched call both with numba's thread count as
  it is (a batch of 64 tasks runs the parallel driver when there are several threads) and with
  one thread.

Rates are environment steps per second of wall time (``num_envs`` per vector step): one step is
one time step in control mode and one flight (``N`` time steps) in attention mode. Needs
gymnasium (the ``env`` extra); without it the section says so.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .._progress import Progress, tell

__all__ = ["bench_env_rate", "SIZES"]

#: vector steps per mode of a full and a quick run
SIZES = {"full": {"attention": 40, "control": 400}, "quick": {"attention": 10, "control": 100}}
SCENARIO = "strong-coordination"
NOISE = 0.01


def _make(mode: str, num_envs: int):
    import gymnasium as gym

    from ..envs import ENV_ID

    return gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="sync",
                        scenario=SCENARIO, action_mode=mode, initial_noise=NOISE)


def _mode(mode: str, num_envs: int, steps: int, seed: int) -> dict[str, Any]:
    from ..envs import TwoLayerPolicy

    venv = _make(mode, num_envs)
    policy = TwoLayerPolicy(venv)
    obs, infos = venv.reset(seed=seed)
    policy(obs, infos)  # warm: the first batched solve
    obs, infos = venv.reset(seed=seed)
    actions, t_policy, t_env = [], 0.0, 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        a = policy(obs, infos)
        t1 = time.perf_counter()
        obs, _, _, _, infos = venv.step(a)
        t_env += time.perf_counter() - t1
        t_policy += t1 - t0
        actions.append(a)
    venv.close()
    replay = _make(mode, num_envs)
    replay.reset(seed=seed)
    t0 = time.perf_counter()
    for a in actions:
        replay.step(a)
    t_replay = time.perf_counter() - t0
    replay.close()
    n = steps * num_envs
    return {"vector_steps": steps, "env_steps": n, "env_steps_per_s": n / t_replay,
            "with_policy_steps_per_s": n / (t_policy + t_env),
            "policy_share": t_policy / (t_policy + t_env)}


def _batched_against_single(num_envs: int, steps: int, seed: int) -> dict[str, Any]:
    """Attention mode: the vector policy's one batched solve per step (with numba's threads
    and with one thread) against one policy per environment (one solve each) on the same
    observations."""
    import gymnasium as gym
    import numba

    from ..envs import ENV_ID, TwoLayerPolicy

    venv = _make("attention", num_envs)
    vpolicy, vpolicy_one = TwoLayerPolicy(venv), TwoLayerPolicy(venv)
    singles = [TwoLayerPolicy(gym.make(ENV_ID, scenario=SCENARIO,
                                       action_mode="attention")) for _ in range(num_envs)]
    threads = int(numba.get_num_threads())
    obs, infos = venv.reset(seed=seed)
    t_batch = t_one = t_single = 0.0
    max_diff = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        a = vpolicy(obs, infos)
        t1 = time.perf_counter()
        numba.set_num_threads(1)  # the solver reads the caller's count
        try:
            a_one = vpolicy_one(obs, infos)
        finally:
            numba.set_num_threads(threads)
        t2 = time.perf_counter()
        b = np.stack([p(obs[i], {k: v[i] for k, v in infos.items() if not k.startswith("_")})
                      for i, p in enumerate(singles)])
        t_single += time.perf_counter() - t2
        t_batch += t1 - t0
        t_one += t2 - t1
        max_diff = max(max_diff, float(np.max(np.abs(a - b))), float(np.max(np.abs(a_one - b))))
        obs, _, _, _, infos = venv.step(a)
    venv.close()
    return {"vector_steps": steps, "threads": threads, "batched_s_per_step": t_batch / steps,
            "batched_one_thread_s_per_step": t_one / steps,
            "single_s_per_step": t_single / steps, "speedup": t_single / t_batch,
            "one_thread_speedup": t_single / t_one, "max_action_difference": max_diff}


def bench_env_rate(quick: bool = False, seed: int = 0, num_envs: int = 64,
                   progress: Progress | None = None) -> dict[str, Any]:
    """Steps per second of a vector of ``num_envs`` environments in each action mode (module
    docstring); ``{"skipped": reason}`` without gymnasium."""
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        return {"skipped": "needs gymnasium (pip install 'bimanual[env]')"}
    sizes = SIZES["quick" if quick else "full"]
    out: dict[str, Any] = {"num_envs": int(num_envs), "scenario": SCENARIO,
                           "initial_noise": NOISE, "vectorization": "sync", "modes": {}}
    for k, mode in enumerate(("attention", "control")):
        out["modes"][mode] = _mode(mode, num_envs, sizes[mode], seed)
        tell(progress, "env_rate", (k + 1) / 3)
    out["batched_policy"] = _batched_against_single(num_envs, max(2, sizes["attention"] // 4),
                                                    seed)
    tell(progress, "env_rate", 1.0)
    return out
