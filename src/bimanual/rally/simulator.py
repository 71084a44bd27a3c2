r"""Multi-collision rallies (paper §V-C): the two-layer controller at every collision.

Timeline of one rally (docs/reading-notes.md, notation and notes 6, 12)
------------------------------------------------------------
Flights alternate between the paddles. In flight ``i`` the *receiving* paddle starts at its
state ``x[1]`` (the step right after the previous collision), plans with the upper layer
(eq. 10 without coordination, eq. 24 with it) and executes the lower layer's input
``u[1..N-1]`` (eq. 9). The other paddle gets no input and coasts under its own dynamics.
At ``t = N`` the ball's vertical velocity gains the receiving paddle's velocity (eq. 7) and
the ball moves one step (eq. 8), which is ``t = 1`` of the next flight. A rally ends with
``miss`` when ``|E| > ε`` at a collision, with ``infeasible`` when the upper problem has
no admissible point (ball out of reach) and, with a workspace limit ``L``, with
``out_of_workspace`` at the collision whose flight puts a paddle outside ``[-L, L]`` at one
of its steps ``t = 1..N`` (the receiving paddle's executed trajectory or the idle paddle's
coast; the rule of :func:`outside_workspace`, which :mod:`.juggling` shares), each with the
reason; otherwise ``completed``.

Readings (``docs/reading-notes.md``, notes 3 and 6): ``estimate`` chooses how ``\hat q_{pL}``
enters eq. (24) (clamped, signed or constrained) and ``idle_paddle`` what the paddle without
the ball does: ``coast`` under its dynamics (the default) or ``hold`` its position at rest,
as the derivation of eq. (20) assumes.

Coupled actuators (``coupling_strength`` ``κ != 0``, docs/coupling.md): the plan of a flight
is the joint plan of both paddles' inputs, the receiving paddle moves under ``u_R + κ u_L``
and the idle one under ``u_L + κ u_R`` (``u_L = 0`` when it is passive), so the idle paddle
is dragged by the plan instead of coasting; ``κ = 0`` runs the paper's code path.

Per collision the rally records the side, ``q_p``, ``q_vR[N]``, ``\hat q``, the attention cost
``q_p^T q_p``, the control cost ``r u^T u``, the error ``E`` and the paddle movement
``Δx_p[i] = x_p[N_i] - x_p[N_{i-1}+1]`` (Fig. 6 caption) of the receiving paddle, and the
ball's state.

:func:`simulate_rallies` runs many rallies in lockstep: at each collision index the plans of
all live rallies are solved in one batched call.

Solver options: a collision is solved with :data:`RALLY_OPTIONS` (the defaults) unless
``options`` are given.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from typing import cast

import numpy as np

from .._codes import COUPLING_COLUMNS, ESTIMATE_CODES, IDLE_CODES, margin_tolerance
from .._gc import cyclic_gc_paused
from .._progress import Progress
from ..attention.batch import solve_arrays
from ..attention.problems import _check_options
from ..attention.solver import many_solves
from ..config import (
    ESTIMATES,
    IDLE_PADDLES,
    SIDES,
    CoordinationArrays,
    PaddleConfig,
    RallyConfig,
    SolverOptions,
    TaskArrays,
    layout_columns,
)
from ..model.dynamics import coast, collide
from ..results import (
    RECORD_FIELDS,
    CollisionRecord,
    RallyResult,
    Status,
    warn_not_converged,
)

__all__ = ["PaddleConfig", "RallyConfig", "CollisionRecord", "RallyResult", "simulate_rally",
           "simulate_rallies", "ESTIMATES", "IDLE_PADDLES", "ENDINGS", "RALLY_OPTIONS",
           "outside_workspace", "workspace_message"]

#: the solver options of a rally's collisions when none are given (module docstring)
RALLY_OPTIONS = SolverOptions()

#: how a rally can end (``RallyResult.ended``)
ENDINGS = ("completed", "miss", "infeasible", "out_of_workspace")


def outside_workspace(positions: np.ndarray, limit: np.ndarray | float
                      ) -> tuple[np.ndarray, np.ndarray]:
    r"""The workspace's end rule of every rally: which steps a collision answers for.

    A collision (a flight, its plan and its hit) answers for the positions of **both**
    paddles at the steps of its flight, ``t = 1..N``: the receiving paddle's executed
    trajectory from the state its plan starts at to the hit, and the other paddle's coast
    (or hold) over the same steps. The rally ends ``out_of_workspace`` at the first
    collision whose steps hold a position ``|x_p| > L``; that collision is recorded with
    the values of its plan (it is not made). The state at ``t = N + 1`` is ``t = 1`` of the
    next flight and belongs to the next collision: each step belongs to exactly one
    collision, for both paddles alike, and the steps a collision answers for are the steps
    of its trajectory block (:attr:`~bimanual.results.RallyResult.trajectory`). With
    several balls (:mod:`.juggling`) flights overlap and a plan can be replaced before it
    is executed, so the same rule reads step by step: the rally ends at the first step at
    which a paddle is outside, at the collision due next (docs/juggling.md).

    Parameters
    ----------
    positions : ndarray, shape (..., P, T)
        The positions (m) of ``P`` paddles at the ``T`` steps checked.
    limit : float or ndarray, shape (...)
        The workspace half-width ``L`` (m; ``inf``: no workspace).

    Returns
    -------
    outside : ndarray of bool, shape (...)
        Some paddle is outside ``[-L, L]`` at some step.
    reach : ndarray, shape (..., P)
        Each paddle's largest ``|x_p|`` over the steps (m).
    """
    reach = np.abs(positions).max(axis=-1)
    return (reach > np.asarray(limit, dtype=float)[..., None]).any(axis=-1), reach


def workspace_message(collision: str, who: str, reach: float, limit: float) -> str:
    """The message of an ``out_of_workspace`` ending (:func:`outside_workspace`):
    ``collision`` names the collision (``"collision 15 (right)"``), ``who`` the paddle."""
    return (f"{collision}: the plan needs the {who} paddle at |x_p| = {reach:.6g} m, outside "
            f"the workspace [-{limit:g}, {limit:g}] m")


class _Rallies:
    """Struct-of-arrays state of ``R`` rallies advanced in lockstep.

    Index ``0`` of a side axis is the left paddle, ``1`` the right one. The configs are fixed
    per rally, so they are read into arrays once; the states change at every collision.
    """

    def __init__(self, configs: Sequence[RallyConfig], limits: list[int]) -> None:
        self.configs = list(configs)
        cfgs = self.configs
        self.size = len(cfgs)
        paddles = [(c.left, c.right) for c in cfgs]
        self.damping = np.array([[p.damping for p in pp] for pp in paddles], dtype=float)
        self.penalty = np.array([[p.control_penalty for p in pp] for pp in paddles], dtype=float)
        self.margin = np.array([c.margin for c in cfgs], dtype=float)
        self.max_attention = np.array([math.inf if c.max_attention is None else c.max_attention
                                       for c in cfgs], dtype=float)
        self.coordination_margin = np.array([c.coordination_margin for c in cfgs], dtype=float)
        self.centering = np.array([c.centering for c in cfgs], dtype=float)
        self.estimate = np.array([ESTIMATE_CODES[c.estimate] for c in cfgs], dtype=float)
        self.hold = np.array([c.idle_paddle == "hold" for c in cfgs], dtype=bool)
        self.workspace = np.array([math.inf if c.workspace_limit is None
                                   else float(c.workspace_limit) for c in cfgs], dtype=float)
        self.kappa = np.array([c.coupling_strength for c in cfgs], dtype=float)
        self.idle_code = np.array([IDLE_CODES[c.coupling_idle] for c in cfgs], dtype=float)
        # paddle states [velocity, position] at t = 1 of the current flight
        self.velocity = np.array([[p.velocity for p in pp] for pp in paddles], dtype=float)
        self.position = np.array([[p.position for p in pp] for pp in paddles], dtype=float)
        self.ball_y = np.array([c.ball_position for c in cfgs], dtype=float)
        self.ball_v = np.array([c.ball_velocity for c in cfgs], dtype=float)
        self.side = np.array([SIDES.index(c.toward) for c in cfgs], dtype=int)  # receiving
        self.count = np.zeros(self.size, dtype=int)  # collisions recorded
        self.live = np.ones(self.size, dtype=bool)
        self.limit = np.asarray(limits, dtype=int)
        self.ended: list[str | None] = [None] * self.size
        self.message = [""] * self.size
        self.records: list[list[CollisionRecord]] = [[] for _ in cfgs]
        self.traj: list[list[np.ndarray]] = [[] for _ in cfgs]  # (6, N) blocks per flight
        self.solves = self.unconverged = 0  # collisions solved, of them not converged
        self.first_unconverged: tuple[str, str] | None = None
        # lockstep groups: (horizon, free dims, coordinated, coupled), as solve_many groups
        # its tasks (a coupled plan is the joint plan of both inputs: its own solver path)
        keys: dict[tuple[int, int, bool, bool], list[int]] = {}
        for i, c in enumerate(cfgs):
            k = c.horizon - 1 if c.attention_dims is None else int(c.attention_dims)
            keys.setdefault((int(c.horizon), k, bool(c.coordination),
                             c.coupling_strength != 0.0), []).append(i)
        self.groups = [(key, np.array(idx, dtype=int)) for key, idx in keys.items()]

    def running(self) -> np.ndarray:
        return self.live & (self.count < self.limit)

    def collide(self, options: SolverOptions | None,
                after: Callable[[tuple[int, int, bool, bool], np.ndarray], None] | None = None
                ) -> np.ndarray:
        """One collision of every running rally, one :meth:`step` per lockstep group, then
        ``after(key, idx)`` for that group's rallies. Returns the mask of the rallies that
        were running (none: every rally has ended)."""
        running = self.running()
        for key, idx in self.groups:
            sel = idx[running[idx]]
            if sel.size:
                self.step(key, sel, options)
                if after is not None:
                    after(key, sel)
        return running

    def run(self, options: SolverOptions | None, progress: Progress | None, stage: str,
            after: Callable[[tuple[int, int, bool, bool], np.ndarray], None] | None = None
            ) -> None:
        """Every rally to its end by :meth:`collide`; ``progress(done, total, stage)`` after
        each lockstep collision, ``done`` of the ``total`` collisions of the longest rally."""
        total, done = int(self.limit.max(initial=0)), 0
        while self.collide(options, after).any():
            done += 1
            if progress is not None:
                progress(done, total, stage)
        if progress is not None and done < total:  # every rally ended early
            progress(total, total, stage)

    def step(self, key: tuple[int, int, bool, bool], idx: np.ndarray,
             options: SolverOptions | None) -> None:
        """Plan (eq. 10 or 24), execute (eq. 9) and hit (eqs. 7–8) for rallies ``idx``."""
        n, k, coordinated, coupled = key
        b = idx.size
        me, other = self.side[idx], 1 - self.side[idx]
        v1, p1 = self.velocity[idx, me], self.position[idx, me]
        vo, po = self.velocity[idx, other], self.position[idx, other]
        # the configs' columns were validated once, by RallyConfig: not again per collision
        tasks = TaskArrays._checked_already(
            horizon=n, damping=self.damping[idx, me], control_penalty=self.penalty[idx, me],
            margin=self.margin[idx], paddle_position=p1, paddle_velocity=v1,
            ball_position=self.ball_y[idx], ball_velocity=self.ball_v[idx],
            attention_dims=None if k == n - 1 else k, max_attention=self.max_attention[idx])
        d_o = self.damping[idx, other]
        # the idle paddle coasts (reading note 6, docs/reading-notes.md): A^t x, t = 0..N;
        # under idle_paddle = "hold" it keeps its position at rest
        xo_v, xo_p = coast(d_o[:, None], vo[:, None], po[:, None], np.arange(n + 1))
        hold = self.hold[idx]
        if hold.any():
            xo_v = np.where(hold[:, None], 0.0, xo_v)
            xo_p = np.where(hold[:, None], po[:, None], xo_p)
        coords = None
        if coordinated:
            # its position at t = N is what the plan aims at (eq. 17)
            coords = CoordinationArrays._checked_already(
                damping=d_o, control_penalty=self.penalty[idx, other], position=xo_p[:, n - 1],
                margin=self.coordination_margin[idx], centering=self.centering[idx],
                estimate=self.estimate[idx])
        cpl = None
        if coupled:  # the idle paddle of the joint plan (docs/coupling.md)
            cpl = layout_columns(COUPLING_COLUMNS, b, strength=self.kappa[idx],
                                 idle=self.idle_code[idx], damping=d_o,
                                 control_penalty=self.penalty[idx, other],
                                 paddle_velocity=vo, paddle_position=po)
        with many_solves():  # a rally is not a lone small task (stability, estimates too)
            res = solve_arrays(tasks, coords, RALLY_OPTIONS if options is None else options,
                               coupling=cpl)
        # (a coupled batch sets the idle paddle's arrays)
        idle_u = np.zeros((b, n - 1)) if cpl is None else cast(np.ndarray, res.idle_control)
        idle_cost = np.zeros(b) if cpl is None else cast(np.ndarray, res.idle_control_cost)
        drag = np.zeros(b)
        if cpl is not None:
            # the idle paddle under its net input u_L + κ u_R (t = 2..N), then one step with
            # zero input to t = N + 1, as the receiving paddle after its hit
            ip = cast(np.ndarray, res.idle_paddle_position)
            iv = cast(np.ndarray, res.idle_paddle_velocity)
            drag = ip[:, -1] - xo_p[:, n - 1]
            v_n1, p_n1 = coast(d_o, iv[:, -1], ip[:, -1], 1)
            xo_v = np.concatenate([vo[:, None], iv, v_n1[:, None]], axis=1)
            xo_p = np.concatenate([po[:, None], ip, p_n1[:, None]], axis=1)
        # executed trajectory of the receiving paddle (eq. 2 with the planned input)
        xs_p = np.concatenate([p1[:, None], res.paddle_position], axis=1)
        xs_v = np.concatenate([v1[:, None], res.paddle_velocity], axis=1)
        y = tasks.ball_trajectory()
        y_n, v_in = y[:, -1], tasks.ball_velocity
        err = y_n - xs_p[:, -1]
        movement = xs_p[:, -1] - xs_p[:, 0]
        infeasible = res.status == 1
        # the workspace [-L, L] over the flight's steps t = 1..N (outside_workspace): the
        # receiving paddle's executed trajectory and the idle paddle's coast (or hold)
        lim = self.workspace[idx]
        outside, reach = outside_workspace(np.stack([xs_p, xo_p[:, :n]], axis=1), lim)
        outside &= ~infeasible
        reach_me, reach_o = reach[:, 0], reach[:, 1]
        # the hit succeeds whenever |E| is within the margin (to the tolerance the solver's
        # certificate uses, with the flight's positions as the scale of the rounding); a plan
        # the solver could not certify as optimal is still executed (its status is recorded)
        scale = np.maximum(reach_me, np.abs(y).max(axis=1))
        ok = (np.abs(err) <= tasks.margin + margin_tolerance(tasks.margin, scale)) & \
            ~infeasible & ~outside
        v_n = xs_v[:, -1]
        # eqs. (6)-(8): the hit and the ball's first step of the next flight (vertical part;
        # the horizontal velocity only sets N)
        after = collide(np.stack([v_in, np.ones(b), y_n, np.zeros(b)], axis=1), v_n)
        v_out, y_next = after[:, 0], after[:, 2]
        index = self.count[idx] + 1
        self.solves += b
        unconverged = np.flatnonzero(res.status == Status.NOT_CONVERGED.code).tolist()
        self.unconverged += len(unconverged)
        if unconverged and self.first_unconverged is None:  # one warning per run (warn)
            j = unconverged[0]
            self.first_unconverged = (
                f"rally {self.configs[idx[j]].name!r}, collision {index[j]} ({SIDES[me[j]]} "
                f"paddle) after {int(res.iterations[j])} iterations", res.message(j))
        # per-step trajectory blocks (rows t, left, right, ball_y, ball_x, attention, the
        # left and right inputs u[t], 0 at t = N)
        t_glob = ((index - 1) * n)[:, None] + np.arange(1, n + 1)
        right = me[:, None] == 1
        frac = np.arange(1, n + 1) / n  # fraction of the court covered at step t
        u_n = np.concatenate([res.control, np.zeros((b, 1))], axis=1)
        idle_u_n = np.concatenate([idle_u, np.zeros((b, 1))], axis=1)
        blocks = np.stack([
            t_glob.astype(float),
            np.where(right, xo_p[:, :n], xs_p), np.where(right, xs_p, xo_p[:, :n]),
            y, np.where(right, frac, 1.0 - frac),
            np.concatenate([np.zeros((b, 1)), res.attention], axis=1),
            np.where(right, idle_u_n, u_n), np.where(right, u_n, idle_u_n)], axis=1)
        attention = res.attention.copy()  # the records' q_p rows (the batch keeps its own)
        # an infeasible plan is not executed: no movement, no outgoing ball, E as planned
        inf_l, hit_l, out_l = infeasible.tolist(), ok.tolist(), outside.tolist()
        status = ["infeasible" if f else ("out_of_workspace" if o else (lab if h else "miss"))
                  for f, h, o, lab in zip(inf_l, hit_l, out_l, res.labels(), strict=True)]
        nan = np.full(b, math.nan)
        cols = (index.tolist(), [SIDES[s] for s in me.tolist()], list(attention),
                res.velocity_attention.tolist(), res.estimated_next_attention.tolist(),
                res.cost.tolist(), res.control_cost.tolist(),
                np.where(infeasible, res.error, err).tolist(),
                np.where(infeasible, nan, movement).tolist(), y_n.tolist(), v_in.tolist(),
                np.where(infeasible, nan, v_out).tolist(),
                np.where(infeasible, nan, v_n).tolist(), status, res.iterations.tolist(),
                idle_cost.tolist(),
                np.where(infeasible, nan, drag).tolist())
        rows = zip(idx.tolist(), zip(*cols, strict=True), strict=True)
        for j, (i, vals) in enumerate(rows):
            self.records[i].append(CollisionRecord._lazy(res, j, zip(RECORD_FIELDS, vals,
                                                                     strict=True)))
            if inf_l[j]:
                self.ended[i] = "infeasible"
                self.message[i] = f"collision {vals[0]} ({vals[1]}): {res.message(j)}"
                continue
            if out_l[j]:
                self.ended[i] = "out_of_workspace"
                who, far = ((vals[1], reach_me[j]) if reach_me[j] > lim[j] else
                            (SIDES[other[j]] + " (idle)", reach_o[j]))
                self.message[i] = workspace_message(f"collision {vals[0]} ({vals[1]})", who,
                                                    float(far), float(lim[j]))
                continue
            self.traj[i].append(blocks[j])
            if not hit_l[j]:
                self.ended[i] = "miss"
                over = abs(vals[7]) - self.configs[i].margin
                why = (f"the solver's plan met the margin only within its tolerance, "
                       f"{over:.3g} m short" if int(res.status[j]) == 0 else res.message(j))
                self.message[i] = (
                    f"collision {vals[0]} ({vals[1]}): the paddle missed the ball by |E| = "
                    f"{abs(vals[7]):.6g} m > margin {self.configs[i].margin:g} ({why})")
        self.count[idx] = index
        self.live[idx] = ok
        # eq. (7)-(8): the hit, then one step to t = 1 of the next flight
        g, a = idx[ok], me[ok]
        o = 1 - a
        self.ball_y[g] = y_next[ok]
        self.ball_v[g] = v_out[ok]
        # the receiving paddle's first step after its hit, with zero input (eq. 1)
        self.velocity[g, a], self.position[g, a] = coast(self.damping[g, a], v_n[ok],
                                                         xs_p[ok, -1], 1)
        held = self.hold[g]  # idle_paddle = "hold": it stops where it hit the ball
        if held.any():
            self.velocity[g[held], a[held]] = 0.0
            self.position[g[held], a[held]] = xs_p[ok, -1][held]
        self.velocity[g, o] = xo_v[ok, n]
        self.position[g, o] = xo_p[ok, n]
        self.side[g] = o

    def warn(self, where: str) -> None:
        """One :class:`~bimanual.results.NotConvergedWarning` for the collisions whose solve
        did not converge (none: nothing)."""
        if self.first_unconverged is not None:
            first, message = self.first_unconverged
            warn_not_converged(where, self.unconverged, self.solves, first, message)

    def results(self) -> list[RallyResult]:
        out = []
        keys = ("t", "left", "right", "ball_y", "ball_x", "attention", "left_input",
                "right_input")
        for i, cfg in enumerate(self.configs):
            ended = self.ended[i] or "completed"
            msg = self.message[i] or f"completed {len(self.records[i])} collisions without a miss"
            if self.traj[i]:
                flat = np.concatenate(self.traj[i], axis=1)
                traj = {key: flat[r].copy() for r, key in enumerate(keys)}
            else:
                traj = {key: np.zeros(0) for key in keys}
            out.append(RallyResult(cfg, ended, msg, tuple(self.records[i]), traj))
        return out


def _check_collisions(name: str, value: object) -> None:
    """``value`` is an integer >= 1 (not a bool, not a float), else ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


