"""CLI help, the scenarios command, rally --animate, the shipped example and the version."""

from __future__ import annotations

import json
import tomllib
from importlib import metadata, resources
from pathlib import Path

import pytest
from typer.testing import CliRunner

import bimanual
from bimanual.cli import app
from bimanual.rally.scenarios import load_scenario, scenario_names

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("command", ["sweep", "rally", "reproduce", "bench", "track",
                                     "calibrate", "scenarios"])
def test_help_keeps_brackets_and_has_no_bool_metavar(command):
    res = runner.invoke(app, [command, "--help"], terminal_width=120)
    assert res.exit_code == 0, res.output
    assert "<bool>" not in res.output
    if command == "sweep":
        assert "[default: <sweep name>-sweep]" in res.output
        assert "[random]" in res.output
        assert "[default: the first two]" in res.output


def test_scenarios_json_lists_every_shipped_scenario():
    res = runner.invoke(app, ["scenarios", "--json"])
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)
    assert [r["name"] for r in rows] == scenario_names()
    assert all(r["description"] == load_scenario(r["name"]).description for r in rows)
    assert all(r["file"] == f"{r['name']}.toml" for r in rows)


def test_scenarios_show_prints_the_file():
    res = runner.invoke(app, ["scenarios", "show", "strong-coordination"])
    assert res.exit_code == 0, res.output
    text = (resources.files("bimanual.rally.scenarios") / "strong-coordination.toml").read_text()
    assert res.stdout == text
    assert tomllib.loads(res.stdout)["name"] == "strong-coordination"


def test_scenarios_show_unknown_is_one_line_exit_2():
    res = runner.invoke(app, ["scenarios", "show", "nope"])
    assert res.exit_code == 2
    assert res.stderr.count("\n") == 1 and "nope" in res.stderr
    assert "strong-coordination" in res.stderr  # names what is allowed


def test_scenarios_plain_list_still_works():
    res = runner.invoke(app, ["scenarios"], terminal_width=200)
    assert res.exit_code == 0
    assert all(n in res.stdout for n in scenario_names())


def test_rally_animate_says_where_it_wrote(tmp_path):
    gif = tmp_path / "r.gif"
    res = runner.invoke(app, ["rally", "strong-coordination", "--collisions", "2", "--json",
                              "--animate", str(gif)])
    assert res.exit_code == 0, res.output
    assert gif.is_file() and gif.stat().st_size > 1000
    assert f"wrote {gif}" in res.stderr
    json.loads(res.stdout)  # stdout stays pure JSON


def test_example_scenario_is_valid_and_documented():
    path = ROOT / "src" / "bimanual" / "examples" / "my-scenario.toml"
    cfg = load_scenario(path)
    assert cfg.name == "my-scenario"
    text = path.read_text()
    assert text.count("#") > 20  # commented line by line
    assert "examples/my-scenario.toml" in (ROOT / "README.md").read_text()


def test_version_is_defined_once():
    assert metadata.version("bimanual") == bimanual.__version__
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in pyproject["project"]
    assert "version" in pyproject["project"]["dynamic"]
    res = runner.invoke(app, ["--version"])
    assert res.stdout.strip() == f"bimanual {bimanual.__version__}"


def test_no_document_refers_outside_the_repository():
    # reading notes live in docs/reading-notes.md; nothing points at the notes file or the
    # folder outside the repository (the strings are split so this test does not match them)
    outside_notes, outside_dir = "PAPER_" + "NOTES", "../" + "shared"
    checked = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")),
               *sorted((ROOT / "src" / "bimanual").rglob("*.toml"))]
    for path in checked:
        text = path.read_text(encoding="utf-8")
        assert outside_notes not in text and outside_dir not in text, path
    notes = (ROOT / "docs" / "reading-notes.md").read_text()
    for n in range(1, 13):
        assert f"### {n}. " in notes
