r"""Parameter sweeps over rally scenarios (paper §V-C, extended): a grid -> a table of results.

A *sweep file* (TOML, ``docs/sweeps.md``) names a base scenario (or several, or an inline
one), a Cartesian ``[grid]`` of overrides by dotted scenario key and a ``[random]`` block of
uniform draws. Every point is the base scenario's mapping with the overrides applied,
re-validated by :func:`bimanual.scenarios.parse_scenario`, so an invalid point is reported
with its key. The derived key ``asymmetry`` sets

.. math::

    \delta_L = \bar\delta + a/2, \qquad \delta_R = \bar\delta - a/2,
    \qquad \bar\delta = (\delta_L^{base} + \delta_R^{base}) / 2,

the damping difference of the asymmetry cases of §V-C around the base's mean damping.

:func:`run_sweep` runs the points on Dask (``dask.distributed``) in chunks: each task simulates
its whole chunk with :func:`bimanual.rally.simulate_rallies` (the batched solver) and returns a
small table. Tables are written as they arrive, one Parquet file per chunk written atomically,
so an interrupted sweep loses nothing and a rerun computes only the missing chunks; a hash of
the spec in ``sweep.json`` refuses to resume with a different spec. :func:`load_results`
concatenates the parts into a :class:`pandas.DataFrame`.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import time
import tomllib
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from ._errors import BimanualError
from .rally import RallyConfig, RallyResult, simulate_rallies

__all__ = ["SweepError", "SweepSpec", "SweepRun", "SWEEP_KEYS", "RESULT_COLUMNS",
           "load_sweep", "parse_sweep", "sweep_names", "run_sweep", "load_results",
           "summarize"]

#: Scenario keys a sweep may override (dotted paths of the scenario schema), plus the
#: derived ``asymmetry`` axis.
SWEEP_KEYS = (
    "collisions", "horizon", "margin", "attention_dims", "max_attention",
    "coordination.enabled", "coordination.margin", "coordination.centering",
    "left.damping", "left.control_penalty", "left.position", "left.velocity",
    "right.damping", "right.control_penalty", "right.position", "right.velocity",
    "ball.position", "ball.velocity", "ball.toward",
    "asymmetry",
)

#: Result columns after ``point``, ``chunk``, ``scenario`` and the swept keys.
RESULT_COLUMNS = ("ended", "survived", "attention_total", "control_total", "attention_12",
                  "control_12", "drift")

#: Collisions summed in ``attention_12`` / ``control_12`` (Table II of the paper).
TABLE_II_COLLISIONS = 12
#: Collisions averaged for the final drift ``mean Δx_p``.
DRIFT_COLLISIONS = 10

_FORMAT = 1  # bump when the part-file layout or hashed content changes


class SweepError(BimanualError, ValueError):
    """A sweep file is invalid or an output directory belongs to another sweep (one line)."""


# ---------------------------------------------------------------- file schema


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def _no_bool(v: object) -> object:
    if isinstance(v, bool):
        raise ValueError("must be a number, not a boolean")
    return v


class _Range(_Strict):
    low: Annotated[float, Field(allow_inf_nan=False, strict=False)]
    high: Annotated[float, Field(allow_inf_nan=False, strict=False)]

    @field_validator("low", "high", mode="before")
    @classmethod
    def _number(cls, v: object) -> object:
        return _no_bool(v)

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
    collisions: Annotated[int, Field(ge=1, le=100_000)] | None = None
    chunk_size: Annotated[int, Field(ge=1, le=1_000_000)] = 256
    grid: dict[str, Annotated[list[Any], Field(min_length=1)]] = Field(default_factory=dict)
    random: _Random | None = None


def _flatten(table: Mapping[str, Any], leaf: Callable[[Any], bool], prefix: str = "") -> dict:
    """``{"left": {"damping": x}}`` -> ``{"left.damping": x}`` (TOML dotted keys unquoted)."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and not leaf(v):
            out.update(_flatten(v, leaf, f"{key}."))
        else:
            out[key] = v
    return out


def _is_range(v: Mapping) -> bool:
    return bool({"low", "high"} & set(v))


