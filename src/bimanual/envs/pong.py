r"""The pong task of the paper (§II, §V-C) as a Gymnasium environment, ``bimanual/Pong-v0``.

One episode is one rally of a scenario (:mod:`bimanual.rally.scenarios`): the ball flies between a
left and a right paddle; at every collision the *receiving* paddle must be within ``ε`` of the
ball (``|E| <= ε``). The environment reproduces the timeline of
:func:`bimanual.rally.simulator.simulate_rally` exactly, so an agent's costs are directly comparable
with the paper's two-layer controller (:class:`bimanual.envs.TwoLayerPolicy`).

Timeline
--------
A flight has ``N`` steps ``t = 1..N`` (``N`` = the scenario's ``horizon``). At ``t = 1`` the
ball has just left the other paddle; at ``t = N`` it reaches the receiving paddle, which hits
it when ``|E| = |y[N] - x_p[N]| <= ε``. The hit adds the paddle's velocity ``x_v[N]`` to the
ball's vertical velocity (eq. 7), the ball moves one step (eq. 8) and the other paddle
receives the next flight, at its ``t = 1``.

Action modes
------------
``"control"``
    One step is one time step. The action is both paddles' inputs ``[u_left, u_right]``
    (m/step², the ``u`` of eq. 1: ``x[t+1] = A x[t] + B u[t]`` with ``B = [1, 0]^T`` adds
    ``u`` to the velocity in m/step). Both inputs always act, also the idle paddle's and
    also at the collision step ``t = N`` (whose input moves the paddles from ``t = N`` to the
    next flight's ``t = 1`` and cannot change the hit). An episode of ``C`` collisions has
    ``C N`` steps.
``"attention"``
    One step is one flight. The action is the receiving paddle's attention
    ``[q_p[2], ..., q_p[N], q_v[N]]`` (``N`` entries, ``>= 0``, dimensionless weights of
    ``Q`` in eq. 8), executed by the lower layer: the closed-form LQ input of eq. (9),
    ``u = (rI + \bar B^T Q \bar B)^{-1} \bar B^T Q (x_d - \bar A x[1])`` with ``x_d``
    tracking the ball's positions ``p_d[t] = y[t]`` and, for ``q_v[N]``, the velocity
    ``v_d`` of eq. (18) that returns the ball to the opposing paddle. The other paddle coasts
    with zero input (as in the paper), and both paddles get zero input at ``t = N``.

Observation (both modes)
------------------------
A ``float64`` vector of :data:`OBSERVATION_NAMES`: the ball's vertical position (m) and
velocity (m/step), its horizontal position as a fraction of the court (0 = left paddle,
1 = right paddle; ``t/N`` in a flight towards the right) and horizontal velocity
(``±1/N`` per step), then each paddle's ``[velocity (m/step), position (m)]`` (the state
order of :mod:`bimanual.model.dynamics`). In attention mode observations are taken at ``t = 1``.

Reward, termination, truncation
-------------------------------
Per step ``reward = hit_reward * hits - attention_weight * attention_cost
- control_weight * control_cost``, with ``hits`` 1 at a successful collision and 0 otherwise,
``attention_cost = q_p^T q_p`` of the flight (attention mode; 0 in control mode, where no
attention is allocated) and ``control_cost = Σ r u²`` of the inputs the step applied (both
paddles). ``info`` carries ``attention_cost`` and ``control_cost`` of every step, so the
episode's sums are the quantities of Table II. The episode *terminates* on a miss
(``|E| > ε`` at a collision, ``info["event"] == "miss"``) and, if ``workspace`` is set, when a
paddle's position leaves ``[-workspace, workspace]`` (``"out_of_workspace"``). It is
*truncated* after ``collisions`` successful hits (the collision budget; default the
scenario's ``collisions``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..attention import Coordination, TrackingTask, coordination_terms
from ..model.dynamics import PaddleModel, ball_positions, collide, paddle_matrices
from ..model.lq import lq_tracking_input, tracking_weights
from ..rally.simulator import SIDES, RallyConfig

__all__ = ["PongEnv", "OBSERVATION_NAMES", "ACTION_MODES"]

#: the entries of an observation, in order (units in the module docstring)
OBSERVATION_NAMES = ("ball_position", "ball_velocity", "ball_x", "ball_vx",
                     "left_velocity", "left_position", "right_velocity", "right_position")

ACTION_MODES = ("control", "attention")

#: bound of the attention action when the scenario has no ``max_attention`` (the shipped
#: scenarios use this value as "out of reach")
DEFAULT_ATTENTION_HIGH = 1e4


def _config(scenario: str | Path | RallyConfig) -> RallyConfig:
    if isinstance(scenario, RallyConfig):
        return scenario
    from ..rally.scenarios import load_scenario

    return load_scenario(scenario)


def _positive(name: str, value: float | None, *, allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    v = float(value)  # type: ignore[arg-type]
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"PongEnv: {name} must be a finite number > 0, got {value!r}")
    return v


class PongEnv(gym.Env):
    r"""Bimanual pong (paper §II) as a Gymnasium environment (see the module docstring).

    Parameters
    ----------
    scenario : str, Path or RallyConfig
        A shipped scenario name (``bimanual scenarios``), a scenario TOML file or a config.
        Its paddles (damping ``δ`` 1/step, control penalty ``r``), horizon ``N``, margin
        ``ε`` (m), coordination settings and initial state are used.
    action_mode : {"control", "attention"}
        One step per time step with both inputs as the action, or one step per flight with
        the receiving paddle's attention as the action.
    collisions : int, optional
        Collision budget: the episode is truncated after this many hits (default: the
        scenario's ``collisions``).
    workspace : float, optional
        Half-width (m) of the paddles' workspace; leaving it terminates the episode.
        Default: no limit.
    max_input : float
        Bound of each input in control mode (m/step²): the action space is
        ``[-max_input, max_input]²``.
    attention_high : float, optional
        Upper bound of each attention entry in attention mode; default the scenario's
        ``max_attention`` or :data:`DEFAULT_ATTENTION_HIGH`.
    hit_reward, attention_weight, control_weight : float
        Reward coefficients (see the module docstring).
    initial_noise : float
        Standard deviation (m, and m/step for the velocity) of Gaussian noise added to the
        ball's initial vertical position and velocity at each reset (drawn from the
        environment's seeded generator); 0 reproduces the scenario exactly.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, scenario: str | Path | RallyConfig = "strong-coordination",
                 action_mode: str = "control", collisions: int | None = None,
                 workspace: float | None = None, max_input: float = 1.0,
                 attention_high: float | None = None, hit_reward: float = 1.0,
                 attention_weight: float = 1e-6, control_weight: float = 1.0,
                 initial_noise: float = 0.0) -> None:
        super().__init__()
        if action_mode not in ACTION_MODES:
            raise ValueError(f"PongEnv: action_mode must be 'control' or 'attention', "
                             f"got {action_mode!r}")
        self.config = _config(scenario)
        self.action_mode = action_mode
        budget = self.config.collisions if collisions is None else collisions
        if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 1:
            raise ValueError(f"PongEnv: collisions must be an integer >= 1, got {collisions!r}")
        self.collisions = int(budget)
        self.workspace = _positive("workspace", workspace, allow_none=True)
        self.max_input = _positive("max_input", max_input)
        cfg = self.config
        high = attention_high if attention_high is not None else (
            cfg.max_attention if cfg.max_attention is not None else DEFAULT_ATTENTION_HIGH)
        self.attention_high = _positive("attention_high", high)
        for name, v in (("hit_reward", hit_reward), ("attention_weight", attention_weight),
                        ("control_weight", control_weight), ("initial_noise", initial_noise)):
            if not math.isfinite(float(v)) or (name != "hit_reward" and float(v) < 0):
                raise ValueError(f"PongEnv: {name} must be a finite number"
                                 f"{'' if name == 'hit_reward' else ' >= 0'}, got {v!r}")
        self.hit_reward = float(hit_reward)
        self.attention_weight = float(attention_weight)
        self.control_weight = float(control_weight)
        self.initial_noise = float(initial_noise)
        self.horizon = int(cfg.horizon)
        n = self.horizon
        self._a = {s: paddle_matrices(cfg.paddle(s).damping)[0] for s in SIDES}
        self._b = paddle_matrices(0.0)[1]
        self._lifted = {s: PaddleModel(cfg.paddle(s).damping, n).lifted() for s in SIDES}
        self._penalty = {s: float(cfg.paddle(s).control_penalty) for s in SIDES}
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(OBSERVATION_NAMES),),
                                            dtype=np.float64)
        if action_mode == "control":
            self.action_space = spaces.Box(-self.max_input, self.max_input, shape=(2,),
                                           dtype=np.float64)
        else:
            self.action_space = spaces.Box(0.0, self.attention_high, shape=(n,),
                                           dtype=np.float64)
        self._reset_state()

    # ------------------------------------------------------------------ state

    def _reset_state(self) -> None:
        cfg = self.config
        self._x = {s: np.array([cfg.paddle(s).velocity, cfg.paddle(s).position], dtype=float)
                   for s in SIDES}
        self._ball_y = float(cfg.ball_position)
        self._ball_v = float(cfg.ball_velocity)
        self._side = cfg.toward  # receiving paddle
        self._t = 1  # step of the current flight
        self._hits = 0
        self._done = False

    def _ball_x(self) -> tuple[float, float]:
        n = self.horizon
        if self._side == "right":
            return self._t / n, 1.0 / n
        return 1.0 - self._t / n, -1.0 / n

    def _obs(self) -> np.ndarray:
        bx, bvx = self._ball_x()
        xl, xr = self._x["left"], self._x["right"]
        return np.array([self._ball_y, self._ball_v, bx, bvx, xl[0], xl[1], xr[0], xr[1]],
                        dtype=np.float64)

    def _info(self, **extra: Any) -> dict[str, Any]:
        info = {"t": self._t, "receiving": self._side, "hits": self._hits}
        info.update(extra)
        return info

    # ------------------------------------------------------------------ API

    def reset(self, *, seed: int | None = None,
              options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._reset_state()
        if self.initial_noise > 0:
            dy, dv = self.np_random.normal(0.0, self.initial_noise, size=2)
            self._ball_y += float(dy)
            self._ball_v += float(dv)
        return self._obs(), self._info(attention_cost=0.0, control_cost=0.0)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._done:
            raise RuntimeError("PongEnv.step called after the episode ended; call reset()")
        a = np.asarray(action, dtype=float).reshape(self.action_space.shape)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"PongEnv.step: the action must be finite, got {a!r}")
        # actions outside the space are clipped to it (documented in docs/environment.md)
        a = np.clip(a, self.action_space.low, self.action_space.high)
        if self.action_mode == "control":
            return self._step_control(a)
        return self._step_attention(a)

    def _collide(self) -> tuple[bool, float]:
        """The collision at ``t = N`` (eq. 7): ``(hit, E)``; on a hit the ball's vertical
        velocity gains the receiving paddle's ``x_v[N]``."""
        x = self._x[self._side]
        err = self._ball_y - float(x[1])
        hit = abs(err) <= self.config.margin * (1 + 1e-9)  # as simulate_rally
        if hit:
            ball = collide(np.array([self._ball_v, 0.0, self._ball_y, 0.0]), float(x[0]))
            self._ball_v = float(ball[0])  # eq. (7); the step of eq. (8) is taken below
        return hit, err

    def _finish(self, hit: bool | None, err: float, attention_cost: float,
                control_cost: float, extra: dict) -> tuple[np.ndarray, float, bool, bool, dict]:
        event = "flight" if hit is None else ("hit" if hit else "miss")
        terminated = hit is False
        if self.workspace is not None and not terminated and any(
                abs(float(self._x[s][1])) > self.workspace for s in SIDES):
            event, terminated = "out_of_workspace", True
        truncated = bool(hit) and self._hits >= self.collisions and not terminated
        self._done = terminated or truncated
        reward = (self.hit_reward * float(bool(hit)) - self.attention_weight * attention_cost
                  - self.control_weight * control_cost)
        info = self._info(attention_cost=float(attention_cost), control_cost=float(control_cost),
                          event=event, **extra)
        if hit is not None:
            info["error"] = float(err)
        return self._obs(), float(reward), bool(terminated), bool(truncated), info

    def _advance_paddles(self, u: Mapping[str, float]) -> None:
        for s in SIDES:
            self._x[s] = self._a[s] @ self._x[s] + self._b * u[s]  # eq. (1)

    def _step_control(self, u: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        inputs = {"left": float(u[0]), "right": float(u[1])}
        control_cost = sum(self._penalty[s] * inputs[s] ** 2 for s in SIDES)
        extra: dict[str, Any] = {"collision": self._hits + 1, "side": self._side}
        hit: bool | None = None
        err = math.nan
        if self._t == self.horizon:
            hit, err = self._collide()
            if not hit:  # the rally ends at the miss: the input is not applied (no cost)
                return self._finish(False, err, 0.0, 0.0, extra)
            self._hits += 1
            self._advance_paddles(inputs)
            self._ball_y += self._ball_v  # eq. (8): t = 1 of the next flight
            self._side = "left" if self._side == "right" else "right"
            self._t = 1
        else:
            self._advance_paddles(inputs)
            self._ball_y += self._ball_v
            self._t += 1
        return self._finish(hit, err, 0.0, control_cost, extra)

    def flight_input(self, attention: np.ndarray, velocity_attention: float) -> np.ndarray:
        r"""The lower layer's input ``u[1..N-1]`` (m/step², eq. 9) for the receiving paddle
        at ``t = 1`` of the current flight, given ``q_p[2..N]`` and ``q_v[N]``."""
        cfg, n, side = self.config, self.horizon, self._side
        other = "left" if side == "right" else "right"
        ball = ball_positions(self._ball_y, self._ball_v, n)
        v_target = 0.0
        if velocity_attention > 0 and n >= 3:
            # eq. (18): v_d aims the return at the opposing paddle's coasting x_p[N]
            coast = np.linalg.matrix_power(self._a[other], n - 1) @ self._x[other]
            task = TrackingTask(horizon=n, damping=cfg.paddle(side).damping,
                                control_penalty=cfg.paddle(side).control_penalty,
                                margin=cfg.margin, paddle_position=float(self._x[side][1]),
                                paddle_velocity=float(self._x[side][0]),
                                ball_position=self._ball_y, ball_velocity=self._ball_v)
            coord = Coordination(cfg.paddle(other).damping, cfg.paddle(other).control_penalty,
                                 float(coast[1]), cfg.coordination_margin, cfg.centering)
            v_target = coordination_terms(task, coord).velocity_target
        x_d = np.zeros(2 * (n - 1))
        x_d[1::2] = ball[1:]  # p_d[t] = ball position, t = 2..N
        x_d[-2] = v_target  # v_d[N]
        q = tracking_weights(n, attention, velocity_attention)
        a_bar, b_bar = self._lifted[side]
        return lq_tracking_input(a_bar, b_bar, self._x[side], x_d, q, self._penalty[side])

    def _step_attention(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        n, side = self.horizon, self._side
        qp, qv = action[: n - 1], float(action[n - 1])
        u = self.flight_input(qp, qv)
        attention_cost = float(qp @ qp)
        control_cost = self._penalty[side] * float(u @ u)
        extra: dict[str, Any] = {"collision": self._hits + 1, "side": side,
                                 "velocity_attention": qv}
        zero = {"left": 0.0, "right": 0.0}
        for t in range(n - 1):  # t = 1..N-1: the receiving paddle tracks, the other coasts
            self._advance_paddles({**zero, side: float(u[t])})
            self._ball_y += self._ball_v
        self._t = n
        hit, err = self._collide()
        if not hit:
            return self._finish(False, err, attention_cost, control_cost, extra)
        self._hits += 1
        self._advance_paddles(zero)
        self._ball_y += self._ball_v
        self._side = "left" if side == "right" else "right"
        self._t = 1
        return self._finish(True, err, attention_cost, control_cost, extra)
