"""``bimanual reproduce``: every result of the paper, written into one directory as it goes.

Order of work (each file is written as soon as its data exist, so an interruption keeps
everything finished so far): the seven rallies and their raw data, Table II, the §V-B single
collision results, the figures, the claims on the trends of long rallies, the robustness
study, the claims on further initial conditions ("how general"), the premise checks, the
calibration study's tables (recomputed from the fits kept in the package), the coupling study
(beyond the paper, :mod:`.coupling`), the report, the animations last.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .._progress import Progress, span, tell
from .._safeio import OutputFolder
from ..attention.solver import compile_now, compiled_ready
from ..rally.scenarios import PAPER_ORDER, shipped_scenarios
from ..rally.simulator import RallyResult, simulate_rallies
from .claims import (
    TREND_COLLISIONS,
    WIDER_SPREADS,
    WORKSPACE_LIMIT,
    Claim,
    coordination_sensitivity,
    generality,
    rally_claims,
    robustness_claim,
    robustness_study,
)
from .readings_report import claims_by_reading, margin_tension

__all__ = ["PAPER_TABLE_II", "reproduce", "single_collision_claims", "ReproduceSummary",
           "check_out", "planned_files", "MANIFEST", "FURTHER_SETS"]

#: Further sets of initial conditions drawn inside the workspace for the "how general"
#: column (:func:`bimanual.studies.claims.generality`, seed :data:`GENERALITY_SEED`)
FURTHER_SETS = 3
GENERALITY_SEED = 7

#: The record of what ``reproduce`` wrote into its folder (relative path -> SHA-256): a file
#: that is not in it, or whose content changed since, is never overwritten without ``force``.
MANIFEST = ".bimanual-reproduce.json"

#: Table II of the paper: sums over 12 collisions (attention q_p^T q_p, control r u^T u).
PAPER_TABLE_II = {
    "no-coordination": (5225, 878), "weak-coordination": (718, 39),
    "strong-coordination": (515, 35), "low-asymmetry": (450, 14),
    "high-asymmetry": (682, 39), "low-centering": (1191, 32), "high-centering": (1557, 43),
}


@dataclass(frozen=True)
class ReproduceSummary:
    out: Path
    claims: tuple[Claim, ...]
    files: tuple[str, ...]
    seconds: float


#: the coupling study's files (:mod:`.coupling`; ``coupling_survival.png`` only with the
#: random-start studies)
COUPLING_FILES = ("coupling.md", "coupling.json", "coupling_totals.png",
                  "coupling_handedness.png", "coupling_stability.png")


def planned_files(animations: bool = True, robustness_count: int = 1000,
                  coupling: bool = True, juggling: bool = True) -> list[str]:
    """Relative paths :func:`reproduce` writes (before running, for :func:`check_out`)."""
    files = [f"data/{n}.{ext}" for n in PAPER_ORDER for ext in ("json", "csv")]
    files += ["table2.md", "table2.csv", "single_collision.json", "fig4_feasible_region.png",
              "fig5_attention.png", "fig6_rallies.png", "fig7_handedness.png",
              "fig8_centering.png", "sensitivity.md", "handedness_centering.png",
              "handedness_centering.csv", "estimate_quality.md", "estimate_quality.png",
              "exact_totals.png", "stability.png", "stability.json", "premises.md",
              "calibration.md", "calibration.json", "tradeoff.png", "profiles.png",
              "readings.md", "REPORT.md", "report.html", "claims.json"]
    if robustness_count > 0:
        files += ["robustness.md"]
    if coupling:
        files += list(COUPLING_FILES) + (["coupling_survival.png"] if robustness_count > 0
                                         else [])
    if juggling:
        files += ["juggling.md", "juggling.json", "juggling_division.png"]
    if animations:
        files += [f"animations/{n}.gif" for n in PAPER_ORDER]
    return files


def check_out(out: str | Path, animations: bool = True, robustness_count: int = 1000,
              force: bool = False, coupling: bool = True,
              juggling: bool = True) -> Path:
    """Check, before any work, that ``reproduce`` may write its files into ``out``.

    Raises
    ------
    OutputError
        One line: ``out`` cannot be a folder (a file, under a file, not writable; the
        file-system root, the home folder, a system folder or a repository), a folder it
        would write into is not writable or is a symbolic link, or a file that reproduce
        would write exists and was not written by it (or changed since, or is a symbolic
        link or read-only) and ``force`` is false.
    """
    return _Out(out, force, animations, robustness_count, coupling, juggling).root


class _Out(OutputFolder):
    """The output folder (:class:`bimanual._safeio.OutputFolder`, record :data:`MANIFEST`):
    every file written atomically, never through a link, and recorded."""

    def __init__(self, root: str | Path, force: bool, animations: bool = True,
                 robustness_count: int = 1000, coupling: bool = True,
                 juggling: bool = True) -> None:
        super().__init__(root, "reproduce", force=force)
        self.check(planned_files(animations, robustness_count, coupling, juggling))

    def __truediv__(self, rel: str) -> Path:  # reading back what was written
        return self.root / rel

    def text(self, rel: str, text: str) -> None:
        self.write_text(rel, text)

    def rows(self, rel: str, rows: list[list]) -> None:
        with self.writing(rel) as tmp, tmp.open("w", newline="") as fh:
            csv.writer(fh).writerows(rows)

    def figure(self, rel: str, fig) -> None:
        from ..figures.plotting import save_figure

        with self.writing(rel) as tmp:
            save_figure(fig, tmp)


def _json(obj) -> str:
    def fix(o):
        if isinstance(o, float) and not np.isfinite(o):
            return None
        if isinstance(o, dict):
            return {k: fix(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [fix(v) for v in o]
        return o
    return json.dumps(fix(obj), indent=1, allow_nan=False)


def _write_raw(out: _Out, res: RallyResult) -> list[str]:
    name = res.config.name
    jrel, crel = f"data/{name}.json", f"data/{name}.csv"
    out.text(jrel, _json(res.to_dict()))
    keys = ["index", "side", "status", "attention_cost", "velocity_attention",
            "estimated_next_attention", "control_cost", "error", "paddle_movement",
            "ball_position", "ball_velocity_in", "ball_velocity_out", "paddle_velocity",
            "iterations"]
    rows = [keys + [f"q_p[{t}]" for t in range(2, res.config.horizon + 1)]]
    rows += [[getattr(c, k) for k in keys] + [f"{v:.10g}" for v in c.attention]
             for c in res.collisions]
    out.rows(crel, rows)
    return [jrel, crel]


def _table2(out: _Out, results: dict[str, RallyResult]) -> list[str]:
    rows = []
    for name in PAPER_ORDER:
        r = results[name]
        t = r.totals(12)
        pa, pc = PAPER_TABLE_II[name]
        rows.append((name, t["attention"], t["control"], pa, pc, len(r.collisions), r.ended))
    out.rows("table2.csv", [["scenario", "attention", "control", "paper_attention",
                             "paper_control", "collisions", "ended"], *map(list, rows)])
    ref = results["strong-coordination"].totals(12)
    lines = ["# Table II: sum of costs over 12 collisions", "",
             "Ours are computed by `bimanual reproduce` from the shipped scenarios. The "
             "paper does not give its initial conditions, dampings or margins (reading note "
             "10, docs/reading-notes.md); the shipped ones are calibrated to this table by "
             "`bimanual calibrate` (docs/calibration.md). The last two columns give the "
             "ratios to strong coordination.", "",
             "| scenario | attention (ours) | control (ours) | attention (paper) | "
             "control (paper) | attention / strong (ours, paper) | control / strong (ours, "
             "paper) |", "|---|---:|---:|---:|---:|---:|---:|"]
    for name, a, c, pa, pc, _n, _e in rows:
        lines.append(f"| {name} | {a:.4g} | {c:.4g} | {pa} | {pc} | "
                     f"{a / ref['attention']:.3g}, {pa / 515:.3g} | "
                     f"{c / ref['control']:.3g}, {pc / 35:.3g} |")
    lines += _both_sets(results)
    out.text("table2.md", "\n".join(lines) + "\n")
    return ["table2.md", "table2.csv"]


def _both_sets(results: dict[str, RallyResult]) -> list[str]:
    """Table II of the shipped and of the other parameter set (hand-chosen or calibrated,
    :func:`bimanual.studies.calibration_setup.parameter_sets`) beside the paper's, with
    ``|ln(ours / paper)|`` per number and its mean (the calibration's objective)."""
    from .calibrate import parameter_sets, table_errors

    shipped = [results[n].config for n in PAPER_ORDER]
    sets = parameter_sets(shipped)
    (name_a, _), (name_b, other) = sets.items()
    res_b = simulate_rallies(other, collisions=12)
    cols = []
    for res in ([results[n] for n in PAPER_ORDER], res_b):
        tot = np.array([[r.totals(12)["attention"], r.totals(12)["control"]] for r in res])
        surv = np.array([min(r.survived, 12) for r in res], dtype=float)
        cols.append((tot, table_errors(tot, surv)))
    lines = ["", f"Both parameter sets beside the paper: {name_a} and {name_b} "
             "(`docs/calibration.md`; sums over 12 collisions, |ln(ours / paper)| per "
             "number, a rally failing before collision 12 is penalised).", "",
             f"| scenario | quantity | paper | {name_a} | abs ln | {name_b} | abs ln |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for i, name in enumerate(PAPER_ORDER):
        for j, qty in enumerate(("attention", "control")):
            lines.append(f"| {name} | {qty} | {PAPER_TABLE_II[name][j]:g} | "
                         f"{cols[0][0][i, j]:.4g} | {cols[0][1][2 * i + j]:.3f} | "
                         f"{cols[1][0][i, j]:.4g} | {cols[1][1][2 * i + j]:.3f} |")
    lines.append(f"| mean | | | | {cols[0][1].mean():.3f} | | {cols[1][1].mean():.3f} |")
    return lines


def single_collision_claims(report) -> list[Claim]:
    """Claims of §V-B from a :class:`bimanual.results.SingleCollisionReport`."""
    e, h = report.easy, report.hard
    out = []
    ends = all(int(np.argmax(s.attention)) == s.attention.size - 1 and s.last_two_fraction > 0.5
               for s in (e, h))
    out.append(Claim("attention-at-end", "V-B, Fig. 5",
                     "Attention concentrates at the end of the flight.", bool(ends),
                     f"share of attention in the last two steps: Easy {e.last_two_fraction:.3f}, "
                     f"Hard {h.last_two_fraction:.3f}; largest entry at t = N in both",
                     "fig5_attention.png"))
    out.append(Claim("hard-wider-window", "V-B, Fig. 5",
                     "The Hard task spreads attention further back in time than the Easy one.",
                     bool(h.spread > e.spread),
                     f"σ over time: Hard {h.spread:.3f} steps, Easy {e.spread:.3f} steps",
                     "fig5_attention.png"))
    out.append(Claim("one-dim-costs-more", "V-B",
                     "All attention on q_p[N] alone costs more than the multi-dimensional "
                     "optimum (paper: 72361 vs 39748, ratio 1.82).", bool(h.ratio_1d > 1),
                     f"Hard: {h.cost_1d:.5g} vs {h.cost:.5g}, ratio {h.ratio_1d:.3f}; Easy ratio "
                     f"{e.ratio_1d:.3f}", "fig4_feasible_region.png"))
    out.append(Claim("truncation-close", "V-B, §V",
                     "The 4-dimensional truncation is close to the full horizon.",
                     bool(max(e.truncation_gap_4, h.truncation_gap_4) < 0.1),
                     f"relative cost gap of the 4-dim truncation: Easy {e.truncation_gap_4:.2%}, "
                     f"Hard {h.truncation_gap_4:.2%}", "fig5_attention.png"))
    return out


def _choices(results: dict[str, RallyResult]) -> list[str]:
    """The shipped scenarios' parameters (the paper does not give them)."""
    lines = ["## Choices where the paper is silent", "",
             "The paper's initial conditions, base damping and coordination margins are not "
             "given (reading note 10, docs/reading-notes.md); these are the shipped scenario files "
             "(`bimanual scenarios`, `docs/scenarios.md`), calibrated by `bimanual "
             "calibrate` to Table II and §V-B (`docs/calibration.md`; the hand-chosen set "
             "shipped before is compared beside them in Table II and the claims × readings "
             "table).", "",
             "| scenario | coordination | ε_c (m) | centering | δ left | δ right | ball y, v | "
             "paddles y (left, right) | max attention |",
             "|---|---|---:|---:|---:|---:|---|---|---:|"]
    for name in PAPER_ORDER:
        c = results[name].config
        lines.append(f"| {name} | {'on' if c.coordination else 'off'} | "
                     f"{c.coordination_margin:.4g} | {c.centering:g} | {c.left.damping:.4g} | "
                     f"{c.right.damping:.4g} | {c.ball_position:.4g}, {c.ball_velocity:.4g} | "
                     f"{c.left.position:.4g}, {c.right.position:.4g} | "
                     f"{c.max_attention if c.max_attention is not None else 'none'} |")
    return lines + [""]


#: The report's figures in order: (file, number, title). The number and title are the same in
#: the PNG's own title, in REPORT.md and in report.html ("Fig. N: title").
FIGURES: tuple[tuple[str, int, str], ...] = (
    ("fig4_feasible_region.png", 4,
     "Feasible region of eq. (10) for the Hard task, with the solver's path (§V-B)"),
    ("fig5_attention.png", 5, "Attention per time step after solving eq. (10) (§V-B)"),
    ("fig6_rallies.png", 6, "Attention cost and paddle movement over a rally (§V-C)"),
    ("fig7_handedness.png", 7, "Right-handedness, collisions i = 11...40 (§V-C)"),
    ("fig8_centering.png", 8, "Centering, collisions i = 11...40 (§V-C)"),
    ("handedness_centering.png", 9,
     "Handedness x centering: the asymmetry-centering sweep grid (not in the paper)"),
    ("estimate_quality.png", 10,
     "The paper's estimate (20) against the next hand's true optimum (not in the paper)"),
    ("stability.png", 11,
     "Stability of the collision map: eigenvalues and basin of attraction (not in the paper)"),
    ("exact_totals.png", 12,
     "Rally totals under the readings of the estimate and the exact charge (not in the paper)"),
    ("tradeoff.png", 13, "Table II against the workspace half-width, per reading (calibration)"),
    ("profiles.png", 14, "Profiles of the shipped reading's fitted parameters (calibration)"),
    ("coupling_totals.png", 15,
     "Coupled actuators: Table II-style totals against the coupling strength (not in the paper)"),
    ("coupling_survival.png", 16,
     "Coupled actuators: survival over random starts against the coupling strength (not in "
     "the paper)"),
    ("coupling_handedness.png", 17,
     "Coupled actuators: left/right attention against the coupling strength (not in the "
     "paper)"),
    ("coupling_stability.png", 18,
     "Coupled actuators: spectral radius of the collision map against the coupling strength "
     "(not in the paper)"),
    ("juggling_division.png", 19,
     "Juggling: attention divided between the balls of a plan, K = 1...5 (not in the paper)"),
)


def _figure(name: str):
    from .report_render import Figure

    for file, number, title in FIGURES:
        if file == name:
            return Figure(file, number, title)
    raise KeyError(name)


def _fig_title(name: str) -> str:
    return _figure(name).caption


def _general_text(verdicts: Sequence[str]) -> str:
    """The "how general" cell: held on k of m further sets, with each verdict."""
    if not verdicts:
        return "not computed"
    held = sum(v == "held" for v in verdicts)
    return f"{held} of {len(verdicts)} ({', '.join(verdicts)})"


def _report(out: _Out, claims: list[Claim], figures: list[str], extra: list[str],
            animations: Sequence[str] = (), general: Mapping[str, Sequence[str]] | None = None,
            label: str = "shipped") -> list[str]:
    """Write ``REPORT.md`` and ``report.html`` (Markdown via markdown-it-py, page via a
    Jinja2 template with autoescaping, figures embedded, GIFs linked when they exist). The
    top table is one line per claim: its verdict on the shipped set, how general it is (its
    verdicts on the further sets of initial conditions) and the figure behind it; the
    evidence follows in its own table."""
    from .report_render import md_cell, render_report_html, verdict

    general = dict(general or {})
    figs = [_figure(f) for f in figures]
    labels = {f.file: f"Fig. {f.number}" for f in figs}
    held = sum(verdict(c.held)[0] == "held" for c in claims)
    md = ["# bimanual: reproduction report", "",
          f"{held} of {len(claims)} claims of the paper held on the {label} scenario set in "
          "this run. Every number below was computed by `bimanual reproduce`; the thresholds "
          "that turn a trend into a verdict are defined in `bimanual.studies.claims`. How "
          "general: the claim's verdicts on further sets of initial conditions drawn inside "
          "the workspace (the same dampings and margins).", "",
          "| | claim | verdict | how general | figure |", "|---:|---|---|---|---|"]
    for i, c in enumerate(claims, 1):
        fig = f"{labels[c.figure]} (`{c.figure}`)" if c.figure in labels else md_cell(c.figure)
        md.append(f"| {i} | {md_cell(c.text)} | **{verdict(c.held)[0]}** | "
                  f"{md_cell(_general_text(general.get(c.key, ())))} | {fig} |")
    evidence = ["## Evidence of the claims", "",
                "| | claim | section | evidence |", "|---:|---|---|---|"]
    evidence += [f"| {i} | `{c.key}` | {md_cell(c.section)} | {md_cell(c.evidence)} |"
                 for i, c in enumerate(claims, 1)]
    sections = evidence + ["", "## Table II", "",
                           (out / "table2.md").read_text().split("\n", 2)[2], ""]
    sections += list(extra)
    md += [""] + sections
    md += ["## Figures", ""]
    for f in figs:
        md += [f"**{f.caption}** (`{f.file}`)", "", f"![{f.caption}]({f.file})", ""]
    anims = [a for a in animations if (out / a).is_file()]
    md += ["## Animations", ""]
    md += ([f"- [{Path(a).stem}]({a})" for a in anims] if anims else
           ["Not written in this run (`--no-animations`)."])
    out.text("REPORT.md", "\n".join(md) + "\n")
    out.text("report.html", render_report_html(
        out.root, claims, figs, sections, anims,
        general={k: _general_text(v) for k, v in general.items()}, label=label))
    return ["REPORT.md", "report.html"]


def _robustness_lines(study, further: Sequence, label: str, wider: Sequence = ()
                      ) -> list[str]:
    """The section "Robustness to initial conditions" (Markdown lines); ``wider``: the same
    study at wider spreads."""
    from ..rally.simulator import ENDINGS

    lines = ["## Robustness to initial conditions", "",
             f"{study.count} random starts around the {label} set's initial conditions (ball "
             f"position, ball velocity and both paddles' positions uniform within ± "
             f"{study.spread:g} of the workspace half-width and of the largest ball velocity "
             f"2L/(N-1), kept inside the workspace, paddles at rest; the same draws for every "
             f"scenario, seed {study.seed}), {study.collisions} collisions each inside "
             f"[-{study.limit:g}, {study.limit:g}] m; computed by `bimanual reproduce` "
             "(`bimanual.studies.claims.robustness_study`). How each start ended:", "",
             "| scenario | survival | " + " | ".join(e for e in ENDINGS if e != "completed")
             + " |", "|---|---:|" + "---:|" * (len(ENDINGS) - 1)]
    for name, ends in study.endings.items():
        lines.append(f"| {name} | {ends['completed'] / study.count:.1%} | "
                     + " | ".join(str(ends[e]) for e in ENDINGS if e != "completed") + " |")
    if wider:
        lines += ["", "Survival against the spread of the starts around the same initial "
                  "conditions (same count, seed and collisions; a comparison of survival can "
                  "decide only where the cases fail), and the robustness claim's verdict at "
                  "each:", "",
                  "| scenario | " + " | ".join(f"± {w.spread:g}" for w in (study, *wider))
                  + " |", "|---|" + "---:|" * (1 + len(wider))]
        for name in study.endings:
            lines.append(f"| {name} | " + " | ".join(f"{w.survival[name]:.1%}"
                                                    for w in (study, *wider)) + " |")
        lines.append("| claim | " + " | ".join(robustness_claim(w).verdict
                                               for w in (study, *wider)) + " |")
    if further:
        lines += ["", "Survival around each further set of initial conditions (same count and "
                  "collisions):", "",
                  "| scenario | " + " | ".join(f"set {i + 1}" for i in range(len(further)))
                  + " |", "|---|" + "---:|" * len(further)]
        for name in study.endings:
            lines.append(f"| {name} | " + " | ".join(f"{f.survival[name]:.1%}"
                                                    for f in further) + " |")
    return lines + [""]


def _generality_lines(gen: Mapping, claims: Sequence[Claim]) -> list[str]:
    """The section "How general" (Markdown lines): the further sets and every claim's
    verdict on each."""
    lines = ["## How general: the claims on further initial conditions", "",
             f"{len(gen['states'])} further sets of initial conditions drawn uniformly inside "
             f"the workspace [-{gen['limit']:g}, {gen['limit']:g}] m (ball, both paddles at "
             "rest and the ball's first collision point; seed "
             f"{gen['seed']}, `bimanual.studies.claims.generality`), each with the shipped "
             f"dampings and margins, {gen['collisions']} collisions:", "",
             "| set | ball y (m) | ball v (m/step) | left x_p (m) | right x_p (m) | claims held |",
             "|---:|---:|---:|---:|---:|---:|"]
    for i, (st, cl) in enumerate(zip(gen["states"], gen["claims"], strict=True), 1):
        lines.append(f"| {i} | {st[0]:.3f} | {st[1]:.4f} | {st[2]:.3f} | {st[3]:.3f} | "
                     f"{sum(c.held is True for c in cl)} of {len(cl)} |")
    lines += ["", "| claim | " + " | ".join(f"set {i + 1}" for i in range(len(gen["states"])))
              + " |", "|---|" + "---|" * len(gen["states"])]
    for c in claims:
        row = [next((x.verdict for x in cl if x.key == c.key), "–") for cl in gen["claims"]]
        if any(x != "–" for x in row):
            lines.append(f"| `{c.key}` | " + " | ".join(row) + " |")
    return lines + [""]


def _handedness_centering(out: _Out) -> str | None:
    """Heatmaps of total attention and survival over (left-hand damping, centering),
    computed on the fly from the shipped ``asymmetry-centering`` sweep grid."""
    try:
        import pandas as pd  # noqa: F401  (the sweep extra)
    except ImportError:
        return None
    from ..figures.sweep_plots import plot_heatmaps
    from ..sweeps import _row, load_sweep

    spec = load_sweep("asymmetry-centering")
    configs = spec.configs()
    points = spec.points()
    rows = []
    for pt, res in zip(points, simulate_rallies(configs), strict=True):
        rows.append({**pt, **_row(res)})
    import pandas as pd

    df = pd.DataFrame(rows)
    fig = plot_heatmaps(df, "left.damping", "coordination.centering",
                        title=_fig_title("handedness_centering.png")
                        + "\nstrong coordination, 40 collisions, right hand at damping 1 /step")
    name = "handedness_centering.png"
    out.figure(name, fig)
    with out.writing("handedness_centering.csv") as tmp:
        df.to_csv(tmp, index=False)
    return name


def scenario_sets(configs: list) -> dict[str, list]:
    """The scenario sets of the claims × readings table: the shipped set first (the column
    group the report's robustness claim is read from), then the other of the calibrated and
    the hand-chosen sets (:func:`bimanual.studies.calibration_setup.parameter_sets`), named
    ``"calibrated (shipped)"`` and ``"hand-chosen"`` (or the other way round, or
    ``"shipped"`` for a set that is neither)."""
    from .calibrate import parameter_sets

    sets = parameter_sets(configs)
    return {(f"{name.removeprefix('shipped (').removesuffix(')')} (shipped)"
             if name.startswith("shipped (") else name): list(cfgs)
            for name, cfgs in sets.items()}


def reproduce(out: str | Path = "reproduce-out", animations: bool = True,
              robustness_count: int = 1000,
              progress: Progress | None = None,
              force: bool = False, coupling: bool = True,
              juggling: bool = True) -> ReproduceSummary:
    """Run every experiment of the paper and write tables, figures, data and the report.

    Parameters
    ----------
    out : path
        Output directory (created).
    animations : bool
        Write one GIF per scenario (the slow part).
    robustness_count : int
        Random starts per scenario for the robustness claim, around the shipped initial
        conditions and around each further set (:data:`FURTHER_SETS`), 100 collisions each;
        0 skips the robustness claim and the 1,000 random starts of the estimate-quality
        study.
    progress : callable, optional
        ``progress(done, total, stage)`` (:mod:`bimanual._progress`): the run in
        thousandths (``total`` = :data:`bimanual._progress.PARTS`), ``stage`` naming the
        current part.
    force : bool
        Overwrite files in ``out`` that an earlier run did not write (see :func:`check_out`;
        without it such a file raises :class:`~bimanual._safeio.OutputError` before any
        work). Every file is written atomically and never through a symbolic link.
    coupling : bool
        Run the coupling study (beyond the paper, :mod:`.coupling`; about a minute and a
        half on two cores; its survival measure only with ``robustness_count > 0``).
    juggling : bool
        Run the juggling study (:mod:`.juggling`, the section "Juggling").
    """
    t0 = time.perf_counter()
    out = _Out(out, force, animations, robustness_count, coupling, juggling)
    root = out.root
    def say(stage: str, frac: float) -> None:
        tell(progress, stage, frac)

    if not compiled_ready():  # every entry point is used below: build them together, with
        say("compiling the solver (once)", 0.0)  # one notice, not one per entry point
        compile_now()
    files: list[str] = []
    configs = shipped_scenarios()
    limit = next((c.workspace_limit for c in configs if c.workspace_limit), WORKSPACE_LIMIT)
    label = next(iter(scenario_sets(configs)))
    say("rallies", 0.0)
    # the shipped rallies as the files give them (data, figures, animations) and over the
    # trend horizon of the claims, in one lockstep batch
    both = simulate_rallies(configs + [replace(c, collisions=TREND_COLLISIONS)
                                       for c in configs],
                            progress=span(progress, 0.0, 0.3, "rallies"))
    results = {r.config.name: r for r in both[:len(configs)]}
    trend = {r.config.name: r for r in both[len(configs):]}
    for r in results.values():
        files += _write_raw(out, r)
    files += _table2(out, results)
    claims: list[Claim] = []

    say("single collision (§V-B)", 0.32)
    from ..figures.plotting import plot_attention_distribution, plot_feasible_region
    from .single_collision import hard_task, single_collision_report

    report = single_collision_report()
    out.text("single_collision.json", _json(report.as_dict()))
    claims += single_collision_claims(report)
    single_general = _single_generality(report, FURTHER_SETS, GENERALITY_SEED, limit)
    figures = []
    out.figure("fig4_feasible_region.png", plot_feasible_region(
        hard_task(), title=_fig_title("fig4_feasible_region.png")))
    out.figure("fig5_attention.png", plot_attention_distribution(
        report, title=_fig_title("fig5_attention.png")))
    figures += ["fig4_feasible_region.png", "fig5_attention.png"]

    say("rally figures", 0.36)
    claims += rally_claims(trend)
    from ..figures.rally_plots import plot_rally_overview, plot_zoom

    out.figure("fig6_rallies.png", plot_rally_overview(
        results, title=_fig_title("fig6_rallies.png")))
    out.figure("fig7_handedness.png", plot_zoom(results, ["low-asymmetry", "high-asymmetry"],
                                                title=_fig_title("fig7_handedness.png")))
    out.figure("fig8_centering.png", plot_zoom(results, ["low-centering", "high-centering"],
                                               title=_fig_title("fig8_centering.png")))
    figures += ["fig6_rallies.png", "fig7_handedness.png", "fig8_centering.png"]

    extra: list[str] = _choices(results)
    say("how general: further initial conditions", 0.38)
    gen = generality(configs, FURTHER_SETS, GENERALITY_SEED, limit=limit,
                     robustness_count=robustness_count)
    further = gen.get("robustness", [])
    if robustness_count > 0:
        say("robustness to initial conditions", 0.42)
        rob = robustness_study(configs, robustness_count, limit=limit)
        wider = [robustness_study(configs, robustness_count, limit=limit, spread=spread)
                 for spread in WIDER_SPREADS]
        claim = robustness_claim(rob)
        at = "; ".join(f"± {w.spread:g}: {c.verdict} (z = "
                       + ", ".join(f"{x:.2g}" for x in c.numbers.get("z", {}).values()) + ")"
                       for w, c in ((w, robustness_claim(w)) for w in wider))
        claims.append(replace(claim, evidence=f"{claim.evidence}. Wider starts: {at}"))
        rl = _robustness_lines(rob, further, label, wider)
        out.text("robustness.md", "\n".join(rl) + "\n")
        files.append("robustness.md")
    general = {c.key: [x.verdict for cl in gen["claims"] for x in cl if x.key == c.key]
               for c in claims}
    general.update(single_general)
    extra += _generality_lines(gen, claims)
    if robustness_count > 0:
        extra += rl

    say("premises of eq. (20)", 0.5)
    from .premises import premise_checks, premise_lines

    pl = premise_lines(premise_checks(configs), label)
    out.text("premises.md", "\n".join(pl) + "\n")
    files.append("premises.md")
    extra += pl

    say("the calibration study (recomputed)", 0.52)
    from .calibration_report import report_section as calibration_section

    cal_lines, cal_data = calibration_section(out.figure, _fig_title)
    out.text("calibration.md", "\n".join(cal_lines) + "\n")
    out.text("calibration.json", _json(cal_data))
    files += ["calibration.md", "calibration.json"]
    extra += cal_lines
    figures += [f for f in ("tradeoff.png", "profiles.png") if (out / f).is_file()]

    say("coordination sensitivity", 0.6)
    rows = coordination_sensitivity(results["strong-coordination"].config)
    sens = ["## Sensitivity to the coordination margin and the centering fraction", "",
            "The paper gives neither ε_c (coordination strength) nor the base setting of "
            "c) and d). One rally per setting from the shipped initial conditions, starting "
            f"from strong-coordination ({TREND_COLLISIONS} collisions; sums over 12; drift = "
            "mean Δx_p of the last 10 collisions, drifts and its rate per return map by "
            "hand as in the claims):", "",
            "| setting | ended | attention | control | drift (m) | drifts | drift rate | "
            "final attention | converges | decaying oscillation |",
            "|---|---|---:|---:|---:|---|---:|---:|---|---|"]
    sens += [f"| {r['setting']} | {r['ended']} ({r['collisions']}) | {r['attention']:.4g} | "
             f"{r['control']:.4g} | {r['drift']:.3g} | {r['drifts']} | {r['drift_rate']:.4g} | "
             f"{r['final_attention']:.3g} | {r['converges']} | {r['decaying_oscillation']} |"
             for r in rows]
    out.text("sensitivity.md", "\n".join(sens) + "\n")
    files.append("sensitivity.md")
    extra += sens + [""]
    say("stability of the collision map", 0.62)
    from .stability import report_section as stability_section

    stab_lines, stab = stability_section(
        configs, lambda fig: out.figure("stability.png", fig), _fig_title("stability.png"))
    out.text("stability.json", _json(stab))
    files.append("stability.json")
    extra += stab_lines

    from .readings_report import readings_lines, tension_lines

    say("claims under every reading", 0.7)
    sets = scenario_sets(configs)
    table = claims_by_reading(sets, sets=FURTHER_SETS, seed=GENERALITY_SEED,
                              workspace_limit=limit)
    say("the ε_c tension", 0.8)
    tension = margin_tension(configs)
    rl2 = readings_lines(table) + tension_lines(tension, table.columns[0][0])
    for other, cfgs in list(sets.items())[1:]:  # the same for the other set (seconds)
        rl2 += tension_lines(margin_tension(cfgs), other,
                             f"### The ε_c tension for the {other} set")
    out.text("readings.md", "\n".join(rl2) + "\n")
    files.append("readings.md")
    extra += rl2
    say("handedness x centering", 0.85)
    hm = _handedness_centering(out)
    if hm:
        figures.append(hm)
        extra += ["## Handedness x centering", "",
                  f"Computed on the fly: the grid of the shipped sweep `asymmetry-centering` "
                  f"(left-hand damping 1.0-4.0 with the right hand at 1.0, centering "
                  f"0.5-1.0, strong coordination, 40 collisions), see Fig. 9 (`{hm}`).", ""]
    if coupling:
        say("coupled actuators (beyond the paper)", 0.86)
        from .coupling import SURVIVAL_STARTS
        from .coupling import report_section as coupling_section

        written = []

        def keep(name: str, fig) -> None:
            out.figure(name, fig)
            written.append(name)

        cpl_lines, study = coupling_section(
            configs, keep, _fig_title, count=SURVIVAL_STARTS if robustness_count > 0 else 0)
        out.text("coupling.md", "\n".join(cpl_lines) + "\n")
        out.text("coupling.json", _json(study.to_dict()))
        files += ["coupling.md", "coupling.json"]
        coupling_figures = written
        extra += cpl_lines
    else:
        coupling_figures = []
    say("quality of the estimate (20)", 0.88)
    from ..figures.estimate_plots import plot_estimate_quality
    from .estimate_quality import report_section

    # 1,000 random starts per scenario; none when the random-start studies are off
    # (``robustness_count=0``), then only the shipped rallies
    eq_lines, along, spread = report_section(
        configs, count=1000 if robustness_count > 0 else 0,
        progress=span(progress, 0.88, 0.92, "quality of the estimate (20)"))
    from ..figures.estimate_plots import plot_exact_totals
    from .estimate_quality import exact_comparison, exact_section

    # the exact charge: the shipped rallies under every reading, and 1,000 random starts per
    # scenario under clamped and exact (12 collisions, the totals of Table II)
    cmp = exact_comparison(configs, count=1000 if robustness_count > 0 else 0,
                           progress=span(progress, 0.92, 0.98, "the exact charge"))
    eq_lines += exact_section(cmp)
    out.text("estimate_quality.md", "\n".join(eq_lines) + "\n")
    out.figure("estimate_quality.png", plot_estimate_quality(
        along, "strong-coordination", spread, title=_fig_title("estimate_quality.png")))
    out.figure("exact_totals.png", plot_exact_totals(cmp, title=_fig_title("exact_totals.png")))
    files.append("estimate_quality.md")
    figures.append("estimate_quality.png")
    figures.append("stability.png")  # Fig. 11, section "Stability of the collision map"
    figures.append("exact_totals.png")  # Fig. 12, in the section on eq. (20)
    figures += coupling_figures  # Figs. 15-18, the coupling section
    extra += eq_lines
    if juggling:
        say("juggling", 0.99)
        from ..figures.juggling import division_figure
        from .juggling import juggling_study, report_lines

        jstudy = juggling_study(starts=100 if robustness_count > 0 else 0)
        out.text("juggling.json", _json(jstudy))
        out.figure("juggling_division.png", division_figure(
            jstudy, _fig_title("juggling_division.png")))
        jl = report_lines(jstudy, "juggling_division.png")
        out.text("juggling.md", "\n".join(jl) + "\n")
        files += ["juggling.json", "juggling.md"]
        figures.append("juggling_division.png")
        extra += jl
    figures = sorted(figures, key=lambda f: _figure(f).number)
    from .readings_report import claims_json

    out.text("claims.json", _json(claims_json(claims, table, tension, general)))
    files.append("claims.json")
    files += _report(out, claims, figures, extra, general=general, label=label)
    files += figures
    if animations:
        from ..figures.animation import animate_rally

        for i, (name, r) in enumerate(results.items()):
            say(f"animation {name}", 0.98 + 0.02 * i / len(results))
            with out.writing(f"animations/{name}.gif") as tmp:
                animate_rally(r, tmp)
            files.append(f"animations/{name}.gif")
        gifs = [f"animations/{name}.gif" for name in results]
        _report(out, claims, figures, extra, gifs, general, label)  # now with the GIFs
    say("done", 1.0)
    return ReproduceSummary(root, tuple(claims), tuple(files), time.perf_counter() - t0)


def _single_generality(report, sets: int, seed: int, limit: float) -> dict[str, list[str]]:
    """The §V-B claims on ``sets`` further Easy and Hard tasks drawn inside the workspace:
    each ball's height uniform in ``[0, L]`` above the paddle and its velocity towards it
    (Easy) or away from it (Hard) with the collision point inside ``[-L, L]``; the shipped
    tasks' damping, ``r`` and margin. ``{claim key: [verdict per set]}``."""
    from dataclasses import replace as change

    from .single_collision import single_collision_report

    rng = np.random.default_rng(seed)
    easy, hard = report.easy.task, report.hard.task
    n = easy.horizon - 1
    out: dict[str, list[str]] = {}
    for _ in range(sets):
        y_e, y_h = rng.uniform(0.0, limit, 2)
        v_e = -rng.uniform(0.0, (y_e + limit) / n)  # arrives at or above -L
        v_h = rng.uniform(0.0, (limit - y_h) / n)  # arrives at or below L
        rep = single_collision_report(change(easy, ball_position=float(y_e),
                                             ball_velocity=float(v_e)),
                                      change(hard, ball_position=float(y_h),
                                             ball_velocity=float(v_h)))
        for c in single_collision_claims(rep):
            out.setdefault(c.key, []).append(c.verdict)
    return out
