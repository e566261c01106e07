"""The full robot as CasADi expressions: kinematics and rigid-body dynamics from its URDF.

Pinocchio reads the URDF (joint placements, axes, link inertias with every fixed-joint link
merged into its moving body); the expressions are built here because pinocchio's CasADi
bindings are not in its PyPI wheel.

Generalized coordinates ``q = (p, e, θ)``, 18 values: the base link origin ``p`` (world, m),
the base orientation as Euler ZYX angles ``e = (yaw, pitch, roll)`` (rad, the plan's
convention, ``R = Rz(yaw) Ry(pitch) Rx(roll)``) and the 12 leg joint angles ``θ`` in leg
order (feet LH, RH, LF, RF, three joints each, hip to knee). The generalized velocity is
``q̇`` itself (Euler rates), so ``d/dt q = q̇`` holds exactly and the equations of motion are
Lagrange's:

    M(q) q̈ + h(q, q̇) = Sᵀ τ + Σ_i J_i(q)ᵀ f_i,

with ``J_i = ∂r_i/∂q`` the Jacobian of foot point ``i`` and ``f_i`` the force of the ground
on it (world frame, N). The left side is computed by the recursive Newton-Euler algorithm
(world axes), whose base wrench maps to the Euler coordinates by ``Q_p = f``,
``Q_e = E(e)ᵀ n`` (``ω = E(e) ė``); nothing is approximated. Euler angles are singular at
pitch ±π/2, far from any walking motion. The tests compare every function with pinocchio.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ciplan.errors import InputError

GRAVITY = 9.81

_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
         "JointModelRZ": (0.0, 0.0, 1.0)}


def euler_zyx_rotation(e):
    """R = Rz(yaw) Ry(pitch) Rx(roll) of e = (yaw, pitch, roll), as a CasADi 3x3."""
    yaw, pitch, roll = e[0], e[1], e[2]
    cy, sy, cp, sp, cr, sr = (ca.cos(yaw), ca.sin(yaw), ca.cos(pitch), ca.sin(pitch),
                              ca.cos(roll), ca.sin(roll))
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr))


def euler_rate_to_world_angular_velocity(e):
    """E(e) with ω_world = E(e) ė for ZYX Euler angles."""
    yaw, pitch = e[0], e[1]
    return ca.vertcat(
        ca.horzcat(0, -ca.sin(yaw), ca.cos(yaw) * ca.cos(pitch)),
        ca.horzcat(0, ca.cos(yaw), ca.sin(yaw) * ca.cos(pitch)),
        ca.horzcat(1, 0, -ca.sin(pitch)))


def _axis_rotation(axis: np.ndarray, angle):
    """Rodrigues' rotation about a unit axis (constant) by a symbolic angle."""
    k = ca.DM([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def _robot_name(robot) -> str:
    """The name of `robot` as :func:`full_robot` takes it (a plan's entry: its "name")."""
    if isinstance(robot, dict):
        return str(robot.get("name", "robot"))
    return Path(str(robot)).stem


@dataclass
class FullRobot:
    """Numbers of the full robot read from its URDF (through pinocchio), leg order."""

    name: str
    joint_names: list[str]
    parent: list[int]
    """Parent body of each leg joint's body: −1 is the base, else an index into the joints."""
    placement_rotation: list[np.ndarray]
    placement_translation: list[np.ndarray]
    axis: list[np.ndarray]
    body_mass: list[float]
    """Mass of the base (index 0) and of each joint's body (1 + joint index), kg."""
    body_com: list[np.ndarray]
    body_inertia: list[np.ndarray]
    foot_joint: list[int]
    foot_offset: list[np.ndarray]
    """Foot-sphere centre in the frame of its leg's last joint, m."""
    foot_radius: float
    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity_limit: np.ndarray
    effort_limit: np.ndarray
    standing: np.ndarray
    com_in_base: np.ndarray
    """Whole-body CoM in the base frame at the standing joint angles, m."""

    @property
    def mass(self) -> float:
        return float(sum(self.body_mass))


def full_robot(robot) -> FullRobot:
    """Read robot `robot` (a shipped name, robot file or a plan's robot entry, as
    :func:`ciplan.sim.model.load_models` takes it) from its URDF, as the simulation does."""

    from ciplan.sim.model import load_models

    models = load_models(robot)
    model = models.pin_model
    leg_joints = [model.getJointId(n) for n in models.joint_names]
    index = {j: k for k, j in enumerate(leg_joints)}
    parent, rot, trans, axis = [], [], [], []
    for j in leg_joints:
        joint = model.joints[j]
        kind = joint.shortname()
        if kind in _AXES:
            axis.append(np.array(_AXES[kind]))
        elif kind == "JointModelRevoluteUnaligned":
            axis.append(np.asarray(joint.extract().axis, dtype=float))
        else:
            raise InputError(f"polish: joint {model.names[j]} is a {kind}; only revolute leg "
                             "joints are modelled")
        p = model.parents[j]
        if p != 1 and p not in index:
            raise InputError(f"polish: joint {model.names[j]} hangs from a joint that is not a "
                             "leg joint")
        parent.append(-1 if p == 1 else index[p])
        rot.append(np.array(model.jointPlacements[j].rotation))
        trans.append(np.array(model.jointPlacements[j].translation))
    bodies = [1] + leg_joints
    feet_joint, feet_offset = [], []
    for frame_id, centre in zip(models.foot_frame_ids, models.foot_offsets):
        frame = model.frames[frame_id]
        if frame.parentJoint not in index:
            raise InputError("polish: a foot frame is not on a leg joint")
        feet_joint.append(index[frame.parentJoint])
        feet_offset.append(np.array(frame.placement.rotation) @ centre
                           + np.array(frame.placement.translation))
    return FullRobot(
        name=_robot_name(robot), joint_names=list(models.joint_names), parent=parent,
        placement_rotation=rot, placement_translation=trans, axis=axis,
        body_mass=[float(model.inertias[b].mass) for b in bodies],
        body_com=[np.array(model.inertias[b].lever) for b in bodies],
        body_inertia=[np.array(model.inertias[b].inertia) for b in bodies],
        foot_joint=feet_joint, foot_offset=feet_offset, foot_radius=models.foot_radius,
        position_lower=models.position_lower.copy(), position_upper=models.position_upper.copy(),
        velocity_limit=models.velocity_limit.copy(), effort_limit=models.effort_limit.copy(),
        standing=models.standing_q.copy(),
        com_in_base=np.asarray(models.com_offset, dtype=float).copy(),
    )


class SymbolicRobot:
    """CasADi functions of the full robot (see the module docstring for q and the EOM).

    * ``feet(q) -> (3, 4)``: foot contact points, world, m: where each foot sphere touches
      ``terrain`` when it does (``ciplan.model.legs.FootSphere``: the centre is the contact
      point plus the radius along the normal of the terrain smoothed by the radius, as MR's
      leg postures and the verifiers place it; on level ground, or without a terrain, the
      centre − radius · e_z, the sphere's lowest point);
    * ``centres(q) -> (3, 4)``: the foot-sphere centres, world, m;
    * ``centre_accelerations(q, qd, qdd) -> (3, 4)``: their accelerations ``J_c(q) q̈ +
      J̇_c(q, q̇) q̇``, world, m/s² (the stance feet's constraints of the polish's
      ``stance_contact = "reactions"``: zero at every RK4 stage of a stance);
    * ``com(q) -> (3,)``: whole-body CoM, world, m;
    * ``joint_frames(q) -> ((3, 12), (3, 36))``: each leg joint's origin (world, m) and the
      rotation of the body it moves (3x3 blocks side by side), leg order;
    * ``inverse_dynamics(q, qd, qdd, f) -> (18,)``: ``M q̈ + h − Σ Jᵀ f``, the generalized
      force the actuators must supply (N, N·m; the first six rows must vanish, the last
      twelve are the joint torques).
    """

    def __init__(self, robot: FullRobot, terrain=None):
        from ciplan.model.legs import FootSphere

        self.robot, self.terrain = robot, terrain
        q = ca.SX.sym("q", 18)
        qd = ca.SX.sym("qd", 18)
        qdd = ca.SX.sym("qdd", 18)
        forces = ca.SX.sym("f", 3, 4)
        base_rotation = euler_zyx_rotation(q[3:6])
        rotations, origins = [], []
        for k in range(12):
            if robot.parent[k] < 0:
                r_parent, p_parent = base_rotation, q[0:3]
            else:
                r_parent, p_parent = rotations[robot.parent[k]], origins[robot.parent[k]]
            r_joint = r_parent @ ca.DM(robot.placement_rotation[k])
            origins.append(p_parent + r_parent @ ca.DM(robot.placement_translation[k]))
            rotations.append(r_joint @ _axis_rotation(robot.axis[k], q[6 + k]))
        body_rotation = [base_rotation] + rotations
        body_origin = [q[0:3]] + origins
        mass = robot.mass
        centres = [o + r @ ca.DM(c) for o, r, c in zip(body_origin, body_rotation, robot.body_com)]
        com = sum((m * c for m, c in zip(robot.body_mass, centres)), ca.SX.zeros(3)) / mass
        sphere_centres = [origins[j] + rotations[j] @ ca.DM(offset)
                          for j, offset in zip(robot.foot_joint, robot.foot_offset)]
        # the ground forces act through the sphere centres (the verifier's pinocchio frames):
        # the equations of motion take the Jacobians of these points, whose offset from the
        # centres is constant
        lowest = ca.horzcat(*[centre - ca.DM([0, 0, robot.foot_radius])
                              for centre in sphere_centres])

        # Recursive Newton-Euler in world axes: gravity enters as an upward acceleration of
        # the base; velocities and accelerations outward, wrenches (about each joint origin)
        # inward.
        euler_map = euler_rate_to_world_angular_velocity(q[3:6])
        omega = [euler_map @ qd[3:6]]
        alpha = [euler_map @ qdd[3:6] + ca.jtimes(euler_map @ qd[3:6], q, qd)]
        accel = [qdd[0:3] + ca.DM([0.0, 0.0, GRAVITY])]  # of each body's origin
        axes = []
        for k in range(12):
            b = robot.parent[k] + 1  # parent body (0: base)
            z = rotations[k] @ ca.DM(robot.axis[k])
            axes.append(z)
            arm = body_origin[k + 1] - body_origin[b]
            accel.append(accel[b] + ca.cross(alpha[b], arm)
                         + ca.cross(omega[b], ca.cross(omega[b], arm)))
            omega.append(omega[b] + z * qd[6 + k])
            alpha.append(alpha[b] + z * qdd[6 + k] + ca.cross(omega[b], z * qd[6 + k]))
        force, moment = [], []
        for b in range(13):
            arm = centres[b] - body_origin[b]
            com_accel = accel[b] + ca.cross(alpha[b], arm) + ca.cross(omega[b], ca.cross(omega[b], arm))
            inertia = body_rotation[b] @ ca.DM(robot.body_inertia[b]) @ body_rotation[b].T
            force.append(robot.body_mass[b] * com_accel)
            moment.append(inertia @ alpha[b] + ca.cross(omega[b], inertia @ omega[b])
                          + ca.cross(arm, force[b]))
        for k in reversed(range(12)):  # children come after their parents
            b, child = robot.parent[k] + 1, k + 1
            force[b] = force[b] + force[child]
            moment[b] = moment[b] + moment[child] + ca.cross(
                body_origin[child] - body_origin[b], force[child])
        generalized = ca.vertcat(force[0], euler_map.T @ moment[0],
                                 *[ca.dot(axes[k], moment[k + 1]) for k in range(12)])
        for i in range(4):
            generalized -= ca.jacobian(lowest[:, i], q).T @ forces[:, i]

        self.centres = ca.Function("centres", [q], [ca.horzcat(*sphere_centres)])
        centre_points = ca.vec(ca.horzcat(*sphere_centres))
        centre_velocities = ca.jtimes(centre_points, q, qd)
        self.centre_accelerations = ca.Function(
            "centre_accelerations", [q, qd, qdd],
            [ca.reshape(ca.jtimes(centre_velocities, q, qd) + ca.jtimes(centre_points, q, qdd),
                        3, 4)])
        self.feet, self.feet_velocity = self._contact_functions(
            FootSphere(terrain, robot.foot_radius), q, qd, lowest)
        self.com = ca.Function("com", [q], [com])
        self.joint_frames = ca.Function("joint_frames", [q],
                                        [ca.horzcat(*origins), ca.horzcat(*rotations)])
        self.com_velocity = ca.Function("com_velocity", [q, qd], [ca.jtimes(com, q, qd)])
        self.inverse_dynamics = ca.Function("inverse_dynamics", [q, qd, qdd, forces],
                                            [generalized])

    def _contact_functions(self, sphere, q, qd, lowest) -> tuple[ca.Function, ca.Function]:
        """(feet, feet_velocity): the contact points of ``sphere`` (a FootSphere) as functions
        of q (and q̇); on level ground the spheres' lowest points ``lowest`` (SX of q)."""
        points = lowest
        if not sphere.level:  # MX over an elevation map (its interpolant is an MX operation)
            symbol = ca.MX if sphere.terrain.needs_mx else ca.SX
            q, qd = symbol.sym("q", 18), symbol.sym("qd", 18)
            centres = self.centres(q)
            points = ca.horzcat(*[sphere.contact_point(centres[:, i]) for i in range(4)])
        return (ca.Function("feet", [q], [points]),
                ca.Function("feet_velocity", [q, qd],
                            [ca.reshape(ca.jtimes(ca.vec(points), q, qd), 3, 4)]))
