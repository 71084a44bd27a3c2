r"""Calibration of the values the paper does not give to the numbers it publishes.

The paper states neither the shared initial conditions of §V-C nor the base damping, the
coordination margins ``ε_c`` or the hands' dampings of the asymmetry cases, nor the initial
conditions of the Easy and Hard tasks of §V-B (reading note 10, ``docs/reading-notes.md``).
It does publish what they produce: the 14 sums of Table II and ``J_pA`` = 192 (Easy), 39,748
(Hard) and 72,361 (Hard with attention on ``q_p[N]`` only). This module fits the unknowns to
those numbers with :func:`scipy.optimize.differential_evolution`; ``bimanual calibrate`` is
its command line and ``docs/calibration.md`` its documentation.

Two fits
--------
*Table II* (:data:`RALLY_PARAMETERS`, 11 values): the shared initial state (ball position
and velocity, both paddles' positions and velocities, at ``t = 1`` of the first flight), the
base damping ``δ`` of both hands, ``ε_c`` of strong coordination (used by c) and d) too), the
ratio ``ε_c(weak) / ε_c(strong) >= 1`` and the right hand's damping in the two asymmetry
cases, the left hand's being larger by the paper's differences 1 and 3 (Fig. 7 caption: the
right hand is the more agile one). The objective is the mean over the 14 numbers of
``|ln(ours / paper)|``; a rally that fails before collision 12 contributes
:data:`FAIL_ERROR` plus the number of collisions it missed, for both of its numbers.

*§V-B* (:data:`SINGLE_PARAMETERS`, 5 values): the damping shared by the Easy and Hard tasks
and the ball's position and velocity in each (the paddle at rest at 0; Easy's ball moves
towards the paddle, Hard's away from it, as the shipped tasks were chosen). The objective is
the mean of ``|ln(ours / paper)|`` over 192, 39,748 and 72,361.

Readings
--------
A reading is a set of scenario keys (e.g. ``{"reading.estimate": "signed"}``) applied to
every scenario like a sweep override (:data:`READINGS`). A reading whose keys the scenario
schema does not know is refused with one line (:class:`CalibrationError`).

Resuming
--------
Every objective call's candidates and raw results are written atomically to
``DIR/state/eval-NNNNN.npz`` before the optimiser sees them. A rerun with the same settings
replays the optimiser from its seed and answers every candidate it has seen from those files,
so an interrupted run resumes where it stopped and ends with exactly the result of an
uninterrupted one; a larger ``budget`` continues a finished run.
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import math
import os
import textwrap
import time
import tomllib
import warnings
import zipfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import BimanualError
from .._progress import Progress
from .._safeio import (
    IgnoredFilesWarning,
    OutputFolder,
    atomic_write_text,
    file_digest,
    is_temporary,
    read_record,
    short,
)

__all__ = ["PAPER_TABLE_II", "PAPER_SINGLE", "READINGS", "Parameter", "RALLY_PARAMETERS",
           "SINGLE_PARAMETERS", "FAIL_ERROR", "CalibrationError", "hand_chosen_mappings",
           "hand_chosen_scenarios", "rally_mappings", "table_errors", "calibrated_scenarios",
           "calibrated_record", "reading_records", "parameter_sets", "evaluate_rally",
           "evaluate_single", "single_tasks", "resolve_reading", "calibrate",
           "CalibrationRun", "scenario_toml", "table_rows"]

#: Table II of the paper: sums over 12 collisions (attention ``q_p^T q_p``, control ``r u^T u``).
PAPER_TABLE_II: dict[str, tuple[float, float]] = {
    "no-coordination": (5225.0, 878.0), "weak-coordination": (718.0, 39.0),
    "strong-coordination": (515.0, 35.0), "low-asymmetry": (450.0, 14.0),
    "high-asymmetry": (682.0, 39.0), "low-centering": (1191.0, 32.0),
    "high-centering": (1557.0, 43.0)}
#: The seven cases in the paper's order.
CASES = tuple(PAPER_TABLE_II)
#: §V-B: ``J_pA`` of the Easy and Hard tasks and of Hard with attention on ``q_p[N]`` only.
PAPER_SINGLE: dict[str, float] = {"easy": 192.0, "hard": 39748.0, "hard_1d": 72361.0}
#: Collisions summed in Table II.
TABLE_COLLISIONS = 12
#: Error (|ln| units) of each number of a rally that fails before collision 12, plus one per
#: collision it missed (so the optimiser is led towards rallies that last longer).
FAIL_ERROR = 20.0
#: Cap of ``|ln(ours / paper)|`` for a rally that survives (a zero cost is finite too).
MAX_ERROR = 20.0
#: Target of the Table II fit (mean |ln(ours / paper)|) and of the §V-B fit (relative).
TARGET_TABLE = 0.25
TARGET_SINGLE = {"easy": 0.02, "hard": 0.02, "hard_1d": 0.05}

#: Named readings: scenario keys applied to every scenario (``--reading NAME``). The keys of
#: the ``[reading]`` table exist only where the scenario schema has them.
READINGS: dict[str, dict[str, Any]] = {
    "default": {},
    "clamped": {"reading.estimate": "clamped"},
    "constrained": {"reading.estimate": "constrained"},
    "signed": {"reading.estimate": "signed"},
    "hold": {"reading.idle_paddle": "hold"},
    "signed-hold": {"reading.estimate": "signed", "reading.idle_paddle": "hold"},
}


class CalibrationError(BimanualError, ValueError):
    """Bad calibration settings or an output folder holding another calibration (one line)."""


@dataclass(frozen=True)
class Parameter:
    """One fitted value: its name, search bounds and unit.

    ``log`` parameters are searched in ``log10`` (bounds are given as values, not logs).
    """

    name: str
    lower: float
    upper: float
    unit: str
    meaning: str
    log: bool = False

    @property
    def bounds(self) -> tuple[float, float]:
        """Bounds in the search coordinate (``log10`` for a log parameter)."""
        if self.log:
            return (math.log10(self.lower), math.log10(self.upper))
        return (self.lower, self.upper)

    def value(self, u: float) -> float:
        """Parameter value of the search coordinate ``u``."""
        return float(10.0 ** u) if self.log else float(u)


#: Table II fit: the 11 values the paper leaves out (the module docstring).
RALLY_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("ball.position", -3.0, 3.0, "m", "ball height at t = 1 (all cases)"),
    Parameter("ball.velocity", -0.5, 0.5, "m/step", "ball vertical velocity at t = 1"),
    Parameter("left.position", -2.0, 2.0, "m", "left paddle position at t = 1"),
    Parameter("left.velocity", -0.5, 0.5, "m/step", "left paddle velocity at t = 1"),
    Parameter("right.position", -2.0, 2.0, "m", "right paddle position at t = 1"),
    Parameter("right.velocity", -0.5, 0.5, "m/step", "right paddle velocity at t = 1"),
    Parameter("damping", 0.1, 6.0, "1/step", "base damping δ of both hands (a, b, d)", log=True),
    Parameter("margin.strong", 3e-4, 0.3, "m",
              "ε_c of strong coordination, also of asymmetry and centering", log=True),
    Parameter("margin.weak_ratio", 1.0, 300.0, "",
              "ε_c(weak) / ε_c(strong) (weak coordination has the larger margin)", log=True),
    Parameter("low.right_damping", 0.0, 6.0, "1/step",
              "right hand's δ in low asymmetry (left = right + 1)"),
    Parameter("high.right_damping", 0.0, 6.0, "1/step",
              "right hand's δ in high asymmetry (left = right + 3)"),
)
#: The paper's damping differences of the asymmetry cases (Fig. 7 caption).
ASYMMETRY = {"low-asymmetry": ("low.right_damping", 1.0),
             "high-asymmetry": ("high.right_damping", 3.0)}

#: §V-B fit: 5 values (the module docstring).
SINGLE_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("damping", 0.1, 10.0, "1/step", "paddle damping δ of both tasks", log=True),
    Parameter("easy.ball.position", 0.0, 1.0, "m", "Easy: ball height above the paddle"),
    Parameter("easy.ball.velocity", -0.5, 0.0, "m/step", "Easy: towards the paddle"),
    Parameter("hard.ball.position", 0.0, 1.0, "m", "Hard: ball height above the paddle"),
    Parameter("hard.ball.velocity", 0.0, 1.0, "m/step", "Hard: away from the paddle"),
)


# ---------------------------------------------------------------- the scenarios


def _data_dir():
    return resources.files("bimanual.studies.data").joinpath("hand-chosen")


def hand_chosen_texts() -> dict[str, str]:
    """The TOML texts of the hand-chosen scenario set (the values shipped before the
    calibration), by case name in the paper's order."""
    d = _data_dir()
    return {name: d.joinpath(f"{name}.toml").read_text(encoding="utf-8") for name in CASES}


