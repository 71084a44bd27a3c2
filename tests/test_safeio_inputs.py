"""Tests of ``bimanual._safeio.inputs``: the package's own records read back as untrusted
input."""

from __future__ import annotations

import os
import time

import pytest

from bimanual._safeio import (
    file_digest,
    read_record,
)

# ---------------------------------------------------------------- untrusted reads


def test_read_record_refuses_fifos_devices_links_folders_and_large_files(tmp_path):
    assert read_record(tmp_path / "missing", 10, ValueError) is None
    (tmp_path / "ok").write_bytes(b"12345")
    assert read_record(tmp_path / "ok", 10, ValueError) == b"12345"
    with pytest.raises(ValueError, match="larger than the 4 bytes limit"):
        read_record(tmp_path / "ok", 4, ValueError)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    zero = tmp_path / "zero"
    zero.symlink_to("/dev/zero")
    (tmp_path / "dir").mkdir()
    t0 = time.monotonic()
    for path, what in ((fifo, "named pipe"), (zero, "symbolic link"), (tmp_path / "dir",
                                                                       "folder")):
        with pytest.raises(ValueError, match=what):
            read_record(path, 1 << 20, ValueError)
    assert time.monotonic() - t0 < 5  # nothing blocked on the FIFO or read /dev/zero
    with pytest.raises(OSError):
        file_digest(fifo)
