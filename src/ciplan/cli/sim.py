"""``ciplan simulate``: track a plan file on the full robot in MuJoCo (MuJoCo is imported
only when the command runs)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from ciplan.cli._app import PlanArgument, app, console, run_state


@app.command("simulate")
def simulate_command(
    context: typer.Context,
    plan_file: PlanArgument,
    robot: Annotated[str | None, typer.Option(
        "--robot", metavar="NAME", help="robot (shipped name or robot file) whose MuJoCo "
        "model is simulated [default: the plan's robot]")] = None,
    video: Annotated[Path | None, typer.Option(
        "--video", metavar="FILE", help="write a video from a tracking camera (.mp4 or "
        ".gif)")] = None,
    settings_file: Annotated[Path | None, typer.Option(
        "--settings", metavar="FILE",
        help="TOML file of simulation settings (see docs/simulation.md)")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the report as JSON")] = False,
):
    """Track PLAN with a whole-body controller on the robot's URDF in MuJoCo.

    Exits with 1 when the tracking fails (fall, body contact, tracking error, slip or
    goal missed), 2 on bad input.
    """
    import tomllib

    from ciplan.errors import InputError
    from ciplan.extras import require_extra
    from ciplan.plan import load_plan

    require_extra("sim", "ciplan simulate")
    from ciplan.sim import SimSettings, simulate
    from ciplan.sim.model import locate_description
    from ciplan.sim.render import check_video_path
    from ciplan.sim.run import plan_robot

    if video is not None:
        check_video_path(video, "--video")
    settings = SimSettings()
    if settings_file is not None:
        try:
            settings = SimSettings.from_dict(tomllib.loads(settings_file.read_text()))
        except (OSError, tomllib.TOMLDecodeError, TypeError) as error:
            raise InputError(f"{settings_file}: {error}") from None
    plan = load_plan(plan_file)
    locate_description(plan_robot(plan, robot))  # no MuJoCo model: exit 2 before the work
    report = simulate(plan, robot=robot, video=video, settings=settings)
    if report.video:
        run_state(context).written.append(report.video)
    if as_json:
        typer.echo(json.dumps(report.to_dict(), indent=2))
    else:
        console.print(report.table())
        if video is not None and report.video is None:
            console.print(f"[yellow]rendering {report.rendering}[/]")
    if not report.success:
        raise typer.Exit(code=1)
