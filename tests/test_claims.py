"""Each claim of §V-C (``bimanual.studies.claims``) on constructed rallies: one where it must
hold and one where it must not, so that every verdict can fail. The rallies are built from
given per-collision series (the fields the claims read), not simulated."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bimanual.rally.simulator import CollisionRecord, RallyConfig, RallyResult
from bimanual.studies import claims as cl
from bimanual.studies.stability import series_rate

N = 200  # collisions of the constructed rallies (the report's trend horizon)


def rally(name: str, attention=None, movement=None, control=None, ended: str = "completed",
          n: int = N) -> RallyResult:
    """A rally of ``n`` collisions, the right hand first, with the given per-collision
    attention cost, paddle movement and control cost (arrays or callables of the index)."""
    def col(x, default):
        if x is None:
            return np.full(n, default)
        return np.array([x(i) for i in range(n)]) if callable(x) else np.asarray(x, float)

    a, m, u = col(attention, 0.0), col(movement, 0.0), col(control, 0.0)
    recs = []
    for i in range(n):
        failed = ended != "completed" and i == n - 1
        recs.append(CollisionRecord(
            index=i + 1, side="right" if i % 2 == 0 else "left", attention=np.zeros(9),
            velocity_attention=0.0, estimated_next_attention=0.0,
            attention_cost=float(a[i]), control_cost=float(u[i]), error=0.0,
            paddle_movement=math.nan if failed else float(m[i]), ball_position=0.0,
            ball_velocity_in=0.0, ball_velocity_out=0.0, paddle_velocity=0.0,
            status=ended if failed else "optimal", iterations=1, solution=None))
    return RallyResult(RallyConfig(name=name), ended, "constructed", tuple(recs), {})


def scenario_set(**over) -> dict[str, RallyResult]:
    """Seven rallies that hold every claim (the paper's picture); ``over`` replaces some."""
    decay = lambda a0, r=0.9: (lambda i: a0 * r ** i)  # noqa: E731
    base = {
        "no-coordination": rally("no-coordination", lambda i: 100 * 1.3 ** i,
                                 lambda i: 0.01 * 1.2 ** i, lambda i: 20 * 1.3 ** i,
                                 ended="out_of_workspace", n=20),
        "weak-coordination": rally("weak-coordination", decay(50), lambda i: 0.005,
                                   decay(5)),
        "strong-coordination": rally("strong-coordination", decay(40),
                                     lambda i: 0.02 * 0.9 ** i, decay(4)),
        "low-asymmetry": rally("low-asymmetry", lambda i: (3.0 if i % 2 else 1.0) * 0.99 ** i,
                               decay(0.01), decay(1)),
        "high-asymmetry": rally("high-asymmetry", lambda i: (6.0 if i % 2 else 1.0)
                                * 0.99 ** i, decay(0.01), decay(2)),
        "low-centering": rally("low-centering", lambda i: 60 * 0.95 ** i
                               * (1.5 + np.cos(1.1 * (i // 2))), lambda i: 0.05 * 0.95 ** i
                               * np.cos(1.1 * (i // 2)), decay(3)),
        "high-centering": rally("high-centering", lambda i: 80 * 0.95 ** i
                                * (1.5 + np.cos(1.6 * (i // 2))), lambda i: 0.05 * 0.95 ** i
                                * np.cos(1.6 * (i // 2)), decay(4)),
    }
    base.update(over)
    return base


def verdicts(results) -> dict[str, str]:
    return {c.key: c.verdict for c in cl.rally_claims(results)}


def test_the_constructed_set_holds_every_claim():
    got = verdicts(scenario_set())
    assert set(got) == set(cl.RALLY_CLAIMS)
    assert all(v == "held" for v in got.values()), got


def test_series_rate_is_the_growth_per_return_map():
    k = np.arange(30)
    assert series_rate(0.9 ** k) == pytest.approx(0.9)
    assert series_rate(0.9 ** k, per_return=2) == pytest.approx(0.81)
    assert series_rate(-3 * 1.1 ** k) == pytest.approx(1.1)  # magnitude, any sign
    assert math.isnan(series_rate([0.0, 1.0, 0.0]))  # too few nonzero entries
    with_zeros = np.where(k % 3 == 0, 0.0, 0.8 ** k)  # zeros are left out, not log(0)
    assert series_rate(with_zeros) == pytest.approx(0.8)


def test_no_coordination_diverges_needs_growth_and_failure():
    ok = verdicts(scenario_set())
    assert ok["no-coordination-diverges"] == "held"
    completes = rally("no-coordination", lambda i: 100 * 1.3 ** i, n=20)  # grows, no failure
    assert verdicts(scenario_set(**{"no-coordination": completes}))[
        "no-coordination-diverges"] == "not held"
    settles = rally("no-coordination", lambda i: 100 * 0.8 ** i, ended="miss", n=20)
    assert verdicts(scenario_set(**{"no-coordination": settles}))[
        "no-coordination-diverges"] == "not held"


def test_coordination_converges_by_the_rate_of_change():
    steady_growth = rally("weak-coordination", lambda i: 1.0 + 0.5 * i, lambda i: 0.005)
    assert verdicts(scenario_set(**{"weak-coordination": steady_growth}))[
        "coordination-converges"] == "not held"
    constant = rally("weak-coordination", lambda i: 1.9, lambda i: 0.005)  # settled at 1.9
    assert verdicts(scenario_set(**{"weak-coordination": constant}))[
        "coordination-converges"] == "held"
    to_zero = rally("strong-coordination", lambda i: 40 * 0.5 ** i if i < 30 else 0.0,
                    lambda i: 0.0)
    assert verdicts(scenario_set(**{"strong-coordination": to_zero}))[
        "coordination-converges"] == "held"


def test_cost_orderings_of_table_ii():
    # strong costs more than weak: not held; coordination above none: not held
    pricey = rally("strong-coordination", lambda i: 400 * 0.9 ** i, lambda i: 0.02 * 0.9 ** i,
                   lambda i: 40 * 0.9 ** i)
    got = verdicts(scenario_set(**{"strong-coordination": pricey}))
    assert got["strong-cheaper-than-weak"] == "not held"
    cheap_none = rally("no-coordination", lambda i: 1.3 ** i, lambda i: 0.01 * 1.2 ** i,
                       lambda i: 0.1, ended="out_of_workspace", n=20)
    assert verdicts(scenario_set(**{"no-coordination": cheap_none}))[
        "coordination-cheaper-than-none"] == "not held"
    low_dear = rally("low-asymmetry", lambda i: 900 * 0.99 ** i if i % 2 else 1.0,
                     lambda i: 0.01 * 0.9 ** i, lambda i: 90 * 0.9 ** i)
    assert verdicts(scenario_set(**{"low-asymmetry": low_dear}))[
        "high-asymmetry-costs-more"] == "not held"
    low_c = rally("low-centering", lambda i: 6000 * 0.95 ** i, lambda i: 0.0,
                  lambda i: 300 * 0.9 ** i)
    assert verdicts(scenario_set(**{"low-centering": low_c}))[
        "stronger-centering-costs-more"] == "not held"


def test_weak_drift_must_persist_and_strong_must_not_drift():
    # the audit's case: a drift decaying geometrically (-6.5 mm falling) is not a drift
    fading = rally("weak-coordination", lambda i: 50 * 0.9 ** i,
                   lambda i: -0.0065 * 0.97 ** i, lambda i: 5 * 0.9 ** i)
    assert verdicts(scenario_set(**{"weak-coordination": fading}))["weak-drifts"] == "not held"
    strong_drifts = rally("strong-coordination", lambda i: 40 * 0.9 ** i, lambda i: 0.004,
                          lambda i: 4 * 0.9 ** i)
    assert verdicts(scenario_set(**{"strong-coordination": strong_drifts}))[
        "weak-drifts"] == "not held"
    d = cl.drift_by_hand(scenario_set()["weak-coordination"])
    assert d["left"]["drifting"] and d["right"]["drifting"]
    assert d["left"]["rate"] == pytest.approx(1.0)


def test_centering_removes_the_drift_only_if_it_decays():
    steady = rally("low-centering", lambda i: 60 * 0.95 ** i, lambda i: -0.003,
                   lambda i: 3 * 0.9 ** i)
    assert verdicts(scenario_set(**{"low-centering": steady}))[
        "centering-removes-drift"] == "not held"
    slow = rally("low-centering", lambda i: 60 * 0.95 ** i, lambda i: -0.0065 * 0.985 ** i,
                 lambda i: 3 * 0.9 ** i)  # -6.5 mm falling 3 % per return map: it ends
    assert verdicts(scenario_set(**{"low-centering": slow}))[
        "centering-removes-drift"] == "held"


def test_centering_oscillates_in_movement_and_attention_per_hand():
    monotone = rally("high-centering", lambda i: 80 * 0.95 ** i, lambda i: 0.05 * 0.95 ** i,
                     lambda i: 4 * 0.9 ** i)
    assert verdicts(scenario_set(**{"high-centering": monotone}))[
        "centering-oscillates"] == "not held"
    # Δx_p oscillates per hand but attention decays monotonically: not held (both needed)
    calm = rally("low-centering", lambda i: 60 * 0.95 ** i,
                 lambda i: 0.05 * 0.95 ** i * np.cos(1.1 * (i // 2)), lambda i: 3 * 0.9 ** i)
    got = cl.rally_claims(scenario_set(**{"low-centering": calm}))
    osc = next(c for c in got if c.key == "centering-oscillates")
    assert osc.verdict == "not held"
    assert osc.numbers["low-centering"]["left"]["decaying"]
    assert not osc.numbers["low-centering"]["left"]["attention_decaying"]


def test_the_alternation_between_hands_is_not_an_oscillation():
    # each hand moves one way, decaying; merged, the series flips sign at every collision
    flip = rally("low-centering", lambda i: 60 * 0.95 ** i,
                 lambda i: (1 if i % 2 else -1) * 0.05 * 0.95 ** i, lambda i: 1.0)
    osc = cl.oscillation_by_hand(flip)
    assert cl.decaying(flip.series("paddle_movement")[10:])
    assert osc["left"]["sign_changes"] == 0 and osc["right"]["sign_changes"] == 0


def test_handedness_three_verdicts():
    def hands(left, right):
        return lambda i: left if i % 2 else right  # the left hand receives odd collisions

    def results(low, high, sym):
        return scenario_set(**{
            "low-asymmetry": rally("low-asymmetry", hands(*low)),
            "high-asymmetry": rally("high-asymmetry", hands(*high)),
            "strong-coordination": rally("strong-coordination", hands(*sym),
                                         lambda i: 0.02 * 0.9 ** i)})

    held = cl.handedness_claim(results((2.0, 1.0), (4.0, 1.0), (1.2, 1.0)), 2, 12)
    assert held.verdict == "held"
    weak = cl.handedness_claim(results((2.0, 1.0), (4.0, 1.0), (3.0, 1.0)), 2, 12)
    assert weak.verdict == "not held"  # no larger than the symmetric case's gap
    tie = cl.handedness_claim(results((0.0, 0.0), (0.0, 0.0), (0.0, 0.0)), 11, 40)
    assert tie.verdict == "undecided" and "tie" in tie.evidence


def _study(survival: dict[str, float], count: int = 200) -> cl.RobustnessResult:
    endings = {k: {"completed": round(v * count), "miss": 0, "infeasible": 0,
                   "out_of_workspace": count - round(v * count)} for k, v in survival.items()}
    return cl.RobustnessResult(count, 100, 1.0, 0.25, 0, endings)


def test_robustness_is_decided_by_a_test_not_by_a_level():
    base = {"no-coordination": 0.1, "strong-coordination": 0.6, "weak-coordination": 0.5,
            "low-centering": 0.9, "high-centering": 0.8}
    assert cl.robustness_claim(_study(base)).verdict == "held"
    # a centering lead of 2 points out of 200 starts is within chance: undecided
    close = {**base, "strong-coordination": 0.89}
    assert cl.robustness_claim(_study(close)).verdict == "undecided"
    # another case significantly more robust: not held
    beaten = {**base, "weak-coordination": 1.0}
    claim = cl.robustness_claim(_study(beaten))
    assert claim.verdict == "not held" and "out_of_workspace" in claim.evidence


def test_random_starts_stay_inside_the_workspace():
    cfg = RallyConfig(ball_position=0.9, ball_velocity=-0.05, horizon=10)
    d = cl.starts_around(cfg, np.random.default_rng(0), 300, limit=1.0)
    assert d.shape == (300, 4)
    assert np.all(np.abs(d[:, [0, 2, 3]]) <= 1.0)
    assert np.all(np.abs(d[:, 0] + 9 * d[:, 1]) <= 1.0)  # first collision point inside
    assert np.all(np.abs(d[:, 0] - 0.9) <= 0.25 + 1e-12)
    with pytest.raises(ValueError, match="inside the workspace"):  # no start can be inside
        cl.starts_around(RallyConfig(ball_position=0.9, ball_velocity=0.1),
                         np.random.default_rng(0), 10, limit=1.0)
    e = cl.initial_conditions_in(np.random.default_rng(1), 50, limit=0.65)
    assert np.all(np.abs(e[:, [0, 2, 3]]) <= 0.65)
    assert np.all(np.abs(e[:, 0] + 9 * e[:, 1]) <= 0.65)
