r"""Restoration and phase one of a plan with several margins (juggling, docs/juggling.md):
the parts of :mod:`.margins` that put a point back on its constraints.

* :func:`restore` puts the active constraints of the last :func:`.margins.reduce` back on
  their margins at a trial point by Newton's method on their pivots (one ``|A| x |A|`` system
  per iteration; a constraint the trial breaks joins with a pivot of its own), and falls back
  to Gauss–Newton over every free weight;
* :func:`start` restores a start (no active rows yet);
* :func:`phase_one` brings an infeasible start to the constraints by Levenberg–Marquardt on the
  squared violations over the box, finished by :func:`start` where it stalls.

The one-margin method's restoration is :func:`.method._restore_any` (closed form in one
weight); these are its several-margin counterparts.
"""

from __future__ import annotations

from .._jit import jit as _jit
from ..model import lq as _lq
from .kernel import factor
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
