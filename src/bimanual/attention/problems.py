r"""Upper controller (paper §IV): the tracking (eq. 10) and full (eq. 24) attention problems.

* :class:`TrackingTask` — one paddle, one flight: the data of eq. (10).
* :class:`Coordination` — what the receiving paddle knows about the opposing one, for the
  coordination terms of eqs. (17)–(23).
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

from .._errors import TaskError
from .._gc import cyclic_gc_paused
from ..model.dynamics import PaddleModel
from ..results import AttentionResult, Status, warn_unconverged
from . import _codes
from ._kernel import error_only
from .batch import (
    CoordinationArrays,
    TaskArrays,
    solve_arrays,
    solve_one_task,
    solve_task_columns,
)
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

#: Largest horizon ``N`` accepted anywhere (tasks, batches, scenarios, files): beyond it a
#: single solve needs minutes and ``O(N^2)`` memory. Documented in docs/scenarios.md.
MAX_HORIZON = 5000
#: the rule of every horizon (tasks, batches, files), in the words of the error messages
HORIZON_RULE = f"must be an integer in 2..{MAX_HORIZON}"


def horizons_ok(values: np.ndarray) -> np.ndarray:
    """Elementwise: the (integer) horizons within ``2..MAX_HORIZON``."""
    return (values >= 2) & (values <= MAX_HORIZON)


def check_horizon(n: object) -> int:
    """``n`` as an ``int`` if it obeys :data:`HORIZON_RULE`, else the :class:`TaskError`
    naming ``horizon`` (the one check of :class:`TrackingTask`, :class:`.batch.TaskArrays`
    and, vectorised as :func:`horizons_ok`, of :mod:`bimanual.io.taskio`)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise TaskError("horizon", f"{HORIZON_RULE}, got {n!r}")
    if not horizons_ok(n):
        raise TaskError("horizon", f"{HORIZON_RULE}, got {int(n)}")
    return int(n)



