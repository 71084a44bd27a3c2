"""Command line interface: parse arguments, call the library, print or save its results.

``bimanual track TASK [--json] [--out FILE]`` solves the tracking attention problem (eq. 10)
for one task file (``.json``) or for every record of a batch (``.jsonl``, ``.parquet``,
``.arrow``; :mod:`bimanual.io.batchio`, solved column-wise).

Exit codes, shared by every command: 0 success (an *infeasible* task is a valid answer, not
an error), 2 bad input (one line on stderr naming the field), 1 unexpected failure (one line
on stderr, never a traceback). New commands are added as separate ``@app.command()``
functions decorated with :func:`guarded`, which enforces these codes.
"""

from __future__ import annotations

import codecs
import errno
import functools
import glob
import io
import json
import math
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, NoReturn, TypeVar

import click
import numpy as np
import typer

from ._safeio import (
    OutputError,
    OutputFile,
    Terminated,
    printable,
    raise_on_termination,
    received_signal,
    short,
)
from ._version import __version__
from .io.taskio import InputError, load_task
from .results import TABLE_II_COLLISIONS, AttentionResult, NotConvergedWarning, cli_message

if TYPE_CHECKING:  # rich is imported by the commands that print tables (start-up time)
    from rich.console import Console

__all__ = ["app", "main", "guarded", "dumps", "EXIT_OK", "EXIT_FAILURE", "EXIT_BAD_INPUT"]

#: seconds of Python-mode solving one ``bimanual rally`` may use while the solver is not
#: compiled (a shipped rally takes a few; compiling takes minutes)
RALLY_PYTHON_BUDGET_S = 30.0

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
#: stdout's reader went away (``bimanual ... | head``): no message and exit 1, as click
#: (which catches most of these itself) and rich do
EXIT_BROKEN_PIPE = 1

app = typer.Typer(
    name="bimanual",
    help="Two-layer attention optimization for bimanual coordination (Ting & Li).",
    no_args_is_help=True,
    add_completion=True,  # --install-completion / --show-completion (bash, zsh, fish, pwsh)
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help texts are plain: "[default: ...]" and "[random]" stay
)

F = TypeVar("F", bound=Callable[..., Any])

#: One line per command for ``bimanual --help`` (click cuts a longer first sentence at the
#: terminal's width, mid-sentence).
SUMMARIES: dict[str, str] = {
    "track": "Solve the tracking attention problem (eq. 10) for TASK.",
    "rally": "Simulate a rally with the two-layer controller (§V-C).",
    "stability": "Is a rally's collision map stable? (eigenvalues, basin)",
    "reproduce": "Reproduce the paper's tables, figures and report into DIR.",
    "sweep": "Sweep scenario keys over many rallies; Parquet and heatmaps.",
    "calibrate": "Fit the values the paper leaves out to Table II and §V-B.",
    "bench": "Time the solver against IPOPT and SLSQP (ratios, one run).",
    "scenarios": "List the shipped scenarios (§V-C), or print one's TOML file.",
    "scenarios show": "Print a shipped scenario's TOML file.",
}

