"""Can the robot be held up on its way? A quick necessary check before any solve.

At a base position, the feet can reach the terrain points under their kinematic boxes; the
ground can push on a foot only inside the friction pyramid of the point it stands on. If no
non-negative combination of those pyramids' edges gives a net upward force (an LP), no
stance there can carry the robot. The way to the goal is judged along the straight line from
the start, with lateral detours of up to ``DETOUR`` m: if at some point of it no detour
position can carry the robot, the task is refused before planning (for instance TOWR's
chimneys: planes steeper than the friction cone, the same plane under every foot). Bracing
between walls that face each other passes, since opposite pyramids add up to an upward force.
The pyramids are those of the terrain's faces (``Terrain.faces``): the contact frame's blend
at a kink is a line of zero width that no stance can rely on.
"""

from __future__ import annotations

import numpy as np

DETOUR = 1.0
"""Largest lateral offset from the straight line that the check tries, m."""


def _pyramid_edges(frames: np.ndarray, mu: float) -> np.ndarray:
    """Edges n ± μ t_j of the planner's friction pyramids (``contact.FRICTION_FACES``: inside
    Coulomb's cone, touching it along t1 and t2) at points with contact frames (P, 3, 3)."""
    t1, t2, n = frames[:, 0], frames[:, 1], frames[:, 2]
    return np.concatenate([n + mu * t1, n - mu * t1, n + mu * t2, n - mu * t2])


def can_carry(terrain, robot, base_xy: np.ndarray, yaw: float, samples: int = 5) -> bool:
    """Whether the terrain points under the feet's kinematic boxes, with the base at
    ``base_xy`` and heading ``yaw``, can push the robot up (a net force (0, 0, m·g))."""
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, -s], [s, c]])
    points = []
    for lower, upper in zip(robot.box_min[:, :2], robot.box_max[:, :2]):
        gx, gy = np.meshgrid(np.linspace(lower[0], upper[0], samples),
                             np.linspace(lower[1], upper[1], samples))
        points.append(np.stack([gx.ravel(), gy.ravel()], axis=1) @ rotation.T + base_xy)
    points = np.concatenate(points)
    from scipy.optimize import linprog  # here: only off level ground (see modes.py)

    edges = _pyramid_edges(terrain.frame(points[:, 0], points[:, 1]), robot.mu)
    # find weights w ≥ 0 with Σ w·edge = (0, 0, 1)
    result = linprog(np.zeros(len(edges)), A_eq=edges.T, b_eq=[0.0, 0.0, 1.0],
                     bounds=(0, None), method="highs")
    return result.status == 0


def unsupported_point(terrain, robot, start_xy, goal_xy, yaw: float = 0.0,
                      step: float = 0.05) -> np.ndarray | None:
    """The first point (x, y) of the straight way from start to goal where no stance, even
    with a lateral detour of up to ``DETOUR`` m, can carry the robot; None if there is none.

    Level ground and terrains without steep parts return None at once.
    """
    if terrain.is_level:
        return None
    start, goal = np.asarray(start_xy, dtype=float), np.asarray(goal_xy, dtype=float)
    length = float(np.linalg.norm(goal - start))
    direction = (goal - start) / length if length > 0 else np.array([np.cos(yaw), np.sin(yaw)])
    heading = float(np.arctan2(direction[1], direction[0])) if length > 0 else yaw
    lateral = np.array([-direction[1], direction[0]])
    offsets = np.concatenate([[0.0], np.ravel([[d, -d] for d in np.arange(0.1, DETOUR + 1e-9, 0.1)])])
    faces = terrain.faces()
    for distance in np.arange(0.0, length + 1e-9, step):
        point = start + distance * direction
        if not any(can_carry(faces, robot, point + offset * lateral, heading)
                   for offset in offsets):
            return point
    return None