def _finite(field: str, value: object, *, lo: float | None = None, lo_open: bool = False,
            hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TaskError(field, f"must be a number, got {type(value).__name__}")
    try:
        v = float(value)
    except OverflowError:  # an int beyond the float range, e.g. 10**400
        v = math.inf
    if not math.isfinite(v):
        try:
            shown = repr(value)
        except ValueError:  # an int too long to print (sys.get_int_max_str_digits)
            shown = "a huge integer"
        raise TaskError(field, f"must be a finite number, got "
                        f"{shown if len(shown) <= 40 else shown[:37] + '...'}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise TaskError(field, f"must be {'>' if lo_open else '>='} {lo:g}, got {value!r}")
    if hi is not None and v > hi:
        raise TaskError(field, f"must be <= {hi:g}, got {value!r}")
    return v


@dataclass(frozen=True)
class TrackingTask:
    r"""One paddle receiving one flight: the data of the tracking problem (eq. 10).

    Attributes
    ----------
    horizon : int
        ``2 <= N <=`` :data:`MAX_HORIZON`: steps per flight, collision at ``t = N``.
    damping : float
        ``δ >= 0`` (1/step) of this paddle.
    control_penalty : float
        ``r > 0``.
    margin : float
        ``ε > 0`` (m): allowed ``|E|`` at the collision.
    paddle_position, paddle_velocity : float
        Paddle state ``x[1]`` at ``t = 1`` (m, m/step).
    ball_position, ball_velocity : float
        Ball's vertical position at ``t = 1`` (m) and vertical velocity (m/step); its
        position at step ``t`` is ``ball_position + (t-1) ball_velocity``.
    attention_dims : int or None
        ``None``: all of ``q_p[2..N]`` is free; ``k``: only the last ``k`` entries
        (reading note 7, docs/reading-notes.md; the paper uses ``k = 4``).
    max_attention : float or None
        Optional bound on every entry of ``q`` (reading note 11, docs/reading-notes.md).
    """

    horizon: int = 10
    damping: float = 1.0
    control_penalty: float = 1.0
    margin: float = 0.03
    paddle_position: float = 0.0
    paddle_velocity: float = 0.0
    ball_position: float = 0.0
    ball_velocity: float = 0.05
    attention_dims: int | None = None
    max_attention: float | None = None

    def __post_init__(self) -> None:
        n = check_horizon(self.horizon)
        _finite("damping", self.damping, lo=0.0)
        _finite("control_penalty", self.control_penalty, lo=0.0, lo_open=True)
        _finite("margin", self.margin, lo=0.0, lo_open=True)
        _finite("paddle.position", self.paddle_position)
        _finite("paddle.velocity", self.paddle_velocity)
        _finite("ball.position", self.ball_position)
        _finite("ball.velocity", self.ball_velocity)
        k = self.attention_dims
        if k is not None:
            if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
                raise TaskError("attention_dims", f"must be null or an integer in 1..{n - 1}, "
                                f"got {k!r}")
            if not 1 <= k <= n - 1:
                raise TaskError("attention_dims", f"must be null or an integer in 1..{n - 1}, "
                                f"got {k}")
        if self.max_attention is not None:
            _finite("max_attention", self.max_attention, lo=0.0, lo_open=True)

    @property
    def free_dims(self) -> int:
        """Number of free entries at the end of ``q_p``."""
        return self.horizon - 1 if self.attention_dims is None else int(self.attention_dims)

    @property
    def paddle_state(self) -> np.ndarray:
        """``x[1] = [velocity, position]``."""
        return np.array([self.paddle_velocity, self.paddle_position], dtype=float)

    def ball_trajectory(self) -> np.ndarray:
        """Vertical ball positions at ``t = 1..N`` (m)."""
        return self.ball_position + np.arange(self.horizon) * self.ball_velocity

    @property
    def ball_at_collision(self) -> float:
        """``e_1^T ξ_p[N] = y_1 + (N-1) v_y`` (m)."""
        return self.ball_position + (self.horizon - 1) * self.ball_velocity


@dataclass(frozen=True)
class Coordination:
    r"""The opposing paddle, as the receiving paddle sees it when it plans (§IV-B).

    Attributes
    ----------
    damping, control_penalty : float
        ``δ_L`` and ``r_L`` of the opposing paddle.
    position : float
        ``x_pL[N]``: the opposing paddle's position at the collision step ``t = N`` (it
        coasts, so this is predictable); eq. (17) assumes it stays there until ``t = 2N``.
    margin : float
        ``ε_c`` of the estimate (20); larger means weaker coordination (reading note 5, docs/reading-notes.md).
    centering : float
        Fraction ``c`` of ``x_pL[N]`` aimed at in ``v_d`` (eq. 18 with reading note 4, docs/reading-notes.md).
    estimate : {"clamped", "signed", "constrained", "exact"}
        The reading of ``\hat q_{pL}`` in eq. (24) (reading note 3): ``max(0, raw)``, the raw
        value of eq. (20), or ``raw >= 0`` as a constraint of the plan; ``"exact"`` charges the
        opposing paddle's optimal tracking attention instead (:mod:`bimanual.attention.exact`).
    """

    damping: float
    control_penalty: float
    position: float
    margin: float = 0.03
    centering: float = 1.0
    estimate: str = "clamped"

    def __post_init__(self) -> None:
        _finite("coordination.damping", self.damping, lo=0.0)
        _finite("coordination.control_penalty", self.control_penalty, lo=0.0, lo_open=True)
        _finite("coordination.position", self.position)
        _finite("coordination.margin", self.margin, lo=0.0, lo_open=True)
        _finite("coordination.centering", self.centering, lo=0.0, hi=1.0)
        if not isinstance(self.estimate, str) or self.estimate not in _codes.ESTIMATE_CODES:
            raise TaskError("coordination.estimate", "must be one of "
                            f"{', '.join(sorted(_codes.ESTIMATE_CODES))}, got {self.estimate!r}")

    @property
    def estimate_code(self) -> float:
        """The code of :attr:`estimate` in the method's coordination vector."""
        return _codes.ESTIMATE_CODES[self.estimate]


@dataclass(frozen=True)
class CoordinationTerms:
    r"""The scalars of eqs. (17)–(23) for one flight.

    ``z_pL(μ) = alpha + beta μ`` is the opposing paddle's predicted miss distance (m) after a
    hit with velocity ``μ v_d + (1-μ) v_o`` (reading note 4, docs/reading-notes.md); with ``c = 1`` it equals
    ``(1-μ)(κ_1 + N κ_2)`` of eq. (20).
    """

    velocity_target: float  # v_d, eq. (18) (m/step)
    zero_input_velocity: float  # v_o, eq. (19) (m/step)
    gamma_left: float  # γ_L = r_L / k_pL
    gamma_right: float  # γ_R = r_R / k_vR
    kappa1: float  # e_1^T ξ_p[N] - x_pL[N]
    kappa2: float  # e_1^T ξ_v[N] + v_o
    alpha: float
    beta: float
    margin: float  # ε_c

    def as_arrays(self) -> dict[str, float]:
        return {"gamma_left": self.gamma_left, "gamma_right": self.gamma_right,
                "alpha": self.alpha, "beta": self.beta, "margin": self.margin}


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
            warn_unconverged([res], "solve_many")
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
