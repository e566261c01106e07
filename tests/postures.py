"""A posture of the full robot as both pinocchio and the plan see it, for the tests of MR's
posture conditions (joint torques, shank clearance) against pinocchio's model."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ciplan.model.srb import pack_state
from ciplan.verify.checks import rotation_zyx


def posture(reference, theta, com, euler):
    """(pinocchio configuration, plan state) of leg joint angles θ (12, rad) with the CoM at
    ``com`` (m) and ZYX Euler angles ``euler`` (rad); ``reference`` is the verifier's
    ``LegTorqueModel``. The plan state's feet are pinocchio's soles, velocities and
    accelerations zero."""
    rotation = rotation_zyx(euler)
    q = reference.standing.copy()
    q[reference.q_index.ravel()] = theta
    q[:3] = com - rotation @ reference.com_in_base
    q[3:7] = pin.Quaternion(rotation).coeffs()
    pin.framesForwardKinematics(reference.model, reference.data, q)
    feet = np.array([reference.data.oMf[f].translation for f in reference.frames])
    feet[:, 2] -= reference.radius
    return q, pack_state(com, euler, np.zeros(3), np.zeros(3), feet, np.zeros((4, 3)))
