r"""Parameter sweeps over rally scenarios (paper §V-C, extended): a grid -> a table of results.

A *sweep file* (TOML, ``docs/sweeps.md``) names a base scenario (or several, or an inline
one), a Cartesian ``[grid]`` of overrides by dotted scenario key and a ``[random]`` block of
uniform draws. Every point is the base scenario's mapping with the overrides applied,
re-validated by :func:`bimanual.rally.scenarios.parse_scenario`, so an invalid point is reported
with its key. The derived key ``asymmetry`` sets

.. math::

    \delta_L = \bar\delta + a/2, \qquad \delta_R = \bar\delta - a/2,
    \qquad \bar\delta = (\delta_L^{base} + \delta_R^{base}) / 2,

the damping difference of the asymmetry cases of §V-C around the base's mean damping.

A sweep whose base is a juggling scenario (a ``[juggling]`` table, docs/juggling.md) or that
sweeps a ``juggling.*`` key runs juggling rallies
(:func:`bimanual.rally.juggling.simulate_jugglings`): ``juggling.balls`` ``K``,
``juggling.offsets`` (a list per value; it sets ``K``), the derived ``juggling.spacing`` ``s``
(offsets ``0, s, …, (K - 1) s``) and ``juggling.capacity``; sweeping ``K`` without offsets
launches the balls ``N // K`` steps apart (:func:`bimanual.rally.juggling.spread_offsets`).
Its table has the same columns plus ``balls`` and per-ball lists, which :func:`ball_results`
turns into one row per ball with a ``ball`` column.

:func:`run_sweep` runs the points in chunks on Dask (``dask.distributed``), or in this
process when the sweep is too small for a cluster to win (:data:`IN_PROCESS_MAX_POINTS`): each
chunk is simulated with :func:`bimanual.rally.simulator.simulate_rallies` (the batched solver)
into a small table. Tables are written as they arrive, one Parquet file per chunk written atomically,
so an interrupted sweep loses nothing and a rerun computes only the missing chunks; a hash of
the spec in ``sweep.json`` refuses to resume with a different spec. :func:`load_results`
concatenates the parts into a :class:`pandas.DataFrame`.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import math
import os
import time
import tomllib
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .._codes import MAX_COLLISIONS
from .._errors import BimanualError, CompileWarning, did_you_mean
from .._safeio import (
    IgnoredFilesWarning,
    OutputError,
    OutputFolder,
    file_digest,
    given,
    is_temporary,
    printable,
    probe_path,
    read_limited,
    read_record,
    short,
)
from .._schema import file_words
from .._tables import short_repr, summary_html
from ..rally.simulator import RallyConfig, RallyResult, simulate_rallies
from ..results import NotConvergedWarning

if TYPE_CHECKING:
    from ..rally.juggling import JugglingConfig, JugglingResult

__all__ = ["SweepError", "SweepSpec", "SweepRun", "SWEEP_KEYS", "RESULT_COLUMNS",
           "MAX_SWEEP_POINTS", "SCHEDULER_TIMEOUT", "IN_PROCESS_MAX_POINTS",
           "IN_PROCESS_BATCH_POINTS", "DEFAULT_WORKERS", "max_workers", "check_scheduler",
           "load_sweep", "parse_sweep", "sweep_names", "run_sweep", "load_results",
           "check_packages", "SWEEP_PACKAGES", "JUGGLING_KEYS", "BALL_COLUMNS", "ball_results",
           "summarize"]

#: Scenario keys a sweep may override (dotted paths of the scenario schema), plus the
#: derived ``asymmetry`` axis.
SWEEP_KEYS = (
    "collisions", "horizon", "margin", "attention_dims", "max_attention",
    "coordination.enabled", "coordination.margin", "coordination.centering",
    "left.damping", "left.control_penalty", "left.position", "left.velocity",
    "right.damping", "right.control_penalty", "right.position", "right.velocity",
    "ball.position", "ball.velocity", "ball.toward",
    "reading.estimate", "reading.idle_paddle", "workspace.limit",
    "coupling.strength", "coupling.idle",
    "asymmetry",
    "juggling.balls", "juggling.offsets", "juggling.spacing", "juggling.capacity",
)
#: The keys of :data:`SWEEP_KEYS` that make a sweep a juggling sweep (module docstring).
JUGGLING_KEYS = ("juggling.balls", "juggling.offsets", "juggling.spacing", "juggling.capacity")

#: Result columns after ``point``, ``chunk``, ``scenario`` and the swept keys.
RESULT_COLUMNS = ("ended", "survived", "attention_total", "control_total", "attention_12",
                  "control_12", "drift")

#: Result columns of a juggling sweep after :data:`RESULT_COLUMNS`: the number of balls and,
#: per ball (lists, ball 0 first), its hits made and the attention and control cost of its
#: collisions; :func:`ball_results` gives one row per ball.
BALL_COLUMNS = ("balls", "ball_hits", "ball_attention", "ball_control")

#: Collisions summed in ``attention_12`` / ``control_12`` (Table II of the paper).
TABLE_II_COLLISIONS = 12
#: Collisions averaged for the final drift ``mean Δx_p``.
DRIFT_COLLISIONS = 10

_FORMAT = 1  # bump when the part-file layout or hashed content changes

#: Largest sweep (points over every base scenario); a larger one is refused (exit 2).
MAX_SWEEP_POINTS = 100_000_000
#: Sweeps up to this many points are validated point by point before anything runs; larger
#: ones check every axis value and range end against each base up front, and every chunk
#: when it is computed (an invalid point then stops the run, finished chunks are kept).
FULL_VALIDATION_POINTS = 20_000
#: Seconds allowed to connect to a ``--scheduler`` and get its handshake reply.
SCHEDULER_TIMEOUT = 10.0
#: Workers of the default local cluster unless ``workers`` is given.
DEFAULT_WORKERS = 2


def max_workers() -> int:
    """The most workers a local cluster may start: the CPUs this process may use, at least
    :data:`DEFAULT_WORKERS`. Each worker is a single-threaded process running the compiled
    solver, so a second worker on one CPU only shares it (and costs a process and its
    memory); ``--workers 100000`` would start 100,000 processes."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return max(DEFAULT_WORKERS, cpus)
#: seconds a sweep waits for its client to close (after an interrupt or at the end)
CLOSE_TIMEOUT = 10
#: Sweeps with at most this many points left to compute run in the calling process when
#: no scheduler is given (:func:`run_sweep`): below it a local cluster cannot win. The
#: compiled solver already runs a batch on all ``P`` cores (numba threads), all but the
#: serial share ``s`` of a rally's one-thread cost ``c1``; ``P`` workers save ``c1 s (1 -
#: 1/P)`` per rally after their start-up ``S`` (processes started, each importing bimanual
#: and loading the compiled solver), so a cluster wins above ``n* = S P / ((P - 1) c1 s)``
#: rallies: with the measured ``s`` = 0.13 and ``S`` = 2,000 ``c1`` (both on 2 cores), about
#: 30,000 on 2 cores and 15,000 on many; this size lies between (``benchmarks/sweep_rate.py
#: --cluster``, ``benchmarks/README.md``).
IN_PROCESS_MAX_POINTS = 20_000
#: Largest lockstep batch of an in-process sweep (points; whole chunks): large enough that a
#: batch runs at the rate of :func:`~bimanual.rally.simulator.simulate_rallies` on the whole
#: sweep (a 256-point chunk alone runs ~1.4 times slower per rally), small enough to bound
#: the memory of its results.
IN_PROCESS_BATCH_POINTS = 4096
#: Largest sweep file read (bytes).
MAX_SWEEP_FILE_BYTES = 1 << 20


class SweepError(BimanualError, ValueError):
    """A sweep file is invalid or an output directory belongs to another sweep (one line)."""


# ---------------------------------------------------------------- file schema


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class _Range(_Strict):
    # strict, as every number of the scenario schema: a string or a boolean is not a number
    low: Annotated[float, Field(allow_inf_nan=False)]
    high: Annotated[float, Field(allow_inf_nan=False)]

    @field_validator("high")
    @classmethod
    def _ordered(cls, v: float, info):  # noqa: ANN001
        low = info.data.get("low")
        if low is not None and v < low:
            raise ValueError(f"must be >= low ({low})")
        return v


class _Random(_Strict):
    samples: Annotated[int, Field(ge=1, le=10_000_000)]
    seed: Annotated[int, Field(ge=0)] = 0
    ranges: dict[str, _Range] = Field(default_factory=dict)


