"""Running a sweep: its chunks simulated in lockstep (the batched solver), in this process
or on Dask (:mod:`bimanual.sweeps.cluster`), each chunk's table written as it arrives
(:mod:`bimanual.sweeps.store`), so an interrupted sweep loses nothing and a rerun computes
only the missing chunks."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._errors import CompileWarning, silenced
from .._safeio import OutputError, printable, short
from .._tables import short_repr, summary_html
from ..rally.simulator import RallyConfig, RallyResult, simulate_rallies
from ..results import NotConvergedWarning
from .cluster import (
    DEFAULT_WORKERS,
    _load_solver,
    _scheduler_error,
    _silence_dask,
    _workers_ignore_sigint,
    check_scheduler,
    max_workers,
)
from .spec import SweepError, SweepSpec, load_sweep
from .store import (
    _check_out,
    _chunk_rows,
    _prepare,
    _verify_parts,
    _write_part,
    load_results,
    output_folder,
)
from .table import _table

if TYPE_CHECKING:
    from ..rally.juggling import JugglingConfig, JugglingResult

__all__ = ["SweepRun", "IN_PROCESS_MAX_POINTS", "IN_PROCESS_BATCH_POINTS", "CLOSE_TIMEOUT",
           "SWEEP_PACKAGES", "check_packages", "run_sweep"]

#: seconds a sweep waits for its client to close (after an interrupt or at the end)
CLOSE_TIMEOUT = 10
#: Sweeps with at most this many points left to compute run in the calling process when
#: no scheduler is given (:func:`run_sweep`): below it a local cluster cannot win. The
#: compiled solver already runs a batch on all ``P`` cores (numba threads), all but the
#: serial share ``s`` of a rally's one-thread cost ``c1``; ``P`` workers save ``c1 s (1 -
#: 1/P)`` per rally after their start-up ``S`` (processes started, each importing bimanual
#: and loading the compiled solver), so a cluster wins above ``n* = S P / ((P - 1) c1 s)``
#: rallies: with the measured ``s`` = 0.13 and ``S`` = 2,000 ``c1`` (both on 2 cores), about
#: 30,000 on 2 cores and 15,000 on many; this size lies between (``benchmarks/sweep_rate.py
#: --cluster``, ``benchmarks/README.md``).
IN_PROCESS_MAX_POINTS = 20_000
#: Largest lockstep batch of an in-process sweep (points; whole chunks): large enough that a
#: batch runs at the rate of :func:`~bimanual.rally.simulator.simulate_rallies` on the whole
#: sweep (a 256-point chunk alone runs ~1.4 times slower per rally), small enough to bound
#: the memory of its results.
IN_PROCESS_BATCH_POINTS = 4096


def _scheduler_timeout() -> float:
    """:data:`.cluster.SCHEDULER_TIMEOUT`, read when a client is made (so that a changed
    value, or a test's, applies)."""
    from .cluster import SCHEDULER_TIMEOUT

    return SCHEDULER_TIMEOUT


def _simulate(configs: Sequence[RallyConfig | JugglingConfig], progress: Callable | None = None
              ) -> list[RallyResult | JugglingResult]:
    """The rallies of a batch in lockstep: :func:`simulate_rallies`, or
    :func:`~bimanual.rally.juggling.simulate_jugglings` for juggling points."""
    with silenced(NotConvergedWarning):  # the table holds each rally's outcome
        if configs and not isinstance(configs[0], RallyConfig):
            from ..rally.juggling import simulate_jugglings

            out: list = simulate_jugglings(configs)
            if progress is not None:
                progress(1, 1, "rallies")
            return out
        return list(simulate_rallies(configs, progress=progress))


def _run_chunk(spec: SweepSpec, chunk: int):
    """On a Dask worker: build, validate and simulate one chunk in lockstep (batched
    solver); its table. A compile is announced by the client (:func:`_load_solver`)."""
    points, configs = spec.chunk_configs(chunk)
    with silenced(CompileWarning):
        return _table(chunk, points, _simulate(configs))


def _batches(spec: SweepSpec, todo: Sequence[int]) -> Iterator[list[int]]:
    """``todo`` in runs of chunks of at most :data:`IN_PROCESS_BATCH_POINTS` points (at
    least one chunk), each simulated as one lockstep batch in this process."""
    run: list[int] = []
    size = 0
    for i in todo:
        rows = _chunk_rows(spec, i)
        if run and size + rows > IN_PROCESS_BATCH_POINTS:
            yield run
            run, size = [], 0
        run.append(i)
        size += rows
    if run:
        yield run


# ---------------------------------------------------------------- running


@dataclass(frozen=True)
class SweepRun:
    """What :func:`run_sweep` did: chunks computed now vs. found on disk, wall time (s)."""

    out_dir: Path
    spec_hash: str
    n_points: int
    n_chunks: int
    computed: tuple[int, ...]
    skipped: tuple[int, ...]
    seconds: float

    def _items(self) -> list[tuple[str, object]]:
        return [("points", self.n_points), ("chunks", self.n_chunks),
                ("computed", len(self.computed)), ("resumed", len(self.skipped)),
                ("seconds", round(self.seconds, 3)), ("spec_hash", self.spec_hash[:12])]

    def __repr__(self) -> str:
        return short_repr("SweepRun", str(self.out_dir), self._items())

    def _repr_html_(self) -> str:
        return summary_html("SweepRun", self._items(), title=f"results in {self.out_dir}")

    def to_frame(self):
        """The sweep's results table, :func:`load_results` of ``out_dir`` (one row per
        point; needs pandas)."""
        from .._tables import require_pandas

        require_pandas("SweepRun.to_frame")
        return load_results(self.out_dir)


#: it needs ``distributed`` (all three are the ``sweep`` extra)
SWEEP_PACKAGES = ("pandas", "pyarrow")


def check_packages(cluster: bool) -> None:
    """Raise :class:`ImportError` naming every package of the ``sweep`` extra a sweep (on a
    cluster: ``cluster``) needs and cannot import, before any work is done.

    Raises
    ------
    ImportError
        ``a sweep needs the packages 'pandas', 'pyarrow' (not installed): pip install
        'bimanual[sweep]'``.
    """
    import importlib.util

    need = (*SWEEP_PACKAGES, *(("distributed",) if cluster else ()))
    missing = [m for m in need if importlib.util.find_spec(m) is None]
    if missing:
        many = "s" if len(missing) > 1 else ""
        raise ImportError(f"a sweep needs the package{many} "
                          f"{', '.join(repr(m) for m in missing)} (not installed): "
                          "pip install 'bimanual[sweep]'")


def run_sweep(spec: SweepSpec | str | Path, out_dir: str | Path,
              scheduler: Any = None, progress: bool = True, workers: int = DEFAULT_WORKERS,
              on_chunk: Callable[[int], None] | None = None, force: bool = False,
              in_process: bool | None = None) -> SweepRun:
    """Run a sweep on Dask or in this process, writing one Parquet part per chunk as
    results arrive.

    On Dask, points are generated chunk by chunk on the workers and at most a few chunks per
    worker are in flight, so memory stays bounded however large the sweep; every worker
    loads the compiled solver once before its first chunk (a compile is announced once, by
    the client: :class:`bimanual.CompileWarning`). Without ``scheduler``, a sweep with at
    most :data:`IN_PROCESS_MAX_POINTS` points left to compute runs in this process instead
    (a local cluster's start-up would cost more than it saves), in lockstep batches of up to
    :data:`IN_PROCESS_BATCH_POINTS` points; its parts and its results are the same.

    Parameters
    ----------
    spec : SweepSpec or str or Path
        A spec, a shipped sweep name or a sweep file.
    out_dir : str or Path
        Output directory: ``sweep.json`` (spec hash), ``parts/chunk-NNNNN.parquet`` and
        ``manifest.jsonl`` (rows, size and SHA-256 per part). Chunks whose part matches
        its manifest entry are skipped (resume); a truncated, empty or altered part is
        recomputed. Nothing is created before the scheduler answered.
    scheduler : str or distributed.Client, optional
        Address of a running scheduler (``tcp://host:8786``; checked by
        :func:`check_scheduler` within :data:`SCHEDULER_TIMEOUT` s) or a client. By
        default a ``LocalCluster(n_workers=workers, threads_per_worker=1,
        processes=True)`` is started and closed.
    progress : bool
        Show a progress bar (points) on stderr.
    workers : int
        Workers of the default local cluster: 1 … :func:`max_workers` (the CPUs this
        process may use).
    on_chunk : callable, optional
        Called with the chunk index after its part file is written.
    force : bool
        Replace ``sweep.json``, ``manifest.jsonl`` that the sweep did not write (the
        folder's guard, :func:`output_folder`).
    in_process : bool, optional
        Without ``scheduler``: True runs in this process, False starts the local cluster,
        None (default) decides by size (above). Not with ``scheduler``.

    Returns
    -------
    SweepRun

    Raises
    ------
    SweepError
        Invalid spec or point, ``workers`` outside 1 … :func:`max_workers` (without a
        ``scheduler``), an unusable ``out_dir`` (a system folder, files the sweep
        did not write, a ``sweep.json`` or ``manifest.jsonl`` that is not a regular file or
        not valid) or one holding results of a different spec, or a scheduler that cannot
        be reached.
    """
    t0 = time.perf_counter()
    if in_process is not None and scheduler is not None:
        raise ValueError("run_sweep: give a scheduler or in_process, not both")
    if scheduler is None:
        top = max_workers()
        if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= top:
            raise SweepError(f"workers: must be an integer in 1..{top} (the CPUs this process "
                             f"may use), got {short(repr(workers))}")
    if not isinstance(spec, SweepSpec):
        spec = load_sweep(spec)
    try:
        folder = output_folder(out_dir, force)
    except OutputError as exc:
        raise SweepError(str(exc)) from None
    out = folder.root
    meta = _check_out(spec, folder)
    done, entries = _verify_parts(spec, folder) if meta is not None else ([], [])
    kept = set(done)
    todo = [i for i in range(spec.n_chunks) if i not in kept]
    done_points = sum(_chunk_rows(spec, i) for i in done)
    if in_process is None:
        in_process = (scheduler is None
                      and spec.n_points - done_points <= IN_PROCESS_MAX_POINTS)
    check_packages(cluster=bool(todo) and not in_process)

    cluster = client = None
    own_client = False
    bar = None
    computed: list[int] = []
    try:
        if todo and not in_process:
            import distributed  # (not imported in process: its start-up costs ~0.4 s)

            own_client = not isinstance(scheduler, distributed.Client)
            if scheduler is None:
                with _workers_ignore_sigint():
                    cluster = distributed.LocalCluster(
                        n_workers=workers, threads_per_worker=1, processes=True,
                        dashboard_address=":0")
                client = distributed.Client(cluster)
            elif isinstance(scheduler, str):
                check_scheduler(scheduler)
                try:
                    client = distributed.Client(scheduler, timeout=f"{_scheduler_timeout():g}s")
                except Exception as exc:  # noqa: BLE001
                    raise _scheduler_error(scheduler, f"{type(exc).__name__}: "
                                           f"{short(str(exc), 120)}") from None
            else:
                client = scheduler
        _prepare(spec, folder, entries)  # only now: a failed connection leaves no folder
        if progress and todo:
            from .._progress import counting_bar

            # the name is the user's text: never a format string or markup
            bar = counting_bar("{task.description}", "points", markup=False)
            bar.start()
            job = bar.add_task(printable(f"sweep {spec.name}"), total=spec.n_points,
                               completed=done_points)
        if todo and in_process:
            from .._preload import preload

            # the part writer's imports (about a second) run while the first batch solves
            imported = preload("pandas", "pyarrow.parquet")
            for run in _batches(spec, todo):
                chunks = [spec.chunk_configs(i) for i in run]
                n_run = sum(len(pts) for pts, _ in chunks)

                def advance(done: int, total: int | None, stage: str, _n: int = n_run,
                            _at: int = done_points) -> None:
                    if bar is not None and total:
                        bar.update(job, completed=_at + _n * done / total)

                results = iter(_simulate([c for _, cfgs in chunks for c in cfgs], advance))
                imported()
                for i, (pts, cfgs) in zip(run, chunks, strict=True):
                    _write_part(folder, i, _table(i, pts, [next(results) for _ in cfgs]))
                    computed.append(i)
                    if on_chunk is not None:
                        on_chunk(i)
                done_points += n_run
        elif todo:
            _load_solver(client)
            light = replace(spec, _configs=())
            spec_f = client.scatter(light, broadcast=True, hash=False)
            threads = sum(client.nthreads().values()) or workers
            window = max(4, 2 * threads)
            pending = iter(todo)
            futures: dict[Any, int] = {}

            def submit() -> Any:
                i = next(pending, None)
                if i is None:
                    return None
                f = client.submit(_run_chunk, spec_f, i, pure=False,
                                  key=f"bimanual-sweep-{spec.spec_hash[:10]}-{i:05d}")
                futures[f] = i
                return f

            first = [f for f in (submit() for _ in range(window)) if f is not None]
            queue = distributed.as_completed(first)
            for f in queue:
                i = futures.pop(f)
                table = f.result()
                _write_part(folder, i, table)
                computed.append(i)
                nxt = submit()
                if nxt is not None:
                    queue.add(nxt)
                if bar is not None:
                    bar.update(job, advance=len(table))
                if on_chunk is not None:
                    on_chunk(i)
    except KeyboardInterrupt:
        _silence_dask()
        if bar is not None:  # the bar vanishes: only the CLI's one line remains
            bar.live.transient = True
            if not bar.console.is_terminal:
                import io

                bar.console.file = io.StringIO()
        raise
    finally:
        if bar is not None:
            bar.stop()
        if client is not None and own_client:
            try:  # bounded: an interrupted sweep must not hang on a busy scheduler
                client.close(timeout=CLOSE_TIMEOUT)
            except Exception:  # noqa: BLE001 - closing is best effort; the parts are on disk
                pass
        if cluster is not None:
            import logging

            # closing our own cluster: its "still alive, killing" warnings are noise
            nanny = logging.getLogger("distributed.nanny")
            level = nanny.level
            nanny.setLevel(logging.ERROR)
            try:
                cluster.close()
            finally:
                nanny.setLevel(level)
    return SweepRun(out_dir=out, spec_hash=spec.spec_hash, n_points=spec.n_points,
                    n_chunks=spec.n_chunks, computed=tuple(sorted(computed)),
                    skipped=tuple(done), seconds=time.perf_counter() - t0)
