"""``bimanual bench``: the solver timed against IPOPT and SLSQP (:mod:`bimanual.bench.suite`),
as ratios measured in one run."""

from __future__ import annotations

import json
import sys
from typing import TYPE_CHECKING, Annotated, Any

import typer

from .._safeio import OutputFile, short
from ..io.taskio import InputError
from ._shared import SUMMARIES, _console, _epilog, _finite, app, dumps, guarded

if TYPE_CHECKING:  # rich is imported by the commands that print tables (start-up time)
    from rich.console import Console


def _horizon_list(text: str | None, option: str) -> list[int] | None:
    """``N,N,...`` of ``bimanual bench``: integers in 2..MAX_HORIZON (None when not given)."""
    from ..attention.problems import MAX_HORIZON

    if text is None:
        return None
    parts = text.split(",")
    try:
        if not all(v.isascii() for v in parts):  # int() also reads other scripts' digits
            raise ValueError(text)
        values = [int(v) for v in parts]
    except ValueError:
        raise InputError(f"{option} must be integers separated by commas, got "
                         f"{short(text)!r}") from None
    if min(values) < 2 or max(values) > MAX_HORIZON:
        raise InputError(f"{option} must be integers in 2..{MAX_HORIZON} (the horizon limit), "
                         f"got {short(text)!r}")
    if len(set(values)) != len(values):  # the growth exponent is fitted over distinct N
        raise InputError(f"{option} must list different horizons, got {short(text)!r}")
    return values



def _bench_tables(res: dict[str, Any], console: Console) -> None:
    from rich.table import Table

    meta = res["meta"]
    console.print(f"bimanual {meta['bimanual']} on {meta['cpu_model']} ({meta['cpu_count']} "
                  f"CPUs), Python {meta['python']}, NumPy {meta['numpy']}, {meta['date']}; "
                  "ratios are reference / bimanual in this run (> 1: bimanual faster)")
    comp = meta.get("solver_compile")
    if comp:
        how = "loaded from numba's cache" if comp["was_cached"] else "compiled"
        console.print(f"solver {how} in {comp['compile_s']:.1f} s before the timings "
                      "(no timing includes it)")
    for key in ("tracking", "attention"):
        if key not in res:
            continue
        sec = res[key]
        table = Table(title=f"{key}: {sec['problem']}, N = {sec['horizon']}, "
                      f"{sec['n_tasks']} tasks", title_justify="left")
        for name in ("method", "median time", "ratio vs bimanual", "max objective gap",
                     "feasible", "worse than best"):
            table.add_column(name, justify="left" if name == "method" else "right")
        for name, row in sec["methods"].items():
            table.add_row(name, f"{row['median_s'] * 1e3:.3g} ms",
                          f"{row['ratio_vs_bimanual']:.3g}", f"{row['max_rel_gap']:.2g}",
                          f"{row['n_feasible']}/{sec['n_tasks']}",
                          str(row["n_worse_than_best"]))
        console.print(table)
    if "batch" in res:
        b = res["batch"]
        console.print(f"batch: solve_many on {b['n_tasks']} tasks in {b['seconds']:.3g} s = "
                      f"{b['solves_per_s']:.4g} solves/s ({b['speedup_vs_single']:.3g}x single "
                      f"solves); {b['n_checked']} checked against single solves: max relative "
                      f"objective difference {b['check_max_rel_objective_diff']:.2g}; per task "
                      f"{b['factorizations_median']:.0f} factorisations and "
                      f"{b['iterations_median']:.0f} iterations (median)")
    if "horizon" in res:
        h = res["horizon"]
        table = Table(title=f"horizon scaling (growth exponent: bimanual "
                      f"{h['exponent_bimanual']:.3g}, ipopt-mx {h['exponent_ipopt_mx']:.3g})",
                      title_justify="left")
        for name in ("N", "bimanual", "repeats", "ipopt-mx", "ratio vs bimanual", "status"):
            table.add_column(name, justify="right")
        for row in h["rows"]:
            if row.get("skipped"):
                table.add_row(str(row["horizon"]), "skipped", "", "", "",
                              f"predicted {row['predicted_s']:.3g} s")
                continue
            ipo = row.get("ipopt_mx_s")
            table.add_row(str(row["horizon"]), f"{row['bimanual_s'] * 1e3:.4g} ms",
                          str(row["repeats"]), "" if ipo is None else f"{ipo * 1e3:.4g} ms",
                          "" if ipo is None else f"{row['ipopt_mx_ratio_vs_bimanual']:.3g}",
                          row["status"])
        console.print(table)
    if "rallies" in res:
        s, r = res["rallies"]["shipped"], res["rallies"]["random"]
        console.print(f"rallies: {s['n_scenarios']} shipped scenarios x {s['collisions']} "
                      f"collisions in {s['seconds']:.3g} s ({s['collisions_per_s']:.3g} "
                      f"collisions/s); {r['n_rallies']} random rallies ({r['scenario']}) in "
                      f"{r['seconds']:.3g} s = {r['rallies_per_s']:.3g} rallies/s "
                      f"({r['collisions_per_s']:.3g} collisions/s)")
    if "cli_batch" in res:
        c = res["cli_batch"]
        console.print(f"cli batch: {c['command']} on {c['n_tasks']} N = {c['horizon']} tasks "
                      f"in {c['cli_s']:.3g} s = {c['cli_tasks_per_s']:.4g} tasks/s end to end "
                      f"(start-up + one task {c['startup_s']:.3g} s); in-process solve_arrays "
                      f"{c['solve_arrays_per_s']:.4g}/s, solve_many {c['solve_many_per_s']:.4g}"
                      f"/s on the same tasks")
    env = res.get("env_rate")
    if env and "modes" in env:
        for mode, row in env["modes"].items():
            console.print(f"env: {env['num_envs']} x bimanual/Pong-v0 ({mode} mode, "
                          f"{env['vectorization']}): {row['env_steps_per_s']:.4g} steps/s, "
                          f"{row['with_policy_steps_per_s']:.4g} steps/s with the two-layer "
                          f"policy ({row['policy_share']:.0%} in the policy)")
        bp = env["batched_policy"]
        console.print(f"env: the policy's one batched solve per step is {bp['speedup']:.3g}x "
                      f"{env['num_envs']} single policies ({bp['threads']} threads), "
                      f"{bp['one_thread_speedup']:.3g}x on one thread")
    elif env:
        console.print(f"env: skipped ({env['skipped']})")
    jg = res.get("juggling")
    if jg:
        med = ", ".join(f"K = {k}: {v * 1e3:.3g} ms" for k, v in jg["plan_median_s"].items())
        console.print(f"juggling: one plan's median solve {med} (time ~ K^"
                      f"{jg['plan_exponent']:.2f}); {jg['rally']['scenario']} "
                      f"({jg['rally']['hits']} hits) in {jg['rally']['median_s']:.3g} s")
        gap = jg["gap"]
        if "skipped" in gap:
            console.print(f"juggling: gap to IPOPT skipped ({gap['skipped']})")
        else:
            console.print(f"juggling: {gap['checked']} plans against multi-start IPOPT: "
                          f"largest relative gap {gap['max_relative_gap']:.2g}, "
                          f"{gap['feasibility_disagreements']} disagree on feasibility")
    _bench_tables_hard(res, console)


