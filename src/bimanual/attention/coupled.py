r"""Coupled actuators (beyond the paper; docs/coupling.md): the drivers of the joint plan of
both paddles' inputs.

The same method (:mod:`.method`, its one task :func:`.method._solve_task`) on the data of
:func:`.assembly.assemble_coupled` (dense only, one thread), executed as the joint LQ of
:func:`bimanual.model.lq.joint_plan` with both paddles rolled out under their net inputs
(eq. 2 with ``u_R + κ u_L`` and ``u_L + κ u_R``). Compiled with numba (``cache=True``);
:func:`bimanual.attention.solver.python_twin` runs the same source as Python.
"""

from __future__ import annotations

import numpy as np

from .._codes import EXACT_TABLE, OPPOSING_COLUMNS
from .._jit import jit as _jit
from ..model import lq as _lq
from .assembly import assemble_coupled
from .kernel import factor
from .method import RESULT_FIELDS, _solve_task, _workspace
from .objective import reported_plan

__all__ = ["solve_columns_coupled", "execute_coupled"]


@_jit
def _execute_coupled(n, k, has, tc, cc, p, z, joint, gidle, w, ws, u, ul, xv, xp, lv, lp,
                     y, uj):
    """The executed joint plan for the weights ``w``: the residuals (:func:`.kernel.factor`),
    ``U = (u_R, u_L)`` (:func:`bimanual.model.lq.joint_plan`) into ``u``, ``ul`` (N-1,), and
    eq. (2) for each paddle under its net input (``u_R + κ u_L``, ``u_L + κ u_R``): the
    receiving paddle's ``x_v``, ``x_p`` [2..N] into ``xv``, ``xp``, the idle one's into
    ``lv``, ``lp`` (from its state ``cc[4], cc[5]`` at ``t = 1``). ``y``, ``uj``
    (2(N-1),) are scratch."""
    g, x, e, kv, kmat = ws[0], ws[1], ws[2], ws[3], ws[4]
    factor(p, z, w, tc[1], k - 1, g, x, e, kv, kmat)
    kappa = cc[0]
    _lq.joint_plan(joint, w, e, tc[1], cc[1] > 0.0, tc[1] / cc[3], gidle, y, uj)
    n1 = n - 1
    for j in range(n1):
        u[j] = uj[j]
        ul[j] = uj[n1 + j]
    net = y[:n1]
    for j in range(n1):
        net[j] = u[j] + kappa * ul[j]
    _lq.rollout(tc[0], tc[4], tc[5], net, xv, xp)
    for j in range(n1):
        net[j] = ul[j] + kappa * u[j]
    _lq.rollout(cc[2], cc[4], cc[5], net, lv, lp)


@_jit
def _coupled_arrays(n, m):
    """Work arrays of the coupled drivers: the receiving paddle's rows, the joint rows, their
    images under ``M``, the idle row, ``P``, the coordination vector (with the probe) and the
    joint scratch vectors."""
    n1 = n - 1
    return (np.empty((m, n1)), np.empty((m, 2 * n1)), np.empty((m, 2 * n1)),
            np.empty(2 * n1), np.empty((m, m)), np.zeros(EXACT_TABLE + m),
            np.empty(2 * n1), np.empty(2 * n1))


