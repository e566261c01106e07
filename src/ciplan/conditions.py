"""The conditions on a motion, each written once: name, residual, bounds, grid and labels.

A :class:`Condition` is ``lower ≤ residual(x, u) ≤ upper`` on every sample of its grid, with
one label per row (foot and axis). How a stage imposes it is decided here, for all stages:

* ``add_hard``: as constraint rows on the samples of a transcription, or, when the residual
  is a variable row itself (``variable_rows``), as bounds of that variable. On level ground
  the gap is r_z − h and the normal force f_z, so no penetration and the normal-force limit
  are bounds there: ``conditions`` decides that, once, from ``terrain.is_level``.
* ``penalty``: w·‖excess‖², the excess over the bounds, zero inside them (the preliminary
  sub-stage of MD softens the kinematic box so).
* ``add_gated``: a contact condition's :class:`Gate` says in which contact mode its residual
  vanishes (the force in swing, the gap and the slip in stance) and how large it can be
  otherwise (its big-M); MR imposes it hard through the modes z: residual ≤ M·z or
  residual ≤ M·(1 − z), eqs. (27)-(29). ``add_limits`` imposes what the gated rows do not
  already imply; a condition set without modes (the Posa-style baseline) imposes the same
  limits in full and its own complementarity rows (``complementarity``).

The verifier does not use this module (it recomputes everything from the plan on its own).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import casadi as ca
import numpy as np

from ciplan.contact import (
    AXIS_LABELS,
    FRICTION_LABELS,
    MAX_BASE_TILT,
    TANGENT_LABELS,
    ContactConditions,
)
from ciplan.model.legs import Legs
from ciplan.model.srb import LAYOUT
from ciplan.robots import FOOT_NAMES, Robot
from ciplan.terrain import Terrain
from ciplan.transcription.nlp import NLPBuilder, Samples


@dataclass(frozen=True)
class VariableRows:
    """A residual that is ``variable[rows] − offset`` of a state or an input: a condition on it
    is bounds of those rows (``kind`` "state" or "input")."""

    kind: Literal["state", "input"]
    rows: np.ndarray
    offset: float = 0.0


@dataclass(frozen=True)
class Gate:
    """How the contact mode z gates a contact condition (MR, eqs. 27-29).

    The residual vanishes in ``vanishes_in`` ("swing": z = 0, "stance": z = 1) and is at most
    ``big_m`` otherwise (when ``two_sided``, also at least −big_m). ``name`` is the gated
    rows' name. ``grows_with_relief``: the big-M also grows with the terrain's relief over
    the task's region (the gap above uneven ground), so a stage sets it with the task.
    """

    vanishes_in: Literal["stance", "swing"]
    big_m: float
    name: str
    two_sided: bool = False
    grows_with_relief: bool = False


@dataclass(frozen=True)
class Condition:
    """``lower ≤ residual(x, u) ≤ upper`` on every sample of ``grid``.

    ``grid`` "sample": every sample of the state with its input (MD: knots and midpoints; MR:
    a step's input with the state it leads to, as the time-stepping complementarity pairs
    them); "state": every sample of the state (the residual does not use u). ``feet`` is the
    foot of each row. ``lower_implied_by`` names the condition whose rows imply the lower
    bound when both are imposed (the friction pyramid μ f_N ≥ |f_t,j| implies f_N ≥ 0).
    ``posture``: the residual also takes the leg joint angles θ (12,) of the sample,
    ``residual(x, u, θ)``, decision variables of the stage (``Samples.postures``).
    """

    name: str
    residual: ca.Function
    lower: np.ndarray
    upper: np.ndarray
    labels: tuple[str, ...]
    grid: Literal["sample", "state"] = "sample"
    feet: tuple[int, ...] = ()
    variable_rows: VariableRows | None = None
    gate: Gate | None = None
    lower_implied_by: str = ""
    posture: bool = False

    def scaled(self, factor: float) -> Condition:
        """The condition with its bounds times ``factor`` (a relaxed limit)."""
        return replace(self, lower=factor * self.lower, upper=factor * self.upper)


def conditions(robot: Robot, terrain: Terrain, contact: ContactConditions | None = None,
               legs: Legs | None = None, torque_margin: float = 1.0,
               shank_clearance: float = 0.0) -> dict[str, Condition]:
    """The conditions of the SRB model on ``terrain``, by name, in the order stages impose them.

    ``foot_velocity_limit`` (17), ``base_tilt`` (off level ground only, ``MAX_BASE_TILT``),
    ``no_penetration`` (18), ``normal_force_limit`` (16), ``friction_pyramid`` (15),
    ``kinematic_box`` (19), ``slip`` (the tangential foot velocity, only gated: (29)); with
    ``legs`` (the full robot's, ``ciplan.model.legs``) also the three posture conditions:
    ``legs_reach_feet``, the foot-sphere centres of the joint angles θ where the state puts
    them (base frame, m: the sphere touching the terrain at the foot point, its centre along
    the terrain's normal, ``Legs.centre_targets``); ``joint_torque_limit``, the static joint
    torques −J(θ)ᵀ Rᵀ f within ``torque_margin`` times the URDF effort limits (N·m; leg
    inertia and weight neglected, as the SRB neglects them); ``shanks_clear_terrain``, each
    shank point's
    height above the terrain as written under it, less its capsule's radius, at least
    ``shank_clearance`` (m). They pair a step's force with the state it leads to, as the
    contact conditions do.

    The shank clearance is a vertical gap: it is the distance to the terrain wherever the
    terrain under the point is level, which is where the shanks met it in the simulation (the
    knee's drive housing, 6 cm in radius, on the floor 15-30 cm before a step's edge, the
    leg folded). Next to a steep face (a box's 3 cm edge ramp) a capsule's side can touch
    the face while its axis is high enough above the floor in front of it; the verifier
    judges the solids' sampled surfaces, not the axis (``ciplan.verify.shank_clearance``).
    """
    contact = contact or ContactConditions(robot, terrain)
    symbol = ca.MX if terrain.needs_mx else ca.SX
    x, u = symbol.sym("x", LAYOUT.nx), symbol.sym("u", LAYOUT.nu)
    level = terrain.is_level
    feet, feet_of_axes = tuple(range(4)), tuple(i for i in range(4) for _ in range(2))

    def function(name: str, expression) -> ca.Function:
        return ca.Function(name, [x, u], [expression])

    def rows_of(block: slice, component: int) -> np.ndarray:
        return np.array([LAYOUT.foot(i, block).start + component for i in range(4)])

    velocity_rows = np.arange(LAYOUT.foot_velocity.start, LAYOUT.foot_velocity.stop)
    velocity_limit = np.tile(robot.foot_velocity_limits, 4)
    tilt_rows = np.arange(LAYOUT.base_euler.start + 1, LAYOUT.base_euler.stop)
    registry = [
        Condition("foot_velocity_limit", function("foot_velocity", x[LAYOUT.foot_velocity]),
                  -velocity_limit, velocity_limit, AXIS_LABELS,
                  feet=tuple(i for i in range(4) for _ in range(3)),
                  variable_rows=VariableRows("state", velocity_rows)),
        # The SRB model has no body to collide with the terrain and its kinematic box turns
        # with the base, so off level ground the base could flip over; level ground needs no
        # bound and gets none (its plans never tilt far).
        None if level else Condition(
            "base_tilt", function("pitch_roll", x[tilt_rows]), np.full(2, -MAX_BASE_TILT),
            np.full(2, MAX_BASE_TILT), ("base pitch", "base roll"),
            variable_rows=VariableRows("state", tilt_rows)),
        Condition("no_penetration", function("gap", contact.gap(x)), np.zeros(4),
                  np.full(4, np.inf), FOOT_NAMES, feet=feet,
                  variable_rows=(VariableRows("state", rows_of(LAYOUT.foot_position, 2),
                                              terrain.level_height) if level else None),
                  gate=Gate("stance", contact.max_gap, "contact_closes_gap",
                            grows_with_relief=True)),
        Condition("normal_force_limit", function("normal_force", contact.normal_force(u, x)),
                  np.zeros(4), np.full(4, robot.max_normal_force), FOOT_NAMES, feet=feet,
                  variable_rows=(VariableRows("input", rows_of(LAYOUT.foot_force, 2))
                                 if level else None),
                  gate=Gate("swing", robot.max_normal_force, "force_needs_contact"),
                  lower_implied_by="friction_pyramid"),
        Condition("friction_pyramid", function("friction_margin", contact.friction_margin(u, x)),
                  np.zeros(16), np.full(16, np.inf), FRICTION_LABELS,
                  feet=tuple(i for i in range(4) for _ in range(4))),
        Condition("kinematic_box", function("feet_in_base", contact.feet_in_base(x)),
                  contact.box_min, contact.box_max, AXIS_LABELS, grid="state",
                  feet=tuple(i for i in range(4) for _ in range(3))),
        Condition("slip", function("tangential_velocity", contact.tangential_velocity(x)),
                  np.full(8, -np.inf), np.full(8, np.inf), TANGENT_LABELS, feet=feet_of_axes,
                  gate=Gate("stance", robot.max_foot_velocity, "contact_stops_slip",
                            two_sided=True)),
    ]
    if legs is not None:
        theta = symbol.sym("theta", 12)
        effort = torque_margin * legs.effort_limit
        joint_labels = tuple(f"{foot} {joint}" for foot in FOOT_NAMES
                             for joint in ("hip abduction", "hip flexion", "knee"))
        registry += [
            Condition("legs_reach_feet", ca.Function(
                "leg_reach", [x, u, theta],
                [ca.vec(legs.foot_centres(theta) - legs.centre_targets(x, terrain))]),
                np.zeros(12), np.zeros(12), AXIS_LABELS,
                feet=tuple(i for i in range(4) for _ in range(3)), posture=True),
            Condition("joint_torque_limit", ca.Function(
                "static_joint_torques", [x, u, theta], [legs.drive_torques(x, u, theta)]),
                -effort, effort, joint_labels,
                feet=tuple(i for i in range(4) for _ in range(3)), posture=True),
            Condition("shanks_clear_terrain", ca.Function(
                "shank_clearance", [x, u, theta],
                [_shank_gaps(legs, terrain, x, theta) - ca.DM(legs.shank_radius)]),
                np.full(len(legs.shank_legs), shank_clearance),
                np.full(len(legs.shank_legs), np.inf),
                tuple(f"{FOOT_NAMES[leg]} shank point {j}"
                      for j, leg in enumerate(legs.shank_legs)),
                feet=legs.shank_legs, posture=True),
        ]
    return {condition.name: condition for condition in registry if condition is not None}


def _shank_gaps(legs: Legs, terrain: Terrain, x, theta):
    """(P,) height of each shank point above the terrain under it, m (symbolic)."""
    points = legs.shank_points_in_world(x, theta)
    return ca.vertcat(*[terrain.gap(points[:, j]) for j in range(points.size2())])


# ---- the forms a stage imposes --------------------------------------------------------------

def residual_arguments(condition: Condition, samples: Samples) -> tuple:
    """The arguments of the residual on every sample: states, inputs (and postures)."""
    postures = (samples.postures,) if condition.posture else ()
    if condition.posture and samples.postures is None:
        raise ValueError(f"condition '{condition.name}' needs the samples' leg joint angles")
    return (samples.states, samples.inputs, *postures)


def residual_on(condition: Condition, samples: Samples) -> ca.MX:
    """The residual on every sample (rows × samples)."""
    return condition.residual.map(samples.count)(*residual_arguments(condition, samples))


def _tiled(values: np.ndarray, count: int) -> np.ndarray:
    return np.tile(np.asarray(values, dtype=float)[:, None], (1, count))


def add_hard(builder: NLPBuilder, condition: Condition, samples: Samples, name: str = "",
             lower: np.ndarray | None = None, upper: np.ndarray | None = None) -> None:
    """``condition`` as bounds of its variable rows or as constraint rows on ``samples``
    (named ``name``, default the condition's), with ``lower``/``upper`` in place of its own
    bounds when given."""
    lower = condition.lower if lower is None else lower
    upper = condition.upper if upper is None else upper
    rows = condition.variable_rows
    if rows is not None:
        blocks = samples.state_blocks if rows.kind == "state" else samples.input_blocks
        for block in blocks:
            builder.set_bounds(block, lb=(lower + rows.offset)[:, None],
                               ub=(upper + rows.offset)[:, None], rows=rows.rows)
        return
    builder.mapped_constraint(name or condition.name, condition.residual,
                              residual_arguments(condition, samples),
                              lb=_tiled(lower, samples.count), ub=_tiled(upper, samples.count),
                              grid=samples.grid, labels=condition.labels)


def penalty(condition: Condition, samples: Samples, weight) -> ca.MX:
    """weight·Σ (excess over the bounds)², zero inside them, on every sample."""
    residual = residual_on(condition, samples)
    below = ca.fmax(_tiled(condition.lower, samples.count) - residual, 0)
    above = ca.fmax(residual - _tiled(condition.upper, samples.count), 0)
    sides = [side for side, bound in ((below, condition.lower), (above, condition.upper))
             if np.isfinite(bound).any()]
    return weight * ca.sumsqr(sum(sides[1:], sides[0]))


def add_limits(builder: NLPBuilder, condition: Condition, samples: Samples,
               gated: bool) -> None:
    """A condition hard, beside its gated rows (``gated``: MR) or without modes (Posa).

    As bounds of its variable rows (level ground) a contact condition's range is [lower,
    min(upper, big-M)]: the big-M is the largest the residual can be, a constant there. As
    constraint rows beside the gated ones, the sides that those rows (residual ≤ big-M) or
    another condition (``lower_implied_by``) already impose are left out, and a condition
    with no side left adds no rows. Either way the feasible set is the same; the rows left
    out are the ones MR never had, and IPOPT's path (so every measured plan) depends on the
    rows it is given.
    """
    gate, lower, upper = condition.gate, condition.lower, condition.upper
    if gate is not None and condition.variable_rows is not None:
        upper = np.minimum(upper, gate.big_m)
    elif gate is not None and gated:
        if condition.lower_implied_by:
            lower = np.full_like(lower, -np.inf)
        if np.all(upper >= gate.big_m):
            upper = np.full_like(upper, np.inf)
        if not (np.isfinite(lower).any() or np.isfinite(upper).any()):
            return
    add_hard(builder, condition, samples, lower=lower, upper=upper)


def add_gated(builder: NLPBuilder, condition: Condition, samples: Samples, modes: ca.MX,
              big_m=None) -> None:
    """residual ≤ M·z (vanishes in swing) or ≤ M·(1 − z) (in stance), rows ``gate.name``
    (``_pos``/``_neg`` when two-sided); ``big_m`` replaces the gate's constant (a parameter)."""
    gate = condition.gate
    big_m = gate.big_m if big_m is None else big_m
    z = modes if condition.feet == tuple(range(modes.size1())) else modes[list(condition.feet), :]
    allowed = big_m * z if gate.vanishes_in == "swing" else big_m * (1 - z)
    residual = residual_on(condition, samples)
    if not gate.two_sided:
        builder.constraint(gate.name, residual - allowed, lb=-np.inf, ub=0.0, grid=samples.grid,
                           labels=condition.labels)
        return
    for suffix, signed in (("pos", residual), ("neg", -residual)):
        builder.constraint(f"{gate.name}_{suffix}", signed - allowed, lb=-np.inf, ub=0.0,
                           grid=samples.grid, labels=condition.labels)


def complementarity(builder: NLPBuilder, force: Condition, condition: Condition,
                    samples: Samples, epsilon, scale: float, name: str) -> None:
    """Posa-style complementarity without modes: (f_N/scale)·r ≤ ε per row of ``condition``
    (both signs when its gate is two-sided), f_N the residual of ``force``."""
    normal = residual_on(force, samples) / scale
    if condition.feet != force.feet:
        normal = normal[[force.feet.index(foot) for foot in condition.feet], :]
    residual = residual_on(condition, samples)
    factors = ((f"{name}_pos", normal), (f"{name}_neg", -normal)) if (
        condition.gate is not None and condition.gate.two_sided) else ((name, normal),)
    for row_name, factor in factors:
        builder.constraint(row_name, factor * residual - epsilon, lb=-np.inf, ub=0.0,
                           grid=samples.grid, labels=condition.labels)
