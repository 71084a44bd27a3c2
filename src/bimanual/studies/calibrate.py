r"""Calibration of the values the paper does not give to the numbers it publishes.

The paper states neither the shared initial conditions of §V-C nor the base damping, the
coordination margins ``ε_c`` or the hands' dampings of the asymmetry cases, nor the initial
conditions of the Easy and Hard tasks of §V-B (reading note 10, ``docs/reading-notes.md``).
It does publish what they produce: the 14 sums of Table II and ``J_pA`` = 192 (Easy), 39,748
(Hard) and 72,361 (Hard with attention on ``q_p[N]`` only). This module fits the unknowns to
those numbers with :func:`scipy.optimize.differential_evolution`, inside the paper's physical
regime; ``bimanual calibrate`` is its command line and ``docs/calibration.md`` its
documentation. The constants, bounds, readings and scenario mappings live in
:mod:`bimanual.studies.calibration_setup` (re-exported here), the seeded resumable optimiser
in :mod:`bimanual.studies.evolution`; :mod:`bimanual.studies.calibration_study` runs the fits
of the trade-off and the identifiability study.

The physical regime
-------------------
(:func:`rally_parameters`, :func:`single_parameters`.) The paddles move within the workspace ``[-L, L]`` (``[workspace] limit``, default
:data:`WORKSPACE` = 1 m). The ball and both paddles start inside it, the ball's first
collision point too (``|v| <= 2L / (N - 1)``), the paddles at rest. Every fitted damping is
at most :data:`DAMPING_MAX` = 1 per step: the paddle's velocity keeps at least ``e^{-1}`` of
itself over one step (its time constant is at least the step), so the paddle is a second-order
system at the model's resolution; above it the velocity is gone within a step and the paddle
is practically first order. The left hands of the asymmetry cases are the right hand's
damping plus the paper's differences (1 and 3 per step, or 0.1 and 0.3 under the time-unit
reading), which are not fitted. A candidate whose rally leaves the workspace (or fails
otherwise) within the collisions the paper plots (:data:`WINDOWS`: 12 for no coordination,
40 for the others, Fig. 6) is *infeasible*: its objective is :data:`INFEASIBLE` plus the share
of collisions it missed, above every feasible value, so a feasible candidate always wins
(Deb's feasibility rule inside differential evolution's greedy selection).

Objectives
----------
*Table II* (``objective="table"``): the mean over the 14 numbers of ``|ln(ours / paper)|``.
*Hits 2-12* (``objective="hits"``): the same plus, per number, ``max(0, ln(0.2 paper /
ours_{2..12}))``: hits 2-12 must carry at least 20 % of the paper's total, so that no number is
the cost of the first hit alone (:data:`HIT_SHARE`).
*Claims* (``objective="claims"``): the Table II objective plus :data:`CLAIM_WEIGHT` for each
rally claim of §V-C (:func:`bimanual.studies.claims.rally_claims`) that the candidate's rallies
do not hold (no coordination's rally then runs 40 collisions too, of which it must complete
12).
*§V-B*: the mean of ``|ln(ours / paper)|`` over 192, 39,748 and 72,361, with the shape of
Fig. 5 as constraints (:func:`fig5_violation`) and the paddle inside the workspace.

Readings
--------
(:class:`Reading`, :data:`READINGS`.) A reading is a set of scenario keys applied to every case (e.g. ``reading.estimate``,
``attention_dims``, ``margin``), how the base damping is shared (``damping = "shared"`` or
``"per-case"``: no coordination gets its own) and the time unit of the paper's numbers
(``time_unit = 0.1``: a step is 0.1 s, so ``r = 1/0.1² = 100`` and the asymmetry
differences are 0.1 and 0.3 per step). Names combine with ``+`` (``time-unit+per-case``).

Resuming
--------
Every objective call's candidates and raw results are written atomically to
``DIR/state/<fit>-NNNNN.npz`` before the optimiser sees them. A rerun with the same settings
replays the optimiser from its seed and answers every candidate it has seen from those files,
so an interrupted run resumes where it stopped and ends with exactly the result of an
uninterrupted one; a larger ``budget`` continues a finished run.

Every file is written through one guard of ``DIR`` (:class:`bimanual._safeio.OutputFolder`):
atomically, never through a symbolic link, recorded with its SHA-256 in
``DIR/.bimanual-calibrate.json``; a file it did not write is replaced only with ``force``.
Journal files and settings are read back as untrusted input
(:class:`~bimanual.studies.evolution.Journal`).
"""

