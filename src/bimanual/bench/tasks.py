r"""The bench's random task sets (the distribution of :mod:`bimanual.bench.suite`'s module
docstring): tracking tasks that need attention (eq. 10) and opposing paddles (eq. 24)."""

from __future__ import annotations

import numpy as np

from ..config import Coordination, TrackingTask
from ..model.dynamics import paddle_matrices

__all__ = ["random_tasks", "random_coordinations"]


def _zero_input_miss(task: TrackingTask) -> float:
    """``z_N``: ball position at ``t = N`` minus the coasting paddle's position (m)."""
    a, _ = paddle_matrices(float(task.damping))
    x = np.linalg.matrix_power(a, task.horizon - 1) @ task.paddle_state
    return float(task.ball_at_collision - x[1])


def random_tasks(rng: np.random.Generator, count: int, horizon: int = 10) -> list[TrackingTask]:
    """``count`` random tracking tasks that need attention (``|z_N| > margin``).

    The distribution is the one of the module docstring; rejected draws are redrawn.
    """
    out: list[TrackingTask] = []
    while len(out) < count:
        d, pp, pv, bp, bv = (rng.uniform(0.2, 4.0), rng.normal(0, 0.5), rng.normal(0, 0.2),
                             rng.normal(0, 0.5), rng.normal(0, 0.1))
        t = TrackingTask(horizon=horizon, damping=float(d), control_penalty=1.0, margin=0.03,
                         paddle_position=float(pp), paddle_velocity=float(pv),
                         ball_position=float(bp), ball_velocity=float(bv))
        if abs(_zero_input_miss(t)) > t.margin:
            out.append(t)
    return out


def random_coordinations(rng: np.random.Generator, count: int) -> list[Coordination]:
    """``count`` random opposing paddles (module docstring)."""
    return [Coordination(damping=float(rng.uniform(0.2, 4.0)), control_penalty=1.0,
                         position=float(rng.normal(0, 0.5)), margin=0.03, centering=1.0)
            for _ in range(count)]
