"""Can the feet keep up with the goal? A necessary condition on the feet's travel, before any solve.

Every plan of this planner is a solution of MR's transcription (``ciplan.refinement``), and
there a foot moves only in swing: forward Euler p(k+1) = p(k) + dt·v(k), and a foot standing
on step k − 1 has no tangential velocity at step k (eq. 29), so p moves from step k to k + 1
only if the foot swung on step k − 1, by at most v·dt along each world axis x and y (v the
robot's ``max_foot_velocity``) and v_z·dt vertically. All four feet stand on the first step
(``stance_at_start``) and at least ``min_feet_in_contact`` stand on every step, so the four
feet together have at most (4 − min_feet)·(N − 1 − [stance_at_start]) moving steps
(``moving_steps``). Off level ground a foot standing on step k − 1 may still leave along the
terrain's normal on step k, its first swing step (the normal has a horizontal part there):
each swing may then move once more, and there are at most (moving steps)/(shortest swing) + 4
swings. A foot standing on two consecutive steps is taken to stay where it is: exact on every
planar piece of a terrain (a hop along the normal from one face to another across a concave
crease, which the transcription would allow, is not counted).

Each foot starts where the robot stands at the origin (``SRBModel.standing_pose``) and ends
on the terrain inside its kinematic box around the final base, whose x, y lie in the goal's
square and whose yaw in its tolerance (or anywhere, free). For one final attitude the least
travel is a linear program (``_TravelLP``): the feet's travels d_i ≥ |Δx_i|, |Δy_i|,
(v/v_z)·|Δz_i|, minimised in sum (or, given each foot's capacity, in the largest share);
the final feet stand between the lowest and highest terrain over the region they can reach.

**Between attitudes.** The LP of one attitude is not a bound for the attitudes around it.
Over a cell of attitudes (yaw, pitch, roll) ± h the relaxation used is exact: for any
attitude a of the cell, R(a)·b = R(a₀)·b + w with |w_x|, |w_y| ≤ (h_ψ + h_θ + h_φ)·‖b‖ and
|w_z| ≤ (h_θ + h_φ)·‖b‖ (a₀ the cell's centre: each ∂(R b)/∂angle is the cross product of a
unit axis with R b, of norm ‖b‖ at most, and yaw turns about the vertical), so the LP with the
foot points widened by w is a lower bound over the whole cell. A branch and bound over cells
(split where the widening is largest) gives a lower bound of the least travel over all
attitudes and an attitude whose exact LP is within ``gap`` of it. The tilt is searched
within ``MAX_BASE_TILT`` (0.8 rad), MR's own bound off level ground; on level ground MR
bounds no tilt, and the search covers every upright attitude (|pitch|, |roll| ≤ π/2: the
kinematic boxes keep ANYmal C's four feet on level ground up to a roll of 0.81 rad, past
MR's bound elsewhere); a final stance upside down, the base below the ground with the feet
above it, is not counted.

A millimetre of slack (``SLACK``) on the boxes and the goal's square keeps solver rounding
from refusing a plan on the edge of either (the verifier allows 1e-6).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ciplan.contact import MAX_BASE_TILT
from ciplan.goal import Goal
from ciplan.model.rotations import rotation_matrix
from ciplan.robots import Robot
from ciplan.settings import RefinementSettings
from ciplan.terrain import Terrain

SLACK = 1e-3
"""Slack on the kinematic boxes and the goal's square, m."""

HEIGHT_RESOLUTION = 0.01
"""Sampling of the terrain under the final feet, m (the edge ramps are 3 cm wide)."""

MAX_LPS = 800
"""Budget of linear programs of one bound (about 1.6 ms each); past it the bound keeps the
lower value it has proven, which is still a lower bound."""


@dataclass(frozen=True)
class TravelBound:
    """The least travel of the feet over every final attitude, m of per-axis travel (or the
    least largest share of each foot's capacity): proven ``lower``, and ``upper`` the exact
    value at ``attitude`` (yaw, pitch, roll), with that attitude's travels (4,) m."""

    lower: float
    upper: float
    attitude: tuple[float, float, float] | None
    travels: np.ndarray | None
    linear_programs: int


