"""Figures build, carry the expected artists, and save to PNG (Figs. 4 and 5)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.figure import Figure  # noqa: E402

from bimanual.figures.plotting import (  # noqa: E402
    PALETTE,
    plot_attention_distribution,
    plot_feasible_region,
    save_figure,
)
from bimanual.studies.single_collision import (  # noqa: E402
    hard_task,
    single_collision_report,
    solver_path,
)


@pytest.fixture(scope="module")
def report():
    return single_collision_report()


def test_feasible_region_figure(tmp_path):
    path = solver_path(hard_task())
    fig = plot_feasible_region(hard_task(), path, resolution=81)
    assert isinstance(fig, Figure)
    (ax,) = fig.axes
    assert "q_p[N-1]" in ax.get_xlabel() and "q_p[N]" in ax.get_ylabel()
    assert "dimensionless" in ax.get_xlabel()
    assert ax.get_title()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("iterates" in s for s in labels)
    assert any("optimum" in s for s in labels)
    assert any("feasible" in s for s in labels)
    # the path line holds every iterate
    lines = [ln for ln in ax.get_lines() if ln.get_label().startswith("Newton iterates")]
    assert len(lines) == 1 and len(lines[0].get_xdata()) == len(path.iterates)
    out = save_figure(fig, tmp_path / "fig4.png")
    assert (tmp_path / "fig4.png").stat().st_size > 1000
    assert out.endswith("fig4.png")


def test_feasible_region_computes_path_when_omitted(tmp_path):
    fig = plot_feasible_region(hard_task(), resolution=41, limits=(60.0, 80.0),
                               title="Hard task")
    ax = fig.axes[0]
    assert ax.get_title() == "Hard task"
    assert ax.get_xlim() == pytest.approx((0.0, 60.0))
    save_figure(fig, tmp_path / "fig4b.png")
    assert (tmp_path / "fig4b.png").stat().st_size > 1000


@pytest.mark.parametrize("log", [False, True])
def test_attention_distribution_figure(report, tmp_path, log):
    fig = plot_attention_distribution(report, log=log)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 2
    for ax, s, key in zip(fig.axes, report.tasks, ("easy", "hard"), strict=True):
        assert s.name in ax.get_title()
        assert ax.get_yscale() == ("log" if log else "linear")
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert any("sigma" in lab and "J_{pA}" in lab for lab in labels)
        n_bars = len(ax.patches)
        expected = int((s.attention > 0).sum()) if log else s.attention.size
        assert n_bars == expected
        assert any(p.get_facecolor()[:3] == pytest.approx(_rgb(PALETTE[key]))
                   for p in ax.patches)
    path = tmp_path / f"fig5_{log}.png"
    save_figure(fig, path)
    assert path.stat().st_size > 1000


def _rgb(hex_colour: str) -> tuple[float, float, float]:
    h = hex_colour.lstrip("#")
    return tuple(int(h[i:i + 2], 16) / 255 for i in (0, 2, 4))


def _line_data(ax):
    return [(tuple(np.asarray(ln.get_xdata(), float)), tuple(np.asarray(ln.get_ydata(), float)))
            for ln in ax.get_lines()]


def test_feasible_region_draws_into_a_given_axes():
    path = solver_path(hard_task())
    default = plot_feasible_region(hard_task(), path, resolution=41)
    fig = Figure()
    ax, other = fig.subplots(1, 2)
    out = plot_feasible_region(hard_task(), path, resolution=41, ax=ax, title="mine")
    assert out is fig and len(fig.axes) == 2  # no new axes
    assert ax.get_title() == "mine" and not other.get_lines()
    assert _line_data(ax) == _line_data(default.axes[0])  # the same artists as by default
    assert ax.get_legend() is not None


def test_attention_distribution_draws_into_given_axes(report):
    default = plot_attention_distribution(report)
    fig = Figure()
    axes = fig.subplots(2, 1)
    out = plot_attention_distribution(report, axes=axes)
    assert out is fig and len(fig.axes) == 2 and fig._suptitle is None
    for ax, ref in zip(axes, default.axes, strict=True):
        assert len(ax.patches) == len(ref.patches) > 0
        assert [p.get_height() for p in ax.patches] == [p.get_height() for p in ref.patches]
    with pytest.raises(ValueError, match="axes must hold 2"):
        plot_attention_distribution(report, axes=axes[:1])
