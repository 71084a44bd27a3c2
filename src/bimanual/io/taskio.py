r"""The public task file format of ``bimanual track``: parse and validate tasks column-wise.

A task file holds the data of the tracking problem (eq. 10) as one JSON object::

    {"horizon": 10, "damping": 1.0, "control_penalty": 1.0, "margin": 0.03,
     "paddle": {"position": 0.0, "velocity": 0.0},
     "ball": {"position": 0.3, "velocity": 0.05},
     "attention_dims": null, "max_attention": null}

``attention_dims`` and ``max_attention`` may be omitted or ``null``; every other key is
required, unknown and duplicate keys are rejected, strings are never read as numbers,
booleans are not numbers, and every number must be finite (``NaN``/``Infinity`` literals are
refused). ``horizon`` is at most :data:`~bimanual._codes.MAX_HORIZON`. A JSON
Lines file (``.jsonl``) holds one such object per non-empty line.

Validation is column-wise: the records of a batch (JSON objects decoded with :mod:`orjson`,
or the rows of a Parquet/Arrow table, :mod:`bimanual.io.batchio`) become one array per field
and every rule is checked on the arrays at once (:func:`validate_records`,
:func:`validate_columns`). Every bad record still gets its own :class:`InputError`, a single
line naming the record and the field by its dotted path and what is allowed, e.g.
``tasks.jsonl:3: field 'horizon': must be an integer in 2..5000, got 1e+30``; the first bad
field of a record (in the order of the schema) is the one reported.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from operator import itemgetter, methodcaller
from typing import Any

import numpy as np
import orjson

from .._codes import DAMPING_LIMIT, MARGIN_MIN, MAX_HORIZON, PENALTY_RANGE, STATE_LIMIT
from .._errors import BimanualError, did_you_mean
from .._safeio import printable, read_limited_bytes
from ..config import HORIZON_RULE, TASK, TrackingTask, horizons_ok

__all__ = ["InputError", "TaskTable", "load_task", "load_tasks_jsonl", "parse_task",
           "parse_task_text", "parse_jsonl_bytes", "validate_records", "validate_columns",
           "MAX_HORIZON", "MAX_TASK_BYTES", "MAX_INPUT_BYTES",
           "MAX_INPUT_LINES", "FIELDS", "COLUMNS", "STATE_LIMIT", "DAMPING_LIMIT",
           "PENALTY_RANGE", "MARGIN_MIN"]

#: Largest single-task ``.json`` file (bytes).
MAX_TASK_BYTES = 1 << 20
#: Largest batch input (``.jsonl``, Parquet, Arrow) of ``bimanual track`` (bytes, 256 MiB).
MAX_INPUT_BYTES = 256 << 20
#: Most records (non-empty lines or rows) of one batch input.
MAX_INPUT_LINES = 1_000_000

#: Top-level keys of a task object, in schema order.
FIELDS = ("horizon", "damping", "control_penalty", "margin", "paddle", "ball",
          "attention_dims", "max_attention")
#: Flat (dotted) column names of a task table, in schema order.
COLUMNS = ("horizon", "damping", "control_penalty", "margin", "paddle.position",
           "paddle.velocity", "ball.position", "ball.velocity", "attention_dims",
           "max_attention")
_REQUIRED = COLUMNS[:8]
_STATE = ("position", "velocity")
_FIELD_SET = frozenset(FIELDS)
_STATE_SET = frozenset(_STATE)


class InputError(BimanualError):
    """Invalid task input. ``str(err)`` (also ``err.message``) is one line for the user.

    ``field`` is the dotted path of the offending field, or ``None`` when the problem is
    the file itself (unreadable, not JSON, not an object).
    """

    def __init__(self, message: str, field: str | None = None) -> None:
        # one line, control characters and lone surrogates (a key "\\ud800") escaped
        self.message = printable(" ".join(message.splitlines()))
        self.field = field
        super().__init__(self.message)


# ---------------------------------------------------------------- value display


class _NonFinite:
    """Stands in for a ``NaN``/``Infinity`` literal so validation can name its field."""

    def __init__(self, literal: str) -> None:
        self.literal = literal


class _BigInt:
    """An integer literal too long for Python's ``int()`` limit (4300 digits)."""

    def __init__(self, text: str) -> None:
        self.text = text


