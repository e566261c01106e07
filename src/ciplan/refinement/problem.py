"""Stage MR: motion refinement as a relaxed mixed-integer NLP, eqs. (21)-(34).

Direct transcription with forward Euler (24): inputs piecewise constant, states piecewise
linear, step ``dt`` (default 0.04 s, half the discovery knot interval: fine enough for the
shortest swing of 0.2 s to span 5 steps, coarse enough to keep the NLP small).

Contact modes z_i(k) ∈ [0, 1] (30) gate the time-stepping complementarity with big-M bounds:

    0 ≤ f_N(k) ≤ M_f z(k)                    (27)   M_f = the robot's normal-force limit
    0 ≤ φ(k+1) ≤ M_φ (1 − z(k))              (28)   M_φ = highest foot the kinematic box allows
    ‖v_T(k+1)‖∞ ≤ M_v (1 − z(k))             (29)   M_v = the horizontal foot velocity limit
    z(k) (1 − z(k)) ≤ ε                      (31)

Every big-M equals a bound that the variable has anyway, so none cuts off a feasible plan.
The conditions are the registry's (``ciplan.conditions``): the limits hard (``LIMITS``,
``add_limits``), the contact conditions gated by the modes (``GATED``, ``add_gated``).
ε is driven down by continuation (each solve warm-started from the last); then the now
nearly binary modes are rounded and fixed, and the smooth problem that remains is solved
again, so that the returned plan is exactly complementary.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ciplan.conditions import (
    Condition,
    add_gated,
    add_hard,
    add_limits,
    conditions,
    residual_on,
)
from ciplan.contact import ContactConditions
from ciplan.costs import regularization, terminal
from ciplan.errors import InputError
from ciplan.goal import Goal
from ciplan.model.legs import Legs, legs_of
from ciplan.model.srb import INPUT_LABELS, LAYOUT, STATE_LABELS, SRBModel
from ciplan.refinement.footholds import foothold_bounds
from ciplan.refinement.modes import (
    add_mode_constraints,
    add_swing_clearance,
    closest_valid_schedule,
    mode_constraints,
    steps_for,
)
from ciplan.refinement.swing_paths import add_edge_cuts, cut_parameters, edge_dips
from ciplan.robots import FOOT_NAMES
from ciplan.settings import (
    CostSettings,
    RefinementSettings,
    SolverSettings,
    joint_torques_bounded_on,
)
from ciplan.solver import intermediate_options, ipopt_options, warm_start_options
from ciplan.task import TaskParameters
from ciplan.terrain import Terrain
from ciplan.transcription.forward_euler import ForwardEuler
from ciplan.transcription.nlp import NLPBuilder, SolveMonitor, SolveStats
from ciplan.transcription.splines import Trajectory

BINARY_TOLERANCE = 1e-3
"""How far from 0 or 1 a relaxed mode may end for the plan to count as having binary modes."""


def step_count(horizon: float, settings: RefinementSettings) -> int:
    """Number of MR steps: the horizon over the target step, rounded (≥ 2)."""
    return max(2, int(round(horizon / settings.dt)))


@dataclass
class RefinementResult:
    times: np.ndarray
    states: np.ndarray  # (N+1, 36)
    inputs: np.ndarray  # (N, 24)
    modes: np.ndarray  # (N, 4)
    stages: list[SolveStats] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return bool(self.stages) and self.stages[-1].success


SWING_PATH_SAMPLES = tuple(j / 8 for j in range(1, 8))
"""Where between two grid points (fractions of a step) a foot's straight path must clear
non-level terrain, so that a swing does not cut through a step edge between samples.
Between two samples a straight path can still dip below a convex edge, by at most (slope
change)·(spacing)/4: measured with samples in quarters, a trot up a 0.1 m step passed 3.5 mm
through the edge, which the verifier rejected; eighths halve the bound. A clearance margin on
the samples of pure swing steps (1 cm) removed the dip in theory but made MR infeasible on the
same step, from the trot and from the periodic guess, so it is not used; the dips the
samples leave are cut exactly after the fixed-mode solve (``swing_paths``)."""

LIMITS = ("foot_velocity_limit", "base_tilt", "no_penetration", "normal_force_limit",
          "friction_pyramid")
"""The conditions every forward-Euler problem imposes hard (those the terrain calls for)."""

GATED = ("normal_force_limit", "no_penetration", "slip")
"""The contact conditions MR gates by the modes, in the order of eqs. (27)-(29)."""


def add_dynamics_and_limits(builder: NLPBuilder, registry: dict[str, Condition],
                            euler: ForwardEuler, gated: bool) -> None:
    """Forward Euler (24), the ``LIMITS`` (16)-(18) and friction (26), ``gated`` (MR: beside
    the gated rows, see ``add_limits``) or not (a baseline without modes).

    Where the gap is no variable bound (off level ground), no penetration also holds on the
    foot's straight path between steps (``SWING_PATH_SAMPLES``); on level ground a straight
    path between two points above the ground stays above it. Shared by MR and the baselines
    built on its transcription.
    """
    euler.add_dynamics()
    for name in LIMITS:
        condition = registry.get(name)
        if condition is None:
            continue
        add_limits(builder, condition, euler.samples(condition.grid), gated)
        if name == "no_penetration" and condition.variable_rows is None:
            for fraction in SWING_PATH_SAMPLES:
                add_hard(builder, condition, euler.between_steps(fraction),
                         name=f"path_above_terrain[s={fraction:g}]")


POSTURE_CONDITIONS = ("legs_reach_feet", "joint_torque_limit")
"""The conditions on the leg joint angles MR has where it bounds the joint torques."""

SHANK_CONDITION = "shanks_clear_terrain"
"""Where MR has the legs' posture (where it bounds the joint torques, by the same rule: on
level ground, by default, neither) it keeps their shanks off the terrain too: in a fixed-mode
problem of its own, solved only when a solution leaves a shank too near the terrain
(``_clear_shanks``). Measured with the rows in every solve (the moderate suite, 2026-12-17):
no plan's shank came within 6.8 cm of the 1 cm bound (nor, by 1 cm, any plan of the code
before the condition), but the IPOPT paths changed, and the 0.2 m step's fallback from the
periodic guess and the 0.1 m platform's fixed trot, which had verified, ended at their caps:
7/10 strict against 9/10; with the rows in every problem but raised out of reach (a switch),
the 0.2 m step failed again (benchmarks/results/terrain_moderate_shanks.md). Rows that never
bind still change IPOPT's path, so the problems without a shank near the terrain have none."""


