r"""Independent references for plans of several balls (juggling, docs/juggling.md).

A plan is built here from the task data with the matrices of
:class:`bimanual.model.dynamics.PaddleModel` (matrix powers, eqs. 2–4), not from the
library's assembly: ball ``j``, hit at plan step ``t_j`` on a flight that started at ``y1_j``
with velocity ``vy_j``, has the position rows ``b_p[t]^T`` of its last ``k_j = min(k, t_j-1)``
steps (none when ``t_j = 2``) with the errors ``y1_j + (t + N - t_j - 1) vy_j - x_p^0[t]``, and,
with coordination, its velocity row ``b_v[t_j]^T`` with ``v_d,j - x_v^0[t_j]``; the LQ of
eq. (9) is ``u = (rI + C^T W C)^{-1} C^T W z`` and ``E_j = z_j - c_j^T u`` at each ball's
collision row. The coordination scalars of each ball (eqs. 17–20 at its own hit) are written
out here:

.. math:: y_N = y_1 + (N-1) v_y,\quad v_o = x_v^0[t_j],\quad
          v_d = \frac{c\,x_{pL} - y_N}{N} - v_y,\quad
          γ_L = \frac{r_L}{\|b_{pL}[N]\|^2},\quad γ_R = \frac{r}{\|b_v[t_j]\|^2},

``α = (y_N - x_pL) + N (v_y + v_o)``, ``β = c x_pL - y_N - N v_y - N v_o``.

* :func:`ipopt_plan_solve` — CasADi + IPOPT with the constraints written out
  (``-ε <= E_j <= ε`` per ball, ``Σ_{i at t} w_i <= Q_max`` per step, the clamped estimate by
  a slack per ball), multi-start; the best feasible run.
* :func:`qp_plan_input` — the multi-target tracking LQ as a QP over the states and inputs
  (cvxpy): ``min Σ_j Σ_t q_j[t](x_p[t] - y_j[t])^2 + q_{v,j}(x_v[t_j] - v_{d,j})^2 + r u^T u``
  subject to ``x[t+1] = A x[t] + B u[t]``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..config import Coordination, TrackingTask
from ..model.dynamics import PaddleModel
from ._ipopt import casadi, nlp_solver

__all__ = ["PlanReference", "ipopt_plan_solve", "qp_plan_input"]


class PlanReference:
    """A plan's attention problem in the reference's own variables (module docstring).

    Parameters
    ----------
    task : TrackingTask
        The receiving paddle (horizon, damping, control penalty, margin, its state,
        ``attention_dims``, ``max_attention``); its ball fields are not used.
    balls : (B, 4) array_like
        ``[t_j, y1_j, vy_j, x_pL,j]`` per ball.
    coordination : Coordination, optional
        The opposing paddle (its ``position`` is not used: ``x_pL,j`` per ball).
    capacity : float, optional
        The per-step capacity ``Q_max``.
    """

    def __init__(self, task: TrackingTask, balls, coordination: Coordination | None = None,
                 capacity: float | None = None) -> None:
        n = int(task.horizon)
        k = int(task.free_dims)
        a_bar, b_bar = PaddleModel(float(task.damping), n).lifted()
        x1 = np.array([task.paddle_velocity, task.paddle_position], dtype=float)
        free = (a_bar @ x1).reshape(n - 1, 2)  # zero-input [v, p] at t = 2..N
        self.balls = np.asarray(balls, dtype=float).reshape(-1, 4)
        rows, z, steps, errs, vels, coords = [], [], [], [], [], []
        for hit, y1, vy, xpl in self.balls:
            t_j = int(hit)
            kj = 0 if t_j <= 2 else min(k, t_j - 1)
            for t in range(t_j - kj + 1, t_j + 1):
                rows.append(b_bar[2 * (t - 2) + 1])
                z.append(y1 + (t + n - t_j - 1) * vy - free[t - 2, 1])
                steps.append(t)
            errs.append(len(rows) - 1 if kj else -1)
            if coordination is not None:
                c = float(coordination.centering)
                y_n = y1 + (n - 1) * vy
                v_o = free[t_j - 2, 0]
                v_d = (c * xpl - y_n) / n - vy
                rows.append(b_bar[2 * (t_j - 2)])
                z.append(v_d - v_o)
                steps.append(t_j)
                vels.append(len(rows) - 1)
                bl = PaddleModel(float(coordination.damping), n).lifted()[1]
                bpl = bl[2 * (n - 2) + 1]
                coords.append({"gamma_left": float(coordination.control_penalty) / (bpl @ bpl),
                               "gamma_right": float(task.control_penalty) / (rows[-1] @ rows[-1]),
                               "alpha": (y_n - xpl) + n * (vy + v_o),
                               "beta": c * xpl - y_n - n * vy - n * v_o,
                               "margin": float(coordination.margin)})
        self.n, self.k = n, k
        self.rows = np.array(rows, dtype=float).reshape(-1, n - 1)
        self.z = np.array(z, dtype=float)
        self.steps = np.array(steps, dtype=int)
        self.errors = errs
        self.velocities = vels
        self.coords = coords
        self.m = self.rows.shape[0]
        self.r = float(task.control_penalty)
        self.eps = float(task.margin)
        self.upper = math.inf if task.max_attention is None else float(task.max_attention)
        self.capacity = math.inf if capacity is None else float(capacity)
        self.coordinated = coordination is not None
        self.task = task
        self.coordination = coordination

    def input(self, w: np.ndarray) -> np.ndarray:
        """``u`` of eq. (9) for the weights ``w``, by the normal equations."""
        c = self.rows
        mmat = self.r * np.eye(c.shape[1]) + c.T @ (w[:, None] * c)
        return np.linalg.solve(mmat, c.T @ (w * self.z))

    def errors_at(self, w: np.ndarray) -> np.ndarray:
        """``E_j`` of every ball the plan can move (NaN for the others)."""
        e = self.z - self.rows @ self.input(np.asarray(w, dtype=float))
        return np.array([e[i] if i >= 0 else np.nan for i in self.errors])

    def qhat(self, j: int, qv: float) -> float:
        c = self.coords[j]
        mu = qv / (c["gamma_right"] + qv)
        return max(0.0, c["gamma_left"] * (abs(c["alpha"] + c["beta"] * mu) / c["margin"] - 1))

    def objective(self, w: np.ndarray) -> float:
        w = np.asarray(w, dtype=float)
        f = float(w @ w)
        for j, v in enumerate(self.velocities):
            f += self.qhat(j, float(w[v])) ** 2
        return f

    def groups(self) -> dict[int, np.ndarray]:
        """The weights at each plan step (the capacity's rows)."""
        return {int(t): np.flatnonzero(self.steps == t) for t in np.unique(self.steps)}

    def violation(self, w: np.ndarray) -> float:
        """The largest relative violation of the margins and the capacity."""
        w = np.asarray(w, dtype=float)
        err = self.errors_at(w)
        v = float(np.nanmax(np.abs(err)) - self.eps) / self.eps if np.isfinite(err).any() \
            else -1.0
        if math.isfinite(self.capacity):
            for idx in self.groups().values():
                v = max(v, (float(w[idx].sum()) - self.capacity) / self.capacity)
        return v

    def feasible(self, w: np.ndarray, tol: float = 1e-7) -> bool:
        w = np.asarray(w, dtype=float)
        return bool(np.all(np.isfinite(w)) and np.all(w >= 0) and np.all(w <= self.upper)
                    and self.violation(w) <= tol)

    def starts(self, n_random: int = 4, seed: int = 0) -> list[np.ndarray]:
        """Starting points: every ball's 1-D closed form at its collision, a uniform one and
        lognormal random ones (capped below the bounds)."""
        rng = np.random.default_rng(seed)
        cap = min(self.upper, self.capacity)
        lim = (lambda v: np.minimum(v, 0.45 * cap)) if math.isfinite(cap) else (lambda v: v)
        base = np.zeros(self.m)
        scale = 1.0
        for i in self.errors:
            if i >= 0:
                ci = self.rows[i]
                g = self.r / max(ci @ ci, 1e-300)
                base[i] = g * max(abs(self.z[i]) / self.eps - 1.0, 0.0)
                scale = max(scale, base[i])
        out = [lim(base), lim(np.full(self.m, 0.5 * scale))]
        for _ in range(n_random):
            out.append(lim(scale * rng.lognormal(-1.0, 1.5, self.m)))
        return out


def ipopt_plan_solve(ref: PlanReference, n_random: int = 4, seed: int = 0) -> dict[str, Any]:
    """Multi-start IPOPT on the plan of ``ref`` with every constraint written out (module
    docstring). Returns ``dict(status, objective, w, E, runs, feasible_runs)``; ``status``
    ``'optimal'`` when a run is feasible (the cheapest feasible run), else ``'infeasible'``
    (the least violating run)."""
    ca = casadi()
    m, nu = ref.m, ref.n - 1
    c = ca.DM(ref.rows)
    z = ca.DM(ref.z)
    sc = max(1.0, float(np.max(np.abs(ref.starts(0)[0]), initial=1.0)))
    nv = len(ref.velocities)
    x = ca.MX.sym("x", m + nv)
    w = sc * x[:m]
    mmat = ref.r * ca.DM.eye(nu) + ca.mtimes(c.T, ca.mtimes(ca.diag(w), c))
    u = ca.solve(mmat, ca.mtimes(c.T, w * z))
    e = z - ca.mtimes(c, u)
    f = ca.dot(x[:m], x[:m])
    g, lbg, ubg = [], [], []
    for i in ref.errors:
        if i >= 0:
            g.append(e[i])
            lbg.append(-ref.eps)
            ubg.append(ref.eps)
    if math.isfinite(ref.capacity):
        for idx in ref.groups().values():
            g.append(ca.sum1(w[[int(i) for i in idx]]) / sc)
            lbg.append(-math.inf)
            ubg.append(ref.capacity / sc)
    for j, v in enumerate(ref.velocities):  # s_j >= qhat_raw_j / sc on both signs
        cj = ref.coords[j]
        s = x[m + j]
        f = f + s * s
        mu = w[v] / (cj["gamma_right"] + w[v])
        zl = cj["alpha"] + cj["beta"] * mu
        for sign in (1.0, -1.0):
            g.append(s - cj["gamma_left"] * (sign * zl / cj["margin"] - 1) / sc)
            lbg.append(0.0)
            ubg.append(math.inf)
    nlp = {"x": x, "f": f, "g": ca.vertcat(*g)}
    solver = nlp_solver("plan_ref", nlp, 2000)
    ub = ref.upper / sc if math.isfinite(ref.upper) else math.inf
    lbx = [0.0] * (m + nv)
    ubx = [ub] * m + [math.inf] * nv
    points = []
    for w0 in ref.starts(n_random, seed):
        for qv in ((0.0,) if not nv else (0.0, 1.0)):
            w0 = w0.copy()
            for v in ref.velocities:
                w0[v] = qv * max(ref.coords[0]["gamma_right"], 1e-12)
            x0 = list(w0 / sc) + [ref.qhat(j, float(w0[v])) / sc
                                  for j, v in enumerate(ref.velocities)]
            try:
                sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            except RuntimeError:
                continue
            points.append(np.clip(np.asarray(sol["x"], dtype=float).ravel()[:m] * sc, 0.0,
                                  ref.upper))
    feas = [p for p in points if ref.feasible(p)]
    if feas:
        best = min(feas, key=ref.objective)
        status = "optimal"
    else:
        best = min(points, key=ref.violation) if points else np.zeros(m)
        status = "infeasible"
    return {"status": status, "objective": ref.objective(best), "w": best,
            "E": ref.errors_at(best), "runs": len(points), "feasible_runs": len(feas)}


def qp_plan_input(ref: PlanReference, w: np.ndarray) -> np.ndarray:
    """The input ``u`` of the multi-target tracking LQ for the weights ``w`` as a QP over
    the states and inputs (cvxpy; module docstring): every ball's position error at each of
    its steps weighted by its own attention, its velocity error at its collision by its
    ``q_v``."""
    import cvxpy as cp

    n = ref.n
    model = PaddleModel(float(ref.task.damping), n)
    a, b = model.a, model.b
    x1 = np.array([ref.task.paddle_velocity, ref.task.paddle_position], dtype=float)
    u = cp.Variable(n - 1)
    x = cp.Variable((n, 2))  # x[0] = x[1] of the paper, row s = step s + 1
    cons = [x[0] == x1]
    cons += [x[s + 1] == a @ x[s] + b * u[s] for s in range(n - 1)]
    a_bar = model.lifted()[0]
    free = (a_bar @ x1).reshape(n - 1, 2)
    terms = [ref.r * cp.sum_squares(u)]
    w = np.asarray(w, dtype=float)
    for i in range(ref.m):
        t = int(ref.steps[i])
        if i in ref.velocities:
            target = ref.z[i] + free[t - 2, 0]
            terms.append(w[i] * cp.square(x[t - 1, 0] - target))
        else:
            target = ref.z[i] + free[t - 2, 1]
            terms.append(w[i] * cp.square(x[t - 1, 1] - target))
    prob = cp.Problem(cp.Minimize(cp.sum(terms)), cons)
    prob.solve(solver=cp.CLARABEL if "CLARABEL" in cp.installed_solvers() else None)
    return np.asarray(u.value, dtype=float)
