"""A seeded, resumable differential evolution (the calibration's optimiser).

:class:`ResumableFit` runs :func:`scipy.optimize.differential_evolution` with
``vectorized=True, updating="deferred"`` (one call per generation) and writes every call's
candidates and raw results atomically to ``<state>/<name>-NNNNN.npz`` (:class:`Journal`)
through the output folder's guard (:class:`bimanual._safeio.OutputFolder`: recorded with
their SHA-256, never through a symbolic link) before the optimiser sees them; only files so
recorded are read back, as untrusted input. A rerun with the same settings replays the optimiser from its
seed and answers every candidate it has seen from those files, so an interrupted run resumes
where it stopped and ends with exactly the result of an uninterrupted one; more generations
continue a finished run.
"""

from __future__ import annotations

import io
import math
import os
import warnings
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._progress import Progress
from .._safeio import (
    IgnoredFilesWarning,
    OutputFolder,
    file_digest,
    is_temporary,
    read_record,
    short,
)
from .calibration_setup import INFEASIBLE, Parameter, parameter_values

__all__ = ["FIT_LABELS", "MAX_STATE_BYTES", "Journal", "ResumableFit", "load_journal_entry"]

#: the fits by name, as the progress reports them (``stage`` = "<label>: best <objective>")
FIT_LABELS = {"table": "Table II fit", "single": "§V-B fit (Easy, Hard)",
              "profile": "profile fit"}


#: Largest state file read back (bytes): a journal entry of 1,000 x 11 candidates is 3 MB.
MAX_STATE_BYTES = 64 << 20


