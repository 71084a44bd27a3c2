"""The public API keeps its names after the move into layer folders (issue 9, item 2)."""

import importlib

import pytest

PUBLIC = {
    "bimanual": ["TrackingTask", "Coordination", "solve_tracking", "solve_attention",
                 "solve_many", "AttentionResult", "Status", "SolverOptions", "PaddleModel",
                 "lq_tracking", "lq_tracking_input", "tracking_weights"],
    "bimanual.rally": ["simulate_rally", "simulate_rallies", "RallyConfig", "PaddleConfig",
                       "RallyResult", "CollisionRecord"],
    "bimanual.scenarios": ["load_scenario", "scenario_names", "parse_scenario",
                           "shipped_scenarios", "scenario_text", "ScenarioError",
                           "PAPER_ORDER"],
}


@pytest.mark.parametrize("module", sorted(PUBLIC))
def test_public_names_import(module):
    mod = importlib.import_module(module)
    missing = [n for n in PUBLIC[module] if not hasattr(mod, n)]
    assert not missing, f"{module} lost {missing}"
    assert set(PUBLIC[module]) - {"lq_tracking", "lq_tracking_input", "tracking_weights"} \
        <= set(mod.__all__)


def test_facades_are_the_implementations():
    import bimanual.rally
    import bimanual.rally.scenarios
    import bimanual.rally.simulator
    import bimanual.scenarios

    assert bimanual.rally.simulate_rally is bimanual.rally.simulator.simulate_rally
    assert bimanual.scenarios.load_scenario is bimanual.rally.scenarios.load_scenario
    # the shipped TOML files are found from the new place
    assert len(bimanual.scenarios.scenario_names()) == 7


def test_lower_layer_is_imported_lazily():
    import subprocess
    import sys

    code = ("import sys, bimanual; assert 'numba' not in sys.modules, 'numba'; "
            "assert 'bimanual.model.lq' not in sys.modules, 'lq'; "
            "bimanual.lq_tracking; assert 'bimanual.model.lq' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
