"""The two runs of the one solver source, compiled and as Python: how far their answers differ.

    python benchmarks/backends.py [--tasks 400] [--seed 0]

``SolverOptions(backend="auto")`` runs a small first task as Python and later work compiled
(:mod:`bimanual.attention.solver`), so one process may solve the same task both ways. This
script solves the same random tasks with ``backend="compiled"`` and ``backend="python"``, for
eq. (10) and for eq. (24), and prints per problem: how many answers are equal bit for bit
(objective and every weight), how many statuses differ, the largest relative difference of
the objective and the largest difference of a weight relative to the largest weight.

Tasks (as ``tests/conftest.py``'s ``random_task``): horizon uniform in 3..14, damping
``U(0.2, 4)``, ``r ~ U(0.5, 2)``, margin 0.03, paddle ``N(0, 0.5)`` m and ``N(0, 0.2)``
m/step, ball ``N(0, 0.5)`` m and ``N(0, 0.1)`` m/step; for eq. (24) an opposing paddle with
damping ``U(0.2, 4)``, ``r = 1`` at ``N(0, 0.5)`` m. Every third task has a ``max_attention``
``U(1, 50)``.
"""

from __future__ import annotations

import argparse

import numpy as np

from bimanual.attention import Coordination, SolverOptions, TrackingTask, solve_many


def tasks(n: int, seed: int) -> tuple[list[TrackingTask], list[Coordination]]:
    """``n`` random tasks and opposing paddles of the module docstring."""
    rng = np.random.default_rng(seed)
    out, coords = [], []
    for i in range(n):
        bound = {"max_attention": float(rng.uniform(1.0, 50.0))} if i % 3 == 0 else {}
        out.append(TrackingTask(
            horizon=int(rng.integers(3, 15)), damping=float(rng.uniform(0.2, 4.0)),
            control_penalty=float(rng.uniform(0.5, 2.0)), margin=0.03,
            paddle_position=float(rng.normal(0.0, 0.5)),
            paddle_velocity=float(rng.normal(0.0, 0.2)),
            ball_position=float(rng.normal(0.0, 0.5)),
            ball_velocity=float(rng.normal(0.0, 0.1)), **bound))
        coords.append(Coordination(damping=float(rng.uniform(0.2, 4.0)), control_penalty=1.0,
                                   position=float(rng.normal(0.0, 0.5))))
    return out, coords


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    ts, cs = tasks(args.tasks, args.seed)
    print("| problem | bit-equal | status differs | max rel. objective | max weight / max w |")
    print("|---|---|---|---|---|")
    for name, coords in (("eq. 10", None), ("eq. 24", cs)):
        fast = solve_many(ts, coords, SolverOptions(backend="compiled"))
        ref = solve_many(ts, coords, SolverOptions(backend="python"))
        same = status = 0
        obj = wgt = 0.0
        for a, b in zip(fast, ref, strict=True):
            same += bool(a.objective == b.objective and np.array_equal(a.attention, b.attention))
            status += a.status != b.status
            if np.isfinite(b.objective) and b.objective != 0.0:
                obj = max(obj, abs(a.objective - b.objective) / abs(b.objective))
            top = float(np.max(np.abs(b.attention))) if b.attention.size else 0.0
            if top > 0.0:
                wgt = max(wgt, float(np.max(np.abs(a.attention - b.attention))) / top)
        print(f"| {name} | {same} / {len(ts)} | {status} | {obj:.2g} | {wgt:.2g} |", flush=True)


if __name__ == "__main__":
    main()
