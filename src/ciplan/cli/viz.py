"""``ciplan plot``, ``ciplan view`` and ``ciplan report``: figures, 3D viewer, HTML report.

An unreadable plan file raises :class:`ciplan.errors.PlanFileError` (exit code 2); an output
path that cannot be written raises :class:`ciplan.errors.OutputError` (exit code 2).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ciplan.cli._app import PlanArgument, app
from ciplan.cli._paths import output_file, output_folder
from ciplan.errors import InputError
from ciplan.extras import require_extra
from ciplan.viz.robot_meshes import TRIANGLE_BUDGET

HTML = (".html", ".htm")
FORMATS = ("png", "svg", "pdf")


def _writing(action, target: Path):
    try:
        return action()
    except (PermissionError, IsADirectoryError, NotADirectoryError, FileExistsError) as error:
        raise InputError(f"cannot write {target}: {error.strerror or error}") from None


@app.command("plot")
def plot_command(
    plan: PlanArgument,
    out: Annotated[Path, typer.Option("--out", "-o", metavar="DIR",
                                      help="folder for the figures")] = Path("figures"),
    fmt: Annotated[list[str] | None, typer.Option(
        "--format", metavar="FORMAT", help="file format to write, repeatable: png, svg, pdf "
                                           "[default: png and svg]")] = None,
):
    """Draw the plan's figures (gait, complementarity, forces, base, feet, top view)."""
    from ciplan.plan import load_plan

    formats = [f.lower() for f in fmt or ["png", "svg"]]
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        raise InputError(f"--format {bad[0]}: choose from {', '.join(FORMATS)}")
    output_folder(out, "--out")
    loaded = load_plan(plan)
    from ciplan.viz.figures import write_figures

    for path in _writing(lambda: write_figures(loaded, out, tuple(formats)), out):
        typer.echo(str(path))


@app.command("view")
def view_command(
    plan: PlanArgument,
    out: Annotated[Path, typer.Option("--out", "-o", metavar="FILE",
                                      help="HTML file to write")] = Path("plan.html"),
    force_scale: Annotated[float, typer.Option(
        "--force-scale", metavar="MM_PER_N",
        help="length of the drawn contact forces, mm per N")] = 1.0,
    triangles: Annotated[int, typer.Option(
        "--triangles", metavar="N",
        help="triangle budget of the robot's meshes (the page grows with it)")] = TRIANGLE_BUDGET,
):
    """Write an animated 3D view of the plan as a self-contained HTML page (offline)."""
    from ciplan.plan import load_plan

    require_extra("viz", "ciplan view")
    output_file(out, "--out", HTML, "3D view")
    if not force_scale > 0:
        raise InputError(f"--force-scale {force_scale}: must be positive")
    if triangles < 100:
        raise InputError(f"--triangles {triangles}: must be at least 100")
    loaded = load_plan(plan)
    from ciplan.viz.viewer import BOX_AND_STICKS, viewer_figure, write_figure_html

    figure = viewer_figure(loaded, force_scale=force_scale / 1000.0, triangle_budget=triangles)
    _writing(lambda: write_figure_html(figure, out), out)
    note = figure.layout.meta["robot_drawing"]
    if note.startswith(BOX_AND_STICKS):
        typer.echo(f"note: {note}", err=True)
    typer.echo(str(out))


@app.command("report")
def report_command(
    plan: PlanArgument,
    out: Annotated[Path, typer.Option("--out", "-o", metavar="FILE",
                                      help="HTML file to write")] = Path("report.html"),
):
    """Write one self-contained HTML report: stage and verifier tables, figures, 3D view."""
    from ciplan.plan import load_plan

    require_extra("viz", "ciplan report")
    output_file(out, "--out", HTML, "report")
    loaded = load_plan(plan)
    from ciplan.viz.report import write_report

    _writing(lambda: write_report(loaded, out), out)
    typer.echo(str(out))
