"""Regression tests of the hardening of issue 11: limits, messages, safe output, library."""

from __future__ import annotations

import json
import os
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from helpers import cli_runner, example_task, run_main

import bimanual
from bimanual import cli
from bimanual._safeio import (
    OutputError,
    atomic_path,
    atomic_write_text,
    check_output_dir,
    check_output_file,
    read_limited,
)
from bimanual.attention.problems import MAX_HORIZON
from bimanual.cli import app
from bimanual.rally.scenarios import ScenarioError, load_scenario
from bimanual.results import Status, cli_message

runner = cli_runner()
EXAMPLE = Path(str(resources.files("bimanual") / "examples" / "task.json"))


def one_line(text: str) -> bool:
    return text.count("\n") == 1 and text.endswith("\n") and "Traceback" not in text


def scenario(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ---------------------------------------------------------------- scenarios: limits, messages


def test_scenario_horizon_limit_names_the_key_and_the_limit(tmp_path):
    path = scenario(tmp_path, 'name = "x"\nhorizon = 100000\n')
    res = runner.invoke(app, ["rally", str(path)])
    assert res.exit_code == 2 and one_line(res.stderr)
    assert "key 'horizon'" in res.stderr and f"<= {MAX_HORIZON}" in res.stderr
    assert MAX_HORIZON == 5000


def test_scenario_horizon_2_with_coordination_names_the_key(tmp_path):
    with pytest.raises(ScenarioError, match=r"key 'horizon': must be >= 3 when coordination"):
        load_scenario(scenario(tmp_path, 'name = "x"\nhorizon = 2\n'))
    # without coordination horizon 2 is allowed (and infeasible unless already hit)
    cfg = load_scenario(scenario(tmp_path, 'name = "x"\nhorizon = 2\n[coordination]\n'
                                 'enabled = false\n', "n.toml"))
    assert cfg.horizon == 2


@pytest.mark.parametrize(("text", "fragment"), [
    ("a = " + "[" * 5000 + "]" * 5000, "nested too deeply"),
    ('name = "x"\n' + "k" * 100_000 + " = 1\n", "unknown key"),
    ("\x00\xff garbage", "not a UTF-8"),
    ("", "key 'name': required key is missing"),
    ('name = "x"\nmargin = nan\n', "key 'margin': must be a finite number"),
    ('name = "x"\nmargin = -0.0\n', "key 'margin'"),
    ('name = "x"\n"\u00e9\u00e8" = 1\n', "unknown key"),
    ('name = "x"\ncollisions = ' + "1" * 5001 + "\n", "an integer has too many digits"),
])
def test_bad_scenario_files_exit_2_one_line(tmp_path, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_bytes(text.encode("utf-8", "surrogateescape") if "\xff" not in text
                     else b"\x00\xff garbage")
    res = runner.invoke(app, ["rally", str(path)])
    assert res.exit_code == 2, res.output
    assert fragment in res.stderr and one_line(res.stderr)
    assert len(res.stderr) < 400  # a 100,000-character key is cut


@pytest.mark.parametrize("path", ["/dev/zero", "/tmp", ""])
def test_special_scenario_paths_exit_2_fast(path):
    res = runner.invoke(app, ["rally", path])
    assert res.exit_code == 2 and one_line(res.stderr)


def test_scenario_with_a_byte_order_mark_loads(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbfname = \"bom\"\ncollisions = 2\n")
    assert load_scenario(path).name == "bom"


def test_read_limited_refuses_large_and_endless_files(tmp_path):
    big = tmp_path / "big"
    big.write_bytes(b"x" * 101)
    with pytest.raises(ValueError, match="larger than the 100 bytes limit of a file"):
        read_limited(big, 100, ValueError)
    with pytest.raises(ValueError, match="larger than"):
        read_limited("/dev/zero", 1 << 20, ValueError)


# ---------------------------------------------------------------- --animate, option errors


@pytest.mark.parametrize(("target", "fragment"), [
    ("", "the file name is empty"),
    ("/dev/null/x.gif", "'/dev/null' is a file, not a folder"),
    ("{tmp}/missing/x.gif", "does not exist"),
    ("{tmp}/x.png", "ending in .gif"),
    ("{tmp}/dir.gif", "is a folder"),
])
def test_animate_target_checked_before_simulating(tmp_path, monkeypatch, target, fragment):
    import bimanual.rally.simulator as rally_mod

    (tmp_path / "dir.gif").mkdir()

    def never(*a, **k):
        raise AssertionError("simulated before checking --animate")

    monkeypatch.setattr(rally_mod, "simulate_rally", never)
    res = runner.invoke(app, ["rally", "strong-coordination", "--animate",
                              target.format(tmp=tmp_path)])
    assert res.exit_code == 2, res.output
    assert fragment in res.stderr and one_line(res.stderr)


@pytest.mark.parametrize("argv", [
    ["rally", "strong-coordination", "--collisions", "0"],
    ["rally", "strong-coordination", "--bogus"],
    ["rally"],
    ["track", EXAMPLE.as_posix(), "--json", "extra"],
    ["nope"],
])
def test_option_errors_are_one_line_exit_2(argv):
    code, out, err = run_main(*argv)
    assert code == 2 and one_line(err), err
    assert "╭" not in err and "see 'bimanual" in err


def test_main_success_and_help():
    code, out, err = run_main("--version")
    assert code == 0 and bimanual.__version__ in out and err == ""
    code, out, _ = run_main("rally", "--help")
    assert code == 0 and "--collisions" in out


# ---------------------------------------------------------------- tables off a terminal


def test_tables_are_not_cut_when_stdout_is_not_a_terminal(tmp_path):
    res = runner.invoke(app, ["rally", "strong-coordination", "--collisions", "2"])
    assert res.exit_code == 0, res.output
    assert "attention q_p'q_p" in res.stdout and "…" not in res.stdout
    lines = tmp_path / "t.jsonl"
    lines.write_text(EXAMPLE.read_text().replace("\n", " ") + "\n")
    res = runner.invoke(app, ["track", str(lines)])
    assert res.exit_code == 0 and "max q / message" in res.stdout and "…" not in res.stdout


# ---------------------------------------------------------------- messages of results


def test_not_converged_message_gives_command_line_advice(tmp_path, monkeypatch):
    msg = Status.NOT_CONVERGED.default_message
    assert "SolverOptions.max_iterations" in msg  # the library's advice (Python users)
    assert "SolverOptions.max_iterations" not in cli_message(msg)
    assert "command line" in cli_message(msg)
    real = cli.track._solve_one

    def not_converged(path):
        from dataclasses import replace

        return replace(real(path), status=Status.NOT_CONVERGED, message=msg)

    monkeypatch.setattr(cli.track, "_solve_one", not_converged)
    for extra in ([], ["--json"]):
        res = runner.invoke(app, ["track", str(EXAMPLE), *extra])
        assert res.exit_code == 0, res.output
        assert "not_converged" in res.stdout
        assert "SolverOptions.max_iterations" not in res.stdout


def test_a_miss_just_over_the_margin_does_not_claim_optimal(monkeypatch):
    import bimanual.rally.simulator as rally_mod

    real = rally_mod.solve_arrays

    def edge(tasks, coords, options, **kwargs):  # the plan lands 1e-9 m outside the margin
        res = real(tasks, coords, options, **kwargs)
        y_n = tasks.ball_trajectory()[:, -1]
        res.paddle_position[:, -1] = y_n - (tasks.margin + 1e-9)
        return res

    monkeypatch.setattr(rally_mod, "solve_arrays", edge)
    cfg = load_scenario("strong-coordination")
    res = rally_mod.simulate_rally(cfg, collisions=2)
    assert res.ended == "miss"
    assert "Optimal" not in res.message and "KKT" not in res.message
    assert "only within its tolerance" in res.message and "1e-09 m short" in res.message


# ---------------------------------------------------------------- library


def test_tracking_task_huge_integer_is_a_task_error():
    for value in (10**400, 10**5000, -(10**400)):
        with pytest.raises(bimanual.TaskError, match="paddle.position: must be a finite"):
            bimanual.TrackingTask(paddle_position=value)


def test_solve_many_names_a_wrong_argument():
    with pytest.raises(TypeError, match=r"tasks\[0\] must be a TrackingTask, got dict"):
        bimanual.solve_many([{"horizon": 10}])
    task = bimanual.TrackingTask()
    with pytest.raises(TypeError, match=r"coordinations\[0\] must be a Coordination"):
        bimanual.solve_many([task], [{"margin": 1}])


def test_a_single_solve_names_its_wrong_argument():
    with pytest.raises(TypeError, match=r"^solve_tracking: task must be a TrackingTask, got "
                                        r"dict"):
        bimanual.solve_tracking({"horizon": 10})  # type: ignore[arg-type]
    task = bimanual.TrackingTask()
    with pytest.raises(TypeError, match=r"^solve_attention: coordination must be a "
                                        r"Coordination or None, got dict"):
        bimanual.solve_attention(task, {"margin": 1})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^solve_tracking: coupling must be a Coupling or "
                                        r"None, got float"):
        bimanual.solve_tracking(task, coupling=0.5)  # type: ignore[arg-type]


def test_duplicate_nested_key_names_the_dotted_path(tmp_path):
    text = EXAMPLE.read_text().replace('"position"', '"position": 1, "position"', 1)
    path = tmp_path / "dup.json"
    path.write_text(text)
    res = runner.invoke(app, ["track", str(path)])
    assert res.exit_code == 2 and one_line(res.stderr)
    assert "field 'paddle.position': duplicate key" in res.stderr


# ---------------------------------------------------------------- atomic, symlink-safe output


def test_atomic_write_replaces_a_symlink_and_never_writes_through_it(tmp_path):
    outside = tmp_path / "outside.txt"
    outside.write_text("precious")
    link = tmp_path / "out.txt"
    link.symlink_to(outside)
    atomic_write_text(link, "new")
    assert outside.read_text() == "precious"
    assert not link.is_symlink() and link.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt", "outside.txt"]


def test_atomic_path_leaves_nothing_when_the_writer_fails(tmp_path):
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError
    assert target.read_bytes() == b"old" and os.listdir(tmp_path) == ["a.bin"]


def test_output_path_checks(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        check_output_dir(tmp_path / "file" / "sub")
    with pytest.raises(OutputError, match="exists and is not a folder"):
        check_output_dir(tmp_path / "file")
    with pytest.raises(OutputError):
        check_output_dir("/proc/bimanual-test")
    with pytest.raises(OutputError, match="is a folder"):
        check_output_file(tmp_path, "--out")
    assert check_output_dir(tmp_path / "new", create=True).is_dir()


def test_bench_out_checked_before_running(tmp_path, monkeypatch):
    import bimanual.bench.suite as bench_mod

    monkeypatch.setattr(bench_mod, "run_benchmarks", lambda **k: pytest.fail("ran"))
    res = runner.invoke(app, ["bench", "--quick", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "is a folder" in res.stderr and one_line(res.stderr)


# ---------------------------------------------------------------- reproduce --out


@pytest.fixture
def no_work(monkeypatch):
    import bimanual.studies.reproduce as rep

    monkeypatch.setattr(rep, "shipped_scenarios", lambda: pytest.fail("started working"))


def test_reproduce_refuses_a_users_file_before_any_work(tmp_path, no_work):
    (tmp_path / "REPORT.md").write_text("my notes")
    res = runner.invoke(app, ["reproduce", "--out", str(tmp_path)])
    assert res.exit_code == 2 and one_line(res.stderr), res.output
    assert "REPORT.md' exists and was not written by bimanual reproduce" in res.stderr
    assert "--force" in res.stderr
    assert (tmp_path / "REPORT.md").read_text() == "my notes"


def test_reproduce_refuses_symlinks(tmp_path, no_work):
    outside = tmp_path / "outside"
    outside.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "data").symlink_to(outside)
    res = runner.invoke(app, ["reproduce", "--out", str(out)])
    assert res.exit_code == 2 and "symbolic link" in res.stderr and one_line(res.stderr)
    (out / "data").unlink()
    (out / "table2.md").symlink_to(outside / "victim.md")
    res = runner.invoke(app, ["reproduce", "--out", str(out)])
    assert res.exit_code == 2 and "symbolic link" in res.stderr


@pytest.mark.parametrize("where", ["under-file", "proc"])
def test_reproduce_out_under_a_file_or_in_proc_exits_2(tmp_path, no_work, where):
    (tmp_path / "f").write_text("x")
    out = tmp_path / "f" / "o" if where == "under-file" else Path("/proc/bimanual-test")
    res = runner.invoke(app, ["reproduce", "--out", str(out)])
    assert res.exit_code == 2 and res.stderr.startswith("--out: ") and one_line(res.stderr)


def test_reproduce_writer_records_what_it_wrote_and_respects_force(tmp_path):
    from bimanual.studies.reproduce import MANIFEST, _Out, check_out

    out = _Out(tmp_path, force=False)
    out.text("REPORT.md", "generated")
    out.rows("table2.csv", [["a", "b"], [1, 2]])
    record = json.loads((tmp_path / MANIFEST).read_text())["files"]
    assert set(record) == {"REPORT.md", "table2.csv"}
    check_out(tmp_path)  # its own files may be rewritten
    _Out(tmp_path, force=False).text("REPORT.md", "again")
    (tmp_path / "REPORT.md").write_text("edited by the user")
    with pytest.raises(OutputError, match="was changed since"):
        check_out(tmp_path)
    with pytest.raises(OutputError, match="was changed since"):
        _Out(tmp_path, force=False).text("REPORT.md", "x")
    outside = tmp_path.parent / f"{tmp_path.name}-victim.txt"
    outside.write_text("precious")
    (tmp_path / "REPORT.md").unlink()
    (tmp_path / "REPORT.md").symlink_to(outside)
    check_out(tmp_path, force=True)
    _Out(tmp_path, force=True).text("REPORT.md", "forced")
    assert outside.read_text() == "precious"
    assert not (tmp_path / "REPORT.md").is_symlink()
    assert (tmp_path / "REPORT.md").read_text() == "forced"


def test_unexpected_numbers_in_tasks(tmp_path):
    base = json.loads(EXAMPLE.read_text())
    for value in ("1e999", "-0.0", "1" * 5001, "NaN"):
        text = json.dumps(base).replace('"position": ' + json.dumps(base["paddle"]["position"]),
                                        '"position": ' + value, 1)
        path = tmp_path / "t.json"
        path.write_text(text)
        res = runner.invoke(app, ["track", str(path), "--json"])
        assert res.exit_code in (0, 2), (value, res.output)
        if res.exit_code == 2:
            assert one_line(res.stderr)
        else:
            assert np.isfinite(json.loads(res.stdout)["cost"])


@pytest.mark.parametrize("suffix", ["", ".jsonl", ".parquet"])
def test_a_path_too_long_is_not_echoed_whole(suffix):
    """A 5,000-character path (found by the fuzz suite) gets one short line, exit 2."""
    code, out, err = run_main("track", "a" * 5000 + suffix)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and len(err) < 400, err[:100]
    assert "File name too long" in err or "cannot read" in err, err


# ---------------------------------------------------------------- found past the list (stop 19)


def _task_text(**changes: object) -> str:
    return json.dumps(example_task(**changes))


@pytest.mark.parametrize("suffix", [".json", ".jsonl"])
def test_out_that_is_the_input_file_is_refused(tmp_path, suffix):
    src = tmp_path / f"tasks{suffix}"
    src.write_text(_task_text() + "\n")
    before = src.read_text()
    code, out, err = run_main("track", str(src), "--out", str(src))
    assert code == 2 and one_line(err) and "is the input file" in err
    assert src.read_text() == before
    # the same file by another name
    code, _, err = run_main("track", str(src), "--out", str(tmp_path / "." / src.name))
    assert code == 2 and "is the input file" in err and src.read_text() == before


@pytest.mark.parametrize("field, value, fragment", [
    ("ball.position", 1e300, "must be within ±100000 (the input limit), got 1e+300"),
    ("paddle.velocity", -1e300, "within ±100000"),
    ("damping", 1e308, "must be <= 1e+06"),
    ("control_penalty", 5e-324, "must be in 1e-12..1e+12"),
    ("margin", 5e-324, "must be >= 1e-12"),
])
def test_values_beyond_the_input_limits_exit_2_naming_the_field(tmp_path, field, value,
                                                                 fragment):
    """A ball at 1e300 m overflowed E and printed ``nan``; a subnormal penalty or margin gave
    a wrong "out of reach" verdict. Task files (one task and batches) refuse them."""
    one = tmp_path / "t.json"
    one.write_text(_task_text(**{field.replace(".", "__"): value}))
    code, out, err = run_main("track", str(one))
    assert code == 2 and one_line(err) and f"field '{field}'" in err and fragment in err
    batch = tmp_path / "t.jsonl"
    batch.write_text(_task_text() + "\n" + _task_text(**{field.replace(".", "__"): value}) + "\n")
    res = runner.invoke(app, ["track", str(batch), "--json"])
    lines = [json.loads(x) for x in res.stdout.splitlines()]
    assert res.exit_code == 2 and [x["status"] for x in lines] == ["optimal", "invalid"]
    assert f"field '{field}'" in lines[1]["message"] and "nan" not in res.stdout.lower()


@pytest.mark.parametrize("text, key", [
    ("[ball]\nposition = 1e300\n", "ball.position"),
    ("[left]\ndamping = 1e308\n", "left.damping"),
    ("[right]\ncontrol_penalty = 5e-324\n", "right.control_penalty"),
    ("margin = 1e-300\n", "margin"),
])
def test_scenario_values_beyond_the_input_limits_exit_2(tmp_path, text, key):
    path = scenario(tmp_path, 'name = "x"\n' + text)
    code, out, err = run_main("rally", str(path))
    assert code == 2 and one_line(err) and f"key '{key}'" in err and out == ""


def test_an_overflowing_task_says_so_in_words_not_nan():
    """The library still accepts a ball at 1e300 m; its message names the overflow."""
    res = bimanual.solve_tracking(bimanual.TrackingTask(
        horizon=10, damping=1.0, control_penalty=1.0, margin=0.03, paddle_position=0.0,
        paddle_velocity=0.0, ball_position=1e300, ball_velocity=0.05))
    assert res.status is Status.INFEASIBLE
    assert "not finite" in res.message and "nan" not in res.message.lower()


def test_table_cells_never_print_nan():
    assert cli._shared._g(float("nan"), ".4g") == cli._shared._g(float("inf"), ".6g") == "n/a"
    assert cli._shared._g(0.123456789, ".4g") == "0.1235"


def test_control_characters_of_a_scenario_name_are_escaped(tmp_path):
    path = scenario(tmp_path, 'name = "a\\tb\\u001b[31mred"\ncollisions = 1\n')
    code, out, err = run_main("rally", str(path))
    assert code == 0, err
    assert "\x1b" not in out and "\t" not in out and "\\x1b[31mred" in out


def test_parquet_out_without_pyarrow_is_refused_before_solving(tmp_path, monkeypatch):
    import sys

    from bimanual.io import batchio

    src = tmp_path / "t.jsonl"
    src.write_text(_task_text() + "\n")
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow -> ImportError
    monkeypatch.setattr(batchio, "solve_table", lambda *a: pytest.fail("solved first"))
    code, out, err = run_main("track", str(src), "--out", str(tmp_path / "r.parquet"))
    assert code == 2 and one_line(err) and err.startswith("--out:") and "pyarrow" in err


def test_an_import_error_of_the_package_itself_stays_an_internal_error():
    def broken() -> None:
        import bimanual.no_such_module  # noqa: F401

    code, out, err = run_main_guarded(broken)
    assert code == 1 and "internal error" in err
    assert not cli._shared._optional(ModuleNotFoundError("x", name="bimanual.no_such_module"))
    assert cli._shared._optional(ModuleNotFoundError("x", name="distributed.comm"))
    assert cli._shared._optional(ImportError("needs CasADi: pip install bimanual[reference]"))
    assert not cli._shared._optional(ImportError("cannot import name 'x' from 'bimanual.io'"))


def run_main_guarded(fn) -> tuple[int, str, str]:
    """``fn`` wrapped as a command (:func:`bimanual.cli.guarded`): (code, stdout, stderr)."""
    import contextlib
    import io

    import typer

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            cli.guarded(fn)()
            code = 0
        except typer.Exit as exc:
            code = exc.exit_code
    return code, out.getvalue(), err.getvalue()


def test_the_cli_leaves_numpy_error_settings_as_they_were():
    before = np.geterr()
    run_main("scenarios")
    assert np.geterr() == before


def test_a_missing_optional_package_is_one_line_with_its_extra(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "casadi", None)
    code, out, err = run_main("bench", "--quick")
    assert code == 2 and one_line(err) and "bimanual[reference]" in err
    msg = cli._shared._missing_module(ModuleNotFoundError("No module named 'distributed'",
                                                  name="distributed"))
    assert "'distributed'" in msg and "bimanual[sweep]" in msg


@pytest.mark.parametrize("value", ["5001", "99999999999999999999", "10,,20", "1", "-5",
                                   "10,10"])
def test_bench_horizons_are_bounded(value):
    for option in ("--horizons", "--large-horizons"):
        code, out, err = run_main("bench", "--quick", option, value)
        assert code == 2 and one_line(err) and option in err, (option, value, err)


def test_a_bad_calibration_reading_prints_exactly_one_line(tmp_path):
    code, out, err = run_main("calibrate", "--out", str(tmp_path / "c"), "--reading", "bogus")
    assert code == 2 and one_line(err) and err.startswith("--reading:")


def test_out_under_a_file_says_it_is_a_file(tmp_path):
    code, out, err = run_main("track", str(EXAMPLE), "--out", str(EXAMPLE / "x.json"))
    assert code == 2 and one_line(err) and "is a file, not a folder" in err


def _cli(*args: str, **kwargs):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "bimanual.cli", *args],
                          stderr=subprocess.PIPE, timeout=120, **kwargs)


def test_a_closed_pipe_is_quiet(tmp_path):
    import subprocess
    import sys

    many = tmp_path / "many.jsonl"  # a table larger than a pipe's buffer
    many.write_text("".join(_task_text(ball__position=0.001 * i) + "\n"
                            for i in range(2000)))
    for args in (["track", str(many)], ["rally", "weak-coordination", "--json"]):
        p = subprocess.Popen([sys.executable, "-m", "bimanual.cli", *args],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        p.stdout.read(1)
        p.stdout.close()
        assert p.wait(timeout=120) in (0, 1) and p.stderr.read() == b"", args


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_disk_on_stdout_is_one_line_not_an_internal_error():
    with open("/dev/full", "w") as full:
        res = _cli("track", str(EXAMPLE), "--json", stdout=full)
    err = res.stderr.decode()
    assert res.returncode == 1 and one_line(err)
    assert "cannot write the output" in err and "internal error" not in err


def test_a_closed_stdout_is_one_line():
    res = _cli("scenarios", stdout=None, preexec_fn=lambda: os.close(1))
    err = res.stderr.decode()
    assert res.returncode == 1 and one_line(err) and "standard output is closed" in err


def test_a_long_compiled_call_yields_to_ctrl_c():
    """Ctrl-C (KeyboardInterrupt in the main thread) reached a batch only when its compiled
    call returned (18 s for 40 tasks of N = 2000). Such calls run in a worker thread while
    the main thread waits, so the interrupt is raised at once."""
    import _thread
    import signal
    import threading
    import time

    from bimanual.attention import solver
    from bimanual.attention.solver import _interruptible

    # Python's own SIGINT handler, which interrupt_main needs (a job started in the
    # background of a non-interactive shell inherits SIGINT ignored, and then
    # interrupt_main does nothing)
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    t0 = time.perf_counter()
    try:
        with pytest.raises(KeyboardInterrupt):
            threading.Timer(0.2, _thread.interrupt_main).start()
            _interruptible(time.sleep, 1.5)  # releases the GIL, as the compiled method does
    finally:
        signal.signal(signal.SIGINT, old)
    assert time.perf_counter() - t0 < 1.2
    # the abandoned worker is waited for before the next call (no two parallel regions)
    assert len(solver._ABANDONED) == 1 and not solver._ABANDONED[0].is_set()
    assert _interruptible(divmod, 7, 2) == (3, 1)
    assert solver._ABANDONED == [] and time.perf_counter() - t0 >= 1.5
    with pytest.raises(ZeroDivisionError):
        _interruptible(divmod, 1, 0)


def test_the_worker_keeps_the_callers_numba_thread_count():
    import numba

    from bimanual.attention.solver import _interruptible

    assert _interruptible(numba.get_num_threads, threads=1) == 1


def test_ctrl_c_stops_a_long_batch_promptly(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from bimanual.attention import solver

    solver.compile_now()  # the child loads the compiled solver from the cache (no compile)
    src = tmp_path / "long.jsonl"
    src.write_text("".join(_task_text(horizon=3000, ball__position=0.3 + 0.01 * i)
                           + "\n" for i in range(2000)))
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}  # a minute of solving, whatever the cores
    # (SIGINT back to its default in the child: one started from a background job of a
    # non-interactive shell inherits it ignored)
    p = subprocess.Popen([sys.executable, "-m", "bimanual.cli", "track", str(src), "--out",
                          str(tmp_path / "r.jsonl")], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=env,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(4.0)  # start-up and into the solve
    assert p.poll() is None, p.communicate()
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130
    assert err.decode().strip().splitlines()[-1] == "bimanual: interrupted"
    assert time.perf_counter() - t0 < 5.0
    assert not (tmp_path / "r.jsonl").exists()


# ---------------------------------------------------------------- a second probe (stop 19)


@pytest.mark.parametrize("grid, fragment", [
    ('asymmetry = ["1.0"]', "key 'grid.asymmetry': values must be finite numbers"),
    ("asymmetry = [true]", "key 'grid.asymmetry': values must be finite numbers"),
    ('"left.damping" = [1.0]\nleft.damping = [2.0]', "key 'left.damping': given twice"),
])
def test_sweep_axis_values_and_duplicate_dotted_keys(tmp_path, grid, fragment):
    from bimanual.sweeps import SweepError, load_sweep

    path = tmp_path / "s.toml"
    path.write_text(f'name = "x"\nbase = "strong-coordination"\ncollisions = 2\n[grid]\n'
                    f"{grid}\n")
    with pytest.raises(SweepError, match=fragment):
        load_sweep(path)


def test_a_huge_opposing_position_is_a_result_not_an_overflow_error():
    task = bimanual.TrackingTask(horizon=10, damping=1.0, control_penalty=1.0, margin=0.03,
                                 paddle_position=0.0, paddle_velocity=0.0, ball_position=0.3,
                                 ball_velocity=0.05)
    res = bimanual.solve_attention(task, bimanual.Coordination(
        damping=1.0, control_penalty=1.0, position=1e155, margin=0.03))
    assert isinstance(res.status, Status)


def test_rally_arguments_are_checked():
    import dataclasses

    from bimanual.rally import simulate_rallies, simulate_rally

    cfg = load_scenario("strong-coordination")
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="collisions must be an integer >= 1"):
            simulate_rally(cfg, collisions=bad)
        with pytest.raises(ValueError, match="RallyConfig.collisions"):
            dataclasses.replace(cfg, collisions=bad)
    with pytest.raises(TypeError, match=r"configs\[1\] must be a RallyConfig, got str"):
        simulate_rallies([cfg, "x"])
    res = simulate_rally(cfg, collisions=3)
    assert res.totals(0) == {"attention": 0.0, "control": 0.0}
    assert res.totals(3) == res.totals() and res.totals(1)["attention"] > 0
    with pytest.raises(ValueError, match="first must be None or an integer >= 0"):
        res.totals(-1)


@pytest.mark.parametrize("values", [np.array(["1"] * 4), np.ones(4, bool),
                                    np.ones(4, complex)])
def test_task_arrays_refuse_what_tracking_task_refuses(values):
    from bimanual.attention.batch import TaskArrays

    with pytest.raises(bimanual.TaskError, match="damping.*real numbers"):
        TaskArrays(10, values, 1.0, 0.03, 0.0, 0.0, 0.3, 0.05)


def test_options_must_be_solver_options():
    task = bimanual.TrackingTask(horizon=10, damping=1.0, control_penalty=1.0, margin=0.03,
                                 paddle_position=0.0, paddle_velocity=0.0, ball_position=0.3,
                                 ball_velocity=0.05)
    for call in (lambda o: bimanual.solve_tracking(task, o),
                 lambda o: bimanual.solve_many([task, task], options=o)):
        with pytest.raises(TypeError, match="options must be a SolverOptions or None, got dict"):
            call({"tolerance": 1e-9})
    for bad in (2.5, True, 0, "10"):
        with pytest.raises(ValueError, match="max_iterations must be an integer >= 1"):
            bimanual.SolverOptions(max_iterations=bad)


def test_a_manifest_cut_mid_line_gets_the_next_entry_on_its_own_line(tmp_path):
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    from bimanual.sweeps import store as sweeps

    folder = sweeps.output_folder(tmp_path)
    with folder.open_append(sweeps._MANIFEST) as fh:
        fh.write(b'{"chunk": 7, "rows": 3, "by')  # a torn line
    sweeps._write_part(folder, 0, pd.DataFrame({"x": [1.0, 2.0]}))
    sweeps._write_part(folder, 1, pd.DataFrame({"x": [3.0]}))
    entries = sweeps._read_manifest(tmp_path, 10)
    assert sorted(entries) == [0, 1] and entries[0].rows == 2 and entries[1].rows == 1
