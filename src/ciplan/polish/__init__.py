"""Polishing on the full robot (the paper's Sec. V-C): ``polish_plan(plan) -> Plan``.

An SRB plan (from MD → MR) is re-optimized on the robot's URDF with its contact schedule
fixed: full kinematics and rigid-body dynamics, RK4, multiple shooting, solved by IPOPT
(:mod:`ciplan.polish.problem`; docs/polish.md says why not SQP). The result is a plan with
joint trajectories and torques (plan format version 2) whose base, feet, forces and contact
are those of the polished motion. Needs the ``sim`` extra (pinocchio, example-robot-data,
and MuJoCo, whose model reading the polish shares).
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ciplan.errors import InputError
from ciplan.polish.edges import EdgeGuard
from ciplan.polish.problem import PolishProblem, PolishSettings, Schedule

STANCE_THRESHOLD = 0.5
"""A foot is in stance on an interval when the plan's contact mode exceeds this."""


def _import_model():
    try:
        import pinocchio  # noqa: F401

        from ciplan.polish.model import SymbolicRobot, full_robot
    except ImportError:
        raise InputError("polishing needs pinocchio and example-robot-data: "
                         "pip install 'ciplan[sim]'") from None
    return SymbolicRobot, full_robot


def polish_plan(plan, settings: PolishSettings | None = None):
    """The plan polished on the full robot (a new Plan; `plan` is not changed).

    The returned plan's ``stages`` gain a ``polish`` entry (solver status, iterations, time);
    its status is ``unverified`` until the verifier runs.
    """
    settings = settings or PolishSettings()
    start = time.perf_counter()
    problem, symbolic, edges = polishing_problems(plan, settings)
    stance = plan.contact > STANCE_THRESHOLD
    solution, substeps, solves = solve_to_integration_tolerance(
        problem, symbolic, float(plan.dt[0]), settings, edges)
    if not solution.stats["success"] and settings.stance_force_fraction > 0:
        # the loaded stance feet can be out of reach within the torque limits (measured on
        # c_backward_1m_3s, docs/polish.md): polished without that bound instead
        settings = replace(settings, stance_force_fraction=0.0)
        solution, substeps, more = solve_to_integration_tolerance(
            problem, symbolic, float(plan.dt[0]), settings, edges)
        solves += more
    stats = solution.stats | {
        "stage": "polish", "wall_time": time.perf_counter() - start,
        "settings": settings.to_dict(), "rk4_substeps": substeps, "solves": solves,
        "iterations": sum(entry["iterations"] for entry in solves)}
    return polished_plan(plan, symbolic, solution, stance, stats)


def polishing_problems(plan, settings: PolishSettings):
    """(problem, symbolic robot, edges) of an SRB plan: ``problem(substeps, settings,
    edge_cuts)`` builds its polishing problem (:class:`PolishProblem`) with that many RK4
    substeps; ``edges`` is the plan's :class:`EdgeGuard` on terrain that is not level, else
    None."""
    from ciplan.polish.seed import seed_from_plan
    from ciplan.sim.model import load_models
    from ciplan.terrain import terrain_from_description

    if plan.polished:
        raise InputError("the plan is already polished; polish its SRB plan instead")
    if not np.allclose(plan.dt, plan.dt[0], rtol=1e-9):
        raise InputError("polishing needs a uniform time grid")
    name = (plan.robot or {}).get("name")
    if not name:
        raise InputError("the plan names no robot; polishing needs the robot's URDF")
    symbolic_robot, full_robot = _import_model()
    robot = full_robot(plan.robot)  # the plan's own robot entry, as the simulation builds it
    terrain = terrain_from_description(plan.terrain)
    symbolic = symbolic_robot(robot, terrain)  # its feet where the spheres touch the terrain
    models = load_models(plan.robot)
    stance = plan.contact > STANCE_THRESHOLD
    schedule = Schedule.from_plan(stance, plan.foot_position)
    seed = seed_from_plan(plan, models, symbolic, schedule, settings.swing_clearance)

    def problem(substeps: int, settings: PolishSettings, edge_cuts=None) -> PolishProblem:
        return PolishProblem(symbolic, seed, schedule, float(plan.dt[0]),
                             float(plan.robot["mu"]), terrain, plan.goal or {},
                             replace(settings, rk4_substeps=substeps), edge_cuts)

    edges = None if terrain.is_level else EdgeGuard(terrain, symbolic, stance)
    return problem, symbolic, edges


