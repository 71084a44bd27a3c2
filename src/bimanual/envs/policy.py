r"""The paper's two-layer controller (§III–IV) as a policy for :class:`~bimanual.envs.PongEnv`.

At ``t = 1`` of every flight the receiving paddle solves the upper problem (eq. 24 with
coordination, eq. 10 without) with :func:`bimanual.solve_attention`, exactly as
:func:`bimanual.rally.simulator.simulate_rally` does (with its solver options,
:data:`~bimanual.rally.simulator.RALLY_OPTIONS`, unless others are given): the opposing paddle's position at ``t = N`` is
its zero-input coast (eq. 17). In attention mode the action is the solution's
``[q_p[2..N], q_v[N]]``; in control mode the policy returns the planned input ``u[t]`` of
eq. (9) for the receiving paddle at ``t = 1..N-1``, zero for the idle paddle and zero at
``t = N``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ..attention import Coordination, SolverOptions, TrackingTask, solve_attention
from ..attention.solver import many_solves
from ..model.dynamics import paddle_matrices
from ..rally.simulator import RALLY_OPTIONS
from ..results import AttentionResult
from .pong import OBSERVATION_NAMES, PongEnv

__all__ = ["TwoLayerPolicy"]

_IDX = {name: i for i, name in enumerate(OBSERVATION_NAMES)}


class TwoLayerPolicy:
    r"""``action = policy(obs, info)``: the two-layer controller acting in a
    :class:`~bimanual.envs.PongEnv` (or a wrapper of one).

    Parameters
    ----------
    env : gymnasium.Env
        The environment (its ``unwrapped`` must be a :class:`PongEnv`); its scenario and
        action mode are read, never its hidden state: the plan uses the observation only.
    options : SolverOptions, optional
        Passed to :func:`bimanual.solve_attention`; default
        :data:`bimanual.rally.simulator.RALLY_OPTIONS`, the rally simulator's.

    Attributes
    ----------
    plans : list of AttentionResult
        The upper layer's solution of every flight planned so far (cleared by
        :meth:`reset`); their ``cost`` and ``control_cost`` are the per-collision costs of
        :class:`~bimanual.rally.simulator.CollisionRecord`.
    """

    def __init__(self, env: gym.Env, options: SolverOptions | None = None) -> None:
        base = env.unwrapped
        if not isinstance(base, PongEnv):
            raise TypeError(f"TwoLayerPolicy needs a bimanual PongEnv, got "
                            f"{type(base).__name__}")
        self.env = base
        self.options = options
        self.plans: list[AttentionResult] = []
        self._control: np.ndarray | None = None
        self._side = "right"

    def reset(self) -> None:
        """Forget the plans (call at the start of an episode)."""
        self.plans = []
        self._control = None

    def plan(self, obs: np.ndarray, side: str) -> AttentionResult:
        """Solve the upper problem for the paddle ``side`` receiving the flight that starts
        at ``obs`` (``t = 1``)."""
        cfg = self.env.config
        n = cfg.horizon
        other = "left" if side == "right" else "right"
        me, op = cfg.paddle(side), cfg.paddle(other)
        x_me = np.array([obs[_IDX[f"{side}_velocity"]], obs[_IDX[f"{side}_position"]]])
        x_op = np.array([obs[_IDX[f"{other}_velocity"]], obs[_IDX[f"{other}_position"]]])
        task = TrackingTask(
            horizon=n, damping=me.damping, control_penalty=me.control_penalty,
            margin=cfg.margin, paddle_position=float(x_me[1]), paddle_velocity=float(x_me[0]),
            ball_position=float(obs[_IDX["ball_position"]]),
            ball_velocity=float(obs[_IDX["ball_velocity"]]), attention_dims=cfg.attention_dims,
            max_attention=cfg.max_attention)
        coord = None
        if cfg.coordination:
            # eq. (17): the opposing paddle coasts; its position at t = N is what is aimed at
            a_op = paddle_matrices(op.damping)[0]
            coast = np.linalg.matrix_power(a_op, n - 1) @ x_op
            coord = Coordination(op.damping, op.control_penalty, float(coast[1]),
                                 cfg.coordination_margin, cfg.centering)
        with many_solves():  # one plan per flight: not a lone small task
            res = solve_attention(task, coord,
                                  RALLY_OPTIONS if self.options is None else self.options)
        self.plans.append(res)
        return res

    def __call__(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        obs = np.asarray(obs, dtype=float)
        t, side = int(info["t"]), str(info["receiving"])
        if self.env.action_mode == "attention":
            res = self.plan(obs, side)
            return np.append(res.attention, res.velocity_attention).astype(np.float64)
        if t == 1:
            self._control = np.asarray(self.plan(obs, side).control, dtype=float)
            self._side = side
        u = np.zeros(2)
        if self._control is not None and t < self.env.horizon:
            u[0 if self._side == "left" else 1] = self._control[t - 1]
        return u
