"""Result types (bimanual.results): Status as a string, compact reprs, and not-converged
solves as Python warnings of their own category, visible by default and silenceable."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import warnings

import numpy as np
import pytest

import bimanual
import bimanual.attention.problems as problems
import bimanual.rally.simulator as rally
from bimanual.rally.scenarios import load_scenario
from bimanual.results import BatchResult, NotConvergedWarning, RallyResult, Status


def _unconverged(solve):
    """Wrap a batch solve so that its first task reports status 2 (not converged)."""
    def wrapped(*args, **kwargs):
        res = solve(*args, **kwargs)
        status = res.status.copy()
        status[0] = Status.NOT_CONVERGED.code
        return dataclasses.replace(res, status=status)
    return wrapped


# ---------------------------------------------------------------- Status


def test_status_is_its_string_and_keeps_code_label_and_message():
    assert Status.OPTIMAL == "optimal" and "infeasible" == Status.INFEASIBLE
    assert Status.NOT_CONVERGED != "optimal"
    assert str(Status.NOT_CONVERGED) == f"{Status.NOT_CONVERGED}" == "not_converged"
    assert json.dumps({"status": Status.OPTIMAL}) == '{"status": "optimal"}'
    assert Status("infeasible") is Status.INFEASIBLE
    assert [s.code for s in Status] == [0, 1, 2]
    assert [s.label for s in Status] == ["optimal", "infeasible", "not_converged"]
    assert all(s.default_message.endswith(".") for s in Status)
    assert Status.from_code(np.int64(1)) is Status.INFEASIBLE
    assert Status.from_code(7) is Status.NOT_CONVERGED  # an unknown code is not a success


def test_a_solved_status_compares_equal_to_its_label():
    res = bimanual.solve_tracking(bimanual.TrackingTask(ball_position=0.3))
    assert res.status == "optimal" and res.status is Status.OPTIMAL
    assert res.to_dict()["status"] == "optimal"


def test_batch_result_lives_in_results_and_the_batch_module_reexports_it():
    from bimanual.attention import batch

    assert batch.BatchResult is BatchResult and not hasattr(batch, "STATUS_CODES")
    assert rally.RallyResult is RallyResult


# ---------------------------------------------------------------- reprs


def test_reprs_are_a_few_lines_at_most():
    res = rally.simulate_rally(load_scenario("strong-coordination"), collisions=12)
    text = repr(res)
    assert len(text) < 200 and "\n" not in text and "strong-coordination" in text
    assert "ended='completed'" in text and "collisions=12" in text
    rec = repr(res.collisions[0])
    assert len(rec) < 200 and "index=1" in rec and "side='right'" in rec
    assert "<div" in res._repr_html_()
    long = bimanual.solve_tracking(bimanual.TrackingTask(horizon=400, ball_position=0.3))
    assert long.attention.size == 399 and len(repr(long)) < 300
    tasks = [bimanual.TrackingTask(ball_position=0.01 * i) for i in range(30)]
    arrays = bimanual.config.TaskArrays.from_tasks(tasks)
    from bimanual.attention.batch import solve_arrays

    batch = solve_arrays(arrays)
    assert repr(batch) == "BatchResult(tasks=30, horizon=10, attention_dims=9, optimal=30)"
    assert batch.labels() == ["optimal"] * 30


def test_every_result_type_has_a_short_repr_and_html():
    """Every result type of this module prints in a few terminal lines (REPR_CHARS, one
    line) whatever it holds, and has a Jupyter view (well-formed HTML)."""
    import xml.etree.ElementTree as ET

    from bimanual._tables import REPR_CHARS
    from bimanual.results import (
        AttentionResult,
        CollisionRecord,
        EstimateSamples,
        ExactComparison,
        SingleCollisionReport,
        SolverPath,
        TaskSummary,
    )
    from bimanual.studies.single_collision import single_collision_report, solver_path

    report = single_collision_report()
    path = solver_path(report.hard.task)
    big = 5000  # arrays far longer than numpy's own summarising threshold
    samples = EstimateSamples(
        scenario=np.repeat(["a", "b"], big // 2), start=np.arange(big) % 7,
        collision=np.arange(big), estimate=np.linspace(0.0, 2.0, big),
        one_dimensional=np.ones(big), tracking_optimum=np.ones(big),
        next_attention=np.ones(big), status_1d=np.zeros(big, int), status=np.zeros(big, int))
    cmp = ExactComparison(rows=[{"x": i} for i in range(200)], claims={"clamped": [1] * 50,
                          "exact": []}, random=[{}] * 30, first=12, collisions=40, count=200,
                          seed=2024)
    rec = rally.simulate_rally(load_scenario("strong-coordination"), collisions=3).collisions[1]
    objects = {SingleCollisionReport: report, TaskSummary: report.easy, SolverPath: path,
               EstimateSamples: samples, ExactComparison: cmp, CollisionRecord: rec,
               AttentionResult: report.hard.result}
    for cls, obj in objects.items():
        assert isinstance(obj, cls)
        text = repr(obj)
        assert len(text) <= REPR_CHARS and "\n" not in text, (cls, text)
        assert text.startswith(cls.__name__ + "(")
        root = ET.fromstring(obj._repr_html_() if cls is not SingleCollisionReport else
                             f"<div>{obj._repr_html_()}</div>")
        assert cls.__name__ in "".join(root.itertext()) or cls is SingleCollisionReport
    assert f"easy_cost={report.easy.cost:.6g}" in repr(report)
    assert "samples=5000" in repr(samples) and "scenarios=2" in repr(samples)
    assert "rallies=14" in repr(samples)  # (scenario, start) pairs
    assert f"iterates={len(path.iterates)}" in repr(path) and "status='optimal'" in repr(path)
    assert "estimates='clamped, exact'" in repr(cmp)
    assert "TaskSummary" in report._repr_html_() and f"{report.hard.name} task" in report._repr_html_()


# ---------------------------------------------------------------- derived fields


def _tasks(rng, count):
    return [bimanual.TrackingTask(damping=float(rng.uniform(0.2, 4.0)),
                                  paddle_position=float(rng.normal(0, 0.5)),
                                  ball_position=float(rng.normal(0, 0.5)),
                                  ball_velocity=float(rng.normal(0, 0.1)),
                                  max_attention=None if i % 3 else 0.5)
            for i in range(count)]


def test_derived_fields_are_the_tasks_own_whenever_they_are_read(rng):
    """cost, error, control_cost and kkt_residual (computed on first access) are
    q_p^T q_p, e_1^T xi_p[N] - x_p[N] and r u^T u of each result, read before or after the
    others, from a single solve or a batch, and the same in BatchResult.result(i)."""
    tasks = _tasks(rng, 12)
    many = bimanual.solve_many(tasks)
    single = [bimanual.solve_tracking(t) for t in tasks]
    for t, a, b in zip(tasks, many, single, strict=True):
        for res in (a, b):
            q, u = res.attention, res.control
            assert res.cost == pytest.approx(float(q @ q), rel=1e-12, abs=1e-300)
            assert res.control_cost == pytest.approx(t.control_penalty * float(u @ u),
                                                      rel=1e-12, abs=1e-300)
            assert res.error == pytest.approx(t.ball_at_collision - res.paddle_position[-1],
                                              abs=1e-12)
            assert np.isfinite(res.kkt_residual) and res.kkt_residual >= 0.0
        fields = ("cost", "error", "control_cost", "kkt_residual", "objective")
        assert [getattr(b, f) for f in fields] == pytest.approx(
            [getattr(a, f) for f in fields], rel=1e-12, abs=1e-12)
        assert b.status is a.status and b.message == a.message
    from bimanual.attention.batch import solve_task_columns
    from bimanual.config import task_columns

    cols = task_columns(*tasks[:4])
    batch = solve_task_columns(10, 9, cols, None)
    cols[:] = np.nan  # the caller reuses its columns: the batch keeps the tasks it solved
    assert np.all(np.isfinite(batch.error)) and np.all(np.isfinite(batch.control_cost))
    for i in range(4):
        assert batch.result(i).to_dict() == batch.results()[i].to_dict()


def test_a_result_pickles_and_copies_with_its_values_alone(rng):
    """A result of a large batch pickles to its own values (not its batch's), and a copy
    holds every field."""
    import copy
    import pickle

    tasks = _tasks(rng, 300)
    res = bimanual.solve_many(tasks)
    one = pickle.dumps(res[7])
    assert len(one) < 4_000  # one task's arrays of 9 entries, not 300 tasks' columns
    back = pickle.loads(one)
    assert back.to_dict() == res[7].to_dict() and back.status is Status.OPTIMAL
    dup = copy.deepcopy(bimanual.solve_tracking(tasks[0]))
    assert dup.to_dict() == res[0].to_dict()
    assert dataclasses.replace(res[1], iterations=0).cost == res[1].cost


# ---------------------------------------------------------------- not converged


def test_solve_many_warns_once_naming_the_count_and_the_first_task(monkeypatch):
    monkeypatch.setattr(problems, "solve_task_columns", _unconverged(problems.solve_task_columns))
    tasks = [bimanual.TrackingTask(ball_position=0.3), bimanual.TrackingTask(ball_position=0.4)]
    with pytest.warns(NotConvergedWarning) as caught:
        res = bimanual.solve_many(tasks)
    assert [r.status.label for r in res] == ["not_converged", "optimal"]
    assert len(caught) == 1
    text = str(caught[0].message)
    assert text.startswith("solve_many: 1 of 2 solves not converged (first: task 0 after ")
    assert res[0].message in text  # the result's own message, naming the option
    assert caught[0].filename == __file__  # it points at the caller's line


def test_rally_warns_once_per_run_naming_the_first_collision(monkeypatch):
    monkeypatch.setattr(rally, "solve_arrays", _unconverged(rally.solve_arrays))
    with pytest.warns(NotConvergedWarning) as caught:
        res = rally.simulate_rally(load_scenario("strong-coordination"), collisions=3)
    assert len(caught) == 1
    text = str(caught[0].message)
    assert text.startswith("simulate_rallies: 3 of 3 solves not converged (first: rally "
                           "'strong-coordination', collision 1 (right paddle) after ")
    assert [c.status for c in res.collisions] == ["not_converged"] * 3
    assert np.isfinite(res.totals()["attention"])
    assert caught[0].filename == __file__


def test_converged_solves_warn_nothing_and_the_warning_can_be_silenced(monkeypatch):
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        bimanual.solve_many([bimanual.TrackingTask(ball_position=0.3)])
        rally.simulate_rally(load_scenario("strong-coordination"), collisions=2)
    assert not [w for w in seen if issubclass(w.category, NotConvergedWarning)]
    monkeypatch.setattr(problems, "solve_task_columns", _unconverged(problems.solve_task_columns))
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        warnings.filterwarnings("ignore", category=bimanual.NotConvergedWarning)
        res = bimanual.solve_many([bimanual.TrackingTask(), bimanual.TrackingTask()])
    assert res[0].status is Status.NOT_CONVERGED and not seen


def test_not_converged_is_visible_by_default_in_a_fresh_interpreter():
    code = ("import dataclasses, bimanual, bimanual.attention.problems as p\n"
            "solve = p.solve_task_columns\n"
            "def bad(*a, **k):\n"
            "    r = solve(*a, **k); s = r.status.copy(); s[0] = 2\n"
            "    return dataclasses.replace(r, status=s)\n"
            "p.solve_task_columns = bad\n"
            "t = bimanual.TrackingTask(ball_position=0.3)\n"
            "bimanual.solve_many([t, t], options=bimanual.SolverOptions(backend='python'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert "NotConvergedWarning: solve_many: 1 of 2 solves not converged" in out.stderr
    assert issubclass(bimanual.NotConvergedWarning, UserWarning)
