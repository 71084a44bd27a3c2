"""The paper's claims (docs/reading-notes.md, last section) as checks on computed results.

Each check takes results (never re-simulates, except :func:`robustness`, which runs the
random initial conditions) and returns a :class:`Claim` with a verdict and the evidence in
numbers. The thresholds that turn a trend into a verdict are defined here, once, and
documented in ``docs/paper-mapping.md`` (section d):

* *converges*: the attention cost of the last 10 collisions varies by less than 5 % of its
  mean (or is below 1e-6);
* *drift*: the mean paddle movement ``|Δx_p|`` of the last 10 collisions exceeds 1 mm and
  keeps one sign; *no drift*: it is below 1 mm;
* *decaying oscillations*: a series changes sign at least twice among its values above 1 % of
  its largest magnitude, and its largest magnitude in the last third of the rally is below a
  third of that in the first third. The paper's Fig. 8 plots each hand's ``Δx_p``, so the
  claim is judged per hand (each hand's own collisions), not on the series that alternates
  between the hands, and the ball's height at the collisions is reported beside it;
* *handedness*: the left/right attention ratio of each asymmetric case against the symmetric
  case (strong coordination), over collisions 2–12 (Fig. 6c) and 11–40 (Fig. 7); when both
  hands' attention is zero (below :data:`TIE_ATTENTION`) the window shows no gap either way
  and the claim is *undecided*, not "not held".

A :class:`Claim` has three verdicts: ``held`` is ``True`` (held), ``False`` (not held) or
``None`` (undecided: the results cannot tell, e.g. a tie). :func:`claims_by_reading` measures
every claim under every reading of the paper (``[reading]`` of the scenario files) for one
or more sets of scenarios.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .._progress import Progress, span
from ..rally.simulator import RallyConfig, RallyResult, simulate_rallies

__all__ = ["Claim", "converges", "drifts", "decaying_oscillation", "oscillation_by_hand",
           "rally_claims", "robustness", "robustness_claim", "random_initial_conditions",
           "random_rallies", "survival", "claim_fractions", "coordination_sensitivity",
           "Reading", "READINGS", "with_reading", "ReadingTable", "claims_by_reading",
           "margin_tension", "WORKSPACE_LIMIT", "TIE_ATTENTION", "SYMMETRIC_CASE"]

DRIFT_THRESHOLD = 1e-3  # m
#: attention sums (q_p^T q_p) below this count as zero: two of them are a tie (undecided)
TIE_ATTENTION = 1e-9
#: the symmetric counterpart of the handedness cases (equal dampings)
SYMMETRIC_CASE = "strong-coordination"
#: the paddles' range of motion ``[-L, L]`` (m) of the robustness study (the paper's centering
#: paragraph: "ensures that the paddles stay within a reasonable range of motion")
WORKSPACE_LIMIT = 1.0


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and whether it held here."""

    key: str
    section: str
    text: str
    held: bool | None  # None: undecided
    evidence: str
    figure: str = ""
    numbers: dict = field(default_factory=dict, compare=False)

    @property
    def verdict(self) -> str:
        """``"held"``, ``"not held"`` or ``"undecided"``."""
        return "undecided" if self.held is None else ("held" if self.held else "not held")

    def to_dict(self) -> dict:
        return {"key": self.key, "section": self.section, "text": self.text,
                "verdict": self.verdict, "evidence": self.evidence, "figure": self.figure}


def _tail(x: np.ndarray, n: int = 10) -> np.ndarray:
    return np.asarray(x, dtype=float)[-n:]


def converges(result: RallyResult) -> bool:
    """Attention cost settles: the last 10 collisions vary by < 5 % of their mean."""
    if result.ended != "completed" or len(result.collisions) < 20:
        return False
    a = _tail(result.series("attention_cost"))
    spread = a.max() - a.min()
    return bool(a.max() < 1e-6 or spread <= 0.05 * a.mean())


def drift(result: RallyResult) -> float:
    """Mean paddle movement of the last 10 collisions (m)."""
    return float(np.mean(_tail(result.series("paddle_movement"))))


def drifts(result: RallyResult) -> bool:
    """Δx_p tends to a nonzero value of one sign (> 1 mm)."""
    m = _tail(result.series("paddle_movement"))
    return bool(abs(m.mean()) > DRIFT_THRESHOLD and (np.all(m > 0) or np.all(m < 0)))


