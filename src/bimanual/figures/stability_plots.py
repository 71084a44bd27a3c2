r"""Figures of the stability analysis (:mod:`bimanual.studies.stability`).

Presentation only: the caller runs :func:`~bimanual.studies.stability.analyze` and
:func:`~bimanual.studies.stability.basin`; nothing here simulates.

* :func:`plot_stability` -- left: the eigenvalues of the return map (two collisions) in the
  complex plane with the unit circle (tangent directions hollow, transverse filled) and the
  transverse spectrum along the rally's approach; right: the basin of attraction over the
  initial ball velocity (m/step) × ball position (m), coloured by the outcome after a fixed
  number of collisions (fails / settles / still approaching / keeps attending), with the
  scenario's own start marked.
* :func:`basin_grid` -- the default axes of the basin around a scenario's start.
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from ..rally.simulator import RallyConfig
from .plotting import save_figure

__all__ = ["plot_stability", "basin_grid", "OUTCOME_LABELS"]

#: outcome codes of :func:`bimanual.studies.stability.basin`
OUTCOME_LABELS = ("fails (miss or out of reach)",
                  "settles (mean attention of the last 10 hits < 0.01)",
                  "survives, keeps attending",
                  "still approaching (last 10 hits < 0.9 × the 10 before)")
_COLORS = ("#d55e00", "#009e73", "#f0e442", "#56b4e9")


def basin_grid(config: RallyConfig, points: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """Initial ball velocities (m/step) and positions (m) of the basin figure: velocities
    ``±max(1, 2|v_0|)`` m/step and positions ``y_0 ± 2`` m around the scenario's start
    (over 40–60 collisions the coordinated scenarios survive far beyond the shipped start;
    the boundary that shows is between settling and still attending)."""
    v0, y0 = float(config.ball_velocity), float(config.ball_position)
    half_v = max(1.0, 2 * abs(v0))
    return np.linspace(-half_v, half_v, points), np.linspace(y0 - 2.0, y0 + 2.0, points)


def plot_stability(result, basin: dict, path: str | os.PathLike | None = None) -> Figure:
    """The eigenvalues and the basin of one scenario (see the module docstring).

    Parameters
    ----------
    result : StabilityResult
    basin : dict
        From :func:`~bimanual.studies.stability.basin`.
    path : path, optional
        Where to save the figure (PNG).
    """
    d = result.to_dict()
    fig = Figure(figsize=(11, 4.6))
    ax_e, ax_a, ax_b = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1, 1, 1.25]})
    th = np.linspace(0, 2 * np.pi, 200)
    ax_e.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8)
    for e in d["directions"]:
        re_, im = e["eigenvalue"]
        tangent = e["kind"] in ("drift", "settled-set tangent")
        # tangent: a larger ring on top, so a transverse eigenvalue near 1 does not hide it
        ax_e.plot(re_, im, "o", ms=13 if tangent else 7, mfc="none" if tangent else "#0072b2",
                  mec="#d55e00" if tangent else "#0072b2", mew=1.5 if tangent else 1.0,
                  zorder=3 if tangent else 2)
    ax_e.set_aspect("equal")
    lim = max(1.15, 1.1 * max((abs(complex(*e["eigenvalue"])) for e in d["directions"]),
                              default=1.0))
    ax_e.set_xlim(-lim, lim)
    ax_e.set_ylim(-lim, lim)
    ax_e.axhline(0, color="0.85", lw=0.6)
    ax_e.axvline(0, color="0.85", lw=0.6)
    ax_e.set_title(f"{result.scenario}: return-map eigenvalues\n"
                   f"(collision {result.linearised_at}; ρ = {result.spectral_radius:.4g}, "
                   f"{result.verdict})", fontsize=9)
    ax_e.set_xlabel("Re λ")
    ax_e.set_ylabel("Im λ")
    ax_e.legend(handles=[
        ax_e.plot([], [], "o", mfc="#0072b2", mec="#0072b2")[0],
        ax_e.plot([], [], "o", ms=9, mfc="none", mec="#d55e00", mew=1.5)[0]],
        labels=["transverse", "tangent (drift / settled set)"], fontsize=7, loc="lower left")
    ap = d["approach"]
    if ap:
        k = [a["collision"] for a in ap]
        ax_a.plot(k, [a["spectral_radius"] for a in ap], "o-", color="#0072b2", ms=4,
                  label="transverse ρ")
        osc = [(a["collision"], np.hypot(*a["oscillation"])) for a in ap if a["oscillation"]]
        if osc:
            ax_a.plot(*zip(*osc, strict=True), "x", color="#cc79a7", ms=7,
                      label="complex pair |λ|")
        dead = [a["collision"] for a in ap if a["in_dead_band"]]
        if dead:
            ax_a.plot(dead, [1.0] * len(dead), "s", mfc="none", mec="#009e73", ms=7,
                      label="dead band")
        ax_a.axhline(1.0, color="0.6", lw=0.8)
        ax_a.legend(fontsize=7)
    ax_a.set_xlabel("collision")
    ax_a.set_ylabel("spectral radius per return map")
    ax_a.set_title("along the rally's approach", fontsize=9)
    vs, ys = basin["velocities"], basin["positions"]
    ax_b.pcolormesh(ys, vs, basin["outcome"], cmap=ListedColormap(_COLORS), vmin=-0.5,
                    vmax=len(_COLORS) - 0.5, shading="nearest")
    ax_b.plot(float(basin.get("start_position", np.nan)),
              float(basin.get("start_velocity", np.nan)), "k*", ms=12)
    ax_b.set_xlabel("initial ball position (m)")
    ax_b.set_ylabel("initial ball velocity (m/step)")
    ax_b.set_title(f"basin after {basin['collisions']} collisions (★ = scenario start)",
                   fontsize=9)
    ax_b.legend(handles=[Patch(color=_COLORS[i], label=OUTCOME_LABELS[i]) for i in (0, 1, 3, 2)],
                fontsize=7,
                loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1, frameon=False)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig
