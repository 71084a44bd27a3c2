r"""The Newton iterates of one tracking task in two dimensions (Fig. 4, §V-B).

:func:`solver_path` restricts a task to ``(q_p[N-1], q_p[N])`` (``attention_dims = 2``),
solves it with the method as it always runs (every start, phase one, the cheapest certified
point kept) and records the iterates of the start that produced the answer, for
:func:`bimanual.figures.plotting.plot_feasible_region`.
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np

from .._codes import RICCATI_THRESHOLD
from ..config import SolverOptions, TrackingTask, task_columns
from ..results import SolverPath
from .solver import python_twin

__all__ = ["solver_path"]

#: the package of the path's own Python twin: :func:`solver_path` rebinds two of its functions
#: to record the iterates, which no other solve may see (they share the default twin)
_PATH_TWIN = "_bimanual_path_twin"
#: held while the path's twin is rebound (two paths at once would record into each other)
_lock = threading.Lock()


def solver_path(task: TrackingTask, options: SolverOptions | None = None) -> SolverPath:
    """Solve ``task`` with ``attention_dims = 2`` and return the Newton iterates of the start
    whose point the method returned: the same source run as Python
    (:func:`.solver.python_twin`, a twin of its own that no other solve uses), each Newton
    run recorded through the objective it evaluates at every accepted iterate. Zero attention or an infeasible task give the one
    point the method returned."""
    t2 = dataclasses.replace(task, attention_dims=2)
    opts = options or SolverOptions()
    runs: list[list[np.ndarray]] = []
    with _lock:
        twin = python_twin(_PATH_TWIN)
        objective_module = twin.twins["objective"]
        newton, objective = twin._newton, objective_module.objective

        def recording_newton(p, z, w, *args):
            points: list[np.ndarray] = []

            def recording_objective(x, coord, has, g, h):
                if x is w:  # the iterate (line-search trials use another array)
                    points.append(np.array(x, dtype=float))
                return objective(x, coord, has, g, h)

            objective_module.objective = recording_objective
            try:
                return newton(p, z, w, *args)
            finally:
                objective_module.objective = objective
                points.append(np.array(w, dtype=float))
                runs.append(points)

        twin._newton = recording_newton
        try:
            with np.errstate(all="ignore"):
                out = twin.solve_columns(t2.horizon, 2, task_columns(t2), None,
                                         int(opts.max_iterations), float(opts.tolerance), 1,
                                         RICCATI_THRESHOLD)
        finally:
            twin._newton = newton
    opt = np.array(out["w"][0], dtype=float)
    status = int(out["status"][0])
    its = opt[None].copy()
    for points in runs:
        if np.array_equal(points[-1], opt):
            its = np.array([q for i, q in enumerate(points)
                            if i == 0 or not np.array_equal(q, points[i - 1])])
    its.setflags(write=False)
    opt.setflags(write=False)
    return SolverPath(t2, its, opt, float(opt @ opt), status)
