"""How :mod:`bimanual.attention.solver` runs the one source: ``backend="auto"``'s rule (a
lone small task as Python without importing numba, more work compiled), the compile notices
per entry point, and the executed plan shared with the environment."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import new_solver_process

from bimanual import SolverOptions, TrackingTask, solve_tracking
from bimanual.attention import solver

EXAMPLE = Path(__file__).resolve().parents[1] / "src" / "bimanual" / "examples" / "task.json"


@pytest.fixture
def fresh(monkeypatch):
    """The rule's state of a new process (nothing loaded, no Python time spent), with the
    on-disk cache reported present."""
    new_solver_process(monkeypatch)
    monkeypatch.setattr(solver, "compiled_ready", lambda entry=None: True)
    return solver


def test_the_first_small_task_runs_as_python_the_next_compiled(fresh):
    small = fresh.PYTHON_SMALL_WEIGHTS
    assert fresh.PYTHON_SMALL_TASKS == 1
    assert fresh._backend(SolverOptions(), 1, small, "_solve_serial") == "python"
    assert fresh._state["small"] == 1
    assert fresh._backend(SolverOptions(), 1, small, "_solve_serial") == "compiled"
    assert fresh._backend(SolverOptions(), 1, 9, "_solve_serial") == "compiled"


@pytest.mark.parametrize("b, m", [(2, 9), (1, 11), (1, 400)])
def test_larger_work_loads_the_cached_compiled_solver(fresh, b, m):
    assert fresh._backend(SolverOptions(), b, m, "_solve_serial") == "compiled"
    assert fresh._state["small"] == 0  # and leaves the rule's one task unspent


def test_the_rule_ends_once_compiled_is_loaded(fresh, monkeypatch):
    monkeypatch.setitem(fresh._state, "loaded", True)
    assert fresh._backend(SolverOptions(), 1, 9, "_solve_serial") == "compiled"


def test_many_solves_skips_the_small_task_rule(fresh):
    with fresh.many_solves():
        assert fresh._backend(SolverOptions(), 1, 9, "_solve_serial") == "compiled"
        with fresh.many_solves():
            pass
        assert fresh._backend(SolverOptions(), 1, 9, "_solve_serial") == "compiled"
    assert fresh._backend(SolverOptions(), 1, 9, "_solve_serial") == "python"


def test_explicit_backends_are_kept_and_not_counted(fresh):
    assert fresh._backend(SolverOptions(backend="compiled"), 1, 9, "_solve_serial") == "compiled"
    assert fresh._backend(SolverOptions(backend="python"), 1, 9, "_solve_serial") == "python"
    assert fresh._backend(SolverOptions(backend="python"), 10_000, 400, "_solve_serial") == "python"
    assert fresh._state["small"] == 0
    assert fresh._backend(SolverOptions(), 1, 9, "_solve_serial") == "python"


def test_concurrent_first_solves_take_the_one_python_slot(fresh):
    """Threads (e.g. Dask's threaded workers) deciding at once: one runs as Python."""
    import threading

    n = 8
    gate = threading.Barrier(n)
    picks: list[str] = []

    def decide() -> None:
        gate.wait()
        picks.append(fresh._backend(SolverOptions(), 1, 9, "_solve_serial"))

    threads = [threading.Thread(target=decide) for _ in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(picks) == ["compiled"] * (n - 1) + ["python"]


def test_rally_solves_count_as_many_solves(monkeypatch):
    """Every collision's solve of a rally (simulate_rallies, and stability's and the
    estimate study's own rallies: all through ``_Rallies.step``) skips the small-task
    rule."""
    from bimanual.rally import simulator
    from bimanual.scenarios import load_scenario

    seen = []

    def spy(*args, **kwargs):
        seen.append(solver._state["many"])
        raise RuntimeError("stop")

    monkeypatch.setattr(simulator, "solve_arrays", spy)
    with pytest.raises(RuntimeError, match="stop"):
        simulator.simulate_rally(load_scenario("strong-coordination"), collisions=1)
    assert seen == [1] and solver._state["many"] == 0


def test_the_example_task_is_solved_without_numba_and_agrees_with_compiled():
    """In a new process the shipped example (``bimanual track``'s first answer) runs as
    Python, numba never imported; its optimum equals the compiled one to rounding. The
    next task loads the compiled solver (from the on-disk cache, filled here first)."""
    solver.compile_now()
    d = json.loads(EXAMPLE.read_text())
    fields = dict(horizon=d["horizon"], damping=d["damping"],
                  control_penalty=d["control_penalty"], margin=d["margin"],
                  paddle_position=d["paddle"]["position"],
                  paddle_velocity=d["paddle"]["velocity"],
                  ball_position=d["ball"]["position"], ball_velocity=d["ball"]["velocity"])
    code = f"""
import json, sys
from bimanual import TrackingTask, solve_tracking
from bimanual.attention import solver
task = TrackingTask(**{fields!r})
r = solve_tracking(task)
first = "numba" in sys.modules
runs = []
for _ in range(solver.PYTHON_SMALL_TASKS):
    solve_tracking(task)
    runs.append(solver._state["loaded"])
print(json.dumps([r.status.label, r.objective, list(r.attention), first, runs]))
"""
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout
    label, objective, attention, numba_loaded, loaded = json.loads(out)
    assert not numba_loaded
    assert loaded == [True]
    ref = solve_tracking(TrackingTask(**fields), SolverOptions(backend="compiled"))
    assert label == ref.status.label == "optimal"
    assert objective == pytest.approx(ref.objective, rel=1e-12)
    np.testing.assert_allclose(attention, ref.attention, rtol=1e-9, atol=1e-12)



class _Dispatcher:
    """Stands for a numba dispatcher with nothing compiled in this process."""

    def __init__(self, name: str):
        self.name, self.signatures = name, []

    def __call__(self, *args):  # the plan's entry point (``execute``): a no-op
        return None


class _StubMethod:
    """:mod:`.method` as the readiness check sees it, with ``solve_columns`` a no-op, so
    that nothing here compiles."""

    def __init__(self):
        for name in solver.ENTRIES:
            setattr(self, name, _Dispatcher(name))

    @staticmethod
    def solve_columns(*args):
        return "ran"

    @staticmethod
    def execute(*args):
        return None

    @staticmethod
    def solve_columns_coupled(*args):  # the coupled actuators' driver (its entry points
        return "ran"  # are _solve_coupled_serial and execute_coupled)


@pytest.fixture
def only_parallel_cached(monkeypatch):
    """A process whose on-disk cache holds the parallel driver only (what a first
    ``bimanual track`` of a large JSONL file leaves); returns the compile notices."""
    new_solver_process(monkeypatch, loaded=True)
    monkeypatch.setattr(solver, "_method", _StubMethod)
    monkeypatch.setattr(solver, "_coupled", _StubMethod)
    monkeypatch.setattr(solver, "_index_ok", lambda d: d.name == "_solve_parallel")
    notices: list[str] = []
    monkeypatch.setattr(solver, "_callbacks", [notices.append])
    return notices


def test_readiness_is_per_compiled_entry(only_parallel_cached, monkeypatch):
    """A cached parallel driver does not make a lone task ready (its serial driver still
    compiles): the notice is printed for the driver that runs, and only for it."""
    assert solver.compiled_ready("_solve_parallel")
    assert not solver.compiled_ready("_solve_serial")
    assert not solver.compiled_ready("execute")
    assert not solver.compiled_ready()
    with pytest.raises(ValueError, match="entry must be one of"):
        solver.compiled_ready("solve_columns")
    monkeypatch.setattr(solver, "_threads", lambda: 2)
    tasks = np.tile([1.0, 1.0, 0.03, np.inf, 0.0, 0.0, 0.3, 0.05], (500, 1))
    opts = SolverOptions(backend="compiled")
    # a large batch runs the cached parallel driver: no notice
    assert solver.solve_columns(10, 9, tasks, None, opts) == "ran"
    assert only_parallel_cached == []
    # a lone task runs the serial driver, not cached: the notice, once
    for _ in range(2):
        assert solver.solve_columns(10, 9, tasks[:1], None, opts) == "ran"
    assert len(only_parallel_cached) == 1
    assert "compiling the solver once" in only_parallel_cached[0]
    assert solver.compiled_ready("_solve_serial")


def test_small_work_waits_for_no_compile_of_an_uncached_driver(only_parallel_cached):
    """With only the parallel driver cached, a small batch runs as Python (within the
    budget) rather than compiling the serial driver; a large one runs compiled."""
    assert solver._backend(SolverOptions(), 2, 9, "_solve_serial") == "python"
    assert solver._backend(SolverOptions(), 5_000, 9, "_solve_parallel") == "compiled"


@pytest.mark.parametrize("threads, b", [(1, 1), (2, 1), (1, 64), (2, 2), (2, 64), (4, 500)])
def test_the_driver_follows_batch_size_and_threads(monkeypatch, threads, b):
    """:func:`.method.solve_columns` calls the parallel driver for more than one task on
    more than one thread, else the serial one (both drivers stubbed: nothing runs)."""
    from bimanual.attention import method

    called = []
    for name in ("_solve_serial", "_solve_parallel"):
        monkeypatch.setattr(method, name, lambda *a, _n=name: called.append(_n))
    tasks = np.tile([1.0, 1.0, 0.03, np.inf, 0.0, 0.0, 0.3, 0.05], (b, 1))
    method.solve_columns(10, 9, tasks, None, 300, 1e-12, threads)
    assert called == ["_solve_parallel" if threads > 1 and b > 1 else "_solve_serial"]


def test_entries_name_the_dispatchers():
    from bimanual.attention import coupled, method

    assert all(hasattr(getattr(coupled if name in solver._COUPLED_ENTRIES else method, name),
                       "signatures") for name in solver.ENTRIES)


def test_the_executed_plan_is_the_solves_own(rng):
    """:func:`solver.execute_plan` (the environment's lower layer) gives, for a result's
    weights, the plan the solve executed: the same function, to rounding."""
    from conftest import random_task

    from bimanual import Coordination, solve_attention
    from bimanual.config import opposing_columns, task_columns

    for coordinated in (False, True):
        task = random_task(rng, attention_dims=4)
        coord = Coordination(1.2, 1.0, 0.1) if coordinated else None
        res = solve_attention(task, coord)
        w = res.attention[task.horizon - 1 - 4:]
        if coordinated:
            w = np.append(w, res.velocity_attention)
        u, xv, xp = solver.execute_plan(task.horizon, 4, task_columns(task)[0],
                                        opposing_columns(coord)[0] if coordinated else None, w)
        np.testing.assert_allclose(u, res.control, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(xp, res.paddle_position, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(xv, res.paddle_velocity, rtol=1e-13, atol=1e-15)


def test_without_jit_nothing_counts_as_compiling(monkeypatch):
    """Under ``NUMBA_DISABLE_JIT=1`` the entry points are plain functions (no
    ``signatures``): ready, so no compile notice is printed for them."""

    class Plain:
        def __init__(self):
            for name in solver.ENTRIES:
                setattr(self, name, lambda *a: None)

    monkeypatch.setitem(solver._state, "ready", set())
    monkeypatch.setattr(solver, "_method", Plain)
    monkeypatch.setattr(solver, "_coupled", Plain)
    assert solver.compiled_ready()


def test_a_notice_is_printed_once_per_entry_point(only_parallel_cached):
    """Threads reaching the same compile one after another (the second one still sees it
    not cached while the first compiles) print one notice."""
    with solver._lock:
        solver._announce(("_solve_serial",))
        solver._announce(("_solve_serial",))
    assert len(only_parallel_cached) == 1
    with solver._lock:
        solver._announce(("_solve_serial", "execute"))
    assert len(only_parallel_cached) == 2
    # a later compile in the same process does not claim to compile "the solver" again
    assert only_parallel_cached[1].startswith("compiling one more part of the solver once")


def test_reproduce_builds_every_entry_point_first(monkeypatch, tmp_path):
    """``reproduce`` uses every entry point: it compiles them together first (one notice),
    before the first rally; nothing is compiled when they are all cached."""
    from bimanual.studies import reproduce as rep

    calls = []
    monkeypatch.setattr(rep, "compiled_ready", lambda entry=None: False)
    monkeypatch.setattr(rep, "compile_now", lambda: calls.append("compile") or 0.0)

    def stop(*a, **kw):
        calls.append("rallies")
        raise RuntimeError("stop")

    monkeypatch.setattr(rep, "simulate_rallies", stop)
    stages = []
    with pytest.raises(RuntimeError, match="stop"):
        rep.reproduce(tmp_path / "out", progress=lambda done, total, stage: stages.append(stage))
    assert calls == ["compile", "rallies"]
    assert stages[0] == "compiling the solver (once)"
    calls.clear()
    monkeypatch.setattr(rep, "compiled_ready", lambda entry=None: True)
    with pytest.raises(RuntimeError, match="stop"):
        rep.reproduce(tmp_path / "out2")
    assert calls == ["rallies"]


def test_compile_now_announces_once(only_parallel_cached):
    """``compile_now`` builds every entry point with one notice, not one per entry point
    (a first ``bimanual bench`` printed it four times)."""
    solver.compile_now()
    assert len(only_parallel_cached) == 1
    assert solver.compiled_ready()
    solver.compile_now()  # everything ready: no notice
    assert len(only_parallel_cached) == 1


def test_a_python_batch_never_imports_numba():
    """``backend="python"`` on a batch large enough for the parallel driver still runs
    without numba (choosing the driver must not read numba's thread count)."""
    code = """
import sys
from bimanual import SolverOptions, TrackingTask, solve_many
t = TrackingTask(horizon=10, damping=1.0, control_penalty=1.0, margin=0.03,
                 paddle_position=0.0, paddle_velocity=0.0, ball_position=0.3,
                 ball_velocity=0.05)
res = solve_many([t] * 70, options=SolverOptions(backend="python"))
print(res[0].status.label, "numba" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout.split()
    assert out == ["optimal", "False"]


def test_announce_compile_is_the_same_notice_once(only_parallel_cached, monkeypatch):
    """A compile that runs elsewhere (a sweep's Dask workers) is announced by the caller with
    the module's one notice, once per process; without a callback it is a CompileWarning,
    exported at the top level with its documented filter."""
    import warnings

    import bimanual

    solver.announce_compile()
    solver.announce_compile()
    assert only_parallel_cached == ["compiling the solver once, up to about "
                                    f"{solver.COMPILE_SECONDS} seconds (cached for later runs)"]
    new_solver_process(monkeypatch, loaded=True)
    monkeypatch.setattr(solver, "_callbacks", [])
    with pytest.warns(bimanual.CompileWarning, match="compiling the solver once") as rec:
        solver.announce_compile()
    assert rec[0].filename == __file__  # it points at the caller's line, not the library's
    new_solver_process(monkeypatch, loaded=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", category=bimanual.CompileWarning)
        solver.announce_compile()
    assert "CompileWarning" in bimanual.__all__


def test_the_compile_notice_is_the_top_level_warning(only_parallel_cached, monkeypatch):
    """Without a progress callback the notice is a ``bimanual.CompileWarning``, the class the
    docs tell a user to filter; filtering it silences the notice."""
    import warnings

    import bimanual

    monkeypatch.setattr(solver, "_callbacks", [])
    with pytest.warns(bimanual.CompileWarning, match="compiling the solver once"):
        with solver._lock:
            solver._announce(("_solve_serial",))
    with warnings.catch_warnings():
        warnings.filterwarnings("error")
        warnings.filterwarnings("ignore", category=bimanual.CompileWarning)
        with solver._lock:
            solver._announce(("execute",))
