r"""How good is the paper's estimate of the other hand's attention.

When the receiving paddle plans its hit (eq. 24), it charges itself ``\hat q_{pL}^2`` (eq. 20)
for the attention the *opposing* paddle will need on the next flight. Eq. (20) rests on three
simplifications:

1. **one dimension**: the opposing paddle's whole attention vector ``q_{pL}^⊤ q_{pL}`` is
   replaced by its last entry ``q_{pL}[2N]^2`` (the paper's §IV-B: "a reasonable
   approximation, since ... ``q_p[N]`` [is] significantly larger");
2. **the velocity map**: the collision velocity is ``x_{vR}[N] = μ v_d + (1-μ) v_o``
   (eq. 19), the one-dimensional compression of the lower layer, which ignores what the
   position weights ``q_p`` do to the paddle's velocity;
3. **a still opposing paddle**: ``x_{pL}[2N] = x_{pL}[N]`` (it "does not move"), while in the
   simulation it coasts (reading note 6) from its state at the hit;
4. **the margin**: the estimate solves ``|E| = ε_c`` with the coordination margin ``ε_c``
   (m; the paper sets coordination strength with it, §V-C b), while the next hit needs
   only the hit margin ``ε``. With ``ε_c ≠ ε`` the charge is a weight, not an estimate.

This module measures each, along real rallies: after every hit it builds the task the
opposing paddle actually faces next and solves

- ``J1``: the tracking problem (eq. 10) of that task with attention on ``q_p[N]`` only (the
  one-dimensional problem eq. (20) is the closed form of, with the hit margin ``ε``):
  ``\hat q^2`` against ``J1`` measures simplifications 2, 3 and 4 (they are equal to solver
  precision when ``ε_c = ε``, the opposing paddle is at rest and the plan attends to
  ``q_v[N]`` only, tests/test_estimate_quality.py);
- ``J*``: the tracking problem with the scenario's own truncation and bound, ``J*_L``, the
  opposing paddle's optimal tracking attention: ``J1`` against ``J*`` measures simplification 1, and ``\hat q^2`` against ``J*`` the
  whole estimate.

The opposing paddle's *actual* next attention (it solves its own coordination problem) is
recorded too; it differs from ``J*`` by what that paddle's own coordination term buys.
Attention is dimensionless (the paper's ``q``); errors are reported as ratios.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .._progress import Progress
from ..attention.batch import TaskArrays, solve_arrays
from ..rally.simulator import RallyConfig, _Rallies
from ..results import EstimateSamples, ExactComparison

__all__ = ["EstimateSamples", "estimate_samples", "summarize_samples"]


def _next_tasks(state: _Rallies, g: np.ndarray, n: int, k: int | None) -> TaskArrays:
    """The tracking tasks the paddles receiving next face, read off the rally state after the
    hit (``t = 1`` of the next flight)."""
    me = state.side[g]
    return TaskArrays(
        horizon=n, damping=state.damping[g, me], control_penalty=state.penalty[g, me],
        margin=state.margin[g], paddle_position=state.position[g, me],
        paddle_velocity=state.velocity[g, me], ball_position=state.ball_y[g],
        ball_velocity=state.ball_v[g], attention_dims=k, max_attention=state.max_attention[g])


def estimate_samples(configs: Sequence[RallyConfig], collisions: int | None = None,
                     progress: Progress | None = None) -> EstimateSamples:
    """Simulate ``configs`` in lockstep (as :func:`bimanual.rally.simulate_rallies`) and,
    after every successful coordinated hit, solve the next flight's tracking problem twice
    (``J1`` and ``J*``, see the module docstring). Uncoordinated rallies give no rows.

    ``collisions`` overrides every config's ``collisions``; ``progress(done, total,
    "estimate samples")`` is called after each lockstep collision (as
    :func:`bimanual.rally.simulate_rallies`).
    """
    configs = list(configs)
    limits = [int(collisions if collisions is not None else c.collisions) for c in configs]
    state = _Rallies(configs, limits)
    rows: list[tuple] = []

    def sample(key: tuple[int, int, bool, bool], sel: np.ndarray) -> None:
        n, k, coordinated = key[:3]  # (the fourth entry: coupled actuators)
        if not coordinated:
            return
        g = sel[state.live[sel]]  # hit: the next flight exists
        if not g.size:
            return
        est = np.array([state.records[i][-1].estimated_next_attention for i in g.tolist()])
        col = np.array([len(state.records[i]) for i in g.tolist()])
        r1 = solve_arrays(_next_tasks(state, g, n, 1))
        rk = solve_arrays(_next_tasks(state, g, n, None if k == n - 1 else k))
        rows.append((g, col, est ** 2, r1.cost, rk.cost, r1.status, rk.status))

    state.run(None, progress, "estimate samples", after=sample)
    state.warn("estimate_samples")
    if not rows:
        empty = np.zeros(0)
        return EstimateSamples(np.zeros(0, dtype=object), empty.astype(int), empty.astype(int),
                               empty, empty, empty, empty, empty.astype(int),
                               empty.astype(int))
    g, col, est, j1, jk, s1, sk = (np.concatenate(c) for c in zip(*rows, strict=True))
    nxt = np.full(g.size, math.nan)
    for j, (i, c) in enumerate(zip(g.tolist(), col.tolist(), strict=True)):
        recs = state.records[i]
        if len(recs) > c and recs[c].status in ("optimal", "not_converged", "miss"):
            nxt[j] = recs[c].attention_cost  # record c is collision c + 1
    names = np.array([configs[i].name for i in g.tolist()], dtype=object)
    return EstimateSamples(names, g, col, est, j1, jk, nxt, s1.astype(int), sk.astype(int))


def _quantiles(x: np.ndarray) -> dict[str, float]:
    if not x.size:
        return {"median": math.nan, "p05": math.nan, "p95": math.nan}
    q = np.quantile(x, [0.5, 0.05, 0.95])
    return {"median": float(q[0]), "p05": float(q[1]), "p95": float(q[2])}


def summarize_samples(s: EstimateSamples, floor: float = 1e-6) -> dict[str, float]:
    """Error distribution of the estimate: how often ``\\hat q^2`` and ``J*`` agree that the next
    hit is free (both ``<= floor``), how often the estimate calls it free when it is not (and
    the reverse), and, where both are above ``floor``, quantiles of ``ln(\\hat q^2 / J*)``,
    ``ln(\\hat q^2 / J1)`` and ``ln(J1 / J*)`` (natural log; 0 = exact; -0.69 = half)."""
    ok = (s.status == 0) & (s.status_1d == 0)
    s = s.select(ok)
    free_est, free_opt = s.estimate <= floor, s.tracking_optimum <= floor
    both = ~free_est & ~free_opt
    pos1 = both & (s.one_dimensional > floor)
    out = {"samples": float(len(s)), "both_free": float(np.mean(free_est & free_opt))
           if len(s) else math.nan,
           "estimate_free_but_not": float(np.mean(free_est & ~free_opt)) if len(s) else math.nan,
           "estimate_costly_but_free": float(np.mean(~free_est & free_opt))
           if len(s) else math.nan,
           "both_costly": float(np.mean(both)) if len(s) else math.nan}
    for name, num, den, m in (("total", s.estimate, s.tracking_optimum, both),
                              ("velocity_map", s.estimate, s.one_dimensional, pos1),
                              ("one_dimension", s.one_dimensional, s.tracking_optimum, pos1)):
        lr = np.log(num[m] / den[m])
        for q, v in _quantiles(lr).items():
            out[f"log_ratio_{name}_{q}"] = v
    return out


def quality_table(samples: EstimateSamples, floor: float = 1e-6) -> list[str]:
    """Markdown rows, one per scenario: agreement on free hits and ``ln`` ratio quantiles."""
    lines = ["| scenario | hits | both free | charge 0, J* > 0 | charge > 0, J* = 0 | "
             "ln(charge / J*) median [p05, p95] | ln(charge / J1) median | "
             "ln(J1 / J*) median |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name in dict.fromkeys(samples.scenario.tolist()):
        d = summarize_samples(samples.select(samples.scenario == name), floor)

        def f(key, d=d):
            v = d[key]
            return "–" if not np.isfinite(v) else f"{v:+.2f}"
        lines.append(f"| {name} | {int(d['samples'])} | {d['both_free']:.0%} | "
                     f"{d['estimate_free_but_not']:.0%} | {d['estimate_costly_but_free']:.0%} | "
                     f"{f('log_ratio_total_median')} [{f('log_ratio_total_p05')}, "
                     f"{f('log_ratio_total_p95')}] | {f('log_ratio_velocity_map_median')} | "
                     f"{f('log_ratio_one_dimension_median')} |")
    return lines


def report_section(configs: Sequence[RallyConfig], count: int = 1000, seed: int = 2024,
                   collisions: int = 40, progress: Progress | None = None):
    """The report's section on eq. (20): ``(markdown lines, samples along the shipped rallies,
    samples over random starts)``. ``configs``: the shipped scenarios (uncoordinated ones are
    skipped); ``count`` random starts each (:func:`bimanual.studies.claims.random_initial_conditions`,
    the same draws for every scenario), plus strong coordination with ``ε_c = ε``, where the
    charge is an estimate rather than a weighted one."""
    from dataclasses import replace

    from .claims import random_initial_conditions

    coordinated = [c for c in configs if c.coordination]
    along = estimate_samples(coordinated, collisions)
    starts: list[RallyConfig] = []
    for c in coordinated:
        starts += random_initial_conditions(c, np.random.default_rng(seed), count)
    strong = next((c for c in coordinated if c.name == "strong-coordination"), None)
    if strong is not None:
        plain = replace(strong, name="strong, ε_c = ε", coordination_margin=strong.margin)
        starts += random_initial_conditions(plain, np.random.default_rng(seed), count)
    if count <= 0:
        starts = []
    spread = estimate_samples(starts, collisions, progress)
    lines = [
        "## How good is the paper's estimate of the other hand's attention (eq. 20)",
        "",
        "After every hit, the task the opposing paddle actually faces next is solved twice: "
        "with attention on `q_p[N]` only (`J1`, the problem eq. (20) is the closed form of) "
        "and with the scenario's truncation (`J*`, its true tracking optimum). The plan "
        "charged itself `q̂²`. `ln(charge / J*)` = 0 is exact, +0.69 twice, -0.69 half; "
        "`ln(charge / J1)` isolates the velocity map (eq. 19), the still-paddle "
        "assumption and the margin (the charge solves `|E| = ε_c`, the next hit needs "
        "`|E| ≤ ε`; exact when `ε_c = ε` and the other two hold), `ln(J1 / J*)` the "
        "one-dimensional compression. Free = below 1e-6. "
        f"Computed by `bimanual.studies.estimate_quality` over {count} random starts per "
        f"scenario (seed {seed}, {collisions} collisions; the robustness study's ranges):",
        "",
    ]
    if count > 0:
        lines += quality_table(spread)
    else:
        lines += ["Random starts skipped in this run (no random-start studies); the shipped "
                  "rallies only:"]
        spread = along
    lines += ["", "Along the shipped rallies (one start each):", ""]
    lines += quality_table(along)
    lines.append("")
    lines += _reading(spread, {c.name: c for c in coordinated})
    lines.append("")
    return lines, along, spread


def _reading(s: EstimateSamples, configs: dict[str, RallyConfig]) -> list[str]:
    """The report's reading of the table, from the numbers (no figure is typed in)."""
    med = {}
    for name in dict.fromkeys(s.scenario.tolist()):
        med[name] = summarize_samples(s.select(s.scenario == name))
    out = []

    def span(names, key):
        v = [med[n][key] for n in names if np.isfinite(med[n][key])]
        return (min(v), max(v)) if v else None

    tight = [n for n, c in configs.items() if n in med and c.coordination_margin < c.margin]
    loose = [n for n, c in configs.items() if n in med and c.coordination_margin > c.margin]
    r = span(tight, "log_ratio_total_median")
    if r:
        free = span(tight, "estimate_costly_but_free")
        out.append(f"With `ε_c` < `ε` ({', '.join(tight)}) the charge is a weight, not an "
                   f"estimate: `q̂²` is e^{r[0]:.1f} to e^{r[1]:.1f} times the next hand's "
                   f"true optimum ({np.exp(r[0]):.0f}x to {np.exp(r[1]):.0f}x, median), and "
                   f"it keeps charging after the next hit has become free in "
                   f"{free[0]:.0%} to {free[1]:.0%} of hits.")
    r = span(loose, "log_ratio_total_median")
    if r:
        rng = (f"e^{r[0]:.1f} ({np.exp(r[0]):.2g}x)" if r[1] - r[0] < 0.05 else
               f"e^{r[0]:.1f} to e^{r[1]:.1f} ({np.exp(r[0]):.2g}x to {np.exp(r[1]):.2g}x)")
        out.append(f"With `ε_c` > `ε` ({', '.join(loose)}) it charges {rng} times the true "
                   "cost (median).")
    plain = [n for n in med if n not in configs]
    if plain:
        d = med[plain[0]]
        out.append(f"With `ε_c = ε` ({plain[0]}) the charge is e^"
                   f"{d['log_ratio_total_median']:.2f} = "
                   f"{np.exp(d['log_ratio_total_median']):.2g}x the true optimum (median), the "
                   f"net of two errors: the one-dimensional compression "
                   f"(`ln(J1 / J*)` = {d['log_ratio_one_dimension_median']:+.2f}) and the "
                   f"velocity map with the still-paddle assumption (`ln(charge / J1)` = "
                   f"{d['log_ratio_velocity_map_median']:+.2f}).")
    r = span(list(med), "log_ratio_one_dimension_median")
    if r:
        out.append(f"Putting all attention on the last step costs e^{r[0]:.2f} to "
                   f"e^{r[1]:.2f} times the optimum over the whole window (median per "
                   "scenario): the approximation `q_pᵀq_p ≈ q_p[N]²` behind eq. (20) overstates "
                   "the cost by that factor (§V-B's 72,361 against 39,748 is the same effect "
                   "on one task).")
    out.append("The exact charge `J*_L` as a reading of its own is compared with the "
               "paper's estimate below (Fig. 12).")
    return [" ".join(out)]


