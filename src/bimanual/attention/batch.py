r"""Many attention problems at once (paper §IV): the one batch path of every solve.

A batch is a :class:`~bimanual.config.TaskArrays` (``b`` tracking tasks sharing a horizon
and truncation) and, for eq. (24), a :class:`~bimanual.config.CoordinationArrays` (their
opposing paddles). :func:`solve_arrays` turns them into columns, runs the method once
(:func:`.solver.solve_columns`: assembly, method and executed plan per task in compiled
code) and returns a :class:`~bimanual.results.BatchResult`; single tasks, rallies, sweeps,
files and the environment all go through it.

Under the exact reading of eq. (24) the opposing columns first get the table of the next
flight's optimal attention (:func:`exact_opposing`, :mod:`.exact`).

With coupling columns (:data:`bimanual._codes.COUPLING_COLUMNS`) the plans are the joint
plans of coupled actuators (docs/coupling.md) and the result also holds the idle paddle's
input and states.
"""

from __future__ import annotations

import functools

import numpy as np

from .._codes import (
    COORD_SIZE,
    ESTIMATE_CODES,
    ESTIMATE_CONSTRAINED,
    ESTIMATE_EXACT,
    INFEASIBLE_ESTIMATE,
    OPPOSING_COLUMNS,
    RICCATI_THRESHOLD,
    TASK_COLUMNS,
)
from .._errors import DimensionError, TaskError
from ..config import CoordinationArrays, TaskArrays, check_coupled, layout_columns
from ..results import BatchResult, Status
from .solver import SolverOptions, solve_columns

#: the smallest code of a reading of eq. (24) that needs more than the method's one call (the
#: exact table, the constrained reading's status)
_OWN_WORK = min(ESTIMATE_CONSTRAINED, ESTIMATE_EXACT)
#: the readings of eq. (24) by their codes in the opposing columns
_ESTIMATE_NAMES = {code: name for name, code in ESTIMATE_CODES.items()}

__all__ = ["TaskArrays", "CoordinationArrays", "BatchResult", "solve_arrays",
           "solve_task_columns", "exact_opposing", "columns"]


def columns(tasks: TaskArrays, coords: CoordinationArrays | None = None
            ) -> tuple[np.ndarray, np.ndarray | None]:
    """``(b, 8)`` task columns (:data:`bimanual._codes.TASK_COLUMNS`) and ``(b, 6)`` opposing
    columns (:data:`bimanual._codes.OPPOSING_COLUMNS`, None without ``coords``)."""
    cols = layout_columns(TASK_COLUMNS, len(tasks),
                          **{name: getattr(tasks, name) for name in TASK_COLUMNS})
    if coords is None:
        return cols, None
    if len(coords) != len(tasks):
        raise DimensionError(f"coords must have {len(tasks)} entries, got {len(coords)}")
    return cols, layout_columns(OPPOSING_COLUMNS, len(coords),
                                **{name: getattr(coords, name) for name in OPPOSING_COLUMNS})


def solve_arrays(tasks: TaskArrays, coords: CoordinationArrays | None = None,
                 options: SolverOptions | None = None,
                 large_threshold: int | None = None,
                 coupling: np.ndarray | None = None) -> BatchResult:
    r"""Solve eq. (10) (``coords=None``) or eq. (24) for every task of the batch.

    .. math:: \min_{\mathbf q \ge 0} \mathbf q_p^\top\mathbf q_p + q_{vR}[N]^2 + \hat q_{pL}^2
              \quad\text{s.t.}\quad |E(\mathbf q)| \le ε

    Tasks with more than ``large_threshold`` free weights (default :data:`RICCATI_THRESHOLD`)
    use the ``O(N)`` Riccati kind of data (:mod:`.kernel`). ``coupling`` (b, 6): validated
    coupling columns (:func:`bimanual.config.coupling_columns`): joint plans of coupled
    actuators (see :func:`solve_task_columns`).

    Raises
    ------
    TaskError
        With coordination and ``horizon < 3`` (no input reaches the opposing paddle's
        ``x_p[N]``).
    DimensionError
        When ``coords`` has another length than ``tasks``.
    """
    cols, opp = columns(tasks, coords)
    if opp is not None and tasks.horizon < 3:
        raise TaskError("horizon", "must be >= 3 with coordination: with horizon 2 no input "
                        "reaches the opposing paddle's x_p[N] (k_pL = 0, eq. 19)")
    return solve_task_columns(tasks.horizon, tasks.free_dims, cols, opp, options,
                              large_threshold, coupling)


