"""The paper's claims (docs/reading-notes.md, last section) as checks on computed results.

Each check takes results (never re-simulates, except :func:`robustness`, which runs the
random initial conditions) and returns a :class:`Claim` with a verdict and the evidence in
numbers. The thresholds that turn a trend into a verdict are defined here, once, and
documented in ``docs/paper-mapping.md`` (section d):

* *converges*: the attention cost of the last 10 collisions varies by less than 5 % of its
  mean (or is below 1e-6);
* *drift*: the mean paddle movement ``|Δx_p|`` of the last 10 collisions exceeds 1 mm and
  keeps one sign; *no drift*: it is below 1 mm;
* *decaying oscillations*: ``Δx_p`` changes sign at least twice among its values above 1 % of
  its largest magnitude, and its largest magnitude in the last third of the rally is below a
  third of that in the first third.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..rally.simulator import RallyConfig, RallyResult, simulate_rallies

__all__ = ["Claim", "converges", "drifts", "decaying_oscillation", "rally_claims",
           "robustness", "robustness_claim", "random_initial_conditions", "random_rallies",
           "survival", "claim_fractions", "coordination_sensitivity"]

DRIFT_THRESHOLD = 1e-3  # m


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and whether it held here."""

    key: str
    section: str
    text: str
    held: bool
    evidence: str
    figure: str = ""
    numbers: dict = field(default_factory=dict, compare=False)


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


def decaying_oscillation(result: RallyResult) -> bool:
    """Δx_p changes sign at least twice among its significant values (above 1 % of its
    largest magnitude, so round-off flips of a settled rally do not count) and its envelope
    decays (largest magnitude of the last third below a third of the first third's)."""
    m = result.series("paddle_movement")
    m = m[np.isfinite(m)]
    if m.size < 9:
        return False
    signs = np.sign(m[np.abs(m) > 1e-2 * np.abs(m).max()])
    changes = int(np.sum(signs[1:] != signs[:-1])) if signs.size > 1 else 0
    third = m.size // 3
    first, last = np.abs(m[:third]).max(), np.abs(m[-third:]).max()
    return bool(changes >= 2 and last < first / 3)


def _side_attention(result: RallyResult, side: str, first: int = 11, last: int = 40) -> float:
    return float(sum(c.attention_cost for c in result.collisions
                     if c.side == side and first <= c.index <= last))


def _cost_claim(cid: str, section: str, text: str, a: dict[str, float], b: dict[str, float],
                labels: tuple[str, str], first_cheaper: bool, suffix: str = "") -> Claim:
    """A Table II claim "``a`` costs less (or more) than ``b`` in attention and in control";
    ``a``, ``b`` are :meth:`RallyResult.totals`."""
    def order(x: float, y: float) -> bool:
        return x < y if first_cheaper else x > y

    holds = order(a["attention"], b["attention"]) and order(a["control"], b["control"])
    evidence = (f"attention {a['attention']:.4g} ({labels[0]}) vs {b['attention']:.4g} "
                f"({labels[1]}); control {a['control']:.4g} vs {b['control']:.4g}{suffix}")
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
        suffix=f" (sums over {first} collisions)"))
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
        f"mean Δx_p of the last 10 collisions: weak {dw:.4g} m, strong {ds:.4g} m",
        "fig6_rallies.png"))
    hand = {k: (_side_attention(r[k], "left"), _side_attention(r[k], "right"))
            for k in ("low-asymmetry", "high-asymmetry")}
    out.append(Claim(
        "left-hand-more-attention", "V-C c), Fig. 7",
        "Under right-handedness the less agile left hand gets more attention.",
        all(lv > rv for lv, rv in hand.values()),
        "; ".join(f"{k}: left {lv:.4g} vs right {rv:.4g} (collisions 11-40)"
                  for k, (lv, rv) in hand.items()),
        "fig7_handedness.png"))
    lo, hi = tot["low-asymmetry"], tot["high-asymmetry"]
    out.append(_cost_claim(
        "high-asymmetry-costs-more", "V-C c), Table II",
        "High asymmetry costs more than low asymmetry (attention and control).",
        hi, lo, ("high", "low"), first_cheaper=False))
    cent = {k: (drift(r[k]), decaying_oscillation(r[k])) for k in ("low-centering",
                                                                   "high-centering")}
    out.append(Claim(
        "centering-removes-drift", "V-C d), Fig. 8",
        "Centering eliminates the drift (Δx_p tends to 0).",
        all(abs(d) < DRIFT_THRESHOLD for d, _ in cent.values()),
        "; ".join(f"{k}: mean Δx_p {d:.3g} m" for k, (d, _) in cent.items())
        + f" (strong coordination without centering: {drift(r['strong-coordination']):.3g} m)",
        "fig8_centering.png"))
    out.append(Claim(
        "centering-oscillates", "V-C d), Fig. 8",
        "Under centering Δx_p and attention settle through decaying oscillations.",
        all(osc for _, osc in cent.values()),
        "; ".join(f"{k}: {'decaying oscillation' if osc else 'no oscillation (monotone decay)'}"
                  for k, (_, osc) in cent.items()),
        "fig8_centering.png"))
    lc, hc = tot["low-centering"], tot["high-centering"]
    out.append(_cost_claim(
        "stronger-centering-costs-more", "V-C d), Table II",
        "Stronger (high) centering costs more than low centering (attention and control).",
        hc, lc, ("high", "low"), first_cheaper=False))
    return out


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
                   collisions: int = 40, progress=None,
                   scale: float = 1.0) -> dict[str, list[RallyResult]]:
    """Every scenario from the same ``count`` random initial conditions (one lockstep batch
    for all); ``{scenario name: [result for each initial condition]}``."""
    allcfg, owner = [], []
    for cfg in configs:
        rng = np.random.default_rng(seed)  # same initial conditions for every scenario
        batch = random_initial_conditions(cfg, rng, count, scale)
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
               collisions: int = 40, progress=None) -> dict[str, float]:
    """Fraction of ``count`` random initial conditions that survive ``collisions``
    collisions, per scenario (one lockstep batch for all)."""
    return survival(random_rallies(configs, count, seed, collisions, progress))


def claim_fractions(runs: dict[str, list[RallyResult]], first: int = 12) -> dict[str, float]:
    """For each claim of :func:`rally_claims`, the fraction of the random initial conditions
    (the same draw in every scenario) for which it holds."""
    count = min(len(v) for v in runs.values())
    held: dict[str, list[bool]] = {}
    for i in range(count):
        for c in rally_claims({k: v[i] for k, v in runs.items()}, first):
            held.setdefault(c.key, []).append(c.held)
    return {k: float(np.mean(v)) for k, v in held.items()}


def robustness_claim(survival: dict[str, float], count: int) -> Claim:
    """Centering is the most robust to initial conditions."""
    others = [v for k, v in survival.items() if "centering" not in k]
    cent = max(survival.get("low-centering", 0.0), survival.get("high-centering", 0.0))
    held = bool(others) and cent > max(others)  # strictly more robust than every other case
    tie = bool(others) and cent == max(others)
    note = (" (a tie: no difference to show at these initial conditions)" if tie else "")
    return Claim(
        "centering-most-robust", "V-C d)",
        "Centering is the most robust to initial conditions.",
        held,
        "survival over " + str(count) + " random initial conditions: "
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
