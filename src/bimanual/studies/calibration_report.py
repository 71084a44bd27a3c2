r"""The calibration's part of the report (``bimanual reproduce``) and of
``docs/calibration.md``: every table computed now from the fits kept in the package.

The fits themselves (their parameters) are the output of ``bimanual calibrate --study``
(:mod:`bimanual.studies.calibration_study`), kept as ``bimanual/studies/data/calibrated/
study.json`` and ``profiles.json``; an optimisation of hours is not rerun when the report is
built. Everything *derived* from the parameters is: Table II of every fit (its rallies re-run
through the simulator), its feasibility in the workspace, its claims, §V-B, the profiles'
objectives, hit 1's shares.

* :func:`fit_table` — the fits at ``L = 1`` m with Table II, §V-B, the claims held and the
  score that chose the shipped fit.
* :func:`tradeoff_rows` — the best Table II error per reading and workspace half-width.
* :func:`identifiability_tables` — the seeds' spread and the profiles' verdicts.
* :func:`hit_share_lines` — hit 1's share of every number of the shipped fit, beside the fit
  with the ``hits`` objective.
* :func:`report_section` — all of it as Markdown lines and two figures.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from importlib import resources
from typing import Any

import numpy as np

from . import calibrate as cal
from . import calibration_study as cs

__all__ = ["study", "profiles_record", "shipped_profiles", "shipped_folder", "fit_table", "tradeoff_rows",
           "smallest_width", "tradeoff_lines", "identifiability_tables", "reading_identifiability",
           "claim_costs", "claim_demonstration", "beyond_bound_lines", "hit_share_lines",
           "report_section"]


def study() -> list[dict]:
    """The study's fits kept in the package
    (:func:`bimanual.studies.calibration_setup.study_records`)."""
    return cal.study_records()


def profiles_record() -> dict | None:
    """``profiles.json`` kept in the package (the refitted profiles), or ``None``."""
    f = resources.files("bimanual.studies.data").joinpath("calibrated", "profiles.json")
    return json.loads(f.read_text(encoding="utf-8")) if f.is_file() else None


def shipped_profiles(shipped: str, prof: Mapping[str, Any] | None = None
                     ) -> Mapping[str, Any] | None:
    """The refitted profiles (``prof``, else :func:`profiles_record`) when they are the
    shipped fit's, else ``None``: profiles of another fit say nothing about this one."""
    prof = profiles_record() if prof is None else prof
    return prof if prof is not None and prof.get("base_folder") == shipped else None


def shipped_folder() -> str:
    """The study folder of the shipped fit (``calibration.json``'s ``folder``)."""
    return str(cal.calibrated_record().get("folder", ""))


def _pct(x: float) -> str:
    return f"{x:+.1%}" if math.isfinite(x) else "–"


def fit_table(judged: Sequence[Mapping[str, Any]], shipped: str) -> list[str]:
    """The fits at ``L = 1`` m (Markdown), best score first, the shipped one marked."""
    rows = sorted((j for j in judged if j["limit"] == cal.WORKSPACE and "score" in j),
                  key=lambda j: (not j["feasible"], j["score"]))
    chosen = cs.choose(judged)
    lines = ["| fit | reading | objective | seed | Table II mean abs ln | feasible | §V-B "
             "(Easy, Hard, Hard 1-D) | Fig. 5 shape | claims held | score |",
             "|---|---|---|---:|---:|---|---|---|---:|---:|"]
    for j in rows:
        s = j["single"]["relative_error"]
        mark = (" **shipped**" if j["folder"] == shipped else "") + (
            " (rule's choice)" if chosen is not None and j["folder"] == chosen["folder"]
            else "")
        lines.append(f"| `{j['folder']}`{mark} | {j['reading']} | {j['objective']} | "
                     f"{j['seed']} | {j['mean_abs_ln_error']:.3f} | "
                     f"{'yes' if j['feasible'] else 'no'} | {_pct(s['easy'])}, "
                     f"{_pct(s['hard'])}, {_pct(s['hard_1d'])} | "
                     f"{'yes' if j['single']['shape_met'] else 'no'} | {j['held']} of 11 | "
                     f"{j['score']:.3f} |")
    return lines


