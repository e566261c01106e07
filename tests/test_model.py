"""The CasADi SRB model against an independent NumPy model and against physics.

The reference implementation below uses SciPy's rotations and its own angular-velocity
kinematics (derived from how ZYX Euler rates compose), not ``ciplan.model.rotations``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ciplan.model.srb import SRBModel, pack_state, unpack_state
from ciplan.robots import load_robot
from ciplan.testing import standing_forces

ROBOT = load_robot("anymal_c")
MODEL = SRBModel(ROBOT)


# --- independent reference ------------------------------------------------------------------

def rot(euler_zyx) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (intrinsic z-y'-x''), base to world."""
    return Rotation.from_euler("ZYX", np.asarray(euler_zyx, dtype=float)).as_matrix()


def skew(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def euler_rates_to_omega(euler_zyx) -> np.ndarray:
    """E(θ) with ω = E θ̇: yaw turns about world z, pitch about the once-yawed y axis, roll
    about the yawed-and-pitched x axis (the composition of R = Rz Ry Rx)."""
    yaw, pitch, _ = euler_zyx
    rz = Rotation.from_euler("Z", yaw).as_matrix()
    rzy = Rotation.from_euler("ZY", [yaw, pitch]).as_matrix()
    return np.column_stack([[0.0, 0.0, 1.0], rz[:, 1], rzy[:, 0]])


def reference_xdot(x: np.ndarray, u: np.ndarray, robot=ROBOT) -> np.ndarray:
    c, theta, c_dot, omega = x[0:3], x[3:6], x[6:9], x[9:12]
    feet = x[12:24].reshape(4, 3)
    feet_dot = x[24:36]
    forces = u[0:12].reshape(4, 3)
    feet_ddot = u[12:24]
    r = rot(theta)
    inertia_world = r @ robot.inertia_matrix @ r.T
    moment = sum(np.cross(feet[i] - c, forces[i]) for i in range(4))
    omega_dot = np.linalg.solve(inertia_world, moment - np.cross(omega, inertia_world @ omega))
    c_ddot = forces.sum(axis=0) / robot.mass - np.array([0.0, 0.0, robot.gravity])
    theta_dot = np.linalg.solve(euler_rates_to_omega(theta), omega)
    return np.concatenate([c_dot, theta_dot, c_ddot, omega_dot, feet_dot, feet_ddot])


def random_state_input(rng: np.random.Generator):
    c = rng.uniform([-2, -2, 0.3], [2, 2, 0.7])
    theta = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-1.3, 1.3), rng.uniform(-1.3, 1.3)])
    c_dot = rng.normal(0, 1, 3)
    omega = rng.normal(0, 1.5, 3)
    feet = c + rng.uniform(-0.6, 0.6, (4, 3))
    feet_dot = rng.normal(0, 1, (4, 3))
    x = pack_state(c, theta, c_dot, omega, feet, feet_dot)
    u = np.concatenate([rng.normal(0, 150, 12), rng.normal(0, 5, 12)])
    return x, u


def f_ct(x, u) -> np.ndarray:
    return np.asarray(MODEL.f_ct(x, u)).ravel()


# --- dynamics against the reference ---------------------------------------------------------

@settings(max_examples=60, deadline=None)
@given(st.integers(min_value=0, max_value=2**32 - 1))
def test_f_ct_matches_numpy_reference(seed):
    x, u = random_state_input(np.random.default_rng(seed))
    np.testing.assert_allclose(f_ct(x, u), reference_xdot(x, u), rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(10))
def test_f_dt_is_forward_euler(seed):
    rng = np.random.default_rng(seed)
    x, u = random_state_input(rng)
    dt = rng.uniform(1e-3, 0.1)
    x_next = np.asarray(MODEL.f_dt(x, u, dt)).ravel()
    np.testing.assert_allclose(x_next, x + dt * reference_xdot(x, u), rtol=0, atol=1e-9)


def test_state_layout_round_trip():
    x, _ = random_state_input(np.random.default_rng(1))
    parts = unpack_state(x)
    np.testing.assert_array_equal(pack_state(*parts.values()), x)


# --- T(θ) against finite differences of rotation matrices --------------------------------

@pytest.mark.parametrize("seed", range(20))
def test_euler_rate_matrix_gives_world_angular_velocity(seed):
    """d/dt R(θ + t·T(θ)ω) at t = 0 equals skew(ω)·R(θ), by central differences."""
    from ciplan.model.rotations import euler_rate_matrix

    rng = np.random.default_rng(seed)
    theta = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-1.3, 1.3),
                      rng.uniform(-np.pi, np.pi)])
    omega = rng.normal(0, 1, 3)
    theta_dot = np.asarray(euler_rate_matrix(theta)).reshape(3, 3) @ omega
    h = 1e-6
    r_dot = (rot(theta + h * theta_dot) - rot(theta - h * theta_dot)) / (2 * h)
    # central-difference error O(h² |θ̇|³) ≈ 1e-11; rounding ≈ 1e-16/h = 1e-10
    np.testing.assert_allclose(r_dot, skew(omega) @ rot(theta), rtol=0, atol=1e-8)


def test_rotation_matrix_matches_scipy():
    from ciplan.model.rotations import rotation_matrix

    rng = np.random.default_rng(3)
    for _ in range(20):
        theta = rng.uniform(-np.pi, np.pi, 3)
        np.testing.assert_allclose(np.asarray(rotation_matrix(theta)), rot(theta), atol=1e-14)


