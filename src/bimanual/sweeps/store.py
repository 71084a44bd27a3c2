"""A sweep's output folder: ``sweep.json`` (what it holds), one Parquet part per chunk in
``parts/`` written atomically, ``manifest.jsonl`` (rows, size and SHA-256 per part), the
checks that let a rerun keep the good parts and recompute the rest, and
:func:`load_results`, which reads the parts back as untrusted input."""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import Field, ValidationError

from .._safeio import (
    IgnoredFilesWarning,
    OutputError,
    OutputFolder,
    file_digest,
    is_temporary,
    read_record,
    short,
)
from .spec import _FORMAT, SweepError, SweepSpec, _Strict
from .table import _expected_columns

__all__ = ["MAX_META_BYTES", "MANIFEST_BYTES_PER_CHUNK", "output_folder", "load_results"]

_MANIFEST = "manifest.jsonl"
_META = "sweep.json"
#: Largest ``sweep.json`` read back (bytes; it is a few hundred).
MAX_META_BYTES = 1 << 20
#: Bytes allowed per chunk when ``manifest.jsonl`` is read back (an entry is about 120; the
#: manifest is rewritten with one entry per part at every resume).
MANIFEST_BYTES_PER_CHUNK = 1024
_SHA256 = r"^[0-9a-f]{64}$"


class _Meta(_Strict):
    """``sweep.json``: what the folder holds (read back as untrusted input)."""

    format: int
    name: str
    source: str
    spec_hash: Annotated[str, Field(pattern=_SHA256)]
    points: Annotated[int, Field(ge=0)]
    chunks: Annotated[int, Field(ge=0)]
    chunk_size: Annotated[int, Field(ge=1)]
    axes: list[str]
    scenarios: list[str]


class _Entry(_Strict):
    """One line of ``manifest.jsonl``: a part's rows, size and SHA-256."""

    chunk: Annotated[int, Field(ge=0)]
    rows: Annotated[int, Field(ge=0)]
    bytes: Annotated[int, Field(ge=0)]
    sha256: Annotated[str, Field(pattern=_SHA256)]

    def line(self) -> bytes:
        return (json.dumps(self.model_dump()) + "\n").encode()


def output_folder(out_dir: str | Path, force: bool = False) -> OutputFolder:
    """The guard of a sweep's output folder (:class:`bimanual._safeio.OutputFolder`):
    ``sweep.json``, ``manifest.jsonl`` and ``summary.png`` are recorded in
    ``.bimanual-sweep.json``; the parts in ``parts/`` are recorded in ``manifest.jsonl``.

    Raises
    ------
    OutputError
        The folder cannot be one (a file, not writable, a system folder, ...).
    """
    return OutputFolder(out_dir, "sweep", force=force, managed=("parts/",))


def _part_rel(chunk: int) -> str:
    return f"parts/chunk-{chunk:05d}.parquet"


def _part(out_dir: Path, chunk: int) -> Path:
    return out_dir / _part_rel(chunk)


def _first_error(exc: ValidationError) -> str:
    e = exc.errors()[0]
    where = ".".join(str(x) for x in e["loc"])
    return short(f"{where}: {e['msg']}" if where else e["msg"], 120)


def _read_meta(out: Path) -> _Meta | None:
    """``sweep.json`` validated (``None`` when there is none); :class:`SweepError` when it is
    not a regular file of at most :data:`MAX_META_BYTES` or not a sweep's metadata."""
    path = out / _META
    data = read_record(path, MAX_META_BYTES, SweepError, "a sweep's metadata (sweep.json)")
    if data is None:
        return None
    try:
        return _Meta.model_validate_json(data)
    except ValidationError as exc:
        raise SweepError(f"{short(str(path), 200)}: not the metadata of a sweep "
                         f"({_first_error(exc)}); use another --out directory or delete this "
                         "one") from None


def _read_manifest(out: Path, chunks: int) -> dict[int, _Entry]:
    """``chunk -> entry`` of ``manifest.jsonl`` for chunks ``0 .. chunks - 1`` (later lines
    win). A line that is not an entry (torn by a kill, edited, ``{"chunk": 1e400}``) is
    skipped: its part is then checked by its content. :class:`SweepError` when the file is
    not a regular file or larger than :data:`MANIFEST_BYTES_PER_CHUNK` per chunk."""
    limit = (1 << 20) + MANIFEST_BYTES_PER_CHUNK * chunks
    data = read_record(out / _MANIFEST, limit, SweepError,
                       "a sweep's manifest (manifest.jsonl, MANIFEST_BYTES_PER_CHUNK)")
    entries: dict[int, _Entry] = {}
    for line in (data or b"").split(b"\n"):
        if not line.strip():
            continue
        try:
            e = _Entry.model_validate_json(line)
        except ValidationError:
            continue
        if e.chunk < chunks:
            entries[e.chunk] = e
    return entries


