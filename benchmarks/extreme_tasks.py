"""Tasks at the corners of the documented limits: time and status of one solve each.

    python benchmarks/extreme_tasks.py [--horizon 5000] [--state S] [--json OUT]

The limits of ``docs/limits.md`` bound every number a task file or a scenario may hold:
``horizon`` up to :data:`bimanual._codes.MAX_HORIZON`, ``damping`` in 0 … 10⁶ 1/step,
``control_penalty`` in 10⁻¹² … 10¹², ``margin`` at least 10⁻¹² m, positions and velocities
within ±10⁵ (:data:`bimanual._codes.STATE_LIMIT`). This script solves one task per corner of
that box at the given horizon (the largest by default), each on the path of the command line
(:func:`solve_arrays`, a batch of one, default :class:`SolverOptions`):

* ``damping`` ∈ {0, 1, 10³, 10⁴, 10⁶}, ``control_penalty`` ∈ {10⁻¹², 1, 10¹²}, ``margin`` ∈ {10⁻¹², 0.03};
* states ``everyday`` (paddle at rest at 0, ball at 0.3 m moving 0.05 m/step, the shipped
  ``examples/task.json``) and ``far`` (paddle at -10⁵ m moving -10⁵ m/step, ball at 10⁵ m
  moving 10⁵ m/step: the state limit, or ``--state``);
* eq. (10) alone and eq. (24) with an opposing paddle of the same damping and penalty at
  0.1 m (``--no-coordination`` leaves it out).

Prints a Markdown table (wall-clock and CPU seconds, iterations, status per task; a single
task runs on one thread, so its CPU time is the work without the waits of a loaded
machine) and the slowest solve. The first solves (compilation or numba's cache load) are a
warm-up and not timed.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time

from bimanual import _codes
from bimanual.attention import SolverOptions
from bimanual.attention.batch import CoordinationArrays, TaskArrays, solve_arrays
from bimanual.attention.problems import Coordination, TrackingTask
from bimanual.results import Status

DAMPINGS = (0.0, 1.0, 1e3, 1e4, 1e6)
PENALTIES = (1e-12, 1.0, 1e12)
MARGINS = (1e-12, 0.03)
EVERYDAY = (0.0, 0.0, 0.3, 0.05)


def states(far: float) -> dict[str, tuple[float, float, float, float]]:
    """The two states of the module docstring, ``far`` at ``±far`` (m and m/step)."""
    return {"everyday": EVERYDAY, "far": (-far, -far, far, far)}


def corners(horizon: int, coordination: bool, far: float = _codes.STATE_LIMIT):
    """``(label, task, coordination or None)`` for every corner of the module docstring."""
    for (state, (pp, pv, bp, bv)), d, r, eps in itertools.product(
            states(far).items(), DAMPINGS, PENALTIES, MARGINS):
        task = TrackingTask(horizon=horizon, damping=d, control_penalty=r, margin=eps,
                            paddle_position=pp, paddle_velocity=pv, ball_position=bp,
                            ball_velocity=bv)
        label = f"{state}, d={d:g}, r={r:g}, eps={eps:g}"
        yield "eq. 10", label, task, None
        if coordination:
            yield "eq. 24", label, task, Coordination(damping=d, control_penalty=r,
                                                      position=0.1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon", type=int, default=_codes.MAX_HORIZON)
    ap.add_argument("--no-coordination", action="store_true")
    ap.add_argument("--state", type=float, default=_codes.STATE_LIMIT,
                    help="the far state's magnitude (default: the input limit; beyond it a "
                         "file is refused, the library solves it)")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    args = ap.parse_args()
    opts = SolverOptions()
    warm = TrackingTask(horizon=args.horizon)
    solve_arrays(TaskArrays.from_tasks([warm]), None, opts)  # compile or load the cache
    solve_arrays(TaskArrays.from_tasks([warm]),
                 CoordinationArrays.from_coordinations([Coordination(1.0, 1.0, 0.1)]), opts)
    rows = []
    print(f"| problem | task (N = {args.horizon}) | time (s) | CPU (s) | iterations | status |")
    print("|---|---|---|---|---|---|")
    for problem, label, task, coord in corners(args.horizon, not args.no_coordination,
                                               args.state):
        ta = TaskArrays.from_tasks([task])
        ca = CoordinationArrays.from_coordinations([coord]) if coord is not None else None
        t0, c0 = time.perf_counter(), time.process_time()
        res = solve_arrays(ta, ca, opts)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        row = {"problem": problem, "task": label, "seconds": dt, "cpu_seconds": cpu,
               "iterations": int(res.iterations[0]),
               "status": Status.from_code(int(res.status[0])).label}
        rows.append(row)
        print(f"| {problem} | {label} | {dt:.3f} | {cpu:.3f} | {row['iterations']} | "
              f"{row['status']} |", flush=True)
    worst = max(rows, key=lambda r: r["seconds"])
    counts = {s: sum(r["status"] == s for r in rows) for s in sorted({r["status"] for r in rows})}
    print(f"\nslowest: {worst['seconds']:.3f} s, CPU {worst['cpu_seconds']:.3f} s "
          f"({worst['problem']}, {worst['task']}, "
          f"{worst['status']}); {len(rows)} tasks, total "
          f"{sum(r['seconds'] for r in rows):.2f} s; statuses {counts}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