def bounds_joint_torques(terrain: Terrain, settings: RefinementSettings) -> bool:
    """Whether MR bounds the joint torques on ``terrain`` (``settings.joint_torque_limit``)."""
    return joint_torques_bounded_on(settings.joint_torque_limit, terrain.is_level)


def check_joint_torque_model(robot, terrain: Terrain, settings: RefinementSettings) -> None:
    """InputError, naming the setting, when MR is to bound the joint torques on ``terrain``
    and the robot has no URDF or the 'sim' extra is not installed (before any solve)."""
    if not bounds_joint_torques(terrain, settings):
        return
    from ciplan.extras import require_extra

    purpose = (f"refinement.joint_torque_limit = '{settings.joint_torque_limit}' (set it to "
               "'never' to plan without the joint torques)")
    require_extra("sim", purpose)
    if not robot.urdf or not robot.foot_frames:
        raise InputError(f"robot '{robot.name}' names no URDF, which {purpose} needs")


def torque_legs(robot, terrain: Terrain, settings: RefinementSettings) -> Legs | None:
    """The full robot's legs where MR bounds the joint torques on ``terrain``, else None
    (``check_joint_torque_model`` says what is missing)."""
    if not bounds_joint_torques(terrain, settings):
        return None
    check_joint_torque_model(robot, terrain, settings)
    return legs_of(robot)


def add_leg_postures(builder: NLPBuilder, registry: dict[str, Condition], euler: ForwardEuler,
                     legs: Legs, shanks: bool = False) -> None:
    """The leg joint angles Q (12, N) of the state each step leads to, within the URDF's
    joint limits and each knee on its standing branch (``Legs.branch_lower``), with the ``POSTURE_CONDITIONS`` on them: the legs reach the feet, and the
    step's forces ask for at most the bounded joint torques there; with ``shanks`` also the
    shanks' clearance (``SHANK_CONDITION``).

    From one step to the next (and from the start's, parameter ``start_posture``) the joint
    angles change by at most the URDF's joint speed limits times the step. Besides being a
    limit of the legs, this keeps each leg on the branch of its inverse kinematics: a leg of
    three joints reaches most foot points with its knee bent either way, and without it MR
    stood a loaded hind leg of the lateral 0.1 m step with its knee folded the other way for
    one step (1.4 N·m at the knee, where the leg as it stood asked for 69 N·m).
    """
    torque = registry["joint_torque_limit"]
    postures = builder.variable(
        "Q", 12, euler.n_steps, lb=legs.branch_lower[:, None], ub=legs.branch_upper[:, None],
        labels=tuple(f"joint_angle {label}" for label in torque.labels), grid="step")
    samples = replace(euler.samples("sample"), postures=postures)
    for name in POSTURE_CONDITIONS:
        add_hard(builder, registry[name], samples)
    if shanks:
        add_hard(builder, registry[SHANK_CONDITION], samples)
    start = builder.parameter("start_posture", 12, 1, legs.standing[:, None])
    change = (legs.velocity_limit * euler.dt)[:, None]
    builder.constraint("joint_speed_limit",
                       postures - ca.horzcat(start, postures[:, :-1]),
                       lb=np.tile(-change, (1, euler.n_steps)),
                       ub=np.tile(change, (1, euler.n_steps)), grid="step",
                       labels=torque.labels)


def add_kinematics_and_costs(builder: NLPBuilder, model: SRBModel, contact: ContactConditions,
                             registry: dict[str, Condition], costs: CostSettings,
                             euler: ForwardEuler, task: TaskParameters) -> None:
    """Kinematic box (32) at every knot, regularization (Euler-integrated) and terminal cost."""
    kinematic_box = registry["kinematic_box"]
    add_hard(builder, kinematic_box, euler.samples(kinematic_box.grid))
    X = euler.X
    builder.cost("regularization", euler.integral(regularization(model, costs), task.reference))
    builder.cost("terminal", terminal(model, costs, X[:, -1], task.goal, contact.gap))


