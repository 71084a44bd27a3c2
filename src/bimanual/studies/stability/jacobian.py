"""The Jacobian of one collision by implicit differentiation of the plan's KKT conditions,
checked against central differences of the simulator (:mod:`bimanual.studies.stability`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..._codes import (
    COORD_SIZE,
    COUPLING_COLUMNS,
    ESTIMATE_CLAMPED,
    ESTIMATE_SIGNED,
    EXACT_TABLE,
    IDLE_CODES,
    OPPOSING_COLUMNS,
)
from ...attention.assembly import assemble, assemble_coupled
from ...attention.batch import CoordinationArrays, TaskArrays, columns
from ...attention.kernel import error_terms, factor
from ...attention.objective import estimate, objective_plan
from ...config import layout_columns
from ...model.dynamics import coast, collide
from ...model.lq import attention_plan, rollout
from ...rally.simulator import RallyConfig, _Rallies
from .maps import _POS, _VEL, VY, Y, _load, _other, collision_map, jacobian_fd

__all__ = ["collision_jacobian", "return_jacobian"]


@dataclass(frozen=True)
class _Plan:
    """One collision's optimal plan, as the solver returned it (the active set)."""

    w: np.ndarray  # free weights: q_p of the free steps, then q_v[N] with coordination
    free: np.ndarray  # indices of w strictly between its bounds
    margin_active: bool
    sign: float
    status: int


def _problem(config: RallyConfig, s: np.ndarray, side: str):
    """The tasks (eq. 10) and opposing paddles (eqs. 17–20) of ``F_side`` at states ``s``
    ``(b, 6)``, as :meth:`bimanual.rally.simulator._Rallies.step` builds them."""
    me, ot = config.paddle(side), config.paddle(_other(side))
    n = config.horizon
    tasks = TaskArrays(
        horizon=n, damping=me.damping, control_penalty=me.control_penalty,
        margin=config.margin, paddle_position=s[:, _POS[side]],
        paddle_velocity=s[:, _VEL[side]], ball_position=s[:, Y], ball_velocity=s[:, VY],
        attention_dims=config.attention_dims,
        max_attention=math.inf if config.max_attention is None else config.max_attention)
    xo_v, xo_p = coast(ot.damping, s[:, _VEL[_other(side)]][:, None],
                       s[:, _POS[_other(side)]][:, None], np.arange(n + 1))
    if config.idle_paddle == "hold":  # the reading of note 6
        xo_v = np.zeros_like(xo_v)
        xo_p = np.broadcast_to(s[:, _POS[_other(side)]][:, None], xo_p.shape).copy()
    coords = None
    if config.coordination:
        coords = CoordinationArrays(damping=ot.damping, control_penalty=ot.control_penalty,
                                    position=xo_p[:, n - 1], margin=config.coordination_margin,
                                    centering=config.centering)
    return tasks, coords, (xo_v[:, n], xo_p[:, n])


def _coupling(config, s: np.ndarray, side: str) -> np.ndarray | None:
    """The coupling columns of ``F_side`` at the state ``s`` (6,) (the idle paddle of the
    joint plan, docs/coupling.md), None for the paper's independent paddles."""
    if config.coupling_strength == 0.0:
        return None
    ot = config.paddle(_other(side))
    return layout_columns(COUPLING_COLUMNS, 1, strength=config.coupling_strength,
                          idle=IDLE_CODES[config.coupling_idle], damping=ot.damping,
                          control_penalty=ot.control_penalty,
                          paddle_velocity=s[_VEL[_other(side)]],
                          paddle_position=s[_POS[_other(side)]])[0]


