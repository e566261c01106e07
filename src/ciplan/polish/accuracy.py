"""The polish's own integration error, and the RK4 substeps it needs.

A polished plan is exact under its own RK4 (``rk4_substeps`` steps per interval, torques and
forces held). How far that is from the robot's dynamics depends on the motion: a fast swing
needs finer steps than a slow stance. After each solve the polish re-integrates every
interval from its start node with twice the substeps (the forward dynamics of the same
model, NumPy: with the ground forces held, or with the stance feet held by their reactions,
as the plan's ``stance_contact`` says); by step doubling (RK4's error falls 16-fold when its step halves) the plan's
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
    """RK4 over every interval of a plan, from its nodes, torques held (polish coordinates)."""

    states: np.ndarray
    """(N, m + 1, 36) states after each substep (index 0: the interval's start node)."""
    accelerations: np.ndarray
    """(N, m, 4, 18) the stage accelerations of each substep."""
    forces: np.ndarray
    """(N, m, 4, 12) the ground forces at each stage (held: the interval's; reactions: the
    stance feet's constraint forces)."""


class ForwardDynamics:
    """``q̈ = M(q)⁻¹ (Sᵀτ + Σ Jᵀf − h(q, q̇))`` of the symbolic robot with the ground forces
    given (``stance_contact = "held"``), for many states at once."""

    def __init__(self, symbolic: SymbolicRobot):
        q, qd, qdd = (ca.SX.sym(name, 18) for name in ("q", "qd", "qdd"))
        force = ca.SX.sym("f", 12)
        generalized = symbolic.inverse_dynamics(q, qd, qdd, ca.reshape(force, 3, 4))
        mass = ca.jacobian(generalized, qdd)  # the inverse dynamics are linear in q̈ and f
        bias = ca.substitute(ca.substitute(generalized, qdd, ca.SX.zeros(18)), force,
                             ca.SX.zeros(12))
        centres = ca.vec(symbolic.centre_accelerations(q, qd, qdd))
        self._function = ca.Function(
            "contact_dynamics", [q, qd], [mass, bias, ca.jacobian(generalized, force),
                                          ca.jacobian(centres, qdd),
                                          ca.substitute(centres, qdd, ca.SX.zeros(18))])

    def _terms(self, q: np.ndarray, qd: np.ndarray) -> list[np.ndarray]:
        """(M (K, 18, 18), h (K, 18), ∂ID/∂f = −Jᵀ (K, 18, 12), J_c (K, 12, 18), J̇_c q̇
        (K, 12)) of K states."""
        count = len(q)
        mass, bias, force_map, jacobian, drift = self._function.map(count)(q.T, qd.T)
        return [np.asarray(mass).reshape(18, count, 18).transpose(1, 0, 2), np.asarray(bias).T,
                np.asarray(force_map).reshape(18, count, 12).transpose(1, 0, 2),
                np.asarray(jacobian).reshape(12, count, 18).transpose(1, 0, 2),
                np.asarray(drift).T]

    def __call__(self, q: np.ndarray, qd: np.ndarray, torque: np.ndarray,
                 force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((K, 18) accelerations, (K, 12) forces) of K states (q, q̇ (K, 18)), torques
        (K, 12) and forces (K, 12 or K, 4, 3; foot after foot), returned as (K, 12)."""
        mass, bias, force_map, _, _ = self._terms(q, qd)
        force = np.asarray(force).reshape(len(q), 12)
        rhs = _actuated(torque) - bias - np.einsum("kij,kj->ki", force_map, force)
        return np.linalg.solve(mass, rhs[:, :, None])[:, :, 0], force


class ConstrainedDynamics(ForwardDynamics):
    """The stance feet held (``stance_contact = "reactions"``): the accelerations and the
    ground forces that solve ``M q̈ + h = Sᵀτ + Σ J_iᵀ f_i`` with ``J_i q̈ + J̇_i q̇ = 0`` for
    every stance foot i (its sphere centre not accelerating) and ``f_i = 0`` for the others,
    a (30 × 30) linear system per state."""

    def __call__(self, q: np.ndarray, qd: np.ndarray, torque: np.ndarray,
                 stance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((K, 18) accelerations, (K, 12) forces) of K states, torques (K, 12) and their
        stance (K, 4; nonzero: the foot is held)."""
        mass, bias, force_map, jacobian, drift = self._terms(q, qd)
        count = len(q)
        held = np.repeat(np.asarray(stance, dtype=bool), 3, axis=1)  # (K, 12)
        matrix = np.zeros((count, 30, 30))
        matrix[:, :18, :18], matrix[:, :18, 18:] = mass, force_map
        matrix[:, 18:, :18] = np.where(held[:, :, None], jacobian, 0.0)
        matrix[:, 18:, 18:] = np.where(held[:, :, None], 0.0, np.eye(12))
        rhs = np.concatenate([_actuated(torque) - bias, np.where(held, -drift, 0.0)], axis=1)
        solution = np.linalg.solve(matrix, rhs[:, :, None])[:, :, 0]
        return solution[:, :18], solution[:, 18:]


def forward_dynamics(symbolic: SymbolicRobot, stance_contact: str) -> ForwardDynamics:
    """The dynamics of the polish's ``stance_contact`` model ("held" or "reactions")."""
    return (ConstrainedDynamics if stance_contact == "reactions" else ForwardDynamics)(symbolic)


def _actuated(torque: np.ndarray) -> np.ndarray:
    """(K, 18) generalized forces of joint torques (K, 12): the base is unactuated."""
    return np.concatenate([np.zeros((len(torque), 6)), torque], axis=1)


def integrate(dynamics: ForwardDynamics, nodes: np.ndarray, torque: np.ndarray,
              contact: np.ndarray, dt: float, substeps: int) -> Integration:
    """RK4 with `substeps` steps over each interval from its node ``nodes[k]`` (N, 36), the
    interval's torques (N, 12) and `contact` held: its forces (N, 12) for
    :class:`ForwardDynamics`, its stance (N, 4) for :class:`ConstrainedDynamics` (the
    polish's transcription, :func:`ciplan.polish.problem.rk4_step_function`)."""
    h = dt / substeps
    x, states, accelerations, forces = nodes, [nodes], [], []
    for _ in range(substeps):
        q, qd = x[:, :18], x[:, 18:]
        velocities = [qd]
        stages = [dynamics(q, qd, torque, contact)]
        for fraction in RK4_STAGE_FRACTIONS[1:]:
            velocities.append(qd + fraction * h * stages[-1][0])
            stages.append(dynamics(q + fraction * h * velocities[-2], velocities[-1], torque,
                                   contact))
        next_q = q + h / 6 * sum(w * v for w, v in zip(RK4_WEIGHTS, velocities))
        next_qd = qd + h / 6 * sum(w * a for w, (a, _) in zip(RK4_WEIGHTS, stages))
        x = np.concatenate([next_q, next_qd], axis=1)
        states.append(x)
        accelerations.append(np.stack([a for a, _ in stages], axis=1))
        forces.append(np.stack([f for _, f in stages], axis=1))
    return Integration(np.stack(states, axis=1), np.stack(accelerations, axis=1),
                       np.stack(forces, axis=1))


def substep_states(dynamics: ForwardDynamics, q: np.ndarray, qd: np.ndarray,
                   torque: np.ndarray, contact: np.ndarray, dt: float,
                   substeps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(states (N m + 1, 36), stage accelerations (N m, 72), stage forces (N m, 48)) of RK4
    with `substeps` steps from each node of a solution (q, q̇ (N+1, 18), torques (N, 12),
    `contact` as :func:`integrate` takes it); its nodes are the solution's (RK4 ends near,
    not on, them)."""
    n = len(torque)
    nodes = np.concatenate([q, qd], axis=1)
    integration = integrate(dynamics, nodes[:-1], torque, contact, dt, substeps)
    states = np.concatenate([integration.states[:, :-1].reshape(n * substeps, 36), nodes[-1:]])
    states[::substeps] = nodes
    return (states, integration.accelerations.reshape(n * substeps, 72),
            integration.forces.reshape(n * substeps, 48))


def integration_error(dynamics: ForwardDynamics, q: np.ndarray, qd: np.ndarray,
                      torque: np.ndarray, contact: np.ndarray, dt: float,
                      substeps: int) -> np.ndarray:
    """(N, 2) the plan's integration error per interval, positions (m, rad) and velocities
    (m/s, rad/s): 16/15 of the largest difference of node k+1 to RK4 with ``2 · substeps``
    steps from node k (step doubling, see the module docstring)."""
    nodes = np.concatenate([q, qd], axis=1)
    finer = integrate(dynamics, nodes[:-1], torque, contact, dt, 2 * substeps).states[:, -1]
    difference = STEP_DOUBLING * np.abs(finer - nodes[1:])
    return np.stack([difference[:, :18].max(axis=1), difference[:, 18:].max(axis=1)], axis=1)


def substeps_for(error: np.ndarray, tolerance: tuple[float, float], substeps: int) -> int:
    """The substeps that bring the largest `error` (positions, velocities; any shape ending
    in 2) within `tolerance` by RK4's fourth order (error ∝ substeps⁻⁴), at least one more."""
    ratio = float(np.max(np.asarray(error).reshape(-1, 2) / np.asarray(tolerance)))
    return max(substeps + 1, int(np.ceil(substeps * ratio ** 0.25)))
