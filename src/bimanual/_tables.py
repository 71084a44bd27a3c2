"""Tables of results: pandas DataFrames (``to_frame``) and compact HTML for Jupyter
(``_repr_html_``) of :class:`~bimanual.results.AttentionResult`,
:class:`~bimanual.results.RallyResult` and :class:`~bimanual.results.BatchResult`, and the
short reprs and HTML of the other result types (:func:`short_repr`, :func:`summary_html`):
a repr fits in a few lines of a terminal (:data:`REPR_CHARS`), whatever the result holds.

A leaf: it imports nothing of the package. The result types call it with themselves (read
by attribute) and what it cannot derive (the status labels of a batch).

pandas is optional (the ``tables`` extra, also in ``sweep``); it is imported only inside the
``to_frame`` methods. The HTML is well-formed XHTML (every value escaped) and needs nothing.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["RALLY_COLUMNS", "BATCH_COLUMNS", "REPR_CHARS", "require_pandas",
           "attention_columns", "short_repr", "summary_html"]

#: the longest repr of a result (characters: four lines of an 80-column terminal)
REPR_CHARS = 320

#: columns of :meth:`bimanual.results.RallyResult.to_frame`, one row per attempted collision
RALLY_COLUMNS: dict[str, str] = {
    "scenario": "scenario name (RallyConfig.name)",
    "index": "collision index i (1-based)",
    "side": "receiving paddle, 'left' or 'right'",
    "status": "optimal | not_converged | miss | infeasible | out_of_workspace",
    "attention_cost": "q_p^T q_p of the flight (dimensionless)",
    "velocity_attention": "q_v[N] (dimensionless; 0 without coordination)",
    "estimated_next_attention": "q_hat of eq. (20) (dimensionless)",
    "control_cost": "r u^T u of the receiving paddle (u in m/step^2)",
    "error": "E = ball - paddle position at the collision (m)",
    "paddle_movement": "Delta x_p = x_p[N] - x_p[1] of the receiving paddle (m; NaN if not executed)",
    "ball_position": "vertical ball position at the collision (m)",
    "ball_velocity_in": "vertical ball velocity before the hit (m/step)",
    "ball_velocity_out": "vertical ball velocity after the hit, eq. (7) (m/step; NaN if not executed)",
    "paddle_velocity": "x_v[N] of the receiving paddle (m/step; NaN if not executed)",
    "iterations": "Newton iterations of the upper-layer solve",
    "q_p_<t>": "attention q_p[t] for t = 2..N (dimensionless), one column per step",
}

#: columns of :meth:`bimanual.results.BatchResult.to_frame`, one row per task
BATCH_COLUMNS: dict[str, str] = {
    "status": "optimal | infeasible | not_converged",
    "cost": "attention cost q_p^T q_p (dimensionless)",
    "velocity_attention": "q_v[N] (dimensionless; 0 without coordination)",
    "estimated_next_attention": "q_hat of eq. (20) (dimensionless)",
    "objective": "the minimised objective (eq. 10 or 24)",
    "error": "E at the solution (m)",
    "control_cost": "r u^T u",
    "iterations": "Newton iterations",
    "kkt_residual": "relative KKT residual at the returned point",
    "multiplier": "Lagrange multiplier of |E| <= margin",
    "q_p_<t>": "attention q_p[t] for t = 2..N (dimensionless), one column per step",
}


def require_pandas(what: str):
    """Import pandas for ``what`` or raise an ImportError that names the extra."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError(f"{what} needs pandas: pip install 'bimanual[tables]' "
                          "(pandas is also in the 'sweep' extra)") from None
    return pd


def attention_columns(horizon: int) -> list[str]:
    """``q_p_2 .. q_p_N``: the column names of ``q_p[2..N]``."""
    return [f"q_p_{t}" for t in range(2, int(horizon) + 1)]


# ---------------------------------------------------------------- DataFrames


_RECORD_FIELDS = ("index", "side", "status", "attention_cost", "velocity_attention",
                  "estimated_next_attention", "control_cost", "error", "paddle_movement",
                  "ball_position", "ball_velocity_in", "ball_velocity_out", "paddle_velocity",
                  "iterations")


def rally_frame(result: Any):
    pd = require_pandas("RallyResult.to_frame")
    recs = result.collisions
    n = result.config.horizon
    data: dict[str, Any] = {"scenario": [result.config.name] * len(recs)}
    for name in _RECORD_FIELDS:
        data[name] = [getattr(c, name) for c in recs]
    q = (np.array([np.asarray(c.attention, dtype=float) for c in recs]) if recs
         else np.zeros((0, n - 1)))
    for j, col in enumerate(attention_columns(n)):
        data[col] = q[:, j]
    df = pd.DataFrame(data)
    df = df.astype({"index": "int64", "iterations": "int64"})
    df.attrs.update({"scenario": result.config.name, "ended": result.ended,
                     "message": result.message})
    return df


