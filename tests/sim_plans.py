"""Synthetic plans for the simulation tests, dynamically consistent under the SRB model.

* :func:`sway_plan`: the standing plan with a slow sinusoidal sway of the CoM; the foot forces
  give exactly the CoM acceleration (Σ f = m (c̈ − g)) with zero moment about the CoM
  (minimum-norm split over the four feet).
* :func:`trot_plan`: a slow trot in a straight line at constant height and orientation.
  Footholds are placed symmetric about the CoM so that each diagonal support line passes
  under it, which lets two feet carry the weight with zero moment; swing feet follow a
  smooth arc with analytic velocities and accelerations.
"""

from __future__ import annotations

import numpy as np

from ciplan.plan import Plan
from ciplan.robots import load_robot
from ciplan.testing import standing_plan


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def split_wrench(levers: np.ndarray, force: np.ndarray, moment: np.ndarray) -> np.ndarray:
    """Minimum-norm foot forces (n, 3) with Σ f = force, Σ lever × f = moment."""
    n = len(levers)
    a = np.zeros((6, 3 * n))
    for i in range(n):
        a[:3, 3 * i:3 * i + 3] = np.eye(3)
        a[3:, 3 * i:3 * i + 3] = _skew(levers[i])
    solution, *_ = np.linalg.lstsq(a, np.concatenate([force, moment]), rcond=None)
    return solution.reshape(n, 3)


def sway_plan(horizon: float = 2.0, dt: float = 0.02, amplitude=(0.0, 0.03, 0.015),
              period: float = 2.0, robot: str = "anymal_c") -> Plan:
    """Standing with the CoM swaying by `amplitude` (m, per axis) over `period` (s)."""
    plan = standing_plan(robot, horizon=horizon, dt=dt)
    params = load_robot(robot)
    w = 2 * np.pi / period
    amp = np.asarray(amplitude, dtype=float)
    t = plan.t
    # c = c0 + A (1 - cos(w t)): starts at rest
    plan.base_position = plan.base_position + amp * (1 - np.cos(w * t))[:, None]
    plan.base_linear_velocity = amp * (w * np.sin(w * t))[:, None]
    accel = amp * (w ** 2 * np.cos(w * t[:-1]))[:, None]
    gravity = np.array([0.0, 0.0, -params.gravity])
    forces = np.zeros_like(plan.foot_force)
    for k in range(len(t) - 1):
        levers = plan.foot_position[k] - plan.base_position[k]
        forces[k] = split_wrench(levers, params.mass * (accel[k] - gravity), np.zeros(3))
    plan.foot_force = forces
    plan.goal = dict(plan.goal, x=float(plan.base_position[-1, 0]),
                     y=float(plan.base_position[-1, 1]))
    return plan


