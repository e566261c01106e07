"""Small helpers shared by the figures, the viewer and the report."""

from __future__ import annotations

import numpy as np

from ciplan.robots import FOOT_NAMES

FOOT_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728")
"""One colour per foot (LH, RH, LF, RF), the same in every figure and in the viewer."""

CONTACT_THRESHOLD = 0.5
"""A foot counts as in contact on an interval when its contact mode z is at least this."""


def nominal_feet(robot: dict) -> np.ndarray:
    """Nominal foot positions in the base frame (4, 3), m, from a plan's robot dict.

    Falls back to a generic 0.7 m × 0.4 m stance 0.5 m below the base when absent.
    """
    feet = (robot or {}).get("feet") or {}
    try:
        return np.array([feet[name]["nominal"] for name in FOOT_NAMES], dtype=float)
    except (KeyError, TypeError, ValueError):
        return np.array([[-0.35, 0.2, -0.5], [-0.35, -0.2, -0.5],
                         [0.35, 0.2, -0.5], [0.35, -0.2, -0.5]])


def rotation_matrices(euler_zyx: np.ndarray) -> np.ndarray:
    """Base-to-world rotations R = Rz(yaw)·Ry(pitch)·Rx(roll) for angles (..., 3) → (..., 3, 3)."""
    euler = np.asarray(euler_zyx, dtype=float)
    cy, sy = np.cos(euler[..., 0]), np.sin(euler[..., 0])
    cp, sp = np.cos(euler[..., 1]), np.sin(euler[..., 1])
    cr, sr = np.cos(euler[..., 2]), np.sin(euler[..., 2])
    rot = np.empty(euler.shape[:-1] + (3, 3))
    rot[..., 0, 0] = cy * cp
    rot[..., 0, 1] = cy * sp * sr - sy * cr
    rot[..., 0, 2] = cy * sp * cr + sy * sr
    rot[..., 1, 0] = sy * cp
    rot[..., 1, 1] = sy * sp * sr + cy * cr
    rot[..., 1, 2] = sy * sp * cr - cy * sr
    rot[..., 2, 0] = -sp
    rot[..., 2, 1] = cp * sr
    rot[..., 2, 2] = cp * cr
    return rot


def terrain_of(plan):
    from ciplan.terrain import terrain_from_description

    return terrain_from_description(plan.terrain)


def ground_height(plan, xy: np.ndarray) -> np.ndarray:
    """Terrain height (m) under points (..., 2)."""
    xy = np.asarray(xy, dtype=float)
    return terrain_of(plan).height(xy[..., 0], xy[..., 1])


def normal_tangential(plan, foot_position: np.ndarray, force: np.ndarray):
    """Normal component (...,) and tangential components (..., 2) of foot forces, N."""
    return terrain_of(plan).decompose(foot_position, force)


def contact_runs(t: np.ndarray, contact: np.ndarray) -> list[list[tuple[float, float]]]:
    """Per foot, the (start, duration) spans in s where contact ≥ CONTACT_THRESHOLD."""
    runs = []
    for foot in range(contact.shape[1]):
        on = np.r_[0, (contact[:, foot] >= CONTACT_THRESHOLD).astype(int), 0]
        edges = np.flatnonzero(np.diff(on))
        runs.append([(float(t[a]), float(t[b] - t[a])) for a, b in zip(edges[::2], edges[1::2])])
    return runs


def footholds(plan) -> list[np.ndarray]:
    """Per foot, the mean foot position (k, 3) of each contact phase, m."""
    holds = []
    for foot in range(4):
        on = np.r_[0, (plan.contact[:, foot] >= CONTACT_THRESHOLD).astype(int), 0]
        edges = np.flatnonzero(np.diff(on))
        points = [plan.foot_position[a:b + 1, foot].mean(axis=0)
                  for a, b in zip(edges[::2], edges[1::2])]
        holds.append(np.array(points).reshape(-1, 3))
    return holds


def goal_of(plan) -> dict | None:
    """The plan's goal with float x, y, tolerance and yaw (or None), or None if unusable."""
    goal = plan.goal or {}
    try:
        x, y = float(goal["x"]), float(goal["y"])
    except (KeyError, TypeError, ValueError):
        return None
    yaw = goal.get("yaw")
    return {"x": x, "y": y, "yaw": None if yaw is None else float(yaw),
            "position_tolerance": float(goal.get("position_tolerance") or 0.0),
            "yaw_tolerance": float(goal.get("yaw_tolerance") or 0.0)}
