"""Can the feet keep up with each suite task? The planner's own bound (``ciplan.reachability``).

    python -m benchmarks.foot_travel_bound [--suite benchmarks/terrain.toml] [--names v_trough]
                                           [--share 0.8]

For each task: the least travel of the four feet over every final attitude (a proven lower
bound and an attitude's exact value, branch and bound to 1 %), the most they can travel in
the horizon on MR's grid (``travel_capacity``, with the default ``min_feet_in_contact``),
their share, and the fixed trot's: the least largest share of each foot's own moving steps in
``trot_schedule`` (1 or more: the trot cannot keep up). With ``--share`` also the horizon at
which the task asks at most that share (``redrawn_task``: the terrain suite's rule).
"""

from __future__ import annotations

import argparse
import time
import tomllib
from pathlib import Path

from benchmarks.terrain import task_terrain
from ciplan.goal import make_goal
from ciplan.reachability import (
    least_travel,
    moving_steps_of,
    start_feet,
    travel_capacity,
)
from ciplan.refinement.modes import trot_schedule
from ciplan.refinement.problem import step_count
from ciplan.robots import load_robot
from ciplan.settings import RefinementSettings
from ciplan.terrain import load_terrain

LONGEST_SUITE_HORIZON = 5.0
"""The suite's longest horizon, s (the issue's 2-5 s)."""


def redrawn_task(robot, task: dict, terrain, feet, share: float, settings) -> tuple[float, float]:
    """(x, horizon) of the suite's rule: the shortest horizon, a multiple of 0.5 s from 2 s,
    at which the task's least travel (an attitude's exact value, at least the true least) is
    at most ``share`` of what the feet can travel moving only in swing (the level-ground
    count, on every terrain); where 5 s is not enough, x is brought nearer in 0.05 m steps
    (y, yaw kept) until 5 s is."""
    x = task["x"]
    while True:
        goal = make_goal(x, task.get("y", 0.0), task.get("yaw"), horizon=LONGEST_SUITE_HORIZON)
        travel = least_travel(robot, goal, terrain, feet).upper
        horizon = 2.0
        while (horizon <= LONGEST_SUITE_HORIZON
               and travel_capacity(robot, horizon, settings, True) * share < travel):
            horizon += 0.5
        if horizon <= LONGEST_SUITE_HORIZON:
            return x, horizon
        x = round(x - 0.05, 2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="benchmarks/terrain.toml")
    parser.add_argument("--names", nargs="*", default=None,
                        help="task name prefixes (default: every task)")
    parser.add_argument("--share", type=float, default=None,
                        help="also print each task redrawn to ask at most this share "
                        "(``redrawn_task``, the terrain suite's rule)")
    args = parser.parse_args()
    robot = load_robot("anymal_c")  # each task may name its own
    settings = RefinementSettings()
    with open(args.suite, "rb") as handle:
        data = tomllib.load(handle)
    tasks = data.get("task") or data.get("goal")
    print(f"at least {settings.min_feet_in_contact} feet down; all four on the first step; "
          f"{robot.name}'s foot speed limit {robot.max_foot_velocity} m/s per axis")
    print("| task | robot, terrain | goal | horizon (s) | least travel (m): proven / an attitude's "
          "(pitch) | capacity (m) | share | fixed trot's largest share | "
          + ("redrawn x (m), horizon (s) | " if args.share else "") + "bound's time (s CPU) |")
    print("|---|---|---|---|---|---|---|---|" + ("---|" if args.share else "") + "---|")
    for task in tasks:
        if args.names and not any(task["name"].startswith(n) for n in args.names):
            continue
        robot = load_robot(task.get("robot", "anymal_c"))
        terrain = load_terrain(task_terrain(task, Path(args.suite)) if "terrain" in task else None)
        goal = make_goal(task["x"], task.get("y", 0.0), task.get("yaw"),
                         horizon=task["horizon"])
        level = terrain.is_level
        feet = start_feet(robot, terrain)
        started = time.process_time()
        total = least_travel(robot, goal, terrain, feet)
        elapsed = time.process_time() - started
        capacity = travel_capacity(robot, goal.horizon, settings, level)
        n_steps = step_count(goal.horizon, settings)
        dt = goal.horizon / n_steps
        per_foot = (moving_steps_of(trot_schedule(n_steps, dt, robot), level)
                    * robot.max_foot_velocity * dt)
        trot = least_travel(robot, goal, terrain, feet, capacity=per_foot)
        yaw = "free" if goal.yaw is None else f"{goal.yaw:g}"
        pitch = "—" if total.attitude is None else f"{total.attitude[1]:+.2f}"
        row = (f"| {task['name']} | {robot.name}, {terrain.name} | ({goal.x:g}, {goal.y:g}, yaw {yaw}) | "
               f"{goal.horizon:g} | {total.lower:.2f} / {total.upper:.2f} ({pitch}) | "
               f"{capacity:.2f} | {total.lower / capacity:.3f} | {trot.lower:.3f} | ")
        if args.share:
            x, horizon = redrawn_task(robot, task, terrain, feet, args.share, settings)
            row += f"{x:g}, {horizon:g} | "
        print(row + f"{elapsed:.2f} |")


if __name__ == "__main__":
    main()
