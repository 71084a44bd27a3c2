"""``bimanual scenarios`` and ``bimanual rally``: the shipped scenarios (§V-C) and one
rally of the two-layer controller, as a table, JSON or an animation."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from .._safeio import OutputFile, printable
from ..io.taskio import InputError
from ..results import TABLE_II_COLLISIONS, cli_message
from ._shared import (
    SUMMARIES,
    _complete_scenario,
    _complete_shipped,
    _console,
    _epilog,
    _g,
    _printable,
    app,
    dumps,
    guarded,
)

#: seconds of Python-mode solving one ``bimanual rally`` may use while the solver is not
#: compiled (a shipped rally takes a few; compiling takes minutes)
RALLY_PYTHON_BUDGET_S = 30.0


def _scenario(name: str):
    from ..rally.juggling import juggling_names
    from ..rally.scenarios import ScenarioError, load_scenario

    try:
        return load_scenario(name, others=juggling_names())
    except ScenarioError as exc:
        raise InputError(str(exc)) from None


scenarios_app = typer.Typer(
    help="List the shipped scenarios (paper §V-C), or print one's TOML file.",
    short_help=SUMMARIES["scenarios"], epilog=_epilog("scenarios"),
    no_args_is_help=False, invoke_without_command=True, rich_markup_mode=None)
app.add_typer(scenarios_app, name="scenarios")


@scenarios_app.callback()
@guarded
def scenarios(
    ctx: typer.Context,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print the list as JSON: one object with name, description, file.")] =
    False,
) -> None:
    """List the shipped scenarios (paper §V-C); 'bimanual scenarios show NAME' prints one."""
    if ctx.invoked_subcommand is not None:
        return
    from rich.table import Table
    from rich.text import Text

    from ..rally.scenarios import load_scenario, scenario_names

    rows = [{"name": n, "description": load_scenario(n).description,
             "file": f"{n}.toml"} for n in scenario_names()]
    if as_json:
        print(dumps(rows))
        return
    table = Table(title="shipped scenarios (bimanual scenarios show NAME prints one)",
                  title_justify="left")
    for name in ("name", "description"):
        table.add_column(name)
    for row in rows:
        table.add_row(Text(row["name"]), Text(row["description"]))
    _console().print(table)


@scenarios_app.command("show", short_help=SUMMARIES["scenarios show"],
                        epilog=_epilog("scenarios show"))
@guarded
def scenarios_show(
    name: Annotated[str, typer.Argument(
        metavar="NAME", help="A shipped scenario name (see 'bimanual scenarios').",
        show_default=False, autocompletion=_complete_shipped)],
) -> None:
    """Print a shipped scenario's TOML file (copy it to make your own scenario)."""
    from ..rally.scenarios import ScenarioError, scenario_text

    try:
        text = scenario_text(name)
    except ScenarioError as exc:  # an unknown name, with the closest shipped one
        raise InputError(f"scenario: {exc}") from None
    buf = getattr(sys.stdout, "buffer", None)
    if buf is None:  # an in-process text stream (tests)
        sys.stdout.write(text)
        return
    sys.stdout.flush()  # the file as it is, in UTF-8 (the encoding of TOML) whatever the
    buf.write(text.encode("utf-8"))  # terminal's: ``> my.toml`` is an exact copy
    buf.flush()


#: the scenario argument of ``rally`` and ``stability``
_ScenarioArgument = Annotated[str, typer.Argument(
    metavar="SCENARIO_OR_FILE", help="A shipped scenario name or a TOML file.",
    show_default=False, autocompletion=_complete_scenario)]


