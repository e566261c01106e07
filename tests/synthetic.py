"""Small synthetic plans for plotting tests (kinematically plausible, not dynamically exact).

``trot_plan`` builds a trot: the diagonal pairs (LH, RF) and (RH, LF) lift in turn, the base
moves forward while turning slowly, feet follow a raised swing arc between footholds placed
under the hips. Stance feet share the weight; swing feet carry no force. With
``discovery=True`` it also attaches a "discovery" solution with relaxed contact (forces that
leak into the swing, small gaps under loaded feet, sliding), so its complementarity products
are visibly non-zero, as in the paper's Fig. 4 (top row).
"""

from __future__ import annotations

import numpy as np

from ciplan.plan import Plan
from ciplan.robots import load_robot


def _rot_z(yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.zeros(yaw.shape + (3, 3))
    rot[..., 0, 0], rot[..., 0, 1] = c, -s
    rot[..., 1, 0], rot[..., 1, 1] = s, c
    rot[..., 2, 2] = 1.0
    return rot


def _schedule(t: np.ndarray, period: float, settle: float) -> np.ndarray:
    """Contact (1 stance, 0 swing) per sample, (len(t), 4); feet LH, RH, LF, RF."""
    contact = np.ones((len(t), 4))
    phase = ((t - settle) / period) % 1.0
    cycles = np.floor((t[-1] - 2 * settle) / period)  # whole gait cycles only
    moving = (t >= settle) & (t < settle + cycles * period)
    pair_a = moving & (phase < 0.5)   # LH + RF swing
    pair_b = moving & (phase >= 0.5)  # RH + LF swing
    contact[pair_a, 0] = contact[pair_a, 3] = 0.0
    contact[pair_b, 1] = contact[pair_b, 2] = 0.0
    return contact


def _feet(t, base_xy, yaw, robot, contact, swing_height):
    """Foot positions: fixed footholds in stance, smooth raised arcs in swing."""
    hips = robot.nominal_feet.copy()
    hips[:, 2] = 0.0
    under_hips = base_xy[:, None, :] + np.einsum("kij,fj->kfi", _rot_z(yaw), hips)[..., :2]
    feet = np.zeros((len(t), 4, 3))
    for foot in range(4):
        c = contact[:, foot] > 0.5
        # stance segments: [start, end) runs of c
        edges = np.flatnonzero(np.diff(np.r_[0, c.astype(int), 0]))
        segments = list(zip(edges[::2], edges[1::2]))
        holds = []
        for start, end in segments:
            hold = under_hips[(start + end - 1) // 2, foot].copy()
            feet[start:end, foot, :2] = hold
            holds.append((start, end, hold))
        for (_, end_a, hold_a), (start_b, _, hold_b) in zip(holds, holds[1:]):
            k = np.arange(end_a, start_b)
            s = (k - end_a + 1) / (start_b - end_a)  # lands on the last swing sample
            blend = 3 * s**2 - 2 * s**3
            feet[k, foot, :2] = hold_a + blend[:, None] * (hold_b - hold_a)
            feet[k, foot, 2] = swing_height * np.sin(np.pi * s)
    return feet


def trot_plan(n: int = 60, dt: float = 0.025, speed: float = 0.3, yaw_rate: float = 0.25,
              period: float = 0.5, discovery: bool = True, robot: str = "anymal_c") -> Plan:
    """A trotting plan of n intervals of length dt (see the module docstring)."""
    robot = load_robot(robot)
    t = np.arange(n + 1) * dt
    settle = 0.1
    yaw = yaw_rate * t
    velocity = np.stack([speed * np.cos(yaw), speed * np.sin(yaw), np.zeros_like(t)], axis=1)
    velocity[:, 2] = 0.02 * 2 * np.pi / period * np.cos(2 * np.pi * t / period)
    position = np.zeros((n + 1, 3))
    position[1:, :2] = np.cumsum(velocity[:-1, :2] * dt, axis=0)
    position[:, 2] = robot.nominal_base_height + 0.02 * np.sin(2 * np.pi * t / period)
    euler = np.stack([yaw, 0.03 * np.sin(2 * np.pi * t / period),
                      0.02 * np.sin(4 * np.pi * t / period)], axis=1)
    omega = np.zeros((n + 1, 3))
    omega[:, 2] = yaw_rate
    omega[:, 1] = 0.03 * 2 * np.pi / period * np.cos(2 * np.pi * t / period)

    # contact and force k act on [t_k, t_k+1); the foot is on the ground at the end of it
    contact = _schedule(t[:-1], period, settle)
    grounded = np.vstack([contact[:1], contact])
    feet = _feet(t, position[:, :2], yaw, robot, grounded, swing_height=0.08)
    foot_velocity = np.zeros_like(feet)
    foot_velocity[1:] = np.diff(feet, axis=0) / dt  # backward differences (implicit steps)
    foot_acceleration = np.diff(foot_velocity, axis=0) / dt

    weight = robot.mass * robot.gravity
    n_stance = np.maximum(contact.sum(axis=1, keepdims=True), 1.0)
    force = np.zeros((n, 4, 3))
    force[..., 2] = contact * weight / n_stance
    force[..., 0] = 0.08 * force[..., 2] * np.sin(2 * np.pi * t[:-1, None] / period)
    force[..., 1] = 0.05 * force[..., 2] * np.array([1.0, -1.0, 1.0, -1.0])

    plan = Plan(
        t=t, base_position=position, base_euler_zyx=euler, base_linear_velocity=velocity,
        base_angular_velocity=omega, foot_position=feet, foot_velocity=foot_velocity,
        foot_force=force, foot_acceleration=foot_acceleration, contact=contact,
        robot=robot.summary(),
        goal={"x": float(position[-1, 0]) + 0.02, "y": float(position[-1, 1]) - 0.01,
              "yaw": float(yaw[-1]), "horizon": float(t[-1]), "position_tolerance": 0.05,
              "yaw_tolerance": 0.1},
        status="verified",
        stages=[
            {"name": "discovery", "status": "converged", "iterations": 143, "wall_time": 4.21,
             "objective": 35.2, "max_violation": 2.1e-3},
            {"name": "refinement", "status": "converged", "iterations": 58, "wall_time": 2.05,
             "objective": 31.9, "max_violation": 4.0e-9},
        ],
    )
    if discovery:
        plan.discovery = _relaxed(plan, period)
    return plan


def _relaxed(plan: Plan, period: float) -> dict[str, np.ndarray]:
    """A discovery-like solution: smoothed contact, leaking forces, gaps and foot sliding."""
    n = plan.n_intervals
    kernel = np.ones(5) / 5
    contact = np.stack([np.convolve(np.pad(plan.contact[:, i], 2, mode="edge"), kernel, "valid")
                        for i in range(4)], axis=1)
    force = plan.foot_force.copy()
    weight_share = plan.foot_force[..., 2].max()
    force[..., 2] = np.maximum(force[..., 2], 0.0) * 0.9 + 0.1 * weight_share * contact
    feet = plan.foot_position.copy()
    feet[..., 2] += 0.004 * (1 + np.sin(2 * np.pi * plan.t[:, None] / period + np.arange(4)))
    foot_velocity = plan.foot_velocity.copy()
    foot_velocity[..., 0] += 0.02 * np.cos(2 * np.pi * plan.t[:, None] / period)
    arrays = {name: getattr(plan, name).copy() for name in
              ("t", "base_position", "base_euler_zyx", "base_linear_velocity",
               "base_angular_velocity", "foot_acceleration")}
    arrays.pop("t")
    arrays.update(foot_position=feet, foot_velocity=foot_velocity, foot_force=force,
                  contact=contact)
    assert arrays["contact"].shape == (n, 4)
    return arrays
