"""Compare the compiled solver of an earlier commit with the current tree, in one process.

    python benchmarks/compare_commits.py REV [--reps 7] [--no-gc-ab]

1. **Same optima?** ``solve_full_compiled`` (eq. 24) and ``solve_tracking_compiled``
   (eq. 10) of both versions on the same tasks: random tasks of :mod:`bimanual.bench`
   (seeds 0-3; full horizon, last-4 with ``max_attention = 1e4``, and last-4 with a loose
   coordination margin 0.1 and random centering) and the full-problem tasks of 500 random
   ``weak-coordination`` rallies of 40 collisions. Prints per set how many tasks are
   certified by one version only, how many end worse / better by more than 1e-9 relative,
   and the largest relative objective difference.
2. **How much faster?** The 40 x 500 rally solves, both versions interleaved ``--reps``
   times; the ratio of the medians.
3. **Garbage-collector pause** (unless ``--no-gc-ab``): the 500-rally batch with the
   collector paused (``simulate_rallies`` as shipped) and running
   (``simulate_rallies.__wrapped__``), interleaved; the ratio of the medians.

The earlier ``_compiled.py`` is read with ``git show REV:...`` into the system's temporary
directory (``bimanual-compare-commits/``) and imported under its own module name, so the
package's numba cache is never touched by it (loading the package's file under another
name would rewrite that cache for the wrong module). The first run for a commit compiles its
solver, a few minutes.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bimanual.attention import _compiled as current
from bimanual.attention import interior_point as ip
from bimanual.attention.batch import (
    CoordinationArrays,
    TaskArrays,
    coordination_arrays_terms,
    kernel_arrays,
)
from bimanual.bench import random_coordinations, random_tasks
from bimanual.claims import random_initial_conditions
from bimanual.rally import simulate_rallies
from bimanual.scenarios import shipped_scenarios

ROOT = Path(__file__).resolve().parents[1]
KW = ip.compiled_settings(ip.SolverOptions())


def _load_old(rev: str, tmp: Path):
    src = subprocess.run(["git", "show", f"{rev}:src/bimanual/attention/_compiled.py"],
                         cwd=ROOT, check=True, capture_output=True, text=True).stdout
    name = f"_compiled_{rev.replace('/', '_')}"
    path = tmp / f"{name}.py"
    if not path.exists() or path.read_text() != src:  # keep its mtime: numba's cache key
        path.write_text(src)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def _arrays(tasks, coords):
    ta, ca = TaskArrays.from_tasks(tasks), CoordinationArrays.from_coordinations(coords)
    _rows, p, z, ie = kernel_arrays(ta, ca)
    coord = ip.Objective(coordination_arrays_terms(ta, ca).as_arrays()).coordination_matrix()
    u = np.repeat(ta.max_attention[:, None], z.shape[1], axis=1)
    return p, z, ta.control_penalty, ta.margin, u, ie, coord


def task_sets(n: int = 5000) -> dict:
    sets = {}
    for seed in range(4):
        rng = np.random.default_rng(seed)
        tasks, coords = random_tasks(rng, n), random_coordinations(rng, n)
        last4 = [dataclasses.replace(t, attention_dims=4, max_attention=1e4) for t in tasks]
        loose = [dataclasses.replace(c, margin=0.1, centering=float(rng.uniform(0, 1)))
                 for c in coords]
        sets[f"full-s{seed}"] = _arrays(tasks, coords)
        sets[f"last4-s{seed}"] = _arrays(last4, coords)
        sets[f"last4-loose-s{seed}"] = _arrays(last4, loose)
    sets["rally"] = rally_tasks()
    return sets


def rally_tasks():
    """The eq. (24) tasks of 500 random weak-coordination rallies (40 collisions each),
    captured as the rally simulator passes them to the compiled solver."""
    rec = []
    orig = ip.solve_full_compiled

    def capture(*args, **kw):
        rec.append([np.array(a) for a in args[:5]] + [args[5], np.array(args[6])])
        return orig(*args, **kw)

    base = next(c for c in shipped_scenarios() if c.name == "weak-coordination")
    ip.solve_full_compiled = capture
    try:
        simulate_rallies(random_initial_conditions(base, np.random.default_rng(0), 500),
                         collisions=40)
    finally:
        ip.solve_full_compiled = orig
    cols = [np.concatenate([r[k] for r in rec]) for k in range(5)]
    return (*cols, rec[0][5], np.concatenate([r[6] for r in rec]))


def compare_optima(old, sets) -> None:
    print(f"{'set':20s} {'problem':9s} {'n':>6s} {'one-sided':>9s} {'worse':>6s} "
          f"{'better':>6s} {'max |rel diff|':>14s}")
    for name, (p, z, r, eps, u, ie, coord) in sets.items():
        for label in ("full", "tracking"):
            res = []
            for mod in (old, current):
                if label == "full":
                    out = mod.solve_full_compiled(p, z, r, eps, u, ie, coord,
                                                  mu0_warm=ip.MU0_FACTOR_WARM, **KW)
                else:
                    out = mod.solve_tracking_compiled(p, z, r, eps, u, ie, **KW)
                res.append(np.where(out[2], out[4], np.nan))
            a, b = res
            both = np.isfinite(a) & np.isfinite(b)
            rel = (b[both] - a[both]) / np.maximum(np.abs(a[both]), 1e-300)
            print(f"{name:20s} {label:9s} {len(a):6d} "
                  f"{int((np.isfinite(a) != np.isfinite(b)).sum()):9d} "
                  f"{int((rel > 1e-9).sum()):6d} {int((rel < -1e-9).sum()):6d} "
                  f"{np.abs(rel).max() if rel.size else 0.0:14.1e}")


def _interleaved(runs: dict, reps: int) -> dict:
    times = {k: [] for k in runs}
    for _ in range(reps):
        for k, f in runs.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in times.items()}


def compare_speed(old, rally, reps: int) -> None:
    p, z, r, eps, u, ie, coord = rally

    def solves(mod):
        def run():
            for k in range(0, len(z), 500):
                s = slice(k, k + 500)
                mod.solve_full_compiled(p[s], z[s], r[s], eps[s], u[s], ie, coord[s],
                                        mu0_warm=ip.MU0_FACTOR_WARM, **KW)
        return run

    med = _interleaved({"old": solves(old), "current": solves(current)}, reps)
    print(f"rally solves ({len(z)} tasks in batches of 500): old {med['old']:.3f} s, "
          f"current {med['current']:.3f} s, ratio old/current "
          f"{med['old'] / med['current']:.2f} (medians of {reps}, interleaved)")


def compare_gc(reps: int) -> None:
    base = next(c for c in shipped_scenarios() if c.name == "weak-coordination")
    cfg = random_initial_conditions(base, np.random.default_rng(0), 500)
    med = _interleaved({"paused": lambda: simulate_rallies(cfg, collisions=40),
                        "running": lambda: simulate_rallies.__wrapped__(cfg, collisions=40)},
                       reps)
    print(f"500 rallies: collector paused {500 / med['paused']:.0f}/s, running "
          f"{500 / med['running']:.0f}/s, ratio {med['running'] / med['paused']:.2f} "
          f"(medians of {reps}, interleaved)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="earlier commit whose compiled solver is compared")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--no-gc-ab", action="store_true")
    args = ap.parse_args()
    current.warm_up()
    tmp = Path(tempfile.gettempdir()) / "bimanual-compare-commits"
    tmp.mkdir(exist_ok=True)
    old = _load_old(args.rev, tmp)
    sets = task_sets()
    compare_optima(old, sets)  # also compiles the paths the timings use
    compare_speed(old, sets["rally"], args.reps)
    if not args.no_gc_ab:
        compare_gc(args.reps)


if __name__ == "__main__":
    main()
