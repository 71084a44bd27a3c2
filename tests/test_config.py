"""Configuration (bimanual.config): one schema per record, from which the dataclasses, the
column records, the task files and the scenario files take their checks."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from bimanual import TaskError
from bimanual.config import (
    COORDINATION,
    RALLY,
    TASK,
    Coordination,
    CoordinationArrays,
    PaddleConfig,
    RallyConfig,
    SolverOptions,
    TaskArrays,
    TrackingTask,
)
from bimanual.io import taskio
from bimanual.io.taskio import InputError, parse_task
from bimanual.rally.scenarios import ScenarioError, parse_scenario

GOOD = {"horizon": 10, "damping": 1.0, "control_penalty": 1.0, "margin": 0.03,
        "paddle": {"position": 0.0, "velocity": 0.0}, "ball": {"position": 0.3, "velocity": 0.05}}
#: the dataclass fields of TrackingTask with a lower bound, and their task-file paths
BOUNDED = [s for s in TASK if s.kind is float and s.lo is not None]


def _file(key: str, value) -> dict:
    obj = {k: dict(v) if isinstance(v, dict) else v for k, v in GOOD.items()}
    head, _, sub = key.partition(".")
    if sub:
        obj[head][sub] = value
    else:
        obj[head] = value
    return obj


def _arrays(**over) -> TaskArrays:
    cols = {"horizon": 10, "damping": [1.0] * 3, "control_penalty": 1.0, "margin": 0.03,
            "paddle_position": 0.0, "paddle_velocity": 0.0, "ball_position": 0.3,
            "ball_velocity": 0.05}
    return TaskArrays(**{**cols, **over})


@pytest.mark.parametrize("spec", BOUNDED, ids=[s.key for s in BOUNDED])
def test_one_bound_for_the_dataclass_the_columns_the_file_and_the_pydantic_model(spec):
    """The bound of each field is refused just outside and accepted at a value inside, in
    every form the schema is checked in, each message naming the field."""
    bad = spec.lo if spec.lo_open else spec.lo - 1.0
    good = spec.lo + 1.0
    with pytest.raises(TaskError, match=rf"^{spec.key}: must be {spec.bounds()}"):
        TrackingTask(**{spec.attr: bad})
    with pytest.raises(TaskError, match=rf"^{spec.attr}\[1\]: must be {spec.bounds()}"):
        _arrays(**{spec.attr: [good, bad, good]})
    with pytest.raises(InputError, match=rf"field '{spec.key}': {spec.rule()}"):
        parse_task(_file(spec.key, bad))
    with pytest.raises(ValueError):
        taskio.TaskFile.model_validate(_file(spec.key, bad))
    TrackingTask(**{spec.attr: good})
    _arrays(**{spec.attr: [good] * 3})
    assert taskio.TaskFile.model_validate(_file(spec.key, good)).to_task() == parse_task(
        _file(spec.key, good))


def test_input_limits_apply_to_files_not_to_the_library():
    spec = TASK["paddle_position"]
    assert spec.limit == (-1e5, 1e5)
    TrackingTask(paddle_position=2e5)  # the library takes any finite number
    with pytest.raises(InputError, match=r"within ±100000 \(the input limit\)"):
        parse_task(_file("paddle.position", 2e5))
    with pytest.raises(ScenarioError, match="key 'left.position'"):
        parse_scenario({"name": "x", "left": {"position": 2e5}})


@pytest.mark.parametrize("value", ["0.05", True, None, [0.05]])
def test_a_string_or_a_boolean_is_never_a_number(value):
    with pytest.raises(TaskError, match="margin: must be a number"):
        TrackingTask(margin=value)
    with pytest.raises(InputError, match="field 'margin'"):
        parse_task(_file("margin", value))
    with pytest.raises(ScenarioError, match="key 'margin'"):
        parse_scenario({"name": "x", "margin": value})
    with pytest.raises(ScenarioError, match="key 'ball.position'"):
        parse_scenario({"name": "x", "ball": {"position": value}})


def test_the_scenario_file_and_rally_config_share_the_rally_schema():
    keys = [s.key for s in RALLY]
    assert keys[:3] == ["name", "description", "collisions"]
    assert {"coordination.enabled", "coordination.margin", "ball.toward", "reading.estimate",
            "workspace.limit", "left", "right"} <= set(keys)
    cfg = parse_scenario({"name": "x", "left": {"damping": 2.0}, "coordination": {
        "margin": 0.1}, "reading": {"idle_paddle": "hold"}, "workspace": {"limit": 2.0}})
    assert cfg == RallyConfig(name="x", attention_dims=None, left=PaddleConfig(damping=2.0),
                              coordination_margin=0.1, idle_paddle="hold",
                              workspace_limit=2.0)
    assert RALLY["attention_dims"].default == 4 and RALLY["attention_dims"].in_files is None


@pytest.mark.parametrize("kw, pattern", [
    ({"left": PaddleConfig(damping=-1.0)}, r"^left\.damping: must be >= 0, got -1\.0"),
    ({"right": PaddleConfig(control_penalty=0)}, r"^right\.control_penalty: must be > 0"),
    ({"coordination_margin": 0.0}, r"^coordination\.margin: must be > 0"),
    ({"centering": 1.5}, r"^coordination\.centering: must be in \[0, 1\], got 1\.5"),
    ({"collisions": 0}, r"^RallyConfig\.collisions must be an integer >= 1, got 0"),
    ({"horizon": 2, "attention_dims": None},
     r"^RallyConfig\.horizon must be >= 3 with coordination"),
    ({"workspace_limit": 0.0}, r"^RallyConfig\.workspace_limit must be > 0, got 0\.0"),
    ({"estimate": "exactly"}, r"^RallyConfig\.estimate must be one of clamped, "),
])
def test_rally_config_names_each_field_as_its_scenario_key_or_record(kw, pattern):
    with pytest.raises(TaskError, match=pattern):
        RallyConfig(**kw)
    assert RallyConfig(horizon=2, attention_dims=None, coordination=False).horizon == 2


def test_records_validate_once_at_construction_and_replace_validates_the_variant():
    task = TrackingTask(ball_position=0.3)
    with pytest.raises(TaskError, match="damping"):
        dataclasses.replace(task, damping=-1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        task.damping = 2.0  # type: ignore[misc]
    opts = SolverOptions(max_iterations=np.int64(5))
    assert opts.max_iterations == 5
    with pytest.raises(TaskError, match=r"^SolverOptions\.tolerance must be in \(0, 1\)"):
        SolverOptions(tolerance=1.0)


def test_columns_obey_the_scalar_rules_of_their_record():
    with pytest.raises(TaskError, match=r"^centering\[1\]: must be in \[0, 1\]"):
        CoordinationArrays(damping=[1.0, 1.0], control_penalty=1.0, position=0.0,
                           centering=[1.0, 1.2])
    with pytest.raises(TaskError, match=r"^max_attention\[0\]: must be > 0, got -inf"):
        _arrays(max_attention=[-math.inf, 1.0, math.inf])
    assert _arrays(max_attention=[math.inf] * 3).max_attention.tolist() == [math.inf] * 3
    with pytest.raises(TaskError, match=r"^attention_dims: must be null or an integer in 1\.\.9"):
        _arrays(attention_dims=10)
    with pytest.raises(TaskError, match="coordination.estimate: must be one of"):
        Coordination(1.0, 1.0, 0.0, estimate="max")
    assert [s.attr for s in COORDINATION] == list(CoordinationArrays._ARRAYS)


def test_every_spec_has_a_doc_and_the_rules_read_as_the_files_say():
    for schema in (TASK, COORDINATION, RALLY):
        for s in schema:
            assert s.doc, s.key
    assert TASK["horizon"].rule() == "must be an integer in 2..5000"
    assert TASK["damping"].rule() == "must be a finite number >= 0"
    assert TASK["max_attention"].rule() == "must be null or a finite number > 0"
    assert TASK["control_penalty"].limit_rule() == ("must be in 1e-12..1e+12 (the input "
                                                    "limits)")


def test_the_coupled_actuator_rules_name_the_field_and_count_what_they_limit():
    """One home for the coupled-actuator rules (rally configs and the batch path call it):
    at most RICCATI_THRESHOLD weights per flight, q_v[N] counted when coordinated; no held
    paddle; only the clamped and signed readings of eq. (20)."""
    from bimanual._codes import RICCATI_THRESHOLD
    from bimanual.config import check_coupled

    check_coupled(RICCATI_THRESHOLD, coordinated=False)
    check_coupled(RICCATI_THRESHOLD - 1, coordinated=True, estimates=("clamped", "signed"))
    with pytest.raises(TaskError, match=rf"\({RICCATI_THRESHOLD - 1} free steps here\), got "
                                        rf"{RICCATI_THRESHOLD} free steps"):
        check_coupled(RICCATI_THRESHOLD, coordinated=True)
    with pytest.raises(TaskError, match="reading.idle_paddle = 'hold'"):
        check_coupled(4, coordinated=False, held=True)
    with pytest.raises(TaskError, match="reading.estimate = 'exact'") as err:
        check_coupled(4, coordinated=True, estimates=("exact",), name=lambda attr: attr)
    assert err.value.field == "coupling_strength"
