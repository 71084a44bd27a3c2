"""The gate of the attention method: at least as good as another version against the best
known optimum.

    python benchmarks/gate.py run OUT [--tasks 100000] [--references 5000] [--starts 10]
                                      [--other PYTHON_OR_SRC] [--seed 2026] [--shard K/M]
    python benchmarks/gate.py report OUT

``run`` draws the task families below into ``OUT/sets.npz``, solves them with this version
(``OUT/this.npz``) and with ``--other`` (an interpreter with another bimanual installed, or
a ``src`` folder put on ``PYTHONPATH``; ``OUT/other.npz``), solves a stratified subsample
with multi-start references (``OUT/references.jsonl``, appended as it goes: an interrupted
run resumes) and writes ``OUT/gate.md`` and ``OUT/gate.json``. Each version solves through
``bimanual.attention.batch.solve_arrays`` in its own process.

Families (each as eq. 10 and as eq. 24 with a random opposing paddle, clamped reading):
random (N = 10, all free steps), last-4 truncation with a bound 1e4, near the margin
(``|z_N|`` within 1 % of ``ε``, both sides), at the attention bound (a bound of 0.05–1.2 of
the one-dimensional closed form: many infeasible), large ``|z|`` (ball ``N(0, 5)`` m, paddle
``N(0, 2)`` m), low damping (``≤ 0.1``), long horizons (``N`` log-uniform in 100–3000,
damping and velocities scaled by ``10/N``), and the tasks of survival rallies of every
shipped scenario (and strong coordination with ``ε_c = ε``) under every reading of eq. (24),
from random starts (:func:`bimanual.studies.claims.random_initial_conditions`).

References (independent of the library's method: :mod:`bimanual.bench.reference` builds the
problem from the lifted model with its own normal equations): CasADi + IPOPT and SciPy SLSQP,
each from ``--starts`` starting points (the 1-D form, uniform ones, random log-normal ones;
times two or three ``q_v[N]`` under eq. 24), and IPOPT on both sides of the opposing miss for
the signed and constrained readings. Each reference point is moved onto the margin by raising
``q_p[N]`` (``E`` is monotone in it) until ``|E| <= ε`` by the reference's own ``E``, so its
objective is that of a feasible point. The exact reading's charge is the library's table, not
a closed form: those tasks are compared between the versions only. The returned points of
both versions are checked with the reference's ``E`` on the subsample.

The best known optimum of a task is the lowest objective among the versions' certified
(``optimal``) points and the references' feasible points. A version *misses* a task when it
is more than 1e-9 (relative) and 1e-15 (absolute) above it, or not certified where the other
version is.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

TF = ("damping", "control_penalty", "margin", "paddle_position", "paddle_velocity",
      "ball_position", "ball_velocity", "max_attention")
CF = ("damping", "control_penalty", "position", "margin", "centering", "estimate")
MISS = 1e-9  # relative excess over the best known optimum that counts as a miss ...
#: ... when it is also above this absolute excess (Σq²): attention below 3e-8 per weight is
#: none for every purpose, and objectives of 1e-28 differ by their rounding alone
MISS_FLOOR = 1e-15
READINGS = ("clamped", "signed", "constrained", "exact")


# ---------------------------------------------------------------------------- task families

def _columns(tasks, coords=None) -> dict:
    t = np.array([[math.inf if getattr(x, f) is None else getattr(x, f) for f in TF]
                  for x in tasks], float)
    out = {"tasks": t, "n": tasks[0].horizon, "k": tasks[0].free_dims}
    if coords is not None:
        from bimanual._codes import ESTIMATE_CODES
        out["coords"] = np.array([[c.damping, c.control_penalty, c.position, c.margin,
                                   c.centering, ESTIMATE_CODES[c.estimate]] for c in coords])
    return out


def _miss(t) -> float:
    """The zero-input miss ``z_N = y + (N-1) v_y - (x_p + v_p g_{N-1})`` of eq. (1), with
    ``g_j = (1 - e^{-jδ})/δ`` (the lifted matrices of a long horizon are too big to build)."""
    j = t.horizon - 1
    g = -math.expm1(-t.damping * j) / t.damping if t.damping > 0 else float(j)
    return t.ball_position + j * t.ball_velocity - (t.paddle_position + t.paddle_velocity * g)


def make_sets(total: int, seed: int) -> dict[str, dict]:
    """The task families of the module docstring, about ``total`` tasks in all."""
    import bimanual as bm
    from bimanual.bench.tasks import random_coordinations, random_tasks

    rng = np.random.default_rng(seed)
    sets: dict[str, dict] = {}
    n = max(10, total // 24)

    def fam(name, tasks):
        sets[name + "/tracking"] = _columns(tasks)
        sets[name + "/full"] = _columns(tasks, random_coordinations(rng, len(tasks)))

    def rep(ts, **kw):
        return [dataclasses.replace(t, **kw) for t in ts]

    fam("random", random_tasks(rng, n))
    fam("last4", rep(random_tasks(rng, n), attention_dims=4, max_attention=1e4))
    for dims in (None, 4):
        out = []
        for t in random_tasks(rng, n):
            f = rng.uniform(1 + 1e-9, 1.01) if rng.random() < 0.9 else rng.uniform(0.99, 1)
            s = 1.0 if rng.random() < 0.5 else -1.0
            out.append(dataclasses.replace(t, attention_dims=dims, ball_position=float(
                t.ball_position + s * t.margin * f - _miss(t))))
        fam(f"near-margin-{dims or 'all'}", out)
    from bimanual.bench.reference import ReferenceData
    for dims in (None, 4):
        out = []
        for t in rep(random_tasks(rng, n), attention_dims=dims):
            q = ReferenceData(t).one_d_attention()
            out.append(dataclasses.replace(t, max_attention=float(max(
                rng.uniform(0.05, 1.2) * q, 1e-6))))
        fam(f"bound-{dims or 'all'}", out)
    for dims in (None, 4):
        out = []
        while len(out) < n:
            t = bm.TrackingTask(
                horizon=10, damping=float(rng.uniform(0.2, 4.0)), margin=0.03,
                paddle_position=float(rng.normal(0, 2)), paddle_velocity=float(rng.normal(0, .5)),
                ball_position=float(rng.normal(0, 5)), ball_velocity=float(rng.normal(0, .5)),
                attention_dims=dims)
            if abs(_miss(t)) > t.margin:
                out.append(t)
        fam(f"large-z-{dims or 'all'}", out)
    out = []
    while len(out) < n:
        t = bm.TrackingTask(
            horizon=10, damping=float(rng.uniform(0, 0.1)), margin=0.03,
            paddle_position=float(rng.normal(0, .5)), paddle_velocity=float(rng.normal(0, .2)),
            ball_position=float(rng.normal(0, .5)), ball_velocity=float(rng.normal(0, .1)))
        if abs(_miss(t)) > t.margin:
            out.append(t)
    fam("low-damping", out)
    for h in (100, 300, 1000, 3000):  # long horizons: 1/80 of the tasks, over four N
        out = []
        while len(out) < max(5, total // 320):
            s = 10.0 / h
            t = bm.TrackingTask(
                horizon=h, damping=float(rng.uniform(0.2, 3.0)) * s, margin=0.03,
                paddle_position=float(rng.normal(0, 2)),
                paddle_velocity=float(rng.normal(0, .5)) * s,
                ball_position=float(rng.normal(0, 5)), ball_velocity=float(rng.normal(0, .5)) * s)
            if abs(_miss(t)) > t.margin:
                out.append(t)
        fam(f"horizon-{h}", out)
    sets.update(rally_sets(max(4, total // 4000), seed))
    return sets


def rally_sets(starts: int, seed: int) -> dict[str, dict]:
    """The tasks the survival rallies plan (``starts`` random starts x 40 collisions per
    scenario and reading), captured at the simulator's call of the batch solver."""
    import bimanual as bm
    from bimanual.rally import simulator
    from bimanual.studies.claims import random_initial_conditions

    store: dict[str, list] = {}
    tag = [""]
    solve = simulator.solve_arrays

    def spy(tasks, coords, options, **kw):
        b = np.shape(tasks.damping)[0]
        t = np.stack([np.broadcast_to(np.asarray(getattr(tasks, f), float), (b,))
                      for f in TF], 1)
        c = None if coords is None else np.stack(
            [np.broadcast_to(np.asarray(getattr(coords, f), float), (b,)) for f in CF], 1)
        kind = "full" if coords is not None else "tracking"
        store.setdefault(f"rally-{tag[0]}/{kind}", []).append(
            (t, c, tasks.horizon, tasks.attention_dims or tasks.horizon - 1))
        return solve(tasks, coords, options, **kw)

    simulator.solve_arrays = spy
    try:
        cfgs = [bm.load_scenario(s) for s in bm.scenario_names()]
        strong = next(c for c in cfgs if c.name == "strong-coordination")
        cfgs.append(dataclasses.replace(strong, name="strong-epsc",
                                        coordination_margin=strong.margin))
        for c in cfgs:
            for r in READINGS if c.coordination else ("clamped",):
                tag[0] = f"{c.name}-{r}"
                cc = dataclasses.replace(c, estimate=r)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    bm.simulate_rallies(random_initial_conditions(
                        cc, np.random.default_rng(seed), starts), 40)
    finally:
        simulator.solve_arrays = solve
    out = {}
    for name, parts in store.items():
        d = {"tasks": np.concatenate([p[0] for p in parts]), "n": parts[0][2],
             "k": parts[0][3]}
        if parts[0][1] is not None:
            d["coords"] = np.concatenate([p[1] for p in parts])
        out[name] = d
    return out


