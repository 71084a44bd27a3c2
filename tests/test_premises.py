"""``bimanual.studies.premises``: the paper's four-dimensional truncation binds when a hit puts
attention on ``t = N − 3``, ``q_p[N]`` dominates when it carries most of ``q_pᵀq_p``; checked
on constructed rallies where each must hold and where it must not, and on real rallies against
the rallies simulated one at a time."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

from bimanual.config import RallyConfig
from bimanual.rally import simulate_rally
from bimanual.studies import premises
from bimanual.studies.calibrate import hand_chosen_scenarios


@dataclass
class _Hit:
    attention: np.ndarray
    status: str = "optimal"

    @property
    def attention_cost(self) -> float:
        return float(self.attention @ self.attention)


@dataclass
class _Rally:
    collisions: list
    ended: str = "completed"

    def totals(self, first: int) -> dict:
        att = sum(c.attention_cost for c in self.collisions[:first])
        return {"attention": att, "control": 1.0}


def _stand_in(monkeypatch, given, four, full):
    def fake(configs, collisions):
        n = len(configs) // 3
        assert [c.attention_dims for c in configs[n:2 * n]] == [premises.PAPER_DIMS] * n
        assert all(c.attention_dims is None for c in configs[2 * n:])
        return [given] * n + [four] * n + [full] * n
    monkeypatch.setattr(premises, "simulate_rallies", fake)


def _q(*last4: float) -> np.ndarray:
    return np.array([0.0] * 5 + list(last4))


def test_the_paper_truncation_is_the_rally_default():
    assert RallyConfig().attention_dims == premises.PAPER_DIMS


@pytest.mark.parametrize(("edge", "binds"), [(0.5, True), (0.0, False), (0.005, False)])
def test_the_truncation_binds_only_with_attention_at_its_edge(monkeypatch, edge, binds):
    """Attention at t = N − 3 above 1 % of the hit's peak binds; none, or below 1 %, does
    not; the change to the full horizon is the totals' relative change."""
    four = _Rally([_Hit(_q(edge, 0.2, 0.3, 1.0)), _Hit(_q(0.0, 0.0, 0.1, 1.0))])
    full = _Rally([_Hit(_q(0.1, 0.2, 0.3, 0.5))])
    _stand_in(monkeypatch, four, four, full)
    (row,) = premises.premise_checks([RallyConfig()])
    assert row["binds"] is binds
    assert row["edge_share"] == (0.5 if binds else 0.0)
    assert row["peak_at_edge"] == 0.0
    a4, af = four.totals(12)["attention"], full.totals(12)["attention"]
    assert row["full_horizon_change"]["attention"] == pytest.approx(af / a4 - 1, rel=1e-12)


@pytest.mark.parametrize(("last", "dominates"), [(1.0, True), (0.1, False)])
def test_q_p_n_dominates_when_it_carries_most_of_the_cost(monkeypatch, last, dominates):
    """q_p[N]'s share of q_pᵀq_p, measured on the set as given, decides dominance (50 %)."""
    given = _Rally([_Hit(_q(0.0, 0.3, 0.3, last))])
    _stand_in(monkeypatch, given, given, given)
    (row,) = premises.premise_checks([RallyConfig()])
    assert row["last_share"] == pytest.approx(last ** 2 / (0.18 + last ** 2), rel=1e-12)
    assert row["dominates"] is dominates
    assert "does not dominate in: " + ("none" if dominates else "rally") in "\n".join(
        premises.premise_lines([row], "test"))


def test_real_rallies_agree_with_the_rallies_run_one_at_a_time():
    """On the hand-chosen strong-coordination rally, the batch's rows follow from the same
    rally simulated alone in four dimensions and over the full horizon."""
    cfg = next(c for c in hand_chosen_scenarios() if c.name == "strong-coordination")
    (row,) = premises.premise_checks([cfg])
    r4 = simulate_rally(replace(cfg, attention_dims=4), collisions=12)
    hits = [c.attention for c in r4.collisions[:12]
            if c.status in ("optimal", "not_converged") and c.attention_cost > 0]
    q = np.array(hits)
    assert row["hits"] == len(hits) > 0
    assert row["edge_share"] == pytest.approx(np.mean(q[:, -4] > 0.01 * q.max(axis=1)))
    assert row["peak_at_edge"] == pytest.approx(np.mean(np.argmax(q, axis=1) == 5))
    rf = simulate_rally(replace(cfg, attention_dims=None), collisions=12)
    t4, tf = r4.totals(12)["attention"], rf.totals(12)["attention"]
    # the batch and the single rally solve the same problems; the solver's tolerance is
    # 1e-9 relative per collision
    assert row["full_horizon_change"]["attention"] == pytest.approx(tf / t4 - 1, abs=1e-6)
