"""Compare the attention solver of another commit with this tree's, in one process.

    python benchmarks/compare_commits.py REV [--tasks 100000] [--reps 3] [--seed 0]
                                             [--out compare.json] [--gc-ab]
                                             [--barrier primal-dual]
                                             [--no-coordination-starts]

Both versions are called only through the public batch API
(``bimanual.attention.batch.TaskArrays``, ``CoordinationArrays``, ``solve_arrays``), so the
comparison works across rewrites of the solver internals. The package of ``REV`` is
extracted with ``git archive REV src/bimanual`` into the system's temporary directory
(``bimanual-compare-commits/<sha>/``) and imported under its own name ``bimanual_<sha>``:
its numba cache lives beside those files and never touches the package's own (the archived
files keep the commit's time as their modification time, so numba's cache stays valid from
one run to the next). The first run for a commit compiles its solver, a few minutes.

**Task sets** (seeded; ``--tasks`` in total, default 100,000, split in fixed shares):

* ``random-*``: the bench's random tasks (:func:`bimanual.bench.suite.random_tasks`, ``N = 10``)
  as eq. (10) (``tracking``) and eq. (24) (``full``, with
  :func:`bimanual.bench.suite.random_coordinations`); full horizon, last-4 with
  ``max_attention = 1e4``, and last-4 with a loose coordination margin 0.1 and random
  centering;
* ``rally-*``: the tasks the rally simulator passes to ``solve_arrays`` (captured at that
  call) in lockstep rallies of 40 collisions of every shipped scenario, from the survival
  study's random initial conditions (:func:`bimanual.studies.claims.random_initial_conditions`) and
  from the scenarios' own; also the same tasks as eq. (10) (``rally-as-tracking``). Each
  version solves the ``rally/`` sets with the options its rally simulator uses
  (``bimanual.rally.simulator.RALLY_OPTIONS`` where it has them), so these sets compare
  what the rallies compute;
* ``hard-*``: near-trivial tasks (``|z_N|`` in ``ε (1, 1.05)``, and a tenth in
  ``ε (0.95, 1)`` where ``q = 0`` is optimal), tasks at an attention bound
  (``max_attention`` between 0.05 and 1.2 times the 1-D attention ``γ(|z_N|/ε - 1)``, some
  of them infeasible), and large ``|z|`` (ball position ``N(0, 5)`` m, velocity
  ``N(0, 0.5)`` m/step, paddle ``N(0, 2)`` m, ``N(0, 0.5)`` m/step); each as eq. (10)
  and eq. (24), full horizon and last-4.

**Reports**: per set the number of tasks, status changes, tasks worse / better by more
than 1e-9 (relative objective, both optimal, denominator ``max(|J_old|, 1e-12)``) and the
largest relative objective difference; every status change with its task; the speed
ratio ``old / current`` per set and in total, by wall time and by process CPU time (medians
of ``--reps`` runs, the two versions interleaved set by set, alternating which goes first;
on a shared host use ``--reps 5`` or more and read the CPU-time ratios: with one rep the same
solver on both sides gave wall ratios from 0.68 to 1.42 per set here). With ``--gc-ab`` also the effect of
pausing the cyclic garbage collector in ``simulate_rallies`` (this tree only). With
``--barrier primal-dual`` this tree solves with ``SolverOptions(barrier="primal-dual")``
(``REV`` with its defaults): ``python benchmarks/compare_commits.py HEAD --barrier
primal-dual`` measures that option against the default barrier. With
``--no-coordination-starts`` this tree solves every set with
``SolverOptions(coordination_starts=False)`` (what the rally simulator uses): the cost of
skipping those starts on every family, not only on rally tasks.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import json
import math
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path
from types import ModuleType

import numpy as np

import bimanual as current
from bimanual.bench.reference import ReferenceData
from bimanual.bench.suite import _zero_input_miss, random_coordinations, random_tasks

ROOT = Path(__file__).resolve().parents[1]
TASK_FIELDS = ("damping", "control_penalty", "margin", "paddle_position", "paddle_velocity",
               "ball_position", "ball_velocity", "max_attention")
COORD_FIELDS = ("damping", "control_penalty", "position", "margin", "centering")
LABELS = {0: "optimal", 1: "infeasible", 2: "not_converged"}  # BatchResult.status
WORSE_TOL = 1e-9
CHUNK = 2000

#: share of ``--tasks`` per family (the rest of the rounding goes to the first)
SHARES = {
    "random-full-horizon": 0.10, "random-last4": 0.08, "random-last4-loose": 0.05,
    "rally": 0.22, "rally-as-tracking": 0.08,
    "hard-near-trivial": 0.16, "hard-bound": 0.16, "hard-large-z": 0.15,
}


# ---------------------------------------------------------------- the other version


def load_package(rev: str, tmp: Path) -> ModuleType:
    """The ``bimanual`` package of commit ``rev``, imported as ``bimanual_<sha>``."""
    sha = subprocess.run(["git", "rev-parse", "--short=10", rev], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    name = f"bimanual_{sha}"
    dest = tmp / sha
    pkg_dir = dest / name
    if not (pkg_dir / "__init__.py").exists():
        blob = subprocess.run(["git", "archive", sha, "src/bimanual"], cwd=ROOT, check=True,
                              capture_output=True).stdout
        dest.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=BytesIO(blob)) as tar:
            tar.extractall(dest, filter="data")  # keeps the commit time as mtime
        (dest / "src" / "bimanual").rename(pkg_dir)
    spec = importlib.util.spec_from_file_location(name, pkg_dir / "__init__.py",
                                                  submodule_search_locations=[str(pkg_dir)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


#: where a module lives in the layer-folder layout, for commits from before it
_MOVED = {"scenarios": "rally.scenarios", "claims": "studies.claims",
          "rally": "rally.simulator"}


def _sub(pkg: ModuleType, name: str) -> ModuleType:
    """Submodule ``name`` of ``pkg`` (imported on first use), in either layout: the layer
    folders (``rally/simulator.py``, ``studies/claims.py``, ...) or the flat one before."""
    try:
        return importlib.import_module(f"{pkg.__name__}.{_MOVED.get(name, name)}")
    except ModuleNotFoundError:
        return importlib.import_module(f"{pkg.__name__}.{name}")


# ---------------------------------------------------------------- task sets


@dataclasses.dataclass
class TaskSet:
    """Tasks sharing ``(horizon, attention_dims, coordinated)``, as columns."""

    name: str
    horizon: int
    attention_dims: int | None
    tasks: dict[str, np.ndarray]
    coords: dict[str, np.ndarray] | None

    def __len__(self) -> int:
        return int(self.tasks["damping"].shape[0])

    @property
    def problem(self) -> str:
        return "tracking" if self.coords is None else "full"

    def arrays(self, pkg: ModuleType, sl: slice = slice(None)):
        b = _sub(pkg, "attention.batch")
        ta = b.TaskArrays(horizon=self.horizon, attention_dims=self.attention_dims,
                          **{k: v[sl] for k, v in self.tasks.items()})
        ca = (None if self.coords is None
              else b.CoordinationArrays(**{k: v[sl] for k, v in self.coords.items()}))
        return ta, ca

    def describe(self, i: int) -> dict:
        d = {"horizon": self.horizon, "attention_dims": self.attention_dims,
             **{k: float(v[i]) for k, v in self.tasks.items()}}
        if self.coords is not None:
            d["coordination"] = {k: float(v[i]) for k, v in self.coords.items()}
        return d


def _columns(tasks, coords) -> tuple[dict, dict | None]:
    t = {k: np.array([math.inf if getattr(x, k) is None else getattr(x, k) for x in tasks],
                     dtype=float) for k in TASK_FIELDS}
    c = (None if coords is None
         else {k: np.array([getattr(x, k) for x in coords], dtype=float) for k in COORD_FIELDS})
    return t, c


def _sets(name: str, tasks, coords, horizon: int = 10) -> list[TaskSet]:
    """Eq. (10) and eq. (24) sets of the same tasks, full horizon and last-4 as given."""
    dims = {t.attention_dims for t in tasks}
    assert len(dims) == 1
    k = dims.pop()
    t, c = _columns(tasks, coords)
    return [TaskSet(f"{name}/tracking", horizon, k, t, None),
            TaskSet(f"{name}/full", horizon, k, t, c)]


def _last4(tasks, bound: float | None = None):
    return [dataclasses.replace(t, attention_dims=4,
                                max_attention=t.max_attention if bound is None else bound)
            for t in tasks]


def _split(n: int) -> tuple[int, int]:
    return n - n // 2, n // 2


def random_sets(rng: np.random.Generator, counts: dict[str, int]) -> list[TaskSet]:
    out = []
    n = counts["random-full-horizon"] // 2
    out += _sets("random-full-horizon", random_tasks(rng, n), random_coordinations(rng, n))
    n = counts["random-last4"] // 2
    out += _sets("random-last4", _last4(random_tasks(rng, n), 1e4),
                 random_coordinations(rng, n))
    n = counts["random-last4-loose"]
    tasks = _last4(random_tasks(rng, n), 1e4)
    loose = [dataclasses.replace(c, margin=0.1, centering=float(rng.uniform(0, 1)))
             for c in random_coordinations(rng, n)]
    t, c = _columns(tasks, loose)
    out.append(TaskSet("random-last4-loose/full", 10, 4, t, c))
    return out


def _shift_miss(task, z_target: float):
    """``task`` with its ball moved so that the zero-input miss ``z_N`` is ``z_target``."""
    return dataclasses.replace(task, ball_position=task.ball_position
                               + z_target - _zero_input_miss(task))


def hard_sets(rng: np.random.Generator, counts: dict[str, int]) -> list[TaskSet]:
    out = []
    # near-trivial: |z_N| just above eps (and a tenth just below: q = 0 optimal)
    for dims, n in zip((None, 4), _split(counts["hard-near-trivial"] // 2), strict=True):
        base = random_tasks(rng, n)
        f = rng.uniform(1.0 + 1e-9, 1.05, n)
        f[: n // 10] = rng.uniform(0.95, 1.0, n // 10)
        sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
        tasks = [dataclasses.replace(_shift_miss(t, s * t.margin * x), attention_dims=dims)
                 for t, s, x in zip(base, sign, f, strict=True)]
        out += _sets(f"hard-near-trivial-{'full-horizon' if dims is None else 'last4'}", tasks,
                     random_coordinations(rng, n))
    # at an attention bound: max_attention around the 1-D attention q*
    for dims, n in zip((None, 4), _split(counts["hard-bound"] // 2), strict=True):
        base = [dataclasses.replace(t, attention_dims=dims) for t in random_tasks(rng, n)]
        f = rng.uniform(0.05, 1.2, n)
        tasks = [dataclasses.replace(t, max_attention=float(
            max(x * ReferenceData(t).one_d_attention(), 1e-6))) for t, x in zip(base, f,
                                                                              strict=True)]
        out += _sets(f"hard-bound-{'full-horizon' if dims is None else 'last4'}", tasks,
                     random_coordinations(rng, n))
    # large |z|
    for dims, n in zip((None, 4), _split(counts["hard-large-z"] // 2), strict=True):
        tasks = []
        while len(tasks) < n:
            t = current.TrackingTask(
                horizon=10, damping=float(rng.uniform(0.2, 4.0)), control_penalty=1.0,
                margin=0.03, paddle_position=float(rng.normal(0, 2)),
                paddle_velocity=float(rng.normal(0, 0.5)),
                ball_position=float(rng.normal(0, 5)), ball_velocity=float(rng.normal(0, 0.5)),
                attention_dims=dims)
            if abs(_zero_input_miss(t)) > t.margin:
                tasks.append(t)
        out += _sets(f"hard-large-z-{'full-horizon' if dims is None else 'last4'}", tasks,
                     random_coordinations(rng, n))
    return out


def capture_rally_tasks(pkg: ModuleType, n_starts: int, seed: int,
                        collisions: int = 40) -> list[tuple]:
    """``(TaskArrays, CoordinationArrays | None)`` of every ``solve_arrays`` call the
    rally simulator of ``pkg`` makes: every shipped scenario from ``n_starts`` random
    initial conditions (``collisions`` each) and from its own."""
    orig = _sub(pkg, "attention.batch").solve_arrays
    rec: list[tuple] = []

    def capture(tasks, coords=None, *args, **kw):
        rec.append((tasks, coords))
        return orig(tasks, coords, *args, **kw)

    patched = []
    for name, mod in list(sys.modules.items()):
        if (name == pkg.__name__ or name.startswith(pkg.__name__ + ".")) and mod is not None:
            if getattr(mod, "solve_arrays", None) is orig:
                mod.solve_arrays = capture
                patched.append(mod)
    try:
        configs = _sub(pkg, "scenarios").shipped_scenarios()
        starts = []
        for cfg in configs:
            starts += _sub(pkg, "claims").random_initial_conditions(
                cfg, np.random.default_rng(seed), n_starts)
        _sub(pkg, "rally").simulate_rallies(starts + configs, collisions=collisions)
    finally:
        for mod in patched:
            mod.solve_arrays = orig
    return rec


def rally_sets(rng: np.random.Generator, counts: dict[str, int], seed: int,
               old: ModuleType, collisions: int = 40) -> list[TaskSet]:
    """Rally tasks, captured from this tree's simulator (or ``old``'s when this tree's
    rally does not call ``solve_arrays``), sampled down to the requested count."""
    want = counts["rally"] + counts["rally-as-tracking"]
    n_starts = max(4, math.ceil(want / (7 * collisions * 0.5)))
    rec = (capture_rally_tasks(current, n_starts, seed, collisions)
           or capture_rally_tasks(old, n_starts, seed, collisions))
    if not rec:
        raise RuntimeError("no rally tasks captured: neither version's rally simulator calls "
                           "bimanual.attention.batch.solve_arrays")
    groups: dict[tuple, list[tuple]] = {}
    for ta, ca in rec:
        groups.setdefault((ta.horizon, ta.attention_dims, ca is not None), []).append((ta, ca))
    pooled = []
    for (n, k, coordinated), items in groups.items():
        t = {f: np.concatenate([np.broadcast_to(getattr(ta, f), len(ta)) for ta, _ in items])
             for f in TASK_FIELDS}
        c = ({f: np.concatenate([np.broadcast_to(getattr(ca, f), len(ca)) for _, ca in items])
              for f in COORD_FIELDS} if coordinated else None)
        pooled.append((n, k, t, c))
    total = sum(len(t["damping"]) for _n, _k, t, _c in pooled)
    out = []
    for n, k, t, c in pooled:
        size = len(t["damping"])
        take = min(size, max(1, round(counts["rally"] * size / total)))
        idx = np.sort(rng.choice(size, take, replace=False))
        out.append(TaskSet(f"rally/{'full' if c is not None else 'tracking'}-N{n}-k{k}", n, k,
                           {f: v[idx] for f, v in t.items()},
                           None if c is None else {f: v[idx] for f, v in c.items()}))
        if c is not None:
            take = min(size, max(1, round(counts["rally-as-tracking"] * size / total)))
            idx = np.sort(rng.choice(size, take, replace=False))
            out.append(TaskSet(f"rally-as-tracking/N{n}-k{k}", n, k,
                               {f: v[idx] for f, v in t.items()}, None))
    return out


def task_sets(total: int, seed: int, old: ModuleType,
              rally_collisions: int = 40) -> list[TaskSet]:
    """Every set of the module docstring, about ``total`` tasks in all (:data:`SHARES`)."""
    counts = {k: max(2, int(v * total)) for k, v in SHARES.items()}
    rng = np.random.default_rng(seed)
    sets = (random_sets(rng, counts) + rally_sets(rng, counts, seed, old, rally_collisions)
            + hard_sets(rng, counts))
    return [s for s in sets if len(s)]


# ---------------------------------------------------------------- comparing


#: the options this tree solves with (``--barrier``); REV always uses its defaults
CURRENT_OPTIONS: dict = {}


def _options(pkg: ModuleType, ts: TaskSet):
    """The options ``pkg`` solves set ``ts`` with: a rally set (``rally/...``) with the
    options the rally simulator of ``pkg`` solves its collisions with (its
    ``RALLY_OPTIONS``, where it has them), every other set with the defaults; this tree's
    with ``--barrier`` on top."""
    base = None
    if ts.name.startswith("rally/"):
        base = getattr(_sub(pkg, "rally.simulator"), "RALLY_OPTIONS", None)
    if pkg is current and CURRENT_OPTIONS:
        cls = _sub(pkg, "attention").SolverOptions
        return (cls(**CURRENT_OPTIONS) if base is None
                else dataclasses.replace(base, **CURRENT_OPTIONS))
    return base


def solve(pkg: ModuleType, ts: TaskSet) -> dict[str, np.ndarray]:
    parts = []
    for lo in range(0, len(ts), CHUNK):
        ta, ca = ts.arrays(pkg, slice(lo, lo + CHUNK))
        parts.append(_sub(pkg, "attention.batch").solve_arrays(ta, ca, _options(pkg, ts)))
    return {"status": np.concatenate([np.asarray(p.status, dtype=int) for p in parts]),
            "objective": np.concatenate([np.asarray(p.objective, dtype=float)
                                         for p in parts]),
            "iterations": np.concatenate([np.asarray(p.iterations) for p in parts])}


def compare_optima(old: ModuleType, sets: list[TaskSet]) -> dict:
    rows, changes = [], []
    print(f"{'set':34s} {'n':>7s} {'status changes':>14s} {'worse':>6s} {'better':>6s} "
          f"{'max |rel diff|':>14s}")
    for ts in sets:
        a, b = solve(old, ts), solve(current, ts)
        both = (a["status"] == 0) & (b["status"] == 0)
        rel = (b["objective"][both] - a["objective"][both]) / np.maximum(
            np.abs(a["objective"][both]), 1e-12)
        changed = np.flatnonzero(a["status"] != b["status"])
        for i in changed:
            changes.append({"set": ts.name, "index": int(i), "task": ts.describe(int(i)),
                            "old": {"status": LABELS.get(int(a["status"][i]), "?"),
                                    "objective": float(a["objective"][i]),
                                    "iterations": int(a["iterations"][i])},
                            "current": {"status": LABELS.get(int(b["status"][i]), "?"),
                                        "objective": float(b["objective"][i]),
                                        "iterations": int(b["iterations"][i])}})
        row = {"set": ts.name, "n": len(ts), "status_changes": int(changed.size),
               "worse": int((rel > WORSE_TOL).sum()), "better": int((rel < -WORSE_TOL).sum()),
               "max_abs_rel_diff": float(np.abs(rel).max()) if rel.size else 0.0,
               "old_status_counts": {LABELS.get(int(s), "?"): int((a["status"] == s).sum())
                                     for s in np.unique(a["status"])},
               "current_status_counts": {LABELS.get(int(s), "?"): int((b["status"] == s).sum())
                                         for s in np.unique(b["status"])},
               "old_iterations_max": int(a["iterations"].max()),
               "current_iterations_max": int(b["iterations"].max())}
        rows.append(row)
        print(f"{ts.name:34s} {row['n']:7d} {row['status_changes']:14d} {row['worse']:6d} "
              f"{row['better']:6d} {row['max_abs_rel_diff']:14.1e}")
    n = sum(r["n"] for r in rows)
    summary = {"n_tasks": n, "status_changes": len(changes),
               "worse": sum(r["worse"] for r in rows),
               "better": sum(r["better"] for r in rows),
               "max_abs_rel_diff": max((r["max_abs_rel_diff"] for r in rows), default=0.0)}
    print(f"{'all':34s} {n:7d} {summary['status_changes']:14d} {summary['worse']:6d} "
          f"{summary['better']:6d} {summary['max_abs_rel_diff']:14.1e}")
    if changes:
        print("\nstatus changes (old -> current):")
        for c in changes:
            print(f"  {c['set']}[{c['index']}]: {c['old']['status']} "
                  f"(J={c['old']['objective']:.10g}, {c['old']['iterations']} it) -> "
                  f"{c['current']['status']} (J={c['current']['objective']:.10g}, "
                  f"{c['current']['iterations']} it); task {json.dumps(c['task'])}")
    return {"sets": rows, "summary": summary, "status_changes": changes}


def compare_speed(old: ModuleType, sets: list[TaskSet], reps: int) -> dict:
    """Both versions on every set, interleaved set by set; medians of ``reps`` runs."""
    inputs = {}
    for ts in sets:
        inputs[ts.name] = {id(pkg): [ts.arrays(pkg, slice(lo, lo + CHUNK))
                                     for lo in range(0, len(ts), CHUNK)]
                           for pkg in (old, current)}
    times = {ts.name: {"old": [], "current": []} for ts in sets}
    cpu = {ts.name: {"old": [], "current": []} for ts in sets}
    for rep in range(reps):
        for j, ts in enumerate(sets):
            order = [("old", old), ("current", current)]
            if (rep + j) % 2:
                order.reverse()
            for label, pkg in order:
                solve_arrays = _sub(pkg, "attention.batch").solve_arrays
                chunks = inputs[ts.name][id(pkg)]
                opts = _options(pkg, ts)
                c0, t0 = time.process_time(), time.perf_counter()
                for ta, ca in chunks:
                    solve_arrays(ta, ca, opts)
                times[ts.name][label].append(time.perf_counter() - t0)
                cpu[ts.name][label].append(time.process_time() - c0)
    rows = {}
    for name, t in times.items():
        mo, mc = float(np.median(t["old"])), float(np.median(t["current"]))
        co, cc = float(np.median(cpu[name]["old"])), float(np.median(cpu[name]["current"]))
        rows[name] = {"old_s": mo, "current_s": mc, "ratio_old_over_current": mo / mc,
                      "old_cpu_s": co, "current_cpu_s": cc,
                      "cpu_ratio_old_over_current": co / cc if cc > 0 else float("nan")}
    tot_o = sum(r["old_s"] for r in rows.values())
    tot_c = sum(r["current_s"] for r in rows.values())
    cpu_o = sum(r["old_cpu_s"] for r in rows.values())
    cpu_c = sum(r["current_cpu_s"] for r in rows.values())
    print(f"\nspeed (medians of {reps}, interleaved; ratio old / current, > 1: current faster)")
    for name, r in rows.items():
        print(f"  {name:34s} old {r['old_s']:8.3f} s  current {r['current_s']:8.3f} s  "
              f"ratio {r['ratio_old_over_current']:6.2f}  (CPU time ratio "
              f"{r['cpu_ratio_old_over_current']:6.2f})")
    print(f"  {'all':34s} old {tot_o:8.3f} s  current {tot_c:8.3f} s  ratio "
          f"{tot_o / tot_c:6.2f}  (CPU time ratio {cpu_o / cpu_c:6.2f})")
    return {"reps": reps, "sets": rows, "old_s": tot_o, "current_s": tot_c,
            "ratio_old_over_current": tot_o / tot_c, "old_cpu_s": cpu_o,
            "current_cpu_s": cpu_c, "cpu_ratio_old_over_current": cpu_o / cpu_c}


def compare_gc(reps: int) -> dict:
    """This tree's ``simulate_rallies`` with the collector paused (as shipped) and running
    (``simulate_rallies.__wrapped__``), 500 weak-coordination rallies, interleaved."""
    from bimanual.rally.scenarios import load_scenario
    from bimanual.rally.simulator import simulate_rallies
    from bimanual.studies.claims import random_initial_conditions

    cfg = random_initial_conditions(load_scenario("weak-coordination"),
                                    np.random.default_rng(0), 500)
    runs = {"paused": lambda: simulate_rallies(cfg, collisions=40),
            "running": lambda: simulate_rallies.__wrapped__(cfg, collisions=40)}
    times = {k: [] for k in runs}
    for _ in range(reps):
        for k, f in runs.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in times.items()}
    print(f"\n500 rallies: collector paused {500 / med['paused']:.0f}/s, running "
          f"{500 / med['running']:.0f}/s, ratio {med['running'] / med['paused']:.2f} "
          f"(medians of {reps}, interleaved)")
    return {"paused_s": med["paused"], "running_s": med["running"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="the other commit (e.g. main, 4d35d4f)")
    ap.add_argument("--tasks", type=int, default=100_000,
                    help="tasks in total over all sets (default 100,000)")
    ap.add_argument("--reps", type=int, default=3, help="timed runs per version and set")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", help="also write everything as JSON to this file")
    ap.add_argument("--barrier", choices=("primal", "primal-dual"), default="primal",
                    help="this tree's SolverOptions.barrier (REV keeps its defaults)")
    ap.add_argument("--no-coordination-starts", action="store_true",
                    help="this tree solves every set with "
                         "SolverOptions(coordination_starts=False)")
    ap.add_argument("--gc-ab", action="store_true",
                    help="also time this tree's rallies with the collector paused / running")
    args = ap.parse_args(argv)
    if args.tasks < 50 or args.reps < 1:
        print("compare_commits: --tasks must be >= 50 and --reps >= 1", file=sys.stderr)
        return 2
    if args.barrier != "primal":
        CURRENT_OPTIONS["barrier"] = args.barrier
    if args.no_coordination_starts:
        CURRENT_OPTIONS["coordination_starts"] = False
    tmp = Path(tempfile.gettempdir()) / "bimanual-compare-commits"
    tmp.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    old = load_package(args.rev, tmp)
    sets = task_sets(args.tasks, args.seed, old)
    print(f"{args.rev} ({old.__name__}) vs this tree: {sum(len(s) for s in sets)} tasks in "
          f"{len(sets)} sets (built in {time.perf_counter() - t0:.1f} s)\n")
    out = {"rev": args.rev, "old_package": old.__name__, "tasks": args.tasks,
           "barrier": args.barrier,
           "seed": args.seed, "optima": compare_optima(old, sets)}  # also compiles both
    out["speed"] = compare_speed(old, sets, args.reps)
    if args.gc_ab:
        out["gc"] = compare_gc(args.reps)
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
