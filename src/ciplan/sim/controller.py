"""Whole-body tracking controller of an SRB plan on the full robot (pinocchio).

Per control tick (``SimSettings.control_rate``):

1. **Reference**: the plan sampled at t (states linearly interpolated, forces and contact modes
   held over their interval); the plan's base position is the CoM, so the base link's
   reference is ``p = c − R · c_B`` with ``c_B`` the CoM in the base frame at the standing
   configuration. Swing feet get a clearance bump over their planned height; after the
   plan's end the final stance carries the weight.
2. **Inverse kinematics** of each leg (damped Newton on the 3 joints, warm-started): the
   foot-sphere centre relative to the base, the sphere touching the terrain at the plan's
   foot point (``ciplan.model.legs.FootSphere``: radius · e_z above it on level ground).
   Stance legs use the reference base pose (so their PD pushes the base toward the plan);
   swing legs use the measured base pose (so the foot lands where planned).
3. **Wrench QP** over the stance feet: the plan's net force and moment about the CoM plus a
   PD correction (CoM position/velocity, orientation/angular velocity) scaled by the
   robot's mass and centroidal inertia, distributed with friction pyramids and normal force
   bounds and each support leg's joint torques within a margin of the effort limits,
   staying close to the plan's forces (quadprog through qpsolvers).
4. **Feed-forward torques**: ``τ_ff = h_j(q, v) + M_jj q̈_ref − Σ_stance J_iᵀ f_i``, with
   ``h`` the nonlinear effects (gravity and Coriolis) of the floating-base model, ``M_jj``
   the joint block of its mass matrix, ``q̈_ref`` the swing legs' joint accelerations for
   the plan's foot accelerations, and ``f_i`` the force of the ground on foot i (hence the
   minus sign: the leg pushes the ground with −f_i).

At the physics rate, the drives' loop adds joint PD toward the IK references:
``τ = τ_ff + K_p (q_ref − q) + K_d (q̇_ref − q̇)``, clipped to the URDF effort limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ciplan.sim.model import RobotModels
from ciplan.sim.settings import SimSettings
from ciplan.sim.terrain import FootGround
from ciplan.terrain import terrain_from_description

GRAVITY = np.array([0.0, 0.0, -9.81])
STANCE_CORRECTION_RAMP = 0.1
"""Time after touchdown over which a polished plan's support-leg correction is phased in, s
(:meth:`PolishedPlanController._stance_on_measured_feet`): a step in the joint references
at touchdown saturated the drives."""
KNEE_MIN_BEND = 0.1
"""Least knee flexion (rad) the leg inverse kinematics may ask for."""
LEG_JACOBIAN_DAMPING = 1e-4
"""Damping λ of the legs' damped least-squares inverse (JᵀJ + λI)⁻¹Jᵀ, m²
(``damped_inverse``)."""
PATH_SAMPLES = 24
"""Points at which a foot's straight way to its target is checked against the terrain."""
PATH_TOLERANCE = 0.003
"""How far the terrain may come through a foot's way before it counts as in the way, m (a
loaded foot sinks about 1 mm into MuJoCo's soft ground; the foot map is sampled every 5 mm)."""


