"""``bimanual stability`` and ``bimanual reproduce``: a rally's collision map (eigenvalues,
basin) and the paper's tables, figures and report."""

from __future__ import annotations

import math
from typing import Annotated

import typer

from .._safeio import OutputFile, printable
from ..io.taskio import InputError
from ._shared import SUMMARIES, _console, _epilog, app, dumps, guarded
from .rally import _scenario, _ScenarioArgument


@app.command(short_help=SUMMARIES["stability"], epilog=_epilog("stability"))
@guarded
def stability(
    scenario: _ScenarioArgument,
    collisions: Annotated[int, typer.Option(
        "--collisions", min=4, max=5000,
        help="Collisions simulated before the return map is linearised.")] = 200,
    as_json: Annotated[bool, typer.Option("--json", help="Print the analysis as JSON.")] =
    False,
    figure: Annotated[str | None, typer.Option(
        "--figure", metavar="OUT.png",
        help="Write the eigenvalues and the basin of attraction (ball velocity x ball "
             "position, batched rallies) as a PNG.")] = None,
    grid: Annotated[int, typer.Option(
        "--grid", min=2, max=200, help="Basin grid points per axis (with --figure).")] = 15,
    force: Annotated[bool, typer.Option(
        "--force", help="Replace OUT.png even if stability did not write it.")] = False,
) -> None:
    """Stability of the rally's collision map: settled set, Jacobian, eigenvalues, verdict."""
    from ..studies.stability import MAX_IMPLICIT_DIMS, analyze, implicit_dims

    cfg = _scenario(scenario)
    if implicit_dims(cfg) > MAX_IMPLICIT_DIMS:
        raise InputError(f"{scenario}: key 'attention_dims': the stability analysis "
                         f"differentiates the plan in its {implicit_dims(cfg)} attention "
                         f"weights; at most {MAX_IMPLICIT_DIMS} (set attention_dims to "
                         f"truncate the horizon {cfg.horizon})")
    png = None
    if figure is not None:
        png = OutputFile(figure, "stability", option="--figure", suffix=".png", force=force)
    res = analyze(cfg, collisions=collisions)
    if png is not None:
        from ..figures.plotting import save_figure
        from ..figures.stability_plots import basin_grid, plot_stability
        from ..studies.stability import basin

        v, y = basin_grid(cfg, grid)
        fig = plot_stability(res, basin(cfg, v, y, collisions=60))
        with png.writing() as tmp:  # an unwritable place is exit 2, not a traceback
            save_figure(fig, tmp)
    if as_json:
        print(dumps(res.to_dict()))
        return
    from rich.table import Table

    console = _console()
    d = res.to_dict()
    console.print(printable(f"{cfg.name}: verdict {res.verdict} (simulation: "
                            f"{res.simulated_verdict}); {res.regime}"))
    def num(x: float, fmt: str) -> str:
        return format(x, fmt) if math.isfinite(x) else "n/a"

    console.print(f"linearised after {res.linearised_at} of {res.survived} hits ({res.ended});"
                  f" transverse spectral radius {num(res.spectral_radius, '.6g')} per return "
                  f"map (simulated {num(res.simulated_rate, '.6g')}); drift "
                  f"{num(res.drift, '.3g')} m/collision (its rate per return map "
                  f"{num(res.drift_rate, '.4g')}); implicit vs finite-difference "
                  f"Jacobian {num(res.jacobian_error, '.2g')}")
    table = Table(title="eigen-directions of the return map (two collisions)",
                  title_justify="left")
    for name in ("eigenvalue", "|λ|", "kind", "period (collisions)", "mainly"):
        table.add_column(name, justify="right")
    for e in d["directions"]:
        re_, im = e["eigenvalue"]
        per = e["period_collisions"]
        table.add_row(f"{re_:.5g}{im:+.3g}i", f"{e['modulus']:.5g}", e["kind"],
                      "" if per is None else f"{per:.3g}", ", ".join(e["dominant"]))
    console.print(table)
    console.print(f"settled set: {d['settled_set']['description']}")
    for note in res.notes:
        console.print(f"note: {note}")


@app.command(short_help=SUMMARIES["reproduce"], epilog=_epilog("reproduce"))
@guarded
def reproduce(
    out: Annotated[str, typer.Option("--out", metavar="DIR", help="Output directory.")] =
    "reproduce-out",
    no_animations: Annotated[bool, typer.Option(
        "--no-animations", help="Skip the GIF animations (the slow part).")] = False,
    robustness: Annotated[int, typer.Option(
        "--robustness", min=0, help="Random starts per scenario around the shipped initial "
        "conditions and around each further set, 100 collisions each (0 skips the robustness "
        "claim and the estimate study's random starts).")] = 1000,
    force: Annotated[bool, typer.Option(
        "--force", help="Overwrite files in DIR that reproduce did not write.")] = False,
    no_coupling: Annotated[bool, typer.Option(
        "--no-coupling", help="Skip the coupled-actuators study (beyond the paper).")] =
    False,
    no_juggling: Annotated[bool, typer.Option(
        "--no-juggling", help="Skip the juggling study (several balls).")] = False,
) -> None:
    """Reproduce every result of the paper into DIR: tables, figures, data, report.

    Files are written atomically; a file in DIR that an earlier run did not write (or that
    was changed since) is never overwritten without --force (exit 2 before any work).
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table
    from rich.text import Text

    from ..studies.reproduce import check_out
    from ..studies.reproduce import reproduce as run

    check_out(out, animations=not no_animations, robustness_count=robustness, force=force,
              coupling=not no_coupling, juggling=not no_juggling)
    with Progress(TextColumn("{task.description:<40}"), BarColumn(), TimeElapsedColumn(),
                  console=Console(stderr=True)) as bar:
        job = bar.add_task("starting", total=None)
        summary = run(out, animations=not no_animations, robustness_count=robustness,
                      force=force, coupling=not no_coupling, juggling=not no_juggling,
                      progress=lambda done, total, stage: bar.update(
                          job, description=stage, completed=done, total=total))
    held = sum(c.held is True for c in summary.claims)
    console = _console()
    table = Table(title=f"claims of the paper: {held} of {len(summary.claims)} held",
                  title_justify="left")
    table.add_column("claim")
    table.add_column("verdict")
    for c in summary.claims:
        table.add_row(Text(c.text), Text(c.verdict, style={"held": "green", "not held": "red"}
                                         .get(c.verdict, "yellow")))
    console.print(table)
    console.print(printable(f"wrote {len(summary.files)} files into {summary.out}/ in "
                            f"{summary.seconds:.1f} s (see REPORT.md and report.html)"))
