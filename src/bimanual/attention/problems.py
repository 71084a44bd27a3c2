r"""Upper controller (paper §IV): the tracking (eq. 10) and full (eq. 24) attention problems.

* :func:`coordination_terms`, :func:`estimate_next_attention` — eqs. (17)–(20) for a
  :class:`~bimanual.config.TrackingTask` and its :class:`~bimanual.config.Coordination`
  (the records live in :mod:`bimanual.config`, re-exported here).
* :func:`solve_tracking`, :func:`solve_attention`, :func:`solve_many` — solve them with the
  interior-point method of :mod:`bimanual.attention.method`.

Roles: the *receiving* paddle (``R`` in the paper) plans for the ball flying towards it; the
*opposing* paddle (``L``) receives the next flight. Either physical side can play either role,
so both directions of flight use the same code.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

import bimanual._codes as _codes

from .._codes import MAX_HORIZON
from .._errors import TaskError
from .._gc import cyclic_gc_paused
from ..config import (
    HORIZON_RULE,
    Coordination,
    CoordinationArrays,
    CoordinationTerms,
    TaskArrays,
    TrackingTask,
    check_horizon,
    horizons_ok,
)
from ..model.dynamics import PaddleModel
from ..results import AttentionResult, Status, warn_unconverged
from ._kernel import error_only
from .batch import solve_arrays, solve_one_task, solve_task_columns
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
    "MAX_HORIZON",
    "HORIZON_RULE",
    "check_horizon",
    "horizons_ok",
]


@lru_cache(maxsize=256)
def _lifted(damping: float, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    a_bar, b_bar = PaddleModel(damping, horizon).lifted()
    a_bar.setflags(write=False)
    b_bar.setflags(write=False)
    return a_bar, b_bar


def coordination_terms(task: TrackingTask, coordination: Coordination) -> CoordinationTerms:
    r"""Eqs. (17)–(20) for the receiving paddle of ``task`` and the opposing paddle.

    .. math:: v_d = \frac{1}{N}(c\,x_{pL}[N] - e_1^\top\xi_p[N]) - e_1^\top\xi_v[N],\quad
              v_o = e_v^\top A_R^{N-1} x_R[1],\quad
              γ_L = r_L / (b_{pL}[N]^\top b_{pL}[N]),\quad γ_R = r_R/(b_{vR}[N]^\top b_{vR}[N])

    ``v_o`` takes the *velocity* component (reading note 1, docs/reading-notes.md). ``k_pL`` uses the opposing
    paddle's own damping and the same horizon.
    """
    n = task.horizon
    if n < 3:
        raise TaskError("horizon", "must be >= 3 with coordination: with horizon 2 no input "
                        "reaches the opposing paddle's x_p[N] (k_pL = 0, eq. 19)")
    a_bar_r, b_bar_r = _lifted(float(task.damping), n)
    _, b_bar_l = _lifted(float(coordination.damping), n)
    y_n = task.ball_at_collision
    vy = float(task.ball_velocity)
    c = float(coordination.centering)
    x_l = float(coordination.position)
    v_d = (c * x_l - y_n) / n - vy  # Eq. (18) with centering
    v_o = float(a_bar_r[-2] @ task.paddle_state)  # Eq. (19): e_v^T A^{N-1} x_R[1]
    b_p_l = b_bar_l[-1]  # b_pL[N]: position row at t = N
    b_v_r = b_bar_r[-2]  # b_vR[N]: velocity row at t = N
    k_pl = float(b_p_l @ b_p_l)
    k_vr = float(b_v_r @ b_v_r)
    gamma_l = float(coordination.control_penalty) / k_pl
    gamma_r = float(task.control_penalty) / k_vr
    kappa1 = y_n - x_l  # Eq. (20)
    kappa2 = vy + v_o
    alpha = kappa1 + n * kappa2
    beta = c * x_l - y_n - n * vy - n * v_o
    return CoordinationTerms(v_d, v_o, gamma_l, gamma_r, kappa1, kappa2, alpha, beta,
                             float(coordination.margin))


def estimate_next_attention(terms: CoordinationTerms, velocity_attention: float,
                            estimate: str = "clamped") -> float:
    r"""``\hat q_{pL}`` of eq. (20) for a given ``q_vR[N]`` (reading notes 3–4, docs/reading-notes.md).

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
    return float(python_twin()._estimate(float(velocity_attention), coord)[0])


# ---------------------------------------------------------------- attention-space assembly


@dataclass(frozen=True)
class _Kernel:
    rows: np.ndarray  # C: (m, N-1)
    p: np.ndarray  # C C^T
    z: np.ndarray  # zero-input errors of the rows
    i_err: int
    free_steps: np.ndarray  # paper steps t of the position rows


