"""Single-rigid-body (SRB) robot files derived from a real robot description (URDF + SRDF).

Everything below is computed with pinocchio from the URDF (links, joints, inertias, joint
limits, collision geometry) at a reference configuration of the SRDF (``standing``); there is
no hand-written kinematics. The robot descriptions of example-robot-data are found by name
(``anymal_c``, ``anymal_b``, ``hyq``, ``go1``, see :data:`ERD_ROBOTS`); any other URDF can be
given by path together with its SRDF and the names of its four foot frames.

How each field of the robot file is derived
-------------------------------------------

Configuration.
    The SRDF state (default ``standing``) with the base put at the origin with identity
    orientation, so that world axes are base axes. Without an SRDF, the pose found by
    inverse kinematics (feet below the hips, see ``_Importer._standing_by_ik``); its base
    height is written as ``standing_base_height`` (and the SRDF state as ``srdf_state``) so
    that the simulation stands the full robot in the same pose (:func:`standing_joint_angles`,
    the one definition).

``mass``
    Sum of the link masses of the pinocchio model (``sum(model.inertias[i].mass)``), equal to
    the mass of the composite inertia returned by ``pin.ccrba``.

``inertia``
    Rotational 3x3 block of the centroidal composite rigid-body inertia ``data.Ig`` computed by
    ``pin.ccrba`` at the standing configuration: about the whole-body CoM, in world axes, which
    are the base axes because the base orientation is the identity. Symmetrised and rounded to
    1e-6 kg m^2.

Foot contact point.
    The foot is the sphere of the collision geometry attached to the foot frame (every robot
    shipped has one; its radius is the foot radius). On flat ground the sphere touches the
    ground at its lowest point, so the contact point is ``sphere centre - radius * e_z``. If a
    foot frame carries no collision sphere, the frame origin itself is the contact point. The
    box, Jacobians and reach below all use the sphere centre, a point fixed in the foot link.

``feet.*.nominal``
    Contact point minus the whole-body CoM (``pin.centerOfMass``), base frame, at standing.

``nominal_base_height``
    Height of the CoM above flat ground when the four contact points touch ``z = 0``: the CoM
    height minus the mean height of the four contact points (their spread is below 1e-6 m for
    the shipped, left/right symmetric, robots).

Leg length ``L``.
    The greatest distance from the hip flexion joint (the second of the three leg joints) to the
    foot contact point over the sampled joint ranges of the leg: the full-extension reach.

``feet.*.box_min`` / ``box_max`` (kinematic box, base frame, relative to the CoM).
    Joint ranges: the URDF limits, intersected with +-pi/2 about the standing value (ANYmal's
    joints are nearly continuous, +-3 pi), and for the knee (third joint) kept on the bending
    side of the standing value (no knee flip through the straight leg). A 12x12x12 FK grid of
    the leg over these ranges gives the leg length and warm starts for the inverse kinematics.
    The box is then built around the nominal contact point:

    * x and y: centred on the nominal point with half-extent ``0.2 L``;
    * z: down to where the hip-to-foot distance reaches ``0.97 L`` (near full extension) at
      every bottom corner, up to where it falls to ``0.5 L`` (knee flexion of about 120 deg
      for equal thigh and shank) on the whole top face, and never more than ``0.35 L`` above
      the nominal point; hip-to-foot distances are taken from the hip flexion joint at
      standing;
    * the box is then checked: every point of a 5x5x5 grid over it (corners included) must be
      reached by damped least-squares IK on pinocchio's frame Jacobian, within the joint ranges
      above, to 0.1 mm. Faces through unreached points are moved 10 % towards the nominal point
      until every grid point is reached. The box is therefore conservative: inside the reachable
      set, on the standing knee branch, with the base at its nominal orientation.

``mu``
    0.7 for every robot. A URDF carries no friction data; 0.7 is a common, slightly
    conservative value for rubber feet on dry ground in legged-robot planning.

``max_normal_force``
    Largest vertical contact force that the leg can hold at standing within the URDF joint
    effort limits: ``tau = J^T f`` with ``J`` the 3x3 translational Jacobian of the foot, so
    ``f_z max = min_i tau_max_i / |J_zi|``. Rounded down to 1 N. It varies over the box; the
    standing value is the one used.

``max_foot_velocity`` (horizontal, per axis) and ``max_foot_vertical_velocity``
    The largest box of foot velocities ``|v_x|, |v_y| <= v_h``, ``|v_z| <= v_z`` with
    ``v_z = VERTICAL_SPEED_RATIO * v_h`` whose every corner needs joint speeds within the URDF
    velocity limits at standing: ``v_h = min_i qdot_max_i / (|A_ix| + |A_iy| + r |A_iz|)`` with
    ``A = J^-1`` (``qdot = J^-1 v``). Rounded down to 0.01 m/s; minimum over the four legs.
    Why a box and not a cube: at standing the legs are nearly stretched (84 % for ANYmal C), so
    vertical foot speed is expensive in knee speed while horizontal speed is cheap; a single
    cube bound (1.0 m/s for ANYmal C) would forbid the horizontal swing speeds of an ordinary
    walk, whereas swing feet need far less vertical than horizontal speed. The ratio 0.5 is a
    design choice (a swing rises by ~h_nominal while it travels ~2 step lengths).

``min_swing_duration`` / ``min_stance_duration``
    0.2 s for ANYmal C, scaled by Froude similarity to other robots: ``0.2 s * sqrt(L / L_C)``
    with ``L_C`` the leg length of ANYmal C computed the same way (:data:`ANYMAL_C_LEG_LENGTH`).
    Rounded to 1 ms.

The effort and velocity limits of a URDF must be real ones: placeholder values (zero, or above
:data:`PLACEHOLDER_EFFORT` / :data:`PLACEHOLDER_VELOCITY`) are refused; pass explicit values
(``max_normal_force`` / ``max_foot_velocity`` arguments) instead. Solo 12 in example-robot-data
is such a case (1000 N m and 1000 rad/s) and is not shipped for that reason.
"""

