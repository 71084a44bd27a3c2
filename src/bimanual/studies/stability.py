r"""Stability of the rally: the collision-to-collision map, its settled set and its Jacobian.

The paper's last sentence asks for a way to *guarantee* the stability of the rally (§V-C);
this module answers it for each scenario with a linearisation that is checked against the
simulator.

The state of the map
--------------------
A rally (``bimanual.rally.simulator``) is a sequence of flights. Just after a hit (``t = 1``
of the next flight) everything that decides the future is

.. math:: s = (y,\; v_y,\; x_{vL},\; x_{pL},\; x_{vR},\; x_{pR})

the ball's vertical position (m) and velocity (m/step) and both paddles' velocity (m/step)
and position (m), plus which paddle receives next. This is minimal: the planning problem
(eq. 24) reads ``y, v_y`` (the ball's flight, eq. 5), the receiving paddle's full state
``x_R[1]`` (eqs. 3, 19) and the opposing paddle's position at ``t = N``, which depends on its
velocity as well because the idle paddle coasts (reading note 6, docs/reading-notes.md).
The horizontal motion only sets ``N``.

``F_side(s)`` is one collision with ``side`` receiving (plan with eq. 10 or 24, execute eq. 9,
hit with eqs. 7–8, and coast the idle paddle); :func:`collision_map` evaluates it with the
simulator itself (``bimanual.rally.simulator._Rallies``, one batched solve per collision).
The *return map* ``G = F_other ∘ F_side`` brings the ball back to the same receiving hand;
it is the map whose fixed points are the rally's settled states for asymmetric hands
(handedness: the two hands have different ``F``).

The settled set
---------------
A fixed point of ``G`` at which neither plan attends needs ``v_y = 0`` and both paddles at
rest (a coasting paddle slows down, a moving ball moves). Fixed points *with* attention (an
input that restores a paddle's state every return) are not excluded by this argument (the
relative equilibrium below is not one: it moves). With
the dead band ``|E| ≤ ε`` a ball within ``ε`` of the coasting receiving paddle needs no
attention, and with coordination the estimate (20) vanishes when the opposing paddle's miss
distance is within ``ε_c``. So the settled set is

.. math:: S = \{v_y = x_{vL} = x_{vR} = 0,\ |y - x_{pL}| ≤ m,\ |y - x_{pR}| ≤ m\},
          \qquad m = \min(ε, ε_c)\ (\text{or } ε \text{ without coordination})

a 3-dimensional polytope (``y`` free, each paddle within ``m`` of the ball). Inside it ``G``
is the coasting map (no input): a linear map with eigenvalue 1 along ``y, x_pL, x_pR``
(tangent to ``S``), eigenvalue 1 again for ``v_y`` in a Jordan block with ``y`` (a residual
ball velocity ``v`` makes the ball drift ``N v`` per collision) and ``e^{-2Nδ}`` for each
paddle's velocity (it coasts ``2N`` steps per return). ``S`` is therefore *neutrally* stable, never asymptotically: a ball
settled with residual velocity ``v`` drifts inside the band until it leaves it after about
``(m - |y - x_p|)/(N |v|)`` collisions, and attention starts again.

The Jacobian (implicit differentiation of the optimal plans)
------------------------------------------------------------
Outside ``S`` each collision solves eq. (24): minimise ``f(w) = Σ q_p² + q_v² + \hat q²``
(eq. 20) over the free weights ``w`` subject to ``|E(w)| ≤ ε`` and ``0 ≤ w ≤ q_max``. At the
solver's optimum we read the active set (the weights at a bound, and whether ``|E| = ε``) and
the multiplier ``λ``; on the free weights ``I`` the KKT conditions

.. math:: R(w_I, λ; s) = \begin{bmatrix} ∇_I f + λ σ ∇_I E \\ σ E - ε \end{bmatrix} = 0,
          \qquad σ = \operatorname{sign} E

hold, so ``d(w_I, λ)/ds = -(∂R/∂(w_I, λ))^{-1} ∂R/∂s`` (implicit function theorem; without an
active margin only the first block with ``λ = 0``). ``∇E`` is the closed form of reading
note 8 (:func:`bimanual.attention.kernel.error_terms`), ``∇f`` the estimate (20) and its
derivative (:func:`bimanual.attention.objective.estimate`); the partial derivatives of ``R`` are
taken by central differences of these closed forms (the solver itself is not differentiated).
For fixed ``w`` the lower layer (eq. 9), the hit and the coasting are linear in ``s``, so
``dF/ds = Φ_s + Φ_w dw/ds``. The chain rule over two collisions gives ``dG/ds``.
:func:`jacobian_fd` differentiates ``G`` by central differences of the simulator instead;
the two agree to solver precision (tests/test_stability.py).

Eigen-directions, drift and the verdict
---------------------------------------
With ``c = 1`` (no centering) the whole rally is invariant under a common shift of the
ball and both paddles, so ``t = (1, 0, 0, 1, 0, 1)`` is an exact eigenvector with eigenvalue
1 (the *drift* direction). A *relative equilibrium* ``G(s*) = s* + d t`` moves along it:
the steady drift of weak coordination (Fig. 6b). In ``S`` the tangent directions of ``S``
join it. The *transverse* eigenvalues (of ``G`` on the quotient by these tangent directions)
decide the fate of perturbations: the verdict is ``converges`` when their spectral radius
``ρ`` is below ``1 - tol`` and the settled motion does not drift, ``diverges`` when
``ρ > 1 + tol``, and ``neutral`` otherwise (``ρ ≈ 1``: the dead band, or a transversally
attracting motion that drifts along ``t`` without bound). Negative or complex transverse
eigenvalues are oscillations (period ``2π/|arg λ|`` return maps, i.e. twice that in
collisions); the predicted convergence rate per collision is ``ρ^{1/2}``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .._codes import (
    COORD_SIZE,
    COUPLING_COLUMNS,
    ESTIMATE_CLAMPED,
    ESTIMATE_SIGNED,
    EXACT_TABLE,
    IDLE_CODES,
    OPPOSING_COLUMNS,
)
from .._tables import short_repr, summary_html
from ..attention import SolverOptions
from ..attention.assembly import assemble, assemble_coupled
from ..attention.batch import CoordinationArrays, TaskArrays, columns
from ..attention.kernel import error_terms, factor
from ..attention.objective import estimate, objective_plan
from ..config import layout_columns
from ..model.dynamics import coast, collide
from ..model.lq import attention_plan, rollout
from ..rally.simulator import SIDES, RallyConfig, _Rallies

__all__ = [
    "STATE_LABELS", "TRANSLATION", "StabilityResult", "initial_state", "collision_map",
    "return_map", "orbit", "collision_jacobian", "return_jacobian", "jacobian_fd",
    "settled_set", "transverse_eigenvalues", "classify", "analyze", "basin",
    "implicit_dims", "MAX_IMPLICIT_DIMS",
]

#: components of the map's state, in order (m, m/step)
STATE_LABELS = ("ball_position", "ball_velocity", "left_velocity", "left_position",
                "right_velocity", "right_position")
Y, VY, VL, PL, VR, PR = range(6)
#: the common shift of ball and paddles (exact symmetry of the map when centering c = 1)
TRANSLATION = np.array([1.0, 0.0, 0.0, 1.0, 0.0, 1.0])
#: tolerance on the transverse spectral radius of the return map for the verdict
RADIUS_TOL = 1e-3
#: a drift that falls by more than this fraction per return map is the transient of an
#: approach (the ball's total displacement is then at most ``2 / DRIFT_DECAY`` times the
#: present drift), not the steady drift of a relative equilibrium (whose rate is 1 to about
#: 1e-4: weak coordination)
DRIFT_DECAY = 0.01
#: and it must fall at the rate of the transverse spectral radius to within this (the
#: calibrated approaches: 0.952-0.958 against 0.952); a steady drift behind a decaying
#: transient (1 + 10 · 0.9^k) fits a rate of 0.92 over 20 return maps
DRIFT_MATCH = 0.05
#: most free attention weights the implicit Jacobian handles: its KKT matrix and the closed
#: forms it differentiates are dense in them (``O(k^3)`` per evaluation, hundreds of
#: evaluations); a full horizon of thousands of steps would run for hours
MAX_IMPLICIT_DIMS = 500
#: predicted and simulated rates per return map further apart than this factor get a note
RATE_AGREEMENT = 1.05
_VEL = {"left": VL, "right": VR}
_POS = {"left": PL, "right": PR}


def initial_state(config: RallyConfig) -> np.ndarray:
    """The scenario's start as a map state (``t = 1`` of the first flight)."""
    return np.array([config.ball_position, config.ball_velocity, config.left.velocity,
                     config.left.position, config.right.velocity, config.right.position],
                    dtype=float)


