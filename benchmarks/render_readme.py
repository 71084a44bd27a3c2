"""Render the measured part of the README's performance section from a bench JSON.

    bimanual bench --out bench.json
    python benchmarks/render_readme.py bench.json

Every number printed is read from the JSON of one ``bimanual bench`` run; nothing is typed
in by hand.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

METHODS = ("ipopt-mx", "ipopt-sx", "ipopt-mx-multistart", "slsqp-multistart")
ONE_D = ("slsqp-1d", "ipopt-mx-1d", "ipopt-sx-1d")


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.2f} ms"


def render(res: dict) -> str:
    meta = res["meta"]
    out = [
        f"Measured with `bimanual bench --json` on {meta['date'][:10]} ({meta.get('cpu_model', '')}, "
        f"{meta['cpu_count']} cores, Python {meta['python']}, NumPy {meta['numpy']}, "
        f"CasADi {meta.get('casadi', '-')}, commit {meta.get('git_commit', '-')}); every ratio is "
        "reference time / bimanual time **in the same run**, methods interleaved task by task.",
        "",
        f"| problem (N = 10, full horizon, {res['tracking']['n_tasks']} tasks) | bimanual | "
        "IPOPT-MX, 1 start | IPOPT-SX, 1 start | IPOPT-MX multistart | SLSQP multistart | "
        "bimanual's largest gap to the best |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for key, label in (("tracking", "tracking, eq. (10)"), ("attention", "full, eq. (24)")):
        rows = res[key]["methods"]
        b = rows["bimanual"]
        cells = [f"{_ms(rows[m]['median_s'])} ({rows[m]['ratio_vs_bimanual']:.1f}x)"
                 for m in METHODS]
        out.append(f"| {label} | {_ms(b['median_s'])} | " + " | ".join(cells)
                   + f" | {b['max_rel_gap']:.1e} ({res[key]['bimanual_worse_than_best']} "
                   "tasks worse by > 1e-6) |")
    bt = res["batch"]
    out += ["", f"Batch (`solve_many`, {bt['n_tasks']} tracking tasks): "
            f"{bt['solves_per_s']:.0f} solves/s ({bt['speedup_vs_single']:.1f}x the single-solve "
            f"rate); on {bt['n_checked']} re-solved one at a time the statuses are "
            f"{'identical' if bt['check_same_status'] else 'NOT identical'} and the largest "
            f"objective difference is {bt['check_max_rel_objective_diff']:.0e}.", "",
            "| horizon N (same flight) | bimanual | iterations | status | IPOPT-MX | ratio |",
            "|---:|---:|---:|---|---:|---:|"]
    hz = res["horizon"]
    for row in hz["rows"]:
        if row.get("skipped"):
            out.append(f"| {row['horizon']} | skipped | | | | |")
            continue
        ip = row.get("ipopt_mx_s")
        ipopt = (f"{ip * 1e3:.0f} ms | {row['ipopt_mx_ratio_vs_bimanual']:.0f}x" if ip
                 else "not run | ")
        out.append(f"| {row['horizon']} | {row['bimanual_s'] * 1e3:.1f} ms | "
                   f"{row['iterations']} | {row['status']} | {ipopt} |")
    out += ["", f"Growth exponent of the bimanual solve time over N: "
            f"{hz['exponent_bimanual']:.2f} (IPOPT-MX: {hz['exponent_ipopt_mx']:.2f}, "
            f"N <= {meta['sizes']['ipopt_max_horizon']})."]
    ra = res["rallies"]
    sh, rd = ra["shipped"], ra["random"]
    out += ["", f"Rallies: the {sh['n_scenarios']} shipped scenarios x {sh['collisions']} "
            f"collisions take {sh['seconds']:.2f} s; {rd['n_rallies']} random "
            f"{rd['scenario']} rallies of {rd['collisions']} collisions run in lockstep at "
            f"{rd['rallies_per_s']:.0f} rallies/s ({rd['collisions_per_s']:.0f} full-attention "
            "solves/s)."]
    out += _fastest(res)
    if "survival" in res:
        out += _survival(res["survival"])
    if "large_horizons" in res:
        out += _large(res["large_horizons"])
    out += ["", _targets(res)]
    if "targets" in res:
        out += _targets9(res)
    return "\n".join(out)


def _fastest(res: dict) -> list[str]:
    """The single-start references from the 1-D closed form and the fastest reference."""
    if "slsqp-1d" not in res["tracking"]["methods"]:
        return []
    out = ["", "| problem | " + " | ".join(f"{m}" for m in ONE_D)
           + " | fastest reference | bimanual single vs it | bimanual batch vs it |",
           "|---|" + "---:|" * (len(ONE_D) + 3)]
    for key, bkey, label in (("tracking", "batch", "tracking, eq. (10)"),
                             ("attention", "batch_attention", "full, eq. (24)")):
        if key not in res:
            continue
        rows = res[key]["methods"]
        cells = [f"{_ms(rows[m]['median_s'])} ({rows[m]['ratio_vs_bimanual']:.1f}x; max rel. "
                 f"diff {rows[m]['max_rel_diff_vs_bimanual']:.0e}, "
                 f"{rows[m]['n_differs_from_bimanual']} differ)" for m in ONE_D]
        fr = res[key]["fastest_reference"]
        batch = (f"{fr['median_s'] / res[bkey]['per_solve_s']:.0f}x" if bkey in res else "-")
        if "cpu_median_s" in fr and bkey in res:
            batch += f" (CPU {fr['cpu_median_s'] / res[bkey]['cpu_per_solve_s']:.0f}x)"
        single = f"{fr['bimanual_ratio']:.1f}x"
        if "bimanual_cpu_ratio" in fr:
            single += f" (CPU {fr['bimanual_cpu_ratio']:.1f}x)"
        out.append(f"| {label} | " + " | ".join(cells) + f" | {fr['name']} "
                   f"({_ms(fr['median_s'])}) | {single} | {batch} |")
    out += ["", "\"max rel. diff\": the largest relative objective difference to bimanual's "
            "optimum over the tasks; \"differ\": tasks differing by more than 1e-6 or "
            "infeasible. The fastest reference is the fastest one that is feasible and finds "
            "bimanual's optimum on every task."]
    return out


def _survival(sv: dict) -> list[str]:
    it = sv["iterations"]
    out = ["", f"Survival distribution ({sv['n_starts']} random starts per scenario, "
           f"{sv['collisions']} collisions, one lockstep batch per scenario):", "",
           "| scenario | rallies/s | rallies per CPU s | collisions/s | completed | iterations "
           "median / p99 / max | at cap |", "|---|---:|---:|---:|---:|---:|---:|"]
    for name, row in sv["scenarios"].items():
        i = row["iterations"]
        out.append(f"| {name} | {row['rallies_per_s']:.3g} | "
                   f"{row.get('rallies_per_cpu_s', float('nan')):.3g} | "
                   f"{row['collisions_per_s']:.0f} | "
                   f"{row['completed_fraction']:.0%} | {i['median']:.0f} / {i['p99']:.0f} / "
                   f"{i['max']} | {i['n_at_cap']} |")
    out += ["", f"Slowest/fastest: {sv['slowest']} / {sv['fastest']} = "
            f"{sv['slowest_over_fastest']:.2f}; over all {it['n']} collisions the iterations "
            f"have median {it['median']:.0f}, p99 {it['p99']:.0f}, max {it['max']}, and "
            f"{it['n_at_cap']} reach the cap of {sv['iteration_cap']}."]
    return out


def _large(lh: dict) -> list[str]:
    hs = lh["horizons"]
    out = ["", "| family | " + " | ".join(f"N = {n}" for n in hs) + " | exponent |",
           "|---|" + "---:|" * (len(hs) + 1)]
    for name, fam in lh["families"].items():
        cells = [f"{r['seconds'] * 1e3:.0f} ms"
                 + (f" (CPU {r['cpu_s'] * 1e3:.0f} ms)" if "cpu_s" in r else "")
                 + f", {r['iterations']} it"
                 + ("" if r["status"] == "optimal" else f", {r['status']}")
                 for r in fam["rows"]]
        out.append(f"| {name} | " + " | ".join(cells) + f" | {fam['exponent']:.2f} |")
    return out


def _targets9(res: dict) -> list[str]:
    """Issue 9's targets as computed by ``bimanual.bench.suite.targets`` in the run."""
    def cpu(t: dict) -> str:
        return (f"; by CPU time {t['value_cpu']:.3g}, {'met' if t['met_cpu'] else 'NOT met'}"
                if "value_cpu" in t else "")

    items = [f"{name.replace('_', ' ')} {t['value']:.3g} (target {t['target']:g}: "
             f"{'met' if t['met'] else 'NOT met'}{cpu(t)})"
             for name, t in res["targets"].items()]
    return ["", "Against the targets of issue 9, in this run: " + "; ".join(items) + "."]


