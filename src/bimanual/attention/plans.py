r"""Plans of several balls (juggling, docs/juggling.md): assembly, method and executed plan,
compiled like :mod:`.method` and driven the same way.

A *plan* is what a paddle solves when a ball starts a flight towards it: the ``N - 1`` inputs
from its state at that step, with one target per ball flying towards it
(:func:`.assembly.assemble_plan`: the multi-target tracking LQ of eq. 9, one margin per
ball, one coordination charge per ball, an optional per-step capacity). One ball and no
capacity is the paper's task, solved by :func:`.method._solve_task` itself; otherwise the
method runs with the plan's layout (:func:`.method._newton` with ``pl``, the several-margin
parts of :mod:`.margins`) from the starts below, the one-margin method's starts per ball:

* the closed form of every ball (no attention, then each broken margin restored by its
  weight at that ball's collision, :func:`.restoration.start`);
* the window starts: the same plus, for every ball, three tenths of its closed-form weight
  at the fraction :data:`.method.WINDOWS` of the way from its earliest effective step to the
  step before its collision;
* with coordination, the charges' own basins (:func:`.objective.basins`), every ball's at
  once.

A start that cannot be restored goes through phase one (:func:`.restoration.phase_one`); a plan
no start makes feasible is ``infeasible`` at the least violating point found.
"""

from __future__ import annotations

import numpy as np

from .._codes import (
    COORD_SIZE,
    EXACT_TABLE,
    INFEASIBLE,
    OPTIMAL,
    PLAN_BLOCK,
    PLAN_HEAD,
    PLAN_STEPS,
)
from .._jit import jit as _jit
from .._jit import jit_parallel as _jit_parallel
from .._jit import prange
from .assembly import assemble_plan, plan_size
from .kernel import factor
from .margins import error_row, velocity_weight, workspace, worst
from .margins import kkt as margin_kkt
from .margins import objective as margin_objective
from .method import (
    WINDOW_WEIGHT,
    WINDOWS,
    _execute,
    _newton,
    _solve_task,
    _tolerances,
    _workspace,
    keep_best,
)
from .objective import basins as objective_basins
from .objective import charge, reported
from .restoration import phase_one
from .restoration import start as restore_start

__all__ = ["solve_plans", "PLAN_FIELDS"]

#: per ball and plan, the float outputs of :func:`solve_plans` (``ball``), in order
PLAN_FIELDS = ("error", "multiplier", "estimate")


@_jit
def _plan_starts(p, z, w0, lo, hi, r, eps, coord, has, ws, pl, maxit, tol, counts, wout,
                 best):
    """The method from every start of a plan (module docstring); the cheapest certified
    point into ``wout`` (``best = (f, Σλ, max |E|, kkt, status)``)."""
    g, x, e, kv, kmat = ws[0], ws[1], ws[2], ws[3], ws[4]
    lay = pl[0]
    m = z.shape[0]
    nball = int(lay[1])
    cap = lay[2]
    ie = 0
    zero = cap >= 0.0
    for j in range(nball):
        e_j = error_row(lay, j)
        if e_j >= 0:
            ie = e_j if ie == 0 else ie
            zero = zero and abs(z[e_j]) <= eps
        if has:
            zero = zero and charge(0.0, coord[j * COORD_SIZE:(j + 1) * COORD_SIZE])[0] == 0.0
    for i in range(m):
        zero = zero and lo[i] == 0.0
    if zero:  # q = 0 meets every margin and costs nothing: optimal
        for i in range(m):
            wout[i] = 0.0
        best[0], best[1], best[2], best[3], best[4] = 0.0, 0.0, worst(z, lay), 0.0, OPTIMAL
        return
    q1 = np.zeros(nball)  # each ball's closed-form weight at its collision (start 0)
    first = np.zeros(nball, dtype=np.int64)
    last = np.full(nball, -1, dtype=np.int64)
    for j in range(nball):
        off = int(lay[PLAN_HEAD + PLAN_BLOCK * j])
        e_j = error_row(lay, j)
        first[j] = off
        while e_j >= 0 and first[j] < e_j and not p[first[j], first[j]] > 0.0:
            first[j] += 1
    basins = np.zeros((nball, 2))
    extra = 0
    if has:
        for j in range(nball):
            v = velocity_weight(lay, j)
            cj = coord[j * COORD_SIZE:(j + 1) * COORD_SIZE]
            extra = max(extra, objective_basins(cj, lo[v], hi[v], basins[j]))
    windows = WINDOWS
    for start in range(1 + len(windows) + extra):
        for i in range(m):
            w0[i] = min(max(0.0, lo[i]), hi[i])
        if start > len(windows):
            b = start - 1 - len(windows)
            for j in range(nball):
                v = velocity_weight(lay, j)
                cj = coord[j * COORD_SIZE:(j + 1) * COORD_SIZE]
                if objective_basins(cj, lo[v], hi[v], basins[j]) > b:
                    w0[v] = basins[j, b]
        elif start > 0:  # every ball's window weight at the same fraction of its window
            placed = False
            for j in range(nball):
                e_j = error_row(lay, j)
                if e_j < 0 or not q1[j] > 0.0:
                    continue
                jw = first[j] + int(round(windows[start - 1] * (e_j - 1 - first[j])))
                if jw >= e_j or jw == last[j]:
                    continue
                last[j] = jw
                w0[jw] = min(max(WINDOW_WEIGHT * q1[j], lo[jw]), hi[jw])
                placed = True
            if not placed:
                continue
        counts[1] += 1
        ok = factor(p, z, w0, r, ie, g, x, e, kv, kmat)
        if ok:
            ok = restore_start(p, z, w0, lo, hi, r, eps, g, x, e, kv, kmat, pl)
        if start == 0:
            for j in range(nball):
                e_j = error_row(lay, j)
                q1[j] = w0[e_j] if e_j >= 0 else 0.0
        if not ok:
            counts[1] += 1
            if not phase_one(p, z, w0, lo, hi, r, eps, g, x, e, kv, kmat, pl):
                err = worst(e, lay)
                if best[4] == INFEASIBLE and err < best[2]:
                    for i in range(m):
                        wout[i] = w0[i]
                    best[0], best[1], best[2], best[3], best[4] = (
                        margin_objective(wout, coord, lay, has, ws[10][7], ws[10][8]), 0.0, err,
                        0.0, INFEASIBLE)
                continue
        cert, lam, f, kkt = _newton(p, z, w0, lo, hi, r, ie, eps, coord, has, ws, maxit,
                                    tol, counts, pl)
        keep_best(cert, f, lam, worst(e, lay), kkt, w0, wout, best, m)