def moving_steps(n_steps: int, settings: RefinementSettings, level: bool,
                 shortest_swing_steps: int) -> float:
    """The most moving steps the four feet have together on MR's grid of ``n_steps`` (see the
    module's docstring); off level ground with the lift-offs along the normal."""
    swing_steps = max(0, 4 - settings.min_feet_in_contact) * max(
        0, n_steps - 1 - int(settings.stance_at_start))
    if level or swing_steps == 0:
        return float(swing_steps)
    runs = swing_steps // (shortest_swing_steps if settings.min_phase_durations else 1) + 4
    return float(swing_steps + runs)


def moving_steps_of(modes: np.ndarray, level: bool) -> np.ndarray:
    """Each foot's moving steps (4,) under a fixed schedule (N, 4), 1 = stance: the steps k ≥ 1
    after a swing step, and off level ground each swing's lift-off (its first step, k ≥ 1)."""
    swing = np.asarray(modes) < 0.5
    counts = swing[:-1].sum(axis=0).astype(float)
    if not level:
        counts += (swing[1:] & ~swing[:-1]).sum(axis=0)
    return counts


def start_feet(robot: Robot, terrain: Terrain) -> np.ndarray:
    """(4, 3) feet of the robot standing at the origin facing +x on the terrain, m."""
    from ciplan.model.srb import SRBModel  # here: building the model's functions takes time

    return SRBModel(robot).standing_pose(terrain=terrain)[2]


class _TerrainUnderFeet:
    """Lowest and highest terrain (m) over rectangles where a final foot can stand.

    The terrain is sampled every ``HEIGHT_RESOLUTION`` over the goal's square widened by the
    farthest a foot reaches from the CoM, each sample widened by the largest change between
    neighbouring samples (what the spacing can hide), and kept as the least and the most of
    each tile of ``TILE`` samples, so that a rectangle's range is a few array look-ups."""

    TILE = 5

    def __init__(self, robot: Robot, goal: Goal, terrain: Terrain):
        self.level = terrain.level_height if terrain.is_level else None
        if self.level is not None:
            return
        reach = goal.position_tolerance + SLACK + robot.foot_reach
        step = HEIGHT_RESOLUTION * self.TILE
        count = math.ceil(2 * reach / step)
        self.origin = np.array([goal.x - reach, goal.y - reach])
        xs = self.origin[0] + HEIGHT_RESOLUTION * np.arange(count * self.TILE + 1)
        ys = self.origin[1] + HEIGHT_RESOLUTION * np.arange(count * self.TILE + 1)
        heights = np.asarray(terrain.height(*np.meshgrid(xs, ys)), dtype=float)  # rows: y
        hidden = max(np.abs(np.diff(heights, axis=0)).max(), np.abs(np.diff(heights, axis=1)).max())
        tiles_low = np.full((count, count), np.inf)
        tiles_high = np.full((count, count), -np.inf)
        for j in range(count):  # tile j along y, i along x (edges shared with neighbours)
            rows = heights[j * self.TILE:(j + 1) * self.TILE + 1]
            for i in range(count):
                block = rows[:, i * self.TILE:(i + 1) * self.TILE + 1]
                tiles_low[j, i], tiles_high[j, i] = block.min(), block.max()
        self.low, self.high, self.hidden, self.step = tiles_low - hidden, tiles_high + hidden, hidden, step

    def range(self, lower: np.ndarray, upper: np.ndarray) -> tuple[float, float]:
        """(lowest, highest) terrain over the rectangle [lower, upper] (x, y), m."""
        if self.level is not None:
            return self.level, self.level
        count = self.low.shape[0]
        first = np.clip(np.floor((lower - self.origin) / self.step).astype(int), 0, count - 1)
        last = np.clip(np.floor((upper - self.origin) / self.step).astype(int), 0, count - 1)
        low = self.low[first[1]:last[1] + 1, first[0]:last[0] + 1]
        high = self.high[first[1]:last[1] + 1, first[0]:last[0] + 1]
        return float(low.min()), float(high.max())


def _skew(axis: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])


