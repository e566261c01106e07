"""``ciplan plan``: goal -> discovery, refinement, verification -> plan file."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich import box
from rich.markup import escape
from rich.table import Table

from ciplan._atomic import check_writable
from ciplan.cli._app import app, console, error_console, interruptible, run_state
from ciplan.errors import InputError
from ciplan.extras import require_extra

_SHORT_STATUS = {
    "Solve_Succeeded": "converged", "Solved_To_Acceptable_Level": "acceptable",
    "Maximum_Iterations_Exceeded": "iteration cap", "Maximum_WallTime_Exceeded": "time cap",
    "Infeasible_Problem_Detected": "infeasible", "Restoration_Failed": "restoration failed",
}
"""IPOPT return statuses as short words for the terminal (the plan file keeps IPOPT's own)."""


def _stage_table(stages: list[dict]) -> Table:
    table = Table(title="stages (times in s)", box=box.SIMPLE_HEAD, collapse_padding=True,
                  pad_edge=False)
    for column in ("solve", "status", "it", "build", "solve", "objective"):
        table.add_column(column, no_wrap=True)
    table.add_column("worst violation [where]")
    for stage in stages:
        worst = max(stage["violations"].items(), key=lambda item: item[1]["value"],
                    default=("-", {"value": 0.0, "where": ""}))
        table.add_row(stage["name"], _SHORT_STATUS.get(stage["status"], stage["status"]),
                      str(stage["iterations"]), f"{stage['build_time']:.1f}",
                      f"{stage['solve_time']:.1f}", f"{stage['objective']:.4g}",
                      f"{worst[1]['value']:.1e} {escape(worst[0])} [{escape(worst[1]['where'])}]")
    return table


@app.command("plan")
def plan_command(
    goal: Annotated[tuple[float, float], typer.Option(
        "--goal", metavar="X Y [YAW]", help="goal base position at the end of the horizon, m, "
        "and optionally the yaw, rad (the same as --yaw)")] = (1.0, 0.0),
    yaw: Annotated[Optional[float], typer.Option(
        help="goal yaw, rad (default 0; use --free-yaw to leave it free)")] = None,
    free_yaw: Annotated[bool, typer.Option("--free-yaw", help="do not command the yaw")] = False,
    horizon: Annotated[float, typer.Option(help="duration of the motion, s")] = 2.0,
    robot: Annotated[str, typer.Option(help="shipped robot name or robot TOML file")] = "anymal_c",
    config: Annotated[Optional[Path], typer.Option(help="planner settings TOML file")] = None,
    seed: Annotated[int, typer.Option(help="seed of the initial-guess noise")] = 0,
    out: Annotated[Path, typer.Option(help="plan file to write (.npz)")] = Path("plan.npz"),
    save_infeasible: Annotated[bool, typer.Option(
        "--save-infeasible",
        help="also save a plan that fails verification (marked as such)")] = False,
    report: Annotated[Optional[Path], typer.Option(help="also write an HTML report here")] = None,
    simulate: Annotated[bool, typer.Option(
        "--simulate", help="track the plan in MuJoCo afterwards (needs the sim extra)")] = False,
    gait: Annotated[str, typer.Option(
        help="'discover' (the method) or a fixed gait for MR alone: 'trot'")] = "discover",
):
    """Plan a motion to a goal: discovery, refinement, verification; writes the plan file."""
    import time

    from ciplan.pipeline import plan as make_plan
    from ciplan.transcription.nlp import set_iteration_listener
    from ciplan.verify import gait_ascii

    if yaw is not None and free_yaw:
        raise InputError("--yaw and --free-yaw contradict each other")
    if seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {seed}")
    # every output path and optional extra is checked before the (long) solve, not after it
    if simulate:
        require_extra("sim", "ciplan plan --simulate")
    check_writable(out, "plan file")
    if report is not None:
        if report.suffix.lower() not in (".html", ".htm"):
            raise InputError(f"--report {report}: expected a file name ending in .html")
        check_writable(report, "report")
        require_extra("viz", "ciplan plan --report")
    goal_tuple = (goal[0], goal[1], None if free_yaw else (0.0 if yaw is None else yaw))
    started = time.perf_counter()
    with interruptible() as interrupted, console.status("planning") as status:
        def progress(message: str) -> None:
            if interrupted.is_set():  # the solver swallowed the Ctrl-C: stop at the next stage
                raise KeyboardInterrupt
            status.update(f"[{time.perf_counter() - started:6.1f} s] {message}")
            console.log(message)

        def iteration(name: str, count: int, objective: float, infeasibility: float) -> None:
            status.update(f"[{time.perf_counter() - started:6.1f} s] {name}: iteration {count}, "
                          f"objective {objective:.4g}, infeasibility {infeasibility:.1e}")

        set_iteration_listener(iteration)
        try:
            result = make_plan(goal_tuple, robot=robot, horizon=horizon, config=config,
                               seed=seed, gait=gait, progress=progress)
        finally:
            set_iteration_listener(None)
        if interrupted.is_set():
            raise KeyboardInterrupt
    console.print(_stage_table(result.stages))
    contact = result.contact > 0.5
    console.print("gait (█ stance, · swing):")
    console.print(gait_ascii(contact, result.t), highlight=False)
    from ciplan.verify import verify

    verification = verify(result)
    console.print(verification.table())
    console.print(f"total wall time {time.perf_counter() - started:.1f} s")
    if result.status != "verified":
        failed = ", ".join([f"{c.name} ({c.value:.2g} {c.unit} at {c.where})"
                            for c in verification.failed()]
                           + [f"mode constraint: {text}" for text in
                              result.settings.get("mode_constraint_violations", [])])
        if save_infeasible:
            result.save(out)
            run_state.written.append(str(out))
            error_console.print(f"plan FAILED verification ({failed}); saved anyway to {out}, "
                                "marked failed_verification")
        else:
            error_console.print(f"plan FAILED verification: {failed}; nothing saved "
                                "(--save-infeasible saves it marked as failed)")
        raise typer.Exit(1)
    result.save(out)
    run_state.written.append(str(out))
    console.print(f"[green]verified plan written to {out}[/]")
    if report is not None:
        from ciplan.viz.report import write_report

        write_report(result, report)
        run_state.written.append(str(report))
        console.print(f"report written to {report}")
    if simulate:
        from ciplan.sim import simulate as track

        tracking = track(result, robot=robot)
        console.print(tracking.table())
        if not tracking.success:
            raise typer.Exit(1)
