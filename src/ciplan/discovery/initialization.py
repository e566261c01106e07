"""Periodic, non-informative initial guess of stage MD (paper Sec. V-A4, Fig. 1).

Everything is the standing state plus small seeded Gaussian noise, except:

* the commanded quantities (base x, y and yaw when commanded) interpolate linearly from the
  start to the goal, and the feet keep their nominal stance under that moving base;
* the normal force and the foot height carry a periodic pattern: zero knot values and knot
  slopes alternating +s, −s, +s, ... so that each interval between knots bulges up or down
  by h·s/4 (s is set from the bulge height: settings init_force_bump, init_height_bump). The diagonal pairs LH-RF and RH-LF are shifted by one knot. The height pattern
  is in anti-phase with the force pattern (a foot rises while it is unloaded), as in a trot.
  Negative bulges are clipped by the bounds (f_N ≥ 0, φ ≥ 0), so the guess is a crude 2-beat
  trot with one-interval phases; it violates the contact physics, as the paper's does.

The same scheme serves every goal and robot; nothing in it depends on the task.
"""

from __future__ import annotations

import numpy as np

from ciplan.goal import Goal
from ciplan.model.srb import LAYOUT, SRBModel
from ciplan.settings import DiscoverySettings
from ciplan.task import reference_pose
from ciplan.terrain import Terrain
from ciplan.transcription.splines import HermiteSpline, Trajectory

DIAGONAL_PHASE = (0, 1, 1, 0)  # LH, RH, LF, RF: LH-RF in one phase, RH-LF shifted by one knot


def knot_count(horizon: float, settings: DiscoverySettings) -> int:
    """Number of MD intervals: the horizon over the target knot interval, rounded (≥ 2)."""
    return max(2, int(round(horizon / settings.knot_interval)))


def periodic_guess(model: SRBModel, x0: np.ndarray, goal: Goal, settings: DiscoverySettings,
                   seed: int, terrain: Terrain | None = None) -> Trajectory:
    """``periodic_initial_guess`` on the MD knots of the goal's horizon (every start uses it)."""
    knots = np.linspace(0.0, goal.horizon, knot_count(goal.horizon, settings) + 1)
    return periodic_initial_guess(model, x0, goal, knots, settings, seed, terrain)


def periodic_initial_guess(model: SRBModel, x0: np.ndarray, goal: Goal, knot_times: np.ndarray,
                           settings: DiscoverySettings, seed: int,
                           terrain: Terrain | None = None) -> Trajectory:
    """The initial trajectory (splines on the MD knots).

    On terrain the pattern is lifted onto it, and nothing else: feet stand on the terrain
    under their nominal stance along the straight base line and the base follows the
    reference height above them (``reference_pose``); the same scheme serves every task.
    """
    rng = np.random.default_rng(seed)
    n_knots = len(knot_times)
    ref = reference_pose(model, x0, goal, knot_times, terrain)
    X = np.tile(x0, (n_knots, 1))
    X_slopes = np.zeros_like(X)
    X[:, 0:2] = ref["xy"]
    X[:, 2] = ref["base_z"]
    X[:, 3] = ref["yaw"]
    X[:, 4:6] = ref["pitch_roll"]
    X[:, 6:8] = ref["velocity_xy"]
    X[:, 11] = ref["yaw_rate"]  # ω_z = yaw rate at zero roll and pitch
    X_slopes[:, 0:2] = ref["velocity_xy"]
    X_slopes[:, 3] = ref["yaw_rate"]
    U = np.zeros((n_knots, LAYOUT.nu))
    U_slopes = np.zeros_like(U)
    weight = model.robot.weight
    knot_sign = np.where(np.arange(n_knots) % 2 == 0, 1.0, -1.0)
    h = knot_times[1] - knot_times[0]
    height_slope = 4.0 * settings.init_height_bump / h  # bulge of h·s/4 between two knots
    force_slope = 4.0 * settings.init_force_bump * weight / h
    for i in range(4):
        position = LAYOUT.foot(i, LAYOUT.foot_position)
        velocity = LAYOUT.foot(i, LAYOUT.foot_velocity)
        force = LAYOUT.foot(i, LAYOUT.foot_force)
        sign = knot_sign * (1.0 if DIAGONAL_PHASE[i] == 0 else -1.0)
        X[:, position.start:position.start + 2] = ref["feet_xy"][:, i]
        X[:, position.start + 2] = ref["feet_z"][:, i]
        X[:, velocity.start:velocity.start + 2] = ref["velocity_xy"]
        X_slopes[:, position.start:position.start + 2] = ref["velocity_xy"]
        # foot height: slope of the height spline is the vertical foot velocity (a state)
        X[:, velocity.start + 2] = -height_slope * sign
        X_slopes[:, position.start + 2] = -height_slope * sign
        U_slopes[:, force.start + 2] = force_slope * sign
    X += settings.noise_std * rng.standard_normal(X.shape)
    X[0] = x0
    U += settings.noise_std * rng.standard_normal(U.shape)
    return Trajectory(HermiteSpline(knot_times, X, X_slopes), HermiteSpline(knot_times, U, U_slopes))


def initial_contact_pattern(model: SRBModel, x0: np.ndarray, goal: Goal, settings: DiscoverySettings,
                            seed: int, times: np.ndarray, threshold: float) -> np.ndarray:
    """Contact states (len(times), 4) of the initial guess: normal force > threshold·m·g.

    Used to measure how far the discovered gait moved away from the initialization (the
    paper reports 27.5 % of foot-time samples differing).
    """
    knot_times = np.linspace(0.0, goal.horizon, knot_count(goal.horizon, settings) + 1)
    guess = periodic_initial_guess(model, x0, goal, knot_times, settings, seed)
    forces = guess.input(times)[:, LAYOUT.foot_force].reshape(len(times), 4, 3)[..., 2]
    return forces > threshold * model.robot.weight
