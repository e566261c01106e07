"""``ciplan verify``: the independent checks of a plan file."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from ciplan.cli._app import PlanArgument, app, console


@app.command("verify")
def verify_command(
    plan: PlanArgument,
    json_output: Annotated[bool, typer.Option("--json",
                                              help="print the report as JSON")] = False,
    quiet: Annotated[bool, typer.Option(
        "--quiet", "-q", help="print only the one-line verdict")] = False,
):
    """Check a plan independently: dynamics, contact, friction, limits, goal, modes.

    Exit code 0 when every check passes, 1 when any fails, 2 for an unreadable file.
    """
    from ciplan.plan import load_plan
    from ciplan.verify import verify

    report = verify(load_plan(plan))
    if json_output:
        typer.echo(json.dumps(report.to_dict(), indent=2))
    elif quiet:
        typer.echo(report.summary_line())
    else:
        console.print(report.table())
        console.print("gait (contact from forces):", highlight=False)
        console.print(report.gait["diagram"], highlight=False)
        if "diagram_from_modes" in report.gait:
            steps = report.gait["modes_disagree_steps"]
            console.print(f"modes disagree with forces in {steps} foot-steps; "
                          "gait from modes:", highlight=False)
            console.print(report.gait["diagram_from_modes"], highlight=False)
        console.print("info (not judged): " + ", ".join(
            f"{key} = {value:.3g}" if isinstance(value, float) else f"{key} = {value}"
            for key, value in report.info.items() if key != "rk4_note"), highlight=False)
        style = "bold green" if report.passed else "bold red"
        console.print(f"[{style}]{report.summary_line()}[/]", highlight=False)
    raise typer.Exit(0 if report.passed else 1)