def _kernel(task: TrackingTask, terms: CoordinationTerms | None) -> _Kernel:
    n, k = task.horizon, task.free_dims
    a_bar, b_bar = _lifted(float(task.damping), n)
    free_resp = (a_bar @ task.paddle_state).reshape(n - 1, 2)
    steps = np.arange(n - k + 1, n + 1)  # the last k steps of t = 2..N
    pos_rows = b_bar[1::2][steps - 2]
    ball = task.ball_trajectory()
    z = ball[steps - 1] - free_resp[steps - 2, 1]  # z_p[t] = e_1^T ξ_p[t] - e_p^T A^{t-1} x[1]
    rows = pos_rows
    if terms is not None:
        rows = np.vstack([pos_rows, b_bar[-2]])  # terminal velocity row b_v[N]^T
        z = np.append(z, terms.velocity_target - free_resp[-1, 0])
    return _Kernel(rows, rows @ rows.T, z, k - 1, steps)


def collision_error(task: TrackingTask, attention: np.ndarray,
                    velocity_attention: float = 0.0,
                    coordination: Coordination | None = None) -> float:
    r"""``E(q_p)`` of eq. (11) (m) for a full-length ``q_p[2..N]`` (and ``q_v[N]``)."""
    q = np.asarray(attention, dtype=float)
    if q.shape != (task.horizon - 1,):
        raise TaskError("attention", f"must have shape ({task.horizon - 1},), got {q.shape}")
    full = TrackingTask(**{**task.__dict__, "attention_dims": None})
    terms = coordination_terms(full, coordination) if coordination is not None else None
    ker = _kernel(full, terms)
    w = q if terms is None else np.append(q, velocity_attention)
    return float(error_only(ker.p[None], ker.z[None], w[None],
                            np.array([float(task.control_penalty)]), ker.i_err)[0])


def collision_error_gradient(task: TrackingTask, attention: np.ndarray) -> np.ndarray:
    r"""``dE/dq_p`` (eq. 16, in the form of reading note 8, docs/reading-notes.md) for ``q_p[2..N]``."""
    from ._kernel import error_terms

    q = np.asarray(attention, dtype=float)
    full = TrackingTask(**{**task.__dict__, "attention_dims": None})
    ker = _kernel(full, None)
    _, grad, _, _ = error_terms(ker.p[None], ker.z[None], q[None],
                                np.array([float(task.control_penalty)]), ker.i_err,
                                hessian=False)
    return grad[0]


# ---------------------------------------------------------------- solving


@cyclic_gc_paused()  # one result object per task (see bimanual._gc)
def solve_many(
    tasks: Sequence[TrackingTask],
    coordinations: Sequence[Coordination | None] | None = None,
    options: SolverOptions | None = None,
    large_threshold: int | None = None,
) -> list[AttentionResult]:
    """Solve many attention problems at once (batched); results in input order.

    Tasks are grouped by ``(horizon, attention_dims, coordinated)``; each group is stacked
    into one :class:`~bimanual.attention.batch.TaskArrays` and solved by
    :func:`~bimanual.attention.batch.solve_arrays` (one batched interior-point call, the
    post-processing vectorised). :class:`AttentionResult` objects are built only at the end.
    Groups with more than ``large_threshold`` free weights (default
    :data:`~bimanual.attention.batch.LARGE_THRESHOLD`) use the ``O(N)`` Riccati kernel of the
    same method (:func:`~bimanual.attention.method.kernel_kind`).
    """
    _check_options(options, "solve_many")
    tasks = _as_list(tasks, "tasks", "TrackingTask")
    coords = (_as_list(coordinations, "coordinations", "Coordination")
              if coordinations is not None else [None] * len(tasks))
    _check_threshold(large_threshold)
    if len(coords) != len(tasks):
        raise ValueError(f"coordinations must have {len(tasks)} entries, got {len(coords)}")
    if len(tasks) == 1 and isinstance(tasks[0], TrackingTask) and (
            coords[0] is None or isinstance(coords[0], Coordination)):
        out1 = [_solve_one(tasks[0], coords[0], options, large_threshold)]
        warn_unconverged(out1, "solve_many")
        return out1
    groups: dict[tuple[int, int, bool], list[int]] = {}
    for i, (t, c) in enumerate(zip(tasks, coords, strict=True)):
        if not isinstance(t, TrackingTask):
            raise TypeError(f"solve_many: tasks[{i}] must be a TrackingTask, got "
                            f"{type(t).__name__} (build one with TrackingTask(**fields) or "
                            "bimanual.io.taskio.parse_task)")
        if c is not None and not isinstance(c, Coordination):
            raise TypeError(f"solve_many: coordinations[{i}] must be a Coordination or None, "
                            f"got {type(c).__name__}")
        if c is not None and t.horizon < 3:
            coordination_terms(t, c)  # raises the TaskError naming the horizon
        groups.setdefault((t.horizon, t.free_dims, c is not None), []).append(i)
    out: list[AttentionResult | None] = [None] * len(tasks)
    for (_n, _k, coord), idx in groups.items():
        arrays = TaskArrays.from_tasks([tasks[i] for i in idx])
        carrays = (CoordinationArrays.from_coordinations([coords[i] for i in idx])
                   if coord else None)
        batch = solve_arrays(arrays, carrays, options, large_threshold)
        for i, res in zip(idx, batch.results(), strict=True):
            out[i] = res
    warn_unconverged(out, "solve_many")  # type: ignore[arg-type]  # logged, see bimanual._log
    return out  # type: ignore[return-value]


