"""``ciplan polish``: polish an SRB plan on the full robot (``ciplan plan --polish`` too)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ciplan.cli._app import PlanArgument, app, console, run_state
from ciplan.cli._paths import output_file


def polish_and_verify(plan, swing_clearance: float | None = None, show: bool = True):
    """The plan polished on the full robot and verified (status and verdict set)."""
    from dataclasses import replace

    from ciplan.extras import require_extra

    require_extra("sim", "polishing")  # pinocchio, example-robot-data and the URDF reading
    from ciplan.polish import PolishSettings, polish_plan
    from ciplan.verify import verify

    settings = PolishSettings()
    if swing_clearance is not None:
        settings = replace(settings, swing_clearance=swing_clearance)
    if show:
        console.print("polishing on the full robot ...")
    polished = polish_plan(plan, settings)
    report = verify(polished)
    polished.status = "verified" if report.passed else "failed_verification"
    polished.verification = report.to_dict()
    if show:
        stats = polished.stages[-1]
        console.print(f"polish: {stats['return_status']}, {stats['iterations']} iterations, "
                      f"{stats['rk4_substeps']} RK4 substeps, {stats['wall_time']:.1f} s")
        console.print(report.table())
    return polished


@app.command("polish")
def polish_command(
    context: typer.Context,
    plan_file: PlanArgument,
    out: Annotated[Path, typer.Option(metavar="FILE", help="polished plan file to write "
                                      "(.npz; may be PLAN itself)")],
    swing_clearance: Annotated[float | None, typer.Option(
        "--swing-clearance", metavar="M", help="least mid-swing foot height above the "
        "terrain, m [default: 0.05]")] = None,
    save_infeasible: Annotated[bool, typer.Option(
        "--save-infeasible", help="also save a polished plan that fails verification")] = False,
):
    """Polish PLAN on the robot's URDF (full kinematics and dynamics, its contact schedule
    fixed) and verify it; writes joint trajectories and torques into the plan file.

    Exit code 0 for a verified polished plan, 1 when it fails verification, 2 for bad input.
    """
    from ciplan.errors import InputError
    from ciplan.plan import load_plan

    if swing_clearance is not None and not swing_clearance >= 0:
        raise InputError(f"--swing-clearance must be ≥ 0 m, got {swing_clearance}")
    output_file(out, "--out", (".npz",), "plan file")
    plan = load_plan(plan_file)
    polished = polish_and_verify(plan, swing_clearance)
    if polished.status == "verified" or save_infeasible:
        polished.save(out)
        run_state(context).written.append(str(out))
        console.print(f"polished plan ({polished.status}) written to {out}", highlight=False,
                      soft_wrap=True)
    else:
        console.print("the polished plan fails verification; nothing written "
                      "(--save-infeasible writes it marked as failed)")
    if polished.status != "verified":
        raise typer.Exit(1)
