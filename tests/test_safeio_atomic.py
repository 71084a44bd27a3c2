"""Tests of ``bimanual._safeio.atomic``: temporary files named by host and process, removed on
any exit or by the next run, and a full disk reported as such."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from bimanual._safeio import (
    OutputError,
    Terminated,
    atomic,
    atomic_path,
    remove_stale_temps,
)


def _dead_pid() -> int:
    """The id of a process of this host that has ended."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _temp_name(name: str, pid: int, host: str | None = None) -> str:
    return f".{name}.{host or atomic._HOST}-{pid}-abcd1234.tmp{Path(name).suffix}"



# ---------------------------------------------------------------- temporary files


def test_stale_temporaries_of_dead_processes_are_removed_and_nothing_else(tmp_path):
    dead = _dead_pid()
    stale = tmp_path / _temp_name("a.gif", dead)
    live = tmp_path / _temp_name("b.gif", os.getpid())
    other_host = tmp_path / _temp_name("c.gif", dead, host="zzzz" if atomic._HOST != "zzzz"
                                       else "yyyy")
    mine = tmp_path / ".a.gif.notours.tmp.gif"
    probe = tmp_path / f".bimanual-probe-{atomic._HOST}-{dead}-xyz"
    for f in (stale, live, other_host, mine):
        f.write_text("x")
    probe.mkdir()
    assert remove_stale_temps(tmp_path) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [live.name, other_host.name, mine.name])


def test_atomic_path_names_its_temporary_by_process_and_cleans_up_on_terminate(tmp_path):
    target = tmp_path / "x.png"
    with pytest.raises(Terminated), atomic_path(target) as tmp:
        assert tmp.name.startswith(f".x.png.{atomic._HOST}-{os.getpid()}-")
        assert tmp.name.endswith(".tmp.png")
        tmp.write_bytes(b"half")
        raise Terminated(signal.SIGTERM)
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_is_an_os_error_not_bad_input(tmp_path, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(atomic.os, "chmod", full)
    with pytest.raises(OSError) as exc, atomic_path(tmp_path / "x.json") as tmp:
        tmp.write_text("{}")
    assert not isinstance(exc.value, OutputError) and exc.value.errno == errno.ENOSPC
    assert "x.json" in exc.value.strerror and list(tmp_path.iterdir()) == []
