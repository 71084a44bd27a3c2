"""``bimanual calibrate`` (issue 10, item 2): the fitted files reproduce the stored table,
an interrupted fit resumes to the uninterrupted result, bad options exit 2 with one line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import bimanual
from bimanual.cli import app, main
from bimanual.studies import calibrate as cal
from tests.helpers import cli_runner

runner = cli_runner()
#: a tiny fit: seconds, not a useful calibration
TINY = {"seed": 3, "generations": 2, "popsize": 5, "single_generations": 2}


def run(*args: str):
    return runner.invoke(app, list(args))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal") / "fit"
    runs = cal.calibrate(out, **TINY)
    return out, runs[0]


def test_errors_are_log_ratios_and_failures_are_penalised():
    paper = np.array([cal.PAPER_TABLE_II[n] for n in cal.CASES])
    totals = paper * np.exp(np.linspace(-1, 1, 14)).reshape(7, 2)
    err = cal.table_errors(totals, np.full(7, 12.0))
    assert np.allclose(err, np.abs(np.linspace(-1, 1, 14)))
    survived = np.full(7, 12.0)
    survived[2] = 4  # strong coordination failed at collision 5
    err = cal.table_errors(totals, survived)
    assert err[4] == err[5] == cal.FAIL_ERROR + 8
    assert err[0] == pytest.approx(1.0)
    # a zero cost is finite, capped
    assert cal.table_errors(np.zeros((7, 2)), np.full(7, 12.0)).max() == cal.MAX_ERROR


def test_mappings_keep_the_paper_constraints():
    vals = {p.name: p.value(np.mean(p.bounds)) for p in cal.RALLY_PARAMETERS}
    maps = cal.rally_mappings(vals, {})
    low, high = maps["low-asymmetry"], maps["high-asymmetry"]
    assert low["left"]["damping"] - low["right"]["damping"] == pytest.approx(1.0)
    assert high["left"]["damping"] - high["right"]["damping"] == pytest.approx(3.0)
    weak = maps["weak-coordination"]["coordination"]["margin"]
    strong = maps["strong-coordination"]["coordination"]["margin"]
    assert weak >= strong
    assert maps["low-centering"]["coordination"]["centering"] == 0.73
    assert maps["high-centering"]["coordination"]["centering"] == 0.55
    # all seven share the initial state
    states = {(m["ball"]["position"], m["ball"]["velocity"], m["left"]["position"],
               m["right"]["velocity"]) for m in maps.values()}
    assert len(states) == 1


def test_fitted_scenarios_rerun_through_rally_reproduce_the_stored_table(tiny):
    out, result = tiny
    data = json.loads((out / "calibration.json").read_text())
    assert data["seed"] == TINY["seed"]
    rows = {(r["scenario"], r["quantity"]): r for r in data["table_ii"]["table"]}
    assert len(rows) == 14
    mean = np.mean([r["abs_ln_error"] for r in rows.values()])
    assert data["table_ii"]["mean_abs_ln_error"] == pytest.approx(mean)
    for case in cal.CASES:
        res = run("rally", str(out / "scenarios" / f"{case}.toml"), "--collisions", "12",
                  "--json")
        assert res.exit_code == 0, res.stderr
        rally = json.loads(res.stdout)
        cols = rally["collisions"]
        ok = [c for c in cols if c["status"] in ("optimal", "not_converged")]
        att = math.fsum(c["attention_cost"] for c in cols)
        ctl = math.fsum(c["control_cost"] for c in cols)
        assert rows[(case, "attention")]["ours"] == pytest.approx(att, rel=1e-9, abs=1e-12)
        assert rows[(case, "control")]["ours"] == pytest.approx(ctl, rel=1e-9, abs=1e-12)
        assert rows[(case, "attention")]["survived"] == len(ok)
    # the history is the optimiser's, one entry per objective call, never increasing
    best = [h["best"] for h in data["table_ii"]["history"]]
    assert len(best) == TINY["generations"] + 1
    assert all(b2 <= b1 for b1, b2 in zip(best, best[1:], strict=False))
    # the tasks are valid `bimanual track` inputs and give the stored §V-B numbers
    stored = {r["number"]: r["ours"] for r in data["single_collision"]["table"]}
    for name, key in (("easy", "easy"), ("hard", "hard")):
        res = run("track", str(out / f"{name}.json"), "--json")
        assert res.exit_code == 0, res.stderr
        assert json.loads(res.stdout)["cost"] == pytest.approx(stored[key], rel=1e-6)


def test_resume_after_interruption_equals_an_uninterrupted_run(tiny, tmp_path):
    out, _ = tiny
    calls = []

    def stop(call: int) -> None:
        calls.append(call)
        if len(calls) == 2:
            raise KeyboardInterrupt

    target = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        cal.calibrate(target, on_call=stop, **TINY)
    assert not (target / "calibration.json").exists()
    assert len(list((target / "state").glob("table-*.npz"))) == 2
    runs = cal.calibrate(target, **TINY)
    a = json.loads((out / "calibration.json").read_text())
    b = json.loads((target / "calibration.json").read_text())
    assert runs[0].result["table_ii"]["resumed_evaluations"] > 0
    for part in ("table_ii", "single_collision"):
        assert a[part]["parameters"] == b[part]["parameters"]
        assert a[part]["table"] == b[part]["table"]
        assert [h["best"] for h in a[part]["history"]] == [h["best"] for h in b[part]["history"]]
    for case in cal.CASES:
        assert ((out / "scenarios" / f"{case}.toml").read_text()
                == (target / "scenarios" / f"{case}.toml").read_text())


@pytest.mark.parametrize(("args", "fragment"), [
    (["--reading", "nonsense"], "--reading: unknown reading"),
    (["--reading", "foo.bar=1"], "key 'foo'"),
    (["--reading", "default", "--reading", "default"], "given twice"),
    (["--popsize", "2"], "--popsize"),
    (["--budget", "0"], "--budget"),
    (["--seed", "-1"], "--seed"),
    (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
    (["--scheduler", "nonsense"], "--scheduler"),
])
def test_bad_options_exit_2_with_one_line(tmp_path, capsys, args, fragment):
    with pytest.raises(SystemExit) as exc:  # the console script's entry point
        main(["calibrate", "--out", str(tmp_path / "o"), "--quiet", *args])
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], err
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_bad_out_and_other_settings_exit_2(tiny, tmp_path):
    out, _ = tiny
    f = tmp_path / "file"
    f.write_text("x")
    res = run("calibrate", "--out", str(f), "--quiet")
    assert res.exit_code == 2 and "--out" in res.stderr
    res = run("calibrate", "--out", str(out), "--quiet", "--seed", "4", "--popsize", "5",
              "--budget", "1")
    assert res.exit_code == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "other settings" in res.stderr


def test_packaged_calibrated_set_reproduces_its_record_and_reproduce_shows_both_sets():
    from bimanual.rally import simulate_rallies
    from bimanual.scenarios import shipped_scenarios
    from bimanual.studies.reproduce import _both_sets

    rec = cal.calibrated_record()
    stored = {(r["scenario"], r["quantity"]): r["ours"] for r in rec["table_ii"]["table"]}
    res = simulate_rallies(cal.calibrated_scenarios(), collisions=12)
    for case, r in zip(cal.CASES, res, strict=True):
        assert stored[(case, "attention")] == pytest.approx(r.totals(12)["attention"], rel=1e-9)
        assert stored[(case, "control")] == pytest.approx(r.totals(12)["control"], rel=1e-9)
    shipped = {r.config.name: r for r in simulate_rallies(shipped_scenarios(), collisions=12)}
    lines = _both_sets(shipped)
    header = next(line for line in lines if line.startswith("| scenario"))
    # the shipped set is the calibrated one (issue 10, item 3), the hand-chosen set beside it
    assert "shipped (calibrated)" in header and "hand-chosen" in header
    assert header.index("shipped (calibrated)") < header.index("hand-chosen")
    mean = lines[-1].split("|")
    assert float(mean[-4]) == pytest.approx(rec["table_ii"]["mean_abs_ln_error"], abs=5e-4)
    hand = cal.table_errors(
        np.array([[r.totals(12)["attention"], r.totals(12)["control"]]
                  for r in simulate_rallies(cal.hand_chosen_scenarios(), collisions=12)]),
        np.full(7, 12.0)).mean()
    assert float(mean[-2]) == pytest.approx(hand, abs=5e-4)


def test_every_reading_record_reproduces_its_table_and_the_shipped_fit_is_the_best():
    """The per-reading fits kept as package data (docs/calibration.md, "Every reading"): the
    same settings, each record's parameters rebuilt into scenarios reproduce its stored
    Table II, and the shipped fit is the best reading or within 0.01 of it (the issue: ship
    the best reading unless none beats the default by a clear margin)."""
    from bimanual.rally import simulate_rallies
    from bimanual.rally.scenarios import parse_scenario

    recs = cal.reading_records()
    assert set(recs) >= {"default", "constrained", "signed", "hold"}
    shipped = cal.calibrated_record()
    for name, rec in recs.items():
        assert rec["reading"]["keys"] == cal.READINGS[name]
        assert rec["seed"] == shipped["seed"] and rec["settings"]["popsize"] == 12
        assert rec["settings"]["generations"] == shipped["settings"]["generations"]
        t2 = rec["table_ii"]
        assert t2["mean_abs_ln_error"] == pytest.approx(
            np.mean([r["abs_ln_error"] for r in t2["table"]]), rel=1e-12)
    rec = recs["signed"]  # one reading end to end (seconds): parameters -> rallies -> table
    values = {k: v["value"] for k, v in rec["table_ii"]["parameters"].items()}
    maps = cal.rally_mappings(values, rec["reading"]["keys"])
    res = simulate_rallies([parse_scenario(maps[c], c) for c in cal.CASES], collisions=12)
    stored = {(r["scenario"], r["quantity"]): r["ours"] for r in rec["table_ii"]["table"]}
    for case, r in zip(cal.CASES, res, strict=True):
        assert stored[(case, "attention")] == pytest.approx(r.totals(12)["attention"], rel=1e-9)
        assert stored[(case, "control")] == pytest.approx(r.totals(12)["control"], rel=1e-9)
    best = min(r["table_ii"]["mean_abs_ln_error"] for r in recs.values())
    assert shipped["table_ii"]["mean_abs_ln_error"] <= best + 0.01


def test_refresh_table_reproduces_the_stored_table():
    """``refresh_table`` recomputes a record's Table II from its own parameters with this
    solver: for the refreshed package records it must give back the stored table (the
    record is what the code produces), and leave the fit itself alone."""
    rec = cal.reading_records()["hold"]
    new = cal.refresh_table(rec)
    for a, b in zip(rec["table_ii"]["table"], new["table_ii"]["table"], strict=True):
        assert (a["scenario"], a["quantity"]) == (b["scenario"], b["quantity"])
        assert b["ours"] == pytest.approx(a["ours"], rel=1e-9)
    assert new["table_ii"]["history"] == rec["table_ii"]["history"]
    assert new["single_collision"] == rec["single_collision"]
    assert new["table_ii"]["refreshed_with"] == bimanual.__version__
