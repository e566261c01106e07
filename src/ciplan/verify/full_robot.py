"""Physical checks of a polished (full-robot) plan, with pinocchio as the model.

Nothing here is shared with the polishing optimizer (``ciplan.polish``): the robot is read
from its URDF by pinocchio (its own parser, foot spheres from its collision geometry), the
dynamics are pinocchio's articulated-body algorithm on its free-flyer (quaternion)
configuration, and the plan is read only through its arrays.

From the plan's arrays (CoM, Euler ZYX angles, joint angles) each node's configuration is
rebuilt: the base link origin is ``p = c − R c_B(θ)`` with ``c_B(θ)`` the CoM in the base
frame at joint angles θ; the base's linear velocity follows from the CoM velocity through
the CoM Jacobian. Checks (strict, each ``value ≤ tolerance``):

* ``fk_feet``: the plan's feet against the joint angles, m: on level ground the foot-sphere
  centre − radius · e_z (its lowest point) against the plan's foot; elsewhere the centre
  against the plan's foot + radius · n, n the normal of the terrain smoothed by the radius
  there, where the planner puts a sphere touching the terrain at the foot (as
  ``joint_torques`` checks MR's legs: on a slope-3 wall the lowest point is 6.5 cm above
  the wall when the sphere touches it, or the sphere 2 cm inside it when its lowest point
  touches);
* ``rk4_dynamics``: from each node, the plan's torques held over the interval and its
  contact model (its polish settings' ``stance_contact``; "held" for a plan polished before
  that setting): "held", the plan's forces held, pinocchio's ABA; "reactions", the
  interval's stance feet held (their sphere centres not accelerating), the accelerations and
  the ground forces from the KKT system of pinocchio's mass matrix, nonlinear effects, frame
  Jacobians and classical accelerations; the forward dynamics integrated by RK4 (on the
  configuration manifold) to the next node:
  the largest difference to the plan's next node, in position (m, rad) and velocity (m/s,
  rad/s) separately. The substeps double from ``rk4_substeps`` until the integration itself
  has converged (two successive results within ``rk4_convergence`` of the tolerances), so
  the check measures the plan against the robot's dynamics, not against a coarse RK4: with
  four substeps of 0.01 s alone, a fast swing's interval was judged 0.0043 rad/s off where
  it is 0.021 off, and another 0.021 off where it is 0.014 off (docs/polish.md);
* ``joint_torque_limit``, ``joint_position_limit``, ``joint_velocity_limit``: excess over
  the URDF limits (N·m, rad, rad/s);
* ``reaction_friction_cone``, ``reaction_pushing_force`` (contact model "reactions"): the
  stance feet's reactions at the start node of every interval (of the plan's state and
  torques) against Coulomb's cone, ``‖f_t‖ − μ f_N``, and their pull, ``−f_N``, in the
  terrain's contact frame, N; ``…_between_nodes``: the same at every stage of the
  converged re-integration (the plan's own forces, the reactions' means, are judged by the
  SRB verifier's contact checks);
* ``swing_path_penetration``: between the nodes, where the re-integrated dynamics take a
  swing foot (the contact point after every converged substep), its depth below the
  terrain under it, m (the plan's motion between nodes is that integration, not a straight
  line);
* ``swing_foot_sphere_penetration``: the same path, the swing feet's collision spheres
  (the URDF's, pinocchio's) against the terrain: the deepest point of a sphere's surface
  below the terrain under it, m. The contact point is a sphere's lowest point, so on level
  ground this equals the line above; beside a step's steep edge ramp the sphere meets the
  ramp while its lowest point is still centimetres above it;
* ``swing_clearance``, ``swing_clearance_between_nodes``: the foot at the middle of every
  swing in time (a node, or the middle of an interval on the re-integrated path) against
  the clearance the plan was polished for (reported as the shortfall, m);
* ``stance_foot_spread``: over every stance phase of a foot (its touchdown node to its
  lift-off node), the largest distance between two of its contact points, at the nodes
  (from the joint angles) and after every converged substep of the re-integration between
  them, m: a stance foot does not slide (the tolerance says why it is not zero).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import pdist

from ciplan.errors import InputError
from ciplan.verify.gait import phases


@dataclass(frozen=True)
class FullRobotTolerances:
    """Tolerances of the full-robot checks (SI units).

    Attributes:
        fk_feet: feet from the joint angles against the planned feet, m (1e-6).
        rk4_position: RK4 re-integration defect of positions and angles per interval, m or
            rad (1e-3: one millimetre, well below a foot's contact tolerance).
        rk4_velocity: the same for velocities, m/s or rad/s (2e-2; the SRB plans' defect
            under the same test is 0.07-0.2 rad/s).
        rk4_substeps: RK4 steps per interval the re-integration starts with (4); doubled
            until two successive results differ by at most ``rk4_convergence`` times the
            position and velocity tolerances, up to ``rk4_max_substeps``.
        rk4_convergence: see ``rk4_substeps`` (0.05: the integration's own error is a
            twentieth of what the check allows).
        rk4_max_substeps: the most substeps per interval (256).
        limit_margin: allowed excess over a URDF limit (1e-6 in its unit).
        clearance_margin: allowed shortfall of the mid-swing clearance at a node, m (1e-4).
        path_margin: allowed penetration of a swing foot between the nodes and shortfall of
            a mid-swing clearance between them, m (1e-3: those points come from the RK4
            re-integration, which matches the plan's next node only to ``rk4_position``).
        stance_spread: the largest distance between two contact points of one foot over
            one stance phase, m (2e-3). Physically it is zero: the plan's stance forces lie
            in the friction cone (checked), where Coulomb friction admits no sliding, and
            the plan's foot is a sphere whose centre does not roll. What it allows is what
            the check cannot resolve: the points between the nodes come from the
            re-integration, known to ``rk4_position`` (1 mm), so the distance between two
            of them to 2 mm; a fifteenth of ANYmal C's 3 cm foot radius.
        reaction_force: allowed excess of a stance foot's reaction over Coulomb's cone and
            allowed pull (plans of the contact model "reactions"), as a fraction of the
            weight, at the interval's start node (1e-6: the SRB verifier's
            ``friction_fraction`` and ``unilateral_fraction``; there the reaction is a
            function of the plan's own state and torques, as the polish's first RK4 stage).
        reaction_path_force: the same between the nodes, at the stages of the converged
            re-integration (1e-3). The polish holds its rows at its own RK4 stages, whose
            states are RK4's intermediate estimates, not states of the motion, and the
            verifier's stages are others'; a reaction there is known only as well as its
            state (the re-integration matches the next node to 1e-3 m and 2e-2 m/s, which
            over an interval is a momentum of about m · 2e-2 m/s / dt: 26 N for ANYmal C).
            1e-3 of the weight (0.5 N) is far inside that and above what was measured
            between the polish's stages (4.4e-4 N outside the cone on b_forward_1m_2s, where
            its pyramid's corner touches the cone; docs/polish.md).
    """

    fk_feet: float = 1e-6
    rk4_position: float = 1e-3
    rk4_velocity: float = 2e-2
    rk4_substeps: int = 4
    rk4_convergence: float = 0.05
    rk4_max_substeps: int = 256
    limit_margin: float = 1e-6
    clearance_margin: float = 1e-4
    path_margin: float = 1e-3
    stance_spread: float = 2e-3
    reaction_force: float = 1e-6
    reaction_path_force: float = 1e-3


def _euler_zyx_matrix(euler: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("ZYX", euler).as_matrix()


def _matrix_euler_zyx(rotation: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rotation).as_euler("ZYX")


class _PinocchioRobot:
    """The plan's robot in pinocchio, with the plan's joint order and foot contact points."""

    def __init__(self, plan):
        from ciplan.robots import robot_from_dict
        from ciplan.verify.pinocchio_feet import foot_sphere_model

        robot = robot_from_dict(dict(plan.robot), "plan robot")
        self.weight, self.mu = robot.weight, robot.mu
        feet = foot_sphere_model(robot, "verify_contact_")
        self.pin, model, urdf = feet.pin, feet.model, feet.urdf
        self.model, self.data = model, model.createData()
        missing = [name for name in plan.joint_names if not model.existJointName(name)]
        if missing:
            raise InputError(f"plan joints {missing} are not in {urdf.name}")
        joints = [model.getJointId(name) for name in plan.joint_names]
        self.q_index = np.array([model.joints[j].idx_q for j in joints])
        self.v_index = np.array([model.joints[j].idx_v for j in joints])
        self.effort = np.array(model.effortLimit)[self.v_index]
        self.velocity = np.array(model.velocityLimit)[self.v_index]
        self.lower = np.array(model.lowerPositionLimit)[self.q_index]
        self.upper = np.array(model.upperPositionLimit)[self.q_index]
        self.contact_frames, self.radius = feet.frames, feet.radius

    def configuration(self, com, euler, joints):
        """Pinocchio q of a node: base origin from the CoM (see the module docstring)."""
        pin = self.pin
        q = pin.neutral(self.model)
        q[self.q_index] = joints
        c_base = pin.centerOfMass(self.model, self.data, q)  # base at the origin
        rotation = _euler_zyx_matrix(euler)
        q[:3] = com - rotation @ c_base
        q[3:7] = pin.Quaternion(rotation).coeffs()
        return q

    def velocity_vector(self, q, com_velocity, angular_velocity, joint_velocity):
        """Pinocchio v (base-local twist, joint rates) with the given CoM velocity."""
        pin = self.pin
        rotation = pin.Quaternion(q[3:7]).toRotationMatrix()
        v = np.zeros(self.model.nv)
        v[3:6] = rotation.T @ angular_velocity
        v[self.v_index] = joint_velocity
        jacobian = pin.jacobianCenterOfMass(self.model, self.data, q)
        rest = com_velocity - jacobian @ v
        v[:3] = np.linalg.solve(jacobian[:, :3], rest)
        return v

    def centres(self, q):
        """(4, 3) foot-sphere centres of configuration q, world, m."""
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMf[f].translation for f in self.contact_frames])

    def contact_points(self, q):
        """(4, 3) the spheres' lowest points, world, m."""
        return self.centres(q) - self.radius[:, None] * np.array([0.0, 0.0, 1.0])

    def fk_error(self, q, feet, terrain) -> float:
        """Largest distance (per axis) of the joints' feet from the plan's ``feet`` (4, 3),
        m (``fk_feet`` in the module docstring)."""
        if terrain.is_level:
            return float(np.abs(self.contact_points(q) - feet).max())
        normals = np.stack([terrain.smoothed(float(r)).normal(foot[0], foot[1])
                            for r, foot in zip(self.radius, feet)])
        return float(np.abs(self.centres(q) - (feet + self.radius[:, None] * normals)).max())

    def acceleration(self, q, v, torque, forces):
        """Forward dynamics with joint torques and ground forces (4, 3) on the contact
        points: (acceleration, the forces)."""
        pin = self.pin
        pin.computeJointJacobians(self.model, self.data, q)
        pin.framesForwardKinematics(self.model, self.data, q)
        generalized = np.zeros(self.model.nv)
        generalized[self.v_index] = torque
        for frame, force in zip(self.contact_frames, forces):
            jacobian = pin.getFrameJacobian(self.model, self.data, frame,
                                            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
            generalized += jacobian.T @ force
        return pin.aba(self.model, self.data, q, v, generalized), np.asarray(forces)

    def constrained_acceleration(self, q, v, torque, stance):
        """Forward dynamics with the `stance` feet (4, bool) held, their sphere centres not
        accelerating: (acceleration, ground forces (4, 3), zero on the other feet), from the
        KKT system ``M a − Σ J_iᵀ f_i = Sᵀτ − h``, ``J_i a = −J̇_i v`` (the centres' frame
        Jacobians and classical accelerations, world axes)."""
        pin, model, data = self.pin, self.model, self.data
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        feet = [frame for frame, held in zip(self.contact_frames, stance) if held]
        pin.computeJointJacobians(model, data, q)
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        bias = pin.nonLinearEffects(model, data, q, v)
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        jacobian = np.array([pin.getFrameJacobian(model, data, f, world)[:3] for f in feet]
                            ).reshape(-1, model.nv)
        drift = np.concatenate([pin.getFrameClassicalAcceleration(model, data, f, world).linear
                                for f in feet] + [np.zeros(0)])
        generalized = np.zeros(model.nv)
        generalized[self.v_index] = torque
        rows = len(drift)
        kkt = np.block([[mass, -jacobian.T], [jacobian, np.zeros((rows, rows))]])
        solution = np.linalg.solve(kkt, np.concatenate([generalized - bias, -drift]))
        forces = np.zeros((4, 3))
        forces[np.asarray(stance, bool)] = solution[model.nv:].reshape(-1, 3)
        return solution[:model.nv], forces

    def rk4(self, q, v, dynamics, dt, substeps, path=None, forces=None):
        """(q, v) after `substeps` RK4 steps over dt of ``dynamics(q, v) -> (acceleration,
        ground forces)``; `path` (a list), if given, receives the configuration after every
        substep, `forces` (a list) the (configuration, ground forces) of every stage."""
        pin = self.pin
        h = dt / substeps
        for _ in range(substeps):
            v1, (a1, f1) = v, dynamics(q, v)
            q2, v2 = pin.integrate(self.model, q, 0.5 * h * v1), v + 0.5 * h * a1
            a2, f2 = dynamics(q2, v2)
            q3, v3 = pin.integrate(self.model, q, 0.5 * h * v2), v + 0.5 * h * a2
            a3, f3 = dynamics(q3, v3)
            q4, v4 = pin.integrate(self.model, q, h * v3), v + h * a3
            a4, f4 = dynamics(q4, v4)
            if forces is not None:
                forces += [(q, f1), (q2, f2), (q3, f3), (q4, f4)]
            q = pin.integrate(self.model, q, h / 6 * (v1 + 2 * v2 + 2 * v3 + v4))
            v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
            if path is not None:
                path.append(q)
        return q, v

    def plan_coordinates(self, q, v):
        """(CoM, Euler ZYX, joints, CoM velocity, world angular velocity, joint rates)."""
        pin = self.pin
        com = np.array(pin.centerOfMass(self.model, self.data, q, v))
        com_velocity = np.array(self.data.vcom[0])
        rotation = pin.Quaternion(q[3:7]).toRotationMatrix()
        return (com, _matrix_euler_zyx(rotation), q[self.q_index], com_velocity,
                rotation @ v[3:6], v[self.v_index])


def _phases(in_phase: np.ndarray) -> list[tuple[int, int, int]]:
    """(first interval, interval after the last, foot) of every run of intervals where
    `in_phase` (N, feet) holds: the plan's swings for ``~stance``, its stances for ``stance``."""
    return [(first, end, foot) for foot in range(in_phase.shape[1])
            for value, first, end in phases(in_phase[:, foot]) if value]


def full_robot_checks(plan, terrain, tolerances: FullRobotTolerances | None = None):
    """Strict checks (name, value, tolerance, unit, where) and info of a polished plan."""
    tol = tolerances or FullRobotTolerances()
    robot = _PinocchioRobot(plan)
    n = plan.n_intervals
    checks, info = [], {}
    euler = plan.base_euler_zyx
    qs = [robot.configuration(plan.base_position[k], euler[k], plan.joint_position[k])
          for k in range(n + 1)]
    vs = [robot.velocity_vector(qs[k], plan.base_linear_velocity[k],
                                plan.base_angular_velocity[k], plan.joint_velocity[k])
          for k in range(n + 1)]

    node_points = np.array([robot.contact_points(q) for q in qs])  # (N+1, 4, 3)
    fk_error = np.array([robot.fk_error(q, plan.foot_position[k], terrain)
                         for k, q in enumerate(qs)])
    k = int(np.argmax(fk_error))
    checks.append(("fk_feet", fk_error[k], tol.fk_feet, "m", f"k={k}"))

    stance = plan.contact > 0.5
    reactions = _polish_setting(plan, "stance_contact", "held") == "reactions"
    info["stance_contact"] = "reactions" if reactions else "held"
    position_defect, velocity_defect = np.zeros(n), np.zeros(n)
    substeps_used = np.zeros(n, int)
    paths = []  # per interval: the feet's contact points after every converged substep
    stage_forces = []  # per interval: (configuration, ground forces) of every converged stage
    for k in range(n):
        if reactions:  # the plan's stance feet held, its forces their reactions
            def dynamics(q, v, k=k):
                return robot.constrained_acceleration(q, v, plan.joint_torque[k], stance[k])
        else:  # the plan's forces held over the interval
            def dynamics(q, v, k=k):
                return robot.acceleration(q, v, plan.joint_torque[k], plan.foot_force[k])
        (position_defect[k], velocity_defect[k]), substeps_used[k], path, forces = \
            _converged_defect(robot, plan, k, qs[k], vs[k], dynamics, tol)
        paths.append(np.array([robot.contact_points(q) for q in path]))
        stage_forces.append(forces)
    k = int(np.argmax(position_defect))
    checks.append(("rk4_dynamics_position", position_defect[k], tol.rk4_position, "m, rad",
                   f"k={k}"))
    k = int(np.argmax(velocity_defect))
    checks.append(("rk4_dynamics_velocity", velocity_defect[k], tol.rk4_velocity,
                   "m/s, rad/s", f"k={k}"))
    info["rk4_substeps_max"] = int(substeps_used.max())

    for name, values, lower, upper, unit in (
            ("joint_torque_limit", plan.joint_torque, -robot.effort, robot.effort, "N·m"),
            ("joint_position_limit", plan.joint_position, robot.lower, robot.upper, "rad"),
            ("joint_velocity_limit", plan.joint_velocity, -robot.velocity, robot.velocity,
             "rad/s")):
        excess = np.maximum(lower - values, values - upper)
        k, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
        checks.append((name, excess[k, j], tol.limit_margin, f"{unit} over the limit",
                       f"k={k}, {plan.joint_names[j]}"))
    info["max_torque_ratio"] = float(np.max(np.abs(plan.joint_torque) / robot.effort))
    if reactions:
        # at each interval's start node the reactions are a function of the plan's own
        # state and torques (exact); along the re-integration, of its states
        at_nodes = [[(qs[k], robot.constrained_acceleration(qs[k], vs[k], plan.joint_torque[k],
                                                            stance[k])[1])] for k in range(n)]
        checks += _reaction_checks(robot, terrain, stance, at_nodes, "",
                                   tol.reaction_force * robot.weight)
        checks += _reaction_checks(robot, terrain, stance, stage_forces, "_between_nodes",
                                   tol.reaction_path_force * robot.weight)

    def height(point) -> float:
        return float(point[2] - terrain.height(point[0], point[1]))

    # the swing feet between the nodes, where the re-integrated dynamics take them (the
    # path's last point is node k+1's, checked as a node)
    depth, where = 0.0, "—"
    for k, path in enumerate(paths):
        for i in np.flatnonzero(~stance[k]):
            heights = np.array([height(point) for point in path[:-1, i]])
            s = int(np.argmin(heights))
            if -heights[s] > depth:
                depth = -heights[s]
                where = f"k={k}, foot {i}, {(s + 1) / len(path):.2f} of the way to k={k + 1}"
    checks.append(("swing_path_penetration", depth, tol.path_margin, "m", where))

    from ciplan.verify.shank_clearance import sphere_points

    depth, where = 0.0, "—"
    for k, path in enumerate(paths):
        for i in np.flatnonzero(~stance[k]):
            surface = (path[:, i] + [0.0, 0.0, robot.radius[i]])[:, None] + sphere_points(
                robot.radius[i])[None]  # (P, M, 3)
            below = terrain.height(surface[..., 0], surface[..., 1]) - surface[..., 2]
            s = int(np.argmax(below.max(axis=1)))
            if below[s].max() > depth:
                depth = float(below[s].max())
                where = f"k={k}, foot {i}, {(s + 1) / len(path):.2f} of the way to k={k + 1}"
    checks.append(("swing_foot_sphere_penetration", depth, tol.path_margin, "m", where))

    clearance = _polished_clearance(plan)
    at_nodes, inside = [], []  # (shortfall, where) of each swing's middle
    for first, end, i in _phases(~stance):
        k, half = divmod(first + end, 2)
        if not half:  # the middle is node k: the plan's own foot
            value = height(plan.foot_position[k, i])
            at_nodes.append((clearance - value, f"k={k}, foot {i}"))
        else:  # the middle of interval k: the re-integrated path there (even substeps)
            path = paths[k][:, i]
            value = height(path[len(path) // 2 - 1])
            inside.append((clearance - value, f"k={k}.5, foot {i}"))
        info["min_mid_swing_height_m"] = min(info.get("min_mid_swing_height_m", np.inf), value)
    if at_nodes:
        shortfall, where = max(at_nodes)
        checks.append(("swing_clearance", shortfall, tol.clearance_margin, "m short", where))
    if inside:  # a point of the re-integrated path, known to the RK4 check's tolerance
        shortfall, where = max(inside)
        checks.append(("swing_clearance_between_nodes", shortfall, tol.path_margin, "m short",
                       where))

    spread, where = 0.0, "—"
    for first, end, i in _phases(stance):
        points = np.concatenate([node_points[first:end + 1, i],
                                 *[path[:, i] for path in paths[first:end]]])
        value = float(pdist(points).max())
        if value > spread:
            spread, where = value, f"foot {i}, stance k={first}..{end}"
    checks.append(("stance_foot_spread", spread, tol.stance_spread, "m", where))
    return checks, info


def _reaction_checks(robot, terrain, stance, stage_forces, suffix: str, bound: float):
    """``reaction_friction_cone`` and ``reaction_pushing_force`` (+ `suffix`, N, within
    `bound`) of a plan whose stance forces are the stance feet's reactions: at every
    (configuration, ground forces) of ``stage_forces[k]`` (interval k's), each stance foot's
    reaction against Coulomb's cone, ``‖f_t‖ − μ f_N``, and its pull, ``−f_N``, in the
    terrain's contact frame under the foot's contact point."""
    mu = robot.mu
    worst = {"friction": (-np.inf, "—"), "pushing": (-np.inf, "—")}
    for k, forces in enumerate(stage_forces):
        feet = np.flatnonzero(stance[k])
        if not len(feet):
            continue
        points = np.array([robot.contact_points(q)[feet] for q, _ in forces])  # (S, F, 3)
        vectors = np.array([f[feet] for _, f in forces])
        frame = np.asarray(terrain.frame(points[..., 0], points[..., 1]), dtype=float)
        local = np.einsum("...ij,...j->...i", np.broadcast_to(frame, points.shape + (3,)),
                          vectors)
        for name, value in (("friction", np.linalg.norm(local[..., :2], axis=-1)
                             - mu * local[..., 2]), ("pushing", -local[..., 2])):
            s, i = np.unravel_index(int(np.argmax(value)), value.shape)
            if value[s, i] > worst[name][0]:
                worst[name] = (float(value[s, i]),
                               f"k={k}, foot {feet[i]}, stage {s + 1} of {len(forces)}")
    return [(f"reaction_{name}{suffix}", value, bound, "N", where)
            for name, (value, where) in (("friction_cone", worst["friction"]),
                                         ("pushing_force", worst["pushing"]))]


def _converged_defect(robot, plan, k: int, q, v, dynamics, tol: FullRobotTolerances):
    """((position, velocity) defect, substeps, path, stage forces) of interval k: RK4 of
    ``dynamics(q, v) -> (acceleration, ground forces)`` from node k with substeps doubling
    until two successive results agree within ``rk4_convergence`` × the tolerances (or
    ``rk4_max_substeps``), against the plan's node k+1; ``path`` the configurations after
    each of those substeps (the last one at the end of the interval), ``stage forces`` the
    (configuration, ground forces) at every RK4 stage of them."""
    euler = plan.base_euler_zyx

    def defect(substeps, path=None, forces=None):
        q1, v1 = robot.rk4(q, v, dynamics, float(plan.dt[k]), substeps, path, forces)
        com, e, joints, com_velocity, omega, joint_velocity = robot.plan_coordinates(q1, v1)
        positions = np.concatenate([com - plan.base_position[k + 1],
                                    np.angle(np.exp(1j * (e - euler[k + 1]))),
                                    joints - plan.joint_position[k + 1]])
        velocities = np.concatenate([com_velocity - plan.base_linear_velocity[k + 1],
                                     omega - plan.base_angular_velocity[k + 1],
                                     joint_velocity - plan.joint_velocity[k + 1]])
        return positions, velocities

    bound = tol.rk4_convergence * np.array([tol.rk4_position, tol.rk4_velocity])
    substeps = int(tol.rk4_substeps)
    path, forces = [], []
    coarse = defect(substeps, path, forces)
    while 2 * substeps <= tol.rk4_max_substeps:
        path, forces = [], []
        fine = defect(2 * substeps, path, forces)
        substeps *= 2
        change = np.array([np.abs(f - c).max() for f, c in zip(fine, coarse)])
        coarse = fine
        if np.all(change <= bound):
            break
    return np.array([np.abs(part).max() for part in coarse]), substeps, path, forces


_UNSET = object()


def _polish_setting(plan, name: str, default=_UNSET):
    """The plan's polish setting `name` (its polish stage's settings); `default` for a plan
    polished before that setting existed."""
    for stage in reversed(plan.stages or []):
        if stage.get("stage") == "polish":
            settings = stage["settings"]
            if name in settings or default is _UNSET:
                return settings[name]
            return default
    raise InputError(f"the plan has joint trajectories but no polish stage (its {name} "
                     "setting is unknown)")


def _polished_clearance(plan) -> float:
    """The mid-swing clearance the plan was polished for (its polish stage's settings), m."""
    return float(_polish_setting(plan, "swing_clearance"))
