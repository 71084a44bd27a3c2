"""A sweep's results table: one row per point (its swept values and its rally's outcome),
and the views of it: one row per ball of a juggling sweep, a summary per scenario."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..rally.simulator import RallyResult
from ..results import TABLE_II_COLLISIONS
from .spec import SweepError

if TYPE_CHECKING:
    from ..rally.juggling import JugglingResult

__all__ = ["RESULT_COLUMNS", "BALL_COLUMNS", "TABLE_II_COLLISIONS", "DRIFT_COLLISIONS",
           "ball_results", "summarize"]

#: Result columns after ``point``, ``chunk``, ``scenario`` and the swept keys.
RESULT_COLUMNS = ("ended", "survived", "attention_total", "control_total", "attention_12",
                  "control_12", "drift")

#: Result columns of a juggling sweep after :data:`RESULT_COLUMNS`: the number of balls and,
#: per ball (lists, ball 0 first), its hits made and the attention and control cost of its
#: collisions; :func:`ball_results` gives one row per ball.
BALL_COLUMNS = ("balls", "ball_hits", "ball_attention", "ball_control")

#: Collisions averaged for the final drift ``mean Δx_p``.
DRIFT_COLLISIONS = 10


def _row(res: RallyResult | JugglingResult) -> dict[str, Any]:
    """A point's result columns (:data:`RESULT_COLUMNS`; a juggling rally's also
    :data:`BALL_COLUMNS`, from its records as a rally's from its collisions)."""
    if isinstance(res, RallyResult):
        all_ = res.totals()
        first = res.totals(TABLE_II_COLLISIONS)
        moves = np.array([c.paddle_movement for c in res.collisions[-DRIFT_COLLISIONS:]],
                         float)
        extra: dict[str, Any] = {}
    else:
        from ..rally.juggling import NOT_MADE

        recs = res.collisions
        all_ = {k: float(sum(r[f"{k}_cost"] for r in recs)) for k in ("attention", "control")}
        first = {k: float(sum(r[f"{k}_cost"] for r in recs[:TABLE_II_COLLISIONS]))
                 for k in ("attention", "control")}
        moves = np.array([r["paddle_movement"] for r in recs[-DRIFT_COLLISIONS:]], float)
        k = res.config.balls
        extra = {"balls": k,
                 "ball_hits": [sum(1 for r in recs if r["ball"] == j
                                   and r["status"] not in NOT_MADE) for j in range(k)],
                 "ball_attention": [float(sum(r["attention_cost"] for r in recs
                                              if r["ball"] == j)) for j in range(k)],
                 "ball_control": [float(sum(r["control_cost"] for r in recs
                                            if r["ball"] == j)) for j in range(k)]}
    moves = moves[np.isfinite(moves)]
    return {"ended": res.ended, "survived": int(res.survived),
            "attention_total": all_["attention"], "control_total": all_["control"],
            "attention_12": first["attention"], "control_12": first["control"],
            "drift": float(moves.mean()) if moves.size else math.nan, **extra}


def _axis_value(value: Any) -> Any:
    """A swept value as its table stores it: the offsets (a list) as written, ``[0, 3]``."""
    return json.dumps(value) if isinstance(value, list) else value


def _table(chunk: int, points: Sequence[Mapping[str, Any]],
           results: Sequence[RallyResult | JugglingResult]):
    """One chunk's table: a row per point, its swept values and its rally's outcome."""
    import pandas as pd

    rows = [{"point": p["point"], "chunk": chunk,
             **{k: _axis_value(v) for k, v in p.items() if k != "point"}, **_row(r)}
            for p, r in zip(points, results, strict=True)]
    return pd.DataFrame(rows)



def _expected_columns(axes: Sequence[str], juggling: bool = False) -> list[str]:
    return ["point", "chunk", "scenario", *axes, *RESULT_COLUMNS,
            *(BALL_COLUMNS if juggling else ())]


def ball_results(df) -> Any:
    """One row per ball of a juggling sweep's table (:func:`load_results`): the point's
    columns but the per-ball lists, then ``ball`` (0-based) and that ball's ``hits`` (made),
    ``attention`` and ``control`` (the attention and control cost of its collisions).

    Raises
    ------
    SweepError
        The table is not a juggling sweep's (it has no per-ball columns).
    """
    missing = [c for c in BALL_COLUMNS if c not in df.columns]
    if missing:
        raise SweepError(f"ball_results: the table has no per-ball column {missing[0]!r} (not "
                         "a juggling sweep, or read without it)")
    lists = {"ball_hits": "hits", "ball_attention": "attention", "ball_control": "control"}
    out = df.assign(ball=[list(range(int(k))) for k in df["balls"]],
                    **{c: [list(v) for v in df[c]] for c in lists})
    out = out.explode(["ball", *lists]).rename(columns=lists).reset_index(drop=True)
    cols = [c for c in df.columns if c not in BALL_COLUMNS[1:]]
    out = out[[*cols, "ball", *lists.values()]]
    return out.astype({"ball": int, "hits": int, "attention": float, "control": float})


def summarize(df) -> Any:
    """Per scenario: points, survival fraction (``ended == "completed"``), mean survived
    collisions and median attention over the first 12 collisions."""
    g = df.assign(completed=df["ended"] == "completed").groupby("scenario", sort=False)
    return g.agg(points=("point", "size"), survival=("completed", "mean"),
                 mean_survived=("survived", "mean"),
                 median_attention_12=("attention_12", "median")).reset_index()