# ---------------------------------------------------------------- exact against the readings

#: the readings of the estimate compared with the exact charge (item 2, second part)
COMPARED_ESTIMATES = ("clamped", "signed", "constrained", "exact")


def _totals_row(name: str, estimate: str, r, first: int) -> dict:
    cs = r.collisions[:first]
    side = {s: float(sum(c.attention_cost for c in cs if c.side == s))
            for s in ("left", "right")}
    t = r.totals(first)
    return {"scenario": name, "estimate": estimate, "ended": r.ended,
            "collisions": len(r.collisions), "attention": t["attention"],
            "control": t["control"], **side}


def exact_comparison(configs: Sequence[RallyConfig], count: int = 200, seed: int = 2024,
                     first: int = 12, collisions: int = 40,
                     estimates: Sequence[str] = COMPARED_ESTIMATES,
                     progress: Progress | None = None) -> ExactComparison:
    """The seven rallies under every estimate (``collisions`` each; totals over ``first``, as
    Table II) and their claims, plus strong coordination with ``ε_c = ε`` (where the exact
    charge has the next hit's own margin), and ``count`` random starts per coordinated scenario
    (:func:`bimanual.studies.claims.random_initial_conditions`, seed ``seed``, ``first``
    collisions) under every estimate. All rallies of one estimate run in one lockstep
    batch."""
    from dataclasses import replace

    from ..rally.simulator import simulate_rallies
    from .claims import rally_claims, random_initial_conditions

    configs = list(configs)
    shown = list(configs)
    strong = next((c for c in configs if c.name == "strong-coordination"), None)
    if strong is not None:  # with ε_c = ε the exact charge has the next hit's own margin
        shown.append(replace(strong, name="strong, ε_c = ε", coordination_margin=strong.margin))
    rows: list[dict] = []
    claims: dict = {}
    steps = 2 * len(estimates) + 1
    for j, est in enumerate(estimates):
        res = simulate_rallies([replace(c, estimate=est) for c in shown],
                               collisions=collisions)
        named = {c.name: r for c, r in zip(shown, res, strict=True)}
        rows += [{**_totals_row(c.name, est, named[c.name], first), "shipped": c in configs}
                 for c in shown]
        if {"no-coordination", "weak-coordination", "strong-coordination"} <= set(named):
            claims[est] = rally_claims(named, first)
        if progress is not None:
            progress(j + 1, steps, "the exact charge")
    coordinated = [c for c in configs if c.coordination]
    random: list[dict] = []
    if count > 0 and coordinated and "exact" in estimates:
        runs = {}
        for j, est in enumerate(estimates):
            batch, owner = [], []
            for c in coordinated:
                starts = random_initial_conditions(replace(c, estimate=est),
                                                   np.random.default_rng(seed), count)
                batch += starts
                owner += [c.name] * len(starts)
            out = simulate_rallies(batch, collisions=first)
            for name, r in zip(owner, out, strict=True):
                runs.setdefault((name, est), []).append(r)
            if progress is not None:
                progress(len(estimates) + 1 + j, steps, "the exact charge")
        for c in coordinated:
            b = runs[(c.name, "exact")]
            row = {"scenario": c.name, "starts": count}
            for est in estimates:
                a = runs[(c.name, est)]
                row[f"survival_{est}"] = float(np.mean([x.survived >= first for x in a]))
                if est == "exact":
                    continue
                both = [(x, y) for x, y in zip(a, b, strict=True)
                        if x.survived >= first and y.survived >= first]
                row[f"paired_{est}"] = len(both)
                for key in ("attention", "control"):
                    lr = np.array([math.log(y.totals(first)[key] / x.totals(first)[key])
                                   for x, y in both
                                   if x.totals(first)[key] > 0 and y.totals(first)[key] > 0])
                    for q, v in _quantiles(lr).items():
                        row[f"log_ratio_{key}_{est}_{q}"] = v
            random.append(row)
    if progress is not None:
        progress(steps, steps, "the exact charge")
    return ExactComparison(rows, claims, random, first, collisions, count, seed)


