"""Print the table of the README's performance section from the JSON of one bench run.

    bimanual bench --out bench.json
    python benchmarks/render_readme.py bench.json

Every number printed is read from that JSON; nothing is typed in by hand.
``tests/test_readme.py`` checks that the README's table is this script's output for the
stored run the README names (``benchmarks/cold-cache-run.json``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _us(seconds: float) -> str:
    return f"{seconds * 1e6:.0f} µs"


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.2f} ms"


#: how the table names the references (``bimanual.bench.suite``'s method keys)
NAMES = {"ipopt-mx": "IPOPT", "slsqp-1d": "SLSQP", "ipopt-mx-1d": "IPOPT (one side)",
         "ipopt-sx-1d": "IPOPT-SX (one side)", "ipopt-sx": "IPOPT-SX"}


def render(res: dict) -> str:
    """The table and its one-line caption (Markdown)."""
    meta = res["meta"]
    rows = ["| figure | bimanual | against the references |", "|---|---:|---|"]
    for key, label in (("tracking", "one `solve_tracking`, eq. (10)"),
                       ("attention", "one `solve_attention`, eq. (24)")):
        sec = res[key]
        m, fr = sec["methods"], sec["fastest_reference"]
        rows.append(f"| {label}, median of {sec['n_tasks']} tasks | "
                    f"{_us(m['bimanual']['median_s'])} | IPOPT {_ms(m['ipopt-mx']['median_s'])} "
                    f"({m['ipopt-mx']['ratio_vs_bimanual']:.1f}x), "
                    f"{NAMES.get(fr['name'], fr['name'])} "
                    f"{_ms(fr['median_s'])} ({fr['bimanual_ratio']:.1f}x) |")
    for key, label in (("batch", "eq. (10)"), ("batch_attention", "eq. (24)")):
        sec = res[key]
        fr = res["tracking" if key == "batch" else "attention"]["fastest_reference"]
        work = (f"; {sec['factorizations_median']:.0f} factorisations per task (median)"
                if "factorizations_median" in sec else "")
        rows.append(f"| `solve_many`, {label}, {sec['n_tasks']:,} tasks | "
                    f"{sec['solves_per_s']:,.0f} solves/s | "
                    f"{fr['median_s'] / sec['per_solve_s']:.0f}x the fastest reference's "
                    f"single solve{work} |")
    sv = res["survival"]
    rates = [s["rallies_per_s"] for s in sv["scenarios"].values()]
    it = sv["iterations"]
    rows.append(f"| rallies: {sv['n_starts']} random starts × {sv['collisions']} collisions, "
                f"each of the {len(rates)} scenarios | {min(rates):.0f}–{max(rates):.0f} "
                f"rallies/s | iterations per collision: median {it['median']:.0f}, "
                f"p99 {it['p99']:.0f}, {it['n_at_cap']} at the cap |")
    lh = res["large_horizons"]
    rows.append(f"| large horizons, N = {lh['horizons'][0]}…{lh['horizons'][-1]}, "
                f"{len(lh['families'])} flight families | at most {lh['max_s']:.2f} s | "
                f"time grows as N^{lh['max_exponent']:.2f} at worst; "
                f"{lh['n_not_converged']} not converged |")
    cb = res["cli_batch"]
    rows.append(f"| `bimanual track FILE.jsonl`, {cb['n_tasks']:,} tasks, start-up included | "
                f"{cb['cli_tasks_per_s']:,.0f} tasks/s | in-process `solve_arrays`: "
                f"{cb['solve_arrays_per_s']:,.0f} tasks/s |")
    load = meta["load_average"][0]
    compile_s = meta["solver_compile"]["compile_s"]
    caption = (f"Measured {meta['date'][:10]} on {meta['cpu_count']} cores "
               f"({meta.get('cpu_model', meta['machine'])}, load {load:.1f}), Python "
               f"{meta['python']}, NumPy {meta['numpy']}, CasADi {meta.get('casadi', '-')}; "
               f"the solver was compiled first ({compile_s:.0f} s, not timed).")
    return "\n".join([*rows, "", caption])


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python benchmarks/render_readme.py BENCH.json", file=sys.stderr)
        return 2
    try:
        res = json.loads(Path(args[0]).read_text())
        print(render(res))
    except (OSError, ValueError, KeyError) as exc:
        print(f"render_readme: {args[0]}: not the JSON of a full `bimanual bench` run "
              f"({type(exc).__name__}: {exc})", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
