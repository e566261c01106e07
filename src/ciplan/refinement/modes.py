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

``mode_constraints`` writes them once, as named sparse rows lower ≤ A·z ≤ upper on the modes
flattened step by step (z[k, i] at 4k + i) and lower bounds on z (stance at the ends); the
NLP (``add_mode_constraints``) and the integer program (``closest_valid_schedule``, which
turns the discovered contact pattern into the nearest binary schedule that satisfies them,
the start of the refinement) both use these rows. The verifier checks (33) with its own code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.sparse import coo_matrix, csr_matrix

from ciplan.robots import FOOT_NAMES, Robot
from ciplan.settings import RefinementSettings
from ciplan.transcription.nlp import NLPBuilder


def steps_for(duration: float, dt: float) -> int:
    """Number of steps of length dt that cover at least ``duration`` (to within 1e-9)."""
    return max(1, math.ceil(duration / dt - 1e-9))


@dataclass(frozen=True)
class ModeConstraints:
    """Eq. (33) for N steps: rows lower ≤ A·z ≤ upper and bounds z ≥ z_lower (N, 4).

    ``z`` is the modes (N, 4) flattened step by step, z[k, i] at 4k + i (CasADi's ``vec`` of
    the NLP's Z (4, N)); ``names`` says what each row is, e.g. ``min_swing[LF, k=3, j=2]``
    (k: the step the swing starts at). Row order: fewest feet per step, then per foot the
    swing and the stance rows by j and step (the integer program breaks ties between
    schedules of equal cost by row order; this is the order its schedules were measured with).
    """

    matrix: csr_matrix
    lower: np.ndarray
    upper: np.ndarray
    names: tuple[str, ...]
    z_lower: np.ndarray


def mode_constraints(n_steps: int, robot: Robot, dt: float,
                     settings: RefinementSettings) -> ModeConstraints:
    """The constraints (33) switched on by ``settings`` for ``n_steps`` steps of ``dt`` s."""
    index = np.arange(n_steps * 4).reshape(n_steps, 4)
    rows, cols, values, lower, upper, names = [], [], [], [], [], []

    def add(entries: list[tuple[int, float]], lo: float, hi: float, name: str) -> None:
        for col, value in entries:
            rows.append(len(lower)), cols.append(col), values.append(value)
        lower.append(lo), upper.append(hi), names.append(name)

    if settings.min_feet_in_contact > 0:
        for k in range(n_steps):
            add([(index[k, i], 1.0) for i in range(4)], settings.min_feet_in_contact, np.inf,
                f"min_feet_in_contact[k={k}]")
    if settings.min_phase_durations:
        for i, foot in enumerate(FOOT_NAMES):
            for kind, duration, sign, bound in (("swing", robot.min_swing_duration, 1.0, 1.0),
                                                ("stance", robot.min_stance_duration, -1.0, 0.0)):
                # swing:  z(m) − z(m+1) + z(m+1+j) ≤ 1;  stance: z(m+1) − z(m) − z(m+1+j) ≤ 0
                for j in range(1, steps_for(duration, dt)):
                    for m in range(n_steps - 1 - j):
                        add([(index[m, i], sign), (index[m + 1, i], -sign),
                             (index[m + 1 + j, i], sign)], -np.inf, bound,
                            f"min_{kind}[{foot}, k={m + 1}, j={j}]")
    z_lower = np.zeros((n_steps, 4))
    if settings.stance_at_start:
        z_lower[0] = 1.0
    if settings.stance_at_end:
        z_lower[-1] = 1.0
    matrix = coo_matrix((values, (rows, cols)), shape=(len(lower), 4 * n_steps)).tocsr()
    return ModeConstraints(matrix, np.array(lower), np.array(upper), tuple(names), z_lower)


def add_mode_constraints(builder: NLPBuilder, Z: ca.MX, constraints: ModeConstraints) -> None:
    """The rows of (33) on the NLP's modes Z (4, N), and the stance at the ends as bounds."""
    builder.set_bounds("Z", lb=constraints.z_lower.T)
    if constraints.names:
        rows = ca.DM(constraints.matrix.tocsc()) @ ca.vec(Z)
        builder.constraint("mode_constraints", rows, lb=constraints.lower[:, None],
                           ub=constraints.upper[:, None], grid="row", labels=constraints.names)


def closest_valid_schedule(stance_cost: np.ndarray, swing_cost: np.ndarray,
                           constraints: ModeConstraints, time_limit: float = 10.0) -> np.ndarray:
    """Binary modes (N, 4) that satisfy (33) at the least total cost (an integer program).

    ``stance_cost[k, i]`` is the price of putting foot i in stance on step k, ``swing_cost``
    the price of a swing there; the schedule minimises Σ z·stance_cost + (1 − z)·swing_cost
    under ``constraints`` (those of the NLP). Solved by HiGHS through SciPy in well under a
    second for a few hundred binaries; all-stance is always feasible, so a solution always
    exists. If HiGHS stops at ``time_limit`` (s) its best schedule is returned.
    """
    # imported here: scipy.optimize is a quarter of `import ciplan` (0.24 s), and a fixed
    # gait on level ground never needs it
    from scipy.optimize import Bounds, LinearConstraint, milp

    n_steps = stance_cost.shape[0]
    # An unbounded row's upper end becomes the most the row can reach on binaries (no
    # schedule is cut off): HiGHS breaks ties between schedules of equal cost differently
    # with an infinite bound, and this keeps the schedules that the benchmarks measured.
    reach = np.asarray(constraints.matrix.maximum(0).sum(axis=1)).ravel()
    upper = np.where(np.isinf(constraints.upper), reach, constraints.upper)
    linear = ([LinearConstraint(constraints.matrix, constraints.lower, upper)]
              if constraints.names else [])
    result = milp((np.asarray(stance_cost) - np.asarray(swing_cost)).ravel(),
                  constraints=linear, integrality=np.ones(4 * n_steps),
                  bounds=Bounds(constraints.z_lower.ravel(), np.ones(4 * n_steps)),
                  options={"time_limit": time_limit})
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
