r"""The plan of a paddle with several balls due (juggling; docs/juggling.md), for Python
callers: :func:`solve_plan` assembles one plan (:func:`.assembly.assemble_plan`) and solves it
with the project's method extended to one margin per ball (:mod:`.plans`, :mod:`.margins`).

The problem (eqs. 9–10 and 24 with one target, one margin and one charge per ball ``j``; an
optional per-step capacity ``Q_max``):

.. math:: \min_{0 \le q \le u} \sum_j \sum_t q_j[t]^2 + \sum_j \hat q_{L,j}(q_{v,j})^2
          \quad\text{s.t.}\quad |E_j| \le ε \ (\text{each ball}),\qquad
          \sum_j q_j[t] \le Q_{max} \ (\text{each step } t)

with ``u`` the LQ tracking input of eq. (9) for all targets at once (one closed form).
"""

from __future__ import annotations

import numpy as np

from .._codes import MAX_BALLS
from .._errors import TaskError
from ..config import (
    Coordination,
    SolverOptions,
    TrackingTask,
    opposing_columns,
    task_columns,
)
from ..results import PlanSolution, Status
from .solver import solve_plan_columns

__all__ = ["PlanSolution", "solve_plan"]


def _check_balls(task: TrackingTask, balls) -> np.ndarray:
    b = np.asarray(balls, dtype=float)
    if b.ndim != 2 or b.shape[1] != 4 or b.shape[0] < 1:
        raise TaskError("balls", f"must be rows [hit, y1, vy, x_pL] (B, 4) with B >= 1, "
                        f"got shape {b.shape}")
    if b.shape[0] > MAX_BALLS:
        raise TaskError("balls", f"at most {MAX_BALLS} balls, got {b.shape[0]}")
    if not np.all(np.isfinite(b)):
        raise TaskError("balls", "must be finite")
    hits = b[:, 0]
    n = int(task.horizon)
    if np.any(hits != np.round(hits)) or np.any(hits < 2) or np.any(hits > n):
        raise TaskError("balls", f"hit steps must be integers in 2..{n}, got {hits.tolist()}")
    if np.any(np.diff(hits) <= 0):
        raise TaskError("balls", f"hit steps must be strictly increasing, got {hits.tolist()}")
    return np.ascontiguousarray(b)


def solve_plan(task: TrackingTask, balls, coordination: Coordination | None = None,
               capacity: float | None = None,
               options: SolverOptions | None = None) -> PlanSolution:
    r"""Solve the plan of the paddle of ``task`` for the balls due in its window.

    Parameters
    ----------
    task : TrackingTask
        The receiving paddle (horizon ``N``, damping, control penalty, margin ``ε``, its state
        ``x[1]``, ``attention_dims`` ``k``, ``max_attention``); its ball fields are not used.
    balls : (B, 4) array_like
        Per ball ``[t_j, y1_j, vy_j, x_pL,j]``, sorted by ``t_j``: the plan step ``2..N`` of
        its hit, the start (m) and vertical velocity (m/step) of the ``N``-step flight that
        ends there, and (with coordination) the opposing paddle's predicted position (m).
    coordination : Coordination, optional
        The opposing paddle (eq. 24 per ball; its ``position`` is not used).
    capacity : float, optional
        The per-step attention capacity ``Q_max`` (none by default).
    options : SolverOptions, optional

    Returns
    -------
    PlanSolution

    Raises
    ------
    TaskError
        ``balls`` or ``capacity`` malformed.

    Notes
    -----
    One ball at ``t_1 = N`` without capacity is the paper's task and is solved by the
    one-margin method itself (the same computation as :func:`.problems.solve_tracking`).
    """
    b = _check_balls(task, balls)
    if capacity is not None and not (np.isfinite(capacity) and capacity > 0):
        raise TaskError("capacity", f"must be a positive number, got {capacity!r}")
    cap = np.inf if capacity is None else float(capacity)
    n, k = int(task.horizon), int(task.free_dims)
    oc = opposing_columns(coordination) if coordination is not None else None
    out = solve_plan_columns(n, k, task_columns(task), oc, b[None],
                                    np.array([b.shape[0]]), np.array([cap]), options)
    return PlanSolution(
        status=Status.from_code(int(out["status"][0])), attention=out["attention"][0],
        velocity_attention=out["velocity_attention"][0], error=out["error"][0],
        multiplier=out["multiplier"][0], estimate=out["estimate"][0],
        objective=float(out["objective"][0]), kkt=float(out["kkt"][0]),
        worst_error=float(out["worst_error"][0]), control=out["control"][0],
        paddle_velocity=out["paddle_velocity"][0], paddle_position=out["paddle_position"][0],
        iterations=int(out["iterations"][0]), factorizations=int(out["factorizations"][0]))
