r"""Running the method of :mod:`.method`: options, compiled or Python, one thread or many.

:func:`solve_batch` is the one entry of every solve (single tasks, batches, rallies, sweeps).
It picks how the same source runs:

* **compiled** (numba, cached on disk after the first compilation): serial for small
  batches, parallel over chunks of tasks for batches of at least
  :data:`._codes.PARALLEL_MIN_BATCH`;
* **python** — the same source executed as plain Python (:func:`python_twin`): about
  0.08 s for the 10-step example instead of ~0.1 ms (0.2-0.4 s for a coordinated task, up
  to ~1 s for a hard one), but no compilation (and no numba import).

With ``backend="auto"`` (the default):

* the first solve of a process, when it is one small task (at most
  :data:`PYTHON_SMALL_WEIGHTS` weights, outside a :func:`many_solves` block), runs as
  Python even when numba's on-disk cache holds the compiled solver. Loading it from the
  cache costs about 1.1 s (numba's import, its target's registries, the cached machine
  code; measured with the cache warm), the shipped 10-step example takes 0.08 s as Python:
  so a ``bimanual track`` of one task answers without loading numba at all, and work that
  turns out larger loses that one task's Python time (typically 0.1-0.4 s, about 1 s for a
  hard one) before it loads the compiled solver. The rule counts tasks, not seconds, so
  which solve runs as Python does not depend on the machine's speed;
* otherwise the compiled solver runs when the entry point the work needs is compiled (in
  this process, or in numba's on-disk cache; each of :data:`ENTRIES` — the serial driver,
  the parallel one for batches, the attention-space one — compiles on its own first use).
  While it is not, small batches run as Python until they have taken
  :data:`PYTHON_BUDGET_S` seconds in this process; anything larger compiles that entry
  point once (a few minutes on a 2-core machine), announced through :func:`on_compile`
  callbacks (the
  CLI prints it on stderr) and the ``bimanual`` logger. So a first ``bimanual track`` or
  ``bimanual rally`` answers in seconds, and only work that needs the compiled solver waits
  for it.

The compiled and the Python run of the one source agree to rounding (a few ulp), not bit for
bit (``eigh`` and the order of floating-point operations may differ): ``backend="compiled"``
makes every solve of a process take the same path.
"""

from __future__ import annotations

import contextlib
import logging
import numbers
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import _codes

__all__ = ["SolverOptions", "BatchSolution", "solve_batch", "solve_columns", "solve_one",
           "compiled_ready", "compile_now", "on_compile", "many_solves", "PYTHON_BUDGET_S",
           "COMPILE_SECONDS"]

_log = logging.getLogger("bimanual")

#: seconds of Python-mode solving a process may spend while the entry point it needs is
#: not compiled
PYTHON_BUDGET_S = 3.0
#: largest batch solved in Python mode while the entry point it needs is not compiled
PYTHON_MAX_BATCH = 16
#: tasks with at most this many attention weights count as small for the rule of the module
#: docstring (10 steps: 9 weights for eq. 10, 10 for eq. 24; as Python the example takes
#: 0.08 s, a coordinated task 0.2-0.4 s, a hard one with ~150 iterations about 1 s)
PYTHON_SMALL_WEIGHTS = 10
#: small tasks a process solves as Python before it loads the compiled solver from the
#: on-disk cache (about 1.1 s): one, so that a lone task never waits for the load and more
#: work loses at most one task's Python time
PYTHON_SMALL_TASKS = 1
#: the compile time announced (measured: :func:`compile_now` took 220 s wall on a busy
#: 2-core machine; a first batch compiles only the serial dense driver, less)
COMPILE_SECONDS = 180

#: the compiled entry points of :mod:`.method` (numba dispatchers). Each one is compiled
#: (or loaded from numba's on-disk cache) on its own first call: a batch of 50,000 tasks
#: builds only the parallel driver, one task only the serial one
ENTRIES = ("_solve_serial", "_solve_parallel", "_solve_attention_space")

_state = {"python_s": 0.0, "small": 0, "ready": set(), "loaded": False, "many": 0,
          "announced": set()}
_TWIN: list = []


def _method():
    """The compiled method (imports numba on first use)."""
    from . import method

    return method


