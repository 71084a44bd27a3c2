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
    out += ["", _targets(res)]
    return "\n".join(out)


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
