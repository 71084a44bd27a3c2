r"""Figures for multi-collision rallies (paper §V-C, Figs. 6-8).

Presentation only: every function takes :class:`~bimanual.rally.simulator.RallyResult` objects that
the caller simulated and returns a :class:`matplotlib.figure.Figure` (a new one, or the
figure of the ``axes=`` passed to draw into); nothing here simulates.

* :func:`plot_rally_overview` -- Fig. 6: attention cost :math:`\mathbf q[i]_p^\top\mathbf
  q[i]_p` (log scale) and paddle movement :math:`\Delta x_p[i] = x_p[N_i] - x_p[N_{i-1}+1]`
  per collision for the four scenario groups a) no coordination, b) coordination,
  c) handedness (asymmetry), d) centering.
* :func:`plot_zoom` -- Figs. 7 and 8: the same two quantities for collisions
  :math:`i = 11 \dots 40`, split by the receiving paddle (left/right), so the attention gap
  between the hands under right-handedness is visible.
* :func:`save_figure` -- write a figure to a file.

Collisions are alternately received by the right and the left paddle; each quantity is drawn
as one line per side (solid circles = left, dashed squares = right) in the scenario's colour.
The attention-cost axis is logarithmic. When some costs fall below ``attention_floor``
(including exact zeros, which a log axis cannot show), it becomes a symmetric-log axis: log
above the floor, linear between 0 and the floor, so such costs are drawn at their true value
(0 at the bottom of the axis) as hollow markers, the floor is drawn as a dotted line and
explained in the legend (not in a note on the axes, which a legend could cover), and the
legend says how many collisions of each hand sit below it.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..rally.simulator import RallyResult

try:  # one save helper for the whole package when the plotting module provides it
    from .plotting import save_figure as _package_save_figure
except ImportError:  # pragma: no cover - plotting.py is optional
    _package_save_figure = None

__all__ = ["DEFAULT_GROUPS", "SCENARIO_COLORS", "SIDE_STYLES", "plot_rally_overview",
           "plot_zoom", "save_figure"]

#: Fig. 6 panel groups: (panel title, scenario names). The first scenario of a pair is
#: drawn in the group's first colour, the second in its second colour.
DEFAULT_GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("a) No coordination", ("no-coordination",)),
    ("b) Coordination: weak vs strong", ("weak-coordination", "strong-coordination")),
    ("c) Handedness: low vs high asymmetry", ("low-asymmetry", "high-asymmetry")),
    ("d) Centering: low vs high", ("low-centering", "high-centering")),
)

#: one colour per shipped scenario (colour-blind safe, Okabe-Ito); pairs contrast blue/orange
SCENARIO_COLORS: dict[str, str] = {
    "no-coordination": "#7f3c8d",
    "weak-coordination": "#e69f00",
    "strong-coordination": "#0072b2",
    "low-asymmetry": "#0072b2",
    "high-asymmetry": "#d55e00",
    "low-centering": "#009e73",
    "high-centering": "#cc79a7",
}
_FALLBACK_COLORS = ("#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9")

#: how the receiving paddle is drawn
SIDE_STYLES: dict[str, dict] = {
    "left": {"marker": "o", "linestyle": "-"},
    "right": {"marker": "s", "linestyle": "--"},
}

_END_LABELS = {"miss": "miss", "infeasible": "infeasible (ball out of reach)",
               "out_of_workspace": "out of the workspace"}


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 150) -> str:
    """Save ``fig`` to ``path`` (format from the suffix) at ``dpi``; returns the path.

    Delegates to :func:`bimanual.figures.plotting.save_figure` when that module provides it.
    """
    if _package_save_figure is not None:
        return _package_save_figure(fig, path, dpi=dpi)
    path = os.fspath(path)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return path


def _sci(x: float) -> str:
    """``1e-06`` -> ``1e-6`` (short exponent for labels)."""
    return re.sub(r"e([+-])0*(\d)", r"e\1\2", f"{x:g}").replace("e+", "e")


def _color(name: str, k: int) -> str:
    return SCENARIO_COLORS.get(name, _FALLBACK_COLORS[k % len(_FALLBACK_COLORS)])


def _label(name: str) -> str:
    return name.replace("-", " ").capitalize()


def _get(results: Mapping[str, RallyResult], name: str) -> RallyResult:
    try:
        return results[name]
    except KeyError:
        raise KeyError(f"no RallyResult for scenario {name!r}; results has "
                       f"{sorted(results)}") from None


def _window(result: RallyResult, first: int, last: int | None):
    """Records with ``first <= index <= last`` that have a finished flight."""
    return [c for c in result.collisions
            if c.index >= first and (last is None or c.index <= last)]


def _plot_side_lines(ax_cost, ax_move, result: RallyResult, color: str, first: int,
                     last: int | None, floor: float, markersize: float = 4.0) -> bool:
    """Draw cost and movement per side; returns whether any cost was below ``floor``."""
    any_low = False
    recs = _window(result, first, last)
    for side, style in SIDE_STYLES.items():
        rs = [c for c in recs if c.side == side and math.isfinite(c.paddle_movement)]
        if not rs:
            continue
        i = np.array([c.index for c in rs])
        cost = np.array([c.attention_cost for c in rs])
        move = np.array([c.paddle_movement for c in rs])
        low = cost < floor
        common = dict(color=color, linestyle=style["linestyle"], linewidth=1.3)
        ax_cost.plot(i, cost, **common)
        ax_cost.plot(i[~low], cost[~low], linestyle="none", marker=style["marker"],
                     markersize=markersize, color=color)
        if low.any():
            any_low = True
            ax_cost.plot(i[low], cost[low], linestyle="none",
                         marker=style["marker"], markersize=markersize, markerfacecolor="white",
                         markeredgecolor=color)
        ax_move.plot(i, move, marker=style["marker"], markersize=markersize, **common)
    return any_low


def _mark_end(ax_cost, ax_move, result: RallyResult, color: str, first: int,
              last: int | None) -> None:
    """Vertical line and annotation at the collision where a rally ended early."""
    if result.ended == "completed" or not result.collisions:
        return
    end = result.collisions[-1].index
    if end < first or (last is not None and end > last):
        return
    for ax in (ax_cost, ax_move):
        ax.axvline(end, color=color, linestyle=":", linewidth=1.2)
    ax_cost.annotate(f"rally ends at i = {end}:\n{_END_LABELS.get(result.ended, result.ended)}",
                     xy=(end, 0.5), xycoords=("data", "axes fraction"), xytext=(-6, 0),
                     textcoords="offset points", ha="right", va="center", fontsize=7.5,
                     color=color, bbox=dict(boxstyle="round,pad=0.25", fc="white", ec=color,
                                            lw=0.8, alpha=0.9))
    ax_cost.plot([end], [1.0], marker="X", markersize=8, color=color,
                 transform=ax_cost.get_xaxis_transform(), clip_on=False)


def _style_axes(ax_cost, ax_move, floor: float, first: int, last_index: int) -> None:
    lowest = min((float(np.min(line.get_ydata())) for line in ax_cost.get_lines()
                  if len(line.get_ydata())), default=floor)
    highest = max((float(np.max(line.get_ydata())) for line in ax_cost.get_lines()
                   if len(line.get_ydata())), default=floor)
    if lowest < floor:
        # log above the floor, linear in [0, floor]: zeros are drawn at 0, not hidden
        ax_cost.set_yscale("symlog", linthresh=floor, linscale=0.6)
        ax_cost.axhline(floor, color="0.45", linestyle=":", linewidth=1.0)
        # the floor's note is a legend entry (_floor_handles), so no legend can cover it
        ax_cost.set_ylim(bottom=0.0, top=max(highest, floor) * 3)
    else:
        ax_cost.set_yscale("log")
        ax_cost.set_ylim(bottom=lowest / 4)
    ax_cost.set_ylabel(r"attention cost $\mathbf{q}_p^\top\mathbf{q}_p$" + "\n(dimensionless)",
                       fontsize=8.5)
    ax_cost.grid(which="major", alpha=0.3)
    ax_cost.tick_params(labelbottom=False, labelsize=8)
    ax_move.axhline(0.0, color="0.3", linewidth=0.8)
    ax_move.set_ylabel(r"paddle movement $\Delta x_p$ (m)", fontsize=8.5)
    ax_move.set_xlabel("collision index $i$", fontsize=8.5)
    ax_move.grid(alpha=0.3)
    ax_move.tick_params(labelsize=8)
    ax_move.set_xlim(first - 0.7, last_index + 0.7)


def _floor_handles(floor: float) -> list[Line2D]:
    """The legend entries of the floor: the dotted line (log scale above it, linear below)
    and the hollow markers of the costs below it."""
    return [Line2D([], [], color="0.45", linestyle=":", linewidth=1.0,
                   label=f"floor {_sci(floor)}: log scale above, linear below (0 at the "
                         "bottom)"),
            Line2D([], [], color="0.25", marker="o", linestyle="none", markerfacecolor="white",
                   label=f"cost < {_sci(floor)} (drawn at its value)")]


def _legend(ax, names: Sequence[str], colors: Sequence[str], floor: float | None,
            loc: str = "best") -> None:
    handles = [Line2D([], [], color=c, linewidth=2.5, label=_label(n))
               for n, c in zip(names, colors, strict=True)]
    handles += [Line2D([], [], color="0.25", label=f"{side} paddle", **style)
                for side, style in SIDE_STYLES.items()]
    if floor is not None:
        handles += _floor_handles(floor)
    ax.legend(handles=handles, fontsize=7, loc=loc, framealpha=0.9, ncol=1)


def plot_rally_overview(
    results: Mapping[str, RallyResult],
    groups: Sequence[tuple[str, Sequence[str]]] | None = None,
    *,
    attention_floor: float = 1e-6,
    title: str | None = None,
    axes: Sequence[Axes] | None = None,
) -> Figure:
    r"""Fig. 6: attention cost and paddle movement per collision, by scenario group.

    Parameters
    ----------
    results : mapping of str to RallyResult
        Simulated rallies keyed by scenario name (``result.config.name``).
    groups : sequence of (title, names), optional
        Panel groups; defaults to :data:`DEFAULT_GROUPS` (the paper's a-d). Each group gets
        two stacked axes: the attention cost (top, log scale) and :math:`\Delta x_p` (bottom).
    attention_floor : float
        Costs below this value (including 0) are drawn as hollow markers at the floor.
    title : str, optional
        Figure title (a suptitle; with ``axes`` only drawn when given).
    axes : sequence of matplotlib.axes.Axes, optional
        ``2 * len(groups)`` axes to draw into, ordered cost, movement for each group (the
        figure's layout is left alone); by default a new figure is made.

    Returns
    -------
    matplotlib.figure.Figure
        The new figure (``2 * len(groups)`` axes, ordered cost, movement for each group), or
        the figure of ``axes``.

    Raises
    ------
    KeyError
        If a scenario named in ``groups`` is missing from ``results``.

    Notes
    -----
    .. math:: \mathbf q[i]_p^\top \mathbf q[i]_p, \qquad
              \Delta x_p[i] = x_p[N_i] - x_p[N_{i-1}+1]

    A rally that ended early (miss or infeasible upper problem) is marked with a dotted
    vertical line, an ``X`` and an annotation at its last collision.
    """
    groups = DEFAULT_GROUPS if groups is None else tuple(groups)
    if not groups:
        raise ValueError("plot_rally_overview: groups must name at least one group, got none")
    own = axes is None
    if own:
        ncols = 2 if len(groups) > 1 else 1
        nrows = math.ceil(len(groups) / ncols)
        fig = Figure(figsize=(6.2 * ncols, 4.9 * nrows), layout="constrained")
        outer = fig.add_gridspec(nrows, ncols)
    else:
        axes = list(axes)  # type: ignore[arg-type]
        if len(axes) != 2 * len(groups):
            raise ValueError(f"plot_rally_overview: axes must hold 2 * {len(groups)} axes "
                             f"(cost, movement per group), got {len(axes)}")
        fig = axes[0].figure
    for g, (gtitle, names) in enumerate(groups):
        if own:
            inner = outer[g // ncols, g % ncols].subgridspec(2, 1, height_ratios=(1.15, 1),
                                                             hspace=0.05)
            ax_cost = fig.add_subplot(inner[0])
            ax_move = fig.add_subplot(inner[1], sharex=ax_cost)
        else:
            ax_cost, ax_move = axes[2 * g], axes[2 * g + 1]
        colors = [_color(n, k) for k, n in enumerate(names)]
        last_index = 1
        any_low = False
        for name, color in zip(names, colors, strict=True):
            res = _get(results, name)
            any_low |= _plot_side_lines(ax_cost, ax_move, res, color, 1, None, attention_floor,
                                        3.2)
            if res.collisions:
                last_index = max(last_index, res.collisions[-1].index)
        _style_axes(ax_cost, ax_move, attention_floor, 1, last_index)
        for name, color in zip(names, colors, strict=True):
            _mark_end(ax_cost, ax_move, _get(results, name), color, 1, None)
        ax_cost.set_title(gtitle, fontsize=10, loc="left", fontweight="bold")
        _legend(ax_cost, names, colors, attention_floor if any_low else None)
    if own or title:
        fig.suptitle(title or "Fig. 6: Attention cost and paddle movement over a rally (§V-C)",
                     fontsize=12)
    return fig


def plot_zoom(
    results: Mapping[str, RallyResult],
    names: Sequence[str],
    first: int = 11,
    last: int = 40,
    title: str | None = None,
    *,
    attention_floor: float = 1e-6,
    axes: Sequence[Axes] | None = None,
) -> Figure:
    r"""Figs. 7 and 8: attention cost per hand and net paddle movement for ``first..last``.

    Parameters
    ----------
    results : mapping of str to RallyResult
        Simulated rallies keyed by scenario name.
    names : sequence of str
        Scenarios to compare, e.g. ``("low-asymmetry", "high-asymmetry")`` (Fig. 7) or
        ``("low-centering", "high-centering")`` (Fig. 8).
    first, last : int
        Collision window (1-based, inclusive); the paper uses 11..40.
    title : str, optional
        Figure title; a default naming the paper's figure is chosen from ``names``.
    attention_floor : float
        Costs below this value are drawn as hollow markers at the floor.
    axes : sequence of two matplotlib.axes.Axes, optional
        Draw the cost and movement panels into these (the figure's layout is left alone;
        the title is then drawn only when given).

    Returns
    -------
    matplotlib.figure.Figure
        The new figure or the figure of ``axes``. Two axes: attention cost (log scale, left and right paddle as separate lines; the
        mean over the window per hand is given in the legend) and :math:`\Delta x_p`.

    Raises
    ------
    ValueError
        If ``names`` is empty or ``first > last``.
    KeyError
        If a scenario is missing from ``results``.
    """
    names = tuple(names)
    if not names:
        raise ValueError("plot_zoom: names must list at least one scenario, got none")
    if first > last:
        raise ValueError(f"plot_zoom: first must be <= last, got first={first}, last={last}")
    own = axes is None
    if title is None and own:
        if any("asymmetry" in n for n in names):
            title = f"Fig. 7: Right-handedness, collisions i = {first}...{last}"
        elif any("centering" in n for n in names):
            title = f"Fig. 8: Centering, collisions i = {first}...{last}"
        else:
            title = f"Collisions i = {first}...{last}"
    if own:
        fig = Figure(figsize=(6.4, 5.6), layout="constrained")
        ax_cost, ax_move = fig.subplots(2, 1, sharex=True, height_ratios=(1.15, 1))
    else:
        axes = list(axes)  # type: ignore[arg-type]
        if len(axes) != 2:
            raise ValueError(f"plot_zoom: axes must hold 2 axes (cost, movement), got "
                             f"{len(axes)}")
        ax_cost, ax_move = axes
        fig = ax_cost.figure
    colors = [_color(n, k) for k, n in enumerate(names)]
    handles = []
    any_low = False
    for name, color in zip(names, colors, strict=True):
        res = _get(results, name)
        any_low |= _plot_side_lines(ax_cost, ax_move, res, color, first, last, attention_floor)
        _mark_end(ax_cost, ax_move, res, color, first, last)
        for side, style in SIDE_STYLES.items():
            costs = [c.attention_cost for c in _window(res, first, last) if c.side == side
                     and math.isfinite(c.paddle_movement)]
            below = sum(c < attention_floor for c in costs)
            mean = (f"mean {np.mean(costs):.3g}; {below} of {len(costs)} < {_sci(attention_floor)}"
                    if costs else "no collisions")
            handles.append(Line2D([], [], color=color, label=f"{_label(name)}, {side} ({mean})",
                                  **style))
    _style_axes(ax_cost, ax_move, attention_floor, first, last)
    ax_move.set_ylabel(r"net paddle movement $\Delta x_p$ (m)", fontsize=8.5)
    if any_low:
        handles += _floor_handles(attention_floor)
    ax_cost.legend(handles=handles, fontsize=7, loc="best", framealpha=0.9)
    ax_move.legend(handles=[Line2D([], [], color="0.25", label=f"{s} paddle", **st)
                            for s, st in SIDE_STYLES.items()], fontsize=7, loc="best",
                   framealpha=0.9)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig
