r"""Frames of :class:`~bimanual.envs.PongEnv` (``render_mode="rgb_array"`` and ``"human"``).

A frame is drawn with Pillow straight into an ``(H, W, 3)`` uint8 array, without a display:
the court seen from above with the left paddle at ``ball_x = 0`` and the right one at
``ball_x = 1`` (vertical axis: the vertical positions in m), each paddle as its hit window
``x_p ± ε``, the ball, its predicted straight path to the receiving paddle (eq. 5), the
ball's path in the current flight (attention mode: the last flight) shaded by the attention
``q_p[t]`` paid at each step, and below the court a bar chart of the flight's attention
``q_p[2..N]`` and ``q_v[N]`` (attention mode) or of both inputs ``u[t]`` (control mode).

The vertical scale is fixed at reset to the initial positions and only widens when something
leaves it, so that a recorded video does not jump. ``"human"`` shows the frames in a
matplotlib window; where matplotlib has no interactive backend (no display) it
shows nothing (logged once on the ``bimanual.envs`` logger, :mod:`bimanual._log`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .._log import get_logger

__all__ = ["Renderer", "FRAME_SIZE"]

#: (width, height) of a frame in pixels
FRAME_SIZE = (640, 400)

_BACKGROUND = (248, 247, 242)
_COURT = (232, 236, 228)
_INK = (40, 40, 40)
_GRID = (200, 204, 196)
_SIDE_COLOURS = {"left": (31, 119, 180), "right": (230, 115, 0)}
_VELOCITY_COLOUR = (120, 80, 170)
_MISS = (200, 30, 30)


def _font(size: int) -> ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # pragma: no cover - Pillow < 10.1 has one bitmap size
        return ImageFont.load_default()


def _attention_colour(q: float, scale: float) -> tuple[int, int, int]:
    """White (no attention) to red on a log scale of ``q / scale``."""
    if q <= 0 or scale <= 0:
        return (255, 255, 255)
    f = min(1.0, max(0.0, 1.0 + math.log10(max(q / scale, 1e-3)) / 3.0))
    return (255, int(255 - 205 * f), int(255 - 215 * f))


class Renderer:
    """Draws the frames of one :class:`PongEnv` (created by ``PongEnv.render``)."""

    def __init__(self, env: Any) -> None:  # a PongEnv (frames sit below pong: no import)
        self.env = env
        self.width, self.height = FRAME_SIZE
        self.court = (60, 44, self.width - 24, 282)  # x0, y0, x1, y1 of the court
        self.panel = (60, 304, self.width - 24, 384)
        self.font = _font(13)
        self.small = _font(11)
        self._view: tuple[float, float] | None = None
        self._input_scale = 0.0
        self._figure = None
        self._warned = False

    # ---------------------------------------------------------------- scale

    def _positions(self) -> list[float]:
        env = self.env
        ys = [env._ball_y, env._x["left"][1], env._x["right"][1]]
        if env._t < env.horizon:  # the ball where the receiving paddle meets it
            ys.append(env._ball_y + (env.horizon - env._t) * env._ball_v)
        ys.extend(env._trail["ball"])
        return ys

    def reset(self) -> None:
        """A new episode: the vertical scale is chosen afresh at the next frame."""
        self._view = None
        self._input_scale = 0.0

    def _update_view(self) -> tuple[float, float]:
        env = self.env
        ys = [y for y in self._positions() if math.isfinite(y)]
        lo, hi = min(ys), max(ys)
        if self._view is None:
            half = max(0.6 * (hi - lo), 12 * env.config.margin, 0.25)
            mid = 0.5 * (lo + hi)
            self._view = (mid - half, mid + half)
        v0, v1 = self._view
        if lo < v0 or hi > v1:  # widen (never narrow within an episode)
            pad = 0.1 * (max(hi, v1) - min(lo, v0))
            self._view = (min(lo - pad, v0), max(hi + pad, v1))
        return self._view

    def _py(self, y: float) -> float:
        v0, v1 = self._view  # type: ignore[misc]
        x0, y0, x1, y1 = self.court
        return y1 - (y - v0) / (v1 - v0) * (y1 - y0)

    def _px(self, frac: float) -> float:
        x0, _, x1, _ = self.court
        return x0 + frac * (x1 - x0)

    # ---------------------------------------------------------------- frame

    def frame(self) -> np.ndarray:
        """The current frame as an ``(H, W, 3)`` uint8 array."""
        self._update_view()
        img = Image.new("RGB", (self.width, self.height), _BACKGROUND)
        d = ImageDraw.Draw(img)
        x0, y0, x1, y1 = self.court
        d.rectangle(self.court, fill=_COURT, outline=_GRID)
        v0, v1 = self._view  # type: ignore[misc]
        for tick in _ticks(v0, v1):
            py = self._py(tick)
            d.line([(x0, py), (x1, py)], fill=_GRID)
            d.text((x0 - 6, py), f"{tick:g}", fill=_INK, font=self.small, anchor="rm")
        d.text((x0 - 6, y0 - 4), "y (m)", fill=_INK, font=self.small, anchor="rb")
        self._draw_ball_path(d)
        for side, frac in (("left", 0.0), ("right", 1.0)):
            self._draw_paddle(d, side, frac)
        self._draw_ball(d)
        self._draw_panel(d)
        self._draw_text(d)
        return np.asarray(img, dtype=np.uint8).copy()

    def _draw_paddle(self, d: ImageDraw.ImageDraw, side: str, frac: float) -> None:
        env = self.env
        p = env._x[side][1]
        eps = env.config.margin
        px = self._px(frac)
        top, bottom = self._py(p + eps), self._py(p - eps)
        if bottom - top < 6:  # at least 6 px tall
            mid = 0.5 * (top + bottom)
            top, bottom = mid - 3, mid + 3
        receiving = env._side == side
        colour = _SIDE_COLOURS[side]
        off = 1 if frac == 0.0 else -9  # inside the court, at its edge
        d.rectangle([px + off, top, px + off + 8, bottom], fill=colour,
                    outline=_INK if receiving else colour, width=2 if receiving else 1)

    def _draw_ball_path(self, d: ImageDraw.ImageDraw) -> None:
        env = self.env
        n = env.horizon
        trail_t, trail_y = env._trail["t"], env._trail["ball"]
        toward_right = env._side == "right"
        shown_side = env._side
        if env.action_mode == "attention" and env._t == 1 and env._hits > 0:
            # the frame after a flight: its path belongs to the paddle that just received
            shown_side = "left" if env._side == "right" else "right"
            toward_right = shown_side == "right"
        q = env._shown_attention
        scale = float(np.max(q[: n - 1])) if q.size else 0.0
        pts = []
        for t, y in zip(trail_t, trail_y, strict=False):
            frac = t / n if toward_right else 1.0 - t / n
            pts.append((self._px(frac), self._py(y), t))
        for (xa, ya, _), (xb, yb, _) in zip(pts, pts[1:], strict=False):
            d.line([(xa, ya), (xb, yb)], fill=_GRID, width=2)
        for x, y, t in pts:
            qt = float(q[t - 2]) if 2 <= t <= n and env.action_mode == "attention" else 0.0
            d.ellipse([x - 4, y - 4, x + 4, y + 4], fill=_attention_colour(qt, scale),
                      outline=_GRID)
        # the predicted straight path to the receiving paddle (eq. 5)
        if env._t < n:
            frac_now, _ = env._ball_x()
            frac_end = 1.0 if env._side == "right" else 0.0
            y_end = env._ball_y + (n - env._t) * env._ball_v
            _dashed(d, (self._px(frac_now), self._py(env._ball_y)),
                    (self._px(frac_end), self._py(y_end)), fill=_INK)

    def _draw_ball(self, d: ImageDraw.ImageDraw) -> None:
        env = self.env
        frac, _ = env._ball_x()
        x, y = self._px(frac), self._py(env._ball_y)
        d.ellipse([x - 7, y - 7, x + 7, y + 7], fill=(250, 250, 250), outline=_INK, width=2)

    def _draw_panel(self, d: ImageDraw.ImageDraw) -> None:
        env = self.env
        x0, y0, x1, y1 = self.panel
        n = env.horizon
        d.rectangle(self.panel, outline=_GRID)
        slot = (x1 - x0) / n
        if env.action_mode == "attention":
            q = env._shown_attention
            peak = float(np.max(q)) if q.size else 0.0
            scale = peak if peak > 0 else 1.0
            for j, val in enumerate(q):
                h = (y1 - y0 - 4) * float(val) / scale
                colour = _VELOCITY_COLOUR if j == n - 1 else (220, 60, 40)
                bx = x0 + j * slot
                d.rectangle([bx + 3, y1 - h, bx + slot - 3, y1], fill=colour)
                label = f"q_v[{n}]" if j == n - 1 else f"q_p[{j + 2}]"
                d.text((bx + slot / 2, y1 + 2), label, fill=_INK, font=self.small, anchor="mt")
            title = (f"attention of the last flight (max {peak:.3g})" if peak > 0 else
                     "attention of the last flight: none")
            d.text((x0, y0 - 2), title, fill=_INK, font=self.small, anchor="lb")
            return
        u = env._shown_inputs
        self._input_scale = max(self._input_scale, float(np.max(np.abs(u))))
        scale = self._input_scale if self._input_scale > 0 else 1.0
        mid = 0.5 * (y0 + y1)
        d.line([(x0, mid), (x1, mid)], fill=_GRID)
        for t in range(n):
            for k, side in enumerate(("left", "right")):
                h = 0.5 * (y1 - y0 - 4) * float(u[t, k]) / scale
                bx = x0 + t * slot + 3 + k * (slot - 6) / 2
                d.rectangle([bx, min(mid, mid - h), bx + (slot - 6) / 2 - 1, max(mid, mid - h)],
                            fill=_SIDE_COLOURS[side])
            d.text((x0 + t * slot + slot / 2, y1 + 2), f"t={t + 1}", fill=_INK,
                   font=self.small, anchor="mt")
        d.text((x0, y0 - 2), f"inputs u[t] of this flight, left / right (max |u| "
               f"{scale:.3g} m/step^2)", fill=_INK, font=self.small, anchor="lb")

    def _draw_text(self, d: ImageDraw.ImageDraw) -> None:
        env = self.env
        head = (f"{env.config.name}  ·  {env.action_mode} mode  ·  collision "
                f"{min(env._hits + 1, env.collisions)}/{env.collisions}  ·  hits {env._hits}"
                f"  ·  t = {env._t}/{env.horizon}")
        d.text((8, 8), head, fill=_INK, font=self.font)
        if env._done and env._hits < env.collisions:
            err = env._ball_y - env._x[env._side][1]
            d.text((self.width - 8, 8), f"MISS |E| = {abs(err):.3g} m", fill=_MISS,
                   font=self.font, anchor="ra")

    # ---------------------------------------------------------------- human

    def show(self, frame: np.ndarray) -> None:
        """Show ``frame`` in a matplotlib window (``render_mode="human"``)."""
        import matplotlib

        if not _interactive(matplotlib.get_backend()):
            if not self._warned:  # on the bimanual logger (silent unless configured)
                get_logger("envs").warning(
                    "render_mode='human': matplotlib has no interactive backend (%s; no "
                    "display?), nothing is shown", matplotlib.get_backend())
                self._warned = True
            return
        import matplotlib.pyplot as plt

        if self._figure is None or not plt.fignum_exists(self._figure[0].number):
            fig, ax = plt.subplots(figsize=(self.width / 100, self.height / 100), dpi=100)
            ax.set_axis_off()
            fig.subplots_adjust(0, 0, 1, 1)
            self._figure = (fig, ax.imshow(frame))
            plt.show(block=False)
        else:
            self._figure[1].set_data(frame)
        plt.pause(1.0 / float(self.env.metadata["render_fps"]))

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure[0])
            self._figure = None


def _interactive(backend: str) -> bool:
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        return backend.lower() in backend_registry.list_builtin(BackendFilter.INTERACTIVE)
    except ImportError:  # pragma: no cover - matplotlib < 3.9
        from matplotlib import rcsetup

        return backend in rcsetup.interactive_bk


def _ticks(lo: float, hi: float) -> list[float]:
    """About five round tick values in ``[lo, hi]``."""
    span = hi - lo
    step = 10 ** math.floor(math.log10(span / 5))
    for mult in (1, 2, 5, 10):
        if span / (step * mult) <= 6:
            step *= mult
            break
    first = math.ceil(lo / step) * step
    return [round(first + k * step, 12) for k in range(int((hi - first) / step) + 1)]


def _dashed(d: ImageDraw.ImageDraw, a: tuple[float, float], b: tuple[float, float],
            fill: tuple[int, int, int], dash: float = 6.0) -> None:
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    if length == 0:
        return
    k = int(length // dash)
    for i in range(0, k, 2):
        s, e = i / k, min(1.0, (i + 1) / k)
        d.line([(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])),
                (a[0] + e * (b[0] - a[0]), a[1] + e * (b[1] - a[1]))], fill=fill, width=1)