from __future__ import annotations

import hashlib
import json
import math
import textwrap
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from .._progress import Progress
from .._safeio import OutputFolder, read_record, short
from .calibration_objective import (
    CLAIM_WIDTH,
    ROW_WIDTH,
    SINGLE_WIDTH,
    evaluate_rally,
    evaluate_single,
    fig5_violation,
    hit_one_shares,
    hits_errors,
    rally_objective,
    single_errors,
    single_objective,
    table_errors,
)

# the calibration's one namespace: every name of calibration_setup is re-exported here
from .calibration_setup import *  # noqa: F403
from .calibration_setup import (
    ASYMMETRY,
    CASES,
    INFEASIBLE,
    OBJECTIVES,
    PAPER_SINGLE,
    PAPER_TABLE_II,
    TABLE_COLLISIONS,
    TARGET_SINGLE,
    TARGET_TABLE,
    WINDOWS,
    WORKSPACE,
    CalibrationError,
    Parameter,
    Reading,
    bound_notes,
    hand_chosen_mappings,
    hand_chosen_texts,
    parameter_values,
    rally_mappings,
    rally_parameters,
    record_reading,
    resolve_reading,
    single_parameters,
    single_tasks,
)
from .calibration_setup import __all__ as _SETUP_NAMES
from .evolution import ResumableFit

__all__ = [*_SETUP_NAMES, "table_errors", "hits_errors", "hit_one_shares", "ROW_WIDTH",
           "CLAIM_WIDTH", "evaluate_rally", "rally_objective", "SINGLE_WIDTH",
           "evaluate_single", "fig5_violation", "single_errors", "single_objective",
           "scenario_toml", "table_rows", "table_ii", "command_line", "record_json",
           "CalibrationRun", "check_reading", "calibrate", "refresh", "planned_files",
           "MAX_SETTINGS_BYTES"]




# ---------------------------------------------------------------- outputs


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"non-finite value {v!r} in a scenario")
        return repr(v)
    return json.dumps(str(v), ensure_ascii=False)


