"""Property-based fuzzing of the files the package reads back (its own records): a sweep's
``sweep.json``, ``manifest.jsonl`` and parts, calibrate's ``state/settings.json`` and journal
``.npz`` files, and the guard's record ``.bimanual-<command>.json``.

Whatever a careless script leaves there (hypothesis, seeded: ``derandomize=True``), reading
it back either raises the command's own one-line error or goes on with only what is valid:
never another exception, never a part holding other points, never a journal entry of the
wrong shape.
"""

from __future__ import annotations

import io
import json
import shutil
import tempfile
import tomllib
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bimanual._safeio import OutputError, OutputFolder, file_digest

FUZZ = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])

_hex = st.text("0123456789abcdef", min_size=0, max_size=70)
_nasty = st.sampled_from(["\ud800", "\x1b[2J", "\x00", "\u2028", "é", "../x", "/etc/passwd",
                          "", " ", "a" * 300])
_text = st.one_of(st.text(max_size=20), _nasty)
_number = st.one_of(st.integers(-3, 10), st.sampled_from([2**63, 10**30, -1]),
                    st.floats(allow_nan=True, allow_infinity=True))
_value = st.one_of(st.none(), st.booleans(), _number, _text, _hex,
                   st.lists(st.integers(0, 3), max_size=3))


def _dumps(obj) -> bytes:
    return json.dumps(obj, allow_nan=True).encode("utf-8", "surrogatepass")


@st.composite
def _mutated(draw, valid: dict) -> bytes:
    """``valid`` (a record) with fields changed, dropped or added, or other JSON, or bytes."""
    kind = draw(st.sampled_from(["mutate", "mutate", "mutate", "json", "bytes", "deep"]))
    if kind == "bytes":
        return draw(st.binary(max_size=300))
    if kind == "deep":
        n = draw(st.integers(100, 20000))
        return b"[" * n + b"]" * n
    if kind == "json":
        return _dumps(draw(st.one_of(_value, st.dictionaries(_text, _value, max_size=4))))
    obj = dict(valid)
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.one_of(st.sampled_from(sorted(valid)), _text))
        if draw(st.booleans()):
            obj.pop(key, None)
        else:
            obj[key] = draw(_value)
    return _dumps(obj)


# ---------------------------------------------------------------- a sweep's records


TINY = """
name = "tiny"
base = "strong-coordination"
collisions = 2
chunk_size = 2

[grid]
"coordination.centering" = [0.6, 0.8, 1.0]
"""


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished sweep's folder (3 points, chunks of 2): (spec, folder, table)."""
    distributed = pytest.importorskip("distributed")
    pytest.importorskip("pyarrow")
    from bimanual.sweeps import load_results, parse_sweep, run_sweep

    spec = parse_sweep(tomllib.loads(TINY), "tiny.toml")
    out = tmp_path_factory.mktemp("sweep") / "s"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as client:
        run_sweep(spec, out, scheduler=client, progress=False)
    return spec, out, load_results(out)


def _entry_lines(out: Path) -> list[dict]:
    return [json.loads(x) for x in (out / "manifest.jsonl").read_text().splitlines()]


@st.composite
def manifests(draw, entries: list[dict]) -> bytes:
    lines = []
    for _ in range(draw(st.integers(0, 6))):
        kind = draw(st.sampled_from(["valid", "mutated", "mutated", "torn", "other"]))
        base = draw(st.sampled_from(entries))
        if kind == "valid":
            lines.append(_dumps(base))
        elif kind == "mutated":
            lines.append(draw(_mutated(base)).replace(b"\n", b" "))
        elif kind == "torn":
            text = _dumps(base)
            lines.append(text[:draw(st.integers(0, len(text)))])
        else:
            lines.append(draw(st.binary(max_size=80)).replace(b"\n", b""))
    return b"\n".join(lines) + draw(st.sampled_from([b"", b"\n"]))


@FUZZ
@given(st.data())
def test_fuzz_sweep_manifest_and_parts(finished, data):
    """A resumed sweep keeps a part only if it holds its chunk's points; the table read back
    is the finished sweep's for every chunk kept."""
    from bimanual.sweeps import SweepError, load_results, output_folder
    from bimanual.sweeps.store import _verify_parts

    spec, src, ref = finished
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "s"
        shutil.copytree(src, out)
        (out / "manifest.jsonl").write_bytes(data.draw(manifests(_entry_lines(src))))
        parts = out / "parts"
        for action in data.draw(st.lists(st.sampled_from(
                ["copy", "swap", "truncate", "stray", "delete", "none"]), max_size=3)):
            if action == "copy":
                shutil.copy(parts / "chunk-00000.parquet", parts / "chunk-00001.parquet")
            elif action == "swap":
                shutil.copy(parts / "chunk-00001.parquet", parts / "chunk-00000.parquet")
            elif action == "truncate" and (parts / "chunk-00001.parquet").exists():
                p = parts / "chunk-00001.parquet"
                p.write_bytes(p.read_bytes()[: data.draw(st.integers(0, 200))])
            elif action == "stray" and (parts / "chunk-00000.parquet").exists():
                name = data.draw(st.sampled_from(["chunk-0.parquet", "chunk-00007.parquet",
                                                  "chunk-00000 (copy).parquet", "x"]))
                shutil.copy(parts / "chunk-00000.parquet", parts / name)
            elif action == "delete":
                (parts / "chunk-00000.parquet").unlink(missing_ok=True)
        try:
            done, entries = _verify_parts(spec, output_folder(out))
        except SweepError:
            return  # one line, exit 2
        assert [e.chunk for e in entries] == done
        if not done:
            return
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            df = load_results(out)
        want = ref[ref["chunk"].isin(done)].reset_index(drop=True)
        import pandas as pd

        pd.testing.assert_frame_equal(df, want)


