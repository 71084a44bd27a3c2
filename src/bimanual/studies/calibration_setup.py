r"""What the calibration fits, and inside which bounds (``docs/calibration.md``).

The constants of the paper that a fit is measured against (Table II, §V-B), the physical
regime's bounds (:func:`rally_parameters`, :func:`single_parameters`; the workspace
``[-L, L]``, paddles at rest, second-order dampings), the readings (:class:`Reading`,
:data:`READINGS`, :func:`resolve_reading`), and how a set of fitted values becomes the seven
scenario mappings (:func:`rally_mappings`) and the Easy and Hard tasks (:func:`single_tasks`).
The package's scenario sets and calibration records are read here too. The fit itself is
:mod:`bimanual.studies.calibrate`.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from typing import Any

import numpy as np

from .._errors import BimanualError
from .._safeio import short

__all__ = ["PAPER_TABLE_II", "PAPER_SINGLE", "CASES", "TABLE_COLLISIONS", "WINDOWS",
           "WORKSPACE", "DAMPING_MIN", "DAMPING_MAX", "HIT_SHARE", "MAX_ERROR", "FAIL_ERROR",
           "INFEASIBLE", "TARGET_TABLE", "TARGET_TABLE_STRICT", "TARGET_SINGLE", "OBJECTIVES",
           "CLAIM_WEIGHT", "EASY_WINDOW", "CalibrationError", "Reading", "READINGS",
           "PADDLE_MARGIN", "Parameter", "ASYMMETRY", "HORIZON", "rally_parameters",
           "single_parameters", "hand_chosen_texts", "hand_chosen_mappings",
           "hand_chosen_scenarios", "calibrated_scenarios", "calibrated_record",
           "study_records", "reading_records", "record_reading", "record_mappings",
           "record_scenarios", "parameter_sets", "hand_chosen_task", "rally_mappings",
           "parameter_values", "single_tasks", "resolve_reading", "BOUND_SHARE",
           "bounds_reached", "bound_notes", "record_bound_notes"]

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
#: Collisions each case must complete inside the workspace: those the paper plots (Fig. 6,
#: "over 40 collisions (12 for a)")).
WINDOWS: dict[str, int] = {c: (12 if c == "no-coordination" else 40) for c in CASES}
#: Default half-width of the workspace ``[-L, L]`` (m): the shipped scenarios' ``[workspace]
#: limit`` and the robustness study's (:data:`bimanual.studies.claims.WORKSPACE_LIMIT`).
WORKSPACE = 1.0
#: Fitted dampings (1/step): at most 1, the paddle's velocity time constant at least one step
#: (a second-order paddle, module docstring); at least 0.01 (searched in log10).
DAMPING_MIN, DAMPING_MAX = 0.01, 1.0
#: Hit 1's share of a Table II number above which the number is flagged as the cost of the
#: first hit; the ``hits`` objective asks hits 2-12 for at least ``1 - HIT_SHARE`` of it.
HIT_SHARE = 0.8
#: Cap of ``|ln(ours / paper)|`` of one number (a zero cost is finite too).
MAX_ERROR = 20.0
#: Error of each number of a rally that failed before collision 12 in a *displayed* table
#: (:func:`table_errors` with ``survived``), plus one per collision it missed.
FAIL_ERROR = 20.0
#: Objective of an infeasible candidate (plus the share of collisions it missed): above every
#: feasible objective, whose numbers are capped at :data:`MAX_ERROR`.
INFEASIBLE = 100.0
#: Targets of the Table II fit (mean |ln(ours / paper)|) and of the §V-B fit (relative).
TARGET_TABLE = 0.25
TARGET_TABLE_STRICT = 0.15
TARGET_SINGLE = 0.02
#: The fit objectives (module docstring).
OBJECTIVES = ("table", "hits", "claims")
#: The ``claims`` objective's price of a §V-C claim not held, in mean |ln| (each claim is
#: worth a factor e^0.1 = 1.105 on every number of Table II); also the rule that chooses the
#: shipped fit (``docs/calibration.md``)
CLAIM_WEIGHT = 0.1
#: Fig. 5 (§V-B): Easy's attention "drops to a steady near-zero value after only two time
#: steps": its last two steps carry at least this share of ``sum(q_p)``, its last step alone
#: at most this share (a window of two steps, not one).
EASY_WINDOW = 0.95


class CalibrationError(BimanualError, ValueError):
    """Bad calibration settings or an output folder holding another calibration (one line)."""


@dataclass(frozen=True)
class Reading:
    """A reading of the paper for a calibration (module docstring, "Readings").

    ``keys``: scenario keys applied to every case (dotted, e.g. ``"reading.estimate"``);
    ``damping``: ``"shared"`` (one base damping for a), b), d)) or ``"per-case"`` (no
    coordination gets its own); ``time_unit``: seconds per step in which the paper's ``r = 1``
    and damping differences are read (1: a step is the unit, as ``A = e^{A'}``; 0.1: the
    physical step of 1.3 m at 1.3 m/s over ``N = 10``).
    """

    name: str = "default"
    keys: Mapping[str, Any] = field(default_factory=dict)
    damping: str = "shared"
    time_unit: float = 1.0

    @property
    def control_penalty(self) -> float:
        """``r`` of every paddle: the paper's ``r = 1`` per time unit squared (to 12
        significant digits, so that a step of 0.1 s gives ``r = 100`` exactly)."""
        return float(f"{1.0 / self.time_unit ** 2:.12g}")

    def difference(self, case: str) -> float:
        """The paper's damping difference left − right of an asymmetry case, per step."""
        return ASYMMETRY[case][1] * self.time_unit

    def to_dict(self) -> dict:
        return {"name": self.name, "keys": dict(self.keys), "damping": self.damping,
                "time_unit": self.time_unit}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Reading:
        return cls(str(d.get("name", "default")), dict(d.get("keys", {})),
                   str(d.get("damping", "shared")), float(d.get("time_unit", 1.0)))