def _solve_one(task: TrackingTask, c: Coordination | None, options: SolverOptions | None,
               large_threshold: int | None) -> AttentionResult:
    """One validated task straight to the method (no :class:`TaskArrays` to build and
    check): the same columns, the same call, the same result as a batch of one."""
    if c is not None and task.horizon < 3:
        coordination_terms(task, c)  # raises the TaskError naming the horizon
    umax = math.inf if task.max_attention is None else float(task.max_attention)
    cols = np.array([[task.damping, task.control_penalty, task.margin, umax,
                      task.paddle_velocity, task.paddle_position, task.ball_position,
                      task.ball_velocity]], dtype=float)
    opp = None if c is None else np.array([[c.damping, c.control_penalty, c.position,
                                            c.margin, c.centering, c.estimate_code]])
    if opp is not None and c.estimate_code == _codes.ESTIMATE_CONSTRAINED:
        # the constrained reading has its own infeasible status and message: the batch path
        return solve_task_columns(task.horizon, task.free_dims, cols, opp, options,
                                  large_threshold).results()[0]
    return solve_one_task(task.horizon, task.free_dims, cols, opp, options, large_threshold)


def _as_list(items: object, name: str, kind: str) -> list:
    """``items`` (any iterable, a generator too) as a list; one object of ``kind`` or a
    non-iterable is a TypeError naming the argument."""
    if isinstance(items, (TrackingTask, Coordination, str, bytes, dict)):
        raise TypeError(f"solve_many: {name} must be a sequence of {kind} objects, got one "
                        f"{type(items).__name__} (wrap it in a list)")
    try:
        return list(items)  # type: ignore[call-overload]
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
                  options: SolverOptions | None) -> AttentionResult:
    """The single-task branch of :func:`solve_many` (the same result and warning) without
    its list handling and garbage-collector pause; anything else goes through
    :func:`solve_many` (which raises its TypeError)."""
    _check_options(options, "solve_attention" if c is not None else "solve_tracking")
    if isinstance(task, TrackingTask) and (c is None or isinstance(c, Coordination)):
        res = _solve_one(task, c, options, None)
        if res.status is Status.NOT_CONVERGED:
            warn_unconverged([res], "solve_attention" if c is not None else "solve_tracking")
        return res
    return solve_many([task], None if c is None else [c], options)[0]


def solve_tracking(task: TrackingTask, options: SolverOptions | None = None) -> AttentionResult:
    r"""Solve the tracking attention problem, eq. (10).

    .. math:: \min_{\mathbf q_p \ge 0} \mathbf q_p^\top \mathbf q_p
              \quad\text{s.t.}\quad |E(\mathbf q_p)| \le ε

    Returns
    -------
    AttentionResult
        ``status`` is ``optimal`` (zero attention when the paddle is already in the ball's
        way) or ``infeasible`` (ball out of reach under ``max_attention``, or ``N = 2``).
    """
    return _solve_single(task, None, options)


def solve_attention(task: TrackingTask, coordination: Coordination | None = None,
                    options: SolverOptions | None = None) -> AttentionResult:
    r"""Solve the full attention problem, eq. (24), over ``q_R = (q_pR, q_vR[N])``.

    .. math:: \min_{\mathbf q_R \ge 0}\; \mathbf q_p^\top\mathbf q_p + q_{vR}[N]^2
              + \hat q_{pL}^2 \quad\text{s.t.}\quad |E(\mathbf q_R)| \le ε

    with ``\hat q_{pL}`` from eq. (20) read as ``max(0, ...)`` (reading note 3, docs/reading-notes.md). Without
    ``coordination`` this is eq. (10).
    """
    return _solve_single(task, coordination, options)
