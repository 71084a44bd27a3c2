"""Compare two installed versions of bimanual on the same tasks: optima, statuses, speed.

    python benchmarks/compare.py A B [--tasks 100000] [--reps 3] [--seed 0]
                                     [--rallies 50] [--collisions 40] [--out compare.json]

``A`` and ``B`` name the two versions, each either

* a Python interpreter with bimanual installed (``/path/to/venv/bin/python``), or
* a directory put first on ``PYTHONPATH`` for this interpreter (a checkout's ``src``, a
  ``pip install --target`` directory, an unpacked wheel).

Each version runs in a process of its own (two packages named ``bimanual`` cannot share
one) and is called only through the public API: ``bimanual.TrackingTask``,
``bimanual.Coordination`` and ``bimanual.solve_many`` for the task sets, and
``bimanual.rally.simulate_rallies`` for the rallies, so the comparison holds across any
rewrite of the solver's internals. The task sets are drawn once, here, and sent to both as
numbers; ``A`` is the reference (``worse`` means ``B``'s objective is higher). The first
run of a version compiles its solver (numba), a few minutes; that is not timed.

**Task sets** (seeded; ``--tasks`` in total, split in fixed shares, each as eq. (10),
tracking, and as eq. (24), with a random :class:`bimanual.Coordination`):

* ``random-*``: the bench's random tasks (``bimanual.bench.suite.random_tasks``, ``N = 10``),
  full horizon, last 4 steps with ``max_attention = 1e4``, and last 4 with a loose
  coordination margin 0.1 and random centering (eq. 24 only);
* ``hard-near-trivial``: ``|z_N|`` in ``ε (1, 1.05)``, a tenth in ``ε (0.95, 1)`` (where
  ``q = 0`` is optimal); ``hard-bound``: ``max_attention`` between 0.05 and 1.2 times the 1-D
  attention ``γ(|z_N|/ε - 1)`` (some infeasible); ``hard-large-z``: ball ``N(0, 5)`` m,
  ``N(0, 0.5)`` m/step, paddle ``N(0, 2)`` m, ``N(0, 0.5)`` m/step; each full horizon and last 4.

**Rallies** (``--rallies`` random starts per shipped scenario, ``--collisions`` each,
``bimanual.studies.claims.random_initial_conditions`` with ``--seed``, one lockstep
``simulate_rallies`` call, each version's own rally options): per scenario the endings,
the collision statuses and the largest relative difference of the attention cost over the
collisions both versions reached. Each version builds the configurations from its own
shipped scenarios; the report says whether those were the same.

**Report:** per set the tasks, status changes, tasks worse / better by more than 1e-9
(relative objective, both optimal, denominator ``max(|J_A|, 1e-12)``), the largest relative
objective difference, every status change with its task, and the speed ratio ``A / B`` by
wall and by CPU time (each version's own process; medians of ``--reps``, the two versions
interleaved set by set, alternating which goes first). On a shared host read the CPU-time
ratios and use ``--reps 5`` or more. Exit status 0 when the comparison ran (whatever it
found), 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TASK_FIELDS = ("damping", "control_penalty", "margin", "paddle_position", "paddle_velocity",
               "ball_position", "ball_velocity", "max_attention")
COORD_FIELDS = ("damping", "control_penalty", "position", "margin", "centering")
WORSE_TOL = 1e-9
CHUNK = 2000

#: share of ``--tasks`` per family (each family split evenly over its sets)
SHARES = {"random-full-horizon": 0.16, "random-last4": 0.14, "random-last4-loose": 0.06,
          "hard-near-trivial": 0.22, "hard-bound": 0.22, "hard-large-z": 0.20}


# ---------------------------------------------------------------- task sets (this process)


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

    def describe(self, i: int) -> dict:
        d = {"horizon": self.horizon, "attention_dims": self.attention_dims,
             **{k: float(v[i]) for k, v in self.tasks.items()}}
        if self.coords is not None:
            d["coordination"] = {k: float(v[i]) for k, v in self.coords.items()}
        return d


def _zero_input_miss(task) -> float:
    """``z_N``: ball position at the collision minus the coasting paddle's position (m)."""
    from bimanual import paddle_matrices

    a, _ = paddle_matrices(float(task.damping))
    x = np.linalg.matrix_power(a, task.horizon - 1) @ task.paddle_state
    return float(task.ball_at_collision - x[1])