#: The named readings (``--reading NAME``; combine with ``+``).
READINGS: dict[str, Reading] = {
    "default": Reading("default"),
    "per-case": Reading("per-case", damping="per-case"),
    "time-unit": Reading("time-unit", time_unit=0.1),
    "full-horizon": Reading("full-horizon", {"attention_dims": 9}),
    "paddle-margin": Reading("paddle-margin", {"margin": 0.075}),
    "clamped": Reading("clamped", {"reading.estimate": "clamped"}),
    "constrained": Reading("constrained", {"reading.estimate": "constrained"}),
    "signed": Reading("signed", {"reading.estimate": "signed"}),
    "hold": Reading("hold", {"reading.idle_paddle": "hold"}),
    "signed-hold": Reading("signed-hold", {"reading.estimate": "signed",
                                           "reading.idle_paddle": "hold"}),
}
#: The margin ε of the ``paddle-margin`` reading (m): half the 15 cm blade of a table-tennis
#: paddle, a hit at its edge (the paper: "if the margin was set to the exact paddle length,
#: the controller would only hit the ball with the paddle edge").
PADDLE_MARGIN = 0.075


@dataclass(frozen=True)
class Parameter:
    """One fitted value: its name, search bounds and unit.

    ``log`` parameters are searched in ``log10`` (bounds are given as values, not logs).
    ``derived`` says where the bounds come from; ``lower_binds`` / ``upper_binds`` name the
    physical reason a bound cannot be widened (a fit at it is reported as *binding*: the
    physical regime, not the search, stops it), empty where the bound is only the end of
    the search range (a fit at it asks for a wider range; :func:`bound_notes`).
    """

    name: str
    lower: float
    upper: float
    unit: str
    meaning: str
    log: bool = False
    derived: str = ""  # where the bounds come from
    lower_binds: str = ""
    upper_binds: str = ""

    @property
    def bounds(self) -> tuple[float, float]:
        """Bounds in the search coordinate (``log10`` for a log parameter)."""
        if self.log:
            return (math.log10(self.lower), math.log10(self.upper))
        return (self.lower, self.upper)

    def value(self, u: float) -> float:
        """Parameter value of the search coordinate ``u``."""
        return float(10.0 ** u) if self.log else float(u)

    def coordinate(self, value: float) -> float:
        """Search coordinate of ``value`` (the inverse of :meth:`value`)."""
        return math.log10(value) if self.log else float(value)


