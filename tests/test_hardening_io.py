"""Regression tests of the second reliability battery: every case reproduced as a new user or a
careless script would hit it, through the command line (calibrate's unsafe writes, record
files read without limits, the JSONL surrogate crash, stray sweep parts, strings as numbers
in TOML, raw control characters, temporary files, refused output folders, the smaller
deviations from docs/limits.md). Every folder is under ``tmp_path``; the home folder is a
``tmp_path`` folder set as ``HOME``, and ``/`` and system folders are only ever refused,
never probed (a probe there fails the test)."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from importlib import resources
from pathlib import Path

import pytest
from helpers import cli_runner, run_main

from bimanual import _codes, _safeio
from bimanual._safeio import atomic, folders

EXAMPLES = Path(str(resources.files("bimanual") / "examples"))
TASK = json.loads((EXAMPLES / "easy.json").read_text())
#: calibrate as in the issue: one generation of each fit, the smallest population
CALIBRATE = ("--budget", "1", "--single-budget", "1", "--popsize", "5", "--quiet")
ROOT = Path(__file__).resolve().parents[1]


def invoke(*argv: str) -> tuple[int, str, str]:
    """The app in-process with byte-level stdout (a batch's ``--json`` writes bytes)."""
    from bimanual.cli import app

    res = cli_runner().invoke(app, list(argv))
    return res.exit_code, res.stdout, res.stderr


def one_line(text: str) -> bool:
    return text.count("\n") == 1 and text.endswith("\n") and "Traceback" not in text


def no_raw_controls(text: str) -> bool:
    return not any(ord(c) < 32 and c != "\n" for c in text) and "\x7f" not in text


def cli(*args: str, timeout: float = 120, **kwargs) -> subprocess.CompletedProcess:
    """The console script in a process of its own (a hang fails by its timeout)."""
    return subprocess.run([sys.executable, "-m", "bimanual.cli", *args], capture_output=True,
                          text=True, timeout=timeout, **kwargs)


@pytest.fixture
def no_probe_outside(monkeypatch, tmp_path):
    """Fail the test if anything is probed (created) outside ``tmp_path``."""
    real = folders._probe_folder

    def probe(folder):
        if not Path(folder).resolve().is_relative_to(tmp_path.resolve()):
            raise AssertionError(f"probed {folder}")
        real(folder)

    monkeypatch.setattr(folders, "_probe_folder", probe)


@pytest.fixture
def no_reproduce_work(monkeypatch):
    import bimanual.studies.reproduce as rep

    monkeypatch.setattr(rep, "shipped_scenarios", lambda: pytest.fail("started working"))


# ---------------------------------------------------------------- calibrate's writes


@pytest.mark.parametrize("sub", ["scenarios", "state"])
def test_calibrate_refuses_a_symlinked_subfolder_and_writes_nothing_outside(tmp_path, sub):
    t6, v6 = tmp_path / "t6", tmp_path / "v6"
    t6.mkdir()
    v6.mkdir()
    (v6 / "strong-coordination.toml").write_text("keep\n")
    (v6 / "settings.json").write_text("keep\n")
    (t6 / sub).symlink_to(v6)
    code, _, err = run_main("calibrate", "--out", str(t6), *CALIBRATE)
    assert code == 2 and one_line(err), err
    assert f"{t6 / sub}' is a symbolic link; refusing to write through it" in err
    assert sorted(p.name for p in v6.iterdir()) == ["settings.json", "strong-coordination.toml"]
    assert (v6 / "strong-coordination.toml").read_text() == "keep\n"
    assert sorted(p.name for p in t6.iterdir()) == [sub]  # no work was done


def test_calibrate_refuses_to_replace_the_users_own_files_without_force(tmp_path):
    out = tmp_path / "c"
    out.mkdir()
    for name in ("easy.json", "calibration.json"):
        (out / name).write_text("my own\n")
        code, _, err = run_main("calibrate", "--out", str(out), *CALIBRATE)
        assert code == 2 and one_line(err), err
        assert f"{name}' exists and was not written by bimanual calibrate" in err
        assert "--force" in err and (out / name).read_text() == "my own\n"
    code, _, err = run_main("calibrate", "--out", str(out), *CALIBRATE, "--force")
    assert code == 0, err
    assert (out / "easy.json").read_text() != "my own\n"
    record = json.loads((out / ".bimanual-calibrate.json").read_text())["files"]
    assert {"easy.json", "calibration.json", "state/settings.json"} <= set(record)
    # a rerun of the same command resumes: its own files are replaced without --force
    code, _, err = run_main("calibrate", "--out", str(out), *CALIBRATE)
    assert code == 0, err


# ---------------------------------------------------------------- record files as input


def _sweep_file(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text('name = "tiny"\nbase = "strong-coordination"\ncollisions = 2\n'
                    'chunk_size = 2\n[grid]\n"coordination.centering" = [0.6, 0.8, 1.0]\n')
    return path


@pytest.fixture(scope="module")
def scheduler():
    """An in-process Dask scheduler reachable by address (``--scheduler``)."""
    distributed = pytest.importorskip("distributed")
    pytest.importorskip("pyarrow")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tcp", dashboard_address=":0") as cluster:
        yield cluster.scheduler_address


def _sweep(tmp_path: Path, out: Path, scheduler: str, *extra: str) -> tuple[int, str, str]:
    return run_main("sweep", str(_sweep_file(tmp_path)), "--out", str(out), "--scheduler",
                    scheduler, "--quiet", *extra)


@pytest.mark.parametrize("kind", ["zero", "fifo"])
def test_reproduce_record_that_is_dev_zero_or_a_fifo_exits_2_at_once(tmp_path, kind,
                                                                     no_reproduce_work):
    mz = tmp_path / "mz"
    mz.mkdir()
    record = mz / ".bimanual-reproduce.json"
    if kind == "zero":
        record.symlink_to("/dev/zero")
    else:
        os.mkfifo(record)
    res = cli("reproduce", "--no-animations", "--robustness", "0", "--out", str(mz),
              timeout=60)
    assert res.returncode == 2 and one_line(res.stderr), res.stderr
    assert "is not a record of bimanual reproduce" in res.stderr


@pytest.mark.parametrize("kind", ["zero", "fifo"])
def test_calibrate_settings_that_are_dev_zero_or_a_fifo_exit_2_at_once(tmp_path, kind):
    out = tmp_path / "c"
    (out / "state").mkdir(parents=True)
    settings = out / "state" / "settings.json"
    if kind == "zero":
        settings.symlink_to("/dev/zero")
    else:
        os.mkfifo(settings)
    for force in ([], ["--force"]):  # refused as a file it did not write; read, refused
        res = cli("calibrate", "--out", str(out), *CALIBRATE, *force, timeout=60)
        assert res.returncode == 2 and one_line(res.stderr), res.stderr
        assert "settings.json" in res.stderr


def test_calibrate_state_that_is_a_plain_file_exits_2(tmp_path):
    out = tmp_path / "c"
    out.mkdir()
    (out / "state").write_text("not a folder")
    code, _, err = run_main("calibrate", "--out", str(out), *CALIBRATE)
    assert code == 2 and one_line(err) and "state' exists and is not a folder" in err, err


@pytest.mark.parametrize("name", ["sweep.json", "manifest.jsonl"])
@pytest.mark.parametrize("kind", ["zero", "fifo", "dir"])
def test_sweep_records_that_are_not_regular_files_exit_2_at_once(tmp_path, scheduler, name,
                                                                 kind):
    out = tmp_path / "s"
    code, _, err = _sweep(tmp_path, out, scheduler)
    assert code == 0, err
    path = out / name
    path.unlink()
    if kind == "zero":
        path.symlink_to("/dev/zero")
    elif kind == "fifo":
        os.mkfifo(path)
    else:
        path.mkdir()
    for force in ([], ["--force"]):
        res = cli("sweep", str(_sweep_file(tmp_path)), "--out", str(out), "--scheduler",
                  scheduler, "--quiet", *force, timeout=60)
        assert res.returncode == 2 and one_line(res.stderr), res.stderr
        assert name in res.stderr


def test_sweep_manifest_lines_that_are_not_entries_are_skipped(tmp_path, scheduler):
    out = tmp_path / "s"
    code, first, err = _sweep(tmp_path, out, scheduler)
    assert code == 0, err
    manifest = out / "manifest.jsonl"
    with manifest.open("a") as fh:  # what a careless script appends
        fh.write('{"chunk": 1e400}\n{"chunk": "1", "rows": 2}\n[1, 2]\n{"\\ud800": 1}\n')
    code, out_text, err = _sweep(tmp_path, out, scheduler)
    assert code == 0, err
    assert "(0 computed, 2 resumed)" in out_text
    manifest.write_text('{"chunk": 1e400, "rows": 2, "bytes": 1, "sha256": "x"}\n')
    code, out_text, err = _sweep(tmp_path, out, scheduler)  # parts checked by content
    assert code == 0 and "(0 computed, 2 resumed)" in out_text, err


# ---------------------------------------------------------------- calibrate's journal


def _calibrated(tmp_path: Path) -> Path:
    out = tmp_path / "c"
    code, _, err = run_main("calibrate", "--out", str(out), *CALIBRATE)
    assert code == 0, err
    return out


def test_calibrate_resumes_past_copies_and_damaged_journal_files(tmp_path):
    import numpy as np

    out = _calibrated(tmp_path)
    state = out / "state"
    first = state / "table-00000.npz"
    shutil.copy(first, state / "table-00000 (copy).npz")
    shutil.copy(first, state / "table-old.npz")
    shutil.copy(first, state / "table-1.npz")
    np.savez(state / "table-00077.npz", u=np.zeros((3, 11)), rows=np.zeros((2, 21)))
    np.savez(state / "table-00078.npz", u=np.array(1.0), rows=np.array(2.0))
    (state / "table-00079.npz").write_bytes(b"PK\x03\x04 not a zip")
    code, _, err = run_main("calibrate", "--out", str(out), *CALIBRATE)
    assert code == 0, err
    warnings = [line for line in err.splitlines() if "ignored" in line]
    assert len(warnings) == 1, err  # reported once
    for name in ("table-00000 (copy).npz", "table-old.npz", "table-1.npz",
                 "table-00077.npz", "table-00078.npz", "table-00079.npz"):
        assert name in warnings[0] or "..." in warnings[0]
        assert (state / name).exists()  # left alone
    # a journal file of its own, replaced by one of mismatched lengths: recomputed
    np.savez(first, u=np.zeros((3, 11)), rows=np.zeros((2, 21)))
    code, _, err = run_main("calibrate", "--out", str(out), *CALIBRATE)
    assert code == 0 and "table-00000.npz" in err, err


# ---------------------------------------------------------------- JSONL surrogates


@pytest.mark.parametrize("where", ["top", "paddle", "control"])
def test_a_lone_surrogate_or_control_character_in_a_jsonl_key_loses_only_its_line(tmp_path,
                                                                                 where):
    good = json.dumps(TASK)
    key = "\\u001b[2J" if where == "control" else "\\ud800"
    if where == "paddle":
        bad = good.replace('"paddle": {', f'"paddle": {{"{key}": 1, ', 1)
    else:
        bad = f'{{"{key}": 1, ' + good[1:]
    src = tmp_path / "t.jsonl"
    src.write_text(f"{good}\n{bad}\n{good}\n")
    out = tmp_path / "r.jsonl"
    code, stdout, err = invoke("track", str(src), "--json", "--out", str(out))
    assert code == 2 and one_line(err) and no_raw_controls(err), err
    assert "1 of 3 records invalid" in err and ("\\ud800" in err or "\\x1b" in err)
    lines = [json.loads(x) for x in stdout.splitlines()]
    assert [x["status"] for x in lines] == ["optimal", "invalid", "optimal"]
    assert [json.loads(x)["status"] for x in out.read_text().splitlines()] == [
        "optimal", "invalid", "optimal"]
    code, stdout, err = run_main("track", str(src))  # the table
    assert code == 2 and no_raw_controls(stdout + err)


# ---------------------------------------------------------------- stray sweep parts


def test_stray_part_files_are_ignored_and_reported_once(tmp_path, scheduler):
    out = tmp_path / "s"
    code, _, err = _sweep(tmp_path, out, scheduler)
    assert code == 0, err
    parts = out / "parts"
    shutil.copy(parts / "chunk-00001.parquet", parts / "chunk-00001 (copy).parquet")
    shutil.copy(parts / "chunk-00001.parquet", parts / "chunk-1.parquet")
    shutil.copy(parts / "chunk-00001.parquet", parts / "chunk-00099.parquet")
    code, stdout, err = _sweep(tmp_path, out, scheduler)
    assert code == 0, err
    import re

    assert "sweep tiny: 3 points" in stdout
    assert re.search(r"strong-coordination\s*│\s*3\s*│", stdout), stdout  # not 4
    ignored = [line for line in err.splitlines() if "ignored 3 file(s)" in line]
    assert len(ignored) == 1 and one_line(err), err
    from bimanual.sweeps import load_results

    with pytest.warns(UserWarning, match="ignored 3"):
        df = load_results(out)
    assert list(df["point"]) == [0, 1, 2]  # no point twice


def test_a_part_overwritten_with_another_chunks_data_is_recomputed(tmp_path, scheduler):
    from bimanual.sweeps import load_results

    out = tmp_path / "s"
    code, _, err = _sweep(tmp_path, out, scheduler)
    assert code == 0, err
    ref = load_results(out)
    parts = out / "parts"
    (out / "manifest.jsonl").unlink()
    shutil.copy(parts / "chunk-00000.parquet", parts / "chunk-00001.parquet")
    with pytest.raises(Exception, match="does not hold the points of chunk 1"):
        load_results(out)
    code, stdout, err = _sweep(tmp_path, out, scheduler)
    assert code == 0 and "(1 computed, 1 resumed)" in stdout, err
    import pandas as pd

    pd.testing.assert_frame_equal(load_results(out), ref)


# ---------------------------------------------------------------- strings as numbers in TOML


def _scenario(tmp_path: Path, old: str, new: str) -> Path:
    text = (ROOT / "src/bimanual/rally/scenarios/strong-coordination.toml").read_text()
    assert old in text
    path = tmp_path / "s.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(("old", "new", "key", "shown"), [
    ("[ball]\nposition = ", '[ball]\nposition = "2_9"\n# ', "ball.position", "'2_9'"),
    ("\nmargin = 0.03", '\nmargin = "0.05"', "margin", "'0.05'"),
    ("collisions = 40", 'collisions = "3"', "collisions", "'3'"),
])
def test_a_string_in_a_numeric_toml_field_is_refused_showing_it_as_given(tmp_path, old, new,
                                                                         key, shown):
    path = _scenario(tmp_path, old, new)
    code, out, err = run_main("rally", str(path), "--collisions", "2")
    assert code == 2 and one_line(err), err
    assert f"key '{key}': must be" in err and err.rstrip().endswith(f"got {shown}"), err
    assert out == ""