def exact_section(cmp: ExactComparison) -> list[str]:
    """The report's Markdown on the exact charge against the paper's readings: the totals
    table, the claims whose verdict depends on the reading, the random-start ratios and a
    reading of them computed from the numbers."""
    ests = list(dict.fromkeys(r["estimate"] for r in cmp.rows))
    lines = [
        "### The exact charge against the paper's estimate",
        "",
        "Under `[reading] estimate = \"exact\"` the plan is charged the opposing hand's true "
        "optimal tracking attention `J*_L` for the flight its hit starts (eq. 10 with the "
        "scenario's truncation and bound, margin `ε_c`, the opposing paddle at rest at "
        "`x_pL[N]`, velocity map eq. 19) instead of `q̂²`: the one-dimensional compression "
        "of eq. (20) is the only difference from `clamped`. Totals over the first "
        f"{cmp.first} collisions, both hands (as Table II); `bimanual.studies.estimate_quality"
        ".exact_comparison`:",
        "",
        "| scenario | " + " | ".join(f"{e}: attention / control" for e in ests) + " |",
        "|---|" + "---:|" * len(ests),
    ]
    by = {(r["scenario"], r["estimate"]): r for r in cmp.rows}
    for name in dict.fromkeys(r["scenario"] for r in cmp.rows):
        cells = []
        for e in ests:
            r = by[(name, e)]
            mark = "" if r["ended"] == "completed" else f" ({r['ended']} at {r['collisions']})"
            cells.append(f"{r['attention']:.4g} / {r['control']:.3g}{mark}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("")
    changed = []
    if "clamped" in cmp.claims:
        base = {c.key: c for c in cmp.claims["clamped"]}
        lines += ["Claims of §V-C on the shipped rallies under each reading "
                  "(`rally_claims`):", "",
                  "| claim | " + " | ".join(e for e in ests if e in cmp.claims) + " |",
                  "|---|" + "---|" * sum(e in cmp.claims for e in ests)]
        for key, c in base.items():
            verdicts = [next(x for x in cmp.claims[e] if x.key == key).verdict
                        for e in ests if e in cmp.claims]
            lines.append(f"| {key} | " + " | ".join(verdicts) + " |")
            if "exact" in cmp.claims:
                ve = next(x for x in cmp.claims["exact"] if x.key == key).verdict
                if ve != c.verdict:
                    changed.append(f"`{key}` ({c.verdict} under clamped, {ve} under exact)")
        lines.append("")
    if cmp.random:
        others = [e for e in ests if e != "exact"]
        lines += [f"Over {cmp.count} random starts per scenario (seed {cmp.seed}, "
                  f"{cmp.first} collisions): the fraction that survives them under each "
                  "reading, and `ln(exact / reading)` of the totals where both survived "
                  "(attention, median [p05, p95]; control, median):", "",
                  "| scenario | survival " + " / ".join(ests) + " | "
                  + " | ".join(f"exact vs {e}: attention | control" for e in others) + " |",
                  "|---|---:|" + "---:|---:|" * len(others)]

        def q(r, key, e, full=True):
            m = r[f"log_ratio_{key}_{e}_median"]
            if not np.isfinite(m):
                return "–"
            if not full:
                return f"{m:+.2f}"
            return (f"{m:+.2f} [{r[f'log_ratio_{key}_{e}_p05']:+.2f}, "
                    f"{r[f'log_ratio_{key}_{e}_p95']:+.2f}]")
        for r in cmp.random:
            surv = " / ".join(f"{r[f'survival_{e}']:.0%}" for e in ests)
            cells = " | ".join(f"{q(r, 'attention', e)} | {q(r, 'control', e, False)}"
                               for e in others)
            lines.append(f"| {r['scenario']} | {surv} | {cells} |")
        lines.append("")
    summary = []
    if "exact" in ests and "clamped" in ests:
        ratios = []
        for name in dict.fromkeys(r["scenario"] for r in cmp.rows):
            a, b = by[(name, "clamped")], by[(name, "exact")]
            if a["attention"] > 0 and b["attention"] > 0 and a["shipped"] and (
                    name != "no-coordination"):
                ratios.append((name, b["attention"] / a["attention"]))
        if ratios:
            lo, hi = min(ratios, key=lambda x: x[1]), max(ratios, key=lambda x: x[1])
            summary.append(f"On the shipped rallies the exact charge changes the coordinated "
                           f"attention totals by a factor {lo[1]:.3g} ({lo[0]}) to "
                           f"{hi[1]:.3g} ({hi[0]}).")
        plain = [r for r in cmp.rows if not r["shipped"]]
        if plain:
            a, b = by[(plain[0]["scenario"], "clamped")], by[(plain[0]["scenario"], "exact")]
            summary.append(f"With `ε_c = ε` ({plain[0]['scenario']}), where the exact charge "
                           f"has the next hit's own margin (the paddle-at-rest and velocity-map "
                           f"premises of eq. (20) remain), the totals are "
                           f"{b['attention']:.4g} / {b['control']:.3g} against "
                           f"{a['attention']:.4g} / {a['control']:.3g} under the paper's "
                           "estimate.")
    if changed:
        summary.append("The approximation changes a qualitative result: "
                       + "; ".join(changed) + ".")
    elif "exact" in cmp.claims:
        summary.append("No claim of §V-C changes its verdict between the paper's estimate "
                       "and the exact charge on the shipped rallies.")
    if summary:
        lines += [" ".join(summary), ""]
    return lines
