"""Exact coordination (``estimate = "exact"``) against the nested brute-force reference.

Random coordinated tasks (``bench.reference.random_coordinated_pair``, as in ``tests/test_exact.py``): the method's optimum, its
objective re-evaluated with ``J*_L`` solved directly at its ``q_vR[N]`` (the interpolation
error of the tabulated curve), the nested solve's optimum (``bench.reference``), and the
time per solve of each, side by side in one run (CPU seconds; the host is shared).

    python benchmarks/exact_check.py [--tasks 20] [--seed 1]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from bimanual.attention import (
    coordination_terms,
    solve_attention,
    solve_tracking,
)
from bimanual.bench.reference import (
    nested_exact_solve,
    next_flight_task,
    random_coordinated_pair,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    pairs = [random_coordinated_pair(rng) for _ in range(a.tasks)]
    solve_attention(*pairs[0])  # load the compiled solver outside the timing
    gaps, interp, t_ours, t_ref, charged = [], [], [], [], 0
    for task, coord in pairs:
        t0 = time.process_time()
        ours = solve_attention(task, coord)
        t_ours.append(time.process_time() - t0)
        t0 = time.process_time()
        ref = nested_exact_solve(task, coord)
        t_ref.append(time.process_time() - t0)
        # J*_L solved directly at the method's q_vR[N] (the table is not used)
        terms = coordination_terms(task, coord)
        qv = ours.velocity_attention
        mu = qv / (terms.gamma_right + qv)
        v = mu * terms.velocity_target + (1 - mu) * terms.zero_input_velocity
        j = solve_tracking(next_flight_task(task, coord, v)).cost
        true = ours.cost + qv ** 2 + j
        scale = max(ref["objective"], 1e-9)
        gaps.append((true - ref["objective"]) / scale)
        interp.append(abs(ours.objective - true) / scale)
        charged += j > 1e-6
    out = {"tasks": a.tasks, "seed": a.seed, "charged": charged,
           "max_rel_gap_vs_nested": max(gaps), "min_rel_gap_vs_nested": min(gaps),
           "max_rel_interpolation_error": max(interp),
           "median_cpu_s_exact": float(np.median(t_ours)),
           "median_cpu_s_nested": float(np.median(t_ref)),
           "speedup_median": float(np.median(np.array(t_ref) / np.array(t_ours)))}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