def tradeoff_rows(judged: Sequence[Mapping[str, Any]]) -> list[dict]:
    """Per reading and width, the best plain (``table`` objective) fit at the study's budget:
    its recomputed mean |ln| and feasibility."""
    best: dict[tuple[str, float], Mapping[str, Any]] = {}
    for j in judged:  # the study's budget only: refined fits would bend the curve at 1 m
        if j["objective"] != "table" or j["role"] == "refined":
            continue
        key = (j["reading"], float(j["limit"]))
        cur = best.get(key)
        if cur is None or (j["feasible"], -j["mean_abs_ln_error"]) > (
                cur["feasible"], -cur["mean_abs_ln_error"]):
            best[key] = j
    rows = [{"reading": k[0], "limit": k[1], "mean_abs_ln_error": v["mean_abs_ln_error"],
             "feasible": v["feasible"], "folder": v["folder"]}
            for k, v in sorted(best.items(), key=lambda kv: (
                cs.STUDY_READINGS.index(kv[0][0]) if kv[0][0] in cs.STUDY_READINGS else 99,
                kv[0][1]))]
    # a fit found for a smaller workspace is inside a larger one's bounds and its rallies,
    # which stay inside the smaller workspace, are the same there: the best known feasible
    # point at L is the best over the fits for every L' <= L (the envelope)
    for r in rows:
        ok = [q["mean_abs_ln_error"] for q in rows if q["reading"] == r["reading"]
              and q["limit"] <= r["limit"] and q["feasible"]]
        r["envelope"] = min(ok) if ok else math.nan
    return rows


def smallest_width(rows: Sequence[Mapping[str, Any]], reading: str, target: float
                   ) -> float | None:
    """The smallest workspace half-width at which a feasible fit of ``reading`` reaches
    ``target``, or ``None``."""
    ok = [r["limit"] for r in rows if r["reading"] == reading and r["feasible"]
          and r["mean_abs_ln_error"] <= target]
    return min(ok) if ok else None


