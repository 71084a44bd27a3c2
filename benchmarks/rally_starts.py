"""Every coordinated rally collision solved with and without the extra starts of eq. (24).

    python benchmarks/rally_starts.py [--starts 300] [--collisions 40] [--seed 0]
                                      [--idle coast|hold] [--json OUT]

The rally simulator solves its collisions with
``bimanual.rally.simulator.RALLY_OPTIONS`` (``SolverOptions(coordination_starts=False)``:
under the clamped estimate, the start rule's start only). This measures what that choice
costs: every task the simulator passes to ``solve_arrays`` in lockstep rallies of every
shipped scenario (``--starts`` random initial conditions of the survival study,
:func:`bimanual.studies.claims.random_initial_conditions`, plus the scenario's own, each
``--collisions`` collisions, the idle paddle as ``--idle``) is captured, and every eq. (24)
task among them is solved again with the defaults (every start) and with ``RALLY_OPTIONS``.
Prints the status changes, the tasks worse / better by more than 1e-9 (relative objective,
both optimal), the largest relative difference and the CPU time of both.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from bimanual.attention import SolverOptions
from bimanual.attention import batch as batch_module
from bimanual.attention.batch import solve_arrays
from bimanual.rally.scenarios import shipped_scenarios
from bimanual.rally.simulator import RALLY_OPTIONS, simulate_rallies
from bimanual.studies.claims import random_initial_conditions

WORSE_TOL = 1e-9


def capture(n_starts: int, collisions: int, seed: int, idle: str) -> list[tuple]:
    """The simulator's ``(TaskArrays, CoordinationArrays)`` of every eq. (24) call: every
    shipped scenario (with ``idle``) from ``n_starts`` random initial conditions and from
    its own, ``collisions`` each, in one lockstep run."""
    rec: list[tuple] = []

    def record(tasks, coords=None, *args, **kw):
        rec.append((tasks, coords))
        return solve_arrays(tasks, coords, *args, **kw)

    patched = [m for name, m in list(sys.modules.items())
               if name.startswith("bimanual") and m is not None
               and getattr(m, "solve_arrays", None) is solve_arrays]
    for m in patched:
        m.solve_arrays = record
    try:
        configs = [dataclasses.replace(c, idle_paddle=idle) for c in shipped_scenarios()]
        starts = []
        for cfg in configs:
            starts += random_initial_conditions(cfg, np.random.default_rng(seed), n_starts)
        simulate_rallies(starts + configs, collisions=collisions)
    finally:
        for m in patched:
            m.solve_arrays = solve_arrays
    if not rec:
        raise RuntimeError("no rally tasks captured: the rally simulator no longer calls "
                           f"{batch_module.__name__}.solve_arrays")
    return [(t, c) for t, c in rec if c is not None]


def compare(rec: list[tuple]) -> dict:
    every = SolverOptions()
    out = {"n_tasks": 0, "status_changes": 0, "worse": 0, "better": 0, "max_abs_rel": 0.0,
           "worst": [], "cpu_every_s": 0.0, "cpu_rally_s": 0.0}
    for ta, ca in rec:
        c0 = time.process_time()
        a = solve_arrays(ta, ca, every)
        c1 = time.process_time()
        b = solve_arrays(ta, ca, RALLY_OPTIONS)
        out["cpu_every_s"] += c1 - c0
        out["cpu_rally_s"] += time.process_time() - c1
        both = (a.status == 0) & (b.status == 0)
        rel = (b.objective - a.objective) / np.maximum(np.abs(a.objective), 1e-12)
        out["n_tasks"] += len(ta)
        out["status_changes"] += int((a.status != b.status).sum())
        out["worse"] += int((both & (rel > WORSE_TOL)).sum())
        out["better"] += int((both & (rel < -WORSE_TOL)).sum())
        if both.any():
            out["max_abs_rel"] = max(out["max_abs_rel"], float(np.abs(rel[both]).max()))
        out["worst"] += [float(v) for v in rel[both & (rel > WORSE_TOL)]]
    out["worst"] = sorted(out["worst"])[-10:]
    out["cpu_ratio_every_over_rally"] = out["cpu_every_s"] / max(out["cpu_rally_s"], 1e-12)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=300)
    ap.add_argument("--collisions", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--idle", choices=("coast", "hold"), default="coast")
    ap.add_argument("--json", default=None, help="also write the result to this file")
    args = ap.parse_args(argv)
    if args.starts < 1 or args.collisions < 1:
        print("rally_starts: --starts and --collisions must be >= 1", file=sys.stderr)
        return 2
    rec = capture(args.starts, args.collisions, args.seed, args.idle)
    out = {"starts": args.starts, "collisions": args.collisions, "seed": args.seed,
           "idle": args.idle, **compare(rec)}
    print(f"{out['n_tasks']} coordinated rally tasks ({args.starts} starts x "
          f"{args.collisions} collisions per scenario, seed {args.seed}, idle {args.idle}): "
          f"status changes {out['status_changes']}, worse {out['worse']}, better "
          f"{out['better']}, largest |relative difference| {out['max_abs_rel']:.2g}; CPU "
          f"every start {out['cpu_every_s']:.1f} s, RALLY_OPTIONS {out['cpu_rally_s']:.1f} s "
          f"(ratio {out['cpu_ratio_every_over_rally']:.2f})")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
