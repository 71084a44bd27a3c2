"""The O(N) Riccati kernel kind of the method (:mod:`bimanual.attention.method`, recursion in
:mod:`bimanual.model.lq`), checked against the dense attention-space kernel (NumPy,
:mod:`bimanual.attention._kernel`), finite differences, dense linear algebra for its
iterative Newton steps, and the dense kind of the same method (independent implementations
of the same equations).

The kernel-level checks run the method's source as plain Python
(:func:`~bimanual.attention.solver.python_twin`: no compilation of the private routines);
the solver-level checks run it compiled."""

from __future__ import annotations

import inspect

import numpy as np
import pytest
from helpers import assert_solved

from bimanual._codes import OPTIMAL
from bimanual.attention import method, problems
from bimanual.attention._kernel import error_terms
from bimanual.attention.batch import CoordinationArrays, TaskArrays, solve_arrays
from bimanual.attention.problems import (
    Coordination,
    TrackingTask,
    coordination_terms,
    solve_many,
    solve_tracking,
)
from bimanual.attention.solver import python_twin
from bimanual.results import Status

TW = python_twin()


class _Case:
    """One random task in both kinds: the dense ``P`` (NumPy kernel) and the Riccati data
    assembled by the method's own :func:`_assemble`."""

    def __init__(self, rng, horizon, truncated, velocity_row, zeros=True):
        k = int(rng.integers(1, horizon)) if truncated else None
        self.task = task = TrackingTask(
            horizon=horizon, damping=float(rng.uniform(0.0, 2.0)),
            control_penalty=float(rng.uniform(0.2, 3.0)),
            paddle_position=float(rng.normal(0.0, 0.5)),
            paddle_velocity=float(rng.normal(0.0, 0.1)),
            ball_position=float(rng.normal(0.0, 0.5)),
            ball_velocity=float(rng.normal(0.0, 0.05)), attention_dims=k)
        coord = (Coordination(float(rng.uniform(0.2, 2.0)), 1.0, float(rng.normal(0.0, 0.3)))
                 if velocity_row else None)
        terms = coordination_terms(task, coord) if coord is not None else None
        self.ker = ker = problems._kernel(task, terms)
        self.m = m = ker.z.size
        self.k, self.n, self.r = task.free_dims, horizon, float(task.control_penalty)
        self.ws = ws = TW._workspace(m, horizon, TW.RICCATI)
        tc = np.array([task.damping, self.r, task.margin, np.inf, task.paddle_velocity,
                       task.paddle_position, task.ball_position, task.ball_velocity])
        oc = (np.array([coord.damping, coord.control_penalty, coord.position, coord.margin,
                        coord.centering, 0.0]) if coord is not None else np.zeros(6))
        self.p, self.z = ws[TW._TP], ws[TW._TZ]
        TW._assemble(horizon, self.k, velocity_row, tc, oc, np.empty((1, 1)), self.p, self.z,
                     ws[TW._TU], ws[TW._TC])
        w = rng.exponential(1.0, m)
        if zeros:
            w = w * (rng.random(m) > 0.3)  # exact zeros
        self.w = w

    def terms(self, w):
        ws = self.ws
        err, ok = TW._error_terms(self.p, self.z, w, self.r, self.k - 1, ws[TW._G],
                                  ws[TW._XK], ws[TW._E], ws[TW._KM], ws[TW._GE], ws[TW._HE])
        assert ok
        return err, ws[TW._GE].copy()

    def error(self, w):
        return TW._error(self.p, self.z, w, self.r, self.k - 1, self.ws[TW._G],
                         self.ws[TW._X1])

    def hvp(self, v):
        out = np.zeros(self.m)
        ws = self.ws
        TW._ric_hvp(self.p, self.z, ws[TW._G], ws[TW._E], ws[TW._KM], v, out)
        return out

    def apply_k(self, y):
        out = np.zeros(self.m)
        TW._ric_apply(self.p, self.ws[TW._G], y.copy(), out)
        return out


def _rel(a, b):
    return float(np.abs(np.asarray(a) - b).max() / max(np.abs(b).max(), 1e-300))


CASES = [(n, tr, v) for n in (5, 12, 33, 60) for tr in (False, True) for v in (False, True)]


