"""The studies' results (§V-B and beyond the paper): :class:`SolverPath`,
:class:`TaskSummary`, :class:`SingleCollisionReport`, :class:`EstimateSamples` and
:class:`ExactComparison`; computed in :mod:`bimanual.studies`, drawn by :mod:`bimanual.figures`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._tables import short_repr, summary_html
from ..config import TrackingTask
from .attention import AttentionResult
from .status import Status

__all__ = ["SolverPath", "TaskSummary", "SingleCollisionReport", "EstimateSamples",
           "ExactComparison"]


# ---------------------------------------------------------------- studies (§V-B, beyond the paper)


class _Summarised:
    """``repr`` (a few lines, whatever the arrays) and the notebook view, both from the
    record's ``_items()`` under its class name and ``_TITLE`` (the dataclasses below take
    ``repr=False`` so that these are used)."""

    _TITLE = ""

    def _items(self) -> list[tuple[str, object]]:
        raise NotImplementedError

    def __repr__(self) -> str:
        return short_repr(type(self).__name__, None, self._items())

    def _repr_html_(self) -> str:
        return summary_html(type(self).__name__, self._items(), title=self._TITLE)


@dataclass(frozen=True, repr=False)
class SolverPath(_Summarised):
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

    _TITLE = "iterates of eq. (10) in (q_p[N-1], q_p[N])"

    def _items(self) -> list[tuple[str, object]]:
        return [("status", Status.from_code(self.status).label),
                ("iterates", len(self.iterates)), ("optimum", self.optimum),
                ("cost", self.cost)]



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


@dataclass(frozen=True, repr=False)
class EstimateSamples(_Summarised):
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

    _TITLE = "coordinated hits and the next flight's attention (eq. 20)"

    def _items(self) -> list[tuple[str, object]]:
        est = np.asarray(self.estimate, dtype=float)
        return [("samples", len(self)), ("scenarios", len(set(np.asarray(self.scenario).tolist()))),
                ("rallies", len(set(zip(np.asarray(self.scenario).tolist(),
                                        np.asarray(self.start).tolist(), strict=True)))),
                ("estimate_median", float(np.median(est)) if est.size else math.nan)]



@dataclass(frozen=True, repr=False)
class ExactComparison(_Summarised):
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

    _TITLE = "rally totals and claims under each reading of eq. (20)"

    def _items(self) -> list[tuple[str, object]]:
        return [("rows", len(self.rows)), ("estimates", ", ".join(map(str, self.claims))),
                ("random", len(self.random)), ("first", self.first),
                ("collisions", self.collisions), ("count", self.count), ("seed", self.seed)]