def batch_frame(batch: Any, labels: Sequence[str]):
    """``BatchResult.to_frame``; ``labels``: the status label of every task."""
    pd = require_pandas("BatchResult.to_frame")
    labels = list(labels)
    data: dict[str, Any] = {"status": labels}
    for name in ("cost", "velocity_attention", "estimated_next_attention", "objective",
                 "error", "control_cost"):
        data[name] = np.asarray(getattr(batch, name), dtype=float)
    data["iterations"] = np.asarray(batch.iterations, dtype="int64")
    data["kkt_residual"] = np.asarray(batch.kkt_residual, dtype=float)
    data["multiplier"] = np.asarray(batch.multiplier, dtype=float)
    q = np.asarray(batch.attention, dtype=float).reshape(len(batch), batch.horizon - 1)
    for j, col in enumerate(attention_columns(batch.horizon)):
        data[col] = q[:, j]
    df = pd.DataFrame(data)
    df.attrs.update({"horizon": batch.horizon, "attention_dims": batch.attention_dims})
    return df


# ---------------------------------------------------------------- HTML

_STYLE = ("font-family: sans-serif; font-size: 0.9em; border-collapse: collapse; "
          "margin: 0.2em 0")
_CELL = "padding: 1px 8px; text-align: right; border-bottom: 1px solid #ddd"
_HEAD = "padding: 1px 8px; text-align: right; border-bottom: 1px solid #888"
_STATUS_COLOURS = {"optimal": "#1b7837", "completed": "#1b7837", "not_converged": "#b35806",
                   "infeasible": "#b2182b", "miss": "#b2182b", "out_of_workspace": "#b2182b"}


