r"""The juggling study (docs/juggling.md; beyond the paper, its future work): how a controller
that minimises attention divides it between ``K = 1 … 5`` balls and where juggling breaks
down, computed by :func:`juggling_study` (and by ``bimanual reproduce``, its "Juggling"
section).

Every number comes from juggling rallies (:mod:`bimanual.rally.juggling`) built from the
shipped scenarios with ``K`` balls launched :func:`spread_offsets` apart, every ball starting
at the scenario's ball state (the balls are told apart by their launch steps alone):

* **Cost as K grows**: the totals and the means per hit of the shipped
  ``strong-coordination`` paddles (40 hits).
* **Survival**: random starts inside the workspace, drawn as the robustness claim draws them
  (:func:`bimanual.studies.claims.random_initial_conditions`: paddles at rest at
  U(-0.5, 0.5) m; here every ball its own position U(-0.5, 0.5) m and velocity
  U(-0.1, 0.1) m/step), the paddles limited to ``[-1, 1]`` m
  (:data:`~bimanual.studies.claims.WORKSPACE_LIMIT`); a start survives when it completes 40
  hits.
* **Capacity**: the shipped start under each capacity of :data:`CAPACITIES`: the largest at
  which the rally fails and the smallest at which it completes.
* **Division**: over every plan of two or more balls (the shipped rallies and the surviving
  random starts), the share of the plan's attention ``Σ_t q_j[t]`` that goes to the ball hit
  next (rank 0), the one after (rank 1), ...
* **Offsets**: two and three balls under every offset from the shipped start.
* **Findings of the paper** with ``K`` balls, each with a verdict by the rule of the
  single-ball claim (:mod:`bimanual.studies.claims`): coordination lowers cost (strong
  coordination against none, attention and control over the first 12 hits), handedness
  (the left hand gets more attention than the right in both asymmetric cases over hits
  2–12, by a larger ratio than the symmetric case), centering removes the drift (mean
  ``Δx_p`` of the last 10 hits below :data:`~bimanual.studies.claims.DRIFT_THRESHOLD` in both
  centering cases). A comparison whose rallies did not reach the hits it uses is
  undecided (not comparable), except that coordination lowers cost is held when only the
  uncoordinated rally fails before its 12 hits: coordination is then what keeps the balls
  up.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from .._codes import MAX_BALLS
from ..rally.juggling import (
    NOT_MADE,
    JugglingConfig,
    JugglingResult,
    simulate_jugglings,
    spread_offsets,
)
from ..rally.scenarios import load_scenario
from .claims import DRIFT_THRESHOLD, SYMMETRIC_CASE, TIE_ATTENTION, WORKSPACE_LIMIT

__all__ = ["juggling_study", "spread_offsets", "report_lines", "CAPACITIES", "BALLS"]

#: the numbers of balls of the study
BALLS = (1, 2, 3, 4, 5)
#: the per-step capacities tried on the shipped start (attention per step)
CAPACITIES = (1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0,
              5000.0, 10000.0)
#: the scenarios of the findings
_FINDINGS = ("no-coordination", "strong-coordination", "low-asymmetry", "high-asymmetry",
             "low-centering", "high-centering")


def _config(name: str, balls: int, collisions: int, **rally) -> JugglingConfig:
    cfg = dataclasses.replace(load_scenario(name), collisions=collisions, **rally)
    return JugglingConfig(cfg, offsets=spread_offsets(balls, cfg.horizon))


def _side_sum(res: JugglingResult, side: str, first: int, last: int) -> float:
    return float(sum(r["attention_cost"] for r in res.collisions
                     if r["side"] == side and first <= r["index"] <= last))


def _first(res: JugglingResult, hits: int) -> dict[str, float] | None:
    """Attention and control over the first ``hits`` hits (None: the rally ended before)."""
    rec = [r for r in res.collisions if r["index"] <= hits and r["status"] not in NOT_MADE]
    if len(rec) < hits:
        return None
    return {"attention": float(sum(r["attention_cost"] for r in rec)),
            "control": float(sum(r["control_cost"] for r in rec))}


def _drift(res: JugglingResult, last: int = 10) -> float | None:
    rec = [r["paddle_movement"] for r in res.collisions if r["status"] not in NOT_MADE]
    return float(np.mean(rec[-last:])) if len(rec) >= last else None


def _division(results: Sequence[JugglingResult], balls: int) -> tuple[list, list]:
    """Mean share of a plan's attention by rank over the plans of two or more balls (one
    ball: ``[1.0]``; None for a rank no plan had), and the mean attention profile
    ``q_j[t]`` (t = 2..N) of each rank over the same plans (every plan for one ball)."""
    shares: list[list[float]] = [[] for _ in range(balls)]
    profiles: list[list[np.ndarray]] = [[] for _ in range(balls)]
    for res in results:
        plans: dict[tuple, list] = {}
        for p in res.plans:
            plans.setdefault((p["step"], p["side"]), []).append(p)
        for rows in plans.values():
            if len(rows) < 2 and balls > 1:
                continue
            tot = sum(float(np.sum(p["attention"])) for p in rows)
            for p in rows:
                profiles[p["rank"]].append(np.asarray(p["attention"], dtype=float))
                if tot > TIE_ATTENTION:
                    shares[p["rank"]].append(float(np.sum(p["attention"])) / tot)
    prof = [np.mean(q, axis=0).tolist() if q else None for q in profiles]
    if balls == 1:
        return [1.0], prof
    return [float(np.mean(s)) if s else None for s in shares], prof


def _findings(by: dict[str, JugglingResult], balls: int) -> list[dict]:
    out = []
    none, strong = _first(by["no-coordination"], 12), _first(by["strong-coordination"], 12)
    ends = ", ".join(f"{k} ended '{by[k].ended}' after {by[k].survived} hits"
                     for k in ("no-coordination", "strong-coordination"))
    held: bool | None
    if strong is not None and none is None:  # only coordination keeps the balls up
        held, ev = True, f"only the coordinated rally reaches 12 hits: {ends}"
    elif strong is None:
        held, ev = None, f"not comparable: {ends}"
    else:
        held = strong["attention"] < none["attention"] and strong["control"] < none["control"]
        ev = (f"attention {strong['attention']:.4g} (strong) vs {none['attention']:.4g} "
              f"(none); control {strong['control']:.4g} vs {none['control']:.4g} (12 hits)")
    out.append({"finding": "coordination lowers cost", "balls": balls, "held": held,
                "evidence": ev})
    ratios = {}
    failed = []
    for k in ("low-asymmetry", "high-asymmetry", SYMMETRIC_CASE):
        res = by[k]
        if res.survived < 12:
            failed.append(f"{k} ended '{res.ended}' after {res.survived} hits")
        lv, rv = _side_sum(res, "left", 2, 12), _side_sum(res, "right", 2, 12)
        ratios[k] = (lv, rv, lv / rv if rv > TIE_ATTENTION else float("inf"))
    held = None if failed else all(ratios[k][0] > ratios[k][1] and ratios[k][2] > ratios[
        SYMMETRIC_CASE][2] for k in ("low-asymmetry", "high-asymmetry"))
    ev = "; ".join(f"{k}: left {lv:.4g} vs right {rv:.4g} (ratio {q:.3g})"
                   for k, (lv, rv, q) in ratios.items()) + " (hits 2-12)"
    if failed:
        ev += "; not comparable: " + ", ".join(failed)
    out.append({"finding": "handedness: the less agile left hand gets more attention",
                "balls": balls, "held": held, "evidence": ev})
    drifts = {k: _drift(by[k]) for k in ("low-centering", "high-centering")}
    held = (None if any(d is None for d in drifts.values())
            else all(abs(d) < DRIFT_THRESHOLD for d in drifts.values()))
    ev = "; ".join((f"{k}: mean Δx_p {d:.3g} m" if d is not None else
                    f"{k}: ended '{by[k].ended}' after {by[k].survived} hits")
                   for k, d in drifts.items()) + " (last 10 hits)"
    out.append({"finding": "centering removes the drift", "balls": balls, "held": held,
                "evidence": ev})
    return out


def juggling_study(balls: Sequence[int] = BALLS, starts: int = 100, seed: int = 2024,
                   collisions: int = 40,
                   capacities: Sequence[float] = CAPACITIES) -> dict:
    """Run the study of the module docstring. Returns a dict (plain data, JSON):
    ``shipped``, ``survival``, ``capacity``, ``division`` (shares by rank), ``profiles``
    (mean ``q_j[t]`` by rank) and ``findings``, each keyed by ``K`` (``findings`` a
    list), and ``offsets`` keyed by the offset set."""
    rng = np.random.default_rng(seed)
    out: dict = {"balls": list(balls), "starts": int(starts), "seed": int(seed),
                 "capacities": [float(c) for c in capacities],
                 "collisions": int(collisions), "shipped": {}, "survival": {},
                 "capacity": {}, "division": {}, "profiles": {}, "findings": []}
    base = load_scenario("strong-coordination")
    n = base.horizon
    # random starts inside the workspace, drawn once for MAX_BALLS balls: every K plays the
    # same paddle starts and its balls are the first K balls of the same draws, whichever
    # K the study runs
    draws = rng.uniform(-1.0, 1.0, size=(starts, 2 + 2 * MAX_BALLS))
    for k in balls:
        names = _FINDINGS
        by = dict(zip(names, simulate_jugglings([_config(s, k, collisions) for s in names]),
                      strict=True))
        shipped = by["strong-coordination"]
        hits = max(shipped.survived, 1)
        tot = shipped.totals()
        out["shipped"][k] = {"offsets": list(spread_offsets(k, n)), "ended": shipped.ended,
                             "hits": shipped.survived, **tot,
                             "attention_per_hit": tot["attention"] / hits,
                             "control_per_hit": tot["control"] / hits}
        cfgs = []
        for d in draws:
            rally = dataclasses.replace(
                base, collisions=collisions, workspace_limit=WORKSPACE_LIMIT,
                left=dataclasses.replace(base.left, position=0.5 * d[0], velocity=0.0),
                right=dataclasses.replace(base.right, position=0.5 * d[1], velocity=0.0))
            cfgs.append(JugglingConfig(
                rally, offsets=spread_offsets(k, n),
                positions=tuple(0.5 * d[2 + 2 * j] for j in range(k)),
                velocities=tuple(0.1 * d[3 + 2 * j] for j in range(k))))
        runs = simulate_jugglings(cfgs)
        alive = [r for r in runs if r.ended == "completed"]
        endings: dict[str, int] = {}
        for r in runs:
            endings[r.ended] = endings.get(r.ended, 0) + 1
        out["survival"][k] = {"fraction": len(alive) / starts if starts else None,
                              "mean_hits": float(np.mean([r.survived for r in runs]))
                              if runs else None, "endings": endings}
        caps = simulate_jugglings([dataclasses.replace(_config("strong-coordination", k,
                                                               collisions), capacity=c)
                                   for c in capacities])
        done = [c for c, r in zip(capacities, caps, strict=True) if r.ended == "completed"]
        fail = [c for c, r in zip(capacities, caps, strict=True) if r.ended != "completed"]
        out["capacity"][k] = {"completes_from": min(done) if done else None,
                              "fails_up_to": max(fail) if fail else None,
                              "uncapped": shipped.ended}
        out["division"][k], out["profiles"][k] = _division([shipped, *alive], k)
        out["findings"] += _findings(by, k)
    out["offsets"] = _offsets(base, collisions)
    return out


def _offsets(base, collisions: int) -> dict:
    """Two and three balls under every offset (``(0, a)`` and ``(0, a, b)``, ``0 < a < b <
    N``) from the shipped start: how each ends, and its attention per hit."""
    n = base.horizon
    rally = dataclasses.replace(base, collisions=collisions)
    sets = [(0, a) for a in range(1, n)] + [(0, a, b) for a in range(1, n)
                                             for b in range(a + 1, n)]
    runs = simulate_jugglings([JugglingConfig(rally, offsets=o) for o in sets])
    return {str(list(o)): {"ended": r.ended, "hits": r.survived,
                           "attention_per_hit": r.totals()["attention"]
                           / max(r.survived, 1)}
            for o, r in zip(sets, runs, strict=True)}


def report_lines(study: dict, figure: str | None = None) -> list[str]:
    """The study as a Markdown section (``bimanual reproduce``'s "Juggling")."""
    ks = study["balls"]
    lines = ["## Juggling (beyond the paper)", "",
             "The paper's future work: several balls between the two paddles "
             "(docs/juggling.md). Computed on the fly by `bimanual reproduce` "
             "(`--no-juggling` skips it): the strong-coordination paddles with K balls "
             "launched `N // K` steps apart from the shipped ball state, "
             f"{study['collisions']} hits.", "",
             "| K | offsets | ended | hits | attention | control | attention / hit | "
             "control / hit |", "|---:|---|---|---:|---:|---:|---:|---:|"]
    for k in ks:
        s = study["shipped"][k]
        lines.append(f"| {k} | {s['offsets']} | {s['ended']} | {s['hits']} | "
                     f"{s['attention']:.4g} | {s['control']:.4g} | "
                     f"{s['attention_per_hit']:.4g} | {s['control_per_hit']:.4g} |")
    lines += ["", (f"Survival over {study['starts']} random starts" if study["starts"] else
                   "Survival (not run here: no random starts, as with `--robustness 0`) over "
                   "random starts") + " inside the workspace "
              f"(paddles at rest at U(-0.5, 0.5) m, each ball at U(-0.5, 0.5) m with "
              f"U(-0.1, 0.1) m/step, paddles limited to [-1, 1] m, seed {study['seed']}) "
              "and the capacity at which juggling fails (the shipped start, per-step "
              "capacity Σ_j q_j[t] <= Q_max on the grid "
              f"{', '.join(f'{c:g}' for c in study['capacities'])}):", "",
              "| K | survival | mean hits | endings | fails up to Q_max | completes from "
              "Q_max |", "|---:|---:|---:|---|---:|---:|"]
    for k in ks:
        s, c = study["survival"][k], study["capacity"][k]
        ends = ", ".join(f"{e} {n}" for e, n in sorted(s["endings"].items()))
        fails = "-" if c["fails_up_to"] is None else f"{c['fails_up_to']:g}"
        done = "never" if c["completes_from"] is None else f"{c['completes_from']:g}"
        frac = "-" if s["fraction"] is None else f"{s['fraction']:.1%}"
        hits = "-" if s["mean_hits"] is None else f"{s['mean_hits']:.1f}"
        lines.append(f"| {k} | {frac} | {hits} | {ends or '-'} | {fails} | {done} |")
    lines += ["", "Attention divided between the balls of one plan (mean share of the plan's "
              "attention Σ_t q_j[t] by rank, 0 = the ball hit next; plans of two or more "
              "balls):", "", "| K | " + " | ".join(f"rank {i}" for i in range(max(ks)))
              + " |", "|---:|" + "---:|" * max(ks)]
    for k in ks:
        d = study["division"][k]
        lines.append(f"| {k} | " + " | ".join("-" if x is None else f"{x:.3f}" for x in d)
                     + " |" * (max(ks) - len(d) + 1))
    if figure:
        lines += ["", f"Figure: `{figure}`."]
    if "offsets" in study:
        off = study["offsets"]
        two = {k: v for k, v in off.items() if k.count(",") == 1}
        three = {k: v for k, v in off.items() if k.count(",") == 2}
        done3 = sorted((v["attention_per_hit"], k) for k, v in three.items()
                       if v["ended"] == "completed")
        lines += ["", "Offsets (the shipped start, every offset of two balls; of three balls "
                  "how many complete and the cheapest):", "",
                  "| offsets | ended | hits | attention / hit |", "|---|---|---:|---:|"]
        lines += [f"| {k} | {v['ended']} | {v['hits']} | {v['attention_per_hit']:.4g} |"
                  for k, v in two.items()]
        lines += ["", f"Three balls: {len(done3)} of {len(three)} offset sets complete "
                  f"{study['collisions']} hits"
                  + (f"; the cheapest {done3[0][1]} ({done3[0][0]:.4g} per hit), the dearest "
                     f"{done3[-1][1]} ({done3[-1][0]:.4g} per hit)." if done3 else ".")]
    lines += ["", "Which of the paper's single-ball findings carry over:", "",
              "| finding | K | verdict | evidence |", "|---|---:|---|---|"]
    for f in study["findings"]:
        verdict = {True: "held", False: "not held", None: "undecided"}[f["held"]]
        lines.append(f"| {f['finding']} | {f['balls']} | {verdict} | {f['evidence']} |")
    return lines + [""]
