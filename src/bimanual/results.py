r"""Result types: one per problem, one vocabulary (``x``-like fields, ``status``, ``message``).

* :class:`Status` — the outcome of an attention solve, a string enum (``res.status ==
  "optimal"``) whose members carry their code and message.
* :class:`AttentionResult` — a solve of the tracking problem (eq. 10) or the full attention
  problem (eq. 24); :class:`BatchResult` — ``b`` of them as arrays.
* :class:`CollisionRecord`, :class:`RallyResult` — a multi-collision rally (§V-C).
* :class:`NotConvergedWarning` — issued when a solve stops before certifying an optimum.
* The studies' results: :class:`SolverPath`, :class:`TaskSummary` and
  :class:`SingleCollisionReport` (§V-B, Figs. 4–5), :class:`EstimateSamples` and
  :class:`ExactComparison` (the quality of the estimate (20)); computed in
  :mod:`bimanual.studies`, drawn by :mod:`bimanual.figures`.

Not-converged solves
--------------------
A solve that returns ``not_converged`` still returns its (feasible) plan, and the public
solvers and the rally simulator issue a :class:`NotConvergedWarning` (a :class:`UserWarning`),
shown by Python by default once per call site. Silence it with the :mod:`warnings` module::

    import warnings
    import bimanual
    warnings.filterwarnings("ignore", category=bimanual.NotConvergedWarning)

or within a block, ``with warnings.catch_warnings(): warnings.simplefilter("ignore",
bimanual.NotConvergedWarning)``; ``python -W error::bimanual.NotConvergedWarning`` makes it an
error. The command line reports every status itself and does not show the warning.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import math
import os
import sys
import types
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ._codes import INFEASIBLE, NOT_CONVERGED, OPTIMAL
from ._tables import (
    attention_html,
    batch_frame,
    batch_html,
    rally_frame,
    rally_html,
    short_repr,
    summary_html,
)
from .config import RallyConfig, TrackingTask

__all__ = ["Status", "AttentionResult", "BatchResult", "CollisionRecord", "RallyResult",
           "NotConvergedWarning", "warn_unconverged", "cli_message", "SolverPath",
           "TaskSummary", "SingleCollisionReport", "EstimateSamples", "ExactComparison"]

#: The library's advice for a non-converged solve (part of its default message) ...
_API_ADVICE = ("if a start ran into its iteration limit (SolverOptions.max_iterations), "
               "raise it; otherwise the task is near what double precision resolves (a margin "
               "or control penalty tiny beside its positions, docs/limits.md).")
#: ... and what a command-line user can do instead (the CLI cannot set SolverOptions).
_CLI_ADVICE = ("check the task's scale (positions in m, velocities in m/step, margin in m; "
               "docs/limits.md), or solve it from the Python API with a larger iteration "
               "limit (bimanual.SolverOptions): the command line uses the default one.")


def cli_message(message: str) -> str:
    """``message`` with advice a command-line user can follow (see ``bimanual track``)."""
    return message.replace(_API_ADVICE, _CLI_ADVICE) if _API_ADVICE in message else message


class NotConvergedWarning(UserWarning):
    """A solve stopped before certifying an optimum (status ``not_converged``); its plan is
    feasible but may not be the cheapest. The message names the solve and the option to
    change. Silence it with ``warnings.filterwarnings("ignore",
    category=bimanual.NotConvergedWarning)`` (module docstring)."""


class Status(enum.StrEnum):
    """Outcome of an attention solve: a string (``Status.OPTIMAL == "optimal"``) whose
    members carry the method's integer ``code``, their ``label`` and a readable
    ``default_message``."""

    OPTIMAL = ("optimal", OPTIMAL,
               "Optimal: |E| <= margin at minimum attention (KKT conditions met).")
    INFEASIBLE = (
        "infeasible", INFEASIBLE,
        "Infeasible: no admissible attention brings the paddle within the margin of the ball.",
    )
    NOT_CONVERGED = (
        "not_converged", NOT_CONVERGED,
        "The solver stopped before certifying an optimum (KKT residual above 1e-6); the plan "
        "is feasible but may not be the cheapest; " + _API_ADVICE,
    )

    def __new__(cls, label: str, code: int, message: str) -> Status:
        member = str.__new__(cls, label)
        member._value_ = label
        member.code = code  # the integer status of bimanual.attention.method
        member.label = label
        member.default_message = message
        return member

    code: int
    label: str
    default_message: str

    @classmethod
    def from_code(cls, code: int) -> Status:
        """The member of a status code of :mod:`bimanual.attention.method` (the one map;
        an unknown code reads as ``not_converged``)."""
        return _BY_CODE.get(int(code), cls.NOT_CONVERGED)


_BY_CODE = {s.code: s for s in Status}


# ---------------------------------------------------------------- warnings


def _outside_frames() -> int:
    """The ``stacklevel`` of the first frame outside this package (and contextlib's
    decorators): a warning points at the user's call."""
    here = os.path.dirname(os.path.abspath(__file__))
    skip = (here, os.path.dirname(contextlib.__file__) + os.sep + "contextlib")
    frame: types.FrameType | None = sys._getframe(1)
    level = 1
    while frame is not None and frame.f_code.co_filename.startswith(skip):
        frame, level = frame.f_back, level + 1
    return level


