r"""Juggling: rallies with several balls between the two paddles (docs/juggling.md).

The paper's rally (§V-C, :mod:`.simulator`) with ``K`` balls (``K = 1 … 5``). Every ball has
the paper's dynamics (eqs. 5–8): flights of ``N`` steps, its vertical velocity changed only
at a hit (eq. 7), one step after the hit the first step of its next flight (eq. 8), towards
the other paddle. Ball ``j`` is launched ``offsets[j]`` steps after ball 0, so the hits at
one paddle can follow each other closer than one flight.

Timeline (one global step ``τ = 1, 2, ...``; at each step, in this order):

0. **Workspace.** A paddle outside ``[-L, L]`` at ``τ`` ends the rally ``out_of_workspace``
   at the collision due next (the first hit at or after ``τ``), recorded with the values of
   the plan running for it, after the plans of step 2 are made (the end rule of
   :func:`.simulator.outside_workspace`, read step by step).
1. **Hits.** A ball whose flight ends at ``τ`` meets the receiving paddle's state at ``τ``:
   ``|E| <= ε`` (to :func:`bimanual._codes.margin_tolerance`) is a hit, else the rally ends
   with ``miss``.
2. **Plans.** A paddle towards which a flight starts at ``τ`` plans from its state at ``τ``
   the ``N - 1`` inputs of eq. (9) for every ball flying towards it whose hit falls in the
   window (plan steps ``2..N``; the new ball's at ``N``): the multi-target plan of
   :func:`bimanual.attention.juggling.solve_plan`, one margin per ball, the coordination of
   eq. (24) per ball (the opposing paddle's predicted position at that ball's hit: its own
   plan, or coasting after it) and the per-step capacity. The new plan replaces the old one
   (receding horizon). An infeasible plan ends the rally.
3. **Idle paddles.** A paddle without a plan running coasts under its dynamics (or, with
   ``idle_paddle = "hold"``, holds its position at rest), from the state where its last plan
   ended; it is anchored afresh at every step where a flight starts, so that one ball
   reproduces :mod:`.simulator`'s arithmetic.

Per hit the rally records, for the ball and the receiving paddle: the attention the
paddle actually paid on that ball (``q_j[t]`` of the plan running at each step of the
ball's flight), its ``q_v`` and ``\hat q`` at the hit, the attention cost
``Σ_t q_j[t]^2``, the control cost ``r Σ u^2`` the paddle spent since its previous hit, the
error, the paddle movement ``Δx_p = x_p[hit] - x_p[flight start]`` (Fig. 6 caption) and the
ball's state. Per plan it records each ball's attention and its rank (0: the
next ball due). With one ball every plan is the paper's task, solved by the same computation
as :func:`.simulator.simulate_rally`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._codes import ESTIMATE_CODES, MAX_BALLS, OPPOSING_COLUMNS, TASK_COLUMNS, margin_tolerance
from .._errors import TaskError
from ..attention.solver import solve_plan_columns
from ..config import SIDES, RallyConfig, SolverOptions, layout_columns
from ..model.dynamics import coast, collide
from ..results import Status
from ..results.rally import HIT_FIELDS, NOT_MADE, PLAN_FIELDS, JugglingResult
from .simulator import outside_workspace, workspace_message

__all__ = ["JugglingConfig", "JugglingResult", "simulate_juggling", "simulate_jugglings",
           "JUGGLING_ESTIMATES", "NOT_MADE", "spread_offsets", "load_juggling", "parse_juggling", "juggling_names",
           "is_juggling", "HIT_FIELDS", "PLAN_FIELDS"]

#: the readings of eq. (24) a juggling plan supports (one charge per ball)
JUGGLING_ESTIMATES = ("clamped", "signed")


@dataclass(frozen=True)
class JugglingConfig:
    r"""A juggling rally: the paper's rally (``rally``: paddles, horizon, margins,
    coordination, readings, the first ball) with more balls.

    Parameters
    ----------
    rally : RallyConfig
        Ball 0 is the rally's ball; ``rally.collisions`` counts the hits of all balls.
    offsets : tuple of int
        Launch step of each ball after ball 0's (steps; ``offsets[0] = 0``). Distinct modulo
        the horizon ``N``: at most one ball's hit per step.
    positions, velocities : tuple of float, optional
        Each ball's start position (m) and vertical velocity (m/step); default ball 0's.
    towards : tuple of str, optional
        The paddle each ball flies to first; default alternating from ``rally.toward``.
    capacity : float, optional
        The per-step attention capacity ``Σ_j q_j[t] <= Q_max`` (none by default).
    """

    rally: RallyConfig
    offsets: tuple[int, ...] = (0,)
    positions: tuple[float, ...] | None = None
    velocities: tuple[float, ...] | None = None
    towards: tuple[str, ...] | None = None
    capacity: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.rally, RallyConfig):
            raise TaskError("rally", f"must be a RallyConfig, got {type(self.rally).__name__}",
                            record="JugglingConfig")
        off = tuple(self.offsets)
        k = len(off)
        if not 1 <= k <= MAX_BALLS:
            raise TaskError("offsets", f"must give 1..{MAX_BALLS} balls, got {k}",
                            record="JugglingConfig")
        if any(isinstance(o, bool) or not isinstance(o, (int, np.integer)) or o < 0
               for o in off) or off[0] != 0:
            raise TaskError("offsets", f"must be integers >= 0 starting with 0, got {list(off)}",
                            record="JugglingConfig")
        n = self.rally.horizon
        if len({int(o) % n for o in off}) != k:
            raise TaskError("offsets", f"must be distinct modulo the horizon {n} (one hit "
                            f"per step), got {list(off)}", record="JugglingConfig")
        object.__setattr__(self, "offsets", tuple(int(o) for o in off))
        for name, default in (("positions", self.rally.ball_position),
                              ("velocities", self.rally.ball_velocity)):
            val = getattr(self, name)
            val = (default,) * k if val is None else tuple(float(v) for v in val)
            if len(val) != k or not all(math.isfinite(v) for v in val):
                raise TaskError(name, f"must give {k} finite numbers, got {list(val)}",
                                record="JugglingConfig")
            object.__setattr__(self, name, val)
        tw = self.towards
        if tw is None:
            first = SIDES.index(self.rally.toward)
            tw = tuple(SIDES[(first + j) % 2] for j in range(k))
        tw = tuple(tw)
        if len(tw) != k or any(t not in SIDES for t in tw):
            raise TaskError("towards", f"must give {k} of {', '.join(SIDES)}, got {list(tw)}",
                            record="JugglingConfig")
        object.__setattr__(self, "towards", tw)
        if self.capacity is not None and not (math.isfinite(self.capacity)
                                              and self.capacity > 0):
            raise TaskError("capacity", f"must be a positive number, got {self.capacity!r}",
                            record="JugglingConfig")
        if self.rally.estimate not in JUGGLING_ESTIMATES:
            raise TaskError("rally.estimate", f"must be one of {', '.join(JUGGLING_ESTIMATES)}"
                            f" for juggling, got {self.rally.estimate!r}",
                            record="JugglingConfig")

    @property
    def balls(self) -> int:
        return len(self.offsets)

    @property
    def name(self) -> str:
        return self.rally.name


def spread_offsets(balls: int, horizon: int) -> tuple[int, ...]:
    """Launch offsets ``j * (N // K)``: the balls spread over one flight (distinct modulo
    ``N`` for ``K <= N``)."""
    step = max(horizon // balls, 1)
    return tuple(j * step for j in range(balls))


class _Paddle:
    """One paddle: its plan (states at ``start .. start + N - 1``, inputs, weights per
    ball) or, idle, its anchor ``(t0, v, p)`` (the state it coasts or holds from)."""

    def __init__(self, damping: float, penalty: float, velocity: float, position: float,
                 hold: bool) -> None:
        self.d, self.r, self.hold = damping, penalty, hold
        self.anchor = (1, velocity, position)
        self.plan: dict | None = None
        self.spent = 0.0  # r Σ u^2 executed since its previous hit

    def _idle_from(self) -> tuple[int, float, float]:
        p = self.plan
        if p is not None:  # a finished plan: idle from its last state
            return p["end"], float(p["v"][-1]), float(p["p"][-1])
        return self.anchor

    def state(self, t: int) -> tuple[float, float]:
        """``(velocity, position)`` at step ``t`` (a plan's, or coasting / held)."""
        p = self.plan
        if p is not None and p["start"] <= t <= p["end"]:
            i = t - p["start"]
            return float(p["v"][i]), float(p["p"][i])
        t0, v0, p0 = self._idle_from()
        if t == t0:
            return v0, p0
        if self.hold:  # idle_paddle = "hold": at rest where it was
            return 0.0, p0
        v, x = coast(self.d, v0, p0, t - t0)
        return float(v), float(x)

    def settle(self, t: int) -> None:
        """At a step where a flight starts: a finished plan ends, an idle paddle is
        re-anchored at ``t`` (module docstring)."""
        p = self.plan
        if p is not None and t > p["end"]:
            self.anchor = self._idle_from()
            self.plan = None
        if self.plan is None and t > self.anchor[0]:
            v, x = self.state(t)
            self.anchor = (t, v, x)

    def input(self, t: int) -> float:
        p = self.plan
        if p is not None and p["start"] <= t < p["end"]:
            return float(p["u"][t - p["start"]])
        return 0.0

    def weight(self, t: int, ball: int) -> float:
        p = self.plan
        if p is not None and ball in p["balls"] and p["start"] < t <= p["end"]:
            return float(p["q"][p["balls"].index(ball), t - p["start"] - 1])
        return 0.0


class _Ball:
    def __init__(self, launch: int, position: float, velocity: float, side: int,
                 n: int) -> None:
        self.launch = launch
        self.start, self.y1, self.vy, self.side = launch, position, velocity, side
        self.paid = np.zeros(n - 1)  # q_j[t] executed at its flight steps t = 2..N
        self.x_start = math.nan  # the receiving paddle's position at the flight's step 1

    def at(self, t: int) -> float:
        return self.y1 + (t - self.start) * self.vy

    def hit_step(self, n: int) -> int:
        return self.start + n - 1


def simulate_juggling(config: JugglingConfig, collisions: int | None = None,
                      options: SolverOptions | None = None) -> JugglingResult:
    """Simulate one juggling rally (module docstring).

    Parameters
    ----------
    config : JugglingConfig
    collisions : int, optional
        Hits of all balls; overrides ``config.rally.collisions``.
    options : SolverOptions, optional
    """
    return simulate_jugglings([config], collisions, options)[0]


def simulate_jugglings(configs: Sequence[JugglingConfig], collisions: int | None = None,
                       options: SolverOptions | None = None) -> list[JugglingResult]:
    """Simulate juggling rallies; the plans due at one step are solved in one batched call
    per ``(N, k, coordination)`` group across the rallies (lockstep)."""
    configs = list(configs)
    for i, c in enumerate(configs):
        if not isinstance(c, JugglingConfig):
            raise TypeError(f"simulate_jugglings: configs[{i}] must be a JugglingConfig, got "
                            f"{type(c).__name__}")
    if collisions is not None and (isinstance(collisions, bool) or not isinstance(
            collisions, (int, np.integer)) or collisions < 1):
        raise ValueError(f"collisions must be an integer >= 1, got {collisions!r}")
    runs = [_Run(c, int(collisions if collisions is not None else c.rally.collisions))
            for c in configs]
    t = 1
    while any(r.live for r in runs):
        active = [r for r in runs if r.live]
        for r in active:
            r.attend(t)
            r.check(t)
            r.hits(t)
        due = [(r, side) for r in active if r.live for side in r.starting(t)]
        groups: dict[tuple, list] = {}
        for r, side in due:
            groups.setdefault(r.key, []).append((r, side))
        for key, items in groups.items():
            _plan_group(key, items, t, options)
        for r in active:  # (a rally that ended at this step records it too)
            if r.live and r.exit is not None:
                r.leave(t)
            r.advance(t)
        t += 1
    return [r.result() for r in runs]


class _Run:
    """The state of one juggling rally."""

    def __init__(self, config: JugglingConfig, limit: int) -> None:
        c = config.rally
        self.config, self.limit = config, limit
        self.n = int(c.horizon)
        self.k = self.n - 1 if c.attention_dims is None else int(c.attention_dims)
        self.key = (self.n, self.k, bool(c.coordination))
        hold = c.idle_paddle == "hold"
        self.paddles = [_Paddle(p.damping, p.control_penalty, p.velocity, p.position, hold)
                        for p in (c.left, c.right)]
        self.balls = [_Ball(1 + o, y, v, SIDES.index(s), self.n) for o, y, v, s in
                      zip(config.offsets, config.positions, config.velocities, config.towards,
                          strict=True)]
        self.live = True
        self.ended: str | None = None
        self.message = ""
        self.records: list[dict] = []
        self.plan_rows: list[dict] = []
        self.plan_count = [0] * len(self.balls)  # plans that included each ball this flight
        self.steps: list[tuple] = []
        self.workspace = math.inf if c.workspace_limit is None else float(c.workspace_limit)
        self.exit: tuple[int, np.ndarray] | None = None  # (step, reach): a paddle outside

    # ----------------------------------------------------------------- events

    def attend(self, t: int) -> None:
        """The attention each ball in flight receives at ``t`` (from the plan running)."""
        for j, b in enumerate(self.balls):
            if b.start < t <= b.hit_step(self.n):
                b.paid[t - b.start - 1] = self.paddles[b.side].weight(t, j)

    def check(self, t: int) -> None:
        """Step 0 of the module docstring: the paddles' positions at ``t`` against the
        workspace (:func:`.simulator.outside_workspace`); the ending waits for the plans."""
        if self.exit is not None or self.workspace == math.inf:
            return
        pos = np.array([[p.state(t)[1]] for p in self.paddles])
        outside, reach = outside_workspace(pos, self.workspace)
        if outside:
            self.exit = (t, reach)

    def _record(self, j: int, t_hit: int, q: np.ndarray, spent: float,
                status: str | None = None) -> tuple[np.ndarray, bool]:
        """Append the record of ball ``j``'s collision at ``t_hit`` from its paddle's state
        there (its plan's, or coasting): ``status`` None judges the hit by the margin.
        Returns the ball's state after the hit (eqs. 6–8) and whether it is within the
        margin."""
        c = self.config.rally
        b = self.balls[j]
        pad = self.paddles[b.side]
        v_n, x_n = pad.state(t_hit)
        y_n = b.at(t_hit)
        err = y_n - x_n
        plan = pad.plan
        scale = max(abs(x_n), abs(b.y1), abs(y_n))
        if plan is not None:
            scale = max(scale, float(np.abs(plan["p"]).max()))
        ok = abs(err) <= c.margin + margin_tolerance(c.margin, scale)
        qv = est = 0.0
        if plan is not None and j in plan["balls"]:
            i = plan["balls"].index(j)
            qv, est = float(plan["qv"][i]), float(plan["est"][i])
        if status is None:
            status = plan["status"] if (plan is not None and ok) else ("miss" if not ok
                                                                       else "optimal")
        after = collide(np.array([b.vy, 1.0, y_n, 0.0]), v_n)
        self.records.append({
            "index": len(self.records) + 1, "ball": j, "side": SIDES[b.side], "step": t_hit,
            "attention": q, "velocity_attention": qv, "estimated_next_attention": est,
            "attention_cost": float(q @ q), "control_cost": spent,
            "error": float(err), "paddle_movement": x_n - b.x_start,
            "ball_position": y_n,
            "ball_velocity_in": b.vy, "ball_velocity_out": float(after[0]),
            "paddle_velocity": v_n, "status": status, "plans": self.plan_count[j]})
        return after, ok

    def hits(self, t: int) -> None:
        """Step 1 of the module docstring: the balls whose flight ends at ``t`` (a paddle
        outside the workspace at ``t``: that collision ends the rally, step 0)."""
        c = self.config.rally
        for j, b in enumerate(self.balls):
            if b.start > t or b.hit_step(self.n) != t:
                continue
            if self.exit is not None:
                self.leave(t)
                return
            pad = self.paddles[b.side]
            after, ok = self._record(j, t, b.paid.copy(), pad.spent)
            pad.spent = 0.0
            b.paid[:] = 0.0
            self.plan_count[j] = 0
            if not ok:
                err = self.records[-1]["error"]
                self._end("miss", f"collision {len(self.records)} (ball {j}, {SIDES[b.side]}):"
                          f" the paddle missed the ball by |E| = {abs(err):.6g} m > margin "
                          f"{c.margin:g}")
                return
            b.start, b.y1, b.vy, b.side = t + 1, float(after[2]), float(after[0]), 1 - b.side
            if len(self.records) >= self.limit:
                self._end("completed", f"completed {len(self.records)} collisions without a "
                          "miss")
                return

    def leave(self, t: int) -> None:
        """Step 0's ending at ``t`` (after the plans of ``t``): the collision due next (the
        first hit at or after ``t``) is recorded ``out_of_workspace`` with the values of the
        plan running for it (as executed to its hit), and the rally ends."""
        t_out, reach = self.exit  # type: ignore[misc]
        n = self.n
        j = min((jb for jb in enumerate(self.balls) if jb[1].start <= t <= jb[1].hit_step(n)),
                key=lambda jb: jb[1].hit_step(n))[0]
        b = self.balls[j]
        pad = self.paddles[b.side]
        t_hit = b.hit_step(n)
        q = b.paid.copy()  # paid up to t, then the running plan's weights to the hit
        for s in range(t + 1, t_hit + 1):
            q[s - b.start - 1] = pad.weight(s, j)
        spent = pad.spent + sum(pad.r * pad.input(s) ** 2 for s in range(t, t_hit))
        self._record(j, t_hit, q, spent, "out_of_workspace")
        side = int(np.argmax(reach > self.workspace))
        p = self.paddles[side].plan
        idle = "" if p is not None and p["start"] <= t_out < p["end"] else " (idle)"
        self._end("out_of_workspace", workspace_message(
            f"collision {len(self.records)} (ball {j}, {SIDES[b.side]}), step {t_out}",
            SIDES[side] + idle, float(reach[side]), self.workspace))

    def starting(self, t: int) -> list[int]:
        """The paddles towards which a flight starts at ``t`` (the paddles settle first)."""
        sides = sorted({b.side for b in self.balls if b.start == t})
        if sides:
            for p in self.paddles:
                p.settle(t)
            for b in self.balls:
                if b.start == t:
                    b.x_start = self.paddles[b.side].state(t)[1]
        return sides

    def plan_balls(self, side: int, t: int) -> tuple[list[int], np.ndarray]:
        """The balls of ``side``'s plan at ``t`` and their rows ``[hit, y1, vy, x_pL]``."""
        idx, rows = [], []
        other = self.paddles[1 - side]
        for j, b in sorted(enumerate(self.balls), key=lambda jb: jb[1].hit_step(self.n)):
            if b.side != side or b.start > t:
                continue
            c = b.hit_step(self.n)
            if t + 1 <= c <= t + self.n - 1:
                idx.append(j)
                rows.append([c - t + 1, b.y1, b.vy, other.state(c)[1]])
        return idx, np.array(rows, dtype=float).reshape(-1, 4)

    def advance(self, t: int) -> None:
        """Execute step ``t``'s inputs and record the step (positions, balls, attention)."""
        us = []
        for p in self.paddles:
            u = p.input(t)
            p.spent += p.r * u * u
            us.append(u)
        (vl, left), (vr, right) = (p.state(t) for p in self.paddles)
        ys = [b.at(t) if b.launch <= t else math.nan for b in self.balls]
        xs = []
        for b in self.balls:
            if b.launch > t:
                xs.append(math.nan)
            elif b.start > t:  # hit at t: at the paddle it left from
                xs.append(0.0 if b.side == 1 else 1.0)
            else:
                frac = (t - b.start + 1) / self.n
                xs.append(frac if b.side == 1 else 1.0 - frac)
        att = [[p.weight(t, j) for j in range(len(self.balls))] for p in self.paddles]
        self.steps.append((t, left, right, ys, xs, att, (vl, vr), us))

    def _end(self, ended: str, message: str) -> None:
        self.live = False
        self.ended, self.message = ended, message

    def result(self) -> JugglingResult:
        k = len(self.balls)
        if self.steps:
            t = np.array([s[0] for s in self.steps], dtype=float)
            traj = {"t": t, "left": np.array([s[1] for s in self.steps]),
                    "right": np.array([s[2] for s in self.steps]),
                    "ball_y": np.array([s[3] for s in self.steps]).T.reshape(k, -1),
                    "ball_x": np.array([s[4] for s in self.steps]).T.reshape(k, -1),
                    "attention": np.array([s[5] for s in self.steps]).transpose(1, 2, 0),
                    "velocity": np.array([s[6] for s in self.steps]).T,
                    "control": np.array([s[7] for s in self.steps]).T}
        else:
            traj = {"t": np.zeros(0), "left": np.zeros(0), "right": np.zeros(0),
                    "ball_y": np.zeros((k, 0)), "ball_x": np.zeros((k, 0)),
                    "attention": np.zeros((2, k, 0)), "velocity": np.zeros((2, 0)),
                    "control": np.zeros((2, 0))}
        return JugglingResult(self.config, self.ended or "completed", self.message
                              or f"completed {len(self.records)} collisions without a miss",
                              tuple(self.records), tuple(self.plan_rows), traj)


def _plan_group(key: tuple, items: list, t: int, options: SolverOptions | None) -> None:
    """Step 2 of the module docstring for the plans ``items`` ``(run, side)`` of one
    ``(N, k, coordination)`` group, in one batched solve."""
    n, k, coordinated = key
    b = len(items)
    task_rows, opposing_rows = [], []
    balls = np.zeros((b, MAX_BALLS, 4))
    nballs = np.zeros(b, dtype=np.int64)
    caps = np.empty(b)
    which = []
    for i, (run, side) in enumerate(items):
        c = run.config.rally
        me, other = run.paddles[side], run.paddles[1 - side]
        v1, p1 = me.state(t)
        idx, rows = run.plan_balls(side, t)
        which.append(idx)
        nballs[i] = len(idx)
        balls[i, :len(idx)] = rows
        task_rows.append(dict(
            damping=me.d, control_penalty=me.r, margin=c.margin,
            max_attention=math.inf if c.max_attention is None else c.max_attention,
            paddle_velocity=v1, paddle_position=p1, ball_position=rows[-1, 1],
            ball_velocity=rows[-1, 2]))
        if coordinated:  # (the opposing position is each ball's, in ``balls``)
            opposing_rows.append(dict(
                damping=other.d, control_penalty=other.r, position=0.0,
                margin=c.coordination_margin, centering=c.centering,
                estimate=ESTIMATE_CODES[c.estimate]))
        caps[i] = math.inf if run.config.capacity is None else run.config.capacity
    tasks = layout_columns(TASK_COLUMNS, b, **{k: [r[k] for r in task_rows] for k in TASK_COLUMNS})
    opp = (layout_columns(OPPOSING_COLUMNS, b, **{k: [r[k] for r in opposing_rows]
                                                  for k in OPPOSING_COLUMNS})
           if coordinated else None)
    width = int(nballs.max())
    out = solve_plan_columns(n, k, tasks, opp, balls[:, :width], nballs, caps, options)
    for i, (run, side) in enumerate(items):
        idx = which[i]
        st = Status.from_code(int(out["status"][i])).label
        me = run.paddles[side]
        v1, p1 = me.state(t)
        if st == "infeasible":  # the collision of the new ball is recorded, not made
            j, rank = idx[-1], len(idx) - 1
            b = run.balls[j]
            q = out["attention"][i, rank].copy()
            x_hit = float(out["paddle_position"][i, int(balls[i, rank, 0]) - 2])
            u = out["control"][i]
            y_hit = b.at(b.hit_step(n))
            run.records.append({
                "index": len(run.records) + 1, "ball": j, "side": SIDES[side],
                "step": b.hit_step(n), "attention": q,
                "velocity_attention": float(out["velocity_attention"][i, rank]),
                "estimated_next_attention": float(out["estimate"][i, rank]),
                "attention_cost": float(q @ q), "control_cost": me.spent + me.r * float(u @ u),
                "error": y_hit - x_hit, "paddle_movement": math.nan, "ball_position": y_hit,
                "ball_velocity_in": b.vy, "ball_velocity_out": math.nan,
                "paddle_velocity": math.nan, "status": "infeasible",
                "plans": run.plan_count[j] + 1})
            run._end("infeasible", f"collision {len(run.records)} (ball {j}, {SIDES[side]}), "
                     f"step {t}: {Status.INFEASIBLE.default_message}")
            continue
        pv = np.concatenate([[v1], out["paddle_velocity"][i]])
        pp = np.concatenate([[p1], out["paddle_position"][i]])
        q = out["attention"][i, :len(idx)].copy()
        me.plan = {"start": t, "end": t + n - 1, "v": pv, "p": pp,
                   "u": out["control"][i].copy(), "balls": list(idx), "q": q,
                   "qv": out["velocity_attention"][i, :len(idx)].copy(),
                   "est": out["estimate"][i, :len(idx)].copy(), "status": st}
        for rank, j in enumerate(idx):
            run.plan_count[j] += 1
            run.plan_rows.append({
                "step": t, "side": SIDES[side], "ball": j, "rank": rank,
                "hit_step": int(t + balls[i, rank, 0] - 1), "attention": q[rank],
                "attention_cost": float(q[rank] @ q[rank]),
                "velocity_attention": float(me.plan["qv"][rank]),
                "objective": float(out["objective"][i]), "status": st, "balls": len(idx),
                "paddle_velocity": v1, "paddle_position": p1,
                "ball_start": float(balls[i, rank, 1]), "ball_velocity": float(balls[i, rank, 2]),
                "opposing_position": float(balls[i, rank, 3])})


# ---------------------------------------------------------------- scenarios

#: the keys of a scenario's ``[juggling]`` table (the fields of :func:`_table_model`)
JUGGLING_KEYS = ("balls", "offsets", "positions", "velocities", "towards", "capacity")
#: the lists of one entry per ball, with the type of their entries (in the messages' words)
_PER_BALL = (("offsets", "int"), ("positions", "float"), ("velocities", "float"),
             ("towards", "str"))


@functools.cache
def _table_model():
    """The schema of the ``[juggling]`` table (pydantic, strict: a boolean or a string is
    never a number; unknown keys refused): ``balls`` in ``1..MAX_BALLS``, the lists of
    :data:`_PER_BALL` of one entry per ball, ``capacity`` a number. The rules across the
    balls (distinct offsets, finite values, the sides) are :class:`JugglingConfig`'s."""
    from typing import Annotated

    from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

    class JugglingTable(BaseModel):
        model_config = ConfigDict(extra="forbid", strict=True, frozen=True)

        balls: Annotated[int, Field(ge=1, le=MAX_BALLS)]
        offsets: list[int] | None = None
        positions: list[float] | None = None
        velocities: list[float] | None = None
        towards: list[str] | None = None
        capacity: float | None = None

        @field_validator("offsets", "positions", "velocities", "towards")
        @classmethod
        def _one_per_ball(cls, v: list | None, info: ValidationInfo) -> list | None:
            if v is not None and len(v) != info.data.get("balls", len(v)):
                raise ValueError("one entry per ball")
            return v

    assert tuple(JugglingTable.model_fields) == JUGGLING_KEYS
    return JugglingTable


def _juggling_dir():
    from importlib import resources

    return resources.files("bimanual.rally.juggling_scenarios")


def juggling_names() -> list[str]:
    """Names of the shipped juggling scenarios (``juggle-2``, ``juggle-3``)."""
    return sorted(p.name[:-5] for p in _juggling_dir().iterdir() if p.name.endswith(".toml"))


def parse_juggling(data: dict, source: str = "scenario") -> JugglingConfig:
    """A :class:`JugglingConfig` from a parsed scenario with a ``[juggling]`` table (the
    schema :func:`_table_model`, keys :data:`JUGGLING_KEYS`; the rest is a rally scenario,
    :func:`.scenarios.parse_scenario`). Raises :class:`~.scenarios.ScenarioError` with one
    line naming the key: an unknown key, then the rally's keys, then the table's in the order
    of :data:`JUGGLING_KEYS` (``offsets`` is required with more than one ball)."""
    from pydantic import ValidationError

    from .scenarios import ScenarioError, parse_scenario

    data = dict(data)
    table = data.pop("juggling", None)
    if not isinstance(table, dict):
        raise ScenarioError(f"{source}: key 'juggling': a table is required")
    for key in table:
        if key not in JUGGLING_KEYS:
            raise ScenarioError(f"{source}: key 'juggling.{key}': unknown key")
    rally = parse_scenario(data, source)
    bad: set = set()
    try:
        model = _table_model().model_validate(table)
    except ValidationError as exc:
        bad = {e["loc"][0] for e in exc.errors()}
    balls = table.get("balls")
    if "balls" in bad:
        raise ScenarioError(f"{source}: key 'juggling.balls': must be an integer in "
                            f"1..{MAX_BALLS}, got {balls!r}")
    for key, kind in _PER_BALL:
        if key in bad:
            raise ScenarioError(f"{source}: key 'juggling.{key}': must be a list of {balls} "
                                f"{kind}s (one per ball), got {table[key]!r}")
    if "offsets" not in table and balls > 1:
        raise ScenarioError(f"{source}: key 'juggling.offsets': required with {balls} balls")
    if "capacity" in bad:
        raise ScenarioError(f"{source}: key 'juggling.capacity': must be a number, got "
                            f"{table['capacity']!r}")
    kw: dict = {key: tuple(getattr(model, key)) for key, _ in _PER_BALL if key in table}
    kw.setdefault("offsets", (0,))
    if "capacity" in table:
        kw["capacity"] = model.capacity
    try:
        return JugglingConfig(rally, **kw)
    except TaskError as exc:
        raise ScenarioError(f"{source}: key 'juggling.{exc.field}': {exc.detail}") from None


def _read(name_or_path: str) -> tuple[dict, str]:
    """The parsed TOML of a shipped juggling scenario (by name) or of a scenario file (by
    path, at most :data:`~bimanual._safeio.MAX_TEXT_INPUT_BYTES`), and its source for the
    messages: the one reading of :func:`is_juggling` and :func:`load_juggling`. Raises
    :class:`~.scenarios.ScenarioError` (one line) when it cannot be read or is not TOML."""
    import tomllib
    from pathlib import Path

    from .._safeio import MAX_TEXT_INPUT_BYTES, read_limited
    from .scenarios import ScenarioError

    if name_or_path in juggling_names():
        text = (_juggling_dir() / f"{name_or_path}.toml").read_text(encoding="utf-8")
        source = f"{name_or_path}.toml"
    else:
        source = str(name_or_path)
        text = read_limited(Path(name_or_path), MAX_TEXT_INPUT_BYTES, ScenarioError,
                            "a scenario file (MAX_TEXT_INPUT_BYTES)")
    try:
        return tomllib.loads(text), source
    except (tomllib.TOMLDecodeError, RecursionError, ValueError) as exc:
        raise ScenarioError(f"{source}: not valid TOML ({str(exc)[:200]})") from None


def is_juggling(name_or_path: str) -> bool:
    """Whether ``name_or_path`` names a shipped juggling scenario or a TOML file with a
    ``[juggling]`` table (a file that cannot be read is not: the rally loader says why)."""
    from pathlib import Path

    from .scenarios import ScenarioError

    if name_or_path in juggling_names():
        return True
    path = Path(name_or_path)
    try:
        if path.suffix != ".toml" or not path.is_file():
            return False
        return "juggling" in _read(name_or_path)[0]
    except (OSError, ScenarioError):
        return False


def load_juggling(name_or_path: str) -> JugglingConfig:
    """Load a shipped juggling scenario by name, or a TOML file with a ``[juggling]``
    table by path."""
    return parse_juggling(*_read(name_or_path))