def solve_task_columns(n: int, k: int, cols: np.ndarray, opp: np.ndarray | None,
                       options: SolverOptions | None = None,
                       large_threshold: int | None = None,
                       coupling: np.ndarray | None = None) -> BatchResult:
    """:func:`solve_arrays` on validated columns (``cols`` (b, 8), ``opp`` None or (b, 6),
    ``coupling`` None or (b, 6)): one call of the method, and the
    :class:`~bimanual.results.BatchResult`.

    Raises
    ------
    TaskError
        With ``coupling``: the rules of :func:`bimanual.config.check_coupled`, naming
        ``attention_dims`` beyond the dense kind of data (the joint plan has no ``O(N)``
        kind), or ``coupling.strength`` with a reading other than clamped and signed."""
    b = cols.shape[0]
    limit = RICCATI_THRESHOLD if large_threshold is None else int(large_threshold)
    if coupling is not None:
        codes = () if opp is None else set(opp[:, 5].tolist())
        check_coupled(k, opp is not None,
                      [_ESTIMATE_NAMES[c] for c in codes if c in _ESTIMATE_NAMES])
    # the readings of eq. (24) with work of their own, looked for only when a code that high
    # is present (a batch of one task pays for every NumPy call here)
    estimates = (opp[:, 5] if opp is not None and opp[:, 5].max(initial=0.0) >= _OWN_WORK
                 else None)
    if estimates is not None and (estimates == ESTIMATE_EXACT).any():
        opp = exact_opposing(n, k, cols, opp, options, limit)
    sol = solve_columns(n, k, cols, opp, options, limit, coupling)
    status = sol["status"].astype(int)
    flagged = None
    if estimates is not None and (estimates == ESTIMATE_CONSTRAINED).any():
        flagged = status == INFEASIBLE_ESTIMATE
        status = np.where(flagged, int(Status.INFEASIBLE.code), status)
    w = sol["w"]
    if opp is None and k == n - 1:
        qp = w  # the weights are q_p[2..N] (the method's own fresh array)
    else:
        qp = np.zeros((b, n - 1))
        qp[:, n - 1 - k:] = w[:, :k]
    qv = w[:, -1].copy() if opp is not None else np.zeros(b)
    qhat = sol["estimate"] if opp is not None else np.zeros(b)  # eq. (20)
    own = cols.copy()  # the tasks' columns as solved (the caller may reuse ``cols``)
    idle = sol.get("idle_control")
    return BatchResult._unchecked(
        functools.partial(_derived, n, own, qp, sol),
        attention=qp, velocity_attention=qv, estimated_next_attention=qhat,
        objective=sol["objective"], control=sol["control"],
        paddle_position=sol["paddle_position"], paddle_velocity=sol["paddle_velocity"],
        status=status, iterations=sol["iterations"].astype(int),
        multiplier=sol["multiplier"], horizon=n, attention_dims=k, margin=own[:, 2],
        max_attention=own[:, 3], infeasible_estimate=flagged,
        idle_control=idle, idle_paddle_position=sol.get("idle_position"),
        idle_paddle_velocity=sol.get("idle_velocity"),
        idle_control_cost=(None if coupling is None else coupling[:, 3] * np.einsum(
            "bi,bi->b", idle, idle)),
        factorizations=sol["factorizations"].astype(int))


