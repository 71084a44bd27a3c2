"""Assertion helpers shared by the test modules."""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
from typer.testing import CliRunner

import bimanual
from bimanual import PaddleModel
from bimanual.attention.problems import estimate_next_attention
from bimanual.results import Status


def new_solver_process(monkeypatch, loaded: bool = False) -> None:
    """``bimanual.attention.solver``'s state as in a process that has solved nothing yet
    (``loaded``: one that has already run a compiled solve), restored after the test."""
    from bimanual.attention import solver

    for key, value in (("python_s", 0.0), ("small", 0), ("ready", set()),
                       ("loaded", loaded), ("many", 0), ("announced", set())):
        monkeypatch.setitem(solver._state, key, value)


def run_main(*argv: str) -> tuple[int, str, str]:
    """``bimanual.cli.main(argv)`` in-process, as the console script runs it (usage errors go
    through ``main``): (exit code, stdout, stderr)."""
    import contextlib
    import io

    from bimanual import cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            cli.main(list(argv))
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return code, out.getvalue(), err.getvalue()


def cli_runner() -> CliRunner:
    """A CliRunner that keeps stderr apart from stdout (the default from click 8.2 on)."""
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:  # click >= 8.2 always keeps stderr apart
        return CliRunner()


def assert_solved(
    res: bimanual.AttentionResult,
    fun: float | None = None,
    x: np.ndarray | None = None,
    rtol: float = 1e-6,
    atol: float = 1e-9,
) -> None:
    """Assert that an attention solve succeeded (and optionally hit a reference).

    On failure the message always carries ``res.status`` and ``res.message`` so that a
    failing solve explains itself.

    Parameters
    ----------
    res : bimanual.AttentionResult
    fun : float, optional
        Reference objective value, compared with ``res.objective``.
    x : array_like, optional
        Reference attention ``q_p``, compared with ``res.attention``.
    rtol, atol : float
        Tolerances of the comparisons.
    """
    info = f"status={res.status!s}, message={res.message!r}"
    assert res.status is bimanual.Status.OPTIMAL, f"solve did not succeed: {info}"
    if fun is not None:
        assert np.isclose(res.objective, fun, rtol=rtol, atol=atol), (
            f"objective {res.objective!r} != reference {fun!r} (rtol={rtol}); {info}"
        )
    if x is not None:
        x = np.asarray(x, dtype=float)
        got = np.asarray(res.attention, dtype=float)
        assert got.shape == x.shape, f"attention shape {got.shape} != {x.shape}; {info}"
        assert np.allclose(got, x, rtol=rtol, atol=atol), (
            f"attention {got!r} != reference {x!r} (rtol={rtol}); {info}"
        )


# ---------------------------------------------------------------- lifted-matrix reference


def lifted_result(task, terms, ker, w, status, err, lam, nit, kkt):
    """An :class:`~bimanual.AttentionResult` for the weights ``w`` of ``task`` computed with
    the lifted matrices of :class:`~bimanual.PaddleModel` (matrix powers, eq. 9 by a dense
    solve): the reference of the solver's closed-form assembly and executed plan."""
    n = task.horizon
    r = float(task.control_penalty)
    a_bar, b_bar = PaddleModel(float(task.damping), n).lifted()
    m = w.size
    g = r * np.eye(m) + w[:, None] * ker.p  # rI + W P
    u = ker.rows.T @ np.linalg.solve(g, w * ker.z)  # eq. (9) in attention space
    x = a_bar @ task.paddle_state + b_bar @ u  # eq. (2)
    qp = np.zeros(n - 1)
    k = task.free_dims
    qp[n - 1 - k:] = w[:k]
    qv = float(w[-1]) if terms is not None else 0.0
    qhat = estimate_next_attention(terms, qv) if terms is not None else 0.0
    cost = float(qp @ qp)
    err_now = task.ball_at_collision - float(x[-1])
    code = Status.from_code(status)
    if code is Status.INFEASIBLE:
        if n == 2:
            msg = ("Infeasible: with horizon 2 no input reaches x_p[N] (e_p^T B = 0), and the "
                   f"ball misses by |E| = {abs(err_now):.6g} > margin {task.margin:g}.")
        else:
            msg = ("Infeasible: ball out of reach: with every attention entry within "
                   f"max_attention = {task.max_attention:g} the smallest reachable |E| is "
                   f"{abs(err_now):.6g} > margin {task.margin:g}.")
    elif code is Status.OPTIMAL and nit == 0:
        msg = "Optimal: q = 0 is feasible (the paddle is already in the ball's way)."
    else:
        msg = code.default_message
    return bimanual.AttentionResult(
        status=code, message=msg, attention=qp, velocity_attention=qv, cost=cost,
        objective=cost + qv**2 + qhat**2, error=err_now, control=u, control_cost=r * float(u @ u),
        paddle_position=x[1::2].copy(), paddle_velocity=x[0::2].copy(),
        estimated_next_attention=qhat, iterations=int(nit), kkt_residual=float(kkt),
        multiplier=float(lam), attention_dims=k,
    )


def hand_chosen(name: str):
    """The hand-chosen scenario ``name`` (the values shipped before the calibration, kept in
    ``bimanual/studies/data/hand-chosen/``) as a :class:`~bimanual.rally.RallyConfig`: for the
    tests of properties that those values were chosen to have."""
    from bimanual.studies.calibrate import hand_chosen_scenarios

    return {c.name: c for c in hand_chosen_scenarios()}[name]


def example_task(**changes: object) -> dict:
    """The shipped example task (``examples/task.json``) as a JSON object; a keyword
    ``outer__inner`` changes a nested field (``ball__position=0.4``), any other a top-level
    one."""
    obj = json.loads((resources.files("bimanual") / "examples" / "task.json").read_text())
    for key, value in changes.items():
        if "__" in key:
            outer, inner = key.split("__")
            obj[outer][inner] = value
        else:
            obj[key] = value
    return obj


def idle_exit_config():
    """strong-coordination with the idle (left) paddle coasting from 0.9 m at 0.05 m/step and
    the workspace between its positions at steps N and N + 1 of the first flight (eq. 1); the
    ball and the right paddle start at 0.5 m and 0 m, inside that workspace."""
    from dataclasses import replace

    from bimanual.model.dynamics import coast
    from bimanual.rally.scenarios import load_scenario

    cfg = load_scenario("strong-coordination")
    n = cfg.horizon
    left = replace(cfg.left, position=0.9, velocity=0.05)
    _, p = coast(left.damping, left.velocity, left.position, np.arange(n + 1))  # steps 1..N+1
    assert cfg.toward == "right" and p[n - 1] < p[n]
    return replace(cfg, left=left, right=replace(cfg.right, position=0.0), ball_position=0.5,
                   workspace_limit=float(0.5 * (p[n - 1] + p[n])), collisions=6)
