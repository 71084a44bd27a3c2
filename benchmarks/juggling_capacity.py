"""Plans of several balls with a per-step capacity against multi-start IPOPT (docs/juggling.md):
how often the method and IPOPT disagree on feasibility, and the largest objective gap (over
the plans both find feasible, and over those the method certifies optimal).

    python benchmarks/juggling_capacity.py --plans 100 --seed 11

Random plans of K = 2 or 3 balls (hits at distinct steps 3..N, the last at N), half with
coordination, the capacity drawn from 10, 20, 30, 50; IPOPT with every constraint written
out, 6 random starts (bimanual.bench.plans_reference). Needs CasADi.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from bimanual.attention.juggling import solve_plan
from bimanual.bench.plans_reference import PlanReference, ipopt_plan_solve
from bimanual.config import Coordination, TrackingTask


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", type=int, default=100)
    ap.add_argument("--seed", type=int, default=11)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    out = {"plans": args.plans, "seed": args.seed, "both_feasible": 0, "both_infeasible": 0,
           "only_ipopt_feasible": 0, "only_bimanual_feasible": 0, "not_converged": 0,
           "max_relative_gap": 0.0, "max_relative_gap_certified": 0.0,
           "worse_than_ipopt": 0}
    n = 10
    for _ in range(args.plans):
        task = TrackingTask(horizon=n, damping=float(rng.uniform(0.6, 1.0)),
                            control_penalty=float(rng.uniform(0.5, 2.0)), margin=0.03,
                            paddle_position=float(rng.uniform(-0.3, 0.3)),
                            paddle_velocity=float(rng.uniform(-0.02, 0.02)), attention_dims=3)
        k = int(rng.integers(2, 4))
        hits = np.append(np.sort(rng.choice(np.arange(3, n), k - 1, replace=False)), n)
        balls = np.column_stack([hits, rng.uniform(-0.3, 0.3, k), rng.uniform(-0.06, 0.06, k),
                                 rng.uniform(-0.3, 0.3, k)])
        coord = Coordination(0.8, 1.0, 0.0) if rng.random() < 0.5 else None
        cap = float(rng.choice([10.0, 20.0, 30.0, 50.0]))
        sol = solve_plan(task, balls, coord, capacity=cap)
        ref = ipopt_plan_solve(PlanReference(task, balls, coord, cap), n_random=6)
        ours, theirs = str(sol.status) != "infeasible", ref["status"] == "optimal"
        out["not_converged"] += int(str(sol.status) == "not_converged")
        if ours and theirs:
            out["both_feasible"] += 1
            gap = (sol.objective - ref["objective"]) / max(abs(ref["objective"]), 1e-12)
            out["max_relative_gap"] = max(out["max_relative_gap"], gap)
            if sol.success:
                out["max_relative_gap_certified"] = max(out["max_relative_gap_certified"], gap)
            out["worse_than_ipopt"] += int(gap > 1e-6)
        elif not ours and not theirs:
            out["both_infeasible"] += 1
        elif theirs:
            out["only_ipopt_feasible"] += 1
        else:
            out["only_bimanual_feasible"] += 1
    print(json.dumps(out))


if __name__ == "__main__":
    main()
