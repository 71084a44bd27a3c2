r"""Benchmarks of the upper-layer solver (paper §IV) against the reference solvers, in one run.

Every timing here is taken in the same process and, within one section, interleaved task by
task over the methods, so that the *ratios* ``reference / bimanual`` are meaningful even on
a noisy machine (absolute times are not: they change from run to run).

Sections of :func:`run_benchmarks` (keys of the returned dict):

* ``tracking`` — one solve of eq. (10) per random task: :func:`bimanual.attention.solve_tracking`
  against CasADi+IPOPT (``mx`` and ``sx``, single start from the 1-D closed form), IPOPT-MX
  with the reference's own multi-start, SciPy SLSQP with its multi-start, and the
  single-start references of :func:`bimanual.bench.reference.slsqp_1d_solve` and
  :func:`~bimanual.bench.reference.ipopt_1d_solve` (1-D start with spread, one side of
  ``|E| <= ε``). ``fastest_reference`` names the fastest reference that is feasible and finds
  bimanual's optimum on every task, and bimanual's ratio against it.
* ``attention`` — the same for eq. (24) with a random :class:`Coordination`
  (:func:`bimanual.attention.solve_attention`).
* ``batch`` / ``batch_attention`` — throughput of :func:`bimanual.attention.solve_many` on
  eq. (10) / eq. (24) and agreement with single solves on a subset.
* ``horizon`` — time per solve for finer discretisations ``N`` of the same flight, and the
  fitted growth exponent ``d log t / d log N``.
* ``rallies`` — the shipped scenarios (§V-C) and a batch of random rallies.
* ``cli_batch`` — ``bimanual track FILE.jsonl --json`` end to end beside the in-process
  batch API on the same tasks (:func:`bimanual.bench.batch_io.bench_cli_batch`).
* ``survival`` — rallies/s per shipped scenario on the survival study's random initial
  conditions, and the distribution of solver iterations over their collisions.
* ``large_horizons`` — ``N = 100 … 3000`` on several task families
  (:func:`horizon_families`): time, iterations, status, growth exponent per family.
* ``env_rate`` — steps/s of a vector of 64 ``bimanual/Pong-v0`` environments in each action
  mode, with and without the batched two-layer policy (:mod:`bimanual.bench.env_rate`).
* ``juggling`` — a plan's solve time against the number of balls ``K`` (growth exponent),
  the ``juggle-3`` rally, the plans' gap to multi-start IPOPT (:mod:`bimanual.bench.juggling`).
* ``targets`` — the performance targets (:data:`TARGETS`) evaluated on the sections run.

Task distribution (seeded): ``N = 10``, ``δ ~ U(0.2, 4)``, paddle position ``~ N(0, 0.5)``,
paddle velocity ``~ N(0, 0.2)``, ball position ``~ N(0, 0.5)``, ball velocity
``~ N(0, 0.1)``, ``ε = 0.03``, ``r = 1``, full horizon; only tasks that need attention,
``|z_N| > ε`` (``z_N`` the zero-input miss distance). Coordinations: opposing damping
``~ U(0.2, 4)``, ``r_L = 1``, position ``~ N(0, 0.5)``, ``ε_c = 0.03``, centering 1.

Objective gaps are relative to the best *feasible* objective of all methods on the task,
``(J_m - J_best) / J_best``; feasibility of every method (bimanual included) is judged by
the reference's own check :meth:`bimanual.bench.reference.ReferenceData.feasible`.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import os
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .._progress import Progress, tell
from ..attention import (
    Coordination,
    TrackingTask,
    solve_attention,
    solve_many,
    solve_tracking,
)
from ..results import Status
from .tasks import _zero_input_miss, random_coordinations, random_tasks

__all__ = [
    "run_benchmarks",
    "random_tasks",
    "random_coordinations",
    "scaled_task",
    "machine_info",
    "bench_single",
    "bench_batch",
    "bench_horizon",
    "bench_rallies",
    "bench_survival",
    "bench_large_horizons",
    "horizon_families",
    "example_task",
    "targets",
    "QUICK",
    "FULL",
    "SECTIONS",
    "TARGETS",
]


#: Sizes of the full run.
FULL: dict[str, Any] = {"n_tasks": 100, "n_batch": 20_000, "n_check": 50,
                        "horizons": (10, 30, 100, 300, 1000), "horizon_repeats": 5,
                        "n_rallies": 500, "collisions": 40,
                        "n_batch_attention": 10_000, "n_survival": 300,
                        "survival_collisions": 40,
                        "large_horizons": (100, 300, 1000, 3000), "large_repeats": 3,
                        "n_cli": 50_000}
#: The largest size ``bimanual bench`` accepts for each section (``--tasks``, ``--batch``,
#: ``--rallies``, ``--survival``, ``--cli-tasks``), as a multiple of :data:`FULL`'s: the
#: tasks and rallies are built in memory first (``--batch 10**12`` would hold 10¹² task
#: objects) and ``--tasks`` are also solved by multi-start IPOPT and SLSQP.
SIZE_FACTOR = 50
#: Sizes of ``quick=True``.
QUICK: dict[str, Any] = {"n_tasks": 30, "n_batch": 2_000, "n_check": 20,
                         "horizons": (10, 30, 100), "horizon_repeats": 3,
                         "n_rallies": 50, "collisions": 40,
                         "n_batch_attention": 1_000, "n_survival": 30,
                         "survival_collisions": 40,
                         "large_horizons": (100, 300), "large_repeats": 2, "n_cli": 5_000}
#: Every section of :func:`run_benchmarks`, in run order.
SECTIONS = ("tracking", "attention", "batch", "batch_attention", "horizon", "rallies",
            "survival", "large_horizons", "cli_batch", "env_rate", "juggling")

GAP_TOL = 1e-6  # relative objective gap above which a method counts as "worse than best"
IPOPT_START = ("single start from the 1-D closed form (the reference's first start: "
               "q_p[N] = gamma max(|z_N|/eps - 1, 0), other entries 0, q_v[N] = 0)")


def _ref():
    from . import reference  # CasADi is imported lazily by reference.ipopt_solver

    return reference


# ---------------------------------------------------------------- task sets


def scaled_task(task: TrackingTask, horizon: int) -> TrackingTask:
    r"""The flight of ``task`` (given at ``N = 10``) discretised with ``horizon`` steps.

    One step lasts ``10/N`` of the original step, so every per-step rate is scaled by
    ``s = 10/N``: ball velocity, paddle velocity and damping (``δ`` is per step). Positions,
    the margin ``ε`` and ``r`` are unchanged. The flight lasts ``N`` steps of ``10/N``
    (``t = 1`` is one step after the last collision), i.e. the same duration; the initial
    states at ``t = 1`` are kept, so the ball at the collision differs by less than one
    original step of its motion. ``r`` is not rescaled: the LQ trade-off of eq. (9) is per
    step, so this is the same *flight*, not exactly the same optimisation (the optimal
    attention changes with ``N``).
    """
    s = 10.0 / horizon
    return TrackingTask(horizon=horizon, damping=task.damping * s,
                        control_penalty=task.control_penalty, margin=task.margin,
                        paddle_position=task.paddle_position,
                        paddle_velocity=task.paddle_velocity * s,
                        ball_position=task.ball_position, ball_velocity=task.ball_velocity * s)


def machine_info() -> dict[str, Any]:
    """CPU count, Python, NumPy, SciPy and CasADi versions, platform."""
    import scipy

    from .._version import __version__

    info: dict[str, Any] = {
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "cpu_count": os.cpu_count(), "machine": platform.machine(),
        "platform": platform.platform(), "python": platform.python_version(),
        "numpy": np.__version__, "scipy": scipy.__version__, "bimanual": __version__,
    }
    # thread settings of the BLAS / OpenMP / numba pools (unset: the library's default) and
    # the host's load: on a shared 2-core host an oversubscribed BLAS pool slows the small
    # LAPACK calls of SciPy's optimisers (SLSQP) many times over
    info["thread_env"] = {k: os.environ.get(k) for k in (
        "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}
    try:
        info["load_average"] = [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover - not available
        info["load_average"] = None
    try:
        import casadi

        info["casadi"] = casadi.__version__
    except ImportError:  # pragma: no cover - depends on the environment
        info["casadi"] = None
    try:
        import subprocess

        here = os.path.dirname(os.path.abspath(__file__))
        head = subprocess.run(["git", "-C", here, "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, timeout=10)
        info["git_commit"] = head.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):  # pragma: no cover - no git
        info["git_commit"] = None
    try:
        with open("/proc/cpuinfo") as fh:
            models = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        info["cpu_model"] = models[0] if models else platform.processor()
    except OSError:  # pragma: no cover - non-Linux
        info["cpu_model"] = platform.processor()
    return info


# ---------------------------------------------------------------- the methods of one solve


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


# ---------------------------------------------------------------- batch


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


# ---------------------------------------------------------------- hard distributions

#: Performance targets, checked by :func:`targets`: how much faster than the fastest
#: reference a single solve and a batch solve must be, how fast and how evenly the survival
#: rallies must run, and how long and how steeply large horizons may take.
TARGETS: dict[str, float] = {
    "tracking_single_vs_fastest_reference": 25.0,  # >=: solve_tracking vs the fastest reference
    "full_single_vs_fastest_reference": 15.0,  # >=: solve_attention vs the fastest reference
    "tracking_batch_solves_per_s": 60_000.0,  # >=: solve_many, eq. (10), N = 10, 2 cores
    "full_batch_solves_per_s": 25_000.0,  # >=: solve_many, eq. (24)
    "factorizations_median": 30.0,  # <=: per task, eq. (10) batch, N = 10
    "cli_tasks_per_s": 20_000.0,  # >=: bimanual track on 50,000 tasks, start-up included
    "survival_slowest_over_fastest": 0.6,  # >=: slowest / fastest scenario, rallies/s
    "survival_min_rallies_per_s": 1200.0,  # >=: every scenario (40 collisions)
    "survival_iterations_p99": 20.0,  # <=
    "large_horizon_max_s": 0.15,  # <=: every (family, N)
    "large_horizon_exponent": 1.2,  # <=: growth exponent of time over N, every family
    "juggling_rally_k3_s": 0.2,  # <=: the juggle-3 rally, 40 hits, compiled
}


def _warm_compiled() -> dict[str, Any]:
    """Compile (or load from the cache) every compiled entry point
    (:func:`bimanual.attention.solver.compile_now`), so that no timing includes it and no
    timed solve runs as Python (``backend="auto"`` solves small work as Python while an
    entry point is not compiled). Returns ``compile_s`` (its wall time) and
    ``was_cached`` (every entry point already built or in numba's on-disk cache)."""
    from ..attention.solver import compile_now, compiled_ready

    cached = compiled_ready()
    return {"compile_s": compile_now(), "was_cached": bool(cached)}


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


def example_task() -> TrackingTask:
    """The shipped example task ``bimanual/examples/task.json`` (the ``bimanual track`` demo)."""
    from importlib import resources

    from ..io.taskio import parse_task_text

    text = resources.files("bimanual").joinpath("examples", "task.json").read_text("utf-8")
    return parse_task_text(text, "examples/task.json")


def _flight(paddle_position: float, paddle_velocity: float, ball_position: float,
            ball_velocity: float, damping: float = 1.0) -> TrackingTask:
    return TrackingTask(horizon=10, damping=damping, control_penalty=1.0, margin=0.03,
                        paddle_position=paddle_position, paddle_velocity=paddle_velocity,
                        ball_position=ball_position, ball_velocity=ball_velocity)


#: The 10-step flights refined by :func:`scaled_task` in :func:`horizon_families`.
REFINED_FLIGHTS: dict[str, tuple[TrackingTask, str]] = {
    "refined-toward": (_flight(0.0, 0.0, 0.6, -0.04, 0.5),
                       "ball at 0.6 m moving toward the paddle at 0 (-0.04 m per N=10 step, "
                       "damping 0.5), ends 0.24 m above it"),
    "refined-away": (_flight(0.2, 0.0, 0.0, -0.04, 1.0),
                     "ball at 0 moving away from the paddle at 0.2 m (-0.04 m per N=10 step), "
                     "ends 0.56 m below it"),
    "wrong-way": (_flight(0.0, -0.1, 0.3, 0.02, 2.0),
                  "paddle already moving the wrong way (-0.1 m per N=10 step, damping 2) while "
                  "the ball at 0.3 m rises (+0.02 m per N=10 step)"),
}


def horizon_families() -> dict[str, tuple[Callable[[int], TrackingTask], str]]:
    """Task families over the horizon ``N``: name -> (``N`` -> task, description).

    * ``example-horizon``: the shipped example task with ``horizon = N`` (a longer flight: the
      ball keeps its per-step velocity for ``N`` steps);
    * ``example-refined``: the example's 10-step flight refined to ``N`` steps
      (:func:`scaled_task`: per-step rates scaled by ``10/N``, the same physical flight);
    * the flights of :data:`REFINED_FLIGHTS` refined the same way.
    """
    ex = example_task()
    fams: dict[str, tuple[Callable[[int], TrackingTask], str]] = {
        "example-horizon": (lambda n: dataclasses.replace(ex, horizon=int(n)),
                            "examples/task.json with horizon N (per-step rates unchanged)"),
        "example-refined": (lambda n: scaled_task(ex, int(n)),
                            "examples/task.json's 10-step flight refined to N steps (ball at "
                            "0.3 m moving away from the paddle at 0)"),
    }
    for name, (base, desc) in REFINED_FLIGHTS.items():
        fams[name] = ((lambda b: (lambda n: scaled_task(b, int(n))))(base),
                      f"{desc}; refined to N steps")
    return fams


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


def targets(res: dict[str, Any]) -> dict[str, Any]:
    """The performance targets (:data:`TARGETS`) against one run: ``{name: {value, target, met}}``
    for every target whose section was run."""
    out: dict[str, Any] = {}

    def put(name: str, value: float, at_least: bool, cpu: float | None = None) -> None:
        t = TARGETS[name]
        out[name] = {"value": float(value), "target": t,
                     "met": bool(value >= t if at_least else value <= t)}
        if cpu is not None:  # the same from process CPU times (robust to a busy host)
            out[name]["value_cpu"] = float(cpu)
            out[name]["met_cpu"] = bool(cpu >= t if at_least else cpu <= t)

    for key, label in (("tracking", "tracking"), ("attention", "full")):
        if key in res:
            fr = res[key]["fastest_reference"]
            put(f"{label}_single_vs_fastest_reference", fr["bimanual_ratio"], True,
                fr["bimanual_cpu_ratio"])
    for key, label in (("batch", "tracking"), ("batch_attention", "full")):
        if key in res:
            b = res[key]
            put(f"{label}_batch_solves_per_s", b["solves_per_s"], True,
                b["n_tasks"] / b["cpu_s"] if b["cpu_s"] > 0 else math.inf)
    if "batch" in res and "factorizations_median" in res["batch"]:
        put("factorizations_median", res["batch"]["factorizations_median"], False)
    if "cli_batch" in res:
        put("cli_tasks_per_s", res["cli_batch"]["cli_tasks_per_s"], True)
    if "survival" in res:
        sv = res["survival"]
        put("survival_slowest_over_fastest", sv["slowest_over_fastest"], True,
            sv["slowest_over_fastest_cpu"])
        put("survival_min_rallies_per_s", sv["min_rallies_per_s"], True,
            sv["min_rallies_per_cpu_s"])
        put("survival_iterations_p99", sv["iterations"]["p99"], False)
        out["survival_none_at_iteration_cap"] = {
            "value": sv["iterations"]["n_at_cap"], "target": 0,
            "met": sv["iterations"]["n_at_cap"] == 0}
    if "large_horizons" in res:
        lh = res["large_horizons"]
        put("large_horizon_max_s", lh["max_s"], False, lh["max_cpu_s"])
        put("large_horizon_exponent", lh["max_exponent"], False, lh["max_exponent_cpu"])
        out["large_horizon_never_not_converged"] = {
            "value": lh["n_not_converged"], "target": 0, "met": lh["n_not_converged"] == 0}
    if "juggling" in res:
        put("juggling_rally_k3_s", res["juggling"]["rally"]["median_s"], False)
    return out


# ---------------------------------------------------------------- everything


def run_benchmarks(quick: bool = False, seed: int = 0, progress: Progress | None = None, *,
                   n_tasks: int | None = None, n_batch: int | None = None,
                   n_check: int | None = None, horizons=None,
                   horizon_repeats: int | None = None, ipopt_max_horizon: int = 100,
                   n_rallies: int | None = None, collisions: int | None = None,
                   n_cli: int | None = None,
                   n_batch_attention: int | None = None, n_survival: int | None = None,
                   survival_collisions: int | None = None, large_horizons=None,
                   large_repeats: int | None = None, sections=SECTIONS,
                   ) -> dict[str, Any]:
    """Run every benchmark in one process and return a JSON-serialisable dict.

    Parameters
    ----------
    quick : bool
        Use the sizes of :data:`QUICK` instead of :data:`FULL`.
    seed : int
        Seed of the task sets (one ``np.random.default_rng(seed)`` per section).
    progress : callable, optional
        ``progress(done, total, stage)`` after each step (:mod:`bimanual._progress`): each
        section in thousandths (``total`` = :data:`bimanual._progress.PARTS`), ``stage`` the
        section's name.
    n_tasks, n_batch, n_check, horizons, horizon_repeats, n_rallies, collisions
        Override one size of the chosen preset (for tests and small runs).
    n_batch_attention, n_survival, survival_collisions, large_horizons, large_repeats
        The same for the sections ``batch_attention``, ``survival`` and ``large_horizons``.
    ipopt_max_horizon : int
        Largest ``N`` at which IPOPT-MX is timed in the horizon section.
    sections : sequence of str
        Subset of :data:`SECTIONS` to run.

    Returns
    -------
    dict
        ``meta`` (machine, sizes, seed, wall time), one entry per section and ``targets``
        (:func:`targets`); see the module docstring and ``benchmarks/README.md``. Ratios are
        ``reference / bimanual`` of median times from the same run (``> 1``: bimanual is
        faster).
    """
    cfg = dict(QUICK if quick else FULL)
    for key, val in (("n_tasks", n_tasks), ("n_batch", n_batch), ("n_check", n_check),
                     ("horizons", horizons), ("horizon_repeats", horizon_repeats),
                     ("n_rallies", n_rallies), ("collisions", collisions),
                     ("n_batch_attention", n_batch_attention), ("n_survival", n_survival),
                     ("survival_collisions", survival_collisions),
                     ("large_horizons", large_horizons), ("large_repeats", large_repeats),
                     ("n_cli", n_cli)):
        if val is not None:
            cfg[key] = val
    cfg["horizons"] = [int(n) for n in cfg["horizons"]]
    cfg["large_horizons"] = [int(n) for n in cfg["large_horizons"]]
    cfg["ipopt_max_horizon"] = int(ipopt_max_horizon)
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        raise ValueError(f"sections must be among {', '.join(SECTIONS)}; got "
                         f"{sorted(unknown)}")
    wall = time.perf_counter()
    out: dict[str, Any] = {"meta": {**machine_info(), "quick": bool(quick), "seed": int(seed),
                                    "sizes": cfg}}
    # the one-time compilation (or cache load) first, timed on its own: every section then
    # times the compiled solver, also on a first run from an empty cache
    out["meta"]["solver_compile"] = _warm_compiled()
    base_tasks = random_tasks(np.random.default_rng(seed), cfg["n_tasks"])
    if "tracking" in sections:
        out["tracking"] = bench_single(base_tasks, None, progress, "tracking")
    if "attention" in sections:
        rng = np.random.default_rng([seed, 1])
        out["attention"] = bench_single(random_tasks(rng, cfg["n_tasks"]),
                                        random_coordinations(rng, cfg["n_tasks"]), progress,
                                        "attention")
    if "batch" in sections:
        out["batch"] = bench_batch(random_tasks(np.random.default_rng([seed, 2]),
                                                cfg["n_batch"]), cfg["n_check"], progress)
    if "batch_attention" in sections:
        rng = np.random.default_rng([seed, 3])
        nb = cfg["n_batch_attention"]
        out["batch_attention"] = bench_batch(random_tasks(rng, nb), cfg["n_check"], progress,
                                             random_coordinations(rng, nb), "batch_attention")
    if "horizon" in sections:
        out["horizon"] = bench_horizon(base_tasks[0], cfg["horizons"], cfg["horizon_repeats"],
                                       ipopt_max_horizon, progress=progress)
    if "rallies" in sections:
        out["rallies"] = bench_rallies(cfg["n_rallies"], cfg["collisions"], seed, progress)
    if "survival" in sections:
        out["survival"] = bench_survival(cfg["n_survival"], cfg["survival_collisions"], seed,
                                         progress)
    if "large_horizons" in sections:
        out["large_horizons"] = bench_large_horizons(cfg["large_horizons"],
                                                     cfg["large_repeats"], progress=progress)
    if "cli_batch" in sections:
        from .batch_io import bench_cli_batch

        out["cli_batch"] = bench_cli_batch(cfg["n_cli"], seed, progress)
    if "env_rate" in sections:  # the Gymnasium environment as a vector of 64 copies
        from .env_rate import bench_env_rate

        out["env_rate"] = bench_env_rate(quick, seed, progress=progress)
    if "juggling" in sections:  # plans of several balls (docs/juggling.md)
        from .juggling import bench_juggling

        out["juggling"] = bench_juggling(quick, seed, progress=progress)
    out["targets"] = targets(out)
    out["meta"]["wall_s"] = time.perf_counter() - wall
    try:
        out["meta"]["load_average_end"] = [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover - not available
        out["meta"]["load_average_end"] = None
    return out
