"""Running a sweep on Dask (``dask.distributed``): the workers of a local cluster, a
``--scheduler`` checked before anything is created, the compiled solver loaded once per
worker, and Ctrl-C answered by this process alone."""

from __future__ import annotations

import contextlib
import os
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from .._errors import CompileWarning, silenced
from .._safeio import short
from .spec import SweepError

__all__ = ["SCHEDULER_TIMEOUT", "DEFAULT_WORKERS", "max_workers", "check_scheduler"]

#: Seconds allowed to connect to a ``--scheduler`` and get its handshake reply.
SCHEDULER_TIMEOUT = 10.0
#: Workers of the default local cluster unless ``workers`` is given.
DEFAULT_WORKERS = 2


def max_workers() -> int:
    """The most workers a local cluster may start: the CPUs this process may use, at least
    :data:`DEFAULT_WORKERS`. Each worker is a single-threaded process running the compiled
    solver, so a second worker on one CPU only shares it (and costs a process and its
    memory); ``--workers 100000`` would start 100,000 processes."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return max(DEFAULT_WORKERS, cpus)


def _worker_compiled() -> bool:
    """On a Dask worker: whether every compiled entry point of the solver is built or in
    numba's on-disk cache there (imports numba; compiles nothing)."""
    from ..attention.solver import compiled_ready

    return compiled_ready()


def _warm_worker() -> float:
    """On a Dask worker, before its first chunk: load the compiled solver from numba's cache
    (or compile it) once for the worker's process; the seconds it took."""
    from ..attention.solver import compile_now

    with silenced(CompileWarning):
        return compile_now()


def _load_solver(client: Any) -> None:
    """Load the compiled solver on every worker of ``client`` before the first chunk, once
    per worker, all at once. When a worker has to compile it, the client announces it
    (:func:`bimanual.attention.solver.announce_compile`, once per process) and one worker
    compiles first, so that workers sharing its disk cache (a local cluster) load its build
    instead of compiling it again each."""
    from ..attention.solver import announce_compile

    def on_each(fn: Callable, addresses: Sequence[str]) -> list:
        futures = [client.submit(fn, workers=[a], allow_other_workers=False, pure=False)
                   for a in addresses]
        return client.gather(futures)

    workers = sorted(client.scheduler_info().get("workers", {}))
    if not workers:  # none yet (a scheduler without workers): each loads on its first chunk
        return
    ready = on_each(_worker_compiled, workers)
    cold = [a for a, ok in zip(workers, ready, strict=True) if not ok]
    if cold:
        announce_compile()
        on_each(_warm_worker, cold[:1])
    on_each(_warm_worker, workers)



def _scheduler_error(address: str, why: str) -> SweepError:
    return SweepError(f"--scheduler: cannot connect to {short(address)}: {why}")


def check_scheduler(address: str, timeout: float | None = None) -> None:
    """Check that ``address`` is a Dask scheduler answering within ``timeout`` seconds
    (default :data:`SCHEDULER_TIMEOUT`).

    Connects, sends an ``identity`` request and waits for a scheduler's reply, the whole
    exchange under one deadline (a server that accepts connections but never answers, or
    answers garbage, fails here instead of hanging :class:`distributed.Client`).

    Raises
    ------
    SweepError
        One line: a malformed address, an unknown scheme, a refused or timed-out
        connection, or a reply that is not a scheduler's.
    """
    import asyncio

    from distributed.comm import connect
    from distributed.comm.addressing import parse_address, parse_host_port

    timeout = SCHEDULER_TIMEOUT if timeout is None else float(timeout)
    if not isinstance(address, str) or not address.strip():
        raise _scheduler_error(str(address), "give an address such as tcp://host:8786")
    try:
        scheme, loc = parse_address(address)
        if scheme in ("tcp", "tls", "ws", "wss"):
            parse_host_port(loc)
        from distributed.comm.registry import get_backend

        get_backend(scheme)
    except (ValueError, TypeError) as exc:
        raise _scheduler_error(address, f"{short(str(exc), 120)} (expected e.g. "
                               "tcp://host:8786)") from None

    if scheme in ("tcp", "tls"):
        # a refused port is known at once (distributed retries it until the timeout and
        # then says "Timed out")
        import socket

        host, port = parse_host_port(loc)
        try:
            socket.create_connection((host, port), timeout=timeout).close()
        except TimeoutError:
            raise _scheduler_error(address, f"no reply within {timeout:g} s") from None
        except OSError as exc:
            raise _scheduler_error(address, exc.strerror or short(str(exc), 120)
                                   or type(exc).__name__) from None

    async def probe() -> Any:
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        reply = asyncio.run(asyncio.wait_for(probe(), timeout))
    except TimeoutError:
        raise _scheduler_error(address, f"no reply within {timeout:g} s") from None
    except Exception as exc:  # refused, reset, garbage framing (MemoryError, ValueError)  # noqa: BLE001
        if isinstance(exc, OSError):
            why = exc.strerror or short(str(exc), 120) or type(exc).__name__
        else:
            why = (f"the reply is not a Dask scheduler's ({type(exc).__name__}: "
                   f"{short(str(exc), 80)})")
        raise _scheduler_error(address, why) from None
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        raise _scheduler_error(address, "the server is not a Dask scheduler")


@contextlib.contextmanager
def _workers_ignore_sigint() -> Iterator[None]:
    """Start local workers with SIGINT ignored (inherited): Ctrl-C in a terminal reaches
    every process of the group, and only this one should react (one line, exit 130)."""
    import signal

    # the workers log errors only (no cancellation chatter on stderr when interrupted)
    env_key = "DASK_LOGGING__DISTRIBUTED"
    env_old = os.environ.get(env_key)
    os.environ[env_key] = "error"
    try:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        changed = True
    except ValueError:  # not the main thread: leave signals alone
        old, changed = None, False
    try:
        yield
    finally:
        if changed:  # a handler installed outside Python reads back as None: use Python's
            signal.signal(signal.SIGINT, signal.default_int_handler if old is None else old)
        if env_old is None:
            os.environ.pop(env_key, None)
        else:
            os.environ[env_key] = env_old


def _silence_dask() -> None:
    """Mute Dask's shutdown chatter (an interrupted sweep prints one line only)."""
    import logging

    for name in ("distributed", "tornado", "asyncio", "bokeh"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    warnings.simplefilter("ignore")


#: what a sweep imports: its parts are Parquet (pyarrow) written from tables (pandas); on Dask