def _sign_changes(m: np.ndarray) -> int:
    """Sign changes among the values above 1 % of the largest magnitude (so round-off flips
    of a settled series do not count)."""
    m = np.asarray(m, dtype=float)
    m = m[np.isfinite(m)]
    if m.size < 2 or not np.abs(m).max() > 0:
        return 0
    signs = np.sign(m[np.abs(m) > 1e-2 * np.abs(m).max()])
    return int(np.sum(signs[1:] != signs[:-1])) if signs.size > 1 else 0


def decaying(series: np.ndarray, minimum: int = 9) -> bool:
    """A series oscillates with a decaying envelope: at least two sign changes among its
    significant values and the largest magnitude of its last third below a third of its
    first third's (``minimum`` finite values needed)."""
    m = np.asarray(series, dtype=float)
    m = m[np.isfinite(m)]
    if m.size < minimum:
        return False
    third = m.size // 3
    first, last = np.abs(m[:third]).max(), np.abs(m[-third:]).max()
    return bool(_sign_changes(m) >= 2 and last < first / 3)


def decaying_oscillation(result: RallyResult) -> bool:
    """Δx_p of the merged series (both hands in turn) oscillates with decay: kept for
    comparison; the claim is judged per hand (:func:`oscillation_by_hand`)."""
    return decaying(result.series("paddle_movement"))


def hand_series(result: RallyResult, side: str, name: str = "paddle_movement") -> np.ndarray:
    """A per-collision quantity over the collisions of one hand only."""
    return np.array([getattr(c, name) for c in result.collisions if c.side == side],
                    dtype=float)


def oscillation_by_hand(result: RallyResult) -> dict[str, dict]:
    """Per hand (its own collisions' ``Δx_p``) and for the ball's height at the collisions:
    the number of significant sign changes and whether the series oscillates with decay
    (:func:`decaying`; a hand has half the collisions, so 5 values suffice)."""
    out = {}
    for side in ("left", "right"):
        m = hand_series(result, side)
        out[side] = {"sign_changes": _sign_changes(m), "decaying": decaying(m, minimum=5)}
    y = result.series("ball_position")
    out["ball"] = {"sign_changes": _sign_changes(y), "decaying": decaying(y)}
    return out


def _side_attention(result: RallyResult, side: str, first: int = 11, last: int = 40) -> float:
    return float(sum(c.attention_cost for c in result.collisions
                     if c.side == side and first <= c.index <= last))


def _ended_before(results: dict[str, RallyResult], names: Sequence[str], last: int) -> str:
    """The rallies among ``names`` that failed before collision ``last`` (their window is
    incomplete: the claim is not produced), as evidence text; ``""`` if none."""
    out = [f"{k} ended '{results[k].ended}' at collision {len(results[k].collisions)}"
           for k in names if k in results and results[k].ended != "completed"
           and len(results[k].collisions) <= last]
    return "; ".join(out)


def _metres(x: float, fmt: str = ".4g") -> str:
    """A length for evidence text: ``"0.0123 m"``, or ``"undefined"`` when it is not finite
    (a rally whose last collisions failed has no movement there), never ``nan``."""
    return f"{x:{fmt}} m" if np.isfinite(x) else "undefined"


def _suffix(failed: str) -> str:
    return f" ({failed})" if failed else ""


def _cost_claim(cid: str, section: str, text: str, a: dict[str, float], b: dict[str, float],
                labels: tuple[str, str], first_cheaper: bool, suffix: str = "",
                failed: str = "") -> Claim:
    """A Table II claim "``a`` costs less (or more) than ``b`` in attention and in control";
    ``a``, ``b`` are :meth:`RallyResult.totals`. Not held when a rally failed within the
    summed collisions (``failed``: :func:`_ended_before`)."""
    def order(x: float, y: float) -> bool:
        return x < y if first_cheaper else x > y

    holds = order(a["attention"], b["attention"]) and order(a["control"], b["control"])
    evidence = (f"attention {a['attention']:.4g} ({labels[0]}) vs {b['attention']:.4g} "
                f"({labels[1]}); control {a['control']:.4g} vs {b['control']:.4g}{suffix}")
    if failed:
        holds = False
        evidence += f" (not comparable: {failed})"
    return Claim(cid, section, text, bool(holds), evidence, "table2.md")


