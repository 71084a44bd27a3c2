"""The results of attention solves: :class:`AttentionResult` (eq. 10 or 24, one task),
:class:`BatchResult` (``b`` of them as arrays) and :class:`PlanSolution` (the plan of one paddle
with several balls due, docs/juggling.md)."""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .._tables import (
    attention_html,
    batch_frame,
    batch_html,
)
from .status import _BY_CODE, Status, warn_not_converged

__all__ = ["AttentionResult", "BatchResult", "PlanSolution", "warn_unconverged", "status_message",
           "DERIVED_FIELDS"]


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


def _derived(self: Any, name: str) -> Any:
    """``__getattr__`` of the results whose :data:`DERIVED_FIELDS` may be computed on first
    access, by the function ``_derive(name)`` their ``_unchecked`` constructor was given (then
    kept as the field). Only reached when normal lookup fails."""
    derive = self.__dict__.get("_derive") if name in DERIVED_FIELDS else None
    if derive is None:
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
    value = derive(name)
    self.__dict__[name] = value
    return value


def _batch_field(batch: BatchResult, row: int, name: str) -> float:
    """A derived field of one task, read from its batch."""
    return float(getattr(batch, name)[row])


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
            d["_derive"] = functools.partial(_batch_field, *source)
        return res

    if not TYPE_CHECKING:  # a type checker sees the fields, not any attribute
        __getattr__ = _derived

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
        __getattr__ = _derived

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


# ---------------------------------------------------------------- several balls


@dataclass(frozen=True)
class PlanSolution:
    r"""The solved plan of one paddle with several balls due.

    Attributes
    ----------
    status : Status
        ``optimal`` (KKT residual <= 1e-6, every margin met), ``not_converged`` or
        ``infeasible`` (the least violating point found).
    attention : (B, N-1) ndarray
        Each ball's position weights ``q_j[t]`` by plan step ``t = 2..N`` (zero outside its
        window of ``min(k, t_j - 1)`` steps before its hit step ``t_j``).
    velocity_attention : (B,) ndarray
        Each ball's ``q_{v,j}`` at its hit (zero without coordination).
    error : (B,) ndarray
        ``E_j`` (m) at each ball's hit (NaN for a ball hit at step 2: no input reaches it).
    multiplier : (B,) ndarray
        The multiplier of each ball's margin.
    estimate : (B,) ndarray
        Each ball's charge ``\hat q_L`` (eq. 24) at the plan (zero without coordination).
    objective, kkt, worst_error : float
        ``f``, the relative KKT residual and ``max_j |E_j|``.
    control, paddle_velocity, paddle_position : (N-1,) ndarray
        The executed plan ``u`` (eq. 9) and the states ``x[2..N]`` (eq. 2).
    iterations, factorizations : int
        The work of the solve.
    """

    status: Status
    attention: np.ndarray
    velocity_attention: np.ndarray
    error: np.ndarray
    multiplier: np.ndarray
    estimate: np.ndarray
    objective: float
    kkt: float
    worst_error: float
    control: np.ndarray
    paddle_velocity: np.ndarray
    paddle_position: np.ndarray
    iterations: int
    factorizations: int

    @property
    def success(self) -> bool:
        return self.status == Status.OPTIMAL