class _SweepFile(_Strict):
    name: str | None = None
    description: str = ""
    base: str | dict[str, Any] | None = None
    scenarios: Annotated[list[str], Field(min_length=1)] | None = None
    collisions: Annotated[int, Field(ge=1, le=MAX_COLLISIONS)] | None = None
    chunk_size: Annotated[int, Field(ge=1, le=1_000_000)] = 256
    grid: dict[str, Annotated[list[Any], Field(min_length=1)]] = Field(default_factory=dict)
    random: _Random | None = None


class _DuplicateKey(Exception):
    """One dotted key given twice, e.g. ``"left.damping"`` quoted and ``left.damping``."""


def _flatten(table: Mapping[str, Any], leaf: Callable[[Any], bool], prefix: str = "") -> dict:
    """``{"left": {"damping": x}}`` -> ``{"left.damping": x}`` (TOML dotted keys unquoted);
    :class:`_DuplicateKey` when the quoted and the unquoted form name the same key."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        items = (_flatten(v, leaf, f"{key}.") if isinstance(v, Mapping) and not leaf(v)
                 else {key: v})
        for name, value in items.items():
            if name in out:
                raise _DuplicateKey(name)
            out[name] = value
    return out


def _is_range(v: Mapping) -> bool:
    return bool({"low", "high"} & set(v))


#: how pydantic tags the member of a union in an error's location (``base.str``)
_UNION_TAGS = ("str", "int", "float", "bool", "dict", "list", "none")


def _key(loc: Sequence[Any]) -> str:
    """The dotted key of an error's location, as the file writes it."""
    parts = [str(p) for p in loc if p != "ranges"]
    return ".".join(p for p in parts if "[" not in p and p not in _UNION_TAGS)


def _describe(err: ValidationError, source: str) -> str:
    """The first problem of a sweep file in the words of the file formats: an unknown key
    (with the closest allowed one), every missing key at once, or what the value must be."""
    errors = err.errors()
    for e in errors:
        if e["type"] == "extra_forbidden":
            loc = e["loc"]
            allowed: Sequence[str] = ()
            if len(loc) == 1:
                allowed = list(_SweepFile.model_fields)
            elif loc[0] == "random" and len(loc) == 4:  # a range's own keys
                allowed = list(_Range.model_fields)
            key = short(_key(loc))
            return f"{source}: key '{key}': unknown key{did_you_mean(str(loc[-1]), allowed)}"
    missing = [short(_key(e["loc"])) for e in errors if e["type"] == "missing"]
    if missing:
        many = len(missing) > 1
        return (f"{source}: key{'s' if many else ''} {', '.join(map(repr, missing))}: "
                f"required key{'s are' if many else ' is'} missing")
    e = errors[0]
    key = short(_key(e["loc"]))
    if key == "base":
        return (f"{source}: key 'base': must be a scenario name, the path of a scenario file "
                f"or an inline [base] table, got {short(e.get('input'))}")
    return f"{source}: key '{key}': {file_words(e)}"


# ---------------------------------------------------------------- spec


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: base scenario mappings, grid axes, random ranges.

    ``bases`` are ``(scenario name, scenario mapping)`` pairs; ``grid`` are ``(key, values)``
    pairs in file order; ``random`` are ``(key, low, high)`` triples drawn ``samples`` times
    from ``np.random.default_rng(seed)``. Build variants with :func:`dataclasses.replace`
    (e.g. fewer ``samples``) and re-validate with :meth:`validated`.
    """

    name: str
    source: str
    bases: tuple[tuple[str, dict], ...]
    grid: tuple[tuple[str, tuple], ...] = ()
    random: tuple[tuple[str, float, float], ...] = ()
    samples: int = 1
    seed: int = 0
    collisions: int | None = None
    chunk_size: int = 256
    description: str = ""
    _configs: tuple = field(default=(), repr=False, compare=False)

    # ------------------------------------------------------------ derived

    @property
    def axes(self) -> tuple[str, ...]:
        """Swept keys (result columns), grid keys first."""
        return tuple(k for k, _ in self.grid) + tuple(k for k, _, _ in self.random)

    @property
    def scenario_names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.bases)

    @property
    def juggling(self) -> bool:
        """Its points are juggling rallies (a base with a ``[juggling]`` table or a
        ``juggling.*`` axis)."""
        return (any("juggling" in d for _, d in self.bases)
                or any(k in JUGGLING_KEYS for k in self.axes))

    @property
    def n_points(self) -> int:
        n_grid = math.prod(len(v) for _, v in self.grid)
        return len(self.bases) * n_grid * (self.samples if self.random else 1)

    @property
    def n_chunks(self) -> int:
        return -(-self.n_points // self.chunk_size)

    @property
    def spec_hash(self) -> str:
        """SHA-256 of everything that determines the results and their chunking."""
        content = {
            "format": _FORMAT, "bases": [[n, d] for n, d in self.bases],
            "grid": [[k, list(v)] for k, v in self.grid],
            "random": [list(r) for r in self.random],
            "samples": self.samples if self.random else None, "seed": self.seed,
            "collisions": self.collisions, "chunk_size": self.chunk_size,
        }
        text = json.dumps(content, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def random_rows(self, start: int, stop: int) -> np.ndarray:
        """Rows ``start:stop`` of :meth:`random_values` without drawing the others.

        Row ``i`` uses draws ``i k .. i k + k - 1`` of ``PCG64(seed)`` (``k`` random keys,
        one 64-bit draw per double), so the generator is advanced past the earlier rows.
        """
        k = len(self.random)
        if not k:
            return np.zeros((max(stop - start, 0), 0))
        bitgen = np.random.PCG64(self.seed)
        if start:
            bitgen.advance(start * k)
        u = np.random.Generator(bitgen).random((stop - start, k))
        low = np.array([r[1] for r in self.random])
        high = np.array([r[2] for r in self.random])
        return low + (high - low) * u

    def random_values(self) -> np.ndarray:
        """``(samples, len(random))`` uniform draws; row ``i`` does not depend on ``samples``."""
        if not self.random:
            return np.zeros((1, 0))
        return self.random_rows(0, self.samples)

    @property
    def _n_random(self) -> int:
        return self.samples if self.random else 1

    @property
    def _n_grid(self) -> int:
        return math.prod(len(v) for _, v in self.grid)

    def _grid_combo(self, g: int) -> tuple:
        """Values of grid combination ``g`` (last key fastest), by mixed-radix digits."""
        vals = []
        for _, values in reversed(self.grid):
            g, r = divmod(g, len(values))
            vals.append(values[r])
        return tuple(reversed(vals))

    def iter_points(self, start: int = 0, stop: int | None = None) -> Iterator[dict[str, Any]]:
        """Points ``start .. stop - 1`` generated lazily (bounded memory), in id order.

        Each point is a mapping: ``point``, ``scenario`` and the swept values. Order:
        scenario, then the grid (last key fastest), then the random samples.
        """
        stop = self.n_points if stop is None else min(stop, self.n_points)
        gkeys = [k for k, _ in self.grid]
        rkeys = [k for k, _, _ in self.random]
        n_r, n_g = self._n_random, self._n_grid
        i = max(start, 0)
        while i < stop:
            rest, s0 = divmod(i, n_r)
            b, g = divmod(rest, n_g)
            s1 = min(n_r, s0 + stop - i)  # a run of samples of one (scenario, grid) pair
            rows = self.random_rows(s0, s1) if self.random else np.zeros((s1 - s0, 0))
            name = self.bases[b][0]
            combo = self._grid_combo(g)
            for row in rows.tolist():
                pt = {"point": i, "scenario": name}
                pt.update(zip(gkeys, combo, strict=True))
                pt.update(zip(rkeys, row, strict=True))
                yield pt
                i += 1

    def points(self) -> list[dict[str, Any]]:
        """Every point as a list (small sweeps; :meth:`iter_points` streams), in id order."""
        return list(self.iter_points())

    def chunk_points(self, chunk: int) -> list[dict[str, Any]]:
        """The points of chunk ``chunk`` (ids ``chunk * chunk_size`` onwards)."""
        cs = self.chunk_size
        return list(self.iter_points(chunk * cs, (chunk + 1) * cs))

    def chunk_configs(self, chunk: int
                      ) -> tuple[list[dict[str, Any]], list[RallyConfig | JugglingConfig]]:
        """The points of one chunk and their validated configs; raises :class:`SweepError`."""
        pts = self.chunk_points(chunk)
        if self._configs:
            cs = self.chunk_size
            return pts, list(self._configs[chunk * cs:(chunk + 1) * cs])
        return pts, [self._config(pt) for pt in pts]

    def _config(self, pt: Mapping[str, Any]) -> RallyConfig | JugglingConfig:
        from ..rally.juggling import parse_juggling
        from ..rally.scenarios import ScenarioError, parse_scenario

        parse = parse_juggling if self.juggling else parse_scenario
        try:
            return parse(self.point_mapping(pt), _point_source(self, pt))
        except ScenarioError as exc:
            raise SweepError(str(exc)) from None

    def point_mapping(self, point: Mapping[str, Any]) -> dict:
        """The scenario mapping of one point (base with the overrides applied)."""
        base = dict(self.bases)[point["scenario"]]
        data = copy.deepcopy(base)
        if self.collisions is not None:
            data["collisions"] = self.collisions
        if self.juggling:  # a rally base juggles one ball (_juggling_point)
            data.setdefault("juggling", {"balls": 1})
        for key in self.axes:
            value = point[key]
            if key == "asymmetry":
                # δ_L = δ̄ + a/2, δ_R = δ̄ - a/2 around the base's mean damping
                d0 = 0.5 * (_damping(base, "left") + _damping(base, "right"))
                _set(data, "left.damping", d0 + value / 2)
                _set(data, "right.damping", d0 - value / 2)
            elif key not in ("juggling.spacing", "juggling.offsets"):
                _set(data, key, value)
        if self.juggling:
            _juggling_point(data, point, self.axes)
        return data

    def configs(self) -> list[RallyConfig | JugglingConfig]:
        """Every point as a validated :class:`RallyConfig` (a
        :class:`~bimanual.rally.juggling.JugglingConfig` in a juggling sweep), in id order
        (small sweeps).

        Raises
        ------
        SweepError
            One line naming the point, its swept values and the bad key.
        """
        if self._configs:
            return list(self._configs)
        return [self._config(pt) for pt in self.iter_points()]

    def _probe_points(self) -> Iterator[dict[str, Any]]:
        """Points checking every axis value / range end once per base (huge sweeps)."""
        first = {k: v[0] for k, v in self.grid}
        ends = [{k: lo for k, lo, _ in self.random}, {k: hi for k, _, hi in self.random}]
        for name, _ in self.bases:
            for rnd in ends:
                yield {"point": "check", "scenario": name, **first, **rnd}
                for key, values in self.grid:
                    for v in values:
                        yield {"point": "check", "scenario": name, **first, key: v, **rnd}

    def validated(self) -> SweepSpec:
        """A copy whose points are validated (and cached); raises :class:`SweepError`.

        Up to :data:`FULL_VALIDATION_POINTS` points every point is checked. Above, every
        grid value and both ends of every random range are checked against each base,
        plus the first and last chunk; the other points are checked when their chunk is
        computed.
        """
        spec = replace(self, _configs=())
        if spec.n_points > MAX_SWEEP_POINTS:
            raise SweepError(f"{spec.source}: the sweep has {spec.n_points:,} points, more than "
                             f"the limit of {MAX_SWEEP_POINTS:,} (scenarios x grid x samples); "
                             "split it into several sweeps")
        if spec.n_points <= FULL_VALIDATION_POINTS:
            return replace(spec, _configs=tuple(spec.configs()))
        for pt in spec._probe_points():
            spec._config(pt)
        for chunk in (0, spec.n_chunks - 1):
            spec.chunk_configs(chunk)
        return spec


def _point_source(spec: SweepSpec, pt: Mapping[str, Any]) -> str:
    vals = ", ".join(f"{k}={given(pt[k])}" for k in ("scenario", *spec.axes))
    if pt["point"] == "check":  # a probe of a huge sweep (SweepSpec.validated)
        return f"{spec.source}: the point ({vals})"
    return f"{spec.source}: point {pt['point']} ({vals})"


def _damping(data: Mapping, side: str) -> float:
    return float(data.get(side, {}).get("damping", 1.0))


def _set(data: dict, dotted: str, value: Any) -> None:
    *outer, last = dotted.split(".")
    d = data
    for k in outer:
        d = d.setdefault(k, {})
    d[last] = value


def _juggling_point(data: dict, point: Mapping[str, Any], axes: Sequence[str]) -> None:
    """The ``[juggling]`` table of a point (module docstring): one ball without one;
    ``juggling.offsets`` sets the offsets and ``K``; ``juggling.spacing`` ``s`` the offsets
    ``0, s, …``; a swept ``K`` without either launches the balls ``N // K`` apart."""
    from ..config import RALLY
    from ..rally.juggling import spread_offsets

    table = data["juggling"]
    if not isinstance(table, dict):  # (parse_juggling names it)
        return
    if "juggling.offsets" in axes:
        offsets = point["juggling.offsets"]
        table["offsets"] = offsets
        if isinstance(offsets, list):
            table["balls"] = len(offsets)
    elif "juggling.spacing" in axes:  # (an integer >= 1: _check_juggling_axes)
        k = table.get("balls")
        if isinstance(k, int):
            table["offsets"] = [j * point["juggling.spacing"] for j in range(k)]
    elif "juggling.balls" in axes:
        k, n = table.get("balls"), data.get("horizon", RALLY.by_key("horizon").in_files)
        if isinstance(k, int) and isinstance(n, int) and k >= 1 and n >= 1:
            table["offsets"] = list(spread_offsets(k, n))


