r"""Figures for multi-collision rallies (paper §V-C, Figs. 6-8).

Presentation only: every function takes :class:`~bimanual.results.RallyResult` objects that
the caller simulated and returns a :class:`matplotlib.figure.Figure` (a new one, or the
figure of the axes passed to draw into); nothing here simulates. The group plots take any
set of rallies: one, a sequence, or a mapping of names to rallies.

* :func:`plot_rally` -- one rally: attention cost, control cost and paddle movement per
  collision for both hands.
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
from collections.abc import Iterable, Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from ..results import RallyResult

try:  # one save helper for the whole package when the plotting module provides it
    from .plotting import save_figure as _package_save_figure
except ImportError:  # pragma: no cover - plotting.py is optional
    _package_save_figure = None

__all__ = ["DEFAULT_GROUPS", "SCENARIO_COLORS", "SIDE_STYLES", "SIDE_COLORS", "plot_rally",
           "plot_rally_overview", "plot_zoom", "save_figure"]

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

#: the colour of each hand in :func:`plot_rally` (one rally: the hands, not the scenarios)
SIDE_COLORS: dict[str, str] = {"left": "#0072b2", "right": "#d55e00"}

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


#: what the group plots take: one rally, several, or rallies by name
Rallies = RallyResult | Iterable[RallyResult] | Mapping[str, RallyResult]


def _as_results(results: Rallies, where: str) -> dict[str, RallyResult]:
    """``results`` by name: a mapping as it is, one rally or a sequence of them by
    ``config.name`` (a repeated name gets `` (2)``, `` (3)``, ...)."""
    if isinstance(results, RallyResult):
        return {results.config.name: results}
    if isinstance(results, Mapping):
        out = dict(results)
    elif isinstance(results, Iterable) and not isinstance(results, (str, bytes)):
        out = {}
        for r in results:
            if not isinstance(r, RallyResult):
                raise TypeError(f"{where}: results must hold RallyResult objects, got "
                                f"{type(r).__name__}")
            name, k = r.config.name, 1
            while name in out:
                k += 1
                name = f"{r.config.name} ({k})"
            out[name] = r
    else:
        raise TypeError(f"{where}: results must be a RallyResult, a sequence of them or a "
                        f"mapping of names to them, got {type(results).__name__}")
    bad = [k for k, v in out.items() if not isinstance(v, RallyResult)]
    if bad:
        raise TypeError(f"{where}: results[{bad[0]!r}] must be a RallyResult, got "
                        f"{type(out[bad[0]]).__name__}")
    if not out:
        raise ValueError(f"{where}: results must hold at least one rally, got none")
    return out


def _groups_for(results: Mapping[str, RallyResult]) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """The paper's groups (:data:`DEFAULT_GROUPS`) restricted to the rallies given, and the
    rallies of no group in one more panel."""
    groups = []
    for title, names in DEFAULT_GROUPS:
        given = tuple(n for n in names if n in results)
        if given:  # part of a pair: the panel's topic, not the comparison ("b) Coordination")
            groups.append((title if given == names else title.split(":")[0], given))
    covered = {n for _, names in groups for n in names}
    others = tuple(n for n in results if n not in covered)
    if others:
        groups.append(("Other rallies" if groups else "Rallies", others))
    return tuple(groups)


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
              last: int | None, *more) -> None:
    """Vertical line and annotation at the collision where a rally ended early (the line on
    ``more`` axes too)."""
    if result.ended == "completed" or not result.collisions:
        return
    end = result.collisions[-1].index
    if end < first or (last is not None and end > last):
        return
    for ax in (ax_cost, ax_move, *more):
        ax.axvline(end, color=color, linestyle=":", linewidth=1.2)
    ax_cost.annotate(f"rally ends at i = {end}:\n{_END_LABELS.get(result.ended, result.ended)}",
                     xy=(end, 0.5), xycoords=("data", "axes fraction"), xytext=(-6, 0),
                     textcoords="offset points", ha="right", va="center", fontsize=7.5,
                     color=color, bbox=dict(boxstyle="round,pad=0.25", fc="white", ec=color,
                                            lw=0.8, alpha=0.9))
    ax_cost.plot([end], [1.0], marker="X", markersize=8, color=color,
                 transform=ax_cost.get_xaxis_transform(), clip_on=False)


def _scale_cost_axis(ax, floor: float, ylabel: str) -> None:
    """Log scale, or symmetric log when values sit below ``floor`` (zeros drawn at 0)."""
    lowest = min((float(np.min(line.get_ydata())) for line in ax.get_lines()
                  if len(line.get_ydata())), default=floor)
    highest = max((float(np.max(line.get_ydata())) for line in ax.get_lines()
                   if len(line.get_ydata())), default=floor)
    if lowest < floor:
        # log above the floor, linear in [0, floor]: zeros are drawn at 0, not hidden
        ax.set_yscale("symlog", linthresh=floor, linscale=0.6)
        ax.axhline(floor, color="0.45", linestyle=":", linewidth=1.0)
        # the floor's note is a legend entry (_floor_handles), so no legend can cover it
        ax.set_ylim(bottom=0.0, top=max(highest, floor) * 3)
    else:
        ax.set_yscale("log")
        ax.set_ylim(bottom=lowest / 4)
    ax.set_ylabel(ylabel, fontsize=8.5)
    ax.grid(which="major", alpha=0.3)
    ax.tick_params(labelbottom=False, labelsize=8)


def _style_move_axis(ax_move, first: int, last_index: int) -> None:
    ax_move.axhline(0.0, color="0.3", linewidth=0.8)
    ax_move.set_ylabel(r"paddle movement $\Delta x_p$ (m)", fontsize=8.5)
    ax_move.set_xlabel("collision index $i$", fontsize=8.5)
    ax_move.grid(alpha=0.3)
    ax_move.tick_params(labelsize=8)
    ax_move.set_xlim(first - 0.7, last_index + 0.7)
    ax_move.xaxis.set_major_locator(MaxNLocator(integer=True))


_ATTENTION_LABEL = r"attention cost $\mathbf{q}_p^\top\mathbf{q}_p$" + "\n(dimensionless)"


def _style_axes(ax_cost, ax_move, floor: float, first: int, last_index: int) -> None:
    _scale_cost_axis(ax_cost, floor, _ATTENTION_LABEL)
    _style_move_axis(ax_move, first, last_index)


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


def plot_rally(
    rally: RallyResult,
    ax: Sequence[Axes] | None = None,
    *,
    attention_floor: float = 1e-6,
    title: str | None = None,
) -> Figure:
    r"""One rally: attention cost, control cost and paddle movement per collision, both hands.

    Parameters
    ----------
    rally : RallyResult
        From :func:`bimanual.simulate_rally`.
    ax : sequence of three matplotlib.axes.Axes, optional
        Draw the attention, control and movement panels into these (the figure's layout is
        left alone; the title is then drawn only when given); by default a new figure.
    attention_floor : float
        Costs below this value (including 0) are drawn at their value on the linear part of a
        symmetric-log axis, as hollow markers.
    title : str, optional
        Figure title; default: the scenario's name and how the rally ended.

    Returns
    -------
    matplotlib.figure.Figure
        The new figure (three axes sharing the collision index) or the figure of ``ax``.

    Notes
    -----
    Per collision ``i`` of the receiving hand (circles: left, squares: right):

    .. math:: \mathbf q[i]_p^\top \mathbf q[i]_p, \qquad r\,\mathbf u[i]^\top \mathbf u[i],
              \qquad \Delta x_p[i] = x_p[N_i] - x_p[N_{i-1}+1]

    (eq. 9 for ``u``, the Fig. 6 caption for ``Δx_p``). Collisions whose plan was not
    executed (an infeasible upper problem, a plan outside the workspace) have no movement;
    a rally that ended early is marked at its last collision.
    """
    if not isinstance(rally, RallyResult):
        raise TypeError(f"plot_rally: rally must be a RallyResult, got {type(rally).__name__} "
                        "(several rallies: plot_rally_overview)")
    own = ax is None
    if own:
        fig = Figure(figsize=(6.6, 6.8), layout="constrained")
        ax_att, ax_ctl, ax_move = fig.subplots(3, 1, sharex=True,
                                               height_ratios=(1.1, 1.0, 1.0))
    else:
        if hasattr(ax, "plot"):  # one Axes: the three panels do not fit in it
            raise TypeError("plot_rally: ax must hold 3 axes (attention, control, movement), "
                            "e.g. fig.subplots(3, 1, sharex=True), got one Axes")
        axes = list(ax)  # type: ignore[arg-type]
        if len(axes) != 3:
            raise ValueError(f"plot_rally: ax must hold 3 axes (attention, control, "
                             f"movement), got {len(axes)}")
        ax_att, ax_ctl, ax_move = axes
        fig = ax_att.figure
    recs = list(rally.collisions)
    any_low = False
    for side, style in SIDE_STYLES.items():
        rs = [c for c in recs if c.side == side]
        if not rs:
            continue
        color = SIDE_COLORS[side]
        i = np.array([c.index for c in rs])
        done = np.array([math.isfinite(c.paddle_movement) for c in rs])
        for axis, values in ((ax_att, [c.attention_cost for c in rs]),
                             (ax_ctl, [c.control_cost for c in rs])):
            v = np.asarray(values, dtype=float)
            low = v < attention_floor
            any_low |= bool(low.any())
            axis.plot(i, v, color=color, linestyle=style["linestyle"], linewidth=1.3)
            axis.plot(i[~low], v[~low], linestyle="none", marker=style["marker"],
                      markersize=4, color=color)
            axis.plot(i[low], v[low], linestyle="none", marker=style["marker"], markersize=4,
                      markerfacecolor="white", markeredgecolor=color)
        ax_move.plot(i[done], [c.paddle_movement for c, d in zip(rs, done, strict=True) if d],
                     color=color, marker=style["marker"], markersize=4, linewidth=1.3,
                     linestyle=style["linestyle"])
    last = max((c.index for c in recs), default=1)
    _scale_cost_axis(ax_att, attention_floor, _ATTENTION_LABEL)
    _scale_cost_axis(ax_ctl, attention_floor,
                     r"control cost $r\,\mathbf{u}^\top\mathbf{u}$" + "\n($u$ in m/step$^2$)")
    _style_move_axis(ax_move, 1, last)
    _mark_end(ax_att, ax_move, rally, "0.2", 1, None, ax_ctl)
    sides = {c.side for c in recs}
    handles = [Line2D([], [], color=SIDE_COLORS[s], label=f"{s} paddle receives", **st)
               for s, st in SIDE_STYLES.items() if s in sides]
    if any_low:
        handles += _floor_handles(attention_floor)
    ax_att.legend(handles=handles, fontsize=7, loc="best", framealpha=0.9)
    if own or title:
        tot = rally.totals()
        fig.suptitle(title or (f"{rally.config.name}: {rally.ended}, {len(recs)} "
                               f"collision{'s' if len(recs) != 1 else ''} "
                               f"(attention {tot['attention']:.4g}, control "
                               f"{tot['control']:.4g})"), fontsize=11)
    return fig


def plot_rally_overview(
    results: Rallies,
    groups: Sequence[tuple[str, Sequence[str]]] | None = None,
    *,
    attention_floor: float = 1e-6,
    title: str | None = None,
    axes: Sequence[Axes] | None = None,
) -> Figure:
    r"""Fig. 6: attention cost and paddle movement per collision, by scenario group.

    Parameters
    ----------
    results : RallyResult, sequence of RallyResult or mapping of str to RallyResult
        Simulated rallies: one, several (named by ``result.config.name``) or keyed by name.
    groups : sequence of (title, names), optional
        Panel groups; by default the paper's a-d (:data:`DEFAULT_GROUPS`) with the rallies
        given, and one more panel for rallies of no group. Each group gets two stacked axes:
        the attention cost (top, log scale) and :math:`\Delta x_p` (bottom).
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
    TypeError
        If ``results`` is not one of the forms above.

    Notes
    -----
    .. math:: \mathbf q[i]_p^\top \mathbf q[i]_p, \qquad
              \Delta x_p[i] = x_p[N_i] - x_p[N_{i-1}+1]

    A rally that ended early (miss or infeasible upper problem) is marked with a dotted
    vertical line, an ``X`` and an annotation at its last collision.
    """
    results = _as_results(results, "plot_rally_overview")
    paper = groups is None and _groups_for(results) == DEFAULT_GROUPS
    groups = _groups_for(results) if groups is None else tuple(groups)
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
        fig.suptitle(title or ("Fig. 6: Attention cost and paddle movement over a rally (§V-C)"
                               if paper else "Attention cost and paddle movement per collision"),
                     fontsize=12)
    return fig


def plot_zoom(
    results: Rallies,
    names: Sequence[str] | None = None,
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
    results : RallyResult, sequence of RallyResult or mapping of str to RallyResult
        Simulated rallies: one, several (named by ``result.config.name``) or keyed by name.
    names : sequence of str, optional
        Scenarios to compare, e.g. ``("low-asymmetry", "high-asymmetry")`` (Fig. 7) or
        ``("low-centering", "high-centering")`` (Fig. 8); default: every rally given.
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
    results = _as_results(results, "plot_zoom")
    names = tuple(results) if names is None else tuple(names)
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
