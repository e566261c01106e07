"""Linear constraints on the contact modes z ∈ [0, 1] (the paper's eq. 33), each switchable.

With binary modes these are the classic minimum up/down-time constraints: a swing that starts
at step k (z(k−1) = 1, z(k) = 0) must last n_swing steps,

    z(k−1) − z(k) + z(k+j) ≤ 1,   j = 1 .. n_swing − 1,

and a stance that starts at k must last n_stance steps,

    z(k) − z(k−1) − z(k+j) ≤ 0,   j = 1 .. n_stance − 1.

Mid-swing clearance (beyond the paper, which notes that a contact-implicit formulation cannot
impose phase-dependent clearance): with a direct handle on the modes it is linear,

    φ(k+1) ≥ h_clear · (1 − z(k−1) − z(k) − z(k+1)),

which binds only where a foot is in swing on three consecutive steps, i.e. away from lift-off
and touch-down, and is slack (right side ≤ 0) everywhere else.

``closest_valid_schedule`` writes the same constraints as a small integer program, to turn the
discovered contact pattern into the nearest binary schedule that satisfies them (the start of
the refinement; see its docstring for why).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import coo_matrix

from ciplan.robots import FOOT_NAMES, Robot
from ciplan.settings import RefinementSettings
from ciplan.transcription.nlp import NLPBuilder


def steps_for(duration: float, dt: float) -> int:
    """Number of steps of length dt that cover at least ``duration`` (to within 1e-9)."""
    return max(1, math.ceil(duration / dt - 1e-9))


def add_mode_constraints(builder: NLPBuilder, Z: ca.MX, robot: Robot, dt: float,
                         settings: RefinementSettings) -> None:
    n_steps = Z.size2()
    if settings.stance_at_start:
        builder.set_bounds("Z", lb=1.0, cols=0)
    if settings.stance_at_end:
        builder.set_bounds("Z", lb=1.0, cols=n_steps - 1)
    if settings.min_feet_in_contact > 0:
        builder.constraint("min_feet_in_contact", ca.sum1(Z), lb=settings.min_feet_in_contact,
                           ub=np.inf, grid="step")
    if settings.min_phase_durations:
        n_swing = steps_for(robot.min_swing_duration, dt)
        n_stance = steps_for(robot.min_stance_duration, dt)
        for j in range(1, n_swing):
            if j + 1 >= n_steps:
                break
            expr = Z[:, 0:n_steps - 1 - j] - Z[:, 1:n_steps - j] + Z[:, 1 + j:n_steps]
            builder.constraint(f"min_swing[j={j}]", expr, lb=-np.inf, ub=1.0, grid="step",
                               labels=FOOT_NAMES)
        for j in range(1, n_stance):
            if j + 1 >= n_steps:
                break
            expr = Z[:, 1:n_steps - j] - Z[:, 0:n_steps - 1 - j] - Z[:, 1 + j:n_steps]
            builder.constraint(f"min_stance[j={j}]", expr, lb=-np.inf, ub=0.0, grid="step",
                               labels=FOOT_NAMES)


def closest_valid_schedule(stance_cost: np.ndarray, swing_cost: np.ndarray, robot: Robot,
                           dt: float, settings: RefinementSettings,
                           time_limit: float = 10.0) -> np.ndarray:
    """Binary modes (N, 4) that satisfy (33) at the least total cost (an integer program).

    ``stance_cost[k, i]`` is the price of putting foot i in stance on step k, ``swing_cost``
    the price of a swing there; the schedule minimises Σ z·stance_cost + (1 − z)·swing_cost
    under the same constraints as ``add_mode_constraints`` (stance at the ends, fewest feet
    down, shortest swing and stance). Solved by HiGHS through SciPy in well under a second for
    a few hundred binaries; all-stance is always feasible, so a solution always exists. If
    HiGHS stops at ``time_limit`` (s) its best schedule is returned.
    """
    n_steps = stance_cost.shape[0]
    index = np.arange(n_steps * 4).reshape(n_steps, 4)
    rows, cols, values, lower, upper = [], [], [], [], []

    def add(entries: list[tuple[int, float]], lo: float, hi: float) -> None:
        row = len(lower)
        for col, value in entries:
            rows.append(row), cols.append(col), values.append(value)
        lower.append(lo), upper.append(hi)

    if settings.min_feet_in_contact > 0:
        for k in range(n_steps):
            add([(index[k, i], 1.0) for i in range(4)], settings.min_feet_in_contact, 4)
    if settings.min_phase_durations:
        n_swing = steps_for(robot.min_swing_duration, dt)
        n_stance = steps_for(robot.min_stance_duration, dt)
        for i in range(4):
            for j in range(1, n_swing):        # z(m) − z(m+1) + z(m+1+j) ≤ 1
                for m in range(n_steps - 1 - j):
                    add([(index[m, i], 1.0), (index[m + 1, i], -1.0), (index[m + 1 + j, i], 1.0)],
                        -np.inf, 1.0)
            for j in range(1, n_stance):       # z(m+1) − z(m) − z(m+1+j) ≤ 0
                for m in range(n_steps - 1 - j):
                    add([(index[m + 1, i], 1.0), (index[m, i], -1.0), (index[m + 1 + j, i], -1.0)],
                        -np.inf, 0.0)
    lb, ub = np.zeros((n_steps, 4)), np.ones((n_steps, 4))
    if settings.stance_at_start:
        lb[0] = 1.0
    if settings.stance_at_end:
        lb[-1] = 1.0
    constraints = []
    if lower:
        matrix = coo_matrix((values, (rows, cols)), shape=(len(lower), 4 * n_steps)).tocsr()
        constraints.append(LinearConstraint(matrix, lower, upper))
    result = milp((np.asarray(stance_cost) - np.asarray(swing_cost)).ravel(),
                  constraints=constraints, integrality=np.ones(4 * n_steps),
                  bounds=Bounds(lb.ravel(), ub.ravel()), options={"time_limit": time_limit})
    if result.x is None:
        raise RuntimeError(f"mode schedule integer program failed: {result.message}")
    return np.round(result.x).reshape(n_steps, 4)


def add_swing_clearance(builder: NLPBuilder, Z: ca.MX, gaps_next: ca.MX, clearance: float) -> None:
    """φ(k+1) ≥ clearance·(1 − z(k−1) − z(k) − z(k+1)) for k = 1 .. N−2 (gaps_next = φ(k+1))."""
    n_steps = Z.size2()
    if clearance <= 0 or n_steps < 3:
        return
    swing_depth = 1 - Z[:, 0:n_steps - 2] - Z[:, 1:n_steps - 1] - Z[:, 2:n_steps]
    builder.constraint("swing_clearance", gaps_next[:, 1:n_steps - 1] - clearance * swing_depth,
                       lb=0.0, ub=np.inf, grid="step", labels=FOOT_NAMES)


def trot_schedule(n_steps: int, dt: float, robot: Robot, period: float | None = None) -> np.ndarray:
    """A fixed trot (LH-RF, then RH-LF) with all feet down for one stance time at both ends.

    Modes (n_steps, 4); swing time = the robot's shortest swing, period = two swings by default.
    """
    swing = steps_for(robot.min_swing_duration, dt)
    period_steps = steps_for(period, dt) if period else 2 * swing
    hold = steps_for(robot.min_stance_duration, dt)
    modes = np.ones((n_steps, 4))
    pairs = ((0, 3), (1, 2))
    k, pair = hold, 0
    while k + swing <= n_steps - hold:
        modes[k:k + swing, pairs[pair]] = 0.0
        k += period_steps // 2
        pair = 1 - pair
    return modes