#: The paper's damping differences of the asymmetry cases (Fig. 7 caption), per time unit.
ASYMMETRY = {"low-asymmetry": ("low.right_damping", 1.0),
             "high-asymmetry": ("high.right_damping", 3.0)}
HORIZON = 10


#: Within this share of a parameter's search range (its search coordinate) a fitted value is
#: at its bound (Deliver: "no fitted parameter within 2 % of its bound").
BOUND_SHARE = 0.02


def bounds_reached(params: Sequence[Parameter], u: Sequence[float],
                   share: float = BOUND_SHARE) -> list[tuple[int, str, str]]:
    """The parameters whose search coordinate ``u`` lies within ``share`` of a bound:
    ``(index, "lower" | "upper", reason)``, the reason being the physical one that the bound
    cannot be widened (``lower_binds`` / ``upper_binds``), empty where the bound is only the
    end of the search range."""
    out = []
    for j, (p, x) in enumerate(zip(params, u, strict=True)):
        lo, hi = p.bounds
        if x - lo <= share * (hi - lo):
            out.append((j, "lower", p.lower_binds))
        elif hi - x <= share * (hi - lo):
            out.append((j, "upper", p.upper_binds))
    return out


def bound_notes(params: Sequence[Parameter], u: Sequence[float],
                share: float = BOUND_SHARE) -> list[str]:
    """:func:`bounds_reached` as one line each: ``binding: <reason>`` where the bound is
    physical, else a search range that a refit should widen."""
    out = []
    for j, side, reason in bounds_reached(params, u, share):
        p = params[j]
        value = p.lower if side == "lower" else p.upper
        why = f"binding: {reason}" if reason else "not binding: the search range ends, widen it"
        out.append(f"{p.name} at its {side} bound {value:g} ({why})")
    return out


def record_bound_notes(record: Mapping[str, Any]) -> dict[str, list[str]]:
    """:func:`bound_notes` of a ``calibration.json`` record's Table II and §V-B fits, from
    its fitted values and the bounds of this version: ``{"table_ii": [...],
    "single_collision": [...]}``."""
    limit = float(record["settings"]["limit"])
    out = {}
    for part, params in (("table_ii", rally_parameters(record_reading(record), limit)),
                         ("single_collision", single_parameters(limit))):
        p = record[part]["parameters"]
        out[part] = bound_notes(params, [q.coordinate(p[q.name]["value"]) for q in params])
    return out


def _damping(name: str, meaning: str) -> Parameter:
    return Parameter(name, DAMPING_MIN, DAMPING_MAX, "1/step", meaning, log=True,
                     derived="second-order paddle: time constant >= one step",
                     upper_binds="a second-order paddle (time constant >= one step)")