def _describe(err: ValidationError, source: str) -> str:
    e = err.errors()[0]
    loc = [str(p) for p in e["loc"] if p != "ranges"]
    key = ".".join(loc)
    kind = e["type"]
    if kind == "extra_forbidden":
        return f"{source}: key '{key}': unknown key"
    if kind == "missing":
        return f"{source}: key '{key}': required key is missing"
    msg = e["msg"].replace("Value error, ", "")
    if kind == "finite_number":
        msg = "must be a finite number"
    elif "type" in kind:
        msg = f"wrong type ({msg.lower()})"
    if "input" in e and not isinstance(e["input"], dict):
        msg = f"{msg}, got {e['input']!r}"
    return f"{source}: key '{key}': {msg}"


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

    def random_values(self) -> np.ndarray:
        """``(samples, len(random))`` uniform draws; row ``i`` does not depend on ``samples``."""
        if not self.random:
            return np.zeros((1, 0))
        rng = np.random.default_rng(self.seed)
        u = rng.random((self.samples, len(self.random)))
        low = np.array([r[1] for r in self.random])
        high = np.array([r[2] for r in self.random])
        return low + (high - low) * u

    def points(self) -> list[dict[str, Any]]:
        """One mapping per point: ``point``, ``scenario`` and the swept values, in id order.

        Order: scenario, then the grid (last key fastest), then the random samples.
        """
        rand = self.random_values()
        rkeys = [k for k, _, _ in self.random]
        combos = list(itertools.product(*[v for _, v in self.grid]))
        gkeys = [k for k, _ in self.grid]
        out = []
        for name, _ in self.bases:
            for combo in combos:
                for row in rand:
                    pt = {"point": len(out), "scenario": name}
                    pt.update(zip(gkeys, combo, strict=True))
                    pt.update(zip(rkeys, (float(x) for x in row), strict=True))
                    out.append(pt)
        return out

    def point_mapping(self, point: Mapping[str, Any]) -> dict:
        """The scenario mapping of one point (base with the overrides applied)."""
        base = dict(self.bases)[point["scenario"]]
        data = copy.deepcopy(base)
        if self.collisions is not None:
            data["collisions"] = self.collisions
        for key in self.axes:
            value = point[key]
            if key == "asymmetry":
                # δ_L = δ̄ + a/2, δ_R = δ̄ - a/2 around the base's mean damping
                d0 = 0.5 * (_damping(base, "left") + _damping(base, "right"))
                _set(data, "left.damping", d0 + value / 2)
                _set(data, "right.damping", d0 - value / 2)
            else:
                _set(data, key, value)
        return data

    def configs(self) -> list[RallyConfig]:
        """Every point as a validated :class:`RallyConfig`, in id order.

        Raises
        ------
        SweepError
            One line naming the point, its swept values and the bad key.
        """
        if self._configs:
            return list(self._configs)
        from .scenarios import ScenarioError, parse_scenario

        out = []
        for pt in self.points():
            try:
                out.append(parse_scenario(self.point_mapping(pt), _point_source(self, pt)))
            except ScenarioError as exc:
                raise SweepError(str(exc)) from None
        return out

    def validated(self) -> SweepSpec:
        """A copy whose points are all validated (and cached); raises :class:`SweepError`."""
        spec = replace(self, _configs=())
        return replace(spec, _configs=tuple(spec.configs()))


def _point_source(spec: SweepSpec, pt: Mapping[str, Any]) -> str:
    vals = ", ".join(f"{k}={pt[k]!r}" for k in ("scenario", *spec.axes))
    return f"{spec.source}: point {pt['point']} ({vals})"


def _damping(data: Mapping, side: str) -> float:
    return float(data.get(side, {}).get("damping", 1.0))


def _set(data: dict, dotted: str, value: Any) -> None:
    *outer, last = dotted.split(".")
    d = data
    for k in outer:
        d = d.setdefault(k, {})
    d[last] = value


def _check_scalar(key: str, value: Any, source: str) -> Any:
    if isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float) and math.isfinite(value):
        return value
    raise SweepError(f"{source}: key '{key}': values must be finite numbers, booleans or "
                     f"strings, got {value!r}")


# ---------------------------------------------------------------- loading


def _sweep_dir():
    return resources.files("bimanual.sweep_files")


def sweep_names() -> list[str]:
    """Names of the shipped sweep files."""
    return sorted(p.name[:-5] for p in _sweep_dir().iterdir() if p.name.endswith(".toml"))


