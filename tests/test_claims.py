"""The paper's claims (§V-B, §V-C) checked on the shipped scenarios.

A claim that does not hold in this implementation is marked ``xfail(strict=True)`` with the
reason, so the suite fails if it starts to hold (and REPORT.md says "not held")."""

import pytest

from bimanual.rally.scenarios import load_scenario, shipped_scenarios
from bimanual.rally.simulator import simulate_rallies
from bimanual.studies.claims import rally_claims, robustness, robustness_claim

NOT_HELD = {
    "left-hand-more-attention-steady": "with the shipped initial conditions both "
                                       "asymmetric rallies settle to zero left-hand attention "
                                       "by collision 11 (the right hand keeps a trace), so "
                                       "there is no left > right gap over 11-40 (over 2-12 "
                                       "there is: left-hand-more-attention holds)",
    "centering-oscillates": "from the shipped initial conditions each hand's Δx_p changes "
                            "sign at most once in both centering rallies, not the paper's "
                            "decaying oscillations",
}


@pytest.fixture(scope="module")
def claims():
    results = {r.config.name: r for r in simulate_rallies(shipped_scenarios())}
    return {c.key: c for c in rally_claims(results)}


@pytest.mark.parametrize("key", [
    "no-coordination-diverges", "coordination-converges", "strong-cheaper-than-weak",
    "coordination-cheaper-than-none", "weak-drifts", "left-hand-more-attention",
    "left-hand-more-attention-steady",
    "high-asymmetry-costs-more", "centering-removes-drift", "centering-oscillates",
    "stronger-centering-costs-more",
])
def test_rally_claim(claims, key, request):
    if key in NOT_HELD:
        request.applymarker(pytest.mark.xfail(strict=True, reason=NOT_HELD[key]))
    c = claims[key]
    assert c.held, c.evidence


@pytest.mark.xfail(strict=True, reason="within a 1 m workspace strong coordination and both "
                   "centering cases survive exactly the same random starts (the only failures "
                   "are starts whose first hit is already outside the workspace), a tie: "
                   "undecided, so centering cannot be shown to be more robust")
def test_centering_most_robust():
    # 200 random initial conditions per scenario within [-1, 1] m (reproduce: 1,000 under
    # every reading); here the two centering cases against the others
    cfgs = [load_scenario(n) for n in ("no-coordination", "weak-coordination",
                                       "strong-coordination", "low-centering",
                                       "high-centering")]
    surv = robustness(cfgs, count=200, seed=7, collisions=40, workspace_limit=1.0)
    assert surv["no-coordination"] < surv["high-centering"]
    assert surv["weak-coordination"] < surv["strong-coordination"]
    claim = robustness_claim(surv, 200, 1.0)
    assert claim.held, claim.evidence
