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

from ciplan.errors import CiplanError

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


# Commands of other modules register here: each module exposes ``register(app)`` that adds
# its commands, with its heavy imports inside the command functions (keep startup fast).
# (one line per module, e.g. ``from ciplan.verify import register as _r; _r(app)``)
from ciplan.verify import register as _r; _r(app)  # noqa: E402, E702
from ciplan.robots.commands import register as _r; _r(app)  # noqa: E402, E702
from ciplan.viz.commands import register as _r; _r(app)  # noqa: E402, E702
from ciplan.sim.commands import register as _r; _r(app)  # noqa: E402, E702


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
