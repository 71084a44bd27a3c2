r"""The bench's task sets: random tracking tasks that need attention (eq. 10) and opposing
paddles (eq. 24), the distribution of :mod:`bimanual.bench.suite`'s module docstring; a
flight refined to more steps (:func:`scaled_task`) and the task families over the horizon
(:func:`horizon_families`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from ..config import Coordination, TrackingTask
from ..model.dynamics import paddle_matrices

__all__ = ["random_tasks", "random_coordinations", "scaled_task", "example_task",
           "REFINED_FLIGHTS", "horizon_families"]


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


def scaled_task(task: TrackingTask, horizon: int) -> TrackingTask:
    r"""The flight of ``task`` (given at ``N = 10``) discretised with ``horizon`` steps.

    One step lasts ``10/N`` of the original step, so every per-step rate is scaled by
    ``s = 10/N``: ball velocity, paddle velocity and damping (``δ`` is per step). Positions,
    the margin ``ε`` and ``r`` are unchanged. The flight lasts ``N`` steps of ``10/N``
    (``t = 1`` is one step after the last collision), i.e. the same duration; the initial
    states at ``t = 1`` are kept, so the ball at the collision differs by less than one
    original step of its motion. ``r`` is not rescaled: the LQ trade-off of eq. (9) is per
    step, so this is the same *flight*, not exactly the same optimisation (the optimal
    attention changes with ``N``).
    """
    s = 10.0 / horizon
    return TrackingTask(horizon=horizon, damping=task.damping * s,
                        control_penalty=task.control_penalty, margin=task.margin,
                        paddle_position=task.paddle_position,
                        paddle_velocity=task.paddle_velocity * s,
                        ball_position=task.ball_position, ball_velocity=task.ball_velocity * s)



def example_task() -> TrackingTask:
    """The shipped example task ``bimanual/examples/task.json`` (the ``bimanual track`` demo)."""
    from importlib import resources

    from ..io.taskio import parse_task_text

    text = resources.files("bimanual").joinpath("examples", "task.json").read_text("utf-8")
    return parse_task_text(text, "examples/task.json")


def _flight(paddle_position: float, paddle_velocity: float, ball_position: float,
            ball_velocity: float, damping: float = 1.0) -> TrackingTask:
    return TrackingTask(horizon=10, damping=damping, control_penalty=1.0, margin=0.03,
                        paddle_position=paddle_position, paddle_velocity=paddle_velocity,
                        ball_position=ball_position, ball_velocity=ball_velocity)


#: The 10-step flights refined by :func:`scaled_task` in :func:`horizon_families`.
REFINED_FLIGHTS: dict[str, tuple[TrackingTask, str]] = {
    "refined-toward": (_flight(0.0, 0.0, 0.6, -0.04, 0.5),
                       "ball at 0.6 m moving toward the paddle at 0 (-0.04 m per N=10 step, "
                       "damping 0.5), ends 0.24 m above it"),
    "refined-away": (_flight(0.2, 0.0, 0.0, -0.04, 1.0),
                     "ball at 0 moving away from the paddle at 0.2 m (-0.04 m per N=10 step), "
                     "ends 0.56 m below it"),
    "wrong-way": (_flight(0.0, -0.1, 0.3, 0.02, 2.0),
                  "paddle already moving the wrong way (-0.1 m per N=10 step, damping 2) while "
                  "the ball at 0.3 m rises (+0.02 m per N=10 step)"),
}


def horizon_families() -> dict[str, tuple[Callable[[int], TrackingTask], str]]:
    """Task families over the horizon ``N``: name -> (``N`` -> task, description).

    * ``example-horizon``: the shipped example task with ``horizon = N`` (a longer flight: the
      ball keeps its per-step velocity for ``N`` steps);
    * ``example-refined``: the example's 10-step flight refined to ``N`` steps
      (:func:`scaled_task`: per-step rates scaled by ``10/N``, the same physical flight);
    * the flights of :data:`REFINED_FLIGHTS` refined the same way.
    """
    ex = example_task()
    fams: dict[str, tuple[Callable[[int], TrackingTask], str]] = {
        "example-horizon": (lambda n: dataclasses.replace(ex, horizon=int(n)),
                            "examples/task.json with horizon N (per-step rates unchanged)"),
        "example-refined": (lambda n: scaled_task(ex, int(n)),
                            "examples/task.json's 10-step flight refined to N steps (ball at "
                            "0.3 m moving away from the paddle at 0)"),
    }
    for name, (base, desc) in REFINED_FLIGHTS.items():
        fams[name] = ((lambda b: (lambda n: scaled_task(b, int(n))))(base),
                      f"{desc}; refined to N steps")
    return fams

