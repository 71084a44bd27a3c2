"""``bimanual sweep`` against the in-process batch rate, start-up included, in one run.

    python benchmarks/sweep_rate.py [--samples 300] [--rounds 3] [--workers 2] [--json OUT]
                                    [--cluster] [--other SRC]

The shipped ``survival`` sweep with ``--samples`` random starts per scenario (7 scenarios:
``7 x samples`` rallies of 40 collisions; 300 gives 2,100) is run

* as the command a user types, ``bimanual sweep survival --samples S --quiet --out DIR``,
  timed from the start of the process to its exit (start-up, the sweep's own choice of
  running in process or on a local cluster, the Parquet parts, the summary and the heatmap
  PNG included);
* in process: :func:`bimanual.rally.simulate_rallies` on the same configs
  (``load_sweep("survival", samples=S).configs()``), in one lockstep batch, in a process
  whose solver is loaded beforehand (the batch rate of the library).

Rounds alternate the two, so that both see the same load; each round prints the load average,
both rates, their ratio (the sweep's rallies/s over the batch's), the CPU seconds of each and
their ratio (the batch's over the command's, every process it started; on a shared host the
wall times follow the load, the CPU seconds much less).

``--other SRC`` adds, in every round, the same command run with ``SRC`` (another checkout's
``src`` folder) first on ``PYTHONPATH``: two versions' start-up compared in one run, against
the same batch (``--samples 1``, 7 rallies, gives their fixed cost). Its numba cache must be
warm too (run any solve with that ``PYTHONPATH`` first).

``--cluster`` adds what :data:`bimanual.sweeps.IN_PROCESS_MAX_POINTS` is derived from: the
same sweep forced onto a local cluster (``--cluster --workers W``); the start-up ``S`` of a
``LocalCluster`` of ``W`` processes with the solver loaded on every worker; and, on one
thread, the per-rally cost ``c1`` of the batch and its serial share ``s`` (the time outside
the compiled solve, which numba's threads do not share). In process, a batch runs on ``P``
cores at ``c1 (s + (1 - s) / P)`` per rally; ``W = P`` workers at ``c1 / P`` at best, after
``S``: the cluster wins above ``n* = S P / ((P - 1) c1 s)`` rallies. The numba cache must be
warm (run any solve first).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

IN_PROCESS = r"""
import json, sys, time
import bimanual.attention.batch as batch
from bimanual.attention.solver import compile_now
from bimanual.rally.simulator import simulate_rallies
from bimanual.sweeps import load_sweep
configs = load_sweep("survival", samples=int(sys.argv[1])).configs()
compile_now()  # loaded from the cache before the timing: the library's batch rate
if sys.argv[2] == "1":  # one thread, the time inside the compiled solve counted
    import numba
    numba.set_num_threads(1)
    inner, solve = [0.0], batch.solve_columns
    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return solve(*a, **k)
        finally:
            inner[0] += time.perf_counter() - t
    batch.solve_columns = timed
t0, c0 = time.perf_counter(), time.process_time()
out = simulate_rallies(configs)
dt, cpu = time.perf_counter() - t0, time.process_time() - c0
row = {"rallies": len(out), "seconds": dt, "cpu_s": cpu}
if sys.argv[2] == "1":
    row["serial_share"] = 1 - inner[0] / dt
print(json.dumps(row))
"""

CLUSTER_START = r"""
import json, sys, time
t0 = time.perf_counter()
import distributed
from bimanual.sweeps.cluster import _load_solver
with distributed.LocalCluster(n_workers=int(sys.argv[1]), threads_per_worker=1,
                              processes=True, dashboard_address=":0") as cluster:
    with distributed.Client(cluster) as client:
        t1 = time.perf_counter()
        _load_solver(client)  # what run_sweep does before the first chunk
        t2 = time.perf_counter()
