"""The checks of the verifier, each recomputed from the plan's arrays with its own NumPy code.

The verifier shares no constraint code with the optimizer: it uses only the SRB dynamics
function and the nominal stance of the robot (``ciplan.model``, ``ciplan.robots``), the
terrain's height and contact frame (``ciplan.terrain``) and the plan file (``ciplan.plan``).

Conventions (time-stepping, as the optimizer's eqs. 24-29): input k (forces, foot
accelerations, mode z(k)) acts on [t_k, t_k+1); a foot loaded in interval k must be on the
ground and at rest at the *end* of the interval, sample k+1. In ``CheckResult.where``, ``k``
is the interval index (and t its start) for input-side checks (dynamics, contact, friction,
forces, modes) and the sample index for state-side checks (penetration, foot speed,
kinematic box, initial state, goal). The gap is vertical, φ = r_z − h(r_x, r_y); forces and
velocities are decomposed in the terrain's contact frame (rows t1, t2, n).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ciplan.errors import InputError, PlanFileError
from ciplan.robots import FOOT_NAMES, Robot, load_robot, robot_from_dict
from ciplan.verify.gait import gait_ascii, gait_statistics, interior_phases
from ciplan.verify.report import CheckResult, Tolerances, VerificationReport

if TYPE_CHECKING:
    from ciplan.plan import Plan
    from ciplan.terrain import Terrain

SUPPORTED_INTEGRATORS = ("forward_euler",)
STATE_ENTRY_NAMES = (
    [f"base_position {axis}" for axis in "xyz"]
    + [f"base_euler_zyx {angle}" for angle in ("yaw", "pitch", "roll")]
    + [f"base_linear_velocity {axis}" for axis in "xyz"]
    + [f"base_angular_velocity {axis}" for axis in "xyz"]
    + [f"{foot} foot_position {axis}" for foot in FOOT_NAMES for axis in "xyz"]
    + [f"{foot} foot_velocity {axis}" for foot in FOOT_NAMES for axis in "xyz"])
"""Names of the 36 state entries in the model's layout (the plan's ``states()``)."""


# --- inputs --------------------------------------------------------------------------------

def resolve_robot(robot: Robot | Mapping | str) -> Robot:
    """A Robot from a Robot, a plan's robot dict (full parameters, or just a shipped name)."""
    if isinstance(robot, Robot):
        return robot
    if isinstance(robot, Mapping):
        if not robot:
            raise InputError("the plan has no robot description")
        try:
            return robot_from_dict(dict(robot), "plan robot")
        except InputError:
            if "name" in robot and len(robot) == 1:
                return load_robot(robot["name"])
            raise
    return load_robot(robot)


def resolve_terrain(terrain: Terrain | Mapping | None) -> Terrain:
    from ciplan.terrain import Terrain, terrain_from_description

    if isinstance(terrain, Terrain):
        return terrain
    return terrain_from_description(dict(terrain) if terrain else None)


def _field(arrays, name: str) -> np.ndarray:
    value = arrays[name] if isinstance(arrays, Mapping) else getattr(arrays, name)
    return np.asarray(value, dtype=float)


# --- geometry (own NumPy code) -------------------------------------------------------------

def terrain_gap(terrain: Terrain, positions: np.ndarray) -> np.ndarray:
    """Vertical gap φ = r_z − h(r_x, r_y) at points (..., 3) -> (...), m."""
    height = np.asarray(terrain.height(positions[..., 0], positions[..., 1]), dtype=float)
    return positions[..., 2] - np.broadcast_to(height, positions.shape[:-1])


def in_contact_frame(terrain: Terrain, positions: np.ndarray, vectors: np.ndarray):
    """(normal component (...), tangential components (..., 2)) of vectors (..., 3) at points
    (..., 3): n·v and (t1·v, t2·v) with the frame rows t1, t2, n of ``terrain.frame``."""
    frame = np.asarray(terrain.frame(positions[..., 0], positions[..., 1]), dtype=float)
    frame = np.broadcast_to(frame, positions.shape[:-1] + (3, 3))
    components = np.einsum("...ij,...j->...i", frame, vectors)
    return components[..., 2], components[..., :2]