def load_journal_entry(path: Path, dims: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """``(u, rows)`` of one journal ``.npz`` read as untrusted input: a regular file of at
    most :data:`MAX_STATE_BYTES`, exactly the arrays ``u`` ``(k, dims)`` (finite) and ``rows``
    ``(k, width)``, float64, no pickles; ``ValueError`` otherwise."""
    data = read_record(path, MAX_STATE_BYTES, ValueError, "a calibration state file")
    if data is None:
        raise ValueError("missing")
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            if sorted(zf.namelist()) != ["rows.npy", "u.npy"]:
                raise ValueError("not the arrays u and rows")
            arrays = {}
            for name in ("u", "rows"):
                if zf.getinfo(f"{name}.npy").file_size > MAX_STATE_BYTES:
                    raise ValueError("an array larger than the limit")
                arrays[name] = np.load(io.BytesIO(zf.read(f"{name}.npy")), allow_pickle=False)
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(f"not an .npz file ({type(exc).__name__})") from None
    u, rows = arrays["u"], arrays["rows"]
    if (u.dtype != np.float64 or rows.dtype != np.float64 or u.ndim != 2 or rows.ndim != 2
            or u.shape[1] != dims or rows.shape != (u.shape[0], width)
            or not np.isfinite(u).all()):
        raise ValueError("arrays of the wrong kind or shape")
    return u, rows


class Journal:
    """The evaluations of one fit, one atomically written ``.npz`` per objective call, in
    the state folder ``state`` (a path relative to ``guard``'s folder). Only the files the
    calibration wrote (named ``<prefix>-NNNNN.npz`` and recorded with their SHA-256 by the
    guard) are read back; any other file is ignored (one warning names them)."""

    def __init__(self, guard: OutputFolder, state: str, prefix: str, dims: int,
                 width: int) -> None:
        self.guard, self.state, self.prefix = guard, state, prefix
        self.dims, self.width = dims, width
        self.cache: dict[bytes, np.ndarray] = {}
        self.calls = 0
        ignored = []
        folder = guard.root / state
        try:
            names = sorted(e.name for e in os.scandir(folder))
        except OSError:
            names = []
        for name in names:
            stem = name.removeprefix(f"{prefix}-").removesuffix(".npz")
            if not (name.startswith(f"{prefix}-") and name.endswith(".npz")):
                continue  # another fit's journal or the settings
            rel = f"{state}/{name}"
            try:
                if not (stem.isascii() and stem.isdigit() and name == self._name(int(stem))):
                    raise ValueError("not a journal name")
                digests = guard.files.get(rel)
                if not digests or file_digest(folder / name) not in digests:
                    raise ValueError("not written by this calibration, or changed since")
                us, rows = load_journal_entry(folder / name, dims, width)
            except (OSError, ValueError):  # recomputed
                if not is_temporary(name):
                    ignored.append(name)
                continue
            for u, r in zip(us, rows, strict=True):
                self.cache[np.ascontiguousarray(u, dtype=float).tobytes()] = r
            self.calls = max(self.calls, int(stem) + 1)
        if ignored:
            shown = ", ".join(short(n) for n in ignored[:5]) + (", ..." if len(ignored) > 5
                                                                  else "")
            warnings.warn(IgnoredFilesWarning(
                f"{short(str(folder), 200)}: ignored {len(ignored)} file(s) that are not this "
                f"calibration's own journal ({shown}); their evaluations are recomputed"),
                stacklevel=3)
        self.resumed = len(self.cache)

    def _name(self, call: int) -> str:
        return f"{self.prefix}-{call:05d}.npz"

    def lookup(self, us: np.ndarray) -> tuple[np.ndarray, list[int]]:
        rows = np.full((len(us), self.width), np.nan)
        missing = []
        for i, u in enumerate(us):
            r = self.cache.get(np.ascontiguousarray(u, dtype=float).tobytes())
            if r is None:
                missing.append(i)
            else:
                rows[i] = r
        return rows, missing

    def store(self, us: np.ndarray, rows: np.ndarray) -> None:
        folder = self.guard.root / self.state
        while os.path.lexists(folder / self._name(self.calls)):  # a file not read back
            self.calls += 1
        buf = io.BytesIO()
        np.savez(buf, u=np.asarray(us, dtype=float), rows=np.asarray(rows, dtype=float))
        self.guard.write_bytes(f"{self.state}/{self._name(self.calls)}", buf.getvalue())
        self.calls += 1
        for u, r in zip(us, rows, strict=True):
            self.cache[np.ascontiguousarray(u, dtype=float).tobytes()] = r


def _chunks(n: int, size: int) -> Iterator[slice]:
    for s in range(0, n, size):
        yield slice(s, min(s + size, n))


@dataclass
class ResumableFit:
    """One differential-evolution fit with its journal and progress.

    ``rows(us)`` computes the raw results of candidates ``(P, width)`` (the journal keeps
    them), ``objective(rows)`` turns them into the values the optimiser minimises;
    :meth:`run` replays the optimiser from its seed, answering every candidate it has seen
    from the journal in ``state = (guard, folder relative to the guard's root)``."""

    name: str
    params: tuple[Parameter, ...]
    rows: Callable[[np.ndarray], np.ndarray]
    objective: Callable[[np.ndarray], np.ndarray]  # rows (P, w) -> (P,)
    width: int

    def run(self, state: tuple[OutputFolder, str], seed: int, generations: int, popsize: int,
            client: Any = None, chunk: int = 32,
            progress: Progress | None = None,
            on_call: Callable[[int], None] | None = None,
            x0: np.ndarray | None = None) -> dict:
        from scipy.optimize import differential_evolution

        journal = Journal(*state, self.name, len(self.params), self.width)
        history: list[dict] = []
        best = [math.inf]
        evaluated = [0]

        def compute(us: np.ndarray) -> np.ndarray:
            if client is None or len(us) <= chunk:
                return self.rows(us)
            futs = [client.submit(self.rows, us[s], pure=False) for s in _chunks(len(us), chunk)]
            return np.concatenate(client.gather(futs), axis=0)

        def func(x: np.ndarray) -> np.ndarray:
            us = np.ascontiguousarray(np.atleast_2d(x.T if x.ndim == 2 else x[None]))
            rows, missing = journal.lookup(us)
            if missing:
                new = compute(us[missing])
                rows[missing] = new
                journal.store(us[missing], new)
            f = self.objective(rows)
            f = np.where(np.isfinite(f), f, 2 * INFEASIBLE)
            evaluated[0] += len(us)
            best[0] = min(best[0], float(f.min()))
            history.append({"call": len(history), "evaluations": evaluated[0],
                            "best": best[0], "feasible": float(np.mean(f < INFEASIBLE))})
            if progress is not None:
                progress(len(history), generations + 1,
                         f"{FIT_LABELS.get(self.name, self.name)}: best {best[0]:.4g}")
            if on_call is not None:
                on_call(len(history))
            return f

        res = differential_evolution(
            func, [p.bounds for p in self.params], seed=seed, maxiter=generations,
            popsize=popsize, tol=0.0, atol=0.0, polish=False, init="latinhypercube",
            vectorized=True, updating="deferred", mutation=(0.5, 1.0), recombination=0.7,
            x0=x0)
        u = np.asarray(res.x, dtype=float)
        return {"u": u, "values": parameter_values(self.params, u), "objective": float(res.fun),
                "history": history, "generations": int(res.nit),
                "evaluations": int(evaluated[0]), "resumed_evaluations": journal.resumed}
