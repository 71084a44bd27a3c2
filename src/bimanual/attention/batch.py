r"""Struct-of-arrays form of the attention problems (paper §II–IV), for many tasks at once.

A task is one frozen dataclass (:class:`~bimanual.config.TrackingTask`). Batches and rallies
solve thousands of them, so a batch of tasks is *one* object holding arrays (the records live
in :mod:`bimanual.config`, re-exported here):

* :class:`~bimanual.config.TaskArrays` — ``b`` tracking tasks (eq. 10) sharing a horizon and
  truncation.
* :class:`~bimanual.config.CoordinationArrays` — the opposing paddle of each task
  (eqs. 17–23).
* :func:`coordination_arrays_terms` — eqs. (17)–(20) for all tasks
  (the vectorised :func:`~bimanual.attention.problems.coordination_terms`).
* :func:`kernel_arrays` — the attention-space rows ``C``, ``P = C C^T``, ``z`` and the error
  row (see :mod:`._kernel`).
* :func:`solve_arrays` — solve the batch with
  :func:`~bimanual.attention.solver.solve_columns`; returns a :class:`BatchResult`.

Closed forms (no matrix powers)
-------------------------------
With ``A = e^{A'}`` of eq. (1) (state ``x = [x_v, x_p]``) and ``B = [1, 0]^T``,

.. math:: A^j x = \begin{bmatrix} e^{-jδ} x_v \\ x_p + g_j x_v\end{bmatrix},\qquad
          A^j B = \begin{bmatrix} e^{-jδ} \\ g_j\end{bmatrix},\qquad
          g_j = \frac{1 - e^{-jδ}}{δ}\ (\to j \text{ as } δ \to 0).

So in eq. (4) the position row of step ``t`` has ``g_{t-1-s}`` in column ``s < t`` (zero at
``s = t-1``), the velocity row ``e^{-δ(t-1-s)}``, and the free response of eq. (3) is
``A^{t-1} x[1]``. Every quantity below is built from these for all tasks at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import bimanual.attention.exact as _exact

from .._codes import (
    COORD_SIZE,
    ESTIMATE_CLAMPED,
    ESTIMATE_CONSTRAINED,
    ESTIMATE_EXACT,
    INFEASIBLE_ESTIMATE,
    RICCATI_THRESHOLD,
    TASK_COLUMNS,
)
from .._errors import DimensionError, TaskError
from ..config import CoordinationArrays, TaskArrays
from ..model.dynamics import decay_and_drift
from ..results import AttentionResult, BatchResult, Status, status_message
from .exact import EXACT_WIDTH
from .solver import SolverOptions, solve_columns, solve_one

#: free attention weights above which a task uses the ``O(N)`` Riccati kernel of the method
#: (the rule is :func:`bimanual.attention.method.kernel_kind`; this is its threshold)
LARGE_THRESHOLD = RICCATI_THRESHOLD

__all__ = [
    "TaskArrays",
    "CoordinationArrays",
    "CoordinationTermArrays",
    "BatchResult",
    "coordination_arrays_terms",
    "kernel_arrays",
    "solve_arrays",
    "solve_task_columns",
    "solve_one_task",
    "exact_opposing",
    "decay_and_drift",
]



@dataclass(frozen=True)
class CoordinationTermArrays:
    """The scalars of eqs. (17)–(23) for every task (fields as in
    :class:`~bimanual.attention.problems.CoordinationTerms`), each ``(b,)``."""

    velocity_target: np.ndarray  # v_d, eq. (18)
    zero_input_velocity: np.ndarray  # v_o, eq. (19)
    gamma_left: np.ndarray
    gamma_right: np.ndarray
    kappa1: np.ndarray
    kappa2: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    margin: np.ndarray

    def as_arrays(self) -> dict[str, np.ndarray]:
        """The coordination scalars of eq. (20) by name."""
        return {"gamma_left": self.gamma_left, "gamma_right": self.gamma_right,
                "alpha": self.alpha, "beta": self.beta, "margin": self.margin}

    def matrix(self, estimate: float = ESTIMATE_CLAMPED) -> np.ndarray:
        """``(b, 6)`` ``[γ_L, γ_R, α, β, ε_c, estimate]``: the coordination vector of
        :mod:`.method`."""
        out = np.empty((self.alpha.shape[0], COORD_SIZE))
        out[:, 0], out[:, 1], out[:, 2] = self.gamma_left, self.gamma_right, self.alpha
        out[:, 3], out[:, 4], out[:, 5] = self.beta, self.margin, estimate
        return out


def _check_pair(tasks: TaskArrays, coords: CoordinationArrays) -> None:
    if len(coords) != len(tasks):
        raise DimensionError(f"coords must have {len(tasks)} entries, got {len(coords)}")


def coordination_arrays_terms(tasks: TaskArrays,
                              coords: CoordinationArrays) -> CoordinationTermArrays:
    r"""Eqs. (17)–(20) for every task: the vectorised
    :func:`~bimanual.attention.problems.coordination_terms`.

    .. math:: v_d = \frac{c\,x_{pL}[N] - e_1^\top\xi_p[N]}{N} - e_1^\top\xi_v[N],\quad
              v_o = e^{-(N-1)δ_R} x_{vR}[1],\quad
              γ_L = \frac{r_L}{\sum_{j=0}^{N-2} g_{j,L}^2},\quad
              γ_R = \frac{r_R}{\sum_{j=0}^{N-2} e^{-2jδ_R}}

    Raises
    ------
    TaskError
        ``horizon`` below 3 (no input reaches the opposing paddle's ``x_p[N]``).
    """
    _check_pair(tasks, coords)
    n = tasks.horizon
    if n < 3:
        raise TaskError("horizon", "must be >= 3 with coordination: with horizon 2 no input "
                        "reaches the opposing paddle's x_p[N] (k_pL = 0, eq. 19)")
    j = np.arange(n - 1)  # N-1-s for s = N-1..1
    y_n = tasks.ball_at_collision
    vy = tasks.ball_velocity
    c, x_l = coords.centering, coords.position
    v_d = (c * x_l - y_n) / n - vy  # Eq. (18) with centering
    decay_end, _ = decay_and_drift(tasks.damping, n - 1)
    v_o = decay_end * tasks.paddle_velocity  # Eq. (19): e_v^T A^{N-1} x_R[1]
    _, g_l = decay_and_drift(coords.damping[:, None], j)  # b_pL[N] entries
    e_r, _ = decay_and_drift(tasks.damping[:, None], j)  # b_vR[N] entries
    k_pl = np.einsum("bj,bj->b", g_l, g_l)
    k_vr = np.einsum("bj,bj->b", e_r, e_r)
    kappa1 = y_n - x_l  # Eq. (20)
    kappa2 = vy + v_o
    with np.errstate(divide="ignore"):  # k = 0 (a degenerate paddle): γ = inf, not_converged
        gamma_l, gamma_r = coords.control_penalty / k_pl, tasks.control_penalty / k_vr
    return CoordinationTermArrays(
        velocity_target=v_d, zero_input_velocity=v_o,
        gamma_left=gamma_l, gamma_right=gamma_r,
        kappa1=kappa1, kappa2=kappa2, alpha=kappa1 + n * kappa2,
        beta=c * x_l - y_n - n * vy - n * v_o, margin=coords.margin.copy())


def _lifted_rows(damping: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity rows of ``B_bar`` (eq. 4) for ``t = 2..N``: ``(b, N-1, N-1)``
    each; row ``t-2``, column ``s-1`` holds ``A^{t-1-s} B`` for ``s < t``."""
    t = np.arange(2, horizon + 1)[:, None]
    s = np.arange(1, horizon)[None, :]
    lag = t - 1 - s
    lower = lag >= 0
    # the closed forms at the N-1 distinct lags, then gathered (N-1 times fewer exp calls)
    decay, drift = decay_and_drift(damping[:, None], np.arange(horizon - 1))
    idx = np.where(lower, lag, 0)
    return (np.where(lower, drift[:, idx], 0.0), np.where(lower, decay[:, idx], 0.0))


def _free_response(tasks: TaskArrays) -> tuple[np.ndarray, np.ndarray]:
    """``A^{t-1} x[1]`` for ``t = 2..N`` (eq. 3): velocities and positions, ``(b, N-1)``."""
    decay, drift = decay_and_drift(tasks.damping[:, None], np.arange(1, tasks.horizon))
    v1, p1 = tasks.paddle_velocity[:, None], tasks.paddle_position[:, None]
    return decay * v1, p1 + drift * v1


def kernel_arrays(tasks: TaskArrays, coords: CoordinationArrays | None = None,
                  terms: CoordinationTermArrays | None = None,
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    r"""Attention-space data of every task (see :mod:`._kernel`).

    Returns
    -------
    rows : (b, m, N-1) ndarray
        ``C``: the position rows ``b_p[t]^T`` of the free steps and, with coordination, the
        terminal velocity row ``b_v[N]^T`` (``m = k`` or ``k + 1``).
    p : (b, m, m) ndarray
        ``P = C C^T``.
    z : (b, m) ndarray
        Zero-input errors: ``e_1^T ξ_p[t] - e_p^T A^{t-1} x[1]`` and ``v_d - e_v^T A^{N-1}
        x[1]``.
    i_err : int
        Row of ``t = N`` (``E``, eq. 11).
    """
    return _kernel_parts(tasks, coords, terms)[:4]


def _kernel_parts(tasks: TaskArrays, coords: CoordinationArrays | None,
                  terms: CoordinationTermArrays | None):
    """:func:`kernel_arrays` and the lifted rows and free response it was built from
    (``rows, p, z, i_err, pos, vel, fv, fp``), reused for the executed plan."""
    n, k = tasks.horizon, tasks.free_dims
    pos, vel = _lifted_rows(tasks.damping, n)
    fv, fp = _free_response(tasks)
    ball = tasks.ball_trajectory()
    rows = pos[:, n - 1 - k:]  # steps t = N-k+1..N
    z = ball[:, n - k:] - fp[:, n - 1 - k:]  # z_p[t] = e_1^T ξ_p[t] - e_p^T A^{t-1} x[1]
    if coords is not None:
        if terms is None:
            terms = coordination_arrays_terms(tasks, coords)
        rows = np.concatenate([rows, vel[:, -1:]], axis=1)  # terminal velocity row b_v[N]^T
        z = np.concatenate([z, (terms.velocity_target - fv[:, -1])[:, None]], axis=1)
    p = rows @ np.swapaxes(rows, -1, -2)
    return rows, p, z, k - 1, pos, vel, fv, fp


def _empty_result(tasks: TaskArrays) -> BatchResult:
    n = tasks.horizon
    z1, z2 = np.zeros(0), np.zeros((0, n - 1))
    return BatchResult(z2, z1, z1, z1, z1, z1, z2, z1, z2, z2, np.zeros(0, int),
                       np.zeros(0, int), z1, z1, n, tasks.free_dims, z1, z1)


def solve_arrays(tasks: TaskArrays, coords: CoordinationArrays | None = None,
                 options: SolverOptions | None = None,
                 large_threshold: int | None = None) -> BatchResult:
    r"""Solve eq. (10) (``coords=None``) or eq. (24) for every task of the batch.

    .. math:: \min_{\mathbf q \ge 0} \mathbf q_p^\top\mathbf q_p + q_{vR}[N]^2 + \hat q_{pL}^2
              \quad\text{s.t.}\quad |E(\mathbf q)| \le ε

    One call of :func:`~bimanual.attention.solver.solve_columns` (assembly from the closed
    forms, the method, and the executed plan of eqs. 9 and 2, per task in compiled code).
    Tasks with more than ``large_threshold`` free weights (default :data:`LARGE_THRESHOLD`)
    use the ``O(N)`` Riccati kernel of the same method
    (:func:`~bimanual.attention.method.kernel_kind`).

    Returns
    -------
    BatchResult
        ``BatchResult.result(i)`` equals ``solve_attention(task_i, coordination_i)``.

    Raises
    ------
    TaskError
        With coordination and ``horizon < 3``.
    DimensionError
        When ``coords`` has another length than ``tasks``.
    """
    if coords is not None:
        _check_pair(tasks, coords)
        if tasks.horizon < 3:
            coordination_arrays_terms(tasks, coords)  # raises the TaskError naming horizon
    b, n, k = len(tasks), tasks.horizon, tasks.free_dims
    if b == 0:
        return _empty_result(tasks)
    cols = np.stack([getattr(tasks, name) for name in TASK_COLUMNS], axis=1)
    opp = None
    if coords is not None:
        opp = np.stack([coords.damping, coords.control_penalty, coords.position,
                        coords.margin, coords.centering, coords.estimate], axis=1)
    return solve_task_columns(n, k, cols, opp, options, large_threshold)


def solve_task_columns(n: int, k: int, cols: np.ndarray, opp: np.ndarray | None,
                       options: SolverOptions | None = None,
                       large_threshold: int | None = None) -> BatchResult:
    """:func:`solve_arrays` on already validated task columns (``cols`` (b, 8) in the order
    of :data:`bimanual._codes.TASK_COLUMNS`, ``opp`` None or (b, 6)): one call of the method, and the
    :class:`BatchResult`. The single-task path of :func:`.problems.solve_many` uses it
    directly (a :class:`~.problems.TrackingTask` is validated already)."""
    b = cols.shape[0]
    limit = LARGE_THRESHOLD if large_threshold is None else int(large_threshold)
    constrained = opp is not None and bool(np.any(opp[:, 5] == ESTIMATE_CONSTRAINED))
    if constrained and k + 1 > limit:
        raise TaskError("reading.estimate", f"'constrained' needs the dense kernel: at most "
                        f"{limit} free attention weights, got {k + 1} (set attention_dims)")
    if opp is not None and opp.shape[1] == COORD_SIZE and bool(
            np.any(opp[:, 5] == ESTIMATE_EXACT)):
        opp = exact_opposing(n, k, cols, opp, options, limit)
    sol = solve_columns(n, k, cols, opp, options, limit)
    status = sol["status"].astype(int)
    flagged = None
    if constrained:
        flagged = status == INFEASIBLE_ESTIMATE
        status = np.where(flagged, int(Status.INFEASIBLE.code), status)
    w = sol["w"]
    qp = np.zeros((b, n - 1))
    qp[:, n - 1 - k:] = w[:, :k]
    qv = w[:, -1].copy() if opp is not None else np.zeros(b)
    qhat = sol["estimate"] if opp is not None else np.zeros(b)  # eq. (20)
    cost = np.einsum("bi,bi->b", qp, qp)
    u, x_p = sol["control"], sol["paddle_position"]
    r = cols[:, 1]
    y_n = cols[:, 6] + (n - 1) * cols[:, 7]  # e_1^T xi_p[N]
    return BatchResult(
        attention=qp, velocity_attention=qv, estimated_next_attention=qhat, cost=cost,
        objective=cost + qv**2 + qhat**2, error=y_n - x_p[:, -1],
        control=u, control_cost=r * np.einsum("bi,bi->b", u, u),
        paddle_position=x_p, paddle_velocity=sol["paddle_velocity"],
        status=status, iterations=sol["iterations"].astype(int),
        kkt_residual=np.nan_to_num(sol["kkt"], nan=0.0), multiplier=sol["multiplier"],
        horizon=n, attention_dims=k, margin=cols[:, 2].copy(),
        max_attention=cols[:, 3].copy(), infeasible_estimate=flagged)



def exact_opposing(n: int, k: int, cols: np.ndarray, opp: np.ndarray,
                   options: SolverOptions | None = None,
                   large_threshold: int | None = None) -> np.ndarray:
    r"""The opposing columns ``(b, 6)`` extended by the exact reading's table of ``J*_L``
    (:mod:`.exact`) for the rows whose ``estimate`` is ``"exact"`` (the others get an empty
    table): one batched solve of the next flights' tracking problems (eq. 10) at every knot,
    their values and envelope slopes (dense ``P`` of the next flights: at most
    ``large_threshold`` free weights, else :class:`TaskError` naming ``reading.estimate``).
    Returns ``(b, EXACT_WIDTH)``."""
    b = cols.shape[0]
    limit = LARGE_THRESHOLD if large_threshold is None else int(large_threshold)
    if k + 1 > limit:
        raise TaskError("reading.estimate", f"'exact' builds a dense k x k system per knot: at "
                        f"most {limit} free attention weights, got {k + 1} (set "
                        "attention_dims)")
    out = np.zeros((b, EXACT_WIDTH))
    out[:, :COORD_SIZE] = opp
    rows = np.flatnonzero(opp[:, 5] == ESTIMATE_EXACT)
    if not rows.size:
        return out
    c, o = cols[rows], opp[rows]
    ft = _exact.flight_terms(n, c, o)
    mu = _exact.knots(ft["mu_max"], _exact.dead_band(n, o, ft))
    nxt = _exact.next_flight_columns(n, c, o, mu, ft)
    res = solve_task_columns(n, k, nxt, None, options, large_threshold)
    # P = C C^T depends on the opposing damping alone: once per task, shared by its knots
    one = nxt[::mu.shape[1]]
    tasks = TaskArrays(horizon=n, damping=one[:, 0], control_penalty=one[:, 1],
                       margin=one[:, 2], max_attention=one[:, 3], paddle_velocity=one[:, 4],
                       paddle_position=one[:, 5], ball_position=one[:, 6],
                       ball_velocity=one[:, 7], attention_dims=k)
    p = np.repeat(kernel_arrays(tasks)[1], mu.shape[1], axis=0)
    w = res.attention[:, n - 1 - k:]
    slope = _exact.envelope_slopes(p, w, nxt[:, 1], res.multiplier, res.error,
                                   np.arange(n - k + 1, n + 1))
    infeasible = res.status == Status.INFEASIBLE.code
    value = np.where(infeasible, np.minimum(k * np.square(nxt[:, 3]), 1e300), res.cost)
    slope = np.where(infeasible | ~np.isfinite(slope), 0.0, slope)
    out[rows, COORD_SIZE:] = _exact.table_rows(mu, value.reshape(mu.shape),
                                               slope.reshape(mu.shape), ft)
    return out


def _finite_kkt(v: float) -> float:
    """``np.nan_to_num(v, nan=0.0)`` for one float (as :func:`solve_task_columns`)."""
    if v != v:
        return 0.0
    if v in (math.inf, -math.inf):
        return math.copysign(np.finfo(float).max, v)
    return v


def solve_one_task(n: int, k: int, cols: np.ndarray, opp: np.ndarray | None,
                   options: SolverOptions | None = None,
                   large_threshold: int | None = None) -> AttentionResult:
    """:func:`solve_task_columns` for one task (``cols`` (1, 8) and ``opp`` None or (1, 6),
    float64), straight to its :class:`~bimanual.results.AttentionResult`: the same call of
    the method and the same arithmetic on its outputs, without the :class:`BatchResult`
    (the single-solve path of :func:`bimanual.solve_tracking`)."""
    limit = LARGE_THRESHOLD if large_threshold is None else int(large_threshold)
    if opp is not None and opp.shape[1] == COORD_SIZE and opp[0, 5] == ESTIMATE_EXACT:
        opp = exact_opposing(n, k, cols, opp, options, limit)
    w, st, its, (lam, _f, _e, kkt, qhat), u, v, x_p = solve_one(n, k, cols, opp, options,
                                                                 limit)
    qp = np.zeros((1, n - 1))
    qp[0, n - 1 - k:] = w[:k]
    has = opp is not None
    qv = float(w[-1]) if has else 0.0
    if not has:
        qhat = 0.0
    cost = float(np.einsum("bi,bi->b", qp, qp)[0])
    row = cols[0].tolist()
    r, eps, umax, y1, vy = row[1], row[2], row[3], row[6], row[7]
    err = (y1 + (n - 1) * vy) - float(x_p[-1])  # e_1^T xi_p[N] - x_p[N]
    code = Status.from_code(st)
    msg = (code.default_message if code is Status.OPTIMAL and its
           else status_message(code, its, err, eps, umax, n))
    return AttentionResult._unchecked(
        status=code, message=msg, attention=qp[0], velocity_attention=qv, cost=cost,
        objective=cost + qv * qv + qhat * qhat, error=err, control=u,
        control_cost=r * float(np.einsum("bi,bi->b", u[None], u[None])[0]),
        paddle_position=x_p, paddle_velocity=v, estimated_next_attention=qhat,
        iterations=its, kkt_residual=_finite_kkt(kkt), multiplier=lam, attention_dims=k)
