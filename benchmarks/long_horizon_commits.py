"""Compare the O(N) (Riccati) path of another commit with this tree's, task by task.

    python benchmarks/long_horizon_commits.py REV [--large 300] [--small 200] [--out F.json]

``compare_commits.py`` compares ``N = 10`` tasks (the dense kernel); this script compares
long horizons, where every task uses the O(N) kernel. Both versions are loaded as in
``compare_commits.py`` (``REV`` archived and imported as ``bimanual_<sha>``) and called
through ``solve_arrays`` with their default options, one task per call, the two versions
alternating which goes first. Task sets:

* ``large-z``: ``random_long_horizons.tasks`` (``N`` 62..399, ball ``N(0, 5)`` m), seeds 7
  and 8 (half of ``--large`` each);
* ``small-z``: ``random_long_horizons.small_tasks`` (``N`` 62..1199, everyday scales), seed 11;
* ``families``: every family of ``bench.horizon_families`` at
  ``N`` = 100, 200, 300, 500, 1000, 2000, 3000.

Per set: status changes, tasks worse / better by more than 1e-9 (relative objective), the
largest relative difference, iterations in total and at most, tasks with at least
``max_iterations`` (300) iterations in total over every stage and start (a barrier
stage may have run into its cap; below that none did), the tasks with more / fewer
iterations than before, and the wall time in total. Per family the time and iterations at
every ``N`` and the growth exponent (slope of ``log t`` over ``log N`` on 100, 300, 1000,
3000). Times of one run on a shared host: read the ratios, not the absolute values.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import compare_commits as cc  # noqa: E402
import random_long_horizons as rl  # noqa: E402

import bimanual as current  # noqa: E402
from bimanual.bench.suite import _slope, horizon_families  # noqa: E402

FAMILY_N = (100, 200, 300, 500, 1000, 2000, 3000)
EXPONENT_N = (100, 300, 1000, 3000)
CAP = 300


def task_sets(n_large: int, n_small: int) -> dict[str, list[tuple[str, object]]]:
    half = n_large - n_large // 2
    large = ([(f"seed7-{i}", t) for i, t in enumerate(rl.tasks(half, 7))]
             + [(f"seed8-{i}", t) for i, t in enumerate(rl.tasks(n_large // 2, 8))])
    small = [(f"seed11-{i}", t) for i, t in enumerate(rl.small_tasks(n_small, 11))]
    fams = [((name, n), make(n)) for name, (make, _d) in horizon_families().items()
            for n in FAMILY_N]
    return {"large-z": large, "small-z": small, "families": fams}


def _one(key: str, task) -> cc.TaskSet:
    """``task`` as a set of one (``compare_commits``' columns and arrays)."""
    return cc.TaskSet(key, task.horizon, task.attention_dims, cc._columns([task], None)[0],
                      None)


def _solve(pkg, ts: cc.TaskSet) -> dict:
    ta, _ = ts.arrays(pkg)
    t0 = time.perf_counter()
    r = cc._sub(pkg, "attention.batch").solve_arrays(ta)
    return {"status": int(r.status[0]), "objective": float(r.objective[0]),
            "iterations": int(r.iterations[0]), "seconds": time.perf_counter() - t0}


def _finite(x):
    """``x`` with every non-finite float as None (an infeasible task's objective), so the
    JSON is standard."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return None if isinstance(x, float) and not np.isfinite(x) else x


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="the other commit (e.g. main, 8adab8f)")
    ap.add_argument("--large", type=int, default=300, help="large-|z| tasks (default 300)")
    ap.add_argument("--small", type=int, default=200, help="everyday-scale tasks (200)")
    ap.add_argument("--out", help="also write every task's result as JSON to this file")
    args = ap.parse_args(argv)
    if args.large < 0 or args.small < 0:
        print("long_horizon_commits: --large and --small must be >= 0", file=sys.stderr)
        return 2
    tmp = Path(tempfile.gettempdir()) / "bimanual-compare-commits"
    tmp.mkdir(exist_ok=True)
    old = cc.load_package(args.rev, tmp)
    sets = task_sets(args.large, args.small)
    warm = _one("warm-up", sets["families"][0][1])
    for pkg in (old, current):  # compiles both (minutes the first time)
        _solve(pkg, warm)
    out: dict = {"rev": args.rev, "old_package": old.__name__, "sets": {}}
    print(f"{args.rev} ({old.__name__}) vs this tree\n")
    print(f"{'set':10s} {'n':>4s} {'status':>6s} {'worse':>5s} {'better':>6s} "
          f"{'max |rel|':>9s} {'iterations':>14s} {'max it':>10s} {'>= 300 it':>9s} "
          f"{'seconds':>13s}")
    for sname, items in sets.items():
        rows, rels = [], []  # rels[j]: row j's relative objective difference
        for j, (key, task) in enumerate(items):
            name, n = key if isinstance(key, tuple) else (key, int(task.horizon))
            ts = _one(f"{name}/N{n}", task)
            if j % 2 == 0:  # alternating which version goes first
                r_old = _solve(old, ts)
                r_cur = _solve(current, ts)
            else:
                r_cur = _solve(current, ts)
                r_old = _solve(old, ts)
            rels.append((r_cur["objective"] - r_old["objective"])
                        / max(abs(r_old["objective"]), 1e-12))
            rows.append({"task": ts.name, "name": name, "horizon": n, "old": r_old,
                         "current": r_cur})
        a = [r["old"] for r in rows]
        b = [r["current"] for r in rows]
        rel = np.array([d for r, d in zip(rows, rels, strict=True)
                        if r["old"]["status"] == 0 and r["current"]["status"] == 0])
        s = {"n": len(rows), "status_changes": sum(x["status"] != y["status"]
                                                  for x, y in zip(a, b, strict=True)),
             "worse": int((rel > cc.WORSE_TOL).sum()),
             "better": int((rel < -cc.WORSE_TOL).sum()),
             "max_abs_rel_diff": float(np.abs(rel).max()) if rel.size else 0.0}
        for side, v in (("old", a), ("current", b)):
            s[f"{side}_iterations"] = sum(x["iterations"] for x in v)
            s[f"{side}_iterations_max"] = max((x["iterations"] for x in v), default=0)
            s[f"{side}_at_least_cap"] = sum(x["iterations"] >= CAP for x in v)
            s[f"{side}_seconds"] = sum(x["seconds"] for x in v)
        di = [y["iterations"] - x["iterations"] for x, y in zip(a, b, strict=True)]
        s["tasks_more_iterations"] = sum(d > 0 for d in di)
        s["tasks_fewer_iterations"] = sum(d < 0 for d in di)
        s["largest_increase"] = max(di, default=0)
        out["sets"][sname] = {"summary": s, "tasks": rows}
        print(f"{sname:10s} {s['n']:4d} {s['status_changes']:6d} {s['worse']:5d} "
              f"{s['better']:6d} {s['max_abs_rel_diff']:9.1e} "
              f"{s['old_iterations']:6d}->{s['current_iterations']:<6d} "
              f"{s['old_iterations_max']:4d}->{s['current_iterations_max']:<4d} "
              f"{s['old_at_least_cap']:3d}->{s['current_at_least_cap']:<3d} "
              f"{s['old_seconds']:6.2f}->{s['current_seconds']:<6.2f}")
        print(f"{'':10s} iterations per task: {s['tasks_fewer_iterations']} fewer, "
              f"{s['tasks_more_iterations']} more (at most +{s['largest_increase']})")
        for r, d in zip(rows, rels, strict=True):
            x, y = r["old"], r["current"]
            if x["status"] != y["status"] or abs(d) > cc.WORSE_TOL:
                print(f"    {r['task']}: {cc.LABELS.get(x['status'])} J={x['objective']:.10g} "
                      f"-> {cc.LABELS.get(y['status'])} J={y['objective']:.10g}")
    print("\nfamilies (old -> current): seconds / iterations per N, growth exponent")
    fam_rows = out["sets"]["families"]["tasks"]
    for name in horizon_families():
        cells, exps = [], {}
        for side in ("old", "current"):
            by_n = {r["horizon"]: r[side] for r in fam_rows if r["name"] == name}
            exps[side] = _slope(list(EXPONENT_N), [by_n[n]["seconds"] for n in EXPONENT_N])
            cells.append(by_n)
        row = " ".join(f"N{n} {cells[0][n]['seconds']:.3f}/{cells[0][n]['iterations']}->"
                       f"{cells[1][n]['seconds']:.3f}/{cells[1][n]['iterations']}"
                       for n in FAMILY_N)
        print(f"  {name}: {row}; exponent {exps['old']:.2f} -> {exps['current']:.2f}")
        out.setdefault("exponents", {})[name] = exps
    if args.out:
        Path(args.out).write_text(json.dumps(_finite(out), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
