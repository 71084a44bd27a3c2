r"""Multi-collision rallies (paper §V-C): the two-layer controller at every collision.

Timeline of one rally (PAPER_NOTES, notation and items 6, 12)
------------------------------------------------------------
Flights alternate between the paddles. In flight ``i`` the *receiving* paddle starts at its
state ``x[1]`` (the step right after the previous collision), plans with the upper layer
(eq. 10 without coordination, eq. 24 with it) and executes the lower layer's input
``u[1..N-1]`` (eq. 9). The other paddle gets no input and coasts under its own dynamics.
At ``t = N`` the ball's vertical velocity gains the receiving paddle's velocity (eq. 7) and
the ball moves one step (eq. 8), which is ``t = 1`` of the next flight. A rally ends with
``miss`` when ``|E| > ε`` at a collision and with ``infeasible`` when the upper problem has
no admissible point (ball out of reach), each with the reason; otherwise ``completed``.

Per collision the rally records the side, ``q_p``, ``q_vR[N]``, ``\hat q``, the attention cost
``q_p^T q_p``, the control cost ``r u^T u``, the error ``E`` and the paddle movement
``Δx_p[i] = x_p[N_i] - x_p[N_{i-1}+1]`` (Fig. 6 caption) of the receiving paddle, and the
ball's state.

:func:`simulate_rallies` runs many rallies in lockstep: at each collision index the plans of
all live rallies are solved in one batched call.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .attention import Coordination, SolverOptions, TrackingTask, solve_many
from .dynamics import paddle_matrices
from .results import AttentionResult, Status

__all__ = ["PaddleConfig", "RallyConfig", "CollisionRecord", "RallyResult", "simulate_rally",
           "simulate_rallies"]

SIDES = ("left", "right")


def _other(side: str) -> str:
    return "left" if side == "right" else "right"


@dataclass(frozen=True)
class PaddleConfig:
    """One paddle: damping ``δ`` (1/step), control penalty ``r`` and initial state at ``t = 1``
    of the first flight (position m, velocity m/step)."""

    damping: float = 1.0
    control_penalty: float = 1.0
    position: float = 0.0
    velocity: float = 0.0


@dataclass(frozen=True)
class RallyConfig:
    """A rally scenario (§V-C). Field names follow the TOML schema (``docs/scenarios.md``).

    ``coordination_margin`` is ``ε_c`` of eq. (20) (larger = weaker coordination) and
    ``centering`` the fraction ``c`` of the opposing paddle's position aimed at (eq. 18).
    """

    name: str = "rally"
    collisions: int = 40
    horizon: int = 10
    margin: float = 0.03
    attention_dims: int | None = 4
    max_attention: float | None = None
    coordination: bool = True
    coordination_margin: float = 0.03
    centering: float = 1.0
    left: PaddleConfig = field(default_factory=PaddleConfig)
    right: PaddleConfig = field(default_factory=PaddleConfig)
    ball_position: float = 0.0
    ball_velocity: float = 0.03
    toward: str = "right"
    description: str = ""

    def __post_init__(self) -> None:
        if int(self.collisions) < 1:
            raise ValueError(f"RallyConfig.collisions must be >= 1, got {self.collisions}")
        if self.toward not in SIDES:
            raise ValueError(f"RallyConfig.toward must be 'left' or 'right', got {self.toward!r}")
        # validates horizon, margins, dims and paddle parameters with field names
        for side in SIDES:
            p: PaddleConfig = getattr(self, side)
            TrackingTask(horizon=self.horizon, damping=p.damping,
                         control_penalty=p.control_penalty, margin=self.margin,
                         paddle_position=p.position, paddle_velocity=p.velocity,
                         attention_dims=self.attention_dims, max_attention=self.max_attention)
        Coordination(1.0, 1.0, 0.0, self.coordination_margin, self.centering)
        if self.coordination and self.horizon < 3:
            raise ValueError("RallyConfig.horizon must be >= 3 with coordination (with horizon "
                             "2 no input reaches x_p[N])")

    def paddle(self, side: str) -> PaddleConfig:
        return self.left if side == "left" else self.right


@dataclass(frozen=True)
class CollisionRecord:
    """One flight and its collision."""

    index: int
    side: str
    attention: np.ndarray  # q_p[2..N]
    velocity_attention: float  # q_v[N]
    estimated_next_attention: float  # q_hat of eq. (20)
    attention_cost: float  # q_p^T q_p
    control_cost: float  # r u^T u
    error: float  # E at the collision (m)
    paddle_movement: float  # Δx_p (m)
    ball_position: float  # vertical ball position at the collision (m)
    ball_velocity_in: float  # vertical velocity before the hit (m/step)
    ball_velocity_out: float  # vertical velocity after the hit (m/step)
    paddle_velocity: float  # x_v[N] of the receiving paddle (m/step)
    status: str
    iterations: int
    solution: AttentionResult = field(repr=False, compare=False)

    def to_dict(self) -> dict:
        return {
            "index": self.index, "side": self.side,
            "attention_cost": self.attention_cost,
            "velocity_attention": self.velocity_attention,
            "estimated_next_attention": self.estimated_next_attention,
            "control_cost": self.control_cost, "error": self.error,
            "paddle_movement": self.paddle_movement,
            "ball": {"position": self.ball_position, "velocity": self.ball_velocity_out,
                     "incoming_velocity": self.ball_velocity_in},
            "paddle_velocity": self.paddle_velocity,
            "attention": [float(v) for v in self.attention],
            "status": self.status, "iterations": self.iterations,
        }


@dataclass(frozen=True)
class RallyResult:
    """A simulated rally: one :class:`CollisionRecord` per attempted collision.

    ``trajectory`` holds the per-step states for animation: arrays ``t`` (global step),
    ``left`` and ``right`` (paddle positions, m), ``ball_y`` (m), ``ball_x`` (horizontal
    position as a fraction of the court, 0 = left paddle, 1 = right paddle), and
    ``attention`` (the receiving paddle's ``q_p[t]`` at each step, 0 for ``t = 1``).
    """

    config: RallyConfig
    ended: str  # "completed" | "miss" | "infeasible"
    message: str
    collisions: tuple[CollisionRecord, ...]
    trajectory: dict[str, np.ndarray] = field(repr=False, compare=False)

    @property
    def survived(self) -> int:
        """Number of successful collisions."""
        return sum(1 for c in self.collisions if c.status in ("optimal", "not_converged"))

    def totals(self, first: int | None = None) -> dict[str, float]:
        """Sum of attention and control cost over the first ``first`` collisions (Table II)."""
        cs = self.collisions[:first] if first else self.collisions
        return {"attention": float(sum(c.attention_cost for c in cs)),
                "control": float(sum(c.control_cost for c in cs))}

    def series(self, name: str) -> np.ndarray:
        """A per-collision quantity as an array, e.g. ``series("attention_cost")``."""
        return np.array([getattr(c, name) for c in self.collisions], dtype=float)

    def to_dict(self) -> dict:
        return {"scenario": self.config.name, "ended": self.ended, "message": self.message,
                "collisions": [c.to_dict() for c in self.collisions]}


@dataclass
class _State:
    config: RallyConfig
    x: dict[str, np.ndarray]  # paddle states at t = 1 of the current flight
    ball_y: float  # vertical position at t = 1 of the current flight
    ball_v: float
    side: str  # receiving side
    records: list[CollisionRecord] = field(default_factory=list)
    ended: str | None = None
    message: str = ""
    traj: dict[str, list[float]] = field(default_factory=lambda: {
        "t": [], "left": [], "right": [], "ball_y": [], "ball_x": [], "attention": []})


def _coast(damping: float, x: np.ndarray, steps: int) -> np.ndarray:
    a, _ = paddle_matrices(damping)
    return np.linalg.matrix_power(a, steps) @ x


def _plan(st: _State) -> tuple[TrackingTask, Coordination | None]:
    cfg, side = st.config, st.side
    me, other = cfg.paddle(side), cfg.paddle(_other(side))
    x = st.x[side]
    task = TrackingTask(
        horizon=cfg.horizon, damping=me.damping, control_penalty=me.control_penalty,
        margin=cfg.margin, paddle_position=float(x[1]), paddle_velocity=float(x[0]),
        ball_position=st.ball_y, ball_velocity=st.ball_v, attention_dims=cfg.attention_dims,
        max_attention=cfg.max_attention)
    coord = None
    if cfg.coordination:
        # the opposing paddle coasts; its position at t = N is what the plan aims at (eq. 17)
        x_other_n = _coast(other.damping, st.x[_other(side)], cfg.horizon - 1)
        coord = Coordination(damping=other.damping, control_penalty=other.control_penalty,
                             position=float(x_other_n[1]), margin=cfg.coordination_margin,
                             centering=cfg.centering)
    return task, coord


def _advance(st: _State, task: TrackingTask, res: AttentionResult) -> None:
    cfg, side = st.config, st.side
    n = cfg.horizon
    other = _other(side)
    index = len(st.records) + 1
    y = task.ball_trajectory()
    if res.status is Status.INFEASIBLE:
        st.ended, st.message = "infeasible", f"collision {index} ({side}): {res.message}"
        st.records.append(_record(index, side, task, res, math.nan, y[-1], st.ball_v, "infeasible"))
        return
    # executed trajectory of the receiving paddle (eq. 2 with the planned input)
    xs = np.column_stack([np.r_[task.paddle_velocity, res.paddle_velocity],
                          np.r_[task.paddle_position, res.paddle_position]])
    a_o, _ = paddle_matrices(cfg.paddle(other).damping)
    xo = [st.x[other]]
    for _ in range(n - 1):
        xo.append(a_o @ xo[-1])
    t0 = (index - 1) * n
    for t in range(n):
        st.traj["t"].append(t0 + t + 1)
        st.traj[side].append(float(xs[t, 1]))
        st.traj[other].append(float(xo[t][1]))
        st.traj["ball_y"].append(float(y[t]))
        frac = (t + 1) / n  # fraction of the court covered at step t+1 of the flight
        st.traj["ball_x"].append(frac if side == "right" else 1.0 - frac)
        st.traj["attention"].append(0.0 if t == 0 else float(res.attention[t - 1]))
    err = float(y[-1] - xs[-1, 1])
    movement = float(xs[-1, 1] - xs[0, 1])
    # the hit succeeds whenever |E| <= margin; a plan the solver could not certify as optimal
    # is still executed (its status is recorded)
    ok = abs(err) <= cfg.margin * (1 + 1e-9)
    status = res.status.label if ok else "miss"
    st.records.append(_record(index, side, task, res, movement, y[-1], st.ball_v, status,
                              xs[-1, 0], err))
    if not ok:
        st.ended = "miss"
        st.message = (f"collision {index} ({side}): the paddle missed the ball by |E| = "
                      f"{abs(err):.4g} m > margin {cfg.margin:g} ({res.message})")
        return
    # eq. (7)-(8): the hit, then one step to t = 1 of the next flight
    v_out = st.ball_v + float(xs[-1, 0])
    st.ball_y = float(y[-1] + v_out)
    st.ball_v = v_out
    a_s, _ = paddle_matrices(cfg.paddle(side).damping)
    st.x = {side: a_s @ xs[-1], other: a_o @ xo[-1]}
    st.side = other


def _record(index, side, task, res, movement, y_n, v_in, status, v_paddle=math.nan,
            err=None) -> CollisionRecord:
    v_out = v_in + v_paddle if math.isfinite(v_paddle) else math.nan
    return CollisionRecord(
        index=index, side=side, attention=np.asarray(res.attention),
        velocity_attention=res.velocity_attention,
        estimated_next_attention=res.estimated_next_attention, attention_cost=res.cost,
        control_cost=res.control_cost, error=res.error if err is None else err,
        paddle_movement=movement, ball_position=float(y_n), ball_velocity_in=float(v_in),
        ball_velocity_out=float(v_out), paddle_velocity=float(v_paddle), status=status,
        iterations=res.iterations, solution=res)


def simulate_rallies(
    configs: Sequence[RallyConfig],
    collisions: int | None = None,
    options: SolverOptions | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[RallyResult]:
    """Run many rallies in lockstep; at each collision all live plans are solved in one batch.

    Parameters
    ----------
    configs : sequence of RallyConfig
    collisions : int, optional
        Overrides every config's ``collisions``.
    options : SolverOptions, optional
    progress : callable, optional
        Called with the number of collisions just completed (for progress bars).
    """
    states = []
    for cfg in configs:
        states.append(_State(
            config=cfg,
            x={s: np.array([cfg.paddle(s).velocity, cfg.paddle(s).position], dtype=float)
               for s in SIDES},
            ball_y=float(cfg.ball_position), ball_v=float(cfg.ball_velocity), side=cfg.toward))
    limits = [int(collisions if collisions is not None else c.collisions) for c in configs]
    i = 0
    while True:
        live = [s for s, lim in zip(states, limits, strict=False) if s.ended is None and len(s.records) < lim]
        if not live:
            break
        plans = [_plan(s) for s in live]
        results = solve_many([p[0] for p in plans], [p[1] for p in plans], options)
        for s, (task, _c), res in zip(live, plans, results, strict=False):
            _advance(s, task, res)
        i += 1
        if progress is not None:
            progress(len(live))
    out = []
    for s, _lim in zip(states, limits, strict=False):
        ended = s.ended or "completed"
        msg = s.message or f"completed {len(s.records)} collisions without a miss"
        traj = {k: np.asarray(v, dtype=float) for k, v in s.traj.items()}
        out.append(RallyResult(s.config, ended, msg, tuple(s.records), traj))
    return out


def simulate_rally(config: RallyConfig, collisions: int | None = None,
                   options: SolverOptions | None = None) -> RallyResult:
    """Simulate one rally (see :func:`simulate_rallies`)."""
    return simulate_rallies([config], collisions, options)[0]
