r"""Rally animation (paper §V-C; the paper links animations of each case of Fig. 6).

Presentation only: :func:`animate_rally` takes a simulated :class:`~bimanual.rally.simulator.RallyResult`
and writes a GIF; it never simulates.

Top panel: the court seen from above, left paddle on its rail at ``x = 0`` and right paddle at
``x = 1`` (horizontal axis = fraction of the court the ball has covered), each drawn as a bar
of length ``2 * margin`` (the hit tolerance ``ε``) centred on its position; the ball with a
short fading trail. The vertical range follows the action flight by flight (smoothed), so a
ball that drifts far away -- as without coordination -- stays in view.

Bottom panel: the receiving paddle's attention :math:`q_p[t]` for each step ``t = 1..N`` of
the current flight, bars appearing as the flight proceeds (``q_p[1] = 0``: the first step is
the one right after the previous collision).

Coupled actuators (``coupling_strength != 0``, docs/coupling.md): a third panel shows both
paddles' own inputs ``u_L[t]``, ``u_R[t]`` of the joint plan side by side (the idle one is 0
when it is passive: it moves only by the drag).
"""

from __future__ import annotations

import math
import os
import textwrap

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from PIL import Image

from .._progress import Progress
from .._safeio import atomic_path
from ..rally.simulator import RallyResult

__all__ = ["animate_rally"]

_SIDE_COLORS = {"left": "#0072b2", "right": "#d55e00"}
_BALL_COLOR = "#222222"
_TRAIL = 6  # number of past ball positions drawn, fading out


class _BufferPillowWriter(PillowWriter):
    """:class:`PillowWriter` that grabs the canvas as already drawn and palettises it.

    The stock writer re-renders the whole figure per frame (``savefig``) and leaves Pillow to
    median-cut quantise every frame when writing; here the blitted canvas buffer is taken as
    is and reduced to 64 colours by fast octree, plenty for flat plots.
    """

    def grab_frame(self, **savefig_kwargs):
        frame = Image.frombuffer("RGBA", self.fig.canvas.get_width_height(),
                                 self.fig.canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
        self._frames.append(frame.convert("RGB").quantize(
            colors=64, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE))


def _flight_limits(traj: dict[str, np.ndarray], horizon: int, margin: float) -> np.ndarray:
    """Vertical limits (lo, hi) per flight covering its ball and paddle positions."""
    n_steps = len(traj["t"])
    stacked = np.vstack([traj["ball_y"], traj["left"], traj["right"]])
    out = []
    for start in range(0, n_steps, horizon):
        # include the previous step so the bounce that starts the flight stays in view
        sl = slice(max(start - 1, 0), start + horizon)
        lo, hi = float(np.min(stacked[:, sl])), float(np.max(stacked[:, sl]))
        half = max(0.5 * (hi - lo) * 1.25, 6 * margin)
        mid = 0.5 * (hi + lo)
        out.append((mid - half, mid + half))
    return np.array(out)


def _step_axes(ax, steps: np.ndarray, xlabel: str, ylabel: str) -> None:
    """The axes of a bar chart over the steps ``1..N`` of a flight."""
    ax.set_xlim(0.4, steps[-1] + 0.6)
    ax.set_xticks(steps)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(axis="y", alpha=0.25)


def animate_rally(result: RallyResult, path: str | os.PathLike, fps: int = 20,
                  max_collisions: int | None = None, dpi: int = 80,
                  progress: Progress | None = None) -> str:
    r"""Write a GIF of a rally: paddles, ball and the receiving paddle's attention per step.

    Parameters
    ----------
    result : RallyResult
        A simulated rally (its ``trajectory`` is drawn, one frame per step).
    path : str or os.PathLike
        Output file, normally ``*.gif``.
    fps : int
        Frames per second of the GIF.
    max_collisions : int, optional
        Animate only the first ``max_collisions`` flights.
    dpi : int
        Resolution of the frames (the figure is 6.4 x 5.2 in).
    progress : callable, optional
        ``progress(frames_done, frames_total, "frames")`` (:mod:`bimanual._progress`),
        called once per flight and at the end.

    Returns
    -------
    str
        ``path``.

    Raises
    ------
    ValueError
        If the rally has no executed flight, or ``fps`` / ``max_collisions`` is < 1.

    Notes
    -----
    Each flight has ``N = config.horizon`` steps, so 40 collisions give ``40 N`` frames. The
    title shows the scenario, the collision index ``i``, the receiving side and its attention
    cost :math:`\mathbf q[i]_p^\top \mathbf q[i]_p`; the final frame states how the rally ended.
    """
    if fps < 1:
        raise ValueError(f"animate_rally: fps must be >= 1, got {fps}")
    if max_collisions is not None and max_collisions < 1:
        raise ValueError(f"animate_rally: max_collisions must be >= 1, got {max_collisions}")
    cfg = result.config
    n = int(cfg.horizon)
    traj = {k: np.asarray(v, dtype=float) for k, v in result.trajectory.items()}
    n_flights = len(traj["t"]) // n
    if max_collisions is not None:
        n_flights = min(n_flights, max_collisions)
    if n_flights < 1:
        raise ValueError(f"animate_rally: rally {cfg.name!r} has no executed flight to animate "
                         f"({result.ended}: {result.message})")
    n_frames = n_flights * n
    traj = {k: v[:n_frames] for k, v in traj.items()}
    records = result.collisions
    lims = _flight_limits(traj, n, cfg.margin)
    # bar-chart limits per flight: the flight's largest q_p[t]
    att = traj["attention"].reshape(n_flights, n)
    att_top = np.maximum(att.max(axis=1), 1e-3) * 1.18
    coupled = getattr(cfg, "coupling_strength", 0.0) != 0.0 and "left_input" in traj

    if coupled:
        fig = Figure(figsize=(6.4, 6.6))
        ax, ax_att, ax_u = fig.subplots(3, 1, height_ratios=(2.3, 1, 1))
        fig.subplots_adjust(left=0.13, right=0.97, top=0.9, bottom=0.07, hspace=0.55)
    else:
        fig = Figure(figsize=(6.4, 5.2))
        ax, ax_att = fig.subplots(2, 1, height_ratios=(2.3, 1))
        fig.subplots_adjust(left=0.13, right=0.97, top=0.88, bottom=0.09, hspace=0.42)

    ax.set_xlim(-0.08, 1.08)
    ax.set_xlabel("court position (fraction; 0 = left paddle, 1 = right paddle)", fontsize=8)
    ax.set_ylabel("vertical position (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.25)
    ax.yaxis.set_major_locator(MaxNLocator(5))
    ax.set_xticks([0.0, 0.25, 0.5, 0.75, 1.0])
    for x, side in ((0.0, "left"), (1.0, "right")):
        ax.axvline(x, color=_SIDE_COLORS[side], alpha=0.25, linewidth=1)  # the rails
    paddles = {side: ax.plot([], [], color=_SIDE_COLORS[side], linewidth=6,
                             solid_capstyle="butt", label=f"{side} paddle (length 2ε)")[0]
               for side in ("left", "right")}
    # centre ticks keep a paddle visible when 2ε is tiny compared with the vertical range
    centres = {side: ax.plot([], [], marker=">" if side == "left" else "<", markersize=6,
                             color=_SIDE_COLORS[side], linestyle="none")[0]
               for side in ("left", "right")}
    trail_rgba = np.array([to_rgba(_BALL_COLOR, a) for a in np.linspace(0.08, 0.45, _TRAIL)])
    trail_sizes = np.linspace(8, 30, _TRAIL)
    trail = ax.scatter(np.empty(0), np.empty(0), s=10, zorder=3)
    ball = ax.plot([], [], "o", color=_BALL_COLOR, markersize=7, zorder=4, label="ball")[0]
    ax.legend(loc="upper center", fontsize=7, ncol=3, framealpha=0.85)
    end_text = ax.text(0.5, 0.5, "", transform=ax.transAxes, ha="center", va="center",
                       fontsize=9, color="#b00020",
                       bbox=dict(boxstyle="round", fc="white", ec="#b00020", alpha=0.9))
    end_text.set_visible(False)

    steps = np.arange(1, n + 1)
    bars = ax_att.bar(steps, np.zeros(n), color=_SIDE_COLORS["right"], width=0.7)
    _step_axes(ax_att, steps, "step t of the current flight (collision at t = N)",
               "attention $q_p[t]$\n(dimensionless)")
    ax_att.yaxis.set_major_locator(MaxNLocator(4))
    title = fig.suptitle("", fontsize=10)
    u_bars: dict = {}
    if coupled:  # both inputs of the joint plan, per flight
        inputs = {side: traj[f"{side}_input"].reshape(n_flights, n) for side in ("left",
                                                                                  "right")}
        u_top = np.maximum(np.maximum(np.abs(inputs["left"]), np.abs(inputs["right"]))
                           .max(axis=1), 1e-6) * 1.18
        for off, side in ((-0.18, "left"), (0.18, "right")):
            u_bars[side] = ax_u.bar(steps + off, np.zeros(n), width=0.36,
                                    color=_SIDE_COLORS[side], label=f"{side} input")
        ax_u.axhline(0.0, color="#888888", linewidth=0.6)
        _step_axes(ax_u, steps, "step t of the current flight", "own input $u[t]$\n(m/step$^2$)")
        ax_u.legend(loc="upper left", fontsize=7, ncol=2, framealpha=0.85)
        ax_u.set_title(f"both inputs of the joint plan (coupling κ = {cfg.coupling_strength:g}, "
                       f"idle paddle {cfg.coupling_idle})", fontsize=8)

    end_note = None
    end_note = None
    if result.ended != "completed" and n_flights >= len(records) - 1:
        end_note = f"rally ended: {result.ended}\n{textwrap.shorten(result.message, 60)}"
    dynamic = [*paddles.values(), *centres.values(), trail, ball, *bars, end_text,
               *(b for side in u_bars.values() for b in side)]
    for artist in dynamic:
        artist.set_animated(True)

    def draw_background(flight: int) -> None:
        """Axes, ticks and titles, which change once per flight."""
        rec = records[flight]
        side = rec.side
        ax.set_ylim(*lims[flight])
        ax_att.set_ylim(0.0, att_top[flight])
        if coupled:
            ax_u.set_ylim(-u_top[flight], 1.5 * u_top[flight])  # headroom: the legend
        ax_att.set_title(f"{side} paddle's attention in flight {rec.index}", fontsize=8,
                         color=_SIDE_COLORS[side])
        cost = rec.attention_cost
        cost_s = f"{cost:.3g}" if math.isfinite(cost) else "n/a"
        title.set_text(f"{cfg.name}: collision i = {rec.index}/{len(records)} ({side}), "
                       r"$\mathbf{q}_p^\top\mathbf{q}_p$ = " + cost_s)
        canvas.draw()

    def draw(k: int) -> None:
        """The moving artists of frame ``k`` (step ``k % N`` of flight ``k // N``)."""
        flight, step = divmod(k, n)
        side = records[flight].side
        for s, line in paddles.items():
            y = traj[s][k]
            x = 0.0 if s == "left" else 1.0
            line.set_data([x, x], [y - cfg.margin, y + cfg.margin])
            # receiving paddle opaque, coasting paddle faded
            line.set_alpha(1.0 if s == side else 0.45)
            centres[s].set_data([x], [y])
            centres[s].set_alpha(1.0 if s == side else 0.45)
        ball.set_data([traj["ball_x"][k]], [traj["ball_y"][k]])
        start = max(0, k - _TRAIL)
        m = k - start
        trail.set_offsets(np.column_stack([traj["ball_x"][start:k], traj["ball_y"][start:k]]))
        trail.set_facecolors(trail_rgba[_TRAIL - m:] if m else "none")
        trail.set_edgecolors("none")
        trail.set_sizes(trail_sizes[_TRAIL - m:] if m else [0.0])
        for t, bar in enumerate(bars):
            bar.set_height(att[flight, t] if t <= step else 0.0)
            bar.set_color(_SIDE_COLORS[side])
        for s_, side_bars in u_bars.items():
            for t, bar in enumerate(side_bars):
                bar.set_height(inputs[s_][flight, t] if t <= step else 0.0)
        end_text.set_visible(bool(end_note) and k == n_frames - 1)
        if end_note:
            end_text.set_text(end_note)

    # Blitting: the static part is rendered once per flight, each frame only redraws the
    # moving artists onto it (a full redraw per frame made a 40-collision GIF take ~1 min).
    fig.set_dpi(dpi)
    canvas = FigureCanvasAgg(fig)
    writer = _BufferPillowWriter(fps=fps)
    path = os.fspath(path)
    # written to a temporary file next to `path`, then renamed onto it (atomic; a symbolic
    # link at `path` is replaced, never written through)
    with atomic_path(path) as tmp, writer.saving(fig, os.fspath(tmp), dpi):
        background = None
        for k in range(n_frames):
            if k % n == 0:
                if progress is not None:
                    progress(k, n_frames, "frames")
                draw_background(k // n)
                background = canvas.copy_from_bbox(fig.bbox)
            canvas.restore_region(background)
            draw(k)
            for artist in dynamic:
                artist.axes.draw_artist(artist) if artist.axes else fig.draw_artist(artist)
            writer.grab_frame()
    if progress is not None:
        progress(n_frames, n_frames, "frames")
    return path
