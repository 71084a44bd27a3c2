r"""Scenarios as data (paper §V-C): TOML files validated against a strict schema.

The shipped files live in this package directory (``*.toml``), one per case of §V-C, all from
the same initial conditions. A user's own file works the same way. The schema is
:data:`bimanual.config.RALLY` (the one table of :class:`~bimanual.config.RallyConfig`'s
fields, with the input limits of :mod:`bimanual._codes`), documented in
``docs/scenarios.md``; an unknown key, a wrong type (a string or a boolean is never a number)
or an out-of-range value raises :class:`ScenarioError` with one line naming the key.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ..._codes import MAX_HORIZON, RICCATI_THRESHOLD
from ..._errors import BimanualError, TaskError, did_you_mean
from ..._safeio import MAX_TEXT_INPUT_BYTES, probe_path, read_limited, short
from ..._schema import file_words
from ...config import RALLY, RallyConfig

__all__ = ["ScenarioError", "load_scenario", "parse_scenario", "shipped_scenarios",
           "scenario_names", "scenario_text", "PAPER_ORDER"]

#: The seven cases of Table II, in the paper's order.
PAPER_ORDER = ("no-coordination", "weak-coordination", "strong-coordination", "low-asymmetry",
               "high-asymmetry", "low-centering", "high-centering")


class ScenarioError(BimanualError, ValueError):
    """A scenario file could not be read or does not follow the schema (one line)."""


def _describe(err: ValidationError, source: str) -> str:
    """The first problem of a scenario file in the words of the file formats: an unknown key
    (with the closest key of the schema), every missing key at once, or the rule of the
    field (:meth:`bimanual._schema.Spec.file_problem`)."""
    errors = err.errors()
    keys = RALLY.keys()
    for e in errors:
        if e["type"] == "extra_forbidden":
            loc = ".".join(str(p) for p in e["loc"])
            return f"{source}: key '{short(loc)}': unknown key{did_you_mean(loc, keys)}"
    missing = [".".join(str(p) for p in e["loc"]) for e in errors if e["type"] == "missing"]
    if missing:
        many = len(missing) > 1
        return (f"{source}: key{'s' if many else ''} "
                f"{', '.join(repr(short(k)) for k in missing)}: required key"
                f"{'s are' if many else ' is'} missing")
    e = errors[0]
    loc = short(".".join(str(p) for p in e["loc"]))
    spec = RALLY.lookup(loc)
    if e["type"] == "value_error" or spec is None or "input" not in e:  # our own validator
        return f"{source}: key '{loc}': {file_words(e)}"
    if loc == "horizon" and e["type"] == "less_than_equal":
        return (f"{source}: key 'horizon': must be <= {MAX_HORIZON} (the horizon limit, steps "
                f"per flight), got {short(e['input'])}")
    return f"{source}: key '{loc}': {spec.file_problem(e['input'])}"


def parse_scenario(data: dict[str, Any], source: str = "scenario") -> RallyConfig:
    """Validate a scenario mapping (the parsed TOML) and build a :class:`RallyConfig`."""
    try:
        model = RALLY.model().model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_describe(exc, source)) from None
    if model.coordination.enabled and model.horizon < 3:
        raise ScenarioError(f"{source}: key 'horizon': must be >= 3 when coordination is "
                            "enabled (with horizon 2 no input reaches x_p[N]), got "
                            f"{model.horizon}")
    free = model.attention_dims if model.attention_dims is not None else model.horizon - 1
    if (model.coordination.enabled and model.reading.estimate in ("constrained", "exact")
            and free + 1 > RICCATI_THRESHOLD):
        raise ScenarioError(f"{source}: key 'reading.estimate': '{model.reading.estimate}' "
                            f"needs at most {RICCATI_THRESHOLD - 1} free attention steps "
                            f"(attention_dims, or horizon - 1 without it), got {free}")
    try:
        return RallyConfig(**RALLY.from_model(model))
    except TaskError as exc:  # defensive: config-level checks, named by key
        raise ScenarioError(f"{source}: key '{exc.field}': {exc.detail}") from None
    except ValueError as exc:  # defensive: config-level checks
        raise ScenarioError(f"{source}: {exc}") from None


def _shipped_dir() -> Traversable:
    return resources.files(__name__)


def scenario_names() -> list[str]:
    """Names of the shipped scenarios, in the paper's order."""
    names = sorted(p.name[:-5] for p in _shipped_dir().iterdir() if p.name.endswith(".toml"))
    order = {n: i for i, n in enumerate(PAPER_ORDER)}
    return sorted(names, key=lambda n: (order.get(n, math.inf), n))


def _probe(source: str) -> bool:
    probe_path(source, ScenarioError)  # a name too long, a link loop: one line
    return False


def scenario_text(name: str) -> str:
    """The TOML text of a shipped scenario, comments included (``bimanual scenarios show``)."""
    if name not in scenario_names():
        raise ScenarioError(f"unknown scenario '{short(name)}'{did_you_mean(name, scenario_names())}"
                            f" (shipped: {', '.join(scenario_names())})")
    return (_shipped_dir() / f"{name}.toml").read_text(encoding="utf-8")


def load_scenario(name_or_path: str | Path, others: Sequence[str] = ()) -> RallyConfig:
    """Load a shipped scenario by name, or a user's TOML file by path. ``others``: names
    shipped elsewhere (the juggling scenarios, for the command line) that the message for
    an unknown name lists and suggests beside these."""
    text: str
    path = Path(name_or_path)
    source = str(name_or_path)
    if str(name_or_path) in scenario_names():
        text = (_shipped_dir() / f"{name_or_path}.toml").read_text(encoding="utf-8")
        source = f"{name_or_path}.toml"
    elif str(name_or_path) and (path.suffix == ".toml" or _probe(source) or path.exists()):
        source = short(source, 200)
        text = read_limited(path, MAX_TEXT_INPUT_BYTES, ScenarioError,
                            "a scenario file (MAX_TEXT_INPUT_BYTES)")
    else:
        names = [*scenario_names(), *others]
        raise ScenarioError(f"unknown scenario '{short(source)}'{did_you_mean(source, names)} "
                            f"(shipped: {', '.join(names)}; or give a path to a .toml file)")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML ({short(str(exc), 200)})") from None
    except RecursionError:
        raise ScenarioError(f"{source}: not valid TOML (nested too deeply)") from None
    except ValueError:  # an integer beyond sys.get_int_max_str_digits()
        raise ScenarioError(f"{source}: not valid TOML (an integer has too many digits)"
                            ) from None
    return parse_scenario(data, source)


def shipped_scenarios() -> list[RallyConfig]:
    """All shipped scenarios, in the paper's order."""
    return [load_scenario(n) for n in scenario_names()]