def python_twin():
    """:mod:`bimanual.attention.method` (and the closed forms of :mod:`bimanual.model.lq` it calls)
    executed as plain Python, without numba: the same source, for a process's first small
    task and small work while its entry point is not compiled (the rule of the module docstring),
    and for debugging. Built once per process."""
    if not _TWIN:
        import types
        from pathlib import Path

        here = Path(__file__).resolve().parent
        mods = {}
        for name, path, package in (("lq", here.parent / "model" / "lq.py", "bimanual.model"),
                                    ("method", here / "method.py", "bimanual.attention")):
            mod = types.ModuleType(f"{package}.{name}_python")
            mod.__dict__.update(__bimanual_as_python__=True, __file__=str(path),
                                __package__=package, __bimanual_lq__=mods.get("lq"))
            exec(compile(path.read_text(encoding="utf-8"), str(path), "exec"), mod.__dict__)
            mods[name] = mod
        _TWIN.append(mods["method"])
    return _TWIN[0]
_lock = threading.Lock()
_callbacks: list[Callable[[str], None]] = []


@dataclass(frozen=True)
class SolverOptions:
    """Options of the interior-point method.

    Attributes
    ----------
    tolerance : float
        Relative tolerance on the barrier duality gap ``n μ / f`` of the final stage.
    max_iterations : int
        Newton iterations per barrier stage.
    backend : {"auto", "compiled", "python"}
        How the one source of :mod:`bimanual.attention.method` runs: ``"compiled"`` (numba),
        ``"python"`` (the same source as plain Python, slow but needs no compilation), or
        ``"auto"``: Python for a process's first small task and for small work while
        nothing is compiled, else compiled (the rule: :mod:`bimanual.attention.solver`).
    barrier : {"primal", "primal-dual"}
        The barrier stage's Newton steps. ``"primal"`` (the default): the curvature of the
        log-barrier terms is ``μ/s²``. ``"primal-dual"``: it comes from dual estimates of the
        bounds' and the margin's multipliers (IPOPT's update and safeguard), which takes
        fewer barrier iterations; on non-convex tasks (large ``|z|``) the path can reach a
        different local optimum, better or worse, and at extreme scales it can fail to
        certify where the primal barrier does (a paddle at 1e5 m/step over N = 200 ends
        ``not_converged``). Both certify the same KKT conditions. The comparison on random,
        rally and hard tasks is in ``benchmarks/README.md``.
    coordination_starts : bool
        Eq. (24) only. True (the default): besides the start rule's start, run the method
        from the tracking optimum on the same rows and from the coordination start (the
        minimum on the other side of the ball, :mod:`bimanual.attention.method`), and keep the
        cheapest certified point: about twice the work of one start. False: the start
        rule's start(s) only, for tasks under the clamped estimate (the default reading); the
        signed, constrained and exact readings always run every start (under the signed one
        the starts moved the 12-collision attention totals of a calibration record by +1 %
        to -5.5 %). The rally simulator's default
        (:data:`bimanual.rally.simulator.RALLY_OPTIONS`; change it with
        ``dataclasses.replace(RALLY_OPTIONS, ...)``): on every coordinated collision of the
        survival study's rallies (72,240 tasks) it changed no status and no optimum by more
        than 3.1e-9 relative, for half the CPU of those solves. Off the rallies the extra
        starts matter: on the task sets of ``benchmarks/compare.py`` they found a cheaper
        optimum for 58 of 7,500 eq. (24) tasks with the ball metres away, 5 of 4,000
        near-trivial and 1 of 4,000 random ones, and certified 3 tasks at an attention
        bound that one start leaves ``not_converged`` (docs/paper-mapping.md, deviations).
    """

    tolerance: float = 1e-9
    max_iterations: int = 300
    backend: str = "auto"
    barrier: str = "primal"
    coordination_starts: bool = True

    def __post_init__(self) -> None:
        if (isinstance(self.tolerance, bool)
                or not isinstance(self.tolerance, (numbers.Real, np.floating))
                or not (0 < self.tolerance < 1)):
            raise ValueError(f"SolverOptions.tolerance must be in (0, 1), got {self.tolerance!r}")
        if (isinstance(self.max_iterations, bool)
                or not isinstance(self.max_iterations, numbers.Integral)
                or self.max_iterations < 1):
            raise ValueError("SolverOptions.max_iterations must be an integer >= 1, got "
                             f"{self.max_iterations!r}")
        if not isinstance(self.backend, str) or self.backend not in (
                "auto", "compiled", "python"):
            raise ValueError("SolverOptions.backend must be 'auto', 'compiled' or 'python', "
                             f"got {self.backend!r}")
        if not isinstance(self.barrier, str) or self.barrier not in ("primal", "primal-dual"):
            raise ValueError("SolverOptions.barrier must be 'primal' or 'primal-dual', "
                             f"got {self.barrier!r}")
        if not isinstance(self.coordination_starts, (bool, np.bool_)):
            raise ValueError("SolverOptions.coordination_starts must be True or False, got "
                             f"{self.coordination_starts!r}")
        object.__setattr__(self, "coordination_starts", bool(self.coordination_starts))

    def settings(self) -> np.ndarray:
        """The settings vector of :func:`._codes.settings`."""
        return _codes.settings(self.tolerance, int(self.max_iterations),
                               primal_dual=self.barrier == "primal-dual",
                               coordination_starts=self.coordination_starts)