def _targets(res: dict) -> str:
    """Issue 4's targets against this run."""
    def mark(ok: bool) -> str:
        return "met" if ok else "NOT met"

    tr = res["tracking"]["methods"]["ipopt-mx"]["ratio_vs_bimanual"]
    fu = res["attention"]["methods"]["ipopt-mx"]["ratio_vs_bimanual"]
    bt = res["batch"]["solves_per_s"]
    last = [r for r in res["horizon"]["rows"] if not r.get("skipped")][-1]
    sh = res["rallies"]["shipped"]["seconds"]
    rd = res["rallies"]["random"]["rallies_per_s"]
    return (
        "Against the targets of issue 4, in this run: a single tracking solve is "
        f"{tr:.1f}x faster than the fastest IPOPT formulation (target 20x: {mark(tr >= 20)}), "
        f"the full problem {fu:.1f}x ({mark(fu >= 20)}); batches reach {bt:,.0f} solves/s "
        f"(target 20,000: {mark(bt >= 20000)}); full-horizon N = {last['horizon']} takes "
        f"{last['bimanual_s']:.2f} s (target well under 1 s: {mark(last['bimanual_s'] < 1)}, "
        f"growth exponent {res['horizon']['exponent_bimanual']:.2f}); the seven scenario "
        f"rallies take {sh:.2f} s (target < 1 s: {mark(sh < 1)}) and random rallies run at "
        f"{rd:.0f} per second (target 500: {mark(rd >= 500)}).")


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python benchmarks/render_readme.py BENCH.json", file=sys.stderr)
        return 2
    print(render(json.loads(Path(argv[0]).read_text())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
