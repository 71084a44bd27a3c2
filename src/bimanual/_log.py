"""The ``bimanual`` logger: silent by default, enabled with :mod:`logging` as usual.

The library logs on ``logging.getLogger("bimanual")`` (and its children), which carries a
:class:`logging.NullHandler` as the library convention asks: nothing is printed unless the
application configures logging, e.g.::

    import logging
    logging.basicConfig(level=logging.WARNING)   # or
    logging.getLogger("bimanual").addHandler(logging.StreamHandler())

Warnings are logged when a solve returns ``not_converged`` (:func:`warn_not_converged`,
called by the public solvers' result check and by the rally at each collision).
"""

from __future__ import annotations

import logging

__all__ = ["logger", "get_logger", "warn_not_converged"]

logger = logging.getLogger("bimanual")
logger.addHandler(logging.NullHandler())


def get_logger(name: str | None = None) -> logging.Logger:
    """``bimanual`` or its child ``bimanual.<name>``."""
    return logger if not name else logger.getChild(name)


def warn_not_converged(where: str, message: str, iterations: int | None = None) -> None:
    """Log a warning that a solve stopped before meeting its tolerance.

    Parameters
    ----------
    where : str
        What was solved, e.g. ``"solve_attention"`` or ``"rally strong-coordination,
        collision 12 (right)"``.
    message : str
        The result's message (names the option to change).
    iterations : int, optional
        Newton iterations spent.
    """
    its = "" if iterations is None else f" after {int(iterations)} iterations"
    logger.warning("%s: not converged%s: %s", where, its, message)
