r"""Figures of the calibration study (``docs/calibration.md``; the report of
``bimanual reproduce``).

Presentation only: each function takes the tables of
:mod:`bimanual.studies.calibration_report` and returns a :class:`matplotlib.figure.Figure`.

* :func:`plot_tradeoff` — the best Table II error (mean ``|ln(ours / paper)|``) against the
  workspace half-width ``L``, one line per reading, with the targets 0.25 and 0.15.
* :func:`plot_profiles` — one panel per fitted parameter: the objective along it with the
  others refitted and with the others fixed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_tradeoff", "plot_profiles"]

#: objective values at or above this are infeasible candidates (the calibration's
#: :data:`bimanual.studies.calibrate.INFEASIBLE`)
_INFEASIBLE = 100.0


def plot_tradeoff(rows: Sequence[Mapping], targets: Sequence[float] = (0.25, 0.15),
                  title: str = "") -> Figure:
    """Best mean |ln| against the workspace half-width, per reading.

    ``rows``: dicts with ``reading``, ``limit`` (m), ``mean_abs_ln_error``, ``feasible`` (the
    best fit of each reading at each width, drawn as markers; infeasible ones hollow) and
    ``envelope`` (the best feasible value found at that width or below, the line).
    """
    fig = Figure(figsize=(7.2, 4.4))
    ax = fig.add_subplot()
    readings = list(dict.fromkeys(r["reading"] for r in rows))
    markers = "osD^v<>ph*"
    for i, name in enumerate(readings):
        pts = sorted((r for r in rows if r["reading"] == name), key=lambda r: r["limit"])
        x = np.array([r["limit"] for r in pts])
        y = np.array([r["mean_abs_ln_error"] for r in pts])
        env = np.array([r.get("envelope", r["mean_abs_ln_error"]) for r in pts])
        ok = np.array([bool(r["feasible"]) for r in pts])
        (line,) = ax.plot(x, env, "-", linewidth=1.2, label=name)
        ax.plot(x, y, linestyle="none", marker=markers[i % len(markers)], markersize=5,
                color=line.get_color())
        if (~ok).any():
            ax.plot(x[~ok], y[~ok], linestyle="none", marker=markers[i % len(markers)],
                    markersize=9, markerfacecolor="none", color=line.get_color())
    for t, style in zip(targets, (":", "--"), strict=False):
        ax.axhline(t, color="0.35", linestyle=style, linewidth=1.0)
        ax.annotate(f"target {t:g}", xy=(0.0, t), xycoords=("axes fraction", "data"),
                    xytext=(3, 2), textcoords="offset points", fontsize=7, color="0.3")
    ax.set_yscale("log")
    ax.set_xlabel("workspace half-width L (m)")
    ax.set_ylabel("best mean |ln(ours / paper)| of Table II")
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def plot_profiles(refitted: Mapping[str, Mapping], fixed: Mapping[str, Mapping],
                  best: Mapping[str, float], logs: Mapping[str, bool],
                  title: str = "") -> Figure:
    """One panel per parameter: the objective with the others refitted (``refitted[name] =
    {"values", "objective"}``) and fixed (``fixed``, same keys); ``best`` marks the fit,
    ``logs`` says which parameters are searched in log10. Infeasible values are drawn at the
    top of the panel as crosses."""
    names = list(refitted) or list(fixed)
    cols = 4
    rows = (len(names) + cols - 1) // cols
    fig = Figure(figsize=(2.6 * cols, 2.2 * rows + 0.5))
    for k, name in enumerate(names):
        ax = fig.add_subplot(rows, cols, k + 1)
        feasible_top = 0.0
        for data, style, label in ((fixed.get(name), "--", "others fixed"),
                                   (refitted.get(name), "-", "others refitted")):
            if not data:
                continue
            x = np.asarray(data["values"], dtype=float)
            y = np.asarray(data["objective"], dtype=float)
            ok = y < _INFEASIBLE
            if ok.any():
                feasible_top = max(feasible_top, float(y[ok].max()))
            ax.plot(x[ok], y[ok], style, marker="." if style == "--" else "o", markersize=3,
                    linewidth=1.0, label=label)
        top = feasible_top * 1.15 if feasible_top > 0 else 1.0
        for data in (fixed.get(name), refitted.get(name)):
            if data:
                x = np.asarray(data["values"], dtype=float)
                y = np.asarray(data["objective"], dtype=float)
                bad = y >= _INFEASIBLE
                ax.plot(x[bad], np.full(bad.sum(), top), "x", color="0.4", markersize=4)
        ax.axvline(best[name], color="0.3", linewidth=0.8, linestyle=":")
        if logs.get(name):
            ax.set_xscale("log")
        ax.set_ylim(bottom=0.0, top=top * 1.05)
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=6)
        if k == 0:
            ax.legend(fontsize=6, loc="upper right", frameon=False)
    fig.supylabel("mean |ln(ours / paper)| (x: infeasible)", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig
