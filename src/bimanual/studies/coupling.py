r"""The coupling study (beyond the paper; docs/coupling.md): what a coupling strength ``κ``
between the two hands does to attention, control, survival, handedness and stability.

For every shipped scenario and every ``κ`` of :data:`STRENGTHS` (the paper's independent
hands at 0, the mirror sign below it) with the idle paddle ``passive`` and ``active``:

* **Table II-style totals** — the scenario's own start, the sums of ``q_p^T q_p`` and of the
  control costs over the first 12 collisions (receiving hand ``r u_R^T u_R`` plus idle hand
  ``r_L u_L^T u_L``; :func:`totals`).
* **Survival** — the fraction of random starts inside the workspace ``[-1, 1]`` m that
  complete 40 collisions (the draws of the robustness study,
  :func:`bimanual.studies.claims.random_initial_conditions`; :func:`survival`).
* **Handedness** — the ratio of the left hand's attention to the right hand's from collision
  2 on (collision 1 is always the right hand's), summed over the random starts that complete
  (each scenario's own rally without them), and for the asymmetric scenarios its size
  relative to the symmetric case, ``a = ln(ratio / ratio_strong-coordination)``
  (:func:`handedness`).
* **Stability** — the transverse spectral radius ``ρ`` of the return map
  (:func:`bimanual.studies.stability.analyze`, the assembly and kernel of the coupled plan;
  :func:`stability`).

:func:`verdicts` reads the qualitative changes off these numbers with the thresholds of this
module; :func:`report_section` is the ``coupling`` section of ``bimanual reproduce``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from .._progress import Progress, tell
from ..rally.simulator import RallyConfig, RallyResult, simulate_rallies

__all__ = ["STRENGTHS", "IDLES", "coupled", "totals", "survival", "handedness", "stability",
           "CouplingStudy", "run_study", "verdicts", "report_section", "SURVIVAL_STARTS"]

#: the coupling strengths of the study: the paper (0), growing coupling up to the paddles
#: moving as one (1), and the mirror sign
STRENGTHS = (-1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0)
#: the idle paddle's two modes (``coupling.idle``)
IDLES = ("passive", "active")
#: random starts per scenario, strength and mode of the survival measure (the first of the
#: robustness study's draws, seed 2024)
SURVIVAL_STARTS = 100
#: collisions of the Table II sums, and the first collision of the handedness sums (collision 1
#: is always the right hand's)
TABLE_II, HAND_FIRST = 12, 2
#: the workspace of the survival measure (m), as the robustness study's
WORKSPACE = 1.0
#: verdict thresholds: a total or survival "changes" when it moves by more than these
#: (relative change of a total, absolute change of a survival fraction, of ρ)
TOTAL_CHANGE, SURVIVAL_CHANGE, RADIUS_CHANGE = 0.1, 0.1, 0.01
#: the handedness index ``a`` is amplified or erased when it grows by more than this
#: factor or falls below its inverse
HAND_FACTOR = 1.25
#: the implicit Jacobian "agrees" with finite differences below this relative error (the
#: coupled stability test's bound); cells above it are named in the report
JACOBIAN_AGREEMENT = 1e-4
ASYMMETRIC = ("low-asymmetry", "high-asymmetry")
SYMMETRIC = "strong-coordination"


def coupled(config: RallyConfig, strength: float, idle: str) -> RallyConfig:
    """``config`` with ``[coupling] strength = strength, idle = idle``."""
    return replace(config, coupling_strength=float(strength), coupling_idle=idle)


def _cells(strengths: Sequence[float], idles: Sequence[str]) -> list[tuple[float, str]]:
    """The (strength, idle) cells: ``κ = 0`` once (both modes are the paper there)."""
    cells = [(float(s), i) for i in idles for s in strengths if s != 0.0]
    return [(0.0, "passive"), *cells] if 0.0 in strengths else cells


def _control(res: RallyResult, first: int) -> tuple[float, float]:
    cs = res.collisions[:first]
    return (float(sum(c.control_cost for c in cs)),
            float(sum(c.idle_control_cost for c in cs)))


def totals(configs: Sequence[RallyConfig], strengths: Sequence[float] = STRENGTHS,
           idles: Sequence[str] = IDLES, progress: Progress | None = None
           ) -> tuple[list[dict], dict]:
    """The scenarios' own rallies at every cell (one lockstep batch): rows with ``scenario``,
    ``strength``, ``idle``, ``ended``, ``survived``, ``attention`` (12 collisions),
    ``control`` (receiving hands), ``idle_control``, ``control_total`` and
    ``not_converged`` (collisions whose plan was not certified), and the rallies by
    ``(scenario, strength, idle)``."""
    cells = _cells(strengths, idles)
    cfgs = [coupled(c, s, i) for c in configs for s, i in cells]
    res = simulate_rallies(cfgs, progress=progress)
    rows, rallies = [], {}
    for cfg, r in zip(cfgs, res, strict=True):
        key = (cfg.name, cfg.coupling_strength, cfg.coupling_idle)
        rallies[key] = r
        ctl, idle = _control(r, TABLE_II)
        rows.append({"scenario": cfg.name, "strength": cfg.coupling_strength,
                     "idle": cfg.coupling_idle, "ended": r.ended, "survived": r.survived,
                     "attention": r.totals(TABLE_II)["attention"], "control": ctl,
                     "idle_control": idle, "control_total": ctl + idle,
                     "not_converged": sum(c.status == "not_converged"
                                          for c in r.collisions)})
    return rows, rallies


def survival(configs: Sequence[RallyConfig], strengths: Sequence[float] = STRENGTHS,
             idles: Sequence[str] = IDLES, count: int = SURVIVAL_STARTS, seed: int = 2024,
             collisions: int = 40, progress: Progress | None = None) -> list[dict]:
    """Survival over ``count`` random starts inside the workspace ``[-1, 1]`` m (the same
    draws for every scenario and cell): rows with ``scenario``, ``strength``, ``idle``,
    ``survival`` (fraction completing ``collisions``), ``ended`` (counts by ending),
    ``left``, ``right`` (the hands' attention ``q_p^T q_p`` summed over collisions 2 on of
    every start that completed, for :func:`handedness`) and ``not_converged`` (collisions
    whose plan was not certified, of ``solves``)."""
    from .claims import random_initial_conditions

    cells = _cells(strengths, idles)
    cfgs, owner = [], []
    for c in configs:
        starts = random_initial_conditions(c, np.random.default_rng(seed), count)
        for s, i in cells:
            cfgs += [replace(coupled(x, s, i), workspace_limit=WORKSPACE) for x in starts]
            owner += [(c.name, s, i)] * len(starts)
    res = simulate_rallies(cfgs, collisions=collisions, progress=progress)
    by: dict[tuple, list[RallyResult]] = {}
    for key, r in zip(owner, res, strict=True):
        by.setdefault(key, []).append(r)
    rows = []
    for k, v in by.items():
        ends = [r.ended for r in v]
        recs = [c for r in v for c in r.collisions]
        # the hands' attention in the rallies that last (the hits they made: an infeasible
        # plan's capped attention is not attention paid)
        kept = [c for r in v if r.ended == "completed" for c in r.collisions]
        rows.append({"scenario": k[0], "strength": k[1], "idle": k[2],
                     "survival": float(np.mean([e == "completed" for e in ends])),
                     "ended": {e: ends.count(e) for e in sorted(set(ends))},
                     "left": _hand(kept, "left"), "right": _hand(kept, "right"),
                     "not_converged": sum(c.status == "not_converged" for c in recs),
                     "solves": len(recs)})
    return rows


def _hand(records, side: str, first: int = HAND_FIRST, last: int | None = None) -> float:
    """A hand's attention ``q_p^T q_p`` over collisions ``first..last`` of ``records``."""
    return float(sum(c.attention_cost for c in records if c.side == side
                     and c.index >= first and (last is None or c.index <= last)))


def _ratio(lv: float, rv: float) -> float:
    """Left over right attention: NaN when both are zero (below 1e-9), inf when only the
    right one is."""
    if lv <= 1e-9 and rv <= 1e-9:
        return math.nan
    return lv / rv if rv > 1e-9 else math.inf


def handedness(rows: list[dict]) -> list[dict]:
    """From rows with the hands' attention ``left``, ``right`` (:func:`survival`'s: over
    collisions 2 on, summed over the random starts that completed, so that one start's
    near-zero attention does not decide it):
    ``ratio`` left/right and, for the asymmetric scenarios, ``index`` ``ln(ratio / ratio of
    the symmetric case at the same cell)``: the asymmetry beyond what equal hands show."""
    by = {(r["scenario"], r["strength"], r["idle"]): r for r in rows}
    out = []
    for (name, s, i), r in by.items():
        ratio = _ratio(r["left"], r["right"])
        sym = by.get((SYMMETRIC, s, i))
        ref = _ratio(sym["left"], sym["right"]) if sym is not None else math.nan
        index = (math.log(ratio / ref) if name in ASYMMETRIC and ratio > 0 and ref > 0
                 and math.isfinite(ratio) and math.isfinite(ref) else math.nan)
        out.append({"scenario": name, "strength": s, "idle": i, "ratio": ratio,
                    "index": index, "left": r["left"], "right": r["right"],
                    "completed": bool(r.get("completed", r.get("survival", 1.0) > 0.0))})
    return out


