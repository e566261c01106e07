"""The Typer application every command module registers on, and what the commands share.

Heavy imports (CasADi, Matplotlib, Plotly, MuJoCo, Dask) happen inside the command functions,
so ``ciplan --help`` stays fast.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,
                  help="Contact-implicit motion planning for legged robots.")
robot_app = typer.Typer(help="Robot parameter files.", no_args_is_help=True)
app.add_typer(robot_app, name="robot")

# Conventions of every command: placeholders are upper-case words (PLAN, FILE, DIR, S); a
# boolean option is a flag that takes no value (``--json``, ``--quiet``); the help is
# click's plain layout, which fits 80 columns and shows flags as flags.
PlanArgument = Annotated[Path, typer.Argument(metavar="PLAN",
                                              help="plan file (.npz) written by ciplan")]


@dataclass
class RunState:
    """What one run of ``ciplan`` remembers across the command and the error handler."""

    debug: bool = False
    interrupted: bool = False
    written: list[str] = field(default_factory=list)


def run_state(context: typer.Context) -> RunState:
    """The state of this run: made by :func:`ciplan.cli.main` and handed to every command
    through the Typer context (a fresh one when a test invokes the app directly)."""
    return context.ensure_object(RunState)


def _print_version(requested: bool) -> None:
    if requested:
        from ciplan import __version__

        typer.echo(f"ciplan {__version__}")
        raise typer.Exit(0)


@app.callback()
def _options(
    context: typer.Context,
    debug: Annotated[bool, typer.Option("--debug", help="show tracebacks")] = False,
    version: Annotated[bool, typer.Option(
        "--version", callback=_print_version, is_eager=True,
        help="print the version and exit")] = False,
):
    run_state(context).debug = debug


console = Console(log_path=False)
"""stdout (Rich looks up ``sys.stdout`` at each write, so captured output works)."""
error_console = Console(stderr=True)
