r"""The interior-point iterates of one tracking task in two dimensions (Fig. 4, §V-B).

:func:`solver_path` restricts a task to ``(q_p[N-1], q_p[N])`` (``attention_dims = 2``) and
records the method's iterates on the way to the optimum of eq. (10), for
:func:`bimanual.figures.plotting.plot_feasible_region`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..config import TrackingTask
from ..results import SolverPath
from .problems import _kernel
from .solver import solve_batch

__all__ = ["solver_path"]


def solver_path(task: TrackingTask) -> SolverPath:
    """Solve ``task`` with ``attention_dims = 2`` and record the interior-point iterates."""
    t2 = dataclasses.replace(task, attention_dims=2)
    ker = _kernel(t2, None)
    history: list[np.ndarray] = []
    sol = solve_batch(ker.p[None], ker.z[None], np.array([float(t2.control_penalty)]),
                      np.array([float(t2.margin)]), np.full((1, 2), np.inf), ker.i_err,
                      None, history=history)
    opt = np.array(sol.w[0], dtype=float)
    its = np.array([h[0] for h in history], dtype=float).reshape(-1, 2)
    if its.size == 0 or not np.allclose(its[-1], opt):
        its = np.vstack([its, opt]) if its.size else opt[None]
    its.setflags(write=False)
    opt.setflags(write=False)
    return SolverPath(t2, its, opt, float(opt @ opt), int(sol.status[0]))
