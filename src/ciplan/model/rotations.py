"""ZYX Euler angles, ordered (yaw, pitch, roll) as in the plan file.

R = Rz(yaw) · Ry(pitch) · Rx(roll) maps base-frame vectors to the world frame. The functions
take CasADi symbols or NumPy arrays alike.
"""

import casadi as ca


def rotation_matrix(euler_zyx):
    """Base-to-world rotation for Euler angles (yaw, pitch, roll), rad."""
    yaw, pitch, roll = euler_zyx[0], euler_zyx[1], euler_zyx[2]
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    cp, sp = ca.cos(pitch), ca.sin(pitch)
    cr, sr = ca.cos(roll), ca.sin(roll)
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr),
    )


def euler_rate_matrix(euler_zyx):
    """T(θ) of eq. (3): maps the world-frame angular velocity ω (rad/s) to (yaw, pitch, roll) rates.

    Singular at pitch = ±π/2 (the usual gimbal lock of ZYX angles).
    """
    yaw, pitch = euler_zyx[0], euler_zyx[1]
    cy, sy = ca.cos(yaw), ca.sin(yaw)
    cp, tp = ca.cos(pitch), ca.tan(pitch)
    return ca.vertcat(
        ca.horzcat(tp * cy, tp * sy, 1),
        ca.horzcat(-sy, cy, 0),
        ca.horzcat(cy / cp, sy / cp, 0),
    )
