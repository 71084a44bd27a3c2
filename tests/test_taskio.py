"""Tests of bimanual.io.taskio: the public task file format and its one-line errors."""

from __future__ import annotations

import json
from importlib import resources

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import bimanual
from bimanual.io.taskio import (
    InputError,
    load_task,
    load_tasks_jsonl,
    parse_jsonl_bytes,
    parse_task,
    parse_task_text,
)


def base() -> dict:
    return {"horizon": 10, "damping": 1.0, "control_penalty": 1.0, "margin": 0.03,
            "paddle": {"position": 0.0, "velocity": 0.0},
            "ball": {"position": 0.3, "velocity": 0.05},
            "attention_dims": None}


def with_(path: str, value) -> dict:
    obj = base()
    *parents, leaf = path.split(".")
    node = obj
    for p in parents:
        node = node[p]
    node[leaf] = value
    return obj


def without(path: str) -> dict:
    obj = base()
    *parents, leaf = path.split(".")
    node = obj
    for p in parents:
        node = node[p]
    del node[leaf]
    return obj


def test_example_is_package_data_and_valid():
    ref = resources.files("bimanual") / "examples" / "task.json"
    task = parse_task_text(ref.read_text(), "task.json")
    assert task == bimanual.TrackingTask(10, 1.0, 1.0, 0.03, 0.0, 0.0, 0.3, 0.05)


def test_parse_builds_task_and_optional_fields():
    task = parse_task(base(), "t")
    assert task.attention_dims is None and task.max_attention is None
    obj = base()
    obj["max_attention"] = 2
    task = parse_task(obj, "t")
    assert task.max_attention == 2.0 and task.attention_dims is None
    # attention_dims may be null or absent (= full horizon), like max_attention
    assert parse_task(without("attention_dims"), "t") == parse_task(base(), "t")
    task = parse_task(with_("attention_dims", 4), "t")
    assert task.attention_dims == 4


def test_integers_are_fine_for_float_fields():
    obj = base()
    obj.update(damping=1, control_penalty=2, margin=1)
    obj["ball"] = {"position": 0, "velocity": 0}
    task = parse_task(obj, "t")
    assert task.damping == 1.0 and isinstance(task.damping, float)


def test_input_not_mutated():
    obj = base()
    snapshot = json.dumps(obj)
    parse_task(obj, "t")
    assert json.dumps(obj) == snapshot


BAD = [
    # (object, field, fragment of the message)
    (with_("ball.velocity", "0.05"), "ball.velocity", "must be a finite number, got \"0.05\""),
    (with_("ball.velocity", True), "ball.velocity", "must be a finite number, got true"),
    (with_("ball.velocity", float("nan")), "ball.velocity", "must be a finite number"),
    (with_("paddle.position", float("inf")), "paddle.position", "must be a finite number"),
    (with_("horizon", 1), "horizon", "must be an integer in 2..5000, got 1"),
    (with_("horizon", 10.0), "horizon", "must be an integer in 2..5000, got 10.0"),
    (with_("horizon", "10"), "horizon", "must be an integer in 2..5000"),
    (with_("horizon", False), "horizon", "must be an integer in 2..5000, got false"),
    (with_("horizon", 5001), "horizon", "must be an integer in 2..5000, got 5001"),
    (with_("horizon", 1e30), "horizon", "must be an integer in 2..5000, got 1e+30"),
    (with_("horizon", 10**5000), "horizon",
     "must be an integer in 2..5000, got an integer of about 5001 digits"),
    (with_("horizon", None), "horizon", "must be an integer in 2..5000, got null"),
    (without("horizon"), "horizon", "missing required field (an integer in 2..5000)"),
    (with_("paddle.position", 10**400), "paddle.position", "must be a finite number, got 1000"),
    (with_("damping", -0.1), "damping", "must be a finite number >= 0, got -0.1"),
    (with_("control_penalty", 0), "control_penalty", "must be a finite number > 0, got 0"),
    (with_("margin", -1), "margin", "must be a finite number > 0, got -1"),
    (with_("attention_dims", 12), "attention_dims",
     "must be null or an integer in 1..9, got 12"),
    (with_("attention_dims", 0), "attention_dims", "must be null or an integer in 1..9, got 0"),
    (with_("attention_dims", 9), None, None),
    (with_("attention_dims", 2.0), "attention_dims", "must be null or an integer in 1..9"),
    (with_("max_attention", 0), "max_attention", "must be null or a finite number > 0"),
    (with_("paddle.spin", 1), "paddle.spin", "unknown field (allowed: position, velocity)"),
    (with_("extra", 1), "extra", "unknown field (allowed: horizon, damping"),
    (without("ball.position"), "ball.position", "missing required field"),
    (without("margin"), "margin", "missing required field"),
    (with_("paddle", [0, 0]), "paddle", "must be an object with fields position, velocity"),
    (with_("ball", None), "ball", "must be an object"),
]


@pytest.mark.parametrize(("obj", "field", "fragment"), BAD)
def test_bad_objects_name_the_field(obj, field, fragment):
    if field is None:
        parse_task(obj, "task.json")
        return
    with pytest.raises(InputError) as info:
        parse_task(obj, "task.json")
    msg = str(info.value)
    assert info.value.field == field
    assert msg.startswith(f"task.json: field '{field}': ")
    assert fragment in msg
    assert "\n" not in msg


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e400"])
def test_non_finite_literals_rejected_with_field(literal):
    text = json.dumps(base()).replace('"velocity": 0.05', f'"velocity": {literal}')
    with pytest.raises(InputError, match=r"field 'ball\.velocity': must be a finite number"):
        parse_task_text(text, "task.json")


