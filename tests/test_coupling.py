"""Coupled actuators (docs/coupling.md): the joint plan against a QP solver with the coupled
dynamics as constraints, the coupled attention problems against IPOPT (best of a multi-start,
the dynamics written out in ``bimanual.bench.coupled_reference``), the plan-dependent charge's
derivatives against finite differences, κ = 0 against today's rallies, the scenario key and
its errors, the simulator's idle paddle, the stability analysis and the study."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from helpers import run_main

import bimanual
from bimanual import Coupling, coupled_coordination
from bimanual._errors import TaskError
from bimanual.attention.problems import solve_attention, solve_tracking
from bimanual.bench.coupled_reference import random_coupled_task
from bimanual.model.dynamics import PaddleModel
from bimanual.rally.scenarios import ScenarioError, parse_scenario, shipped_scenarios
from bimanual.rally.simulator import simulate_rallies, simulate_rally


def _case(rng: np.random.Generator, idle: str, centering: float | None, strength=None):
    """A random task of the shipped kind (N = 10, 4 free steps), its coupling and (with
    ``centering``) its coordination."""
    task = random_coupled_task(rng)
    kappa = float(rng.choice([-0.5, -0.25, 0.25, 0.5, 0.75])) if strength is None else strength
    cpl = Coupling(strength=kappa, idle=idle, damping=float(rng.uniform(1, 7)),
                   control_penalty=float(rng.uniform(0.5, 2)),
                   velocity=float(rng.uniform(-0.3, 0.3)), position=float(rng.uniform(-1, 1)))
    coord = None if centering is None else coupled_coordination(
        cpl, 10, margin=float(rng.choice([0.0105, 0.118])), centering=centering)
    return task, cpl, coord


# ---------------------------------------------------------------- the joint LQ against a QP


@pytest.mark.parametrize("idle", ["passive", "active"])
@pytest.mark.parametrize("centering", [None, 1.0, 0.55])
def test_joint_plan_is_the_qp_of_the_coupled_dynamics(idle, centering):
    """For given attention weights the executed joint plan (both inputs, both paddles'
    states) is the minimiser of the joint LQ written as a QP over states and inputs with the
    coupled dynamics as equality constraints (CVXPY, Clarabel)."""
    from bimanual.bench.coupled_reference import joint_lq_qp

    rng = np.random.default_rng(3)
    for _ in range(2):
        task, cpl, coord = _case(rng, idle, centering)
        w = rng.uniform(0.5, 30.0, 4 + (coord is not None))
        res = solve_attention(task, coord, coupling=cpl)  # for the plan's shapes and path
        from bimanual.attention.solver import execute_plan
        from bimanual.config import coupling_columns, opposing_columns, task_columns

        u, xv, xp, ul, lv, lp = execute_plan(
            10, 4, task_columns(task)[0], None if coord is None else opposing_columns(coord)[0],
            w, coupling=coupling_columns(cpl)[0])
        qp = joint_lq_qp(task, cpl, w, coord)
        scale = max(1.0, float(np.abs(qp["u_r"]).max()))
        assert np.allclose(u, qp["u_r"], atol=1e-7 * scale)
        assert np.allclose(ul, qp["u_l"], atol=1e-7 * scale)
        assert np.allclose(xp, qp["x_r"][1:, 1], atol=1e-7 * scale)
        assert np.allclose(lp, qp["x_l"][1:, 1], atol=1e-7 * scale)
        if idle == "passive":
            assert np.all(ul == 0.0)
        else:  # the idle paddle is where it would coast at t = N
            coast = PaddleModel(cpl.damping, 10).coast([cpl.velocity, cpl.position], 9)[1]
            assert lp[-1] == pytest.approx(coast, abs=1e-12 * max(1.0, abs(coast)))
        assert res.status is bimanual.Status.OPTIMAL, res.message


# ---------------------------------------------------------------- the problems against IPOPT


@pytest.mark.parametrize("idle,centering", [("passive", None), ("active", None),
                                            ("passive", 1.0), ("active", 0.73),
                                            ("passive", 0.73), ("passive", 0.55)])
def test_coupled_problems_match_ipopt(idle, centering):
    """The coupled tracking (eq. 10) and full (eq. 24) problems solved by the project's method
    are certified optimal and no worse than the best of a multi-start IPOPT whose LQ, idle
    paddle and estimate are written out from the coupled dynamics; the reference evaluates
    the method's point itself (feasibility and objective). ``passive`` with ``c < 1`` is the
    charge that depends on the whole plan."""
    from bimanual.bench.coupled_reference import CoupledReference, coupled_ipopt_solve

    rng = np.random.default_rng({None: 11, 1.0: 12, 0.73: 13, 0.55: 14}[centering])
    for _ in range(2):
        task, cpl, coord = _case(rng, idle, centering)
        res = solve_attention(task, coord, coupling=cpl) if coord is not None else \
            solve_tracking(task, coupling=cpl)
        ref = coupled_ipopt_solve(task, cpl, coord, n_random=3)
        data = CoupledReference(task, cpl, coord)
        w = np.append(res.attention[-4:], [res.velocity_attention] if coord else [])
        assert res.status is bimanual.Status.OPTIMAL, res.message
        assert ref["status"] == "optimal"
        assert data.feasible(w)
        mine = data.objective(w)
        assert mine == pytest.approx(res.objective, rel=1e-9)  # one objective, two codes
        assert mine <= ref["objective"] * (1 + 1e-8) + 1e-10, (mine, ref["objective"])
        assert res.error == pytest.approx(data.error(w), abs=1e-9)


# ---------------------------------------------------------------- the plan-dependent charge


def test_plan_dependent_charge_derivatives_match_finite_differences():
    """``objective_plan``'s gradient and its Hessian (diagonal + K-structured + rank-one
    parts) against central differences of ``fvalue_plan`` and of the gradient, with the
    residuals and ``K`` from the kernel at each point."""
    from bimanual.attention.assembly import coupled_space
    from bimanual.attention.kernel import factor
    from bimanual.attention.objective import fvalue_plan, objective_plan

    rng = np.random.default_rng(5)
    task, cpl, coord = _case(rng, "passive", 0.55, strength=0.6)
    space, _joint, _g, cvec = coupled_space(task, cpl, coord)
    assert cvec[6] == 1.0  # the probe is on
    m = space.z.shape[0]

    def state(w):
        e, kv, kmat = np.empty(m), np.empty(m), np.empty((m, m))
        factor(space.p, space.z, w, space.control_penalty, space.i_err, np.empty((m, m)),
               np.empty((m, m + 1)), e, kv, kmat)
        return e, kmat

    def grad(w):
        e, kmat = state(w)
        g, h, hx, rk = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
        objective_plan(w, cvec, True, e, kmat, g, h, hx, rk)
        return g, np.diag(h) + kmat * (np.outer(hx, e) + np.outer(e, hx)) + np.outer(rk, rk)

    w = rng.uniform(0.5, 5.0, m)
    g, hess = grad(w)
    eps = 1e-6
    eye = np.eye(m)
    scratch = np.empty(m), np.empty(m)
    g_fd = np.array([(fvalue_plan(w + eps * eye[j], cvec, True, state(w + eps * eye[j])[0],
                                  *scratch)
                      - fvalue_plan(w - eps * eye[j], cvec, True, state(w - eps * eye[j])[0],
                                    *scratch)) / (2 * eps) for j in range(m)])
    h_fd = np.array([(grad(w + eps * eye[j])[0] - grad(w - eps * eye[j])[0]) / (2 * eps)
                     for j in range(m)])
    assert np.allclose(g, g_fd, rtol=1e-6, atol=1e-6 * np.abs(g).max())
    assert np.allclose(hess, h_fd, rtol=1e-5, atol=1e-6 * np.abs(hess).max())
    assert np.allclose(hess, hess.T, atol=1e-12 * np.abs(hess).max())


# ---------------------------------------------------------------- κ = 0: today's rallies


def test_strength_zero_reproduces_todays_rallies_exactly():
    """``[coupling] strength = 0`` (either idle mode) is the paper: every shipped rally is the
    one without the table, to 1e-12 (they take the same code path, so they agree exactly)."""
    cfgs = shipped_scenarios()
    base = simulate_rallies(cfgs)
    for idle in ("passive", "active"):
        zero = simulate_rallies([parse_scenario({**_toml(c), "coupling": {
            "strength": 0.0, "idle": idle}}) for c in cfgs])
        for a, b in zip(base, zero, strict=True):
            assert a.ended == b.ended and len(a.collisions) == len(b.collisions)
            for key, v in a.trajectory.items():
                scale = max(1.0, float(np.abs(v).max()))
                assert np.abs(v - b.trajectory[key]).max() <= 1e-12 * scale, key
            for x, y in zip(a.collisions, b.collisions, strict=True):
                assert abs(x.attention_cost - y.attention_cost) <= 1e-12 * max(
                    1.0, x.attention_cost)
                assert y.idle_control_cost == 0.0 and y.idle_displacement == 0.0


def test_joint_machinery_in_the_limit_of_no_coupling():
    """The joint plan's own code (joint rows, the idle paddle's metric, and for passive
    centering the plan-dependent charge) at κ = 1e-300 reproduces every shipped rally of the
    paper's code path to 1e-10 of its scale: the two are different computations, and the
    diverging no-coordination rally and the estimate's kinks amplify rounding over 40
    collisions (measured on the calibrated set, r = 100 and the full horizon: 1.9e-11 in weak
    coordination's attention per step, every other rally below 4e-13)."""
    cfgs = shipped_scenarios()
    base = simulate_rallies(cfgs)
    for idle in ("passive", "active"):
        tiny = simulate_rallies([replace(c, coupling_strength=1e-300, coupling_idle=idle)
                                 for c in cfgs])
        for a, b in zip(base, tiny, strict=True):
            assert a.ended == b.ended and len(a.collisions) == len(b.collisions)
            for key, v in a.trajectory.items():
                scale = max(1.0, float(np.abs(v).max()))
                assert np.abs(v - b.trajectory[key]).max() <= 1e-10 * scale, (a.config.name,
                                                                              key)


def _toml(cfg) -> dict:
    """The scenario mapping of a shipped config (its TOML file, parsed)."""
    import tomllib

    from bimanual.rally.scenarios import scenario_text

    return tomllib.loads(scenario_text(cfg.name))


# ---------------------------------------------------------------- the simulator


@pytest.mark.parametrize("idle", ["passive", "active"])
def test_idle_paddle_moves_under_its_net_input(idle):
    """In a coupled rally the idle paddle follows eq. (1) under its net input
    ``u_L + κ u_R`` (from the trajectory's inputs), not the coasting of reading note 6; the
    receiving paddle under ``u_R + κ u_L``."""
    # the shipped start has the right paddle at the workspace's edge (a binding bound of the
    # calibration): a passive push takes the idle paddle out at collision 1, so this test of
    # the dynamics gives the rally a wider workspace
    cfg = replace(shipped_scenarios()[2], coupling_strength=0.5, coupling_idle=idle,
                  collisions=4, workspace_limit=1.5)
    res = simulate_rally(cfg)
    assert res.ended == "completed"
    n = cfg.horizon
    tr = res.trajectory
    for c in res.collisions:
        sl = slice((c.index - 1) * n, c.index * n)
        for who, partner in (("left", "right"), ("right", "left")):
            a = PaddleModel(cfg.paddle(who).damping, n).a
            x_p = tr[who][sl]
            # eq. (1) with B = [1, 0]: x_p[t+1] = x_p[t] + a_10 x_v[t], and
            # x_v[t+1] = a_00 x_v[t] + (net input)[t]
            x_v = np.diff(x_p) / a[1, 0]  # x_v[1..N-1]
            net = tr[f"{who}_input"][sl] + 0.5 * tr[f"{partner}_input"][sl]
            assert np.allclose(x_v[1:] - a[0, 0] * x_v[:-1], net[:n - 2],
                               atol=1e-9 * max(1.0, np.abs(x_v).max())), (who, c.index)
    if idle == "passive":
        assert all(c.idle_control_cost == 0.0 for c in res.collisions)
    else:
        assert any(c.idle_control_cost > 0.0 for c in res.collisions)
        assert all(abs(c.idle_displacement) <= 1e-9 for c in res.collisions)


# ---------------------------------------------------------------- the scenario key


def test_strength_is_validated_at_the_boundary(tmp_path):
    """``[coupling] strength`` outside [-1, 1] (or not a number) is exit 2 with one line
    naming ``coupling.strength``; so are the combinations the joint plan does not support,
    and a horizon beyond the dense kind of data names ``attention_dims``."""
    with pytest.raises(TaskError, match="coupling.strength"):
        bimanual.RallyConfig(coupling_strength=1.5)
    with pytest.raises(TaskError, match="coupling.strength"):
        bimanual.RallyConfig(coupling_strength=0.5, idle_paddle="hold")
    with pytest.raises(TaskError, match="coupling.strength"):
        bimanual.RallyConfig(coupling_strength=0.5, estimate="exact")
    with pytest.raises(TaskError, match="attention_dims"):
        bimanual.RallyConfig(coupling_strength=0.5, horizon=100, attention_dims=None)
    with pytest.raises(ScenarioError, match="coupling.strength"):
        parse_scenario({"name": "x", "coupling": {"strength": "0.5"}})
    with pytest.raises(ScenarioError, match="coupling.idle"):
        parse_scenario({"name": "x", "coupling": {"strength": 0.5, "idle": "lazy"}})
    for body, key in (("[coupling]\nstrength = 2.0\n", "coupling.strength"),
                      ("[coupling]\nstrength = -1.5\n", "coupling.strength"),
                      ("horizon = 80\nattention_dims = 70\n[coupling]\nstrength = 0.5\n",
                       "attention_dims")):
        path = tmp_path / "bad.toml"
        path.write_text('name = "bad"\n' + body)
        code, out, err = run_main("rally", str(path), "--collisions", "1")
        assert code == 2, err
        assert len(err.strip().splitlines()) == 1 and key in err and "Traceback" not in err


def test_pong_env_refuses_a_coupled_scenario():
    """The Gymnasium environment's action drives one paddle; it has no joint plan of both
    inputs, so a coupled scenario is a ValueError naming ``coupling.strength`` (a scenario
    with ``strength = 0`` is the paper's and runs)."""
    pytest.importorskip("gymnasium")
    from bimanual.envs import PongEnv

    cfg = shipped_scenarios()[0]
    with pytest.raises(ValueError, match="coupling.strength"):
        PongEnv(replace(cfg, coupling_strength=0.5))
    PongEnv(replace(cfg, coupling_strength=0.0, coupling_idle="active")).close()


def test_strength_and_idle_are_sweep_keys():
    from bimanual.sweeps import parse_sweep

    spec = parse_sweep({"base": "strong-coordination", "collisions": 2,
                        "grid": {"coupling.strength": [-0.5, 0.0, 0.5],
                                 "coupling.idle": ["passive", "active"]}}, "s.toml")
    cfgs = spec.configs()
    assert {(c.coupling_strength, c.coupling_idle) for c in cfgs} == {
        (s, i) for s in (-0.5, 0.0, 0.5) for i in ("passive", "active")}


def test_rally_command_shows_both_inputs(tmp_path):
    """``bimanual rally`` prints the idle hand's control and displacement for a coupled
    scenario; ``--animate`` draws both inputs (its GIF has the third panel's height)."""
    from PIL import Image

    path = tmp_path / "c.toml"
    path.write_text('name = "c"\ncollisions = 2\n[coupling]\nstrength = 0.5\nidle = "active"\n')
    gif = tmp_path / "c.gif"
    code, out, err = run_main("rally", str(path), "--animate", str(gif))
    assert code == 0, err
    assert "idle r_L u_L'u_L" in out and "(idle hands)" in out
    plain = tmp_path / "p.toml"
    plain.write_text('name = "p"\ncollisions = 2\n')
    gif2 = tmp_path / "p.gif"
    assert run_main("rally", str(plain), "--animate", str(gif2))[0] == 0
    assert Image.open(gif).size[1] > Image.open(gif2).size[1]


# ---------------------------------------------------------------- stability and the study


def test_stability_of_a_coupled_rally_implicit_matches_finite_differences():
    """The implicit Jacobian of the coupled return map (assembly and kernel of the joint
    plan, the plan-dependent charge for passive centering) agrees with finite differences
    through the simulator."""
    from bimanual.studies.stability import analyze

    cfgs = {c.name: c for c in shipped_scenarios()}
    # a wider workspace: from the shipped start (right paddle at the edge) the coupled
    # strong rally leaves [-1, 1] m at collision 1
    for cfg in (replace(cfgs["strong-coordination"], coupling_strength=0.5,
                        workspace_limit=1.5),
                replace(cfgs["low-centering"], coupling_strength=-0.5, collisions=8)):
        res = analyze(cfg, collisions=8, approach=0)
        assert not res.in_dead_band
        assert res.jacobian_error < 1e-4, (cfg.name, res.jacobian_error)
        assert math.isfinite(res.spectral_radius)


def test_study_tables_and_verdicts():
    """The study on two scenarios and three strengths: one row per cell in every table,
    κ = 0 once, and verdicts whose trends are read off those rows."""
    from bimanual.studies.coupling import run_study, verdicts

    cfgs = [c for c in shipped_scenarios() if c.name in ("strong-coordination",
                                                          "high-asymmetry")]
    study = run_study(cfgs, strengths=(0.0, 0.5, 1.0), idles=("passive",), count=4)
    for table in (study.totals, study.survival, study.handedness, study.stability):
        assert {(r["scenario"], r["strength"]) for r in table} == {
            (c.name, s) for c in cfgs for s in (0.0, 0.5, 1.0)}
    v = [x for x in verdicts(study) if x["measure"] == "spectral radius ρ"]
    assert [x["sign"] for x in v] == ["κ > 0"]
    rho = {(r["scenario"], r["strength"]): r["spectral_radius"] for r in study.stability}
    # strong coordination: where positive coupling slows the approach to the settled set the
    # trend says so; where the coupled rally fails (no ρ) the trend names the failure
    half = rho[("strong-coordination", 0.5)]
    if not math.isfinite(half):
        assert "fails at κ = +0.5" in v[0]["trends"]["strong-coordination"]
    elif half > rho[("strong-coordination", 0.0)] + 0.01:
        assert v[0]["trends"]["strong-coordination"] in ("rises", "non-monotone")
    assert sum(v[0]["counts"].values()) == 2
    # the section renders the same study: a row per scenario in each of its four tables and
    # the Jacobian check
    from bimanual.studies.coupling import report_section

    lines, same = report_section(cfgs, study=study)
    assert same is study
    for name, verdict_rows in (("strong-coordination", 0), ("high-asymmetry", 1)):
        # the four tables, and the handedness verdict per idle mode for an asymmetric one
        assert sum(ln.startswith(f"| {name} |") for ln in lines) == 4 + verdict_rows
    assert any(ln.startswith("Implicit against finite-difference Jacobian") for ln in lines)


def test_handedness_marks_cells_without_a_ratio():
    """A cell whose completed rallies paid no attention after collision 1 has no ratio (NaN,
    shown ``0/0``), one without a completed rally none either (``–``); the index needs both
    the cell and the symmetric case's ratio."""
    from bimanual.studies.coupling import handedness

    rows = [{"scenario": s, "strength": 0.5, "idle": "active", "left": lv, "right": rv,
             "survival": sv}
            for s, lv, rv, sv in (("strong-coordination", 2.0, 1.0, 0.9),
                                  ("high-asymmetry", 1.0, 1.0, 0.9),
                                  ("low-asymmetry", 0.0, 0.0, 0.9),
                                  ("low-centering", 0.0, 0.0, 0.0))]
    out = {r["scenario"]: r for r in handedness(rows)}
    assert out["strong-coordination"]["ratio"] == 2.0
    assert out["high-asymmetry"]["index"] == pytest.approx(math.log(0.5))
    assert math.isnan(out["low-asymmetry"]["ratio"]) and out["low-asymmetry"]["completed"]
    assert math.isnan(out["low-asymmetry"]["index"])
    assert not out["low-centering"]["completed"]


def test_coupled_solve_is_the_same_compiled_and_as_python():
    """The coupled driver runs the one source compiled (numba) and as the Python twin; the
    two agree to rounding (not bit for bit: the order of floating-point operations may
    differ)."""
    from bimanual.attention.solver import solve_columns
    from bimanual.config import SolverOptions, coupling_columns, opposing_columns, task_columns

    rng = np.random.default_rng(9)
    for idle, centering in (("passive", 0.55), ("active", 1.0)):
        task, cpl, coord = _case(rng, idle, centering)
        args = (10, 4, task_columns(task), opposing_columns(coord))
        a = solve_columns(*args, SolverOptions(backend="compiled"),
                          coupling=coupling_columns(cpl))
        b = solve_columns(*args, SolverOptions(backend="python"),
                          coupling=coupling_columns(cpl))
        assert a["status"][0] == b["status"][0] == 0
        for key in ("w", "objective", "control", "idle_control", "idle_position"):
            assert np.allclose(a[key], b[key], rtol=1e-8, atol=1e-10), key
