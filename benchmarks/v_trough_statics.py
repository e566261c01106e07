"""Can an SRB robot stand in the V trough at all? Hand statics, no planner code.

    python -m benchmarks.v_trough_statics [--robot anymal_c]

The built-in ``v_trough`` is z = 3·(|y| − 0.35) for x in [1.0, 2.5). For a robot standing in
it with its feet on the walls this prints: how far a wall force must lean from vertical
(friction cone against the wall's slope), the least largest normal force that holds the
robot statically on four feet, on a lateral pair, on a diagonal pair and on three feet, for
the best CoM position over the stance at the standing height (a linear program over the
friction pyramid the planner uses, |f_t1| + |f_t2| ≤ μ f_N, with the moments about the CoM
balanced, on a grid of CoM positions), the band of the wall a foot can stand on at the standing
base height (the kinematic box's height range mapped through the wall's slope), and how far
a foot sphere whose centre is its radius above the foot point vertically reaches into the
wall. The wall's normal and frame are written here by hand from the slope.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.optimize import linprog

from ciplan.robots import FOOT_NAMES, load_robot

SLOPE, OFFSET = 3.0, 0.35  # the V trough's walls: z = SLOPE·(|y| − OFFSET)


def wall_height(y: float) -> float:
    return SLOPE * (abs(y) - OFFSET)


def wall_frame(y: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t1, t2, n) of the wall under lateral position y (t1 along x)."""
    normal = np.array([0.0, -SLOPE * np.sign(y), 1.0]) / np.hypot(SLOPE, 1.0)
    t1 = np.array([1.0, 0.0, 0.0])
    return t1, np.cross(normal, t1), normal


def least_largest_normal_force(feet: np.ndarray, com: np.ndarray, mass: float, gravity: float,
                               mu: float) -> float | None:
    """The least max_i f_N,i (N) of forces in the pyramids that hold the robot statically,
    or None if none does. Variables: the forces (3 per foot) and their largest normal part."""
    k = len(feet)
    count = 3 * k + 1
    equalities, right = [], []
    for axis in range(3):  # forces balance gravity
        row = np.zeros(count)
        row[axis:3 * k:3] = 1.0
        equalities.append(row)
        right.append(mass * gravity if axis == 2 else 0.0)
    for axis in range(3):  # moments about the CoM vanish: e_axis · (d × f) = f · (e_axis × d)
        row = np.zeros(count)
        unit = np.eye(3)[axis]
        for i, foot in enumerate(feet):
            row[3 * i:3 * i + 3] = np.cross(unit, foot - com)
        equalities.append(row)
        right.append(0.0)
    inequalities = []
    for i, foot in enumerate(feet):
        t1, t2, normal = wall_frame(foot[1])
        for s1 in (1.0, -1.0):
            for s2 in (1.0, -1.0):
                row = np.zeros(count)
                row[3 * i:3 * i + 3] = s1 * t1 + s2 * t2 - mu * normal
                inequalities.append(row)
        row = np.zeros(count)
        row[3 * i:3 * i + 3] = normal
        row[-1] = -1.0
        inequalities.append(row)
    cost = np.zeros(count)
    cost[-1] = 1.0
    result = linprog(cost, A_ub=np.array(inequalities), b_ub=np.zeros(len(inequalities)),
                     A_eq=np.array(equalities), b_eq=right, bounds=[(None, None)] * count)
    return float(result.x[-1]) if result.status == 0 else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="anymal_c")
    args = parser.parse_args()
    robot = load_robot(args.robot)
    mass, gravity, mu = robot.mass, robot.gravity, robot.mu
    nominal = robot.nominal_feet
    lean = np.degrees(np.arctan(SLOPE) - np.arctan(mu))
    print(f"robot {robot.name}: m = {mass:.2f} kg, μ = {mu}, "
          f"f_N limit {robot.max_normal_force:g} N")
    print(f"wall slope {SLOPE:g} ({np.degrees(np.arctan(SLOPE)):.1f}°), friction angle "
          f"{np.degrees(np.arctan(mu)):.1f}°: a wall force leans at least {lean:.1f}° from "
          f"vertical, its lateral push at least {np.tan(np.radians(lean)):.2f} × its vertical")
    feet_y = nominal[:, 1]
    feet = np.column_stack([nominal[:, 0], feet_y, [wall_height(y) for y in feet_y]])
    base = feet[:, 2].mean() + robot.nominal_base_height
    print(f"standing pose in the trough (feet under their nominal stance, y = ±{abs(feet_y[0]):.3f}"
          f" m, on the walls at z = {feet[0, 2]:+.3f} m): CoM at z = {base:.3f} m")
    stances = {"four feet": [0, 1, 2, 3], "a lateral pair": [2, 3], "a diagonal pair": [2, 1],
               "three feet": [0, 2, 3]}
    for name, chosen in stances.items():
        chosen_feet = feet[chosen]
        # the CoM anywhere over the feet's rectangle, at the standing height: the best one
        xs = np.linspace(feet[:, 0].min(), feet[:, 0].max(), 29)
        ys = np.linspace(feet[:, 1].min(), feet[:, 1].max(), 21)
        best = None
        for x in xs:
            for y in ys:
                force = least_largest_normal_force(chosen_feet, np.array([x, y, base]), mass,
                                                   gravity, mu)
                if force is not None and (best is None or force < best[0]):
                    best = (force, x, y)
        label = "+".join(FOOT_NAMES[i] for i in chosen)
        print(f"  static on {name} [{label}]: "
              + ("no CoM position over the stance lets any force distribution hold it"
                 if best is None else
                 f"least largest normal force {best[0]:.0f} N "
                 f"({best[0] / robot.max_normal_force:.2f} of the limit), "
                 f"CoM at x = {best[1]:+.2f}, y = {best[2]:+.2f} m"))
    low, high = base + robot.box_min[:, 2].min(), base + robot.box_max[:, 2].max()
    y_low, y_high = OFFSET + low / SLOPE, OFFSET + high / SLOPE
    print(f"kinematic band on the wall at that CoM height: foot z in [{low:+.3f}, {high:+.3f}] m,"
          f" so |y| in [{y_low:.3f}, {y_high:.3f}] m (box |y| in "
          f"[{np.abs(robot.box_min[:, 1]).min():.3f}, {np.abs(robot.box_max[:, 1]).max():.3f}] m)")
    radius = robot.foot_radius
    inside = radius * (1.0 - 1.0 / np.hypot(SLOPE, 1.0))
    print(f"foot sphere (r = {radius:g} m) with its centre r·e_z above a point of the wall: "
          f"{100 * inside:.2f} cm inside the wall along its normal (centre r·n: 0)")


if __name__ == "__main__":
    main()