def _check_juggling_axes(source: str, keys: Sequence[str], grid: Sequence[tuple[str, tuple]],
                         random_keys: Sequence[str], bases: Sequence[tuple[str, dict]]) -> None:
    """The juggling axes of a sweep file that cannot be points: one :class:`SweepError`."""
    for key in ("juggling.offsets", "juggling.balls", "juggling.spacing"):
        if key in random_keys:
            raise SweepError(f"{source}: key 'random.{key}': an integer or a list per point, "
                             "not a uniform draw: give it as a [grid] axis")
    for key, values in grid:
        if key == "juggling.spacing":
            for v in values:
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise SweepError(f"{source}: key 'grid.juggling.spacing': values must be "
                                     f"integers >= 1 (steps between launches), got "
                                     f"{short(repr(v))}")
        if key == "juggling.offsets":
            for v in values:
                if not (isinstance(v, list) and v and all(
                        isinstance(o, int) and not isinstance(o, bool) for o in v)):
                    raise SweepError(f"{source}: key 'grid.juggling.offsets': values must be "
                                     f"lists of integers (one offset per ball), got "
                                     f"{short(repr(v))}")
    if "juggling.offsets" in keys:
        for other in ("juggling.balls", "juggling.spacing"):
            if other in keys:
                raise SweepError(f"{source}: key 'grid.{other}': cannot be swept together "
                                 "with 'juggling.offsets' (which sets the balls and their "
                                 "offsets)")
    if any(k in keys for k in ("juggling.balls", "juggling.offsets", "juggling.spacing")):
        for name, data in bases:
            table = data.get("juggling")
            per_ball = [k for k in ("positions", "velocities", "towards")
                        if isinstance(table, dict) and k in table]
            if per_ball:
                raise SweepError(f"{source}: key 'juggling.{per_ball[0]}' of the base "
                                 f"{short(name)!r}: one value per ball, so the number of "
                                 "balls or their offsets cannot be swept on it")


def _check_scalar(key: str, value: Any, source: str) -> Any:
    if isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float) and math.isfinite(value):
        return value
    raise SweepError(f"{source}: key '{key}': values must be finite numbers, booleans or "
                     f"strings, got {short(value)}")


# ---------------------------------------------------------------- loading


def _sweep_dir():
    return resources.files("bimanual.sweeps.files")


def sweep_names() -> list[str]:
    """Names of the shipped sweep files."""
    return sorted(p.name[:-5] for p in _sweep_dir().iterdir() if p.name.endswith(".toml"))


