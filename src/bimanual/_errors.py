"""Exceptions of bimanual. Caller mistakes raise; non-convergence is reported in results."""

from __future__ import annotations

import contextlib
import contextvars
import warnings
from collections.abc import Iterable, Iterator

__all__ = ["BimanualError", "CompileWarning", "DimensionError", "TaskError", "did_you_mean",
           "silenced", "warn"]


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


#: the categories of bimanual's own warnings silenced in the current thread or task
_SILENCED: contextvars.ContextVar[tuple[type[Warning], ...]] = contextvars.ContextVar(
    "bimanual_silenced", default=())


@contextlib.contextmanager
def silenced(*categories: type[Warning]) -> Iterator[None]:
    """Within the block, and in the current thread (or asyncio task) only, bimanual issues
    none of its own warnings of ``categories``. This is what the package uses where a result
    already carries what the warning would say (a sweep's table holds each rally's ending).
    ``warnings.catch_warnings`` is not used for that: it swaps the process-wide filters, so
    a block left in one thread (a Dask worker thread) restores the filters under a block
    still open in another (the caller's ``pytest.warns`` or ``catch_warnings``)."""
    token = _SILENCED.set(_SILENCED.get() + tuple(categories))
    try:
        yield
    finally:
        _SILENCED.reset(token)


def warn(message: str, category: type[Warning], stacklevel: int = 1) -> None:
    """``warnings.warn(message, category, stacklevel)`` unless ``category`` is
    :func:`silenced` here; ``stacklevel`` counts from the caller, as for
    ``warnings.warn``."""
    if issubclass(category, _SILENCED.get()):
        return
    warnings.warn(message, category, stacklevel=stacklevel + 1)


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the choice closest to a misspelled ``word`` (difflib's
    ratio at least 0.6, as Python's own suggestions), else ``""``: the hint at the end of a
    message naming an unknown key or name."""
    import difflib

    close = difflib.get_close_matches(str(word), list(dict.fromkeys(choices)), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""
