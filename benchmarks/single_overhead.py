"""Where one public solve's time goes: the compiled method against the Python around it.

Usage: ``python benchmarks/single_overhead.py [--tasks 100] [--reps 5] [--seed 0]``; prints
JSON.

On the task sets of ``bimanual bench``'s ``tracking`` and ``attention`` sections (the same
seeds, :func:`bimanual.bench.suite.run_benchmarks`), interleaved task by task:

* ``slsqp-1d`` — the fastest reference of those sections
  (:func:`bimanual.bench.reference.slsqp_1d_solve`, its problem data built inside the timing
  as in the bench), run right before each of the two below, so that each starts on caches
  the reference has used (as in the bench, where every method follows another one);
* ``public`` — :func:`bimanual.solve_tracking` / :func:`bimanual.solve_attention`;
* ``compiled`` — the compiled driver alone (``bimanual.attention.method._solve_serial``) on
  the same task's columns with its output arrays allocated beforehand: what a public call
  would take with no Python around it;
* the layers in between, each called on the same columns: ``batch.solve_task_columns``
  (the batch path and its :class:`~bimanual.results.BatchResult`), ``solver.solve_columns``
  (the backend rule), ``method.solve_columns`` (the driver's Python wrapper: output arrays,
  the dict of results). The difference between two neighbours is one layer's Python.

``python_us = public - compiled`` (medians) is the Python around the compiled call:
argument checks, columns, backend rule, result objects, warnings. The ratios are
``slsqp-1d / public`` (what the bench reports) and ``slsqp-1d / compiled`` (the bound that
removing every line of Python would reach), by wall time and by process CPU time (on a
loaded host the references' wall times grow with preemption; CPU time does not). Each task
is solved ``--reps`` times by each method; medians over all solves. With
``--back-to-back`` each bimanual call is timed right after an untimed call of itself on the
same task instead (warm caches: the Python's own cost, without the cold-cache penalty).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np

import bimanual
from bimanual._codes import RICCATI_THRESHOLD
from bimanual.bench import reference
from bimanual.bench.suite import _warm_compiled, random_coordinations, random_tasks
from bimanual.config import opposing_columns, task_columns


def _compiled_args(task, coord) -> tuple:
    """The arguments of the compiled driver for one task (outputs allocated here)."""
    n, k, has = task.horizon, task.free_dims, coord is not None
    opp = opposing_columns(coord) if has else np.zeros((1, 6))
    m, s = k + int(has), n - 1
    return (n, k, has, task_columns(task), opp, 300, 1e-12, RICCATI_THRESHOLD,
            np.zeros((1, m)), np.zeros((1, 3), dtype=np.int64), np.zeros((1, 5)),
            np.zeros((1, s)), np.zeros((1, s)), np.zeros((1, s)))


def section(tasks, coords, reps: int, back_to_back: bool = False) -> dict:
    from bimanual.attention import method
    from bimanual.attention.batch import solve_task_columns
    from bimanual.attention.solver import solve_columns

    cs = coords if coords is not None else [None] * len(tasks)
    args = [_compiled_args(t, c) for t, c in zip(tasks, cs, strict=True)]

    def ref(i: int) -> None:
        reference.slsqp_1d_solve(tasks[i], cs[i])

    cols = [a[3] for a in args]
    opps = [a[4] if coords is not None else None for a in args]
    n, k = tasks[0].horizon, tasks[0].free_dims
    methods = {
        "public": ((lambda i: bimanual.solve_tracking(tasks[i])) if coords is None
                   else (lambda i: bimanual.solve_attention(tasks[i], cs[i]))),
        # the layers of the public call, innermost last
        "batch.solve_task_columns": lambda i: solve_task_columns(n, k, cols[i], opps[i]),
        "solver.solve_columns": lambda i: solve_columns(n, k, cols[i], opps[i]),
        "method.solve_columns": lambda i: method.solve_columns(n, k, cols[i], opps[i], 300,
                                                               1e-12),
        "compiled": lambda i: method._solve_serial(*args[i]),
    }
    for f in (ref, *methods.values()):  # warm-up
        f(0)
    names = ("slsqp-1d", *methods)
    wall: dict[str, list[float]] = {name: [] for name in names}
    cpu: dict[str, list[float]] = {name: [] for name in names}

    def timed(name: str, f, i: int) -> None:
        c0, t0 = time.process_time(), time.perf_counter()
        f(i)
        wall[name].append(time.perf_counter() - t0)
        cpu[name].append(time.process_time() - c0)

    for _ in range(reps):
        for i in range(len(tasks)):
            for name, f in methods.items():  # each right after a reference solve, as in
                timed("slsqp-1d", ref, i)  # the bench (its caches as cold) ...
                if back_to_back:  # ... or after a solve of the same task (warm caches)
                    f(i)
                timed(name, f, i)
    out: dict = {"n_tasks": len(tasks), "reps": reps}
    for clock, ts in (("wall", wall), ("cpu", cpu)):
        med = {name: statistics.median(v) * 1e6 for name, v in ts.items()}
        out[clock] = {"median_us": {k: round(v, 1) for k, v in med.items()},
                      "python_us": round(med["public"] - med["compiled"], 1),
                      "ratio_public": round(med["slsqp-1d"] / med["public"], 2),
                      "ratio_compiled_alone": round(med["slsqp-1d"] / med["compiled"], 2)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--tasks", type=int, default=100)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--back-to-back", action="store_true",
                    help="time each bimanual call right after the same call (warm caches)")
    a = ap.parse_args()
    _warm_compiled()
    load0 = os.getloadavg()[0]
    tracking = random_tasks(np.random.default_rng(a.seed), a.tasks)
    rng = np.random.default_rng([a.seed, 1])
    full, coords = random_tasks(rng, a.tasks), random_coordinations(rng, a.tasks)
    out = {"version": bimanual.__version__, "load_average_start": round(load0, 2),
           "back_to_back": a.back_to_back,
           "tracking": section(tracking, None, a.reps, a.back_to_back),
           "attention": section(full, coords, a.reps, a.back_to_back),
           "load_average_end": round(os.getloadavg()[0], 2)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