@pytest.mark.parametrize(("horizon", "truncated", "velocity_row"), CASES)
def test_kernel_matches_dense(rng, horizon, truncated, velocity_row):
    """The assembled data (z, diag P), E, dE/dw, e, K y, d2E v and the plan of eq. (9) equal
    the dense attention-space kernel to 1e-10."""
    for _ in range(3):
        c = _Case(rng, horizon, truncated, velocity_row)
        ker, w, r = c.ker, c.w, np.array([c.r])
        assert TW._kind(c.p, c.z) == TW.RICCATI
        assert c.p.shape == (2, horizon + 1)  # O(N) data, no m x m matrix
        assert _rel(c.z, ker.z) <= 1e-12
        assert _rel(c.p[1, :c.m], np.diag(ker.p)) <= 1e-12
        err, grad, hess, e = error_terms(ker.p[None], ker.z[None], w[None], r, ker.i_err)
        w_before = w.copy()
        err2, grad2 = c.terms(w)
        assert np.array_equal(w, w_before)  # inputs are not mutated
        assert abs(err2 - err[0]) <= 1e-10 * abs(err[0])
        assert abs(c.error(w) - err[0]) <= 1e-10 * abs(err[0])
        c.terms(w)  # the factorisation at w again (error() refactored)
        assert _rel(grad2, grad[0]) <= 1e-10
        assert _rel(c.ws[TW._E], e[0]) <= 1e-10
        v = rng.normal(size=w.size)
        assert _rel(c.hvp(v), hess[0] @ v) <= 1e-10
        # k = K e_N, and K y for a random y (K = P (rI + W P)^{-1})
        kmat = np.linalg.solve((r[0] * np.eye(w.size) + w[:, None] * ker.p).T, ker.p.T).T
        assert _rel(c.ws[TW._KM][0], kmat[:, ker.i_err]) <= 1e-10
        y = rng.normal(size=w.size)
        assert _rel(c.apply_k(y), kmat @ y) <= 1e-10
        # eq. (9): the Riccati rollout gives the dense inputs
        u_dense = ker.rows.T @ np.linalg.solve(r[0] * np.eye(w.size) + w[:, None] * ker.p,
                                               w * ker.z)
        c.apply_k(w * c.z)
        assert _rel(c.ws[TW._G][4, :horizon - 1], u_dense) <= 1e-10


def test_gradient_and_hvp_finite_differences(rng):
    """dE/dw against central differences of E; d2E v against differences of dE/dw."""
    for horizon, velocity_row in ((8, False), (25, True), (40, False)):
        c = _Case(rng, horizon, False, velocity_row, zeros=False)
        w = c.w
        _, grad = c.terms(w)
        h = 1e-6
        fd = np.array([(c.error(w + h * d) - c.error(w - h * d)) / (2 * h)
                       for d in np.eye(w.size)])
        assert np.allclose(grad, fd, rtol=1e-5, atol=1e-7 * np.abs(grad).max())  # FD noise
        v = rng.normal(size=w.size)
        c.terms(w)
        hv = c.hvp(v)
        gp = c.terms(w + h * v)[1]
        gm = c.terms(w - h * v)[1]
        assert np.allclose(hv, (gp - gm) / (2 * h), rtol=1e-5, atol=1e-7 * np.abs(hv).max())


def test_riccati_rollout_matches_closed_form(rng):
    """eq. (2) by the recursion (large horizons) equals the closed-form rollout of lq."""
    from bimanual.model import lq

    for _ in range(5):
        n = int(rng.integers(3, 40))
        d, v, p = float(rng.uniform(0, 2)), float(rng.normal()), float(rng.normal())
        u = rng.normal(size=n - 1)
        xv, xp, xv2, xp2 = (np.zeros(n - 1) for _ in range(4))
        lq.rollout(d, v, p, u, xv, xp)
        lq.rollout_recursive(d, v, p, u, xv2, xp2)
        assert _rel(xv2, xv) <= 1e-12 and _rel(xp2, xp) <= 1e-12