def trot_plan(speed: float = 0.2, period: float = 0.6, cycles: int = 3, dt: float = 0.02,
              swing_height: float = 0.08, robot: str = "anymal_c") -> Plan:
    """A straight trot: 0.2 s of standing, `cycles` gait cycles, 0.4 s of standing."""
    params = load_robot(robot)
    mass, g = params.mass, params.gravity
    nominal = params.nominal_feet.copy()
    # symmetric footholds about the CoM (diagonals pass under it)
    half_length = 0.5 * (nominal[2:, 0].mean() - nominal[:2, 0].mean())
    half_width = 0.5 * (nominal[[0, 2], 1].mean() - nominal[[1, 3], 1].mean())
    offsets = np.array([[-half_length, half_width], [-half_length, -half_width],
                        [half_length, half_width], [half_length, -half_width]])
    height = params.nominal_base_height
    pre, post = 0.2, 0.4
    walk = cycles * period
    horizon = pre + walk + post
    n = int(round(horizon / dt))
    t = np.arange(n + 1) * dt

    # base: accelerate and decelerate smoothly over the walk (x(t) with a cosine speed bump)
    def base_x(time):
        s = np.clip((time - pre) / walk, 0, 1)
        mean_speed = speed
        # speed profile v = 2 v̄ sin²(π s): zero at both ends, mean v̄
        return mean_speed * walk * (s - np.sin(2 * np.pi * s) / (2 * np.pi))

    def base_v(time):
        s = np.clip((time - pre) / walk, 0, 1)
        return 2 * speed * np.sin(np.pi * s) ** 2 * ((time >= pre) & (time <= pre + walk))

    def base_a(time):
        s = np.clip((time - pre) / walk, 0, 1)
        inside = (time >= pre) & (time <= pre + walk)
        return 2 * speed * np.pi / walk * np.sin(2 * np.pi * s) * inside

    position = np.zeros((n + 1, 3))
    position[:, 0] = base_x(t)
    position[:, 2] = height
    velocity = np.zeros((n + 1, 3))
    velocity[:, 0] = base_v(t)

    # contact schedule on intervals: diagonal pairs (LH, RF) then (RH, LF) swing
    tk = t[:-1] + 0.5 * dt
    contact = np.ones((n, 4))
    phase = (tk - pre) / period
    walking = (tk >= pre) & (tk < pre + walk)
    first = walking & ((phase % 1.0) < 0.5)
    second = walking & ((phase % 1.0) >= 0.5)
    contact[np.ix_(first, [0, 3])] = 0.0
    contact[np.ix_(second, [1, 2])] = 0.0

    # feet: footholds at the base position at mid-stance (Raibert-like), smooth swings
    feet = np.zeros((n + 1, 4, 3))
    foot_velocity = np.zeros((n + 1, 4, 3))
    foot_acceleration = np.zeros((n, 4, 3))
    swing_time = period / 2
    for foot in range(4):
        # swing windows of this foot
        start_offset = 0.0 if foot in (0, 3) else 0.5
        windows = [(pre + (c + start_offset) * period, pre + (c + start_offset) * period
                    + swing_time) for c in range(cycles)]
        hold = position[0, 0]
        x = np.full(n + 1, hold + offsets[foot, 0])
        vx = np.zeros(n + 1)
        ax = np.zeros(n + 1)
        z = np.zeros(n + 1)
        vz = np.zeros(n + 1)
        az = np.zeros(n + 1)
        for start, end in windows:
            landing = base_x(np.array(end + swing_time / 2))  # base at mid next stance
            x0 = x[np.searchsorted(t, start - 1e-9) - 1] if start > 0 else x[0]
            x1 = float(landing) + offsets[foot, 0]
            inside = (t >= start) & (t < end)
            s = (t[inside] - start) / swing_time
            blend = 10 * s**3 - 15 * s**4 + 6 * s**5
            dblend = (30 * s**2 - 60 * s**3 + 30 * s**4) / swing_time
            ddblend = (60 * s - 180 * s**2 + 120 * s**3) / swing_time**2
            x[inside] = x0 + (x1 - x0) * blend
            vx[inside] = (x1 - x0) * dblend
            ax[inside] = (x1 - x0) * ddblend
            x[t >= end] = x1
            z[inside] = swing_height * np.sin(np.pi * s) ** 2
            vz[inside] = swing_height * np.pi / swing_time * np.sin(2 * np.pi * s)
            az[inside] = swing_height * 2 * np.pi**2 / swing_time**2 * np.cos(2 * np.pi * s)
        feet[:, foot, 0], feet[:, foot, 1], feet[:, foot, 2] = x, offsets[foot, 1], z
        foot_velocity[:, foot, 0], foot_velocity[:, foot, 2] = vx, vz
        foot_acceleration[:, foot, 0], foot_acceleration[:, foot, 2] = ax[:-1], az[:-1]

    force = np.zeros((n, 4, 3))
    gravity = np.array([0.0, 0.0, -g])
    for k in range(n):
        stance = np.flatnonzero(contact[k] > 0.5)
        accel = np.array([base_a(np.array(t[k])), 0.0, 0.0], dtype=float)
        levers = feet[k, stance] - position[k]
        force[k, stance] = split_wrench(levers, mass * (accel - gravity), np.zeros(3))
    euler = np.zeros((n + 1, 3))
    return Plan(
        t=t, base_position=position, base_euler_zyx=euler, base_linear_velocity=velocity,
        base_angular_velocity=np.zeros((n + 1, 3)), foot_position=feet,
        foot_velocity=foot_velocity, foot_force=force, foot_acceleration=foot_acceleration,
        contact=contact, robot=params.summary(),
        goal={"x": float(position[-1, 0]), "y": 0.0, "yaw": 0.0, "horizon": float(horizon),
              "position_tolerance": 0.05, "yaw_tolerance": 0.05},
        settings={"source": "tests/sim_plans.py trot_plan"},
    )
