r"""The calibration study: Table II against the workspace, the fits' identifiability, and the
fits beside the plain one (``docs/calibration.md``).

``bimanual calibrate --study --out DIR`` (:func:`run_study`) runs every fit of
:func:`study_plan` with :func:`bimanual.studies.calibrate.calibrate`, each in its own folder
``DIR/<reading>/L<limit>-s<seed>-<objective>/`` (each resumable: rerunning the command
continues where it stopped) and the profiles of the chosen fit (:func:`run_profiles`), and
writes ``DIR/study.json`` and ``DIR/profiles.json``: the files kept in the package as
``bimanual/studies/data/calibrated/study.json`` and ``profiles.json``.

The plan (:func:`study_plan`)
----------------------------
First every reading of :data:`STUDY_READINGS` at ``L = 1`` m, and the ``claims`` objective
for :data:`CLAIMS_READINGS`; then

* **Trade-off**: the readings of :data:`TRADEOFF_READINGS` at every workspace half-width of
  :data:`WIDTHS` (0.65 m, the paddles' own separation of 1.3 m halved, to 3 m); the other
  readings at 3 m;
* **Seeds**: every reading at ``L = 1`` m with :data:`SEEDS` seeds in all;
* **Hits 2-12**: :data:`HITS_READINGS` with the ``hits`` objective (hits 2-12 must carry at
  least 20 % of each number, :data:`bimanual.studies.calibration_setup.HIT_SHARE`);
* **Estimate readings** (:data:`ESTIMATE_READINGS`) at ``L = 1`` m;

and last the **refined** fits: the ``L = 1`` m fits of :data:`REFINE_READINGS` (plain and
claims objective) continued to :data:`REFINE_GENERATIONS` generations. Then the profiles of
the fit :func:`choose` picks among them all, and its files in ``DIR/shipped/``.

The profiles (:func:`run_profiles`)
-----------------------------------
For every parameter of the chosen fit, the Table II objective along
:data:`PROFILE_POINTS` values across its bounds with the others refitted (a small
differential evolution started from the best fit, :data:`PROFILE_BUDGET`). The report also
draws the profile with the others fixed, computed when it is built
(:func:`fixed_profiles`).

Which parameters Table II determines (:func:`identifiability`)
-------------------------------------------------------------
A parameter is *determined* when its refitted profile rises by more than
:data:`PROFILE_RISE` above the best objective within its bounds on both sides of the optimum
or up to a bound that binds (the objective's best lies within 2 % of it), and the seeds whose
objective is within :data:`PROFILE_RISE` of the best agree on it to within 10 % of its range,
each taken on the best fit's side of its mirror image (:func:`mirror_values`) (when they do not: *the profile determines it, the seeds disagree*, the fits did not all
reach the optimum); *one-sided* when the profile rises on one side only; *not determined*
otherwise.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._safeio import OutputFolder, read_record, short
from . import calibrate as cal
from .evolution import MAX_STATE_BYTES, ResumableFit

#: Largest JSON file of a study read back (bytes).
MAX_RECORD_BYTES = 64 << 20

__all__ = ["STUDY_READINGS", "TRADEOFF_READINGS", "ESTIMATE_READINGS", "REFINE_READINGS",
           "REFINE_GENERATIONS", "SINGLE_GENERATIONS", "WIDTHS", "SEEDS", "write_shipped",
           "RunSpec", "study_plan", "run_study", "run_profiles", "fixed_profiles",
           "beyond_bounds", "BEYOND_STEPS", "claim_profiles", "CLAIM_PROFILE_POINTS",
           "identifiability", "PROFILE_POINTS", "PROFILE_RISE", "evaluate_records",
           "seed_spread", "MIRRORED", "mirror_values", "judge_fits", "choose", "score",
           "refresh_study",
           "refresh_profiles"]

#: The readings of the study: the default, the per-case damping, and the readings that change
#: the scale of attention (the time unit, the full horizon, the margin at the paddle's edge),
#: alone and with the time unit.
STUDY_READINGS = ("default", "per-case", "time-unit", "time-unit+per-case", "full-horizon",
                  "paddle-margin", "time-unit+full-horizon", "time-unit+paddle-margin")
#: The readings of the trade-off over every width of :data:`WIDTHS` (the others: at 1 m and
#: 3 m only); of the hits and claims objectives.
TRADEOFF_READINGS = ("default", "per-case", "time-unit", "time-unit+per-case",
                     "time-unit+full-horizon", "time-unit+paddle-margin")
CLAIMS_READINGS = TRADEOFF_READINGS
#: The readings of the estimate (20) and of the idle paddle, fitted at ``L = 1`` m.
ESTIMATE_READINGS = ("signed", "time-unit+signed", "time-unit+constrained", "time-unit+hold")
#: Workspace half-widths of the trade-off (m).
WIDTHS = (0.65, 1.0, 1.5, 2.0, 3.0)
#: Seeds per reading at ``L = 1`` m.
SEEDS = 5
#: The readings whose fits at ``L = 1`` m are continued to :data:`REFINE_GENERATIONS` (the
#: only ones that reach the paper's scale of attention inside the workspace) and the
#: §V-B fit's generations (it is cheap: 5 values).
REFINE_READINGS = ("time-unit", "time-unit+per-case", "time-unit+full-horizon",
                   "time-unit+paddle-margin")
REFINE_GENERATIONS = 300
#: The readings fitted with the ``hits`` objective: the default and those of
#: :data:`REFINE_READINGS`, so that the hits fit stands beside every fit that can be shipped.
HITS_READINGS = ("default", *REFINE_READINGS)
SINGLE_GENERATIONS = 200
#: Values per parameter of a profile, and the refit's differential evolution there.
PROFILE_POINTS = 7
PROFILE_BUDGET = {"generations": 20, "popsize": 5}
#: Rise of the objective (mean |ln|) that a profile must show to determine a parameter.
PROFILE_RISE = 0.05


@dataclass(frozen=True)
class RunSpec:
    """One fit of the study."""

    reading: str
    limit: float
    seed: int
    objective: str = "table"
    role: str = "trade-off"
    generations: int | None = None  # None: the study's budget; else a refined fit's

    @property
    def folder(self) -> str:
        extra = "" if self.generations is None else f"-g{self.generations}"
        return f"{self.reading}/L{self.limit:g}-s{self.seed}-{self.objective}{extra}"

    @property
    def base_folder(self) -> str:
        """The fit at the study's budget that a refined fit continues."""
        return f"{self.reading}/L{self.limit:g}-s{self.seed}-{self.objective}"