def _base_mapping(ref: str, base_dir: Path, source: str, where: str) -> tuple[str, dict]:
    """Raw mapping of a shipped scenario name or a scenario file (relative to the sweep)."""
    from .scenarios import ScenarioError, load_scenario, scenario_names

    if ref in scenario_names():
        text = (resources.files("bimanual.scenarios") / f"{ref}.toml").read_text()
        src = f"{ref}.toml"
    else:
        path = Path(ref) if Path(ref).is_absolute() else base_dir / ref
        if not path.is_file():
            raise SweepError(f"{source}: key '{where}': unknown scenario {ref!r} (shipped: "
                             f"{', '.join(scenario_names())}; or a path to a .toml file)")
        try:
            load_scenario(path)  # full validation with the scenario's own messages
        except ScenarioError as exc:
            raise SweepError(f"{source}: key '{where}': {exc}") from None
        text, src = path.read_text(), str(path)
    data = tomllib.loads(text)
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
    from .scenarios import ScenarioError, parse_scenario

    raw = dict(data)
    if isinstance(raw.get("grid"), Mapping):
        raw["grid"] = _flatten(raw["grid"], lambda v: False)
    if isinstance(raw.get("random"), Mapping):
        rnd = dict(raw["random"])
        fixed = {k: rnd.pop(k) for k in ("samples", "seed") if k in rnd}
        raw["random"] = {**fixed, "ranges": _flatten(rnd, _is_range)}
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
            parse_scenario(inline, f"{source} [base]")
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
            raise SweepError(f"{source}: key 'grid.{key}': unknown scenario key (allowed: "
                             f"{', '.join(SWEEP_KEYS)})")
        grid.append((key, tuple(_check_scalar(f"grid.{key}", v, source) for v in values)))
    rand: list[tuple[str, float, float]] = []
    if model.random is not None:
        for key, rng in model.random.ranges.items():
            if key not in SWEEP_KEYS:
                raise SweepError(f"{source}: key 'random.{key}': unknown scenario key "
                                 f"(allowed: {', '.join(SWEEP_KEYS)})")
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
        if not path.is_file():
            raise SweepError(f"{ref}: no such sweep file (shipped: {', '.join(sweep_names())})")
        try:
            text = path.read_text()
        except OSError as exc:
            raise SweepError(f"{ref}: cannot read file ({exc.strerror})") from None
        source, base_dir = ref, path.parent
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{source}: not valid TOML ({exc})") from None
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


def _row(res: RallyResult) -> dict[str, Any]:
    all_ = res.totals()
    first = res.totals(TABLE_II_COLLISIONS)
    moves = np.array([c.paddle_movement for c in res.collisions[-DRIFT_COLLISIONS:]], float)
    moves = moves[np.isfinite(moves)]
    return {"ended": res.ended, "survived": int(res.survived),
            "attention_total": all_["attention"], "control_total": all_["control"],
            "attention_12": first["attention"], "control_12": first["control"],
            "drift": float(moves.mean()) if moves.size else math.nan}


def _run_chunk(chunk: int, configs: Sequence[RallyConfig], points: Sequence[dict]):
    """Simulate one chunk in lockstep (batched solver) and return its table."""
    import pandas as pd

    results = simulate_rallies(list(configs))
    rows = [{"point": p["point"], "chunk": chunk, **{k: v for k, v in p.items() if k != "point"},
             **_row(r)} for p, r in zip(points, results, strict=True)]
    return pd.DataFrame(rows)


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

    def to_frame(self):
        """The sweep's results table, :func:`load_results` of ``out_dir`` (one row per
        point; needs pandas)."""
        from ._tables import require_pandas

        require_pandas("SweepRun.to_frame")
        return load_results(self.out_dir)


def _part(out_dir: Path, chunk: int) -> Path:
    return out_dir / "parts" / f"chunk-{chunk:05d}.parquet"