class _TravelLP:
    """The least-travel LP of one attitude cell (centre a₀, half-widths h). Variables: base c
    (3), the feet in the base frame b_i (12), the attitude's offset δ from a₀ (3), the feet's
    widening w_i (12), travels d_i (4), the largest share t (1).

    Over the cell, R(a)·b = R₀b + Σ_k G_k b̄ δ_k + w with b̄ the box's centre and G_k = ∂R/∂a_k
    at a₀ (exact to first order, δ shared by the four feet), and |w| ≤ (Σh)·‖b − b̄‖max +
    (Σh)²·‖b̄‖ per axis (the mean value theorem on R(a)(b − b̄), each ∂(R v)/∂a_k being a unit
    axis crossed with R v, and Taylor's remainder on R(a) b̄, each second derivative of norm
    2‖b̄‖ at most); yaw does not move the vertical, so the first term of w_z has h_θ + h_φ."""

    N_VARIABLES = 35
    N_ROWS = 4 * 8

    def __init__(self, robot: Robot, goal: Goal, terrain: Terrain, feet: np.ndarray,
                 capacity: np.ndarray | None = None):
        self.start = np.asarray(feet, dtype=float)
        self.capacity = capacity
        self.terrain = _TerrainUnderFeet(robot, goal, terrain)
        self.vertical_ratio = robot.max_foot_velocity / robot.max_foot_vertical_velocity
        box_min, box_max = robot.box_min - SLACK, robot.box_max + SLACK
        self.box_min, self.box_max = box_min, box_max
        self.box_centre = (box_min + box_max) / 2
        self.box_radius = np.linalg.norm((box_max - box_min) / 2, axis=1)  # (4,)
        self.centre_norm = np.linalg.norm(self.box_centre, axis=1)
        tolerance = goal.position_tolerance + SLACK
        self.goal_lower = np.array([goal.x - tolerance, goal.y - tolerance])
        self.goal_upper = np.array([goal.x + tolerance, goal.y + tolerance])
        self.lower = np.full(self.N_VARIABLES, -np.inf)
        self.upper = np.full(self.N_VARIABLES, np.inf)
        self.lower[:2], self.upper[:2] = self.goal_lower, self.goal_upper
        self.lower[3:15], self.upper[3:15] = box_min.ravel(), box_max.ravel()
        self.lower[30:35] = 0.0
        self.cost = np.zeros(self.N_VARIABLES)
        if capacity is None:
            self.cost[30:34] = 1.0
        else:
            self.cost[34] = 1.0
        self.solver = ca.conic("foot_travel", "highs",
                               {"a": ca.Sparsity.dense(self.N_ROWS, self.N_VARIABLES),
                                "h": ca.Sparsity(self.N_VARIABLES, self.N_VARIABLES)},
                               {"highs": {"output_flag": False}, "error_on_fail": False})
        self.count = 0

    def solve(self, attitude: np.ndarray, half_widths: np.ndarray):
        """(least value over the cell's relaxation, travels (4,) m, the attitude's offset δ
        (3,) rad of the relaxed optimum); (inf, None, None) if infeasible."""
        rotation = np.asarray(rotation_matrix(attitude))
        yaw = attitude[0]
        derivatives = (_skew(np.array([0.0, 0.0, 1.0])) @ rotation,
                       _skew(np.array([-math.sin(yaw), math.cos(yaw), 0.0])) @ rotation,
                       rotation @ _skew(np.array([1.0, 0.0, 0.0])))
        total = float(half_widths.sum())
        remainder = total**2 * self.centre_norm
        widen_xy = total * self.box_radius + remainder
        widen_z = (half_widths[1] + half_widths[2]) * self.box_radius + remainder
        lower, upper = self.lower.copy(), self.upper.copy()
        lower[15:18], upper[15:18] = -half_widths, half_widths
        a = np.zeros((self.N_ROWS, self.N_VARIABLES))
        row_lower, row_upper = np.full(self.N_ROWS, -np.inf), np.zeros(self.N_ROWS)
        for i in range(4):
            b, w, d = slice(3 + 3 * i, 6 + 3 * i), 18 + 3 * i, 30 + i
            lower[w:w + 3] = [-widen_xy[i], -widen_xy[i], -widen_z[i]]
            upper[w:w + 3] = [widen_xy[i], widen_xy[i], widen_z[i]]
            first_order = np.column_stack([g @ self.box_centre[i] for g in derivatives])  # (3, 3)
            # where the foot can be: the goal's square, the turned box and the cell's offsets
            spread = (np.abs(rotation) @ ((self.box_max[i] - self.box_min[i]) / 2)
                      + np.abs(first_order) @ half_widths + np.array([widen_xy[i]] * 2 + [0.0]))
            middle = rotation @ self.box_centre[i]
            heights = self.terrain.range(self.goal_lower + middle[:2] - spread[:2],
                                         self.goal_upper + middle[:2] + spread[:2])
            rows = 8 * i
            # the final foot on the terrain: h_lo ≤ c_z + (R b)_z ≤ h_hi
            a[rows, 2], a[rows, b], a[rows, 15:18], a[rows, w + 2] = (
                1.0, rotation[2], first_order[2], 1.0)
            row_lower[rows], row_upper[rows] = heights
            for axis, scale in ((0, 1.0), (1, 1.0), (2, self.vertical_ratio)):
                for sign_index, sign in enumerate((1.0, -1.0)):  # ±scale·(p − start) ≤ d_i
                    r, k = rows + 1 + 2 * axis + sign_index, sign * scale
                    a[r, axis], a[r, b], a[r, 15:18], a[r, w + axis] = (
                        k, k * rotation[axis], k * first_order[axis], k)
                    a[r, d] = -1.0
                    row_upper[r] = k * self.start[i, axis]
            if self.capacity is not None:  # d_i ≤ capacity_i · t
                a[rows + 7, d], a[rows + 7, 34] = 1.0, -self.capacity[i]
        solution = self.solver(g=self.cost, a=a, lba=row_lower, uba=row_upper, lbx=lower,
                               ubx=upper)
        self.count += 1
        if not self.solver.stats()["success"]:
            return math.inf, None, None
        x = np.asarray(solution["x"]).ravel()
        return float(solution["cost"]), x[30:34], x[15:18]