def study_plan(readings: Sequence[str] = STUDY_READINGS, widths: Sequence[float] = WIDTHS,
               seeds: int = SEEDS, seed: int = 0,
               refine_generations: int = REFINE_GENERATIONS) -> list[list[RunSpec]]:
    """The fits of the study in three phases: those at ``L = 1`` m (every reading, and the
    claims objective); the rest at the study's budget (the other widths, the other seeds,
    the hits objective, the estimate readings); and the refined fits, which continue the
    ``L = 1`` m fits of :data:`REFINE_READINGS` (plain and claims objective) to
    ``refine_generations``. Readings not in ``readings`` are left out of every part but the
    estimate readings."""
    keep = set(readings)
    one = cal.WORKSPACE
    first = [RunSpec(r, one, seed) for r in readings]
    first += [RunSpec(r, one, seed, "claims", role="claims") for r in CLAIMS_READINGS
              if r in keep]
    rest = [RunSpec(r, float(w), seed) for r in readings for w in widths
            if float(w) != one and (r in TRADEOFF_READINGS or float(w) == max(widths))]
    rest += [RunSpec(r, one, s, role="seeds") for r in readings
             for s in range(seed + 1, seed + seeds)]
    rest += [RunSpec(r, one, seed, "hits", role="hits") for r in HITS_READINGS if r in keep]
    rest += [RunSpec(r, one, seed, role="estimate") for r in ESTIMATE_READINGS]
    refine = [RunSpec(r, one, seed, obj, role="refined", generations=refine_generations)
              for r in REFINE_READINGS if r in keep for obj in ("table", "claims")]
    return [first, rest, refine]


def _compact(record: dict, role: str) -> dict:
    """A run's ``calibration.json`` for ``study.json``: the histories cut to the best value
    per generation."""
    out = json.loads(json.dumps(record))
    out["role"] = role
    for part in ("table_ii", "single_collision"):
        out[part]["history"] = [h["best"] if isinstance(h, Mapping) else h
                                for h in out[part]["history"]]
    return out


def score(mean_abs_ln: float, held: int) -> float:
    """The rule that chooses the shipped fit: Table II's mean |ln| plus
    :data:`bimanual.studies.calibration_setup.CLAIM_WEIGHT` per rally claim of §V-C not held."""
    from .claims import RALLY_CLAIMS

    return float(mean_abs_ln + cal.CLAIM_WEIGHT * (len(RALLY_CLAIMS) - held))


def judge_fits(records: Sequence[Mapping[str, Any]], claims: bool = True) -> list[dict]:
    """Every fit recomputed now from its parameters: Table II's mean |ln| and feasibility
    (its rallies over :data:`bimanual.studies.calibrate.WINDOWS`, one lockstep batch), the
    rally claims over :data:`bimanual.studies.claims.TREND_COLLISIONS` collisions (with
    ``claims``), §V-B's errors and shape, and :func:`score`."""
    from dataclasses import replace

    from ..rally.simulator import simulate_rallies
    from .claims import TREND_COLLISIONS, rally_claims

    cfgs = [cal.record_scenarios(r) for r in records]
    flat = [replace(c, collisions=cal.WINDOWS[c.name]) for cs in cfgs for c in cs]
    res = simulate_rallies(flat)
    trend = simulate_rallies([c for cs in cfgs for c in cs],
                             collisions=TREND_COLLISIONS) if claims else []
    out = []
    for i, rec in enumerate(records):
        rr = res[7 * i:7 * i + 7]
        t2 = cal.table_ii(rr)
        feasible = all(r.survived >= cal.WINDOWS[r.config.name] for r in rr)
        single = _single_now(rec)
        row = {"folder": rec.get("folder", ""), "reading": rec["reading"]["name"],
               "limit": rec["settings"]["limit"], "seed": rec["seed"],
               "objective": rec["settings"]["objective"], "role": rec.get("role", ""),
               "mean_abs_ln_error": t2["mean_abs_ln_error"], "feasible": feasible,
               "stored_mean_abs_ln_error": rec["table_ii"]["mean_abs_ln_error"],
               "table": t2["table"], "single": single, "record": rec}
        if claims:
            got = rally_claims({r.config.name: r for r in trend[7 * i:7 * i + 7]})
            row["claims"] = {c.key: c.verdict for c in got}
            row["held"] = sum(c.held is True for c in got)
            row["score"] = score(t2["mean_abs_ln_error"], row["held"])
        out.append(row)
    return out


