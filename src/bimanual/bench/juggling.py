r"""Benchmark of juggling (docs/juggling.md): how a plan's solve time grows with the number
of balls ``K``, the time of a ``K = 3`` rally, and the plans' gap to the best known optimum.

:func:`bench_juggling`

* times one plan solve (:func:`bimanual.attention.juggling.solve_plan`, compiled) on random
  plans of ``K = 1 … 5`` balls (the receiving paddle and the balls inside the workspace, hits
  at distinct steps ``3..N`` with the last at ``N``, coordination, ``k = 4``), interleaved,
  and fits the growth exponent ``p`` of the median time, ``t ∝ K^p``;
* times the shipped ``juggle-3`` rally (40 hits), the median of a few runs after a warm one;
* solves random ``K = 2`` and ``K = 3`` plans, without and with the capacity
  :data:`CHECK_CAPACITY`, with multi-start IPOPT with every constraint written out (:func:`bimanual.bench.plans_reference.ipopt_plan_solve`, needs CasADi) and
  reports the largest relative objective gap of the method's certified plans to the best
  known optimum (the smaller of the two), and the plans where the two disagree on
  feasibility.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .._progress import Progress, tell

__all__ = ["bench_juggling", "random_plan", "SIZES", "CHECK_CAPACITY"]

#: the per-step capacity of half the IPOPT-checked plans
CHECK_CAPACITY = 20.0
#: plans per K timed, rally repeats and IPOPT-checked plans per K and capacity, full and quick
SIZES = {"full": {"plans": 200, "repeats": 5, "checked": 20},
         "quick": {"plans": 40, "repeats": 3, "checked": 5}}


def random_plan(rng: np.random.Generator, balls: int, horizon: int = 10,
                coordinated: bool = True):
    """A random plan: ``(task, balls rows, coordination)`` (module docstring)."""
    from ..config import Coordination, TrackingTask

    task = TrackingTask(horizon=horizon, damping=float(rng.uniform(0.6, 4.0)),
                        control_penalty=1.0, margin=0.03,
                        paddle_position=float(rng.uniform(-0.5, 0.5)),
                        paddle_velocity=float(rng.uniform(-0.05, 0.05)),
                        attention_dims=min(4, horizon - 1))
    hits = np.append(np.sort(rng.choice(np.arange(3, horizon), balls - 1, replace=False)),
                     horizon)
    rows = np.column_stack([hits, rng.uniform(-0.5, 0.5, balls),
                            rng.uniform(-0.06, 0.06, balls), rng.uniform(-0.5, 0.5, balls)])
    coord = (Coordination(damping=float(rng.uniform(0.6, 4.0)), control_penalty=1.0,
                          position=0.0) if coordinated else None)
    return task, rows, coord


def bench_juggling(quick: bool = False, seed: int = 0,
                   progress: Progress | None = None) -> dict[str, Any]:
    """Run the benchmark of the module docstring; a JSON-serialisable dict."""
    from ..attention.juggling import solve_plan
    from ..attention.solver import SolverOptions
    from ..rally.juggling import load_juggling, simulate_juggling

    size = SIZES["quick" if quick else "full"]
    rng = np.random.default_rng([seed, 31])
    compiled = SolverOptions(backend="compiled")
    ks = (1, 2, 3, 4, 5)
    plans = {k: [random_plan(rng, k) for _ in range(size["plans"])] for k in ks}
    for k in ks:  # warm: compile or load every entry point
        solve_plan(*plans[k][0], options=compiled)
    times: dict[int, list[float]] = {k: [] for k in ks}
    status: dict[int, dict[str, int]] = {k: {} for k in ks}
    for i in range(size["plans"]):  # interleaved over K
        for k in ks:
            t0 = time.perf_counter()
            sol = solve_plan(*plans[k][i], options=compiled)
            times[k].append(time.perf_counter() - t0)
            status[k][str(sol.status)] = status[k].get(str(sol.status), 0) + 1
    tell(progress, "juggling", 0.4)
    med = {k: float(np.median(times[k])) for k in ks}
    slope = float(np.polyfit(np.log(ks), np.log([med[k] for k in ks]), 1)[0])
    cfg = load_juggling("juggle-3")
    simulate_juggling(cfg, options=compiled)
    rally_s = []
    for _ in range(size["repeats"]):
        t0 = time.perf_counter()
        res = simulate_juggling(cfg, options=compiled)
        rally_s.append(time.perf_counter() - t0)
    tell(progress, "juggling", 0.6)
    out: dict[str, Any] = {
        "plan_median_s": {str(k): med[k] for k in ks},
        "plan_status": {str(k): status[k] for k in ks},
        "plan_exponent": slope, "plans_per_k": size["plans"],
        "rally": {"scenario": cfg.name, "hits": res.survived, "ended": res.ended,
                  "median_s": float(np.median(rally_s))}}
    try:
        from .plans_reference import PlanReference, ipopt_plan_solve
    except ImportError as exc:  # pragma: no cover - CasADi is an extra
        out["gap"] = {"skipped": str(exc)}
        return out
    gaps, disagree, checked = [], 0, 0
    crng = np.random.default_rng([seed, 32])
    try:
        for k in (2, 3):
            for cap in (None, CHECK_CAPACITY):
                for _ in range(size["checked"]):
                    task, rows, coord = random_plan(crng, k)
                    sol = solve_plan(task, rows, coord, capacity=cap, options=compiled)
                    best = ipopt_plan_solve(PlanReference(task, rows, coord, cap), n_random=4)
                    checked += 1
                    if (best["status"] == "optimal") != (str(sol.status) != "infeasible"):
                        disagree += 1
                        continue
                    if best["status"] == "optimal" and sol.success:
                        ref = min(best["objective"], sol.objective)
                        gaps.append((sol.objective - ref) / max(abs(ref), 1e-12))
    except ImportError as exc:  # pragma: no cover - CasADi is an extra
        out["gap"] = {"skipped": str(exc)}
        return out
    tell(progress, "juggling", 1.0)
    out["gap"] = {"checked": checked, "max_relative_gap": float(max(gaps, default=0.0)),
                  "feasibility_disagreements": disagree}
    return out
