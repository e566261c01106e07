"""``ciplan verify``: the command of the verifier (registered by ``ciplan.cli``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from ciplan.verify.checks import verify


def register(app) -> None:
    """Add ``ciplan verify PLAN [--json]`` to the Typer app."""

    @app.command("verify")
    def verify_command(
        plan: Annotated[Path, typer.Argument(metavar="PLAN", help="plan file (.npz) to check")],
        json_output: Annotated[bool, typer.Option("--json",
                                                  help="print the report as JSON")] = False,
    ):
        """Check a plan independently: dynamics, contact, friction, limits, goal, modes.

        Exit code 0 when every check passes, 1 when any fails, 2 for an unreadable file.
        """
        from rich.console import Console

        from ciplan.plan import load_plan

        report = verify(load_plan(plan))
        if json_output:
            typer.echo(json.dumps(report.to_dict(), indent=2))
        else:
            console = Console()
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