def _single_now(record: Mapping[str, Any]) -> dict:
    """§V-B of a record recomputed now: the three relative errors, whether they meet
    :data:`bimanual.studies.calibrate.TARGET_SINGLE` and Fig. 5's shape."""
    params = cal.single_parameters(float(record["settings"]["limit"]))
    p = record["single_collision"]["parameters"]
    u = np.array([[q.coordinate(p[q.name]["value"]) for q in params]])
    rows = cal.evaluate_single(u, cal.record_reading(record))
    costs = rows[0, :3]
    rel = {k: float(c / v - 1.0) for (k, v), c in zip(cal.PAPER_SINGLE.items(), costs,
                                                      strict=True)}
    shape = bool(cal.single_objective(rows, float(record["settings"]["limit"]))[0]
                 < cal.INFEASIBLE)
    return {"relative_error": rel, "shape_met": shape,
            "met": shape and all(abs(x) <= cal.TARGET_SINGLE for x in rel.values())}


def choose(judged: Sequence[Mapping[str, Any]]) -> Mapping[str, Any] | None:
    """The shipped fit by the rule of ``docs/calibration.md``: among the feasible fits at
    ``L = 1`` m whose §V-B meets its target with Fig. 5's shape, the lowest :func:`score`."""
    ok = [j for j in judged if j["limit"] == cal.WORKSPACE and j["feasible"]
          and j["single"]["met"] and "score" in j]
    return min(ok, key=lambda j: j["score"]) if ok else None


