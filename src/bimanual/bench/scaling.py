r"""The bench's throughput and growth sections: batch solves (``batch``,
``batch_attention``), time per solve over the horizon ``N`` (``horizon``) and rallies
(``rallies``)."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .._progress import Progress, tell
from ..attention import Coordination, TrackingTask, solve_many, solve_tracking
from ..results import Status
from .single import _bimanual, _ipopt_single, _median, _ref, _warm_compiled
from .tasks import _zero_input_miss, scaled_task

__all__ = ["bench_batch", "bench_horizon", "bench_rallies"]


def bench_batch(tasks: list[TrackingTask], n_check: int = 50, progress: Progress | None = None,
                coords: list[Coordination] | None = None,
                label: str = "batch") -> dict[str, Any]:
    """Throughput of :func:`solve_many` and agreement with single solves on ``n_check`` tasks.

    With ``coords`` the batch is of eq. (24) (``solve_many(tasks, coords)``) and the single
    solves are :func:`solve_attention`.
    """
    cs: list[Coordination | None] = list(coords) if coords is not None else [None] * len(tasks)
    many = (lambda ts, cc: solve_many(ts)) if coords is None else solve_many
    _warm_compiled()
    many(tasks[:min(100, len(tasks))], cs[:min(100, len(tasks))])  # warm-up (batched path)
    if progress is not None:
        tell(progress, label, 0.1)
    c0, t0 = time.process_time(), time.perf_counter()
    batch = many(tasks, cs)
    secs = time.perf_counter() - t0
    cpu = time.process_time() - c0
    if progress is not None:
        tell(progress, label, 0.8)
    idx = np.linspace(0, len(tasks) - 1, min(n_check, len(tasks))).astype(int)
    single_t, dobj, dq, same_status = [], 0.0, 0.0, True
    for i in idx:
        t1 = time.perf_counter()
        s = _bimanual(tasks[i], cs[i])
        single_t.append(time.perf_counter() - t1)
        b = batch[i]
        same_status &= s.status is b.status
        dobj = max(dobj, abs(s.objective - b.objective) / max(abs(s.objective), 1e-12))
        dq = max(dq, float(np.max(np.abs(np.asarray(s.attention) - np.asarray(b.attention)))))
    from ..attention.batch import CoordinationArrays, TaskArrays, solve_arrays

    work = solve_arrays(TaskArrays.from_tasks(tasks), None if coords is None else
                        CoordinationArrays.from_coordinations(cs))
    if progress is not None:
        tell(progress, label, 1.0)
    single = _median(single_t)
    return {
        "problem": "eq. (10)" if coords is None else "eq. (24) with Coordination",
        "n_tasks": len(tasks), "seconds": secs, "solves_per_s": len(tasks) / secs,
        "per_solve_s": secs / len(tasks), "cpu_s": cpu, "cpu_per_solve_s": cpu / len(tasks),
        "single_median_s": single, "speedup_vs_single": (len(tasks) / secs) * single,
        "n_optimal": int(sum(r.status is Status.OPTIMAL for r in batch)),
        "n_checked": len(idx), "check_same_status": bool(same_status),
        "check_max_rel_objective_diff": dobj, "check_max_abs_attention_diff": dq,
        "factorizations_median": float(np.median(work.factorizations)),
        "factorizations_p99": float(np.percentile(work.factorizations, 99)),
        "iterations_median": float(np.median(work.iterations)),
        "iterations_p99": float(np.percentile(work.iterations, 99)),
    }


# ---------------------------------------------------------------- horizon


def _slope(ns: list[int], ts: list[float]) -> float:
    pts = [(math.log(n), math.log(t)) for n, t in zip(ns, ts, strict=True) if t > 0]
    if len(pts) < 2:
        return float("nan")
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def bench_horizon(base: TrackingTask, horizons=(10, 30, 100, 300, 1000), repeats: int = 5,
                  ipopt_max_horizon: int = 100, repeat_cap_s: float = 2.0,
                  skip_above_s: float = 600.0, progress: Progress | None = None) -> dict[str, Any]:
    """Time per solve of :func:`scaled_task` ``(base, N)`` for each ``N``.

    The first call at each ``N`` is the warm-up (reported as ``first_call_s``); then
    ``repeats`` timed calls give the median, unless the first call took longer than
    ``repeat_cap_s`` — then one more timed call is made. An ``N`` whose time predicted from
    the growth so far exceeds ``skip_above_s`` is skipped (``skipped: true``). IPOPT-MX
    (single start, as in ``tracking``) runs for ``N <= ipopt_max_horizon``, its build timed
    separately.
    """
    ref = _ref()
    _warm_compiled()
    rows: list[dict[str, Any]] = []
    done_n: list[int] = []
    done_t: list[float] = []
    for j, n in enumerate(horizons):
        task = scaled_task(base, int(n))
        row: dict[str, Any] = {"horizon": int(n), "z_N": _zero_input_miss(task),
                               "needs_attention": abs(_zero_input_miss(task)) > task.margin}
        if done_t:
            slope = _slope(done_n, done_t) if len(done_t) >= 2 else 3.0
            slope = 3.0 if not math.isfinite(slope) else max(slope, 1.0)
            predicted = done_t[-1] * (n / done_n[-1]) ** slope
            row["predicted_s"] = predicted
            if predicted > skip_above_s:
                row["skipped"] = True
                rows.append(row)
                continue
        t0 = time.perf_counter()
        res = solve_tracking(task)
        first = time.perf_counter() - t0
        reps = repeats if first <= repeat_cap_s else 1
        ts = []
        for _ in range(reps):
            t0 = time.perf_counter()
            res = solve_tracking(task)
            ts.append(time.perf_counter() - t0)
        row.update({"skipped": False, "first_call_s": first, "repeats": reps,
                    "bimanual_s": _median(ts), "status": res.status.label,
                    "objective": float(res.objective), "iterations": int(res.iterations)})
        done_n.append(int(n))
        done_t.append(row["bimanual_s"])
        if n <= ipopt_max_horizon:
            t0 = time.perf_counter()
            ref.ipopt_solver(task.horizon, task.free_dims, False, "mx")
            row["ipopt_mx_build_s"] = time.perf_counter() - t0
            _ipopt_single(task, None, "mx")  # warm-up
            its = []
            for _ in range(reps):
                t0 = time.perf_counter()
                w = _ipopt_single(task, None, "mx")
                its.append(time.perf_counter() - t0)
            data = ref.ReferenceData(task)
            ok = bool(np.all(np.isfinite(w))) and data.feasible(w)
            row["ipopt_mx_s"] = _median(its)
            row["ipopt_mx_ratio_vs_bimanual"] = row["ipopt_mx_s"] / row["bimanual_s"]
            row["ipopt_mx_objective"] = data.objective(w) if ok else float("nan")
            row["rel_gap_bimanual_vs_ipopt"] = (
                (row["objective"] - row["ipopt_mx_objective"]) / row["ipopt_mx_objective"]
                if ok else float("nan"))
        rows.append(row)
        if progress is not None:
            tell(progress, "horizon", min((j + 1) / len(horizons), 0.99))
    if progress is not None:
        tell(progress, "horizon", 1.0)
    ipo = [(r["horizon"], r["ipopt_mx_s"]) for r in rows if "ipopt_mx_s" in r]
    return {
        "scaling": "same flight, step = 10/N of the N=10 step: ball velocity, paddle "
                   "velocity and damping per step scaled by 10/N; positions, margin and r "
                   "unchanged",
        "base_task": dict(base.__dict__), "rows": rows,
        "exponent_bimanual": _slope(done_n, done_t),
        "exponent_ipopt_mx": _slope([n for n, _ in ipo], [t for _, t in ipo]),
    }


# ---------------------------------------------------------------- rallies


def bench_rallies(n_rallies: int = 500, collisions: int = 40, seed: int = 0,
                  progress: Progress | None = None,
                  scenario: str = "weak-coordination") -> dict[str, Any]:
    """The 7 shipped scenarios x ``collisions``, and ``n_rallies`` random rallies (lockstep)
    of the shipped ``scenario`` (a coordinated one, so that most rallies run their course)."""
    from ..rally.scenarios import shipped_scenarios
    from ..rally.simulator import simulate_rallies
    from ..studies.claims import random_initial_conditions

    configs = shipped_scenarios()
    base = next(c for c in configs if c.name == scenario)
    batch_cfg = random_initial_conditions(base, np.random.default_rng(seed), n_rallies)
    # warm-up, excluded from the timings (reported as warmup_s): every compiled entry point,
    # then two collisions of every shipped scenario and of the random batch, so that each
    # path the timed runs take is compiled or loaded from cache
    t0 = time.perf_counter()
    _warm_compiled()  # every compiled entry point, including the rarely taken paths
    simulate_rallies(configs, collisions=2)
    simulate_rallies(batch_cfg, collisions=2)
    warmup = time.perf_counter() - t0

    def timed(cfgs: list, share: float) -> tuple[float, list, int]:
        """Seconds of ``simulate_rallies(cfgs)``, its rallies and the collisions they hold."""
        t0 = time.perf_counter()
        rallies = simulate_rallies(cfgs, collisions=collisions)
        seconds = time.perf_counter() - t0
        if progress is not None:
            tell(progress, "rallies", share)
        return seconds, rallies, sum(len(r.collisions) for r in rallies)

    t_shipped, shipped, n_coll = timed(configs, 0.2)
    t_batch, res, m_coll = timed(batch_cfg, 1.0)
    return {
        "warmup_s": warmup,
        "shipped": {"n_scenarios": len(configs), "collisions": collisions,
                    "seconds": t_shipped, "total_collisions": n_coll,
                    "collisions_per_s": n_coll / t_shipped,
                    "ended": {c.name: r.ended for c, r in zip(configs, shipped, strict=True)}},
        "random": {"scenario": base.name, "n_rallies": n_rallies, "collisions": collisions,
                   "seconds": t_batch, "rallies_per_s": n_rallies / t_batch,
                   "total_collisions": m_coll, "collisions_per_s": m_coll / t_batch,
                   "completed_fraction": float(np.mean([r.ended == "completed"
                                                        for r in res]))},
    }