def rally_parameters(reading: Reading | None = None, limit: float = WORKSPACE,
                     horizon: int = HORIZON) -> tuple[Parameter, ...]:
    """The Table II fit's parameters in the physical regime of the workspace ``[-L, L]``
    (module docstring): 9 values, 10 with ``damping = "per-case"``."""
    reading = reading or READINGS["default"]
    vmax = 2.0 * limit / (horizon - 1)
    ws = f"inside the workspace [-{limit:g}, {limit:g}] m"
    binds = f"the workspace [-{limit:g}, {limit:g}] m"
    out = [
        Parameter("ball.position", -limit, limit, "m", "ball height at t = 1 (all cases)",
                  derived=ws, lower_binds=binds, upper_binds=binds),
        Parameter("ball.velocity", -vmax, vmax, "m/step", "ball vertical velocity at t = 1",
                  derived=f"first collision point {ws}: |v| <= 2L/(N-1)",
                  lower_binds=f"{binds} (the first collision point)",
                  upper_binds=f"{binds} (the first collision point)"),
        Parameter("left.position", -limit, limit, "m", "left paddle at t = 1 (at rest)",
                  derived=ws, lower_binds=binds, upper_binds=binds),
        Parameter("right.position", -limit, limit, "m", "right paddle at t = 1 (at rest)",
                  derived=ws, lower_binds=binds, upper_binds=binds),
        _damping("damping", "base damping δ of both hands (b, d" + (
            ")" if reading.damping == "per-case" else "; a)")),
        Parameter("margin.strong", 1e-5, 0.3, "m",
                  "ε_c of strong coordination, also of asymmetry and centering", log=True,
                  derived="from far below to ten times the margin ε"),
        Parameter("margin.weak_ratio", 1.0, 300.0, "",
                  "ε_c(weak) / ε_c(strong) (weak coordination has the larger margin)",
                  log=True, derived="weak >= strong",
                  lower_binds="the paper's labels, weak coordination has the larger "
                              "margin: weak >= strong"),
        _damping("low.right_damping", "right hand's δ in low asymmetry (left = right + "
                 f"{reading.difference('low-asymmetry'):g})"),
        _damping("high.right_damping", "right hand's δ in high asymmetry (left = right + "
                 f"{reading.difference('high-asymmetry'):g})"),
    ]
    if reading.damping == "per-case":
        out.append(_damping("none.damping", "no coordination's own δ (both hands)"))
    return tuple(out)


def single_parameters(limit: float = WORKSPACE, horizon: int = HORIZON
                      ) -> tuple[Parameter, ...]:
    """The §V-B fit's 5 parameters: the damping shared by Easy and Hard and each ball's
    height and velocity (the paddle at rest at 0; Easy's ball moves towards it, Hard's away;
    both start and arrive inside the workspace)."""
    vmax = 2.0 * limit / (horizon - 1)
    ws = f"inside the workspace [0, {limit:g}] m above the paddle"
    binds = f"the workspace [0, {limit:g}] m above the paddle"
    first = f"the workspace [-{limit:g}, {limit:g}] m (the first collision point)"
    return (
        _damping("damping", "paddle damping δ of both tasks"),
        Parameter("easy.ball.position", 0.0, limit, "m", "Easy: ball height above the paddle",
                  derived=ws, lower_binds=binds, upper_binds=binds),
        Parameter("easy.ball.velocity", -vmax, 0.0, "m/step", "Easy: towards the paddle",
                  derived="|v| <= 2L/(N-1)", lower_binds=first,
                  upper_binds="Easy's ball moves towards the paddle"),
        Parameter("hard.ball.position", 0.0, limit, "m", "Hard: ball height above the paddle",
                  derived=ws, lower_binds=binds, upper_binds=binds),
        Parameter("hard.ball.velocity", 0.0, vmax, "m/step", "Hard: away from the paddle",
                  derived="|v| <= 2L/(N-1)", lower_binds="Hard's ball moves away from the "
                  "paddle", upper_binds=first),
    )


# ---------------------------------------------------------------- the scenarios


def _data() -> Any:
    return resources.files("bimanual.studies.data")


def hand_chosen_texts() -> dict[str, str]:
    """The TOML texts of the hand-chosen scenario set (the values shipped before the
    calibration), by case name in the paper's order."""
    d = _data().joinpath("hand-chosen")
    return {name: d.joinpath(f"{name}.toml").read_text(encoding="utf-8") for name in CASES}


def hand_chosen_mappings() -> dict[str, dict]:
    """The hand-chosen scenarios as parsed TOML mappings: the structure every fit starts
    from (horizon, margin, truncation, centering fractions)."""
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

    d = _data().joinpath("calibrated", "scenarios")
    return [parse_scenario(tomllib.loads(d.joinpath(f"{n}.toml").read_text(encoding="utf-8")),
                           f"calibrated/{n}.toml") for n in CASES]