#: Examples shown at the end of each command's ``--help``: (arguments after ``bimanual``,
#: what they do). Paths are those of a clone of the repository; every example parses
#: (tests/test_cli_docs.py).
EXAMPLES: dict[str, tuple[tuple[str, str], ...]] = {
    "track": (
        ("track src/bimanual/examples/task.json", "one task: a table"),
        ("track src/bimanual/examples/task.json --json", "the same as JSON"),
        ("track src/bimanual/examples/tasks.jsonl --out results.jsonl", "a batch, to a file"),
        ("track src/bimanual/examples/tasks.parquet --out results.parquet",
         "Parquet in and out (extra [io])"),
    ),
    "rally": (
        ("rally strong-coordination", "a shipped scenario (see 'bimanual scenarios')"),
        ("rally strong-coordination --collisions 12 --json", "Table II's 12, as JSON"),
        ("rally src/bimanual/examples/my-scenario.toml --animate rally.gif",
         "your own scenario, animated"),
    ),
    "stability": (
        ("stability weak-coordination", "the verdict and the eigenvalues"),
        ("stability strong-coordination --figure basin.png --grid 9", "with the basin"),
    ),
    "reproduce": (
        ("reproduce --out reproduce-out", "everything (tens of minutes on 2 cores)"),
        ("reproduce --out quick --no-animations --robustness 0", "the quick part"),
    ),
    "sweep": (
        ("sweep survival --samples 20 --collisions 12", "a shipped sweep, shortened"),
        ("sweep src/bimanual/sweeps/files/survival.toml --cluster --samples 9",
         "a sweep file (copy one to make your own), on a local Dask cluster"),
        ("sweep survival --scheduler tcp://host:8786", "on a running Dask scheduler"),
    ),
    "calibrate": (
        ("calibrate --out calib --budget 2 --popsize 5", "a short trial run"),
        ("calibrate --out calib --reading default --reading signed", "two readings"),
        ("calibrate --out calib --reading time-unit --objective hits",
         "the paper's time unit in the 1 m workspace, hits 2-12 constrained too"),
        ("calibrate --study --out study", "the whole study (hours of CPU, resumable)"),
    ),
    "bench": (
        ("bench --quick", "about a minute"),
        ("bench --out bench.json", "the full run, saved as JSON"),
    ),
    "scenarios": (
        ("scenarios", "the table of shipped scenarios"),
        ("scenarios --json", "the same as JSON"),
        ("scenarios show strong-coordination > mine.toml", "a copy to edit"),
    ),
    "scenarios show": (
        ("scenarios show strong-coordination", "print the file"),
        ("scenarios show strong-coordination > mine.toml", "a copy to edit"),
    ),
}


def _epilog(command: str) -> str:
    """The ``Examples:`` block of ``command``'s help (``\\b``: click keeps its lines)."""
    lines = [f"  # {what}\n  bimanual {args}" for args, what in EXAMPLES[command]]
    return "Examples:\n\n\b\n" + "\n".join(lines)


def _complete(names: list[str], incomplete: str, files: bool = True) -> list[str]:
    """Shell completion: the shipped ``names`` that start with ``incomplete``, then (with
    ``files``) the folders and .toml files that do."""
    out = [n for n in names if n.startswith(incomplete)]
    if files:
        try:
            out += sorted(str(p) + ("/" if p.is_dir() else "")
                          for p in Path().glob(f"{glob.escape(incomplete)}*")
                          if p.is_dir() or p.suffix == ".toml")[:200]
        except (OSError, ValueError):  # an unreadable folder, a NUL in the word
            pass
    return out


def _complete_scenario(incomplete: str) -> list[str]:
    """SCENARIO_OR_FILE: a shipped scenario name or a .toml file."""
    from .rally.scenarios import scenario_names

    return _complete(scenario_names(), incomplete)


def _complete_shipped(incomplete: str) -> list[str]:
    """NAME of ``scenarios show``: a shipped scenario name."""
    from .rally.scenarios import scenario_names

    return _complete(scenario_names(), incomplete, files=False)


def _complete_sweep(incomplete: str) -> list[str]:
    """SWEEP.toml: a shipped sweep name or a .toml file."""
    from .sweeps import sweep_names

    return _complete(sweep_names(), incomplete)


# ---------------------------------------------------------------- shared helpers


def _fail(message: str, code: int) -> NoReturn:
    """Print ``message`` as exactly one line on stderr (control characters escaped) and exit
    with ``code``."""
    line = printable(" ".join(str(message).split())) or "error"
    print(line, file=sys.stderr)
    raise typer.Exit(code)


def _internal(exc: BaseException) -> NoReturn:
    _fail(f"bimanual: internal error: {type(exc).__name__}: {exc}", EXIT_FAILURE)


