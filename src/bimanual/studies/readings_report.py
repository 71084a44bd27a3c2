"""The claims under every reading of the paper (``bimanual reproduce``: REPORT.md,
``readings.md``, ``claims.json``): :func:`claims_by_reading` judges every claim of
:func:`bimanual.studies.claims.rally_claims` under every reading of the ``[reading]`` table,
on a scenario set's own and on further initial conditions; the claims the model produces
under no reading tried; and the ε_c tension (:func:`margin_tension`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from .._progress import Progress
from ..rally.simulator import RallyConfig, RallyResult, simulate_rallies
from .claims import (
    DRIFT_THRESHOLD,
    SYMMETRIC_CASE,
    TREND_COLLISIONS,
    WORKSPACE_LIMIT,
    Claim,
    drift,
    drift_by_hand,
    handedness_claim,
    initial_conditions_in,
    no_drift,
    rally_claims,
    with_initial_conditions,
)

__all__ = ["Reading", "READINGS", "with_reading", "ReadingCell", "ReadingTable",
           "claims_by_reading", "margin_tension", "readings_lines", "tension_lines",
           "claims_json"]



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
    initial conditions, its evidence, and the verdicts on the further sets."""

    verdict: str
    evidence: str
    general: tuple[str, ...]

    @property
    def held_elsewhere(self) -> int:
        return sum(v == "held" for v in self.general)


@dataclass(frozen=True)
class ReadingTable:
    """Claims x (scenario set, reading): the result of :func:`claims_by_reading`.

    ``columns`` are ``(set name, reading name)`` pairs, ``claims`` ``(key, text)`` pairs,
    ``cells[(set, reading, key)]`` a :class:`ReadingCell`."""

    columns: tuple[tuple[str, str], ...]
    claims: tuple[tuple[str, str], ...]
    cells: dict
    sets: int
    collisions: int
    workspace_limit: float
    seed: int

    def verdicts(self, key: str) -> list[str]:
        return [self.cells[(s, r, key)].verdict for s, r in self.columns]

    def never_held(self) -> list[str]:
        """Claims held under no reading of any set (on the sets' own initial conditions)."""
        return [k for k, _ in self.claims if "held" not in self.verdicts(k)]

    def never_held_anywhere(self) -> list[str]:
        """Claims held neither on the sets' own nor on any further initial conditions."""
        return [k for k in self.never_held()
                if all(self.cells[(s, r, k)].held_elsewhere == 0 for s, r in self.columns)]

    def to_dict(self) -> dict:
        return {"sets": self.sets, "collisions": self.collisions, "seed": self.seed,
                "workspace_limit": self.workspace_limit,
                "columns": [{"set": s, "reading": r} for s, r in self.columns],
                "claims": [{"key": k, "text": t, "cells": [
                    {"set": s, "reading": r, "verdict": self.cells[(s, r, k)].verdict,
                     "evidence": self.cells[(s, r, k)].evidence,
                     "further_sets": list(self.cells[(s, r, k)].general)}
                    for s, r in self.columns]} for k, t in self.claims]}

    def to_markdown(self) -> list[str]:
        """The table as Markdown lines: one row per claim, one column per (set, reading);
        each cell ``verdict (held on k of m further sets)``, the evidence below."""
        from .report_render import md_cell

        head = " | ".join(f"{s}: {r}" if len({c[0] for c in self.columns}) > 1 else r
                          for s, r in self.columns)
        lines = [f"| claim | {head} |", "|---|" + "---|" * len(self.columns)]
        for k, _t in self.claims:
            cells = [f"**{self.cells[(s, r, k)].verdict}** "
                     f"({self.cells[(s, r, k)].held_elsewhere}/{self.sets})"
                     for s, r in self.columns]
            lines.append(f"| `{k}` | " + " | ".join(cells) + " |")
        lines += ["", "The evidence behind each verdict (on the set's own initial conditions):",
                  ""]
        for k, t in self.claims:
            lines.append(f"- `{k}` ({md_cell(t)})")
            for s, r in self.columns:
                lines.append(f"  - {s}, {r}: {md_cell(self.cells[(s, r, k)].evidence)}")
        return lines


