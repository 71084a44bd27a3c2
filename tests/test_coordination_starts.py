"""``SolverOptions.coordination_starts``: eq. (24) from the start rule's start only (the
rally simulator's default, :data:`bimanual.rally.simulator.RALLY_OPTIONS`) or also from the
tracking optimum and the coordination start (the default of the solve functions)."""

from __future__ import annotations

import numpy as np
import pytest

from bimanual import Coordination, SolverOptions, TrackingTask, solve_attention
from bimanual.attention import method
from bimanual.bench.reference import ReferenceData
from bimanual.rally import simulator
from bimanual.rally.scenarios import load_scenario
from bimanual.results import Status

ONE_START = SolverOptions(coordination_starts=False)

#: a random task of benchmarks/compare.py's large-|z| family (found with seed 3) on which the
#: extra starts reach an optimum on the other side, less than half as costly
HARD = (TrackingTask(horizon=10, damping=0.31531482911739056, control_penalty=1.0,
                     margin=0.03, paddle_position=2.0046272025513825,
                     paddle_velocity=-0.44322997158029354, ball_position=-1.45860116219932,
                     ball_velocity=0.44126948372824193),
        Coordination(damping=0.9873264387078047, control_penalty=1.0,
                     position=0.045758351641176094, margin=0.03, centering=1.0))


@pytest.mark.parametrize("bad", ["no", 1, None, 0.0])
def test_the_option_is_a_boolean(bad):
    with pytest.raises(ValueError, match="SolverOptions.coordination_starts must be True or"):
        SolverOptions(coordination_starts=bad)


def test_a_numpy_boolean_is_taken_as_a_boolean():
    opts = SolverOptions(coordination_starts=np.bool_(False))
    assert opts.coordination_starts is False
    assert method._CST == 10  # the settings entry the method reads
    assert opts.settings()[10] == 0.0 and SolverOptions().settings()[10] == 1.0


def _point(res) -> np.ndarray:
    return np.append(res.attention, res.velocity_attention)


def test_the_extra_starts_find_the_cheaper_optimum_of_a_hard_task():
    task, coord = HARD
    every = solve_attention(task, coord)
    one = solve_attention(task, coord, options=ONE_START)
    assert every.status is Status.OPTIMAL and one.status is Status.OPTIMAL
    assert every.objective < 0.5 * one.objective
    # both points checked by the reference's own formulas (not the method's kernel): each is
    # feasible and has the objective the solver reports
    ref = ReferenceData(task, coord)
    for res in (every, one):
        w = _point(res)
        assert ref.feasible(w)
        assert ref.objective(w) == pytest.approx(res.objective, rel=1e-9)


def test_a_rally_solves_with_one_start_unless_told_otherwise(monkeypatch):
    seen = []
    solve = simulator.solve_arrays

    def spy(tasks, coords=None, options=None):
        seen.append(options)
        return solve(tasks, coords, options)

    monkeypatch.setattr(simulator, "solve_arrays", spy)
    config = load_scenario("strong-coordination")
    default = simulator.simulate_rally(config, collisions=12)
    assert seen and all(o is simulator.RALLY_OPTIONS for o in seen)
    assert simulator.RALLY_OPTIONS.coordination_starts is False
    seen.clear()
    every = simulator.simulate_rally(config, collisions=12, options=SolverOptions())
    assert seen and all(o.coordination_starts for o in seen)
    # on the shipped scenario both give the same rally (docs/paper-mapping.md, deviations)
    assert default.ended == every.ended
    assert len(default.collisions) == len(every.collisions) == 12
    for a, b in zip(default.collisions, every.collisions, strict=True):
        assert a.status == b.status == "optimal"
        assert a.solution.objective == pytest.approx(b.solution.objective, rel=1e-7)
        assert a.error == pytest.approx(b.error, rel=1e-7, abs=1e-12)


def test_the_other_readings_always_run_every_start():
    """Only the clamped estimate (the default reading) was measured with one start. Under the
    signed reading the extra starts matter (the shipped signed calibration record's
    high-centering rally: one start moves its 12-collision attention total by -5.5 %), so a
    rally under it is the same whichever options the rally passes."""
    from bimanual.rally.scenarios import parse_scenario
    from bimanual.studies import calibrate as cal

    rec = cal.reading_records()["signed"]
    values = {k: v["value"] for k, v in rec["table_ii"]["parameters"].items()}
    maps = cal.rally_mappings(values, rec["reading"]["keys"])
    config = parse_scenario(maps["high-centering"], "high-centering")
    assert config.estimate == "signed"
    default = simulator.simulate_rally(config, collisions=12)
    every = simulator.simulate_rally(config, collisions=12, options=SolverOptions())
    assert [c.solution.objective for c in default.collisions] == [
        c.solution.objective for c in every.collisions]
    stored = {(r["scenario"], r["quantity"]): r["ours"] for r in rec["table_ii"]["table"]}
    assert default.totals(12)["attention"] == pytest.approx(
        stored[("high-centering", "attention")], rel=1e-9)
