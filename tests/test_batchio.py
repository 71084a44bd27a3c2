"""Tests of the batch I/O of ``bimanual track``: JSONL, Parquet and Arrow in and out,
column-wise validation, limits and atomic writes (bimanual.io.batchio, bimanual.io.taskio)."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import cli_runner, example_task

from bimanual._errors import TaskError
from bimanual.attention import TrackingTask, solve_tracking
from bimanual.attention.batch import TaskArrays
from bimanual.attention.problems import MAX_HORIZON
from bimanual.cli import app
from bimanual.io import batchio, taskio

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

runner = cli_runner()


task = example_task


GOOD = [task(), task(damping=2.5, ball__position=-0.4), task(horizon=6, attention_dims=3),
        task(max_attention=0.5), task(ball__position=0.0, ball__velocity=0.0),
        task(horizon=2, ball__position=0.5)]  # 2: infeasible, 4: q = 0, 5: horizon 2

#: (JSONL line text, field named, fragment of the message)
BAD = [
    ('{"horizon": 1e30, "damping": 1, "control_penalty": 1, "margin": 0.03, '
     '"paddle": {"position": 0, "velocity": 0}, "ball": {"position": 0.3, "velocity": 0.05}}',
     "horizon", "must be an integer in 2..5000, got 1e+30"),
    (json.dumps(task(horizon=10**9)), "horizon", "must be an integer in 2..5000, got 1000000000"),
    (json.dumps(task()).replace('"horizon": 10', '"horizon": 1' + "0" * 5000), "horizon",
     "must be an integer in 2..5000, got 1000000000000000000000000000000000000..."),
    (json.dumps(task(damping="1.0")), "damping", 'must be a finite number >= 0, got "1.0"'),
    (json.dumps({k: v for k, v in task().items() if k != "margin"}), "margin",
     "missing required field (a finite number > 0)"),
    (json.dumps(task()).replace('"velocity": 0.05', '"velocity": NaN'), "ball.velocity",
     "must be a finite number, got NaN"),
    (json.dumps(task()).replace('{"position": 0.0,', '{"position": 0.0, "position": 1.0,'),
     "paddle.position", "duplicate key"),
    (json.dumps(task(**{"x" * 100_000: 1})), "x" * 37 + "...", "unknown field (allowed: "),
    (json.dumps(task(attention_dims=10)), "attention_dims",
     "must be null or an integer in 1..9, got 10"),
    (json.dumps(task(paddle=None)), "paddle",
     "must be an object with fields position, velocity, got null"),
    ("[1, 2]", None, "must be a JSON object with fields horizon, damping"),
    ('{"horizon": 10,', None, "not valid JSON (column"),
]


def write_jsonl(path: Path, lines: list[str]) -> Path:
    path.write_text("\n".join(lines) + "\n")
    return path


def mixed(tmp_path: Path) -> tuple[Path, list[str]]:
    """GOOD and BAD lines interleaved, with one blank line (skipped)."""
    lines: list[str] = []
    for i in range(max(len(GOOD), len(BAD))):
        if i < len(GOOD):
            lines.append(json.dumps(GOOD[i]))
        if i < len(BAD):
            lines.append(BAD[i][0])
        if i == 2:
            lines.append("   ")
    return write_jsonl(tmp_path / "mixed.jsonl", lines), lines


def single(obj: dict) -> dict:
    return solve_tracking(taskio.parse_task(obj)).to_dict()


def assert_same_result(got: dict, expected: dict) -> None:
    assert list(got) == list(expected)
    for key, value in expected.items():
        if isinstance(value, float):
            assert got[key] == pytest.approx(value, rel=1e-7, abs=1e-9), key
        elif isinstance(value, list):
            assert got[key] == pytest.approx(value, rel=1e-7, abs=1e-9), key
        elif key != "message" or expected["status"] != "optimal":
            assert got[key] == value, key


# ---------------------------------------------------------------- validation


def test_column_validation_names_line_and_field(tmp_path):
    path, lines = mixed(tmp_path)
    table = batchio.read_tasks(str(path))
    numbers = [i + 1 for i, ln in enumerate(lines) if ln.strip()]
    assert table.numbers.tolist() == numbers
    bad_lines = {lines.index(text) + 1: (field, frag) for text, field, frag in BAD}
    assert {int(table.numbers[i]) for i in table.errors} == set(bad_lines)
    for i, err in table.errors.items():
        field, frag = bad_lines[int(table.numbers[i])]
        msg = err.message
        assert msg.startswith(f"{path}:{table.numbers[i]}: "), msg
        if field is not None:
            assert msg.startswith(f"{path}:{table.numbers[i]}: field '{field}': "), msg
            assert err.field == field
        assert frag in msg, msg
        assert "\n" not in msg and len(msg) < 300
    assert int(table.valid.sum()) == len(GOOD)


def test_attention_dims_may_be_absent(tmp_path):
    obj = task()
    del obj["attention_dims"]
    path = tmp_path / "t.json"
    path.write_text(json.dumps(obj))
    assert taskio.load_task(path) == taskio.parse_task(task())
    lines = write_jsonl(tmp_path / "t.jsonl", [json.dumps(obj), json.dumps(task())])
    res = runner.invoke(app, ["track", str(lines), "--json"])
    assert res.exit_code == 0, res.stderr
    a, b = (json.loads(x) for x in res.stdout.splitlines())
    assert {**a, "line": 2} == b


def test_column_form_agrees_with_single_task_rules():
    """The column validator on many records equals the per-object one record by record."""
    rng = np.random.default_rng(3)
    objs = []
    for _ in range(200):
        obj = task(damping=float(rng.uniform(-0.5, 3)), margin=float(rng.choice([0.03, 0])),
                   horizon=int(rng.choice([1, 2, 10, 5001])),
                   attention_dims=rng.choice([None, 1, 9, 12]))
        obj["attention_dims"] = (None if obj["attention_dims"] is None
                                 else int(obj["attention_dims"]))
        objs.append(obj)
    table = taskio.validate_records(objs, "b", lambda i: f"b:{i + 1}")
    for i, obj in enumerate(objs):
        try:
            t = taskio.parse_task(obj, f"b:{i + 1}")
        except taskio.InputError as exc:
            assert table.errors[i].message == exc.message
        else:
            assert i not in table.errors and table.task(i) == t


# ---------------------------------------------------------------- the command


def test_mixed_jsonl_one_line_per_record_in_order(tmp_path):
    path, lines = mixed(tmp_path)
    res = runner.invoke(app, ["track", str(path), "--json"])
    assert res.exit_code == 2
    err = res.stderr.splitlines()
    assert len(err) == 1
    assert err[0].startswith(f"{path}: {len(BAD)} of {len(GOOD) + len(BAD)} records invalid")
    assert "first: " + f"{path}:2: field 'horizon'" in err[0]
    records = [json.loads(x, parse_constant=lambda c: pytest.fail(f"{c} in output"))
               for x in res.stdout.splitlines()]
    assert [r["line"] for r in records] == [i + 1 for i, ln in enumerate(lines) if ln.strip()]
    good = iter(GOOD)
    for rec in records:
        text = lines[rec["line"] - 1]
        if rec["status"] == "invalid":
            assert set(rec) == {"line", "status", "message"}
            assert rec["message"].startswith(f"{path}:{rec['line']}: ")
        else:
            assert text == json.dumps(obj := next(good))
            assert_same_result({k: v for k, v in rec.items() if k != "line"}, single(obj))


def test_valid_batch_exit_0_and_statuses(tmp_path):
    path = write_jsonl(tmp_path / "g.jsonl", [json.dumps(o) for o in GOOD])
    res = runner.invoke(app, ["track", str(path), "--json"])
    assert res.exit_code == 0, res.stderr
    assert res.stderr == ""
    got = [json.loads(x)["status"] for x in res.stdout.splitlines()]
    assert got == [single(o)["status"] for o in GOOD]
    assert "infeasible" in got and got.count("optimal") >= 3


def test_non_finite_results_are_null():
    objs = [task(), task(damping=2.0)]
    table = taskio.validate_records(objs, "t", str)
    solved = batchio.solve_table(table)
    idx, batch = solved.groups[0]
    cost = batch.cost.copy()
    cost[0] = np.nan
    ctl = batch.control.copy()
    ctl[1, 3] = np.inf
    solved.groups[0] = (idx, dataclasses.replace(batch, cost=cost, control=ctl))
    lines = batchio.jsonl_bytes(solved).decode().splitlines()
    recs = [json.loads(x, parse_constant=lambda c: pytest.fail(f"{c} in output"))
            for x in lines]
    assert recs[0]["cost"] is None and recs[1]["control"][3] is None
    tab = batchio.arrow_table(solved)
    assert tab.column("cost").null_count == 1
    assert tab.column("control").to_pylist()[1][3] is None


# ---------------------------------------------------------------- Parquet and Arrow


def flat_rows(objs: list[dict]) -> dict[str, list]:
    cols: dict[str, list] = {name: [] for name in taskio.COLUMNS}
    for o in objs:
        for name in taskio.COLUMNS:
            outer, _, inner = name.partition(".")
            cols[name].append(o[outer][inner] if inner else o.get(name))
    return cols


def test_parquet_round_trip_equals_jsonl(tmp_path):
    objs = GOOD + [task(horizon=MAX_HORIZON + 1)]
    src_jsonl = write_jsonl(tmp_path / "t.jsonl", [json.dumps(o) for o in objs])
    src_pq = tmp_path / "t.parquet"
    pq.write_table(pa.table(flat_rows(objs)), src_pq)
    via_jsonl = runner.invoke(app, ["track", str(src_jsonl), "--json"])
    assert via_jsonl.exit_code == 2
    expected = [json.loads(x) for x in via_jsonl.stdout.splitlines()]
    # .parquet -> JSONL on stdout
    res = runner.invoke(app, ["track", str(src_pq), "--json"])
    assert res.exit_code == 2 and len(res.stderr.splitlines()) == 1
    assert "row 7: field 'horizon': must be an integer in 2..5000, got 5001" in res.stderr
    got = [json.loads(x) for x in res.stdout.splitlines()]
    for g, e in zip(got, expected, strict=True):
        if e["status"] == "invalid":
            assert g["status"] == "invalid" and g["message"].endswith(
                e["message"].split(": ", 1)[1])
        else:
            assert g == e
    # .parquet -> .parquet and .jsonl -> .parquet: list columns, flat names, nulls
    for src in (src_pq, src_jsonl):
        out = tmp_path / f"r-{src.suffix[1:]}.parquet"
        res = runner.invoke(app, ["track", str(src), "--out", str(out)])
        assert res.exit_code == 2 and len(res.stderr.splitlines()) == 1
        tab = pq.read_table(out)
        assert tab.column_names == [name for name, _ in batchio.RESULT_COLUMNS]
        assert pa.types.is_list(tab.schema.field("attention").type)
        rows = tab.to_pylist()
        for r, e in zip(rows, expected, strict=True):
            if e["status"] == "invalid":
                assert r["status"] == "invalid" and r["cost"] is None
            else:
                assert r == e
    # Arrow IPC out and in
    arrow_in = tmp_path / "t.arrow"
    with pa.ipc.new_file(str(arrow_in), pa.table(flat_rows(GOOD)).schema) as w:
        w.write_table(pa.table(flat_rows(GOOD)))
    out = tmp_path / "r.arrow"
    res = runner.invoke(app, ["track", str(arrow_in), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.stderr
    with pa.memory_map(str(out)) as fh:
        back = pa.ipc.open_file(fh).read_all().to_pylist()
    assert back == [json.loads(x) for x in res.stdout.splitlines()] == expected[:len(GOOD)]


def test_parquet_struct_columns_nulls_and_bad_schema(tmp_path):
    # nested struct columns are flattened to the dotted names
    nested = pa.table({"horizon": [10, 10], "damping": [1.0, 1.0],
                       "control_penalty": [1, 1], "margin": [0.03, None],
                       "paddle": [{"position": 0.0, "velocity": 0.0}] * 2,
                       "ball": [{"position": 0.3, "velocity": 0.05}] * 2,
                       "attention_dims": pa.array([None, 4.0])})  # pandas-style float
    path = tmp_path / "n.parquet"
    pq.write_table(nested, path)
    table = batchio.read_tasks(str(path))
    assert table.valid.tolist() == [True, False]
    assert table.errors[1].message == (f"{path}: row 2: field 'margin': must be a finite "
                                       "number > 0, got null")
    bad = pa.table({**flat_rows([task()]), "damping": ["1.0"]})
    pq.write_table(bad, path)
    res = runner.invoke(app, ["track", str(path), "--json"])
    assert res.exit_code == 2 and res.stdout == ""
    assert res.stderr.splitlines() == [f"{path}: column 'damping': must be a numeric column, "
                                       "got string"]
    pq.write_table(pa.table({**flat_rows([task()]), "spin": [1]}), path)
    res = runner.invoke(app, ["track", str(path)])
    assert res.exit_code == 2 and "column 'spin': unknown column" in res.stderr
    path.write_bytes(b"PAR1 truncated")
    res = runner.invoke(app, ["track", str(path)])
    assert res.exit_code == 2 and "not a valid Parquet file" in res.stderr
    assert len(res.stderr.splitlines()) == 1


# ---------------------------------------------------------------- limits


def test_max_horizon_everywhere():
    assert MAX_HORIZON == 5000
    with pytest.raises(TaskError, match=r"horizon: must be an integer in 2\.\.5000, got 5001"):
        TrackingTask(horizon=MAX_HORIZON + 1)
    with pytest.raises(TaskError, match=r"horizon: must be an integer in 2\.\.5000"):
        TaskArrays(MAX_HORIZON + 1, [1.0], [1.0], [0.03], [0.0], [0.0], [0.3], [0.05])
    with pytest.raises(taskio.InputError, match="must be an integer in 2..5000, got 100000"):
        taskio.parse_task(task(horizon=100_000))


def test_input_size_limits_exit_2_one_line(tmp_path, monkeypatch):
    path = write_jsonl(tmp_path / "t.jsonl", [json.dumps(task())] * 5)
    monkeypatch.setattr(batchio, "MAX_INPUT_BYTES", 100)
    res = runner.invoke(app, ["track", str(path), "--json"])
    assert res.exit_code == 2 and res.stdout == ""
    assert res.stderr.splitlines() == [f"{path}: larger than the 100 bytes limit of a batch "
                                       "input (MAX_INPUT_BYTES)"]
    monkeypatch.undo()
    monkeypatch.setattr(taskio, "MAX_INPUT_LINES", 4)
    res = runner.invoke(app, ["track", str(path), "--json"])
    assert res.exit_code == 2 and res.stdout == ""
    assert res.stderr.splitlines() == [f"{path}: more than 4 non-empty lines (the batch limit "
                                       "MAX_INPUT_LINES)"]
    # a device that never ends, under a batch name: refused after the byte limit
    link = tmp_path / "zero.jsonl"
    link.symlink_to("/dev/zero")
    monkeypatch.setattr(batchio, "MAX_INPUT_BYTES", 1 << 20)
    res = runner.invoke(app, ["track", str(link), "--json"])
    assert res.exit_code == 2 and "limit of a batch input (MAX_INPUT_BYTES)" in res.stderr


def test_dev_zero_exits_2_fast():
    if not Path("/dev/zero").exists():
        pytest.skip("no /dev/zero")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "bimanual.cli", "track", "/dev/zero"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == ["/dev/zero: larger than the 1 MiB limit of a task "
                                        "file (MAX_TASK_BYTES)"]
    assert time.perf_counter() - t0 < 60


# ---------------------------------------------------------------- atomic writes


def test_out_is_atomic_and_never_follows_a_symlink(tmp_path):
    src = write_jsonl(tmp_path / "t.jsonl", [json.dumps(o) for o in GOOD[:2]])
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    outdir = tmp_path / "out"
    outdir.mkdir()
    for name in ("r.jsonl", "r.parquet"):
        link = outdir / name
        link.symlink_to(victim)
        res = runner.invoke(app, ["track", str(src), "--out", str(link)])
        assert res.exit_code == 2 and "is a symbolic link that bimanual track did not write" \
            in res.stderr  # a link it did not write is replaced only with --force
        res = runner.invoke(app, ["track", str(src), "--out", str(link), "--force"])
        assert res.exit_code == 0, res.stderr
        assert victim.read_text() == "keep me"
        assert link.is_file() and not link.is_symlink()
        mask = os.umask(0)
        os.umask(mask)
        assert link.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's 0600
    assert sorted(p.name for p in outdir.iterdir()) == [
        ".bimanual-track.json", "r.jsonl", "r.parquet"]  # the record, no temporary file
    lines = (outdir / "r.jsonl").read_text().splitlines()
    assert [json.loads(x)["line"] for x in lines] == [1, 2]
    # a single task with --out x.json
    one = tmp_path / "one.json"
    one.write_text(json.dumps(task()))
    res = runner.invoke(app, ["track", str(one), "--out", str(outdir / "one.json")])
    assert res.exit_code == 0, res.stderr
    assert json.loads((outdir / "one.json").read_text()) == single(task())


@pytest.mark.parametrize(("out", "fragment"), [
    ("{d}/d.jsonl", "is a folder"), ("{d}/missing/r.jsonl", "does not exist"),
    ("{d}/r.csv", "unknown result format '.csv'"), ("{d}/victim.txt/r.jsonl", "is a file, not a folder"),
])
def test_bad_out_exit_2_before_solving(tmp_path, out, fragment):
    (tmp_path / "victim.txt").write_text("x")
    (tmp_path / "d.jsonl").mkdir()
    src = write_jsonl(tmp_path / "t.jsonl", [json.dumps(task())])
    res = runner.invoke(app, ["track", str(src), "--out", out.format(d=tmp_path)])
    assert res.exit_code == 2 and res.stdout == ""
    assert len(res.stderr.splitlines()) == 1 and fragment in res.stderr
