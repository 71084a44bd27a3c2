"""Tests of :mod:`bimanual.bench.suite` and ``bimanual bench``: structure and correctness only.

No timing is asserted (the machines are noisy); times are only checked to be finite and
positive.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers import cli_runner, new_solver_process

pytest.importorskip("casadi")

from bimanual.bench.suite import random_tasks, run_benchmarks  # noqa: E402
from bimanual.cli import app  # noqa: E402

runner = cli_runner()

TINY = {"n_tasks": 4, "n_batch": 60, "n_check": 6, "horizons": (10, 20),
        "horizon_repeats": 2, "n_rallies": 2, "collisions": 2, "n_batch_attention": 30,
        "n_survival": 3, "survival_collisions": 3, "large_horizons": (30, 60),
        "large_repeats": 1, "n_cli": 30}
METHODS = {"bimanual", "ipopt-mx", "ipopt-sx", "ipopt-mx-multistart", "slsqp-multistart",
           "slsqp-1d", "ipopt-mx-1d", "ipopt-sx-1d"}
SECTIONS = {"tracking", "attention", "batch", "batch_attention", "horizon", "rallies",
            "survival", "large_horizons", "cli_batch", "env_rate", "juggling"}


@pytest.fixture(scope="module")
def tiny():
    stages = []
    res = run_benchmarks(quick=True, seed=3,
                         progress=lambda done, total, s: stages.append((s, done / total)),
                         **TINY)
    return res, stages


def _positive(x) -> bool:
    return isinstance(x, float) and math.isfinite(x) and x > 0


def test_keys_and_serialisable(tiny):
    res, stages = tiny
    assert set(res) == SECTIONS | {"meta", "targets"}
    for key in ("cpu_count", "python", "numpy", "date", "sizes"):
        assert key in res["meta"]
    assert res["meta"]["sizes"]["n_tasks"] == TINY["n_tasks"]
    json.dumps(res, allow_nan=False)  # JSON-serialisable, no NaN/inf
    assert {s for s, _ in stages} == SECTIONS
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
    assert sec["methods"]["bimanual"]["cpu_ratio_vs_bimanual"] == pytest.approx(1.0)
    assert all(row["cpu_median_s"] >= 0 for row in sec["methods"].values())
    # correctness: bimanual is feasible and within 1e-6 of the best method on every task
    assert sec["methods"]["bimanual"]["n_feasible"] == sec["n_tasks"]
    assert sec["methods"]["bimanual"]["max_rel_gap"] <= 1e-6
    assert sec["bimanual_worse_than_best"] == 0
    for key in ("bimanual_first_call_s", "ipopt_mx_build_s", "ipopt_sx_build_s"):
        assert sec["warmup"][key] >= 0
    # the single-start references from the 1-D closed form find bimanual's optimum
    for name in ("slsqp-1d", "ipopt-mx-1d", "ipopt-sx-1d"):
        row = sec["methods"][name]
        assert row["n_feasible"] == sec["n_tasks"], name
        assert row["max_rel_diff_vs_bimanual"] <= 1e-6 and row["n_differs_from_bimanual"] == 0
    fr = sec["fastest_reference"]
    refs = METHODS - {"bimanual"}
    assert fr["name"] in refs and fr["fastest_any"] in refs
    assert fr["median_s"] == sec["methods"][fr["name"]]["median_s"]
    assert fr["fastest_any_median_s"] == min(sec["methods"][m]["median_s"] for m in refs)
    assert fr["bimanual_ratio"] == pytest.approx(
        fr["median_s"] / sec["methods"]["bimanual"]["median_s"])


def test_compile_is_timed_on_its_own(tiny):
    comp = tiny[0]["meta"]["solver_compile"]
    assert comp["compile_s"] >= 0 and isinstance(comp["was_cached"], bool)
    for section in ("tracking", "attention"):
        warm = tiny[0][section]["warmup"]
        assert warm["bimanual_compile_s"] >= 0 and warm["bimanual_was_cached"] is True


def test_single_solves_are_timed_compiled_in_a_new_process(monkeypatch):
    """In a process that has solved nothing yet, ``backend="auto"`` runs a lone small task
    as Python (and small work too while an entry point is not compiled): the bench must
    load the compiled solver first, so that no timed bimanual solve is a Python one (a
    first ``bimanual bench`` from an empty cache timed 100 tracking solves as Python,
    21.6 ms each)."""
    from bimanual.attention import solver
    from bimanual.bench.suite import bench_single

    new_solver_process(monkeypatch)
    runs = []
    real = solver._backend
    monkeypatch.setattr(solver, "_backend", lambda *a: runs.append(real(*a)) or runs[-1])
    bench_single(random_tasks(np.random.default_rng(4), 3))
    assert runs and set(runs) == {"compiled"}
    assert solver._state["python_s"] == 0.0


@pytest.mark.parametrize("section", ["batch", "batch_attention"])
def test_batch(tiny, section):
    b = tiny[0][section]
    size = TINY["n_batch"] if section == "batch" else TINY["n_batch_attention"]
    assert b["n_tasks"] == size and b["n_checked"] == TINY["n_check"]
    assert b["per_solve_s"] == pytest.approx(b["seconds"] / size)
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


def test_survival(tiny):
    sv = tiny[0]["survival"]
    from bimanual.attention import SolverOptions
    from bimanual.rally.scenarios import scenario_names

    assert list(sv["scenarios"]) == scenario_names()
    assert sv["iteration_cap"] == SolverOptions().max_iterations
    total = 0
    for row in sv["scenarios"].values():
        assert _positive(row["rallies_per_s"])
        it = row["iterations"]
        assert it["n"] == row["total_collisions"] == sum(row["statuses"].values())
        assert 1 <= row["total_collisions"] <= TINY["n_survival"] * TINY["survival_collisions"]
        assert it["median"] <= it["p99"] <= it["max"]
        total += it["n"]
    assert sv["iterations"]["n"] == total
    rates = {k: v["rallies_per_s"] for k, v in sv["scenarios"].items()}
    assert sv["slowest_over_fastest"] == pytest.approx(min(rates.values()) / max(rates.values()))
    assert rates[sv["slowest"]] == min(rates.values())


def test_large_horizons(tiny):
    lh = tiny[0]["large_horizons"]
    assert lh["horizons"] == list(TINY["large_horizons"])
    assert set(lh["families"]) == {"example-horizon", "example-refined", "refined-toward",
                                   "refined-away", "wrong-way"}
    for fam in lh["families"].values():
        assert [r["horizon"] for r in fam["rows"]] == list(TINY["large_horizons"])
        for r in fam["rows"]:
            assert _positive(r["seconds"]) and r["status"] == "optimal"
            assert abs(r["z_N"]) > 0.03  # every family needs attention
        assert math.isfinite(fam["exponent"])


def test_targets(tiny):
    t = tiny[0]["targets"]
    assert {"tracking_single_vs_fastest_reference", "full_single_vs_fastest_reference",
            "tracking_batch_solves_per_s", "full_batch_solves_per_s", "factorizations_median",
            "survival_iterations_p99", "large_horizon_exponent",
            "large_horizon_never_not_converged"} <= set(t)
    for v in t.values():
        assert isinstance(v["met"], bool)
    assert "value_cpu" in t["tracking_single_vs_fastest_reference"]
    res = tiny[0]
    assert t["tracking_batch_solves_per_s"]["value"] == res["batch"]["solves_per_s"]
    assert t["factorizations_median"]["value"] == res["batch"]["factorizations_median"]
    assert 1 <= res["batch"]["factorizations_median"] <= res["batch"]["factorizations_p99"]


def test_bad_section():
    with pytest.raises(ValueError, match="sections"):
        run_benchmarks(quick=True, sections=("nope",))


def test_cli_quick_json():
    result = runner.invoke(app, ["bench", "--quick", "--json", "--tasks", "2", "--batch", "20",
                                 "--horizons", "10,12", "--rallies", "1", "--collisions", "1",
                                 "--survival", "2", "--large-horizons", "20,40", "--cli-tasks", "20"])
    assert result.exit_code == 0, result.stderr
    res = json.loads(result.stdout)
    assert res["meta"]["quick"] is True
    assert res["tracking"]["methods"]["bimanual"]["max_rel_gap"] <= 1e-6
    c = res["cli_batch"]
    assert c["n_tasks"] == c["n_lines"] == 20 and c["same_status"]
    assert c["cli_tasks_per_s"] > 0 and c["solve_arrays_per_s"] > 0
    assert res["survival"]["n_starts"] == 2 and res["survival"]["collisions"] == 1
    assert res["large_horizons"]["horizons"] == [20, 40]
    assert res["batch_attention"]["n_tasks"] == 20


def test_cli_bad_horizons():
    result = runner.invoke(app, ["bench", "--quick", "--horizons", "10,x"])
    assert result.exit_code == 2
    assert "--horizons" in result.stderr
    result = runner.invoke(app, ["bench", "--quick", "--large-horizons", "1"])
    assert result.exit_code == 2
    assert "--large-horizons" in result.stderr and "Traceback" not in result.stderr


def test_readme_renderer_reads_a_bench_run(tiny):
    # benchmarks/render_readme.py turns one bench JSON into the README's performance table
    # (tests/test_readme.py checks the README against the stored run); a tiny run of this
    # module renders too, every figure read from it
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("render_readme",
                                                  root / "benchmarks" / "render_readme.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = tiny[0]
    text = mod.render(res)
    ratio = res["tracking"]["methods"]["ipopt-mx"]["ratio_vs_bimanual"]
    assert f"({ratio:.1f}x)" in text
    assert f"{res['batch']['n_tasks']:,} tasks" in text
    assert f"{res['cli_batch']['cli_tasks_per_s']:,.0f} tasks/s" in text
    assert f"{res['survival']['n_starts']} random starts" in text