def run_study(out: str | Path, generations: int = 120, popsize: int = 10,
              single_generations: int = SINGLE_GENERATIONS, seed: int = 0,
              readings: Sequence[str] = STUDY_READINGS, widths: Sequence[float] = WIDTHS,
              seeds: int = SEEDS, refine_generations: int = REFINE_GENERATIONS,
              profile: bool = True, profile_budget: Mapping[str, int] | None = None,
              say: Callable[[str], None] | None = None, force: bool = False,
              only: Sequence[str] | None = None) -> dict:
    """Run the study's fits (:func:`study_plan`) into ``out``, writing ``study.json`` after
    every fit; then the profiles of the fit :func:`choose` picks (Table II objective) into
    ``profiles.json`` and that fit's files into ``shipped/`` (:func:`write_shipped`).

    Every fit is resumable in its folder; a refined fit starts from a copy of its base fit's
    journal, so it continues it. The §V-B fits of runs that share ``r``, the margin, the
    workspace and the seed share one journal (``out/single/``). ``out`` is one guarded
    folder (:class:`bimanual._safeio.OutputFolder`): ``single/``, every fit's folder, the
    profiles and ``shipped/`` are files of its one record; ``force`` replaces files it did
    not write.

    ``only`` (folders of the plan, e.g. ``time-unit/L1-s1-table``) runs those fits alone and
    adds them to the runs ``out/study.json`` already holds (which must come from the same
    study command; a run of the same folder is replaced), in the plan's order; the profiles
    are not rerun (``profiles.json`` stays as it is) and ``shipped/`` is written when the
    rule's choice has its files in ``out``. This is how fits the study did not reach are
    added to a study's record, e.g. the one kept in the package.

    Returns ``{"runs": [...], "chosen": folder or None, "shipped": whether shipped/ was
    written}``.
    """
    guard = OutputFolder(out, "calibrate", force=force)
    say = say or (lambda msg: None)
    phases = study_plan(readings, widths, seeds, seed, refine_generations)
    plan = [spec for p in phases for spec in p]
    order = {spec.folder: k for k, spec in enumerate(plan)}
    command = _study_command(generations, popsize, single_generations, seed, readings, seeds,
                             refine_generations)
    kept: list[dict] = []
    head: dict[str, Any] = {}
    cpu_before = 0.0
    specs = plan
    if only is not None:
        unknown = [f for f in only if f not in order]
        if unknown or not only:
            raise cal.CalibrationError(
                f"--only: {short(unknown[0])!r} is not a fit of this study's plan (a folder such as "
                f"{plan[0].folder!r})" if unknown else "--only: no fit named")
        chosen_folders = set(only)
        specs = [spec for spec in plan if spec.folder in chosen_folders]
        if os.path.lexists(guard.root / "study.json"):
            head = _read_json(guard.root / "study.json", "a calibration study's record")
            if head.get("command") != command:
                raise cal.CalibrationError(
                    f"--only: '{guard.root / 'study.json'}' holds the study "
                    f"{str(head.get('command'))[:200]!r}, not {command!r}; give its options")
            kept = [r for r in head["runs"] if r.get("folder") not in chosen_folders]
            # the study's CPU time without the runs these fits replace (a fit's own time,
            # its resumes included, is in its record)
            cpu_before = float(head.get("cpu_seconds", 0.0)) - sum(
                float(r["settings"].get("cpu_seconds", 0.0)) for r in head["runs"]
                if r.get("folder") in chosen_folders)
    singles = sorted({_single_folder(spec) for spec in specs})
    guard.check(["study.json", *(["profiles.json"] if only is None else []),
                 "shipped/calibration.json",
                 *(rel for spec in specs for rel in cal.planned_files(f"{spec.folder}/")),
                 *(f"{s}/single-00000.npz" for s in singles  # the journal's folders
                   if not os.path.lexists(guard.root / s / "single-00000.npz"))])
    new: list[dict] = []
    t0 = time.process_time()

    def merged() -> list[dict]:
        return sorted(kept + new, key=lambda r: order.get(r.get("folder", ""), len(order)))

    for k, spec in enumerate(specs):
        say(f"fit {k + 1}/{len(specs)}: {spec.folder}")
        if spec.generations is not None and not os.path.lexists(
                guard.root / spec.folder / "state"):
            _copy_state(guard, f"{spec.base_folder}/state", f"{spec.folder}/state")
        reading = cal.resolve_reading(spec.reading)
        single = _single_folder(spec)
        res = cal.calibrate(spec.folder, [reading], seed=spec.seed,
                            generations=spec.generations or generations, popsize=popsize,
                            single_generations=single_generations, limit=spec.limit,
                            objective=spec.objective, single_state=single, guard=guard)
        rec = _compact(res[0].result, spec.role)
        rec["folder"] = spec.folder
        new.append(rec)
        cpu = (cpu_before + sum(r["settings"]["cpu_seconds"] for r in new) if only is not None
               else time.process_time() - t0)
        guard.write_text("study.json", cal.record_json(
            {**head, "command": command, "cpu_seconds": cpu, "runs": merged()}))
    runs = merged()
    judged = judge_fits(runs)
    best = choose(judged)
    if only is None and profile and best is not None:
        say(f"profiles of {best['folder']}")
        prof = run_profiles("profiles/" + best["folder"].replace("/", "_"),
                            best["record"], budget=profile_budget, objective="table", say=say,
                            guard=guard)
        prof["base_folder"] = best["folder"]
        guard.write_text("profiles.json", cal.record_json(prof))
    shipped = best is not None and (only is None or os.path.lexists(
        guard.root / best["folder"] / "calibration.json"))
    if shipped:
        write_shipped(guard, judged)
    elif best is not None:
        say(f"the rule's choice is {best['folder']}, whose files are not in {guard.root}: "
            "shipped/ not written")
    return {"runs": runs, "chosen": None if best is None else best["folder"],
            "shipped": shipped}


def _single_folder(spec: RunSpec) -> str:
    """The §V-B journal a fit shares with the fits of the same ``r``, margin, workspace and
    seed (relative to the study's folder)."""
    reading = cal.resolve_reading(spec.reading)
    return (f"single/r{reading.control_penalty:g}-margin"
            f"{reading.keys.get('margin', 0.03):g}-L{spec.limit:g}-s{spec.seed}")


def _copy_state(guard: OutputFolder, src: str, dst: str) -> None:
    """Copy the journal and settings of the fit whose state is ``src`` to ``dst`` (both
    relative to ``guard``'s folder) through the guard: only files its record names with
    their current SHA-256 (read back as untrusted input); ``cpu.json`` stays (a fit
    reports its own CPU time)."""
    prefix = f"{src}/"
    for rel, digests in sorted(guard.files.items()):
        name = rel[len(prefix):]
        if not rel.startswith(prefix) or "/" in name or name == "cpu.json" or not digests:
            continue
        try:
            data = read_record(guard.root / rel, MAX_STATE_BYTES, ValueError, "a state file")
        except ValueError:
            continue  # recomputed by the refined fit
        if data is not None and hashlib.sha256(data).hexdigest() in digests:
            guard.write_bytes(f"{dst}/{name}", data)


def _read_json(path: Path, what: str) -> Any:
    """A JSON file of a study read as untrusted input; one line naming it otherwise."""
    try:
        data = read_record(path, MAX_RECORD_BYTES, ValueError, what)
        if data is None:
            raise ValueError("missing")
        return json.loads(data)
    except (ValueError, RecursionError) as exc:
        raise cal.CalibrationError(f"'{path}' is not {what} ({str(exc)[:120]})") from None


