r"""Juggling figures (docs/juggling.md): the animation of a juggling rally and the study's
figure of how attention is divided between the balls. Presentation only: they take results
and write files or return figures; they never simulate.

Animation, top panel: the court from above, the left paddle at ``x = 0`` and the right one at
``x = 1``, each a bar of length ``2 ε`` centred on its position; every ball in its own
colour. Bottom panel: the attention ``q_j[t]`` each paddle pays each ball at the current
step (one bar per ball and paddle).
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.figure import Figure

from .._safeio import atomic_path

__all__ = ["animate_juggling", "division_figure"]

_BALL_COLORS = ("#222222", "#009e73", "#cc79a7", "#e69f00", "#56b4e9")
_SIDE_COLORS = ("#0072b2", "#d55e00")


def animate_juggling(result, path: str | os.PathLike, fps: int = 12, dpi: int = 80) -> None:
    """Write a GIF of a :class:`~bimanual.rally.juggling.JugglingResult` (module docstring),
    one frame per step."""
    tr = result.trajectory
    cfg = result.config
    eps = cfg.rally.margin
    k = cfg.balls
    steps = len(tr["t"])
    ys = np.vstack([tr["ball_y"], tr["left"][None], tr["right"][None]])
    lo, hi = np.nanmin(ys), np.nanmax(ys)
    pad = max(0.1 * (hi - lo), 5 * eps, 1e-3)
    att_max = max(float(np.nanmax(tr["attention"], initial=0.0)), 1e-12)
    fig = Figure(figsize=(6.4, 5.6))
    ax, bx = fig.subplots(2, 1, gridspec_kw={"height_ratios": [3, 1.3]})
    fig.subplots_adjust(hspace=0.35, left=0.12, right=0.97, top=0.92, bottom=0.09)
    ax.set_xlim(-0.08, 1.08)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlabel("court (fraction, left paddle at 0)")
    ax.set_ylabel("vertical position (m)")
    paddles = [ax.plot([], [], lw=6, color=c, solid_capstyle="butt")[0] for c in _SIDE_COLORS]
    balls = [ax.plot([], [], "o", ms=8, color=_BALL_COLORS[j], label=f"ball {j}")[0]
             for j in range(k)]
    ax.legend(loc="upper center", ncol=min(k, 5), fontsize="small", frameon=False)
    title = ax.set_title("")
    width = 0.8 / (2 * k)
    xs = np.arange(2)
    bars = [bx.bar(xs + (j - (k - 1) / 2) * width, [0, 0], width, color=_BALL_COLORS[j])
            for j in range(k)]
    bx.set_xticks(xs, ["left paddle", "right paddle"])
    bx.set_ylim(0, 1.05 * att_max)
    bx.set_ylabel("attention q_j[t]")
    writer = PillowWriter(fps=fps)
    with atomic_path(path) as tmp, writer.saving(fig, os.fspath(tmp), dpi):
        for i in range(steps):
            for s, name in enumerate(("left", "right")):
                x = 0.0 if s == 0 else 1.0
                p = tr[name][i]
                paddles[s].set_data([x, x], [p - eps, p + eps])
            for j in range(k):
                balls[j].set_data([tr["ball_x"][j, i]], [tr["ball_y"][j, i]])
                for s in range(2):
                    bars[j][s].set_height(tr["attention"][s, j, i])
            title.set_text(f"{cfg.name}: step {int(tr['t'][i])} of {steps} ({result.ended})")
            writer.grab_frame()


def division_figure(study: dict, title: str | None = None) -> Figure:
    """The study's figure (:func:`bimanual.studies.juggling.juggling_study`): one panel per
    ``K``, the mean attention ``q_j[t]`` a plan puts on each ball by plan step, by the
    ball's rank in the plan (0: the ball hit next), over the plans of two or more balls; the
    legend gives each rank's mean share of the plan's attention."""
    ks = sorted(int(k) for k in study["profiles"])
    fig = Figure(figsize=(3.0 * len(ks), 3.0))
    axes = np.atleast_1d(fig.subplots(1, len(ks), sharey=False))
    for ax, k in zip(axes, ks, strict=True):
        prof, share = study["profiles"][k], study["division"][k]
        for rank, q in enumerate(prof):
            if q is None:
                continue
            t = np.arange(2, len(q) + 2)
            label = f"rank {rank}" + (f" ({share[rank]:.0%})" if share[rank] is not None
                                      else "")
            ax.plot(t, q, marker="o", ms=3, color=_BALL_COLORS[rank], label=label)
        ax.set_title(f"K = {k}")
        ax.set_xlabel("plan step t")
        ax.legend(fontsize="x-small", frameon=False)
    axes[0].set_ylabel("mean attention q_j[t]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
