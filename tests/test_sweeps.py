"""Tests of ``bimanual.sweeps`` (sweep files, Dask execution, resume) and ``bimanual sweep``."""

from __future__ import annotations

import json
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from helpers import cli_runner

distributed = pytest.importorskip("distributed")
pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")

from bimanual.cli import app  # noqa: E402
from bimanual.sweep_plots import plot_heatmaps  # noqa: E402
from bimanual.sweeps import (  # noqa: E402
    RESULT_COLUMNS,
    SweepError,
    load_results,
    load_sweep,
    parse_sweep,
    run_sweep,
)

runner = cli_runner()

# 6 points (3 x 2 grid), 3 collisions each, 3 chunks of 2.
TINY = """
name = "tiny"
base = "strong-coordination"
collisions = 3
chunk_size = 2

[grid]
asymmetry = [0.0, 1.0, 2.0]
"coordination.centering" = [0.6, 1.0]
"""


def tiny(**changes) -> dict:
    data = tomllib.loads(TINY)
    data.update(changes)
    return data


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def client():
    """A real in-process dask.distributed scheduler with one worker."""
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def process_cluster():
    """A separate scheduler and worker process (the ``--scheduler ADDRESS`` path)."""
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        yield cluster


@pytest.fixture(scope="module")
def reference(tmp_path_factory, client):
    """An uninterrupted run of TINY: (spec, table)."""
    out = tmp_path_factory.mktemp("ref")
    spec = parse_sweep(tiny(), "tiny.toml")
    run_sweep(spec, out, scheduler=client, progress=False)
    return spec, load_results(out)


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
    ({"grid": {"asymmetry": [4.0]}}, "key 'right.damping'"),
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
    with pytest.raises(SweepError, match=r"point 0 \(scenario='strong-coordination', "
                       r"asymmetry=4\.0.*key 'right\.damping'"):
        parse_sweep(tiny(grid={"asymmetry": [4.0]}), "bad.toml")


def test_shipped_sweeps():
    survival = load_sweep("survival", samples=3)
    assert len(survival.scenario_names) == 7 and survival.n_points == 21
    assert set(survival.axes) == {"ball.position", "ball.velocity", "left.position",
                                  "right.position"}
    raw = tomllib.loads((resources.files("bimanual.sweep_files") / "survival.toml").read_text())
    assert raw["random"]["samples"] == 10000 and "seed" in raw["random"]
    grid = load_sweep("asymmetry-centering")
    assert grid.n_points == 7 * 11
    # handedness as in the shipped scenarios: right hand 1.0, left 1.0 + asymmetry
    assert {(c.left.damping, c.right.damping) for c in grid.configs()} >= {(2.0, 1.0),
                                                                          (4.0, 1.0)}


# ---------------------------------------------------------------- execution on Dask


def test_tiny_sweep_on_a_real_scheduler(reference, client, tmp_path):
    spec, df = reference
    assert len(df) == 6 and list(df["point"]) == list(range(6))
    assert list(df.columns) == ["point", "chunk", "scenario", *spec.axes, *RESULT_COLUMNS]
    assert set(df["ended"]) <= {"completed", "miss", "infeasible"}
    assert (df["survived"] <= 3).all() and (df["attention_total"] >= df["attention_12"] - 1e-12
                                            ).all()
    assert list(df["chunk"]) == [0, 0, 1, 1, 2, 2]
    # a finished sweep reruns as a no-op
    out = tmp_path / "again"
    first = run_sweep(spec, out, scheduler=client, progress=False)
    second = run_sweep(spec, out, scheduler=client, progress=False)
    assert first.computed == (0, 1, 2) and first.skipped == ()
    assert second.computed == () and second.skipped == (0, 1, 2)
    pd.testing.assert_frame_equal(load_results(out), df)
    pd.testing.assert_frame_equal(second.to_frame(), df)  # SweepRun.to_frame
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["spec_hash"] == spec.spec_hash and meta["chunks"] == 3
    assert sorted(p.name for p in (out / "parts").iterdir()) == [
        "chunk-00000.parquet", "chunk-00001.parquet", "chunk-00002.parquet"]


def test_resume_after_interruption_computes_only_missing_chunks(reference, client, tmp_path):
    spec, ref = reference
    out = tmp_path / "run"

    class Interrupted(Exception):
        pass

    def stop(_chunk):
        raise Interrupted

    with pytest.raises(Interrupted):
        run_sweep(spec, out, scheduler=client, progress=False, on_chunk=stop)
    written = sorted(int(p.stem.split("-")[1]) for p in (out / "parts").glob("chunk-*"))
    assert len(written) == 1  # the first chunk to arrive was saved
    assert not list((out / "parts").glob(".*"))  # no temporary files left behind
    with pytest.warns(UserWarning, match="1 of 3 chunks"):
        assert len(load_results(out)) == 2
    resumed = run_sweep(spec, out, scheduler=client, progress=False)
    assert resumed.skipped == tuple(written)
    assert resumed.computed == tuple(i for i in range(3) if i not in written)
    pd.testing.assert_frame_equal(load_results(out), ref)
    # a deleted part is recomputed, and only it
    (out / "parts" / "chunk-00001.parquet").unlink()
    again = run_sweep(spec, out, scheduler=client, progress=False)
    assert again.computed == (1,) and again.skipped == (0, 2)
    pd.testing.assert_frame_equal(load_results(out), ref)