def guarded(func: F) -> F:
    """Map :class:`InputError` to exit 2 and any other exception to exit 1, one line each."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except (typer.Exit, click.exceptions.Exit, click.ClickException, click.Abort,
                *_click_errors("Exit"), *_click_errors("ClickException"),
                *_click_errors("Abort")):
            raise
        except (InputError, OutputError) as exc:
            _fail(str(exc), EXIT_BAD_INPUT)
        except KeyboardInterrupt as exc:
            _quiet_interrupt()
            _fail(*_interrupted(exc))
        except BrokenPipeError:
            raise  # the reader of stdout went away: main() exits quietly
        except ImportError as exc:
            if _optional(exc):  # an optional dependency (the extras of pyproject.toml)
                _fail(_missing_module(exc) if isinstance(exc, ModuleNotFoundError)
                      else f"bimanual: {exc}", EXIT_BAD_INPUT)
            _internal(exc)
        except OSError as exc:
            if exc.errno not in _WRITE_ERRNOS:
                _internal(exc)
            _mute_stdout()
            _fail(f"bimanual: cannot write the output: {exc.strerror}", EXIT_FAILURE)
        except Exception as exc:  # the CLI never shows a traceback
            if received_signal() is not None:  # a signal's exception, changed by C code
                _quiet_interrupt()
                _fail(*_interrupted(_signal_exception(received_signal())))
            _internal(exc)

    return wrapper  # type: ignore[return-value]


#: errors of a write that failed for want of room or a device (``> /dev/full``, a full disk)
_WRITE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG}

#: the extra of pyproject.toml that installs each optional top-level module
_EXTRAS = {"distributed": "sweep", "dask": "sweep", "pyarrow": "io", "pandas": "tables",
           "casadi": "reference", "gymnasium": "env", "matplotlib": "", "numba": ""}


def _optional(exc: ImportError) -> bool:
    """An optional package is missing: a module of :data:`_EXTRAS`, or the package's own
    message for one (it names ``pip install``); anything else is an internal error."""
    if isinstance(exc, ModuleNotFoundError):
        return (exc.name or "").split(".")[0] in _EXTRAS
    return "pip install" in str(exc)


def _missing_module(exc: ModuleNotFoundError) -> str:
    """One line naming the missing module and the extra that installs it."""
    name = (exc.name or str(exc)).split(".")[0]
    extra = _EXTRAS.get(name)
    hint = f"pip install 'bimanual[{extra}]'" if extra else f"pip install {name}"
    return f"bimanual: this command needs the package '{short(name)}': {hint}"


def _mute_stdout() -> None:
    """Point file descriptor 1 at /dev/null, so that the interpreter's last flush of a
    failed stdout (a closed pipe, a full disk) prints nothing more."""
    if sys.stdout is not sys.__stdout__ or sys.__stdout__ is None:
        return  # stdout is redirected in process (tests, an embedding program): leave fd 1
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.__stdout__.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # pragma: no cover - nothing more can be done
        pass


def _g(value: float, spec: str) -> str:
    """``format(value, spec)`` for a table cell; ``n/a`` where it is not finite (the JSON
    output has ``null`` there), never ``nan``."""
    v = float(value)
    return format(v, spec) if math.isfinite(v) else "n/a"


_printable = printable  # a name from a user's file never sends terminal control sequences


def _signal_exception(signum: int | None) -> BaseException:
    import signal

    return KeyboardInterrupt() if signum in (None, signal.SIGINT) else Terminated(signum)


def _interrupted(exc: BaseException) -> tuple[str, int]:
    """The line and exit code of Ctrl-C (130) or of SIGTERM/SIGHUP (128 + the signal)."""
    if isinstance(exc, Terminated):
        return "bimanual: terminated", 128 + exc.signum
    return "bimanual: interrupted", 130


def _finite(obj: Any) -> Any:
    """Replace non-finite floats by ``None`` (JSON ``null``), recursively; messages get the
    command-line advice (:func:`bimanual.results.cli_message`)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, str):
        return cli_message(obj)
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def dumps(obj: Any) -> str:
    """One-line JSON, never ``NaN``/``Infinity`` (non-finite floats become ``null``)."""
    return json.dumps(_finite(obj), allow_nan=False)


