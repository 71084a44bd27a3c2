"""Tests of the single-start references of :mod:`bimanual.bench.reference` (``slsqp_1d_solve``,
``ipopt_1d_solve``): the 1-D closed form they start from, the reference's own gradient of
``E`` against finite differences, and their optima against the multi-start references.

Everything here is the reference's own arithmetic (lifted matrices of
:class:`bimanual.PaddleModel` and NumPy linear algebra), checked against independent
computations: finite differences, the reference's full LQ, and the library's
:func:`bimanual.collision_error` (a different implementation of eq. 11).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from bimanual import Coordination, TrackingTask, collision_error
from bimanual.bench.reference import (
    ONE_D_SPREAD,
    ReferenceData,
    ipopt_1d_solve,
    ipopt_solve,
    slsqp_1d_solve,
    slsqp_solve,
)


def _tasks(seed: int, count: int, horizons=(4, 5, 6, 7, 8, 9, 10, 11, 12)
           ) -> list[TrackingTask]:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        t = TrackingTask(horizon=int(rng.choice(horizons)), damping=float(rng.uniform(0.2, 4)),
                         control_penalty=float(rng.uniform(0.5, 2)), margin=0.03,
                         paddle_position=float(rng.normal(0, 0.5)),
                         paddle_velocity=float(rng.normal(0, 0.2)),
                         ball_position=float(rng.normal(0, 0.5)),
                         ball_velocity=float(rng.normal(0, 0.1)),
                         attention_dims=None if len(out) % 2 == 0 else 3)
        if abs(ReferenceData(t).z_n) > 1.5 * t.margin:
            out.append(t)
    return out


def _coord(rng: np.random.Generator) -> Coordination:
    return Coordination(damping=float(rng.uniform(0.2, 4)), control_penalty=1.0,
                        position=float(rng.normal(0, 0.5)), margin=0.03, centering=1.0)


def test_one_d_closed_form():
    # E(q e_N) = z_N / (1 + q P_NN / r): against the reference's full LQ (normal equations)
    # and against the library's collision_error (eq. 11, another implementation)
    for t in _tasks(0, 12):
        data = ReferenceData(t)
        qstar = data.one_d_attention()
        assert qstar == pytest.approx(data.gamma * (abs(data.z_n) / t.margin - 1.0))
        for q in (0.0, 0.3 * qstar, qstar, 5.0 * qstar):
            w = np.zeros(data.m)
            w[data.i_err] = q
            e = data.one_d_error(q)
            assert data.error(w) == pytest.approx(e, rel=1e-10, abs=1e-14)
            full = np.zeros(t.horizon - 1)
            full[-1] = q
            assert collision_error(t, full) == pytest.approx(e, rel=1e-9, abs=1e-13)
            assert math.copysign(1.0, e) == data.active_side()  # E keeps the sign of z_N
        assert abs(data.one_d_error(qstar)) == pytest.approx(t.margin, rel=1e-12)


@pytest.mark.parametrize("coordinated", [False, True])
def test_error_gradient_against_finite_differences(coordinated):
    rng = np.random.default_rng(1)
    for t in _tasks(2, 8):
        data = ReferenceData(t, _coord(rng) if coordinated else None)
        w = data.scale * rng.lognormal(0.0, 1.0, data.m)
        g = data.error_grad(w)
        h = 1e-6 * np.maximum(w, 1e-3)
        fd = np.array([(data.error(w + h[j] * np.eye(data.m)[j])
                        - data.error(w - h[j] * np.eye(data.m)[j])) / (2 * h[j])
                       for j in range(data.m)])
        assert np.allclose(g, fd, rtol=1e-5, atol=1e-9 * np.abs(fd).max())


def test_one_d_start():
    rng = np.random.default_rng(3)
    for t in _tasks(4, 10):
        for coord in (None, _coord(rng)):
            data = ReferenceData(t, coord)
            w0 = data.one_d_start()
            k = data.free_dims
            assert np.all(w0[:k] > 0)  # no entry exactly 0
            assert w0[k - 1] == pytest.approx(data.one_d_attention())
            assert np.allclose(w0[:k - 1], ONE_D_SPREAD * w0[k - 1])
            if coord is not None:  # q_v[N]: no worse (1-D coordination term) than q_v = 0
                qv = w0[-1]
                assert qv >= 0
                assert qv**2 + data.qhat(qv) ** 2 <= data.qhat(0.0) ** 2 + 1e-15
    # capped below a finite bound
    t = dataclasses.replace(_tasks(5, 1)[0], max_attention=0.5)
    data = ReferenceData(t)
    assert np.all(data.one_d_start() <= 0.5)


@pytest.mark.parametrize("coordinated", [False, True])
def test_single_start_references_find_the_multistart_optimum(coordinated):
    pytest.importorskip("casadi")
    rng = np.random.default_rng(6)
    for t in _tasks(7, 6, horizons=(10,)):  # one IPOPT build per shape
        c = _coord(rng) if coordinated else None
        data = ReferenceData(t, c)
        best = min((x for x in (ipopt_solve(t, c, data=data), slsqp_solve(t, c, data=data))
                    if x["status"] == "optimal"), key=lambda x: x["objective"])
        for res in (slsqp_1d_solve(t, c, data=data), ipopt_1d_solve(t, c, data=data),
                    ipopt_1d_solve(t, c, data=data, formulation="sx")):
            assert res["status"] == "optimal" and res["runs"] in (1, 2), res["solver"]
            assert data.feasible(res["w"])
            assert res["objective"] == pytest.approx(best["objective"], rel=1e-6), res["solver"]
            # the answer sits on one side: |E| = eps
            assert abs(res["E"]) == pytest.approx(t.margin, rel=1e-6)


# Task 50 of the bench's seeded eq. (24) set: z_N = -0.042, but the optimum sits at
# E = +eps (the start's q_v[N] = 10.9 already carries the paddle past the ball, E(w0) = 0.27).
# Constraining the side sign(z_N) left SLSQP and IPOPT infeasible; the side is now taken from
# E at the start when the start violates |E| <= eps.
FAR_SIDE_TASK = TrackingTask(horizon=10, damping=0.3742861392096001, control_penalty=1.0,
                             margin=0.03, paddle_position=0.3944813347738164,
                             paddle_velocity=0.3049302927520745,
                             ball_position=0.24747756335440727,
                             ball_velocity=0.0990750918882416)
FAR_SIDE_COORD = Coordination(damping=1.4725613551650223, control_penalty=1.0,
                              position=-0.27196463881547994, margin=0.03, centering=1.0)


def test_far_side_optimum_of_the_full_problem():
    pytest.importorskip("casadi")
    data = ReferenceData(FAR_SIDE_TASK, FAR_SIDE_COORD)
    w0 = data.one_d_start()
    assert data.active_side() == -1.0 and data.start_side(w0) == 1.0
    best = ipopt_solve(FAR_SIDE_TASK, FAR_SIDE_COORD, data=data)
    assert best["status"] == "optimal" and best["E"] == pytest.approx(0.03, rel=1e-6)
    for res in (slsqp_1d_solve(FAR_SIDE_TASK, FAR_SIDE_COORD, data=data),
                ipopt_1d_solve(FAR_SIDE_TASK, FAR_SIDE_COORD, data=data)):
        assert res["status"] == "optimal", res["solver"]
        assert res["objective"] == pytest.approx(best["objective"], rel=1e-9)