def _base_mapping(ref: str, base_dir: Path, source: str, where: str) -> tuple[str, dict]:
    """Raw mapping of a shipped scenario name or a scenario file (relative to the sweep)."""
    from ..rally.juggling import is_juggling, juggling_names, load_juggling
    from ..rally.scenarios import ScenarioError, load_scenario, scenario_names

    if ref in scenario_names():
        text = (resources.files("bimanual.rally.scenarios") / f"{ref}.toml").read_text()
        src = f"{ref}.toml"
    elif ref in juggling_names():
        text = (resources.files("bimanual.rally.juggling_scenarios") / f"{ref}.toml"
                ).read_text()
        src = f"{ref}.toml"
    else:
        path = Path(ref) if Path(ref).is_absolute() else base_dir / ref
        probe_path(path, SweepError, f"{source}: key '{where}': ")
        if not path.is_file():
            raise SweepError(f"{source}: key '{where}': unknown scenario '{short(ref)}'"
                             f"{did_you_mean(ref, scenario_names() + juggling_names())} "
                             f"(shipped: {', '.join(scenario_names() + juggling_names())}; or "
                             "a path to a .toml file)")
        try:  # full validation with the scenario's own messages
            (load_juggling if is_juggling(str(path)) else load_scenario)(str(path))
        except ScenarioError as exc:
            raise SweepError(f"{source}: key '{where}': {exc}") from None
        text = read_limited(path, MAX_SWEEP_FILE_BYTES, SweepError,
                            "a scenario file (MAX_SWEEP_FILE_BYTES)")
        src = str(path)
    data = _toml(text, src)
    return str(data.get("name", src)), data


def parse_sweep(data: Mapping[str, Any], source: str = "sweep",
                base_dir: str | Path = ".") -> SweepSpec:
    """Validate a sweep mapping (the parsed TOML) and build a :class:`SweepSpec`.

    Every point is validated too (:meth:`SweepSpec.validated`).

    Raises
    ------
    SweepError
        One line ``<source>: key '<dotted key>': <problem>``.
    """
    from ..rally.juggling import parse_juggling
    from ..rally.scenarios import ScenarioError, parse_scenario

    def flat(table: str, values: Mapping[str, Any], leaf: Callable[[Any], bool]) -> dict:
        try:
            return _flatten(values, leaf)
        except _DuplicateKey as exc:
            raise SweepError(f"{source}: key '{short(str(exc))}': given twice (as a quoted "
                             f"and an unquoted dotted key) in [{table}]") from None

    raw = dict(data)
    if isinstance(raw.get("grid"), Mapping):
        raw["grid"] = flat("grid", raw["grid"], lambda v: False)
    if isinstance(raw.get("random"), Mapping):
        rnd = dict(raw["random"])
        fixed = {k: rnd.pop(k) for k in ("samples", "seed") if k in rnd}
        raw["random"] = {**fixed, "ranges": flat("random", rnd, _is_range)}
    try:
        model = _SweepFile.model_validate(raw)
    except ValidationError as exc:
        raise SweepError(_describe(exc, source)) from None

    base_dir = Path(base_dir)
    if (model.base is None) == (model.scenarios is None):
        raise SweepError(f"{source}: key 'base': give exactly one of 'base' (a scenario name, "
                         "path or inline table) and 'scenarios' (a list)")
    bases: list[tuple[str, dict]] = []
    if isinstance(model.base, dict):
        inline = {"name": model.name or "base", **model.base}
        try:
            (parse_juggling if "juggling" in inline else parse_scenario)(
                inline, f"{source} [base]")
        except ScenarioError as exc:
            raise SweepError(str(exc).replace(f"{source} [base]: key '",
                                              f"{source}: key 'base.")) from None
        bases.append((inline["name"], inline))
    elif isinstance(model.base, str):
        bases.append(_base_mapping(model.base, base_dir, source, "base"))
    else:
        for i, ref in enumerate(model.scenarios or []):
            bases.append(_base_mapping(ref, base_dir, source, f"scenarios.{i}"))
    names = [n for n, _ in bases]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SweepError(f"{source}: key 'scenarios': scenario {dup[0]!r} given twice")

    grid: list[tuple[str, tuple]] = []
    for key, values in model.grid.items():
        if key not in SWEEP_KEYS:
            raise SweepError(f"{source}: key 'grid.{short(key)}': unknown scenario key"
                             f"{did_you_mean(key, SWEEP_KEYS)} (allowed: {', '.join(SWEEP_KEYS)})")
        if key != "juggling.offsets":  # (a list per value: _check_juggling_axes)
            values = tuple(_check_scalar(f"grid.{key}", v, source) for v in values)
        else:
            values = tuple(values)
        if key == "asymmetry":  # a derived key, not checked by the scenario schema
            for v in values:
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise SweepError(f"{source}: key 'grid.asymmetry': values must be finite "
                                     f"numbers (1/step), got {short(repr(v))}")
        grid.append((key, values))
    rand: list[tuple[str, float, float]] = []
    if model.random is not None:
        for key, rng in model.random.ranges.items():
            if key not in SWEEP_KEYS:
                raise SweepError(f"{source}: key 'random.{short(key)}': unknown scenario key"
                                 f"{did_you_mean(key, SWEEP_KEYS)} (allowed: "
                                 f"{', '.join(SWEEP_KEYS)})")
            if key in model.grid:
                raise SweepError(f"{source}: key 'random.{key}': already a grid axis")
            rand.append((key, float(rng.low), float(rng.high)))
    keys = [k for k, _ in grid] + [k for k, _, _ in rand]
    if "asymmetry" in keys:
        for k in ("left.damping", "right.damping"):
            if k in keys:
                where = "grid" if k in model.grid else "random"
                raise SweepError(f"{source}: key '{where}.{k}': cannot be swept together with "
                                 "'asymmetry' (which sets both dampings)")
    _check_juggling_axes(source, keys, grid, [k for k, _, _ in rand], bases)
    if model.random is not None and not rand:
        raise SweepError(f"{source}: key 'random': give at least one range, e.g. "
                         "\"ball.position\" = {low = -0.5, high = 0.5}")

    spec = SweepSpec(
        name=model.name or Path(source).stem, source=source, bases=tuple(bases),
        grid=tuple(grid), random=tuple(rand),
        samples=model.random.samples if model.random else 1,
        seed=model.random.seed if model.random else 0,
        collisions=model.collisions, chunk_size=model.chunk_size,
        description=model.description)
    return spec.validated()


def _toml(text: str, source: str) -> dict:
    """Parse TOML text; every failure (syntax, nesting too deep) is a one-line SweepError."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{source}: not valid TOML ({short(str(exc), 200)})") from None
    except RecursionError:
        raise SweepError(f"{source}: not valid TOML (nested too deeply)") from None
    except ValueError:  # an integer beyond sys.get_int_max_str_digits()
        raise SweepError(f"{source}: not valid TOML (an integer has too many digits)") from None


def load_sweep(name_or_path: str | Path, **overrides: Any) -> SweepSpec:
    """Load a shipped sweep by name (:func:`sweep_names`) or a sweep TOML file by path.

    ``overrides`` (``samples``, ``collisions``, ``chunk_size``, ``seed``) replace the file's
    values before the points are validated, e.g. ``load_sweep("survival", samples=20)``.
    """
    ref = str(name_or_path)
    if ref in sweep_names():
        text, source, base_dir = (_sweep_dir() / f"{ref}.toml").read_text(), f"{ref}.toml", "."
    else:
        path = Path(ref)
        probe_path(ref, SweepError)
        if not ref or not path.exists():
            raise SweepError(f"{short(ref, 200)}: no such sweep file"
                             f"{did_you_mean(ref, sweep_names())} (shipped: "
                             f"{', '.join(sweep_names())})")
        text = read_limited(path, MAX_SWEEP_FILE_BYTES, SweepError,
                            "a sweep file (MAX_SWEEP_FILE_BYTES)")
        source, base_dir = short(ref, 200), path.parent
    data = _toml(text, source)
    for key, value in overrides.items():
        if value is None:
            continue
        if key in ("samples", "seed"):
            if not isinstance(data.get("random"), dict):
                raise SweepError(f"{source}: key 'random.{key}': the sweep has no [random] "
                                 "table to override")
            data["random"] = {**data["random"], key: value}
        elif key in ("collisions", "chunk_size"):
            data[key] = value
        else:
            raise TypeError(f"load_sweep() got an unexpected override {key!r}")
    return parse_sweep(data, source, base_dir)


# ---------------------------------------------------------------- one chunk (runs on a worker)


def _row(res: RallyResult | JugglingResult) -> dict[str, Any]:
    """A point's result columns (:data:`RESULT_COLUMNS`; a juggling rally's also
    :data:`BALL_COLUMNS`, from its records as a rally's from its collisions)."""
    if isinstance(res, RallyResult):
        all_ = res.totals()
        first = res.totals(TABLE_II_COLLISIONS)
        moves = np.array([c.paddle_movement for c in res.collisions[-DRIFT_COLLISIONS:]],
                         float)
        extra: dict[str, Any] = {}
    else:
        from ..rally.juggling import NOT_MADE

        recs = res.collisions
        all_ = {k: float(sum(r[f"{k}_cost"] for r in recs)) for k in ("attention", "control")}
        first = {k: float(sum(r[f"{k}_cost"] for r in recs[:TABLE_II_COLLISIONS]))
                 for k in ("attention", "control")}
        moves = np.array([r["paddle_movement"] for r in recs[-DRIFT_COLLISIONS:]], float)
        k = res.config.balls
        extra = {"balls": k,
                 "ball_hits": [sum(1 for r in recs if r["ball"] == j
                                   and r["status"] not in NOT_MADE) for j in range(k)],
                 "ball_attention": [float(sum(r["attention_cost"] for r in recs
                                              if r["ball"] == j)) for j in range(k)],
                 "ball_control": [float(sum(r["control_cost"] for r in recs
                                            if r["ball"] == j)) for j in range(k)]}
    moves = moves[np.isfinite(moves)]
    return {"ended": res.ended, "survived": int(res.survived),
            "attention_total": all_["attention"], "control_total": all_["control"],
            "attention_12": first["attention"], "control_12": first["control"],
            "drift": float(moves.mean()) if moves.size else math.nan, **extra}