@app.command(short_help=SUMMARIES["rally"], epilog=_epilog("rally"))
@guarded
def rally(
    scenario: _ScenarioArgument,
    collisions: Annotated[int | None, typer.Option(
        "--collisions", min=1, max=100_000, help="Override the number of collisions.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the rally as JSON.")] = False,
    animate: Annotated[str | None, typer.Option(
        "--animate", metavar="OUT.gif", help="Write an animation of the rally.")] = None,
    force: Annotated[bool, typer.Option(
        "--force", help="Replace OUT.gif even if rally did not write it.")] = False,
) -> None:
    """Simulate a multi-collision rally with the two-layer controller (paper §V-C); a
    juggling scenario (juggle-2, juggle-3, a file with [juggling]) juggles several balls."""
    from rich.table import Table

    from ..rally.juggling import is_juggling
    from ..rally.simulator import simulate_rally

    if is_juggling(scenario):
        _rally_juggling(scenario, collisions, as_json, animate, force)
        return
    cfg = _scenario(scenario)
    gif = None
    if animate is not None:  # checked before simulating; "" is an error, not "no animation"
        gif = OutputFile(animate, "rally", option="--animate", suffix=".gif", force=force)
    from ..attention.solver import python_budget

    # one rally solves 40-odd small tasks: as Python (seconds) until the solver is compiled
    with python_budget(RALLY_PYTHON_BUDGET_S):
        res = simulate_rally(cfg, collisions=collisions)
    if gif is not None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )
        from rich.text import Text

        from ..figures.animation import animate_rally

        err = Console(stderr=True)
        with Progress(TextColumn("animation {task.description}", markup=False), BarColumn(),
                      MofNCompleteColumn(), TextColumn("frames"), TimeElapsedColumn(),
                      console=err, transient=True, disable=not err.is_terminal) as bar:
            job = bar.add_task(printable(cfg.name), total=len(res.trajectory["t"]))
            with gif.writing() as tmp:
                animate_rally(res, tmp, progress=lambda done, total, stage: bar.update(
                    job, completed=done, total=total))
        err.print(Text(f"wrote {printable(animate)}"))
    if as_json:
        print(dumps(res.to_dict()))
        return
    console = _console()
    table = Table(title=_printable(f"{cfg.name}: {res.ended} ({cli_message(res.message)})"),
                  title_justify="left")
    coupled = cfg.coupling_strength != 0.0  # both inputs (docs/coupling.md)
    names = ["i", "side", "attention q_p'q_p", "q_v[N]", "q_hat", "control r u'u"]
    names += ["idle r_L u_L'u_L", "idle dx_p[N] (m)"] if coupled else []
    for name in [*names, "E (m)", "dx_p (m)", "status"]:
        table.add_column(name, justify="right")
    for c in res.collisions:
        idle = [_g(c.idle_control_cost, ".4g"), _g(c.idle_displacement, ".3g")]
        table.add_row(str(c.index), c.side, _g(c.attention_cost, ".4g"),
                      _g(c.velocity_attention, ".4g"), _g(c.estimated_next_attention, ".4g"),
                      _g(c.control_cost, ".4g"), *(idle if coupled else []),
                      _g(c.error, ".3g"), _g(c.paddle_movement, ".3g"), c.status)
    console.print(table)
    first = min(TABLE_II_COLLISIONS, len(res.collisions))
    t = res.totals(first)
    idle_sum = sum(c.idle_control_cost for c in res.collisions[:first])
    console.print(f"sums over the first {first} collisions (Table II uses "
                  f"{TABLE_II_COLLISIONS}): attention "
                  f"{_g(t['attention'], '.4g')}, control {_g(t['control'], '.4g')}"
                  + (f" (receiving hands) + {_g(idle_sum, '.4g')} (idle hands); coupling "
                     f"strength {cfg.coupling_strength:g}, idle paddle {cfg.coupling_idle}"
                     if coupled else ""))


def _rally_juggling(scenario: str, collisions: int | None, as_json: bool,
                    animate: str | None, force: bool) -> None:
    """``bimanual rally`` for a juggling scenario (docs/juggling.md): one row per hit."""
    from rich.table import Table

    from ..attention.solver import python_budget
    from ..rally.juggling import load_juggling, simulate_juggling
    from ..rally.scenarios import ScenarioError

    try:
        cfg = load_juggling(scenario)
    except ScenarioError as exc:
        raise InputError(f"scenario: {exc}") from None
    gif = None
    if animate is not None:  # checked before simulating
        gif = OutputFile(animate, "rally", option="--animate", suffix=".gif", force=force)
    with python_budget(RALLY_PYTHON_BUDGET_S):
        res = simulate_juggling(cfg, collisions=collisions)
    if gif is not None:
        from rich.console import Console
        from rich.text import Text

        from ..figures.juggling import animate_juggling

        with gif.writing() as tmp:
            animate_juggling(res, tmp)
        Console(stderr=True).print(Text(f"wrote {printable(animate)}"))
    if as_json:
        print(dumps(res.to_dict()))
        return
    console = _console()
    table = Table(title=_printable(f"{cfg.name} ({cfg.balls} balls): {res.ended} "
                                   f"({cli_message(res.message)})"), title_justify="left")
    for name in ("i", "ball", "side", "step", "attention q'q", "q_v", "q_hat",
                 "control r u'u", "E (m)", "plans", "status"):
        table.add_column(name, justify="right")
    for c in res.collisions:
        table.add_row(str(c["index"]), str(c["ball"]), c["side"], str(c["step"]),
                      _g(c["attention_cost"], ".4g"), _g(c["velocity_attention"], ".4g"),
                      _g(c["estimated_next_attention"], ".4g"), _g(c["control_cost"], ".4g"),
                      _g(c["error"], ".3g"), str(c["plans"]), c["status"])
    console.print(table)
    t = res.totals()
    console.print(f"totals: attention {_g(t['attention'], '.4g')}, control "
                  f"{_g(t['control'], '.4g')}")
