"""goal → Plan: the continuation MD preliminary → MD main → MR, with progress and timing.

A :class:`Planner` holds what lasts from one plan to the next (the built problems, the
progress listeners, the interrupt flag); ``plan(goal, robot, ...)`` is the convenience that
uses the default one. Planning validates the input, rejects plainly unreachable goals before any
solve, runs the stages, verifies the result once with the independent verifier and returns a
Plan whose ``status`` is exactly the verdict ("verified" when ``verify(plan).passed``, else
"failed_verification") and whose ``verification`` holds the report (``to_dict``).

Retry policy (``retry_schedule``): when the plan fails verification, the refinement runs
again from the periodic guess itself (no discovery), then the whole continuation with the
next seeds of the initial-guess noise (the discovered gait is path dependent), at most
``solver.retries`` extra attempts (default 1); off level ground a fixed trot (MR alone) is
the last attempt (``solver.terrain_fallback_gait``). The verdict always comes from the verifier;
the plan records which attempt and start produced it (``settings.attempt``/``start``), and
every attempt's stages and verdict (``Plan.attempts``). The discovery solution is
stored in the plan, sampled on the refinement grid, for comparison (the paper's Fig. 4).
"""

from __future__ import annotations

import contextlib
import functools
import logging
import signal
import sys
import threading
import time
from collections.abc import Callable

import numpy as np

from ciplan.discovery import discover
from ciplan.discovery.initialization import periodic_guess
from ciplan.errors import InputError, UnreachableGoalError
from ciplan.goal import Goal, make_goal
from ciplan.model.srb import LAYOUT, SRBModel, unpack_input, unpack_state
from ciplan.plan import Plan
from ciplan.reachability import check_feet_keep_up
from ciplan.refinement import refine
from ciplan.refinement.modes import trot_schedule
from ciplan.refinement.problem import check_joint_torque_model, step_count
from ciplan.robots import Robot, load_robot
from ciplan.settings import PlannerSettings, RefinementSettings, load_settings
from ciplan.terrain import Terrain, load_terrain
from ciplan.terrain.support import DETOUR, unsupported_point
from ciplan.transcription.nlp import SolveMonitor

logger = logging.getLogger("ciplan")
"""Progress of the Python API (INFO: stages and retries)."""

def check_reachable(robot: Robot, goal: Goal, terrain: Terrain | None = None,
                    settings: RefinementSettings | None = None) -> None:
    """Reject goals that no plan can reach, before any solve: the feet, moving only in swing
    at their per-axis speed limit, must be able to carry the robot to the goal's stance in
    the horizon (``ciplan.reachability``, a proven necessary condition on MR's grid)."""
    check_feet_keep_up(robot, goal, load_terrain(terrain),
                       RefinementSettings() if settings is None else settings)


def check_supported(robot: Robot, goal: Goal, terrain: Terrain) -> None:
    """Reject a task whose way crosses terrain that no stance can stand on (``terrain.support``)."""
    point = unsupported_point(terrain, robot, (0.0, 0.0), (goal.x, goal.y))
    if point is not None:
        raise UnreachableGoalError(
            f"no stance can carry {robot.name} near ({point[0]:.2f}, {point[1]:.2f}) m on terrain "
            f"'{terrain.name}' (even {DETOUR:g} m to either side): the ground there is steeper "
            f"than the friction cone (μ = {robot.mu:g}) with nothing to brace against, so no "
            "plan exists")


FIXED_GAITS = ("trot",)


def fixed_gait(name: str, robot: Robot, horizon: float, settings: PlannerSettings) -> np.ndarray:
    """Modes (N, 4) of a named gait on the refinement grid of ``horizon``."""
    if name not in FIXED_GAITS:
        raise InputError(f"unknown gait '{name}'; known: discover, {', '.join(FIXED_GAITS)}")
    n_steps = step_count(horizon, settings.refinement)
    return trot_schedule(n_steps, horizon / n_steps, robot)