def warn_not_converged(where: str, count: int, total: int, first: str, message: str) -> None:
    """Issue one :class:`NotConvergedWarning` for ``count`` of ``total`` solves of one call
    (``first``: which one, e.g. ``"task 3 after 300 iterations"``)."""
    head = (f"{where}: not converged ({first})" if total == 1 else
            f"{where}: {count} of {total} solves not converged (first: {first})")
    warnings.warn(f"{head}: {message}", NotConvergedWarning, stacklevel=_outside_frames())


def warn_unconverged(results: Iterable[AttentionResult], where: str) -> int:
    """One :class:`NotConvergedWarning` when any of ``results`` is ``not_converged``.

    Called by :func:`bimanual.solve_many`, through which :func:`bimanual.solve_tracking` and
    :func:`bimanual.solve_attention` solve (so all three public solves are covered).

    Parameters
    ----------
    results : iterable of AttentionResult
    where : str
        The caller's name, e.g. ``"solve_many"``.

    Returns
    -------
    int
        Number of ``not_converged`` results.
    """
    results = list(results)
    bad = [i for i, r in enumerate(results) if r.status is Status.NOT_CONVERGED]
    if bad:
        r = results[bad[0]]
        task = f"task {bad[0]} " if len(results) > 1 else ""
        warn_not_converged(where, len(bad), len(results),
                           f"{task}after {int(r.iterations)} iterations", r.message)
    return len(bad)


# ---------------------------------------------------------------- one solve


#: the result fields computed from the method's output (and the task) rather than by it:
#: ``cost`` ``q_p^T q_p``, ``error`` ``E = e_1^T xi_p[N] - x_p[N]`` of the executed plan,
#: ``control_cost`` ``r u^T u``, ``kkt_residual`` (0 where the method reports none); a
#: batch computes each on its first access, for every task at once
DERIVED_FIELDS = frozenset({"cost", "error", "control_cost", "kkt_residual"})


def _short_array(a: np.ndarray) -> str:
    return np.array2string(np.asarray(a, dtype=float), precision=4, max_line_width=100,
                           threshold=8, edgeitems=3)


@dataclass(frozen=True)
class AttentionResult:
    r"""Solution of an attention problem for one paddle and one flight.

    Attributes
    ----------
    status : Status
    message : str
    attention : (N-1,) ndarray
        ``q_p[2..N]`` (zeros outside the free entries when truncated).
    velocity_attention : float
        ``q_v[N]`` (0 for the tracking problem, eq. 10).
    cost : float
        Attention cost ``q_p^T q_p`` (``J_pA``).
    objective : float
        The minimised objective: ``J_pA`` for eq. (10), ``J_A = J_pA + J_vA`` for eq. (24).
    error : float
        ``E = e_1^T xi_p[N] - x_p[N]`` (m) at the solution.
    control : (N-1,) ndarray
        ``u[1..N-1]`` from eq. (9).
    control_cost : float
        ``r u^T u``.
    paddle_position, paddle_velocity : (N-1,) ndarray
        ``x_p[2..N]`` and ``x_v[2..N]``.
    estimated_next_attention : float
        ``q_hat_pL`` of eq. (20) (0 without coordination).
    iterations : int
        Newton iterations of the method, over all its starts (0 when ``q = 0`` is
        optimal).
    kkt_residual : float
        Relative KKT residual at the returned point (0 when trivially optimal).
    multiplier : float
        Lagrange multiplier of ``|E| <= margin``.
    attention_dims : int
        Number of free entries at the end of ``q_p`` (``N-1`` = full horizon).
    """

    status: Status
    message: str
    attention: np.ndarray
    velocity_attention: float
    cost: float
    objective: float
    error: float
    control: np.ndarray
    control_cost: float
    paddle_position: np.ndarray
    paddle_velocity: np.ndarray
    estimated_next_attention: float
    iterations: int
    kkt_residual: float
    multiplier: float
    attention_dims: int
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @classmethod
    def _unchecked(cls, source: tuple[BatchResult, int] | None = None,
                   **fields: Any) -> AttentionResult:
        """Build from every field but ``extra`` without the dataclass ``__init__`` (the
        batch paths make tens of thousands of results; a frozen ``__init__`` sets each
        field through ``object.__setattr__``). With ``source = (batch, row)`` the fields of
        :data:`DERIVED_FIELDS` may be left out: they are read from the batch on first
        access."""
        res = object.__new__(cls)
        d = res.__dict__
        d.update(fields)
        d["extra"] = {}
        if source is not None:
            d["_source"] = source
        return res

    if not TYPE_CHECKING:  # a type checker sees the fields, not any attribute

        def __getattr__(self, name: str) -> Any:
            # only reached when normal lookup fails: a derived field of a result made by
            # ``_unchecked`` from a batch, not read yet
            source = self.__dict__.get("_source") if name in DERIVED_FIELDS else None
            if source is None:
                raise AttributeError(f"{type(self).__name__!r} object has no attribute "
                                     f"{name!r}")
            value = float(getattr(source[0], name)[source[1]])
            self.__dict__[name] = value
            return value

    def __getstate__(self) -> dict[str, Any]:
        """Every field, the derived ones read (a pickle or copy holds no batch)."""
        state = {name: getattr(self, name) for name in _ATTENTION_FIELDS}
        state["extra"] = self.extra
        return state

    @property
    def success(self) -> bool:
        return self.status is Status.OPTIMAL

    @property
    def fun(self) -> float:
        """Alias of :attr:`objective` (scipy vocabulary)."""
        return self.objective

    @property
    def nit(self) -> int:
        """Alias of :attr:`iterations` (scipy vocabulary)."""
        return self.iterations

    def to_dict(self) -> dict[str, Any]:
        """The public JSON contract of ``bimanual track --json`` (plus extra keys)."""
        return {
            "status": self.status.label,
            "attention": [float(v) for v in self.attention],
            "cost": float(self.cost),
            "error": float(self.error),
            "control": [float(v) for v in self.control],
            "paddle_position": [float(v) for v in self.paddle_position],
            "iterations": int(self.iterations),
            "message": self.message,
            "velocity_attention": float(self.velocity_attention),
            "objective": float(self.objective),
            "control_cost": float(self.control_cost),
            "estimated_next_attention": float(self.estimated_next_attention),
            "kkt_residual": float(self.kkt_residual),
            "attention_dims": int(self.attention_dims),
        }

    def _repr_html_(self) -> str:
        """Compact HTML for Jupyter: status, message, costs and ``q_p[t]`` per step."""
        return attention_html(self)

    def __repr__(self) -> str:  # compact: arrays are long
        return (f"AttentionResult(status={self.status.label}, cost={self.cost:.6g}, "
                f"error={self.error:.4g}, iterations={self.iterations}, "
                f"attention={_short_array(self.attention)})")