def terrain_relief(terrain: Terrain, robot, x0: np.ndarray, goal: Goal) -> float:
    """Highest minus lowest terrain height (m) over the task's region: the rectangle spanned
    by the start and the goal, widened by the robot's stance radius and 0.5 m."""
    if terrain.is_level:
        return 0.0
    margin = float(np.linalg.norm(robot.nominal_feet[:, :2], axis=1).max()) + 0.5
    xs = sorted((float(x0[0]), goal.x))
    ys = sorted((float(x0[1]), goal.y))
    low, high = terrain.bounding_heights((xs[0] - margin, xs[1] + margin),
                                         (ys[0] - margin, ys[1] + margin), resolution=0.02)
    return high - low


FOOTHOLD_ROWS = [row for i in range(4) for row in (LAYOUT.foot(i, LAYOUT.foot_position).start,
                                                   LAYOUT.foot(i, LAYOUT.foot_position).start + 1)]
"""The state rows of the feet's x and y (the rows a fixed foothold bounds)."""


class RefinementProblem:
    def set_task(self, x0: np.ndarray, goal: Goal) -> None:
        """Initial state, goal and the gap big-M over the task's region (no rebuild)."""
        self.task.set(x0, goal, self.terrain)
        self.builder.set_parameter("gap_big_m", self.contact.max_gap
                                   + terrain_relief(self.terrain, self.model.robot, x0, goal))
        self.hold_footholds(None)
        if self.legs is not None:
            start = self.legs.joint_angles(np.asarray(x0)[None], terrain=self.terrain)[0]
            self.builder.set_parameter("start_posture", start[:, None])
        if self.has_edge_cuts:
            self.builder.set_parameter("edge_cut", 0.0)

    def hold_footholds(self, bounds: tuple[np.ndarray, np.ndarray] | None) -> None:
        """Bound the feet's x and y at knots 1..N (``footholds.foothold_bounds``), or free them
        (None); knot 0 keeps the start."""
        n_knots = self.n_steps + 1
        lb, ub = bounds if bounds is not None else (np.full((LAYOUT.nx, n_knots), -np.inf),
                                                    np.full((LAYOUT.nx, n_knots), np.inf))
        for row in FOOTHOLD_ROWS:
            self.builder.set_bounds("X", lb=lb[row, 1:], ub=ub[row, 1:], rows=row,
                                    cols=slice(1, None))

    def __init__(self, model: SRBModel, terrain: Terrain, horizon: float,
                 settings: RefinementSettings, costs: CostSettings, solver: SolverSettings,
                 fixed_modes: bool = False, shanks: bool = False):
        start = time.perf_counter()
        self.model, self.settings, self.terrain = model, settings, terrain
        robot = model.robot
        N = step_count(horizon, settings)
        builder = NLPBuilder()
        self.builder = builder
        euler = ForwardEuler(builder, model.f_dt, N, horizon, STATE_LABELS, INPUT_LABELS)
        self.n_steps, self.dt, self.times = N, euler.dt, euler.times
        dt = self.dt
        Z = builder.variable("Z", 4, N, lb=0.0, ub=1.0,
                             labels=tuple(f"mode {foot}" for foot in FOOT_NAMES), grid="step")
        self.epsilon = builder.parameter("epsilon", 1, 1, settings.epsilons[0])
        self.task = TaskParameters(builder, model, self.times[:-1])
        contact = ContactConditions(robot, terrain)
        self.contact = contact
        self.legs = torque_legs(robot, terrain, settings)
        registry = conditions(robot, terrain, contact, self.legs, settings.joint_torque_margin,
                              settings.shank_clearance)
        self.shank_condition = registry.get(SHANK_CONDITION) if self.legs else None
        # M_φ: the highest a foot can be above the terrain (kinematic box, plus the relief of
        # the terrain over the task's region, set with the task)
        M_phi = builder.parameter("gap_big_m", 1, 1, contact.max_gap)
        self.mode_constraints = mode_constraints(N, robot, dt, settings)

        # ---- dynamics (24), limits (16)-(18), friction (26)
        add_dynamics_and_limits(builder, registry, euler, gated=True)
        if self.legs is not None:
            add_leg_postures(builder, registry, euler, self.legs, shanks)

        # ---- big-M complementarity (27)-(29), orthogonality (31)
        steps = euler.samples("sample")
        for name in GATED:
            condition = registry[name]
            add_gated(builder, condition, steps, Z,
                      big_m=M_phi if condition.gate.grows_with_relief else None)
        add_swing_clearance(builder, Z, residual_on(registry["no_penetration"], steps),
                            settings.swing_clearance_fraction * robot.nominal_base_height)
        self.has_edge_cuts = fixed_modes and not terrain.is_level
        if self.has_edge_cuts:
            add_edge_cuts(builder, euler.X)
        if not fixed_modes:
            builder.constraint("mode_orthogonality", Z * (1 - Z) - self.epsilon, lb=-np.inf,
                               ub=0.0, grid="step", labels=FOOT_NAMES)
            add_mode_constraints(builder, Z, self.mode_constraints)

        # ---- kinematics (32), costs (21)-(23)
        add_kinematics_and_costs(builder, model, contact, registry, costs, euler, self.task)
        builder.cost("mode_switches", settings.w_mode_switch * ca.sumsqr(Z[:, 1:] - Z[:, :-1]))
        builder.build(ipopt_options(solver, modes_fixed=fixed_modes, refinement=True,
                                    max_iter=min(solver.max_iterations, settings.max_iterations)),
                      expand=terrain.expandable)
        self.build_time = time.perf_counter() - start

    def fix_modes(self, modes: np.ndarray | None) -> None:
        """Fix Z to given binary modes (N, 4), or free it again (None)."""
        if modes is None:
            self.builder.set_bounds("Z", lb=self.mode_constraints.z_lower.T, ub=1.0)
        else:
            self.builder.set_bounds("Z", lb=modes.T, ub=modes.T)


