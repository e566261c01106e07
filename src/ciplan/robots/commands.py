"""``ciplan robot import``: regenerate a robot file from a URDF (see ``urdf_import``).

Registered on the ``robot`` sub-command group; pinocchio is imported only when the command
runs, so ``ciplan --help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ciplan.errors import InputError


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


def import_command(
    robot: Annotated[str, typer.Argument(
        help="an example-robot-data quadruped (anymal_c, anymal_b, hyq, go1) or a .urdf path")],
    out: Annotated[Path, typer.Option("--out", "-o", help="robot TOML file to write")],
    name: Annotated[Optional[str], typer.Option(help="robot name (default: the input's)")] = None,
    srdf: Annotated[Optional[Path], typer.Option(
        help="SRDF with the reference state (default: the robot's own)")] = None,
    state: Annotated[str, typer.Option(help="SRDF reference configuration")] = "standing",
    feet: Annotated[Optional[str], typer.Option(
        help="foot frames, LH=frame,RH=frame,LF=frame,RF=frame (needed for a URDF path)")] = None,
    description: Annotated[Optional[str], typer.Option(help="one-line description")] = None,
    mu: Annotated[float, typer.Option(help="friction coefficient")] = 0.7,
    max_normal_force: Annotated[Optional[float], typer.Option(
        help="normal force limit per foot, N (default: from joint efforts)")] = None,
    max_foot_velocity: Annotated[Optional[float], typer.Option(
        help="foot speed limit per axis, m/s (default: from joint speeds)")] = None,
):
    """Derive a robot's SRB parameters from its URDF and write them as a robot TOML file."""
    from rich.console import Console

    from ciplan.robots.urdf_import import derive_robot, write_robot

    for label, value in (("--mu", mu), ("--max-normal-force", max_normal_force),
                         ("--max-foot-velocity", max_foot_velocity)):
        if value is not None and not value > 0:
            raise InputError(f"{label} must be positive, got {value:g}")
    derivation = derive_robot(robot, name=name, srdf=srdf, feet=_parse_feet(feet), state=state,
                              description=description, mu=mu,
                              max_normal_force=max_normal_force,
                              max_foot_velocity=max_foot_velocity)
    write_robot(derivation, out)
    result = derivation.robot
    Console().print(f"wrote {out}: {result.name}, {result.mass:.2f} kg, CoM height "
                    f"{result.nominal_base_height:.3f} m, leg length "
                    f"{derivation.leg_length:.3f} m", highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``robot import`` to the ``robot`` sub-command group of the app."""
    groups = [group.typer_instance for group in app.registered_groups if group.name == "robot"]
    if not groups:
        raise RuntimeError("the app has no 'robot' sub-command group")
    groups[0].command("import")(import_command)