def least_travel(robot: Robot, goal: Goal, terrain: Terrain, feet: np.ndarray | None = None,
                 capacity: np.ndarray | None = None, decide_at: float | None = None,
                 gap: float = 0.01, max_lps: int = MAX_LPS) -> TravelBound:
    """The least travel of the feet to ``goal`` from ``feet`` (4, 3) (default: standing at the
    origin), or with ``capacity`` (4,) m the least largest share of it, by branch and bound
    over attitude cells (module docstring) to a relative ``gap``.

    With ``decide_at`` it answers only whether the least value exceeds it: it stops at the
    first attitude whose exact value is at most ``decide_at`` (``upper`` ≤ it), and drops the
    cells whose bound is above it (``lower`` is then the least of their bounds)."""
    feet = start_feet(robot, terrain) if feet is None else feet
    problem = _TravelLP(robot, goal, terrain, feet, capacity)
    if goal.yaw_commanded:
        yaws = [(goal.yaw, goal.yaw_tolerance + SLACK)]
    else:
        yaws = [(-math.pi + (j + 0.5) * math.pi / 8, math.pi / 16) for j in range(16)]
    # MR's tilt bound off level ground; on level ground none, so every upright attitude
    tilt, cells = (MAX_BASE_TILT, 4) if not terrain.is_level else (math.pi / 2, 8)
    tilts = [(tilt * (2 * j + 1 - cells) / cells, tilt / cells) for j in range(cells)]
    threshold = math.inf if decide_at is None else decide_at
    dropped = math.inf  # the least bound of the cells dropped above ``decide_at``
    best = (math.inf, None, None)

    def try_exact(centre: np.ndarray) -> bool:
        """Evaluate one attitude; True when it decides (at most ``decide_at``)."""
        nonlocal best
        value, travels, _ = problem.solve(centre, np.zeros(3))
        if value < best[0]:
            best = (value, tuple(float(a) for a in centre), travels)
        return decide_at is not None and value <= decide_at

    heap: list = []

    def push(value: float, centre: np.ndarray, half: np.ndarray, offset) -> None:
        nonlocal dropped
        if value > threshold:
            dropped = min(dropped, value)
        elif value < best[0] * (1 - gap):
            heapq.heappush(heap, (value, problem.count, centre, half, offset))

    decided = try_exact(np.array([yaws[0][0] if goal.yaw_commanded else 0.0, 0.0, 0.0]))
    if not decided:
        for yaw, h_yaw in yaws:
            for pitch, h_pitch in tilts:
                for roll, h_roll in tilts:
                    centre, half = np.array([yaw, pitch, roll]), np.array([h_yaw, h_pitch, h_roll])
                    value, _, offset = problem.solve(centre, half)
                    push(value, centre, half, offset)
    while heap and not decided and problem.count < max_lps:
        value, _, centre, half, offset = heapq.heappop(heap)
        if value >= best[0] * (1 - gap):
            heap.clear()  # every open cell is within the gap of the best attitude
            break
        # the attitude the relaxation chose is the likeliest to beat the incumbent
        if try_exact(centre + offset):
            decided = True
            break
        axis = int(np.argmax(half * np.array([1.0, 1.2, 1.2])))  # prefer the tilt at ties
        for side in (-1.0, 1.0):
            child_half = half.copy()
            child_half[axis] /= 2
            child_centre = centre.copy()
            child_centre[axis] += side * child_half[axis]
            child, _, child_offset = problem.solve(child_centre, child_half)
            push(max(child, value), child_centre, child_half, child_offset)
    open_bound = heap[0][0] if heap else math.inf
    lower = min(open_bound, dropped, best[0])
    return TravelBound(lower=lower, upper=best[0], attitude=best[1], travels=best[2],
                       linear_programs=problem.count)