def _quiet_interrupt() -> None:
    """After Ctrl-C: mute library loggers and warnings so only one line is printed."""
    import logging
    import warnings

    logging.disable(logging.CRITICAL)
    warnings.simplefilter("ignore")


#: Width of the tables when stdout is not a terminal (a file or a pipe): wide enough that
#: no column is cut (``> file`` keeps every digit); a terminal uses its own width.
_PLAIN_WIDTH = 10_000


class _Unpadded:
    """A text stream that drops the spaces before each line's end: off a terminal, rich pads
    a table's title to the table's width, which a file keeps as trailing blanks."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        return int(self._stream.write(_TRAILING_BLANKS.sub("", text)) or 0)

    def __getattr__(self, name: str) -> Any:  # flush, isatty, fileno, encoding, ...
        return getattr(self._stream, name)


_TRAILING_BLANKS = re.compile(r" +(?=\n)")


def _console() -> Console:
    from rich.console import Console

    if sys.stdout.isatty():
        return Console(highlight=False, markup=False, emoji=False)
    return Console(highlight=False, markup=False, emoji=False, width=_PLAIN_WIDTH,
                   file=_Unpadded(sys.stdout))


def _version(value: bool) -> None:
    if value:
        typer.echo(f"bimanual {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True, help="Print the version and exit.",
    )] = False,
) -> None:
    """Two-layer attention optimization for bimanual coordination (Ting & Li)."""
    import warnings

    # every command reports each solve's status itself (a table, JSON, a file)
    warnings.filterwarnings("ignore", category=NotConvergedWarning)
    warnings.showwarning = _warning_line


def _warning_line(message: Warning | str, category: type[Warning], filename: str,
                  lineno: int, file: Any = None, line: str | None = None) -> None:
    """A warning as one line on stderr (``bimanual: warning: ...``), never the source line
    Python would quote."""
    text = " ".join(str(message).split())
    print(printable(f"bimanual: warning: {text}"), file=sys.stderr)


# ---------------------------------------------------------------- track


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


def _horizon_list(text: str | None, option: str) -> list[int] | None:
    """``N,N,...`` of ``bimanual bench``: integers in 2..MAX_HORIZON (None when not given)."""
    from .attention.problems import MAX_HORIZON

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
    from .attention.batch import solve_arrays
    from .config import TaskArrays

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
    from ._gc import cyclic_gc_paused
    from .io import batchio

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

    from .io.batchio import _labels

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
    from .io.batchio import input_format

    if input_format(task) == "json":
        _track_one(task, as_json, out, force)
    else:
        _track_batch(task, as_json, out, force)


# ---------------------------------------------------------------- scenarios, rally, reproduce


def _scenario(name: str):
    from .rally.scenarios import ScenarioError, load_scenario

    try:
        return load_scenario(name)
    except ScenarioError as exc:
        raise InputError(str(exc)) from None


scenarios_app = typer.Typer(
    help="List the shipped scenarios (paper §V-C), or print one's TOML file.",
    short_help=SUMMARIES["scenarios"], epilog=_epilog("scenarios"),
    no_args_is_help=False, invoke_without_command=True, rich_markup_mode=None)
app.add_typer(scenarios_app, name="scenarios")


@scenarios_app.callback()
@guarded
def scenarios(
    ctx: typer.Context,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the list as JSON: one object with name, description, file.")] =
    False,
) -> None:
    """List the shipped scenarios (paper §V-C); 'bimanual scenarios show NAME' prints one."""
    if ctx.invoked_subcommand is not None:
        return
    from rich.table import Table
    from rich.text import Text

    from .rally.scenarios import load_scenario, scenario_names

    rows = [{"name": n, "description": load_scenario(n).description,
             "file": f"{n}.toml"} for n in scenario_names()]
    if as_json:
        print(dumps(rows))
        return
    table = Table(title="shipped scenarios (bimanual scenarios show NAME prints one)",
                  title_justify="left")
    for name in ("name", "description"):
        table.add_column(name)
    for row in rows:
        table.add_row(Text(row["name"]), Text(row["description"]))
    _console().print(table)


@scenarios_app.command("show", short_help=SUMMARIES["scenarios show"],
                        epilog=_epilog("scenarios show"))
@guarded
def scenarios_show(
    name: Annotated[str, typer.Argument(
        metavar="NAME", help="A shipped scenario name (see 'bimanual scenarios').",
        show_default=False, autocompletion=_complete_shipped)],
) -> None:
    """Print a shipped scenario's TOML file (copy it to make your own scenario)."""
    from .rally.scenarios import ScenarioError, scenario_text

    try:
        text = scenario_text(name)
    except ScenarioError as exc:  # an unknown name, with the closest shipped one
        raise InputError(f"scenario: {exc}") from None
    buf = getattr(sys.stdout, "buffer", None)
    if buf is None:  # an in-process text stream (tests)
        sys.stdout.write(text)
        return
    sys.stdout.flush()  # the file as it is, in UTF-8 (the encoding of TOML) whatever the
    buf.write(text.encode("utf-8"))  # terminal's: ``> my.toml`` is an exact copy
    buf.flush()


