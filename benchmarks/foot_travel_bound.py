"""Can the feet keep up with the goal at all? A hand bound on the foot travel of each task.

    python -m benchmarks.foot_travel_bound [--suite benchmarks/terrain.toml] [--names v_trough]

A stance foot stands still (no slip) and a swinging foot moves at most v (the robot's
horizontal foot speed limit) along each world axis. Each foot starts at its nominal place and
ends somewhere in its kinematic box around the final base, which is within the goal's
tolerance; so each foot must travel at least some distance, and needs that distance over v
of swing. On MR's grid (N steps of dt = T/N, the default ``refinement.dt``) this is exact
for its transcription: a foot moves on step k only if it swung on step k − 1 (forward Euler,
p(k+1) = p(k) + dt·v(k), and a stance on step k − 1 holds v(k) = 0), all feet stand on the
first and the last step, and at least two stand on every step (the default
``min_feet_in_contact``): the four feet together have at most 2·(N − 2) moving steps of at
most v·dt per axis each. A fixed trot (swings of ceil(0.2 s / dt) steps, alternating pairs
LH-RF and RH-LF, one swing time of stance at both ends: ``refinement.modes.trot_schedule``)
gives each pair its own count.

The least travel is a linear program for a given final attitude (the box is in the base
frame: a pitched or turned base moves it): the final base x, y within the tolerance, its
height, and the four box points, all four feet on level ground at the end (every suite goal
stands on level ground), minimising the sum of the feet's moving steps (and, for the trot,
the larger of each pair's share of its count). The attitude is searched on a grid (pitch
and roll within ±0.8 rad, the planner's tilt limit off level ground, steps of 0.1 rad;
yaw within the goal's tolerance, or every 10° for a free yaw), refined once around the best
cell 5× finer. The plan of a flat 1.84 m trot in 2.5 s, which verifies, ends pitched by
0.19 rad: the level box alone under-counts the slack.
"""

from __future__ import annotations

import argparse
import math
import tomllib

import numpy as np
from scipy.optimize import linprog

from ciplan.robots import load_robot

GOAL_TOLERANCE = 0.05  # m and rad, the suite's tolerances (ciplan.goal defaults)
DT = 0.04  # s, MR's target step (refinement.dt default)
MAX_TILT = 0.8  # rad
TILT_STEP = 0.1  # rad


def rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Base-to-world rotation of ZYX Euler angles (rad), written out by hand."""
    cy, sy, cp, sp, cr, sr = (math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch),
                              math.cos(roll), math.sin(roll))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def least_travel(goal: tuple[float, float], attitude: tuple[float, float, float], robot,
                 capacity: np.ndarray | None = None) -> tuple[float, np.ndarray] | None:
    """Over the final poses of ``attitude`` (yaw, pitch, roll): (min Σ d_i, d), d_i the larger
    of foot i's x and y travel (m); with ``capacity`` (4,) instead (min max_i d_i/capacity_i,
    d). None when no pose of that attitude stands all four feet in their boxes on level
    ground. Variables: base x, y, height, the four box points (base frame), the four travels,
    the largest share."""
    R = rotation(*attitude)
    count = 3 + 12 + 4 + 1
    bounds = [(goal[0] - GOAL_TOLERANCE, goal[0] + GOAL_TOLERANCE),
              (goal[1] - GOAL_TOLERANCE, goal[1] + GOAL_TOLERANCE), (None, None)]
    for i in range(4):
        bounds += list(zip(robot.box_min[i], robot.box_max[i]))
    bounds += [(0.0, None)] * 5
    equalities, rows, limits = [], [], []
    for i in range(4):
        block = slice(3 + 3 * i, 6 + 3 * i)
        row = np.zeros(count)
        row[2], row[block] = 1.0, R[2]  # the foot on level ground: h + (R b)_z = 0
        equalities.append(row)
        start = robot.nominal_feet[i, :2]  # the start: at rest at the origin, facing +x
        for axis in range(2):
            for sign in (1.0, -1.0):  # ±(c + R b − start) ≤ d_i
                row = np.zeros(count)
                row[axis], row[block], row[15 + i] = sign, sign * R[axis], -1.0
                rows.append(row), limits.append(sign * start[axis])
        if capacity is not None:  # d_i ≤ capacity_i · share
            row = np.zeros(count)
            row[15 + i], row[19] = 1.0, -capacity[i]
            rows.append(row), limits.append(0.0)
    cost = np.zeros(count)
    if capacity is None:
        cost[15:19] = 1.0
    else:
        cost[19] = 1.0
    result = linprog(cost, A_ub=np.array(rows), b_ub=np.array(limits), A_eq=np.array(equalities),
                     b_eq=np.zeros(4), bounds=bounds)
    return (float(result.fun), result.x[15:19]) if result.status == 0 else None


def best_over_attitudes(goal, yaw: float | None, robot, capacity: np.ndarray | None = None):
    """``least_travel``'s least value over the attitude grid, refined once around its best
    cell: (value, travels, attitude), or None when no attitude of the grid stands."""
    yaws = (np.linspace(yaw - GOAL_TOLERANCE, yaw + GOAL_TOLERANCE, 5) if yaw is not None
            else np.radians(np.arange(-180.0, 180.0, 10.0)))
    tilts = np.arange(-MAX_TILT, MAX_TILT + 1e-9, TILT_STEP)
    best = None

    def search(yaw_values, pitch_values, roll_values):
        nonlocal best
        for psi in yaw_values:
            for theta in pitch_values:
                for phi in roll_values:
                    found = least_travel(goal, (psi, theta, phi), robot, capacity)
                    if found is not None and (best is None or found[0] < best[0]):
                        best = (found[0], found[1], (psi, theta, phi))

    search(yaws, tilts, tilts)
    if best is None:
        return None
    psi, theta, phi = best[2]

    def around(centre: float, step: float) -> np.ndarray:
        return np.linspace(centre - step, centre + step, 11)

    search(around(psi, yaws[1] - yaws[0]) if yaw is None else yaws, around(theta, TILT_STEP),
           around(phi, TILT_STEP))
    return best


def trot_moving_steps(n_steps: int, dt: float, robot) -> tuple[int, int]:
    """The moving steps of each trot pair (LH-RF, RH-LF) in ``trot_schedule``'s pattern."""
    swing = math.ceil(robot.min_swing_duration / dt - 1e-9)
    hold = math.ceil(robot.min_stance_duration / dt - 1e-9)
    counts, k, pair = [0, 0], hold, 0
    while k + swing <= n_steps - hold:
        counts[pair] += swing
        k += swing
        pair = 1 - pair
    return counts[0], counts[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="benchmarks/terrain.toml")
    parser.add_argument("--names", nargs="*", default=None,
                        help="task name prefixes (default: every task)")
    args = parser.parse_args()
    robot = load_robot("anymal_c")
    with open(args.suite, "rb") as handle:
        tasks = tomllib.load(handle)["task"]
    print(f"robot {robot.name}: horizontal foot speed limit {robot.max_foot_velocity} m/s per "
          "axis; at least two feet down; all four on the first and last step")
    print("| task | goal | horizon (s) | N | moving steps the feet need in all / the most | "
          "fixed trot: largest share of a pair's count | verdict |")
    print("|---|---|---|---|---|---|---|")
    for task in tasks:
        if args.names and not any(task["name"].startswith(n) for n in args.names):
            continue
        goal, yaw, horizon = (task["x"], task.get("y", 0.0)), task.get("yaw"), task["horizon"]
        n_steps = max(2, round(horizon / DT))
        dt = horizon / n_steps
        step_length = robot.max_foot_velocity * dt
        most = 2 * (n_steps - 2)
        pairs = trot_moving_steps(n_steps, dt, robot)
        total = best_over_attitudes(goal, yaw, robot)
        if total is None:
            print(f"| {task['name']} | no final pose |")
            continue
        needed = total[0] / step_length
        capacity = np.array([pairs[0], pairs[1], pairs[1], pairs[0]]) * step_length
        trot = best_over_attitudes(goal, yaw, robot, capacity)
        share = math.inf if trot is None else trot[0]
        verdict = ("no plan on MR's grid (the feet cannot keep up)" if needed > most else
                   "the fixed trot cannot keep up" if share > 1.0 else "feasible by this bound")
        yaw_text = "free" if yaw is None else f"{yaw:g}"
        print(f"| {task['name']} | ({goal[0]:g}, {goal[1]:g}, yaw {yaw_text}) | {horizon:g} | "
              f"{n_steps} | {needed:.1f} / {most} (pitch {total[2][1]:+.2f}) | {share:.3f} | "
              f"{verdict} |")


if __name__ == "__main__":
    main()
