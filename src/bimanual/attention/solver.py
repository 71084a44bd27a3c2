r"""Running the method of :mod:`.method`: compiled or as Python, one thread or many.

:func:`solve_columns` is the one entry of every solve (single tasks, batches, rallies,
sweeps, the environment). It picks how the one source runs:

* **compiled** (numba, cached on disk after the first compilation, about 40 s on a 2-core
  machine): serial for small batches, parallel over chunks of tasks for batches of at least
  :data:`bimanual._codes.PARALLEL_MIN_BATCH`;
* **python** — the same source executed as plain Python (:func:`python_twin`): about 10 ms
  for a 10-step task instead of ~30 µs, but no compilation (and no numba import).

With ``backend="auto"`` (the default):

* the first solve of a process, when it is one small task (at most
  :data:`PYTHON_SMALL_WEIGHTS` weights, outside a :func:`many_solves` block), runs as
  Python even when numba's on-disk cache holds the compiled solver: loading it costs about
  1 s, the task as Python a few milliseconds. So a ``bimanual track`` of one task answers
  without loading numba at all. The rule counts tasks, not seconds, so which solve runs as
  Python does not depend on the machine's speed;
* otherwise the compiled solver runs when the entry point the work needs is compiled (in
  this process, or in numba's on-disk cache; each of :data:`ENTRIES` compiles on its own
  first use). While it is not, small batches run as Python until they have taken
  :data:`PYTHON_BUDGET_S` seconds in this process; anything larger compiles that entry point
  once, announced as a :class:`CompileWarning` (shown once per process by default; silence
  it with ``warnings.filterwarnings("ignore", category=bimanual.CompileWarning)``)
  and to the :func:`on_compile` callbacks (the CLI prints its own line instead).

The compiled and the Python run of the one source agree to rounding, not bit for bit (the
order of floating-point operations may differ); ``backend="compiled"`` makes every solve of
a process take the same path.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import os
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import bimanual._codes as _codes

from .._errors import CompileWarning, warn
from ..config import SolverOptions
from ..results import _outside_frames

__all__ = ["SolverOptions", "solve_columns", "solve_plan_columns", "execute_plan", "python_twin",
           "compiled_ready", "compile_now", "on_compile", "announce_compile", "many_solves",
           "python_budget", "ENTRIES", "PYTHON_BUDGET_S", "COMPILE_SECONDS"]

#: seconds of Python-mode solving a process may spend while the entry point it needs is
#: not compiled
PYTHON_BUDGET_S = 3.0
#: largest batch solved in Python mode while the entry point it needs is not compiled
PYTHON_MAX_BATCH = 16
#: tasks with at most this many attention weights count as small for the rule of the module
#: docstring (10 steps: 9 weights for eq. 10, 10 for eq. 24)
PYTHON_SMALL_WEIGHTS = 10
#: small tasks a process solves as Python before it loads the compiled solver from the
#: on-disk cache: one, so that a lone task never waits for the load
PYTHON_SMALL_TASKS = 1
#: the compile time announced (seconds; :func:`compile_now` from an empty cache)
COMPILE_SECONDS = 60

#: the compiled entry points of :mod:`.method` (numba dispatchers), each compiled (or loaded
#: from numba's on-disk cache) on its own first call: a batch of 50,000 tasks builds only the
#: parallel driver, one task only the serial one
ENTRIES = ("_solve_serial", "_solve_parallel", "execute", "_solve_coupled_serial",
           "execute_coupled")
#: the compiled entry points of :mod:`.plans` (juggling: plans of several balls), compiled on
#: their own first use like :data:`ENTRIES`
PLAN_ENTRIES = ("_plans_serial", "_plans_parallel")

#: the compiled modules of the method, in dependency order (the Python twin execs them so,
#: as members of :data:`_TWIN_PACKAGE`)
_TWIN_MODULES = (("lq", "model/lq.py", "bimanual.model"),
                 ("assembly", "attention/assembly.py", "bimanual.attention"),
                 ("kernel", "attention/kernel.py", "bimanual.attention"),
                 ("objective", "attention/objective.py", "bimanual.attention"),
                 ("margins", "attention/margins.py", "bimanual.attention"),
                 ("restoration", "attention/restoration.py", "bimanual.attention"),
                 ("method", "attention/method.py", "bimanual.attention"),
                 ("coupled", "attention/coupled.py", "bimanual.attention"),
                 ("plans", "attention/plans.py", "bimanual.attention"))
#: the entry points of :data:`ENTRIES` that live in :mod:`.coupled` (coupled actuators)
_COUPLED_ENTRIES = ("_solve_coupled_serial", "execute_coupled")

#: the name of the Python twin's package (:func:`python_twin`)
_TWIN_PACKAGE = "_bimanual_twin"

_state = {"python_s": 0.0, "small": 0, "ready": set(), "loaded": False, "many": 0,
          "announced": set()}
_TWIN: dict = {}
_TWIN_LOCK = threading.RLock()
_lock = threading.Lock()
_callbacks: list[Callable[[str], None]] = []
_DEFAULT_OPTIONS = SolverOptions()


@functools.cache
def _method():
    """The compiled method (imports numba on first use; the module once looked up, not
    imported on every solve)."""
    import bimanual.attention.method as method

    return method


@functools.cache
def _coupled():
    """The compiled drivers of coupled actuators (:mod:`.coupled`)."""
    import bimanual.attention.coupled as coupled

    return coupled


def _plans():
    """The compiled plans of several balls (imports numba on first use)."""
    import bimanual.attention.plans as plans

    return plans


def python_twin(package: str = _TWIN_PACKAGE):
    """:mod:`bimanual.attention.method` and the compiled modules it calls
    (:mod:`bimanual.model.lq`, :mod:`.assembly`, :mod:`.kernel`, :mod:`.objective`) executed as plain Python,
    without numba: the same source, for a process's first small task and small work while its
    entry point is not compiled (the rule of the module docstring), and for debugging. Built
    once per process and ``package``; ``python_twin().twins`` holds the modules by name
    (:mod:`.coupled` among them, and :mod:`.margins`, :mod:`.restoration` and :mod:`.plans`,
    the parts of juggling). Every solve shares the twin of the default ``package``; a caller
    that rebinds a twin's functions (:func:`bimanual.attention.path.solver_path` records the
    iterates so) names a package of its own."""
    with _TWIN_LOCK:  # built once: two threads building at once would share sys.modules names
        if package not in _TWIN:
            import importlib
            import sys
            import types
            from pathlib import Path

            root = Path(__file__).resolve().parent.parent

            def module(name: str, is_package: bool = False) -> types.ModuleType:
                mod = types.ModuleType(name)
                if is_package:
                    mod.__path__ = []
                sys.modules[name] = mod  # (relative imports and dataclasses look it up)
                return mod

            # a package of twins beside the real one: the modules' relative imports resolve to
            # its members, the decorators of bimanual._jit to plain functions, and the modules
            # that are not compiled to the real ones
            module(package, is_package=True)
            for sub in ("attention", "model"):
                module(f"{package}.{sub}", is_package=True)
            plain = module(f"{package}._jit")
            plain.jit = plain.jit_parallel = lambda fn: fn
            plain.prange = range
            for real in ("_codes", "_errors", "config"):
                sys.modules[f"{package}.{real}"] = importlib.import_module(f"bimanual.{real}")
            twins: dict = {}
            for name, rel, parent_real in _TWIN_MODULES:
                path = root / rel
                parent = parent_real.replace("bimanual", package, 1)
                mod = module(f"{parent}.{name}")
                mod.__dict__.update(__file__=str(path), __package__=parent)
                setattr(sys.modules[parent], name, mod)
                exec(compile(path.read_text(encoding="utf-8"), str(path), "exec"), mod.__dict__)
                twins[name] = mod
            twins["method"].twins = twins
            _TWIN[package] = twins["method"]
    return _TWIN[package]


@contextlib.contextmanager
def python_budget(seconds: float):
    """Within this block, let ``backend="auto"`` run up to ``seconds`` of Python-mode solving
    (in all) while an entry point is not compiled — for a job known to be small (one rally of
    the CLI), where compiling would take longer than solving as Python."""
    global PYTHON_BUDGET_S
    old = PYTHON_BUDGET_S
    PYTHON_BUDGET_S = max(old, float(seconds))
    try:
        yield
    finally:
        PYTHON_BUDGET_S = old


@contextlib.contextmanager
def many_solves():
    """Within this block, work is known to be more than a lone small task (a rally: 40-odd
    solves): ``backend="auto"`` skips the small-task Python rule of the module docstring and
    loads the compiled solver from the on-disk cache at once."""
    with _lock:
        _state["many"] += 1
    try:
        yield
    finally:
        with _lock:
            _state["many"] -= 1


def on_compile(callback: Callable[[str], None]) -> None:
    """Register ``callback(message)``, called once before the solver compiles."""
    _callbacks.append(callback)


def _index_ok(dispatcher) -> bool:
    """True when numba's on-disk cache holds a current build of ``dispatcher``."""
    try:
        cache_file = dispatcher._cache._cache_file
        return os.path.exists(cache_file._index_path) and bool(cache_file._load_index())
    except Exception:  # pragma: no cover - numba internals moved: assume not cached
        return False


