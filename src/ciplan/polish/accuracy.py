"""The polish's own integration error, and the RK4 substeps it needs.

A polished plan is exact under its own RK4 (``rk4_substeps`` steps per interval, torques and
forces held). How far that is from the robot's dynamics depends on the motion: a fast swing
needs finer steps than a slow stance. After each solve the polish re-integrates every
interval from its start node with twice the substeps (the forward dynamics of the same
model, NumPy); by step doubling (RK4's error falls 16-fold when its step halves) the plan's
integration error is 16/15 of the largest difference to the next node. When it exceeds
``integration_tolerance``, the polish solves again, started from its solution, with the
substeps RK4's fourth order asks for (:func:`substeps_for`). The verifier judges the result
with its own code.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ciplan.polish.model import SymbolicRobot
from ciplan.polish.problem import RK4_WEIGHTS

STEP_DOUBLING = 16 / 15
"""RK4 with m steps errs by this times its difference to RK4 with 2m steps (fourth order)."""
RK4_STAGE_FRACTIONS = (0.0, 0.5, 0.5, 1.0)
"""Where RK4's stages sit in a step (as a fraction of it)."""


@dataclass
class Integration:
    """RK4 over every interval of a plan, from its nodes, inputs held (polish coordinates)."""

    states: np.ndarray
    """(N, m + 1, 36) states after each substep (index 0: the interval's start node)."""
    accelerations: np.ndarray
    """(N, m, 4, 18) the stage accelerations of each substep."""


class ForwardDynamics:
    """``q̈ = M(q)⁻¹ (Sᵀτ + Σ Jᵀf − h(q, q̇))`` of the symbolic robot, for many states at once."""

    def __init__(self, symbolic: SymbolicRobot):
        q, qd, qdd = (ca.SX.sym(name, 18) for name in ("q", "qd", "qdd"))
        force = ca.SX.sym("f", 12)
        generalized = symbolic.inverse_dynamics(q, qd, qdd, ca.reshape(force, 3, 4))
        mass = ca.jacobian(generalized, qdd)  # the inverse dynamics are linear in q̈
        bias = ca.substitute(generalized, qdd, ca.SX.zeros(18))
        self._function = ca.Function("mass_and_bias", [q, qd, force], [mass, bias])

    def __call__(self, q: np.ndarray, qd: np.ndarray, torque: np.ndarray,
                 force: np.ndarray) -> np.ndarray:
        """(K, 18) accelerations of K states (q, q̇ (K, 18)), torques (K, 12), forces (K, 12)."""
        count = len(q)
        mass, bias = self._function.map(count)(q.T, qd.T, force.T)
        mass = np.asarray(mass).reshape(18, count, 18).transpose(1, 0, 2)
        rhs = np.concatenate([np.zeros((count, 6)), torque], axis=1) - np.asarray(bias).T
        return np.linalg.solve(mass, rhs[:, :, None])[:, :, 0]


def integrate(dynamics: ForwardDynamics, nodes: np.ndarray, torque: np.ndarray,
              force: np.ndarray, dt: float, substeps: int) -> Integration:
    """RK4 with `substeps` steps over each interval from its node ``nodes[k]`` (N, 36), the
    interval's torques (N, 12) and forces (N, 12) held: the polish's transcription
    (:func:`ciplan.polish.problem.rk4_step_function`)."""
    h = dt / substeps
    x, states, accelerations = nodes, [nodes], []
    for _ in range(substeps):
        q, qd = x[:, :18], x[:, 18:]
        velocities = [qd]
        stages = [dynamics(q, qd, torque, force)]
        for fraction in RK4_STAGE_FRACTIONS[1:]:
            velocities.append(qd + fraction * h * stages[-1])
            stages.append(dynamics(q + fraction * h * velocities[-2], velocities[-1], torque,
                                   force))
        next_q = q + h / 6 * sum(w * v for w, v in zip(RK4_WEIGHTS, velocities))
        next_qd = qd + h / 6 * sum(w * a for w, a in zip(RK4_WEIGHTS, stages))
        x = np.concatenate([next_q, next_qd], axis=1)
        states.append(x)
        accelerations.append(np.stack(stages, axis=1))
    return Integration(np.stack(states, axis=1), np.stack(accelerations, axis=1))


def substep_states(dynamics: ForwardDynamics, q: np.ndarray, qd: np.ndarray,
                   torque: np.ndarray, force: np.ndarray, dt: float,
                   substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """(states (N m + 1, 36), stage accelerations (N m, 72)) of RK4 with `substeps` steps
    from each node of a solution (q, q̇ (N+1, 18), torques (N, 12), forces (N, 4, 3)); its
    nodes are the solution's (RK4 ends near, not on, them)."""
    n = len(torque)
    nodes = np.concatenate([q, qd], axis=1)
    integration = integrate(dynamics, nodes[:-1], torque, force.reshape(n, 12), dt, substeps)
    states = np.concatenate([integration.states[:, :-1].reshape(n * substeps, 36), nodes[-1:]])
    states[::substeps] = nodes
    return states, integration.accelerations.reshape(n * substeps, 72)


def integration_error(dynamics: ForwardDynamics, q: np.ndarray, qd: np.ndarray,
                      torque: np.ndarray, force: np.ndarray, dt: float,
                      substeps: int) -> np.ndarray:
    """(N, 2) the plan's integration error per interval, positions (m, rad) and velocities
    (m/s, rad/s): 16/15 of the largest difference of node k+1 to RK4 with ``2 · substeps``
    steps from node k (step doubling, see the module docstring)."""
    nodes = np.concatenate([q, qd], axis=1)
    finer = integrate(dynamics, nodes[:-1], torque, force.reshape(len(torque), 12), dt,
                      2 * substeps).states[:, -1]
    difference = STEP_DOUBLING * np.abs(finer - nodes[1:])
    return np.stack([difference[:, :18].max(axis=1), difference[:, 18:].max(axis=1)], axis=1)


def substeps_for(error: np.ndarray, tolerance: tuple[float, float], substeps: int) -> int:
    """The substeps that bring the largest `error` (positions, velocities; any shape ending
    in 2) within `tolerance` by RK4's fourth order (error ∝ substeps⁻⁴), at least one more."""
    ratio = float(np.max(np.asarray(error).reshape(-1, 2) / np.asarray(tolerance)))
    return max(substeps + 1, int(np.ceil(substeps * ratio ** 0.25)))