def _write_part(out_dir: Path, chunk: int, table) -> None:
    """Write one chunk's table atomically: a temporary name, then :func:`os.replace`."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    final = _part(out_dir, chunk)
    tmp = final.with_name(f".{final.name}.{os.getpid()}.tmp")
    pq.write_table(pa.Table.from_pandas(table, preserve_index=False), tmp)
    os.replace(tmp, final)


def _prepare(spec: SweepSpec, out_dir: Path) -> None:
    """Create ``out_dir`` or check that it belongs to this spec (the resume guard)."""
    meta_path = out_dir / "sweep.json"
    parts = out_dir / "parts"
    if meta_path.exists():
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError) as exc:
            raise SweepError(f"{meta_path}: unreadable sweep metadata ({exc})") from None
        if meta.get("spec_hash") != spec.spec_hash:
            raise SweepError(
                f"{out_dir}: holds results of a different sweep (spec hash "
                f"{str(meta.get('spec_hash'))[:12]} != {spec.spec_hash[:12]} of {spec.source}); "
                "use another --out directory or delete this one")
    elif parts.exists() and any(parts.iterdir()):
        raise SweepError(f"{out_dir}: has parts/ but no sweep.json; refusing to resume")
    parts.mkdir(parents=True, exist_ok=True)
    for stale in parts.glob(".*.tmp"):
        stale.unlink()
    meta = {"format": _FORMAT, "name": spec.name, "source": spec.source,
            "spec_hash": spec.spec_hash, "points": spec.n_points, "chunks": spec.n_chunks,
            "chunk_size": spec.chunk_size, "axes": list(spec.axes),
            "scenarios": list(spec.scenario_names)}
    tmp = meta_path.with_name(".sweep.json.tmp")
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    os.replace(tmp, meta_path)


def run_sweep(spec: SweepSpec | str | Path, out_dir: str | Path,
              scheduler: Any = None, progress: bool = True, workers: int = 2,
              on_chunk: Callable[[int], None] | None = None) -> SweepRun:
    """Run a sweep on Dask, writing one Parquet part per chunk as results arrive.

    Parameters
    ----------
    spec : SweepSpec or str or Path
        A spec, a shipped sweep name or a sweep file.
    out_dir : str or Path
        Output directory: ``sweep.json`` (spec hash) and ``parts/chunk-NNNNN.parquet``.
        Chunks whose part exists are skipped (resume).
    scheduler : str or distributed.Client, optional
        Address of a running scheduler (``tcp://host:8786``) or a client. By default a
        ``LocalCluster(n_workers=workers, threads_per_worker=1, processes=True)`` is started
        and closed.
    progress : bool
        Show a progress bar (points) on stderr.
    workers : int
        Workers of the default local cluster.
    on_chunk : callable, optional
        Called with the chunk index after its part file is written.

    Returns
    -------
    SweepRun

    Raises
    ------
    SweepError
        Invalid spec, or ``out_dir`` holds results of a different spec.
    """
    import distributed

    t0 = time.perf_counter()
    if not isinstance(spec, SweepSpec):
        spec = load_sweep(spec)
    configs = spec.configs()
    points = spec.points()
    out = Path(out_dir)
    _prepare(spec, out)
    cs = spec.chunk_size
    todo = [i for i in range(spec.n_chunks) if not _part(out, i).exists()]
    skipped = tuple(i for i in range(spec.n_chunks) if i not in set(todo))
    done_points = sum(len(points[i * cs:(i + 1) * cs]) for i in skipped)

    cluster = client = None
    own_client = not isinstance(scheduler, distributed.Client)
    bar = None
    computed: list[int] = []
    try:
        if todo:
            if scheduler is None:
                cluster = distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=":0")
                client = distributed.Client(cluster)
            elif isinstance(scheduler, str):
                try:
                    client = distributed.Client(scheduler, timeout="10s")
                except OSError as exc:
                    raise SweepError(f"cannot connect to scheduler {scheduler!r} ({exc})") from None
            else:
                client = scheduler
        if progress:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            bar = Progress(TextColumn(f"sweep {spec.name}"), BarColumn(), MofNCompleteColumn(),
                           TextColumn("points"), TimeElapsedColumn(), TimeRemainingColumn(),
                           console=Console(stderr=True))
            bar.start()
            job = bar.add_task("points", total=spec.n_points, completed=done_points)
        futures = {}
        for i in todo:
            f = client.submit(_run_chunk, i, configs[i * cs:(i + 1) * cs],
                              points[i * cs:(i + 1) * cs], pure=False,
                              key=f"bimanual-sweep-{spec.spec_hash[:10]}-{i:05d}")
            futures[f] = i
        for f in distributed.as_completed(list(futures)):
            i = futures[f]
            table = f.result()
            _write_part(out, i, table)
            computed.append(i)
            if bar is not None:
                bar.update(job, advance=len(table))
            if on_chunk is not None:
                on_chunk(i)
    finally:
        if bar is not None:
            bar.stop()
        if client is not None and own_client:
            client.close()
        if cluster is not None:
            cluster.close()
    return SweepRun(out_dir=out, spec_hash=spec.spec_hash, n_points=spec.n_points,
                    n_chunks=spec.n_chunks, computed=tuple(sorted(computed)), skipped=skipped,
                    seconds=time.perf_counter() - t0)


# ---------------------------------------------------------------- results


def load_results(out_dir: str | Path):
    """Concatenate the part files of ``out_dir`` into one DataFrame, sorted by ``point``.

    Warns when parts are missing (an interrupted sweep: rerun :func:`run_sweep` to finish).
    """
    import pandas as pd

    out = Path(out_dir)
    files = sorted((out / "parts").glob("chunk-*.parquet"))
    meta_path = out / "sweep.json"
    if not files:
        raise SweepError(f"{out}: no results (parts/chunk-*.parquet)")
    if meta_path.exists():
        expected = json.loads(meta_path.read_text()).get("chunks")
        if expected is not None and len(files) < expected:
            warnings.warn(f"{out}: {len(files)} of {expected} chunks present; rerun the sweep "
                          "to compute the rest", stacklevel=2)
    df = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    return df.sort_values("point", kind="stable").reset_index(drop=True)


def summarize(df) -> Any:
    """Per scenario: points, survival fraction (``ended == "completed"``), mean survived
    collisions and median attention over the first 12 collisions."""
    g = df.assign(completed=df["ended"] == "completed").groupby("scenario", sort=False)
    return g.agg(points=("point", "size"), survival=("completed", "mean"),
                 mean_survived=("survived", "mean"),
                 median_attention_12=("attention_12", "median")).reset_index()
