"""The paper's claims (docs/reading-notes.md, last section) as checks on computed results.

Each check takes results (never re-simulates, except the studies at the end, which run the
random or further initial conditions) and returns a :class:`Claim` with a verdict and the
evidence in numbers. The thresholds that turn a trend into a verdict are defined here, once,
and documented in ``docs/paper-mapping.md`` (section d). Trends are judged by their *rates*
over the whole rally (:data:`TREND_COLLISIONS` collisions in the report), not by levels in a
fixed window:

* *rate* of a series (:func:`bimanual.studies.stability.series_rate`): the geometric growth
  of its magnitude per return map (two collisions, one per hand), from the least-squares
  slope of ``log |x|``. A rate below ``1 - DRIFT_DECAY`` (0.99) is a decay that ends, above
  ``1 + DRIFT_DECAY`` a growth, in between steady (the stability module's tolerance:
  :data:`bimanual.studies.stability.DRIFT_DECAY`);
* *diverges* (a): the attention per hit grows (rate > 1.01) and the rally fails within its
  collisions (the failure mode and collision are reported: leaving the workspace is the
  paper's "ball is too far away for the paddle");
* *converges*: each hand's attention settles — the change between its successive hits decays
  (rate < 0.99) or stops (below :data:`ATTENTION_FLOOR` of the attention's size), or its
  attention is 0 (below :data:`ATTENTION_FLOOR`) at the end;
* *drift* per hand: the mean ``|Δx_p|`` of the hand's last 5 hits exceeds
  :data:`DRIFT_THRESHOLD` (1 mm) and does not decay (rate ≥ 0.99 over the second half of the
  rally); *no drift*: below 1 mm, or decaying (it ends: the paper's "slowly … the drift is
  eliminated");
* *decaying oscillations* (:func:`decaying`): at least two sign changes among the values
  above 1 % of the largest magnitude, and the largest magnitude of the last third below a
  third of the first third's. Judged per hand (each hand's own collisions) from collision 11
  on (Fig. 8), on ``Δx_p`` and on the attention's changes from hit to hit (an attention that
  rises and falls; a monotone decay has none);
* *handedness*: the left/right attention ratio of each asymmetric case against the symmetric
  case (strong coordination), over collisions 2–12 (Fig. 6c) and 11–40 (Fig. 7); both hands
  at zero (below :data:`TIE_ATTENTION`) is *undecided*;
* *robustness* (:func:`robustness_study`): random starts around the scenarios' own initial
  conditions inside the workspace, :data:`ROBUSTNESS_COLLISIONS` collisions each, survival
  and failure modes counted per case; centering is the most robust when a centering case
  survives more than every other case by a two-proportion test at 5 % (:func:`robustness_claim`),
  not held when another case survives significantly more, undecided otherwise.

A :class:`Claim` has three verdicts: ``held`` is ``True`` (held), ``False`` (not held) or
``None`` (undecided). :func:`generality` judges every claim on further sets of initial
conditions drawn inside the workspace (the report's "how general" column);
:func:`bimanual.studies.readings_report.claims_by_reading` judges them under every reading of
the paper.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .._progress import Progress
from ..rally.simulator import ENDINGS, RallyConfig, RallyResult, simulate_rallies
from .stability import DRIFT_DECAY, series_rate

__all__ = ["Claim", "converges", "drifts", "no_drift", "drift_by_hand", "attention_by_hand",
           "decaying", "decaying_oscillation", "oscillation_by_hand", "rally_claims",
           "handedness_claim", "random_initial_conditions", "random_rallies", "survival",
           "robustness", "claim_fractions", "starts_around", "initial_conditions_in",
           "with_initial_conditions", "RobustnessResult", "robustness_study",
           "robustness_claim", "generality", "coordination_sensitivity", "WORKSPACE_LIMIT", "TIE_ATTENTION", "SYMMETRIC_CASE", "DRIFT_THRESHOLD",
           "TREND_COLLISIONS", "ROBUSTNESS_COLLISIONS", "START_SPREAD", "WIDER_SPREADS", "ATTENTION_FLOOR", "RALLY_CLAIMS"]

DRIFT_THRESHOLD = 1e-3  # m
#: attention sums (q_p^T q_p) below this count as zero: two of them are a tie (undecided)
TIE_ATTENTION = 1e-9
#: an attention per hit below this is 0 (the settled dead band; the figures' floor)
ATTENTION_FLOOR = 1e-6
#: the symmetric counterpart of the handedness cases (equal dampings)
SYMMETRIC_CASE = "strong-coordination"
#: the paddles' range of motion ``[-L, L]`` (m) of the robustness study (the paper's centering
#: paragraph: "ensures that the paddles stay within a reasonable range of motion"); the
#: calibration's :data:`bimanual.studies.calibrate.WORKSPACE`
WORKSPACE_LIMIT = 1.0
#: collisions over which the report judges the trend claims (a drift decaying 1 % per return
#: map falls to 37 % over 200 collisions; the paper plots 40)
TREND_COLLISIONS = 200
#: collisions of every random start of the robustness study
ROBUSTNESS_COLLISIONS = 100
#: the random starts' spread around the scenario's own initial conditions, as a fraction of
#: the workspace half-width (positions) and of the largest ball velocity ``2L/(N-1)``
START_SPREAD = 0.25
#: the wider spreads at which the report repeats the robustness study: a comparison of
#: survival can decide only where the cases fail, and near the start they need not; at 1 the
#: draws reach the whole workspace from the start
WIDER_SPREADS = (0.5, 1.0)
#: the first collision of the oscillation claims (Fig. 8 plots ``i = 11 … 40``)
OSCILLATION_FROM = 11
#: two-sided 5 % quantile of the normal distribution (the robustness claim's test)
Z_5 = 1.959963984540054
#: the rally claims' keys in the order of :func:`rally_claims`
RALLY_CLAIMS = ("no-coordination-diverges", "coordination-converges",
                "strong-cheaper-than-weak", "coordination-cheaper-than-none", "weak-drifts",
                "left-hand-more-attention", "left-hand-more-attention-steady",
                "high-asymmetry-costs-more", "centering-removes-drift", "centering-oscillates",
                "stronger-centering-costs-more")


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


# ---------------------------------------------------------------- the trend measures


def hand_series(result: RallyResult, side: str, name: str = "paddle_movement",
                first: int = 1) -> np.ndarray:
    """A per-collision quantity over the collisions of one hand only (from ``first`` on)."""
    return np.array([getattr(c, name) for c in result.collisions
                     if c.side == side and c.index >= first], dtype=float)


def _ok(result: RallyResult) -> list:
    """The successful collisions (a failed last collision has no movement)."""
    return [c for c in result.collisions if c.status in ("optimal", "not_converged")]


def drift_by_hand(result: RallyResult) -> dict[str, dict]:
    """Per hand: the mean ``|Δx_p|`` of its last 5 hits (m), the rate of ``|Δx_p|`` per return
    map over the second half of its hits, and whether it drifts (module docstring)."""
    out = {}
    good = _ok(result)
    for side in ("left", "right"):
        m = np.array([c.paddle_movement for c in good if c.side == side], dtype=float)
        m = m[np.isfinite(m)]
        level = float(np.mean(np.abs(m[-5:]))) if m.size else math.nan
        rate = series_rate(m[m.size // 2:]) if m.size >= 6 else math.nan
        drifting = bool(np.isfinite(level) and level > DRIFT_THRESHOLD
                        and not (np.isfinite(rate) and rate < 1 - DRIFT_DECAY))
        out[side] = {"level": level, "rate": rate, "drifting": drifting,
                     "mean": float(np.mean(m[-5:])) if m.size else math.nan}
    return out


def drifts(result: RallyResult) -> bool:
    """Both hands drift (:func:`drift_by_hand`): ``Δx_p`` tends to a nonzero value."""
    d = drift_by_hand(result)
    return d["left"]["drifting"] and d["right"]["drifting"]


def no_drift(result: RallyResult) -> bool:
    """Neither hand drifts (:func:`drift_by_hand`)."""
    d = drift_by_hand(result)
    return not (d["left"]["drifting"] or d["right"]["drifting"])


def attention_by_hand(result: RallyResult) -> dict[str, dict]:
    """Per hand: the attention of its last hit, the rate per return map of the change
    between its successive hits over the second half, and whether it converges."""
    out = {}
    good = _ok(result)
    for side in ("left", "right"):
        a = np.array([c.attention_cost for c in good if c.side == side], dtype=float)
        last = float(a[-1]) if a.size else math.nan
        d = np.abs(np.diff(a))
        rate = series_rate(d[d.size // 2:]) if d.size >= 6 else math.nan
        settled = bool(a.size and np.all(a[-3:] <= ATTENTION_FLOOR))
        # a constant attention (changes below ATTENTION_FLOOR of its size) has converged too
        steady = bool(d.size >= 3 and np.all(d[-3:] <= ATTENTION_FLOOR * max(1.0, a.max())))
        conv = bool(settled or steady or (np.isfinite(rate) and rate < 1 - DRIFT_DECAY))
        out[side] = {"last": last, "rate": rate, "converges": conv}
    return out


def converges(result: RallyResult) -> bool:
    """Both hands' attention converges (:func:`attention_by_hand`) over a completed rally."""
    if result.ended != "completed":
        return False
    a = attention_by_hand(result)
    return a["left"]["converges"] and a["right"]["converges"]


