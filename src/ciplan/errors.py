"""The project's own error types.

Every error a user can meet derives from :class:`CiplanError`; the command line turns it into
a one-line message and a non-zero exit code (2 for bad input, 1 for a failed plan). The
messages are listed, with what to do about each, in ``docs/errors.md``.
"""

from __future__ import annotations


class CiplanError(Exception):
    """Base class of all errors raised on purpose by ciplan."""

    exit_code = 1


class InputError(CiplanError):
    """Bad input from the user: unknown robot, malformed config, invalid goal (exit code 2)."""

    exit_code = 2


class PlanFileError(InputError):
    """A file that is not a readable plan of a supported format version."""


class OutputError(InputError):
    """An output path that cannot be written (a folder, a missing or read-only folder, a full
    disk); nothing was written or changed at that path (exit code 2)."""


class UnreachableGoalError(InputError):
    """A goal that the pre-check proves impossible before any solve."""


class SolveError(CiplanError):
    """A stage of the planner did not produce a feasible result."""


def short_repr(value, limit: int = 60) -> str:
    """``repr(value)`` on one line, cut to about ``limit`` characters (for error messages)."""
    try:
        text = repr(value)
    except Exception:  # noqa: BLE001 - a failing repr must not hide the real error
        text = f"<{type(value).__name__}>"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _field_part(part) -> str:
    """A key of the location of a validation error, quoted when it is not a plain name."""
    if isinstance(part, str) and part and part.isprintable() and part.strip() == part:
        return part
    return short_repr(part, 30)


def validation_message(error, origin: str, model=None, reference: str = "",
                       moved: dict[str, str] | None = None) -> str:
    """One line naming the first invalid field of a pydantic ``ValidationError`` and its value.

    ``origin: field 'solver.tolerance': Input should be a finite number (got nan)``; the value
    is left out when it is a whole table (a dict), and cut when it is long. An unknown key of
    ``model`` (the validated pydantic model class) reads ``origin: unknown key
    'solver.max_iteration' (did you mean 'solver.max_iterations'?)``, followed by
    ``reference`` (where every known key is listed); a key of an earlier version that
    ``moved`` (old dotted key → new) names reads ``... unknown key 'discovery.w_yaw' (moved to
    'costs.w_yaw')``.
    """
    problems = error.errors(include_url=False)
    if not problems:
        return f"{origin}: invalid ({error.title})"
    first = problems[0]
    field = ".".join(_field_part(part) for part in first.get("loc", ())) or "(top level)"
    if model is not None and first.get("type") == "extra_forbidden":
        from ciplan.settings_reference import suggestion

        hint = suggestion(model, tuple(first.get("loc", ())), moved or {})
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        return f"{origin}: unknown key '{field}'{hint}{more}{reference}"
    value = first.get("input")
    shown = "" if isinstance(value, dict) else f" (got {short_repr(value)})"
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return f"{origin}: field '{field}': {first.get('msg', 'invalid')}{shown}{more}"
