r"""Independent references for coupled actuators (docs/coupling.md): the joint plan of both
paddles' inputs written out from the coupled dynamics, for cross-checking
:mod:`bimanual.attention` (``tests/test_coupling.py``).

Nothing of the library's attention layer is used: the two paddles' lifted responses come from
:class:`bimanual.model.dynamics.PaddleModel`, the coupled dynamics are written as

.. math:: x_R = \bar A_R x_R[1] + \bar B_R (u_R + κ u_L),\qquad
          x_L = \bar A_L x_L[1] + \bar B_L (u_L + κ u_R),

the joint LQ of a flight is solved through its own KKT system (the idle paddle's constraint:
``u_L = 0`` when passive, ``x_pL[N]`` at its coasting value when active), and the constants of
the estimate (20) are read off one-dimensional solves of that LQ (``γ_R`` from attention on
the velocity row alone, ``γ_L`` from the opposing paddle's next flight with attention on
``x_pL[2N]`` alone), not from closed forms. The opposing paddle's predicted miss is

.. math:: t = (c - 1)\,x_{pL}[N](U) - N (1 - μ)(v_d - v_o),\qquad μ = \frac{q_v}{γ_R + q_v},

with ``x_pL[N](U)`` the idle paddle's position at the collision under the plan (eq. 19 read
with the joint plan's prediction). Two solvers:

* :func:`coupled_ipopt_solve` — CasADi + IPOPT (exact Hessian), the LQ as a linear-solve node,
  the clamped estimate with a slack, multi-start; the best feasible point.
* :func:`joint_lq_qp` — CVXPY: the joint LQ for given attention weights as a QP over both
  paddles' states and inputs with the dynamics as equality constraints.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..config import Coordination, Coupling, TrackingTask
from ..model.dynamics import POSITION, VELOCITY, PaddleModel
from ._ipopt import FEAS_TOL, casadi, nlp_solver

__all__ = ["CoupledReference", "coupled_ipopt_solve", "joint_lq_qp", "random_coupled_task",
           "FEAS_TOL"]


def random_coupled_task(rng: np.random.Generator) -> TrackingTask:
    """A random receiving paddle's task of the shipped kind for the coupled cross-checks
    (``tests/test_coupling.py``, ``benchmarks/coupling_crosscheck.py``): ``N = 10``, four
    free steps, margin 0.03 m, attention bound 1e4; damping U(1, 7) 1/step, paddle and ball
    positions U(-1, 1) m, velocities U(-0.3, 0.3) and U(-0.1, 0.1) m/step."""
    return TrackingTask(horizon=10, damping=float(rng.uniform(1, 7)), margin=0.03,
                        paddle_position=float(rng.uniform(-1, 1)),
                        paddle_velocity=float(rng.uniform(-0.3, 0.3)),
                        ball_position=float(rng.uniform(-1, 1)),
                        ball_velocity=float(rng.uniform(-0.1, 0.1)), attention_dims=4,
                        max_attention=1e4)


class CoupledReference:
    """The coupled attention problem of one flight in the reference's own variables."""

    def __init__(self, task: TrackingTask, coupling: Coupling,
                 coordination: Coordination | None = None) -> None:
        n = int(task.horizon)
        self.n, self.n1, self.k = n, n - 1, task.free_dims
        self.kappa = float(coupling.strength)
        self.active = coupling.idle == "active"
        self.r_r, self.r_l = float(task.control_penalty), float(coupling.control_penalty)
        self.eps = float(task.margin)
        self.upper = math.inf if task.max_attention is None else float(task.max_attention)
        a_r, b_r = PaddleModel(float(task.damping), n).lifted()
        a_l, b_l = PaddleModel(float(coupling.damping), n).lifted()
        x_r = np.array([task.paddle_velocity, task.paddle_position], dtype=float)
        x_l = np.array([coupling.velocity, coupling.position], dtype=float)
        kap = self.kappa
        # the coupled dynamics over the joint input U = (u_R, u_L)
        self.free_r, self.free_l = a_r @ x_r, a_l @ x_l  # zero-input states, stacked
        self.b_r = np.hstack([b_r, kap * b_r])  # x_R = free_r + b_r U
        self.b_l = np.hstack([kap * b_l, b_l])  # x_L = free_l + b_l U
        self.ball = float(task.ball_position) + np.arange(n) * float(task.ball_velocity)
        self.y_n = float(self.ball[-1])
        i_p, i_v = 2 * (n - 2) + POSITION, 2 * (n - 2) + VELOCITY  # rows of x[N]
        self.i_p, self.i_v = i_p, i_v
        self.penalty = np.concatenate([np.full(self.n1, self.r_r), np.full(self.n1, self.r_l)])
        if self.active:  # the idle paddle's x_pL[N] stays at its coasting value
            self.fixed = self.b_l[i_p][None, :]
        else:  # u_L = 0
            self.fixed = np.hstack([np.zeros((self.n1, self.n1)), np.eye(self.n1)])
        rows, targets = [], []
        for t in range(n - self.k + 1, n + 1):  # position rows of the free steps
            rows.append(self.b_r[2 * (t - 2) + POSITION])
            targets.append(self.ball[t - 1] - self.free_r[2 * (t - 2) + POSITION])
        self.coord = coordination
        if coordination is not None:
            c = float(coordination.centering)
            vy = float(task.ball_velocity)
            # x_vR[N] - v_d(x_pL[N]) with v_d = (c x_pL[N] - y_N)/N - v_y (eq. 18, the joint
            # plan's x_pL[N])
            rows.append(self.b_r[i_v] - (c / n) * self.b_l[i_p])
            targets.append((c * self.free_l[i_p] - self.y_n) / n - vy - self.free_r[i_v])
            self.x0 = float(self.free_l[i_p])  # the idle paddle's coasting x_pL[N]
            self.z_v = (c * self.x0 - self.y_n) / n - vy - float(self.free_r[i_v])
            self.gamma_r = self._one_d_gamma(np.array(rows[-1]))
            self.gamma_l = self._next_gamma(task, coupling, coordination)
        self.rows = np.array(rows, dtype=float)
        self.targets = np.array(targets, dtype=float)
        self.m = self.rows.shape[0]

    # ------------------------------------------------------------ the joint LQ
    @staticmethod
    def _kkt_solve(rows, targets, w, penalty, fixed) -> np.ndarray:
        """``argmin Σ w_a (rows_a U - targets_a)^2 + U^T diag(penalty) U`` s.t. ``fixed U = 0``."""
        h = np.diag(penalty) + rows.T @ (w[:, None] * rows)
        nf = fixed.shape[0]
        kkt = np.block([[h, fixed.T], [fixed, np.zeros((nf, nf))]])
        rhs = np.concatenate([rows.T @ (w * targets), np.zeros(nf)])
        return np.linalg.solve(kkt, rhs)[: rows.shape[1]]

    def plan(self, w: np.ndarray) -> np.ndarray:
        """The joint input ``U = (u_R, u_L)`` for the weights ``w``."""
        return self._kkt_solve(self.rows, self.targets, np.asarray(w, dtype=float),
                               self.penalty, self.fixed)

    def error(self, w: np.ndarray) -> float:
        """``E = y_N - x_pR[N]`` (m) under the plan."""
        u = self.plan(w)
        return float(self.y_n - self.free_r[self.i_p] - self.b_r[self.i_p] @ u)

    def _one_d_gamma(self, row: np.ndarray) -> float:
        """``γ`` of the one-dimensional form ``e = z γ/(γ + q)`` of the joint LQ with
        attention ``q = 1`` on ``row`` alone (target 1)."""
        u = self._kkt_solve(row[None, :], np.ones(1), np.ones(1), self.penalty, self.fixed)
        e = 1.0 - float(row @ u)
        return e / (1.0 - e)

    def _next_gamma(self, task, coupling, coordination) -> float:
        """``γ_L``: the opposing paddle's next flight (it receives, the present receiver is
        idle and, if active, held at its coasting ``x_pR[2N]``), with attention on
        ``x_pL[2N]`` alone."""
        n = self.n
        _, b_l = PaddleModel(float(coordination.damping), n).lifted()
        _, b_r = PaddleModel(float(task.damping), n).lifted()
        kap = self.kappa
        # joint input (u_L, u_R) of the next flight
        row = np.concatenate([b_l[self.i_p], kap * b_l[self.i_p]])
        pen = np.concatenate([np.full(self.n1, float(coordination.control_penalty)),
                              np.full(self.n1, self.r_r)])
        if self.active:
            fixed = np.concatenate([kap * b_r[self.i_p], b_r[self.i_p]])[None, :]
        else:
            fixed = np.hstack([np.zeros((self.n1, self.n1)), np.eye(self.n1)])
        u = self._kkt_solve(row[None, :], np.ones(1), np.ones(1), pen, fixed)
        e = 1.0 - float(row @ u)
        return e / (1.0 - e)

    # ------------------------------------------------------------ the objective
    def miss(self, w: np.ndarray) -> float:
        """The opposing paddle's predicted miss ``t`` (module docstring), m."""
        c = float(self.coord.centering)
        u = self.plan(w)
        x_pl = float(self.free_l[self.i_p] + self.b_l[self.i_p] @ u)
        qv = float(w[-1])
        mu = qv / (self.gamma_r + qv)
        return (c - 1.0) * x_pl - self.n * (1.0 - mu) * self.z_v

    def qhat(self, w: np.ndarray) -> float:
        """``\\hat q_{pL}`` of eq. (20) with the plan's miss (clamped, or signed)."""
        raw = self.gamma_l * (abs(self.miss(w)) / float(self.coord.margin) - 1.0)
        return raw if self.coord.estimate == "signed" else max(0.0, raw)

    def objective(self, w: np.ndarray) -> float:
        w = np.asarray(w, dtype=float)
        return float(w @ w) + (self.qhat(w) ** 2 if self.coord is not None else 0.0)

    def feasible(self, w: np.ndarray) -> bool:
        w = np.asarray(w, dtype=float)
        if not np.all(np.isfinite(w)) or np.any(w < 0) or np.any(w > self.upper):
            return False
        return abs(self.error(w)) <= self.eps * (1 + FEAS_TOL)

    def scale(self) -> float:
        """The one-dimensional attention scale of ``q_p[N]`` (its ``γ``)."""
        return self._one_d_gamma(self.rows[self.k - 1])

    def starts(self, n_random: int, seed: int) -> list[np.ndarray]:
        """Starting points: the closed form of ``q_p[N]`` alone, a uniform one and random
        log-normal ones, each with ``q_v[N]`` at 0 and at ``γ_R`` under coordination."""
        sc = self.scale()
        z_n = self.y_n - float(self.free_r[self.i_p])
        one = max(abs(z_n) / self.eps - 1.0, 1e-3) * sc
        base = [np.eye(self.m)[self.k - 1] * one, np.full(self.m, max(one, sc))]
        rng = np.random.default_rng(seed)
        base += [max(one, sc) * rng.lognormal(0.0, 1.5, self.m) for _ in range(n_random)]
        out = []
        for b in base:
            b = np.minimum(b, 0.999 * self.upper)
            if self.coord is None:
                out.append(b)
                continue
            for qv in (0.0, self.gamma_r):
                t = b.copy()
                t[-1] = min(qv, 0.999 * self.upper)
                out.append(t)
        return out