def _bench_tables_hard(res: dict[str, Any], console: Console) -> None:
    """The tables of the fastest reference, the survival distribution, the large horizons
    and the targets."""
    from rich.table import Table

    for key in ("tracking", "attention"):
        if key in res:
            fr = res[key]["fastest_reference"]
            console.print(f"{key}: fastest reference {fr['name']} "
                          f"({fr['median_s'] * 1e3:.3g} ms) = {fr['bimanual_ratio']:.3g}x "
                          "bimanual's single solve")
    if "survival" in res:
        sv = res["survival"]
        table = Table(title=f"survival distribution: {sv['n_starts']} starts x "
                      f"{sv['collisions']} collisions per scenario", title_justify="left")
        for name in ("scenario", "rallies/s", "completed", "iterations median/p99/max",
                     "at cap"):
            table.add_column(name, justify="left" if name == "scenario" else "right")
        for name, row in sv["scenarios"].items():
            it = row["iterations"]
            table.add_row(name, f"{row['rallies_per_s']:.4g}",
                          f"{row['completed_fraction']:.0%}",
                          f"{it['median']:.0f}/{it['p99']:.0f}/{it['max']}",
                          str(it["n_at_cap"]))
        console.print(table)
    if "large_horizons" in res:
        lh = res["large_horizons"]
        table = Table(title="large horizons (time, iterations, status)", title_justify="left")
        table.add_column("family", justify="left")
        for n in lh["horizons"]:
            table.add_column(f"N = {n}", justify="right")
        table.add_column("exponent", justify="right")
        for name, fam in lh["families"].items():
            table.add_row(name, *[f"{r['seconds'] * 1e3:.4g} ms, {r['iterations']}, "
                                  f"{r['status']}" for r in fam["rows"]],
                          f"{fam['exponent']:.3g}")
        console.print(table)
    for name, t in res.get("targets", {}).items():
        console.print(f"target {name}: {t['value']:.4g} (target {t['target']:g}) "
                      f"{'met' if t['met'] else 'NOT met'}")


