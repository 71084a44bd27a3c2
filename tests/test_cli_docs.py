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


def _parse_example(args: list[str]) -> None:
    """Parse ``bimanual ARGS`` as the shell would hand it over, without running it (click's
    parser: the copy typer bundles or click itself)."""
    import typer

    ctx = typer.main.get_command(app).make_context("bimanual", list(args))
    while hasattr(ctx.command, "resolve_command"):  # a group: its command, then that's args
        words = [*getattr(ctx, "_protected_args", getattr(ctx, "protected_args", [])),
                 *ctx.args]
        if not words:  # a group invoked without a command (bimanual scenarios)
            return
        name, sub, rest = ctx.command.resolve_command(ctx, words)
        ctx = sub.make_context(name, rest, parent=ctx)


def test_every_command_has_examples_that_parse():
    import shlex

    from bimanual.cli._shared import EXAMPLES

    commands = ["track", "rally", "stability", "reproduce", "sweep", "calibrate", "bench",
                "scenarios", "scenarios show"]
    assert sorted(EXAMPLES) == sorted(commands)
    for command in commands:
        res = runner.invoke(app, [*command.split(), "--help"], terminal_width=80)
        assert res.exit_code == 0, res.output
        tail = res.output.split("Examples:")[1]
        shown = [ln.strip() for ln in tail.splitlines() if ln.strip().startswith("bimanual ")]
        assert len(shown) == len(EXAMPLES[command]) >= 1, command
        for line in shown:
            assert len(line) + 4 <= 80, line  # the help's indent included
            words = shlex.split(line.partition(" > ")[0])[1:]  # without a redirection
            assert words[:len(command.split())] == command.split(), line
            _parse_example(words)
    with pytest.raises(Exception, match="No such option"):  # the parse check can fail
        _parse_example(["rally", "strong-coordination", "--no-such-option"])


def test_command_summaries_are_whole_at_80_columns():
    from bimanual.cli._shared import SUMMARIES

    res = runner.invoke(app, ["--help"], terminal_width=80)
    listing = res.output.split("Commands:")[1]
    for command in ("track", "rally", "stability", "reproduce", "sweep", "calibrate", "bench",
                    "scenarios"):
        line = next(ln for ln in listing.splitlines() if ln.split()[:1] == [command])
        assert line.split(None, 1)[1] == SUMMARIES[command], line  # not cut ("...")


def test_shell_completion(tmp_path):
    import os
    import subprocess
    import sys

    res = runner.invoke(app, ["--help"])
    assert "--install-completion" in res.output and "--show-completion" in res.output
    script = subprocess.run([sys.executable, "-m", "bimanual.cli", "--show-completion", "bash"],
                            capture_output=True, text=True, timeout=120)
    assert script.returncode == 0 and "_BIMANUAL_COMPLETE" in script.stdout, script.stderr
    (tmp_path / "mine.toml").write_text("")
    (tmp_path / "notes.txt").write_text("")

    def complete(words: str) -> list[str]:
        env = {**os.environ, "_BIMANUAL_COMPLETE": "complete_bash", "COMP_WORDS": words,
               "COMP_CWORD": str(len(words.split()) - 1)}
        run = subprocess.run([sys.executable, "-m", "bimanual.cli"], env=env, cwd=tmp_path,
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        return run.stdout.split()

    assert complete("bimanual sta") == ["stability"]
    assert complete("bimanual rally strong") == ["strong-coordination"]
    assert complete("bimanual rally m") == ["mine.toml"]  # a scenario file, not notes.txt
    assert complete("bimanual scenarios show we") == ["weak-coordination"]
    assert complete("bimanual sweep surv") == ["survival"]


def test_rally_json_has_totals():
    res = runner.invoke(app, ["rally", "strong-coordination", "--collisions", "14", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    cs = data["collisions"]
    assert len(cs) == 14 and data["survived"] == sum(c["status"] == "optimal" for c in cs)
    for key, n in (("all", 14), ("first_12", 12)):
        t = data["totals"][key]
        assert t["collisions"] == n
        assert t["attention"] == pytest.approx(sum(c["attention_cost"] for c in cs[:n]),
                                               rel=1e-12)
        assert t["control"] == pytest.approx(sum(c["control_cost"] for c in cs[:n]), rel=1e-12)


@pytest.mark.parametrize(("argv", "expected"), [
    (["rally", "strong-coordination", "--collisions", "0"], "'--collisions': must be >= 1, got 0"),
    (["rally", "strong-coordination", "--collisions", "abc"],
     "'--collisions': must be an integer, got abc"),
    (["rally", "strong-coordination", "--collisions=1.5"],
     "'--collisions': must be an integer, got 1.5"),
    (["stability", "weak-coordination", "--grid", "500"], "'--grid': must be <= 200, got 500"),
    (["bench", "--tasks", ""], "'--tasks': must be an integer, got ''"),
])
def test_bad_option_values_in_our_words(argv, expected):
    from helpers import run_main

    code, out, err = run_main(*argv)
    assert code == 2 and out == "", (code, out)
    assert expected in err and "Input should" not in err and err.count("\n") == 1, err


def test_tables_written_to_a_file_have_no_trailing_blanks():
    """Off a terminal rich pads a table's title to the table's width; a file kept them."""
    example = ROOT / "src" / "bimanual" / "examples" / "tasks.jsonl"
    for args in (["scenarios"], ["rally", "strong-coordination", "--collisions", "3"],
                 ["track", str(example)]):
        res = runner.invoke(app, args)
        assert res.exit_code == 0, res.output
        lines = res.stdout.splitlines()
        assert len(lines) > 4 and lines[1].startswith("┏")  # a title, then the table
        assert [ln for ln in lines if ln != ln.rstrip()] == [], args
