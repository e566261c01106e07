"""``ciplan plan``: goal -> discovery, refinement, verification -> plan file."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from ciplan.cli._app import RunState, app, console, error_console, run_state
from ciplan.cli._paths import output_file
from ciplan.errors import InputError
from ciplan.extras import require_extra

_SHORT_STATUS = {
    "Solve_Succeeded": "converged", "Solved_To_Acceptable_Level": "acceptable",
    "Maximum_Iterations_Exceeded": "iteration cap", "Maximum_WallTime_Exceeded": "time cap",
    "Infeasible_Problem_Detected": "infeasible", "Restoration_Failed": "restoration failed",
}
"""IPOPT return statuses as short words for the terminal (the plan file keeps IPOPT's own)."""


START_NAMES = {"discovery": "MD → MR", "periodic": "MR from the periodic guess",
               "fixed_gait": "MR with the fixed gait", "trot": "MR with a fixed trot"}
"""How each start of the retry policy is called on the terminal."""


def _attempt_title(record: dict) -> str:
    start = START_NAMES.get(record["start"], record["start"])
    verdict = "verified" if record["status"] == "verified" else "failed verification"
    return f"attempt {record['attempt'] + 1}: {start}, seed {record['seed']}: {verdict}"


def _stage_table(stages: list[dict], title: str = "stages") -> Table:
    """The stages' solver figures; fits 80 columns (the violation wraps, it is not cut)."""
    table = Table(title=f"{title} (times in s)", box=None, pad_edge=False,
                  padding=(0, 1, 0, 0), header_style="bold underline")
    # the solve's name wraps too, so that the violation keeps a readable width beside a long
    # name and status ("MR (modes fixed, footholds held)", "restoration failed")
    table.add_column("solve", overflow="fold", min_width=12)
    for column in ("status", "it", "build", "solve", "objective"):
        table.add_column(column, no_wrap=True)
    table.add_column("worst violation [where]", overflow="fold", min_width=24)
    for stage in stages:
        worst = max(stage["violations"].items(), key=lambda item: item[1]["value"],
                    default=("-", {"value": 0.0, "where": ""}))
        table.add_row(stage["name"], _SHORT_STATUS.get(stage["status"], stage["status"]),
                      str(stage["iterations"]), f"{stage['build_time']:.1f}",
                      f"{stage['solve_time']:.1f}", f"{stage['objective']:.4g}",
                      escape(f"{worst[1]['value']:.1e} {worst[0]} [{worst[1]['where']}]"))
    return table


@app.command("plan")
def plan_command(
    context: typer.Context,
    goal: Annotated[tuple[float, float], typer.Option(
        "--goal", metavar="X Y [YAW]", help="goal base position at the end of the horizon, m, "
        "and optionally the yaw, rad (the same as --yaw)")] = (1.0, 0.0),
    yaw: Annotated[float | None, typer.Option(
        metavar="RAD", help="goal yaw, rad (default 0; use --free-yaw to leave it free)")] = None,
    free_yaw: Annotated[bool, typer.Option("--free-yaw", help="do not command the yaw")] = False,
    horizon: Annotated[float, typer.Option(metavar="S", help="duration of the motion, s")] = 2.0,
    robot: Annotated[str, typer.Option(
        metavar="NAME|FILE", help="shipped robot name or robot TOML file")] = "anymal_c",
    config: Annotated[Path | None, typer.Option(
        metavar="FILE", help="planner settings TOML file (ciplan config --defaults)")] = None,
    seed: Annotated[int, typer.Option(metavar="N", help="seed of the initial-guess noise")] = 0,
    out: Annotated[Path, typer.Option(
        metavar="FILE", help="plan file to write (.npz)")] = Path("plan.npz"),
    save_infeasible: Annotated[bool, typer.Option(
        "--save-infeasible",
        help="also save a plan that fails verification (marked as such)")] = False,
    report: Annotated[Path | None, typer.Option(
        metavar="FILE", help="also write an HTML report here")] = None,
    simulate: Annotated[bool, typer.Option(
        "--simulate", help="track the plan in MuJoCo afterwards (needs the sim extra)")] = False,
    polish: Annotated[bool, typer.Option(
        "--polish", help="polish the verified plan on the full robot (ciplan polish) and "
        "write the polished plan")] = False,
    gait: Annotated[str, typer.Option(
        metavar="NAME", help="'discover' (the method) or a fixed gait for MR alone: "
        "'trot'")] = "discover",
    terrain: Annotated[str, typer.Option(
        metavar="NAME|FILE", help="a built-in terrain (flat, block, stairs, gap, slope, "
        "v_trough, towr_chimney, towr_chimney_lr) or a terrain TOML file")] = "flat",
    as_json: Annotated[bool, typer.Option(
        "--json", help="print the outcome as JSON on stdout (no progress, no tables)")] = False,
    quiet: Annotated[bool, typer.Option(
        "--quiet", "-q", help="no progress and no tables: only the outcome and errors")] = False,
):
    """Plan a motion to a goal: discovery, refinement, verification; writes the plan file.

    Exit code 0 for a verified plan, 1 when it fails verification, 2 for bad input.
    """
    import json
    import time


    if yaw is not None and free_yaw:
        raise InputError("--yaw and --free-yaw contradict each other")
    if seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {seed}")
    # every output path and optional extra is checked before the (long) solve, not after it
    if simulate or polish:
        require_extra("sim", "ciplan plan --simulate/--polish")
    output_file(out, "--out", (".npz",), "plan file")
    if report is not None:
        output_file(report, "--report", (".html", ".htm"), "report")
        require_extra("viz", "ciplan plan --report")
    from ciplan.terrain import load_terrain

    terrain_model = load_terrain(terrain)  # a bad terrain file stops here, before any solve
    replacing = out.exists()
    goal_tuple = (goal[0], goal[1], None if free_yaw else (0.0 if yaw is None else yaw))
    started = time.perf_counter()
    show = not (as_json or quiet)
    state = run_state(context)
    result = _run_planner(goal_tuple, dict(robot=robot, horizon=horizon, config=config,
                                           seed=seed, gait=gait, terrain=terrain_model), show,
                          started, state)
    from ciplan.verify import VerificationReport

    verification = VerificationReport.from_dict(result.verification)  # the planner's verdict
    if show:
        _print_tables(result, verification)
        console.print(f"total wall time {time.perf_counter() - started:.1f} s")
    if polish and result.status == "verified":
        from ciplan.cli.polish import polish_and_verify

        result = polish_and_verify(result, show=show)
    verified = result.status == "verified"
    saved = verified or save_infeasible
    if saved:
        result.save(out)
        state.written.append(str(out))
    if as_json:
        typer.echo(json.dumps({
            "status": result.status, "plan_file": str(out) if saved else None,
            "wall_time": time.perf_counter() - started, "goal": result.goal,
            "robot": result.robot.get("name"), "verification": verification.to_dict(),
            "attempts": [{k: v for k, v in a.items() if k != "stages"}
                         for a in result.attempts]}, indent=2))
    if not verified:
        _explain_failure(result, out if saved else None, horizon)
        raise typer.Exit(1)
    if not as_json:
        again = " (replacing the file that was there)" if replacing else ""
        console.print(f"[green]verified plan written to {out}[/]{again}", highlight=False,
                      soft_wrap=True)
    if report is not None:
        from ciplan.viz.report import write_report

        write_report(result, report)
        state.written.append(str(report))
        if not as_json:
            console.print(f"report written to {report}", highlight=False, soft_wrap=True)
    if simulate:
        from ciplan.sim import simulate as track

        tracking = track(result)  # on the plan's own robot entry (an imported robot too)
        if not as_json:
            console.print(tracking.table())
        if not tracking.success:
            raise typer.Exit(1)


def _run_planner(goal: tuple, options: dict, show: bool, started: float, state: RunState):
    """The planner with a live status line (and one log line per stage) when ``show``.

    Ctrl-C: the planner's own handler raises KeyboardInterrupt (``main`` reports it); the run
    state records it, so that a solve error caused by it is reported as the interruption.
    """
    import contextlib
    import time

    from ciplan.pipeline import Planner

    with console.status("planning") if show else contextlib.nullcontext() as status:
        def progress(message: str) -> None:
            if show:
                status.update(f"[{time.perf_counter() - started:6.1f} s] {message}")
                console.log(message, highlight=False)

        def iteration(name: str, count: int, objective: float, infeasibility: float) -> None:
            if show:
                status.update(f"[{time.perf_counter() - started:6.1f} s] {name}: iteration "
                              f"{count}, objective {objective:.4g}, infeasibility "
                              f"{infeasibility:.1e}")

        planner = Planner(progress=progress, iterations=iteration)
        try:
            return planner.plan(goal, **options)
        finally:
            state.interrupted = state.interrupted or planner.interrupted


def _print_tables(result, verification) -> None:
    from ciplan.verify import gait_ascii

    attempts = result.attempts or []
    if len(attempts) > 1:
        for record in attempts:
            console.print(_stage_table(record["stages"], _attempt_title(record)))
    else:
        console.print(_stage_table(result.stages))
    console.print("gait (█ stance, · swing):")
    console.print(gait_ascii(result.contact > 0.5, result.t), highlight=False)
    console.print(verification.table())


def _explain_failure(result, saved_to: Path | None, horizon: float) -> None:
    """Why each attempt failed, what was (not) saved, and what to try."""
    from ciplan.pipeline import attempt_failures

    attempts = result.attempts or []
    lines = [f"plan FAILED verification after {len(attempts)} attempt"
             f"{'s' if len(attempts) != 1 else ''}; " + (
                 f"saved anyway to {saved_to}, marked failed_verification" if saved_to else
                 "nothing saved (--save-infeasible saves it marked as failed)")]
    for record in attempts:
        lines.append(f"  {_attempt_title(record)}: "
                     + "; ".join(attempt_failures(record) or ["(no check named)"]))
    lines.append(f"try: a longer --horizon (now {horizon:g} s), another --seed, or more "
                 "attempts (solver.retries in a --config file; 'ciplan config --defaults' "
                 "lists every setting)")
    error_console.print("\n".join(lines), highlight=False, soft_wrap=True, markup=False)
