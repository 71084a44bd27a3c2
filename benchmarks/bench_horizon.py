"""Horizon scaling: time per solve for finer time steps of the same flight.

Usage: ``python benchmarks/bench_horizon.py [--horizons 10,30,100] [--seed S]``; prints JSON.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from bimanual.bench.suite import FULL, bench_horizon, machine_info, random_tasks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--horizons", default=",".join(str(n) for n in FULL["horizons"]))
    ap.add_argument("--repeats", type=int, default=FULL["horizon_repeats"])
    ap.add_argument("--ipopt-max-horizon", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    base = random_tasks(np.random.default_rng(args.seed), 1)[0]
    horizons = [int(v) for v in args.horizons.split(",")]
    out = {"meta": machine_info(),
           "horizon": bench_horizon(base, horizons, args.repeats, args.ipopt_max_horizon)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
