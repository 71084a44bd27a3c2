r"""Restoration and phase one: the parts of the method that put a point back on its margin.

One margin (eqs. 10, 24; :mod:`.method`): :func:`_restore` (the closed-form elimination of one
weight), :func:`_restore_any` (further weights while the margin stays out of reach) and
:func:`_phase_one` (coordinate descent of ``σE`` over the box's vertices, reading note 11).

Several margins (juggling, docs/juggling.md), the parts of :mod:`.margins` that put a point
back on its constraints:

* :func:`restore` puts the active constraints of the last :func:`.margins.reduce` back on
  their margins at a trial point by Newton's method on their pivots (one ``|A| x |A|`` system
  per iteration; a constraint the trial breaks joins with a pivot of its own), and falls back
  to Gauss–Newton over every free weight;
* :func:`start` restores a start (no active rows yet);
* :func:`phase_one` brings an infeasible start to the constraints by Levenberg–Marquardt on the
  squared violations over the box, finished by :func:`start` where it stalls.

these are the one-margin functions' several-margin counterparts.
"""

from __future__ import annotations

import numpy as np

from .._codes import DENSE
from .._jit import jit as _jit
from ..model import lq as _lq
from .kernel import column, error_after, factor, kind, step_to, update
from .margins import (
    _BND,
    _CON,
    _FREE_W,
    _HELD_W,
    _KAP,
    _NONE,
    _NUM,
    _PIV,
    _PIVOT_W,
    _RES,
    _ROLE,
    _SIDE,
    _SUM,
    _TMP,
    _TOL,
    MET,
    _constraint,
    _pick,
    _row,
    _scale,
    _sums,
    _value,
    error_row,
)

__all__ = ["restore", "start", "phase_one", "RESTORE_ITERATIONS", "PHASE_ONE_ITERATIONS"]

#: Newton iterations of one restoration, Levenberg–Marquardt iterations of phase one
RESTORE_ITERATIONS, PHASE_ONE_ITERATIONS = 30, 200


# ============================================================== one margin


@_jit
def _restore(p, w, lo, hi, ie, eps, etol, g, e, kv, K, col, j):
    """Bring ``|E|`` onto the margin by the closed-form elimination of the weight ``j``
    (:mod:`.method`'s docstring, :func:`.kernel.step_to`): the smallest ``w_j`` in its box with
    ``|E| <= ε`` given the others (a slack margin lowers it towards its lower bound); ``e``,
    ``k`` (and ``K``) are updated in place. Returns True when ``|E| <= ε`` (within ``etol``)."""
    s = 1.0 if e[ie] >= 0 else -1.0
    column(p, g, kv, K, ie, j, col)
    delta = step_to(e, col, ie, j, s * eps)
    if not np.isfinite(delta):
        # the margin is beyond this weight's reach: go to the bound in the useful direction
        delta = hi[j] - w[j] if s * e[j] * col[ie] > 0.0 else lo[j] - w[j]
    delta = min(max(delta, lo[j] - w[j]), hi[j] - w[j])
    if delta != 0.0 and np.isfinite(delta):
        update(e, kv, K, kind(p, e.shape[0]) == DENSE, ie, j, delta, col)
        w[j] += delta
    return abs(e[ie]) <= eps + etol