def travel_capacity(robot: Robot, horizon: float, settings: RefinementSettings,
                    level: bool) -> float:
    """The most the four feet can travel together in ``horizon`` s on MR's grid, m per axis
    (``moving_steps`` of v·dt each)."""
    from ciplan.refinement.modes import steps_for
    from ciplan.refinement.problem import step_count

    n_steps = step_count(horizon, settings)
    dt = horizon / n_steps
    steps = moving_steps(n_steps, settings, level, steps_for(robot.min_swing_duration, dt))
    return steps * robot.max_foot_velocity * dt


MESSAGE_LPS = 300
"""Budget of the search that tightens a refused task's least travel for its message."""

HORIZON_STEP = 0.01
"""Resolution of the horizon a refused task is told it needs, s."""

LONGEST_HORIZON = 30.0
"""The longest horizon a goal may have (``ciplan.goal.Goal``), s."""


def horizon_needed(robot: Robot, travel: float, settings: RefinementSettings, level: bool,
                   shortest: float) -> float | None:
    """The shortest horizon from ``shortest`` s on (in steps of ``HORIZON_STEP``) whose
    capacity covers ``travel`` m; None if none up to ``LONGEST_HORIZON`` does."""
    for horizon in np.arange(shortest, LONGEST_HORIZON + 1e-9, HORIZON_STEP):
        if travel_capacity(robot, float(horizon), settings, level) >= travel:
            return float(horizon)
    return None


def check_feet_keep_up(robot: Robot, goal: Goal, terrain: Terrain,
                       settings: RefinementSettings) -> None:
    """Raise ``UnreachableGoalError`` when the feet cannot travel to ``goal`` in its horizon
    (a proven bound: ``least_travel`` above the capacity), with the horizon it needs."""
    from ciplan.errors import UnreachableGoalError

    capacity = travel_capacity(robot, goal.horizon, settings, terrain.is_level)
    bound = least_travel(robot, goal, terrain, decide_at=capacity)
    if bound.lower <= capacity:
        return
    where = f"goal ({goal.x:g}, {goal.y:g}{'' if goal.yaw is None else f', yaw {goal.yaw:g}'})"
    if not math.isfinite(bound.lower):
        raise UnreachableGoalError(
            f"{where}: no pose of {robot.name} stands there with its feet on the terrain inside "
            "their kinematic boxes; move the goal")
    # the decision proved only "above the capacity"; a second, bounded search tightens the
    # least travel so that the horizon named is nearer the one that suffices
    travel = max(bound.lower, least_travel(robot, goal, terrain, max_lps=MESSAGE_LPS).lower)
    needed = horizon_needed(robot, travel, settings, terrain.is_level, goal.horizon)
    advice = ("no horizon up to 30 s is enough: move the goal nearer or lower "
              "refinement.min_feet_in_contact" if needed is None
              else f"lengthen the horizon to at least {needed:.2f} s")
    raise UnreachableGoalError(
        f"{where} in {goal.horizon:g} s: the feet must travel at least {travel:.2f} m, "
        f"but moving only in swing at {robot.max_foot_velocity:g} m/s per axis with "
        f"at least {settings.min_feet_in_contact} of them down they can cover {capacity:.2f} m; {advice}")
