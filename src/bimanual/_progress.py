"""The one progress protocol of long work: ``progress(done, total, stage)``.

Every function of the package that takes a ``progress`` callback (the rally simulator, the
studies, ``reproduce``, the calibration, the animation, the bench) calls it as::

    progress(done: int, total: int | None, stage: str) -> None

``done`` and ``total`` count the same unit: collisions simulated, frames drawn, objective
calls, or thousandths of a run of several stages (:data:`PARTS`); ``total`` is None when it
is not known in advance. ``stage`` names the work in progress (a progress bar's
description). ``done`` does not decrease within a stage, and the last call of a run has
``done == total``. For example, with :mod:`rich.progress`::

    job = bar.add_task("rallies", total=None)
    simulate_rallies(configs, progress=lambda done, total, stage: bar.update(
        job, completed=done, total=total, description=stage))

:func:`span` maps the progress of one part of a run into the run's own range, so that nested
work reports through the same callback; :func:`tell` reports a fraction of a stage.
"""

from __future__ import annotations

from typing import Any, Protocol

__all__ = ["Progress", "PARTS", "span", "tell", "counting_bar"]

#: the unit of a run of several stages: thousandths of the whole
PARTS = 1000


class Progress(Protocol):
    """``progress(done, total, stage)`` (module docstring)."""

    def __call__(self, done: int, total: int | None, stage: str) -> None: ...


def span(progress: Progress | None, start: float, stop: float,
         stage: str | None = None) -> Progress | None:
    """The progress of a part that covers the fractions ``start..stop`` of a run, reported to
    ``progress`` in :data:`PARTS` (thousandths of the run) with ``stage`` (default: the
    part's own stage names). None when ``progress`` is None."""
    if progress is None:
        return None

    def part(done: int, total: int | None, own: str) -> None:
        frac = 0.0 if not total else min(max(done / total, 0.0), 1.0)
        progress(round(PARTS * (start + (stop - start) * frac)), PARTS,
                 own if stage is None else stage)

    return part


def tell(progress: Progress | None, stage: str, fraction: float) -> None:
    """Report ``fraction`` (0..1) of ``stage`` in :data:`PARTS` (nothing when ``progress`` is
    None)."""
    if progress is not None:
        progress(round(PARTS * min(max(fraction, 0.0), 1.0)), PARTS, stage)


def counting_bar(description: str, extra: str, markup: bool = True) -> Any:
    """A :class:`rich.progress.Progress` on stderr that counts: the ``description`` column
    (a format of the task, as markup unless ``markup`` is False), the bar, done/total, the
    ``extra`` column, the time elapsed and the time left (rich imported on first use)."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(TextColumn(description, markup=markup), BarColumn(), MofNCompleteColumn(),
                    TextColumn(extra), TimeElapsedColumn(), TimeRemainingColumn(),
                    console=Console(stderr=True))