#: the scenario argument of ``rally`` and ``stability``
_ScenarioArgument = Annotated[str, typer.Argument(
    metavar="SCENARIO_OR_FILE", help="A shipped scenario name or a TOML file.",
    show_default=False, autocompletion=_complete_scenario)]


@app.command(short_help=SUMMARIES["rally"], epilog=_epilog("rally"))
@guarded
def rally(
    scenario: _ScenarioArgument,
    collisions: Annotated[int | None, typer.Option(
        "--collisions", min=1, max=100_000, help="Override the number of collisions.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the rally as JSON.")] = False,
    animate: Annotated[str | None, typer.Option(
        "--animate", metavar="OUT.gif", help="Write an animation of the rally.")] = None,
    force: Annotated[bool, typer.Option(
        "--force", help="Replace OUT.gif even if rally did not write it.")] = False,
) -> None:
    """Simulate a multi-collision rally with the two-layer controller (paper §V-C); a
    juggling scenario (juggle-2, juggle-3, a file with [juggling]) juggles several balls."""
    from rich.table import Table

    from .rally.juggling import is_juggling
    from .rally.simulator import simulate_rally

    if is_juggling(scenario):
        _rally_juggling(scenario, collisions, as_json, animate, force)
        return
    cfg = _scenario(scenario)
    gif = None
    if animate is not None:  # checked before simulating; "" is an error, not "no animation"
        gif = OutputFile(animate, "rally", option="--animate", suffix=".gif", force=force)
    from .attention.solver import python_budget

    # one rally solves 40-odd small tasks: as Python (seconds) until the solver is compiled
    with python_budget(RALLY_PYTHON_BUDGET_S):
        res = simulate_rally(cfg, collisions=collisions)
    if gif is not None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )
        from rich.text import Text

        from .figures.animation import animate_rally

        err = Console(stderr=True)
        with Progress(TextColumn("animation {task.description}", markup=False), BarColumn(),
                      MofNCompleteColumn(), TextColumn("frames"), TimeElapsedColumn(),
                      console=err, transient=True, disable=not err.is_terminal) as bar:
            job = bar.add_task(printable(cfg.name), total=len(res.trajectory["t"]))
            with gif.writing() as tmp:
                animate_rally(res, tmp, progress=lambda done, total, stage: bar.update(
                    job, completed=done, total=total))
        err.print(Text(f"wrote {printable(animate)}"))
    if as_json:
        print(dumps(res.to_dict()))
        return
    console = _console()
    table = Table(title=_printable(f"{cfg.name}: {res.ended} ({cli_message(res.message)})"),
                  title_justify="left")
    coupled = cfg.coupling_strength != 0.0  # both inputs (docs/coupling.md)
    names = ["i", "side", "attention q_p'q_p", "q_v[N]", "q_hat", "control r u'u"]
    names += ["idle r_L u_L'u_L", "idle dx_p[N] (m)"] if coupled else []
    for name in [*names, "E (m)", "dx_p (m)", "status"]:
        table.add_column(name, justify="right")
    for c in res.collisions:
        idle = [_g(c.idle_control_cost, ".4g"), _g(c.idle_displacement, ".3g")]
        table.add_row(str(c.index), c.side, _g(c.attention_cost, ".4g"),
                      _g(c.velocity_attention, ".4g"), _g(c.estimated_next_attention, ".4g"),
                      _g(c.control_cost, ".4g"), *(idle if coupled else []),
                      _g(c.error, ".3g"), _g(c.paddle_movement, ".3g"), c.status)
    console.print(table)
    first = min(TABLE_II_COLLISIONS, len(res.collisions))
    t = res.totals(first)
    idle_sum = sum(c.idle_control_cost for c in res.collisions[:first])
    console.print(f"sums over the first {first} collisions (Table II uses "
                  f"{TABLE_II_COLLISIONS}): attention "
                  f"{_g(t['attention'], '.4g')}, control {_g(t['control'], '.4g')}"
                  + (f" (receiving hands) + {_g(idle_sum, '.4g')} (idle hands); coupling "
                     f"strength {cfg.coupling_strength:g}, idle paddle {cfg.coupling_idle}"
                     if coupled else ""))


