"""The ``ciplan`` command line (Typer).

Each command is a thin wrapper over the Python API. Errors of the project's own types become
one line on stderr and an exit code (2: bad input, 1: failed plan or check); ``--debug``
shows the traceback instead.
"""

from __future__ import annotations

import contextlib
import errno
import importlib
import os
import signal
import sys
import threading
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich import box
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from ciplan._atomic import check_writable
from ciplan.errors import CiplanError, InputError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Contact-implicit motion planning for legged robots.")
robot_app = typer.Typer(help="Robot parameter files.", no_args_is_help=True)
app.add_typer(robot_app, name="robot")
console = Console()
error_console = Console(stderr=True)
_state: dict = {"debug": False, "interrupted": False, "written": []}


@contextlib.contextmanager
def _interruptible():
    """Ctrl-C during a solve: remember it, and raise KeyboardInterrupt as Python would.

    CasADi catches the KeyboardInterrupt raised inside IPOPT and returns a failed solve
    ("NonIpopt_Exception_Thrown") instead, so the planner would go on with its next stage;
    the event lets the plan command stop at the next stage boundary and lets ``main`` tell
    an interruption from a failed solve.
    """
    event = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield event
        return

    def handler(signum, frame):
        event.set()
        _state["interrupted"] = True
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield event
    finally:
        signal.signal(signal.SIGINT, previous)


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
        "--save-infeasible", help="also save a plan that fails verification (marked as such)")] = False,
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
    # every output path is checked before the (long) solve, not after it
    check_writable(out, "plan file")
    if report is not None:
        if report.suffix.lower() not in (".html", ".htm"):
            raise InputError(f"--report {report}: expected a file name ending in .html")
        check_writable(report, "report")
    goal_tuple = (goal[0], goal[1], None if free_yaw else (0.0 if yaw is None else yaw))
    started = time.perf_counter()
    with _interruptible() as interrupted, console.status("planning") as status:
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
    from ciplan.verify import VerificationReport

    verification = VerificationReport.from_dict(result.verification)  # the planner's verdict
    console.print(verification.table())
    console.print(f"total wall time {time.perf_counter() - started:.1f} s")
    if result.status != "verified":
        failed = ", ".join(f"{c.name} ({c.value:.2g} {c.unit} at {c.where})"
                           for c in verification.failed())
        if save_infeasible:
            result.save(out)
            _state["written"].append(str(out))
            error_console.print(f"plan FAILED verification ({failed}); saved anyway to {out}, "
                                "marked failed_verification")
        else:
            error_console.print(f"plan FAILED verification: {failed}; nothing saved "
                                "(--save-infeasible saves it marked as failed)")
        raise typer.Exit(1)
    result.save(out)
    _state["written"].append(str(out))
    console.print(f"[green]verified plan written to {out}[/]")
    if report is not None:
        from ciplan.viz.report import write_report

        write_report(result, report)
        _state["written"].append(str(report))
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


def _interrupted_message() -> str:
    written = _state["written"]
    if written:
        return ("interrupted (Ctrl-C): stopped after writing " + ", ".join(written)
                + "; nothing else was written")
    return "interrupted (Ctrl-C): no output file was written or changed"


def _click_exception_types() -> tuple[tuple, tuple, tuple]:
    """(exit, usage error, abort) exception types of Typer's click (vendored or not)."""
    exits, usage_errors, aborts = [typer.Exit], [], [getattr(typer, "Abort", KeyboardInterrupt)]
    for name in ("typer._click.exceptions", "click.exceptions"):
        try:
            module = importlib.import_module(name)
        except ImportError:
            continue
        exits += [module.Exit] if hasattr(module, "Exit") else []
        usage_errors += [module.ClickException] if hasattr(module, "ClickException") else []
        aborts += [module.Abort] if hasattr(module, "Abort") else []
    return tuple(exits), tuple(usage_errors), tuple(aborts)


