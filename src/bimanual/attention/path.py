r"""The Newton iterates of one tracking task in two dimensions (Fig. 4, §V-B).

:func:`solver_path` restricts a task to ``(q_p[N-1], q_p[N])`` (``attention_dims = 2``) and
records the method's iterates from its closed-form start to the optimum of eq. (10), for
:func:`bimanual.figures.plotting.plot_feasible_region`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..config import TrackingTask
from ..results import SolverPath
from .assembly import attention_space
from .solver import python_twin

__all__ = ["solver_path"]


def solver_path(task: TrackingTask) -> SolverPath:
    """Solve ``task`` with ``attention_dims = 2`` from the closed-form start of the method
    (:mod:`.method`) and record its Newton iterates: the same source as Python
    (:func:`.solver.python_twin`), one iteration at a time."""
    t2 = dataclasses.replace(task, attention_dims=2)
    space = attention_space(t2, None, free_dims=2)
    twin = python_twin()
    ker = twin.twins["kernel"]
    p, z, r, eps, ie = space.p, space.z, space.control_penalty, space.margin, space.i_err
    lo, hi = np.zeros(2), np.full(2, np.inf if t2.max_attention is None else t2.max_attention)
    if abs(z[ie]) <= eps:
        w = np.zeros(2)
        return SolverPath(t2, w[None].copy(), w, 0.0, 0)
    ws = twin._workspace(2, t2.horizon, True)
    g, x, e, kv, kmat = ws[:5]
    w = np.zeros(2)
    ker.factor(p, z, w, r, ie, g, x, e, kv, kmat)
    if not twin._restore(p, z, w, lo, hi, r, ie, eps, g, x, e, kv, kmat, ws[10][4], ie):
        return SolverPath(t2, w[None].copy(), w, float(w @ w), 1)
    points = [w.copy()]
    counts = np.zeros(2, dtype=np.int64)
    status = 2
    for _ in range(100):
        cert, _lam, _f, kkt = twin._newton(p, z, w, lo, hi, r, ie, eps, np.zeros(6), False, ws,
                                           1, 1e-9, counts)
        ker.factor(p, z, w, r, ie, g, x, e, kv, kmat)
        points.append(w.copy())
        if kkt <= 1e-9 or np.allclose(points[-1], points[-2], rtol=1e-14, atol=0.0):
            status = 0 if cert else 2
            break
    its = np.array(points)
    opt = its[-1].copy()
    its.setflags(write=False)
    opt.setflags(write=False)
    return SolverPath(t2, its, opt, float(opt @ opt), status)