def _axis_value(value: Any) -> Any:
    """A swept value as its table stores it: the offsets (a list) as written, ``[0, 3]``."""
    return json.dumps(value) if isinstance(value, list) else value


def _table(chunk: int, points: Sequence[Mapping[str, Any]],
           results: Sequence[RallyResult | JugglingResult]):
    """One chunk's table: a row per point, its swept values and its rally's outcome."""
    import pandas as pd

    rows = [{"point": p["point"], "chunk": chunk,
             **{k: _axis_value(v) for k, v in p.items() if k != "point"}, **_row(r)}
            for p, r in zip(points, results, strict=True)]
    return pd.DataFrame(rows)


def _simulate(configs: Sequence[RallyConfig | JugglingConfig], progress: Callable | None = None
              ) -> list[RallyResult | JugglingResult]:
    """The rallies of a batch in lockstep: :func:`simulate_rallies`, or
    :func:`~bimanual.rally.juggling.simulate_jugglings` for juggling points."""
    with warnings.catch_warnings():  # the table holds each rally's outcome
        warnings.simplefilter("ignore", NotConvergedWarning)
        if configs and not isinstance(configs[0], RallyConfig):
            from ..rally.juggling import simulate_jugglings

            out: list = simulate_jugglings(configs)
            if progress is not None:
                progress(1, 1, "rallies")
            return out
        return list(simulate_rallies(configs, progress=progress))


def _run_chunk(spec: SweepSpec, chunk: int):
    """On a Dask worker: build, validate and simulate one chunk in lockstep (batched
    solver); its table. A compile is announced by the client (:func:`_load_solver`)."""
    points, configs = spec.chunk_configs(chunk)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CompileWarning)
        return _table(chunk, points, _simulate(configs))


def _worker_compiled() -> bool:
    """On a Dask worker: whether every compiled entry point of the solver is built or in
    numba's on-disk cache there (imports numba; compiles nothing)."""
    from ..attention.solver import compiled_ready

    return compiled_ready()


def _warm_worker() -> float:
    """On a Dask worker, before its first chunk: load the compiled solver from numba's cache
    (or compile it) once for the worker's process; the seconds it took."""
    from ..attention.solver import compile_now

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CompileWarning)
        return compile_now()


def _load_solver(client: Any) -> None:
    """Load the compiled solver on every worker of ``client`` before the first chunk, once
    per worker, all at once. When a worker has to compile it, the client announces it
    (:func:`bimanual.attention.solver.announce_compile`, once per process) and one worker
    compiles first, so that workers sharing its disk cache (a local cluster) load its build
    instead of compiling it again each."""
    from ..attention.solver import announce_compile

    def on_each(fn: Callable, addresses: Sequence[str]) -> list:
        futures = [client.submit(fn, workers=[a], allow_other_workers=False, pure=False)
                   for a in addresses]
        return client.gather(futures)

    workers = sorted(client.scheduler_info().get("workers", {}))
    if not workers:  # none yet (a scheduler without workers): each loads on its first chunk
        return
    ready = on_each(_worker_compiled, workers)
    cold = [a for a, ok in zip(workers, ready, strict=True) if not ok]
    if cold:
        announce_compile()
        on_each(_warm_worker, cold[:1])
    on_each(_warm_worker, workers)


def _batches(spec: SweepSpec, todo: Sequence[int]) -> Iterator[list[int]]:
    """``todo`` in runs of chunks of at most :data:`IN_PROCESS_BATCH_POINTS` points (at
    least one chunk), each simulated as one lockstep batch in this process."""
    run: list[int] = []
    size = 0
    for i in todo:
        rows = _chunk_rows(spec, i)
        if run and size + rows > IN_PROCESS_BATCH_POINTS:
            yield run
            run, size = [], 0
        run.append(i)
        size += rows
    if run:
        yield run


# ---------------------------------------------------------------- running


@dataclass(frozen=True)
class SweepRun:
    """What :func:`run_sweep` did: chunks computed now vs. found on disk, wall time (s)."""

    out_dir: Path
    spec_hash: str
    n_points: int
    n_chunks: int
    computed: tuple[int, ...]
    skipped: tuple[int, ...]
    seconds: float

    def _items(self) -> list[tuple[str, object]]:
        return [("points", self.n_points), ("chunks", self.n_chunks),
                ("computed", len(self.computed)), ("resumed", len(self.skipped)),
                ("seconds", round(self.seconds, 3)), ("spec_hash", self.spec_hash[:12])]

    def __repr__(self) -> str:
        return short_repr("SweepRun", str(self.out_dir), self._items())

    def _repr_html_(self) -> str:
        return summary_html("SweepRun", self._items(), title=f"results in {self.out_dir}")

    def to_frame(self):
        """The sweep's results table, :func:`load_results` of ``out_dir`` (one row per
        point; needs pandas)."""
        from .._tables import require_pandas

        require_pandas("SweepRun.to_frame")
        return load_results(self.out_dir)


_MANIFEST = "manifest.jsonl"
_META = "sweep.json"
#: Largest ``sweep.json`` read back (bytes; it is a few hundred).
MAX_META_BYTES = 1 << 20
#: Bytes allowed per chunk when ``manifest.jsonl`` is read back (an entry is about 120; the
#: manifest is rewritten with one entry per part at every resume).
MANIFEST_BYTES_PER_CHUNK = 1024
_SHA256 = r"^[0-9a-f]{64}$"


class _Meta(_Strict):
    """``sweep.json``: what the folder holds (read back as untrusted input)."""

    format: int
    name: str
    source: str
    spec_hash: Annotated[str, Field(pattern=_SHA256)]
    points: Annotated[int, Field(ge=0)]
    chunks: Annotated[int, Field(ge=0)]
    chunk_size: Annotated[int, Field(ge=1)]
    axes: list[str]
    scenarios: list[str]


class _Entry(_Strict):
    """One line of ``manifest.jsonl``: a part's rows, size and SHA-256."""

    chunk: Annotated[int, Field(ge=0)]
    rows: Annotated[int, Field(ge=0)]
    bytes: Annotated[int, Field(ge=0)]
    sha256: Annotated[str, Field(pattern=_SHA256)]

    def line(self) -> bytes:
        return (json.dumps(self.model_dump()) + "\n").encode()


def output_folder(out_dir: str | Path, force: bool = False) -> OutputFolder:
    """The guard of a sweep's output folder (:class:`bimanual._safeio.OutputFolder`):
    ``sweep.json``, ``manifest.jsonl`` and ``summary.png`` are recorded in
    ``.bimanual-sweep.json``; the parts in ``parts/`` are recorded in ``manifest.jsonl``.

    Raises
    ------
    OutputError
        The folder cannot be one (a file, not writable, a system folder, ...).
    """
    return OutputFolder(out_dir, "sweep", force=force, managed=("parts/",))


def _part_rel(chunk: int) -> str:
    return f"parts/chunk-{chunk:05d}.parquet"


def _part(out_dir: Path, chunk: int) -> Path:
    return out_dir / _part_rel(chunk)


def _first_error(exc: ValidationError) -> str:
    e = exc.errors()[0]
    where = ".".join(str(x) for x in e["loc"])
    return short(f"{where}: {e['msg']}" if where else e["msg"], 120)


