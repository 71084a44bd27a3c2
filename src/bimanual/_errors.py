"""Exceptions of bimanual. Caller mistakes raise; non-convergence is reported in results."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["BimanualError", "CompileWarning", "DimensionError", "TaskError", "did_you_mean"]


class BimanualError(Exception):
    """Base class of every error raised on purpose by bimanual."""


class DimensionError(BimanualError, ValueError):
    """An array has the wrong shape; the message names the argument."""


class TaskError(BimanualError, ValueError):
    """A field of a task, a configuration or a scenario is invalid.

    ``field`` names it (the dotted key as the user writes it, e.g. ``paddle.position``, or
    ``name[i]`` for entry ``i`` of a column) and ``detail`` says what is allowed. The message
    reads ``<field>: <detail>``, or ``<record>.<field> <detail>`` for a field of a library
    record (``SolverOptions.tolerance must be in (0, 1), got 2``)."""

    def __init__(self, field: str, message: str, record: str | None = None) -> None:
        self.field = field
        self.detail = message
        self.record = record
        super().__init__(f"{record}.{field} {message}" if record else f"{field}: {message}")


class CompileWarning(UserWarning):
    """The compiled solver is being built (once; numba caches it on disk). Shown once per
    process; silence it with ``warnings.filterwarnings("ignore", category=CompileWarning)``."""


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the choice closest to a misspelled ``word`` (difflib's
    ratio at least 0.6, as Python's own suggestions), else ``""``: the hint at the end of a
    message naming an unknown key or name."""
    import difflib

    close = difflib.get_close_matches(str(word), list(dict.fromkeys(choices)), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""
