r"""Batch input and output of ``bimanual track``: JSON Lines, Parquet and Arrow, column-wise.

* :func:`read_tasks` — a ``.jsonl`` file (decoded with :mod:`orjson`) or a Parquet/Arrow
  table (``pyarrow``, the ``io`` extra) into one validated
  :class:`~bimanual.io.taskio.TaskTable`.
* :func:`solve_table` — every valid record, grouped by ``(horizon, free entries)``, each
  group one :class:`~bimanual.attention.batch.TaskArrays` solved by
  :func:`~bimanual.attention.batch.solve_arrays` (eq. 10), as :func:`solve_many` does.
* :func:`jsonl_bytes`, :func:`arrow_table` — the results, written from the result columns
  (no per-result dictionary): the JSON contract of :meth:`AttentionResult.to_dict` plus
  ``"line"``; non-finite numbers become ``null``.
* :func:`write_results` — atomically (:func:`bimanual._safeio.atomic_write`: a temporary file
  in the destination's folder, then :func:`os.replace`; a reader never sees half a file, and
  a symlink at the destination is replaced, never written through).

The formats, the columns and the limits are documented in ``docs/batch-io.md``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import orjson

from .._codes import MAX_HORIZON
from .._safeio import atomic_write, read_limited_bytes, short
from ..attention.batch import solve_arrays
from ..config import TaskArrays
from ..results import BatchResult, Status
from .taskio import (
    _NULL,
    _OK,
    _WRONG,
    COLUMNS,
    MAX_INPUT_BYTES,
    MAX_INPUT_LINES,
    InputError,
    TaskTable,
    _Column,
    parse_jsonl_bytes,
    validate_columns,
)

__all__ = ["FORMATS", "input_format", "output_format", "read_tasks", "solve_table",
           "Solved", "jsonl_bytes", "arrow_table", "results_writer", "write_results",
           "summary_line",
           "RESULT_COLUMNS"]

#: File suffix -> format name.
FORMATS = {".jsonl": "jsonl", ".ndjson": "jsonl", ".parquet": "parquet", ".pq": "parquet",
           ".arrow": "arrow", ".feather": "arrow", ".ipc": "arrow"}

#: Columns of a result record, in the order of the JSON contract: (name, kind) with kind
#: ``int``, ``float``, ``str`` or ``list`` (a list of ``N - 1`` floats).
RESULT_COLUMNS = (
    ("line", "int"), ("status", "str"), ("attention", "list"), ("cost", "float"),
    ("error", "float"), ("control", "list"), ("paddle_position", "list"),
    ("iterations", "int"), ("message", "str"), ("velocity_attention", "float"),
    ("objective", "float"), ("control_cost", "float"), ("estimated_next_attention", "float"),
    ("kkt_residual", "float"), ("attention_dims", "int"),
)
_INVALID = "invalid"


def input_format(path: str) -> str:
    """``json`` (one task), ``jsonl``, ``parquet`` or ``arrow``, from the file suffix."""
    return FORMATS.get(Path(path).suffix.lower(), "json")


def output_format(path: str) -> str:
    """The format of ``--out PATH`` from its suffix; :class:`InputError` if unknown."""
    fmt = FORMATS.get(Path(path).suffix.lower())
    if fmt is None:
        raise InputError(f"--out: unknown result format {Path(path).suffix or '(none)'!r} "
                         f"of '{path}' (use .jsonl, .parquet or .arrow)")
    return fmt


# ---------------------------------------------------------------- reading


def read_tasks(path: str) -> TaskTable:
    """Read and validate a batch input (``.jsonl``, ``.parquet``, ``.arrow``).

    Raises
    ------
    InputError
        Only for the file as a whole: unreadable, over :data:`~bimanual.io.taskio.MAX_INPUT_BYTES`
        or :data:`~bimanual.io.taskio.MAX_INPUT_LINES`, not a Parquet/Arrow file, a column
        missing, unknown or not numeric. A bad record is an entry of ``TaskTable.errors``.
    """
    fmt = input_format(path)
    if fmt == "jsonl":
        data = read_limited_bytes(path, MAX_INPUT_BYTES, InputError,
                                  "a batch input (MAX_INPUT_BYTES)")
        return parse_jsonl_bytes(data, path)
    return _read_arrow(path, fmt)


def _pyarrow(option: str | None = None):
    try:
        import pyarrow as pa
    except ImportError:  # pragma: no cover - depends on the installed extras
        where = f"{option}: " if option else ""
        raise InputError(f"{where}Parquet and Arrow files need pyarrow: pip install "
                         "'bimanual[io]'") from None
    return pa


def require_pyarrow(option: str) -> None:
    """:class:`InputError` naming ``option`` unless pyarrow imports (checked before work)."""
    _pyarrow(option)


def _read_arrow(path: str, fmt: str) -> TaskTable:
    pa = _pyarrow()
    try:
        st = os.stat(path)
    except OSError as exc:
        raise InputError(f"{short(path, 200)}: cannot read file: {exc.strerror}") from None
    import stat

    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{short(path, 200)}: cannot read file: a {fmt} input must be a "
                         "regular file")
    if st.st_size > MAX_INPUT_BYTES:
        raise InputError(f"{short(path, 200)}: larger than the {MAX_INPUT_BYTES >> 20} MiB "
                         "limit of a batch input (MAX_INPUT_BYTES)")
    try:  # a file that cannot be opened is not a malformed Parquet file
        os.close(os.open(path, os.O_RDONLY))
    except OSError as exc:
        raise InputError(f"{short(path, 200)}: cannot read file: {exc.strerror}") from None
    try:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            pf = pq.ParquetFile(path)
            _check_rows(path, pf.metadata.num_rows)
            table = pf.read()
        else:
            with pa.memory_map(path) as src:
                try:
                    table = pa.ipc.open_file(src).read_all()
                except pa.ArrowInvalid:
                    src.seek(0)
                    table = pa.ipc.open_stream(src).read_all()
    except (pa.ArrowException, OSError, ValueError) as exc:
        kind = "Parquet" if fmt == "parquet" else "Arrow IPC"
        text = " ".join(str(exc).split())
        raise InputError(f"{path}: not a valid {kind} file: {text[:120]}") from None
    _check_rows(path, table.num_rows)
    while any(pa.types.is_struct(f.type) for f in table.schema):
        table = table.flatten()
    names = table.column_names
    for name in names:
        if name not in COLUMNS:
            raise InputError(f"{path}: column '{name[:40]}': unknown column (allowed: "
                             f"{', '.join(COLUMNS)})")
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise InputError(f"{path}: column '{dup}': duplicate column")
    for name in COLUMNS[:8]:
        if name not in names:
            raise InputError(f"{path}: column '{name}': missing required column")
    n = table.num_rows
    cols = {name: _arrow_column(pa, path, name, table.column(name).combine_chunks())
            for name in names}
    numbers = np.arange(1, n + 1, dtype=np.int64)
    return validate_columns(cols, n, path, lambda i: f"{path}: row {i + 1}", numbers)


def _check_rows(path: str, rows: int) -> None:
    if rows > MAX_INPUT_LINES:
        raise InputError(f"{path}: more than {MAX_INPUT_LINES:,} rows (the batch limit "
                         "MAX_INPUT_LINES)")


def _arrow_column(pa, path: str, name: str, arr) -> _Column:
    integer = name in ("horizon", "attention_dims")
    t = arr.type
    n = len(arr)
    if pa.types.is_null(t):
        return _Column(np.zeros(n, np.int64 if integer else float), np.full(n, _NULL, np.int8),
                       lambda i: None)
    if not (pa.types.is_integer(t) or pa.types.is_floating(t)):
        raise InputError(f"{path}: column '{name}': must be a{'n integer' if integer else ' numeric'}"
                         f" column, got {t}")
    nulls = arr.is_null().to_numpy(zero_copy_only=False)
    vals = arr.fill_null(0).to_numpy(zero_copy_only=False)
    state = np.where(nulls, _NULL, _OK).astype(np.int8)

    def raw(i: int) -> Any:
        return arr[i].as_py()

    if integer:
        if pa.types.is_floating(t):  # pandas keeps nullable integers as floats
            with np.errstate(invalid="ignore"):
                bad = ~np.isfinite(vals) | (vals != np.round(vals)) | (np.abs(vals) > 2**62)
            state[bad & ~nulls] = _WRONG
            vals = np.where(bad, 0, vals)
        return _Column(vals.astype(np.int64), state, raw)
    return _Column(vals.astype(float), state, raw)


# ---------------------------------------------------------------- solving


@dataclass
class Solved:
    """The table and its results: ``groups`` holds ``(record indices, BatchResult)``."""

    table: TaskTable
    groups: list[tuple[np.ndarray, BatchResult]]


def solve_table(table: TaskTable) -> Solved:
    """Solve eq. (10) for every valid record; one :func:`solve_arrays` call per
    ``(horizon, free entries)`` group (groups over :data:`~bimanual._codes.RICCATI_THRESHOLD` free entries
    use the matrix-free path, as :func:`~bimanual.attention.solve_many` does)."""
    valid = np.flatnonzero(table.valid)
    groups: list[tuple[np.ndarray, BatchResult]] = []
    if valid.size == 0:
        return Solved(table, groups)
    base = MAX_HORIZON + 1
    key = table.horizon[valid] * base + table.free_dims[valid]
    uniq, inverse = np.unique(key, return_inverse=True)
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(len(uniq) + 1))
    for g, kk in enumerate(uniq.tolist()):
        idx = valid[order[bounds[g]:bounds[g + 1]]]
        n, k = divmod(kk, base)
        arrays = TaskArrays(
            n, table.damping[idx], table.control_penalty[idx], table.margin[idx],
            table.paddle_position[idx], table.paddle_velocity[idx], table.ball_position[idx],
            table.ball_velocity[idx], attention_dims=None if k == n - 1 else k,
            max_attention=table.max_attention[idx])
        groups.append((idx, solve_arrays(arrays)))  # routes long horizons to the O(N) kind
    return Solved(table, groups)


def _messages(batch: BatchResult) -> list[str]:
    """``BatchResult.message(i)`` for every task (the common case without a call)."""
    status, its = batch.status.tolist(), batch.iterations.tolist()
    default = Status.OPTIMAL.default_message
    return [default if s == 0 and it else batch.message(i)
            for i, (s, it) in enumerate(zip(status, its, strict=True))]


def _labels(batch: BatchResult) -> list[str]:
    return batch.labels()


# ---------------------------------------------------------------- JSON Lines


_NUMPY = orjson.OPT_SERIALIZE_NUMPY


def _floats_text(a: np.ndarray) -> list[bytes]:
    """Shortest round-trip text of each entry (``null`` for NaN/inf), from one dump."""
    return orjson.dumps(np.ascontiguousarray(a, dtype=float), option=_NUMPY)[1:-1].split(b",")


def _rows_text(a: np.ndarray) -> list[bytes]:
    """The inside of ``[...]`` of each row of a 2-d array, from one dump."""
    text = orjson.dumps(np.ascontiguousarray(a, dtype=float), option=_NUMPY)
    return text[2:-2].split(b"],[")


def _ints_text(a: np.ndarray) -> list[bytes]:
    return orjson.dumps(np.ascontiguousarray(a, dtype=np.int64), option=_NUMPY)[1:-1].split(
        b",")


def _separators() -> list[bytes]:
    """The constant text before each value of a result line (``{"line":``, ``,"status":``,
    ...), lists opening with ``[``; the last entry closes the line."""
    seps, close = [], b"{"
    for name, kind in RESULT_COLUMNS[:-1]:  # attention_dims: constant per group, in the end
        seps.append(close + b'"' + name.encode() + b'":' + (b"[" if kind == "list" else b""))
        close = b"]," if kind == "list" else b","
    seps.append(close + b'"attention_dims":%d}\n')
    return seps


_SEPARATORS = _separators()


def _group_text(numbers: np.ndarray, batch: BatchResult) -> bytes:
    """The result lines of one group, built by interleaving the text columns with the
    constant separators (slice assignment and one join: no per-row Python code)."""
    labels = {st.code: b'"%b"' % st.label.encode() for st in Status}
    cache: dict[str, bytes] = {}

    def enc(text: str) -> bytes:
        out = cache.get(text)
        if out is None:
            out = cache[text] = orjson.dumps(text)
        return out

    cols = (
        _ints_text(numbers),
        [labels.get(s, labels[2]) for s in batch.status.tolist()],
        _rows_text(batch.attention), _floats_text(batch.cost), _floats_text(batch.error),
        _rows_text(batch.control), _rows_text(batch.paddle_position),
        _ints_text(batch.iterations), list(map(enc, _messages(batch))),
        _floats_text(batch.velocity_attention), _floats_text(batch.objective),
        _floats_text(batch.control_cost), _floats_text(batch.estimated_next_attention),
        _floats_text(batch.kkt_residual))
    b = len(numbers)
    stride = 2 * len(cols) + 1
    pieces: list[bytes] = [b""] * (b * stride)
    for j, col in enumerate(cols):
        pieces[2 * j::stride] = [_SEPARATORS[j]] * b
        pieces[2 * j + 1::stride] = col
    pieces[stride - 1::stride] = [_SEPARATORS[-1] % batch.attention_dims] * b
    return b"".join(pieces)


def jsonl_bytes(solved: Solved) -> bytes:
    """One JSON object per record, in record order: a result (the keys of
    :data:`RESULT_COLUMNS`) or ``{"line", "status": "invalid", "message"}``."""
    table = solved.table
    texts = [_group_text(table.numbers[idx], batch) for idx, batch in solved.groups]
    if len(texts) == 1 and not table.errors:
        return texts[0]
    out = np.empty(len(table), dtype=object)
    for (idx, _), text in zip(solved.groups, texts, strict=True):
        out[idx] = text.split(b"\n")[:-1]
    numbers = table.numbers.tolist()
    for i, err in table.errors.items():
        out[i] = b'{"line":%d,"status":"invalid","message":%b}' % (
            numbers[i], orjson.dumps(err.message))
    return b"\n".join(out.tolist()) + b"\n" if len(table) else b""


# ---------------------------------------------------------------- Arrow / Parquet


def arrow_table(solved: Solved):
    """The results as a ``pyarrow.Table`` with :data:`RESULT_COLUMNS` (list columns are
    ``list<double>``; non-finite numbers and the result fields of invalid records are null),
    one row per record in record order."""
    pa = _pyarrow()
    types = {"int": pa.int64(), "float": pa.float64(), "str": pa.string(),
             "list": pa.list_(pa.float64())}
    schema = pa.schema([(name, types[kind]) for name, kind in RESULT_COLUMNS])
    table = solved.table

    def floats(a: np.ndarray):
        a = np.asarray(a, dtype=float)
        return pa.array(a, mask=~np.isfinite(a), type=pa.float64())

    def lists(a: np.ndarray):
        b, m = a.shape
        offsets = pa.array(np.arange(0, b * m + 1, m, dtype=np.int32))
        return pa.ListArray.from_arrays(offsets, floats(a.reshape(-1)))

    parts = []
    for idx, batch in solved.groups:
        b = len(idx)
        cols = {
            "line": pa.array(table.numbers[idx]), "status": pa.array(_labels(batch)),
            "attention": lists(batch.attention), "cost": floats(batch.cost),
            "error": floats(batch.error), "control": lists(batch.control),
            "paddle_position": lists(batch.paddle_position),
            "iterations": pa.array(batch.iterations.astype(np.int64)),
            "message": pa.array(_messages(batch), pa.string()),
            "velocity_attention": floats(batch.velocity_attention),
            "objective": floats(batch.objective), "control_cost": floats(batch.control_cost),
            "estimated_next_attention": floats(batch.estimated_next_attention),
            "kkt_residual": floats(batch.kkt_residual),
            "attention_dims": pa.array(np.full(b, batch.attention_dims, np.int64)),
        }
        parts.append(pa.table(cols, schema=schema))
    if table.errors:
        bad = list(table.errors)
        cols = {name: pa.nulls(len(bad), types[kind]) for name, kind in RESULT_COLUMNS}
        cols["line"] = pa.array(table.numbers[bad])
        cols["status"] = pa.array([_INVALID] * len(bad))
        cols["message"] = pa.array([table.errors[i].message for i in bad], pa.string())
        parts.append(pa.table(cols, schema=schema))
    if not parts:
        return schema.empty_table()
    out = pa.concat_tables(parts)
    if len(parts) > 1:
        out = out.sort_by("line")
    return out


# ---------------------------------------------------------------- writing


def results_writer(path: str, solved: Solved,
                   jsonl: bytes | None = None) -> Callable[[IO[bytes]], None]:
    """``write(fh)``: the results in the format of ``path``'s suffix, written to a binary
    file object (the writer of :func:`write_results` and of the CLI's guarded output)."""
    fmt = output_format(path)
    if fmt == "jsonl":
        data = jsonl if jsonl is not None else jsonl_bytes(solved)
        return lambda fh: fh.write(data)
    table = arrow_table(solved)
    pa = _pyarrow()
    if fmt == "parquet":
        import pyarrow.parquet as pq

        return lambda fh: pq.write_table(table, fh)

    def ipc(fh: IO[bytes]) -> None:
        with pa.ipc.new_file(fh, table.schema) as writer:
            writer.write_table(table)

    return ipc


def write_results(path: str, solved: Solved, jsonl: bytes | None = None) -> None:
    """Write the results to ``path`` in the format of its suffix (atomically)."""
    atomic_write(path, results_writer(path, solved, jsonl))


def summary_line(solved: Solved) -> str | None:
    """The one stderr line of a batch with invalid records (``None`` when all are valid)."""
    table = solved.table
    if not table.errors:
        return None
    first = next(iter(table.errors.values()))
    return (f"{table.source}: {len(table.errors)} of {len(table)} records invalid (no "
            f"result; first: {first.message})")

