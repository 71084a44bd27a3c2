"""Single solves of eqs. (10) and (24): bimanual against IPOPT (MX, SX) and SLSQP.

Usage: ``python benchmarks/bench_solvers.py [--quick] [--tasks N] [--seed S]``; prints JSON.
"""

from __future__ import annotations

import argparse
import json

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
    args = ap.parse_args()
    sizes = QUICK if args.quick else FULL
    n = args.tasks or sizes["n_tasks"]
    rng = np.random.default_rng([args.seed, 1])
    out = {
        "meta": machine_info(),
        "tracking": bench_single(random_tasks(np.random.default_rng(args.seed), n)),
        "attention": bench_single(random_tasks(rng, n), random_coordinations(rng, n),
                                  label="attention"),
        "batch": bench_batch(random_tasks(np.random.default_rng([args.seed, 2]),
                                          args.batch or sizes["n_batch"]), sizes["n_check"]),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