def _rally_juggling(scenario: str, collisions: int | None, as_json: bool,
                    animate: str | None, force: bool) -> None:
    """``bimanual rally`` for a juggling scenario (docs/juggling.md): one row per hit."""
    from rich.table import Table

    from .attention.solver import python_budget
    from .rally.juggling import load_juggling, simulate_juggling
    from .rally.scenarios import ScenarioError

    try:
        cfg = load_juggling(scenario)
    except ScenarioError as exc:
        raise InputError(f"scenario: {exc}") from None
    gif = None
    if animate is not None:  # checked before simulating
        gif = OutputFile(animate, "rally", option="--animate", suffix=".gif", force=force)
    with python_budget(RALLY_PYTHON_BUDGET_S):
        res = simulate_juggling(cfg, collisions=collisions)
    if gif is not None:
        from rich.console import Console
        from rich.text import Text

        from .figures.juggling import animate_juggling

        with gif.writing() as tmp:
            animate_juggling(res, tmp)
        Console(stderr=True).print(Text(f"wrote {printable(animate)}"))
    if as_json:
        print(dumps(res.to_dict()))
        return
    console = _console()
    table = Table(title=_printable(f"{cfg.name} ({cfg.balls} balls): {res.ended} "
                                   f"({cli_message(res.message)})"), title_justify="left")
    for name in ("i", "ball", "side", "step", "attention q'q", "q_v", "q_hat",
                 "control r u'u", "E (m)", "plans", "status"):
        table.add_column(name, justify="right")
    for c in res.collisions:
        table.add_row(str(c["index"]), str(c["ball"]), c["side"], str(c["step"]),
                      _g(c["attention_cost"], ".4g"), _g(c["velocity_attention"], ".4g"),
                      _g(c["estimated_next_attention"], ".4g"), _g(c["control_cost"], ".4g"),
                      _g(c["error"], ".3g"), str(c["plans"]), c["status"])
    console.print(table)
    t = res.totals()
    console.print(f"totals: attention {_g(t['attention'], '.4g')}, control "
                  f"{_g(t['control'], '.4g')}")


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
    from .studies.stability import MAX_IMPLICIT_DIMS, analyze, implicit_dims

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
        from .figures.plotting import save_figure
        from .figures.stability_plots import basin_grid, plot_stability
        from .studies.stability import basin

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

    from .studies.reproduce import check_out
    from .studies.reproduce import reproduce as run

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