def claims_by_reading(scenario_sets, readings: Sequence[Reading] = READINGS, sets: int = 3,
                      seed: int = 7, collisions: int = TREND_COLLISIONS,
                      workspace_limit: float = WORKSPACE_LIMIT,
                      progress: Progress | None = None) -> ReadingTable:
    """Every claim of :func:`rally_claims` under every reading, for each scenario set, on
    the set's own initial conditions and on ``sets`` further sets drawn inside the workspace
    (:func:`initial_conditions_in`, the same for every set and reading); all rallies in one
    lockstep batch, each inside ``[-workspace_limit, workspace_limit]`` m.

    Parameters
    ----------
    scenario_sets : mapping or sequence of (name, configs)
        Named sets of the seven scenarios of Table II: one column group each.
    progress : callable, optional
        ``progress(done, total, stage)`` (:mod:`bimanual._progress`) of the one batch.
    """
    named = list(scenario_sets.items()) if hasattr(scenario_sets, "items") else list(
        scenario_sets)
    named = [(name, list(cfgs)) for name, cfgs in named]
    horizon = named[0][1][0].horizon
    states = initial_conditions_in(np.random.default_rng(seed), sets, workspace_limit, horizon)
    columns = [(name, reading.name) for name, _ in named for reading in readings]
    batch, keys = [], []
    for name, cfgs in named:
        for reading in readings:
            base = with_reading(cfgs, reading, workspace_limit)
            for j, st in enumerate([None, *states]):
                batch += base if st is None else [with_initial_conditions(c, st) for c in base]
                keys += [(name, reading.name, j)] * len(base)
    groups: dict[tuple, dict[str, RallyResult]] = {}
    for key, res in zip(keys, _simulate_unique(batch, collisions, progress), strict=True):
        groups.setdefault(key, {})[res.config.name] = res
    cells, text = {}, {}
    for name, reading_name in columns:
        claim_sets = [rally_claims(groups[(name, reading_name, j)]) for j in range(sets + 1)]
        for i, c in enumerate(claim_sets[0]):
            text.setdefault(c.key, c.text)
            cells[(name, reading_name, c.key)] = ReadingCell(
                c.verdict, c.evidence, tuple(cs[i].verdict for cs in claim_sets[1:]))
    return ReadingTable(tuple(columns), tuple(text.items()), cells, sets, collisions,
                        float(workspace_limit), seed)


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


def margin_tension(configs: Sequence[RallyConfig],
                   margins: Sequence[float] = (0.005, 0.01, 0.02, 0.03, 0.05),
                   readings: Sequence[Reading] = READINGS,
                   collisions: int = TREND_COLLISIONS) -> list[dict]:
    """The ε_c tension: for each reading and coordination margin ``ε_c``, whether strong
    coordination drifts (:func:`drift_by_hand`) and the handedness claim over collisions
    11–40 (low and high asymmetry against the symmetric case), all with that ``ε_c``."""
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
            d = drift_by_hand(r[SYMMETRIC_CASE])
            hand = handedness_claim(r, 11, 40)
            rows.append({"reading": reading.name, "margin": float(m),
                         "strong_drift": drift(r[SYMMETRIC_CASE]),
                         "strong_drift_rate": d["left"]["rate"],
                         "no_drift": bool(no_drift(r[SYMMETRIC_CASE])
                                          and r[SYMMETRIC_CASE].ended == "completed"),
                         "handedness": hand.verdict,
                         "ratios": {k: float(v) for k, v in hand.numbers["ratios"].items()},
                         "symmetric_ratio": float(hand.numbers["symmetric_ratio"]),
                         "ended": {n: r[n].ended for n in names}})
    return rows




