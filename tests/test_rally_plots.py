"""Figures (Figs. 6-8) and the GIF animation of §V-C rallies; presentation only."""

from __future__ import annotations

import dataclasses

import matplotlib
import numpy as np
import pytest
from PIL import Image

from bimanual.figures.animation import animate_rally
from bimanual.figures.rally_plots import DEFAULT_GROUPS, plot_rally_overview, plot_zoom, save_figure
from bimanual.rally.scenarios import scenario_names, shipped_scenarios
from bimanual.rally.simulator import simulate_rallies

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def results():
    """The shipped scenarios, 12 collisions each (Table II length), simulated once."""
    rallies = simulate_rallies(shipped_scenarios(), collisions=12)
    return {r.config.name: r for r in rallies}


def _assert_png(path):
    assert path.exists() and path.stat().st_size > 1000
    with Image.open(path) as im:
        assert im.format == "PNG"
        assert im.size[0] > 100 and im.size[1] > 100


def test_default_groups_cover_the_shipped_scenarios():
    named = [n for _title, names in DEFAULT_GROUPS for n in names]
    assert sorted(named) == sorted(scenario_names())


def test_overview_has_two_axes_per_group_and_saves(results, tmp_path):
    fig = plot_rally_overview(results)
    assert len(fig.axes) == 2 * len(DEFAULT_GROUPS)
    cost_axes = fig.axes[0::2]
    # log, or symmetric log when costs sit below the floor (zeros drawn at 0)
    assert all(ax.get_yscale() in ("log", "symlog") for ax in cost_axes)
    assert "Fig. 6" in fig._suptitle.get_text()
    path = tmp_path / "fig6.png"
    assert save_figure(fig, path) == str(path)
    _assert_png(path)


def test_overview_custom_groups(results):
    fig = plot_rally_overview(results, groups=[("only", ["strong-coordination"])])
    assert len(fig.axes) == 2


def test_overview_marks_an_ended_rally(results):
    # presentation only: relabel a finished rally as ended by a miss at its last collision
    res = results["no-coordination"]
    ended = {"ended": dataclasses.replace(res, ended="miss", message="missed")}
    fig = plot_rally_overview(ended, groups=[("a)", ["ended"])])
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert any(f"rally ends at i = {res.collisions[-1].index}" in t for t in texts)


@pytest.mark.parametrize("names, fig_no", [
    (("low-asymmetry", "high-asymmetry"), "Fig. 7"),
    (("low-centering", "high-centering"), "Fig. 8"),
])
def test_zoom_figures(results, tmp_path, names, fig_no):
    fig = plot_zoom(results, names, first=3, last=12)
    assert len(fig.axes) == 2
    assert fig._suptitle.get_text().startswith(fig_no)
    # one cost line per scenario and side is drawn, restricted to the window
    xs = np.concatenate([line.get_xdata() for line in fig.axes[1].get_lines()
                         if len(line.get_xdata()) > 2])  # skip the zero line
    assert xs.min() >= 3 and xs.max() <= 12
    path = tmp_path / "zoom.png"
    save_figure(fig, path, dpi=80)
    _assert_png(path)


def test_costs_below_the_floor_are_drawn_at_their_value(results):
    # the coordinated rallies settle at zero attention: a symlog axis shows the zeros at 0
    # (not lifted to the floor), the floor is drawn, and the legend counts them per hand
    floor = 1e-6
    fig = plot_zoom(results, ["low-asymmetry", "high-asymmetry"], first=3, last=12,
                    attention_floor=floor)
    ax = fig.axes[0]
    ys = np.concatenate([np.asarray(line.get_ydata(), float) for line in ax.get_lines()])
    costs = [c.attention_cost for n in ("low-asymmetry", "high-asymmetry")
             for c in results[n].collisions if 3 <= c.index <= 12]
    if min(costs) < floor:
        assert ax.get_yscale() == "symlog"
        assert ys.min() == pytest.approx(min(costs), abs=1e-15)
        assert any(np.allclose(line.get_ydata(), floor) for line in ax.get_lines()
                   if len(line.get_ydata()) == 2)  # the floor line
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert any("< 1e-6" in t and " of " in t for t in labels)
    else:
        assert ax.get_yscale() == "log"


def test_plot_errors_name_the_problem(results):
    with pytest.raises(KeyError, match="no RallyResult for scenario 'missing'"):
        plot_zoom(results, ["missing"])
    with pytest.raises(ValueError, match="first must be <= last"):
        plot_zoom(results, ["low-asymmetry"], first=20, last=11)


def test_animate_rally_writes_a_gif(tmp_path):
    (result,) = simulate_rallies([shipped_scenarios()[2]], collisions=3)
    path = animate_rally(result, tmp_path / "rally.gif", fps=10)
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == 3 * result.config.horizon


def test_animate_rally_limits_collisions(results, tmp_path):
    result = results["low-centering"]
    path = animate_rally(result, tmp_path / "short.gif", max_collisions=2)
    with Image.open(path) as im:
        assert im.n_frames == 2 * result.config.horizon
    with pytest.raises(ValueError, match="max_collisions must be >= 1"):
        animate_rally(result, tmp_path / "bad.gif", max_collisions=0)


def _line_data(ax):
    return [(tuple(np.asarray(ln.get_xdata(), float)), tuple(np.asarray(ln.get_ydata(), float)))
            for ln in ax.get_lines()]


