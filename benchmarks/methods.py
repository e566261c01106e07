"""The methods compared by the benchmark suite, on one model, grid, limits and initialization.

Every method returns a :class:`MethodRun`: a Plan on the refinement (MR) grid, or the error
that stopped it, the statistics of each solve and the wall time. All of them use the same
SRB model, the MR forward-Euler grid (``RefinementSettings.dt``), the same limits and the
same periodic initial guess (``periodic_initial_guess``, sampled on the MR grid where a
method has no discovery stage).

``pipeline``        the method: MD (soft contact, Hermite-Simpson) → MR (big-M modes) = ``ciplan.plan``
``posa``            contact-implicit TO in the style of Posa et al.: the MR transcription
                    without mode variables, complementarity imposed on the forces directly,
                    f̂_N·φ(k+1) ≤ ε and f̂_N·|v_T,j(k+1)| ≤ ε (f̂_N = f_N / m·g), ε continuation
``mr_periodic``     ablation: MR alone, started from the periodic guess (no discovery)
``md_only``         ablation: the MD solution sampled on the MR grid, checked strictly
``mr_no_modes``     ablation: MD → MR without the mode constraints of eq. (33)
``trot``            fixed-gait planner: MR with a given trot schedule (speed reference)

``md_only`` and ``mr_no_modes`` reuse the discovery solution of the ``pipeline`` run of the
same goal (the MD stage is deterministic for a seed), so the suite solves MD once per goal;
their reported MD times are those of that run.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field

import numpy as np

import ciplan
from ciplan.conditions import complementarity, conditions
from ciplan.contact import ContactConditions
from ciplan.discovery import discover
from ciplan.discovery.initialization import periodic_guess
from ciplan.goal import Goal
from ciplan.model.srb import (
    INPUT_LABELS,
    LAYOUT,
    STATE_LABELS,
    SRBModel,
    unpack_input,
    unpack_state,
)
from ciplan.pipeline import default_planner, discovery_contact
from ciplan.plan import Plan
from ciplan.refinement import refine
from ciplan.refinement.problem import add_dynamics_and_limits, add_kinematics_and_costs, step_count
from ciplan.robots import Robot, load_robot
from ciplan.settings import CostSettings, PlannerSettings, RefinementSettings, SolverSettings
from ciplan.solver import ipopt_options, warm_start_options
from ciplan.task import TaskParameters
from ciplan.terrain import FlatGround, Terrain
from ciplan.transcription.forward_euler import ForwardEuler
from ciplan.transcription.nlp import NLPBuilder

METHODS = ("pipeline", "posa", "mr_periodic", "md_only", "mr_no_modes", "trot")
DESCRIPTIONS = {
    "pipeline": "MD → MR (the method, ciplan.plan)",
    "posa": "Posa-style complementarity on forces, no modes, no MD",
    "mr_periodic": "MR alone from the periodic guess",
    "md_only": "MD alone, sampled on the MR grid",
    "mr_no_modes": "MD → MR without the mode constraints (33)",
    "trot": "MR with a fixed trot (speed reference)",
}
POSA_EPSILONS = (1e-1, 1e-3, 1e-6)
"""ε continuation of the Posa-style complementarity, in m·g·m and m·g·m/s (normalized force)."""


@dataclass
class MethodRun:
    method: str
    plan: Plan | None
    stages: list[dict] = field(default_factory=list)  # SolveStats.to_dict() + "stage"
    wall_time: float = 0.0
    error: str | None = None
    note: str = ""


# ---- helpers --------------------------------------------------------------------------------

def _plan_from_arrays(times, states, inputs, contact, robot: Robot, goal: Goal, terrain: Terrain,
                      stages: list[dict], settings: dict) -> Plan:
    return Plan(t=np.asarray(times), **unpack_state(np.asarray(states)),
                **unpack_input(np.asarray(inputs)), contact=np.asarray(contact, float),
                robot=robot.summary(), goal=goal.model_dump(), terrain=terrain.describe(),
                stages=stages, settings=settings)


class SampledTrajectory:
    """A trajectory given by samples (states at N+1 times, inputs at N), linearly interpolated.

    Has the ``state(t)`` / ``input(t)`` interface of ``transcription.splines.Trajectory``,
    so a discovery solution stored in a Plan (already on the MR grid) can start ``refine``.
    """

    def __init__(self, times: np.ndarray, states: np.ndarray, inputs: np.ndarray):
        self.times, self.states, self.inputs = np.asarray(times), np.asarray(states), np.asarray(inputs)

    def _interp(self, grid, values, t):
        t = np.atleast_1d(np.asarray(t, float))
        return np.stack([np.interp(t, grid, values[:, j]) for j in range(values.shape[1])], axis=1)

    def state(self, t):
        return self._interp(self.times, self.states, t)

    def input(self, t):
        return self._interp(self.times[:-1], self.inputs, t)


def discovery_of(plan: Plan) -> SampledTrajectory:
    """The MD solution stored in a pipeline plan, on the MR grid."""
    d = plan.discovery
    n1 = len(plan.t)
    states = np.concatenate([np.asarray(d[name]).reshape(n1, -1) for name in
                             ("base_position", "base_euler_zyx", "base_linear_velocity",
                              "base_angular_velocity", "foot_position", "foot_velocity")], axis=1)
    inputs = np.concatenate([np.asarray(d[name]).reshape(n1 - 1, -1)
                             for name in ("foot_force", "foot_acceleration")], axis=1)
    return SampledTrajectory(plan.t, states, inputs)


def _discovery_for(goal, robot, model, x0, terrain, settings: PlannerSettings, seed: int,
                   pipeline_plan: Plan | None):
    """MD stages, solution, contact pattern and MR grid: the pipeline run's when its plan came
    from MD → MR, else a fresh MD solve (a plan from the retry policy's fallback has none)."""
    if pipeline_plan is not None and pipeline_plan.discovery is not None:
        md_stages = [s for s in pipeline_plan.stages if s["stage"] == "MD"]
        return (md_stages, discovery_of(pipeline_plan), pipeline_plan.discovery["contact"],
                pipeline_plan.t)
    md = discover(model, terrain, x0, goal, settings.discovery, settings.costs, settings.solver, seed,
                  problems=_problems(robot))
    times = np.linspace(0.0, goal.horizon, step_count(goal.horizon, settings.refinement) + 1)
    return (_stage_dicts(md.stages, "MD"), md.trajectory,
            discovery_contact(md.trajectory, times, robot, settings), times)


def _stage_dicts(stats_list, stage: str) -> list[dict]:
    return [dict(s.to_dict(), stage=stage) for s in stats_list]


# ---- Posa-style contact-implicit TO ---------------------------------------------------------

class ComplementarityProblem:
    """The MR transcription (forward Euler, the same conditions and costs) with another
    condition set for contact: the gated contact conditions of MR replaced by
    complementarity on the forces (Posa et al. style),

        f̂_N(k) φ(k+1) ≤ ε,   f̂_N(k) v_T,j(k+1) ≤ ε,   −f̂_N(k) v_T,j(k+1) ≤ ε   (j = 1, 2)
        0 ≤ f_N ≤ f_N,max,   φ ≥ 0,   friction pyramid,   f̂_N = f_N / m·g

    built from the same registry entries (``ciplan.conditions``). No mode variables, hence
    no switch cost and no constraints on modes.
    """

    def __init__(self, model: SRBModel, terrain: Terrain, horizon: float,
                 settings: RefinementSettings, costs: CostSettings, solver: SolverSettings):
        start = time.perf_counter()
        robot = model.robot
        self.model, self.terrain = model, terrain
        N = step_count(horizon, settings)
        builder = NLPBuilder()
        self.builder = builder
        euler = ForwardEuler(builder, model.f_dt, N, horizon, STATE_LABELS, INPUT_LABELS)
        self.n_steps, self.dt, self.times = N, euler.dt, euler.times
        self.epsilon = builder.parameter("epsilon", 1, 1, POSA_EPSILONS[0])
        self.task = TaskParameters(builder, model, self.times[:-1])
        contact = ContactConditions(robot, terrain)
        registry = conditions(robot, terrain, contact)

        # the same dynamics, limits and friction as MR, without modes to gate them
        add_dynamics_and_limits(builder, registry, euler, gated=False)
        steps = euler.samples("sample")
        force = registry["normal_force_limit"]
        for name, short in (("no_penetration", "gap"), ("slip", "slip")):
            complementarity(builder, force, registry[name], steps, self.epsilon, robot.weight,
                            f"complementarity_{short}")
        add_kinematics_and_costs(builder, model, contact, registry, costs, euler, self.task)
        builder.build(ipopt_options(solver), expand=terrain.expandable)
        self.build_time = time.perf_counter() - start

    def set_task(self, x0: np.ndarray, goal: Goal) -> None:
        self.task.set(x0, goal, self.terrain)


def solve_posa(model, terrain, x0, goal, guess, settings: PlannerSettings, problems: dict,
               epsilons=POSA_EPSILONS):
    """ε continuation of the complementarity problem from the periodic guess; warm-started."""
    key = ("posa", goal.horizon, settings.refinement, settings.costs, settings.solver)
    fresh = key not in problems
    if fresh:
        problems[key] = ComplementarityProblem(model, terrain, goal.horizon, settings.refinement,
                                               settings.costs, settings.solver)
    problem = problems[key]
    problem.set_task(x0, goal)
    times = problem.times
    values = {"X": guess.state(times).T, "U": guess.input(times[:-1]).T}
    stages, multipliers = [], None
    for j, epsilon in enumerate(epsilons):
        problem.builder.set_parameter("epsilon", epsilon)
        overrides = warm_start_options(mu_init=1e-5) if j > 0 else None
        values, stats, multipliers = problem.builder.solve(
            f"Posa (ε={epsilon:g})", values, multipliers if j > 0 else None, overrides)
        stats.build_time = problem.build_time if (j == 0 and fresh) else 0.0
        stages.append(stats)
    return times, values["X"].T, values["U"].T, stages


# ---- the methods ----------------------------------------------------------------------------

def _setup(robot_name: str):
    robot = load_robot(robot_name)
    model = SRBModel(robot)
    return robot, model, model.nominal_state(), FlatGround()


def _problems(robot: Robot) -> dict:
    """The built problems of ciplan.plan's default Planner for this robot, shared by all
    methods."""
    return default_planner().problems.for_robot(robot)


def no_mode_constraints(settings: PlannerSettings) -> PlannerSettings:
    refinement = settings.refinement.model_copy(update={
        "stance_at_start": False, "stance_at_end": False, "min_feet_in_contact": 0,
        "min_phase_durations": False, "w_mode_switch": 0.0})
    return settings.model_copy(update={"refinement": refinement})


def run_method(method: str, goal: Goal, robot_name: str, settings: PlannerSettings, seed: int,
               pipeline_plan: Plan | None = None) -> MethodRun:
    """Run one method on one goal; errors are caught and reported in the result."""
    started = time.perf_counter()
    try:
        run = _run(method, goal, robot_name, settings, seed, pipeline_plan)
    except Exception as error:  # noqa: BLE001 - a benchmark reports every failure and goes on
        run = MethodRun(method, None, error=f"{type(error).__name__}: {error}",
                        note=traceback.format_exc(limit=3))
    run.wall_time = time.perf_counter() - started + run.wall_time
    return run


def _run(method, goal, robot_name, settings, seed, pipeline_plan) -> MethodRun:
    robot, model, x0, terrain = _setup(robot_name)
    meta = {**settings.model_dump(mode="json"), "seed": seed, "method": method}
    if method == "pipeline":
        plan = ciplan.plan(goal, robot=robot, config=settings, seed=seed)
        return MethodRun(method, plan, list(plan.stages))
    if method == "trot":
        plan = ciplan.plan(goal, robot=robot, config=settings, seed=seed, gait="trot")
        return MethodRun(method, plan, list(plan.stages))
    if method in ("md_only", "mr_no_modes"):
        md_stages, discovery, md_contact, times = _discovery_for(
            goal, robot, model, x0, terrain, settings, seed, pipeline_plan)
        md_time = sum(s["build_time"] + s["solve_time"] for s in md_stages)
        if method == "md_only":
            plan = _plan_from_arrays(times, discovery.state(times), discovery.input(times[:-1]),
                                     md_contact, robot, goal, terrain, md_stages, meta)
            return MethodRun(method, plan, md_stages, wall_time=md_time,
                             note="MD solution of the pipeline run, sampled on the MR grid")
        variant = no_mode_constraints(settings)
        mr = refine(model, terrain, x0, goal, discovery, variant.refinement, variant.costs,
                    variant.solver, problems=_problems(robot))
        stages = md_stages + _stage_dicts(mr.stages, "MR")
        plan = _plan_from_arrays(mr.times, mr.states, mr.inputs, mr.modes, robot, goal, terrain,
                                 stages, meta)
        return MethodRun(method, plan, stages, wall_time=md_time,
                         note="MD of the pipeline run (its time included)")
    guess = periodic_guess(model, x0, goal, settings.discovery, seed)
    if method == "mr_periodic":
        mr = refine(model, terrain, x0, goal, guess, settings.refinement, settings.costs,
                    settings.solver, problems=_problems(robot))
        stages = _stage_dicts(mr.stages, "MR")
        plan = _plan_from_arrays(mr.times, mr.states, mr.inputs, mr.modes, robot, goal, terrain,
                                 stages, meta)
        return MethodRun(method, plan, stages)
    if method == "posa":
        times, states, inputs, stats = solve_posa(model, terrain, x0, goal, guess, settings,
                                                  _problems(robot))
        stages = _stage_dicts(stats, "Posa")
        forces = inputs[:, LAYOUT.foot_force].reshape(-1, 4, 3)[..., 2]
        contact = (forces > 1e-3 * robot.weight).astype(float)  # the verifier's "loaded"
        plan = _plan_from_arrays(times, states, inputs, contact, robot, goal, terrain, stages, meta)
        return MethodRun(method, plan, stages)
    raise ValueError(f"unknown method '{method}'; known: {', '.join(METHODS)}")
