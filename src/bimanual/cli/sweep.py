"""``bimanual sweep``: a sweep of scenario keys over many rallies (:mod:`bimanual.sweeps`),
its Parquet parts, a summary and heatmaps. It imports the sweep machinery when it runs,
so that the command line starts fast."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from .._safeio import OutputError, printable, short
from ..io.taskio import InputError
from ._shared import SUMMARIES, _complete_sweep, _console, _epilog, app, guarded


def _sweep_out(out: str | None, name: str) -> Path:
    """The output folder of ``bimanual sweep``: ``--out``, else ``<name>-sweep`` in the
    current folder. ``--out ""`` is refused (``Path("")`` is the current folder), and so is a
    sweep name that is not a plain file name (``/tmp/x``, ``../x``): the sweep file must not
    choose where the results go."""
    if out is not None:
        if not out:
            raise InputError("--out: the folder name is empty")
        return Path(out)
    seps = {"/", "\\", "\0", os.sep, os.altsep or "/"}
    if not name or any(s in name for s in seps) or not name.isprintable():
        raise InputError(f"--out: the sweep's name {short(name)!r} is not a plain file name, "
                         "so it cannot name the output folder: give --out DIR")
    return Path(f"{name}-sweep")


@app.command(short_help=SUMMARIES["sweep"], epilog=_epilog("sweep"))
@guarded
def sweep(
    sweep_file: Annotated[str, typer.Argument(
        metavar="SWEEP.toml", help="A sweep file, or a shipped sweep name (survival, "
        "asymmetry-centering).", show_default=False, autocompletion=_complete_sweep)],
    out: Annotated[str | None, typer.Option(
        "--out", metavar="DIR", help="Output directory [default: <sweep name>-sweep].",
        show_default=False)] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", metavar="ADDRESS", help="Connect to a running Dask scheduler, e.g. "
        "tcp://host:8786 (default: see --cluster).")] = None,
    workers: Annotated[int, typer.Option(
        "--workers", min=1, help="Worker processes of the local cluster (at most the CPUs "
        "this process may use).")] = 2,
    cluster: Annotated[bool | None, typer.Option(
        "--cluster/--in-process", help="Start a local Dask cluster, or run in this process "
        "[default: in this process when at most 20,000 points are left to compute, where a "
        "local cluster cannot win; else a local cluster].", show_default=False)] = None,
    plot: Annotated[tuple[str, str] | None, typer.Option(
        "--plot", metavar="X_KEY Y_KEY", help="Swept keys of the summary heatmaps "
        "[default: the first two].", show_default=False)] = None,
    samples: Annotated[int | None, typer.Option(
        "--samples", min=1, help="Override [random] samples (e.g. a quick run).")] = None,
    collisions: Annotated[int | None, typer.Option(
        "--collisions", min=1, max=100_000, help="Override the collisions per rally.")] = None,
    chunk_size: Annotated[int | None, typer.Option(
        "--chunk-size", min=1, help="Override the points per Dask task.")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
    force: Annotated[bool, typer.Option(
        "--force", help="Replace files in DIR that sweep did not write.")] = False,
) -> None:
    """Run a parameter sweep on Dask; write Parquet parts, print a summary, plot summary.png.

    Results are written per chunk as they arrive into DIR/parts/; rerunning the same command
    resumes (only missing chunks are computed). Exit 2 on a bad sweep file, on --plot keys
    that are not swept, or when DIR holds a different sweep.
    """
    from .._preload import preload
    from ..sweeps import check_packages

    # a missing package of the sweep extra is named before the solver loads or compiles;
    # whether a sweep without --cluster/--scheduler goes to a cluster is known later
    check_packages(cluster=scheduler is not None or cluster is True)
    # the summary figure's imports run while the sweep solves (an in-process sweep of a
    # few thousand rallies takes seconds; the imports most of one). The compiled solver is
    # not loaded ahead: the sweep's first batch loads the entry points it runs, and only
    # those (a rally needs two of the five)
    plotting = preload("matplotlib.figure", "matplotlib.backends.backend_agg")
    from rich.table import Table
    from rich.text import Text

    from ..figures.sweep_plots import default_axes, plot_heatmaps
    from ..sweeps import (
        SweepError,
        load_results,
        load_sweep,
        max_workers,
        output_folder,
        run_sweep,
        summarize,
    )

    if scheduler is None and workers > max_workers():
        raise InputError(f"--workers: at most {max_workers()} (the CPUs this process may use: "
                         f"more workers would only share them), got {workers}")
    try:
        spec = load_sweep(sweep_file, samples=samples, collisions=collisions,
                          chunk_size=chunk_size)
    except SweepError as exc:
        raise InputError(str(exc)) from None
    axes = ("scenario", *spec.axes)
    if plot is not None:
        for key in plot:
            if key not in axes:
                raise InputError(f"--plot: {key!r} is not a swept key (swept: "
                                 f"{', '.join(axes)})")
    if cluster is not None and scheduler is not None:
        raise InputError(f"--{'cluster' if cluster else 'in-process'}: not with --scheduler "
                         "(the sweep runs on that scheduler's cluster)")
    out_dir = _sweep_out(out, spec.name)
    try:
        folder = output_folder(out_dir, force)
        folder.check(["summary.png"])  # before the work, as every file of the sweep
    except OutputError as exc:
        raise InputError(str(exc)) from None
    try:
        run = run_sweep(spec, out_dir, scheduler=scheduler, progress=not quiet,
                        workers=workers, force=force,
                        in_process=None if cluster is None else not cluster)
    except SweepError as exc:
        raise InputError(str(exc)) from None
    x, y = plot if plot is not None else (None, None)
    try:  # only the columns the summary and the heatmaps need
        df = load_results(out_dir, columns=["scenario", *spec.axes, "ended", "survived",
                                            "attention_12", "attention_total"])
    except SweepError as exc:
        raise InputError(str(exc)) from None
    console = _console()
    table = Table(title=printable(f"sweep {spec.name}: {run.n_points} points in {run.n_chunks} "
                                  f"chunks ({len(run.computed)} computed, {len(run.skipped)} "
                                  f"resumed) in {run.seconds:.1f} s"), title_justify="left")
    for name in ("scenario", "points", "survival", "mean survived", "median attention 12"):
        table.add_column(name, justify="left" if name == "scenario" else "right")
    for row in summarize(df).itertuples(index=False):
        table.add_row(Text(printable(str(row.scenario))), str(row.points), f"{row.survival:.3f}",
                      f"{row.mean_survived:.2f}", f"{row.median_attention_12:.4g}")
    console.print(table)
    if plot is None:
        x, y = default_axes(df, spec.axes)
    plotting()
    fig = plot_heatmaps(df, x, y, title=f"{spec.name}: {len(df)} points")
    with folder.writing("summary.png") as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    console.print(printable(f"wrote {out_dir}/parts/ ({run.n_chunks} Parquet files), "
                            f"{out_dir}/sweep.json and {out_dir}/summary.png"))
