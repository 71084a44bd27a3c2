"""The claims measured as the paper states them (docs/paper-mapping.md, section d): the
three verdicts on synthetic rallies whose answer is known by construction, and every claim
under every reading of the paper on both scenario sets (the shipped, calibrated one and the
hand-chosen one)."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import pytest

from bimanual.rally.scenarios import shipped_scenarios
from bimanual.rally.simulator import simulate_rallies
from bimanual.studies.calibrate import hand_chosen_scenarios
from bimanual.studies.claims import (
    READINGS,
    claims_by_reading,
    decaying,
    handedness_claim,
    margin_tension,
    oscillation_by_hand,
    rally_claims,
    robustness_claim,
    with_reading,
)


@dataclass
class Fake:
    """A rally with given per-collision values (the fields the claims read)."""

    collisions: list = field(default_factory=list)
    ended: str = "completed"

    def series(self, name: str) -> np.ndarray:
        return np.array([getattr(c, name) for c in self.collisions], dtype=float)


def fake(movement, attention=None, ball=None) -> Fake:
    n = len(movement)
    attention = np.zeros(n) if attention is None else attention
    ball = np.zeros(n) if ball is None else ball
    return Fake([SimpleNamespace(index=i + 1, side="right" if i % 2 == 0 else "left",
                                 paddle_movement=float(movement[i]),
                                 attention_cost=float(attention[i]),
                                 ball_position=float(ball[i])) for i in range(n)])


def test_alternation_between_hands_is_not_an_oscillation():
    # each hand moves one way, decaying; merged, the series flips sign at every collision
    k = np.arange(40)
    m = np.where(k % 2 == 0, 1.0, -1.0) * 0.5 ** (k / 4)
    osc = oscillation_by_hand(fake(m))
    assert decaying(m)  # the merged series would have "oscillated"
    assert osc["left"]["sign_changes"] == 0 and osc["right"]["sign_changes"] == 0
    assert not osc["left"]["decaying"] and not osc["right"]["decaying"]


def test_per_hand_decaying_oscillation_is_found():
    k = np.arange(40)
    per_hand = np.cos(np.pi * (k // 2) / 3) * 0.8 ** (k // 2)  # each hand: a damped cosine
    osc = oscillation_by_hand(fake(per_hand, ball=per_hand))
    assert osc["left"]["decaying"] and osc["right"]["decaying"]
    assert osc["left"]["sign_changes"] >= 2 and osc["ball"]["decaying"]


def _hand_results(low, high, sym):
    """Rallies with the given (left, right) attention in every collision 1..40."""
    def r(lr):
        att = np.array([lr[0] if i % 2 else lr[1] for i in range(40)])
        return fake(np.zeros(40), attention=att)
    return {"low-asymmetry": r(low), "high-asymmetry": r(high), "strong-coordination": r(sym)}


def test_handedness_three_verdicts():
    held = handedness_claim(_hand_results((2.0, 1.0), (4.0, 1.0), (1.2, 1.0)), 2, 12)
    assert held.held is True and held.verdict == "held"
    # the gap is no larger than in the symmetric case: not held
    weak = handedness_claim(_hand_results((2.0, 1.0), (4.0, 1.0), (3.0, 1.0)), 2, 12)
    assert weak.held is False and weak.verdict == "not held"
    # both hands at zero attention: a tie, undecided (not "not held")
    tie = handedness_claim(_hand_results((0.0, 0.0), (0.0, 0.0), (0.0, 0.0)), 11, 40)
    assert tie.held is None and tie.verdict == "undecided"
    assert tie.key == "left-hand-more-attention-steady" and "tie" in tie.evidence


def test_robustness_tie_is_undecided():
    surv = {"strong-coordination": 1.0, "low-centering": 1.0, "weak-coordination": 0.0}
    assert robustness_claim(surv, 10).verdict == "undecided"
    assert robustness_claim({**surv, "strong-coordination": 0.9}, 10).verdict == "held"
    assert robustness_claim({**surv, "low-centering": 0.8}, 10).verdict == "not held"


#: verdicts on the hand-chosen scenarios that are not "held", per reading name;
#: every other claim is expected to hold. Each entry says why (measured, REPORT.md).
NOT_HELD = {
    "centering-oscillates": "per hand, Δx_p changes sign at most once: the centering rallies "
                            "settle without the paper's decaying oscillations",
    "left-hand-more-attention-steady": "both asymmetric rallies settle at zero left-hand "
                                       "attention by collision 11 (eps_c = 0.01 m), the right "
                                       "hand keeps a trace: no left > right gap over 11-40",
}


#: under the constrained reading both asymmetric rallies end ``infeasible`` at collisions
#: 7-11: their next hit becomes easier than eps_c (|alpha| < eps_c with c = 1), which eq. (24)
#: read literally cannot plan (reading note 3)
NOT_HELD_CONSTRAINED = {"left-hand-more-attention", "high-asymmetry-costs-more"}


#: the same for the shipped (calibrated, docs/calibration.md) scenarios: measured findings,
#: each with its reason
NOT_HELD_SHIPPED = {
    "no-coordination-diverges": "the no-coordination rally completes 40 collisions (attention "
                                "per hit grows but stays under the bound 1e4)",
    "left-hand-more-attention-steady": "over collisions 11-40 the right hand keeps more "
                                       "attention than the left",
    "centering-removes-drift": "low centering keeps a drift of about -3 mm per collision",
    "centering-oscillates": "per hand, Δx_p changes sign at most once",
}
#: under the constrained reading calibrated weak coordination ends ``infeasible`` at
#: collision 6-7 (its next hit easier than eps_c cannot be planned, reading note 3), so it
#: neither converges nor drifts nor compares; under ``hold`` neither weak nor strong
#: coordination converges
NOT_HELD_SHIPPED_CONSTRAINED = {"coordination-converges", "strong-cheaper-than-weak",
                                "weak-drifts"}
NOT_HELD_SHIPPED_HOLD = {"coordination-converges"}

SETS = {"shipped": shipped_scenarios, "hand-chosen": hand_chosen_scenarios}


def _expected_not_held(which: str, reading: str) -> set[str]:
    if which == "hand-chosen":
        return set(NOT_HELD) | (NOT_HELD_CONSTRAINED if reading.startswith("constrained")
                                else set())
    out = set(NOT_HELD_SHIPPED)
    if reading.startswith("constrained"):
        out |= NOT_HELD_SHIPPED_CONSTRAINED
    if reading.endswith("hold"):
        out |= NOT_HELD_SHIPPED_HOLD
    return out


_BY_READING: dict[str, dict] = {}


def _by_reading(which: str) -> dict:
    if which not in _BY_READING:
        cfgs = SETS[which]()
        out = {}
        for reading in READINGS:
            res = simulate_rallies(with_reading(cfgs, reading))
            out[reading.name] = {c.key: c for c in rally_claims({r.config.name: r
                                                                 for r in res})}
        _BY_READING[which] = out
    return _BY_READING[which]


@pytest.mark.parametrize("reading", [r.name for r in READINGS])
@pytest.mark.parametrize("which", list(SETS))
def test_claims_under_every_reading(which, reading):
    claims = _by_reading(which)[reading]
    verdicts = {k: c.verdict for k, c in claims.items()}
    extra = _expected_not_held(which, reading)
    want = {k: ("not held" if k in extra else "held") for k in claims}
    assert verdicts == want, {k: claims[k].evidence for k in claims if verdicts[k] != want[k]}


def test_reading_table_and_tension_small():
    """The table machinery on a few random starts (the full study runs in reproduce)."""
    cfgs = hand_chosen_scenarios()
    table = claims_by_reading({"hand-chosen": cfgs, "again": cfgs}, readings=READINGS[:2],
                              count=6, collisions=40)
    assert len(table.columns) == 4 and table.columns[0] == ("hand-chosen", "clamped, coast")
    for s, r in table.columns:
        for k, _ in table.claims:
            cell = table.cells[(s, r, k)]
            assert cell.verdict in ("held", "not held", "undecided")
            if k == "centering-most-robust":  # about the population: no rate
                assert cell.rate is None and cell.undecided is None
            else:
                assert 0.0 <= cell.rate <= 1.0 and 0.0 <= cell.undecided <= 1.0
    # the two sets are the same scenarios: the same cells
    for k, _ in table.claims:
        assert table.cells[("hand-chosen", "clamped, coast", k)] == table.cells[
            ("again", "clamped, coast", k)]
    surv = table.survival[("hand-chosen", "clamped, coast")]
    assert surv["weak-coordination"] <= surv["strong-coordination"]
    d = table.to_dict()
    assert d["claims"][0]["cells"][0]["verdict"] in ("held", "not held", "undecided")
    assert any("centering-oscillates" in line for line in table.to_markdown())
    rows = margin_tension(cfgs, margins=(0.01, 0.03), readings=READINGS[:1])
    assert [r["margin"] for r in rows] == [0.01, 0.03]
    assert all(r["handedness"] in ("held", "not held", "undecided") for r in rows)
    from bimanual.studies.readings_report import claims_json, readings_lines, tension_lines

    md = "\n".join(readings_lines(table) + tension_lines(rows))
    assert "does not produce under any reading tried" in md and "ε_c tension" in md
    for k in table.never_held():
        assert all(v != "held" for v in table.verdicts(k))
    js = claims_json(rally_claims({r.config.name: r for r in simulate_rallies(cfgs)}), table,
                     rows)
    verdicts = {c["verdict"] for c in js["claims"]}
    assert verdicts <= {"held", "not held", "undecided"} and "not held" in verdicts
    import json

    from bimanual.studies.reproduce import _json

    back = json.loads(_json(js))  # strict JSON (no NaN), as reproduce writes claims.json
    assert back["readings"]["columns"][0] == {"set": "hand-chosen", "reading": "clamped, coast"}


def test_report_covers_both_sets_shipped_first():
    """Issue 10, item 4: the report's claims x readings table covers the calibrated and the
    hand-chosen initial conditions; the shipped set comes first (the robustness claim and
    the random-start rates of the report are read from the first column group)."""
    from bimanual.studies.reproduce import scenario_sets

    sets = scenario_sets(shipped_scenarios())
    assert list(sets) == ["calibrated (shipped)", "hand-chosen"]
    assert sets["calibrated (shipped)"] == shipped_scenarios()
    assert sets["hand-chosen"] == hand_chosen_scenarios()
    flipped = scenario_sets(hand_chosen_scenarios())
    assert list(flipped) == ["hand-chosen (shipped)", "calibrated"]


def test_no_nan_in_evidence_when_a_rally_fails_early():
    """Under the constrained reading the calibrated weak rally ends infeasible at collision
    6: its drift is undefined, and the evidence says so (no "nan" in the report)."""
    cfgs = with_reading(shipped_scenarios(), READINGS[2])
    assert READINGS[2].estimate == "constrained"
    claims = rally_claims({r.config.name: r for r in simulate_rallies(cfgs, collisions=12)})
    for c in claims:
        assert "nan" not in c.evidence.lower().replace("dominant", ""), (c.key, c.evidence)
    weak = next(c for c in claims if c.key == "weak-drifts")
    assert "undefined" in weak.evidence and "ended 'infeasible'" in weak.evidence
