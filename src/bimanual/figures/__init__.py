"""Figures and animations of results (matplotlib); presentation only, nothing here solves.

* :func:`plot_rally` — one rally: attention, control and ``Δx_p`` per collision, both hands.
* :func:`plot_rally_overview` — Fig. 6 for any set of rallies; :func:`plot_zoom` — Figs. 7, 8.
* :func:`plot_feasible_region`, :func:`plot_attention_distribution` — Figs. 4 and 5.
* :func:`plot_heatmaps` — a sweep's table; :func:`plot_stability` — the collision map;
  :func:`plot_estimate_quality`, :func:`plot_exact_totals` — the estimate (20).
* :func:`animate_rally` — a GIF of a rally; :func:`save_figure` — write a figure.

Each returns a :class:`matplotlib.figure.Figure` (or writes a file). The modules are imported
on first use, so ``import bimanual.figures`` does not import matplotlib.
"""

from __future__ import annotations

from .._lazy import lazy_names

#: public name -> the module that defines it
_WHERE = {
    "plot_rally": "rally_plots",
    "plot_rally_overview": "rally_plots",
    "plot_zoom": "rally_plots",
    "plot_feasible_region": "plotting",
    "plot_attention_distribution": "plotting",
    "save_figure": "plotting",
    "plot_heatmaps": "sweep_plots",
    "plot_stability": "stability_plots",
    "plot_estimate_quality": "estimate_plots",
    "plot_exact_totals": "estimate_plots",
    "animate_rally": "animation",
    "plot_coupling_totals": "coupling_plots",
    "plot_coupling_survival": "coupling_plots",
    "plot_coupling_handedness": "coupling_plots",
    "plot_coupling_stability": "coupling_plots",
}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = lazy_names(__name__, _WHERE)
