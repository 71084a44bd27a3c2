r"""The bench's hard distributions: the survival study's rallies per shipped scenario
(``survival``) and large horizons per task family (``large_horizons``), with the solver
compiled before any timing."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .._progress import Progress, tell
from ..attention import solve_tracking
from .scaling import _slope
from .single import _median, _warm_compiled
from .tasks import _zero_input_miss, horizon_families

__all__ = ["bench_survival", "bench_large_horizons"]


def _iteration_stats(its: np.ndarray, cap: int) -> dict[str, Any]:
    its = np.asarray(its, dtype=float)
    if its.size == 0:
        return {"n": 0, "median": 0.0, "p99": 0.0, "max": 0, "n_at_cap": 0,
                "fraction_at_cap": 0.0}
    at_cap = int(np.sum(its >= cap))
    return {"n": int(its.size), "median": float(np.median(its)),
            "p99": float(np.percentile(its, 99)), "max": int(its.max()), "n_at_cap": at_cap,
            "fraction_at_cap": at_cap / its.size}


def bench_survival(n_starts: int = 300, collisions: int = 40, seed: int = 0,
                   progress: Progress | None = None,
                   scenarios: list[str] | None = None) -> dict[str, Any]:
    """Rallies/s per shipped scenario on the survival study's random initial conditions.

    ``n_starts`` initial conditions of :func:`bimanual.studies.claims.random_initial_conditions`
    (ball U(-0.5, 0.5) m, U(-0.1, 0.1) m/step, paddles U(-0.5, 0.5) m at rest; the same
    draws for every scenario), ``collisions`` collisions each, one lockstep
    :func:`bimanual.rally.simulator.simulate_rallies` call per scenario, timed separately. Before the
    timings every scenario's batch runs two collisions once (``warmup_s``).

    Returns per scenario the time, rallies/s, collisions/s, completed fraction, collision
    statuses and the distribution of solver iterations over its collisions; over all
    scenarios the slowest/fastest ratio of rallies/s and the iteration distribution
    (median, p99, max, and how many collisions reached ``SolverOptions().max_iterations``).
    """
    from ..attention import SolverOptions
    from ..rally.scenarios import load_scenario, scenario_names
    from ..rally.simulator import simulate_rallies
    from ..studies.claims import random_initial_conditions

    names = list(scenarios) if scenarios is not None else scenario_names()
    cap = int(SolverOptions().max_iterations)
    batches = {nm: random_initial_conditions(load_scenario(nm), np.random.default_rng([seed, 5]),
                                             n_starts) for nm in names}
    t0 = time.perf_counter()
    _warm_compiled()
    for nm in names:
        simulate_rallies(batches[nm], collisions=min(2, collisions))
    warm = time.perf_counter() - t0
    rows: dict[str, Any] = {}
    all_its = []
    for j, nm in enumerate(names):
        c0, t0 = time.process_time(), time.perf_counter()
        res = simulate_rallies(batches[nm], collisions=collisions)
        secs = time.perf_counter() - t0
        cpu = time.process_time() - c0
        its = np.array([c.iterations for r in res for c in r.collisions], dtype=float)
        statuses: dict[str, int] = {}
        for r in res:
            for c in r.collisions:
                statuses[c.status] = statuses.get(c.status, 0) + 1
        all_its.append(its)
        rows[nm] = {"seconds": secs, "rallies_per_s": n_starts / secs, "cpu_s": cpu,
                    "rallies_per_cpu_s": n_starts / cpu if cpu > 0 else float("nan"),
                    "total_collisions": int(its.size), "collisions_per_s": its.size / secs,
                    "completed_fraction": float(np.mean([r.ended == "completed"
                                                         for r in res])),
                    "statuses": statuses, "iterations": _iteration_stats(its, cap)}
        if progress is not None:
            tell(progress, "survival", (j + 1) / len(names))
    rates = {nm: rows[nm]["rallies_per_s"] for nm in names}
    slow, fast = min(rates, key=rates.get), max(rates, key=rates.get)
    cpu_rates = {nm: rows[nm]["rallies_per_cpu_s"] for nm in names}
    return {
        "distribution": "claims.random_initial_conditions: ball U(-0.5, 0.5) m, U(-0.1, 0.1) "
                        "m/step, paddles U(-0.5, 0.5) m at rest; same draws per scenario",
        "n_starts": int(n_starts), "collisions": int(collisions), "iteration_cap": cap,
        "warmup_s": warm, "scenarios": rows, "slowest": slow, "fastest": fast,
        "slowest_over_fastest": rates[slow] / rates[fast],
        "min_rallies_per_s": rates[slow],
        "slowest_over_fastest_cpu": min(cpu_rates.values()) / max(cpu_rates.values()),
        "min_rallies_per_cpu_s": min(cpu_rates.values()),
        "iterations": _iteration_stats(np.concatenate(all_its) if all_its else np.zeros(0),
                                       cap),
    }



def bench_large_horizons(horizons=(100, 300, 1000, 3000), repeats: int = 3,
                         repeat_cap_s: float = 1.0, families: list[str] | None = None,
                         progress: Progress | None = None) -> dict[str, Any]:
    """Time, iterations and status of :func:`solve_tracking` per (family, ``N``).

    Families of :func:`horizon_families`. Each family is solved once at its smallest ``N``
    first (warm-up, not timed); then at every ``N`` one timed call, and ``repeats - 1`` more
    when that call took at most ``repeat_cap_s`` (the median is reported). ``exponent`` is
    the least-squares slope of ``log t`` over ``log N`` per family.
    """
    _warm_compiled()
    fams = horizon_families()
    names = list(families) if families is not None else list(fams)
    hs = [int(n) for n in horizons]
    out: dict[str, Any] = {}
    total = len(names) * len(hs)
    done = 0
    for name in names:
        make, desc = fams[name]
        solve_tracking(make(min(hs)))  # warm-up
        rows = []
        for n in hs:
            task = make(n)
            ts, cs = [], []
            for j in range(max(repeats, 1)):
                c0, t0 = time.process_time(), time.perf_counter()
                res = solve_tracking(task)
                ts.append(time.perf_counter() - t0)
                cs.append(time.process_time() - c0)
                if j == 0 and ts[0] > repeat_cap_s:
                    break
            rows.append({"horizon": n, "seconds": _median(ts), "cpu_s": _median(cs),
                         "repeats": len(ts),
                         "iterations": int(res.iterations), "status": res.status.label,
                         "objective": float(res.objective), "z_N": _zero_input_miss(task)})
            done += 1
            if progress is not None:
                tell(progress, "large_horizons", min(done / total, 0.99))
        out[name] = {"description": desc, "rows": rows,
                     "exponent": _slope([r["horizon"] for r in rows],
                                        [r["seconds"] for r in rows]),
                     "max_s": max(r["seconds"] for r in rows),
                     "exponent_cpu": _slope([r["horizon"] for r in rows],
                                            [r["cpu_s"] for r in rows]),
                     "max_cpu_s": max(r["cpu_s"] for r in rows),
                     "n_not_converged": sum(r["status"] == "not_converged" for r in rows)}
    if progress is not None:
        tell(progress, "large_horizons", 1.0)
    exps = [f["exponent"] for f in out.values() if math.isfinite(f["exponent"])]
    exps_cpu = [f["exponent_cpu"] for f in out.values() if math.isfinite(f["exponent_cpu"])]
    return {"horizons": hs, "families": out,
            "max_s": max((f["max_s"] for f in out.values()), default=float("nan")),
            "max_cpu_s": max((f["max_cpu_s"] for f in out.values()), default=float("nan")),
            "max_exponent_cpu": max(exps_cpu) if exps_cpu else float("nan"),
            "max_exponent": max(exps) if exps else float("nan"),
            "n_not_converged": sum(f["n_not_converged"] for f in out.values())}

