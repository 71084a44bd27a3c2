"""The compiled fast path (numba) against the NumPy implementation of the same method."""

import numpy as np
import pytest
from conftest import random_task

from bimanual.attention import Coordination, SolverOptions, TrackingTask, solve_many
from bimanual.attention._compiled import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")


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
def test_compiled_equals_numpy(rng, coordinated, bounded):
    tasks, coords = _pairs(rng, 120, coordinated, bounded)
    fast = solve_many(tasks, coords, SolverOptions(backend="compiled"))
    ref = solve_many(tasks, coords, SolverOptions(backend="numpy"))
    for a, b in zip(fast, ref, strict=True):
        assert a.status == b.status, (a.message, b.message)
        if b.status.label == "optimal":
            assert a.objective == pytest.approx(b.objective, rel=1e-8, abs=1e-12)
            assert np.allclose(a.attention, b.attention, rtol=1e-5, atol=1e-8)
            assert a.kkt_residual <= 1e-6


def test_backend_option_is_validated():
    with pytest.raises(ValueError, match="backend"):
        SolverOptions(backend="gpu")


@pytest.mark.parametrize("coordinated", [False, True])
def test_single_task_fast_path_equals_batch_path(rng, coordinated):
    # solve_tracking / solve_attention take a direct compiled path for one small task; it
    # runs the same algorithm (same starts) as the batched solve_many
    from bimanual.attention import solve_attention, solve_tracking

    tasks, coords = _pairs(rng, 80, coordinated, bounded=False)
    batch = solve_many(tasks, coords)
    for t, c, b in zip(tasks, coords, batch, strict=True):
        a = solve_attention(t, c) if coordinated else solve_tracking(t)
        assert a.status == b.status
        assert a.objective == pytest.approx(b.objective, rel=1e-9, abs=1e-12)
        assert np.allclose(a.control, b.control, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("coordinated", [False, True])
@pytest.mark.parametrize("bounded", [False, True])
def test_single_task_path_matches_lifted_model(rng, coordinated, bounded):
    # the single-task compiled path assembles the problem from closed forms and computes the
    # executed plan itself. Its optimum must equal the NumPy backend's, and its plan (u, x,
    # E, q_hat) for its own weights must equal eq. (9) / eq. (2) evaluated with the lifted
    # matrices of PaddleModel (problems._kernel / problems._result, matrix powers)
    from bimanual.attention import solve_attention
    from bimanual.attention.problems import _kernel, _result, coordination_terms

    tasks, coords = _pairs(rng, 40, coordinated, bounded)
    for t, c in zip(tasks, coords, strict=True):
        a = solve_attention(t, c)
        b = solve_attention(t, c, SolverOptions(backend="numpy"))
        assert a.status == b.status, (a.message, b.message)
        if b.status.label != "optimal":
            continue
        assert a.objective == pytest.approx(b.objective, rel=1e-8, abs=1e-12)
        terms = coordination_terms(t, c) if c is not None else None
        k = t.free_dims
        w = a.attention[-k:] if c is None else np.append(a.attention[-k:],
                                                         a.velocity_attention)
        ref = _result(t, terms, _kernel(t, terms), w, 0, a.error, a.multiplier, 1, 0.0)
        assert a.attention_dims == ref.attention_dims
        for field in ("attention", "control", "paddle_position", "paddle_velocity"):
            assert np.allclose(getattr(a, field), getattr(ref, field), rtol=1e-7,
                               atol=1e-9), field
        for field in ("velocity_attention", "estimated_next_attention", "error", "cost",
                      "control_cost", "objective"):
            assert getattr(a, field) == pytest.approx(getattr(ref, field), rel=1e-7,
                                                      abs=1e-10), field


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
    c = Coordination(damping=1e200, control_penalty=1.0, position=0.1)
    a, b = solve_attention(t, c), solve_many([t], [c])[0]
    assert a.status == b.status


@pytest.mark.parametrize("zero", [False, True])
@pytest.mark.parametrize("rank_deficient", [False, True])
def test_error_terms_ldl_and_lu_paths_match_numpy(rng, zero, rank_deficient):
    """The compiled E, dE/dw, d2E/dw2 (LDL^T of P + r W^-1 for w > 0, pivoted LU when some
    w_i = 0) against the NumPy kernel (np.linalg.solve of rI + PW), w over 22 decades, P
    of full rank or singular (as for eq. 24 over the full horizon: m = N rows of N - 1
    inputs); and the gradient against central finite differences."""
    from bimanual.attention import _compiled as c
    from bimanual.attention._kernel import error_terms

    m = 5
    for _ in range(40):
        rows = rng.normal(size=(m, m - 1 if rank_deficient else 9)) * np.exp(rng.uniform(-2, 2))
        p = rows @ rows.T
        z, r = rng.normal(size=m), float(np.exp(rng.uniform(-1, 1)))
        w = 10.0 ** rng.uniform(-16, 6, size=m)
        ws = c._workspace(m)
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


def test_ldl_factor_refuses_overflowing_weights():
    """w so small that r / w_i overflows (or not finite) goes to the LU branch."""
    from bimanual.attention import _compiled as c

    p = np.eye(3) + 0.5
    a = np.empty((3, 3))
    for bad in (1e-310, 0.0, -1.0, np.inf, np.nan):
        assert not c._ldl_factor(p, np.array([1.0, 1.0, bad]), 1.0, a)
    assert not c._ldl_factor(p, np.array([1.0, 1.0, 1e-299]), 1e10, a)
    assert c._ldl_factor(p, np.array([1.0, 1.0, 1e-299]), 1.0, a)
