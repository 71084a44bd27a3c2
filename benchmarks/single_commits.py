"""One solve at a time: this tree's ``solve_tracking`` / ``solve_attention`` beside another
commit's, on the same tasks and host, interleaved.

    python benchmarks/single_commits.py REV [--tasks 200] [--reps 3]

:mod:`compare_commits` times the batch API; this script times the public single-solve
calls (eq. 10: ``solve_tracking``; eq. 24: ``solve_attention`` with
:func:`bimanual.bench.suite.random_coordinations`) on ``--tasks`` random ``N = 10`` tasks of
:func:`bimanual.bench.suite.random_tasks` (seed 0), back to back: task by task, the two
versions in turn, alternating which goes first, ``--reps`` rounds. The package of ``REV``
is loaded as in :mod:`compare_commits` (its first solves compile it: about a minute).
Prints per problem the median time of each, the ratio ``old / this tree`` (below 1: this
tree is slower), the largest relative objective difference, and the iterations (sums over
the tasks, and on how many tasks they differ; the method reports the iterations of every
start it ran).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from compare_commits import load_package

import bimanual
from bimanual.attention import solver
from bimanual.bench.suite import random_coordinations, random_tasks

TASK_FIELDS = ("horizon", "damping", "control_penalty", "margin", "paddle_position",
               "paddle_velocity", "ball_position", "ball_velocity")
COORD_FIELDS = ("damping", "control_penalty", "position", "margin", "centering")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev")
    ap.add_argument("--tasks", type=int, default=200)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    old = load_package(args.rev, Path(tempfile.gettempdir()) / "bimanual-compare-commits")
    solver.compile_now()
    tasks = random_tasks(np.random.default_rng(0), args.tasks)
    coords = random_coordinations(np.random.default_rng(1), args.tasks)
    old_tasks = [old.TrackingTask(**{f: getattr(t, f) for f in TASK_FIELDS}) for t in tasks]
    old_coords = [old.Coordination(**{f: getattr(c, f) for f in COORD_FIELDS}) for c in coords]
    t0 = time.perf_counter()
    for i in range(min(3, args.tasks)):  # compiles the old package's single-solve path
        old.solve_tracking(old_tasks[i])
        old.solve_attention(old_tasks[i], old_coords[i])
    print(f"{args.rev}: first solves (its compilation) {time.perf_counter() - t0:.1f} s")
    problems = {
        "eq. (10), solve_tracking": (lambda i: old.solve_tracking(old_tasks[i]),
                                     lambda i: bimanual.solve_tracking(tasks[i])),
        "eq. (24), solve_attention": (lambda i: old.solve_attention(old_tasks[i], old_coords[i]),
                                      lambda i: bimanual.solve_attention(tasks[i], coords[i])),
    }
    for label, (f_old, f_new) in problems.items():
        times: dict[str, list[float]] = {"old": [], "new": []}
        diff, its, other = 0.0, {"old": 0, "new": 0}, 0
        for rep in range(args.reps):
            for i in range(args.tasks):
                order = ("old", "new") if (i + rep) % 2 == 0 else ("new", "old")
                res = {}
                for who in order:
                    f = f_old if who == "old" else f_new
                    t0 = time.perf_counter()
                    res[who] = f(i)
                    times[who].append(time.perf_counter() - t0)
                if rep == 0:
                    a, b = res["old"], res["new"]
                    diff = max(diff, abs(a.objective - b.objective) / max(abs(a.objective), 1e-12))
                    its["old"] += int(a.iterations)
                    its["new"] += int(b.iterations)
                    other += int(a.iterations != b.iterations)
        mo, mn = np.median(times["old"]), np.median(times["new"])
        print(f"{label}: {args.rev} {mo * 1e6:.0f} µs, this tree {mn * 1e6:.0f} µs "
              f"(old / this tree {mo / mn:.2f}); largest relative objective difference "
              f"{diff:.1e}; iterations {its['old']} and {its['new']} (different on "
              f"{other} of {args.tasks} tasks)")


if __name__ == "__main__":
    main()