SWING_FORCING_COST = 10.0
"""Price of a stance step where a swing must be longer (a step otherwise costs at most 1), so
that the integer program lengthens that swing wherever a valid schedule allows it."""

MAX_SWING_ROUNDS = 3
"""Rounds of lengthening swings too short for their travel (``motion_schedule``)."""

SWING_SPEED_SHARE = 0.75
"""Share of the foot speed limits a swing is planned to need at most (``short_swings``): a
swing that needs the limits exactly leaves MR a degenerate problem. Measured on a 0.15 m
step (1.2 m in 3 s, MR from the same MD solution): with swings of the length the limits need
at 0.9 of them, the held solve ended locally infeasible, the foot lifting off a step early;
at 0.75 MD → MR verified (and the 0.2 m step as at 0.9)."""


def short_swings(modes: np.ndarray, feet: np.ndarray, terrain: Terrain, robot,
                 dt: float) -> list[tuple[int, int, int, int]]:
    """Swings too short for their foot's travel: (foot, first step, end step, steps missing).

    A swing over steps a .. b−1 carries its foot from the foothold of the stance before it to
    that of the stance from step b, in b − a + 1 steps of ``dt`` s (the touch-down step moves
    it too); ``_steps_to_cross`` says how many steps that travel needs within ``SWING_SPEED_SHARE`` of
    the foot speed limits.

    A loaded foot of MD's soft contact slides, one of MR's stands still: so the swing is
    judged between the footholds MR's stances will keep, as the held footholds are read
    (``footholds.foothold_bounds``): the mean of the motion's foot over the stance, and for a
    stance from the start the start itself (measured on a 0.1 m step down, 1 m in 2 s: a
    hind foot slid 0.18 m while loaded, from its start to 0.54 m, and MR kept it at the
    start, so its swing over the edge was 0.19 m longer than the check had assumed from the
    lift-off point). ``feet`` (N, 4, 3): the foot positions after each step of the motion
    the schedule is read from (the first, the start's for a foot in stance from it), m.
    """
    n_steps = len(modes)
    found = []
    rise_per_step = SWING_SPEED_SHARE * robot.max_foot_vertical_velocity * dt
    travel_per_step = SWING_SPEED_SHARE * robot.max_foot_velocity * dt
    for i in range(4):
        switches = np.diff(np.r_[1.0, modes[:, i], 1.0])
        lift_offs, touch_downs = np.flatnonzero(switches < 0), np.flatnonzero(switches > 0)
        stance_starts = np.r_[0, touch_downs]  # a stance runs from step 0 or a touch-down
        stance_ends = np.r_[lift_offs, n_steps]
        for a, b in zip(lift_offs, touch_downs):
            if a == 0 or b >= n_steps:
                continue
            lift = _stance_foothold(feet[:, i], stance_starts[stance_starts < a].max(),
                                    stance_ends)
            land = _stance_foothold(feet[:, i], b, stance_ends)
            required = _steps_to_cross(lift, land, terrain, rise_per_step, travel_per_step)
            missing = required - (b - a + 1)
            if missing > 0:
                found.append((i, int(a), int(b), int(missing)))
    return found


def _stance_foothold(foot: np.ndarray, first: int, stance_ends: np.ndarray) -> np.ndarray:
    """Where the stance from step ``first`` stands (x, y, z), m: the start for a stance from
    it, else the mean of the foot's positions ``foot`` (N, 3) over the stance, which ends at
    the first of ``stance_ends`` after ``first``."""
    if first == 0:
        return foot[0]
    return foot[first:stance_ends[stance_ends > first].min()].mean(axis=0)


def _steps_to_cross(lift: np.ndarray, land: np.ndarray, terrain: Terrain,
                    rise_per_step: float, travel_per_step: float) -> int:
    """Steps a foot needs from foothold ``lift`` to ``land`` (m, x-y first) over the terrain
    under the straight line between them, moving at most ``rise_per_step`` (m) vertically and
    ``travel_per_step`` (m, each horizontal axis) per step.

    At least ceil(rise / v_z) + ceil(descent / v_z) + 1, rise and descent being to and from
    the highest terrain under the line (the last step crosses that top), and the limits act
    one after the other: to be above the terrain at a point s of the line (a share of the
    way) the foot first covers s of the horizontal travel and rises to that point's terrain,
    whichever takes longer, and only then covers the rest and comes down to its touch-down;
    so it takes at least the largest, over s, of max(s·travel / v_h, rise(s) / v_z) +
    max((1 − s)·travel / v_h, descent(s) / v_z). Measured on a 0.1 m step down (1 m in 2 s):
    MD's swings over the edge had 7 steps, enough for each limit alone (6 and 7) but not for
    both (9), and MR ended locally infeasible there, 4-6 mm off.
    """
    share = np.linspace(0.0, 1.0, 201)
    lift, land = lift[:2], land[:2]
    path = lift + share[:, None] * (land - lift)
    heights = terrain.height(path[:, 0], path[:, 1])
    top = heights.max()
    vertical = (math.ceil((top - heights[0]) / rise_per_step - 1e-9)
                + math.ceil((top - heights[-1]) / rise_per_step - 1e-9) + 1)
    travel = np.abs(land - lift).max() / travel_per_step  # steps, the per-axis largest
    rise = np.clip(heights - heights[0], 0.0, None) / rise_per_step
    descent = np.clip(heights - heights[-1], 0.0, None) / rise_per_step
    one_after_other = (np.maximum(share * travel, rise)
                       + np.maximum((1 - share) * travel, descent)).max()
    return max(vertical, math.ceil(one_after_other - 1e-9))


