"""The project's own error types.

Every error a user can meet derives from :class:`CiplanError`; the command line turns it into
a one-line message and a non-zero exit code (2 for bad input, 1 for a failed plan).
"""


class CiplanError(Exception):
    """Base class of all errors raised on purpose by ciplan."""

    exit_code = 1


class InputError(CiplanError):
    """Bad input from the user: unknown robot, malformed config, invalid goal (exit code 2)."""

    exit_code = 2


class PlanFileError(InputError):
    """A file that is not a readable plan of a supported format version."""


class UnreachableGoalError(InputError):
    """A goal that the pre-check proves impossible before any solve."""


class SolveError(CiplanError):
    """A stage of the planner did not produce a feasible result."""