def _derived(n: int, cols: np.ndarray, qp: np.ndarray, sol: dict, name: str) -> np.ndarray:
    """One of :data:`bimanual.results.DERIVED_FIELDS` of a batch (``cols`` its task columns,
    ``qp`` its ``q_p[2..N]``, ``sol`` the method's output), computed on first access."""
    if name == "cost":
        return np.einsum("bi,bi->b", qp, qp)  # J_pA = q_p^T q_p (eq. 10)
    if name == "error":  # E = e_1^T xi_p[N] - x_p[N] (eq. 11) of the executed plan
        return cols[:, 6] + (n - 1) * cols[:, 7] - sol["paddle_position"][:, -1]
    if name == "control_cost":
        u = sol["control"]
        return cols[:, 1] * np.einsum("bi,bi->b", u, u)  # r u^T u
    if name == "kkt_residual":  # 0 where the method reports none (nan)
        return np.nan_to_num(sol["kkt"], nan=0.0)
    raise ValueError(f"not a derived field: {name!r}")


def exact_opposing(n: int, k: int, cols: np.ndarray, opp: np.ndarray,
                   options: SolverOptions | None = None,
                   large_threshold: int | None = None) -> np.ndarray:
    r"""The opposing columns ``(b, 6)`` extended by the exact reading's table of ``J*_L``
    (:mod:`.exact`) for the rows whose ``estimate`` is ``"exact"`` (the others get an empty
    table): one batched solve of the next flights' tracking problems (eq. 10) at every knot,
    their values and envelope slopes. Returns ``(b, exact.EXACT_WIDTH)``.

    Raises
    ------
    TaskError
        Naming ``reading.estimate`` when the next flights have more than
        ``large_threshold`` free weights (the slopes need the dense ``P``).
    """
    import bimanual.attention.exact as _exact  # (compiled code: loaded on first use)
    import bimanual.attention.kernel as _kernel

    from .assembly import column_space

    b = cols.shape[0]
    limit = RICCATI_THRESHOLD if large_threshold is None else int(large_threshold)
    if k + 1 > limit:
        raise TaskError("reading.estimate", f"'exact' builds a dense k x k system per knot: at "
                        f"most {limit} free attention weights, got {k + 1} (set "
                        "attention_dims)")
    out = np.zeros((b, _exact.EXACT_WIDTH))
    out[:, :COORD_SIZE] = opp[:, :COORD_SIZE]
    rows = np.flatnonzero(opp[:, 5] == ESTIMATE_EXACT)
    if not rows.size:
        return out
    c, o = cols[rows], opp[rows]
    ft = _exact.flight_terms(n, c, o)
    mu = _exact.knots(ft["mu_max"], _exact.dead_band(n, o, ft))
    nxt = _exact.next_flight_columns(n, c, o, mu, ft)
    res = solve_task_columns(n, k, nxt, None, options, large_threshold)
    # the next flight's P = C C^T depends on the opposing damping alone: once per task
    kk = mu.shape[1]
    steps = np.arange(n - k + 1, n + 1, dtype=float)  # dz_t/dv = t
    w = res.attention[:, n - 1 - k:]
    slope = np.empty(nxt.shape[0])
    g, x = np.empty((k, k)), np.empty((k, k + 1))
    for i in range(rows.size):
        p = column_space(n, k, nxt[i * kk])[0]
        for j in range(i * kk, (i + 1) * kk):
            de = _kernel.error_only(p, steps, w[j], float(nxt[j, 1]), k - 1, g, x)
            slope[j] = _exact.envelope_slope(res.multiplier[j], res.error[j], de)
    infeasible = res.status == Status.INFEASIBLE.code
    value = np.where(infeasible, np.minimum(k * np.square(nxt[:, 3]), 1e300), res.cost)
    slope = np.where(infeasible | ~np.isfinite(slope), 0.0, slope)
    out[rows, COORD_SIZE:] = _exact.table_rows(mu, value.reshape(mu.shape),
                                                 slope.reshape(mu.shape), ft)
    return out
