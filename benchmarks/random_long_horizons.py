"""Random long-horizon tasks with large ``|z|`` (the O(N) kernel), solved with both barriers.

    python benchmarks/random_long_horizons.py [--tasks 150] [--seed 7]

Each task: ``N`` uniform in 62..399, damping ``U(0.2, 3) * 10/N``, paddle ``N(0, 2)`` m and
``N(0, 0.5) * 10/N`` m/step, ball ``N(0, 5)`` m and ``N(0, 0.5) * 10/N`` m/step (the large-|z|
family of ``compare.py`` stretched to long horizons). Every task is solved with
``SolverOptions(barrier="primal")`` (the default) and ``barrier="primal-dual"``; prints the
status changes, the tasks whose objective differs by more than 1e-9 (relative) each way, and
the iterations in total.
"""

from __future__ import annotations

import argparse

import numpy as np

from bimanual.attention import SolverOptions, TrackingTask
from bimanual.attention.batch import TaskArrays, solve_arrays


def _draw(n: int, seed: int, h_max: int, paddle: tuple[float, float],
          ball: tuple[float, float]) -> list[TrackingTask]:
    """``n`` tasks: ``N`` uniform in 62..``h_max - 1``, damping ``U(0.2, 3) * 10/N``, paddle
    position and velocity ``N(0, paddle[0])`` m and ``N(0, paddle[1]) * 10/N`` m/step, ball
    likewise with ``ball``."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        h = int(rng.integers(62, h_max))
        out.append(TrackingTask(
            horizon=h, damping=float(rng.uniform(0.2, 3.0)) * 10 / h, control_penalty=1.0,
            margin=0.03, paddle_position=float(rng.normal(0, paddle[0])),
            paddle_velocity=float(rng.normal(0, paddle[1])) * 10 / h,
            ball_position=float(rng.normal(0, ball[0])),
            ball_velocity=float(rng.normal(0, ball[1])) * 10 / h))
    return out


def tasks(n: int, seed: int) -> list[TrackingTask]:
    """The large-|z| tasks of the module docstring (``N`` 62..399)."""
    return _draw(n, seed, 400, (2.0, 0.5), (5.0, 0.5))


def small_tasks(n: int, seed: int) -> list[TrackingTask]:
    """Long-horizon tasks at everyday scales: ``N`` uniform in 62..1199, damping
    ``U(0.2, 3) * 10/N``, paddle ``N(0, 0.3)`` m and ``N(0, 0.1) * 10/N`` m/step, ball
    ``N(0, 0.5)`` m and ``N(0, 0.05) * 10/N`` m/step (the refined flights of the bench's
    large-horizon families, drawn at random)."""
    return _draw(n, seed, 1200, (0.3, 0.1), (0.5, 0.05))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=150)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    rows = []
    for t in tasks(args.tasks, args.seed):
        ta = TaskArrays.from_tasks([t])
        a = solve_arrays(ta, None, SolverOptions(barrier="primal"))
        b = solve_arrays(ta, None, SolverOptions(barrier="primal-dual"))
        rows.append((int(a.status[0]), int(b.status[0]), float(a.objective[0]),
                     float(b.objective[0]), int(a.iterations[0]), int(b.iterations[0])))
    r = np.array(rows)
    rel = (r[:, 3] - r[:, 2]) / np.maximum(np.abs(r[:, 2]), 1e-300)
    print(f"tasks {len(r)}; status changes {int((r[:, 0] != r[:, 1]).sum())}; primal-dual "
          f"worse {int((rel > 1e-9).sum())}, better {int((rel < -1e-9).sum())}; iterations "
          f"primal {int(r[:, 4].sum())}, primal-dual {int(r[:, 5].sum())}")


if __name__ == "__main__":
    main()