def refresh_study(src: str | Path, out: str | Path,
                  say: Callable[[str], None] | None = None, force: bool = False) -> dict:
    """Recompute a finished or partial study with this version of the code: every run of
    ``src/study.json`` through :func:`bimanual.studies.calibrate.refresh` into
    ``out/<folder>/`` (its tables, objective and feasibility evaluated now, the fit's trace
    kept), ``out/study.json``, the objectives of ``src/profiles.json`` at their stored
    values (:func:`evaluate_records`) into ``out/profiles.json``, and ``out/shipped/``
    (:func:`write_shipped`, the rule's choice among the refreshed runs). The fits themselves
    are not rerun. Returns ``{"runs": [...]}``."""
    src = Path(src)
    guard = OutputFolder(out, "calibrate", force=force)
    guard.check(["study.json", "profiles.json", "shipped/calibration.json"])
    say = say or (lambda msg: None)
    study = _read_json(src / "study.json", "a calibration study's record")
    runs = []
    for k, rec in enumerate(study["runs"]):
        say(f"refresh {k + 1}/{len(study['runs'])}: {rec['folder']}")
        new = cal.refresh(rec["folder"], rec, guard=guard)
        runs.append(_compact(new, rec.get("role", "")))
    from .._version import __version__

    guard.write_text("study.json", cal.record_json(
        {"command": study["command"], "cpu_seconds": study["cpu_seconds"],
         "refreshed_with": __version__, "runs": runs}))
    if (src / "profiles.json").is_file():
        prof = _read_json(src / "profiles.json", "a calibration study's profiles")
        guard.write_text("profiles.json", cal.record_json(refresh_profiles(prof)))
    write_shipped(guard)
    return {"runs": runs}


def refresh_profiles(profiles: Mapping[str, Any]) -> dict:
    """``profiles`` (:func:`run_profiles`) with every point's objective evaluated now at its
    stored values (one lockstep batch); the refits that found those values are not rerun."""
    from .._version import __version__

    out = json.loads(json.dumps(profiles))
    reading = cal.Reading.from_dict(out["reading"])
    pts = [q for rows in out["profiles"].values() for q in rows]
    f = evaluate_records([q["values"] for q in pts], reading, float(out["limit"]),
                         out["objective"])
    for q, v in zip(pts, f.tolist(), strict=True):
        q["objective"] = v
    out["refreshed_with"] = __version__
    return out


def _study_command(generations: int, popsize: int, single: int, seed: int,
                   readings: Sequence[str], seeds: int, refine: int) -> str:
    extra = "" if tuple(readings) == STUDY_READINGS else "".join(
        f" --reading {r}" for r in readings)
    return (f"bimanual calibrate --study --out DIR --budget {generations} --single-budget "
            f"{single} --popsize {popsize} --seed {seed} --seeds {seeds} --refine-budget "
            f"{refine}{extra}")


# ---------------------------------------------------------------- profiles


def _record_u(record: Mapping[str, Any], params: Sequence[cal.Parameter]) -> np.ndarray:
    p = record["table_ii"]["parameters"]
    return np.array([q.coordinate(p[q.name]["value"]) for q in params])


def _profile_grid(param: cal.Parameter, best: float, points: int) -> np.ndarray:
    lo, hi = param.bounds
    grid = np.linspace(lo, hi, points)
    return np.unique(np.concatenate([grid, [best]]))


def run_profiles(out: str | Path, record: Mapping[str, Any], points: int = PROFILE_POINTS,
                 budget: Mapping[str, int] | None = None, objective: str | None = None,
                 say: Callable[[str], None] | None = None,
                 names: Sequence[str] | None = None, force: bool = False,
                 guard: OutputFolder | None = None) -> dict:
    """Refitted profiles of ``record``'s fit (module docstring): per parameter (those of
    ``names``, default all) and grid value, the others refitted by differential evolution
    started from the fit (each point resumable in ``out/<parameter>-<k>/``). ``out`` is a
    guarded folder (``force`` as for :func:`bimanual.studies.calibrate.calibrate`), or,
    with ``guard``, a folder relative to ``guard``'s."""
    budget = dict(PROFILE_BUDGET if budget is None else budget)
    reading = cal.record_reading(record)
    limit = float(record["settings"]["limit"])
    objective = objective or record["settings"]["objective"]
    params = cal.rally_parameters(reading, limit)
    u0 = _record_u(record, params)
    bases = cal.hand_chosen_mappings()
    if guard is None:
        guard, base = OutputFolder(out, "calibrate", force=force), ""
    else:
        base = Path(out).as_posix().strip("/") + "/"
    profiles: dict[str, list[dict]] = {}
    for j, param in enumerate(params):
        if names is not None and param.name not in names:
            continue
        rows = []
        for k, x in enumerate(_profile_grid(param, u0[j], points)):
            if say:
                say(f"profile {param.name} {k + 1}")
            folder = f"{base}{param.name}-{k}"
            others = tuple(p for i, p in enumerate(params) if i != j)

            def full(us: np.ndarray, _j: int = j, _x: float = float(x)) -> np.ndarray:
                us = np.atleast_2d(us)
                return np.insert(us, _j, _x, axis=1)

            def rows_fn(us: np.ndarray, _full=full) -> np.ndarray:
                return cal.evaluate_rally(_full(us), reading, bases, limit, params)

            fit = ResumableFit("profile", others, rows_fn,
                           lambda r: cal.rally_objective(r, objective), cal.ROW_WIDTH)
            res = fit.run((guard, folder), 0, budget["generations"], budget["popsize"],
                          x0=np.delete(u0, j))
            u = full(res["u"])[0]
            rows.append({"coordinate": float(x), "value": param.value(float(x)),
                         "objective": res["objective"],
                         "values": cal.parameter_values(params, u)})
        profiles[param.name] = rows
    return {"reading": reading.to_dict(), "limit": limit, "objective": objective,
            "base_folder": record.get("folder", ""), "budget": budget, "points": points,
            "base_values": cal.parameter_values(params, u0), "profiles": profiles}