def _kernel(config, s, side):
    """The attention-space data of one collision at state ``s`` (1, 6), from the one assembly
    (:func:`bimanual.attention.assembly.assemble`, eqs. 3, 4, 9, 17–20; for coupled actuators
    :func:`~bimanual.attention.assembly.assemble_coupled`): the task columns, ``rows`` ``C``,
    ``P``, ``z``, ``i_err``, the coordination vector (None without coordination) and the idle
    paddle's state at ``t = N + 1`` (coasting; a coupled plan moves it, :func:`_execute`)."""
    tasks, coords, idle = _problem(config, s, side)
    cols, opp = columns(tasks, coords)
    n, k, has = tasks.horizon, tasks.free_dims, coords is not None
    m = k + int(has)
    rows, p, z, lo, hi = (np.empty((m, n - 1)), np.empty((m, m)), np.empty(m), np.empty(m),
                          np.empty(m))
    coord = np.zeros(len(OPPOSING_COLUMNS))
    cc = _coupling(config, s[0], side)
    if cc is not None:
        coord = np.zeros(EXACT_TABLE + m)  # with the plan-dependent charge's probe
        w2 = 2 * (n - 1)
        assemble_coupled(n, k, has, cols[0], opp[0] if has else np.zeros(6), cc, rows,
                         np.empty((m, w2)), np.empty((m, w2)), np.empty(w2), p, z, lo, hi,
                         coord)
    else:
        assemble(n, k, has, cols[0], opp[0] if has else coord.copy(), rows, p, z, lo, hi,
                 coord)
    if has:
        signed = config.estimate == "signed"
        coord[5] = ESTIMATE_SIGNED if signed else ESTIMATE_CLAMPED
    return cols[0], rows, p, z, k - 1, coord if has else None, idle


def _objective_grad(w: np.ndarray, coord: np.ndarray | None, p=None, z=None, r=None,
                    i_err=None) -> np.ndarray:
    """``∇f`` of eq. (24) (``2w`` plus ``2 \\hat q d\\hat q/dq_v``, eq. 20) for one task; the
    charge of a coupled plan that depends on the whole plan (the probe in ``coord``) by
    :func:`bimanual.attention.objective.objective_plan` at the residuals and ``K`` of ``p``,
    ``z``."""
    if coord is not None and coord.shape[0] > COORD_SIZE and coord[COORD_SIZE] != 0.0:
        m = w.shape[0]
        e, kv, kmat, g = np.empty(m), np.empty(m), np.empty((m, m)), np.empty(m)
        factor(p, z, w, float(r), int(i_err), np.empty((m, m)), np.empty((m, m + 1)), e, kv,
               kmat)
        objective_plan(w, coord, True, e, kmat, g, np.empty(m), np.empty(m), np.empty(m))
        return g
    g = 2.0 * w
    if coord is not None:
        qhat, d1, _ = estimate(float(w[-1]), coord)
        g[-1] += 2.0 * qhat * d1
    return g


def _residual(config, side, plan: _Plan, wi: np.ndarray, lam: float, s: np.ndarray):
    """KKT residual ``R(w_I, λ; s)`` of one plan at one state ``s`` (6,)."""
    tc, rows, p, z, i_err, coord, _ = _kernel(config, s[None], side)
    w = plan.w.copy()
    w[plan.free] = wi
    err, grad, _, _ = error_terms(p, z, w, tc[1], i_err, hessian=False)
    gf = _objective_grad(w, coord, p, z, tc[1], i_err)
    out = gf[plan.free] + lam * plan.sign * grad[plan.free]
    if plan.margin_active:
        out = np.append(out, plan.sign * err - float(config.margin))
    return out


