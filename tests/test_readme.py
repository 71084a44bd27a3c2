"""The README as a user meets it: every command of its tour runs, its Python block runs,
its set-up commands name what exists, its performance table is the stored run's, and the
example files it uses are what their script writes.

The tour's commands run one after another in one temporary directory, on the installed
package: ``bimanual`` is the console script beside this interpreter, and the README's
``src/bimanual/examples/`` (a checkout's path) is replaced by the installed package's
``examples`` directory, so that the package data is what is tested. A command whose comment
names an extra (``(extra [io])``) is skipped, saying so, when that extra's requirements are
not installed. The two set-up commands are too slow for the suite (an install, the whole
paper, the whole suite); what they rely on is checked instead: the extras they install, and
the options of ``bimanual reproduce``.
"""

from __future__ import annotations

import importlib.metadata
import importlib.resources
import importlib.util
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
EXAMPLES = Path(str(importlib.resources.files("bimanual") / "examples"))
BIN = Path(sys.executable).parent


def section(title: str) -> str:
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", README, re.M | re.S)
    assert m, f"README has no section '## {title}'"
    return m.group(1)


def blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", text, re.M | re.S)


def tour() -> list[tuple[str, str | None]]:
    """``(command, extra)`` for every line of the tour's shell block."""
    (block,) = blocks(section("A one-minute tour"), "bash")
    out = []
    for line in block.splitlines():
        command, _, comment = line.partition("#")
        if command.strip():
            extra = re.search(r"extra \[(\w+)\]", comment)
            out.append((command.strip(), extra.group(1) if extra else None))
    return out


def missing_requirements(extra: str) -> list[str]:
    """The requirements of ``bimanual[extra]`` that are not installed."""
    missing = []
    for req in importlib.metadata.requires("bimanual") or []:
        if re.search(rf"extra\s*==\s*['\"]{extra}['\"]", req):
            name = re.match(r"[A-Za-z0-9_.-]+", req).group(0)
            try:
                importlib.metadata.version(name)
            except importlib.metadata.PackageNotFoundError:
                missing.append(name)
    return missing


def run(command: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    prefix = "src/bimanual/examples/"
    args = [str(EXAMPLES / a[len(prefix):]) if a.startswith(prefix) else a
            for a in shlex.split(command)]
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("tour")


def test_the_tour_has_its_commands():
    commands = [c for c, _ in tour()]
    assert len(commands) >= 8 and all(c.startswith("bimanual ") for c in commands)
    assert any("tasks.jsonl" in c for c in commands)
    assert any("tasks.parquet" in c for c in commands)


@pytest.mark.parametrize("command, extra", tour(), ids=[c for c, _ in tour()])
def test_tour_command_runs(command, extra, workdir):
    if not ((BIN / "bimanual").exists() or (BIN / "bimanual.exe").exists()):
        pytest.fail(f"the console script 'bimanual' is not installed in {BIN}")
    if extra and (missing := missing_requirements(extra)):
        pytest.skip(f"needs the extra [{extra}] ({', '.join(missing)} not installed)")
    res = run(command, workdir)
    assert res.returncode == 0, f"{command}\nstdout:\n{res.stdout}\nstderr:\n{res.stderr}"
    assert res.stdout.strip() and "Traceback" not in res.stderr
    for out in re.findall(r"--(?:out|animate) (\S+)", command):
        assert (workdir / out).stat().st_size > 0, f"{command} did not write {out}"


def test_the_batch_example_is_what_the_tour_says():
    # "13 tasks ... a ball out of reach is a result (status: infeasible, the last line)"
    res = run(f"bimanual track {EXAMPLES / 'tasks.jsonl'} --json", ROOT)
    assert res.returncode == 0, res.stderr
    records = [json.loads(line) for line in res.stdout.splitlines()]
    assert [r["line"] for r in records] == list(range(1, 14))
    assert records[-1]["status"] == "infeasible"
    assert all(r["status"] == "optimal" for r in records[:-1])
    assert records[0]["cost"] == 0.0  # the first ball is already in the paddle's way
    assert "13 tasks" in section("A one-minute tour")


def test_the_python_block_runs(tmp_path):
    (block,) = blocks(section("The Python API in ten lines"), "python")
    assert len(block.strip().splitlines()) <= 11  # "ten lines" (and one blank)
    res = subprocess.run([sys.executable, "-c", block], cwd=tmp_path, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[0].startswith("optimal ")
    assert "completed" in res.stdout


def test_the_setup_commands_name_what_exists(tmp_path):
    setup = blocks(section("Set-up on a fresh machine"), "bash")
    assert [b.strip() for b in setup] == [
        'python3 -m venv .venv && . .venv/bin/activate && pip install ".[fast,sweep]" '
        "&& bimanual reproduce --out reproduce-out",
        'python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[test]" '
        "&& python -m pytest -q -p no:cacheprovider"]
    extras = set(importlib.metadata.metadata("bimanual").get_all("Provides-Extra") or [])
    assert {"fast", "sweep", "test", "docs", "reference", "io"} <= extras
    res = run("bimanual reproduce --help", tmp_path)
    assert res.returncode == 0 and "--out" in res.stdout


def _render_readme():
    spec = importlib.util.spec_from_file_location("render_readme",
                                                  ROOT / "benchmarks" / "render_readme.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_performance_table_is_the_stored_run():
    perf = section("Performance")
    assert len(perf.rstrip("\n").splitlines()) + 1 <= 25  # with its heading
    m = re.search(r"<!-- python benchmarks/render_readme.py (\S+) -->\n(.*?)\n<!-- end", perf,
                  re.S)
    assert m, "the table must sit between its two comments"
    run_json = json.loads((ROOT / m.group(1)).read_text())
    assert m.group(2).strip() == _render_readme().render(run_json).strip()
    assert "`bimanual bench" in perf


def test_render_readme_refuses_what_is_not_a_full_run(tmp_path, capsys):
    mod = _render_readme()
    bad = tmp_path / "quick.json"
    bad.write_text(json.dumps({"meta": {}}))
    assert mod.main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert "not the JSON of a full" in err and len(err.strip().splitlines()) == 1


def test_the_example_files_are_what_their_script_writes(tmp_path):
    spec = importlib.util.spec_from_file_location("make_task_files",
                                                  ROOT / "examples" / "make_task_files.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    records = mod.tasks(EXAMPLES)
    assert (EXAMPLES / "tasks.jsonl").read_text() == mod.jsonl_text(records)
    if importlib.util.find_spec("pyarrow") is None:
        pytest.skip("tasks.parquet is checked only with pyarrow (extra [io])")
    import pyarrow.parquet as pq

    assert pq.read_table(EXAMPLES / "tasks.parquet").equals(mod.table(records))


def test_no_history_in_the_readme():
    # issue numbers, commit hashes and measurement diaries belong in benchmarks/README.md
    assert not re.search(r"[Ii]ssue #?\d+", README)
    assert not re.search(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b", README)


def test_every_path_the_readme_names_exists():
    paths = set(re.findall(r"`((?:src|docs|benchmarks|tests|examples)/[^`\s]+)`", README))
    paths |= {p for p in ("CHANGELOG.md", "CITATION.cff", "LICENSE") if p in README}
    missing = [p for p in sorted(paths) if not (ROOT / p).exists()]
    assert paths and not missing, f"README names missing files: {missing}"