def test_not_json_reports_position():
    with pytest.raises(InputError,
                       match=r"^task\.json: not valid JSON \(line 2, column \d+\): "):
        parse_task_text('{"horizon": 10,\n "damping" 1}', "task.json")


def test_duplicate_key_and_non_object():
    text = '{"horizon": 10, "horizon": 11}'
    with pytest.raises(InputError, match="field 'horizon': duplicate key"):
        parse_task_text(text, "t")
    with pytest.raises(InputError, match="must be a JSON object"):
        parse_task_text("[1, 2]", "t")


def test_load_task_unreadable(tmp_path):
    with pytest.raises(InputError, match="cannot read file"):
        load_task(tmp_path / "nope.json")
    with pytest.raises(InputError, match="cannot read file"):
        load_task(tmp_path)
    bad = tmp_path / "bin.json"
    bad.write_bytes(b"\xff\xfe{")
    with pytest.raises(InputError, match="not valid UTF-8"):
        load_task(bad)


def test_jsonl_returns_errors_in_place(tmp_path):
    path = tmp_path / "t.jsonl"
    lines = [json.dumps(base()), "", json.dumps(with_("margin", "x")), "{", json.dumps(base())]
    path.write_text("\n".join(lines) + "\n")
    entries = load_tasks_jsonl(path)
    assert [n for n, _ in entries] == [1, 3, 4, 5]
    kinds = [type(item) for _, item in entries]
    assert kinds == [bimanual.TrackingTask, InputError, InputError, bimanual.TrackingTask]
    assert entries[1][1].field == "margin"
    assert str(entries[1][1]).startswith(f"{path}:3: field 'margin'")
    assert "not valid JSON (column" in str(entries[2][1])


def test_taskfile_schema_still_available():
    from bimanual.io import taskio

    model = taskio.TaskFile.model_validate(base())
    assert model.to_task() == parse_task(base())


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(
    st.binary(max_size=60).filter(lambda b: b"\n" not in b),
    st.builds(lambda o: json.dumps(o).encode(), st.dictionaries(
        st.sampled_from(["horizon", "damping", "margin", "paddle", "ball", "attention_dims",
                         "x"]),
        st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=5),
                  st.dictionaries(st.sampled_from(["position", "velocity"]), st.floats()))))),
    max_size=8))
def test_jsonl_any_bytes_one_record_per_line(lines):
    """Whatever the lines hold: one record (a task or a one-line error naming the line) per
    non-blank line, in order, and never an exception."""
    data = b"\n".join(lines)
    table = parse_jsonl_bytes(data, "f.jsonl")
    # a UTF-8 byte-order mark opening the file is an encoding marker, not content: a first
    # line holding only the mark is blank (hypothesis found b"\xef\xbb\xbf" alone)
    body = data.removeprefix(b"\xef\xbb\xbf")
    expected = [i + 1 for i, ln in enumerate(body.split(b"\n")) if ln.strip()]
    assert table.numbers.tolist() == expected
    for i, err in table.errors.items():
        assert err.message.startswith(f"f.jsonl:{expected[i]}: ") and "\n" not in err.message
    for i in range(len(table)):
        if i not in table.errors:
            assert table.task(i).horizon >= 2


def test_every_missing_field_of_a_record_is_named_at_once():
    obj = base()
    for key in ("damping", "margin"):
        del obj[key]
    del obj["ball"]["velocity"]
    with pytest.raises(InputError) as info:
        parse_task(obj, "task.json")
    msg = str(info.value)
    assert info.value.field == "damping"  # the first, in the order of the fields
    assert msg.startswith("task.json: missing required fields 'damping' (a finite number >= 0)")
    assert "'margin' (a finite number > 0)" in msg and "'ball.velocity'" in msg
    # a record whose first problem is a wrong value reports that value, not what is missing
    bad = base()
    bad["horizon"] = 1
    del bad["margin"]
    with pytest.raises(InputError, match=r"field 'horizon': must be an integer"):
        parse_task(bad, "task.json")
    # in a batch each record gets its own list
    text = "\n".join(json.dumps(o) for o in (without("margin"), obj, base())).encode()
    table = parse_jsonl_bytes(text, "b.jsonl")
    assert sorted(table.errors) == [0, 1]
    errors = [table.errors[0], table.errors[1]]
    assert [e.field for e in errors] == ["margin", "damping"]
    assert "missing required fields" in errors[1].message
    assert "field 'margin': missing required field" in errors[0].message


def test_a_misspelled_field_gets_the_closest_name():
    obj = base()
    obj["dampng"] = obj.pop("damping")
    with pytest.raises(InputError, match=r"field 'dampng': unknown field \(did you mean "
                                         r"'damping'\?\)"):
        parse_task(obj, "task.json")
    obj = base()
    obj["paddle"]["positon"] = obj["paddle"].pop("position")
    with pytest.raises(InputError, match=r"field 'paddle.positon': unknown field \(did you "
                                         r"mean 'position'\?\)"):
        parse_task(obj, "task.json")
