"""The calibration's objective: the errors of a candidate against the paper's numbers.

Table II (§V-C) from the simulated rallies of the seven cases (:func:`evaluate_rally`,
:func:`table_errors`, :func:`rally_objective`), and §V-B's Easy and Hard tasks from single
solves (:func:`evaluate_single`, :func:`single_errors`, :func:`single_objective`), with the
physical regime's constraints as infeasibility (:mod:`bimanual.studies.calibrate`, whose
docstring states the objectives; the constants and bounds are in
:mod:`bimanual.studies.calibration_setup`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from .calibration_setup import (
    CASES,
    CLAIM_WEIGHT,
    EASY_WINDOW,
    FAIL_ERROR,
    HIT_SHARE,
    HORIZON,
    INFEASIBLE,
    MAX_ERROR,
    PAPER_SINGLE,
    PAPER_TABLE_II,
    TABLE_COLLISIONS,
    WINDOWS,
    WORKSPACE,
    CalibrationError,
    Parameter,
    Reading,
    parameter_values,
    rally_mappings,
    rally_parameters,
    single_parameters,
    single_tasks,
)

__all__ = ["table_errors", "hits_errors", "hit_one_shares", "ROW_WIDTH", "CLAIM_WIDTH",
           "evaluate_rally", "rally_objective", "SINGLE_WIDTH", "evaluate_single",
           "fig5_violation", "single_errors", "single_objective"]


def table_errors(totals: np.ndarray, survived: np.ndarray | None = None) -> np.ndarray:
    r"""Per-number errors of Table II.

    Parameters
    ----------
    totals : (..., 7, 2) array
        Attention and control sums over 12 collisions, cases in :data:`CASES` order.
    survived : (..., 7) array, optional
        Successful collisions of each rally (of 12): a rally that failed before collision 12
        gets ``FAIL_ERROR + 12 - survived`` for both numbers (for displayed tables).

    Returns
    -------
    (..., 14) ndarray
        ``min(|ln(ours / paper)|, MAX_ERROR)``.
    """
    paper = np.array([PAPER_TABLE_II[n] for n in CASES])
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.abs(np.log(np.maximum(totals, 1e-300) / paper))
    err = np.minimum(np.where(np.isfinite(err), err, MAX_ERROR), MAX_ERROR)
    if survived is not None:
        failed = survived < TABLE_COLLISIONS
        fail = FAIL_ERROR + (TABLE_COLLISIONS - survived)
        err = np.where(failed[..., None], fail[..., None], err)
    return err.reshape(*err.shape[:-2], 2 * len(CASES))


def hits_errors(later: np.ndarray) -> np.ndarray:
    r"""The ``hits`` objective's second term per number: ``max(0, ln((1 - HIT_SHARE) paper /
    ours_{2..12}))`` (capped at :data:`MAX_ERROR`) for the sums over hits 2-12 ``later``
    ``(..., 7, 2)``; 0 where hits 2-12 carry at least 20 % of the paper's number."""
    paper = np.array([PAPER_TABLE_II[n] for n in CASES]) * (1.0 - HIT_SHARE)
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.log(paper / np.maximum(later, 1e-300))
    err = np.clip(np.where(np.isfinite(err), err, MAX_ERROR), 0.0, MAX_ERROR)
    return err.reshape(*err.shape[:-2], 2 * len(CASES))


def hit_one_shares(res: Sequence) -> np.ndarray:
    """Hit 1's share of each Table II number ``(7, 2)`` of the rallies ``res`` (paper order;
    0 where the total is 0)."""
    out = np.zeros((len(CASES), 2))
    for i, r in enumerate(res):
        t = r.totals(TABLE_COLLISIONS)
        first = r.totals(1)
        for j, q in enumerate(("attention", "control")):
            out[i, j] = first[q] / t[q] if t[q] > 0 else 0.0
    return out


