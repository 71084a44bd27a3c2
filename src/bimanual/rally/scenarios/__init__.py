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
from importlib import resources
from pathlib import Path

from pydantic import ValidationError

from ..._codes import MAX_HORIZON, RICCATI_THRESHOLD
from ..._errors import BimanualError, TaskError
from ..._safeio import MAX_TEXT_INPUT_BYTES, probe_path, read_limited, short
from ...config import RALLY, RallyConfig

__all__ = ["ScenarioError", "load_scenario", "parse_scenario", "shipped_scenarios",
           "scenario_names", "scenario_text", "PAPER_ORDER"]

#: The seven cases of Table II, in the paper's order.
PAPER_ORDER = ("no-coordination", "weak-coordination", "strong-coordination", "low-asymmetry",
               "high-asymmetry", "low-centering", "high-centering")


class ScenarioError(BimanualError, ValueError):
    """A scenario file could not be read or does not follow the schema (one line)."""


def _describe(err: ValidationError, source: str) -> str:
    e = err.errors()[0]
    loc = short(".".join(str(p) for p in e["loc"]))
    kind = e["type"]
    if kind == "extra_forbidden":
        return f"{source}: key '{loc}': unknown key"
    if kind == "missing":
        return f"{source}: key '{loc}': required key is missing"
    msg = e["msg"]
    if kind == "finite_number":
        msg = "must be a finite number"
    elif "type" in kind:
        msg = f"wrong type ({msg.lower()}), got {short(e.get('input'))}"
    else:
        msg = msg.replace("Value error, ", "")
        if loc == "horizon" and kind == "less_than_equal":
            msg = f"must be <= {MAX_HORIZON} (the horizon limit, steps per flight)"
        if "input" in e and not isinstance(e["input"], dict):
            msg = f"{msg}, got {short(e['input'])}"
    return f"{source}: key '{loc}': {msg}"


def parse_scenario(data: dict, source: str = "scenario") -> RallyConfig:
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


def _shipped_dir():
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
        raise ScenarioError(f"unknown scenario '{name}' (shipped: {', '.join(scenario_names())})")
    return (_shipped_dir() / f"{name}.toml").read_text(encoding="utf-8")


def load_scenario(name_or_path: str | Path) -> RallyConfig:
    """Load a shipped scenario by name, or a user's TOML file by path."""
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
        raise ScenarioError(f"unknown scenario '{short(source)}' (shipped: "
                            f"{', '.join(scenario_names())}; or give a path to a .toml file)")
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