from __future__ import annotations

import importlib.metadata
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ciplan.errors import InputError
from ciplan.robots import FOOT_NAMES, Robot, robot_from_dict

ANYMAL_C_SWING_DURATION = 0.2
"""Shortest swing (and stance) phase of ANYmal C, s; other robots are Froude-scaled from it."""

ANYMAL_C_LEG_LENGTH = 0.6450
"""Leg length of ANYmal C (full-extension HFE-to-contact distance, m), as derived here from the
example-robot-data URDF; a test checks it against a fresh derivation."""

DEFAULT_MU = 0.7
BOX_XY_FRACTION = 0.2
"""Half-extent of the kinematic box in x and y, as a fraction of the leg length."""
BOX_EXTENSION_FRACTION = 0.97
"""Lowest box face: hip-to-foot distance at most this fraction of the leg length."""
BOX_FLEXION_FRACTION = 0.5
"""Highest box face: hip-to-foot distance at least this fraction of the leg length."""
BOX_UP_FRACTION = 0.35
"""Highest box face at most this fraction of the leg length above the nominal foot."""
JOINT_WINDOW = math.pi / 2
VERTICAL_SPEED_RATIO = 0.5
"""Vertical foot speed limit as a fraction of the horizontal one (see max_foot_velocity)."""
"""Joint ranges are clipped to this window about the standing value, rad."""
PLACEHOLDER_EFFORT = 500.0
PLACEHOLDER_VELOCITY = 100.0
STATE = "standing"
STANDING_EXTENSION = 0.85
"""Without an SRDF: hip-to-foot distance of the standing pose as a fraction of the leg length
(ANYmal C stands at 84 % in its SRDF)."""
_SAMPLES_PER_JOINT = 12
_BOX_GRID = 5
_IK_TOLERANCE = 1e-4


@dataclass(frozen=True)
class ErdRobot:
    """A quadruped of example-robot-data: where its files are and how its feet map to ours."""

    description: str
    urdf: str
    srdf: str
    feet: dict[str, str] = field(default_factory=dict)
    """ciplan foot name (LH, RH, LF, RF) -> foot frame name of the URDF."""


ERD_ROBOTS: dict[str, ErdRobot] = {
    "anymal_c": ErdRobot(
        "ANYbotics ANYmal C",
        "anymal_c_simple_description/urdf/anymal.urdf",
        "anymal_c_simple_description/srdf/anymal.srdf",
        {"LH": "LH_FOOT", "RH": "RH_FOOT", "LF": "LF_FOOT", "RF": "RF_FOOT"},
    ),
    "anymal_b": ErdRobot(
        "ANYbotics ANYmal B",
        "anymal_b_simple_description/robots/anymal.urdf",
        "anymal_b_simple_description/srdf/anymal.srdf",
        {"LH": "LH_FOOT", "RH": "RH_FOOT", "LF": "LF_FOOT", "RF": "RF_FOOT"},
    ),
    "hyq": ErdRobot(
        "IIT HyQ (hydraulic quadruped)",
        "hyq_description/robots/hyq_no_sensors.urdf",
        "hyq_description/srdf/hyq.srdf",
        {"LH": "lh_foot", "RH": "rh_foot", "LF": "lf_foot", "RF": "rf_foot"},
    ),
    "go1": ErdRobot(
        "Unitree Go1",
        "go1_description/urdf/go1.urdf",
        "go1_description/srdf/go1.srdf",
        # Unitree names: FL/FR front left/right, RL/RR rear left/right.
        {"LH": "RL_foot", "RH": "RR_foot", "LF": "FL_foot", "RF": "FR_foot"},
    ),
}
"""Quadrupeds of example-robot-data known by name (foot mapping per robot)."""