def compiled_ready(entry: str | None = None) -> bool:
    """Whether the compiled entry point ``entry`` (one of :data:`ENTRIES`; None: every one)
    can run without compiling: built in this process or found in numba's on-disk cache."""
    if entry in _state["ready"]:  # (the common case: every solve after the first)
        return True
    names = ENTRIES if entry is None else (entry,)
    for name in names:
        if name not in ENTRIES + PLAN_ENTRIES:
            raise ValueError(f"entry must be one of {', '.join(ENTRIES + PLAN_ENTRIES)} or "
                             f"None, not {name!r}")
        if name in _state["ready"]:
            continue
        d = getattr(_plans() if name in PLAN_ENTRIES else
                    _coupled() if name in _COUPLED_ENTRIES else _method(), name)
        # a plain function under NUMBA_DISABLE_JIT=1 (no ``signatures``): nothing to compile
        if hasattr(d, "signatures") and not (d.signatures or _index_ok(d)):
            return False
        _state["ready"].add(name)
    return True


def _announce(entries: tuple[str, ...]) -> None:
    """The compile notice, once per process for each entry point of ``entries`` not
    announced yet (threads that reach a compile at once print one); the caller holds
    ``_lock``."""
    new = [e for e in entries if e not in _state["announced"]]
    if not new:
        return
    again = bool(_state["announced"])
    _state["announced"].update(new)
    msg = ("compiling one more part of the solver once (cached for later runs)" if again
           else f"compiling the solver once, up to about {COMPILE_SECONDS} seconds "
           "(cached for later runs)")
    if _callbacks:
        for cb in list(_callbacks):
            cb(msg)
    else:
        warn(msg, CompileWarning, stacklevel=_outside_frames())  # the user's line