def _read_meta(out: Path) -> _Meta | None:
    """``sweep.json`` validated (``None`` when there is none); :class:`SweepError` when it is
    not a regular file of at most :data:`MAX_META_BYTES` or not a sweep's metadata."""
    path = out / _META
    data = read_record(path, MAX_META_BYTES, SweepError, "a sweep's metadata (sweep.json)")
    if data is None:
        return None
    try:
        return _Meta.model_validate_json(data)
    except ValidationError as exc:
        raise SweepError(f"{short(str(path), 200)}: not the metadata of a sweep "
                         f"({_first_error(exc)}); use another --out directory or delete this "
                         "one") from None


def _read_manifest(out: Path, chunks: int) -> dict[int, _Entry]:
    """``chunk -> entry`` of ``manifest.jsonl`` for chunks ``0 .. chunks - 1`` (later lines
    win). A line that is not an entry (torn by a kill, edited, ``{"chunk": 1e400}``) is
    skipped: its part is then checked by its content. :class:`SweepError` when the file is
    not a regular file or larger than :data:`MANIFEST_BYTES_PER_CHUNK` per chunk."""
    limit = (1 << 20) + MANIFEST_BYTES_PER_CHUNK * chunks
    data = read_record(out / _MANIFEST, limit, SweepError,
                       "a sweep's manifest (manifest.jsonl, MANIFEST_BYTES_PER_CHUNK)")
    entries: dict[int, _Entry] = {}
    for line in (data or b"").split(b"\n"):
        if not line.strip():
            continue
        try:
            e = _Entry.model_validate_json(line)
        except ValidationError:
            continue
        if e.chunk < chunks:
            entries[e.chunk] = e
    return entries


def _scan_parts(out: Path, chunks: int) -> tuple[dict[int, Path], list[str]]:
    """The parts of ``out/parts`` by chunk (exactly the names ``chunk-NNNNN.parquet`` of
    chunks ``0 .. chunks - 1``) and the names of every other file there (ignored)."""
    folder = out / "parts"
    try:
        entries = sorted(os.scandir(folder), key=lambda e: e.name)
    except (FileNotFoundError, NotADirectoryError):
        return {}, []
    except OSError as exc:
        raise SweepError(f"{short(str(folder), 200)}: cannot list the parts "
                         f"({exc.strerror})") from None
    found: dict[int, Path] = {}
    other: list[str] = []
    for e in entries:
        if is_temporary(e.name):
            continue  # a writer's temporary file (a stale one is removed by the guard)
        stem = e.name.removeprefix("chunk-").removesuffix(".parquet")
        if (stem.isascii() and stem.isdigit() and int(stem) < chunks
                and e.name == f"chunk-{int(stem):05d}.parquet"):
            found[int(stem)] = Path(e.path)
        else:
            other.append(e.name)
    return found, other


def _ignored_warning(out: Path, names: list[str]) -> None:
    shown = ", ".join(short(n, 60) for n in names[:5]) + (", ..." if len(names) > 5 else "")
    warnings.warn(IgnoredFilesWarning(
        f"{short(str(out / 'parts'), 200)}: ignored {len(names)} file(s) that are not parts "
        f"of this sweep ({shown})"), stacklevel=3)


def _expected_columns(axes: Sequence[str], juggling: bool = False) -> list[str]:
    return ["point", "chunk", "scenario", *axes, *RESULT_COLUMNS,
            *(BALL_COLUMNS if juggling else ())]


def _holds_chunk(table, chunk: int, chunk_size: int, rows: int) -> bool:
    """A part's table holds exactly the points of ``chunk`` (ids and chunk column)."""
    start = chunk * chunk_size
    point = table.column("point").to_numpy(zero_copy_only=False)
    ids = table.column("chunk").to_numpy(zero_copy_only=False)
    return (len(point) == rows and bool(np.array_equal(point, np.arange(start, start + rows)))
            and bool((ids == chunk).all()))


def _part_ok(path: Path, entry: _Entry | None, chunk: int, spec: SweepSpec) -> bool:
    """A part is kept when it matches its manifest entry (rows, size, SHA-256), or -- when
    it has none (a crash between the part and its entry, or a lost manifest) -- when it is
    a Parquet table with this sweep's columns holding exactly this chunk's points."""
    rows = _chunk_rows(spec, chunk)
    try:
        if entry is not None:
            return (entry.rows == rows and entry.bytes == path.lstat().st_size
                    and entry.sha256 == file_digest(path))
        import pyarrow.parquet as pq

        file_digest(path)  # a regular file (never a link or a FIFO)
        meta = pq.read_metadata(path)
        if meta.num_rows != rows or sorted(meta.schema.names) != sorted(
                _expected_columns(spec.axes, spec.juggling)):
            return False
        return _holds_chunk(pq.read_table(path, columns=["point", "chunk"]), chunk,
                            spec.chunk_size, rows)
    except Exception:  # unreadable, truncated, empty, not a file: recompute  # noqa: BLE001
        return False


def _chunk_rows(spec: SweepSpec, chunk: int) -> int:
    return min(spec.chunk_size, spec.n_points - chunk * spec.chunk_size)


def _verify_parts(spec: SweepSpec, folder: OutputFolder) -> tuple[list[int], list[_Entry]]:
    """``(done, entries)``: the chunks whose parts are kept and their manifest entries (one
    per part, new ones for parts that had none); bad parts (truncated, empty, altered, of
    another chunk) are removed, files that are not parts are left alone."""
    out = folder.root
    manifest = _read_manifest(out, spec.n_chunks)
    found, _ = _scan_parts(out, spec.n_chunks)
    done, entries = [], []
    for i, path in sorted(found.items()):
        entry = manifest.get(i)
        if _part_ok(path, entry, i, spec):
            done.append(i)
            entries.append(entry or _Entry(chunk=i, rows=_chunk_rows(spec, i),
                                           bytes=path.lstat().st_size,
                                           sha256=file_digest(path)))
        else:
            folder.remove(_part_rel(i))
    return done, entries


def _check_out(spec: SweepSpec, folder: OutputFolder) -> _Meta | None:
    """Check (without creating anything) that the guarded folder can hold this spec's
    results; its ``sweep.json`` (validated) when it holds them already."""
    out = folder.root
    try:
        folder.check([_META, _MANIFEST, _part_rel(0)])
    except OutputError as exc:
        raise SweepError(str(exc)) from None
    meta = _read_meta(out)
    if meta is not None:
        if meta.spec_hash != spec.spec_hash or meta.format != _FORMAT:
            raise SweepError(
                f"{short(str(out), 200)}: holds results of a different sweep (spec hash "
                f"{meta.spec_hash[:12]} != {spec.spec_hash[:12]} of {spec.source}); use "
                "another --out directory or delete this one")
    elif _scan_parts(out, spec.n_chunks)[0] or _scan_parts(out, spec.n_chunks)[1]:
        raise SweepError(f"{short(str(out), 200)}: has parts/ but no sweep.json; refusing to "
                         "resume")
    return meta


def _prepare(spec: SweepSpec, folder: OutputFolder, entries: Sequence[_Entry]) -> None:
    """Write ``sweep.json`` and the manifest of the parts kept (one entry each)."""
    meta = _Meta(format=_FORMAT, name=spec.name, source=spec.source,
                 spec_hash=spec.spec_hash, points=spec.n_points, chunks=spec.n_chunks,
                 chunk_size=spec.chunk_size, axes=list(spec.axes),
                 scenarios=list(spec.scenario_names))
    try:
        folder.write_text(_META, json.dumps(meta.model_dump(), indent=2) + "\n")
        folder.write_bytes(_MANIFEST, b"".join(e.line() for e in entries))
    except OutputError as exc:
        raise SweepError(str(exc)) from None


