r"""Configuration (paper §II–V): the frozen records every layer takes, validated once.

* :class:`TrackingTask` — one paddle, one flight: the data of eq. (10).
* :class:`Coordination` — what the receiving paddle knows about the opposing one, for the
  coordination terms of eqs. (17)–(23); :class:`CoordinationTerms` holds those terms.
* :class:`TaskArrays`, :class:`CoordinationArrays` — many tasks as columns (the batch form).
* :class:`SolverOptions` — options of the attention method.
* :class:`PaddleConfig`, :class:`RallyConfig` — a rally scenario (§V-C).

Each record has one schema (:mod:`bimanual._schema`: :data:`TASK`, :data:`COORDINATION`,
:data:`SOLVER_OPTIONS`, :data:`PADDLE`, :data:`RALLY`), a table of its fields with their
names as the user writes them, types, bounds, units and docs. The dataclasses check their
fields against it once, in ``__post_init__``; the column records, the task files
(:mod:`bimanual.io.taskio`) and the scenario files (:mod:`bimanual.rally.scenarios`) derive
their checks from the same table. Build variants with :func:`dataclasses.replace` (which
validates the new record once).

Roles: the *receiving* paddle (``R`` in the paper) plans for the ball flying towards it; the
*opposing* paddle (``L``) receives the next flight. Either physical side can play either role.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from operator import attrgetter
from typing import Any, TypeVar

import numpy as np

from ._codes import (
    COUPLING_COLUMNS,
    DAMPING_LIMIT,
    ESTIMATE_CODES,
    IDLE_CODES,
    MARGIN_MIN,
    MAX_COLLISIONS,
    MAX_HORIZON,
    OPPOSING_COLUMNS,
    PENALTY_RANGE,
    RICCATI_THRESHOLD,
    STATE_LIMIT,
    TASK_COLUMNS,
)
from ._errors import DimensionError, TaskError
from ._schema import REQUIRED, Schema, Spec

__all__ = [
    "task_columns", "opposing_columns", "coupling_columns", "layout_columns", "check_coupled",
    "COUPLED_ESTIMATES",
    "TrackingTask", "Coordination", "Coupling", "COUPLING", "IDLE_MODES", "CoordinationTerms", "TaskArrays", "CoordinationArrays",
    "SolverOptions", "PaddleConfig", "RallyConfig", "TASK", "COORDINATION", "SOLVER_OPTIONS",
    "PADDLE", "RALLY", "MAX_HORIZON", "HORIZON_RULE", "check_horizon", "horizons_ok",
    "SIDES", "ESTIMATES", "IDLE_PADDLES", "BACKENDS",
]

#: the paddles' sides (``ball.toward``)
SIDES = ("left", "right")
#: the readings of ``\hat q_{pL}`` in eq. (24) (``reading.estimate``, reading note 3)
ESTIMATES = ("clamped", "constrained", "signed", "exact")
#: what the paddle without the ball does (``reading.idle_paddle``, reading note 6)
IDLE_PADDLES = ("coast", "hold")
#: what the idle paddle does under coupled actuators (``coupling.idle``, docs/coupling.md)
IDLE_MODES = ("passive", "active")
#: how the one source of the method runs (:mod:`bimanual.attention.solver`)
BACKENDS = ("auto", "compiled", "python")

# ---------------------------------------------------------------- the schemas

_STATE = (-STATE_LIMIT, STATE_LIMIT)
_REQ = REQUIRED
_C = TypeVar("_C")


def _horizon(default: int, file_default: Any = _REQ) -> Spec:
    return Spec("horizon", "horizon", int, "steps per flight N, the collision at t = N",
                "steps", lo=2, hi=MAX_HORIZON, default=default, file_default=file_default)


def _damping(attr: str, key: str, who: str, default: Any = _REQ,
             file_default: Any = _REQ) -> Spec:
    return Spec(attr, key, float, f"damping δ of {who}", "1/step", lo=0.0,
                limit=(None, DAMPING_LIMIT), default=default, file_default=file_default)


def _penalty(attr: str, key: str, who: str, default: Any = _REQ,
             file_default: Any = _REQ) -> Spec:
    return Spec(attr, key, float, f"control penalty r of {who}", "", lo=0.0, lo_open=True,
                limit=PENALTY_RANGE, default=default, file_default=file_default)


def _margin(attr: str, key: str, doc: str, default: Any = _REQ,
            file_default: Any = _REQ) -> Spec:
    return Spec(attr, key, float, doc, "m", lo=0.0, lo_open=True, limit=(MARGIN_MIN, None),
                default=default, file_default=file_default)


def _state(attr: str, key: str, doc: str, unit: str, default: Any = _REQ,
           file_default: Any = _REQ) -> Spec:
    return Spec(attr, key, float, doc, unit, limit=_STATE, default=default,
                file_default=file_default)


def _choice(attr: str, key: str, doc: str, choices: tuple[str, ...], default: str,
            qualified: bool = True) -> Spec:
    return Spec(attr, key, str, doc, choices=choices, default=default, qualified=qualified)


_DIMS = Spec("attention_dims", "attention_dims", int,
             "free entries at the end of q_p (null: all N-1; reading note 7)", "", lo=1,
             optional=True, hi_of="horizon", default=None)
_BOUND = Spec("max_attention", "max_attention", float,
              "bound on every entry of q (null: none; reading note 11)", "", lo=0.0,
              lo_open=True, optional=True, default=None)

#: the fields of :class:`TrackingTask` (the task file's keys, ``docs/batch-io.md``)
TASK = Schema("TrackingTask", (
    _horizon(10),
    _damping("damping", "damping", "the paddle", 1.0),
    _penalty("control_penalty", "control_penalty", "the paddle", 1.0),
    _margin("margin", "margin", "ε: the allowed |E| at the collision", 0.03),
    _state("paddle_position", "paddle.position", "paddle position x_p[1]", "m", 0.0),
    _state("paddle_velocity", "paddle.velocity", "paddle velocity x_v[1]", "m/step", 0.0),
    _state("ball_position", "ball.position", "vertical ball position at t = 1", "m", 0.0),
    _state("ball_velocity", "ball.velocity", "vertical ball velocity", "m/step", 0.05),
    _DIMS,
    _BOUND,
))

#: the fields of :class:`Coordination` (the opposing paddle ``L``)
COORDINATION = Schema("Coordination", (
    _damping("damping", "coordination.damping", "the opposing paddle"),
    _penalty("control_penalty", "coordination.control_penalty", "the opposing paddle"),
    _state("position", "coordination.position",
           "x_pL[N]: the opposing paddle's position at the collision", "m"),
    _margin("margin", "coordination.margin",
            "ε_c of the estimate (20): larger means weaker coordination", 0.03),
    Spec("centering", "coordination.centering", float,
         "fraction c of x_pL[N] aimed at in v_d (eq. 18, reading note 4)", "", lo=0.0,
         hi=1.0, default=1.0),
    _choice("estimate", "coordination.estimate", "the reading of q_hat_pL in eq. (24)",
            ESTIMATES, "clamped", qualified=False),
))

_STRENGTH = Spec("strength", "coupling.strength", float,
                 "κ: each paddle is driven by its own input plus κ times the other's (0: the "
                 "paper's independent hands, 1: they move as one, < 0: the mirror sign)", "",
                 lo=-1.0, hi=1.0, default=0.0)
_IDLE = _choice("idle", "coupling.idle", "the idle paddle under coupling: 'passive' (no "
                "input, dragged) or 'active' (holds its coasting position at t = N against "
                "the drag, at its own control penalty)", IDLE_MODES, "passive", qualified=False)

#: the fields of :class:`Coupling` (the idle paddle of a coupled plan, docs/coupling.md)
COUPLING = Schema("Coupling", (
    _STRENGTH,
    _IDLE,
    _damping("damping", "coupling.damping", "the idle paddle"),
    _penalty("control_penalty", "coupling.control_penalty", "the idle paddle"),
    _state("velocity", "coupling.velocity", "the idle paddle's velocity at t = 1", "m/step",
           0.0),
    _state("position", "coupling.position", "the idle paddle's position at t = 1", "m", 0.0),
))

#: the fields of :class:`SolverOptions`
SOLVER_OPTIONS = Schema("SolverOptions", (
    Spec("tolerance", "tolerance", float, "relative KKT residual at which Newton stops", "",
         lo=0.0, lo_open=True, hi=1.0, hi_open=True, default=1e-12, qualified=True),
    Spec("max_iterations", "max_iterations", int, "Newton iterations per start", "",
         lo=1, default=300, qualified=True),
    _choice("backend", "backend", "how the method runs", BACKENDS, "auto"),
))

#: the fields of :class:`PaddleConfig` (a scenario's ``[left]`` and ``[right]`` tables)
PADDLE = Schema("PaddleConfig", (
    _damping("damping", "damping", "the paddle", 1.0, 1.0),
    _penalty("control_penalty", "control_penalty", "the paddle", 1.0, 1.0),
    _state("position", "position", "position at t = 1 of the first flight", "m", 0.0, 0.0),
    _state("velocity", "velocity", "velocity at t = 1 of the first flight", "m/step", 0.0,
           0.0),
))


def _coordination_horizon(values: dict[str, Any], name: Callable[[str], str]) -> None:
    if values["coordination"] and values["horizon"] < 3:
        raise TaskError("horizon", "must be >= 3 with coordination (with horizon 2 no input "
                        "reaches x_p[N])", record="RallyConfig")


#: the readings of eq. (20) a coupled plan supports: those with a closed form in the joint plan
COUPLED_ESTIMATES = ("clamped", "signed")


def check_coupled(free: int, coordinated: bool, estimates: Iterable[str] = (), held: bool = False,
                  name: Callable[[str], str] = lambda attr: RALLY[attr].key) -> None:
    """What coupled actuators need (docs/coupling.md; for :class:`RallyConfig` and the batch
    path): at most :data:`RICCATI_THRESHOLD` weights (``free`` steps, and ``q_v[N]`` when
    ``coordinated``), no ``held`` paddle, readings ``estimates`` in :data:`COUPLED_ESTIMATES`.
    The :class:`TaskError` names ``name(field)`` (default: the field's scenario key)."""
    c = int(coordinated)
    if free + c > RICCATI_THRESHOLD:
        raise TaskError(name("attention_dims"), f"coupled actuators (coupling.strength != 0) "
                        f"solve the joint plan with the dense kind of data: at most "
                        f"{RICCATI_THRESHOLD} attention weights per flight ("
                        f"{RICCATI_THRESHOLD - c} free steps here), got {free} free steps (set "
                        f"attention_dims, or a horizon up to {RICCATI_THRESHOLD + 1 - c})")
    if held:
        raise TaskError(name("coupling_strength"), "must be 0 with reading.idle_paddle = "
                        "'hold' (a held paddle cannot be dragged; use coupling.idle = "
                        "'active' for a paddle that counters the drag)")
    bad = [e for e in estimates if e not in COUPLED_ESTIMATES] if coordinated else []
    if bad:
        raise TaskError(name("coupling_strength"), f"must be 0 with reading.estimate = "
                        f"'{bad[0]}' (coupled plans support 'clamped' and 'signed')")


def _coupling_rules(values: dict[str, Any], name: Callable[[str], str]) -> None:
    """:func:`check_coupled` for a rally with coupled actuators."""
    if values["coupling_strength"] != 0.0:
        dims, n = values["attention_dims"], values["horizon"]
        check_coupled(n - 1 if dims is None else dims, values["coordination"],
                      (values["estimate"],), values["idle_paddle"] == "hold", name)


# ---------------------------------------------------------------- the horizon

#: the rule of every horizon (tasks, batches, files), in the words of the error messages
HORIZON_RULE = TASK["horizon"].rule()


def horizons_ok(values: np.ndarray) -> np.ndarray:
    """Elementwise: the (integer) horizons within ``2..MAX_HORIZON``."""
    return (values >= 2) & (values <= MAX_HORIZON)


def check_horizon(n: object) -> int:
    """``n`` as an ``int`` if it obeys :data:`HORIZON_RULE`, else the :class:`TaskError`
    naming ``horizon`` (the check of :class:`TrackingTask` and :class:`TaskArrays`; the
    files apply it vectorised, :func:`horizons_ok`)."""
    return int(TASK["horizon"].check(n))


# ---------------------------------------------------------------- one task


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

    Raises
    ------
    TaskError
        Naming the field as a task file writes it, e.g. ``paddle.position: must be a
        finite number, got nan`` (the schema :data:`TASK`).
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
        TASK.check(self)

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

    @property
    def _attention_bound(self) -> float:  # max_attention in the method's columns
        return math.inf if self.max_attention is None else self.max_attention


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
        ``ε_c`` of the estimate (20); larger means weaker coordination (reading note 5,
        docs/reading-notes.md).
    centering : float
        Fraction ``c`` of ``x_pL[N]`` aimed at in ``v_d`` (eq. 18 with reading note 4,
        docs/reading-notes.md).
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
        COORDINATION.check(self)

    @property
    def estimate_code(self) -> float:
        """The code of :attr:`estimate` in the method's coordination vector."""
        return ESTIMATE_CODES[self.estimate]


@dataclass(frozen=True)
class Coupling:
    r"""Coupled actuators (docs/coupling.md): the idle paddle of a flight and how strongly the
    two inputs drag each other. The receiving paddle is driven by ``u_R + κ u_L``, the idle
    one by ``u_L + κ u_R``; the plan is the joint LQ of eq. (9) over ``(u_R, u_L)``.

    Attributes
    ----------
    strength : float
        ``κ`` in ``[-1, 1]`` (0: the paper; 1: the paddles move as one; negative: the mirror
        sign, the dragged paddle moves the other way).
    idle : {"passive", "active"}
        ``passive``: no input (``u_L = 0``), dragged by ``κ u_R``; ``active``: acts at its own
        control penalty so that its position at ``t = N`` stays where it would coast.
    damping, control_penalty : float
        ``δ_L`` (1/step) and ``r_L`` of the idle paddle.
    velocity, position : float
        The idle paddle's state at ``t = 1`` of the flight (m/step, m).
    """

    strength: float = 0.0
    idle: str = "passive"
    damping: float = 1.0
    control_penalty: float = 1.0
    velocity: float = 0.0
    position: float = 0.0

    def __post_init__(self) -> None:
        COUPLING.check(self)

    @property
    def _idle_code(self) -> float:  # idle in the method's coupling columns
        return IDLE_CODES[self.idle]


def layout_columns(layout: tuple[str, ...], rows: int, **values: Any) -> np.ndarray:
    """The method's columns (``layout``: :data:`bimanual._codes.TASK_COLUMNS`,
    ``OPPOSING_COLUMNS``, ``COUPLING_COLUMNS``) from arrays by name: ``(rows, len(layout))``,
    column ``j`` holding ``values[layout[j]]`` (``rows`` numbers, or one for every row).
    Unchecked: the values are validated records'. Records: :func:`task_columns` and its kin."""
    if values.keys() != set(layout):
        raise ValueError(f"layout_columns: the columns {sorted(values)} are not those of the "
                         f"layout {layout}")
    out = np.empty((rows, len(layout)))
    for j, name in enumerate(layout):
        out[:, j] = values[name]
    return out


def _row(layout: tuple[str, ...], **held_as: str) -> Callable[[Any], tuple[Any, ...]]:
    """A validated record's row in ``layout``, by attribute (``held_as``: renamed columns)."""
    return attrgetter(*(held_as.get(name, name) for name in layout))


_TASK_ROW = _row(TASK_COLUMNS, max_attention="_attention_bound")
_OPPOSING_ROW = _row(OPPOSING_COLUMNS, estimate="estimate_code")
_COUPLING_ROW = _row(COUPLING_COLUMNS, idle="_idle_code", paddle_velocity="velocity",
                     paddle_position="position")


def coupling_columns(*couplings: Coupling) -> np.ndarray:
    """``(b, 6)`` :data:`bimanual._codes.COUPLING_COLUMNS` of validated couplings."""
    return np.array([_COUPLING_ROW(c) for c in couplings], dtype=float)


def task_columns(*tasks: TrackingTask) -> np.ndarray:
    """``(b, 8)`` columns of :data:`bimanual._codes.TASK_COLUMNS` (the method's layout) for
    validated tasks; an unbounded task's ``max_attention`` is ``inf``."""
    return np.array([_TASK_ROW(t) for t in tasks], dtype=float)


def opposing_columns(*coordinations: Coordination) -> np.ndarray:
    """``(b, 6)`` :data:`bimanual._codes.OPPOSING_COLUMNS` of validated coordinations."""
    return np.array([_OPPOSING_ROW(c) for c in coordinations], dtype=float)


@dataclass(frozen=True)
class CoordinationTerms:
    r"""The scalars of eqs. (17)–(23) for one flight (data computed by
    :func:`bimanual.attention.coordination_terms`).

    ``z_pL(μ) = alpha + beta μ`` is the opposing paddle's predicted miss distance (m) after a
    hit with velocity ``μ v_d + (1-μ) v_o`` (reading note 4, docs/reading-notes.md); with
    ``c = 1`` it equals ``(1-μ)(κ_1 + N κ_2)`` of eq. (20).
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


# ---------------------------------------------------------------- many tasks as columns


def _column(name: str, value: object, size: int | None) -> np.ndarray:
    raw = np.asarray(value)
    if raw.dtype.kind not in "iuf":  # as TrackingTask: no strings, booleans or complex numbers
        raise TaskError(name, f"must be an array of real numbers, got dtype {raw.dtype}")
    try:
        a = np.array(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TaskError(name, f"must be an array of numbers, got {type(value).__name__}") from exc
    if a.ndim == 0 and size is not None:
        a = np.full(size, float(a))
    if a.ndim != 1:
        raise DimensionError(f"{name} must be a 1-d array, got shape {a.shape}")
    if size is not None and a.shape[0] != size:
        raise DimensionError(f"{name} must have shape ({size},), got {a.shape}")
    a.setflags(write=False)
    return a


def _size(obj: object, names: tuple[str, ...]) -> int:
    for n in names:
        v = np.asarray(getattr(obj, n))
        if v.ndim == 1:
            return int(v.shape[0])
    return 1


def _frozen_columns(cls: type[_C], scalars: dict[str, Any], columns: dict[str, np.ndarray]
                   ) -> _C:
    if set(columns) != set(cls._ARRAYS):  # type: ignore[attr-defined]
        raise TypeError(f"{cls.__name__}: give the columns {', '.join(cls._ARRAYS)}")  # type: ignore[attr-defined]
    obj: _C = object.__new__(cls)
    for a in columns.values():
        a.setflags(write=False)
    obj.__dict__.update(scalars, **columns)
    return obj


@dataclass(frozen=True)
class TaskArrays:
    r"""``b`` tracking tasks (eq. 10) as arrays; the batch form of :class:`TrackingTask`.

    Attributes
    ----------
    horizon : int
        ``2 <= N <= MAX_HORIZON``, shared by every task.
    damping, control_penalty, margin : (b,) ndarray
        ``δ >= 0`` (1/step), ``r > 0``, ``ε > 0`` (m).
    paddle_position, paddle_velocity : (b,) ndarray
        Paddle state ``x[1]`` (m, m/step).
    ball_position, ball_velocity : (b,) ndarray
        Ball's vertical position at ``t = 1`` (m) and vertical velocity (m/step).
    attention_dims : int or None
        Shared truncation: ``None`` = all of ``q_p[2..N]`` free, ``k`` = the last ``k``.
    max_attention : (b,) ndarray
        Bound on every entry of ``q`` (``inf`` = none, reading note 11, docs/reading-notes.md).

    Scalars are broadcast to the batch size; every array is read-only. The columns obey the
    rules of :data:`TASK`, checked vectorised.

    Raises
    ------
    TaskError
        Naming the field and the first bad index, e.g. ``damping[3]: must be >= 0``.
    DimensionError
        When the arrays are not 1-d of one common length.
    """

    horizon: int
    damping: np.ndarray
    control_penalty: np.ndarray
    margin: np.ndarray
    paddle_position: np.ndarray
    paddle_velocity: np.ndarray
    ball_position: np.ndarray
    ball_velocity: np.ndarray
    attention_dims: int | None = None
    max_attention: np.ndarray | float = math.inf

    _ARRAYS = ("damping", "control_penalty", "margin", "paddle_position", "paddle_velocity",
               "ball_position", "ball_velocity", "max_attention")

    def __post_init__(self) -> None:
        n = check_horizon(self.horizon)
        object.__setattr__(self, "horizon", n)
        k = TASK["attention_dims"].check(self.attention_dims, hi=n - 1)
        object.__setattr__(self, "attention_dims", None if k is None else int(k))
        size = _size(self, self._ARRAYS)
        for name in self._ARRAYS:
            a = _column(name, getattr(self, name), size)
            object.__setattr__(self, name, a)
            TASK[name].check_column(a)

    @classmethod
    def _checked_already(cls, horizon: int, attention_dims: int | None,
                         **columns: np.ndarray) -> TaskArrays:
        """Columns that obey :data:`TASK` by construction (float64, 1-d, one length), taken
        without checking them again: the rally simulator's come from validated
        :class:`RallyConfig` records and its own states (validated once, not per
        collision)."""
        return _frozen_columns(cls, {"horizon": horizon, "attention_dims": attention_dims},
                               columns)

    def __len__(self) -> int:
        return int(self.damping.shape[0])

    @property
    def free_dims(self) -> int:
        """Number of free entries at the end of ``q_p``."""
        return self.horizon - 1 if self.attention_dims is None else self.attention_dims

    @property
    def ball_at_collision(self) -> np.ndarray:
        """``y_1 + (N-1) v_y`` (m), shape ``(b,)``."""
        at: np.ndarray = self.ball_position + (self.horizon - 1) * self.ball_velocity
        return at

    def ball_trajectory(self) -> np.ndarray:
        """Vertical ball positions at ``t = 1..N`` (m), shape ``(b, N)``."""
        y: np.ndarray = (self.ball_position[:, None]
                         + np.arange(self.horizon) * self.ball_velocity[:, None])
        return y

    @classmethod
    def from_tasks(cls, tasks: Iterable[TrackingTask]) -> TaskArrays:
        """Stack :class:`TrackingTask` objects that share ``horizon`` and ``free_dims``
        (``attention_dims`` becomes the shared free count)."""
        tasks = list(tasks)
        if not tasks:
            raise ValueError("from_tasks needs at least one task")
        n, k = tasks[0].horizon, tasks[0].free_dims
        if any(t.horizon != n or t.free_dims != k for t in tasks):
            raise ValueError("from_tasks: every task must share horizon and free_dims")
        cols = np.array([(t.damping, t.control_penalty, t.margin, t.paddle_position,
                          t.paddle_velocity, t.ball_position, t.ball_velocity,
                          math.inf if t.max_attention is None else t.max_attention)
                         for t in tasks], dtype=float).T
        dims = None if k == n - 1 else int(k)
        if all(type(t) is TrackingTask for t in tasks):  # each checked when it was built
            return cls._checked_already(int(n), dims, **{  # cols: in the order of _ARRAYS
                name: np.ascontiguousarray(c) for name, c in zip(cls._ARRAYS, cols,
                                                                  strict=True)})
        delta, r, eps, xp, xv, yb, vb, bound = cols
        return cls(n, delta, r, eps, xp, xv, yb, vb, attention_dims=dims, max_attention=bound)


@dataclass(frozen=True)
class CoordinationArrays:
    r"""The opposing paddle of each task (§IV-B); the batch form of :class:`Coordination`.

    Attributes
    ----------
    damping, control_penalty : (b,) ndarray
        ``δ_L >= 0`` and ``r_L > 0``.
    position : (b,) ndarray
        ``x_pL[N]`` (m).
    margin : (b,) ndarray
        ``ε_c > 0`` of eq. (20).
    centering : (b,) ndarray
        Fraction ``c`` of eq. (18), in ``[0, 1]``.
    estimate : (b,) ndarray or str
        The reading of ``\hat q_{pL}`` in eq. (24) (reading note 3): a name of
        :data:`~bimanual._codes.ESTIMATE_CODES` (``"clamped"``, ``"signed"``,
        ``"constrained"``, ``"exact"``) for every task, or their codes per task.
    """

    damping: np.ndarray
    control_penalty: np.ndarray
    position: np.ndarray
    margin: np.ndarray | float = 0.03
    centering: np.ndarray | float = 1.0
    estimate: np.ndarray | float | str = ESTIMATE_CODES["clamped"]

    _ARRAYS = ("damping", "control_penalty", "position", "margin", "centering", "estimate")

    def __post_init__(self) -> None:
        if isinstance(self.estimate, str):
            COORDINATION["estimate"].check(self.estimate, "estimate")
            object.__setattr__(self, "estimate", ESTIMATE_CODES[self.estimate])
        size = _size(self, self._ARRAYS)
        for name in self._ARRAYS:
            a = _column(name, getattr(self, name), size)
            object.__setattr__(self, name, a)
            if name != "estimate":
                COORDINATION[name].check_column(a)
        bad = ~np.isin(self.estimate, list(ESTIMATE_CODES.values()))
        if bad.any():
            i = int(np.argmax(bad))
            raise TaskError(f"estimate[{i}]", "must be a code of ESTIMATE_CODES "
                            f"({sorted(ESTIMATE_CODES.values())}), got "
                            f"{np.asarray(self.estimate)[i]!r}")

    @classmethod
    def _checked_already(cls, **columns: np.ndarray) -> CoordinationArrays:
        """Columns that obey :data:`COORDINATION` by construction (estimate codes), taken
        without checking them again (see :meth:`TaskArrays._checked_already`)."""
        return _frozen_columns(cls, {}, columns)

    def __len__(self) -> int:
        return int(self.damping.shape[0])

    @classmethod
    def from_coordinations(cls, coordinations: Iterable[Coordination]) -> CoordinationArrays:
        """Stack :class:`Coordination` objects."""
        coordinations = list(coordinations)
        cols = np.array([(c.damping, c.control_penalty, c.position, c.margin, c.centering,
                          c.estimate_code) for c in coordinations], dtype=float).reshape(-1, 6).T
        if all(type(c) is Coordination for c in coordinations):  # each checked already
            return cls._checked_already(**{name: np.ascontiguousarray(col) for name, col
                                           in zip(cls._ARRAYS, cols, strict=True)})
        return cls(*cols)


# ---------------------------------------------------------------- the solver


@dataclass(frozen=True)
class SolverOptions:
    """Options of the attention method (:mod:`bimanual.attention.method`).

    Attributes
    ----------
    tolerance : float
        Newton stops from a start when the relative KKT residual is at most this (or the
        Newton decrement is below the rounding of the objective). A point is reported
        ``optimal`` when its residual is at most 1e-6 and ``|E|`` is within the margin to
        :func:`bimanual._codes.margin_tolerance` (``1e-9 ε`` plus the rounding of ``E``).
    max_iterations : int
        Newton iterations per start.
    backend : {"auto", "compiled", "python"}
        How the one source of :mod:`bimanual.attention.method` runs: ``"compiled"`` (numba),
        ``"python"`` (the same source as plain Python, slow but needs no compilation), or
        ``"auto"``: Python for a process's first small task and for small work while
        nothing is compiled, else compiled (the rule: :mod:`bimanual.attention.solver`).
    """

    tolerance: float = 1e-12
    max_iterations: int = 300
    backend: str = "auto"

    def __post_init__(self) -> None:
        SOLVER_OPTIONS.check(self)


# ---------------------------------------------------------------- rallies


@dataclass(frozen=True)
class PaddleConfig:
    """One paddle: damping ``δ`` (1/step), control penalty ``r`` and initial state at ``t = 1``
    of the first flight (position m, velocity m/step).

    Checked (against :data:`PADDLE`) by the :class:`RallyConfig` that holds it, whose
    messages name the side as a scenario file does, e.g. ``left.damping: must be >= 0``.
    """

    damping: float = 1.0
    control_penalty: float = 1.0
    position: float = 0.0
    velocity: float = 0.0


#: the fields of :class:`RallyConfig`, keyed as the scenario TOML files write them
#: (``docs/scenarios.md``)
RALLY: Schema = Schema("RallyConfig", (
    Spec("name", "name", str, "the scenario's name", default="rally", file_default=_REQ,
         qualified=True),
    Spec("description", "description", str, "one line about the scenario", default="",
         qualified=True),
    Spec("collisions", "collisions", int, "collisions simulated", "", lo=1,
         limit=(None, MAX_COLLISIONS), default=40, qualified=True),
    _horizon(10, 10),
    _margin("margin", "margin", "ε: the allowed |E| at the collision", 0.03, 0.03),
    replace(_DIMS, default=4, file_default=None),
    _BOUND,
    Spec("coordination", "coordination.enabled", bool, "plan with eq. (24) (else eq. 10)",
         default=True, qualified=True),
    _margin("coordination_margin", "coordination.margin",
            "ε_c of the estimate (20): larger means weaker coordination", 0.03, 0.03),
    COORDINATION["centering"],
    Spec("left", "left", PADDLE, "the left paddle", default=PaddleConfig(),
         record_type=PaddleConfig),
    Spec("right", "right", PADDLE, "the right paddle", default=PaddleConfig(),
         record_type=PaddleConfig),
    _state("ball_position", "ball.position", "vertical ball position at t = 1", "m", 0.0, 0.0),
    _state("ball_velocity", "ball.velocity", "vertical ball velocity", "m/step", 0.03, 0.03),
    _choice("toward", "ball.toward", "the paddle receiving the first flight", SIDES, "right"),
    _choice("estimate", "reading.estimate", "the reading of q_hat_pL in eq. (24) (note 3)",
            ESTIMATES, "clamped"),
    _choice("idle_paddle", "reading.idle_paddle", "what the paddle without the ball does "
            "(note 6)", IDLE_PADDLES, "coast"),
    Spec("workspace_limit", "workspace.limit", float, "the paddles' range [-L, L]", "m",
         lo=0.0, lo_open=True, optional=True, default=None, qualified=True),
    replace(_STRENGTH, attr="coupling_strength"),
    replace(_IDLE, attr="coupling_idle"),
), rules=(_coordination_horizon, _coupling_rules))


@dataclass(frozen=True)
class RallyConfig:
    """A rally scenario (§V-C). Field names follow the TOML schema (``docs/scenarios.md``,
    the schema :data:`RALLY`).

    ``coordination_margin`` is ``ε_c`` of eq. (20) (larger = weaker coordination) and
    ``centering`` the fraction ``c`` of the opposing paddle's position aimed at (eq. 18).
    ``estimate`` and ``idle_paddle`` are the readings of the ``[reading]`` table (see
    :data:`ESTIMATES`, :data:`IDLE_PADDLES`); ``workspace_limit`` (m, optional) is the
    paddles' range of motion ``[-L, L]`` of ``[workspace] limit``. ``coupling_strength``
    (``κ``) and ``coupling_idle`` are the ``[coupling]`` table (coupled actuators,
    docs/coupling.md; ``κ = 0`` is the paper).

    Raises
    ------
    TaskError
        A field named by its scenario key (``left.damping: must be >= 0, got -1``) or, for
        the fields of the library, by the record (``RallyConfig.collisions must be an integer
        >= 1, got 0``).
    TypeError
        ``left`` or ``right`` is not a :class:`PaddleConfig`.
    """

    name: str = "rally"
    collisions: int = 40
    horizon: int = 10
    margin: float = 0.03
    attention_dims: int | None = 4
    max_attention: float | None = None
    coordination: bool = True
    coordination_margin: float = 0.03
    centering: float = 1.0
    left: PaddleConfig = field(default_factory=PaddleConfig)
    right: PaddleConfig = field(default_factory=PaddleConfig)
    ball_position: float = 0.0
    ball_velocity: float = 0.03
    toward: str = "right"
    description: str = ""
    estimate: str = "clamped"
    idle_paddle: str = "coast"
    workspace_limit: float | None = None
    coupling_strength: float = 0.0
    coupling_idle: str = "passive"

    def __post_init__(self) -> None:
        RALLY.check(self)

    def paddle(self, side: str) -> PaddleConfig:
        return self.left if side == "left" else self.right