@_jit
def _restore_any(p, z, w, lo, hi, r, ie, eps, etol, g, x, e, kv, K, col, j, nv,
                 slack_ok=False):
    """:func:`_restore` by ``j`` and, while the margin stays out of reach, by further weights:
    beyond it the one that moves ``σE`` towards it fastest; at a slack point a position weight
    (``i < nv``) that raises ``σE`` when lowered (cheaper and still feasible), unless
    ``slack_ok`` (a plan-dependent charge: lower need not be cheaper). True when feasible."""
    m = e.shape[0]
    if slack_ok and abs(e[ie]) <= eps + etol:
        return True
    for _pass in range(m + 1):
        wj = w[j]
        _restore(p, w, lo, hi, ie, eps, etol, g, e, kv, K, col, j)
        beyond = abs(e[ie]) > eps + etol
        if not beyond and abs(e[ie]) >= eps - etol:
            return True
        if _pass > 0 and w[j] == wj:  # the chosen weight could not move: the point, and so
            break  # the next choice, would stay the same (an unbounded weight out of reach)
        if kind(p, m) != DENSE:
            factor(p, z, w, r, ie, g, x, e, kv, K)
        s = 1.0 if e[ie] >= 0 else -1.0
        best = 0.0
        j = -1
        for i in range(m if beyond else nv):  # the charge of q_v[N] is not monotone
            a = s * e[i] * kv[i]  # -s dE/dw_i: raising w_i lowers s E when positive
            if beyond and ((a > best and w[i] < hi[i]) or (-a > best and w[i] > lo[i])):
                best = abs(a)
                j = i
            elif not beyond and a > best and w[i] > lo[i]:
                best = a
                j = i
        if j < 0:
            return not beyond
    return abs(e[ie]) <= eps + etol


@_jit
def _phase_one(p, z, w, lo, hi, r, ie, eps, etol, ws, has, backward):
    """Coordinate descent of ``σE`` over the box from ``w`` (``σ`` the side ``E`` starts on):
    ``E`` is monotone in each weight, so each step moves one weight to the end that lowers
    ``σE``, or exactly onto the margin when it is within reach (a rank-one update each);
    ``backward`` from ``q_p[N]`` (the closed form's last approach) or forward from the earliest
    step (a window start's). Returns True (``w`` on the margin) when it reaches ``|E| <= ε``."""
    g, x, e, kv, kmat, et, kt, kmt, _rmat, _low, vec, _idx, _free = ws
    m = z.shape[0]
    dense = kind(p, m) == DENSE
    col = vec[4]
    if not factor(p, z, w, r, ie, g, x, e, kv, kmat):
        return False
    s = 1.0 if e[ie] >= 0 else -1.0
    for _sweep in range(8):  # (a bound on the work; a sweep that moves nothing ends it)
        changed = False
        for jj in range(m):
            j = (ie - jj if jj <= ie else jj) if backward else jj  # q_v[N] last either way
            if s * e[ie] <= eps:
                break
            column(p, g, kv, kmat, ie, j, col)
            # the end that lowers σE (E is monotone in w_j: :func:`.kernel.error_after`)
            delta = (hi[j] if s * e[j] * col[ie] > 0.0 else lo[j]) - w[j]
            if not (np.isfinite(delta) and delta != 0.0 and 1.0 + delta * col[j] > 0.0):
                continue
            if s * error_after(e, col, ie, j, delta) <= eps:
                delta = step_to(e, col, ie, j, s * eps)  # within reach: stop on it
                if not np.isfinite(delta):
                    continue
            update(e, kv, kmat, dense, ie, j, delta, col)
            w[j] += delta
            changed = True
            if not dense:  # the next column needs the factorisation at this point
                factor(p, z, w, r, ie, g, x, e, kv, kmat)
        if not changed or s * e[ie] <= eps:
            break
    if abs(e[ie]) > eps + etol:
        return False
    return _restore_any(p, z, w, lo, hi, r, ie, eps, etol, g, x, e, kv, kmat, col, ie,
                        m - 1 if has else m)


@_jit
def _residuals(na, con, piv, e, K, w, lo, hi, lay, eps, side, sums, res, J):
    """The active rows' values ``res`` and gradients ``J`` at ``w`` (each margin on the side
    of ``E`` it is on now, as the one-margin restoration); returns the largest relative
    ``|res|``, a slack row whose pivot is at its bound towards the margin not counted."""
    _sums(w, lay, sums)
    size = 0.0
    for q in range(na):
        c = con[q]
        if c >= 0:
            side[c] = 1.0 if e[error_row(lay, c)] >= 0 else -1.0
        res[q] = _value(c, e, lay, eps, side, sums)
        _row(c, e, K, lay, side, J[q])
        i = piv[q]
        pinned = res[q] < 0.0 and ((J[q, i] > 0.0 and w[i] >= hi[i]) or
                                   (J[q, i] < 0.0 and w[i] <= lo[i]))
        if not pinned:
            size = max(size, abs(res[q]) / _scale(c, eps, lay))
    return size


