"""Tests of :mod:`bimanual.bench` and ``bimanual bench``: structure and correctness only.

No timing is asserted (the machines are noisy); times are only checked to be finite and
positive.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import cli_runner

pytest.importorskip("casadi")

from bimanual import reference  # noqa: E402
from bimanual.bench import (  # noqa: E402
    _zero_input_miss,
    random_tasks,
    run_benchmarks,
    scaled_task,
)
from bimanual.cli import app  # noqa: E402

runner = cli_runner()

TINY = {"n_tasks": 4, "n_batch": 60, "n_check": 6, "horizons": (10, 20),
        "horizon_repeats": 2, "n_rallies": 2, "collisions": 2, "n_cli": 30}
METHODS = {"bimanual", "ipopt-mx", "ipopt-sx", "ipopt-mx-multistart", "slsqp-multistart"}


@pytest.fixture(scope="module")
def tiny():
    stages = []
    res = run_benchmarks(quick=True, seed=3, progress=lambda s, f: stages.append((s, f)),
                         **TINY)
    return res, stages


def _positive(x) -> bool:
    return isinstance(x, float) and math.isfinite(x) and x > 0


def test_keys_and_serialisable(tiny):
    res, stages = tiny
    assert set(res) == {"meta", "tracking", "attention", "batch", "horizon", "rallies",
                        "cli_batch"}
    for key in ("cpu_count", "python", "numpy", "date", "sizes"):
        assert key in res["meta"]
    assert res["meta"]["sizes"]["n_tasks"] == TINY["n_tasks"]
    json.dumps(res, allow_nan=False)  # JSON-serialisable, no NaN/inf
    assert {s for s, _ in stages} == {"tracking", "attention", "batch", "horizon", "rallies",
                                      "cli_batch"}
    assert all(0 <= f <= 1 for _, f in stages)


@pytest.mark.parametrize("section", ["tracking", "attention"])
def test_single_solves(tiny, section):
    sec = tiny[0][section]
    assert set(sec["methods"]) == METHODS
    assert sec["n_tasks"] == TINY["n_tasks"]
    for row in sec["methods"].values():
        assert _positive(row["median_s"]) and _positive(row["ratio_vs_bimanual"])
        assert row["max_rel_gap"] >= 0
    assert sec["methods"]["bimanual"]["ratio_vs_bimanual"] == 1.0
    # correctness: bimanual is feasible and within 1e-6 of the best method on every task
    assert sec["methods"]["bimanual"]["n_feasible"] == sec["n_tasks"]
    assert sec["methods"]["bimanual"]["max_rel_gap"] <= 1e-6
    assert sec["bimanual_worse_than_best"] == 0
    for key in ("bimanual_first_call_s", "ipopt_mx_build_s", "ipopt_sx_build_s"):
        assert sec["warmup"][key] >= 0


def test_batch(tiny):
    b = tiny[0]["batch"]
    assert b["n_tasks"] == TINY["n_batch"] and b["n_checked"] == TINY["n_check"]
    assert _positive(b["solves_per_s"]) and _positive(b["seconds"])
    assert b["check_same_status"]
    assert b["check_max_rel_objective_diff"] <= 1e-9


def test_horizon(tiny):
    h = tiny[0]["horizon"]
    assert [r["horizon"] for r in h["rows"]] == list(TINY["horizons"])
    for row in h["rows"]:
        assert not row["skipped"] and row["status"] == "optimal"
        assert _positive(row["bimanual_s"]) and _positive(row["ipopt_mx_s"])
        assert abs(row["rel_gap_bimanual_vs_ipopt"]) <= 1e-6
    assert math.isfinite(h["exponent_bimanual"])


def test_rallies(tiny):
    r = tiny[0]["rallies"]
    assert r["shipped"]["n_scenarios"] == 7
    assert r["random"]["n_rallies"] == TINY["n_rallies"]
    assert _positive(r["shipped"]["seconds"]) and _positive(r["random"]["rallies_per_s"])


def test_task_sets():
    tasks = random_tasks(np.random.default_rng(0), 15)
    assert tasks == random_tasks(np.random.default_rng(0), 15)  # seeded
    for t in tasks:
        data = reference.ReferenceData(t)
        assert _zero_input_miss(t) == pytest.approx(data.z[data.i_err], abs=1e-12)
        assert abs(_zero_input_miss(t)) > t.margin
        assert t.horizon == 10 and t.attention_dims is None and t.control_penalty == 1.0


def test_scaled_task_is_the_same_flight():
    t = random_tasks(np.random.default_rng(1), 1)[0]
    s = scaled_task(t, 40)
    assert s.horizon == 40 and s.margin == t.margin
    assert s.damping * 40 == pytest.approx(t.damping * 10)
    assert s.ball_velocity * 40 == pytest.approx(t.ball_velocity * 10)
    assert s.paddle_velocity * 40 == pytest.approx(t.paddle_velocity * 10)
    # the ball at the collision agrees to within one old step of ball motion (t = 1 is one
    # step after the last collision, and that step is shorter at N = 40)
    assert abs(s.ball_at_collision - t.ball_at_collision) <= abs(t.ball_velocity) + 1e-12


def test_bad_section():
    with pytest.raises(ValueError, match="sections"):
        run_benchmarks(quick=True, sections=("nope",))


def test_cli_quick_json():
    result = runner.invoke(app, ["bench", "--quick", "--json", "--tasks", "2", "--batch", "20",
                                 "--horizons", "10,12", "--rallies", "1", "--collisions", "1",
                                 "--cli-tasks", "20"])
    assert result.exit_code == 0, result.stderr
    res = json.loads(result.stdout)
    assert res["meta"]["quick"] is True
    assert res["tracking"]["methods"]["bimanual"]["max_rel_gap"] <= 1e-6
    c = res["cli_batch"]
    assert c["n_tasks"] == c["n_lines"] == 20 and c["same_status"]
    assert c["cli_tasks_per_s"] > 0 and c["solve_arrays_per_s"] > 0


def test_cli_bad_horizons():
    result = runner.invoke(app, ["bench", "--quick", "--horizons", "10,x"])
    assert result.exit_code == 2
    assert "--horizons" in result.stderr


def test_readme_renderer_reads_a_bench_run():
    # benchmarks/render_readme.py turns one bench JSON into the README's measured section
    import importlib.util
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("render_readme",
                                                  root / "benchmarks" / "render_readme.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = json.loads((root / "benchmarks" / "example-run.json").read_text())
    text = mod.render(res)
    ratio = res["tracking"]["methods"]["ipopt-mx"]["ratio_vs_bimanual"]
    assert f"({ratio:.1f}x)" in text
    assert f"{res['batch']['solves_per_s']:.0f} solves/s" in text
    assert "Against the targets of issue 4" in text