def _other(side: str) -> str:
    return "left" if side == "right" else "right"


# ---------------------------------------------------------------- the map, by the simulator


def _load(state: _Rallies, states: np.ndarray, side: str) -> None:
    state.ball_y[:] = states[:, Y]
    state.ball_v[:] = states[:, VY]
    state.velocity[:, 0], state.position[:, 0] = states[:, VL], states[:, PL]
    state.velocity[:, 1], state.position[:, 1] = states[:, VR], states[:, PR]
    state.side[:] = SIDES.index(side)


def _read(state: _Rallies) -> np.ndarray:
    return np.stack([state.ball_y, state.ball_v, state.velocity[:, 0], state.position[:, 0],
                     state.velocity[:, 1], state.position[:, 1]], axis=1)


def orbit(config: RallyConfig, states, side: str | None = None, collisions: int = 2,
          options: SolverOptions | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Iterate the collision map from each row of ``states`` with the simulator.

    Parameters
    ----------
    config : RallyConfig
        The scenario (its paddles, margins, coordination); its initial state is replaced.
    states : (6,) or (b, 6) array_like
        Map states (:data:`STATE_LABELS`) at ``t = 1`` of a flight.
    side : {"left", "right"}, optional
        The receiving paddle of the first flight (default: the scenario's ``toward``).
    collisions : int
        Number of collisions.

    Returns
    -------
    path : (b, collisions + 1, 6) ndarray
        The states after 0, 1, ... collisions (NaN after the rally failed).
    survived : (b,) int ndarray
        Successful collisions of each row.
    attention : (b, collisions) ndarray
        Attention cost ``q_p^T q_p + q_v[N]^2`` of each collision (NaN after a failure).
    """
    s0 = np.atleast_2d(np.asarray(states, dtype=float))
    side = config.toward if side is None else side
    b = s0.shape[0]
    state = _Rallies([config] * b, [int(collisions)] * b)
    _load(state, s0, side)
    path = np.full((b, collisions + 1, 6), math.nan)
    path[:, 0] = s0
    att = np.full((b, collisions), math.nan)
    for k in range(collisions):
        running = state.collide(options)
        if not running.any():
            break
        now = _read(state)
        ok = state.live & running
        path[ok, k + 1] = now[ok]
        for i in np.flatnonzero(ok).tolist():
            rec = state.records[i][-1]
            att[i, k] = rec.attention_cost + rec.velocity_attention ** 2
    state.warn("orbit")
    survived = np.array([sum(1 for r in recs if r.status in ("optimal", "not_converged"))
                         for recs in state.records], dtype=int)
    return path, survived, att


def collision_map(config: RallyConfig, states, side: str,
                  options: SolverOptions | None = None) -> np.ndarray:
    """``F_side``: the state after the next hit (NaN where the hit fails), ``(b, 6)``."""
    return orbit(config, states, side, 1, options)[0][:, 1]


def return_map(config: RallyConfig, states, side: str,
               options: SolverOptions | None = None) -> np.ndarray:
    """``G = F_other ∘ F_side``: two collisions, back to the same receiving paddle."""
    return orbit(config, states, side, 2, options)[0][:, 2]


def jacobian_fd(config: RallyConfig, state, side: str, steps: int = 2,
                rel_step: float = 1e-6, options: SolverOptions | None = None) -> np.ndarray:
    """Central finite differences of ``F`` (``steps = 1``) or ``G`` (``steps = 2``) through
    the simulator (the optimiser re-solved at every perturbed state), ``(6, 6)``."""
    s = np.asarray(state, dtype=float)
    scale = np.maximum(1e-3, np.abs(s)).max()
    h = rel_step * scale
    pts = np.concatenate([s + h * np.eye(6), s - h * np.eye(6)])
    out = orbit(config, pts, side, steps, options)[0][:, steps]
    return ((out[:6] - out[6:]) / (2 * h)).T


# ---------------------------------------------------------------- implicit differentiation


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
        from ..attention.solver import execute_plan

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


# ---------------------------------------------------------------- eigen-analysis


def _tangent(config: RallyConfig, jac: np.ndarray, dead_band: bool) -> np.ndarray:
    """Orthonormal basis ``(6, d)`` of the directions along which the settled motions form a
    family (eigenvalue 1 by construction): the common shift when it is an exact symmetry
    (``c = 1`` or no coordination), and the ball and paddle positions inside the dead band."""
    if dead_band:
        basis = np.eye(6)[:, [Y, PL, PR]]
    elif (not config.coordination) or config.centering == 1.0:
        basis = TRANSLATION[:, None]
    else:
        return np.zeros((6, 0))
    q, _ = np.linalg.qr(basis)
    return q


def transverse_eigenvalues(jac: np.ndarray, tangent: np.ndarray) -> tuple[np.ndarray, float]:
    """Eigenvalues of ``jac`` on the quotient by the invariant subspace ``tangent``, and the
    invariance residual ``‖(I - TT^T) J T‖`` (0 when ``J T ⊆ T``)."""
    d = tangent.shape[1]
    perp = _perp(tangent)
    resid = float(np.abs(perp.T @ jac @ tangent).max()) if d else 0.0
    return np.linalg.eigvals(perp.T @ jac @ perp), resid


def classify(radius: float, drift: float, drift_tol: float, tol: float = RADIUS_TOL,
             drift_rate: float = math.nan) -> str:
    """The verdict from the transverse spectral radius of the return map and the drift
    (m per collision): ``diverges`` (``ρ > 1 + tol``), ``converges`` (``ρ < 1 - tol`` and no
    lasting drift: within ``drift_tol``, or decaying with ``drift_rate < 1 -``
    :data:`DRIFT_DECAY` per return map and within :data:`DRIFT_MATCH` of ``radius``, so
    that the ball's total displacement is finite), ``neutral`` otherwise."""
    if radius > 1 + tol:
        return "diverges"
    # the drift of an approach falls at the approach's own rate: a drift that falls at
    # another rate (a steady drift behind a decaying transient) is not taken for one
    decays = (math.isfinite(drift_rate) and drift_rate < 1 - DRIFT_DECAY
              and abs(drift_rate - radius) <= DRIFT_MATCH)
    if radius < 1 - tol and (abs(drift) <= drift_tol or decays):
        return "converges"
    return "neutral"


def _perp(tangent: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the complement of ``tangent`` ``(6, 6 - d)``."""
    d = tangent.shape[1]
    full = np.linalg.qr(np.concatenate([tangent, np.eye(6)], axis=1))[0][:, :6]
    if d:
        full[:, :d] = tangent
    return full[:, d:]


def _kind(lam: complex) -> str:
    if abs(lam.imag) > 1e-9:
        return "oscillation"
    if abs(lam.real - 1) <= RADIUS_TOL:
        return "neutral"
    if lam.real < 0 and abs(lam.real) > 1e-9:
        return "alternation"
    return "monotone" if abs(lam) > 1e-9 else "dead"


def _directions(jac: np.ndarray, tangent: np.ndarray) -> list[dict]:
    """The eigen-directions of the return map: the tangent ones (eigenvalue 1 by
    construction: ``drift`` for the common shift, ``settled-set tangent`` in the dead band)
    and the transverse eigenpairs with what they do (``monotone`` decay or growth,
    ``alternation`` (negative: the state flips every return), ``oscillation`` (complex),
    ``neutral`` (``|λ| = 1``))."""
    out = []
    for j in range(tangent.shape[1]):
        v = tangent[:, j]
        lam = complex(v @ jac @ v)
        top = np.argsort(-np.abs(v))[:3]
        out.append({"eigenvalue": [lam.real, lam.imag], "modulus": abs(lam),
                    "kind": "drift" if tangent.shape[1] == 1 else "settled-set tangent",
                    "period_collisions": None,
                    "dominant": [STATE_LABELS[i] for i in top.tolist() if abs(v[i]) > 1e-9]})
    perp = _perp(tangent)
    vals, vecs = np.linalg.eig(perp.T @ jac @ perp)
    for i in np.argsort(-np.abs(vals)).tolist():
        lam = complex(vals[i])
        v = perp @ vecs[:, i]
        v = np.abs(v) / (np.abs(v).max() or 1.0)
        kind = _kind(lam)
        ang = abs(math.atan2(lam.imag, lam.real))
        top = np.argsort(-v)[:2]
        out.append({"eigenvalue": [lam.real, lam.imag], "modulus": abs(lam), "kind": kind,
                    "period_collisions": (4 * math.pi / ang if kind in
                                          ("oscillation", "alternation") and ang > 0 else None),
                    "dominant": [STATE_LABELS[j] for j in top.tolist()]})
    return out


def spectrum_along(config: RallyConfig, path: np.ndarray, upto: int, step: int = 2,
                   options: SolverOptions | None = None) -> list[dict]:
    """The transverse spectrum of the return map at collisions ``0, step, ... < upto`` of a
    simulated rally ``path`` (``(K+1, 6)``): how the rally approaches its settled state."""
    out = []
    for k in range(0, min(upto, path.shape[0] - 3) + 1, step):
        s = path[k]
        if not np.all(np.isfinite(path[k:k + 3])):
            break
        side = config.toward if k % 2 == 0 else _other(config.toward)
        jac, plans = return_jacobian(config, s, side, options)
        dead = all(p["free"] == 0 for p in plans)
        trans, _ = transverse_eigenvalues(jac, _tangent(config, jac, dead))
        i = int(np.argmax(np.abs(trans)))
        osc = [complex(v) for v in trans if abs(v.imag) > 1e-9]
        top = max(osc, key=abs) if osc else None
        out.append({"collision": k, "in_dead_band": dead,
                    "spectral_radius": float(np.abs(trans[i])),
                    "dominant": [float(trans[i].real), float(trans[i].imag)],
                    "oscillation": None if top is None else [top.real, abs(top.imag)]})
    return out


# ---------------------------------------------------------------- the settled set


def settled_set(config: RallyConfig) -> dict:
    """The fixed points of the return map (module docstring): their dimension, bounds, and
    the coasting map's eigenvalues inside (``G`` at a point of the set)."""
    m = float(config.margin)
    if config.coordination:
        m = min(m, float(config.coordination_margin))
    s = np.zeros(6)
    jac, _ = return_jacobian(config, s, config.toward)
    if not np.all(np.isfinite(jac)):
        # the constrained reading of eq. (24) needs q_hat >= 0, i.e. |z_pL| >= ε_c: where
        # the next hit would be free the plan is infeasible and the rally ends
        return {"dimension": 0, "free": [], "zero": [], "bound": m,
                "description": f"none: at the states where neither hand needs attention the "
                               f"rally fails (estimate reading "
                               f"'{config.estimate}': the plan is "
                               f"infeasible when the next hit is within {m:g} m)",
                "eigenvalues": [], "jordan_block": ""}
    return {"dimension": 3, "free": ["ball_position", "left_position", "right_position"],
            "zero": ["ball_velocity", "left_velocity", "right_velocity"],
            "bound": m,
            "description": f"v_y = x_vL = x_vR = 0, |y - x_pL| <= {m:g} m, |y - x_pR| <= "
                           f"{m:g} m (min of the hit margin and the coordination margin)",
            "eigenvalues": [[float(v.real), float(v.imag)] for v in np.linalg.eigvals(jac)],
            "jordan_block": "ball_velocity -> ball_position: a residual ball velocity v "
                            f"moves the ball {2 * config.horizon} v per return (neutral)"}


def in_settled_set(config: RallyConfig, states, velocity_tol: float = 0.0) -> np.ndarray:
    """Whether map states lie in the settled set (velocities within ``velocity_tol``)."""
    s = np.atleast_2d(np.asarray(states, dtype=float))
    m = float(config.margin)
    if config.coordination:
        m = min(m, float(config.coordination_margin))
    vel = np.abs(s[:, [VY, VL, VR]]).max(axis=1) <= velocity_tol
    return vel & (np.abs(s[:, Y] - s[:, PL]) <= m) & (np.abs(s[:, Y] - s[:, PR]) <= m)


# ---------------------------------------------------------------- the analysis


@dataclass(frozen=True)
class StabilityResult:
    """The stability analysis of one scenario (:func:`analyze`). Units: m, m/step; rates
    per return map (two collisions) unless ``_per_collision``."""

    scenario: str
    collisions: int  # collisions simulated from the start
    survived: int
    ended: str  # "completed" or the failure
    linearised_at: int  # collision index of the linearisation point (even)
    state: tuple[float, ...]  # map state there (STATE_LABELS)
    regime: str
    eigenvalues: tuple[complex, ...]  # of the return-map Jacobian (implicit)
    transverse: tuple[complex, ...]
    spectral_radius: float  # transverse
    spectral_radius_full: float
    jacobian_error: float  # max |implicit - finite differences| / max |J|
    drift: float  # ball displacement per collision at the linearisation point (m)
    verdict: str
    simulated_rate: float  # perturbation growth per return map in the simulator
    simulated_verdict: str
    directions: tuple[dict, ...]
    settled: dict
    in_dead_band: bool
    plans: tuple[dict, ...]
    residual_velocity: float
    approach: tuple[dict, ...] = field(default=())
    notes: tuple[str, ...] = field(default=())
    #: the drift's rate per return map (about 1: a relative equilibrium; below 1: the drift
    #: of an approach, which ends); NaN when the ball does not move
    drift_rate: float = math.nan

    def _items(self) -> list[tuple[str, object]]:
        return [("verdict", self.verdict), ("simulated_verdict", self.simulated_verdict),
                ("spectral_radius", self.spectral_radius),
                ("simulated_rate", self.simulated_rate), ("survived", self.survived),
                ("ended", self.ended), ("regime", self.regime)]

    def __repr__(self) -> str:
        return short_repr("StabilityResult", self.scenario, self._items())

    def _repr_html_(self) -> str:
        return summary_html("StabilityResult", self._items(),
                            title=f"{self.scenario}: the collision map's stability")

    @property
    def predicted_rate_per_collision(self) -> float:
        return math.sqrt(self.spectral_radius)

    @property
    def simulated_rate_per_collision(self) -> float:
        return math.sqrt(max(self.simulated_rate, 0.0))

    def to_dict(self) -> dict:
        def num(x):
            x = float(x)
            return x if math.isfinite(x) else None

        return {
            "scenario": self.scenario, "collisions": self.collisions,
            "survived": self.survived, "ended": self.ended,
            "linearised_at": self.linearised_at,
            "state": dict(zip(STATE_LABELS, (num(v) for v in self.state), strict=True)),
            "regime": self.regime,
            "eigenvalues": [[num(v.real), num(v.imag)] for v in self.eigenvalues],
            "transverse_eigenvalues": [[num(v.real), num(v.imag)] for v in self.transverse],
            "spectral_radius": num(self.spectral_radius),
            "spectral_radius_full": num(self.spectral_radius_full),
            "predicted_rate_per_collision": num(self.predicted_rate_per_collision),
            "simulated_rate": num(self.simulated_rate),
            "simulated_rate_per_collision": num(self.simulated_rate_per_collision),
            "jacobian_error": num(self.jacobian_error),
            "drift_per_collision": num(self.drift),
            "drift_rate": num(self.drift_rate),
            "verdict": self.verdict, "simulated_verdict": self.simulated_verdict,
            "in_dead_band": self.in_dead_band,
            "residual_ball_velocity": num(self.residual_velocity),
            "directions": list(self.directions), "settled_set": self.settled,
            "plans": list(self.plans), "approach": list(self.approach),
            "notes": list(self.notes),
        }


def _perturbation_rate(config, s, side, jac, tangent, returns, options
                       ) -> tuple[float, float, float]:
    """Grow a small perturbation along the dominant transverse eigen-direction in the
    simulator for ``returns`` return maps; its growth per return map (least-squares slope of
    ``log ‖P⊥ δ‖``), the drift of the unperturbed ball (m per collision) and the drift's
    own rate per return map (least-squares slope of ``log |Δy|``: about 1 when the motion is
    a relative equilibrium that drifts for ever, below 1 when the drift is the transient of
    an approach that still moves the ball)."""
    perp = _perp(tangent)
    vals, vecs = np.linalg.eig(perp.T @ jac @ perp)
    i = int(np.argmax(np.abs(vals)))
    dirs = [perp @ vecs[:, i].real]
    if abs(vals[i].imag) > 1e-12:
        dirs.append(perp @ vecs[:, i].imag)
    scale = max(1e-3, float(np.abs(s).max()))
    eta = 1e-6 * scale
    pts = [s] + [s + eta * v / np.linalg.norm(v) for v in dirs]
    full_path, _, att = orbit(config, np.array(pts), side, 2 * returns, options)
    path = full_path[:, ::2]
    base = path[0]
    # the linearisation holds while the base stays on its branch (attention on or off)
    pattern = np.nan_to_num(att[0], nan=-1.0) > 0
    change = np.flatnonzero(pattern != pattern[0])
    keep = max(2, int(change[0]) // 2 + 1) if change.size else path.shape[1]
    path = path[:, :keep]
    base = path[0]
    drift = float((base[1, Y] - base[0, Y]) / 2) if np.isfinite(base[1, Y]) else math.nan
    moves = np.abs(np.diff(base[:, Y]))
    ks = np.flatnonzero(np.isfinite(moves) & (moves > 0))
    # per return map: 1 for a relative equilibrium, < 1 on an approach
    drift_rate = series_rate(moves) if ks.size == moves.size else math.nan
    norms = np.zeros(path.shape[1])
    for k in range(1, path.shape[0]):
        norms += np.linalg.norm((path[k] - base) @ perp, axis=1) ** 2
    norms = np.sqrt(norms)
    ok = np.isfinite(norms) & (norms > 0)
    ks = np.flatnonzero(ok)
    if ks.size < 2:
        return math.nan, drift, drift_rate
    slope = np.polyfit(ks, np.log(norms[ks]), 1)[0]
    return float(math.exp(slope)), drift, drift_rate


def implicit_dims(config: RallyConfig) -> int:
    """Number of attention weights of one plan (``q_p`` entries, plus ``q_v[N]`` with
    coordination): the size of the implicit Jacobian's KKT system."""
    k = config.horizon - 1 if config.attention_dims is None else int(config.attention_dims)
    return k + (1 if config.coordination else 0)


def analyze(config: RallyConfig, collisions: int = 200, window: int = 20,
            approach: int = 30, options: SolverOptions | None = None) -> StabilityResult:
    """Stability of the scenario's rally (see the module docstring).

    Simulates ``collisions`` from the scenario's start, linearises the return map at the
    last state from which two more hits succeed (implicitly, checked by finite differences),
    and checks the prediction with a perturbation grown in the simulator for ``window``
    return maps. A rally that fails early is linearised half-way to its failure.
    """
    if isinstance(collisions, bool) or int(collisions) < 4:
        raise ValueError(f"collisions must be an integer >= 4, got {collisions!r}")
    dims = implicit_dims(config)
    if dims > MAX_IMPLICIT_DIMS:
        raise ValueError(f"attention_dims: the stability analysis differentiates the plan in "
                         f"its {dims} free attention weights; at most {MAX_IMPLICIT_DIMS} "
                         f"(set attention_dims to truncate the horizon {config.horizon})")
    total = int(collisions) + int(collisions) % 2
    side = config.toward
    s0 = initial_state(config)
    path, surv, _ = orbit(config, s0, side, total, options)
    survived = int(surv[0])
    ended = "completed" if survived >= total else "failed"
    notes: list[str] = []
    if survived >= total:
        k_lin = total
        s = path[0, total]  # an even count: the starting hand receives again
        returns = window
    elif survived < 2:
        # no return map to linearise: the rally fails within its first two hits
        return StabilityResult(
            scenario=config.name, collisions=total, survived=survived, ended=ended,
            linearised_at=0, state=tuple(float(v) for v in s0),
            regime="fails within two hits", eigenvalues=(), transverse=(),
            spectral_radius=math.inf, spectral_radius_full=math.inf, jacobian_error=math.nan,
            drift=math.nan, verdict="diverges", simulated_rate=math.inf,
            simulated_verdict="diverges", directions=(), settled=settled_set(config),
            in_dead_band=False, plans=(), residual_velocity=float(s0[VY]),
            notes=(f"the rally failed after {survived} hit(s): no return map to linearise",))
    else:
        k_lin = 2 * max(0, (survived - 2) // 4)
        s = path[0, k_lin]
        returns = max(1, (survived - k_lin) // 2)
        notes.append(f"the rally failed after {survived} hits; linearised at collision "
                     f"{k_lin}, half-way")
    jac, plans = return_jacobian(config, s, side, options)
    jac_fd = jacobian_fd(config, s, side, 2, options=options)
    jerr = float(np.abs(jac - jac_fd).max() / max(1e-12, np.abs(jac).max()))
    if any("method" in p for p in plans):  # the Jacobian is the finite differences: no check
        jerr = math.nan
        notes.append(f"the Jacobian is by finite differences only (the implicit form does not "
                     f"model the estimate reading '{config.estimate}')")
    bad = sum(int(p.get("fd_unresolved", 0)) for p in plans)
    if bad:
        notes.append(f"{bad} partial derivative(s) of the implicit Jacobian did not settle "
                     "as the difference step shrank (a kink within ~1e-12 of the state)")
    dead = all(p["free"] == 0 for p in plans)
    tangent = _tangent(config, jac, dead)
    trans, inv = transverse_eigenvalues(jac, tangent)
    if inv > 1e-6 * max(1.0, np.abs(jac).max()):
        notes.append(f"the tangent directions are invariant only to {inv:.2g}")
    rho = float(np.abs(trans).max()) if trans.size else 0.0
    rho_full = float(np.abs(np.linalg.eigvals(jac)).max())
    sim_rate, drift, drift_rate = _perturbation_rate(config, s, side, jac, tangent, returns,
                                                     options)
    drift_tol = 1e-3 * float(config.margin)
    verdict = classify(rho, drift, drift_tol, drift_rate=drift_rate)
    if (math.isfinite(sim_rate) and sim_rate > 0 and rho > 0
            and abs(math.log(sim_rate / rho)) > math.log(RATE_AGREEMENT)):
        notes.append(f"the simulated rate {sim_rate:.4g} differs from the predicted "
                     f"{rho:.4g} by more than {RATE_AGREEMENT - 1:.0%}: the linearisation "
                     "point is not a settled state, and the spectrum at one point of a "
                     "moving orbit is not the growth rate along it")
    if ended == "failed":
        sim_verdict = "diverges"
    else:
        sim_verdict = classify(sim_rate, drift, drift_tol, tol=max(RADIUS_TOL, 5e-3),
                               drift_rate=drift_rate)
    if dead:
        regime = "dead band (no attention in either hand)"
    elif rho > 1 + RADIUS_TOL:
        regime = "growing"
    elif rho < 1 - RADIUS_TOL and abs(drift) > drift_tol and verdict == "neutral":
        regime = f"relative equilibrium drifting {drift:.3g} m per collision"
    elif rho < 1 - RADIUS_TOL and abs(drift) > drift_tol:
        regime = (f"approach to the settled set (the ball still moves {drift:.3g} m per "
                  f"collision, a drift falling {drift_rate:.3g} per return map)")
    elif rho < 1 - RADIUS_TOL:
        regime = "approach to the settled set"
    else:
        regime = "neutral: a transverse eigenvalue on the unit circle"
    return StabilityResult(
        scenario=config.name, collisions=total, survived=survived, ended=ended,
        linearised_at=k_lin, state=tuple(float(v) for v in s), regime=regime,
        eigenvalues=tuple(complex(v) for v in np.linalg.eigvals(jac)),
        transverse=tuple(complex(v) for v in trans), spectral_radius=rho,
        spectral_radius_full=rho_full, jacobian_error=jerr, drift=drift, verdict=verdict,
        drift_rate=drift_rate,
        simulated_rate=sim_rate, simulated_verdict=sim_verdict,
        directions=tuple(_directions(jac, tangent)), settled=settled_set(config),
        in_dead_band=dead, plans=tuple(plans), residual_velocity=float(s[VY]),
        approach=tuple(spectrum_along(config, path[0], min(int(approach), survived),
                                      options=options)),
        notes=tuple(notes))


#: mean attention per hit (``q_p^T q_p + q_v[N]^2``) over the last :data:`SETTLE_WINDOW`
#: hits below which :func:`basin` calls a rally settled (the shipped starts pay ~45 at the
#: first hit, weak coordination ~1.9 per hit for ever)
SETTLE_ATTENTION = 1e-2
SETTLE_WINDOW = 10
#: a surviving rally that has not settled is still approaching when the mean attention of
#: its last :data:`SETTLE_WINDOW` hits is below this fraction of the window before (strong
#: coordination converges at ρ ≈ 0.98 per return map: over 60 collisions it falls by about
#: 0.75 per window without reaching :data:`SETTLE_ATTENTION`; weak coordination's relative
#: equilibrium keeps a ratio of 1)
FALLING_RATIO = 0.9


def basin(config: RallyConfig, velocities, positions, collisions: int = 60,
          options: SolverOptions | None = None) -> dict:
    """Outcome of the rally over a grid of initial ball velocity × ball position
    (``toward`` and the paddles as in ``config``), with the batched rally engine.

    Returns arrays ``(len(velocities), len(positions))``: ``outcome`` (0 = the rally fails,
    1 = it settles: mean attention per hit (``q_p^T q_p + q_v[N]^2``, dimensionless) over the
    last :data:`SETTLE_WINDOW` hits below :data:`SETTLE_ATTENTION`, 2 = it survives but keeps
    attending, 3 = not settled but still approaching: that mean below
    :data:`FALLING_RATIO` times the mean of the window before), ``survived`` and
    ``final_attention`` (that mean; NaN for a failed rally).
    """
    from ..rally.simulator import simulate_rallies

    vs = np.asarray(velocities, dtype=float)
    ps = np.asarray(positions, dtype=float)
    cfgs = [replace(config, ball_velocity=float(v), ball_position=float(p))
            for v in vs for p in ps]
    res = simulate_rallies(cfgs, collisions=int(collisions), options=options)
    outcome = np.zeros(len(cfgs), dtype=int)
    surv = np.zeros(len(cfgs), dtype=int)
    final = np.full(len(cfgs), math.nan)
    for i, r in enumerate(res):
        surv[i] = r.survived
        if r.ended != "completed":
            continue
        att = [c.attention_cost + c.velocity_attention ** 2 for c in r.collisions]
        last, before = att[-SETTLE_WINDOW:], att[-2 * SETTLE_WINDOW:-SETTLE_WINDOW]
        a = sum(last) / len(last)
        final[i] = a
        if a < SETTLE_ATTENTION:
            outcome[i] = 1
        elif before and a < FALLING_RATIO * sum(before) / len(before):
            outcome[i] = 3
        else:
            outcome[i] = 2
    shape = (vs.size, ps.size)
    return {"velocities": vs, "positions": ps, "outcome": outcome.reshape(shape),
            "survived": surv.reshape(shape), "final_attention": final.reshape(shape),
            "collisions": int(collisions), "start_velocity": float(config.ball_velocity),
            "start_position": float(config.ball_position)}


# ---------------------------------------------------------------- the reproduce report

#: the scenario whose eigenvalues and basin the report draws
REPORT_SCENARIO = "low-centering"


def report_section(configs, figure_path=None, title: str = "", collisions: int = 120,
                   grid: int = 13, options: SolverOptions | None = None
                   ) -> tuple[list[str], list[dict]]:
    """The stability section of ``bimanual reproduce``: one analysis per scenario (the
    claims it bears on: ``no-coordination-diverges``, ``coordination-converges``,
    ``weak-drifts``, ``centering-removes-drift``, ``centering-oscillates``) and, if
    ``figure_path`` is given, the figure of :data:`REPORT_SCENARIO` with its basin.

    Returns the Markdown lines and the analyses as dicts.
    """
    rows, lines = [], []
    byname = {c.name: c for c in configs}
    for cfg in configs:
        rows.append(analyze(cfg, collisions=collisions, approach=24, options=options))
    lines += ["## Stability of the collision map", "",
              f"`bimanual stability SCENARIO` (here {collisions} collisions per scenario; "
              "the method is in the documentation's `docs/stability.md`): the "
              "return map (two hits) linearised by implicit differentiation of the optimal "
              "plans, checked by finite differences through the simulator, and its verdict "
              "checked by a perturbation grown in the simulator. It bears on the claims "
              "`no-coordination-diverges`, `coordination-converges`, `weak-drifts`, "
              "`centering-removes-drift` and `centering-oscillates`.", "",
              "| scenario | verdict (simulated) | transverse ρ per return (simulated) | "
              "drift per collision (m) | drift's rate per return | complex pair on the "
              "approach | reached |",
              "|---|---|---:|---:|---:|---|---|"]
    for r in rows:
        osc = [a for a in r.approach if a["oscillation"] and not a["in_dead_band"]
               and math.hypot(*a["oscillation"]) > 0.05]
        if osc:
            top = max(osc, key=lambda a: math.hypot(*a["oscillation"]))
            pair = (f"{top['oscillation'][0]:.2f} ± {top['oscillation'][1]:.2f}i "
                    f"(collision {top['collision']})")
        else:
            pair = "none"
        def f(x: float, spec: str) -> str:  # a rally that fails at once has no rates
            return format(x, spec) if math.isfinite(x) else "–"

        lines.append(f"| {r.scenario} | {r.verdict} ({r.simulated_verdict}) | "
                     f"{f(r.spectral_radius, '.4g')} ({f(r.simulated_rate, '.4g')}) | "
                     f"{f(r.drift, '.3g')} | {f(r.drift_rate, '.4g')} | {pair} | "
                     f"{r.regime} |")
    lines += ["", "The settled states form the 3-dimensional set `v_y = x_vL = x_vR = 0`, "
              "both paddles within `min(ε, ε_c)` of the ball; it is neutrally stable "
              "(eigenvalue 1, a Jordan block from the ball's velocity to its position), so "
              "a rally that settles keeps a residual ball velocity (`neutral`). Weak "
              "coordination converges transversally but drifts along the exact symmetry "
              "direction (ball and both paddles shifted together); a complex pair on the "
              "approach is a decaying oscillation. A drift whose rate per return map is "
              "below 0.99 and matches the transverse ρ is the transient of an approach (it "
              "ends); a rate of 1 is a relative equilibrium (it drifts for ever).", ""]
    if figure_path is not None and REPORT_SCENARIO in byname:
        from ..figures.stability_plots import basin_grid, plot_stability

        cfg = byname[REPORT_SCENARIO]
        res = next(r for r in rows if r.scenario == REPORT_SCENARIO)
        v, y = basin_grid(cfg, grid)
        fig = plot_stability(res, basin(cfg, v, y, collisions=40, options=options))
        if title:
            fig.suptitle(title, fontsize=10)
            fig.tight_layout()
        figure_path(fig)
        lines += [f"The figure shows {REPORT_SCENARIO}: eigenvalues at the linearisation "
                  f"point, the transverse spectrum along the approach, and the basin over "
                  f"{grid} × {grid} initial ball velocities × positions (40 collisions).", ""]
    return lines, [r.to_dict() for r in rows]


# ---------------------------------------------------------------- rates of simulated series


def series_rate(values, per_return: int = 1) -> float:
    r"""Geometric rate of a per-collision series' magnitude per return map.

    The least-squares slope ``s`` of ``log |x_k|`` against ``k`` over the finite, nonzero
    entries, as ``e^{s · per_return}``: ``per_return = 1`` for a series of one hand's hits
    (consecutive entries are one return map apart), 2 for a series over both hands' hits.
    Below 1 the magnitude decays (the drift of an approach, which ends), about 1 it is
    steady (a relative equilibrium), above 1 it grows: the same quantity as the analysis's
    ``drift_rate`` and simulated growth per return map, for a whole rally's series.

    Returns NaN with fewer than three usable entries.
    """
    x = np.abs(np.asarray(values, dtype=float))
    k = np.flatnonzero(np.isfinite(x) & (x > 0))
    if k.size < 3:
        return math.nan
    slope = np.polyfit(k.astype(float), np.log(x[k]), 1)[0]
    return float(math.exp(slope * per_return))
