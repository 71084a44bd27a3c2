"""Tests of running a sweep (``bimanual.sweeps.runner``, ``.cluster``, ``.store``, ``.table``):
in process and on Dask, resume, the output folder read back, and ``bimanual sweep``; the
sweep files themselves are tested in test_sweeps_spec.py."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import cli_runner
from sweep_helpers import TINY, tiny, write

distributed = pytest.importorskip("distributed")
pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")

from bimanual.cli import app  # noqa: E402
from bimanual.figures.sweep_plots import plot_heatmaps  # noqa: E402
from bimanual.sweeps import (  # noqa: E402
    RESULT_COLUMNS,
    SweepError,
    load_results,
    load_sweep,
    max_workers,
    parse_sweep,
    run_sweep,
)

runner = cli_runner()

@pytest.fixture(scope="module")
def client():
    """A real in-process dask.distributed scheduler with one worker."""
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as cluster, \
            distributed.Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def process_cluster():
    """A separate scheduler and worker process (the ``--scheduler ADDRESS`` path)."""
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster:
        yield cluster


@pytest.fixture(scope="module")
def reference(tmp_path_factory, client):
    """An uninterrupted run of TINY: (spec, table)."""
    out = tmp_path_factory.mktemp("ref")
    spec = parse_sweep(tiny(), "tiny.toml")
    run_sweep(spec, out, scheduler=client, progress=False)
    return spec, load_results(out)


# ---------------------------------------------------------------- execution on Dask


def test_tiny_sweep_on_a_real_scheduler(reference, client, tmp_path):
    spec, df = reference
    assert len(df) == 6 and list(df["point"]) == list(range(6))
    assert list(df.columns) == ["point", "chunk", "scenario", *spec.axes, *RESULT_COLUMNS]
    assert set(df["ended"]) <= {"completed", "miss", "infeasible"}
    assert (df["survived"] <= 3).all() and (df["attention_total"] >= df["attention_12"] - 1e-12
                                            ).all()
    assert list(df["chunk"]) == [0, 0, 1, 1, 2, 2]
    # a finished sweep reruns as a no-op
    out = tmp_path / "again"
    first = run_sweep(spec, out, scheduler=client, progress=False)
    second = run_sweep(spec, out, scheduler=client, progress=False)
    assert first.computed == (0, 1, 2) and first.skipped == ()
    assert second.computed == () and second.skipped == (0, 1, 2)
    pd.testing.assert_frame_equal(load_results(out), df)
    pd.testing.assert_frame_equal(second.to_frame(), df)  # SweepRun.to_frame
    text = repr(second)
    assert text.startswith("SweepRun('\u2026") and "/again', points=6, chunks=3, computed=0, " \
        "resumed=3, " in text
    assert len(repr(replace(second, computed=tuple(range(40_000))))) < 200  # not the chunks
    assert "SweepRun" in second._repr_html_()
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["spec_hash"] == spec.spec_hash and meta["chunks"] == 3
    assert sorted(p.name for p in (out / "parts").iterdir()) == [
        "chunk-00000.parquet", "chunk-00001.parquet", "chunk-00002.parquet"]


def test_resume_after_interruption_computes_only_missing_chunks(reference, client, tmp_path):
    spec, ref = reference
    out = tmp_path / "run"

    class Interrupted(Exception):
        pass

    def stop(_chunk):
        raise Interrupted

    with pytest.raises(Interrupted):
        run_sweep(spec, out, scheduler=client, progress=False, on_chunk=stop)
    written = sorted(int(p.stem.split("-")[1]) for p in (out / "parts").glob("chunk-*"))
    assert len(written) == 1  # the first chunk to arrive was saved
    assert not list((out / "parts").glob(".*"))  # no temporary files left behind
    with pytest.warns(UserWarning, match="1 of 3 chunks"):
        assert len(load_results(out)) == 2
    resumed = run_sweep(spec, out, scheduler=client, progress=False)
    assert resumed.skipped == tuple(written)
    assert resumed.computed == tuple(i for i in range(3) if i not in written)
    pd.testing.assert_frame_equal(load_results(out), ref)
    # a deleted part is recomputed, and only it
    (out / "parts" / "chunk-00001.parquet").unlink()
    again = run_sweep(spec, out, scheduler=client, progress=False)
    assert again.computed == (1,) and again.skipped == (0, 2)
    pd.testing.assert_frame_equal(load_results(out), ref)


def test_spec_hash_guards_resume(reference, client, tmp_path):
    spec, _ = reference
    out = tmp_path / "guard"
    run_sweep(spec, out, scheduler=client, progress=False)
    other = parse_sweep(tiny(collisions=2), "tiny.toml")
    with pytest.raises(SweepError, match="holds results of a different sweep"):
        run_sweep(other, out, scheduler=client, progress=False)


def test_separate_scheduler_process_by_address(reference, process_cluster, tmp_path):
    spec, ref = reference
    run = run_sweep(spec, tmp_path / "p", scheduler=process_cluster.scheduler_address,
                    progress=False)
    assert run.computed == (0, 1, 2)
    pd.testing.assert_frame_equal(load_results(tmp_path / "p"), ref)


def test_default_local_cluster(tmp_path):
    spec = parse_sweep(tiny(chunk_size=3, grid={"asymmetry": [0.0, 1.0]}), "t.toml")
    run = run_sweep(spec, tmp_path / "d", workers=1, progress=True, in_process=False)
    assert run.computed == (0,) and len(load_results(tmp_path / "d")) == 2


def test_a_small_sweep_runs_in_process_without_a_cluster(reference, tmp_path, monkeypatch):
    """Below IN_PROCESS_MAX_POINTS points to compute no cluster is started (its start-up
    would cost more than it saves); the parts are those of the Dask run, chunk by chunk, and
    a lockstep batch holds several chunks."""
    import bimanual.sweeps.runner as sw

    spec, ref = reference
    assert spec.n_points <= sw.IN_PROCESS_MAX_POINTS

    def no_cluster(*a, **k):
        raise AssertionError("a small sweep must not start a cluster")

    monkeypatch.setattr(distributed, "LocalCluster", no_cluster)
    batches = []
    simulate = sw._simulate
    monkeypatch.setattr(sw, "_simulate", lambda configs, progress=None: batches.append(
        len(configs)) or simulate(configs, progress))
    seen = []
    run = run_sweep(spec, tmp_path / "here", progress=True, on_chunk=seen.append)
    assert run.computed == (0, 1, 2) and seen == [0, 1, 2] and batches == [6]
    # the same rallies solved in another lockstep batch: equal to rounding
    pd.testing.assert_frame_equal(load_results(tmp_path / "here"), ref, check_exact=False,
                                  rtol=1e-9)
    # batches are whole chunks of at most IN_PROCESS_BATCH_POINTS points
    monkeypatch.setattr(sw, "IN_PROCESS_BATCH_POINTS", 4)
    assert list(sw._batches(spec, [0, 1, 2])) == [[0, 1], [2]]
    monkeypatch.setattr(sw, "IN_PROCESS_BATCH_POINTS", 1)
    assert list(sw._batches(spec, [0, 2])) == [[0], [2]]
    # above the size, the default is the local cluster; resuming counts what is left only
    monkeypatch.setattr(sw, "IN_PROCESS_MAX_POINTS", 3)
    with pytest.raises(AssertionError, match="must not start a cluster"):
        run_sweep(spec, tmp_path / "big", progress=False)
    (tmp_path / "here" / "parts" / "chunk-00001.parquet").unlink()
    assert run_sweep(spec, tmp_path / "here", progress=False).computed == (1,)
    with pytest.raises(ValueError, match="a scheduler or in_process, not both"):
        run_sweep(spec, tmp_path / "x", scheduler="tcp://127.0.0.1:1", in_process=True)


def test_workers_load_the_solver_once_and_the_client_announces_a_compile(
        reference, client, tmp_path, monkeypatch):
    """On Dask every worker loads the compiled solver before its first chunk; when one has to
    compile it, the client says so once (the CLI's line, or a CompileWarning), one worker
    compiles first and the others then load its build."""
    from helpers import new_solver_process

    import bimanual.sweeps.cluster as sw
    from bimanual.attention import solver

    spec, ref = reference
    new_solver_process(monkeypatch, loaded=True)
    notices: list[str] = []
    monkeypatch.setattr(solver, "_callbacks", [notices.append])
    log = tmp_path / "calls"  # what the workers ran (the functions reach them as copies)

    def record(what: str, value):
        with open(log, "a") as fh:
            fh.write(what + "\n")
        return value

    def calls() -> list[str]:
        out = log.read_text().split() if log.exists() else []
        log.unlink(missing_ok=True)
        return out

    monkeypatch.setattr(sw, "_worker_compiled", lambda: record("ready?", False))
    monkeypatch.setattr(sw, "_warm_worker", lambda: record("load", 0.0))
    run_sweep(spec, tmp_path / "a", scheduler=client, progress=False)
    assert notices == ["compiling the solver once, up to about 60 seconds (cached for later "
                       "runs)"]
    assert calls() == ["ready?", "load", "load"]  # one worker: it compiles, then "loads"
    # a second sweep of the process: the notice is not repeated
    run_sweep(spec, tmp_path / "b", scheduler=client, progress=False)
    assert len(notices) == 1 and calls() == ["ready?", "load", "load"]
    # workers whose cache holds the solver load it, silently
    monkeypatch.setattr(sw, "_worker_compiled", lambda: record("ready?", True))
    new_solver_process(monkeypatch, loaded=True)
    run_sweep(spec, tmp_path / "c", scheduler=client, progress=False)
    assert calls() == ["ready?", "load"] and len(notices) == 1
    pd.testing.assert_frame_equal(load_results(tmp_path / "c"), ref)


def test_without_callbacks_the_client_warns_once(client, monkeypatch):
    from helpers import new_solver_process

    import bimanual.sweeps.cluster as sw
    from bimanual import CompileWarning
    from bimanual.attention import solver

    new_solver_process(monkeypatch, loaded=True)
    monkeypatch.setattr(solver, "_callbacks", [])
    monkeypatch.setattr(sw, "_worker_compiled", lambda: False)
    monkeypatch.setattr(sw, "_warm_worker", lambda: 0.0)
    with pytest.warns(CompileWarning, match="compiling the solver once"):
        sw._load_solver(client)


def test_a_chunk_on_a_worker_leaves_the_compile_notice_to_the_client(reference,
                                                                     monkeypatch):
    import warnings

    import bimanual.sweeps.runner as sw
    from bimanual import CompileWarning
    from bimanual._errors import warn

    spec, ref = reference

    def compiling(configs, progress=None):  # the solver's notice is issued by _errors.warn
        warn("compiling", CompileWarning)
        return sw.simulate_rallies(configs)

    monkeypatch.setattr(sw, "_simulate", compiling)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = sw._run_chunk(spec, 1)
    assert list(table["point"]) == [2, 3]


def test_plot_heatmaps(reference):
    _, df = reference
    fig = plot_heatmaps(df, "asymmetry", "coordination.centering")
    axes = fig.get_axes()
    assert len(axes) == 4  # two heatmaps and their colour bars
    assert axes[0].get_xlabel() == "asymmetry"
    img = axes[0].get_images()[0].get_array()
    assert img.shape == (2, 3)
    with pytest.raises(ValueError, match="'nope' is not a column"):
        plot_heatmaps(df, "nope", "asymmetry")


def test_plot_heatmaps_into_given_axes(reference):
    from matplotlib.figure import Figure

    _, df = reference
    default = plot_heatmaps(df, "asymmetry", "coordination.centering")
    fig = Figure()
    a1, a2 = fig.subplots(2, 1)
    assert plot_heatmaps(df, "asymmetry", "coordination.centering", axes=(a1, a2)) is fig
    assert len(fig.axes) == 4 and fig._suptitle is None  # the two colour bars are added
    for ax, ref in zip((a1, a2), default.axes[:2], strict=True):
        np.testing.assert_array_equal(ax.get_images()[0].get_array(),
                                      ref.get_images()[0].get_array())


# ---------------------------------------------------------------- command line


def test_cli_runs_reports_and_plots(process_cluster, tmp_path):
    path = write(tmp_path, TINY)
    out = tmp_path / "out"
    args = ["sweep", str(path), "--out", str(out), "--scheduler",
            process_cluster.scheduler_address, "--quiet"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "6 points in 3 chunks (3 computed, 0 resumed)" in res.stdout
    assert "strong-coordination" in res.stdout
    assert (out / "summary.png").stat().st_size > 10_000
    res = runner.invoke(app, [*args, "--plot", "coordination.centering", "asymmetry"])
    assert res.exit_code == 0 and "(0 computed, 3 resumed)" in res.stdout
    # another spec into the same directory: exit 2, one line
    res = runner.invoke(app, [*args, "--collisions", "2"])
    assert res.exit_code == 2
    assert "different sweep" in res.stderr and res.stderr.count("\n") == 1


@pytest.mark.parametrize(("text", "extra", "expected"), [
    (TINY.replace("chunk_size", "chunk_sise"), [], "key 'chunk_sise': unknown key"),
    (TINY + "\n[random]\nsamples = 2\n", [], "key 'random'"),
    (TINY, ["--plot", "asymmetry", "left.damping"], "--plot: 'left.damping' is not a swept"),
    (TINY, ["--samples", "3"], "key 'random.samples'"),
    ("base = [", [], "not valid TOML"),
])
def test_cli_bad_input_exits_2_with_one_line(tmp_path, text, extra, expected):
    path = write(tmp_path, text)
    res = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "o"), *extra])
    assert res.exit_code == 2, res.output
    assert expected in res.stderr and res.stderr.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_cli_in_process_and_cluster_options(tmp_path, monkeypatch):
    import bimanual.sweeps as sw

    path = write(tmp_path, TINY)
    seen = []
    real = sw.run_sweep
    monkeypatch.setattr(sw, "run_sweep", lambda *a, **k: seen.append(k["in_process"]) or
                        real(*a, **k))
    res = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "o"), "--quiet",
                              "--in-process"])
    assert res.exit_code == 0, res.output
    assert "6 points in 3 chunks (3 computed, 0 resumed)" in res.stdout
    res = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "o"), "--quiet"])
    assert res.exit_code == 0 and seen == [True, None]
    for flag in ("--cluster", "--in-process"):
        res = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "p"), flag,
                                  "--scheduler", "tcp://127.0.0.1:1"])
        assert res.exit_code == 2 and f"{flag}: not with --scheduler" in res.stderr
        assert res.stderr.count("\n") == 1 and not (tmp_path / "p").exists()
    # the help states the size below which a sweep runs in process
    res = runner.invoke(app, ["sweep", "--help"])
    assert f"at most {sw.IN_PROCESS_MAX_POINTS:,} points" in " ".join(res.stdout.split())


def test_cli_missing_file_exits_2(tmp_path):
    res = runner.invoke(app, ["sweep", str(tmp_path / "nope.toml")])
    assert res.exit_code == 2 and "no such sweep file" in res.stderr


def test_rerun_of_a_finished_sweep_starts_no_cluster(reference, client, tmp_path,
                                                     monkeypatch):
    spec, ref = reference
    out = tmp_path / "done"
    run_sweep(spec, out, scheduler=client, progress=False)

    def no_cluster(*a, **k):
        raise AssertionError("a finished sweep must not start a cluster")

    monkeypatch.setattr(distributed, "LocalCluster", no_cluster)
    again = run_sweep(spec, out, progress=True)  # default scheduler: a local cluster
    assert again.computed == () and again.skipped == (0, 1, 2)
    pd.testing.assert_frame_equal(load_results(out), ref)
    res = runner.invoke(app, ["sweep", str(write(tmp_path, TINY)), "--out", str(out),
                              "--quiet"])
    assert res.exit_code == 0, res.output
    assert "(0 computed, 3 resumed)" in res.stdout


def test_bad_parts_are_detected_and_recomputed(reference, client, tmp_path):
    spec, ref = reference
    out = tmp_path / "bad"
    run_sweep(spec, out, scheduler=client, progress=False)
    manifest = [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]
    assert sorted(e["chunk"] for e in manifest) == [0, 1, 2]
    assert all(e["rows"] == 2 and len(e["sha256"]) == 64 for e in manifest)
    parts = out / "parts"
    (parts / "chunk-00000.parquet").write_bytes(b"")                     # empty
    data = (parts / "chunk-00001.parquet").read_bytes()
    (parts / "chunk-00001.parquet").write_bytes(data[: len(data) // 2])  # truncated
    with pytest.raises(SweepError, match="chunk-0000[01].parquet: unreadable Parquet part"):
        load_results(out)
    again = run_sweep(spec, out, scheduler=client, progress=False)
    assert again.computed == (0, 1) and again.skipped == (2,)
    pd.testing.assert_frame_equal(load_results(out), ref)
    # one altered byte with an intact footer: caught by the checksum
    data = bytearray((parts / "chunk-00002.parquet").read_bytes())
    data[10] ^= 0xFF
    (parts / "chunk-00002.parquet").write_bytes(bytes(data))
    assert run_sweep(spec, out, scheduler=client, progress=False).computed == (2,)
    # a complete part without a manifest line (crash between the two writes) is kept
    (out / "manifest.jsonl").write_text("")
    kept = run_sweep(spec, out, scheduler=client, progress=False)
    assert kept.computed == () and kept.skipped == (0, 1, 2)
    pd.testing.assert_frame_equal(load_results(out), ref)


def _server(mode: str):
    """A TCP server on localhost that accepts and then stays silent or sends garbage."""
    import socket
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns = []

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            conns.append(c)
            if mode == "huge-frame":  # frame count and a length of ~3 EiB
                c.sendall((1).to_bytes(8, "little") + (3 << 60).to_bytes(8, "little"))
            elif mode == "garbage":
                c.sendall(b"\xff" * 64)

    threading.Thread(target=serve, daemon=True).start()
    return srv, f"tcp://127.0.0.1:{srv.getsockname()[1]}"


@pytest.mark.parametrize("mode", ["silent", "garbage", "huge-frame"])
def test_scheduler_that_never_answers_or_answers_garbage_fails_fast(mode):
    import time

    from bimanual.sweeps import check_scheduler

    srv, address = _server(mode)
    try:
        t0 = time.perf_counter()
        with pytest.raises(SweepError, match="--scheduler: cannot connect to") as err:
            check_scheduler(address, timeout=1.0)
        assert time.perf_counter() - t0 < 5
        assert "\n" not in str(err.value)
        if mode == "silent":
            assert "no reply within 1 s" in str(err.value)
    finally:
        srv.close()


@pytest.mark.parametrize(("address", "fragment"), [
    ("foo://bar", "unknown address scheme 'foo'"),
    ("not an address", "missing port number"),
    ("", "give an address"),
])
def test_malformed_scheduler_address_exits_2_and_leaves_no_folder(tmp_path, address,
                                                                  fragment):
    out = tmp_path / "o"
    res = runner.invoke(app, ["sweep", str(write(tmp_path, TINY)), "--out", str(out),
                              "--scheduler", address, "--quiet"])
    assert res.exit_code == 2, res.output
    assert fragment in res.stderr and res.stderr.count("\n") == 1
    assert not out.exists()


@pytest.mark.parametrize("workers", [0, 2.5, True, 10**6])
def test_a_local_cluster_of_more_workers_than_cpus_is_refused_before_anything(tmp_path,
                                                                           workers):
    # --workers 100000 started processes until the machine gave out; one worker per CPU
    # is the most a local cluster gets
    out = tmp_path / "o"
    with pytest.raises(SweepError, match=r"^workers: must be an integer in 1\.\.") as exc:
        run_sweep(write(tmp_path, TINY), out, progress=False, workers=workers)
    assert "\n" not in str(exc.value) and not out.exists()
    res = runner.invoke(app, ["sweep", str(write(tmp_path, TINY)), "--out", str(out),
                              "--workers", str(max_workers() + 1), "--quiet"])
    assert res.exit_code == 2 and res.stderr.count("\n") == 1, res.output
    assert f"--workers: at most {max_workers()}" in res.stderr and not out.exists()


def test_silent_scheduler_times_out_with_one_line_and_no_folder(tmp_path, monkeypatch):
    import bimanual.sweeps.cluster as sw

    monkeypatch.setattr(sw, "SCHEDULER_TIMEOUT", 1.0)
    srv, address = _server("silent")
    out = tmp_path / "o"
    try:
        res = runner.invoke(app, ["sweep", str(write(tmp_path, TINY)), "--out", str(out),
                                  "--scheduler", address, "--quiet"])
    finally:
        srv.close()
    assert res.exit_code == 2, res.output
    assert "no reply within 1 s" in res.stderr and res.stderr.count("\n") == 1
    assert not out.exists()


@pytest.mark.parametrize("where", ["under-file", "proc"])
def test_out_under_a_file_or_in_proc_exits_2(tmp_path, where):
    (tmp_path / "f").write_text("x")
    out = tmp_path / "f" / "o" if where == "under-file" else Path("/proc/bimanual-test")
    res = runner.invoke(app, ["sweep", str(write(tmp_path, TINY)), "--out", str(out),
                              "--quiet"])
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith("--out: ") and res.stderr.count("\n") == 1


def test_sweep_file_limits_exit_2(tmp_path):
    deep = write(tmp_path, "a = " + "[" * 5000 + "]" * 5000, "deep.toml")
    for path, fragment in [(deep, "nested too deeply"), (Path("/dev/zero"), "larger than"),
                           (tmp_path, "is a folder")]:
        res = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "o")])
        assert res.exit_code == 2, res.output
        assert fragment in res.stderr and res.stderr.count("\n") == 1
    bom = write(tmp_path, "\ufeff" + TINY, "bom.toml")
    assert load_sweep(bom).n_points == 6


def test_sigint_prints_one_line_and_exits_130(process_cluster, tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from bimanual.attention.solver import compile_now

    # the cluster's worker loads (or compiles) the solver first, uninterrupted: what is
    # tested here is the interrupt of a running sweep, not a first compilation (which holds
    # the worker for minutes from an empty cache)
    with distributed.Client(process_cluster) as warm:
        warm.submit(compile_now, pure=False).result()
    slow = TINY.replace("collisions = 3", "collisions = 40").replace(
        "chunk_size = 2", "chunk_size = 1")
    # large enough that it cannot finish between its first part file and the interrupt, even
    # when the solver is fast and the host slow (200 samples once did, exit 0)
    slow += '\n[random]\nsamples = 20000\n"ball.position" = {low = -0.4, high = 0.4}\n'
    path = write(tmp_path, slow)
    out = tmp_path / "o"
    code = "import sys; from bimanual.cli import main; main(sys.argv[1:])"
    # the child starts with SIGINT at its default: a process started in the background of a
    # non-interactive shell (``cmd &``, ``nohup``) inherits SIGINT ignored, as POSIX wants for
    # background jobs, and then no Ctrl-C can reach it (the test would only wait)
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "sweep", str(path), "--out", str(out), "--scheduler",
         process_cluster.scheduler_address], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while time.time() < deadline and not list((out / "parts").glob("chunk-*.parquet")):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    # bounded, but generous: from an empty compile cache the worker may still be loading or
    # compiling the solver when the interrupt arrives (a warm run exits within seconds)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.strip()]
    assert lines == ["bimanual: interrupted"], err[-2000:]


def test_a_missing_package_of_the_sweep_extra_is_named_before_any_work(monkeypatch, tmp_path):
    """A base install (no pandas, no pyarrow) learned it only after the whole sweep ran."""
    import importlib.util

    import bimanual.sweeps as sweeps_mod

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name in ("pandas", "pyarrow", "distributed")
                        else real(name, *a))
    with pytest.raises(ImportError, match=r"a sweep needs the packages 'pandas', 'pyarrow' "
                                          r"\(not installed\): pip install 'bimanual\[sweep\]'"):
        sweeps_mod.check_packages(cluster=False)
    with pytest.raises(ImportError, match="'distributed'"):
        sweeps_mod.check_packages(cluster=True)

    def never(*a, **k):
        raise AssertionError("the sweep ran before its packages were checked")

    monkeypatch.setattr(sweeps_mod, "load_sweep", never)
    res = runner.invoke(app, ["sweep", "survival", "--samples", "1", "--out",
                              str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    assert res.stderr.strip() == ("bimanual: a sweep needs the packages 'pandas', 'pyarrow' "
                                  "(not installed): pip install 'bimanual[sweep]'")
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- juggling sweeps

JUGGLING = """
name = "juggling"
base = "strong-coordination"
collisions = 6
chunk_size = 4

[grid]
"juggling.balls" = [1, 2, 3]
"juggling.capacity" = [20.0, 1000.0]
"""


def test_a_juggling_sweep_runs_juggling_rallies_with_a_ball_column(tmp_path, one_backend):
    """Every point is the juggling rally of its config (K balls N // K apart, the capacity),
    one row per point; ball_results gives one row per ball whose costs add up to the
    point's."""
    from bimanual.rally.juggling import JugglingConfig, simulate_jugglings, spread_offsets
    from bimanual.rally.scenarios import load_scenario
    from bimanual.sweeps import BALL_COLUMNS, ball_results

    spec = load_sweep(write(tmp_path, JUGGLING))
    assert spec.juggling and spec.n_points == 6
    run_sweep(spec, tmp_path / "o", progress=False)
    df = load_results(tmp_path / "o")
    assert list(df.columns[-len(BALL_COLUMNS) - len(RESULT_COLUMNS):]) == [
        *RESULT_COLUMNS, *BALL_COLUMNS]
    base = replace(load_scenario("strong-coordination"), collisions=6)
    configs = [JugglingConfig(base, offsets=spread_offsets(k, base.horizon), capacity=c)
               for k in (1, 2, 3) for c in (20.0, 1000.0)]
    for row, res in zip(df.itertuples(index=False), simulate_jugglings(configs), strict=True):
        assert (row.ended, row.survived, row.balls) == (res.ended, res.survived,
                                                          res.config.balls)
        tot = res.totals()
        assert row.attention_total == pytest.approx(tot["attention"], rel=1e-12)
        assert row.control_total == pytest.approx(tot["control"], rel=1e-12)
    per = ball_results(df)
    assert len(per) == df["balls"].sum()
    assert list(per.columns[-4:]) == ["ball", "hits", "attention", "control"]
    assert sorted(per.loc[per["point"] == 5, "ball"]) == [0, 1, 2]
    sums = per.groupby("point")[["hits", "attention", "control"]].sum()
    np.testing.assert_allclose(sums["attention"], df["attention_total"], rtol=1e-12)
    np.testing.assert_allclose(sums["control"], df["control_total"], rtol=1e-12)
    np.testing.assert_array_equal(sums["hits"], df["survived"])
    with pytest.raises(SweepError, match="no per-ball column"):
        ball_results(df.drop(columns=["balls"]))


def test_one_ball_sweep_is_the_rally_sweep(tmp_path, one_backend):
    """A one-ball juggling point is the paper's rally (simulator.outside_workspace: one end
    rule): the same table as the plain sweep, the ending included (no-coordination leaves
    the workspace)."""
    text = ('name = "one"\nscenarios = ["no-coordination", "strong-coordination"]\n'
            'collisions = 16\n[grid]\n"ball.position" = [0.0, 0.3]\n')
    plain = load_sweep(write(tmp_path, text, "plain.toml"))
    one = load_sweep(write(tmp_path, text + '"juggling.balls" = [1]\n', "one.toml"))
    assert one.juggling and not plain.juggling
    run_sweep(plain, tmp_path / "p", progress=False)
    run_sweep(one, tmp_path / "j", progress=False)
    a, b = load_results(tmp_path / "p"), load_results(tmp_path / "j")
    assert "out_of_workspace" in set(a["ended"])
    assert list(a["ended"]) == list(b["ended"]) and list(a["survived"]) == list(b["survived"])
    for col in ("attention_total", "control_total", "attention_12", "control_12", "drift"):
        np.testing.assert_allclose(b[col], a[col], rtol=1e-12, atol=1e-12, err_msg=col)


def test_juggling_offsets_and_spacing_axes(tmp_path):
    """The offsets axis (a list per value) sets K; the spacing s gives 0, s, 2s, ...; the
    table stores the offsets as written."""
    spec = parse_sweep({"name": "o", "base": "juggle-2", "collisions": 4,
                        "grid": {"juggling.offsets": [[0, 1], [0, 3, 6]]}}, "o.toml")
    assert [c.offsets for c in spec.configs()] == [(0, 1), (0, 3, 6)]
    spaced = parse_sweep({"name": "s", "base": "juggle-3", "collisions": 4,
                          "grid": {"juggling.spacing": [1, 3]}}, "s.toml")
    assert [c.offsets for c in spaced.configs()] == [(0, 1, 2), (0, 3, 6)]
    from bimanual.rally.juggling import load_juggling

    base = load_juggling("juggle-3").capacity
    assert base is not None and all(c.capacity == base for c in spaced.configs())  # the base's
    run_sweep(spec, tmp_path / "o", progress=False)
    assert list(load_results(tmp_path / "o")["juggling.offsets"]) == ["[0, 1]", "[0, 3, 6]"]


def test_juggling_sweep_bases_and_draws_are_checked(tmp_path):
    per_ball = {"name": "b", "collisions": 4, "base": {
        "juggling": {"balls": 2, "offsets": [0, 3], "positions": [0.1, 0.2]}},
        "grid": {"juggling.balls": [1, 2]}}
    with pytest.raises(SweepError, match="key 'juggling.positions' of the base 'b': one value "
                       "per ball"):
        parse_sweep(per_ball, "b.toml")
    drawn = {"name": "r", "base": "juggle-2",
             "random": {"samples": 2, "juggling.balls": {"low": 1.0, "high": 3.0}}}
    with pytest.raises(SweepError, match="key 'random.juggling.balls': an integer or a list"):
        parse_sweep(drawn, "r.toml")
    capacity = parse_sweep({"name": "c", "base": "juggle-2", "collisions": 4, "random": {
        "samples": 3, "seed": 1, "juggling.capacity": {"low": 20.0, "high": 60.0}}}, "c.toml")
    caps = [c.capacity for c in capacity.configs()]
    assert all(20.0 <= c <= 60.0 for c in caps) and len(set(caps)) == 3
    bad = write(tmp_path, 'name = "bad"\nbase = "juggle-2"\n[grid]\n"juggling.balls" = [9]\n')
    res = runner.invoke(app, ["sweep", str(bad), "--out", str(tmp_path / "o"), "--quiet"])
    assert res.exit_code == 2 and res.stderr.count("\n") == 1
    assert "key 'juggling.balls'" in res.stderr and not (tmp_path / "o").exists()