def test_a_sweep_grid_of_strings_is_refused(tmp_path):
    path = tmp_path / "g.toml"
    path.write_text('name = "g"\nbase = "strong-coordination"\n[grid]\nmargin = ["0.1", "0.2"]\n')
    code, _, err = run_main("sweep", str(path), "--out", str(tmp_path / "o"), "--scheduler",
                            "foo://bar")
    assert code == 2 and one_line(err) and err.rstrip().endswith("got '0.1'"), err
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------- control characters


def test_control_characters_are_never_echoed_raw(tmp_path):
    esc = "\x1b[31m"
    cases = []
    src = tmp_path / "k.jsonl"  # a field name (JSON escapes) and a value
    src.write_text(json.dumps({**TASK, f"bad{esc}\x00": 1}) + "\n"
                   + json.dumps({**TASK, "margin": f"x{esc}"}) + "\n")
    cases.append(("track", str(src)))
    cases.append(("track", str(src), "--json"))
    one = tmp_path / "k.json"
    one.write_text(json.dumps({**TASK, f"k{esc}": 1}))
    cases.append(("track", str(one)))
    toml_key = _scenario(tmp_path, "collisions = 40", 'collisions = 40\n"x\\u001b[2J\\u0000" = 1')
    cases.append(("rally", str(toml_key)))
    toml_value = tmp_path / "v.toml"
    toml_value.write_text(_scenario(tmp_path, "collisions = 40", 'collisions = "\\u001b[2J"')
                          .read_text())
    cases.append(("rally", str(toml_value)))
    named = tmp_path / f"name{esc}.toml"
    named.write_text(_scenario(tmp_path, 'name = "strong-coordination"',
                               'name = "x\\u001b[2J"').read_text())
    cases.append(("rally", str(named), "--collisions", "2"))
    cases.append(("rally", str(tmp_path / f"missing{esc}.toml")))
    cases.append(("track", str(tmp_path / f"missing{esc}\x07.json")))
    for argv in cases:
        code, out, err = invoke(*argv)
        assert code in (0, 2), (argv, err)
        assert no_raw_controls(err), (argv, err)
        if "--json" not in argv:
            assert no_raw_controls(out.replace("\n", "")), (argv, out)