def drift(result: RallyResult) -> float:
    """Mean paddle movement of the last 10 collisions (m): a level, shown beside the rates."""
    m = result.series("paddle_movement")
    m = m[np.isfinite(m)]
    return float(np.mean(m[-10:])) if m.size else math.nan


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


def oscillation_by_hand(result: RallyResult, first: int = OSCILLATION_FROM) -> dict[str, dict]:
    """Per hand from collision ``first`` on: sign changes and decaying oscillation of its
    ``Δx_p`` and of its attention's changes from hit to hit; and of the ball's height at the
    collisions (reported beside)."""
    out = {}
    for side in ("left", "right"):
        m = hand_series(result, side, first=first)
        a = np.diff(hand_series(result, side, "attention_cost", first=first))
        out[side] = {"sign_changes": _sign_changes(m), "decaying": decaying(m, minimum=5),
                     "attention_sign_changes": _sign_changes(a),
                     "attention_decaying": decaying(a, minimum=5)}
    y = np.array([c.ball_position for c in result.collisions if c.index >= first])
    out["ball"] = {"sign_changes": _sign_changes(y), "decaying": decaying(y)}
    return out


def _side_attention(result: RallyResult, side: str, first: int = 11, last: int = 40) -> float:
    return float(sum(c.attention_cost for c in result.collisions
                     if c.side == side and first <= c.index <= last))