def save_sets(path: Path, sets: dict[str, dict]) -> None:
    flat = {"names": np.array(list(sets))}
    for name, d in sets.items():
        for key, v in d.items():
            flat[f"{name}/{key}"] = np.asarray(v)
    np.savez(path, **flat)


def load_sets(path: Path) -> dict[str, dict]:
    d = np.load(path, allow_pickle=False)
    out = {}
    for name in d["names"].tolist():
        s = {"tasks": d[f"{name}/tasks"], "n": int(d[f"{name}/n"]), "k": int(d[f"{name}/k"])}
        if f"{name}/coords" in d:
            s["coords"] = d[f"{name}/coords"]
        out[name] = s
    return out


# ---------------------------------------------------------------------------- solving

def solve_sets(sets_path: Path, out_path: Path) -> None:
    """Solve every set with the bimanual this interpreter imports (the API both versions
    have: ``TaskArrays``, ``CoordinationArrays``, ``solve_arrays``)."""
    from bimanual.attention.batch import CoordinationArrays, TaskArrays, solve_arrays

    warnings.simplefilter("ignore")
    res = {}
    t0 = time.process_time()
    for name, s in load_sets(sets_path).items():
        T = s["tasks"]
        k = None if s["k"] == s["n"] - 1 else s["k"]
        ta = TaskArrays(horizon=s["n"], attention_dims=k,
                        **{f: T[:, i] for i, f in enumerate(TF)})
        ca = None
        if "coords" in s:
            ca = CoordinationArrays(**{f: s["coords"][:, i] for i, f in enumerate(CF)})
        out = solve_arrays(ta, ca)
        for key in ("status", "objective", "attention", "velocity_attention", "iterations"):
            res[f"{name}/{key}"] = np.asarray(getattr(out, key))
    res["cpu_seconds"] = np.array(time.process_time() - t0)
    np.savez(out_path, **res)


