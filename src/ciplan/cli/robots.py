"""``ciplan robots`` (the shipped robots) and ``ciplan robot import`` (a robot file from a URDF).

pinocchio is imported only when ``robot import`` runs (see ``ciplan.robots.urdf_import``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from ciplan.cli._app import app, console, robot_app, run_state
from ciplan.cli._paths import output_file
from ciplan.errors import InputError


def robots_markdown() -> str:
    """The shipped robots as a Markdown table, from their robot files (docs/robots.md)."""
    import numpy as np

    from ciplan.robots import load_robot, shipped_robots
    from ciplan.robots.urdf_import import ERD_ROBOTS

    lines = ["| name | robot | mass kg | inertia diag kg·m² | CoM height m | f_N max N | "
             "v max horizontal / vertical m/s | min swing s | foot frames LH, RH, LF, RF |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name in shipped_robots():
        robot = load_robot(name)
        frames = ", ".join(f"`{frame}`" for frame in ERD_ROBOTS[name].feet.values()) \
            if name in ERD_ROBOTS else "—"
        lines.append(
            f"| `{name}` | {robot.description.split(';')[0]} | {robot.mass:.2f} | "
            + ", ".join(f"{v:.3f}" for v in np.diag(robot.inertia_matrix))
            + f" | {robot.nominal_base_height:.3f} | {robot.max_normal_force:.0f} | "
            f"{robot.max_foot_velocity:.2f} / {robot.max_foot_vertical_velocity:.2f} | "
            f"{robot.min_swing_duration:.3f} | {frames} |")
    return "\n".join(lines) + "\n"


@app.command("robots")
def robots_command(
    as_markdown: Annotated[bool, typer.Option(
        "--markdown", help="a Markdown table (the one in docs/robots.md)")] = False,
):
    """List the shipped robots with mass, inertia and nominal stance (sources below)."""
    import numpy as np

    from ciplan.robots import load_robot, shipped_robots

    if as_markdown:
        typer.echo(robots_markdown(), nl=False)
        return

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
    console.print("sources:\n  " + "\n  ".join(sources), highlight=False)


def _parse_feet(text: str | None) -> dict[str, str] | None:
    if not text:
        return None
    feet = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise InputError(f"--feet: expected LH=frame,RH=frame,LF=frame,RF=frame, got '{text}'")
        feet[key.strip()] = value.strip()
    return feet


@robot_app.command("import")
def import_command(
    context: typer.Context,
    robot: Annotated[str, typer.Argument(
        metavar="ROBOT",
        help="an example-robot-data quadruped (anymal_c, anymal_b, hyq, go1) or a .urdf path")],
    out: Annotated[Path, typer.Option("--out", "-o", metavar="FILE",
                                      help="robot TOML file to write")],
    name: Annotated[str | None, typer.Option(
        metavar="NAME", help="robot name (default: the input's)")] = None,
    srdf: Annotated[Path | None, typer.Option(
        metavar="FILE", help="SRDF with the standing state (default: the robot's own; for a "
        "URDF without one, the standing pose comes from inverse kinematics)")] = None,
    state: Annotated[str, typer.Option(
        metavar="NAME", help="SRDF reference configuration")] = "standing",
    base_height: Annotated[float | None, typer.Option(
        "--base-height", metavar="HEIGHT", help="without an SRDF: height of the base above the "
        "ground when standing, m (default: legs at 85 % of their length)")] = None,
    feet: Annotated[str | None, typer.Option(
        metavar="FRAMES", help="foot frames of the URDF, LH=frame,RH=frame,LF=frame,RF=frame "
        "(needed for a URDF path)")] = None,
    description: Annotated[str | None, typer.Option(
        metavar="TEXT", help="one-line description")] = None,
    mu: Annotated[float, typer.Option(metavar="MU", help="friction coefficient")] = 0.7,
    max_normal_force: Annotated[float | None, typer.Option(
        metavar="FORCE",
        help="normal force limit per foot, N (default: from joint efforts)")] = None,
    max_foot_velocity: Annotated[float | None, typer.Option(
        metavar="SPEED",
        help="foot speed limit per axis, m/s (default: from joint speeds)")] = None,
):
    """Derive a robot's SRB parameters from its URDF and write them as a robot TOML file."""
    from ciplan.extras import require_extra

    require_extra("robots", "ciplan robot import")
    from ciplan.robots.urdf_import import derive_robot, write_robot

    for label, value in (("--mu", mu), ("--max-normal-force", max_normal_force),
                         ("--max-foot-velocity", max_foot_velocity)):
        if value is not None and not value > 0:
            raise InputError(f"{label} must be positive, got {value:g}")
    output_file(out, "--out", (".toml",), "robot file")
    derivation = derive_robot(robot, name=name, srdf=srdf, feet=_parse_feet(feet), state=state,
                              description=description, mu=mu,
                              max_normal_force=max_normal_force,
                              max_foot_velocity=max_foot_velocity, base_height=base_height)
    write_robot(derivation, out)
    run_state(context).written.append(str(out))
    result = derivation.robot
    console.print(f"wrote {out}: {result.name}, {result.mass:.2f} kg, CoM height "
                  f"{result.nominal_base_height:.3f} m, leg length "
                  f"{derivation.leg_length:.3f} m", highlight=False, soft_wrap=True)