def scenario_toml(mapping: Mapping[str, Any], comments: Sequence[str] = ()) -> str:
    """A scenario mapping as TOML text (top-level keys, then one table per section) with
    ``comments`` as leading ``#`` lines. Floats are written with ``repr`` (exact)."""
    lines = [f"# {c}" if c else "#" for c in comments]
    tables = []
    for key, v in mapping.items():
        if isinstance(v, Mapping):
            tables.append((key, v))
        else:
            lines.append(f"{key} = {_toml_value(v)}")
    for key, table in tables:
        lines += ["", f"[{key}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def table_rows(totals: np.ndarray, survived: np.ndarray) -> list[dict]:
    """Table II beside the paper's, one row per number, with its error."""
    err = table_errors(totals, survived)
    rows = []
    for i, name in enumerate(CASES):
        for j, qty in enumerate(("attention", "control")):
            ours, paper = float(totals[i, j]), PAPER_TABLE_II[name][j]
            rows.append({"scenario": name, "quantity": qty, "ours": ours, "paper": paper,
                         "survived": int(survived[i]),
                         "abs_ln_error": float(err[2 * i + j]),
                         "relative_error": ours / paper - 1.0})
    return rows


def table_ii(res: Sequence) -> dict:
    """Table II of the rallies ``res`` (one per case of :data:`CASES`, at least 12
    collisions each): its rows, the mean |ln| and hit 1's share of every number."""
    tot = np.array([[r.totals(TABLE_COLLISIONS)["attention"],
                     r.totals(TABLE_COLLISIONS)["control"]] for r in res])
    surv = np.array([min(r.survived, TABLE_COLLISIONS) for r in res], dtype=float)
    rows = table_rows(tot, surv)
    shares = hit_one_shares(res)
    for i, _ in enumerate(CASES):
        for j in range(2):
            rows[2 * i + j]["hit_1_share"] = float(shares[i, j])
    mean_err = float(np.mean([r["abs_ln_error"] for r in rows]))
    worst = sorted(rows, key=lambda r: -r["abs_ln_error"])
    return {"table": rows, "mean_abs_ln_error": mean_err, "met": mean_err <= TARGET_TABLE,
            "resisting": [f"{r['scenario']} {r['quantity']}: ours {r['ours']:.4g} vs paper "
                          f"{r['paper']:g} (|ln| {r['abs_ln_error']:.3g})" for r in worst[:4]]}


def _description(case: str, m: Mapping[str, Any]) -> str:
    """The case's one-line description with its calibrated values."""
    c, left, right = m["coordination"], m["left"], m["right"]
    text = {
        "no-coordination": "a) No coordination: J_vA = 0, each paddle solves the tracking "
                           "problem (10) alone",
        "weak-coordination": f"b) Weak coordination: estimate (20) with the loose margin eps_c "
                             f"= {c['margin']:.4g} m",
        "strong-coordination": f"b) Strong coordination: estimate (20) with the tight margin "
                               f"eps_c = {c['margin']:.4g} m",
        "low-asymmetry": f"c) Right-handed, low asymmetry: left damping {left['damping']:.4g}, "
                         f"right {right['damping']:.4g}",
        "high-asymmetry": f"c) Right-handed, high asymmetry: left damping "
                          f"{left['damping']:.4g}, right {right['damping']:.4g}",
        "low-centering": f"d) Low centering: aim at {c['centering']:g} of the opposing "
                         "paddle's position",
        "high-centering": f"d) High centering: aim at {c['centering']:g} of the opposing "
                          "paddle's position",
    }[case]
    return f"{text}; calibrated to Table II."


def _spec_hash(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


def record_json(obj: Any) -> str:
    """Strict JSON text of a record (non-finite floats as ``null``), indented."""
    def fix(o: Any) -> Any:
        if isinstance(o, float):
            return o if math.isfinite(o) else None
        if isinstance(o, dict):
            return {k: fix(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [fix(v) for v in o]
        if isinstance(o, np.generic):
            return fix(o.item())
        return o
    return json.dumps(fix(obj), indent=1, allow_nan=False) + "\n"


@dataclass(frozen=True)
class CalibrationRun:
    """What :func:`calibrate` wrote for one reading."""

    reading: str
    folder: Path
    objective: float
    single_objective: float
    result: dict


#: Largest ``state/settings.json`` or ``state/cpu.json`` read back (bytes).
MAX_SETTINGS_BYTES = 1 << 20


def _prepare(guard: OutputFolder, prefix: str, settings: dict) -> None:
    """Write ``<prefix>state/settings.json``, or check that the one there (read as untrusted
    input) has the same settings."""
    rel = f"{prefix}state/settings.json"
    path = guard.root / rel
    digest = _spec_hash(settings)
    try:
        data = read_record(path, MAX_SETTINGS_BYTES, ValueError, "calibration settings")
        old = json.loads(data) if data is not None else None
    except (ValueError, RecursionError) as exc:  # not a regular file, too large, not JSON
        raise CalibrationError(f"--out: '{short(str(path), 200)}' is not a calibration's "
                               f"settings ({short(str(exc), 120)}); choose another --out "
                               "folder") from None
    if old is None:
        guard.write_text(rel, record_json({"hash": digest, "settings": settings}))
    elif not isinstance(old, dict) or old.get("hash") != digest:
        raise CalibrationError(f"--out: '{short(str(guard.root / prefix), 200)}' holds a "
                               "calibration with other settings (seed, reading, workspace, "
                               "objective or population); choose another --out folder")


def _add_cpu(guard: OutputFolder, state: str, seconds: float) -> float:
    """The fit's CPU time (process time, s) summed over every run that worked on it: kept in
    ``<state>/cpu.json`` (read back as untrusted input: anything but the record of a number
    counts as none), so a resumed fit reports what it cost in all, not only the resume."""
    rel = f"{state}/cpu.json"
    try:
        data = read_record(guard.root / rel, MAX_SETTINGS_BYTES, ValueError, "a CPU record")
        before = float(json.loads(data)["seconds"]) if data is not None else 0.0
        if not math.isfinite(before) or before < 0:
            before = 0.0
    except (ValueError, KeyError, TypeError, RecursionError):
        before = 0.0
    total = before + float(seconds)
    guard.write_text(rel, record_json({"seconds": total}))
    return total


def planned_files(prefix: str) -> list[str]:
    """The files one reading writes under ``prefix`` (checked before any work; the journal
    never replaces a file, it takes the next free name)."""
    return [f"{prefix}state/settings.json", f"{prefix}state/cpu.json",
            f"{prefix}calibration.json", f"{prefix}easy.json", f"{prefix}hard.json",
            *(f"{prefix}scenarios/{case}.toml" for case in CASES)]


def _prefix(rel: str | Path) -> str:
    """A folder relative to a guard's root as a prefix of relative paths (``""`` or
    ``"a/b/"``)."""
    text = Path(rel).as_posix().strip("/")
    return "" if text in ("", ".") else f"{text}/"


def command_line(reading: str, settings: Mapping[str, Any]) -> str:
    """The ``bimanual calibrate`` command of a run's settings."""
    return (f"bimanual calibrate --out DIR --reading {reading} --workspace "
            f"{settings['limit']:g} --objective {settings['objective']} --seed "
            f"{settings['seed']} --budget {settings['generations']} --single-budget "
            f"{settings['single_generations']} --popsize {settings['popsize']}")


def _params_record(params: Sequence[Parameter], values: Mapping[str, float]) -> dict:
    return {p.name: {"value": values[p.name], "lower": p.lower, "upper": p.upper,
                     "unit": p.unit, "meaning": p.meaning, "log_search": p.log,
                     "bounds_from": p.derived} for p in params}


def _write_outputs(guard: OutputFolder, prefix: str, reading: Reading, rally: dict,
                   single: dict, settings: dict) -> dict:
    from ..attention.problems import solve_tracking
    from ..rally.scenarios import load_scenario
    from ..rally.simulator import simulate_rallies
    from .single_collision import _task_from_mapping, one_dimensional_cost

    limit, seed = settings["limit"], settings["seed"]
    params = rally_parameters(reading, limit)
    v = rally["values"]
    maps = rally_mappings(v, reading, hand_chosen_mappings(), limit)
    sdir = guard.root / prefix / "scenarios"
    origin = (f"calibrated by `bimanual calibrate` to Table II (reading {reading.name}, "
              f"workspace {limit:g} m, objective {settings['objective']}, seed {seed}, "
              f"{rally['generations']} generations x population {settings['popsize']}; "
              f"objective {rally['objective']:.4g}).")
    strong = v["margin.strong"]
    for case, m in maps.items():
        comments = [
            f"Paper §V-C, Table II case '{case}'. Every fitted number below was {origin}",
            f"Shared initial conditions of all seven cases (paddles at rest): ball "
            f"{v['ball.position']:.6g} m moving {v['ball.velocity']:.6g} m/step; left paddle "
            f"{v['left.position']:.6g} m, right paddle {v['right.position']:.6g} m; base "
            f"damping {v['damping']:.6g} /step"
            + (f", no coordination's own {v['none.damping']:.6g} /step" if "none.damping" in v
               else "") + ".",
            f"Coordination margin eps_c: strong (also asymmetry, centering) {strong:.6g} m, "
            f"weak {strong * v['margin.weak_ratio']:.6g} m.",
        ]
        if case in ASYMMETRY:
            comments.append(f"Handedness: right hand {m['right']['damping']:.6g} /step "
                            f"(fitted), left = right + {reading.difference(case):g} (the "
                            "paper's difference).")
        comments.append(f"Not fitted: N = 10, r = {reading.control_penalty:g}, the "
                        "centering fractions 0.73 / 0.55 (the paper); the workspace "
                        f"[-{limit:g}, {limit:g}] m, the reading's keys "
                        f"{json.dumps(dict(reading.keys)) if reading.keys else '(none)'}.")
        m["description"] = _description(case, m)
        comments = [line for c in comments for line in
                    (textwrap.wrap(c, 94, subsequent_indent="  ") or [""])]
        guard.write_text(f"{prefix}scenarios/{case}.toml", scenario_toml(m, comments))
    # the stored table is what the written files produce (``bimanual rally`` re-runs them)
    configs = [load_scenario(sdir / f"{case}.toml") for case in CASES]
    res = simulate_rallies([replace(c, collisions=WINDOWS[c.name]) for c in configs])
    t2 = table_ii(res)
    tasks = single_tasks(single["values"], reading)
    for tname, task in tasks.items():
        guard.write_text(f"{prefix}{tname}.json", json.dumps(task, indent=2) + "\n")
    easy_t, hard_t = (_task_from_mapping(tasks[t]) for t in ("easy", "hard"))
    ours = {"easy": float(solve_tracking(easy_t).cost), "hard": float(solve_tracking(hard_t).cost),
            "hard_1d": one_dimensional_cost(hard_t)}
    single_table = [{"number": k, "ours": ours[k], "paper": PAPER_SINGLE[k],
                     "relative_error": ours[k] / PAPER_SINGLE[k] - 1.0,
                     "target": TARGET_SINGLE,
                     "met": abs(ours[k] / PAPER_SINGLE[k] - 1.0) <= TARGET_SINGLE}
                    for k in PAPER_SINGLE]
    feasible = rally["objective"] < INFEASIBLE
    result = {
        "reading": reading.to_dict(),
        "seed": seed,
        "command": command_line(reading.name, settings),
        "settings": settings,
        "table_ii": {
            "objective": ("mean over the 14 numbers of |ln(ours / paper)|"
                          + (" + the hits 2-12 term" if settings["objective"] == "hits"
                             else "") + f"; infeasible (>= {INFEASIBLE:g}) when a rally "
                          "leaves the workspace or fails within its window"),
            "windows": WINDOWS,
            "parameters": _params_record(params, v),
            "derived": {"margin.weak": strong * v["margin.weak_ratio"],
                        "low-asymmetry.left.damping": v["low.right_damping"]
                        + reading.difference("low-asymmetry"),
                        "high-asymmetry.left.damping": v["high.right_damping"]
                        + reading.difference("high-asymmetry")},
            **t2,
            "feasible": bool(feasible),
            "ended": {r.config.name: f"{r.ended} after {len(r.collisions)}" for r in res},
            "optimiser_objective": rally["objective"],
            "target": TARGET_TABLE,
            "at_bounds": bound_notes(params, rally["u"]),
            "generations": rally["generations"], "evaluations": rally["evaluations"],
            "resumed_evaluations": rally["resumed_evaluations"],
            "history": rally["history"],
        },
        "single_collision": {
            "objective": "mean of |ln(ours / paper)| over 192, 39,748 and 72,361; infeasible "
                         "when the paddle leaves the workspace or Fig. 5's shape is not met",
            "parameters": _params_record(single_parameters(limit), single["values"]),
            "table": single_table,
            "met": all(r["met"] for r in single_table),
            "shape_met": single["objective"] < INFEASIBLE,
            "at_bounds": bound_notes(single_parameters(limit), single["u"]),
            "generations": single["generations"], "evaluations": single["evaluations"],
            "resumed_evaluations": single["resumed_evaluations"],
            "history": single["history"],
        },
        "files": [f"scenarios/{c}.toml" for c in CASES] + ["easy.json", "hard.json"],
    }
    guard.write_text(f"{prefix}calibration.json", record_json(result))
    return result


def refresh(out: str | Path, record: Mapping[str, Any], force: bool = False,
            guard: OutputFolder | None = None) -> dict:
    """Recompute a fit's outputs with this version of the code: write ``out``'s scenario
    files, ``easy.json``, ``hard.json`` and ``calibration.json`` from ``record``'s fitted
    values as :func:`calibrate` writes them, with every table, the optimiser's objective and
    the feasibility evaluated now; the fit's own trace (generations, evaluations, history,
    CPU time) is kept and ``refreshed_with`` names the version that evaluated the tables.
    ``out`` is a guarded output folder (:class:`bimanual._safeio.OutputFolder`, ``force``
    as for :func:`calibrate`), or, with ``guard``, a folder relative to ``guard``'s.
    Returns the new record."""
    from .._version import __version__

    reading = record_reading(record)
    settings = dict(record["settings"])
    limit, objective = float(settings["limit"]), settings["objective"]
    params, sparams = rally_parameters(reading, limit), single_parameters(limit)
    t2, sc = record["table_ii"], record["single_collision"]
    u = np.array([p.coordinate(t2["parameters"][p.name]["value"]) for p in params])
    su = np.array([p.coordinate(sc["parameters"][p.name]["value"]) for p in sparams])
    rows = evaluate_rally(u[None], reading, hand_chosen_mappings(), limit, params,
                          objective == "claims")
    srows = evaluate_single(su[None], reading)

    def trace(part: Mapping[str, Any]) -> dict:
        return {"generations": part["generations"], "evaluations": part["evaluations"],
                "resumed_evaluations": part["resumed_evaluations"],
                "history": part["history"]}

    rally = {"u": u, "values": parameter_values(params, u),
             "objective": float(rally_objective(rows, objective)[0]), **trace(t2)}
    single = {"u": su, "values": parameter_values(sparams, su),
              "objective": float(single_objective(srows, limit)[0]), **trace(sc)}
    if guard is None:
        guard, prefix = OutputFolder(out, "calibrate", force=force), ""
    else:
        prefix = _prefix(out)
    guard.check([f"{prefix}calibration.json", f"{prefix}easy.json", f"{prefix}hard.json",
                 *(f"{prefix}scenarios/{case}.toml" for case in CASES)])
    result = _write_outputs(guard, prefix, reading, rally, single, settings)
    result["refreshed_with"] = __version__
    for key in ("folder", "role"):
        if key in record:
            result[key] = record[key]
    guard.write_text(f"{prefix}calibration.json", record_json(result))
    return result


def _client(scheduler: str | None) -> Any:
    if scheduler is None:
        return None
    from ..sweeps import SCHEDULER_TIMEOUT, SweepError, check_scheduler

    try:
        check_scheduler(scheduler)
        import distributed

        return distributed.Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT:g}s")
    except SweepError as exc:
        raise CalibrationError(str(exc)) from None
    except Exception as exc:  # noqa: BLE001
        raise CalibrationError(f"--scheduler: cannot connect to {short(scheduler)}: "
                               f"{type(exc).__name__}: {short(str(exc), 120)}") from None


def check_reading(reading: Reading, limit: float = WORKSPACE) -> None:
    """Refuse (one line) a reading whose keys the scenario schema does not know."""
    from ..rally.scenarios import ScenarioError, parse_scenario

    params = rally_parameters(reading, limit)
    mid = parameter_values(params, np.array([np.mean(p.bounds) for p in params]))
    for case, m in rally_mappings(mid, reading, hand_chosen_mappings(), limit).items():
        try:
            parse_scenario(m, f"{case} with reading {reading.name}")
        except ScenarioError as exc:
            raise CalibrationError(f"--reading: {exc}") from None


def calibrate(out: str | Path, readings: Sequence[str | Reading] = ("default",),
              seed: int = 0, generations: int = 60, popsize: int = 12,
              single_generations: int | None = None, scheduler: str | None = None,
              chunk: int = 32, limit: float = WORKSPACE, objective: str = "table",
              progress: Progress | None = None,
              on_call: Callable[[int], None] | None = None,
              single_state: str | Path | None = None, force: bool = False,
              guard: OutputFolder | None = None) -> list[CalibrationRun]:
    """Fit the unknowns to Table II and to §V-B for every reading; write the outputs.

    Parameters
    ----------
    out : path
        Output folder. One reading: ``out/calibration.json``, ``out/scenarios/*.toml``,
        ``out/easy.json``, ``out/hard.json`` and ``out/state/``. Several: the same in
        ``out/<reading>/`` and ``out/summary.json`` (the best reading first).
    readings : sequence of str or Reading
        Names of :data:`READINGS` (joined by ``+``) or ``KEY=VALUE,...``
        (:func:`resolve_reading`).
    seed : int
        Seed of the optimiser (the same seed gives the same fit).
    generations, popsize : int
        Differential-evolution generations and population factor (``popsize`` × the number
        of fitted values candidates per generation, seven rallies each).
    single_generations : int, optional
        Generations of the §V-B fit (default ``generations``).
    scheduler : str, optional
        A Dask scheduler address: population chunks of ``chunk`` candidates become tasks.
    limit : float
        Half-width of the workspace (m): the parameters' bounds and the feasibility of a
        rally (module docstring).
    objective : str
        ``"table"`` or ``"hits"`` (:data:`OBJECTIVES`).
    progress, on_call : callable, optional
        ``progress(call, calls, stage)`` after every objective call (:mod:`bimanual._progress`;
        ``stage`` names the fit of :data:`~bimanual.studies.evolution.FIT_LABELS` and its best
        objective so far, and ``call`` starts at 1 for each fit); ``on_call(call)``.
    single_state : path, optional
        Where the §V-B fit keeps its journal, a folder relative to ``out``'s guarded folder
        (default ``state`` beside the Table II fit's): the fit depends only on the reading's
        ``r`` and margin, the workspace, the seed and the population, so runs that share
        these can share its journal (the study does).
    force : bool
        Replace files in ``out`` that the calibration did not write (its record,
        ``out/.bimanual-calibrate.json``, names every file it wrote with its SHA-256, the
        journal's included; :class:`bimanual._safeio.OutputFolder`).
    guard : OutputFolder, optional
        The guarded folder ``out`` lies in (``out`` and ``single_state`` then relative to
        it): the study writes every fit into one folder with one record.

    Raises
    ------
    CalibrationError
        A bad reading, setting, scheduler or an ``out`` holding another calibration.
    OutputError
        ``out`` cannot be written (a file, a system folder, a symbolic link below it, a
        file the calibration did not write), before any work.
    """
    if generations < 1 or popsize < 5 or chunk < 1 or seed < 0:
        raise CalibrationError("calibrate: generations and chunk must be >= 1, popsize >= 5, "
                               "seed >= 0")
    if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not (
            math.isfinite(limit) and 0 < limit <= 100):
        raise CalibrationError(f"--workspace: must be a number in (0, 100] m, got {limit!r}")
    if objective not in OBJECTIVES:
        raise CalibrationError(f"--objective: must be one of {', '.join(OBJECTIVES)}, got "
                               f"{short(objective)!r}")
    limit = float(limit)
    resolved = [r if isinstance(r, Reading) else resolve_reading(r)
                for r in (readings or ("default",))]
    names = [r.name for r in resolved]
    if len(set(names)) != len(names):
        raise CalibrationError(f"--reading: a reading is given twice ({', '.join(names)})")
    if guard is None:
        guard, base = OutputFolder(out, "calibrate", force=force), ""
    else:
        base = _prefix(out)
    prefixes = [base] if len(resolved) == 1 else [f"{base}{n}/" for n in names]
    sstate_rel = None if single_state is None else _prefix(single_state).rstrip("/")
    guard.check([rel for prefix in prefixes for rel in planned_files(prefix)]
                + ([f"{base}summary.json"] if len(resolved) > 1 else []))
    root = guard.root
    bases = hand_chosen_mappings()
    for reading in resolved:  # a reading the schema does not know: refused before work
        check_reading(reading, limit)
    client = _client(scheduler)
    runs = []
    try:
        for reading, prefix in zip(resolved, prefixes, strict=True):
            folder = root / prefix
            params = rally_parameters(reading, limit)
            sparams = single_parameters(limit)
            settings = {"reading": reading.to_dict(), "seed": seed, "popsize": popsize,
                        "limit": limit, "objective": objective,
                        "parameters": [[p.name, p.lower, p.upper, p.log] for p in params],
                        "single_parameters": [[p.name, p.lower, p.upper, p.log]
                                              for p in sparams],
                        "windows": WINDOWS, "paper": [PAPER_TABLE_II, PAPER_SINGLE],
                        "bases": _spec_hash(hand_chosen_texts())}
            _prepare(guard, prefix, settings)
            state = (guard, f"{prefix}state")

            def rows(us: np.ndarray, _r: Reading = reading, _p: tuple = params) -> np.ndarray:
                return evaluate_rally(us, _r, bases, limit, _p, objective == "claims")

            def srows(us: np.ndarray, _r: Reading = reading) -> np.ndarray:
                return evaluate_single(us, _r)

            t0 = time.process_time()
            fit = ResumableFit("table", params, rows, lambda r: rally_objective(r, objective),
                       ROW_WIDTH + (CLAIM_WIDTH if objective == "claims" else 0))
            rally = fit.run(state, seed, generations, popsize, client, chunk, progress, on_call)
            sfit = ResumableFit("single", sparams, srows, lambda r: single_objective(r, limit),
                        SINGLE_WIDTH)
            sstate = state if sstate_rel is None else (guard, sstate_rel)
            single = sfit.run(sstate, seed, single_generations or generations, popsize,
                              client, chunk, progress, on_call)
            settings_out = {**settings, "generations": generations,
                            "single_generations": single_generations or generations,
                            "cpu_seconds": _add_cpu(guard, f"{prefix}state",
                                                    time.process_time() - t0)}
            result = _write_outputs(guard, prefix, reading, rally, single, settings_out)
            runs.append(CalibrationRun(reading.name, folder,
                                       result["table_ii"]["mean_abs_ln_error"],
                                       single["objective"], result))
    finally:
        if client is not None:
            client.close()
    if len(runs) > 1:
        order = sorted(runs, key=lambda r: r.result["table_ii"]["optimiser_objective"])
        guard.write_text(f"{base}summary.json", record_json({
            "best": order[0].reading,
            "readings": [{"reading": r.reading, "folder": r.folder.name,
                          "mean_abs_ln_error": r.objective,
                          "feasible": r.result["table_ii"]["feasible"],
                          "met": r.result["table_ii"]["met"],
                          "single_collision_met": r.result["single_collision"]["met"]}
                         for r in order]}))
    return runs