def _execute(config, side, w: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``Φ(w, s)``: the state after the hit for fixed weights ``w`` (eq. 9, eqs. 7–8, the
    coasting of reading note 6; for coupled actuators the joint plan, both paddles under
    their net inputs, docs/coupling.md); linear in ``s``."""
    tc, rows, p, z, i_err, _coord, idle = _kernel(config, s[None], side)
    r = float(tc[1])
    dmp = config.paddle(side).damping
    n = config.horizon
    cc = _coupling(config, s, side)
    if cc is not None:
        from ...attention.solver import execute_plan

        tasks, coords, _ = _problem(config, s[None], side)
        cols, opp = columns(tasks, coords)
        _u, xv, xp, _ul, lv, lp = execute_plan(n, tasks.free_dims, cols[0],
                                               None if opp is None else opp[0], w,
                                               coupling=cc)
        dmo = config.paddle(_other(side)).damping
        idle = tuple(np.atleast_1d(a) for a in coast(dmo, lv[-1], lp[-1], 1))
    else:
        _err, _grad, _hess, e = error_terms(p, z, w, r, i_err, hessian=False)
        u, xv, xp = np.empty(n - 1), np.empty(n - 1), np.empty(n - 1)
        attention_plan(rows, w, e, r, u)  # eq. (9) from the residuals
        rollout(dmp, tc[4], tc[5], u, xv, xp)  # eq. (2)
    v_n, p_n = xv[-1], xp[-1]
    y_n = s[Y] + (n - 1) * s[VY]
    after = collide(np.array([s[VY], 1.0, y_n, 0.0]), v_n)
    out = np.empty(6)
    out[Y], out[VY] = after[2], after[0]
    if config.idle_paddle == "hold":  # it stops where it hit the ball
        out[_VEL[side]], out[_POS[side]] = 0.0, p_n
    else:
        out[_VEL[side]], out[_POS[side]] = coast(dmp, v_n, p_n, 1)
    out[_VEL[_other(side)]], out[_POS[_other(side)]] = idle[0][0], idle[1][0]
    return out


def _plan_at(config, s: np.ndarray, side: str, options=None) -> _Plan:
    """Solve the collision at ``s`` with the simulator's solver and read the active set."""
    state = _Rallies([config], [1])
    _load(state, s[None], side)
    key, idx = state.groups[0]
    state.step(key, idx, options)
    rec = state.records[0][-1]
    sol = rec.solution
    n, k = config.horizon, (config.horizon - 1 if config.attention_dims is None
                            else int(config.attention_dims))
    w = np.asarray(sol.attention, dtype=float)[n - 1 - k:]
    if config.coordination:
        w = np.append(w, float(sol.velocity_attention))
    w = np.maximum(w, 0.0)
    top = math.inf if config.max_attention is None else float(config.max_attention)
    thr = 1e-7 * max(1.0, float(np.max(w)))
    free = np.flatnonzero((w > thr) & (w < top * (1 - 1e-9)))
    w = np.where(w > thr, w, 0.0)
    err = float(sol.error)
    active = abs(err) >= float(config.margin) * (1 - 1e-6) and free.size > 0
    return _Plan(w, free, bool(active), 1.0 if err >= 0 else -1.0, int(sol.status.code))


#: relative agreement of two central differences (step h and h / SHRINK) at which
#: :func:`_central_checked` accepts a derivative, and how often it shrinks the step before it gives up
FD_AGREEMENT = 1e-6


SHRINK = 8.0


MAX_SHRINKS = 6


def _central_checked(fun, x: np.ndarray, j: int, h: float) -> tuple[np.ndarray, bool]:
    """``∂fun/∂x_j`` by central differences, with the step shrunk until two successive
    steps agree to :data:`FD_AGREEMENT` (or to their rounding); returns the derivative and
    whether they agreed (else the last value).

    The closed forms differentiated here are smooth only piecewise: the clamped estimate
    (eq. 20) is zero inside the coordination dead band ``ε_c``, and a rally settling onto the
    edge of its settled set approaches that kink geometrically (about ``0.95^k`` after ``k``
    return maps), so a fixed step eventually straddles it (it did at collision 300 of the
    calibrated strong coordination rally: 38 % off). Shrinking the step keeps the difference
    on the side of the kink where the state lies."""
    def diff(step: float) -> tuple[np.ndarray, float]:
        e = np.zeros_like(x)
        e[j] = step
        hi, lo = np.atleast_1d(fun(x + e)), np.atleast_1d(fun(x - e))
        # rounding in the difference: what more shrinking cannot resolve (judged on the
        # vector: a component's own size says nothing of the rounding of the terms it is
        # computed from, and per-component tests shrank the step into that rounding)
        noise = 100 * np.finfo(float).eps * max(float(np.abs(hi).max()),
                                                float(np.abs(lo).max())) / step
        return (hi - lo) / (2 * step), noise

    prev, _ = diff(h)
    for _ in range(MAX_SHRINKS):
        h /= SHRINK
        cur, noise = diff(h)
        size = max(float(np.abs(cur).max()), float(np.abs(prev).max()), 1e-12)
        if float(np.abs(cur - prev).max()) <= max(FD_AGREEMENT * size, noise):
            return cur, True
        prev = cur
    return prev, False


def collision_jacobian(config: RallyConfig, state, side: str, options=None,
                       rel_step: float = 1e-6) -> tuple[np.ndarray, dict]:
    """``dF_side/ds`` at ``state`` by implicit differentiation of the KKT conditions.

    Returns the ``(6, 6)`` Jacobian and a dict describing the plan: ``free`` (number of
    weights off their bounds), ``margin_active`` (``|E| = ε``), ``multiplier`` (``λ``) and
    ``kkt_residual`` (of the stationarity at the solver's optimum).
    """
    s = np.asarray(state, dtype=float)
    plan = _plan_at(config, s, side, options)
    scale = max(1e-3, float(np.abs(s).max()))
    hs = rel_step * scale

    unresolved = [0]  # partial derivatives whose shrinking steps never agreed

    def central(fun, x, j, h):
        val, ok = _central_checked(fun, x, j, h)
        unresolved[0] += 0 if ok else 1
        return val

    def d_state(fun) -> np.ndarray:  # d fun / ds, columns by state component
        return np.stack([central(fun, s, j, hs) for j in range(6)], axis=-1)

    phi_s = d_state(lambda x: _execute(config, side, plan.w, x))
    info = {"free": int(plan.free.size), "margin_active": plan.margin_active,
            "multiplier": 0.0, "kkt_residual": 0.0, "fd_unresolved": unresolved[0]}
    if plan.free.size == 0:
        return phi_s, info
    wi = plan.w[plan.free]
    # the multiplier from the stationarity at the optimum (least squares)
    lam = 0.0
    if plan.margin_active:
        g0 = _residual(config, side, replace(plan, margin_active=False), wi, 0.0, s)
        g1 = _residual(config, side, replace(plan, margin_active=False), wi, 1.0, s) - g0
        lam = float(-(g1 @ g0) / (g1 @ g1)) if g1 @ g1 > 0 else 0.0
        info["multiplier"] = lam
    r0 = _residual(config, side, plan, wi, lam, s)
    info["kkt_residual"] = float(np.abs(r0[:plan.free.size]).max()
                                 / max(1.0, float(np.abs(2 * wi).max())))
    nv = wi.size + (1 if plan.margin_active else 0)
    v0 = np.append(wi, lam) if plan.margin_active else wi.copy()
    hv = 1e-6 * np.maximum(1.0, np.abs(v0))

    def res_v(v: np.ndarray) -> np.ndarray:
        return _residual(config, side, plan, v[:wi.size], float(v[-1]) if plan.margin_active
                         else lam, s)

    k_mat = np.stack([central(res_v, v0, a, hv[a]) for a in range(nv)], axis=-1)
    r_s = d_state(lambda x: _residual(config, side, plan, wi, lam, x))
    dv = -np.linalg.solve(k_mat, r_s)  # implicit function theorem
    dw = dv[:wi.size]

    def exec_w(v: np.ndarray) -> np.ndarray:
        w = plan.w.copy()
        w[plan.free] = v
        return _execute(config, side, w, s)

    hw = 1e-6 * np.maximum(1.0, np.abs(wi))
    phi_w = np.stack([central(exec_w, wi, a, hw[a]) for a in range(wi.size)], axis=-1)
    info["fd_unresolved"] = unresolved[0]
    return phi_s + phi_w @ dw, info


def return_jacobian(config: RallyConfig, state, side: str, options=None
                    ) -> tuple[np.ndarray, list[dict]]:
    """``dG/ds = dF_other(F_side(s)) · dF_side(s)`` (implicit, chain rule)."""
    s = np.asarray(state, dtype=float)
    if config.estimate not in ("clamped", "signed"):
        # q_hat >= 0 as a constraint adds a multiplier the implicit form does not model
        jac = jacobian_fd(config, s, side, 2, options=options)
        note = {"free": -1, "margin_active": False, "multiplier": 0.0, "kkt_residual": 0.0,
                "method": "finite differences (estimate reading not modelled)"}
        return jac, [note, dict(note)]
    j1, i1 = collision_jacobian(config, s, side, options)
    s1 = collision_map(config, s, side, options)[0]
    j2, i2 = collision_jacobian(config, s1, _other(side), options)
    return j2 @ j1, [i1, i2]