def motion_schedule(states_after: np.ndarray, forces: np.ndarray, robot, terrain: Terrain,
                    swing_height: float, constraints, dt: float) -> np.ndarray:
    """The valid schedule (33) closest to what the feet do (``closest_valid_schedule``).

    ``states_after`` (N, nx): the state at the end of each step, where (28) and (29) act;
    ``forces`` (N, 4): each foot's vertical force on the step, N. A step costs as stance
    what the foot is doing against it, gap/(h/2) + horizontal speed/(v_limit/2), and as swing
    the load it carries, f/(m·g/2), each capped at 1 (h = ``swing_height``, m).

    Off level ground, a swing too short for its foot to climb over the terrain between its
    footholds within the foot speed limits (``short_swings``) is lengthened: its foot lifts
    off earlier (later touch-down where the start leaves no room), the integer program asked
    again with those steps priced as swing. Measured on a 0.2 m step (1.2 m in 3 s): the
    discovered schedule climbed it in 0.24 s, where 0.81 m/s needs 0.25 s plus a step over
    the edge, and MR ended locally infeasible there. Level ground is left as it was measured
    (its swings move a foot at most a few centimetres up).
    """
    n = len(states_after)
    feet = states_after[:, LAYOUT.foot_position].reshape(n, 4, 3)
    velocities = states_after[:, LAYOUT.foot_velocity].reshape(n, 4, 3)
    gaps = terrain.gap(feet)
    speeds = np.abs(velocities[..., :2]).max(axis=2)
    stance_cost = np.minimum(1.0, np.clip(gaps, 0.0, None) / (swing_height / 2)
                             + speeds / (robot.max_foot_velocity / 2))
    swing_cost = np.minimum(1.0, np.clip(forces, 0.0, None) / (robot.weight / 2))
    modes = closest_valid_schedule(stance_cost, swing_cost, constraints)
    if terrain.is_level:
        return modes
    for _ in range(MAX_SWING_ROUNDS):
        short = short_swings(modes, feet, terrain, robot, dt)
        if not short:
            break
        for i, a, b, missing in short:
            earlier = min(missing, a - 1)
            steps = slice(a - earlier, b + missing - earlier)
            stance_cost[steps, i], swing_cost[steps, i] = SWING_FORCING_COST, 0.0
        modes = closest_valid_schedule(stance_cost, swing_cost, constraints)
    return modes


def initial_modes(discovery: Trajectory, times: np.ndarray, robot, settings: RefinementSettings,
                  terrain: Terrain, swing_height: float) -> np.ndarray:
    """Z (N, 4) for the first MR solve, by ``settings.mode_init``.

    - "half": 0.5 everywhere (the paper).
    - "discovery_forces": z = 1 where the MD normal force in the middle of the step exceeds
      ``mode_init_threshold``·m·g; swings cut short by the stance required at either end are
      dropped. The MD pattern breaks (33) (swings of 0.04–0.16 s against the 0.2 s minimum),
      and ε-orthogonality keeps near-binary modes where they start, so MR from it ended
      locally infeasible on 3 of the 4 benchmark goals.
    - "discovery_schedule" (default): the schedule closest to the MD motion that satisfies
      (33), from ``closest_valid_schedule``. A step costs as stance what the MD foot is doing
      against it, gap/(h/2) + horizontal speed/(v_limit/2), and as swing the load it carries,
      f_N/(m·g/2), each capped at 1 (h = the MD swing height). Measured: MR then converged on
      all 4 benchmark goals in 49–87 iterations (benchmarks/README.md).
    """
    n = len(times) - 1
    if settings.mode_init == "half":
        return np.full((n, 4), 0.5)
    # the force that acts on [t_k, t_k+1), judged at the middle of the interval
    middles = 0.5 * (times[:-1] + times[1:])
    forces = discovery.input(middles)[:, LAYOUT.foot_force].reshape(n, 4, 3)[..., 2]
    if settings.mode_init == "discovery_schedule":
        # the foot at the end of the step, where (28) and (29) act
        dt = times[1] - times[0]
        return motion_schedule(discovery.state(times[1:]), forces, robot, terrain, swing_height,
                               mode_constraints(n, robot, dt, settings), dt)
    contact = forces > settings.mode_init_threshold * robot.weight
    # A swing cut short by the stance required at either end cannot be lengthened once the
    # modes are nearly binary (ε-orthogonality keeps them near 0 or 1): drop it from the start.
    n_swing = steps_for(robot.min_swing_duration, times[1] - times[0])
    for i in range(4):
        if settings.stance_at_start:
            first_stance = int(np.argmax(contact[1:, i])) + 1 if contact[1:, i].any() else n
            if first_stance - 1 < n_swing:
                contact[:first_stance, i] = True
        if settings.stance_at_end:
            reversed_column = contact[::-1, i]
            last_stance = int(np.argmax(reversed_column[1:])) + 1 if reversed_column[1:].any() else n
            if last_stance - 1 < n_swing:
                contact[n - last_stance:, i] = True
    return contact.astype(float)


