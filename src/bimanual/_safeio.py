"""Safe file input and output: the one module every reader and writer of the package uses.

* Input: :func:`read_limited_bytes` reads a user's file with a size limit (``/dev/zero`` fails
  fast) and refuses directories; :func:`read_limited` also decodes UTF-8 (a leading
  byte-order mark is accepted). :func:`read_record` reads a file the package wrote itself
  (a record, a manifest, a state file) as untrusted input: a regular file only (never a
  symbolic link, a FIFO or a device, so it never blocks), at most a given size.
* Output: :func:`atomic_write`, :func:`atomic_write_bytes`, :func:`atomic_write_text` and the
  :func:`atomic_path` context manager write to a fresh temporary file in the destination's
  folder (created with ``O_EXCL``, so never through an existing file or link) and then
  :func:`os.replace` it onto the destination. A reader never sees a half-written file, and a
  symbolic link at the destination is replaced, never followed. :func:`check_output_dir`
  and :func:`check_output_file` validate an output path before any work starts.
* The guard of every command that writes (:class:`OutputFolder`, :class:`OutputFile`): no
  write through a symbolic link below the folder, no file replaced that the command did not
  write (its record ``.bimanual-<command>.json`` names each file with its SHA-256) unless
  ``force``, no folder that is the file-system root, the home folder, a system folder or a
  repository (:func:`refused_folder`), every target checked writable before the work, and
  temporary files removed on any exit (:func:`raise_on_termination` turns SIGTERM and
  SIGHUP into an exception) or, after ``kill -9``, by the next run
  (:func:`remove_stale_temps`).
* Text: :func:`printable` escapes control characters (a name from a user's file never sends
  terminal control sequences), :func:`short` cuts long text, :func:`given` shows a value as
  the user wrote it in a file (a string quoted).

Every problem raises :class:`OutputError` (or the caller's error class for input), whose
message is one line naming the path and the problem.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import signal
import socket
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path, PurePosixPath
from typing import IO, Any

from ._errors import BimanualError

__all__ = ["OutputError", "IgnoredFilesWarning", "Terminated", "MAX_TEXT_INPUT_BYTES",
           "RECORD_LIMIT", "probe_path", "read_limited", "read_limited_bytes", "read_record",
           "atomic_write", "atomic_write_bytes", "atomic_write_text", "atomic_path",
           "check_output_dir", "check_output_file", "refused_folder", "remove_stale_temps",
           "raise_on_termination", "received_signal", "file_digest", "is_temporary", "OutputFolder", "OutputFile", "short",
           "printable", "given"]

#: Largest scenario or sweep file read (bytes): such files are a few hundred bytes.
MAX_TEXT_INPUT_BYTES = 1 << 20
#: Largest record of what a command wrote (``.bimanual-<command>.json``, bytes).
RECORD_LIMIT = 16 << 20


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # read once at import (os.umask is process-wide)


class OutputError(BimanualError, ValueError):
    """An output path cannot be written (one line naming the path and the problem)."""


class IgnoredFilesWarning(UserWarning):
    """Files in an output folder that its record does not name were left alone (one line
    naming them, once per folder and run)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived (:func:`raise_on_termination`): unwinds like Ctrl-C, so that
    every ``finally`` runs and temporary files are removed. ``signum`` is the signal."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


# ---------------------------------------------------------------- text


def printable(text: str) -> str:
    """``text`` with control characters, lone surrogates and other unprintable characters
    escaped as Python writes them (``\\x1b``, ``\\x00``, ``\\ud800``): a name from a user's file
    never sends terminal control sequences, and the text always encodes as UTF-8."""
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)


def short(text: object, limit: int = 60) -> str:
    """``repr``-like text cut to ``limit`` characters (long user input is never echoed),
    control characters escaped (:func:`printable`; an escape is never cut in half)."""
    s = text if isinstance(text, str) else repr(text)
    out = printable(s)
    if len(out) <= limit:
        return out
    pieces, size = [], 0
    for ch in s:
        piece = printable(ch)
        if size + len(piece) > limit - 3:
            break
        pieces.append(piece)
        size += len(piece)
    return "".join(pieces) + "..."