def announce_compile() -> None:
    """The compile notice of this module (once per process), for a compile that runs
    elsewhere: a sweep's Dask workers build the solver while their client says so."""
    with _lock:
        _announce(ENTRIES)


def compile_now() -> float:
    """Compile (or load from cache) every entry point of :data:`ENTRIES` on a small problem,
    announced once when any of them is not cached; returns the seconds it took."""
    t0 = time.perf_counter()
    with _lock:
        if not compiled_ready():
            _announce(ENTRIES)  # one notice for every entry point built below
    opts = SolverOptions(backend="compiled")
    for b in (1, _codes.PARALLEL_MIN_BATCH):
        tasks = np.tile(np.array([1.0, 1.0, 0.03, np.inf, 0.0, 0.0, 0.3, 0.05]), (b, 1))
        opp = np.tile(np.array([1.0, 1.0, 0.1, 0.03, 1.0, 0.0]), (b, 1))
        for o in (None, opp):
            solve_columns(10, 4, tasks, o, opts)
    execute_plan(10, 4, tasks[0], None, np.zeros(4), opts)
    cpl = np.array([[0.5, _codes.IDLE_ACTIVE, 1.0, 1.0, 0.0, 0.0]])  # coupled actuators
    for o in (None, opp[:1]):
        solve_columns(10, 4, tasks[:1], o, opts, coupling=cpl)
    execute_plan(10, 4, tasks[0], None, np.zeros(4), opts, coupling=cpl[0])
    return time.perf_counter() - t0


def _threads() -> int:
    import numba

    return int(numba.get_num_threads())


def _backend(options: SolverOptions, b: int, m: int, entry: str) -> str:
    """``"compiled"`` or ``"python"`` for a batch of ``b`` tasks of ``m`` attention weights
    that the compiled entry point ``entry`` would run (the module docstring)."""
    if options.backend != "auto":
        return options.backend
    if not _state["loaded"] and not _state["many"] and m <= PYTHON_SMALL_WEIGHTS:
        with _lock:  # the check and the count together (threads: Dask's threaded workers)
            if _state["small"] + b <= PYTHON_SMALL_TASKS:
                _state["small"] += b
                return "python"  # decided before compiled_ready(), which imports numba
    if compiled_ready(entry):
        return "compiled"
    if b <= PYTHON_MAX_BATCH and _state["python_s"] < PYTHON_BUDGET_S:
        return "python"
    return "compiled"


#: workers left running by a KeyboardInterrupt (:func:`_interruptible`); the next long call
#: waits for them first, so that two parallel regions never run at once (numba's workqueue
#: layer aborts the process on concurrent use)
_ABANDONED: list[threading.Event] = []