def evaluate_records(values: Sequence[Mapping[str, float]], reading: cal.Reading,
                     limit: float, objective: str = "table") -> np.ndarray:
    """The fit objective of every set of values (one lockstep batch): recomputed with this
    version of the code, not read from a file."""
    params = cal.rally_parameters(reading, limit)
    us = np.array([[p.coordinate(v[p.name]) for p in params] for v in values])
    rows = cal.evaluate_rally(us, reading, cal.hand_chosen_mappings(), limit, params)
    return cal.rally_objective(rows, objective)


def _one_at_a_time(record: Mapping[str, Any], grids: Sequence[tuple[int, Sequence[float]]],
                   objective: str) -> list[np.ndarray]:
    """``objective`` of ``record``'s fit with parameter ``j`` moved along each grid of search
    coordinates (``(j, grid)``), the others fixed at the fit: one lockstep batch, one array
    per grid."""
    reading = cal.record_reading(record)
    limit = float(record["settings"]["limit"])
    params = cal.rally_parameters(reading, limit)
    u0 = _record_u(record, params)
    us = []
    for j, grid in grids:
        for x in grid:
            u = u0.copy()
            u[j] = x
            us.append(u)
    if not us:
        return []
    rows = cal.evaluate_rally(np.array(us), reading, cal.hand_chosen_mappings(), limit, params)
    f = cal.rally_objective(rows, objective)
    out, k = [], 0
    for _, grid in grids:
        out.append(f[k:k + len(grid)])
        k += len(grid)
    return out


def fixed_profiles(record: Mapping[str, Any], points: int = 13) -> dict[str, dict]:
    """Profiles of ``record``'s fit with the other parameters *fixed* at the fit, computed
    now (one lockstep batch): per parameter the grid values and the objective."""
    params = cal.rally_parameters(cal.record_reading(record), float(record["settings"]["limit"]))
    grids = [(j, np.linspace(*p.bounds, points)) for j, p in enumerate(params)]
    f = _one_at_a_time(record, grids, record["settings"]["objective"])
    return {params[j].name: {"values": [params[j].value(x) for x in g],
                             "objective": fj.tolist()}
            for (j, g), fj in zip(grids, f, strict=True)}


#: How far :func:`beyond_bounds` probes past the end of a search range, as shares of the
#: parameter's search range (its search coordinate: decades for a log parameter).
BEYOND_STEPS = (0.1, 0.25, 0.5)


def _past(param: cal.Parameter, side: str, steps: Sequence[float]) -> list[float]:
    """Search coordinates past ``param``'s ``side`` bound by ``steps`` of its search range."""
    lo, hi = param.bounds
    edge, outwards = (lo, -1.0) if side == "lower" else (hi, 1.0)
    return [edge + outwards * t * (hi - lo) for t in steps]


def beyond_bounds(record: Mapping[str, Any], steps: Sequence[float] = BEYOND_STEPS
                  ) -> list[dict]:
    """What the ends of the search ranges cost ``record``'s Table II fit: for each parameter
    the fit left within 2 % of a bound that is only the end of a search range
    (:func:`bimanual.studies.calibration_setup.bounds_reached` with no physical reason), the
    ``table`` objective (Table II's mean ``|ln|``, whatever objective the fit ran with) with
    the other parameters *fixed* at the fit, at the fit's own value and at
    the bound moved outwards by each of ``steps`` (shares of the search range), computed now
    in one lockstep batch. A bound the physical regime sets is not probed: beyond it the
    rally leaves that regime. One entry per such parameter: ``{"parameter", "side",
    "fitted", "values", "objective"}`` (``values[0]`` and ``objective[0]`` at the fit)."""
    params = cal.rally_parameters(cal.record_reading(record), float(record["settings"]["limit"]))
    u0 = _record_u(record, params)
    probes = [(j, side, [u0[j], *_past(params[j], side, steps)])
              for j, side, reason in cal.bounds_reached(params, u0) if not reason]
    f = _one_at_a_time(record, [(j, grid) for j, _, grid in probes], "table")
    return [{"parameter": params[j].name, "side": side, "fitted": params[j].value(grid[0]),
             "values": [params[j].value(x) for x in grid], "objective": fj.tolist()}
            for (j, side, grid), fj in zip(probes, f, strict=True)]