def calibrated_record() -> dict:
    """``calibration.json`` of the calibrated set kept in the package (the shipped fit)."""
    text = _data().joinpath("calibrated", "calibration.json").read_text(encoding="utf-8")
    return json.loads(text)


def study_records() -> list[dict]:
    """Every fit of the calibration study kept in the package (``calibrated/study.json``,
    written by ``bimanual calibrate --study``; :mod:`bimanual.studies.calibration_study`):
    one record per run with its settings, parameters and the Table II it stored."""
    f = _data().joinpath("calibrated", "study.json")
    if not f.is_file():
        return []
    return list(json.loads(f.read_text(encoding="utf-8"))["runs"])


def reading_records(limit: float = WORKSPACE) -> dict[str, dict]:
    """The best plain (``table`` objective) fit of every reading at workspace ``limit``
    among the study's runs, by reading name; the shipped fit's reading is its own record."""
    best: dict[str, dict] = {}
    for rec in study_records():
        s = rec["settings"]
        if s["limit"] != limit or s["objective"] != "table":
            continue
        name = rec["reading"]["name"]
        if (name not in best or rec["table_ii"]["optimiser_objective"]
                < best[name]["table_ii"]["optimiser_objective"]):
            best[name] = rec
    shipped = calibrated_record()
    best[shipped["reading"]["name"]] = shipped
    return best


def record_reading(record: Mapping[str, Any]) -> Reading:
    """The :class:`Reading` a ``calibration.json`` record was fitted under."""
    return Reading.from_dict(record["reading"])


def record_mappings(record: Mapping[str, Any]) -> dict[str, dict]:
    """The seven scenario mappings of a ``calibration.json`` record (its fitted values, its
    reading and its workspace)."""
    values = {k: v["value"] for k, v in record["table_ii"]["parameters"].items()}
    return rally_mappings(values, record_reading(record),
                          limit=float(record["settings"]["limit"]))


def record_scenarios(record: Mapping[str, Any]) -> list:
    """The seven :class:`~bimanual.rally.RallyConfig` of a record, paper order."""
    from ..rally.scenarios import parse_scenario

    return [parse_scenario(m, c) for c, m in record_mappings(record).items()]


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
    text = _data().joinpath("hand-chosen", f"{name}.json").read_text(encoding="utf-8")
    return json.loads(text)


def _set(data: dict, dotted: str, value: Any) -> None:
    *outer, last = dotted.split(".")
    d = data
    for k in outer:
        d = d.setdefault(k, {})
    d[last] = value


def rally_mappings(values: Mapping[str, float], reading: Reading | Mapping[str, Any] | None
                   = None, bases: Mapping[str, dict] | None = None,
                   limit: float | None = WORKSPACE) -> dict[str, dict]:
    """The seven scenario mappings for one set of fitted values.

    Parameters
    ----------
    values : mapping
        Parameter name -> value (units of :func:`rally_parameters`). ``none.damping``, when
        present, is no coordination's damping (the ``per-case`` reading); paddle velocities
        are 0 unless given as ``left.velocity`` / ``right.velocity``.
    reading : Reading or mapping, optional
        The reading (a mapping: its scenario keys, the default damping and time unit).
    bases : mapping, optional
        The structure to start from (default :func:`hand_chosen_mappings`).
    limit : float or None
        ``[workspace] limit`` of every case (m); ``None`` for no workspace.
    """
    if not isinstance(reading, Reading):
        reading = Reading("keys", dict(reading or {}))
    bases = hand_chosen_mappings() if bases is None else bases
    out = {}
    strong = values["margin.strong"]
    r = reading.control_penalty
    for name in CASES:
        m = copy.deepcopy(bases[name])
        _set(m, "ball.position", float(values["ball.position"]))
        _set(m, "ball.velocity", float(values["ball.velocity"]))
        for side in ("left", "right"):
            _set(m, f"{side}.position", float(values[f"{side}.position"]))
            _set(m, f"{side}.velocity", float(values.get(f"{side}.velocity", 0.0)))
            _set(m, f"{side}.control_penalty", r)
        if name in ASYMMETRY:
            key, _ = ASYMMETRY[name]
            _set(m, "right.damping", float(values[key]))
            _set(m, "left.damping", float(values[key]) + reading.difference(name))
        else:
            d = values.get("none.damping", values["damping"]) if name == "no-coordination" \
                else values["damping"]
            _set(m, "left.damping", float(d))
            _set(m, "right.damping", float(d))
        if name == "weak-coordination":
            _set(m, "coordination.margin", float(strong * values["margin.weak_ratio"]))
        elif name != "no-coordination":
            _set(m, "coordination.margin", float(strong))
        # the workspace is the reach limit (the paper's "ball is too far away for the
        # paddle"); the hand-chosen set's attention bound is not part of the fit
        m.pop("max_attention", None)
        if limit is not None:
            m["workspace"] = {"limit": float(limit)}
        for key, v in reading.keys.items():
            _set(m, key, v)
        out[name] = m
    return out