@_jit
def _solve_coupled_serial(n, k, has, tasks, opposing, coupling, maxit, tol, out_w, out_i,
                          out_f, out_u, out_v, out_x, out_ul, out_lv, out_lx):
    """:func:`.method._solve_range` for coupled tasks (coupling columns ``coupling`` (b, 6), dense
    data): assembly (:func:`.assembly.assemble_coupled`), the method, the executed joint
    plan; ``out_ul``, ``out_lv``, ``out_lx`` receive the idle paddle's ``u_L``, ``x_v``,
    ``x_p``."""
    m = k + (1 if has else 0)
    ws = _workspace(m, n, True)
    rows, joint, mj, gidle, p, coord, y, uj = _coupled_arrays(n, m)
    z, lo, hi, wo, w0 = np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    counts = np.zeros(2, dtype=np.int64)
    for i in range(tasks.shape[0]):
        tc = tasks[i]
        assemble_coupled(n, k, has, tc, opposing[i], coupling[i], rows, joint, mj, gidle,
                         p, z, lo, hi, coord)
        counts[0] = 0
        counts[1] = 0
        st, lam, f, err, kkt = _solve_task(p, z, lo, hi, tc[1], tc[2], k - 1, coord, has, ws,
                                           maxit, tol, counts, wo, w0)
        _execute_coupled(n, k, has, tc, coupling[i], p, z, joint, gidle, wo, ws, out_u[i],
                         out_ul[i], out_v[i], out_x[i], out_lv[i], out_lx[i], y, uj)
        for a in range(m):
            out_w[i, a] = wo[a]
        out_i[i, 0], out_i[i, 1], out_i[i, 2] = st, counts[0], counts[1]
        out_f[i, 0], out_f[i, 1], out_f[i, 2], out_f[i, 3] = lam, f, err, kkt
        out_f[i, 4] = reported_plan(wo, coord, has, ws[2])


@_jit
def execute_coupled(n, k, has, tc, oc, cc, w, u, ul, xv, xp, lv, lp):
    """:func:`_execute_coupled` for one task given as columns (``tc`` (8,), ``oc`` (≥6,),
    ``cc`` (6,)) and its weights ``w`` (m,)."""
    m = k + (1 if has else 0)
    ws = _workspace(m, n, True)
    rows, joint, mj, gidle, p, coord, y, uj = _coupled_arrays(n, m)
    z, lo, hi = np.empty(m), np.empty(m), np.empty(m)
    assemble_coupled(n, k, has, tc, oc, cc, rows, joint, mj, gidle, p, z, lo, hi, coord)
    _execute_coupled(n, k, has, tc, cc, p, z, joint, gidle, w, ws, u, ul, xv, xp, lv, lp, y,
                     uj)


def solve_columns_coupled(n: int, k: int, tasks: np.ndarray, opposing: np.ndarray | None,
                          coupling: np.ndarray, max_iterations: int,
                          tolerance: float) -> dict:
    """:func:`.method.solve_columns` for coupled tasks (``coupling`` (b, 6) in the order of
    :data:`._codes.COUPLING_COLUMNS`; dense data, one thread). Returns its dict plus
    ``idle_control``, ``idle_velocity`` and ``idle_position`` (b, N-1)."""
    has = opposing is not None
    tasks = np.ascontiguousarray(tasks, dtype=np.float64)
    b = tasks.shape[0]
    opp = (np.ascontiguousarray(opposing, dtype=np.float64) if has
           else np.zeros((b, len(OPPOSING_COLUMNS))))
    cpl = np.ascontiguousarray(coupling, dtype=np.float64)
    m = k + int(has)
    out_w, out_i, out_f = np.zeros((b, m)), np.zeros((b, 3), dtype=np.int64), np.zeros((b, 5))
    out_u, out_v, out_x, out_ul, out_lv, out_lx = (np.zeros((b, n - 1)) for _ in range(6))
    _solve_coupled_serial(int(n), int(k), has, tasks, opp, cpl, int(max_iterations),
                          float(tolerance), out_w, out_i, out_f, out_u, out_v, out_x, out_ul,
                          out_lv, out_lx)
    out = {"w": out_w, "status": out_i[:, 0], "iterations": out_i[:, 1],
           "factorizations": out_i[:, 2], "control": out_u, "paddle_velocity": out_v,
           "paddle_position": out_x, "idle_control": out_ul, "idle_velocity": out_lv,
           "idle_position": out_lx}
    out.update({name: out_f[:, j] for j, name in enumerate(RESULT_FIELDS)})
    return out