def _clip(text: str, width: int = 40) -> str:
    return text if len(text) <= width else text[:width - 3] + "..."


def _show(value: Any) -> str:
    if isinstance(value, _NonFinite):
        return value.literal
    if isinstance(value, _BigInt):
        return _clip(value.text)
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        try:
            return _clip(str(value))
        except ValueError:  # over Python's int-to-text limit
            return f"an integer of about {int(value.bit_length() * 0.30103) + 1} digits"
    try:
        text = json.dumps(value, default=lambda v: v.literal if isinstance(v, _NonFinite)
                          else repr(v))
    except (TypeError, ValueError):
        text = repr(value)
    return _clip(text)


# ---------------------------------------------------------------- column-wise validation

_OK, _ABSENT, _NULL, _WRONG = 0, 1, 2, 3  # state of one cell
_HORIZON = HORIZON_RULE
_STATE_TEXT = "must be an object with fields position, velocity"


@dataclass
class _Column:
    """One field of ``n`` records: values, the state of each cell, and its raw value."""

    values: np.ndarray  # float64 (NaN where not a number) or int64 (clipped)
    state: np.ndarray  # int8: _OK, _ABSENT, _NULL or _WRONG
    raw: Callable[[int], Any]  # the record's own value, for messages


_ABSENT_V = object()
_NUM_TYPES = frozenset((int, float))
_INT_CLIP = 1 << 62


def _as_float(v: Any) -> float:
    try:
        return float(v)
    except OverflowError:
        return float("inf") if v > 0 else float("-inf")


def _json_column(cells: list[Any], integer: bool) -> _Column:
    """A column of decoded JSON values: numbers (not booleans) are ``_OK``."""
    n = len(cells)
    kinds = set(map(type, cells))
    good = {int} if integer else _NUM_TYPES
    if kinds <= good:
        try:
            vals = np.array(cells, dtype=np.int64 if integer else float)
            return _Column(vals, np.zeros(n, np.int8), cells.__getitem__)
        except OverflowError:
            pass
    state = np.zeros(n, np.int8)
    vals = np.zeros(n, np.int64) if integer else np.full(n, np.nan)
    for i, v in enumerate(cells):
        t = type(v)
        if t is int or (t is float and not integer):
            vals[i] = (min(max(v, -_INT_CLIP), _INT_CLIP) if integer else _as_float(v))
        elif t is _BigInt:
            if integer:
                vals[i] = -_INT_CLIP if v.text.startswith("-") else _INT_CLIP
            else:
                vals[i] = float("-inf") if v.text.startswith("-") else float("inf")
        elif v is _ABSENT_V:
            state[i] = _ABSENT
        elif v is None:
            state[i] = _NULL
        elif t is _NonFinite and not integer:
            vals[i] = float(v.literal.replace("Infinity", "inf"))
        else:
            state[i] = _WRONG
    return _Column(vals, state, cells.__getitem__)


class _Report:
    """The first error of each record (checks run in schema order); when it is a missing
    field, every missing field of the record, in one error."""

    def __init__(self, where: Callable[[int], str]) -> None:
        self.where = where
        self.errors: dict[int, InputError] = {}
        self.missing: dict[int, list[tuple[str, str]]] = {}

    def flag_missing(self, absent: np.ndarray, field: str, what: str) -> None:
        """``field`` is missing where ``absent``; ``what`` it must be (``a finite number``)."""
        if not absent.any():
            return
        for i in np.flatnonzero(absent).tolist():
            if i not in self.errors:
                self.missing[i] = []
            elif i not in self.missing:
                continue  # the record's first error is another one
            self.missing[i].append((field, what))
            fields = self.missing[i]
            if len(fields) == 1:
                text = f"{self.where(i)}: field '{field}': missing required field ({what})"
            else:
                text = (f"{self.where(i)}: missing required fields " + ", ".join(
                    f"'{f}' ({w})" for f, w in fields))
            self.errors[i] = InputError(text, fields[0][0])

    def flag(self, bad: np.ndarray, field: str, text: Callable[[int], str]) -> None:
        if not bad.any():
            return
        for i in np.flatnonzero(bad).tolist():
            if i not in self.errors:
                self.errors[i] = InputError(f"{self.where(i)}: field '{field}': {text(i)}",
                                            field)

    def flag_one(self, i: int, field: str | None, text: str) -> None:
        if i not in self.errors:
            head = f"{self.where(i)}: field '{field}': " if field else f"{self.where(i)}: "
            self.errors[i] = InputError(head + text, field)


