"""Juggling rallies (:mod:`bimanual.rally.juggling`, docs/juggling.md): one ball reproduces
the paper's rally for every shipped scenario; the trajectory of several balls follows the
paddle dynamics of eq. (1) under the executed inputs (:class:`bimanual.PaddleModel`'s
matrices) and the ball dynamics of eqs. (5)–(8); every hit is within the margin; a plan with
one ball is the paper's solve of that flight; the capacity holds at every step."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bimanual import Coordination, PaddleModel, TrackingTask
from bimanual.attention import SolverOptions, solve_attention
from bimanual.rally.juggling import (
    NOT_MADE,
    JugglingConfig,
    simulate_juggling,
    simulate_jugglings,
)
from bimanual.rally.scenarios import load_scenario, scenario_names
from bimanual.rally.simulator import simulate_rally

FIELDS = ("attention_cost", "control_cost", "error", "velocity_attention",
          "estimated_next_attention", "ball_position", "ball_velocity_out", "paddle_velocity",
          "paddle_movement")


def _endings():
    """Rallies that end otherwise than the shipped ones: the idle paddle leaving the
    workspace at step N + 1 (test_rally.idle_exit_config), a ball out of reach."""
    from helpers import idle_exit_config

    from bimanual.rally.simulator import PaddleConfig, RallyConfig

    return {"idle-exit": idle_exit_config(),
            "out-of-reach": RallyConfig(name="tiny-bound", collisions=5, max_attention=1e-3,
                                        coordination=False, ball_position=0.5,
                                        ball_velocity=0.05, left=PaddleConfig(),
                                        right=PaddleConfig())}


@pytest.mark.parametrize("name", [*scenario_names(), "idle-exit", "out-of-reach"])
def test_one_ball_reproduces_the_rally(name, one_backend):
    """Record by record, the ending included (the one end rule of
    bimanual.rally.simulator.outside_workspace: the shipped no-coordination rally ends
    out_of_workspace at collision 15, recorded with its plan's values in both; an
    infeasible plan's collision is recorded too)."""
    cfg = _endings()[name] if name in ("idle-exit", "out-of-reach") else load_scenario(name)
    a = simulate_rally(cfg)
    b = simulate_juggling(JugglingConfig(cfg))
    assert a.ended == b.ended
    assert len(a.collisions) == len(b.collisions)
    assert b.survived == a.survived
    # The estimate of eq. (20), gamma (|z| / eps_c - 1), carries the rounding of the miss z
    # (a few ulp of positions of order 1 m) times gamma / eps_c; the rally's largest estimate
    # measures that factor (about gamma max|z| / eps_c), so its rounding is about 1e-14 of it
    # (eps_c = 3.5e-5 m in the shipped set: estimates of 1e4 and more)
    top = max((abs(r.estimated_next_attention) for r in a.collisions
               if np.isfinite(r.estimated_next_attention)), default=0.0)
    for ra, rb in zip(a.collisions, b.collisions, strict=True):
        assert rb["ball"] == 0 and rb["side"] == ra.side and rb["status"] == ra.status
        for f in FIELDS:
            tol = max(1e-12, 1e-14 * top) if f == "estimated_next_attention" else 1e-12
            assert rb[f] == pytest.approx(getattr(ra, f), rel=1e-12, abs=tol, nan_ok=True), f
        np.testing.assert_allclose(rb["attention"], ra.attention, rtol=1e-12, atol=1e-12)


def _check_dynamics(res):
    cfg = res.config.rally
    tr = res.trajectory
    for s, (pos, paddle) in enumerate(((tr["left"], cfg.left), (tr["right"], cfg.right))):
        model = PaddleModel(paddle.damping, cfg.horizon)
        x = np.vstack([tr["velocity"][s], pos])
        pred = model.a @ x[:, :-1] + model.b.reshape(2, 1) * tr["control"][s, :-1]
        if cfg.idle_paddle == "coast":
            np.testing.assert_allclose(x[:, 1:], pred, atol=1e-9)
    hits = {(r["ball"], r["step"]): r for r in res.collisions}
    for j in range(res.config.balls):
        y = tr["ball_y"][j]
        live = np.flatnonzero(np.isfinite(y))
        v = np.diff(y[live])
        for i, t in enumerate(tr["t"][live][:-1].astype(int)):
            r = hits.get((j, t))
            expect = r["ball_velocity_out"] if r else (v[i - 1] if i else v[0])
            assert v[i] == pytest.approx(expect, abs=1e-12)  # eqs. (5)-(8)
    n = cfg.horizon
    if res.ended == "out_of_workspace":  # at the first step a paddle is outside (the rule of
        # simulator.outside_workspace), the collision due next not made
        last, lim = res.collisions[-1], cfg.workspace_limit
        inside = np.maximum(np.abs(tr["left"]), np.abs(tr["right"])) <= lim
        assert last["status"] == "out_of_workspace" and not inside[-1] and inside[:-1].all()
        assert last["step"] >= tr["t"][-1] and all(r["step"] < tr["t"][-1]
                                                    for r in res.collisions[:-1])
    for r in res.collisions:
        if r["status"] not in NOT_MADE:
            assert abs(r["error"]) <= cfg.margin * (1 + 1e-9) + 1e-12
            side = 0 if r["side"] == "left" else 1
            t = r["step"] - 1
            pos = (tr["left"], tr["right"])[side][t]
            assert tr["ball_y"][r["ball"], t] - pos == pytest.approx(r["error"], abs=1e-12)
        assert r["attention"].shape == (n - 1,)


@pytest.mark.parametrize(("name", "offsets"), [("strong-coordination", (0, 3, 6)),
                                               ("no-coordination", (0, 4)),
                                               ("high-asymmetry", (0, 3, 7))])
def test_several_balls_follow_the_dynamics(name, offsets):
    cfg = dataclasses.replace(load_scenario(name), collisions=24)
    res = simulate_juggling(JugglingConfig(cfg, offsets=offsets))
    assert len(res.collisions) >= 6
    assert {r["ball"] for r in res.collisions} == set(range(len(offsets)))
    _check_dynamics(res)
    assert max(r["balls"] for r in res.plans) >= 2  # the plans did cover several balls


def test_held_idle_paddles_and_lockstep():
    cfg = dataclasses.replace(load_scenario("strong-coordination"), collisions=12,
                              idle_paddle="hold")
    configs = [JugglingConfig(cfg, offsets=o) for o in ((0, 3), (0, 3, 6), (0,))]
    many = simulate_jugglings(configs)
    for c, r in zip(configs, many, strict=True):
        one = simulate_juggling(c)
        assert (one.ended, len(one.collisions)) == (r.ended, len(r.collisions))
        for a, b in zip(one.collisions, r.collisions, strict=True):
            assert a["error"] == pytest.approx(b["error"], rel=1e-12, abs=1e-15)
        _check_dynamics(r)


def test_one_ball_plans_are_the_paper_solve():
    """Plans that never share their window (offset 1: a ball's hit falls on the step the
    other's plan starts) are each the paper's task of that flight, eq. (24)."""
    cfg = dataclasses.replace(load_scenario("strong-coordination"), collisions=10)
    res = simulate_juggling(JugglingConfig(cfg, offsets=(0, 1)))
    c = cfg
    opts = SolverOptions(backend="python")
    assert res.plans and all(p["balls"] == 1 for p in res.plans)
    for p in res.plans[:6]:
        paddle = c.right if p["side"] == "right" else c.left
        other = c.left if p["side"] == "right" else c.right
        task = TrackingTask(horizon=c.horizon, damping=paddle.damping,
                            control_penalty=paddle.control_penalty, margin=c.margin,
                            paddle_position=p["paddle_position"],
                            paddle_velocity=p["paddle_velocity"],
                            ball_position=p["ball_start"], ball_velocity=p["ball_velocity"],
                            attention_dims=c.attention_dims, max_attention=c.max_attention)
        coord = Coordination(other.damping, other.control_penalty, p["opposing_position"],
                             c.coordination_margin, c.centering)
        ref = solve_attention(task, coord, options=opts)
        assert p["objective"] == pytest.approx(ref.objective, rel=1e-9)
        np.testing.assert_allclose(p["attention"], ref.attention, rtol=1e-7, atol=1e-9)


def test_a_ball_not_yet_planned_for_changes_nothing():
    """What holds of "flights that never overlap are independent rallies" (docs/juggling.md):
    a second ball launched after 4 flights leaves the hits before its launch exactly the
    one-ball rally's, and one launched after the rally's last hit leaves the whole rally so,
    the ending included."""
    cfg = dataclasses.replace(load_scenario("strong-coordination"), collisions=12)
    n = cfg.horizon
    one = simulate_juggling(JugglingConfig(cfg))
    late = simulate_juggling(JugglingConfig(cfg, offsets=(0, 4 * n + 3)))
    before = [r for r in late.collisions if r["step"] < 4 * n + 4]
    assert len(before) == 4 and {r["ball"] for r in late.collisions} == {0, 1}
    never = simulate_juggling(JugglingConfig(cfg, offsets=(0, cfg.collisions * n + 3)))
    assert never.ended == one.ended and len(never.collisions) == len(one.collisions)
    for recs in (before, never.collisions):
        for ra, rb in zip(one.collisions, recs, strict=False):
            for f in ("error", "attention_cost", "control_cost", "paddle_velocity", "step"):
                assert rb[f] == ra[f], f  # the same computation, not a second one


def test_the_shared_paddles_couple_balls_whose_plans_never_meet():
    """Offsets (0, 1): every plan holds one ball (test_one_ball_plans_are_the_paper_solve),
    yet ball 1's first plan at the right paddle starts where that paddle's hit of ball 0
    left it, not where ball 1's own rally's idle right paddle would be."""
    cfg = dataclasses.replace(load_scenario("strong-coordination"), collisions=8)
    shared = simulate_juggling(JugglingConfig(cfg, offsets=(0, 1)))
    own = simulate_juggling(JugglingConfig(dataclasses.replace(cfg, toward="left")))
    first = next(p for p in shared.plans if p["ball"] == 1 and p["side"] == "right")
    alone = next(p for p in own.plans if p["side"] == "right")
    tr = shared.trajectory
    hit0 = next(r for r in shared.collisions if r["ball"] == 0 and r["side"] == "right")
    assert hit0["step"] < first["step"]  # the right paddle hit ball 0 first
    assert first["paddle_position"] == tr["right"][first["step"] - 1]
    assert alone["paddle_position"] == cfg.right.position  # idle at rest since the start
    assert abs(first["paddle_position"] - alone["paddle_position"]) > 10 * cfg.margin


def test_capacity_bounds_every_step():
    cfg = dataclasses.replace(load_scenario("no-coordination"), collisions=12)
    free = simulate_juggling(JugglingConfig(cfg, offsets=(0, 3, 6)))
    peak = free.trajectory["attention"].sum(axis=1).max()
    cap = 0.5 * peak
    res = simulate_juggling(JugglingConfig(cfg, offsets=(0, 3, 6), capacity=cap))
    assert res.trajectory["attention"].sum(axis=1).max() <= cap * (1 + 1e-12)
    _check_dynamics(res)


def test_frames_have_a_ball_column():
    pd = pytest.importorskip("pandas")
    cfg = dataclasses.replace(load_scenario("strong-coordination"), collisions=8)
    res = simulate_juggling(JugglingConfig(cfg, offsets=(0, 3)))
    df = res.to_frame()
    assert isinstance(df, pd.DataFrame) and len(df) == len(res.collisions)
    assert sorted(df["ball"].unique()) == [0, 1]
    assert f"q_{cfg.horizon}" in df.columns
    assert set(res.plan_frame()["rank"]) <= set(range(5))


def test_bad_juggling_configs_name_the_field():
    cfg = load_scenario("strong-coordination")
    for kw, field in (({"offsets": ()}, "offsets"), ({"offsets": (0, 10)}, "offsets"),
                      ({"offsets": (1, 3)}, "offsets"), ({"offsets": (0, -2)}, "offsets"),
                      ({"offsets": tuple(range(6))}, "offsets"),
                      ({"offsets": (0, 3), "positions": (0.0,)}, "positions"),
                      ({"offsets": (0, 3), "towards": ("up", "left")}, "towards"),
                      ({"capacity": -1.0}, "capacity")):
        with pytest.raises(ValueError, match=f"^JugglingConfig.{field} "):
            JugglingConfig(cfg, **kw)
    with pytest.raises(ValueError, match="^JugglingConfig.rally.estimate "):
        JugglingConfig(dataclasses.replace(cfg, estimate="exact"))


def test_shipped_juggling_scenarios_juggle():
    from bimanual.rally.juggling import juggling_names, load_juggling

    assert juggling_names() == ["juggle-2", "juggle-3"]
    for name, k in (("juggle-2", 2), ("juggle-3", 3)):
        cfg = load_juggling(name)
        assert cfg.balls == k and cfg.capacity is not None
        res = simulate_juggling(cfg)
        assert res.ended == "completed" and len(res.collisions) == cfg.rally.collisions
        assert res.trajectory["attention"].sum(axis=1).max() <= cfg.capacity * (1 + 1e-12)


def test_juggling_scenario_errors_name_the_key(tmp_path):
    from bimanual.rally.juggling import load_juggling, parse_juggling
    from bimanual.rally.scenarios import ScenarioError

    text = (tmp_path / "ok.toml")
    import tomllib
    from importlib import resources

    base = tomllib.loads((resources.files("bimanual.rally.juggling_scenarios")
                          / "juggle-3.toml").read_text(encoding="utf-8"))
    for table, key in (({"balls": 3, "offsets": [0, 3]}, "juggling.offsets"),
                       ({"balls": 9, "offsets": [0]}, "juggling.balls"),
                       ({"balls": 2, "offsets": [0, 3], "extra": 1}, "juggling.extra"),
                       ({"balls": 2, "offsets": [0, 10]}, "juggling.offsets"),
                       ({"balls": 2, "offsets": [0, 3], "capacity": "big"}, "juggling.capacity"),
                       ({"balls": 2}, "juggling.offsets")):
        with pytest.raises(ScenarioError, match=f"key '{key}'"):
            parse_juggling({**base, "juggling": table}, "x.toml")
    text.write_text((resources.files("bimanual.rally.juggling_scenarios")
                     / "juggle-2.toml").read_text(encoding="utf-8"), encoding="utf-8")
    assert load_juggling(str(text)).offsets == (0, 2)


def test_cli_rally_juggles(tmp_path):
    import json

    from helpers import cli_runner

    from bimanual.cli import app

    runner = cli_runner()
    out = runner.invoke(app, ["rally", "juggle-3", "--collisions", "6", "--json"])
    assert out.exit_code == 0, out.output
    data = json.loads(out.stdout)
    assert data["balls"] == 3 and len(data["collisions"]) == 6
    assert {c["ball"] for c in data["collisions"]} == {0, 1, 2}
    gif = tmp_path / "j.gif"
    out = runner.invoke(app, ["rally", "juggle-2", "--collisions", "2", "--animate", str(gif)])
    assert out.exit_code == 0, out.output
    assert gif.stat().st_size > 1000
    bad = tmp_path / "bad.toml"
    bad.write_text("[juggling]\nballs = 2\n", encoding="utf-8")
    out = runner.invoke(app, ["rally", str(bad)])
    assert out.exit_code == 2 and "Traceback" not in out.output


@pytest.mark.parametrize(("table", "line"), [
    ("balls = 0", "key 'juggling.balls': must be an integer in 1..5, got 0"),
    ("balls = 6", "key 'juggling.balls': must be an integer in 1..5, got 6"),
    ("balls = 3\noffsets = [0, 3]",
     "key 'juggling.offsets': must be a list of 3 ints (one per ball), got [0, 3]"),
    ("balls = 3\noffsets = [0, 3, 6]\ncapacity = -1.0",
     "key 'juggling.capacity': must be a positive number, got -1.0"),
])
def test_cli_rally_bad_juggling_is_one_line_exit_2(tmp_path, table, line):
    from importlib import resources

    from helpers import cli_runner

    from bimanual.cli import app

    text = (resources.files("bimanual.rally.juggling_scenarios") / "juggle-3.toml").read_text(
        encoding="utf-8")
    head = text[:text.index("[juggling]")]
    path = tmp_path / "bad.toml"
    path.write_text(f"{head}[juggling]\n{table}\n", encoding="utf-8")
    for extra in ([], ["--json"]):
        res = cli_runner().invoke(app, ["rally", str(path), *extra])
        assert res.exit_code == 2, (res.stdout, res.stderr)
        assert res.stderr.splitlines() == [f"scenario: {path}: {line}"]


@pytest.mark.parametrize("name", ["juggle-2", "juggle-3"])
def test_juggling_scenarios_hold_the_shipped_strong_coordination_rally(name):
    """The shipped juggling files say their paddles, ball, margins and coordination are the
    shipped strong-coordination case: they are, field for field (a recalibration must update
    them too)."""
    from bimanual.rally.juggling import load_juggling

    rally = load_juggling(name).rally
    shipped = load_scenario("strong-coordination")
    assert dataclasses.replace(rally, name=shipped.name, description=shipped.description) == shipped
