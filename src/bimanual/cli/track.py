"""``bimanual track``: the tracking attention problem (eq. 10) of one task file or of
every record of a batch file."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import typer

from .._safeio import OutputFile, printable, short
from ..io.taskio import InputError, load_task
from ..results import AttentionResult, cli_message
from ._shared import EXIT_BAD_INPUT, SUMMARIES, _console, _epilog, _fail, _g, app, dumps, guarded

if TYPE_CHECKING:  # rich is imported by the commands that print tables (start-up time)
    from rich.console import Console


def _summary(result: AttentionResult, console: Console) -> None:
    from rich.table import Table
    from rich.text import Text

    head = Table.grid(padding=(0, 2))
    head.add_column(style="bold")
    head.add_column()
    head.add_row("status", result.status.label)
    head.add_row("cost", f"{result.cost:.6g}  (q_p^T q_p)")
    head.add_row("error", f"{result.error:.6g} m  (E at the collision)")
    head.add_row("iterations", str(result.iterations))
    console.print(head)
    steps = Table(title="attention per step", title_justify="left")
    for name in ("t", "q_p[t]", "x_p[t] (m)", "u[t-1]"):
        steps.add_column(Text(name), justify="right")
    for i, (q, x, u) in enumerate(zip(result.attention, result.paddle_position,
                                      result.control, strict=True)):
        steps.add_row(str(i + 2), _g(q, ".6g"), _g(x, ".6g"), _g(u, ".6g"))
    console.print(steps)
    console.print(Text(cli_message(result.message)))




def _not_the_input(out: str, source: str) -> None:
    """Refuse ``--out`` naming the input file itself (it would be replaced by the results)."""
    try:
        same = os.path.samefile(out, source)
    except (OSError, ValueError):
        same = False
    if same:
        raise InputError(f"--out: '{short(out)}' is the input file {short(source)!r}; write "
                         "the results to another file")


def _solve_one(path: str) -> AttentionResult:
    """The one task of a ``.json`` file, solved as a batch of one: the same path as each
    record of a ``.jsonl`` batch (:func:`bimanual.attention.batch.solve_arrays`), so the
    same task gives the same result in either file."""
    from ..attention.batch import solve_arrays
    from ..config import TaskArrays

    return solve_arrays(TaskArrays.from_tasks([load_task(path)])).result(0)


def _track_one(path: str, as_json: bool, out: str | None, force: bool) -> None:
    if out is not None and Path(out).suffix.lower() != ".json":
        raise InputError(f"--out: a .json task has one result, written as JSON: give a path "
                         f"ending in .json, got '{short(out, 200)}' (batches: .jsonl, "
                         ".parquet, .arrow)")
    target = None
    if out is not None:
        _not_the_input(out, path)
        target = OutputFile(out, "track", option="--out", force=force)
    result = _solve_one(path)
    if target is not None:
        target.write_bytes((dumps(result.to_dict()) + "\n").encode())
    if as_json:
        print(dumps(result.to_dict()))
    elif out is None:
        _summary(result, _console())


def _track_batch(path: str, as_json: bool, out: str | None, force: bool) -> None:
    """A batch file: every record gets one result (or its error) in record order."""
    from .._gc import cyclic_gc_paused
    from ..io import batchio

    target = None
    if out is not None:
        if batchio.output_format(out) != "jsonl":
            batchio.require_pyarrow("--out")  # before anything is solved
        _not_the_input(out, path)
        target = OutputFile(out, "track", option="--out", force=force)
    with cyclic_gc_paused():  # tens of thousands of small objects, none cyclic
        solved = batchio.solve_table(batchio.read_tasks(path))
        text = batchio.jsonl_bytes(solved) if as_json or (
            out is not None and batchio.output_format(out) == "jsonl") else None
        if target is not None:
            target.write(batchio.results_writer(out, solved, text))
        if as_json:
            sys.stdout.flush()
            sys.stdout.buffer.write(text)
            sys.stdout.flush()
        elif out is not None:
            table = solved.table
            print(f"wrote {len(table)} records ({len(table) - len(table.errors)} solved, "
                  f"{len(table.errors)} invalid) to {printable(out)}")
        else:
            _batch_table(solved)
    summary = batchio.summary_line(solved)
    if summary is not None:
        _fail(summary, EXIT_BAD_INPUT)


def _batch_table(solved: Any) -> None:
    from rich.table import Table
    from rich.text import Text

    from ..io.batchio import _labels

    table = solved.table
    rows: list[tuple[int, tuple[str, ...]]] = []
    for idx, batch in solved.groups:
        peaks = batch.attention.max(axis=1) if batch.attention.shape[1] else np.zeros(len(idx))
        labels = _labels(batch)
        for j, i in enumerate(idx.tolist()):
            rows.append((i, (str(table.numbers[i]), labels[j], _g(batch.cost[j], ".6g"),
                             _g(batch.error[j], ".4g"), str(batch.iterations[j]),
                             _g(peaks[j], ".4g"))))
    for i, err in table.errors.items():
        rows.append((i, (str(table.numbers[i]), "invalid", "", "", "", printable(err.message))))
    rows.sort(key=lambda r: r[0])
    out = Table(title=printable(f"{table.source}: {len(table)} tasks"), title_justify="left")
    for name in ("line", "status", "cost", "error (m)", "iter", "max q / message"):
        left = name.startswith(("status", "max"))
        out.add_column(Text(name), justify="left" if left else "right")
    for _, cells in rows:
        out.add_row(*cells[:5], Text(cells[5]))
    _console().print(out)


@app.command(short_help=SUMMARIES["track"], epilog=_epilog("track"))
@guarded
def track(
    task: Annotated[str, typer.Argument(
        metavar="TASK", help="Task file: .json (one task), or a batch: .jsonl (one task per "
        "line), .parquet or .arrow (one task per row).", show_default=False,
    )],
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the result as JSON (one object per line for a batch).",
    )] = False,
    out: Annotated[str | None, typer.Option(
        "--out", metavar="FILE", help="Also write the results to FILE (.jsonl, .parquet or "
        ".arrow; .json for a .json task), atomically.", show_default=False,
    )] = None,
    force: Annotated[bool, typer.Option(
        "--force", help="Replace FILE even if track did not write it.")] = False,
) -> None:
    """Solve the tracking attention problem (eq. 10) for TASK.

    Exit 0 for optimal and infeasible results alike; exit 2 on bad input. A batch gets one
    result per record, in order (blank lines skipped); an invalid record gets
    {"line": n, "status": "invalid", "message": ...}, every valid one is solved, and the
    command then exits 2 with one line on stderr counting the invalid records.
    """
    from ..io.batchio import input_format

    if input_format(task) == "json":
        _track_one(task, as_json, out, force)
    else:
        _track_batch(task, as_json, out, force)
