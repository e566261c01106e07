"""Cost terms shared by both stages: regularization L_reg (9) and terminal cost L_f (8).

The reference x_ref is the linear interpolation of the commanded quantities (base x, y and
yaw) from the start to the goal, and the robot standing on the terrain there
(``SRBModel.standing_pose``: nominal stance, base height and attitude following the terrain).
It is one column per time point of ``N_REF`` rows: [base x, y, yaw, base v_x, v_y, yaw rate,
foot x-y of LH, RH, LF, RF, base z, pitch, roll].
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ciplan.discovery.initialization import reference_pose
from ciplan.goal import Goal
from ciplan.model.srb import LAYOUT, SRBModel
from ciplan.settings import DiscoverySettings
from ciplan.terrain import Terrain

N_REF = 17
N_GOAL = 7


def reference_columns(model: SRBModel, x0: np.ndarray, goal: Goal, times: np.ndarray,
                      terrain: Terrain | None = None) -> np.ndarray:
    """The reference (N_REF, len(times)) for a task."""
    ref = reference_pose(model, x0, goal, times, terrain)
    return np.concatenate([ref["xy"], ref["yaw"][:, None], ref["velocity_xy"],
                           ref["yaw_rate"][:, None], ref["feet_xy"].reshape(-1, 8),
                           ref["base_z"][:, None], ref["pitch_roll"]], axis=1).T


def goal_vector(model: SRBModel, x0: np.ndarray, goal: Goal,
                terrain: Terrain | None = None) -> list[float]:
    """The goal as a parameter column: x, y, yaw, yaw commanded (0 or 1), and the standing base
    height (m), pitch and roll (rad) there (``SRBModel.standing_pose``)."""
    ref = reference_pose(model, x0, goal, np.array([goal.horizon]), terrain)
    return [goal.x, goal.y, goal.yaw or 0.0, float(goal.yaw_commanded), float(ref["base_z"][0]),
            *map(float, ref["pitch_roll"][0])]


def regularization(model: SRBModel, s: DiscoverySettings) -> ca.Function:
    """L_reg(x, u, u̇, ref) per unit time (eq. 9)."""
    robot, L = model.robot, LAYOUT
    x, u, ud = ca.SX.sym("x", L.nx), ca.SX.sym("u", L.nu), ca.SX.sym("ud", L.nu)
    ref = ca.SX.sym("ref", N_REF)
    c, theta = x[L.base_position], x[L.base_euler]
    v, w = x[L.base_linear_velocity], x[L.base_angular_velocity]
    feet, feet_v = x[L.foot_position], x[L.foot_velocity]
    weight = robot.weight
    cost = (s.w_base_xy * ca.sumsqr(c[:2] - ref[0:2])
            + s.w_base_height * (c[2] - ref[14]) ** 2
            + s.w_yaw * (theta[0] - ref[2]) ** 2
            + s.w_roll_pitch * ca.sumsqr(theta[1:] - ref[15:17])
            + s.w_base_velocity * (ca.sumsqr(v[:2] - ref[3:5]) + v[2] ** 2)
            + s.w_angular_velocity * (ca.sumsqr(w[:2]) + (w[2] - ref[5]) ** 2)
            + s.w_foot_velocity * ca.sumsqr(feet_v)
            + s.w_force * ca.sumsqr(u[L.foot_force] / weight)
            + s.w_foot_acceleration * ca.sumsqr(u[L.foot_acceleration])
            + s.w_force_rate * ca.sumsqr(ud[L.foot_force] / weight)
            + s.w_acceleration_rate * ca.sumsqr(ud[L.foot_acceleration]))
    for i in range(4):
        cost += s.w_foot_position * ca.sumsqr(feet[3 * i:3 * i + 2] - ref[6 + 2 * i:8 + 2 * i])
    return ca.Function("L_reg", [x, u, ud, ref], [cost])


def terminal(model: SRBModel, s: DiscoverySettings, x_final, goal, gap: ca.Function) -> ca.MX:
    """L_f (eq. 8): base pose and velocities to the goal at rest, feet on the ground (gap φ,
    a Function of the state) and still."""
    L = LAYOUT
    c, theta = x_final[L.base_position], x_final[L.base_euler]
    return (s.w_terminal * (
        ca.sumsqr(c[:2] - goal[:2]) + (c[2] - goal[4]) ** 2
        + goal[3] * (theta[0] - goal[2]) ** 2 + ca.sumsqr(theta[1:] - goal[5:7])
        + ca.sumsqr(x_final[L.base_linear_velocity]) + ca.sumsqr(x_final[L.base_angular_velocity])
        + ca.sumsqr(x_final[L.foot_velocity]))
        + s.w_terminal_foot_height * ca.sumsqr(gap(x_final)))
