r"""Several margins at once (juggling, docs/juggling.md): the parts of the method of
:mod:`.method` that a plan with one margin constraint per ball, and the per-step attention
capacity, needs.

Problem (eq. 10 per ball, eq. 24 with one charge per ball; :func:`.assembly.assemble_plan`)

.. math:: \min_{l \le w \le u} f(w) = \sum_i w_i^2 + \sum_j c_j(q_{v,j})
          \quad\text{s.t.}\quad |E_j(w)| \le ε \ \text{(each ball } j\text{)},\qquad
          \sum_{i \text{ at step } t} w_i \le Q_{max} \ \text{(each step } t\text{)}

with ``E_j = e[ie_j]``: the dense ``K`` of :mod:`.kernel` gives every margin's derivatives,
``∂E_j/∂w_i = -e_i K_{i,ie_j}`` and ``∂²E_j/∂w² = K ⊙ (k_j e^T + e k_j^T)``, ``k_j = K_{:,ie_j}``.
The capacity rows are linear, and no weight is in two of them (each acts at one step).

What the one-margin method does with one weight, this does with one weight per active
constraint:

* **Pivots.** The active constraints (margins with ``|E_j| >= ε`` to the rounding of ``E``,
  steps at capacity) each eliminate one weight inside its box: greedy elimination on their rows
  (the largest remaining entry, a position weight while it is within
  :data:`PIVOT_THRESHOLD` of the largest). The multipliers follow from the pivots'
  stationarity, ``J_PP^T λ = -∇f_P``; a constraint whose multiplier comes out negative is
  released (the optimum lies off it), as the one-margin method releases a slack margin.
* **Newton on the reduced function.** The Lagrangian's Hessian is
  ``∇²f + Σ_j λ_j s_j ∇²E_j = diag(h) + K ⊙ (κ e^T + e κ^T)`` with ``κ = Σ_j λ_j s_j k_j`` (one
  margin's form with ``λ s k`` summed), taken on the null space of the active rows with the
  pivots eliminated, ``d_P = -J_PP^{-1} J_PF d_F``; bounds as in the one-margin method
  (Bertsekas' ``ε``-active set), a pivot the step carries out of its box held at that bound and
  another chosen (the ratio test).
* **Restoration and phase one** (:mod:`.restoration`): Newton's method on the pivots puts
  the active constraints back on their margins; Levenberg–Marquardt on the violations brings
  an infeasible start to them.
* **Certificate.** The least-squares multipliers over the weights off their bounds, one per
  active constraint, ``λ >= 0`` (:func:`kkt`, the one-margin residual otherwise).

The work arrays of a plan are ``pl = (lay, iw, fv, fm)`` (:func:`workspace`): the layout of
:func:`.assembly.assemble_plan`, then integer and float scratch.
"""

from __future__ import annotations

import math

import numpy as np

from .._codes import COORD_SIZE, PLAN_BLOCK, PLAN_HEAD, PLAN_STEPS
from .._jit import jit as _jit
from ..model import lq as _lq
from .kernel import cholesky_solve
from .objective import charge
from .objective import objective as base_objective

__all__ = ["workspace", "objective", "kkt", "reduce", "expand", "worst", "error_row",
           "velocity_weight"]

#: a margin's pivot is a position weight while its entry is within this fraction of the
#: largest (the charge of ``q_v`` is not monotone; as :data:`.method.PIVOT_THRESHOLD`)
PIVOT_THRESHOLD = 0.1
#: relative slack of a margin or a capacity that counts as met (the one-margin restoration's)
MET = 1e-12

#: not a constraint (:func:`_constraint`)
_NONE = -(1 << 30)
# rows of the integer scratch iw
_CON, _PIV, _ROLE, _FREE, _NUM, _BLK = 0, 1, 2, 3, 4, 5
# rows of the float scratch fv
_LAM, _SIDE, _KAP, _TMP, _SUM, _BALL, _DF, _RES, _BND, _TOL = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
# roles of a weight: free, at a bound by the ε-active rule, a pivot, held at the bound the
# step carried it to (the ratio test)
_FREE_W, _FIXED_W, _PIVOT_W, _HELD_W = 0, 1, 2, 3