@dataclass
class TaskTable:
    """Validated tracking tasks (eq. 10), one entry per input record, as columns.

    Attributes
    ----------
    source : str
        File name used in messages.
    numbers : (n,) int64
        1-based record number: the line of a ``.jsonl`` file, the row of a table.
    valid : (n,) bool
        Records that passed every check; the columns hold their values.
    horizon, attention_dims : (n,) int64
        ``N``; ``attention_dims`` 0 stands for null (full horizon).
    damping, control_penalty, margin, paddle_position, paddle_velocity, ball_position,
    ball_velocity, max_attention : (n,) float64
        The task fields (units of :class:`~bimanual.attention.problems.TrackingTask`);
        ``max_attention`` is ``inf`` for null.
    errors : dict[int, InputError]
        Index (0-based) -> the record's one-line error, for every invalid record.
    """

    source: str
    numbers: np.ndarray
    valid: np.ndarray
    horizon: np.ndarray
    damping: np.ndarray
    control_penalty: np.ndarray
    margin: np.ndarray
    paddle_position: np.ndarray
    paddle_velocity: np.ndarray
    ball_position: np.ndarray
    ball_velocity: np.ndarray
    attention_dims: np.ndarray
    max_attention: np.ndarray
    errors: dict[int, InputError]

    def __len__(self) -> int:
        return int(self.numbers.shape[0])

    @property
    def free_dims(self) -> np.ndarray:
        """Free entries at the end of ``q_p`` per record (``N - 1`` for null)."""
        return np.where(self.attention_dims > 0, self.attention_dims, self.horizon - 1)

    def task(self, i: int) -> TrackingTask:
        """Record ``i`` (valid) as a :class:`TrackingTask`."""
        k = int(self.attention_dims[i])
        umax = float(self.max_attention[i])
        return TrackingTask(
            horizon=int(self.horizon[i]), damping=float(self.damping[i]),
            control_penalty=float(self.control_penalty[i]), margin=float(self.margin[i]),
            paddle_position=float(self.paddle_position[i]),
            paddle_velocity=float(self.paddle_velocity[i]),
            ball_position=float(self.ball_position[i]),
            ball_velocity=float(self.ball_velocity[i]), attention_dims=k or None,
            max_attention=None if umax == float("inf") else umax)


def validate_columns(cols: dict[str, _Column], n: int, source: str,
                     where: Callable[[int], str], numbers: np.ndarray,
                     report: _Report | None = None) -> TaskTable:
    """Check the columns of ``n`` records (every rule of the schema, vectorised).

    ``cols`` maps each name of :data:`COLUMNS` to a column (absent optional columns may be
    left out); ``report`` may already hold record-level errors (not an object, unknown or
    duplicate key), which take precedence.
    """
    rep = report or _Report(where)
    allowed_horizon = _HORIZON
    # horizon: an integer in 2..MAX_HORIZON
    h = cols["horizon"]
    rep.flag_missing(h.state == _ABSENT, "horizon", allowed_horizon.removeprefix("must be "))
    rep.flag((h.state != _OK) | ~horizons_ok(h.values), "horizon",
             lambda i: f"{allowed_horizon}, got {_show(h.raw(i))}")
    for name in COLUMNS[1:8]:
        if name == "paddle.position" and "paddle" in cols:
            _flag_state(rep, cols["paddle"], "paddle")
        if name == "ball.position" and "ball" in cols:
            _flag_state(rep, cols["ball"], "ball")
        _flag_number(rep, name, cols[name], nullable=False)
    # attention_dims: null or an integer in 1..N-1
    k = cols.get("attention_dims")
    hv = h.values
    if k is not None:
        def k_text(i: int) -> str:
            n_i = int(hv[i]) if h.state[i] == _OK and horizons_ok(hv[i]) else None
            rng = f"1..{n_i - 1}" if n_i else "1..horizon-1"
            return f"must be null or an integer in {rng}, got {_show(k.raw(i))}"

        given = k.state == _OK
        rep.flag((k.state == _WRONG) | (given & ((k.values < 1) | (k.values >= hv))),
                 "attention_dims", k_text)
        kvals = np.where(given, k.values, 0)
    else:
        kvals = np.zeros(n, np.int64)
    m = cols.get("max_attention")
    if m is not None:
        _flag_number(rep, "max_attention", m, nullable=True)
        umax = np.where(m.state == _OK, m.values, np.inf)
    else:
        umax = np.full(n, np.inf)
    valid = np.ones(n, bool)
    if rep.errors:
        valid[list(rep.errors)] = False

    def col(name: str) -> np.ndarray:
        return np.where(valid, cols[name].values, np.nan)

    return TaskTable(
        source=source, numbers=numbers, valid=valid,
        horizon=np.where(valid, h.values, 0).astype(np.int64), damping=col("damping"),
        control_penalty=col("control_penalty"), margin=col("margin"),
        paddle_position=col("paddle.position"), paddle_velocity=col("paddle.velocity"),
        ball_position=col("ball.position"), ball_velocity=col("ball.velocity"),
        attention_dims=np.where(valid, kvals, 0).astype(np.int64), max_attention=umax,
        errors=dict(sorted(rep.errors.items())))


