"""Stage MD: the optimal control problem of motion discovery, eqs. (7)-(20).

One ``DiscoveryProblem`` is built per (robot, horizon, knots, settings, sub-stage); the goal,
the initial state and the contact-penalty weight are parameters or bounds of the built NLP,
so a problem is reused across goals and across the contact-weight continuation.

Costs (named registry, values reported after each solve):
  terminal      L_f (8): base pose/velocity error and foot heights at T
  regularization L_reg (9): base x-y and yaw to the linear reference, height and attitude to
                standing, velocities, feet to the nominal stance under the reference base,
                forces, foot accelerations and the input rates U̇
  contact_physics L_CP (10): Σ g_cp(f_N) (φ² + ‖v_T‖²)
  ground_clearance L_GC (11): Σ g_gc(−f_N) B̂(φ − h_nominal)
Constraints: collocation (13), initial state (14, bounds), friction pyramid (15), normal
force limits (16, bounds), foot velocity limits (17, bounds), no penetration (18, bounds),
kinematic box (19), terminal box (20, bounds). In the preliminary sub-stage the nonlinear
ones (collocation, kinematic box) are quadratic penalties and the limits are relaxed. The
conditions (15)-(19) are the registry's (``ciplan.conditions``, ``CONDITIONS`` below).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ciplan.conditions import add_hard, conditions, penalty
from ciplan.contact import ContactConditions, relaxed_log_barrier, smooth_step
from ciplan.costs import regularization, terminal
from ciplan.discovery.initialization import knot_count, periodic_initial_guess
from ciplan.goal import Goal
from ciplan.model.srb import INPUT_LABELS, LAYOUT, STATE_LABELS, SRBModel
from ciplan.settings import CostSettings, DiscoverySettings, SolverSettings
from ciplan.solver import (
    MUMPS_PERMUTING_SCALING,
    MUMPS_SCALING,
    intermediate_options,
    ipopt_options,
    warm_start_options,
)
from ciplan.task import TaskParameters
from ciplan.terrain import Terrain
from ciplan.transcription.hermite_simpson import HermiteSimpson
from ciplan.transcription.nlp import NLPBuilder, SolveMonitor, SolveStats
from ciplan.transcription.splines import Trajectory

CONDITIONS = ("foot_velocity_limit", "base_tilt", "no_penetration", "normal_force_limit",
              "friction_pyramid", "kinematic_box")
"""The conditions MD imposes (those the terrain calls for), in this order; contact itself is
soft (the costs L_CP and L_GC)."""

RELAXED_IN_PRELIMINARY = ("foot_velocity_limit", "normal_force_limit")
"""Limits that the preliminary sub-stage widens by ``preliminary_limit_factor``."""

SOFT_IN_PRELIMINARY = {"kinematic_box": "kinematic_penalty"}
"""Conditions that the preliminary sub-stage turns into penalties (condition → cost name),
weighted by ``w_soft_kinematics``."""


@dataclass
class DiscoveryResult:
    """The MD solution as splines, with the statistics of each sub-stage solve."""

    trajectory: Trajectory
    stages: list[SolveStats] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return bool(self.stages) and self.stages[-1].success


class DiscoveryProblem:
    def __init__(self, model: SRBModel, terrain: Terrain, horizon: float,
                 settings: DiscoverySettings, costs: CostSettings, solver: SolverSettings,
                 preliminary: bool, smoothing: float = 0.0):
        start = time.perf_counter()
        self.model, self.terrain, self.settings, self.costs = model, terrain, settings, costs
        self.solver_settings = solver
        self.horizon, self.preliminary = horizon, preliminary
        robot = model.robot
        self.n_intervals = knot_count(horizon, settings)
        builder = NLPBuilder()
        self.builder = builder
        soft = (settings.w_soft_constraints
                if preliminary and settings.preliminary_soft_dynamics else None)
        hs = HermiteSimpson(builder, model.f_ct, self.n_intervals, horizon,
                            soft_dynamics_weight=soft, state_labels=STATE_LABELS,
                            input_labels=INPUT_LABELS)
        self.transcription = hs
        self.task = TaskParameters(builder, model, hs.points.times)
        self.contact_weight = builder.parameter("contact_weight", 1, 1, settings.w_contact[0])
        # the terrain continuation: discovery sees the terrain smoothed by σ = ``smoothing`` m,
        # sharper solve after solve; refinement sees it as written
        self.stage_terrain = terrain if terrain.is_level else terrain.smoothed(smoothing)
        contact = ContactConditions(robot, self.stage_terrain)
        self.contact = contact
        registry = conditions(robot, self.stage_terrain, contact)
        self.conditions = registry
        factor = settings.preliminary_limit_factor if preliminary else 1.0

        # ---- conditions (15)-(19): in the preliminary sub-stage the limits are relaxed and
        # the kinematic box is a penalty
        for name in CONDITIONS:
            condition = registry.get(name)
            if condition is None:
                continue
            if preliminary and name in RELAXED_IN_PRELIMINARY:
                condition = condition.scaled(factor)
            samples = hs.samples(condition.grid)
            if preliminary and name in SOFT_IN_PRELIMINARY:
                builder.cost(SOFT_IN_PRELIMINARY[name],
                             penalty(condition, samples, settings.w_soft_kinematics))
            else:
                add_hard(builder, condition, samples)

        # ---- costs
        builder.cost("regularization",
                     hs.integral(regularization(model, costs), self.task.reference))
        contact_cost, clearance_cost = self._contact_terms()
        builder.cost("contact_physics", self.contact_weight * hs.integral(contact_cost))
        builder.cost("ground_clearance", settings.w_clearance * hs.integral(clearance_cost))
        builder.cost("terminal", terminal(model, costs, hs.X[:, -1], self.task.goal, contact.gap))
        overrides = ({"max_iter": settings.preliminary_max_iterations,
                      **intermediate_options(solver)} if preliminary
                     else {} if terrain.is_level
                     else {"max_iter": min(settings.main_max_iterations_off_level,
                                           solver.max_iterations)})
        if settings.mumps_scaling == "ipopt":
            overrides |= {"mumps_scaling": MUMPS_SCALING["auto"],
                          "mumps_permuting_scaling": MUMPS_PERMUTING_SCALING["auto"]}
        builder.build(ipopt_options(solver, **overrides), expand=terrain.expandable)
        self.build_time = time.perf_counter() - start

    # ---- cost terms ---------------------------------------------------------------------
    def _contact_terms(self) -> tuple[ca.Function, ca.Function]:
        """L_CP and L_GC per unit time. L_CP is the soft form of the contact conditions that
        vanish in stance (the gap and the slip, the same registry entries that MR gates by
        the modes): their squares on each foot, weighted by how loaded the foot is."""
        s, robot, registry = self.settings, self.model.robot, self.conditions
        # MX over a map: SX symbols would evaluate its interpolant in SX form, whose
        # derivatives are wrong (NaN in this cost's Hessian), see Terrain.expandable
        symbol = ca.MX if self.stage_terrain.needs_mx else ca.SX
        x, u, ud = symbol.sym("x", LAYOUT.nx), symbol.sym("u", LAYOUT.nu), symbol.sym("ud", LAYOUT.nu)
        gap = registry["no_penetration"].residual(x, u)
        normal_force = registry["normal_force_limit"].residual(x, u)
        closing = [(condition.residual(x, u), condition.feet) for condition in registry.values()
                   if condition.gate is not None and condition.gate.vanishes_in == "stance"]
        contact_cost, clearance_cost = 0, 0
        for i in range(4):
            loaded = smooth_step(normal_force[i], s.contact_gate_scale * robot.weight,
                                 s.contact_gate_offset)
            unloaded = smooth_step(-normal_force[i], s.clearance_gate_scale * robot.weight,
                                   s.clearance_gate_offset)
            squares = [ca.sumsqr(residual[[row for row, foot in enumerate(feet) if foot == i]])
                       for residual, feet in closing]
            contact_cost += loaded * sum(squares[1:], squares[0])
            clearance_cost += unloaded * relaxed_log_barrier(gap[i] - self.costs.swing_height,
                                                             s.barrier_relaxation)
        return (ca.Function("L_CP", [x, u, ud], [contact_cost]),
                ca.Function("L_GC", [x, u, ud], [clearance_cost]))

    # ---- solving -------------------------------------------------------------------------
    def set_task(self, x0: np.ndarray, goal: Goal) -> None:
        """Initial state and goal: bounds and parameters of the built NLP (no rebuild)."""
        self.task.set(x0, goal, self.stage_terrain)

    def initial_values(self, trajectory: Trajectory) -> dict[str, np.ndarray]:
        return self.transcription.initial_guess(trajectory)

    def solve(self, name: str, initial: dict, contact_weight: float,
              multipliers: dict | None = None, warm: bool = False, intermediate: bool = False,
              monitor: SolveMonitor | None = None):
        """One solve at ``contact_weight``; ``warm``: from ``multipliers`` (the last solve's
        duals) with ``discovery.warm_start_mu``; ``intermediate``: its solution only starts
        the next solve (``solver.intermediate_tolerance``)."""
        self.builder.set_parameter("contact_weight", contact_weight)
        overrides = {**(warm_start_options(mu_init=self.settings.warm_start_mu) if warm else {}),
                     **(intermediate_options(self.solver_settings) if intermediate else {})}
        values, stats, lam = self.builder.solve(name, initial, multipliers if warm else None,
                                                ipopt_overrides=overrides or None,
                                                monitor=monitor)
        return values, stats, lam


def standing_on(x0: np.ndarray, terrain: Terrain) -> np.ndarray:
    """x0 with its feet moved vertically onto ``terrain`` and the base by their mean shift.

    Discovery plans on a smoothed terrain, which lies a little off the terrain as written
    near edges; the start it solves from must stand on the terrain it sees (refinement
    starts from the true x0).
    """
    x = np.array(x0, dtype=float)
    feet = x[LAYOUT.foot_position].reshape(4, 3)
    shift = terrain.height(feet[:, 0], feet[:, 1]) - feet[:, 2]
    rows = np.arange(LAYOUT.foot_position.start, LAYOUT.foot_position.stop).reshape(4, 3)[:, 2]
    x[rows] += shift
    x[LAYOUT.base_position.start + 2] += shift.mean()
    return x


def discover(model: SRBModel, terrain: Terrain, x0: np.ndarray, goal: Goal,
             settings: DiscoverySettings, costs: CostSettings, solver: SolverSettings,
             seed: int = 0, problems: dict | None = None, progress=None,
             monitor: SolveMonitor | None = None) -> DiscoveryResult:
    """Initialization → preliminary sub-stage → main sub-stage (contact-weight continuation).

    ``problems`` caches built problems by structure key, so repeated calls reuse them;
    ``monitor`` hears the solver's iterations and its interruption.
    """
    problems = problems if problems is not None else {}
    stages: list[SolveStats] = []

    def problem(preliminary: bool, smoothing: float) -> DiscoveryProblem:
        smoothing = 0.0 if terrain.is_level else smoothing
        key = ("MD", preliminary, smoothing, goal.horizon, terrain.fingerprint(), settings, costs,
               solver)
        if key not in problems:
            if progress:
                progress(f"building MD {'preliminary' if preliminary else 'main'} problem")
            problems[key] = DiscoveryProblem(model, terrain, goal.horizon, settings, costs,
                                             solver, preliminary, smoothing)
            problems[key].fresh_build_time = problems[key].build_time
        else:
            problems[key].fresh_build_time = 0.0
        return problems[key]

    def task_of(stage: DiscoveryProblem) -> np.ndarray:
        """The start standing on the terrain the stage sees, the stage's task set."""
        start = x0 if terrain.is_level else standing_on(x0, stage.stage_terrain)
        stage.set_task(start, goal)
        return start

    smoothing = settings.terrain_smoothing
    preliminary = problem(True, smoothing[0])
    start = task_of(preliminary)
    guess = periodic_initial_guess(model, start, goal, preliminary.transcription.knot_times,
                                   settings, seed, preliminary.stage_terrain)
    if progress:
        progress("MD preliminary: solving")
    values, stats, _ = preliminary.solve("MD preliminary", preliminary.initial_values(guess),
                                         settings.w_contact[0], monitor=monitor)
    stats.build_time = preliminary.fresh_build_time
    stages.append(stats)

    multipliers = None
    for j, weight in enumerate(settings.w_contact):
        main = problem(False, smoothing[min(j + 1, len(smoothing) - 1)])
        task_of(main)
        if progress:
            progress(f"MD main: contact weight {weight:g}")
        sharpness = "" if terrain.is_level else f", σ={main.stage_terrain.smoothing:g}"
        values, stats, multipliers = main.solve(f"MD main (w_CP={weight:g}{sharpness})", values,
                                                weight, multipliers, warm=j > 0,
                                                intermediate=j < len(settings.w_contact) - 1,
                                                monitor=monitor)
        stats.build_time = main.fresh_build_time
        stages.append(stats)
    return DiscoveryResult(main.transcription.trajectory(values), stages)