def tradeoff_lines(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The trade-off as a Markdown table: best mean |ln| per reading and width, and the
    smallest width reaching each target."""
    widths = sorted({r["limit"] for r in rows})
    readings = list(dict.fromkeys(r["reading"] for r in rows))
    lines = ["| reading | " + " | ".join(f"L = {w:g} m" for w in widths)
             + " | smallest L for 0.25 | for 0.15 |",
             "|---|" + "---:|" * len(widths) + "---:|---:|"]
    def show(r: Mapping[str, Any]) -> str:
        if not r["feasible"]:
            return f"{r['mean_abs_ln_error']:.3f} (infeasible)"
        env = r["envelope"]
        return (f"{r['mean_abs_ln_error']:.3f}" if env >= r["mean_abs_ln_error"] - 1e-12
                else f"{r['mean_abs_ln_error']:.3f} ({env:.3f})")

    for name in readings:
        cell = {r["limit"]: r for r in rows if r["reading"] == name}
        vals = [show(cell[w]) if w in cell else "–" for w in widths]
        a, b = smallest_width(rows, name, cal.TARGET_TABLE), smallest_width(
            rows, name, cal.TARGET_TABLE_STRICT)
        lines.append(f"| {name} | " + " | ".join(vals) + f" | "
                     f"{'none' if a is None else f'{a:g} m'} | "
                     f"{'none' if b is None else f'{b:g} m'} |")
    return lines


def _share(x: float) -> str:
    """A share as a percentage; "–" where undefined (one seed has no spread)."""
    return "–" if math.isnan(x) else f"{x:.0%}"


def _mirrored(spread: Mapping[str, dict]) -> int:
    """How many seeds' fits :func:`~bimanual.studies.calibration_study.seed_spread` took as
    their mirror image."""
    return max((v.get("mirrored", 0) for v in spread.values()), default=0)


def identifiability_tables(judged: Sequence[Mapping[str, Any]], prof: Mapping[str, Any] | None
                           ) -> tuple[list[str], dict]:
    """The seeds per reading (objective range), the spread of the profiled reading's
    parameters over its seeds and the verdict of every parameter
    (:func:`bimanual.studies.calibration_study.identifiability`, the profiles' objectives
    recomputed now). Returns the Markdown lines and the recomputed refitted profiles (for the
    figure)."""
    by_reading: dict[str, list] = {}
    for j in judged:  # the seeds at the study's budget (refined fits are not seeds)
        if j["limit"] == cal.WORKSPACE and j["objective"] == "table" and j["role"] != "refined":
            by_reading.setdefault(j["reading"], []).append(j)
    lines = ["Seeds per reading at L = 1 m (plain objective; Table II's mean abs ln "
             "recomputed now):", "",
             "| reading | seeds | best | worst | feasible |", "|---|---:|---:|---:|---:|"]
    for name, js in by_reading.items():
        f = [j["mean_abs_ln_error"] for j in js]
        lines.append(f"| {name} | {len(js)} | {min(f):.3f} | {max(f):.3f} | "
                     f"{sum(j['feasible'] for j in js)} |")
    refitted: dict = {}
    if prof is None:
        return lines + ["", "No profiles are kept in the package."], refitted
    reading = cal.Reading.from_dict(prof["reading"])
    limit = float(prof["limit"])
    names = list(prof["profiles"])
    allvals = [q["values"] for n in names for q in prof["profiles"][n]]
    objs = cs.evaluate_records(allvals, reading, limit, prof["objective"]).tolist()
    k = 0
    now = {}
    for n in names:
        m = len(prof["profiles"][n])
        now[n] = objs[k:k + m]
        refitted[n] = {"values": [q["value"] for q in prof["profiles"][n]],
                       "objective": now[n]}
        k += m
    seeds = [j["record"] for j in by_reading.get(reading.name, [])]
    spread = cs.seed_spread(seeds)
    table = cs.identifiability(prof, spread, now)
    base, shipped = prof.get("base_folder", ""), shipped_folder()
    other = (f" (not the shipped fit `{shipped}`, whose own profiles have not been run)"
             if shipped and base != shipped else "")
    lines += ["", f"Which parameters Table II determines: reading {reading.name}, "
              f"L = {limit:g} m, profiled at the fit `{base}`{other} with the "
              f"others refitted ({prof['points']} values across the bounds plus the fit's "
              f"own, differential evolution {prof['budget']['generations']} generations × "
              f"population {prof['budget']['popsize']} from the fit; objectives recomputed "
              f"now) and the spread over the {len(seeds)} seeds (as a share of the search "
              "range, each fit taken on the best fit's side of its mirror image x -> -x, "
              f"which has the same Table II: {_mirrored(spread)} of them mirrored; 'good' = "
              "seeds within "
              f"{cs.PROFILE_RISE:g} of the best):", "",
              "| parameter | best | range within +0.05 of the best | spread over seeds (all, "
              "good) | Table II |", "|---|---:|---|---|---|"]
    for r in table:
        lo, hi = r["range_within_rise"]
        lines.append(f"| `{r['parameter']}` | {r['best']:.4g} {r['unit']} | {lo:.4g} … "
                     f"{hi:.4g} | {_share(r['seed_spread'])}, {_share(r['seed_spread_good'])} | "
                     f"{r['verdict']} |")
    return lines, refitted


def reading_identifiability(judged: Sequence[Mapping[str, Any]], points: int = 9
                            ) -> list[str]:
    """Every reading at ``L = 1`` m: per parameter, the spread of its seeds' fits within
    :data:`bimanual.studies.calibration_study.PROFILE_RISE` of the best (share of the
    search range) and the share of the range where the profile *with the others fixed* at
    the best fit stays within the same rise (computed now). Small numbers on both: Table II
    pins the parameter down; large ones: it does not."""
    by_reading: dict[str, list] = {}
    for j in judged:
        if j["limit"] == cal.WORKSPACE and j["objective"] == "table" and j["role"] != "refined":
            by_reading.setdefault(j["reading"], []).append(j)
    names: list[str] = []
    cells: dict[tuple[str, str], str] = {}
    for reading, js in by_reading.items():
        best = min(js, key=lambda j: j["mean_abs_ln_error"])
        spread = cs.seed_spread([j["record"] for j in js])
        prof = cs.fixed_profiles(best["record"], points=points)
        for name, data in prof.items():
            if name not in names:
                names.append(name)
            f = np.asarray(data["objective"])
            share = float(np.mean(f <= f.min() + cs.PROFILE_RISE))
            cells[(name, reading)] = (f"{_share(spread[name]['spread_good'])} / {share:.0%}"
                                      if name in spread else f"– / {share:.0%}")
    readings = list(by_reading)
    lines = ["Per reading at L = 1 m: the spread of the good seeds (within "
             f"{cs.PROFILE_RISE:g} of the best; each fit on the best fit's side of its mirror "
             "image) and the share of the range where the profile "
             "with the others fixed stays within the same rise, both as shares of the "
             "parameter's search range (computed now):", "",
             "| parameter | " + " | ".join(readings) + " |",
             "|---|" + "---:|" * len(readings)]
    for name in names:
        lines.append(f"| `{name}` | " + " | ".join(cells.get((name, r), "–")
                                                   for r in readings) + " |")
    return lines


def _held_by(rows: Sequence[Mapping[str, Any]], key: str
             ) -> tuple[int, Mapping[str, Any] | None]:
    """How many of ``rows`` hold the claim ``key``, and the one with the lowest Table II."""
    held = [r for r in rows if r["claims"].get(key) == "held"]
    return len(held), min(held, key=lambda r: r["mean_abs_ln_error"], default=None)


def claim_costs(judged: Sequence[Mapping[str, Any]]) -> list[str]:
    """For every rally claim: how many of the study's feasible fits at ``L = 1`` m hold it
    and the lowest Table II error among them (Markdown) — the price of the claim in numbers,
    measured over every fit the study made (the claims-objective fits among them)."""
    from .claims import RALLY_CLAIMS

    fits = [j for j in judged if j["limit"] == cal.WORKSPACE and j["feasible"]
            and "claims" in j]
    best_any = min((j["mean_abs_ln_error"] for j in fits), default=math.nan)
    lines = [f"Over the {len(fits)} feasible fits at L = 1 m (the best of them: Table II "
             f"{best_any:.3f}), for each rally claim of §V-C the fits that hold it and the "
             "lowest Table II error among them:", "",
             "| claim | fits that hold it | lowest Table II among them | that fit |",
             "|---|---:|---:|---|"]
    for key in RALLY_CLAIMS:
        n, b = _held_by(fits, key)
        if b is not None:
            lines.append(f"| `{key}` | {n} | {b['mean_abs_ln_error']:.3f} | "
                         f"`{b['folder']}` |")
        else:
            lines.append(f"| `{key}` | 0 | – | – |")
    return lines


def claim_demonstration(judged: Sequence[Mapping[str, Any]], points: Sequence[Mapping[str, Any]],
                        shipped: str) -> list[str]:
    """For every rally claim of §V-C, whether anything in the physical regime (``L = 1`` m)
    holds it together with Table II ≤ :data:`bimanual.studies.calibration_setup.TARGET_TABLE`
    (Markdown): its verdict on the shipped fit, the study's feasible fits that hold it, and
    the feasible points of the shipped fit's profiles (``points``,
    :func:`bimanual.studies.calibration_study.claim_profiles`) that hold it, each with the
    lowest Table II error among them."""
    from .claims import RALLY_CLAIMS

    fits = [j for j in judged if j["limit"] == cal.WORKSPACE and j["feasible"]
            and "claims" in j]
    pts = [p for p in points if p["feasible"]]
    me = next((j for j in fits if j["folder"] == shipped), None)
    target = cal.TARGET_TABLE

    floor = min([r["mean_abs_ln_error"] for r in (*fits, *pts)], default=math.nan)
    lines = [f"The lowest Table II error of the {len(fits)} feasible fits and the {len(pts)} "
             f"feasible profile points at L = {cal.WORKSPACE:g} m is {floor:.3f}"
             + (f", above {target:g}: none of them holds any claim together with Table II "
                f"≤ {target:g}." if floor > target else "."), "",
             f"| claim | shipped fit | fits holding it (of {len(fits)}): lowest Table II | "
             f"profile points holding it (of {len(pts)}): lowest Table II, where | held with "
             f"Table II ≤ {target:g} |", "|---|---|---|---|---|"]
    for key in RALLY_CLAIMS:
        (nf, f), (np_, p) = _held_by(fits, key), _held_by(pts, key)
        where = (f"{p['mean_abs_ln_error']:.3f}, `{p['parameter']}` = {p['value']:.3g} "
                 f"({p['kind']})" if p else "–")
        best = min((r["mean_abs_ln_error"] for r in (f, p) if r), default=math.inf)
        in_fits = f"{nf}: {f['mean_abs_ln_error']:.3f}" if f else "0: –"
        lines.append(f"| `{key}` | {me['claims'][key] if me else '–'} | {in_fits} | "
                     f"{np_}: {where} | "
                     + ("yes" if best <= target else
                        f"not among these {len(fits) + len(pts)}") + " |")
    return lines


def beyond_bound_lines(records: Sequence[Mapping[str, Any]], shipped: str) -> list[str]:
    """For every fit of the study with a parameter at the end of a search range, the fit's
    Table II error with that parameter moved past the range's end and the others fixed
    (:func:`bimanual.studies.calibration_study.beyond_bounds`, computed now; Markdown): what
    widening that range could buy, beside the shipped fit's objective."""
    rows = [(r, b) for r in records for b in cs.beyond_bounds(r)]
    if not rows:
        return ["No fit of the study has a parameter at the end of a search range."]
    steps = ", ".join(f"{t:.0%}" for t in cs.BEYOND_STEPS)

    def cell(x: float) -> str:
        return f"{x:.3f}" if x < cal.INFEASIBLE else "infeasible"

    lines = [f"| fit | its objective | parameter (bound) | value: Table II at the fit | "
             f"past the bound by {steps} of its search range | lowest of the row |",
             "|---|---|---|---:|---|---:|"]
    lowest = math.inf
    for r, b in rows:
        f = b["objective"]
        past = ", ".join(f"{v:.3g}: {cell(x)}" for v, x in zip(b["values"][1:], f[1:],
                                                                strict=True))
        lowest = min(lowest, *f[1:])
        lines.append(f"| `{r['folder']}` | {r['settings']['objective']} | `{b['parameter']}` "
                     f"({b['side']}) | {b['fitted']:.3g}: {cell(f[0])} | {past} | "
                     f"{cell(min(f))} |")
    ship = next((r for r in records if r["folder"] == shipped), None)
    lines += ["", "Past a search range's end the lowest Table II error is "
              + (f"{lowest:.3f}" if lowest < cal.INFEASIBLE else "infeasible everywhere")
              + (f"; the shipped fit's is {ship['table_ii']['mean_abs_ln_error']:.3f}."
                 if ship else ".")]
    return lines


