"""SRB dynamics with feet positions and velocities as states, built once as CasADi Functions.

State x (36) = [c (3), θ (3, yaw-pitch-roll), ċ (3), ω (3, world frame),
r_1..r_4 (12), ṙ_1..ṙ_4 (12)]; input u (24) = [f_1..f_4 (12), r̈_1..r̈_4 (12)]; feet ordered
LH, RH, LF, RF; everything in the world frame, SI units.

Dynamics (paper eqs. 3-6, with two slips of the paper's text corrected):

    θ̇ = T(θ) ω
    ω̇ = I_W⁻¹ ( Σ_i (r_i − c) × f_i − ω × I_W ω ),   I_W = R I_B Rᵀ
    c̈ = (1/m) Σ_i f_i + g
    ṙ_i = ṙ_i,  r̈_i = r̈_i (input)

The paper writes the moment as f_i × (r_i − c), which has the wrong sign, and adds m·g inside
the sum over feet (four times); the physically right forms are used here.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ciplan.model.rotations import euler_rate_matrix, rotation_matrix
from ciplan.robots import FOOT_NAMES, Robot

N_FEET = 4

STANDING_ITERATIONS = 60
"""Fixed-point iterations of ``SRBModel.turned_stance_pose`` (attitude ↔ feet on the terrain)."""

STANDING_DAMPING = 0.5
"""Share of the fitted plane's attitude change each iteration takes (a full step can cycle
beside an edge: pitching moves the feet across it and back)."""

STANDING_TOLERANCE = 1e-6
"""rad: the standing attitude is found when an iteration changes it by less."""


def plane_attitude(feet: np.ndarray, heading: np.ndarray) -> tuple[float, float]:
    """(pitch, roll) rad of a base heading along ``heading`` (3, 3, the yaw rotation) on the
    plane fitted (least squares) through the feet (4, 3)."""
    offsets = feet[:, :2] - feet[:, :2].mean(axis=0)
    gradient = np.linalg.lstsq(offsets, feet[:, 2] - feet[:, 2].mean(), rcond=None)[0]
    forward, lateral = heading[:2, 0] @ gradient, heading[:2, 1] @ gradient
    normal = np.array([-forward, -lateral, 1.0]) / np.sqrt(1 + forward**2 + lateral**2)
    return float(np.arctan2(normal[0], normal[2])), float(-np.arcsin(normal[1]))


@dataclass(frozen=True)
class StateLayout:
    """Named slices of the state and input vectors (decision variables by name, never by stride)."""

    nx: int = 36
    nu: int = 24

    base_position = slice(0, 3)
    base_euler = slice(3, 6)
    base_linear_velocity = slice(6, 9)
    base_angular_velocity = slice(9, 12)
    foot_position = slice(12, 24)
    foot_velocity = slice(24, 36)
    foot_force = slice(0, 12)
    foot_acceleration = slice(12, 24)

    @staticmethod
    def foot(i: int, block: slice) -> slice:
        """The 3 entries of foot i inside a 12-entry foot block (positions, velocities, ...)."""
        return slice(block.start + 3 * i, block.start + 3 * i + 3)


LAYOUT = StateLayout()

STATE_LABELS = tuple(
    [f"base_position {a}" for a in "xyz"]
    + [f"base_euler_zyx {a}" for a in ("yaw", "pitch", "roll")]
    + [f"base_linear_velocity {a}" for a in "xyz"]
    + [f"base_angular_velocity {a}" for a in "xyz"]
    + [f"{block} {foot} {a}" for block in ("foot_position", "foot_velocity")
       for foot in FOOT_NAMES for a in "xyz"])
"""Name of each state entry, "quantity component" (e.g. "foot_velocity LH x")."""
INPUT_LABELS = tuple(f"{block} {foot} {a}" for block in ("foot_force", "foot_acceleration")
                     for foot in FOOT_NAMES for a in "xyz")
"""Name of each input entry (e.g. "foot_force RF z")."""


def pack_state(base_position, base_euler, base_linear_velocity, base_angular_velocity,
               foot_position, foot_velocity) -> np.ndarray:
    """Stack named NumPy arrays (..., 3) / (..., 4, 3) into states (..., 36)."""
    lead = np.shape(base_position)[:-1]
    return np.concatenate([
        base_position, base_euler, base_linear_velocity, base_angular_velocity,
        np.reshape(foot_position, lead + (12,)), np.reshape(foot_velocity, lead + (12,)),
    ], axis=-1)


def unpack_state(x: np.ndarray) -> dict[str, np.ndarray]:
    """Named views of states (..., 36)."""
    lead = x.shape[:-1]
    return {
        "base_position": x[..., LAYOUT.base_position],
        "base_euler_zyx": x[..., LAYOUT.base_euler],
        "base_linear_velocity": x[..., LAYOUT.base_linear_velocity],
        "base_angular_velocity": x[..., LAYOUT.base_angular_velocity],
        "foot_position": x[..., LAYOUT.foot_position].reshape(lead + (4, 3)),
        "foot_velocity": x[..., LAYOUT.foot_velocity].reshape(lead + (4, 3)),
    }


def unpack_input(u: np.ndarray) -> dict[str, np.ndarray]:
    """Named views of inputs (..., 24)."""
    lead = u.shape[:-1]
    return {
        "foot_force": u[..., LAYOUT.foot_force].reshape(lead + (4, 3)),
        "foot_acceleration": u[..., LAYOUT.foot_acceleration].reshape(lead + (4, 3)),
    }


class SRBModel:
    """The SRB model of one robot: ``f_ct(x, u) -> ẋ`` and ``f_dt(x, u, dt) -> x⁺`` (forward Euler)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.layout = LAYOUT
        self.nx, self.nu = LAYOUT.nx, LAYOUT.nu
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        dt = ca.SX.sym("dt")
        xdot = self._continuous_dynamics(x, u)
        self.f_ct = ca.Function("f_ct", [x, u], [xdot], ["x", "u"], ["xdot"])
        self.f_dt = ca.Function("f_dt", [x, u, dt], [x + dt * self.f_ct(x, u)],
                                ["x", "u", "dt"], ["x_next"])

    def _continuous_dynamics(self, x, u):
        robot, L = self.robot, self.layout
        c = x[L.base_position]
        theta = x[L.base_euler]
        c_dot = x[L.base_linear_velocity]
        omega = x[L.base_angular_velocity]
        foot_velocity = x[L.foot_velocity]
        foot_acceleration = u[L.foot_acceleration]

        rotation = rotation_matrix(theta)
        inertia_world = rotation @ ca.DM(robot.inertia_matrix) @ rotation.T
        total_force = ca.SX.zeros(3)
        total_moment = ca.SX.zeros(3)
        for i in range(N_FEET):
            r_i = x[L.foot(i, L.foot_position)]
            f_i = u[L.foot(i, L.foot_force)]
            total_force += f_i
            total_moment += ca.cross(r_i - c, f_i)
        gravity = ca.DM([0.0, 0.0, -robot.gravity])
        c_ddot = total_force / robot.mass + gravity
        omega_dot = ca.solve(inertia_world, total_moment - ca.cross(omega, inertia_world @ omega))
        theta_dot = euler_rate_matrix(theta) @ omega
        return ca.vertcat(c_dot, theta_dot, c_ddot, omega_dot, foot_velocity, foot_acceleration)

    def standing_pose(self, position_xy=(0.0, 0.0), yaw: float = 0.0, terrain=None):
        """(base position (3,), Euler angles [yaw, pitch, roll] (3,), feet (4, 3)) of the robot
        standing at rest at the start of a task on the terrain (None: flat ground at height
        0), m and rad: the start's convention, which the verifier's ``standing_state`` writes
        in its own code.

        The feet stand on the terrain under their nominal stance; the base is the nominal
        height above their mean height, pitched and rolled like the plane fitted through them.
        A foot over ground deeper below the highest foot than a leg reaches below the CoM
        (the kinematic box's lowest point: over a gap) has nothing to stand on there: it is
        held at the mean height of the feet that have, and the base follows those.
        """
        heading = np.asarray(rotation_matrix([yaw, 0.0, 0.0]))
        base, feet = self._stand_turned(terrain, np.array(position_xy, dtype=float), heading)
        base[2] = self.robot.nominal_base_height + feet[:, 2].mean()
        if terrain is None or np.ptp(feet[:, 2]) == 0:
            return base, np.array([yaw, 0.0, 0.0]), feet
        return base, np.array([yaw, *plane_attitude(feet, heading)]), feet

    def turned_stance_pose(self, position_xy=(0.0, 0.0), yaw: float = 0.0, terrain=None):
        """(base (3,), Euler angles (3,), feet (4, 3)) of the robot standing on the terrain as
        on level ground turned with it, m and rad: the pose of the reference along the way
        (``ciplan.task.reference_pose``). The base pitched and rolled like the plane fitted
        through the feet, each foot where its nominal stance, turned with the base, meets
        the terrain, and the base above them by that turned stance; on a plane every foot is
        then at its nominal place in the base frame. The attitude and the feet depend on each
        other: found by damped fixed-point iteration (``STANDING_ITERATIONS``); where it finds
        no fixed point (beside a step's edge, where pitching moves a foot across the edge and
        back) the iterate whose feet lie least outside their kinematic boxes. On level ground
        it is ``standing_pose``. The start's feet, straight below the level stance, under a
        base pitched like them (0.6 rad on TOWR's 0.5 m block and its 35° slope), lie 23 cm
        outside the hind feet's boxes (benchmarks/standing_reference.py); as the reference,
        that pose pulled MD towards postures the boxes do not hold. Over a gap a foot is held
        as in ``standing_pose``, its depth measured along the turned stance.
        """
        base, euler, feet = self.standing_pose(position_xy, yaw, terrain)
        if not euler[1] and not euler[2]:
            return base, euler, feet
        xy = base[:2]
        heading = np.asarray(rotation_matrix([yaw, 0.0, 0.0]))
        attitude = np.zeros(2)
        best = (self.box_excess(base, np.asarray(rotation_matrix(list(euler))), feet),
                base, euler[1:], feet)
        for _ in range(STANDING_ITERATIONS):
            step = np.array(plane_attitude(feet, heading)) - attitude
            attitude = attitude + STANDING_DAMPING * step
            rotation = np.asarray(rotation_matrix([yaw, *attitude]))
            base, feet = self._stand_turned(terrain, xy, rotation)
            excess = self.box_excess(base, rotation, feet)
            if excess < best[0]:
                best = (excess, base, attitude, feet)
            if np.abs(step).max() < STANDING_TOLERANCE:
                break
        _, base, attitude, feet = best
        return base, np.array([yaw, *attitude]), feet

    def box_excess(self, base: np.ndarray, rotation: np.ndarray, feet: np.ndarray) -> float:
        """How far (m) the feet (4, 3) lie outside their kinematic boxes at most, for a base at
        ``base`` turned by ``rotation`` (3, 3); ≤ 0 when all four are inside."""
        in_base = (feet - base) @ rotation
        return float(np.max(np.maximum(self.robot.box_min - in_base,
                                       in_base - self.robot.box_max)))

    def _stand_turned(self, terrain, xy: np.ndarray, rotation: np.ndarray):
        """(base (3,), feet (4, 3)): the nominal stance turned by ``rotation`` (3, 3) under a
        base at ``xy``, its feet on the terrain, the base above them by the turned stance's
        mean height. A foot whose ground lies deeper, measured along the turned stance, than
        a leg reaches below the CoM under the highest (over a gap) is held where the others'
        stance puts it."""
        offsets = self.robot.nominal_feet @ rotation.T
        feet = np.column_stack([xy + offsets[:, :2], np.zeros(len(offsets))])
        if terrain is not None:
            feet[:, 2] = terrain.height(feet[:, 0], feet[:, 1])
        base_heights = feet[:, 2] - offsets[:, 2]  # the base height each foot asks for
        unsupported = base_heights < base_heights.max() + self.robot.box_min[:, 2].min()
        feet[unsupported, 2] = offsets[unsupported, 2] + base_heights[~unsupported].mean()
        return np.array([xy[0], xy[1], float(np.mean(feet[:, 2] - offsets[:, 2]))]), feet

    def nominal_state(self, position_xy=(0.0, 0.0), yaw: float = 0.0, terrain=None) -> np.ndarray:
        """Standing at rest on the terrain (``standing_pose``), all velocities zero."""
        base, euler, feet = self.standing_pose(position_xy, yaw, terrain)
        return pack_state(base, euler, np.zeros(3), np.zeros(3),
                          feet, np.zeros((4, 3)))