def stability(configs: Sequence[RallyConfig], strengths: Sequence[float] = STRENGTHS,
              idles: Sequence[str] = IDLES, collisions: int = 120,
              progress: Progress | None = None) -> list[dict]:
    """The stability analysis of every cell (:func:`bimanual.studies.stability.analyze`,
    ``collisions`` from the scenario's start, without the approach spectrum): rows with
    ``spectral_radius`` (transverse, per return map), ``simulated_rate``, ``verdict``,
    ``simulated_verdict``, ``jacobian_error`` (implicit against finite differences) and
    ``regime``."""
    from .stability import analyze

    cells = _cells(strengths, idles)
    rows = []
    total = len(configs) * len(cells)
    for j, (c, (s, i)) in enumerate((c, cell) for c in configs for cell in cells):
        tell(progress, f"stability {c.name} κ = {s:g} {i}", j / max(total, 1))
        r = analyze(coupled(c, s, i), collisions=collisions, approach=0)
        rows.append({"scenario": c.name, "strength": s, "idle": i,
                     "spectral_radius": r.spectral_radius, "simulated_rate": r.simulated_rate,
                     "verdict": r.verdict, "simulated_verdict": r.simulated_verdict,
                     "jacobian_error": r.jacobian_error, "regime": r.regime,
                     "survived": r.survived})
    return rows


@dataclass(frozen=True)
class CouplingStudy:
    """The study's tables (lists of row dicts, see the functions of the module)."""

    totals: list[dict]
    survival: list[dict]
    handedness: list[dict]
    stability: list[dict]
    strengths: tuple[float, ...]
    idles: tuple[str, ...]
    survival_starts: int

    def to_dict(self) -> dict:
        def clean(v):
            if isinstance(v, float):
                return v if math.isfinite(v) else None
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            return v

        return {name: [clean(r) for r in getattr(self, name)]
                for name in ("totals", "survival", "handedness", "stability")} | {
            "strengths": list(self.strengths), "idles": list(self.idles),
            "survival_starts": self.survival_starts}