def rally_claims(results: dict[str, RallyResult], first: int = 12) -> list[Claim]:
    """Claims of §V-C that follow from the seven scenario rallies."""
    r = results
    tot = {k: v.totals(first) for k, v in r.items()}
    out: list[Claim] = []
    none = r["no-coordination"]
    a = none.series("attention_cost")
    grows = a.size >= 3 and a[-1] > 10 * a[: max(1, a.size // 4)].max()
    out.append(Claim(
        "no-coordination-diverges", "V-C a)",
        "Without coordination attention and paddle movement diverge and the task "
        "eventually fails.",
        bool(grows and none.ended != "completed"),
        f"ended '{none.ended}' after {len(none.collisions)} collisions ({none.message}); "
        f"attention cost went from {a[0]:.4g} to {a[-1]:.4g}"
        + (f"; the failure is the attention bound max_attention = {none.config.max_attention:g}"
           " (without a bound the task stays feasible and attention grows without limit, "
           "reading note 11, docs/reading-notes.md)"
           if none.config.max_attention is not None else ""),
        "fig6_rallies.png"))
    conv = {k: converges(r[k]) for k in ("weak-coordination", "strong-coordination")}
    out.append(Claim(
        "coordination-converges", "V-C b)",
        "With coordination attention converges (weak and strong).",
        all(conv.values()),
        ", ".join(f"{k}: {'converges' if v else 'does not converge'}" for k, v in conv.items()),
        "fig6_rallies.png"))
    w, s = tot["weak-coordination"], tot["strong-coordination"]
    out.append(_cost_claim(
        "strong-cheaper-than-weak", "V-C b), Table II",
        "Strong coordination costs less than weak, in attention and in control.",
        s, w, ("strong", "weak"), first_cheaper=True,
        suffix=f" (sums over {first} collisions)",
        failed=_ended_before(r, ("strong-coordination", "weak-coordination"), first)))
    n = tot["no-coordination"]
    out.append(Claim(
        "coordination-cheaper-than-none", "V-C b), Table II",
        "Both coordination strengths cost less than no coordination (attention and control).",
        bool(max(s["attention"], w["attention"]) < n["attention"]
             and max(s["control"], w["control"]) < n["control"]),
        f"attention {n['attention']:.4g} (none) vs {w['attention']:.4g} / {s['attention']:.4g}; "
        f"control {n['control']:.4g} vs {w['control']:.4g} / {s['control']:.4g}",
        "table2.md"))
    dw, ds = drift(r["weak-coordination"]), drift(r["strong-coordination"])
    out.append(Claim(
        "weak-drifts", "V-C b), Fig. 6b",
        "Weak coordination drifts: Δx_p tends to a nonzero value (strong does not).",
        bool(drifts(r["weak-coordination"]) and abs(ds) < DRIFT_THRESHOLD),
        f"mean Δx_p of the last 10 collisions: weak {_metres(dw)}, strong {_metres(ds)}"
        + _suffix(_ended_before(r, ("weak-coordination", "strong-coordination"),
                                10 ** 9)),
        "fig6_rallies.png"))
    out.append(handedness_claim(r, 2, 12))
    out.append(handedness_claim(r, 11, 40))
    lo, hi = tot["low-asymmetry"], tot["high-asymmetry"]
    out.append(_cost_claim(
        "high-asymmetry-costs-more", "V-C c), Table II",
        "High asymmetry costs more than low asymmetry (attention and control).",
        hi, lo, ("high", "low"), first_cheaper=False,
        failed=_ended_before(r, ("low-asymmetry", "high-asymmetry"), first)))
    cent = {k: (drift(r[k]), oscillation_by_hand(r[k])) for k in ("low-centering",
                                                                   "high-centering")}
    out.append(Claim(
        "centering-removes-drift", "V-C d), Fig. 8",
        "Centering eliminates the drift (Δx_p tends to 0).",
        all(abs(d) < DRIFT_THRESHOLD for d, _ in cent.values()),
        "; ".join(f"{k}: mean Δx_p {_metres(d, '.3g')}" for k, (d, _) in cent.items())
        + " (strong coordination without centering: "
          f"{_metres(drift(r['strong-coordination']), '.3g')})",
        "fig8_centering.png"))
    def _osc(o: dict) -> str:
        return ", ".join(f"{w} {o[w]['sign_changes']} sign changes"
                         + (" (decaying)" if o[w]["decaying"] else "")
                         for w in ("left", "right", "ball"))

    out.append(Claim(
        "centering-oscillates", "V-C d), Fig. 8",
        "Under centering Δx_p and attention settle through decaying oscillations (each "
        "hand's Δx_p).",
        all(o["left"]["decaying"] and o["right"]["decaying"] for _, o in cent.values()),
        "; ".join(f"{k}: {_osc(o)}" for k, (_, o) in cent.items())
        + " (Δx_p per hand over its own collisions; ball height at the collisions)",
        "fig8_centering.png", {k: o for k, (_, o) in cent.items()}))
    lc, hc = tot["low-centering"], tot["high-centering"]
    out.append(_cost_claim(
        "stronger-centering-costs-more", "V-C d), Table II",
        "Stronger (high) centering costs more than low centering (attention and control).",
        hc, lc, ("high", "low"), first_cheaper=False,
        failed=_ended_before(r, ("low-centering", "high-centering"), first)))
    return out


def handedness_claim(results: dict[str, RallyResult], first: int, last: int) -> Claim:
    """Right-handedness (§V-C c): over collisions ``first..last`` the left hand gets more
    attention than the right in both asymmetric cases, and by a larger ratio than in the
    symmetric case (:data:`SYMMETRIC_CASE`, equal dampings). Undecided when both hands' sums
    are zero (below :data:`TIE_ATTENTION`) in an asymmetric case: no gap to see either way."""
    def sums(res: RallyResult) -> tuple[float, float]:
        return (_side_attention(res, "left", first, last),
                _side_attention(res, "right", first, last))

    def ratio(lv: float, rv: float) -> float:
        if lv <= TIE_ATTENTION and rv <= TIE_ATTENTION:
            return float("nan")
        return lv / rv if rv > TIE_ATTENTION else float("inf")

    cases = ("low-asymmetry", "high-asymmetry")
    hand = {k: sums(results[k]) for k in cases}
    sym = sums(results[SYMMETRIC_CASE]) if SYMMETRIC_CASE in results else (1.0, 1.0)
    rs = ratio(*sym)
    base = 1.0 if not np.isfinite(rs) or np.isnan(rs) else rs
    ratios = {k: ratio(*v) for k, v in hand.items()}
    failed = _ended_before(results, cases, last)
    if failed:  # the window is incomplete: the model did not produce the gap
        held: bool | None = False
    elif any(np.isnan(x) for x in ratios.values()):
        held = None
    else:
        held = all(lv > rv and ratios[k] > base for k, (lv, rv) in hand.items())
    key = "left-hand-more-attention" + ("" if first <= 2 else "-steady")
    fig = "fig6_rallies.png" if first <= 2 else "fig7_handedness.png"

    def show(x: float) -> str:
        return "0/0 (tie)" if np.isnan(x) else f"{x:.3g}"

    return Claim(
        key, "V-C c), " + ("Fig. 6c" if first <= 2 else "Fig. 7"),
        f"Under right-handedness the less agile left hand gets more attention "
        f"(collisions {first}-{last}, against the symmetric case).",
        held,
        "; ".join(f"{k}: left {lv:.4g} vs right {rv:.4g}, ratio {show(ratios[k])}"
                  for k, (lv, rv) in hand.items())
        + f"; symmetric ({SYMMETRIC_CASE}): ratio {show(rs)} (collisions {first}-{last})"
        + (f"; {failed}" if failed else ""),
        fig, {"ratios": ratios, "symmetric_ratio": rs})


def random_initial_conditions(config: RallyConfig, rng: np.random.Generator,
                              count: int, scale: float = 1.0) -> list[RallyConfig]:
    """``count`` copies of ``config`` with random initial conditions: ball position
    U(-0.5, 0.5) m, ball velocity U(-0.1, 0.1) m/step, paddle positions U(-0.5, 0.5) m at
    rest, every range multiplied by ``scale``. The same draws are used for every scenario."""
    hi = scale * np.array([0.5, 0.1, 0.5, 0.5])
    draws = rng.uniform(-hi, hi, size=(count, 4))
    out = []
    for y, v, pl, pr in draws:
        out.append(replace(config, ball_position=float(y), ball_velocity=float(v),
                           left=replace(config.left, position=float(pl), velocity=0.0),
                           right=replace(config.right, position=float(pr), velocity=0.0)))
    return out


def random_rallies(configs: Sequence[RallyConfig], count: int = 200, seed: int = 2024,
                   collisions: int = 40, progress: Progress | None = None, scale: float = 1.0,
                   workspace_limit: float | None = None) -> dict[str, list[RallyResult]]:
    """Every scenario from the same ``count`` random initial conditions (one lockstep batch
    for all), within ``[-workspace_limit, workspace_limit]`` m when given;
    ``{scenario name: [result for each initial condition]}``."""
    allcfg, owner = [], []
    for cfg in configs:
        rng = np.random.default_rng(seed)  # same initial conditions for every scenario
        batch = random_initial_conditions(cfg, rng, count, scale)
        if workspace_limit is not None:
            batch = [replace(c, workspace_limit=float(workspace_limit)) for c in batch]
        allcfg += batch
        owner += [cfg.name] * len(batch)
    results = simulate_rallies(allcfg, collisions=collisions, progress=progress)
    out: dict[str, list[RallyResult]] = {}
    for name, res in zip(owner, results, strict=True):
        out.setdefault(name, []).append(res)
    return out


def survival(runs: dict[str, list[RallyResult]]) -> dict[str, float]:
    """Fraction of the rallies of each scenario that complete all their collisions."""
    return {k: float(np.mean([r.ended == "completed" for r in v])) for k, v in runs.items()}


def robustness(configs: Sequence[RallyConfig], count: int = 200, seed: int = 2024,
               collisions: int = 40, progress: Progress | None = None,
               workspace_limit: float | None = None) -> dict[str, float]:
    """Fraction of ``count`` random initial conditions that survive ``collisions``
    collisions, per scenario (one lockstep batch for all; within the workspace when
    ``workspace_limit`` is given)."""
    return survival(random_rallies(configs, count, seed, collisions, progress,
                                   workspace_limit=workspace_limit))


def claim_fractions(runs: dict[str, list[RallyResult]], first: int = 12,
                    undecided: dict[str, float] | None = None) -> dict[str, float]:
    """For each claim of :func:`rally_claims`, the fraction of the random initial conditions
    (the same draw in every scenario) for which it holds; the fraction for which it is
    undecided goes into ``undecided`` when given."""
    count = min(len(v) for v in runs.values())
    held: dict[str, list[bool | None]] = {}
    for i in range(count):
        for c in rally_claims({k: v[i] for k, v in runs.items()}, first):
            held.setdefault(c.key, []).append(c.held)
    if undecided is not None:
        undecided.update({k: float(np.mean([x is None for x in v])) for k, v in held.items()})
    return {k: float(np.mean([x is True for x in v])) for k, v in held.items()}


def robustness_claim(survival: dict[str, float], count: int,
                     workspace_limit: float | None = None) -> Claim:
    """Centering is the most robust to initial conditions: its survival over the random
    starts is above every other case's (a tie is undecided)."""
    others = [v for k, v in survival.items() if "centering" not in k]
    cent = max(survival.get("low-centering", 0.0), survival.get("high-centering", 0.0))
    held: bool | None = bool(others) and cent > max(others)  # strictly more than every other
    tie = bool(others) and cent == max(others)
    if tie:
        held = None
    note = (" (a tie: undecided, no difference to show at these initial conditions)"
            if tie else "")
    return Claim(
        "centering-most-robust", "V-C d)",
        "Centering is the most robust to initial conditions.",
        held,
        "survival over " + str(count) + " random initial conditions"
        + ("" if workspace_limit is None else
           f" within the workspace [-{workspace_limit:g}, {workspace_limit:g}] m") + ": "
        + ", ".join(f"{k} {v:.0%}" for k, v in survival.items()) + note,
        "robustness.md", {"survival": survival})


def coordination_sensitivity(config: RallyConfig,
                             margins: Sequence[float] = (0.003, 0.01, 0.02, 0.03, 0.05, 0.1,
                                                         0.2),
                             centerings: Sequence[float] = (1.0, 0.9, 0.73, 0.55, 0.4),
                             first: int = 12) -> list[dict]:
    """How drift, cost and oscillation depend on ``ε_c`` and on the centering fraction
    (the paper gives neither value): one rally per setting from ``config``'s initial
    conditions."""
    cfgs = [replace(config, name=f"eps_c={m:g}", coordination=True, coordination_margin=m)
            for m in margins]
    cfgs += [replace(config, name=f"centering={c:g}", coordination=True, centering=c)
             for c in centerings]
    rows = []
    for r in simulate_rallies(cfgs):
        t = r.totals(first)
        rows.append({"setting": r.config.name, "ended": r.ended,
                     "attention": t["attention"], "control": t["control"],
                     "drift": drift(r), "final_attention": float(r.series("attention_cost")[-1]),
                     "converges": converges(r), "decaying_oscillation":
                     decaying_oscillation(r)})
    return rows


# ---------------------------------------------------------------- the readings side by side


@dataclass(frozen=True)
class Reading:
    """One reading of the paper (the ``[reading]`` table of a scenario file)."""

    estimate: str = "clamped"
    idle_paddle: str = "coast"

    @property
    def name(self) -> str:
        return f"{self.estimate}, {self.idle_paddle}"


#: every combination of the two readings; the first is the default of the scenario files
READINGS = tuple(Reading(e, h) for h in ("coast", "hold")
                 for e in ("clamped", "signed", "constrained"))


def with_reading(configs: Sequence[RallyConfig], reading: Reading,
                 workspace_limit: float | None = None) -> list[RallyConfig]:
    """``configs`` under ``reading`` (and the workspace limit, when given)."""
    extra = {} if workspace_limit is None else {"workspace_limit": float(workspace_limit)}
    return [replace(c, estimate=reading.estimate, idle_paddle=reading.idle_paddle, **extra)
            for c in configs]


@dataclass(frozen=True)
class ReadingCell:
    """One claim under one reading of one scenario set: the verdict on the set's own
    initial conditions, its figure, and the fractions of the random starts for which it
    holds (``rate``) and is undecided (both ``None`` for a claim about the whole population
    of starts, the robustness claim)."""

    verdict: str
    evidence: str
    rate: float | None
    undecided: float | None


@dataclass(frozen=True)
class ReadingTable:
    """Claims x (scenario set, reading): the result of :func:`claims_by_reading`.

    ``columns`` are ``(set name, reading name)`` pairs, ``claims`` ``(key, text)`` pairs,
    ``cells[(set, reading, key)]`` a :class:`ReadingCell`; ``survival[(set, reading)]`` the
    fraction of random starts each scenario survives within the workspace."""

    columns: tuple[tuple[str, str], ...]
    claims: tuple[tuple[str, str], ...]
    cells: dict
    survival: dict
    count: int
    collisions: int
    workspace_limit: float | None
    seed: int

    def verdicts(self, key: str) -> list[str]:
        return [self.cells[(s, r, key)].verdict for s, r in self.columns]

    def never_held(self) -> list[str]:
        """Claims held under no reading of any set (on the sets' own initial conditions)."""
        return [k for k, _ in self.claims if "held" not in self.verdicts(k)]

    def never_held_at_random(self) -> list[str]:
        """Claims that hold for none of the random starts under any reading."""
        return [k for k, _ in self.claims
                if all(self.cells[(s, r, k)].rate == 0.0 for s, r in self.columns)]

    def to_dict(self) -> dict:
        return {"count": self.count, "collisions": self.collisions, "seed": self.seed,
                "workspace_limit": self.workspace_limit,
                "columns": [{"set": s, "reading": r} for s, r in self.columns],
                "claims": [{"key": k, "text": t, "cells": [
                    {"set": s, "reading": r, **self.cells[(s, r, k)].__dict__}
                    for s, r in self.columns]} for k, t in self.claims],
                "survival": [{"set": s, "reading": r, "survival": self.survival[(s, r)]}
                             for s, r in self.columns]}

    def to_markdown(self) -> list[str]:
        """The table as Markdown lines: one row per claim, one column per (set, reading);
        each cell ``verdict (rate held over the random starts)``, the figures below."""
        from .report_render import md_cell

        head = " | ".join(f"{s}: {r}" if len({c[0] for c in self.columns}) > 1 else r
                          for s, r in self.columns)
        lines = [f"| claim | {head} |", "|---|" + "---|" * len(self.columns)]
        for k, _t in self.claims:
            cells = []
            for s, r in self.columns:
                c = self.cells[(s, r, k)]
                rate = "" if c.rate is None else (
                    f" ({c.rate:.0%}" + (f", {c.undecided:.0%} undecided" if c.undecided
                                         else "") + ")")
                cells.append(f"**{c.verdict}**{rate}")
            lines.append(f"| `{k}` | " + " | ".join(cells) + " |")
        lines += ["", "The figure behind each verdict (on the set's own initial conditions):", ""]
        for k, t in self.claims:
            lines.append(f"- `{k}` ({md_cell(t)})")
            for s, r in self.columns:
                lines.append(f"  - {s}, {r}: {md_cell(self.cells[(s, r, k)].evidence)}")
        lines += ["", f"Survival within the workspace [-{self.workspace_limit:g}, "
                  f"{self.workspace_limit:g}] m over the {self.count} random starts:", "",
                  "| scenario | " + " | ".join(f"{s}: {r}" for s, r in self.columns) + " |",
                  "|---|" + "---:|" * len(self.columns)]
        names = list(next(iter(self.survival.values())).keys()) if self.survival else []
        for n in names:
            lines.append(f"| {n} | " + " | ".join(f"{self.survival[col].get(n, 0.0):.1%}"
                                                   for col in self.columns) + " |")
        return lines


def _chunks(count: int, size: int) -> list[tuple[int, int]]:
    return [(a, min(a + size, count)) for a in range(0, count, size)]


def _simulate_unique(configs: list[RallyConfig], collisions: int,
                     progress: Progress | None = None) -> list[RallyResult]:
    """:func:`simulate_rallies` with every distinct rally run once: without coordination
    the estimate's reading plays no part, so those rallies are shared between the
    estimate readings."""
    keys = [c if c.coordination else replace(c, estimate="clamped") for c in configs]
    unique = list(dict.fromkeys(keys))
    done = dict(zip(unique, simulate_rallies(unique, collisions=collisions,
                                             progress=progress), strict=True))
    return [done[k] for k in keys]


def claims_by_reading(scenario_sets, readings: Sequence[Reading] = READINGS,
                      count: int = 1000, seed: int = 2024, collisions: int = 40,
                      workspace_limit: float | None = WORKSPACE_LIMIT,
                      progress: Progress | None = None,
                      chunk: int = 100) -> ReadingTable:
    """Every claim of :func:`rally_claims` and :func:`robustness_claim` under every reading,
    for each scenario set.

    Parameters
    ----------
    scenario_sets : mapping or sequence of (name, configs)
        Named sets of the seven scenarios of Table II (e.g. the hand-chosen shipped ones and
        a calibrated set): one column group each.
    readings : sequence of Reading
    count : int
        Random initial conditions (:func:`random_initial_conditions`, the same draws for
        every scenario, set and reading) per scenario; the rates of the table are over them.
    workspace_limit : float or None
        The paddles' range of motion for the random starts (m): a rally whose plan leaves
        ``[-L, L]`` ends ``out_of_workspace``. The sets' own rallies run without it.
    progress : callable, optional
        ``progress(done, total, stage)`` (:mod:`bimanual._progress`): the run in thousandths,
        each lockstep batch (the sets' own rallies, then each chunk of starts) one equal
        part.
    chunk : int
        Random starts simulated at once (memory: the results of one chunk are kept).
    """
    if int(count) < 1:
        raise ValueError(f"claims_by_reading: count must be >= 1, got {count}")
    sets = list(scenario_sets.items()) if hasattr(scenario_sets, "items") else list(
        scenario_sets)
    sets = [(name, list(cfgs)) for name, cfgs in sets]
    columns = [(name, reading.name) for name, _ in sets for reading in readings]
    combos = [(name, cfgs, reading) for name, cfgs in sets for reading in readings]
    # the sets' own rallies, every column in one lockstep batch
    own_cfgs, own_key = [], []
    for name, cfgs, reading in combos:
        own_cfgs += with_reading(cfgs, reading)
        own_key += [(name, reading.name)] * len(cfgs)
    own: dict[tuple[str, str], dict[str, RallyResult]] = {}
    chunks = _chunks(count, chunk)
    parts = len(chunks) + 1  # the sets' own rallies, then one part per chunk of starts

    def part(j: int) -> Progress | None:
        return span(progress, j / parts, (j + 1) / parts)

    for key, res in zip(own_key, simulate_rallies(own_cfgs, collisions=collisions,
                                                   progress=part(0)), strict=True):
        own.setdefault(key, {})[res.config.name] = res
    # the random starts: the same draws for every scenario, set and reading; one lockstep
    # batch per chunk of starts over every column (memory: one chunk's results are kept)
    draws = {(name, c.name): random_initial_conditions(c, np.random.default_rng(seed), count)
             for name, cfgs in sets for c in cfgs}
    held_sum = {col: {} for col in columns}
    und_sum = {col: {} for col in columns}
    alive = {(name, reading.name): {c.name: 0 for c in cfgs} for name, cfgs, reading in combos}
    for j, (a, b) in enumerate(chunks, start=1):
        batch, owner = [], []
        for name, cfgs, reading in combos:
            for c in cfgs:
                batch += with_reading(draws[(name, c.name)][a:b], reading, workspace_limit)
                owner += [((name, reading.name), c.name)] * (b - a)
        runs: dict[tuple[str, str], dict[str, list[RallyResult]]] = {}
        for (col, sc), res in zip(owner, _simulate_unique(batch, collisions, part(j)),
                                  strict=True):
            runs.setdefault(col, {}).setdefault(sc, []).append(res)
            alive[col][sc] += res.ended == "completed"
        for col, by_scenario in runs.items():
            und: dict[str, float] = {}
            frac = claim_fractions(by_scenario, undecided=und)
            for k, v in frac.items():
                held_sum[col][k] = held_sum[col].get(k, 0.0) + v * (b - a)
                und_sum[col][k] = und_sum[col].get(k, 0.0) + und[k] * (b - a)
        del runs
    cells, surv_all = {}, {}
    claim_text: dict[str, str] = {}
    for col in columns:
        surv = {n: alive[col][n] / count for n in alive[col]}
        surv_all[col] = surv
        claims = rally_claims(own[col]) + [robustness_claim(surv, count, workspace_limit)]
        for c in claims:
            claim_text.setdefault(c.key, c.text)
            per_start = c.key in held_sum[col]
            cells[(*col, c.key)] = ReadingCell(
                c.verdict, c.evidence, held_sum[col][c.key] / count if per_start else None,
                und_sum[col][c.key] / count if per_start else None)
    return ReadingTable(tuple(columns), tuple(claim_text.items()), cells, surv_all, count,
                        collisions, workspace_limit, seed)


def margin_tension(configs: Sequence[RallyConfig],
                   margins: Sequence[float] = (0.005, 0.01, 0.02, 0.03, 0.05),
                   readings: Sequence[Reading] = READINGS, collisions: int = 40) -> list[dict]:
    """The ε_c tension (no single ε_c gives both): for each reading and coordination
    margin ``ε_c``, the drift of strong coordination (the claim "strong does not drift":
    ``|drift| < 1 mm``) and the handedness claim over collisions 11–40 (low and high
    asymmetry against the symmetric case), all with that ``ε_c``."""
    by = {c.name: c for c in configs}
    names = (SYMMETRIC_CASE, "low-asymmetry", "high-asymmetry")
    cfgs, keys = [], []
    for reading in readings:
        for m in margins:
            for n in names:
                cfgs.append(replace(by[n], coordination_margin=float(m),
                                    estimate=reading.estimate,
                                    idle_paddle=reading.idle_paddle))
                keys.append((reading.name, float(m), n))
    res = dict(zip(keys, simulate_rallies(cfgs, collisions=collisions), strict=True))
    rows = []
    for reading in readings:
        for m in margins:
            r = {n: res[(reading.name, float(m), n)] for n in names}
            d = drift(r[SYMMETRIC_CASE])
            hand = handedness_claim(r, 11, 40)
            rows.append({"reading": reading.name, "margin": float(m), "strong_drift": d,
                         "no_drift": bool(abs(d) < DRIFT_THRESHOLD
                                          and r[SYMMETRIC_CASE].ended == "completed"),
                         "handedness": hand.verdict,
                         "ratios": {k: float(v) for k, v in hand.numbers["ratios"].items()},
                         "symmetric_ratio": float(hand.numbers["symmetric_ratio"]),
                         "ended": {n: r[n].ended for n in names}})
    return rows