@_jit
def _first_error_row(lay):
    """The error row of the plan's first ball that has one (0 if none does): the row the
    restorations factor :func:`.kernel.factor` with."""
    for j in range(int(lay[1])):
        if error_row(lay, j) >= 0:
            return error_row(lay, j)
    return 0


@_jit
def _unheld(j, lay, con, na, e, side):
    """Constraint ``j`` of the plan (:func:`.margins._constraint`) unless it is none or one of
    the ``na`` held rows ``con[:na]`` (then ``_NONE``); a margin's ``side`` is set to the sign
    of its error."""
    c = _constraint(j, lay)
    if c == _NONE:
        return _NONE
    for q in range(na):
        if con[q] == c:
            return _NONE
    if c >= 0:
        side[c] = 1.0 if e[error_row(lay, c)] >= 0 else -1.0
    return c


@_jit
def restore(p, z, w, lo, hi, r, eps, g, x, e, kv, K, pl):
    """Put the active constraints of the last :func:`reduce` back on their margins at the
    trial point ``w`` (``e``, ``K`` current there) by Newton's method on their pivots, and
    any constraint the trial breaks with a pivot of its own (:func:`_pick`); when that fails,
    by Gauss–Newton steps over every weight that can move (:func:`_gauss_newton`, the active
    rows held on their margins). ``e``, ``kv``, ``K`` are left current at the restored ``w``.
    Returns True when every margin and capacity is met (a slack active constraint whose
    pivot reached its bound counts as met)."""
    lay, iw, fv, fm = pl
    m = w.shape[0]
    keep = fm[3][2, :m]
    na0 = iw[_NUM, 0]
    for i in range(m):
        keep[i] = w[i]
    if _restore_pivots(p, z, w, lo, hi, r, eps, g, x, e, kv, K, pl):
        return True
    for i in range(m):
        w[i] = keep[i]
    iw[_NUM, 0] = na0
    ie0 = _first_error_row(lay)
    if not factor(p, z, w, r, ie0, g, x, e, kv, K):
        return False
    return _gauss_newton(p, z, w, lo, hi, r, eps, g, x, e, kv, K, pl, na0, RESTORE_ITERATIONS)


@_jit
def _restore_pivots(p, z, w, lo, hi, r, eps, g, x, e, kv, K, pl):
    """:func:`restore` by the pivots alone."""
    lay, iw, fv, fm = pl
    m = w.shape[0]
    nball = int(lay[1])
    con, piv, role = iw[_CON], iw[_PIV], iw[_ROLE]
    side, sums, res, tmp, bnd = fv[_SIDE], fv[_SUM], fv[_RES], fv[_TMP], fv[_KAP]
    J, E = fm[0], fm[1]
    na = iw[_NUM, 0]
    for i in range(m):
        role[i] = _FREE_W
    for q in range(na):
        role[piv[q]] = _PIVOT_W
    ie0 = _first_error_row(lay)
    for _pass in range(nball + sums.shape[0] + 1):
        # Newton on the pivots of the active rows, each step halved until the residual falls
        size = _residuals(na, con, piv, e, K, w, lo, hi, lay, eps, side, sums, res, J)
        for _it in range(RESTORE_ITERATIONS):
            if size <= MET:
                break
            M = E[:na, :na]
            for q in range(na):
                for c in range(na):
                    M[q, c] = J[q, piv[c]]
                tmp[q] = -res[q]
                bnd[q] = w[piv[q]]
            if not _lq.lu_solve(M, tmp[:na].reshape((na, 1)), 1):
                return False
            t = 1.0
            for _half in range(20):
                for q in range(na):
                    i = piv[q]
                    w[i] = min(max(bnd[q] + t * tmp[q], lo[i]), hi[i])
                if factor(p, z, w, r, ie0, g, x, e, kv, K):
                    trial = _residuals(na, con, piv, e, K, w, lo, hi, lay, eps, side, sums,
                                       res, J)
                    if trial < (1.0 - 1e-4 * t) * size:
                        size = trial
                        break
                t *= 0.5
            else:
                return False
        else:
            return False
        # a constraint the point breaks joins the active rows
        _sums(w, lay, sums)
        added = False
        for j in range(nball + sums.shape[0]):
            c = _unheld(j, lay, con, na, e, side)
            if c == _NONE:
                continue
            if _value(c, e, lay, eps, side, sums) <= MET * _scale(c, eps, lay):
                continue
            _row(c, e, K, lay, side, tmp)
            q = _pick(tmp, w, lo, hi, lay, role, -1, error_row(lay, c) if c >= 0 else -1)
            if q < 0:  # only a pivot moves it: take that one, and another for its row
                best = 0.0
                rr = -1
                for r2 in range(na):
                    i = piv[r2]
                    if ((w[i] > lo[i]) if tmp[i] > 0.0 else (w[i] < hi[i])) and \
                            abs(tmp[i]) > best:
                        best = abs(tmp[i])
                        q = i
                        rr = r2
                if q < 0:
                    return False
                role[q] = _HELD_W
                q2 = _pick(J[rr], w, lo, hi, lay, role, 2, -1)
                if q2 < 0:
                    return False
                piv[rr] = q2
                role[q2] = _PIVOT_W
            con[na] = c
            piv[na] = q
            role[q] = _PIVOT_W
            na += 1
            added = True
        if not added:
            iw[_NUM, 0] = na
            return True
    return False


