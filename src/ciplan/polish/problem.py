"""The polishing problem: full-robot trajectory optimization with the plan's contact schedule.

Transcription (multiple shooting on the plan's grid, N intervals of length dt):

* nodes ``x_k = (q_k, q̇_k)`` (36 values, :mod:`ciplan.polish.model`), k = 0..N;
* on interval k, held constant: joint torques ``τ_k`` (12, N·m) and foot forces ``f_k``
  (3 × 4, N, world, force of the ground on the foot);
* one RK4 step per interval of the forward dynamics ``q̈ = M(q)⁻¹(Sᵀτ + Σ Jᵀf − h)``. No
  matrix is inverted: the four stage accelerations ``a_k,s`` are variables tied to their
  stage states by the equations of motion ``ID(q_s, q̇_s, a_s, f_k) = (0, τ_k)`` (18 rows
  each; the first six say the base is unactuated), so the RK4 step is exactly the explicit
  RK4 step of the forward dynamics, and every function stays sparse and cheap to
  differentiate;
* the RK4 defect ``x_k+1 − RK4(x_k)`` vanishes.

Constraints (the paper's Sec. V-C list, plus limits): forces zero in swing; in stance the
friction pyramid of the terrain's contact frame and a non-negative normal force; stance
feet at their foothold and at rest at every node of the stance (gap zero, footholds
tracked, no sliding); swing feet above the terrain, and at mid-swing at least ``swing_clearance``
above the terrain under them; joint positions, velocities and torques within the URDF
limits (torques times ``torque_margin``, the rest left for the tracking controller's
feedback); the CoM ends in the goal box (and the yaw in its tolerance); the start is the
seed's (the SRB plan's initial state on the full robot).

Cost: the SRB plan's CoM and orientation tracked, torques, force deviations from the SRB
plan and accelerations regularized, the final state at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ciplan.polish.model import SymbolicRobot

RK4_WEIGHTS = (1.0, 2.0, 2.0, 1.0)


@dataclass(frozen=True)
class PolishSettings:
    """Settings of the polishing step (SI units).

    Attributes:
        swing_clearance: least height of a foot above the terrain under it at mid-swing, m.
        stance_feet_at_rest: stance feet also at rest (zero velocity) at the stance nodes
            (no sliding). Without it the stance feet are at their foothold at every node but
            move at up to 0.84 m/s there (default goal) and a polished standing plan is not
            at rest (joint speeds 0.08 rad/s); with it IPOPT did not converge on the default
            goal in 300 iterations (measured, docs/polish.md).
        torque_margin: joint torques are bounded by this fraction of the URDF effort limits.
        velocity_margin: joint velocities by this fraction of the URDF velocity limits.
        w_com, w_orientation: tracking of the SRB plan's CoM (1/m²) and Euler angles (1/rad²).
        w_torque: torques, per (effort limit)².
        w_force: deviation from the SRB plan's forces, per (robot weight)².
        w_acceleration: stage accelerations (s⁴/m², s⁴/rad²).
        w_final_velocity: the final generalized velocity (s²/m², s²/rad²).
        w_posture: joint angles' deviation from the seed's (1/rad²); with ``w_velocity``
            (generalized velocities, s²/m², s²/rad²) it keeps the Gauss-Newton Hessian
            positive definite.
        max_iterations: IPOPT iterations.
        tolerance: IPOPT's convergence tolerance.
        hessian: IPOPT's Hessian: "exact" or "limited-memory" (quasi-Newton).
        expand: evaluate the problem as one CasADi SX graph (faster evaluation, slower to
            build).
    """

    swing_clearance: float = 0.05
    stance_feet_at_rest: bool = True
    torque_margin: float = 0.8
    velocity_margin: float = 0.9
    w_com: float = 100.0
    w_orientation: float = 10.0
    w_torque: float = 1.0
    w_force: float = 1.0
    w_acceleration: float = 1e-4
    w_final_velocity: float = 10.0
    w_posture: float = 1e-2
    w_velocity: float = 1e-3
    max_iterations: int = 300
    tolerance: float = 1e-6
    hessian: str = "exact"
    expand: bool = False

    def to_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


@dataclass
class Schedule:
    """The plan's contact schedule on the polishing grid (fixed)."""

    stance: np.ndarray
    """(N, 4) bool: foot in contact on interval k."""
    node_stance: np.ndarray
    """(N+1, 4) bool: node on a stance interval (its start or its end)."""
    footholds: np.ndarray
    """(N+1, 4, 3): the foothold of a stance node (NaN elsewhere), m."""
    mid_swing: list[tuple[int, int]]
    """(node, foot) of each swing's middle node."""

    @classmethod
    def from_plan(cls, stance: np.ndarray, feet: np.ndarray) -> Schedule:
        n = len(stance)
        node_stance = np.zeros((n + 1, 4), bool)
        node_stance[:-1] |= stance
        node_stance[1:] |= stance
        footholds = np.full((n + 1, 4, 3), np.nan)
        mid_swing = []
        for foot in range(4):
            k = 0
            while k <= n:
                same = node_stance[k, foot]
                end = k
                while end + 1 <= n and node_stance[end + 1, foot] == same:
                    end += 1
                if same:  # one foothold per stance phase: its mean planned position
                    footholds[k:end + 1, foot] = feet[k:end + 1, foot].mean(axis=0)
                else:
                    mid_swing.append(((k + end + 1) // 2, foot))
                k = end + 1
        return cls(stance, node_stance, footholds, mid_swing)


@dataclass
class Seed:
    """Initial guess and references from the SRB plan (see :mod:`ciplan.polish.seed`)."""

    q: np.ndarray          # (N+1, 18)
    qd: np.ndarray         # (N+1, 18)
    qdd: np.ndarray        # (N, 4, 18) stage accelerations
    torque: np.ndarray     # (N, 12)
    force: np.ndarray      # (N, 4, 3)
    com: np.ndarray        # (N+1, 3) the SRB plan's CoM
    euler: np.ndarray      # (N+1, 3) the SRB plan's Euler angles (yaw unwrapped)


@dataclass
class Solution:
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    torque: np.ndarray
    force: np.ndarray
    stats: dict


class PolishProblem:
    """The NLP above for one plan; ``solve()`` runs IPOPT."""

    def __init__(self, symbolic: SymbolicRobot, seed: Seed, schedule: Schedule, dt: float,
                 mu: float, terrain, goal: dict, settings: PolishSettings):
        self.sym, self.seed, self.schedule, self.settings = symbolic, seed, schedule, settings
        robot = symbolic.robot
        n = len(schedule.stance)
        self.n = n
        weight = robot.mass * 9.81
        x = ca.MX.sym("x", 36, n + 1)
        tau = ca.MX.sym("tau", 12, n)
        force = ca.MX.sym("f", 12, n)
        accel = ca.MX.sym("a", 72, n)
        self._blocks = (x, tau, force, accel)

        step = interval_function(symbolic, dt).map(n)
        residual = step(x[:, :-1], x[:, 1:], tau, force, accel)  # (36 + 72, N)
        defect, eom = residual[:36, :], residual[36:, :]

        g, lbg, ubg = [ca.vec(defect), ca.vec(eom)], [np.zeros(36 * n + 72 * n)], []
        ubg.append(lbg[0])
        feet_all = symbolic.feet.map(n + 1)(x[:18, :])  # (3, 4(N+1))
        com_all = symbolic.com.map(n + 1)(x[:18, :])    # (3, N+1)
        feet_velocity_all = symbolic.feet_velocity.map(n + 1)(x[:18, :], x[18:, :])

        def add(expr, lower, upper):
            g.append(expr)
            lbg.append(np.broadcast_to(lower, expr.shape[0]).astype(float))
            ubg.append(np.broadcast_to(upper, expr.shape[0]).astype(float))

        for k in range(1, n + 1):
            for i in range(4):
                foot = feet_all[:, 4 * k + i]
                if schedule.node_stance[k, i]:
                    add(foot - schedule.footholds[k, i], 0.0, 0.0)
                    if settings.stance_feet_at_rest:
                        add(feet_velocity_all[:, 4 * k + i], 0.0, 0.0)
                else:
                    gap = foot[2] - terrain.height(foot[0], foot[1])
                    add(gap, 0.0, np.inf)
        for k, i in schedule.mid_swing:
            foot = feet_all[:, 4 * k + i]
            add(foot[2] - terrain.height(foot[0], foot[1]), settings.swing_clearance, np.inf)
        for k in range(n):
            for i in range(4):
                if not schedule.stance[k, i]:
                    continue
                hold = schedule.footholds[k, i]
                frame = np.asarray(terrain_frame(terrain, hold[0], hold[1]))
                f = force[3 * i:3 * i + 3, k]
                normal = ca.dot(ca.DM(frame[2]), f)
                for row in frame[:2]:
                    tangent = ca.dot(ca.DM(row), f)
                    add(ca.vertcat(mu * normal - tangent, mu * normal + tangent), 0.0, np.inf)
                add(normal, 0.0, np.inf)
        if goal.get("x") is not None and goal.get("y") is not None:
            tol = float(goal.get("position_tolerance", 0.05))
            target = np.array([goal["x"], goal["y"]])
            add(com_all[:2, n], target - tol, target + tol)
        if goal.get("yaw") is not None:
            tol = float(goal.get("yaw_tolerance", 0.05))
            yaw = float(goal["yaw"])
            # the seed's final yaw is unwrapped; the goal is matched on the same branch
            yaw += 2 * np.pi * np.round((seed.euler[-1, 0] - yaw) / (2 * np.pi))
            add(x[3, n], yaw - tol, yaw + tol)

        s = settings
        residuals = [
            np.sqrt(s.w_com) * ca.vec(com_all - seed.com.T),
            np.sqrt(s.w_orientation) * ca.vec(x[3:6, :] - seed.euler.T),
            np.sqrt(s.w_posture) * ca.vec(x[6:18, :] - seed.q[:, 6:].T),
            np.sqrt(s.w_velocity) * ca.vec(x[18:, :]),
            np.sqrt(s.w_torque) * ca.vec(tau / robot.effort_limit[:, None]),
            np.sqrt(s.w_force) * ca.vec(force - seed.force.reshape(n, 12).T) / weight,
            np.sqrt(s.w_acceleration / 4) * ca.vec(accel),
            np.sqrt(s.w_final_velocity) * x[18:, n],
        ]
        self.residual = ca.vertcat(*residuals)
        cost = ca.sumsqr(self.residual)

        self.w = ca.vertcat(ca.vec(x), ca.vec(tau), ca.vec(force), ca.vec(accel))
        self.nlp = {"x": self.w, "f": cost, "g": ca.vertcat(*g)}
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.lbw, self.ubw = self._bounds(robot)

    def _bounds(self, robot):
        n, s, seed = self.n, self.settings, self.seed
        inf = np.inf
        x_lo = np.full((n + 1, 36), -inf)
        x_hi = np.full((n + 1, 36), inf)
        x_lo[:, 6:18], x_hi[:, 6:18] = robot.position_lower, robot.position_upper
        speed = s.velocity_margin * robot.velocity_limit
        x_lo[:, 24:36], x_hi[:, 24:36] = -speed, speed
        start = np.concatenate([seed.q[0], seed.qd[0]])
        x_lo[0], x_hi[0] = start, start
        effort = s.torque_margin * robot.effort_limit
        tau_lo, tau_hi = np.tile(-effort, (n, 1)), np.tile(effort, (n, 1))
        f_lo = np.full((n, 4, 3), -inf)
        f_hi = np.full((n, 4, 3), inf)
        f_lo[~self.schedule.stance], f_hi[~self.schedule.stance] = 0.0, 0.0
        a_lo, a_hi = np.full((n, 72), -inf), np.full((n, 72), inf)
        lo = np.concatenate([x_lo.ravel(), tau_lo.ravel(), f_lo.reshape(n, 12).ravel(),
                             a_lo.ravel()])
        hi = np.concatenate([x_hi.ravel(), tau_hi.ravel(), f_hi.reshape(n, 12).ravel(),
                             a_hi.ravel()])
        return lo, hi

    def initial_guess(self) -> np.ndarray:
        seed, n = self.seed, self.n
        x = np.concatenate([seed.q, seed.qd], axis=1)
        return np.concatenate([x.ravel(), seed.torque.ravel(), seed.force.reshape(n, 12).ravel(),
                               seed.qdd.reshape(n, 72).ravel()])

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, ...]:
        n = self.n
        sizes = [36 * (n + 1), 12 * n, 12 * n, 72 * n]
        parts = np.split(np.asarray(w).ravel(), np.cumsum(sizes)[:-1])
        x = parts[0].reshape(n + 1, 36)
        return (x[:, :18], x[:, 18:], parts[3].reshape(n, 4, 18), parts[1].reshape(n, 12),
                parts[2].reshape(n, 4, 3))

    def solve(self, options: dict | None = None) -> Solution:
        """Solve with IPOPT (see docs/polish.md for why not an SQP method); `options` are
        nlpsol options that replace the defaults."""
        import time

        s = self.settings
        solver = "ipopt"
        opts = {"expand": s.expand, "ipopt.print_level": 0, "print_time": False,
                "ipopt.max_iter": s.max_iterations, "ipopt.tol": s.tolerance,
                "ipopt.hessian_approximation": s.hessian, "ipopt.sb": "yes"}
        opts.update(options or {})
        start = time.perf_counter()
        nlp = ca.nlpsol("polish", solver, self.nlp, opts)
        built = time.perf_counter() - start
        result = nlp(x0=self.initial_guess(), lbx=self.lbw, ubx=self.ubw, lbg=self.lbg,
                     ubg=self.ubg)
        stats = nlp.stats()
        w = np.asarray(result["x"]).ravel()
        g = np.asarray(result["g"]).ravel()
        violation = float(np.max(np.maximum(0, np.maximum(self.lbg - g, g - self.ubg))))
        q, qd, qdd, torque, force = self.unpack(w)
        return Solution(q, qd, qdd, torque, force, {
            "solver": solver, "return_status": stats.get("return_status"),
            "success": bool(stats.get("success")), "iterations": int(stats.get("iter_count", -1)),
            "cost": float(result["f"]), "constraint_violation": violation,
            "build_time": built, "solve_time": time.perf_counter() - start - built})


def interval_function(symbolic: SymbolicRobot, dt: float) -> ca.Function:
    """Residuals of one interval: the RK4 defect (36) and the stage equations of motion (72).

    Inputs ``x_k, x_k+1`` (36), ``τ_k`` (12), ``f_k`` (12, foot after foot) and the stage
    accelerations ``a_k`` (72, stage after stage).
    """
    x0, x1 = ca.SX.sym("x0", 36), ca.SX.sym("x1", 36)
    tau, force, accel = ca.SX.sym("tau", 12), ca.SX.sym("f", 12), ca.SX.sym("a", 72)
    q, qd = x0[:18], x0[18:]
    stages = [(q, qd)]
    for s, h in enumerate((0.5 * dt, 0.5 * dt, dt)):
        stages.append((q + h * stages[-1][1], qd + h * accel[18 * s:18 * s + 18]))
    forces = ca.reshape(force, 3, 4)
    actuated = ca.vertcat(ca.SX.zeros(6), tau)
    eom = [symbolic.inverse_dynamics(qs, qds, accel[18 * s:18 * s + 18], forces) - actuated
           for s, (qs, qds) in enumerate(stages)]
    next_q = q + dt / 6 * sum(w * qds for w, (_, qds) in zip(RK4_WEIGHTS, stages))
    next_qd = qd + dt / 6 * sum(w * accel[18 * s:18 * s + 18] for s, w in enumerate(RK4_WEIGHTS))
    residual = ca.vertcat(x1 - ca.vertcat(next_q, next_qd), *eom)
    return ca.Function("interval", [x0, x1, tau, force, accel], [residual])


def terrain_frame(terrain, x: float, y: float) -> np.ndarray:
    """Rows t1, t2, n of the terrain's contact frame at (x, y) (NumPy, 3 × 3)."""
    frame = getattr(terrain, "frame", None)
    if frame is not None:
        return np.asarray(frame(np.asarray(x), np.asarray(y)), dtype=float).reshape(3, 3)
    n = np.asarray(terrain.normal(x, y), dtype=float).ravel()
    t1 = np.array([n[2], 0.0, -n[0]]) / np.hypot(n[2], n[0])
    return np.array([t1, np.cross(n, t1), n])