@_jit
def _solve_plans_range(lo_t, hi_t, n, k, has, tasks, opposing, balls, nballs, capacity,
                       maxit, tol, out_q, out_qv, out_b, out_i, out_f, out_u, out_v, out_x):
    """Plans ``lo_t..hi_t-1``: assembly (:func:`.assembly.assemble_plan`), the method (the
    paper's for one ball without capacity, else the starts above) and the executed plan
    (:func:`.method._execute`). Outputs per plan: ``out_q`` (B, N-1) each ball's position
    weights by plan step ``t = 2..N``, ``out_qv`` (B,) its ``q_v``, ``out_b`` (B, 3) its
    :data:`PLAN_FIELDS`, ``out_i`` (status, iterations, factorisations), ``out_f``
    (``Σλ``, objective, max ``|E|``, kkt), ``out_u``, ``out_v``, ``out_x``."""
    counts = np.zeros(2, dtype=np.int64)
    for i in range(lo_t, hi_t):
        nb = nballs[i]
        bl = balls[i, :nb]
        tc = tasks[i]
        m = plan_size(k, has, bl)
        ws = _workspace(m, n, True)
        rows, p = np.empty((m, n - 1)), np.empty((m, m))
        z, lo, hi, wo, w0 = np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(m)
        coord = np.zeros(max(COORD_SIZE * nb, EXACT_TABLE + opposing.shape[1] - COORD_SIZE))
        lay = np.zeros(PLAN_STEPS + m)
        assemble_plan(n, k, has, tc, opposing[i], bl, capacity[i], rows, p, z, lo, hi,
                      coord, lay)
        counts[0] = 0
        counts[1] = 0
        pl = (lay,) + workspace(m, nb, n, _tolerances(z, tc[2])[0] / tc[2])
        if nb == 1 and not capacity[i] < np.inf:  # the paper's task
            st, lam, f, err, kkt = _solve_task(p, z, lo, hi, tc[1], tc[2],
                                               error_row(lay, 0), coord, has, ws,
                                               maxit, tol, counts, wo, w0)
        else:
            best = np.array([np.inf, 0.0, np.inf, np.inf, float(INFEASIBLE)])
            for a in range(m):
                wo[a] = 0.0
            _plan_starts(p, z, w0, lo, hi, tc[1], tc[2], coord, has, ws, pl, maxit, tol,
                         counts, wo, best)
            st, lam, f, err, kkt = int(best[4]), best[1], best[0], best[2], best[3]
            if st != INFEASIBLE:  # the multipliers per ball at the point returned
                g, x, e, kv, kmat = ws[0], ws[1], ws[2], ws[3], ws[4]
                factor(p, z, wo, tc[1], 0, g, x, e, kv, kmat)
                hf, gr = ws[10][1], ws[10][0]
                margin_objective(wo, coord, lay, has, gr, hf)
                etol, e_ulp = _tolerances(z, tc[2])
                margin_kkt(wo, gr, e, kmat, lo, hi, tc[2], etol, e_ulp, pl)
        _execute(n, k, has, tc, p, z, rows, wo, ws, out_u[i], out_v[i], out_x[i])
        e = ws[2]
        for j in range(nb):
            base = PLAN_HEAD + PLAN_BLOCK * j
            off, kj = int(lay[base]), int(lay[base + 1])
            for t in range(n - 1):
                out_q[i, j, t] = 0.0
            for a in range(kj):
                out_q[i, j, int(lay[PLAN_STEPS + off + a]) - 2] = wo[off + a]
            v = velocity_weight(lay, j)
            out_qv[i, j] = wo[v] if v >= 0 else 0.0
            e_j = error_row(lay, j)
            out_b[i, j, 0] = e[e_j] if e_j >= 0 else np.nan
            if nb == 1 and not capacity[i] < np.inf:
                out_b[i, j, 1] = lam
            else:
                out_b[i, j, 1] = pl[2][5, j] if st != INFEASIBLE else 0.0
            out_b[i, j, 2] = (reported(wo[v], coord[j * COORD_SIZE:(j + 1) * COORD_SIZE])
                              if v >= 0 else 0.0)
        out_i[i, 0], out_i[i, 1], out_i[i, 2] = st, counts[0], counts[1]
        out_f[i, 0], out_f[i, 1], out_f[i, 2], out_f[i, 3] = lam, f, err, kkt


