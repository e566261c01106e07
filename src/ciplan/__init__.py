"""ciplan: contact-implicit motion planning for legged robots.

    >>> import ciplan
    >>> plan = ciplan.plan(goal=(1.0, 0.0, 0.0), robot="anymal_c", horizon=2.0)
    >>> ciplan.verify(plan).passed

The functions ``plan`` and ``verify`` shadow the submodules of the same name on the package
(the submodules stay importable as ``ciplan.plan`` / ``ciplan.verify`` in import statements).
"""

__version__ = "0.1.0"

import os  # noqa: E402

# Reproducibility: the IPOPT path, and with it the gait that is found, depends on the last
# bits of the linear algebra, which multi-threaded BLAS does not keep from run to run. One
# thread makes the same goal, config and seed give the same plan; a user's own setting wins.
for _variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

from ciplan.errors import CiplanError, InputError, PlanFileError, SolveError  # noqa: E402
from ciplan.plan import Plan, load_plan  # noqa: E402
from ciplan.robots import Robot, load_robot, shipped_robots  # noqa: E402
from ciplan.verify import verify  # noqa: E402
from ciplan.pipeline import plan  # noqa: E402  (last: binds the name over the submodule)

__all__ = ["CiplanError", "InputError", "Plan", "PlanFileError", "Robot", "SolveError",
           "load_plan", "load_robot", "plan", "shipped_robots", "verify"]
