"""The ``ciplan`` command line (Typer): one module per command group, this module runs them.

Each command is a thin wrapper over the Python API. Errors of the project's own types become
one line on stderr and an exit code (2: bad input, 1: failed plan or check); ``--debug``
shows the traceback instead.
"""

from __future__ import annotations

import difflib
import errno
import importlib
import os
import sys

import typer
from rich.markup import escape

# Each command module registers its commands on ``app`` when imported (one per group).
from ciplan.cli import batch, config, plan, polish, robots, sim, verify, viz  # noqa: F401
from ciplan.cli._app import RunState, app, error_console
from ciplan.errors import CiplanError, InputError
from ciplan.extras import extra_of_module, missing_extra

__all__ = ["app", "main"]


def _interrupted_message(written: list[str]) -> str:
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
    """A usage error (unknown option, bad value, missing argument) as one line on stderr,
    with the closest option when there is one and where the help is."""
    context = getattr(error, "ctx", None)
    command = context.command_path if context is not None else "ciplan"
    message = error.format_message().rstrip(".")
    option = getattr(error, "option_name", None)
    if option is not None and context is not None:  # click's guess would be any option
        message = f"no such option {option}{_closest_option(option, context.command)}"
    error_console.print(f"error: {message}; see '{command} --help'", markup=False,
                        highlight=False, soft_wrap=True)


def _closest_option(option: str, command) -> str:
    """" (did you mean --horizon?)" for a misspelt option of ``command``, else ""."""
    names = [name for param in command.params for name in param.opts + param.secondary_opts
             if name.startswith("--")]
    close = difflib.get_close_matches(option.lstrip("-"), [n[2:] for n in names], n=1,
                                      cutoff=0.6)
    return f" (did you mean --{close[0]}?)" if close else ""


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


def _say(line: str) -> None:
    error_console.print(line, highlight=False, soft_wrap=True, markup=False)


def _missing_extra(error: BaseException) -> str | None:
    """The extra that would provide the module whose absence raised ``error``, or None."""
    return extra_of_module(error.name) if isinstance(error, ModuleNotFoundError) else None


def _unexpected_error_line(error: BaseException) -> str:
    """The one line for an exception no command anticipated: a missing extra is the user's
    to install (exit code 2), anything else is a bug in ciplan (exit code 1)."""
    extra = _missing_extra(error)
    if extra:
        return "error: " + str(missing_extra(extra, error.name.split(".")[0], "this command"))
    text = " ".join(str(error).split())[:300]
    return (f"internal error: {type(error).__name__}: {text} (a bug in ciplan; rerun as "
            "'ciplan --debug ...' for the traceback and report it)")


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the app, turning every error into a one-line message and an exit code.

    * the project's errors (:class:`CiplanError`): ``error: <message>``, exit code 2 for bad
      input (:class:`InputError` and its subclasses), 1 otherwise;
    * usage errors (unknown option, value of the wrong type): one line with the closest
      option and where the help is, exit code 2;
    * an optional extra that is not installed: one line naming it and the pip command,
      exit code 2 (the commands check their extras first; this catches the rest);
    * Ctrl-C (SIGINT): ``interrupted (Ctrl-C): ...``, exit code 130, in every command (Typer
      and click would turn it into exit code 130 without a word, or "Aborted!" with 1);
    * an operating-system error no command anticipated (``OSError``): one line, exit code 2;
    * any other exception is a bug: one line asking to rerun with ``--debug``, exit code 1.

    ``ciplan --debug COMMAND ...`` shows the traceback instead of the one-line message.
    """
    exits, usage_errors, aborts = _click_exception_types()
    state = RunState()
    args = sys.argv[1:] if argv is None else list(argv)
    command = typer.main.get_command(app)
    try:
        args = _goal_yaw_as_option(args)
        with command.make_context("ciplan", args, obj=state) as context:
            command.invoke(context)
        code = 0
    except exits as exit_:
        code = exit_.exit_code
    except usage_errors as error:
        _usage_error(error)
        code = error.exit_code
    except (KeyboardInterrupt, *aborts):
        if state.debug:
            raise
        _say(_interrupted_message(state.written))
        code = 130
    except CiplanError as error:
        if state.debug:
            raise
        if state.interrupted:  # a solve stopped by Ctrl-C, reported as a failed stage
            _say(_interrupted_message(state.written))
            code = 130
        else:
            error_console.print(f"[bold red]error:[/] {escape(str(error))}", highlight=False,
                                soft_wrap=True)
            code = error.exit_code
    except OSError as error:
        if state.debug:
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
        if state.debug:
            raise
        error_console.print(escape(_unexpected_error_line(error)), highlight=False,
                            soft_wrap=True)
        code = 2 if _missing_extra(error) else 1
    sys.exit(code)