def hand_chosen_mappings() -> dict[str, dict]:
    """The hand-chosen scenarios as parsed TOML mappings: the structure every fit starts
    from (horizon, margin, truncation, attention bound, centering fractions)."""
    return {name: tomllib.loads(text) for name, text in hand_chosen_texts().items()}


def hand_chosen_scenarios() -> list:
    """The hand-chosen scenario set as :class:`~bimanual.rally.RallyConfig`, paper order."""
    from ..rally.scenarios import parse_scenario

    return [parse_scenario(m, f"hand-chosen/{n}.toml") for n, m in
            hand_chosen_mappings().items()]


def calibrated_scenarios() -> list:
    """The calibrated scenario set kept in the package (``bimanual/studies/data/calibrated``,
    written by ``bimanual calibrate``; its ``calibration.json`` says how), paper order."""
    from ..rally.scenarios import parse_scenario

    d = resources.files("bimanual.studies.data").joinpath("calibrated", "scenarios")
    return [parse_scenario(tomllib.loads(d.joinpath(f"{n}.toml").read_text(encoding="utf-8")),
                           f"calibrated/{n}.toml") for n in CASES]


def calibrated_record() -> dict:
    """``calibration.json`` of the calibrated set kept in the package."""
    text = resources.files("bimanual.studies.data").joinpath(
        "calibrated", "calibration.json").read_text(encoding="utf-8")
    return json.loads(text)


def reading_records() -> dict[str, dict]:
    """``calibration.json`` of every reading fitted with the shipped settings, by reading
    name: the shipped fit (``calibrated/calibration.json``) and the other readings'
    (``calibrated/<reading>/calibration.json``), in the order of :data:`READINGS`."""
    root = resources.files("bimanual.studies.data").joinpath("calibrated")
    shipped = calibrated_record()
    found = {shipped["reading"]["name"]: shipped}
    for entry in root.iterdir():
        f = entry.joinpath("calibration.json")
        if entry.is_dir() and f.is_file():
            rec = json.loads(f.read_text(encoding="utf-8"))
            found[rec["reading"]["name"]] = rec
    order = list(READINGS)
    return dict(sorted(found.items(), key=lambda kv: (
        order.index(kv[0]) if kv[0] in order else len(order), kv[0])))


