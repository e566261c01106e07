"""Independent physical verification of a :class:`~ciplan.plan.Plan`: the single judge.

The verifier recomputes every condition from the plan's arrays with its own NumPy code
(``checks``): dynamics, contact on the plan's terrain, friction, limits, the path of each foot
between samples, the mode constraints (33), the initial state, the horizon and the goal. A
plan passes when every strict check passes; the figures in ``VerificationReport.info`` (RK4
defect, complementarity products) are reported, never judged. ``report`` holds the
tolerances and the report type, ``gait`` the gait statistics and diagram.

    >>> from ciplan.testing import standing_plan
    >>> verify(standing_plan()).passed
    True
"""

from ciplan.verify.checks import (
                                  SUPPORTED_INTEGRATORS,
                                  complementarity_products,
                                  mode_schedule_checks,
                                  resolve_robot,
                                  resolve_terrain,
                                  verify,
)
from ciplan.verify.gait import gait_ascii, gait_statistics
from ciplan.verify.report import CheckResult, Tolerances, VerificationReport

__all__ = ["SUPPORTED_INTEGRATORS", "CheckResult", "Tolerances", "VerificationReport",
           "complementarity_products", "gait_ascii", "gait_statistics", "mode_schedule_checks",
           "resolve_robot", "resolve_terrain", "verify"]
