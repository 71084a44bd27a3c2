r"""Figures of the coupling study (:mod:`bimanual.studies.coupling`, docs/coupling.md).

Presentation only: each function takes a :class:`~bimanual.studies.coupling.CouplingStudy`
and returns a figure of one measure against the coupling strength ``κ``, one line per
shipped scenario, solid for the passive idle paddle and dashed for the active one (they
meet at ``κ = 0``, the paper).

* :func:`plot_coupling_totals` -- Table II-style sums over 12 collisions: attention and the
  control of both hands (log scale).
* :func:`plot_coupling_survival` -- survival over random starts inside the workspace.
* :func:`plot_coupling_handedness` -- left/right attention ratio from collision 2 on.
* :func:`plot_coupling_stability` -- transverse spectral radius of the return map (all
  cells, and a zoom around 1).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_coupling_totals", "plot_coupling_survival", "plot_coupling_handedness",
           "plot_coupling_stability"]

_STYLE = {"passive": "-", "active": "--"}


def _series(rows: list[dict], field: str, name: str, idle: str, strengths) -> tuple:
    """``(κ, value)`` of one scenario and mode (κ = 0 from the paper's cell)."""
    vals = {r["strength"]: r[field] for r in rows if r["scenario"] == name
            and (r["idle"] == idle or r["strength"] == 0.0)}
    ks = [s for s in strengths if s in vals]
    return np.array(ks, dtype=float), np.array([vals[s] for s in ks], dtype=float)


def _lines(ax, study, rows: list[dict], field: str, names=None, log: bool = False,
           transform=None) -> None:
    names = names or list(dict.fromkeys(r["scenario"] for r in rows))
    colors = dict(zip(names, [f"C{i}" for i in range(len(names))], strict=True))
    for name in names:
        for idle in study.idles:
            k, v = _series(rows, field, name, idle, study.strengths)
            if transform is not None:
                v = transform(v)
            v = np.where(np.isfinite(v), v, np.nan)
            if log:
                v = np.where(v > 0, v, np.nan)
            ax.plot(k, v, _STYLE[idle], marker="o", markersize=3, color=colors[name],
                    label=name if idle == study.idles[0] else None)
    if log:
        ax.set_yscale("log")
    ax.axvline(0.0, color="#999999", linewidth=0.6)
    ax.set_xlabel("coupling strength κ (dimensionless; 0 = the paper)", fontsize=8)
    ax.tick_params(which="both", labelsize=7)  # a log axis's minor labels too
    ax.grid(alpha=0.25)


def _finish(fig: Figure, ax, title: str) -> Figure:
    handles, labels = ax.get_legend_handles_labels()
    from matplotlib.lines import Line2D

    handles += [Line2D([], [], color="#444444", linestyle=_STYLE[i]) for i in _STYLE]
    labels += [f"idle paddle {i}" for i in _STYLE]
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=7, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.1, 1, 0.95 if title else 1))
    return fig


def plot_coupling_totals(study, title: str = "") -> Figure:
    """Attention ``q_p^T q_p`` and control of both hands summed over 12 collisions."""
    fig = Figure(figsize=(10, 4.6))
    ax_a, ax_c = fig.subplots(1, 2)
    # a rally that ended before 12 collisions has no Table II sum (its last, infeasible
    # plan's capped attention is not drawn as one)
    rows = [r if r["survived"] >= 12 else {**r, "attention": math.nan,
                                           "control_total": math.nan}
            for r in study.totals]
    _lines(ax_a, study, rows, "attention", log=True)
    ax_a.set_ylabel("attention over 12 collisions (dimensionless)", fontsize=8)
    ax_a.set_title("rallies that end before 12 collisions are not drawn", fontsize=7)
    _lines(ax_c, study, rows, "control_total", log=True)
    ax_c.set_ylabel("control r_R u_R'u_R + r_L u_L'u_L over 12 collisions", fontsize=8)
    return _finish(fig, ax_a, title)


def plot_coupling_survival(study, title: str = "") -> Figure:
    """Fraction of random starts that complete 40 collisions inside the workspace."""
    fig = Figure(figsize=(7, 4.8))
    ax = fig.subplots()
    _lines(ax, study, study.survival, "survival")
    ax.set_ylim(-0.03, 1.03)
    ax.set_ylabel(f"survival over {study.survival_starts} random starts", fontsize=8)
    return _finish(fig, ax, title)


def plot_coupling_handedness(study, title: str = "") -> Figure:
    """Left/right attention ratio from collision 2 on (the random starts that completed, or
    each scenario's own rally without them; log scale), every scenario."""
    fig = Figure(figsize=(7, 4.8))
    ax = fig.subplots()
    _lines(ax, study, study.handedness, "ratio", log=True)
    ax.axhline(1.0, color="#999999", linewidth=0.6)
    over = "completed random starts" if study.survival else "each scenario's own rally"
    ax.set_ylabel(f"left / right attention from collision 2 on\n({over})", fontsize=8)
    return _finish(fig, ax, title)


#: the right panel of :func:`plot_coupling_stability`: ρ near 1, where the coordinated
#: scenarios' approach to the settled set slows down
RADIUS_ZOOM = (0.8, 1.02)


def plot_coupling_stability(study, title: str = "") -> Figure:
    """Transverse spectral radius of the return map against κ: every cell (log scale) and
    the band :data:`RADIUS_ZOOM` around 1."""
    fig = Figure(figsize=(10, 4.6))
    ax, ax_z = fig.subplots(1, 2)
    for a, log in ((ax, True), (ax_z, False)):
        _lines(a, study, study.stability, "spectral_radius", log=log,
               transform=lambda v: np.where(np.isfinite(v), v, math.nan))
        a.axhline(1.0, color="#b00020", linewidth=0.8, linestyle=":")
    ax.set_ylabel("transverse spectral radius ρ per return map", fontsize=8)
    ax.set_title("every cell (log scale; no ρ where the rally fails at its first hit)",
                 fontsize=7)
    ax_z.set_ylim(*RADIUS_ZOOM)
    ax_z.set_title(f"ρ in [{RADIUS_ZOOM[0]:g}, {RADIUS_ZOOM[1]:g}]", fontsize=7)
    return _finish(fig, ax, title)
