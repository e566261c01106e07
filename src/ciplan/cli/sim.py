"""``ciplan simulate``: track a plan file on the full robot in MuJoCo (MuJoCo is imported
only when the command runs)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Optional

import typer

from ciplan.cli._app import app, console


@app.command("simulate")
def simulate_command(
    plan_file: Annotated[Path, typer.Argument(metavar="PLAN", help="plan file (.npz) to track")],
    robot: Annotated[str, typer.Option("--robot", help="robot whose URDF is simulated")] =
    "anymal_c",
    video: Annotated[Optional[Path], typer.Option(
        "--video", help="write a video from a tracking camera (.mp4 or .gif)")] = None,
    settings_file: Annotated[Optional[Path], typer.Option(
        "--settings", help="TOML file of simulation settings (see docs/simulation.md)")] =
    None,
    as_json: Annotated[bool, typer.Option("--json", help="print the report as JSON")] =
    False,
):
    """Track PLAN with a whole-body controller on the robot's URDF in MuJoCo.

    Exits with 1 when the tracking fails (fall, body contact, tracking error, slip or
    goal missed), 2 on bad input.
    """
    import tomllib

    from ciplan.errors import InputError
    from ciplan.plan import load_plan
    from ciplan.extras import require_extra
    from ciplan.sim import SimSettings, simulate

    require_extra("sim", "ciplan simulate")
    if video is not None and video.suffix.lower() not in (".mp4", ".gif"):
        raise InputError(f"--video must end in .mp4 or .gif, got '{video.name}'")
    settings = SimSettings()
    if settings_file is not None:
        try:
            settings = SimSettings.from_dict(tomllib.loads(settings_file.read_text()))
        except (OSError, tomllib.TOMLDecodeError, TypeError) as error:
            raise InputError(f"{settings_file}: {error}") from None
    plan = load_plan(plan_file)
    report = simulate(plan, robot=robot, video=video, settings=settings)
    if as_json:
        typer.echo(json.dumps(report.to_dict(), indent=2))
    else:
        console.print(report.table())
        if video is not None and report.video is None:
            console.print(f"[yellow]rendering {report.rendering}[/]")
    if not report.success:
        raise typer.Exit(code=1)
