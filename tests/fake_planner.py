"""A stand-in for one attempt of the planner (``ciplan.pipeline.Planner._plan_once``), so the
policy and the ``plan`` command's output can be tested in a second, without a solve.

Attempt k returns a standing plan that passes verification, or, for the attempts listed in
``failing``, the same plan with its forces removed (the dynamics check fails).
"""

from __future__ import annotations

import itertools

from ciplan.testing import standing_plan
from ciplan.verify import verify


def _stage(name: str, start: str) -> dict:
    return {"name": f"{name} ({start})", "stage": "MR", "status": "Solve_Succeeded",
            "success": True, "iterations": 42, "objective": 1.25, "build_time": 0.5,
            "solve_time": 1.5, "function_time": 0.1, "costs": {},
            "violations": {"variable_bounds": {"value": 1e-9, "where": "LF, k=3, axis z"},
                           "dynamics_collocation": {"value": 3e-9, "where": "k=7"}},
            "max_violation": 3e-9}


def install(monkeypatch_setattr, failing: set[int]) -> list[str]:
    """Replace the planner's attempt by the stand-in; returns the list of starts it saw."""
    import ciplan.pipeline

    starts: list[str] = []
    counter = itertools.count()

    def plan_once(self, model, goal, settings, seed, terrain, modes, start):
        attempt = next(counter)
        starts.append(start)
        plan = standing_plan("anymal_c", horizon=0.4)
        if attempt in failing:
            plan.foot_force[:] = 0.0
        plan.stages = [_stage("MR solve", start)]
        report = verify(plan)
        plan.status = "verified" if report.passed else "failed_verification"
        plan.verification = report.to_dict()
        return plan

    monkeypatch_setattr(ciplan.pipeline.Planner, "_plan_once", plan_once)
    return starts