def refresh_table(record: dict) -> dict:
    """``record`` (a ``calibration.json``) with its Table II recomputed by this version of the
    solver from the record's own fitted parameters: the stored ``table``, its
    ``mean_abs_ln_error``, ``met`` and ``resisting`` (the fit itself, its history and its
    optimiser objective are left as the calibration run wrote them). A solver change at its
    tolerance (1e-9 relative per collision) moves twelve-collision totals by ~1e-8; the
    records are refreshed so that ``tests/test_calibrate.py`` can keep asking for 1e-9."""
    from ..rally import simulate_rallies
    from ..rally.scenarios import parse_scenario

    t2 = record["table_ii"]
    values = {k: v["value"] for k, v in t2["parameters"].items()}
    maps = rally_mappings(values, record["reading"]["keys"])
    res = simulate_rallies([parse_scenario(maps[c], c) for c in CASES],
                           collisions=TABLE_COLLISIONS)
    out = json.loads(json.dumps(record))
    from .._version import __version__

    out["table_ii"].update({"refreshed_with": __version__, **_table_ii(res)[1]})
    return out


def _table_ii(res) -> tuple[np.ndarray, dict]:
    """Table II of the rallies ``res`` (one per case of :data:`CASES`, at least
    :data:`TABLE_COLLISIONS` collisions): the totals ``(7, 2)`` (attention, control) and the
    stored fields ``table``, ``mean_abs_ln_error``, ``met`` and ``resisting`` (the four
    largest errors)."""
    tot = [r.totals(TABLE_COLLISIONS) for r in res]
    totals = np.array([[x["attention"], x["control"]] for x in tot])
    rows = table_rows(totals, np.array([r.survived for r in res], dtype=float))
    mean_err = float(np.mean([r["abs_ln_error"] for r in rows]))
    worst = sorted(rows, key=lambda r: -r["abs_ln_error"])
    return totals, {
        "table": rows, "mean_abs_ln_error": mean_err, "met": mean_err <= TARGET_TABLE,
        "resisting": [f"{r['scenario']} {r['quantity']}: ours {r['ours']:.4g} vs paper "
                      f"{r['paper']:g} (|ln| {r['abs_ln_error']:.3g})" for r in worst[:4]]}


def refresh_records(root: str | Path) -> list[Path]:
    """Rewrite every ``calibration.json`` under ``root`` with :func:`refresh_table` (the
    package's ``studies/data/calibrated`` in a source checkout); returns the files."""
    done = []
    for f in sorted(Path(root).rglob("calibration.json")):
        atomic_write_text(f, _json(refresh_table(json.loads(f.read_text(encoding="utf-8")))))
        done.append(f)
    return done


def parameter_sets(shipped: Sequence) -> dict[str, list]:
    """The two parameter sets of Table II: ``{"shipped (<which>)": configs, "<other>":
    configs}``, where the shipped set is recognised as the hand-chosen or the calibrated
    one by its values."""
    hand, calib = hand_chosen_scenarios(), calibrated_scenarios()

    def key(cfgs: Sequence) -> list:
        return [(c.ball_position, c.ball_velocity, c.left, c.right, c.coordination_margin)
                for c in cfgs]

    shipped = list(shipped)
    if key(shipped) == key(calib):
        return {"shipped (calibrated)": shipped, "hand-chosen": hand}
    label = "shipped (hand-chosen)" if key(shipped) == key(hand) else "shipped"
    return {label: shipped, "calibrated": calib}


def hand_chosen_task(name: str) -> dict:
    """The hand-chosen Easy or Hard task (``bimanual track`` JSON object)."""
    text = resources.files("bimanual.studies.data").joinpath(
        "hand-chosen", f"{name}.json").read_text(encoding="utf-8")
    return json.loads(text)


def _set(data: dict, dotted: str, value: Any) -> None:
    *outer, last = dotted.split(".")
    d = data
    for k in outer:
        d = d.setdefault(k, {})
    d[last] = value


def rally_mappings(values: Mapping[str, float], reading: Mapping[str, Any] | None = None,
                   bases: Mapping[str, dict] | None = None) -> dict[str, dict]:
    """The seven scenario mappings for one set of :data:`RALLY_PARAMETERS` values.

    Parameters
    ----------
    values : mapping
        Parameter name -> value (units of :data:`RALLY_PARAMETERS`).
    reading : mapping, optional
        Scenario keys applied to every case (dotted, e.g. ``"reading.estimate"``).
    bases : mapping, optional
        The structure to start from (default :func:`hand_chosen_mappings`).
    """
    bases = hand_chosen_mappings() if bases is None else bases
    out = {}
    strong = values["margin.strong"]
    for name in CASES:
        m = copy.deepcopy(bases[name])
        for key in ("ball.position", "ball.velocity", "left.position", "left.velocity",
                    "right.position", "right.velocity"):
            _set(m, key, float(values[key]))
        if name in ASYMMETRY:
            key, diff = ASYMMETRY[name]
            _set(m, "right.damping", float(values[key]))
            _set(m, "left.damping", float(values[key]) + diff)
        else:
            _set(m, "left.damping", float(values["damping"]))
            _set(m, "right.damping", float(values["damping"]))
        if name == "weak-coordination":
            _set(m, "coordination.margin", float(strong * values["margin.weak_ratio"]))
        elif name != "no-coordination":
            _set(m, "coordination.margin", float(strong))
        for key, v in (reading or {}).items():
            _set(m, key, v)
        out[name] = m
    return out


