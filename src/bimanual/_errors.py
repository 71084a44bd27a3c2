"""Exceptions of bimanual. Caller mistakes raise; non-convergence is reported in results."""

from __future__ import annotations

__all__ = ["BimanualError", "DimensionError", "TaskError"]


class BimanualError(Exception):
    """Base class of every error raised on purpose by bimanual."""


class DimensionError(BimanualError, ValueError):
    """An array has the wrong shape; the message names the argument."""


class TaskError(BimanualError, ValueError):
    """A task or scenario field is invalid; ``field`` names it (dotted path)."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.detail = message
        super().__init__(f"{field}: {message}")