def run_study(configs: Sequence[RallyConfig], strengths: Sequence[float] = STRENGTHS,
              idles: Sequence[str] = IDLES, count: int = SURVIVAL_STARTS,
              progress: Progress | None = None) -> CouplingStudy:
    """Every measure of the module for ``configs`` (the shipped scenarios in the report)."""
    tell(progress, "coupling: the scenarios' rallies", 0.0)
    rows, rallies = totals(configs, strengths, idles)
    tell(progress, "coupling: survival over random starts", 0.1)
    surv = survival(configs, strengths, idles, count) if count > 0 else []
    # handedness over the random starts; without them over each scenario's own start
    hands = surv or [{"scenario": k[0], "strength": k[1], "idle": k[2],
                      "left": _hand(r.collisions if r.ended == "completed" else (), "left"),
                      "right": _hand(r.collisions if r.ended == "completed" else (), "right"),
                      "completed": r.ended == "completed"}
                     for k, r in rallies.items()]
    tell(progress, "coupling: stability", 0.7)
    stab = stability(configs, strengths, idles)
    return CouplingStudy(rows, surv, handedness(hands), stab, tuple(strengths),
                         tuple(idles), int(count))


def _by(rows: list[dict], field: str) -> dict[tuple, float]:
    return {(r["scenario"], r["strength"], r["idle"]): r[field] for r in rows}


def _trend(seq: list[float], rel: bool, tol: float, ks: Sequence[float] = ()) -> str:
    """How a measure moves along ``seq`` (its values at the strengths ``ks`` from κ = 0
    outwards): ``flat`` when every value is within ``tol`` of the first, ``rises``/``falls``
    when it moves monotonically (steps against the direction within ``tol``) by more than
    ``tol``, else ``non-monotone``; a missing value (the rally failed before the measure
    exists) ends the series: ``... then fails at κ = k`` (``fails`` at κ = 0). ``rel``:
    compare logarithms (totals), with ``tol`` a relative change."""
    def ok(v) -> bool:
        return isinstance(v, (int, float)) and math.isfinite(v) and (v > 0.0 or not rel)

    bad = [j for j, v in enumerate(seq) if not ok(v)]
    if bad:
        j = bad[0]
        if j == 0:
            return "fails"
        head = _trend(seq[:j], rel, tol) if j > 1 else "flat"
        return f"{head}, then fails at κ = {ks[j]:+g}" if len(ks) > j else f"{head}, fails"
    x = [math.log(v) for v in seq] if rel else list(seq)
    t = math.log1p(tol) if rel else tol
    if all(abs(v - x[0]) <= t for v in x):
        return "flat"
    steps = [b - a for a, b in zip(x, x[1:], strict=False)]
    if all(d >= -t for d in steps) and x[-1] - x[0] > t:
        return "rises"
    if all(d <= t for d in steps) and x[-1] - x[0] < -t:
        return "falls"
    return "non-monotone"


#: the verdicts' measures: (label, table, field, compare logarithms, tolerance)
MEASURES = (("attention", "totals", "attention", True, TOTAL_CHANGE),
            ("control (both hands)", "totals", "control_total", True, TOTAL_CHANGE),
            ("survival", "survival", "survival", False, SURVIVAL_CHANGE),
            ("spectral radius ρ", "stability", "spectral_radius", False, RADIUS_CHANGE))


