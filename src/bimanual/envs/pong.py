r"""The pong task of the paper (§II, §V-C) as a Gymnasium environment, ``bimanual/Pong-v0``.

One episode is one rally of a scenario (:mod:`bimanual.rally.scenarios`): the ball flies between a
left and a right paddle; at every collision the *receiving* paddle must be within ``ε`` of the
ball (``|E| <= ε``). The environment follows the timeline of
:func:`bimanual.rally.simulator.simulate_rally`, so that with its defaults the paper's two-layer
controller (:class:`bimanual.envs.TwoLayerPolicy`) plays the rally of
``simulate_rally(load_scenario(scenario))``: the same hits, attention and control per collision.

Timeline
--------
A flight has ``N`` steps ``t = 1..N`` (``N`` = the scenario's ``horizon``). At ``t = 1`` the
ball has just left the other paddle; at ``t = N`` it reaches the receiving paddle, which hits
it when ``|E| = |y[N] - x_p[N]| <= ε``. The hit adds the paddle's velocity ``x_v[N]`` to the
ball's vertical velocity (eq. 7), the ball moves one step (eq. 8) and the other paddle
receives the next flight, at its ``t = 1``.

Action modes (actions are normalised to ``[-1, 1]``)
----------------------------------------------------
``"control"``
    One step is one time step. The action ``a`` (2,) gives both paddles' inputs
    ``u = max_input * a`` (m/step², the ``u`` of eq. 1: ``x[t+1] = A x[t] + B u[t]`` with
    ``B = [1, 0]^T`` adds ``u`` to the velocity). Both inputs always act, also the idle
    paddle's and also at ``t = N`` (that input moves the paddles to the next flight's
    ``t = 1`` and cannot change the hit), so the ``idle_paddle = "hold"`` reading does not
    apply. An episode of ``C`` collisions has ``C N`` steps.
``"attention"``
    One step is one flight. The action ``a`` (N,) gives the receiving paddle's attention
    ``[q_p[2], ..., q_p[N], q_v[N]] = attention_high * (a + 1) / 2`` (dimensionless weights
    of ``Q``, eq. 8), executed by the lower layer of eq. (9) with ``x_d`` tracking the ball's
    positions and, for ``q_v[N]``, the velocity ``v_d`` of eq. (18): the very plan execution
    of every solve (:func:`bimanual.attention.solver.execute_plan`). Its inputs are limited to the actuator
    bound ``±max_input``. The other paddle coasts with zero input (as in the paper), or is
    held at rest under the scenario's ``idle_paddle = "hold"`` reading.

:meth:`PongEnv.control_action` and :meth:`PongEnv.attention_action` turn physical inputs and
attention into actions. An action is executed in the precision it is given (``float64``
actions are not rounded to the space's ``float32``).

Observation
-----------
A ``float32`` vector of :data:`OBSERVATION_NAMES` (units in ``docs/environment.md``); in
attention mode taken at ``t = 1`` of each flight. ``info["state"]`` holds the same vector in
``float64``. The bounds of the observation space are those the dynamics guarantee within one
episode (:meth:`PongEnv.observation_bounds`): they follow from the actuator bound, the damping,
the collision budget and the initial state.

Reward
------
``reward = -(attention_weight * attention_cost + control_weight * control_cost)
+ hit_reward * hit - penalty``: the negative of the paper's cost (Table II), per step. A miss
(or leaving the workspace) ends the episode with ``penalty = miss_penalty * R``, ``R`` the
collisions of the budget not yet hit (the missed one included). The default ``miss_penalty``
is :attr:`PongEnv.flight_cost_bound`, the most one flight can cost within the action space;
then no policy that hits every remaining ball returns less than one that misses.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .._codes import margin_tolerance
from ..attention.solver import execute_plan
from ..model.dynamics import PaddleModel, ball_positions, collide, decay_and_drift
from ..rally.simulator import SIDES, RallyConfig, outside_workspace

__all__ = ["PongEnv", "OBSERVATION_NAMES", "ACTION_MODES", "DEFAULT_MAX_INPUT",
           "DEFAULT_ATTENTION_HIGH"]

#: the entries of an observation, in order (units in the module docstring)
OBSERVATION_NAMES = ("ball_position", "ball_velocity", "ball_x", "ball_vx",
                     "left_velocity", "left_position", "right_velocity", "right_position")

ACTION_MODES = ("control", "attention")

#: actuator bound (m/step²) of both modes unless ``max_input`` is given. The two-layer
#: controller's largest input over the shipped scenarios' rallies is 4.84 (no-coordination;
#: ``docs/environment.md`` computes it), so it plays every shipped scenario unclipped
DEFAULT_MAX_INPUT = 10.0

#: bound of each attention entry when the scenario has no ``max_attention``
DEFAULT_ATTENTION_HIGH = 1e4

#: frames per second of one time step (the paper's 0.1 s per step, §V)
STEPS_PER_SECOND = 10

_FLOAT32_MAX = float(np.finfo(np.float32).max)


def _config(scenario: str | Path | RallyConfig) -> RallyConfig:
    if isinstance(scenario, RallyConfig):
        return scenario
    from ..rally.scenarios import load_scenario

    return load_scenario(scenario)


def _number(name: str, value: object, *, positive: bool = False, allow_none: bool = False,
            minimum: float | None = None) -> float | None:
    """``value`` as a finite real float (``> 0`` if ``positive``, ``>= minimum``), else a
    ValueError naming the argument."""
    if value is None and allow_none:
        return None
    ok = (isinstance(value, numbers.Real) and not isinstance(value, bool)
          and math.isfinite(float(value)))
    v = float(value) if ok else math.nan  # type: ignore[arg-type]
    if not ok or (positive and v <= 0) or (minimum is not None and v < minimum):
        want = ("> 0" if positive else f">= {minimum:g}" if minimum is not None else "")
        raise ValueError(f"PongEnv: {name} must be a finite number {want}".rstrip()
                         + f", got {value!r}")
    return v


def _other(side: str) -> str:
    return "left" if side == "right" else "right"


class PongEnv(gym.Env):
    r"""Bimanual pong (paper §II) as a Gymnasium environment (see the module docstring).

    Parameters
    ----------
    scenario : str, Path or RallyConfig
        A shipped scenario name (``bimanual scenarios``), a scenario TOML file or a config.
        Its paddles (damping ``δ`` 1/step, control penalty ``r``), horizon ``N``, margin
        ``ε`` (m), coordination settings, workspace and initial state are used.
    action_mode : {"control", "attention"}
        One step per time step with both inputs as the action, or one step per flight with
        the receiving paddle's attention as the action.
    collisions : int, optional
        Collision budget: the episode is truncated after this many hits (default: the
        scenario's ``collisions``).
    workspace : float, optional
        Half-width (m) of the paddles' workspace; a paddle outside it ends the episode
        (``"out_of_workspace"``, as in the rally). Default: the scenario's
        ``workspace_limit`` (1 m in the shipped scenarios).
    max_input : float
        Actuator bound (m/step²) of each input, in both modes (:data:`DEFAULT_MAX_INPUT`).
    attention_high : float, optional
        Upper bound of each attention entry in attention mode; default the scenario's
        ``max_attention`` or :data:`DEFAULT_ATTENTION_HIGH`.
    attention_weight, control_weight : float
        Weights (``>= 0``) of the attention cost ``q_p^T q_p`` and the control cost
        ``r u^T u`` in the reward; 1 and 1 make the reward the negative of the paper's cost.
    miss_penalty : float, optional
        Charge per forfeited collision when an episode ends by a miss or by leaving the
        workspace; default :attr:`flight_cost_bound`; ``0`` turns the penalty off.
    hit_reward : float
        Reward per successful hit (default 0: the paper charges costs only).
    initial_noise : float
        Half-width (m, and m/step for the velocity) of uniform noise added to the ball's
        initial vertical position and velocity at each reset (from the environment's seeded
        generator); 0 reproduces the scenario exactly.
    render_mode : {None, "rgb_array", "human"}
        ``"rgb_array"``: :meth:`render` returns an ``(H, W, 3)`` uint8 frame;
        ``"human"``: each step is shown in a matplotlib window (where matplotlib has no
        interactive backend nothing is shown; logged once on the ``bimanual.envs`` logger).

    Attributes
    ----------
    flight_cost_bound : float
        The most one flight can add to the weighted cost within the action space
        (:meth:`_flight_cost_bound`); the default ``miss_penalty``.
    miss_penalty : float
        Charge per forfeited collision.
    horizon : int
        ``N``, steps per flight.

    Raises
    ------
    ValueError
        For an argument outside its range, naming it; also when the observation bounds
        implied by ``max_input``, ``initial_noise`` and the budget exceed ``float32``.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"],
                                "render_fps": STEPS_PER_SECOND}

    def __init__(self, scenario: str | Path | RallyConfig = "strong-coordination",
                 action_mode: str = "control", collisions: int | None = None,
                 workspace: float | None = None, max_input: float = DEFAULT_MAX_INPUT,
                 attention_high: float | None = None, attention_weight: float = 1.0,
                 control_weight: float = 1.0, miss_penalty: float | None = None,
                 hit_reward: float = 0.0, initial_noise: float = 0.0,
                 render_mode: str | None = None) -> None:
        super().__init__()
        if action_mode not in ACTION_MODES:
            raise ValueError(f"PongEnv: action_mode must be 'control' or 'attention', "
                             f"got {action_mode!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"PongEnv: render_mode must be None, 'rgb_array' or 'human', "
                             f"got {render_mode!r}")
        self.config = cfg = _config(scenario)
        if cfg.coupling_strength != 0.0:  # one paddle's action: no joint plan of both inputs
            raise ValueError(f"PongEnv: the environment does not model coupled actuators; "
                             f"scenario {cfg.name!r} has coupling.strength = "
                             f"{cfg.coupling_strength:g} (docs/coupling.md)")
        self.action_mode = action_mode
        self.render_mode = render_mode
        budget = cfg.collisions if collisions is None else collisions
        if isinstance(budget, bool) or not isinstance(budget, numbers.Integral) or budget < 1:
            raise ValueError(f"PongEnv: collisions must be an integer >= 1, got {collisions!r}")
        self.collisions = int(budget)
        self.workspace = _number("workspace", cfg.workspace_limit if workspace is None
                                 else workspace, positive=True, allow_none=True)
        self.max_input = _number("max_input", max_input, positive=True)
        high = attention_high if attention_high is not None else (
            cfg.max_attention if cfg.max_attention is not None else DEFAULT_ATTENTION_HIGH)
        self.attention_high = _number("attention_high", high, positive=True)
        self.attention_weight = _number("attention_weight", attention_weight, minimum=0.0)
        self.control_weight = _number("control_weight", control_weight, minimum=0.0)
        self.hit_reward = _number("hit_reward", hit_reward)
        self.initial_noise = _number("initial_noise", initial_noise, minimum=0.0)
        self.horizon = n = int(cfg.horizon)
        self._damping = {s: float(cfg.paddle(s).damping) for s in SIDES}
        self._penalty = {s: float(cfg.paddle(s).control_penalty) for s in SIDES}
        self._lifted = {s: PaddleModel(self._damping[s], n).lifted() for s in SIDES}
        # A^j x = [e^{-jδ} x_v, x_p + g_j x_v], j = 0..N (the closed form of the rally's
        # coasting, bimanual.model.dynamics.coast), per paddle
        self._powers = {s: tuple(np.asarray(c, dtype=float) for c in
                                 decay_and_drift(self._damping[s], np.arange(n + 1)))
                        for s in SIDES}
        low, high_obs = self.observation_bounds()
        self.flight_cost_bound = self._flight_cost_bound()
        self.miss_penalty = (self.flight_cost_bound if miss_penalty is None else
                             _number("miss_penalty", miss_penalty, minimum=0.0))
        self.observation_space = spaces.Box(low, high_obs, dtype=np.float32)
        dim = 2 if action_mode == "control" else n
        self.action_space = spaces.Box(-1.0, 1.0, shape=(dim,), dtype=np.float32)
        # one frame per time step (control mode) or per flight (attention mode)
        self.metadata = {**self.metadata, "render_fps": (
            STEPS_PER_SECOND if action_mode == "control" else STEPS_PER_SECOND / n)}
        self._renderer: Any = None
        self._reset_state(float(cfg.ball_position), float(cfg.ball_velocity))

    # ------------------------------------------------------------------ bounds

    def _flight_cost_bound(self) -> float:
        r"""The most one flight can add to the weighted cost within the action space.

        Control mode: ``N`` steps with both inputs at most ``max_input`` M:
        ``w_c N (r_L + r_R) M^2``. Attention mode: ``N - 1`` entries of ``q_p`` at most
        ``attention_high`` H and ``N - 1`` inputs of the receiving paddle at most ``M``:
        ``w_a (N-1) H^2 + w_c (N-1) max(r_L, r_R) M^2``."""
        n, m, h = self.horizon, self.max_input, self.attention_high
        r = self._penalty
        if self.action_mode == "control":
            bound = self.control_weight * n * (r["left"] + r["right"]) * m * m
        else:
            bound = (self.attention_weight * (n - 1) * h * h
                     + self.control_weight * (n - 1) * max(r.values()) * m * m)
        if not math.isfinite(bound):
            raise ValueError(f"PongEnv: attention_high={h!r} is too large: the most one flight "
                             f"can cost, (N-1) attention_high^2, overflows")
        return bound

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        r"""``(low, high)`` (float32) that every observation of an episode lies within.

        With ``T = C N`` steps at most (``C`` the budget), inputs ``|u| <= M``, ``a = e^{-δ}``
        and ``g = (1 - a)/δ`` per paddle (eq. 1): ``|x_v| <= |x_v[1]| + M Σ_{j<T} a^j =: V``,
        ``|x_p| <= |x_p[1]| + g T V``; the ball's vertical velocity gains at most ``V`` per
        hit (eq. 7), ``|v_y| <= |v_y[1]| + C max V =: V_b``, and ``|y| <= |y[1]| + T V_b``
        (``y[1]``, ``v_y[1]`` widened by ``initial_noise``). ``ball_x`` lies in
        ``[0, 1]`` and ``ball_vx`` in ``[-1/N, 1/N]``.

        Raises
        ------
        ValueError
            If a bound exceeds the ``float32`` range, naming ``max_input`` or
            ``initial_noise`` (whichever makes it overflow).
        """
        for culprit, m, noise in (("the scenario's initial state or collisions", 0.0, 0.0),
                                  ("initial_noise", 0.0, self.initial_noise),
                                  ("max_input", self.max_input, self.initial_noise)):
            high = self._bounds(m, noise)
            if not np.all(high <= _FLOAT32_MAX):
                arg = {"initial_noise": f"initial_noise={self.initial_noise!r}",
                       "max_input": f"max_input={self.max_input!r}"}.get(culprit, culprit)
                raise ValueError(
                    f"PongEnv: {arg} is too large: the observation bound it implies over "
                    f"{self.collisions} collisions ({float(np.max(high)):.3g}) exceeds the "
                    f"float32 range ({_FLOAT32_MAX:.3g})")
        high32 = high.astype(np.float32)
        high32 = np.where(high32 < high, np.nextafter(high32, np.float32(np.inf)), high32)
        low32 = -high32
        low32[2] = 0.0  # ball_x
        return low32.astype(np.float32), high32.astype(np.float32)

    def _bounds(self, m: float, noise: float) -> np.ndarray:
        cfg, n = self.config, self.horizon
        steps = self.collisions * n
        vmax, pmax = {}, {}
        with np.errstate(over="ignore", invalid="ignore"):
            for s in SIDES:
                d, p = self._damping[s], cfg.paddle(s)
                g = 1.0 if d == 0 else -math.expm1(-d) / d
                # Σ_{j<T} a^j = (1 - a^T) / (1 - a), a = e^{-δ} (T at δ = 0)
                geometric = float(steps) if d == 0 else math.expm1(-steps * d) / math.expm1(-d)
                vmax[s] = abs(p.velocity) + m * geometric
                pmax[s] = abs(p.position) + g * steps * vmax[s]
            vb = abs(cfg.ball_velocity) + noise + self.collisions * max(vmax.values())
            yb = abs(cfg.ball_position) + noise + steps * vb
            high = np.array([yb, vb, 1.0, 1.0 / n, vmax["left"], pmax["left"],
                             vmax["right"], pmax["right"]], dtype=float)
        return np.where(np.isfinite(high), high, np.inf)

    # ------------------------------------------------------------------ actions

    def control_action(self, inputs: np.ndarray) -> np.ndarray:
        """The action (float64, exact up to rounding) for the inputs ``[u_left, u_right]``
        (m/step²), control mode."""
        return np.asarray(inputs, dtype=float) / self.max_input

    def attention_action(self, attention: np.ndarray, velocity_attention: float = 0.0
                         ) -> np.ndarray:
        """The action (float64) for the attention ``q_p[2..N]`` and ``q_v[N]``, attention
        mode (the inverse of ``q = attention_high * (a + 1) / 2``)."""
        q = np.append(np.asarray(attention, dtype=float), float(velocity_attention))
        return 2.0 * q / self.attention_high - 1.0

    def _decode(self, action: object) -> np.ndarray:
        """The action as a float64 vector in the space (clipped), or a ValueError."""
        if np.iscomplexobj(action):
            raise ValueError(f"PongEnv.step: the action must be real, got a complex "
                             f"{np.asarray(action).dtype} array")
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"PongEnv.step: the action must be a real array of shape "
                             f"{self.action_space.shape}, got {action!r}") from None
        if a.size != self.action_space.shape[0]:
            raise ValueError(f"PongEnv.step: the action must have shape "
                             f"{self.action_space.shape}, got {a.shape}")
        a = a.reshape(self.action_space.shape)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"PongEnv.step: the action must be finite, got {a!r}")
        # actions outside [-1, 1] are clipped to it (docs/environment.md)
        return np.clip(a, -1.0, 1.0)

    # ------------------------------------------------------------------ state

    def _reset_state(self, ball_y: float, ball_v: float) -> None:
        cfg = self.config
        self._x = {s: (float(cfg.paddle(s).velocity), float(cfg.paddle(s).position))
                   for s in SIDES}
        self._ball_y, self._ball_v = ball_y, ball_v
        self._side = cfg.toward  # receiving paddle
        self._t = 1  # step of the current flight
        self._hits = 0
        self._done = False
        # for the frames: the paths of the flight in progress / the last flight
        self._trail: dict[str, list[float]] = {k: [] for k in ("left", "right", "ball", "t")}
        self._shown_attention = np.zeros(self.horizon)
        self._shown_inputs = np.zeros((self.horizon, 2))
        self._record()

    def _record(self) -> None:
        if self.render_mode is None:
            return
        if self._t == 1:
            for v in self._trail.values():
                v.clear()
        self._trail["left"].append(self._x["left"][1])
        self._trail["right"].append(self._x["right"][1])
        self._trail["ball"].append(self._ball_y)
        self._trail["t"].append(self._t)

    def _ball_x(self) -> tuple[float, float]:
        n = self.horizon
        if self._side == "right":  # the fraction of the court covered at step t, as the rally
            return self._t / n, 1.0 / n
        return 1.0 - self._t / n, -1.0 / n

    def _state(self) -> np.ndarray:
        bx, bvx = self._ball_x()
        (vl, pl), (vr, pr) = self._x["left"], self._x["right"]
        return np.array([self._ball_y, self._ball_v, bx, bvx, vl, pl, vr, pr], dtype=float)

    def _info(self, state: np.ndarray, **extra: Any) -> dict[str, Any]:
        info = {"t": self._t, "receiving": self._side, "hits": self._hits,
                "collision": self._hits + 1, "hit": False, "attention_cost": 0.0,
                "control_cost": 0.0, "state": state}
        info.update(extra)
        return info

    # ------------------------------------------------------------------ API

    def reset(self, *, seed: int | None = None,
              options: Mapping[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        y, v = float(self.config.ball_position), float(self.config.ball_velocity)
        if self.initial_noise > 0:
            dy, dv = self.np_random.uniform(-self.initial_noise, self.initial_noise, size=2)
            y, v = y + float(dy), v + float(dv)
        self._reset_state(y, v)
        state = self._state()
        if self._renderer is not None:
            self._renderer.reset()
        if self.render_mode == "human":
            self.render()
        return state.astype(np.float32), self._info(state)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._done:
            raise RuntimeError("PongEnv.step called after the episode ended; call reset()")
        a = self._decode(action)
        out = self._step_control(a) if self.action_mode == "control" else \
            self._step_attention(a)
        if self.render_mode == "human":
            self.render()
        return out

    def _collide(self) -> tuple[bool, float]:
        """The collision at ``t = N`` (eq. 7): ``(hit, E)``; on a hit the ball's vertical
        velocity gains the receiving paddle's ``x_v[N]``."""
        v, p = self._x[self._side]
        err = self._ball_y - p
        eps = self.config.margin  # the rally's test (bimanual._codes.margin_tolerance)
        hit = abs(err) <= eps + margin_tolerance(eps, max(abs(self._ball_y), abs(p)))
        if hit:
            ball = collide(np.array([self._ball_v, 0.0, self._ball_y, 0.0]), v)
            self._ball_v = float(ball[0])  # eq. (7); the step of eq. (8) is taken after
        return hit, err

    def _outside(self, *positions: float) -> bool:
        lim = self.workspace
        return lim is not None and any(abs(p) > lim for p in positions)

    def _finish(self, event: str, attention_cost: float, control_cost: float,
                hit: bool | None = None, **extra: Any
                ) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Count the hit, charge the step, end the episode at a miss, outside the
        workspace or at the budget. ``hit`` defaults to ``event == "hit"`` (a hit can end
        outside the workspace in control mode)."""
        hit = event == "hit" if hit is None else hit
        terminated = event in ("miss", "out_of_workspace")
        if hit:
            self._hits += 1
        # the collisions of the budget forfeited (a missed one included)
        penalty = self.miss_penalty * (self.collisions - self._hits) if terminated else 0.0
        truncated = hit and self._hits >= self.collisions and not terminated
        self._done = terminated or truncated
        reward = (-(self.attention_weight * attention_cost + self.control_weight * control_cost)
                  + self.hit_reward * hit - penalty)
        state = self._state()
        info = self._info(state, attention_cost=float(attention_cost),
                          control_cost=float(control_cost), event=event, hit=hit,
                          penalty=float(penalty), **extra)
        if hit:
            info["collision"] = self._hits  # the collision just made
        return state.astype(np.float32), float(reward), bool(terminated), bool(truncated), info

    def _advance(self, side: str, u: float) -> None:
        """One step of eq. (1), ``x[t+1] = A x[t] + B u[t]`` (``A^1 x`` by the closed form
        the rally uses, :func:`bimanual.model.dynamics.coast`, at ``j = 1``)."""
        v, p = self._x[side]
        decay, drift = self._powers[side]
        self._x[side] = (float(decay[1]) * v + u, p + float(drift[1]) * v)

    def _step_control(self, a: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        u = {"left": self.max_input * float(a[0]), "right": self.max_input * float(a[1])}
        control_cost = sum(self._penalty[s] * u[s] ** 2 for s in SIDES)
        extra: dict[str, Any] = {"side": self._side, "input": np.array([u["left"],
                                                                        u["right"]])}
        if self.render_mode is not None:
            self._shown_inputs[self._t - 1] = (u["left"], u["right"])
        hit = False
        if self._t == self.horizon:
            hit, err = self._collide()
            extra["error"] = float(err)
            if not hit:  # the rally ends at the miss: the input is not applied (no cost)
                return self._finish("miss", 0.0, 0.0, **extra)
            self._side = _other(self._side)
            self._t = 0
        for s in SIDES:
            self._advance(s, u[s])
        self._ball_y += self._ball_v  # eq. (5) in the flight, eq. (8) after the hit
        self._t += 1
        if self.render_mode is not None:
            if self._t == 1:
                self._shown_inputs[:] = 0.0
            self._record()
        event = "hit" if hit else "flight"
        if self._outside(self._x["left"][1], self._x["right"][1]):
            event = "out_of_workspace"
        return self._finish(event, 0.0, control_cost, hit=hit, **extra)

    def flight_plan(self, attention: np.ndarray, velocity_attention: float
                    ) -> tuple[np.ndarray, np.ndarray]:
        r"""The lower layer at ``t = 1`` of the current flight (eq. 9 with eq. 2): the
        receiving paddle's inputs ``u[1..N-1]`` (m/step², limited to ``±max_input``) and
        states ``x[2..N]`` (stacked ``[x_v, x_p]``) for ``q_p[2..N]`` and ``q_v[N]``."""
        cfg, n, side = self.config, self.horizon, self._side
        other = _other(side)
        v1, p1 = self._x[side]
        attention = np.asarray(attention, dtype=float)
        # the rows of the plan: the scenario's free steps, widened to every step with attention
        # (rows of weight zero do not change eq. 9), and q_v[N]'s row with coordination: the
        # rally's own rows, so that the paper's policy executes exactly the rally's plan
        k = n - 1 if cfg.attention_dims is None else int(cfg.attention_dims)
        nz = np.flatnonzero(attention > 0)
        if nz.size:
            k = max(k, n - 1 - int(nz[0]))
        has = n >= 3 and (cfg.coordination or velocity_attention > 0)
        oc = None
        if has:  # eq. (18): v_d aims the return at the opposing paddle's coasting x_p[N]
            vo, po = self._x[other]
            target = po if cfg.idle_paddle == "hold" else (  # held, or coasting j = N-1
                po + float(self._powers[other][1][n - 1]) * vo)
            oc = np.array([self._damping[other], self._penalty[other], target,
                           cfg.coordination_margin, cfg.centering, 0.0])
        tc = np.array([self._damping[side], self._penalty[side], cfg.margin, np.inf, v1, p1,
                       self._ball_y, self._ball_v])
        w = attention[n - 1 - k:]
        if has:
            w = np.append(w, float(velocity_attention))
        u, xv, xp = execute_plan(n, k, tc, oc, w)  # eq. (9), then eq. (2)
        x = np.empty(2 * (n - 1))
        x[0::2], x[1::2] = xv, xp
        a_bar, b_bar = self._lifted[side]
        x1 = np.array([v1, p1])
        m = self.max_input
        if np.any(np.abs(u) > m):  # the actuator bound
            u = np.clip(u, -m, m)
            x = a_bar @ x1 + b_bar @ u  # eq. (2)
        return u, x

    def _step_attention(self, a: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        n, side = self.horizon, self._side
        other = _other(side)
        q = self.attention_high * (a + 1.0) * 0.5
        qp, qv = q[: n - 1], float(q[n - 1])
        u, x = self.flight_plan(qp, qv)
        attention_cost = float(qp @ qp)
        control_cost = self._penalty[side] * float(u @ u)
        extra: dict[str, Any] = {"side": side, "velocity_attention": qv, "input": u}
        # the idle paddle over t = 1..N+1 (A^j x, j = 0..N), or held at rest (reading note 6)
        vo, po = self._x[other]
        if self.config.idle_paddle == "hold":
            idle_v, idle_p = np.zeros(n + 1), np.full(n + 1, po)
        else:
            decay, drift = self._powers[other]
            idle_v, idle_p = decay * vo, po + drift * vo  # coast, j = 0..N
        own_p = np.concatenate([[self._x[side][1]], x[1::2]])
        if self.render_mode is not None:
            self._shown_attention = q.copy()
            self._trail["t"][:] = list(range(1, n + 1))
            self._trail[side][:] = own_p.tolist()
            self._trail[other][:] = idle_p[:n].tolist()
            self._trail["ball"][:] = ball_positions(self._ball_y, self._ball_v, n).tolist()
        # the rally's rule (outside_workspace): both paddles over the flight's steps 1..N
        if self.workspace is not None and bool(outside_workspace(
                np.stack([own_p, idle_p[:n]]), self.workspace)[0]):
            return self._finish("out_of_workspace", attention_cost, control_cost, **extra)
        self._x[side] = (float(x[-2]), float(x[-1]))  # x[N]
        self._x[other] = (float(idle_v[n - 1]), float(idle_p[n - 1]))
        self._ball_y += (n - 1) * self._ball_v  # eq. (5): y[N]
        self._t = n
        hit, err = self._collide()
        extra["error"] = float(err)
        if not hit:
            return self._finish("miss", attention_cost, control_cost, **extra)
        # the first step of the next flight: zero input (eq. 1), the ball's step (eq. 8)
        if self.config.idle_paddle == "hold":
            self._x[side] = (0.0, self._x[side][1])
        else:
            self._advance(side, 0.0)
        self._x[other] = (float(idle_v[n]), float(idle_p[n]))
        self._ball_y += self._ball_v
        self._side, self._t = other, 1
        return self._finish("hit", attention_cost, control_cost, **extra)

    # ------------------------------------------------------------------ frames

    def render(self) -> np.ndarray | None:
        """The current frame: an ``(H, W, 3)`` uint8 array (``rgb_array``), or shown in a
        window (``human``, returns None). See :mod:`bimanual.envs.frames`."""
        if self.render_mode is None:
            gym.logger.warn("PongEnv.render called without a render_mode; pass "
                            "render_mode='rgb_array' or 'human' to gym.make")
            return None
        from .frames import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self)
        frame = self._renderer.frame()
        if self.render_mode == "human":
            self._renderer.show(frame)
            return None
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