@_jit
def workspace(m, balls, n, tol):
    """Scratch of one plan with ``m`` weights, ``balls`` blocks and horizon ``n``: integer
    rows (constraint ids, pivots, roles, free list, counts, held weights), float rows
    (multipliers, sides, ``κ``, sums per step, ..., and ``tol``: how far beyond ``ε`` a
    margin counts as met in phase one, relative to ``ε``) and four square matrices."""
    mx = max(m, balls + n) + 1
    fv = np.zeros((10, mx))
    fv[_TOL, 0] = tol
    return (np.zeros((6, 2 * mx), dtype=np.int64), fv, np.zeros((4, mx, mx)))


# ============================================================== layout


@_jit
def error_row(lay, j):
    """Index of ball ``j``'s ``E`` in ``e`` (-1: no input of the plan moves it)."""
    return int(lay[PLAN_HEAD + PLAN_BLOCK * j + 3])


@_jit
def velocity_weight(lay, j):
    """Index of ball ``j``'s ``q_v`` at its collision (-1 without coordination)."""
    return int(lay[PLAN_HEAD + PLAN_BLOCK * j + 2])


@_jit
def _is_velocity(lay, i):
    for j in range(int(lay[1])):
        if velocity_weight(lay, j) == i:
            return True
    return False


@_jit
def _step(lay, i):
    return int(lay[PLAN_STEPS + i])


@_jit
def _sums(w, lay, out):
    """``Σ w_i`` of the weights at each plan step ``t`` into ``out[t]``."""
    for t in range(out.shape[0]):
        out[t] = 0.0
    for i in range(w.shape[0]):
        out[_step(lay, i)] += w[i]


# ============================================================== objective


@_jit
def objective(w, coord, lay, has, g, h):
    """``f(w)`` of the plan (the module's problem: eq. 10 and one charge of
    :func:`.objective.charge` per ball); ``∇f`` into ``g``, ``diag ∇²f`` into ``h``."""
    f = base_objective(w, coord, False, g, h)
    if has:
        for j in range(int(lay[1])):
            v = velocity_weight(lay, j)
            c, d1, d2 = charge(w[v], coord[j * COORD_SIZE:(j + 1) * COORD_SIZE])
            f += c
            g[v] += d1
            h[v] += d2
    return f


@_jit
def worst(e, lay):
    """The largest ``|E_j|`` of the plan's margins (0 without one)."""
    out = 0.0
    for j in range(int(lay[1])):
        ie = error_row(lay, j)
        if ie >= 0:
            out = max(out, abs(e[ie]))
    return out


# ============================================================== constraints


@_jit
def _constraint(j, lay):
    """The ``j``-th constraint of the plan in the order balls, then steps ``t = 1, 2, ...``:
    ball ``j``'s margin (``j``), the capacity of step ``t`` (``-t``), or :data:`_NONE` (a
    ball no input moves, a step without capacity)."""
    nball = int(lay[1])
    if j < nball:
        return j if error_row(lay, j) >= 0 else _NONE
    t = j - nball
    return -t if t > 0 and lay[2] < np.inf else _NONE


@_jit
def _row(c, e, K, lay, side, row):
    """The gradient of constraint ``c`` into ``row``: ``s_j ∂E_j/∂w`` for ball ``c >= 0``
    (``s_j = side[c]``), the indicator of step ``-c`` for a capacity row ``c < 0``."""
    m = e.shape[0]
    if c >= 0:
        ie = error_row(lay, c)
        s = side[c]
        for i in range(m):
            row[i] = -s * e[i] * K[i, ie]
    else:
        for i in range(m):
            row[i] = 1.0 if _step(lay, i) == -c else 0.0


@_jit
def _value(c, e, lay, eps, side, sums):
    """Constraint ``c`` as ``g <= 0``: ``s_j E_j - ε`` or ``Σ_t w - Q_max``."""
    if c >= 0:
        return side[c] * e[error_row(lay, c)] - eps
    return sums[-c] - lay[2]


@_jit
def _scale(c, eps, lay):
    return eps if c >= 0 else max(lay[2], 1e-300)