def verdicts(study: CouplingStudy) -> list[dict]:
    """The qualitative changes (module docstring): for each measure, idle mode and sign of
    κ, each scenario's trend from κ = 0 outwards (:func:`_trend`, tolerances
    :data:`TOTAL_CHANGE`, :data:`SURVIVAL_CHANGE`, :data:`RADIUS_CHANGE`) and how many
    scenarios share it; for handedness, whether the asymmetric scenarios' index is
    amplified (by more than :data:`HAND_FACTOR`), reduced (below its inverse; erased below a
    tenth) or kept at the strongest coupling of each sign."""
    out = []
    names = list(dict.fromkeys(r["scenario"] for r in study.totals))
    pos = [s for s in sorted(study.strengths) if s >= 0.0]
    neg = [s for s in sorted(study.strengths, reverse=True) if s <= 0.0]
    for label, table, field, rel, tol in MEASURES:
        rows = getattr(study, table)
        if not rows:
            continue
        vals = _by(rows, field)
        for idle in study.idles:
            for sign, ks in (("κ > 0", pos), ("κ < 0 (mirror)", neg)):
                if len(ks) < 2:
                    continue
                trends = {name: _trend([vals.get((name, k, "passive" if k == 0.0 else idle),
                                                 math.nan) for k in ks], rel, tol, ks)
                          for name in names}
                counts: dict[str, int] = {}
                for t in trends.values():
                    counts[t] = counts.get(t, 0) + 1
                out.append({"measure": label, "idle": idle, "sign": sign, "trends": trends,
                            "counts": counts})
    hand = _by(study.handedness, "index")
    for idle in study.idles:
        for name in ASYMMETRIC:
            base = hand.get((name, 0.0, "passive"), math.nan)
            row = {"measure": "handedness", "idle": idle, "scenario": name, "base": base}
            for s in (max(study.strengths), min(study.strengths)):
                v = hand.get((name, s, idle), math.nan)
                if not (math.isfinite(v) and math.isfinite(base) and base != 0.0):
                    row[f"at {s:+g}"] = "n/a"
                elif abs(v) > HAND_FACTOR * abs(base) and v * base > 0:
                    row[f"at {s:+g}"] = "amplified"
                elif abs(v) < abs(base) / HAND_FACTOR or v * base < 0:
                    row[f"at {s:+g}"] = ("erased" if abs(v) < 0.1 * abs(base) else
                                         "reversed" if v * base < 0 else "reduced")
                else:
                    row[f"at {s:+g}"] = "kept"
                row[f"index {s:+g}"] = v
            out.append(row)
    return out


def _fmt(v: float, spec: str = ".4g") -> str:
    return format(v, spec) if isinstance(v, (int, float)) and math.isfinite(v) else "–"


def _ratio_text(row: dict) -> str:
    """A handedness row's ratio: ``–`` without a completed rally, ``0/0`` when neither hand
    paid attention after collision 1, ``∞`` when only the left one did."""
    ratio = row["ratio"]
    if not row.get("completed", True):
        return "–"
    if math.isnan(ratio):
        return "0/0"
    return "∞" if math.isinf(ratio) else format(ratio, ".3g")