def test_spec_hash_guards_resume(reference, client, tmp_path):
    spec, _ = reference
    out = tmp_path / "guard"
    run_sweep(spec, out, scheduler=client, progress=False)
    other = parse_sweep(tiny(collisions=2), "tiny.toml")
    with pytest.raises(SweepError, match="holds results of a different sweep"):
        run_sweep(other, out, scheduler=client, progress=False)


def test_separate_scheduler_process_by_address(reference, process_cluster, tmp_path):
    spec, ref = reference
    run = run_sweep(spec, tmp_path / "p", scheduler=process_cluster.scheduler_address,
                    progress=False)
    assert run.computed == (0, 1, 2)
    pd.testing.assert_frame_equal(load_results(tmp_path / "p"), ref)


def test_default_local_cluster(tmp_path):
    spec = parse_sweep(tiny(chunk_size=3, grid={"asymmetry": [0.0, 1.0]}), "t.toml")
    run = run_sweep(spec, tmp_path / "d", workers=1, progress=True)
    assert run.computed == (0,) and len(load_results(tmp_path / "d")) == 2


def test_plot_heatmaps(reference):
    _, df = reference
    fig = plot_heatmaps(df, "asymmetry", "coordination.centering")
    axes = fig.get_axes()
    assert len(axes) == 4  # two heatmaps and their colour bars
    assert axes[0].get_xlabel() == "asymmetry"
    img = axes[0].get_images()[0].get_array()
    assert img.shape == (2, 3)
    with pytest.raises(ValueError, match="'nope' is not a column"):
        plot_heatmaps(df, "nope", "asymmetry")


def test_plot_heatmaps_into_given_axes(reference):
    from matplotlib.figure import Figure

    _, df = reference
    default = plot_heatmaps(df, "asymmetry", "coordination.centering")
    fig = Figure()
    a1, a2 = fig.subplots(2, 1)
    assert plot_heatmaps(df, "asymmetry", "coordination.centering", axes=(a1, a2)) is fig
    assert len(fig.axes) == 4 and fig._suptitle is None  # the two colour bars are added
    for ax, ref in zip((a1, a2), default.axes[:2], strict=True):
        np.testing.assert_array_equal(ax.get_images()[0].get_array(),
                                      ref.get_images()[0].get_array())


# ---------------------------------------------------------------- command line


def test_cli_runs_reports_and_plots(process_cluster, tmp_path):
    path = write(tmp_path, TINY)
    out = tmp_path / "out"
    args = ["sweep", str(path), "--out", str(out), "--scheduler",
            process_cluster.scheduler_address, "--quiet"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "6 points in 3 chunks (3 computed, 0 resumed)" in res.stdout
    assert "strong-coordination" in res.stdout
    assert (out / "summary.png").stat().st_size > 10_000
    res = runner.invoke(app, [*args, "--plot", "coordination.centering", "asymmetry"])
    assert res.exit_code == 0 and "(0 computed, 3 resumed)" in res.stdout
    # another spec into the same directory: exit 2, one line
    res = runner.invoke(app, [*args, "--collisions", "2"])
    assert res.exit_code == 2
    assert "different sweep" in res.stderr and res.stderr.count("\n") == 1


@pytest.mark.parametrize(("text", "extra", "expected"), [
    (TINY.replace("chunk_size", "chunk_sise"), [], "key 'chunk_sise': unknown key"),
    (TINY + "\n[random]\nsamples = 2\n", [], "key 'random'"),
    (TINY, ["--plot", "asymmetry", "left.damping"], "--plot: 'left.damping' is not a swept"),
    (TINY, ["--samples", "3"], "key 'random.samples'"),
    ("base = [", [], "not valid TOML"),
])
def test_cli_bad_input_exits_2_with_one_line(tmp_path, text, extra, expected):
    path = write(tmp_path, text)
    res = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "o"), *extra])
    assert res.exit_code == 2, res.output
    assert expected in res.stderr and res.stderr.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_cli_missing_file_exits_2(tmp_path):
    res = runner.invoke(app, ["sweep", str(tmp_path / "nope.toml")])
    assert res.exit_code == 2 and "no such sweep file" in res.stderr
