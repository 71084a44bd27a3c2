"""§V-B claims for the single-collision tracking problem (eq. 10), Easy and Hard tasks.

Reference numbers (measured with the shipped tasks, δ = 3, N = 10, ε = 0.03, r = 1):
Easy J_pA = 67.84, σ = 0.341; Hard J_pA = 1875.8, σ = 2.068, 1-D ratio 1.777 (paper 1.82),
4-dim truncation gap 5.7 % (Hard) and 0 (Easy).
"""

from __future__ import annotations

import dataclasses
import json
from importlib import resources

import numpy as np
import pytest

import bimanual
from bimanual.studies.single_collision import (
    EXAMPLES,
    SingleCollisionReport,
    attention_spread,
    easy_task,
    hard_task,
    last_steps_fraction,
    load_example,
    one_dimensional_closed_form,
    one_dimensional_cost,
    single_collision_report,
    solver_path,
    truncation_gap,
)


@pytest.fixture(scope="module")
def report() -> SingleCollisionReport:
    return single_collision_report()


def _assert_optimal(res):
    assert res.success, f"status={res.status}, message={res.message}"


# ---------------------------------------------------------------- the tasks


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_files_use_the_strict_cli_format(name):
    text = resources.files("bimanual").joinpath("examples", f"{name}.json").read_text()
    data = json.loads(text)
    assert set(data) == {"horizon", "damping", "control_penalty", "margin", "paddle", "ball",
                         "attention_dims"}
    # r and the margin are the shipped calibration's reading's (r = 100 under its time unit)
    from bimanual.studies.calibrate import calibrated_record, record_reading

    reading = record_reading(calibrated_record())
    assert data["horizon"] == 10 and data["margin"] == reading.keys.get("margin", 0.03)
    assert data["control_penalty"] == reading.control_penalty
    assert data["attention_dims"] is None
    taskio = pytest.importorskip("bimanual.io.taskio")  # the CLI's own parser, if present
    assert taskio.parse_task_text(text) == load_example(name)


def test_unknown_example_name_raises():
    with pytest.raises(ValueError, match="easy"):
        load_example("medium")


def test_easy_ball_travels_towards_paddle_hard_flies_away():
    for task in (easy_task(), hard_task()):
        assert task.paddle_position == 0.0 and task.paddle_velocity == 0.0
        assert task.ball_position > task.paddle_position
    assert easy_task().ball_velocity < 0 < hard_task().ball_velocity
    assert abs(hard_task().ball_at_collision) > abs(easy_task().ball_at_collision)


def test_both_tasks_are_solved_and_hit(report):
    for s in report.tasks:
        _assert_optimal(s.result)
        assert abs(s.result.error) <= s.task.margin * (1 + 1e-8)
        assert s.cost > 0
        assert s.cost == pytest.approx(float(s.attention @ s.attention))


# ---------------------------------------------------------------- §V-B claims


@pytest.fixture(scope="module")
def hand_report() -> SingleCollisionReport:
    """The §V-B report of the hand-chosen Easy and Hard tasks (shipped before the
    calibrated ones, kept in ``bimanual/studies/data/hand-chosen/``)."""
    from bimanual.studies.calibrate import hand_chosen_task
    from bimanual.studies.single_collision import _task_from_mapping

    return single_collision_report(_task_from_mapping(hand_chosen_task("easy")),
                                   _task_from_mapping(hand_chosen_task("hard")))


def test_attention_concentrates_at_the_end_of_the_flight(report, hand_report):
    for rep in (report, hand_report):
        for s in rep.tasks:
            q = s.attention
            assert np.argmax(q) == q.size - 1, f"{s.name}: last entry is not the largest: {q}"
            assert s.last_two_fraction > 0.5, f"{s.name}: last two carry {s.last_two_fraction}"


@pytest.mark.parametrize("task", ["easy", "hard"])
@pytest.mark.parametrize("which", ["shipped", "hand-chosen"])
def test_attention_window_before_the_collision(report, hand_report, which, task):
    # §V-B: "there must be some window of time before the collision when the ball state is
    # tracked"; Easy's attention drops to near zero "after only two time steps"
    s = getattr(report if which == "shipped" else hand_report, task)
    assert s.attention[-2] > 0  # a window, not a single step


def test_easy_attention_drops_to_zero_two_steps_before_collision(report):
    q = report.easy.attention
    assert report.easy.last_two_fraction > 0.99
    assert np.all(q[:-2] <= 1e-6 * q[-1])


def test_hard_spread_exceeds_easy(report):
    assert report.hard.spread > report.easy.spread
    assert report.hard.spread > 1.5 * report.easy.spread  # measured: 2.07 vs 0.34
    assert report.hard.cost > report.easy.cost


def test_one_dimensional_attention_costs_more(report):
    # the 1-D point is feasible, so it never beats the optimum; it costs strictly more where
    # the optimum attends before t = N (a task whose optimum is the 1-D point ties, to rounding)
    for s in report.tasks:
        assert s.ratio_1d >= 1.0 - 1e-12
        if s.attention[-2] > 0:
            assert s.ratio_1d > 1.0
    # measured 1.777; paper 72361/39748 = 1.82
    assert report.hard.ratio_1d == pytest.approx(1.82, abs=0.15)
    assert report.hard.ratio_1d > report.easy.ratio_1d


