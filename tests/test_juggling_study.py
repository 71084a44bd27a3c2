"""The juggling study (:mod:`bimanual.studies.juggling`): with one ball its numbers and
verdicts are the paper's rally and single-ball claims (:mod:`bimanual.studies.claims`,
computed from :func:`bimanual.rally.simulator.simulate_rally`); with two balls the shares of
a plan's attention add up to one and the capacity brackets where the rally fails."""

from __future__ import annotations

import pytest

from bimanual.rally.scenarios import load_scenario
from bimanual.rally.simulator import simulate_rally
from bimanual.studies import claims
from bimanual.studies.juggling import juggling_study, report_lines, spread_offsets


@pytest.fixture(scope="module")
def study():
    return juggling_study(balls=(1, 2), starts=4, capacities=(1.0, 1e4))


def test_one_ball_is_the_paper(study):
    ref = simulate_rally(load_scenario("strong-coordination"))
    tot = ref.totals(40)
    s = study["shipped"][1]
    assert s["hits"] == len(ref.collisions) and s["ended"] == ref.ended
    assert s["attention"] == pytest.approx(tot["attention"], rel=1e-9)
    assert s["control"] == pytest.approx(tot["control"], rel=1e-9)
    names = ("no-coordination", "strong-coordination", "low-asymmetry", "high-asymmetry",
             "low-centering", "high-centering", "weak-coordination")
    rallies = {n: simulate_rally(load_scenario(n)) for n in names}
    verdicts = {c.key: c.held for c in claims.rally_claims(rallies)}
    mine = {f["finding"]: f["held"] for f in study["findings"] if f["balls"] == 1}
    none, strong = rallies["no-coordination"].totals(12), rallies["strong-coordination"].totals(12)
    assert mine["coordination lowers cost"] == (strong["attention"] < none["attention"]
                                                and strong["control"] < none["control"])
    assert mine["handedness: the less agile left hand gets more attention"] == \
        verdicts["left-hand-more-attention"]
    assert mine["centering removes the drift"] == verdicts["centering-removes-drift"]
    assert study["division"][1] == [1.0]


def test_two_balls(study):
    shares = study["division"][2]
    assert sum(shares) == pytest.approx(1.0, rel=1e-12)
    cap = study["capacity"][2]
    assert cap["fails_up_to"] == 1.0  # a capacity of 1 cannot meet the first margin
    assert study["shipped"][2]["offsets"] == list(spread_offsets(2, 10)) == [0, 5]
    assert 0.0 <= study["survival"][2]["fraction"] <= 1.0
    assert len(study["offsets"]) == 9 + 36  # (0, a) and (0, a, b) with 0 < a < b < 10
    assert study["offsets"]["[0, 5]"]["hits"] == study["shipped"][2]["hits"]
    lines = "\n".join(report_lines(study, "juggling_division.png"))
    assert "## Juggling" in lines and "| 2 | [0, 5] |" in lines


def test_division_figure(study):
    from bimanual.figures.juggling import division_figure

    fig = division_figure(study, "t")
    assert len(fig.axes) == 2


def test_every_k_plays_the_same_random_starts(study):
    # the K-ball starts are the first K balls of one draw per start, whichever K the study
    # runs: two balls alone meet the same starts as two balls after one ball
    alone = juggling_study(balls=(2,), starts=4, capacities=())
    assert alone["survival"][2] == study["survival"][2]
    assert alone["division"][2] == study["division"][2]
    assert alone["profiles"][2] == study["profiles"][2]


@pytest.mark.parametrize(("flag", "juggling"), [([], True), (["--no-juggling"], False)])
def test_reproduce_runs_the_juggling_section_unless_told_not_to(monkeypatch, tmp_path, flag,
                                                               juggling):
    import typer
    from helpers import cli_runner

    from bimanual.cli import app
    from bimanual.studies import reproduce

    seen = {}

    def check_out(out, **kw):  # stops the command before any work, with what it was given
        seen.update(kw)
        raise typer.Exit(0)

    monkeypatch.setattr(reproduce, "check_out", check_out)
    res = cli_runner().invoke(app, ["reproduce", "--out", str(tmp_path / "o"), *flag])
    assert res.exit_code == 0, res.output
    assert seen["juggling"] is juggling
    files = reproduce.planned_files(animations=False, robustness_count=0, coupling=False,
                                    juggling=juggling)
    assert ("juggling.md" in files) is juggling and ("juggling.json" in files) is juggling
