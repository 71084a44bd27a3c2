r"""Sweep files (paper §V-C, extended): the TOML schema, the validated :class:`SweepSpec`
and its points.

A sweep file names a base scenario (or several, or an inline one), a Cartesian ``[grid]`` of
overrides by dotted scenario key and a ``[random]`` block of uniform draws
(:mod:`bimanual.sweeps` describes the keys, the derived ``asymmetry`` axis and the juggling
axes). Every point is the base scenario's mapping with the overrides applied, re-validated
by :func:`bimanual.rally.scenarios.parse_scenario`, so an invalid point is reported with its
key.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .._codes import MAX_COLLISIONS
from .._errors import BimanualError, did_you_mean
from .._safeio import given, probe_path, read_limited, short
from .._schema import file_words

if TYPE_CHECKING:
    from ..rally.juggling import JugglingConfig
    from ..rally.simulator import RallyConfig

__all__ = ["SweepError", "SweepSpec", "SWEEP_KEYS", "JUGGLING_KEYS", "MAX_SWEEP_POINTS",
           "FULL_VALIDATION_POINTS", "MAX_SWEEP_FILE_BYTES", "load_sweep", "parse_sweep",
           "sweep_names"]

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

_FORMAT = 1  # bump when the part-file layout or hashed content changes

#: Largest sweep (points over every base scenario); a larger one is refused (exit 2).
MAX_SWEEP_POINTS = 100_000_000
#: Sweeps up to this many points are validated point by point before anything runs; larger
#: ones check every axis value and range end against each base up front, and every chunk
#: when it is computed (an invalid point then stops the run, finished chunks are kept).
FULL_VALIDATION_POINTS = 20_000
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