@_jit
def start(p, z, w, lo, hi, r, eps, g, x, e, kv, K, pl):
    """Restore a start ``w`` (``e``, ``K`` current): no active rows, so every broken margin
    or capacity joins with its own pivot (a ball's weight at its collision first: its closed
    form, eq. 20 with the tracking margin). Returns True when feasible."""
    pl[1][_NUM, 0] = 0
    return restore(p, z, w, lo, hi, r, eps, g, x, e, kv, K, pl)


@_jit
def phase_one(p, z, w, lo, hi, r, eps, g, x, e, kv, K, pl):
    """Gauss–Newton on the violations of the plan's margins and capacities over the box,
    from ``w`` (:func:`_gauss_newton` without rows held), then, where it stalls (its steps
    are first order in the violations, which it can leave a few ε·1e-9 beyond the margin),
    :func:`start`'s restoration from the point it reached (Newton on one pivot per broken
    constraint: second order). Returns True (``w`` feasible, ``e``, ``K`` current) or False
    with ``w`` the least violating point found."""
    lay = pl[0]
    ie0 = _first_error_row(lay)
    if not factor(p, z, w, r, ie0, g, x, e, kv, K):
        return False
    pl[1][_NUM, 0] = 0
    if _gauss_newton(p, z, w, lo, hi, r, eps, g, x, e, kv, K, pl, 0, PHASE_ONE_ITERATIONS):
        return True
    return start(p, z, w, lo, hi, r, eps, g, x, e, kv, K, pl)


@_jit
def _violations(na0, e, w, lo, hi, lay, eps, con, side, sums, res, J, K, nrow, tol):
    """The rows of :func:`_gauss_newton` at ``w``: the ``na0`` held rows (their value, either
    sign, unless slack with the pivot at its bound) and every other broken constraint
    (``con[nrow...]`` gets the ids); values and gradients scaled by the constraint's scale
    into ``res`` and ``J``; a margin counts as met within ``tol`` (relative: the method's
    :func:`bimanual._codes.margin_tolerance` over ``ε``), a capacity within :data:`MET`.
    Returns ``(count, largest |value| beyond its tolerance, Σ value²)`` (the last is the
    Gauss–Newton merit: the squared violations, continuous as a row starts or stops being
    broken)."""
    _sums(w, lay, sums)
    nv = 0
    size = 0.0
    merit = 0.0
    nball = int(lay[1])
    for j in range(na0 + nball + sums.shape[0]):
        if j < na0:
            c = con[j]
            if c >= 0:
                side[c] = 1.0 if e[error_row(lay, c)] >= 0 else -1.0
        else:
            c = _unheld(j - na0, lay, con, na0, e, side)
            if c == _NONE:
                continue
        sc = _scale(c, eps, lay)
        v = _value(c, e, lay, eps, side, sums) / sc
        met = tol if c >= 0 else MET  # a margin is met to margin_tolerance (tol = etol/ε)
        if j >= na0 and v <= met:
            continue
        con[nrow + nv] = c
        res[nv] = v
        _row(c, e, K, lay, side, J[nv])
        for i in range(w.shape[0]):
            J[nv, i] /= sc
        size = max(size, (abs(v) if j < na0 else v) - met)
        merit += v * v
        nv += 1
    return nv, size, merit


