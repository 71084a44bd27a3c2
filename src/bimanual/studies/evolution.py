"""A seeded, resumable differential evolution (the calibration's optimiser).

:class:`ResumableFit` runs :func:`scipy.optimize.differential_evolution` with
``vectorized=True, updating="deferred"`` (one call per generation) and writes every call's
candidates and raw results atomically to ``folder/<name>-NNNNN.npz`` (:class:`Journal`)
before the optimiser sees them. A rerun with the same settings replays the optimiser from its
seed and answers every candidate it has seen from those files, so an interrupted run resumes
where it stopped and ends with exactly the result of an uninterrupted one; more generations
continue a finished run.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._progress import Progress
from .._safeio import atomic_path
from .calibration_setup import INFEASIBLE, Parameter, parameter_values

__all__ = ["FIT_LABELS", "Journal", "ResumableFit"]

#: the fits by name, as the progress reports them (``stage`` = "<label>: best <objective>")
FIT_LABELS = {"table": "Table II fit", "single": "§V-B fit (Easy, Hard)",
              "profile": "profile fit"}


class Journal:
    """The evaluations of one fit, one atomically written ``.npz`` per objective call."""

    def __init__(self, folder: Path, prefix: str, width: int) -> None:
        self.folder, self.prefix, self.width = folder, prefix, width
        self.cache: dict[bytes, np.ndarray] = {}
        self.calls = 0
        for f in sorted(folder.glob(f"{prefix}-*.npz")):
            try:
                with np.load(f) as z:
                    us, rows = z["u"], z["rows"]
            except (OSError, ValueError, KeyError):  # a damaged file: recomputed
                continue
            if rows.shape[1:] != (width,):
                continue
            for u, r in zip(us, rows, strict=True):
                self.cache[np.ascontiguousarray(u, dtype=float).tobytes()] = r
            self.calls = max(self.calls, int(f.stem.rsplit("-", 1)[1]) + 1)
        self.resumed = len(self.cache)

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
        path = self.folder / f"{self.prefix}-{self.calls:05d}.npz"
        buf = io.BytesIO()
        np.savez(buf, u=us, rows=rows)
        with atomic_path(path) as tmp:
            tmp.write_bytes(buf.getvalue())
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
    from the journal in ``folder``."""

    name: str
    params: tuple[Parameter, ...]
    rows: Callable[[np.ndarray], np.ndarray]
    objective: Callable[[np.ndarray], np.ndarray]  # rows (P, w) -> (P,)
    width: int

    def run(self, folder: Path, seed: int, generations: int, popsize: int,
            client: Any = None, chunk: int = 32,
            progress: Progress | None = None,
            on_call: Callable[[int], None] | None = None,
            x0: np.ndarray | None = None) -> dict:
        from scipy.optimize import differential_evolution

        journal = Journal(folder, self.name, self.width)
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