def euler_zyx_matrix(euler: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for (yaw, pitch, roll)."""
    yaw, pitch, roll = euler
    cy, sy, cp, sp, cr, sr = (np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch),
                              np.cos(roll), np.sin(roll))
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def matrix_euler_zyx(rot: np.ndarray) -> np.ndarray:
    """(yaw, pitch, roll) of a rotation matrix."""
    pitch = -np.arcsin(np.clip(rot[2, 0], -1.0, 1.0))
    yaw = np.arctan2(rot[1, 0], rot[0, 0])
    roll = np.arctan2(rot[2, 1], rot[2, 2])
    return np.array([yaw, pitch, roll])


def rotation_log(rot: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix (axis times angle)."""
    cos = np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    if angle < 1e-6:
        return 0.5 * axis
    return angle / (2.0 * np.sin(angle)) * axis


def damped_inverse(leg_jacobian: np.ndarray) -> np.ndarray:
    """(3, 3) damped least-squares inverse of a leg's foot Jacobian (3, 3): foot motion (m)
    to joint motion (rad), well defined at a stretched leg."""
    return np.linalg.solve(leg_jacobian.T @ leg_jacobian + LEG_JACOBIAN_DAMPING * np.eye(3),
                           leg_jacobian.T)


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (faster than np.cross for small arrays)."""
    a, b = np.asarray(a), np.asarray(b)
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


@dataclass
class Reference:
    """The plan at one instant (world frame)."""

    com: np.ndarray
    rotation: np.ndarray
    euler: np.ndarray
    com_velocity: np.ndarray
    angular_velocity: np.ndarray
    feet: np.ndarray
    feet_velocity: np.ndarray
    feet_acceleration: np.ndarray
    forces: np.ndarray
    stance: np.ndarray


class PlanReference:
    """Samples a plan at any time; after its end, its final state is held at rest.

    On uneven terrain (a `ground` that is not level) the feet of a forward-Euler plan
    (``integrator`` ``"forward_euler"``, every SRB plan) are taken one sample ahead of the
    base: there ``foot_k+1 = foot_k + dt_k · v_k`` and the verifier pairs interval k's force
    with the foot at sample k + 1, so a swing foot starts to move at the sample after its
    planned lift-off and stands on its foothold only at the sample after its planned
    touchdown. One sample ahead, the swing reference leaves at the planned lift-off and
    reaches the foothold at the planned touchdown; followed in time, it reaches the foothold
    one interval late and the feet touch down on the way, 3.9 cm short of their footholds on
    average (40 plans). A foot short of its foothold is what meets step edges; on level
    ground it is harmless, and there the lead measured worse (one of 13 flat plans no longer
    tracked), so level ground keeps the plan's timing (benchmarks/results/terrain_tracking.md).
    A polished plan's feet (on the terrain at every stance node) are taken as they are.

    Swing feet get ``swing_clearance · sin²(π s)`` added to their planned height, s the
    phase (0 → 1) of their swing in the plan's contact schedule: the planner's swing feet
    may skim the ground (its contact model only asks for z ≥ 0), which on the real robot
    would drag the foot along the ground and leave it short of its foothold. With a
    `ground` (:class:`~ciplan.sim.terrain.FootGround`), the bump is added over the higher of
    the planned height and the height at which the foot *sphere* clears the terrain there:
    the plan's foot is a point, which may pass 1 cm from a step edge that the 3 cm sphere
    would hit. On level ground the two are the same.
    """

    def __init__(self, plan, stance_threshold: float, swing_clearance: float = 0.0,
                 ground=None):
        self.plan = plan
        self.t = plan.t - plan.t[0]
        self.end = float(self.t[-1])
        self.euler = plan.base_euler_zyx.copy()
        self.euler[:, 0] = np.unwrap(self.euler[:, 0])
        self.stance = plan.contact > stance_threshold
        self.clearance = float(swing_clearance)
        self.ground = ground
        uneven = ground is not None and ground.level is None
        self.foot_lead = 1 if uneven and plan.integrator == "forward_euler" else 0
        """Samples by which the feet are taken ahead of the base and the forces."""
        n = len(self.stance)
        self.swing_start = np.full((n, 4), np.nan)
        self.swing_end = np.full((n, 4), np.nan)
        for foot in range(4):
            k = 0
            while k < n:
                if self.stance[k, foot]:
                    k += 1
                    continue
                end = k
                while end < n and not self.stance[end, foot]:
                    end += 1
                self.swing_start[k:end, foot] = self.t[k]
                self.swing_end[k:end, foot] = self.t[end]
                k = end
        # after the end: the final stance (all feet if the plan ends in flight) carries the
        # weight with no moment about the CoM (the last interval's forces may be braking)
        final = self.stance[-1].copy() if np.any(self.stance[-1]) else np.ones(4, bool)
        self.final_stance = final
        self.final_forces = np.zeros((4, 3))
        weight = np.array([0.0, 0.0, float(plan.robot.get("mass", 0.0))
                           * float(plan.robot.get("gravity", 9.81))])
        levers = plan.foot_position[-1][final] - plan.base_position[-1]
        a = np.vstack([np.hstack([np.eye(3)] * len(levers)),
                       np.hstack([skew(r) for r in levers])])
        split = np.linalg.lstsq(a, np.concatenate([weight, np.zeros(3)]), rcond=None)[0]
        self.final_forces[final] = split.reshape(-1, 3)

    def _lerp(self, array: np.ndarray, t: float, lead: int = 0) -> np.ndarray:
        """A plan array (N+1, ...) at t, linear between samples, ``lead`` samples ahead (held
        at its last); before the start its first sample, after the end its last."""
        if t >= self.end:
            return array[-1].copy()
        k = self.interval(t)
        w = max(t - self.t[k], 0.0) / (self.t[k + 1] - self.t[k])
        last = len(array) - 1
        return (1 - w) * array[min(k + lead, last)] + w * array[min(k + 1 + lead, last)]

    def interval(self, t: float) -> int:
        n = len(self.t) - 1
        return int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, n - 1))

    def at(self, t: float) -> Reference:
        p = self.plan
        k = self.interval(t)
        after = t >= self.end
        euler = self._lerp(self.euler, t)
        feet = self._lerp(p.foot_position, t, self.foot_lead)
        feet_velocity = np.zeros((4, 3)) if after else self._lerp(p.foot_velocity, t, self.foot_lead)
        feet_acceleration = (np.zeros((4, 3)) if after else p.foot_acceleration[
            min(k + self.foot_lead, len(p.foot_acceleration) - 1)].copy())
        if self.clearance > 0 and not after:
            swing = ~self.stance[k]
            duration = self.swing_end[k, swing] - self.swing_start[k, swing]
            phase = np.clip((t - self.swing_start[k, swing]) / duration, 0.0, 1.0)
            h = self.clearance
            if self.ground is not None:  # the sphere's centre at least where it rests
                offset = self.ground.sphere.offset(feet[swing])
                sphere_floor = (self.ground.rest_height(feet[swing, :2] + offset[:, :2])
                                - offset[:, 2])
                feet[swing, 2] = np.maximum(feet[swing, 2], sphere_floor)
            feet[swing, 2] += h * np.sin(np.pi * phase) ** 2
            feet_velocity[swing, 2] += h * np.pi / duration * np.sin(2 * np.pi * phase)
            feet_acceleration[swing, 2] += (2 * h * np.pi ** 2 / duration ** 2
                                            * np.cos(2 * np.pi * phase))
        return Reference(
            com=self._lerp(p.base_position, t),
            rotation=euler_zyx_matrix(euler), euler=euler,
            com_velocity=np.zeros(3) if after else self._lerp(p.base_linear_velocity, t),
            angular_velocity=np.zeros(3) if after else self._lerp(p.base_angular_velocity, t),
            feet=feet, feet_velocity=feet_velocity, feet_acceleration=feet_acceleration,
            forces=(self.final_forces if after else p.foot_force[k]).copy(),
            stance=(self.final_stance if after else self.stance[k]).copy(),
        )


class Kinematics:
    """Pinocchio computations on the full robot: feet, Jacobians, CoM, nonlinear effects."""

    def __init__(self, models: RobotModels):
        import pinocchio as pin

        self.pin = pin
        self.models = models
        self.model = models.pin_model
        self.data = self.model.createData()
        self.mass = float(pin.computeTotalMass(self.model))
        self.leg_q = models.pin_q_index.reshape(4, 3)
        self.leg_v = models.pin_v_index.reshape(4, 3)
        # IK joint limits: the URDF's, narrowed to ±π/2 around the standing posture for the
        # joints that can turn several times (the flexion joints), and each knee kept bent
        # the way it is when standing (never through straight, where the leg is singular):
        # IK never flips a knee.
        standing = models.standing_q
        lower = np.maximum(models.position_lower, standing - np.pi / 2)
        upper = np.minimum(models.position_upper, standing + np.pi / 2)
        for knee in range(2, 12, 3):
            if standing[knee] < 0:
                upper[knee] = min(upper[knee], -KNEE_MIN_BEND)
            else:
                lower[knee] = max(lower[knee], KNEE_MIN_BEND)
        self.ik_lower, self.ik_upper = lower, upper

    def configuration(self, base_position, base_rotation, joints) -> np.ndarray:
        pin = self.pin
        q = pin.neutral(self.model)
        q[:3] = base_position
        q[3:7] = pin.Quaternion(base_rotation).coeffs()
        q[self.models.pin_q_index] = joints
        return q

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Kinematics, Jacobians, CoM and nonlinear effects at (q, v)."""
        pin = self.pin
        pin.computeJointJacobians(self.model, self.data, q)
        pin.forwardKinematics(self.model, self.data, q, v)
        pin.updateFramePlacements(self.model, self.data)
        pin.centerOfMass(self.model, self.data, q, v, False)
        self.nle = pin.nonLinearEffects(self.model, self.data, q, v)
        self.mass_matrix = pin.crba(self.model, self.data, q)
        self.q, self.v = q, v

    def feet(self) -> tuple[np.ndarray, np.ndarray]:
        """Foot-sphere centres (4, 3) and their translation Jacobians (4, 3, nv), world."""
        pin = self.pin
        positions = np.zeros((4, 3))
        jacobians = np.zeros((4, 3, self.model.nv))
        for i, frame in enumerate(self.models.foot_frame_ids):
            placement = self.data.oMf[frame]
            offset = placement.rotation @ self.models.foot_offsets[i]
            positions[i] = placement.translation + offset
            jac = pin.getFrameJacobian(self.model, self.data, frame,
                                       pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            jacobians[i] = jac[:3] - skew(offset) @ jac[3:]
        return positions, jacobians

    def centroidal_inertia(self, q: np.ndarray) -> np.ndarray:
        """Rotational composite inertia about the CoM, world axes, (3, 3)."""
        self.pin.ccrba(self.model, self.data, q, np.zeros(self.model.nv))
        return np.array(self.data.Ig.inertia)

    def leg_ik(self, base_position, base_rotation, targets, guess, iterations=12, tol=1e-6,
               legs=(0, 1, 2, 3), max_step=0.3):
        """Joint angles (12, leg order) putting each foot-sphere centre at targets (4, 3).

        Damped Newton per leg (only `legs`; the others keep `guess`), steps of at most
        `max_step` rad, clipped to the joint limits. An unreachable target gives the closest
        reachable posture.
        """
        pin = self.pin
        joints = guess.copy()
        legs = list(legs)
        if not legs:
            return joints
        lower, upper = self.ik_lower, self.ik_upper
        for _ in range(iterations):
            q = self.configuration(base_position, base_rotation, joints)
            pin.computeJointJacobians(self.model, self.data, q)
            pin.updateFramePlacements(self.model, self.data)
            positions, jacobians = self.feet()
            error = targets - positions
            if np.max(np.abs(error[legs])) < tol:
                break
            for leg in legs:
                jac = jacobians[leg][:, self.leg_v[leg]]
                step = np.linalg.solve(jac.T @ jac + LEG_JACOBIAN_DAMPING * np.eye(3),
                                       jac.T @ error[leg])
                step *= min(1.0, max_step / max(np.max(np.abs(step)), 1e-12))
                sl = slice(3 * leg, 3 * leg + 3)
                joints[sl] = np.clip(joints[sl] + step, lower[sl], upper[sl])
        return joints


class WholeBodyController:
    """Computes feed-forward torques and joint references from the plan and the state."""

    def __init__(self, plan, models: RobotModels, settings: SimSettings, mu: float):
        self.models = models
        self.settings = settings
        self.ground = FootGround(terrain_from_description(plan.terrain), models.foot_radius,
                                 plan.foot_position[..., :2])
        # each foot sphere touching the terrain at the plan's foot, as the planner and the
        # verifier place it (on the V trough's walls a centre r·e_z above the foot put the
        # sphere 2 cm into the wall; level ground: r·e_z)
        self.sphere = self.ground.sphere
        self.reference = PlanReference(plan, settings.stance_threshold,
                                       settings.swing_clearance, self.ground)
        self.kin = Kinematics(models)
        self.mu = mu * settings.friction_margin
        self.max_normal_force = float(plan.robot.get("max_normal_force", 1e4)) * 1.5
        self.joint_ref = models.standing_q.copy()
        self.last_forces = np.zeros((4, 3))
        self.lifting = np.zeros(4, bool)
        kp_st, kd_st = np.tile(settings.kp_stance, 4), np.tile(settings.kd_stance, 4)
        # swing legs on uneven terrain: stiffer (their feet must land where planned, in front of
        # and behind step edges; benchmarks/results/terrain_tracking.md)
        level = self.ground.level is not None
        kp_sw = np.tile(settings.kp_swing if level else settings.kp_swing_terrain, 4)
        kd_sw = np.tile(settings.kd_swing if level else settings.kd_swing_terrain, 4)
        self._gains = (kp_st, kd_st, kp_sw, kd_sw)

    def sphere_centres(self, feet: np.ndarray) -> np.ndarray:
        """(4, 3) foot-sphere centres for the plan's feet (4, 3): touching the terrain at
        each foot, along the normal (``FootSphere``), and at least at the height where the
        sphere rests there (``FootGround.rest_height``), m. The second matters only beside
        an edge, where the smoothed normal is not the terrain's and a sphere so placed lies
        in it (up to 2 cm on a 0.1 m step's edge ramp, docs/terrain.md). Measured on the
        0.2 m step's SRB plan: CoM error 0.020 m with the centres r·e_z above the feet,
        0.062 m along the normal alone, 0.036 m with this floor (benchmarks/results/
        terrain_v_trough.md)."""
        centres = self.sphere.centre(feet)
        if self.ground.level is None:
            centres[:, 2] = np.maximum(centres[:, 2], self.ground.rest_height(centres[:, :2]))
        return centres

    def base_reference(self, ref: Reference) -> tuple[np.ndarray, np.ndarray]:
        """Base-link position and linear velocity for the plan's CoM reference."""
        arm = ref.rotation @ self.models.com_offset
        return ref.com - arm, ref.com_velocity - cross(ref.angular_velocity, arm)

    def initial_joints(self, ref: Reference) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles and velocities that put the feet at the plan's initial feet."""
        base, base_velocity = self.base_reference(ref)
        joints = self.kin.leg_ik(base, ref.rotation, self.sphere_centres(ref.feet),
                                 self.models.standing_q, iterations=50)
        q = self.kin.configuration(base, ref.rotation, joints)
        self.kin.update(q, np.zeros(self.kin.model.nv))
        feet, jac = self.kin.feet()
        velocities = np.zeros(12)
        for leg in range(4):
            relative = ref.feet_velocity[leg] - base_velocity - cross(
                ref.angular_velocity, feet[leg] - base)
            velocities[3 * leg:3 * leg + 3] = np.linalg.lstsq(
                jac[leg][:, self.kin.leg_v[leg]], relative, rcond=None)[0]
        self.joint_ref = joints
        return joints, velocities

    def compute(self, t: float, q: np.ndarray, v: np.ndarray,
                in_contact: np.ndarray | None = None) -> dict:
        """Controller outputs at time t for the pinocchio state (q, v).

        `in_contact` (4 bools) tells which feet touch the ground. A foot in planned stance
        carries force only once it touches (or is within ``touchdown_height`` of the terrain
        under it); until then it keeps descending toward its planned foothold (a late
        touchdown). A foot caught on the terrain on its way to its target (a step edge) never
        carries force and is lifted over it (:meth:`_lift_over_terrain`).
        """
        s = self.settings
        ref = self.reference.at(t)
        kin = self.kin
        kin.update(q, v)
        feet, jac = kin.feet()
        com = np.array(kin.data.com[0])
        com_velocity = np.array(kin.data.vcom[0])
        rot = kin.pin.Quaternion(q[3:7]).toRotationMatrix()
        omega = rot @ v[3:6]
        base = q[:3]
        base_velocity = rot @ v[:3]

        # --- support feet: planned stance, touching (or about to), and not held off their
        # foothold by the terrain (a foot caught on a step edge is not down where planned)
        planned = ref.stance
        touching = np.ones(4, bool) if in_contact is None else np.asarray(in_contact, bool)
        # the sphere's foot point (where the plan's foot would be for this centre: on level
        # ground its lowest point) over the terrain right under it (not the centre over where
        # the sphere would rest: next to a step edge that would count a foot still in the air
        # beside the edge)
        points = self.sphere.contact_point(feet)
        near = points[:, 2] - self.ground.height(points[:, :2]) < s.touchdown_height
        targets = self.sphere_centres(ref.feet)
        far = np.linalg.norm(targets[:, :2] - feet[:, :2], axis=1) > self.models.foot_radius
        lifted = self._lift_over_terrain(feet, targets, far)
        blocked = ~np.isnan(lifted[:, 0])
        stance = planned & (touching | near) & ~blocked
        late = planned & ~stance & ~blocked

        # --- inverse kinematics: stance legs on the reference base, swing on the measured
        base_ref, base_ref_velocity = self.base_reference(ref)
        # a late foot over its foothold descends below it; one still short of it goes on at
        # the foothold's height first (descending on the way could catch a step edge)
        descending = late & ~far
        targets[descending, 2] -= s.touchdown_depth
        ref.feet_velocity[descending] = np.array([0.0, 0.0, -s.touchdown_speed])
        ref.feet_acceleration[late] = 0.0
        targets[blocked] = lifted[blocked]
        ref.feet_velocity[blocked] = 0.0
        ref.feet_acceleration[blocked] = 0.0
        joints = kin.leg_ik(base_ref, ref.rotation, targets, self.joint_ref, iterations=3,
                            legs=np.flatnonzero(stance))
        joints = kin.leg_ik(base, rot, targets, joints, iterations=3,
                            legs=np.flatnonzero(~stance))
        if s.max_joint_speed > 0:  # no jumps of the references (IK branch or target jumps)
            step = s.max_joint_speed / s.control_rate
            joints = self.joint_ref + np.clip(joints - self.joint_ref, -step, step)
        self.joint_ref = joints
        kin.update(q, v)  # restore the measured state's kinematics
        joint_velocity_ref = np.zeros(12)
        joint_acceleration_ref = np.zeros(12)
        for leg in range(4):
            if stance[leg]:
                b, bv, w = base_ref, base_ref_velocity, ref.angular_velocity
            else:
                b, bv, w = base, base_velocity, omega
            relative = ref.feet_velocity[leg] - bv - cross(w, feet[leg] - b)
            jl = jac[leg][:, kin.leg_v[leg]]
            damped = damped_inverse(jl)
            joint_velocity_ref[3 * leg:3 * leg + 3] = damped @ relative
            if not stance[leg]:  # swing: the plan's foot acceleration, base taken as steady
                joint_acceleration_ref[3 * leg:3 * leg + 3] = damped @ ref.feet_acceleration[leg]

        # --- desired wrench about the CoM and its distribution over the stance feet
        vi = self.models.pin_v_index
        bias = kin.nle[vi] + kin.mass_matrix[np.ix_(vi, vi)] @ joint_acceleration_ref
        forces = np.zeros((4, 3))
        if np.any(stance):
            plan_forces = np.where(planned[:, None], ref.forces, 0.0)
            inertia = kin.centroidal_inertia(q)
            kin.update(q, v)
            error_rot = rotation_log(ref.rotation @ rot.T)
            force = plan_forces.sum(axis=0) + kin.mass * (
                np.asarray(s.kp_com) * (ref.com - com)
                + np.asarray(s.kd_com) * (ref.com_velocity - com_velocity))
            moment = cross(ref.feet - ref.com, plan_forces).sum(axis=0) + inertia @ (
                np.asarray(s.kp_orientation) * error_rot
                + np.asarray(s.kd_orientation) * (ref.angular_velocity - omega))
            share = plan_forces[stance]
            if np.any(late):  # the late feet's share goes to the feet that are down
                share = share + plan_forces[late].sum(axis=0) / np.count_nonzero(stance)
            legs = np.flatnonzero(stance)
            leg_jacobians = [jac[leg][:, kin.leg_v[leg]] for leg in legs]
            support_bias = self.support_bias(t, bias, jac)
            leg_bias = [support_bias[3 * leg:3 * leg + 3] for leg in legs]
            leg_limits = [self.models.effort_limit[3 * leg:3 * leg + 3] for leg in legs]
            # each foot's friction cone where the plan puts it: a foot that lands a little
            # short of a foothold beyond a step edge rests on the edge, whose tilted normal
            # would leave no vertical force in the cone, and slides onto the top anyway
            frames = self.ground.contact_frames(ref.feet[stance, :2])
            forces[stance] = self._distribute(feet[stance] - com, frames, force, moment, share,
                                              leg_jacobians, leg_bias, leg_limits)
        self.last_forces = forces

        tau_ff = bias.copy()
        for leg in range(4):
            if stance[leg]:
                tau_ff[3 * leg:3 * leg + 3] -= jac[leg][:, kin.leg_v[leg]].T @ forces[leg]
        kp_st, kd_st, kp_sw, kd_sw = self._gains
        st = np.repeat(stance, 3)
        return {
            "tau_ff": tau_ff, "q_ref": joints, "dq_ref": joint_velocity_ref,
            "kp": np.where(st, kp_st, kp_sw), "kd": np.where(st, kd_st, kd_sw),
            "forces": forces, "feet_target": targets, "stance": stance, "planned_stance": planned, "reference": ref,
        }

    def support_bias(self, t: float, bias: np.ndarray, jac) -> np.ndarray:
        """(12,) joint torques ``b`` such that a support leg's feed-forward torque is
        ``b_i − J_iᵀ f_i`` for its QP force ``f_i``: here the gravity, Coriolis and
        reference-acceleration torques (N·m)."""
        return bias

    def _lift_over_terrain(self, feet: np.ndarray, targets: np.ndarray,
                           far: np.ndarray) -> np.ndarray:
        """Targets (4, 3) that take feet over terrain in their way; NaN rows: the way is clear.

        A foot's way is the straight segment from its sphere centre (``feet``) to its target,
        the target raised to where the sphere rests on the terrain there. When the terrain
        comes through that segment by more than ``PATH_TOLERANCE`` (a foot lagging behind its
        swing, or landing short, against a step edge), the foot is sent up to
        ``obstacle_clearance`` above the highest resting height along the segment, moving
        toward its target only as far as the terrain stays below the foot's height, until it
        is half that clearance above that height. Only feet ``far`` from their target are
        lifted (within a foot radius the sphere is over its foothold already, e.g. on the
        edge of a foothold just beyond a step edge). On level ground nothing is in the way.
        """
        lifted = np.full((4, 3), np.nan)
        ground = self.ground
        if ground.level is not None:
            return lifted
        ends = targets.copy()
        ends[:, 2] = np.maximum(targets[:, 2], ground.rest_height(targets[:, :2]))
        fractions = np.linspace(0.0, 1.0, PATH_SAMPLES)
        way = feet[:, None, :] + fractions[None, :, None] * (ends - feet)[:, None, :]
        rest = ground.rest_height(way[..., :2])
        top = rest.max(axis=1)
        in_the_way = np.any(rest - way[..., 2] > PATH_TOLERANCE, axis=1)
        still_below = feet[:, 2] < top + 0.5 * self.settings.obstacle_clearance
        self.lifting = far & (in_the_way | (self.lifting & still_below))
        for foot in np.flatnonzero(self.lifting):
            free = rest[foot] <= feet[foot, 2] + PATH_TOLERANCE
            first_obstacle = int(np.argmin(free)) if not free.all() else PATH_SAMPLES
            advance = fractions[max(first_obstacle - 1, 0)]
            lifted[foot, :2] = feet[foot, :2] + advance * (ends[foot, :2] - feet[foot, :2])
            lifted[foot, 2] = top[foot] + self.settings.obstacle_clearance
        return lifted

    def _distribute(self, arms, frames, force, moment, plan_forces, jacobians, bias,
                    limits) -> np.ndarray:
        """min ‖A f − w‖²_W + λ‖f − f_plan‖² s.t. friction, normal and joint torque bounds.

        Friction: a polygon with ``friction_sides`` sides inscribed in the cone of
        ``mu · friction_margin`` (MuJoCo's cone is round) around each foot's contact normal,
        and the normal force within its bounds, in the foot's contact frame ``frames[i]``
        (rows t1, t2, n; on a slope or an edge the normal is not vertical). Torques: each support leg's
        feed-forward torque ``bias_i − J_iᵀ f_i`` within ``torque_margin`` times the effort
        limit, so that the QP moves force to other feet or gives up wrench instead of
        saturating the drives.
        """
        from qpsolvers import solve_qp

        s = self.settings
        n = len(arms)
        a = np.zeros((6, 3 * n))
        for i in range(n):
            a[:3, 3 * i:3 * i + 3] = np.eye(3)
            a[3:, 3 * i:3 * i + 3] = skew(arms[i])
        w = np.asarray(s.wrench_weights)
        target = np.concatenate([force, moment])
        reg = s.force_regularization
        hessian = a.T @ (w[:, None] * a) + reg * np.eye(3 * n)
        gradient = -(a.T @ (w * target) + reg * plan_forces.reshape(-1))
        sides = max(3, int(s.friction_sides))
        angles = 2 * np.pi * np.arange(sides) / sides
        facet = np.zeros((sides, 3))
        facet[:, 0], facet[:, 1] = np.cos(angles), np.sin(angles)
        facet[:, 2] = -self.mu * np.cos(np.pi / sides)
        rows, bounds = [], []
        for i in range(n):  # rows on the force in the contact frame, frames[i] @ f
            block = np.zeros((sides + 2, 3 * n))
            block[:sides, 3 * i:3 * i + 3] = facet @ frames[i]
            block[sides, 3 * i:3 * i + 3] = -frames[i][2]
            block[sides + 1, 3 * i:3 * i + 3] = frames[i][2]
            rows.append(block)
            bounds.append(np.concatenate([np.zeros(sides), [-s.min_normal_force,
                                                            self.max_normal_force]]))
        friction_rows, friction_bounds = np.vstack(rows), np.concatenate(bounds)
        torque_rows, torque_bounds = [], []
        if s.torque_margin > 0:
            for i in range(n):
                block = np.zeros((3, 3 * n))
                block[:, 3 * i:3 * i + 3] = jacobians[i].T
                limit = s.torque_margin * limits[i]
                # −τ_max ≤ bias − Jᵀ f ≤ τ_max
                torque_rows += [block, -block]
                torque_bounds += [bias[i] + limit, limit - bias[i]]
        if torque_rows:
            g = np.vstack([friction_rows] + torque_rows)
            h = np.concatenate([friction_bounds] + torque_bounds)
            solution = solve_qp(hessian, gradient, g, h, solver="quadprog")
            if solution is not None:
                return solution.reshape(n, 3)
        solution = solve_qp(hessian, gradient, friction_rows, friction_bounds,
                            solver="quadprog")
        if solution is None:  # infeasible bounds cannot happen; keep the plan's forces
            return plan_forces
        return solution.reshape(n, 3)


def hermite(t: np.ndarray, values: np.ndarray, rates: np.ndarray, time: float):
    """Cubic Hermite interpolation of samples (values, rates) on grid t at `time`.

    Returns (value, rate); clamps to the ends (rate zero after the end).
    """
    if time <= t[0]:
        return values[0].copy(), rates[0].copy()
    if time >= t[-1]:
        return values[-1].copy(), np.zeros_like(rates[-1])
    k = int(np.searchsorted(t, time, side="right") - 1)
    h = t[k + 1] - t[k]
    s = (time - t[k]) / h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    d00, d10, d01, d11 = (6 * s**2 - 6 * s) / h, 3 * s**2 - 4 * s + 1, (-6 * s**2 + 6 * s) / h, 3 * s**2 - 2 * s
    value = h00 * values[k] + h10 * h * rates[k] + h01 * values[k + 1] + h11 * h * rates[k + 1]
    rate = d00 * values[k] + d10 * rates[k] + d01 * values[k + 1] + d11 * rates[k + 1]
    return value, rate


class PolishedPlanController(WholeBodyController):
    """Tracking of a polished (full-robot) plan: its joints and torques, plus feedback.

    Joint references are the plan's joint trajectories (cubic Hermite between nodes) and the
    feed-forward torque is the plan's joint torque (held over each interval) plus the
    torque of the wrench correction: the parent's wrench QP distributes the plan's forces
    plus the CoM and orientation PD terms over the feet in contact, and the difference to
    the plan's forces enters as ``−Σ J_iᵀ (f_i − f_plan,i)``; the QP keeps the torque so
    commanded, not the parent's feed-forward, within the polish's ``torque_margin`` of the
    effort limits (the margin the plan's own torques keep)
    (``support_bias``; measured on c_diagonal_2s: 108 ms of saturation and not tracked
    before, 5 ms and tracked with it, docs/polish.md). With the CoM and orientation
    gains at zero this is pure feed-forward plus joint PD, with the polished plans' own joint
    gains (``SimSettings.kp_stance_polished`` ...). A leg planned in stance that is not down
    yet (not a support leg) gets the plan's torque without its planned force's term. No
    swing bump is added: the polished plan's swing feet already clear the terrain.
    """

    def __init__(self, plan, models: RobotModels, settings: SimSettings, mu: float):
        from dataclasses import replace

        # the wrench QP keeps the commanded support torques within the margin the plan was
        # polished for: at the SRB plans' 0.7 the QP had to move force away from the plan
        # wherever the plan's own torques (up to 0.8) exceeded it (docs/polish.md)
        margin = next((float(stage["settings"]["torque_margin"]) for stage in
                       reversed(plan.stages or []) if stage.get("stage") == "polish"),
                      settings.torque_margin)
        super().__init__(plan, models, replace(settings, swing_clearance=0.0,
                                               torque_margin=margin), mu)
        self._gains = tuple(np.tile(gains, 4) for gains in (
            settings.kp_stance_polished, settings.kd_stance_polished,
            settings.kp_swing_polished, settings.kd_swing_polished))
        index = {name: k for k, name in enumerate(plan.joint_names)}
        missing = [name for name in models.joint_names if name not in index]
        if missing:
            raise ValueError(f"the polished plan has no trajectory for joints {missing}")
        order = [index[name] for name in models.joint_names]
        self.t = plan.t - plan.t[0]
        self.joint_position = plan.joint_position[:, order]
        self.joint_velocity = plan.joint_velocity[:, order]
        self.joint_torque = plan.joint_torque[:, order]
        self.plan_forces = plan.foot_force
        self._com_in_base = self._com_offset(self.joint_position[0])
        self._support_since = np.full(4, np.nan)
        """Time (s) each leg became a support leg (NaN while it is not one)."""
        self._support_offset = np.zeros((4, 3))
        """Each support leg's horizontal offset from its planned foot at touchdown, m."""

    def _com_offset(self, joints: np.ndarray) -> np.ndarray:
        """CoM in the base frame at the given joint angles (base at the origin), m."""
        q = self.kin.configuration(np.zeros(3), np.eye(3), joints)
        return np.array(self.kin.pin.centerOfMass(self.kin.model, self.kin.data, q))

    def base_reference(self, ref: Reference) -> tuple[np.ndarray, np.ndarray]:
        arm = ref.rotation @ self._com_in_base
        return ref.com - arm, ref.com_velocity - cross(ref.angular_velocity, arm)

    def initial_joints(self, ref: Reference) -> tuple[np.ndarray, np.ndarray]:
        self.joint_ref = self.joint_position[0].copy()
        return self.joint_position[0].copy(), self.joint_velocity[0].copy()

    def compute(self, t: float, q: np.ndarray, v: np.ndarray,
                in_contact: np.ndarray | None = None) -> dict:
        joints, rates = hermite(self.t, self.joint_position, self.joint_velocity, t)
        self._com_in_base = self._com_offset(joints)
        out = super().compute(t, q, v, in_contact)
        if t >= self.reference.end:  # holding the final state: the parent's static torques
            tau = out["tau_ff"]
        else:
            feet, jac = self.kin.feet()
            if self.settings.stance_foothold_correction > 0:
                joints = self._stance_on_measured_feet(t, joints, feet, jac, out)
            if self.settings.swing_height_correction > 0:
                joints = self._swing_at_planned_height(t, joints, q, feet, jac, out)
            tau = self.joint_torque[self.reference.interval(t)].copy()
            support = self.support_bias(t, tau, jac)
            for leg in np.flatnonzero(out["stance"]):
                legs = slice(3 * leg, 3 * leg + 3)
                tau[legs] = support[legs] - jac[leg][:, self.kin.leg_v[leg]].T @ out["forces"][leg]
            # a leg planned in stance but not down yet: the plan's torque without the force
            # the ground was to give it (in the air that force's torque swung a late hind
            # leg 11 cm forward within 50 ms on the 0.1 m step: 111 ms of saturation)
            for leg in np.flatnonzero(out["planned_stance"] & ~out["stance"]):
                legs = slice(3 * leg, 3 * leg + 3)
                tau[legs] = support[legs]
        out.update(tau_ff=tau, q_ref=joints, dq_ref=rates)
        return out

    def _stance_on_measured_feet(self, t, joints, feet, jac, out) -> np.ndarray:
        """Support legs' joint references for the reference base on the feet where they are.

        The plan's joint angles hold the base at its planned pose only if the feet stand on
        the planned footholds; a foot that landed off them (e.g. rotated about the CoM by a
        base yaw error at touchdown) would make the joint feedback hold the base at that
        error. Each support leg's reference is moved by the damped inverse of its Jacobian
        times the foot's horizontal offset from the planned foot at touchdown (first order),
        times ``stance_foothold_correction``, phased in over ``STANCE_CORRECTION_RAMP``.
        """
        joints = joints.copy()
        planned = self.sphere_centres(out["reference"].feet)
        support = out["stance"]
        touchdown = support & np.isnan(self._support_since)
        self._support_since[touchdown] = t
        self._support_offset[touchdown] = feet[touchdown] - planned[touchdown]
        self._support_offset[:, 2] = 0.0
        self._support_since[~support] = np.nan
        for leg in np.flatnonzero(support):
            share = self.settings.stance_foothold_correction * min(
                1.0, (t - self._support_since[leg]) / STANCE_CORRECTION_RAMP)
            offset = self._support_offset[leg]
            legs = slice(3 * leg, 3 * leg + 3)
            leg_jacobian = jac[leg][:, self.kin.leg_v[leg]]
            joints[legs] += share * damped_inverse(leg_jacobian) @ offset
        return joints

    def _swing_at_planned_height(self, t, joints, q, feet, jac, out) -> np.ndarray:
        """Swing legs' joint references moved so that their feet swing at the plan's height
        above the ground, not the plan's height relative to the measured base.

        The plan's joint angles put a swing foot where the plan has it only if the base is
        where the plan has it; a base that sags or pitches takes the foot down with it (on
        c_forward_1m_2s a 1.5 cm sag and 0.025 rad of pitch left a front foot 2.7 cm above
        the ground at mid-swing, planned 4.7 cm). Each swing leg's reference is moved by its
        damped inverse Jacobian times the vertical distance between the plan's foot and the
        foot at the reference joints on the measured base (first order), times
        ``swing_height_correction`` · sin²(π s), s the swing's phase: none at lift-off and
        touchdown, where the stance references take over.
        """
        joints = joints.copy()
        reference = self.reference
        k = reference.interval(t)
        planned = self.sphere_centres(out["reference"].feet)
        measured = q[self.models.pin_q_index]
        for leg in np.flatnonzero(~reference.stance[k] & ~out["stance"]):
            start, end = reference.swing_start[k, leg], reference.swing_end[k, leg]
            phase = np.clip((t - start) / (end - start), 0.0, 1.0)
            legs = slice(3 * leg, 3 * leg + 3)
            leg_jacobian = jac[leg][:, self.kin.leg_v[leg]]
            at_reference = feet[leg] + leg_jacobian @ (joints[legs] - measured[legs])
            lift = np.array([0.0, 0.0, planned[leg, 2] - at_reference[2]])
            share = self.settings.swing_height_correction * np.sin(np.pi * phase) ** 2
            joints[legs] += share * damped_inverse(leg_jacobian) @ lift
        return joints

    def support_bias(self, t: float, bias: np.ndarray, jac) -> np.ndarray:
        """The plan's torques plus ``J_iᵀ f_plan,i`` of every leg: a support leg's feed-forward
        torque is then ``τ_plan,i − J_iᵀ (f_i − f_plan,i)``, and the wrench QP keeps that (the
        torque actually commanded) within ``torque_margin`` of the effort limits."""
        if t >= self.reference.end:
            return bias
        k = self.reference.interval(t)
        support = self.joint_torque[k].copy()
        for leg in range(4):
            support[3 * leg:3 * leg + 3] += jac[leg][:, self.kin.leg_v[leg]].T @ \
                self.plan_forces[k][leg]
        return support
