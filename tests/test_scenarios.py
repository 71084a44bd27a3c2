"""Scenario TOML files: the shipped set, the schema, and one-line errors (exit 2)."""

import subprocess
import sys

import pytest

from bimanual.rally.scenarios import PAPER_ORDER, ScenarioError, load_scenario, scenario_names

GOOD = """
name = "mine"
collisions = 5
horizon = 10
margin = 0.03
attention_dims = 4
[coordination]
enabled = true
margin = 0.03
centering = 1.0
[left]
damping = 1.0
control_penalty = 1.0
position = 0.0
velocity = 0.0
[right]
damping = 1.0
control_penalty = 1.0
position = 0.0
velocity = 0.0
[ball]
position = 0.0
velocity = 0.03
toward = "right"
"""


def test_shipped_scenarios_in_paper_order():
    assert scenario_names() == list(PAPER_ORDER)
    base = load_scenario("strong-coordination")
    for name in PAPER_ORDER:
        cfg = load_scenario(name)
        # all from the same initial conditions (paper §V-C)
        assert (cfg.ball_position, cfg.ball_velocity, cfg.toward) == (
            base.ball_position, base.ball_velocity, base.toward)
        assert (cfg.left.position, cfg.left.velocity, cfg.right.position,
                cfg.right.velocity) == (base.left.position, base.left.velocity,
                                        base.right.position, base.right.velocity)


def test_shipped_scenarios_are_the_calibrated_set():
    """Issue 10 item 3: the shipped files carry the calibrated values kept with their
    calibration.json, and say where they came from."""
    from importlib import resources

    from bimanual.studies.calibrate import calibrated_record, calibrated_scenarios
    from bimanual.studies.single_collision import load_example

    rec = calibrated_record()
    assert [load_scenario(n) for n in PAPER_ORDER] == calibrated_scenarios()
    for name in PAPER_ORDER:
        text = resources.files("bimanual.rally").joinpath(
            "scenarios", f"{name}.toml").read_text("utf-8")
        comment = " ".join(line.lstrip("#").strip() for line in text.splitlines()
                           if line.startswith("#"))
        assert "calibrated by `bimanual calibrate` to Table II" in comment
        assert f"Shipped: the fit {rec['folder']} of `bimanual calibrate --study`" in comment
        assert f"(reading {rec['reading']['name']}, workspace {rec['settings']['limit']:g} m," \
            in comment and f"seed {rec['seed']}," in comment
        assert "docs/calibration.md" in comment
    single = rec["single_collision"]["parameters"]
    for name in ("easy", "hard"):
        task = load_example(name)
        assert task.damping == single["damping"]["value"]
        assert task.ball_position == single[f"{name}.ball.position"]["value"]
        assert task.ball_velocity == single[f"{name}.ball.velocity"]["value"]


def test_paper_parameters():
    assert load_scenario("low-centering").centering == 0.73
    assert load_scenario("high-centering").centering == 0.55
    lo, hi = load_scenario("low-asymmetry"), load_scenario("high-asymmetry")
    # the paper's differences 1 and 3 per time unit (per step, or per second under the
    # calibration's time-unit reading: docs/calibration.md)
    from bimanual.studies.calibrate import calibrated_record, record_reading

    reading = record_reading(calibrated_record())
    assert lo.left.damping - lo.right.damping == pytest.approx(reading.difference(
        "low-asymmetry")) == pytest.approx(1.0 * reading.time_unit)
    assert hi.left.damping - hi.right.damping == pytest.approx(3.0 * reading.time_unit)
    assert not load_scenario("no-coordination").coordination
    assert load_scenario("weak-coordination").coordination_margin > load_scenario(
        "strong-coordination").coordination_margin


def test_user_file(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text(GOOD)
    cfg = load_scenario(str(p))
    assert cfg.name == "mine" and cfg.collisions == 5


@pytest.mark.parametrize("edit, key", [
    (("damping = 1.0", "damping = -1.0", 1), "left.damping"),
    (("collisions = 5", "collisions = \"five\""), "collisions"),
    (("toward = \"right\"", "toward = \"up\""), "ball.toward"),
    (("horizon = 10", "horizon = 10\nspin = 3"), "spin"),
    (("attention_dims = 4", "attention_dims = 12"), "attention_dims"),
    (("margin = 0.03", "margin = nan", 1), "margin"),
    (("centering = 1.0", "centering = true"), "coordination.centering"),
])
def test_bad_key_is_named(tmp_path, edit, key):
    text = GOOD.replace(*edit) if len(edit) == 2 else GOOD.replace(edit[0], edit[1], edit[2])
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError, match=f"'{key}'"):
        load_scenario(str(p))
    run = subprocess.run([sys.executable, "-m", "bimanual.cli", "rally", str(p)],
                         capture_output=True, text=True)
    assert run.returncode == 2
    assert len(run.stderr.strip().splitlines()) == 1 and key in run.stderr
    assert "Traceback" not in run.stderr


def test_unknown_scenario_and_bad_toml(tmp_path):
    with pytest.raises(ScenarioError, match="unknown scenario"):
        load_scenario("nope")
    p = tmp_path / "broken.toml"
    p.write_text("name = ")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(str(p))


def test_misspellings_get_the_closest_name_or_key(tmp_path):
    with pytest.raises(ScenarioError, match=r"did you mean 'strong-coordination'\?"):
        load_scenario("strong-coordinaton")
    with pytest.raises(ScenarioError) as nothing_close:
        load_scenario("zzzz")
    assert "did you mean" not in str(nothing_close.value)
    p = tmp_path / "typo.toml"
    p.write_text(GOOD.replace("[left]\ndamping", "[left]\ndampng"))
    with pytest.raises(ScenarioError, match=r"key 'left.dampng': unknown key "
                                            r"\(did you mean 'left.damping'\?\)"):
        load_scenario(p)
    p.write_text(GOOD.replace('toward = "right"', 'toward = "rihgt"'))
    with pytest.raises(ScenarioError, match=r"key 'ball.toward': must be 'left' or 'right', "
                                            r"got 'rihgt' \(did you mean 'right'\?\)"):
        load_scenario(p)


@pytest.mark.parametrize(("edit", "expected"), [
    (("horizon = 10", 'horizon = "10"'), "key 'horizon': must be an integer in 2..5000, got '10'"),
    (("horizon = 10", "horizon = 4.5"), "key 'horizon': must be an integer in 2..5000, got 4.5"),
    (("enabled = true", 'enabled = "yes"'),
     "key 'coordination.enabled': must be true or false, got 'yes'"),
    (("name = \"mine\"\n", "name = \"mine\"\nleft = 3\n", "[left]\n"),
     "key 'left': must be a table of keys (damping, control_penalty, position, velocity)"),
    (("margin = 0.03\nattention_dims", "margin = [0.03]\nattention_dims"),
     "key 'margin': must be a finite number > 0, got [0.03]"),
])
def test_toml_errors_in_our_words(tmp_path, edit, expected):
    """What a value must be, in the words of the file formats (not pydantic's "Input should
    be a valid integer")."""
    p = tmp_path / "bad.toml"
    text = GOOD.replace(*edit[:2])
    if len(edit) == 3:  # the table the edit replaced by a value
        head, _, tail = text.partition(edit[2])
        text = head + tail.partition("[")[1] + tail.partition("[")[2]
    p.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(p)
    msg = str(err.value)
    assert expected in msg and "Input should" not in msg and "\n" not in msg