# ---------------------------------------------------------------- sweep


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
    from ._preload import preload
    from .sweeps import check_packages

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

    from .figures.sweep_plots import default_axes, plot_heatmaps
    from .sweeps import (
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


# ---------------------------------------------------------------- calibrate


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

    from .studies.calibrate import CalibrationError
    from .studies.calibrate import calibrate as run

    bar = None
    jobs: dict[str, Any] = {}
    progress_cb = None
    from .studies.calibrate import resolve_reading

    if only and not study:
        raise InputError("--only: names fits of the study's plan; it needs --study")
    for spec in reading or ("default",):  # before a progress bar is drawn
        try:
            resolve_reading(spec)
        except CalibrationError as exc:
            raise InputError(str(exc)) from None
    if not quiet:
        from ._progress import counting_bar

        bar = counting_bar("{task.description:<34}", "{task.fields[best]}")

        def progress_cb(call: int, calls: int | None, stage: str) -> None:
            if not bar.live.is_started:  # drawn at the first progress, so that a bad --out
                bar.start()  # or reading stays one line on stderr (no empty bar before it)
            label, _, best = stage.partition(": ")  # "<fit>: best <objective>"
            if call == 1 or label not in jobs:  # a new fit (or a new reading's)
                jobs[label] = bar.add_task(label, total=calls, best="")
            bar.update(jobs[label], completed=min(call, calls or call), best=best)
    if study:
        from .studies.calibration_study import SINGLE_GENERATIONS, STUDY_READINGS, run_study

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


# ---------------------------------------------------------------- bench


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

    from .bench.suite import FULL, SIZE_FACTOR, run_benchmarks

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


def _compile_notice(message: str) -> None:
    print(f"bimanual: {message}", file=sys.stderr, flush=True)


def _click_errors(name: str) -> tuple[type[BaseException], ...]:
    """``name`` from click and from the copy of click that recent typer versions bundle."""
    import importlib

    mods = [click.exceptions]
    try:
        mods.append(importlib.import_module("typer._click.exceptions"))
    except ImportError:
        pass
    return tuple({getattr(m, name) for m in mods if hasattr(m, name)})


#: click >= 8.2 raises this for a bare ``bimanual`` (no_args_is_help); older click exits 0
_NO_ARGS_HELP = _click_errors("NoArgsIsHelpError")
_USAGE_ERROR = _click_errors("UsageError")
_CLICK_ERROR = _click_errors("ClickException")
_ABORT = (*_click_errors("Abort"), KeyboardInterrupt)


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point (``bimanual``); ``argv`` defaults to ``sys.argv[1:]``.

    Usage errors (an unknown option, ``--collisions 0``) print one line on stderr and exit
    2, like every other bad input; ``sys.exit`` is called with the command's exit code.
    """
    from .attention.solver import on_compile

    if sys.stdout is None:  # started with stdout closed (``>&-``): nothing could be printed
        print("bimanual: standard output is closed", file=sys.stderr)
        sys.exit(EXIT_FAILURE)
    on_compile(_compile_notice)  # "compiling the solver once, up to about N minutes"
    _lenient_stdout()
    try:
        with raise_on_termination():  # SIGTERM/SIGHUP unwind like Ctrl-C (no temporaries)
            code = _run(argv)
    except BrokenPipeError:  # ``| head``: the reader has all it wanted
        _mute_stdout()
        code = EXIT_BROKEN_PIPE
    except OSError as exc:  # ``--help > /dev/full``: outside the commands' own guard
        if exc.errno not in _WRITE_ERRNOS:
            raise
        _mute_stdout()
        print(f"bimanual: cannot write the output: {exc.strerror}", file=sys.stderr)
        code = EXIT_FAILURE
    if argv is None:  # the console script: its process ends here
        _leave_heap_to_the_os()
    sys.exit(code if isinstance(code, int) else EXIT_OK)


def _leave_heap_to_the_os() -> None:
    """Keep the objects alive now out of the interpreter's collections at shutdown.

    Every output is written and closed by now. Shutting down, the interpreter runs the
    cyclic collector several times over every object still alive (numba's and llvmlite's
    registries, pandas, matplotlib, a sweep's results): about half a second of CPU after a
    sweep, only to find memory that the operating system takes back at exit anyway
    (``benchmarks/README.md``, "bimanual sweep start-up"). :func:`gc.freeze` moves them to
    the collector's permanent generation: ``atexit`` handlers run as usual, and so does every
    destructor that reference counting reaches while the modules are torn down; only objects
    held by reference cycles are left to the exit."""
    import gc

    gc.freeze()


def _given_twice(cmd: Any, argv: list[str]) -> str | None:
    """The usage error of an option that takes one value given twice (``--out a --out b``:
    click would keep the last silently), or None; ``cmd`` is the app's click command."""
    path, i = ["bimanual"], 0
    while hasattr(cmd, "commands") and i < len(argv):  # descend to the command run
        arg = argv[i]
        i += 1
        if arg == "--":
            return None
        if arg.startswith("-"):
            continue  # the root's own flags (--version, --help)
        sub = cmd.commands.get(arg)
        if sub is None:
            return None  # click reports an unknown command
        cmd, path = sub, [*path, arg]
    single = {}
    for param in getattr(cmd, "params", ()):
        if (getattr(param, "param_type_name", "") == "option" and not param.multiple
                and not param.count and not param.is_flag):
            for name in (*param.opts, *param.secondary_opts):
                single[name] = param
    seen: set[str] = set()
    while i < len(argv):
        arg = argv[i]
        i += 1
        if arg == "--":
            break
        name, eq, _ = arg.partition("=")
        param = single.get(name)
        if param is None:
            continue
        if not eq:
            i += param.nargs  # its value(s), whatever they look like
        if param.name in seen:
            where = " ".join(path)
            return (f"{where}: option '{name}' is given twice; give it once (see "
                    f"'{where} --help')")
        seen.add(param.name)
    return None


def _usage_words(exc: Any) -> str:
    """A usage error's message; a bad option value in our words (``'--collisions': must be
    >= 1, got 0``) where typer checked it with pydantic (``Input should be ...``)."""
    cause, param = exc.__cause__, getattr(exc, "param", None)
    errors = getattr(cause, "errors", None)
    if param is None or not callable(errors):
        return str(exc.format_message())
    from ._schema import file_words

    try:
        first = dict(errors()[0])
        name = "/".join(f"'{o}'" for o in param.opts) or f"'{param.name}'"
    except Exception:  # pragma: no cover - another typer's errors: click's own message
        return str(exc.format_message())
    value = first.pop("input", None)
    shown = value if isinstance(value, str) and value.strip() else repr(value)
    return f"{name}: {file_words(first)}, got {_printable(short(shown))}"


def _lenient_stdout() -> None:
    """Text that stdout's encoding cannot represent (``PYTHONIOENCODING=ascii``, a Latin-1
    terminal) is printed escaped (``\\xe4``), as Python does on stderr, instead of failing
    the command with ``UnicodeEncodeError``."""
    out = sys.stdout
    if (isinstance(out, io.TextIOWrapper) and out.errors == "strict"
            and codecs.lookup(out.encoding).name != "utf-8"):
        out.reconfigure(errors="backslashreplace")


def _run(argv: list[str] | None) -> int | Any:
    """Run the app; usage errors and Ctrl-C become one line on stderr and an exit code."""
    import typer.main

    command = typer.main.get_command(app)  # built once: for the check and for the run
    twice = _given_twice(command, sys.argv[1:] if argv is None else argv)
    if twice is not None:
        print(twice, file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        with np.errstate(all="ignore"):  # overflow in extreme inputs: results say so
            code = command(args=argv, prog_name="bimanual", standalone_mode=False)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's last flush
    except _NO_ARGS_HELP as exc:
        click.echo(exc.ctx.get_help())
        sys.stdout.flush()
        code = EXIT_OK
    except _USAGE_ERROR as exc:
        where = exc.ctx.command_path if exc.ctx is not None else "bimanual"
        hint = f" (see '{where} --help')"
        print(" ".join(f"{where}: {_usage_words(exc)}{hint}".split()), file=sys.stderr)
        code = EXIT_BAD_INPUT
    except _CLICK_ERROR as exc:
        print(" ".join(f"bimanual: {exc.format_message()}".split()), file=sys.stderr)
        code = exc.exit_code
    except _ABORT as exc:
        _quiet_interrupt()
        line, code = _interrupted(exc)
        print(line, file=sys.stderr)
    return code


if __name__ == "__main__":  # pragma: no cover
    main()
