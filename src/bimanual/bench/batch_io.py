r"""Benchmark of the command-line batch path beside the in-process batch API, in one run.

:func:`bench_cli_batch` writes ``n`` random tracking tasks (eq. 10, the distribution of
:func:`bimanual.bench.tasks.random_tasks`, ``N = 10``) as a JSON Lines file and times

* ``cli`` — ``bimanual track FILE.jsonl --json > out.jsonl`` as a fresh process, end to end
  (interpreter start-up, imports, the compiled solver loaded from numba's cache, reading,
  validation, the solve, writing);
* ``startup`` — the same command on a one-line file (start-up and one solve);
* ``solve_arrays`` / ``solve_many`` — the in-process batch API on the same tasks
  (:func:`bimanual.attention.batch.solve_arrays` on one
  :class:`~bimanual.config.TaskArrays`, and :func:`bimanual.attention.solve_many`
  on the :class:`~bimanual.config.TrackingTask` list).

Rates are tasks per second of wall time. The command's output is checked: one line per task,
each with a status, and the same statuses as the in-process solve.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from .._progress import Progress, tell

__all__ = ["bench_cli_batch", "cli_command"]


def cli_command() -> list[str]:
    """``bimanual`` (the console script beside this interpreter) or ``python -m
    bimanual.cli``."""
    exe = Path(sys.executable).with_name("bimanual")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("bimanual")
    return [found] if found else [sys.executable, "-m", "bimanual.cli"]


def _task_line(t) -> str:
    return json.dumps({"horizon": t.horizon, "damping": t.damping,
                       "control_penalty": t.control_penalty, "margin": t.margin,
                       "paddle": {"position": t.paddle_position, "velocity": t.paddle_velocity},
                       "ball": {"position": t.ball_position, "velocity": t.ball_velocity},
                       "attention_dims": None})


def _run(cmd: list[str], out: Path) -> float:
    with open(out, "wb") as fh:
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, stdout=fh, stderr=subprocess.PIPE, check=False)
        secs = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: "
                           f"{proc.stderr.decode(errors='replace').strip()[:200]}")
    return secs


def bench_cli_batch(n_tasks: int = 50_000, seed: int = 0,
                    progress: Progress | None = None) -> dict[str, Any]:
    """Tasks per second through ``bimanual track FILE.jsonl --json`` (start-up included)
    and through the in-process API on the same ``n_tasks`` tasks.

    Returns
    -------
    dict
        ``n_tasks``, ``command``; ``cli_s``/``cli_tasks_per_s``; ``startup_s`` (one-task
        run); ``solve_arrays_s``/``solve_arrays_per_s``; ``solve_many_s``/
        ``solve_many_per_s``; ``cli_vs_api`` (``cli_tasks_per_s / solve_arrays_per_s``);
        ``same_status`` (the command's statuses equal the in-process ones).
    """
    from ..attention import solve_many
    from ..attention.batch import solve_arrays
    from ..config import TaskArrays
    from .tasks import random_tasks

    tasks = random_tasks(np.random.default_rng([seed, 5]), n_tasks)
    cmd = cli_command()
    with tempfile.TemporaryDirectory(prefix="bimanual-bench-io-") as tmp:
        src, one, out = Path(tmp, "tasks.jsonl"), Path(tmp, "one.jsonl"), Path(tmp, "out")
        src.write_text("\n".join(map(_task_line, tasks)) + "\n")
        one.write_text(_task_line(tasks[0]) + "\n")
        _run([*cmd, "track", str(one), "--json"], out)  # warm-up: caches, page cache
        startup = _run([*cmd, "track", str(one), "--json"], out)
        if progress is not None:
            tell(progress, "cli_batch", 0.2)
        cli = _run([*cmd, "track", str(src), "--json"], out)
        with open(out, "rb") as fh:
            statuses = [json.loads(line)["status"] for line in fh]
    if progress is not None:
        tell(progress, "cli_batch", 0.6)
    arrays = TaskArrays.from_tasks(tasks)
    solve_arrays(TaskArrays.from_tasks(tasks[:100]))  # warm-up
    t0 = time.perf_counter()
    batch = solve_arrays(arrays)
    t_arrays = time.perf_counter() - t0
    t0 = time.perf_counter()
    solve_many(tasks)
    t_many = time.perf_counter() - t0
    if progress is not None:
        tell(progress, "cli_batch", 1.0)
    api = batch.labels()
    return {
        "n_tasks": n_tasks, "horizon": 10, "command": " ".join([*cmd, "track", "FILE.jsonl",
                                                               "--json", ">", "out.jsonl"]),
        "cli_s": cli, "cli_tasks_per_s": n_tasks / cli, "startup_s": startup,
        "solve_arrays_s": t_arrays, "solve_arrays_per_s": n_tasks / t_arrays,
        "solve_many_s": t_many, "solve_many_per_s": n_tasks / t_many,
        "cli_vs_api": (n_tasks / cli) / (n_tasks / t_arrays),
        "n_lines": len(statuses), "same_status": statuses == api,
    }
