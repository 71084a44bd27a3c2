"""Large horizons: time, iterations and status of one solve per task family and horizon.

    python benchmarks/large_horizons.py [--horizons 100,300,1000,3000] [--json OUT]

Families (one task each, solved by :func:`bimanual.attention.batch.solve_arrays`; above
``method.RICCATI_THRESHOLD`` free weights the method runs with its O(N) Riccati kernel):

* ``example``: the shipped ``examples/task.json`` with a longer horizon (damping 1 per step);
* ``refined``: the same 10-step flight refined to N steps (:func:`bimanual.bench.suite.scaled_task`);
* ``toward`` / ``away``: refined 10-step flights with the ball moving toward the paddle's side
  of the margin (from above) and away from it (from below);
* ``wrong_way``: a refined flight with the paddle already moving away from the ball;
* ``coordinated``: the refined example as the full problem (eq. 24), opposing paddle at 0.1.

Prints a Markdown table and, per family, the growth exponent of time over N (least-squares
slope of log time on log N). Compile the solver first (any solve does): the first call of a
process otherwise includes numba's compilation or cache load.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from bimanual.attention import SolverOptions
from bimanual.attention.batch import CoordinationArrays, TaskArrays, solve_arrays
from bimanual.attention.problems import Coordination, TrackingTask
from bimanual.bench.suite import scaled_task
from bimanual.results import Status

EXAMPLE = {"damping": 1.0, "control_penalty": 1.0, "margin": 0.03, "paddle_position": 0.0,
           "paddle_velocity": 0.0, "ball_position": 0.3, "ball_velocity": 0.05}
FAMILIES = ("example", "refined", "toward", "away", "wrong_way", "coordinated")


def family(name: str, n: int) -> tuple[TrackingTask, Coordination | None]:
    """The task of family ``name`` with horizon ``n`` (see the module docstring)."""
    ten = {"example": None, "refined": EXAMPLE,
           "toward": {"ball_position": 0.4, "ball_velocity": -0.02},
           "away": {"ball_position": -0.2, "ball_velocity": -0.05},
           "wrong_way": {"ball_position": 0.3, "ball_velocity": 0.02, "paddle_velocity": -0.1},
           "coordinated": EXAMPLE}[name]
    if ten is None:
        return TrackingTask(horizon=n, **EXAMPLE), None
    task = scaled_task(TrackingTask(horizon=10, **ten), n)
    coord = (Coordination(damping=10.0 / n, control_penalty=1.0, position=0.1)
             if name == "coordinated" else None)
    return task, coord


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizons", default="100,300,1000,3000")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    args = ap.parse_args()
    horizons = [int(v) for v in args.horizons.split(",")]
    opts = SolverOptions(backend="compiled")
    solve_arrays(TaskArrays.from_tasks([family("refined", 100)[0]]), None, opts)  # compile
    rows = []
    print("| family | N | time (s) | iterations | status | objective |")
    print("|---|---|---|---|---|---|")
    for name in FAMILIES:
        for n in horizons:
            task, coord = family(name, n)
            ta = TaskArrays.from_tasks([task])
            ca = CoordinationArrays.from_coordinations([coord]) if coord is not None else None
            t0 = time.perf_counter()
            res = solve_arrays(ta, ca, opts)
            dt = time.perf_counter() - t0
            status = Status.from_code(int(res.status[0])).label
            rows.append({"family": name, "n": n, "time": dt,
                         "iterations": int(res.iterations[0]), "status": status,
                         "objective": float(res.objective[0])})
            print(f"| {name} | {n} | {dt:.3f} | {rows[-1]['iterations']} | {status} | "
                  f"{rows[-1]['objective']:.6g} |", flush=True)
    for name in FAMILIES:
        pts = [(r["n"], r["time"]) for r in rows if r["family"] == name]
        if len(pts) > 1:
            slope = np.polyfit(np.log([p[0] for p in pts]), np.log([p[1] for p in pts]), 1)[0]
            print(f"{name}: growth exponent {slope:.2f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