def plan(goal: Goal | tuple = (1.0, 0.0, 0.0), robot: str | Robot = "anymal_c",
         horizon: float | None = None, config: PlannerSettings | str | None = None,
         seed: int = 0, terrain: Terrain | str | None = None, modes: np.ndarray | None = None,
         gait: str = "discover", progress: Callable[[str], None] | bool = True) -> Plan:
    """Plan a motion to ``goal`` = Goal or (x, y[, yaw]) with yaw in rad (None: free yaw).

    ``gait`` "discover" runs the method; a named fixed gait ("trot") or explicit ``modes``
    (N, 4) on the refinement grid fix the contact schedule and skip discovery (MR alone is
    then a fixed-gait planner). ``terrain`` is a Terrain, a built-in name or a TOML file
    (None: flat ground); the robot starts standing on it at the origin, facing +x.

    ``progress``: True (default) reports each stage and retry as an INFO record of the
    ``logging`` logger "ciplan", printed on stderr when logging is not configured (so a
    script or a notebook shows it); False is silent; a function is called with each
    message instead. The planner is the default one (its problems live as long as the
    process); a :class:`Planner` of one's own keeps them apart.
    """
    planner = default_planner()
    if progress is not True:
        planner = Planner(progress=progress, problems=planner.problems)
    return planner.plan(goal, robot, horizon, config, seed, terrain, modes, gait)


def _attempt_record(attempt: int, start: str, seed: int, result: Plan) -> dict:
    """What one attempt did and why it passed or failed, for the plan's ``attempts`` list."""
    verification = result.verification or {}
    return {"attempt": attempt, "start": start, "seed": seed, "status": result.status,
            "verdict": verification.get("summary"),
            "failed_checks": [check for check in verification.get("checks", [])
                              if not check.get("passed")],
            "wall_time": result.settings["wall_time"], "stages": result.stages}


def attempt_failures(record: dict) -> list[str]:
    """Why an attempt (an entry of ``Plan.attempts``) failed: one phrase per failed check."""
    return [f"{check['name']} {check['value']:.2g} {check['unit']} at {check['where']}"
            for check in record.get("failed_checks", [])]


def progress_reporter(progress: Callable[[str], None] | bool | None):
    """The function that reports progress messages (see :func:`plan`), or None (silent)."""
    if callable(progress):
        return progress
    if not progress:
        return None

    def report(message: str) -> None:
        logger.info(message)
        if not logger.hasHandlers():  # logging is not set up: show it anyway
            print(f"ciplan: {message}", file=sys.stderr, flush=True)

    return report


def retry_schedule(seed: int, retries: int, fallback_gait: str = "none"
                   ) -> list[tuple[str, int]]:
    """The attempts (start, seed): MD → MR first; then MR from the periodic guess; then MD → MR
    with the next seeds; then, if ``fallback_gait`` is a fixed gait, MR alone with it. The
    periodic start skips discovery: it is the fallback that measured more robust on goals
    where MR could not repair the discovered gait (benchmarks/README.md).
    """
    schedule = [("discovery", seed)]
    if retries >= 1:
        schedule.append(("periodic", seed))
    schedule += [("discovery", seed + k) for k in range(1, retries)]
    if fallback_gait != "none":
        schedule.append((fallback_gait, seed))
    return schedule


def discovery_contact(discovery, times: np.ndarray, robot: Robot,
                      settings: PlannerSettings) -> np.ndarray:
    """The MD contact pattern (N, 4) on the grid ``times``: 1 where the normal force at the
    start of an interval exceeds ``refinement.mode_init_threshold``·m·g, else 0."""
    forces = discovery.input(times[:-1])[:, LAYOUT.foot_force].reshape(-1, 4, 3)[..., 2]
    return (forces > settings.refinement.mode_init_threshold * robot.weight).astype(float)


