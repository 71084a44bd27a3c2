"""Smoke test of ``benchmarks/compare_commits.py``: its task sets and its comparison, with
this tree's package on both sides (the other commit's package would have to be compiled,
minutes), so every set must agree exactly; and the extraction of a commit's package."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import bimanual
from bimanual.bench.suite import _zero_input_miss

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cc():
    spec = importlib.util.spec_from_file_location(
        "compare_commits", ROOT / "benchmarks" / "compare_commits.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["compare_commits"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_task_sets_and_self_comparison(cc, capsys):
    sets = cc.task_sets(120, 1, bimanual, rally_collisions=3)
    names = {s.name.split("/")[0] for s in sets}
    assert {"random-full-horizon", "random-last4", "random-last4-loose", "rally",
            "rally-as-tracking", "hard-near-trivial-full-horizon", "hard-near-trivial-last4",
            "hard-bound-full-horizon", "hard-bound-last4", "hard-large-z-full-horizon",
            "hard-large-z-last4"} <= names
    assert 100 <= sum(len(s) for s in sets) <= 140
    for s in sets:
        assert s.problem in ("tracking", "full")
        assert all(v.shape == (len(s),) for v in s.tasks.values())
    # the hard sets are what they say
    near = next(s for s in sets if s.name == "hard-near-trivial-full-horizon/tracking")
    tasks = [bimanual.TrackingTask(horizon=near.horizon, attention_dims=near.attention_dims,
                                   **{k: float(v[i]) for k, v in near.tasks.items()
                                      if k != "max_attention"}) for i in range(len(near))]
    ratio = np.array([abs(_zero_input_miss(t)) / t.margin for t in tasks])
    assert np.all((ratio > 0.95) & (ratio < 1.05)) and np.mean(ratio > 1) > 0.8
    bound = next(s for s in sets if s.name == "hard-bound-full-horizon/tracking")
    assert np.all(np.isfinite(bound.tasks["max_attention"]))
    out = cc.compare_optima(bimanual, sets)
    assert out["summary"]["status_changes"] == 0 and out["summary"]["worse"] == 0
    assert out["summary"]["max_abs_rel_diff"] == 0.0
    assert out["summary"]["n_tasks"] == sum(len(s) for s in sets)
    # some hard tasks are infeasible (bound) and reported per set
    counts = [r["current_status_counts"] for r in out["sets"] if r["set"].startswith("hard-b")]
    assert any("infeasible" in c for c in counts)
    assert "all" in capsys.readouterr().out
    speed = cc.compare_speed(bimanual, sets[:3], reps=1)
    assert set(speed["sets"]) == {s.name for s in sets[:3]}
    assert speed["ratio_old_over_current"] > 0 and speed["reps"] == 1
    assert speed["cpu_ratio_old_over_current"] > 0


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_load_package_of_a_commit(cc, tmp_path):
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True)
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    pkg = cc.load_package("HEAD", tmp_path)
    assert pkg.__name__.startswith("bimanual_") and pkg is not bimanual
    batch = cc._sub(pkg, "attention.batch")
    assert batch.solve_arrays is not bimanual.attention.batch.solve_arrays
    assert Path(batch.__file__).is_relative_to(tmp_path)


def test_long_horizon_commits_self_comparison(monkeypatch, tmp_path, capsys):
    """``benchmarks/long_horizon_commits.py`` with this tree on both sides (the other
    commit's package would have to be compiled): every task agrees, each set's counts are
    consistent, and the families' exponents are reported."""
    import json

    spec = importlib.util.spec_from_file_location(
        "long_horizon_commits", ROOT / "benchmarks" / "long_horizon_commits.py")
    lhc = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(lhc)
    monkeypatch.setattr(lhc.cc, "load_package", lambda rev, tmp: bimanual)
    monkeypatch.setattr(lhc, "FAMILY_N", lhc.EXPONENT_N)
    out = tmp_path / "lhc.json"
    assert lhc.main(["HEAD", "--large", "3", "--small", "2", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    sizes = {k: v["summary"]["n"] for k, v in data["sets"].items()}
    assert sizes == {"large-z": 3, "small-z": 2, "families": 5 * len(lhc.EXPONENT_N)}
    for s in data["sets"].values():
        sm = s["summary"]
        assert sm["status_changes"] == sm["worse"] == sm["better"] == 0
        assert sm["old_iterations"] == sm["current_iterations"] > 0
        assert all(r["old"]["objective"] == r["current"]["objective"] for r in s["tasks"])
    assert set(data["exponents"]) >= {"wrong-way", "refined-toward"}
    assert lhc.main(["HEAD", "--large", "-1"]) == 2
    assert "must be >= 0" in capsys.readouterr().err