@dataclass
class BatchSolution:
    """Raw output of :func:`solve_batch` (attention space), one row per task."""

    w: np.ndarray  # (b, m)
    status: np.ndarray  # (b,) int: method.OPTIMAL / INFEASIBLE / NOT_CONVERGED
    error: np.ndarray  # (b,) E at w (m)
    multiplier: np.ndarray  # (b,)
    iterations: np.ndarray  # (b,) int
    kkt: np.ndarray  # (b,) relative KKT residual (0 when trivially optimal or infeasible)
    objective: np.ndarray  # (b,)
    estimate: np.ndarray  # (b,) q_hat of eq. (20) at w (0 without coordination)


_DEFAULT_OPTIONS = SolverOptions()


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
    loads the compiled solver from the on-disk cache at once (the rule applies again after
    the block; :func:`python_budget` still governs work whose entry point is not
    compiled)."""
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
    names = ENTRIES if entry is None else (entry,)
    for name in names:
        if name not in ENTRIES:
            raise ValueError(f"entry must be one of {', '.join(ENTRIES)} or None, not {name!r}")
        if name in _state["ready"]:
            continue
        d = getattr(_method(), name)
        # a plain function under NUMBA_DISABLE_JIT=1 (no ``signatures``): nothing to compile
        if hasattr(d, "signatures") and not (d.signatures or _index_ok(d)):
            return False
        _state["ready"].add(name)
    return True


def _entry(name: str, threads: int = 1, b: int = 1) -> str:
    """The dispatcher of :data:`ENTRIES` that ``_call(..., name, ...)`` runs (``threads``,
    ``b``: as :func:`.method.solve_columns` decides between its serial and parallel
    driver)."""
    if name == "solve_columns":
        return "_solve_parallel" if threads > 1 and b > 1 else "_solve_serial"
    if name == "solve_attention_space":
        return "_solve_attention_space"
    return name


def _announce(entries: tuple[str, ...]) -> None:
    """The compile notice (:func:`on_compile`), once per process for each entry point of
    ``entries`` that has not been announced yet (threads that reach a compile at once, e.g.
    Dask's threaded workers, print one notice); the caller holds ``_lock``."""
    new = [e for e in entries if e not in _state["announced"]]
    if not new:
        return
    again = bool(_state["announced"])
    _state["announced"].update(new)
    msg = ("compiling one more part of the solver once (cached for later runs)" if again
           else f"compiling the solver once, up to about {COMPILE_SECONDS // 60} minutes "
           "(cached for later runs)")
    _log.info(msg)
    for cb in list(_callbacks):
        cb(msg)


def compile_now() -> float:
    """Compile (or load from cache) every entry point of :data:`ENTRIES` on a small problem,
    announced once (:func:`on_compile`) when any of them is not cached; returns the seconds
    it took."""
    t0 = time.perf_counter()
    with _lock:
        if not compiled_ready():
            _announce(ENTRIES)  # one notice for every entry point built below
    _compile_entries()  # each call through _call, which marks its entry ready and loaded
    return time.perf_counter() - t0


def _compile_entries() -> None:
    """One small call of every entry point of :data:`ENTRIES` (compiled or loaded)."""
    m = 3
    rows = np.tril(np.ones((m, m)))
    p1 = rows @ rows.T
    for b in (1, _codes.PARALLEL_MIN_BATCH):
        p = np.repeat(p1[None], b, axis=0)
        z = np.tile(np.array([0.2, 0.5, 1.0]), (b, 1))
        r, eps, u = np.ones(b), np.full(b, 0.03), np.full((b, m), np.inf)
        coord = np.tile(np.array([0.5, 0.5, 1.0, -1.0, 0.03, 0.0]), (b, 1))
        tasks = np.tile(np.array([1.0, 1.0, 0.03, np.inf, 0.0, 0.0, 0.3, 0.05]), (b, 1))
        opp = np.tile(np.array([1.0, 1.0, 0.1, 0.03, 1.0, 0.0]), (b, 1))
        for o in (None, opp):
            solve_columns(10, 4, tasks, o, SolverOptions(backend="compiled"))
        solve_batch(p, z, r, eps, u, m - 1, coord, SolverOptions(backend="compiled"))


def _threads() -> int:
    import numba

    return int(numba.get_num_threads())


def _backend(options: SolverOptions, b: int, m: int, entry: str) -> str:
    """``"compiled"`` or ``"python"`` for a batch of ``b`` tasks of ``m`` attention weights
    that the compiled entry point ``entry`` (:data:`ENTRIES`) would run (see the module
    docstring)."""
    if options.backend != "auto":
        return options.backend
    if not _state["loaded"] and not _state["many"] and m <= PYTHON_SMALL_WEIGHTS:
        with _lock:  # the check and the count together (threads: Dask's threaded workers)
            if _state["small"] + b <= PYTHON_SMALL_TASKS:
                _state["small"] += b
                return "python"  # decided before compiled_ready(), which imports numba
    if compiled_ready(entry):
        return "compiled"
    if b <= PYTHON_MAX_BATCH and _state["python_s"] < PYTHON_BUDGET_S:  # noqa: SIM102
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
    (a signal, handled by Python in the main thread only) interrupts a long compiled call at
    once: the compiled method releases the GIL (``nogil``). After a ``KeyboardInterrupt``
    the worker finishes on its own (a daemon thread; its result is dropped), and the next
    call waits for it first. ``threads``: numba's thread count for the worker (numba keeps
    it per thread). From any other thread ``fn`` runs in place."""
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

    threading.Thread(target=run, name="bimanual-solve", daemon=True).start()
    try:
        _wait(done)
    except KeyboardInterrupt:
        _ABANDONED.append(done)
        raise
    if "exc" in box:
        raise box["exc"]
    return box["out"]


def _call(backend: str, name: str, *args, long: bool = False, entry: str | None = None):
    """Run ``method.<name>`` compiled or as Python, keeping the Python-time budget and
    announcing a first compilation of the dispatcher ``entry`` it runs (default ``name``;
    see :func:`_entry`); ``long`` (a large batch or a long horizon) runs a compiled call
    through :func:`_interruptible`."""
    if backend == "python":
        t0 = time.perf_counter()
        with np.errstate(all="ignore"):  # numba's error_model="numpy": inf/nan, no warnings
            out = getattr(python_twin(), name)(*args)
        with _lock:
            _state["python_s"] += time.perf_counter() - t0
        return out
    entry = entry or name
    if not compiled_ready(entry):
        with _lock:
            if not compiled_ready(entry):
                _announce((entry,))
    fn = getattr(_method(), name)
    out = _interruptible(fn, *args, threads=_threads()) if long else fn(*args)
    _state["ready"].add(entry)
    _state["loaded"] = True
    return out


def solve_columns(n: int, k: int, tasks: np.ndarray, opposing: np.ndarray | None,
                  options: SolverOptions | None = None,
                  riccati_above: int = _codes.RICCATI_THRESHOLD) -> dict:
    """Assemble, solve and plan ``b`` tasks given as columns (see
    :func:`.method.solve_columns`), on one thread or in parallel, compiled or as Python.
    Tasks with more than ``riccati_above`` weights use the ``O(N)`` Riccati kernel
    (:func:`.method.kernel_kind`); with ``backend="auto"`` they always run compiled."""
    opts = options or _DEFAULT_OPTIONS
    b = int(np.shape(tasks)[0])
    m = int(k) + int(opposing is not None)
    if opts.backend == "auto" and m > int(riccati_above):
        backend = "compiled"  # a long horizon (Riccati kernel) as Python would take minutes
    else:
        # the driver by size only: reading the thread count would import numba on the Python
        # path, and for b >= PARALLEL_MIN_BATCH (> PYTHON_MAX_BATCH) the answer of _backend
        # does not depend on the entry; _run_columns names the one that runs
        parallel = b >= _codes.PARALLEL_MIN_BATCH
        backend = _backend(opts, b, m, "_solve_parallel" if parallel else "_solve_serial")
    return _run_columns(backend, n, k, tasks, opposing, opts, riccati_above)


def _run_columns(backend: str, n: int, k: int, tasks: np.ndarray, opposing: np.ndarray | None,
                 opts: SolverOptions, riccati_above: int) -> dict:
    """:func:`.method.solve_columns` with ``backend`` decided (by the caller, once)."""
    b = int(np.shape(tasks)[0])
    threads = _threads() if backend == "compiled" and b >= _codes.PARALLEL_MIN_BATCH else 1
    long = b >= _codes.PARALLEL_MIN_BATCH or int(k) + int(opposing is not None) > int(riccati_above)
    return _call(backend, "solve_columns", n, k, tasks, opposing, _settings(opts), threads,
                 int(riccati_above), long=long, entry=_entry("solve_columns", threads, b))


_SETTINGS: dict[SolverOptions, np.ndarray] = {}


def _settings(opts: SolverOptions) -> np.ndarray:
    """``opts.settings()``, built once per options (a frozen dataclass, so its own key: a
    new field needs no change here; read, never written, by the method)."""
    cfg = _SETTINGS.get(opts)
    if cfg is None:
        cfg = _SETTINGS[opts] = opts.settings()
    return cfg


_NO_OPPOSING = np.zeros((1, len(_codes.OPPOSING_COLUMNS)))


def solve_one(n: int, k: int, tasks: np.ndarray, opposing: np.ndarray | None,
              options: SolverOptions | None = None,
              riccati_above: int = _codes.RICCATI_THRESHOLD) -> tuple:
    """One task: :func:`solve_columns` for ``tasks`` (1, 8) float64 (``opposing`` None or
    (1, 6)) with the least Python around the compiled call (the single-solve path of
    :func:`bimanual.solve_tracking`; the same driver, hence the same result).

    Returns ``(w (m,), status, iterations, (multiplier, objective, E, kkt, q_hat), control,
    paddle_velocity, paddle_position)`` (the arrays of length ``N - 1``).
    """
    opts = options or _DEFAULT_OPTIONS
    m = k + (opposing is not None)
    if opts.backend == "auto" and m > int(riccati_above):
        backend = "compiled"  # as in solve_columns
    else:
        backend = _backend(opts, 1, m, "_solve_serial")
    if backend == "python":
        out = _run_columns("python", n, k, tasks, opposing, opts, riccati_above)
        return (out["w"][0], int(out["status"][0]), int(out["iterations"][0]),
                tuple(float(out[nm][0]) for nm in ("multiplier", "objective", "error", "kkt",
                                                   "estimate")),
                out["control"][0], out["paddle_velocity"][0], out["paddle_position"][0])
    has = opposing is not None
    out_w = np.empty((1, m))
    out_i = np.empty((1, 2), dtype=np.int64)
    out_f = np.empty((1, 5))
    out_u, out_v, out_x = np.empty((1, n - 1)), np.empty((1, n - 1)), np.empty((1, n - 1))
    _call("compiled", "_solve_serial", n, k, has, tasks,
          opposing if has else _NO_OPPOSING, _settings(opts), out_w, out_i, out_f, out_u,
          out_v, out_x, riccati_above, long=m > int(riccati_above))
    st, its = out_i[0].tolist()
    return (out_w[0], st, its, tuple(out_f[0].tolist()), out_u[0], out_v[0], out_x[0])


def solve_batch(p: np.ndarray, z: np.ndarray, r: np.ndarray, eps: np.ndarray,
                upper: np.ndarray, i_err: int, coord: np.ndarray | None = None,
                options: SolverOptions | None = None,
                history: list[np.ndarray] | None = None) -> BatchSolution:
    """Solve a batch of attention problems in attention space.

    Parameters
    ----------
    p : (b, m, m)
        ``P = C C^T`` for the weighted rows ``C`` (see :mod:`._kernel`).
    z : (b, m)
        Zero-input tracking errors of those rows (m; the last is ``v_d - v_o`` (m/step) with
        coordination).
    r, eps : (b,)
        Control penalties ``r > 0`` and margins ``ε > 0`` (m).
    upper : (b, m)
        Upper bounds on each weight (``inf`` for none).
    i_err : int
        Row of ``x_p[N]`` (the collision error ``E``).
    coord : (b, 6) or None
        ``[γ_L, γ_R, α, β, ε_c, estimate]`` of eq. (20) per task (eq. 24), or None (eq. 10).
    options : SolverOptions, optional
    history : list, optional
        Receives the barrier iterates of the first task's first start, one ``(1, m)`` array
        each (the solver's path, e.g. for the paper's Fig. 4).
    """
    opts = options or SolverOptions()
    z = np.asarray(z, dtype=float)
    b, m = z.shape
    hist = None
    if history is not None:
        hist = np.zeros((4 * int(opts.max_iterations) + 4, m))
    out = _call(_backend(opts, b, m, "_solve_attention_space"), "solve_attention_space", p, z,
                r, eps, upper, i_err, coord, opts.settings(), hist,
                long=b >= _codes.PARALLEL_MIN_BATCH, entry="_solve_attention_space")
    if history is not None:
        history.extend(row[None].copy() for row in hist[:out["n_history"]])
    return BatchSolution(out["w"], out["status"].astype(int), out["error"], out["multiplier"],
                         out["iterations"].astype(int), out["kkt"], out["objective"],
                         out["estimate"])
