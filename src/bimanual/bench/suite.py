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

The sections live in :mod:`~bimanual.bench.single` (``tracking``, ``attention``),
:mod:`~bimanual.bench.scaling` (``batch``, ``batch_attention``, ``horizon``, ``rallies``) and
:mod:`~bimanual.bench.hard` (``survival``, ``large_horizons``), their task sets in
:mod:`~bimanual.bench.tasks`; every name of ``__all__`` is imported from here.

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

import datetime as _dt
import math
import os
import platform
import time
from typing import Any

import numpy as np

from .._progress import Progress
from .hard import bench_large_horizons, bench_survival
from .scaling import bench_batch, bench_horizon, bench_rallies
from .single import GAP_TOL as GAP_TOL
from .single import IPOPT_START as IPOPT_START
from .single import ONE_D as ONE_D
from .single import REFERENCES as REFERENCES
from .single import SAME_OPTIMUM_TOL as SAME_OPTIMUM_TOL
from .single import _warm_compiled, bench_single
from .tasks import REFINED_FLIGHTS as REFINED_FLIGHTS
from .tasks import example_task, horizon_families, random_coordinations, random_tasks, scaled_task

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
