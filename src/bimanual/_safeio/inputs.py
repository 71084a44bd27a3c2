"""Reading untrusted files: a user's file with a size limit (:func:`read_limited_bytes`,
:func:`read_limited`), a file the package wrote itself (:func:`read_record`: a regular file
only, never through a link, never blocking), its SHA-256 (:func:`file_digest`)."""

from __future__ import annotations

import errno
import hashlib
import os
import stat

from .text import _why, short

__all__ = ["MAX_TEXT_INPUT_BYTES", "probe_path", "read_limited", "read_limited_bytes",
           "read_record", "file_digest"]

#: Largest scenario or sweep file read (bytes): such files are a few hundred bytes.
MAX_TEXT_INPUT_BYTES = 1 << 20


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


def _kind(mode: int) -> str:
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a named pipe (FIFO)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "not a regular file"


def _open_regular(path: str | os.PathLike[str]) -> tuple[int, os.stat_result]:
    """A descriptor of the regular file ``path``, opened without following a symbolic link
    and without blocking on a FIFO; ``OSError`` (``strerror`` saying what it is) otherwise."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | \
        getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.EMLINK) and os.path.islink(path):
            raise OSError(exc.errno, "a symbolic link, not a file the package wrote") from None
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise OSError(errno.EINVAL, f"{_kind(st.st_mode)}, not a regular file")
    except BaseException:
        os.close(fd)
        raise
    return fd, st


def read_record(path: str | os.PathLike[str], limit: int, error: type[Exception],
                what: str = "a record") -> bytes | None:
    """Read a file the package wrote itself (a record, a manifest, a state file) as
    untrusted input: ``None`` if it does not exist, its bytes if it is a regular file of at
    most ``limit`` bytes, else ``error(one line)`` -- a symbolic link (``-> /dev/zero``), a
    FIFO, a device or a folder is refused without reading (and without blocking)."""
    name = short(os.fspath(path), 200)
    try:
        fd, st = _open_regular(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        if exc.errno == errno.EISDIR:
            raise error(f"{name}: is a folder, not {what}") from None
        raise error(f"{name}: cannot read {what}: {_why(exc)}") from None
    except ValueError as exc:  # an embedded NUL
        raise error(f"{name}: cannot read {what}: {exc}") from None
    with os.fdopen(fd, "rb") as fh:
        if st.st_size > limit:
            raise error(f"{name}: larger than the {_size_text(limit)} limit of {what}")
        try:
            data = fh.read(limit + 1)
        except OSError as exc:
            raise error(f"{name}: cannot read {what}: {_why(exc)}") from None
    if len(data) > limit:
        raise error(f"{name}: larger than the {_size_text(limit)} limit of {what}")
    return data


def file_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of the regular file ``path`` (never followed through a link, never a
    FIFO); ``OSError`` otherwise."""
    fd, _ = _open_regular(path)
    with os.fdopen(fd, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()