def _write_part(folder: OutputFolder, chunk: int, table) -> None:
    """Write one chunk's table atomically (temporary name, :func:`os.replace`), then record
    its row count, size and SHA-256 in ``manifest.jsonl`` (appended, one line per part)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    with folder.writing(_part_rel(chunk)) as tmp:
        pq.write_table(pa.Table.from_pandas(table, preserve_index=False), tmp)
        entry = _Entry(chunk=chunk, rows=len(table), bytes=tmp.stat().st_size,
                       sha256=file_digest(tmp))
    with folder.open_append(_MANIFEST) as fh:
        fh.seek(0, os.SEEK_END)
        lead = b""
        if fh.tell():  # a manifest cut mid-line (a kill while appending): start a new line
            fh.seek(-1, os.SEEK_END)
            lead = b"" if fh.read(1) == b"\n" else b"\n"
        fh.write(lead + entry.line())
        fh.flush()
        os.fsync(fh.fileno())


def _scheduler_error(address: str, why: str) -> SweepError:
    return SweepError(f"--scheduler: cannot connect to {short(address)}: {why}")


def check_scheduler(address: str, timeout: float | None = None) -> None:
    """Check that ``address`` is a Dask scheduler answering within ``timeout`` seconds
    (default :data:`SCHEDULER_TIMEOUT`).

    Connects, sends an ``identity`` request and waits for a scheduler's reply, the whole
    exchange under one deadline (a server that accepts connections but never answers, or
    answers garbage, fails here instead of hanging :class:`distributed.Client`).

    Raises
    ------
    SweepError
        One line: a malformed address, an unknown scheme, a refused or timed-out
        connection, or a reply that is not a scheduler's.
    """
    import asyncio

    from distributed.comm import connect
    from distributed.comm.addressing import parse_address, parse_host_port

    timeout = SCHEDULER_TIMEOUT if timeout is None else float(timeout)
    if not isinstance(address, str) or not address.strip():
        raise _scheduler_error(str(address), "give an address such as tcp://host:8786")
    try:
        scheme, loc = parse_address(address)
        if scheme in ("tcp", "tls", "ws", "wss"):
            parse_host_port(loc)
        from distributed.comm.registry import get_backend

        get_backend(scheme)
    except (ValueError, TypeError) as exc:
        raise _scheduler_error(address, f"{short(str(exc), 120)} (expected e.g. "
                               "tcp://host:8786)") from None

    if scheme in ("tcp", "tls"):
        # a refused port is known at once (distributed retries it until the timeout and
        # then says "Timed out")
        import socket

        host, port = parse_host_port(loc)
        try:
            socket.create_connection((host, port), timeout=timeout).close()
        except TimeoutError:
            raise _scheduler_error(address, f"no reply within {timeout:g} s") from None
        except OSError as exc:
            raise _scheduler_error(address, exc.strerror or short(str(exc), 120)
                                   or type(exc).__name__) from None

    async def probe() -> Any:
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    try:
        reply = asyncio.run(asyncio.wait_for(probe(), timeout))
    except TimeoutError:
        raise _scheduler_error(address, f"no reply within {timeout:g} s") from None
    except Exception as exc:  # refused, reset, garbage framing (MemoryError, ValueError)  # noqa: BLE001
        if isinstance(exc, OSError):
            why = exc.strerror or short(str(exc), 120) or type(exc).__name__
        else:
            why = (f"the reply is not a Dask scheduler's ({type(exc).__name__}: "
                   f"{short(str(exc), 80)})")
        raise _scheduler_error(address, why) from None
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        raise _scheduler_error(address, "the server is not a Dask scheduler")


@contextlib.contextmanager
def _workers_ignore_sigint() -> Iterator[None]:
    """Start local workers with SIGINT ignored (inherited): Ctrl-C in a terminal reaches
    every process of the group, and only this one should react (one line, exit 130)."""
    import signal

    # the workers log errors only (no cancellation chatter on stderr when interrupted)
    env_key = "DASK_LOGGING__DISTRIBUTED"
    env_old = os.environ.get(env_key)
    os.environ[env_key] = "error"
    try:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        changed = True
    except ValueError:  # not the main thread: leave signals alone
        old, changed = None, False
    try:
        yield
    finally:
        if changed:  # a handler installed outside Python reads back as None: use Python's
            signal.signal(signal.SIGINT, signal.default_int_handler if old is None else old)
        if env_old is None:
            os.environ.pop(env_key, None)
        else:
            os.environ[env_key] = env_old


def _silence_dask() -> None:
    """Mute Dask's shutdown chatter (an interrupted sweep prints one line only)."""
    import logging

    for name in ("distributed", "tornado", "asyncio", "bokeh"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
    warnings.simplefilter("ignore")


#: what a sweep imports: its parts are Parquet (pyarrow) written from tables (pandas); on Dask
#: it needs ``distributed`` (all three are the ``sweep`` extra)
SWEEP_PACKAGES = ("pandas", "pyarrow")


def check_packages(cluster: bool) -> None:
    """Raise :class:`ImportError` naming every package of the ``sweep`` extra a sweep (on a
    cluster: ``cluster``) needs and cannot import, before any work is done.

    Raises
    ------
    ImportError
        ``a sweep needs the packages 'pandas', 'pyarrow' (not installed): pip install
        'bimanual[sweep]'``.
    """
    import importlib.util

    need = (*SWEEP_PACKAGES, *(("distributed",) if cluster else ()))
    missing = [m for m in need if importlib.util.find_spec(m) is None]
    if missing:
        many = "s" if len(missing) > 1 else ""
        raise ImportError(f"a sweep needs the package{many} "
                          f"{', '.join(repr(m) for m in missing)} (not installed): "
                          "pip install 'bimanual[sweep]'")


def run_sweep(spec: SweepSpec | str | Path, out_dir: str | Path,
              scheduler: Any = None, progress: bool = True, workers: int = DEFAULT_WORKERS,
              on_chunk: Callable[[int], None] | None = None, force: bool = False,
              in_process: bool | None = None) -> SweepRun:
    """Run a sweep on Dask or in this process, writing one Parquet part per chunk as
    results arrive.

    On Dask, points are generated chunk by chunk on the workers and at most a few chunks per
    worker are in flight, so memory stays bounded however large the sweep; every worker
    loads the compiled solver once before its first chunk (a compile is announced once, by
    the client: :class:`bimanual.CompileWarning`). Without ``scheduler``, a sweep with at
    most :data:`IN_PROCESS_MAX_POINTS` points left to compute runs in this process instead
    (a local cluster's start-up would cost more than it saves), in lockstep batches of up to
    :data:`IN_PROCESS_BATCH_POINTS` points; its parts and its results are the same.

    Parameters
    ----------
    spec : SweepSpec or str or Path
        A spec, a shipped sweep name or a sweep file.
    out_dir : str or Path
        Output directory: ``sweep.json`` (spec hash), ``parts/chunk-NNNNN.parquet`` and
        ``manifest.jsonl`` (rows, size and SHA-256 per part). Chunks whose part matches
        its manifest entry are skipped (resume); a truncated, empty or altered part is
        recomputed. Nothing is created before the scheduler answered.
    scheduler : str or distributed.Client, optional
        Address of a running scheduler (``tcp://host:8786``; checked by
        :func:`check_scheduler` within :data:`SCHEDULER_TIMEOUT` s) or a client. By
        default a ``LocalCluster(n_workers=workers, threads_per_worker=1,
        processes=True)`` is started and closed.
    progress : bool
        Show a progress bar (points) on stderr.
    workers : int
        Workers of the default local cluster: 1 … :func:`max_workers` (the CPUs this
        process may use).
    on_chunk : callable, optional
        Called with the chunk index after its part file is written.
    force : bool
        Replace ``sweep.json``, ``manifest.jsonl`` that the sweep did not write (the
        folder's guard, :func:`output_folder`).
    in_process : bool, optional
        Without ``scheduler``: True runs in this process, False starts the local cluster,
        None (default) decides by size (above). Not with ``scheduler``.

    Returns
    -------
    SweepRun

    Raises
    ------
    SweepError
        Invalid spec or point, ``workers`` outside 1 … :func:`max_workers` (without a
        ``scheduler``), an unusable ``out_dir`` (a system folder, files the sweep
        did not write, a ``sweep.json`` or ``manifest.jsonl`` that is not a regular file or
        not valid) or one holding results of a different spec, or a scheduler that cannot
        be reached.
    """
    t0 = time.perf_counter()
    if in_process is not None and scheduler is not None:
        raise ValueError("run_sweep: give a scheduler or in_process, not both")
    if scheduler is None:
        top = max_workers()
        if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= top:
            raise SweepError(f"workers: must be an integer in 1..{top} (the CPUs this process "
                             f"may use), got {short(repr(workers))}")
    if not isinstance(spec, SweepSpec):
        spec = load_sweep(spec)
    try:
        folder = output_folder(out_dir, force)
    except OutputError as exc:
        raise SweepError(str(exc)) from None
    out = folder.root
    meta = _check_out(spec, folder)
    done, entries = _verify_parts(spec, folder) if meta is not None else ([], [])
    kept = set(done)
    todo = [i for i in range(spec.n_chunks) if i not in kept]
    done_points = sum(_chunk_rows(spec, i) for i in done)
    if in_process is None:
        in_process = (scheduler is None
                      and spec.n_points - done_points <= IN_PROCESS_MAX_POINTS)
    check_packages(cluster=bool(todo) and not in_process)

    cluster = client = None
    own_client = False
    bar = None
    computed: list[int] = []
    try:
        if todo and not in_process:
            import distributed  # (not imported in process: its start-up costs ~0.4 s)

            own_client = not isinstance(scheduler, distributed.Client)
            if scheduler is None:
                with _workers_ignore_sigint():
                    cluster = distributed.LocalCluster(
                        n_workers=workers, threads_per_worker=1, processes=True,
                        dashboard_address=":0")
                client = distributed.Client(cluster)
            elif isinstance(scheduler, str):
                check_scheduler(scheduler)
                try:
                    client = distributed.Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT:g}s")
                except Exception as exc:  # noqa: BLE001
                    raise _scheduler_error(scheduler, f"{type(exc).__name__}: "
                                           f"{short(str(exc), 120)}") from None
            else:
                client = scheduler
        _prepare(spec, folder, entries)  # only now: a failed connection leaves no folder
        if progress and todo:
            from .._progress import counting_bar

            # the name is the user's text: never a format string or markup
            bar = counting_bar("{task.description}", "points", markup=False)
            bar.start()
            job = bar.add_task(printable(f"sweep {spec.name}"), total=spec.n_points,
                               completed=done_points)
        if todo and in_process:
            from .._preload import preload

            # the part writer's imports (about a second) run while the first batch solves
            imported = preload("pandas", "pyarrow.parquet")
            for run in _batches(spec, todo):
                chunks = [spec.chunk_configs(i) for i in run]
                n_run = sum(len(pts) for pts, _ in chunks)

                def advance(done: int, total: int | None, stage: str, _n: int = n_run,
                            _at: int = done_points) -> None:
                    if bar is not None and total:
                        bar.update(job, completed=_at + _n * done / total)

                results = iter(_simulate([c for _, cfgs in chunks for c in cfgs], advance))
                imported()
                for i, (pts, cfgs) in zip(run, chunks, strict=True):
                    _write_part(folder, i, _table(i, pts, [next(results) for _ in cfgs]))
                    computed.append(i)
                    if on_chunk is not None:
                        on_chunk(i)
                done_points += n_run
        elif todo:
            _load_solver(client)
            light = replace(spec, _configs=())
            spec_f = client.scatter(light, broadcast=True, hash=False)
            threads = sum(client.nthreads().values()) or workers
            window = max(4, 2 * threads)
            pending = iter(todo)
            futures: dict[Any, int] = {}

            def submit() -> Any:
                i = next(pending, None)
                if i is None:
                    return None
                f = client.submit(_run_chunk, spec_f, i, pure=False,
                                  key=f"bimanual-sweep-{spec.spec_hash[:10]}-{i:05d}")
                futures[f] = i
                return f

            first = [f for f in (submit() for _ in range(window)) if f is not None]
            queue = distributed.as_completed(first)
            for f in queue:
                i = futures.pop(f)
                table = f.result()
                _write_part(folder, i, table)
                computed.append(i)
                nxt = submit()
                if nxt is not None:
                    queue.add(nxt)
                if bar is not None:
                    bar.update(job, advance=len(table))
                if on_chunk is not None:
                    on_chunk(i)
    except KeyboardInterrupt:
        _silence_dask()
        if bar is not None:  # the bar vanishes: only the CLI's one line remains
            bar.live.transient = True
            if not bar.console.is_terminal:
                import io

                bar.console.file = io.StringIO()
        raise
    finally:
        if bar is not None:
            bar.stop()
        if client is not None and own_client:
            try:  # bounded: an interrupted sweep must not hang on a busy scheduler
                client.close(timeout=CLOSE_TIMEOUT)
            except Exception:  # noqa: BLE001 - closing is best effort; the parts are on disk
                pass
        if cluster is not None:
            import logging

            # closing our own cluster: its "still alive, killing" warnings are noise
            nanny = logging.getLogger("distributed.nanny")
            level = nanny.level
            nanny.setLevel(logging.ERROR)
            try:
                cluster.close()
            finally:
                nanny.setLevel(level)
    return SweepRun(out_dir=out, spec_hash=spec.spec_hash, n_points=spec.n_points,
                    n_chunks=spec.n_chunks, computed=tuple(sorted(computed)),
                    skipped=tuple(done), seconds=time.perf_counter() - t0)


