r"""The paper's two-layer controller (§III–IV) as a policy for :class:`~bimanual.envs.PongEnv`.

At ``t = 1`` of every flight the receiving paddle solves the upper problem (eq. 24 with
coordination, eq. 10 without) as :func:`bimanual.rally.simulator.simulate_rally` does: with its
solver options (:data:`~bimanual.rally.simulator.RALLY_OPTIONS`, unless others are given), the
scenario's estimate reading, and the opposing paddle's position at ``t = N`` from its
zero-input coast (eq. 17; held in place under the ``hold`` reading). In attention mode the action
encodes the solution's ``[q_p[2..N], q_v[N]]``; in control mode the planned input ``u[t]`` of
eq. (9) for the receiving paddle at ``t = 1..N-1``, zero for the idle paddle and zero at
``t = N``.

For a vector of environments (``gym.make_vec``), one call plans every environment that starts
a flight in one batched solve (:func:`bimanual.solve_many`).
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np

from ..attention import Coordination, SolverOptions, TrackingTask, solve_many
from ..attention.solver import many_solves
from ..model.dynamics import coast
from ..rally.simulator import RALLY_OPTIONS, RallyConfig
from ..results import AttentionResult
from .pong import OBSERVATION_NAMES, PongEnv

__all__ = ["TwoLayerPolicy"]

_IDX = {name: i for i, name in enumerate(OBSERVATION_NAMES)}


class _EnvView:
    """What the policy reads of one environment: its scenario and action encoding."""

    def __init__(self, config: RallyConfig, action_mode: str, max_input: float,
                 attention_high: float) -> None:
        self.config = config
        self.action_mode = action_mode
        self.max_input = max_input
        self.attention_high = attention_high
        self.horizon = int(config.horizon)


def _views(env: gym.Env | gym.vector.VectorEnv) -> tuple[list[_EnvView], bool]:
    names = ("config", "action_mode", "max_input", "attention_high")
    if isinstance(env, gym.vector.VectorEnv):
        try:
            base = env.get_attr("unwrapped")
        except Exception:  # e.g. an async vector env: read the attributes one by one
            base = None
        if base is not None and not all(isinstance(b, PongEnv) for b in base):
            raise TypeError("TwoLayerPolicy needs a vector of bimanual PongEnvs, got "
                            f"{', '.join(sorted({type(b).__name__ for b in base}))}")
        cols = [env.get_attr(name) for name in names]
        return [_EnvView(*row) for row in zip(*cols, strict=True)], True
    base = env.unwrapped
    if not isinstance(base, PongEnv):
        raise TypeError(f"TwoLayerPolicy needs a bimanual PongEnv, got {type(base).__name__}")
    return [_EnvView(*(getattr(base, name) for name in names))], False


class TwoLayerPolicy:
    r"""``action = policy(obs, info)``: the two-layer controller acting in a
    :class:`~bimanual.envs.PongEnv` (or a wrapper of one), or in a vector of them.

    Parameters
    ----------
    env : gymnasium.Env or gymnasium.vector.VectorEnv
        The environment (its ``unwrapped`` must be a :class:`PongEnv`) or a vector
        environment of PongEnvs. Its scenario and action encoding are read, never its
        hidden state: the plan uses the state of the observation, in float64 from
        ``info["state"]`` (the float32 observation where ``info`` has none).
    options : SolverOptions, optional
        Passed to :func:`bimanual.solve_many`; default
        :data:`bimanual.rally.simulator.RALLY_OPTIONS`, the rally simulator's.

    Attributes
    ----------
    plans : list of AttentionResult, or one such list per environment of a vector
        The upper layer's solution of every flight of the current episode (a new episode,
        ``t = 1`` with no hits, starts a new list); their ``cost`` and ``control_cost`` are
        the per-collision costs of :class:`~bimanual.rally.simulator.CollisionRecord`.

    Notes
    -----
    A planned input beyond the environment's ``max_input`` is limited to it by the
    environment; the policy warns (``RuntimeWarning``) when that happens.

    The actions are ``float64`` within the bounds of the ``float32`` action space; the
    environment executes them unrounded. Pass them on uncast: where the plan pays attention
    it puts the ball on the edge of the hit window (``|E| = ε``, the margin constraint of
    eqs. 10 and 24), and the rounding of a ``float32`` action (about 6e-8 relative) moves
    ``E`` past it.
    """

    def __init__(self, env: gym.Env | gym.vector.VectorEnv,
                 options: SolverOptions | None = None) -> None:
        self._envs, self.vector = _views(env)
        self.env = env
        self.options = options
        n = len(self._envs)
        self._plans: list[list[AttentionResult]] = [[] for _ in range(n)]
        self._control: list[np.ndarray | None] = [None] * n
        self._control_side = [0] * n

    @property
    def plans(self) -> list:
        return self._plans if self.vector else self._plans[0]

    def reset(self) -> None:
        """Forget the plans (an episode start does this by itself)."""
        for p in self._plans:
            p.clear()
        self._control = [None] * len(self._envs)

    def _task(self, i: int, state: np.ndarray, side: str
              ) -> tuple[TrackingTask, Coordination | None]:
        view = self._envs[i]
        cfg, n = view.config, view.horizon
        other = "left" if side == "right" else "right"
        me, op = cfg.paddle(side), cfg.paddle(other)
        task = TrackingTask(
            horizon=n, damping=me.damping, control_penalty=me.control_penalty,
            margin=cfg.margin, paddle_position=float(state[_IDX[f"{side}_position"]]),
            paddle_velocity=float(state[_IDX[f"{side}_velocity"]]),
            ball_position=float(state[_IDX["ball_position"]]),
            ball_velocity=float(state[_IDX["ball_velocity"]]),
            attention_dims=cfg.attention_dims, max_attention=cfg.max_attention)
        if not cfg.coordination:
            return task, None
        vo, po = float(state[_IDX[f"{other}_velocity"]]), float(state[_IDX[f"{other}_position"]])
        # eq. (17): the opposing paddle's position at t = N, as the rally predicts it
        target = po if cfg.idle_paddle == "hold" else float(coast(op.damping, vo, po, n - 1)[1])
        return task, Coordination(op.damping, op.control_penalty, target,
                                  cfg.coordination_margin, cfg.centering, cfg.estimate)

    def plan(self, obs: np.ndarray, side: str) -> AttentionResult:
        """Solve the upper problem for the paddle ``side`` receiving the flight that starts
        at the state ``obs`` (``t = 1``) of a single environment."""
        res = self._solve([(0, np.asarray(obs, dtype=float), side)])[0]
        self._plans[0].append(res)
        return res

    def _solve(self, rows: list[tuple[int, np.ndarray, str]]) -> list[AttentionResult]:
        pairs = [self._task(i, s, side) for i, s, side in rows]
        with many_solves():  # one plan per flight: not a lone small task (as the rally)
            return solve_many([p[0] for p in pairs], [p[1] for p in pairs],
                              RALLY_OPTIONS if self.options is None else self.options)

    def __call__(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The action(s) for the observation(s) and info of ``reset``/``step``."""
        state = info.get("state") if isinstance(info, dict) else None
        state = np.asarray(obs if state is None else state, dtype=float)
        if not self.vector:
            state = state[None, :]
            info = {k: np.array([v]) for k, v in info.items()}
        b = len(self._envs)
        if state.shape[0] != b:
            raise ValueError(f"TwoLayerPolicy: expected {b} observation(s), got {state.shape}")
        t = np.asarray(info["t"], dtype=int).reshape(b)
        sides = [str(s) for s in np.asarray(info["receiving"]).reshape(b)]
        hits = np.asarray(info["hits"], dtype=int).reshape(b)
        need = [i for i in range(b)
                if self._envs[i].action_mode == "attention" or t[i] == 1]
        for i in need:
            if t[i] == 1 and hits[i] == 0:  # a new episode
                self._plans[i].clear()
        results = self._solve([(i, state[i], sides[i]) for i in need]) if need else []
        actions = []
        planned = dict(zip(need, results, strict=True))
        for i, view in enumerate(self._envs):
            res = planned.get(i)
            if res is not None:
                self._plans[i].append(res)
            if view.action_mode == "attention":
                self._check_bound(view, res.control)
                q = np.append(res.attention, res.velocity_attention)
                actions.append(2.0 * q / view.attention_high - 1.0)
                continue
            if res is not None:
                self._control[i] = np.asarray(res.control, dtype=float)
                self._control_side[i] = 0 if sides[i] == "left" else 1
                self._check_bound(view, self._control[i])
            u = np.zeros(2)
            plan = self._control[i]
            if plan is not None and t[i] < view.horizon:
                u[self._control_side[i]] = plan[t[i] - 1]
            actions.append(u / view.max_input)
        out = np.array(actions, dtype=float)
        return out if self.vector else out[0]

    @staticmethod
    def _check_bound(view: _EnvView, control: np.ndarray) -> None:
        peak = float(np.max(np.abs(control))) if len(control) else 0.0
        if peak > view.max_input:
            warnings.warn(f"TwoLayerPolicy: the plan needs an input of {peak:.4g} m/step^2, "
                          f"beyond the environment's max_input = {view.max_input:g}; it is "
                          "limited (pass a larger max_input to follow the plan)",
                          RuntimeWarning, stacklevel=3)