def report_section(configs: Sequence[RallyConfig], figure: Callable | None = None,
                   titles: Callable[[str], str] | None = None, count: int = SURVIVAL_STARTS,
                   progress: Progress | None = None, study: CouplingStudy | None = None
                   ) -> tuple[list[str], CouplingStudy]:
    """The ``coupling`` section of ``bimanual reproduce``: the study of :func:`run_study`
    (or the given ``study``), its tables and verdicts as Markdown lines and, with
    ``figure(name, fig)``, the four figures (:mod:`bimanual.figures.coupling_plots`) titled
    by ``titles(name)``."""
    if study is None:
        study = run_study(configs, count=count, progress=progress)
    lines = ["## Coupled actuators (beyond the paper)", "",
             "The paper's second direction for future work: a coupling strength κ between "
             "the hands (docs/coupling.md). Each paddle is driven by its own input plus κ "
             "times the other's; the plan of a flight is the joint LQ of both inputs. The "
             "idle paddle is `passive` (no input, dragged by κ u_R) or `active` (it holds "
             "its coasting position at the hit against the drag, at its own control "
             "penalty). κ = 0 is the paper (both modes coincide there); κ < 0 is the mirror "
             "sign. Every shipped scenario (the calibrated set), computed on the fly by "
             "`bimanual reproduce` (`--no-coupling` skips it).", ""]
    tot = {(r["scenario"], r["strength"], r["idle"]): r for r in study.totals}
    names = list(dict.fromkeys(r["scenario"] for r in study.totals))
    cells = _cells(study.strengths, study.idles)
    head = " | ".join(f"{s:g}{'' if s == 0 else ' ' + i[0]}" for s, i in cells)

    def table(title: str, text: str, cell: Callable[[str, float, str], str]) -> list[str]:
        """A table of one row per scenario and one column per ``(κ, idle)`` cell."""
        return [f"### {title}", "", text, "", f"| scenario | {head} |",
                "|---|" + "---:|" * len(cells),
                *(f"| {name} | " + " | ".join(cell(name, s, i) for s, i in cells) + " |"
                  for name in names)]

    def total(name: str, s: float, i: str) -> str:
        r = tot[(name, s, i)]
        mark = "" if r["survived"] >= TABLE_II else "†"
        return f"{_fmt(r['attention'])} / {_fmt(r['control_total'], '.3g')}{mark}"

    lines += table("Table II-style totals",
                   "Sums over the first 12 collisions from each scenario's own start: "
                   "attention q_p^T q_p / control of both hands (r u_R^T u_R + r_L u_L^T u_L); "
                   "a rally that ended before 12 collisions is marked with †. Columns: κ, then "
                   "p = passive, a = active.", total) + [""]
    if study.survival:
        sv = _by(study.survival, "survival")
        lines += table("Survival over random starts",
                       f"Fraction of {study.survival_starts} random starts "
                       f"(`claims.random_initial_conditions`: ball U(-0.5, 0.5) m, "
                       f"U(-0.1, 0.1) m/step, "
                       f"paddles at rest U(-0.5, 0.5) m) that complete 40 collisions inside "
                       f"the workspace [-{WORKSPACE:g}, {WORKSPACE:g}] m.",
                       lambda name, s, i: f"{sv[(name, s, i)]:.0%}") + [""]
    hd = {(r["scenario"], r["strength"], r["idle"]): r for r in study.handedness}
    over = ("of every random start above that completed" if study.survival else
            "of each scenario's own rally (no random starts in this run)")

    def hand(name: str, s: float, i: str) -> str:
        r = hd[(name, s, i)]
        extra = f" (a {_fmt(r['index'], '.3g')})" if name in ASYMMETRIC else ""
        return f"{_ratio_text(r)}{extra}"

    lines += table("Handedness",
                   f"Left over right attention q_p^T q_p, summed over collisions 2 on {over} "
                   "(collision 1, the right hand's, is left out); for the asymmetric "
                   "scenarios also the index a = ln(ratio / ratio of strong-coordination at "
                   "the same κ and mode), the asymmetry beyond what equal hands show. `0/0`: "
                   "the rallies completed but neither hand paid attention after collision 1; "
                   "`∞`: only the left one did; `–`: no rally completed.", hand) + [""]
    st = {(r["scenario"], r["strength"], r["idle"]): r for r in study.stability}
    lines += table("Stability of the collision map",
                   "Transverse spectral radius ρ of the return map (two collisions) from "
                   "`bimanual stability` (implicit differentiation of the coupled plans, 120 "
                   "collisions from the scenario's start; the verdict in brackets: c = "
                   "converges, n = neutral, d = diverges).",
                   lambda name, s, i: f"{_fmt(st[(name, s, i)]['spectral_radius'], '.4g')} "
                                      f"({st[(name, s, i)]['verdict'][0]})")
    jerr = [r["jacobian_error"] for r in study.stability
            if math.isfinite(r["jacobian_error"])]
    if jerr:
        off = [r for r in study.stability if math.isfinite(r["jacobian_error"])
               and r["jacobian_error"] > JACOBIAN_AGREEMENT]
        lines += ["", f"Implicit against finite-difference Jacobian (relative): median "
                  f"{np.median(jerr):.2g} over {len(jerr)} cells; "
                  + (f"above {JACOBIAN_AGREEMENT:g} in {len(off)}: " + "; ".join(
                      f"{r['scenario']} κ = {r['strength']:g} {r['idle']} "
                      f"{r['jacobian_error']:.2g} ({r['regime'].split(' (')[0]})"
                      for r in off)
                     + " (a linearisation point within a difference step of a kink of the "
                     "map, the dead band's edge or the estimate's; ρ there is the implicit "
                     "one's)." if off else f"largest {max(jerr):.2g}.")]
    split = [r for r in study.stability if r["verdict"] != r["simulated_verdict"]]
    if split:
        lines += ["", "Verdict of ρ and of the simulated perturbation differ in: " + "; ".join(
            f"{r['scenario']} κ = {r['strength']:g} {r['idle']} (ρ {_fmt(r['spectral_radius'])}"
            f" {r['verdict']}, simulated rate {_fmt(r['simulated_rate'])} "
            f"{r['simulated_verdict']})" for r in split) + "."]
    unconv = [(r["not_converged"], r["solves"]) for r in study.survival]
    if unconv:
        lines += ["", f"Plans not certified optimal (KKT residual above 1e-6; executed as "
                  f"found): {sum(a for a, _ in unconv)} of {sum(b for _, b in unconv)} "
                  "collisions of the random starts."]
    vs = verdicts(study)
    top, bottom = max(study.strengths), min(study.strengths)
    lines += ["", "### Verdicts", "",
              "Each scenario's trend from κ = 0 outwards, on each side: `rises`/`falls` when "
              f"the measure moves monotonically by more than the tolerance (totals "
              f"{TOTAL_CHANGE:.0%} relative, survival {SURVIVAL_CHANGE:.0%} absolute, ρ "
              f"{RADIUS_CHANGE:g}; steps against the direction within it), `flat` within it, "
              "`fails` when a rally failed before the measure exists (the scenario's own "
              "start for the totals and ρ), else `non-monotone`.", "",
              "| measure | idle | side | scenarios | by scenario |", "|---|---|---|---|---|"]
    for v in vs:
        if v["measure"] == "handedness":
            continue
        counts = ", ".join(f"{k} {n}" for k, n in v["counts"].items())
        detail = "; ".join(f"{k} {t}" for k, t in v["trends"].items())
        lines.append(f"| {v['measure']} | {v['idle']} | {v['sign']} | {counts} | {detail} |")
    lines += ["", f"| handedness | idle | index a at κ = 0 | at κ = {top:+g} | at κ = "
              f"{bottom:+g} |", "|---|---|---:|---|---|"]
    for v in vs:
        if v["measure"] != "handedness":
            continue
        lines.append(f"| {v['scenario']} | {v['idle']} | {_fmt(v['base'], '.3g')} | "
                     f"{v[f'at {top:+g}']} ({_fmt(v.get(f'index {top:+g}', math.nan), '.3g')})"
                     f" | {v[f'at {bottom:+g}']} "
                     f"({_fmt(v.get(f'index {bottom:+g}', math.nan), '.3g')}) |")
    lines.append("")
    if figure is not None:
        from ..figures.coupling_plots import (
            plot_coupling_handedness,
            plot_coupling_stability,
            plot_coupling_survival,
            plot_coupling_totals,
        )

        def title(name: str) -> str:
            return titles(name) if titles is not None else ""

        figure("coupling_totals.png", plot_coupling_totals(study, title("coupling_totals.png")))
        if study.survival:
            figure("coupling_survival.png",
                   plot_coupling_survival(study, title("coupling_survival.png")))
        figure("coupling_handedness.png",
               plot_coupling_handedness(study, title("coupling_handedness.png")))
        figure("coupling_stability.png",
               plot_coupling_stability(study, title("coupling_stability.png")))
    return lines, study
