"""The vector-environment benchmark (bimanual.bench.env_rate)."""

from __future__ import annotations

import json
import math

import pytest

pytest.importorskip("gymnasium")

from bimanual.bench.env_rate import bench_env_rate  # noqa: E402


def test_rates_in_both_modes():
    stages = []
    res = bench_env_rate(quick=True, num_envs=4,
                         progress=lambda done, total, stage: stages.append(done / total))
    json.dumps(res, allow_nan=False)
    assert res["num_envs"] == 4 and set(res["modes"]) == {"attention", "control"}
    for row in res["modes"].values():
        assert row["env_steps"] == 4 * row["vector_steps"]
        for key in ("env_steps_per_s", "with_policy_steps_per_s"):
            assert math.isfinite(row[key]) and row[key] > 0
        assert 0 < row["policy_share"] < 1
    bp = res["batched_policy"]
    assert bp["speedup"] > 0 and bp["one_thread_speedup"] > 0 and bp["threads"] >= 1
    assert bp["max_action_difference"] < 1e-9  # the same actions, on any thread count
    assert stages[-1] == 1.0


def test_without_gymnasium_the_section_says_so(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_gym(name, *args, **kwargs):
        if name == "gymnasium":
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_gym)
    assert "gymnasium" in bench_env_rate(quick=True)["skipped"]


def test_bench_prints_the_section():
    from rich.console import Console

    from bimanual.bench.suite import machine_info
    from bimanual.cli.bench import _bench_tables

    res = {"meta": machine_info(), "env_rate": bench_env_rate(quick=True, num_envs=2),
           "targets": {}}
    console = Console(record=True, width=200)
    _bench_tables(res, console)
    text = console.export_text()
    assert "2 x bimanual/Pong-v0 (attention mode, sync)" in text
    assert "control mode" in text and "single policies" in text and "on one thread" in text
    skipped = {"meta": machine_info(), "env_rate": {"skipped": "needs gymnasium"},
               "targets": {}}
    _bench_tables(skipped, console)
    assert "env: skipped (needs gymnasium)" in console.export_text()