# ---------------------------------------------------------------- many solves


def status_message(code: Status, iterations: int, error: float, margin: float,
             max_attention: float, horizon: int) -> str:
    """The readable message of one result (:attr:`AttentionResult.message`)."""
    if code is Status.INFEASIBLE:
        err = abs(error)
        if not math.isfinite(err) or (horizon > 2 and not math.isfinite(max_attention)):
            # unbounded attention reaches every ball when N >= 3 (reading note 11): what is
            # left is the arithmetic
            return ("Infeasible: the collision error E is not finite in double precision, or "
                    "the attention needed to bring it within the margin is not: the task's "
                    "positions, velocities or damping are too large (overflow).")
        if horizon == 2:
            return ("Infeasible: with horizon 2 no input reaches x_p[N] (e_p^T B = 0), "
                    f"and the ball misses by |E| = {err:.6g} > margin {margin:g}.")
        return ("Infeasible: ball out of reach: with every attention entry within "
                f"max_attention = {max_attention:g} the smallest reachable "
                f"|E| is {err:.6g} > margin {margin:g}.")
    if code is Status.OPTIMAL and iterations == 0:
        return "Optimal: q = 0 is feasible (the paddle is already in the ball's way)."
    return code.default_message


@dataclass(frozen=True)
class BatchResult:
    r"""Solutions of ``b`` attention problems as arrays (the fields of
    :class:`AttentionResult`, stacked).

    Attributes
    ----------
    attention : (b, N-1)
        ``q_p[2..N]``, zero outside the free entries.
    velocity_attention, estimated_next_attention : (b,)
        ``q_v[N]`` and ``\hat q_{pL}`` (eq. 20); zeros without coordination.
    cost, objective, error : (b,)
        ``q_p^T q_p``, the minimised objective, ``E`` (m) at the solution.
    control : (b, N-1)
        ``u[1..N-1]`` of eq. (9); ``control_cost = r u^T u``.
    paddle_position, paddle_velocity : (b, N-1)
        ``x_p[2..N]``, ``x_v[2..N]``.
    status : (b,) int
        0 optimal, 1 infeasible, 2 not converged (:meth:`Status.from_code`).
    iterations, kkt_residual, multiplier : (b,)
    horizon, attention_dims : int
        Shared ``N`` and number of free entries ``k``.
    margin, max_attention : (b,)
        The tasks' ``ε`` and bounds (for the messages).
    infeasible_estimate : (b,) bool or None
        Infeasible under the constrained reading of eq. (24) because no ``q_v[N]`` gives
        ``\hat q_{pL} >= 0`` (the message says so); ``None`` when no task was constrained.
    factorizations : (b,) int or None
        How many times the method factorised ``rI + PW`` (or ran the Riccati recursion) per
        task: its work, beside ``iterations``.
    idle_control, idle_paddle_position, idle_paddle_velocity : (b, N-1) or None
        Coupled actuators (docs/coupling.md): the idle paddle's input ``u_L[1..N-1]`` of the
        joint plan and its states ``x_pL``, ``x_vL`` at ``t = 2..N`` under its net input
        ``u_L + κ u_R``; ``None`` for uncoupled plans.
    idle_control_cost : (b,) or None
        ``r_L u_L^T u_L`` (coupled plans only).
    """

    attention: np.ndarray
    velocity_attention: np.ndarray
    estimated_next_attention: np.ndarray
    cost: np.ndarray
    objective: np.ndarray
    error: np.ndarray
    control: np.ndarray
    control_cost: np.ndarray
    paddle_position: np.ndarray
    paddle_velocity: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    kkt_residual: np.ndarray
    multiplier: np.ndarray
    horizon: int
    attention_dims: int
    margin: np.ndarray
    max_attention: np.ndarray
    infeasible_estimate: np.ndarray | None = None
    factorizations: np.ndarray | None = None
    idle_control: np.ndarray | None = None
    idle_paddle_position: np.ndarray | None = None
    idle_paddle_velocity: np.ndarray | None = None
    idle_control_cost: np.ndarray | None = None

    @classmethod
    def _unchecked(cls, derive: Callable[[str], np.ndarray] | None = None,
                   **fields: Any) -> BatchResult:
        """Build from keyword fields (every field without a default, any of the others)
        without the dataclass ``__init__``, as :meth:`AttentionResult._unchecked`: the batch
        path builds one per solve, also for a single task. With ``derive`` the fields of
        :data:`DERIVED_FIELDS` may be left out: ``derive(name)`` computes one, for every
        task at once, on its first access (a single solve whose caller reads its status
        and attention computes none of them)."""
        res = object.__new__(cls)
        d = res.__dict__
        d.update(_BATCH_DEFAULTS)
        d.update(fields)
        if derive is not None:
            d["_derive"] = derive
        return res

    if not TYPE_CHECKING:  # a type checker sees the fields, not any attribute

        def __getattr__(self, name: str) -> Any:
            # only reached when normal lookup fails: a derived field not computed yet
            derive = self.__dict__.get("_derive") if name in DERIVED_FIELDS else None
            if derive is None:
                raise AttributeError(f"{type(self).__name__!r} object has no attribute "
                                     f"{name!r}")
            value = derive(name)
            self.__dict__[name] = value
            return value

    def __getstate__(self) -> dict[str, Any]:
        """Every field, the derived ones computed (a pickle or copy holds no function)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def __len__(self) -> int:
        return int(self.status.shape[0])

    def message(self, i: int) -> str:
        """The readable message of task ``i`` (as :class:`AttentionResult.message`)."""
        code = Status.from_code(self.status[i])
        if code is Status.INFEASIBLE and self.infeasible_estimate is not None and bool(
                self.infeasible_estimate[i]):
            return ("Infeasible: the constrained reading of eq. (24) needs the estimate "
                    "q_hat_pL >= 0, i.e. the opposing paddle's predicted miss |z_pL| >= eps_c, "
                    "and no q_v[N] within max_attention = "
                    f"{float(self.max_attention[i]):g} gives it (the next hit would already be "
                    "easier than eps_c).")
        return status_message(code, int(self.iterations[i]), float(self.error[i]),
                        float(self.margin[i]), float(self.max_attention[i]), self.horizon)

    def result(self, i: int) -> AttentionResult:
        """Task ``i`` as an :class:`AttentionResult`."""
        i = int(i)
        return AttentionResult(
            status=Status.from_code(self.status[i]),
            message=self.message(i), attention=self.attention[i].copy(),
            velocity_attention=float(self.velocity_attention[i]), cost=float(self.cost[i]),
            objective=float(self.objective[i]), error=float(self.error[i]),
            control=self.control[i].copy(), control_cost=float(self.control_cost[i]),
            paddle_position=self.paddle_position[i].copy(),
            paddle_velocity=self.paddle_velocity[i].copy(),
            estimated_next_attention=float(self.estimated_next_attention[i]),
            iterations=int(self.iterations[i]), kkt_residual=float(self.kkt_residual[i]),
            multiplier=float(self.multiplier[i]), attention_dims=self.attention_dims,
            extra=self._idle(i))

    def _idle(self, i: int) -> dict[str, Any]:
        """The idle paddle's part of a coupled plan for :attr:`AttentionResult.extra`
        (docs/coupling.md): ``idle_control`` ``u_L``, ``idle_control_cost``,
        ``idle_paddle_position`` and ``idle_paddle_velocity``; empty when uncoupled."""
        u, cost = self.idle_control, self.idle_control_cost
        xp, xv = self.idle_paddle_position, self.idle_paddle_velocity
        if u is None or cost is None or xp is None or xv is None:  # set together
            return {}
        return {"idle_control": u[i].copy(), "idle_control_cost": float(cost[i]),
                "idle_paddle_position": xp[i].copy(), "idle_paddle_velocity": xv[i].copy()}

    def results(self, copy: bool = True) -> list[AttentionResult]:
        """Every task as an :class:`AttentionResult` (the same values as
        :meth:`result`; the arrays are rows of one private copy per field, or with
        ``copy=False`` rows of this batch's own arrays, for a caller that drops the batch).
        The results read their :data:`DERIVED_FIELDS` from this batch on first access."""
        arrays = (self.attention, self.control, self.paddle_position, self.paddle_velocity)
        att, ctl, pos, vel = (a.copy() for a in arrays) if copy else arrays
        status = self.status.tolist()
        its = self.iterations.tolist()
        cols = [a.tolist() for a in (self.velocity_attention, self.objective,
                                      self.estimated_next_attention, self.multiplier)]
        optimal, by_code = Status.OPTIMAL, _BY_CODE
        out = []
        for i, (qv, obj, qh, lam) in enumerate(zip(*cols, strict=True)):
            code = by_code.get(status[i], Status.NOT_CONVERGED)
            msg = optimal.default_message if code is optimal and its[i] else self.message(i)
            out.append(AttentionResult._unchecked(
                (self, i), status=code, message=msg, attention=att[i], velocity_attention=qv,
                objective=obj, control=ctl[i], paddle_position=pos[i],
                paddle_velocity=vel[i], estimated_next_attention=qh, iterations=its[i],
                multiplier=lam, attention_dims=self.attention_dims))
            if self.idle_control is not None:
                out[-1].extra.update(self._idle(i))
        return out

    def to_dicts(self) -> list[dict[str, Any]]:
        """``[result(i).to_dict() for i]``: the JSON contract of each task."""
        return [self.result(i).to_dict() for i in range(len(self))]

    def to_frame(self) -> Any:  # a pandas.DataFrame (pandas is optional: no annotation)
        """One row per task as a :class:`pandas.DataFrame` (needs pandas, the ``tables``
        extra): ``status`` (label), ``cost``, ``velocity_attention``,
        ``estimated_next_attention``, ``objective``, ``error`` (m), ``control_cost``,
        ``iterations``, ``kkt_residual``, ``multiplier`` and ``q_p_2`` … ``q_p_N``
        (:data:`bimanual._tables.BATCH_COLUMNS`)."""
        return batch_frame(self, self.labels())

    def _repr_html_(self) -> str:
        """Compact HTML for Jupyter: status counts, cost range and the first/last tasks."""
        return batch_html(self, self.labels())

    def labels(self) -> list[str]:
        """The status label of every task (``"optimal"``, ``"infeasible"``,
        ``"not_converged"``)."""
        by_code = {s.code: s.label for s in Status}
        return [by_code.get(s, Status.NOT_CONVERGED.label) for s in self.status.tolist()]

    def __repr__(self) -> str:
        counts = {lab: 0 for lab in (s.label for s in Status)}
        for lab in self.labels():
            counts[lab] += 1
        shown = ", ".join(f"{k}={v}" for k, v in counts.items() if v)
        return (f"BatchResult(tasks={len(self)}, horizon={self.horizon}, "
                f"attention_dims={self.attention_dims}{', ' + shown if shown else ''})")


#: the fields of :class:`AttentionResult` (``extra`` aside)
_ATTENTION_FIELDS = tuple(f.name for f in dataclasses.fields(AttentionResult)
                          if f.name != "extra")
#: the defaults of :class:`BatchResult`'s optional fields (for :meth:`BatchResult._unchecked`)
_BATCH_DEFAULTS = {f.name: f.default for f in dataclasses.fields(BatchResult)
                   if f.default is not dataclasses.MISSING}


# ---------------------------------------------------------------- rallies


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
    #: coupled actuators (docs/coupling.md): the idle paddle's control cost ``r_L u_L^T u_L``
    #: and how far the plan moved it at the collision (its ``x_pL[N]`` minus where it would
    #: coast, m); 0 for the paper's independent paddles
    idle_control_cost: float = 0.0
    idle_displacement: float = 0.0

    @classmethod
    def _lazy(cls, batch: BatchResult, row: int,
              values: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> CollisionRecord:
        """A record whose ``solution`` is built from ``batch.result(row)`` on first access
        (the lockstep simulator makes tens of thousands of records; most are never opened).
        ``values``: the data fields as a mapping or ``(name, value)`` pairs."""
        rec = object.__new__(cls)
        d = rec.__dict__  # frozen dataclass: fill the instance dict directly
        d.update(values)
        d["_source"] = (batch, row)
        return rec

    if not TYPE_CHECKING:  # a type checker sees the field ``solution``, not any attribute

        def __getattr__(self, name: str) -> AttentionResult:
            # only reached when normal lookup fails: ``solution`` of a record made by ``_lazy``
            source = self.__dict__.get("_source") if name == "solution" else None
            if source is None:
                raise AttributeError(f"{type(self).__name__!r} object has no attribute "
                                     f"{name!r}")
            sol = source[0].result(source[1])
            object.__setattr__(self, "solution", sol)
            object.__setattr__(self, "_source", None)
            return sol

    def __repr__(self) -> str:
        return (f"CollisionRecord(index={self.index}, side={self.side!r}, "
                f"status={self.status!r}, attention_cost={self.attention_cost:.6g}, "
                f"error={self.error:.4g}, paddle_movement={self.paddle_movement:.4g})")

    def _repr_html_(self) -> str:
        """Compact HTML for Jupyter: the collision's values (the attention by step is in
        ``attention``, the solve in ``solution``)."""
        return summary_html("CollisionRecord", [
            ("index", self.index), ("side", self.side),
            ("attention cost q_p^T q_p", self.attention_cost),
            ("q_v[N]", self.velocity_attention),
            ("q_hat (eq. 20)", self.estimated_next_attention),
            ("control cost r u^T u", self.control_cost), ("error E (m)", self.error),
            ("paddle movement \u0394x_p (m)", self.paddle_movement),
            ("ball position (m)", self.ball_position),
            ("ball velocity in / out (m/step)",
             f"{self.ball_velocity_in:.6g} / {self.ball_velocity_out:.6g}"),
            ("iterations", self.iterations)],
            title=f"collision {self.index} ({self.side})", status=self.status)

    def to_dict(self) -> dict[str, Any]:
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
            "idle": {"control_cost": self.idle_control_cost,
                     "displacement": self.idle_displacement},
        }


#: Table II of the paper sums the attention and control costs over the first 12 collisions
TABLE_II_COLLISIONS = 12

#: the data fields of a record, in the order the rally simulator fills them
RECORD_FIELDS = ("index", "side", "attention", "velocity_attention", "estimated_next_attention",
           "attention_cost", "control_cost", "error", "paddle_movement", "ball_position",
           "ball_velocity_in", "ball_velocity_out", "paddle_velocity", "status", "iterations",
           "idle_control_cost", "idle_displacement")


@dataclass(frozen=True)
class RallyResult:
    """A simulated rally: one :class:`CollisionRecord` per attempted collision.

    ``trajectory`` holds the per-step states for animation: arrays ``t`` (global step),
    ``left`` and ``right`` (paddle positions, m), ``ball_y`` (m), ``ball_x`` (horizontal
    position as a fraction of the court, 0 = left paddle, 1 = right paddle),
    ``attention`` (the receiving paddle's ``q_p[t]`` at each step, 0 for ``t = 1``), and
    ``left_input``, ``right_input`` (each paddle's own input ``u[t]`` of the plan, 0 at
    ``t = N``; the idle paddle's is 0 unless it is an active coupled paddle,
    docs/coupling.md).
    """

    config: RallyConfig
    ended: str  # "completed" | "miss" | "infeasible" | "out_of_workspace"
    message: str
    collisions: tuple[CollisionRecord, ...]
    trajectory: dict[str, np.ndarray] = field(repr=False, compare=False)

    @property
    def survived(self) -> int:
        """Number of successful collisions."""
        return sum(1 for c in self.collisions if c.status in ("optimal", "not_converged"))

    def totals(self, first: int | None = None) -> dict[str, float]:
        """Sum of attention and control cost over the first ``first`` collisions (Table II)."""
        if first is not None and (isinstance(first, bool) or not isinstance(first, int)
                                  or first < 0):
            raise ValueError(f"RallyResult.totals: first must be None or an integer >= 0, "
                             f"got {first!r}")
        cs = self.collisions if first is None else self.collisions[:first]
        return {"attention": float(sum(c.attention_cost for c in cs)),
                "control": float(sum(c.control_cost for c in cs))}

    def series(self, name: str) -> np.ndarray:
        """A per-collision quantity as an array, e.g. ``series("attention_cost")``."""
        return np.array([getattr(c, name) for c in self.collisions], dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """The rally as JSON-ready data: ``scenario``, ``ended``, ``message``, ``survived``
        (successful collisions), ``totals`` (the attention and control cost summed over all
        attempted collisions, ``all``, and over the first 12, ``first_12``, as Table II
        sums them; each with the number of collisions it sums) and ``collisions``."""
        sums = {}
        for key, first in (("all", None), (f"first_{TABLE_II_COLLISIONS}",
                                           TABLE_II_COLLISIONS)):
            n = len(self.collisions) if first is None else min(first, len(self.collisions))
            sums[key] = {"collisions": n, **self.totals(first)}
        return {"scenario": self.config.name, "ended": self.ended, "message": self.message,
                "survived": self.survived, "totals": sums,
                "collisions": [c.to_dict() for c in self.collisions]}

    def to_frame(self) -> Any:  # a pandas.DataFrame (pandas is optional: no annotation)
        """One row per attempted collision as a :class:`pandas.DataFrame` (needs pandas,
        the ``tables`` extra).

        Columns (units in :data:`bimanual._tables.RALLY_COLUMNS`): ``scenario``, the
        :class:`CollisionRecord` fields ``index`` … ``iterations`` and ``q_p_2`` …
        ``q_p_N`` (the attention per step). ``df.attrs`` holds ``ended`` and ``message``.
        """
        return rally_frame(self)

    def _repr_html_(self) -> str:
        """Compact HTML for Jupyter: the outcome, totals and the collisions (head and tail)."""
        return rally_html(self)

    def __repr__(self) -> str:  # a few lines: the records and the trajectory are long
        tot = self.totals()
        return (f"RallyResult({self.config.name!r}, ended={self.ended!r}, "
                f"collisions={len(self.collisions)}, survived={self.survived}, "
                f"attention={tot['attention']:.6g}, control={tot['control']:.6g})")


# ---------------------------------------------------------------- studies (§V-B, beyond the paper)


@dataclass(frozen=True)
class SolverPath:
    """Newton iterates of eq. (10) restricted to ``(q_p[N-1], q_p[N])`` (Fig. 4), of the start
    whose point the method returned (:func:`bimanual.attention.path.solver_path`).

    Attributes
    ----------
    task : TrackingTask
        The task with ``attention_dims = 2``.
    iterates : (n, 2) ndarray
        Successive ``(q_p[N-1], q_p[N])``, starting point first, optimum last.
    optimum : (2,) ndarray
    cost : float
        ``q^T q`` at the optimum.
    status : int
        Solver status code (0 = optimal).
    """

    task: TrackingTask
    iterates: np.ndarray
    optimum: np.ndarray
    cost: float
    status: int

    def _items(self) -> list[tuple[str, object]]:
        return [("status", Status.from_code(self.status).label),
                ("iterates", len(self.iterates)), ("optimum", self.optimum),
                ("cost", self.cost)]

    def __repr__(self) -> str:
        return short_repr("SolverPath", None, self._items())

    def _repr_html_(self) -> str:
        return summary_html("SolverPath", self._items(),
                            title="iterates of eq. (10) in (q_p[N-1], q_p[N])")


@dataclass(frozen=True)
class TaskSummary:
    r"""§V-B quantities of one tracking task.

    Attributes
    ----------
    name : str
    task : TrackingTask
        Full horizon (``attention_dims = None``).
    result : AttentionResult
        Full-horizon solve of eq. (10).
    attention : (N-1,) ndarray
        ``q_p[2..N]`` (read-only).
    cost : float
        ``J_pA = q_p^T q_p``.
    spread : float
        ``σ`` of :func:`bimanual.studies.single_collision.attention_spread` (steps).
    last_two_fraction : float
        Share of ``sum(q_p)`` in ``q_p[N-1], q_p[N]``.
    cost_1d, cost_1d_closed_form : float
        ``J_pA`` with attention on ``q_p[N]`` only: solver and closed form.
    ratio_1d : float
        ``cost_1d / cost`` (paper, Hard: 72361/39748 = 1.82).
    truncation_gap_4 : float
        Relative gap of the 4-dimensional truncation
        (:func:`bimanual.studies.single_collision.truncation_gap`).
    truncation_gap_2 : float
        Relative gap with ``q_p[2..N-2]`` fixed to 0 (the Fig. 5 caption's Easy claim).
    """

    name: str
    task: TrackingTask
    result: AttentionResult
    attention: np.ndarray
    cost: float
    spread: float
    last_two_fraction: float
    cost_1d: float
    cost_1d_closed_form: float
    ratio_1d: float
    truncation_gap_4: float
    truncation_gap_2: float

    @property
    def steps(self) -> np.ndarray:
        """Paper time steps ``t = 2..N`` of :attr:`attention`."""
        return np.arange(2, self.task.horizon + 1)

    def _items(self) -> list[tuple[str, object]]:
        return [("status", self.result.status.label), ("cost", self.cost),
                ("spread", self.spread), ("last_two_fraction", self.last_two_fraction),
                ("ratio_1d", self.ratio_1d), ("truncation_gap_4", self.truncation_gap_4),
                ("truncation_gap_2", self.truncation_gap_2)]

    def __repr__(self) -> str:
        return short_repr("TaskSummary", self.name, self._items())

    def _repr_html_(self) -> str:
        return summary_html("TaskSummary", self._items(), title=f"{self.name} task (§V-B)",
                            status=self.result.status.label)


@dataclass(frozen=True)
class SingleCollisionReport:
    """The single-collision study of §V-B: the Easy and the Hard task side by side.

    Attributes
    ----------
    easy, hard : TaskSummary
    """

    easy: TaskSummary
    hard: TaskSummary

    @property
    def tasks(self) -> tuple[TaskSummary, TaskSummary]:
        return (self.easy, self.hard)

    def __repr__(self) -> str:
        return short_repr("SingleCollisionReport", None, [
            ("easy_cost", self.easy.cost), ("hard_cost", self.hard.cost),
            ("hard_ratio_1d", self.hard.ratio_1d),
            ("easy_spread", self.easy.spread), ("hard_spread", self.hard.spread)])

    def _repr_html_(self) -> str:
        return "".join(s._repr_html_() for s in self.tasks)

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """Plain numbers for printing or JSON."""
        return {
            s.name: {
                "attention": [float(v) for v in s.attention], "cost": s.cost,
                "spread": s.spread, "last_two_fraction": s.last_two_fraction,
                "cost_1d": s.cost_1d, "cost_1d_closed_form": s.cost_1d_closed_form,
                "ratio_1d": s.ratio_1d, "truncation_gap_4": s.truncation_gap_4,
                "truncation_gap_2": s.truncation_gap_2,
            }
            for s in self.tasks
        }


@dataclass(frozen=True)
class EstimateSamples:
    """One row per coordinated hit that was followed by a next flight.

    ``scenario``, ``start`` (index of the rally in the input), ``collision`` (1-based index of
    the planning hit), ``estimate`` (``\\hat q^2`` the plan charged, eq. 20 at its ``q_v[N]``),
    ``one_dimensional`` (``J1``), ``tracking_optimum`` (``J*``), ``next_attention`` (the
    opposing paddle's own ``q_p^⊤ q_p`` at the next collision; NaN when the rally had ended),
    ``status_1d`` and ``status`` (solver status codes of ``J1`` and ``J*``; 0 = optimal,
    1 = infeasible under the attention bound, 2 = not converged).
    """

    scenario: np.ndarray
    start: np.ndarray
    collision: np.ndarray
    estimate: np.ndarray
    one_dimensional: np.ndarray
    tracking_optimum: np.ndarray
    next_attention: np.ndarray
    status_1d: np.ndarray
    status: np.ndarray

    def __len__(self) -> int:
        return int(self.collision.size)

    def select(self, mask: np.ndarray) -> EstimateSamples:
        return EstimateSamples(**{k: getattr(self, k)[mask] for k in self.__dataclass_fields__})

    def _items(self) -> list[tuple[str, object]]:
        est = np.asarray(self.estimate, dtype=float)
        return [("samples", len(self)), ("scenarios", len(set(np.asarray(self.scenario).tolist()))),
                ("rallies", len(set(zip(np.asarray(self.scenario).tolist(),
                                        np.asarray(self.start).tolist(), strict=True)))),
                ("estimate_median", float(np.median(est)) if est.size else math.nan)]

    def __repr__(self) -> str:
        return short_repr("EstimateSamples", None, self._items())

    def _repr_html_(self) -> str:
        return summary_html("EstimateSamples", self._items(),
                            title="coordinated hits and the next flight's attention (eq. 20)")


@dataclass(frozen=True)
class ExactComparison:
    """Rally totals and claims under each reading of the estimate, from the same starts.

    ``rows``: one dict per (scenario, estimate) of the shipped rallies (``shipped`` True) and
    of strong coordination with ``ε_c = ε`` (``shipped`` False): ``ended``,
    ``collisions`` attempted, ``attention`` and ``control`` (sums over the first ``first``
    collisions, both hands, as Table II), ``left`` and ``right`` (attention per hand).
    ``claims``: ``{estimate: [Claim, ...]}`` from :func:`bimanual.studies.claims.rally_claims`
    on the seven rallies under that estimate. ``random``: one dict per coordinated scenario
    over ``count`` random starts of ``first`` collisions: ``survival_<estimate>`` (fraction
    with ``first`` successful hits) and, for every other estimate ``e``, ``paired_<e>`` and
    quantiles ``log_ratio_<attention|control>_<e>_<median|p05|p95>`` of ``ln(exact / e)`` of
    the totals where both completed ``first`` collisions."""

    rows: list[dict[str, Any]]
    claims: dict[str, Any]
    random: list[dict[str, Any]]
    first: int
    collisions: int
    count: int
    seed: int

    def _items(self) -> list[tuple[str, object]]:
        return [("rows", len(self.rows)), ("estimates", ", ".join(map(str, self.claims))),
                ("random", len(self.random)), ("first", self.first),
                ("collisions", self.collisions), ("count", self.count), ("seed", self.seed)]

    def __repr__(self) -> str:
        return short_repr("ExactComparison", None, self._items())

    def _repr_html_(self) -> str:
        return summary_html("ExactComparison", self._items(),
                            title="rally totals and claims under each reading of eq. (20)")
