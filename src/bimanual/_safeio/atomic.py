"""Atomic writing: a fresh temporary file next to the destination (created with
``O_EXCL``, named after this host and process), then :func:`os.replace` onto it; the
temporaries of a killed process removed by the next run; SIGTERM and SIGHUP turned into an
exception so that every temporary is removed on the way out."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import re
import signal
import socket
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from .._errors import BimanualError
from .text import _why, short

__all__ = ["OutputError", "Terminated", "atomic_write", "atomic_write_bytes",
           "atomic_write_text", "atomic_path", "remove_stale_temps", "raise_on_termination",
           "received_signal", "is_temporary"]


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # read once at import (os.umask is process-wide)


class OutputError(BimanualError, ValueError):
    """An output path cannot be written (one line naming the path and the problem)."""



class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived (:func:`raise_on_termination`): unwinds like Ctrl-C, so that
    every ``finally`` runs and temporary files are removed. ``signum`` is the signal."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum



# ---------------------------------------------------------------- temporary files

#: this host in temporary names (4 hex digits): a process id is only judged on its own host
_HOST = hashlib.blake2s(socket.gethostname().encode(errors="replace"),
                        digest_size=2).hexdigest()
_TEMP = re.compile(r"\.(?P<name>.+)\.(?P<host>[0-9a-f]{4})-(?P<pid>\d+)-[A-Za-z0-9_]+"
                   r"\.tmp(?:\.[^.]*)?")
_PROBE = re.compile(r"\.bimanual-probe-(?P<host>[0-9a-f]{4})-(?P<pid>\d+)-[A-Za-z0-9_]+")


def is_temporary(name: str) -> bool:
    """``name`` is a temporary file or probe folder of the package's writers."""
    return bool(_TEMP.fullmatch(name) or _PROBE.fullmatch(name))


def _temp_prefix(name: str) -> str:
    return f".{name[:80]}.{_HOST}-{os.getpid()}-"


def _probe_prefix() -> str:
    return f".bimanual-probe-{_HOST}-{os.getpid()}-"


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process, or no permission to ask: alive
        return True
    return True


def remove_stale_temps(folder: str | os.PathLike[str], name: str | None = None) -> int:
    """Remove the package's own temporary files and probe folders in ``folder`` left by a
    process of this host that no longer runs (``kill -9``, a power cut); only those of
    destination ``name`` when given. Files of running processes, of other hosts and every
    other file are left alone. Returns how many were removed."""
    removed = 0
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for entry in entries:
        m = _TEMP.fullmatch(entry.name)
        probe = m is None and _PROBE.fullmatch(entry.name)
        match = m or probe
        if not match or match["host"] != _HOST or _alive(int(match["pid"])):
            continue
        if m is not None and name is not None and m["name"] != name[:80]:
            continue
        with contextlib.suppress(OSError):
            if m is not None and entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed += 1
            elif probe and entry.is_dir(follow_symlinks=False):
                os.rmdir(entry.path)
                removed += 1
    return removed


#: the signals received since :func:`raise_on_termination` (an exception raised by a signal
#: handler inside a C extension's callback can come out as another exception, e.g. a
#: pybind11 ``TypeError``: the record says what really happened)
_RECEIVED: list[int] = []


def _interrupt(signum: int) -> KeyboardInterrupt:
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def _on_signal(signum: int, frame: object) -> None:
    _RECEIVED.append(signum)
    raise _interrupt(signum)


def received_signal() -> int | None:
    """The last SIGINT, SIGTERM or SIGHUP received since :func:`raise_on_termination`."""
    return _RECEIVED[-1] if _RECEIVED else None


def _stop_if_signalled() -> None:
    """Raise again for a signal whose exception was swallowed: no new file is started."""
    if _RECEIVED:
        raise _interrupt(_RECEIVED[-1])


@contextlib.contextmanager
def raise_on_termination() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`Terminated` (a
    :class:`KeyboardInterrupt`) and SIGINT raises :class:`KeyboardInterrupt` as Python does,
    each recorded (:func:`received_signal`), so that a terminated command unwinds like an
    interrupted one and removes its temporary files. The previous handlers come back after
    the block. Nothing changes outside the main thread."""
    _RECEIVED.clear()
    old: dict[int, Any] = {}
    for name in ("SIGTERM", "SIGHUP", "SIGINT"):
        sig = getattr(signal, name, None)
        if sig is None or (sig == signal.SIGINT
                           and signal.getsignal(sig) is not signal.default_int_handler):
            continue  # an embedding program's own SIGINT handler stays
        with contextlib.suppress(ValueError, OSError):  # not the main thread
            old[sig] = signal.signal(sig, _on_signal)
    try:
        yield
    finally:
        for sig, handler in old.items():
            with contextlib.suppress(ValueError, OSError, TypeError):
                signal.signal(sig, handler)
        _RECEIVED.clear()


_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str],
                before_replace: Callable[[Path], None] | None = None) -> Iterator[Path]:
    """Yield a fresh temporary path next to ``path``; on success ``os.replace`` it onto it.

    The temporary file keeps the suffix of ``path`` (writers that pick a format from it
    work) and carries this process's id in its name (:func:`remove_stale_temps`); it is
    removed if the body raises (Ctrl-C and, with :func:`raise_on_termination`, SIGTERM
    included). ``before_replace(tmp)`` runs just before the replacement. The destination's
    folder must exist. A full disk raises :class:`OSError` (``ENOSPC``, naming the path);
    other failures to write raise :class:`OutputError`.
    """
    _stop_if_signalled()
    final = Path(path)
    shown = short(os.fspath(final), 200)
    try:
        fd, tmp = tempfile.mkstemp(dir=final.parent, prefix=_temp_prefix(final.name),
                                   suffix=f".tmp{final.suffix}")
    except OSError as exc:
        if exc.errno in _FULL:
            raise OSError(exc.errno, f"{_why(exc)} (writing '{shown}')") from None
        raise OutputError(f"cannot write '{shown}' ({_why(exc)})") from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_UMASK)
        if before_replace is not None:
            before_replace(tmp_path)
        os.replace(tmp_path, final)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        if isinstance(exc, OSError) and exc.errno in _FULL:
            raise OSError(exc.errno, f"{_why(exc)} (writing '{shown}')") from None
        if isinstance(exc, OSError) and exc.errno in (errno.EISDIR, errno.ENOTDIR, errno.EACCES,
                                                      errno.EPERM, errno.EROFS):
            raise OutputError(f"cannot write '{shown}' ({_why(exc)})") from None
        raise


def atomic_write(path: str | os.PathLike[str], write: Callable[[IO[bytes]], object]) -> None:
    """Write a file through ``write(fh)`` (a binary file object) atomically: into a fresh
    temporary file next to ``path``, then :func:`os.replace` it onto ``path``."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        write(fh)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, then :func:`os.replace`)."""
    atomic_write(path, lambda fh: fh.write(data))


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically (temporary file, then :func:`os.replace`)."""
    atomic_write_bytes(path, text.encode("utf-8"))