def _barrier_hessian(c, w, mu, eps, upper, zl, y, zu):
    """The dense barrier gradient and Hessian of :func:`method._barrier` (NumPy kernel) with
    duals ``zl``, ``zu`` (of ``w >= 0``, ``w <= U``) and ``y`` (of ``ε ∓ E >= 0``): ``z/s``
    in place of ``μ/s²``
    (the primal barrier's Hessian at the central duals ``μ/s``; the gradient is the barrier
    function's at ``mu`` either way)."""
    ker = c.ker
    err, ge, he, _ = error_terms(ker.p[None], ker.z[None], w[None], np.array([c.r]),
                                 ker.i_err)
    err, ge, he = err[0], ge[0], he[0]
    dlo, dhi = eps - err, eps + err
    gap = upper - w
    grad = 2 * w - mu * (1 / w - 1 / gap) + mu * ge * (1 / dlo - 1 / dhi)
    hess = ((y[0] - y[1]) * he + (y[0] / dlo + y[1] / dhi) * np.outer(ge, ge)
            + np.diag(2.0 + zl / w + zu / gap))
    return err, grad, hess


@pytest.mark.parametrize("pd", [False, True])
def test_pcg_barrier_step_matches_dense_newton_step(rng, pd):
    """The PCG Newton step of the Riccati kind equals the dense Newton step where the barrier
    Hessian is positive definite, and is a descent direction otherwise; the primal barrier's
    Hessian, and the primal-dual one with duals up to 10x off their central values."""
    checked = 0
    for trial in range(30):
        c = _Case(rng, int(rng.integers(6, 30)), trial % 2 == 1, False, zeros=False)
        w = c.w * 0.1
        upper = np.full(c.m, np.inf)
        ker = c.ker
        err0 = error_terms(ker.p[None], ker.z[None], w[None], np.array([c.r]), ker.i_err)[0]
        eps = 1.5 * abs(float(err0[0])) + 1e-3  # strictly feasible
        mu = float(10.0 ** rng.uniform(-4, -1))
        ws = c.ws
        e2, _ = c.terms(w)
        dlo, dhi = eps - e2, eps + e2
        if pd:
            off = 10.0 ** rng.uniform(-1, 1, c.m + 2)
            zl = mu / w * off[:c.m]
            y = np.array([mu / dlo, mu / dhi]) * off[c.m:]
        else:
            zl, y = mu / w, np.array([mu / dlo, mu / dhi])
        zu = np.zeros(c.m)  # U = inf
        err, grad, hess = _barrier_hessian(c, w, mu, eps, upper, zl, y, zu)
        c1, c2 = y[0] - y[1], y[0] / dlo + y[1] / dhi
        if not pd:  # the primal barrier's own expressions
            c1, c2 = mu * (1 / dlo - 1 / dhi), mu * (1 / dlo**2 + 1 / dhi**2)
        gf, hf = 2 * w, np.full(c.m, 2.0)
        g_out, step = np.zeros(c.m), np.zeros(c.m)
        assert TW._ric_newton_step(c.p, c.z, c.r, upper, w, mu, dlo, dhi, c1, c2, gf, hf,
                                   ws[TW._GE], ws[TW._G], ws[TW._E], ws[TW._KM], g_out, step,
                                   ws[TW._KV], pd, zl, zu)
        assert _rel(g_out, grad) <= 1e-9
        if np.linalg.eigvalsh(hess).min() > 1e-8 * np.abs(hess).max():
            assert _rel(step, np.linalg.solve(hess, -grad)) <= 1e-6
            checked += 1
        else:
            assert float(grad @ step) < 0.0
    assert checked >= 10


