"""The retry policy of the planner: which attempts run, in which order, and which plan wins."""

import numpy as np
import pytest

import ciplan.pipeline
from ciplan.pipeline import Planner, retry_schedule
from ciplan.settings import PlannerSettings
from ciplan.terrain import Box, Terrain
from ciplan.testing import standing_plan


def test_retry_schedule():
    assert retry_schedule(3, 0) == [("discovery", 3)]
    assert retry_schedule(3, 1) == [("discovery", 3), ("periodic", 3)]
    assert retry_schedule(3, 3) == [("discovery", 3), ("periodic", 3), ("discovery", 4),
                                    ("discovery", 5)]
    assert retry_schedule(3, 1, "trot") == [("discovery", 3), ("periodic", 3), ("trot", 3)]


def test_off_level_ground_a_fixed_trot_is_the_last_attempt(monkeypatch):
    """On a step the planner ends with MR alone on the trot's modes; on flat ground it does not."""
    calls = []

    def plan_once(self, model, goal, settings, seed, terrain, modes, start):
        calls.append((start, None if modes is None else np.asarray(modes).shape))
        plan = standing_plan(horizon=goal.horizon, dt=0.1)
        plan.status = "failed_verification"
        return plan

    monkeypatch.setattr(Planner, "_plan_once", plan_once)
    step = Terrain((Box(x=(0.6, 10.0), height=0.1),), "step")
    result = Planner().plan((1.0, 0.0, 0.0), horizon=2.0, terrain=step)
    assert calls == [("discovery", None), ("periodic", None), ("trot", (50, 4))]
    assert result.settings["start"] == "trot"
    calls.clear()
    Planner().plan((1.0, 0.0, 0.0), horizon=2.0)
    assert [start for start, _ in calls] == ["discovery", "periodic"]


@pytest.mark.parametrize("passes_at, expected_attempts", [(0, 1), (1, 2), (2, 3), (None, 3)])
def test_planner_retries_until_a_plan_verifies(monkeypatch, passes_at, expected_attempts):
    """Attempt ``passes_at`` yields a verified plan (None: none does); the planner stops at
    the first verified plan, or returns the last attempt's, marked with attempt and start."""
    attempts = []

    def plan_once(self, model, goal, settings, seed, terrain, modes, start):
        attempts.append((start, seed))
        plan = standing_plan(horizon=goal.horizon, dt=0.1)
        plan.status = "verified" if len(attempts) - 1 == passes_at else "failed_verification"
        return plan

    monkeypatch.setattr(Planner, "_plan_once", plan_once)
    base = PlannerSettings()
    settings = base.model_copy(update={"solver": base.solver.model_copy(update={"retries": 2})})
    result = Planner().plan((0.0, 0.0, 0.0), horizon=1.0, config=settings, seed=7)
    assert attempts == [("discovery", 7), ("periodic", 7), ("discovery", 8)][:expected_attempts]
    assert result.settings["attempt"] == expected_attempts - 1
    assert result.settings["start"] == attempts[-1][0]
    assert result.status == ("failed_verification" if passes_at is None else "verified")


def test_a_fixed_gait_is_not_retried(monkeypatch):
    attempts = []

    def plan_once(self, model, goal, settings, seed, terrain, modes, start):
        attempts.append(start)
        plan = standing_plan(horizon=goal.horizon, dt=0.1)
        plan.status = "failed_verification"
        return plan

    monkeypatch.setattr(Planner, "_plan_once", plan_once)
    ciplan.pipeline.plan((0.0, 0.0, 0.0), horizon=1.0, modes=np.ones((25, 4)))
    assert attempts == ["fixed_gait"]  # one attempt, named for what it is