print(json.dumps({"cluster_s": t1 - t0, "load_s": t2 - t1, "start_s": t2 - t0}))
"""


def _sweep(samples: int, extra: list[str], src: str | None = None) -> tuple[float, float]:
    """Wall and CPU seconds (every process it started) of one ``bimanual sweep``; with
    ``src``, of the version in that folder (first on ``PYTHONPATH``)."""
    env = None if src is None else {**os.environ, "PYTHONPATH": src}
    with tempfile.TemporaryDirectory() as tmp:
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(["bimanual", "sweep", "survival", "--samples", str(samples), "--quiet",
                        "--out", str(Path(tmp) / "out"), *extra], check=True,
                       stdout=subprocess.DEVNULL, env=env)
        dt = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _python(code: str, *args: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code, *args], check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cluster", action="store_true")
    ap.add_argument("--other", metavar="SRC", help="also time the command of this src folder")
    ap.add_argument("--json", metavar="OUT")
    a = ap.parse_args()
    n = 7 * a.samples
    rows = []
    for r in range(a.rounds):
        batch = _python(IN_PROCESS, str(a.samples), "0")
        sweep_s, sweep_cpu = _sweep(a.samples, [])
        row = {"round": r, "rallies": n, "batch_s": batch["seconds"],
               "batch_cpu_s": batch["cpu_s"], "sweep_s": sweep_s, "sweep_cpu_s": sweep_cpu,
               "batch_rate": n / batch["seconds"], "sweep_rate": n / sweep_s}
        row["ratio"] = row["sweep_rate"] / row["batch_rate"]
        # on a loaded host the wall times follow the neighbours; the CPU seconds much less
        row["cpu_ratio"] = batch["cpu_s"] / sweep_cpu
        row["load"] = os.getloadavg()[0]
        line = (f"round {r} (load {row['load']:.1f}): {n} rallies; in-process simulate_rallies "
                f"{row['batch_rate']:.0f} rallies/s ({batch['seconds']:.2f} s, CPU "
                f"{batch['cpu_s']:.2f} s), bimanual sweep {row['sweep_rate']:.0f} rallies/s "
                f"({sweep_s:.2f} s, CPU {sweep_cpu:.2f} s, start-up included): ratio "
                f"{row['ratio']:.2f}, by CPU seconds {row['cpu_ratio']:.2f}")
        if a.other:
            o_s, o_cpu = _sweep(a.samples, [], a.other)
            row.update({"other_s": o_s, "other_cpu_s": o_cpu, "other_ratio": batch["seconds"] / o_s,
                        "other_cpu_ratio": batch["cpu_s"] / o_cpu})
            line += (f"; {a.other}: {n / o_s:.0f} rallies/s ({o_s:.2f} s, CPU {o_cpu:.2f} s): "
                     f"ratio {row['other_ratio']:.2f}, by CPU seconds "
                     f"{row['other_cpu_ratio']:.2f}")
        if a.cluster:
            cl_s, cl_cpu = _sweep(a.samples, ["--cluster", "--workers", str(a.workers)])
            one = _python(IN_PROCESS, str(a.samples), "1")
            row.update(_python(CLUSTER_START, str(a.workers)))
            row.update({"cluster_sweep_s": cl_s, "cluster_sweep_cpu_s": cl_cpu,
                        "cluster_rate": n / cl_s, "c1_s": one["seconds"] / n,
                        "serial_share": one["serial_share"]})
            p = a.workers
            row["n_star"] = row["start_s"] * p / ((p - 1) * row["c1_s"] * row["serial_share"])
            line += (f"; on a local cluster {row['cluster_rate']:.0f} rallies/s "
                     f"({cl_s:.2f} s, CPU {cl_cpu:.2f} s); cluster start-up S = "
                     f"{row['start_s']:.2f} s ({row['cluster_s']:.2f} s cluster, "
                     f"{row['load_s']:.2f} s solver load on the workers); one thread: c1 = "
                     f"{row['c1_s'] * 1e3:.2f} ms/rally, serial share s = "
                     f"{row['serial_share']:.2f}: n* = {row['n_star']:.0f} rallies")
        rows.append(row)
        print(line, flush=True)
    ratios = [row["ratio"] for row in rows]
    cpu = [row["cpu_ratio"] for row in rows]
    print(f"ratio over {len(rows)} rounds: median {statistics.median(ratios):.2f}, "
          f"range {min(ratios):.2f}-{max(ratios):.2f}; by CPU seconds: median "
          f"{statistics.median(cpu):.2f}, range {min(cpu):.2f}-{max(cpu):.2f}")
    if a.other:
        o = [row["other_ratio"] for row in rows]
        oc = [row["other_cpu_ratio"] for row in rows]
        saved = [row["other_cpu_s"] - row["sweep_cpu_s"] for row in rows]
        print(f"{a.other}: ratio median {statistics.median(o):.2f}, range {min(o):.2f}-"
              f"{max(o):.2f}; by CPU seconds median {statistics.median(oc):.2f}, range "
              f"{min(oc):.2f}-{max(oc):.2f}; its CPU minus this tree's, per round: median "
              f"{statistics.median(saved):.2f} s, range {min(saved):.2f}-{max(saved):.2f} s")
    if a.cluster:
        print(f"n* over the rounds: median {statistics.median(r['n_star'] for r in rows):.0f}")
    meta = {"cpu_count": os.cpu_count(), "load": os.getloadavg(), "samples": a.samples,
            "workers": a.workers, "other": a.other, "date": time.strftime("%Y-%m-%d %H:%M")}
    if a.json:
        Path(a.json).write_text(json.dumps({"meta": meta, "rounds": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
