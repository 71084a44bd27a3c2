r"""The attention-space data of one flight (paper §III–IV): the one assembly of eqs. (3)–(4),
(9) and (17)–(20), compiled once and called by the method, the public problems API, the
plots, stability and the exact reading alike.

Attention space
---------------
A flight's attention weights ``w`` are the free entries of ``q`` (eq. 9): the position
weights ``q_p[t]`` of the last ``k`` steps ``t = N-k+1..N`` and, for eq. (24), ``q_v[N]``
last. ``C`` holds the matching rows of the lifted input response ``B_bar`` (eq. 4): the
position rows ``b_p[t]^T`` and the terminal velocity row ``b_v[N]^T``. With ``P = C C^T``
and ``z`` the zero-input tracking errors of those rows (eq. 9: ``z = x_d - A_bar x[1]``),
the lower layer's residuals are ``e = r (rI + PW)^{-1} z`` and the collision error of eq.
(11) is ``E = e_N`` (:mod:`.kernel`).

Closed forms (no matrix powers): with ``A = e^{A'}`` (eq. 1) and ``B = [1, 0]^T``,
``A^j B = [e^{-jδ}, g_j]`` with ``g_j = (1 - e^{-jδ})/δ`` (:func:`bimanual.model.lq.decay_drift`).

Coordination (eqs. 17–20, reading note 4 for the centering fraction ``c``)
--------------------------------------------------------------------------
.. math:: v_d = \frac{c\,x_{pL}[N] - e_1^\top\xi_p[N]}{N} - e_1^\top\xi_v[N],\quad
          v_o = e_v^\top A_R^{N-1} x_R[1],\quad
          γ_L = \frac{r_L}{b_{pL}[N]^\top b_{pL}[N]},\quad
          γ_R = \frac{r_R}{b_{vR}[N]^\top b_{vR}[N]}

and the opposing paddle's predicted miss ``z_pL(μ) = α + βμ`` after a hit with velocity
``μ v_d + (1-μ) v_o`` (eq. 19), which is ``(1-μ)(κ_1 + Nκ_2)`` of eq. (20) when ``c = 1``.
The coordination vector of a task is ``[γ_L, γ_R, α, β, ε_c, estimate]`` (and, under the
exact reading, its table; :mod:`.exact`).

Coupled actuators (docs/coupling.md): :func:`assemble_coupled` builds the same data for the
joint plan of both paddles' inputs (:mod:`bimanual.model.lq`, coupled section): ``P = C M C^T``
of the joint rows, the coordination vector with the coupled ``γ_L``, ``γ_R`` and, when the
opposing paddle's predicted position depends on the plan, the probe of that dependence
(:func:`.objective.objective_plan`).

Two kernel kinds hold ``P`` (:data:`._codes.DENSE`: the ``m x m`` matrix;
:data:`._codes.RICCATI`: the ``(2, N+1)`` data of the ``O(N)`` recursion of
:mod:`bimanual.model.lq`, ``A``, ``N``, ``k``, the velocity row flag and ``diag P``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._codes import COORD_SIZE, EXACT_TABLE, PLAN_BLOCK, PLAN_HEAD, PLAN_STEPS
from .._jit import jit as _jit
from ..config import coupling_columns, opposing_columns, task_columns
from ..model import lq as _lq

__all__ = ["AttentionSpace", "attention_space", "coordination_scalars", "assemble",
           "column_space", "attention_rows", "coupled_gamma_left", "assemble_coupled",
           "coupled_space", "target_coordination", "assemble_plan", "plan_size", "PlanSpace",
           "plan_space"]


@_jit
def coordination_scalars(n, damping, penalty, v1, p1, y1, vy, opp_damping, opp_penalty,
                         opp_position, centering):
    """Eqs. (17)–(20) for one flight: ``(v_d, v_o, γ_L, γ_R, κ_1, κ_2, α, β)``."""
    return target_coordination(n, n, damping, penalty, v1, p1, y1, vy, opp_damping,
                               opp_penalty, opp_position, centering)


@_jit
def target_coordination(n, hit, damping, penalty, v1, p1, y1, vy, opp_damping, opp_penalty,
                        opp_position, centering):
    """Eqs. (17)–(20) for a ball that the plan from ``x[1] = (v1, p1)`` hits at plan step
    ``hit``, on the ``N``-step flight that started at ``y1`` with velocity ``vy`` (its
    collision is that flight's step ``N``; the next flight is ``N`` steps too):
    ``(v_d, v_o, γ_L, γ_R, κ_1, κ_2, α, β)`` with ``v_o`` the zero-input velocity and
    ``γ_R = r_R / b_vR[hit]^T b_vR[hit]`` at the plan's step ``hit``
    (:func:`coordination_scalars` is the paper's ``hit = N``)."""
    y_n = y1 + (n - 1) * vy  # e_1^T ξ_p[N]
    v_o = _lq.free_response(damping, v1, p1, hit - 1)[0]  # eq. (19): e_v^T A^{hit-1} x_R[1]
    v_d = (centering * opp_position - y_n) / n - vy  # eq. (18) with centering
    k_pl = _lq.row_norms(opp_damping, n)[0]  # b_pL[N]^T b_pL[N]
    k_vr = _lq.row_norms(damping, hit)[1]  # b_vR[hit]^T b_vR[hit]
    kappa1 = y_n - opp_position  # eq. (20)
    kappa2 = vy + v_o
    alpha = kappa1 + n * kappa2
    beta = centering * opp_position - y_n - n * vy - n * v_o
    return v_d, v_o, opp_penalty / k_pl, penalty / k_vr, kappa1, kappa2, alpha, beta


@_jit
def position_errors(n, hit, k, damping, v1, p1, y1, vy, z, first):
    """The zero-input errors of one target's position rows (eqs. 3, 9) into
    ``z[first:first+k]``: ``z_p[t] = e_1^T ξ_p[t] - e_p^T A^{t-1} x[1]`` at the plan steps
    ``t = hit-k+1..hit``, the ball at its flight's step ``t + N - hit`` (it started that
    flight at ``y1`` with velocity ``vy``; one flight: ``hit = N``)."""
    for a in range(k):
        t = hit - k + 1 + a
        z[first + a] = y1 + (t + n - hit - 1) * vy - _lq.free_response(damping, v1, p1,
                                                                        t - 1)[1]


@_jit
def gram(rows, p, n):
    """``P = C C^T`` of the ``m`` rows of ``rows`` (m, N-1), into ``p`` (m, m)."""
    m = p.shape[0]
    for a in range(m):
        for c in range(a + 1):
            s = 0.0
            for j in range(n - 1):
                s += rows[a, j] * rows[c, j]
            p[a, c] = s
            p[c, a] = s


@_jit
def assemble(n, k, has, tc, oc, rows, p, z, lo, hi, coord):
    """Attention-space data of one task (task columns ``tc`` in the order of
    :data:`._codes.TASK_COLUMNS`, opposing columns ``oc``): ``rows`` ``C``
    (eq. 4), ``P = C C^T``, the zero-input errors ``z`` (eqs. 3, 9), the bounds ``lo``,
    ``hi`` of every weight and, with coordination, the coordination vector ``coord``. For a
    :data:`._codes.RICCATI` task (``p`` of shape (2, N+1)) ``p`` receives that kind's data and
    ``rows`` is not used: ``O(N)`` work and memory."""
    m = z.shape[0]
    d, r, umax, v1, p1, y1, vy = tc[0], tc[1], tc[3], tc[4], tc[5], tc[6], tc[7]
    dense = p.shape[0] == m and p.shape[1] == m
    position_errors(n, n, k, d, v1, p1, y1, vy, z, 0)
    for a in range(m):
        lo[a] = 0.0
        hi[a] = umax
    if dense:
        _lq.attention_rows(n, k, d, has, rows)
        gram(rows, p, n)
    else:
        ad, bd = _lq.decay_drift(d, 1)  # A = [[a, 0], [b, 1]] (eq. 1)
        p[0, 0], p[0, 1], p[0, 2], p[0, 3] = ad, bd, float(n), float(k)
        p[0, 4] = 1.0 if has else 0.0
        _lq.gram_diagonal(d, n, k, has, p[1])
    for a in range(coord.shape[0]):
        coord[a] = 0.0
    if has:
        v_d, v_o, gl, gr, _k1, _k2, al, be = coordination_scalars(
            n, d, r, v1, p1, y1, vy, oc[0], oc[1], oc[2], oc[4])
        z[k] = v_d - v_o
        coord[0], coord[1], coord[2], coord[3], coord[4], coord[5] = gl, gr, al, be, oc[3], oc[5]
        for a in range(min(oc.shape[0] - COORD_SIZE, coord.shape[0] - EXACT_TABLE)):
            coord[EXACT_TABLE + a] = oc[COORD_SIZE + a]  # the exact reading's table


@_jit
def plan_size(k, has, balls):
    """``m``, the weights of the plan of :func:`assemble_plan` for ``balls`` (B, 4)."""
    m = 0
    for j in range(balls.shape[0]):
        hit = int(balls[j, 0])
        m += (0 if hit <= 2 else min(k, hit - 1)) + (1 if has else 0)
    return m


@_jit
def assemble_plan(n, k, has, tc, oc, balls, capacity, rows, p, z, lo, hi, coord, lay):
    """Attention-space data of a plan with several targets (juggling, docs/juggling.md): the
    receiving paddle (task columns ``tc``, whose ball columns are not used) plans ``N-1``
    inputs from ``x[1]`` for the balls ``balls[j] = [hit, y1, vy, x_pL]`` (sorted by ``hit``,
    the plan step ``2..N`` of ball ``j``'s collision; ``y1``, ``vy`` the start and velocity
    of the flight that ends there; ``x_pL`` the opposing paddle's predicted position then).
    Ball ``j`` has the position rows of its last ``k_j = min(k, hit-1)`` steps (none for
    ``hit = 2``: no input reaches ``x_p[2]``, its error is what the plan starts from) and,
    with coordination, its velocity row ``b_v[hit]^T`` (the one-flight layout, ball after
    ball): ``rows`` ``C``, ``P = C C^T`` (dense, (m, m), :func:`plan_size`), ``z``, the
    bounds, the coordination vector of each ball in ``coord[j*COORD_SIZE:]`` (its own
    ``γ_R``, ``α``, ``β``: :func:`target_coordination`) and the layout ``lay``
    (:data:`._codes.PLAN_HEAD`; ``capacity``: the per-step bound ``Σ_k q_k[t] <= Q_max`` of
    every weight at one step, ``inf`` for none)."""
    d, r, umax, v1, p1 = tc[0], tc[1], tc[3], tc[4], tc[5]
    for a in range(lay.shape[0]):
        lay[a] = 0.0
    for a in range(coord.shape[0]):
        coord[a] = 0.0
    off = 0
    for j in range(balls.shape[0]):
        hit = int(balls[j, 0])
        kj = 0 if hit <= 2 else min(k, hit - 1)
        y1, vy = balls[j, 1], balls[j, 2]
        position_errors(n, hit, kj, d, v1, p1, y1, vy, z, off)
        _lq.target_rows(n, hit, kj, d, has, rows, off)
        base = PLAN_HEAD + PLAN_BLOCK * j
        lay[base], lay[base + 1] = off, kj
        lay[base + 2] = off + kj if has else -1.0
        lay[base + 3] = off + kj - 1 if kj > 0 else -1.0
        for a in range(kj):
            lay[PLAN_STEPS + off + a] = hit - kj + 1 + a
        if has:
            v_d, v_o, gl, gr, _k1, _k2, al, be = target_coordination(
                n, hit, d, r, v1, p1, y1, vy, oc[0], oc[1], balls[j, 3], oc[4])
            z[off + kj] = v_d - v_o
            c0 = j * COORD_SIZE
            coord[c0], coord[c0 + 1], coord[c0 + 2], coord[c0 + 3] = gl, gr, al, be
            coord[c0 + 4], coord[c0 + 5] = oc[3], oc[5]
            lay[PLAN_STEPS + off + kj] = hit
        off += kj + (1 if has else 0)
    for a in range(off):
        lo[a] = 0.0
        hi[a] = umax
    gram(rows, p, n)
    lay[0], lay[1], lay[2], lay[3] = 1.0, balls.shape[0], capacity, off


@dataclass(frozen=True)
class AttentionSpace:
    r"""The attention-space data of one flight (module docstring), for Python callers.

    Attributes
    ----------
    rows : (m, N-1) ndarray
        ``C``: the weighted rows of ``B_bar`` (eq. 4).
    p : (m, m) ndarray
        ``P = C C^T``.
    z : (m,) ndarray
        Zero-input errors (m; the velocity row's in m/step).
    i_err : int
        Index of the position row at ``t = N`` (``E = e_N``, eq. 11).
    coord : (6,) ndarray
        ``[γ_L, γ_R, α, β, ε_c, estimate]`` (zeros without coordination).
    steps : (k,) ndarray
        Paper steps ``t`` of the position rows.
    control_penalty, margin : float
        ``r`` and ``ε``.
    """

    rows: np.ndarray
    p: np.ndarray
    z: np.ndarray
    i_err: int
    coord: np.ndarray
    steps: np.ndarray
    control_penalty: float
    margin: float


def _columns(task, coordination, free_dims: int | None):
    """``(N, k, has, m, tc, oc)`` of a task (and its coordination) for :func:`assemble`: the
    last ``free_dims`` steps free (default: the task's own), ``m = k + has`` weights."""
    k = int(task.free_dims if free_dims is None else free_dims)
    has = coordination is not None
    oc = opposing_columns(coordination)[0] if has else np.zeros(COORD_SIZE)
    return int(task.horizon), k, has, k + int(has), task_columns(task)[0], oc


def attention_space(task, coordination=None, free_dims: int | None = None) -> AttentionSpace:
    """:func:`assemble` for a :class:`~bimanual.config.TrackingTask` (and its
    :class:`~bimanual.config.Coordination`): dense data of the last ``free_dims`` steps
    (default: the task's own free steps)."""
    n, k, has, m, tc, oc = _columns(task, coordination, free_dims)
    rows, p, z = np.empty((m, n - 1)), np.empty((m, m)), np.empty(m)
    lo, hi, coord = np.empty(m), np.empty(m), np.empty(COORD_SIZE)
    assemble(n, k, has, tc, oc, rows, p, z, lo, hi, coord)
    return AttentionSpace(rows, p, z, k - 1, coord, np.arange(n - k + 1, n + 1),
                          float(task.control_penalty), float(task.margin))


def column_space(n: int, k: int, tc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(P, z)`` of :func:`assemble` for one tracking task given as columns (``tc`` in the
    order of :data:`._codes.TASK_COLUMNS`, dense data)."""
    rows, p, z = np.empty((k, n - 1)), np.empty((k, k)), np.empty(k)
    lo, hi, coord = np.empty(k), np.empty(k), np.empty(COORD_SIZE)
    assemble(n, k, False, np.ascontiguousarray(tc, dtype=float), np.zeros(COORD_SIZE), rows, p,
             z, lo, hi, coord)
    return p, z


def attention_rows(n: int, k: int, damping: float, velocity_row: bool = False) -> np.ndarray:
    """``C`` (m, N-1): the rows of eq. (4) of the last ``k`` steps (and ``b_v[N]^T``), from the
    compiled closed forms of :func:`bimanual.model.lq.attention_rows`."""
    rows = np.empty((k + int(velocity_row), n - 1))
    _lq.attention_rows(int(n), int(k), float(damping), bool(velocity_row), rows)
    return rows


@dataclass(frozen=True)
class PlanSpace:
    r"""The attention-space data of a plan with several targets (:func:`assemble_plan`), for
    Python callers (the tests and the references).

    Attributes
    ----------
    rows, p, z : ndarray
        ``C`` (m, N-1), ``P = C C^T`` and the zero-input errors.
    coord : (B * 6,) ndarray
        Each ball's coordination vector (zeros without coordination).
    layout : ndarray
        The layout vector (:data:`bimanual._codes.PLAN_HEAD`).
    blocks : tuple of dict
        Per ball: ``offset``, ``k`` (position weights), ``steps`` (their plan steps),
        ``velocity`` (index of ``q_v`` at its hit, or -1) and ``error`` (index of its
        ``E = e[error]``, -1 when no input can move it).
    control_penalty, margin, capacity : float
        ``r``, ``ε`` and the per-step capacity (``inf``: none).
    """

    rows: np.ndarray
    p: np.ndarray
    z: np.ndarray
    coord: np.ndarray
    layout: np.ndarray
    blocks: tuple
    control_penalty: float
    margin: float
    capacity: float


def plan_space(task, balls, coordination=None, capacity: float | None = None) -> PlanSpace:
    """:func:`assemble_plan` for the paddle of a :class:`~bimanual.config.TrackingTask` (its
    ball fields are not used) and ``balls``, rows ``[hit, y1, vy, x_pL]`` sorted by ``hit``
    (``x_pL`` is used with ``coordination``, a :class:`~bimanual.config.Coordination` whose
    ``position`` is not used)."""
    n, k, has, _m, tc, oc = _columns(task, coordination, None)
    b = np.ascontiguousarray(balls, dtype=float).reshape(-1, 4)
    m = int(plan_size(k, has, b))
    rows, p, z = np.empty((m, n - 1)), np.empty((m, m)), np.empty(m)
    lo, hi = np.empty(m), np.empty(m)
    coord, lay = np.empty(COORD_SIZE * b.shape[0]), np.empty(PLAN_STEPS + m)
    cap = np.inf if capacity is None else float(capacity)
    assemble_plan(n, k, has, tc, oc, b, cap, rows, p, z, lo, hi, coord, lay)
    blocks = []
    for j in range(b.shape[0]):
        base = PLAN_HEAD + PLAN_BLOCK * j
        off, kj = int(lay[base]), int(lay[base + 1])
        blocks.append({"offset": off, "k": kj,
                       "steps": lay[PLAN_STEPS + off:PLAN_STEPS + off + kj].astype(int),
                       "velocity": int(lay[base + 2]), "error": int(lay[base + 3])})
    return PlanSpace(rows, p, z, coord, lay, tuple(blocks), float(task.control_penalty),
                     float(task.margin), cap)


# ---------------------------------------------------------------- coupled actuators


@_jit
def coupled_gamma_left(n, damping, penalty, opp_damping, opp_penalty, kappa, active):
    """``γ_L = r_L / P'_NN`` of eq. (20) for the opposing paddle's own coupled plan of the
    next flight (it receives, this paddle is idle): ``P'_NN = |b_pL[N]|^2`` when the idle
    paddle is passive (the paper's ``k_pL``); when it is active (held at ``t = N``) the row
    ``[b_pL[N], κ b_pL[N]]`` projected off the held row ``[κ b_pR[N], b_pR[N]]`` in the
    metric ``diag(I, r_L/r_R)`` (docs/coupling.md)."""
    ll = 0.0
    lr = 0.0
    rr = 0.0
    for j in range(n - 1):
        gl = _lq.decay_drift(opp_damping, j)[1]
        gr = _lq.decay_drift(damping, j)[1]
        ll += gl * gl
        lr += gl * gr
        rr += gr * gr
    pnn = ll
    if active:
        sg = opp_penalty / penalty  # r_L / r_R: the metric of the next flight's idle input
        cdc = ll * (1.0 + kappa * kappa * sg)
        cdg = kappa * lr * (1.0 + sg)
        gdg = rr * (kappa * kappa + sg)
        pnn = cdc - cdg * cdg / gdg if gdg > 0.0 else cdc
    return opp_penalty / pnn if pnn > 0.0 else np.inf


@_jit
def assemble_coupled(n, k, has, tc, oc, cc, rows, joint, mj, g, p, z, lo, hi, coord):
    """:func:`assemble` for the joint plan of both paddles' inputs (coupling columns ``cc``
    in the order of :data:`._codes.COUPLING_COLUMNS`; dense data only): the paper's data
    first, then the joint rows ``joint`` (m, 2(N-1)), ``M c_a`` into ``mj``, the idle row
    ``g`` (2(N-1),), ``P = C M C^T``, and, with coordination, ``γ_R = r_R/P_vv`` (the
    one-dimensional form of eq. 19 on the joint velocity row), the coupled ``γ_L``
    (:func:`coupled_gamma_left`) and the probe: with a passive idle paddle and centering
    ``c < 1`` the opposing paddle's predicted miss gains ``(c - 1) g^T U`` (its drag by the
    plan), ``Σ_a a_a w_a e_a`` with ``a = (c - 1) C M g / r_R`` (``coord[COORD_SIZE] = 1``,
    ``a`` from ``coord[EXACT_TABLE]``; docs/coupling.md)."""
    kappa, active, d_l, r_l = cc[0], cc[1] > 0.0, cc[2], cc[3]
    # the opposing paddle is the idle one: its damping, penalty and coasting x_pL[N] (the
    # joint plan's prediction without its drag) from the coupling columns
    opp = np.empty(COORD_SIZE)
    for a in range(COORD_SIZE):
        opp[a] = oc[a] if has else 0.0
    opp[0], opp[1] = d_l, r_l
    opp[2] = _lq.free_response(d_l, cc[4], cc[5], n - 1)[1]
    assemble(n, k, has, tc, opp, rows, p, z, lo, hi, coord)
    r = tc[1]
    m = z.shape[0]
    centering = oc[4] if has else 1.0
    _lq.idle_row(n, d_l, kappa, g)
    _lq.joint_rows(n, k, kappa, centering, d_l, has, rows, joint)
    _lq.joint_gram(joint, active, r / r_l, g, mj, p)
    if not has:
        return
    pvv = p[k, k]
    coord[1] = r / pvv if pvv > 0.0 else np.inf  # γ_R of eq. (19) on the joint velocity row
    coord[0] = coupled_gamma_left(n, tc[0], r, d_l, r_l, kappa, active)
    if (not active) and centering != 1.0 and kappa != 0.0:
        coord[COORD_SIZE] = 1.0
        for a in range(m):
            s = 0.0
            for c in range(g.shape[0]):
                s += mj[a, c] * g[c]
            coord[EXACT_TABLE + a] = (centering - 1.0) * s / r


def coupled_space(task, coupling, coordination=None, free_dims: int | None = None):
    """:func:`assemble_coupled` for a :class:`~bimanual.config.TrackingTask`, its
    :class:`~bimanual.config.Coupling` (and :class:`~bimanual.config.Coordination`), for
    Python callers: ``(space, joint, g, coord)`` with ``space`` an :class:`AttentionSpace`
    holding the coupled ``P`` and ``z`` (its ``rows`` are the receiving paddle's own),
    ``joint`` the joint rows (m, 2(N-1)), ``g`` the idle row and ``coord`` the full
    coordination vector (with the probe)."""
    n, k, has, m, tc, oc = _columns(task, coordination, free_dims)
    cc = coupling_columns(coupling)[0]
    rows, joint, mj = np.empty((m, n - 1)), np.empty((m, 2 * (n - 1))), np.empty((m, 2 * (n - 1)))
    g, p, z = np.empty(2 * (n - 1)), np.empty((m, m)), np.empty(m)
    lo, hi, coord = np.empty(m), np.empty(m), np.zeros(EXACT_TABLE + m)
    assemble_coupled(n, k, has, tc, oc, cc, rows, joint, mj, g, p, z, lo, hi, coord)
    space = AttentionSpace(rows, p, z, k - 1, coord[:COORD_SIZE].copy(),
                           np.arange(n - k + 1, n + 1), float(task.control_penalty),
                           float(task.margin))
    return space, joint, g, coord
