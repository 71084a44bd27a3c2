"""Compare two versions of bimanual on random juggling plans (several margins, optional
capacity): certificates gained and lost, objectives where both certify.

    python benchmarks/plans_compare.py A B [--plans 400] [--seeds 11 12 ...]

``A`` and ``B`` are ``src`` folders (or install targets) put first on ``PYTHONPATH`` of a
process of their own; ``A`` is the reference (``dearer`` means ``B``'s objective is higher).
Each seed draws ``--plans`` plans, ``benchmarks/juggling_capacity.py``'s draw widened: N = 10
(two in three) or 20, the last 3 steps free (every other plan) or all, 2–3 balls with hits at
distinct steps, ball positions within 0.3 m (three in four) or 1.5 m, coordination for about
half, a capacity of 10, 20, 30, 50 or none. Solved by
:func:`bimanual.attention.juggling.solve_plan` with the default options.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import warnings

import numpy as np


def draw(plans: int, seed: int):
    """The plans of one seed: ``(task, balls, coordination, capacity)`` tuples."""
    from bimanual.config import Coordination, TrackingTask

    rng = np.random.default_rng(seed)
    out = []
    for p in range(plans):
        n = 10 if p % 3 else 20
        task = TrackingTask(horizon=n, damping=float(rng.uniform(0.6, 1.0)),
                            control_penalty=float(rng.uniform(0.5, 2.0)), margin=0.03,
                            paddle_position=float(rng.uniform(-0.3, 0.3)),
                            paddle_velocity=float(rng.uniform(-0.02, 0.02)),
                            attention_dims=3 if p % 2 else None)
        k = int(rng.integers(2, 4))
        hits = np.append(np.sort(rng.choice(np.arange(3, n), k - 1, replace=False)), n)
        spread = 0.3 if p % 4 else 1.5
        balls = np.column_stack([hits, rng.uniform(-spread, spread, k),
                                 rng.uniform(-0.06, 0.06, k), rng.uniform(-spread, spread, k)])
        coord = Coordination(0.8, 1.0, 0.0) if rng.random() < 0.5 else None
        cap = float(rng.choice([10.0, 20.0, 30.0, 50.0, np.inf]))
        out.append((task, balls, coord, None if cap == np.inf else cap))
    return out


def worker(plans: int, seeds: list[int]) -> None:
    """Solve every seed's plans with the bimanual on ``sys.path``; JSON on stdout."""
    warnings.simplefilter("ignore")
    from bimanual.attention.juggling import solve_plan

    res = []
    for seed in seeds:
        for task, balls, coord, cap in draw(plans, seed):
            sol = solve_plan(task, balls, coord, capacity=cap)
            res.append({"status": str(sol.status), "objective": float(sol.objective)})
    print(json.dumps(res))


def run(src: str, plans: int, seeds: list[int]) -> list[dict]:
    env = dict(os.environ, PYTHONPATH=os.path.abspath(src))
    out = subprocess.run([sys.executable, __file__, "--worker", str(plans),
                          *map(str, seeds)], env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--plans", type=int, default=400)
    ap.add_argument("--seeds", type=int, nargs="+", default=[11, 12, 13, 14, 15, 16, 17, 18])
    args = ap.parse_args()
    a, b = (run(v, args.plans, args.seeds) for v in (args.a, args.b))
    opt = "optimal"
    both = [(x["objective"], y["objective"]) for x, y in zip(a, b, strict=True)
            if x["status"] == y["status"] == opt]
    rel = np.array([(fb - fa) / max(abs(fa), 1e-12) for fa, fb in both])
    report = {
        "plans": len(a),
        "certified": [sum(x["status"] == opt for x in a), sum(y["status"] == opt for y in b)],
        "gained": sum(x["status"] != opt and y["status"] == opt for x, y in zip(a, b, strict=True)),
        "lost": sum(x["status"] == opt and y["status"] != opt for x, y in zip(a, b, strict=True)),
        "both_certified": len(both),
        "cheaper": int((rel < -1e-9).sum()), "dearer": int((rel > 1e-9).sum()),
        "largest_dearer": float(rel.max(initial=0.0)),
        "summed_relative": float(rel.sum()),
    }
    print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        worker(int(sys.argv[2]), [int(s) for s in sys.argv[3:]])
        sys.exit(0)
    sys.exit(main())
