"""What every command of the command line shares: the app and its help texts, the exit
codes and :func:`guarded`, which enforces them (one line on stderr, never a traceback), JSON
without ``NaN``, and the console the tables are printed on."""

from __future__ import annotations

import errno
import functools
import glob
import json
import math
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, NoReturn, TypeVar

import click
import typer

from .._safeio import OutputError, Terminated, printable, received_signal, short
from .._version import __version__
from ..io.taskio import InputError
from ..results import NotConvergedWarning, cli_message

if TYPE_CHECKING:  # rich is imported by the commands that print tables (start-up time)
    from rich.console import Console

__all__ = ["app", "guarded", "dumps", "EXIT_OK", "EXIT_FAILURE", "EXIT_BAD_INPUT"]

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
    from ..rally.scenarios import scenario_names

    return _complete(scenario_names(), incomplete)


def _complete_shipped(incomplete: str) -> list[str]:
    """NAME of ``scenarios show``: a shipped scenario name."""
    from ..rally.scenarios import scenario_names

    return _complete(scenario_names(), incomplete, files=False)


def _complete_sweep(incomplete: str) -> list[str]:
    """SWEEP.toml: a shipped sweep name or a .toml file."""
    from ..sweeps import sweep_names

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