def _carry_forces_by_stance_feet(X: np.ndarray, U: np.ndarray, modes: np.ndarray, robot,
                                 terrain: Terrain) -> None:
    """Make a start (X (nx, N+1), U (nu, N), in place) agree with its modes (N, 4), keeping
    the forces it has: each step's total foot force is carried by the feet in stance, shared
    as they carry it already (equally where they carry nothing), each force clipped into its
    friction pyramid and normal-force limit on the terrain as written under the foot at the
    end of the step, where that foot then stands; swing feet carry nothing.

    Measured on a 0.15 m step (1.2 m in 3 s), MR from MD's solution as it is: the first MR
    solve started 313 N off (force on feet its schedule swings) and 234 N (MD's forces out
    of the pyramid where the terrain, no longer smoothed, tilts), and stopped at its cap 21 N off.
    """
    n_steps = modes.shape[0]
    rows = np.array([np.arange(3) + LAYOUT.foot(i, LAYOUT.foot_force).start for i in range(4)])
    forces = U[rows].transpose(2, 0, 1)  # (N, 4, 3)
    feet_after = X[LAYOUT.foot_position, 1:].T.reshape(n_steps, 4, 3)
    frames = terrain.frame(feet_after[..., 0], feet_after[..., 1])  # (N, 4, 3, 3): t1, t2, n
    stance = modes > 0.5
    normal = np.einsum("kij,kij->ki", forces, frames[..., 2, :])
    carried = np.where(stance, np.clip(normal, 0.0, None), 0.0)
    carried_total = carried.sum(axis=1, keepdims=True)
    share = np.where(carried_total > 0, carried / np.maximum(carried_total, 1e-12),
                     stance / np.maximum(stance.sum(axis=1, keepdims=True), 1))
    shared = share[..., None] * forces.sum(axis=1, keepdims=True)
    local = np.einsum("kiab,kib->kia", frames, shared)  # (t1, t2, n) components
    local[..., 2] = np.clip(local[..., 2], 0.0, robot.max_normal_force)
    # into the friction pyramid |f_t1| + |f_t2| ≤ μ f_N (contact.FRICTION_FACES), scaled
    tangential = np.abs(local[..., :2]).sum(axis=-1)
    scale = np.minimum(1.0, robot.mu * local[..., 2] / np.maximum(tangential, 1e-12))
    local[..., :2] *= scale[..., None]
    U[rows] = np.einsum("kiab,kia->kib", frames, local).transpose(1, 2, 0)
    _stand_stance_feet(X, modes, terrain)


def _stand_stance_feet(X: np.ndarray, modes: np.ndarray, terrain: Terrain) -> None:
    """Put each foot in stance on step k (modes (N, 4)) on the terrain at the end of the
    step, X[:, k+1] (in place), where the gap condition (28) acts."""
    for i in range(4):
        foot = LAYOUT.foot(i, LAYOUT.foot_position)
        ground = terrain.height(X[foot.start, 1:], X[foot.start + 1, 1:])
        X[foot.start + 2, 1:] = np.where(modes[:, i] > 0.5, ground, X[foot.start + 2, 1:])


def _match_guess_to_modes(X: np.ndarray, U: np.ndarray, modes: np.ndarray, weight: float,
                          terrain: Terrain) -> None:
    """Make a guess (X (nx, N+1), U (nu, N), in place) agree with given modes (N, 4).

    Stance feet carry the weight in equal shares and stand on the ground at the end of the
    step; swing feet carry nothing. Measured on the fixed trot of (1, 0, 0): 159 IPOPT
    iterations from the periodic guess as it is (its force bulges follow another pattern),
    far fewer from the matched one (benchmarks/README.md).
    """
    share = modes / np.maximum(modes.sum(axis=1, keepdims=True), 1.0)
    for i in range(4):
        U[LAYOUT.foot(i, LAYOUT.foot_force).start + 2] = share[:, i] * weight
    _stand_stance_feet(X, modes, terrain)


def _start_postures(problem: RefinementProblem, values: dict) -> None:
    """The leg joint angles of a start (``values["Q"]``, in place) from its feet, where the
    problem has them."""
    if problem.legs is not None:
        values["Q"] = problem.legs.joint_angles(values["X"][:, 1:].T, terrain=problem.terrain).T


MAX_CUT_ROUNDS = 3
"""Rounds of ``swing_paths`` cuts after a fixed-mode solve: each adds the cuts of the segments
that still dip through an edge, and solves again from where the last solve ended."""


NEARLY_FEASIBLE = 1e-3
"""Largest violation (in each row's own unit: m, m/s, N, ...) at which a held-foothold solve
that stopped at its iteration cap is continued once, warm, rather than given up. Measured off
level ground: such solves slow down near the end (a barrier parameter stuck at 0.1 with short
steps for hundreds of iterations); a trot up a 0.2 m step with 0.4 s swings stopped at 400
iterations 7.7e-5 off and converged at 402 with a higher cap; MR from the periodic guess
across a 0.2 m gap stopped 5.1e-6 off."""


