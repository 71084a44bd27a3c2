r"""Checks of the premises behind the paper's numbers, per scenario (§V, eq. 20).

The paper solves the attention problem "in four dimensions (``N`` to ``N − 3``), which yields
similar solutions to the solutions over the entire horizon", and derives the estimate (20)
of the other hand's attention from ``q_p[N]`` alone. Both are premises a rally can violate:

* **The truncation binds** when the optimum of the paper's four dimensions puts attention on
  their first entry (``t = N − 3``): then the full horizon would spread it further back.
  Measured per rally over the hits of Table II, whatever truncation the set itself uses: the
  share of hits of the four-dimensional rally with attention at ``t = N − 3`` above
  :data:`EDGE_SHARE` of the hit's largest entry, the share whose largest entry *is* at
  ``t = N − 3``, and the change of the Table II totals from the four dimensions to the full
  horizon (``attention_dims = N − 1``).
* **``q_p[N]`` dominates** when it carries more than half of the attention cost
  ``q_p^T q_p`` summed over those hits (:data:`DOMINANT_SHARE`), measured on the set as
  given (the rallies its numbers come from).

:func:`premise_checks` runs each scenario in the paper's four dimensions and over the full
horizon (and as given, where that is neither) in one lockstep batch. A scenario whose
four-dimensional rally has no hit with attention reports ``binds = None``: nothing measured.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ..rally.simulator import RallyConfig, RallyResult, simulate_rallies

__all__ = ["premise_checks", "premise_lines", "PAPER_DIMS", "EDGE_SHARE", "DOMINANT_SHARE"]

#: the paper's truncation: "we solve the attention problem in four dimensions (N to N − 3)"
PAPER_DIMS = 4

#: attention at the truncation's edge above this share of the hit's largest entry binds
EDGE_SHARE = 0.01
#: ``q_p[N]`` dominates when its share of ``q_p^T q_p`` exceeds this
DOMINANT_SHARE = 0.5


def _hits(res: RallyResult, first: int) -> list:
    return [c for c in res.collisions[:first] if c.status in ("optimal", "not_converged")
            and c.attention_cost > 0]


def premise_checks(configs: Sequence[RallyConfig], first: int = 12) -> list[dict]:
    """Per scenario: whether the paper's four-dimensional truncation binds and whether
    ``q_p[N]`` dominates over its first ``first`` collisions (module docstring)."""
    configs = list(configs)
    four = [replace(c, attention_dims=PAPER_DIMS) for c in configs]
    full = [replace(c, attention_dims=None) for c in configs]
    # the set as given is run on its own only where it is neither of the two
    own = [c for c in configs if _dims(c) not in (PAPER_DIMS, c.horizon - 1)]
    n = len(configs)
    res = simulate_rallies(four + full + own, collisions=first)
    mine = iter(res[2 * n:])
    given = [res[k] if _dims(c) == PAPER_DIMS else res[n + k] if _dims(c) == c.horizon - 1
             else next(mine) for k, c in enumerate(configs)]
    rows = []
    for cfg, r, r4, rf in zip(configs, given, res[:n], res[n:2 * n], strict=True):
        q4 = _attention(r4, first, cfg.horizon)
        peak = q4.max(axis=1) if q4.size else np.zeros(0)
        edge = -PAPER_DIMS  # index of t = N - 3 in q_p[2..N]
        at_edge = q4[:, edge] > EDGE_SHARE * peak if q4.size else np.zeros(0, bool)
        peak_edge = np.argmax(q4, axis=1) == q4.shape[1] + edge if q4.size \
            else np.zeros(0, bool)
        q = _attention(r, first, cfg.horizon)
        cost = float((q ** 2).sum())
        last = float((q[:, -1] ** 2).sum()) if q.size else 0.0
        t, tf = r4.totals(first), rf.totals(first)

        def change(a: float, b: float) -> float:
            return (b - a) / a if a > 0 else (0.0 if b == 0 else float("inf"))

        share_edge = float(at_edge.mean()) if at_edge.size else 0.0
        rows.append({
            "scenario": cfg.name, "hits": int(q4.shape[0]), "attention_dims": _dims(cfg),
            "edge_share": share_edge if q4.size else None,
            "peak_at_edge": float(peak_edge.mean()) if q4.size else None,
            "binds": share_edge > 0 if q4.size else None,
            "full_horizon_change": {"attention": change(t["attention"], tf["attention"]),
                                    "control": change(t["control"], tf["control"])},
            "truncated_ended": _ended(r4, first),
            "full_horizon_ended": _ended(rf, first),
            "last_share": last / cost if cost > 0 else None,
            "dominates": (last / cost > DOMINANT_SHARE) if cost > 0 else None,
        })
    return rows


def _dims(cfg: RallyConfig) -> int:
    return cfg.horizon - 1 if cfg.attention_dims is None else int(cfg.attention_dims)


def _attention(res: RallyResult, first: int, horizon: int) -> np.ndarray:
    hits = _hits(res, first)
    return np.array([c.attention for c in hits]) if hits else np.zeros((0, horizon - 1))


def _ended(res: RallyResult, first: int) -> str:
    return res.ended if len(res.collisions) < first else "completed"


def premise_lines(rows: Sequence[dict], label: str) -> list[str]:
    """The report's section "Premises of eq. (20)" (Markdown lines)."""
    def pct(x) -> str:
        return "–" if x is None else f"{x:.0%}"

    def yes(x) -> str:
        return "–" if x is None else ("yes" if x else "no")

    def ended(x: str) -> str:
        return "" if x == "completed" else f" ({x})"

    dims = sorted({r["attention_dims"] for r in rows})
    lines = ["## Premises: does the truncation bind, does q_p[N] dominate", "",
             f"Per scenario of the {label} set (which solves the attention problem over "
             f"{', '.join(map(str, dims))} dimensions), over the hits of Table II "
             "(collisions 1-12) with attention, computed by "
             "`bimanual.studies.premises.premise_checks`. The paper's truncation, the same "
             f"rallies solved in {PAPER_DIMS} dimensions (`t = N − 3 … N`): the share of hits "
             f"with attention at its edge `t = N − 3` (above {EDGE_SHARE:.0%} of the hit's "
             "largest entry) and whose largest entry is there, and the change of the Table II "
             "totals from it to the full horizon. The set as given: the share of `q_p[N]²` in "
             "`q_pᵀq_p` (dominates above 50 %).", "",
             f"| scenario | hits in {PAPER_DIMS} dims | edge > 1 % | peak at edge | binds | full "
             f"horizon against {PAPER_DIMS} dims: attention, control | q_p[N] share | "
             "dominates |",
             "|---|---:|---:|---:|---|---|---:|---|"]
    for r in rows:
        ch = r["full_horizon_change"]
        lines.append(f"| {r['scenario']} | {r['hits']}{ended(r['truncated_ended'])} | "
                     f"{pct(r['edge_share'])} | {pct(r['peak_at_edge'])} | {yes(r['binds'])} | "
                     f"{ch['attention']:+.1%}, {ch['control']:+.1%}"
                     f"{ended(r['full_horizon_ended'])} | {pct(r['last_share'])} | "
                     f"{yes(r['dominates'])} |")
    binds = [r["scenario"] for r in rows if r["binds"]]
    dom = [r["scenario"] for r in rows if r["dominates"] is False]
    lines += ["", f"The paper's {PAPER_DIMS}-dimensional truncation binds in: "
              + (", ".join(binds) or "none") + ". `q_p[N]` does not dominate in: "
              + (", ".join(dom) or "none") + ".", ""]
    return lines
