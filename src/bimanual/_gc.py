"""Pausing Python's cyclic garbage collector around allocation-heavy batch work."""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["cyclic_gc_paused"]


@contextmanager
def cyclic_gc_paused() -> Iterator[None]:
    """Disable the cyclic collector for the block (or the decorated function), restoring its
    previous state afterwards.

    Reference counting still frees every object as usual; only the collector's periodic
    passes over all live objects are deferred. The batched solvers and the lockstep rally
    simulator create tens of thousands of small acyclic result objects per call, and those
    passes took about a tenth of a 500-rally batch (``benchmarks/README.md``)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