# ---------------------------------------------------------------- temporary files


def _wait_for(pattern: str, folder: Path, proc: subprocess.Popen, seconds: float = 240):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        found = list(folder.glob(pattern))
        if found:
            return found
        if proc.poll() is not None:
            pytest.fail(f"ended before writing: {proc.communicate()}")
        time.sleep(0.05)
    proc.kill()
    pytest.fail("no temporary file appeared")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_a_terminated_animation_leaves_no_temporary_file(tmp_path, sig):
    gif = tmp_path / "a.gif"
    proc = subprocess.Popen([sys.executable, "-m", "bimanual.cli", "rally",
                             "strong-coordination", "--animate", str(gif)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _wait_for(".a.gif.*.tmp.gif", tmp_path, proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig and err.strip().endswith("bimanual: terminated"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_signal_whose_exception_c_code_changed_is_still_a_termination(tmp_path,
                                                                        monkeypatch):
    # SIGHUP inside matplotlib's pybind11 argument conversion came out as a TypeError
    # ("affine_transform(): incompatible function arguments") and exit 1
    import bimanual.cli.track as cli

    def mangled(path):
        atomic._RECEIVED.append(signal.SIGHUP)  # the handler ran; its exception was lost
        raise TypeError("affine_transform(): incompatible function arguments")

    monkeypatch.setattr(cli, "_solve_one", mangled)
    src = tmp_path / "t.json"
    src.write_text(json.dumps(TASK))
    code, _, err = run_main("track", str(src))
    assert code == 128 + signal.SIGHUP and err == "bimanual: terminated\n", err
    assert _safeio.received_signal() is None  # the record ends with the command
    with _safeio.atomic_path(tmp_path / "x") as tmp:  # and blocks no later write
        tmp.write_text("ok")


def test_a_killed_writer_leaves_a_temporary_file_the_next_run_removes(tmp_path,
                                                                     no_reproduce_work):
    out = tmp_path / "rep"
    script = ("import os, sys\n"
              "from bimanual.studies.reproduce import _Out\n"
              "out = _Out(sys.argv[1], False)\n"
              "with out.writing('fig4_feasible_region.png') as tmp:\n"
              "    tmp.write_bytes(b'half a figure')\n"
              "    os.kill(os.getpid(), 9)\n")
    proc = subprocess.run([sys.executable, "-c", script, str(out)], timeout=120)
    assert proc.returncode == -9
    left = list(out.glob(".fig4_feasible_region.png.*.tmp.png"))
    assert len(left) == 1  # what kill -9 leaves
    from bimanual.studies.reproduce import check_out

    check_out(out, animations=False, robustness_count=0)  # every run's first step
    assert not list(out.glob(".*.tmp*"))
    # the same for rally --animate, killed while drawing
    gif = tmp_path / "b.gif"
    run = subprocess.Popen([sys.executable, "-m", "bimanual.cli", "rally",
                            "strong-coordination", "--animate", str(gif)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for(".b.gif.*.tmp.gif", tmp_path, run)
    run.kill()
    run.wait()
    assert list(tmp_path.glob(".b.gif.*.tmp.gif"))
    code, _, err = run_main("rally", "strong-coordination", "--collisions", "2", "--animate",
                            str(gif))
    assert code == 0, err
    assert not list(tmp_path.glob(".b.gif.*")) and gif.is_file()


# ---------------------------------------------------------------- folders refused as --out


@pytest.mark.parametrize("where", ["/", "/etc", "home", "repo", "repo-link"])
def test_reproduce_out_refuses_the_root_home_system_folders_and_repositories(
        tmp_path, monkeypatch, no_probe_outside, no_reproduce_work, where):
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    repo = tmp_path / "repo"
    (repo / ".git").mkdir(parents=True)
    (tmp_path / "repo-link").symlink_to(repo)
    out = {"home": str(home), "repo": str(repo),
           "repo-link": str(tmp_path / "repo-link")}.get(where, where)
    code, _, err = run_main("reproduce", "--no-animations", "--out", out)
    assert code == 2 and one_line(err), err
    assert "refusing to write into" in err
    assert sorted(p.name for p in repo.iterdir()) == [".git"] and not any(home.iterdir())


def test_reproduce_finds_an_unwritable_data_folder_before_any_work(tmp_path, monkeypatch,
                                                                   no_reproduce_work):
    out = tmp_path / "r"
    (out / "data").mkdir(parents=True)
    if os.geteuid() == 0:  # root writes through mode bits: the folder fails as a mount would
        real = folders._probe_folder

        def probe(folder):
            if Path(folder).name == "data":
                raise OSError(errno.EROFS, "Read-only file system")
            real(folder)

        monkeypatch.setattr(folders, "_probe_folder", probe)
    else:
        os.chmod(out / "data", 0o555)
    code, _, err = run_main("reproduce", "--no-animations", "--robustness", "0", "--out",
                            str(out))
    assert code == 2 and one_line(err), err
    assert "data' is not writable" in err


# ---------------------------------------------------------------- the same bits


def test_a_json_task_and_the_same_task_in_a_jsonl_give_the_same_bits(tmp_path):
    # both are a batch of one on the same path: the same bits whenever the same backend runs
    # them (each the first solve of its process; or both in one process after a first
    # solve). The first solve of a process may run as Python and later ones compiled: those
    # agree within the tolerance docs/limits.md states (tests/test_method.py's)
    one = tmp_path / "t.json"
    one.write_text(json.dumps(TASK))
    many = tmp_path / "t.jsonl"
    many.write_text(json.dumps(TASK) + "\n")

    def result(text: str) -> dict:
        return {k: v for k, v in json.loads(text.splitlines()[0]).items() if k != "line"}

    fresh = [result(cli("track", str(p), "--json").stdout) for p in (one, many)]
    assert fresh[0] == fresh[1]
    outs = [invoke("track", str(p), "--json") for p in (many, one, many)]
    assert all(code == 0 for code, _, _ in outs)
    a, b = result(outs[1][1]), result(outs[2][1])
    assert a == b
    assert a["status"] == fresh[0]["status"] == "optimal"
    assert a["objective"] == pytest.approx(fresh[0]["objective"], rel=1e-10, abs=1e-14)
    assert a["attention"] == pytest.approx(fresh[0]["attention"], rel=1e-8, abs=1e-12)


# ---------------------------------------------------------------- bounded work


def test_a_horizon_5000_task_at_the_limits_corner_ends_with_a_result(tmp_path):
    # the corner of the issue (damping 0, r = 1e-12, margin 1e-12 at the largest horizon)
    # ran 600 iterations for 86 s: now one result, exit 0, a plan within the margin, whether
    # certified or not (docs/limits.md, "Time"); the timeout catches a hang, not a slow run
    task = {"horizon": 5000, "damping": 0, "control_penalty": 1e-12, "margin": 1e-12,
            "paddle": {"position": 0.0, "velocity": 0.0},
            "ball": {"position": 0.3, "velocity": 0.05}}
    path = tmp_path / "hard.json"
    path.write_text(json.dumps(task))
    res = cli("track", str(path), "--json", timeout=300)
    assert res.returncode == 0 and res.stderr == "", res.stderr
    out = json.loads(res.stdout)
    assert out["status"] in ("optimal", "not_converged"), out["message"]
    # zero-input error: the ball moves 0.05 m/step from 0.3 m, the paddle rests at 0
    scale = 0.3 + 0.05 * 5000
    assert abs(out["error"]) <= 1e-12 + _codes.margin_tolerance(1e-12, scale)


# ---------------------------------------------------------------- smaller deviations


def test_a_full_disk_on_out_exits_1_as_documented(tmp_path, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic.os, "chmod", full)  # the last step before the rename
    src = tmp_path / "t.json"
    src.write_text(json.dumps(TASK))
    code, _, err = run_main("track", str(src), "--out", str(tmp_path / "r.json"))
    assert code == 1 and one_line(err), err
    assert "cannot write the output: No space left on device" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.json"]


def test_an_unreadable_parquet_file_says_it_cannot_be_read(tmp_path, monkeypatch):
    pytest.importorskip("pyarrow")
    path = tmp_path / "t.parquet"
    shutil.copy(EXAMPLES / "tasks.parquet", path)
    if os.geteuid() == 0:  # root reads any mode: the file fails as for another user
        real = os.open

        def denied(p, *args, **kwargs):
            if str(p) == str(path):
                raise PermissionError(errno.EACCES, "Permission denied")
            return real(p, *args, **kwargs)

        monkeypatch.setattr(os, "open", denied)
    else:
        os.chmod(path, 0)
    code, _, err = run_main("track", str(path))
    assert code == 2 and one_line(err), err
    assert "cannot read file: Permission denied" in err and "not a valid" not in err


def test_a_refused_scheduler_port_is_reported_at_once():
    pytest.importorskip("distributed")
    import socket

    from bimanual.sweeps import SweepError, check_scheduler

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(SweepError, match="Connection refused") as exc:
        check_scheduler(f"tcp://127.0.0.1:{port}")
    assert "Timed out" not in str(exc.value)


@pytest.mark.parametrize("argv", [
    ["track", "t.json", "--out", "a.json", "--out", "b.json"],
    ["track", "t.json", "--out=a.json", "--json", "--out", "b.json"],
    ["rally", "strong-coordination", "--collisions", "2", "--collisions", "3"],
    ["reproduce", "--out", "a", "--out", "b"],
])
def test_an_option_given_twice_is_refused(tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "t.json").write_text(json.dumps(TASK))
    code, out, err = run_main(*argv)
    assert code == 2 and one_line(err) and "is given twice" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.json"]


def test_bench_collisions_are_capped_as_the_limits_table_says():
    code, _, err = run_main("bench", "--quick", "--collisions", "100001")
    assert code == 2 and one_line(err) and "--collisions" in err, err


@pytest.mark.parametrize("option", ["--tasks", "--batch", "--rallies", "--survival",
                                    "--cli-tasks"])
def test_bench_sizes_are_capped_before_any_work(tmp_path, option):
    # --batch 10**12 started building 10**12 task objects in memory, a run without end
    from bimanual.bench.suite import FULL, SIZE_FACTOR

    key = {"--tasks": "n_tasks", "--batch": "n_batch", "--rallies": "n_rallies",
           "--survival": "n_survival", "--cli-tasks": "n_cli"}[option]
    out = tmp_path / "b.json"
    code, _, err = run_main("bench", "--quick", option, str(SIZE_FACTOR * FULL[key] + 1),
                            "--out", str(out))
    assert code == 2 and one_line(err) and err.startswith(f"{option}: at most"), err
    assert not out.exists()


def test_a_read_only_out_file_is_not_replaced_without_force(tmp_path):
    src = tmp_path / "t.json"
    src.write_text(json.dumps(TASK))
    out = tmp_path / "r.json"
    out.write_text("precious")
    os.chmod(out, 0o444)
    code, _, err = run_main("track", str(src), "--out", str(out))
    assert code == 2 and one_line(err) and "read-only" in err, err
    assert out.read_text() == "precious"
    code, _, err = run_main("track", str(src), "--out", str(out), "--force")
    assert code == 0 and json.loads(out.read_text())["status"] == "optimal", err


# ---------------------------------------------------------------- past the list


def test_a_reading_name_cannot_lead_calibrate_out_of_its_folder(tmp_path):
    out = tmp_path / "c"
    code, _, err = run_main("calibrate", "--out", str(out), "--reading", "default",
                            "--reading", "description=../../../escaped", *CALIBRATE)
    assert code == 2 and one_line(err) and "not a path inside the folder" in err, err
    assert not (tmp_path / "escaped").exists() and not out.exists()


@pytest.mark.parametrize("target", ["/dev/stdout.jsonl", "/dev/x.json", "/dev/null.gif",
                                    "/etc/x.gif"])
def test_outputs_into_system_folders_are_refused(tmp_path, no_probe_outside, target):
    task = EXAMPLES / ("tasks.jsonl" if target.endswith(".jsonl") else "easy.json")
    argv = (["rally", "strong-coordination", "--animate", target] if target.endswith(".gif")
            else ["track", str(task), "--out", target])
    code, _, err = run_main(*argv)
    assert code == 2 and one_line(err) and "system folder" in err, err


def test_a_sweep_name_with_control_characters_does_not_name_the_output(tmp_path,
                                                                       monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text('name = "x\\u001b[2J"\nbase = "strong-coordination"\n'
                                     '[grid]\nmargin = [0.1]\n')
    code, _, err = run_main("sweep", "s.toml", "--quiet", "--scheduler", "foo://bar")
    assert code == 2 and one_line(err) and no_raw_controls(err), err
    assert "not a plain file name" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_names_with_markup_or_braces_do_not_break_the_progress_bars(tmp_path, scheduler):
    # on a terminal the bars show the scenario's and the sweep's names: never as rich
    # markup ("[/]" raised MarkupError) or as a format string ("{1}" raised IndexError)
    env = {**os.environ, "FORCE_COLOR": "1"}  # rich draws the bars as on a terminal
    named = _scenario(tmp_path, 'name = "strong-coordination"', 'name = "x[/]{y}"')
    res = cli("rally", str(named), "--collisions", "2", "--animate", str(tmp_path / "a.gif"),
              env=env)
    assert res.returncode == 0 and "internal error" not in res.stderr, res.stderr
    sweep = tmp_path / "n.toml"
    sweep.write_text('name = "run {1} [/]"\nbase = "strong-coordination"\ncollisions = 2\n'
                     "[grid]\nmargin = [0.1]\n")
    res = cli("sweep", str(sweep), "--out", str(tmp_path / "o"), "--scheduler", scheduler,
              env=env)
    assert res.returncode == 0 and "internal error" not in res.stderr, res.stderr
