"""Tests of the ``bimanual`` command line (``bimanual track``)."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest
from helpers import cli_runner, example_task

import bimanual
from bimanual.cli import app

runner = cli_runner()

EXAMPLE = Path(str(resources.files("bimanual") / "examples" / "task.json"))
CONTRACT = {"status": str, "attention": list, "cost": float, "error": float, "control": list,
            "paddle_position": list, "iterations": int, "message": str}


task_obj = example_task


def write(tmp_path: Path, obj, name: str = "task.json") -> Path:
    path = tmp_path / name
    path.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return path


def run(*args: str):
    return runner.invoke(app, list(args))


def run_json(path: Path) -> dict:
    res = run("track", str(path), "--json")
    assert res.exit_code == 0, res.stderr
    return json.loads(res.stdout)


def test_version():
    res = run("--version")
    assert res.exit_code == 0
    assert bimanual.__version__ in res.stdout


def test_example_human_readable():
    res = run("track", str(EXAMPLE))
    assert res.exit_code == 0, res.stderr
    for word in ("status", "optimal", "cost", "error", "iterations", "q_p[t]",
                 "attention per step", "Optimal"):
        assert word in res.stdout


def test_example_json_contract():
    out = run_json(EXAMPLE)
    for key, kind in CONTRACT.items():
        assert isinstance(out[key], kind), key
    n = 10
    assert len(out["attention"]) == n - 1
    assert len(out["control"]) == n - 1
    assert len(out["paddle_position"]) == n - 1
    assert out["status"] == "optimal"
    assert out["cost"] > 0 and abs(out["error"]) <= 0.03 + 1e-9
    assert all(q >= 0 for q in out["attention"])
    assert all(math.isfinite(v) for v in out["attention"] + out["control"])
    expected = bimanual.solve_tracking(bimanual.TrackingTask(10, 1.0, 1.0, 0.03,
                                                             0.0, 0.0, 0.3, 0.05))
    assert out == expected.to_dict()


def test_trivial_case_zero_attention(tmp_path):
    out = run_json(write(tmp_path, task_obj(ball__position=0.0, ball__velocity=0.0)))
    assert out["status"] == "optimal"
    assert out["attention"] == [0.0] * 9
    assert out["cost"] == 0.0 and out["iterations"] == 0


@pytest.mark.parametrize("changes", [
    {"horizon": 2},
    {"max_attention": 1e-3},
])
def test_infeasible_exits_zero(tmp_path, changes):
    path = write(tmp_path, task_obj(**changes))
    out = run_json(path)
    assert out["status"] == "infeasible"
    assert abs(out["error"]) > 0.03
    assert len(out["attention"]) == out_len(changes)
    human = run("track", str(path))
    assert human.exit_code == 0 and "infeasible" in human.stdout


def out_len(changes: dict) -> int:
    return changes.get("horizon", 10) - 1


EXAMPLE_TEXT = EXAMPLE.read_text()
BAD_INPUT = [
    # (file text or None for a missing file, field named in the message)
    (None, "cannot read file"),
    ("{", "not valid JSON (line 1, column 2)"),
    ("[]", "must be a JSON object"),
    (json.dumps({k: v for k, v in task_obj().items() if k != "margin"}), "field 'margin'"),
    (json.dumps(task_obj(paddle__spin=1)), "field 'paddle.spin': unknown field"),
    (json.dumps(task_obj(surprise=1)), "field 'surprise': unknown field"),
    (json.dumps(task_obj(ball__velocity="0.05")), "field 'ball.velocity': must be a finite"),
    (json.dumps(task_obj(damping=True)), "field 'damping': must be a finite number >= 0"),
    (json.dumps(task_obj(horizon=1)), "field 'horizon': must be an integer in 2..5000, got 1"),
    (json.dumps(task_obj(horizon=10.5)), "field 'horizon': must be an integer in 2..5000"),
    (json.dumps(task_obj(control_penalty=0)), "field 'control_penalty': must be"),
    (json.dumps(task_obj(margin=-0.1)), "field 'margin': must be a finite number > 0"),
    (json.dumps(task_obj(attention_dims=12)),
     "field 'attention_dims': must be null or an integer in 1..9, got 12"),
    (json.dumps(task_obj(max_attention=-1)), "field 'max_attention': must be null or"),
    (EXAMPLE_TEXT.replace('"velocity": 0.05', '"velocity": NaN'),
     "field 'ball.velocity': must be a finite number, got NaN"),
    (EXAMPLE_TEXT.replace('"position": 0.3', '"position": -Infinity'),
     "field 'ball.position': must be a finite number, got -Infinity"),
    (EXAMPLE_TEXT.replace('"damping": 1.0', '"damping": 1e999'), "field 'damping'"),
]


@pytest.mark.parametrize(("text", "fragment"), BAD_INPUT)
def test_bad_input_one_line_exit_2(tmp_path, text, fragment):
    path = tmp_path / "task.json" if text is None else write(tmp_path, text)
    for extra in ([], ["--json"]):
        res = run("track", str(path), *extra)
        assert res.exit_code == 2, (res.stdout, res.stderr)
        lines = res.stderr.splitlines()
        assert len(lines) == 1, res.stderr
        assert fragment in lines[0]
        assert lines[0].startswith(str(path))
        assert "Traceback" not in res.stderr + res.stdout
        assert res.stdout == ""


def test_unexpected_error_is_one_line_exit_1(tmp_path, monkeypatch):
    def boom(path):
        raise RuntimeError("solver exploded\nsecond line")

    monkeypatch.setattr("bimanual.cli.track._solve_one", boom)
    res = run("track", str(EXAMPLE))
    assert res.exit_code == 1
    assert res.stderr.splitlines() == ["bimanual: internal error: RuntimeError: solver exploded "
                                       "second line"]


def jsonl(tmp_path: Path) -> tuple[Path, list]:
    objs = [task_obj(), task_obj(ball__position=0.0, ball__velocity=0.0),
            task_obj(horizon=6, attention_dims=3)]
    lines = [json.dumps(objs[0]), json.dumps(objs[1]), json.dumps(task_obj(ball__velocity=True)),
             "", EXAMPLE_TEXT.replace("\n", "").replace("0.05", "NaN"), json.dumps(objs[2])]
    path = tmp_path / "tasks.jsonl"
    path.write_text("\n".join(lines) + "\n")
    return path, objs


def test_jsonl_bad_lines_in_place_and_batched_equals_single(tmp_path):
    path, objs = jsonl(tmp_path)
    res = run("track", str(path), "--json")
    # every valid line is solved and printed; then exit 2 with one summary line
    assert res.exit_code == 2, res.stderr
    first = f"{path}:3: field 'ball.velocity': must be a finite number, got true"
    assert res.stderr.splitlines() == [f"{path}: 2 of 5 records invalid (no result; first: "
                                       f"{first})"]
    records = [json.loads(line) for line in res.stdout.splitlines()]
    assert [r["line"] for r in records] == [1, 2, 3, 5, 6]
    assert [r["status"] for r in records] == ["optimal", "optimal", "invalid", "invalid",
                                              "optimal"]
    assert records[2] == {"line": 3, "status": "invalid", "message": first}
    assert "field 'ball.velocity'" in records[3]["message"]
    for rec, obj in zip([records[0], records[1], records[4]], objs, strict=True):
        single = write(tmp_path, obj, "single.json")
        expected = run_json(single)
        got = {k: v for k, v in rec.items() if k != "line"}
        assert got.keys() == expected.keys()
        assert got["status"] == expected["status"]
        for key in ("attention", "control", "paddle_position"):
            assert got[key] == pytest.approx(expected[key], rel=1e-9, abs=1e-12)
        assert got["cost"] == pytest.approx(expected["cost"], rel=1e-9, abs=1e-12)
    assert len(records[4]["attention"]) == 5


def test_jsonl_table_and_unreadable(tmp_path):
    path, _ = jsonl(tmp_path)
    res = run("track", str(path))
    assert res.exit_code == 2
    assert "invalid" in res.stdout and "optimal" in res.stdout
    res = run("track", str(tmp_path / "missing.jsonl"), "--json")
    assert res.exit_code == 2
    assert len(res.stderr.splitlines()) == 1 and "cannot read file" in res.stderr


def console_script() -> list[str]:
    exe = shutil.which("bimanual") or str(Path(sys.executable).with_name("bimanual"))
    if not Path(exe).exists():
        pytest.skip("console script bimanual not installed")
    return [exe]


def test_console_script_exit_codes(tmp_path):
    cmd = console_script()
    ok = subprocess.run([*cmd, "track", str(EXAMPLE), "--json"], capture_output=True,
                        text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["status"] == "optimal"
    bad = write(tmp_path, EXAMPLE_TEXT.replace('"velocity": 0.05', '"velocity": NaN'))
    res = subprocess.run([*cmd, "track", str(bad)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert res.stdout == ""
    assert res.stderr.splitlines() == [
        f"{bad}: field 'ball.velocity': must be a finite number, got NaN"]


def test_an_unknown_rally_scenario_suggests_every_shipped_one():
    """One line, exit 2, naming the rally and the juggling scenarios alike and suggesting the
    closest (``juggle-9`` is a misspelt juggling name, which the rally loader alone does not
    know)."""
    res = run("rally", "juggle-9")
    assert res.exit_code == 2
    line = res.output.strip()
    assert len(line.splitlines()) == 1
    assert "unknown scenario 'juggle-9' (did you mean 'juggle-" in line
    assert "juggle-2, juggle-3" in line and "strong-coordination" in line