def _values(params: Sequence[Parameter], u: np.ndarray) -> dict[str, float]:
    return {p.name: p.value(float(x)) for p, x in zip(params, u, strict=True)}


def table_errors(totals: np.ndarray, survived: np.ndarray) -> np.ndarray:
    r"""Per-number errors of Table II.

    Parameters
    ----------
    totals : (..., 7, 2) array
        Attention and control sums over 12 collisions, cases in :data:`CASES` order.
    survived : (..., 7) array
        Successful collisions of each rally (of 12).

    Returns
    -------
    (..., 14) ndarray
        ``min(|ln(ours / paper)|, MAX_ERROR)``, or ``FAIL_ERROR + 12 - survived`` for both
        numbers of a rally that failed before collision 12.
    """
    paper = np.array([PAPER_TABLE_II[n] for n in CASES])
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.abs(np.log(np.maximum(totals, 1e-300) / paper))
    err = np.minimum(np.where(np.isfinite(err), err, MAX_ERROR), MAX_ERROR)
    failed = survived < TABLE_COLLISIONS
    fail = FAIL_ERROR + (TABLE_COLLISIONS - survived)
    err = np.where(failed[..., None], fail[..., None], err)
    return err.reshape(*err.shape[:-2], 2 * len(CASES))


def evaluate_rally(us: np.ndarray, reading: Mapping[str, Any],
                   bases: Mapping[str, dict]) -> tuple[np.ndarray, np.ndarray]:
    """Run the seven rallies of every candidate in one lockstep batch.

    Parameters
    ----------
    us : (P, 11) array
        Candidates in search coordinates of :data:`RALLY_PARAMETERS`.

    Returns
    -------
    totals : (P, 7, 2) ndarray
        Attention and control sums over the collisions the rally completed (of 12).
    survived : (P, 7) ndarray
        Successful collisions per rally.
    """
    from ..rally.scenarios import ScenarioError, parse_scenario
    from ..rally.simulator import simulate_rallies

    configs = []
    for u in np.atleast_2d(us):
        maps = rally_mappings(_values(RALLY_PARAMETERS, u), reading, bases)
        for name in CASES:
            try:
                configs.append(parse_scenario(maps[name], name))
            except ScenarioError as exc:
                raise CalibrationError(f"--reading: {exc}") from None
    res = simulate_rallies(configs, collisions=TABLE_COLLISIONS)
    p = len(res) // len(CASES)
    totals = np.array([[r.totals(TABLE_COLLISIONS)["attention"],
                        r.totals(TABLE_COLLISIONS)["control"]] for r in res]).reshape(p, 7, 2)
    survived = np.array([r.survived for r in res], dtype=float).reshape(p, 7)
    return totals, survived


def single_tasks(values: Mapping[str, float]) -> dict[str, dict]:
    """Easy and Hard as ``bimanual track`` task objects for :data:`SINGLE_PARAMETERS`."""
    out = {}
    for name in ("easy", "hard"):
        task = hand_chosen_task(name)
        task["damping"] = float(values["damping"])
        task["ball"] = {"position": float(values[f"{name}.ball.position"]),
                        "velocity": float(values[f"{name}.ball.velocity"])}
        out[name] = task
    return out


def evaluate_single(us: np.ndarray) -> np.ndarray:
    """``J_pA`` of Easy, Hard and Hard on ``q_p[N]`` only (eq. 10, full horizon) for every
    candidate, in one batched solve each. Returns a ``(P, 3)`` array."""
    from ..attention.batch import TaskArrays, solve_arrays

    us = np.atleast_2d(us)
    vals = [_values(SINGLE_PARAMETERS, u) for u in us]
    base = hand_chosen_task("hard")
    p = len(vals)
    out = np.empty((p, 3))
    for j, (name, dims) in enumerate((("easy", None), ("hard", None), ("hard", 1))):
        ta = TaskArrays(
            horizon=int(base["horizon"]), damping=np.array([v["damping"] for v in vals]),
            control_penalty=np.full(p, float(base["control_penalty"])),
            margin=np.full(p, float(base["margin"])),
            paddle_position=np.full(p, float(base["paddle"]["position"])),
            paddle_velocity=np.full(p, float(base["paddle"]["velocity"])),
            ball_position=np.array([v[f"{name}.ball.position"] for v in vals]),
            ball_velocity=np.array([v[f"{name}.ball.velocity"] for v in vals]),
            attention_dims=dims)
        res = solve_arrays(ta)
        out[:, j] = np.where(res.status == 1, np.nan, res.cost)
    return out


def single_errors(costs: np.ndarray) -> np.ndarray:
    """``|ln(ours / paper)|`` of the three §V-B numbers (``MAX_ERROR`` for a failed solve)."""
    paper = np.array(list(PAPER_SINGLE.values()))
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.abs(np.log(np.maximum(costs, 1e-300) / paper))
    return np.minimum(np.where(np.isfinite(err), err, MAX_ERROR), MAX_ERROR)


# ---------------------------------------------------------------- readings