def _solve_with(python_or_src: str | None, sets_path: Path, out_path: Path) -> None:
    exe, env = sys.executable, dict(os.environ)
    if python_or_src and Path(python_or_src).is_dir():
        env["PYTHONPATH"] = str(Path(python_or_src).resolve())
    elif python_or_src:
        exe = python_or_src
    subprocess.run([exe, __file__, "solve", str(sets_path), str(out_path)], env=env,
                   check=True)


# ---------------------------------------------------------------------------- references

def _task(s: dict, i: int):
    from bimanual import Coordination, TrackingTask
    from bimanual._codes import ESTIMATE_CODES

    c = s["tasks"][i]
    k = None if s["k"] == s["n"] - 1 else s["k"]
    t = TrackingTask(horizon=s["n"], attention_dims=k, max_attention=None if not math.isfinite(
        c[7]) else float(c[7]), **{f: float(c[j]) for j, f in enumerate(TF[:7])})
    if "coords" not in s:
        return t, None, None
    o = s["coords"][i]
    reading = {v: n for n, v in ESTIMATE_CODES.items()}[int(o[5])]
    return t, Coordination(damping=float(o[0]), control_penalty=float(o[1]),
                           position=float(o[2]), margin=float(o[3]), centering=float(o[4]),
                           estimate=reading), reading


