r"""Upper controller (paper §IV): the tracking (eq. 10) and full (eq. 24) attention problems.

* :func:`coordination_terms`, :func:`estimate_next_attention` — eqs. (17)–(20) for a
  :class:`~bimanual.config.TrackingTask` and its :class:`~bimanual.config.Coordination`
  (the records live in :mod:`bimanual.config`, re-exported here).
* :func:`collision_error`, :func:`collision_error_gradient` — ``E`` of eq. (11) and its
  gradient (eq. 16) for a given attention, from the one assembly (:mod:`.assembly`) and
  kernel (:mod:`.kernel`).
* :func:`solve_tracking`, :func:`solve_attention`, :func:`solve_many` — solve them with the
  method of :mod:`bimanual.attention.method`, all through the one batch path
  (:func:`.batch.solve_task_columns`).

Roles: the *receiving* paddle (``R`` in the paper) plans for the ball flying towards it; the
*opposing* paddle (``L``) receives the next flight. Either physical side can play either role,
so both directions of flight use the same code.

Coupled actuators (docs/coupling.md): with a :class:`~bimanual.config.Coupling` the plan is
the joint plan of both paddles' inputs; the opposing paddle is then the idle one
(:func:`coupled_coordination` builds its :class:`Coordination`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import numpy as np

import bimanual._codes as _codes

from .._codes import MAX_HORIZON
from .._errors import TaskError
from .._gc import cyclic_gc_paused
from ..config import (
    HORIZON_RULE,
    Coordination,
    CoordinationTerms,
    Coupling,
    TrackingTask,
    check_horizon,
    coupling_columns,
    horizons_ok,
    opposing_columns,
    task_columns,
)
from ..model.dynamics import coast
from ..results import AttentionResult, Status, warn_unconverged
from .batch import solve_task_columns
from .solver import SolverOptions, python_twin

__all__ = [
    "TrackingTask",
    "Coordination",
    "CoordinationTerms",
    "coordination_terms",
    "estimate_next_attention",
    "collision_error",
    "collision_error_gradient",
    "solve_tracking",
    "solve_attention",
    "solve_many",
    "coupled_coordination",
    "MAX_HORIZON",
    "HORIZON_RULE",
    "check_horizon",
    "horizons_ok",
]


def coordination_terms(task: TrackingTask, coordination: Coordination) -> CoordinationTerms:
    r"""Eqs. (17)–(20) for the receiving paddle of ``task`` and the opposing paddle
    (:func:`.assembly.coordination_scalars`).

    .. math:: v_d = \frac{1}{N}(c\,x_{pL}[N] - e_1^\top\xi_p[N]) - e_1^\top\xi_v[N],\quad
              v_o = e_v^\top A_R^{N-1} x_R[1],\quad
              γ_L = r_L / (b_{pL}[N]^\top b_{pL}[N]),\quad γ_R = r_R/(b_{vR}[N]^\top b_{vR}[N])

    ``v_o`` takes the *velocity* component (reading note 1, docs/reading-notes.md); ``k_pL``
    uses the opposing paddle's own damping and the same horizon.

    Raises
    ------
    TaskError
        ``horizon`` below 3 (no input reaches the opposing paddle's ``x_p[N]``).
    """
    n = task.horizon
    if n < 3:
        raise TaskError("horizon", "must be >= 3 with coordination: with horizon 2 no input "
                        "reaches the opposing paddle's x_p[N] (k_pL = 0, eq. 19)")
    c = coordination
    terms = python_twin().twins["assembly"].coordination_scalars(  # no numba needed
        n, float(task.damping), float(task.control_penalty), float(task.paddle_velocity),
        float(task.paddle_position), float(task.ball_position), float(task.ball_velocity),
        float(c.damping), float(c.control_penalty), float(c.position), float(c.centering))
    v_d, v_o, gamma_l, gamma_r, kappa1, kappa2, alpha, beta = (float(v) for v in terms)
    return CoordinationTerms(v_d, v_o, gamma_l, gamma_r, kappa1, kappa2, alpha, beta,
                             float(c.margin))


def estimate_next_attention(terms: CoordinationTerms, velocity_attention: float,
                            estimate: str = "clamped") -> float:
    r"""``\hat q_{pL}`` of eq. (20) for a given ``q_vR[N]`` (reading notes 3–4,
    docs/reading-notes.md; :func:`.objective.estimate`).

    .. math:: μ = \frac{q_{vR}[N]}{γ_R + q_{vR}[N]},\qquad
              \hat q_{pL} = \max\bigl(0,\; γ_L(ε_c^{-1}|α + βμ| - 1)\bigr)

    without the ``max`` for ``estimate="signed"`` (``"constrained"`` evaluates as clamped).
    ``"exact"`` has no closed form (its charge is the tabulated optimum of the next flight;
    :func:`solve_attention` reports its square root as ``estimated_next_attention``) and is
    refused with a :class:`TaskError`.
    """
    if estimate not in _codes.ESTIMATE_CODES or estimate == "exact":
        raise TaskError("estimate", "must be one of clamped, constrained, signed (the exact "
                        f"charge has no closed form), got {estimate!r}")
    coord = np.array([terms.gamma_left, terms.gamma_right, terms.alpha, terms.beta,
                      terms.margin, _codes.ESTIMATE_CODES[estimate]])
    return float(python_twin().twins["objective"].estimate(float(velocity_attention), coord)[0])


def _error_terms(task: TrackingTask, w: np.ndarray, coordination: Coordination | None
                 ) -> tuple[float, np.ndarray]:
    """``E`` and its gradient at the full-horizon weights ``w`` (the compiled assembly and
    kernel, imported on first use: ``import bimanual`` does not load numba)."""
    from .assembly import attention_space
    from .kernel import error_terms

    space = attention_space(task, coordination, free_dims=task.horizon - 1)
    e, grad = error_terms(space.p, space.z, w, space.control_penalty, space.i_err,
                          hessian=False)[:2]
    return float(e), np.asarray(grad)


def _weights(task: TrackingTask, attention: np.ndarray, velocity_attention: float | None
             ) -> np.ndarray:
    q = np.asarray(attention, dtype=float)
    if q.shape != (task.horizon - 1,):
        raise TaskError("attention", f"must have shape ({task.horizon - 1},), got {q.shape}")
    return q if velocity_attention is None else np.append(q, float(velocity_attention))


def collision_error(task: TrackingTask, attention: np.ndarray,
                    velocity_attention: float = 0.0,
                    coordination: Coordination | None = None) -> float:
    r"""``E(q_p)`` of eq. (11) (m) for a full-length ``q_p[2..N]`` (and ``q_v[N]``)."""
    w = _weights(task, attention, velocity_attention if coordination is not None else None)
    return _error_terms(task, w, coordination)[0]


def collision_error_gradient(task: TrackingTask, attention: np.ndarray) -> np.ndarray:
    r"""``dE/dq_p`` (eq. 16, in the form of reading note 8, docs/reading-notes.md) for
    ``q_p[2..N]``."""
    return _error_terms(task, _weights(task, attention, None), None)[1]


def coupled_coordination(coupling: Coupling, horizon: int, margin: float = 0.03,
                         centering: float = 1.0, estimate: str = "clamped") -> Coordination:
    """The :class:`Coordination` of a coupled plan (docs/coupling.md): the opposing paddle is
    the idle one, with its damping, control penalty and coasting position at ``t = N``
    (eq. 17; the joint plan adds its drag)."""
    position = float(coast(coupling.damping, coupling.velocity, coupling.position,
                           int(horizon) - 1)[1])
    return Coordination(coupling.damping, coupling.control_penalty, position, margin,
                        centering, estimate)


def _check_pair(task: TrackingTask, c: Coordination | None, k: Coupling, name: str) -> None:
    """A coupled plan's opposing paddle is its idle paddle (:func:`coupled_coordination`);
    ``name``: the coupling's argument in the messages."""
    if not isinstance(k, Coupling):
        raise TypeError(f"{name} must be a Coupling or None, got {type(k).__name__}")
    if c is None:
        return
    want = coupled_coordination(k, task.horizon, c.margin, c.centering, c.estimate)
    for field in ("damping", "control_penalty", "position"):
        got, exp = getattr(c, field), getattr(want, field)
        if abs(got - exp) > 1e-12 * max(1.0, abs(exp)):
            raise TaskError(f"coordination.{field}", f"under coupling the opposing paddle is "
                            f"the idle one: must be {exp!r} (its {field.replace('_', ' ')}"
                            f"{' at t = N, coasting' if field == 'position' else ''}), got "
                            f"{got!r}; build it with coupled_coordination()")


def _check_one(t: TrackingTask, c: Coordination | None, cp: Coupling | None, where: str,
               i: int | None) -> None:
    """The arguments of one task (``i``: its index in :func:`solve_many`'s sequences, None
    for a single solve, whose messages name ``task``, ``coordination`` and ``coupling``);
    the records themselves were validated when they were built."""
    at = "" if i is None else f"s[{i}]"
    if not isinstance(t, TrackingTask):
        raise TypeError(f"{where}: task{at} must be a TrackingTask, got {type(t).__name__} "
                        "(build one with TrackingTask(**fields) or "
                        "bimanual.io.taskio.parse_task)")
    if c is not None and not isinstance(c, Coordination):
        raise TypeError(f"{where}: coordination{at} must be a Coordination or None, got "
                        f"{type(c).__name__}")
    if c is not None and t.horizon < 3:
        coordination_terms(t, c)  # raises the TaskError naming the horizon
    if cp is not None:
        _check_pair(t, c, cp, f"{where}: coupling{at}")


# ---------------------------------------------------------------- solving


@cyclic_gc_paused()  # one result object per task (see bimanual._gc)
def solve_many(
    tasks: Sequence[TrackingTask],
    coordinations: Sequence[Coordination | None] | None = None,
    options: SolverOptions | None = None,
    large_threshold: int | None = None,
    couplings: Sequence[Coupling | None] | None = None,
) -> list[AttentionResult]:
    """Solve many attention problems at once (batched); results in input order.

    Tasks are grouped by ``(horizon, attention_dims, coordinated)``; each group is one call
    of the batch path (:func:`~bimanual.attention.batch.solve_task_columns`).
    :class:`AttentionResult` objects are built only at the end. Groups with more than
    ``large_threshold`` free weights (default
    :data:`~bimanual._codes.RICCATI_THRESHOLD`) use the ``O(N)`` Riccati kind of data
    of the same method. ``couplings`` (one :class:`~bimanual.config.Coupling` or None per
    task): joint plans of coupled actuators (docs/coupling.md; the idle paddle's input and
    states are in each result's ``extra``).
    """
    _check_options(options, "solve_many")
    tasks = _as_list(tasks, "tasks", "TrackingTask")
    coords = (_as_list(coordinations, "coordinations", "Coordination")
              if coordinations is not None else [None] * len(tasks))
    _check_threshold(large_threshold)
    if len(coords) != len(tasks):
        raise ValueError(f"coordinations must have {len(tasks)} entries, got {len(coords)}")
    cpls: list[Coupling | None] = (list(couplings) if couplings is not None
                                   else [None] * len(tasks))
    if len(cpls) != len(tasks):
        raise ValueError(f"couplings must have {len(tasks)} entries, got {len(cpls)}")
    out = _solve(tasks, coords, options, large_threshold, cpls)
    warn_unconverged(out, "solve_many")
    return out


def _solve(tasks: list[TrackingTask], coords: list[Coordination | None],
           options: SolverOptions | None,
           large_threshold: int | None, couplings: list[Coupling | None] | None = None
           ) -> list[AttentionResult]:
    cpls: list[Coupling | None] = couplings if couplings is not None else [None] * len(tasks)
    groups: dict[tuple[int, int, bool, bool], list[int]] = {}
    for i, (t, c) in enumerate(zip(tasks, coords, strict=True)):
        cp = cpls[i]
        _check_one(t, c, cp, "solve_many", i)
        groups.setdefault((t.horizon, t.free_dims, c is not None, cp is not None), []).append(i)
    out = cast(list[AttentionResult], [None] * len(tasks))  # every entry is filled below
    for (n, k, coord, coupled), idx in groups.items():
        cols = task_columns(*(tasks[i] for i in idx))
        opp = (opposing_columns(*(cast(Coordination, coords[i]) for i in idx)) if coord
               else None)  # a coordinated group holds no None
        cpl = (coupling_columns(*(cast(Coupling, cpls[i]) for i in idx)) if coupled
               else None)
        batch = solve_task_columns(n, k, cols, opp, options, large_threshold, cpl)
        for i, res in zip(idx, batch.results(), strict=True):
            out[i] = res
    return out


def _as_list(items: object, name: str, kind: str) -> list[Any]:
    """``items`` (any iterable, a generator too) as a list; one object of ``kind`` or a
    non-iterable is a TypeError naming the argument."""
    if isinstance(items, (TrackingTask, Coordination, str, bytes, dict)):
        raise TypeError(f"solve_many: {name} must be a sequence of {kind} objects, got one "
                        f"{type(items).__name__} (wrap it in a list)")
    try:
        return list(items)  # type: ignore[call-overload, no-any-return]
    except TypeError:
        raise TypeError(f"solve_many: {name} must be a sequence of {kind} objects, got "
                        f"{type(items).__name__}") from None


def _check_threshold(value: object) -> None:
    if value is not None and (isinstance(value, bool)
                              or not isinstance(value, (int, np.integer))):
        raise TypeError(f"solve_many: large_threshold must be an integer or None, got "
                        f"{value!r}")


def _check_options(options: object, where: str) -> None:
    if options is not None and not isinstance(options, SolverOptions):
        raise TypeError(f"{where}: options must be a SolverOptions or None, got "
                        f"{type(options).__name__} (e.g. SolverOptions(tolerance=1e-9))")


def _solve_single(task: TrackingTask, c: Coordination | None,
                  options: SolverOptions | None, where: str,
                  coupling: Coupling | None = None) -> AttentionResult:
    """One task through the batch path (a batch of one, without :func:`_solve`'s grouping)."""
    _check_options(options, where)
    _check_one(task, c, coupling, where, None)
    batch = solve_task_columns(
        task.horizon, task.free_dims, task_columns(task),
        None if c is None else opposing_columns(c), options, None,
        None if coupling is None else coupling_columns(coupling))
    res = batch.results(copy=False)[0]  # (the batch of one is this result's alone)
    if res.status is Status.NOT_CONVERGED:
        warn_unconverged((res,), where)
    return res


def solve_tracking(task: TrackingTask, options: SolverOptions | None = None,
                   coupling: Coupling | None = None) -> AttentionResult:
    r"""Solve the tracking attention problem, eq. (10).

    .. math:: \min_{\mathbf q_p \ge 0} \mathbf q_p^\top \mathbf q_p
              \quad\text{s.t.}\quad |E(\mathbf q_p)| \le ε

    Returns
    -------
    AttentionResult
        ``status`` is ``optimal`` (zero attention when the paddle is already in the ball's
        way), ``infeasible`` (ball out of reach under ``max_attention``, or ``N = 2``) or
        ``not_converged`` (no point met the method's certificate, a relative KKT residual of
        1e-6: the best point found is returned with a :class:`NotConvergedWarning`;
        docs/limits.md says which tasks can end so).
        With ``coupling`` the joint plan of coupled actuators (docs/coupling.md).
    """
    return _solve_single(task, None, options, "solve_tracking", coupling)


def solve_attention(task: TrackingTask, coordination: Coordination | None = None,
                    options: SolverOptions | None = None,
                    coupling: Coupling | None = None) -> AttentionResult:
    r"""Solve the full attention problem, eq. (24), over ``q_R = (q_pR, q_vR[N])``.

    .. math:: \min_{\mathbf q_R \ge 0}\; \mathbf q_p^\top\mathbf q_p + q_{vR}[N]^2
              + \hat q_{pL}^2 \quad\text{s.t.}\quad |E(\mathbf q_R)| \le ε

    with ``\hat q_{pL}`` from eq. (20) read as ``max(0, ...)`` (reading note 3,
    docs/reading-notes.md). Without ``coordination`` this is eq. (10). With ``coupling``
    the joint plan of coupled actuators (docs/coupling.md; ``coordination`` from
    :func:`coupled_coordination`).
    """
    return _solve_single(task, coordination, options,
                         "solve_attention" if coordination is not None else "solve_tracking",
                         coupling)