@_jit
def _plans_serial(n, k, has, tasks, opposing, balls, nballs, capacity, maxit, tol, out_q,
                  out_qv, out_b, out_i, out_f, out_u, out_v, out_x):
    _solve_plans_range(0, tasks.shape[0], n, k, has, tasks, opposing, balls, nballs,
                       capacity, maxit, tol, out_q, out_qv, out_b, out_i, out_f, out_u,
                       out_v, out_x)


@_jit_parallel
def _plans_parallel(n, k, has, tasks, opposing, balls, nballs, capacity, maxit, tol, out_q,
                    out_qv, out_b, out_i, out_f, out_u, out_v, out_x, chunks):
    b = tasks.shape[0]
    for c in prange(chunks):
        _solve_plans_range((c * b) // chunks, ((c + 1) * b) // chunks, n, k, has, tasks,
                           opposing, balls, nballs, capacity, maxit, tol, out_q, out_qv,
                           out_b, out_i, out_f, out_u, out_v, out_x)


def solve_plans(n: int, k: int, tasks: np.ndarray, opposing: np.ndarray | None,
                balls: np.ndarray, nballs: np.ndarray, capacity: np.ndarray,
                max_iterations: int, tolerance: float, threads: int = 1) -> dict:
    """Solve ``b`` plans: ``tasks`` (b, 8) the receiving paddles' columns
    (:data:`._codes.TASK_COLUMNS`; the ball columns are not used), ``opposing`` None or
    (b, 6) (:data:`._codes.OPPOSING_COLUMNS`; the position is per ball), ``balls``
    (b, B, 4) rows ``[hit, y1, vy, x_pL]`` of :func:`.assembly.assemble_plan` (the first
    ``nballs[i]`` of plan ``i``, sorted by ``hit``), ``capacity`` (b,) (``inf``: none).
    Returns a dict of arrays: ``attention`` (b, B, N-1), ``velocity_attention`` (b, B), the
    per-ball :data:`PLAN_FIELDS`, ``status``, ``iterations``, ``factorizations``,
    ``multiplier``, ``objective``, ``worst_error``, ``kkt``, ``control``,
    ``paddle_velocity``, ``paddle_position``."""
    has = opposing is not None
    tasks = np.ascontiguousarray(tasks, dtype=np.float64)
    b = tasks.shape[0]
    opp = (np.ascontiguousarray(opposing, dtype=np.float64) if has
           else np.zeros((b, COORD_SIZE)))
    balls = np.ascontiguousarray(balls, dtype=np.float64)
    nb_max = balls.shape[1]
    out_q = np.zeros((b, nb_max, n - 1))
    out_qv, out_b = np.zeros((b, nb_max)), np.full((b, nb_max, len(PLAN_FIELDS)), np.nan)
    out_i, out_f = np.zeros((b, 3), dtype=np.int64), np.zeros((b, 4))
    out_u, out_v, out_x = (np.zeros((b, n - 1)) for _ in range(3))
    args = (int(n), int(k), has, tasks, opp, balls,
            np.ascontiguousarray(nballs, dtype=np.int64),
            np.ascontiguousarray(capacity, dtype=np.float64), int(max_iterations),
            float(tolerance), out_q, out_qv, out_b, out_i, out_f, out_u, out_v, out_x)
    if threads > 1 and b > 1:
        _plans_parallel(*args, max(min(b, 4 * threads), 1))
    else:
        _plans_serial(*args)
    out = {"attention": out_q, "velocity_attention": out_qv, "status": out_i[:, 0],
           "iterations": out_i[:, 1], "factorizations": out_i[:, 2],
           "multiplier": out_f[:, 0], "objective": out_f[:, 1], "worst_error": out_f[:, 2],
           "kkt": out_f[:, 3], "control": out_u, "paddle_velocity": out_v,
           "paddle_position": out_x}
    out.update({name: out_b[:, :, j] for j, name in enumerate(PLAN_FIELDS)})
    return out
