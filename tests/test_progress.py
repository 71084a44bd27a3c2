"""The one progress protocol (bimanual._progress): progress(done, total, stage), through the
rally simulator, the animation and nested runs."""

from __future__ import annotations

import dataclasses

import pytest

from bimanual._progress import PARTS, span, tell
from bimanual.rally.scenarios import load_scenario
from bimanual.rally.simulator import simulate_rallies


def test_span_maps_a_part_into_its_range_and_tell_reports_a_fraction():
    seen = []

    def record(done, total, stage):
        seen.append((done, total, stage))

    part = span(record, 0.5, 0.75, "claims")
    part(0, 4, "rallies")
    part(2, 4, "rallies")
    part(4, 4, "rallies")
    part(1, None, "rallies")  # total unknown: the start of the part
    assert seen == [(500, PARTS, "claims"), (625, PARTS, "claims"), (750, PARTS, "claims"),
                    (500, PARTS, "claims")]
    inner = span(span(record, 0.0, 0.5), 0.5, 1.0)  # nested parts compose
    inner(1, 1, "own")
    assert seen[-1] == (500, PARTS, "own")
    tell(record, "stage", 0.25)
    assert seen[-1] == (250, PARTS, "stage")
    assert span(None, 0.0, 1.0) is None
    tell(None, "nothing", 0.5)  # no callback: nothing to report


def test_simulate_rallies_reports_collisions_done_of_the_longest_rally():
    seen = []
    cfgs = [load_scenario("strong-coordination"), load_scenario("no-coordination")]
    simulate_rallies(cfgs, collisions=5, progress=lambda d, t, s: seen.append((d, t, s)))
    assert [d for d, _, _ in seen] == [1, 2, 3, 4, 5]
    assert {(t, s) for _, t, s in seen} == {(5, "rallies")}


def test_a_rally_that_ends_early_still_reports_its_end():
    cfg = load_scenario("strong-coordination")
    seen = []
    far = dataclasses.replace(cfg, ball_position=0.9, ball_velocity=0.3, max_attention=1e-3)
    res = simulate_rallies([far], collisions=8, progress=lambda d, t, s: seen.append((d, t)))
    assert res[0].ended != "completed"
    assert seen[-1] == (8, 8) and len(seen) == len(res[0].collisions) + 1


def test_the_animation_reports_frames(tmp_path):
    pytest.importorskip("matplotlib")
    from bimanual.figures.animation import animate_rally
    from bimanual.rally.simulator import simulate_rally

    res = simulate_rally(load_scenario("strong-coordination"), collisions=2)
    seen = []
    animate_rally(res, tmp_path / "a.gif", progress=lambda d, t, s: seen.append((d, t, s)))
    assert seen[-1][0] == seen[-1][1] and {s for _, _, s in seen} == {"frames"}
    assert [d for d, _, _ in seen] == sorted(d for d, _, _ in seen)
