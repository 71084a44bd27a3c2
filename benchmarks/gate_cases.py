"""The tasks a stored gate result left uncertified, solved again one at a time.

    python benchmarks/gate_cases.py OUT/sets.npz OUT/other.npz [--json FILE]

Reads the task sets of :mod:`gate` (``sets.npz``) and a version's stored results (a
``this.npz`` or ``other.npz`` of ``gate.py``), picks every task that version ended
``not_converged``, and solves each with the bimanual this interpreter imports, one task per
call of :func:`bimanual.attention.batch.solve_arrays` (default :class:`SolverOptions`, one
thread). Prints one row per task (status, iterations over all starts, CPU seconds, objective,
relative KKT residual) and a summary. Run it under two versions (``PYTHONPATH=other/src``)
for a before and after on the same tasks. The first solve is a warm-up and not timed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sets")
    ap.add_argument("results")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    args = ap.parse_args()
    from bimanual.attention.batch import CoordinationArrays, TaskArrays, solve_arrays
    from bimanual.results import Status

    warnings.simplefilter("ignore")
    sets = gate.load_sets(Path(args.sets))
    stored = np.load(args.results)
    rows, warm = [], True
    print("| set | task | status | iterations | CPU (s) | objective | KKT |")
    print("|---|---:|---|---:|---:|---:|---:|")
    for name, s in sets.items():
        for i in np.flatnonzero(stored[f"{name}/status"] == 2).tolist():
            T = s["tasks"][i:i + 1]
            k = None if s["k"] == s["n"] - 1 else s["k"]
            ta = TaskArrays(horizon=s["n"], attention_dims=k,
                            **{f: T[:, j] for j, f in enumerate(gate.TF)})
            ca = None
            if "coords" in s:
                ca = CoordinationArrays(**{f: s["coords"][i:i + 1, j]
                                           for j, f in enumerate(gate.CF)})
            if warm:
                solve_arrays(ta, ca)
                warm = False
            c0 = time.process_time()
            out = solve_arrays(ta, ca)
            cpu = time.process_time() - c0
            row = {"set": name, "i": i, "status": Status.from_code(int(out.status[0])).label,
                   "iterations": int(out.iterations[0]), "cpu_seconds": cpu,
                   "objective": float(out.objective[0]), "kkt": float(out.kkt_residual[0])}
            rows.append(row)
            print(f"| {name} | {i} | {row['status']} | {row['iterations']} | {cpu:.3f} | "
                  f"{row['objective']:.12g} | {row['kkt']:.1e} |", flush=True)
    counts = {st: sum(r["status"] == st for r in rows) for st in sorted({r["status"] for r in rows})}
    print(f"\n{len(rows)} tasks; statuses {counts}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