# --- free fall -----------------------------------------------------------------------------

def rk4(x, u, dt, steps, f=f_ct):
    trajectory = [x]
    for _ in range(steps):
        k1 = f(x, u)
        k2 = f(x + dt / 2 * k1, u)
        k3 = f(x + dt / 2 * k2, u)
        k4 = f(x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        trajectory.append(x)
    return np.array(trajectory)


def angular_momentum(x) -> np.ndarray:
    r = rot(x[3:6])
    return r @ ROBOT.inertia_matrix @ r.T @ x[9:12]


# RK4 at dt = 1e-3 over 1 s conserves I_W ω to rounding level (measured below 1e-14 relative
# for the cases below; the error shrinks as dt⁴: 2e-12 at dt = 1e-2, 2e-8 at dt = 1e-1).
# 1e-9 leaves a wide margin and still catches a wrong T(θ) (measured 1e-2) or a sign error
# in the gyroscopic term (measured 2e-1).
MOMENTUM_RTOL = 1e-9


@pytest.mark.parametrize("omega0", [(0.3, -0.2, 1.5), (1.0, 0.5, -0.4), (-0.7, 0.9, 0.2)])
def test_free_fall(omega0):
    v0 = np.array([0.4, -0.3, 1.2])
    x0 = pack_state(np.array([0.1, 0.2, 0.5]), np.array([0.3, 0.1, -0.2]), v0,
                    np.array(omega0), np.zeros((4, 3)), np.zeros((4, 3)))
    dt, steps = 1e-3, 1000
    traj = rk4(x0, np.zeros(24), dt, steps)
    assert np.abs(traj[:, 4]).max() < 1.3, "pitch must stay away from gimbal lock"
    t = dt * np.arange(steps + 1)
    g = ROBOT.gravity
    expected = x0[0:3] + np.outer(t, v0) - 0.5 * g * np.outer(t ** 2, [0.0, 0.0, 1.0])
    # the CoM motion is quadratic in t: RK4 is exact up to rounding
    np.testing.assert_allclose(traj[:, 0:3], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj[:, 6:9], v0 + np.outer(t, [0.0, 0.0, -g]), rtol=0, atol=1e-12)
    l0 = angular_momentum(x0)
    drift = max(np.linalg.norm(angular_momentum(x) - l0) for x in traj) / np.linalg.norm(l0)
    assert drift < MOMENTUM_RTOL
    # the body does tumble: the world-frame ω changes while I_W ω does not
    assert np.linalg.norm(traj[-1, 9:12] - x0[9:12]) > 1e-2


def test_free_fall_catches_wrong_euler_rates():
    """The momentum check is sensitive: integrating θ with Eᵀ instead of E⁻¹ breaks it."""
    x0 = pack_state(np.array([0.0, 0.0, 0.5]), np.array([0.3, 0.1, -0.2]), np.zeros(3),
                    np.array([0.3, -0.2, 1.5]), np.zeros((4, 3)), np.zeros((4, 3)))

    def wrong(x, u):
        xdot = reference_xdot(x, u)
        xdot[3:6] = euler_rates_to_omega(x[3:6]).T @ x[9:12]  # deliberately wrong kinematics
        return xdot

    x = rk4(x0, np.zeros(24), 1e-3, 1000, f=wrong)[-1]
    l0 = angular_momentum(x0)
    assert np.linalg.norm(angular_momentum(x) - l0) / np.linalg.norm(l0) > 1e3 * MOMENTUM_RTOL


# --- standing ------------------------------------------------------------------------------

@pytest.mark.parametrize("position_xy, yaw", [((0.0, 0.0), 0.0), ((1.5, -0.7), 0.8),
                                              ((-3.0, 2.0), -2.5)])
def test_standing_is_an_equilibrium(position_xy, yaw):
    x = MODEL.nominal_state(position_xy=position_xy, yaw=yaw)
    forces = standing_forces(ROBOT, x)
    np.testing.assert_allclose(forces.sum(axis=0), [0.0, 0.0, ROBOT.weight], atol=1e-9)
    u = np.concatenate([forces.reshape(12), np.zeros(12)])
    xdot = f_ct(x, u)
    np.testing.assert_allclose(xdot, 0.0, atol=1e-12)
    np.testing.assert_allclose(reference_xdot(x, u), 0.0, atol=1e-12)


def test_standing_forces_with_an_asymmetric_stance():
    """With the CoM off the stance centre the forces are unequal but still balance."""
    x = MODEL.nominal_state()
    x[0] += 0.05
    x[1] -= 0.03
    forces = standing_forces(ROBOT, x)
    assert np.ptp(forces[:, 2]) > 1.0
    u = np.concatenate([forces.reshape(12), np.zeros(12)])
    np.testing.assert_allclose(f_ct(x, u), 0.0, atol=1e-12)


def test_nominal_state_feet_on_ground_below_nominal_stance():
    x = MODEL.nominal_state(position_xy=(1.0, 2.0), yaw=0.5)
    parts = unpack_state(x)
    np.testing.assert_allclose(parts["foot_position"][:, 2], 0.0)
    base = rot([0.5, 0.0, 0.0]).T @ (parts["foot_position"] - parts["base_position"]).T
    np.testing.assert_allclose(base[:2].T, ROBOT.nominal_feet[:, :2], atol=1e-12)