#: Grid points per parameter of :func:`claim_profiles` over its search range.
CLAIM_PROFILE_POINTS = 9


def _with_values(record: Mapping[str, Any], values: Mapping[str, float]) -> dict:
    """A copy of ``record`` whose Table II fit has ``values`` (the others its own)."""
    out = json.loads(json.dumps(record))
    for name, v in values.items():
        out["table_ii"]["parameters"][name]["value"] = float(v)
    return out


def claim_profiles(record: Mapping[str, Any], profiles: Mapping[str, Any] | None = None,
                   points: int = CLAIM_PROFILE_POINTS,
                   steps: Sequence[float] = BEYOND_STEPS) -> list[dict]:
    """The rally claims of §V-C along every parameter of ``record``'s fit, judged now as a fit
    is judged (:func:`judge_fits`: Table II over the windows, the claims over 200 collisions):

    * ``"fixed"``: the parameter on ``points`` values across its search range, the others
      fixed at the fit;
    * ``"beyond"``: past each end of its range that is only a search range's end (no physical
      reason: ``Parameter.lower_binds`` / ``upper_binds`` empty), by ``steps`` of the range,
      the others fixed — whether or not the fit is at that end;
    * ``"refitted"``: every point of ``profiles`` (a :func:`run_profiles` record of this fit),
      the others refitted there.

    One row per point: ``{"parameter", "kind", "value", "mean_abs_ln_error", "feasible",
    "claims": {key: verdict}, "held"}``."""
    if profiles is not None and profiles.get("base_folder") != record.get("folder"):
        raise ValueError(f"profiles of {profiles.get('base_folder')!r}, not of the fit "
                         f"{record.get('folder')!r}")
    reading = cal.record_reading(record)
    limit = float(record["settings"]["limit"])
    params = cal.rally_parameters(reading, limit)
    u0 = _record_u(record, params)
    base = {p.name: p.value(x) for p, x in zip(params, u0, strict=True)}
    points_at: list[tuple[str, str, dict[str, float]]] = []
    for p in params:
        grid = [("fixed", x) for x in np.linspace(*p.bounds, points)]
        for side, why in (("lower", p.lower_binds), ("upper", p.upper_binds)):
            if not why:
                grid += [("beyond", x) for x in _past(p, side, steps)]
        points_at += [(p.name, kind, {**base, p.name: p.value(x)}) for kind, x in grid]
    for name, pts in (profiles or {}).get("profiles", {}).items():
        points_at += [(name, "refitted", dict(pt["values"])) for pt in pts]
    judged = judge_fits([_with_values(record, v) for _, _, v in points_at])
    return [{"parameter": name, "kind": kind, "value": v[name],
             "mean_abs_ln_error": j["mean_abs_ln_error"], "feasible": j["feasible"],
             "claims": j["claims"], "held": j["held"]}
            for (name, kind, v), j in zip(points_at, judged, strict=True)]


#: The values that change sign in a fit's mirror image ``x -> -x``: the ball's position and
#: velocity and both paddles' positions. The model is linear (eqs. 1-9) and its margins,
#: workspace and costs are symmetric about 0, so a fit and its mirror image play mirrored
#: rallies with the same Table II (``tests/test_calibrate.py`` checks it for the fit of every
#: reading kept in the package).
MIRRORED = ("ball.position", "ball.velocity", "left.position", "right.position")


def mirror_values(values: Mapping[str, float]) -> dict[str, float]:
    """A fit's values in its mirror image (:data:`MIRRORED` negated, the others kept)."""
    return {k: -float(v) if k in MIRRORED else float(v) for k, v in values.items()}


def seed_spread(records: Sequence[Mapping[str, Any]]) -> dict[str, dict]:
    """Per parameter over the seeds' fits of one reading (``records``): the values, the
    spread as a fraction of the search range (search coordinates), and the same over the
    fits whose objective is within :data:`PROFILE_RISE` of the best. A fit whose ball starts
    on the other side of 0 than the best fit's is taken as its mirror image
    (:func:`mirror_values`: the same Table II), so that the two mirror images of one
    optimum do not count as seeds that disagree; ``mirrored`` counts those fits."""
    recs = sorted(records, key=lambda r: r["table_ii"]["optimiser_objective"])
    if not recs:
        return {}
    reading = cal.record_reading(recs[0])
    params = cal.rally_parameters(reading, float(recs[0]["settings"]["limit"]))
    best = recs[0]["table_ii"]["optimiser_objective"]

    def values(rec: Mapping[str, Any]) -> dict[str, float]:
        v = {k: q["value"] for k, q in rec["table_ii"]["parameters"].items()}
        side = np.sign(v["ball.position"]) * np.sign(
            recs[0]["table_ii"]["parameters"]["ball.position"]["value"])
        return mirror_values(v) if side < 0 else v

    flipped = sum(values(r) != {k: q["value"] for k, q in r["table_ii"]["parameters"].items()}
                  for r in recs)
    good = [r for r in recs if r["table_ii"]["optimiser_objective"] <= best + PROFILE_RISE]
    out = {}
    for p in params:
        lo, hi = p.bounds
        u_all = [p.coordinate(values(r)[p.name]) for r in recs]
        u_good = [p.coordinate(values(r)[p.name]) for r in good]
        # one fit has no spread: NaN, not 0 (a single seed cannot disagree with itself)
        out[p.name] = {"values": [p.value(u) for u in u_all],
                       "spread": (max(u_all) - min(u_all)) / (hi - lo)
                       if len(u_all) > 1 else math.nan,
                       "spread_good": (max(u_good) - min(u_good)) / (hi - lo)
                       if len(u_good) > 1 else math.nan,
                       "good": len(good), "mirrored": flipped}
    return out


