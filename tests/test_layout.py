"""The public API keeps its names after the move into layer folders (issue 9, item 2)."""

import importlib

import pytest

PUBLIC = {
    "bimanual": ["TrackingTask", "Coordination", "solve_tracking", "solve_attention",
                 "solve_many", "AttentionResult", "Status", "SolverOptions", "PaddleModel",
                 "lq_tracking", "lq_tracking_input", "tracking_weights", "simulate_rally",
                 "simulate_rallies", "load_scenario", "scenario_names", "RallyConfig",
                 "PaddleConfig", "RallyResult", "NotConvergedWarning"],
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
    assert set(PUBLIC[module]) <= set(mod.__all__)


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


def test_the_top_level_names_are_the_implementations():
    import bimanual
    import bimanual.config
    import bimanual.rally.scenarios
    import bimanual.rally.simulator

    assert bimanual.simulate_rally is bimanual.rally.simulator.simulate_rally
    assert bimanual.simulate_rallies is bimanual.rally.simulator.simulate_rallies
    assert bimanual.load_scenario is bimanual.rally.scenarios.load_scenario
    assert bimanual.scenario_names is bimanual.rally.scenarios.scenario_names
    for name in ("TrackingTask", "Coordination", "SolverOptions", "RallyConfig",
                 "PaddleConfig"):
        assert getattr(bimanual, name) is getattr(bimanual.config, name)
    # the old homes re-export the one class
    from bimanual.attention import TrackingTask, problems
    from bimanual.attention.batch import TaskArrays
    from bimanual.attention.solver import SolverOptions
    from bimanual.rally import RallyConfig

    assert TrackingTask is problems.TrackingTask is bimanual.TrackingTask
    assert TaskArrays is bimanual.config.TaskArrays and SolverOptions is bimanual.SolverOptions
    assert RallyConfig is bimanual.rally.simulator.RallyConfig is bimanual.RallyConfig
    assert set(dir(bimanual)) >= set(bimanual.__all__)


def test_the_package_is_typed():
    from importlib import resources

    assert resources.files("bimanual").joinpath("py.typed").is_file()
