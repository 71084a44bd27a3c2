"""CPU seconds of ``bimanual sweep`` by phase, in one process, its background work made serial.

    python benchmarks/sweep_phases.py [sweep arguments]
    python benchmarks/sweep_phases.py survival --samples 300 --quiet --out /tmp/phases-out

Runs :func:`bimanual.cli.main` with the sweep arguments given, after replacing the command's
background imports (:func:`bimanual._preload.preload`) by imports in place, so that
``time.process_time`` around each phase (an import, reading the sweep, the simulation, each
part written, reading them back, the summary, the heatmaps, the PNG) charges every CPU
second to one phase. The simulation includes loading the compiled solver (its first batch
loads the entry points it runs). Printed on stderr at exit, with the process's total before
the interpreter shuts down; ``/usr/bin/time`` around the script adds the shutdown. The
output folder must not hold another sweep (use a new ``--out``).
"""

from __future__ import annotations

import atexit
import functools
import importlib
import sys
import time

_T0 = time.process_time()
_ROWS: list[tuple[str, float]] = []


def _timed(name, fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        c = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            _ROWS.append((name, time.process_time() - c))
    return wrapper


def _serial_preload(*modules: str):
    for name in modules:
        c = time.process_time()
        importlib.import_module(name)
        _ROWS.append((f"import {name}", time.process_time() - c))
        if name == "matplotlib.figure":
            import matplotlib.figure as mf

            mf.Figure.savefig = _timed("savefig (summary.png)", mf.Figure.savefig)
    return lambda: None


def _report() -> None:
    total: dict[str, float] = {}
    for name, cpu in _ROWS:
        total[name] = total.get(name, 0.0) + cpu
    for name, cpu in total.items():
        print(f"{name:40s} CPU {cpu:6.3f} s", file=sys.stderr)
    print(f"{'sum of the phases':40s} CPU {sum(total.values()):6.3f} s", file=sys.stderr)
    print(f"{'process before shutdown':40s} CPU {time.process_time() - _T0:6.3f} s",
          file=sys.stderr)


def main() -> None:
    c = time.process_time()
    import bimanual.cli as cli

    _ROWS.append(("import bimanual.cli", time.process_time() - c))
    import bimanual._preload as pre

    pre.preload = _serial_preload
    c = time.process_time()
    import bimanual.figures.sweep_plots as plots
    import bimanual.sweeps as sw

    _ROWS.append(("import bimanual.sweeps, sweep_plots", time.process_time() - c))
    import bimanual.sweeps.runner as runner

    for name in ("load_sweep", "load_results", "summarize"):  # what the command calls
        setattr(sw, name, _timed(name, getattr(sw, name)))
    for name in ("_simulate", "_write_part"):  # what run_sweep calls
        setattr(runner, name, _timed(name, getattr(runner, name)))
    plots.plot_heatmaps = _timed("plot_heatmaps", plots.plot_heatmaps)
    atexit.register(_report)
    sys.argv = ["bimanual", "sweep", *sys.argv[1:]]
    cli.main()


if __name__ == "__main__":
    main()
