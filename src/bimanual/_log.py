"""The ``bimanual`` logger: silent by default, enabled with :mod:`logging` as usual.

The library logs on ``logging.getLogger("bimanual")`` (and its children), which carries a
:class:`logging.NullHandler` as the library convention asks: nothing is printed unless the
application configures logging, e.g.::

    import logging
    logging.basicConfig(level=logging.INFO)   # or
    logging.getLogger("bimanual").addHandler(logging.StreamHandler())

A compilation of the solver (:class:`bimanual.CompileWarning`) and a solve that does not
converge (:class:`bimanual.NotConvergedWarning`) are Python warnings, shown by default, not
log records.
"""

from __future__ import annotations

import logging

__all__ = ["logger", "get_logger"]

logger = logging.getLogger("bimanual")
logger.addHandler(logging.NullHandler())


def get_logger(name: str | None = None) -> logging.Logger:
    """``bimanual`` or its child ``bimanual.<name>``."""
    return logger if not name else logger.getChild(name)
