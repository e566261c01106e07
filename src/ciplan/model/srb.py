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
        standing at rest on the terrain (None: flat ground at height 0), m and rad.

        The feet stand on the terrain under their nominal stance; the base is the nominal
        height above their mean height, pitched and rolled like the plane fitted through them.
        A foot over ground deeper below the highest foot than a leg reaches below the CoM
        (the kinematic box's lowest point: over a gap) has nothing to stand on there: it is
        held at the mean height of the feet that have, and the base follows those.
        """
        robot = self.robot
        base = np.array([position_xy[0], position_xy[1], robot.nominal_base_height])
        rotation = np.asarray(rotation_matrix([yaw, 0.0, 0.0]))
        feet = base + robot.nominal_feet @ rotation.T
        feet[:, 2] = 0.0 if terrain is None else terrain.height(feet[:, 0], feet[:, 1])
        unsupported = feet[:, 2] < feet[:, 2].max() + robot.box_min[:, 2].min()
        feet[unsupported, 2] = feet[~unsupported, 2].mean()
        base[2] += feet[:, 2].mean()
        pitch = roll = 0.0
        if terrain is not None and np.ptp(feet[:, 2]) > 0:
            offsets = feet[:, :2] - feet[:, :2].mean(axis=0)
            gradient = np.linalg.lstsq(offsets, feet[:, 2] - feet[:, 2].mean(), rcond=None)[0]
            forward, lateral = rotation[:2, 0] @ gradient, rotation[:2, 1] @ gradient
            normal = np.array([-forward, -lateral, 1.0]) / np.sqrt(1 + forward**2 + lateral**2)
            pitch, roll = float(np.arctan2(normal[0], normal[2])), float(-np.arcsin(normal[1]))
        return base, np.array([yaw, pitch, roll]), feet

    def nominal_state(self, position_xy=(0.0, 0.0), yaw: float = 0.0, terrain=None) -> np.ndarray:
        """Standing at rest on the terrain (``standing_pose``), all velocities zero."""
        base, euler, feet = self.standing_pose(position_xy, yaw, terrain)
        return pack_state(base, euler, np.zeros(3), np.zeros(3),
                          feet, np.zeros((4, 3)))