def _scan_parts(out: Path, chunks: int) -> tuple[dict[int, Path], list[str]]:
    """The parts of ``out/parts`` by chunk (exactly the names ``chunk-NNNNN.parquet`` of
    chunks ``0 .. chunks - 1``) and the names of every other file there (ignored)."""
    folder = out / "parts"
    try:
        entries = sorted(os.scandir(folder), key=lambda e: e.name)
    except (FileNotFoundError, NotADirectoryError):
        return {}, []
    except OSError as exc:
        raise SweepError(f"{short(str(folder), 200)}: cannot list the parts "
                         f"({exc.strerror})") from None
    found: dict[int, Path] = {}
    other: list[str] = []
    for e in entries:
        if is_temporary(e.name):
            continue  # a writer's temporary file (a stale one is removed by the guard)
        stem = e.name.removeprefix("chunk-").removesuffix(".parquet")
        if (stem.isascii() and stem.isdigit() and int(stem) < chunks
                and e.name == f"chunk-{int(stem):05d}.parquet"):
            found[int(stem)] = Path(e.path)
        else:
            other.append(e.name)
    return found, other


def _ignored_warning(out: Path, names: list[str]) -> None:
    shown = ", ".join(short(n, 60) for n in names[:5]) + (", ..." if len(names) > 5 else "")
    warnings.warn(IgnoredFilesWarning(
        f"{short(str(out / 'parts'), 200)}: ignored {len(names)} file(s) that are not parts "
        f"of this sweep ({shown})"), stacklevel=3)


def _holds_chunk(table, chunk: int, chunk_size: int, rows: int) -> bool:
    """A part's table holds exactly the points of ``chunk`` (ids and chunk column)."""
    start = chunk * chunk_size
    point = table.column("point").to_numpy(zero_copy_only=False)
    ids = table.column("chunk").to_numpy(zero_copy_only=False)
    return (len(point) == rows and bool(np.array_equal(point, np.arange(start, start + rows)))
            and bool((ids == chunk).all()))


def _part_ok(path: Path, entry: _Entry | None, chunk: int, spec: SweepSpec) -> bool:
    """A part is kept when it matches its manifest entry (rows, size, SHA-256), or -- when
    it has none (a crash between the part and its entry, or a lost manifest) -- when it is
    a Parquet table with this sweep's columns holding exactly this chunk's points."""
    rows = _chunk_rows(spec, chunk)
    try:
        if entry is not None:
            return (entry.rows == rows and entry.bytes == path.lstat().st_size
                    and entry.sha256 == file_digest(path))
        import pyarrow.parquet as pq

        file_digest(path)  # a regular file (never a link or a FIFO)
        meta = pq.read_metadata(path)
        if meta.num_rows != rows or sorted(meta.schema.names) != sorted(
                _expected_columns(spec.axes, spec.juggling)):
            return False
        return _holds_chunk(pq.read_table(path, columns=["point", "chunk"]), chunk,
                            spec.chunk_size, rows)
    except Exception:  # unreadable, truncated, empty, not a file: recompute  # noqa: BLE001
        return False


def _chunk_rows(spec: SweepSpec, chunk: int) -> int:
    return min(spec.chunk_size, spec.n_points - chunk * spec.chunk_size)


def _verify_parts(spec: SweepSpec, folder: OutputFolder) -> tuple[list[int], list[_Entry]]:
    """``(done, entries)``: the chunks whose parts are kept and their manifest entries (one
    per part, new ones for parts that had none); bad parts (truncated, empty, altered, of
    another chunk) are removed, files that are not parts are left alone."""
    out = folder.root
    manifest = _read_manifest(out, spec.n_chunks)
    found, _ = _scan_parts(out, spec.n_chunks)
    done, entries = [], []
    for i, path in sorted(found.items()):
        entry = manifest.get(i)
        if _part_ok(path, entry, i, spec):
            done.append(i)
            entries.append(entry or _Entry(chunk=i, rows=_chunk_rows(spec, i),
                                           bytes=path.lstat().st_size,
                                           sha256=file_digest(path)))
        else:
            folder.remove(_part_rel(i))
    return done, entries


def _check_out(spec: SweepSpec, folder: OutputFolder) -> _Meta | None:
    """Check (without creating anything) that the guarded folder can hold this spec's
    results; its ``sweep.json`` (validated) when it holds them already."""
    out = folder.root
    try:
        folder.check([_META, _MANIFEST, _part_rel(0)])
    except OutputError as exc:
        raise SweepError(str(exc)) from None
    meta = _read_meta(out)
    if meta is not None:
        if meta.spec_hash != spec.spec_hash or meta.format != _FORMAT:
            raise SweepError(
                f"{short(str(out), 200)}: holds results of a different sweep (spec hash "
                f"{meta.spec_hash[:12]} != {spec.spec_hash[:12]} of {spec.source}); use "
                "another --out directory or delete this one")
    elif _scan_parts(out, spec.n_chunks)[0] or _scan_parts(out, spec.n_chunks)[1]:
        raise SweepError(f"{short(str(out), 200)}: has parts/ but no sweep.json; refusing to "
                         "resume")
    return meta


