"""The cyclic-GC pause of the batch paths restores the collector's state."""

import gc

import pytest

from bimanual._gc import cyclic_gc_paused


@pytest.mark.parametrize("before", [True, False])
def test_state_restored(before):
    was = gc.isenabled()
    try:
        gc.enable() if before else gc.disable()
        with cyclic_gc_paused():
            assert not gc.isenabled()
        assert gc.isenabled() is before
        with pytest.raises(RuntimeError), cyclic_gc_paused():
            raise RuntimeError("inside")
        assert gc.isenabled() is before
    finally:
        gc.enable() if was else gc.disable()


def test_batch_paths_leave_gc_enabled():
    from bimanual.attention import TrackingTask, solve_many
    from bimanual.rally.simulator import RallyConfig, simulate_rallies

    assert gc.isenabled()
    solve_many([TrackingTask()])
    simulate_rallies([RallyConfig(collisions=2)])
    assert gc.isenabled()


def test_rallies_run_with_the_collector_paused(monkeypatch):
    """``simulate_rallies`` carries the pause (its decorator once slid onto a helper placed
    between them); the collector is back on afterwards."""
    from bimanual.rally import simulator

    seen = []
    solve = simulator.solve_arrays

    def spy(*args, **kwargs):
        seen.append(gc.isenabled())
        return solve(*args, **kwargs)

    monkeypatch.setattr(simulator, "solve_arrays", spy)
    assert gc.isenabled()
    simulator.simulate_rallies([simulator.RallyConfig(collisions=2)])
    assert seen and not any(seen)
    assert gc.isenabled()
    assert hasattr(simulator.simulate_rallies, "__wrapped__")