def coupled_ipopt_solve(task: TrackingTask, coupling: Coupling,
                        coordination: Coordination | None = None, *, n_random: int = 4,
                        seed: int = 0) -> dict[str, Any]:
    """Multi-start IPOPT for the coupled tracking (eq. 10) or full (eq. 24) problem, the
    joint LQ solved inside the NLP (module docstring). Returns ``dict(status, objective, w,
    E, runs, feasible_runs)``; ``status`` is ``"optimal"`` when a run is feasible."""
    ca = casadi()

    ref = CoupledReference(task, coupling, coordination)
    m, n1 = ref.m, 2 * ref.n1
    sc = ref.scale()
    y = ca.MX.sym("y", m)
    w = sc * y
    h = ca.DM(np.diag(ref.penalty)) + ca.mtimes(ca.DM(ref.rows.T),
                                                ca.mtimes(ca.diag(w), ca.DM(ref.rows)))
    nf = ref.fixed.shape[0]
    kkt = ca.vertcat(ca.horzcat(h, ca.DM(ref.fixed.T)),
                     ca.horzcat(ca.DM(ref.fixed), ca.DM.zeros(nf, nf)))
    rhs = ca.vertcat(ca.mtimes(ca.DM(ref.rows.T), w * ca.DM(ref.targets)), ca.DM.zeros(nf))
    u = ca.solve(kkt, rhs)[:n1]
    err = ref.y_n - float(ref.free_r[ref.i_p]) - ca.dot(ca.DM(ref.b_r[ref.i_p]), u)
    f = ca.dot(y, y)
    g = [err]
    lbg, ubg = [-ref.eps], [ref.eps]
    x = y
    signed = coordination is not None and coordination.estimate == "signed"
    if coordination is not None:
        c, ec = float(coordination.centering), float(coordination.margin)
        x_pl = float(ref.free_l[ref.i_p]) + ca.dot(ca.DM(ref.b_l[ref.i_p]), u)
        mu = w[m - 1] / (ref.gamma_r + w[m - 1])
        t = (c - 1.0) * x_pl - ref.n * (1.0 - mu) * ref.z_v
        if signed:  # |t| on the side sigma (a parameter): sigma t >= 0
            sig = ca.MX.sym("sigma")
            raw = ref.gamma_l * (sig * t / ec - 1.0) / sc
            f = f + raw * raw
            g.append(sig * t)
            lbg.append(0.0)
            ubg.append(math.inf)
        else:  # max(0, .) with a slack s >= 0, s >= gamma_L(+-t/ec - 1)
            s = ca.MX.sym("s")
            x = ca.vertcat(y, s)
            f = f + s * s
            g += [s - ref.gamma_l * (t / ec - 1.0) / sc, s - ref.gamma_l * (-t / ec - 1.0) / sc]
            lbg += [0.0, 0.0]
            ubg += [math.inf, math.inf]
    nlp = {"x": x, "f": f, "g": ca.vertcat(*g)}
    if signed:
        nlp["p"] = sig
    solver = nlp_solver("coupled_ref", nlp, 2000)
    ub = ref.upper / sc if math.isfinite(ref.upper) else math.inf
    lbx = [0.0] * m + ([] if signed or coordination is None else [0.0])
    ubx = [ub] * m + ([] if signed or coordination is None else [math.inf])
    points = []
    for w0 in ref.starts(n_random, seed):
        x0 = list(w0 / sc)
        if coordination is not None and not signed:
            x0.append(ref.qhat(w0) / sc)
        for side in ((1.0, -1.0) if signed else (None,)):
            kw = {"p": side} if signed else {}
            try:
                sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, **kw)
            except RuntimeError:
                continue
            points.append(np.asarray(sol["x"], dtype=float).ravel()[:m] * sc)
    feas = [np.clip(p, 0.0, ref.upper) for p in points]
    feas = [p for p in feas if ref.feasible(p)]
    out: dict[str, Any] = {"runs": len(points), "feasible_runs": len(feas)}
    if not feas:
        out.update(status="infeasible", objective=math.nan, w=None, E=math.nan)
        return out
    best = min(feas, key=ref.objective)
    out.update(status="optimal", objective=ref.objective(best), w=best, E=ref.error(best))
    return out


