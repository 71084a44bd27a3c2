"""``benchmarks/compare.py``: two installed versions compared through the public API.

Both sides are this installed package (once as this interpreter, once as a directory on
``PYTHONPATH``): two runs of the same computation, so every status, objective and rally
collision must agree exactly (determinism is the point here), and the hard sets must be
what the script says they are."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import bimanual

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "compare.py"


@pytest.fixture(scope="module")
def cmp():
    spec = importlib.util.spec_from_file_location("bench_compare", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["bench_compare"] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_task_sets_are_what_they_say(cmp):
    sets = cmp.task_sets(400, 3)
    names = {s.name for s in sets}
    assert {"random-full-horizon/tracking", "random-last4-loose/full",
            "hard-near-trivial-last4/full", "hard-bound-full-horizon/tracking",
            "hard-large-z-last4/tracking"} <= names
    assert 340 <= sum(len(s) for s in sets) <= 420
    near = next(s for s in sets if s.name == "hard-near-trivial-full-horizon/tracking")
    tasks = [bimanual.TrackingTask(horizon=near.horizon, attention_dims=near.attention_dims,
                                   **{k: float(v[i]) for k, v in near.tasks.items()
                                      if k != "max_attention"}) for i in range(len(near))]
    ratio = np.array([abs(cmp._zero_input_miss(t)) / t.margin for t in tasks])
    assert np.all((ratio > 0.95) & (ratio < 1.05)) and np.mean(ratio > 1) > 0.8
    bound = next(s for s in sets if s.name == "hard-bound-last4/tracking")
    assert np.all(np.isfinite(bound.tasks["max_attention"]))


def test_the_same_version_twice_agrees_exactly(tmp_path):
    site = Path(bimanual.__file__).resolve().parents[1]  # the directory holding the package
    out = tmp_path / "cmp.json"
    run = subprocess.run([sys.executable, str(SCRIPT), sys.executable, str(site),
                          "--tasks", "60", "--reps", "1", "--rallies", "1", "--collisions", "3",
                          "--out", str(out)], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    data = json.loads(out.read_text())
    assert data["A"]["file"] == data["B"]["file"] == bimanual.__file__
    sm = data["optima"]["summary"]
    assert sm["n_tasks"] >= 50 and sm["status_changes"] == sm["worse"] == sm["better"] == 0
    assert sm["max_abs_rel_diff"] == 0.0
    assert all(r["A_iterations"] == r["B_iterations"] for r in data["optima"]["sets"])
    assert sum(r["A_iterations"] for r in data["optima"]["sets"]) > 0
    assert data["speed"]["cpu_ratio_A_over_B"] > 0
    rallies = data["rallies"]
    assert rallies["same_inputs"] and len(rallies["scenarios"]) == 7
    assert all(r["ending_changes"] == r["status_changes"] == 0
               and r["max_abs_rel_cost_diff"] == 0.0 for r in rallies["scenarios"].values())
    assert "all" in run.stdout and "rallies" in run.stdout


@pytest.mark.parametrize("args, field", [(["--tasks", "10"], "--tasks"),
                                         (["--collisions", "0"], "--collisions")])
def test_bad_arguments_exit_2_with_one_line(args, field):
    run = subprocess.run([sys.executable, str(SCRIPT), sys.executable, sys.executable, *args],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and field in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and "Traceback" not in run.stderr


def test_a_version_that_is_not_one_is_refused(tmp_path):
    run = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "nothing"),
                          sys.executable], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and "nothing" in run.stderr and "Traceback" not in run.stderr