def _onto_margin(data, w: np.ndarray) -> np.ndarray | None:
    """``w`` with ``q_p[N]`` raised until ``|E| <= ε`` by the reference's ``E`` (bisection;
    ``E`` is monotone in it), or None when the bound stops it first."""
    w = np.clip(np.asarray(w, float), 0.0, data.upper).copy()
    ie = data.i_err
    e = data.error(w)
    if abs(e) <= data.eps:
        return w
    s = math.copysign(1.0, e)

    def g(v):
        x = w.copy()
        x[ie] = v
        return s * data.error(x) - data.eps

    lo, hi = w[ie], max(2.0 * w[ie], 1e-12 * data.scale)
    while g(hi) > 0.0:
        if hi >= data.upper:
            return None
        hi = min(2.0 * hi, data.upper) if math.isfinite(data.upper) else 2.0 * hi
        if hi > 1e300:
            return None
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if g(mid) > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 4e-16 * hi:
            break
    w[ie] = hi
    return w


def reference(s: dict, i: int, starts: int) -> dict:
    """The references' best feasible objective of task ``i`` of set ``s`` (None: none found),
    and the reference's ``|E|/ε`` at each version's point is checked by the caller."""
    from bimanual.bench import reference as ref

    task, coord, reading = _task(s, i)
    data = ref.ReferenceData(task, coord)
    n_random = max(starts - 3, 0)
    cands = []
    if reading in (None, "clamped"):
        for solve in (ref.ipopt_solve, ref.slsqp_solve):
            r = solve(task, coord, n_random=n_random, data=data)
            if r.get("w") is not None and r["status"] == "optimal":
                cands.append((r["solver"], r["w"]))
        objective = data.objective
    else:
        r = ref.ipopt_reading_solve(task, coord, reading, n_random=n_random)
        if r["status"] == "optimal":
            cands.append((r["solver"], r["w"]))
        c = data.coord

        def objective(w):
            mu = w[-1] / (c["gamma_right"] + w[-1])
            raw = c["gamma_left"] * (abs(c["alpha"] + c["beta"] * mu) / c["margin"] - 1.0)
            return float(w @ w) + raw * raw
    best = None
    for solver, w in cands:
        wf = _onto_margin(data, w)
        if wf is not None:
            f = objective(wf)
            if best is None or f < best[0]:
                best = (f, solver)
    return {"objective": None if best is None else best[0],
            "solver": None if best is None else best[1]}


def check_point(s: dict, i: int, attention: np.ndarray, qv: float) -> float:
    """``|E|/ε`` of a version's returned point by the reference's ``E``."""
    from bimanual.bench.reference import ReferenceData

    task, coord, _ = _task(s, i)
    data = ReferenceData(task, coord)
    w = np.asarray(attention, float)[task.horizon - 1 - task.free_dims:]
    if coord is not None:
        w = np.append(w, qv)
    return abs(data.error(w)) / data.eps


