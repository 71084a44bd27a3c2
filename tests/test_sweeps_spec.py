"""Tests of ``bimanual.sweeps.spec``: sweep files parsed and validated into a
:class:`~bimanual.sweeps.SweepSpec`, its points generated lazily, one line naming the key of
every bad file or point."""

from __future__ import annotations

import tomllib
from importlib import resources

import numpy as np
import pytest
from sweep_helpers import tiny

from bimanual.sweeps import SweepError, load_sweep, parse_sweep

# ---------------------------------------------------------------- spec parsing


def test_tiny_spec_expands_to_the_grid():
    spec = parse_sweep(tiny(), "tiny.toml")
    assert spec.axes == ("asymmetry", "coordination.centering")
    assert (spec.n_points, spec.n_chunks) == (6, 3)
    pts = spec.points()
    assert [p["point"] for p in pts] == list(range(6))
    # last grid key fastest
    assert [(p["asymmetry"], p["coordination.centering"]) for p in pts[:3]] == [
        (0.0, 0.6), (0.0, 1.0), (1.0, 0.6)]
    cfgs = spec.configs()
    assert all(c.collisions == 3 and c.name == "strong-coordination" for c in cfgs)
    assert [c.centering for c in cfgs[:2]] == [0.6, 1.0]


def test_asymmetry_axis_sets_both_dampings_around_the_base_mean():
    base = {"name": "b", "left": {"damping": 2.0}, "right": {"damping": 1.0}}
    spec = parse_sweep({"base": base, "grid": {"asymmetry": [0.0, 1.0, 3.0]}}, "a.toml")
    got = [(c.left.damping, c.right.damping) for c in spec.configs()]
    assert got == [(1.5, 1.5), (2.0, 1.0), (3.0, 0.0)]  # d0 = 1.5, d0 ± a/2


def test_grid_times_random_times_scenarios_count_and_seed_determinism():
    data = {"scenarios": ["strong-coordination", "weak-coordination"],
            "grid": {"margin": [0.03, 0.05], "ball": {"toward": ["left", "right", "left"]}},
            "random": {"samples": 4, "seed": 7,
                       "ball.position": {"low": -0.5, "high": 0.5},
                       "left": {"position": {"low": 0.0, "high": 0.1}}}}
    spec = parse_sweep(data, "r.toml")
    # unquoted TOML dotted keys (nested tables) are flattened
    assert spec.axes == ("margin", "ball.toward", "ball.position", "left.position")
    assert spec.n_points == len(spec.configs()) == 2 * (2 * 3) * 4
    again = parse_sweep(data, "r.toml")
    assert spec.points() == again.points() and spec.spec_hash == again.spec_hash
    vals = spec.random_values()
    assert vals.shape == (4, 2)
    assert np.all((vals[:, 0] >= -0.5) & (vals[:, 0] <= 0.5))
    assert np.all((vals[:, 1] >= 0.0) & (vals[:, 1] <= 0.1))
    other = parse_sweep({**data, "random": {**data["random"], "seed": 8}}, "r.toml")
    assert not np.allclose(other.random_values(), vals)
    assert other.spec_hash != spec.spec_hash
    # fewer samples = a prefix of the same draws (quick runs preview the full sweep)
    few = parse_sweep({**data, "random": {**data["random"], "samples": 2}}, "r.toml")
    np.testing.assert_array_equal(few.random_values(), vals[:2])
    cfgs = spec.configs()
    pts = spec.points()
    assert cfgs[5].ball_position == pts[5]["ball.position"]
    assert {c.name for c in cfgs} == {"strong-coordination", "weak-coordination"}


BAD = [
    ({"colisions": 3}, "key 'colisions': unknown key"),
    ({"chunk_size": 0}, "key 'chunk_size'"),
    ({"collisions": True}, "key 'collisions'"),
    ({"grid": {"left": {"dampin": [1.0]}}}, "key 'grid.left.dampin': unknown scenario key"),
    ({"grid": {"margin": []}}, "key 'grid.margin'"),
    ({"grid": {"margin": [0.03, -1.0]}}, "key 'margin'"),
    # larger than twice the base damping (the calibrated 3.88 /step): a negative right hand
    ({"grid": {"asymmetry": [10.0]}}, "key 'right.damping'"),
    ({"grid": {"asymmetry": [1.0], "left.damping": [1.0]}}, "key 'grid.left.damping'"),
    ({"random": {"samples": 2, "ball.position": {"low": 1.0, "high": 0.0}}},
     "key 'random.ball.position.high'"),
    ({"random": {"samples": 2, "ball.position": {"low": 0.0}}},
     "key 'random.ball.position.high': required key is missing"),
    ({"random": {"samples": 2, "ball.position": {"low": True, "high": 1.0}}},
     "key 'random.ball.position.low'"),
    ({"random": {"ball.position": {"low": 0.0, "high": 1.0}}},
     "key 'random.samples': required key is missing"),
    ({"random": {"samples": 2, "bal.position": {"low": 0.0, "high": 1.0}}},
     "key 'random.bal.position': unknown scenario key"),
    ({"random": {"samples": 2}}, "key 'random'"),
    ({"base": "no-such-scenario"}, "key 'base': unknown scenario 'no-such-scenario'"),
    ({"base": {"horizon": 1}}, "key 'base.horizon'"),
    ({"scenarios": ["strong-coordination"]}, "key 'base': give exactly one"),
]