def _wait(done: threading.Event) -> None:
    """Wait for a worker's ``done`` event (not ``Thread.join``: a join interrupted by
    Ctrl-C can leave ``is_alive()`` False while the thread still runs, CPython gh-90882)."""
    while not done.wait(0.05):  # a KeyboardInterrupt is raised here, in the main thread
        pass


def _interruptible(fn: Callable, *args, threads: int | None = None):
    """``fn(*args)`` in a worker thread while the main thread waits for it, so that Ctrl-C
    (handled by Python in the main thread only) interrupts a long compiled call at once: the
    compiled method releases the GIL. After a ``KeyboardInterrupt`` the worker finishes on its
    own (a daemon thread; its result is dropped) and the next call waits for it first.
    ``threads``: numba's thread count for the worker. From any other thread ``fn`` runs in
    place."""
    while _ABANDONED:
        _wait(_ABANDONED[0])
        _ABANDONED.pop(0)
    if threading.current_thread() is not threading.main_thread():
        return fn(*args)
    box: dict = {}
    done = threading.Event()

    def run() -> None:
        try:
            if threads is not None:
                import numba

                numba.set_num_threads(threads)
            box["out"] = fn(*args)
        except BaseException as exc:  # re-raised in the caller's thread
            box["exc"] = exc
        finally:
            done.set()

    # the caller's context goes along (what _errors.silenced silences, for one)
    threading.Thread(target=contextvars.copy_context().run, args=(run,), name="bimanual-solve",
                     daemon=True).start()
    try:
        _wait(done)
    except KeyboardInterrupt:
        _ABANDONED.append(done)
        raise
    if "exc" in box:
        raise box["exc"]
    return box["out"]


def _as_python(run: Callable[[], Any]) -> Any:
    """``run()``, a solve by the Python twin, its time (the twin's first build included)
    counted against :data:`PYTHON_BUDGET_S` (the rule of the module docstring)."""
    t0 = time.perf_counter()
    with np.errstate(all="ignore"):  # numba's error_model="numpy": inf/nan, no warnings
        out = run()
    with _lock:
        _state["python_s"] += time.perf_counter() - t0
    return out


def _announce_once(entry: str) -> None:
    """Announce the compilation of ``entry`` unless it is compiled (once, under the lock)."""
    if not compiled_ready(entry):
        with _lock:
            if not compiled_ready(entry):
                _announce((entry,))


def solve_columns(n: int, k: int, tasks: np.ndarray, opposing: np.ndarray | None,
                  options: SolverOptions | None = None,
                  riccati_above: int = _codes.RICCATI_THRESHOLD,
                  coupling: np.ndarray | None = None) -> dict:
    """Assemble, solve and plan ``b`` tasks given as columns (:func:`.method.solve_columns`:
    ``tasks`` (b, 8) in the order of :data:`bimanual._codes.TASK_COLUMNS`, ``opposing`` None
    or (b, ≥6)), compiled or as Python, on one thread or in parallel. Tasks with more than
    ``riccati_above`` weights use the ``O(N)`` Riccati kind of data and, under
    ``backend="auto"``, always run compiled (as Python they would take minutes).

    ``coupling`` (b, 6) in the order of :data:`bimanual._codes.COUPLING_COLUMNS`: the joint
    plan of coupled actuators (:func:`.coupled.solve_columns_coupled`, dense data, one
    thread; docs/coupling.md)."""
    opts = options or _DEFAULT_OPTIONS
    if coupling is not None:
        return _solve_coupled(n, k, tasks, opposing, coupling, opts)
    b = len(tasks)
    m = int(k) + int(opposing is not None)
    large = m > int(riccati_above)
    # the driver by size only: reading numba's thread count would import numba on the
    # Python path
    entry = "_solve_parallel" if b >= _codes.PARALLEL_MIN_BATCH else "_solve_serial"
    backend = "compiled" if opts.backend == "auto" and large else _backend(opts, b, m, entry)
    args = (n, k, tasks, opposing, int(opts.max_iterations), float(opts.tolerance))
    if backend == "python":
        return _as_python(lambda: python_twin().solve_columns(*args, 1, int(riccati_above)))
    threads = _threads() if b >= _codes.PARALLEL_MIN_BATCH else 1
    entry = "_solve_parallel" if threads > 1 else "_solve_serial"
    _announce_once(entry)
    fn = _method().solve_columns
    if b >= _codes.PARALLEL_MIN_BATCH or large:
        out = _interruptible(fn, *args, threads, int(riccati_above), threads=threads)
    else:
        out = fn(*args, threads, int(riccati_above))
    _state["ready"].add(entry)
    _state["loaded"] = True
    return out


