"""Contact quantities of the SRB model on a terrain, as CasADi Functions.

For every foot: the gap φ (m), the normal and tangential force components (N), the
tangential velocity (m/s), the friction-pyramid margins and the foot position in the base
frame. ``ciplan.conditions`` writes each condition on them once (bounds, grid, labels, and
how the contact modes gate it); the discovery costs L_CP and L_GC use them directly; the
verifier does not use this module (it recomputes everything from the plan on its own).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ciplan.model.rotations import rotation_matrix
from ciplan.model.srb import LAYOUT, N_FEET
from ciplan.robots import FOOT_NAMES, Robot
from ciplan.terrain import Terrain

FRICTION_FACES = ((1, 1), (1, -1), (-1, 1), (-1, -1))
"""Signs (s1, s2) of the friction pyramid's faces s1·f_t1 + s2·f_t2 ≤ μ f_N (``ContactConditions``)."""
FRICTION_LABELS = tuple(f"{foot} {'+' if s1 > 0 else '-'}t1{'+' if s2 > 0 else '-'}t2"
                        for foot in FOOT_NAMES for s1, s2 in FRICTION_FACES)
AXIS_LABELS = tuple(f"{foot} {axis}" for foot in FOOT_NAMES for axis in "xyz")
TANGENT_LABELS = tuple(f"{foot} t{axis}" for foot in FOOT_NAMES for axis in (1, 2))


MAX_BASE_TILT = 0.8
"""Largest base roll and pitch off level ground, rad (46°). The SRB model has no body to
collide with the terrain and its kinematic box turns with the base, so on a smoothed step the
discovery stage could flip the body over (measured: base 0.4 m below the ground with the feet
on it); no real stance needs more than this tilt on the terrains we plan over (the steepest,
TOWR's slope, is 35°). Level ground needs no bound and gets none (its plans never tilt far):
the condition ``base_tilt`` of ``ciplan.conditions``."""


class ContactConditions:
    """CasADi Functions of (x, u) giving the per-foot contact quantities (stacked by foot)."""

    def __init__(self, robot: Robot, terrain: Terrain):
        self.robot, self.terrain = robot, terrain
        symbol = ca.MX if terrain.needs_mx else ca.SX  # a grid's interpolant is MX only
        x = symbol.sym("x", LAYOUT.nx)
        u = symbol.sym("u", LAYOUT.nu)
        gaps, normal_forces, tangential_forces, tangential_velocities, feet_in_base = [], [], [], [], []
        c = x[LAYOUT.base_position]
        rotation = rotation_matrix(x[LAYOUT.base_euler])
        for i in range(N_FEET):
            r = x[LAYOUT.foot(i, LAYOUT.foot_position)]
            v = x[LAYOUT.foot(i, LAYOUT.foot_velocity)]
            f = u[LAYOUT.foot(i, LAYOUT.foot_force)]
            gaps.append(terrain.gap(r))
            f_n, f_t = terrain.decompose(r, f)
            _, v_t = terrain.decompose(r, v)
            normal_forces.append(f_n)
            tangential_forces.append(f_t)
            tangential_velocities.append(v_t)
            feet_in_base.append(rotation.T @ (r - c))
        self.gap = ca.Function("gap", [x], [ca.vertcat(*gaps)])
        self.normal_force = ca.Function("normal_force", [u, x], [ca.vertcat(*normal_forces)])
        self.tangential_velocity = ca.Function("tangential_velocity", [x],
                                               [ca.vertcat(*tangential_velocities)])
        mu = robot.mu
        friction = []
        for f_n, f_t in zip(normal_forces, tangential_forces):
            friction += [mu * f_n - s1 * f_t[0] - s2 * f_t[1] for s1, s2 in FRICTION_FACES]
        self.friction_margin = ca.Function("friction_margin", [u, x], [ca.vertcat(*friction)])
        """μ f_N − (±f_t1 ± f_t2) ≥ 0: the friction cone of eq. (15) by a pyramid INSIDE it.

        The paper's pyramid |f_t1|, |f_t2| ≤ μ f_N holds Coulomb's cone ‖f_t‖ ≤ μ f_N from
        outside: on its corners ‖f_t‖ = √2 μ f_N. Measured on 14 verified plans (flat, slopes,
        steps, a gap): every one had forces beyond the cone, on 5-32 % of the loaded steps,
        up to ‖f_t‖ = 0.99 f_N at μ = 0.7 (131 N too much), forces no real foot gets and
        that MuJoCo's round cone refused. These four faces have their edges on the cone
        along t1 and t2 (where walking pushes: the full μ forwards and sideways) and
        ‖f_t‖ ≤ μ/√2 f_N on the diagonals, with the same number of rows."""
        self.feet_in_base = ca.Function("feet_in_base", [x], [ca.vertcat(*feet_in_base)])
        self.box_min = robot.box_min.ravel()
        self.box_max = robot.box_max.ravel()

    @property
    def max_gap(self) -> float:
        """Largest possible foot height over flat ground implied by the kinematic box, m.

        The CoM is at most −min(box_min_z) above a foot on the ground (full leg extension)
        and a foot is at least −max(box_max_z) below the CoM, so no foot can be higher than
        the difference. Used as the big-M of the gap (M_φ).
        """
        return float(-self.robot.box_min[:, 2].min() + self.robot.box_max[:, 2].max())


def smooth_step(value, scale: float, offset: float):
    """g(x) = 0.5 + 0.5 tanh(x / a − b), eq. (12): ~0 for x ≪ a·b, ~1 for x ≫ a·b."""
    return 0.5 + 0.5 * ca.tanh(value / scale - offset)


def relaxed_log_barrier(value, relaxation: float):
    """B̂(z): −ln z for z ≥ δ, extended below δ by the quadratic that matches value and slope.

    B̂(z) = ½((z − 2δ)/δ)² − ½ − ln δ for z < δ, so it is finite and smooth everywhere.
    """
    delta = relaxation
    quadratic = 0.5 * ((value - 2 * delta) / delta) ** 2 - 0.5 - np.log(delta)
    return ca.if_else(value >= delta, -ca.log(ca.fmax(value, delta)), quadratic)