def _num(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "NaN"
        return f"{f:.6g}"
    return str(v)


def _esc(v: Any) -> str:
    return html.escape(_num(v), quote=True)


def _badge(label: str) -> str:
    colour = _STATUS_COLOURS.get(label, "#444")
    return (f'<span style="color: {colour}; font-weight: bold">'
            f"{html.escape(label)}</span>")


def _kv_table(rows: Sequence[tuple[str, Any]]) -> str:
    body = "".join(f'<tr><th style="{_CELL}; text-align: left">{html.escape(k)}</th>'
                   f'<td style="{_CELL}">{_esc(v)}</td></tr>' for k, v in rows)
    return f'<table style="{_STYLE}">{body}</table>'


def _grid(headers: Sequence[str], rows: Sequence[Sequence[Any]], raw: Sequence[int] = ()) -> str:
    """A table; columns whose index is in ``raw`` hold ready HTML (badges)."""
    head = "".join(f'<th style="{_HEAD}">{html.escape(h)}</th>' for h in headers)
    body = []
    for row in rows:
        cells = "".join(f'<td style="{_CELL}">{v if j in raw else _esc(v)}</td>'
                        for j, v in enumerate(row))
        body.append(f"<tr>{cells}</tr>")
    return f'<table style="{_STYLE}"><thead><tr>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>'


def _ellipsis_row(width: int) -> list[str]:
    return ["\u2026"] * width


def _head_tail(n: int, limit: int) -> tuple[list[int], bool]:
    if n <= limit:
        return list(range(n)), False
    half = limit // 2
    return list(range(half)) + list(range(n - half, n)), True


def _title(name: str, text: str) -> str:
    return (f'<div style="font-family: sans-serif"><strong>{html.escape(name)}</strong> '
            f"{text}</div>")


def attention_html(res: Any) -> str:
    label = res.status.label
    n = int(np.asarray(res.attention).size) + 1
    rows = [("attention cost q_p^T q_p", res.cost), ("objective", res.objective),
            ("error E (m)", res.error), ("control cost r u^T u", res.control_cost),
            ("q_v[N]", res.velocity_attention), ("q_hat (eq. 20)", res.estimated_next_attention),
            ("iterations", res.iterations), ("KKT residual", res.kkt_residual),
            ("free attention entries", res.attention_dims)]
    steps = [f"t={t}" for t in range(2, n + 1)]
    q = _grid(["q_p[t]", *steps], [["", *np.asarray(res.attention, dtype=float)]])
    return ('<div class="bimanual-result">'
            + _title("AttentionResult", f"{_badge(label)}: {html.escape(res.message)}")
            + _kv_table(rows) + q + "</div>")


def rally_html(res: Any, limit: int = 12) -> str:
    tot = res.totals()
    cfg = res.config
    summary = [("collisions", len(res.collisions)), ("survived", res.survived),
               ("total attention cost", tot["attention"]), ("total control cost", tot["control"]),
               ("horizon N", cfg.horizon), ("margin (m)", cfg.margin),
               ("coordination", cfg.coordination)]
    headers = ["i", "side", "status", "attention cost", "q_v[N]", "control cost", "E (m)",
               "\u0394x_p (m)"]
    keep, cut = _head_tail(len(res.collisions), limit)
    rows: list[list[Any]] = []
    for k, j in enumerate(keep):
        c = res.collisions[j]
        if cut and k == limit // 2:
            rows.append(_ellipsis_row(len(headers)))
        rows.append([c.index, c.side, _badge(c.status), c.attention_cost, c.velocity_attention,
                     c.control_cost, c.error, c.paddle_movement])
    title = (f"{html.escape(cfg.name)}: {_badge(res.ended)}: {html.escape(res.message)}")
    return ('<div class="bimanual-result">' + _title("RallyResult", title)
            + _kv_table(summary) + _grid(headers, rows, raw=(2,)) + "</div>")


def batch_html(batch: Any, labels: Sequence[str], limit: int = 6) -> str:
    """``BatchResult._repr_html_``; ``labels``: the status label of every task."""
    b = len(batch)
    labels = list(labels)
    counts: Mapping[str, int] = {lab: labels.count(lab) for lab in dict.fromkeys(labels)}
    cost = np.asarray(batch.cost, dtype=float)
    summary: list[tuple[str, Any]] = [("tasks", b), ("horizon N", batch.horizon),
                                      ("free attention entries", batch.attention_dims)]
    summary += [(f"status {lab}", cnt) for lab, cnt in counts.items()]
    if b:
        summary += [("attention cost min", float(cost.min())),
                    ("attention cost median", float(np.median(cost))),
                    ("attention cost max", float(cost.max()))]
    headers = ["task", "status", "attention cost", "q_v[N]", "E (m)", "control cost",
               "iterations"]
    keep, cut = _head_tail(b, limit)
    rows: list[list[Any]] = []
    for k, i in enumerate(keep):
        if cut and k == limit // 2:
            rows.append(_ellipsis_row(len(headers)))
        rows.append([i, _badge(labels[i]), batch.cost[i], batch.velocity_attention[i],
                     batch.error[i], batch.control_cost[i], batch.iterations[i]])
    return ('<div class="bimanual-result">' + _title("BatchResult", f"{b} tasks")
            + _kv_table(summary) + _grid(headers, rows, raw=(1,)) + "</div>")


# ---------------------------------------------------------------- short reprs


def _short_value(v: Any, text: int = 48) -> str:
    """One value of a repr: numbers to 6 significant digits, an array as its shape (or its
    values when it has at most 2), a long text or sequence cut (a path from the left)."""
    if isinstance(v, np.ndarray):
        if v.size <= 2:
            return "[" + ", ".join(_num(x) for x in v.ravel().tolist()) + "]"
        return f"<array {'x'.join(map(str, v.shape))}>"
    if isinstance(v, (bool, np.bool_, int, np.integer, float, np.floating)):
        return _num(v)
    if isinstance(v, str):  # a long path keeps its end (the folder's own name)
        if len(v) > text:
            v = "\u2026" + v[1 - text:] if "/" in v else v[:text - 1] + "\u2026"
        return repr(v)
    if isinstance(v, (tuple, list)) and len(v) > 3:
        return f"<{len(v)} items>"
    out = repr(v)
    return out if len(out) <= text else out[:text - 1] + "\u2026"


def short_repr(name: str, head: Any = None, items: Sequence[tuple[str, Any]] = ()) -> str:
    """``name(head, key=value, ...)`` in at most :data:`REPR_CHARS` characters (values by
    :func:`_short_value`; trailing items are dropped, shown as ``...``, when it is longer)."""
    parts = [] if head is None else [_short_value(head)]
    parts += [f"{k}={_short_value(v)}" for k, v in items]
    out = f"{name}({', '.join(parts)})"
    while len(out) > REPR_CHARS and parts:
        parts.pop()
        out = f"{name}({', '.join([*parts, '...'])})"
    return out


def summary_html(name: str, items: Sequence[tuple[str, Any]], title: str = "",
                 status: str | None = None) -> str:
    """``_repr_html_`` of a result without a table of its own: its name, an optional status
    badge and title, and its values as a two-column table (arrays by shape)."""
    head = (f"{_badge(status)}: " if status else "") + html.escape(title)
    rows = [(k, v if isinstance(v, (bool, int, float, np.integer, np.floating, np.bool_))
             else _short_value(v, 120).strip("'")) for k, v in items]
    return '<div class="bimanual-result">' + _title(name, head) + _kv_table(rows) + "</div>"
