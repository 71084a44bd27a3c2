"""Exceptions of bimanual. Caller mistakes raise; non-convergence is reported in results."""

from __future__ import annotations

__all__ = ["BimanualError", "CompileWarning", "DimensionError", "TaskError"]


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
