"""Scenario files: the public name of :mod:`bimanual.rally.scenarios` (the loader and the seven
shipped TOML files live with the rally simulator)."""

from .rally.scenarios import (
    PAPER_ORDER,
    ScenarioError,
    load_scenario,
    parse_scenario,
    scenario_names,
    scenario_text,
    shipped_scenarios,
)

__all__ = ["ScenarioError", "load_scenario", "parse_scenario", "shipped_scenarios",
           "scenario_names", "scenario_text", "PAPER_ORDER"]