def _columns(tasks, coords) -> tuple[dict, dict | None]:
    t = {k: np.array([math.inf if getattr(x, k) is None else getattr(x, k) for x in tasks],
                     dtype=float) for k in TASK_FIELDS}
    c = (None if coords is None
         else {k: np.array([getattr(x, k) for x in coords], dtype=float) for k in COORD_FIELDS})
    return t, c


def _both(name: str, tasks, coords) -> list[TaskSet]:
    """The same tasks as an eq. (10) set and as an eq. (24) set."""
    dims = {t.attention_dims for t in tasks}
    k = dims.pop() if len(dims) == 1 else None
    t, c = _columns(tasks, coords)
    return [TaskSet(f"{name}/tracking", 10, k, t, None), TaskSet(f"{name}/full", 10, k, t, c)]


def task_sets(total: int, seed: int) -> list[TaskSet]:
    """Every set of the module docstring, about ``total`` tasks in all (:data:`SHARES`)."""
    import bimanual as bm
    from bimanual.bench.reference import ReferenceData
    from bimanual.bench.suite import random_coordinations, random_tasks

    rng = np.random.default_rng(seed)
    n = {k: max(2, int(v * total)) // 2 for k, v in SHARES.items()}
    rep = dataclasses.replace
    out = _both("random-full-horizon", random_tasks(rng, n["random-full-horizon"]),
                random_coordinations(rng, n["random-full-horizon"]))
    out += _both("random-last4", [rep(t, attention_dims=4, max_attention=1e4)
                                  for t in random_tasks(rng, n["random-last4"])],
                 random_coordinations(rng, n["random-last4"]))
    m = 2 * n["random-last4-loose"]
    t, c = _columns([rep(t, attention_dims=4, max_attention=1e4) for t in random_tasks(rng, m)],
                    [rep(c, margin=0.1, centering=float(rng.uniform(0, 1)))
                     for c in random_coordinations(rng, m)])
    out.append(TaskSet("random-last4-loose/full", 10, 4, t, c))
    for dims, label in ((None, "full-horizon"), (4, "last4")):
        k = n["hard-near-trivial"] // 2
        f = rng.uniform(1.0 + 1e-9, 1.05, k)
        f[: k // 10] = rng.uniform(0.95, 1.0, k // 10)
        sign = np.where(rng.random(k) < 0.5, -1.0, 1.0)
        tasks = []
        for t, s, x in zip(random_tasks(rng, k), sign, f, strict=True):
            t = rep(t, ball_position=t.ball_position + s * t.margin * x - _zero_input_miss(t))
            tasks.append(rep(t, attention_dims=dims))
        out += _both(f"hard-near-trivial-{label}", tasks, random_coordinations(rng, k))
    for dims, label in ((None, "full-horizon"), (4, "last4")):
        k = n["hard-bound"] // 2
        f = rng.uniform(0.05, 1.2, k)
        tasks = [rep(t, attention_dims=dims) for t in random_tasks(rng, k)]
        tasks = [rep(t, max_attention=float(max(x * ReferenceData(t).one_d_attention(), 1e-6)))
                 for t, x in zip(tasks, f, strict=True)]
        out += _both(f"hard-bound-{label}", tasks, random_coordinations(rng, k))
    for dims, label in ((None, "full-horizon"), (4, "last4")):
        k, tasks = n["hard-large-z"] // 2, []
        while len(tasks) < k:
            t = bm.TrackingTask(
                horizon=10, damping=float(rng.uniform(0.2, 4.0)), control_penalty=1.0,
                margin=0.03, paddle_position=float(rng.normal(0, 2)),
                paddle_velocity=float(rng.normal(0, 0.5)), ball_position=float(rng.normal(0, 5)),
                ball_velocity=float(rng.normal(0, 0.5)), attention_dims=dims)
            if abs(_zero_input_miss(t)) > t.margin:
                tasks.append(t)
        out += _both(f"hard-large-z-{label}", tasks, random_coordinations(rng, k))
    return [s for s in out if len(s)]


def save_sets(sets: list[TaskSet], path: Path) -> None:
    arrays, meta = {}, []
    for i, s in enumerate(sets):
        meta.append({"name": s.name, "horizon": s.horizon, "attention_dims": s.attention_dims,
                     "coordinated": s.coords is not None})
        arrays.update({f"{i}/t/{k}": v for k, v in s.tasks.items()})
        if s.coords is not None:
            arrays.update({f"{i}/c/{k}": v for k, v in s.coords.items()})
    np.savez(path, meta=np.array(json.dumps(meta)), **arrays)


# ---------------------------------------------------------------- one version (its process)


def worker(sets_path: str) -> int:
    """Serve one version: read commands (JSON lines) on stdin, answer on stdout."""
    import warnings

    warnings.simplefilter("ignore")  # not_converged is counted, not announced
    import bimanual as bm

    data = np.load(sets_path)
    meta = json.loads(str(data["meta"]))
    built: dict[int, list] = {}

    def tasks_of(i: int):
        if i not in built:
            m = meta[i]
            cols = {k: data[f"{i}/t/{k}"] for k in TASK_FIELDS}
            tasks = [bm.TrackingTask(
                horizon=m["horizon"], attention_dims=m["attention_dims"],
                **{k: (None if k == "max_attention" and math.isinf(v[j]) else float(v[j]))
                   for k, v in cols.items()}) for j in range(len(cols["damping"]))]
            coords = None
            if m["coordinated"]:
                cc = {k: data[f"{i}/c/{k}"] for k in COORD_FIELDS}
                coords = [bm.Coordination(**{k: float(v[j]) for k, v in cc.items()})
                          for j in range(len(tasks))]
            built[i] = [tasks, coords]
        return built[i]

    def reply(obj) -> None:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()

    reply({"version": getattr(bm, "__version__", "?"), "file": bm.__file__})
    for line in sys.stdin:
        cmd = json.loads(line)
        if cmd["op"] == "quit":
            return 0
        if cmd["op"] == "solve":
            tasks, coords = tasks_of(cmd["set"])
            status, objective, iterations = [], [], []
            c0, t0 = time.process_time(), time.perf_counter()
            for lo in range(0, len(tasks), CHUNK):
                res = bm.solve_many(tasks[lo:lo + CHUNK],
                                    None if coords is None else coords[lo:lo + CHUNK])
                status += [str(r.status) for r in res]
                objective += [float(r.objective) for r in res]
                iterations += [int(r.iterations) for r in res]
            reply({"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0,
                   "status": status, "objective": objective, "iterations": iterations})
        elif cmd["op"] == "rallies":
            from bimanual.rally import simulate_rallies
            from bimanual.scenarios import shipped_scenarios
            from bimanual.studies.claims import random_initial_conditions

            configs, owner = [], []
            for cfg in shipped_scenarios():
                batch = random_initial_conditions(cfg, np.random.default_rng(cmd["seed"]),
                                                  cmd["starts"])
                configs += batch
                owner += [cfg.name] * len(batch)
            results = simulate_rallies(configs, collisions=cmd["collisions"])
            reply({"owner": owner, "configs": [repr(c) for c in configs],
                   "ended": [r.ended for r in results],
                   "status": [[c.status for c in r.collisions] for r in results],
                   "cost": [[float(c.attention_cost) for c in r.collisions] for r in results]})
    return 0


class Version:
    """A worker process serving one installed version."""

    def __init__(self, spec: str, sets_path: Path) -> None:
        env = dict(os.environ)
        if Path(spec).is_dir():
            python = sys.executable
            env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(Path(spec).resolve()),
                                                              env.get("PYTHONPATH")]))
        else:
            python = spec
        self.spec = spec
        self.proc = subprocess.Popen([python, str(Path(__file__).resolve()), "--worker",
                                      str(sets_path)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env)
        self.hello = self._read()

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker for {self.spec} stopped (its error is above)")
        return json.loads(line)

    def ask(self, **cmd) -> dict:
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()
        return self._read()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.write(json.dumps({"op": "quit"}) + "\n")
            self.proc.stdin.close()
            self.proc.wait(timeout=60)


# ---------------------------------------------------------------- comparing


def compare_optima(a: Version, b: Version, sets: list[TaskSet]) -> dict:
    rows, changes = [], []
    print(f"{'set':40s} {'n':>7s} {'status changes':>14s} {'worse':>6s} {'better':>6s} "
          f"{'max |rel diff|':>14s}")
    for i, ts in enumerate(sets):
        ra, rb = a.ask(op="solve", set=i), b.ask(op="solve", set=i)
        sa, sb = np.array(ra["status"]), np.array(rb["status"])
        ja, jb = np.array(ra["objective"]), np.array(rb["objective"])
        both = (sa == "optimal") & (sb == "optimal")
        rel = (jb[both] - ja[both]) / np.maximum(np.abs(ja[both]), 1e-12)
        changed = np.flatnonzero(sa != sb)
        for j in changed:
            changes.append({"set": ts.name, "index": int(j), "task": ts.describe(int(j)),
                            "A": {"status": str(sa[j]), "objective": float(ja[j]),
                                  "iterations": ra["iterations"][j]},
                            "B": {"status": str(sb[j]), "objective": float(jb[j]),
                                  "iterations": rb["iterations"][j]}})
        row = {"set": ts.name, "n": len(ts), "status_changes": int(changed.size),
               "worse": int((rel > WORSE_TOL).sum()), "better": int((rel < -WORSE_TOL).sum()),
               "max_abs_rel_diff": float(np.abs(rel).max()) if rel.size else 0.0,
               "A_iterations": int(sum(ra["iterations"])),
               "B_iterations": int(sum(rb["iterations"]))}
        rows.append(row)
        print(f"{ts.name:40s} {row['n']:7d} {row['status_changes']:14d} {row['worse']:6d} "
              f"{row['better']:6d} {row['max_abs_rel_diff']:14.1e}", flush=True)
    summary = {"n_tasks": sum(r["n"] for r in rows), "status_changes": len(changes),
               "worse": sum(r["worse"] for r in rows), "better": sum(r["better"] for r in rows),
               "max_abs_rel_diff": max((r["max_abs_rel_diff"] for r in rows), default=0.0)}
    print(f"{'all':40s} {summary['n_tasks']:7d} {summary['status_changes']:14d} "
          f"{summary['worse']:6d} {summary['better']:6d} {summary['max_abs_rel_diff']:14.1e}")
    for c in changes:
        print(f"  {c['set']}[{c['index']}]: {c['A']['status']} (J={c['A']['objective']:.10g}) "
              f"-> {c['B']['status']} (J={c['B']['objective']:.10g}); task "
              f"{json.dumps(c['task'])}")
    return {"sets": rows, "summary": summary, "status_changes": changes}


def compare_speed(a: Version, b: Version, sets: list[TaskSet], reps: int) -> dict:
    """Both versions on every set, interleaved set by set; medians of ``reps`` runs."""
    wall = {ts.name: {"A": [], "B": []} for ts in sets}
    cpu = {ts.name: {"A": [], "B": []} for ts in sets}
    for rep in range(reps):
        for i, ts in enumerate(sets):
            order = [("A", a), ("B", b)] if (rep + i) % 2 == 0 else [("B", b), ("A", a)]
            for label, v in order:
                r = v.ask(op="solve", set=i)
                wall[ts.name][label].append(r["wall"])
                cpu[ts.name][label].append(r["cpu"])
    med = {k: {s: float(np.median(x[s])) for s in "AB"} for k, x in wall.items()}
    cmed = {k: {s: float(np.median(x[s])) for s in "AB"} for k, x in cpu.items()}
    out = {"reps": reps, "sets": {k: {"A_s": med[k]["A"], "B_s": med[k]["B"],
                                      "A_cpu_s": cmed[k]["A"], "B_cpu_s": cmed[k]["B"]}
                                  for k in med}}
    for key, m in (("wall", med), ("cpu", cmed)):
        ta, tb = sum(x["A"] for x in m.values()), sum(x["B"] for x in m.values())
        out[f"{key}_ratio_A_over_B"] = ta / tb if tb > 0 else float("nan")
    print(f"\nspeed, medians of {reps} (ratio A / B, > 1: B faster): wall "
          f"{out['wall_ratio_A_over_B']:.2f}, CPU {out['cpu_ratio_A_over_B']:.2f}")
    for k in med:
        print(f"  {k:40s} wall {med[k]['A'] / med[k]['B']:6.2f}  CPU "
              f"{cmed[k]['A'] / max(cmed[k]['B'], 1e-12):6.2f}")
    return out


def compare_rallies(a: Version, b: Version, starts: int, collisions: int, seed: int) -> dict:
    ra, rb = (v.ask(op="rallies", starts=starts, collisions=collisions, seed=seed)
              for v in (a, b))
    same_inputs = ra["configs"] == rb["configs"]
    print(f"\nrallies ({starts} random starts per scenario, {collisions} collisions; the "
          f"configurations {'are the same' if same_inputs else 'DIFFER'} in A and B)")
    rows = {}
    for name in dict.fromkeys(ra["owner"]):
        idx = [i for i, o in enumerate(ra["owner"]) if o == name]
        ended = sum(ra["ended"][i] != rb["ended"][i] for i in idx)
        status = diff = 0
        for i in idx:
            for k in range(min(len(ra["status"][i]), len(rb["status"][i]))):
                status += ra["status"][i][k] != rb["status"][i][k]
                ca, cb = ra["cost"][i][k], rb["cost"][i][k]
                diff = max(diff, abs(cb - ca) / max(abs(ca), 1e-12))
        rows[name] = {"rallies": len(idx), "ending_changes": int(ended),
                      "status_changes": int(status), "max_abs_rel_cost_diff": float(diff)}
        print(f"  {name:22s} {len(idx):5d} rallies  endings changed {ended:4d}  collision "
              f"statuses changed {status:5d}  attention cost max |rel diff| {diff:.1e}")
    return {"same_inputs": same_inputs, "scenarios": rows}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", help="version A: a Python interpreter or a directory for PYTHONPATH")
    ap.add_argument("b", help="version B: the same")
    ap.add_argument("--tasks", type=int, default=100_000, help="tasks in all (default 100,000)")
    ap.add_argument("--reps", type=int, default=3, help="timed runs per version and set")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rallies", type=int, default=50,
                    help="random starts per shipped scenario (0: no rallies)")
    ap.add_argument("--collisions", type=int, default=40, help="collisions per rally")
    ap.add_argument("--out", help="also write everything as JSON to this file")
    args = ap.parse_args(argv)
    if args.tasks < 50 or args.reps < 0 or args.rallies < 0 or args.collisions < 1:
        print("compare: --tasks must be >= 50, --reps and --rallies >= 0, --collisions >= 1",
              file=sys.stderr)
        return 2
    for spec in (args.a, args.b):
        if not (Path(spec).is_dir() or (Path(spec).is_file() and os.access(spec, os.X_OK))):
            print(f"compare: {spec!r} is neither a directory nor a Python interpreter",
                  file=sys.stderr)
            return 2
    with tempfile.TemporaryDirectory() as tmp:
        sets = task_sets(args.tasks, args.seed)
        path = Path(tmp) / "sets.npz"
        save_sets(sets, path)
        a, b = Version(args.a, path), Version(args.b, path)
        try:
            print(f"A: bimanual {a.hello['version']} ({a.hello['file']})\n"
                  f"B: bimanual {b.hello['version']} ({b.hello['file']})\n"
                  f"{sum(len(s) for s in sets)} tasks in {len(sets)} sets\n", flush=True)
            out = {"A": a.hello, "B": b.hello, "tasks": args.tasks, "seed": args.seed,
                   "optima": compare_optima(a, b, sets)}  # also compiles both
            if args.reps:
                out["speed"] = compare_speed(a, b, sets, args.reps)
            if args.rallies:
                out["rallies"] = compare_rallies(a, b, args.rallies, args.collisions,
                                                 args.seed)
        finally:
            a.close()
            b.close()
    if args.out:
        Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--worker":
        raise SystemExit(worker(sys.argv[2]))
    raise SystemExit(main())
