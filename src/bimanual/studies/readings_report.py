"""The claims × readings part of ``bimanual reproduce`` (REPORT.md, ``readings.md``,
``claims.json``): the table of :func:`bimanual.studies.claims.claims_by_reading`, the claims
the model produces under no reading tried, and the ε_c tension
(:func:`bimanual.studies.claims.margin_tension`)."""

from __future__ import annotations

from collections.abc import Sequence

from .claims import DRIFT_THRESHOLD, Claim, ReadingTable

__all__ = ["readings_lines", "tension_lines", "claims_json"]


def readings_lines(table: ReadingTable) -> list[str]:
    """The section "Claims under every reading" (Markdown lines)."""
    sets = sorted({s for s, _ in table.columns})
    lines = ["## Claims under every reading of the paper", "",
             "Each claim measured as the paper states it (`bimanual.studies.claims`) under every "
             "reading of the `[reading]` table (`estimate` = clamped / signed / constrained, "
             "`idle_paddle` = coast / hold; docs/reading-notes.md, notes 3 and 6), for the "
             f"scenario set(s) {', '.join(sets)}. A cell gives the verdict on the set's own "
             "initial conditions (held / not held / undecided: undecided is a tie, e.g. both "
             f"hands at zero attention) and, in brackets, the share of {table.count} random "
             "initial conditions (ball position U(-0.5, 0.5) m, ball velocity U(-0.1, 0.1) "
             "m/step, paddles at rest at U(-0.5, 0.5) m, the same draws everywhere, seed "
             f"{table.seed}) for which it holds, {table.collisions} collisions each, the "
             f"paddles' range of motion limited to [-{table.workspace_limit:g}, "
             f"{table.workspace_limit:g}] m (`[workspace] limit`).", ""]
    lines += table.to_markdown()
    never = table.never_held()
    never_r = table.never_held_at_random()
    lines += ["", "**Claims the model does not produce under any reading tried** (held in no "
              "column on the scenario sets' own initial conditions): "
              + (", ".join(f"`{k}`" for k in never) if never else "none") + ".",
              "", "Held for none of the random initial conditions under any reading: "
              + (", ".join(f"`{k}`" for k in never_r) if never_r else "none") + " (the "
              "random starts run within the workspace: a rally that drifts out of it, as weak "
              "coordination does, fails there, and a claim that needs it to complete its "
              "collisions fails with it).", ""]
    return lines


def tension_lines(rows: Sequence[dict], label: str = "shipped (calibrated)",
                  heading: str = "## The ε_c tension") -> list[str]:
    """The section "The ε_c tension" (Markdown lines) from
    :func:`~bimanual.studies.claims.margin_tension` rows of the scenario set ``label``."""
    lines = [heading, "",
             "Strong coordination should not drift (|mean Δx_p of the last 10 collisions| < "
             f"{DRIFT_THRESHOLD * 1e3:g} mm) and, with the same coordination margin ε_c, the "
             "left hand should keep more attention than the right over collisions 11-40 "
             "(Fig. 7; against the symmetric case). One rally per setting from the "
             f"{label} initial conditions, every reading:", "",
             "| reading | ε_c (m) | strong drift (m) | no drift | left > right, 11-40 | "
             "L/R low, high (symmetric) |", "|---|---:|---:|---|---|---|"]
    def ratio(x: float) -> str:
        return "0/0" if x != x else f"{x:.3g}"  # NaN: both hands at zero attention

    for r in rows:
        rat, ended = r["ratios"], r["ended"]
        strong = ended.get("strong-coordination", "completed")
        drift = (f"{r['strong_drift']:.3g}" if strong == "completed" else f"(ended {strong})")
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
                tension: Sequence[dict] | None) -> dict:
    """``claims.json``: the report's claims (three verdicts), the claims × readings table and
    the ε_c tension."""
    return {"claims": [c.to_dict() for c in claims],
            "readings": None if table is None else table.to_dict(),
            "tension": list(tension or [])}