@_jit
def _pick(row, w, lo, hi, lay, role, need, prefer):
    """The weight that best moves a constraint with gradient ``row``: not a pivot or held,
    with the largest ``|row_i|`` among those that can move the way ``need`` asks (``need``
    1: the constraint must rise, -1 fall, 0 either way inside the box, 2 any way), a position weight
    while within :data:`PIVOT_THRESHOLD` of the largest; ``prefer`` first when it qualifies.
    -1 when none moves it."""
    best = 0.0
    arg = -1
    bpos = 0.0
    apos = -1
    for i in range(w.shape[0]):
        if role[i] == _PIVOT_W or role[i] == _HELD_W:
            continue
        a = row[i]
        if need == 0:
            ok = lo[i] < w[i] < hi[i]
        elif need == 2:  # either way: any weight not pinned at both ends
            ok = w[i] < hi[i] or w[i] > lo[i]
        else:
            up = a * need > 0.0  # raising w_i moves the constraint the needed way
            ok = (w[i] < hi[i]) if up else (w[i] > lo[i])
        if not ok or a == 0.0:
            continue
        if abs(a) > best:
            best = abs(a)
            arg = i
        if not _is_velocity(lay, i) and abs(a) > bpos:
            bpos = abs(a)
            apos = i
    if prefer >= 0 and arg >= 0 and role[prefer] != _PIVOT_W and role[prefer] != _HELD_W:
        a = row[prefer]
        if a != 0.0 and abs(a) >= PIVOT_THRESHOLD * best:
            if need == 0:
                ok = lo[prefer] < w[prefer] < hi[prefer]
            elif need == 2:
                ok = True
            else:
                ok = (w[prefer] < hi[prefer]) if a * need > 0.0 else (w[prefer] > lo[prefer])
            if ok:
                return prefer
    if apos >= 0 and bpos >= PIVOT_THRESHOLD * best:
        return apos
    return arg


@_jit
def _pivots(na, con, J, w, lo, hi, lay, role, piv, E):
    """Pivots for the active rows ``J[:na]`` by greedy elimination (each row's largest
    remaining entry among the weights inside their box, :func:`_pick`), into ``piv``;
    ``role`` marks them. Returns the first row that no weight can pivot, or -1."""
    m = w.shape[0]
    for r in range(na):
        for i in range(m):
            E[r, i] = J[r, i]
    for r in range(na):
        c = con[r]
        q = _pick(E[r], w, lo, hi, lay, role, 0, error_row(lay, c) if c >= 0 else -1)
        norm = 0.0
        for i in range(m):
            norm = max(norm, abs(J[r, i]))
        if q < 0 or not abs(E[r, q]) > 1e-12 * norm:
            for rr in range(r):
                role[piv[rr]] = _FREE_W
            return r
        piv[r] = q
        role[q] = _PIVOT_W
        for rr in range(r + 1, na):
            f = E[rr, q] / E[r, q]
            if f != 0.0:
                for i in range(m):
                    E[rr, i] -= f * E[r, i]
    return -1


@_jit
def _lsq(na, J, grad, w, lo, hi, role, lam, S):
    """Least-squares multipliers of the rows ``J[:na]``: ``min |∇f + J^T λ|`` over the
    weights inside their box (not held), into ``lam``. False when they do not determine
    ``λ``."""
    m = w.shape[0]
    A = S[:na, :na]
    for r1 in range(na):
        t = 0.0
        for i in range(m):
            if lo[i] < w[i] < hi[i] and role[i] != _HELD_W:
                t -= J[r1, i] * grad[i]
        lam[r1] = t
        for r2 in range(na):
            t = 0.0
            for i in range(m):
                if lo[i] < w[i] < hi[i] and role[i] != _HELD_W:
                    t += J[r1, i] * J[r2, i]
            A[r1, r2] = t
    return _lq.lu_solve(A, lam[:na].reshape((na, 1)), 1)


@_jit
def _drop(na, con, J, r):
    """Remove active row ``r``; returns the new count."""
    m = J.shape[1]
    for rr in range(r, na - 1):
        con[rr] = con[rr + 1]
        for i in range(m):
            J[rr, i] = J[rr + 1, i]
    return na - 1


# ============================================================== the step


