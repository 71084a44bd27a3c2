r"""Checks of the premises behind the paper's numbers, per scenario (§V, eq. 20).

The paper solves the attention problem "in four dimensions (``N`` to ``N − 3``), which yields
similar solutions to the solutions over the entire horizon", and derives the estimate (20)
of the other hand's attention from ``q_p[N]`` alone. Both are premises a rally can violate:

* **The truncation binds** when the optimum puts attention on the first free entry
  (``t = N − 3``): then the full horizon would spread it further back. Measured per rally over
  the hits of Table II: the share of hits with attention at ``t = N − 3`` above
  :data:`EDGE_SHARE` of the hit's largest entry, the share whose largest entry *is* at
  ``t = N − 3``, and the change of the Table II totals when the same rally is run with the
  full horizon (``attention_dims = N − 1``).
* **``q_p[N]`` dominates** when it carries more than half of the attention cost
  ``q_p^T q_p`` summed over those hits (:data:`DOMINANT_SHARE`).

:func:`premise_checks` runs each scenario twice (truncated as given and with the full horizon)
in one lockstep batch.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ..rally.simulator import RallyConfig, RallyResult, simulate_rallies

__all__ = ["premise_checks", "premise_lines", "EDGE_SHARE", "DOMINANT_SHARE"]

#: attention at the truncation's edge above this share of the hit's largest entry binds
EDGE_SHARE = 0.01
#: ``q_p[N]`` dominates when its share of ``q_p^T q_p`` exceeds this
DOMINANT_SHARE = 0.5


def _hits(res: RallyResult, first: int) -> list:
    return [c for c in res.collisions[:first] if c.status in ("optimal", "not_converged")
            and c.attention_cost > 0]


def premise_checks(configs: Sequence[RallyConfig], first: int = 12) -> list[dict]:
    """Per scenario: whether the truncation binds and whether ``q_p[N]`` dominates over its
    first ``first`` collisions (module docstring). Scenarios already on the full horizon get
    ``binds = None`` (nothing to bind)."""
    configs = list(configs)
    full = [replace(c, attention_dims=None) for c in configs]
    res = simulate_rallies(configs + full, collisions=first)
    rows = []
    for cfg, r, rf in zip(configs, res[:len(configs)], res[len(configs):], strict=True):
        hits = _hits(r, first)
        k = cfg.horizon - 1 if cfg.attention_dims is None else int(cfg.attention_dims)
        truncated = k < cfg.horizon - 1
        edge = -k  # index of t = N - k + 1 in q_p[2..N]
        q = np.array([c.attention for c in hits]) if hits else np.zeros((0, cfg.horizon - 1))
        peak = q.max(axis=1) if q.size else np.zeros(0)
        at_edge = (q[:, edge] > EDGE_SHARE * peak) if (q.size and truncated) else np.zeros(0)
        peak_edge = (np.argmax(q, axis=1) == q.shape[1] + edge) if (q.size and truncated) \
            else np.zeros(0)
        cost = float((q ** 2).sum())
        last = float((q[:, -1] ** 2).sum()) if q.size else 0.0
        t, tf = r.totals(first), rf.totals(first)

        def change(a: float, b: float) -> float:
            return (b - a) / a if a > 0 else (0.0 if b == 0 else float("inf"))

        share_edge = float(at_edge.mean()) if at_edge.size else 0.0
        rows.append({
            "scenario": cfg.name, "hits": len(hits), "attention_dims": k,
            "edge_share": share_edge if truncated else None,
            "peak_at_edge": float(peak_edge.mean()) if (truncated and peak_edge.size) else None,
            "binds": (share_edge > 0) if truncated else None,
            "full_horizon_change": {"attention": change(t["attention"], tf["attention"]),
                                    "control": change(t["control"], tf["control"])},
            "full_horizon_ended": rf.ended if len(rf.collisions) < first else "completed",
            "last_share": last / cost if cost > 0 else None,
            "dominates": (last / cost > DOMINANT_SHARE) if cost > 0 else None,
        })
    return rows


def premise_lines(rows: Sequence[dict], label: str) -> list[str]:
    """The report's section "Premises of eq. (20)" (Markdown lines)."""
    def pct(x) -> str:
        return "–" if x is None else f"{x:.0%}"

    def yes(x) -> str:
        return "–" if x is None else ("yes" if x else "no")

    lines = ["## Premises: does the truncation bind, does q_p[N] dominate", "",
             f"Per scenario of the {label} set, over the hits of Table II (collisions 1-12) "
             "with attention, computed by `bimanual.studies.premises.premise_checks`: the "
             f"share of hits with attention at the truncation's edge `t = N − 3` (above "
             f"{EDGE_SHARE:.0%} of the hit's largest entry) and whose largest entry is there, "
             "the change of the Table II totals with the full horizon, and the share of "
             "`q_p[N]²` in `q_pᵀq_p` (dominates above 50 %).", "",
             "| scenario | hits | edge > 1 % | peak at edge | binds | full horizon: "
             "attention, control | q_p[N] share | dominates |",
             "|---|---:|---:|---:|---|---|---:|---|"]
    for r in rows:
        ch = r["full_horizon_change"]
        end = "" if r["full_horizon_ended"] == "completed" else f" ({r['full_horizon_ended']})"
        lines.append(f"| {r['scenario']} | {r['hits']} | {pct(r['edge_share'])} | "
                     f"{pct(r['peak_at_edge'])} | {yes(r['binds'])} | {ch['attention']:+.1%}, "
                     f"{ch['control']:+.1%}{end} | {pct(r['last_share'])} | "
                     f"{yes(r['dominates'])} |")
    binds = [r["scenario"] for r in rows if r["binds"]]
    dom = [r["scenario"] for r in rows if r["dominates"] is False]
    lines += ["", "The truncation binds in: " + (", ".join(binds) or "none") + ". `q_p[N]` "
              "does not dominate in: " + (", ".join(dom) or "none") + ".", ""]
    return lines
