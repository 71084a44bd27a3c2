"""The results of rallies (§V-C): :class:`CollisionRecord` and :class:`RallyResult`, and
:class:`JugglingResult` (several balls, docs/juggling.md)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .._tables import (
    rally_frame,
    rally_html,
    summary_html,
)
from ..config import RallyConfig
from .attention import AttentionResult, BatchResult

__all__ = ["CollisionRecord", "RallyResult", "JugglingResult", "TABLE_II_COLLISIONS",
           "RECORD_FIELDS", "HIT_FIELDS", "PLAN_FIELDS", "NOT_MADE"]


# ---------------------------------------------------------------- rallies


@dataclass(frozen=True)
class CollisionRecord:
    """One flight and its collision."""

    index: int
    side: str
    attention: np.ndarray  # q_p[2..N]
    velocity_attention: float  # q_v[N]
    estimated_next_attention: float  # q_hat of eq. (20)
    attention_cost: float  # q_p^T q_p
    control_cost: float  # r u^T u
    error: float  # E at the collision (m)
    paddle_movement: float  # Δx_p (m)
    ball_position: float  # vertical ball position at the collision (m)
    ball_velocity_in: float  # vertical velocity before the hit (m/step)
    ball_velocity_out: float  # vertical velocity after the hit (m/step)
    paddle_velocity: float  # x_v[N] of the receiving paddle (m/step)
    status: str
    iterations: int
    solution: AttentionResult = field(repr=False, compare=False)
    #: coupled actuators (docs/coupling.md): the idle paddle's control cost ``r_L u_L^T u_L``
    #: and how far the plan moved it at the collision (its ``x_pL[N]`` minus where it would
    #: coast, m); 0 for the paper's independent paddles
    idle_control_cost: float = 0.0
    idle_displacement: float = 0.0

    @classmethod
    def _lazy(cls, batch: BatchResult, row: int,
              values: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> CollisionRecord:
        """A record whose ``solution`` is built from ``batch.result(row)`` on first access
        (the lockstep simulator makes tens of thousands of records; most are never opened).
        ``values``: the data fields as a mapping or ``(name, value)`` pairs."""
        rec = object.__new__(cls)
        d = rec.__dict__  # frozen dataclass: fill the instance dict directly
        d.update(values)
        d["_source"] = (batch, row)
        return rec

    if not TYPE_CHECKING:  # a type checker sees the field ``solution``, not any attribute

        def __getattr__(self, name: str) -> AttentionResult:
            # only reached when normal lookup fails: ``solution`` of a record made by ``_lazy``
            source = self.__dict__.get("_source") if name == "solution" else None
            if source is None:
                raise AttributeError(f"{type(self).__name__!r} object has no attribute "
                                     f"{name!r}")
            sol = source[0].result(source[1])
            object.__setattr__(self, "solution", sol)
            object.__setattr__(self, "_source", None)
            return sol

    def __repr__(self) -> str:
        return (f"CollisionRecord(index={self.index}, side={self.side!r}, "
                f"status={self.status!r}, attention_cost={self.attention_cost:.6g}, "
                f"error={self.error:.4g}, paddle_movement={self.paddle_movement:.4g})")

    def _repr_html_(self) -> str:
        """Compact HTML for Jupyter: the collision's values (the attention by step is in
        ``attention``, the solve in ``solution``)."""
        return summary_html("CollisionRecord", [
            ("index", self.index), ("side", self.side),
            ("attention cost q_p^T q_p", self.attention_cost),
            ("q_v[N]", self.velocity_attention),
            ("q_hat (eq. 20)", self.estimated_next_attention),
            ("control cost r u^T u", self.control_cost), ("error E (m)", self.error),
            ("paddle movement \u0394x_p (m)", self.paddle_movement),
            ("ball position (m)", self.ball_position),
            ("ball velocity in / out (m/step)",
             f"{self.ball_velocity_in:.6g} / {self.ball_velocity_out:.6g}"),
            ("iterations", self.iterations)],
            title=f"collision {self.index} ({self.side})", status=self.status)

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index, "side": self.side,
            "attention_cost": self.attention_cost,
            "velocity_attention": self.velocity_attention,
            "estimated_next_attention": self.estimated_next_attention,
            "control_cost": self.control_cost, "error": self.error,
            "paddle_movement": self.paddle_movement,
            "ball": {"position": self.ball_position, "velocity": self.ball_velocity_out,
                     "incoming_velocity": self.ball_velocity_in},
            "paddle_velocity": self.paddle_velocity,
            "attention": [float(v) for v in self.attention],
            "status": self.status, "iterations": self.iterations,
            "idle": {"control_cost": self.idle_control_cost,
                     "displacement": self.idle_displacement},
        }


#: Table II of the paper sums the attention and control costs over the first 12 collisions
TABLE_II_COLLISIONS = 12

#: the data fields of a record, in the order the rally simulator fills them
RECORD_FIELDS = ("index", "side", "attention", "velocity_attention", "estimated_next_attention",
           "attention_cost", "control_cost", "error", "paddle_movement", "ball_position",
           "ball_velocity_in", "ball_velocity_out", "paddle_velocity", "status", "iterations",
           "idle_control_cost", "idle_displacement")


@dataclass(frozen=True)
class RallyResult:
    """A simulated rally: one :class:`CollisionRecord` per attempted collision.

    ``trajectory`` holds the per-step states for animation: arrays ``t`` (global step),
    ``left`` and ``right`` (paddle positions, m), ``ball_y`` (m), ``ball_x`` (horizontal
    position as a fraction of the court, 0 = left paddle, 1 = right paddle),
    ``attention`` (the receiving paddle's ``q_p[t]`` at each step, 0 for ``t = 1``), and
    ``left_input``, ``right_input`` (each paddle's own input ``u[t]`` of the plan, 0 at
    ``t = N``; the idle paddle's is 0 unless it is an active coupled paddle,
    docs/coupling.md).
    """

    config: RallyConfig
    ended: str  # "completed" | "miss" | "infeasible" | "out_of_workspace"
    message: str
    collisions: tuple[CollisionRecord, ...]
    trajectory: dict[str, np.ndarray] = field(repr=False, compare=False)

    @property
    def survived(self) -> int:
        """Number of successful collisions."""
        return sum(1 for c in self.collisions if c.status in ("optimal", "not_converged"))

    def totals(self, first: int | None = None) -> dict[str, float]:
        """Sum of attention and control cost over the first ``first`` collisions (Table II)."""
        if first is not None and (isinstance(first, bool) or not isinstance(first, int)
                                  or first < 0):
            raise ValueError(f"RallyResult.totals: first must be None or an integer >= 0, "
                             f"got {first!r}")
        cs = self.collisions if first is None else self.collisions[:first]
        return {"attention": float(sum(c.attention_cost for c in cs)),
                "control": float(sum(c.control_cost for c in cs))}

    def series(self, name: str) -> np.ndarray:
        """A per-collision quantity as an array, e.g. ``series("attention_cost")``."""
        return np.array([getattr(c, name) for c in self.collisions], dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """The rally as JSON-ready data: ``scenario``, ``ended``, ``message``, ``survived``
        (successful collisions), ``totals`` (the attention and control cost summed over all
        attempted collisions, ``all``, and over the first 12, ``first_12``, as Table II
        sums them; each with the number of collisions it sums) and ``collisions``."""
        sums = {}
        for key, first in (("all", None), (f"first_{TABLE_II_COLLISIONS}",
                                           TABLE_II_COLLISIONS)):
            n = len(self.collisions) if first is None else min(first, len(self.collisions))
            sums[key] = {"collisions": n, **self.totals(first)}
        return {"scenario": self.config.name, "ended": self.ended, "message": self.message,
                "survived": self.survived, "totals": sums,
                "collisions": [c.to_dict() for c in self.collisions]}

    def to_frame(self) -> Any:  # a pandas.DataFrame (pandas is optional: no annotation)
        """One row per attempted collision as a :class:`pandas.DataFrame` (needs pandas,
        the ``tables`` extra).

        Columns (units in :data:`bimanual._tables.RALLY_COLUMNS`): ``scenario``, the
        :class:`CollisionRecord` fields ``index`` … ``iterations`` and ``q_p_2`` …
        ``q_p_N`` (the attention per step). ``df.attrs`` holds ``ended`` and ``message``.
        """
        return rally_frame(self)

    def _repr_html_(self) -> str:
        """Compact HTML for Jupyter: the outcome, totals and the collisions (head and tail)."""
        return rally_html(self)

    def __repr__(self) -> str:  # a few lines: the records and the trajectory are long
        tot = self.totals()
        return (f"RallyResult({self.config.name!r}, ended={self.ended!r}, "
                f"collisions={len(self.collisions)}, survived={self.survived}, "
                f"attention={tot['attention']:.6g}, control={tot['control']:.6g})")


# ---------------------------------------------------------------- juggling (docs/juggling.md)


#: the statuses of a record whose hit was not made: a miss, and the collision an
#: ``out_of_workspace`` or ``infeasible`` ending records with its plan's values
NOT_MADE = ("miss", "out_of_workspace", "infeasible")
#: the fields of a hit record (:attr:`JugglingResult.collisions`)
HIT_FIELDS = ("index", "ball", "side", "step", "attention", "velocity_attention",
              "estimated_next_attention", "attention_cost", "control_cost", "error",
              "paddle_movement",
              "ball_position", "ball_velocity_in", "ball_velocity_out", "paddle_velocity",
              "status", "plans")
#: the fields of a plan record (:attr:`JugglingResult.plans`), one per ball in the plan
PLAN_FIELDS = ("step", "side", "ball", "rank", "hit_step", "attention", "attention_cost",
               "velocity_attention", "objective", "status", "balls", "paddle_velocity",
               "paddle_position", "ball_start", "ball_velocity", "opposing_position")


@dataclass(frozen=True)
class JugglingResult:
    """A simulated juggling rally.

    Attributes
    ----------
    config : bimanual.rally.juggling.JugglingConfig
    ended : str
        ``completed``, ``miss``, ``infeasible`` or ``out_of_workspace``.
    message : str
    collisions : tuple of dict
        One record per hit (fields :data:`HIT_FIELDS`), in the order of the hits.
    plans : tuple of dict
        One record per ball of every plan (fields :data:`PLAN_FIELDS`).
    trajectory : dict of ndarray
        Per step ``t``, ``left``, ``right`` (paddle positions, m), ``ball_y`` and ``ball_x``
        ``(K, T)`` (NaN before a ball's launch; ``ball_x`` the fraction of the court from the
        left), ``attention`` ``(2, K, T)`` (each paddle's ``q_j`` at each step), ``velocity``
        ``(2, T)`` (m/step) and ``control`` ``(2, T)`` (the input executed at each step).
    """

    config: Any  # a JugglingConfig (bimanual.rally.juggling)
    ended: str
    message: str
    collisions: tuple
    plans: tuple
    trajectory: dict = field(repr=False)

    @property
    def survived(self) -> int:
        """Hits made (the records of a miss and of an ending ``out_of_workspace`` or
        ``infeasible`` collision are not)."""
        return sum(1 for r in self.collisions if r["status"] not in NOT_MADE)

    def totals(self) -> dict[str, float]:
        """Attention (``Σ q^2`` paid) and control (``r Σ u^2``) over the rally."""
        return {"attention": float(sum(r["attention_cost"] for r in self.collisions)),
                "control": float(sum(r["control_cost"] for r in self.collisions))}

    def to_dict(self) -> dict:
        """The rally as plain data (JSON): the configuration's name, ``balls``, ``offsets``,
        ``capacity``, the outcome and the hit records (``attention`` as a list)."""
        c = self.config
        return {"scenario": c.name, "balls": c.balls, "offsets": list(c.offsets),
                "capacity": c.capacity, "ended": self.ended, "message": self.message,
                "collisions": [{k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                for k, v in r.items()} for r in self.collisions],
                "totals": self.totals()}

    def to_frame(self):
        """One row per hit as a :class:`pandas.DataFrame` with a ``ball`` column (needs
        pandas): the :data:`HIT_FIELDS` but ``attention``, then ``q_2`` … ``q_N``."""
        import pandas as pd

        n = self.config.rally.horizon
        rows = []
        for r in self.collisions:
            row = {k: v for k, v in r.items() if k != "attention"}
            row.update({f"q_{t}": float(r["attention"][t - 2]) for t in range(2, n + 1)})
            rows.append(row)
        df = pd.DataFrame(rows, columns=[f for f in HIT_FIELDS if f != "attention"]
                          + [f"q_{t}" for t in range(2, n + 1)])
        df.insert(0, "scenario", self.config.name)
        df.attrs.update(ended=self.ended, message=self.message)
        return df

    def plan_frame(self):
        """One row per ball of every plan as a :class:`pandas.DataFrame` (needs pandas)."""
        import pandas as pd

        rows = [{k: v for k, v in r.items() if k != "attention"} for r in self.plans]
        return pd.DataFrame(rows, columns=[f for f in PLAN_FIELDS if f != "attention"])