@_jit
def reduce(e, K, w, grad, hf, lo, hi, eps, etol, first, pl, rg, rmat, d):
    """The reduced Newton system of the plan at ``w`` (module docstring): the active set,
    its pivots and multipliers (kept in ``pl`` for :func:`expand` and :func:`.restoration.restore`), the
    reduced gradient ``rg``, the free set, ``R = Z^T H Z`` into ``rmat`` and ``-rg_F`` into
    ``d``. ``first``: this is the iteration's first pass (else the weights held by the ratio
    test stay held). Returns ``(nf, Σ_j λ_j)`` (``nf`` the free weights)."""
    lay, iw, fv, fm = pl
    m = w.shape[0]
    nball = int(lay[1])
    cap = lay[2]
    con, piv, role, free = iw[_CON], iw[_PIV], iw[_ROLE], iw[_FREE]
    lam, side, kap, sums = fv[_LAM], fv[_SIDE], fv[_KAP], fv[_SUM]
    J, E, G, H = fm[0], fm[1], fm[2], fm[3]
    for i in range(m):
        if first or role[i] != _HELD_W:
            role[i] = _FREE_W
    for j in range(nball):
        ie = error_row(lay, j)
        side[j] = (1.0 if e[ie] >= 0 else -1.0) if ie >= 0 else 1.0
    _sums(w, lay, sums)
    na = 0
    for j in range(nball):  # margins on the margin, to margin_tolerance
        ie = error_row(lay, j)
        if ie >= 0 and abs(e[ie]) >= eps - etol:
            con[na] = j
            na += 1
    if cap < np.inf:
        for t in range(1, sums.shape[0]):
            if sums[t] >= cap * (1.0 - 1e-10) and sums[t] > 0.0:  # (to the restoration's MET)
                con[na] = -t
                na += 1
    for r in range(na):
        _row(con[r], e, K, lay, side, J[r])
    # the active set: the rows whose least-squares multiplier over the weights inside their
    # box is >= 0 (the most negative released, one at a time), each with a pivot
    for _attempt in range(nball + sums.shape[0] + 1):
        if na == 0:
            break
        low_r = -1
        if _lsq(na, J, grad, w, lo, hi, role, lam, G):
            low_v = 0.0
            for r in range(na):
                if lam[r] < low_v:
                    low_v = lam[r]
                    low_r = r
        if low_r >= 0:
            na = _drop(na, con, J, low_r)
            continue
        bad = _pivots(na, con, J, w, lo, hi, lay, role, piv, E)
        if bad < 0:
            break
        na = _drop(na, con, J, bad)
    if na > 0:  # the pivots' multipliers: J_PP^T λ = -∇f_P (the reduced gradient's)
        Mt = G[:na, :na]
        for r in range(na):
            for c in range(na):
                Mt[c, r] = J[r, piv[c]]
            lam[r] = -grad[piv[r]]
        _lq.lu_solve(Mt, lam[:na].reshape((na, 1)), 1)
    iw[_NUM, 0] = na
    # the reduced gradient and the ε-active bounds (the one-margin method's rule)
    lsum = 0.0
    for i in range(m):
        s = grad[i]
        for r in range(na):
            s += lam[r] * J[r, i]
        rg[i] = s
    for r in range(na):
        if con[r] >= 0:
            lsum += lam[r]
    eps_a = 0.0
    wmax = 0.0
    for i in range(m):
        wmax = max(wmax, abs(w[i]))
        if role[i] == _FREE_W:
            step = min(max(w[i] - rg[i] / hf[i], lo[i]), hi[i]) if hf[i] > 0 else w[i]
            eps_a += (w[i] - step) ** 2
    eps_a = min(math.sqrt(eps_a), 1e-3 * wmax)
    nf = 0
    for i in range(m):
        if role[i] == _FREE_W:
            if (w[i] <= lo[i] + eps_a and rg[i] > 0.0) or (w[i] >= hi[i] - eps_a and rg[i] < 0.0):
                role[i] = _FIXED_W
            else:
                free[nf] = i
                nf += 1
    iw[_NUM, 1] = nf
    # the Lagrangian's Hessian diag(h) + K ⊙ (κ e^T + e κ^T), κ = Σ λ_j s_j k_j
    for i in range(m):
        kap[i] = 0.0
    for r in range(na):
        c = con[r]
        if c >= 0:
            ie = error_row(lay, c)
            f = lam[r] * side[c]
            for i in range(m):
                kap[i] += f * K[i, ie]
    for i in range(m):
        for j in range(i + 1):
            v = K[i, j] * (kap[i] * e[j] + e[i] * kap[j])
            if i == j:
                v += hf[i]
            H[i, j] = v
            H[j, i] = v
    # the null space: G = J_PP^{-1} J_PF (and the held weights' columns after the free ones)
    nh = 0
    for i in range(m):
        if role[i] == _HELD_W:
            nh += 1
    if na > 0:
        M = E[:na, :na]
        X = E[:na, na:na + nf + nh]
        for r in range(na):
            for c in range(na):
                M[r, c] = J[r, piv[c]]
            for c in range(nf):
                X[r, c] = J[r, free[c]]
            h = 0
            for i in range(m):
                if role[i] == _HELD_W:
                    X[r, nf + h] = J[r, i]
                    h += 1
        _lq.lu_solve(M, X, nf + nh)
        for r in range(na):
            for c in range(nf + nh):
                G[r, c] = X[r, c]
    # R = H_FF - H_FP G - G^T H_PF + G^T H_PP G
    for c1 in range(nf):
        i = free[c1]
        for c2 in range(c1 + 1):
            j = free[c2]
            v = H[i, j]
            for r in range(na):
                v -= H[i, piv[r]] * G[r, c2] + G[r, c1] * H[piv[r], j]
                for q in range(na):
                    v += G[r, c1] * H[piv[r], piv[q]] * G[q, c2]
            rmat[c1, c2] = v
            rmat[c2, c1] = v
        d[c1] = -rg[i]
    return nf, lsum