def hit_share_lines(judged: Sequence[Mapping[str, Any]], shipped: str) -> list[str]:
    """Hit 1's share of every Table II number of the shipped fit (flagged above
    :data:`bimanual.studies.calibration_setup.HIT_SHARE`), beside the fit of the same reading with
    the ``hits`` objective."""
    base = next((j for j in judged if j["folder"] == shipped), None)
    if base is None:
        return ["The shipped fit is not among the study's fits."]
    hits = next((j for j in judged if j["reading"] == base["reading"]
                 and j["objective"] == "hits" and j["limit"] == base["limit"]), None)
    head = (f"| scenario | quantity | paper | shipped (`{shipped}`) | hit 1's share |"
            + (f" hits objective (`{hits['folder']}`) | hit 1's share |" if hits else ""))
    lines = [head, "|---|---|---:|---:|---:|" + ("---:|---:|" if hits else "")]
    flagged = 0
    for i, row in enumerate(base["table"]):
        share = row["hit_1_share"]
        flag = " **> 80 %**" if share > cal.HIT_SHARE else ""
        flagged += bool(flag)
        line = (f"| {row['scenario']} | {row['quantity']} | {row['paper']:g} | "
                f"{row['ours']:.4g} | {share:.1%}{flag} |")
        if hits:
            h = hits["table"][i]
            line += (f" {h['ours']:.4g} | {h['hit_1_share']:.1%}"
                     + (" **> 80 %**" if h["hit_1_share"] > cal.HIT_SHARE else "") + " |")
        lines.append(line)
    lines.append(f"| mean abs ln | | | {base['mean_abs_ln_error']:.3f} | {flagged} of 14 "
                 "flagged |" + (f" {hits['mean_abs_ln_error']:.3f} | "
                               f"{sum(h['hit_1_share'] > cal.HIT_SHARE for h in hits['table'])}"
                               " of 14 flagged |" if hits else ""))
    return lines


