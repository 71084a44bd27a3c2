r"""Parameter sweeps over rally scenarios (paper §V-C, extended): a grid -> a table of results.

A *sweep file* (TOML, ``docs/sweeps.md``) names a base scenario (or several, or an inline
one), a Cartesian ``[grid]`` of overrides by dotted scenario key and a ``[random]`` block of
uniform draws. Every point is the base scenario's mapping with the overrides applied,
re-validated by :func:`bimanual.rally.scenarios.parse_scenario`, so an invalid point is reported
with its key. The derived key ``asymmetry`` sets

.. math::

    \delta_L = \bar\delta + a/2, \qquad \delta_R = \bar\delta - a/2,
    \qquad \bar\delta = (\delta_L^{base} + \delta_R^{base}) / 2,

the damping difference of the asymmetry cases of §V-C around the base's mean damping.

A sweep whose base is a juggling scenario (a ``[juggling]`` table, docs/juggling.md) or that
sweeps a ``juggling.*`` key runs juggling rallies
(:func:`bimanual.rally.juggling.simulate_jugglings`): ``juggling.balls`` ``K``,
``juggling.offsets`` (a list per value; it sets ``K``), the derived ``juggling.spacing`` ``s``
(offsets ``0, s, …, (K - 1) s``) and ``juggling.capacity``; sweeping ``K`` without offsets
launches the balls ``N // K`` steps apart (:func:`bimanual.rally.juggling.spread_offsets`).
Its table has the same columns plus ``balls`` and per-ball lists, which :func:`ball_results`
turns into one row per ball with a ``ball`` column.

:func:`run_sweep` runs the points in chunks on Dask (``dask.distributed``), or in this
process when the sweep is too small for a cluster to win (:data:`IN_PROCESS_MAX_POINTS`): each
chunk is simulated with :func:`bimanual.rally.simulator.simulate_rallies` (the batched solver)
into a small table. Tables are written as they arrive, one Parquet file per chunk written atomically,
so an interrupted sweep loses nothing and a rerun computes only the missing chunks; a hash of
the spec in ``sweep.json`` refuses to resume with a different spec. :func:`load_results`
concatenates the parts into a :class:`pandas.DataFrame`.
"""


from __future__ import annotations

from .cluster import DEFAULT_WORKERS, SCHEDULER_TIMEOUT, check_scheduler, max_workers
from .runner import CLOSE_TIMEOUT as CLOSE_TIMEOUT
from .runner import (
    IN_PROCESS_BATCH_POINTS,
    IN_PROCESS_MAX_POINTS,
    SWEEP_PACKAGES,
    SweepRun,
    check_packages,
    run_sweep,
)
from .spec import FULL_VALIDATION_POINTS as FULL_VALIDATION_POINTS
from .spec import (
    JUGGLING_KEYS,
    MAX_SWEEP_POINTS,
    SWEEP_KEYS,
    SweepError,
    SweepSpec,
    load_sweep,
    parse_sweep,
    sweep_names,
)
from .spec import MAX_SWEEP_FILE_BYTES as MAX_SWEEP_FILE_BYTES
from .store import MANIFEST_BYTES_PER_CHUNK as MANIFEST_BYTES_PER_CHUNK
from .store import MAX_META_BYTES as MAX_META_BYTES
from .store import load_results
from .store import output_folder as output_folder
from .table import BALL_COLUMNS, RESULT_COLUMNS, ball_results, summarize
from .table import DRIFT_COLLISIONS as DRIFT_COLLISIONS
from .table import TABLE_II_COLLISIONS as TABLE_II_COLLISIONS
from .table import _row as _row

# (``X as X``: public at this path too, outside ``__all__``: limits and defaults that
# docs/limits.md names, the output folder's guard, and a point's result columns that
# bimanual.studies.reproduce reads)
__all__ = ["SweepError", "SweepSpec", "SweepRun", "SWEEP_KEYS", "RESULT_COLUMNS",
           "MAX_SWEEP_POINTS", "SCHEDULER_TIMEOUT", "IN_PROCESS_MAX_POINTS",
           "IN_PROCESS_BATCH_POINTS", "DEFAULT_WORKERS", "max_workers", "check_scheduler",
           "load_sweep", "parse_sweep", "sweep_names", "run_sweep", "load_results",
           "check_packages", "SWEEP_PACKAGES", "JUGGLING_KEYS", "BALL_COLUMNS", "ball_results",
           "summarize"]
