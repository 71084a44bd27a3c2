"""Tables of results: to_frame (pandas) and _repr_html_ (Jupyter) (bimanual._tables)."""

from __future__ import annotations

import dataclasses
import math
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import bimanual
from bimanual._tables import BATCH_COLUMNS, RALLY_COLUMNS, attention_columns
from bimanual.attention.batch import TaskArrays, solve_arrays
from bimanual.rally.scenarios import load_scenario
from bimanual.rally.simulator import simulate_rally

pd = pytest.importorskip("pandas")


@pytest.fixture(scope="module")
def rally():
    return simulate_rally(load_scenario("strong-coordination"), collisions=14)


@pytest.fixture(scope="module")
def ended_rally():
    """Attention bounded by 1e-3: the first plan is infeasible (ball out of reach)."""
    cfg = dataclasses.replace(load_scenario("strong-coordination"), max_attention=1e-3)
    return simulate_rally(cfg)


@pytest.fixture(scope="module")
def batch():
    rng = np.random.default_rng(3)
    tasks = [bimanual.TrackingTask(ball_position=float(y), ball_velocity=float(v),
                                   attention_dims=4, max_attention=m)
             for y, v, m in zip(rng.uniform(-0.5, 0.5, 9), rng.uniform(-0.1, 0.1, 9),
                                [None] * 8 + [1e-3], strict=True)]
    return solve_arrays(TaskArrays.from_tasks(tasks))


def _same(a, b) -> bool:
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


def _documented(columns, documented, horizon):
    expected = [c for c in documented if c != "q_p_<t>"] + attention_columns(horizon)
    return list(columns) == expected


def test_rally_to_frame_rows_equal_the_records(rally):
    df = rally.to_frame()
    assert len(df) == len(rally.collisions) == 14
    assert _documented(df.columns, RALLY_COLUMNS, rally.config.horizon)
    assert df.attrs["ended"] == rally.ended
    for row, rec in zip(df.itertuples(index=False), rally.collisions, strict=True):
        d = row._asdict()
        assert d["scenario"] == "strong-coordination"
        for name in ("index", "side", "status", "attention_cost", "velocity_attention",
                     "estimated_next_attention", "control_cost", "error", "paddle_movement",
                     "ball_position", "ball_velocity_in", "ball_velocity_out",
                     "paddle_velocity", "iterations"):
            assert _same(d[name], getattr(rec, name)), name
        np.testing.assert_array_equal([d[c] for c in attention_columns(10)], rec.attention)
    assert df["index"].dtype == np.int64
    # the sums are Table II's totals
    assert df["attention_cost"].sum() == pytest.approx(rally.totals()["attention"])


def test_rally_to_frame_keeps_nan_of_an_unexecuted_plan(ended_rally):
    df = ended_rally.to_frame()
    assert ended_rally.ended == "infeasible" and len(df) == 1
    assert df.attrs["ended"] == "infeasible" and df["status"].iloc[0] == "infeasible"
    assert math.isnan(df["paddle_movement"].iloc[0])
    assert math.isnan(ended_rally.collisions[0].paddle_movement)


def test_batch_to_frame_rows_equal_the_results(batch):
    df = batch.to_frame()
    assert _documented(df.columns, BATCH_COLUMNS, batch.horizon)
    assert len(df) == len(batch) == 9
    assert df["status"].iloc[-1] == "infeasible"  # max_attention 1e-3: out of reach
    for i, row in enumerate(df.itertuples(index=False)):
        res = batch.result(i)
        d = row._asdict()
        assert d["status"] == res.status.label
        for name in ("cost", "velocity_attention", "estimated_next_attention", "objective",
                     "error", "control_cost", "iterations", "kkt_residual", "multiplier"):
            assert d[name] == getattr(res, name), name
        np.testing.assert_array_equal([d[c] for c in attention_columns(batch.horizon)],
                                      res.attention)


def test_to_frame_without_pandas_names_the_extra(rally, batch, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas -> ImportError
    with pytest.raises(ImportError, match=r"RallyResult.to_frame needs pandas: pip install "
                                          r"'bimanual\[tables\]'"):
        rally.to_frame()
    with pytest.raises(ImportError, match="BatchResult.to_frame needs pandas"):
        batch.to_frame()


def _parse(html: str) -> ET.Element:
    """Well-formed: parses as XML (every tag closed, every value escaped)."""
    return ET.fromstring(html)


def test_attention_result_html(batch):
    res = bimanual.solve_tracking(bimanual.TrackingTask(ball_position=0.3))
    root = _parse(res._repr_html_())
    text = "".join(root.itertext())
    assert "AttentionResult" in text and "optimal" in text and res.message in text
    assert f"{res.cost:.6g}" in text
    cells = [td for td in root.iter("td")]
    assert len(cells) >= 9 + res.attention.size
    bad = batch.result(8)
    assert "infeasible" in "".join(_parse(bad._repr_html_()).itertext())


def test_rally_result_html_is_compact(rally, ended_rally):
    root = _parse(rally._repr_html_())
    text = "".join(root.itertext())
    assert "RallyResult" in text and "strong-coordination" in text and "completed" in text
    body = root.findall(".//tbody/tr")
    assert len(body) == 12 + 1  # head and tail of 14 collisions, one ellipsis row
    assert any("\u2026" in "".join(tr.itertext()) for tr in body)
    _parse(ended_rally._repr_html_())


def test_batch_result_html(batch):
    root = _parse(batch._repr_html_())
    text = "".join(root.itertext())
    assert "9 tasks" in text and "status infeasible" in text
    assert len(root.findall(".//tbody/tr")) == 6 + 1


def test_html_escapes_text():
    cfg = load_scenario("strong-coordination")
    odd = simulate_rally(dataclasses.replace(cfg, name="<b>&x"), collisions=1)
    html = odd._repr_html_()
    assert "<b>&x" not in html and "&lt;b&gt;&amp;x" in html
    _parse(html)


def test_short_repr_fits_a_few_lines_whatever_the_values():
    from bimanual._tables import REPR_CHARS, short_repr, summary_html

    text = short_repr("R", "name", [("n", 3), ("x", 0.123456789), ("q", np.zeros((40, 9))),
                                    ("pair", np.array([1.0, 2.0])), ("ok", True),
                                    ("items", tuple(range(10_000))), ("word", "a" * 500)])
    assert text.startswith("R('name', n=3, x=0.123457, q=<array 40x9>, pair=[1, 2], ok=True, "
                           "items=<10000 items>, word='aaa")
    assert len(text) <= REPR_CHARS and text.endswith("\u2026')")
    assert short_repr("R", "/a/" + "b" * 100 + "/out") == "R('\u2026" + "b" * 43 + "/out')"
    many = short_repr("R", None, [(f"k{i}", float(i)) for i in range(200)])
    assert len(many) <= REPR_CHARS and many.endswith(", ...)") and many.startswith("R(k0=0")
    html = summary_html("R", [("a", 1.5), ("b", np.zeros(50)), ("c", "<x>")], title="t&",
                        status="optimal")
    text = "".join(_parse(html).itertext())
    assert "R" in text and "optimal" in text and "t&" in text and "<array 50>" in text
    assert "&lt;x&gt;" in html
