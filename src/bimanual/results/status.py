"""The outcome of an attention solve (:class:`Status`) and the warning of a solve that
stopped before certifying an optimum (:class:`NotConvergedWarning`; the package docstring)."""

from __future__ import annotations

import contextlib
import enum
import os
import sys
import types

from .._codes import INFEASIBLE, NOT_CONVERGED, OPTIMAL
from .._errors import warn

__all__ = ["Status", "NotConvergedWarning", "cli_message", "warn_not_converged"]

#: The library's advice for a non-converged solve (part of its default message) ...
_API_ADVICE = ("if a start ran into its iteration limit (SolverOptions.max_iterations), "
               "raise it; otherwise the task is near what double precision resolves (a margin "
               "or control penalty tiny beside its positions, docs/limits.md).")
#: ... and what a command-line user can do instead (the CLI cannot set SolverOptions).
_CLI_ADVICE = ("check the task's scale (positions in m, velocities in m/step, margin in m; "
               "docs/limits.md), or solve it from the Python API with a larger iteration "
               "limit (bimanual.SolverOptions): the command line uses the default one.")


def cli_message(message: str) -> str:
    """``message`` with advice a command-line user can follow (see ``bimanual track``)."""
    return message.replace(_API_ADVICE, _CLI_ADVICE) if _API_ADVICE in message else message


class NotConvergedWarning(UserWarning):
    """A solve stopped before certifying an optimum (status ``not_converged``); its plan is
    feasible but may not be the cheapest. The message names the solve and the option to
    change. Silence it with ``warnings.filterwarnings("ignore",
    category=bimanual.NotConvergedWarning)`` (module docstring)."""


class Status(enum.StrEnum):
    """Outcome of an attention solve: a string (``Status.OPTIMAL == "optimal"``) whose
    members carry the method's integer ``code``, their ``label`` and a readable
    ``default_message``."""

    OPTIMAL = ("optimal", OPTIMAL,
               "Optimal: |E| <= margin at minimum attention (KKT conditions met).")
    INFEASIBLE = (
        "infeasible", INFEASIBLE,
        "Infeasible: no admissible attention brings the paddle within the margin of the ball.",
    )
    NOT_CONVERGED = (
        "not_converged", NOT_CONVERGED,
        "The solver stopped before certifying an optimum (KKT residual above 1e-6); the plan "
        "is feasible but may not be the cheapest; " + _API_ADVICE,
    )

    def __new__(cls, label: str, code: int, message: str) -> Status:
        member = str.__new__(cls, label)
        member._value_ = label
        member.code = code  # the integer status of bimanual.attention.method
        member.label = label
        member.default_message = message
        return member

    code: int
    label: str
    default_message: str

    @classmethod
    def from_code(cls, code: int) -> Status:
        """The member of a status code of :mod:`bimanual.attention.method` (the one map;
        an unknown code reads as ``not_converged``)."""
        return _BY_CODE.get(int(code), cls.NOT_CONVERGED)


_BY_CODE = {s.code: s for s in Status}


# ---------------------------------------------------------------- warnings


def _outside_frames() -> int:
    """The ``stacklevel`` of the first frame outside this package (and contextlib's
    decorators): a warning points at the user's call."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the package's
    skip = (here, os.path.dirname(contextlib.__file__) + os.sep + "contextlib")
    frame: types.FrameType | None = sys._getframe(1)
    level = 1
    while frame is not None and frame.f_code.co_filename.startswith(skip):
        frame, level = frame.f_back, level + 1
    return level


def warn_not_converged(where: str, count: int, total: int, first: str, message: str) -> None:
    """Issue one :class:`NotConvergedWarning` for ``count`` of ``total`` solves of one call
    (``first``: which one, e.g. ``"task 3 after 300 iterations"``)."""
    head = (f"{where}: not converged ({first})" if total == 1 else
            f"{where}: {count} of {total} solves not converged (first: {first})")
    warn(f"{head}: {message}", NotConvergedWarning, stacklevel=_outside_frames())