@cyclic_gc_paused()  # tens of thousands of acyclic records (see bimanual._gc)
def simulate_rallies(
    configs: Sequence[RallyConfig],
    collisions: int | None = None,
    options: SolverOptions | None = None,
    progress: Progress | None = None,
) -> list[RallyResult]:
    """Run many rallies in lockstep; at each collision all live plans are solved in one batch.

    The rallies are held as arrays (:class:`~bimanual.attention.batch.TaskArrays` per
    group of ``(horizon, attention_dims, coordination)``): each collision is one
    :func:`~bimanual.attention.batch.solve_arrays` call per group, and the coasting, the hit
    (eqs. 7–8) and the error check are vectorised over the rallies.

    Parameters
    ----------
    configs : sequence of RallyConfig
    collisions : int, optional
        Overrides every config's ``collisions``.
    options : SolverOptions, optional
        Default :data:`RALLY_OPTIONS` (the defaults of :class:`SolverOptions`).
    progress : callable, optional
        ``progress(done, total, "rallies")`` after each lockstep collision: ``done`` of the
        ``total`` collisions of the longest rally (:mod:`bimanual._progress`).
    """
    _check_options(options, "simulate_rallies")
    configs = list(configs)
    for i, c in enumerate(configs):
        if not isinstance(c, RallyConfig):
            raise TypeError(f"simulate_rallies: configs[{i}] must be a RallyConfig, got "
                            f"{type(c).__name__}")
    if collisions is not None:
        _check_collisions("collisions", collisions)
    limits = [int(collisions if collisions is not None else c.collisions) for c in configs]
    state = _Rallies(configs, limits)
    state.run(options, progress, "rallies")
    state.warn("simulate_rallies")
    return state.results()


def simulate_rally(config: RallyConfig, collisions: int | None = None,
                   options: SolverOptions | None = None) -> RallyResult:
    """Simulate one rally (see :func:`simulate_rallies`)."""
    return simulate_rallies([config], collisions, options)[0]
