r"""Figure for the quality of the paper's estimate (20) (:mod:`bimanual.studies.estimate_quality`).

Presentation only: :func:`plot_estimate_quality` takes
:class:`~bimanual.results.EstimateSamples` the caller computed,
:func:`plot_exact_totals` an :class:`~bimanual.results.ExactComparison`;
each returns a :class:`matplotlib.figure.Figure`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..results import EstimateSamples, ExactComparison

__all__ = ["plot_estimate_quality", "plot_exact_totals"]

_COLOURS = {"weak-coordination": "#1f77b4", "strong-coordination": "#d62728",
            "low-asymmetry": "#2ca02c", "high-asymmetry": "#9467bd",
            "low-centering": "#ff7f0e", "high-centering": "#8c564b",
            "strong, ε_c = ε": "#111111"}


def plot_estimate_quality(along: EstimateSamples, scenario: str, spread: EstimateSamples,
                          *, floor: float = 1e-6, title: str | None = None) -> Figure:
    """Two panels. Left: along the shipped ``scenario`` rally, per planning collision, the
    charge ``\\hat q^2`` of eq. (20), the opposing paddle's one-dimensional optimum ``J1`` and
    its tracking optimum ``J*`` for the flight that follows (attention, dimensionless; values
    below ``floor`` drawn on the floor line). Right: ``\\hat q^2`` against ``J*`` over the
    random starts ``spread``, one colour per scenario, with the line of equality."""
    fig = Figure(figsize=(11, 4.3))
    ax1, ax2 = fig.subplots(1, 2)
    m = along.scenario == scenario
    a = along.select(m)
    order = np.argsort(a.collision)
    for values, label, style in ((a.estimate, "charge $\\hat q^2$ (eq. 20)", "o-"),
                                 (a.one_dimensional, "$J_1$: 1-D optimum, next flight", "s--"),
                                 (a.tracking_optimum, "$J^*$: tracking optimum, next flight",
                                  "^-")):
        ax1.plot(a.collision[order], np.maximum(values[order], floor), style, ms=4,
                 label=label)
    ax1.set_yscale("log")
    ax1.axhline(floor, color="0.6", lw=0.8, ls=":")
    ax1.set_xlabel("planning collision i")
    ax1.set_ylabel(f"attention of the next hit (floor {floor:g})")
    ax1.set_title(f"along the shipped {scenario} rally")
    ax1.legend(fontsize=8)
    ok = (spread.status == 0) & (spread.status_1d == 0)
    s = spread.select(ok)
    lo = floor
    hi = max(float(np.max(s.estimate, initial=1.0)), float(np.max(s.tracking_optimum,
                                                                   initial=1.0)))
    for name in sorted(set(s.scenario.tolist())):
        mm = s.scenario == name
        ax2.scatter(np.maximum(s.tracking_optimum[mm], lo), np.maximum(s.estimate[mm], lo),
                    s=4, alpha=0.35, color=_COLOURS.get(name),
                    label=name.replace("ε_c", "ε$_c$"), rasterized=True)  # subscript, not "_c"
    ax2.plot([lo, hi], [lo, hi], color="k", lw=0.8, label="$\\hat q^2 = J^*$")
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel(f"$J^*$: opposing paddle's tracking optimum (floor {lo:g})")
    ax2.set_ylabel("$\\hat q^2$ charged by the plan")
    ax2.set_title(f"random starts ({len(s):,} hits; free hits on the floor lines)")
    ax2.legend(fontsize=7, markerscale=3, loc="lower right")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


_READING_COLOURS = {"clamped": "#4c72b0", "signed": "#dd8452", "constrained": "#55a868",
                    "exact": "#c44e52"}


def _short(name: str) -> str:
    """Two-line tick label of a scenario name."""
    words = {"no-coordination": "none", "weak-coordination": "weak",
             "strong-coordination": "strong", "strong, ε_c = ε": "strong,\nε$_c$ = ε"}
    if name in words:
        return words[name]
    a, _, b = name.partition("-")
    return f"{a}\n{ {'asymmetry': 'asym.'}.get(b, b)}" if b else a


def plot_exact_totals(cmp: ExactComparison, *, title: str | None = None) -> Figure:
    """Two panels of grouped bars, one group per shipped scenario (and strong coordination
    with ``ε_c = ε``) and one bar per reading of the estimate: attention (left) and control
    (right) summed over the first ``cmp.first`` collisions, both hands (Table II's
    quantities), log scale. A rally that ended before ``cmp.collisions`` is hatched."""
    from matplotlib.patches import Patch

    names = list(dict.fromkeys(r["scenario"] for r in cmp.rows))
    ests = list(dict.fromkeys(r["estimate"] for r in cmp.rows))
    by = {(r["scenario"], r["estimate"]): r for r in cmp.rows}
    fig = Figure(figsize=(12.5, 4.8))
    axes = fig.subplots(1, 2)
    width = 0.8 / max(len(ests), 1)
    x = np.arange(len(names))
    for ax, key in zip(axes, ("attention", "control"), strict=True):
        for j, e in enumerate(ests):
            vals = np.array([max(by[(n, e)][key], 1e-6) for n in names])
            bars = ax.bar(x + (j - (len(ests) - 1) / 2) * width, vals, width,
                          color=_READING_COLOURS.get(e), edgecolor="white", linewidth=0.4)
            for b, n in zip(bars, names, strict=True):
                if by[(n, e)]["ended"] != "completed":
                    b.set_hatch("//")
        ax.set_yscale("log")
        ax.set_xticks(x)
        ax.set_xticklabels([_short(n) for n in names], fontsize=8)
        ax.set_ylabel(f"{key} cost, collisions 1-{cmp.first}, both hands")
        ax.set_title(f"{key} (Table II's sums)")
        ax.grid(axis="y", which="major", color="0.9")
        ax.set_axisbelow(True)
    handles = [Patch(color=_READING_COLOURS.get(e), label=e) for e in ests]
    handles.append(Patch(facecolor="white", edgecolor="0.3", hatch="//",
                         label=f"ended before collision {cmp.collisions}"))
    axes[0].legend(handles=handles, fontsize=8, title="estimate", title_fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
