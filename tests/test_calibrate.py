"""``bimanual calibrate``: the physical regime (bounds, workspace feasibility), the readings,
the objectives; the fitted files reproduce the stored tables through ``bimanual rally``; an
interrupted fit resumes to the uninterrupted result; the shipped scenarios are the rule's
choice and stay inside the workspace; bad options exit 2 with one line."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from bimanual.cli import app, main
from bimanual.rally import simulate_rallies
from bimanual.scenarios import shipped_scenarios
from bimanual.studies import calibrate as cal
from bimanual.studies import calibration_study as cs
from tests.helpers import cli_runner

runner = cli_runner()
#: a tiny fit: seconds, not a useful calibration
TINY = {"seed": 3, "generations": 2, "popsize": 5, "single_generations": 2}
#: stored totals against a rerun: the solver's tolerance is 1e-9 relative per collision, and
#: twelve collisions of a rally amplify a perturbation by at most the return map's growth
#: (up to about 2 per return map without coordination), so 1e-6 relative holds with margin
REL = 1e-6


def run(*args: str):
    return runner.invoke(app, list(args))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal") / "fit"
    runs = cal.calibrate(out, readings=["time-unit"], **TINY)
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
    assert cal.table_errors(np.zeros((7, 2))).max() == cal.MAX_ERROR  # a zero cost: capped


def test_hits_term_is_zero_when_hits_2_to_12_carry_a_fifth():
    paper = np.array([cal.PAPER_TABLE_II[n] for n in cal.CASES])
    assert np.all(cal.hits_errors(0.2 * paper) == 0.0)
    assert np.all(cal.hits_errors(0.5 * paper) == 0.0)
    tenth = cal.hits_errors(0.02 * paper)  # a tenth of the fifth: ln 10 each
    assert np.allclose(tenth, math.log(10.0))


def test_an_infeasible_candidate_ranks_below_every_feasible_one():
    """A rally that leaves the workspace (or fails) within its window makes the candidate
    infeasible: its objective is above the worst feasible one, whatever its Table II."""
    paper = np.array([cal.PAPER_TABLE_II[n] for n in cal.CASES]).ravel()
    windows = np.array([cal.WINDOWS[c] for c in cal.CASES], dtype=float)
    perfect = np.concatenate([paper, 0.5 * paper, windows])
    worst = np.concatenate([np.full(14, 1e-300), np.zeros(14), windows])
    failed = perfect.copy()
    failed[28 + 2] = 39.0  # strong coordination out of the workspace at collision 40
    f = cal.rally_objective(np.array([perfect, worst, failed]))
    assert f[0] == pytest.approx(0.0, abs=1e-12)
    assert f[1] == pytest.approx(cal.MAX_ERROR)
    assert cal.INFEASIBLE < f[2] < cal.INFEASIBLE + 1 and f[2] > f[1]


def test_parameters_live_in_the_physical_regime():
    for limit in (0.65, 1.0, 3.0):
        for name in ("default", "per-case", "time-unit"):
            ps = {p.name: p for p in cal.rally_parameters(cal.READINGS[name], limit)}
            for key in ("ball.position", "left.position", "right.position"):
                assert (ps[key].lower, ps[key].upper) == (-limit, limit)
            assert ps["ball.velocity"].upper == pytest.approx(2 * limit / 9)
            for key in ("damping", "low.right_damping", "high.right_damping"):
                assert ps[key].upper == cal.DAMPING_MAX == 1.0
            assert ("none.damping" in ps) == (name == "per-case")
            assert not any("velocity" in k and k != "ball.velocity" for k in ps)
    single = {p.name: p for p in cal.single_parameters(1.0)}
    assert single["easy.ball.velocity"].upper == 0.0 and single["hard.ball.velocity"].lower == 0


def test_a_fit_at_a_physical_bound_is_reported_binding_and_at_a_search_bound_widen():
    """A value within 2 % of a bound the physical regime sets (the workspace, a second-order
    paddle, weak >= strong) is reported as binding with that reason; one at the end of a
    search range (the smallest damping, either end of ``margin.strong``) asks to widen it;
    values inside report nothing."""
    params = cal.rally_parameters(cal.READINGS["time-unit"], 1.0)
    names = [p.name for p in params]
    inside = np.array([np.mean(p.bounds) for p in params])
    assert cal.bound_notes(params, inside) == []

    def note(name: str, t: float) -> str:
        u = inside.copy()
        p = params[names.index(name)]
        lo, hi = p.bounds
        u[names.index(name)] = lo + t * (hi - lo)
        (line,) = cal.bound_notes(params, u)
        return line

    assert note("ball.position", 0.99) == (
        "ball.position at its upper bound 1 (binding: the workspace [-1, 1] m)")
    assert "lower bound -1 (binding: the workspace" in note("right.position", 0.005)
    assert "binding: the paper's labels" in note("margin.weak_ratio", 0.01)
    assert "binding: a second-order paddle" in note("damping", 0.995)
    for name, t in (("damping", 0.0), ("margin.strong", 1.0), ("margin.weak_ratio", 1.0)):
        assert note(name, t).endswith("(not binding: the search range ends, widen it)")
    assert cal.bound_notes(params, np.where(np.arange(len(params)) == 0, 0.95, inside)) == []


def test_the_shipped_fit_has_no_parameter_at_a_bound_that_is_not_binding():
    """Every parameter of the shipped fit within 2 % of a bound is at a physical bound
    (reported binding, with its reason); its record stores the same notes as this version
    computes from its values."""
    rec = cal.calibrated_record()
    notes = cal.record_bound_notes(rec)
    for part in ("table_ii", "single_collision"):
        assert notes[part] == rec[part]["at_bounds"]
        assert all("(binding: " in line for line in notes[part]), notes[part]


def test_mappings_keep_the_paper_constraints():
    for name, diffs, r in (("default", (1.0, 3.0), 1.0), ("time-unit", (0.1, 0.3), 100.0)):
        reading = cal.READINGS[name]
        vals = {p.name: p.value(np.mean(p.bounds)) for p in cal.rally_parameters(reading)}
        maps = cal.rally_mappings(vals, reading, limit=0.65)
        low, high = maps["low-asymmetry"], maps["high-asymmetry"]
        assert low["left"]["damping"] - low["right"]["damping"] == pytest.approx(diffs[0])
        assert high["left"]["damping"] - high["right"]["damping"] == pytest.approx(diffs[1])
        assert maps["weak-coordination"]["coordination"]["margin"] >= maps[
            "strong-coordination"]["coordination"]["margin"]
        assert maps["low-centering"]["coordination"]["centering"] == 0.73
        assert maps["high-centering"]["coordination"]["centering"] == 0.55
        for m in maps.values():  # one initial state, paddles at rest, inside the workspace
            assert m["left"]["velocity"] == m["right"]["velocity"] == 0.0
            assert m["left"]["control_penalty"] == m["right"]["control_penalty"] == r
            assert m["workspace"]["limit"] == 0.65 and "max_attention" not in m
        states = {(m["ball"]["position"], m["ball"]["velocity"], m["left"]["position"],
                   m["right"]["position"]) for m in maps.values()}
        assert len(states) == 1
    per = cal.READINGS["per-case"]
    vals = {p.name: p.value(np.mean(p.bounds)) for p in cal.rally_parameters(per)}
    vals["none.damping"] = 0.3
    maps = cal.rally_mappings(vals, per)
    assert maps["no-coordination"]["left"]["damping"] == 0.3
    assert maps["weak-coordination"]["left"]["damping"] == vals["damping"]


def test_readings_resolve_and_combine():
    r = cal.resolve_reading("time-unit+per-case")
    assert (r.name, r.time_unit, r.damping, r.control_penalty) == (
        "time-unit+per-case", 0.1, "per-case", pytest.approx(100.0))
    k = cal.resolve_reading("reading.estimate=signed,damping=per-case,time_unit=0.1")
    assert k.keys == {"reading.estimate": "signed"} and k.damping == "per-case"
    with pytest.raises(cal.CalibrationError, match="time_unit"):
        cal.resolve_reading("time_unit=0")
    with pytest.raises(cal.CalibrationError, match="damping"):
        cal.resolve_reading("damping=some")
    with pytest.raises(cal.CalibrationError, match="unknown reading"):
        cal.resolve_reading("time-unit+nonsense")


def test_fig5_shape_is_a_constraint_of_the_single_fit():
    n = 9
    easy = np.zeros((1, n))
    easy[0, -2:] = (1.0, 3.0)  # a two-step window at the end
    hard = np.linspace(0.1, 1.0, n)[None] ** 2  # spread further back, largest at t = N
    assert cal.fig5_violation(easy, hard)[0] == 0.0
    one_step = easy.copy()
    one_step[0, -2] = 0.0  # all on q_p[N]: no window
    assert cal.fig5_violation(one_step, hard)[0] > 0
    early = easy.copy()
    early[0, 2] = 5.0  # Easy's largest entry early
    assert cal.fig5_violation(early, hard)[0] >= 1
    assert cal.fig5_violation(easy, easy)[0] >= 1  # Hard no wider than Easy


def test_fitted_scenarios_rerun_through_rally_reproduce_the_stored_table(tiny):
    out, result = tiny
    data = json.loads((out / "calibration.json").read_text())
    assert data["seed"] == TINY["seed"] and data["reading"]["time_unit"] == 0.1
    rows = {(r["scenario"], r["quantity"]): r for r in data["table_ii"]["table"]}
    assert len(rows) == 14
    mean = np.mean([r["abs_ln_error"] for r in rows.values()])
    assert data["table_ii"]["mean_abs_ln_error"] == pytest.approx(mean)
    for case in cal.CASES:
        res = run("rally", str(out / "scenarios" / f"{case}.toml"), "--collisions", "12",
                  "--json")
        assert res.exit_code == 0, res.stderr
        cols = json.loads(res.stdout)["collisions"]
        ok = [c for c in cols if c["status"] in ("optimal", "not_converged")]
        att = math.fsum(c["attention_cost"] for c in cols)
        ctl = math.fsum(c["control_cost"] for c in cols)
        assert rows[(case, "attention")]["ours"] == pytest.approx(att, rel=REL, abs=1e-12)
        assert rows[(case, "control")]["ours"] == pytest.approx(ctl, rel=REL, abs=1e-12)
        assert rows[(case, "attention")]["survived"] == min(len(ok), 12)
    best = [h["best"] for h in data["table_ii"]["history"]]
    assert len(best) == TINY["generations"] + 1
    assert all(b2 <= b1 for b1, b2 in zip(best, best[1:], strict=False))
    stored = {r["number"]: r["ours"] for r in data["single_collision"]["table"]}
    for name in ("easy", "hard"):
        res = run("track", str(out / f"{name}.json"), "--json")
        assert res.exit_code == 0, res.stderr
        assert json.loads(res.stdout)["cost"] == pytest.approx(stored[name], rel=1e-6)


def test_resume_after_interruption_equals_an_uninterrupted_run(tiny, tmp_path):
    out, _ = tiny
    calls = []

    def stop(call: int) -> None:
        calls.append(call)
        if len(calls) == 2:
            raise KeyboardInterrupt

    target = tmp_path / "resumed"
    with pytest.raises(KeyboardInterrupt):
        cal.calibrate(target, readings=["time-unit"], on_call=stop, **TINY)
    assert not (target / "calibration.json").exists()
    assert len(list((target / "state").glob("table-*.npz"))) == 2
    runs = cal.calibrate(target, readings=["time-unit"], **TINY)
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


def test_the_study_root_is_one_guarded_folder(tmp_path):
    """Every fit's folder, the shared §V-B journal ``single/`` and the study's record are
    files of one record; a refined fit continues its base's journal through the guard; a
    rerun resumes every fit; ``single`` as a symbolic link is refused before any work."""
    from bimanual._safeio import OutputError

    out = tmp_path / "S"
    args = {"generations": 1, "popsize": 5, "single_generations": 1,
            "readings": ("time-unit",), "widths": (1.0,), "seeds": 1,
            "refine_generations": 2, "profile": False}
    first = cs.run_study(out, **args)
    record = json.loads((out / ".bimanual-calibrate.json").read_text())["files"]
    written = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert written - set(record) == {".bimanual-calibrate.json"}
    assert any(k.startswith("single/") for k in record) and "study.json" in record
    assert not list(out.rglob(".bimanual-calibrate.json"))[1:]  # one record, at the root
    refined = [r for r in first["runs"] if r["role"] == "refined"]
    assert refined and all(r["table_ii"]["resumed_evaluations"] > 0 for r in refined)
    again = cs.run_study(out, **args)
    assert all(r["table_ii"]["resumed_evaluations"] > 0 for r in again["runs"])
    other = tmp_path / "S2"
    other.mkdir()
    (other / "single").symlink_to(tmp_path / "elsewhere", target_is_directory=True)
    (tmp_path / "elsewhere").mkdir()
    with pytest.raises(OutputError, match="symbolic link"):
        cs.run_study(other, **args)
    assert not list((tmp_path / "elsewhere").iterdir())


def test_only_adds_the_named_fits_to_the_studys_record(tmp_path):
    """``only`` runs the named fits of the plan alone and adds them to the runs the folder's
    ``study.json`` holds (those kept unchanged, in the plan's order), each the fit a plain
    ``calibrate`` of the same reading and seed finds; a folder outside the plan, or a record
    of a study with other options, is refused before any work."""
    out = tmp_path / "S"
    args = {"generations": 1, "popsize": 5, "single_generations": 1,
            "readings": ("time-unit",), "widths": (1.0,), "seeds": 2,
            "refine_generations": 2}
    first = cs.run_study(out, only=["time-unit/L1-s1-table"], **args)
    assert [r["folder"] for r in first["runs"]] == ["time-unit/L1-s1-table"]
    before = json.loads((out / "study.json").read_text())
    assert not (out / "profiles.json").exists()
    cs.run_study(out, only=["time-unit/L1-s0-table"], **args)
    study = json.loads((out / "study.json").read_text())
    assert study["command"] == before["command"]
    assert [(r["folder"], r["role"]) for r in study["runs"]] == [
        ("time-unit/L1-s0-table", "trade-off"), ("time-unit/L1-s1-table", "seeds")]
    assert study["runs"][1] == before["runs"][0]
    assert study["cpu_seconds"] > before["cpu_seconds"]
    direct = cal.calibrate(tmp_path / "D", ["time-unit"], seed=1, generations=1, popsize=5,
                           single_generations=1)[0].result
    for part in ("table_ii", "single_collision"):
        assert direct[part]["parameters"] == study["runs"][1][part]["parameters"]
    with pytest.raises(cal.CalibrationError, match="not a fit of this study's plan"):
        cs.run_study(out, only=["time-unit/L9-s0-table"], **args)
    with pytest.raises(cal.CalibrationError, match="give its options"):
        cs.run_study(out, only=["time-unit/L1-s1-table"], **{**args, "generations": 2})
    assert json.loads((out / "study.json").read_text()) == study
    res = run("calibrate", "--out", str(tmp_path / "o"), "--quiet", "--only",
              "time-unit/L1-s1-table")
    assert res.exit_code == 2 and "--only" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()


@pytest.mark.parametrize(("args", "fragment"), [
    (["--reading", "nonsense"], "--reading: unknown reading"),
    (["--reading", "foo.bar=1"], "key 'foo'"),
    (["--reading", "default", "--reading", "default"], "given twice"),
    (["--popsize", "2"], "--popsize"),
    (["--budget", "0"], "--budget"),
    (["--seed", "-1"], "--seed"),
    (["--workspace", "0"], "--workspace"),
    (["--objective", "bogus"], "--objective"),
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
    res = run("calibrate", "--out", str(out), "--quiet", "--reading", "time-unit", "--seed",
              "4", "--popsize", "5", "--budget", "1")
    assert res.exit_code == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "other settings" in res.stderr


# ---------------------------------------------------------------- the shipped fits


def test_every_reading_fit_reruns_through_bimanual_rally(tmp_path):
    """Each reading's best fit at 1 m kept in the package (study.json), its parameters
    written as scenario files and run by ``bimanual rally``, reproduces its stored Table II."""
    recs = cal.reading_records()
    assert set(recs) >= set(cs.STUDY_READINGS)
    for name, rec in recs.items():
        stored = {(r["scenario"], r["quantity"]): r["ours"] for r in rec["table_ii"]["table"]}
        assert rec["table_ii"]["mean_abs_ln_error"] == pytest.approx(
            np.mean([r["abs_ln_error"] for r in rec["table_ii"]["table"]]), rel=1e-12)
        for case, m in cal.record_mappings(rec).items():
            path = tmp_path / f"{name}-{case}.toml"
            path.write_text(cal.scenario_toml(m))
            res = run("rally", str(path), "--collisions", "12", "--json")
            assert res.exit_code == 0, res.stderr
            cols = json.loads(res.stdout)["collisions"]
            att = math.fsum(c["attention_cost"] for c in cols)
            ctl = math.fsum(c["control_cost"] for c in cols)
            assert stored[(case, "attention")] == pytest.approx(att, rel=REL), (name, case)
            assert stored[(case, "control")] == pytest.approx(ctl, rel=REL), (name, case)


def test_shipped_scenarios_are_inside_the_physical_regime():
    """Every shipped scenario starts inside its workspace with both paddles at rest, its
    fitted dampings keep the paddle second order, and its rally stays inside the workspace
    over the collisions the paper plots (Fig. 6: 12 without coordination, 40 with)."""
    cfgs = shipped_scenarios()
    rec = cal.calibrated_record()
    limit = rec["settings"]["limit"]
    assert limit == cal.WORKSPACE
    for c in cfgs:
        assert c.workspace_limit == limit
        assert max(abs(c.ball_position), abs(c.left.position), abs(c.right.position)) <= limit
        assert abs(c.ball_position + (c.horizon - 1) * c.ball_velocity) <= limit + c.margin
        assert c.left.velocity == c.right.velocity == 0.0
        fitted = [c.right.damping] if "asymmetry" in c.name else [c.left.damping,
                                                                  c.right.damping]
        assert all(cal.DAMPING_MIN <= d <= cal.DAMPING_MAX for d in fitted)
    res = simulate_rallies([c for c in cfgs], collisions=40)
    for r in res:
        window = cal.WINDOWS[r.config.name]
        inside = [x for x in r.collisions[:window] if x.status == "out_of_workspace"]
        assert not inside, (r.config.name, r.message)
        assert r.survived >= window, (r.config.name, r.ended, r.message)


def test_the_shipped_fit_is_the_rules_choice():
    """Judged now from the fits kept in the package (Table II, feasibility and claims
    recomputed), the rule of docs/calibration.md picks the shipped fit, and the shipped
    scenario files are that fit's."""
    judged = cs.judge_fits(cal.study_records())
    best = cs.choose(judged)
    rec = cal.calibrated_record()
    assert best is not None and best["folder"] == rec["folder"]
    def physics(cfgs):  # the files' descriptions name the fit; the values must be equal
        return [replace(c, description="") for c in cfgs]

    assert physics(cal.record_scenarios(rec)) == physics(shipped_scenarios())
    assert cal.calibrated_scenarios() == shipped_scenarios()
    same = next(j for j in judged if j["folder"] == rec["folder"])
    assert same["mean_abs_ln_error"] == pytest.approx(rec["table_ii"]["mean_abs_ln_error"],
                                                      rel=REL)


def test_a_fit_and_its_mirror_image_have_the_same_table():
    """The model is symmetric under x -> -x: for every reading's fit kept in the package the
    mirror image (ball and paddles negated) has the same objective, rerun through the
    rallies; so the seeds' spread takes both images of one optimum as one (no spread)."""
    for name, rec in cal.reading_records().items():
        v = {k: q["value"] for k, q in rec["table_ii"]["parameters"].items()}
        f = cs.evaluate_records([v, cs.mirror_values(v)], cal.record_reading(rec),
                                float(rec["settings"]["limit"]))
        assert f[1] == pytest.approx(f[0], rel=REL), name
    rec = cal.calibrated_record()
    twin = json.loads(json.dumps(rec))
    for k in cs.MIRRORED:
        twin["table_ii"]["parameters"][k]["value"] *= -1
    spread = cs.seed_spread([rec, twin])
    assert all(s["spread"] == 0 and s["mirrored"] == 1 for s in spread.values())
    assert spread["ball.position"]["values"] == [rec["table_ii"]["parameters"][
        "ball.position"]["value"]] * 2


def test_identifiability_verdicts_on_constructed_profiles():
    """The verdict of a parameter from its profile and seeds: a profile rising on both sides
    with agreeing seeds is determined, one rising on one side one-sided, a flat one not."""
    reading = cal.READINGS["default"]
    params = cal.rally_parameters(reading)
    names = [p.name for p in params]
    x = np.linspace(0.0, 1.0, 7)

    def pts(p, f):
        lo, hi = p.bounds
        return [{"coordinate": lo + (hi - lo) * t, "value": p.value(lo + (hi - lo) * t),
                 "objective": float(f(t))} for t in x]

    shapes = {names[0]: lambda t: 0.5 + (t - 0.5) ** 2,  # rises 0.25 both ways
              names[1]: lambda t: 0.5 + 0.3 * t,  # best at the lower bound: binding
              names[2]: lambda t: 0.5 + 0.01 * np.sin(9 * t)}  # flat
    prof = {"reading": reading.to_dict(), "limit": 1.0,
            "profiles": {n: pts(p, shapes.get(n, shapes[names[2]]))
                         for n, p in zip(names, params, strict=True)}}
    spread = {n: {"spread": 0.05, "spread_good": 0.05} for n in names}
    rows = {r["parameter"]: r["verdict"] for r in cs.identifiability(prof, spread)}
    assert rows[names[0]] == "determined"
    assert rows[names[1]] == "determined (at its bound)"
    assert rows[names[2]] == "not determined"
    spread[names[0]] = {"spread": 0.6, "spread_good": 0.6}  # the seeds disagree
    rows = {r["parameter"]: r["verdict"] for r in cs.identifiability(prof, spread)}
    assert rows[names[0]] == "profile determines it, seeds disagree"
    # one seed: no spread, so the seeds cannot confirm the profile
    one = cs.seed_spread([cal.calibrated_record()])
    assert all(math.isnan(v["spread"]) and math.isnan(v["spread_good"]) for v in one.values())
    spread[names[0]] = {"spread": math.nan, "spread_good": math.nan}
    rows = {r["parameter"]: r["verdict"] for r in cs.identifiability(prof, spread)}
    assert rows[names[0]] == "determined by the profile; one seed, no spread"


def test_beyond_bounds_probes_only_search_range_ends_past_the_bound():
    """``beyond_bounds`` probes exactly the parameters a fit left at the end of a search range
    (reported "widen"), at the bound moved outwards by the steps, never a physical bound; its
    value at the fit is the fit's stored Table II (the rally rerun); the shipped fit, whose
    bounds all bind, has nothing to probe."""
    assert cs.beyond_bounds(cal.calibrated_record()) == []
    rec = next(r for r in cal.study_records()
               if any("widen" in x for x in cal.record_bound_notes(r)["table_ii"])
               and r["settings"]["objective"] == "table")
    widen = [x.split(" at its ")[0] for x in cal.record_bound_notes(rec)["table_ii"]
             if "widen" in x]
    probes = cs.beyond_bounds(rec, steps=(0.1, 0.5))
    assert [b["parameter"] for b in probes] == widen
    params = {p.name: p for p in cal.rally_parameters(cal.record_reading(rec),
                                                      rec["settings"]["limit"])}
    for b in probes:
        p = params[b["parameter"]]
        lo, hi = p.bounds
        edge, sign = (lo, -1) if b["side"] == "lower" else (hi, 1)
        coords = [p.coordinate(v) for v in b["values"][1:]]
        assert coords == pytest.approx([edge + sign * t * (hi - lo) for t in (0.1, 0.5)],
                                       rel=1e-12)
        assert b["fitted"] == pytest.approx(rec["table_ii"]["parameters"][p.name]["value"],
                                            rel=1e-12)
        assert b["objective"][0] == pytest.approx(rec["table_ii"]["mean_abs_ln_error"],
                                                  rel=REL)
        assert all(math.isfinite(x) for x in b["objective"])


def test_claim_profiles_walk_each_parameter_and_judge_the_claims_as_a_fit():
    """Along every parameter: the grid spans its search range, the probes past an end come
    only where the end is a search range's (not the workspace, a second-order paddle or the
    paper's labels), Table II agrees with the optimiser's own objective (another path through
    the rallies), and a refitted point at the fit's values has the fit's stored Table II."""
    rec = cal.calibrated_record()
    own = {k: v["value"] for k, v in rec["table_ii"]["parameters"].items()}
    prof = {"base_folder": rec["folder"], "profiles": {"damping": [{"values": own}]}}
    rows = cs.claim_profiles(rec, prof, points=2, steps=(0.1,))
    params = cal.rally_parameters(cal.record_reading(rec), rec["settings"]["limit"])
    for p in params:
        mine = [r for r in rows if r["parameter"] == p.name]
        fixed = [p.coordinate(r["value"]) for r in mine if r["kind"] == "fixed"]
        assert fixed == pytest.approx(list(p.bounds), rel=1e-12, abs=1e-12)
        beyond = [p.coordinate(r["value"]) for r in mine if r["kind"] == "beyond"]
        lo, hi = p.bounds
        expect = ([lo - 0.1 * (hi - lo)] if not p.lower_binds else []) + (
            [hi + 0.1 * (hi - lo)] if not p.upper_binds else [])
        assert beyond == pytest.approx(expect, rel=1e-12)
    assert {r["parameter"] for r in rows if r["kind"] == "beyond"} >= {"margin.strong",
                                                                       "margin.weak_ratio"}
    ok = [r for r in rows if r["feasible"] and r["kind"] != "refitted"]
    values = [{**own, r["parameter"]: r["value"]} for r in ok]
    direct = cs.evaluate_records(values, cal.record_reading(rec), rec["settings"]["limit"])
    assert [r["mean_abs_ln_error"] for r in ok] == pytest.approx(direct, rel=REL)
    (at_fit,) = [r for r in rows if r["kind"] == "refitted"]
    assert at_fit["mean_abs_ln_error"] == pytest.approx(rec["table_ii"]["mean_abs_ln_error"],
                                                        rel=REL)
    with pytest.raises(ValueError, match="not of the fit"):
        cs.claim_profiles(rec, {**prof, "base_folder": "another/fit"})


def _point(key_held: dict, err: float, feasible: bool = True, **kw) -> dict:
    return {"claims": key_held, "mean_abs_ln_error": err, "feasible": feasible, **kw}


def test_claim_demonstration_finds_the_lowest_table_ii_that_holds_each_claim():
    """Constructed fits and profile points: a claim held with Table II <= 0.25 somewhere is
    reported "yes" with that point; one held only above it, or only by an infeasible point,
    is "not among these"; the floor line names the lowest feasible Table II."""
    from bimanual.studies import calibration_report as cr
    from bimanual.studies.claims import RALLY_CLAIMS

    a, b = RALLY_CLAIMS[0], RALLY_CLAIMS[1]
    none = dict.fromkeys(RALLY_CLAIMS, "not held")
    fits = [{"folder": "s", "limit": cal.WORKSPACE, **_point({**none, a: "held"}, 0.4)},
            {"folder": "t", "limit": cal.WORKSPACE, **_point({**none, b: "held"}, 0.3)}]
    points = [_point({**none, a: "held"}, 0.2, parameter="damping", value=0.5,
                     kind="fixed"),
              _point({**none, b: "held"}, 0.1, feasible=False, parameter="damping",
                     value=0.9, kind="beyond")]
    lines = cr.claim_demonstration(fits, points, "s")
    assert lines[0].startswith("The lowest Table II error of the 2 feasible fits and the 1 "
                               "feasible profile points at L = 1 m is 0.200.")
    row = {ln.split("`")[1]: ln for ln in lines if ln.startswith("| `")}
    assert row[a].endswith("| 1: 0.200, `damping` = 0.5 (fixed) | yes |")
    assert row[b].endswith("| not among these 3 |") and "| 1: 0.300 |" in row[b]
    assert "| 0: – | 0: – | not among these 3 |" in row[RALLY_CLAIMS[2]]


def test_beyond_bound_lines_mark_infeasible_points_and_keep_them_out_of_the_minima(
        monkeypatch):
    from bimanual.studies import calibration_report as cr

    rec = {"folder": "f", "settings": {"objective": "table"},
           "table_ii": {"mean_abs_ln_error": 0.5}}
    probe = {"parameter": "margin.strong", "side": "lower", "fitted": 1e-5,
             "values": [1e-5, 1e-6, 1e-7], "objective": [0.5, 0.45, cal.INFEASIBLE + 3]}
    monkeypatch.setattr(cs, "beyond_bounds", lambda r: [probe])
    lines = cr.beyond_bound_lines([rec], "f")
    assert "1e-06: 0.450, 1e-07: infeasible | 0.450 |" in lines[2]
    assert lines[-1] == ("Past a search range's end the lowest Table II error is 0.450; the "
                         "shipped fit's is 0.500.")
