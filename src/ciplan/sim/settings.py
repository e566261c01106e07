"""Settings of the MuJoCo tracking simulation: rates, controller gains and success bounds."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from ciplan.errors import InputError


@dataclass(frozen=True)
class SimSettings:
    """Rates, gains and pass/fail bounds of :func:`ciplan.sim.simulate` (SI units).

    Rates
        physics_dt: MuJoCo time step, s. The joint PD loop (the drives' inner loop) runs at
            this rate too.
        control_rate: rate of the whole-body controller (reference, inverse kinematics,
            wrench QP, feed-forward torques), Hz; must divide the physics rate.
        settle_time: time simulated after the plan's end, holding its final state, s.

    Base feedback (desired CoM and angular acceleration added to the plan's; per axis x, y, z)
        kp_com: CoM position gain, 1/s^2 (acceleration per metre of error).
        kd_com: CoM velocity gain, 1/s.
        kp_orientation: orientation gain, 1/s^2 (angular acceleration per radian).
        kd_orientation: angular velocity gain, 1/s.

    Wrench QP (distribution of the desired base wrench over the stance feet)
        wrench_weights: weights of the force (1/N^2) and moment (1/(N m)^2) residuals.
        force_regularization: weight pulling each foot force to the plan's, 1/N^2.
        friction_margin: the friction polygon is inscribed in the cone of mu times this
            factor (dimensionless, <= 1).
        friction_sides: number of sides of that polygon (MuJoCo's cones are round).
        min_normal_force: least normal force of a stance foot, N.
        torque_margin: each support leg's feed-forward joint torques are kept within this
            fraction of the effort limits (a QP constraint, linear in the forces; the rest
            is left to the joint PD); 0 turns the constraint off.

    Joint PD (toward the inverse-kinematics references), per joint HAA, HFE, KFE
        kp_stance / kd_stance: stance legs, N m/rad and N m s/rad.
        kp_swing / kd_swing: swing legs, N m/rad and N m s/rad.
        kp_swing_terrain / kd_swing_terrain: swing legs on uneven terrain (a plan whose
            terrain is not level), N m/rad and N m s/rad: stiffer, so that the feet land on
            their footholds, not against a step edge short of them (measured on 40 plans in
            benchmarks/results/terrain_tracking.md; on level ground the same gains tracked
            one flat plan fewer).
        kp_stance_polished / kd_stance_polished / kp_swing_polished / kd_swing_polished:
            the same for a polished (full-robot) plan, whose joint references and torques
            are consistent with each other, so that stiffer joint feedback only corrects the
            tracking error (docs/polish.md: at the SRB plans' gains the polished default goal
            is not tracked; at these it is, and an SRB plan is not tracked at these).
        stance_foothold_correction: share (0-1) of a support foot's horizontal offset from
            its planned foothold at touchdown that a polished plan's support-leg joint
            references take up, so that the joint feedback pushes the base to its reference
            pose on the feet where they stand (0: the plan's joint angles). Off by default:
            measured, it tracked c_turn_180_3s (goal yaw) but saturated the drives for longer
            (docs/polish.md).
        swing_height_correction: share (0-1) of the vertical distance between a polished
            plan's swing foot and where the plan's joint angles put it on the measured base
            that its swing leg's joint references take up, most at mid-swing (sin² of the
            swing's phase), so that a sagging or pitching base does not take the swing feet
            down with it (docs/polish.md).
        max_joint_speed: the joint position references move at most this fast (the URDF's
            velocity limit is 7.5), rad/s; 0 for no limit.
        stance_threshold: a foot is in planned stance when its mode z > this.
        swing_clearance: height added at mid-swing to the plan's swing-foot height
            (sin² of the swing phase from the plan's schedule), m.
        touchdown_height: a foot in planned stance carries force once it touches the
            ground or its lowest point is below this height, m.
        touchdown_depth: a late foot (planned stance, not yet down) aims this far below
            its planned foothold, m.
        touchdown_speed: downward speed reference of a late foot, m/s.
        obstacle_clearance: a foot whose straight way to its target runs into the terrain
            (a step edge) is lifted this far above the highest point along that way at
            which its sphere would rest on the terrain, before it goes on, m.

    Success bounds
        min_height_fraction: the CoM must stay above this fraction of the robot's nominal
            base height (dimensionless).
        max_tilt: largest |roll| and |pitch| of the base, rad.
        max_position_error: largest CoM position error against the plan, m.
        max_yaw_error: largest yaw error against the plan, rad.
        max_foot_slip: largest horizontal slip of a foot during a planned stance, m.
        goal_position_slack: added to the goal's position tolerance for the final base
            position (the tracking error budget), m.
        goal_yaw_slack: added to the goal's yaw tolerance, rad.

    Rendering
        video_fps: frames per second of a written video, 1/s.
        video_width / video_height: frame size, pixels.
    """

    physics_dt: float = 0.0005
    control_rate: float = 500.0
    settle_time: float = 0.5

    kp_com: tuple[float, float, float] = (60.0, 60.0, 100.0)
    kd_com: tuple[float, float, float] = (15.0, 15.0, 20.0)
    kp_orientation: tuple[float, float, float] = (120.0, 120.0, 60.0)
    kd_orientation: tuple[float, float, float] = (20.0, 20.0, 12.0)

    wrench_weights: tuple[float, float, float, float, float, float] = (
        1.0, 1.0, 1.0, 20.0, 20.0, 20.0)
    force_regularization: float = 1e-3
    friction_margin: float = 0.9
    friction_sides: int = 8
    min_normal_force: float = 5.0
    torque_margin: float = 0.7

    kp_stance: tuple[float, float, float] = (60.0, 60.0, 60.0)
    kd_stance: tuple[float, float, float] = (2.0, 2.0, 2.0)
    kp_swing: tuple[float, float, float] = (150.0, 150.0, 150.0)
    kd_swing: tuple[float, float, float] = (4.0, 4.0, 4.0)
    kp_swing_terrain: tuple[float, float, float] = (300.0, 300.0, 300.0)
    kd_swing_terrain: tuple[float, float, float] = (6.0, 6.0, 6.0)
    kp_stance_polished: tuple[float, float, float] = (200.0, 200.0, 200.0)
    kd_stance_polished: tuple[float, float, float] = (6.0, 6.0, 6.0)
    kp_swing_polished: tuple[float, float, float] = (400.0, 400.0, 400.0)
    kd_swing_polished: tuple[float, float, float] = (10.0, 10.0, 10.0)
    stance_foothold_correction: float = 0.0
    swing_height_correction: float = 1.0
    max_joint_speed: float = 7.5
    stance_threshold: float = 0.5
    swing_clearance: float = 0.05
    touchdown_height: float = 0.005
    touchdown_depth: float = 0.02
    touchdown_speed: float = 0.2
    obstacle_clearance: float = 0.02

    min_height_fraction: float = 0.6
    max_tilt: float = 0.6
    max_position_error: float = 0.15
    max_yaw_error: float = 0.3
    max_foot_slip: float = 0.05
    goal_position_slack: float = 0.05
    goal_yaw_slack: float = 0.1

    video_fps: float = 25.0
    video_width: int = 480
    video_height: int = 360

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if any(not isinstance(v, (int, float)) or v < 0 for v in values):
                raise InputError(f"sim settings: '{f.name}' must be non-negative, got {value}")
        if self.physics_dt <= 0 or self.control_rate <= 0:
            raise InputError("sim settings: physics_dt and control_rate must be positive")
        steps = 1.0 / (self.control_rate * self.physics_dt)
        if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
            raise InputError(
                f"sim settings: control period 1/{self.control_rate:g} s must be a whole "
                f"number of physics steps of {self.physics_dt:g} s")
        if not 0 < self.friction_margin <= 1:
            raise InputError("sim settings: friction_margin must be in (0, 1]")
        for name in ("stance_foothold_correction", "swing_height_correction"):
            if getattr(self, name) > 1:
                raise InputError(f"sim settings: {name} must be in [0, 1]")

    @property
    def physics_steps_per_control(self) -> int:
        return round(1.0 / (self.control_rate * self.physics_dt))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "SimSettings":
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise InputError(f"sim settings: unknown keys {', '.join(sorted(unknown))}")
        converted = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        return cls(**converted)
