"""``bimanual calibrate``: fit the values the paper leaves out to Table II and §V-B
(:mod:`bimanual.studies.calibrate`), or run the calibration study."""

from __future__ import annotations

from typing import Annotated, Any

import typer

from .._safeio import printable
from ..io.taskio import InputError
from ._shared import SUMMARIES, _console, _epilog, app, guarded


@app.command(short_help=SUMMARIES["calibrate"], epilog=_epilog("calibrate"))
@guarded
def calibrate(
    out: Annotated[str, typer.Option("--out", metavar="DIR", help="Output directory.",
                                     show_default=False)],
    reading: Annotated[list[str] | None, typer.Option(
        "--reading", metavar="NAME", help="A reading to calibrate (repeatable): default, "
        "per-case, time-unit, full-horizon, paddle-margin, clamped, constrained, signed, hold, "
        "signed-hold, joined by + (time-unit+per-case), or KEY=VALUE,... scenario keys and "
        "damping=per-case, time_unit=0.1 [default: default].", show_default=False)] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", metavar="ADDRESS", help="Evaluate population chunks on a running Dask "
        "scheduler, e.g. tcp://host:8786 (default: in this process).")] = None,
    seed: Annotated[int, typer.Option("--seed", min=0, max=2**32 - 1,
                                      help="Seed of the optimiser.")] = 0,
    budget: Annotated[int, typer.Option(
        "--budget", min=1, max=100_000, help="Generations of differential evolution for the "
        "Table II fit (and for the §V-B fit unless --single-budget).")] = 60,
    single_budget: Annotated[int | None, typer.Option(
        "--single-budget", min=1, max=100_000, help="Generations of the §V-B fit.",
        show_default=False)] = None,
    popsize: Annotated[int, typer.Option(
        "--popsize", min=5, max=1000, help="Population factor (candidates per generation = "
        "popsize x fitted values).")] = 12,
    workspace: Annotated[float, typer.Option(
        "--workspace", metavar="L", help="Half-width of the workspace [-L, L] (m): the bounds "
        "of the initial state and the rallies' reach (a rally leaving it is infeasible).")]
    = 1.0,
    objective: Annotated[str, typer.Option(
        "--objective", metavar="NAME", help="table (mean |ln| of Table II), hits (also hits "
        "2-12 carry at least 20 % of every number) or claims (plus 0.1 per claim of §V-C not "
        "held).")] = "table",
    study: Annotated[bool, typer.Option(
        "--study", help="Run the whole calibration study into DIR (every reading at 1 m, the "
        "claims and hits objectives, the workspace 0.65-3 m, --seeds seeds, refined fits, "
        "profiles; hours of CPU, resumable) and write DIR/study.json, DIR/profiles.json and "
        "DIR/shipped/.")] = False,
    seeds: Annotated[int, typer.Option(
        "--seeds", min=1, max=100, help="Seeds per reading at 1 m (--study).")] = 5,
    refine_budget: Annotated[int, typer.Option(
        "--refine-budget", min=1, max=100_000, help="Generations the study's refined fits "
        "(the time-unit readings at 1 m) continue to (--study).")] = 300,
    only: Annotated[list[str] | None, typer.Option(
        "--only", metavar="FIT", help="With --study: run only this fit of the study's plan "
        "(repeatable; a folder such as time-unit/L1-s1-table) and add it to the runs "
        "DIR/study.json holds (made with the same options); the profiles are not rerun.",
        show_default=False)] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
    force: Annotated[bool, typer.Option(
        "--force", help="Replace files in DIR that calibrate did not write.")] = False,
) -> None:
    """Calibrate the unknown initial conditions, dampings and coordination margins.

    Fits, with scipy's differential evolution, the values of §V-C the paper does not give to
    the 14 numbers of Table II (mean |ln(ours/paper)|) inside the workspace and the Easy and
    Hard tasks to J = 192, 39,748 and 72,361 (§V-B). Writes DIR/calibration.json,
    DIR/scenarios/*.toml, DIR/easy.json and DIR/hard.json (several readings: one folder each
    and DIR/summary.json). Rerunning the same command resumes from DIR/state/.
    """
    from rich.table import Table
    from rich.text import Text

    from ..studies.calibrate import CalibrationError
    from ..studies.calibrate import calibrate as run

    bar = None
    jobs: dict[str, Any] = {}
    progress_cb = None
    from ..studies.calibrate import resolve_reading

    if only and not study:
        raise InputError("--only: names fits of the study's plan; it needs --study")
    for spec in reading or ("default",):  # before a progress bar is drawn
        try:
            resolve_reading(spec)
        except CalibrationError as exc:
            raise InputError(str(exc)) from None
    if not quiet:
        from .._progress import counting_bar

        bar = counting_bar("{task.description:<34}", "{task.fields[best]}")

        def progress_cb(call: int, calls: int | None, stage: str) -> None:
            if not bar.live.is_started:  # drawn at the first progress, so that a bad --out
                bar.start()  # or reading stays one line on stderr (no empty bar before it)
            label, _, best = stage.partition(": ")  # "<fit>: best <objective>"
            if call == 1 or label not in jobs:  # a new fit (or a new reading's)
                jobs[label] = bar.add_task(label, total=calls, best="")
            bar.update(jobs[label], completed=min(call, calls or call), best=best)
    if study:
        from ..studies.calibration_study import SINGLE_GENERATIONS, STUDY_READINGS, run_study

        console = _console()
        try:
            done = run_study(out, generations=budget, popsize=popsize,
                             single_generations=single_budget or SINGLE_GENERATIONS,
                             seed=seed, readings=tuple(reading) if reading else STUDY_READINGS,
                             seeds=seeds, refine_generations=refine_budget, force=force,
                             only=only,
                             say=None if quiet else (lambda msg: console.print(msg)))
        except CalibrationError as exc:
            raise InputError(str(exc)) from None
        console.print(printable(
            f"wrote {out}/study.json" + ("" if only else f", {out}/profiles.json")
            + (f" and {out}/shipped/" if done["shipped"] else "")
            + f"; the rule's choice: {done['chosen'] or 'none'}"))
        return
    try:
        runs = run(out, readings=tuple(reading or ("default",)), seed=seed, generations=budget,
                   popsize=popsize, single_generations=single_budget, scheduler=scheduler,
                   limit=workspace, objective=objective, progress=progress_cb, force=force)
    except CalibrationError as exc:
        raise InputError(str(exc)) from None
    finally:
        if bar is not None and bar.live.is_started:  # stop() prints a line, started or not
            bar.stop()
    console = _console()
    for r in runs:
        t2 = r.result["table_ii"]
        table = Table(title=printable(f"reading {r.reading}: Table II, mean |ln(ours/paper)| = "
                                      f"{t2['mean_abs_ln_error']:.3f} (target <= "
                                      f"{t2['target']:g}: {'met' if t2['met'] else 'not met'})"),
                      title_justify="left")
        for col in ("scenario", "quantity", "ours", "paper", "|ln(ours/paper)|"):
            table.add_column(col, justify="left" if col in ("scenario", "quantity") else "right")
        for row in t2["table"]:
            table.add_row(Text(row["scenario"]), row["quantity"], f"{row['ours']:.4g}",
                          f"{row['paper']:g}", f"{row['abs_ln_error']:.3f}")
        console.print(table)
        sc = r.result["single_collision"]
        line = ", ".join(f"{x['number']} {x['ours']:.6g} (paper {x['paper']:g}, "
                         f"{x['relative_error']:+.2%})" for x in sc["table"])
        console.print(f"§V-B: {line}")
        console.print(printable(f"wrote {r.folder}/calibration.json, scenarios/*.toml, "
                                "easy.json, hard.json"))