def given(value: object, limit: int = 60) -> str:
    """``value`` as a user wrote it in a TOML or JSON file, for a message: a string in
    double quotes (``"3"``, so that it is not mistaken for the number 3), a boolean as
    ``true``/``false``, anything else as :func:`short`."""
    if isinstance(value, str):
        return short(json.dumps(value, ensure_ascii=False), limit)
    if isinstance(value, bool):
        return "true" if value else "false"
    return short(value, limit)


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


# ---------------------------------------------------------------- input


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


# ---------------------------------------------------------------- folders no command writes

#: trees of the operating system: no command writes into them or below them
_SYSTEM_TREES = ("/bin", "/boot", "/dev", "/etc", "/lib", "/lib32", "/lib64", "/libx32",
                 "/proc", "/sbin", "/sys", "/usr", "/System", "/private/etc")
#: folders shared by the system or its users: no command writes into them (their subfolders
#: are fine, e.g. /tmp/results)
_SYSTEM_FOLDERS = ("/home", "/root", "/tmp", "/var", "/var/tmp", "/opt", "/srv", "/run",
                   "/mnt", "/media", "/snap", "/Users", "/Library", "/Applications",
                   "/Volumes", "/private", "/private/tmp", "/private/var")
#: a folder holding one of these is a repository (its root)
_REPOSITORY_MARKERS = (".git", ".hg", ".svn")


def _homes() -> set[str]:
    homes = set()
    for h in (os.environ.get("HOME"), os.path.expanduser("~")):
        if h and h != "~":
            homes.add(os.path.realpath(h))
    return homes


def refused_folder(path: str | os.PathLike[str], for_files: bool = False) -> str | None:
    """Why no command may write into the folder ``path``, or ``None``.

    Refused: the root of the file system, the home folder, a system folder (``/etc``,
    ``/usr`` and the other trees of the system, and everything below them; ``/tmp``,
    ``/var``, ``/home`` and the other shared folders themselves), a folder holding a
    repository (``.git``, ``.hg``, ``.svn``) and anything inside a repository's ``.git``.
    ``for_files``: the folder of a single output file (``track --out FILE``), where the home
    folder, a shared folder and a repository's work tree are fine.
    """
    candidates = {os.path.abspath(path), os.path.realpath(path)}
    for p in candidates:
        if p == os.path.dirname(p):
            return "it is the root of the file system"
        if any(p == t or p.startswith(t + "/") for t in _SYSTEM_TREES):
            return "it is a system folder"
        if any(part in _REPOSITORY_MARKERS for part in Path(p).parts):
            return "it is inside a repository's own records (.git)"
    if for_files:
        return None
    for p in candidates:
        if p in _homes():
            return "it is your home folder"
        if p in _SYSTEM_FOLDERS:
            return "it is a system folder"
    for marker in _REPOSITORY_MARKERS:
        if os.path.lexists(os.path.join(path, marker)):
            return f"it holds a repository ({marker})"
    return None


def _refuse(option: str, shown: str, why: str) -> OutputError:
    return OutputError(f"{option}: refusing to write into '{shown}': {why}; give a folder of "
                       "its own (e.g. a new subfolder)")


# ---------------------------------------------------------------- output


def _probe_folder(folder: Path) -> None:
    """Create and remove a probe folder in ``folder`` (``OSError`` if it cannot be written:
    /proc, /sys and read-only mounts pass os.access for root)."""
    os.rmdir(tempfile.mkdtemp(dir=folder, prefix=_probe_prefix()))


def _output_name(path: str | os.PathLike[str], option: str, kind: str) -> tuple[Path, str]:
    """``path`` as a :class:`Path` and as shown in messages, once it is a name at all (not
    empty, :func:`probe_path`); ``kind`` ("file" or "folder") names it in the error."""
    text = os.fspath(path)
    if not text:
        raise OutputError(f"{option}: the {kind} name is empty")
    probe_path(text, OutputError, f"{option}: ")
    return Path(text), short(text, 200)