def _usage_error(error) -> None:
    """Typer's own rendering of a usage error (bad option, missing argument)."""
    try:
        from typer import rich_utils

        rich_utils.rich_format_error(error)
    except Exception:  # noqa: BLE001 - a Typer without it: click's plain rendering
        error.show()


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _goal_yaw_as_option(args: list[str]) -> list[str]:
    """Accept ``--goal X Y YAW`` as well as ``--goal X Y --yaw YAW`` (click options take a
    fixed number of values, so a third number after ``--goal`` becomes ``--yaw``)."""
    if "--goal" not in args:
        return args
    i = args.index("--goal")
    values = args[i + 1:i + 4]
    if len(values) == 3 and all(_is_number(v) for v in values):
        if "--yaw" in args or "--free-yaw" in args:
            raise InputError("the yaw is given twice: as the third number of --goal and by "
                             "--yaw/--free-yaw")
        return args[:i + 3] + ["--yaw"] + args[i + 3:]
    return args


def main(argv: Optional[list[str]] = None) -> None:
    """Entry point: run the app, turning every error into a one-line message and an exit code.

    * the project's errors (:class:`CiplanError`): ``error: <message>``, exit code 2 for bad
      input (:class:`InputError` and its subclasses), 1 otherwise;
    * usage errors (unknown option, value of the wrong type): Typer's message, exit code 2;
    * Ctrl-C (SIGINT): ``interrupted (Ctrl-C): ...``, exit code 130, in every command (Typer
      and click would turn it into exit code 130 without a word, or "Aborted!" with 1);
    * an operating-system error no command anticipated (``OSError``): one line, exit code 2;
    * any other exception is a bug: one line asking to rerun with ``--debug``, exit code 1.

    ``ciplan --debug COMMAND ...`` shows the traceback instead of the one-line message.
    """
    exits, usage_errors, aborts = _click_exception_types()
    _state.update(debug=False, interrupted=False, written=[])
    args = sys.argv[1:] if argv is None else list(argv)
    command = typer.main.get_command(app)
    try:
        args = _goal_yaw_as_option(args)
        with command.make_context("ciplan", args) as context:
            command.invoke(context)
        code = 0
    except exits as exit_:
        code = exit_.exit_code
    except usage_errors as error:
        _usage_error(error)
        code = error.exit_code
    except (KeyboardInterrupt, *aborts):
        if _state["debug"]:
            raise
        error_console.print(_interrupted_message(), highlight=False, soft_wrap=True)
        code = 130
    except CiplanError as error:
        if _state["debug"]:
            raise
        if _state["interrupted"]:  # a solve stopped by Ctrl-C, reported as a failed stage
            error_console.print(_interrupted_message(), highlight=False, soft_wrap=True)
            code = 130
        else:
            error_console.print(f"[bold red]error:[/] {escape(str(error))}", highlight=False,
                                soft_wrap=True)
            code = error.exit_code
    except OSError as error:
        if _state["debug"]:
            raise
        if error.errno == errno.EPIPE:  # output piped into a reader that stopped (e.g. head)
            sys.stderr = open(os.devnull, "w")
            sys.exit(1)
        where = f" {error.filename}" if error.filename else ""
        error_console.print("[bold red]error:[/] " + escape(
            f"cannot access{where}: {(error.strerror or str(error)).lower()}"),
            highlight=False, soft_wrap=True)
        code = 2
    except Exception as error:  # noqa: BLE001 - the last resort: one line, not a traceback
        if _state["debug"]:
            raise
        text = " ".join(str(error).split())[:300]
        error_console.print("[bold red]internal error:[/] " + escape(
            f"{type(error).__name__}: {text} (a bug in ciplan; rerun as 'ciplan --debug ...' "
            "for the traceback and report it)"), highlight=False, soft_wrap=True)
        code = 1
    sys.exit(code)


if __name__ == "__main__":
    main()
