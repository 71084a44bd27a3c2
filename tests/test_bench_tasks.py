"""Tests of :mod:`bimanual.bench.tasks`: the bench's seeded random tasks, a flight refined to
more steps, and the task families over the horizon."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bimanual.bench import reference
from bimanual.bench.tasks import (
    _zero_input_miss,
    example_task,
    horizon_families,
    random_tasks,
    scaled_task,
)


def test_horizon_families_are_the_described_flights():
    fams = horizon_families()
    ex = example_task()
    assert fams["example-horizon"][0](100) == dataclasses.replace(ex, horizon=100)
    assert fams["example-refined"][0](100) == scaled_task(ex, 100)
    assert fams["refined-toward"][0](10).ball_velocity < 0 < fams["refined-toward"][0](10).ball_position
    w = fams["wrong-way"][0](50)
    assert w.paddle_velocity < 0 and _zero_input_miss(w) > 0  # moving away from the ball


def test_task_sets():
    tasks = random_tasks(np.random.default_rng(0), 15)
    assert tasks == random_tasks(np.random.default_rng(0), 15)  # seeded
    for t in tasks:
        data = reference.ReferenceData(t)
        assert _zero_input_miss(t) == pytest.approx(data.z[data.i_err], abs=1e-12)
        assert abs(_zero_input_miss(t)) > t.margin
        assert t.horizon == 10 and t.attention_dims is None and t.control_penalty == 1.0


def test_scaled_task_is_the_same_flight():
    t = random_tasks(np.random.default_rng(1), 1)[0]
    s = scaled_task(t, 40)
    assert s.horizon == 40 and s.margin == t.margin
    assert s.damping * 40 == pytest.approx(t.damping * 10)
    assert s.ball_velocity * 40 == pytest.approx(t.ball_velocity * 10)
    assert s.paddle_velocity * 40 == pytest.approx(t.paddle_velocity * 10)
    # the ball at the collision agrees to within one old step of ball motion (t = 1 is one
    # step after the last collision, and that step is shorter at N = 40)
    assert abs(s.ball_at_collision - t.ball_at_collision) <= abs(t.ball_velocity) + 1e-12
