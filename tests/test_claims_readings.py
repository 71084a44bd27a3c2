"""Every claim under every reading of the paper (``bimanual.studies.claims``, docs/paper-
mapping.md section d) on both scenario sets, the claims × readings table with its further
initial conditions, the ε_c tension, and the robustness and generality studies on small
counts (the full ones run in ``bimanual reproduce``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bimanual.rally.scenarios import shipped_scenarios
from bimanual.rally.simulator import simulate_rallies
from bimanual.studies.calibrate import hand_chosen_scenarios
from bimanual.studies.claims import (
    RALLY_CLAIMS,
    TREND_COLLISIONS,
    WORKSPACE_LIMIT,
    generality,
    rally_claims,
    robustness_claim,
    robustness_study,
)
from bimanual.studies.readings_report import (
    READINGS,
    claims_by_reading,
    margin_tension,
    with_reading,
)

#: the hand-chosen set inside the 1 m workspace, under every reading: no coordination leaves
#: the workspace at collision 2 (no growth to measure), weak coordination drifts out of it at
#: collision 5 (it neither converges nor compares), both asymmetric rallies settle at zero
#: left-hand attention by collision 11, and the centering rallies settle without sign changes
NOT_HELD_HAND = {"no-coordination-diverges", "coordination-converges",
                 "strong-cheaper-than-weak", "weak-drifts", "left-hand-more-attention-steady",
                 "centering-oscillates"}
#: under the constrained reading both asymmetric rallies end ``infeasible``: their next hit
#: becomes easier than eps_c, which eq. (24) read literally cannot plan (reading note 3)
NOT_HELD_HAND_CONSTRAINED = {"left-hand-more-attention", "high-asymmetry-costs-more"}

#: the shipped (calibrated) set inside its workspace, under the default reading: measured,
#: each with its reason (docs/calibration.md, REPORT.md; the claim costs' table there gives
#: the lowest Table II error of a fit that holds each of them)
NOT_HELD_SHIPPED: dict[str, str] = {
    "strong-cheaper-than-weak": "strong coordination's 12 hits cost more attention than weak's",
    "weak-drifts": "weak coordination's Δx_p decays geometrically to zero, as strong's does",
    "left-hand-more-attention": "high asymmetry's left hand attends less than its right over "
                                "collisions 2-12",
    "left-hand-more-attention-steady": "both asymmetric rallies need no attention from "
                                       "collision 11 on: a tie, undecided",
    "centering-oscillates": "the centering rallies settle without a sign change from "
                            "collision 11 on",
}
#: and the further claims not held under the other readings, by reading name: holding the
#: idle paddle makes coordination dearer than none (no coordination's 12 hits 991.6 against
#: 753.8 weak and 765 strong under the clamped estimate)
_HOLD = {"coordination-cheaper-than-none"}
NOT_HELD_SHIPPED_READINGS: dict[str, set[str]] = {
    f"{e}, hold": _HOLD for e in ("clamped", "signed", "constrained")}
#: of those, the ones whose verdict is "undecided" (a tie), not "not held", under every
#: reading: both asymmetric rallies need no attention from collision 11 on
UNDECIDED_SHIPPED = {"left-hand-more-attention-steady"}

SETS = {"shipped": shipped_scenarios, "hand-chosen": hand_chosen_scenarios}


def _expected_not_held(which: str, reading: str) -> set[str]:
    if which == "hand-chosen":
        return NOT_HELD_HAND | (NOT_HELD_HAND_CONSTRAINED if reading.startswith("constrained")
                                else set())
    return set(NOT_HELD_SHIPPED) | NOT_HELD_SHIPPED_READINGS.get(reading, set())


_BY_READING: dict[str, dict] = {}


def _by_reading(which: str) -> dict:
    if which not in _BY_READING:
        cfgs = SETS[which]()
        batch = [c for r in READINGS for c in with_reading(cfgs, r, WORKSPACE_LIMIT)]
        res = simulate_rallies(batch, collisions=TREND_COLLISIONS)
        k = len(cfgs)
        _BY_READING[which] = {
            r.name: {c.key: c for c in rally_claims({x.config.name: x
                                                     for x in res[i * k:(i + 1) * k]})}
            for i, r in enumerate(READINGS)}
    return _BY_READING[which]


@pytest.mark.parametrize("reading", [r.name for r in READINGS])
@pytest.mark.parametrize("which", list(SETS))
def test_claims_under_every_reading(which, reading):
    claims = _by_reading(which)[reading]
    assert tuple(claims) == RALLY_CLAIMS
    verdicts = {k: c.verdict for k, c in claims.items()}
    extra = _expected_not_held(which, reading)
    want = {k: ("held" if k not in extra else "undecided" if which == "shipped"
                and k in UNDECIDED_SHIPPED else "not held") for k in claims}
    assert verdicts == want, {k: claims[k].evidence for k in claims if verdicts[k] != want[k]}


def test_reading_table_and_tension_small():
    """The table machinery on one further set (the report uses three)."""
    cfgs = hand_chosen_scenarios()
    table = claims_by_reading({"hand-chosen": cfgs, "again": cfgs}, readings=READINGS[:2],
                              sets=1, collisions=40)
    assert len(table.columns) == 4 and table.columns[0] == ("hand-chosen", "clamped, coast")
    for s, r in table.columns:
        for k, _ in table.claims:
            cell = table.cells[(s, r, k)]
            assert cell.verdict in ("held", "not held", "undecided")
            assert len(cell.general) == 1 and cell.general[0] in ("held", "not held",
                                                                  "undecided")
    for k, _ in table.claims:  # the two sets are the same scenarios: the same cells
        assert table.cells[("hand-chosen", "clamped, coast", k)] == table.cells[
            ("again", "clamped, coast", k)]
    d = table.to_dict()
    assert d["claims"][0]["cells"][0]["verdict"] in ("held", "not held", "undecided")
    assert any("centering-oscillates" in line for line in table.to_markdown())
    rows = margin_tension(cfgs, margins=(0.01, 0.03), readings=READINGS[:1], collisions=40)
    assert [r["margin"] for r in rows] == [0.01, 0.03]
    assert all(r["handedness"] in ("held", "not held", "undecided") for r in rows)
    from bimanual.studies.readings_report import claims_json, readings_lines, tension_lines

    md = "\n".join(readings_lines(table) + tension_lines(rows))
    assert "does not produce under any reading tried" in md and "ε_c tension" in md
    for k in table.never_held():
        assert all(v != "held" for v in table.verdicts(k))
    claims = rally_claims({r.config.name: r for r in simulate_rallies(cfgs)})
    js = claims_json(claims, table, rows, {c.key: ["held"] for c in claims})
    verdicts = {c["verdict"] for c in js["claims"]}
    assert verdicts <= {"held", "not held", "undecided"} and "not held" in verdicts
    assert js["claims"][0]["further_sets"] == ["held"]
    from bimanual.studies.reproduce import _json

    back = json.loads(_json(js))  # strict JSON (no NaN), as reproduce writes claims.json
    assert back["readings"]["columns"][0] == {"set": "hand-chosen", "reading": "clamped, coast"}


def test_report_covers_both_sets_shipped_first():
    """The report's claims x readings table covers the calibrated and the hand-chosen
    initial conditions; the shipped set comes first."""
    from bimanual.studies.reproduce import scenario_sets

    sets = scenario_sets(shipped_scenarios())
    assert list(sets) == ["calibrated (shipped)", "hand-chosen"]
    assert sets["calibrated (shipped)"] == shipped_scenarios()
    assert sets["hand-chosen"] == hand_chosen_scenarios()
    flipped = scenario_sets(hand_chosen_scenarios())
    assert list(flipped) == ["hand-chosen (shipped)", "calibrated"]


def test_no_nan_in_evidence_when_a_rally_fails_early():
    """Inside the workspace the hand-chosen weak rally drifts out at collision 5: the
    evidence says how it ended, and no "nan" reaches the report."""
    cfgs = with_reading(hand_chosen_scenarios(), READINGS[0], WORKSPACE_LIMIT)
    claims = rally_claims({r.config.name: r for r in simulate_rallies(cfgs, collisions=40)})
    for c in claims:
        assert "nan" not in c.evidence.lower(), (c.key, c.evidence)
    weak = next(c for c in claims if c.key == "weak-drifts")
    assert "ended 'out_of_workspace'" in weak.evidence


def test_robustness_and_generality_small():
    """The studies behind the robustness claim and the "how general" column, on a few
    starts: the same draws for every scenario, every start accounted for by its ending."""
    cfgs = shipped_scenarios()
    study = robustness_study(cfgs, count=8, collisions=20)
    assert set(study.endings) == {c.name for c in cfgs}
    assert all(sum(v.values()) == 8 for v in study.endings.values())
    claim = robustness_claim(study)
    assert claim.verdict in ("held", "not held", "undecided") and "z =" in claim.evidence
    gen = generality(cfgs, sets=2, collisions=20, robustness_count=4)
    assert len(gen["states"]) == 2 and len(gen["claims"]) == 2
    assert [c.key for c in gen["claims"][0]] == [*RALLY_CLAIMS, "centering-most-robust"]
    states = np.array(gen["states"])
    assert np.all(np.abs(states[:, [0, 2, 3]]) <= WORKSPACE_LIMIT)