def test_overview_and_zoom_draw_into_given_axes(results):
    from matplotlib.figure import Figure

    groups = [("b)", ["weak-coordination", "strong-coordination"])]
    default = plot_rally_overview(results, groups=groups)
    fig = Figure()
    axes = fig.subplots(2, 1)
    assert plot_rally_overview(results, groups=groups, axes=axes) is fig
    assert len(fig.axes) == 2 and fig._suptitle is None
    for ax, ref in zip(axes, default.axes, strict=True):
        assert _line_data(ax) == _line_data(ref) and _line_data(ax)
    with pytest.raises(ValueError, match="axes must hold 2 \\* 1"):
        plot_rally_overview(results, groups=groups, axes=list(axes) * 2)
    names = ("low-asymmetry", "high-asymmetry")
    default = plot_zoom(results, names, first=3, last=12)
    fig = Figure()
    axes = fig.subplots(1, 2)
    assert plot_zoom(results, names, first=3, last=12, axes=axes, title="zoom") is fig
    assert fig._suptitle.get_text() == "zoom"
    for ax, ref in zip(axes, default.axes, strict=True):
        assert _line_data(ax) == _line_data(ref) and _line_data(ax)


# ---------------------------------------------------------------- any set of rallies


def test_plot_rally_draws_one_rally_per_hand(results, tmp_path):
    from bimanual.figures import plot_rally

    res = results["high-asymmetry"]
    fig = plot_rally(res)
    ax_att, ax_ctl, ax_move = fig.axes
    assert "attention" in ax_att.get_ylabel() and "control" in ax_ctl.get_ylabel()
    assert "Delta x_p" in ax_move.get_ylabel()
    for ax, field in ((ax_att, "attention_cost"), (ax_ctl, "control_cost")):
        drawn = sorted(y for ln in ax.get_lines() if ln.get_linestyle() != "None"
                       and len(ln.get_xdata()) > 2 for y in np.asarray(ln.get_ydata(), float))
        assert drawn == pytest.approx(sorted(getattr(c, field) for c in res.collisions))
    moves = [ln for ln in ax_move.get_lines() if len(ln.get_xdata()) > 2]
    assert len(moves) == 2  # one line per hand
    assert sorted(x for ln in moves for x in ln.get_xdata()) == [c.index for c in res.collisions]
    assert res.config.name in fig._suptitle.get_text()
    save_figure(fig, tmp_path / "rally.png")
    _assert_png(tmp_path / "rally.png")
    from matplotlib.figure import Figure

    own = Figure()
    axes = own.subplots(3, 1)
    assert plot_rally(res, ax=axes) is own and own._suptitle is None
    with pytest.raises(ValueError, match="ax must hold 3 axes"):
        plot_rally(res, ax=axes[:2])
    with pytest.raises(TypeError, match="ax must hold 3 axes .*got one Axes"):
        plot_rally(res, ax=axes[0])
    with pytest.raises(TypeError, match="plot_rally_overview"):
        plot_rally(results)


def test_group_plots_take_one_rally_a_list_or_a_one_entry_dict(results):
    strong = results["strong-coordination"]
    one = plot_rally_overview(strong)
    assert len(one.axes) == 2 and one.axes[0].get_title(loc="left") == "b) Coordination"
    pair = plot_rally_overview([strong, results["low-centering"]])
    assert [ax.get_title(loc="left") for ax in pair.axes[0::2]] == ["b) Coordination", "d) Centering"]
    alone = plot_rally_overview({"no-coordination": results["no-coordination"]})
    assert alone.axes[0].get_title(loc="left") == "a) No coordination"
    renamed = dataclasses.replace(strong, config=dataclasses.replace(strong.config, name="mine"))
    own = plot_rally_overview([renamed, renamed])  # no paper scenario: one panel, both drawn
    assert [ax.get_title(loc="left") for ax in own.axes[0::2]] == ["Rallies"]
    labels = [t.get_text() for t in own.axes[0].get_legend().get_texts()]
    assert "Mine" in labels and "Mine (2)" in labels
    assert "Fig. 6" not in one._suptitle.get_text()
    zoom = plot_zoom(results["high-asymmetry"])  # names default to the rallies given
    assert len(zoom.axes) == 2 and zoom._suptitle.get_text().startswith("Fig. 7")
    with pytest.raises(TypeError, match="results must be a RallyResult"):
        plot_rally_overview(5)
    with pytest.raises(TypeError, match=r"results\['x'\] must be a RallyResult"):
        plot_rally_overview({"x": "no"})


def test_figures_exports_its_plots_without_importing_matplotlib_at_import():
    import subprocess
    import sys

    import bimanual.figures as figures

    for name in figures.__all__:
        assert callable(getattr(figures, name)), name
    assert {"plot_rally", "plot_rally_overview", "plot_zoom", "animate_rally"} <= set(
        figures.__all__)
    code = ("import sys, bimanual.figures; assert 'matplotlib' not in sys.modules; "
            "bimanual.figures.plot_rally; assert 'matplotlib' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_floor_note_is_never_covered_by_a_legend(results):
    """The floor's explanation is a legend entry, and no text drawn on a cost axis (the end
    markers' notes) overlaps that axis's legend in the rendered figure (Figs. 6-8)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    figs = [plot_rally_overview(results),
            plot_zoom(results, ["low-asymmetry", "high-asymmetry"]),
            plot_zoom(results, ["low-centering", "high-centering"])]
    found = False
    for fig in figs:
        FigureCanvasAgg(fig).draw()
        renderer = fig.canvas.get_renderer()
        for ax in fig.axes:
            legend = ax.get_legend()
            if legend is None or ax.get_yscale() != "symlog":
                continue
            labels = [t.get_text() for t in legend.get_texts()]
            assert any(t.startswith("floor 1e-6: log scale above") for t in labels), labels
            found = True
            box = legend.get_window_extent(renderer)
            for text in ax.texts:
                assert not box.overlaps(text.get_window_extent(renderer)), text.get_text()
    assert found  # the shipped rallies settle below the floor somewhere