def rotation_zyx(euler_zyx: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for angles (..., 3) -> (..., 3, 3)."""
    yaw, pitch, roll = (euler_zyx[..., i] for i in range(3))
    one, zero = np.ones_like(yaw), np.zeros_like(yaw)

    def stack(rows):
        return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)

    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    rz = stack([[cy, -sy, zero], [sy, cy, zero], [zero, zero, one]])
    ry = stack([[cp, zero, sp], [zero, one, zero], [-sp, zero, cp]])
    rx = stack([[one, zero, zero], [zero, cr, -sr], [zero, sr, cr]])
    return rz @ ry @ rx


def wrap_angle(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def standing_state(robot: Robot, terrain: Terrain, x: float, y: float, yaw: float) -> np.ndarray:
    """The robot standing at rest at (x, y) with heading yaw, (36,) in the plan's layout: feet
    at their nominal stance, on the terrain; base at its nominal height above their mean
    height, pitched and rolled as the least-squares plane through them; every velocity zero."""
    heading = rotation_zyx(np.array([yaw, 0.0, 0.0]))
    feet = np.array([x, y, 0.0]) + robot.nominal_feet @ heading.T
    feet[:, 2] = np.asarray(terrain.height(feet[:, 0], feet[:, 1]), dtype=float)
    base = np.array([x, y, feet[:, 2].mean() + robot.nominal_base_height])
    # plane z = a + g·(p − p̄) through the feet; its normal in the heading frame gives the tilt
    design = np.column_stack([feet[:, :2] - feet[:, :2].mean(axis=0), np.ones(4)])
    gradient = np.linalg.lstsq(design, feet[:, 2], rcond=None)[0][:2]
    slope_ahead = gradient @ heading[:2, 0]
    slope_left = gradient @ heading[:2, 1]
    normal = np.array([-slope_ahead, -slope_left, 1.0])
    normal /= np.linalg.norm(normal)
    pitch, roll = np.arctan2(normal[0], normal[2]), -np.arcsin(normal[1])
    return np.concatenate([base, [yaw, pitch, roll], np.zeros(6), feet.ravel(), np.zeros(12)])


# --- per-step arrays -----------------------------------------------------------------------

def complementarity_products(arrays, robot=None, terrain=None,
                             tolerances: Tolerances | None = None) -> dict[str, np.ndarray]:
    """Per-step complementarity quantities of a plan or of its ``plan.discovery`` arrays.

    ``arrays`` is a Plan or a mapping with ``foot_position`` and ``foot_velocity`` (N+1, 4, 3)
    and ``foot_force`` (N, 4, 3) (the field names of the plan file). ``robot`` and
    ``terrain`` default to the plan's own when ``arrays`` is a Plan (flat ground otherwise).
    With N forces and N+1 samples the time-stepping rule pairs force k with the foot state
    at sample k+1; if the forces have as many rows as the states they are paired sample by
    sample. Returns (N, 4) arrays:

        normal_force      f_N, N
        gap               φ at the paired sample, m
        tangential_speed  ‖v_T‖ at the paired sample, m/s
        force_gap         f_N · φ, N·m
        force_slip        f_N · ‖v_T‖, N·m/s
        loaded            f_N > loaded_force_fraction · m·g (bool)
    """
    tolerances = tolerances or Tolerances()
    if robot is None:
        robot = getattr(arrays, "robot", None)
        if robot is None:
            raise InputError("complementarity_products: a robot is needed for mapping input")
    robot = resolve_robot(robot)
    if terrain is None:
        terrain = getattr(arrays, "terrain", None)
    terrain = resolve_terrain(terrain)
    positions = _field(arrays, "foot_position")
    velocities = _field(arrays, "foot_velocity")
    forces = _field(arrays, "foot_force")
    if len(forces) == len(positions) - 1:
        positions, velocities = positions[1:], velocities[1:]
    elif len(forces) != len(positions):
        raise InputError(f"complementarity_products: {len(forces)} force samples do not match "
                         f"{len(positions)} state samples")
    normal_force, _ = in_contact_frame(terrain, positions, forces)
    gap = terrain_gap(terrain, positions)
    _, tangential = in_contact_frame(terrain, positions, velocities)
    speed = np.linalg.norm(tangential, axis=-1)
    return {"normal_force": normal_force, "gap": gap, "tangential_speed": speed,
            "force_gap": normal_force * gap, "force_slip": normal_force * speed,
            "loaded": normal_force > tolerances.loaded_force_fraction * robot.weight}


# --- bookkeeping of the checks -------------------------------------------------------------

def _worst(values: np.ndarray, mask: np.ndarray | None = None):
    """(max value, index tuple) of an array, optionally over a mask; (0.0, None) if empty."""
    if mask is not None:
        if not mask.any():
            return 0.0, None
        values = np.where(mask, values, -np.inf)
    if values.size == 0:
        return 0.0, None
    index = np.unravel_index(int(np.argmax(values)), values.shape)
    return float(values[index]), tuple(int(i) for i in index)


class _Checks:
    """The list of results of one plan, and the words of where each worst value sits."""

    def __init__(self, t: np.ndarray):
        self.t = t
        self.results: list[CheckResult] = []

    def add(self, name: str, value: float, tolerance: float, unit: str, where: str) -> None:
        value = float(value) + 0.0  # no "-0"
        self.results.append(CheckResult(name, value, float(tolerance), unit,
                                        bool(value <= tolerance), where))

    def at(self, k: int, foot: int | None = None, detail: str = "") -> str:
        """E.g. "LF, k=17, t=0.68 s" (foot, index, time of sample k), then ``detail``."""
        parts = ([FOOT_NAMES[foot]] if foot is not None else []) + [
            f"k={k}", f"t={self.t[k]:.2f} s"] + ([detail] if detail else [])
        return ", ".join(parts)

    def at_foot(self, index, empty: str = "—", detail: str = "") -> str:
        """Where of an index (k, foot, ...) from ``_worst``."""
        return empty if index is None else self.at(index[0], index[1], detail)

    def at_state_entry(self, k: int, entry: int) -> str:
        """E.g. "k=3, t=0.12 s, base_position z" or "LF, k=3, t=0.12 s, foot_velocity x"."""
        name = STATE_ENTRY_NAMES[entry]
        foot = name.split(" ", 1)[0]
        if foot in FOOT_NAMES:
            return self.at(k, FOOT_NAMES.index(foot), name.split(" ", 1)[1])
        return self.at(k, detail=name)


# --- the checks ----------------------------------------------------------------------------

def _check_dynamics(checks: _Checks, model, states, inputs, dt, tol: Tolerances) -> None:
    """x[k+1] = f_dt(x[k], u[k], dt_k), the plan's own integration rule."""
    n = len(dt)
    predicted = np.asarray(model.f_dt.map(n)(states[:-1].T, inputs.T, dt[None, :])).T
    value, (k, entry) = _worst(np.abs(states[1:] - predicted))
    checks.add("dynamics", value, tol.dynamics_defect, "mixed", checks.at_state_entry(k, entry))


def _check_contact(checks: _Checks, plan, robot, terrain, tol: Tolerances, info: dict,
                   srb_limits: bool = True):
    """A loaded foot is on the terrain and at rest at the end of its interval; forces inside
    the friction cone, pushing, below the robot's limit. Returns the loaded table (N, 4)."""
    products = complementarity_products(plan, robot, terrain, tol)
    loaded = products["loaded"]
    value, index = _worst(products["gap"], loaded)
    checks.add("contact_gap", value, tol.contact_gap, "m", checks.at_foot(index, "no loaded foot"))
    value, index = _worst(products["tangential_speed"], loaded)
    checks.add("contact_slip", value, tol.contact_slip_speed, "m/s",
               checks.at_foot(index, "no loaded foot"))
    for key in ("force_gap", "force_slip"):
        value, index = _worst(products[key])
        info[f"max_{key}"] = value
        info[f"max_{key}_where"] = checks.at_foot(index)

    weight = robot.weight
    normal_force, tangential_force = in_contact_frame(terrain, plan.foot_position[1:],
                                                      plan.foot_force)
    # Coulomb's cone itself, ‖f_t‖ ≤ μ f_N (not the planner's polyhedral approximation)
    violation = np.linalg.norm(tangential_force, axis=-1) - robot.mu * normal_force
    value, index = _worst(violation)
    checks.add("friction_cone", value, tol.friction_fraction * weight, "N",
               checks.at_foot(index))
    value, index = _worst(-normal_force)
    checks.add("unilateral_force", value, tol.unilateral_fraction * weight, "N",
               checks.at_foot(index))
    if srb_limits:
        value, index = _worst(normal_force)
        checks.add("normal_force_limit", value, robot.max_normal_force + tol.force_limit_margin,
                   "N", checks.at_foot(index))
    return loaded


def _check_states(checks: _Checks, plan, robot, terrain, tol: Tolerances,
                  srb_limits: bool = True) -> None:
    """At every sample: no penetration, foot speeds within limits, feet in their boxes."""
    value, index = _worst(-terrain_gap(terrain, plan.foot_position))
    checks.add("penetration", value, tol.penetration, "m", checks.at_foot(index))
    if not srb_limits:
        return
    limits = np.array([robot.max_foot_velocity, robot.max_foot_velocity,
                       robot.max_foot_vertical_velocity])
    excess = np.abs(plan.foot_velocity) - limits  # (N+1, 4, 3), m/s over each axis' limit
    value, index = _worst(excess)
    checks.add("foot_velocity_limit", value, tol.foot_velocity_margin, "m/s over the limit",
               checks.at_foot(index, detail=f"axis {'xyz'[index[2]]}"))
    rotation = rotation_zyx(plan.base_euler_zyx)  # (N+1, 3, 3)
    relative = plan.foot_position - plan.base_position[:, None, :]
    in_base = np.einsum("kji,kfj->kfi", rotation, relative)  # Rᵀ (r − c)
    outside = np.maximum(robot.box_min[None] - in_base, in_base - robot.box_max[None]).max(axis=-1)
    value, index = _worst(outside)
    checks.add("kinematic_box", value, tol.kinematic_box, "m", checks.at_foot(index))


def _check_foot_paths(checks: _Checks, plan, terrain, tol: Tolerances) -> None:
    """Between samples a foot moves on the straight line that joins them (states are piecewise
    linear in the plan's forward-Euler transcription); that path must not pass through the
    terrain. Checked at ``tol.path_samples`` points inside every interval."""
    fractions = (np.arange(tol.path_samples) + 1.0) / (tol.path_samples + 1.0)  # (S,)
    start, stop = plan.foot_position[:-1], plan.foot_position[1:]  # (N, 4, 3)
    path = start[:, None] + fractions[None, :, None, None] * (stop - start)[:, None]  # N,S,4,3
    depth = -terrain_gap(terrain, path)  # (N, S, 4)
    value, index = _worst(depth)
    where = "—" if index is None else checks.at(
        index[0], index[2], f"{fractions[index[1]]:.2f} of the way to k={index[0] + 1}")
    checks.add("foot_path_penetration", value, tol.penetration, "m", where)


def _check_goal(checks: _Checks, plan, tol: Tolerances, info: dict) -> None:
    """The terminal base position (and yaw, when commanded) inside the goal's box."""
    goal = plan.goal or {}
    n = plan.n_intervals
    final = plan.base_position[-1]
    position_tol = goal.get("position_tolerance")
    position_tol = tol.default_position_tolerance if position_tol is None else position_tol
    yaw_tol = goal.get("yaw_tolerance")
    yaw_tol = tol.default_yaw_tolerance if yaw_tol is None else yaw_tol
    errors = [abs(final[axis] - goal[key]) for axis, key in ((0, "x"), (1, "y"))
              if goal.get(key) is not None]
    if errors:
        checks.add("goal_position", max(errors), position_tol + tol.goal_margin, "m", checks.at(n))
        if len(errors) == 2:
            info["goal_distance_m"] = float(np.hypot(final[0] - goal["x"], final[1] - goal["y"]))
    else:
        info["goal_position"] = "not commanded"
    if goal.get("yaw") is not None:
        checks.add("goal_yaw", abs(wrap_angle(plan.base_euler_zyx[-1, 0] - goal["yaw"])),
                   yaw_tol + tol.goal_margin, "rad", checks.at(n))
    else:
        info["goal_yaw"] = "not commanded"


def _check_horizon(checks: _Checks, plan, tol: Tolerances, info: dict) -> None:
    """The time grid spans the goal's horizon."""
    horizon = (plan.goal or {}).get("horizon")
    span = float(plan.t[-1] - plan.t[0])
    if horizon is None:
        info["horizon"] = "not commanded"
        return
    checks.add("horizon", abs(span - horizon), tol.horizon, "s",
               f"t = {plan.t[0]:.2f} .. {plan.t[-1]:.2f} s for a horizon of {horizon:g} s")


def _check_initial_state(checks: _Checks, plan, robot, terrain, tol: Tolerances,
                         info: dict) -> None:
    """The plan starts standing at rest on the terrain (``standing_state``). The position and heading in the plane are
    the plan's own (the goal is in world coordinates, so it is judged against them)."""
    x0 = plan.states()[0]
    x, y, yaw = plan.base_position[0, 0], plan.base_position[0, 1], plan.base_euler_zyx[0, 0]
    deviation = np.abs(x0 - standing_state(robot, terrain, x, y, yaw))
    value, (_, entry) = _worst(deviation[None])
    checks.add("initial_state", value, tol.initial_state, "mixed", checks.at_state_entry(0, entry))
    info["start_pose"] = {"x": float(x), "y": float(y), "yaw": float(yaw)}


def mode_schedule_checks(modes: np.ndarray, t: np.ndarray, robot: Robot,
                         min_feet_in_contact: int,
                         tolerances: Tolerances | None = None) -> list[CheckResult]:
    """The checks of contact modes (N, 4) on the time grid t (N+1,): binary, and eq. (33).

    The schedule is z > 0.5 (the declared stance, interval by interval). Shortest swing and
    stance are the robot's (``min_swing_duration``/``min_stance_duration``) and hold for every
    interior phase (one cut by the horizon says nothing about the gait); all four feet stand
    in the first and last interval (a plan starts and ends standing); at least
    ``min_feet_in_contact`` feet are down at every step.
    """
    tol = tolerances or Tolerances()
    checks = _Checks(np.asarray(t, dtype=float))
    z = np.asarray(modes, dtype=float)
    value, index = _worst(np.minimum(np.abs(z), np.abs(1 - z)))
    checks.add("modes_binary", value, tol.mode_integrality, "", checks.at_foot(index))
    stance = z > 0.5
    n = len(stance)

    ends = np.stack([~stance[0], ~stance[-1]])  # (2, 4): a foot in swing at an end
    count, index = int(ends.sum()), _worst(ends.astype(float))[1]
    checks.add("stance_at_ends", count, 0, "feet in swing",
               "—" if count == 0 else checks.at(0 if index[0] == 0 else n - 1, index[1]))

    down = stance.sum(axis=1)
    k = int(np.argmin(down))
    checks.add("fewest_feet_in_contact", min_feet_in_contact - int(down[k]), 0,
               "feet below the setting",
               checks.at(k, detail=f"{int(down[k])} feet down, {min_feet_in_contact} required"))

    dt = np.diff(checks.t)
    for kind, is_stance, shortest in (("swing", False, robot.min_swing_duration),
                                      ("stance", True, robot.min_stance_duration)):
        worst, where = -math.inf, "no interior " + kind
        for foot in range(4):
            for value, start, duration in interior_phases(stance[:, foot], dt):
                if value == is_stance and shortest - duration > worst:
                    worst = shortest - duration
                    where = checks.at(start, foot, f"{kind} of {duration:.3f} s")
        checks.add(f"shortest_{kind}", worst if math.isfinite(worst) else 0.0,
                   tol.phase_duration, "s below the robot's", where)
    return checks.results


def _min_feet_setting(plan) -> int:
    """The plan's ``refinement.min_feet_in_contact`` (the default for a plan without it)."""
    from ciplan.settings import RefinementSettings

    refinement = (plan.settings or {}).get("refinement") or {}
    return int(refinement.get("min_feet_in_contact", RefinementSettings().min_feet_in_contact))


def joint_torques_bounded(plan, terrain) -> bool:
    """Whether the plan's planner bounded the joint torques at its posture on its terrain
    (its ``refinement.joint_torque_limit``; a plan of the format before that setting: no)."""
    from ciplan.settings import joint_torques_bounded_on

    refinement = (plan.settings or {}).get("refinement") or {}
    return joint_torques_bounded_on(refinement.get("joint_torque_limit", "never"),
                                    terrain.is_level)


def _check_joint_torques(checks: _Checks, plan, robot, terrain, tol: Tolerances,
                         info: dict) -> None:
    """Static joint torques at the planned posture within the URDF effort limits
    (``verify/joint_torques.py``), judged where the plan's planner bounded them."""
    if not joint_torques_bounded(plan, terrain):
        info["joint_torques"] = ("not judged: the plan was made without "
                                 "refinement.joint_torque_limit on its terrain")
        return
    from ciplan.extras import require_extra
    from ciplan.verify.joint_torques import static_joint_torques

    require_extra("robots", "verifying the joint torques of this plan")
    figures = static_joint_torques(plan, robot, terrain, rotation_zyx(plan.base_euler_zyx))
    value, index = _worst(figures["reach_error"])
    checks.add("leg_reach", value, tol.leg_reach, "m", checks.at_foot(index))
    value, index = _worst(figures["ratio"])
    joint = ("hip abduction", "hip flexion", "knee")[index[2]] if index else ""
    checks.add("joint_torque_limit", value, tol.joint_torque_ratio, "of the effort limit",
               checks.at_foot(index, detail=joint))
    info["joint_torque_max_Nm"] = float(np.abs(figures["torque"]).max(initial=0.0))


def _check_shank_clearance(checks: _Checks, plan, robot, terrain, tol: Tolerances,
                           info: dict) -> None:
    """The shanks' collision solids above the terrain at the planned posture
    (``verify/shank_clearance.py``), judged where the plan's planner kept them clear: it
    bounded the joint torques there and has the setting ``refinement.shank_clearance`` (a
    plan made before that setting: not judged)."""
    refinement = (plan.settings or {}).get("refinement") or {}
    if not joint_torques_bounded(plan, terrain) or "shank_clearance" not in refinement:
        info["shank_clearance"] = ("not judged: the plan was made without the shanks kept "
                                   "clear of its terrain")
        return
    from ciplan.extras import require_extra
    from ciplan.verify.shank_clearance import shank_clearance

    require_extra("robots", "verifying the shank clearance of this plan")
    clearance = shank_clearance(plan, robot, terrain, rotation_zyx(plan.base_euler_zyx))
    value, index = _worst(-clearance)
    checks.add("shank_clearance", value, tol.shank_penetration, "m below the terrain",
               checks.at_foot(index))
    info["shank_clearance_min_m"] = float(clearance.min(initial=np.inf))


def _rk4_interval(f_ct, substeps: int):
    """RK4 over one interval, ``substeps`` steps with the input held: (x (36), u (24), dt) →
    x at the end, as one CasADi Function (so the rollout over all intervals is one call)."""
    x, u, dt = ca.SX.sym("x", f_ct.size1_in(0)), ca.SX.sym("u", f_ct.size1_in(1)), ca.SX.sym("dt")
    h, end = dt / substeps, x
    for _ in range(substeps):
        k1 = f_ct(end, u)
        k2 = f_ct(end + h / 2 * k1, u)
        k3 = f_ct(end + h / 2 * k2, u)
        k4 = f_ct(end + h * k3, u)
        end = end + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4_interval", [x, u, dt], [end])


def _rk4_figures(checks: _Checks, model, states, inputs, dt, tol: Tolerances, info: dict):
    """Informative: RK4 re-integration, the forward-Euler discretization error (not judged)."""
    n, substeps = len(dt), int(tol.rk4_substeps)
    interval = _rk4_interval(model.f_ct, substeps)
    rk4_next = np.asarray(interval.map(n)(states[:-1].T, inputs.T, dt[None, :])).T
    value, (k, entry) = _worst(np.abs(states[1:] - rk4_next))
    info["rk4_defect_max"] = value
    info["rk4_defect_where"] = checks.at_state_entry(k, entry)
    final = np.asarray(interval.mapaccum(n)(states[0], inputs.T, dt[None, :]))[:, -1]
    info["rk4_rollout_final_base_position_drift_m"] = float(np.linalg.norm(final[:3] - states[-1, :3]))
    info["rk4_note"] = ("RK4 figures measure the forward-Euler discretization error of the "
                        f"plan ({substeps} substeps per interval, input held); "
                        "not a pass/fail check")


# --- the verifier --------------------------------------------------------------------------

def verify(plan: Plan, tolerances: Tolerances | None = None) -> VerificationReport:
    """Check a plan against the SRB physics, the contact model on its terrain, the limits, the
    mode constraints (33), its start, its horizon and its goal. ``passed`` is the verdict."""
    from ciplan.model.srb import SRBModel

    tol = tolerances or Tolerances()
    # A polished plan is checked on the full robot (verify/full_robot.py): its dynamics and
    # joint limits replace the SRB dynamics and the SRB's proxies of the limits (normal force
    # limit, foot speed limits, kinematic box).
    srb = not plan.polished
    if srb and plan.integrator not in SUPPORTED_INTEGRATORS:
        raise PlanFileError(f"plan integrator '{plan.integrator}' is not supported by the "
                            f"verifier (known: {', '.join(SUPPORTED_INTEGRATORS)})")
    robot = resolve_robot(plan.robot)
    terrain = resolve_terrain(plan.terrain)
    model = SRBModel(robot)
    states, inputs = plan.states(), plan.inputs()
    checks, info = _Checks(plan.t), {}

    if srb:
        _check_dynamics(checks, model, states, inputs, plan.dt, tol)
    else:
        from ciplan.verify.full_robot import full_robot_checks

        full_checks, info["full_robot"] = full_robot_checks(plan, terrain)
        for check in full_checks:
            checks.add(*check)
    loaded = _check_contact(checks, plan, robot, terrain, tol, info, srb_limits=srb)
    _check_states(checks, plan, robot, terrain, tol, srb_limits=srb)
    if srb:  # a polished plan's feet move between the nodes as its RK4 dynamics take them,
        # not on straight lines: the full-robot checks judge that path (swing_path_penetration)
        _check_foot_paths(checks, plan, terrain, tol)
    if srb:
        _check_joint_torques(checks, plan, robot, terrain, tol, info)
        _check_shank_clearance(checks, plan, robot, terrain, tol, info)
    _check_initial_state(checks, plan, robot, terrain, tol, info)
    _check_horizon(checks, plan, tol, info)
    _check_goal(checks, plan, tol, info)
    checks.results += mode_schedule_checks(plan.contact, plan.t, robot, _min_feet_setting(plan),
                                           tol)
    from_modes = plan.contact > 0.5
    if srb:
        _rk4_figures(checks, model, states, inputs, plan.dt, tol, info)

    disagreements = int((loaded != from_modes).sum())
    gait = {"threshold_N": tol.loaded_force_fraction * robot.weight,
            "from_forces": gait_statistics(loaded, plan.t),
            "diagram": gait_ascii(loaded, plan.t),
            "modes_disagree_steps": disagreements,
            "robot_min_swing_s": robot.min_swing_duration,
            "robot_min_stance_s": robot.min_stance_duration}
    if disagreements:
        gait["from_modes"] = gait_statistics(from_modes, plan.t)
        gait["diagram_from_modes"] = gait_ascii(from_modes, plan.t)
    return VerificationReport(passed=all(c.passed for c in checks.results),
                              checks=checks.results, gait=gait, info=info)
