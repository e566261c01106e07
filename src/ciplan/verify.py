"""Independent physical verification of a :class:`~ciplan.plan.Plan`.

The verifier recomputes every physical condition from the plan's arrays with its own NumPy
code. It shares no constraint code with the optimizer: it uses only the SRB dynamics
function (``ciplan.model``), the terrain's gap function and contact frame
(``ciplan.terrain``), the plan file (``ciplan.plan``) and the robot's parameters
(``ciplan.robots``). A plan passes when every strict check passes; the figures in
``VerificationReport.info`` (RK4 defect, complementarity products) are reported, never judged.

Conventions (time-stepping, as the optimizer's eqs. 24-29): input k (forces, foot
accelerations, mode z(k)) acts on [t_k, t_k+1); a foot loaded in interval k must be on the
ground and at rest at the *end* of the interval, sample k+1. In ``CheckResult.where``, ``k``
is the interval index for input-side checks (dynamics, contact, friction, forces, modes) and
the sample index for state-side checks (penetration, foot speed, kinematic box, goal).

    >>> from ciplan.testing import standing_plan
    >>> verify(standing_plan()).passed
    True
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from ciplan.errors import InputError, PlanFileError
from ciplan.robots import FOOT_NAMES, Robot, load_robot, robot_from_dict

if TYPE_CHECKING:
    from rich.table import Table

    from ciplan.plan import Plan
    from ciplan.terrain import Terrain

SUPPORTED_INTEGRATORS = ("forward_euler",)


@dataclass(frozen=True)
class Tolerances:
    """Tolerances of the strict checks (SI units). Every check passes when value ≤ tolerance.

    Attributes:
        dynamics_defect: max |x[k+1] − f_dt(x[k], u[k], dt_k)| over all state entries and
            intervals, with f_dt the plan's own integrator (forward Euler). Mixed units (m,
            rad, m/s, rad/s); 1e-6 is what a converged interior-point solve reaches easily
            (IPOPT's default constraint tolerance is 1e-8 on the scaled problem).
        loaded_force_fraction: a foot is *loaded* in interval k when its normal force exceeds
            this fraction of the robot's weight m·g (dimensionless); 1e-3, i.e. 0.1 % of m·g
            (0.5 N for ANYmal C): far above solver noise, far below any useful support force.
        contact_gap: a loaded foot's gap φ at the step end, m (1 mm).
        contact_slip_speed: a loaded foot's tangential speed at the step end, m/s (1 mm/s).
        friction_fraction: friction pyramid violation max(|f_t1|, |f_t2|) − μ f_N allowed, as a
            fraction of m·g (dimensionless); 1e-6.
        penetration: largest allowed ground penetration −φ at any sample, m (1e-6).
        foot_velocity_margin: allowed excess of |ṙ| per axis over the robot's
            max_foot_velocity (x, y) or max_foot_vertical_velocity (z), m/s (1e-6).
        kinematic_box: allowed excess of a foot outside its base-frame box, m (1e-6).
        force_limit_margin: allowed excess of f_N over the robot's max_normal_force, N (1e-6).
        unilateral_fraction: allowed pulling force −f_N as a fraction of m·g (1e-6).
        default_position_tolerance: goal x-y tolerance when the goal has no
            ``position_tolerance`` field, m (0.05).
        default_yaw_tolerance: goal yaw tolerance when the goal has no ``yaw_tolerance``
            field, rad (0.05).
        goal_margin: allowed excess over the goal's position (m) and yaw (rad) tolerance, as for
            every other bound (1e-6): a plan on the edge of its terminal box, within the
            solver's own tolerance, meets the goal.
        mode_integrality: max over modes of min(|z|, |1 − z|) (dimensionless); 1e-3.
        rk4_substeps: RK4 substeps per interval for the (not strict) RK4 defect figure.
    """

    dynamics_defect: float = 1e-6
    loaded_force_fraction: float = 1e-3
    contact_gap: float = 1e-3
    contact_slip_speed: float = 1e-3
    friction_fraction: float = 1e-6
    penetration: float = 1e-6
    foot_velocity_margin: float = 1e-6
    kinematic_box: float = 1e-6
    force_limit_margin: float = 1e-6
    unilateral_fraction: float = 1e-6
    default_position_tolerance: float = 0.05
    default_yaw_tolerance: float = 0.05
    mode_integrality: float = 1e-3
    goal_margin: float = 1e-6
    rk4_substeps: int = 10

    def __post_init__(self):
        for item in fields(self):
            value = getattr(self, item.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise InputError(f"tolerance '{item.name}' must be a finite number ≥ 0, "
                                 f"got {value!r}")
        if int(self.rk4_substeps) != self.rk4_substeps or self.rk4_substeps < 1:
            raise InputError("tolerance 'rk4_substeps' must be a positive integer, "
                             f"got {self.rk4_substeps!r}")


@dataclass
class CheckResult:
    """One strict check: its worst value, the tolerance it is held to, and where it occurs."""

    name: str
    value: float
    tolerance: float
    unit: str
    passed: bool
    where: str


@dataclass
class VerificationReport:
    """All checks of one plan, its gait statistics and informative (not strict) figures."""

    passed: bool
    checks: list[CheckResult]
    gait: dict
    info: dict

    def failed(self) -> list[CheckResult]:
        return [check for check in self.checks if not check.passed]

    def to_dict(self) -> dict:
        """A JSON-ready dict (non-finite numbers become None)."""
        return _jsonable({"passed": self.passed, "summary": self.summary_line(),
                          "checks": [asdict(check) for check in self.checks],
                          "gait": self.gait, "info": self.info})

    def summary_line(self) -> str:
        failed = self.failed()
        if not failed:
            return f"PASS: all {len(self.checks)} checks passed"
        names = ", ".join(f"{check.name} ({check.where})" for check in failed)
        return f"FAIL: {len(failed)} of {len(self.checks)} checks failed: {names}"

    def table(self) -> "Table":
        """The checks as a terminal table that fits 80 columns (units wrap, not places)."""
        from rich.table import Table

        table = Table(title="plan verification", box=None, pad_edge=False,
                      padding=(0, 1, 0, 0), header_style="bold underline")
        table.add_column("check", no_wrap=True)
        for column in ("worst", "tolerance"):
            table.add_column(column, justify="right", no_wrap=True)
        table.add_column("unit", max_width=10)
        table.add_column("result", no_wrap=True)
        table.add_column("where", min_width=12, overflow="fold")
        for check in self.checks:
            result = "[green]pass[/]" if check.passed else "[bold red]FAIL[/]"
            table.add_row(check.name, f"{check.value:.3g}", f"{check.tolerance:.3g}", check.unit,
                          result, check.where)
        return table


# --- helpers -------------------------------------------------------------------------------

def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(key): _jsonable(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(item) for item in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def resolve_robot(robot: Robot | Mapping | str | Path) -> Robot:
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


def resolve_terrain(terrain: "Terrain | Mapping | None") -> "Terrain":
    from ciplan.terrain import Terrain, terrain_from_description

    if isinstance(terrain, Terrain):
        return terrain
    return terrain_from_description(dict(terrain) if terrain else None)


def _gap(terrain, positions: np.ndarray) -> np.ndarray:
    """Vertical gap φ = r_z − h(r_x, r_y) at foot positions (..., 3) -> (...), m."""
    positions = np.asarray(positions, dtype=float)
    return positions[..., 2] - terrain.height(positions[..., 0], positions[..., 1])


def _decompose(terrain, positions: np.ndarray, vectors: np.ndarray):
    """(normal (...), tangential (..., 2)) components of vectors (..., 3) at positions, in the
    terrain's contact frame (rows t1, t2, n)."""
    positions, vectors = np.asarray(positions, dtype=float), np.asarray(vectors, dtype=float)
    local = np.einsum("...ij,...j->...i", terrain.frame(positions[..., 0], positions[..., 1]),
                      vectors)
    return local[..., 2], local[..., :2]


def _rotation(euler_zyx: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) for angles (..., 3) -> (..., 3, 3); own NumPy code."""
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


def _field(arrays, name: str) -> np.ndarray:
    value = arrays[name] if isinstance(arrays, Mapping) else getattr(arrays, name)
    return np.asarray(value, dtype=float)


def _worst(values: np.ndarray, mask: np.ndarray | None = None):
    """(max value, index tuple) of an array, optionally over a mask; (0.0, None) if empty."""
    if mask is not None:
        if not mask.any():
            return 0.0, None
        values = np.where(mask, values, -np.inf)
    index = np.unravel_index(int(np.argmax(values)), values.shape)
    return float(values[index]), tuple(int(i) for i in index)


def _where_foot(index, empty: str = "—") -> str:
    if index is None:
        return empty
    k, foot = index[0], index[1]
    return f"{FOOT_NAMES[foot]}, k={k}"


def _state_entry_where(k: int, entry: int) -> str:
    """Where a state entry sits: "k=3, base_position z" or "LF, k=3, foot_velocity x"."""
    names = []
    for block, labels in (("base_position", "xyz"), ("base_euler_zyx", ("yaw", "pitch", "roll")),
                          ("base_linear_velocity", "xyz"), ("base_angular_velocity", "xyz")):
        names += [f"k={k}, {block} {label}" for label in labels]
    for block in ("foot_position", "foot_velocity"):
        names += [f"{foot}, k={k}, {block} {axis}" for foot in FOOT_NAMES for axis in "xyz"]
    return names[entry]


def _wrap_angle(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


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
    normal_force, _ = _decompose(terrain, positions, forces)
    gap = _gap(terrain, positions)
    _, tangential = _decompose(terrain, positions, velocities)
    speed = np.linalg.norm(tangential, axis=-1)
    return {"normal_force": normal_force, "gap": gap, "tangential_speed": speed,
            "force_gap": normal_force * gap, "force_slip": normal_force * speed,
            "loaded": normal_force > tolerances.loaded_force_fraction * robot.weight}


# --- gait ----------------------------------------------------------------------------------

def _phases(column: np.ndarray):
    """Run-length encoding of a boolean sequence: [(value, start, stop)] with stop exclusive."""
    runs, start = [], 0
    for k in range(1, len(column) + 1):
        if k == len(column) or column[k] != column[start]:
            runs.append((bool(column[start]), start, k))
            start = k
    return runs


def gait_statistics(contact: np.ndarray, t: np.ndarray) -> dict:
    """Gait figures from a contact table (N, 4) (True = stance in interval k) and times.

    ``t`` is the plan's time grid (N+1,). Phase durations are sums of interval lengths.
    Shortest swing/stance only count *interior* phases, those that neither start at the first
    interval nor end at the last: phases touching the horizon ends are cut off by the horizon,
    so their length says nothing about the gait (they are reported as ``first_phase`` /
    ``last_phase`` instead). None when a foot has no interior phase of that kind.
    """
    contact = np.asarray(contact, dtype=bool)
    t = np.asarray(t, dtype=float)
    n = contact.shape[0]
    if len(t) != n + 1:
        raise InputError(f"gait_statistics: {len(t)} times for {n} intervals")
    dt = np.diff(t)
    total = float(t[-1] - t[0])
    feet = {}
    for i, name in enumerate(FOOT_NAMES):
        runs = _phases(contact[:, i])
        interior = [(v, float(dt[a:b].sum())) for v, a, b in runs if a > 0 and b < n]
        swings = [d for v, d in interior if not v]
        stances = [d for v, d in interior if v]
        feet[name] = {
            "switches": len(runs) - 1,
            "shortest_swing_s": min(swings) if swings else None,
            "shortest_stance_s": min(stances) if stances else None,
            "duty_factor": float(dt[contact[:, i]].sum() / total),
            "first_phase": "stance" if runs[0][0] else "swing",
            "last_phase": "stance" if runs[-1][0] else "swing",
        }
    in_contact = contact.sum(axis=1)
    k_min = int(np.argmin(in_contact))
    return {"feet": feet, "fewest_feet_in_contact": int(in_contact[k_min]),
            "fewest_feet_at_k": k_min}


def gait_ascii(contact_bool: np.ndarray, t: np.ndarray, width: int = 80) -> str:
    """A gait diagram: one row per foot (LH, RH, LF, RF), '█' stance, '·' swing.

    ``contact_bool`` is (N, 4), one row per interval; ``t`` the time grid (N+1,) (or (N,)).
    With more than ``width`` (≤ 80) intervals, each column covers a block of consecutive
    intervals and shows stance when at least half of them are stance.
    """
    contact = np.asarray(contact_bool, dtype=bool)
    t = np.asarray(t, dtype=float)
    n = contact.shape[0]
    columns = min(n, max(1, min(int(width), 80)))
    edges = np.linspace(0, n, columns + 1).round().astype(int)
    rows = []
    for i, name in enumerate(FOOT_NAMES):
        cells = ["█" if contact[a:b, i].mean() >= 0.5 else "·"
                 for a, b in zip(edges[:-1], edges[1:])]
        rows.append(f"{name}  {''.join(cells)}")
    start, stop = f"{t[0]:.2f} s", f"{t[-1]:.2f} s"
    axis = start + " " * max(1, columns - len(start) - len(stop)) + stop
    rows.append(f"    {axis}")
    return "\n".join(rows)


# --- the verifier --------------------------------------------------------------------------

def _rk4_step(f_map, x: np.ndarray, u: np.ndarray, dt: np.ndarray, substeps: int) -> np.ndarray:
    """RK4 with the input held constant over each interval; x (36, M), u (24, M), dt (M,)."""
    h = dt / substeps

    def f(state):
        return np.asarray(f_map(state, u))

    for _ in range(substeps):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def verify(plan: "Plan", tolerances: Tolerances | None = None) -> VerificationReport:
    """Check a plan against the SRB physics, the contact model, the limits and its goal."""
    from ciplan.model.srb import SRBModel

    tol = tolerances or Tolerances()
    if plan.integrator not in SUPPORTED_INTEGRATORS:
        raise PlanFileError(f"plan integrator '{plan.integrator}' is not supported by the "
                            f"verifier (known: {', '.join(SUPPORTED_INTEGRATORS)})")
    robot = resolve_robot(plan.robot)
    terrain = resolve_terrain(plan.terrain)
    model = SRBModel(robot)
    weight = robot.weight
    n = plan.n_intervals
    dt = plan.dt
    states, inputs = plan.states(), plan.inputs()
    checks: list[CheckResult] = []
    info: dict = {}

    def add(name, value, tolerance, unit, where):
        value = float(value) + 0.0  # no "-0"
        checks.append(CheckResult(name, value, float(tolerance), unit,
                                  bool(value <= tolerance), where))

    # dynamics: the plan's own rule, x[k+1] = f_dt(x[k], u[k], dt_k)
    predicted = np.asarray(model.f_dt.map(n)(states[:-1].T, inputs.T, dt[None, :])).T
    defect = np.abs(states[1:] - predicted)
    value, (k, entry) = _worst(defect)
    add("dynamics", value, tol.dynamics_defect, "mixed", _state_entry_where(k, entry))

    # contact consistency (time-stepping: force k against the foot state at sample k+1)
    products = complementarity_products(plan, robot, terrain, tol)
    loaded = products["loaded"]
    value, index = _worst(products["gap"], loaded)
    add("contact_gap", value, tol.contact_gap, "m", _where_foot(index, "no loaded foot"))
    value, index = _worst(products["tangential_speed"], loaded)
    add("contact_slip", value, tol.contact_slip_speed, "m/s", _where_foot(index, "no loaded foot"))
    for key in ("force_gap", "force_slip"):
        value, index = _worst(products[key])
        info[f"max_{key}"] = value
        info[f"max_{key}_where"] = _where_foot(index)

    # friction pyramid, unilateral forces, force limit
    contact_positions = plan.foot_position[1:]
    normal_force, tangential_force = _decompose(terrain, contact_positions, plan.foot_force)
    violation = np.abs(tangential_force).max(axis=-1) - robot.mu * normal_force
    value, index = _worst(violation)
    add("friction_pyramid", value, tol.friction_fraction * weight, "N", _where_foot(index))
    value, index = _worst(-normal_force)
    add("unilateral_force", value, tol.unilateral_fraction * weight, "N", _where_foot(index))
    value, index = _worst(normal_force)
    add("normal_force_limit", value, robot.max_normal_force + tol.force_limit_margin, "N",
        _where_foot(index))

    # state-side checks at every sample
    gap_all = _gap(terrain, plan.foot_position)
    value, index = _worst(-gap_all)
    add("penetration", value, tol.penetration, "m", _where_foot(index))
    limits = np.array([robot.max_foot_velocity, robot.max_foot_velocity,
                       robot.max_foot_vertical_velocity])
    excess = np.abs(plan.foot_velocity) - limits  # (N+1, 4, 3), m/s over each axis' limit
    value, index = _worst(excess)
    add("foot_velocity_limit", value, tol.foot_velocity_margin, "m/s over the limit",
        f"{_where_foot(index)}, axis {'xyz'[index[2]]}")
    rotation = _rotation(plan.base_euler_zyx)  # (N+1, 3, 3)
    relative = plan.foot_position - plan.base_position[:, None, :]
    in_base = np.einsum("kji,kfj->kfi", rotation, relative)  # Rᵀ (r − c)
    outside = np.maximum(robot.box_min[None] - in_base, in_base - robot.box_max[None]).max(axis=-1)
    value, index = _worst(outside)
    add("kinematic_box", value, tol.kinematic_box, "m", _where_foot(index))

    # terminal goal
    goal = plan.goal or {}
    final = plan.base_position[-1]
    position_tol = goal.get("position_tolerance")
    position_tol = tol.default_position_tolerance if position_tol is None else position_tol
    yaw_tol = goal.get("yaw_tolerance")
    yaw_tol = tol.default_yaw_tolerance if yaw_tol is None else yaw_tol
    errors = [abs(final[axis] - goal[key]) for axis, key in ((0, "x"), (1, "y"))
              if goal.get(key) is not None]
    if errors:
        add("goal_position", max(errors), position_tol + tol.goal_margin, "m", f"k={n}")
        if len(errors) == 2:
            info["goal_distance_m"] = float(np.hypot(final[0] - goal["x"], final[1] - goal["y"]))
    else:
        info["goal_position"] = "not commanded"
    if goal.get("yaw") is not None:
        add("goal_yaw", abs(_wrap_angle(plan.base_euler_zyx[-1, 0] - goal["yaw"])),
            yaw_tol + tol.goal_margin, "rad", f"k={n}")
    else:
        info["goal_yaw"] = "not commanded"
    if goal.get("horizon") is not None:
        info["horizon_mismatch_s"] = float(abs((plan.t[-1] - plan.t[0]) - goal["horizon"]))

    # contact modes binary
    z = plan.contact
    integrality = np.minimum(np.abs(z), np.abs(1 - z))
    value, index = _worst(integrality)
    add("modes_binary", value, tol.mode_integrality, "", _where_foot(index))

    # informative: RK4 re-integration, the forward-Euler discretization error (not judged)
    substeps = int(tol.rk4_substeps)
    rk4_next = _rk4_step(model.f_ct.map(n), states[:-1].T, inputs.T, dt, substeps).T
    rk4_defect = np.abs(states[1:] - rk4_next)
    value, (k, entry) = _worst(rk4_defect)
    info["rk4_defect_max"] = value
    info["rk4_defect_where"] = _state_entry_where(k, entry)
    x = states[0][:, None]
    for k in range(n):
        x = _rk4_step(model.f_ct, x, inputs[k][:, None], dt[k:k + 1], substeps)
    info["rk4_rollout_final_base_position_drift_m"] = float(
        np.linalg.norm(x[:3, 0] - plan.base_position[-1]))
    info["rk4_note"] = ("RK4 figures measure the forward-Euler discretization error of the "
                        f"plan ({substeps} substeps per interval, input held); "
                        "not a pass/fail check")

    # gait, from the forces and from the modes
    from_forces = loaded
    from_modes = z > 0.5
    disagreements = int((from_forces != from_modes).sum())
    gait = {"threshold_N": tol.loaded_force_fraction * weight,
            "from_forces": gait_statistics(from_forces, plan.t),
            "diagram": gait_ascii(from_forces, plan.t),
            "modes_disagree_steps": disagreements,
            "robot_min_swing_s": robot.min_swing_duration,
            "robot_min_stance_s": robot.min_stance_duration}
    if disagreements:
        gait["from_modes"] = gait_statistics(from_modes, plan.t)
        gait["diagram_from_modes"] = gait_ascii(from_modes, plan.t)

    return VerificationReport(passed=all(check.passed for check in checks), checks=checks,
                              gait=gait, info=info)