def solve_to_integration_tolerance(problem, symbolic, dt: float, settings: PolishSettings,
                                   edges=None):
    """(solution, its substeps, solves): the polish solved with ``settings.rk4_substeps``
    (with ``settings.coarse_rk4_substeps``, started from the solution of that coarser
    problem when it succeeds), then again, from the solution, with more substeps while its
    integration error exceeds the settings' tolerance (:mod:`ciplan.polish.accuracy`). With
    ``edges`` (:class:`ciplan.polish.edges.EdgeGuard`, on terrain that is not level), a
    solution whose swing feet's chords between its states dip through an edge is first
    solved again with the same substeps and those crossings cut (at most ``MAX_CUT_ROUNDS``
    times; the cuts stay for the solves after). ``problem(substeps, settings, edge_cuts)``
    builds the problem. A re-solve that does not succeed leaves the solution before it.
    Each solve's entry: substeps, status, iterations, cuts and the largest integration
    error (positions m or rad, velocities m/s or rad/s).
    """
    from ciplan.polish.accuracy import (forward_dynamics, integration_error, substep_states,
                                        substeps_for)
    from ciplan.polish.edges import MAX_CUT_ROUNDS

    dynamics = forward_dynamics(symbolic, settings.stance_contact)
    tolerance = np.array([settings.integration_tolerance_position,
                          settings.integration_tolerance_velocity])
    substeps, solves, best = settings.rk4_substeps, [], None
    held, cut_rounds = [], 0

    def solved(current, start, cuts):
        solution = current.solve(**start)
        error = integration_error(dynamics, solution.q, solution.qd, solution.torque,
                                  current.contact_inputs(solution), dt,
                                  current.substeps).max(axis=0)
        solves.append({"rk4_substeps": current.substeps,
                       "stance_force_fraction": settings.stance_force_fraction,
                       "edge_cuts": len(cuts),
                       "return_status": solution.stats["return_status"],
                       "iterations": solution.stats["iterations"],
                       "build_time": solution.stats["build_time"],
                       "integration_error": error.tolist()})
        return solution, error

    def warm(current, solution):
        if not settings.warm_start_duals:
            return {"initial": current.guess_from(solution, dynamics)}
        initial, multipliers = current.warm_start_from(solution, dynamics)
        return {"initial": initial, "multipliers": multipliers}

    current, start = problem(substeps, settings), {}
    if 0 < settings.coarse_rk4_substeps < substeps:
        coarse, _ = solved(problem(settings.coarse_rk4_substeps, settings), {}, {})
        if coarse.stats["success"]:
            start = warm(current, coarse)
    cuts = {}
    while True:
        solution, error = solved(current, start, cuts)
        if not solution.stats["success"]:
            return (*(best or (solution, substeps)), solves)
        best = solution, substeps
        dips = [] if edges is None else [crossing for crossing in
                                         edges.dips(solution.states, substeps)
                                         if crossing not in held]
        if dips and cut_rounds < MAX_CUT_ROUNDS:
            held, cut_rounds = held + dips, cut_rounds + 1
        elif np.all(error <= tolerance) or substeps >= settings.max_rk4_substeps:
            return (*best, solves)
        else:
            substeps = min(substeps_for(error, tolerance, substeps), settings.max_rk4_substeps)
        if held:  # cut at the chords of the path the next solve starts from
            states, _, _ = substep_states(dynamics, solution.q, solution.qd, solution.torque,
                                          current.contact_inputs(solution), dt, substeps)
            cuts = edges.slots(states, held, substeps)
        current = problem(substeps, settings, cuts)
        start = warm(current, solution)


def polished_plan(plan, symbolic, solution, stance: np.ndarray, stats: dict):
    """The Plan of a polishing solution (base = whole-body CoM, feet from the joints)."""
    from ciplan.polish.model import euler_rate_to_world_angular_velocity

    n = plan.n_intervals
    q, qd = solution.q, solution.qd
    feet = np.array(symbolic.feet.map(n + 1)(q.T)).reshape(3, n + 1, 4).transpose(1, 2, 0)
    feet_velocity = np.array(symbolic.feet_velocity.map(n + 1)(q.T, qd.T)).reshape(
        3, n + 1, 4).transpose(1, 2, 0)
    com = np.array(symbolic.com.map(n + 1)(q.T)).T
    com_velocity = np.array(symbolic.com_velocity.map(n + 1)(q.T, qd.T)).T
    omega = np.array([np.asarray(euler_rate_to_world_angular_velocity(q[k, 3:6])) @ qd[k, 3:6]
                      for k in range(n + 1)])
    return replace(
        plan, base_position=com, base_euler_zyx=q[:, 3:6].copy(),
        base_linear_velocity=com_velocity, base_angular_velocity=omega,
        foot_position=feet, foot_velocity=feet_velocity, foot_force=solution.force.copy(),
        foot_acceleration=np.diff(feet_velocity, axis=0) / plan.dt[:, None, None],
        contact=stance.astype(float), status="unverified", integrator="rk4_full_robot",
        stages=list(plan.stages) + [stats], verification=None, discovery=None,
        joint_names=list(symbolic.robot.joint_names), joint_position=q[:, 6:].copy(),
        joint_velocity=qd[:, 6:].copy(), joint_torque=solution.torque.copy())


__all__ = ["PolishSettings", "polish_plan"]
