"""Cross-check of coupled actuators (docs/coupling.md): the project's method against the
best of a multi-start IPOPT whose joint LQ is written out from the coupled dynamics
(``bimanual.bench.coupled_reference``), on random tasks of the shipped kind.

    python benchmarks/coupling_crosscheck.py --seed 5 --count 150

Each task: N = 10, 4 free steps, margin 0.03 m, attention bound 1e4; dampings U(1, 7) /step,
paddle and ball positions U(-1, 1) m, velocities U(-0.3, 0.3) and U(-0.1, 0.1) m/step,
κ from {-0.5, -0.25, 0.25, 0.5, 0.75, 1}, the idle paddle passive or active, 3 of 4 tasks
with coordination (ε_c from {0.0105, 0.118} m, centering from {1, 0.73, 0.55}). Printed:
every task where the two disagree (status, or the method's objective above IPOPT's by more
than 1e-8 relative), and the counts. The method's point is evaluated by the reference.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from bimanual import Coupling, coupled_coordination
from bimanual.attention.problems import solve_attention, solve_tracking
from bimanual.bench.coupled_reference import (
    CoupledReference,
    coupled_ipopt_solve,
    random_coupled_task,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--count", type=int, default=150)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    counts = {"both optimal": 0, "both infeasible": 0, "not certified": 0, "worse": 0,
              "better": 0, "status differs": 0}
    worst = 0.0
    for it in range(args.count):
        task = random_coupled_task(rng)
        cpl = Coupling(strength=float(rng.choice([-0.5, -0.25, 0.25, 0.5, 0.75, 1.0])),
                       idle=str(rng.choice(["passive", "active"])),
                       damping=float(rng.uniform(1, 7)),
                       velocity=float(rng.uniform(-0.3, 0.3)),
                       position=float(rng.uniform(-1, 1)))
        coord = None
        if it % 4:
            coord = coupled_coordination(cpl, 10, margin=float(rng.choice([0.0105, 0.118])),
                                         centering=float(rng.choice([1.0, 0.73, 0.55])))
        res = (solve_attention(task, coord, coupling=cpl) if coord is not None
               else solve_tracking(task, coupling=cpl))
        ref = coupled_ipopt_solve(task, cpl, coord, n_random=4)
        data = CoupledReference(task, cpl, coord)
        w = np.append(res.attention[-4:], [res.velocity_attention] if coord else [])
        mine = data.objective(w) if data.feasible(w) else math.inf
        label = res.status.label
        what = None
        if ref["status"] == "infeasible" and label == "infeasible":
            counts["both infeasible"] += 1
        elif ref["status"] != "optimal" or label == "infeasible":
            counts["status differs"] += 1
            what = "status differs"
        else:
            rel = (mine - ref["objective"]) / max(1.0, abs(ref["objective"]))
            if label != "optimal":
                counts["not certified"] += 1
                what = "not certified"
            elif rel > 1e-8:
                counts["worse"] += 1
                what = "worse"
            else:
                counts["both optimal"] += 1
                worst = max(worst, rel)
            if rel < -1e-8:
                counts["better"] += 1
        if what:
            print(f"task {it}: {what}: idle {cpl.idle}, κ {cpl.strength:g}, centering "
                  f"{None if coord is None else coord.centering}: method {label} {mine:.10g},"
                  f" IPOPT {ref['status']} {ref['objective']:.10g}", flush=True)
    print(f"seed {args.seed}, {args.count} tasks: {counts}; largest relative excess of the "
          f"method's objective over IPOPT's where both are optimal: {worst:.2g}")


if __name__ == "__main__":
    main()