@pytest.mark.parametrize(("change", "expected"), BAD, ids=[b[1] for b in BAD])
def test_bad_sweeps_raise_one_line_naming_the_key(change, expected):
    with pytest.raises(SweepError) as err:
        parse_sweep(tiny(**change), "bad.toml")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("bad.toml")
    assert expected in msg


def test_invalid_point_names_point_values_and_key():
    with pytest.raises(SweepError, match=r'point 0 \(scenario="strong-coordination", '
                       r"asymmetry=10\.0.*key 'right\.damping'"):
        parse_sweep(tiny(grid={"asymmetry": [10.0]}), "bad.toml")


def test_shipped_sweeps():
    survival = load_sweep("survival", samples=3)
    assert len(survival.scenario_names) == 7 and survival.n_points == 21
    assert set(survival.axes) == {"ball.position", "ball.velocity", "left.position",
                                  "right.position"}
    raw = tomllib.loads((resources.files("bimanual.sweeps.files") / "survival.toml").read_text())
    assert raw["random"]["samples"] == 10000 and "seed" in raw["random"]
    grid = load_sweep("asymmetry-centering")
    assert grid.n_points == 7 * 11
    # handedness as in the hand-chosen scenarios: right hand 1.0, left 1.0 + asymmetry
    assert {(c.left.damping, c.right.damping) for c in grid.configs()} >= {(2.0, 1.0),
                                                                          (4.0, 1.0)}


# ---------------------------------------------------------------- lazy points, size limits


def _old_points(spec):
    """The points as the former eager implementation built them (independent reference)."""
    import itertools

    rand = (np.random.default_rng(spec.seed).random((spec.samples, len(spec.random)))
            if spec.random else np.zeros((1, 0)))
    low = np.array([r[1] for r in spec.random])
    high = np.array([r[2] for r in spec.random])
    rand = low + (high - low) * rand if spec.random else rand
    out = []
    for name, _ in spec.bases:
        for combo in itertools.product(*[v for _, v in spec.grid]):
            for row in rand:
                pt = {"point": len(out), "scenario": name}
                pt.update(zip([k for k, _ in spec.grid], combo, strict=True))
                pt.update(zip([k for k, _, _ in spec.random], (float(x) for x in row),
                              strict=True))
                out.append(pt)
    return out


def test_lazy_points_equal_the_eager_product_and_draws():
    data = {"scenarios": ["strong-coordination", "weak-coordination"],
            "grid": {"margin": [0.03, 0.05], "ball.toward": ["left", "right", "left"]},
            "random": {"samples": 7, "seed": 3, "ball.position": {"low": -0.5, "high": 0.5},
                       "left.position": {"low": 0.0, "high": 0.1}},
            "chunk_size": 5}
    spec = parse_sweep(data, "r.toml")
    ref = _old_points(spec)
    assert spec.points() == ref
    # any window, e.g. across sample, grid and scenario boundaries
    assert list(spec.iter_points(5, 40)) == ref[5:40]
    assert [p for c in range(spec.n_chunks) for p in spec.chunk_points(c)] == ref
    np.testing.assert_array_equal(spec.random_rows(3, 6), spec.random_values()[3:6])


def test_huge_grid_and_random_sweeps_stream_without_materialising():
    import time
    import tracemalloc

    grid = {k: [float(i) * 1e-3 for i in range(10)] for k in
            ("left.position", "right.position", "ball.position", "left.velocity",
             "right.velocity", "margin", "coordination.margin", "ball.velocity")}
    grid["margin"] = [0.03 + 1e-3 * i for i in range(10)]
    grid["coordination.margin"] = [0.03 + 1e-3 * i for i in range(10)]
    tracemalloc.start()
    t0 = time.perf_counter()
    spec = parse_sweep({"base": "strong-coordination", "grid": grid}, "big.toml")
    last = spec.chunk_points(spec.n_chunks - 1)
    random = parse_sweep({"base": "strong-coordination",
                          "random": {"samples": 10_000_000,
                                     "ball.position": {"low": -0.5, "high": 0.5}}}, "r.toml")
    mid = list(random.iter_points(5_000_000, 5_000_003))
    seconds = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert spec.n_points == 10**8 and last[-1]["point"] == 10**8 - 1
    assert last[-1]["margin"] == grid["margin"][-1]
    assert random.n_points == 10**7 and [p["point"] for p in mid] == [5_000_000 + i
                                                                      for i in range(3)]
    # draw 5,000,000 reached by advancing the stream: equal to drawing all the earlier ones
    full = np.random.default_rng(0).random(5_000_001)[-1]
    assert mid[0]["ball.position"] == pytest.approx(-0.5 + full)
    assert peak < 50e6 and seconds < 20


