r"""Tracking attention for a single collision (paper §V-A, §V-B; Figs. 4 and 5).

This module is pure computation: it defines the paper's "Easy" and "Hard" tracking tasks,
solves them with :func:`bimanual.solve_tracking` (eq. 10) and collects the quantities the
paper discusses in §V-B into a :class:`SingleCollisionReport`. Figures are drawn from its
results by :mod:`bimanual.figures.plotting`.

* :func:`easy_task`, :func:`hard_task`, :func:`load_example` — the two tasks, shipped as
  ``bimanual/examples/easy.json`` and ``hard.json`` in the ``bimanual track`` task format.
* :func:`attention_spread` — the ``σ`` of the Fig. 5 caption.
* :func:`one_dimensional_cost`, :func:`one_dimensional_closed_form` — all attention on
  ``q_p[N]`` alone (§V-B: 72361 vs 39748 in the paper).
* :func:`truncation_gap` — the ``k``-dimensional truncation against the full horizon
  (reading note 7 (docs/reading-notes.md); the paper uses ``k = 4``).
* :func:`solver_path` — the method's Newton iterates in the plane ``(q_p[N-1], q_p[N])``
  (Fig. 4).
* :func:`single_collision_report` — everything above for Easy and Hard.

The Easy and Hard tasks
-----------------------
The paper does not state its initial conditions or the damping (reading note 10,
docs/reading-notes.md), so the two tasks are chosen here. Both use ``N = 10``, ``ε = 0.03`` m, ``r = 1`` and the *same*
paddle (damping ``δ = 3`` per step, at rest at height 0 m at ``t = 1``); the ball starts
0.2 m above the paddle in both. Only the ball's vertical velocity differs:

========  ==============================  ============================================
task      ball at ``t = 1``               reading of §V-B
========  ==============================  ============================================
Easy      0.2 m, ``-0.05`` m/step         the ball travels *towards* the paddle, passes
                                          its height at ``t = 5`` and arrives 0.25 m
                                          below it at ``t = N``
Hard      0.2 m, ``+0.15`` m/step         the ball flies *away* from the paddle and
                                          arrives 1.55 m above it: hard to reach
========  ==============================  ============================================

Why these. In the Easy task the ball's early positions lie on the wrong side of where it
will be hit, so tracking them early is useless (it would pull the paddle the wrong way):
the optimum puts all attention on ``q_p[N-1]`` and ``q_p[N]`` and exactly zero before, the
paper's "drops to a steady near-zero value after only two time steps before the collision",
and fixing ``q_p[2..N-2] = 0`` does not change the solution (Fig. 5 caption). In the Hard
task every early ball position points the way the paddle has to go, so a long window of
attention pays off and the attention extends further back (larger ``σ``). With ``δ = 3`` the
1-D/multi-dimensional cost ratio of the Hard task is about 1.78, close to the paper's
72361/39748 = 1.82; the absolute costs (about 68 and 1876) differ from the paper's 192 and
39748, which cannot be matched without its initial conditions. Scans over the ball's state
showed the two regimes are set by the *direction* of the ball relative to the paddle, not by
its speed: a ball moving towards the paddle at 0.15 m/step is still an Easy task.

The JSON format is strict (unknown keys are refused), so this docstring, not the files,
carries the documentation.
"""

from __future__ import annotations

import dataclasses
import json
import math
from importlib import resources

import numpy as np

from ..attention.path import solver_path
from ..attention.problems import TrackingTask, solve_tracking
from ..model.dynamics import PaddleModel
from ..results import SingleCollisionReport, SolverPath, TaskSummary

__all__ = [
    "EXAMPLES",
    "load_example",
    "easy_task",
    "hard_task",
    "attention_spread",
    "last_steps_fraction",
    "one_dimensional_cost",
    "one_dimensional_closed_form",
    "truncation_gap",
    "SolverPath",
    "solver_path",
    "TaskSummary",
    "SingleCollisionReport",
    "summarize_task",
    "single_collision_report",
]

EXAMPLES = ("easy", "hard")
"""Names of the shipped single-collision example tasks (``bimanual/examples/<name>.json``)."""


# ---------------------------------------------------------------- the tasks


def _task_from_mapping(data: dict) -> TrackingTask:
    """Build a :class:`TrackingTask` from a task-file object (keys of ``bimanual track``)."""
    return TrackingTask(
        horizon=data["horizon"],
        damping=data["damping"],
        control_penalty=data["control_penalty"],
        margin=data["margin"],
        paddle_position=data["paddle"]["position"],
        paddle_velocity=data["paddle"]["velocity"],
        ball_position=data["ball"]["position"],
        ball_velocity=data["ball"]["velocity"],
        attention_dims=data.get("attention_dims"),
        max_attention=data.get("max_attention"),
    )


def load_example(name: str) -> TrackingTask:
    """Load a shipped example task, ``"easy"`` or ``"hard"``.

    Raises
    ------
    ValueError
        If ``name`` is not one of :data:`EXAMPLES`.
    """
    if name not in EXAMPLES:
        raise ValueError(f"name must be one of {EXAMPLES}, got {name!r}")
    text = resources.files("bimanual").joinpath("examples", f"{name}.json").read_text("utf-8")
    return _task_from_mapping(json.loads(text))


def easy_task() -> TrackingTask:
    """The Easy task of §V-B: the ball travels towards the paddle (module docstring)."""
    return load_example("easy")


def hard_task() -> TrackingTask:
    """The Hard task of §V-B: the ball flies away from the paddle (module docstring)."""
    return load_example("hard")