@_jit
def expand(low, nf, w, rg, hf, lo, hi, pl, d, dfull):
    """The full step ``dfull`` from the reduced Newton step (the Cholesky factor ``low`` of
    :func:`reduce`'s ``R``, right side ``d``): the free weights' step, the bound-fixed
    weights' scaled gradient step, the held weights onto their bounds and the pivots on the
    tangent of the active rows. Returns ``(decrement, again)``: ``again`` when a pivot leaves
    its box or a free weight far beyond a bound (held at that bound): :func:`reduce` again,
    keeping them held."""
    lay, iw, fv, fm = pl
    m = w.shape[0]
    piv, role, free = iw[_PIV], iw[_ROLE], iw[_FREE]
    na = iw[_NUM, 0]
    G = fm[2]
    bnd = fv[_BND]
    cholesky_solve(low, nf, d)  # L L^T y = -rg_F
    dec = 0.0
    for i in range(m):
        if role[i] == _FIXED_W:
            dfull[i] = -rg[i] / hf[i] if hf[i] > 0 else 0.0
        elif role[i] == _HELD_W:
            dfull[i] = bnd[i] - w[i]
        else:
            dfull[i] = 0.0
    for c in range(nf):
        dfull[free[c]] = d[c]
        dec += rg[free[c]] * d[c]
    for r in range(na):
        s = 0.0
        for c in range(nf):
            s -= G[r, c] * d[c]
        h = 0
        for i in range(m):
            if role[i] == _HELD_W:
                s -= G[r, nf + h] * dfull[i]
                h += 1
        dfull[piv[r]] = s
    # the ratio test (a pivot the step carries out of its box is held at that bound, and so
    # is a free weight the step carries beyond a bound by more than its distance to it): the
    # step again, the pivots keeping the held weights on the tangent
    again = False
    for r in range(na):
        q = piv[r]
        if w[q] + dfull[q] > hi[q] or w[q] + dfull[q] < lo[q]:
            bnd[q] = hi[q] if w[q] + dfull[q] > hi[q] else lo[q]
            role[q] = _HELD_W
            again = True
    for c in range(nf):
        i = free[c]
        if w[i] + dfull[i] < lo[i] - (w[i] - lo[i]) or w[i] + dfull[i] > hi[i] + (hi[i] - w[i]):
            bnd[i] = lo[i] if dfull[i] < 0.0 else hi[i]
            role[i] = _HELD_W
            again = True
    return dec, again


# ============================================================== certificate


