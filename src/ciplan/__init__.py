"""ciplan: contact-implicit motion planning for legged robots.

    >>> import ciplan
    >>> plan = ciplan.plan(goal=(1.0, 0.0, 0.0), robot="anymal_c", horizon=2.0)
    >>> ciplan.verify(plan).passed
"""

__version__ = "0.1.0"

from ciplan.errors import CiplanError, InputError, PlanFileError, SolveError  # noqa: E402
from ciplan.plan import Plan, load_plan  # noqa: E402
from ciplan.robots import Robot, load_robot, shipped_robots  # noqa: E402


def __getattr__(name):
    # Heavy pieces (CasADi problem building) load on first use.
    if name == "plan":
        from ciplan.pipeline import plan

        return plan
    if name == "verify":
        from ciplan.verify import verify

        return verify
    raise AttributeError(name)


__all__ = ["CiplanError", "InputError", "Plan", "PlanFileError", "Robot", "SolveError",
           "load_plan", "load_robot", "plan", "shipped_robots", "verify"]