def resolve_reading(spec: str) -> tuple[str, dict[str, Any]]:
    """A ``--reading`` value: a name of :data:`READINGS` or ``KEY=VALUE[,KEY=VALUE...]``
    (values parsed as TOML scalars, bare words as strings). Returns ``(name, keys)``."""
    if spec in READINGS:
        return spec, dict(READINGS[spec])
    if "=" not in spec:
        raise CalibrationError(f"--reading: unknown reading {short(spec)!r} (known: "
                               f"{', '.join(READINGS)}; or KEY=VALUE,...)")
    keys: dict[str, Any] = {}
    for part in spec.split(","):
        key, sep, raw = part.partition("=")
        key, raw = key.strip(), raw.strip()
        if not sep or not key or not raw:
            raise CalibrationError(f"--reading: {short(part)!r} is not KEY=VALUE")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        keys[key] = value
    name = "-".join(f"{k.split('.')[-1]}-{v}" for k, v in keys.items())
    return name, keys


# ---------------------------------------------------------------- the optimiser


#: Largest state file read back (bytes): a journal entry of 1,000 x 11 candidates is 3 MB.
MAX_STATE_BYTES = 64 << 20


def _load_journal_entry(path: Path, dims: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """``(u, rows)`` of one journal ``.npz`` read as untrusted input: a regular file of at
    most :data:`MAX_STATE_BYTES`, exactly the arrays ``u`` ``(k, dims)`` (finite) and ``rows``
    ``(k, width)``, float64, no pickles; ``ValueError`` otherwise."""
    data = read_record(path, MAX_STATE_BYTES, ValueError, "a calibration state file")
    if data is None:
        raise ValueError("missing")
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            if sorted(zf.namelist()) != ["rows.npy", "u.npy"]:
                raise ValueError("not the arrays u and rows")
            arrays = {}
            for name in ("u", "rows"):
                if zf.getinfo(f"{name}.npy").file_size > MAX_STATE_BYTES:
                    raise ValueError("an array larger than the limit")
                arrays[name] = np.load(io.BytesIO(zf.read(f"{name}.npy")), allow_pickle=False)
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(f"not an .npz file ({type(exc).__name__})") from None
    u, rows = arrays["u"], arrays["rows"]
    if (u.dtype != np.float64 or rows.dtype != np.float64 or u.ndim != 2 or rows.ndim != 2
            or u.shape[1] != dims or rows.shape != (u.shape[0], width)
            or not np.isfinite(u).all()):
        raise ValueError("arrays of the wrong kind or shape")
    return u, rows


class _Journal:
    """The evaluations of one fit, one atomically written ``.npz`` per objective call, in
    the state folder ``state`` (a path relative to ``guard``'s folder). Only the files the
    calibration wrote (named ``<prefix>-NNNNN.npz`` and recorded with their SHA-256 by the
    guard) are read back; any other file is ignored (one warning names them)."""

    def __init__(self, guard: OutputFolder, state: str, prefix: str, dims: int,
                 width: int) -> None:
        self.guard, self.state, self.prefix = guard, state, prefix
        self.dims, self.width = dims, width
        self.cache: dict[bytes, np.ndarray] = {}
        self.calls = 0
        ignored = []
        folder = guard.root / state
        try:
            names = sorted(e.name for e in os.scandir(folder))
        except OSError:
            names = []
        for name in names:
            stem = name.removeprefix(f"{prefix}-").removesuffix(".npz")
            if not (name.startswith(f"{prefix}-") and name.endswith(".npz")):
                continue  # another fit's journal or the settings
            rel = f"{state}/{name}"
            try:
                if not (stem.isascii() and stem.isdigit() and name == self._name(int(stem))):
                    raise ValueError("not a journal name")
                digests = guard.files.get(rel)
                if not digests or file_digest(folder / name) not in digests:
                    raise ValueError("not written by this calibration, or changed since")
                us, rows = _load_journal_entry(folder / name, dims, width)
            except (OSError, ValueError):  # recomputed
                if not is_temporary(name):
                    ignored.append(name)
                continue
            for u, r in zip(us, rows, strict=True):
                self.cache[np.ascontiguousarray(u, dtype=float).tobytes()] = r
            self.calls = max(self.calls, int(stem) + 1)
        if ignored:
            shown = ", ".join(short(n) for n in ignored[:5]) + (", ..." if len(ignored) > 5
                                                                  else "")
            warnings.warn(IgnoredFilesWarning(
                f"{short(str(folder), 200)}: ignored {len(ignored)} file(s) that are not this "
                f"calibration's own journal ({shown}); their evaluations are recomputed"),
                stacklevel=3)
        self.resumed = len(self.cache)

    def _name(self, call: int) -> str:
        return f"{self.prefix}-{call:05d}.npz"

    def lookup(self, us: np.ndarray) -> tuple[np.ndarray, list[int]]:
        rows = np.full((len(us), self.width), np.nan)
        missing = []
        for i, u in enumerate(us):
            r = self.cache.get(np.ascontiguousarray(u, dtype=float).tobytes())
            if r is None:
                missing.append(i)
            else:
                rows[i] = r
        return rows, missing

    def store(self, us: np.ndarray, rows: np.ndarray) -> None:
        folder = self.guard.root / self.state
        while os.path.lexists(folder / self._name(self.calls)):  # a file not read back
            self.calls += 1
        buf = io.BytesIO()
        np.savez(buf, u=np.asarray(us, dtype=float), rows=np.asarray(rows, dtype=float))
        self.guard.write_bytes(f"{self.state}/{self._name(self.calls)}", buf.getvalue())
        self.calls += 1
        for u, r in zip(us, rows, strict=True):
            self.cache[np.ascontiguousarray(u, dtype=float).tobytes()] = r


def _chunks(n: int, size: int) -> Iterator[slice]:
    for s in range(0, n, size):
        yield slice(s, min(s + size, n))


def _rally_rows(us: np.ndarray, reading: Mapping[str, Any],
                bases: Mapping[str, dict]) -> np.ndarray:
    """Raw result rows of candidates: 14 totals then 7 survived counts (Dask task)."""
    totals, survived = evaluate_rally(us, reading, bases)
    return np.concatenate([totals.reshape(len(us), 14), survived], axis=1)


def _single_rows(us: np.ndarray) -> np.ndarray:
    return evaluate_single(us)


#: the fits by name, as the progress reports them
FIT_LABELS = {"table": "Table II fit", "single": "§V-B fit (Easy, Hard)"}


@dataclass
class _Fit:
    """One differential-evolution fit with its journal and progress."""

    name: str
    params: tuple[Parameter, ...]
    rows: Callable[[np.ndarray], np.ndarray]
    objective: Callable[[np.ndarray], np.ndarray]  # rows (P, w) -> (P,)
    width: int

    def run(self, state: tuple[OutputFolder, str], seed: int, generations: int, popsize: int,
            client: Any = None, chunk: int = 32,
            progress: Progress | None = None,
            on_call: Callable[[int], None] | None = None) -> dict:
        from scipy.optimize import differential_evolution

        journal = _Journal(*state, self.name, len(self.params), self.width)
        history: list[dict] = []
        best = [math.inf]
        evaluated = [0]

        def compute(us: np.ndarray) -> np.ndarray:
            if client is None or len(us) <= chunk:
                return self.rows(us)
            futs = [client.submit(self.rows, us[s], pure=False) for s in _chunks(len(us), chunk)]
            return np.concatenate(client.gather(futs), axis=0)

        def func(x: np.ndarray) -> np.ndarray:
            us = np.ascontiguousarray(np.atleast_2d(x.T if x.ndim == 2 else x[None]))
            rows, missing = journal.lookup(us)
            if missing:
                new = compute(us[missing])
                rows[missing] = new
                journal.store(us[missing], new)
            f = self.objective(rows)
            f = np.where(np.isfinite(f), f, 1e6)
            evaluated[0] += len(us)
            best[0] = min(best[0], float(f.min()))
            history.append({"call": len(history), "evaluations": evaluated[0],
                            "best": best[0], "population_mean": float(np.mean(f))})
            if progress is not None:
                progress(len(history), generations + 1,
                         f"{FIT_LABELS[self.name]}: best {best[0]:.4g}")
            if on_call is not None:
                on_call(len(history))
            return f

        res = differential_evolution(
            func, [p.bounds for p in self.params], seed=seed, maxiter=generations,
            popsize=popsize, tol=0.0, atol=0.0, polish=False, init="latinhypercube",
            vectorized=True, updating="deferred", mutation=(0.5, 1.0), recombination=0.7)
        u = np.asarray(res.x, dtype=float)
        return {"u": u, "values": _values(self.params, u), "objective": float(res.fun),
                "history": history, "generations": int(res.nit),
                "evaluations": int(evaluated[0]), "resumed_evaluations": journal.resumed}


def _rally_objective(rows: np.ndarray) -> np.ndarray:
    totals = rows[:, :14].reshape(-1, 7, 2)
    return table_errors(totals, rows[:, 14:]).mean(axis=1)


def _single_objective(rows: np.ndarray) -> np.ndarray:
    return single_errors(rows).mean(axis=1)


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


def _at_bounds(params: Sequence[Parameter], u: np.ndarray, frac: float = 0.01) -> list[str]:
    out = []
    for p, x in zip(params, u, strict=True):
        lo, hi = p.bounds
        if x - lo <= frac * (hi - lo):
            out.append(f"{p.name} at its lower bound {p.lower:g}")
        elif hi - x <= frac * (hi - lo):
            out.append(f"{p.name} at its upper bound {p.upper:g}")
    return out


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
        "low-asymmetry": f"c) Right-handed, low asymmetry: damping difference 1 (left "
                         f"{left['damping']:.4g}, right {right['damping']:.4g})",
        "high-asymmetry": f"c) Right-handed, high asymmetry: damping difference 3 (left "
                          f"{left['damping']:.4g}, right {right['damping']:.4g})",
        "low-centering": f"d) Low centering: aim at {c['centering']:g} of the opposing "
                         "paddle's position",
        "high-centering": f"d) High centering: aim at {c['centering']:g} of the opposing "
                          "paddle's position",
    }[case]
    return f"{text}; calibrated to Table II."