@pytest.mark.parametrize("make", [easy_task, hard_task])
def test_one_dimensional_cost_matches_closed_form(make):
    task = make()
    assert one_dimensional_cost(task) == pytest.approx(one_dimensional_closed_form(task),
                                                       rel=1e-6)


def test_one_dimensional_closed_form_is_zero_when_ball_is_in_the_way():
    task = dataclasses.replace(easy_task(), ball_position=0.0, ball_velocity=0.0)
    assert one_dimensional_closed_form(task) == 0.0
    assert one_dimensional_cost(task) == 0.0


def test_four_dim_truncation_is_close_to_full_horizon(report):
    for s in report.tasks:
        assert s.truncation_gap_4 >= -1e-8  # truncated cost >= full cost
        assert s.truncation_gap_4 < 0.10  # measured: 0 (Easy), 0.057 (Hard)
    assert truncation_gap(hard_task(), 4) == pytest.approx(report.hard.truncation_gap_4)
    assert truncation_gap(hard_task(), 9) == pytest.approx(0.0, abs=1e-8)


def test_truncation_gap_decreases_with_more_dimensions():
    gaps = [truncation_gap(hard_task(), k) for k in (1, 2, 4, 9)]
    assert all(a >= b - 1e-8 for a, b in zip(gaps[:-1], gaps[1:], strict=True))


def test_easy_fixing_early_attention_to_zero_changes_little(report):
    # Fig. 5 caption: fixing q_p[2..8] (t = 2..N-2) to 0 does not change the Easy solution
    assert abs(report.easy.truncation_gap_2) < 1e-6
    two = bimanual.solve_tracking(dataclasses.replace(easy_task(), attention_dims=2))
    _assert_optimal(two)
    np.testing.assert_allclose(two.attention, report.easy.attention, rtol=1e-5, atol=1e-8)
    # ... while it does for the Hard task, whose window extends further back
    assert report.hard.truncation_gap_2 > 0.05


def test_collision_error_at_optimum_is_on_the_margin(report):
    for s in report.tasks:
        e = bimanual.collision_error(s.task, np.asarray(s.attention))
        assert abs(e) == pytest.approx(s.task.margin, rel=1e-6)


# ---------------------------------------------------------------- measures


def test_attention_spread_examples():
    assert attention_spread(np.zeros(9)) == 0.0
    assert attention_spread(np.r_[np.zeros(8), 5.0]) == 0.0
    assert attention_spread(np.r_[np.zeros(7), 1.0, 1.0]) == pytest.approx(0.5)
    q = np.arange(1.0, 10.0)
    t = np.arange(2, 11)
    w = q / q.sum()
    assert attention_spread(q) == pytest.approx(np.sqrt(w @ (t - w @ t) ** 2))
    assert attention_spread(3.0 * q) == pytest.approx(attention_spread(q))  # scale-free


def test_attention_spread_rejects_bad_input():
    with pytest.raises(ValueError, match="nonnegative"):
        attention_spread(np.array([1.0, -1.0]))
    with pytest.raises(ValueError, match="one-dimensional"):
        attention_spread(np.ones((2, 2)))


def test_last_steps_fraction():
    assert last_steps_fraction(np.array([1.0, 1.0, 2.0])) == pytest.approx(0.75)
    assert last_steps_fraction(np.zeros(3)) == 0.0


def test_inputs_are_not_mutated():
    q = np.array([0.0, 1.0, 2.0])
    before = q.copy()
    attention_spread(q)
    last_steps_fraction(q)
    np.testing.assert_array_equal(q, before)


def test_report_is_frozen_and_arrays_read_only(report):
    with pytest.raises(dataclasses.FrozenInstanceError):
        report.easy = report.hard  # type: ignore[misc]
    with pytest.raises(ValueError):
        report.hard.attention[0] = 1.0
    d = report.as_dict()
    assert set(d) == {"Easy", "Hard"}
    json.dumps(d)


# ---------------------------------------------------------------- Fig. 4 path


@pytest.mark.parametrize("make", [easy_task, hard_task])
def test_solver_path_ends_at_the_two_dim_optimum(make):
    path = solver_path(make())
    assert path.status == 0
    assert path.iterates.ndim == 2 and path.iterates.shape[1] == 2
    assert len(path.iterates) >= 2
    assert np.all(path.iterates >= 0)
    two = bimanual.solve_tracking(dataclasses.replace(make(), attention_dims=2))
    np.testing.assert_allclose(path.optimum, two.attention[-2:], rtol=1e-6)
    np.testing.assert_allclose(path.iterates[-1], path.optimum)
    # iterates stay feasible (interior point): |E| <= eps along the path
    full = dataclasses.replace(make(), attention_dims=None)
    for w in path.iterates:
        q = np.r_[np.zeros(full.horizon - 3), w]
        assert abs(bimanual.collision_error(full, q)) <= full.margin * (1 + 1e-8)
    # Fig. 4 caption: the value at N-1 is much lower than the value at N
    assert path.optimum[0] < path.optimum[1]
