"""Cost terms shared by both stages: regularization L_reg (9) and terminal cost L_f (8).

Both measure the motion against the task's reference and goal columns (``ciplan.task``:
``N_REF`` and ``N_GOAL`` rows), weighted by ``CostSettings``.
"""

from __future__ import annotations

import casadi as ca

from ciplan.model.srb import LAYOUT, SRBModel
from ciplan.settings import CostSettings
from ciplan.task import N_REF


def regularization(model: SRBModel, s: CostSettings) -> ca.Function:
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


def terminal(model: SRBModel, s: CostSettings, x_final, goal, gap: ca.Function) -> ca.MX:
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
