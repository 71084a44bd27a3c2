"""Cross-check of bimanual's attention method against independent references.

Hundreds of seeded random tasks of the tracking problem (eq. 10) and of the full problem
(eq. 24) are solved by :func:`bimanual.attention.solve_many` (batched) and by the
references of :mod:`bimanual.bench.reference` (multi-start CasADi/IPOPT and SciPy SLSQP). The
bimanual objective must be within 1e-6 (relative) of the best reference and never worse;
being better than both references is fine. Feasibility verdicts must agree.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from bimanual.attention.problems import Coordination, TrackingTask, solve_many
from bimanual.bench.reference import FEAS_TOL, ReferenceData, ipopt_solve, slsqp_solve

pytest.importorskip("casadi")

REL_TOL = 1e-6
ABS_TOL = 1e-12
N_TRACKING = 220
N_FULL = 200


def _random_task(rng: np.random.Generator, i: int) -> TrackingTask:
    return TrackingTask(
        horizon=10,
        damping=float(rng.uniform(0.2, 4.0)),
        control_penalty=float(rng.uniform(0.5, 2.0)),
        margin=0.03,
        paddle_position=float(rng.normal(0, 0.5)),
        paddle_velocity=float(rng.normal(0, 0.2)),
        ball_position=float(rng.normal(0, 0.5)),
        ball_velocity=float(rng.normal(0, 0.1)),
        attention_dims=None if i % 2 == 0 else 4,
    )


def _random_coordination(rng: np.random.Generator) -> Coordination:
    return Coordination(
        damping=float(rng.uniform(0.2, 4.0)),
        control_penalty=1.0,
        position=float(rng.normal(0, 0.5)),
        margin=float(rng.choice([0.03, 0.1, 0.3])),
        centering=float(rng.choice([1.0, 0.73, 0.55])),
    )


def _with_bounds(tasks, coords, rng, fraction):
    """Give ~``fraction`` of the tasks a max_attention bound: a factor in [0.05, 2] of the
    largest entry of the unbounded solution, so that some become infeasible."""
    free = solve_many(tasks, coords)
    out = []
    for t, res in zip(tasks, free, strict=True):
        w_max = max(float(np.max(res.attention)), float(res.velocity_attention))
        if w_max > 0 and rng.uniform() < fraction:
            bound = w_max * float(np.exp(rng.uniform(np.log(0.05), np.log(2.0))))
            t = TrackingTask(**{**t.__dict__, "max_attention": bound})
        out.append(t)
    return out


def _compare(tasks, coords):
    t0 = time.perf_counter()
    ours = solve_many(tasks, coords)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    rows = []
    for i, (t, c, r) in enumerate(zip(tasks, coords, ours, strict=True)):
        data = ReferenceData(t, c)
        n_random = 2 if c is None else 1
        a = ipopt_solve(t, c, data=data, seed=i, n_random=n_random)
        b = slsqp_solve(t, c, data=data, seed=i, n_random=n_random)
        feas = [x for x in (a, b) if x["status"] == "optimal"]
        best = min((x["objective"] for x in feas), default=math.nan)
        rows.append({"task": t, "coord": c, "ours": r, "ipopt": a, "slsqp": b,
                     "ref_feasible": bool(feas), "best": best})
    t_ref = time.perf_counter() - t0
    return {"rows": rows, "t_ours": t_ours, "t_ref": t_ref}


@pytest.fixture(scope="module")
def tracking():
    rng = np.random.default_rng(20240611)
    tasks = [_random_task(rng, i) for i in range(N_TRACKING)]
    tasks = _with_bounds(tasks, [None] * len(tasks), rng, 0.25)
    return _compare(tasks, [None] * len(tasks))


@pytest.fixture(scope="module")
def full():
    rng = np.random.default_rng(777)
    tasks = [_random_task(rng, i) for i in range(N_FULL)]
    coords = [_random_coordination(rng) for _ in tasks]
    tasks = _with_bounds(tasks, coords, rng, 0.15)
    return _compare(tasks, coords)


def _describe(row) -> str:
    r = row["ours"]
    return (f"task={row['task']!r} coord={row['coord']!r} bimanual={r.status.label} "
            f"{r.objective!r} ipopt={row['ipopt']['status']} {row['ipopt']['objective']!r} "
            f"slsqp={row['slsqp']['status']} {row['slsqp']['objective']!r}")


def _feasibility_disagreements(result):
    return [row for row in result["rows"]
            if (row["ours"].status.label == "optimal") != row["ref_feasible"]]


def _check_costs(result, label):
    """Where both bimanual and a reference found the task feasible, bimanual's objective
    is within REL_TOL of the best reference and never worse."""
    gaps, worse = [], []  # (ours - best) / best: > 0 means bimanual is worse
    for row in result["rows"]:
        if not row["ref_feasible"] or row["ours"].status.label == "infeasible":
            continue
        ours, best = row["ours"].objective, row["best"]
        gaps.append((ours - best) / max(best, ABS_TOL))
        if ours > best * (1 + REL_TOL) + ABS_TOL:
            worse.append(row)
    gaps = np.array(gaps)
    n_inf = sum(not row["ref_feasible"] for row in result["rows"])
    print(f"\n{label}: {len(result['rows'])} tasks ({n_inf} infeasible for the references), "
          f"{gaps.size} compared; worst gap bimanual-worse {gaps.max():.3e}, bimanual-better "
          f"{(-gaps).max():.3e}; feasibility disagreements "
          f"{len(_feasibility_disagreements(result))}; bimanual {result['t_ours']:.2f}s, "
          f"references {result['t_ref']:.2f}s")
    assert gaps.size >= 0.8 * len(result["rows"])
    assert not worse, f"{label}: bimanual worse than a reference on {len(worse)}: " + \
        "\n".join(_describe(x) for x in worse[:5])


def _check_feasibility(result, label):
    bad = _feasibility_disagreements(result)
    assert not bad, f"{label}: feasibility disagrees on {len(bad)}: " + "\n".join(
        _describe(x) for x in bad[:5])


def _check_results(result):
    for row in result["rows"]:
        r, t, c = row["ours"], row["task"], row["coord"]
        assert r.status.label in ("optimal", "infeasible"), _describe(row)
        assert str(r.status) == r.status.label
        assert isinstance(r.message, str) and r.message
        q = np.append(r.attention, r.velocity_attention)
        assert np.all(np.isfinite(q)) and math.isfinite(r.objective)
        assert np.all(q >= 0), _describe(row)
        if t.max_attention is not None:
            assert np.all(q <= t.max_attention), _describe(row)
        if r.status.label == "optimal":
            assert abs(r.error) <= t.margin * (1 + 1e-9), _describe(row)
            # the reported error and objective are the reference's at bimanual's point
            data = ReferenceData(t, c)
            w = np.append(r.attention[t.horizon - 1 - data.free_dims:],
                          [r.velocity_attention] if c is not None else [])
            assert abs(data.error(w) - r.error) <= 1e-9 * max(1.0, abs(r.error))
            assert abs(data.objective(w) - r.objective) <= 1e-9 * max(1.0, r.objective)
        else:
            assert abs(r.error) > t.margin * (1 - FEAS_TOL)


def test_tracking_costs_match_references(tracking):
    _check_costs(tracking, "tracking (eq. 10)")
    n_inf = sum(not row["ref_feasible"] for row in tracking["rows"])
    assert n_inf > 0, "the bounds should make some tasks infeasible"
    assert sum(row["task"].max_attention is not None and row["ref_feasible"]
               for row in tracking["rows"]) > 0, "some bounded tasks should stay feasible"


def test_tracking_feasibility_agrees(tracking):
    _check_feasibility(tracking, "tracking (eq. 10)")


def test_tracking_results_valid(tracking):
    _check_results(tracking)


def test_full_costs_match_references(full):
    _check_costs(full, "full (eq. 24)")


def test_full_feasibility_agrees(full):
    _check_feasibility(full, "full (eq. 24)")


def test_full_results_valid(full):
    _check_results(full)


def test_references_agree_with_each_other(tracking, full):
    for res in (tracking, full):
        for row in res["rows"]:
            a, b = row["ipopt"], row["slsqp"]
            if a["status"] == b["status"] == "optimal":
                lo = min(a["objective"], b["objective"])
                assert abs(a["objective"] - b["objective"]) <= 1e-5 * lo + 1e-9, \
                    _describe(row)


# Minimal instance found by this cross-check: with max_attention = 4.41 the task is feasible
# (min |E| over the box is < 0.03; IPOPT and SLSQP both reach |E| = 0.03 at cost 36.000235),
# but bimanual's phase I (L-BFGS-B on E^2) used to stop at |E| = 0.030136 from its three
# starts and report "infeasible"; it now uses ten starts.
PHASE_ONE_TASK = TrackingTask(horizon=10, damping=1.12, control_penalty=0.63, margin=0.03,
                              paddle_position=0.51, paddle_velocity=-0.06, ball_position=0.38,
                              ball_velocity=-0.166, max_attention=4.41)


def test_phase_one_minimal_instance():
    from bimanual.attention.problems import solve_tracking

    ref = ipopt_solve(PHASE_ONE_TASK)
    assert ref["status"] == "optimal" and abs(ref["objective"] - 36.000235357) < 1e-6
    r = solve_tracking(PHASE_ONE_TASK)
    assert r.status.label == "optimal"
    assert r.cost <= ref["objective"] * (1 + REL_TOL)


def test_missing_casadi_names_the_extra(monkeypatch):
    import sys

    import bimanual.bench.reference as ref

    monkeypatch.setitem(sys.modules, "casadi", None)
    monkeypatch.setattr(ref, "_SOLVERS", {})
    with pytest.raises(ImportError, match=r"pip install bimanual\[reference\]"):
        ref.ipopt_solve(TrackingTask())


# Found by `bimanual bench` (task 83 of its seeded full-problem set): the central path from
# the uniform start ended on the far side of the ball (E = +margin, objective 10.008) while
# the optimum approaches from the near side (E = -margin, objective 7.5213, IPOPT and SLSQP).
# The full problem now also starts from the tracking optimum with a 1-D search of q_v[N].
TWO_SIDED_TASK = TrackingTask(horizon=10, damping=0.25566027987164064,
                              paddle_position=1.0720587706819247,
                              paddle_velocity=0.08475077897037869,
                              ball_position=-0.7125216302385426,
                              ball_velocity=0.04400685037602546, margin=0.03,
                              control_penalty=1.0)
TWO_SIDED_COORD = Coordination(damping=1.8079351993313864, control_penalty=1.0,
                               position=-0.7528242572558372, margin=0.03, centering=1.0)


def test_two_sided_full_problem_instance():
    from bimanual.attention.problems import solve_attention

    ref = ipopt_solve(TWO_SIDED_TASK, TWO_SIDED_COORD)
    assert ref["status"] == "optimal"
    r = solve_attention(TWO_SIDED_TASK, TWO_SIDED_COORD)
    assert r.status.label == "optimal"
    assert r.objective <= ref["objective"] * (1 + REL_TOL)
