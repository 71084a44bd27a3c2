r"""Figures of sweep results (the table of :func:`bimanual.sweeps.load_results`); never simulates.

:func:`plot_heatmaps` shows, over two swept keys, the mean total attention
:math:`\sum_i q_{p,i}^\top q_{p,i}` (log colour) and the survival fraction (share of rallies
that ended ``completed``), each averaged over every other axis. A key with many distinct
values (a ``[random]`` axis) is binned into equal-width bins.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["AXIS_LABELS", "axis_label", "plot_heatmaps", "default_axes"]

#: Axis labels with units for the swept keys (see docs/sweeps.md); other keys are shown as
#: they are written in the sweep file.
AXIS_LABELS: dict[str, str] = {
    "scenario": "scenario",
    "left.damping": "left-hand damping δ_L (1/step)",
    "right.damping": "right-hand damping δ_R (1/step)",
    "left.control_penalty": "left-hand control penalty r_L (dimensionless)",
    "right.control_penalty": "right-hand control penalty r_R (dimensionless)",
    "left.position": "left paddle start position (m)",
    "right.position": "right paddle start position (m)",
    "left.velocity": "left paddle start velocity (m/step)",
    "right.velocity": "right paddle start velocity (m/step)",
    "ball.position": "ball start position (m)",
    "ball.velocity": "ball start velocity (m/step)",
    "coordination.centering": "centering fraction c (dimensionless)",
    "coordination.margin": "coordination margin ε_c (m)",
    "margin": "hit margin ε (m)",
    "horizon": "steps per flight N",
    "attention_dims": "free attention entries k",
    "max_attention": "attention bound per entry (dimensionless)",
    "juggling.balls": "balls K",
    "juggling.offsets": "launch offsets (steps)",
    "juggling.spacing": "steps between launches s",
    "juggling.capacity": "attention capacity per step Q_max (dimensionless)",
}


def axis_label(key: str, labels: dict[str, str] | None = None) -> str:
    """Readable label (with units) of a swept key; the key itself when none is known."""
    return {**AXIS_LABELS, **(labels or {})}.get(key, key)

_MAX_LEVELS = 25  # more distinct values than this are binned
_BINS = 10
_ANNOTATE = 14  # annotate cells when both axes have at most this many levels


def _short(v: float) -> str:
    """Cell label of at most 4 characters or so (``827``, ``1.6k``, ``12k``)."""
    if abs(v) >= 1e6:
        return f"{v:.0e}".replace("e+0", "e")
    if abs(v) >= 1e4:
        return f"{v / 1e3:.0f}k"
    if abs(v) >= 1e3:
        return f"{v / 1e3:.1f}k"
    return f"{v:.3g}"


def default_axes(df, axes) -> tuple[str, str]:
    """Two keys to plot: the first swept key against ``scenario`` when there are several
    scenarios, else the first two swept keys."""
    keys = [k for k in axes if k in df.columns]
    if keys and df["scenario"].nunique() > 1:
        return keys[0], "scenario"
    if len(keys) >= 2:
        return keys[0], keys[1]
    if len(keys) == 1:
        return keys[0], "scenario"
    return "scenario", "scenario"


def _levels(col):
    """Category codes and labels of one axis (bins for continuous random axes)."""
    import pandas as pd

    values = col.to_numpy()
    uniq = pd.unique(values)
    numeric = col.dtype.kind in "fiu"
    if numeric and len(uniq) > _MAX_LEVELS:
        lo, hi = float(np.min(values)), float(np.max(values))
        edges = np.linspace(lo, hi, _BINS + 1)
        codes = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, _BINS - 1)
        centers = 0.5 * (edges[:-1] + edges[1:])
        return codes, [f"{c:.3g}" for c in centers], True
    levels = sorted(uniq) if numeric or col.dtype.kind == "b" else list(uniq)
    index = {v: i for i, v in enumerate(levels)}
    return np.array([index[v] for v in values]), [f"{v:.3g}" if numeric else str(v)
                                                  for v in levels], False


def _grid(df, x: str, y: str, value: np.ndarray):
    xc, xl, xb = _levels(df[x])
    yc, yl, yb = _levels(df[y])
    total = np.zeros((len(yl), len(xl)))
    count = np.zeros_like(total)
    np.add.at(total, (yc, xc), value)
    np.add.at(count, (yc, xc), 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / count
    return mean, count, (xl, xb), (yl, yb)


def _panel(fig, ax, mean, xs, ys, x, y, title, cmap, norm, fmt, cbar_label, labels=None):
    import matplotlib
    from matplotlib.colors import LogNorm
    from matplotlib.ticker import FuncFormatter

    (xl, xb), (yl, yb) = xs, ys
    masked = np.ma.masked_invalid(mean)
    cm = matplotlib.colormaps[cmap].with_extremes(bad="0.85")
    im = ax.imshow(masked, origin="lower", aspect="auto", cmap=cm, norm=norm,
                   interpolation="nearest")
    ax.set_xticks(range(len(xl)), xl, rotation=45 if len(xl) > 8 else 0, ha="right"
                  if len(xl) > 8 else "center")
    ax.set_yticks(range(len(yl)), yl)
    ax.set_xlabel(axis_label(x, labels) + (", bin centre" if xb else ""))
    ax.set_ylabel(axis_label(y, labels) + (", bin centre" if yb else ""))
    ax.set_title(title)
    cb = fig.colorbar(im, ax=ax, label=cbar_label)
    vmin, vmax = getattr(norm, "vmin", None), getattr(norm, "vmax", None)
    if isinstance(norm, LogNorm) and vmin and vmax and vmax / vmin < 100:
        plain = FuncFormatter(lambda v, _pos: f"{v:.3g}")  # 9, 10, 20 rather than 9x10^0
        cb.ax.yaxis.set_major_formatter(plain)
        cb.ax.yaxis.set_minor_formatter(plain)
    if len(xl) <= _ANNOTATE and len(yl) <= _ANNOTATE:
        for (i, j), v in np.ndenumerate(mean):
            if math.isfinite(v):
                shade = im.cmap(im.norm(v))
                light = 0.299 * shade[0] + 0.587 * shade[1] + 0.114 * shade[2] > 0.5
                # inside its cell: the constrained layout need not measure it
                ax.text(j, i, fmt(v), ha="center", va="center", fontsize=7,
                        color="black" if light else "white", in_layout=False)


def plot_heatmaps(df, x: str, y: str, attention: str = "attention_total", title: str = "",
                  axes=None, labels: dict[str, str] | None = None):
    """Heatmaps of mean total attention (log colour) and survival fraction over ``x`` × ``y``.

    Parameters
    ----------
    df : pandas.DataFrame
        Results of :func:`bimanual.sweeps.load_results`.
    x, y : str
        Swept keys (columns), or ``"scenario"``.
    attention : str
        Attention column to show (``attention_total`` or ``attention_12``).
    title : str
        Figure title (a suptitle; with ``axes`` only drawn when given).
    axes : sequence of two matplotlib.axes.Axes, optional
        Draw the attention and survival heatmaps into these (their colour bars are added
        beside them; the figure's layout is left alone). By default a new figure is made.
    labels : dict of str to str, optional
        Axis labels by key, over :data:`AXIS_LABELS` (readable names with units).

    Returns
    -------
    matplotlib.figure.Figure
        The new figure or the figure of ``axes``.

    Raises
    ------
    ValueError
        ``x`` or ``y`` is not a column of ``df``.

    Notes
    -----
    Each cell is the mean over the points in it, i.e. over every other swept axis (and over
    the scenarios unless ``scenario`` is an axis). Cells without a point are grey. Attention
    is averaged over all rallies of the cell including failed ones, whose sums stop at the
    failure; the survival panel tells them apart.
    """
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.figure import Figure

    for name, key in (("x", x), ("y", y), ("attention", attention)):
        if key not in df.columns:
            raise ValueError(f"plot_heatmaps: {name}={key!r} is not a column "
                             f"(have {', '.join(map(str, df.columns))})")
    att, _, xs, ys = _grid(df, x, y, df[attention].to_numpy(float))
    surv, count, _, _ = _grid(df, x, y, (df["ended"] == "completed").to_numpy(float))
    own = axes is None
    if own:
        fig = Figure(figsize=(12.5, 5.2), layout="constrained")
        a1, a2 = fig.subplots(1, 2)
    else:
        axes = list(axes)
        if len(axes) != 2:
            raise ValueError(f"plot_heatmaps: axes must hold 2 axes (attention, survival), "
                             f"got {len(axes)}")
        a1, a2 = axes
        fig = a1.figure
    pos = att[np.isfinite(att) & (att > 0)]
    norm = (LogNorm(vmin=pos.min(), vmax=max(pos.max(), pos.min() * 1.0001)) if pos.size
            else Normalize(0, 1))
    n_cell = int(np.nanmedian(np.where(count > 0, count, np.nan))) if count.any() else 0
    _panel(fig, a1, np.where(att > 0, att, np.nan), xs, ys, x, y,
           f"mean {attention.replace('_', ' ')} (log colour)", "magma", norm,
           _short, r"sum of $\mathbf{q}_p^\top\mathbf{q}_p$ over the rally (dimensionless)",
           labels)
    _panel(fig, a2, surv, xs, ys, x, y, "survival fraction (ended completed)", "viridis",
           Normalize(0, 1), lambda v: f"{v:.2f}", "fraction of rallies", labels)
    if own or title:
        fig.suptitle(title or f"{len(df)} points, ~{n_cell} per cell (mean over other axes)")
    return fig