def _nearly_feasible(stats: SolveStats) -> bool:
    """A solve that stopped at its iteration cap within ``NEARLY_FEASIBLE`` of feasibility."""
    return stats.status == "Maximum_Iterations_Exceeded" and stats.max_violation <= NEARLY_FEASIBLE


SHANK_TOLERANCE = 1e-6
"""How far (m) a shank point may be below its clearance before the rows are switched on."""


def shanks_clear(problem: RefinementProblem, values: dict) -> bool:
    """Whether the solution ``values`` keeps every shank point its clearance above the terrain
    (true where the problem has no legs)."""
    condition = problem.shank_condition
    if condition is None:
        return True
    X, U, Q = values["X"], values["U"], values["Q"]
    rows = np.asarray(condition.residual.map(U.shape[1])(X[:, 1:], U, Q))
    return bool(rows.min(initial=np.inf) >= condition.lower.min() - SHANK_TOLERANCE)


def _clear_shanks(guarded: RefinementProblem, values: dict, stages: list[SolveStats],
                  progress, monitor) -> tuple[dict, dict, bool]:
    """Solve the fixed-mode problem with the shank rows (``guarded``, its task, modes and
    footholds set as the last solve's) from ``values``; (values, multipliers, success)."""
    if progress:
        progress("MR: a shank comes too near the terrain; keep it clear and solve again")
    values, stats, multipliers = guarded.builder.solve(
        "MR (shanks clear)", values, ipopt_overrides={"mu_init": 1e-4}, monitor=monitor)
    stages.append(stats)
    return values, multipliers, stats.success


def _cut_edge_dips(fixed: RefinementProblem, terrain: Terrain, values: dict, multipliers,
                   stages: list[SolveStats], progress, monitor) -> dict:
    """Solve again with cuts until no segment dips through a kink line (or the rounds end),
    each solve warm-started from the last one's primal and dual solution."""
    cuts: dict[tuple[int, int], tuple[int, float]] = {}
    for _ in range(MAX_CUT_ROUNDS):
        dips = edge_dips(terrain, values["X"])
        if not dips:
            break
        cuts.update({key: (axis, c) for key, (axis, c, _) in dips.items()})
        fixed.builder.set_parameter("edge_cut", cut_parameters(terrain, values["X"], cuts))
        if progress:
            progress(f"MR: {len(dips)} swing segments dip through an edge; cut and solve again")
        values, stats, multipliers = fixed.builder.solve(
            f"MR (edge cuts: {len(cuts)})", values, multipliers,
            warm_start_options(mu_init=1e-5), monitor)
        stages.append(stats)
        if not stats.success:
            break
    return values