def _flag_state(rep: _Report, c: _Column, name: str) -> None:
    rep.flag_missing(c.state == _ABSENT, name, _STATE_TEXT.removeprefix("must be "))
    rep.flag(c.state != _OK, name, lambda i: f"{_STATE_TEXT}, got {_show(c.raw(i))}")


def _flag_number(rep: _Report, name: str, c: _Column, nullable: bool) -> None:
    spec = TASK.by_key(name)  # the rule and the input limit of the field (the one schema)
    text = spec.rule()
    if not nullable:
        rep.flag_missing(c.state == _ABSENT, name, text.removeprefix("must be "))
    ok = c.state == _OK
    bad = (c.state == _WRONG) | (ok & ~np.isfinite(c.values))
    if not nullable:
        bad |= c.state != _OK
    bad |= ok & spec.outside(c.values)
    rep.flag(bad, name, lambda i: f"{text}, got {_show(c.raw(i))}")
    if spec.limit is not None:  # (a record keeps its first error: the rule above, if broken)
        beyond = ok & ~bad & spec.beyond_limit(c.values)
        limit = spec.limit_rule()
        rep.flag(beyond, name, lambda i: f"{limit}, got {_show(c.raw(i))}")


def validate_records(records: Sequence[Any], source: str, where: Callable[[int], str],
                     numbers: np.ndarray | None = None) -> TaskTable:
    """Validate decoded JSON records (each a task object, or an :class:`InputError` for a
    record that could not be decoded) column-wise; see :class:`TaskTable`."""
    n = len(records)
    rep = _Report(where)
    numbers = np.arange(1, n + 1) if numbers is None else numbers
    objs: list[Any] = list(records)
    if set(map(type, objs)) != {dict}:
        for i, r in enumerate(records):
            if type(r) is not dict:
                if isinstance(r, InputError):
                    rep.errors[i] = r
                else:
                    rep.flag_one(i, None, f"must be a JSON object with fields "
                                 f"{', '.join(FIELDS)}, got {_show(r)}")
                objs[i] = {}
    if not all(map(_FIELD_SET.issuperset, objs)):
        for i, r in enumerate(objs):
            if not _FIELD_SET.issuperset(r):
                key = next(k for k in r if k not in _FIELD_SET)
                rep.flag_one(i, _clip(key), f"unknown field{did_you_mean(key, FIELDS)} "
                             f"(allowed: {', '.join(FIELDS)})")
    cols: dict[str, _Column] = {}
    for name in FIELDS:
        cells = _cells(objs, name)
        if name in ("paddle", "ball"):
            cols[name] = _state_column(cells)
            dicts = set(map(type, cells)) == {dict}
            if not dicts or not all(map(_STATE_SET.issuperset, cells)):
                for i, v in enumerate(cells):
                    if type(v) is dict and not _STATE_SET.issuperset(v):
                        key = next(k for k in v if k not in _STATE_SET)
                        rep.flag_one(i, f"{name}.{_clip(key)}",
                                     f"unknown field{did_you_mean(key, _STATE)} (allowed: "
                                     f"{', '.join(_STATE)})")
            for sub in _STATE:
                sub_cells = (_cells(cells, sub) if dicts else
                             [v.get(sub, _ABSENT_V) if type(v) is dict else None
                              for v in cells])
                cols[f"{name}.{sub}"] = _json_column(sub_cells, integer=False)
        else:
            cols[name] = _json_column(cells, integer=name in ("horizon", "attention_dims"))
    # record-level errors come first; then the fields in schema order
    return validate_columns(cols, n, source, where, numbers, rep)


