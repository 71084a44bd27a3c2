"""Importing modules in the background while the compiled solver runs.

A short job pays for its imports in full: an in-process sweep of a few thousand rallies
spends about a second importing pandas and pyarrow (to write its parts) and matplotlib (its
summary figure) after a few seconds of solving. The solver releases the GIL, so those imports
can run during the solve instead. A leaf module: imports nothing of the package.
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable

__all__ = ["preload"]


def preload(*modules: str) -> Callable[[], None]:
    """Start importing ``modules`` in a daemon thread; returns ``wait()``.

    Call ``wait()`` before this thread imports or uses any of them: a package imported by two
    threads at once can be seen half-initialised by one of them. A failed import is left for
    the caller's own import to report (with its usual message)."""

    def run() -> None:
        for name in modules:
            try:
                importlib.import_module(name)
            except Exception:  # noqa: BLE001 - reported by the caller's own import
                pass

    thread = threading.Thread(target=run, name="bimanual-preload", daemon=True)
    thread.start()
    return thread.join