def check_output_dir(path: str | os.PathLike[str], option: str = "--out",
                     create: bool = False) -> Path:
    """Check that ``path`` is (or can be created as) a writable folder; optionally create it.

    Raises
    ------
    OutputError
        ``<option>: '<path>' ...`` naming the problem: a folder no command writes into
        (:func:`refused_folder`), exists and is not a folder, a parent is a file, a parent
        does not exist and cannot be created, not writable.
    """
    p, shown = _output_name(path, option, "folder")
    why = refused_folder(p)
    if p.is_symlink() and not p.is_dir():
        raise OutputError(f"{option}: '{shown}' is a symbolic link to a missing folder")
    if p.exists():
        if not p.is_dir():
            raise OutputError(f"{option}: '{shown}' exists and is not a folder")
        if why:
            raise _refuse(option, shown, why)
        if not os.access(p, os.W_OK | os.X_OK):
            raise OutputError(f"{option}: folder '{shown}' is not writable")
        try:
            _probe_folder(p)
        except OSError as exc:
            raise OutputError(f"{option}: folder '{shown}' is not writable ({_why(exc)})"
                              ) from None
        return p
    # find the deepest existing ancestor: it must be a writable folder
    anc = p.absolute().parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(f"{option}: cannot create folder '{shown}': '{short(str(anc), 200)}'"
                          " is a file, not a folder")
    if why:
        raise _refuse(option, shown, why)
    if not os.access(anc, os.W_OK | os.X_OK):
        raise OutputError(f"{option}: cannot create folder '{shown}': "
                          f"'{short(str(anc), 200)}' is not writable")
    try:
        _probe_folder(anc)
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
        parent that is a file, a folder that is not writable or where no command writes
        (a system folder, :func:`refused_folder`).
    """
    p, shown = _output_name(path, option, "file")
    if suffix is not None and p.suffix.lower() != suffix:
        raise OutputError(f"{option}: give a path ending in {suffix}, got '{shown}'")
    if p.is_dir():
        raise OutputError(f"{option}: '{shown}' is a folder, not a file")
    parent = p.parent
    anc = parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    pshown = short(str(parent), 200)
    if anc.exists() and not anc.is_dir():
        raise OutputError(f"{option}: cannot write '{shown}': '{short(str(anc), 200)}' is a "
                          "file, not a folder")
    if not parent.exists():
        raise OutputError(f"{option}: cannot write '{shown}': folder '{pshown}' does not exist")
    why = refused_folder(parent, for_files=True)
    if why:
        where = why.replace("it is", "its folder is", 1)
        raise OutputError(f"{option}: refusing to write '{shown}': {where}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option}: cannot write '{shown}': folder '{pshown}' is not writable")
    try:
        _probe_folder(parent)
    except OSError as exc:
        raise OutputError(f"{option}: cannot write '{shown}' ({_why(exc)})") from None
    return p


#: errors of a write that failed for want of room: not bad input (exit 1, not 2)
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


# ---------------------------------------------------------------- the guard

_HEX = re.compile(r"[0-9a-f]{64}")


def _valid_rel(rel: object) -> bool:
    """A relative path inside the folder: no ``..``, not absolute, no NUL, not too long."""
    if not isinstance(rel, str) or not rel or len(rel) > 4096 or "\0" in rel or "\\" in rel:
        return False
    p = PurePosixPath(rel)
    return not p.is_absolute() and ".." not in p.parts and str(p) == rel


def _digests(value: object) -> tuple[str, ...] | None:
    """The accepted digests of a record entry: one (the file as written), two (a write in
    progress: the old and the new content), none (``null``: an append-only file the command
    owns); ``None`` if the entry is malformed."""
    if value is None:
        return ()
    if isinstance(value, str) and _HEX.fullmatch(value):
        return (value,)
    if (isinstance(value, list) and 1 <= len(value) <= 2
            and all(isinstance(v, str) and _HEX.fullmatch(v) for v in value)):
        return tuple(value)
    return None


def _parse_record(data: bytes) -> dict[str, tuple[str, ...]]:
    """The ``files`` of a record (relative path -> accepted digests); ``ValueError`` naming
    what is wrong."""
    try:
        obj = json.loads(data)
    except RecursionError:
        raise ValueError("not JSON (nested too deeply)") from None
    except ValueError as exc:
        raise ValueError(f"not JSON ({short(str(exc), 80)})") from None
    files = obj.get("files") if isinstance(obj, dict) else None
    if not isinstance(files, dict):
        raise ValueError("not a JSON object with a 'files' object")
    out: dict[str, tuple[str, ...]] = {}
    for rel, value in files.items():
        if not _valid_rel(rel):
            raise ValueError(f"names a path outside the folder ({short(rel)})")
        digests = _digests(value)
        if digests is None:
            raise ValueError(f"the entry of {short(rel)} is not a SHA-256 digest")
        out[rel] = digests
    return out


class OutputFolder:
    r"""The guard of a folder a command writes (``reproduce``, ``sweep``, ``calibrate``; the
    folder of ``track --out`` and ``rally --animate``): one mechanism for all of them.

    * The folder is checked once (:func:`check_output_dir`: not a file, writable, not the
      file-system root, the home folder, a system folder or a repository).
    * Its record ``.bimanual-<command>.json`` names every file the command wrote with its
      SHA-256; it is read as untrusted input (:func:`read_record`, :data:`RECORD_LIMIT`,
      every entry validated). A file that is not in it, or changed since, or a symbolic
      link, a FIFO or a read-only file, is not replaced unless ``force``.
    * No write goes through a symbolic link below the folder, whatever ``force`` says;
      folders are created one level at a time, each checked.
    * :meth:`check` tests every planned target before any work (and that each folder is
      writable) and removes stale temporary files of the command's own
      (:func:`remove_stale_temps`).
    * Files under a ``managed`` prefix (``parts/`` of a sweep) are owned through the
      command's own manifest; the guard checks their folders only.

    Parameters
    ----------
    path : path
        The folder (created on the first write).
    command : str
        The command's name, in the record's name and in messages.
    option : str
        The option that named the folder (messages).
    force : bool
        Replace files the command did not write (links are replaced, never followed).
    single : bool
        The folder of one output file: no folder check (:class:`OutputFile` checks the
        file), and messages say "another file".
    managed : tuple of str
        Prefixes (``"parts/"``) of files whose ownership the command records itself.
    """

    def __init__(self, path: str | os.PathLike[str], command: str, *, option: str = "--out",
                 force: bool = False, single: bool = False,
                 managed: tuple[str, ...] = ()) -> None:
        self.option, self.command, self.force = option, command, force
        self.root = Path(path) if single else check_output_dir(path, option)
        self.record_name = f".bimanual-{command}.json"
        self.managed = managed
        self._elsewhere = "another file name" if single else f"another {option} folder"
        self._probed: set[Path] = set()
        self._cleaned: set[Path] = set()
        self._removed: set[str] = set()
        self.files = self._load_record(strict=True)

    # ------------------------------------------------------------ the record

    @property
    def record_path(self) -> Path:
        return self.root / self.record_name

    def _load_record(self, strict: bool) -> dict[str, tuple[str, ...]]:
        path = self.record_path
        try:
            st = os.lstat(path)
        except FileNotFoundError:
            return {}
        except OSError as exc:
            raise OutputError(f"{self.option}: '{short(str(path), 200)}': {_why(exc)}") from None
        shown = short(str(path), 200)
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{self.option}: '{shown}' is a folder, not the record of "
                              f"bimanual {self.command}; remove it or use {self._elsewhere}")
        try:
            if not stat.S_ISREG(st.st_mode):
                raise ValueError(f"{_kind(st.st_mode)}, not a file bimanual wrote")
            data = read_record(path, RECORD_LIMIT, ValueError, "a record of written files")
            return _parse_record(data or b"")
        except ValueError as exc:
            if not strict or self.force:
                return {}
            raise OutputError(f"{self.option}: '{shown}' is not a record of bimanual "
                              f"{self.command} ({printable(str(exc))}); remove it, or use "
                              "--force to start a new record") from None

    def _save_record(self) -> None:
        on_disk = self._load_record(strict=False)  # another run may have added its files
        merged = {k: v for k, v in on_disk.items() if k not in self._removed}
        merged.update(self.files)
        self.files = merged
        files = {k: (None if not v else v[0] if len(v) == 1 else list(v))
                 for k, v in sorted(self.files.items())}
        atomic_write_text(self.record_path, json.dumps(
            {"written_by": f"bimanual {self.command}", "files": files}, indent=1) + "\n")

    # ------------------------------------------------------------ checks

    def _managed(self, rel: str) -> bool:
        return any(rel.startswith(p) for p in self.managed)

    def _folders(self, rel: str) -> Iterator[Path]:
        cur = self.root
        for part in PurePosixPath(rel).parts[:-1]:
            cur = cur / part
            yield cur

    def refusal(self, rel: str) -> str | None:
        """Why ``rel`` (a path relative to the folder) must not be written now, or ``None``."""
        if not _valid_rel(rel) or rel == self.record_name:
            return f"'{short(rel)}' is not a path inside the folder"
        for folder in self._folders(rel):
            try:
                st = os.lstat(folder)
            except FileNotFoundError:
                break  # created when written
            except OSError as exc:
                return f"'{short(str(folder), 200)}': {_why(exc)}"
            if stat.S_ISLNK(st.st_mode):
                return (f"'{short(str(folder), 200)}' is a symbolic link; refusing to write "
                        "through it")
            if not stat.S_ISDIR(st.st_mode):
                return f"'{short(str(folder), 200)}' exists and is not a folder"
        path = self.root / rel
        shown = short(str(path), 200)
        try:
            st = os.lstat(path)
        except FileNotFoundError:
            return None
        except OSError as exc:
            return f"'{shown}': {_why(exc)}"
        if stat.S_ISDIR(st.st_mode):
            return f"'{shown}' is a folder"
        if self.force:
            return None
        cmd = f"bimanual {self.command}"
        if stat.S_ISLNK(st.st_mode):
            return (f"'{shown}' is a symbolic link that {cmd} did not write; use --force to "
                    f"replace the link (its target is never written) or {self._elsewhere}")
        if not stat.S_ISREG(st.st_mode):
            return (f"'{shown}' is {_kind(st.st_mode)}; use --force to replace it, or "
                    f"{self._elsewhere}")
        if self._managed(rel):
            return None
        if not st.st_mode & 0o222:
            return (f"'{shown}' is read-only; use --force to replace it, or "
                    f"{self._elsewhere}")
        if rel not in self.files:
            return (f"'{shown}' exists and was not written by {cmd}; use --force to "
                    f"overwrite it, or {self._elsewhere}")
        digests = self.files[rel]
        if not digests:
            return None  # an append-only file of the command's own
        try:
            same = file_digest(path) in digests
        except OSError:
            same = False
        if not same:
            return (f"'{shown}' was changed since {cmd} wrote it; use --force to overwrite "
                    f"it, or {self._elsewhere}")
        return None

    def _writable(self, rel: str) -> None:
        """The deepest existing folder of ``rel`` can be written (probed once per folder);
        stale temporary files there are removed."""
        folder = self.root
        for f in self._folders(rel):
            if not f.is_dir():
                break
            folder = f
        if folder not in self._cleaned:
            remove_stale_temps(folder)
            self._cleaned.add(folder)
        if folder in self._probed:
            return
        try:
            _probe_folder(folder)
        except FileNotFoundError:
            return  # the folder itself is created on the first write
        except OSError as exc:
            raise OutputError(f"{self.option}: folder '{short(str(folder), 200)}' is not "
                              f"writable ({_why(exc)})") from None
        self._probed.add(folder)

    def check(self, rels: Iterable[str]) -> None:
        """Before any work: raise :class:`OutputError` (one line) if any of ``rels`` could not
        be written (see :meth:`refusal`, and each folder must be writable); remove stale
        temporary files of the command's own in the folders it writes."""
        if self.root.is_dir() and self.root not in self._cleaned:
            remove_stale_temps(self.root)
            self._cleaned.add(self.root)
        for rel in rels:
            why = self.refusal(rel)
            if why:
                raise OutputError(f"{self.option}: {why}")
            self._writable(rel)

    # ------------------------------------------------------------ writing

    def _parent(self, rel: str) -> Path:
        """Create the folders of ``rel`` one level at a time, never through a link."""
        why = self.refusal(rel)
        if why:
            raise OutputError(f"{self.option}: {why}")
        try:
            os.makedirs(self.root, exist_ok=True)  # the folder as named (links above it are
        except OSError as exc:                      # the user's own)
            raise OutputError(f"{self.option}: cannot create folder "
                              f"'{short(str(self.root), 200)}' ({_why(exc)})") from None
        folders = [self.root, *self._folders(rel)]
        for folder in folders[1:]:
            try:
                os.mkdir(folder)
            except FileExistsError:
                pass
            except OSError as exc:
                raise OutputError(f"{self.option}: cannot create folder "
                                  f"'{short(str(folder), 200)}' ({_why(exc)})") from None
            if not stat.S_ISDIR(os.lstat(folder).st_mode):  # a link or a file meanwhile
                raise OutputError(f"{self.option}: '{short(str(folder), 200)}' is not a "
                                  "folder (a symbolic link or a file); refusing to write "
                                  "through it")
        return folders[-1]

    @contextlib.contextmanager
    def writing(self, rel: str) -> Iterator[Path]:
        """A temporary path for ``rel``; on success it replaces ``rel`` and is recorded (the
        record names the old and the new digest while the replacement is under way, so a
        ``kill -9`` at that moment leaves a folder the next run accepts)."""
        folder = self._parent(rel)
        final = folder / PurePosixPath(rel).name

        def record(tmp: Path) -> None:
            if self._managed(rel):
                return
            new = file_digest(tmp)
            try:
                old = file_digest(final)
            except OSError:  # none yet, or a link or FIFO replaced with --force
                old = new
            self.files[rel] = (old, new) if old != new else (new,)
            self._save_record()
            self.files[rel] = (new,)

        with atomic_path(final, before_replace=record) as tmp:
            yield tmp
        if not self._managed(rel):
            self._save_record()

    def write(self, rel: str, write: Callable[[IO[bytes]], object]) -> None:
        """Write ``rel`` through ``write(fh)`` (binary), atomically and recorded."""
        with self.writing(rel) as tmp, open(tmp, "wb") as fh:
            write(fh)

    def write_bytes(self, rel: str, data: bytes) -> None:
        self.write(rel, lambda fh: fh.write(data))

    def write_text(self, rel: str, text: str) -> None:
        self.write_bytes(rel, text.encode("utf-8"))

    def open_append(self, rel: str) -> IO[bytes]:
        """``rel`` opened for appending and reading (created if missing, never through a
        link), recorded as an append-only file of the command's own (a manifest)."""
        folder = self._parent(rel)
        flags = (os.O_RDWR | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
                 | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NONBLOCK", 0))
        path = folder / PurePosixPath(rel).name
        try:
            fd = os.open(path, flags, 0o666)
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                os.close(fd)
                raise OSError(errno.EINVAL, "not a regular file")
        except OSError as exc:
            if exc.errno in _FULL:
                raise
            raise OutputError(f"{self.option}: cannot write '{short(str(path), 200)}' "
                              f"({_why(exc)})") from None
        if not self._managed(rel) and self.files.get(rel) != ():
            self.files[rel] = ()
            self._save_record()
        return os.fdopen(fd, "a+b")

    def remove(self, rel: str) -> None:
        """Remove ``rel`` if the command may replace it (a damaged part, recomputed)."""
        why = self.refusal(rel)
        if why:
            raise OutputError(f"{self.option}: {why}")
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.root / rel)
        if not self._managed(rel) and self.files.pop(rel, None) is not None:
            self._removed.add(rel)
            self._save_record()


class OutputFile:
    """One file a command writes (``track --out``, ``rally --animate``, ``bench --out``): the
    :class:`OutputFolder` guard of its folder, whose record ``.bimanual-<command>.json`` sits
    beside the file. Checked when built (before any work): the path
    (:func:`check_output_file`), then the guard's rules for the file."""

    def __init__(self, path: str | os.PathLike[str], command: str, *, option: str,
                 suffix: str | None = None, force: bool = False) -> None:
        self.path = check_output_file(path, option, suffix)
        self.folder = OutputFolder(self.path.parent, command, option=option, force=force,
                                   single=True)
        self.name = self.path.name
        self.folder.check([self.name])

    @contextlib.contextmanager
    def writing(self) -> Iterator[Path]:
        """A temporary path; on success it replaces the file (see
        :meth:`OutputFolder.writing`)."""
        with self.folder.writing(self.name) as tmp:
            yield tmp

    def write(self, write: Callable[[IO[bytes]], object]) -> None:
        self.folder.write(self.name, write)

    def write_bytes(self, data: bytes) -> None:
        self.folder.write_bytes(self.name, data)

    def write_text(self, text: str) -> None:
        self.folder.write_text(self.name, text)
