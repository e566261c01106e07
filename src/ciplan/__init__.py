"""ciplan: contact-implicit motion planning for legged robots.

    >>> import ciplan
    >>> plan = ciplan.plan(goal=(1.0, 0.0, 0.0), robot="anymal_c", horizon=2.0)
    >>> ciplan.verify(plan).passed

The functions ``plan`` and ``verify`` shadow the submodules of the same name on the package
(the submodules stay importable as ``ciplan.plan`` / ``ciplan.verify`` in import statements).
"""

__version__ = "0.1.0"

from ciplan.errors import CiplanError, InputError, PlanFileError, SolveError  # noqa: E402
from ciplan.plan import Plan, load_plan  # noqa: E402
from ciplan.robots import Robot, load_robot, shipped_robots  # noqa: E402
from ciplan.verify import verify  # noqa: E402
from ciplan.pipeline import plan  # noqa: E402  (last: binds the name over the submodule)

__all__ = ["CiplanError", "InputError", "Plan", "PlanFileError", "Robot", "SolveError",
           "load_plan", "load_robot", "plan", "shipped_robots", "verify"]
