"""Output folders and files: the folders no command writes into (:func:`refused_folder`),
an output path checked before any work starts (:func:`check_output_dir`,
:func:`check_output_file`), and the guard of every command that writes
(:class:`OutputFolder`, :class:`OutputFile`)."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path, PurePosixPath
from typing import IO

from .atomic import (
    _FULL,
    OutputError,
    _probe_prefix,
    atomic_path,
    atomic_write_text,
    remove_stale_temps,
)
from .inputs import _kind, file_digest, probe_path, read_record
from .text import _why, printable, short

__all__ = ["IgnoredFilesWarning", "RECORD_LIMIT", "check_output_dir", "check_output_file",
           "refused_folder", "OutputFolder", "OutputFile"]

#: Largest record of what a command wrote (``.bimanual-<command>.json``, bytes).
RECORD_LIMIT = 16 << 20


class IgnoredFilesWarning(UserWarning):
    """Files in an output folder that its record does not name were left alone (one line
    naming them, once per folder and run)."""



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
