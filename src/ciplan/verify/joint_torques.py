"""Static joint torques of an SRB plan at its posture, with pinocchio as the model.

Nothing here is shared with the planner's torque condition (``ciplan.conditions``,
``ciplan.model.legs``): pinocchio reads the URDF (foot spheres from its collision geometry),
the legs' joint angles come from pinocchio's own kinematics by a damped Newton iteration, and
the torques from its frame Jacobians in the world frame.

For every interval k the plan's force f_i(k) acts with the state it leads to (sample k + 1,
as every contact check pairs them). There the base link stands at ``p = c − R c_B`` (c the
plan's CoM, R its orientation, c_B the whole-body CoM in the base frame at the standing
joint angles of the robot's import: the SRB's CoM is fixed in its body); each leg's joint
angles put its foot-sphere centre at the plan's foot point + radius · n, n the unit normal of
the terrain smoothed by the radius there (e_z on level ground), so that the sphere touches
the terrain at the foot point; the torques are
``τ = −J_leg(q)ᵀ f`` (J the world-aligned Jacobian of the sphere centre, the leg's three
columns): the torques that hold the ground forces statically, leg inertia and weight
neglected as the SRB neglects them.
"""

from __future__ import annotations

import numpy as np

from ciplan.errors import InputError

NEWTON_ITERATIONS = 60
"""Damped Newton steps per sample of the legs' inverse kinematics (each sample from the last)."""


class LegTorqueModel:
    """The robot's legs in pinocchio: joint angles of foot points and static torques."""

    def __init__(self, robot):
        from ciplan.robots.urdf_import import standing_joint_angles
        from ciplan.verify.pinocchio_feet import foot_sphere_model

        feet = foot_sphere_model(robot, "torque_check_")
        pin, model, urdf, srdf = feet.pin, feet.model, feet.urdf, feet.srdf
        self.pin, self.frames, self.radius = pin, feet.frames, feet.radius
        self.geometry, self.foot_spheres = feet.geometry, feet.spheres
        self.q_index, self.v_index = [], []
        for frame_name, frame_id in zip(robot.foot_frames, self.frames):
            chain, joint = [], model.frames[frame_id].parentJoint
            while joint > 1:  # joint 1 is the free flyer
                chain.append(joint)
                joint = model.parents[joint]
            if len(chain) != 3:
                raise InputError(f"foot frame {frame_name} is not on a leg of three joints")
            chain.reverse()  # hip to knee
            self.q_index.append([model.joints[j].idx_q for j in chain])
            self.v_index.append([model.joints[j].idx_v for j in chain])
        self.model, self.data = model, model.createData()
        self.q_index, self.v_index = np.array(self.q_index), np.array(self.v_index)
        self.effort = np.array(model.effortLimit)[self.v_index]  # (4, 3)
        self.lower = np.array(model.lowerPositionLimit)[self.q_index]
        self.upper = np.array(model.upperPositionLimit)[self.q_index]
        standing = standing_joint_angles(urdf, srdf, robot.foot_frames, robot.srdf_state,
                                         robot.standing_base_height)
        q = pin.neutral(model)
        for name, angle in standing.items():
            q[model.joints[model.getJointId(name)].idx_q] = angle
        self.standing = q
        self.com_in_base = np.array(pin.centerOfMass(model, model.createData(), q))

    def posture(self, com, rotation, feet, guess, normals):
        """(q, each foot's error (4,) in m) of the base pose (CoM, rotation) with each leg's
        sphere centre at ``feet`` (4, 3) + radius·``normals`` (4, 3, unit), from configuration
        ``guess``."""
        pin = self.pin
        q = guess.copy()
        q[:3] = com - rotation @ self.com_in_base
        q[3:7] = pin.Quaternion(rotation).coeffs()
        targets = feet + self.radius[:, None] * normals
        error = np.inf
        for _ in range(NEWTON_ITERATIONS):
            errors, jacobians = self._centres(q, targets)
            error = float(np.abs(errors).max())
            if error < 1e-10:
                break
            for leg in range(4):
                jacobian = jacobians[leg][:, self.v_index[leg]]
                step = np.linalg.solve(jacobian.T @ jacobian + 1e-9 * np.eye(3),
                                       jacobian.T @ errors[leg])
                step *= min(1.0, 0.3 / max(np.abs(step).max(), 1e-12))
                q[self.q_index[leg]] = np.clip(q[self.q_index[leg]] + step, self.lower[leg],
                                               self.upper[leg])
        errors, _ = self._centres(q, targets)
        return q, np.linalg.norm(errors, axis=1)

    def _centres(self, q, targets):
        pin = self.pin
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        errors = np.array([targets[i] - self.data.oMf[f].translation
                           for i, f in enumerate(self.frames)])
        jacobians = [pin.getFrameJacobian(self.model, self.data, f,
                                          pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
                     for f in self.frames]
        return errors, jacobians

    def torques(self, q, forces):
        """(4, 3) joint torques −J_legᵀ f holding ground forces (4, 3, world, N) at q, N·m."""
        pin = self.pin
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        result = np.zeros((4, 3))
        for leg, frame in enumerate(self.frames):
            jacobian = pin.getFrameJacobian(self.model, self.data, frame,
                                            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
            result[leg] = -jacobian[:, self.v_index[leg]].T @ forces[leg]
        return result


def plan_postures(plan, legs: LegTorqueModel, terrain, rotations: np.ndarray):
    """(q (N, nq), reach error (N, 4) m): the robot's configuration at samples 1..N of
    ``plan`` on ``terrain`` (rotations (N+1, 3, 3) its base orientations), each from the
    last."""
    n = plan.n_intervals
    postures, reach = np.zeros((n, legs.model.nq)), np.zeros((n, 4))
    feet = plan.foot_position[1:]
    # the normal of the terrain smoothed by the foot radius, as a sphere rolling over an edge
    # narrower than it meets it (a broad face's own normal)
    normals = (np.broadcast_to([0.0, 0.0, 1.0], feet.shape) if terrain.is_level
               else np.stack([terrain.smoothed(float(radius)).normal(feet[:, i, 0], feet[:, i, 1])
                              for i, radius in enumerate(legs.radius)], axis=1))
    q = legs.standing.copy()
    for k in range(n):
        q, reach[k] = legs.posture(plan.base_position[k + 1], rotations[k + 1], feet[k], q,
                                   normals[k])
        postures[k] = q
    return postures, reach


def static_joint_torques(plan, robot, terrain, rotations: np.ndarray) -> dict[str, np.ndarray]:
    """Per interval of ``plan`` on ``terrain`` (rotations (N+1, 3, 3) its base orientations):
    ``torque`` (N, 4, 3) N·m, ``ratio`` (N, 4, 3) |τ| / effort limit, ``reach_error`` (N, 4)
    m, the distance of each foot-sphere centre from where the plan puts it."""
    legs = LegTorqueModel(robot)
    postures, reach = plan_postures(plan, legs, terrain, rotations)
    torque = np.array([legs.torques(q, plan.foot_force[k]) for k, q in enumerate(postures)])
    torque = torque.reshape(plan.n_intervals, 4, 3)
    return {"torque": torque, "ratio": np.abs(torque) / legs.effort[None], "reach_error": reach}
