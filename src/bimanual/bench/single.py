r"""The bench's single solves (``tracking``, ``attention``): bimanual against CasADi+IPOPT
and SciPy SLSQP, task by task, interleaved over the methods in one process, so that the
ratios of median times are meaningful on a noisy machine."""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .._progress import Progress, tell
from ..attention import Coordination, TrackingTask, solve_attention, solve_tracking
from ..results import Status

__all__ = ["bench_single", "REFERENCES", "GAP_TOL", "SAME_OPTIMUM_TOL"]

GAP_TOL = 1e-6  # relative objective gap above which a method counts as "worse than best"
IPOPT_START = ("single start from the 1-D closed form (the reference's first start: "
               "q_p[N] = gamma max(|z_N|/eps - 1, 0), other entries 0, q_v[N] = 0)")


def _ref():
    from . import reference  # CasADi is imported lazily by reference.ipopt_solver

    return reference


def _warm_compiled() -> dict[str, Any]:
    """Compile (or load from the cache) every compiled entry point
    (:func:`bimanual.attention.solver.compile_now`), so that no timing includes it and no
    timed solve runs as Python (``backend="auto"`` solves small work as Python while an
    entry point is not compiled). Returns ``compile_s`` (its wall time) and
    ``was_cached`` (every entry point already built or in numba's on-disk cache)."""
    from ..attention.solver import compile_now, compiled_ready

    cached = compiled_ready()
    return {"compile_s": compile_now(), "was_cached": bool(cached)}




def _bimanual(task: TrackingTask, coord: Coordination | None):
    return solve_tracking(task) if coord is None else solve_attention(task, coord)


def _bimanual_w(res, coord: Coordination | None) -> np.ndarray:
    """The result in the reference's variables ``w = (q_p free entries[, q_v[N]])``."""
    k = int(res.attention_dims)
    w = np.asarray(res.attention, dtype=float)[-k:]
    return np.append(w, res.velocity_attention) if coord is not None else w