class ProblemCache:
    """Built CasADi problems by robot, then by the stages' structure keys (terrain, horizon,
    settings): one build of a structure serves every later goal of it. ``lock``: one plan at
    a time uses the cache (a built problem is not safe to share between threads)."""

    def __init__(self):
        self._by_robot: dict[str, dict] = {}
        self.lock = threading.Lock()

    def for_robot(self, robot: Robot) -> dict:
        """The problems of one robot, by the stages' structure keys."""
        return self._by_robot.setdefault(robot.model_dump_json(), {})

    def __len__(self) -> int:
        """The number of problems built so far."""
        return sum(len(problems) for problems in self._by_robot.values())


class Planner:
    """Plans goals: owns the problem cache, the progress listeners and the interrupt flag.

    ``progress``: True reports each stage and retry as an INFO record of the ``logging``
    logger "ciplan", printed on stderr when logging is not configured (so a script or a
    notebook shows it); False or None is silent; a function is called with each message
    instead. ``iterations(solve, iteration, objective, infeasibility)`` hears IPOPT during a
    solve. Ctrl-C has one mechanism: while the planner runs in the main thread its SIGINT
    handler sets ``monitor.interrupted`` and raises KeyboardInterrupt; a solve that CasADi
    stopped quietly raises it again (see ``SolveMonitor``), so an interrupted plan never goes
    on to its next stage. Planners may share one ``problems`` cache.
    """

    def __init__(self, progress: Callable[[str], None] | bool | None = None,
                 iterations: Callable[[str, int, float, float], None] | None = None,
                 problems: ProblemCache | None = None):
        self.progress = progress_reporter(progress)
        self.monitor = SolveMonitor(listener=iterations)
        self.problems = problems if problems is not None else ProblemCache()

    @property
    def interrupted(self) -> bool:
        """True when Ctrl-C stopped the last plan."""
        return self.monitor.interrupted.is_set()

    @contextlib.contextmanager
    def _interruptible(self):
        self.monitor.interrupted.clear()
        previous = signal.getsignal(signal.SIGINT)
        if threading.current_thread() is not threading.main_thread() or previous is signal.SIG_IGN:
            yield
            return

        def handler(signum, frame):
            self.monitor.interrupted.set()
            raise KeyboardInterrupt

        signal.signal(signal.SIGINT, handler)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)

    def plan(self, goal: Goal | tuple = (1.0, 0.0, 0.0), robot: str | Robot = "anymal_c",
             horizon: float | None = None, config: PlannerSettings | str | None = None,
             seed: int = 0, terrain: Terrain | str | None = None,
             modes: np.ndarray | None = None, gait: str = "discover") -> Plan:
        """Plan a motion to ``goal`` = Goal or (x, y[, yaw]) with yaw in rad (None: free yaw).

        ``gait`` "discover" runs the method; a named fixed gait ("trot") or explicit
        ``modes`` (N, 4) on the refinement grid fix the contact schedule and skip discovery
        (MR alone is then a fixed-gait planner). ``terrain`` is a Terrain, a built-in name or
        a TOML file (None: flat ground); the robot starts standing on it at the origin,
        facing +x. The plan's status is the verifier's verdict.
        """
        progress = self.progress
        robot = load_robot(robot)
        if not isinstance(goal, Goal):
            values = tuple(goal)
            if not 2 <= len(values) <= 3:
                raise InputError(f"goal must be (x, y) or (x, y, yaw), got {values!r}")
            goal = make_goal(*values[:2], values[2] if len(values) == 3 else None,
                             horizon=2.0 if horizon is None else horizon)
        elif horizon is not None:
            goal = goal.model_copy(update={"horizon": horizon})
        if not isinstance(seed, int) or seed < 0:
            raise InputError(f"seed must be a non-negative integer, got {seed!r}")
        settings = config if isinstance(config, PlannerSettings) else load_settings(config)
        terrain = load_terrain(terrain)
        check_reachable(robot, goal, terrain, settings.refinement)
        check_supported(robot, goal, terrain)
        check_joint_torque_model(robot, terrain, settings.refinement)
        if modes is None and gait != "discover":
            modes = fixed_gait(gait, robot, goal.horizon, settings)
        model = SRBModel(robot)
        started = time.perf_counter()
        fallback = "none" if terrain.is_level else settings.solver.terrain_fallback_gait
        schedule = (retry_schedule(seed, settings.solver.retries, fallback)
                    if modes is None else [("fixed_gait", seed)])
        attempts = []
        with self.problems.lock, self._interruptible():
            for attempt, (start, attempt_seed) in enumerate(schedule):
                if attempt and progress:
                    progress(f"retry {attempt}/{len(schedule) - 1}: the plan failed "
                             f"verification ({'; '.join(attempt_failures(attempts[-1]))}); now "
                             f"{start} start, seed {attempt_seed}")
                gait_modes = (fixed_gait(start, robot, goal.horizon, settings)
                              if start in FIXED_GAITS else modes)
                result = self._plan_once(model, goal, settings, attempt_seed, terrain,
                                         gait_modes, start)
                result.settings.update(wall_time=time.perf_counter() - started,
                                       attempt=attempt, start=start)
                attempts.append(_attempt_record(attempt, start, attempt_seed, result))
                if result.status == "verified":
                    break
        result.attempts = attempts
        return result

    def _plan_once(self, model: SRBModel, goal: Goal, settings: PlannerSettings, seed: int,
                   terrain: Terrain, modes: np.ndarray | None, start: str) -> Plan:
        """One run of the continuation, verified (status "verified" or "failed_verification").

        ``start`` "discovery": MD → MR (the method); "periodic": MR from the periodic guess;
        "fixed_gait" or a gait's name ("trot"): MR with the given modes, from the periodic
        guess.
        """
        robot, progress, monitor = model.robot, self.progress, self.monitor
        x0 = model.nominal_state(terrain=terrain)
        cache = self.problems.for_robot(robot)
        started = time.perf_counter()

        discovery = None
        stages = []
        if modes is None and start == "discovery":
            md = discover(model, terrain, x0, goal, settings.discovery, settings.costs, settings.solver,
                          seed, problems=cache, progress=progress, monitor=monitor)
            discovery = md.trajectory
            stages += [dict(s.to_dict(), stage="MD") for s in md.stages]
            start_trajectory = discovery
        else:  # the periodic fallback and a fixed gait (base interpolated to the goal)
            start_trajectory = periodic_guess(model, x0, goal, settings.discovery, seed, terrain)
        mr = refine(model, terrain, x0, goal, start_trajectory, settings.refinement,
                    settings.costs, settings.solver, problems=cache, given_modes=modes,
                    progress=progress, monitor=monitor)
        stages += [dict(s.to_dict(), stage="MR") for s in mr.stages]

        discovery_arrays = None
        if discovery is not None:
            discovery_arrays = {**unpack_state(discovery.state(mr.times)),
                                **unpack_input(discovery.input(mr.times[:-1])),
                                "contact": discovery_contact(discovery, mr.times, robot, settings)}
        result = Plan(
            t=mr.times, **unpack_state(mr.states), **unpack_input(mr.inputs), contact=mr.modes,
            robot=robot.summary(), goal=goal.model_dump(), terrain=terrain.describe(),
            stages=stages, settings={**settings.model_dump(mode="json"), "seed": seed,
                                     "wall_time": time.perf_counter() - started},
            discovery=discovery_arrays)
        from ciplan.verify import verify

        report = verify(result)  # the single judge, run once: callers reuse plan.verification
        result.status = "verified" if report.passed else "failed_verification"
        result.verification = report.to_dict()
        return result


@functools.cache
def default_planner() -> Planner:
    """The Planner behind :func:`plan` (progress to the "ciplan" logger); its problem cache
    lives as long as the process (each batch worker's too)."""
    return Planner(progress=True)
