"""The task of one goal, run in a worker process: plan, time limit, and the index record."""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ciplan.batch.goals import GoalSpec
from ciplan.errors import UnreachableGoalError

if TYPE_CHECKING:
    from ciplan.plan import Plan

STATUSES = ("verified", "failed_verification", "unreachable", "error", "timeout")
"""Final statuses of a goal; ``pending`` marks a goal of the batch not done yet."""

DEFAULT_TIME_LIMIT = 300.0
"""Per-goal wall-clock limit of the batch, s."""

GoalPlanner = Callable[[GoalSpec], "Plan"]
"""A planner for the batch: GoalSpec → Plan (status and verification set, or verified here)."""


def plan_goal(spec: GoalSpec) -> Plan:
    """The project's pipeline, silent, with the problems of the process's default Planner
    (they last as long as the worker process); ``gait = trot`` fixes the schedule."""
    from ciplan.pipeline import plan

    return plan(spec.goal, robot=spec.robot, config=spec.settings, seed=spec.seed,
                gait=spec.gait, progress=False)


def _problems_built() -> int:
    """Problems in the default Planner's cache of this process (0 if it never planned)."""
    import sys

    pipeline = sys.modules.get("ciplan.pipeline")
    return len(pipeline.default_planner().problems) if pipeline else 0


def one_line(error: BaseException) -> str:
    text = " ".join(str(error).split()) or "(no message)"
    return f"{type(error).__name__}: {text}"[:500]


def _plan_figures(plan: Plan) -> dict:
    """Verdict, worst check, gait switches and solver figures of a plan, for the index."""
    verification = plan.verification or {}
    checks = [c for c in verification.get("checks", []) if c.get("value") is not None]

    def ratio(check):
        tolerance = check.get("tolerance") or 0.0
        return check["value"] / tolerance if tolerance > 0 else math.inf

    figures: dict[str, Any] = {
        "passed": bool(verification.get("passed", plan.status == "verified")),
        "verdict": verification.get("summary"),
        "failed_checks": sum(1 for c in verification.get("checks", []) if not c.get("passed")),
    }
    if checks:
        worst = max(checks, key=ratio)
        figures.update(worst_check=worst.get("name"), worst_check_value=worst["value"],
                       worst_check_tolerance=worst.get("tolerance"),
                       worst_check_ratio=ratio(worst) if math.isfinite(ratio(worst)) else None)
    feet = ((verification.get("gait") or {}).get("from_forces") or {}).get("feet") or {}
    if feet:
        figures["gait_switches"] = int(sum(foot.get("switches", 0) for foot in feet.values()))
    stages = plan.stages or []
    if stages:
        figures.update(
            solver_max_violation=stages[-1].get("max_violation"),
            stage_statuses="; ".join(f"{s.get('stage', '')} {s.get('name', '')}: "
                                     f"{s.get('status', '')}".strip() for s in stages),
            iterations=int(sum(s.get("iterations", 0) for s in stages)),
            build_time=float(sum(s.get("build_time", 0.0) for s in stages)),
            solve_time=float(sum(s.get("solve_time", 0.0) for s in stages)))
    return figures


def _plan_bytes(plan: Plan) -> bytes:
    with tempfile.TemporaryDirectory(prefix="ciplan-batch-") as folder:
        return plan.save(Path(folder) / "plan.npz").read_bytes()


def _worker_address() -> str | None:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return None


def plan_task(spec: GoalSpec, time_limit: float | None,
              planner: GoalPlanner | None = None) -> dict:
    """Plan one goal in this process and return its index record (with the plan's bytes).

    Never raises for a failure of the goal: the record's status and reason say what happened.
    The planner runs in a thread of this (long-lived) process, so the default Planner's
    problem cache persists across tasks; the solver's ``max_wall_time`` is lowered to the
    time limit, and a planner still running at the limit is recorded as ``timeout`` with
    ``restart_worker`` set so that the caller replaces this worker process (its solve cannot
    be interrupted; should the restart fail, the next goal waits for the Planner's lock).
    """
    planner = planner or plan_goal
    if time_limit is not None and spec.settings.solver.max_wall_time > time_limit:
        solver = spec.settings.solver.model_copy(update={"max_wall_time": float(time_limit)})
        spec = dataclasses.replace(
            spec, settings=spec.settings.model_copy(update={"solver": solver}))
    record: dict[str, Any] = {"id": spec.id, "pid": os.getpid(), "worker": _worker_address()}
    built_before = _problems_built()
    started = time.perf_counter()
    box: dict[str, Any] = {}

    def run():
        try:
            box["plan"] = planner(spec)
        except BaseException as error:  # noqa: BLE001 - reported in the record
            box["error"] = error

    thread = threading.Thread(target=run, name=f"ciplan-batch-{spec.id}", daemon=True)
    thread.start()
    thread.join(time_limit)
    record["wall_time"] = time.perf_counter() - started
    record["finished_at"] = datetime.now(UTC).isoformat(timespec="seconds")
    if thread.is_alive():
        record.update(status="timeout", restart_worker=True,
                      reason=f"still planning after the time limit of {time_limit:g} s")
        return record
    record["problems_built"] = max(0, _problems_built() - built_before)
    if "error" in box:
        error = box["error"]
        status = "unreachable" if isinstance(error, UnreachableGoalError) else "error"
        record.update(status=status, reason=one_line(error))
        return record
    plan = box.get("plan")
    try:
        if plan is None:
            raise TypeError("the planner returned no plan")
        if plan.verification is None:  # a planner other than the pipeline's: judge it here
            from ciplan.verify import verify

            report = verify(plan)
            plan.status = "verified" if report.passed else "failed_verification"
            plan.verification = report.to_dict()
        record.update(_plan_figures(plan))
        status = plan.status if plan.status == "verified" else "failed_verification"
        reason = None if status == "verified" else record.get("verdict")
        hit_wall = [s for s in plan.stages if "walltime" in str(s.get("status", "")).lower()]
        if status != "verified" and hit_wall:
            status = "timeout"
            reason = (f"{hit_wall[0].get('name', 'a solve')} stopped at the solver's wall-time "
                      f"limit ({spec.settings.solver.max_wall_time:g} s); {reason}")
        record.update(status=status, reason=reason, plan_bytes=_plan_bytes(plan))
    except Exception as error:  # noqa: BLE001 - a bad plan is this goal's failure only
        record.update(status="error", reason="could not record the plan: " + one_line(error))
    return record
