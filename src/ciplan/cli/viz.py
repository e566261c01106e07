"""``ciplan plot``, ``ciplan view`` and ``ciplan report``: figures, 3D viewer, HTML report.

Heavy imports (Matplotlib, Plotly) happen inside the commands, so ``ciplan --help`` stays fast.
An unreadable plan file raises :class:`ciplan.errors.PlanFileError` (exit code 2); an output
path that cannot be written raises :class:`ciplan.errors.InputError` (exit code 2).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from ciplan.cli._app import app
from ciplan.errors import InputError
from ciplan.extras import require_extra

PlanArgument = Annotated[Path, typer.Argument(help="plan file (.npz) written by ciplan")]


def _check_output_file(path: Path, suffixes: tuple[str, ...] = (".html", ".htm")) -> Path:
    if path.exists() and path.is_dir():
        raise InputError(f"--out {path}: is a folder, expected a file name")
    if path.suffix.lower() not in suffixes:
        raise InputError(f"--out {path}: expected a file ending in {' or '.join(suffixes)}")
    return path


def _writing(action, target: Path):
    try:
        return action()
    except (PermissionError, IsADirectoryError, NotADirectoryError, FileExistsError) as error:
        raise InputError(f"cannot write {target}: {error.strerror or error}") from None


@app.command("plot")
def plot_command(
    plan: PlanArgument,
    out: Annotated[Path, typer.Option("--out", "-o", help="folder for the figures")] = Path(
        "figures"),
    fmt: Annotated[Optional[list[str]], typer.Option(
        "--format", help="file format to write, repeatable: png, svg, pdf "
                         "[default: png and svg]")] = None,
):
    """Draw the plan's figures (gait, complementarity, forces, base, feet, top view)."""
    from ciplan.plan import load_plan

    fmt = fmt or ["png", "svg"]

    allowed = {"png", "svg", "pdf"}
    bad = [f for f in fmt if f.lower() not in allowed]
    if bad:
        raise InputError(f"--format {bad[0]}: choose from {', '.join(sorted(allowed))}")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    loaded = load_plan(plan)
    from ciplan.viz.figures import write_figures

    paths = _writing(lambda: write_figures(loaded, out, tuple(f.lower() for f in fmt)), out)
    for path in paths:
        typer.echo(str(path))

@app.command("view")
def view_command(
    plan: PlanArgument,
    out: Annotated[Path, typer.Option("--out", "-o", help="HTML file to write")] = Path(
        "plan.html"),
    force_scale: Annotated[float, typer.Option(
        "--force-scale", help="length of the drawn contact forces, mm per N")] = 1.0,
):
    """Write an animated 3D view of the plan as a self-contained HTML page (offline)."""
    from ciplan.plan import load_plan

    require_extra("viz", "ciplan view")
    _check_output_file(out)
    if not force_scale > 0:
        raise InputError(f"--force-scale {force_scale}: must be positive")
    loaded = load_plan(plan)
    from ciplan.viz.viewer import write_viewer_html

    _writing(lambda: write_viewer_html(loaded, out, force_scale=force_scale / 1000.0), out)
    typer.echo(str(out))

@app.command("report")
def report_command(
    plan: PlanArgument,
    out: Annotated[Path, typer.Option("--out", "-o", help="HTML file to write")] = Path(
        "report.html"),
):
    """Write one self-contained HTML report: stage and verifier tables, figures, 3D view."""
    from ciplan.plan import load_plan

    require_extra("viz", "ciplan report")
    _check_output_file(out)
    loaded = load_plan(plan)
    from ciplan.viz.report import write_report

    _writing(lambda: write_report(loaded, out), out)
    typer.echo(str(out))
