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

The parts: :mod:`~bimanual._safeio.text` (messages), :mod:`~bimanual._safeio.inputs`
(untrusted input), :mod:`~bimanual._safeio.atomic` (temporary files, atomic writes, signals)
and :mod:`~bimanual._safeio.folders` (output paths and the guard); every name is imported
from here.
"""

from __future__ import annotations

from .atomic import (
    OutputError,
    Terminated,
    atomic_path,
    atomic_write,
    atomic_write_bytes,
    atomic_write_text,
    is_temporary,
    raise_on_termination,
    received_signal,
    remove_stale_temps,
)
from .folders import (
    RECORD_LIMIT,
    IgnoredFilesWarning,
    OutputFile,
    OutputFolder,
    check_output_dir,
    check_output_file,
    refused_folder,
)
from .inputs import (
    MAX_TEXT_INPUT_BYTES,
    file_digest,
    probe_path,
    read_limited,
    read_limited_bytes,
    read_record,
)
from .text import given, printable, short

__all__ = ["OutputError", "IgnoredFilesWarning", "Terminated", "MAX_TEXT_INPUT_BYTES",
           "RECORD_LIMIT", "probe_path", "read_limited", "read_limited_bytes", "read_record",
           "atomic_write", "atomic_write_bytes", "atomic_write_text", "atomic_path",
           "check_output_dir", "check_output_file", "refused_folder", "remove_stale_temps",
           "raise_on_termination", "received_signal", "file_digest", "is_temporary", "OutputFolder", "OutputFile", "short",
           "printable", "given"]