def joint_lq_qp(task: TrackingTask, coupling: Coupling, w: np.ndarray,
                coordination: Coordination | None = None) -> dict[str, np.ndarray]:
    """The joint LQ of one flight for the weights ``w`` as a QP in CVXPY over both paddles'
    states and inputs, the coupled dynamics (module docstring) as equality constraints:
    ``dict(u_r, u_l, x_r, x_l)`` (inputs ``(N-1,)``, states ``(N, 2)`` from ``t = 1``)."""
    import cvxpy as cp

    n = int(task.horizon)
    a_r, b_r = PaddleModel(float(task.damping), n).a, PaddleModel(float(task.damping), n).b
    a_l, b_l = PaddleModel(float(coupling.damping), n).a, PaddleModel(float(coupling.damping),
                                                                        n).b
    kap = float(coupling.strength)
    u_r, u_l = cp.Variable(n - 1), cp.Variable(n - 1)
    x_r, x_l = cp.Variable((n, 2)), cp.Variable((n, 2))
    cons = [x_r[0] == np.array([task.paddle_velocity, task.paddle_position]),
            x_l[0] == np.array([coupling.velocity, coupling.position])]
    for t in range(n - 1):
        cons += [x_r[t + 1] == a_r @ x_r[t] + b_r * (u_r[t] + kap * u_l[t]),
                 x_l[t + 1] == a_l @ x_l[t] + b_l * (u_l[t] + kap * u_r[t])]
    if coupling.idle == "active":  # x_pL[N] where the idle paddle coasts
        coast = np.linalg.matrix_power(a_l, n - 1) @ np.array([coupling.velocity,
                                                               coupling.position])
        cons.append(x_l[n - 1, POSITION] == coast[POSITION])
    else:
        cons.append(u_l == 0)
    ball = float(task.ball_position) + np.arange(n) * float(task.ball_velocity)
    w = np.asarray(w, dtype=float)
    k = task.free_dims
    cost = float(task.control_penalty) * cp.sum_squares(u_r) \
        + float(coupling.control_penalty) * cp.sum_squares(u_l)
    for a, t in enumerate(range(n - k + 1, n + 1)):
        cost += w[a] * cp.square(x_r[t - 1, POSITION] - ball[t - 1])
    if coordination is not None:
        c = float(coordination.centering)
        v_d = (c * x_l[n - 1, POSITION] - ball[-1]) / n - float(task.ball_velocity)
        cost += w[k] * cp.square(x_r[n - 1, VELOCITY] - v_d)
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    return {"u_r": np.asarray(u_r.value), "u_l": np.asarray(u_l.value),
            "x_r": np.asarray(x_r.value), "x_l": np.asarray(x_l.value)}
