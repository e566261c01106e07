"""The ``ciplan`` command line (Typer).

Each command is a thin wrapper over the Python API. Errors of the project's own types become
one line on stderr and an exit code (2: bad input, 1: failed plan or check); ``--debug``
shows the traceback instead.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table

from ciplan.errors import CiplanError, InputError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Contact-implicit motion planning for legged robots.")
robot_app = typer.Typer(help="Robot parameter files.", no_args_is_help=True)
app.add_typer(robot_app, name="robot")
console = Console()
error_console = Console(stderr=True)
_state = {"debug": False}


@app.callback()
def _options(debug: Annotated[bool, typer.Option("--debug", help="show tracebacks")] = False):
    _state["debug"] = debug


@app.command("robots")
def robots_command():
    """List the shipped robots with mass, inertia and nominal stance (sources below)."""
    import numpy as np

    from ciplan.robots import load_robot, shipped_robots

    table = Table(title="shipped robots (SRB parameters from their URDF)", box=None,
                  pad_edge=False, header_style="bold underline")
    for column in ("name", "mass\nkg", "Ixx Iyy Izz\nkg·m²", "CoM h\nm", "stance\nL×W m", "μ",
                   "f_N\nN", "v max\nm/s", "swing\nmin s"):
        table.add_column(column, no_wrap=True)
    sources = []
    for name in shipped_robots():
        robot = load_robot(name)
        feet = robot.nominal_feet
        length = feet[2:, 0].mean() - feet[:2, 0].mean()
        width = feet[[0, 2], 1].mean() - feet[[1, 3], 1].mean()
        table.add_row(name, f"{robot.mass:.2f}",
                      " ".join(f"{v:#.3g}" for v in np.diag(robot.inertia_matrix)),
                      f"{robot.nominal_base_height:.3f}", f"{length:.2f}×{width:.2f}",
                      f"{robot.mu:g}", f"{robot.max_normal_force:.0f}",
                      f"{robot.max_foot_velocity:.2f}", f"{robot.min_swing_duration:.3f}")
        sources.append(f"{name}: {robot.source or 'unknown'}")
    console.print(table)
    console.print("sources:\n  " + "\n  ".join(sources), highlight=False, soft_wrap=True)


def _stage_table(stages: list[dict]) -> Table:
    table = Table(title="stages")
    for column in ("stage", "solve", "status", "iter", "build s", "solve s", "objective",
                   "worst violation"):
        table.add_column(column)
    for stage in stages:
        worst = max(stage["violations"].items(), key=lambda item: item[1]["value"],
                    default=("-", {"value": 0.0, "where": ""}))
        table.add_row(stage["stage"], stage["name"], stage["status"], str(stage["iterations"]),
                      f"{stage['build_time']:.1f}", f"{stage['solve_time']:.1f}",
                      f"{stage['objective']:.4g}",
                      f"{worst[1]['value']:.1e} {worst[0]} [{worst[1]['where']}]")
    return table


@app.command("plan")
def plan_command(
    goal: Annotated[tuple[float, float], typer.Option(
        "--goal", metavar="X Y", help="goal base position at the end of the horizon, m")] = (1.0, 0.0),
    yaw: Annotated[Optional[float], typer.Option(
        help="goal yaw, rad (default 0; use --free-yaw to leave it free)")] = None,
    free_yaw: Annotated[bool, typer.Option("--free-yaw", help="do not command the yaw")] = False,
    horizon: Annotated[float, typer.Option(help="duration of the motion, s")] = 2.0,
    robot: Annotated[str, typer.Option(help="shipped robot name or robot TOML file")] = "anymal_c",
    config: Annotated[Optional[Path], typer.Option(help="planner settings TOML file")] = None,
    seed: Annotated[int, typer.Option(help="seed of the initial-guess noise")] = 0,
    out: Annotated[Path, typer.Option(help="plan file to write (.npz)")] = Path("plan.npz"),
    save_infeasible: Annotated[bool, typer.Option(
        "--save-infeasible", help="also save a plan that fails verification (marked as such)")] = False,
    report: Annotated[Optional[Path], typer.Option(help="also write an HTML report here")] = None,
    simulate: Annotated[bool, typer.Option(
        "--simulate", help="track the plan in MuJoCo afterwards (needs the sim extra)")] = False,
):
    """Plan a motion to a goal: discovery, refinement, verification; writes the plan file."""
    import time

    from ciplan.pipeline import plan as make_plan
    from ciplan.verify import gait_ascii

    if yaw is not None and free_yaw:
        raise InputError("--yaw and --free-yaw contradict each other")
    goal_tuple = (goal[0], goal[1], None if free_yaw else (0.0 if yaw is None else yaw))
    started = time.perf_counter()
    with console.status("planning") as status:
        def progress(message: str) -> None:
            status.update(f"[{time.perf_counter() - started:6.1f} s] {message}")
            console.log(message)

        result = make_plan(goal_tuple, robot=robot, horizon=horizon, config=config, seed=seed,
                           progress=progress)
    console.print(_stage_table(result.stages))
    contact = result.contact > 0.5
    console.print("gait (█ stance, · swing):")
    console.print(gait_ascii(contact, result.t), highlight=False)
    from ciplan.verify import verify

    verification = verify(result)
    console.print(verification.table())
    console.print(f"total wall time {time.perf_counter() - started:.1f} s")
    if not verification.passed:
        failed = ", ".join(f"{c.name} ({c.value:.2g} {c.unit} at {c.where})"
                           for c in verification.failed())
        if save_infeasible:
            result.save(out)
            error_console.print(f"plan FAILED verification ({failed}); saved anyway to {out}, "
                                "marked failed_verification")
        else:
            error_console.print(f"plan FAILED verification: {failed}; nothing saved "
                                "(--save-infeasible saves it marked as failed)")
        raise typer.Exit(1)
    result.save(out)
    console.print(f"[green]verified plan written to {out}[/]")
    if report is not None:
        from ciplan.viz.report import write_report

        write_report(result, report)
        console.print(f"report written to {report}")
    if simulate:
        from ciplan.sim import simulate as track

        tracking = track(result, robot=robot)
        console.print(tracking.table())
        if not tracking.success:
            raise typer.Exit(1)


# Commands of other modules register here: each module exposes ``register(app)`` that adds
# its commands, with its heavy imports inside the command functions (keep startup fast).
# (one line per module, e.g. ``from ciplan.verify import register as _r; _r(app)``)
from ciplan.verify import register as _r; _r(app)  # noqa: E402, E702
from ciplan.robots.commands import register as _r; _r(app)  # noqa: E402, E702
from ciplan.viz.commands import register as _r; _r(app)  # noqa: E402, E702
from ciplan.sim.commands import register as _r; _r(app)  # noqa: E402, E702
from ciplan.batch import register as _r; _r(app)  # noqa: E402, E702


def main(argv: Optional[list[str]] = None) -> None:
    """Entry point: run the app, turning the project's errors into one-line messages.

    Usage errors are Typer's own (exit code 2); Ctrl-C ends with exit code 130.
    """
    try:
        app(args=argv, prog_name="ciplan")
    except CiplanError as error:
        if _state["debug"]:
            raise
        error_console.print(f"[bold red]error:[/] {error}", highlight=False, soft_wrap=True)
        sys.exit(error.exit_code)
    except KeyboardInterrupt:
        error_console.print("interrupted: no output file was written or changed")
        sys.exit(130)


if __name__ == "__main__":
    main()
