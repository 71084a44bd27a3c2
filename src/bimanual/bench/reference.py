r"""Independent reference solvers for the attention problems (eqs. 10 and 24).

These exist to cross-check :mod:`bimanual.attention`. They build the problem from the task
data directly — the lifted rows come from :class:`bimanual.model.dynamics.PaddleModel` and the LQ
is evaluated with its own normal-equation formula (eq. 9)

.. math:: \mathbf u = (rI + C^\top W C)^{-1} C^\top W \mathbf z,\qquad
          E = z_N - c_N^\top \mathbf u ,

where ``C`` holds the weighted rows (position rows ``b_p[t]^T`` of the free steps and, for
eq. 24, the terminal velocity row ``b_v[N]^T``), ``W = diag(w)`` and ``z`` the zero-input
errors of those rows. Nothing of :mod:`bimanual.attention.kernel` or
:mod:`bimanual.attention.method` is used; only the scalars of
eqs. (18)–(20) come from :func:`bimanual.attention.coordination_terms` (that is the
definition of the objective of eq. 24).

Two solvers, each in two uses:

* :func:`ipopt_solve` — CasADi + IPOPT with the exact Hessian. The NLP is built once per
  problem shape ``(horizon, free dims, coordinated, formulation)`` with the task data as the
  parameter vector and cached; the LQ is a linear-solve node (``casadi.solve`` on ``MX``),
  or an expanded ``SX`` graph with ``formulation="sx"``.
* :func:`slsqp_solve` — SciPy SLSQP with the analytic gradient
  ``dE/dw_j = -e_j (C M^{-1} c_N)_j``, ``M = rI + C^T W C`` (:meth:`ReferenceData.error_grad`;
  from ``du/dw_j = M^{-1} c_j e_j``, written here, not taken from the library).
* :func:`slsqp_1d_solve` and :func:`ipopt_1d_solve` — what a user who knows the problem
  would run: one start at the one-dimensional closed form (:meth:`ReferenceData.one_d_start`)
  and only one side of ``|E| <= ε`` (:meth:`ReferenceData.start_side`; the other side once
  more only when that answer is infeasible).

**The 1-D closed form.** With attention on ``q_p[N]`` alone (``w = q e_N``) eq. (9) reduces to
``u = q c_N z_N / (r + q P_NN)`` with ``P_NN = c_N^T c_N``, hence

.. math:: E(q) = z_N - c_N^\top u = \frac{z_N}{1 + q P_{NN}/r},

which keeps the sign of ``z_N`` and reaches ``|E| = ε`` at
``q^* = (r/P_NN)(|z_N|/ε - 1) = γ (|z_N|/ε - 1)`` (the 1-D form of eq. 20 with the tracking
margin). The start adds a little spread to the earlier free entries (none is exactly 0);
that moves ``E`` slightly (either way), so the start is near, not exactly on, ``|E| = ε``.

The non-smooth coordination term ``\hat q^2`` with ``\hat q = max(0, γ_L(|α+βμ|/ε_c - 1))`` is
written exactly with a slack ``s``: ``min ... + s^2`` s.t. ``s >= 0``,
``s >= γ_L(±(α+βμ)/ε_c - 1)``. Both solvers use several starting points; a reference
declares a task feasible if any run returns ``|E| <= margin (1 + 1e-7)``.

CasADi is an optional dependency (``pip install bimanual[reference]``) and is imported lazily.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.optimize import minimize

from ..attention.problems import Coordination, TrackingTask, coordination_terms
from ..model.dynamics import PaddleModel
from ._ipopt import FEAS_TOL, casadi, nlp_solver

__all__ = ["ReferenceData", "reference_data", "ipopt_solve", "slsqp_solve", "reference_solve",
           "ipopt_1d_solve", "slsqp_1d_solve", "ipopt_reading_solve", "next_flight_task",
           "nested_exact_solve", "random_coordinated_pair", "FEAS_TOL",
           "ONE_D_SPREAD"]

ONE_D_SPREAD = 0.01  # the 1-D start's earlier free entries, as a fraction of its q_p[N]


class ReferenceData:
    """The attention problem of one task in the reference's own variables."""

    def __init__(self, task: TrackingTask, coordination: Coordination | None = None) -> None:
        n = int(task.horizon)
        k = task.free_dims
        model = PaddleModel(float(task.damping), n)
        a_bar, b_bar = model.lifted()
        x1 = np.array([task.paddle_velocity, task.paddle_position], dtype=float)
        free = (a_bar @ x1).reshape(n - 1, 2)  # zero-input [v, p] at t = 2..N
        steps = np.arange(n - k + 1, n + 1)  # free steps t (the last k of 2..N)
        ball = float(task.ball_position) + np.arange(n) * float(task.ball_velocity)
        rows = [b_bar[2 * (t - 2) + 1] for t in steps]  # position rows b_p[t]^T
        z = [ball[t - 1] - free[t - 2, 1] for t in steps]
        self.coordinated = coordination is not None
        self.coord: dict[str, float] | None = None
        if coordination is not None:
            terms = coordination_terms(task, coordination)
            y_n = ball[-1]
            v_d = (float(coordination.centering) * float(coordination.position) - y_n) / n \
                - float(task.ball_velocity)  # eq. (18) with centering, computed here
            rows.append(b_bar[2 * (n - 2)])  # terminal velocity row b_v[N]^T
            z.append(v_d - free[-1, 0])
            self.coord = {"gamma_left": float(terms.gamma_left),
                          "gamma_right": float(terms.gamma_right),
                          "alpha": float(terms.alpha), "beta": float(terms.beta),
                          "margin": float(terms.margin)}
        self.task = task
        self.horizon = n
        self.free_dims = k
        self.rows = np.array(rows, dtype=float)  # C: (m, N-1)
        self.z = np.array(z, dtype=float)
        self.m = self.rows.shape[0]
        self.i_err = k - 1
        self.r = float(task.control_penalty)
        self.eps = float(task.margin)
        self.upper = math.inf if task.max_attention is None else float(task.max_attention)
        cn = self.rows[self.i_err]
        pnn = float(cn @ cn)
        self.gamma = self.r / pnn if pnn > 0 else math.inf  # 1-D attention scale
        self.scale = self.gamma if math.isfinite(self.gamma) else 1.0

    # ---- the LQ and E by the reference's own formula
    def residuals(self, w: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """``E``, the row residuals ``e = z - C u`` and ``C M^{-1} c_N``."""
        c = self.rows
        m_mat = self.r * np.eye(c.shape[1]) + c.T @ (w[:, None] * c)
        sol = np.linalg.solve(m_mat, np.column_stack([c.T @ (w * self.z), c[self.i_err]]))
        u = sol[:, 0]
        e = self.z - c @ u
        return float(e[self.i_err]), e, c @ sol[:, 1]

    def error(self, w: np.ndarray) -> float:
        return self.residuals(np.asarray(w, dtype=float))[0]

    def error_grad(self, w: np.ndarray) -> np.ndarray:
        _, e, k = self.residuals(np.asarray(w, dtype=float))
        return -e * k

    # ---- the 1-D closed form (module docstring)
    @property
    def z_n(self) -> float:
        """``z_N`` (m): the zero-input miss at the collision."""
        return float(self.z[self.i_err])

    def one_d_error(self, q: float) -> float:
        """``E`` with attention ``q`` on ``q_p[N]`` only: ``z_N / (1 + q P_NN / r)`` (m)."""
        return self.z_n / (1.0 + float(q) / self.gamma)

    def one_d_attention(self) -> float:
        """``q^* = γ max(|z_N|/ε - 1, 0)``: the smallest ``q_p[N]`` alone with ``|E| <= ε``."""
        return max(abs(self.z_n) / self.eps - 1.0, 0.0) * self.scale

    def one_d_velocity_attention(self) -> float:
        r"""A start for ``q_v[N]`` (eq. 24): the best of ``q_v = 0``, the smallest ``q_v`` that
        brings ``|α + βμ|`` to ``ε_c`` (``μ = q_v/(γ_R + q_v)``, eqs. 19–20) and three points
        between them, by ``q_v^2 + \hat q(q_v)^2`` (the effect of ``q_v`` on ``E`` is
        ignored); 0 without coordination."""
        c = self.coord
        if c is None:
            return 0.0
        al, be, ec, gr = c["alpha"], c["beta"], c["margin"], c["gamma_right"]
        cands = [0.0]
        if abs(al) > ec and be != 0.0:
            mu = (math.copysign(ec, al) - al) / be
            if 0.0 < mu < 1.0:
                qb = gr * mu / (1.0 - mu)
                cands += [f * qb for f in (0.25, 0.5, 0.75, 1.0)]
        if math.isfinite(self.upper):
            cands = [min(v, 0.999 * self.upper) for v in cands]
        return min(cands, key=lambda v: v * v + self.qhat(v) ** 2)

    def one_d_start(self, spread: float = ONE_D_SPREAD) -> np.ndarray:
        """The 1-D start ``w0``: ``q_p[N] = q^*`` (at least ``1e-3 γ``), the earlier free entries
        ``spread q_p[N]`` (none exactly 0), ``q_v[N]`` from :meth:`one_d_velocity_attention`;
        capped at ``0.999 max_attention``."""
        k = self.free_dims
        qn = max(self.one_d_attention(), 1e-3 * self.scale)
        if math.isfinite(self.upper):
            qn = min(qn, 0.999 * self.upper)
        w = np.full(self.m, spread * qn)
        w[k - 1] = qn
        if self.coordinated:
            w[-1] = self.one_d_velocity_attention()
        return w

    def active_side(self) -> float:
        """``sign(z_N)``: the side of ``|E| <= ε`` that binds along the 1-D path (``E`` keeps
        that sign there)."""
        return 1.0 if self.z_n >= 0 else -1.0

    def start_side(self, w0: np.ndarray) -> float:
        """The side the single-start references constrain first: ``sign(E(w0))`` when the
        start violates ``|E| <= ε``, else :meth:`active_side`. For eq. (10) both are
        ``sign(z_N)``; for eq. (24) a large start ``q_v[N]`` can carry the paddle past the
        ball, and the optimum then sits at ``E = -sign(z_N) ε``."""
        e = self.error(w0)
        if abs(e) > self.eps:
            return 1.0 if e > 0 else -1.0
        return self.active_side()

    def qhat(self, qv: float) -> float:
        c = self.coord
        if c is None:
            return 0.0
        mu = qv / (c["gamma_right"] + qv)
        return max(0.0, c["gamma_left"] * (abs(c["alpha"] + c["beta"] * mu) / c["margin"] - 1))

    def objective(self, w: np.ndarray) -> float:
        w = np.asarray(w, dtype=float)
        if self.coord is None:
            return float(w @ w)
        return float(w @ w) + self.qhat(float(w[-1])) ** 2

    def result(self, w: np.ndarray, feasible: bool) -> dict[str, Any]:
        w = np.clip(np.asarray(w, dtype=float), 0.0, self.upper)
        n, k = self.horizon, self.free_dims
        qp = np.zeros(n - 1)
        qp[n - 1 - k:] = w[:k]
        qv = float(w[-1]) if self.coordinated else 0.0
        return {"status": "optimal" if feasible else "infeasible",
                "cost": float(qp @ qp), "objective": self.objective(w), "q": qp,
                "velocity_attention": qv, "E": self.error(w), "w": w}

    # ---- starting points (attention space, unscaled)
    def starts(self, n_random: int = 2, seed: int = 0) -> list[np.ndarray]:
        m, k = self.m, self.free_dims
        ub = self.upper
        zn = abs(float(self.z[self.i_err]))
        one_d = max(zn / self.eps - 1.0, 0.0) * self.scale  # q_p[N] alone: E = z_N r/(r+P q)
        cap = (lambda v: min(v, 0.999 * ub)) if math.isfinite(ub) else (lambda v: v)
        starts = []
        w = np.zeros(m)
        w[k - 1] = cap(max(one_d, 1e-3 * self.scale))
        starts.append(w)
        starts.append(np.full(m, cap(max(one_d, self.scale))))  # large uniform start
        if not self.coordinated:  # (with coordination each start is tried with 2-3 q_v)
            starts.append(np.full(m, cap(10.0 * max(one_d, self.scale))))
        rng = np.random.default_rng(seed)
        for _ in range(n_random):
            starts.append(np.array([cap(v) for v in
                                    max(one_d, self.scale) * rng.lognormal(0.0, 1.5, m)]))
        if self.coordinated:
            c = self.coord
            qv_opts = [0.0, c["gamma_right"]]
            if c["beta"] != 0:
                mu = -c["alpha"] / c["beta"]
                if 0 <= mu < 1:
                    qv_opts.append(c["gamma_right"] * mu / (1 - mu))
            out = []
            for s in starts:
                for qv in qv_opts:
                    t = s.copy()
                    t[-1] = cap(qv)
                    out.append(t)
            starts = out
        return starts

    def slack_start(self, w: np.ndarray) -> float:
        return self.qhat(float(w[-1])) if self.coordinated else 0.0

    def param_vector(self) -> np.ndarray:
        c = self.coord or {"gamma_left": 0.0, "gamma_right": 1.0, "alpha": 0.0, "beta": 0.0,
                           "margin": 1.0}
        return np.concatenate([self.rows.ravel(), self.z, [self.r, self.scale],
                               [c["gamma_left"], c["gamma_right"], c["alpha"], c["beta"],
                                c["margin"]]])

    def feasible(self, w: np.ndarray) -> bool:
        w = np.asarray(w, dtype=float)
        if not np.all(np.isfinite(w)) or np.any(w < 0) or np.any(w > self.upper):
            return False
        return abs(self.error(w)) <= self.eps * (1 + FEAS_TOL)


def reference_data(task: TrackingTask, coordination: Coordination | None = None) -> ReferenceData:
    return ReferenceData(task, coordination)


def _best(data: ReferenceData, points: list[np.ndarray]) -> dict[str, Any]:
    feas = [np.clip(w, 0.0, data.upper) for w in points if w is not None]
    feas = [w for w in feas if data.feasible(w)]
    if feas:
        w = min(feas, key=data.objective)
        out = data.result(w, True)
    else:
        cand = [w for w in points if w is not None and np.all(np.isfinite(w))]
        w = min(cand, key=lambda v: abs(data.error(np.clip(v, 0, data.upper)))) if cand \
            else np.zeros(data.m)
        out = data.result(w, False)
    out["runs"] = len(points)
    out["feasible_runs"] = len(feas)
    return out


# ------------------------------------------------------------------ CasADi + IPOPT

_SOLVERS: dict[tuple, Any] = {}


def _build_ipopt(n: int, k: int, coordinated: bool, formulation: str):
    ca = casadi()
    sym = ca.MX.sym if formulation == "mx" else ca.SX.sym
    m = k + (1 if coordinated else 0)
    nu = n - 1
    npar = m * nu + m + 2 + 5
    p = sym("p", npar)
    c = ca.reshape(p[: m * nu], nu, m).T  # rows C (m, N-1), row-major in p
    z = p[m * nu: m * nu + m]
    r = p[m * nu + m]
    sc = p[m * nu + m + 1]
    gl, gr, al, be, ec = (p[m * nu + m + 2 + i] for i in range(5))
    x = sym("x", m + (1 if coordinated else 0))
    y = x[:m]
    w = sc * y
    mmat = r * ca.DM.eye(nu) + ca.mtimes(c.T, ca.mtimes(ca.diag(w), c))
    rhs = ca.mtimes(c.T, w * z)
    u = ca.solve(mmat, rhs)
    err = z[k - 1] - ca.dot(c[k - 1, :].T, u)
    f = ca.dot(y, y)
    g = [err]
    if coordinated:
        s = x[m]
        f = f + s * s
        mu = w[m - 1] / (gr + w[m - 1])
        zl = al + be * mu
        # s is in units of sc (like y): s >= qhat_raw / sc for both signs of z_pL
        g += [s - gl * (zl / ec - 1) / sc, s - gl * (-zl / ec - 1) / sc]
    nlp = {"x": x, "p": p, "f": f, "g": ca.vertcat(*g)}
    return nlp_solver(f"ref_{formulation}_{n}_{k}_{int(coordinated)}", nlp, 1000)


def ipopt_solver(n: int, k: int, coordinated: bool, formulation: str = "mx"):
    """The cached IPOPT solver of one problem shape."""
    if formulation not in ("mx", "sx"):
        raise ValueError(f"formulation must be 'mx' or 'sx', got {formulation!r}")
    key = (n, k, coordinated, formulation)
    if key not in _SOLVERS:
        _SOLVERS[key] = _build_ipopt(n, k, coordinated, formulation)
    return _SOLVERS[key]


def ipopt_solve(task: TrackingTask, coordination: Coordination | None = None, *,
                formulation: str = "mx", n_random: int = 2, seed: int = 0,
                data: ReferenceData | None = None) -> dict[str, Any]:
    """Multi-start IPOPT reference for eq. (10) (or eq. 24 with ``coordination``).

    Returns ``dict(status, cost, objective, q, velocity_attention, E, w, runs,
    feasible_runs)``; ``status`` is ``'optimal'`` if any run is feasible.
    """
    data = data or ReferenceData(task, coordination)
    solver = ipopt_solver(data.horizon, data.free_dims, data.coordinated, formulation)
    sc = data.scale
    ub = data.upper / sc if math.isfinite(data.upper) else math.inf
    m = data.m
    lbx = [0.0] * m + ([0.0] if data.coordinated else [])
    ubx = [ub] * m + ([math.inf] if data.coordinated else [])
    lbg = [-data.eps] + ([0.0, 0.0] if data.coordinated else [])
    ubg = [data.eps] + ([math.inf, math.inf] if data.coordinated else [])
    pv = data.param_vector()
    points = []
    for w0 in data.starts(n_random, seed):
        x0 = list(w0 / sc) + ([data.slack_start(w0) / sc] if data.coordinated else [])
        try:
            sol = solver(x0=x0, p=pv, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        except RuntimeError:
            continue
        xs = np.asarray(sol["x"], dtype=float).ravel()
        points.append(xs[:m] * sc)
    out = _best(data, points)
    out["solver"] = f"ipopt-{formulation}"
    return out


def _build_ipopt_side(n: int, k: int):
    """IPOPT for eq. (24) on one side ``σ z_pL >= floor`` of the opposing miss distance,
    where ``|z_pL| = σ z_pL`` and the raw estimate ``γ_L(σ z_pL/ε_c - 1)`` is smooth."""
    ca = casadi()
    m = k + 1
    nu = n - 1
    npar = m * nu + m + 2 + 5 + 1
    p = ca.MX.sym("p", npar)
    c = ca.reshape(p[: m * nu], nu, m).T
    z = p[m * nu: m * nu + m]
    r, sc = p[m * nu + m], p[m * nu + m + 1]
    gl, gr, al, be, ec = (p[m * nu + m + 2 + i] for i in range(5))
    sigma = p[npar - 1]
    y = ca.MX.sym("x", m)
    w = sc * y
    mmat = r * ca.DM.eye(nu) + ca.mtimes(c.T, ca.mtimes(ca.diag(w), c))
    u = ca.solve(mmat, ca.mtimes(c.T, w * z))
    err = z[k - 1] - ca.dot(c[k - 1, :].T, u)
    mu = w[m - 1] / (gr + w[m - 1])
    side = sigma * (al + be * mu)  # = |z_pL| on this side
    raw = gl * (side / ec - 1) / sc
    nlp = {"x": y, "p": p, "f": ca.dot(y, y) + raw * raw, "g": ca.vertcat(err, side)}
    return nlp_solver(f"ref_side_{n}_{k}", nlp, 1000)


def ipopt_reading_solve(task: TrackingTask, coordination: Coordination, estimate: str, *,
                        n_random: int = 2, seed: int = 0) -> dict[str, Any]:
    r"""IPOPT reference of eq. (24) under a reading of the estimate (20), with the reading
    written out as constraints rather than as the library's branches.

    ``"clamped"`` is :func:`ipopt_solve`. For ``"signed"`` (``\hat q`` = the raw value) and
    ``"constrained"`` (``\hat q = raw >= 0`` a constraint, eq. 24 literally) the problem is
    solved on both sides ``σ = ±1`` of the opposing miss distance ``z_pL = α + βμ``:
    ``min |w|^2 + γ_L^2(σ z_pL/ε_c - 1)^2`` s.t. ``|E| <= ε``, ``σ z_pL >= 0`` (signed) or
    ``σ z_pL >= ε_c`` (constrained: ``raw >= 0``), multi-start, the best feasible point over
    both sides. ``status`` is ``'infeasible'`` when no run of either side is feasible.
    Returns the dict of :func:`ipopt_solve` (``objective`` under this reading)."""
    if estimate == "clamped":
        return ipopt_solve(task, coordination, n_random=n_random, seed=seed)
    if estimate not in ("signed", "constrained"):
        raise ValueError(f"estimate must be clamped, signed or constrained, got {estimate!r}")
    data = ReferenceData(task, coordination)
    key = ("side", data.horizon, data.free_dims)
    if key not in _SOLVERS:
        _SOLVERS[key] = _build_ipopt_side(data.horizon, data.free_dims)
    solver = _SOLVERS[key]
    c = data.coord
    sc = data.scale
    ub = data.upper / sc if math.isfinite(data.upper) else math.inf
    floor = c["margin"] if estimate == "constrained" else 0.0

    def zl(w: np.ndarray) -> float:
        mu = w[-1] / (c["gamma_right"] + w[-1])
        return c["alpha"] + c["beta"] * mu

    def objective(w: np.ndarray) -> float:
        raw = c["gamma_left"] * (abs(zl(w)) / c["margin"] - 1.0)
        return float(w @ w) + raw * raw

    best: np.ndarray | None = None
    runs = 0
    extra = []
    if c["beta"] != 0.0:  # starts at the ends of the admitted q_v pieces, both sides
        for target in (c["margin"], -c["margin"], 2 * c["margin"], -2 * c["margin"]):
            mu = (target - c["alpha"]) / c["beta"]
            if 0.0 <= mu < 1.0:
                extra.append(c["gamma_right"] * mu / (1.0 - mu))
    for sigma in (1.0, -1.0):
        pv = np.concatenate([data.param_vector(), [sigma]])
        for w0 in data.starts(n_random, seed):
            for qv in [w0[-1], *extra]:
                x0 = w0.copy()
                x0[-1] = min(qv, 0.999 * data.upper)
                try:
                    sol = solver(x0=list(x0 / sc), p=pv, lbx=[0.0] * data.m, ubx=[ub] * data.m,
                                 lbg=[-data.eps, floor], ubg=[data.eps, math.inf])
                except RuntimeError:
                    continue
                runs += 1
                w = np.clip(np.asarray(sol["x"], dtype=float).ravel() * sc, 0.0, data.upper)
                ok = data.feasible(w) and sigma * zl(w) >= floor - 1e-9 * max(floor, 1e-12)
                if ok and (best is None or objective(w) < objective(best)):
                    best = w
    if best is None:
        return {"status": "infeasible", "runs": runs, "solver": "ipopt-sides"}
    out = data.result(best, True)
    out.update(objective=objective(best), runs=runs, solver="ipopt-sides",
               estimate=max(0.0, c["gamma_left"] * (abs(zl(best)) / c["margin"] - 1.0))
               if estimate == "constrained" else
               c["gamma_left"] * (abs(zl(best)) / c["margin"] - 1.0))
    return out


# ------------------------------------------------------------------ SciPy SLSQP


def slsqp_solve(task: TrackingTask, coordination: Coordination | None = None, *,
                n_random: int = 2, seed: int = 0,
                data: ReferenceData | None = None) -> dict[str, Any]:
    """Multi-start SLSQP reference with the analytic gradient of ``E``."""
    data = data or ReferenceData(task, coordination)
    sc = data.scale
    m = data.m
    coord = data.coord
    ub = data.upper / sc if math.isfinite(data.upper) else None
    nx = m + (1 if coord else 0)
    bounds = [(0.0, ub)] * m + ([(0.0, None)] if coord else [])

    def fun(x):
        return float(x @ x), 2.0 * x

    def e_and_grad(x):
        w = sc * np.maximum(x[:m], 0.0)
        _, e, kk = data.residuals(w)
        return float(e[data.i_err]), -e * kk * sc

    cons = [
        {"type": "ineq", "fun": lambda x: data.eps - e_and_grad(x)[0],
         "jac": lambda x: np.concatenate([-e_and_grad(x)[1], [0.0] * (nx - m)])},
        {"type": "ineq", "fun": lambda x: data.eps + e_and_grad(x)[0],
         "jac": lambda x: np.concatenate([e_and_grad(x)[1], [0.0] * (nx - m)])},
    ]
    if coord:
        gl, gr, al, be, ec = (coord[k] for k in ("gamma_left", "gamma_right", "alpha", "beta",
                                                  "margin"))

        def slack_con(sign):
            def f(x):
                qv = sc * max(x[m - 1], 0.0)
                mu = qv / (gr + qv)
                return x[m] - gl * (sign * (al + be * mu) / ec - 1) / sc

            def j(x):
                qv = sc * max(x[m - 1], 0.0)
                dmu = gr / (gr + qv) ** 2 * sc
                g = np.zeros(nx)
                g[m] = 1.0
                g[m - 1] = -gl * sign * be * dmu / (ec * sc)
                return g
            return {"type": "ineq", "fun": f, "jac": j}
        cons += [slack_con(1.0), slack_con(-1.0)]
    points = []
    for w0 in data.starts(n_random, seed):
        x0 = np.concatenate([w0 / sc, [data.slack_start(w0) / sc] if coord else []])
        try:
            res = minimize(fun, x0, jac=True, method="SLSQP", bounds=bounds, constraints=cons,
                           options={"ftol": 1e-14, "maxiter": 500})
        except (ValueError, np.linalg.LinAlgError):
            continue
        points.append(np.maximum(np.asarray(res.x[:m], dtype=float), 0.0) * sc)
    out = _best(data, points)
    out["solver"] = "slsqp"
    return out


def reference_solve(task: TrackingTask, coordination: Coordination | None = None,
                    **kw) -> dict[str, Any]:
    """Best of IPOPT and SLSQP (feasible if either is)."""
    data = ReferenceData(task, coordination)
    a = ipopt_solve(task, coordination, data=data, **kw)
    b = slsqp_solve(task, coordination, data=data,
                    **{k: v for k, v in kw.items() if k != "formulation"})
    cands = [x for x in (a, b) if x["status"] == "optimal"]
    if not cands:
        return a
    return min(cands, key=lambda d: d["objective"])


# ------------------------------------------------------------------ single start at the 1-D form


def ipopt_1d_solve(task: TrackingTask, coordination: Coordination | None = None, *,
                   formulation: str = "mx", data: ReferenceData | None = None,
                   spread: float = ONE_D_SPREAD) -> dict[str, Any]:
    """IPOPT from :meth:`ReferenceData.one_d_start`, with only one side of ``|E| <= ε``
    (``s E <= ε``, ``s`` = :meth:`ReferenceData.start_side`); the cached NLP of
    :func:`ipopt_solver`. When that answer is not feasible, once more with the other side.

    Returns the dict of :func:`ipopt_solve` (``runs`` = 1 or 2); ``status`` is ``'optimal'``
    when an answer passes :meth:`ReferenceData.feasible` (both sides, bounds).
    """
    data = data or ReferenceData(task, coordination)
    solver = ipopt_solver(data.horizon, data.free_dims, data.coordinated, formulation)
    sc, m = data.scale, data.m
    ub = data.upper / sc if math.isfinite(data.upper) else math.inf
    lbx = [0.0] * m + ([0.0] if data.coordinated else [])
    ubx = [ub] * m + ([math.inf] if data.coordinated else [])
    w0 = data.one_d_start(spread)
    x0 = list(w0 / sc) + ([data.slack_start(w0) / sc] if data.coordinated else [])
    pv = data.param_vector()
    first = data.start_side(w0)
    points: list[np.ndarray] = []
    for side in (first, -first):
        lbg = [-math.inf if side > 0 else -data.eps] + ([0.0, 0.0] if data.coordinated
                                                        else [])
        ubg = [data.eps if side > 0 else math.inf] + ([math.inf, math.inf]
                                                      if data.coordinated else [])
        try:
            sol = solver(x0=x0, p=pv, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            points.append(np.asarray(sol["x"], dtype=float).ravel()[:m] * sc)
        except RuntimeError:
            points.append(None)
        if points[-1] is not None and data.feasible(np.clip(points[-1], 0.0, data.upper)):
            break
    out = _best(data, points)
    out["runs"] = len(points)
    out["solver"] = f"ipopt-{formulation}-1d"
    return out


def slsqp_1d_solve(task: TrackingTask, coordination: Coordination | None = None, *,
                   data: ReferenceData | None = None,
                   spread: float = ONE_D_SPREAD) -> dict[str, Any]:
    r"""SciPy SLSQP from :meth:`ReferenceData.one_d_start`, with only one side of
    ``|E| <= ε`` (as :func:`ipopt_1d_solve`: the other side once more only when the first
    answer is not feasible) and the analytic gradient :meth:`ReferenceData.error_grad`.

    Variables ``x = w / γ`` (and the slack of ``\hat q`` for eq. 24, as in
    :func:`slsqp_solve`); ``E`` and its gradient are computed once per point and shared by the
    constraint's value and Jacobian; ``ftol = 1e-12`` (objective differences to the
    multi-start references stay near 1e-11). Returns the dict of :func:`slsqp_solve`
    (``runs`` = 1 or 2).
    """
    data = data or ReferenceData(task, coordination)
    sc, m, coord = data.scale, data.m, data.coord
    ub = data.upper / sc if math.isfinite(data.upper) else None
    nx = m + (1 if coord else 0)
    bounds = [(0.0, ub)] * m + ([(0.0, None)] if coord else [])
    cache: dict[str, Any] = {"x": None}

    def e_and_grad(x: np.ndarray) -> tuple[float, np.ndarray]:
        if cache["x"] is None or not np.array_equal(cache["x"], x):
            w = sc * np.maximum(x[:m], 0.0)
            _, e, kk = data.residuals(w)
            g = np.zeros(nx)
            g[:m] = -e * kk * sc
            cache.update(x=x.copy(), e=float(e[data.i_err]), g=g)
        return cache["e"], cache["g"]

    def fun(x):
        return float(x @ x), 2.0 * x

    side = {"s": 1.0}
    cons = [{"type": "ineq", "fun": lambda x: data.eps - side["s"] * e_and_grad(x)[0],
             "jac": lambda x: -side["s"] * e_and_grad(x)[1]}]
    if coord:
        gl, gr, al, be, ec = (coord[k] for k in ("gamma_left", "gamma_right", "alpha", "beta",
                                                  "margin"))

        def slack_con(sign: float) -> dict[str, Any]:
            def f(x):
                qv = sc * max(x[m - 1], 0.0)
                return x[m] - gl * (sign * (al + be * qv / (gr + qv)) / ec - 1) / sc

            def j(x):
                qv = sc * max(x[m - 1], 0.0)
                g = np.zeros(nx)
                g[m] = 1.0
                g[m - 1] = -gl * sign * be * gr / (gr + qv) ** 2 / ec
                return g
            return {"type": "ineq", "fun": f, "jac": j}
        cons += [slack_con(1.0), slack_con(-1.0)]
    w0 = data.one_d_start(spread)
    x0 = np.concatenate([w0 / sc, [data.slack_start(w0) / sc] if coord else []])
    first = data.start_side(w0)
    points: list[np.ndarray] = []
    for s_ in (first, -first):
        side["s"] = s_
        try:
            res = minimize(fun, x0, jac=True, method="SLSQP", bounds=bounds,
                           constraints=cons, options={"ftol": 1e-12, "maxiter": 500})
            points.append(np.maximum(np.asarray(res.x[:m], dtype=float), 0.0) * sc)
        except (ValueError, np.linalg.LinAlgError):
            points.append(None)
        if points[-1] is not None and data.feasible(np.clip(points[-1], 0.0, data.upper)):
            break
    out = _best(data, points)
    out["runs"] = len(points)
    out["solver"] = "slsqp-1d"
    return out


# ------------------------------------------------------------------ exact coordination, nested


def random_coordinated_pair(rng: np.random.Generator, estimate: str = "exact"
                            ) -> tuple[TrackingTask, Coordination]:
    """A random coordinated task for the exact reading's checks (``tests/test_exact.py``,
    ``benchmarks/exact_check.py``): ``N = 10``, four attention dimensions, a bound of 1e4,
    the receiving paddle's damping U(0.8, 2.5) 1/step, paddle U(-0.3, 0.3) m and
    U(-0.03, 0.03) m/step, ball U(-0.4, 0.4) m and U(-0.06, 0.06) m/step; the opposing
    paddle's damping U(0.8, 2.5), position U(-0.5, 0.5) m, margin from {0.01, 0.03, 0.1} m and
    centering from {1, 0.73}, with the reading ``estimate``."""
    task = TrackingTask(horizon=10, damping=float(rng.uniform(0.8, 2.5)), margin=0.03,
                        paddle_position=float(rng.uniform(-0.3, 0.3)),
                        paddle_velocity=float(rng.uniform(-0.03, 0.03)),
                        ball_position=float(rng.uniform(-0.4, 0.4)),
                        ball_velocity=float(rng.uniform(-0.06, 0.06)), attention_dims=4,
                        max_attention=1e4)
    coord = Coordination(damping=float(rng.uniform(0.8, 2.5)), control_penalty=1.0,
                         position=float(rng.uniform(-0.5, 0.5)),
                         margin=float(rng.choice([0.01, 0.03, 0.1])),
                         centering=float(rng.choice([1.0, 0.73])), estimate=estimate)
    return task, coord


def next_flight_task(task: TrackingTask, coordination: Coordination,
                     velocity: float) -> TrackingTask:
    r"""The opposing paddle's tracking task (eq. 10) after a hit with paddle velocity
    ``velocity`` (m/step), as the exact reading charges it: the ball by eqs. (7)-(8) from its
    state at ``t = N``, the opposing paddle at rest at ``x_pL[N]``, margin ``ε_c``, the plan's
    horizon, truncation and bound. Written from the task fields, not from the library's
    table code."""
    n = int(task.horizon)
    y_n = float(task.ball_position) + (n - 1) * float(task.ball_velocity)
    vel = float(task.ball_velocity) + float(velocity)
    return TrackingTask(horizon=n, damping=float(coordination.damping),
                        control_penalty=float(coordination.control_penalty),
                        margin=float(coordination.margin),
                        paddle_position=float(coordination.position), paddle_velocity=0.0,
                        ball_position=y_n + vel, ball_velocity=vel,
                        attention_dims=task.attention_dims, max_attention=task.max_attention)


def nested_exact_solve(task: TrackingTask, coordination: Coordination, *,
                       grid: int = 80, inner_starts: int = 3) -> dict[str, Any]:
    r"""Brute-force reference of eq. (24) under the exact reading: a nested solve.

    Outer: ``q_v = q_{vR}[N]`` over ``0`` and a geometric grid of ``grid`` values from
    ``1e-4 γ_R`` to ``min(U, 1e4 γ_R)``, then a bounded scalar search (Brent) between the
    best point's neighbours. For each ``q_v``: the plan's ``\min_{q_p} q_p^⊤ q_p`` s.t.
    ``|E(q_p, q_v)| <= ε`` by multi-start SLSQP with ``q_v`` fixed (the LQ by this module's
    normal equations), plus ``q_v^2``, plus ``J^*_L`` of :func:`next_flight_task` at
    ``v = μ v_d + (1-μ) v_o`` (eq. 19) solved by :func:`slsqp_solve` itself. Slow (seconds
    per task): for tests. Returns ``objective``, ``velocity_attention``, ``cost`` and
    ``next_attention`` (``J^*_L``) at the best point, and ``status``."""
    from scipy.optimize import minimize_scalar

    data = ReferenceData(task, coordination)
    if data.coord is None:
        raise ValueError("nested_exact_solve needs a coordination")
    k = data.free_dims
    gr = data.coord["gamma_right"]
    n = data.horizon
    model = PaddleModel(float(task.damping), n)
    a_bar, _ = model.lifted()
    x1 = np.array([task.paddle_velocity, task.paddle_position], dtype=float)
    v_o = float((a_bar @ x1).reshape(n - 1, 2)[-1, 0])  # e_v^T A^{N-1} x[1], eq. (19)
    v_d = float(data.z[-1]) + v_o  # the velocity row's target, eq. (18)
    sc = data.scale
    ub = data.upper
    prev: dict[str, np.ndarray] = {}

    def inner(qv: float) -> tuple[float, np.ndarray | None]:
        starts = [w[:k] for w in data.starts(0, 0)[:inner_starts]]
        if "w" in prev:
            starts.insert(0, prev["w"])
        best: tuple[float, np.ndarray | None] = (math.inf, None)

        def e_and_grad(x: np.ndarray) -> tuple[float, np.ndarray]:
            w = np.concatenate([sc * np.maximum(x, 0.0), [qv]])
            _, e, kk = data.residuals(w)
            return float(e[data.i_err]), (-e * kk)[:k] * sc

        cons = [{"type": "ineq", "fun": lambda x: data.eps - e_and_grad(x)[0],
                 "jac": lambda x: -e_and_grad(x)[1]},
                {"type": "ineq", "fun": lambda x: data.eps + e_and_grad(x)[0],
                 "jac": lambda x: e_and_grad(x)[1]}]
        bounds = [(0.0, ub / sc if math.isfinite(ub) else None)] * k
        for w0 in starts:
            try:
                res = minimize(lambda x: (float(x @ x), 2.0 * x), np.asarray(w0) / sc,
                               jac=True, method="SLSQP", bounds=bounds, constraints=cons,
                               options={"ftol": 1e-14, "maxiter": 500})
            except (ValueError, np.linalg.LinAlgError):
                continue
            w = np.clip(np.asarray(res.x, dtype=float), 0.0, None) * sc
            if abs(data.error(np.concatenate([w, [qv]]))) <= data.eps * (1 + FEAS_TOL):
                f = float(w @ w)
                if f < best[0]:
                    best = (f, w)
        if best[1] is not None:
            prev["w"] = best[1]
        return best

    def next_cost(qv: float) -> float:
        mu = qv / (gr + qv)
        res = slsqp_solve(next_flight_task(task, coordination, mu * v_d + (1 - mu) * v_o))
        return res["cost"] if res["status"] == "optimal" else math.inf

    def total(qv: float) -> float:
        f, _w = inner(qv)
        return f + qv * qv + next_cost(qv)

    top = min(ub, 1e4 * gr) if math.isfinite(ub) else 1e4 * gr
    qs = np.concatenate([[0.0], np.geomspace(1e-4 * gr, top, grid)])
    vals = np.array([total(float(q)) for q in qs])
    if not np.isfinite(vals).any():
        return {"status": "infeasible", "solver": "nested-slsqp"}
    i = int(np.argmin(vals))
    lo, hi = qs[max(i - 1, 0)], qs[min(i + 1, qs.size - 1)]
    best_q, best_f = float(qs[i]), float(vals[i])
    if hi > lo:
        r = minimize_scalar(total, bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-10 * max(hi, 1.0)})
        if r.fun < best_f:
            best_q, best_f = float(r.x), float(r.fun)
    cost, _w = inner(best_q)
    return {"status": "optimal", "objective": best_f, "velocity_attention": best_q,
            "cost": cost, "next_attention": next_cost(best_q), "solver": "nested-slsqp"}