def _ipopt_single(task: TrackingTask, coord: Coordination | None, formulation: str):
    """IPOPT from one start (the reference's first one), on the reference's cached NLP.

    :func:`bimanual.bench.reference.ipopt_solve` always runs all its starts; this wraps its
    pieces to time a single IPOPT call.
    """
    ref = _ref()
    data = ref.ReferenceData(task, coord)
    solver = ref.ipopt_solver(data.horizon, data.free_dims, data.coordinated, formulation)
    sc, m = data.scale, data.m
    ub = data.upper / sc if math.isfinite(data.upper) else math.inf
    lbx = [0.0] * m + ([0.0] if data.coordinated else [])
    ubx = [ub] * m + ([math.inf] if data.coordinated else [])
    lbg = [-data.eps] + ([0.0, 0.0] if data.coordinated else [])
    ubg = [data.eps] + ([math.inf, math.inf] if data.coordinated else [])
    w0 = data.starts(0)[0]
    x0 = list(w0 / sc) + ([data.slack_start(w0) / sc] if data.coordinated else [])
    try:
        sol = solver(x0=x0, p=data.param_vector(), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        w = np.asarray(sol["x"], dtype=float).ravel()[:m] * sc
    except RuntimeError:
        w = np.full(m, np.nan)
    return w


def _ref_1d(t: TrackingTask, c: Coordination | None, solver: str) -> np.ndarray:
    ref = _ref()
    if solver == "slsqp":
        return ref.slsqp_1d_solve(t, c)["w"]
    return ref.ipopt_1d_solve(t, c, formulation=solver)["w"]


def _methods() -> dict[str, Callable]:
    """name -> f(task, coord) returning the reference-space ``w`` (or a bimanual result)."""
    ref = _ref()

    def ms(task, coord, **kw):
        return ref.ipopt_solve(task, coord, **kw)["w"]

    return {
        "bimanual": _bimanual,
        "ipopt-mx": lambda t, c: _ipopt_single(t, c, "mx"),
        "ipopt-sx": lambda t, c: _ipopt_single(t, c, "sx"),
        "ipopt-mx-multistart": lambda t, c: ms(t, c, formulation="mx"),
        "slsqp-multistart": lambda t, c: ref.slsqp_solve(t, c)["w"],
        "slsqp-1d": lambda t, c: _ref_1d(t, c, "slsqp"),
        "ipopt-mx-1d": lambda t, c: _ref_1d(t, c, "mx"),
        "ipopt-sx-1d": lambda t, c: _ref_1d(t, c, "sx"),
    }


ONE_D = ("single start at the 1-D closed form (q_p[N] = gamma (|z_N|/eps - 1), earlier free "
         "entries 1% of it, q_v[N] from the 1-D coordination term), one side of |E| <= eps "
         "(s E <= eps, s = sign(E(start)) if the start violates it, else sign(z_N)); the "
         "other side once more only if that answer is infeasible")
_DESCRIPTIONS = {
    "bimanual": "bimanual.attention.solve_tracking / solve_attention (public API, current "
                "fast path)",
    "ipopt-mx": f"CasADi MX + IPOPT (exact Hessian, linear-solve node), {IPOPT_START}",
    "ipopt-sx": f"CasADi SX expanded + IPOPT, {IPOPT_START}",
    "ipopt-mx-multistart": "bimanual.bench.reference.ipopt_solve(formulation='mx') as shipped: "
                           "all its starts (n_random=2), best feasible",
    "slsqp-multistart": "bimanual.bench.reference.slsqp_solve as shipped: SciPy SLSQP with the "
                        "analytic gradient, all its starts (n_random=2), best feasible",
    "slsqp-1d": "bimanual.bench.reference.slsqp_1d_solve: SciPy SLSQP with the analytic gradient, "
                + ONE_D,
    "ipopt-mx-1d": "bimanual.bench.reference.ipopt_1d_solve(formulation='mx'): CasADi MX + IPOPT, "
                   + ONE_D,
    "ipopt-sx-1d": "bimanual.bench.reference.ipopt_1d_solve(formulation='sx'): CasADi SX + IPOPT, "
                   + ONE_D,
}
#: Every method but bimanual.
REFERENCES = tuple(k for k in _DESCRIPTIONS if k != "bimanual")
SAME_OPTIMUM_TOL = 1e-6  # relative |J_ref - J_bimanual| above which a task counts as "differs"


def _median(xs: list[float]) -> float:
    return float(statistics.median(xs)) if xs else float("nan")


def bench_single(tasks: list[TrackingTask], coords: list[Coordination] | None = None,
                 progress: Progress | None = None, label: str = "tracking") -> dict[str, Any]:
    """Time one solve per task for every method, interleaved; objective gaps to the best.

    Times include building the problem from the task (bimanual's assembly, the reference's
    :class:`ReferenceData`), but not the one-off IPOPT build, which is timed separately.
    """
    ref = _ref()
    cs: list[Coordination | None] = list(coords) if coords is not None else [None] * len(tasks)
    methods = _methods()
    coordinated = coords is not None
    # one-off costs, excluded from the timings: compiling (or loading) the solver, the
    # first bimanual call and the IPOPT builds
    warm: dict[str, Any] = {f"bimanual_{k}": v for k, v in _warm_compiled().items()}
    t0 = time.perf_counter()
    _bimanual(tasks[0], cs[0])
    warm["bimanual_first_call_s"] = time.perf_counter() - t0
    n0, k0 = tasks[0].horizon, tasks[0].free_dims
    for form in ("mx", "sx"):
        cached = (n0, k0, coordinated, form) in ref._SOLVERS
        t0 = time.perf_counter()
        ref.ipopt_solver(n0, k0, coordinated, form)
        warm[f"ipopt_{form}_build_s"] = time.perf_counter() - t0
        warm[f"ipopt_{form}_was_cached"] = cached
    for f in methods.values():  # warm-up call of every method
        f(tasks[0], cs[0])
    times: dict[str, list[float]] = {name: [] for name in methods}
    cpu: dict[str, list[float]] = {name: [] for name in methods}
    objs: dict[str, list[float]] = {name: [] for name in methods}
    feas: dict[str, list[bool]] = {name: [] for name in methods}
    for i, (task, coord) in enumerate(zip(tasks, cs, strict=True)):
        data = ref.ReferenceData(task, coord)
        for name, f in methods.items():
            c0, t0 = time.process_time(), time.perf_counter()
            out = f(task, coord)
            times[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
            if name == "bimanual":
                w = _bimanual_w(out, coord)
                ok = out.status is Status.OPTIMAL and data.feasible(w)
                obj = float(out.objective)
            else:
                w = np.clip(np.asarray(out, dtype=float), 0.0, data.upper)
                ok = bool(np.all(np.isfinite(w))) and data.feasible(w)
                obj = data.objective(w) if ok else float("nan")
            objs[name].append(obj)
            feas[name].append(bool(ok))
        if progress is not None:
            tell(progress, label, (i + 1) / len(tasks))
    n = len(tasks)
    best = []
    for i in range(n):
        vals = [objs[m][i] for m in methods if feas[m][i]]
        best.append(min(vals) if vals else float("nan"))
    med_b = _median(times["bimanual"])
    cpu_b = _median(cpu["bimanual"])
    rows: dict[str, Any] = {}
    for name in methods:
        gaps = [(objs[name][i] - best[i]) / max(abs(best[i]), 1e-12)
                for i in range(n) if feas[name][i] and math.isfinite(best[i])]
        gaps = [max(g, 0.0) for g in gaps]
        # the same optimum as bimanual? (both feasible)
        diffs = [abs(objs[name][i] - objs["bimanual"][i]) / max(abs(objs["bimanual"][i]), 1e-12)
                 for i in range(n) if feas[name][i] and feas["bimanual"][i]]
        rows[name] = {
            "description": _DESCRIPTIONS[name],
            "median_s": _median(times[name]), "min_s": float(min(times[name])),
            "mean_s": float(np.mean(times[name])),
            "ratio_vs_bimanual": _median(times[name]) / med_b,
            "cpu_median_s": _median(cpu[name]),
            "cpu_ratio_vs_bimanual": _median(cpu[name]) / cpu_b if cpu_b > 0 else float("nan"),
            "max_rel_gap": float(max(gaps)) if gaps else float("nan"),
            "n_feasible": int(sum(feas[name])),
            "n_worse_than_best": int(sum(g > GAP_TOL for g in gaps)),
            "max_rel_diff_vs_bimanual": float(max(diffs)) if diffs else float("nan"),
            "n_differs_from_bimanual": int(sum(d > SAME_OPTIMUM_TOL for d in diffs))
            + (n - len(diffs)),
        }
    return {
        "problem": "eq. (24) with Coordination" if coordinated else "eq. (10)",
        "horizon": int(tasks[0].horizon), "n_tasks": n, "ipopt_start": IPOPT_START,
        "one_d_start": ONE_D, "warmup": warm, "methods": rows,
        "bimanual_worse_than_best": rows["bimanual"]["n_worse_than_best"]
        + (n - rows["bimanual"]["n_feasible"]),
        "n_no_feasible_method": int(sum(not math.isfinite(b) for b in best)),
        "fastest_reference": _fastest_reference(rows, n),
    }


def _fastest_reference(rows: dict[str, Any], n: int) -> dict[str, Any]:
    """The reference with the smallest median time among those that are feasible on every
    task and agree with bimanual's optimum on every task (``n_differs_from_bimanual == 0``);
    also the fastest of all references regardless (``fastest_any``)."""
    refs = [m for m in REFERENCES if m in rows]
    good = [m for m in refs if rows[m]["n_feasible"] == n
            and rows[m]["n_differs_from_bimanual"] == 0]
    pick = min(good or refs, key=lambda m: rows[m]["median_s"])
    anyf = min(refs, key=lambda m: rows[m]["median_s"])
    return {"name": pick, "median_s": rows[pick]["median_s"],
            "bimanual_ratio": rows[pick]["ratio_vs_bimanual"],
            "cpu_median_s": rows[pick]["cpu_median_s"],
            "bimanual_cpu_ratio": rows[pick]["cpu_ratio_vs_bimanual"],
            "all_tasks_same_optimum": bool(good) and pick in good,
            "fastest_any": anyf, "fastest_any_median_s": rows[anyf]["median_s"]}
