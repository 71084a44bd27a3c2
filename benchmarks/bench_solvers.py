"""Single solves of eqs. (10) and (24): bimanual against IPOPT (MX, SX) and SLSQP.

Usage: ``python benchmarks/bench_solvers.py [--quick] [--tasks N] [--seed S]
[--sections tracking,attention,batch]``; prints JSON. The sections are those of
``bimanual bench`` (:func:`bimanual.bench.suite.run_benchmarks`) with the same task sets.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from bimanual.bench.suite import (
    FULL,
    QUICK,
    bench_batch,
    bench_single,
    machine_info,
    random_coordinations,
    random_tasks,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--tasks", type=int, default=None)
    ap.add_argument("--batch", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sections", default="tracking,attention,batch",
                    help="comma-separated subset of tracking, attention, batch")
    args = ap.parse_args()
    sections = set(args.sections.split(","))
    if not sections <= {"tracking", "attention", "batch"}:
        ap.error(f"--sections: tracking, attention, batch; got {args.sections!r}")
    sizes = QUICK if args.quick else FULL
    n = args.tasks or sizes["n_tasks"]
    rng = np.random.default_rng([args.seed, 1])
    out: dict = {"meta": machine_info()}
    if "tracking" in sections:
        out["tracking"] = bench_single(random_tasks(np.random.default_rng(args.seed), n))
    if "attention" in sections:
        out["attention"] = bench_single(random_tasks(rng, n), random_coordinations(rng, n),
                                        label="attention")
    if "batch" in sections:
        out["batch"] = bench_batch(random_tasks(np.random.default_rng([args.seed, 2]),
                                                args.batch or sizes["n_batch"]),
                                   sizes["n_check"])
    out["meta"]["load_average_end"] = [round(v, 2) for v in os.getloadavg()]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