def test_minres_kkt_step_matches_dense_solve(rng):
    """The MINRES step of the Riccati kind's KKT-Newton solves the same reduced system as
    the dense LU (built here from the dense NumPy kernel)."""
    for trial in range(12):
        c = _Case(rng, int(rng.integers(6, 30)), trial % 2 == 1, trial % 3 == 0,
                  zeros=False)
        ker, w, m = c.ker, c.w, c.m
        err, ge, he, _ = error_terms(ker.p[None], ker.z[None], w[None], np.array([c.r]),
                                     ker.i_err)
        err, ge, he = float(err[0]), ge[0], he[0]
        c.terms(w)
        ws = c.ws
        active = trial % 4 != 1
        sigma = 1.0 if err >= 0 else -1.0
        eps = 0.9 * abs(err)
        se = sigma * err
        a1, a2 = eps / se**2 * sigma, 2.0 * eps / se**3
        if not active:
            a1 = a2 = 0.0
        h = eps / se - 1.0 if active else 0.0
        gh = -a1 * ge
        hh = -a1 * he + a2 * np.outer(ge, ge)
        nu = float(rng.uniform(0.1, 2.0)) if active else 0.0
        hf = np.full(m, 2.0)
        lg = 2 * w - nu * gh
        free = rng.random(m) > 0.3
        free[c.k - 1] = True
        wfix = np.where(free, w, 0.0)
        move = np.where(free, 0.0, wfix - w)
        # the dense reduced system of method._newton
        jac = np.zeros((m + 1, m + 1))
        rhs = np.zeros(m + 1)
        hmat = np.diag(hf) - nu * hh
        for i in range(m):
            if free[i]:
                jac[i, :m] = np.where(free, hmat[i], 0.0)
                if active:
                    jac[i, m] = -gh[i]
                rhs[i] = -lg[i] - hmat[i] @ move
            else:
                jac[i, i] = 1.0
                rhs[i] = move[i]
        if active:
            jac[m, :m] = np.where(free, -gh, 0.0)
            rhs[m] = h + gh @ move
        else:
            jac[m, m] = 1.0
        ref = np.linalg.solve(jac, rhs)
        out = np.zeros((m + 1, 1))
        hdg = np.zeros(m)
        assert TW._ric_kkt_step(c.p, c.z, w, hf, ws[TW._GE], gh, lg, hdg, free, wfix,
                                np.zeros(m), active, nu, a1, a2, h, ws[TW._G], ws[TW._E],
                                ws[TW._KM], out, ws[TW._KV])
        assert _rel(out[:, 0], ref) <= 1e-7, trial


def _both_kinds(task, coord):
    ta = TaskArrays.from_tasks([task])
    ca = CoordinationArrays.from_coordinations([coord]) if coord is not None else None
    return solve_arrays(ta, ca, large_threshold=10**9), solve_arrays(ta, ca, large_threshold=0)


def test_large_solver_matches_dense(rng):
    """The Riccati kind reaches the dense kind's optimum (objective within 1e-6 relative)
    on N = 20..80 tasks forced to each kind."""
    for trial in range(8):
        horizon = int(rng.integers(20, 81))
        task = TrackingTask(
            horizon=horizon, damping=float(rng.uniform(0.05, 2.0)),
            control_penalty=float(rng.uniform(0.3, 3.0)), margin=0.03,
            paddle_position=float(rng.normal(0.0, 0.5)),
            paddle_velocity=float(rng.normal(0.0, 0.05)),
            ball_position=float(rng.normal(0.0, 0.5)),
            ball_velocity=float(rng.normal(0.0, 0.02)),
            attention_dims=None if trial % 2 == 0 else int(rng.integers(1, horizon)),
            max_attention=50.0 if trial % 4 == 3 else None)
        coord = Coordination(1.0, 1.0, float(rng.normal(0.0, 0.3))) if trial % 3 == 0 else None
        dense, large = _both_kinds(task, coord)
        info = f"trial {trial}: dense status {dense.status[0]}, large {large.status[0]}"
        assert dense.status[0] == OPTIMAL and large.status[0] == OPTIMAL, info
        assert large.kkt_residual[0] <= 1e-6, info
        fd, fl = float(dense.objective[0]), float(large.objective[0])
        assert abs(fl - fd) <= 1e-6 * max(abs(fd), 1e-300), info
        np.testing.assert_allclose(large.control, dense.control, rtol=1e-5,
                                   atol=1e-7 * np.abs(dense.control).max())


@pytest.mark.skipif("large_threshold" not in inspect.signature(solve_many).parameters,
                    reason="solve_many has no large-horizon routing")
