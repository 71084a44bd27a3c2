"""Safe file input and output: the one module every reader and writer of the package uses.

* Input: :func:`read_limited_bytes` reads a user's file with a size limit (``/dev/zero`` fails
  fast) and refuses directories; :func:`read_limited` also decodes UTF-8 (a leading
  byte-order mark is accepted).
* Output: :func:`atomic_write`, :func:`atomic_write_bytes`, :func:`atomic_write_text` and the
  :func:`atomic_path` context manager write to a fresh temporary file in the destination's
  folder (created with ``O_EXCL``, so never through an existing file or link) and then
  :func:`os.replace` it onto the destination. A reader never sees a half-written file, and a
  symbolic link at the destination is replaced, never followed. :func:`check_output_dir`
  and :func:`check_output_file` validate an output path before any work starts.

Every problem raises :class:`OutputError` (or the caller's error class for input), whose
message is one line naming the path and the problem.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from ._errors import BimanualError

__all__ = ["OutputError", "MAX_TEXT_INPUT_BYTES", "probe_path", "read_limited",
           "read_limited_bytes", "atomic_write", "atomic_write_bytes", "atomic_write_text",
           "atomic_path", "check_output_dir", "check_output_file", "short"]

#: Largest scenario or sweep file read (bytes): such files are a few hundred bytes.
MAX_TEXT_INPUT_BYTES = 1 << 20


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # read once at import (os.umask is process-wide)


class OutputError(BimanualError, ValueError):
    """An output path cannot be written (one line naming the path and the problem)."""


def short(text: object, limit: int = 60) -> str:
    """``repr``-like text cut to ``limit`` characters (long user input is never echoed)."""
    s = text if isinstance(text, str) else repr(text)
    return s if len(s) <= limit else f"{s[:limit - 3]}..."


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def probe_path(path: str | os.PathLike[str], error: type[Exception], label: str = "") -> None:
    """Raise ``error(one line)`` if ``path`` cannot even be looked up (name too long, a
    symbolic-link loop, a NUL byte); a missing path or a file used as a folder passes (the
    caller reports those in its own words)."""
    try:
        os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return
    except OSError as exc:
        raise error(f"{label}'{short(os.fspath(path), 200)}': {_why(exc)}") from None
    except ValueError as exc:  # embedded NUL
        raise error(f"{label}'{short(os.fspath(path), 200)}': {exc}") from None


def _size_text(n: int) -> str:
    return f"{n >> 20} MiB" if n >= 1 << 20 and n % (1 << 20) == 0 else f"{n:,} bytes"


def read_limited_bytes(path: str | os.PathLike[str], limit: int, error: type[Exception],
                       what: str = "a file") -> bytes:
    """Read at most ``limit`` bytes of ``path``; raise ``error(one line)`` otherwise.

    Directories and unreadable files are refused; a file larger than ``limit`` is refused
    before reading (by its size) and an endless one (``/dev/zero``, a FIFO that keeps
    writing) after ``limit + 1`` bytes. ``what`` names the kind of file and its limit in the
    message, e.g. ``"a task file (MAX_TASK_BYTES)"``.
    """
    name = short(os.fspath(path), 200)  # a long path is not echoed whole
    try:
        with open(path, "rb") as fh:
            st = os.fstat(fh.fileno())
            if stat.S_ISDIR(st.st_mode):
                raise error(f"{name}: cannot read file: is a folder, not a file")
            data = b"" if st.st_size > limit else fh.read(limit + 1)
            size = max(st.st_size, len(data))
    except IsADirectoryError:
        raise error(f"{name}: cannot read file: is a folder, not a file") from None
    except OSError as exc:
        raise error(f"{name}: cannot read file: {_why(exc)}") from None
    except ValueError as exc:  # e.g. an embedded NUL in the path
        raise error(f"{name}: cannot read file: {exc}") from None
    if size > limit:
        raise error(f"{name}: larger than the {_size_text(limit)} limit of {what}")
    return data


def read_limited(path: str | os.PathLike[str], limit: int, error: type[Exception],
                 what: str = "a file") -> str:
    """Read a UTF-8 text file of at most ``limit`` bytes (:func:`read_limited_bytes`); a
    byte-order mark is dropped, invalid UTF-8 is ``error(one line)``."""
    data = read_limited_bytes(path, limit, error, what)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{short(os.fspath(path), 200)}: not a UTF-8 text file (invalid byte at "
                    f"offset {exc.start})") from None


# ---------------------------------------------------------------- output


def check_output_dir(path: str | os.PathLike[str], option: str = "--out",
                     create: bool = False) -> Path:
    """Check that ``path`` is (or can be created as) a writable folder; optionally create it.

    Raises
    ------
    OutputError
        ``<option>: '<path>' ...`` naming the problem: exists and is not a folder, a parent
        is a file, a parent does not exist and cannot be created, not writable.
    """
    text = os.fspath(path)
    if not text:
        raise OutputError(f"{option}: the folder name is empty")
    probe_path(text, OutputError, f"{option}: ")
    p = Path(text)
    shown = short(text, 200)
    if p.is_symlink() and not p.is_dir():
        raise OutputError(f"{option}: '{shown}' is a symbolic link to a missing folder")
    if p.exists():
        if not p.is_dir():
            raise OutputError(f"{option}: '{shown}' exists and is not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise OutputError(f"{option}: folder '{shown}' is not writable")
        try:  # a real probe: /proc, /sys and read-only mounts pass os.access for root
            os.rmdir(tempfile.mkdtemp(dir=p, prefix=".bimanual-probe-"))
        except OSError as exc:
            raise OutputError(f"{option}: folder '{shown}' is not writable ({_why(exc)})"
                              ) from None
        return p
    # find the deepest existing ancestor: it must be a writable folder
    anc = p.absolute().parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(f"{option}: cannot create folder '{shown}': '{anc}' is a file, "
                          "not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(f"{option}: cannot create folder '{shown}': '{anc}' is not writable")
    try:  # a real probe: /proc and read-only mounts pass os.access for root
        os.rmdir(tempfile.mkdtemp(dir=anc, prefix=".bimanual-probe-"))
    except OSError as exc:
        raise OutputError(f"{option}: cannot create folder '{shown}' ({_why(exc)})") from None
    if create:
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"{option}: cannot create folder '{shown}' ({_why(exc)})") from None
    return p


def check_output_file(path: str | os.PathLike[str], option: str,
                      suffix: str | None = None) -> Path:
    """Check that a file can be written at ``path`` (atomically) before any work starts.

    Raises
    ------
    OutputError
        Empty name, wrong suffix, an existing folder at ``path``, a missing folder or a
        parent that is a file, a folder that is not writable.
    """
    text = os.fspath(path)
    if not text:
        raise OutputError(f"{option}: the file name is empty")
    probe_path(text, OutputError, f"{option}: ")
    p = Path(text)
    shown = short(text, 200)
    if suffix is not None and p.suffix.lower() != suffix:
        raise OutputError(f"{option}: give a path ending in {suffix}, got '{shown}'")
    if p.is_dir():
        raise OutputError(f"{option}: '{shown}' is a folder, not a file")
    parent = p.parent
    anc = parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        raise OutputError(f"{option}: cannot write '{shown}': '{anc}' is a file, not a folder")
    if not parent.exists():
        raise OutputError(f"{option}: cannot write '{shown}': folder '{parent}' does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option}: cannot write '{shown}': folder '{parent}' is not writable")
    try:  # a real probe: /proc and read-only mounts pass os.access for root
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".bimanual-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{option}: cannot write '{shown}' ({_why(exc)})") from None
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a fresh temporary path next to ``path``; on success ``os.replace`` it onto it.

    The temporary file keeps the suffix of ``path`` (writers that pick a format from it
    work); it is removed if the body raises. The destination's folder must exist.
    """
    final = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=final.parent, prefix=f".{final.name[:80]}.",
                                   suffix=f".tmp{final.suffix}")
    except OSError as exc:
        raise OutputError(f"cannot write '{short(os.fspath(final), 200)}' ({_why(exc)})"
                          ) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_UMASK)
        os.replace(tmp_path, final)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        if isinstance(exc, OSError) and exc.errno in (errno.EISDIR, errno.ENOTDIR, errno.EACCES,
                                                      errno.EPERM, errno.ENOSPC, errno.EROFS):
            raise OutputError(f"cannot write '{short(os.fspath(final), 200)}' ({_why(exc)})"
                              ) from None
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
