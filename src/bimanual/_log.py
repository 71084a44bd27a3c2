"""The ``bimanual`` logger: silent by default, enabled with :mod:`logging` as usual.

The library logs on ``logging.getLogger("bimanual")`` (and its children), which carries a
:class:`logging.NullHandler` as the library convention asks: nothing is printed unless the
application configures logging, e.g.::

    import logging
    logging.basicConfig(level=logging.INFO)   # or
    logging.getLogger("bimanual").addHandler(logging.StreamHandler())

The solver announces a compilation on it. A solve that does not converge is a Python warning
(:class:`bimanual.NotConvergedWarning`), shown by default, not a log record.
"""

from __future__ import annotations

import logging

__all__ = ["logger", "get_logger"]

logger = logging.getLogger("bimanual")
logger.addHandler(logging.NullHandler())


def get_logger(name: str | None = None) -> logging.Logger:
    """``bimanual`` or its child ``bimanual.<name>``."""
    return logger if not name else logger.getChild(name)