def test_sweep_size_limit_names_the_limit():
    grid = {k: [0.0] * 10 for k in ("left.position", "right.position", "ball.position",
                                    "left.velocity", "right.velocity", "ball.velocity")}
    data = {"scenarios": ["strong-coordination", "weak-coordination"], "grid": grid,
            "random": {"samples": 100, "ball.position": {"low": 0.0, "high": 0.1}}}
    data["grid"].pop("ball.position")
    data["grid"]["margin"] = [0.03] * 10
    with pytest.raises(SweepError, match=r"200,000,000 points, more than the limit of "
                       r"100,000,000"):
        parse_sweep(data, "huge.toml")


def test_huge_sweep_checks_each_chunk_when_it_is_built(monkeypatch):
    import bimanual.sweeps.spec as sw

    monkeypatch.setattr(sw, "FULL_VALIDATION_POINTS", 4)
    # each value is valid with the others' first values; horizon 3 x attention_dims 5 is not
    data = {"base": "strong-coordination", "chunk_size": 2,
            "grid": {"horizon": [10, 3, 4], "attention_dims": [2, 5, 1]}}
    spec = parse_sweep(data, "combo.toml")  # checks values, the first and the last chunk
    assert spec.n_points == 9 and not spec._configs
    assert len(spec.chunk_configs(1)[1]) == 2
    with pytest.raises(SweepError, match=r"point 4 .*horizon=3, attention_dims=5\).*"
                       r"key 'attention_dims'"):
        spec.chunk_configs(2)


def test_sweep_misspellings_get_the_closest_key():
    for change, expected in [
        ({"chunk_sise": 3}, "key 'chunk_sise': unknown key (did you mean 'chunk_size'?)"),
        ({"grid": {"left.dampng": [1.0]}},
         "key 'grid.left.dampng': unknown scenario key (did you mean 'left.damping'?)"),
        ({"random": {"samples": 2, "ball.position": {"low": 0.0, "hihg": 1.0}}},
         "key 'random.ball.position.hihg': unknown key (did you mean 'high'?)"),
        ({"base": "strong-coordinaton"},
         "unknown scenario 'strong-coordinaton' (did you mean 'strong-coordination'?)"),
        ({"chunk_size": "a"}, "key 'chunk_size': must be an integer, got 'a'"),
    ]:
        data = tiny(**change)
        if "chunk_sise" in change:
            del data["chunk_size"]
        with pytest.raises(SweepError) as err:
            parse_sweep(data, "bad.toml")
        assert expected in str(err.value) and "Input should" not in str(err.value)


def test_every_missing_sweep_key_is_named_at_once():
    data = tiny(random={"ball.position": {"low": 0.0}})
    with pytest.raises(SweepError) as err:
        parse_sweep(data, "bad.toml")
    assert ("keys 'random.samples', 'random.ball.position.high': required keys are missing"
            in str(err.value))


# ---------------------------------------------------------------- juggling axes

JUGGLING_BAD = [
    ({"juggling.balls": [6]}, "point 0 (scenario=\"strong-coordination\", juggling.balls=6): "
     "key 'juggling.balls': must be an integer in 1..5, got 6"),
    ({"juggling.balls": [2.5]}, "key 'juggling.balls'"),
    ({"juggling.capacity": [-1.0]}, "key 'juggling.capacity': must be a positive number"),
    ({"juggling.offsets": [[0, 10]]}, "key 'juggling.offsets': must be distinct modulo"),
    ({"juggling.offsets": [3]}, "key 'grid.juggling.offsets': values must be lists of integers"),
    ({"juggling.spacing": [0]}, "key 'grid.juggling.spacing': values must be integers >= 1"),
    ({"juggling.spacing": [2], "juggling.offsets": [[0, 2]]},
     "key 'grid.juggling.spacing': cannot be swept together with 'juggling.offsets'"),
]


@pytest.mark.parametrize(("grid", "expected"), JUGGLING_BAD, ids=[b[1][:40] for b in JUGGLING_BAD])
def test_bad_juggling_sweeps_raise_one_line_naming_the_key(grid, expected):
    with pytest.raises(SweepError) as err:
        parse_sweep({"name": "bad", "base": "strong-coordination", "grid": grid}, "bad.toml")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("bad.toml") and expected in msg
