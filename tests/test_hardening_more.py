"""Regression tests of a second hardening pass (issue 11, "what else can a user feed it?"):
output folders chosen by a file or unwritable for root, stdout encodings, help on a closed
pipe, calibrate's error line, and library arguments of the wrong kind."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from helpers import run_main

from bimanual._safeio import OutputError, check_output_dir
from bimanual.attention import (
    Coordination,
    SolverOptions,
    TrackingTask,
    solve_many,
)
from bimanual.rally import PaddleConfig, RallyConfig, simulate_rally
from bimanual.rally.scenarios import ScenarioError, parse_scenario

EXAMPLES = Path(str(resources.files("bimanual") / "examples"))


def one_line(text: str) -> bool:
    return text.count("\n") == 1 and text.endswith("\n") and "Traceback" not in text


def _cli(*args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bimanual.cli", *args],
                          stderr=subprocess.PIPE, timeout=120, **kwargs)


# ---------------------------------------------------------------- where results are written


SWEEP = '''name = "{name}"
scenarios = ["low-asymmetry"]
collisions = 2
[grid]
"ball.position" = [0.1]
'''


@pytest.mark.parametrize("name", ["{tmp}/outside", "../escape", "a/b"])
def test_a_sweep_name_that_is_a_path_does_not_choose_the_output_folder(tmp_path, monkeypatch,
                                                                       name):
    work = tmp_path / "work"
    work.mkdir()
    (work / "s.toml").write_text(SWEEP.format(name=name.format(tmp=tmp_path)))
    monkeypatch.chdir(work)
    before = set(tmp_path.rglob("*"))
    code, _, err = run_main("sweep", "s.toml", "--quiet")
    assert code == 2 and one_line(err), err
    assert "not a plain file name" in err and "--out DIR" in err
    assert set(tmp_path.rglob("*")) == before  # nothing created, inside or outside


def test_sweep_out_empty_is_refused_not_the_current_folder(tmp_path, monkeypatch):
    (tmp_path / "s.toml").write_text(SWEEP.format(name="t"))
    monkeypatch.chdir(tmp_path)
    code, _, err = run_main("sweep", "s.toml", "--out", "", "--quiet")
    assert code == 2 and one_line(err) and "--out: the folder name is empty" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_an_existing_folder_that_cannot_be_written_is_refused(tmp_path, monkeypatch):
    # root passes os.access on a read-only mount; only a real probe finds out
    import errno
    import tempfile

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(tempfile, "mkdtemp", read_only)
    with pytest.raises(OutputError, match=r"--out: folder '.*' is not writable \(Read-only"):
        check_output_dir(tmp_path, "--out")


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc")
@pytest.mark.parametrize("argv", [["reproduce", "--out", "/proc", "--no-animations"],
                                  ["calibrate", "--out", "/proc", "--quiet"],
                                  ["calibrate", "--out", "/proc"]])
def test_reproduce_and_calibrate_into_proc_exit_2_before_any_work(argv):
    code, _, err = run_main(*argv)
    assert code == 2 and one_line(err) and "'/proc': it is a system folder" in err, err


def test_calibrate_errors_are_one_line_with_the_progress_bar_on(tmp_path):
    # the progress bar (not --quiet) printed an empty line before the message
    for argv in (["--out", ""], ["--out", str(tmp_path / "c"), "--reading", "margin=nan"]):
        code, _, err = run_main("calibrate", *argv)
        assert code == 2 and one_line(err), (argv, err)


@pytest.mark.parametrize("argv", [["calibrate", "--out", "{tmp}", "--seed", str(2**32)],
                                  ["calibrate", "--out", "{tmp}", "--seed", str(10**20)],
                                  ["bench", "--seed", "-1", "--out", "{tmp}/b.json"]])
def test_seeds_out_of_range_are_usage_errors(tmp_path, argv):
    code, _, err = run_main(*(a.format(tmp=tmp_path / "o") for a in argv))
    assert code == 2 and one_line(err) and "'--seed'" in err, err


# ---------------------------------------------------------------- stdout oddities


def test_a_stdout_that_cannot_encode_the_text_escapes_it(tmp_path):
    text = (EXAMPLES / "my-scenario.toml").read_text(encoding="utf-8")
    path = tmp_path / "u.toml"
    path.write_text(text.replace('name = "my-scenario"', 'name = "süß—λ"'), encoding="utf-8")
    env = {**os.environ, "PYTHONIOENCODING": "ascii"}
    res = _cli("rally", str(path), "--collisions", "2", stdout=subprocess.PIPE, env=env)
    assert res.returncode == 0, res.stderr
    assert res.stdout.decode("ascii").startswith("s\\xfc\\xdf\\u2014\\u03bb: ")
    # a scenario file is printed as it is (TOML is UTF-8): > file is an exact copy
    res = _cli("scenarios", "show", "low-asymmetry", stdout=subprocess.PIPE, env=env)
    shipped = resources.files("bimanual") / "rally" / "scenarios" / "low-asymmetry.toml"
    assert res.returncode == 0 and res.stdout == shipped.read_bytes()
    assert "§".encode() in res.stdout


@pytest.mark.parametrize("argv", [[], ["--help"], ["--version"], ["track", "--help"]])
def test_help_and_version_on_a_closed_pipe_are_quiet(argv):
    read, write = os.pipe()
    os.close(read)  # the reader is gone before anything is written
    try:
        res = _cli(*argv, stdout=write)
    finally:
        os.close(write)
    assert res.returncode == 1 and res.stderr == b"", res.stderr.decode()


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("argv", [[], ["--help"], ["--version"]])
def test_help_and_version_on_a_full_disk_are_one_line(argv):
    with open("/dev/full", "w") as full:
        res = _cli(*argv, stdout=full)
    err = res.stderr.decode()
    assert res.returncode == 1 and one_line(err) and "cannot write the output" in err, err


# ---------------------------------------------------------------- library arguments


@pytest.mark.parametrize("estimate", [[1], {}, None, 3])
def test_coordination_estimate_of_the_wrong_type_names_the_field(estimate):
    with pytest.raises(ValueError, match=r"coordination\.estimate: must be one of"):
        Coordination(1.0, 1.0, 0.1, estimate=estimate)


@pytest.mark.parametrize("tasks", [TrackingTask(), 5, None, "abc", {"horizon": 10}])
def test_solve_many_names_a_tasks_argument_that_is_not_a_sequence(tasks):
    with pytest.raises(TypeError, match=r"solve_many: tasks must be a sequence of TrackingTask"):
        solve_many(tasks)


def test_solve_many_takes_any_iterable_and_names_bad_coordinations():
    task = TrackingTask()
    coord = Coordination(1.0, 1.0, 0.1)
    assert solve_many([]) == [] and solve_many(()) == []
    gen = solve_many(TrackingTask() for _ in range(2))
    assert [r.cost for r in gen] == [r.cost for r in solve_many((task, task))]
    with pytest.raises(TypeError, match=r"coordinations must be a sequence of Coordination"):
        solve_many([task], coord)
    with pytest.raises(TypeError, match=r"coordinations must be a sequence of Coordination"):
        solve_many([task], 5)


@pytest.mark.parametrize("value", ["x", math.nan, 1.5, True])
def test_solve_many_large_threshold_must_be_an_integer(value):
    with pytest.raises(TypeError, match=r"large_threshold must be an integer or None"):
        solve_many([TrackingTask(), TrackingTask()], large_threshold=value)
    with pytest.raises(TypeError, match=r"large_threshold must be an integer or None"):
        solve_many([TrackingTask()], large_threshold=value)


@pytest.mark.parametrize("kw, field", [({"tolerance": "x"}, "tolerance"),
                                       ({"tolerance": None}, "tolerance"),
                                       ({"tolerance": True}, "tolerance"),
                                       ({"backend": ["python"]}, "backend"),
                                       ({"max_iterations": 2.5}, "max_iterations")])
def test_solver_options_of_the_wrong_type_name_the_field(kw, field):
    with pytest.raises(ValueError, match=rf"SolverOptions\.{field} must be"):
        SolverOptions(**kw)


@pytest.mark.parametrize("kw, error, pattern", [
    ({"ball_position": "x"}, ValueError, r"ball\.position: must be a number, got str"),
    ({"ball_position": None}, ValueError, r"ball\.position: must be a number"),
    ({"ball_velocity": math.nan}, ValueError, r"ball\.velocity: must be a finite number"),
    ({"ball_position": 10**400}, ValueError, r"ball\.position: must be a finite number"),
    ({"ball_position": True}, ValueError, r"ball\.position: must be a number, got bool"),
    ({"left": None}, TypeError, r"RallyConfig\.left must be a PaddleConfig, got NoneType"),
    ({"right": {"damping": 1.0}}, TypeError, r"RallyConfig\.right must be a PaddleConfig"),
    ({"left": PaddleConfig(damping=math.nan)}, ValueError, r"left\.damping: must be a finite"),
    ({"right": PaddleConfig(position="x")}, ValueError, r"right\.position: must be a number"),
    ({"coordination": "no"}, ValueError, r"RallyConfig\.coordination must be True or False"),
])
def test_rally_config_fields_of_the_wrong_kind_are_named(kw, error, pattern):
    with pytest.raises(error, match=pattern):
        RallyConfig(**kw)


def test_rally_config_keeps_numpy_booleans_and_names_scenario_paddle_keys():
    assert RallyConfig(coordination=np.bool_(False)).coordination is False
    with pytest.raises(ScenarioError):  # the scenario path still names its own keys
        parse_scenario({"name": "x", "left": {"damping": -1.0}})


def test_simulate_rally_options_must_be_solver_options():
    with pytest.raises(TypeError, match=r"options must be a SolverOptions or None, got int"):
        simulate_rally(RallyConfig(collisions=1), options=5)
