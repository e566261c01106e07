"""The terrain suites of ``benchmarks/``: every task names a terrain that loads, a goal the
robot's feet can reach in its horizon (``ciplan.reachability``; the flat suite's goals too), and (apart from TOWR's chimneys, which must be refused) a
way the support pre-check accepts."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from benchmarks.terrain import task_terrain
from ciplan.goal import make_goal
from ciplan.pipeline import check_reachable, check_supported
from ciplan.robots import load_robot
from ciplan.settings import RefinementSettings
from ciplan.terrain import load_terrain

BENCHMARKS = Path(__file__).parents[1] / "benchmarks"
SUITES = [BENCHMARKS / "terrain.toml", BENCHMARKS / "terrain_moderate.toml",
          BENCHMARKS / "terrain_towr.toml"]
TASKS = [(suite, task) for suite in SUITES for task in tomllib.loads(suite.read_text())["task"]]


@pytest.mark.parametrize(("suite", "task"), TASKS, ids=[t["name"] for _, t in TASKS])
def test_suite_task_is_well_formed(suite, task):
    robot = load_robot("anymal_c")
    terrain = load_terrain(task_terrain(task, suite))
    goal = make_goal(task["x"], task["y"], task.get("yaw"), horizon=task["horizon"])
    check_reachable(robot, goal, terrain, RefinementSettings())
    if task["terrain"] in ("towr_chimney", "towr_chimney_lr"):
        return
    check_supported(robot, goal, terrain)


FLAT_GOALS = tomllib.loads((BENCHMARKS / "goals.toml").read_text())["goal"]


@pytest.mark.parametrize("task", FLAT_GOALS, ids=[g["name"] for g in FLAT_GOALS])
def test_flat_suite_goal_is_within_the_feet_travel_bound(task):
    goal = make_goal(task["x"], task["y"], task.get("yaw"), horizon=task["horizon"])
    check_reachable(load_robot(task.get("robot", "anymal_c")), goal, None, RefinementSettings())


def test_moderate_suite_names_are_unique():
    names = [task["name"] for suite, task in TASKS if suite.name == "terrain_moderate.toml"]
    assert len(names) == len(set(names)) == 10
