"""Tests of ``bimanual._safeio.folders``: the folders no command writes into, output paths
checked before any work, and the guard of every folder a command writes (OutputFolder,
OutputFile)."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest

from bimanual._safeio import (
    OutputError,
    OutputFile,
    OutputFolder,
    atomic_path,
    check_output_dir,
    file_digest,
    folders,
    refused_folder,
)

# ---------------------------------------------------------------- folders no command writes


@pytest.mark.parametrize("path", ["/", "/etc", "/usr", "/usr/local/share/x", "/proc/x",
                                  "/dev", "/tmp", "/var", "/home"])
def test_system_folders_and_the_root_are_refused(path):
    assert refused_folder(path) is not None


def test_home_and_repositories_are_refused_but_their_subfolders_are_not(tmp_path,
                                                                        monkeypatch):
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    assert refused_folder(home) == "it is your home folder"
    assert refused_folder(f"{home}/") == "it is your home folder"
    assert refused_folder(home / "results") is None
    repo = tmp_path / "repo"
    (repo / ".git").mkdir(parents=True)
    assert "holds a repository" in refused_folder(repo)
    assert refused_folder(repo / "results") is None
    assert "inside a repository" in refused_folder(repo / ".git" / "x")
    link = tmp_path / "to-etc"
    link.symlink_to("/etc")
    assert refused_folder(link) == "it is a system folder"  # resolved
    # the folder of a single output file: home and a repository's work tree are fine
    assert refused_folder(home, for_files=True) is None
    assert refused_folder(repo, for_files=True) is None
    assert refused_folder("/etc", for_files=True) is not None


def test_check_output_dir_refuses_before_probing(monkeypatch):
    def probe(folder):
        raise AssertionError(f"probed {folder}")  # nothing is created in a refused folder

    monkeypatch.setattr(folders, "_probe_folder", probe)
    for path in ("/", "/etc", "/usr/share"):
        with pytest.raises(OutputError, match="refusing to write into"):
            check_output_dir(path, "--out")



# ---------------------------------------------------------------- the guard


def test_the_guard_records_what_it_wrote_and_replaces_only_that(tmp_path):
    out = tmp_path / "out"
    g = OutputFolder(out, "demo")
    g.check(["a.txt", "sub/b.txt"])
    assert not out.exists()  # checking creates nothing
    g.write_text("a.txt", "one")
    g.write_text("sub/b.txt", "two")
    record = json.loads((out / ".bimanual-demo.json").read_text())
    assert record["written_by"] == "bimanual demo"
    assert set(record["files"]) == {"a.txt", "sub/b.txt"}
    again = OutputFolder(out, "demo")
    again.check(["a.txt", "sub/b.txt"])  # its own files may be rewritten
    again.write_text("a.txt", "three")
    (out / "a.txt").write_text("edited")
    (out / "user.txt").write_text("mine")
    for rel, why in (("a.txt", "was changed since bimanual demo wrote it"),
                     ("user.txt", "exists and was not written by bimanual demo")):
        with pytest.raises(OutputError, match=why):
            OutputFolder(out, "demo").check([rel])
    OutputFolder(out, "demo", force=True).write_text("user.txt", "forced")
    assert (out / "user.txt").read_text() == "forced"


@pytest.mark.parametrize("depth", [1, 2])
def test_the_guard_never_writes_through_a_link_at_any_depth(tmp_path, depth):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "victim.toml").write_text("keep")
    out = tmp_path / "out"
    parent = out / "a" if depth == 2 else out
    parent.mkdir(parents=True)
    (parent / "scenarios").symlink_to(outside)
    rel = "a/scenarios/victim.toml" if depth == 2 else "scenarios/victim.toml"
    for force in (False, True):
        g = OutputFolder(out, "demo", force=force)
        with pytest.raises(OutputError, match="is a symbolic link; refusing to write through"):
            g.check([rel])
        with pytest.raises(OutputError, match="symbolic link"):
            g.write_text(rel, "new")
    assert (outside / "victim.toml").read_text() == "keep"
    assert sorted(p.name for p in outside.iterdir()) == ["victim.toml"]


def test_links_fifos_and_read_only_files_are_replaced_only_with_force(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim"
    victim.write_text("keep")
    (out / "link").symlink_to(victim)
    os.mkfifo(out / "fifo")
    (out / "ro").write_text("protected")
    os.chmod(out / "ro", 0o444)
    g = OutputFolder(out, "demo")
    g.write_text("ro2", "x")
    os.chmod(out / "ro2", 0o444)  # even a file it wrote, once made read-only
    for rel, why in (("link", "symbolic link"), ("fifo", "named pipe"), ("ro", "read-only"),
                     ("ro2", "read-only")):
        with pytest.raises(OutputError, match=why):
            OutputFolder(out, "demo").check([rel])
    forced = OutputFolder(out, "demo", force=True)
    for rel in ("link", "fifo", "ro", "ro2"):
        forced.write_text(rel, "new")
        assert (out / rel).is_file() and not (out / rel).is_symlink()
    assert victim.read_text() == "keep"


@pytest.mark.parametrize("content", [b"", b"not json", b"[]", b'{"files": []}',
                                     b'{"files": {"../x": "' + b"0" * 64 + b'"}}',
                                     b'{"files": {"a": 1}}', b"[" * 100000])
def test_a_damaged_record_is_refused_with_one_line_or_restarted_with_force(tmp_path, content):
    (tmp_path / ".bimanual-demo.json").write_bytes(content)
    with pytest.raises(OutputError, match="is not a record of bimanual demo") as exc:
        OutputFolder(tmp_path, "demo")
    assert "\n" not in str(exc.value)
    OutputFolder(tmp_path, "demo", force=True).write_text("a", "x")
    assert set(json.loads((tmp_path / ".bimanual-demo.json").read_text())["files"]) == {"a"}


@pytest.mark.parametrize("kind", ["fifo", "zero", "dir"])
def test_a_record_that_is_not_a_regular_file_is_never_read(tmp_path, kind):
    record = tmp_path / ".bimanual-demo.json"
    if kind == "fifo":
        os.mkfifo(record)
    elif kind == "zero":
        record.symlink_to("/dev/zero")
    else:
        record.mkdir()
    with pytest.raises(OutputError, match="bimanual demo"):
        OutputFolder(tmp_path, "demo")
    if kind != "dir":  # with --force the record is replaced (a link is never followed)
        OutputFolder(tmp_path, "demo", force=True).write_text("a", "x")
        assert record.is_file() and not record.is_symlink()


def test_a_kill_between_the_record_and_the_replacement_leaves_an_accepted_folder(tmp_path):
    g = OutputFolder(tmp_path, "demo")
    g.write_text("a.txt", "old")
    seen = []

    class Killed(BaseException):
        pass

    def kill_after_the_record(tmp):
        seen.append(json.loads((tmp_path / ".bimanual-demo.json").read_text())["files"])
        raise Killed  # the process dies here: the record names old and new, the file is old

    with pytest.raises(Killed), atomic_path(tmp_path / "a.txt",
                                            before_replace=kill_after_the_record) as tmp:
        tmp.write_text("new")
        g.files["a.txt"] = (file_digest(tmp_path / "a.txt"), file_digest(tmp))
        g._save_record()
    assert isinstance(seen[0]["a.txt"], list) and len(seen[0]["a.txt"]) == 2
    OutputFolder(tmp_path, "demo").check(["a.txt"])  # old content: accepted
    (tmp_path / "a.txt").write_text("new")
    OutputFolder(tmp_path, "demo").check(["a.txt"])  # new content: accepted


def test_two_runs_writing_one_folder_keep_each_others_records(tmp_path):
    a, b = OutputFolder(tmp_path, "demo"), OutputFolder(tmp_path, "demo")
    a.write_text("a", "1")
    b.write_text("b", "2")  # b read the record before a wrote: merged, not lost
    OutputFolder(tmp_path, "demo").check(["a", "b"])


def test_an_unwritable_subfolder_is_found_before_any_work(tmp_path, monkeypatch):
    (tmp_path / "data").mkdir()
    real = folders._probe_folder

    def probe(folder):
        if Path(folder).name == "data":
            raise OSError(errno.EACCES, "Permission denied")
        real(folder)

    monkeypatch.setattr(folders, "_probe_folder", probe)
    with pytest.raises(OutputError, match="data' is not writable"):
        OutputFolder(tmp_path, "demo").check(["table.md", "data/x.json"])


def test_output_file_keeps_its_record_beside_it(tmp_path):
    target = tmp_path / "r.json"
    OutputFile(target, "demo", option="--out").write_text("1")
    OutputFile(target, "demo", option="--out").write_text("2")  # its own: replaced
    assert target.read_text() == "2"
    (tmp_path / "mine.json").write_text("user")
    with pytest.raises(OutputError, match="another file name"):
        OutputFile(tmp_path / "mine.json", "demo", option="--out")
    with pytest.raises(OutputError, match="its folder is a system folder"):
        OutputFile("/dev/stdout.json", "demo", option="--out")
