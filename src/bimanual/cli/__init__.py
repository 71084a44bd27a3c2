"""Command line interface: parse arguments, call the library, print or save its results.

``bimanual track TASK [--json] [--out FILE]`` solves the tracking attention problem (eq. 10)
for one task file (``.json``) or for every record of a batch (``.jsonl``, ``.parquet``,
``.arrow``; :mod:`bimanual.io.batchio`, solved column-wise).

Exit codes, shared by every command: 0 success (an *infeasible* task is a valid answer, not
an error), 2 bad input (one line on stderr naming the field), 1 unexpected failure (one line
on stderr, never a traceback). New commands are added as separate ``@app.command()``
functions decorated with :func:`guarded`, which enforces these codes.

One module per command group registers its commands on :data:`app`
(:mod:`~bimanual.cli._shared`): :mod:`~bimanual.cli.track`, :mod:`~bimanual.cli.rally`
(``scenarios``, ``rally``), :mod:`~bimanual.cli.studies` (``stability``, ``reproduce``),
:mod:`~bimanual.cli.sweep`, :mod:`~bimanual.cli.calibrate`, :mod:`~bimanual.cli.bench`.
Each imports the library it calls inside the command, so that ``bimanual --help`` starts
fast. This module is the entry point, :func:`main`.
"""

from __future__ import annotations

import codecs
import io
import sys
from typing import Any

import click
import numpy as np

from .._safeio import raise_on_termination, short
from ._shared import (
    _ABORT,
    _CLICK_ERROR,
    _NO_ARGS_HELP,
    _USAGE_ERROR,
    _WRITE_ERRNOS,
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_FAILURE,
    EXIT_OK,
    _interrupted,
    _mute_stdout,
    _printable,
    _quiet_interrupt,
    app,
    dumps,
    guarded,
)

# the commands, each registered on ``app`` when its module is imported, in the order
# ``bimanual --help`` lists them
# isort: off
from . import track  # noqa: F401
from . import rally  # noqa: F401
from . import studies  # noqa: F401
from . import sweep  # noqa: F401
from . import calibrate  # noqa: F401
from . import bench  # noqa: F401
# isort: on
from .rally import RALLY_PYTHON_BUDGET_S as RALLY_PYTHON_BUDGET_S

__all__ = ["app", "main", "guarded", "dumps", "EXIT_OK", "EXIT_FAILURE", "EXIT_BAD_INPUT"]


def _compile_notice(message: str) -> None:
    print(f"bimanual: {message}", file=sys.stderr, flush=True)



def main(argv: list[str] | None = None) -> None:
    """Console-script entry point (``bimanual``); ``argv`` defaults to ``sys.argv[1:]``.

    Usage errors (an unknown option, ``--collisions 0``) print one line on stderr and exit
    2, like every other bad input; ``sys.exit`` is called with the command's exit code.
    """
    from ..attention.solver import on_compile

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
    from .._schema import file_words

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
