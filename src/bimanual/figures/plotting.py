r"""Figures of the single-collision study (paper §V-A, Fig. 4; §V-B, Fig. 5).

Presentation only: every helper takes results and returns a :class:`matplotlib.figure.Figure`
(the new one, or the figure of the axes passed as ``ax=``/``axes=`` to draw into);
nothing here re-solves a problem, except :func:`plot_feasible_region`, which evaluates the
collision error ``E`` (eq. 11) on a grid to draw the feasible region and, when no path is
given, calls :func:`bimanual.attention.path.solver_path` once.

* :func:`plot_feasible_region` — Fig. 4: ``{|E| <= ε}`` in the plane ``(q_p[N-1], q_p[N])``,
  cost contours ``q^T q``, the method's Newton path and the optimum.
* :func:`plot_attention_distribution` — Fig. 5: ``q_p[t]`` per time step, Easy vs Hard.
* :func:`save_figure` — write a figure at 150 dpi.

Figures are built with :class:`matplotlib.figure.Figure` directly (no ``pyplot``), so no
global state or interactive backend is involved; saving uses the Agg canvas.

Units: attention ``q`` weighs squared position errors (m²) against ``r u²`` with ``r = 1``,
so it is reported per m²; time is in steps of the discretisation (reading note 9,
docs/reading-notes.md).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..attention.assembly import attention_space
from ..attention.kernel import error_terms
from ..attention.path import solver_path
from ..config import TrackingTask
from ..results import SingleCollisionReport, SolverPath

__all__ = ["PALETTE", "plot_feasible_region", "plot_attention_distribution", "save_figure"]

PALETTE = {
    "easy": "#1b9e77",
    "hard": "#d95f02",
    "feasible": "#c6dbef",
    "boundary": "#2171b5",
    "cost": "#969696",
    "path": "#252525",
    "optimum": "#e7298a",
}
"""Colours shared by all figures (colour-blind-safe Dark2 / Blues)."""

_ATT_UNIT = "(dimensionless)"


def _error_grid(task: TrackingTask, qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """``E`` (eq. 11) on the grid ``q_p[N-1] = qa``, ``q_p[N] = qb``, other entries 0."""
    space = attention_space(task, None, free_dims=2)  # rows t = N-1, N
    aa, bb = np.meshgrid(qa, qb)
    out = [error_terms(space.p, space.z, np.array([a, b]), space.control_penalty, space.i_err,
                       hessian=False)[0] for a, b in zip(aa.ravel(), bb.ravel(), strict=True)]
    return np.array(out).reshape(aa.shape)


def plot_feasible_region(
    task: TrackingTask,
    path: SolverPath | None = None,
    *,
    limits: tuple[float, float] | None = None,
    resolution: int = 301,
    title: str | None = None,
    ax: Axes | None = None,
) -> Figure:
    r"""Fig. 4: the feasible region of eq. (10) in two dimensions, with the solver's path.

    Parameters
    ----------
    task : TrackingTask
        Any task; it is restricted to ``q_p[N-1], q_p[N]`` (``attention_dims = 2``).
    path : SolverPath, optional
        From :func:`bimanual.attention.path.solver_path`; computed when omitted.
    limits : (float, float), optional
        Axis ranges ``(q_p[N-1] max, q_p[N] max)``; default: 1.15 x the largest iterate.
    resolution : int
        Grid points per axis for ``E``.
    title : str, optional
    ax : matplotlib.axes.Axes, optional
        Draw into this axes (its figure's layout is left alone) instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The new figure, or the figure of ``ax``. One axes: shaded ``|E| <= ε``, the boundary ``|E| = ε``, cost circles
        ``q^T q = c`` (the optimal level dashed), the iterates and the optimum.

    Notes
    -----
    .. math:: \{(q_p[N-1], q_p[N]) \ge 0 : |E(q_p)| \le ε\},\qquad q_p[2..N-2] = 0
    """
    t2 = dataclasses.replace(task, attention_dims=2)
    if path is None:
        path = solver_path(t2)
    its = np.asarray(path.iterates, dtype=float)
    opt = np.asarray(path.optimum, dtype=float)
    if limits is None:
        top = 1.15 * max(float(its.max()), float(opt.max())) or 1.0
        limits = (top, top)
    qa = np.linspace(0.0, limits[0], resolution)
    qb = np.linspace(0.0, limits[1], resolution)
    err = np.abs(_error_grid(t2, qa, qb))
    eps = float(task.margin)

    own = ax is None
    if ax is None:
        fig = Figure(figsize=(6.0, 5.2))
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    ax.contourf(qa, qb, err, levels=[0.0, eps], colors=[PALETTE["feasible"]])
    ax.contour(qa, qb, err, levels=[eps], colors=[PALETTE["boundary"]], linewidths=2.0)
    aa, bb = np.meshgrid(qa, qb)
    cost = aa**2 + bb**2
    jopt = float(opt @ opt)
    levels = np.sort(np.unique(np.r_[jopt * np.array([0.25, 0.5, 2.0, 3.0]),
                                     jopt]))
    levels = levels[levels < cost.max()]
    cs = ax.contour(qa, qb, cost, levels=levels, colors=[PALETTE["cost"]], linewidths=0.8,
                    linestyles=[":" if abs(lv - jopt) > 1e-9 * jopt else "--" for lv in levels])
    ax.clabel(cs, fmt=lambda v: f"{v:,.0f}" if v >= 10 else f"{v:.3g}", fontsize=7)
    ax.plot(its[:, 0], its[:, 1], "-o", color=PALETTE["path"], ms=3.5, lw=1.0,
            label=f"Newton iterates ({len(its)})")
    ax.plot(its[0, 0], its[0, 1], "s", color=PALETTE["path"], ms=6, label="start")
    ax.plot(opt[0], opt[1], "*", color=PALETTE["optimum"], ms=16, mec="k", mew=0.6,
            label=f"optimum ({opt[0]:.3g}, {opt[1]:.3g}), $J_{{pA}}$ = {jopt:.4g}", zorder=5)
    # proxy artists for the legend
    ax.fill_between([], [], color=PALETTE["feasible"], label=r"feasible: $|E| \leq \varepsilon$")
    ax.plot([], [], color=PALETTE["boundary"], lw=2.0,
            label=rf"$|E| = \varepsilon$ = {eps:g} m")
    ax.plot([], [], ":", color=PALETTE["cost"], label=r"cost $q^\top q$ (optimal level dashed)")
    ax.set_xlim(0, limits[0])
    ax.set_ylim(0, limits[1])
    ax.set_aspect("equal", adjustable="box")
    n = task.horizon
    ax.set_xlabel(rf"attention $q_p[N-1] = q_p[{n - 1}]$ {_ATT_UNIT}")
    ax.set_ylabel(rf"attention $q_p[N] = q_p[{n}]$ {_ATT_UNIT}")
    ax.set_title(title or r"Fig. 4: Feasible region of eq. (10) in $(q_p[N-1], q_p[N])$")
    ax.legend(loc="lower right", fontsize=7.5, framealpha=0.92)
    ax.grid(alpha=0.25)
    if own:
        fig.tight_layout()
    return fig


def plot_attention_distribution(
    report: SingleCollisionReport,
    *,
    log: bool = False,
    title: str | None = None,
    axes: Sequence[Axes] | None = None,
) -> Figure:
    r"""Fig. 5: attention per time step ``q_p[t]``, ``t = 2..N``, for the Easy and Hard tasks.

    Parameters
    ----------
    report : SingleCollisionReport
        From :func:`bimanual.studies.single_collision.single_collision_report`.
    log : bool
        Logarithmic attention axis; zero entries are then drawn at the axis floor as
        hollow markers (they cannot be shown on a log scale).
    title : str, optional
        Figure title (a suptitle; with ``axes`` only drawn when given).
    axes : sequence of two matplotlib.axes.Axes, optional
        Draw the Easy and Hard panels into these (the figure's layout is left alone).

    Returns
    -------
    matplotlib.figure.Figure
        The new figure, or the figure of ``axes``. Two panels (Easy, Hard), bars per step, ``σ`` (:func:`attention_spread`) and
        ``J_pA`` in each legend, the mean step ``\bar t`` marked.
    """
    own = axes is None
    if axes is None:
        fig = Figure(figsize=(9.0, 3.9))
        axes = fig.subplots(1, 2, sharey=log)
    else:
        axes = list(axes)
        if len(axes) != len(report.tasks):
            raise ValueError(f"plot_attention_distribution: axes must hold "
                             f"{len(report.tasks)} axes (Easy, Hard), got {len(axes)}")
        fig = axes[0].figure
    qmin = min((float(s.attention[s.attention > 0].min()) for s in report.tasks
                if np.any(s.attention > 0)), default=1.0)
    floor = 10 ** np.floor(np.log10(qmin) - 0.5)
    qmax = max((float(s.attention.max()) for s in report.tasks), default=1.0)
    ceiling = 10 ** np.ceil(np.log10(max(qmax, floor)) + 1.3)  # headroom for the legend
    for ax, s, colour in zip(axes, report.tasks, (PALETTE["easy"], PALETTE["hard"]), strict=True):
        t = s.steps
        q = np.asarray(s.attention, dtype=float)
        label = (rf"{s.name}: $\sigma$ = {s.spread:.2f} steps, "
                 rf"$J_{{pA}}$ = {s.cost:.4g}")
        if log:
            pos = q > 0
            ax.bar(t[pos], q[pos] - floor, bottom=floor, color=colour, width=0.7,
                   edgecolor="k", lw=0.5, label=label)
            if np.any(~pos):
                ax.plot(t[~pos], np.full((~pos).sum(), floor * 1.15), "o", mfc="none",
                        mec=colour, ms=5, label=r"$q_p[t] = 0$")
            ax.set_yscale("log")
            ax.set_ylim(floor, ceiling)
        else:
            ax.bar(t, q, color=colour, width=0.7, edgecolor="k", lw=0.5, label=label)
            ax.set_ylim(0, 1.12 * float(q.max()) if q.max() > 0 else 1.0)
        if q.sum() > 0:
            tbar = float((q / q.sum()) @ t)
            ax.axvline(tbar, color="k", ls="--", lw=0.8,
                       label=rf"mean step $\bar t$ = {tbar:.2f}")
        ax.plot([], [], " ", label=rf"1-D cost $q_p[N]$ only: {s.cost_1d:.4g} "
                                   rf"($\times${s.ratio_1d:.2f})")
        ax.set_xticks(t)
        ax.set_xlim(t[0] - 0.6, t[-1] + 0.6)
        ax.set_xlabel("time step $t$ (collision at $t = N$)")
        ax.set_ylabel(rf"attention $q_p[t]$ {_ATT_UNIT}")
        ax.set_title(f"{s.name} task")
        handles, labels = ax.get_legend_handles_labels()
        order = sorted(range(len(labels)), key=lambda i: not labels[i].startswith(s.name))
        ax.legend([handles[i] for i in order], [labels[i] for i in order], loc="upper left",
                  fontsize=7.5, framealpha=0.92)
        ax.grid(axis="y", alpha=0.25, which="both" if log else "major")
    if own:
        fig.suptitle(title or "Fig. 5: Attention per time step after solving eq. (10)", fontsize=11)
        fig.tight_layout()
    elif title:
        fig.suptitle(title, fontsize=11)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike, *, dpi: int = 150) -> str:
    """Save ``fig`` to ``path`` (format from the suffix) at ``dpi``; returns the path.

    Uses the Agg canvas (``Figure.savefig`` attaches one), so it works headless.
    """
    path = os.fspath(path)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return path
