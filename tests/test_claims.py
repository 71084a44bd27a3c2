"""The paper's claims (§V-B, §V-C) checked on both parameter sets: the shipped (calibrated)
scenarios and the hand-chosen ones (``bimanual/studies/data/hand-chosen/``).

A claim that does not hold for a set is marked ``xfail(strict=True)`` with the reason, so the
suite fails if it starts to hold (and REPORT.md says "not held")."""

import pytest

from bimanual.rally.scenarios import shipped_scenarios
from bimanual.rally.simulator import simulate_rallies
from bimanual.studies.calibrate import hand_chosen_scenarios
from bimanual.studies.claims import rally_claims, robustness, robustness_claim

SETS = {"shipped": shipped_scenarios, "hand-chosen": hand_chosen_scenarios}

NOT_HELD_HAND = {
    "left-hand-more-attention-steady": "with the hand-chosen initial conditions both "
                                       "asymmetric rallies settle to zero left-hand attention "
                                       "by collision 11 (the right hand keeps a trace), so "
                                       "there is no left > right gap over 11-40 (over 2-12 "
                                       "there is: left-hand-more-attention holds)",
    "centering-oscillates": "from the hand-chosen initial conditions each hand's Δx_p changes "
                            "sign at most once in both centering rallies, not the paper's "
                            "decaying oscillations",
}


#: The claims the shipped (calibrated, docs/calibration.md) set does not produce.
NOT_HELD_SHIPPED: dict[str, str] = {
    "no-coordination-diverges": "the calibrated no-coordination rally completes 40 "
                                "collisions: its attention per hit grows (625 to about "
                                "43,000) but stays under the bound 1e4 per entry",
    "left-hand-more-attention-steady": "over collisions 11-40 the calibrated right hand keeps "
                                       "more attention than the left (low asymmetry L/R "
                                       "0.74, high 0.46; over 2-12 left > right holds)",
    "centering-removes-drift": "calibrated low centering keeps a drift of about -3 mm per "
                               "collision over the last 10 (strong coordination without "
                               "centering: under 1e-6 m)",
    "centering-oscillates": "from the calibrated initial conditions each hand's Δx_p "
                            "changes sign at most once in both centering rallies, not the "
                            "paper's decaying oscillations",
}

NOT_HELD = {"shipped": NOT_HELD_SHIPPED, "hand-chosen": NOT_HELD_HAND}
_CLAIMS: dict[str, dict] = {}


def _claims(which: str) -> dict:
    if which not in _CLAIMS:
        results = {r.config.name: r for r in simulate_rallies(SETS[which]())}
        _CLAIMS[which] = {c.key: c for c in rally_claims(results)}
    return _CLAIMS[which]


@pytest.mark.parametrize("key", [
    "no-coordination-diverges", "coordination-converges", "strong-cheaper-than-weak",
    "coordination-cheaper-than-none", "weak-drifts", "left-hand-more-attention",
    "left-hand-more-attention-steady",
    "high-asymmetry-costs-more", "centering-removes-drift", "centering-oscillates",
    "stronger-centering-costs-more",
])
@pytest.mark.parametrize("which", list(SETS))
def test_rally_claim(which, key, request):
    if key in NOT_HELD[which]:
        request.applymarker(pytest.mark.xfail(strict=True, reason=NOT_HELD[which][key]))
    c = _claims(which)[key]
    assert c.held, c.evidence


@pytest.mark.xfail(strict=True, reason="within a 1 m workspace strong coordination and both "
                   "centering cases survive exactly the same random starts (96 % of them "
                   "with either set), a tie: undecided, so centering cannot be shown to be "
                   "more robust")
@pytest.mark.parametrize("which", list(SETS))
def test_centering_most_robust(which):
    # 200 random initial conditions per scenario within [-1, 1] m (reproduce: 1,000 under
    # every reading); here the two centering cases against the others
    names = ("no-coordination", "weak-coordination", "strong-coordination", "low-centering",
             "high-centering")
    cfgs = [c for c in SETS[which]() if c.name in names]
    surv = robustness(cfgs, count=200, seed=7, collisions=40, workspace_limit=1.0)
    assert surv["no-coordination"] < surv["high-centering"]
    assert surv["weak-coordination"] < surv["strong-coordination"]
    claim = robustness_claim(surv, 200, 1.0)
    assert claim.held, claim.evidence
