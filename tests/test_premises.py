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
from bimanual.scenarios import load_scenario
from bimanual.studies import premises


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


def _stand_in(monkeypatch, four, full, given=None):
    """``simulate_rallies`` replaced: the four-dimensional rallies, the full-horizon ones and,
    for a set that is neither, the set as given, each its own stand-in."""
    def fake(configs, collisions):
        n = 0
        while n < len(configs) and configs[n].attention_dims == premises.PAPER_DIMS:
            n += 1
        assert all(c.attention_dims is None for c in configs[n:2 * n])
        return [four] * n + [full] * n + [given] * (len(configs) - 2 * n)
    monkeypatch.setattr(premises, "simulate_rallies", fake)


def _q(*last4: float) -> np.ndarray:
    return np.array([0.0] * 5 + list(last4))


def test_the_paper_truncation_is_the_rally_default():
    assert RallyConfig().attention_dims == premises.PAPER_DIMS


@pytest.mark.parametrize(("edge", "binds"), [(0.5, True), (0.0, False), (0.005, False)])
def test_the_truncation_binds_only_with_attention_at_its_edge(monkeypatch, edge, binds):
    """Attention at t = N − 3 of the four-dimensional rally above 1 % of the hit's peak binds;
    none, or below 1 %, does not; the change to the full horizon is the totals' relative
    change; a set solved over six dimensions is measured as given for q_p[N]'s share."""
    four = _Rally([_Hit(_q(edge, 0.2, 0.3, 1.0)), _Hit(_q(0.0, 0.0, 0.1, 1.0))])
    full = _Rally([_Hit(_q(0.1, 0.2, 0.3, 0.5))])
    given = _Rally([_Hit(_q(0.0, 0.0, 0.0, 2.0))])
    _stand_in(monkeypatch, four, full, given)
    (row,) = premises.premise_checks([RallyConfig(attention_dims=6)])
    assert row["binds"] is binds
    assert row["edge_share"] == (0.5 if binds else 0.0)
    assert row["peak_at_edge"] == 0.0
    assert row["hits"] == 2 and row["attention_dims"] == 6
    a4, af = four.totals(12)["attention"], full.totals(12)["attention"]
    assert row["full_horizon_change"]["attention"] == pytest.approx(af / a4 - 1, rel=1e-12)
    assert row["last_share"] == 1.0  # the set as given, not the four-dimensional rally


def test_no_hit_with_attention_measures_nothing(monkeypatch):
    _stand_in(monkeypatch, _Rally([]), _Rally([]))
    (row,) = premises.premise_checks([RallyConfig()])
    assert row["binds"] is None and row["dominates"] is None and row["hits"] == 0


@pytest.mark.parametrize(("last", "dominates"), [(1.0, True), (0.1, False)])
def test_q_p_n_dominates_when_it_carries_most_of_the_cost(monkeypatch, last, dominates):
    """q_p[N]'s share of q_pᵀq_p, measured on the set as given (here the full horizon, whose
    stand-in differs from the four-dimensional one), decides dominance (50 %)."""
    given = _Rally([_Hit(_q(0.0, 0.3, 0.3, last))])
    four = _Rally([_Hit(_q(0.0, 0.0, 0.0, 1.0 - last + 0.5))])
    _stand_in(monkeypatch, four, given)
    (row,) = premises.premise_checks([RallyConfig(attention_dims=None)])
    assert row["last_share"] == pytest.approx(last ** 2 / (0.18 + last ** 2), rel=1e-12)
    assert row["dominates"] is dominates
    assert "does not dominate in: " + ("none" if dominates else "rally") in "\n".join(
        premises.premise_lines([row], "test"))


def test_real_rallies_agree_with_the_rallies_run_one_at_a_time():
    """On the shipped strong-coordination rally (solved over the full horizon), the batch's
    rows follow from the same rally simulated alone in four dimensions (the truncation) and as
    given (q_p[N]'s share)."""
    cfg = load_scenario("strong-coordination")
    assert cfg.attention_dims in (None, cfg.horizon - 1)
    (row,) = premises.premise_checks([cfg])

    def attention(c):
        r = simulate_rally(c, collisions=12)
        q = np.array([x.attention for x in r.collisions[:12]
                      if x.status in ("optimal", "not_converged") and x.attention_cost > 0])
        return r, q

    r4, q = attention(replace(cfg, attention_dims=4))
    assert row["hits"] == len(q) > 0
    assert row["edge_share"] == pytest.approx(np.mean(q[:, -4] > 0.01 * q.max(axis=1)))
    assert row["peak_at_edge"] == pytest.approx(np.mean(np.argmax(q, axis=1) == 5))
    rf, qf = attention(cfg)
    assert row["last_share"] == pytest.approx((qf[:, -1] ** 2).sum() / (qf ** 2).sum(),
                                              rel=1e-6)
    t4, tf = r4.totals(12)["attention"], rf.totals(12)["attention"]
    # the batch and the single rally solve the same problems; the solver's tolerance is
    # 1e-9 relative per collision
    assert row["full_horizon_change"]["attention"] == pytest.approx(tf / t4 - 1, abs=1e-6)