# ---------------------------------------------------------------- results


def load_results(out_dir: str | Path, columns: Sequence[str] | None = None):
    """Concatenate the part files of ``out_dir`` into one DataFrame, sorted by ``point``.

    ``columns`` reads only those columns (``point`` is always read). Only the parts that
    ``sweep.json`` names (``parts/chunk-NNNNN.parquet`` of its chunks) are read, each
    checked against its ``manifest.jsonl`` entry (SHA-256) and for holding its chunk's
    points; other files in ``parts/`` are ignored (one
    :class:`~bimanual._safeio.IgnoredFilesWarning` names them). Warns when parts are
    missing (an interrupted sweep: rerun :func:`run_sweep` to finish).

    Raises
    ------
    SweepError
        No ``sweep.json`` or no part, or a part that is unreadable, changed since it was
        written or holds other points (rerunning the sweep recomputes it).
    """
    import pandas as pd

    out = Path(out_dir)
    meta = _read_meta(out)
    if meta is None:
        raise SweepError(f"{short(str(out), 200)}: no results (no sweep.json)")
    files, other = _scan_parts(out, meta.chunks)
    if other:
        _ignored_warning(out, other)
    if not files:
        raise SweepError(f"{short(str(out), 200)}: no results (parts/chunk-*.parquet)")
    if len(files) < meta.chunks:
        warnings.warn(f"{short(str(out), 200)}: {len(files)} of {meta.chunks} chunks present; "
                      "rerun the sweep to compute the rest", stacklevel=2)
    manifest = _read_manifest(out, meta.chunks)
    cols = None if columns is None else list(dict.fromkeys(["point", *columns]))
    frames = []
    for i, f in sorted(files.items()):
        shown = short(str(f), 200)
        try:
            frames.append(pd.read_parquet(f, columns=cols))
        except Exception as exc:  # noqa: BLE001  (pyarrow raises many types)
            raise SweepError(f"{shown}: unreadable Parquet part ({type(exc).__name__}); rerun "
                             "the sweep to recompute it") from None
        entry = manifest.get(i)
        rows = min(meta.chunk_size, meta.points - i * meta.chunk_size)
        if entry is not None and (entry.rows != rows or entry.sha256 != file_digest(f)):
            raise SweepError(f"{shown}: changed since the sweep wrote it (its manifest entry "
                             "differs); rerun the sweep to recompute it")
        point = frames[-1]["point"].to_numpy()
        start = i * meta.chunk_size
        if not np.array_equal(point, np.arange(start, start + rows)):
            raise SweepError(f"{shown}: does not hold the points of chunk {i}; rerun the sweep "
                             "to recompute it")
    df = pd.concat(frames, ignore_index=True)
    return df.sort_values("point", kind="stable").reset_index(drop=True)


def ball_results(df) -> Any:
    """One row per ball of a juggling sweep's table (:func:`load_results`): the point's
    columns but the per-ball lists, then ``ball`` (0-based) and that ball's ``hits`` (made),
    ``attention`` and ``control`` (the attention and control cost of its collisions).

    Raises
    ------
    SweepError
        The table is not a juggling sweep's (it has no per-ball columns).
    """
    missing = [c for c in BALL_COLUMNS if c not in df.columns]
    if missing:
        raise SweepError(f"ball_results: the table has no per-ball column {missing[0]!r} (not "
                         "a juggling sweep, or read without it)")
    lists = {"ball_hits": "hits", "ball_attention": "attention", "ball_control": "control"}
    out = df.assign(ball=[list(range(int(k))) for k in df["balls"]],
                    **{c: [list(v) for v in df[c]] for c in lists})
    out = out.explode(["ball", *lists]).rename(columns=lists).reset_index(drop=True)
    cols = [c for c in df.columns if c not in BALL_COLUMNS[1:]]
    out = out[[*cols, "ball", *lists.values()]]
    return out.astype({"ball": int, "hits": int, "attention": float, "control": float})


def summarize(df) -> Any:
    """Per scenario: points, survival fraction (``ended == "completed"``), mean survived
    collisions and median attention over the first 12 collisions."""
    g = df.assign(completed=df["ended"] == "completed").groupby("scenario", sort=False)
    return g.agg(points=("point", "size"), survival=("completed", "mean"),
                 mean_survived=("survived", "mean"),
                 median_attention_12=("attention_12", "median")).reset_index()
