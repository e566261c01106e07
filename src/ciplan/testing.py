"""Hand-made plans with known properties, for tests and examples.

:func:`standing_plan` is a robot standing still on flat ground for the whole horizon: the
nominal state held constant, vertical foot forces that carry the weight with zero moment
about the CoM, all contact modes 1. It satisfies every physical check exactly (up to
rounding), so tests can break one property at a time and expect exactly that check to fail.
"""

from __future__ import annotations

import numpy as np

from ciplan.plan import Plan, plan_from_trajectories
from ciplan.robots import Robot, load_robot


def standing_forces(robot: Robot, state: np.ndarray) -> np.ndarray:
    """Vertical foot forces (4, 3), N, with Σ f = m·g·e_z and zero moment about the CoM.

    The three equations (total vertical force, moments about x and y) leave one degree of
    freedom for four feet; the solution closest to an equal split m·g/4 is returned
    (minimum-norm correction of the equal split, from a small linear least-squares solve).
    """
    from ciplan.model.srb import unpack_state

    parts = unpack_state(np.asarray(state, dtype=float))
    lever = parts["foot_position"] - parts["base_position"]  # (4, 3), r_i − c
    # (r − c) × (0, 0, F) = (lever_y F, −lever_x F, 0)
    a = np.vstack([np.ones(4), lever[:, 1], -lever[:, 0]])
    b = np.array([robot.weight, 0.0, 0.0])
    equal = np.full(4, robot.weight / 4)
    correction, *_ = np.linalg.lstsq(a, b - a @ equal, rcond=None)
    normal = equal + correction
    if np.any(normal <= 0):
        raise ValueError("the stance cannot carry the weight with positive vertical forces")
    forces = np.zeros((4, 3))
    forces[:, 2] = normal
    return forces


def standing_plan(robot: str | Robot = "anymal_c", horizon: float = 1.0, dt: float = 0.02,
                  position_xy=(0.0, 0.0), yaw: float = 0.0) -> Plan:
    """A plan of the robot standing still at its nominal stance for ``horizon`` seconds.

    ``dt`` (s) must divide ``horizon`` (s) into a whole number of intervals. The goal stored
    in the plan is the standing pose itself, with the default tolerances 0.05 m / 0.05 rad.
    """
    from ciplan.model.srb import SRBModel

    robot = load_robot(robot)
    n = int(round(horizon / dt))
    if n < 1 or abs(n * dt - horizon) > 1e-9 * max(1.0, horizon):
        raise ValueError(f"dt = {dt} s does not divide horizon = {horizon} s")
    model = SRBModel(robot)
    x0 = model.nominal_state(position_xy=position_xy, yaw=yaw)
    states = np.tile(x0, (n + 1, 1))
    forces = standing_forces(robot, x0)
    inputs = np.concatenate([np.tile(forces.reshape(12), (n, 1)), np.zeros((n, 12))], axis=1)
    goal = {"x": float(position_xy[0]), "y": float(position_xy[1]), "yaw": float(yaw),
            "horizon": float(horizon), "position_tolerance": 0.05, "yaw_tolerance": 0.05}
    return plan_from_trajectories(
        np.linspace(0.0, horizon, n + 1), states, inputs, np.ones((n, 4)),
        robot=robot.summary(), goal=goal, terrain={"name": "flat"},
        status="unverified", settings={"source": "ciplan.testing.standing_plan"},
    )