def identifiability(profiles: Mapping[str, Any], spread: Mapping[str, dict],
                    objectives: Mapping[str, Sequence[float]] | None = None) -> list[dict]:
    """The table of which parameters Table II determines (module docstring).

    ``profiles``: :func:`run_profiles` output; ``objectives``: the profile objectives
    recomputed now, by parameter (default: the stored ones); ``spread``: :func:`seed_spread`.
    """
    reading = cal.Reading.from_dict(profiles["reading"])
    params = {p.name: p for p in cal.rally_parameters(reading, float(profiles["limit"]))}
    rows = []
    for name, pts in profiles["profiles"].items():
        p = params[name]
        f = np.array(objectives[name] if objectives else [q["objective"] for q in pts])
        x = np.array([q["coordinate"] for q in pts])
        best_i = int(np.argmin(f))
        fbest = float(f[best_i])
        lo, hi = p.bounds
        at_lo = x[best_i] - lo <= 0.02 * (hi - lo)
        at_hi = hi - x[best_i] <= 0.02 * (hi - lo)
        left = bool(at_lo or (best_i > 0 and f[:best_i].max() > fbest + PROFILE_RISE))
        right = bool(at_hi or (best_i < f.size - 1 and f[best_i + 1:].max() > fbest
                                                       + PROFILE_RISE))
        within = x[f <= fbest + PROFILE_RISE]
        s = spread.get(name, {})
        one_seed = math.isnan(s.get("spread_good", 1.0))
        seeds_agree = s.get("spread_good", 1.0) <= 0.1
        if left and right and one_seed:
            verdict = ("determined by the profile" + (" (at its bound)" if at_lo or at_hi
                                                      else "") + "; one seed, no spread")
        elif left and right and seeds_agree:
            verdict = "determined" + (" (at its bound)" if at_lo or at_hi else "")
        elif left and right:
            verdict = "profile determines it, seeds disagree"
        elif left or right:
            verdict = "one-sided"
        else:
            verdict = "not determined"
        rows.append({"parameter": name, "unit": p.unit, "best": p.value(float(x[best_i])),
                     "range_within_rise": [p.value(float(within.min())),
                                           p.value(float(within.max()))],
                     "seed_spread": s.get("spread", math.nan),
                     "seed_spread_good": s.get("spread_good", math.nan),
                     "verdict": verdict})
    return rows


def write_shipped(root: str | Path | OutputFolder,
                  judged: Sequence[Mapping[str, Any]] | None = None,
                  force: bool = False) -> dict | None:
    """Write ``root/shipped/``: the fit :func:`choose` picks among ``root``'s study, ready to
    be copied into the package (``scenarios/*.toml`` → ``bimanual/rally/scenarios/`` and
    ``studies/data/calibrated/scenarios/``, ``easy.json``, ``hard.json`` →
    ``bimanual/examples/`` and ``studies/data/calibrated/``, ``calibration.json`` →
    ``studies/data/calibrated/``). ``root`` is the study's guarded folder (or its guard);
    the chosen fit's files are read back as untrusted input. Returns the chosen fit's
    judgement, or ``None``."""
    guard = root if isinstance(root, OutputFolder) else OutputFolder(root, "calibrate",
                                                                      force=force)
    runs = _read_json(guard.root / "study.json", "a calibration study's record")["runs"]
    judged = judge_fits(runs) if judged is None else judged
    best = choose(judged)
    if best is None:
        return None
    src = best["folder"]
    note = (f"# Shipped: the fit {best['folder']} of `bimanual calibrate --study`, chosen by "
            "the rule of docs/calibration.md")

    def read(rel: str) -> bytes:
        data = read_record(guard.root / rel, MAX_RECORD_BYTES, cal.CalibrationError,
                           "a fit's file")
        if data is None:
            raise cal.CalibrationError(f"'{guard.root / rel}' is missing")
        return data

    for case in cal.CASES:
        text = read(f"{src}/scenarios/{case}.toml").decode("utf-8", "replace")
        guard.write_text(f"shipped/scenarios/{case}.toml", note + "\n" + text)
    for name in ("easy.json", "hard.json"):
        guard.write_bytes(f"shipped/{name}", read(f"{src}/{name}"))
    rec = _read_json(guard.root / src / "calibration.json", "a fit's calibration record")
    rec["folder"] = best["folder"]
    rec["role"] = best["role"]
    guard.write_text("shipped/calibration.json", cal.record_json(rec))
    return best