@_jit
def kkt(w, grad, e, K, lo, hi, eps, etol, e_ulp, pl):
    """(relative KKT residual, ``Σ_j λ_j``) of the plan at ``w``: the bound-projected
    stationarity of ``∇f + Σ λ_c ∇g_c`` with least-squares multipliers ``λ >= 0`` over the
    weights off their bounds (one per margin with ``|E_j| >= ε - etol`` and per step at
    capacity), relative to the largest term, and the relative violations; the part the
    rounding of ``E`` accounts for is not counted (the one-margin :func:`.method._kkt`). The
    multiplier of each ball's margin goes into ``pl``'s ball row."""
    lay, iw, fv, fm = pl
    m = w.shape[0]
    nball = int(lay[1])
    cap = lay[2]
    con = iw[_BLK]
    side, sums, lam, tmp, ball = fv[_SIDE], fv[_SUM], fv[_RES], fv[_TMP], fv[_BALL]
    J, A = fm[0], fm[1]
    _sums(w, lay, sums)
    viol = 0.0
    nc = 0
    for j in range(nball):
        ball[j] = 0.0
        ie = error_row(lay, j)
        if ie < 0:
            continue
        side[j] = 1.0 if e[ie] >= 0 else -1.0
        viol = max(viol, max(abs(e[ie]) - eps, 0.0) / eps)
        if abs(e[ie]) >= eps - etol:
            con[nc] = j
            nc += 1
    if cap < np.inf:
        for t in range(1, sums.shape[0]):
            viol = max(viol, max(sums[t] - cap, 0.0) / cap)
            if sums[t] >= cap * (1.0 - 1e-9) and sums[t] > 0.0:
                con[nc] = -t
                nc += 1
    for q in range(nc):
        _row(con[q], e, K, lay, side, J[q])
    # non-negative least squares over the free weights (an active set of the rows)
    for q in range(nc):
        lam[q] = 0.0
    for _attempt in range(nc + 1):
        npos = 0
        for q in range(nc):
            if lam[q] >= 0.0:
                con[nc + npos] = q
                npos += 1
        if npos == 0:
            break
        S = A[:npos, :npos]
        for q1 in range(npos):
            r1 = con[nc + q1]
            s = 0.0
            for i in range(m):
                if lo[i] < w[i] < hi[i]:
                    s -= J[r1, i] * grad[i]
            tmp[q1] = s
            for q2 in range(npos):
                r2 = con[nc + q2]
                s = 0.0
                for i in range(m):
                    if lo[i] < w[i] < hi[i]:
                        s += J[r1, i] * J[r2, i]
                S[q1, q2] = s
            S[q1, q1] += 1e-300
        ok = _lq.lu_solve(S, tmp[:npos].reshape((npos, 1)), 1)
        neg = -1
        for q1 in range(npos):
            v = tmp[q1] if ok else 0.0
            lam[con[nc + q1]] = v
            if v < 0.0 and (neg < 0 or v < lam[con[nc + neg]]):
                neg = q1
        if neg < 0:
            break
        lam[con[nc + neg]] = -1.0  # released: zero in the residual
    lsum = 0.0
    allow = 0.0
    for q in range(nc):
        if lam[q] < 0.0:
            lam[q] = 0.0
        if con[q] >= 0:
            lsum += lam[q]
            ball[con[q]] = lam[q]
            if lam[q] > 0.0:
                den = 0.0
                for i in range(m):
                    if lo[i] < w[i] < hi[i]:
                        den += J[q, i] * J[q, i]
                if den > 0.0:
                    allow += 2.0 * e_ulp / math.sqrt(den)
    stat = 0.0
    scale = 1e-300
    for i in range(m):
        a = 0.0
        for q in range(nc):
            a += lam[q] * J[q, i]
        gi = grad[i] + a
        scale = max(scale, abs(grad[i]), abs(a), 2.0 * abs(w[i]), abs(grad[i] - 2.0 * w[i]))
        if w[i] <= lo[i]:
            stat = max(stat, -gi)
        elif w[i] >= hi[i]:
            stat = max(stat, gi)
        else:
            stat = max(stat, abs(gi))
    stat = max(stat - allow, 0.0)
    return max(stat / scale, viol), lsum