def test_routing_keeps_the_result_contract(rng):
    """solve_many with the threshold lowered gives the dense AttentionResult."""
    tasks = [TrackingTask(horizon=40, damping=0.3, ball_position=0.3, ball_velocity=0.01,
                          paddle_velocity=0.01),
             TrackingTask(horizon=30, damping=1.0, ball_position=-0.4, ball_velocity=0.02,
                          attention_dims=12)]
    coords = [Coordination(0.5, 1.0, 0.1), None]
    dense = solve_many(tasks, coords, large_threshold=10**9)
    large = solve_many(tasks, coords, large_threshold=0)
    for d, g in zip(dense, large, strict=True):
        assert_solved(g, fun=d.objective, rtol=1e-6)
        assert g.message == d.message
        assert g.attention.shape == d.attention.shape
        assert g.attention_dims == d.attention_dims
        for field in ("control", "paddle_position", "paddle_velocity"):
            assert np.allclose(getattr(g, field), getattr(d, field), rtol=1e-6, atol=1e-9)
        assert np.isclose(g.error, d.error, atol=1e-9)
        assert np.isclose(g.velocity_attention, d.velocity_attention, rtol=1e-6, atol=1e-12)


def test_kernel_kind_rule():
    """More than RICCATI_THRESHOLD free weights: the Riccati kind."""
    t = method.RICCATI_THRESHOLD
    assert method.kernel_kind(t, t) == method.DENSE
    assert method.kernel_kind(t + 1, t) == method.RICCATI


def test_full_horizon_thousand_steps():
    """A full-horizon N = 1000 tracking task (the finer-time-step family) is solved."""
    n = 1000
    task = TrackingTask(horizon=n, damping=10.0 / n, ball_velocity=0.5 / n, ball_position=0.3,
                        margin=0.03)
    res = solve_tracking(task)
    assert_solved(res)
    assert res.kkt_residual <= 1e-6
    assert abs(res.error) <= task.margin * (1 + 1e-9)


# full-horizon tasks whose zero-input miss is far outside the margin (the constraint is active
# at the optimum); before the floor of the start profile (0.5^60) the geometric start
# 0.5^|i - i_err| underflowed to ~1e-300 at N = 1000, mu / w^2 overflowed and the barrier
# never moved: not_converged, KKT residual 1.0, |E| = 0.0061 after 263 iterations
EXTREME = [
    TrackingTask(horizon=1000, damping=1.0, ball_position=0.3, ball_velocity=0.05),
    # certified since the start rule's second start (the paddle moving at 1e5 m/step first
    # carries E away from the ball): cost 1.2449e-05, the optimum of the old O(N) path
    TrackingTask(horizon=1000, damping=1.0, paddle_velocity=1e5),
    TrackingTask(horizon=500, damping=1.0, ball_position=0.3, ball_velocity=0.05),
    TrackingTask(horizon=200, damping=1.0, ball_position=0.3, ball_velocity=0.05),
    TrackingTask(horizon=200, damping=1.0, paddle_velocity=1e5),
]


@pytest.mark.parametrize("task", EXTREME,
                         ids=["N1000", "N1000_1", "N500", "N200", "N200_1"])
def test_large_extreme_full_horizon_is_optimal(task):
    res = solve_tracking(task)
    assert res.status is Status.OPTIMAL, res
    assert res.kkt_residual <= 1e-6
    assert abs(res.error) <= task.margin * (1 + 1e-9)
    assert abs(res.error) >= task.margin * (1 - 1e-6)  # the constraint is active


def test_stalled_coarse_stage_is_handed_to_newton():
    """The bench's ``wrong-way`` flight refined to N = 200 (damping 2, the paddle moving away):
    the coarse barrier stage stalled at a fixed μ (full Newton steps, decrement steady near
    3μ, above the old stall threshold 1e-3 f) and ran into the 300-iteration cap (306
    iterations). With the stall exit at ``BARRIER_STALL · f`` the point goes to KKT-Newton:
    far fewer iterations than the cap, and the optimum of the dense kind of the method."""
    from bimanual.attention.solver import SolverOptions
    from bimanual.bench.suite import horizon_families

    task = horizon_families()["wrong-way"][0](200)
    res = solve_tracking(task)
    assert res.status is Status.OPTIMAL
    assert res.iterations < SolverOptions().max_iterations // 2, res.iterations
    dense = solve_arrays(TaskArrays.from_tasks([task]), large_threshold=10**9)
    assert int(dense.status[0]) == OPTIMAL
    assert np.isclose(res.objective, dense.objective[0], rtol=1e-8, atol=0.0)