def _configs(us: np.ndarray, params: Sequence[Parameter], reading: Reading,
             bases: Mapping[str, dict], limit: float) -> list:
    from ..rally.scenarios import ScenarioError, parse_scenario

    configs = []
    for u in np.atleast_2d(us):
        maps = rally_mappings(parameter_values(params, u), reading, bases, limit)
        for name in CASES:
            try:
                cfg = parse_scenario(maps[name], name)
            except ScenarioError as exc:
                raise CalibrationError(f"--reading: {exc}") from None
            configs.append(replace(cfg, collisions=WINDOWS[name]))
    return configs


#: Width of a Table II fit's raw row: totals over hits 1-12 (14), over hits 2-12 (14), and
#: the collisions each rally completed within its window (7); the ``claims`` objective adds
#: one column per rally claim.
ROW_WIDTH = 35
CLAIM_WIDTH = 11


def evaluate_rally(us: np.ndarray, reading: Reading, bases: Mapping[str, dict],
                   limit: float = WORKSPACE,
                   params: Sequence[Parameter] | None = None,
                   claims: bool = False) -> np.ndarray:
    """Run the seven rallies of every candidate (each over its :data:`WINDOWS`) in one
    lockstep batch.

    Parameters
    ----------
    us : (P, n) array
        Candidates in search coordinates of ``params`` (default :func:`rally_parameters`).

    claims : bool
        Also judge the rally claims on each candidate's rallies (:data:`CLAIM_WIDTH` more
        columns: 1 held, 0 not held or undecided).

    Returns
    -------
    (P, 35) ndarray
        Per candidate the attention and control sums over hits 1-12 (7 × 2), over hits 2-12
        (7 × 2) and the collisions each rally completed within its window (7).
    """
    from ..rally.simulator import simulate_rallies

    params = rally_parameters(reading, limit) if params is None else params
    configs = _configs(us, params, reading, bases, limit)
    if claims:  # no coordination runs as long as the others: the claim that it fails
        configs = [replace(c, collisions=max(WINDOWS.values())) for c in configs]
    res = simulate_rallies(configs)
    p = len(res) // len(CASES)
    rows = np.empty((p, ROW_WIDTH + (CLAIM_WIDTH if claims else 0)))
    for k, r in enumerate(res):
        i, c = divmod(k, len(CASES))
        t, first = r.totals(TABLE_COLLISIONS), r.totals(1)
        rows[i, 2 * c: 2 * c + 2] = (t["attention"], t["control"])
        rows[i, 14 + 2 * c: 16 + 2 * c] = (t["attention"] - first["attention"],
                                           t["control"] - first["control"])
        rows[i, 28 + c] = min(r.survived, WINDOWS[CASES[c]])
    if claims:
        from .claims import rally_claims

        for i in range(p):
            got = rally_claims({r.config.name: r for r in res[i * 7:(i + 1) * 7]})
            rows[i, ROW_WIDTH:] = [c.held is True for c in got]
    return rows


def rally_objective(rows: np.ndarray, objective: str = "table") -> np.ndarray:
    """The fit objective of raw rows (:func:`evaluate_rally`): :data:`INFEASIBLE` plus the
    share of collisions missed for a candidate with a rally that did not complete its window,
    else the mean |ln| (plus the hits term for ``objective="hits"``)."""
    rows = np.atleast_2d(rows)
    totals = rows[:, :14].reshape(-1, 7, 2)
    window = np.array([WINDOWS[c] for c in CASES], dtype=float)
    missed = np.maximum(window - rows[:, 28:35], 0.0).sum(axis=1)
    f = table_errors(totals).mean(axis=1)
    if objective == "hits":
        f = f + hits_errors(rows[:, 14:28].reshape(-1, 7, 2)).mean(axis=1)
    elif objective == "claims":
        f = f + CLAIM_WEIGHT * (CLAIM_WIDTH - rows[:, ROW_WIDTH:].sum(axis=1))
    return np.where(missed > 0, INFEASIBLE + missed / window.sum(), f)


#: Width of a §V-B fit's raw row: the three costs, the paddle's reach in each, and the
#: attention ``q_p[2..N]`` of Easy and Hard.
SINGLE_WIDTH = 6 + 2 * (HORIZON - 1)