@app.command(short_help=SUMMARIES["bench"], epilog=_epilog("bench"))
@guarded
def bench(
    as_json: Annotated[bool, typer.Option("--json", help="Print the results as JSON.")] =
    False,
    quick: Annotated[bool, typer.Option("--quick", help="Smaller sizes (about a minute).")] =
    False,
    out: Annotated[str | None, typer.Option(
        "--out", metavar="FILE", help="Also write the results as JSON to FILE.")] = None,
    force: Annotated[bool, typer.Option(
        "--force", help="Replace FILE even if bench did not write it.")] = False,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Seed of the task sets.")] = 0,
    tasks: Annotated[int | None, typer.Option(
        "--tasks", min=1, help="Override the number of single-solve tasks.")] = None,
    batch: Annotated[int | None, typer.Option(
        "--batch", min=1, help="Override the solve_many batch size.")] = None,
    horizons: Annotated[str | None, typer.Option(
        "--horizons", metavar="N,N,...", help="Override the horizons of the scaling run.")] =
    None,
    rallies: Annotated[int | None, typer.Option(
        "--rallies", min=1, help="Override the number of random rallies.")] = None,
    collisions: Annotated[int | None, typer.Option(
        "--collisions", min=1, max=100_000, help="Override the collisions per rally (both "
        "rally sections).")] = None,
    survival: Annotated[int | None, typer.Option(
        "--survival", min=1, help="Override the random starts per scenario of the survival "
        "section.")] = None,
    large_horizons: Annotated[str | None, typer.Option(
        "--large-horizons", metavar="N,N,...", help="Override the horizons of the "
        "large-horizon families.")] = None,
    cli_tasks: Annotated[int | None, typer.Option(
        "--cli-tasks", min=1, help="Override the tasks of the end-to-end `bimanual track` "
        "run.")] = None,
) -> None:
    """Benchmark the attention solver against IPOPT and SLSQP in one run (ratios count)."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from ..bench.suite import FULL, SIZE_FACTOR, run_benchmarks

    for option, value, key in (("--tasks", tasks, "n_tasks"), ("--batch", batch, "n_batch"),
                               ("--rallies", rallies, "n_rallies"),
                               ("--survival", survival, "n_survival"),
                               ("--cli-tasks", cli_tasks, "n_cli")):
        if value is not None and value > SIZE_FACTOR * FULL[key]:
            raise InputError(f"{option}: at most {SIZE_FACTOR * FULL[key]:,} ({SIZE_FACTOR} "
                             f"times the full run's {FULL[key]:,}), got {value:,}")
    hz = _horizon_list(horizons, "--horizons")
    target = None
    if out is not None:
        target = OutputFile(out, "bench", option="--out", force=force)
    lhz = _horizon_list(large_horizons, "--large-horizons")
    try:
        import casadi  # noqa: F401  (the reference solver: checked before any work)
    except ImportError:
        raise InputError("bimanual bench needs CasADi (its reference solver IPOPT): pip "
                         "install 'bimanual[reference]'") from None
    kw: dict[str, Any] = {"quick": quick, "seed": seed, "n_tasks": tasks, "n_batch": batch,
                          "horizons": hz, "n_rallies": rallies, "collisions": collisions,
                          "n_check": None if batch is None else min(batch, 20),
                          "n_batch_attention": batch, "n_survival": survival,
                          "survival_collisions": collisions, "large_horizons": lhz,
                          "n_cli": cli_tasks}
    if sys.stderr.isatty():
        with Progress(TextColumn("{task.description:<12}"), BarColumn(), TimeElapsedColumn(),
                      console=Console(stderr=True)) as bar:
            job = bar.add_task("starting", total=None)
            res = run_benchmarks(**kw, progress=lambda done, total, stage: bar.update(
                job, description=stage, completed=done, total=total))
    else:  # plain lines (a log file): one when each section ends
        def line(done: int, total: int | None, stage: str) -> None:
            if done == total:
                print(f"bench: {stage} done", file=sys.stderr, flush=True)

        res = run_benchmarks(**kw, progress=line)
    if target is not None:
        target.write_text(json.dumps(_finite(res), indent=1, allow_nan=False) + "\n")
    if as_json:
        print(dumps(res))
    else:
        _bench_tables(res, _console())
