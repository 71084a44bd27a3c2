"""The one method (:mod:`bimanual.attention.method`): compiled and as Python, its kernel
against the NumPy kernel, its executed plan against the lifted model.

The optima themselves are checked against IPOPT and SLSQP in ``test_crosscheck.py``."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import random_task

from bimanual.attention import Coordination, SolverOptions, TrackingTask, solve_many
from bimanual.attention import method as c


def _pairs(rng, n, coordinated, bounded):
    tasks, coords = [], []
    for i in range(n):
        kw = {"attention_dims": None if i % 2 else 4}
        if bounded:
            kw["max_attention"] = float(rng.uniform(1.0, 50.0))
        tasks.append(random_task(rng, **kw))
        coords.append(Coordination(damping=float(rng.uniform(0.2, 4)), control_penalty=1.0,
                                   position=float(rng.normal(0, 0.5)),
                                   margin=float(rng.choice([0.03, 0.1])),
                                   centering=float(rng.choice([1.0, 0.73, 0.55])))
                      if coordinated else None)
    return tasks, coords


@pytest.mark.parametrize("coordinated", [False, True])
@pytest.mark.parametrize("bounded", [False, True])
def test_compiled_equals_python_twin(rng, coordinated, bounded):
    # the same source run by numba and as plain Python (python_twin): the same answers up
    # to floating-point contraction
    tasks, coords = _pairs(rng, 12, coordinated, bounded)
    fast = solve_many(tasks, coords, SolverOptions(backend="compiled"))
    ref = solve_many(tasks, coords, SolverOptions(backend="python"))
    for a, b in zip(fast, ref, strict=True):
        assert a.status == b.status, (a.message, b.message)
        assert a.objective == pytest.approx(b.objective, rel=1e-8, abs=1e-12)
        assert np.allclose(a.attention, b.attention, rtol=1e-5, atol=1e-8)
        if b.status.label == "optimal":
            assert a.kkt_residual <= 1e-6


@pytest.mark.parametrize("coordinated", [False, True])
def test_single_task_equals_batch(rng, coordinated):
    # one task alone and inside a batch large enough to run in parallel: the same answer
    from bimanual.attention import solve_attention

    tasks, coords = _pairs(rng, 80, coordinated, bounded=False)
    batch = solve_many(tasks, coords)
    for t, cc, b in list(zip(tasks, coords, batch, strict=True))[:20]:
        a = solve_attention(t, cc)
        assert a.status == b.status
        assert a.objective == pytest.approx(b.objective, rel=1e-12, abs=1e-15)
        assert np.allclose(a.control, b.control, rtol=1e-10, atol=1e-13)


@pytest.mark.parametrize("coordinated", [False, True])
@pytest.mark.parametrize("bounded", [False, True])
def test_single_task_path_matches_lifted_model(rng, coordinated, bounded):
    # the solver assembles each problem from closed forms and computes the executed plan
    # itself (bimanual.model.lq.attention_plan, .rollout). For its own weights the plan must equal
    # eq. (9) solved with the lifted matrices of PaddleModel (matrix powers, lq_tracking)
    # and q_hat eq. (20) from coordination_terms (the lifted matrices again)
    from bimanual import PaddleModel, lq_tracking, tracking_weights
    from bimanual.attention import estimate_next_attention, solve_attention
    from bimanual.attention.problems import coordination_terms

    tasks, coords = _pairs(rng, 40, coordinated, bounded)
    for t, cc in zip(tasks, coords, strict=True):
        a = solve_attention(t, cc)
        if a.status.label == "infeasible":
            continue
        n = t.horizon
        a_bar, b_bar = PaddleModel(t.damping, n).lifted()
        xd = np.zeros(2 * (n - 1))
        xd[1::2] = t.ball_trajectory()[1:]
        if cc is not None:
            xd[-2] = coordination_terms(t, cc).velocity_target
        q = tracking_weights(n, a.attention, a.velocity_attention)
        u, x = lq_tracking(a_bar, b_bar, t.paddle_state, xd, q, t.control_penalty)
        np.testing.assert_allclose(a.control, u, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(a.paddle_position, x[1::2], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(a.paddle_velocity, x[0::2], rtol=1e-7, atol=1e-9)
        assert a.error == pytest.approx(t.ball_at_collision - x[-1], abs=1e-9)
        assert a.control_cost == pytest.approx(t.control_penalty * u @ u, rel=1e-7, abs=1e-12)
        if cc is not None:
            qhat = estimate_next_attention(coordination_terms(t, cc), a.velocity_attention)
            assert a.estimated_next_attention == pytest.approx(qhat, rel=1e-9, abs=1e-12)


def test_single_path_zero_attention_at_the_rounding_edge():
    # |z_N| equals the margin to within an ulp: the single-task path must see the task as
    # trivial exactly when the batch path does (it once ran 301 barrier iterations to a
    # 1e-35 attention instead of reporting q = 0)
    from bimanual.attention import solve_attention

    t = TrackingTask(horizon=10, damping=1.1853071170875653, paddle_position=0.4314638547413545,
                     paddle_velocity=-0.11712353276759951, ball_position=-0.40914728649574217,
                     ball_velocity=0.03210001348557895, margin=0.4529005056725739)
    a, b = solve_attention(t), solve_many([t])[0]
    assert a.iterations == b.iterations == 0
    assert a.message == b.message
    assert a.cost == b.cost == 0.0


def test_single_path_degenerate_opposing_paddle_is_a_result():
    # an opposing damping so large that k_pL underflows to 0: a status, not an exception
    from bimanual.attention import solve_attention

    t = TrackingTask(ball_position=0.4)
    cc = Coordination(damping=1e200, control_penalty=1.0, position=0.1)
    a, b = solve_attention(t, cc), solve_many([t], [cc])[0]
    assert a.status == b.status
    assert np.isfinite(a.cost)


@pytest.mark.parametrize("zero", [False, True])
@pytest.mark.parametrize("rank_deficient", [False, True])
def test_error_terms_ldl_and_lu_paths_match_numpy(rng, zero, rank_deficient):
    """The compiled E, dE/dw, d2E/dw2 (LDL^T of P + r W^-1 for w > 0, pivoted LU when some
    w_i = 0) against the NumPy kernel (np.linalg.solve of rI + PW), w over 22 decades, P
    of full rank or singular (as for eq. 24 over the full horizon: m = N rows of N - 1
    inputs); and the gradient against central finite differences."""
    from bimanual.attention._kernel import error_terms

    m = 5
    for _ in range(40):
        rows = rng.normal(size=(m, m - 1 if rank_deficient else 9)) * np.exp(rng.uniform(-2, 2))
        p = rows @ rows.T
        z, r = rng.normal(size=m), float(np.exp(rng.uniform(-1, 1)))
        w = 10.0 ** rng.uniform(-16, 6, size=m)
        ws = c._workspace(m, m + 1, c.DENSE)
        # which branch runs: LDL^T exactly when every w_i > 0
        assert c._ldl_factor(p, w, r, ws[c._G])
        if zero:
            w[rng.integers(0, m)] = 0.0
            assert not c._ldl_factor(p, w, r, ws[c._G])
        e, ok = c._error_terms(p, z, w, r, m - 1, ws[c._G], ws[c._XK], ws[c._E], ws[c._KM],
                               ws[c._GE], ws[c._HE])
        assert ok
        e_ref, g_ref, h_ref, _ = error_terms(p[None], z[None], w[None], np.array([r]), m - 1)
        scale = np.abs(z).max()
        assert e == pytest.approx(e_ref[0], rel=1e-9, abs=1e-12 * scale)
        np.testing.assert_allclose(ws[c._GE], g_ref[0], rtol=1e-8,
                                   atol=1e-10 * np.abs(g_ref[0]).max())
        np.testing.assert_allclose(ws[c._HE], h_ref[0], rtol=1e-7,
                                   atol=1e-9 * np.abs(h_ref[0]).max())
        e1 = c._error(p, z, w, r, m - 1, ws[c._G], ws[c._X1])
        assert e1 == pytest.approx(e_ref[0], rel=1e-9, abs=1e-12 * scale)
        for i in np.nonzero(w > 1e-3)[0]:  # finite differences where a step fits
            h = 1e-6 * w[i]
            wp, wm = w.copy(), w.copy()
            wp[i] += h
            wm[i] -= h
            fd = (c._error(p, z, wp, r, m - 1, ws[c._G], ws[c._X1])
                  - c._error(p, z, wm, r, m - 1, ws[c._G], ws[c._X1])) / (2 * h)
            assert fd == pytest.approx(g_ref[0][i], rel=1e-4, abs=1e-8 * scale / w[i])


def test_reused_factors_give_the_same_bits(rng):
    """The method skips refactoring where ``g`` already holds the LDL^T factors at this
    very ``w`` (:func:`method._error_terms_at` after :func:`method._error_ldl`): E, dE/dw
    and d2E/dw2 must be those of a fresh :func:`method._error_terms`, bit for bit; and
    ``_error_ldl`` says "factored" only when the LDL^T branch ran."""
    m = 6
    for _ in range(20):
        rows = rng.normal(size=(m, 9)) * np.exp(rng.uniform(-2, 2))
        p = rows @ rows.T
        z, r = rng.normal(size=m), float(np.exp(rng.uniform(-1, 1)))
        w = 10.0 ** rng.uniform(-8, 4, size=m)
        fresh, reuse = c._workspace(m, m + 1, c.DENSE), c._workspace(m, m + 1, c.DENSE)
        e0, ok0 = c._error_terms(p, z, w, r, m - 1, fresh[c._G], fresh[c._XK], fresh[c._E],
                                 fresh[c._KM], fresh[c._GE], fresh[c._HE])
        e1, factored = c._error_ldl(p, z, w, r, m - 1, reuse[c._G], reuse[c._X1])
        assert factored and e1 == pytest.approx(e0, rel=1e-14)  # (r y/w against r y (1/w))
        e2, ok2 = c._error_terms_at(p, z, w, r, m - 1, reuse[c._G], reuse[c._XK],
                                    reuse[c._E], reuse[c._KM], reuse[c._GE], reuse[c._HE],
                                    True)
        assert ok0 and ok2 and e2 == e0
        for k in (c._E, c._GE, c._HE, c._KM):
            assert np.array_equal(reuse[k], fresh[k])
        # stale factors (those of another w) give other numbers: the flag is what matters
        c._error_ldl(p, z, 2.0 * w, r, m - 1, reuse[c._G], reuse[c._X1])
        e3, _ = c._error_terms_at(p, z, w, r, m - 1, reuse[c._G], reuse[c._XK], reuse[c._E],
                                  reuse[c._KM], reuse[c._GE], reuse[c._HE], True)
        assert e3 != e0
        w[0] = 0.0  # the pivoted LU branch: nothing to reuse
        assert c._error_ldl(p, z, w, r, m - 1, reuse[c._G], reuse[c._X1])[1] is False


def test_ldl_factor_refuses_overflowing_weights():
    """w so small that r / w_i overflows (or not finite) goes to the LU branch."""

    p = np.eye(3) + 0.5
    a = np.empty((3, 3))
    for bad in (1e-310, 0.0, -1.0, np.inf, np.nan):
        assert not c._ldl_factor(p, np.array([1.0, 1.0, bad]), 1.0, a)
    assert not c._ldl_factor(p, np.array([1.0, 1.0, 1e-299]), 1e10, a)
    assert c._ldl_factor(p, np.array([1.0, 1.0, 1e-299]), 1.0, a)


def test_barrier_option_is_validated():
    with pytest.raises(ValueError, match="SolverOptions.barrier must be 'primal' or"):
        SolverOptions(barrier="dual")
    assert SolverOptions().barrier == "primal"


def test_barrier_default_is_the_primal_barrier(rng):
    # the default settings carry primal_dual = 0 (entry 9, method._PD), and barrier="primal"
    # is the default
    assert c._PD == 9
    assert SolverOptions().settings()[9] == 0.0
    assert SolverOptions(barrier="primal-dual").settings()[9] == 1.0
    tasks, coords = _pairs(rng, 6, True, bounded=True)
    a = solve_many(tasks, coords)
    b = solve_many(tasks, coords, SolverOptions(barrier="primal"))
    assert [x.objective for x in a] == [y.objective for y in b]


@pytest.mark.parametrize("coordinated", [False, True])
@pytest.mark.parametrize("bounded", [False, True])
def test_primal_dual_barrier(rng, coordinated, bounded):
    # SolverOptions(barrier="primal-dual"): the same source compiled and as Python; every
    # random task certified; nearly all at the primal barrier's optimum (the problem is not
    # convex: a different path can end in another local optimum, rarely on these tasks;
    # benchmarks/README.md gives the measurement on ~100,000 tasks); fewer iterations in
    # total (barrier, Newton and phase I together)
    tasks, coords = _pairs(rng, 60, coordinated, bounded=bounded)
    pd = SolverOptions(backend="compiled", barrier="primal-dual")
    a = solve_many(tasks, coords, SolverOptions(backend="compiled"))
    b = solve_many(tasks, coords, pd)
    assert all(x.status.label == "optimal" and x.kkt_residual <= 1e-6
               for x, y in zip(b, a, strict=True) if y.status.label == "optimal")
    same = sum(abs(x.objective - y.objective) <= 1e-9 * max(abs(x.objective), 1e-12)
               for x, y in zip(a, b, strict=True))
    assert same >= 57
    assert sum(x.iterations for x in b) < sum(x.iterations for x in a)
    twin = solve_many(tasks[:8], coords[:8], SolverOptions(backend="python",
                                                           barrier="primal-dual"))
    for x, y in zip(b[:8], twin, strict=True):
        assert x.status == y.status
        assert x.objective == pytest.approx(y.objective, rel=1e-8, abs=1e-12)


@pytest.mark.xfail(strict=True, reason=(
    "not scale-free: the first barrier parameter is f(w0)/n with f(w0) floored at 1e-12 "
    "(method._two_stage), so a task whose start costs less takes more iterations (20 -> 33 "
    "-> 62 at N = 10 for s = 1, 1e-8, 1e-12). Dropping the floor made this pass but took "
    "benchmarks/large_horizons.py's 'toward' flight at N = 2500 and 2800 from 145 to 417 "
    "iterations (2.5 s): see benchmarks/README.md"))
@pytest.mark.parametrize("horizon", [10, 200])  # the dense kernel, the O(N) kernel
def test_barrier_is_scale_free(horizon):
    """E depends on the weights through ``W / r`` only (eq. 11), so scaling the control
    penalty ``r`` by ``s`` scales every optimal weight by ``s`` and the objective by ``s²``.
    A scale-free method takes the same path: the same iterations, ``f / s²`` the same."""
    base = TrackingTask(horizon=horizon, damping=1.0, control_penalty=1.0, margin=0.03,
                        paddle_position=0.0, paddle_velocity=0.0, ball_position=0.3,
                        ball_velocity=0.05)
    ref = solve_many([base])[0]
    for s in (1e-4, 1e-8, 1e-12):
        res = solve_many([replace(base, control_penalty=s)])[0]
        assert res.status == ref.status
        assert res.objective / s**2 == pytest.approx(ref.objective, rel=1e-9)
        assert res.iterations == ref.iterations, (s, res.iterations, ref.iterations)
