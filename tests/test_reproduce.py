"""``bimanual.studies.reproduce``: the §V-B claims of the report's top table, each on a
constructed single-collision report where it must hold and one where it must not."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from bimanual.studies.reproduce import single_collision_claims


def _task(attention, spread=1.0, ratio_1d=1.5, gap=0.01):
    a = np.asarray(attention, float)
    sq = a ** 2
    return SimpleNamespace(attention=a, last_two_fraction=float(sq[-2:].sum() / sq.sum()),
                           spread=spread, ratio_1d=ratio_1d, cost=100.0,
                           cost_1d=100.0 * ratio_1d, truncation_gap_4=gap)


def _verdicts(easy, hard) -> dict[str, bool]:
    return {c.key: c.held for c in single_collision_claims(SimpleNamespace(easy=easy,
                                                                           hard=hard))}


PAPER_LIKE = dict(easy=_task([0, 0, 0, 0, 0, 0, 0.1, 1, 5], spread=0.5),
                  hard=_task([0, 0, 0, 0, 0.5, 1, 2, 3, 4], spread=1.5, ratio_1d=1.82))


def test_every_sv_b_claim_holds_on_a_report_shaped_like_fig_5():
    assert _verdicts(**PAPER_LIKE) == {"attention-at-end": True, "hard-wider-window": True,
                                       "one-dim-costs-more": True, "truncation-close": True}


@pytest.mark.parametrize(("key", "change"), [
    # the largest entry before t = N
    ("attention-at-end", dict(easy=_task([0, 0, 0, 0, 0, 0, 0.1, 5, 1], spread=0.5))),
    # the last two steps carry under half
    ("attention-at-end", dict(hard=_task([2, 2, 2, 2, 2, 2, 2, 1, 2.5], spread=1.5))),
    ("hard-wider-window", dict(hard=_task([0, 0, 0, 0, 0.5, 1, 2, 3, 4], spread=0.4))),
    ("one-dim-costs-more", dict(hard=_task([0, 0, 0, 0, 0.5, 1, 2, 3, 4], spread=1.5,
                                           ratio_1d=0.9))),
    ("truncation-close", dict(easy=_task([0, 0, 0, 0, 0, 0, 0.1, 1, 5], spread=0.5,
                                         gap=0.2))),
])
def test_each_sv_b_claim_fails_where_it_must(key, change):
    """Changing one feature of the paper-like report makes that claim, and only that one,
    not hold."""
    verdicts = _verdicts(**{**PAPER_LIKE, **change})
    assert verdicts[key] is False
    assert all(v for k, v in verdicts.items() if k != key)
