r"""The public task file format of ``bimanual track``: parse, validate, build a task.

A task file holds the data of the tracking problem (eq. 10) as one JSON object::

    {"horizon": 10, "damping": 1.0, "control_penalty": 1.0, "margin": 0.03,
     "paddle": {"position": 0.0, "velocity": 0.0},
     "ball": {"position": 0.3, "velocity": 0.05},
     "attention_dims": null, "max_attention": null}

``max_attention`` may be omitted; ``attention_dims`` is required but may be ``null`` (full
horizon); every other key is required, unknown keys are rejected, strings are never read as numbers, booleans are not
numbers, and every number must be finite (``NaN``/``Infinity`` literals are refused). A JSON
Lines file (``.jsonl``) holds one such object per non-empty line.

Every problem becomes one :class:`InputError` whose message is a single line naming the
field by its dotted path and what is allowed, e.g.
``task.json: field 'attention_dims': must be null or an integer in 1..9, got 12``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ._errors import BimanualError, TaskError
from .attention import TrackingTask

__all__ = ["InputError", "TaskFile", "load_task", "load_tasks_jsonl", "parse_task",
           "parse_task_text"]


class InputError(BimanualError):
    """Invalid task input. ``str(err)`` (also ``err.message``) is one line for the user.

    ``field`` is the dotted path of the offending field, or ``None`` when the problem is
    the file itself (unreadable, not JSON, not an object).
    """

    def __init__(self, message: str, field: str | None = None) -> None:
        self.message = " ".join(message.splitlines())
        self.field = field
        super().__init__(self.message)


# ---------------------------------------------------------------- schema

_STRICT = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


class _State(BaseModel):
    """Position (m) and vertical velocity (m/step) at ``t = 1``."""

    model_config = _STRICT
    position: float
    velocity: float


class TaskFile(BaseModel):
    """Schema of one task object; :meth:`to_task` gives the :class:`TrackingTask`."""

    model_config = _STRICT
    horizon: int = Field(ge=2)
    damping: float = Field(ge=0)
    control_penalty: float = Field(gt=0)
    margin: float = Field(gt=0)
    paddle: _State
    ball: _State
    attention_dims: Annotated[int, Field(ge=1)] | None  # required key; null = full horizon
    max_attention: Annotated[float, Field(gt=0)] | None = None

    def to_task(self) -> TrackingTask:
        return TrackingTask(
            horizon=self.horizon, damping=self.damping, control_penalty=self.control_penalty,
            margin=self.margin, paddle_position=self.paddle.position,
            paddle_velocity=self.paddle.velocity, ball_position=self.ball.position,
            ball_velocity=self.ball.velocity, attention_dims=self.attention_dims,
            max_attention=self.max_attention,
        )


_MODELS: dict[tuple[str, ...], type[BaseModel]] = {
    (): TaskFile, ("paddle",): _State, ("ball",): _State,
}
_NUMBER = "must be a finite number"
_ALLOWED = {
    "horizon": "must be an integer >= 2",
    "damping": f"{_NUMBER} >= 0",
    "control_penalty": f"{_NUMBER} > 0",
    "margin": f"{_NUMBER} > 0",
    "paddle": "must be an object with fields position, velocity",
    "ball": "must be an object with fields position, velocity",
    "paddle.position": _NUMBER,
    "paddle.velocity": _NUMBER,
    "ball.position": _NUMBER,
    "ball.velocity": _NUMBER,
    "max_attention": "must be null or a finite number > 0",
}


class _NonFinite:
    """Stands in for a ``NaN``/``Infinity`` literal so validation can name its field."""

    def __init__(self, literal: str) -> None:
        self.literal = literal


def _show(value: Any) -> str:
    if isinstance(value, _NonFinite):
        return value.literal
    try:
        text = json.dumps(value, default=lambda v: v.literal if isinstance(v, _NonFinite)
                          else repr(v))
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _allowed(field: str, obj: Mapping[str, Any]) -> str:
    if field == "attention_dims":
        n = obj.get("horizon")
        if isinstance(n, int) and not isinstance(n, bool) and n >= 2:
            return f"must be null or an integer in 1..{n - 1}"
        return "must be null or an integer in 1..horizon-1"
    return _ALLOWED.get(field, "invalid value")


def _describe(err: Mapping[str, Any], obj: Mapping[str, Any], source: str) -> InputError:
    loc = tuple(str(p) for p in err["loc"])
    field = ".".join(loc)
    kind = err["type"]
    if kind == "extra_forbidden":
        allowed = ", ".join(_MODELS.get(loc[:-1], TaskFile).model_fields)
        text = f"unknown field (allowed: {allowed})"
    elif kind == "missing":
        text = f"missing required field ({_allowed(field, obj).removeprefix('must be ')})"
    else:
        text = f"{_allowed(field, obj)}, got {_show(err.get('input'))}"
    return InputError(f"{source}: field '{field}': {text}", field)


# ---------------------------------------------------------------- parsing


def parse_task(obj: Any, source: str = "task") -> TrackingTask:
    """Validate one decoded JSON object and build its :class:`TrackingTask`.

    Raises
    ------
    InputError
        One line, ``"<source>: field '<dotted.path>': <what is allowed>, got <value>"``.
    """
    if not isinstance(obj, dict):
        raise InputError(f"{source}: must be a JSON object with fields "
                         f"{', '.join(TaskFile.model_fields)}, got {_show(obj)}")
    try:
        model = TaskFile.model_validate(obj)
    except ValidationError as exc:
        raise _describe(exc.errors(include_url=False)[0], obj, source) from None
    try:
        return model.to_task()
    except TaskError as exc:  # cross-field rules (attention_dims <= horizon - 1)
        raise InputError(f"{source}: field '{exc.field}': {exc.detail}", exc.field) from None


def _reject_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _Duplicate(key)
        out[key] = value
    return out


class _Duplicate(Exception):
    def __init__(self, key: str) -> None:
        self.key = key


def parse_task_text(text: str, source: str = "task", line: int | None = None) -> TrackingTask:
    """Decode JSON ``text`` (refusing ``NaN``/``Infinity``) and :func:`parse_task` it.

    ``line`` is the file line of ``text`` for JSON Lines input (used in error positions).
    """
    try:
        obj = json.loads(text, parse_constant=_NonFinite, object_pairs_hook=_reject_duplicates)
    except json.JSONDecodeError as exc:
        where = (f"line {exc.lineno}, column {exc.colno}" if line is None
                 else f"column {exc.colno}")
        raise InputError(f"{source}: not valid JSON ({where}): {exc.msg}") from None
    except _Duplicate as exc:
        raise InputError(f"{source}: field '{exc.key}': duplicate key", exc.key) from None
    except RecursionError:
        raise InputError(f"{source}: not valid JSON: nested too deeply") from None
    return parse_task(obj, source)


def _read(path: str | os.PathLike[str]) -> str:
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise InputError(f"{os.fspath(path)}: cannot read file: "
                         f"{exc.strerror or type(exc).__name__}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{os.fspath(path)}: not valid UTF-8 (byte {exc.start})") from None


def load_task(path: str | os.PathLike[str]) -> TrackingTask:
    """Read one task from a JSON file. Raises :class:`InputError` (one line) on bad input."""
    return parse_task_text(_read(path), os.fspath(path))


def load_tasks_jsonl(
    path: str | os.PathLike[str],
) -> list[tuple[int, TrackingTask | InputError]]:
    """Read a JSON Lines file: ``(line number, task or its InputError)`` per non-empty line.

    Only an unreadable file raises :class:`InputError`; a bad line is returned in place.
    """
    name = os.fspath(path)
    out: list[tuple[int, TrackingTask | InputError]] = []
    for lineno, text in enumerate(_read(path).split("\n"), start=1):
        text = text.removesuffix("\r")
        if not text.strip():
            continue
        try:
            out.append((lineno, parse_task_text(text, f"{name}:{lineno}", line=lineno)))
        except InputError as exc:
            out.append((lineno, exc))
    return out