def parameter_values(params: Sequence[Parameter], u: np.ndarray) -> dict[str, float]:
    """``{name: value}`` of the search coordinates ``u`` of ``params``."""
    return {p.name: p.value(float(x)) for p, x in zip(params, u, strict=True)}


def single_tasks(values: Mapping[str, float], reading: Reading | None = None) -> dict[str, dict]:
    """Easy and Hard as ``bimanual track`` task objects for :func:`single_parameters`
    values (``r`` and the scenario keys ``margin`` / ``attention_dims`` of the reading)."""
    reading = reading or READINGS["default"]
    out = {}
    for name in ("easy", "hard"):
        task = hand_chosen_task(name)
        task["damping"] = float(values["damping"])
        task["control_penalty"] = reading.control_penalty
        if "margin" in reading.keys:
            task["margin"] = float(reading.keys["margin"])
        task["ball"] = {"position": float(values[f"{name}.ball.position"]),
                        "velocity": float(values[f"{name}.ball.velocity"])}
        out[name] = task
    return out


# ---------------------------------------------------------------- readings


def _parse_keys(spec: str) -> dict[str, Any]:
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
    return keys


def resolve_reading(spec: str) -> Reading:
    """A ``--reading`` value: names of :data:`READINGS` joined by ``+``, or
    ``KEY=VALUE[,KEY=VALUE...]`` (values parsed as TOML scalars, bare words as strings;
    ``damping`` and ``time_unit`` are the reading's own, the others scenario keys)."""
    if "=" not in spec:
        parts = [p.strip() for p in spec.split("+")]
        unknown = [p for p in parts if p not in READINGS]
        if unknown or not parts:
            raise CalibrationError(f"--reading: unknown reading {short(spec)!r} (known: "
                                   f"{', '.join(READINGS)}, joined by '+'; or KEY=VALUE,...)")
        out = READINGS[parts[0]]
        for p in parts[1:]:
            r = READINGS[p]
            out = Reading(out.name, {**out.keys, **r.keys},
                          r.damping if r.damping != "shared" else out.damping,
                          r.time_unit if r.time_unit != 1.0 else out.time_unit)
        return replace(out, name="+".join(parts))
    keys = _parse_keys(spec)
    damping = str(keys.pop("damping", "shared"))
    if damping not in ("shared", "per-case"):
        raise CalibrationError(f"--reading: damping must be 'shared' or 'per-case', got "
                               f"{short(damping)!r}")
    unit = keys.pop("time_unit", 1.0)
    if isinstance(unit, bool) or not isinstance(unit, (int, float)) or not 0 < unit <= 10:
        raise CalibrationError(f"--reading: time_unit must be a number in (0, 10] (seconds "
                               f"per step), got {short(unit)!r}")
    name = "-".join(f"{k.split('.')[-1]}-{v}" for k, v in keys.items())
    if damping != "shared":
        name = "-".join(filter(None, [name, "per-case"]))
    if unit != 1.0:
        name = "-".join(filter(None, [name, f"unit-{unit:g}"]))
    return Reading(name or "default", keys, damping, float(unit))