def report_section(figure: Callable[[str, Any], None] | None = None,
                   title: Callable[[str], str] = lambda f: "") -> tuple[list[str], dict]:
    """The calibration's sections of the report: Markdown lines and the data behind them;
    ``figure(file, fig)`` saves ``tradeoff.png`` and ``profiles.png`` when given."""
    records = study()
    if not records:
        return (["## Calibration", "", "No calibration study is kept in the package."], {})
    judged = cs.judge_fits(records)
    shipped = shipped_folder()
    rec = cal.calibrated_record()
    chosen = cs.choose(judged)
    lines = ["## The shipped fit and why", "",
             f"The shipped scenarios are the fit `{shipped}` (reading "
             f"{rec['reading']['name']}, workspace [-{rec['settings']['limit']:g}, "
             f"{rec['settings']['limit']:g}] m, objective {rec['settings']['objective']}, "
             f"seed {rec['seed']}; `bimanual calibrate --study`, `docs/calibration.md`). The "
             "rule that chose it: among the feasible fits at L = 1 m whose §V-B meets 2 % "
             "with Fig. 5's shape, the lowest score = Table II's mean abs ln + "
             f"{cal.CLAIM_WEIGHT:g} per rally claim of §V-C not held (claims over "
             "200 collisions). Every number below is recomputed now from the fits' "
             "parameters: "
             + ("the rule's choice is the shipped fit." if chosen is not None
                and chosen["folder"] == shipped else
                f"**the rule now chooses `{chosen['folder'] if chosen else 'none'}`, not the "
                "shipped fit**."), ""]
    lines += fit_table(judged, shipped) + [""]
    lines += claim_costs(judged) + [""]
    lines += ["Whether a claim not held can be had with Table II ≤ "
              f"{cal.TARGET_TABLE:g}: the fits above and the points along every parameter of "
              "the shipped fit (`calibration_study.claim_profiles`: each across its search "
              "range and past the ends that are only a search range's, the others fixed; "
              "the refitted profiles), judged now:", ""]
    prof = profiles_record()
    points = cs.claim_profiles(rec, shipped_profiles(shipped, prof))
    lines += claim_demonstration(judged, points, shipped) + [""]
    rows = tradeoff_rows(judged)
    lines += ["## Table II against the workspace", "",
              "The best Table II error (mean abs ln over the 14 numbers, recomputed now) of "
              "each reading's plain fit at each workspace half-width L (0.65 m is half the "
              "paddles' 1.3 m separation); the initial state's bounds and the rallies' reach "
              "scale with L (`bimanual.studies.calibrate.rally_parameters`). In brackets, "
              "where lower, the best fit found for any smaller workspace: it is feasible at L "
              "too (inside the bounds, its rallies unchanged), so a value above it is the "
              "optimiser's shortfall at that width, not the model's. Fig. `tradeoff.png` draws "
              "the fits as markers and that envelope as the line.", ""]
    lines += tradeoff_lines(rows) + [""]
    id_lines, refitted = identifiability_tables(judged, prof)
    lines += ["## Identifiability", ""] + id_lines + [""]
    lines += reading_identifiability(judged) + [""]
    lines += ["## Hit 1's share of Table II", "",
              "The share of each Table II number that comes from the first hit (flagged above "
              f"{cal.HIT_SHARE:.0%}: the number is then the cost of the first hit rather than "
              "of the rally), for the shipped fit and for the fit of the same reading whose "
              "objective also asks hits 2-12 for 20 % of every number:", ""]
    lines += hit_share_lines(judged, shipped) + [""]
    if figure is not None:
        from ..figures.calibration_plots import plot_profiles, plot_tradeoff

        figure("tradeoff.png", plot_tradeoff(rows, title=title("tradeoff.png")))
        if prof is not None:
            base = next((j for j in judged if j["folder"] == prof.get("base_folder")), None)
            fixed = cs.fixed_profiles(base["record"]) if base else {}
            params = cal.rally_parameters(cal.Reading.from_dict(prof["reading"]),
                                          float(prof["limit"]))
            figure("profiles.png", plot_profiles(
                refitted, fixed, prof["base_values"], {p.name: p.log for p in params},
                title=title("profiles.png")))
    data = {"shipped": shipped, "chosen": chosen["folder"] if chosen else None,
            "fits": [{k: v for k, v in j.items() if k not in ("record", "table")}
                     for j in judged], "claim_profiles": points, "tradeoff": rows}
    return lines, data