@_jit
def _gauss_newton(p, z, w, lo, hi, r, eps, g, x, e, kv, K, pl, na0, iterations):
    """Damped Gauss–Newton (Levenberg–Marquardt) on the plan's constraints from ``w``: the
    first ``na0`` active rows held at zero, every broken margin or capacity brought to it,
    each step the least-norm correction over the weights that can move (inside the box, or
    at a bound with the correction pointing inwards), clipped to the box and accepted when
    the sum of the squared violations falls (the Gauss–Newton merit; the largest violation
    alone can rise on a descent step of the sum, and stalls the iteration). Returns True when
    every row is met (``e``, ``K`` current)."""
    lay, iw, fv, fm = pl
    m = w.shape[0]
    con, role = iw[_CON], iw[_ROLE]
    side, sums, res, tmp, bnd = fv[_SIDE], fv[_SUM], fv[_RES], fv[_TMP], fv[_BND]
    J, E = fm[0], fm[1]
    nrow = con.shape[0] // 2
    ie0 = _first_error_row(lay)
    mu = 1e-6
    nv, size, merit = _violations(na0, e, w, lo, hi, lay, eps, con, side, sums, res, J, K,
                                  nrow, fv[_TOL, 0])
    for _it in range(iterations):
        if size <= 0.0:
            iw[_NUM, 0] = 0  # (the next reduce finds the active rows)
            return True
        for i in range(m):
            gi = 0.0
            for q in range(nv):
                gi += J[q, i] * res[q]
            role[i] = 1 if ((w[i] > lo[i] or gi < 0.0) and (w[i] < hi[i] or gi > 0.0)) else 0
            bnd[i] = w[i]
        accepted = False
        for _try in range(16):
            A = E[:nv, :nv]
            for q1 in range(nv):
                for q2 in range(nv):
                    t = 0.0
                    for i in range(m):
                        if role[i] == 1:
                            t += J[q1, i] * J[q2, i]
                    A[q1, q2] = t
                tmp[q1] = -res[q1]
            for q in range(nv):
                A[q, q] += mu * max(A[q, q], 1e-300)
            if _lq.lu_solve(A, tmp[:nv].reshape((nv, 1)), 1):
                for i in range(m):
                    t = 0.0
                    if role[i] == 1:
                        for q in range(nv):
                            t += J[q, i] * tmp[q]
                    w[i] = min(max(bnd[i] + t, lo[i]), hi[i])
                if factor(p, z, w, r, ie0, g, x, e, kv, K):
                    nv_t, size_t, merit_t = _violations(na0, e, w, lo, hi, lay, eps, con,
                                                        side, sums, tmp, fm[2], K, nrow,
                                                        fv[_TOL, 0])
                    if merit_t < merit:
                        accepted = True
                        mu = max(mu / 10.0, 1e-12)
                        nv, size, merit = _violations(na0, e, w, lo, hi, lay, eps, con, side,
                                                      sums, res, J, K, nrow, fv[_TOL, 0])
                        break
            for i in range(m):
                w[i] = bnd[i]
            mu *= 10.0
        if not accepted:
            factor(p, z, w, r, ie0, g, x, e, kv, K)
            return False
    factor(p, z, w, r, ie0, g, x, e, kv, K)
    return size <= 0.0