def readings_lines(table: ReadingTable) -> list[str]:
    """The section "Claims under every reading" (Markdown lines)."""
    sets = sorted({s for s, _ in table.columns})
    lines = ["## Claims under every reading of the paper", "",
             "Each claim measured as the paper states it (`bimanual.studies.claims`) under every "
             "reading of the `[reading]` table (`estimate` = clamped / signed / constrained, "
             "`idle_paddle` = coast / hold; docs/reading-notes.md, notes 3 and 6), for the "
             f"scenario set(s) {', '.join(sets)}, {table.collisions} collisions inside the "
             f"workspace [-{table.workspace_limit:g}, {table.workspace_limit:g}] m. A cell "
             "gives the verdict on the set's own initial conditions (held / not held / "
             "undecided: undecided is a tie, e.g. both hands at zero attention) and, in "
             f"brackets, on how many of {table.sets} further sets of initial conditions drawn "
             f"inside the workspace (seed {table.seed}, the same for every set and reading) "
             "it holds.", ""]
    lines += table.to_markdown()
    never = table.never_held()
    never_any = table.never_held_anywhere()
    lines += ["", "**Claims the model does not produce under any reading tried** (held in no "
              "column on the scenario sets' own initial conditions): "
              + (", ".join(f"`{k}`" for k in never) if never else "none") + ".",
              "", "Held on none of the further initial conditions either: "
              + (", ".join(f"`{k}`" for k in never_any) if never_any else "none") + ".", ""]
    return lines


def tension_lines(rows: Sequence[dict], label: str = "shipped (calibrated)",
                  heading: str = "## The ε_c tension") -> list[str]:
    """The section "The ε_c tension" (Markdown lines) from
    :func:`~bimanual.studies.readings_report.margin_tension` rows of the scenario set ``label``."""
    lines = [heading, "",
             "Strong coordination should not drift (neither hand's |Δx_p| above "
             f"{DRIFT_THRESHOLD * 1e3:g} mm without decaying, as the claims judge it) and, "
             "with the same coordination margin ε_c, the "
             "left hand should keep more attention than the right over collisions 11-40 "
             "(Fig. 7; against the symmetric case). One rally per setting from the "
             f"{label} initial conditions, every reading:", "",
             "| reading | ε_c (m) | strong drift (m), rate | no drift | left > right, 11-40 | "
             "L/R low, high (symmetric) |", "|---|---:|---:|---|---|---|"]
    def ratio(x: float) -> str:
        return "0/0" if x != x else f"{x:.3g}"  # NaN: both hands at zero attention

    for r in rows:
        rat, ended = r["ratios"], r["ended"]
        strong = ended.get("strong-coordination", "completed")
        drift = (f"{r['strong_drift']:.3g}, {r['strong_drift_rate']:.4g}"
                 if strong == "completed" else f"(ended {strong})")
        failed = [f"{k} ended {v}" for k, v in ended.items()
                  if v != "completed" and k != "strong-coordination"]
        lines.append(f"| {r['reading']} | {r['margin']:g} | {drift} | "
                     f"{'yes' if r['no_drift'] else 'no'} | {r['handedness']}"
                     + (f" ({'; '.join(failed)})" if failed else "") + " | "
                     f"{ratio(rat['low-asymmetry'])}, {ratio(rat['high-asymmetry'])} "
                     f"({ratio(r['symmetric_ratio'])}) |")
    both = [r for r in rows if r["no_drift"] and r["handedness"] == "held"]
    lines += ["", ("No reading and no ε_c tried gives both." if not both else
                   "Both hold for: " + ", ".join(f"{r['reading']} at ε_c = {r['margin']:g}"
                                                  for r in both) + "."), ""]
    return lines


def claims_json(claims: Sequence[Claim], table: ReadingTable | None,
                tension: Sequence[dict] | None,
                general: Mapping[str, Sequence[str]] | None = None) -> dict:
    """``claims.json``: the report's claims (three verdicts, and their verdicts on the
    further sets of initial conditions), the claims × readings table and the ε_c
    tension."""
    general = general or {}
    return {"claims": [{**c.to_dict(), "further_sets": list(general.get(c.key, ()))}
                       for c in claims],
            "readings": None if table is None else table.to_dict(),
            "tension": list(tension or [])}
