"""The estimate-quality study (issue 13, item 2): the next flight's task is read off the rally
correctly, and its one-dimensional optimum matches the closed form computed independently here
from the rally's own trajectory (scipy's expm, not the package's model)."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from bimanual.rally import simulate_rally
from bimanual.scenarios import load_scenario
from bimanual.studies.estimate_quality import (
    estimate_samples,
    quality_table,
    report_section,
    summarize_samples,
)


def _one_dimensional_optimum(delta, r, eps, n, x1, ball_n):
    """min q^2 s.t. |E| <= eps with attention on q_p[N] only: E = z/(1 + q k/r),
    k = b_p[N]^T b_p[N] (eq. 20's compression), from scratch."""
    a = expm(np.array([[-delta, 0.0], [1.0, 0.0]]))
    b = np.array([1.0, 0.0])
    # position at t = N: e_p^T (A^{N-1} x1 + sum_{s=1}^{N-1} A^{N-1-s} B u[s])
    free = (np.linalg.matrix_power(a, n - 1) @ x1)[1]
    bp = np.array([(np.linalg.matrix_power(a, n - 1 - s) @ b)[1] for s in range(1, n)])
    z = ball_n - free
    q = max(0.0, (r / (bp @ bp)) * (abs(z) / eps - 1.0))
    return q * q


@pytest.mark.parametrize("name", ["strong-coordination", "low-asymmetry"])
def test_next_task_and_one_dimensional_optimum(name):
    cfg = load_scenario(name)
    s = estimate_samples([cfg], collisions=6)
    assert len(s) == 6 and np.all(s.status_1d == 0) and np.all(s.status == 0)
    rally = simulate_rally(cfg, collisions=7)
    n = cfg.horizon
    traj = rally.trajectory
    for j in range(6):
        c = int(s.collision[j])
        nxt = rally.collisions[c]  # collision c + 1, the flight the estimate is about
        pad = cfg.paddle(nxt.side)
        # t = 1 and t = 2 of that flight, from the simulated trajectory (global step c*n + 1)
        xs = traj[nxt.side]
        p1, p2 = xs[c * n], xs[c * n + 1]
        drift = (1 - math.exp(-pad.damping)) / pad.damping
        v1 = (p2 - p1) / drift  # u enters the velocity only: x_p[2] = x_p[1] + drift x_v[1]
        j1 = _one_dimensional_optimum(pad.damping, pad.control_penalty, cfg.margin, n,
                                      np.array([v1, p1]), nxt.ball_position)
        assert s.one_dimensional[j] == pytest.approx(j1, rel=1e-7, abs=1e-12)
        # the truncated optimum is never above the one-dimensional one (it contains it)
        assert s.tracking_optimum[j] <= s.one_dimensional[j] * (1 + 1e-9) + 1e-12
        # the recorded charge is the square of the plan's estimate (eq. 20)
        assert s.estimate[j] == pytest.approx(rally.collisions[c - 1]
                                              .estimated_next_attention ** 2, rel=1e-12)
        # the next hand's own plan is recorded (its q_p cost may be below J*: in eq. (24)
        # q_v[N] also moves E)
        if c < 6:
            assert s.next_attention[j] == pytest.approx(nxt.attention_cost, rel=1e-12)
        else:  # the study stopped at collision 6: no next plan
            assert math.isnan(s.next_attention[j])


def test_uncoordinated_rallies_give_no_rows_and_summaries_stay_finite():
    s = estimate_samples([load_scenario("no-coordination")], collisions=4)
    assert len(s) == 0
    d = summarize_samples(s)
    assert d["samples"] == 0
    assert "| no" not in "\n".join(quality_table(s))


def test_report_section_states_numbers_it_computed():
    from bimanual.scenarios import shipped_scenarios

    lines, along, spread = report_section(shipped_scenarios(), count=3, collisions=8)
    text = "\n".join(lines)
    assert "strong, ε_c = ε" in text and "nan" not in text.lower()
    # the reading's factors for the tight-margin scenarios (eps_c < eps) are the span of the
    # table's own medians, recomputed here from the samples
    tight = [c.name for c in shipped_scenarios()
             if c.coordination and c.coordination_margin < c.margin]
    med = [summarize_samples(spread.select(spread.scenario == n))["log_ratio_total_median"]
           for n in tight]
    med = [m for m in med if np.isfinite(m)]
    assert med and min(med) > 0  # eps_c < eps over-charges
    assert f"({np.exp(min(med)):.0f}x to {np.exp(max(med)):.0f}x, median)" in text
    assert f"e^{min(med):.1f} to e^{max(med):.1f} times" in text


def test_the_charge_is_exact_where_the_papers_assumptions_hold():
    """Eq. (20) is the closed form of J1 when its assumptions hold: the opposing paddle at
    rest (it does not move before the ball arrives), a plan with ``q_v[N]`` only (the ball
    arrives at the receiving paddle, so eq. (22) is the executed collision velocity) and
    ``ε_c = ε``. Then ``ln(charge / J1)`` is 0; with the shipped ``ε_c < ε`` the same hit
    is over-charged by the margin alone."""
    from dataclasses import replace

    base = load_scenario("strong-coordination")
    still = replace(base.left, position=0.0, velocity=0.0)
    cfg = replace(base, coordination_margin=base.margin, ball_position=-0.45,
                  ball_velocity=0.05, left=still, right=replace(still, damping=base.right.damping))
    rally = simulate_rally(cfg, collisions=1)
    plan = rally.collisions[0]
    assert np.all(plan.attention == 0) and plan.velocity_attention > 0  # q_v[N] only
    s = estimate_samples([cfg], collisions=1)
    assert len(s) == 1 and s.status_1d[0] == 0 and s.estimate[0] > 1e-3
    assert s.estimate[0] == pytest.approx(s.one_dimensional[0], rel=1e-9)
    tight = estimate_samples([replace(cfg, coordination_margin=base.margin / 3)], collisions=1)
    assert tight.estimate[0] > 2 * tight.one_dimensional[0]


def test_exact_comparison_rows_and_claims_come_from_the_rallies():
    """The exact-against-readings study: each row's totals are those of the rally simulated
    directly under that reading; a claim listed as changed really has different verdicts;
    the random-start ratios are finite and the section renders them."""
    from dataclasses import replace

    from bimanual.scenarios import shipped_scenarios
    from bimanual.studies.claims import rally_claims
    from bimanual.studies.estimate_quality import exact_comparison, exact_section

    configs = shipped_scenarios()
    cmp = exact_comparison(configs, count=2, collisions=12, estimates=("clamped", "exact"))
    by = {(r["scenario"], r["estimate"]): r for r in cmp.rows}
    weak = load_scenario("weak-coordination")
    direct = simulate_rally(replace(weak, estimate="exact", collisions=12)).totals(12)
    assert by[("weak-coordination", "exact")]["attention"] == pytest.approx(
        direct["attention"], rel=1e-9)
    assert by[("weak-coordination", "exact")]["left"] + by[("weak-coordination", "exact")][
        "right"] == pytest.approx(direct["attention"], rel=1e-12)
    assert ("strong, ε_c = ε", "exact") in by
    lines = "\n".join(exact_section(cmp))
    named = {c.name: simulate_rally(replace(c, estimate="exact", collisions=12))
             for c in configs}
    verdicts = {c.key: c.verdict for c in rally_claims(named, 12)}
    for key, v in verdicts.items():
        assert next(c for c in cmp.claims["exact"] if c.key == key).verdict == v
        base = next(c for c in cmp.claims["clamped"] if c.key == key).verdict
        assert (f"`{key}` ({base} under clamped, {v} under exact)" in lines) == (base != v)
    assert len(cmp.random) == 6
    for r in cmp.random:
        assert r["paired_clamped"] <= 2 and 0.0 <= r["survival_exact"] <= 1.0
        if r["paired_clamped"]:
            assert math.isfinite(r["log_ratio_attention_clamped_median"])
            assert f"| {r['scenario']} |" in lines