def evaluate_single(us: np.ndarray, reading: Reading | None = None) -> np.ndarray:
    """Easy, Hard and Hard on ``q_p[N]`` only (eq. 10, full horizon) for every candidate in
    one batched solve (:func:`bimanual.solve_many`). Returns ``(P, 24)`` rows: the three
    costs (NaN where infeasible), the paddle's largest ``|x_p|`` in each (m) and the attention
    of Easy and Hard."""
    from ..attention.problems import TrackingTask, solve_many
    from ..results import Status

    us = np.atleast_2d(us)
    params = single_parameters()
    tasks = []
    for u in us:
        objs = single_tasks(parameter_values(params, u), reading)
        for name, dims in (("easy", None), ("hard", None), ("hard", 1)):
            t = objs[name]
            tasks.append(TrackingTask(
                horizon=t["horizon"], damping=t["damping"],
                control_penalty=t["control_penalty"], margin=t["margin"],
                paddle_position=t["paddle"]["position"], paddle_velocity=t["paddle"]["velocity"],
                ball_position=t["ball"]["position"], ball_velocity=t["ball"]["velocity"],
                attention_dims=dims))
    res = solve_many(tasks)
    rows = np.full((len(us), SINGLE_WIDTH), np.nan)
    for i in range(len(us)):
        for j in range(3):
            a = res[3 * i + j]
            if a.status != Status.INFEASIBLE:
                rows[i, j] = a.cost
                rows[i, 3 + j] = float(np.abs(a.paddle_position).max())
        rows[i, 6:6 + HORIZON - 1] = res[3 * i].attention
        rows[i, 6 + HORIZON - 1:] = res[3 * i + 1].attention
    return rows


def fig5_violation(easy: np.ndarray, hard: np.ndarray) -> np.ndarray:
    """How far Easy and Hard attention ``(P, N-1)`` are from the shape of Fig. 5 (0 = the
    shape): the largest entry at ``t = N`` in both, Easy's window of two steps
    (:data:`EASY_WINDOW`) and Hard's spread ``σ`` above Easy's
    (:func:`bimanual.studies.single_collision.attention_spread`)."""
    from .single_collision import attention_spread

    easy, hard = np.atleast_2d(easy), np.atleast_2d(hard)
    last = easy.shape[1] - 1
    v = (np.argmax(easy, axis=1) != last).astype(float)
    v += np.argmax(hard, axis=1) != last
    tot = np.maximum(easy.sum(axis=1), 1e-300)
    v += np.maximum(0.0, EASY_WINDOW - easy[:, -2:].sum(axis=1) / tot)
    v += np.maximum(0.0, easy[:, -1] / tot - EASY_WINDOW)
    se = np.array([attention_spread(np.maximum(q, 0.0)) for q in easy])
    sh = np.array([attention_spread(np.maximum(q, 0.0)) for q in hard])
    v += sh <= se
    return v


def single_errors(costs: np.ndarray) -> np.ndarray:
    """``|ln(ours / paper)|`` of the three §V-B numbers (``MAX_ERROR`` for a failed solve)."""
    paper = np.array(list(PAPER_SINGLE.values()))
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.abs(np.log(np.maximum(costs, 1e-300) / paper))
    return np.minimum(np.where(np.isfinite(err), err, MAX_ERROR), MAX_ERROR)


def single_objective(rows: np.ndarray, limit: float = WORKSPACE) -> np.ndarray:
    """The §V-B objective of raw rows (:func:`evaluate_single`): the mean |ln| when every
    solve is feasible, the paddle stays in the workspace and the attention has Fig. 5's shape;
    else :data:`INFEASIBLE` plus the violations."""
    rows = np.atleast_2d(rows)
    f = single_errors(rows[:, :3]).mean(axis=1)
    k = HORIZON - 1
    bad = np.isnan(rows[:, :3]).sum(axis=1) + np.maximum(
        0.0, np.nan_to_num(rows[:, 3:6], nan=0.0) - limit).sum(axis=1)
    bad = bad + fig5_violation(np.nan_to_num(rows[:, 6:6 + k]), np.nan_to_num(rows[:, 6 + k:]))
    return np.where(bad > 0, INFEASIBLE + bad, f)
