"""The paper's claims (§V-B, §V-C) checked on the shipped scenarios.

A claim that does not hold in this implementation is marked ``xfail(strict=True)`` with the
reason, so the suite fails if it starts to hold (and REPORT.md says "not held")."""

import pytest

from bimanual.claims import rally_claims, robustness, robustness_claim
from bimanual.rally import simulate_rallies
from bimanual.scenarios import load_scenario, shipped_scenarios

NOT_HELD = {
    "weak-drifts": "weak coordination does drift (about 0.26 m per collision), but strong "
                   "coordination also keeps a small drift after 40 collisions (about -0.02 m), "
                   "so the contrast of the claim fails our 1 mm threshold",
    "centering-removes-drift": "the centering rallies settle without the sign changes of a "
                               "decaying oscillation from the shipped initial conditions",
}


@pytest.fixture(scope="module")
def claims():
    results = {r.config.name: r for r in simulate_rallies(shipped_scenarios())}
    return {c.key: c for c in rally_claims(results)}


@pytest.mark.parametrize("key", [
    "no-coordination-diverges", "coordination-converges", "strong-cheaper-than-weak",
    "coordination-cheaper-than-none", "weak-drifts", "left-hand-more-attention",
    "high-asymmetry-costs-more", "centering-removes-drift", "stronger-centering-costs-more",
])
def test_rally_claim(claims, key, request):
    if key in NOT_HELD:
        request.applymarker(pytest.mark.xfail(strict=True, reason=NOT_HELD[key]))
    c = claims[key]
    assert c.held, c.evidence


def test_centering_most_robust():
    # reproduce uses 200 initial conditions per scenario; the suite uses 24 to stay fast
    cfgs = [load_scenario(n) for n in ("no-coordination", "strong-coordination",
                                       "high-centering")]
    surv = robustness(cfgs, count=24, seed=7)
    claim = robustness_claim(surv, 24)
    assert claim.held, claim.evidence
    assert surv["no-coordination"] < surv["high-centering"]