def _cells(objs: list[dict], name: str) -> list[Any]:
    """``obj[name]`` of every object (:data:`_ABSENT_V` where absent)."""
    try:
        return list(map(itemgetter(name), objs))
    except KeyError:
        return [r.get(name, _ABSENT_V) for r in objs]


def _state_column(cells: list[Any]) -> _Column:
    if set(map(type, cells)) == {dict}:
        return _Column(np.zeros(len(cells)), np.zeros(len(cells), np.int8), cells.__getitem__)
    state = np.fromiter((_OK if type(v) is dict else _ABSENT if v is _ABSENT_V else _WRONG
                         for v in cells), np.int8, len(cells))
    return _Column(np.zeros(len(cells)), state, cells.__getitem__)


# ---------------------------------------------------------------- decoding


class _Dups(dict):
    """A decoded object that had a duplicate key (``dup``)."""

    dup: str


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    dup = None
    for key, value in pairs:
        if key in out and dup is None:
            dup = key
        out[key] = value
    if dup is None:
        return out
    marked = _Dups(out)
    marked.dup = dup
    return marked


def _parse_int(text: str) -> int | _BigInt:
    return int(text) if len(text) <= 4000 else _BigInt(text)


def _decode_exact(data: bytes, source: str, multiline: bool) -> Any:
    """Decode one JSON document with the standard library, exactly: ``NaN``/``Infinity``
    and huge integers become markers, a duplicate key (top level or in ``paddle``/``ball``)
    an :class:`InputError`. Returns the object or an :class:`InputError`."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        return InputError(f"{source}: not valid UTF-8 (byte {exc.start})")
    try:
        obj = json.loads(text, parse_constant=_NonFinite, object_pairs_hook=_pairs,
                         parse_int=_parse_int)
    except json.JSONDecodeError as exc:
        where = (f"line {exc.lineno}, column {exc.colno}" if multiline
                 else f"column {exc.colno}")
        return InputError(f"{source}: not valid JSON ({where}): {exc.msg}")
    except (RecursionError, MemoryError):
        return InputError(f"{source}: not valid JSON: nested too deeply")
    except ValueError as exc:  # e.g. a number too long to convert
        return InputError(f"{source}: not valid JSON: {_clip(str(exc), 80)}")
    if isinstance(obj, _Dups):
        return InputError(f"{source}: field '{_clip(obj.dup)}': duplicate key", obj.dup)
    if isinstance(obj, dict):
        for name in ("paddle", "ball"):
            sub = obj.get(name)
            if isinstance(sub, _Dups):
                field = f"{name}.{_clip(sub.dup)}"
                return InputError(f"{source}: field '{field}': duplicate key", field)
    return obj


def _quotes_expected(obj: Any) -> int:
    """``2 ×`` the keys of a task object (top level and ``paddle``/``ball``): the ``"``
    count of a line whose only strings are those keys."""
    if type(obj) is not dict:
        return -1
    count = len(obj)
    for name in ("paddle", "ball"):
        sub = obj.get(name)
        if type(sub) is dict:
            count += len(sub)
    return 2 * count


def _keys_total(records: list[Any]) -> int:
    """Keys of every record (top level and ``paddle``/``ball``), or -1 if one is not an
    object."""
    if set(map(type, records)) != {dict}:
        return -1
    total = sum(map(len, records))
    for name in ("paddle", "ball"):
        subs = [r.get(name) for r in records]
        total += sum(map(len, subs)) if set(map(type, subs)) == {dict} else sum(
            len(v) for v in subs if type(v) is dict)
    return total


def parse_jsonl_bytes(data: bytes, source: str) -> TaskTable:
    """Decode and validate a JSON Lines batch (one task object per non-empty line).

    Each line is decoded with :func:`orjson.loads`; a line that orjson refuses (not JSON,
    ``NaN``, not UTF-8, ...) or whose ``"`` count shows a string or a duplicate key (orjson
    keeps the last of duplicates silently) is decoded again exactly with the standard
    library, so its error names the field. Blank lines are skipped (their numbers are not
    used). Raises :class:`InputError` only when the batch is over :data:`MAX_INPUT_LINES`.
    """
    data = data.removeprefix(b"\xef\xbb\xbf")
    lines = data.split(b"\n")
    keep = [i for i, ln in enumerate(lines) if ln.strip()]
    if len(keep) > MAX_INPUT_LINES:
        raise InputError(f"{source}: more than {MAX_INPUT_LINES:,} non-empty lines "
                         f"(the batch limit MAX_INPUT_LINES)")
    body = [lines[i] for i in keep] if len(keep) != len(lines) else lines
    nums = np.array(keep, dtype=np.int64) + 1
    loads = orjson.loads
    try:
        records: list[Any] = list(map(loads, body))
    except orjson.JSONDecodeError:
        records = []
        for lineno, line in zip(nums.tolist(), body, strict=True):
            try:
                records.append(loads(line))
            except orjson.JSONDecodeError:
                records.append(_decode_exact(line, f"{source}:{lineno}", multiline=False))
    # every key is a quoted string: more quotes than 2 x keys means a string value or a
    # duplicate key somewhere; those lines are decoded again exactly
    if sum(map(methodcaller("count", b'"'), body)) != 2 * _keys_total(records):
        for j, (lineno, line) in enumerate(zip(nums.tolist(), body, strict=True)):
            if not isinstance(records[j], InputError) and \
                    line.count(b'"') != _quotes_expected(records[j]):
                records[j] = _decode_exact(line, f"{source}:{lineno}", multiline=False)
    return validate_records(records, source, lambda i: f"{source}:{nums[i]}", nums)


# ---------------------------------------------------------------- single tasks


def parse_task(obj: Any, source: str = "task") -> TrackingTask:
    """Validate one decoded JSON object and build its :class:`TrackingTask`.

    Raises
    ------
    InputError
        One line, ``"<source>: field '<dotted.path>': <what is allowed>, got <value>"``.
    """
    table = validate_records([obj], source, lambda i: source)
    if table.errors:
        raise table.errors[0]
    return table.task(0)


def parse_task_text(text: str | bytes, source: str = "task",
                    line: int | None = None) -> TrackingTask:
    """Decode JSON ``text`` (refusing ``NaN``/``Infinity``) and :func:`parse_task` it.

    ``line`` is the file line of ``text`` for JSON Lines input (used in error positions).
    """
    data = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else text
    obj = _decode_exact(data.removeprefix(b"\xef\xbb\xbf"), source, multiline=line is None)
    if isinstance(obj, InputError):
        raise obj
    return parse_task(obj, source)


def load_task(path: str | os.PathLike[str]) -> TrackingTask:
    """Read one task from a JSON file (at most :data:`MAX_TASK_BYTES`). Raises
    :class:`InputError` (one line) on bad input."""
    data = read_limited_bytes(path, MAX_TASK_BYTES, InputError, "a task file (MAX_TASK_BYTES)")
    return parse_task_text(data, os.fspath(path))


def load_tasks_jsonl(
    path: str | os.PathLike[str],
) -> list[tuple[int, TrackingTask | InputError]]:
    """Read a JSON Lines file: ``(line number, task or its InputError)`` per non-empty line.

    Only an unreadable or over-limit file raises :class:`InputError`; a bad line is
    returned in place. (``bimanual track`` uses the column form,
    :func:`parse_jsonl_bytes`.)
    """
    name = os.fspath(path)
    table = parse_jsonl_bytes(read_limited_bytes(path, MAX_INPUT_BYTES, InputError,
                                                 "a batch input (MAX_INPUT_BYTES)"), name)
    return [(int(table.numbers[i]), table.errors[i] if i in table.errors else table.task(i))
            for i in range(len(table))]


def __getattr__(name: str) -> Any:
    """``TaskFile``: the schema :data:`bimanual.config.TASK` as a pydantic model (with the
    input limits), built on first use (kept for callers of the earlier API; the parser above
    does not use pydantic, which costs start-up time)."""
    if name != "TaskFile":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

    class TaskFile(TASK.model(limits=True)):  # type: ignore[misc]
        """Schema of one task object; :meth:`to_task` gives the :class:`TrackingTask`."""

        def to_task(self) -> TrackingTask:
            return TrackingTask(**TASK.from_model(self))

    globals()["TaskFile"] = TaskFile
    return TaskFile