def _ended_before(results: Mapping[str, RallyResult], names: Sequence[str], last: int) -> str:
    """The rallies among ``names`` that failed before collision ``last`` (their window is
    incomplete: the claim is not produced), as evidence text; ``""`` if none."""
    out = [f"{k} ended '{results[k].ended}' at collision {len(results[k].collisions)}"
           for k in names if k in results and results[k].ended != "completed"
           and len(results[k].collisions) <= last]
    return "; ".join(out)


def _metres(x: float, fmt: str = ".3g") -> str:
    """A length for evidence text, or ``"undefined"`` when it is not finite."""
    return f"{x:{fmt}} m" if np.isfinite(x) else "undefined"


def _rate(x: float) -> str:
    return f"{x:.4g}" if np.isfinite(x) else "–"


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


def _drift_text(name: str, r: RallyResult) -> str:
    d = drift_by_hand(r)
    return f"{name}: " + ", ".join(
        f"{s} {_metres(d[s]['mean'])} at rate {_rate(d[s]['rate'])}"
        + (" (drifts)" if d[s]["drifting"] else "") for s in ("left", "right"))


def rally_claims(results: Mapping[str, RallyResult], first: int = 12) -> list[Claim]:
    """Claims of §V-C that follow from the seven scenario rallies (their trends over all
    their collisions; Table II's sums over the first ``first``)."""
    r = results
    tot = {k: v.totals(first) for k, v in r.items()}
    out: list[Claim] = []
    none = r["no-coordination"]
    a = np.array([c.attention_cost for c in _ok(none)], dtype=float)
    m = np.abs(np.array([c.paddle_movement for c in _ok(none)], dtype=float))
    grow = series_rate(a, per_return=2) if a.size >= 3 else math.nan
    grow_m = series_rate(m, per_return=2) if m.size >= 3 else math.nan
    grows = bool(np.isfinite(grow) and grow > 1 + DRIFT_DECAY)
    out.append(Claim(
        "no-coordination-diverges", "V-C a)",
        "Without coordination attention and paddle movement diverge and the task "
        "eventually fails.",
        bool(grows and none.ended != "completed"),
        f"attention per hit grows at {_rate(grow)} per return map ({a[0]:.4g} to "
        f"{a[-1]:.4g}), |Δx_p| at {_rate(grow_m)}; ended '{none.ended}' after "
        f"{len(none.collisions)} collisions ({none.message})" if a.size else
        f"ended '{none.ended}' at once ({none.message})",
        "fig6_rallies.png", {"rate": grow, "movement_rate": grow_m}))
    conv = {k: (converges(r[k]), attention_by_hand(r[k]))
            for k in ("weak-coordination", "strong-coordination")}
    out.append(Claim(
        "coordination-converges", "V-C b)",
        "With coordination attention converges (weak and strong).",
        all(v for v, _ in conv.values()),
        "; ".join(f"{k}: {'converges' if v else 'does not converge'} (change per hit "
                  + ", ".join(f"{s} at rate {_rate(d[s]['rate'])}" for s in ("left", "right"))
                  + f"; last attention {d['left']['last']:.3g} / {d['right']['last']:.3g}"
                  + (f"; ended '{r[k].ended}'" if r[k].ended != "completed" else "") + ")"
                  for k, (v, d) in conv.items()),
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
    weak, strong = r["weak-coordination"], r["strong-coordination"]
    out.append(Claim(
        "weak-drifts", "V-C b), Fig. 6b",
        "Weak coordination drifts: Δx_p tends to a nonzero value (strong does not).",
        bool(drifts(weak) and no_drift(strong) and weak.ended == "completed"
             and strong.ended == "completed"),
        "per hand, mean Δx_p of its last 5 hits and the rate of |Δx_p| per return map: "
        + "; ".join(_drift_text(k, r[k]) for k in ("weak-coordination", "strong-coordination"))
        + "".join(f"; {k} ended '{r[k].ended}'" for k in ("weak-coordination",
                                                          "strong-coordination")
                  if r[k].ended != "completed"),
        "fig6_rallies.png"))
    out.append(handedness_claim(r, 2, 12))
    out.append(handedness_claim(r, 11, 40))
    lo, hi = tot["low-asymmetry"], tot["high-asymmetry"]
    out.append(_cost_claim(
        "high-asymmetry-costs-more", "V-C c), Table II",
        "High asymmetry costs more than low asymmetry (attention and control).",
        hi, lo, ("high", "low"), first_cheaper=False,
        failed=_ended_before(r, ("low-asymmetry", "high-asymmetry"), first)))
    cent = ("low-centering", "high-centering")
    out.append(Claim(
        "centering-removes-drift", "V-C d), Fig. 8",
        "Centering eliminates the drift (Δx_p tends to 0).",
        all(no_drift(r[k]) and r[k].ended == "completed" for k in cent),
        "; ".join(_drift_text(k, r[k]) + (f" (ended '{r[k].ended}')"
                                          if r[k].ended != "completed" else "")
                  for k in cent),
        "fig8_centering.png"))
    osc = {k: oscillation_by_hand(r[k]) for k in cent}

    def _osc(o: dict) -> str:
        return ", ".join(f"{w} Δx_p {o[w]['sign_changes']}"
                         + (" decaying" if o[w]["decaying"] else "")
                         + f", attention {o[w]['attention_sign_changes']}"
                         + (" decaying" if o[w]["attention_decaying"] else "")
                         for w in ("left", "right")) + f", ball {o['ball']['sign_changes']}"

    out.append(Claim(
        "centering-oscillates", "V-C d), Fig. 8",
        "Under centering Δx_p and attention settle through decaying oscillations (each "
        "hand).",
        all(o[h]["decaying"] and o[h]["attention_decaying"] for o in osc.values()
            for h in ("left", "right")),
        f"sign changes per hand from collision {OSCILLATION_FROM} on: "
        + "; ".join(f"{k}: {_osc(o)}" for k, o in osc.items()),
        "fig8_centering.png", osc))
    lc, hc = tot["low-centering"], tot["high-centering"]
    out.append(_cost_claim(
        "stronger-centering-costs-more", "V-C d), Table II",
        "Stronger (high) centering costs more than low centering (attention and control).",
        hc, lc, ("high", "low"), first_cheaper=False,
        failed=_ended_before(r, cent, first)))
    return out


def handedness_claim(results: Mapping[str, RallyResult], first: int, last: int) -> Claim:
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


# ---------------------------------------------------------------- initial conditions


def random_initial_conditions(config: RallyConfig, rng: np.random.Generator,
                              count: int, scale: float = 1.0) -> list[RallyConfig]:
    """``count`` copies of ``config`` with random initial conditions: ball position
    U(-0.5, 0.5) m, ball velocity U(-0.1, 0.1) m/step, paddle positions U(-0.5, 0.5) m at
    rest, every range multiplied by ``scale``. The same draws are used for every scenario
    (the estimate-quality study and the bench; the robustness claim uses
    :func:`starts_around`)."""
    hi = scale * np.array([0.5, 0.1, 0.5, 0.5])
    draws = rng.uniform(-hi, hi, size=(count, 4))
    return [with_initial_conditions(config, (float(y), float(v), float(pl), float(pr)))
            for y, v, pl, pr in draws]


def with_initial_conditions(config: RallyConfig, state: Sequence[float]) -> RallyConfig:
    """``config`` from the initial conditions ``(ball y, ball v, left x_p, right x_p)`` with
    both paddles at rest (m, m/step)."""
    y, v, pl, pr = (float(x) for x in state)
    return replace(config, ball_position=y, ball_velocity=v,
                   left=replace(config.left, position=pl, velocity=0.0),
                   right=replace(config.right, position=pr, velocity=0.0))


def _inside(draws: np.ndarray, limit: float, horizon: int) -> np.ndarray:
    y, v, pl, pr = draws.T
    return ((np.abs(draws[:, [0, 2, 3]]) <= limit).all(axis=1)
            & (np.abs(y + (horizon - 1) * v) <= limit))


def _draw(rng: np.random.Generator, count: int, lo: np.ndarray, hi: np.ndarray,
          limit: float, horizon: int) -> np.ndarray:
    """``count`` uniform draws in the box ``[lo, hi]`` kept only inside the workspace (the
    ball, both paddles and the ball's first collision point within ``[-L, L]``)."""
    out = np.empty((0, 4))
    for _ in range(1000):
        d = rng.uniform(lo, hi, size=(max(2 * count, 16), 4))
        out = np.concatenate([out, d[_inside(d, limit, horizon)]])
        if len(out) >= count:
            return out[:count]
    raise ValueError("no initial conditions inside the workspace in the given box")


def starts_around(config: RallyConfig, rng: np.random.Generator, count: int,
                  limit: float = WORKSPACE_LIMIT, spread: float = START_SPREAD
                  ) -> np.ndarray:
    """``count`` random initial conditions ``(ball y, ball v, left x_p, right x_p)`` around
    ``config``'s own (uniform within ``± spread L`` for positions and ``± spread 2L/(N-1)``
    for the ball's velocity), inside the workspace, paddles at rest."""
    c = np.array([config.ball_position, config.ball_velocity, config.left.position,
                  config.right.position])
    vmax = 2 * limit / (config.horizon - 1)
    half = spread * np.array([limit, vmax, limit, limit])
    return _draw(rng, count, c - half, c + half, limit, config.horizon)


def initial_conditions_in(rng: np.random.Generator, count: int,
                          limit: float = WORKSPACE_LIMIT, horizon: int = 10) -> np.ndarray:
    """``count`` initial conditions drawn uniformly inside the workspace (ball, both paddles
    at rest and the ball's first collision point within ``[-L, L]``): the further sets of
    :func:`generality`."""
    vmax = 2 * limit / (horizon - 1)
    hi = np.array([limit, vmax, limit, limit])
    return _draw(rng, count, -hi, hi, limit, horizon)


def random_rallies(configs: Sequence[RallyConfig], count: int = 200, seed: int = 2024,
                   collisions: int = 40, progress: Progress | None = None, scale: float = 1.0,
                   workspace_limit: float | None = None) -> dict[str, list[RallyResult]]:
    """Every scenario from the same ``count`` random initial conditions of
    :func:`random_initial_conditions` (one lockstep batch for all), within
    ``[-workspace_limit, workspace_limit]`` m when given."""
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


def survival(runs: Mapping[str, list[RallyResult]]) -> dict[str, float]:
    """Fraction of the rallies of each scenario that complete all their collisions."""
    return {k: float(np.mean([r.ended == "completed" for r in v])) for k, v in runs.items()}


def robustness(configs: Sequence[RallyConfig], count: int = 200, seed: int = 2024,
               collisions: int = 40, progress: Progress | None = None,
               workspace_limit: float | None = None) -> dict[str, float]:
    """Survival of :func:`random_rallies` per scenario."""
    return survival(random_rallies(configs, count, seed, collisions, progress,
                                   workspace_limit=workspace_limit))


def claim_fractions(runs: Mapping[str, list[RallyResult]], first: int = 12,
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


# ---------------------------------------------------------------- robustness


@dataclass(frozen=True)
class RobustnessResult:
    """Random starts around one set of initial conditions (:func:`robustness_study`):
    per scenario the starts that survived and how the others ended
    (``endings[name][ending]``, :data:`bimanual.rally.simulator.ENDINGS`)."""

    count: int
    collisions: int
    limit: float
    spread: float
    seed: int
    endings: dict

    @property
    def survival(self) -> dict[str, float]:
        return {k: v["completed"] / self.count for k, v in self.endings.items()}

    def to_dict(self) -> dict:
        return {"count": self.count, "collisions": self.collisions, "limit": self.limit,
                "spread": self.spread, "seed": self.seed, "endings": self.endings,
                "survival": self.survival}


def robustness_study(configs: Sequence[RallyConfig], count: int = 200, seed: int = 2024,
                     collisions: int = ROBUSTNESS_COLLISIONS, limit: float = WORKSPACE_LIMIT,
                     spread: float = START_SPREAD,
                     progress: Progress | None = None) -> RobustnessResult:
    """``count`` random starts around the scenarios' shared initial conditions (those of
    the first config, :func:`starts_around`; the same draws for every scenario), each run
    ``collisions`` collisions inside ``[-limit, limit]`` (one lockstep batch)."""
    configs = list(configs)
    draws = starts_around(configs[0], np.random.default_rng(seed), count, limit, spread)
    batch, owner = [], []
    for cfg in configs:
        batch += [replace(with_initial_conditions(cfg, d), workspace_limit=float(limit))
                  for d in draws]
        owner += [cfg.name] * count
    endings: dict[str, dict[str, int]] = {c.name: dict.fromkeys(ENDINGS, 0) for c in configs}
    for name, res in zip(owner, simulate_rallies(batch, collisions=collisions,
                                                 progress=progress), strict=True):
        endings[name][res.ended] += 1
    return RobustnessResult(count, collisions, float(limit), spread, seed, endings)


def _z(a: float, b: float, n: int) -> float:
    """Two-proportion z statistic of survival rates ``a`` and ``b`` out of ``n`` each."""
    p = (a + b) / 2
    se = math.sqrt(max(2 * p * (1 - p) / n, 0.0))
    if se == 0:
        return 0.0 if a == b else math.copysign(math.inf, a - b)
    return (a - b) / se


def robustness_claim(study: RobustnessResult) -> Claim:
    """Centering is the most robust to initial conditions: the better centering case
    survives more than every other case, each difference significant at 5 % (two-proportion
    test); not held when another case survives significantly more; else undecided."""
    surv = study.survival
    cent = {k: v for k, v in surv.items() if "centering" in k}
    others = {k: v for k, v in surv.items() if "centering" not in k}
    if not cent or not others:
        return Claim("centering-most-robust", "V-C d)", "Centering is the most robust to "
                     "initial conditions.", None, "no centering or no other case",
                     "robustness.md")
    best = max(cent, key=cent.get)
    z = {k: _z(cent[best], v, study.count) for k, v in others.items()}
    if all(x > Z_5 for x in z.values()):
        held: bool | None = True
    elif any(x < -Z_5 for x in z.values()):
        held = False
    else:
        held = None
    def failures(k: str) -> str:
        f = ", ".join(f"{e} {n}" for e, n in study.endings[k].items() if e != "completed" and n)
        return f" ({f})" if f else ""

    modes = "; ".join(f"{k} {surv[k]:.0%}{failures(k)}" for k in surv)
    return Claim(
        "centering-most-robust", "V-C d)", "Centering is the most robust to initial "
        "conditions.", held,
        f"{study.count} random starts around the initial conditions (± {study.spread:g} of "
        f"the workspace [-{study.limit:g}, {study.limit:g}] m), {study.collisions} collisions "
        f"each: survival and failures {modes}; {best} against the others: z = "
        + ", ".join(f"{x:.2g}" for x in z.values()) + " (5 %: ±1.96)",
        "robustness.md", {"survival": surv, "z": z})


# ---------------------------------------------------------------- how general


def _by_name(results: Sequence[RallyResult]) -> dict[str, RallyResult]:
    return {r.config.name: r for r in results}


def generality(configs: Sequence[RallyConfig], sets: int = 3, seed: int = 7,
               collisions: int = TREND_COLLISIONS, limit: float = WORKSPACE_LIMIT,
               robustness_count: int = 0, progress: Progress | None = None) -> dict:
    """Every claim on ``sets`` further sets of initial conditions drawn inside the workspace
    (:func:`initial_conditions_in`, seed ``seed``; the scenarios' dampings and margins kept),
    all rallies in one lockstep batch; with ``robustness_count`` random starts around each set
    for the robustness claim. Returns ``{"states": [...], "claims": [[Claim, ...] per set],
    "robustness": [RobustnessResult per set]}`` (and the settings).
    """
    configs = [replace(c, workspace_limit=float(limit)) for c in configs]
    states = initial_conditions_in(np.random.default_rng(seed), sets, limit,
                                   configs[0].horizon)
    batch = [with_initial_conditions(c, s) for s in states for c in configs]
    res = simulate_rallies(batch, collisions=collisions, progress=progress)
    k = len(configs)
    claims, robust = [], []
    for i, s in enumerate(states):
        cl = rally_claims(_by_name(res[i * k:(i + 1) * k]))
        if robustness_count > 0:
            robust.append(robustness_study([with_initial_conditions(c, s) for c in configs],
                                           robustness_count, seed + i, limit=limit))
            cl.append(robustness_claim(robust[-1]))
        claims.append(cl)
    return {"states": states.tolist(), "claims": claims, "limit": limit, "seed": seed,
            "collisions": collisions, "robustness": robust}


def coordination_sensitivity(config: RallyConfig,
                             margins: Sequence[float] = (0.003, 0.01, 0.02, 0.03, 0.05, 0.1,
                                                         0.2),
                             centerings: Sequence[float] = (1.0, 0.9, 0.73, 0.55, 0.4),
                             first: int = 12, collisions: int = TREND_COLLISIONS
                             ) -> list[dict]:
    """How drift, cost and oscillation depend on ``ε_c`` and on the centering fraction
    (the paper gives neither value): one rally per setting from ``config``'s initial
    conditions, ``collisions`` each."""
    cfgs = [replace(config, name=f"eps_c={m:g}", coordination=True, coordination_margin=m)
            for m in margins]
    cfgs += [replace(config, name=f"centering={c:g}", coordination=True, centering=c)
             for c in centerings]
    rows = []
    for r in simulate_rallies(cfgs, collisions=collisions):
        t = r.totals(first)
        d = drift_by_hand(r)
        osc = oscillation_by_hand(r)
        rows.append({"setting": r.config.name, "ended": r.ended,
                     "collisions": len(r.collisions),
                     "attention": t["attention"], "control": t["control"],
                     "drift": drift(r), "drifts": bool(d["left"]["drifting"]
                                                       or d["right"]["drifting"]),
                     "drift_rate": max((d[s]["rate"] for s in ("left", "right")
                                        if np.isfinite(d[s]["rate"])), default=math.nan),
                     "final_attention": float(r.series("attention_cost")[-1]),
                     "converges": converges(r),
                     "decaying_oscillation": bool(osc["left"]["decaying"]
                                                  and osc["right"]["decaying"])})
    return rows