def _pin():
    try:
        import pinocchio
    except ImportError:
        raise InputError("importing a URDF needs pinocchio: pip install 'ciplan[robots]'") from None
    return pinocchio


def erd_models_dir() -> Path:
    """The ``robots`` folder of the installed example-robot-data."""
    candidates = []
    try:
        from example_robot_data.path import EXAMPLE_ROBOT_DATA_MODEL_DIR  # the loaders package

        candidates.append(Path(EXAMPLE_ROBOT_DATA_MODEL_DIR))
    except ImportError:
        pass
    try:
        dist = importlib.metadata.distribution("example-robot-data")
        candidates.append(Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    except importlib.metadata.PackageNotFoundError:
        pass
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
    from ciplan.extras import install_hint

    raise InputError(f"example-robot-data is not installed; install it with: "
                     f"{install_hint('robots')}")


def description_files(robot: Robot) -> tuple[Path, Path | None]:
    """The full robot's URDF and SRDF (None if the file names none) of a robot file.

    Relative paths are inside example-robot-data's ``robots`` folder. InputError when the
    robot file names no URDF or the files are missing.
    """
    if not robot.urdf or not robot.foot_frames:
        raise InputError(f"robot '{robot.name}' names no URDF and foot frames (SRB only); "
                         "regenerate it with `ciplan robot import`")

    def resolve(entry: str) -> Path:
        path = Path(entry)
        return path if path.is_absolute() else erd_models_dir() / path

    urdf = resolve(robot.urdf)
    if not urdf.is_file():
        raise InputError(f"robot '{robot.name}': URDF not found: {urdf}; install "
                         "example-robot-data (pip install 'ciplan[robots]')")
    srdf = resolve(robot.srdf) if robot.srdf else None
    return urdf, (srdf if srdf is not None and srdf.is_file() else None)


def erd_version() -> str:
    try:
        return importlib.metadata.version("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


@dataclass
class _Leg:
    name: str
    frame: str
    joints: list[int]
    q_index: list[int]
    v_index: list[int]
    lower: np.ndarray
    upper: np.ndarray
    contact_frame: int
    radius: float
    effort: np.ndarray
    velocity: np.ndarray


@dataclass
class Derivation:
    """The derived robot and the intermediate quantities behind it (for reports and tests)."""

    robot: Robot
    leg_length: float
    link_mass_sum: float
    foot_radius: dict[str, float]
    foot_height_spread: float
    ik_rounds: int


class _Importer:
    """The pinocchio model of a URDF at its standing configuration: the SRDF's ``state``, or,
    without an SRDF (``srdf`` None), the pose found by :meth:`_standing_by_ik`."""

    def __init__(self, urdf: Path, srdf: Path | None, feet: dict[str, str], state: str,
                 base_height: float | None = None):
        pin = self.pin = _pin()
        if not urdf.is_file():
            raise InputError(f"URDF not found: {urdf}")
        if srdf is not None and not srdf.is_file():
            raise InputError(f"SRDF not found: {srdf}")
        try:
            model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
        except Exception as error:  # pinocchio raises plain exceptions on bad XML
            raise InputError(f"{urdf}: not a readable URDF: {_one_line(error)}") from None
        package_dirs = [str(p) for p in urdf.resolve().parents]  # for package:// mesh paths
        try:
            geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION,
                                             package_dirs=package_dirs)
        except Exception as error:
            raise InputError(f"{urdf}: collision geometry not loadable: "
                             f"{_one_line(error)}") from None
        self.model, self.geometry, self.state = model, geometry, state
        if srdf is None:
            self.q0 = np.array(pin.neutral(model), dtype=float)
        else:
            self.q0 = self._srdf_state(srdf, state)
        self.q0[:3] = 0.0
        self.q0[3:7] = (0.0, 0.0, 0.0, 1.0)
        self.data = model.createData()
        self.legs = [self._leg(name, feet.get(name)) for name in FOOT_NAMES]
        self.standing_extension = self.standing_base_height = None
        if srdf is None:
            self.q0, self.standing_extension, self.standing_base_height = (
                self._standing_by_ik(base_height))
        for leg in self.legs:
            self._set_ranges(leg)

    def _srdf_state(self, srdf: Path, state: str) -> np.ndarray:
        model = self.model
        try:
            self.pin.loadReferenceConfigurations(model, str(srdf), False)
        except Exception as error:
            raise InputError(f"{srdf}: not a readable SRDF: {_one_line(error)}") from None
        states = [entry.key() for entry in model.referenceConfigurations]
        if state not in states:
            raise InputError(f"{srdf}: no state '{state}' (states: {', '.join(states) or 'none'})")
        return np.array(model.referenceConfigurations[state], dtype=float)

    def _standing_by_ik(self, base_height: float | None) -> tuple[np.ndarray, float, float]:
        """A standing configuration without an SRDF, its leg extension (hip-to-foot distance
        over the leg length) and its base height (m).

        Each foot's contact point is put straight below its hip flexion joint (the second
        leg joint), on the ground ``base_height`` below the base origin (default: legs
        stretched to :data:`STANDING_EXTENSION` of their length, about ANYmal C's 84 % in its
        SRDF, rounded to 0.01 mm so that the robot file's ``standing_base_height`` gives this
        very pose again), by damped least-squares IK within the URDF joint limits. Of the
        knee branches that reach it, the one nearest the neutral configuration (joint space)
        is taken.
        """
        up = np.array([0.0, 0.0, 1.0])
        hips = [self._hip(leg) for leg in self.legs]
        reach = max(self._reach(leg, self._full_ranges(leg)) for leg in self.legs)
        if base_height is None:
            base_height = round(float(np.mean([STANDING_EXTENSION * reach - hip[2]
                                               for hip in hips])), 5)
        q = self.q0.copy()
        extensions = []
        for leg, hip in zip(self.legs, hips):
            target = np.array([hip[0], hip[1], -base_height])
            if np.linalg.norm(target - hip) > reach:
                raise InputError(f"--base-height {base_height:g} m: foot {leg.name} cannot reach "
                                 f"the ground {base_height:g} m below the base (leg length "
                                 f"{reach:.3f} m); choose a lower base")
            lower, upper = self._full_ranges(leg)
            grid = self._grid(lower, upper)
            points = np.array([self._point(leg, sample) for sample in grid])
            nearest = np.argsort(np.linalg.norm(points - target, axis=1))[:8]
            solutions = []
            for index in nearest:
                solution = self._ik(leg, target + leg.radius * up, [grid[index]],
                                    (lower, upper))
                if solution is not None:
                    solutions.append(solution)
            if not solutions:
                raise InputError(f"foot {leg.name}: no joint angles within the URDF limits "
                                 f"put it below its hip at base height {base_height:g} m; give "
                                 "--base-height or an SRDF with a standing state (--srdf)")
            neutral = self.q0[leg.q_index]
            q[leg.q_index] = min(solutions, key=lambda s: float(np.linalg.norm(s - neutral)))
            extensions.append(float(np.linalg.norm(target - hip)) / reach)
        return q, float(np.mean(extensions)), base_height

    def _full_ranges(self, leg: _Leg) -> tuple[np.ndarray, np.ndarray]:
        """The URDF joint limits, at most ±π about the current configuration (rad)."""
        q = self.q0[leg.q_index]
        return (np.maximum(self.model.lowerPositionLimit[leg.q_index], q - math.pi),
                np.minimum(self.model.upperPositionLimit[leg.q_index], q + math.pi))

    @staticmethod
    def _grid(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        axes = [np.linspace(lo, hi, _SAMPLES_PER_JOINT) for lo, hi in zip(lower, upper)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)

    def _point(self, leg: _Leg, joints: np.ndarray) -> np.ndarray:
        """The contact point (m, base at the origin) with the leg's joints at ``joints``."""
        q = self.q0.copy()
        q[leg.q_index] = joints
        return self._centre(q, leg) - leg.radius * np.array([0.0, 0.0, 1.0])

    def _reach(self, leg: _Leg, ranges) -> float:
        """The greatest hip-flexion-joint-to-contact distance over a joint grid (m)."""
        hip = self._hip(leg)
        return max(float(np.linalg.norm(self._point(leg, sample) - hip))
                   for sample in self._grid(*ranges))

    def _leg(self, name: str, frame_name: str | None) -> _Leg:
        pin, model = self.pin, self.model
        if not frame_name:
            raise InputError(f"no foot frame given for {name}")
        if not model.existFrame(frame_name):
            raise InputError(f"URDF has no frame '{frame_name}' (foot {name})")
        frame_id = model.getFrameId(frame_name)
        frame = model.frames[frame_id]
        joints = []
        joint = frame.parentJoint
        while joint > 1:  # joint 1 is the free flyer
            joints.append(joint)
            joint = model.parents[joint]
        joints.reverse()
        if len(joints) != 3 or any(model.joints[j].nq != 1 for j in joints):
            raise InputError(f"foot {name} ('{frame_name}') is not on a leg of three 1-DoF joints")
        q_index = [model.joints[j].idx_q for j in joints]
        v_index = [model.joints[j].idx_v for j in joints]
        # Contact sphere: a collision sphere attached to the foot frame.
        sphere = None
        for obj in self.geometry.geometryObjects:
            if obj.parentFrame == frame_id and type(obj.geometry).__name__ == "Sphere":
                sphere = obj
                break
        if sphere is not None:
            placement = sphere.placement  # relative to the parent joint
            radius = float(sphere.geometry.radius)
        else:
            placement = frame.placement
            radius = 0.0
        contact = pin.Frame(f"ciplan_contact_{name}", frame.parentJoint, frame_id, placement,
                            pin.FrameType.OP_FRAME)
        contact_id = model.addFrame(contact)
        self.data = model.createData()
        return _Leg(name, frame_name, joints, q_index, v_index, None, None, contact_id, radius,
                    np.asarray(model.effortLimit[v_index]),
                    np.asarray(model.velocityLimit[v_index]))

    def _set_ranges(self, leg: _Leg) -> None:
        """The joint ranges of the box and the reach: URDF limits within JOINT_WINDOW of
        standing, the knee kept on its standing side (no flip through the straight leg)."""
        model, q_nominal = self.model, self.q0[leg.q_index]
        lower = np.maximum(model.lowerPositionLimit[leg.q_index], q_nominal - JOINT_WINDOW)
        upper = np.minimum(model.upperPositionLimit[leg.q_index], q_nominal + JOINT_WINDOW)
        if q_nominal[2] < 0:
            upper[2] = min(upper[2], -0.05)
        else:
            lower[2] = max(lower[2], 0.05)
        if np.any(lower >= upper):
            raise InputError(f"foot {leg.name}: empty joint range around the standing "
                             "configuration")
        leg.lower, leg.upper = lower, upper

    # --- kinematics with the base fixed at the origin, identity orientation ---------------

    def _centre(self, q: np.ndarray, leg: _Leg) -> np.ndarray:
        pin = self.pin
        pin.forwardKinematics(self.model, self.data, q)
        placement = pin.updateFramePlacement(self.model, self.data, leg.contact_frame)
        return placement.translation.copy()

    def _jacobian(self, q: np.ndarray, leg: _Leg) -> np.ndarray:
        pin = self.pin
        jac = pin.computeFrameJacobian(self.model, self.data, q, leg.contact_frame,
                                       pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return jac[:3, leg.v_index]

    def _hip(self, leg: _Leg) -> np.ndarray:
        """Position of the hip flexion joint (second leg joint) at standing."""
        self.pin.forwardKinematics(self.model, self.data, self.q0)
        return self.data.oMi[leg.joints[1]].translation.copy()

    def _ik(self, leg: _Leg, target_centre: np.ndarray, starts: list[np.ndarray],
            ranges: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray | None:
        """Joint angles of the leg that put its sphere centre at ``target_centre`` (within
        0.1 mm, inside ``ranges``, default the leg's box ranges), or None."""
        lower, upper = ranges if ranges is not None else (leg.lower, leg.upper)
        for start in starts:
            q = self.q0.copy()
            q[leg.q_index] = start
            for _ in range(100):
                error = target_centre - self._centre(q, leg)
                if np.linalg.norm(error) < _IK_TOLERANCE:
                    return q[leg.q_index].copy()
                jac = self._jacobian(q, leg)
                step = jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(3), error)
                q[leg.q_index] = np.clip(q[leg.q_index] + step, lower, upper)
        return None

    def leg_ik(self, foot: int, target_centre: np.ndarray, start: np.ndarray) -> np.ndarray | None:
        """Joint angles (rad, hip to knee) of leg ``foot`` (index in FOOT_NAMES) that put its
        foot-sphere centre at ``target_centre`` (m, base frame, base link at the origin), from
        ``start``, within the leg's box ranges (the IK that checks the kinematic box); None
        when not reached to 0.1 mm."""
        return self._ik(self.legs[foot], target_centre, [start])

    # --- derivation -----------------------------------------------------------------------

    def derive(self, name: str, description: str, source: str, *, mu: float,
               max_normal_force: float | None, max_foot_velocity: float | None,
               urdf: str, srdf: str) -> Derivation:
        pin, model, data, q0 = self.pin, self.model, self.data, self.q0
        link_mass_sum = float(sum(inertia.mass for inertia in model.inertias))
        pin.ccrba(model, data, q0, np.zeros(model.nv))
        mass = float(data.Ig.mass)
        inertia = np.asarray(data.Ig.inertia, dtype=float)
        inertia = 0.5 * (inertia + inertia.T)
        com = np.asarray(pin.centerOfMass(model, data, q0), dtype=float).copy()

        up = np.array([0.0, 0.0, 1.0])
        centres = np.array([self._centre(q0, leg) for leg in self.legs])
        radii = np.array([leg.radius for leg in self.legs])
        contacts = centres - radii[:, None] * up
        nominal = contacts - com
        base_height = float(com[2] - contacts[:, 2].mean())
        spread = float(np.ptp(contacts[:, 2]))

        # FK grid over each leg's joint ranges: reach (leg length) and IK warm starts.
        clouds = []
        reach = 0.0
        for leg in self.legs:
            axes = [np.linspace(lo, hi, _SAMPLES_PER_JOINT) for lo, hi in zip(leg.lower, leg.upper)]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            q = q0.copy()
            points = []
            for sample in grid:
                q[leg.q_index] = sample
                point = self._centre(q, leg) - leg.radius * up
                hip = data.oMi[leg.joints[1]].translation  # hip flexion joint, same sample
                reach = max(reach, float(np.linalg.norm(point - hip)))
                points.append(point)
            clouds.append((grid, np.array(points)))
        leg_length = reach

        feet = {}
        rounds = 0
        for index, leg in enumerate(self.legs):
            box_low, box_high, used = self._box(leg, contacts[index], leg_length, clouds[index])
            rounds = max(rounds, used)
            feet[leg.name] = {
                "nominal": _round(nominal[index], 5),
                "box_min": _round(box_low - com, 5),
                "box_max": _round(box_high - com, 5),
            }

        force = max_normal_force if max_normal_force is not None else self._force_limit()
        speed = max_foot_velocity if max_foot_velocity is not None else self._speed_limit()
        vertical_speed = math.floor(100 * VERTICAL_SPEED_RATIO * speed) / 100
        swing = round(ANYMAL_C_SWING_DURATION * math.sqrt(leg_length / ANYMAL_C_LEG_LENGTH), 3)
        values = {
            "name": name,
            "description": description,
            "source": source,
            "mass": round(mass, 5),
            "inertia": [_round(row, 6) for row in inertia],
            "gravity": 9.81,
            "nominal_base_height": round(base_height, 5),
            "mu": mu,
            "max_normal_force": force,
            "max_foot_velocity": speed,
            "max_foot_vertical_velocity": vertical_speed,
            "min_swing_duration": swing,
            "min_stance_duration": swing,
            "foot_radius": round(max(leg.radius for leg in self.legs), 5),
            "urdf": urdf,
            "srdf": srdf,
            "foot_frames": [leg.frame for leg in self.legs],
            "srdf_state": self.state,
            "standing_base_height": self.standing_base_height,
            "feet": feet,
        }
        robot = robot_from_dict(values, f"derived robot '{name}'")
        return Derivation(robot, leg_length, link_mass_sum,
                          {leg.name: leg.radius for leg in self.legs}, spread, rounds)

    def _box(self, leg: _Leg, contact: np.ndarray, leg_length: float, cloud):
        """Lower and upper corner of the kinematic box (base-origin coordinates, m)."""
        up = np.array([0.0, 0.0, 1.0])
        hip = self._hip(leg)
        half = BOX_XY_FRACTION * leg_length
        low = contact.copy()
        high = contact.copy()
        low[:2] -= half
        high[:2] += half
        corners = [(x, y) for x in (low[0], high[0]) for y in (low[1], high[1])]
        # Bottom face: every bottom corner within BOX_EXTENSION_FRACTION * L of the hip.
        far = BOX_EXTENSION_FRACTION * leg_length
        horizontal_far = max(math.hypot(x - hip[0], y - hip[1]) for x, y in corners)
        if horizontal_far < far:
            low[2] = min(contact[2], hip[2] - math.sqrt(far**2 - horizontal_far**2))
        # Top face: the whole face at least BOX_FLEXION_FRACTION * L from the hip.
        near = BOX_FLEXION_FRACTION * leg_length
        nearest = np.clip(hip[:2], low[:2], high[:2])
        horizontal_near = float(np.linalg.norm(nearest - hip[:2]))
        top = contact[2] + BOX_UP_FRACTION * leg_length
        if horizontal_near < near:
            top = min(top, hip[2] - math.sqrt(near**2 - horizontal_near**2))
        high[2] = max(contact[2], top)
        if high[2] - low[2] < 1e-3:
            raise InputError(f"foot {leg.name}: the standing foot is outside the usable leg range "
                             f"(no kinematic box)")

        grid_q, grid_points = cloud
        for rounds in range(1, 40):
            axes = [np.linspace(lo, hi, _BOX_GRID) for lo, hi in zip(low, high)]
            points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            failed = []
            for point in points:
                nearest_samples = np.argsort(np.linalg.norm(grid_points - point, axis=1))[:3]
                starts = [self.q0[leg.q_index]] + [grid_q[i] for i in nearest_samples]
                if self._ik(leg, point + leg.radius * up, starts) is None:
                    failed.append(point)
            if not failed:
                return low, high, rounds
            # Move each face through an unreached point 10 % towards the nominal foot (once
            # per round); an unreached interior point shrinks the whole box.
            shrink_low, shrink_high = np.zeros(3, bool), np.zeros(3, bool)
            for point in failed:
                at_low = np.abs(point - low) < 1e-12
                at_high = np.abs(point - high) < 1e-12
                if not (at_low.any() or at_high.any()):
                    at_low[:], at_high[:] = True, True
                shrink_low |= at_low
                shrink_high |= at_high
            low = np.where(shrink_low, contact - 0.9 * (contact - low), low)
            high = np.where(shrink_high, contact + 0.9 * (high - contact), high)
        raise InputError(f"foot {leg.name}: no reachable kinematic box around the standing foot")

    def _check_limits(self, values: np.ndarray, placeholder: float, what: str, option: str):
        if np.any(values <= 0) or np.any(values >= placeholder):
            raise InputError(f"URDF joint {what} limits look like placeholders "
                             f"({', '.join(f'{v:g}' for v in values)}); pass {option}")

    def _force_limit(self) -> float:
        limits = []
        for leg in self.legs:
            self._check_limits(leg.effort, PLACEHOLDER_EFFORT, "effort", "--max-normal-force")
            vertical = np.abs(self._jacobian(self.q0, leg)[2])
            usable = vertical > 1e-9
            limits.append(float(np.min(leg.effort[usable] / vertical[usable])))
        return float(math.floor(min(limits)))

    def _speed_limit(self) -> float:
        limits = []
        for leg in self.legs:
            self._check_limits(leg.velocity, PLACEHOLDER_VELOCITY, "velocity",
                               "--max-foot-velocity")
            inverse = np.abs(np.linalg.inv(self._jacobian(self.q0, leg)))
            weights = inverse[:, 0] + inverse[:, 1] + VERTICAL_SPEED_RATIO * inverse[:, 2]
            limits.append(float(np.min(leg.velocity / weights)))
        return math.floor(100 * min(limits)) / 100


def _round(values, digits: int) -> list[float]:
    return [round(float(v), digits) + 0.0 for v in values]  # + 0.0 turns -0.0 into 0.0


def _one_line(error: Exception) -> str:
    text = " ".join(str(error).split())
    return text[:200] if text else type(error).__name__


def derive_robot(robot: str | Path, *, name: str | None = None, srdf: str | Path | None = None,
                 feet: dict[str, str] | None = None, state: str = STATE,
                 description: str | None = None, mu: float = DEFAULT_MU,
                 max_normal_force: float | None = None,
                 max_foot_velocity: float | None = None,
                 base_height: float | None = None) -> Derivation:
    """Derive the SRB robot file of an example-robot-data quadruped (by name) or a URDF (path).

    A URDF path needs ``feet`` (ciplan foot name -> URDF foot frame) and takes its standing
    configuration from ``srdf`` (the ``state`` reference configuration) or, without one,
    from inverse kinematics: feet below the hips, the base ``base_height`` (m) above the
    ground (default: legs at 85 % of their length). For a named robot ``srdf`` and ``feet``
    default to its entry in :data:`ERD_ROBOTS`.
    """
    if base_height is not None and not (math.isfinite(base_height) and base_height > 0):
        raise InputError(f"--base-height must be a positive length in m, got {base_height:g}")
    if base_height is not None and (srdf is not None or str(robot) in ERD_ROBOTS):
        raise InputError("--base-height is for a URDF without an SRDF (the standing pose then "
                         "comes from inverse kinematics)")
    text = str(robot)
    if text in ERD_ROBOTS:
        known = ERD_ROBOTS[text]
        base = erd_models_dir()
        urdf_path = base / known.urdf
        srdf_path = Path(srdf) if srdf else base / known.srdf
        feet = feet or known.feet
        name = name or text
        description = description if description is not None else known.description
        urdf_label = f"example-robot-data {erd_version()}: {known.urdf}"
        srdf_label = known.srdf if not srdf else str(srdf)
    else:
        urdf_path = Path(text)
        if not text.endswith(".urdf") and not urdf_path.is_file():
            raise InputError(f"unknown robot '{text}': not a URDF file and not one of the "
                             f"example-robot-data quadrupeds {', '.join(sorted(ERD_ROBOTS))}")
        if not urdf_path.is_file():
            raise InputError(f"URDF not found: {urdf_path}")
        if not feet:
            raise InputError(f"{urdf_path}: a URDF needs --feet "
                             f"LH=frame,RH=frame,LF=frame,RF=frame")
        srdf_path = Path(srdf) if srdf is not None else None
        name = name or urdf_path.stem
        description = description if description is not None else f"robot from {urdf_path.name}"
        urdf_label, srdf_label = urdf_path.name, srdf_path.name if srdf_path else None
    urdf_entry = known.urdf if text in ERD_ROBOTS else str(urdf_path.resolve())
    if text in ERD_ROBOTS and not srdf:
        srdf_entry = known.srdf
    else:
        srdf_entry = str(srdf_path.resolve()) if srdf_path else ""
    missing = [foot for foot in FOOT_NAMES if foot not in feet]
    extra = [foot for foot in feet if foot not in FOOT_NAMES]
    if missing or extra:
        raise InputError(f"feet must map exactly {', '.join(FOOT_NAMES)}; "
                         f"missing {missing or 'none'}, unknown {extra or 'none'}")
    importer = _Importer(urdf_path, srdf_path, feet, state, base_height)
    pin = importer.pin
    if srdf_path is None:
        standing = (f"standing pose by IK, feet below the hips at "
                    f"{100 * importer.standing_extension:.0f} % leg extension")
    else:
        standing = f"{srdf_label} state '{state}'"
    source = f"{urdf_label} + {standing} (pinocchio {pin.__version__})"
    description = (f"{description}; SRB parameters derived from the URDF by "
                   f"`ciplan robot import` (see docs/robots.md)")
    return importer.derive(name, description, source, mu=mu,
                           max_normal_force=max_normal_force, max_foot_velocity=max_foot_velocity,
                           urdf=urdf_entry, srdf=srdf_entry)


def standing_model(urdf: Path, srdf: Path | None, foot_frames: tuple[str, ...] | list[str],
                   state: str = STATE, base_height: float | None = None) -> _Importer:
    """The pinocchio model of a URDF at the standing pose of its import (as
    :func:`standing_joint_angles` takes it): ``model``, ``q0`` (base link at the origin,
    identity orientation), ``legs`` in foot order LH, RH, LF, RF and :meth:`_Importer.leg_ik`."""
    return _Importer(Path(urdf), None if srdf is None else Path(srdf),
                     dict(zip(FOOT_NAMES, foot_frames)), state, base_height)


def standing_joint_angles(urdf: Path, srdf: Path | None, foot_frames: tuple[str, ...] | list[str],
                          state: str = STATE, base_height: float | None = None
                          ) -> dict[str, float]:
    """The standing pose of a robot exactly as ``ciplan robot import`` takes it: URDF joint
    name -> angle (rad) of the twelve leg joints. With an SRDF, its ``state`` reference
    configuration; without one (``srdf`` None), the pose found by inverse kinematics
    (:meth:`_Importer._standing_by_ik`) with the base ``base_height`` m up (None: the default
    extension). ``foot_frames`` in foot order LH, RH, LF, RF. InputError when there is no
    such state, or no joint angles within the URDF limits reach the ground."""
    importer = standing_model(urdf, srdf, foot_frames, state, base_height)
    model = importer.model
    return {model.names[joint]: float(importer.q0[model.joints[joint].idx_q])
            for leg in importer.legs for joint in leg.joints}


def _toml_value(value) -> str:
    """One TOML value; numeric vectors and matrices inline (``[1.0, 2.0, 3.0]``)."""
    import tomli_w

    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    return tomli_w.dumps({"v": value}).removeprefix("v = ").rstrip("\n")


def robot_toml(derivation: Derivation) -> str:
    """Human-readable TOML text of a derived robot, with the derivation notes as comments."""
    import tomllib

    robot = derivation.robot
    data = robot.model_dump(mode="json", exclude_none=True)
    radii = ", ".join(f"{k} {v:g} m" for k, v in derivation.foot_radius.items())
    lines = [
        f"# {robot.name}: single-rigid-body parameters generated by `ciplan robot import`.",
        "# Regenerate rather than edit (method: docs/robots.md and the docstring of",
        "# ciplan/robots/urdf_import.py). Base frame, origin at the whole-body CoM, SI units.",
        "# leg length (full-extension hip-flexion-to-contact reach): "
        f"{derivation.leg_length:.4f} m",
        f"# foot sphere radius: {radii}",
        f"# sum of URDF link masses: {derivation.link_mass_sum:.5f} kg",
    ]
    for key, value in data.items():
        if key != "feet":
            lines.append(f"{key} = {_toml_value(value)}")
    for foot, limits in data["feet"].items():
        lines += ["", f"[feet.{foot}]"]
        lines += [f"{key} = {_toml_value(value)}" for key, value in limits.items()]
    text = "\n".join(lines) + "\n"
    if tomllib.loads(text) != data:  # the hand-joined text must say exactly the same
        raise AssertionError("robot TOML does not round-trip")
    return text


def write_robot(derivation: Derivation, out: str | Path) -> Path:
    """Write a derived robot file atomically (validated again by reading it back)."""
    import tomllib

    from ciplan._atomic import write_text_atomic

    text = robot_toml(derivation)
    robot_from_dict(tomllib.loads(text), "generated robot file")
    out = Path(out)
    if out.is_dir():
        raise InputError(f"--out {out} is a folder; give a .toml file path")
    try:
        write_text_atomic(out, text)
    except OSError as error:
        raise InputError(f"cannot write {out}: {error.strerror or error}") from None
    return out