# ---------------------------------------------------------------- measures


def attention_spread(q: np.ndarray) -> float:
    r"""Standard deviation over time of the attention distribution (``σ`` of Fig. 5).

    The caption's "standard deviation σ across time" is read as the spread of the time
    step when the attention ``q_p[t]``, ``t = 2..N``, is used as a (normalised) weight:

    .. math:: w_t = \frac{q_p[t]}{\sum_s q_p[s]},\qquad \bar t = \sum_t w_t\, t,\qquad
              σ = \Bigl(\sum_t w_t (t - \bar t)^2\Bigr)^{1/2}.

    Parameters
    ----------
    q : (N-1,) array_like
        ``q_p[2..N]``, nonnegative.

    Returns
    -------
    float
        ``σ`` in time steps; 0 when all attention is zero or sits on one step.

    Raises
    ------
    ValueError
        If ``q`` is not one-dimensional or has a negative entry.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 1:
        raise ValueError(f"q must be one-dimensional, got shape {q.shape}")
    if np.any(q < 0):
        raise ValueError("q must be nonnegative")
    total = q.sum()
    if total <= 0:
        return 0.0
    t = np.arange(2, q.size + 2)  # paper steps t = 2..N
    w = q / total
    mean = float(w @ t)
    return float(math.sqrt(max(float(w @ (t - mean) ** 2), 0.0)))


def last_steps_fraction(q: np.ndarray, steps: int = 2) -> float:
    """Fraction of ``sum(q_p)`` carried by the last ``steps`` entries (0 if all zero)."""
    q = np.asarray(q, dtype=float)
    total = q.sum()
    return float(q[-steps:].sum() / total) if total > 0 else 0.0


def _with_dims(task: TrackingTask, k: int | None) -> TrackingTask:
    return dataclasses.replace(task, attention_dims=k)


def one_dimensional_cost(task: TrackingTask) -> float:
    r"""``J_pA`` with attention on ``q_p[N]`` only (``attention_dims = 1``), solved by eq. (10).

    Compare :func:`one_dimensional_closed_form`, which gives the same value analytically.
    """
    return float(solve_tracking(_with_dims(task, 1)).cost)


def one_dimensional_closed_form(task: TrackingTask) -> float:
    r"""Closed form of the one-dimensional tracking problem (attention on ``q_p[N]`` only).

    With one weight ``q`` on ``x_p[N]``, eq. (11) gives ``E = r z_p[N] / (r + q\,k)``,
    ``k = b_p[N]^\top b_p[N]``, so the smallest ``q`` with ``|E| <= ε`` is

    .. math:: q = \max\Bigl(0,\; γ\bigl(|z_p[N]|/ε - 1\bigr)\Bigr),\qquad
              γ = \frac{r}{b_p[N]^\top b_p[N]},\qquad J_{pA} = q^2 ,

    the same form as eq. (20). Computed from :class:`bimanual.PaddleModel` directly, as an
    independent check of the solver.
    """
    a_bar, b_bar = PaddleModel(float(task.damping), task.horizon).lifted()
    b_pn = b_bar[-1]  # position row at t = N
    z_n = task.ball_at_collision - float(a_bar[-1] @ task.paddle_state)  # z_p[N]
    gamma = float(task.control_penalty) / float(b_pn @ b_pn)
    q = max(0.0, gamma * (abs(z_n) / float(task.margin) - 1.0))
    return q * q


def truncation_gap(task: TrackingTask, k: int = 4) -> float:
    r"""Relative cost gap of the ``k``-dimensional truncation.

    See reading note 7 (docs/reading-notes.md).

    .. math:: \frac{J_{pA}^{(k)} - J_{pA}^{(N-1)}}{J_{pA}^{(N-1)}}

    where ``J^{(k)}`` frees only ``q_p[N-k+1..N]``. It is ``>= 0`` (the truncation is a
    restriction) up to solver tolerance; 0 when both costs are 0, ``inf`` when only the full
    horizon costs nothing.
    """
    full = float(solve_tracking(_with_dims(task, None)).cost)
    trunc = float(solve_tracking(_with_dims(task, k)).cost)
    if full == 0.0:
        return 0.0 if trunc == 0.0 else math.inf
    return (trunc - full) / full


# ---------------------------------------------------------------- Fig. 4: the solver's path


# ---------------------------------------------------------------- the report


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def summarize_task(name: str, task: TrackingTask) -> TaskSummary:
    """Solve ``task`` (full horizon) and compute its :class:`TaskSummary`."""
    full = _with_dims(task, None)
    res = solve_tracking(full)
    cost = float(res.cost)
    c1 = one_dimensional_cost(full)
    return TaskSummary(
        name=name, task=full, result=res, attention=_frozen(res.attention), cost=cost,
        spread=attention_spread(res.attention),
        last_two_fraction=last_steps_fraction(res.attention, 2),
        cost_1d=c1, cost_1d_closed_form=one_dimensional_closed_form(full),
        ratio_1d=c1 / cost if cost > 0 else math.inf,
        truncation_gap_4=truncation_gap(full, 4), truncation_gap_2=truncation_gap(full, 2),
    )


def single_collision_report(easy: TrackingTask | None = None,
                            hard: TrackingTask | None = None) -> SingleCollisionReport:
    """Compute the §V-B report (defaults: :func:`easy_task` and :func:`hard_task`)."""
    return SingleCollisionReport(
        easy=summarize_task("Easy", easy if easy is not None else easy_task()),
        hard=summarize_task("Hard", hard if hard is not None else hard_task()),
    )
