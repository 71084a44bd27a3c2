"""The method (:mod:`bimanual.attention.method`): compiled and as Python, its executed plan
against the lifted model, its certificate recomputed independently, the dense and the Riccati
kind of data on the same tasks, long horizons, the start list on the local minima of large
``|z|``, reach and ``N = 2``.

The optima are checked against multi-start IPOPT and SLSQP in ``test_crosscheck.py`` and
``test_readings.py``."""

import warnings

import numpy as np
import pytest
from conftest import random_task
from helpers import assert_solved

from bimanual import Status
from bimanual.attention import (
    Coordination,
    SolverOptions,
    TrackingTask,
    coordination_terms,
    estimate_next_attention,
    solve_attention,
    solve_many,
    solve_tracking,
)
from bimanual.attention.assembly import attention_space
from bimanual.attention.batch import CoordinationArrays, TaskArrays, solve_arrays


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
        assert a.objective == pytest.approx(b.objective, rel=1e-10, abs=1e-14)
        assert np.allclose(a.attention, b.attention, rtol=1e-8, atol=1e-12)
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
    # the solver assembles each problem from closed forms and executes the plan itself
    # (method._execute: the residuals of eq. 9, attention_plan, rollout). For its own weights
    # the plan must equal eq. (9) with the lifted matrices of PaddleModel (matrix powers)
    # solved independently here (NumPy's solve of the normal equations), and q_hat of eq. (20)
    # from coordination_terms
    from bimanual import PaddleModel, tracking_weights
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
        zz = xd - a_bar @ t.paddle_state
        h = t.control_penalty * np.eye(n - 1) + b_bar.T @ (q[:, None] * b_bar)
        u = np.linalg.solve(h, b_bar.T @ (q * zz))
        x = a_bar @ t.paddle_state + b_bar @ u
        np.testing.assert_allclose(a.control, u, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(a.paddle_position, x[1::2], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(a.paddle_velocity, x[0::2], rtol=1e-7, atol=1e-9)
        assert a.error == pytest.approx(t.ball_at_collision - x[-1], abs=1e-9)
        assert a.control_cost == pytest.approx(t.control_penalty * u @ u, rel=1e-7, abs=1e-12)
        if cc is not None:
            qhat = estimate_next_attention(coordination_terms(t, cc), a.velocity_attention)
            assert a.estimated_next_attention == pytest.approx(qhat, rel=1e-9, abs=1e-12)


def test_single_path_zero_attention_at_the_rounding_edge():
    # |z_N| equals the margin to within an ulp: q = 0 is optimal, reported as such by the
    # single and the batch call alike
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


def _weights(task, coord, res):
    """The attention-space weights of a returned point (free position steps, then q_v[N])."""
    w = np.asarray(res.attention, dtype=float)[task.horizon - 1 - task.free_dims:]
    return np.append(w, res.velocity_attention) if coord is not None else w


def _kkt_terms(task, coord, w):
    """The terms of the KKT conditions at ``w``, recomputed here with NumPy from the
    attention-space data: ``∇f``, ``λσ∇E`` (``λ`` by least squares over the weights off their
    bounds, ``∇E_j = -e_j k_j`` from NumPy's solves, not the kernel), the weights off their
    bounds and ``|E|``."""
    space = attention_space(task, coord)
    r, ie = space.control_penalty, space.i_err
    mat = r * np.eye(len(w)) + space.p * w[None, :]
    e = r * np.linalg.solve(mat, space.z)
    kk = np.linalg.solve(mat, space.p[:, ie])
    a = -np.sign(e[ie]) * e * kk
    g = 2.0 * w
    if coord is not None:
        from bimanual.attention.objective import estimate
        qhat, dq, _ = estimate(float(w[-1]), space.coord)
        g[-1] += 2.0 * qhat * dq
    top = np.inf if task.max_attention is None else task.max_attention
    free = (w > 0) & (w < top)
    lam = max(-(g[free] @ a[free]) / (a[free] @ a[free]), 0.0) if free.any() else 0.0
    return g, lam * a, free, abs(e[ie])


def _kkt(task, coord, res, w=None):
    """The relative KKT residual of a returned point (or of ``w``) and ``|E|``: ``∇f + λσ∇E``
    bound-projected (:func:`_kkt_terms`), relative to the largest term."""
    w = _weights(task, coord, res) if w is None else w
    g, la, free, err = _kkt_terms(task, coord, w)
    top = np.inf if task.max_attention is None else task.max_attention
    rg = g + la
    viol = np.where(w <= 0, np.maximum(-rg, 0), np.where(w >= top, np.maximum(rg, 0),
                                                         np.abs(rg)))
    scale = max(np.abs(g).max(), np.abs(la).max(), 2 * np.abs(w).max(), 1e-300)
    return viol.max() / scale, err


def _position_residual(task, coord, w):
    """The largest stationarity residual of a free position weight relative to its own terms,
    ``|2 w_j + λσ ∂E/∂w_j| / (|2 w_j| + |λσ ∂E/∂w_j|)``: where the position weights are tiny
    beside ``q_vR[N]`` the residual of :func:`_kkt`, relative to the largest term of all, cannot
    see whether each of them is stationary."""
    g, la, free, _ = _kkt_terms(task, coord, w)
    pos = free.copy()
    pos[task.free_dims:] = False  # (q_v[N] last)
    if not pos.any():
        return 0.0
    return float((np.abs(g + la)[pos] / (np.abs(g) + np.abs(la))[pos]).max())


@pytest.mark.parametrize("coordinated", [False, True])
@pytest.mark.parametrize("bounded", [False, True])
def test_optimal_points_satisfy_the_kkt_conditions(rng, coordinated, bounded):
    tasks, coords = _pairs(rng, 30, coordinated, bounded)
    for t, cc, res in zip(tasks, coords, solve_many(tasks, coords), strict=True):
        if res.status is Status.INFEASIBLE:
            continue
        assert_solved(res)
        kkt, err = _kkt(t, cc, res)
        assert kkt <= 1e-6 and err <= t.margin * (1 + 1e-9), (t, cc, kkt, err)


def _both_kinds(task, coord):
    ta = TaskArrays.from_tasks([task])
    ca = CoordinationArrays.from_coordinations([coord]) if coord is not None else None
    return solve_arrays(ta, ca, large_threshold=10**9), solve_arrays(ta, ca, large_threshold=0)


def test_riccati_kind_reaches_the_dense_optimum(rng):
    """The O(N) kind of data (Riccati products, conjugate gradients) and the dense kind on the
    same tasks, N = 20..80: the same status and optimum (1e-8 relative)."""
    for trial in range(10):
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
        info = f"trial {trial}: dense {dense.status[0]}, large {large.status[0]}"
        assert dense.status[0] == large.status[0], info
        if dense.status[0] == 0:
            fd, fl = float(dense.objective[0]), float(large.objective[0])
            assert abs(fl - fd) <= 1e-8 * max(abs(fd), 1e-300), info
            np.testing.assert_allclose(large.control, dense.control, rtol=1e-6,
                                       atol=1e-8 * np.abs(dense.control).max())


# full-horizon tasks whose zero-input miss is far outside the margin, on the Riccati kind
LONG = [
    TrackingTask(horizon=1000, damping=1.0, ball_position=0.3, ball_velocity=0.05),
    TrackingTask(horizon=1000, damping=1.0, paddle_velocity=1e5),
    TrackingTask(horizon=1000, damping=0.01, ball_velocity=0.5 / 1000, ball_position=0.3),
    TrackingTask(horizon=200, damping=1.0, paddle_velocity=1e5),
]


@pytest.mark.parametrize("task", LONG, ids=["N1000", "N1000-fast-paddle", "N1000-refined",
                                            "N200-fast-paddle"])
def test_long_horizons_are_optimal_on_the_margin(task):
    res = solve_tracking(task)
    assert_solved(res)
    assert res.kkt_residual <= 1e-6
    # E = z - C u cancels the zero-input errors: known to about 64 ulp of max |z| (a paddle
    # at 1e5 m/step is 6e4 m from the ball)
    tol = 1e-9 * task.margin + 64 * np.finfo(float).eps * np.abs(attention_space(task).z).max()
    assert task.margin - tol <= abs(res.error) <= task.margin + tol


# long eq. (24) tasks whose position weights are tiny beside q_vR[N] (f is almost all the
# coordination term): the spike of attention the first steps leave on the pivot has to be
# spread over the window, by the pivot's change and the bound-fixed weights' decrement
LONG_FULL = [
    (TrackingTask(horizon=300, damping=0.050523381400190095, control_penalty=1.0, margin=0.03,
                  paddle_position=-1.4461879105349689, paddle_velocity=0.011606400326490091,
                  ball_position=6.328039754944745, ball_velocity=-0.0023514752779272736),
     Coordination(damping=2.575064624705524, control_penalty=1.0,
                  position=0.1613348794375267, margin=0.03)),
    (TrackingTask(horizon=300, damping=0.09545300633792594, control_penalty=1.0, margin=0.03,
                  paddle_position=-0.48192092628531086, paddle_velocity=0.0033249713261382474,
                  ball_position=10.333589212672374, ball_velocity=0.010897564973742285),
     Coordination(damping=1.9576554272151157, control_penalty=1.0,
                  position=-0.29525892821542954, margin=0.03)),
]


@pytest.mark.parametrize("pair", LONG_FULL, ids=["N300-spike", "N300-window"])
def test_long_coordinated_tasks_are_certified(pair):
    """Certified, and the KKT conditions recomputed here from the dense attention space
    (NumPy's solves, :func:`_kkt`) hold; the dense kind of data reaches the same optimum."""
    task, coord = pair
    res = solve_attention(task, coord)
    assert_solved(res)
    kkt, err = _kkt(task, coord, res)
    assert kkt <= 1e-6 and err <= task.margin * (1 + 1e-9), (kkt, err)
    # each free position weight stationary on its own scale (the spike spread over the window)
    assert _position_residual(task, coord, _weights(task, coord, res)) <= 1e-6
    dense, large = _both_kinds(task, coord)
    assert dense.status[0] == large.status[0] == 0
    fd, fl = float(dense.objective[0]), float(large.objective[0])
    assert abs(fl - fd) <= 1e-8 * fd


@pytest.mark.parametrize("pair", LONG_FULL, ids=["N300-spike", "N300-window"])
def test_the_position_residual_rejects_a_perturbed_point(pair):
    """The per-weight residual of :func:`_position_residual` can fail: the position weights of
    the certified point moved by 1e-4 of themselves fail it, while the residual relative to the
    largest term (:func:`_kkt`) still passes there (``q_vR[N]``'s terms dominate its scale)."""
    task, coord = pair
    res = solve_attention(task, coord)
    w = _weights(task, coord, res)
    k = task.free_dims
    w[:k] *= 1.0 + 1e-4 * np.random.default_rng(0).standard_normal(k)
    assert _position_residual(task, coord, w) > 1e-6
    assert _kkt(task, coord, res, w)[0] <= 1e-6


def test_the_window_starts_reach_the_early_window():
    """A ball metres away (large |z|): the optimum is a window of early attention (steps 3
    and 4) plus q_p[N]; the closed-form start alone ends in the late window's local minimum
    (0.8 % more). IPOPT from 12 starts (bimanual.bench.reference) agrees with the optimum."""
    from bimanual.bench.reference import ipopt_solve

    task = TrackingTask(horizon=10, damping=0.8025091291495081, control_penalty=1.0,
                        margin=0.03, paddle_position=0.0, paddle_velocity=0.0,
                        ball_position=-1.056, ball_velocity=-0.35)
    res = solve_tracking(task)
    assert_solved(res)
    ref = ipopt_solve(task, n_random=10, seed=0)
    assert res.objective <= ref["objective"] * (1 + 1e-9)


def test_horizon_two_and_zero_attention():
    # no input reaches x_p[2]: infeasible beyond the margin, q = 0 inside it
    far = solve_tracking(TrackingTask(horizon=2, ball_position=1.0, ball_velocity=0.0))
    near = solve_tracking(TrackingTask(horizon=2, ball_position=0.01, ball_velocity=0.0))
    assert far.status is Status.INFEASIBLE and "horizon 2" in far.message
    assert near.status is Status.OPTIMAL and near.iterations == 0 and near.cost == 0.0


def test_unbounded_tasks_beyond_double_precision_say_so():
    res = solve_tracking(TrackingTask(ball_position=1e300))
    assert res.status is Status.INFEASIBLE and "overflow" in res.message


def test_options_bound_the_work(rng):
    tasks = [random_task(rng) for _ in range(5)]
    few = solve_many(tasks, options=SolverOptions(max_iterations=1))
    assert all(r.iterations <= 4 for r in few)  # one iteration from each of four starts
    assert {r.status for r in few} <= {Status.OPTIMAL, Status.NOT_CONVERGED}


def test_inputs_are_not_mutated(rng):
    task = random_task(rng)
    coord = Coordination(1.0, 1.0, 0.1)
    before = (task, coord)
    solve_attention(task, coord)
    assert (task, coord) == before


@pytest.mark.parametrize("cols, position", [
    ([-0.35414844921802446, 7.5322955189555675e-28, -0.3241484416155827,
      -4.639304283643098e-10], -0.29414844149603575),
    ([0.04928176030774567, 4.249576291194905e-28, 0.07928176459689742,
      -2.6174065865266114e-10], 0.10928176466434351)])
def test_a_miss_just_beyond_the_margin_is_certified(cols, position):
    # |z_N| exceeds ε by about 1e-9 m (rallies of strong coordination with ε_c = ε): the
    # optimum is within rounding of the linear limit w = δ a/|a|², f = δ²/|a|² (a = -σ∇E at
    # w = 0); its KKT residual is at the floor that the rounding of E sets
    p1, v1, y1, vy = cols
    t = TrackingTask(horizon=10, attention_dims=4, damping=3.8772094549751706,
                     paddle_position=p1, paddle_velocity=v1, ball_position=y1,
                     ball_velocity=vy, margin=0.03, max_attention=1e4)
    res = solve_tracking(t)
    assert res.status == Status.OPTIMAL
    space = attention_space(t)
    z, ie = space.z, space.i_err
    a = -np.sign(z[ie]) * z * space.p[:, ie] / t.control_penalty
    delta = abs(z[ie]) - t.margin
    # (rounding of f relative: that of E over δ; the linearisation's error is O(δ/|z|))
    tol = 4 * 64 * np.finfo(float).eps * np.abs(z).max() / delta + 10 * delta / abs(z[ie])
    assert res.cost == pytest.approx(delta**2 / (a @ a), rel=tol)
    coord = Coordination(damping=t.damping, control_penalty=1.0, position=position,
                         margin=0.03)
    full = solve_attention(t, coord)
    assert full.status == Status.OPTIMAL
    # no dearer than a feasible point: the tracking optimum with q_v[N] = 0 and its charge
    zero = estimate_next_attention(coordination_terms(t, coord), 0.0)
    assert full.objective <= (res.cost + zero**2) * (1 + 1e-9)


@pytest.mark.parametrize("tolerance", [0.9, 0.3, 1e-3])
def test_a_loose_tolerance_never_certifies_a_worse_point(tolerance):
    # Newton may stop early, but `optimal` still means a relative KKT residual of 1e-6
    t = TrackingTask(ball_position=0.3)
    best = solve_tracking(t)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loose = solve_tracking(t, SolverOptions(tolerance=tolerance))
    if loose.status == Status.OPTIMAL:
        assert loose.kkt_residual <= 1e-6
        assert loose.objective == pytest.approx(best.objective, rel=1e-9)
    else:
        assert loose.status == Status.NOT_CONVERGED


def test_the_armijo_decrement_of_bound_fixed_weights_is_taken_at_each_trial_point():
    """Bertsekas' projected Armijo rule: the decrement of a trial point Π(w + t d) is t times
    the free weights' Newton part plus rg_j (Π(w + t d)_j - w_j) of each bound-fixed weight at
    that point. A fixed weight clipped at t = 1 but not at t = 0.5 tells it apart from the
    full-step decrement scaled by t."""
    from bimanual.attention.method import _trial

    w = np.array([0.5, 0.2, 1.0, 0.3])
    d = np.array([0.4, -0.3, 0.2, -0.1])
    lo, hi = np.zeros(4), np.array([2.0, 2.0, 1.0, 2.0])
    rg = np.array([-1.0, 0.8, -0.5, 0.6])  # the reduced gradient
    free = np.array([True, False, False, True])
    dec = float(np.sum(np.where(free, rg * d, 0.0)))  # the free part at the full step
    wt = np.empty(4)
    for t in (1.0, 0.5, 0.25):
        point = np.clip(w + t * d, lo, hi)
        want = t * dec + float(np.sum(np.where(free, 0.0, rg * (point - w))))
        assert _trial(w, d, lo, hi, rg, free, t, dec, wt) == pytest.approx(want, rel=1e-14)
        np.testing.assert_allclose(wt, point, rtol=1e-15, atol=0.0)
    full = np.clip(w + d, lo, hi)
    scaled = 0.5 * (dec + float(np.sum(np.where(free, 0.0, rg * (full - w)))))
    assert abs(_trial(w, d, lo, hi, rg, free, 0.5, dec, wt) - scaled) > 1e-3