def _prepare(spec: SweepSpec, folder: OutputFolder, entries: Sequence[_Entry]) -> None:
    """Write ``sweep.json`` and the manifest of the parts kept (one entry each)."""
    meta = _Meta(format=_FORMAT, name=spec.name, source=spec.source,
                 spec_hash=spec.spec_hash, points=spec.n_points, chunks=spec.n_chunks,
                 chunk_size=spec.chunk_size, axes=list(spec.axes),
                 scenarios=list(spec.scenario_names))
    try:
        folder.write_text(_META, json.dumps(meta.model_dump(), indent=2) + "\n")
        folder.write_bytes(_MANIFEST, b"".join(e.line() for e in entries))
    except OutputError as exc:
        raise SweepError(str(exc)) from None


def _write_part(folder: OutputFolder, chunk: int, table) -> None:
    """Write one chunk's table atomically (temporary name, :func:`os.replace`), then record
    its row count, size and SHA-256 in ``manifest.jsonl`` (appended, one line per part)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    with folder.writing(_part_rel(chunk)) as tmp:
        pq.write_table(pa.Table.from_pandas(table, preserve_index=False), tmp)
        entry = _Entry(chunk=chunk, rows=len(table), bytes=tmp.stat().st_size,
                       sha256=file_digest(tmp))
    with folder.open_append(_MANIFEST) as fh:
        fh.seek(0, os.SEEK_END)
        lead = b""
        if fh.tell():  # a manifest cut mid-line (a kill while appending): start a new line
            fh.seek(-1, os.SEEK_END)
            lead = b"" if fh.read(1) == b"\n" else b"\n"
        fh.write(lead + entry.line())
        fh.flush()
        os.fsync(fh.fileno())


def load_results(out_dir: str | Path, columns: Sequence[str] | None = None):
    """Concatenate the part files of ``out_dir`` into one DataFrame, sorted by ``point``.

    ``columns`` reads only those columns (``point`` is always read). Only the parts that
    ``sweep.json`` names (``parts/chunk-NNNNN.parquet`` of its chunks) are read, each
    checked against its ``manifest.jsonl`` entry (SHA-256) and for holding its chunk's
    points; other files in ``parts/`` are ignored (one
    :class:`~bimanual._safeio.IgnoredFilesWarning` names them). Warns when parts are
    missing (an interrupted sweep: rerun :func:`run_sweep` to finish).

    Raises
    ------
    SweepError
        No ``sweep.json`` or no part, or a part that is unreadable, changed since it was
        written or holds other points (rerunning the sweep recomputes it).
    """
    import pandas as pd

    out = Path(out_dir)
    meta = _read_meta(out)
    if meta is None:
        raise SweepError(f"{short(str(out), 200)}: no results (no sweep.json)")
    files, other = _scan_parts(out, meta.chunks)
    if other:
        _ignored_warning(out, other)
    if not files:
        raise SweepError(f"{short(str(out), 200)}: no results (parts/chunk-*.parquet)")
    if len(files) < meta.chunks:
        warnings.warn(f"{short(str(out), 200)}: {len(files)} of {meta.chunks} chunks present; "
                      "rerun the sweep to compute the rest", stacklevel=2)
    manifest = _read_manifest(out, meta.chunks)
    cols = None if columns is None else list(dict.fromkeys(["point", *columns]))
    frames = []
    for i, f in sorted(files.items()):
        shown = short(str(f), 200)
        try:
            frames.append(pd.read_parquet(f, columns=cols))
        except Exception as exc:  # noqa: BLE001  (pyarrow raises many types)
            raise SweepError(f"{shown}: unreadable Parquet part ({type(exc).__name__}); rerun "
                             "the sweep to recompute it") from None
        entry = manifest.get(i)
        rows = min(meta.chunk_size, meta.points - i * meta.chunk_size)
        if entry is not None and (entry.rows != rows or entry.sha256 != file_digest(f)):
            raise SweepError(f"{shown}: changed since the sweep wrote it (its manifest entry "
                             "differs); rerun the sweep to recompute it")
        point = frames[-1]["point"].to_numpy()
        start = i * meta.chunk_size
        if not np.array_equal(point, np.arange(start, start + rows)):
            raise SweepError(f"{shown}: does not hold the points of chunk {i}; rerun the sweep "
                             "to recompute it")
    df = pd.concat(frames, ignore_index=True)
    return df.sort_values("point", kind="stable").reset_index(drop=True)
