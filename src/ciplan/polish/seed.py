"""The SRB plan on the full robot: the polishing problem's initial guess and references.

The base link's pose follows from the plan's CoM and orientation (``p = c − R c_B``, ``c_B``
the CoM in the base frame at the standing joint angles); the joint angles from inverse
kinematics (the simulation's leg IK) of the schedule's footholds in stance and of the plan's
feet in swing, lifted by ``1.2 · swing_clearance · sin²(π s)`` (s the swing phase) so that
the guess already clears the terrain, each foot sphere's centre where the polish's feet put
it (touching the terrain at the foot: ``ciplan.model.legs.FootSphere``); velocities and
accelerations by finite differences.
Forces and torques then follow from the equations of motion at the guess: on each interval
the stance forces closest to the plan's that make the base rows vanish (least squares; the
SRB plan's forces do not balance the full robot's motion exactly), and the torques the
joint rows ask for.
"""

from __future__ import annotations

import numpy as np

from ciplan.model.legs import FootSphere
from ciplan.polish.problem import Schedule, Seed
from ciplan.sim.controller import Kinematics, euler_zyx_matrix

SEED_LIFT = 1.2
"""Swing lift of the guess, as a multiple of the required clearance."""
IK_TOLERANCE = 1e-10
"""Largest foot error of the seed's inverse kinematics, m: the polish fixes its start at the
seed's, and the verifier compares a plan's start with the standing state to 1e-6."""


def swing_lift(node_stance: np.ndarray, height: float) -> np.ndarray:
    """(N+1, 4) heights ``height · sin²(π s)`` over each swing (0 at stance nodes), m."""
    n1 = len(node_stance)
    lift = np.zeros((n1, 4))
    for foot in range(4):
        stance_nodes = np.flatnonzero(node_stance[:, foot])
        for k in np.flatnonzero(~node_stance[:, foot]):
            before = stance_nodes[stance_nodes < k]
            after = stance_nodes[stance_nodes > k]
            start = before[-1] if len(before) else k - 1
            end = after[0] if len(after) else k + 1
            lift[k, foot] = height * np.sin(np.pi * (k - start) / (end - start)) ** 2
    return lift


def seed_from_plan(plan, models, symbolic, schedule: Schedule, clearance: float) -> Seed:
    """Initial guess of the polishing problem from an SRB plan (see the module docstring)."""
    robot = symbolic.robot
    kinematics = Kinematics(models)
    n = plan.n_intervals
    euler = plan.base_euler_zyx.copy()
    euler[:, 0] = np.unwrap(euler[:, 0])
    feet = np.where(schedule.node_stance[:, :, None], schedule.footholds, plan.foot_position)
    feet[0] = plan.foot_position[0]  # the start is the plan's (a foothold is a phase's mean)
    feet[:, :, 2] += swing_lift(schedule.node_stance, SEED_LIFT * clearance)
    centres = FootSphere(symbolic.terrain, robot.foot_radius).centre(feet)
    q = np.zeros((n + 1, 18))
    joints = robot.standing.copy()
    for k in range(n + 1):
        rotation = euler_zyx_matrix(euler[k])
        base = plan.base_position[k] - rotation @ robot.com_in_base
        joints = kinematics.leg_ik(base, rotation, centres[k], joints, iterations=100,
                                   tol=IK_TOLERANCE)
        q[k] = np.concatenate([base, euler[k], joints])
    qd = np.gradient(q, plan.t, axis=0)
    at_rest = (np.allclose(plan.base_linear_velocity[0], 0, atol=1e-6)
               and np.allclose(plan.base_angular_velocity[0], 0, atol=1e-6)
               and np.allclose(plan.foot_velocity[0], 0, atol=1e-6))
    if at_rest:
        qd[0] = 0.0
    qdd = np.diff(qd, axis=0) / plan.dt[:, None]
    force = plan.foot_force.copy()
    force[~schedule.stance] = 0.0
    torque = np.zeros((n, 12))
    for k in range(n):
        force[k], torque[k] = balanced_inputs(symbolic, q[k], qd[k], qdd[k], force[k],
                                              schedule.stance[k])
    return Seed(q=q, qd=qd, qdd=qdd, torque=torque, force=force,
                com=plan.base_position.copy(), euler=euler)


FORCE_REGULARIZATION = 1e-3
"""Weight of the plan's forces against the base rows in :func:`balanced_inputs` (1/N)."""


def balanced_inputs(symbolic, q, qd, qdd, reference, stance):
    """(forces (4, 3), torques (12,)) for the motion (q, q̇, q̈): the stance forces nearest to
    `reference` that zero the base rows of the equations of motion, in least squares."""
    generalized = np.asarray(symbolic.inverse_dynamics(q, qd, qdd, np.zeros((3, 4)))).ravel()
    feet = [i for i in range(4) if stance[i]]
    force = np.zeros((4, 3))
    if feet:
        columns = []  # each force component's generalized force (the equations are linear in f)
        for i in feet:
            for axis in range(3):
                unit = np.zeros((3, 4))
                unit[axis, i] = 1.0
                columns.append(generalized - np.asarray(
                    symbolic.inverse_dynamics(q, qd, qdd, unit)).ravel())
        jacobian_t = np.array(columns).T  # (18, 3 · stance feet): Σ Jᵀ f
        weight = FORCE_REGULARIZATION
        lhs = np.vstack([jacobian_t[:6], weight * np.eye(len(columns))])
        rhs = np.concatenate([generalized[:6], weight * reference[feet].ravel()])
        force[feet] = np.linalg.lstsq(lhs, rhs, rcond=None)[0].reshape(-1, 3)
    torque = np.asarray(symbolic.inverse_dynamics(q, qd, qdd, force.T)).ravel()[6:]
    return force, torque