def subsample(sets: dict[str, dict], count: int, seed: int) -> list[tuple[str, int]]:
    """About ``count`` (set, index) pairs: the same share of every referenced set, at least 20
    each (the exact reading and horizons above 100 have no reference; N = 100 gets 10)."""
    rng = np.random.default_rng(seed + 1)
    names = [n for n in sets if "-exact/" not in n and not (
        n.startswith("horizon-") and not n.startswith("horizon-100/"))]
    per = max(20, count // max(len(names), 1))
    out = []
    for name in names:
        b = sets[name]["tasks"].shape[0]
        size = min(per if sets[name]["n"] < 100 else 10, b)  # (N = 100: seconds per start)
        for i in sorted(rng.choice(b, size=size, replace=False).tolist()):
            out.append((name, int(i)))
    return out


# ---------------------------------------------------------------------------- the verdict

def _references(out: Path) -> list[dict]:
    """Every reference solved so far (``references.jsonl`` and the shards' files)."""
    return [json.loads(line) for path in sorted(out.glob("references*.jsonl"))
            for line in path.read_text().splitlines() if line.strip()]


def report(out: Path) -> dict:
    sets = load_sets(out / "sets.npz")
    this, other = np.load(out / "this.npz"), np.load(out / "other.npz")
    refs: dict[tuple[str, int], dict] = {}
    for r in _references(out):
        refs[(r["set"], r["i"])] = r
    rows, worse = [], []
    tot = {"tasks": 0, "lost": 0, "miss_this": 0, "miss_other": 0, "excess_this": 0.0,
           "excess_other": 0.0, "refs": len(refs), "ref_better_than_both": 0,
           "unconfirmed_this": 0, "unconfirmed_other": 0}
    for name in sets:
        sa, sb = this[f"{name}/status"], other[f"{name}/status"]
        fa, fb = this[f"{name}/objective"], other[f"{name}/objective"]
        best = np.where(sa == 0, fa, np.inf)
        best = np.minimum(best, np.where(sb == 0, fb, np.inf))
        reached = np.zeros(sa.size, dtype=bool)  # a reference found a feasible point
        for (nm, i), r in refs.items():
            if nm == name and r["objective"] is not None:
                reached[i] = True
                if r["objective"] < best[i] * (1 - MISS):
                    tot["ref_better_than_both"] += 1
                best[i] = min(best[i], r["objective"])
                for tag, v, st in (("this", this, sa), ("other", other, sb)):
                    e = check_point(sets[name], i, v[f"{name}/attention"][i],
                                    float(v[f"{name}/velocity_attention"][i]))
                    tot[f"unconfirmed_{tag}"] += int(e > 1 + 1e-7 and st[i] == 0)
        scale = np.maximum(np.abs(best), 1e-300)
        # the exact reading charges each version's own table of J*_L (its construction may
        # differ between versions): their objectives are not comparable, only statuses
        same = "-exact/" not in name
        with np.errstate(invalid="ignore"):
            ea = np.where((sa == 0) & np.isfinite(best) & same & (fa - best > MISS_FLOOR),
                          (fa - best) / scale, 0.0)
            eb = np.where((sb == 0) & np.isfinite(best) & same & (fb - best > MISS_FLOOR),
                          (fb - best) / scale, 0.0)
        # a version that is not certified on a task the other certifies, or where a
        # reference reached the margin, misses it too
        ma = (ea > MISS) | ((sa != 0) & ((sb == 0) | reached))
        mb = (eb > MISS) | ((sb != 0) & ((sa == 0) | reached))
        lost = np.flatnonzero((sb == 0) & (sa != 0))
        row = {"set": name, "tasks": int(sa.size),
               "this": np.bincount(sa, minlength=3).tolist(),
               "other": np.bincount(sb, minlength=3).tolist(),
               "miss_this": int(ma.sum()), "miss_other": int(mb.sum()),
               "excess_this": float(ea[ea > MISS].sum()),
               "excess_other": float(eb[eb > MISS].sum()), "lost": lost.tolist()[:20],
               "iterations_this_p99": float(np.percentile(this[f"{name}/iterations"], 99))}
        rows.append(row)
        for key in ("tasks", "miss_this", "miss_other", "excess_this", "excess_other"):
            tot[key] += row[key]
        tot["lost"] += int(lost.size)
        both = (sa == 0) & (sb == 0)
        rel = (fa - fb) / np.maximum(np.abs(fb), 1e-300)
        for i in np.flatnonzero(both & same & (rel > 1e-6) & (fa - fb > MISS_FLOOR)).tolist():
            worse.append({"set": name, "i": i, "this": float(fa[i]), "other": float(fb[i]),
                          "best": float(best[i])})
    tot["cpu_this"] = float(this["cpu_seconds"])
    tot["cpu_other"] = float(other["cpu_seconds"])
    verdict = {"totals": tot, "sets": rows, "worse_than_other_by_1e-6": worse}
    (out / "gate.json").write_text(json.dumps(verdict, indent=1))
    lines = ["# The gate: this version against the other, against the best known optimum", "",
             f"{tot['tasks']} tasks, {tot['refs']} with multi-start references. A miss: more "
             f"than {MISS:g} (relative) and {MISS_FLOOR:g} (absolute) above the best known "
             "optimum, or not certified where the other version is. Sets of the exact reading "
             "compare statuses only (each version charges its own table of J*_L).", "",
             "| set | tasks | this (opt, inf, nc) | other | miss this | miss other | "
             "excess this | excess other | it p99 |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['set']} | {r['tasks']} | {tuple(r['this'])} | {tuple(r['other'])} |"
                     f" {r['miss_this']} | {r['miss_other']} | {r['excess_this']:.3g} | "
                     f"{r['excess_other']:.3g} | {r['iterations_this_p99']:.0f} |")
    lines += ["", f"Totals: misses {tot['miss_this']} (this) against {tot['miss_other']} "
              f"(other); summed relative excess {tot['excess_this']:.4g} against "
              f"{tot['excess_other']:.4g}; certificates of the other lost: {tot['lost']}; "
              f"references below both versions: {tot['ref_better_than_both']}; certified "
              f"points whose |E| the reference puts above ε(1 + 1e-7): "
              f"{tot['unconfirmed_this']} (this), {tot['unconfirmed_other']} (other). CPU "
              f"seconds for all tasks: {tot['cpu_this']:.1f} (this), {tot['cpu_other']:.1f} "
              "(other).", "", f"Tasks where this version is worse than the other by more "
              f"than 1e-6 (relative): {len(worse)}", ""]
    lines += [f"- {w['set']} #{w['i']}: {w['this']:.10g} against {w['other']:.10g} "
              f"(best known {w['best']:.10g})" for w in worse]
    (out / "gate.md").write_text("\n".join(lines) + "\n")
    return verdict


def run(args) -> None:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not (out / "sets.npz").exists():
        save_sets(out / "sets.npz", make_sets(args.tasks, args.seed))
    for tag, who in (("this", None), ("other", args.other)):
        if not (out / f"{tag}.npz").exists():
            _solve_with(who, out / "sets.npz", out / f"{tag}.npz")
    sets = load_sets(out / "sets.npz")
    shard, shards = (int(v) for v in args.shard.split("/"))
    path = out / ("references.jsonl" if shards == 1 else f"references-{shard}.jsonl")
    done = {(r["set"], r["i"]) for r in _references(out)}
    todo = [x for j, x in enumerate(subsample(sets, args.references, args.seed))
            if x not in done and j % shards == shard]
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    with path.open("a") as fh:
        for j, (name, i) in enumerate(todo):
            r = reference(sets[name], i, args.starts)
            r.update(set=name, i=i)
            fh.write(json.dumps(r) + "\n")
            fh.flush()
            if j % 100 == 99:
                print(f"references {j + 1}/{len(todo)} ({time.perf_counter() - t0:.0f} s)",
                      flush=True)
    print((out / "gate.md").read_text() if report(out) else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("out")
    r.add_argument("--tasks", type=int, default=100_000)
    r.add_argument("--references", type=int, default=5_000)
    r.add_argument("--starts", type=int, default=10)
    r.add_argument("--other", default=None)
    r.add_argument("--seed", type=int, default=2026)
    r.add_argument("--shard", default="0/1",
                   help="K/M: solve the references numbered K modulo M (one process each)")
    s = sub.add_parser("solve")
    s.add_argument("sets")
    s.add_argument("out")
    p = sub.add_parser("report")
    p.add_argument("out")
    a = ap.parse_args()
    if a.cmd == "run":
        run(a)
    elif a.cmd == "solve":
        solve_sets(Path(a.sets), Path(a.out))
    else:
        report(Path(a.out))
        print((Path(a.out) / "gate.md").read_text())


if __name__ == "__main__":
    main()