def _share(part: float, total: float) -> float:
    return float(part / total) if total > 0 else 0.0


def _spec_hash(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


def _json(obj: Any) -> str:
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


#: Largest ``state/settings.json`` read back (bytes).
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
        guard.write_text(rel, _json({"hash": digest, "settings": settings}))
    elif not isinstance(old, dict) or old.get("hash") != digest:
        raise CalibrationError(f"--out: '{short(str(guard.root / prefix), 200)}' holds a "
                               "calibration with other settings (seed, reading or population); "
                               "choose another --out folder")


def _planned(prefix: str) -> list[str]:
    """The files one reading writes under ``prefix`` (checked before any work; the journal
    never replaces a file, it takes the next free name)."""
    return [f"{prefix}state/settings.json", f"{prefix}calibration.json", f"{prefix}easy.json", f"{prefix}hard.json",
            *(f"{prefix}scenarios/{case}.toml" for case in CASES)]


def _write_outputs(guard: OutputFolder, prefix: str, reading: tuple[str, dict], seed: int,
                   rally: dict, single: dict, settings: dict) -> dict:
    from ..rally.scenarios import load_scenario
    from ..rally.simulator import simulate_rallies

    name, keys = reading
    maps = rally_mappings(rally["values"], keys, hand_chosen_mappings())
    folder = guard.root / prefix
    sdir = folder / "scenarios"
    v = rally["values"]
    origin = (f"calibrated by `bimanual calibrate` to Table II (reading {name}, seed {seed}, "
              f"{rally['generations']} generations x population {settings['popsize']}; "
              f"objective mean |ln(ours/paper)| = {rally['objective']:.4g}).")
    for case, m in maps.items():
        diff = dict(ASYMMETRY).get(case)
        comments = [
            f"Paper §V-C, Table II case '{case}'. Every fitted number below was {origin}",
            f"Shared initial conditions of all seven cases: ball {v['ball.position']:.6g} m "
            f"moving {v['ball.velocity']:.6g} m/step; left paddle {v['left.position']:.6g} m, "
            f"{v['left.velocity']:.6g} m/step; right paddle {v['right.position']:.6g} m, "
            f"{v['right.velocity']:.6g} m/step; base damping {v['damping']:.6g} /step.",
            f"Coordination margin eps_c: strong (also asymmetry, centering) "
            f"{v['margin.strong']:.6g} m, weak {v['margin.strong'] * v['margin.weak_ratio']:.6g}"
            " m.",
        ]
        if diff is not None:
            comments.append(f"Handedness: right hand {m['right']['damping']:.6g} /step "
                            f"(fitted), left = right + {diff[1]:g} (the paper's difference).")
        comments.append("Not fitted (from the paper): N = 10, eps = 0.03 m, r = 1, the "
                        "4-dimensional truncation, centering fractions 0.73 / 0.55; the "
                        "attention bound 1e4 is the hand-chosen set's.")
        m["description"] = _description(case, m)
        comments = [line for c in comments for line in
                    (textwrap.wrap(c, 94, subsequent_indent="  ") or [""])]
        guard.write_text(f"{prefix}scenarios/{case}.toml", scenario_toml(m, comments))
    # the stored table is what the written files produce (``bimanual rally`` re-runs them)
    configs = [load_scenario(sdir / f"{case}.toml") for case in CASES]
    res = simulate_rallies(configs, collisions=TABLE_COLLISIONS)
    totals, table = _table_ii(res)
    # how the totals are made: the share of collision 1 (the structure the fit works with)
    first = {case: {"attention": _share(r.collisions[0].attention_cost if r.collisions
                                        else 0.0, t[0]),
                    "control": _share(r.collisions[0].control_cost if r.collisions
                                      else 0.0, t[1]),
                    "ended": r.ended}
             for case, r, t in zip(CASES, res, totals, strict=True)}
    tasks = single_tasks(single["values"])
    for tname, task in tasks.items():
        guard.write_text(f"{prefix}{tname}.json", json.dumps(task, indent=2) + "\n")
    from ..attention.problems import solve_tracking
    from .single_collision import _task_from_mapping, one_dimensional_cost

    easy_t, hard_t = (_task_from_mapping(tasks[t]) for t in ("easy", "hard"))
    ours = {"easy": float(solve_tracking(easy_t).cost), "hard": float(solve_tracking(hard_t).cost),
            "hard_1d": one_dimensional_cost(hard_t)}
    single_table = [{"number": k, "ours": ours[k], "paper": PAPER_SINGLE[k],
                     "relative_error": ours[k] / PAPER_SINGLE[k] - 1.0,
                     "target": TARGET_SINGLE[k],
                     "met": abs(ours[k] / PAPER_SINGLE[k] - 1.0) <= TARGET_SINGLE[k]}
                    for k in PAPER_SINGLE]
    result = {
        "reading": {"name": name, "keys": keys},
        "seed": seed,
        "command": (f"bimanual calibrate --out DIR --reading {name} --seed {seed} --budget "
                    f"{settings['generations']} --single-budget "
                    f"{settings['single_generations']} --popsize {settings['popsize']}"),
        "settings": settings,
        "table_ii": {
            "objective": "mean over the 14 numbers of |ln(ours / paper)| (a rally failing "
                         f"before collision 12: {FAIL_ERROR:g} + collisions missed)",
            "parameters": {p.name: {"value": v[p.name], "lower": p.lower, "upper": p.upper,
                                    "unit": p.unit, "meaning": p.meaning,
                                    "log_search": p.log} for p in RALLY_PARAMETERS},
            "derived": {"margin.weak": v["margin.strong"] * v["margin.weak_ratio"],
                        "low-asymmetry.left.damping": v["low.right_damping"] + 1.0,
                        "high-asymmetry.left.damping": v["high.right_damping"] + 3.0},
            "table": table["table"],
            "mean_abs_ln_error": table["mean_abs_ln_error"],
            "optimiser_objective": rally["objective"],
            "target": TARGET_TABLE,
            "met": table["met"],
            "resisting": table["resisting"],
            "at_bounds": _at_bounds(RALLY_PARAMETERS, rally["u"]),
            "collision_1_share": first,
            "generations": rally["generations"], "evaluations": rally["evaluations"],
            "resumed_evaluations": rally["resumed_evaluations"],
            "history": rally["history"],
        },
        "single_collision": {
            "objective": "mean of |ln(ours / paper)| over 192, 39,748 and 72,361",
            "parameters": {p.name: {"value": single["values"][p.name], "lower": p.lower,
                                    "upper": p.upper, "unit": p.unit, "meaning": p.meaning,
                                    "log_search": p.log} for p in SINGLE_PARAMETERS},
            "table": single_table,
            "met": all(r["met"] for r in single_table),
            "at_bounds": _at_bounds(SINGLE_PARAMETERS, single["u"]),
            "generations": single["generations"], "evaluations": single["evaluations"],
            "resumed_evaluations": single["resumed_evaluations"],
            "history": single["history"],
        },
        "files": [f"scenarios/{c}.toml" for c in CASES] + ["easy.json", "hard.json"],
    }
    guard.write_text(f"{prefix}calibration.json", _json(result))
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


def calibrate(out: str | Path, readings: Sequence[str] = ("default",), seed: int = 0,
              generations: int = 60, popsize: int = 12, single_generations: int | None = None,
              scheduler: str | None = None, chunk: int = 32,
              progress: Progress | None = None,
              on_call: Callable[[int], None] | None = None,
              force: bool = False) -> list[CalibrationRun]:
    """Fit the unknowns to Table II and to §V-B for every reading; write the outputs.

    Parameters
    ----------
    out : path
        Output folder. One reading: ``out/calibration.json``, ``out/scenarios/*.toml``,
        ``out/easy.json``, ``out/hard.json`` and ``out/state/``. Several: the same in
        ``out/<reading>/`` and ``out/summary.json`` (the best reading first).
    readings : sequence of str
        Names of :data:`READINGS` or ``KEY=VALUE,...`` (:func:`resolve_reading`).
    seed : int
        Seed of the optimiser (the same seed gives the same fit).
    generations, popsize : int
        Differential-evolution generations and population factor (``popsize * 11``
        candidates per generation, seven rallies of 12 collisions each).
    single_generations : int, optional
        Generations of the §V-B fit (default ``generations``).
    scheduler : str, optional
        A Dask scheduler address: population chunks of ``chunk`` candidates become tasks.
    progress, on_call : callable, optional
        ``progress(call, calls, stage)`` after every objective call (:mod:`bimanual._progress`;
        ``stage`` names the fit of :data:`FIT_LABELS` and its best objective so far, and
        ``call`` starts at 1 for each fit); ``on_call(call)``.
    force : bool
        Replace files in ``out`` that the calibration did not write (its record,
        ``out/.bimanual-calibrate.json``, names every file it wrote with its SHA-256;
        :class:`bimanual._safeio.OutputFolder`).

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
    if not readings:
        readings = ("default",)
    resolved = [resolve_reading(r) for r in readings]
    names = [n for n, _ in resolved]
    if len(set(names)) != len(names):
        raise CalibrationError(f"--reading: a reading is given twice ({', '.join(names)})")
    guard = OutputFolder(out, "calibrate", force=force)
    root = guard.root
    prefixes = [""] if len(resolved) == 1 else [f"{n}/" for n in names]
    guard.check([rel for prefix in prefixes for rel in _planned(prefix)]
                + (["summary.json"] if len(resolved) > 1 else []))
    bases = hand_chosen_mappings()
    for _name, keys in resolved:  # a reading the schema does not know: refused before work
        evaluate_check = rally_mappings(_values(RALLY_PARAMETERS, np.array(
            [np.mean(p.bounds) for p in RALLY_PARAMETERS])), keys, bases)
        from ..rally.scenarios import ScenarioError, parse_scenario

        for case, m in evaluate_check.items():
            try:
                parse_scenario(m, f"{case} with reading {_name}")
            except ScenarioError as exc:
                raise CalibrationError(f"--reading: {exc}") from None
    client = _client(scheduler)
    runs = []
    try:
        for name, keys in resolved:
            prefix = "" if len(resolved) == 1 else f"{name}/"
            folder = root / prefix
            settings = {"reading": keys, "seed": seed, "popsize": popsize,
                        "parameters": [[p.name, p.lower, p.upper, p.log]
                                       for p in RALLY_PARAMETERS],
                        "single_parameters": [[p.name, p.lower, p.upper, p.log]
                                              for p in SINGLE_PARAMETERS],
                        "paper": [PAPER_TABLE_II, PAPER_SINGLE],
                        "bases": _spec_hash(hand_chosen_texts())}
            _prepare(guard, prefix, settings)
            state = (guard, f"{prefix}state")

            def rows(us: np.ndarray, _keys: dict = keys) -> np.ndarray:
                return _rally_rows(us, _keys, bases)

            t0 = time.perf_counter()
            fit = _Fit("table", RALLY_PARAMETERS, rows, _rally_objective, 21)
            rally = fit.run(state, seed, generations, popsize, client, chunk, progress, on_call)
            sfit = _Fit("single", SINGLE_PARAMETERS, _single_rows, _single_objective, 3)
            single = sfit.run(state, seed, single_generations or generations, popsize,
                              client, chunk, progress, on_call)
            settings_out = {**settings, "generations": generations,
                            "single_generations": single_generations or generations,
                            "seconds": time.perf_counter() - t0}
            result = _write_outputs(guard, prefix, (name, keys), seed, rally, single,
                                    settings_out)
            runs.append(CalibrationRun(name, folder, result["table_ii"]["mean_abs_ln_error"],
                                       single["objective"], result))
    finally:
        if client is not None:
            client.close()
    if len(runs) > 1:
        order = sorted(runs, key=lambda r: r.objective)
        guard.write_text("summary.json", _json({
            "best": order[0].reading,
            "readings": [{"reading": r.reading, "folder": r.folder.name,
                          "mean_abs_ln_error": r.objective,
                          "met": r.result["table_ii"]["met"],
                          "single_collision_met": r.result["single_collision"]["met"]}
                         for r in order]}))
    return runs