@FUZZ
@given(st.data())
def test_fuzz_sweep_json(finished, data):
    from bimanual.sweeps import SweepError, output_folder
    from bimanual.sweeps.store import _check_out

    spec, src, _ = finished
    valid = json.loads((src / "sweep.json").read_text())
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "s"
        shutil.copytree(src, out)
        content = data.draw(_mutated(valid))
        (out / "sweep.json").write_bytes(content)
        try:  # --force: the record's digest of sweep.json is not what is tested
            meta = _check_out(spec, output_folder(out, force=True))
        except SweepError as exc:
            assert "\n" not in str(exc)
            return
        assert meta is not None and meta.spec_hash == spec.spec_hash


# ---------------------------------------------------------------- calibrate's state


@FUZZ
@given(st.data())
def test_fuzz_calibrate_settings(data):
    from bimanual.studies.calibrate import CalibrationError, _prepare, _spec_hash

    settings_ = {"reading": {}, "seed": 0, "popsize": 5}
    valid = {"hash": _spec_hash(settings_), "settings": settings_}
    with tempfile.TemporaryDirectory() as d:
        guard = OutputFolder(Path(d) / "c", "calibrate")
        guard.write_bytes("state/settings.json", data.draw(_mutated(valid)))
        try:
            _prepare(guard, "", settings_)
        except CalibrationError as exc:
            assert "\n" not in str(exc)


@st.composite
def journal_files(draw) -> bytes:
    kind = draw(st.sampled_from(["valid", "arrays", "arrays", "zip", "bytes"]))
    if kind == "valid":  # what the calibration writes
        k = draw(st.integers(1, 3))
        buf = io.BytesIO()
        np.savez(buf, u=np.full((k, 11), draw(st.floats(-1e3, 1e3))),
                 rows=np.full((k, 21), draw(st.floats(allow_nan=True))))
        return buf.getvalue()
    if kind == "bytes":
        return draw(st.binary(max_size=200))
    if kind == "zip":
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            for name in draw(st.lists(st.sampled_from(["u.npy", "rows.npy", "x.npy",
                                                        "../u.npy"]), max_size=3,
                                      unique=True)):
                zf.writestr(name, draw(st.binary(max_size=100)))
        return buf.getvalue()
    shapes = st.one_of(st.just(()), st.tuples(st.integers(0, 4)),
                       st.tuples(st.integers(0, 4), st.sampled_from([0, 3, 11, 21])))
    dtypes = st.sampled_from(["f8", "f4", "i8", "c16", "O", "U3"])
    arrays = {}
    for name in draw(st.lists(st.sampled_from(["u", "rows", "extra"]), min_size=1,
                              max_size=3, unique=True)):
        shape, dtype = draw(shapes), draw(dtypes)
        if dtype == "O":
            a = np.empty(shape, dtype=object)
        else:
            a = np.full(shape, draw(st.floats(allow_nan=True, allow_infinity=True))
                        if dtype in ("f8", "f4", "c16") else 1).astype(dtype)
        arrays[name] = a
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


@FUZZ
@given(st.lists(journal_files(), min_size=1, max_size=3), st.booleans())
def test_fuzz_calibrate_journal(files, recorded):
    from bimanual.studies.evolution import Journal as _Journal

    with tempfile.TemporaryDirectory() as d:
        guard = OutputFolder(Path(d) / "c", "calibrate")
        for i, content in enumerate(files):
            rel = f"state/table-{i:05d}.npz"
            if recorded:
                guard.write_bytes(rel, content)
            else:  # a file the calibration did not write (a copy, an edit)
                (guard.root / "state").mkdir(parents=True, exist_ok=True)
                (guard.root / rel).write_bytes(content)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            journal = _Journal(guard, "state", "table", 11, 21)
        for row in journal.cache.values():
            assert row.shape == (21,) and row.dtype == np.float64
        for key in journal.cache:
            assert len(key) == 11 * 8 and np.isfinite(np.frombuffer(key)).all()
        if not recorded:
            assert journal.cache == {}
        else:  # every file the calibration wrote itself is read back
            from bimanual.studies.evolution import load_journal_entry as _load_journal_entry

            for i, _ in enumerate(files):
                try:
                    us, _ = _load_journal_entry(Path(d) / "c" / "state" / f"table-{i:05d}.npz",
                                                11, 21)
                except ValueError:
                    continue
                assert all(np.ascontiguousarray(u).tobytes() in journal.cache for u in us)
        rows, missing = journal.lookup(np.zeros((2, 11)))
        assert rows.shape == (2, 21)


# ---------------------------------------------------------------- the guard's record


@FUZZ
@given(st.data())
def test_fuzz_the_guards_record(data):
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        (root / "a.txt").write_text("x")
        valid = {"written_by": "bimanual demo", "files": {"a.txt": file_digest(root / "a.txt")}}
        content = data.draw(st.one_of(_mutated(valid), _mutated(valid["files"]).map(
            lambda b: b'{"files": ' + b + b"}")))
        (root / ".bimanual-demo.json").write_bytes(content)
        try:
            guard = OutputFolder(root, "demo")
        except OutputError as exc:
            assert "\n" not in str(exc) and "is not a record of bimanual demo" in str(exc)
        else:
            for rel, digests in guard.files.items():
                assert ".." not in Path(rel).parts and not rel.startswith("/")
                assert all(len(x) == 64 for x in digests)
        OutputFolder(root, "demo", force=True).write_text("a.txt", "y")  # always recoverable