def refine(model: SRBModel, terrain: Terrain, x0: np.ndarray, goal: Goal,
           discovery: Trajectory | None, settings: RefinementSettings, costs: CostSettings,
           solver: SolverSettings, problems: dict | None = None, given_modes: np.ndarray | None = None,
           progress=None, monitor: SolveMonitor | None = None) -> RefinementResult:
    """ε continuation from the MD solution, then the fixed-mode re-solve.

    ``given_modes`` (N, 4) fixes the gait instead of discovering it (a fixed-gait planner).
    ``discovery`` None starts from the standing state (used by ablations). ``monitor`` hears
    the solver's iterations and its interruption.
    """
    problems = problems if problems is not None else {}

    def problem(fixed: bool, shanks: bool = False) -> RefinementProblem:
        key = ("MR", fixed, shanks, goal.horizon, terrain.fingerprint(), settings, costs, solver)
        if key not in problems:
            if progress:
                progress("building MR problem" + (" (fixed modes)" if fixed else "")
                         + (" (shanks clear)" if shanks else ""))
            problems[key] = RefinementProblem(model, terrain, goal.horizon, settings, costs,
                                              solver, fixed_modes=fixed, shanks=shanks)
            problems[key].fresh_build_time = problems[key].build_time
        else:
            problems[key].fresh_build_time = 0.0
        return problems[key]

    stages: list[SolveStats] = []
    unheld_cap = min(settings.unheld_max_iterations_off_level, settings.max_iterations,
                     solver.max_iterations)
    relaxed = problem(False) if given_modes is None else None
    fixed = problem(True) if given_modes is not None else None
    times = (relaxed or fixed).times

    def result(values: dict, modes: np.ndarray) -> RefinementResult:
        """The plan of the last solve kept (the verifier judges its modes against (33))."""
        return RefinementResult(times, values["X"].T, values["U"].T, modes, stages)

    if discovery is not None:
        X_init = discovery.state(times).T
        U_init = discovery.input(times[:-1]).T
    else:
        X_init = np.tile(x0[:, None], (1, len(times)))
        U_init = np.zeros((LAYOUT.nu, len(times) - 1))
        U_init[LAYOUT.foot_force.start + 2:LAYOUT.foot_force.stop:3] = model.robot.weight / 4
    if given_modes is not None:
        _match_guess_to_modes(X_init, U_init, np.asarray(given_modes, dtype=float),
                              model.robot.weight, terrain)
    values = {"X": X_init, "U": U_init}
    if given_modes is None:
        modes = (initial_modes(discovery, times, model.robot, settings, terrain,
                               costs.swing_height) if discovery is not None
                 else np.full((len(times) - 1, 4), 0.5))
        if discovery is not None and not terrain.is_level:
            # the start agrees with its schedule (level ground: left as measured, where MR
            # from MD as it is converges)
            _carry_forces_by_stance_feet(X_init, U_init, modes, model.robot, terrain)
        values["Z"] = modes.T
        _start_postures(relaxed, values)
        relaxed.set_task(x0, goal)
        relaxed.fix_modes(None)
        multipliers = None
        for j, epsilon in enumerate(settings.epsilons):
            if progress:
                progress(f"MR: ε = {epsilon:g}")
            relaxed.builder.set_parameter("epsilon", epsilon)
            overrides = warm_start_options(mu_init=1e-5) if j > 0 else {}
            if j < len(settings.epsilons) - 1:  # only starts the next ε
                overrides |= intermediate_options(solver)
            if not terrain.is_level:
                overrides["max_iter"] = unheld_cap
            values, stats, multipliers = relaxed.builder.solve(
                f"MR (ε={epsilon:g})", values, multipliers if j > 0 else None, overrides or None,
                monitor)
            stats.build_time = relaxed.fresh_build_time if j == 0 else 0.0
            stages.append(stats)
            if not stats.success:
                break
        relaxed_modes = values["Z"].T
        if not stages[-1].success:
            if terrain.is_level:
                # Measured on every such case on level ground: after a failed ε solve the
                # tighter ones and the fixed-mode re-solve of the same schedule failed too
                # (20-40 s more), so the caller's retry policy takes over.
                return result(values, relaxed_modes)
            # Off level ground a failed ε solve is mostly one that stalled at a kink of the
            # terrain (see footholds.py): the valid schedule closest to what its feet do
            # (not to its relaxed modes, which a stalled solve leaves inconsistent with the
            # motion: a "stance" whose foot slides), with the footholds fixed to smooth cells,
            # is a smooth problem worth solving.
            forces = values["U"][LAYOUT.foot_force][2::3].T
            modes = motion_schedule(values["X"][:, 1:].T, forces, model.robot, terrain,
                                    costs.swing_height, relaxed.mode_constraints,
                                    times[1] - times[0])
            _carry_forces_by_stance_feet(values["X"], values["U"], modes, model.robot, terrain)
            _start_postures(relaxed, values)
        else:
            modes = np.round(relaxed_modes)
            nearly_binary = np.abs(relaxed_modes - modes).max() <= BINARY_TOLERANCE
            # off level ground a swing segment may still dip through an edge between the
            # samples: the fixed-mode solve is where such segments are cut (swing_paths.py),
            # and where the shanks are kept clear when one needs it
            clear = ((terrain.is_level or not edge_dips(terrain, values["X"]))
                     and shanks_clear(relaxed, values))
            if settings.fixed_mode_resolve == "never" or (
                    settings.fixed_mode_resolve == "auto" and nearly_binary and clear):
                return result(values, relaxed_modes)
    else:
        modes = np.asarray(given_modes, dtype=float)
    fixed = fixed or problem(True)
    if "Q" not in values:
        _start_postures(fixed, values)
    fixed.set_task(x0, goal)
    fixed.fix_modes(modes)
    values["Z"] = modes.T
    # Off level ground the footholds are fixed to smooth cells with the modes, read from the
    # relaxed solution; a fixed gait has none, so its first solve is without them and they
    # are fixed from it when it fails.
    holds = ((False, True) if given_modes is not None and not terrain.is_level
             else (not terrain.is_level,))
    build_time = fixed.fresh_build_time
    held = None
    for hold in holds:
        if hold:
            held = foothold_bounds(terrain, values["X"], modes, model.robot.mu,
                                   edge_margin=model.robot.foot_radius,
                                   reach=model.robot.foot_reach)
            fixed.hold_footholds(held)
        if progress:
            progress("MR: fixed-mode re-solve" + (", footholds held" if hold else ""))
        # from a relaxed solution: start with a small barrier parameter
        warm = {"mu_init": 1e-4} if given_modes is None else None
        if not hold and not terrain.is_level:
            warm = {**(warm or {}), "max_iter": unheld_cap}
        values, stats, multipliers = fixed.builder.solve(
            "MR (modes fixed" + (", footholds held)" if hold else ")"), values,
            ipopt_overrides=warm, monitor=monitor)
        stats.build_time, build_time = build_time, 0.0
        stages.append(stats)
        if hold and not stats.success and _nearly_feasible(stats):
            if progress:
                progress("MR: the held solve stopped at its cap nearly feasible; continuing it")
            continued = fixed.builder.solve(
                "MR (footholds held, continued)", values, multipliers,
                ipopt_overrides=warm_start_options(mu_init=1e-5), monitor=monitor)
            stages.append(continued[1])
            # a continuation can wander off (measured once: 8.7e-4 -> 0.31); the nearer of
            # the two points is the one handed on to the verifier and the fallbacks
            if continued[1].success or continued[1].max_violation < stats.max_violation:
                values, stats, multipliers = continued
        if stats.success:
            cleared = shanks_clear(fixed, values)
            if not cleared:
                fixed = problem(True, shanks=True)
                fixed.set_task(x0, goal)
                fixed.fix_modes(modes)
                fixed.hold_footholds(held)
                values, multipliers, cleared = _clear_shanks(fixed, values, stages, progress,
                                                             monitor)
            if cleared and not terrain.is_level:
                values = _cut_edge_dips(fixed, terrain, values, multipliers, stages, progress,
                                        monitor)
            break
    return result(values, modes)