def _run(entry: str, b: int, m: int, opts: SolverOptions, name: str, *args):
    """Run :mod:`.coupled`'s function ``name`` (compiled entry point ``entry``) by the
    backend rule of :func:`solve_columns` (coupled actuators: one thread, dense data)."""
    backend = _backend(opts, b, m, entry)
    if backend == "python":
        return _as_python(lambda: getattr(python_twin().twins["coupled"], name)(*args))
    _announce_once(entry)
    out = getattr(_coupled(), name)(*args)
    _state["ready"].add(entry)
    _state["loaded"] = True
    return out


def _solve_coupled(n: int, k: int, tasks: np.ndarray, opposing: np.ndarray | None,
                   coupling: np.ndarray, opts: SolverOptions) -> dict:
    b = int(np.shape(tasks)[0])
    m = int(k) + int(opposing is not None)
    return _run("_solve_coupled_serial", b, m, opts, "solve_columns_coupled", n, k, tasks,
                opposing, coupling, int(opts.max_iterations), float(opts.tolerance))


def execute_plan(n: int, k: int, tc: np.ndarray, oc: np.ndarray | None, w: np.ndarray,
                 options: SolverOptions | None = None,
                 riccati_above: int = _codes.RICCATI_THRESHOLD,
                 coupling: np.ndarray | None = None):
    """The executed plan of the lower layer (eq. 9, then eq. 2) for one task's columns and
    weights (:func:`.method.execute`, the code every solve executes its plan with), compiled
    or as Python by the rule of :func:`solve_columns`: ``(u, x_v, x_p)``, each (N-1,).
    With ``coupling`` (6,) the joint plan (:func:`.coupled.execute_coupled`): ``(u_R, x_v,
    x_p, u_L, x_vL, x_pL)``, the idle paddle's input and states last."""
    opts = options or _DEFAULT_OPTIONS
    has = oc is not None
    m = int(k) + int(has)
    u, xv, xp = np.empty(n - 1), np.empty(n - 1), np.empty(n - 1)
    oc = np.zeros(len(_codes.OPPOSING_COLUMNS)) if oc is None else np.ascontiguousarray(oc, float)
    if coupling is not None:
        ul, lv, lp = np.empty(n - 1), np.empty(n - 1), np.empty(n - 1)
        _run("execute_coupled", 1, m, opts, "execute_coupled", int(n), int(k), has,
             np.ascontiguousarray(tc, float), oc, np.ascontiguousarray(coupling, float),
             np.ascontiguousarray(w, float), u, ul, xv, xp, lv, lp)
        return u, xv, xp, ul, lv, lp
    args = (int(n), int(k), has, np.ascontiguousarray(tc, float), oc,
            np.ascontiguousarray(w, float), int(riccati_above), u, xv, xp)
    large = m > int(riccati_above)
    backend = ("compiled" if opts.backend == "auto" and large
               else _backend(opts, 1, m, "execute"))
    if backend == "python":
        with np.errstate(all="ignore"):
            python_twin().execute(*args)
        return u, xv, xp
    _announce_once("execute")
    _method().execute(*args)
    _state["ready"].add("execute")
    return u, xv, xp


def solve_plan_columns(n: int, k: int, tasks: np.ndarray, opposing: np.ndarray | None,
                       balls: np.ndarray, nballs: np.ndarray, capacity: np.ndarray,
                       options: SolverOptions | None = None) -> dict:
    """Solve ``b`` plans of several balls (:func:`.plans.solve_plans`; juggling), compiled or
    as Python by the rule of :func:`solve_columns` (entry points :data:`PLAN_ENTRIES`)."""
    opts = options or _DEFAULT_OPTIONS
    b = int(np.shape(tasks)[0])
    m = int(np.max(nballs, initial=1)) * (int(k) + int(opposing is not None))
    entry = "_plans_parallel" if b >= _codes.PARALLEL_MIN_BATCH else "_plans_serial"
    backend = _backend(opts, b, m, entry)
    args = (n, k, tasks, opposing, balls, nballs, capacity, int(opts.max_iterations),
            float(opts.tolerance))
    if backend == "python":
        return _as_python(lambda: python_twin().twins["plans"].solve_plans(*args, 1))
    threads = _threads() if b >= _codes.PARALLEL_MIN_BATCH else 1
    entry = "_plans_parallel" if threads > 1 else "_plans_serial"
    _announce_once(entry)
    fn = _plans().solve_plans
    if b >= _codes.PARALLEL_MIN_BATCH:
        out = _interruptible(fn, *args, threads, threads=threads)
    else:
        out = fn(*args, threads)
    _state["ready"].add(entry)
    _state["loaded"] = True
    return out
